//! Scenario and push files: parsing, defaults, presets, overrides, every rejection class and the
//! `check` warnings.

use std::path::{Path, PathBuf};

use loco_manip_app::robots::{Face, RobotKind, RobotModel};
use loco_manip_app::scenario::{
    demo_scenario, load_push_file, load_scenario, load_scenario_with_overrides, parse_push_str,
    parse_scenario_str, parse_scenario_str_with_overrides, ConstraintFamily, Fidelity,
    ObstacleMotion, PlannerConfig, Preset, Pressure, ScenarioError, DEMO_SCENARIO,
};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("data")
        .join(name)
}

/// A small valid scenario the rejection tests mutate.
const BASE: &str = r#"name = "base"
duration_s = 20.0

[object]
size_m = [0.5, 0.5, 0.4]
mass_kg = 8.0
ground_friction = 0.4
start = [0.0, 0.0, 0.0]
goal = [3.0, 0.0, 0.0]

[[robots]]
model = "aliengo"
face = "-x"
d_range_m = [-0.2, 0.2]

[[robots]]
model = "a1"
face = "-y"
offset_m = 0.05
d_range_m = [-0.2, 0.2]

[[obstacles]]
position = [1.5, 1.5]
radius_m = 0.3
"#;

fn replaced(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "BASE lacks {from:?}");
    BASE.replacen(from, to, 1)
}

fn err(text: &str) -> ScenarioError {
    match parse_scenario_str(text, "test.toml") {
        Ok(s) => panic!("accepted a bad scenario: {s:?}"),
        Err(e) => e,
    }
}

#[track_caller]
fn assert_err(text: &str, key: &str, reason_part: &str) -> ScenarioError {
    let e = err(text);
    assert_eq!(e.key, key, "wrong key in {e}");
    assert!(
        e.reason.contains(reason_part),
        "reason of {e} lacks {reason_part:?}"
    );
    assert_eq!(e.file, PathBuf::from("test.toml"));
    e
}

#[test]
fn base_is_valid() {
    let s = parse_scenario_str(BASE, "test.toml").unwrap();
    assert_eq!(s.robots.len(), 2);
    // Defaults of optional keys.
    assert_eq!(s.fidelity, Fidelity::Full);
    assert_eq!(s.seed, 0);
    assert_eq!(s.goal_tolerance_m, 0.1);
    assert_eq!(s.object.pressure, Pressure::Balanced);
    assert_eq!(s.object.com_offset_m, [0.0, 0.0]);
    assert!((s.object.inertia_kgm2 - 8.0 * (0.25 + 0.25) / 12.0).abs() < 1e-12);
    assert_eq!(s.robots[0].foot_friction, 0.8);
    assert_eq!(s.robots[0].offset_m, 0.0);
    assert_eq!(s.obstacles[0].motion, ObstacleMotion::Static);
    assert_eq!(s.planner, PlannerConfig::default());
    assert_eq!(s.sim.physics_dt_s, 0.001);
}

#[test]
fn demo_parses_and_has_no_warnings() {
    let s = demo_scenario().unwrap();
    assert_eq!(s, parse_scenario_str(DEMO_SCENARIO, "<demo>").unwrap());
    assert_eq!(s.fidelity, Fidelity::Full);
    assert_eq!(s.duration_s, 40.0);
    assert_eq!(s.robots.len(), 2);
    assert!(s.robots.iter().all(|r| r.model == RobotKind::Aliengo));
    assert_eq!(s.robots[0].face, Face::MinusX);
    assert_eq!(s.robots[1].face, Face::MinusY);
    assert_eq!(s.object.mass_kg, 8.0);
    assert_eq!(s.object.ground_friction, 0.4);
    assert_eq!(s.object.size_m, [0.5, 0.5, 0.5]);
    assert_eq!(s.planner.nominal_mass_kg, 6.0);
    assert_eq!(s.object.start, [0.0, 0.0, 0.0]);
    assert_eq!(s.object.goal, [5.0, 5.0, 0.0]);
    assert_eq!(s.obstacles.len(), 2);
    for (j, o) in s.obstacles.iter().enumerate() {
        assert!((0.25..=0.3).contains(&o.radius_m));
        assert!(o.is_static());
        assert!(s.barrier_radius_object(j) > o.radius_m);
    }
    // Barrier circles clear of each other, with room for the object between.
    let (a, b) = (&s.obstacles[0], &s.obstacles[1]);
    let d = (a.position[0] - b.position[0]).hypot(a.position[1] - b.position[1]);
    assert!(d > s.barrier_radius_object(0) + s.barrier_radius_object(1) + 0.3);
    let w = s.warnings();
    assert!(w.is_empty(), "demo warnings: {w:?}");
}

#[test]
fn full_example_parses_every_field() {
    let s = load_scenario(data("scenario_full.toml")).unwrap();
    assert_eq!(s.name, "full-example");
    assert_eq!(s.duration_s, 40.0);
    assert_eq!(s.fidelity, Fidelity::Full);
    assert_eq!(s.seed, 7);
    assert_eq!((s.goal_tolerance_m, s.goal_tolerance_rad), (0.1, 0.1));
    let o = &s.object;
    assert_eq!(o.size_m, [0.5, 0.5, 0.4]);
    assert_eq!(o.mass_kg, 8.0);
    assert_eq!(o.com_offset_m, [0.05, -0.02]);
    assert_eq!(o.inertia_kgm2, 0.33);
    assert_eq!(o.ground_friction, 0.4);
    assert_eq!(o.start, [0.0, 0.0, 0.0]);
    assert_eq!(o.goal, [5.0, 5.0, 0.0]);
    assert_eq!(o.pressure, Pressure::Uniform);

    let p = &s.planner;
    assert_eq!(p.nominal_mass_kg, 6.5);
    assert_eq!(p.nominal_inertia_kgm2, 1.1);
    assert_eq!(p.nominal_com_offset_m, [0.01, 0.02]);
    assert!(p.adaptive && !p.clf && p.object_cbf && !p.robot_cbf);
    assert_eq!(p.preset, Preset::Default);
    assert!(!p.adapt_friction && p.adapt_inertial);
    assert_eq!(p.safety_margin_m, 0.15);
    assert_eq!(
        p.hard,
        vec![ConstraintFamily::Bounds, ConstraintFamily::RobotCbf]
    );
    assert!(p.is_hard(ConstraintFamily::RobotCbf) && !p.is_hard(ConstraintFamily::Clf));
    assert_eq!((p.horizon_s, p.dt_s, p.rate_hz), (4.0, 0.2, 50.0));
    assert_eq!(p.horizon_nodes(), 20);
    assert_eq!(p.sqp_iterations_per_tick, 2);
    assert_eq!((p.v_avg, p.omega_avg), (0.4, 0.7));
    assert_eq!(p.gamma_i, [30.0, 20.0, 10.0, 10.0]);
    assert_eq!(p.gamma_f, [100.0, 100.0, 10.0]);
    assert_eq!(p.effective_gamma_f(), [0.0; 3]);
    assert_eq!(p.effective_gamma_i(), [30.0, 20.0, 10.0, 10.0]);
    assert_eq!((p.sigma, p.lambda), (0.1, 2.5));
    assert_eq!(p.q, [1.0, 1.0, 0.1, 0.2, 0.2, 0.05]);
    assert_eq!(p.qf, [100.0, 100.0, 2.0, 2.0, 2.0, 5.0]);
    assert_eq!((p.qd, p.r, p.f_max_n, p.v_max), (0.2, 0.02, 60.0, 0.8));
    assert_eq!(
        (p.cbf_alpha, p.cbf_beta, p.cbf_rho, p.cbf_eps),
        (3.0, 5.0, 0.7, 0.06)
    );
    assert_eq!(
        (p.clf_rho, p.clf_eps, p.bound_rho, p.bound_eps),
        (0.9, 0.4, 0.2, 0.02)
    );
    assert_eq!(p.k_d, 2.0);
    // The raw section keeps what the file said.
    assert_eq!(s.planner_section.cbf_eps, Some(0.06));

    assert_eq!(s.sim.physics_dt_s, 0.0005);
    assert_eq!(s.sim.friction_grid, 30);
    assert_eq!(s.sim.position_noise_std_m, 0.002);
    assert_eq!(s.sim.yaw_noise_std_rad, 0.001);
    assert_eq!(s.sim.velocity_noise_std_mps, 0.01);
    assert_eq!(s.sim.omega_noise_std_radps, 0.005);

    assert_eq!(s.robots.len(), 2);
    let r = &s.robots[1];
    assert_eq!(r.model, RobotKind::Go1);
    assert_eq!(r.face, Face::MinusY);
    assert_eq!(r.offset_m, 0.1);
    assert_eq!(r.d_range_m, [-0.2, 0.15]);
    assert_eq!(r.foot_friction, 0.6);

    assert_eq!(s.obstacles.len(), 3);
    assert_eq!(s.obstacles[0].position, [2.0, 2.3]);
    assert_eq!(s.obstacles[0].radius_m, 0.5);
    assert_eq!(
        s.obstacles[1].motion,
        ObstacleMotion::Sinusoid {
            amplitude_m: [0.0, 2.0],
            period_s: 10.0
        }
    );
    assert_eq!(
        s.obstacles[2].motion,
        ObstacleMotion::Waypoints {
            points: vec![[0.0, 0.0], [1.0, 1.0]],
            speed_mps: 0.5,
            looped: true
        }
    );
}

