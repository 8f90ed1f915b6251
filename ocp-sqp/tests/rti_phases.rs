//! The real-time iteration in two phases: `prepare` (linearise and factor before the state
//! is measured) and `feedback` (one forward Riccati pass from the measured state).

mod common;
use common::*;
use nalgebra::{DMatrix, DVector};
use ocp_core::*;
use ocp_sqp::*;
use std::f64::consts::PI;

/// A random stable-ish linear system with a tracking cost toward a non-zero reference.
fn lq_solver(seed: u64, n: usize) -> SqpSolver {
    let (nx, nu) = (4, 2);
    let mut rng = seeded(seed);
    let a = random_matrix(&mut rng, nx, nx, 0.5);
    let b = random_matrix(&mut rng, nx, nu, 1.0);
    let mut p = OcpProblem::new(AutoDiff(LinearDynamics { a, b }));
    p.reference = ReferenceTrajectory::constant(&[1.0, -0.5, 0.3, 0.0], &[0.2, -0.1]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::new(random_spd(&mut rng, nx, 0.1), random_spd(&mut rng, nu, 0.1))
            .unwrap(),
    )
    .unwrap();
    p.add_terminal_cost(
        "final",
        QuadraticTrackingCost::terminal(random_spd(&mut rng, nx, 1.0)).unwrap(),
    )
    .unwrap();
    SqpSolver::new(p, SqpSettings::default().with_horizon(n, 0.1)).unwrap()
}

fn max_difference(a: &[DVector<f64>], b: &[DVector<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y.iter()).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn on_an_lq_problem_the_two_phases_reach_the_optimum_from_any_guess_and_any_state() {
    // One Newton step solves an LQ problem exactly, from any iterate: the preparation at a
    // random guess (whose node 0 is not the measured state) and the feedback from the measured
    // state must land on the optimum that `solve` finds (itself checked against a dense KKT
    // solve in lq_kkt.rs).
    let n = 20;
    let x0 = [0.4, -0.2, 0.1, 0.5];
    let mut reference = lq_solver(3, n);
    let r = reference.solve(0.0, &x0).unwrap();
    assert_eq!(r.status, SqpStatus::Converged);
    let mut rng = seeded(11);
    for trial in 0..3 {
        let mut split = lq_solver(3, n);
        let xs: Vec<_> = (0..=n)
            .map(|_| DVector::from_column_slice(random_matrix(&mut rng, 4, 1, 2.0).as_slice()))
            .collect();
        let us: Vec<_> = (0..n)
            .map(|_| DVector::from_column_slice(random_matrix(&mut rng, 2, 1, 2.0).as_slice()))
            .collect();
        split.set_initial_guess(&xs, &us).unwrap();
        let prepared = split.prepare(0.0).unwrap();
        assert_eq!(prepared.status, SqpStatus::MaxIterations, "trial {trial}");
        assert_eq!(prepared.iterations, 0);
        let fed = split.feedback(&x0).unwrap();
        assert_eq!(fed.status, SqpStatus::MaxIterations);
        assert_eq!((fed.iterations, fed.step_length), (1, 1.0));
        assert_eq!(
            split.states()[0].as_slice(),
            &x0,
            "node 0 is the measured state"
        );
        let dx = max_difference(split.states(), reference.states());
        let du = max_difference(split.inputs(), reference.inputs());
        assert!(dx < 1e-9 && du < 1e-9, "trial {trial}: {dx:e}, {du:e}");
        for k in 0..n {
            let dk = (split.feedback_gain(k) - reference.feedback_gain(k)).amax();
            assert!(dk < 1e-9, "trial {trial}, gain {k}: {dk:e}");
        }
    }
}

/// A converged swing-back plan of the cart-pole from a tilt: states and inputs.
fn converged_cartpole() -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let mut s = upright_cartpole();
    // Tight: a step left over by a loose test would make the next test's difference first
    // order.
    let settings = s.settings_mut();
    (settings.tol_kkt, settings.tol_step, settings.tol_cost) = (1e-11, 1e-13, 1e-300);
    let r = s.solve(0.1, &[0.0, PI - 0.4, 0.0, 0.0]).unwrap();
    assert_eq!(r.status, SqpStatus::Converged, "{r:?}");
    assert!(r.kkt_residual < 1e-9 && r.defect < 1e-9, "{r:?}");
    (s.states().to_vec(), s.inputs().to_vec())
}

