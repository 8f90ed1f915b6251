//! What the report tells a user when a problem goes wrong: the term at fault by name, whether
//! its value or its derivative was not finite, line-search trials that met NaN, the parameter
//! count a term needs, an infeasible hard-constraint QP as its own status, and which test
//! ended a converged solve.

use nalgebra::DVector;
use ocp_core::*;
use ocp_sqp::*;

/// A planar point mass `x = [px, py, vx, vy]`, `u = [ax, ay]`.
struct PointMass2;
impl DynamicsFn for PointMass2 {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        2
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = x[2];
        xdot[1] = x[3];
        xdot[2] = u[0];
        xdot[3] = u[1];
    }
}

/// Distance to an obstacle read from the parameters `[ox, oy, r]`: `sqrt` of a distance, whose
/// derivative is not finite at the obstacle's centre.
struct Clearance;
impl ConstraintFn for Clearance {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        1
    }
    fn n_params(&self) -> usize {
        3
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        let p = ctx.params;
        let (dx, dy) = (x[0] - p[0], x[1] - p[1]);
        h[0] = (dx * dx + dy * dy).sqrt() - p[2];
    }
}

/// From the origin to (4, 0) past an obstacle at (2, 0), radius 0.5.
fn around_an_obstacle(nodes: usize) -> (OcpProblem, SqpSettings) {
    let mut p = OcpProblem::new(AutoDiff(PointMass2));
    p.parameters = vec![2.0, 0.0, 0.5];
    p.reference = ReferenceTrajectory::constant(&[4.0, 0.0, 0.0, 0.0], &[0.0, 0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0, 1.0, 0.1, 0.1], &[0.01, 0.01]).unwrap(),
    )
    .unwrap();
    p.add_soft_constraint(
        "obstacle",
        AutoDiff(Clearance),
        RelaxedBarrier::new(0.1, 0.01).unwrap(),
    )
    .unwrap();
    (p, SqpSettings::default().with_horizon(nodes, 0.1))
}

#[test]
fn a_term_reading_parameters_the_problem_lacks_is_refused_by_name() {
    let (mut p, settings) = around_an_obstacle(20);
    p.parameters.clear();
    let err = SqpSolver::new(p, settings)
        .err()
        .expect("refused at set-up");
    let msg = err.to_string();
    assert!(
        msg.contains("'obstacle'") && msg.contains("reads 3"),
        "{msg}"
    );

    // Set up with them, then shrunk or grown: refused at the solve, no panic in the term.
    let (p, settings) = around_an_obstacle(20);
    let mut solver = SqpSolver::new(p, settings).unwrap();
    solver.problem_mut().parameters.pop();
    let err = solver.solve(0.0, &[0.0; 4]).unwrap_err();
    assert!(matches!(err, SqpError::StructureChanged(_)), "{err}");
    solver.problem_mut().parameters.extend([0.5, 7.0]);
    let err = solver.solve(0.0, &[0.0; 4]).unwrap_err();
    assert!(matches!(err, SqpError::StructureChanged(_)), "{err}");
    solver.problem_mut().parameters.pop();
    assert!(solver.solve(0.0, &[0.0; 4]).is_ok());
}

#[test]
fn a_derivative_that_is_not_finite_is_named_with_its_term() {
    // A straight-line guess whose node 10 sits exactly on the obstacle's centre: the
    // clearance's value there is finite (-0.5), its derivative is 0/0.
    let (p, settings) = around_an_obstacle(20);
    let mut solver = SqpSolver::new(p, settings).unwrap();
    let xs: Vec<_> = (0..=20)
        .map(|k| DVector::from_vec(vec![0.2 * k as f64, 0.0, 2.0, 0.0]))
        .collect();
    let us = vec![DVector::zeros(2); 20];
    solver.set_initial_guess(&xs, &us).unwrap();
    let r = solver.solve(0.0, &[0.0; 4]).unwrap().clone();
    assert_eq!(r.status, SqpStatus::NumericalFailure);
    let f = r.failure.expect("a failure is reported");
    assert_eq!(f.node, 10);
    assert_eq!(f.what, "soft constraint");
    assert_eq!(f.term.as_deref(), Some("obstacle"));
    assert!(f.derivative, "{f:?}");
    assert_eq!(
        f.to_string(),
        "node 10: soft constraint 'obstacle': a derivative is not finite"
    );
    assert!(r.objective.is_finite());

    // Moved off the centre by a millimetre, the same guess solves.
    let xs: Vec<_> = (0..=20)
        .map(|k| DVector::from_vec(vec![0.2 * k as f64, 1e-3, 2.0, 0.0]))
        .collect();
    solver.set_initial_guess(&xs, &us).unwrap();
    let r = solver.solve(0.0, &[0.0; 4]).unwrap();
    assert_eq!(r.status, SqpStatus::Converged, "{r:?}");
    assert!(r.worst_constraint().unwrap().min_value > 0.0);
}

