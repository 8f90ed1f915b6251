//! End-to-end tests of the `loco-manip` command line (SCENARIOS.md): the real binary on small
//! scenarios written into a fresh temporary directory per test.
//!
//! - `run`: exit 0, every `summary.json` field, `trajectory.csv` one numeric row a tick, the
//!   four SVG figures; `--set` overrides; the default `--out`; exit 1 on a failed write.
//! - bad input: exit 2, a message on stderr naming the file, the key and the reason, no panic,
//!   no output folder.
//! - `check` on every shipped scenario and the frictionless two-adjacent-faces warning.
//! - `push` against the analytic sliding box.
//! - `sweep` (grid and `--samples`), `compare`, `demo`.

use std::ffi::OsStr;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;

/// A small quick scenario after `scenarios/paper_fig5_adaptive.toml`: 3 s, ideal fidelity, two
/// Aliengos on `-x` and `-y`, one static obstacle.
const QUICK: &str = r#"name = "quick"
duration_s = 3.0
fidelity = "ideal"
seed = 0
goal_tolerance_m = 0.1
goal_tolerance_rad = 0.1

[object]
size_m = [0.5, 0.5, 0.5]
mass_kg = 8.0
com_offset_m = [0.0, 0.0]
ground_friction = 0.4
start = [0.0, 0.0, 0.0]
goal = [5.0, 5.0, 0.0]

[planner]
preset = "default"
nominal_mass_kg = 6.0
nominal_inertia_kgm2 = 1.0
nominal_com_offset_m = [0.0, 0.0]
adaptive = true

[[robots]]
model = "aliengo"
face = "-x"
offset_m = 0.0
d_range_m = [-0.2, 0.2]
foot_friction = 0.8

[[robots]]
model = "aliengo"
face = "-y"
offset_m = 0.0
d_range_m = [-0.2, 0.2]
foot_friction = 0.8

[[obstacles]]
position = [2.0, 2.2]
radius_m = 0.3
motion = "static"
"#;

/// The push file of the analytic check: 8 kg, friction 0.4, 50 N on `-x` through the centre
/// from 0 to 1 s, 2 s in all.
const PUSH: &str = r#"name = "push-50n"
duration_s = 2.0

[object]
size_m = [0.5, 0.5, 0.4]
mass_kg = 8.0
ground_friction = 0.4
start = [0.0, 0.0, 0.0]

[[pushes]]
face = "-x"
offset_m = 0.0
force_n = 50.0
start_s = 0.0
end_s = 1.0
"#;

const FIGURES: [&str; 4] = [
    "paths.svg",
    "forces.svg",
    "clearances.svg",
    "adaptation.svg",
];

/// Longest any single command may take before the test kills it and fails.
const TIMEOUT: Duration = Duration::from_secs(120);

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!(
            "loco-manip-cli-{tag}-{}-{}-{nanos}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::SeqCst)
        ));
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }

    /// Writes `text` into the file `name` in the directory; returns its path.
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).expect("write fixture");
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// What a command did.
#[derive(Debug)]
struct Out {
    /// Exit code; `None` when killed by a signal (an abort, for instance).
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Out {
    #[track_caller]
    fn assert_success(&self) {
        assert_eq!(self.code, Some(0), "command failed: {self:#?}");
        self.assert_no_panic();
    }

    #[track_caller]
    fn assert_no_panic(&self) {
        assert!(
            !self.stderr.contains("panicked") && !self.stdout.contains("panicked"),
            "the command panicked: {self:#?}"
        );
    }
}

/// Runs the binary with `args` in `cwd` (or the test's), killing it after `timeout`.
fn loco_in<S: AsRef<OsStr>>(cwd: Option<&Path>, args: &[S], timeout: Duration) -> Out {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_loco-manip"));
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(dir) = cwd {
        cmd.current_dir(dir);
    }
    let mut child = cmd.spawn().expect("start loco-manip");
    let mut so = child.stdout.take().expect("stdout pipe");
    let mut se = child.stderr.take().expect("stderr pipe");
    let read_out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = so.read_to_string(&mut s);
        s
    });
    let read_err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = se.read_to_string(&mut s);
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for loco-manip") {
            break status;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "loco-manip {:?} did not finish within {timeout:?}",
                args.iter().map(|a| a.as_ref()).collect::<Vec<_>>()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Out {
        code: status.code(),
        stdout: read_out.join().unwrap_or_default(),
        stderr: read_err.join().unwrap_or_default(),
    }
}

fn loco<S: AsRef<OsStr>>(args: &[S]) -> Out {
    loco_in(None, args, TIMEOUT)
}

/// `QUICK` with `from` replaced by `to` (which must be there).
fn quick_with(from: &str, to: &str) -> String {
    assert!(QUICK.contains(from), "QUICK lacks {from:?}");
    QUICK.replacen(from, to, 1)
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// The value at a dotted path such as `planner.solve_ms.median`.
#[track_caller]
fn field<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.').fold(v, |v, k| {
        v.get(k)
            .unwrap_or_else(|| panic!("summary lacks `{path}` (at `{k}`): {v}"))
    })
}

#[track_caller]
fn finite(v: &Value, path: &str) -> f64 {
    let x = field(v, path)
        .as_f64()
        .unwrap_or_else(|| panic!("`{path}` is not a number: {}", field(v, path)));
    assert!(x.is_finite(), "`{path}` = {x} is not finite");
    x
}

#[track_caller]
fn count(v: &Value, path: &str) -> u64 {
    field(v, path)
        .as_u64()
        .unwrap_or_else(|| panic!("`{path}` is not a whole number: {}", field(v, path)))
}

#[track_caller]
fn finite_array(v: &Value, path: &str) -> Vec<f64> {
    let a = field(v, path)
        .as_array()
        .unwrap_or_else(|| panic!("`{path}` is not an array: {}", field(v, path)));
    a.iter()
        .map(|x| {
            let x = x
                .as_f64()
                .unwrap_or_else(|| panic!("`{path}` holds a non-number {x}"));
            assert!(x.is_finite(), "`{path}` holds {x}");
            x
        })
        .collect()
}

/// A CSV file: header and rows of strings.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let header = r
        .headers()
        .expect("csv header")
        .iter()
        .map(str::to_string)
        .collect();
    let rows = r
        .records()
        .map(|rec| {
            rec.unwrap_or_else(|e| panic!("{}: bad row: {e}", path.display()))
                .iter()
                .map(str::to_string)
                .collect()
        })
        .collect();
    (header, rows)
}

/// Every cell of a CSV parsed as a finite number.
#[track_caller]
fn numeric_rows(path: &Path, header: &[String], rows: &[Vec<String>]) -> Vec<Vec<f64>> {
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            assert_eq!(
                row.len(),
                header.len(),
                "{} row {i} has {} cells, the header {}",
                path.display(),
                row.len(),
                header.len()
            );
            row.iter()
                .zip(header)
                .map(|(c, h)| {
                    let x: f64 = c.parse().unwrap_or_else(|_| {
                        panic!(
                            "{} row {i} column {h}: {c:?} is not a number",
                            path.display()
                        )
                    });
                    assert!(x.is_finite(), "{} row {i} column {h}: {x}", path.display());
                    x
                })
                .collect()
        })
        .collect()
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name:?} in {header:?}"))
}

