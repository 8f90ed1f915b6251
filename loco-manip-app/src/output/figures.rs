//! The figures of a run (SCENARIOS.md, "Output files"): four SVGs drawn with `plotters`' SVG
//! backend, which writes text as `<text>` elements and so needs no font at run time.
//!
//! - `paths.svg`: top view with equal axis scaling: the object's path (footprint centre `p`)
//!   with its footprint every ~2 s and at the end, each robot's centre path, obstacles (filled,
//!   physical radius; moving ones with their path and a few timed snapshots), each obstacle's
//!   object barrier circle (dashed), start and goal (with its tolerance circle);
//! - `forces.svg`: commanded and measured force against time, one panel per robot;
//! - `ground_forces.svg` (`full` fidelity only): each robot's ground reaction forces, vertical
//!   and horizontal sums over its feet, against time; `paths.svg` then also marks footholds;
//! - `clearances.svg`: exact clearance and barrier value against time, one panel for the object
//!   and one per robot, with a zero line;
//! - `adaptation.svg`: the seven `psi_hat` entries against time: friction `[F_x, F_y, M_z]` in
//!   one panel, inertial `[m, I_p, m r_Gx, m r_Gy]` in another.
//!
//! [`write_figures`] draws one run (one colour per robot); [`write_comparison_figures`]
//! overlays several runs in the same four figures (one colour per run). Non-finite values are
//! skipped (a line is broken there), series longer than [`MAX_POINTS`] are decimated, and empty
//! runs still give (empty) figures.

use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::closed_loop::record::{RunLog, TickRecord};

/// Most points drawn per line: longer series are decimated (time series keep each bucket's
/// minimum and maximum, paths every k-th point and the last).
pub const MAX_POINTS: usize = 2000;

/// Simulated time between two footprint snapshots in the top view (s), widened for long runs
/// so that at most [`MAX_SNAPSHOTS`] are drawn.
const SNAPSHOT_INTERVAL_S: f64 = 2.0;
/// Most footprint snapshots per run in the top view.
const MAX_SNAPSHOTS: usize = 30;
/// Most timed snapshots of a moving obstacle in the top view.
const MAX_OBSTACLE_SNAPSHOTS: usize = 5;
/// An obstacle that moves less than this over the run is drawn as static (m).
const STATIC_TOLERANCE_M: f64 = 1e-3;
/// Width of the legend column on the right of every figure (px).
const LEGEND_WIDTH: u32 = 250;
/// Longest legend label (characters) before it is shortened.
const LEGEND_CHARS: usize = 34;

/// The figure files, in the order they are written.
const FILES: [&str; 5] = [
    "paths.svg",
    "forces.svg",
    "clearances.svg",
    "adaptation.svg",
    "ground_forces.svg",
];

const FONT: &str = "sans-serif";
const BLACK_: RGBColor = RGBColor(0, 0, 0);
const OBSTACLE: RGBColor = RGBColor(110, 110, 110);
const BARRIER: RGBColor = RGBColor(200, 70, 70);
const GRID: RGBColor = RGBColor(228, 228, 228);
const LEGEND_GREY: RGBColor = RGBColor(90, 90, 90);
/// Line colours (tab10 without its grey, which the obstacles use).
const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Why a figure could not be written: each variant names the file (or directory).
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The output directory could not be created.
    #[error("cannot create the figure directory {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Plotting the figure failed.
    #[error("cannot draw {}: {reason}", path.display())]
    Draw {
        /// The figure file.
        path: PathBuf,
        /// What plotters (or the figure code) reported.
        reason: String,
    },
    /// The SVG could not be written to disk.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The figure file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Writes `paths.svg`, `forces.svg`, `clearances.svg` and `adaptation.svg` of one run into
/// `dir` (created if missing) and returns their paths. The titles carry the scenario name.
pub fn write_figures(log: &RunLog, dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let name = if log.summary.scenario.trim().is_empty() {
        "run".to_string()
    } else {
        log.summary.scenario.clone()
    };
    let runs = [Run {
        label: name.clone(),
        log,
    }];
    write_all(&runs, Mode::Single, &name, dir)
}

/// Writes the same four figures as [`write_figures`] with the runs overlaid, one colour per
/// run, each labelled with its given name; returns the paths written.
pub fn write_comparison_figures(
    logs: &[(&str, &RunLog)],
    dir: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let runs: Vec<Run> = logs
        .iter()
        .map(|(label, log)| Run {
            label: label.to_string(),
            log,
        })
        .collect();
    let names: Vec<&str> = logs.iter().map(|(label, _)| *label).collect();
    let name = if names.is_empty() {
        "compare (no runs)".to_string()
    } else {
        format!("compare {}", names.join(" / "))
    };
    write_all(&runs, Mode::Compare, &name, dir)
}

// ---------------------------------------------------------------------------------------------
// Plumbing

struct Run<'a> {
    label: String,
    log: &'a RunLog,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// One run: colours tell robots (entries) apart.
    Single,
    /// Several runs: colours tell runs apart.
    Compare,
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn write_all(
    runs: &[Run],
    mode: Mode,
    name: &str,
    dir: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    std::fs::create_dir_all(dir).map_err(|source| FigureError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::with_capacity(FILES.len());
    for file in FILES {
        let path = dir.join(file);
        match file {
            "paths.svg" => render(&path, paths_size(), |root| {
                paths_figure(root, runs, mode, name)
            })?,
            "forces.svg" => {
                let panels = force_panels(runs, mode);
                let legend = force_legend(runs, mode);
                time_figure(&path, &format!("Forces: {name}"), panels, legend)?
            }
            "clearances.svg" => {
                let panels = clearance_panels(runs, mode);
                let legend = clearance_legend(runs, mode);
                time_figure(&path, &format!("Clearances: {name}"), panels, legend)?
            }
            "ground_forces.svg" => {
                if !runs.iter().any(|r| r.log.summary.fidelity == "full") {
                    continue;
                }
                let panels = ground_force_panels(runs, mode);
                let legend = ground_force_legend(runs, mode);
                time_figure(
                    &path,
                    &format!("Ground reaction forces: {name}"),
                    panels,
                    legend,
                )?
            }
            _ => {
                let panels = adaptation_panels(runs, mode);
                let legend = adaptation_legend(runs, mode);
                time_figure(
                    &path,
                    &format!("Adaptation estimate: {name}"),
                    panels,
                    legend,
                )?
            }
        }
        written.push(path);
    }
    Ok(written)
}

/// Draws into an SVG string and writes it to `path`. A panic inside plotters becomes an error:
/// a figure must not take the rest of a run's output down with it.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<(), FigureError> {
    let drawn = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut svg = String::new();
        let result = {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            draw(&root)
                .and_then(|()| root.present().map_err(|e| e.into()))
                .map_err(|e| e.to_string())
        };
        result.map(|()| svg)
    }));
    let svg = match drawn {
        Ok(Ok(svg)) => svg,
        Ok(Err(reason)) => {
            return Err(FigureError::Draw {
                path: path.to_path_buf(),
                reason,
            })
        }
        Err(_) => {
            return Err(FigureError::Draw {
                path: path.to_path_buf(),
                reason: "the plotting code panicked".to_string(),
            })
        }
    };
    std::fs::write(path, svg).map_err(|source| FigureError::Write {
        path: path.to_path_buf(),
        source,
    })
}

