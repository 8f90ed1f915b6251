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
    times: Vec<f64>,
    states: Vec<f64>,
}

impl ReferenceGenerator {
    /// A generator; buffers grow on the first call and are reused after.
    pub fn new(v_avg: f64, omega_avg: f64) -> Self {
        Self {
            v_avg,
            omega_avg,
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
        let q = std::array::from_fn(|i| q0[i] + w * delta[i]);
        let v = if s < t_avg {
            std::array::from_fn(|i| delta[i] / t_avg)
        } else {
            [0.0; 3]
        };
        (q, v)
    }

    /// Fills the samples at `t0 + k dt`, `k = 0..=n`: state `[q_ref, qdot_ref, d_ref]` with
    /// `d_ref` given per node by `d_prev` (`n + 1` rows of `n_r` values). Returns
    /// `(times, states)` for `ReferenceTrajectory::set`.
    pub fn fill(
        &mut self,
        t0: f64,
        dt: f64,
        n: usize,
        q0: [f64; 3],
        goal: [f64; 3],
        d_prev: &[f64],
    ) -> (&[f64], &[f64]) {
        let nr = d_prev.len() / (n + 1);
        let nx = 6 + nr;
        self.times.resize(n + 1, 0.0);
        self.states.resize((n + 1) * nx, 0.0);
        let t_avg = self.arrival_time(q0, goal);
        for k in 0..=n {
            let s = k as f64 * dt;
            self.times[k] = t0 + s;
            let (q, v) = self.sample(q0, goal, t_avg, s);
            let row = &mut self.states[k * nx..(k + 1) * nx];
            row[..3].copy_from_slice(&q);
            row[3..6].copy_from_slice(&v);
            row[6..].copy_from_slice(&d_prev[k * nr..(k + 1) * nr]);
        }
        (&self.times, &self.states)
    }
}