#[track_caller]
fn assert_svg(path: &Path) {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("missing figure {}: {e}", path.display()));
    assert!(
        text.trim_start().starts_with("<svg") || text.trim_start().starts_with("<?xml"),
        "{} does not start as an SVG: {:?}",
        path.display(),
        &text[..text.len().min(80)]
    );
    assert!(
        text.contains("<svg") && text.trim_end().ends_with("</svg>"),
        "{} is not a complete SVG",
        path.display()
    );
    assert!(
        text.len() > 1000,
        "{} is nearly empty ({} bytes)",
        path.display(),
        text.len()
    );
}

// ---------------------------------------------------------------------------------------------
// run

#[test]
fn run_writes_summary_trajectory_and_figures() {
    let tmp = TempDir::new("run");
    let file = tmp.write("quick.toml", QUICK);
    let out = tmp.path().join("out");
    let o = loco(&[
        "run".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    o.assert_success();
    assert!(
        o.stdout.contains("quick"),
        "no outcome line on stdout: {o:#?}"
    );
    let dir = out.join("quick");

    // summary.json: every field SCENARIOS.md lists.
    let s = read_json(&dir.join("summary.json"));
    assert_eq!(field(&s, "scenario"), "quick");
    assert_eq!(field(&s, "fidelity"), "ideal");
    let reached = field(&s, "reached_goal")
        .as_bool()
        .expect("reached_goal is a bool");
    let ttg = field(&s, "time_to_goal_s");
    assert!(
        ttg.is_null() || ttg.as_f64().is_some_and(f64::is_finite),
        "time_to_goal_s = {ttg}"
    );
    assert_eq!(reached, !ttg.is_null(), "reached_goal vs time_to_goal_s");
    let err_m = finite(&s, "final_position_error_m");
    finite(&s, "final_yaw_error_rad");
    assert!(finite(&s, "path_length_m") >= 0.0);
    finite(&s, "min_clearance_object_m");
    assert_eq!(
        finite_array(&s, "min_clearance_robots_m").len(),
        2,
        "one clearance per robot"
    );
    count(&s, "collisions.object_obstacle");
    count(&s, "collisions.robot_obstacle");
    let ticks = count(&s, "planner.ticks");
    let median = finite(&s, "planner.solve_ms.median");
    let p99 = finite(&s, "planner.solve_ms.p99");
    let max = finite(&s, "planner.solve_ms.max");
    assert!(
        0.0 <= median && median <= p99 && p99 <= max,
        "solve_ms {median} {p99} {max}"
    );
    count(&s, "planner.failures");
    count(&s, "robot_mpc.solves");
    assert!(!finite_array(&s, "psi_hat_final").is_empty());
    let simulated = finite(&s, "simulated_s");
    let wall = finite(&s, "wall_s");
    let rtf = finite(&s, "real_time_factor");
    assert!((simulated - 3.0).abs() < 0.02, "simulated_s = {simulated}");
    assert!(wall > 0.0);
    assert!(
        (rtf - simulated / wall).abs() <= 0.01 * rtf,
        "real_time_factor {rtf} vs {simulated} / {wall}"
    );

    // trajectory.csv: a header and one numeric row a planner tick (100 Hz, both ends).
    let path = dir.join("trajectory.csv");
    let (header, rows) = read_csv(&path);
    assert_eq!(
        &header[..7],
        &["t", "x", "y", "yaw", "vx", "vy", "omega"],
        "trajectory.csv header {header:?}"
    );
    assert!(
        rows.len().abs_diff(301) <= 1,
        "{} rows for 3 s at 100 Hz",
        rows.len()
    );
    assert_eq!(rows.len() as u64, ticks, "rows vs planner.ticks");
    let data = numeric_rows(&path, &header, &rows);
    let t = column(&header, "t");
    for (i, w) in data.windows(2).enumerate() {
        let dt = w[1][t] - w[0][t];
        assert!((dt - 0.01).abs() < 1e-6, "row {i}: time step {dt}");
    }
    assert!(data[0][t].abs() < 1e-9 && (data[data.len() - 1][t] - 3.0).abs() < 0.011);
    // The summary's final error is the last row's distance from the goal (5, 5).
    let last = &data[data.len() - 1];
    let e = (last[1] - 5.0).hypot(last[2] - 5.0);
    assert!(
        (e - err_m).abs() < 0.05,
        "final_position_error_m {err_m} vs the last row's {e}"
    );

    for f in FIGURES {
        assert_svg(&dir.join(f));
    }
    assert_animation(&dir.join("animation.html"), &header, &data, 2);
}

/// `animation.html` is one self-contained page whose embedded data are the run's, sampled at
/// 25 Hz: the object's and robots' columns agree with `trajectory.csv` at every frame's time
/// (to the page's rounding), and the last tick is its last frame.
fn assert_animation(path: &Path, header: &[String], data: &[Vec<f64>], robots: usize) {
    let html = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"));
    assert!(
        !html.contains("{{"),
        "a template placeholder is left in the page"
    );
    assert!(
        !html.contains("src=\"http") && !html.contains("href=\"http"),
        "the page loads nothing"
    );
    let begin = loco_manip_app::output::animation::DATA_BEGIN;
    let json = html
        .split(begin)
        .nth(1)
        .and_then(|rest| rest.split("</script>").next())
        .expect("the embedded run data");
    let v: Value = serde_json::from_str(json).expect("the run data are JSON");
    let frames = field(&v, "frames");
    let col = |name: &str| -> Vec<f64> {
        field(frames, name)
            .as_array()
            .unwrap_or_else(|| panic!("frames.{name} is no array"))
            .iter()
            .map(|x| {
                x.as_f64()
                    .unwrap_or_else(|| panic!("frames.{name}: {x} is no number"))
            })
            .collect()
    };
    let t = col("t");
    let stride = 4; // 100 Hz ticks, 25 Hz frames
    assert_eq!(
        t.len(),
        (data.len() - 1) / stride + 1 + usize::from(!(data.len() - 1).is_multiple_of(stride))
    );
    let c = |name: &str| column(header, name);
    for (k, &tk) in t.iter().enumerate() {
        let row = data
            .iter()
            .find(|r| (r[0] - tk).abs() < 1e-6)
            .unwrap_or_else(|| panic!("frame {k} at t = {tk} is no tick"));
        for name in ["x", "y", "yaw"] {
            let got = col(name)[k];
            assert!(
                (got - row[c(name)]).abs() <= 1e-4,
                "frame {k}: {name} {got} vs {}",
                row[c(name)]
            );
        }
        let rf = field(frames, "robots").as_array().expect("robots");
        assert_eq!(rf.len(), robots);
        for (i, r) in rf.iter().enumerate() {
            let f = r["force_n"][k].as_f64().expect("a force");
            let want = row[c(&format!("robot{i}_force_meas_n"))];
            assert!(
                (f - want).abs() <= 0.01,
                "frame {k}: robot {i} push {f} vs {want}"
            );
            let cx = r["cx"][k].as_f64().expect("a contact point");
            let want = row[c(&format!("robot{i}_contact_x"))];
            assert!(
                (cx - want).abs() <= 1e-4,
                "frame {k}: robot {i} contact x {cx} vs {want}"
            );
        }
    }
    assert!(
        (t[t.len() - 1] - data[data.len() - 1][0]).abs() < 1e-6,
        "the last tick is a frame"
    );
}

#[test]
fn run_set_overrides_name_and_duration() {
    let tmp = TempDir::new("run-set");
    let file = tmp.write("quick.toml", QUICK);
    let out = tmp.path().join("out");
    let o = loco(&[
        "run".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
        "--set".as_ref(),
        "name=other".as_ref(),
        "--set".as_ref(),
        "duration_s=2".as_ref(),
    ]);
    o.assert_success();
    assert!(
        !out.join("quick").exists(),
        "the file's name was used despite --set name=other"
    );
    let s = read_json(&out.join("other").join("summary.json"));
    assert_eq!(field(&s, "scenario"), "other");
    let simulated = finite(&s, "simulated_s");
    assert!((simulated - 2.0).abs() < 0.02, "simulated_s = {simulated}");
    let ticks = count(&s, "planner.ticks");
    assert!(ticks.abs_diff(201) <= 1, "{ticks} ticks for 2 s");
    let (_, rows) = read_csv(&out.join("other").join("trajectory.csv"));
    assert_eq!(rows.len() as u64, ticks);
}

#[test]
fn run_default_out_is_out_in_the_working_directory() {
    let tmp = TempDir::new("run-default-out");
    tmp.write(
        "quick.toml",
        &quick_with("duration_s = 3.0", "duration_s = 0.5"),
    );
    let o = loco_in(Some(tmp.path()), &["run", "quick.toml", "--quiet"], TIMEOUT);
    o.assert_success();
    assert!(
        tmp.path().join("out/quick/summary.json").is_file(),
        "{o:#?}"
    );
}

/// An output folder that cannot be written is bad input, found before the run.
#[test]
fn run_unwritable_out_exits_2_before_running() {
    let tmp = TempDir::new("run-write-failure");
    let file = tmp.write(
        "quick.toml",
        &quick_with("duration_s = 3.0", "duration_s = 0.2"),
    );
    // --out names a regular file: the output folder cannot be created.
    let blocker = tmp.write("blocker", "");
    let o = loco(&[
        "run".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        blocker.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert_eq!(o.code, Some(2), "an unwritable --out is bad input: {o:#?}");
    o.assert_no_panic();
    assert!(
        o.stderr.contains("blocker") && o.stderr.contains("--out"),
        "{o:#?}"
    );
    assert!(o.stdout.is_empty(), "nothing ran: {o:#?}");
}

/// A duration far beyond any run must not abort the process: it is either rejected as bad
/// input (exit 2, naming `duration_s`) or runs (this object reaches its goal after about 25 s,
/// which ends the run).
#[test]
fn run_huge_duration_does_not_abort() {
    let tmp = TempDir::new("run-huge-duration");
    let file = tmp.write("quick.toml", QUICK);
    let out = tmp.path().join("out");
    let o = loco(&[
        "run".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
        "--set".as_ref(),
        "duration_s=1e7".as_ref(),
    ]);
    o.assert_no_panic();
    assert!(
        !o.stderr.contains("memory allocation"),
        "allocation failure: {o:#?}"
    );
    match o.code {
        Some(0) => assert!(out.join("quick/summary.json").is_file()),
        Some(2) => assert!(o.stderr.contains("duration_s"), "{o:#?}"),
        _ => panic!("neither a run nor a rejection: {o:#?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// bad input: exit 2, file + key + reason on stderr, never a panic, no output

/// Runs `args` (with `--out DIR` appended) and checks exit 2, no panic, every `needles` entry
/// on stderr, and nothing written into `DIR`.
#[track_caller]
fn assert_bad_input<S: AsRef<OsStr>>(tmp: &TempDir, args: &[S], needles: &[&str]) {
    let out = tmp.path().join("out");
    let mut all: Vec<&OsStr> = args.iter().map(|a| a.as_ref()).collect();
    all.push("--out".as_ref());
    all.push(out.as_os_str());
    let o = loco(&all);
    assert_eq!(o.code, Some(2), "bad input must exit 2: {o:#?}");
    o.assert_no_panic();
    for n in needles {
        assert!(o.stderr.contains(n), "stderr lacks {n:?}: {:?}", o.stderr);
    }
    let written = std::fs::read_dir(&out).map_or(0, |d| d.count());
    assert_eq!(written, 0, "bad input still wrote into {}", out.display());
}

/// `run` on `QUICK` with `from` replaced by `to`: exit 2 naming the file, the key and the reason.
#[track_caller]
fn assert_run_rejects(tag: &str, from: &str, to: &str, key: &str, reason: &str) {
    let tmp = TempDir::new(tag);
    let name = format!("{tag}.toml");
    let file = tmp.write(&name, &quick_with(from, to));
    assert_bad_input(
        &tmp,
        &["run".as_ref(), file.as_os_str(), "--quiet".as_ref()],
        &[&name, key, reason],
    );
}

#[test]
fn bad_missing_file() {
    let tmp = TempDir::new("bad-missing");
    let file = tmp.path().join("no-such-scenario.toml");
    assert_bad_input(
        &tmp,
        &["run".as_ref(), file.as_os_str()],
        &["no-such-scenario.toml", "(file)", "cannot read"],
    );
}

#[test]
fn bad_missing_file_in_every_command() {
    let tmp = TempDir::new("bad-missing-all");
    let file = tmp.path().join("no-such-file.toml");
    let f = file.as_os_str();
    let needles = ["no-such-file.toml", "(file)", "cannot read"];
    // check takes no --out.
    let o = loco(&["check".as_ref(), f]);
    assert_eq!(o.code, Some(2), "{o:#?}");
    o.assert_no_panic();
    for n in needles {
        assert!(o.stderr.contains(n), "check: stderr lacks {n:?}: {o:#?}");
    }
    assert_bad_input(&tmp, &["push".as_ref(), f], &needles);
    assert_bad_input(
        &tmp,
        &[
            "sweep".as_ref(),
            f,
            "--set".as_ref(),
            "object.mass_kg=6:8:2".as_ref(),
        ],
        &needles,
    );
    // compare rejects before running the valid first file.
    let quick = tmp.write("quick.toml", QUICK);
    assert_bad_input(
        &tmp,
        &["compare".as_ref(), quick.as_os_str(), f, "--quiet".as_ref()],
        &needles,
    );
}

#[test]
fn bad_malformed_toml() {
    let tmp = TempDir::new("bad-syntax");
    let file = tmp.write("broken.toml", "name = \"x\"\n[object\nmass_kg = 8.0\n");
    let out = tmp.path().join("out");
    let o = loco(&[
        "run".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(o.code, Some(2), "{o:#?}");
    o.assert_no_panic();
    assert!(o.stderr.contains("broken.toml"), "{o:#?}");
    let lower = o.stderr.to_lowercase();
    assert!(
        lower.contains("toml") && lower.contains("line 2"),
        "no syntax reason with its line: {o:#?}"
    );
}

#[test]
fn bad_unknown_key() {
    assert_run_rejects(
        "bad-unknown-key",
        "mass_kg = 8.0",
        "mass_kg = 8.0\ncolour = \"red\"",
        "object.colour",
        "unknown key",
    );
}

#[test]
fn bad_negative_mass() {
    assert_run_rejects(
        "bad-negative-mass",
        "mass_kg = 8.0",
        "mass_kg = -8.0",
        "object.mass_kg",
        "> 0",
    );
}

#[test]
fn bad_nan_mass() {
    assert_run_rejects(
        "bad-nan-mass",
        "mass_kg = 8.0",
        "mass_kg = nan",
        "object.mass_kg",
        "finite",
    );
}

#[test]
fn bad_obstacle_overlapping_the_object_at_the_start() {
    assert_run_rejects(
        "bad-obstacle-overlap",
        "position = [2.0, 2.2]",
        "position = [0.3, 0.1]",
        "obstacles[0]",
        "overlaps",
    );
}

#[test]
fn bad_zero_robots() {
    let start = QUICK.find("[[robots]]").expect("robots");
    let end = QUICK.find("[[obstacles]]").expect("obstacles");
    let tmp = TempDir::new("bad-zero-robots");
    let text = format!("{}{}", &QUICK[..start], &QUICK[end..]);
    assert!(!text.contains("robots"));
    let file = tmp.write("bad-zero-robots.toml", &text);
    assert_bad_input(
        &tmp,
        &["run".as_ref(), file.as_os_str()],
        &["bad-zero-robots.toml", "robots", "at least one"],
    );
}

#[test]
fn bad_d_range_outside_the_face() {
    // The face is 0.5 m long: d in [-0.2, 0.4] from the centre leaves it.
    assert_run_rejects(
        "bad-d-range",
        "d_range_m = [-0.2, 0.2]",
        "d_range_m = [-0.2, 0.4]",
        "robots[0].d_range_m",
        "outside the face",
    );
}

#[test]
fn bad_set_without_equals() {
    let tmp = TempDir::new("bad-set");
    let file = tmp.write("quick.toml", QUICK);
    assert_bad_input(
        &tmp,
        &[
            "run".as_ref(),
            file.as_os_str(),
            "--set".as_ref(),
            "nonsense".as_ref(),
        ],
        &["--set nonsense", "KEY=VALUE"],
    );
}

#[test]
fn bad_set_wrong_type_and_unknown_key() {
    let tmp = TempDir::new("bad-set-value");
    let file = tmp.write("quick.toml", QUICK);
    assert_bad_input(
        &tmp,
        &[
            "run".as_ref(),
            file.as_os_str(),
            "--set".as_ref(),
            "object.mass_kg=heavy".as_ref(),
        ],
        &["quick.toml", "object.mass_kg", "wrong type"],
    );
    assert_bad_input(
        &tmp,
        &[
            "run".as_ref(),
            file.as_os_str(),
            "--set".as_ref(),
            "object.colour=1".as_ref(),
        ],
        &["quick.toml", "object.colour", "unknown key"],
    );
    // An override that makes an unknown table is named as the cause, not the file's line.
    assert_bad_input(
        &tmp,
        &[
            "run".as_ref(),
            file.as_os_str(),
            "--set".as_ref(),
            "object.foo.bar=1".as_ref(),
        ],
        &[
            "object.foo",
            "unknown key",
            "set by override `object.foo.bar=1`",
        ],
    );
}

#[test]
fn bad_sweep_axis() {
    let tmp = TempDir::new("bad-sweep-axis");
    let file = tmp.write("quick.toml", QUICK);
    assert_bad_input(
        &tmp,
        &[
            "sweep".as_ref(),
            file.as_os_str(),
            "--set".as_ref(),
            "object.mass_kg=6:x:3".as_ref(),
        ],
        &["object.mass_kg=6:x:3", "not a number"],
    );
}

/// Sweep options that cannot mean what they say are refused before anything runs or is
/// allocated: no job, no sample, a grid of a trillion points, a key swept twice.
#[test]
fn bad_sweep_options() {
    let tmp = TempDir::new("bad-sweep-options");
    let file = tmp.write("quick.toml", QUICK);
    let sweep = |extra: &[&'static str]| -> Vec<std::ffi::OsString> {
        let mut args = vec!["sweep".into(), file.clone().into_os_string()];
        args.extend(extra.iter().map(|a| (*a).into()));
        args
    };
    for (extra, needle) in [
        (
            &["--set", "object.mass_kg=6:10:2", "--jobs", "0"][..],
            "--jobs",
        ),
        (
            &["--set", "object.mass_kg=6:10:2", "--samples", "0"][..],
            "--samples",
        ),
        // One grid point of a range would run LO and silently leave HI out.
        (&["--set", "object.mass_kg=5:9:1"][..], "would leave HI out"),
        (
            &["--set", "object.mass_kg=6:10:1000000000000"][..],
            "more than",
        ),
        (
            &[
                "--set",
                "object.mass_kg=6:10:100000",
                "--set",
                "object.ground_friction=0.1:0.5:100000",
            ][..],
            "more than",
        ),
        (
            &[
                "--set",
                "object.mass_kg=6:10:2",
                "--samples",
                "10000000000000",
            ][..],
            "more than",
        ),
        (
            &[
                "--set",
                "object.mass_kg=6:10:2",
                "--set",
                "object.mass_kg=1:2:2",
            ][..],
            "twice",
        ),
        (
            &[
                "--set",
                "object.size_m[0]=0.4:0.6:2",
                "--set",
                "object.size_m.0=0.5:0.7:2",
            ][..],
            "twice",
        ),
        // Swept values reach the file as numbers TOML reads back (1e20, not 21 digits that
        // would read as a string), so the range check names the key.
        (
            &["--set", "object.mass_kg=1e20:1e21:2"][..],
            "object.mass_kg",
        ),
    ] {
        assert_bad_input(&tmp, &sweep(extra), &[needle]);
    }
}

/// `compare` of scenarios sharing a name is refused before anything runs, and leaves no
/// folder behind (not even those of the scenarios listed before the clash).
#[test]
fn compare_refuses_shared_names_and_leaves_nothing() {
    let tmp = TempDir::new("compare-shared-names");
    let a = tmp.write("a.toml", QUICK);
    let other = tmp.write(
        "other.toml",
        &quick_with("name = \"quick\"", "name = \"other\""),
    );
    let b = tmp.write("b.toml", QUICK);
    assert_bad_input(
        &tmp,
        &[
            "compare".as_ref(),
            other.as_os_str(),
            a.as_os_str(),
            b.as_os_str(),
        ],
        &["b.toml", "name", "overwrite"],
    );
}

/// `compare` needs two scenarios to compare: one is an input error, before anything runs.
/// Options may stand between the files.
#[test]
fn compare_of_one_file_is_refused_and_options_may_split_the_files() {
    let tmp = TempDir::new("compare-one");
    let a = tmp.write("a.toml", QUICK);
    assert_bad_input(
        &tmp,
        &["compare".as_ref(), a.as_os_str(), "--quiet".as_ref()],
        &["at least two scenario files", "got 1"],
    );
    // Two files with `--quiet` between them parse as two: the shared name is then what is
    // refused (before running anything).
    let b = tmp.write("b.toml", QUICK);
    assert_bad_input(
        &tmp,
        &[
            "compare".as_ref(),
            a.as_os_str(),
            "--quiet".as_ref(),
            b.as_os_str(),
        ],
        &["b.toml", "overwrite"],
    );
}

#[test]
fn bad_sweep_key_and_value() {
    let tmp = TempDir::new("bad-sweep-key");
    let file = tmp.write("quick.toml", QUICK);
    assert_bad_input(
        &tmp,
        &[
            "sweep".as_ref(),
            file.as_os_str(),
            "--set".as_ref(),
            "object.colour=1:2:2".as_ref(),
        ],
        &["quick.toml", "object.colour", "unknown key"],
    );
    assert_bad_input(
        &tmp,
        &[
            "sweep".as_ref(),
            file.as_os_str(),
            "--set".as_ref(),
            "object.mass_kg=-2:-1:2".as_ref(),
        ],
        &["quick.toml", "object.mass_kg", "> 0"],
    );
}

/// A grid whose first point is out of range but whose others load runs them and records the
/// rejected point in its row, as it does a rejected point anywhere else (the first point used
/// to decide alone: `0:10:3` stopped with exit 2 while `5:20000:3` ran).
#[test]
fn sweep_records_a_rejected_first_point_in_its_row() {
    let tmp = TempDir::new("sweep-first-rejected");
    let file = tmp.write(
        "quick.toml",
        &quick_with("duration_s = 3.0", "duration_s = 0.2"),
    );
    let out = tmp.path().join("out");
    let o = loco(&[
        "sweep".as_ref(),
        file.as_os_str(),
        "--set".as_ref(),
        "object.mass_kg=-1:8:2".as_ref(),
        "--jobs".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    o.assert_success();
    let (header, rows) = read_csv(&out.join("quick").join("sweep.csv"));
    assert_eq!(rows.len(), 2, "{rows:?}");
    let error = column(&header, "error");
    assert!(rows[0][error].contains("object.mass_kg"), "{:?}", rows[0]);
    assert!(rows[1][error].is_empty(), "{:?}", rows[1]);
}

#[test]
fn bad_push_file() {
    let tmp = TempDir::new("bad-push");
    let file = tmp.write(
        "bad-push.toml",
        &PUSH.replace("start_s = 0.0\nend_s = 1.0", "start_s = 1.5\nend_s = 1.0"),
    );
    assert_bad_input(
        &tmp,
        &["push".as_ref(), file.as_os_str()],
        &["bad-push.toml", "pushes[0].end_s", "after"],
    );
    // A push that starts after the run has ended would never act.
    let late = tmp.write(
        "late-push.toml",
        &PUSH.replace("start_s = 0.0\nend_s = 1.0", "start_s = 5.0\nend_s = 6.0"),
    );
    assert_bad_input(
        &tmp,
        &["push".as_ref(), late.as_os_str()],
        &["late-push.toml", "pushes[0].start_s", "never act"],
    );
    // Valid keys, but pushes no simulation resolves: 100 kN off the centre of 0.1 kg spins the
    // box faster than a physics step can follow, and stops as diverged instead of writing
    // millions of radians.
    let runaway = tmp.write(
        "runaway-push.toml",
        &PUSH
            .replace("mass_kg = 8.0", "mass_kg = 0.1")
            .replace("offset_m = 0.0", "offset_m = 0.2")
            .replace("force_n = 50.0", "force_n = 100000.0"),
    );
    assert_bad_input(
        &tmp,
        &["push".as_ref(), runaway.as_os_str()],
        &["runaway-push.toml", "diverged", "pushes.force_n"],
    );
    // A scenario is not a push file.
    let scenario = tmp.write("quick.toml", QUICK);
    assert_bad_input(
        &tmp,
        &["push".as_ref(), scenario.as_os_str()],
        &["quick.toml", "unknown key", "loco-manip run"],
    );
    // Nor is a push file a scenario: `check` and `run` say which command takes it.
    let push = tmp.write("push.toml", PUSH);
    let needles = ["push.toml", "pushes", "loco-manip push"];
    assert_bad_input(&tmp, &["run".as_ref(), push.as_os_str()], &needles);
    let o = loco(&["check".as_ref(), push.as_os_str()]);
    assert_eq!(o.code, Some(2), "check of a push file: {o:#?}");
    o.assert_no_panic();
    for n in needles {
        assert!(
            o.stderr.contains(n),
            "check's stderr lacks {n:?}: {:?}",
            o.stderr
        );
    }
}

// ---------------------------------------------------------------------------------------------
// check

fn shipped_scenarios() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

/// `check` takes several files, as a shell glob gives them: each is checked and printed; an
/// invalid one is named on standard error, the others are still checked, and the exit status
/// is 2.
#[test]
fn check_takes_several_files_and_fails_if_any_is_invalid() {
    let files = shipped_scenarios();
    let args: Vec<&OsStr> = std::iter::once("check".as_ref())
        .chain(files.iter().map(|f| f.as_os_str()))
        .collect();
    let o = loco(&args);
    o.assert_success();
    assert_eq!(
        o.stdout.matches(": valid; it would run:").count(),
        files.len(),
        "{o:#?}"
    );

    let tmp = TempDir::new("check-several");
    let bad = tmp.write(
        "bad.toml",
        &QUICK.replace("mass_kg = 8.0", "mass_kg = -1.0"),
    );
    let o = loco(&[
        "check".as_ref(),
        files[0].as_os_str(),
        bad.as_os_str(),
        files[1].as_os_str(),
    ]);
    o.assert_no_panic();
    assert_eq!(o.code, Some(2), "{o:#?}");
    assert_eq!(
        o.stdout.matches(": valid; it would run:").count(),
        2,
        "{o:#?}"
    );
    assert!(
        o.stderr.contains("bad.toml") && o.stderr.contains("object.mass_kg"),
        "the invalid file and key are named: {o:#?}"
    );
    assert!(o.stderr.contains("1 of 3 files are invalid"), "{o:#?}");
}

#[test]
fn check_accepts_every_shipped_scenario() {
    let files = shipped_scenarios();
    assert!(files.len() >= 10, "shipped scenarios: {files:?}");
    for f in files {
        let o = loco(&["check".as_ref(), f.as_os_str()]);
        o.assert_success();
        let name = std::fs::read_to_string(&f)
            .expect("read scenario")
            .parse::<toml::Table>()
            .expect("scenario is TOML")["name"]
            .as_str()
            .expect("name")
            .to_string();
        assert!(
            o.stdout.contains("valid") && o.stdout.contains(&name),
            "{}: check printed no resolved scenario: {o:#?}",
            f.display()
        );
    }
}

/// What `check` prints is a scenario itself: read back, it is valid and resolves to the same
/// text, for every shipped file and for each file under the paper preset (whose infinite
/// saturation radius once printed as `inf`, which no scenario file may hold).
#[test]
fn checks_resolved_scenario_reads_back_the_same() {
    let tmp = TempDir::new("roundtrip");
    let body = |text: &str| -> String {
        text.lines()
            .filter(|l| !l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let mut paper_variants = 0;
    for f in shipped_scenarios() {
        let text = std::fs::read_to_string(&f).expect("read scenario");
        let paper = if text.contains("preset = \"default\"") {
            text.replace("preset = \"default\"", "preset = \"paper\"")
        } else {
            text.replacen("[planner]\n", "[planner]\npreset = \"paper\"\n", 1)
        };
        paper_variants += usize::from(paper != text);
        for (tag, variant) in [("as-shipped", text.clone()), ("paper", paper)] {
            let name = format!("{tag}-{}", f.file_name().unwrap().to_string_lossy());
            let first = loco(&["check".as_ref(), tmp.write(&name, &variant).as_os_str()]);
            first.assert_success();
            let again = tmp.write(&format!("resolved-{name}"), &first.stdout);
            let second = loco(&["check".as_ref(), again.as_os_str()]);
            second.assert_success();
            assert_eq!(body(&first.stdout), body(&second.stdout), "{name}");
        }
    }
    assert!(
        paper_variants >= 9,
        "only {paper_variants} files switched to the paper preset"
    );
}

/// The brake warning of a frictionless set-up, if `check` prints one.
fn brake_warning(tmp: &TempDir, name: &str, text: &str) -> Option<String> {
    let file = tmp.write(name, text);
    let o = loco(&["check".as_ref(), file.as_os_str()]);
    o.assert_success();
    o.stdout
        .lines()
        .chain(o.stderr.lines())
        .find(|l| l.contains("warning") && l.contains("ground_friction") && l.contains("brake"))
        .map(str::to_string)
}

#[test]
fn check_warns_on_frictionless_two_adjacent_faces() {
    let tmp = TempDir::new("check-frictionless");
    let frictionless = quick_with("ground_friction = 0.4", "ground_friction = 0.0");
    let w = brake_warning(&tmp, "frictionless.toml", &frictionless)
        .expect("no warning that nothing can brake the object");
    assert!(w.contains("-x") && w.contains("-y"), "{w}");
    // The same set-up on rough ground, or frictionless with opposite faces, can brake.
    assert_eq!(brake_warning(&tmp, "rough.toml", QUICK), None);
    let opposite = frictionless.replacen("face = \"-y\"", "face = \"+x\"", 1);
    assert_eq!(brake_warning(&tmp, "opposite.toml", &opposite), None);
}

// ---------------------------------------------------------------------------------------------
// push

/// Runs `loco-manip push FILE` into `tmp` and returns the trajectory's header, its rows as text
/// and as numbers.
fn run_push(
    tmp: &TempDir,
    file: &Path,
    name: &str,
) -> (Vec<String>, Vec<Vec<String>>, Vec<Vec<f64>>) {
    let out = tmp.path().join("out");
    let o = loco(&[
        "push".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    o.assert_success();
    let path = out.join(name).join("trajectory.csv");
    let (header, rows) = read_csv(&path);
    let data = numeric_rows(&path, &header, &rows);
    (header, rows, data)
}

#[test]
fn push_matches_the_sliding_box() {
    let tmp = TempDir::new("push");
    let file = tmp.write("push.toml", PUSH);
    let (header, rows, data) = run_push(&tmp, &file, "push-50n");
    assert_eq!(
        header,
        ["t", "x", "y", "yaw", "vx", "vy", "omega", "com_x", "com_y"],
        "push trajectory columns"
    );
    assert_eq!(rows.len(), 201, "2 s at 100 Hz, both ends");
    for (i, r) in data.iter().enumerate() {
        assert!(
            (r[0] - 0.01 * i as f64).abs() < 1e-6,
            "row {i}: t = {}",
            r[0]
        );
        assert!(r[3].abs() < 1e-6, "yaw {} at t = {}", r[3], r[0]);
        assert!(
            r[2].abs() < 1e-6 && r[5].abs() < 1e-6,
            "sideways at t = {}",
            r[0]
        );
        assert!(r[6].abs() < 1e-6, "omega {} at t = {}", r[6], r[0]);
        // The COM is at the footprint centre.
        assert!((r[7] - r[1]).abs() < 1e-9 && (r[8] - r[2]).abs() < 1e-9);
    }
    let (f, m, mu, g) = (50.0, 8.0, 0.4, 9.81);
    let a = f / m - mu * g; // 2.326 m/s^2 while pushed
    let v1 = a * 1.0;
    let at = |t: f64| {
        data.iter()
            .find(|r| (r[0] - t).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no row at t = {t}"))
    };
    let vx1 = at(1.0)[4];
    // Measured errors: 6e-10 m/s in the speeds, 3.6e-7 m in the resting position, and the
    // box at rest exactly (the stick test holds it).
    assert!(
        (vx1 - v1).abs() <= 1e-6,
        "vx(1 s) = {vx1}, analytic F/m - mu g = {v1}"
    );
    let vx_half = at(0.5)[4];
    assert!((vx_half - 0.5 * v1).abs() <= 1e-6, "vx(0.5 s) = {vx_half}");
    // After the push it decelerates at mu g and stops at 1 + v1 / (mu g) = 1.59 s.
    let t_stop = 1.0 + v1 / (mu * g);
    let x_stop = 0.5 * a + v1 * v1 / (2.0 * mu * g);
    for r in data.iter().filter(|r| r[0] > t_stop + 0.05) {
        assert!(
            r[4].abs() < 1e-9,
            "still moving at t = {}: vx {}",
            r[0],
            r[4]
        );
        assert!(
            (r[1] - x_stop).abs() <= 1e-5,
            "stopped at x = {} at t = {}, analytic {x_stop}",
            r[1],
            r[0]
        );
    }
    for r in data.iter().filter(|r| r[0] > 1.0 && r[0] < t_stop - 0.05) {
        let v = v1 - mu * g * (r[0] - 1.0);
        assert!(
            (r[4] - v).abs() <= 1e-6,
            "vx {} at t = {} while sliding, analytic {v}",
            r[4],
            r[0]
        );
    }
}

/// The shipped example push file (`scenarios/push/push_through_com.toml`) does what its
/// comments say: 40 N through the centre of mass of an 8 kg box on friction 0.4 for 2 s,
/// then sliding to rest at `x = 2.7421 m` from `t = 2.5484 s`, straight and without turning.
#[test]
fn the_shipped_push_file_ends_where_its_comments_say() {
    let tmp = TempDir::new("push-shipped");
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/push/push_through_com.toml");
    let (_, _, data) = run_push(&tmp, &file, "push-through-com");
    let (f, m, mu, g): (f64, f64, f64, f64) = (40.0, 8.0, 0.4, 9.81);
    let a = f / m - mu * g;
    let v2 = 2.0 * a;
    let t_stop = 2.0 + v2 / (mu * g);
    let x_stop = 0.5 * a * 4.0 + v2 * v2 / (2.0 * mu * g);
    assert!((t_stop - 2.5484).abs() < 1e-4 && (x_stop - 2.7421).abs() < 1e-4);
    let at2 = data
        .iter()
        .find(|r| (r[0] - 2.0).abs() < 1e-6)
        .expect("a row at 2 s");
    assert!(
        (at2[4] - v2).abs() < 1e-3,
        "vx(2 s) = {}, analytic {v2}",
        at2[4]
    );
    assert!(
        (at2[1] - 2.0 * a).abs() < 2e-3,
        "x(2 s) = {}, analytic {}",
        at2[1],
        2.0 * a
    );
    for r in data.iter().filter(|r| r[0] > t_stop + 0.01) {
        assert!(
            r[4].abs() < 1e-9,
            "still moving at t = {}: vx {}",
            r[0],
            r[4]
        );
        assert!(
            (r[1] - x_stop).abs() < 2e-3,
            "x = {} at t = {}, analytic {x_stop}",
            r[1],
            r[0]
        );
    }
    for r in &data {
        assert!(
            r[2].abs() < 1e-9 && r[3].abs() < 1e-9,
            "sideways or turned at t = {}",
            r[0]
        );
    }
}

// ---------------------------------------------------------------------------------------------
// sweep, compare, demo

fn sweep_rows(tmp: &TempDir, out_name: &str, extra: &[&str]) -> (Vec<String>, Vec<Vec<String>>) {
    let file = tmp.write(
        "short.toml",
        &quick_with("duration_s = 3.0", "duration_s = 1.0"),
    );
    let out = tmp.path().join(out_name);
    let mut args: Vec<&OsStr> = vec![
        "sweep".as_ref(),
        file.as_os_str(),
        "--set".as_ref(),
        "object.mass_kg=6:8:2".as_ref(),
        "--jobs".as_ref(),
        "2".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    args.extend(extra.iter().map(OsStr::new));
    let o = loco(&args);
    o.assert_success();
    assert!(!o.stdout.is_empty(), "no success-rate summary printed");
    let dir = out.join("quick");
    let summary = read_json(&dir.join("sweep_summary.json"));
    let (header, rows) = read_csv(&dir.join("sweep.csv"));
    assert_eq!(count(&summary, "runs"), rows.len() as u64);
    (header, rows)
}

#[test]
fn sweep_grid_writes_one_row_a_run() {
    let tmp = TempDir::new("sweep");
    let (header, rows) = sweep_rows(&tmp, "out", &[]);
    let mass = column(&header, "object.mass_kg");
    let goal = column(&header, "reached_goal");
    let error = column(&header, "error");
    assert_eq!(rows.len(), 2, "6:8:2 is two runs: {rows:?}");
    let masses: Vec<f64> = rows
        .iter()
        .map(|r| r[mass].parse().expect("mass"))
        .collect();
    assert_eq!(masses, [6.0, 8.0]);
    for r in &rows {
        assert!(
            r[goal] == "true" || r[goal] == "false",
            "reached_goal {:?}",
            r[goal]
        );
        assert_eq!(r[error], "", "a run failed: {r:?}");
    }
}

#[test]
fn sweep_samples_gives_that_many_rows() {
    let tmp = TempDir::new("sweep-samples");
    // `seed` takes whole numbers only: its samples are whole, in range, and every run loads.
    let (header, rows) = sweep_rows(&tmp, "out", &["--samples", "3", "--set", "seed=0:15:16"]);
    let mass = column(&header, "object.mass_kg");
    let seed = column(&header, "seed");
    let error = column(&header, "error");
    assert_eq!(rows.len(), 3, "--samples 3: {rows:?}");
    for r in &rows {
        let m: f64 = r[mass].parse().expect("mass");
        assert!((6.0..=8.0).contains(&m), "sample {m} outside 6..8");
        assert!(m.fract() != 0.0, "a real-valued key sampled whole: {m}");
        let s: u64 = r[seed].parse().expect("a whole seed");
        assert!(s <= 15, "seed {s} outside 0..15");
        assert_eq!(r[error], "", "a run failed: {r:?}");
    }
    // A real-valued key on a narrow axis about 0 stays real, although values outside the axis
    // (0.25 with this robot's contact range) leave its face.
    let (header, rows) = sweep_rows(
        &tmp,
        "out-offset",
        &["--samples", "3", "--set", "robots[0].offset_m=-0.04:0.04:2"],
    );
    let offset = column(&header, "robots[0].offset_m");
    for r in &rows {
        let o: f64 = r[offset].parse().expect("offset");
        assert!(o.abs() <= 0.04 && o != 0.0, "offset sample {o}: {rows:?}");
    }
}

#[test]
fn compare_writes_comparison_and_prints_a_table() {
    let tmp = TempDir::new("compare");
    let short = quick_with("duration_s = 3.0", "duration_s = 1.0");
    let a = tmp.write(
        "a.toml",
        &short.replacen("name = \"quick\"", "name = \"cmp-a\"", 1),
    );
    let b = tmp.write(
        "b.toml",
        &short
            .replacen("name = \"quick\"", "name = \"cmp-b\"", 1)
            .replacen("adaptive = true", "adaptive = false", 1),
    );
    let out = tmp.path().join("out");
    let o = loco(&[
        "compare".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    o.assert_success();
    let dirs: Vec<PathBuf> = std::fs::read_dir(&out)
        .expect("out dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("compare-"))
        })
        .collect();
    assert_eq!(dirs.len(), 1, "one compare-... folder: {dirs:?}");
    let c = read_json(&dirs[0].join("comparison.json"));
    let arr = c.as_array().expect("comparison.json is an array");
    assert_eq!(arr.len(), 2);
    let names: Vec<&str> = arr
        .iter()
        .map(|e| {
            e.get("summary")
                .and_then(|s| s.get("scenario"))
                .or_else(|| e.get("scenario"))
                .and_then(Value::as_str)
                .unwrap_or_else(|| panic!("entry without a scenario name: {e}"))
        })
        .collect();
    assert_eq!(names, ["cmp-a", "cmp-b"]);
    // The printed table: a header and a line per scenario.
    let table: Vec<&str> = o.stdout.lines().collect();
    let head = table
        .iter()
        .position(|l| l.contains("scenario") && l.contains("goal"))
        .unwrap_or_else(|| panic!("no table header: {}", o.stdout));
    assert!(
        table[head + 1].starts_with("cmp-a") && table[head + 2].starts_with("cmp-b"),
        "table rows: {}",
        o.stdout
    );
    // Each run's own files too.
    assert!(out.join("cmp-a/summary.json").is_file());
    assert!(out.join("cmp-b/summary.json").is_file());
}

#[test]
fn demo_runs_without_a_file() {
    let tmp = TempDir::new("demo");
    let out = tmp.path().join("out");
    let started = Instant::now();
    let o = loco(&[
        "demo".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    let elapsed = started.elapsed();
    o.assert_success();
    let name = loco_manip_app::scenario::demo_scenario()
        .expect("demo scenario")
        .name;
    let s = read_json(&out.join(&name).join("summary.json"));
    assert_eq!(field(&s, "scenario"), name.as_str());
    assert!(finite(&s, "simulated_s") > 1.0);
    assert!(out.join(&name).join("trajectory.csv").is_file());
    assert!(elapsed < Duration::from_secs(60), "demo took {elapsed:?}");
    eprintln!("demo took {elapsed:?}");
}

#[test]
fn bad_nominal_inertia_below_the_parallel_axis_term() {
    // 8 kg with its COM at (0.25, 0.25): m |c|^2 = 1 = the nominal I_p, so the model's inertia
    // about its COM would be zero (the planner failed every tick, with exit 0).
    assert_run_rejects(
        "bad-nominal-inertia",
        "nominal_mass_kg = 6.0\nnominal_inertia_kgm2 = 1.0\nnominal_com_offset_m = [0.0, 0.0]",
        "nominal_mass_kg = 8.0\nnominal_inertia_kgm2 = 1.0\nnominal_com_offset_m = [0.25, 0.25]",
        "planner.nominal_inertia_kgm2",
        "about the COM",
    );
}

#[test]
fn bad_robots_overlapping_round_a_corner() {
    // Both robots at the corner between -x and -y: their footprints overlap by 0.13 m.
    let text = QUICK
        .replacen(
            "face = \"-x\"\noffset_m = 0.0\nd_range_m = [-0.2, 0.2]",
            "face = \"-x\"\noffset_m = -0.25\nd_range_m = [0.0, 0.1]",
            1,
        )
        .replacen(
            "face = \"-y\"\noffset_m = 0.0\nd_range_m = [-0.2, 0.2]",
            "face = \"-y\"\noffset_m = 0.25\nd_range_m = [-0.1, 0.0]",
            1,
        );
    assert_ne!(text, QUICK);
    let tmp = TempDir::new("bad-corner");
    let file = tmp.write("bad-corner.toml", &text);
    assert_bad_input(
        &tmp,
        &["run".as_ref(), file.as_os_str(), "--quiet".as_ref()],
        &["bad-corner.toml", "robots[1].offset_m", "overlap"],
    );
}

#[test]
fn bad_duration_shorter_than_a_physics_step() {
    // Nothing would be simulated, and the run reported no obstacle and clearances of 1e9.
    let text =
        quick_with("duration_s = 3.0", "duration_s = 0.004") + "\n[sim]\nphysics_dt_s = 0.01\n";
    let tmp = TempDir::new("bad-short-duration");
    let file = tmp.write("bad-short-duration.toml", &text);
    assert_bad_input(
        &tmp,
        &["run".as_ref(), file.as_os_str(), "--quiet".as_ref()],
        &["bad-short-duration.toml", "duration_s", "one physics step"],
    );
}

#[test]
fn a_run_whose_object_is_thrown_off_stops_as_diverged() {
    // A box of 0.1 kg (the lightest a scenario accepts) under a planner whose nominal model is
    // 6 kg: at ideal fidelity (perfect actuators, SPEC 5) its pushes throw the box off (a
    // 0.5 kg box was thrown hundreds of kilometres, with exit 0, before the divergence stop;
    // whether 0.3-0.5 kg diverge within 20 s flips with details of the plan, 0.1 and 0.2 kg
    // diverged in every version tried).
    let text = quick_with("mass_kg = 8.0", "mass_kg = 0.1")
        .replacen("duration_s = 3.0", "duration_s = 20.0", 1)
        .replacen("goal = [5.0, 5.0, 0.0]", "goal = [5.0, 0.0, 0.0]", 1)
        .replacen(
            "position = [2.0, 2.2]\nradius_m = 0.3",
            "position = [2.5, -0.85]\nradius_m = 0.2",
            1,
        );
    let tmp = TempDir::new("diverged");
    let file = tmp.write("light.toml", &text);
    let out = tmp.path().join("out");
    let o = loco(&[
        "run".as_ref(),
        file.as_os_str(),
        "--quiet".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(o.code, Some(1), "{o:#?}");
    o.assert_no_panic();
    assert!(
        o.stderr.contains("light.toml") && o.stderr.contains("diverged"),
        "{o:#?}"
    );
    // Said as a run that stopped, not as the program's own failure.
    assert!(o.stderr.contains("run stopped:"), "{o:#?}");
    assert!(!o.stderr.contains("internal failure"), "{o:#?}");
    // The run up to the divergence is written, its summary saying why it stopped, every
    // number in it finite.
    let dir = out.join("quick");
    assert!(o.stderr.contains(&dir.display().to_string()), "{o:#?}");
    let summary = read_json(&dir.join("summary.json"));
    let why = field(&summary, "stopped")
        .as_str()
        .expect("stopped is a string");
    assert!(why.contains("diverged at t = "), "{why}");
    assert_eq!(field(&summary, "reached_goal"), &Value::Bool(false));
    let simulated = finite(&summary, "simulated_s");
    assert!(simulated > 0.0 && simulated < 20.0, "simulated {simulated}");
    finite(&summary, "final_position_error_m");
    let (header, rows) = read_csv(&dir.join("trajectory.csv"));
    let data = numeric_rows(&dir.join("trajectory.csv"), &header, &rows);
    assert!(!data.is_empty());
    let t = column(&header, "t");
    assert!(data.last().unwrap()[t] <= simulated + 1e-9);
    assert_svg(&dir.join("paths.svg"));
}
