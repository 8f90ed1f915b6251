//! The embedded demo scenario (`loco-manip demo`).

/// The paper's Fig. 5 adaptive comparison (Sec. 7.1.1), `full` fidelity: two Aliengos on the
/// `-x` and `-y` faces of a 0.5 m cube whose true mass is 8 kg on ground of friction 0.4, while
/// the planner's nominal model is 6 kg and frictionless; from the origin to (5, 5). The two
/// static obstacles are spread from the published world's (2, 2) and (3.5, 1.5) so that their
/// object barrier circles (radius + 0.354 m + 0.1 m margin, about 0.75 m) stay clear of each
/// other: one stands just off the straight line and forces a detour, the other lies beside
/// the way round.
pub const DEMO_SCENARIO: &str = r#"# Fig. 5 of the paper: adaptive planner, true 8 kg box on rough ground, nominal 6 kg.
name = "demo-fig5-adaptive"
duration_s = 40.0
fidelity = "full"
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

[[obstacles]]
position = [4.0, 1.2]
radius_m = 0.25
motion = "static"
"#;
