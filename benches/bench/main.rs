//! Criterion benchmarks; ids as in `../shared/design/BENCHMARKS.md` and the issues.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::DVector;
use ocp_sqp::{HessianMode, LqStage, Riccati, SqpSolver};
use std::hint::black_box;

/// `ocp/riccati/{50,200}`: backward and forward pass at B1's size (8 states, 4 inputs).
fn riccati(c: &mut Criterion) {
    let mut group = c.benchmark_group("ocp/riccati");
    for n in [50usize, 200] {
        let (stages, terminal) = stack_benches::random_lq(n, 8, 4);
        let mut ric = Riccati::new(8, 4, n);
        let mut dx = vec![DVector::zeros(8); n + 1];
        let mut du = vec![DVector::zeros(4); n];
        let mut lam = vec![DVector::zeros(8); n + 1];
        group.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| {
                ric.backward(black_box(&stages), &terminal).unwrap();
                ric.forward(&stages, &mut dx, &mut du, &mut lam).unwrap();
                black_box(&du);
            })
        });
    }
    group.finish();
}

/// `ocp/constrained_lq/{10,50,200}`: a cold interior-point solve of the seeded constrained LQ
/// problem of `stack_benches::constrained_lq` (12 states, 4 boxed inputs, 3 general rows a
/// stage); `ocp/constrained_lq_riccati/{10,50,200}`: the plain Riccati pass on the same
/// problem without inequalities, for reference.
fn constrained_lq(c: &mut Criterion) {
    use ocp_sqp::ipm::{IpmSettings, IpmSolver, IpmStatus};
    use stack_benches::constrained_lq::{problem, NU, NX};
    let sizes = [10usize, 50, 200];
    let mut group = c.benchmark_group("ocp/constrained_lq");
    for n in sizes {
        let (p, x0) = problem(n);
        let mut solver = IpmSolver::new(&p, IpmSettings::default()).unwrap();
        let report = solver.solve(&p, &x0).unwrap().clone();
        assert_eq!(report.status, IpmStatus::Solved, "{report:?}");
        let active: usize = (0..n)
            .map(|k| {
                solver
                    .input_bound_multipliers(k)
                    .iter()
                    .filter(|y| y.abs() > 1e-6)
                    .count()
                    + solver
                        .general_multipliers(k)
                        .iter()
                        .filter(|y| y.abs() > 1e-6)
                        .count()
            })
            .sum();
        eprintln!(
            "ocp/constrained_lq/{n}: {} iterations a solve, {active} active rows",
            report.iterations
        );
        group.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| black_box(solver.solve(black_box(&p), &x0).unwrap().iterations))
        });
    }
    group.finish();
    let mut group = c.benchmark_group("ocp/constrained_lq_riccati");
    for n in sizes {
        let (p, x0) = problem(n);
        let stages: Vec<LqStage> = p.stages.iter().map(|s| s.lq.clone()).collect();
        let mut ric = Riccati::new(NX, NU, n);
        let mut dx = vec![DVector::zeros(NX); n + 1];
        dx[0] = DVector::from_row_slice(&x0);
        let mut du = vec![DVector::zeros(NU); n];
        let mut lam = vec![DVector::zeros(NX); n + 1];
        group.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| {
                ric.backward(black_box(&stages), &p.terminal.lq).unwrap();
                ric.forward(&stages, &mut dx, &mut du, &mut lam).unwrap();
                black_box(&du);
            })
        });
    }
    group.finish();
}

/// One warm-started SQP iteration from a converged solution (`max_iterations = 1`).
fn warm_iteration(c: &mut Criterion, id: &str, mut solver: SqpSolver, x0: &[f64]) {
    solver.settings_mut().max_iterations = 300;
    let status = solver.solve(0.0, x0).unwrap().status;
    assert_eq!(
        status,
        ocp_sqp::SqpStatus::Converged,
        "{id}: the benchmark needs a converged start"
    );
    let xs = solver.states().to_vec();
    let us = solver.inputs().to_vec();
    solver.settings_mut().max_iterations = 1;
    // Force one full iteration (the converged point would stop at the KKT test).
    solver.settings_mut().tol_kkt = 1e-300;
    solver.settings_mut().tol_step = 1e-300;
    solver.settings_mut().tol_cost = 1e-300;
    c.bench_function(id, |b| {
        b.iter(|| {
            solver.set_initial_guess(&xs, &us).unwrap();
            black_box(solver.solve(0.0, x0).unwrap().iterations)
        })
    });
}

