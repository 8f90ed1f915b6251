//! Profiling driver: the `ocp/b1_size/sqp_iteration/gauss_newton` workload in a loop (for
//! perf / callgrind), printing the solver's own split of the iteration's time.
use ocp_sqp::{HessianMode, SqpSolver, SqpStatus};
use std::hint::black_box;
use std::time::Duration;

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    let exact = std::env::args().nth(2).is_some_and(|s| s == "exact");
    let mode = if exact {
        HessianMode::Exact
    } else {
        HessianMode::GaussNewton
    };
    let (problem, settings, x0) = stack_benches::pushed_body::problem(mode);
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    assert_eq!(solver.solve(0.0, &x0).unwrap().status, SqpStatus::Converged);
    let xs = solver.states().to_vec();
    let us = solver.inputs().to_vec();
    let s = solver.settings_mut();
    s.max_iterations = 1;
    s.tol_kkt = 1e-300;
    s.tol_step = 1e-300;
    s.tol_cost = 1e-300;
    let (mut lin, mut lq, mut ls, mut tot) = (
        Duration::ZERO,
        Duration::ZERO,
        Duration::ZERO,
        Duration::ZERO,
    );
    for _ in 0..reps {
        solver.set_initial_guess(&xs, &us).unwrap();
        let r = solver.solve(0.0, black_box(&x0)).unwrap();
        lin += r.timings.linearization;
        lq += r.timings.lq_solve;
        ls += r.timings.line_search;
        tot += r.timings.total;
    }
    let us_per = |d: Duration| d.as_secs_f64() * 1e6 / reps as f64;
    println!(
        "per iteration: total {:.1} us, linearisation {:.1}, LQ {:.1}, line search {:.1}",
        us_per(tot),
        us_per(lin),
        us_per(lq),
        us_per(ls)
    );
}
