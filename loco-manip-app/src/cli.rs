//! The commands of the `loco-manip` binary, as library functions (so tests can drive them).

use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

use crate::closed_loop::{run_scenario, RunError, RunLog, RunOptions, Summary};
use crate::output::files::{
    create_dir, write_json, write_push_trajectory, write_run, write_text, WriteError,
};
use crate::scenario::{
    demo_scenario, load_push_file, load_scenario, load_scenario_with_overrides, Scenario,
    ScenarioError,
};
use crate::sim::{simulate_pushes_with, BodySettings};

/// A command's failure: bad input (exit 2), a run that stopped because what it simulates
/// cannot go on (exit 1), or an internal failure (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input is wrong: a message naming the file, the key and the reason.
    #[error("{0}")]
    Input(String),
    /// The run stopped part-way: its simulation diverged (the planner's model does not fit
    /// the object, for example).
    #[error("run stopped: {0}")]
    Stopped(String),
    /// Something failed that is not the input's fault.
    #[error("internal failure: {0}")]
    Internal(String),
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Stopped(_) | CliError::Internal(_) => 1,
        }
    }
}

impl From<ScenarioError> for CliError {
    fn from(e: ScenarioError) -> Self {
        CliError::Input(e.to_string())
    }
}

impl From<WriteError> for CliError {
    fn from(e: WriteError) -> Self {
        CliError::Internal(e.to_string())
    }
}

impl From<RunError> for CliError {
    fn from(e: RunError) -> Self {
        match e {
            RunError::Unsupported(m) => CliError::Input(m),
            RunError::Diverged { message, .. } => CliError::Stopped(message),
            other => CliError::Internal(other.to_string()),
        }
    }
}

fn parse_overrides(set: &[String]) -> Result<Vec<(String, String)>, CliError> {
    set.iter()
        .map(|s| {
            s.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .ok_or_else(|| CliError::Input(format!("--set {s}: expected KEY=VALUE")))
        })
        .collect()
}

