//! The reference generator (eq. 18, SPEC 3.6).

use std::f64::consts::PI;

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// Whether the position reference holds the current position near the goal (with hysteresis):
/// it starts holding once the object is within `fraction * tolerance` of the goal position and
/// stops once it leaves `tolerance`; `fraction = 0` never holds.
///
/// The team can only push: a position reference that keeps pulling to the exact goal point
/// asks for a push the team may not have (a return along `-x` with no robot on the `+x` face),
/// and the position cost then forbids the turning pushes the yaw still needs.
pub fn goal_hold(holding: bool, distance: f64, tolerance: f64, fraction: f64) -> bool {
    if fraction <= 0.0 || distance > tolerance {
        false
    } else {
        holding || distance <= fraction * tolerance
    }
}

/// Straight-line reference from the current pose to the goal at the average speeds, sampled on
/// the planner's nodes; storage reused between ticks.
#[derive(Debug, Clone)]
pub struct ReferenceGenerator {
    /// Average translational speed (m/s).
    pub v_avg: f64,
    /// Average yaw rate (rad/s).
    pub omega_avg: f64,
    /// Approach speed (m/s, and rad/s for yaw) the reference velocity keeps after the pose
    /// reference has arrived, while the object is still outside the goal tolerance: the
    /// remedy of SPEC 3.6. The friction feed-forward of the prediction model rides on the
    /// reference velocity; without a floor it vanishes once the reference stops at the goal,
    /// and the plan expects to coast the last centimetres that Coulomb friction does not
    /// allow. Zero disables it.
    pub approach_speed: f64,
    /// Deceleration (m/s^2) of the position reference over its last stretch: it slows from
    /// the cruise speed to the approach speed on arriving instead of stopping from cruise
    /// speed at the goal. A team that can only push cannot brake an object that overshoots
    /// (docs/planner.md); zero gives the paper's constant-speed reference (eq. 18).
    pub approach_deceleration: f64,
    /// A waypoint the position reference passes through on its way to the goal (set per tick
    /// by the router, `None` for the paper's straight line).
    pub via: Option<[f64; 2]>,
    /// Whether the planner's state holds the contact points' sliding speeds after the contact
    /// coordinates (a contact lag, `ObjectModel::contact_lag_s`): their reference is zero.
    pub contact_speeds: bool,
    times: Vec<f64>,
    states: Vec<f64>,
}

impl ReferenceGenerator {
    /// A generator; buffers grow on the first call and are reused after.
    pub fn new(v_avg: f64, omega_avg: f64, approach_speed: f64) -> Self {
        Self {
            v_avg,
            omega_avg,
            approach_speed,
            approach_deceleration: 0.0,
            via: None,
            contact_speeds: false,
            times: Vec::new(),
            states: Vec::new(),
        }
    }

    /// Time to arrival `t_avg` from `q0` to `goal`.
    pub fn arrival_time(&self, q0: [f64; 3], goal: [f64; 3]) -> f64 {
        let dist = (goal[0] - q0[0]).hypot(goal[1] - q0[1]);
        let dyaw = wrap_angle(goal[2] - q0[2]).abs();
        (dist / self.v_avg).max(dyaw / self.omega_avg)
    }

    /// The reference pose and velocity at horizon time `s` from `q0`.
    pub fn sample(&self, q0: [f64; 3], goal: [f64; 3], t_avg: f64, s: f64) -> ([f64; 3], [f64; 3]) {
        let delta = [
            goal[0] - q0[0],
            goal[1] - q0[1],
            wrap_angle(goal[2] - q0[2]),
        ];
        if t_avg <= 0.0 {
            return (
                [q0[0] + delta[0], q0[1] + delta[1], q0[2] + delta[2]],
                [0.0; 3],
            );
        }
        let w = (s / t_avg).min(1.0);
        let mut q: [f64; 3] = std::array::from_fn(|i| q0[i] + w * delta[i]);
        let mut v: [f64; 3] = if s < t_avg {
            std::array::from_fn(|i| delta[i] / t_avg)
        } else {
            [0.0; 3]
        };
        let len = delta[0].hypot(delta[1]);
        if self.approach_deceleration > 0.0 && len > 0.0 {
            let (sigma, speed) = self.progress(len, len / t_avg, s);
            for i in 0..2 {
                q[i] = q0[i] + sigma / len * delta[i];
                v[i] = speed / len * delta[i];
            }
        }
        (q, v)
    }