#[test]
fn derived_quantities() {
    let s = demo_scenario().unwrap();
    let sites = s.contact_sites();
    assert_eq!(sites[0].origin, [-0.25, 0.0]);
    assert_eq!(sites[0].normal, [1.0, 0.0]);
    assert_eq!(sites[1].origin, [0.0, -0.25]);
    assert_eq!(sites[1].normal, [0.0, 1.0]);
    let aliengo = RobotModel::of(RobotKind::Aliengo);
    assert_eq!(sites[0].standoff, aliengo.push_offset_m);
    let r_fp = 0.5 * 0.5f64.hypot(0.5);
    assert!((s.object_enclosing_radius() - r_fp).abs() < 1e-12);
    assert!((s.barrier_radius_object(0) - (0.3 + r_fp + 0.1)).abs() < 1e-12);
    assert!(
        (s.barrier_radius_robot(1, 0) - (0.25 + aliengo.footprint_radius_m() + 0.1)).abs() < 1e-12
    );
    // Offset moves the origin along the tangent: -y face's tangent is rot90(+y) = -x.
    let t = parse_scenario_str(
        &replaced(
            "offset_m = 0.05\nd_range_m = [-0.2, 0.2]",
            "offset_m = 0.1\nd_range_m = [-0.2, 0.1]",
        ),
        "t.toml",
    )
    .unwrap();
    let site = t.contact_sites()[1];
    assert!((site.origin[0] - (-0.1)).abs() < 1e-12 && (site.origin[1] + 0.25).abs() < 1e-12);
    // The robot footprint faces the inward normal, centred behind the contact point.
    let rect = s.robot_footprint(1, [1.0, 2.0, 0.0], 0.0);
    assert!((rect.centre[0] - 1.0).abs() < 1e-12);
    assert!((rect.centre[1] - (2.0 - 0.25 - aliengo.push_offset_m)).abs() < 1e-12);
    assert!((rect.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(
        rect.half,
        [0.5 * aliengo.footprint_m[0], 0.5 * aliengo.footprint_m[1]]
    );
}

#[test]
fn obstacle_motion_paths() {
    let s = load_scenario(data("scenario_full.toml")).unwrap();
    let sin = &s.obstacles[1];
    let p = sin.position_at(2.5); // quarter period: full amplitude
    assert!((p[0] - 3.0).abs() < 1e-12 && (p[1] - 2.5).abs() < 1e-12);
    assert!(sin.velocity_at(2.5)[1].abs() < 1e-9);
    let wp = &s.obstacles[2];
    // World points: (1, 4) -> (0, 0) -> (1, 1) -> back to (1, 4), at 0.5 m/s.
    let l0 = 17f64.sqrt();
    let l1 = 2f64.sqrt();
    let p = wp.position_at(0.5 * l0 / 0.5);
    assert!(
        (p[0] - 0.5).abs() < 1e-9 && (p[1] - 2.0).abs() < 1e-9,
        "{p:?}"
    );
    let p = wp.position_at((l0 + 0.5 * l1) / 0.5);
    assert!(
        (p[0] - 0.5).abs() < 1e-9 && (p[1] - 0.5).abs() < 1e-9,
        "{p:?}"
    );
    let v = wp.velocity_at((l0 + 0.5 * l1) / 0.5);
    assert!((v[0] - 0.5 / 2f64.sqrt()).abs() < 1e-9 && (v[1] - 0.5 / 2f64.sqrt()).abs() < 1e-9);
    let lap = (l0 + l1 + 3f64.hypot(0.0)) / 0.5;
    let p = wp.position_at(lap + 1e-9);
    assert!(
        (p[0] - 1.0).abs() < 1e-6 && (p[1] - 4.0).abs() < 1e-6,
        "{p:?}"
    );
    assert_eq!(s.obstacles[0].velocity_at(3.0), [0.0, 0.0]);
}

#[test]
fn presets_resolve() {
    let paper = parse_scenario_str(
        &format!("{BASE}\n[planner]\npreset = \"paper\"\n"),
        "p.toml",
    )
    .unwrap()
    .planner;
    assert_eq!(paper.preset, Preset::Paper);
    assert_eq!(paper.cbf_eps, 0.5);
    assert!(paper.adapt_inertial && !paper.adapt_friction);
    assert_eq!(paper.sigma, 0.0);
    assert_eq!(paper.gamma_i, [300.0, 200.0, 100.0, 100.0]);
    assert_eq!(paper.f_max_n, 70.0);
    assert_eq!(paper, PlannerConfig::paper());
    // An explicit key wins over the preset.
    let p = parse_scenario_str(
        &format!("{BASE}\n[planner]\npreset = \"paper\"\ncbf_eps = 0.1\n"),
        "p.toml",
    )
    .unwrap()
    .planner;
    assert_eq!(p.cbf_eps, 0.1);
    assert!(p.adapt_inertial);
    // SPEC 3.9 defaults.
    let d = PlannerConfig::default();
    assert_eq!(
        (d.v_avg, d.omega_avg, d.sigma, d.lambda),
        (0.5, 0.8, 0.05, 3.0)
    );
    assert_eq!(d.gamma_f, [200.0, 200.0, 20.0]);
    assert_eq!(d.qf, [150.0, 150.0, 3.0, 3.0, 3.0, 8.0]);
    assert_eq!(d.q, [2.0, 2.2, 0.2, 0.3, 0.3, 0.1]);
    assert_eq!(
        (d.cbf_rho, d.cbf_eps, d.clf_rho, d.clf_eps),
        (0.8, 0.05, 1.0, 0.5)
    );
    assert_eq!((d.bound_rho, d.bound_eps, d.k_d), (0.1, 0.01, 3.0));
    assert_eq!(d.horizon_nodes(), 50);
    assert!(d.adapt_friction && !d.adapt_inertial && d.adaptive);
    assert_eq!(d.effective_gamma_i(), [0.0; 4]);
}

// ---- rejection classes -------------------------------------------------------------------

#[test]
fn display_names_file_key_reason() {
    let e = err(&replaced("mass_kg = 8.0", "mass_kg = -8.0"));
    assert_eq!(
        e.to_string(),
        format!("test.toml: object.mass_kg: {}", e.reason)
    );
    assert!(e.reason.contains("line 6"), "{e}");
}

#[test]
fn rejects_unknown_keys_with_key_and_line() {
    let e = assert_err(
        &replaced("mass_kg = 8.0", "mass_kg = 8.0\nmas_kg = 3.0"),
        "object.mas_kg",
        "unknown key",
    );
    assert!(e.reason.contains("line 7"), "{e}");
    assert!(
        e.reason.contains("mass_kg"),
        "should list the expected keys: {e}"
    );
    assert_err(&format!("extra = 1\n{BASE}"), "extra", "unknown key");
    assert_err(
        &format!("{BASE}\n[planner]\nv_avgg = 0.3\n"),
        "planner.v_avgg",
        "unknown key",
    );
    assert_err(
        &format!("{BASE}\n[sim]\ndt = 0.1\n"),
        "sim.dt",
        "unknown key",
    );
    assert_err(
        &format!("{BASE}\n[extras]\nx = 1\n"),
        "extras",
        "unknown key",
    );
    assert_err(
        &replaced("radius_m = 0.3", "radius_m = 0.3\nmotion = { sinusoid = { amplitude_m = [0, 1], period_s = 2, phase = 1 } }"),
        "obstacles[0].motion.sinusoid.phase",
        "unknown key",
    );
    let e = load_scenario(data("scenario_bad_unknown_key.toml")).unwrap_err();
    assert_eq!(e.key, "robots[0].foot_frcition");
    assert!(e.reason.contains("line 15"), "{e}");
    assert_eq!(e.file, data("scenario_bad_unknown_key.toml"));
    assert!(e
        .to_string()
        .starts_with(&data("scenario_bad_unknown_key.toml").display().to_string()));
}

#[test]
fn rejects_wrong_types() {
    assert_err(
        &replaced("mass_kg = 8.0", "mass_kg = \"heavy\""),
        "object.mass_kg",
        "wrong type",
    );
    assert_err(
        &replaced("size_m = [0.5, 0.5, 0.4]", "size_m = [0.5, 0.5]"),
        "object.size_m",
        "entries",
    );
    assert_err(
        &replaced("size_m = [0.5, 0.5, 0.4]", "size_m = [0.5, true, 0.4]"),
        "object.size_m[1]",
        "wrong type",
    );
    assert_err(
        &replaced("name = \"base\"", "name = 3"),
        "name",
        "wrong type",
    );
    assert_err(
        &replaced("model = \"a1\"", "model = \"spot\""),
        "robots[1].model",
        "unknown value",
    );
    assert_err(
        &replaced("face = \"-x\"", "face = \"x\""),
        "robots[0].face",
        "unknown value",
    );
    assert_err(
        &format!("fidelity = \"medium\"\n{BASE}"),
        "fidelity",
        "unknown value",
    );
    assert_err(&format!("seed = -1\n{BASE}"), "seed", "invalid value");
    // The deserialiser's type names in words.
    assert_err(
        &format!("seed = 1.5\n{BASE}"),
        "seed",
        "floating point `1.5`, expected a whole number",
    );
    let e = assert_err(
        &replaced("mass_kg = 8.0", "mass_kg = \"8\""),
        "object.mass_kg",
        "expected a number",
    );
    assert!(!e.reason.contains("f64"), "{e}");
    assert_err(
        &replaced("radius_m = 0.3", "radius_m = 0.3\nmotion = \"stati\""),
        "obstacles[0].motion",
        "unknown value",
    );
    assert_err(
        &replaced("radius_m = 0.3", "radius_m = 0.3\nmotion = 3"),
        "obstacles[0].motion",
        "wrong type",
    );
    assert_err(
        &format!("{BASE}\n[planner]\nhard = [\"everything\"]\n"),
        "planner.hard[0]",
        "unknown value",
    );
    assert_err(
        &format!("{BASE}\n[planner]\nadaptive = 1\n"),
        "planner.adaptive",
        "wrong type",
    );
    assert_err(
        &format!("{BASE}\n[planner]\nsqp_iterations_per_tick = 1.5\n"),
        "planner.sqp_iterations_per_tick",
        "wrong type",
    );
    assert_err(
        &replaced("[object]", "object = 3\n[objects]"),
        "object",
        "wrong type",
    );
}

#[test]
fn rejects_missing_required_keys() {
    assert_err(
        &replaced("mass_kg = 8.0\n", ""),
        "object.mass_kg",
        "missing required key",
    );
    assert_err(
        &replaced("goal = [3.0, 0.0, 0.0]\n", ""),
        "object.goal",
        "missing required key",
    );
    assert_err(
        &replaced("name = \"base\"\n", ""),
        "name",
        "missing required key",
    );
    assert_err(
        &replaced("model = \"a1\"\n", ""),
        "robots[1].model",
        "missing required key",
    );
    assert_err(
        &replaced("radius_m = 0.3\n", ""),
        "obstacles[0].radius_m",
        "missing required key",
    );
    assert_err(
        &replaced(
            "radius_m = 0.3",
            "radius_m = 0.3\nmotion = { waypoints = { points = [[1, 0]] } }",
        ),
        "obstacles[0].motion.waypoints.speed_mps",
        "missing required key",
    );
}

#[test]
fn rejects_non_finite_numbers() {
    let e = load_scenario(data("scenario_bad_nan.toml")).unwrap_err();
    assert_eq!(e.key, "object.start[1]");
    assert!(e.reason.contains("finite"), "{e}");
    assert_err(
        &replaced("duration_s = 20.0", "duration_s = inf"),
        "duration_s",
        "finite",
    );
    assert_err(
        &format!("{BASE}\n[planner]\nq = [1, 1, 1, 1, 1, -inf]\n"),
        "planner.q[5]",
        "finite",
    );
    assert_err(
        &replaced("position = [1.5, 1.5]", "position = [nan, 1.5]"),
        "obstacles[0].position[0]",
        "finite",
    );
}

#[test]
fn rejects_impossible_object() {
    let e = load_scenario(data("scenario_bad_negative_mass.toml")).unwrap_err();
    assert_eq!(e.key, "object.mass_kg");
    assert!(
        e.reason.contains("> 0") && e.reason.contains("line 6"),
        "{e}"
    );
    assert_err(
        &replaced("mass_kg = 8.0", "mass_kg = 0"),
        "object.mass_kg",
        "> 0",
    );
    assert_err(
        &replaced("ground_friction = 0.4", "ground_friction = -0.1"),
        "object.ground_friction",
        ">= 0",
    );
    assert_err(
        &replaced("size_m = [0.5, 0.5, 0.4]", "size_m = [0.5, 0.5, 0.0]"),
        "object.size_m[2]",
        "> 0",
    );
    assert_err(
        &replaced("mass_kg = 8.0", "mass_kg = 8.0\ncom_offset_m = [0.3, 0.0]"),
        "object.com_offset_m",
        "outside the footprint",
    );
    assert_err(
        &replaced("mass_kg = 8.0", "mass_kg = 8.0\ninertia_kgm2 = 5.0"),
        "object.inertia_kgm2",
        "no mass distribution",
    );
    assert_err(
        &replaced("mass_kg = 8.0", "mass_kg = 8.0\ninertia_kgm2 = -0.1"),
        "object.inertia_kgm2",
        "> 0",
    );
}

#[test]
fn rejects_impossible_top_level() {
    assert_err(
        &replaced("duration_s = 20.0", "duration_s = 0.0"),
        "duration_s",
        "> 0",
    );
    assert_err(
        &format!("goal_tolerance_m = 0.0\n{BASE}"),
        "goal_tolerance_m",
        "> 0",
    );
    assert_err(
        &format!("goal_tolerance_rad = -0.1\n{BASE}"),
        "goal_tolerance_rad",
        "> 0",
    );
    assert_err(
        &replaced("name = \"base\"", "name = \"../etc\""),
        "name",
        "",
    );
    assert_err(&replaced("name = \"base\"", "name = \"\""), "name", "empty");
    assert_err(
        &replaced("name = \"base\"", "name = \"a/b\""),
        "name",
        "not allowed",
    );
}

#[test]
fn rejects_bad_robots() {
    let no_robots: String = BASE
        .split("[[robots]]")
        .enumerate()
        .filter(|(i, _)| *i == 0)
        .map(|(_, s)| s.to_string())
        .collect::<String>()
        + "[[obstacles]]\nposition = [1.5, 1.5]\nradius_m = 0.3\n";
    assert_err(&no_robots, "robots", "at least one robot");
    // d_range reaching past the face: a1 on -y at offset 0.05, face half extent 0.25.
    let e = assert_err(
        &replaced(
            "offset_m = 0.05\nd_range_m = [-0.2, 0.2]",
            "offset_m = 0.05\nd_range_m = [-0.2, 0.25]",
        ),
        "robots[1].d_range_m",
        "outside the face",
    );
    assert!(e.reason.contains("line 20"), "{e}");
    assert_err(
        &replaced(
            "offset_m = 0.05\nd_range_m = [-0.2, 0.2]",
            "offset_m = 0.05\nd_range_m = [0.2, -0.2]",
        ),
        "robots[1].d_range_m",
        "lower end",
    );
    assert_err(
        &replaced(
            "offset_m = 0.05\nd_range_m = [-0.2, 0.2]",
            "offset_m = 0.05\nd_range_m = [0.05, 0.1]",
        ),
        "robots[1].d_range_m",
        "contain 0",
    );
    assert_err(
        &replaced("offset_m = 0.05", "offset_m = 0.3"),
        "robots[1].offset_m",
        "outside face",
    );
    assert_err(
        &replaced(
            "d_range_m = [-0.2, 0.2]\n\n[[robots]]",
            "d_range_m = [-0.2, 0.2]\nfoot_friction = -1.0\n\n[[robots]]",
        ),
        "robots[0].foot_friction",
        ">= 0",
    );
    assert_err(
        &replaced(
            "d_range_m = [-0.2, 0.2]\n\n[[robots]]",
            "d_range_m = [-0.2, 0.2]\nmpc_rate_hz = 0.0\n\n[[robots]]",
        ),
        "robots[0].mpc_rate_hz",
        "> 0",
    );
    assert_err(
        &replaced(
            "d_range_m = [-0.2, 0.2]\n\n[[robots]]",
            "d_range_m = [-0.2, 0.2]\nmpc_rate_hz = 5000.0\n\n[[robots]]",
        ),
        "robots[0].mpc_rate_hz",
        "faster than the physics",
    );
    // An open range says "at least", not "between 1 and inf".
    let e = assert_err(
        &replaced(
            "d_range_m = [-0.2, 0.2]\n\n[[robots]]",
            "d_range_m = [-0.2, 0.2]\nmpc_rate_hz = 0.5\n\n[[robots]]",
        ),
        "robots[0].mpc_rate_hz",
        "must be at least 1 ",
    );
    assert!(!e.reason.contains("inf"), "{e}");
    assert_err(
        &replaced(
            "d_range_m = [-0.2, 0.2]\n\n[[robots]]",
            "d_range_m = [-0.2, 0.2]\nqp_tolerance = 0.0\n\n[[robots]]",
        ),
        "robots[0].qp_tolerance",
        "> 0",
    );
    assert_err(
        &replaced(
            "d_range_m = [-0.2, 0.2]\n\n[[robots]]",
            "d_range_m = [-0.2, 0.2]\nqp_tolerance = 0.5\n\n[[robots]]",
        ),
        "robots[0].qp_tolerance",
        "too loose",
    );
    assert_err(
        &replaced(
            "d_range_m = [-0.2, 0.2]\n\n[[robots]]",
            "d_range_m = [-0.2, 0.2]\ngait = \"gallop\"\n\n[[robots]]",
        ),
        "robots[0].gait",
        "",
    );
}

#[test]
fn rejects_bad_obstacles() {
    let e = load_scenario(data("scenario_bad_obstacle_on_start.toml")).unwrap_err();
    assert_eq!(e.key, "obstacles[0].position");
    assert!(e.reason.contains("overlaps the object"), "{e}");
    // Clear of the object but on the -x robot's trunk (centre at (-0.6, 0)).
    assert_err(
        &replaced("position = [1.5, 1.5]", "position = [-0.7, 0.3]"),
        "obstacles[0].position",
        "robots[0]",
    );
    assert_err(
        &replaced("radius_m = 0.3", "radius_m = 0.0"),
        "obstacles[0].radius_m",
        "> 0",
    );
    assert_err(
        &replaced(
            "radius_m = 0.3",
            "radius_m = 0.3\nmotion = { sinusoid = { amplitude_m = [0, 1], period_s = 0 } }",
        ),
        "obstacles[0].motion.sinusoid.period_s",
        "> 0",
    );
    assert_err(
        &replaced(
            "radius_m = 0.3",
            "radius_m = 0.3\nmotion = { waypoints = { points = [[1, 0]], speed_mps = -0.5 } }",
        ),
        "obstacles[0].motion.waypoints.speed_mps",
        "> 0",
    );
    assert_err(
        &replaced(
            "radius_m = 0.3",
            "radius_m = 0.3\nmotion = { waypoints = { points = [], speed_mps = 0.5 } }",
        ),
        "obstacles[0].motion.waypoints.points",
        "at least one",
    );
}

#[test]
fn rejects_bad_planner_and_sim() {
    let planner = |body: &str| format!("{BASE}\n[planner]\n{body}\n");
    assert_err(
        &planner("dt_s = 0.3"),
        "planner.dt_s",
        "integer number of nodes",
    );
    assert_err(
        &planner("horizon_s = 1.0\ndt_s = 2.0"),
        "planner.dt_s",
        "longer than",
    );
    assert_err(&planner("rate_hz = 0"), "planner.rate_hz", "> 0");
    assert_err(&planner("rate_hz = -100"), "planner.rate_hz", "> 0");
    assert_err(
        &planner("robot_cbf_saturation_radius_m = 0.0"),
        "planner.robot_cbf_saturation_radius_m",
        "> 0",
    );
    assert_err(
        &planner("robot_cbf_saturation_radius_m = nan"),
        "planner.robot_cbf_saturation_radius_m",
        "not a finite number",
    );
    // "Everywhere" is a radius larger than the course.
    assert!(parse_scenario_str(&planner("robot_cbf_saturation_radius_m = 1000.0"), "far").is_ok());
    assert_err(
        &planner("goal_hold_clf_weight = -0.1"),
        "planner.goal_hold_clf_weight",
        ">= 0",
    );
    assert_err(
        &planner("goal_hold_clf_weight = 1.5"),
        "planner.goal_hold_clf_weight",
        "at most 1",
    );
    assert_err(
        &planner("gamma_i = [300, -200, 100, 100]"),
        "planner.gamma_i[1]",
        ">= 0",
    );
    assert_err(
        &planner("gamma_f = [200, 200, -1]"),
        "planner.gamma_f[2]",
        ">= 0",
    );
    assert_err(
        &planner("nominal_mass_kg = 0"),
        "planner.nominal_mass_kg",
        "> 0",
    );
    assert_err(&planner("sigma = -0.1"), "planner.sigma", ">= 0");
    assert_err(&planner("r = 0"), "planner.r", "> 0");
    assert_err(&planner("cbf_eps = 0"), "planner.cbf_eps", "> 0");
    assert_err(
        &planner("sqp_iterations_per_tick = 0"),
        "planner.sqp_iterations_per_tick",
        "between",
    );
    assert_err(
        &planner("nominal_com_offset_m = [0, 1]"),
        "planner.nominal_com_offset_m",
        "outside",
    );
    assert_err(
        &planner("preset = \"fast\""),
        "planner.preset",
        "unknown value",
    );
    let sim = |body: &str| format!("{BASE}\n[sim]\n{body}\n");
    assert_err(&sim("physics_dt_s = 0"), "sim.physics_dt_s", "> 0");
    assert_err(&sim("friction_grid = 0"), "sim.friction_grid", "between");
    assert_err(
        &sim("yaw_noise_std_rad = -1"),
        "sim.yaw_noise_std_rad",
        ">= 0",
    );
}

/// Arrays with more entries than their key holds are refused (the TOML reader alone would
/// drop the extra ones and run with the rest).
#[test]
fn rejects_arrays_with_extra_entries() {
    for (from, to, key) in [
        (
            "size_m = [0.5, 0.5, 0.4]",
            "size_m = [0.5, 0.5, 0.4, 9]",
            "object.size_m",
        ),
        (
            "goal = [3.0, 0.0, 0.0]",
            "goal = [3.0, 0.0, 0.0, 1]",
            "object.goal",
        ),
        (
            "start = [0.0, 0.0, 0.0]",
            "start = [0.0, 0.0, 0.0, 0]",
            "object.start",
        ),
        (
            "mass_kg = 8.0",
            "mass_kg = 8.0\ncom_offset_m = [0, 0, 0]",
            "object.com_offset_m",
        ),
        (
            "position = [1.5, 1.5]",
            "position = [1.5, 1.5, 7]",
            "obstacles[0].position",
        ),
        (
            "face = \"-x\"\nd_range_m = [-0.2, 0.2]",
            "face = \"-x\"\nd_range_m = [-0.2, 0.2, 0.3]",
            "robots[0].d_range_m",
        ),
        (
            "radius_m = 0.3",
            "radius_m = 0.3\nmotion = { sinusoid = { amplitude_m = [0, 1, 2], period_s = 10 } }",
            "obstacles[0].motion.sinusoid.amplitude_m",
        ),
    ] {
        let e = assert_err(&replaced(from, to), key, "expected an array of");
        assert!(e.reason.contains("entries"), "{e}");
    }
    let e = err(&replaced(
        "radius_m = 0.3",
        "radius_m = 0.3\nmotion = { waypoints = { points = [[2, 2], [3, 3, 3]], speed_mps = 0.5 } }",
    ));
    assert!(
        e.key.starts_with("obstacles[0].motion.waypoints.points") && e.reason.contains("3"),
        "{e}"
    );
    for (k, v) in [("qf", "[1, 1, 1, 1, 1, 1, 1]"), ("gamma_f", "[1, 1, 1, 1]")] {
        assert_err(
            &format!("{BASE}\n[planner]\n{k} = {v}\n"),
            &format!("planner.{k}"),
            "expected an array of",
        );
    }
    // The right lengths still load.
    parse_scenario_str(
        &replaced(
            "radius_m = 0.3",
            "radius_m = 0.3\nmotion = { waypoints = { points = [[2, 2], [3, 3]], speed_mps = 0.5 } }",
        ),
        "test.toml",
    )
    .unwrap();
}

/// Values outside the ranges the simulator and planner are built for (docs/user-guide.md)
/// are refused by key: each of these ran before, hung, or failed inside the simulator.
#[test]
fn rejects_values_outside_the_physical_ranges() {
    for (from, to, key, reason) in [
        (
            "mass_kg = 8.0",
            "mass_kg = 1e-300",
            "object.mass_kg",
            "between",
        ),
        (
            "mass_kg = 8.0",
            "mass_kg = 0.001",
            "object.mass_kg",
            "between",
        ),
        (
            "mass_kg = 8.0",
            "mass_kg = 1e300",
            "object.mass_kg",
            "1e300",
        ),
        (
            "size_m = [0.5, 0.5, 0.4]",
            "size_m = [1e300, 0.5, 0.4]",
            "object.size_m[0]",
            "between",
        ),
        (
            "mass_kg = 8.0",
            "mass_kg = 8.0\ninertia_kgm2 = 1e-300",
            "object.inertia_kgm2",
            "thousandth",
        ),
        (
            "ground_friction = 0.4",
            "ground_friction = 1e300",
            "object.ground_friction",
            "at most",
        ),
        (
            "goal = [3.0, 0.0, 0.0]",
            "goal = [1e300, 0.0, 0.0]",
            "object.goal[0]",
            "between",
        ),
        (
            "start = [0.0, 0.0, 0.0]",
            "start = [0.0, 0.0, 1e20]",
            "object.start[2]",
            "between",
        ),
        (
            "position = [1.5, 1.5]",
            "position = [1e300, 1.5]",
            "obstacles[0].position[0]",
            "between",
        ),
        (
            "radius_m = 0.3",
            "radius_m = 0.3\nmotion = { sinusoid = { amplitude_m = [0, 1e300], period_s = 10 } }",
            "obstacles[0].motion.sinusoid.amplitude_m[1]",
            "between",
        ),
    ] {
        let e = assert_err(&replaced(from, to), key, reason);
        assert!(
            !e.reason.contains("000000000000"),
            "no 300-digit numbers: {e}"
        );
    }
    let planner = |body: &str| format!("{BASE}\n[planner]\n{body}\n");
    assert_err(
        &planner("nominal_mass_kg = 1e300"),
        "planner.nominal_mass_kg",
        "between",
    );
    assert_err(&planner("f_max_n = 1e300"), "planner.f_max_n", "between");
    assert_err(&planner("r = 1e-300"), "planner.r", "between");
    assert_err(
        &planner("q = [1, 1, 1, 1, 1, 1e300]"),
        "planner.q[5]",
        "at most",
    );
    let sim = |body: &str| format!("{BASE}\n[sim]\n{body}\n");
    assert_err(&sim("physics_dt_s = 1e-12"), "sim.physics_dt_s", "finer");
    assert_err(
        &sim("position_noise_std_m = 1e300"),
        "sim.position_noise_std_m",
        "at most",
    );
    assert_err(
        &replaced("model = \"a1\"", "model = \"a1\"\nfoot_friction = 1e300"),
        "robots[1].foot_friction",
        "at most",
    );
    // The ends of the ranges still load.
    parse_scenario_str(&replaced("mass_kg = 8.0", "mass_kg = 0.1"), "test.toml").unwrap();
    parse_scenario_str(&sim("physics_dt_s = 1e-5"), "test.toml").unwrap();
}

#[test]
fn rejects_bad_files() {
    let e = load_scenario(data("scenario_bad_syntax.toml")).unwrap_err();
    assert!(
        e.reason.contains("invalid TOML") && e.reason.contains("line"),
        "{e}"
    );
    let e = load_scenario(data("does_not_exist.toml")).unwrap_err();
    assert_eq!(e.key, "(file)");
    assert!(e.reason.contains("cannot read"), "{e}");
    // A folder, and a device that never ends, are refused without reading forever.
    let e = load_scenario(data("")).unwrap_err();
    assert_eq!(e.key, "(file)");
    assert!(e.reason.contains("cannot read"), "{e}");
    if Path::new("/dev/zero").exists() {
        let e = load_scenario("/dev/zero").unwrap_err();
        assert_eq!(e.key, "(file)");
        assert!(e.reason.contains("larger than"), "{e}");
    }
    let e = err("");
    assert_eq!(e.key, "name", "{e}");
    let e = err("name = \"x\"\nname = \"y\"\n");
    assert_eq!(e.key, "name", "{e}");
    assert!(
        e.reason.contains("duplicate") && e.reason.contains("line 2"),
        "{e}"
    );
    let e = err(&replaced("mass_kg = 8.0", "mass_kg = 8.0\nmass_kg = 9.0"));
    assert_eq!(e.key, "object.mass_kg", "{e}");
    let e = err(&replaced("face = \"-y\"", "face = \"-y\"\nface = \"+y\""));
    assert_eq!(e.key, "robots[1].face", "{e}");
}

#[test]
fn never_panics_on_mangled_input() {
    let full = std::fs::read_to_string(data("scenario_full.toml")).unwrap();
    // Every prefix.
    for (i, _) in full.char_indices() {
        let _ = parse_scenario_str(&full[..i], "cut.toml");
    }
    // Pseudo-random byte edits.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let alphabet = b"[]{}=\".,-+0123456789eEnaifx_ \n#";
    for _ in 0..2000 {
        let mut bytes = full.clone().into_bytes();
        for _ in 0..1 + next() % 4 {
            let at = (next() as usize) % bytes.len();
            bytes[at] = alphabet[(next() as usize) % alphabet.len()];
        }
        if let Ok(text) = String::from_utf8(bytes) {
            if let Err(e) = parse_scenario_str(&text, "fuzz.toml") {
                assert!(!e.key.is_empty() && !e.reason.is_empty());
            }
        }
    }
    // Deep nesting, huge numbers, binary junk.
    for text in [
        format!("name = {}1{}\n", "[".repeat(100_000), "]".repeat(100_000)),
        format!(
            "name = {}1{}\n",
            "{ a = ".repeat(10_000),
            " }".repeat(10_000)
        ),
        BASE.replace("mass_kg = 8.0", "mass_kg = 1e400"),
        BASE.replace("mass_kg = 8.0", "mass_kg = 99999999999999999999999"),
        "\u{0}\u{1}[[[\u{feff}".to_string(),
    ] {
        assert!(parse_scenario_str(&text, "odd.toml").is_err());
    }
}

// ---- overrides ----------------------------------------------------------------------------

fn ov(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

#[test]
fn overrides_set_nested_keys_and_array_entries() {
    let s = parse_scenario_str_with_overrides(
        BASE,
        "o.toml",
        &ov(&[
            ("object.mass_kg", "9.5"),
            ("robots.0.offset_m", "0.05"),
            ("robots[1].d_range_m", "[-0.1, 0.1]"),
            ("planner.v_avg", "0.3"),
            ("planner.hard", "[\"clf\"]"),
            ("fidelity", "ideal"),
            (
                "obstacles[0].motion",
                "{ sinusoid = { amplitude_m = [0, 1], period_s = 5 } }",
            ),
            ("object.size_m[2]", "0.6"),
        ]),
    )
    .unwrap();
    assert_eq!(s.object.mass_kg, 9.5);
    assert_eq!(s.robots[0].offset_m, 0.05);
    assert_eq!(s.robots[1].d_range_m, [-0.1, 0.1]);
    assert_eq!(s.planner.v_avg, 0.3);
    assert_eq!(s.planner.hard, vec![ConstraintFamily::Clf]);
    assert_eq!(s.fidelity, Fidelity::Ideal);
    assert_eq!(s.object.size_m, [0.5, 0.5, 0.6]);
    assert!(
        matches!(s.obstacles[0].motion, ObstacleMotion::Sinusoid { period_s, .. } if period_s == 5.0)
    );
    // The untouched keys are unchanged.
    assert_eq!(s.robots[1].model, RobotKind::A1);
    let from_file = load_scenario_with_overrides(
        data("scenario_full.toml"),
        &ov(&[("planner.preset", "\"paper\""), ("planner.cbf_eps", "0.5")]),
    )
    .unwrap();
    assert_eq!(from_file.planner.preset, Preset::Paper);
    assert_eq!(from_file.planner.cbf_eps, 0.5);
}

#[test]
fn overrides_reject_unknown_keys_and_bad_values() {
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("object.masss", "1")]))
        .unwrap_err();
    assert_eq!(e.key, "object.masss");
    assert!(
        e.reason.contains("unknown key") && e.reason.contains("override"),
        "{e}"
    );
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("nothing.here", "1")]))
        .unwrap_err();
    assert_eq!(e.key, "nothing");
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("robots[5].offset_m", "0")]))
        .unwrap_err();
    assert_eq!(e.key, "robots[5].offset_m");
    assert!(e.reason.contains("out of range"), "{e}");
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("object.mass_kg.x", "0")]))
        .unwrap_err();
    assert!(e.reason.contains("not a table"), "{e}");
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("object.mass_kg", "-1")]))
        .unwrap_err();
    assert_eq!(e.key, "object.mass_kg");
    assert!(
        e.reason.contains("set by override `object.mass_kg=-1`"),
        "{e}"
    );
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("object.mass_kg", "\"x\"")]))
        .unwrap_err();
    assert_eq!(e.key, "object.mass_kg");
    assert!(e.reason.contains("wrong type"), "{e}");
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("", "1")])).unwrap_err();
    assert!(e.reason.contains("empty key"), "{e}");
    let e = parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("robots[x].face", "1")]))
        .unwrap_err();
    assert!(e.reason.contains("not an array index"), "{e}");
    // Pathological keys and values are errors, not stack overflows.
    let deep_key = format!("a{}", ".b".repeat(100_000));
    let e =
        parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[(&deep_key, "1")])).unwrap_err();
    assert!(e.reason.contains("at most"), "{e}");
    let deep_value = format!("{}1{}", "[".repeat(100_000), "]".repeat(100_000));
    assert!(
        parse_scenario_str_with_overrides(BASE, "o.toml", &ov(&[("duration_s", &deep_value)]))
            .is_err()
    );
}

