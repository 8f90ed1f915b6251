//! Scratch: runs the demo scenario at ideal fidelity with key overrides from the command line.
use loco_manip_app::closed_loop::{run_scenario, RunOptions};
use loco_manip_app::scenario::{parse_scenario_str_with_overrides, DEMO_SCENARIO};

fn main() {
    let mut overrides = vec![("fidelity".to_string(), "ideal".to_string())];
    let mut file = None;
    for a in std::env::args().skip(1) {
        if a.ends_with(".toml") {
            file = Some(a);
            continue;
        }
        let (k, v) = a.split_once('=').unwrap();
        overrides.push((k.into(), v.into()));
    }
    let s = match file {
        Some(f) => loco_manip_app::scenario::load_scenario_with_overrides(&f, &overrides).unwrap(),
        None => parse_scenario_str_with_overrides(DEMO_SCENARIO, "demo", &overrides).unwrap(),
    };
    for w in s.warnings() {
        println!("warning: {w}");
    }
    let log = run_scenario(&s, RunOptions { progress: false }).unwrap();
    let every: usize = std::env::var("EVERY")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    for r in log.ticks.iter().step_by(every) {
        println!(
            "t {:5.1} q [{:6.2} {:6.2} {:6.2}] v [{:5.2} {:5.2}] f [{:5.1} {:5.1}] d [{:5.2} {:5.2}] psi_f [{:5.1} {:5.1} {:5.2}] it {} ms {:.2} B {:.2}",
            r.t, r.q[0], r.q[1], r.q[2], r.qdot[0], r.qdot[1], r.robots[0].force_cmd_n, r.robots.get(1).map_or(0.0, |x| x.force_cmd_n),
            r.robots[0].d_m, r.robots.get(1).map_or(0.0, |x| x.d_m), r.psi_hat[4], r.psi_hat[5], r.psi_hat[6], r.iterations, r.solve_ms, r.barrier_object_m
        );
    }
    println!("{}", serde_json::to_string_pretty(&log.summary).unwrap());
}
