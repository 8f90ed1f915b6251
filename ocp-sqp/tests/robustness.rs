//! Bad problems and bad input: errors or failure statuses, never a panic or NaN output.

mod common;
use common::*;
use ocp_core::*;
use ocp_sqp::*;

/// Dynamics that return NaN when the state leaves `|x| < limit` (a user bug, e.g. sqrt of a
/// negative number), or at every call when the parameter says so.
struct Fragile {
    limit: f64,
}
impl DynamicsFn for Fragile {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let poison = ctx.params.first().copied().unwrap_or(0.0);
        xdot[0] = u[0]
            + (-(x[0] * x[0]) + self.limit * self.limit).sqrt() * 0.0
            + D::from(poison) * f64::NAN;
        if poison == 0.0 {
            xdot[0] = u[0] + (-(x[0] * x[0]) + self.limit * self.limit).sqrt() * 1e-3;
        }
    }
}

fn fragile_problem() -> OcpProblem {
    let mut p = OcpProblem::new(AutoDiff(Fragile { limit: 2.0 }));
    p.parameters = vec![0.0];
    p.reference = ReferenceTrajectory::constant(&[5.0], &[0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0], &[0.01]).unwrap(),
    )
    .unwrap();
    p
}

fn all_finite(solver: &SqpSolver) -> bool {
    solver
        .states()
        .iter()
        .chain(solver.inputs())
        .all(|v| v.iter().all(|x| x.is_finite()))
}

#[test]
fn nan_from_user_dynamics_is_a_numerical_failure_with_a_finite_iterate() {
    let mut solver = SqpSolver::new(
        fragile_problem(),
        SqpSettings::default().with_horizon(10, 0.1),
    )
    .unwrap();
    solver.problem_mut().parameters[0] = 1.0; // NaN everywhere
    let report = solver.solve(0.0, &[0.0]).unwrap().clone();
    assert_eq!(report.status, SqpStatus::NumericalFailure);
    let f = report.failure.expect("failure location");
    assert_eq!((f.node, f.what), (0, "dynamics"));
    assert!(all_finite(&solver));
}

#[test]
fn nan_met_along_the_way_is_survived() {
    // The reference pulls x to 5, but the dynamics are NaN beyond |x| = 2: the line search
    // must refuse steps into the NaN region and the iterate stays finite.
    let mut solver = SqpSolver::new(
        fragile_problem(),
        SqpSettings::default().with_horizon(10, 0.1),
    )
    .unwrap();
    let report = solver.solve(0.0, &[0.0]).unwrap().clone();
    assert_ne!(report.status, SqpStatus::Converged);
    assert!(all_finite(&solver), "{report:?}");
    assert!(report.objective.is_finite());
}

#[test]
fn misuse_is_an_error_not_a_panic() {
    // Mismatched term dimensions at set-up.
    let mut p = OcpProblem::new(AutoDiff(CartPole::default()));
    let e = p
        .add_stage_cost(
            "bad",
            QuadraticTrackingCost::diagonal(&[1.0, 1.0], &[0.1]).unwrap(),
        )
        .err()
        .unwrap();
    assert!(
        matches!(
            e,
            OcpError::DimensionMismatch {
                what: "nx",
                expected: 4,
                found: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(p
        .add_soft_constraint(
            "box",
            BoxConstraint::new(4, 2, &[(BoundTarget::Input(1), -1.0, 1.0)]).unwrap(),
            SquaredHinge::new(1.0).unwrap()
        )
        .is_err());
    // A reference of the wrong size.
    p.reference = ReferenceTrajectory::constant(&[0.0; 3], &[0.0]).unwrap();
    assert!(matches!(
        SqpSolver::new(p, SqpSettings::default()),
        Err(SqpError::Problem(_))
    ));
    // Bad settings.
    let p = OcpProblem::new(AutoDiff(CartPole::default()));
    let bad = SqpSettings {
        dt: -0.1,
        ..Default::default()
    };
    assert!(matches!(SqpSolver::new(p, bad), Err(SqpError::Settings(_))));
    // Bad x0 and guesses.
    let mut solver = SqpSolver::new(
        OcpProblem::new(AutoDiff(CartPole::default())),
        SqpSettings::default().with_horizon(5, 0.1),
    )
    .unwrap();
    assert!(matches!(
        solver.solve(0.0, &[0.0; 3]),
        Err(SqpError::DimensionMismatch { what: "x0", .. })
    ));
    assert!(matches!(
        solver.solve(0.0, &[0.0, f64::NAN, 0.0, 0.0]),
        Err(SqpError::NonFinite {
            what: "x0",
            index: 1
        })
    ));
    assert!(solver.set_state_guess(9, &[0.0; 4]).is_err());
    assert!(solver.set_input_guess(0, &[f64::INFINITY]).is_err());
    // A structural setting changed.
    solver.settings_mut().horizon_nodes = 7;
    assert!(matches!(
        solver.solve(0.0, &[0.0; 4]),
        Err(SqpError::StructureChanged(_))
    ));
}

#[test]
fn mpc_keeps_the_previous_plan_when_a_tick_fails() {
    let mut solver = SqpSolver::new(
        fragile_problem(),
        SqpSettings::default().with_horizon(10, 0.1),
    )
    .unwrap();
    solver.problem_mut().reference = ReferenceTrajectory::constant(&[1.0], &[0.0]).unwrap();
    let mut mpc = Mpc::new(
        solver,
        MpcSettings {
            iterations_per_tick: 3,
            ..Default::default()
        },
    );
    let tick = mpc.tick(0.0, &[0.0]).unwrap();
    assert!(!tick.kept_previous_plan);
    let plan = mpc.plan().clone();
    assert!(plan.states.iter().all(|x| x[0].is_finite()));
    mpc.solver_mut().problem_mut().parameters[0] = 1.0; // the model breaks
    let tick = mpc.tick(0.1, &[0.1]).unwrap();
    assert_eq!(tick.status, SqpStatus::NumericalFailure);
    assert!(tick.kept_previous_plan);
    assert_eq!(mpc.plan(), &plan, "the failed tick must not touch the plan");
    // Recovery: the next good tick plans again from the shifted warm start.
    mpc.solver_mut().problem_mut().parameters[0] = 0.0;
    let tick = mpc.tick(0.2, &[0.2]).unwrap();
    assert!(!tick.kept_previous_plan);
    assert_eq!(mpc.plan().t0, 0.2);
}
