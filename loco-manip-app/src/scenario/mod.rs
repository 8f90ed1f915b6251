//! Scenario and push files (SCENARIOS.md): schema, defaults and validation.
//!
//! [`load_scenario`] reads a scenario file into a validated [`Scenario`]; any unknown key, wrong
//! type, missing required key, non-finite number or physically impossible value is a
//! [`ScenarioError`] naming the file, the dotted key (`robots[1].d_range_m`, `object.mass_kg`)
//! and the reason, with the line in the file. Nothing here panics on any input.
//! [`Scenario::warnings`] lists set-ups that are valid but cannot work (the `check` command).
//!
//! # Defaults of optional keys
//!
//! Top level: `fidelity = "full"`, `seed = 0`, `goal_tolerance_m = 0.1`,
//! `goal_tolerance_rad = 0.1`. `[object]`: `com_offset_m = [0, 0]`, `inertia_kgm2` = uniform
//! box `m (l^2 + w^2) / 12`, `pressure = "balanced"`. `[[robots]]`: `offset_m = 0`,
//! `d_range_m` = the whole face seen from the origin, `[-h - offset, h - offset]` with `h` half
//! the face's extent, `foot_friction = 0.8`. `[[obstacles]]`: `motion = "static"`.
//! `[planner]`: the preset ([`PlannerConfig`]).
//!
//! # The `[sim]` table (optional, in scenario and push files)
//!
//! ```toml
//! [sim]
//! physics_dt_s = 0.001            # physics step (s), > 0 and <= 0.01
//! friction_grid = 20              # cells along each side of the footprint for the
//!                                 # distributed ground friction (1..=200)
//! position_noise_std_m = 0.0      # std dev of the noise on the estimated x, y (m)
//! yaw_noise_std_rad = 0.0         # ... on the estimated yaw (rad)
//! velocity_noise_std_mps = 0.0    # ... on the estimated vx, vy (m/s)
//! omega_noise_std_radps = 0.0     # ... on the estimated yaw rate (rad/s)
//! ```
//!
//! # Obstacle motion
//!
//! `sinusoid`: `position + amplitude_m * sin(2 pi t / period_s)`. `waypoints`: `points` are
//! world positions (m); the obstacle starts at `position`, walks the polyline
//! `position, points[0], points[1], ...` at `speed_mps`, and then stops at the last point or,
//! with `loop = true` (default false), walks back to `position` and repeats (the same reading
//! as `crate::sim::obstacles`).
//! See [`ObstacleSpec::position_at`].

mod demo;
pub(crate) mod exact;
mod settings;
mod toml_doc;
mod validate;
mod warnings;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::robots::{ContactSite, Face, RobotKind, RobotModel};
use crate::sim::geometry::Rect;

pub use demo::DEMO_SCENARIO;
pub use settings::{ConstraintFamily, PlannerConfig, PlannerSection, Preset};

/// A bad scenario or push file: which file, which key (dotted path) and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {key}: {reason}", file.display())]
pub struct ScenarioError {
    /// The file (or the label given to [`parse_scenario_str`]).
    pub file: PathBuf,
    /// Dotted key path such as `robots[1].d_range_m`; `(file)` or `(toml syntax)` when the
    /// problem is not one key's.
    pub key: String,
    /// What is wrong, with the line in the file where known.
    pub reason: String,
}

/// Which simulator fidelity runs the scenario (SPEC 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fidelity {
    /// The planner's forces act on the object directly at the planned contact points.
    Ideal,
    /// Single-rigid-body robots with their own MPCs push through compliant contacts.
    #[default]
    Full,
}

/// The ground pressure distribution under the object (SPEC 5): the simulator's model.
pub use crate::sim::friction::PressureModel as Pressure;

/// The object: true physical parameters (the simulator's, unknown to the planner), start, goal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectSpec {
    /// Box length (body x), width (body y), height (m).
    pub size_m: [f64; 3],
    /// True mass (kg).
    pub mass_kg: f64,
    /// True COM in the body frame from the footprint centre `p` (m).
    pub com_offset_m: [f64; 2],
    /// True yaw inertia about the COM, `I_G` (kg m^2); uniform box when the file omits it.
    pub inertia_kgm2: f64,
    /// Coulomb friction coefficient between the object and the ground.
    pub ground_friction: f64,
    /// Start pose `[x, y, yaw]` of `p` (m, m, rad).
    pub start: [f64; 3],
    /// Goal pose `[x, y, yaw]`; in a push file without a goal, equal to `start`.
    pub goal: [f64; 3],
    /// Ground pressure distribution.
    pub pressure: Pressure,
}

