//! The adaptive law in closed loop (SPEC 3.5): with a true mass and ground friction different
//! from the planner's nominal model, the tracking error `s` shrinks over time with adaptation
//! on and stays large with it off.

use loco_manip_app::closed_loop::{run_scenario, RunLog, RunOptions};
use loco_manip_app::scenario::parse_scenario_str;

const BASE: &str = r#"
name = "adaptation-study"
duration_s = 24.0
fidelity = "ideal"
goal_tolerance_m = 0.1
goal_tolerance_rad = 0.2

[object]
size_m = [0.5, 0.5, 0.5]
mass_kg = 8.0
ground_friction = 0.15
start = [0.0, 0.0, 0.0]
goal = [12.0, 0.0, 0.0]

[planner]
nominal_mass_kg = 6.0
adaptive = ADAPTIVE

[[robots]]
model = "aliengo"
face = "-x"
d_range_m = [-0.2, 0.2]

[[robots]]
model = "aliengo"
face = "-y"
d_range_m = [-0.2, 0.2]
"#;

fn run(adaptive: bool) -> RunLog {
    let text = BASE.replace("ADAPTIVE", if adaptive { "true" } else { "false" });
    let s = parse_scenario_str(&text, "adaptation-study").expect("valid scenario");
    run_scenario(&s, RunOptions::default()).expect("runs")
}

/// Root mean square of the translational tracking error `|s|` over `[t0, t1)`.
fn rms_s(log: &RunLog, t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = log
        .ticks
        .iter()
        .filter(|r| r.t >= t0 && r.t < t1)
        .map(|r| r.s[0] * r.s[0] + r.s[1] * r.s[1])
        .collect();
    (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
}

#[test]
fn tracking_error_shrinks_with_adaptation_and_stays_large_without() {
    let on = run(true);
    let off = run(false);
    let (on_early, on_late) = (rms_s(&on, 0.0, 4.0), rms_s(&on, 14.0, 20.0));
    let off_late = rms_s(&off, 14.0, 20.0);
    println!("adaptive: rms |s| {on_early:.4} (0-4 s) -> {on_late:.4} (14-20 s); non-adaptive {off_late:.4} (14-20 s)");
    println!("friction estimate {:?}", &on.summary.psi_hat_final[4..]);
    assert!(
        on_late < 0.5 * on_early,
        "with adaptation s must shrink: {on_early:.4} -> {on_late:.4}"
    );
    assert!(
        off_late > 3.0 * on_late,
        "without adaptation s stays large: {off_late:.4} vs {on_late:.4}"
    );
    // And the adapted planner gets further along.
    let x = |l: &RunLog| l.ticks.last().map_or(0.0, |r| r.q[0]);
    assert!(
        x(&on) > x(&off) + 1.0,
        "adaptive reached x = {:.2}, non-adaptive {:.2}",
        x(&on),
        x(&off)
    );
}