    /// Distance travelled and speed at horizon time `s` along a path of length `len` by the
    /// braking profile: cruise at `cruise`, then decelerate at `approach_deceleration` so that
    /// the speed is the approach speed (at most `cruise`) at the end, where it stops.
    fn progress(&self, len: f64, cruise: f64, s: f64) -> (f64, f64) {
        let a = self.approach_deceleration;
        let v_end = self.approach_speed.min(cruise);
        let brake_len = (cruise * cruise - v_end * v_end) / (2.0 * a);
        // Speed now: cruise, or already on the braking stretch.
        let (cruise_len, v0) = if len > brake_len {
            (len - brake_len, cruise)
        } else {
            (0.0, (v_end * v_end + 2.0 * a * len).sqrt())
        };
        let t_cruise = if cruise > 0.0 {
            cruise_len / cruise
        } else {
            0.0
        };
        if cruise_len > 0.0 && s <= t_cruise {
            return (cruise * s, cruise);
        }
        let tb = s - t_cruise;
        let t_brake = (v0 - v_end) / a;
        if tb < t_brake {
            (cruise_len + v0 * tb - 0.5 * a * tb * tb, v0 - a * tb)
        } else {
            (len, 0.0)
        }
    }

    /// Arrival time along `q0 -> via -> goal`.
    fn arrival_time_via(&self, q0: [f64; 3], via: [f64; 2], goal: [f64; 3]) -> f64 {
        let len =
            (via[0] - q0[0]).hypot(via[1] - q0[1]) + (goal[0] - via[0]).hypot(goal[1] - via[1]);
        let dyaw = wrap_angle(goal[2] - q0[2]).abs();
        (len / self.v_avg).max(dyaw / self.omega_avg)
    }

    /// Pose and velocity at horizon time `s` along `q0 -> via -> goal` at constant speed.
    fn sample_via(
        &self,
        q0: [f64; 3],
        via: [f64; 2],
        goal: [f64; 3],
        t_avg: f64,
        s: f64,
    ) -> ([f64; 3], [f64; 3]) {
        let l1 = (via[0] - q0[0]).hypot(via[1] - q0[1]);
        let l2 = (goal[0] - via[0]).hypot(goal[1] - via[1]);
        let total = l1 + l2;
        let dyaw = wrap_angle(goal[2] - q0[2]);
        if t_avg <= 0.0 || total <= 0.0 {
            return self.sample(q0, goal, t_avg, s);
        }
        let cruise = total / t_avg;
        let (sigma, speed) = if self.approach_deceleration > 0.0 {
            self.progress(total, cruise, s)
        } else {
            ((cruise * s).min(total), cruise)
        };
        let (p, dir) = if sigma < l1 {
            let dir = [(via[0] - q0[0]) / l1, (via[1] - q0[1]) / l1];
            ([q0[0] + dir[0] * sigma, q0[1] + dir[1] * sigma], dir)
        } else {
            let dir = if l2 > 0.0 {
                [(goal[0] - via[0]) / l2, (goal[1] - via[1]) / l2]
            } else {
                [0.0, 0.0]
            };
            (
                [
                    via[0] + dir[0] * (sigma - l1),
                    via[1] + dir[1] * (sigma - l1),
                ],
                dir,
            )
        };
        let w = (s / t_avg).min(1.0);
        let (vx, vy) = if self.approach_deceleration > 0.0 || s < t_avg {
            (speed * dir[0], speed * dir[1])
        } else {
            (0.0, 0.0)
        };
        let v = [vx, vy, if s < t_avg { dyaw / t_avg } else { 0.0 }];
        ([p[0], p[1], q0[2] + w * dyaw], v)
    }

    /// The samples of the last fill: `(times, states)`.
    pub fn samples(&self) -> (&[f64], &[f64]) {
        (&self.times, &self.states)
    }