// ---- warnings -----------------------------------------------------------------------------

#[test]
fn warns_frictionless_two_adjacent_faces() {
    let s = parse_scenario_str(
        &replaced("ground_friction = 0.4", "ground_friction = 0.0"),
        "w.toml",
    )
    .unwrap();
    let w = s.warnings();
    assert!(w.iter().any(|m| m.contains("brake")), "{w:?}");
    // Opposite faces on both axes: nothing to warn about braking.
    let four = format!(
        "{}\n[[robots]]\nmodel = \"a1\"\nface = \"+x\"\n\n[[robots]]\nmodel = \"a1\"\nface = \"+y\"\n",
        replaced("ground_friction = 0.4", "ground_friction = 0.0")
    );
    let s = parse_scenario_str(&four, "w.toml").unwrap();
    assert!(
        !s.warnings().iter().any(|m| m.contains("brake")),
        "{:?}",
        s.warnings()
    );
    // With friction the adjacent pair is fine.
    let s = parse_scenario_str(BASE, "w.toml").unwrap();
    assert!(!s.warnings().iter().any(|m| m.contains("brake")));
}

#[test]
fn warns_goal_in_barrier_overlapping_barriers_and_more() {
    // The published world: obstacles (0.5 m cubes, about 0.35 m radius) at (2, 2) and (3.5, 1.5).
    let published = replaced(
        "[[obstacles]]\nposition = [1.5, 1.5]\nradius_m = 0.3\n",
        "[[obstacles]]\nposition = [2.0, 2.0]\nradius_m = 0.35\n\n[[obstacles]]\nposition = [3.5, 1.5]\nradius_m = 0.35\n",
    );
    let w = parse_scenario_str(&published, "w.toml").unwrap().warnings();
    assert!(
        w.iter()
            .any(|m| m.contains("barrier circles of obstacles[0] and obstacles[1] overlap")),
        "{w:?}"
    );

    let goal_blocked = replaced("position = [1.5, 1.5]", "position = [3.5, 0.3]");
    let w = parse_scenario_str(&goal_blocked, "w.toml")
        .unwrap()
        .warnings();
    assert!(
        w.iter()
            .any(|m| m.contains("goal lies inside obstacles[0]")),
        "{w:?}"
    );

    // Pushers only on -x with the goal behind the object.
    let behind = replaced("goal = [3.0, 0.0, 0.0]", "goal = [-3.0, -1.0, 0.0]");
    let w = parse_scenario_str(&behind, "w.toml").unwrap().warnings();
    assert!(
        w.iter()
            .any(|m| m.contains("no robot can push toward the goal")),
        "{w:?}"
    );

    // Two robots on one face at overlapping ranges is allowed, with a warning, when they
    // start apart (a 1.2 m face, offsets -0.3 and 0.3)...
    let crowded = BASE
        .replacen("size_m = [0.5, 0.5, 0.4]", "size_m = [0.5, 1.2, 0.4]", 1)
        .replacen(
            "face = \"-x\"\nd_range_m = [-0.2, 0.2]",
            "face = \"-x\"\noffset_m = -0.3\nd_range_m = [-0.2, 0.35]",
            1,
        )
        .replacen(
            "face = \"-y\"\noffset_m = 0.05\nd_range_m = [-0.2, 0.2]",
            "face = \"-x\"\noffset_m = 0.3\nd_range_m = [-0.35, 0.2]",
            1,
        );
    assert_eq!(crowded.matches("face = \"-x\"").count(), 2);
    let s = parse_scenario_str(&crowded, "w.toml").unwrap();
    assert!(
        s.warnings()
            .iter()
            .any(|m| m.contains("overlapping contact ranges")),
        "{:?}",
        s.warnings()
    );
    // ... but robots whose footprints overlap at the start are refused (on a 0.5 m face the
    // two cannot stand side by side).
    let stacked = replaced("face = \"-y\"", "face = \"-x\"");
    let e = parse_scenario_str(&stacked, "w.toml").unwrap_err();
    assert_eq!(e.key, "robots[1].offset_m");
    assert!(e.reason.contains("overlap at the start"), "{e:?}");

    // Too heavy to break free.
    let heavy = replaced("mass_kg = 8.0", "mass_kg = 80.0");
    let w = parse_scenario_str(&heavy, "w.toml").unwrap().warnings();
    assert!(w.iter().any(|m| m.contains("break free")), "{w:?}");

    // Too short to get there.
    let short = replaced("duration_s = 20.0", "duration_s = 2.0");
    let w = parse_scenario_str(&short, "w.toml").unwrap().warnings();
    assert!(
        w.iter().any(|m| m.contains("shorter than the reference")),
        "{w:?}"
    );

    let w = parse_scenario_str(BASE, "w.toml").unwrap().warnings();
    assert!(w.is_empty(), "{w:?}");
}