impl ObjectSpec {
    /// The simulator's object with these true properties.
    pub fn properties(&self) -> crate::sim::ObjectProperties {
        crate::sim::ObjectProperties {
            size_m: self.size_m,
            mass_kg: self.mass_kg,
            inertia_com_kgm2: self.inertia_kgm2,
            com_offset_m: self.com_offset_m,
            friction: self.ground_friction,
            pressure: self.pressure,
        }
    }

    /// Footprint length (body x).
    pub fn length(&self) -> f64 {
        self.size_m[0]
    }

    /// Footprint width (body y).
    pub fn width(&self) -> f64 {
        self.size_m[1]
    }

    /// Radius of the circle about `p` that encloses the footprint.
    pub fn enclosing_radius(&self) -> f64 {
        0.5 * self.size_m[0].hypot(self.size_m[1])
    }

    /// Yaw inertia about `p`: `I_G + m |r_G|^2`.
    pub fn inertia_about_p(&self) -> f64 {
        let [cx, cy] = self.com_offset_m;
        self.inertia_kgm2 + self.mass_kg * (cx * cx + cy * cy)
    }

    /// Uniform-box yaw inertia about the COM, `m (l^2 + w^2) / 12`.
    pub fn uniform_box_inertia(mass_kg: f64, length: f64, width: f64) -> f64 {
        mass_kg * (length * length + width * width) / 12.0
    }

    /// The footprint rectangle at `pose = [x, y, yaw]`.
    pub fn footprint_at(&self, pose: [f64; 3]) -> Rect {
        Rect {
            centre: [pose[0], pose[1]],
            yaw: pose[2],
            half: [0.5 * self.size_m[0], 0.5 * self.size_m[1]],
        }
    }
}

/// One robot on the object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RobotSpec {
    /// Robot model.
    pub model: RobotKind,
    /// Face it stands at; it pushes along the face's inward normal.
    pub face: Face,
    /// Contact origin `r_io` along the face from the face centre, along `t_i` (m).
    pub offset_m: f64,
    /// Allowed `d_i` relative to the origin, `[lo, hi]` with `lo < hi` (m).
    pub d_range_m: [f64; 2],
    /// True friction between this robot's feet and the ground.
    pub foot_friction: f64,
    /// The gait its controller uses at `full` fidelity: `"walk"` by default (a trotting robot
    /// was measured to deliver far less of its commanded push, docs/controller.md), `"trot"`
    /// as the paper's robots do, or `"stand"`.
    pub gait: crate::controller::gait::GaitKind,
    /// How often its MPC is re-solved at `full` fidelity (Hz; 100 by default).
    pub mpc_rate_hz: f64,
    /// Time constant (s) of its integral feedback of the measured push at `full` fidelity
    /// (`ControllerSettings::push_feedback_time_s`; 0, the default, is off).
    pub push_feedback_time_s: f64,
    /// Relative tolerance of its MPC's QP at `full` fidelity (`ControllerSettings::qp_tolerance`,
    /// 1e-4 by default).
    pub qp_tolerance: f64,
}

impl RobotSpec {
    /// The model's physical data.
    pub fn model_data(&self) -> RobotModel {
        RobotModel::of(self.model)
    }

    /// The contact site on an object of footprint `length` x `width`.
    pub fn contact_site(&self, length: f64, width: f64) -> ContactSite {
        let c = self.face.centre(length, width);
        let t = self.face.tangent();
        ContactSite {
            normal: self.face.inward_normal(),
            tangent: t,
            origin: [c[0] + self.offset_m * t[0], c[1] + self.offset_m * t[1]],
            standoff: self.model_data().push_offset_m,
        }
    }
}

pub use crate::sim::obstacles::ObstacleMotion;

/// One cylindrical obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Start position (m).
    #[serde(deserialize_with = "crate::scenario::exact::array")]
    pub position: [f64; 2],
    /// Physical radius of the cylinder (m).
    pub radius_m: f64,
    /// Motion; static when the file omits it.
    #[serde(default = "static_motion")]
    pub motion: ObstacleMotion,
}

