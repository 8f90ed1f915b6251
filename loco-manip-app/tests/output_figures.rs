//! The figures of a run: a synthetic run (the object along a quarter circle, two robots, a
//! static and a moving obstacle) gives four valid-looking SVGs; odd runs (no ticks, no robots,
//! no obstacles, NaN values) still give files and no panic.

use std::f64::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};

use loco_manip_app::closed_loop::{
    Collisions, PlannerStats, RobotMpcStats, RobotRecord, RunLog, Summary, TickRecord,
};
use loco_manip_app::output::figures::{write_comparison_figures, write_figures, FigureError};

const FILES: [&str; 4] = [
    "paths.svg",
    "forces.svg",
    "clearances.svg",
    "adaptation.svg",
];

fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("output_figures")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&dir);
    dir
}

fn summary(scenario: &str, ticks: usize, duration: f64) -> Summary {
    Summary {
        scenario: scenario.to_string(),
        fidelity: "ideal".to_string(),
        reached_goal: true,
        time_to_goal_s: Some(duration - 1.0),
        final_position_error_m: 0.01,
        final_yaw_error_rad: 0.0,
        path_length_m: 4.0 * FRAC_PI_2,
        min_clearance_object_m: 0.2,
        min_clearance_robots_m: vec![0.3, 0.4],
        min_barrier_object_m: 0.05,
        min_barrier_robots_m: vec![0.1, 0.2],
        collisions: Collisions::default(),
        planner: PlannerStats {
            ticks,
            solve_ms: None,
            failures: 0,
        },
        robot_mpc: RobotMpcStats {
            solves: 0,
            robots_fallen: 0,
            solve_ms: None,
            failures: 0,
        },
        psi_hat_final: vec![0.0; 7],
        simulated_s: duration,
        wall_s: 1.0,
        real_time_factor: duration,
        stopped: None,
    }
}

/// The object's centre moves along a quarter circle of radius 4 m about (0, 4), turning with
/// it; one robot pushes on the `-x` face, one on the `-y` face; a static obstacle stands
/// outside the arc and one walks across it. `dt` sets the tick count; `scale` distorts the
/// run a little (for comparisons).
fn quarter_circle(scenario: &str, duration: f64, dt: f64, scale: f64) -> RunLog {
    let size = [0.5, 0.5];
    let robot_sizes = [[0.65, 0.3], [0.6, 0.3]];
    let static_obstacle = [3.4 * scale, 0.9];
    let (radii, barriers) = (vec![0.3, 0.25], vec![0.8, 0.75]);
    let n = (duration / dt).round() as usize + 1;
    let ticks = (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let s = t / duration;
            let th = FRAC_PI_2 * (3.0 * s * s - 2.0 * s * s * s);
            let r = 4.0 * scale;
            let p = [r * th.sin(), r - r * th.cos()];
            let yaw = th;
            let (sn, cs) = yaw.sin_cos();
            let moving = [0.5 + 2.5 * s, 4.5 - 3.0 * s];
            let obstacles = vec![static_obstacle, moving];
            let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
            let barrier_object = obstacles
                .iter()
                .zip(&barriers)
                .map(|(o, rb)| dist(*o, p) - rb)
                .fold(f64::INFINITY, f64::min);
            let clearance_object = obstacles
                .iter()
                .zip(&radii)
                .map(|(o, ro)| dist(*o, p) - ro - 0.25)
                .fold(f64::INFINITY, f64::min);
            let centres = [
                [p[0] - cs * 0.6, p[1] - sn * 0.6],
                [p[0] + sn * 0.55, p[1] - cs * 0.55],
            ];
            let yaws = [yaw, yaw + FRAC_PI_2];
            let robots: Vec<RobotRecord> = (0..2)
                .map(|i| {
                    let c = centres[i];
                    let clearance = obstacles
                        .iter()
                        .zip(&radii)
                        .map(|(o, ro)| dist(*o, c) - ro - 0.2)
                        .fold(f64::INFINITY, f64::min);
                    let f = 20.0 + 10.0 * (t + i as f64).sin();
                    RobotRecord {
                        force_cmd_n: f,
                        force_plan_n: f,
                        force_meas_n: f + 1.5 * (7.0 * t).sin(),
                        d_m: 0.0,
                        contact_world: c,
                        pose: [c[0], c[1], yaws[i]],
                        clearance_m: clearance,
                        grf_n: [0.0; 3],
                        trunk_height_tilt: [0.4, 0.0, 0.0],
                    }
                })
                .collect();
            let barrier_robots = centres
                .iter()
                .map(|c| {
                    obstacles
                        .iter()
                        .map(|o| dist(*o, *c) - 0.6)
                        .fold(f64::INFINITY, f64::min)
                })
                .collect();
            let a = scale * (1.0 - (-t / 3.0).exp());
            let mut tick = TickRecord {
                t,
                q: [p[0], p[1], yaw],
                qdot: [0.0; 3],
                robots,
                obstacles,
                solve_ms: 0.3,
                iterations: 2,
                failed: false,
                step_length: 1.0,
                adaptation_frozen: false,
                psi_hat: [
                    2.0 * a,
                    0.1 * a,
                    0.05 * a,
                    -0.03 * a,
                    23.0 * a,
                    -5.0 * a,
                    1.2 * a,
                ],
                s: [0.0; 3],
                clearance_object_m: clearance_object,
                barrier_object_m: barrier_object,
                barrier_robots_m: barrier_robots,
            };
            // Odd values the figures must skip.
            if k == n / 3 {
                tick.robots[0].force_cmd_n = f64::NAN;
                tick.psi_hat[4] = f64::INFINITY;
                tick.clearance_object_m = f64::NAN;
            }
            if k == n / 2 {
                tick.q[0] = f64::NAN;
            }
            tick
        })
        .collect::<Vec<_>>();
    let goal = [4.0 * scale, 4.0 * scale, FRAC_PI_2];
    RunLog {
        summary: summary(scenario, ticks.len(), duration),
        ticks,
        object_size_m: size,
        robot_sizes_m: robot_sizes.to_vec(),
        robot_names: vec!["aliengo".to_string(), "go1".to_string()],
        obstacle_radii_m: radii,
        obstacle_barrier_radii_m: barriers,
        start: [0.0, 0.0, 0.0],
        goal,
        goal_tolerance_m: 0.1,
        footholds: Vec::new(),
    }
}