// ---- push files ---------------------------------------------------------------------------

#[test]
fn push_files() {
    let text = r#"name = "push-check"
duration_s = 5.0

[object]
size_m = [0.5, 0.5, 0.4]
mass_kg = 6.0
ground_friction = 0.4
start = [0.0, 0.0, 0.0]
pressure = "corners"

[[pushes]]
face = "-x"
offset_m = 0.15
force_n = 40.0
start_s = 0.0
end_s = 3.0
"#;
    let p = parse_push_str(text, "push.toml").unwrap();
    assert_eq!(p.pushes.len(), 1);
    assert_eq!(p.pushes[0].face, Face::MinusX);
    assert_eq!(p.pushes[0].offset_m, 0.15);
    assert!(!p.goal_given);
    assert_eq!(p.object.goal, p.object.start);
    assert_eq!(p.object.pressure, Pressure::Corners);
    let e = load_push_file(data("push_bad_end_before_start.toml")).unwrap_err();
    assert_eq!(e.key, "pushes[0].end_s");
    assert!(e.reason.contains("line 15"), "{e}");
    let e = parse_push_str(
        &text.replace("offset_m = 0.15", "offset_m = 0.3"),
        "push.toml",
    )
    .unwrap_err();
    assert_eq!(e.key, "pushes[0].offset_m");
    let e = parse_push_str(
        &text.replace("force_n = 40.0", "force_n = -4.0"),
        "push.toml",
    )
    .unwrap_err();
    assert_eq!(e.key, "pushes[0].force_n");
    let e =
        parse_push_str(&text.replace("force_n = 40.0", "force = 4.0"), "push.toml").unwrap_err();
    assert_eq!(e.key, "pushes[0].force");
    let e = parse_push_str(
        &text.replace(
            "start = [0.0, 0.0, 0.0]",
            "start = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.0, 0.0]",
        ),
        "push.toml",
    )
    .unwrap();
    assert!(e.goal_given);
    // A scenario given where a push file is expected is recognised as one.
    let e = parse_push_str(BASE, "push.toml").unwrap_err();
    assert!(e.reason.contains("looks like a scenario file"), "{e}");
}

