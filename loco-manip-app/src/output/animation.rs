//! `animation.html`: a run played back in the browser, self-contained (no network, no files
//! beside it). The page draws the top view frame by frame (the object's footprint and path, the
//! robots with their pushes as arrows, the obstacles with their barrier circles, the goal) and
//! has play / pause, a time slider and a playback speed. The run's data is embedded as one JSON
//! object, sampled at [`FRAME_RATE_HZ`] at most and rounded to 0.1 mm, 0.1 mrad and 0.01 N.

use std::path::Path;

use serde::Serialize;

use super::files::{write_text, WriteError};
use crate::closed_loop::RunLog;

/// Frames a second of simulated time at most (the planner's ticks are sampled down to this).
pub const FRAME_RATE_HZ: f64 = 25.0;

/// The marker lines round the embedded JSON (`<script id="run-data">`), for tools and tests.
pub const DATA_BEGIN: &str = "<script id=\"run-data\" type=\"application/json\">";
/// See [`DATA_BEGIN`].
pub const DATA_END: &str = "</script>";

/// The data the page plays back.
#[derive(Debug, Clone, Serialize)]
pub struct AnimationData {
    /// Scenario name.
    pub name: String,
    /// `"ideal"` or `"full"`.
    pub fidelity: String,
    /// One line on the outcome (from the summary).
    pub outcome: String,
    /// Object footprint `[length, width]` (m).
    pub object_size_m: [f64; 2],
    /// Goal pose.
    pub goal: [f64; 3],
    /// Goal position tolerance (m).
    pub goal_tolerance_m: f64,
    /// Robot model names and footprints `[length, width]` (m).
    pub robots: Vec<RobotInfo>,
    /// Obstacle radii and object barrier radii (m).
    pub obstacles: Vec<ObstacleInfo>,
    /// Push force shown as an arrow of one metre (N).
    pub force_scale_n: f64,
    /// The frames.
    pub frames: Frames,
}

/// A robot's fixed data.
#[derive(Debug, Clone, Serialize)]
pub struct RobotInfo {
    /// Model name.
    pub model: String,
    /// Footprint `[length, width]` (m).
    pub size_m: [f64; 2],
}

/// An obstacle's fixed data.
#[derive(Debug, Clone, Serialize)]
pub struct ObstacleInfo {
    /// Physical radius (m).
    pub radius_m: f64,
    /// Object barrier radius `R_jm` (m).
    pub barrier_radius_m: f64,
}

/// The sampled run, one array a quantity (columns, so that the page stays small).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Frames {
    /// Time (s).
    pub t: Vec<f64>,
    /// Object pose.
    pub x: Vec<f64>,
    /// See `x`.
    pub y: Vec<f64>,
    /// See `x`.
    pub yaw: Vec<f64>,
    /// Least object clearance to an obstacle at the frame (m; 1e9 without obstacles).
    pub clearance_m: Vec<f64>,
    /// Per robot.
    pub robots: Vec<RobotFrames>,
    /// Per obstacle: positions.
    pub obstacles: Vec<ObstacleFrames>,
}

/// A robot's sampled data.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RobotFrames {
    /// Trunk pose.
    pub x: Vec<f64>,
    /// See `x`.
    pub y: Vec<f64>,
    /// See `x`.
    pub yaw: Vec<f64>,
    /// Contact point on the object (world).
    pub cx: Vec<f64>,
    /// See `cx`.
    pub cy: Vec<f64>,
    /// The push delivered at the object (N): measured at `full` fidelity, commanded at `ideal`.
    pub force_n: Vec<f64>,
}

/// An obstacle's sampled positions.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ObstacleFrames {
    /// Position.
    pub x: Vec<f64>,
    /// See `x`.
    pub y: Vec<f64>,
}

fn round_to(v: f64, step: f64) -> f64 {
    if v.is_finite() {
        (v / step).round() * step
    } else {
        v
    }
}

