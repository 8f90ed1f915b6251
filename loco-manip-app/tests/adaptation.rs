//! The adaptive law in closed loop (SPEC 3.5): with a true mass and ground friction different
//! from the planner's nominal model, the tracking error `s` shrinks over time with adaptation
//! on and stays large with it off. And what the planner takes from the robots at `full`
//! fidelity: their measured pushes (`planner.adapt_on_measured_push`) and where their fronts are
//! along their faces (`planner.contact_from_robots`).

use loco_manip_app::closed_loop::{planner_layout, run_scenario, RunLog, RunOptions};
use loco_manip_app::planner::problem::TermNames;
use loco_manip_app::planner::runtime::{Planner, PlannerSolverSettings};
use loco_manip_app::scenario::{parse_scenario_str, Scenario};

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
    // An empty window (a run that stopped before it) would read as no error at all.
    assert!(
        v.len() >= 10,
        "only {} ticks in [{t0}, {t1}) s: the run ended at {:?} s",
        v.len(),
        log.ticks.last().map(|r| r.t)
    );
    (v.iter().sum::<f64>() / v.len() as f64).sqrt()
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

/// The study's object on friction 0.4 with adaptation on and the `[planner]` lines `extra`.
fn scenario(extra: &str) -> Scenario {
    let text = BASE
        .replace("ADAPTIVE", &format!("true\n{extra}"))
        .replace("ground_friction = 0.15", "ground_friction = 0.4");
    parse_scenario_str(&text, "adaptation-study").expect("valid scenario")
}

/// The planner of scenario `s` on its own (no simulation).
fn planner(s: &Scenario) -> Planner {
    Planner::new(
        s.planner.clone(),
        planner_layout(s),
        s.object.goal,
        [s.goal_tolerance_m, s.goal_tolerance_rad],
        [0.25, 0.25],
        PlannerSolverSettings::default(),
    )
    .expect("planner")
}

/// `planner.adapt_on_measured_push`: the adaptive law's desired motion is corrected for the
/// pushes the robots delivered. A box at rest behind a plan that pushes: when the robots deliver
/// exactly what was commanded the correction is zero (the estimate is bit-identical to a run
/// without measurements); when they deliver nothing, the law no longer reads the missing push as
/// friction, and the friction estimate grows less.
#[test]
fn a_push_shortfall_is_not_read_as_friction() {
    let s = scenario("adapt_on_measured_push = true");
    // `delivered(commanded)`: the measured pushes handed to the planner (None: no measurement).
    let run = |delivered: &dyn Fn(&[f64]) -> Option<Vec<f64>>| {
        let mut planner = planner(&s);
        let f_max = planner.layout().f_max.clone();
        let q = s.object.start;
        for k in 0..120 {
            if k > 0 {
                let commanded: Vec<f64> = planner
                    .commands()
                    .iter()
                    .zip(&f_max)
                    .map(|(c, m)| c.force_n.min(*m))
                    .collect();
                if let Some(m) = delivered(&commanded) {
                    planner.set_measured_pushes(&m);
                }
            }
            planner
                .tick(0.01 * k as f64, q, [0.0; 3], &[])
                .expect("tick");
        }
        let e = planner.estimate();
        (e[4], e[5])
    };
    let unmeasured = run(&|_| None);
    let as_commanded = run(&|c| Some(c.to_vec()));
    let nothing = run(&|c| Some(vec![0.0; c.len()]));
    println!("F_x, F_y: unmeasured {unmeasured:?}, as commanded {as_commanded:?}, nothing delivered {nothing:?}");
    assert_eq!(unmeasured, as_commanded);
    assert!(
        unmeasured.0 > 1.0,
        "the lagging box raises the estimate: {unmeasured:?}"
    );
    assert!(
        nothing.0 < 0.5 * unmeasured.0,
        "a push that never arrived is not friction: {nothing:?} vs {unmeasured:?}"
    );
}

