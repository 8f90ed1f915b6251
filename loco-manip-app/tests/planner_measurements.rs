//! What the planner takes from the robots at `full` fidelity: their measured pushes
//! (`planner.adapt_on_measured_push`) and where their fronts are along their faces
//! (`planner.contact_from_robots`).

use loco_manip_app::closed_loop::planner_layout;
use loco_manip_app::planner::runtime::{Planner, PlannerSolverSettings};
use loco_manip_app::scenario::{parse_scenario_str, Scenario};

const BASE: &str = r#"
name = "planner-measurements"
duration_s = 24.0
fidelity = "full"
goal_tolerance_m = 0.1
goal_tolerance_rad = 0.2

[object]
size_m = [0.5, 0.5, 0.5]
mass_kg = 8.0
ground_friction = 0.4
start = [0.0, 0.0, 0.0]
goal = [12.0, 0.0, 0.0]

[planner]
nominal_mass_kg = 6.0
EXTRA

[[robots]]
model = "aliengo"
face = "-x"
d_range_m = [-0.2, 0.2]

[[robots]]
model = "aliengo"
face = "-y"
d_range_m = [-0.2, 0.2]
"#;

fn scenario(extra: &str) -> Scenario {
    parse_scenario_str(&BASE.replace("EXTRA", extra), "planner-measurements").expect("valid")
}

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
    let start_d = |extra: &str| {
        let s = scenario(extra);
        let mut p = planner(&s);
        let q = s.object.start;
        p.tick(0.0, q, [0.0; 3], &[]).expect("tick");
        p.set_measured_contacts(&[0.12, -0.35]);
        p.tick(0.01, q, [0.0; 3], &[]).expect("tick");
        let x = &p.plan().states[0];
        [x[6], x[7]]
    };
    let on = start_d("contact_from_robots = true");
    assert!((on[0] - 0.12).abs() < 1e-12, "{on:?}");
    assert!((on[1] + 0.2).abs() < 1e-12, "clamped to the range: {on:?}");
    let off = start_d("contact_from_robots = false");
    assert!(off[0].abs() < 0.05 && off[1].abs() < 0.05, "{off:?}");
}
