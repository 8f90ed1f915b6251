//! `planner.hard`: constraint families enforced as hard constraints by the SQP's
//! interior-point QP solver instead of relaxed-barrier penalties (issue 5).

use std::path::PathBuf;

use loco_manip_app::closed_loop::{planner_layout, run_scenario, RunOptions};
use loco_manip_app::scenario::{load_scenario_with_overrides, Fidelity};

fn fig5(hard: &str) -> loco_manip_app::scenario::Scenario {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper_fig5_adaptive.toml");
    let overrides = vec![
        ("duration_s".to_string(), "12".to_string()),
        ("planner.hard".to_string(), hard.to_string()),
    ];
    let mut s = load_scenario_with_overrides(&path, &overrides).expect("valid");
    s.fidelity = Fidelity::Ideal;
    s
}

/// Runs `scenario` and asserts that no commanded force left `[0, F_max]` at any tick, that the
/// box moved more than 1 m and that fewer than a tenth of the ticks failed.
fn assert_bounds_hold_and_the_box_moves(scenario: &loco_manip_app::scenario::Scenario) {
    let f_max = planner_layout(scenario).f_max;
    let log = run_scenario(scenario, RunOptions::default()).expect("runs");
    let mut worst: f64 = 0.0;
    for t in &log.ticks {
        for (i, r) in t.robots.iter().enumerate() {
            worst = worst.max(-r.force_cmd_n).max(r.force_cmd_n - f_max[i]);
        }
    }
    assert!(worst <= 1e-6, "a force bound was violated by {worst} N");
    let moved = log.summary.path_length_m;
    assert!(moved > 1.0, "the box moved only {moved:.2} m in 12 s");
    assert!(log.summary.planner.failures < log.summary.planner.ticks / 10);
}

/// With hard input bounds no commanded force leaves `[0, F_max]` at any tick, and the run
/// moves the box as the soft one does.
#[test]
fn hard_force_bounds_are_never_violated() {
    assert_bounds_hold_and_the_box_moves(&fig5("[\"bounds\"]"));
}

/// With the force weight halved (`planner.r_force = 0.005`) Gauss-Newton's first solve with hard
/// force bounds ends in a numerical failure; the planner then repeats it with the exact
/// Hessian, and the run moves the box with every bound kept (measured: 2.7 m in 12 s, one
/// failed tick).
#[test]
fn hard_force_bounds_hold_with_a_halved_force_weight() {
    let mut scenario = fig5("[\"bounds\"]");
    scenario.planner.r_force = Some(0.005);
    assert_bounds_hold_and_the_box_moves(&scenario);
}

/// Hard robot CBFs keep every robot barrier value non-negative along the run where the
/// planner's solves succeed; failures are reported in the summary, never hidden.
#[test]
fn hard_robot_cbfs_run_and_report_their_failures() {
    let scenario = fig5("[\"bounds\", \"robot_cbf\"]");
    let log = run_scenario(&scenario, RunOptions::default()).expect("runs");
    let s = &log.summary;
    assert!(
        s.min_barrier_robots_m.iter().all(|b| *b >= 0.0),
        "{:?}",
        s.min_barrier_robots_m
    );
    assert_eq!(s.collisions.robot_obstacle, 0);
    let failed = log.ticks.iter().filter(|t| t.failed).count();
    assert_eq!(failed, s.planner.failures, "every failed tick is counted");
}