/// Creates `dir` (and its parents) and checks that files can be written in it, before any
/// simulation runs: an output folder that cannot be written is bad input (`--out`, exit 2
/// naming the folder and the reason), not a failure found after the run.
fn prepare_output_dir(dir: &Path) -> Result<(), CliError> {
    let bad = |e: std::io::Error| {
        CliError::Input(format!("--out: cannot write into {}: {e}", dir.display()))
    };
    std::fs::create_dir_all(dir).map_err(bad)?;
    // Named by the process, so that runs writing into one folder at once do not collide.
    let probe = dir.join(format!(".loco-manip-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(bad)?;
    std::fs::remove_file(&probe).map_err(bad)?;
    Ok(())
}

/// An output folder made ready by [`prepare_output_dir`], with the folders that call created,
/// so that a command failing before it writes anything leaves no empty folders behind.
struct OutputDir {
    /// Created folders, deepest first.
    created: Vec<PathBuf>,
}

impl OutputDir {
    fn prepare(dir: &Path) -> Result<Self, CliError> {
        let mut created = Vec::new();
        let mut at = Some(dir);
        while let Some(d) = at {
            if d.as_os_str().is_empty() || d.exists() {
                break;
            }
            created.push(d.to_path_buf());
            at = d.parent();
        }
        let out = Self { created };
        match prepare_output_dir(dir) {
            Ok(()) => Ok(out),
            Err(e) => {
                out.discard();
                Err(e)
            }
        }
    }

    /// Removes the folders this made, deepest first (`remove_dir` refuses any that is not
    /// empty, so nothing written is lost).
    fn discard(self) {
        for d in &self.created {
            let _ = std::fs::remove_dir(d);
        }
    }
}

/// Runs a scenario and writes its files into `out/<name>/`; prints where and the outcome.
fn run_and_write(scenario: &Scenario, out: &Path, options: RunOptions) -> Result<RunLog, CliError> {
    let dir = out.join(&scenario.name);
    let prepared = OutputDir::prepare(&dir)?;
    run_into(scenario, &dir, options).inspect_err(|_| prepared.discard())
}

/// [`run_and_write`] into a folder already prepared.
fn run_into(scenario: &Scenario, dir: &Path, options: RunOptions) -> Result<RunLog, CliError> {
    for w in scenario.warnings() {
        eprintln!("warning: {}: {w}", scenario.file.display());
    }
    let log = match run_scenario(scenario, options) {
        Ok(log) => log,
        Err(RunError::Diverged { message, log }) => {
            // The run up to the divergence, for a look at what went wrong.
            return Err(match write_run(dir, &log) {
                Ok(_) => CliError::Stopped(format!(
                    "{message}; the run up to then is in {}",
                    dir.display()
                )),
                Err(e) => CliError::Stopped(format!(
                    "{message}; the run up to then could not be written: {e}"
                )),
            });
        }
        Err(e) => return Err(e.into()),
    };
    write_run(dir, &log)?;
    print_outcome(&log.summary, dir);
    Ok(log)
}

fn print_outcome(s: &Summary, dir: &Path) {
    let goal = match s.time_to_goal_s {
        Some(t) => format!("reached the goal at {t:.1} s"),
        None => format!(
            "did not reach the goal (final error {:.2} m)",
            s.final_position_error_m
        ),
    };
    let robots = if s.fidelity == "full" {
        let mpc = s.robot_mpc.solve_ms.map_or(0.0, |t| t.median);
        format!(
            "; robots touched each other {}, ran into the object {}, {} fell; robot MPC median {mpc:.2} ms",
            times(s.collisions.robot_robot),
            times(s.collisions.robot_object),
            s.robot_mpc.robots_fallen
        )
    } else {
        String::new()
    };
    // Without obstacles the summary's clearances are a large stand-in (JSON has no infinity).
    let clearances = if s.min_clearance_object_m >= 1e8 {
        "no obstacles".to_string()
    } else {
        format!(
            "min clearance object {:.2} m, robots {}",
            s.min_clearance_object_m,
            fmt_list(&s.min_clearance_robots_m)
        )
    };
    // Failed ticks (the previous plan kept) are said, not only written into summary.json.
    let failures = if s.planner.failures > 0 {
        format!(
            ", {} of {} ticks failed (previous plan kept)",
            s.planner.failures, s.planner.ticks
        )
    } else {
        String::new()
    };
    let robot_failures = if s.robot_mpc.failures > 0 {
        format!("; robot MPC failures {}", s.robot_mpc.failures)
    } else {
        String::new()
    };
    println!(
        "{}: {goal}; {clearances}; obstacle contacts: object {}, robots {}{robots}{robot_failures}; planner median {:.2} ms, p99 {:.2} ms{failures}; {:.1} s simulated in {:.1} s ({:.0}x real time) -> {}",
        s.scenario,
        s.collisions.object_obstacle,
        s.collisions.robot_obstacle,
        s.planner.solve_ms.map_or(0.0, |t| t.median),
        s.planner.solve_ms.map_or(0.0, |t| t.p99),
        s.simulated_s,
        s.wall_s,
        s.real_time_factor,
        dir.display()
    );
}

/// `n` times, in words (`once`, `twice`, `3 times`).
fn times(n: usize) -> String {
    match n {
        1 => "once".to_string(),
        2 => "twice".to_string(),
        n => format!("{n} times"),
    }
}

fn fmt_list(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.2}")).collect();
    format!("[{}]", parts.join(", "))
}

/// The planner's threads for a single run when `--threads` is not given: 2 on a machine with
/// at least 2 cores, else 1. A second thread takes half of each horizon's stages (the plans
/// are the same bits); more threads gain less on the paper's 50-node horizons and keep more
/// cores busy (docs/performance.md, session 22).
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(2))
}

/// `loco-manip run FILE [--out DIR] [--set KEY=VALUE]...`.
///
/// # Errors
/// Bad input or a failed run.
pub fn run(file: &Path, out: &Path, set: &[String], options: RunOptions) -> Result<(), CliError> {
    let overrides = parse_overrides(set)?;
    let scenario = load_scenario_with_overrides(file, &overrides)?;
    run_and_write(&scenario, out, options).map(|_| ())
}