/// That plan shifted by two nodes (the warm start of a later tick).
fn shifted_cartpole_guess() -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let (xs, us) = converged_cartpole();
    let n = us.len();
    let xs = (0..=n).map(|k| xs[(k + 2).min(n)].clone()).collect();
    let us = (0..n).map(|k| us[(k + 2).min(n - 1)].clone()).collect();
    (xs, us)
}

/// What one iteration leaves: the iterate (states then inputs), the costates, the feedback
/// gains, and the report's KKT residual, regularisations and projected eigenvalues.
#[derive(Debug, PartialEq)]
struct AfterIteration {
    iterate: Vec<DVector<f64>>,
    costates: Vec<DVector<f64>>,
    gains: Vec<DMatrix<f64>>,
    kkt_regularizations_projected: (f64, usize, usize),
}

impl AfterIteration {
    fn of(s: &SqpSolver) -> Self {
        let mut iterate = s.states().to_vec();
        iterate.extend(s.inputs().iter().cloned());
        let r = s.report();
        Self {
            iterate,
            costates: s.costates().to_vec(),
            gains: (0..s.horizon_nodes())
                .map(|k| s.feedback_gain(k).clone())
                .collect(),
            kkt_regularizations_projected: (
                r.kkt_residual,
                r.regularizations,
                r.projected_eigenvalues,
            ),
        }
    }
}

/// One full-step SQP iteration by `solve` and by the two phases, from the same guess, with the
/// measured state `x0` and the settings `configure` makes: what each leaves.
fn one_iteration_both_ways(
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    x0: &[f64],
    configure: impl Fn(&mut SqpSettings),
) -> (AfterIteration, AfterIteration) {
    let mut whole = upright_cartpole();
    configure(whole.settings_mut());
    whole.settings_mut().max_iterations = 1;
    whole.settings_mut().line_search = LineSearch::FullStep;
    whole.set_initial_guess(xs, us).unwrap();
    let r = whole.solve(0.1, x0).unwrap();
    assert_eq!((r.iterations, r.step_length), (1, 1.0), "{r:?}");
    let mut split = upright_cartpole();
    configure(split.settings_mut());
    split.set_initial_guess(xs, us).unwrap();
    split.prepare(0.1).unwrap();
    split.feedback(x0).unwrap();
    (AfterIteration::of(&whole), AfterIteration::of(&split))
}

/// [`one_iteration_both_ways`] in `hessian` mode, otherwise default settings: the two iterates.
fn iterates_both_ways(
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    x0: &[f64],
    hessian: HessianMode,
) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let (whole, split) = one_iteration_both_ways(xs, us, x0, |s| s.hessian = hessian);
    (whole.iterate, split.iterate)
}

#[test]
fn measured_where_predicted_the_two_phases_are_bitwise_one_full_step_iteration() {
    let (xs, us) = shifted_cartpole_guess();
    let x0 = xs[0].as_slice().to_vec();
    for hessian in [
        HessianMode::GaussNewton,
        HessianMode::Exact,
        HessianMode::ExactObjective,
    ] {
        for (damping, warmup) in [(None, 0), (Some(StepDamping::default()), 0), (None, 3)] {
            let (whole, split) = one_iteration_both_ways(&xs, &us, &x0, |s| {
                s.hessian = hessian;
                s.step_damping = damping;
                s.gauss_newton_warmup = warmup;
            });
            assert!(
                whole.gains.iter().any(|k| k.amax() > 1e-3),
                "the gains must show"
            );
            assert_eq!(
                whole, split,
                "{hessian:?}, damping {damping:?}, warm-up {warmup}"
            );
        }
    }
}

