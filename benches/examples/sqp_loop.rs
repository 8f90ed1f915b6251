//! Profiling driver: the `ocp/b1_size/sqp_iteration/gauss_newton` workload in a loop (for
//! perf / callgrind), printing the solver's own split of the iteration's time.
//!
//! `sqp_loop REPS [exact | cartpole]`: `exact` for the exact-Hessian mode, `cartpole` for
//! `ocp/cartpole/sqp_iteration` instead.
use ocp_sqp::{HessianMode, SqpSolver, SqpStatus};
use stack_benches::{arg, split_times};
use std::hint::black_box;

#[path = "../../ocp-sqp/examples/cartpole.rs"]
#[allow(dead_code)]
mod cartpole;

fn main() {
    let reps = arg(1, 2000);
    let which = std::env::args().nth(2).unwrap_or_default();
    let mode = if which == "exact" {
        HessianMode::Exact
    } else {
        HessianMode::GaussNewton
    };
    let (problem, settings, x0) = if which == "cartpole" {
        cartpole::build(mode)
    } else {
        stack_benches::pushed_body::problem(mode)
    };
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    solver.settings_mut().max_iterations = 300;
    assert_eq!(solver.solve(0.0, &x0).unwrap().status, SqpStatus::Converged);
    let xs = solver.states().to_vec();
    let us = solver.inputs().to_vec();
    let s = solver.settings_mut();
    s.max_iterations = 1;
    s.tol_kkt = 1e-300;
    s.tol_step = 1e-300;
    s.tol_cost = 1e-300;
    let split = split_times(reps, || {
        solver.set_initial_guess(&xs, &us).unwrap();
        solver.solve(0.0, black_box(&x0)).unwrap().timings
    });
    println!("per iteration: {split}");
}