/// `loco-manip demo`: the embedded Fig. 5 adaptive scenario at `full` fidelity.
///
/// # Errors
/// A failed run.
pub fn demo(out: &Path, options: RunOptions) -> Result<(), CliError> {
    let scenario = demo_scenario()?;
    run_and_write(&scenario, out, options).map(|_| ())
}

/// One line of `comparison.json`.
#[derive(Debug, Serialize)]
struct Comparison<'a> {
    file: String,
    summary: &'a Summary,
}

/// `loco-manip compare FILE FILE... [--out DIR]`.
///
/// # Errors
/// Bad input or a failed run.
pub fn compare(files: &[PathBuf], out: &Path, options: RunOptions) -> Result<(), CliError> {
    if files.len() < 2 {
        return Err(CliError::Input(format!(
            "compare: needs at least two scenario files to compare, got {} (use `loco-manip run` for one)",
            files.len()
        )));
    }
    let scenarios = files
        .iter()
        .map(load_scenario)
        .collect::<Result<Vec<_>, _>>()?;
    for (i, a) in scenarios.iter().enumerate() {
        if let Some(b) = scenarios[..i].iter().find(|b| b.name == a.name) {
            return Err(CliError::Input(format!(
                "{}: name: \"{}\" is also the name of {}: their outputs would overwrite each other",
                a.file.display(),
                a.name,
                b.file.display()
            )));
        }
    }
    // Every folder is checked before the first run; a failure removes the empty ones made.
    let mut prepared = Vec::new();
    for a in &scenarios {
        match OutputDir::prepare(&out.join(&a.name)) {
            Ok(p) => prepared.push(p),
            Err(e) => {
                prepared.into_iter().for_each(OutputDir::discard);
                return Err(e);
            }
        }
    }
    let mut logs = Vec::new();
    for s in &scenarios {
        match run_into(s, &out.join(&s.name), options) {
            Ok(log) => logs.push(log),
            Err(e) => {
                prepared.into_iter().for_each(OutputDir::discard);
                return Err(e);
            }
        }
    }
    let names: Vec<&str> = scenarios.iter().map(|s| s.name.as_str()).collect();
    let mut dir_name = format!("compare-{}", names.join("-"));
    dir_name.truncate(120);
    let dir = out.join(dir_name);
    create_dir(&dir)?;
    let rows: Vec<Comparison> = scenarios
        .iter()
        .zip(&logs)
        .map(|(s, l)| Comparison {
            file: s.file.display().to_string(),
            summary: &l.summary,
        })
        .collect();
    write_json(&dir.join("comparison.json"), &rows)?;
    let pairs: Vec<(&str, &RunLog)> = names.iter().copied().zip(logs.iter()).collect();
    crate::output::figures::write_comparison_figures(&pairs, &dir)
        .map_err(|e| CliError::Internal(e.to_string()))?;
    let table = comparison_table(&logs);
    print!("{table}");
    write_text(&dir.join("comparison.txt"), &table)?;
    println!("-> {}", dir.display());
    Ok(())
}

fn comparison_table(logs: &[RunLog]) -> String {
    let mut t = format!(
        "{:<32} {:>7} {:>9} {:>9} {:>11} {:>18} {:>10} {:>10} {:>8}\n",
        "scenario",
        "goal",
        "t_goal_s",
        "err_m",
        "clear_obj_m",
        "clear_robots_m",
        "collisions",
        "median_ms",
        "rtf"
    );
    for l in logs {
        let s = &l.summary;
        t += &format!(
            "{:<32} {:>7} {:>9} {:>9.3} {:>11.3} {:>18} {:>10} {:>10.3} {:>8.1}\n",
            s.scenario,
            if s.reached_goal { "yes" } else { "no" },
            s.time_to_goal_s
                .map_or("-".to_string(), |v| format!("{v:.1}")),
            s.final_position_error_m,
            s.min_clearance_object_m,
            fmt_list(&s.min_clearance_robots_m),
            format!(
                "{}/{}",
                s.collisions.object_obstacle, s.collisions.robot_obstacle
            ),
            s.planner.solve_ms.map_or(0.0, |v| v.median),
            s.real_time_factor
        );
    }
    t
}

/// One swept key: `KEY=LO:HI:N`.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepAxis {
    /// Dotted scenario key.
    pub key: String,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Grid points.
    pub n: usize,
}