#[test]
fn measured_off_the_prediction_the_two_phases_are_a_second_order_predictor() {
    // From the converged plan, with the state measured `offset` away from its node 0, in
    // exact-Hessian mode: the preparation linearises node 0 at the predicted state, `solve` at
    // the measured one. The step is O(offset) and the two linearisations differ by O(offset),
    // so the new iterates differ by O(offset^2), and both are within O(offset^2) of the optimum
    // for the measured state. (The Gauss-Newton Hessian leaves out the curvature of the
    // dynamics and of the penalised constraints, and both errors are first order; from a guess that is not converged the
    // step's own part makes the difference first order.)
    let (xs, us) = converged_cartpole();
    let direction = [0.3, 1.0, -0.5, 0.8];
    let errors = |scale: f64| {
        let x0: Vec<f64> = (0..4).map(|i| xs[0][i] + scale * direction[i]).collect();
        let (whole, split) = iterates_both_ways(&xs, &us, &x0, HessianMode::Exact);
        let mut exact = upright_cartpole();
        let settings = exact.settings_mut();
        (settings.tol_kkt, settings.tol_step, settings.tol_cost) = (1e-11, 1e-13, 1e-300);
        exact.set_initial_guess(&xs, &us).unwrap();
        assert_eq!(exact.solve(0.1, &x0).unwrap().status, SqpStatus::Converged);
        let mut optimum = exact.states().to_vec();
        optimum.extend(exact.inputs().iter().cloned());
        [
            max_difference(&whole, &split),
            max_difference(&split, &optimum),
        ]
    };
    let e = [errors(0.02), errors(0.01), errors(0.005)];
    for (what, i) in [("split - whole", 0), ("split - optimum", 1)] {
        assert!(
            e[0][i] > 1e-6,
            "{what}: the offset must show: {:e}",
            e[0][i]
        );
        for pair in e.windows(2) {
            let ratio = pair[0][i] / pair[1][i];
            assert!(
                (3.5..4.5).contains(&ratio),
                "{what}: halving the offset should quarter it: {:e} -> {:e} ({ratio})",
                pair[0][i],
                pair[1][i]
            );
        }
    }
}

#[test]
fn two_phase_ticks_stabilise_the_upright_cartpole_in_closed_loop() {
    // As mpc.rs's one-phase loop: 50 ms ticks, the plant integrated with RK4 at 1 ms under the
    // plan's feedback policy, from a 0.3 rad tilt. After the first tick each tick's
    // preparation runs right after the previous feedback, ahead of the measurement, as on a
    // robot.
    let (mut mpc, mut x) = upright_rti();
    let tick_dt = 0.05;
    for tick in 0..80 {
        let t = tick as f64 * tick_dt;
        let r = if tick == 0 {
            mpc.tick(t, &x).unwrap()
        } else {
            mpc.feedback(&x).unwrap()
        };
        assert!(!r.kept_previous_plan, "tick {tick}");
        assert_eq!(r.iterations, 1);
        assert_eq!(mpc.plan().t0, t);
        assert_eq!(mpc.plan().states[0].as_slice(), x.as_slice());
        let prepared = mpc.prepare((tick + 1) as f64 * tick_dt).unwrap();
        assert_eq!(prepared.status, SqpStatus::MaxIterations);
        follow_plan(mpc.plan(), t, 50, &mut x);
    }
    assert_upright(&x);
}

