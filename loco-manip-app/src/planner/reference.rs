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
        if s <= t_cruise {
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

    /// Fills the samples at `t0 + k dt`, `k = 0..=n`: state `[q_ref, qdot_ref, d_ref]` with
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
        let nx = 6 + nr;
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
            row[6..].copy_from_slice(&d_prev[k * nr..(k + 1) * nr]);
        }
        (&self.times, &self.states)
    }
}