/// Parses `KEY=LO:HI:N`.
///
/// # Errors
/// A malformed axis, with the reason.
pub fn parse_axis(s: &str) -> Result<SweepAxis, CliError> {
    let bad = |why: &str| CliError::Input(format!("--set {s}: {why} (expected KEY=LO:HI:N)"));
    let (key, range) = s.split_once('=').ok_or_else(|| bad("no '='"))?;
    let parts: Vec<&str> = range.split(':').collect();
    if parts.len() != 3 {
        return Err(bad("the range needs three parts"));
    }
    let lo: f64 = parts[0]
        .trim()
        .parse()
        .map_err(|_| bad("LO is not a number"))?;
    let hi: f64 = parts[1]
        .trim()
        .parse()
        .map_err(|_| bad("HI is not a number"))?;
    let n: usize = parts[2]
        .trim()
        .parse()
        .map_err(|_| bad("N is not a whole number"))?;
    if !lo.is_finite() || !hi.is_finite() || hi < lo {
        return Err(bad("needs finite LO <= HI"));
    }
    if n == 0 {
        return Err(bad("N must be at least 1"));
    }
    Ok(SweepAxis {
        key: key.trim().to_string(),
        lo,
        hi,
        n,
    })
}

/// Most runs one sweep may ask for: beyond it a typo (an extra zero in `N`) would only
/// allocate and run for days.
pub const MAX_SWEEP_RUNS: usize = 100_000;

/// Most parallel jobs of a sweep (more are clamped).
pub const MAX_SWEEP_JOBS: usize = 256;

/// The number of runs of a sweep, checked against [`MAX_SWEEP_RUNS`] before anything is
/// allocated.
///
/// # Errors
/// `--samples 0`, more runs than [`MAX_SWEEP_RUNS`], or a grid axis of one point whose
/// range is not a single value (`5:9:1`, whose 9 would be left out).
pub fn sweep_size(axes: &[SweepAxis], samples: Option<usize>) -> Result<usize, CliError> {
    if samples.is_none() {
        if let Some(a) = axes.iter().find(|a| a.n == 1 && a.hi > a.lo) {
            return Err(CliError::Input(format!(
                "--set {}={}:{}:1: a grid of one point takes LO only and would leave HI out; write {}:{}:1 for one value, N >= 2 for a range, or --samples for random points",
                a.key, a.lo, a.hi, a.lo, a.lo
            )));
        }
    }
    let runs = match samples {
        Some(0) => {
            return Err(CliError::Input(
                "--samples 0: at least one sample".to_string(),
            ))
        }
        Some(n) => Some(n),
        None => axes.iter().try_fold(1usize, |acc, a| acc.checked_mul(a.n)),
    };
    match runs {
        Some(n) if n <= MAX_SWEEP_RUNS => Ok(n),
        _ => Err(CliError::Input(format!(
            "{}: more than {MAX_SWEEP_RUNS} runs in one sweep",
            if samples.is_some() {
                "--samples"
            } else {
                "--set (the grid's size, the product of the N)"
            }
        ))),
    }
}

/// A swept value as TOML reads it back, to the same bits: whole numbers below 2^53 as integers
/// (`seed` takes only those), others in Rust's shortest round-trip form (`0.1`, `1e20`), which
/// TOML reads as floats (`{}` would write `1e20` as 21 digits, an out-of-range integer).
fn toml_number(v: f64) -> String {
    // Below 2^53 every whole f64 is an exact integer that TOML's i64 holds.
    if v.fract() == 0.0 && v.abs() < 9_007_199_254_740_992.0 {
        format!("{v}")
    } else {
        format!("{v:?}")
    }
}

/// Whether the sweep axis `a` is a key that takes only whole numbers: a fractional value inside
/// `[LO, HI]` is refused for its type ("expected a whole number"), and the range holds a whole
/// number below 2^53 (where every one is exact in `f64`).
fn takes_whole_numbers(file: &Path, a: &SweepAxis) -> bool {
    let (lo, hi) = (a.lo.ceil(), a.hi.floor());
    if !(a.hi > a.lo && hi >= lo && lo.abs().max(hi.abs()) < 9_007_199_254_740_992.0) {
        return false;
    }
    // Fractional and strictly inside the axis.
    let mid = 0.5 * (a.lo + a.hi);
    let probe = if mid.fract() == 0.0 {
        mid + 0.25 * (a.hi - a.lo).min(1.0)
    } else {
        mid
    };
    match load_scenario_with_overrides(file, &[(a.key.clone(), toml_number(probe))]) {
        Err(e) => e.reason.contains("expected a whole number"),
        Ok(_) => false,
    }
}

