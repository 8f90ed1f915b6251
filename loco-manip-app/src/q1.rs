//! The benchmark instance Q1 of `BENCHMARKS.md`: one loco-manipulation MPC solve of an Aliengo
//! trotting forward at 0.3 m/s while pushing 30 N along world `x`.

use crate::controller::srb::{GRAVITY_STATE, PUSH_STATE};
use crate::controller::{LocoMpcProblem, LocoMpcSettings, SrbModel};

/// Gravity used by the controller models (m/s^2).
pub const G: f64 = 9.81;

/// Q1's settings and problem, exactly as `BENCHMARKS.md` defines them.
pub fn q1_problem() -> (LocoMpcSettings, LocoMpcProblem) {
    let settings = LocoMpcSettings {
        horizon: 10,
        dt_s: 0.05,
        weights: LocoMpcSettings::published_weights(),
        alpha: 4e-5,
        mu: 0.2,
        f_max_n: 350.0,
    };
    let model = SrbModel {
        mass_kg: 20.0,
        inertia_body: [0.0875, 1.293, 1.338],
    };
    let mut problem = LocoMpcProblem::new(model, settings.horizon);
    problem.x0[5] = 0.35;
    problem.x0[GRAVITY_STATE] = -G;
    problem.x0[PUSH_STATE] = -30.0 / 20.0;
    let (hx, hy, h) = (0.2399, 0.051, 0.35);
    problem.feet = [[hx, -hy, -h], [hx, hy, -h], [-hx, -hy, -h], [-hx, hy, -h]];
    for k in 0..settings.horizon {
        // FR and RL in stance for steps 0-4, FL and RR for 5-9.
        let first = k < 5;
        problem.contact[k] = [first, !first, !first, first];
        let r = &mut problem.x_ref[k];
        r[3] = 0.3 * k as f64 * settings.dt_s;
        r[5] = 0.35;
        r[9] = 0.3;
    }
    (settings, problem)
}