#[test]
fn warns_of_a_planner_far_slower_than_real_time() {
    let text = format!("{BASE}\n[planner]\nhorizon_s = 1000.0\nsqp_iterations_per_tick = 1000\n");
    let s = parse_scenario_str(&text, "w.toml").unwrap();
    assert!(
        s.warnings()
            .iter()
            .any(|m| m.starts_with("planner:") && m.contains("10000 nodes")),
        "{:?}",
        s.warnings()
    );
    let s = parse_scenario_str(BASE, "w.toml").unwrap();
    assert!(!s.warnings().iter().any(|m| m.starts_with("planner:")));
}

#[test]
fn warns_hard_family_that_is_off() {
    let text = format!("{BASE}\n[planner]\nrobot_cbf = false\nhard = [\"robot_cbf\"]\n");
    let s = parse_scenario_str(&text, "w.toml").unwrap();
    assert!(
        s.warnings()
            .iter()
            .any(|m| m.contains("planner.hard") && m.contains("robot_cbf")),
        "{:?}",
        s.warnings()
    );
    let text = format!("{BASE}\n[planner]\nhard = [\"robot_cbf\"]\n");
    let s = parse_scenario_str(&text, "w.toml").unwrap();
    assert!(!s.warnings().iter().any(|m| m.contains("planner.hard")));
}

