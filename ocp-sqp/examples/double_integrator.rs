//! The README's example as a program: a user's own problem (a double integrator parked at the
//! origin under a force limit), defined once generically and solved with `ocp-sqp`.
//! `cargo run --release -p ocp-sqp --example double_integrator`
use ocp_core::*;
use ocp_sqp::*;

struct DoubleIntegrator; // x = [position, velocity], u = [force]
impl DynamicsFn for DoubleIntegrator {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn n_params(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = x[1];
        xdot[1] = u[0] / ctx.params[0]; // mass from the parameters
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut problem = OcpProblem::new(AutoDiff(DoubleIntegrator));
    problem.parameters = vec![2.0];
    problem.add_stage_cost(
        "effort",
        QuadraticTrackingCost::diagonal(&[1.0, 0.1], &[0.01])?,
    )?;
    problem.add_terminal_cost(
        "park",
        QuadraticTrackingCost::diagonal(&[100.0, 100.0], &[])?,
    )?;
    problem.add_soft_constraint(
        "force",
        BoxConstraint::new(2, 1, &[(BoundTarget::Input(0), -1.0, 1.0)])?,
        RelaxedBarrier::new(0.1, 0.01)?,
    )?;
    let mut solver = SqpSolver::new(problem, SqpSettings::default().with_horizon(40, 0.1))?;
    let report = solver.solve(0.0, &[1.0, 0.0])?;
    println!(
        "{:?} in {} iterations; worst force margin {}",
        report.status, report.iterations, report.constraints[0].min_value
    );
    Ok(())
}