fn static_motion() -> ObstacleMotion {
    ObstacleMotion::Static
}

impl ObstacleSpec {
    /// Whether the obstacle never moves.
    pub fn is_static(&self) -> bool {
        match &self.motion {
            ObstacleMotion::Static => true,
            ObstacleMotion::Sinusoid { amplitude_m, .. } => amplitude_m == &[0.0, 0.0],
            ObstacleMotion::Waypoints { points, .. } => points.iter().all(|p| p == &self.position),
        }
    }

    /// The simulator's obstacle.
    pub fn to_obstacle(&self) -> crate::sim::obstacles::Obstacle {
        crate::sim::obstacles::Obstacle {
            start: self.position,
            radius_m: self.radius_m,
            motion: self.motion.clone(),
        }
    }

    /// Position and velocity at time `t` (s).
    pub fn state_at(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        self.to_obstacle().state(t)
    }

    /// Position at time `t` (s).
    pub fn position_at(&self, t: f64) -> [f64; 2] {
        self.state_at(t).0
    }

    /// Velocity at time `t` (s).
    pub fn velocity_at(&self, t: f64) -> [f64; 2] {
        self.state_at(t).1
    }
}

/// Optional simulator settings, the `[sim]` table (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// Physics step (s).
    pub physics_dt_s: f64,
    /// Cells along each side of the footprint for the distributed ground friction.
    pub friction_grid: usize,
    /// Std dev of the noise on the estimated position (m).
    pub position_noise_std_m: f64,
    /// Std dev of the noise on the estimated yaw (rad).
    pub yaw_noise_std_rad: f64,
    /// Std dev of the noise on the estimated linear velocity (m/s).
    pub velocity_noise_std_mps: f64,
    /// Std dev of the noise on the estimated yaw rate (rad/s).
    pub omega_noise_std_radps: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            physics_dt_s: 0.001,
            friction_grid: 20,
            position_noise_std_m: 0.0,
            yaw_noise_std_rad: 0.0,
            velocity_noise_std_mps: 0.0,
            omega_noise_std_radps: 0.0,
        }
    }
}

/// A validated scenario file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Names the output folder (letters, digits, `-`, `_`, `.`).
    pub name: String,
    /// Longest simulated time (s).
    pub duration_s: f64,
    /// Simulator fidelity.
    pub fidelity: Fidelity,
    /// Seed of noise and random choices.
    pub seed: u64,
    /// Position tolerance of the goal (m).
    pub goal_tolerance_m: f64,
    /// Yaw tolerance of the goal (rad).
    pub goal_tolerance_rad: f64,
    /// The object.
    pub object: ObjectSpec,
    /// The `[planner]` table as written (unset keys `None`).
    #[serde(skip)]
    pub planner_section: PlannerSection,
    /// The planner settings resolved from the section and its preset.
    pub planner: PlannerConfig,
    /// The robots, at least one.
    pub robots: Vec<RobotSpec>,
    /// The obstacles, possibly none.
    pub obstacles: Vec<ObstacleSpec>,
    /// Simulator settings.
    pub sim: SimSettings,
    /// The file it came from (or the label given to [`parse_scenario_str`]).
    #[serde(skip)]
    pub file: PathBuf,
}

impl Scenario {
    /// Contact site of every robot, in robot order: origin `face.centre + offset * t_i`,
    /// standoff the model's `push_offset_m`.
    pub fn contact_sites(&self) -> Vec<ContactSite> {
        self.robots
            .iter()
            .map(|r| r.contact_site(self.object.length(), self.object.width()))
            .collect()
    }

    /// Model data of every robot, in robot order.
    pub fn robot_models(&self) -> Vec<RobotModel> {
        self.robots.iter().map(|r| r.model_data()).collect()
    }

    /// Radius of the circle that encloses the object's footprint.
    pub fn object_enclosing_radius(&self) -> f64 {
        self.object.enclosing_radius()
    }

    /// Object barrier radius `R_jm` of obstacle `j`: its radius + the footprint's enclosing
    /// radius + the planner's safety margin. Panics if `j` is out of range.
    pub fn barrier_radius_object(&self, j: usize) -> f64 {
        self.obstacles[j].radius_m + self.object.enclosing_radius() + self.planner.safety_margin_m
    }