#[test]
fn resolved_scenario_serialises_to_an_equivalent_file() {
    // `check` can print what it would run as a scenario file that loads to the same values.
    for s in [
        demo_scenario().unwrap(),
        load_scenario(data("scenario_full.toml")).unwrap(),
    ] {
        let text = toml::to_string(&s).unwrap();
        let mut back = parse_scenario_str(&text, s.file.clone()).unwrap();
        back.planner_section = s.planner_section.clone();
        assert_eq!(back, s, "{text}");
    }
}

/// A section written with the wrong brackets, or a value that is a date-time, is named with
/// what it is and how to write it, not with the type the deserialiser met inside it.
#[test]
fn rejects_sections_of_the_wrong_shape_by_name() {
    let planner = format!("{BASE}\n[[planner]]\nrate_hz = 50.0\n");
    let e = assert_err(&planner, "planner", "an array of tables, expected a table");
    assert!(e.reason.contains("`[planner]`"), "{e}");
    assert_err(
        &replaced("[object]", "[[object]]"),
        "object",
        "expected a table",
    );
    assert_err(
        &format!("{BASE}\n[[sim]]\nphysics_dt_s = 0.001\n"),
        "sim",
        "expected a table",
    );
    assert_err(
        &replaced("[[obstacles]]", "[obstacles]"),
        "obstacles",
        "a table, expected an array of tables",
    );
    // One entry of several written with single brackets is a TOML error of its own (the next
    // `[[robots]]` repeats the key): named as the table, with the same advice.
    let first_single = BASE.replacen("[[robots]]", "[robots]", 1);
    assert!(first_single.contains("[[robots]]"));
    let e = assert_err(&first_single, "robots", "duplicate key");
    assert!(e.reason.contains("write each entry as `[[robots]]`"), "{e}");
    let e = assert_err(
        &format!("{BASE}\n[sim]\nseed = 2\n[sim]\n"),
        "sim",
        "duplicate key",
    );
    assert!(!e.reason.contains("array of tables"), "{e}");
    // A table section written both ways gets the table's form as advice; a quoted header and
    // a trailing comment are the same header.
    let e = assert_err(
        &format!("{BASE}\n[\"planner\"] # tuned\nrate_hz = 50.0\n[[planner]]\n"),
        "planner",
        "duplicate key",
    );
    assert!(e.reason.contains("write it once as `[planner]`"), "{e}");
    // A nested array's continuation line is not a header: an error there is not blamed on a
    // table named after its numbers.
    let e = err(&replaced(
        "radius_m = 0.3",
        "radius_m = 0.3\nmotion = \"waypoints\"\npoints = [\n  [3.0, x],\n]",
    ));
    assert!(!e.key.contains("3.0"), "{e}");
    let e = err(&replaced(
        "radius_m = 0.3",
        "radius_m = 0.3\nmotion = \"waypoints\"\npoints = [\n  [1.0, 2.0]\n  [3.0]\n]",
    ));
    assert!(!e.key.contains("3.0"), "{e}");
    assert_err(
        &format!("planner = \"paper\"\n{BASE}"),
        "planner",
        "a string, expected a table",
    );
    assert_err(
        &replaced("duration_s = 20.0", "duration_s = 1979-05-27T07:32:00Z"),
        "duration_s",
        "a date-time",
    );
    assert_err(
        &replaced("radius_m = 0.3", "radius_m = 0.3\nappears_at = 1979-05-27"),
        "obstacles[0].appears_at",
        "a date-time",
    );
    // Push files too.
    let push = "name = \"p\"\nduration_s = 1.0\n[object]\nsize_m = [0.5, 0.5, 0.4]\nmass_kg = 8.0\nground_friction = 0.4\nstart = [0.0, 0.0, 0.0]\n[pushes]\nface = \"-x\"\n";
    let e = parse_push_str(push, "p.toml").unwrap_err();
    assert_eq!(e.key, "pushes", "{e}");
    assert!(e.reason.contains("`[[pushes]]`"), "{e}");
}

