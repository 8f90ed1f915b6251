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

/// The fragile problem's MPC over 10 nodes of 0.1 s.
fn fragile_mpc(settings: MpcSettings) -> Mpc {
    let solver = SqpSolver::new(
        fragile_problem(),
        SqpSettings::default().with_horizon(10, 0.1),
    )
    .unwrap();
    Mpc::new(solver, settings)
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
    // The steps towards x = 5 shrink at the boundary until no step length is left: measured,
    // 8 accepted iterations, then a line search whose trials all failed (70 trials that met
    // NaN over the solve, the last at node 8).
    assert_eq!(report.status, SqpStatus::LineSearchFailed, "{report:?}");
    assert!(report.iterations > 0, "{report:?}");
    assert!(report.nonfinite_trials > 0, "{report:?}");
    let f = report
        .failure
        .as_ref()
        .expect("the trial's failure is located");
    assert_eq!(f.what, "dynamics", "{f:?}");
    assert!(all_finite(&solver), "{report:?}");
    assert!(report.objective.is_finite());
    // The kept iterate is inside the region where the dynamics are defined: every node within
    // |x| < 2 (measured, the largest is 1.99981), and the discretised step (RK4, whose
    // intermediate points must stay inside too) finite from every stage node.
    let dt = solver.settings().dt;
    let problem = solver.problem();
    let step_is_finite = |k: usize, x: f64, u: f64| {
        let ctx = StageContext {
            t: k as f64 * dt,
            k,
            dt,
            params: &problem.parameters,
            x_ref: &[],
            u_ref: &[],
            node_flow: None,
        };
        let mut next = [0.0];
        let mut buffers = DiscretizationBuffers::new(1, 1);
        discrete_step(
            problem.dynamics(),
            problem.integrator,
            &ctx,
            dt,
            &[x],
            &[u],
            &mut next,
            &mut buffers,
        );
        next[0].is_finite()
    };
    for (k, x) in solver.states().iter().enumerate() {
        assert!(x[0].abs() < 2.0, "node {k} at {}", x[0]);
    }
    for (k, (x, u)) in solver.states().iter().zip(solver.inputs()).enumerate() {
        assert!(step_is_finite(k, x[0], u[0]), "node {k}: {x} {u}");
    }
    // (The check itself tells: from past the boundary the step is NaN.)
    assert!(!step_is_finite(0, 2.5, 0.0));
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
    // A tick earlier than the plan, or at no time at all, is misuse: an error, the plan kept.
    let plan = mpc.plan().clone();
    let err = mpc.tick(0.1, &[0.2]).unwrap_err();
    assert!(
        matches!(err, SqpError::TimeWentBackwards { previous, t } if previous == 0.2 && t == 0.1),
        "{err}"
    );
    assert!(matches!(
        mpc.tick(f64::NAN, &[0.2]),
        Err(SqpError::NonFinite { .. })
    ));
    assert_eq!(mpc.plan(), &plan);
    // The same time again is a re-solve, not an error.
    assert!(mpc.tick(0.2, &[0.2]).is_ok());
}

#[test]
fn a_guess_for_a_node_past_the_horizon_names_the_index_and_the_length() {
    let mut solver = SqpSolver::new(
        fragile_problem(),
        SqpSettings::default().with_horizon(10, 0.1),
    )
    .unwrap();
    let err = solver.set_input_guess(10, &[0.0]).unwrap_err();
    assert_eq!(
        err,
        SqpError::IndexOutOfRange {
            what: "input node index",
            index: 10,
            len: 10
        }
    );
    assert!(err.to_string().contains("0..10"), "{err}");
    assert!(solver.set_input_guess(9, &[0.0]).is_ok());
    assert!(solver.set_state_guess(10, &[0.0]).is_ok());
    assert!(matches!(
        solver.set_state_guess(11, &[0.0]),
        Err(SqpError::IndexOutOfRange {
            index: 11,
            len: 11,
            ..
        })
    ));
}