/// `xdot = u`, with a model that is NaN for `u > 1` (a user bug: a square root of `1 - u`).
struct NanAboveOne;
impl DynamicsFn for NanAboveOne {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, _: &StageContext, _x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = u[0] + (-u[0] + 1.0).sqrt() * 0.0;
    }
}

#[test]
fn line_search_trials_that_meet_nan_are_counted_and_located() {
    // The target needs u = 5 over the whole horizon; every full step lands in the NaN region.
    let mut p = OcpProblem::new(AutoDiff(NanAboveOne));
    p.reference = ReferenceTrajectory::constant(&[5.0], &[0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0], &[1e-3]).unwrap(),
    )
    .unwrap();
    let mut solver = SqpSolver::new(p, SqpSettings::default().with_horizon(10, 0.1)).unwrap();
    let r = solver.solve(0.0, &[0.0]).unwrap().clone();
    assert!(r.nonfinite_trials > 0, "{r:?}");
    assert!(solver
        .states()
        .iter()
        .chain(solver.inputs())
        .all(|v| v.iter().all(|x| x.is_finite())));
    // The steps shrink until the line search gives up, short of the NaN boundary: the status
    // says so, and the failure says where the last rejected trial went wrong.
    assert_eq!(r.status, SqpStatus::LineSearchFailed, "{r:?}");
    let f = r.failure.expect("the trial's failure is located");
    assert_eq!(f.what, "dynamics");
    assert_eq!(f.term.as_deref(), Some("dynamics"));
    assert!(!f.derivative);
}

/// Which test ended a converged solve, and that its criterion holds. With default tolerances
/// this solve ends on the cost test (measured: 30 iterations, relative change 5.2e-10 against
/// `tol_cost = 1e-9`); with the other two tolerances out of reach, each test ends a solve by
/// itself (measured: the KKT test after 33 iterations at 8.8e-7, the step test after 46 at a
/// step of 9.996e-7, the cost test after 30).
#[test]
fn which_test_ended_a_converged_solve_is_reported() {
    let xs: Vec<_> = (0..=20)
        .map(|k| DVector::from_vec(vec![0.2 * k as f64, 0.3, 2.0, 0.0]))
        .collect();
    let solve = |settings: SqpSettings| {
        let mut solver = SqpSolver::new(around_an_obstacle(20).0, settings).unwrap();
        solver
            .set_initial_guess(&xs, &vec![DVector::zeros(2); 20])
            .unwrap();
        solver.solve(0.0, &[0.0; 4]).unwrap().clone()
    };
    // The cost test compares the objective with the previous iterate's: the same solve cut
    // off one iteration earlier (the solver is deterministic) reports that one.
    let relative_cost_change = |settings: SqpSettings, r: &SqpReport| {
        assert!(r.iterations > 0, "{r:?}");
        let before = solve(settings.with_max_iterations(r.iterations - 1));
        assert_eq!(before.status, SqpStatus::MaxIterations, "{before:?}");
        (r.objective - before.objective).abs() / before.objective.abs().max(1.0)
    };
    let check = |settings: SqpSettings, r: &SqpReport| {
        assert_eq!(r.status, SqpStatus::Converged, "{r:?}");
        let by = r.converged_by.expect("a converged solve names its test");
        match by {
            ConvergenceTest::Kkt => assert!(r.kkt_residual <= settings.tol_kkt, "{r:?}"),
            ConvergenceTest::Step => assert!(r.step_norm <= settings.tol_step, "{r:?}"),
            ConvergenceTest::Cost => {
                let change = relative_cost_change(settings, r);
                assert!(
                    change <= settings.tol_cost,
                    "relative change {change}: {r:?}"
                );
            }
        }
        by
    };
    let settings = around_an_obstacle(20).1;
    check(settings, &solve(settings));
    // Each test alone: the others' tolerances are positive but no solve meets them.
    let out_of_reach = 1e-300;
    for (test, settings) in [
        (
            ConvergenceTest::Kkt,
            SqpSettings {
                tol_step: out_of_reach,
                tol_cost: out_of_reach,
                ..settings
            },
        ),
        (
            ConvergenceTest::Step,
            SqpSettings {
                tol_kkt: out_of_reach,
                tol_cost: out_of_reach,
                ..settings
            },
        ),
        (
            ConvergenceTest::Cost,
            SqpSettings {
                tol_kkt: out_of_reach,
                tol_step: out_of_reach,
                ..settings
            },
        ),
    ] {
        assert_eq!(check(settings, &solve(settings)), test);
    }
    // One iteration from a fresh guess: not converged, no test named.
    let r = solve(settings.with_max_iterations(1));
    assert_eq!(r.status, SqpStatus::MaxIterations);
    assert_eq!(r.converged_by, None);
}