    /// Robot barrier radius `R_jr` of obstacle `j` for robot `i`: its radius + the robot
    /// model's footprint radius + the safety margin. Panics if `j` or `i` is out of range.
    pub fn barrier_radius_robot(&self, j: usize, i: usize) -> f64 {
        self.obstacles[j].radius_m
            + self.robots[i].model_data().footprint_radius_m()
            + self.planner.safety_margin_m
    }

    /// The object's footprint at `pose`.
    pub fn object_footprint(&self, pose: [f64; 3]) -> Rect {
        self.object.footprint_at(pose)
    }

    /// Robot `i`'s footprint when the object is at `pose` and its contact at `d`: centred at
    /// `p + R(yaw) (r_i - l_i n_i)`, facing the inward normal, half extents `footprint_m / 2`.
    /// Panics if `i` is out of range.
    pub fn robot_footprint(&self, i: usize, pose: [f64; 3], d: f64) -> Rect {
        robot_footprint(
            &self.robots[i],
            self.object.length(),
            self.object.width(),
            pose,
            d,
        )
    }

    /// Straight-line reference time from start to goal at `v_avg` / `omega_avg` (SPEC 3.6).
    pub fn reference_time_s(&self) -> f64 {
        let s = self.object.start;
        let g = self.object.goal;
        let dist = (g[0] - s[0]).hypot(g[1] - s[1]);
        let dyaw = wrap_angle(g[2] - s[2]).abs();
        (dist / self.planner.v_avg).max(dyaw / self.planner.omega_avg)
    }

    /// Set-ups that are valid but cannot work, or probably do not do what was meant, one
    /// sentence each (printed by `loco-manip check`).
    pub fn warnings(&self) -> Vec<String> {
        warnings::scenario_warnings(self)
    }
}

/// Robot footprint rectangle (see [`Scenario::robot_footprint`]).
pub(crate) fn robot_footprint(
    robot: &RobotSpec,
    length: f64,
    width: f64,
    pose: [f64; 3],
    d: f64,
) -> Rect {
    let site = robot.contact_site(length, width);
    let c = site.robot_centre(d);
    let (s, co) = pose[2].sin_cos();
    let model = robot.model_data();
    Rect {
        centre: [
            pose[0] + co * c[0] - s * c[1],
            pose[1] + s * c[0] + co * c[1],
        ],
        yaw: pose[2] + site.normal[1].atan2(site.normal[0]),
        half: [0.5 * model.footprint_m[0], 0.5 * model.footprint_m[1]],
    }
}

/// Angle wrapped into `(-pi, pi]`.
pub(crate) fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// One open-loop push (the simulator's push: a constant force along a face's inward normal).
pub use crate::sim::push::Push as PushSpec;

/// A validated push file (`loco-manip push`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PushFile {
    /// Names the output folder.
    pub name: String,
    /// Simulated time (s).
    pub duration_s: f64,
    /// The object (its `goal` equals `start` when the file gives none).
    pub object: ObjectSpec,
    /// Whether the file gave a goal.
    pub goal_given: bool,
    /// The pushes, possibly none.
    pub pushes: Vec<PushSpec>,
    /// Simulator settings.
    pub sim: SimSettings,
    /// The file it came from.
    #[serde(skip)]
    pub file: PathBuf,
}

/// Largest scenario or push file read (bytes): the shipped ones are a few kilobytes, and a
/// device such as `/dev/zero` would otherwise be read until memory runs out.
pub const MAX_FILE_BYTES: u64 = 4 << 20;

fn read_file(path: &Path) -> Result<String, ScenarioError> {
    use std::io::Read;
    let fail = |reason: String| ScenarioError {
        file: path.to_path_buf(),
        key: "(file)".to_string(),
        reason,
    };
    let file = std::fs::File::open(path).map_err(|e| fail(format!("cannot read: {e}")))?;
    let mut bytes = Vec::new();
    file.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| fail(format!("cannot read: {e}")))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(fail(format!(
            "larger than {} MiB: not a scenario file",
            MAX_FILE_BYTES >> 20
        )));
    }
    String::from_utf8(bytes).map_err(|e| fail(format!("not UTF-8 text: {e}")))
}

/// Read and validate a scenario file.
pub fn load_scenario(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
    load_scenario_with_overrides(path, &[])
}

