//! The planner's worker threads change the speed of a closed loop, not its numbers: runs on
//! one, two and three threads record the same ticks bit for bit (every field but the solve
//! times), at both fidelities.

use loco_manip_app::closed_loop::{run_scenario, RunLog, RunOptions};
use loco_manip_app::scenario::load_scenario_with_overrides;

fn run(fidelity: &str, duration_s: f64, threads: usize) -> RunLog {
    let overrides = [
        ("fidelity".to_string(), format!("\"{fidelity}\"")),
        ("duration_s".to_string(), duration_s.to_string()),
    ];
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper_fig5_adaptive.toml"
    );
    let scenario = load_scenario_with_overrides(path, &overrides).expect("valid scenario");
    let mut log = run_scenario(
        &scenario,
        RunOptions {
            progress: false,
            threads,
        },
    )
    .expect("runs");
    for t in &mut log.ticks {
        t.solve_ms = 0.0;
    }
    log
}

#[test]
fn closed_loops_on_several_threads_are_the_serial_loop_bit_for_bit() {
    for (fidelity, duration) in [("ideal", 4.0), ("full", 1.5)] {
        let serial = run(fidelity, duration, 1);
        assert!(serial.ticks.len() > 100, "{} ticks", serial.ticks.len());
        // The plans push: the comparison is not of a loop at rest. (The object, held by
        // static friction, starts to move after about 5.5 s.)
        let pushing = serial
            .ticks
            .iter()
            .filter(|t| t.robots.iter().any(|r| r.force_cmd_n > 5.0))
            .count();
        assert!(pushing > 50, "{pushing} ticks with a push above 5 N");
        for threads in [2, 3] {
            let parallel = run(fidelity, duration, threads);
            assert_eq!(serial.ticks.len(), parallel.ticks.len());
            for (a, b) in serial.ticks.iter().zip(&parallel.ticks) {
                // Debug formatting prints every float exactly (shortest round trip).
                assert_eq!(
                    format!("{a:?}"),
                    format!("{b:?}"),
                    "{fidelity}, {threads} threads, t = {}",
                    a.t
                );
            }
        }
    }
}
