//! Decisions of the planner's tick, on the planner alone (no simulation: the measured state is
//! the test's):
//! - the adaptive law is frozen while the plan is blocked (SPEC 3.5): the object held at an
//!   obstacle's barrier, the plan's velocity near zero over its first second, the goal not
//!   reached; each of the three conditions is taken away in turn;
//! - the first solve, from rest: no line-search failure with Gauss-Newton on any shipped
//!   scenario, and the default (objective-exact) converges on nine of the ten.

use loco_manip_app::closed_loop::planner_layout;
use loco_manip_app::planner::runtime::{
    ObstacleObservation, Planner, PlannerSolverSettings, PlannerTick,
};
use loco_manip_app::scenario::{load_scenario, parse_scenario_str, Scenario};
use ocp_sqp::{HessianMode, SqpStatus};

/// Two Aliengos behind a 0.5 m box, one obstacle at (2, 2) on the diagonal they push along.
const SCENARIO: &str = include_str!("data/two_pushers_one_obstacle.toml");

/// 100 ticks of a planner steering to `goal`, with the object measured at `q` creeping at
/// `v` m/s along the diagonal and the obstacle observed at `obstacle`. Returns how many ticks
/// were frozen, the largest tracking error `|s_x|` and the friction estimate at the end.
fn ticks(
    s: &Scenario,
    goal: [f64; 3],
    q: [f64; 3],
    v: f64,
    obstacle: [f64; 2],
) -> (usize, f64, [f64; 3]) {
    let mut p = Planner::new(
        s.planner.clone(),
        planner_layout(s),
        goal,
        [s.goal_tolerance_m, s.goal_tolerance_rad],
        [0.25, 0.25],
        PlannerSolverSettings::default(),
    )
    .expect("planner");
    let obs = [ObstacleObservation {
        position: obstacle,
        velocity: [0.0; 2],
    }];
    let (mut frozen, mut s_max) = (0, 0.0f64);
    for k in 0..100 {
        let tick = p.tick(0.01 * k as f64, q, [v, v, 0.0], &obs).expect("tick");
        frozen += usize::from(tick.adaptation_frozen);
        s_max = s_max.max(tick.s[0].abs());
    }
    let e = p.estimate();
    (frozen, s_max, [e[4], e[5], e[6]])
}

#[test]
fn the_adaptation_freezes_only_while_the_plan_is_blocked() {
    let s = parse_scenario_str(SCENARIO, "freeze").expect("valid scenario");
    let r = planner_layout(&s).object_radii[0];
    let diag = |dist: f64| [2.0 - dist / 2f64.sqrt(), 2.0 - dist / 2f64.sqrt(), 0.0];
    // The object 2 cm outside its barrier circle; the goal 0.2 m inside it, 0.22 m away.
    let q = diag(r + 0.02);
    let unreachable = diag(r - 0.2);

    // Blocked: the barrier holds the plan, and the estimate does not move although the object
    // creeps (s != 0). The first tick has no plan yet to judge.
    let (frozen, s_max, est) = ticks(&s, unreachable, q, 0.02, [2.0, 2.0]);
    println!("blocked: {frozen} frozen, |s_x| <= {s_max:.2e}, estimate {est:?}");
    assert_eq!(frozen, 99);
    assert!(s_max > 1e-4, "the law sees a tracking error: {s_max:.2e}");
    assert_eq!(est, [0.0; 3], "a frozen law leaves its estimate");

    // The same state and goal with the obstacle far away: the plan moves to the goal, and the
    // law adapts to the same creep.
    let (frozen, s_max, est) = ticks(&s, unreachable, q, 0.02, [8.0, -6.0]);
    println!("obstacle away: {frozen} frozen, |s_x| <= {s_max:.2e}, estimate {est:?}");
    assert_eq!(frozen, 0);
    assert!(est[0] > 0.1, "{est:?}");

    // By the barrier with a goal along it: the plan moves the object, so it is not blocked.
    let along = [q[0] + 0.6, q[1] - 0.6, 0.0];
    let (frozen, _, _) = ticks(&s, along, q, 0.0, [2.0, 2.0]);
    assert_eq!(frozen, 0, "a plan that moves the object is not blocked");

    // A goal behind the team, far from the obstacle. The robots push only along +x and +y:
    // with the input bounds hard (soft ones let the plan pull by a newton), the plan cannot
    // move the object either, but no barrier holds it.
    let hard = parse_scenario_str(
        &SCENARIO.replace("adaptive = true", "adaptive = true\nhard = [\"bounds\"]"),
        "freeze-hard",
    )
    .expect("valid scenario");
    let behind = [q[0] - 1.0, q[1] - 1.0, 0.0];
    let (frozen, _, _) = ticks(&hard, behind, q, 0.0, [8.0, -6.0]);
    assert_eq!(frozen, 0, "away from every barrier the law is not frozen");

    // At rest by the barrier with the goal reached: not blocked.
    let at_goal = diag(r - 0.05);
    let (frozen, _, _) = ticks(&s, at_goal, q, 0.0, [2.0, 2.0]);
    assert_eq!(frozen, 0, "at the goal the law is not frozen");
}