/// Terms swapped through the public containers after set-up keep the solver's term counts but
/// not the dynamics' sizes: the next solve is an error naming the term, not an index out of
/// bounds (a cost with `nx = 2` on a 1-state problem panicked in `cost.rs`; a reference of
/// another size was silently read with the wrong stride).
#[test]
fn terms_of_the_wrong_size_swapped_in_after_set_up_are_errors() {
    let settings = SqpSettings::default().with_horizon(10, 0.1);
    let mut solver = SqpSolver::new(fragile_problem(), settings).unwrap();
    assert!(solver.solve(0.0, &[0.0]).is_ok());
    let p = solver.problem_mut();
    p.stage_costs.remove("track").unwrap();
    p.stage_costs
        .add(
            "track",
            Box::new(QuadraticTrackingCost::diagonal(&[1.0, 1.0], &[0.1, 0.1]).unwrap()),
        )
        .unwrap();
    match solver.solve(0.0, &[0.0]) {
        Err(SqpError::Problem(OcpError::DimensionMismatch { term, .. })) => {
            assert_eq!(term, "track")
        }
        other => panic!("expected a dimension error naming the cost, got {other:?}"),
    }
    let mut solver = SqpSolver::new(fragile_problem(), settings).unwrap();
    solver.problem_mut().reference =
        ReferenceTrajectory::constant(&[1.0, 2.0, 3.0], &[0.0, 0.0]).unwrap();
    match solver.solve(0.0, &[0.0]) {
        Err(SqpError::Problem(OcpError::DimensionMismatch { term, .. })) => {
            assert_eq!(term, "reference")
        }
        other => panic!("expected a dimension error naming the reference, got {other:?}"),
    }
}

/// A Riccati workspace given fewer stages than it was made for used to read the uncomputed
/// value function of the missing stage (zeros) and return a wrong gain; more stages panicked.
#[test]
fn a_riccati_pass_over_the_wrong_number_of_stages_is_an_error() {
    let mut st = LqStage::zeros(1, 1);
    st.A[(0, 0)] = 1.0;
    st.B[(0, 0)] = 0.1;
    st.Q[(0, 0)] = 1.0;
    st.R[(0, 0)] = 0.1;
    let mut terminal = LqTerminal::zeros(1);
    terminal.Q[(0, 0)] = 1.0;
    for (made_for, given) in [(3usize, 2usize), (1, 2)] {
        let mut r = Riccati::new(1, 1, made_for);
        match r.backward(&vec![st.clone(); given], &terminal) {
            Err(RiccatiError::Dimensions {
                what,
                expected,
                found,
                ..
            }) => {
                assert_eq!((what, expected, found), ("stages", made_for, given))
            }
            other => panic!("{made_for} for {given}: {other:?}"),
        }
    }
    // The right number works, and the forward pass checks its vectors' count.
    let mut r = Riccati::new(1, 1, 3);
    r.backward(&vec![st.clone(); 3], &terminal).unwrap();
    let mut dx = vec![nalgebra::DVector::from_element(1, 1.0); 4];
    let mut du = vec![nalgebra::DVector::zeros(1); 3];
    let mut lam = vec![nalgebra::DVector::zeros(1); 4];
    r.forward(&vec![st.clone(); 3], &mut dx, &mut du, &mut lam)
        .unwrap();
    assert!(du[0][0] < 0.0);
    assert!(matches!(
        r.forward(&vec![st; 3], &mut dx[..3], &mut du, &mut lam),
        Err(RiccatiError::Dimensions {
            what: "dx entries",
            ..
        })
    ));
}

/// `sqrt(0.5 - x) >= 0`: NaN for `x > 0.5`.
struct SqrtRow;
impl ConstraintFn for SqrtRow {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn nh(&self) -> usize {
        1
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        h[0] = (-x[0] + 0.5).sqrt();
    }
}

