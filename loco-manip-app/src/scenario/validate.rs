//! The raw file schema (serde) and its validation into the public, resolved types.

use std::path::Path;

use serde::Deserialize;

use super::settings::{PlannerConfig, PlannerSection};
use super::{
    robot_footprint, Fidelity, ObjectSpec, ObstacleMotion, ObstacleSpec, Pressure, PushFile,
    PushSpec, RobotSpec, Scenario, SimSettings,
};
use crate::planner::config::ConstraintFamily;
use crate::robots::{Face, RobotKind};
use crate::sim::geometry::{rect_circle_signed_distance, rect_rect_signed_distance};

/// Slack on geometric comparisons (m), so `offset + d = h` written in decimals passes.
const GEOM_TOL: f64 = 1e-9;

/// A validation failure before the file and line are attached.
#[derive(Debug)]
pub(crate) struct Issue {
    pub key: String,
    pub reason: String,
}

fn issue(key: impl Into<String>, reason: impl Into<String>) -> Issue {
    Issue {
        key: key.into(),
        reason: reason.into(),
    }
}

type Check = Result<(), Issue>;

fn positive(key: &str, v: f64) -> Check {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(issue(key, format!("must be a finite number > 0, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Check {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(issue(key, format!("must be a finite number >= 0, got {v}")))
    }
}

/// Longest simulated time a file may ask for (s): a day. Longer runs are a typo, and their
/// logs would not fit in memory.
pub(crate) const MAX_DURATION_S: f64 = 86_400.0;

fn at_most(key: &str, v: f64, max: f64) -> Check {
    if v <= max {
        Ok(())
    } else {
        Err(issue(
            key,
            format!("must be at most {}, got {}", num(max), num(v)),
        ))
    }
}

fn finite(key: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        Err(issue(key, format!("must be a finite number, got {v}")))
    }
}

/// `lo <= v <= hi`, with the reason the range exists.
fn within(key: &str, v: f64, lo: f64, hi: f64, why: &str) -> Check {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        let range = if hi == f64::INFINITY {
            format!("at least {}", num(lo))
        } else {
            format!("between {} and {}", num(lo), num(hi))
        };
        Err(issue(
            key,
            format!("must be {range} ({why}), got {}", num(v)),
        ))
    }
}

