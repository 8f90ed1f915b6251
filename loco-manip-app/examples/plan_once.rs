//! Scratch: one converged plan from a scenario's start, with the robot and object barrier
//! values along it. `cargo run --release -p loco-manip-app --example plan_once -- FILE [KEY=VALUE...]`
//! (`PLAN_HESSIAN=gauss-newton|exact|exact-objective` and `PLAN_WARMUP=N` choose the first
//! solve's Hessian and Gauss-Newton warm-up; `PLAN_TIMES=R` repeats the first solve R times and
//! prints its best wall time)
use loco_manip_app::closed_loop::planner_layout;
use loco_manip_app::object::Rotation;
use loco_manip_app::planner::{ObstacleObservation, Planner, PlannerSolverSettings, RobotCbf};
use loco_manip_app::scenario::load_scenario_with_overrides;
use ocp_sqp::HessianMode;

fn main() {
    let mut args = std::env::args().skip(1);
    let file = args.next().expect("scenario file");
    let overrides: Vec<(String, String)> = args
        .map(|a| {
            let (k, v) = a.split_once('=').unwrap();
            (k.to_string(), v.to_string())
        })
        .collect();
    let s = load_scenario_with_overrides(&file, &overrides).unwrap();
    let layout = planner_layout(&s);
    let half = [0.5 * s.object.length(), 0.5 * s.object.width()];
    let mut solver_settings = PlannerSolverSettings::default();
    match std::env::var("PLAN_HESSIAN").as_deref() {
        Ok("gauss-newton") => solver_settings.initial_hessian = HessianMode::GaussNewton,
        Ok("exact") => solver_settings.initial_hessian = HessianMode::Exact,
        Ok("exact-objective") => solver_settings.initial_hessian = HessianMode::ExactObjective,
        Ok(other) => panic!("PLAN_HESSIAN: unknown mode {other}"),
        Err(_) => {}
    }
    if let Ok(w) = std::env::var("PLAN_WARMUP") {
        solver_settings.initial_gauss_newton_warmup = w.parse().expect("PLAN_WARMUP: a count");
    }
    let times: usize = std::env::var("PLAN_TIMES").map_or(1, |t| t.parse().expect("PLAN_TIMES"));
    let new_planner = || {
        Planner::new(
            s.planner.clone(),
            layout.clone(),
            s.object.goal,
            [s.goal_tolerance_m, s.goal_tolerance_rad],
            half,
            solver_settings,
        )
        .unwrap()
    };
    let mut planner = new_planner();
    let obs: Vec<ObstacleObservation> = s
        .obstacles
        .iter()
        .map(|o| ObstacleObservation {
            position: o.position,
            velocity: [0.0; 2],
        })
        .collect();
    let mut best = f64::INFINITY;
    for _ in 1..times {
        let mut p = new_planner();
        let t = p.tick(0.0, s.object.start, [0.0; 3], &obs).unwrap();
        best = best.min(t.solve_time.as_secs_f64() * 1e3);
    }
    let tick = planner.tick(0.0, s.object.start, [0.0; 3], &obs).unwrap();
    best = best.min(tick.solve_time.as_secs_f64() * 1e3);
    println!("first solve: best of {times} {best:.2} ms");
    let report = planner.mpc().solver().report().clone();
    println!(
        "{:?} after {} iterations, objective {:.4}{}; {} line-search trial(s) not finite",
        report.status,
        tick.iterations,
        report.objective,
        report
            .converged_by
            .map(|c| format!(" ({c:?} test)"))
            .unwrap_or_default(),
        report.nonfinite_trials,
    );
    if let Some(f) = &report.failure {
        println!("  failure: {f}");
    }
    for c in &report.constraints {
        println!("  {}: min h {:.3} at node {}", c.name, c.min_value, c.node);
    }
    let plan = planner.plan();
    for (k, x) in plan.states.iter().enumerate().step_by(5) {
        let rot = Rotation::new(x[2]);
        let mut line = format!(
            "k {k:2} p ({:.2}, {:.2}) yaw {:.2} v ({:.2}, {:.2}) d {:?}",
            x[0],
            x[1],
            x[2],
            x[3],
            x[4],
            &x.as_slice()[6..6 + layout.model.robots()]
        );
        if layout.model.contact_lag_s.is_some() {
            line += &format!(" sliding {:?}", &x.as_slice()[6 + layout.model.robots()..]);
        }
        for (i, site) in layout.model.sites.iter().enumerate() {
            let (c, _) = RobotCbf::robot_centre(site, &rot, x.as_slice(), x[6 + i], 0.0);
            for (j, o) in obs.iter().enumerate() {
                let b =
                    (c[0] - o.position[0]).hypot(c[1] - o.position[1]) - layout.robot_radii[i][j];
                line += &format!(" Brob{i}{j} {b:.2}");
            }
        }
        if k < plan.inputs.len() {
            line += &format!(
                " u {:?}",
                plan.inputs[k]
                    .as_slice()
                    .iter()
                    .map(|v| (v * 100.0).round() / 100.0)
                    .collect::<Vec<_>>()
            );
        }
        println!("{line}");
    }
}