/// Each figure in `dir` names the run `name` (a comparison's other runs).
fn assert_each_names(dir: &Path, name: &str) {
    for file in FILES {
        let svg = std::fs::read_to_string(dir.join(file)).unwrap();
        assert!(svg.contains(name), "{file} does not name {name}");
    }
}

/// Checks that each figure exists, looks like SVG, names `name` and draws a line.
fn check_svgs(paths: &[PathBuf], dir: &Path, name: &str) {
    check_svg_files(paths, dir, name, true);
}

/// The figure files are all there, returned, well-formed, name the run and print no NaN;
/// with `drawn`, each draws a line too.
fn check_svg_files(paths: &[PathBuf], dir: &Path, name: &str, drawn: bool) {
    assert_eq!(paths.len(), FILES.len());
    for file in FILES {
        let path = dir.join(file);
        assert!(paths.contains(&path), "{} not returned", path.display());
        let svg = std::fs::read_to_string(&path).unwrap();
        let head = svg.trim_start();
        assert!(
            head.starts_with("<svg") || head.starts_with("<?xml"),
            "{file} does not start like SVG"
        );
        assert!(svg.trim_end().ends_with("</svg>"), "{file} has no </svg>");
        assert!(svg.contains(name), "{file} does not name {name}");
        assert!(
            !drawn || svg.contains("<polyline") || svg.contains("<path"),
            "{file} draws no line"
        );
        assert!(!svg.contains("NaN"), "{file} prints a NaN");
        assert!(svg.len() < 2_000_000, "{file} is {} bytes", svg.len());
    }
}

#[test]
fn synthetic_run_gives_four_svgs() {
    let log = quarter_circle("quarter-circle", 20.0, 0.005, 1.0);
    assert!(log.ticks.len() > 2000, "decimation is exercised");
    let dir = out_dir("single");
    let t = std::time::Instant::now();
    let paths = write_figures(&log, &dir).unwrap();
    let elapsed = t.elapsed();
    check_svgs(&paths, &dir, "quarter-circle");
    let top = std::fs::read_to_string(dir.join("paths.svg")).unwrap();
    for label in [
        "robot 1 (aliengo)",
        "robot 2 (go1)",
        "goal",
        "start",
        "obstacle",
    ] {
        assert!(top.contains(label), "paths.svg legend lacks {label}");
    }
    let adaptation = std::fs::read_to_string(dir.join("adaptation.svg")).unwrap();
    for label in ["F_x (N)", "M_z (N m)", "m r_Gy (kg m)"] {
        assert!(adaptation.contains(label), "adaptation.svg lacks {label}");
    }
    assert!(elapsed.as_secs_f64() < 5.0, "figures took {elapsed:?}");
}

