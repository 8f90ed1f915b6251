//! A unicycle reaching a goal around circular obstacles, each kept clear by a relaxed-barrier
//! penalty on its signed distance: a problem whose penalised constraints are far from linear.
//!
//! Run: `cargo run --release -p ocp-sqp --example unicycle` (writes `unicycle.svg`).

#[path = "support/svg.rs"]
mod svg;

use ocp_core::*;
use ocp_sqp::*;

/// `x = [px, py, heading]`, `u = [speed, turn rate]`.
pub struct Unicycle;

impl DynamicsFn for Unicycle {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = u[0] * x[2].cos();
        xdot[1] = u[0] * x[2].sin();
        xdot[2] = u[1];
    }
}

/// Clearance `|p - o_j| - r_j` to every obstacle; obstacles come from the problem's parameters
/// (`[ox, oy, r]` per obstacle), so they can move between solves without a rebuild.
pub struct Clearance {
    pub obstacles: usize,
}

impl ConstraintFn for Clearance {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        self.obstacles
    }
    /// Reads `[ox, oy, r]` for each obstacle: the solver checks the parameters are that long.
    fn n_params(&self) -> usize {
        3 * self.obstacles
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        for (j, hj) in h.iter_mut().enumerate() {
            let o = &ctx.params[3 * j..3 * j + 3];
            let dx = x[0] - o[0];
            let dy = x[1] - o[1];
            *hj = (dx * dx + dy * dy).sqrt() - o[2];
        }
    }
}

/// Obstacles `[x, y, radius]`.
pub const OBSTACLES: [[f64; 3]; 3] = [[1.5, 0.3, 0.5], [3.0, -0.45, 0.45], [3.6, 0.8, 0.35]];

/// The problem, its settings and the initial state.
pub fn build(hessian: HessianMode) -> (OcpProblem, SqpSettings, Vec<f64>) {
    let mut problem = OcpProblem::new(AutoDiff(Unicycle));
    problem.parameters = OBSTACLES.iter().flatten().copied().collect();
    problem.reference = ReferenceTrajectory::constant(&[5.0, 0.0, 0.0], &[0.0, 0.0]).unwrap();
    problem
        .add_stage_cost(
            "effort",
            QuadraticTrackingCost::diagonal(&[0.01, 0.01, 0.0], &[0.1, 0.05]).unwrap(),
        )
        .unwrap();
    problem
        .add_terminal_cost(
            "goal",
            QuadraticTrackingCost::terminal(nalgebra::DMatrix::from_diagonal(
                &nalgebra::DVector::from_row_slice(&[50.0, 50.0, 5.0]),
            ))
            .unwrap(),
        )
        .unwrap();
    problem
        .add_soft_constraint(
            "clearance",
            AutoDiff(Clearance {
                obstacles: OBSTACLES.len(),
            }),
            RelaxedBarrier::new(0.05, 0.02).unwrap(),
        )
        .unwrap();
    problem
        .add_soft_constraint(
            "input_bounds",
            BoxConstraint::new(
                3,
                2,
                &[
                    (BoundTarget::Input(0), -0.2, 1.5),
                    (BoundTarget::Input(1), -1.5, 1.5),
                ],
            )
            .unwrap(),
            RelaxedBarrier::new(0.05, 0.02).unwrap(),
        )
        .unwrap();
    let settings = SqpSettings::default()
        .with_horizon(60, 0.1)
        .with_hessian(hessian)
        .with_max_iterations(200);
    (problem, settings, vec![0.0, 0.0, 0.0])
}

#[allow(dead_code)]
fn main() {
    let mut paths = Vec::new();
    for hessian in [
        HessianMode::GaussNewton,
        HessianMode::Exact,
        HessianMode::ExactObjective,
    ] {
        let (problem, settings, x0) = build(hessian);
        let mut solver = SqpSolver::new(problem, settings).expect("valid problem");
        let report = solver.solve(0.0, &x0).expect("valid input").clone();
        let clearance = &report.constraints[0];
        println!(
            "{hessian:?}: {:?} after {} iterations, objective {:.6}, KKT residual {:.1e}, defect {:.1e}, final position ({:.3}, {:.3}), min clearance {:.3} m at node {}, {:.2} ms (linearisation {:.2}, LQ {:.2}, line search {:.2})",
            report.status,
            report.iterations,
            report.objective,
            report.kkt_residual,
            report.defect,
            solver.states()[60][0],
            solver.states()[60][1],
            clearance.min_value,
            clearance.node,
            report.timings.total.as_secs_f64() * 1e3,
            report.timings.linearization.as_secs_f64() * 1e3,
            report.timings.lq_solve.as_secs_f64() * 1e3,
            report.timings.line_search.as_secs_f64() * 1e3,
        );
        paths.push(
            solver
                .states()
                .iter()
                .map(|x| (x[0], x[1]))
                .collect::<Vec<_>>(),
        );
    }
    let series = [
        svg::Series {
            points: paths[0].clone(),
            color: "#1f77b4",
            label: "Gauss-Newton",
        },
        svg::Series {
            points: paths[1].clone(),
            color: "#ff7f0e",
            label: "exact Hessian",
        },
    ];
    let circles: Vec<svg::Circle> = OBSTACLES
        .iter()
        .map(|o| svg::Circle {
            center: (o[0], o[1]),
            radius: o[2],
        })
        .collect();
    svg::save(
        "unicycle.svg",
        svg::plot(
            "Unicycle around obstacles (x, y in m)",
            &series,
            &circles,
            true,
        ),
    );
}
