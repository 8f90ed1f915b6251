//! B1 (BENCHMARKS.md) with its input bounds made hard (issue 5): no bound is violated at any
//! node, and the hard optimum is no worse than the soft optimum projected onto the bounds
//! (inputs clipped, states rolled out), evaluated by the same hard problem.

use loco_manip_app::b1::{
    b1_cold_settings, b1_config, b1_layout, b1_problem_with, b1_settings, B1_COLD_WARMUP,
};
use loco_manip_app::planner::config::ConstraintFamily;
use nalgebra::DVector;
use ocp_core::{discrete_step, DiscretizationBuffers, StageContext};
use ocp_sqp::{HessianMode, SqpSolver, SqpStatus};

const N: usize = 50;
const DT: f64 = 0.1;

fn hard_b1() -> ocp_core::OcpProblem {
    let mut config = b1_config();
    config.hard = vec![ConstraintFamily::Bounds];
    b1_problem_with(&config, &b1_layout(), N, DT).expect("B1 with hard bounds")
}

/// Input bounds of B1: forces in [0, 70], contact speeds in [-1, 1] (two robots).
fn clip(u: &DVector<f64>) -> DVector<f64> {
    DVector::from_fn(4, |i, _| {
        if i < 2 {
            u[i].clamp(0.0, 70.0)
        } else {
            u[i].clamp(-1.0, 1.0)
        }
    })
}

fn violation(u: &DVector<f64>) -> f64 {
    (0..4)
        .map(|i| (clip(u)[i] - u[i]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn b1_with_hard_input_bounds() {
    let x0 = vec![0.0; 8];
    let cold_x = vec![DVector::from_vec(x0.clone()); N + 1];
    let cold_u = vec![DVector::zeros(4); N];

    // The soft optimum (B1 as defined).
    let mut soft = SqpSolver::new(
        b1_problem_with(&b1_config(), &b1_layout(), N, DT).unwrap(),
        b1_settings(HessianMode::Exact),
    )
    .unwrap();
    soft.set_initial_guess(&cold_x, &cold_u).unwrap();
    let sr = soft.solve(0.0, &x0).unwrap().clone();
    assert_eq!(sr.status, SqpStatus::Converged, "{sr:?}");
    let soft_violation = soft.inputs().iter().map(violation).fold(0.0, f64::max);

    // Projected: inputs clipped, states rolled out through the same dynamics.
    let problem = hard_b1();
    let us: Vec<DVector<f64>> = soft.inputs().iter().map(clip).collect();
    let mut xs = vec![DVector::from_vec(x0.clone())];
    let mut buffers = DiscretizationBuffers::new(8, 4);
    for k in 0..N {
        let mut next = DVector::zeros(8);
        let t = k as f64 * DT;
        let (mut x_ref, mut u_ref) = (vec![0.0; 8], vec![0.0; 4]);
        problem.reference.interpolate(t, &mut x_ref, &mut u_ref);
        let ctx = StageContext {
            t,
            k,
            dt: DT,
            params: &problem.parameters,
            x_ref: &x_ref,
            u_ref: &u_ref,
            node_flow: None,
        };
        discrete_step(
            problem.dynamics(),
            problem.integrator,
            &ctx,
            DT,
            xs[k].as_slice(),
            us[k].as_slice(),
            next.as_mut_slice(),
            &mut buffers,
        );
        xs.push(next);
    }
    let mut eval_settings = b1_settings(HessianMode::Exact);
    eval_settings.max_iterations = 0;
    let mut eval = SqpSolver::new(hard_b1(), eval_settings).unwrap();
    eval.set_initial_guess(&xs, &us).unwrap();
    let er = eval.solve(0.0, &x0).unwrap().clone();
    assert!(er.defect < 1e-9 && er.hard_violation <= 1e-12, "{er:?}");
    let projected = er.objective;

    // The hard optimum.
    let mut hard = SqpSolver::new(problem, b1_settings(HessianMode::Exact)).unwrap();
    hard.set_initial_guess(&cold_x, &cold_u).unwrap();
    let hr = hard.solve(0.0, &x0).unwrap().clone();
    assert!(
        matches!(hr.status, SqpStatus::Converged),
        "hard B1 did not converge: {hr:?}"
    );
    let worst = hard.inputs().iter().map(violation).fold(0.0, f64::max);
    assert!(worst <= 1e-7, "a hard bound is violated by {worst}");
    assert!(hr.hard_violation <= 1e-7);
    eprintln!(
        "B1 soft: objective {:.6} ({} it), its worst input-bound violation {soft_violation:.2e}; \
         projected onto the bounds and evaluated with hard bounds: {projected:.6}; \
         hard optimum {:.6} ({} it)",
        sr.objective, sr.iterations, hr.objective, hr.iterations
    );
    assert!(
        hr.objective <= projected + 1e-9 * projected.abs(),
        "hard optimum {} worse than the projected soft optimum {projected}",
        hr.objective
    );
}

/// B1 itself: every Hessian mode converges to the same optimum, the one docs/performance.md
/// records (-4.211193), and the two with the constraints' curvature in far fewer iterations
/// than Gauss-Newton (21 exact and 23 objective-exact iterations against 248, session 22). Guards B1's definition
/// against the closed-loop planner's defaults.
#[test]
fn b1_optimum_is_the_recorded_one_in_every_mode() {
    let x0 = vec![0.0; 8];
    let cold_x = vec![DVector::from_vec(x0.clone()); N + 1];
    let cold_u = vec![DVector::zeros(4); N];
    let mut objectives = Vec::new();
    let mut iterations = Vec::new();
    // Each mode alone, then both exact modes after B1's Gauss-Newton warm-up.
    let cold = |mode| (mode, b1_cold_settings(mode));
    for (mode, settings) in [
        (
            HessianMode::GaussNewton,
            b1_settings(HessianMode::GaussNewton),
        ),
        (HessianMode::Exact, b1_settings(HessianMode::Exact)),
        (
            HessianMode::ExactObjective,
            b1_settings(HessianMode::ExactObjective),
        ),
        cold(HessianMode::Exact),
        cold(HessianMode::ExactObjective),
    ] {
        let mut solver = SqpSolver::new(
            b1_problem_with(&b1_config(), &b1_layout(), N, DT).unwrap(),
            settings,
        )
        .unwrap();
        solver.set_initial_guess(&cold_x, &cold_u).unwrap();
        let r = solver.solve(0.0, &x0).unwrap().clone();
        assert_eq!(r.status, SqpStatus::Converged, "{mode:?}: {r:?}");
        objectives.push(r.objective);
        iterations.push(r.iterations);
    }
    for o in &objectives[1..] {
        assert!((objectives[0] - o).abs() < 1e-6, "{objectives:?}");
    }
    assert!((objectives[0] - (-4.211193)).abs() < 1e-5, "{objectives:?}");
    for i in &iterations[1..] {
        assert!(4 * i < iterations[0], "iterations {iterations:?}");
    }
    // The warm-up's Gauss-Newton iterations leave fewer exact ones than each exact mode alone
    // needs (10 against 23 and 21 when recorded).
    for (alone, after) in [
        (iterations[1], iterations[3]),
        (iterations[2], iterations[4]),
    ] {
        assert!(after < alone + B1_COLD_WARMUP, "iterations {iterations:?}");
    }
}