/// With one sliding-friction magnitude (`planner.isotropic_friction`) the two estimates are
/// one line, labelled as such.
#[test]
fn tied_friction_estimates_are_one_labelled_line() {
    let mut log = quarter_circle("tied", 10.0, 0.01, 1.0);
    for t in log.ticks.iter_mut() {
        t.psi_hat[5] = t.psi_hat[4];
    }
    let dir = out_dir("tied");
    write_figures(&log, &dir).unwrap();
    let adaptation = std::fs::read_to_string(dir.join("adaptation.svg")).unwrap();
    assert!(
        adaptation.contains("F_x = F_y (N)"),
        "adaptation.svg lacks the tied label"
    );
    // "F_y (N)" appears only inside the tied label: no separate F_y entry.
    assert_eq!(adaptation.matches("F_y (N)").count(), 1);
}

#[test]
fn comparison_overlays_runs() {
    let a = quarter_circle("quarter-circle", 20.0, 0.01, 1.0);
    let b = quarter_circle("quarter-circle-wide", 24.0, 0.01, 1.1);
    let dir = out_dir("compare");
    let paths = write_comparison_figures(&[("adaptive", &a), ("wide", &b)], &dir).unwrap();
    check_svgs(&paths, &dir, "adaptive");
    assert_each_names(&dir, "wide");
}

#[test]
fn odd_runs_still_give_files() {
    // No ticks at all.
    let mut empty = quarter_circle("empty-run", 1.0, 0.5, 1.0);
    empty.ticks.clear();
    let dir = out_dir("empty");
    let paths = write_figures(&empty, &dir).unwrap();
    check_svgs(&paths, &dir, "empty-run");

    // No robots, no obstacles, and every value NaN.
    let mut bare = quarter_circle("bare-run", 2.0, 0.1, 1.0);
    bare.robot_names.clear();
    bare.robot_sizes_m.clear();
    bare.obstacle_radii_m.clear();
    bare.obstacle_barrier_radii_m.clear();
    for t in &mut bare.ticks {
        t.robots.clear();
        t.obstacles.clear();
        t.barrier_robots_m.clear();
        t.q = [f64::NAN; 3];
        t.psi_hat = [f64::NAN; 7];
        t.clearance_object_m = f64::INFINITY;
        t.barrier_object_m = f64::NAN;
    }
    bare.object_size_m = [f64::NAN, 0.0];
    bare.goal_tolerance_m = f64::NAN;
    let dir = out_dir("bare");
    for file in FILES {
        // write_figures must work whether or not the directory exists.
        assert!(!dir.join(file).exists());
    }
    let paths = write_figures(&bare, &dir).unwrap();
    check_svg_files(&paths, &dir, "bare-run", false);

    // A single tick (zero time span) and mismatched lengths.
    let mut one = quarter_circle("one-tick", 1.0, 1.0, 1.0);
    one.ticks.truncate(1);
    one.ticks[0].barrier_robots_m.pop();
    one.obstacle_radii_m.pop();
    let dir = out_dir("one");
    let paths = write_figures(&one, &dir).unwrap();
    check_svg_files(&paths, &dir, "one-tick", false);

    // Comparisons of nothing, and of an empty run with a full one.
    let full = quarter_circle("full", 5.0, 0.1, 1.0);
    let dir = out_dir("compare-none");
    let paths = write_comparison_figures(&[], &dir).unwrap();
    check_svg_files(&paths, &dir, "", false);
    let dir = out_dir("compare-odd");
    let paths = write_comparison_figures(&[("empty", &empty), ("full", &full)], &dir).unwrap();
    check_svgs(&paths, &dir, "full");
    assert_each_names(&dir, "empty");
}

#[test]
fn unwritable_directory_is_an_error_naming_it() {
    let dir = out_dir("blocked");
    std::fs::create_dir_all(dir.parent().unwrap()).unwrap();
    std::fs::write(&dir, "a file, not a directory").unwrap();
    let log = quarter_circle("blocked", 1.0, 0.1, 1.0);
    let err = write_figures(&log, &dir).unwrap_err();
    assert!(matches!(err, FigureError::CreateDir { .. }), "{err}");
    assert!(err.to_string().contains("blocked"), "{err}");
    std::fs::remove_file(&dir).unwrap();
}