/// Read a scenario file, set each `(dotted.key, value)` override in the parsed document
/// (`object.mass_kg`, `robots.0.offset_m` or `robots[0].offset_m`; the value is read as a TOML
/// value, or as a string if it is not one), then validate it.
pub fn load_scenario_with_overrides(
    path: impl AsRef<Path>,
    overrides: &[(String, String)],
) -> Result<Scenario, ScenarioError> {
    let path = path.as_ref();
    let text = read_file(path)?;
    parse_scenario_str_with_overrides(&text, path, overrides)
}

/// Validate a scenario given as text; `file_label` names it in errors.
pub fn parse_scenario_str(
    text: &str,
    file_label: impl AsRef<Path>,
) -> Result<Scenario, ScenarioError> {
    parse_scenario_str_with_overrides(text, file_label, &[])
}

/// [`parse_scenario_str`] with overrides as in [`load_scenario_with_overrides`].
pub fn parse_scenario_str_with_overrides(
    text: &str,
    file_label: impl AsRef<Path>,
    overrides: &[(String, String)],
) -> Result<Scenario, ScenarioError> {
    let file = file_label.as_ref();
    // An override into an array the file leaves at its default starts from the resolved
    // scenario's (what `check` prints): the document with the overrides so far, resolved, or
    // the file alone when those do not resolve (the override at fault is then named by the
    // validation, not as a missing array).
    let defaults = |current: &toml::Table| -> Option<toml::Table> {
        let with_overrides = toml::to_string(current)
            .ok()
            .and_then(|t| parse_scenario_str(&t, file).ok());
        let resolved = match with_overrides {
            Some(r) => r,
            None => parse_scenario_str(text, file).ok()?,
        };
        toml::Table::try_from(&resolved).ok()
    };
    let prep = toml_doc::Prepared::new(text, file, overrides, Some(&defaults))?;
    use toml_doc::Shape::{ArrayOfTables, Table};
    prep.check_shapes(&[
        ("object", Table),
        ("planner", Table),
        ("sim", Table),
        ("robots", ArrayOfTables),
        ("obstacles", ArrayOfTables),
    ])?;
    // A push file handed to `run` or `check`: say so instead of naming its `pushes`.
    let raw: validate::RawScenario = prep.deserialize().map_err(|e| {
        hint_other_file(e, &["pushes"], "a push file, which `loco-manip push` takes")
    })?;
    validate::scenario(raw, file).map_err(|i| prep.error(&i.key, &i.reason))
}

/// Read and validate a push file.
pub fn load_push_file(path: impl AsRef<Path>) -> Result<PushFile, ScenarioError> {
    let path = path.as_ref();
    let text = read_file(path)?;
    parse_push_str(&text, path)
}

/// Validate a push file given as text; `file_label` names it in errors.
pub fn parse_push_str(text: &str, file_label: impl AsRef<Path>) -> Result<PushFile, ScenarioError> {
    let file = file_label.as_ref();
    let prep = toml_doc::Prepared::new(text, file, &[], None)?;
    use toml_doc::Shape::{ArrayOfTables, Table};
    prep.check_shapes(&[("object", Table), ("sim", Table), ("pushes", ArrayOfTables)])?;
    // A scenario handed to `push`: say so instead of naming its first scenario-only key.
    let raw: validate::RawPushFile = prep.deserialize().map_err(|e| {
        hint_other_file(
            e,
            &["fidelity", "robots", "planner", "obstacles", "seed"],
            "a scenario file, which `loco-manip run` takes",
        )
    })?;
    validate::push_file(raw, file).map_err(|i| prep.error(&i.key, &i.reason))
}

/// `e` with "this looks like {other}" added when it is an unknown key that only the other kind
/// of file has: one of `keys`, or inside one (`pushes[0]`).
fn hint_other_file(mut e: ScenarioError, keys: &[&str], other: &str) -> ScenarioError {
    let top = e.key.split(['.', '[']).next().unwrap_or("");
    if e.reason.contains("unknown key") && keys.contains(&top) {
        e.reason = format!("{}; this looks like {other}", e.reason);
    }
    e
}

/// The embedded demo scenario, parsed (`loco-manip demo`).
pub fn demo_scenario() -> Result<Scenario, ScenarioError> {
    parse_scenario_str(DEMO_SCENARIO, "<demo>")
}