fn font(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK_)
}

fn shorten(text: &str, max_chars: usize) -> String {
    if text.chars().count() <= max_chars {
        text.to_string()
    } else {
        let head: String = text.chars().take(max_chars.saturating_sub(3)).collect();
        format!("{head}...")
    }
}

fn palette(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

// ---------------------------------------------------------------------------------------------
// Data helpers

fn finite(p: (f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// Splits a sequence at its non-finite points into runs of finite points (single points kept).
fn split_finite(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut segments = Vec::new();
    let mut current = Vec::new();
    for p in points {
        if finite(p) {
            current.push(p);
        } else if !current.is_empty() {
            segments.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

/// Indices `0..n` thinned to at most about [`MAX_POINTS`], always keeping the last.
fn stride_indices(n: usize) -> Vec<usize> {
    if n <= MAX_POINTS {
        return (0..n).collect();
    }
    let step = n.div_ceil(MAX_POINTS);
    let mut idx: Vec<usize> = (0..n).step_by(step).collect();
    if idx.last() != Some(&(n - 1)) {
        idx.push(n - 1);
    }
    idx
}

/// A time series split at non-finite values and, when longer than [`MAX_POINTS`], reduced to
/// each bucket's minimum and maximum (in time order), so peaks survive.
fn time_series(points: Vec<(f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let n = points.len();
    let segments = split_finite(points);
    if n <= MAX_POINTS {
        return segments;
    }
    let bucket = n.div_ceil(MAX_POINTS / 2).max(1);
    segments
        .into_iter()
        .map(|seg| {
            let mut out = Vec::with_capacity(2 * seg.len() / bucket + 2);
            for chunk in seg.chunks(bucket) {
                let (mut lo, mut hi) = (0, 0);
                for (k, p) in chunk.iter().enumerate() {
                    if p.1 < chunk[lo].1 {
                        lo = k;
                    }
                    if p.1 > chunk[hi].1 {
                        hi = k;
                    }
                }
                let (a, b) = (lo.min(hi), lo.max(hi));
                out.push(chunk[a]);
                if b != a {
                    out.push(chunk[b]);
                }
            }
            if let (Some(last), Some(end)) = (out.last(), seg.last()) {
                if last != end {
                    out.push(*end);
                }
            }
            out
        })
        .collect()
}

/// A line split into runs of finite points.
type Segments = Vec<Vec<(f64, f64)>>;

/// A path (x, y) thinned by [`stride_indices`], split at non-finite points, and thinned again
/// to points at least `min_step` apart (about a pixel or two: a stroke through many points per
/// pixel, rounded to whole pixels, looks beaded). Each segment keeps its first and last point.
fn path_series(points: &[(f64, f64)], min_step: f64) -> Vec<Vec<(f64, f64)>> {
    let segments = split_finite(stride_indices(points.len()).into_iter().map(|i| points[i]));
    if !(min_step.is_finite() && min_step > 0.0) {
        return segments;
    }
    segments
        .into_iter()
        .map(|seg| {
            let mut out: Vec<(f64, f64)> = Vec::with_capacity(seg.len());
            for (k, &p) in seg.iter().enumerate() {
                let far = out
                    .last()
                    .is_none_or(|q| (p.0 - q.0).hypot(p.1 - q.1) >= min_step);
                if far {
                    out.push(p);
                } else if k + 1 == seg.len() {
                    // Replace the last kept point by the segment's end.
                    if out.len() > 1 {
                        out.pop();
                    }
                    out.push(p);
                }
            }
            out
        })
        .collect()
}

fn robot_count(log: &RunLog) -> usize {
    log.ticks
        .iter()
        .map(|t| t.robots.len())
        .max()
        .unwrap_or(0)
        .max(log.robot_names.len())
}

fn obstacle_count(log: &RunLog) -> usize {
    log.ticks
        .iter()
        .map(|t| t.obstacles.len())
        .max()
        .unwrap_or(0)
        .max(log.obstacle_radii_m.len())
}

fn robot_name(log: &RunLog, i: usize) -> String {
    match log.robot_names.get(i) {
        Some(name) if !name.is_empty() => format!("robot {} ({name})", i + 1),
        _ => format!("robot {}", i + 1),
    }
}

/// Corners (closed) of a `size` rectangle centred at `(x, y)` and turned by `yaw`.
fn rectangle(x: f64, y: f64, yaw: f64, size: [f64; 2]) -> Option<Vec<(f64, f64)>> {
    if !(x.is_finite() && y.is_finite() && yaw.is_finite()) {
        return None;
    }
    let (l, w) = (size[0] / 2.0, size[1] / 2.0);
    if !(l.is_finite() && w.is_finite()) || l <= 0.0 || w <= 0.0 {
        return None;
    }
    let (s, c) = yaw.sin_cos();
    let corner = |a: f64, b: f64| (x + c * a - s * b, y + s * a + c * b);
    Some(vec![
        corner(l, w),
        corner(-l, w),
        corner(-l, -w),
        corner(l, -w),
        corner(l, w),
    ])
}

/// A closed polygon approximating a circle.
fn circle(x: f64, y: f64, r: f64) -> Option<Vec<(f64, f64)>> {
    if !(x.is_finite() && y.is_finite() && r.is_finite()) || r <= 0.0 {
        return None;
    }
    const N: usize = 72;
    Some(
        (0..=N)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / N as f64;
                (x + r * a.cos(), y + r * a.sin())
            })
            .collect(),
    )
}

/// Tick indices of the footprint snapshots: the first tick, one every interval, the last.
fn snapshot_indices(ticks: &[TickRecord]) -> Vec<usize> {
    let times: Vec<(usize, f64)> = ticks
        .iter()
        .enumerate()
        .filter(|(_, t)| t.t.is_finite())
        .map(|(i, t)| (i, t.t))
        .collect();
    let (Some(&(first, t0)), Some(&(last, t1))) = (times.first(), times.last()) else {
        return Vec::new();
    };
    let duration = (t1 - t0).max(0.0);
    let mut interval = SNAPSHOT_INTERVAL_S;
    if duration / interval > MAX_SNAPSHOTS as f64 {
        interval = nice_ceil(duration / MAX_SNAPSHOTS as f64);
    }
    let mut idx = vec![first];
    let mut next = t0 + interval;
    for &(i, t) in &times {
        if t >= next - 1e-9 {
            idx.push(i);
            while next <= t + 1e-9 {
                next += interval;
            }
        }
    }
    if *idx.last().unwrap_or(&usize::MAX) != last {
        // Drop a snapshot too close to the final one (they would overlap).
        if let Some(&prev) = idx.last() {
            if idx.len() > 1 && (t1 - ticks[prev].t) < 0.5 * interval {
                idx.pop();
            }
        }
        idx.push(last);
    }
    idx
}

/// The smallest of 1, 2, 5 times a power of ten that is at least `x`.
fn nice_ceil(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|&v| v >= x * (1.0 - 1e-12))
        .unwrap_or(10.0 * p)
}

/// A bounding box of finite points.
#[derive(Clone, Copy)]
struct Bounds {
    x: (f64, f64),
    y: (f64, f64),
}

impl Bounds {
    fn empty() -> Bounds {
        Bounds {
            x: (f64::INFINITY, f64::NEG_INFINITY),
            y: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }
    fn add(&mut self, p: (f64, f64)) {
        if finite(p) {
            self.x = (self.x.0.min(p.0), self.x.1.max(p.0));
            self.y = (self.y.0.min(p.1), self.y.1.max(p.1));
        }
    }
    fn add_y(&mut self, y: f64) {
        if y.is_finite() {
            self.y = (self.y.0.min(y), self.y.1.max(y));
        }
    }
    fn is_empty(&self) -> bool {
        self.x.0 > self.x.1 || self.y.0 > self.y.1
    }
}

/// A finite, non-empty range around `[lo, hi]` with a margin of `pad` of its span.
fn padded(lo: f64, hi: f64, pad: f64, default: (f64, f64)) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || lo > hi {
        return default;
    }
    let span = hi - lo;
    if !span.is_finite() {
        return default;
    }
    let margin = if span > 1e-9 * lo.abs().max(hi.abs()).max(1e-12) {
        pad * span
    } else {
        0.05 * lo.abs().max(1.0)
    };
    let (a, b) = (lo - margin, hi + margin);
    if a.is_finite() && b.is_finite() && a < b {
        (a, b)
    } else {
        default
    }
}

// ---------------------------------------------------------------------------------------------
// Legend

#[derive(Clone, Copy)]
enum Dash {
    Solid,
    Dashed,
    Long,
    Dotted,
}

#[derive(Clone, Copy)]
enum Glyph {
    Line(Dash, u32),
    FilledCircle,
    DashedCircle,
    Rect,
    StartMarker,
    GoalMarker,
    /// No glyph: the label is a heading over the entries below it.
    Heading,
}

struct LegendEntry {
    label: String,
    color: RGBAColor,
    glyph: Glyph,
}

impl LegendEntry {
    fn new(label: impl Into<String>, color: impl Color, glyph: Glyph) -> LegendEntry {
        LegendEntry {
            label: label.into(),
            color: color.to_rgba(),
            glyph,
        }
    }
}

/// Text lines (no glyph) below the legend: a small summary.
fn draw_legend(area: &Area<'_>, entries: &[LegendEntry], notes: &[String]) -> DrawResult {
    let (_, h) = area.dim_in_pixel();
    let row = 22;
    let mut y = 30;
    let bottom = h as i32 - 10;
    for (k, e) in entries.iter().enumerate() {
        if y > bottom - row && k + 1 < entries.len() {
            area.draw(&Text::new(
                format!("... and {} more", entries.len() - k),
                (10, y),
                font(13).pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
            return Ok(());
        }
        let style = ShapeStyle {
            color: e.color,
            filled: false,
            stroke_width: 2,
        };
        let (x0, x1, xc) = (10, 42, 26);
        match e.glyph {
            Glyph::Line(dash, width) => {
                let style = ShapeStyle {
                    stroke_width: width,
                    ..style
                };
                let pts = vec![(x0, y), (x1, y)];
                match dash_pattern(dash) {
                    None => area.draw(&PathElement::new(pts, style))?,
                    Some((a, b)) => area.draw(&DashedPathElement::new(pts, a, b, style))?,
                }
            }
            Glyph::FilledCircle => area.draw(&Circle::new((xc, y), 7, e.color.filled()))?,
            Glyph::DashedCircle => {
                let pts: Vec<(i32, i32)> = (0..=24)
                    .map(|k| {
                        let a = std::f64::consts::TAU * k as f64 / 24.0;
                        (
                            xc + (8.0 * a.cos()).round() as i32,
                            y + (8.0 * a.sin()).round() as i32,
                        )
                    })
                    .collect();
                area.draw(&DashedPathElement::new(
                    pts,
                    4,
                    3,
                    ShapeStyle {
                        stroke_width: 1,
                        ..style
                    },
                ))?
            }
            Glyph::Rect => area.draw(&Rectangle::new(
                [(x0 + 4, y - 6), (x1 - 4, y + 6)],
                ShapeStyle {
                    stroke_width: 1,
                    ..style
                },
            ))?,
            Glyph::StartMarker => area.draw(&Circle::new((xc, y), 6, style))?,
            Glyph::GoalMarker => area.draw(&Cross::new((xc, y), 6, style))?,
            Glyph::Heading => {}
        }
        let x = if matches!(e.glyph, Glyph::Heading) {
            10
        } else {
            50
        };
        area.draw(&Text::new(
            shorten(&e.label, LEGEND_CHARS),
            (x, y),
            font(13).pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        y += row;
    }
    y += 10;
    for note in notes {
        if y > bottom {
            break;
        }
        area.draw(&Text::new(
            shorten(note, LEGEND_CHARS + 4),
            (10, y),
            font(12)
                .color(&LEGEND_GREY)
                .pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        y += 18;
    }
    Ok(())
}

/// Dash length and gap (px); `None` for a solid line.
fn dash_pattern(dash: Dash) -> Option<(i32, i32)> {
    match dash {
        Dash::Solid => None,
        Dash::Dashed => Some((6, 4)),
        Dash::Long => Some((12, 5)),
        Dash::Dotted => Some((2, 3)),
    }
}

fn draw_line(
    chart: &mut Chart<'_, '_>,
    points: &[(f64, f64)],
    style: ShapeStyle,
    dash: Dash,
) -> DrawResult {
    if points.is_empty() {
        return Ok(());
    }
    if points.len() == 1 {
        chart.draw_series(std::iter::once(Circle::new(
            points[0],
            style.stroke_width.max(3),
            style.filled(),
        )))?;
        return Ok(());
    }
    match dash_pattern(dash) {
        None => {
            chart.draw_series(LineSeries::new(points.iter().copied(), style))?;
        }
        Some((a, b)) => {
            chart.draw_series(DashedLineSeries::new(points.iter().copied(), a, b, style))?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Top view

fn paths_size() -> (u32, u32) {
    (1150, 850)
}

/// One obstacle as drawn: static (one circle) or moving (path and timed circles).
struct ObstacleDraw {
    radius: Option<f64>,
    barrier: Option<f64>,
    /// (tick index, position) of each snapshot; one for a static obstacle.
    snapshots: Vec<(f64, (f64, f64))>,
    path: Vec<(f64, f64)>,
    moving: bool,
}

fn obstacles_of(log: &RunLog, snapshots: &[usize]) -> Vec<ObstacleDraw> {
    let n = obstacle_count(log);
    // Moving-obstacle snapshots: a few of the footprint snapshot times, evenly picked.
    let picks: Vec<usize> = if snapshots.len() <= MAX_OBSTACLE_SNAPSHOTS {
        snapshots.to_vec()
    } else {
        let m = snapshots.len() - 1;
        let mut p: Vec<usize> = (0..MAX_OBSTACLE_SNAPSHOTS)
            .map(|k| {
                snapshots[(k * m + (MAX_OBSTACLE_SNAPSHOTS - 1) / 2) / (MAX_OBSTACLE_SNAPSHOTS - 1)]
            })
            .collect();
        p.dedup();
        p
    };
    (0..n)
        .map(|j| {
            let pos = |t: &TickRecord| {
                t.obstacles
                    .get(j)
                    .map(|o| (o[0], o[1]))
                    .unwrap_or((f64::NAN, f64::NAN))
            };
            let path: Vec<(f64, f64)> = log.ticks.iter().map(pos).collect();
            let first = path.iter().copied().find(|p| finite(*p));
            let moving = first.is_some_and(|f| {
                path.iter()
                    .filter(|p| finite(**p))
                    .any(|p| (p.0 - f.0).hypot(p.1 - f.1) > STATIC_TOLERANCE_M)
            });
            let snapshots = if moving {
                picks
                    .iter()
                    .map(|&i| (log.ticks[i].t, path[i]))
                    .filter(|(_, p)| finite(*p))
                    .collect()
            } else {
                first.map(|p| vec![(f64::NAN, p)]).unwrap_or_default()
            };
            ObstacleDraw {
                radius: log
                    .obstacle_radii_m
                    .get(j)
                    .copied()
                    .filter(|r| r.is_finite() && *r > 0.0),
                barrier: log
                    .obstacle_barrier_radii_m
                    .get(j)
                    .copied()
                    .filter(|r| r.is_finite() && *r > 0.0),
                snapshots,
                path: if moving { path } else { Vec::new() },
                moving,
            }
        })
        .collect()
}

/// Everything one run draws in the top view.
struct RunPaths {
    object: Vec<(f64, f64)>,
    /// Object footprints at the snapshots; the last one is the end.
    footprints: Vec<Vec<(f64, f64)>>,
    robots: Vec<Vec<(f64, f64)>>,
    robot_footprints: Vec<Vec<Vec<(f64, f64)>>>,
    footholds: Vec<Vec<(f64, f64)>>,
    obstacles: Vec<ObstacleDraw>,
    start: (f64, f64),
    goal: (f64, f64),
    goal_footprint: Option<Vec<(f64, f64)>>,
    goal_tolerance: Option<Vec<(f64, f64)>>,
}

fn run_paths(log: &RunLog) -> RunPaths {
    let snaps = snapshot_indices(&log.ticks);
    let object: Vec<(f64, f64)> = log.ticks.iter().map(|t| (t.q[0], t.q[1])).collect();
    let footprints = snaps
        .iter()
        .filter_map(|&i| {
            let q = log.ticks[i].q;
            rectangle(q[0], q[1], q[2], log.object_size_m)
        })
        .collect();
    let nr = robot_count(log);
    let robot_pose =
        |t: &TickRecord, i: usize| t.robots.get(i).map(|r| r.pose).unwrap_or([f64::NAN; 3]);
    let robots = (0..nr)
        .map(|i| {
            log.ticks
                .iter()
                .map(|t| {
                    let p = robot_pose(t, i);
                    (p[0], p[1])
                })
                .collect()
        })
        .collect();
    let robot_footprints = (0..nr)
        .map(|i| {
            let Some(&size) = log.robot_sizes_m.get(i) else {
                return Vec::new();
            };
            snaps
                .iter()
                .filter_map(|&k| {
                    let p = robot_pose(&log.ticks[k], i);
                    rectangle(p[0], p[1], p[2], size)
                })
                .collect()
        })
        .collect();
    let footholds = log
        .footholds
        .iter()
        .map(|f| f.iter().map(|p| (p[0], p[1])).collect())
        .collect();
    RunPaths {
        object,
        footprints,
        robots,
        robot_footprints,
        footholds,
        obstacles: obstacles_of(log, &snaps),
        start: (log.start[0], log.start[1]),
        goal: (log.goal[0], log.goal[1]),
        goal_footprint: rectangle(log.goal[0], log.goal[1], log.goal[2], log.object_size_m),
        goal_tolerance: circle(log.goal[0], log.goal[1], log.goal_tolerance_m),
    }
}

fn same_point(a: (f64, f64), b: (f64, f64)) -> bool {
    (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9
}

fn same_obstacle(a: &ObstacleDraw, b: &ObstacleDraw) -> bool {
    let pts = |o: &ObstacleDraw| {
        (
            o.snapshots.first().map(|s| s.1),
            o.snapshots.last().map(|s| s.1),
        )
    };
    let close = |x: Option<f64>, y: Option<f64>| match (x, y) {
        (Some(x), Some(y)) => (x - y).abs() < 1e-9,
        (None, None) => true,
        _ => false,
    };
    let (a0, a1) = pts(a);
    let (b0, b1) = pts(b);
    let pt = |x: Option<(f64, f64)>, y: Option<(f64, f64)>| match (x, y) {
        (Some(x), Some(y)) => same_point(x, y),
        (None, None) => true,
        _ => false,
    };
    a.moving == b.moving
        && close(a.radius, b.radius)
        && close(a.barrier, b.barrier)
        && pt(a0, b0)
        && pt(a1, b1)
}

fn paths_figure(root: &Area<'_>, runs: &[Run], mode: Mode, name: &str) -> DrawResult {
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let root = root.titled(
        &shorten(&format!("Top view: {name}"), (w as usize - 40) / 11),
        font(24),
    )?;
    let (w, _) = root.dim_in_pixel();
    let (plot, legend) = root.split_horizontally(w - LEGEND_WIDTH);

    let drawn: Vec<RunPaths> = runs.iter().map(|r| run_paths(r.log)).collect();

    // Obstacles, start and goal once each, even when several runs share them.
    let mut obstacles: Vec<&ObstacleDraw> = Vec::new();
    let mut starts: Vec<(f64, f64)> = Vec::new();
    let mut goals: Vec<&RunPaths> = Vec::new();
    for d in &drawn {
        for o in &d.obstacles {
            if !obstacles.iter().any(|p| same_obstacle(p, o)) {
                obstacles.push(o);
            }
        }
        if finite(d.start) && !starts.iter().any(|s| same_point(*s, d.start)) {
            starts.push(d.start);
        }
        if finite(d.goal) && !goals.iter().any(|g| same_point(g.goal, d.goal)) {
            goals.push(d);
        }
    }

    let mut bounds = Bounds::empty();
    for d in &drawn {
        d.object.iter().for_each(|p| bounds.add(*p));
        d.footprints.iter().flatten().for_each(|p| bounds.add(*p));
        d.robots.iter().flatten().for_each(|p| bounds.add(*p));
        d.robot_footprints
            .iter()
            .flatten()
            .flatten()
            .for_each(|p| bounds.add(*p));
        bounds.add(d.start);
        bounds.add(d.goal);
        d.goal_footprint
            .iter()
            .flatten()
            .for_each(|p| bounds.add(*p));
        d.goal_tolerance
            .iter()
            .flatten()
            .for_each(|p| bounds.add(*p));
    }
    for o in &obstacles {
        let r = o.radius.unwrap_or(0.0).max(o.barrier.unwrap_or(0.0));
        for &(_, p) in &o.snapshots {
            bounds.add((p.0 - r, p.1 - r));
            bounds.add((p.0 + r, p.1 + r));
        }
        o.path.iter().for_each(|p| bounds.add(*p));
    }
    let span = if bounds.is_empty() {
        1.0
    } else {
        (bounds.x.1 - bounds.x.0).max(bounds.y.1 - bounds.y.0)
    };
    let pad = (0.05 * span).max(0.2);
    let (mut x0, mut x1, mut y0, mut y1) = if bounds.is_empty() {
        (-1.0, 1.0, -1.0, 1.0)
    } else {
        (
            bounds.x.0 - pad,
            bounds.x.1 + pad,
            bounds.y.0 - pad,
            bounds.y.1 + pad,
        )
    };
    if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }

    let build = |xr: (f64, f64), yr: (f64, f64)| {
        ChartBuilder::on(&plot)
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
    };
    // Equal scaling: widen the shorter side to the plotting area's aspect ratio.
    let (pw, ph) = build((x0, x1), (y0, y1))?.plotting_area().dim_in_pixel();
    let (pw, ph) = (pw.max(1) as f64, ph.max(1) as f64);
    let scale = (pw / (x1 - x0)).min(ph / (y1 - y0));
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hx, hy) = (0.5 * pw / scale, 0.5 * ph / scale);
    let mut chart = build((cx - hx, cx + hx), (cy - hy, cy + hy))?;
    // Least distance between drawn path points: 3 px (plotters rounds to whole pixels).
    let step = 3.0 / scale;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .bold_line_style(GRID.stroke_width(1))
        .light_line_style(TRANSPARENT.stroke_width(0))
        .label_style(font(14))
        .axis_desc_style(font(16))
        .draw()?;

    // Obstacles: barrier circles (dashed), bodies (filled), moving ones' paths and snapshots.
    let any_moving = obstacles.iter().any(|o| o.moving);
    let any_obstacle = obstacles.iter().any(|o| !o.snapshots.is_empty());
    // Times of the moving obstacles' snapshots, drawn last (on top of the paths).
    let mut time_labels: Vec<(String, (f64, f64))> = Vec::new();
    for o in &obstacles {
        // Snapshots of one obstacle near the same place (one walking back and forth) share a
        // label: "0 s, 16 s".
        let first_label = time_labels.len();
        let mut label_at: Vec<(f64, f64)> = Vec::new();
        let n = o.snapshots.len().max(1);
        for (k, &(t, p)) in o.snapshots.iter().enumerate() {
            // Later snapshots darker.
            let alpha = if o.moving {
                0.25 + 0.45 * (k + 1) as f64 / n as f64
            } else {
                0.7
            };
            if let Some(c) = o.barrier.and_then(|r| circle(p.0, p.1, r)) {
                let a = if o.moving {
                    0.35 + 0.4 * (k + 1) as f64 / n as f64
                } else {
                    0.9
                };
                draw_line(&mut chart, &c, BARRIER.mix(a).stroke_width(1), Dash::Dashed)?;
            }
            match o.radius.and_then(|r| circle(p.0, p.1, r)) {
                Some(c) => {
                    chart.draw_series(std::iter::once(Polygon::new(
                        c,
                        OBSTACLE.mix(alpha).filled(),
                    )))?;
                }
                None => {
                    chart.draw_series(std::iter::once(Circle::new(
                        p,
                        4,
                        OBSTACLE.mix(alpha).filled(),
                    )))?;
                }
            }
            if o.moving && t.is_finite() {
                let r = o.radius.unwrap_or(0.0);
                let near = label_at
                    .iter()
                    .position(|q| (p.0 - q.0).hypot(p.1 - q.1) < r.max(0.1));
                match near {
                    Some(m) => time_labels[first_label + m].0 += &format!(", {t:.0} s"),
                    None => {
                        label_at.push(p);
                        time_labels.push((format!("{t:.0} s"), (p.0 + 0.71 * r, p.1 + 0.71 * r)));
                    }
                }
            }
        }
        for seg in path_series(&o.path, step) {
            draw_line(
                &mut chart,
                &seg,
                OBSTACLE.mix(0.9).stroke_width(1),
                Dash::Solid,
            )?;
        }
    }

    // Goals: tolerance circle and the goal footprint, dashed.
    for g in &goals {
        if let Some(c) = &g.goal_tolerance {
            draw_line(&mut chart, c, BLACK_.mix(0.6).stroke_width(1), Dash::Dotted)?;
        }
        if let Some(r) = &g.goal_footprint {
            draw_line(&mut chart, r, BLACK_.mix(0.5).stroke_width(1), Dash::Dashed)?;
        }
    }

    // Each run: robots first (thin), then the object on top.
    for (k, d) in drawn.iter().enumerate() {
        for (i, path) in d.robots.iter().enumerate() {
            let colour = match mode {
                Mode::Single => palette(i),
                Mode::Compare => palette(k),
            };
            let (alpha, width) = match mode {
                Mode::Single => (0.9, 2),
                Mode::Compare => (0.45, 1),
            };
            if let Some(rects) = d.robot_footprints.get(i) {
                for r in rects {
                    draw_line(&mut chart, r, colour.mix(0.45).stroke_width(1), Dash::Solid)?;
                }
            }
            if let Some(feet) = d.footholds.get(i) {
                chart.draw_series(
                    feet.iter()
                        .map(|p| Circle::new(*p, 2, colour.mix(0.6).filled())),
                )?;
            }
            for seg in path_series(path, step) {
                draw_line(
                    &mut chart,
                    &seg,
                    colour.mix(alpha).stroke_width(width),
                    Dash::Solid,
                )?;
            }
        }
        let colour = match mode {
            Mode::Single => BLACK_,
            Mode::Compare => palette(k),
        };
        let m = d.footprints.len();
        for (j, r) in d.footprints.iter().enumerate() {
            let width = if j + 1 == m { 2 } else { 1 };
            let alpha = if j + 1 == m { 1.0 } else { 0.55 };
            draw_line(
                &mut chart,
                r,
                colour.mix(alpha).stroke_width(width),
                Dash::Solid,
            )?;
        }
        for seg in path_series(&d.object, step) {
            draw_line(&mut chart, &seg, colour.stroke_width(3), Dash::Solid)?;
        }
    }

    for s in &starts {
        chart.draw_series(std::iter::once(Circle::new(*s, 7, BLACK_.stroke_width(2))))?;
    }
    for g in &goals {
        chart.draw_series(std::iter::once(Cross::new(
            g.goal,
            7,
            BLACK_.stroke_width(3),
        )))?;
    }
    for (text, at) in time_labels {
        chart.draw_series(std::iter::once(Text::new(
            text,
            at,
            font(12).color(&BLACK_.mix(0.75)),
        )))?;
    }

    // Legend and, for one run, a short summary.
    let mut entries = Vec::new();
    match mode {
        Mode::Single => {
            entries.push(LegendEntry::new(
                "object path (centre p)",
                BLACK_,
                Glyph::Line(Dash::Solid, 3),
            ));
            let every = runs
                .first()
                .and_then(|r| snapshot_interval(&r.log.ticks))
                .map_or_else(String::new, |i| format!(" every {i} s"));
            entries.push(LegendEntry::new(
                format!("object footprint{every}, end"),
                BLACK_.mix(0.55),
                Glyph::Rect,
            ));
            if let Some(run) = runs.first() {
                for i in 0..robot_count(run.log) {
                    entries.push(LegendEntry::new(
                        robot_name(run.log, i),
                        palette(i),
                        Glyph::Line(Dash::Solid, 2),
                    ));
                }
                if run.log.footholds.iter().any(|f| !f.is_empty()) {
                    entries.push(LegendEntry::new(
                        "footholds (dots, robot colour)",
                        LEGEND_GREY,
                        Glyph::FilledCircle,
                    ));
                }
            }
        }
        Mode::Compare => {
            for (k, r) in runs.iter().enumerate() {
                entries.push(LegendEntry::new(
                    r.label.clone(),
                    palette(k),
                    Glyph::Line(Dash::Solid, 3),
                ));
            }
            entries.push(LegendEntry::new(
                "object path (thick)",
                LEGEND_GREY,
                Glyph::Line(Dash::Solid, 3),
            ));
            entries.push(LegendEntry::new(
                "object footprint",
                LEGEND_GREY,
                Glyph::Rect,
            ));
            entries.push(LegendEntry::new(
                "robot paths (thin)",
                LEGEND_GREY.mix(0.6),
                Glyph::Line(Dash::Solid, 1),
            ));
        }
    }
    if any_obstacle {
        entries.push(LegendEntry::new(
            "obstacle",
            OBSTACLE.mix(0.7),
            Glyph::FilledCircle,
        ));
        entries.push(LegendEntry::new(
            "object barrier circle R_jm",
            BARRIER,
            Glyph::DashedCircle,
        ));
    }
    if any_moving {
        entries.push(LegendEntry::new(
            "moving obstacle path, times",
            OBSTACLE,
            Glyph::Line(Dash::Solid, 1),
        ));
    }
    entries.push(LegendEntry::new("start", BLACK_, Glyph::StartMarker));
    entries.push(LegendEntry::new("goal", BLACK_, Glyph::GoalMarker));
    entries.push(LegendEntry::new(
        "goal tolerance",
        BLACK_.mix(0.6),
        Glyph::Line(Dash::Dotted, 1),
    ));
    entries.push(LegendEntry::new(
        "goal footprint",
        BLACK_.mix(0.5),
        Glyph::Line(Dash::Dashed, 1),
    ));

    let mut notes = Vec::new();
    if let (Mode::Single, Some(run)) = (mode, runs.first()) {
        let s = &run.log.summary;
        notes.push(format!("fidelity: {}", s.fidelity));
        notes.push(match (s.reached_goal, s.time_to_goal_s) {
            (true, Some(t)) => format!("goal reached at {t:.1} s"),
            (true, None) => "goal reached".to_string(),
            _ => "goal not reached".to_string(),
        });
        notes.push(format!(
            "final position error {:.3} m",
            s.final_position_error_m
        ));
        notes.push(format!("path length {:.2} m", s.path_length_m));
        notes.push(format!(
            "min object clearance {:.3} m",
            s.min_clearance_object_m
        ));
        notes.push(format!("simulated {:.1} s", s.simulated_s));
        if s.stopped.is_some() {
            notes.push(format!("run stopped: diverged at {:.1} s", s.simulated_s));
        }
    }
    draw_legend(&legend, &entries, &notes)
}

/// The footprint snapshot interval of a run (s), as text.
fn snapshot_interval(ticks: &[TickRecord]) -> Option<String> {
    let times: Vec<f64> = ticks
        .iter()
        .map(|t| t.t)
        .filter(|t| t.is_finite())
        .collect();
    let (t0, t1) = (*times.first()?, *times.last()?);
    let duration = (t1 - t0).max(0.0);
    let interval = if duration / SNAPSHOT_INTERVAL_S > MAX_SNAPSHOTS as f64 {
        nice_ceil(duration / MAX_SNAPSHOTS as f64)
    } else {
        SNAPSHOT_INTERVAL_S
    };
    Some(format!("{interval}"))
}

// ---------------------------------------------------------------------------------------------
// Time figures

struct Line {
    points: Vec<(f64, f64)>,
    color: RGBAColor,
    width: u32,
    dash: Dash,
}

struct Panel {
    caption: String,
    y_label: String,
    lines: Vec<Line>,
    /// Keep 0 in the y range and draw a zero line.
    zero_line: bool,
}

fn series(log: &RunLog, f: impl Fn(&TickRecord) -> f64) -> Vec<(f64, f64)> {
    log.ticks.iter().map(|t| (t.t, f(t))).collect()
}

fn run_color(mode: Mode, run: usize, entity: RGBColor) -> RGBAColor {
    match mode {
        Mode::Single => entity.to_rgba(),
        Mode::Compare => palette(run).to_rgba(),
    }
}

fn time_figure(
    path: &Path,
    title: &str,
    panels: Vec<Panel>,
    legend: Vec<LegendEntry>,
) -> Result<(), FigureError> {
    let n = panels.len().max(1);
    let panel_h = if n <= 2 {
        330
    } else {
        (900 / n as u32).max(190)
    };
    let size = (1150, 70 + panel_h * n as u32 + 25);
    render(path, size, |root| {
        root.fill(&WHITE)?;
        let (w, _) = root.dim_in_pixel();
        let root = root.titled(&shorten(title, (w as usize - 40) / 11), font(24))?;
        let (w, h) = root.dim_in_pixel();
        let (plots, legend_area) = root.split_horizontally(w - LEGEND_WIDTH);
        // The bottom panel also carries the time axis label.
        let breaks: Vec<u32> = (1..n).map(|k| k as u32 * (h - 25) / n as u32).collect();
        let areas = plots.split_by_breakpoints(Vec::<u32>::new(), breaks);

        let mut tb = Bounds::empty();
        for p in &panels {
            for l in &p.lines {
                for &(t, _) in &l.points {
                    if t.is_finite() {
                        tb.x = (tb.x.0.min(t), tb.x.1.max(t));
                    }
                }
            }
        }
        let (t0, t1) = if tb.x.0 < tb.x.1 && (tb.x.1 - tb.x.0).is_finite() {
            (tb.x.0, tb.x.1)
        } else if tb.x.0 == tb.x.1 {
            (tb.x.0, tb.x.0 + 1.0)
        } else {
            (0.0, 1.0)
        };

        for (k, (area, panel)) in areas.iter().zip(&panels).enumerate() {
            let last = k + 1 == panels.len();
            let segments: Vec<(Segments, &Line)> = panel
                .lines
                .iter()
                .map(|l| (time_series(l.points.clone()), l))
                .collect();
            let mut yb = Bounds::empty();
            for (segs, _) in &segments {
                segs.iter().flatten().for_each(|p| yb.add_y(p.1));
            }
            let has_data = yb.y.0 <= yb.y.1;
            if panel.zero_line {
                yb.add_y(0.0);
            }
            let (y0, y1) = if yb.y.0 <= yb.y.1 {
                padded(yb.y.0, yb.y.1, 0.06, (-1.0, 1.0))
            } else {
                (-1.0, 1.0)
            };
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.caption, font(17))
                .margin(8)
                .x_label_area_size(if last { 50 } else { 30 })
                .y_label_area_size(75)
                .build_cartesian_2d(t0..t1, y0..y1)?;
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(panel.y_label.as_str())
                .bold_line_style(GRID.stroke_width(1))
                .light_line_style(TRANSPARENT.stroke_width(0))
                .label_style(font(14))
                .axis_desc_style(font(16))
                .y_labels(if panel_h < 250 { 5 } else { 8 });
            if last {
                mesh.x_desc("time (s)");
            }
            mesh.draw()?;
            if panel.zero_line {
                draw_line(
                    &mut chart,
                    &[(t0, 0.0), (t1, 0.0)],
                    BLACK_.mix(0.8).stroke_width(1),
                    Dash::Solid,
                )?;
            }
            for (segs, line) in &segments {
                let style = ShapeStyle {
                    color: line.color,
                    filled: false,
                    stroke_width: line.width,
                };
                for seg in segs {
                    draw_line(&mut chart, seg, style, line.dash)?;
                }
            }
            if !has_data {
                chart.plotting_area().draw(&Text::new(
                    "no finite data",
                    (0.5 * (t0 + t1), y0 + 0.75 * (y1 - y0)),
                    font(16)
                        .color(&LEGEND_GREY)
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                ))?;
            }
        }
        draw_legend(&legend_area, &legend, &[])
    })
}

fn force_panels(runs: &[Run], mode: Mode) -> Vec<Panel> {
    let nr = runs.iter().map(|r| robot_count(r.log)).max().unwrap_or(0);
    if nr == 0 {
        return vec![Panel {
            caption: "no robots".to_string(),
            y_label: "force (N)".to_string(),
            lines: Vec::new(),
            zero_line: true,
        }];
    }
    (0..nr)
        .map(|i| {
            let caption = runs
                .iter()
                .find(|r| i < r.log.robot_names.len())
                .map(|r| robot_name(r.log, i))
                .unwrap_or_else(|| format!("robot {}", i + 1));
            let mut lines = Vec::new();
            for (k, r) in runs.iter().enumerate() {
                if i >= robot_count(r.log) {
                    continue;
                }
                let c = run_color(mode, k, palette(i));
                let get =
                    |t: &TickRecord, f: fn(&crate::closed_loop::record::RobotRecord) -> f64| {
                        t.robots.get(i).map(f).unwrap_or(f64::NAN)
                    };
                lines.push(Line {
                    points: series(r.log, |t| get(t, |x| x.force_cmd_n)),
                    color: c.mix(0.55),
                    width: 3,
                    dash: Dash::Solid,
                });
                lines.push(Line {
                    points: series(r.log, |t| get(t, |x| x.force_meas_n)),
                    color: darker(c),
                    width: 1,
                    // Solid: dashes along a noisy series give thousands of SVG elements.
                    dash: Dash::Solid,
                });
            }
            Panel {
                caption,
                y_label: "force (N)".to_string(),
                lines,
                zero_line: true,
            }
        })
        .collect()
}

/// One panel per robot: the sum of its feet's vertical ground forces and the horizontal
/// component along its push (`full` fidelity).
fn ground_force_panels(runs: &[Run], mode: Mode) -> Vec<Panel> {
    let nr = runs.iter().map(|r| robot_count(r.log)).max().unwrap_or(0);
    (0..nr)
        .map(|i| {
            let caption = runs
                .iter()
                .find(|r| i < r.log.robot_names.len())
                .map(|r| robot_name(r.log, i))
                .unwrap_or_else(|| format!("robot {}", i + 1));
            let mut lines = Vec::new();
            for (k, r) in runs.iter().enumerate() {
                if i >= robot_count(r.log) || r.log.summary.fidelity != "full" {
                    continue;
                }
                let c = run_color(mode, k, palette(i));
                lines.push(Line {
                    points: series(r.log, |t| t.robots.get(i).map_or(f64::NAN, |x| x.grf_n[2])),
                    color: c.mix(0.55),
                    width: 2,
                    dash: Dash::Solid,
                });
                lines.push(Line {
                    points: series(r.log, |t| {
                        t.robots
                            .get(i)
                            .map_or(f64::NAN, |x| x.grf_n[0].hypot(x.grf_n[1]))
                    }),
                    color: darker(c),
                    width: 1,
                    dash: Dash::Solid,
                });
            }
            Panel {
                caption,
                y_label: "force (N)".to_string(),
                lines,
                zero_line: true,
            }
        })
        .collect()
}

/// A darker shade of `c` (the measured force beside the commanded one).
fn darker(c: RGBAColor) -> RGBAColor {
    let m = |v: u8| (v as u16 * 2 / 3) as u8;
    RGBAColor(m(c.0), m(c.1), m(c.2), c.3)
}

fn run_entries(runs: &[Run]) -> Vec<LegendEntry> {
    runs.iter()
        .enumerate()
        .map(|(k, r)| LegendEntry::new(r.label.clone(), palette(k), Glyph::Line(Dash::Solid, 3)))
        .collect()
}

fn force_legend(runs: &[Run], mode: Mode) -> Vec<LegendEntry> {
    broad_thin_legend(
        runs,
        mode,
        "commanded (broad, light)",
        3,
        "measured at the object (thin)",
    )
}

fn ground_force_legend(runs: &[Run], mode: Mode) -> Vec<LegendEntry> {
    broad_thin_legend(
        runs,
        mode,
        "vertical, all feet (broad, light)",
        2,
        "horizontal, all feet (thin)",
    )
}

/// The legend of a panel with one broad light line and one thin dark line per entry (and the
/// runs' colours first when comparing).
fn broad_thin_legend(
    runs: &[Run],
    mode: Mode,
    broad: &str,
    broad_width: u32,
    thin: &str,
) -> Vec<LegendEntry> {
    let mut e = Vec::new();
    if mode == Mode::Compare {
        e = run_entries(runs);
    }
    e.push(LegendEntry::new(
        broad,
        LEGEND_GREY.mix(0.55),
        Glyph::Line(Dash::Solid, broad_width),
    ));
    e.push(LegendEntry::new(thin, BLACK_, Glyph::Line(Dash::Solid, 1)));
    e
}

fn clearance_panels(runs: &[Run], mode: Mode) -> Vec<Panel> {
    let nr = runs.iter().map(|r| robot_count(r.log)).max().unwrap_or(0);
    let mut panels = Vec::with_capacity(nr + 1);
    let mut lines = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let c = run_color(mode, k, BLACK_);
        lines.push(Line {
            points: series(r.log, |t| t.clearance_object_m),
            color: c,
            width: 2,
            dash: Dash::Solid,
        });
        lines.push(Line {
            points: series(r.log, |t| t.barrier_object_m),
            color: c,
            width: 1,
            dash: Dash::Dashed,
        });
    }
    panels.push(Panel {
        caption: "object".to_string(),
        y_label: "distance (m)".to_string(),
        lines,
        zero_line: true,
    });
    for i in 0..nr {
        let caption = runs
            .iter()
            .find(|r| i < r.log.robot_names.len())
            .map(|r| robot_name(r.log, i))
            .unwrap_or_else(|| format!("robot {}", i + 1));
        let mut lines = Vec::new();
        for (k, r) in runs.iter().enumerate() {
            if i >= robot_count(r.log) {
                continue;
            }
            let c = run_color(mode, k, palette(i));
            lines.push(Line {
                points: series(r.log, |t| {
                    t.robots.get(i).map_or(f64::NAN, |x| x.clearance_m)
                }),
                color: c,
                width: 2,
                dash: Dash::Solid,
            });
            lines.push(Line {
                points: series(r.log, |t| {
                    t.barrier_robots_m.get(i).copied().unwrap_or(f64::NAN)
                }),
                color: c,
                width: 1,
                dash: Dash::Dashed,
            });
        }
        panels.push(Panel {
            caption,
            y_label: "distance (m)".to_string(),
            lines,
            zero_line: true,
        });
    }
    panels
}

fn clearance_legend(runs: &[Run], mode: Mode) -> Vec<LegendEntry> {
    let mut e = Vec::new();
    if mode == Mode::Compare {
        e = run_entries(runs);
    }
    e.push(LegendEntry::new(
        "exact clearance (footprint)",
        LEGEND_GREY,
        Glyph::Line(Dash::Solid, 2),
    ));
    e.push(LegendEntry::new(
        "barrier value (CBF, >= 0)",
        LEGEND_GREY,
        Glyph::Line(Dash::Dashed, 1),
    ));
    e.push(LegendEntry::new(
        "zero",
        BLACK_.mix(0.8),
        Glyph::Line(Dash::Solid, 1),
    ));
    e
}

/// `psi_hat` index, label, and line style in comparisons, per panel.
const FRICTION: [(usize, &str, Dash); 3] = [
    (4, "F_x (N)", Dash::Solid),
    (5, "F_y (N)", Dash::Long),
    (6, "M_z (N m)", Dash::Dotted),
];
const INERTIAL: [(usize, &str, Dash); 4] = [
    (0, "m (kg)", Dash::Solid),
    (1, "I_p (kg m²)", Dash::Long),
    (2, "m r_Gx (kg m)", Dash::Dashed),
    (3, "m r_Gy (kg m)", Dash::Dotted),
];

/// Whether every run's two sliding-friction estimates are one magnitude throughout
/// (`planner.isotropic_friction`): the single-run figure then draws and labels one line.
fn friction_tied(runs: &[Run]) -> bool {
    runs.iter()
        .all(|r| r.log.ticks.iter().all(|t| t.psi_hat[4] == t.psi_hat[5]))
}

fn adaptation_panels(runs: &[Run], mode: Mode) -> Vec<Panel> {
    let skip_fy = mode == Mode::Single && friction_tied(runs);
    let panel = |caption: &str, y_label: &str, entries: &[(usize, &str, Dash)]| {
        let mut lines = Vec::new();
        for (k, r) in runs.iter().enumerate() {
            for (e, &(idx, _, dash)) in entries.iter().enumerate() {
                if skip_fy && idx == 5 {
                    continue;
                }
                let (color, dash) = match mode {
                    Mode::Single => (palette(e).to_rgba(), Dash::Solid),
                    Mode::Compare => (palette(k).to_rgba(), dash),
                };
                lines.push(Line {
                    points: series(r.log, |t| t.psi_hat[idx]),
                    color,
                    width: 2,
                    dash,
                });
            }
        }
        Panel {
            caption: caption.to_string(),
            y_label: y_label.to_string(),
            lines,
            zero_line: true,
        }
    };
    vec![
        panel("friction estimate", "F (N), M_z (N m)", &FRICTION),
        panel(
            "inertial estimate (deviation from nominal)",
            "m (kg), I_p (kg m²), m r_G (kg m)",
            &INERTIAL,
        ),
    ]
}

fn adaptation_legend(runs: &[Run], mode: Mode) -> Vec<LegendEntry> {
    let mut e = Vec::new();
    match mode {
        Mode::Single => {
            e.push(LegendEntry::new(
                "friction (top panel)",
                BLACK_,
                Glyph::Heading,
            ));
            let tied = friction_tied(runs);
            for (k, &(idx, label, _)) in FRICTION.iter().enumerate() {
                let label = match (tied, idx) {
                    (true, 4) => "F_x = F_y (N)",
                    (true, 5) => continue,
                    _ => label,
                };
                e.push(LegendEntry::new(
                    label,
                    palette(k),
                    Glyph::Line(Dash::Solid, 2),
                ));
            }
            e.push(LegendEntry::new(
                "inertial (bottom panel)",
                BLACK_,
                Glyph::Heading,
            ));
            for (k, &(_, label, _)) in INERTIAL.iter().enumerate() {
                e.push(LegendEntry::new(
                    label,
                    palette(k),
                    Glyph::Line(Dash::Solid, 2),
                ));
            }
        }
        Mode::Compare => {
            e = run_entries(runs);
            for &(_, label, dash) in FRICTION.iter().chain(INERTIAL.iter()) {
                e.push(LegendEntry::new(label, LEGEND_GREY, Glyph::Line(dash, 2)));
            }
        }
    }
    e
}
