//! S1 of BENCHMARKS.md: the whole loop at `full` fidelity.
//!
//! `sim/s1_fig5_full_10s`: ten simulated seconds of the Fig. 5 adaptive scenario (planner at
//! 100 Hz, robot MPCs at their rates, physics at 1 kHz), one thread. `sim/sweep_throughput`:
//! a 16-run sweep of that run (seeds 0-15, 1 mm / 2 mrad estimate noise so the runs differ)
//! on a rayon pool with one thread per core; runs per minute = 16 / (time per iteration in
//! minutes).

use criterion::Criterion;
use loco_manip_app::closed_loop::{run_scenario, RunOptions};
use loco_manip_app::scenario::{load_scenario, Scenario};
use rayon::prelude::*;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn s1_scenario() -> Scenario {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper_fig5_adaptive.toml");
    let mut s = load_scenario(&path).expect("the shipped Fig. 5 scenario loads");
    s.duration_s = 10.0;
    s
}

fn s1(c: &mut Criterion) {
    let scenario = s1_scenario();
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(60));
    group.bench_function("s1_fig5_full_10s", |b| {
        b.iter(|| black_box(run_scenario(&scenario, RunOptions::default()).expect("S1 runs")))
    });
    let runs: Vec<Scenario> = (0..16)
        .map(|seed| {
            let mut s = scenario.clone();
            s.seed = seed;
            s.sim.position_noise_std_m = 0.001;
            s.sim.yaw_noise_std_rad = 0.002;
            s
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(std::thread::available_parallelism().map_or(2, |n| n.get()))
        .build()
        .expect("a rayon pool");
    group.measurement_time(Duration::from_secs(120));
    group.bench_function("sweep_throughput", |b| {
        b.iter(|| {
            pool.install(|| {
                runs.par_iter()
                    .map(|s| {
                        run_scenario(s, RunOptions::default())
                            .expect("sweep run")
                            .summary
                            .reached_goal
                    })
                    .filter(|r| *r)
                    .count()
            })
        })
    });
    group.finish();
}

criterion::criterion_group!(benches, s1);