/// A hard term that is switched off is not evaluated: where it returns NaN it used to fail
/// the solve (a switched-off soft term was already ignored). Switched on, the same NaN is a
/// numerical failure naming the hard constraints.
#[test]
fn a_switched_off_hard_term_cannot_fail_the_solve() {
    for active in [false, true] {
        let mut p = fragile_problem();
        p.add_hard_constraint("sqrt", AutoDiff(SqrtRow)).unwrap();
        p.hard_constraints.set_active("sqrt", active).unwrap();
        let mut solver = SqpSolver::new(p, SqpSettings::default().with_horizon(10, 0.1)).unwrap();
        let r = solver.solve(0.0, &[0.9]).unwrap().clone();
        if active {
            assert_eq!(r.status, SqpStatus::NumericalFailure, "{r:?}");
            assert_eq!(r.failure.map(|f| f.what), Some("hard constraint"));
        } else {
            // The same solve as without the term (this problem's own dynamics end it).
            let mut plain = SqpSolver::new(
                fragile_problem(),
                SqpSettings::default().with_horizon(10, 0.1),
            )
            .unwrap();
            let q = plain.solve(0.0, &[0.9]).unwrap().clone();
            assert_eq!(r.status, q.status, "{r:?}");
            assert_ne!(r.status, SqpStatus::NumericalFailure);
            assert_eq!(r.iterations, q.iterations);
            // (The QP goes to the interior-point solver, rows or not: the last bits differ.)
            assert!((r.objective - q.objective).abs() <= 1e-9 * q.objective.abs());
            assert!(all_finite(&solver));
            let rep = &solver.report().hard_constraints[0];
            assert!(!rep.active);
            assert_eq!(rep.min_value, f64::INFINITY);
        }
    }
}

/// A soft constraint that is NaN at the start: the solve fails at its first linearisation,
/// and its report holds no NaN (the objective reads f64::MAX, the term's worst value
/// f64::MIN at the node where it failed). Before any solve the objective reads f64::MAX too.
#[test]
fn a_failure_at_the_first_linearisation_reports_no_nan() {
    let mut p = fragile_problem();
    p.add_soft_constraint(
        "sqrt",
        AutoDiff(SqrtRow),
        RelaxedBarrier::new(0.1, 0.01).unwrap(),
    )
    .unwrap();
    let mut solver = SqpSolver::new(p, SqpSettings::default().with_horizon(10, 0.1)).unwrap();
    assert_eq!(solver.report().objective, f64::MAX);
    let r = solver.solve(0.0, &[0.7]).unwrap().clone();
    assert_eq!(r.status, SqpStatus::NumericalFailure);
    for v in [
        r.objective,
        r.penalty,
        r.defect,
        r.kkt_residual,
        r.hard_violation,
    ] {
        assert!(!v.is_nan(), "{r:?}");
    }
    assert_eq!(r.objective, f64::MAX);
    // The iterate cannot be evaluated: no partial sum passes for its defect.
    assert_eq!(r.defect, f64::MAX);
    assert_eq!(r.kkt_residual, f64::INFINITY);
    let c = &r.constraints[0];
    assert_eq!(c.min_value, f64::MIN, "{c:?}");
    assert_eq!(c.node, 0);
}

/// An invalid loop setting is named as the loop's (it was reported as the solver's valid
/// `qp_tolerance`), and the plan is kept.
#[test]
fn an_invalid_mpc_setting_is_named_as_the_loops() {
    let mut mpc = fragile_mpc(MpcSettings::default());
    mpc.tick(0.0, &[0.0]).unwrap();
    let plan = mpc.plan().clone();
    mpc.settings_mut().qp_tolerance = f64::NAN;
    match mpc.tick(0.1, &[0.0]) {
        Err(SqpError::Settings(e)) => assert_eq!(e.name, "MpcSettings::qp_tolerance"),
        other => panic!("{other:?}"),
    }
    assert_eq!(mpc.plan(), &plan);
}

#[test]
fn a_tick_of_zero_iterations_is_refused_by_name() {
    for (first, name) in [
        (false, "MpcSettings::iterations_per_tick"),
        (true, "MpcSettings::first_tick_iterations"),
    ] {
        let mut settings = MpcSettings::default();
        if first {
            settings.first_tick_iterations = 0;
        } else {
            settings.iterations_per_tick = 0;
        }
        let mut mpc = fragile_mpc(settings);
        match mpc.tick(0.0, &[0.0]) {
            Err(SqpError::Settings(e)) => assert_eq!(e.name, name),
            other => panic!("{other:?}"),
        }
        assert!(!mpc.has_plan());
    }
}