/// The first tick of every shipped scenario, solved from rest with `settings`: the scenario's
/// name, the tick and the solver's objective.
fn first_solves(settings: PlannerSolverSettings) -> Vec<(String, PlannerTick, f64)> {
    let mut files: Vec<_> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios"))
        .expect("scenarios/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 10);
    files
        .iter()
        .map(|f| {
            let s = load_scenario(f).expect("valid scenario");
            let mut p = Planner::new(
                s.planner.clone(),
                planner_layout(&s),
                s.object.goal,
                [s.goal_tolerance_m, s.goal_tolerance_rad],
                [0.5 * s.object.length(), 0.5 * s.object.width()],
                settings,
            )
            .expect("planner");
            let obs: Vec<ObstacleObservation> = s
                .obstacles
                .iter()
                .map(|o| ObstacleObservation {
                    position: o.position_at(0.0),
                    velocity: o.velocity_at(0.0),
                })
                .collect();
            let tick = p.tick(0.0, s.object.start, [0.0; 3], &obs).expect("tick");
            let report = p.mpc().solver().report();
            println!(
                "{}: {:?} after {} iterations, objective {:.4}, KKT residual {:.1e}",
                s.name, tick.status, tick.iterations, report.objective, report.kkt_residual
            );
            (s.name.clone(), tick, report.objective)
        })
        .collect()
}

/// The CLF's node-wise yield scales its row by the barrier values where the row is evaluated,
/// as a weight held constant in the derivatives. When the line search's trial points took the
/// scale at their own states, the objective it compared was not the one the step was made
/// for: the step's predicted slope was -0.17 where the objective rose at +1.2, and the
/// Gauss-Newton first solves of Fig. 7 (both) and the hardware scenario (both) ended in
/// line-search failures. With the scale frozen for the solve
/// (`ocp_core::Constraint::frozen_row_scales`) none does. (The solves start at rest far from
/// every barrier, so their frozen scale is 1 at every node: this guards against scales taken
/// at the trial points again; that the CLF hands its scale to the solver is
/// `planner_terms.rs::clf_yields_to_the_barriers_node_by_node`.)
#[test]
fn no_gauss_newton_first_solve_of_a_shipped_scenario_fails_its_line_search() {
    let settings = PlannerSolverSettings {
        initial_hessian: HessianMode::GaussNewton,
        ..PlannerSolverSettings::default()
    };
    for (name, tick, _) in first_solves(settings) {
        assert!(!tick.failed, "{name}: {tick:?}");
        assert_ne!(tick.status, SqpStatus::LineSearchFailed, "{name}");
    }
}

/// The default first solve (8 Gauss-Newton iterations, then the objective's exact Hessian)
/// converges on every shipped scenario but the hardware one, whose plan runs a contact
/// coordinate into the model's saturation (docs/performance.md, session 23), and never fails
/// numerically; 200 Gauss-Newton iterations converge on Fig. 7 only.
#[test]
fn the_default_first_solve_converges_on_nine_shipped_scenarios_of_ten() {
    let solves = first_solves(PlannerSolverSettings::default());
    for (name, tick, _) in &solves {
        assert!(!tick.failed, "{name}: {tick:?}");
        if name != "paper-hardware" {
            assert_eq!(tick.status, SqpStatus::Converged, "{name}");
        }
    }
}

/// The robot barriers' saturation acts only in ticks whose object is within
/// `robot_cbf_saturation_radius_m` of the goal (docs/safety.md, session 25): the tick writes
/// the switch into the problem's parameters, and a saturated plan differs from a plain one
/// only there.
#[test]
fn the_robot_barriers_saturate_only_near_the_goal() {
    use loco_manip_app::planner::ParamLayout;
    let s = parse_scenario_str(SCENARIO, "saturation").expect("valid scenario");
    assert_eq!(s.planner.robot_cbf_saturation, 1.0);
    assert_eq!(s.planner.robot_cbf_saturation_radius_m, 1.0);
    let obs = [ObstacleObservation {
        position: [2.0, 2.0],
        velocity: [0.0; 2],
    }];
    let planner = |saturation: f64| {
        let mut config = s.planner.clone();
        config.robot_cbf_saturation = saturation;
        Planner::new(
            config,
            planner_layout(&s),
            [4.0, 4.0, 0.0],
            [s.goal_tolerance_m, s.goal_tolerance_rad],
            [0.25, 0.25],
            PlannerSolverSettings::default(),
        )
        .expect("planner")
    };
    // (object position, whether the saturation acts there): 5.1 m, 1.1 m, 0.9 m and 0.3 m
    // from the goal at (4, 4).
    let at = |d: f64| {
        let a = 4.0 - d / 2f64.sqrt();
        [a, a, 0.0]
    };
    for (q, near) in [
        (at(5.1), false),
        (at(1.1), false),
        (at(0.9), true),
        (at(0.3), true),
    ] {
        let (mut saturated, mut plain) = (planner(1.0), planner(0.0));
        saturated.tick(0.0, q, [0.0; 3], &obs).expect("tick");
        plain.tick(0.0, q, [0.0; 3], &obs).expect("tick");
        let off = saturated.mpc().solver().problem().parameters[ParamLayout::SATURATION_OFF];
        assert_eq!(off, if near { 0.0 } else { 1.0 }, "at {q:?}");
        let same = saturated.plan().inputs == plain.plan().inputs;
        assert_eq!(
            same,
            !near,
            "at {q:?}: the plans {}",
            if same { "agree" } else { "differ" }
        );
    }
}
