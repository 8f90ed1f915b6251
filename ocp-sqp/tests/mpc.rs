//! Real-time iteration: warm starts by shifting, bounded iterations, feedback gains.

mod common;
use common::*;
use ocp_core::*;
use ocp_sqp::*;
use std::f64::consts::PI;

#[test]
fn rti_stabilises_the_upright_cartpole_in_closed_loop() {
    // Closed loop: one SQP iteration per 50 ms tick, the plant integrated with RK4 at 1 ms
    // under the plan's feedback policy between ticks, from a 0.3 rad tilt; the first tick too
    // takes a single iteration (real-time iterations from a cold start).
    let (mut mpc, mut x) = upright_rti();
    for tick in 0..80 {
        let t = tick as f64 * 0.05;
        let r = mpc.tick(t, &x).unwrap();
        assert!(!r.kept_previous_plan);
        assert_eq!(r.iterations, 1);
        follow_plan(mpc.plan(), t, 50, &mut x);
    }
    assert_upright(&x);
}

#[test]
fn the_shifted_warm_start_puts_one_iteration_next_to_the_optimum() {
    let x0 = [0.0, PI - 0.2, 0.0, 0.0];
    let mut mpc = Mpc::new(
        upright_cartpole(),
        MpcSettings {
            iterations_per_tick: 30,
            ..Default::default()
        },
    );
    mpc.tick(0.0, &x0).unwrap();
    assert_eq!(mpc.solver().report().status, SqpStatus::Converged);
    let x1: Vec<f64> = mpc.plan().states[1].iter().copied().collect();
    *mpc.settings_mut() = MpcSettings {
        iterations_per_tick: 1,
        ..Default::default()
    };
    mpc.tick(0.05, &x1).unwrap();
    // The optimum of the new problem, solved to convergence from scratch.
    let mut reference = upright_cartpole();
    reference.settings_mut().max_iterations = 200;
    assert_eq!(
        reference.solve(0.05, &x1).unwrap().status,
        SqpStatus::Converged
    );
    let warm_error = (0..=40)
        .map(|k| (&mpc.plan().states[k] - &reference.states()[k]).abs().max())
        .fold(0.0, f64::max);
    // One iteration from a cold start, for contrast.
    let mut cold = upright_cartpole();
    cold.settings_mut().max_iterations = 1;
    cold.solve(0.05, &x1).unwrap();
    let cold_error = (0..=40)
        .map(|k| (&cold.states()[k] - &reference.states()[k]).abs().max())
        .fold(0.0, f64::max);
    assert!(
        warm_error < 1e-3,
        "warm-started RTI is {warm_error} from the optimum"
    );
    assert!(
        cold_error > 10.0 * warm_error,
        "cold {cold_error} vs warm {warm_error}"
    );
    // Gains are those of the last Riccati pass: finite and nonzero.
    let plan = mpc.plan();
    assert!(plan.gains.iter().all(|g| g.iter().all(|v| v.is_finite())));
    assert!(plan.gains[0].abs().max() > 0.0);
}

/// `xdot = x + u`: an unstable scalar plant, regulated to 0.
struct Unstable;

impl DynamicsFn for Unstable {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = x[0] + u[0];
    }
}

fn regulator(hard_limit: Option<f64>) -> SqpSolver {
    let mut p = OcpProblem::new(AutoDiff(Unstable));
    p.reference = ReferenceTrajectory::constant(&[0.0], &[0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0], &[0.1]).unwrap(),
    )
    .unwrap();
    p.add_terminal_cost(
        "final",
        QuadraticTrackingCost::terminal(nalgebra::DMatrix::identity(1, 1) * 10.0).unwrap(),
    )
    .unwrap();
    if let Some(limit) = hard_limit {
        p.add_hard_constraint(
            "limit",
            BoxConstraint::new(1, 1, &[(BoundTarget::Input(0), -limit, limit)]).unwrap(),
        )
        .unwrap();
    }
    SqpSolver::new(p, SqpSettings::default().with_horizon(40, 0.05)).unwrap()
}

/// A tick that converges at its first KKT test (the plant at rest at the reference) still
/// hands out the plan's Riccati gains: they were those of no solve at all (zeros) before, so
/// the plan's policy was open loop on an unstable plant.
#[test]
fn a_tick_converged_without_a_step_keeps_feedback_gains() {
    // The problem is linear-quadratic: its gains do not depend on the state.
    let mut reference = regulator(None);
    assert_eq!(
        reference.solve(0.0, &[0.5]).unwrap().status,
        SqpStatus::Converged
    );
    let mut mpc = Mpc::new(regulator(None), MpcSettings::default());
    for i in 0..3 {
        let r = mpc.tick(0.05 * i as f64, &[0.0]).unwrap();
        assert_eq!(r.status, SqpStatus::Converged);
        assert_eq!(r.iterations, 0, "the test needs a tick without a step");
        for k in 0..40 {
            let (got, want) = (
                mpc.plan().gains[k][(0, 0)],
                reference.feedback_gain(k)[(0, 0)],
            );
            assert!(
                want < -1.0,
                "stage {k}: the reference gain {want} stabilises"
            );
            assert!(
                (got - want).abs() <= 1e-9 * want.abs(),
                "stage {k}: {got} vs {want}"
            );
        }
    }
}

/// With hard constraints the gains come from the interior-point solver's last factorisation:
/// far from the limits they are the unconstrained Riccati gains; where an input sits on its
/// limit its feedback is (nearly) switched off, as the limit's curvature `lam / s` grows.
#[test]
fn hard_constrained_plans_carry_the_qp_gains() {
    let mut free = regulator(None);
    assert_eq!(
        free.solve(0.0, &[0.5]).unwrap().status,
        SqpStatus::Converged
    );
    let mut loose = regulator(Some(100.0));
    assert_eq!(
        loose.solve(0.0, &[0.5]).unwrap().status,
        SqpStatus::Converged
    );
    for k in 0..40 {
        let (got, want) = (
            loose.feedback_gain(k)[(0, 0)],
            free.feedback_gain(k)[(0, 0)],
        );
        assert!(want < -1.0);
        assert!(
            (got - want).abs() <= 1e-4 * want.abs(),
            "stage {k}: {got} vs {want}"
        );
    }
    // The unconstrained gain is about -4.3: from x0 = 1 the first inputs want about -4, and a
    // limit of 2 holds them there until the state is below about 0.45.
    let mut tight = regulator(Some(2.0));
    assert_eq!(
        tight.solve(0.0, &[1.0]).unwrap().status,
        SqpStatus::Converged
    );
    let u0 = tight.inputs()[0][0];
    assert!(
        (u0 + 2.0).abs() < 1e-6,
        "u0 = {u0}: the limit must be active"
    );
    let (k0, k_free) = (
        tight.feedback_gain(0)[(0, 0)],
        free.feedback_gain(0)[(0, 0)],
    );
    assert!(
        k0.abs() < 0.01 * k_free.abs(),
        "active limit: gain {k0} against {k_free}"
    );
    // The last stages are far from the limit again (the state has come down).
    let last = tight.inputs()[39][0];
    assert!(last.abs() < 0.5, "u_39 = {last}");
    let (k39, k39_free) = (
        tight.feedback_gain(39)[(0, 0)],
        free.feedback_gain(39)[(0, 0)],
    );
    assert!(
        (k39 - k39_free).abs() <= 1e-3 * k39_free.abs(),
        "{k39} vs {k39_free}"
    );
}
