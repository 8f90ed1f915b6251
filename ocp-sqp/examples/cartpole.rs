//! Cart-pole swing-up with ocp-sqp: from hanging down to upright in 2.5 s, the cart kept on
//! its rail and the force bounded by relaxed barriers.
//!
//! Run: `cargo run --release -p ocp-sqp --example cartpole` (writes `cartpole.svg`).

#[path = "support/svg.rs"]
mod svg;

use ocp_core::*;
use ocp_sqp::*;
use std::f64::consts::PI;

/// Cart-pole: `x = [p, theta, pdot, thetadot]` (`theta = 0` hanging down), `u = [force]`.
pub struct CartPole {
    pub cart_mass: f64,
    pub pole_mass: f64,
    pub length: f64,
}

impl Default for CartPole {
    fn default() -> Self {
        Self {
            cart_mass: 1.0,
            pole_mass: 0.3,
            length: 0.5,
        }
    }
}

impl DynamicsFn for CartPole {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, 9.81);
        let (s, c) = (x[1].sin(), x[1].cos());
        let den = s * s * mp + mc;
        xdot[0] = x[2];
        xdot[1] = x[3];
        xdot[2] = (u[0] + s * mp * (x[3] * x[3] * l + c * g)) / den;
        xdot[3] = (-(u[0] * c) - c * s * x[3] * x[3] * (mp * l) - s * ((mc + mp) * g)) / (den * l);
    }
}

/// The swing-up problem, its settings and the initial state.
pub fn build(hessian: HessianMode) -> (OcpProblem, SqpSettings, Vec<f64>) {
    let mut problem = OcpProblem::new(AutoDiff(CartPole {
        cart_mass: 1.0,
        pole_mass: 0.3,
        length: 0.5,
    }));
    problem.reference = ReferenceTrajectory::constant(&[0.0, PI, 0.0, 0.0], &[0.0]).unwrap();
    problem
        .add_stage_cost(
            "track",
            QuadraticTrackingCost::diagonal(&[1.0, 2.0, 0.05, 0.05], &[0.01]).unwrap(),
        )
        .unwrap();
    problem
        .add_terminal_cost(
            "upright",
            QuadraticTrackingCost::terminal(nalgebra::DMatrix::from_diagonal(
                &nalgebra::DVector::from_row_slice(&[50.0, 200.0, 20.0, 20.0]),
            ))
            .unwrap(),
        )
        .unwrap();
    problem
        .add_soft_constraint(
            "limits",
            BoxConstraint::new(
                4,
                1,
                &[
                    (BoundTarget::Input(0), -15.0, 15.0),
                    (BoundTarget::State(0), -1.0, 1.0),
                ],
            )
            .unwrap(),
            RelaxedBarrier::new(0.05, 0.02).unwrap(),
        )
        .unwrap();
    let settings = SqpSettings::default()
        .with_horizon(50, 0.05)
        .with_hessian(hessian)
        .with_max_iterations(200);
    (problem, settings, vec![0.0; 4])
}

#[allow(dead_code)]
fn main() {
    for hessian in [HessianMode::GaussNewton, HessianMode::Exact] {
        let (problem, settings, x0) = build(hessian);
        let mut solver = SqpSolver::new(problem, settings).expect("valid problem");
        let report = solver.solve(0.0, &x0).expect("valid input").clone();
        let xn = &solver.states()[50];
        println!(
            "{hessian:?}: {:?} after {} iterations, objective {:.6}, KKT residual {:.1e}, defect {:.1e}, final theta {:.4} rad, worst bound {:.3} ({} at node {}), {:.2} ms (linearisation {:.2}, LQ {:.2}, line search {:.2})",
            report.status,
            report.iterations,
            report.objective,
            report.kkt_residual,
            report.defect,
            xn[1],
            report.worst_constraint().map_or(f64::NAN, |c| c.min_value),
            report.worst_constraint().map_or("-", |c| c.name.as_str()),
            report.worst_constraint().map_or(0, |c| c.node),
            report.timings.total.as_secs_f64() * 1e3,
            report.timings.linearization.as_secs_f64() * 1e3,
            report.timings.lq_solve.as_secs_f64() * 1e3,
            report.timings.line_search.as_secs_f64() * 1e3,
        );
        if hessian == HessianMode::Exact {
            let t = |k: usize| k as f64 * 0.05;
            let series = [
                svg::Series {
                    points: solver
                        .states()
                        .iter()
                        .enumerate()
                        .map(|(k, x)| (t(k), x[0]))
                        .collect(),
                    color: "#1f77b4",
                    label: "cart position (m)",
                },
                svg::Series {
                    points: solver
                        .states()
                        .iter()
                        .enumerate()
                        .map(|(k, x)| (t(k), x[1]))
                        .collect(),
                    color: "#d62728",
                    label: "pole angle (rad)",
                },
                svg::Series {
                    points: solver
                        .inputs()
                        .iter()
                        .enumerate()
                        .map(|(k, u)| (t(k), u[0] / 10.0))
                        .collect(),
                    color: "#2ca02c",
                    label: "force / 10 (N)",
                },
            ];
            svg::save(
                "cartpole.svg",
                svg::plot(
                    "Cart-pole swing-up (exact-Hessian SQP)",
                    &series,
                    &[],
                    false,
                ),
            );
        }
    }
}
