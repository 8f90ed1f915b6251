//! A planar quadrotor flies from rest at the origin to (4, 2) m in 4 s, past a round obstacle,
//! with rotor thrusts that may not leave `[0, T_max]`: the same problem with the thrust bounds
//! as a relaxed-barrier penalty and as a hard constraint (the Riccati interior-point QP).
//!
//! What it shows a user: a hard constraint next to soft ones (`add_hard_constraint`), the
//! report's per-term worst values for both kinds, and the price of each: a soft bound is
//! crossed or kept away from, a hard one is met exactly, at a few interior-point iterations per
//! SQP iteration. `T_max = 0.6 m g` per rotor is tight (hovering takes 0.5 m g), so the bound
//! is active while the quadrotor climbs.
//!
//! Run: `cargo run --release -p ocp-sqp --example quadrotor_hard_bounds`.

use ocp_core::*;
use ocp_sqp::*;

pub const MASS: f64 = 1.0;
pub const ARM: f64 = 0.2;
pub const INERTIA: f64 = 0.02;
pub const G: f64 = 9.81;
pub const T_MAX: f64 = 0.6 * MASS * G;
pub const HOVER: f64 = 0.5 * MASS * G;
/// Obstacle centre and radius (m).
pub const OBSTACLE: [f64; 3] = [2.0, 1.0, 0.5];

/// `x = [px, pz, theta, vx, vz, omega]`, `u = [left thrust, right thrust]` (N).
pub struct PlanarQuadrotor;

impl DynamicsFn for PlanarQuadrotor {
    fn nx(&self) -> usize {
        6
    }
    fn nu(&self) -> usize {
        2
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let thrust = u[0] + u[1];
        xdot[0] = x[3];
        xdot[1] = x[4];
        xdot[2] = x[5];
        xdot[3] = -(thrust * x[2].sin()) / MASS;
        xdot[4] = thrust * x[2].cos() / MASS - G;
        xdot[5] = (u[1] - u[0]) * (ARM / INERTIA);
    }
}

/// Clearance `|p - o| - r - 0.05 m` to the obstacle.
pub struct Clearance;

impl ConstraintFn for Clearance {
    fn nx(&self) -> usize {
        6
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        1
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        let (dx, dz) = (x[0] - OBSTACLE[0], x[1] - OBSTACLE[1]);
        h[0] = (dx * dx + dz * dz).sqrt() - OBSTACLE[2] - 0.05;
    }
}

fn problem(hard_thrust: bool) -> Result<OcpProblem, OcpError> {
    let goal = [4.0, 2.0, 0.0, 0.0, 0.0, 0.0];
    let mut p = OcpProblem::new(AutoDiff(PlanarQuadrotor));
    p.reference = ReferenceTrajectory::constant(&goal, &[HOVER, HOVER])?;
    p.add_stage_cost(
        "effort",
        QuadraticTrackingCost::diagonal(&[0.1; 6], &[0.05, 0.05])?,
    )?;
    p.add_terminal_cost(
        "goal",
        QuadraticTrackingCost::diagonal(&[200.0, 200.0, 50.0, 50.0, 50.0, 20.0], &[])?,
    )?;
    p.add_soft_constraint(
        "obstacle",
        AutoDiff(Clearance),
        RelaxedBarrier::new(0.05, 0.02)?,
    )?;
    let thrust = BoxConstraint::new(
        6,
        2,
        &[
            (BoundTarget::Input(0), 0.0, T_MAX),
            (BoundTarget::Input(1), 0.0, T_MAX),
        ],
    )?;
    if hard_thrust {
        p.add_hard_constraint("thrust", thrust)?;
    } else {
        p.add_soft_constraint("thrust", thrust, RelaxedBarrier::new(0.05, 0.02)?)?;
    }
    Ok(p)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for hard in [false, true] {
        let settings = SqpSettings::default()
            .with_horizon(40, 0.1)
            .with_hessian(HessianMode::Exact)
            .with_max_iterations(100);
        let mut solver = SqpSolver::new(problem(hard)?, settings)?;
        // Hover thrust everywhere as the first guess.
        for k in 0..40 {
            solver.set_input_guess(k, &[HOVER, HOVER])?;
        }
        let report = solver.solve(0.0, &[0.0; 6])?.clone();
        let largest = solver
            .inputs()
            .iter()
            .flat_map(|u| u.iter().copied())
            .fold(f64::NEG_INFINITY, f64::max);
        let end = solver.states().last().expect("a horizon");
        println!(
            "thrust bounds {}: {:?}{} in {} iterations ({} interior-point), {:.2} ms, objective {:.5}",
            if hard { "hard" } else { "soft" },
            report.status,
            report
                .converged_by
                .map(|c| format!(" ({c:?} test)"))
                .unwrap_or_default(),
            report.iterations,
            report.qp_iterations,
            report.timings.total.as_secs_f64() * 1e3,
            report.objective,
        );
        println!(
            "  largest thrust {largest:.4} N against T_max = {T_MAX:.4} N; end ({:.3}, {:.3}) m",
            end[0], end[1]
        );
        for c in report.constraints.iter().chain(&report.hard_constraints) {
            println!(
                "  least value of '{}': {:+.4} at node {}",
                c.name, c.min_value, c.node
            );
        }
        if let Some(f) = &report.failure {
            println!("  failure: {f}");
        }
    }
    Ok(())
}