/// A number as a message shows it: plain when moderate, with an exponent when huge or tiny
/// (not 300 digits).
fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The physical ranges the simulator and the planner are built and tested for (the user
/// guide lists them): outside them a value is a typo or a unit slip, and the run would blow
/// up (a 1 g box pushed with 50 N) or lose all precision.
pub(crate) mod limits {
    /// Object mass (kg).
    pub const MASS_KG: (f64, f64) = (0.1, 1e4);
    /// Object box dimensions (m).
    pub const SIZE_M: (f64, f64) = (0.01, 100.0);
    /// Ground and foot friction coefficients.
    pub const FRICTION_MAX: f64 = 10.0;
    /// Positions in the plane, object and obstacles (m).
    pub const POSITION_M: f64 = 1e4;
    /// Yaw angles (rad).
    pub const YAW_RAD: f64 = 1e3;
    /// Smallest yaw inertia as a fraction of the uniform box's.
    pub const INERTIA_FRACTION_MIN: f64 = 1e-3;
    /// Push forces of `loco-manip push` (N).
    pub const FORCE_N: f64 = 1e5;
    /// Obstacle speeds: waypoint speeds and a sinusoid's peak speed (m/s).
    pub const OBSTACLE_SPEED_MPS: f64 = 100.0;
    /// Smallest physics step (s).
    pub const PHYSICS_DT_MIN_S: f64 = 1e-5;
    /// Planner numbers (gains, weights, tolerances, speeds): `[GAIN_MIN, GAIN_MAX]` when
    /// positive, `[0, GAIN_MAX]` when they may be zero.
    pub const GAIN_MIN: f64 = 1e-9;
    /// See [`GAIN_MIN`].
    pub const GAIN_MAX: f64 = 1e9;
}

/// A planner number that must be positive, within [`limits::GAIN_MIN`]..[`limits::GAIN_MAX`].
fn gain(key: &str, v: f64) -> Check {
    positive(key, v)?;
    within(
        key,
        v,
        limits::GAIN_MIN,
        limits::GAIN_MAX,
        "the planner's numbers are meant in SI units",
    )
}

/// A planner number that may be zero, at most [`limits::GAIN_MAX`].
fn gain0(key: &str, v: f64) -> Check {
    non_negative(key, v)?;
    at_most(key, v, limits::GAIN_MAX)
}

fn position(key: &str, v: f64) -> Check {
    finite(key, v)?;
    within(
        key,
        v,
        -limits::POSITION_M,
        limits::POSITION_M,
        "positions are in metres",
    )
}

fn pose(key: &str, v: &[f64; 3]) -> Check {
    position(&format!("{key}[0]"), v[0])?;
    position(&format!("{key}[1]"), v[1])?;
    finite(&format!("{key}[2]"), v[2])?;
    within(
        &format!("{key}[2]"),
        v[2],
        -limits::YAW_RAD,
        limits::YAW_RAD,
        "yaw is in radians",
    )
}

fn all<const N: usize>(key: &str, v: &[f64; N], f: fn(&str, f64) -> Check) -> Check {
    for (k, x) in v.iter().enumerate() {
        f(&format!("{key}[{k}]"), *x)?;
    }
    Ok(())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    name: String,
    duration_s: f64,
    fidelity: Option<Fidelity>,
    seed: Option<u64>,
    goal_tolerance_m: Option<f64>,
    goal_tolerance_rad: Option<f64>,
    object: RawObject,
    #[serde(default)]
    planner: PlannerSection,
    #[serde(default)]
    robots: Vec<RawRobot>,
    #[serde(default)]
    obstacles: Vec<ObstacleSpec>,
    #[serde(default)]
    sim: SimSettings,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObject {
    #[serde(deserialize_with = "crate::scenario::exact::array")]
    size_m: [f64; 3],
    mass_kg: f64,
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    com_offset_m: Option<[f64; 2]>,
    inertia_kgm2: Option<f64>,
    ground_friction: f64,
    #[serde(deserialize_with = "crate::scenario::exact::array")]
    start: [f64; 3],
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    goal: Option<[f64; 3]>,
    pressure: Option<Pressure>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRobot {
    model: RobotKind,
    face: Face,
    offset_m: Option<f64>,
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    d_range_m: Option<[f64; 2]>,
    foot_friction: Option<f64>,
    gait: Option<crate::controller::gait::GaitKind>,
    mpc_rate_hz: Option<f64>,
    push_feedback_time_s: Option<f64>,
    qp_tolerance: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPushFile {
    name: String,
    duration_s: f64,
    object: RawObject,
    #[serde(default)]
    pushes: Vec<PushSpec>,
    #[serde(default)]
    sim: SimSettings,
}

/// Default time constant of a robot's push feedback (s; 0 is off), `robots.push_feedback_time_s`.
pub const DEFAULT_PUSH_FEEDBACK_TIME_S: f64 = 0.0;

/// Default re-solve rate of a robot's MPC (Hz), `robots.mpc_rate_hz`.
pub const DEFAULT_ROBOT_MPC_RATE_HZ: f64 = 100.0;

/// Default foot friction when a robot's `foot_friction` is left out.
const DEFAULT_FOOT_FRICTION: f64 = 0.8;

fn name(v: &str) -> Check {
    let bad = |r: &str| Err(issue("name", r.to_string()));
    if v.is_empty() {
        return bad("must not be empty");
    }
    if v.len() > 128 {
        return bad("must be at most 128 characters");
    }
    if v.starts_with('.') {
        return bad("must not start with `.` (it names the output folder)");
    }
    if let Some(c) = v
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
    {
        return Err(issue(
            "name",
            format!(
                "{c:?} is not allowed: the name names the output folder; use ASCII letters and digits, `-`, `_`, `.`"
            ),
        ));
    }
    Ok(())
}

fn object(raw: &RawObject, require_goal: bool) -> Result<ObjectSpec, Issue> {
    all("object.size_m", &raw.size_m, positive)?;
    for (k, &v) in raw.size_m.iter().enumerate() {
        let (lo, hi) = limits::SIZE_M;
        within(
            &format!("object.size_m[{k}]"),
            v,
            lo,
            hi,
            "sizes are in metres",
        )?;
    }
    positive("object.mass_kg", raw.mass_kg)?;
    within(
        "object.mass_kg",
        raw.mass_kg,
        limits::MASS_KG.0,
        limits::MASS_KG.1,
        "the range of objects quadrupeds can push",
    )?;
    let com = raw.com_offset_m.unwrap_or([0.0, 0.0]);
    all("object.com_offset_m", &com, finite)?;
    let (hl, hw) = (0.5 * raw.size_m[0], 0.5 * raw.size_m[1]);
    if com[0].abs() > hl + GEOM_TOL || com[1].abs() > hw + GEOM_TOL {
        return Err(issue(
            "object.com_offset_m",
            format!("the COM {com:?} lies outside the footprint (|x| <= {hl}, |y| <= {hw})"),
        ));
    }
    let inertia = match raw.inertia_kgm2 {
        Some(i) => {
            positive("object.inertia_kgm2", i)?;
            let uniform =
                ObjectSpec::uniform_box_inertia(raw.mass_kg, raw.size_m[0], raw.size_m[1]);
            let least = limits::INERTIA_FRACTION_MIN * uniform;
            if i < least {
                return Err(issue(
                    "object.inertia_kgm2",
                    format!(
                        "{} is below {}, a thousandth of the uniform box's {}: a unit slip, and the simulator's mass matrix would be singular",
                        num(i),
                        num(least),
                        num(uniform)
                    ),
                ));
            }
            let dmax = (hl + com[0].abs()).hypot(hw + com[1].abs());
            let bound = raw.mass_kg * dmax * dmax;
            if i > bound * (1.0 + 1e-9) {
                return Err(issue(
                    "object.inertia_kgm2",
                    format!(
                        "{} exceeds m d_max^2 = {bound:.4} (d_max the farthest footprint corner from the COM): no mass distribution inside the footprint has that inertia",
                        num(i)
                    ),
                ));
            }
            i
        }
        None => ObjectSpec::uniform_box_inertia(raw.mass_kg, raw.size_m[0], raw.size_m[1]),
    };
    non_negative("object.ground_friction", raw.ground_friction)?;
    at_most(
        "object.ground_friction",
        raw.ground_friction,
        limits::FRICTION_MAX,
    )?;
    all("object.start", &raw.start, finite)?;
    pose("object.start", &raw.start)?;
    let goal = match raw.goal {
        Some(g) => {
            all("object.goal", &g, finite)?;
            pose("object.goal", &g)?;
            g
        }
        None if require_goal => return Err(issue("object.goal", "missing required key")),
        None => raw.start,
    };
    Ok(ObjectSpec {
        size_m: raw.size_m,
        mass_kg: raw.mass_kg,
        com_offset_m: com,
        inertia_kgm2: inertia,
        ground_friction: raw.ground_friction,
        start: raw.start,
        goal,
        pressure: raw.pressure.unwrap_or_default(),
    })
}

fn sim(s: &SimSettings) -> Check {
    positive("sim.physics_dt_s", s.physics_dt_s)?;
    if s.physics_dt_s < limits::PHYSICS_DT_MIN_S {
        return Err(issue(
            "sim.physics_dt_s",
            format!(
                "{} s is finer than {} s: the run would take {} steps a simulated second",
                num(s.physics_dt_s),
                num(limits::PHYSICS_DT_MIN_S),
                num((1.0 / s.physics_dt_s).round())
            ),
        ));
    }
    if s.physics_dt_s > 0.01 {
        return Err(issue(
            "sim.physics_dt_s",
            format!(
                "{} s is too coarse for the contact dynamics: at most 0.01",
                s.physics_dt_s
            ),
        ));
    }
    if s.friction_grid == 0 || s.friction_grid > 200 {
        return Err(issue(
            "sim.friction_grid",
            format!("must be between 1 and 200, got {}", s.friction_grid),
        ));
    }
    non_negative("sim.position_noise_std_m", s.position_noise_std_m)?;
    at_most("sim.position_noise_std_m", s.position_noise_std_m, 1.0)?;
    non_negative("sim.yaw_noise_std_rad", s.yaw_noise_std_rad)?;
    at_most("sim.yaw_noise_std_rad", s.yaw_noise_std_rad, 1.0)?;
    non_negative("sim.velocity_noise_std_mps", s.velocity_noise_std_mps)?;
    at_most("sim.velocity_noise_std_mps", s.velocity_noise_std_mps, 10.0)?;
    non_negative("sim.omega_noise_std_radps", s.omega_noise_std_radps)?;
    at_most("sim.omega_noise_std_radps", s.omega_noise_std_radps, 10.0)?;
    Ok(())
}

fn planner(s: &PlannerConfig, obj: &ObjectSpec) -> Check {
    positive("planner.nominal_mass_kg", s.nominal_mass_kg)?;
    within(
        "planner.nominal_mass_kg",
        s.nominal_mass_kg,
        limits::MASS_KG.0,
        limits::MASS_KG.1,
        "the range of object masses",
    )?;
    positive("planner.nominal_inertia_kgm2", s.nominal_inertia_kgm2)?;
    within(
        "planner.nominal_inertia_kgm2",
        s.nominal_inertia_kgm2,
        1e-6,
        1e9,
        "yaw inertias in kg m^2",
    )?;
    all(
        "planner.nominal_com_offset_m",
        &s.nominal_com_offset_m,
        finite,
    )?;
    let (hl, hw) = (0.5 * obj.length(), 0.5 * obj.width());
    let c = s.nominal_com_offset_m;
    if c[0].abs() > hl + GEOM_TOL || c[1].abs() > hw + GEOM_TOL {
        return Err(issue(
            "planner.nominal_com_offset_m",
            format!("the COM {c:?} lies outside the footprint (|x| <= {hl}, |y| <= {hw})"),
        ));
    }
    // I_p is about p: the inertia about the COM, I_p - m |c|^2, must stay positive (the model's
    // mass matrix is singular at zero and indefinite below), with the object's margin.
    let about_com = s.nominal_inertia_kgm2 - s.nominal_mass_kg * (c[0] * c[0] + c[1] * c[1]);
    let least = limits::INERTIA_FRACTION_MIN
        * ObjectSpec::uniform_box_inertia(s.nominal_mass_kg, obj.length(), obj.width());
    if about_com < least {
        return Err(issue(
            "planner.nominal_inertia_kgm2",
            format!(
                "{} about p leaves {} about the COM (minus m |c|^2 = {} for nominal_mass_kg = {} and nominal_com_offset_m = {c:?}); it must be at least {}, a thousandth of the uniform box's, or the model's mass matrix is singular",
                num(s.nominal_inertia_kgm2),
                num(about_com),
                num(s.nominal_mass_kg * (c[0] * c[0] + c[1] * c[1])),
                num(s.nominal_mass_kg),
                num(least)
            ),
        ));
    }
    gain0("planner.safety_margin_m", s.safety_margin_m)?;
    gain("planner.horizon_s", s.horizon_s)?;
    gain("planner.dt_s", s.dt_s)?;
    let n = s.horizon_s / s.dt_s;
    if n < 1.0 - 1e-9 {
        return Err(issue(
            "planner.dt_s",
            format!("{} s is longer than horizon_s = {} s", s.dt_s, s.horizon_s),
        ));
    }
    if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
        return Err(issue(
            "planner.dt_s",
            format!(
                "does not divide horizon_s = {} s into an integer number of nodes ({} / {} = {n:.4})",
                s.horizon_s, s.horizon_s, s.dt_s
            ),
        ));
    }
    if n.round() > 10_000.0 {
        return Err(issue(
            "planner.dt_s",
            format!("{} nodes over the horizon: at most 10000", n.round()),
        ));
    }
    gain("planner.rate_hz", s.rate_hz)?;
    if s.rate_hz > 10_000.0 {
        return Err(issue(
            "planner.rate_hz",
            format!("{} Hz: at most 10000", s.rate_hz),
        ));
    }
    if let Some((i, f)) = s
        .hard
        .iter()
        .enumerate()
        .find(|(i, f)| s.hard[..*i].contains(f))
    {
        return Err(issue(
            format!("planner.hard[{i}]"),
            format!("\"{}\" is listed twice", f.key()),
        ));
    }
    if s.sqp_iterations_per_tick == 0 || s.sqp_iterations_per_tick > 1000 {
        return Err(issue(
            "planner.sqp_iterations_per_tick",
            format!(
                "must be between 1 and 1000, got {}",
                s.sqp_iterations_per_tick
            ),
        ));
    }
    gain("planner.v_avg", s.v_avg)?;
    gain("planner.omega_avg", s.omega_avg)?;
    all("planner.gamma_i", &s.gamma_i, gain0)?;
    all("planner.gamma_f", &s.gamma_f, gain0)?;
    gain0("planner.sigma", s.sigma)?;
    gain("planner.lambda", s.lambda)?;
    all("planner.q", &s.q, gain0)?;
    all("planner.qf", &s.qf, gain0)?;
    gain0("planner.qd", s.qd)?;
    gain("planner.r", s.r)?;
    if let Some(rf) = s.r_force {
        gain("planner.r_force", rf)?;
    }
    gain("planner.f_max_n", s.f_max_n)?;
    gain("planner.v_max", s.v_max)?;
    gain("planner.cbf_alpha", s.cbf_alpha)?;
    gain("planner.cbf_beta", s.cbf_beta)?;
    gain("planner.cbf_rho", s.cbf_rho)?;
    gain("planner.cbf_eps", s.cbf_eps)?;
    gain("planner.clf_rho", s.clf_rho)?;
    gain("planner.clf_eps", s.clf_eps)?;
    gain("planner.bound_rho", s.bound_rho)?;
    gain("planner.bound_eps", s.bound_eps)?;
    gain0("planner.k_d", s.k_d)?;
    gain0("planner.cbf_tightening_m", s.cbf_tightening_m)?;
    gain0("planner.approach_speed", s.approach_speed)?;
    gain0("planner.approach_deceleration", s.approach_deceleration)?;
    gain0("planner.clf_yield", s.clf_yield)?;
    at_most("planner.clf_yield", s.clf_yield, 1.0)?;
    gain("planner.clf_yield_distance_m", s.clf_yield_distance_m)?;
    gain0("planner.route_clearance_m", s.route_clearance_m)?;
    gain0("planner.robot_spacing_margin_m", s.robot_spacing_margin_m)?;
    gain0(
        "planner.contact_from_robots_gap_m",
        s.contact_from_robots_gap_m,
    )?;
    all(
        "planner.friction_damping_scale",
        &s.friction_damping_scale,
        gain,
    )?;
    gain0("planner.goal_hold_fraction", s.goal_hold_fraction)?;
    gain0("planner.goal_hold_clf_weight", s.goal_hold_clf_weight)?;
    at_most("planner.goal_hold_clf_weight", s.goal_hold_clf_weight, 1.0)?;
    gain0("planner.robot_cbf_saturation", s.robot_cbf_saturation)?;
    let radius = s.robot_cbf_saturation_radius_m;
    if radius.is_nan() || radius <= 0.0 {
        return Err(issue(
            "planner.robot_cbf_saturation_radius_m",
            format!("must be > 0 (a radius larger than the course: everywhere), got {radius}"),
        ));
    }
    at_most("planner.goal_hold_fraction", s.goal_hold_fraction, 1.0)?;
    let lag = s.contact_lag_s;
    // RK4 on `v' = (u - v) / tau` is stable for `dt / tau` below 2.785; 2.5 keeps a margin.
    let least_lag = s.dt_s / 2.5;
    if lag.is_nan() || lag < 0.0 || (lag > 0.0 && lag < least_lag) || lag > 5.0 {
        return Err(issue(
            "planner.contact_lag_s",
            format!(
                "must be 0 (no lag) or between dt_s / 2.5 = {} s and 5 s (RK4 on the lag is \
                 unstable below dt_s / 2.78, with dt_s = {} s), got {}",
                num(least_lag),
                num(s.dt_s),
                num(lag)
            ),
        ));
    }
    if lag > 0.0 && s.is_hard(ConstraintFamily::RobotCbf) {
        return Err(issue(
            "planner.contact_lag_s",
            "cannot be combined with a hard robot CBF (planner.hard): with the lag the robot \
             barriers' rows read the state alone, so a tick starting inside a barrier would \
             have no feasible QP",
        ));
    }
    Ok(())
}

fn robot(i: usize, raw: &RawRobot, obj: &ObjectSpec) -> Result<RobotSpec, Issue> {
    let key = |k: &str| format!("robots[{i}].{k}");
    let h = raw.face.half_extent(obj.length(), obj.width());
    let offset = raw.offset_m.unwrap_or(0.0);
    finite(&key("offset_m"), offset)?;
    if offset.abs() > h + GEOM_TOL {
        return Err(issue(
            key("offset_m"),
            format!(
                "{offset} m lies outside face {} (|offset| <= {h} m, half its extent)",
                raw.face.name()
            ),
        ));
    }
    let d = raw.d_range_m.unwrap_or([-h - offset, h - offset]);
    all(&key("d_range_m"), &d, finite)?;
    if d[0] >= d[1] {
        return Err(issue(
            key("d_range_m"),
            format!(
                "[{}, {}]: the lower end must be below the upper",
                d[0], d[1]
            ),
        ));
    }
    if offset + d[0] < -h - GEOM_TOL || offset + d[1] > h + GEOM_TOL {
        return Err(issue(
            key("d_range_m"),
            format!(
                "[{}, {}] from offset {offset} reaches [{}, {}] along face {}, outside the face [-{h}, {h}]",
                d[0],
                d[1],
                offset + d[0],
                offset + d[1],
                raw.face.name()
            ),
        ));
    }
    if d[0] > GEOM_TOL || d[1] < -GEOM_TOL {
        return Err(issue(
            key("d_range_m"),
            format!(
                "[{}, {}] must contain 0: the robot starts at its contact origin (move offset_m instead)",
                d[0], d[1]
            ),
        ));
    }
    let mu = raw.foot_friction.unwrap_or(DEFAULT_FOOT_FRICTION);
    non_negative(&key("foot_friction"), mu)?;
    at_most(&key("foot_friction"), mu, limits::FRICTION_MAX)?;
    let rate = raw.mpc_rate_hz.unwrap_or(DEFAULT_ROBOT_MPC_RATE_HZ);
    positive(&key("mpc_rate_hz"), rate)?;
    within(
        &key("mpc_rate_hz"),
        rate,
        1.0,
        f64::INFINITY,
        "a robot re-plans its forces at least once a second",
    )?;
    if rate > 1000.0 {
        return Err(issue(
            key("mpc_rate_hz"),
            format!("{rate} Hz is faster than the physics (at most 1000)"),
        ));
    }
    let feedback = raw
        .push_feedback_time_s
        .unwrap_or(DEFAULT_PUSH_FEEDBACK_TIME_S);
    non_negative(&key("push_feedback_time_s"), feedback)?;
    at_most(&key("push_feedback_time_s"), feedback, 10.0)?;
    let qp_tolerance = raw
        .qp_tolerance
        .unwrap_or(crate::controller::DEFAULT_QP_TOLERANCE);
    positive(&key("qp_tolerance"), qp_tolerance)?;
    within(
        &key("qp_tolerance"),
        qp_tolerance,
        1e-12,
        f64::INFINITY,
        "below it the solver cannot converge in double precision",
    )?;
    if qp_tolerance > 0.1 {
        return Err(issue(
            key("qp_tolerance"),
            format!("{qp_tolerance} is too loose for a relative tolerance (at most 0.1)"),
        ));
    }
    Ok(RobotSpec {
        model: raw.model,
        face: raw.face,
        offset_m: offset,
        d_range_m: d,
        foot_friction: mu,
        gait: raw.gait.unwrap_or(crate::controller::gait::GaitKind::Walk),
        mpc_rate_hz: rate,
        push_feedback_time_s: feedback,
        qp_tolerance,
    })
}

fn obstacle(j: usize, o: &ObstacleSpec) -> Check {
    let key = |k: &str| format!("obstacles[{j}].{k}");
    all(&key("position"), &o.position, finite)?;
    all(&key("position"), &o.position, position)?;
    positive(&key("radius_m"), o.radius_m)?;
    at_most(&key("radius_m"), o.radius_m, 100.0)?;
    match &o.motion {
        ObstacleMotion::Static => {}
        ObstacleMotion::Sinusoid {
            amplitude_m,
            period_s,
        } => {
            all(&key("motion.sinusoid.amplitude_m"), amplitude_m, finite)?;
            all(&key("motion.sinusoid.amplitude_m"), amplitude_m, position)?;
            positive(&key("motion.sinusoid.period_s"), *period_s)?;
            // The obstacle's peak speed, 2 pi |a| / T.
            let peak = std::f64::consts::TAU * amplitude_m[0].hypot(amplitude_m[1]) / period_s;
            if peak > limits::OBSTACLE_SPEED_MPS {
                return Err(issue(
                    key("motion.sinusoid.period_s"),
                    format!(
                        "moves the obstacle at up to {} m/s (2 pi |amplitude| / period): at most {}",
                        num(peak),
                        limits::OBSTACLE_SPEED_MPS
                    ),
                ));
            }
        }
        ObstacleMotion::Waypoints {
            points, speed_mps, ..
        } => {
            if points.is_empty() {
                return Err(issue(
                    key("motion.waypoints.points"),
                    "needs at least one point",
                ));
            }
            for (k, p) in points.iter().enumerate() {
                all(&key(&format!("motion.waypoints.points[{k}]")), p, finite)?;
                all(&key(&format!("motion.waypoints.points[{k}]")), p, position)?;
            }
            positive(&key("motion.waypoints.speed_mps"), *speed_mps)?;
            at_most(
                &key("motion.waypoints.speed_mps"),
                *speed_mps,
                limits::OBSTACLE_SPEED_MPS,
            )?;
        }
    }
    Ok(())
}

pub(crate) fn scenario(raw: RawScenario, file: &Path) -> Result<Scenario, Issue> {
    name(&raw.name)?;
    positive("duration_s", raw.duration_s)?;
    at_most("duration_s", raw.duration_s, MAX_DURATION_S)?;
    let tol_m = raw.goal_tolerance_m.unwrap_or(0.1);
    positive("goal_tolerance_m", tol_m)?;
    let tol_rad = raw.goal_tolerance_rad.unwrap_or(0.1);
    positive("goal_tolerance_rad", tol_rad)?;
    let obj = object(&raw.object, true)?;
    let settings = raw.planner.resolve();
    planner(&settings, &obj)?;
    if raw.robots.is_empty() {
        return Err(issue(
            "robots",
            "at least one robot ([[robots]] table) is required",
        ));
    }
    let robots = raw
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| robot(i, r, &obj))
        .collect::<Result<Vec<_>, _>>()?;
    // Robots standing in each other at the start (on the same face or round a corner).
    for k in 1..robots.len() {
        let rk = robot_footprint(&robots[k], obj.length(), obj.width(), obj.start, 0.0);
        for (i, ri) in robots[..k].iter().enumerate() {
            let rect = robot_footprint(ri, obj.length(), obj.width(), obj.start, 0.0);
            let sd = rect_rect_signed_distance(&rect, &rk);
            if sd < -GEOM_TOL {
                return Err(issue(
                    format!("robots[{k}].offset_m"),
                    format!(
                        "the footprints of robots[{i}] ({:?} on face {}) and robots[{k}] ({:?} on face {}) overlap at the start (signed distance {sd:.3} m)",
                        ri.model,
                        ri.face.name(),
                        robots[k].model,
                        robots[k].face.name()
                    ),
                ));
            }
        }
    }
    let obj_rect = obj.footprint_at(obj.start);
    for (j, o) in raw.obstacles.iter().enumerate() {
        obstacle(j, o)?;
        let sd = rect_circle_signed_distance(&obj_rect, o.position, o.radius_m);
        if sd < 0.0 {
            return Err(issue(
                format!("obstacles[{j}].position"),
                format!(
                    "the obstacle overlaps the object's footprint at the start (signed distance {sd:.3} m)"
                ),
            ));
        }
        for (i, r) in robots.iter().enumerate() {
            let rect = robot_footprint(r, obj.length(), obj.width(), obj.start, 0.0);
            let sd = rect_circle_signed_distance(&rect, o.position, o.radius_m);
            if sd < 0.0 {
                return Err(issue(
                    format!("obstacles[{j}].position"),
                    format!(
                        "the obstacle overlaps the footprint of robots[{i}] ({:?} on face {}) at the start (signed distance {sd:.3} m)",
                        r.model,
                        r.face.name()
                    ),
                ));
            }
        }
    }
    sim(&raw.sim)?;
    // The planner ticks every whole number of physics steps nearest to 1 / rate_hz
    // (`closed_loop::run`): that period must not outlast a plan.
    let dt = raw.sim.physics_dt_s;
    let period = ((1.0 / settings.rate_hz / dt).round()).max(1.0) * dt;
    if period > settings.horizon_s * (1.0 + 1e-9) {
        return Err(issue(
            "planner.rate_hz",
            format!(
                "{} Hz ticks every {} s ({} physics steps of {} s), longer than horizon_s = {} s: each plan would run out before the next tick",
                num(settings.rate_hz),
                num(period),
                num((period / dt).round()),
                num(dt),
                num(settings.horizon_s)
            ),
        ));
    }
    if raw.duration_s < raw.sim.physics_dt_s * (1.0 - 1e-9) {
        return Err(issue(
            "duration_s",
            format!(
                "{} s is shorter than one physics step (sim.physics_dt_s = {} s): nothing would be simulated",
                num(raw.duration_s),
                num(raw.sim.physics_dt_s)
            ),
        ));
    }
    Ok(Scenario {
        name: raw.name,
        duration_s: raw.duration_s,
        fidelity: raw.fidelity.unwrap_or_default(),
        seed: raw.seed.unwrap_or(0),
        goal_tolerance_m: tol_m,
        goal_tolerance_rad: tol_rad,
        object: obj,
        planner_section: raw.planner,
        planner: settings,
        robots,
        obstacles: raw.obstacles,
        sim: raw.sim,
        file: file.to_path_buf(),
    })
}

pub(crate) fn push_file(raw: RawPushFile, file: &Path) -> Result<PushFile, Issue> {
    name(&raw.name)?;
    positive("duration_s", raw.duration_s)?;
    at_most("duration_s", raw.duration_s, MAX_DURATION_S)?;
    let obj = object(&raw.object, false)?;
    for (k, p) in raw.pushes.iter().enumerate() {
        let key = |f: &str| format!("pushes[{k}].{f}");
        let h = p.face.half_extent(obj.length(), obj.width());
        finite(&key("offset_m"), p.offset_m)?;
        if p.offset_m.abs() > h + GEOM_TOL {
            return Err(issue(
                key("offset_m"),
                format!(
                    "{} m lies outside face {} (|offset| <= {h} m)",
                    p.offset_m,
                    p.face.name()
                ),
            ));
        }
        non_negative(&key("force_n"), p.force_n)?;
        at_most(&key("force_n"), p.force_n, limits::FORCE_N)?;
        non_negative(&key("start_s"), p.start_s)?;
        finite(&key("end_s"), p.end_s)?;
        if p.end_s <= p.start_s {
            return Err(issue(
                key("end_s"),
                format!("{} must be after start_s = {}", p.end_s, p.start_s),
            ));
        }
        if p.start_s >= raw.duration_s {
            return Err(issue(
                key("start_s"),
                format!(
                    "{} s is not before the end of the run (duration_s = {} s): the push would never act",
                    num(p.start_s),
                    num(raw.duration_s)
                ),
            ));
        }
    }
    sim(&raw.sim)?;
    Ok(PushFile {
        name: raw.name,
        duration_s: raw.duration_s,
        goal_given: raw.object.goal.is_some(),
        object: obj,
        pushes: raw.pushes,
        sim: raw.sim,
        file: file.to_path_buf(),
    })
}