/// The points of a sweep: the grid over every axis, or `samples` uniform random points. An
/// axis marked in `whole` (a key that takes whole numbers, such as `seed`) samples the whole
/// numbers in `[ceil(LO), floor(HI)]`, each equally likely; `whole` may be shorter than `axes`
/// (the rest are real-valued).
pub fn sweep_points(
    axes: &[SweepAxis],
    samples: Option<usize>,
    seed: u64,
    whole: &[bool],
) -> Vec<Vec<f64>> {
    match samples {
        Some(n) => {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            (0..n)
                .map(|_| {
                    axes.iter()
                        .enumerate()
                        .map(|(i, a)| {
                            let is_whole = whole.get(i) == Some(&true);
                            let (lo, hi) = if is_whole {
                                (a.lo.ceil(), a.hi.floor())
                            } else {
                                (a.lo, a.hi)
                            };
                            if hi <= lo {
                                lo
                            } else if is_whole {
                                // `takes_whole_numbers` keeps the range below 2^53: exact.
                                rng.random_range(lo as i64..=hi as i64) as f64
                            } else {
                                rng.random_range(lo..=hi)
                            }
                        })
                        .collect()
                })
                .collect()
        }
        None => {
            let mut points = vec![Vec::new()];
            for a in axes {
                let values: Vec<f64> = (0..a.n)
                    .map(|i| {
                        if a.n == 1 {
                            a.lo
                        } else {
                            a.lo + (a.hi - a.lo) * i as f64 / (a.n - 1) as f64
                        }
                    })
                    .collect();
                points = points
                    .into_iter()
                    .flat_map(|p| {
                        values.iter().map(move |&v| {
                            let mut q = p.clone();
                            q.push(v);
                            q
                        })
                    })
                    .collect();
            }
            points
        }
    }
}

