//! Profiling driver: the `robot_mpc/q1_solve/total/riccati_ipm_closed_loop` workload in a loop
//! (for perf / callgrind).
//!
//! `cargo run --release -p stack-benches --example q1_loop -- 20000`
use loco_manip_app::controller::srb::FEET;
use loco_manip_app::controller::{ForceSolver, RiccatiIpmQp, DEFAULT_QP_TOLERANCE};
use std::hint::black_box;

fn main() {
    let reps = stack_benches::arg(1, 1000);
    let (settings, problem) = loco_manip_app::q1::q1_problem();
    let mut solver = RiccatiIpmQp::with_tolerance(settings.horizon, DEFAULT_QP_TOLERANCE);
    let mut forces = vec![[[0.0; 3]; FEET]; settings.horizon];
    let info = solver.solve(&settings, &problem, &mut forces).unwrap();
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        black_box(
            solver
                .solve(&settings, black_box(&problem), &mut forces)
                .unwrap(),
        );
    }
    println!(
        "{:.2} us per solve; {} iterations, J = {:.9}",
        t0.elapsed().as_secs_f64() * 1e6 / reps as f64,
        info.iterations,
        info.objective
    );
}
