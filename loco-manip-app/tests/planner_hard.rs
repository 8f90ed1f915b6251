//! `planner.hard`: constraint families enforced as hard constraints by the SQP's
//! interior-point QP solver instead of relaxed-barrier penalties (issue 5).

use std::path::PathBuf;

use loco_manip_app::closed_loop::{planner_layout, run_scenario, RunLog, RunOptions};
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

/// The largest amount by which the plan's force at any tick left `[0, F_max]` (N), from the
/// plan's own input: the command clamps it at zero, so the commanded force cannot show a
/// negative plan.
fn worst_force_bound_violation(log: &RunLog, f_max: &[f64]) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for t in &log.ticks {
        for (i, r) in t.robots.iter().enumerate() {
            worst = worst.max(-r.force_plan_n).max(r.force_plan_n - f_max[i]);
        }
    }
    worst
}

/// Runs `scenario` and asserts that the plan's force stayed within `[0, F_max]` at every tick
/// (to the interior-point QP's tolerance), that the box moved more than 1 m and that fewer
/// than a tenth of the ticks failed.
fn assert_bounds_hold_and_the_box_moves(scenario: &loco_manip_app::scenario::Scenario) {
    let f_max = planner_layout(scenario).f_max;
    let log = run_scenario(scenario, RunOptions::default()).expect("runs");
    let worst = worst_force_bound_violation(&log, &f_max);
    assert!(worst <= 1e-6, "a force bound was violated by {worst} N");
    let moved = log.summary.path_length_m;
    assert!(moved > 1.0, "the box moved only {moved:.2} m in 12 s");
    assert!(log.summary.planner.failures < log.summary.planner.ticks / 10);
}

/// With hard input bounds the plan's force never leaves `[0, F_max]` at any tick, and the run
/// moves the box as the soft one does; with the soft bounds (the default) the same run's
/// plans leave them, so the check can fail (measured: the soft plans' worst 4.8 N outside,
/// the hard ones' 1.8e-4 N inside).
#[test]
fn hard_force_bounds_are_never_violated() {
    let soft = fig5("[]");
    let f_max = planner_layout(&soft).f_max;
    let log = run_scenario(&soft, RunOptions::default()).expect("runs");
    let soft_worst = worst_force_bound_violation(&log, &f_max);
    assert!(
        soft_worst > 1.0,
        "the soft run must leave a force bound for the test to mean anything: {soft_worst} N"
    );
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

/// Fig. 7 at ideal fidelity: without robot CBFs robot 1 runs into the first obstacle (barrier
/// -0.28 m, clearance -0.15 m, measured); with them enforced as hard constraints every robot
/// barrier stays non-negative (+0.020 m, measured) and no robot touches an obstacle. (A review
/// found the earlier test on Fig. 5, where no robot comes near an obstacle, could not fail.)
/// Failed ticks are counted in the summary, never hidden.
#[test]
fn hard_robot_cbfs_keep_the_robots_clear_where_they_would_collide() {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper_fig7_robot_cbf.toml");
    let run = |robot_cbf: bool, hard: &str| {
        let overrides = vec![
            ("planner.robot_cbf".to_string(), robot_cbf.to_string()),
            ("planner.hard".to_string(), hard.to_string()),
        ];
        let mut s = load_scenario_with_overrides(&path, &overrides).expect("valid");
        s.fidelity = Fidelity::Ideal;
        run_scenario(&s, RunOptions::default()).expect("runs")
    };
    let without = run(false, "[]");
    let least = |b: &[f64]| b.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        least(&without.summary.min_barrier_robots_m) < -0.1,
        "without robot CBFs a robot must cross its barrier for the test to mean anything: {:?}",
        without.summary.min_barrier_robots_m
    );
    let hard = run(true, "[\"robot_cbf\"]");
    let s = &hard.summary;
    assert!(
        s.min_barrier_robots_m.iter().all(|b| *b >= 0.0),
        "{:?}",
        s.min_barrier_robots_m
    );
    assert_eq!(s.collisions.robot_obstacle, 0);
    assert!(s.reached_goal, "{s:?}");
    let failed = hard.ticks.iter().filter(|t| t.failed).count();
    assert_eq!(failed, s.planner.failures, "every failed tick is counted");
}