/// A deliberately slow soft constraint (`h = 1` after 400 chained `sin` in the term's scalar
/// type): the profile must put it first.
struct SlowConstant;
impl ConstraintFn for SlowConstant {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        1
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        let mut acc = x[0];
        for _ in 0..400 {
            acc = acc.sin() + x[1];
        }
        // `acc * 0` is not folded away (it is NaN for an infinite `acc`): the work is done.
        h[0] = acc * 0.0 + 1.0;
    }
}

/// `SqpSettings::profile_terms`: one entry per term in the problem's order, each term's time
/// where it was spent (the slow term first, in the linearisations and in the line search), the
/// sum within the solve's linearisation time, fresh clocks at each solve; nothing without the
/// setting. Every solve starts from the same guess and runs a fixed number of iterations
/// (unreachable tolerances), and the comparisons take each term's least time over three solves,
/// so a preempted thread on a loaded machine does not decide them.
#[test]
fn the_profile_attributes_the_time_to_each_term() {
    let (mut p, mut settings) = around_an_obstacle(20);
    p.add_soft_constraint(
        "slow",
        AutoDiff(SlowConstant),
        QuadraticPenalty::new(1.0).unwrap(),
    )
    .unwrap();
    p.add_terminal_cost(
        "arrive",
        QuadraticTrackingCost::terminal(nalgebra::DMatrix::identity(4, 4)).unwrap(),
    )
    .unwrap();
    // Tolerances no solve meets (they must be positive).
    settings.tol_kkt = 1e-300;
    settings.tol_step = 1e-300;
    settings.tol_cost = 1e-300;
    let mut solver = SqpSolver::new(p, settings).unwrap();
    let x0 = [0.0, 0.1, 0.0, 0.0];
    let xs = vec![DVector::from_column_slice(&x0); 21];
    let us = vec![DVector::zeros(2); 20];
    let solve = |solver: &mut SqpSolver, iterations: usize| {
        solver.settings_mut().max_iterations = iterations;
        solver.set_initial_guess(&xs, &us).unwrap();
        solver.solve(0.0, &x0).unwrap().clone()
    };
    assert!(
        solve(&mut solver, 5).term_times.is_empty(),
        "not profiled by default"
    );
    solver.settings_mut().profile_terms = true;
    let reports: Vec<SqpReport> = (0..3).map(|_| solve(&mut solver, 5)).collect();
    let report = &reports[0];
    assert_eq!(report.iterations, 5, "{report:?}");
    let names: Vec<(&str, TermKind)> = report
        .term_times
        .iter()
        .map(|t| (t.name.as_str(), t.kind))
        .collect();
    assert_eq!(
        names,
        [
            ("dynamics", TermKind::Dynamics),
            ("track", TermKind::StageCost),
            ("obstacle", TermKind::StageConstraint),
            ("slow", TermKind::StageConstraint),
            ("arrive", TermKind::TerminalCost),
        ]
    );
    // Each term's least time over the three solves.
    let least = |i: usize| {
        let d = reports
            .iter()
            .map(|r| r.term_times[i].derivatives)
            .min()
            .unwrap();
        let v = reports
            .iter()
            .map(|r| r.term_times[i].values)
            .min()
            .unwrap();
        (d, v)
    };
    let slow = least(3);
    for i in [0, 1, 2, 4] {
        let other = least(i);
        assert!(
            slow.0 > other.0 && slow.1 > other.1,
            "slow {slow:?} against {:?} {other:?}",
            names[i].0
        );
    }
    for r in &reports {
        for t in &r.term_times {
            // Every term was timed where it was evaluated (five linearisations, line searches).
            assert!(t.derivatives > std::time::Duration::ZERO, "{t:?}");
            assert!(t.values > std::time::Duration::ZERO, "{t:?}");
        }
        let linearisation: std::time::Duration = r.term_times.iter().map(|t| t.derivatives).sum();
        assert!(linearisation <= r.timings.linearization, "{r:?}");
    }
    // Each solve starts its clocks from zero: one linearisation takes less than five.
    let once = solve(&mut solver, 1);
    assert_eq!(once.iterations, 1);
    assert!(once.term_times[3].derivatives < slow.0, "{once:?}");
    solver.settings_mut().profile_terms = false;
    assert!(solve(&mut solver, 1).term_times.is_empty());
}