/// `planner.contact_from_robots`: each plan starts its contact coordinates where the robots'
/// fronts are (clamped to the contact ranges), not where the previous plan put them; switched
/// off, the measurement is ignored.
#[test]
fn measured_contacts_start_the_plan() {
    let start_d = |extra: &str, measured: [f64; 2]| {
        let s = scenario(extra);
        let mut p = planner(&s);
        let q = s.object.start;
        p.tick(0.0, q, [0.0; 3], &[]).expect("tick");
        p.set_measured_contacts(&measured);
        p.tick(0.01, q, [0.0; 3], &[]).expect("tick");
        let x = &p.plan().states[0];
        [x[6], x[7]]
    };
    let on = start_d("contact_from_robots = true", [0.12, -0.35]);
    assert!((on[0] - 0.12).abs() < 1e-12, "{on:?}");
    assert!((on[1] + 0.2).abs() < 1e-12, "clamped to the range: {on:?}");
    let off = start_d("contact_from_robots = false", [0.12, -0.35]);
    assert!(off[0].abs() < 0.05 && off[1].abs() < 0.05, "{off:?}");
    // A robot away from its face (NaN) keeps the plan's coordinate; the other is read.
    let partial = start_d("contact_from_robots = true", [f64::NAN, -0.35]);
    assert!(
        (partial[0] - off[0]).abs() < 1e-12,
        "{partial:?} vs {off:?}"
    );
    assert!((partial[1] + 0.2).abs() < 1e-12, "{partial:?}");
}

/// `planner.goal_hold_clf_weight`: the CLF penalty's weight is that value while the position
/// reference holds at the goal and 1 again once the object leaves the position tolerance; 1
/// keeps it unchanged throughout.
#[test]
fn the_clf_weighs_less_while_the_position_holds_at_the_goal() {
    let clf_weight = |p: &Planner| {
        p.mpc()
            .solver()
            .problem()
            .stage_constraints
            .get(TermNames::CLF)
            .expect("CLF term")
            .effective_weight()
    };
    for w in [0.0, 0.2, 1.0] {
        let s = scenario(&format!("goal_hold_clf_weight = {w}"));
        assert!(s.planner.clf);
        let mut p = planner(&s);
        let goal = s.object.goal;
        let tol = s.goal_tolerance_m;
        // Far from the goal: full weight.
        p.tick(0.0, [goal[0] - 3.0, goal[1], 0.0], [0.0; 3], &[])
            .expect("tick");
        assert_eq!(clf_weight(&p), 1.0, "w = {w}: far from the goal");
        // Inside the hold fraction of the tolerance, a yaw error left: the position holds.
        let near = [goal[0] - 0.2 * tol, goal[1], goal[2] + 0.5];
        p.tick(0.01, near, [0.0; 3], &[]).expect("tick");
        assert_eq!(clf_weight(&p), w, "w = {w}: holding at the goal");
        // Out of the position tolerance again: the hold ends, full weight again.
        p.tick(0.02, [goal[0] - 3.0 * tol, goal[1], 0.0], [0.0; 3], &[])
            .expect("tick");
        assert_eq!(clf_weight(&p), 1.0, "w = {w}: left the goal");
    }
}

/// With a hard CLF (`hard = ["clf"]`) there is no CLF penalty to weigh: the planner leaves it
/// as it is, and its ticks at the goal run like any other.
#[test]
fn a_hard_clf_is_left_as_it_is_at_the_goal() {
    let s = scenario("hard = [\"clf\"]");
    assert!(s.planner.goal_hold_clf_weight < 1.0);
    let mut p = planner(&s);
    let goal = s.object.goal;
    let tol = s.goal_tolerance_m;
    p.tick(0.0, [goal[0] - 3.0, goal[1], 0.0], [0.0; 3], &[])
        .expect("tick far from the goal");
    let near = [goal[0] - 0.2 * tol, goal[1], goal[2] + 0.5];
    p.tick(0.01, near, [0.0; 3], &[])
        .expect("tick holding at the goal");
    assert!(p
        .mpc()
        .solver()
        .problem()
        .stage_constraints
        .get(TermNames::CLF)
        .is_err());
}
