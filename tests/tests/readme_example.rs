//! The README's example, kept as a test: a user's own problem (a double integrator parking
//! at the origin under a force limit), defined once generically and solved with ocp-sqp.

use ocp_core::*;
use ocp_sqp::*;

/// Double integrator: `x = [position, velocity]`, `u = [force]`, mass from the parameters.
struct DoubleIntegrator;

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
        xdot[1] = u[0] / ctx.params[0];
    }
}

#[test]
fn readme_example_parks_the_double_integrator() {
    let mut problem = OcpProblem::new(AutoDiff(DoubleIntegrator));
    problem.parameters = vec![2.0]; // mass, kg
    problem
        .add_stage_cost(
            "effort",
            QuadraticTrackingCost::diagonal(&[1.0, 0.1], &[0.01]).unwrap(),
        )
        .unwrap();
    problem
        .add_terminal_cost(
            "park",
            QuadraticTrackingCost::diagonal(&[100.0, 100.0], &[]).unwrap(),
        )
        .unwrap();
    problem
        .add_soft_constraint(
            "force",
            BoxConstraint::new(2, 1, &[(BoundTarget::Input(0), -1.0, 1.0)]).unwrap(),
            RelaxedBarrier::new(0.1, 0.01).unwrap(),
        )
        .unwrap();
    let mut solver = SqpSolver::new(problem, SqpSettings::default().with_horizon(40, 0.1)).unwrap();
    let report = solver.solve(0.0, &[1.0, 0.0]).unwrap();
    assert_eq!(report.status, SqpStatus::Converged);
    let force = &report.constraints[0];
    assert!(force.min_value > 0.0, "force limit respected: {force:?}");
    let xn = &solver.states()[40];
    assert!(xn[0].abs() < 0.05 && xn[1].abs() < 0.05, "parked: {xn:?}");
}

#[test]
fn readme_example_without_its_parameter_is_refused_by_name() {
    // The dynamics declare the one parameter they read; forgetting to set it is an error at
    // set-up that names the term, not an index out of bounds inside the model.
    let problem = OcpProblem::new(AutoDiff(DoubleIntegrator));
    let err = SqpSolver::new(problem, SqpSettings::default().with_horizon(40, 0.1))
        .err()
        .expect("refused");
    assert!(err.to_string().contains("'dynamics' reads 1"), "{err}");
}
