//! `summary.json` and `trajectory.csv` of a run, `trajectory.csv` of a push.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::closed_loop::RunLog;
use crate::sim::PushSample;

/// A file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct WriteError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    pub reason: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> WriteError {
    WriteError {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Creates `dir` (and parents).
///
/// # Errors
/// When the directory cannot be created.
pub fn create_dir(dir: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(dir).map_err(|e| err(dir, e))
}

/// Writes `value` as pretty JSON to `path`.
///
/// # Errors
/// When the file cannot be written.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), WriteError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| err(path, e))?;
    std::fs::write(path, text + "\n").map_err(|e| err(path, e))
}

/// The column names of a run's `trajectory.csv`.
pub fn trajectory_header(log: &RunLog) -> Vec<String> {
    let mut h: Vec<String> = ["t", "x", "y", "yaw", "vx", "vy", "omega"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for i in 0..log.robot_names.len() {
        for c in [
            "force_cmd_n",
            "d_m",
            "contact_x",
            "contact_y",
            "force_meas_n",
            "x",
            "y",
            "yaw",
            "clearance_m",
            "barrier_m",
            "grf_x_n",
            "grf_y_n",
            "grf_z_n",
            "height_m",
            "roll_rad",
            "pitch_rad",
        ] {
            h.push(format!("robot{i}_{c}"));
        }
    }
    for j in 0..log.obstacle_radii_m.len() {
        h.push(format!("obstacle{j}_x"));
        h.push(format!("obstacle{j}_y"));
    }
    h.extend(
        [
            "clearance_object_m",
            "barrier_object_m",
            "solve_ms",
            "sqp_iterations",
            "solve_failed",
            "step_length",
            "psi_m",
            "psi_ip",
            "psi_mrgx",
            "psi_mrgy",
            "psi_fx",
            "psi_fy",
            "psi_mz",
            "s_x",
            "s_y",
            "s_yaw",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    h
}

/// Writes a run's `trajectory.csv`: one row a planner tick.
///
/// # Errors
/// When the file cannot be written.
pub fn write_trajectory(path: &Path, log: &RunLog) -> Result<(), WriteError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| err(path, e))?;
    w.write_record(trajectory_header(log))
        .map_err(|e| err(path, e))?;
    let mut row: Vec<String> = Vec::new();
    for r in &log.ticks {
        row.clear();
        let mut push = |v: f64| row.push(format!("{v}"));
        push(r.t);
        r.q.iter().chain(&r.qdot).for_each(|&v| push(v));
        for (i, rob) in r.robots.iter().enumerate() {
            for v in [
                rob.force_cmd_n,
                rob.d_m,
                rob.contact_world[0],
                rob.contact_world[1],
                rob.force_meas_n,
                rob.pose[0],
                rob.pose[1],
                rob.pose[2],
                rob.clearance_m,
                r.barrier_robots_m[i],
                rob.grf_n[0],
                rob.grf_n[1],
                rob.grf_n[2],
                rob.trunk_height_tilt[0],
                rob.trunk_height_tilt[1],
                rob.trunk_height_tilt[2],
            ] {
                push(v);
            }
        }
        for o in &r.obstacles {
            push(o[0]);
            push(o[1]);
        }
        push(r.clearance_object_m);
        push(r.barrier_object_m);
        push(r.solve_ms);
        push(r.iterations as f64);
        push(if r.failed { 1.0 } else { 0.0 });
        push(r.step_length);
        r.psi_hat.iter().chain(&r.s).for_each(|&v| push(v));
        w.write_record(&row).map_err(|e| err(path, e))?;
    }
    w.flush().map_err(|e| err(path, e))
}

/// Writes a push's `trajectory.csv` (`t, x, y, yaw, vx, vy, omega, com_x, com_y`).
///
/// # Errors
/// When the file cannot be written.
pub fn write_push_trajectory(path: &Path, samples: &[PushSample]) -> Result<(), WriteError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| err(path, e))?;
    for s in samples {
        w.serialize(s).map_err(|e| err(path, e))?;
    }
    w.flush().map_err(|e| err(path, e))
}

/// Writes `summary.json`, `trajectory.csv`, the figures and `animation.html` of a run into
/// `dir`; returns the files written.
///
/// # Errors
/// When a file cannot be written.
pub fn write_run(dir: &Path, log: &RunLog) -> Result<Vec<PathBuf>, WriteError> {
    create_dir(dir)?;
    let summary = dir.join("summary.json");
    write_json(&summary, &log.summary)?;
    let traj = dir.join("trajectory.csv");
    write_trajectory(&traj, log)?;
    let mut files = vec![summary, traj];
    files.extend(super::figures::write_figures(log, dir).map_err(|e| err(dir, e))?);
    let animation = dir.join("animation.html");
    super::animation::write_animation(&animation, log)?;
    files.push(animation);
    Ok(files)
}

/// Writes `text` to `path`.
///
/// # Errors
/// When the file cannot be written.
pub fn write_text(path: &Path, text: &str) -> Result<(), WriteError> {
    let mut f = std::fs::File::create(path).map_err(|e| err(path, e))?;
    f.write_all(text.as_bytes()).map_err(|e| err(path, e))
}
