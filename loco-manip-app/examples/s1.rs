//! S1 of BENCHMARKS.md, quickly: ten simulated seconds of the Fig. 5 adaptive scenario at
//! `full` fidelity on one thread; prints the real-time factor and the robot MPC and planner
//! solve times. (`cargo bench -p stack-benches --bench main -- sim/` runs the criterion ids.)
//!
//! `cargo run --release -p loco-manip-app --example s1`

use std::path::PathBuf;

use loco_manip_app::closed_loop::{run_scenario, RunOptions};
use loco_manip_app::scenario::load_scenario;

fn main() {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper_fig5_adaptive.toml");
    let mut scenario = load_scenario(&path).expect("the shipped Fig. 5 scenario loads");
    scenario.duration_s = 10.0;
    let mut factors = Vec::new();
    let mut last = None;
    for _ in 0..3 {
        let log = run_scenario(&scenario, RunOptions::default()).expect("S1 runs");
        factors.push(log.summary.real_time_factor);
        last = Some(log.summary);
    }
    factors.sort_by(f64::total_cmp);
    let s = last.expect("three runs");
    println!(
        "{{\"simulated_s\": {:.1}, \"real_time_factor_median\": {:.2}, \"robot_mpc_median_ms\": {:.3}, \"robot_mpc_solves\": {}, \"planner_median_ms\": {:.3}}}",
        s.simulated_s,
        factors[1],
        s.robot_mpc.solve_ms.map_or(f64::NAN, |t| t.median),
        s.robot_mpc.solves,
        s.planner.solve_ms.map_or(f64::NAN, |t| t.median)
    );
}