#[test]
fn rejects_a_tick_longer_than_the_horizon_and_a_family_listed_twice() {
    assert_err(
        &format!("{BASE}\n[planner]\nrate_hz = 0.1\n"),
        "planner.rate_hz",
        "longer than horizon_s",
    );
    // A tick as long as the horizon is the slowest accepted.
    let ok = format!("{BASE}\n[planner]\nrate_hz = 0.2\n");
    assert!(parse_scenario_str(&ok, "test.toml").is_ok());
    // The tick the run makes is a whole number of physics steps: 1 / 10 Hz is 16.7 steps of
    // 6 ms, so it ticks every 17 (0.102 s), beyond a 0.1 s horizon.
    let rounded = format!(
        "{BASE}\n[planner]\nrate_hz = 10.0\nhorizon_s = 0.1\ndt_s = 0.05\n[sim]\nphysics_dt_s = 0.006\n"
    );
    assert_err(&rounded, "planner.rate_hz", "17 physics steps");
    let fits = rounded.replace("physics_dt_s = 0.006", "physics_dt_s = 0.005");
    assert!(parse_scenario_str(&fits, "test.toml").is_ok());
    assert_err(
        &format!("{BASE}\n[planner]\nhard = [\"bounds\", \"clf\", \"bounds\"]\n"),
        "planner.hard[2]",
        "\"bounds\" is listed twice",
    );
}