    /// Raises the reference velocity to the approach speed toward the goal where it is slower.
    fn approach_floor(&self, q0: [f64; 3], goal: [f64; 3], outside: [bool; 2], v: &mut [f64; 3]) {
        let (dx, dy) = (goal[0] - q0[0], goal[1] - q0[1]);
        let dist = dx.hypot(dy);
        if outside[0] && dist > 0.0 && v[0].hypot(v[1]) < self.approach_speed {
            v[0] = self.approach_speed * dx / dist;
            v[1] = self.approach_speed * dy / dist;
        }
        let dyaw = wrap_angle(goal[2] - q0[2]);
        if outside[1] && dyaw != 0.0 && v[2].abs() < self.approach_speed {
            v[2] = self.approach_speed * dyaw.signum();
        }
    }

    /// Fills the samples at `t0 + k dt`, `k = 0..=n`: state `[q_ref, qdot_ref, d_ref]` (and
    /// zero sliding speeds with [`ReferenceGenerator::contact_speeds`]) with
    /// `d_ref` given per node by `d_prev` (`n + 1` rows of `n_r` values). `outside` says, per
    /// position and yaw, whether the object is still outside the goal tolerance (the
    /// approach-speed floor applies then). Returns `(times, states)` for
    /// `ReferenceTrajectory::set`.
    pub fn fill(
        &mut self,
        t0: f64,
        dt: f64,
        n: usize,
        q0: [f64; 3],
        goal: [f64; 3],
        d_prev: &[f64],
        outside: [bool; 2],
    ) -> (&[f64], &[f64]) {
        let nr = d_prev.len() / (n + 1);
        let nx = if self.contact_speeds {
            6 + 2 * nr
        } else {
            6 + nr
        };
        self.times.resize(n + 1, 0.0);
        self.states.resize((n + 1) * nx, 0.0);
        let t_avg = match self.via {
            Some(w) => self.arrival_time_via(q0, w, goal),
            None => self.arrival_time(q0, goal),
        };
        for k in 0..=n {
            let s = k as f64 * dt;
            self.times[k] = t0 + s;
            let (q, mut v) = match self.via {
                Some(w) => self.sample_via(q0, w, goal, t_avg, s),
                None => self.sample(q0, goal, t_avg, s),
            };
            if self.approach_speed > 0.0 {
                self.approach_floor(q0, goal, outside, &mut v);
            }
            let row = &mut self.states[k * nx..(k + 1) * nx];
            row[..3].copy_from_slice(&q);
            row[3..6].copy_from_slice(&v);
            row[6..6 + nr].copy_from_slice(&d_prev[k * nr..(k + 1) * nr]);
            row[6 + nr..].fill(0.0);
        }
        (&self.times, &self.states)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOAL: [f64; 3] = [5.0, 5.0, 0.0];

    #[test]
    fn goal_hold_has_hysteresis() {
        // Outside the tolerance: never.
        assert!(!goal_hold(true, 0.11, 0.1, 0.8));
        // Between the fraction and the tolerance: keeps the previous state.
        assert!(!goal_hold(false, 0.09, 0.1, 0.8));
        assert!(goal_hold(true, 0.09, 0.1, 0.8));
        // Inside the fraction: holds.
        assert!(goal_hold(false, 0.07, 0.1, 0.8));
        // Switched off.
        assert!(!goal_hold(true, 0.0, 0.1, 0.0));
    }

    #[test]
    fn without_deceleration_the_reference_is_eq_18() {
        let g = ReferenceGenerator::new(0.5, 0.8, 0.0);
        let q0 = [0.0, 0.0, 0.3];
        let t_avg = g.arrival_time(q0, GOAL);
        assert!((t_avg - 50f64.sqrt() / 0.5).abs() < 1e-12);
        let (q, v) = g.sample(q0, GOAL, t_avg, 0.25 * t_avg);
        assert!((q[0] - 1.25).abs() < 1e-12 && (q[1] - 1.25).abs() < 1e-12);
        assert!((q[2] - 0.225).abs() < 1e-12);
        assert!((v[0].hypot(v[1]) - 0.5).abs() < 1e-12);
        let (q, v) = g.sample(q0, GOAL, t_avg, 2.0 * t_avg);
        assert!((0..3).all(|i| (q[i] - GOAL[i]).abs() < 1e-12));
        assert_eq!(v, [0.0; 3]);
    }

    /// Along the braking profile: velocity is the derivative of the position, the speed never
    /// rises, the deceleration never exceeds the setting, the reference arrives at the goal at
    /// the approach speed and stays there.
    fn check_profile(
        g: &ReferenceGenerator,
        q0: [f64; 3],
        sample: impl Fn(f64) -> ([f64; 3], [f64; 3]),
    ) {
        let h = 1e-6;
        let mut last_speed = f64::INFINITY;
        let mut arrival = None;
        let mut s = 0.0;
        while s < 40.0 {
            let (q, v) = sample(s);
            let (qp, _) = sample(s + h);
            let (qm, _) = sample((s - h).max(0.0));
            let span = s + h - (s - h).max(0.0);
            for i in 0..2 {
                let fd = (qp[i] - qm[i]) / span;
                assert!(
                    (fd - v[i]).abs() < 1e-5,
                    "s = {s}: dq/ds {fd} vs v {}",
                    v[i]
                );
            }
            let speed = v[0].hypot(v[1]);
            assert!(speed <= last_speed + 1e-9, "speed rose at s = {s}");
            if s > 0.0 && speed > 0.0 {
                let (_, vp) = sample(s + 1e-3);
                let decel = (speed - vp[0].hypot(vp[1])) / 1e-3;
                assert!(decel <= g.approach_deceleration + 1e-6, "s = {s}: {decel}");
            }
            if speed == 0.0 && arrival.is_none() {
                arrival = Some(s);
                let dist = (q[0] - GOAL[0]).hypot(q[1] - GOAL[1]);
                assert!(dist < 1e-9, "stopped {dist} m from the goal");
                // The arrival instant by bisection on the last sampling interval.
                let (mut lo, mut hi) = ((s - 0.01f64).max(0.0), s);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    let (_, vm) = sample(mid);
                    if vm[0].hypot(vm[1]) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let (_, v_before) = sample(lo);
                let arrival_speed = v_before[0].hypot(v_before[1]);
                assert!((arrival_speed - g.approach_speed).abs() < 1e-3);
            }
            if arrival.is_some() {
                assert!(speed == 0.0 && (q[0] - GOAL[0]).abs() < 1e-9);
            }
            last_speed = speed;
            s += 0.01;
        }
        assert!(arrival.is_some(), "never arrived from {q0:?}");
    }

    #[test]
    fn the_braking_reference_is_smooth_and_arrives_at_the_approach_speed() {
        let mut g = ReferenceGenerator::new(0.5, 0.8, 0.15);
        g.approach_deceleration = 0.4;
        // Far away: cruise at v_avg first.
        let far = [0.0, 0.0, 0.0];
        let t_avg = g.arrival_time(far, GOAL);
        let (_, v) = g.sample(far, GOAL, t_avg, 0.0);
        assert!((v[0].hypot(v[1]) - 0.5).abs() < 1e-12);
        check_profile(&g, far, |s| g.sample(far, GOAL, t_avg, s));
        // Inside the braking stretch (0.28 m here): already slower than cruise.
        let near = [4.9, 4.95, 0.0];
        let t_near = g.arrival_time(near, GOAL);
        let (_, v) = g.sample(near, GOAL, t_near, 0.0);
        let dist = 0.1f64.hypot(0.05);
        let expected = (0.15f64 * 0.15 + 2.0 * 0.4 * dist).sqrt();
        assert!((v[0].hypot(v[1]) - expected).abs() < 1e-12);
        check_profile(&g, near, |s| g.sample(near, GOAL, t_near, s));
        // Through a waypoint.
        let mut gv = g.clone();
        gv.via = Some([3.0, 1.0]);
        let t_via = gv.arrival_time_via(far, [3.0, 1.0], GOAL);
        check_profile(&gv, far, |s| gv.sample_via(far, [3.0, 1.0], GOAL, t_via, s));
        let passes = (0..4000).any(|k| {
            let (q, _) = gv.sample_via(far, [3.0, 1.0], GOAL, t_via, k as f64 * 0.01);
            (q[0] - 3.0).hypot(q[1] - 1.0) < 0.01
        });
        assert!(passes, "the routed reference misses its waypoint");
    }
}