#[test]
fn misuse_of_the_two_phases_is_an_error_and_keeps_the_preparation_where_it_can() {
    let (xs, us) = shifted_cartpole_guess();
    let mut s = upright_cartpole();
    s.set_initial_guess(&xs, &us).unwrap();
    assert!(matches!(
        s.feedback(xs[0].as_slice()),
        Err(SqpError::NotPrepared)
    ));
    s.prepare(0.0).unwrap();
    // A bad measurement is refused and the preparation kept for a good one.
    assert!(matches!(
        s.feedback(&[0.0; 3]),
        Err(SqpError::DimensionMismatch { what: "x0", .. })
    ));
    assert!(matches!(
        s.feedback(&[0.0, f64::NAN, 0.0, 0.0]),
        Err(SqpError::NonFinite {
            what: "x0",
            index: 1
        })
    ));
    assert_eq!(s.states(), &xs[..], "a refused feedback leaves the iterate");
    s.feedback(xs[0].as_slice()).unwrap();
    // One feedback per preparation.
    assert!(matches!(
        s.feedback(xs[0].as_slice()),
        Err(SqpError::NotPrepared)
    ));
    // A solve in between discards the preparation.
    s.prepare(0.0).unwrap();
    s.solve(0.0, xs[0].as_slice()).unwrap();
    assert!(matches!(
        s.feedback(xs[0].as_slice()),
        Err(SqpError::NotPrepared)
    ));
    // So does anything that changes the guess, the settings or the problem after the
    // preparation; a guess refused for bad input changes nothing and keeps it.
    type Change = fn(&mut SqpSolver, &[DVector<f64>], &[DVector<f64>]);
    let changes: [(&str, Change); 5] = [
        ("set_initial_guess", |s, xs, us| {
            s.set_initial_guess(xs, us).unwrap()
        }),
        ("set_state_guess", |s, xs, _| {
            s.set_state_guess(3, xs[4].as_slice()).unwrap()
        }),
        ("set_input_guess", |s, _, us| {
            s.set_input_guess(3, us[4].as_slice()).unwrap()
        }),
        ("settings_mut", |s, _, _| {
            s.settings_mut().hessian = HessianMode::Exact
        }),
        ("problem_mut", |s, _, _| {
            s.problem_mut()
                .stage_costs
                .set_weight("track", 2.0)
                .unwrap()
        }),
    ];
    for (what, change) in changes {
        s.prepare(0.0).unwrap();
        assert!(s.set_initial_guess(&xs[1..], &us).is_err());
        assert!(s.set_state_guess(99, xs[0].as_slice()).is_err());
        change(&mut s, &xs, &us);
        assert!(
            matches!(s.feedback(xs[0].as_slice()), Err(SqpError::NotPrepared)),
            "{what}"
        );
    }
    let mut s = upright_cartpole();
    s.set_initial_guess(&xs, &us).unwrap();
    s.prepare(0.0).unwrap();
    assert!(s.set_initial_guess(&xs[1..], &us).is_err());
    assert!(s.set_input_guess(0, &[f64::NAN]).is_err());
    s.feedback(xs[0].as_slice())
        .expect("a refused guess keeps the preparation");
    // So does a preparation refused for bad input.
    s.prepare(0.0).unwrap();
    assert!(matches!(
        s.prepare(f64::NAN),
        Err(SqpError::NonFinite { what: "t0", .. })
    ));
    assert!(matches!(
        s.feedback(xs[0].as_slice()),
        Err(SqpError::NotPrepared)
    ));
    // An MPC tick without a preparation is misuse too, and keeps the plan.
    let mut mpc = Mpc::new(upright_cartpole(), MpcSettings::default());
    mpc.tick(0.0, xs[0].as_slice()).unwrap();
    let plan = mpc.plan().clone();
    assert!(matches!(
        mpc.feedback(xs[0].as_slice()),
        Err(SqpError::NotPrepared)
    ));
    assert!(matches!(
        mpc.prepare(-1.0),
        Err(SqpError::TimeWentBackwards { .. })
    ));
    // A preparation through the solver that bypassed the check is caught at the feedback.
    mpc.solver_mut().prepare(-1.0).unwrap();
    assert!(matches!(
        mpc.feedback(xs[0].as_slice()),
        Err(SqpError::TimeWentBackwards { .. })
    ));
    assert_eq!(mpc.plan(), &plan);
}