#[path = "../../ocp-sqp/examples/cartpole.rs"]
#[allow(dead_code)]
mod cartpole;

/// `ocp/cartpole/sqp_iteration`: one iteration of the swing-up at its optimum.
fn cartpole_iteration(c: &mut Criterion) {
    let (problem, settings, x0) = cartpole::build(HessianMode::GaussNewton);
    warm_iteration(
        c,
        "ocp/cartpole/sqp_iteration",
        SqpSolver::new(problem, settings).unwrap(),
        &x0,
    );
}

/// `ocp/b1_size/sqp_iteration/{gauss_newton,exact,exact_objective}`: a generic problem of
/// B1's size.
fn b1_size_iteration(c: &mut Criterion) {
    for (mode, name) in [
        (HessianMode::GaussNewton, "gauss_newton"),
        (HessianMode::Exact, "exact"),
        (HessianMode::ExactObjective, "exact_objective"),
    ] {
        let (problem, settings, x0) = stack_benches::pushed_body::problem(mode);
        warm_iteration(
            c,
            &format!("ocp/b1_size/sqp_iteration/{name}"),
            SqpSolver::new(problem, settings).unwrap(),
            &x0,
        );
    }
}

/// `robot_mpc/q1_solve/{build,solve,total}/<solver>`: BENCHMARKS Q1 (one loco-manipulation MPC
/// QP: Aliengo trotting with a 30 N push, K = 10) with each force solver; `build` fills the
/// solver's matrices, `solve` solves what was built, `total` does both. The set-up for the
/// contact pattern is done once before timing (as in the controller, which re-solves with the
/// same pattern). Every solver to its 1e-8 default; `riccati_ipm_closed_loop` is the Riccati
/// interior-point solver at the closed loop's QP tolerance (`DEFAULT_QP_TOLERANCE`).
fn robot_mpc_q1(c: &mut Criterion) {
    use loco_manip_app::controller::srb::FEET;
    use loco_manip_app::controller::{
        ClarabelCondensed, ClarabelSparse, ForceSolver, RiccatiIpmQp, DEFAULT_QP_TOLERANCE,
    };
    let (settings, problem) = loco_manip_app::q1::q1_problem();
    let h = settings.horizon;
    let solvers: Vec<(String, Box<dyn ForceSolver>)> = vec![
        (
            "clarabel_condensed".into(),
            Box::new(ClarabelCondensed::new(h)),
        ),
        ("clarabel_sparse".into(), Box::new(ClarabelSparse::new(h))),
        ("riccati_ipm".into(), Box::new(RiccatiIpmQp::new(h))),
        (
            "riccati_ipm_closed_loop".into(),
            Box::new(RiccatiIpmQp::with_tolerance(h, DEFAULT_QP_TOLERANCE)),
        ),
    ];
    let mut forces = vec![[[0.0; 3]; FEET]; settings.horizon];
    let mut group = c.benchmark_group("robot_mpc/q1_solve");
    for (name, mut solver) in solvers {
        let info = solver.solve(&settings, &problem, &mut forces).unwrap();
        eprintln!(
            "robot_mpc/q1_solve/{name}: J = {:.9}, {} iterations",
            info.objective, info.iterations
        );
        group.bench_function(format!("build/{name}"), |b| {
            b.iter(|| solver.build(black_box(&settings), black_box(&problem)))
        });
        solver.build(&settings, &problem);
        group.bench_function(format!("solve/{name}"), |b| {
            b.iter(|| black_box(solver.solve_built(&settings, &mut forces).unwrap()))
        });
        group.bench_function(format!("total/{name}"), |b| {
            b.iter(|| {
                black_box(
                    solver
                        .solve(&settings, black_box(&problem), &mut forces)
                        .unwrap(),
                )
            })
        });
    }
    group.finish();
}

mod planner;
mod sim;

criterion_group!(
    benches,
    riccati,
    constrained_lq,
    robot_mpc_q1,
    cartpole_iteration,
    b1_size_iteration
);
criterion_main!(benches, planner::benches, sim::benches);
