//! Open-loop pushes on the object alone, for `loco-manip push` (SCENARIOS.md): constant forces
//! along a face's inward normal, fixed in the body frame, acting at the COM height.

use serde::Serialize;

use super::body::{AppliedForce, BodySettings, ObjectBody, ObjectProperties};
use super::{SimError, MAX_TURN_PER_STEP_RAD};
use crate::robots::Face;

/// Output sampling rate of [`simulate_pushes`] (Hz).
pub const PUSH_SAMPLE_HZ: f64 = 100.0;

/// One constant push: a force along a face's inward normal, fixed in the body frame, at the
/// COM height (the `[[pushes]]` table of a push file).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// The face pushed; the force acts along its inward normal.
    pub face: Face,
    /// Point of application along the face's tangent `t_i`, from the face centre (m).
    pub offset_m: f64,
    /// Force magnitude (N).
    pub force_n: f64,
    /// The push acts for `start_s <= t < end_s`.
    pub start_s: f64,
    /// End of the push (s).
    pub end_s: f64,
}

impl Push {
    /// Body point of application: `face.centre(l, w) + offset * face.tangent()`.
    pub fn point_body(&self, length: f64, width: f64) -> [f64; 2] {
        let c = self.face.centre(length, width);
        let t = self.face.tangent();
        [c[0] + self.offset_m * t[0], c[1] + self.offset_m * t[1]]
    }

    /// The force on the object at pose yaw `yaw` (world frame), zero outside its interval.
    pub fn force_world(&self, t: f64, yaw: f64) -> [f64; 2] {
        if !(t >= self.start_s && t < self.end_s) {
            return [0.0, 0.0];
        }
        let n = self.face.inward_normal();
        let (s, c) = yaw.sin_cos();
        let f = self.force_n;
        [f * (c * n[0] - s * n[1]), f * (s * n[0] + c * n[1])]
    }

    /// Checks the numbers: finite, non-negative force, `start_s <= end_s`, and the point on
    /// the face of an object of `length` x `width`.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the key.
    pub fn validate(&self, length: f64, width: f64) -> Result<(), SimError> {
        let bad = |key: &'static str, reason: &str| {
            Err(SimError::Invalid {
                key,
                reason: reason.to_string(),
            })
        };
        if !(self.force_n.is_finite() && self.force_n >= 0.0) {
            return bad("force_n", "must be finite and non-negative");
        }
        if !(self.start_s.is_finite() && self.end_s.is_finite() && self.start_s <= self.end_s) {
            return bad(
                "end_s",
                "start_s and end_s must be finite with start_s <= end_s",
            );
        }
        if !(self.offset_m.is_finite()
            && self.offset_m.abs() <= self.face.half_extent(length, width))
        {
            return bad("offset_m", "must lie on the face");
        }
        Ok(())
    }
}

/// One row of the push trajectory: time and the state of `p`, plus the COM.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PushSample {
    /// Time (s).
    pub t: f64,
    /// Position of `p`, x (m).
    pub x: f64,
    /// Position of `p`, y (m).
    pub y: f64,
    /// Yaw (rad, not wrapped).
    pub yaw: f64,
    /// Velocity of `p`, x (m/s).
    pub vx: f64,
    /// Velocity of `p`, y (m/s).
    pub vy: f64,
    /// Yaw rate (rad/s).
    pub omega: f64,
    /// COM position, x (m).
    pub com_x: f64,
    /// COM position, y (m).
    pub com_y: f64,
}

fn sample(t: f64, body: &ObjectBody) -> PushSample {
    let q = body.q();
    let v = body.qdot();
    let g = body.com_world();
    PushSample {
        t,
        x: q[0],
        y: q[1],
        yaw: q[2],
        vx: v[0],
        vy: v[1],
        omega: v[2],
        com_x: g[0],
        com_y: g[1],
    }
}

/// Simulates the object from rest at `start_pose` under `pushes` for `duration_s` with physics
/// steps of `physics_dt` (default [`BodySettings`] otherwise), sampled at 100 Hz from `t = 0`
/// through `duration_s`. A push is on during a step when it is on at the step's start.
///
/// # Errors
/// [`SimError::Invalid`] for invalid properties, pushes, duration or step;
/// [`SimError::Diverged`] when the motion leaves what the simulator resolves.
pub fn simulate_pushes(
    props: &ObjectProperties,
    start_pose: [f64; 3],
    pushes: &[Push],
    duration_s: f64,
    physics_dt: f64,
) -> Result<Vec<PushSample>, SimError> {
    simulate_pushes_with(
        props,
        start_pose,
        pushes,
        duration_s,
        physics_dt,
        BodySettings::default(),
    )
}

/// [`simulate_pushes`] with explicit simulation settings (friction grid, solver).
///
/// # Errors
/// [`SimError::Invalid`] for invalid properties, settings, pushes, duration or step;
/// [`SimError::Diverged`] when the motion leaves what the simulator resolves.
pub fn simulate_pushes_with(
    props: &ObjectProperties,
    start_pose: [f64; 3],
    pushes: &[Push],
    duration_s: f64,
    physics_dt: f64,
    settings: BodySettings,
) -> Result<Vec<PushSample>, SimError> {
    if !(duration_s.is_finite() && duration_s >= 0.0) {
        return Err(SimError::Invalid {
            key: "duration_s",
            reason: "must be finite and non-negative".into(),
        });
    }
    if !(physics_dt.is_finite() && physics_dt > 0.0 && physics_dt <= 1.0 / PUSH_SAMPLE_HZ) {
        return Err(SimError::Invalid {
            key: "physics_dt",
            reason: "must be positive and at most the 10 ms sample period".into(),
        });
    }
    for p in pushes {
        p.validate(props.size_m[0], props.size_m[1])?;
    }
    let mut body = ObjectBody::new(*props, start_pose, settings)?;
    let n_samples = (duration_s * PUSH_SAMPLE_HZ + 1e-9).floor() as usize;
    let mut out = Vec::with_capacity(n_samples + 1);
    let mut applied: Vec<AppliedForce> = Vec::with_capacity(pushes.len());
    let (l, w) = (props.size_m[0], props.size_m[1]);
    let mut t = 0.0;
    out.push(sample(0.0, &body));
    for k in 1..=n_samples {
        let t_k = k as f64 / PUSH_SAMPLE_HZ;
        while t < t_k - 1e-12 {
            let h = physics_dt.min(t_k - t);
            let yaw = body.q()[2];
            applied.clear();
            applied.extend(pushes.iter().map(|p| AppliedForce {
                point_body: p.point_body(l, w),
                force_world: p.force_world(t, yaw),
            }));
            body.step(h, &applied, [0.0; 3]);
            t += h;
            let (q, v) = (body.q(), body.qdot());
            if !q.iter().chain(&v).all(|x| x.is_finite()) {
                return Err(SimError::Diverged {
                    t,
                    reason: "its state is no longer finite".into(),
                });
            }
            if v[2].abs() * h > MAX_TURN_PER_STEP_RAD {
                return Err(SimError::Diverged {
                    t,
                    reason: format!(
                        "it spins at {:.3e} rad/s, so one physics step of {h} s turns it {:.3} rad, more than the {MAX_TURN_PER_STEP_RAD} rad the pushes' directions can follow: the pushes are far too strong for this object (pushes.force_n against object.mass_kg), or sim.physics_dt_s too long",
                        v[2].abs(),
                        v[2].abs() * h
                    ),
                });
            }
        }
        t = t_k;
        out.push(sample(t_k, &body));
    }
    Ok(out)
}