#[test]
fn the_plans_accessors_refuse_buffers_of_the_wrong_length() {
    let mut mpc = fragile_mpc(MpcSettings::default());
    mpc.tick(0.0, &[0.5]).unwrap();
    let plan = mpc.plan().clone();
    let mismatch = |r: Result<(), SqpError>, expected: usize, found: usize| match r {
        Err(SqpError::DimensionMismatch {
            expected: e,
            found: f,
            ..
        }) => assert_eq!((e, f), (expected, found)),
        other => panic!("{other:?}"),
    };
    mismatch(plan.state_at(0.05, &mut [0.0; 2]), 1, 2);
    mismatch(plan.state_at(0.05, &mut []), 1, 0);
    mismatch(plan.input_at(0.05, &mut [0.0; 3]), 1, 3);
    mismatch(plan.policy(0.05, &[0.0; 2], &mut [0.0]), 1, 2);
    mismatch(plan.policy(0.05, &[0.0], &mut [0.0; 2]), 1, 2);
    // The right lengths give the plan's values, inside and beyond the horizon.
    let (mut x, mut u) = ([f64::NAN], [f64::NAN]);
    plan.state_at(0.05, &mut x).unwrap();
    assert_eq!(x[0], 0.5 * (plan.states[0][0] + plan.states[1][0]));
    plan.input_at(5.0, &mut u).unwrap();
    assert_eq!(u[0], plan.inputs[9][0]);
    plan.policy(0.0, &[plan.states[0][0]], &mut u).unwrap();
    assert_eq!(u[0], plan.inputs[0][0]);
    // A plan edited into an inconsistent one is an error too, not an index panic.
    let mut empty = plan.clone();
    empty.inputs.clear();
    assert!(empty.input_at(0.0, &mut [0.0]).is_err());
    assert!(empty.state_at(0.0, &mut [0.0]).is_err());
    let mut no_gains = plan.clone();
    no_gains.gains.pop();
    mismatch(no_gains.policy(0.0, &[0.0], &mut [0.0]), 10, 9);
    let mut wide = plan.clone();
    wide.gains[0] = nalgebra::DMatrix::zeros(1, 2);
    mismatch(wide.policy(0.0, &[0.0], &mut [0.0]), 1, 2);
    // Entries of uneven length, where they are read.
    let mut uneven = plan;
    uneven.states[1] = nalgebra::DVector::zeros(2);
    mismatch(uneven.state_at(0.05, &mut [0.0]), 1, 2);
    uneven.inputs[1] = nalgebra::DVector::zeros(3);
    mismatch(uneven.input_at(0.15, &mut [0.0]), 3, 1);
    mismatch(uneven.policy(0.15, &[0.0], &mut [0.0]), 3, 1);
    assert!(uneven.state_at(0.0, &mut [0.0]).is_ok());
}

#[test]
fn a_weight_that_is_not_positive_semidefinite_is_refused() {
    let e = QuadraticTrackingCost::diagonal(&[1.0, -1e-3], &[0.1]).unwrap_err();
    assert!(e.to_string().contains("positive semidefinite"), "{e}");
    // Symmetric, positive diagonal, and still indefinite.
    let q = nalgebra::DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    let e = QuadraticTrackingCost::new(q, nalgebra::DMatrix::identity(1, 1)).unwrap_err();
    assert!(e.to_string().contains("QuadraticTrackingCost::q"), "{e}");
    let e = QuadraticTrackingCost::diagonal(&[1.0], &[-0.1]).unwrap_err();
    assert!(e.to_string().contains("QuadraticTrackingCost::r"), "{e}");
    // Semidefinite is fine: a state left untracked.
    assert!(QuadraticTrackingCost::diagonal(&[1.0, 0.0], &[0.0]).is_ok());
    let q = nalgebra::DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
    assert!(QuadraticTrackingCost::terminal(q).is_ok());
}

#[test]
fn a_reference_with_a_non_finite_time_says_so() {
    let e =
        ReferenceTrajectory::new(1, 0, vec![0.0, f64::NAN], vec![0.0, 1.0], vec![]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("reference times") && msg.contains("non-finite"),
        "{msg}"
    );
    let e = ReferenceTrajectory::new(1, 0, vec![0.0, 1.0, 1.0], vec![0.0; 3], vec![]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("increase strictly") && msg.contains("sample 2"),
        "{msg}"
    );
    let e = ReferenceTrajectory::new(1, 0, vec![0.0], vec![f64::INFINITY], vec![]).unwrap_err();
    assert!(e.to_string().contains("reference states"), "{e}");
}