/// The frames of `log`: every `stride`-th tick (the last one always), with `stride` the number
/// of ticks in `1 / FRAME_RATE_HZ` at the log's tick rate.
pub fn animation_data(log: &RunLog) -> AnimationData {
    let ticks = log.ticks.as_slice();
    let tick_dt = match ticks {
        [a, b, ..] if b.t > a.t => b.t - a.t,
        _ => 1.0 / FRAME_RATE_HZ,
    };
    let stride = ((1.0 / FRAME_RATE_HZ) / tick_dt).round().max(1.0) as usize;
    let mut picked: Vec<usize> = (0..ticks.len()).step_by(stride).collect();
    if let Some(last) = ticks.len().checked_sub(1) {
        if picked.last() != Some(&last) {
            picked.push(last);
        }
    }
    let nr = log.robot_names.len();
    let no = log.obstacle_radii_m.len();
    let mut f = Frames {
        robots: vec![RobotFrames::default(); nr],
        obstacles: vec![ObstacleFrames::default(); no],
        ..Frames::default()
    };
    let (m, rad, n) = (1e-4, 1e-4, 1e-2);
    let mut force_max: f64 = 0.0;
    for &k in &picked {
        let r = &ticks[k];
        f.t.push(round_to(r.t, 1e-3));
        f.x.push(round_to(r.q[0], m));
        f.y.push(round_to(r.q[1], m));
        f.yaw.push(round_to(r.q[2], rad));
        f.clearance_m.push(round_to(r.clearance_object_m, m));
        for (rf, rr) in f.robots.iter_mut().zip(&r.robots) {
            rf.x.push(round_to(rr.pose[0], m));
            rf.y.push(round_to(rr.pose[1], m));
            rf.yaw.push(round_to(rr.pose[2], rad));
            rf.cx.push(round_to(rr.contact_world[0], m));
            rf.cy.push(round_to(rr.contact_world[1], m));
            rf.force_n.push(round_to(rr.force_meas_n, n));
            if rr.force_meas_n.is_finite() {
                force_max = force_max.max(rr.force_meas_n);
            }
        }
        for (of, o) in f.obstacles.iter_mut().zip(&r.obstacles) {
            of.x.push(round_to(o[0], m));
            of.y.push(round_to(o[1], m));
        }
    }
    AnimationData {
        name: log.summary.scenario.clone(),
        fidelity: log.summary.fidelity.clone(),
        outcome: outcome(log),
        object_size_m: log.object_size_m,
        goal: log.goal,
        goal_tolerance_m: log.goal_tolerance_m,
        robots: log
            .robot_names
            .iter()
            .zip(&log.robot_sizes_m)
            .map(|(name, &size)| RobotInfo {
                model: name.clone(),
                size_m: size,
            })
            .collect(),
        obstacles: log
            .obstacle_radii_m
            .iter()
            .zip(&log.obstacle_barrier_radii_m)
            .map(|(&r, &b)| ObstacleInfo {
                radius_m: r,
                barrier_radius_m: b,
            })
            .collect(),
        // The largest push draws as an arrow as long as the object (at least 10 N a metre).
        force_scale_n: (force_max / log.object_size_m[0].max(0.1)).max(10.0),
        frames: f,
    }
}

/// The page for `data`.
///
/// # Errors
/// When the data cannot be serialised (it always can: the error is passed on, not unwrapped).
pub fn animation_html(data: &AnimationData) -> Result<String, serde_json::Error> {
    // `</` cannot occur in the data's strings after this, so the script element stays closed
    // where it should.
    let json = serde_json::to_string(data)?.replace("</", "<\\/");
    let title = html_escape(&data.name);
    Ok(PAGE
        .replace("{{TITLE}}", &title)
        .replace("{{DATA}}", &format!("{DATA_BEGIN}{json}{DATA_END}")))
}

/// "reached the goal at 25.0 s" or "did not reach the goal (0.32 m, 1.41 rad off)", and the
/// obstacle contacts when there were any.
fn outcome(log: &RunLog) -> String {
    let s = &log.summary;
    let mut text = match (s.reached_goal, s.time_to_goal_s) {
        (true, Some(t)) => format!("reached the goal at {t:.1} s"),
        _ => format!(
            "did not reach the goal ({:.2} m, {:.2} rad off)",
            s.final_position_error_m, s.final_yaw_error_rad
        ),
    };
    let c = &s.collisions;
    if c.object_obstacle + c.robot_obstacle > 0 {
        text += &format!(
            "; obstacle contacts: object {}, robots {}",
            c.object_obstacle, c.robot_obstacle
        );
    }
    text
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Writes `animation.html` of a run into `path`.
///
/// # Errors
/// When the file cannot be written.
pub fn write_animation(path: &Path, log: &RunLog) -> Result<(), WriteError> {
    let html = animation_html(&animation_data(log)).map_err(|e| WriteError {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    write_text(path, &html)
}

const PAGE: &str = include_str!("animation.html");