#[test]
fn warns_of_a_simulator_far_slower_than_real_time() {
    let text = format!("{BASE}\n[sim]\nphysics_dt_s = 1e-5\nfriction_grid = 200\n");
    let s = parse_scenario_str(&text, "w.toml").unwrap();
    assert!(
        s.warnings()
            .iter()
            .any(|m| m.starts_with("sim:") && m.contains("10000 times")),
        "{:?}",
        s.warnings()
    );
    // Either alone is about half a second a simulated second: no warning.
    for one in ["physics_dt_s = 1e-5", "friction_grid = 200"] {
        let s = parse_scenario_str(&format!("{BASE}\n[sim]\n{one}\n"), "w.toml").unwrap();
        assert!(!s.warnings().iter().any(|m| m.starts_with("sim:")), "{one}");
    }
}

#[test]
fn warns_of_a_goal_the_start_already_reaches() {
    let text = format!("goal_tolerance_m = 1e300\n{BASE}");
    let s = parse_scenario_str(&text, "w.toml").unwrap();
    assert!(
        s.warnings()
            .iter()
            .any(|m| m.contains("already within goal_tolerance_m")),
        "{:?}",
        s.warnings()
    );
    // The position alone is not enough: the yaw must be within its tolerance too.
    let text = format!(
        "goal_tolerance_m = 1e300\n{}",
        BASE.replace("goal = [3.0, 0.0, 0.0]", "goal = [3.0, 0.0, 1.0]")
    );
    let s = parse_scenario_str(&text, "w.toml").unwrap();
    assert!(!s.warnings().iter().any(|m| m.contains("already within")));
    let s = parse_scenario_str(BASE, "w.toml").unwrap();
    assert!(!s.warnings().iter().any(|m| m.contains("already within")));
}

/// `--set planner.qf[2]=30` on a file that leaves `qf` at its default starts from the default
/// array (what `check` prints), so one entry of a default array can be set or swept.
#[test]
fn an_override_can_index_an_array_left_at_its_default() {
    let set = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
    let s =
        parse_scenario_str_with_overrides(BASE, "test.toml", &set("planner.qf[2]", "30")).unwrap();
    let mut want = PlannerConfig::default().qf;
    want[2] = 30.0;
    assert_eq!(s.planner.qf, want);
    // The same with the table written but the key not.
    let text = format!("{BASE}\n[planner]\nadaptive = true\n");
    let s = parse_scenario_str_with_overrides(&text, "test.toml", &set("planner.gamma_f.2", "60"))
        .unwrap();
    assert_eq!(s.planner.gamma_f, [200.0, 200.0, 60.0]);
    // An index past the default array is still an error naming the override.
    let e = parse_scenario_str_with_overrides(BASE, "test.toml", &set("planner.qf[6]", "1"))
        .unwrap_err();
    assert!(e.reason.contains("out of range"), "{e}");
    // A key with no default array is not invented.
    let e = parse_scenario_str_with_overrides(BASE, "test.toml", &set("planner.nosuch[0]", "1"))
        .unwrap_err();
    assert!(e.reason.contains("no array"), "{e}");
    // Inside an entry of an array of tables: a robot's `d_range_m` left at its default (the
    // whole face, `[-0.25, 0.25]` for this centred 0.5 m face), in both spellings.
    let text = BASE.replace("d_range_m = [-0.2, 0.2]\n", "");
    assert!(!text.contains("d_range_m"));
    let plain = parse_scenario_str(&text, "test.toml").unwrap();
    assert_eq!(plain.robots[0].d_range_m, [-0.25, 0.25]);
    for key in ["robots[0].d_range_m[0]", "robots.0.d_range_m.0"] {
        let s = parse_scenario_str_with_overrides(&text, "test.toml", &set(key, "-0.1")).unwrap();
        assert_eq!(s.robots[0].d_range_m, [-0.1, 0.25], "{key}");
        assert_eq!(s.robots[1].d_range_m, plain.robots[1].d_range_m, "{key}");
    }
    let e =
        parse_scenario_str_with_overrides(&text, "test.toml", &set("robots[2].d_range_m[0]", "0"))
            .unwrap_err();
    assert!(e.reason.contains("out of range"), "{e}");
    // The default it starts from is the one of the file with the overrides before it: a
    // contact origin moved by 0.05 m first moves the default range to [-0.3, 0.2].
    let two = vec![
        ("robots[0].offset_m".to_string(), "0.05".to_string()),
        ("robots[0].d_range_m[0]".to_string(), "-0.1".to_string()),
    ];
    let s = parse_scenario_str_with_overrides(&text, "test.toml", &two).unwrap();
    assert_eq!(s.robots[0].d_range_m, [-0.1, 0.2]);
    // An earlier override that does not validate is named as itself.
    let bad_first = vec![
        ("object.mass_kg".to_string(), "-1".to_string()),
        ("robots[0].d_range_m[0]".to_string(), "-0.1".to_string()),
    ];
    let e = parse_scenario_str_with_overrides(&text, "test.toml", &bad_first).unwrap_err();
    assert_eq!(e.key, "object.mass_kg", "{e}");
}