/// `loco-manip sweep FILE --set KEY=LO:HI:N... [--samples N] [--jobs J] [--out DIR]`:
/// writes `DIR/<name>/sweep.csv` (one row a run) and `sweep_summary.json`.
///
/// # Errors
/// Bad input (a malformed axis, an unknown key, a point the scenario rejects is recorded in its
/// row instead), or a failed write.
pub fn sweep(
    file: &Path,
    set: &[String],
    samples: Option<usize>,
    jobs: Option<usize>,
    out: &Path,
) -> Result<(), CliError> {
    let axes = set
        .iter()
        .map(|s| parse_axis(s))
        .collect::<Result<Vec<_>, _>>()?;
    // One spelling of a key path (`robots[0].offset_m` and `robots.0.offset_m` are one key).
    let canonical = |k: &str| k.trim().replace('[', ".").replace(']', "");
    for (i, a) in axes.iter().enumerate() {
        if axes[..i]
            .iter()
            .any(|b| canonical(&b.key) == canonical(&a.key))
        {
            return Err(CliError::Input(format!(
                "--set {}: the key is swept twice (one axis a key)",
                a.key
            )));
        }
    }
    let runs = sweep_size(&axes, samples)?;
    if jobs == Some(0) {
        return Err(CliError::Input("--jobs 0: at least one job".to_string()));
    }
    let base = load_scenario(file)?;
    // Random samples of a key that takes only whole numbers (`seed`, a grid size) are whole:
    // such a key refuses a value between two whole numbers inside the axis for its type (a
    // value out of the key's range, or refused by a check across keys, does not count).
    let whole: Vec<bool> = match samples {
        None => Vec::new(),
        Some(_) => axes.iter().map(|a| takes_whole_numbers(file, a)).collect(),
    };
    let points = sweep_points(&axes, samples, base.seed, &whole);
    debug_assert_eq!(points.len(), runs);
    // Reject an unknown key before any run: the first point must load.
    let overrides = |p: &[f64]| -> Vec<(String, String)> {
        axes.iter()
            .zip(p)
            .map(|(a, v)| (a.key.clone(), toml_number(*v)))
            .collect()
    };
    // A key that does not exist (or a value no point can take) fails every point: then the
    // first point's error is the answer, before any run. A grid whose first points are out
    // of range but others load goes on, the rejected points recorded in their rows as any
    // other (the first point used to decide alone).
    if let Some(first) = points.first() {
        if let Err(e) = load_scenario_with_overrides(file, &overrides(first)) {
            let any_loads = points[1..]
                .iter()
                .any(|p| load_scenario_with_overrides(file, &overrides(p)).is_ok());
            if !any_loads {
                return Err(e.into());
            }
        }
    }
    let dir = out.join(&base.name);
    OutputDir::prepare(&dir)?;
    // More threads than runs would only wait (and thousands of them take long to start).
    let jobs = jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .min(runs.max(1))
        .min(MAX_SWEEP_JOBS);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| CliError::Internal(e.to_string()))?;
    let start = Instant::now();
    let results: Vec<Result<Summary, String>> = pool.install(|| {
        points
            .par_iter()
            .map(|p| {
                let s =
                    load_scenario_with_overrides(file, &overrides(p)).map_err(|e| e.to_string())?;
                // The runs share the cores: each plans on one thread.
                run_scenario(&s, RunOptions::default())
                    .map(|l| l.summary)
                    .map_err(|e| e.to_string())
            })
            .collect()
    });
    let path = dir.join("sweep.csv");
    let wr = |e: csv::Error| CliError::Internal(format!("{}: {e}", path.display()));
    let mut w = csv::Writer::from_path(&path).map_err(wr)?;
    let mut header: Vec<String> = axes.iter().map(|a| a.key.clone()).collect();
    header.extend(
        [
            "reached_goal",
            "time_to_goal_s",
            "final_position_error_m",
            "final_yaw_error_rad",
            "path_length_m",
            "min_clearance_object_m",
            "min_clearance_robots_m",
            "collisions_object",
            "collisions_robot",
            "planner_median_ms",
            "planner_p99_ms",
            "planner_failures",
            "wall_s",
            "real_time_factor",
            "collisions_robot_robot",
            "collisions_robot_object",
            "robots_fallen",
            "robot_mpc_median_ms",
            "robot_mpc_failures",
            "error",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    w.write_record(&header).map_err(wr)?;
    let mut reached = 0;
    let mut ok_runs = 0;
    for (p, r) in points.iter().zip(&results) {
        // The swept values as the runs' files read them (1e300, not 301 digits).
        let mut row: Vec<String> = p.iter().map(|&v| toml_number(v)).collect();
        match r {
            Ok(s) => {
                ok_runs += 1;
                if s.reached_goal {
                    reached += 1;
                }
                row.extend([
                    s.reached_goal.to_string(),
                    s.time_to_goal_s.map_or(String::new(), |v| format!("{v}")),
                    format!("{}", s.final_position_error_m),
                    format!("{}", s.final_yaw_error_rad),
                    format!("{}", s.path_length_m),
                    format!("{}", s.min_clearance_object_m),
                    s.min_clearance_robots_m
                        .iter()
                        .cloned()
                        .fold(f64::INFINITY, f64::min)
                        .to_string(),
                    s.collisions.object_obstacle.to_string(),
                    s.collisions.robot_obstacle.to_string(),
                    s.planner
                        .solve_ms
                        .map_or(String::new(), |v| format!("{}", v.median)),
                    s.planner
                        .solve_ms
                        .map_or(String::new(), |v| format!("{}", v.p99)),
                    s.planner.failures.to_string(),
                    format!("{}", s.wall_s),
                    format!("{}", s.real_time_factor),
                    s.collisions.robot_robot.to_string(),
                    s.collisions.robot_object.to_string(),
                    s.robot_mpc.robots_fallen.to_string(),
                    s.robot_mpc
                        .solve_ms
                        .map_or(String::new(), |v| format!("{}", v.median)),
                    s.robot_mpc.failures.to_string(),
                    String::new(),
                ]);
            }
            Err(e) => {
                row.extend(std::iter::repeat_n(
                    String::new(),
                    header.len() - p.len() - 1,
                ));
                row.push(e.clone());
            }
        }
        w.write_record(&row).map_err(wr)?;
    }
    w.flush()
        .map_err(|e| CliError::Internal(format!("{}: {e}", path.display())))?;
    let wall = start.elapsed().as_secs_f64();
    let summary = serde_json::json!({
        "scenario": base.name,
        "runs": points.len(),
        "completed": ok_runs,
        "reached_goal": reached,
        "success_rate": if ok_runs > 0 { reached as f64 / ok_runs as f64 } else { 0.0 },
        "jobs": jobs,
        "wall_s": wall,
        "runs_per_minute": if wall > 0.0 { points.len() as f64 * 60.0 / wall } else { 0.0 },
    });
    write_json(&dir.join("sweep_summary.json"), &summary)?;
    println!(
        "{}: {reached}/{} runs reached the goal ({} failed to run) in {wall:.1} s with {jobs} jobs -> {}",
        base.name,
        points.len(),
        points.len() - ok_runs,
        path.display()
    );
    Ok(())
}

/// `loco-manip check FILE`: validates and prints the resolved scenario and its warnings (as
/// comments: the output reads back as a scenario).
///
/// # Errors
/// Bad input.
pub fn check(file: &Path) -> Result<(), CliError> {
    let scenario = load_scenario(file)?;
    let text = toml::to_string(&scenario).map_err(|e| CliError::Internal(e.to_string()))?;
    println!("# {}: valid; it would run:\n{text}", file.display());
    let warnings = scenario.warnings();
    if warnings.is_empty() {
        println!("# no warnings");
    }
    // As TOML comments, so that what `check` prints is itself a scenario file.
    for w in warnings {
        println!("# warning: {w}");
    }
    Ok(())
}

/// `loco-manip check FILE...`: [`check`] on each file in turn. With one file its error is the
/// result; with several, each invalid file's error is printed (`loco-manip: ...` on standard
/// error) as it is found, the others are still checked, and the result says how many failed.
///
/// # Errors
/// Bad input in any of the files (exit status 2), or an internal failure (1).
pub fn check_all(files: &[PathBuf]) -> Result<(), CliError> {
    if let [file] = files {
        return check(file);
    }
    let mut failed = 0;
    let mut internal = None;
    for file in files {
        if let Err(e) = check(file) {
            eprintln!("loco-manip: {e}");
            failed += 1;
            if let CliError::Internal(reason) = e {
                internal.get_or_insert(reason);
            }
        }
    }
    match (failed, internal) {
        (0, _) => Ok(()),
        (_, Some(reason)) => Err(CliError::Internal(reason)),
        _ => Err(CliError::Input(format!(
            "{failed} of {} files are invalid (each is named above)",
            files.len()
        ))),
    }
}

/// `loco-manip push FILE [--out DIR]`: open-loop pushes, `DIR/<name>/trajectory.csv`.
///
/// # Errors
/// Bad input or a failed write.
pub fn push(file: &Path, out: &Path) -> Result<(), CliError> {
    let pf = load_push_file(file)?;
    let dir = out.join(&pf.name);
    let prepared = OutputDir::prepare(&dir)?;
    let props = pf.object.properties();
    let settings = BodySettings {
        grid_cells: [pf.sim.friction_grid; 2],
        ..BodySettings::default()
    };
    let samples = simulate_pushes_with(
        &props,
        pf.object.start,
        &pf.pushes,
        pf.duration_s,
        pf.sim.physics_dt_s,
        settings,
    )
    .map_err(|e| CliError::Input(format!("{}: {e}", file.display())))
    .inspect_err(|_| prepared.discard())?;
    let path = dir.join("trajectory.csv");
    write_push_trajectory(&path, &samples)?;
    if let Some(last) = samples.last() {
        println!(
            "{}: {} samples over {:.2} s; final pose ({:.3}, {:.3}, {:.3}) -> {}",
            pf.name,
            samples.len(),
            last.t,
            last.x,
            last.y,
            last.yaw,
            path.display()
        );
    }
    Ok(())
}