#[test]
fn hard_constraints_are_refused_by_name() {
    let mut p = OcpProblem::new(AutoDiff(CartPole::default()));
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0, 5.0, 0.1, 0.1], &[0.01]).unwrap(),
    )
    .unwrap();
    p.add_hard_constraint(
        "force",
        BoxConstraint::new(4, 1, &[(BoundTarget::Input(0), -10.0, 10.0)]).unwrap(),
    )
    .unwrap();
    let mut s = SqpSolver::new(p, SqpSettings::default().with_horizon(10, 0.05)).unwrap();
    let err = s.prepare(0.0).unwrap_err();
    assert!(matches!(err, SqpError::Unsupported(_)), "{err}");
    assert!(err.to_string().contains("hard constraints"), "{err}");
    // Through `Mpc`, refused before the plan is shifted onto the iterate.
    let mut mpc = Mpc::new(s, MpcSettings::default());
    mpc.tick(0.0, &[0.0, 0.5, 0.0, 0.0]).unwrap();
    let iterate = mpc.solver().states().to_vec();
    assert!(matches!(mpc.prepare(0.05), Err(SqpError::Unsupported(_))));
    assert_eq!(mpc.solver().states(), &iterate[..]);
}

/// Dynamics that are NaN when the parameter says so.
struct Poisoned;
impl DynamicsFn for Poisoned {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn n_params(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, ctx: &StageContext, _x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = if ctx.params[0] == 0.0 {
            u[0]
        } else {
            u[0] + D::from(f64::NAN)
        };
    }
}

#[test]
fn a_failed_preparation_is_reported_and_its_feedback_keeps_the_plan() {
    let mut p = OcpProblem::new(AutoDiff(Poisoned));
    p.parameters = vec![0.0];
    p.reference = ReferenceTrajectory::constant(&[1.0], &[0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0], &[0.01]).unwrap(),
    )
    .unwrap();
    let solver = SqpSolver::new(p, SqpSettings::default().with_horizon(10, 0.1)).unwrap();
    let mut mpc = Mpc::new(solver, MpcSettings::default());
    assert!(!mpc.tick(0.0, &[0.0]).unwrap().kept_previous_plan);
    let plan = mpc.plan().clone();
    mpc.solver_mut().problem_mut().parameters[0] = 1.0; // the model breaks
    let prepared = mpc.prepare(0.1).unwrap();
    assert_eq!(prepared.status, SqpStatus::NumericalFailure);
    let failure = mpc
        .solver()
        .report()
        .failure
        .clone()
        .expect("where it failed");
    assert_eq!((failure.node, failure.what), (0, "dynamics"));
    let tick = mpc.feedback(&[0.1]).unwrap();
    assert_eq!(tick.status, SqpStatus::NumericalFailure);
    assert!(tick.kept_previous_plan);
    assert_eq!(mpc.plan(), &plan);
    // The failing iterate cannot be evaluated: its sums stand at the largest finite value, as
    // after a solve that fails at its first linearisation, and it has no KKT residual.
    let r = mpc.solver().report();
    assert_eq!(
        (r.objective, r.penalty, r.defect, r.kkt_residual),
        (f64::MAX, f64::MAX, f64::MAX, f64::INFINITY),
        "{r:?}"
    );
    assert_eq!(r.iterations, 0);
    assert!(r.timings.feedback > std::time::Duration::ZERO);
    // Recovery.
    mpc.solver_mut().problem_mut().parameters[0] = 0.0;
    assert_eq!(mpc.prepare(0.2).unwrap().status, SqpStatus::MaxIterations);
    assert!(!mpc.feedback(&[0.2]).unwrap().kept_previous_plan);
    assert_eq!(mpc.plan().t0, 0.2);
}
