//! Profiling driver: the `ocp/constrained_lq/{N}` workload in a loop (for perf / callgrind): a
//! cold interior-point solve of the seeded constrained LQ problem, repeated.
//!
//! `cargo run --release -p stack-benches --example clq_loop -- REPS [N]` (defaults 100, 10).
use ocp_sqp::ipm::{IpmSettings, IpmSolver};
use stack_benches::arg;
use std::hint::black_box;

fn main() {
    let (reps, n) = (arg(1, 100), arg(2, 10));
    let (problem, x0) = stack_benches::constrained_lq::problem(n);
    let mut solver = IpmSolver::new(&problem, IpmSettings::default()).expect("valid problem");
    let start = std::time::Instant::now();
    let mut iterations = 0;
    for _ in 0..reps {
        iterations = solver
            .solve(&problem, black_box(&x0))
            .expect("solves")
            .iterations;
    }
    let wall = start.elapsed().as_secs_f64() * 1e6 / reps as f64;
    println!("N {n}: wall {wall:.2} us a solve, {iterations} interior-point iterations");
}
