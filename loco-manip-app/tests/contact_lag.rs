//! The planner's optional model of the robots' lag on their contact points' sliding
//! (`planner.contact_lag_s`, `ObjectModel::contact_lag_s`): the sliding speeds as states that
//! follow the commanded ones through a first-order lag.
//! - the lag states against the closed-form response of a first-order lag to a constant command;
//! - the robot barriers read the lagged speed, not the command;
//! - (the automatic derivatives on the larger state: tests/planner_terms.rs);
//! - the planner's tick starts the speeds from the previous plan, the cost leaves them free,
//!   a closed loop runs with the lag, and the scenario key is validated.

use loco_manip_app::b1::b1_layout;
use loco_manip_app::closed_loop::{planner_layout, run_scenario, RunOptions};
use loco_manip_app::planner::runtime::{ObstacleObservation, Planner, PlannerSolverSettings};
use loco_manip_app::planner::*;
use loco_manip_app::scenario::parse_scenario_str;
use ocp_core::{discrete_step, AutoDiff, ConstraintFn, DiscretizationBuffers, Integrator};
use ocp_core::{DynamicsFn, StageContext};

const TAU: f64 = 0.25;

fn lagged_model() -> ObjectModel {
    let mut model = b1_layout().model;
    model.contact_lag_s = Some(TAU);
    model
}

fn params(obstacles: usize) -> Vec<f64> {
    let mut p = vec![0.0; ParamLayout { obstacles }.len()];
    p[4..7].copy_from_slice(&[5.0, 4.0, 1.0]);
    for j in 0..obstacles {
        ParamLayout::set_obstacle(&mut p, j, [2.0 + 3.0 * j as f64, 1.5], [-0.3, 0.2]);
    }
    p
}

/// `[q, qdot, d_1, d_2, v_1, v_2]`.
const X0: [f64; 10] = [0.3, -0.2, 0.4, 0.5, 0.3, 0.6, 0.05, -0.1, 0.12, -0.3];
/// `[f_1, f_2, commanded speed 1, commanded speed 2]`.
const U: [f64; 4] = [30.0, 20.0, 0.2, -0.4];

#[test]
fn the_state_has_the_sliding_speeds_after_the_contact_coordinates() {
    let model = lagged_model();
    assert_eq!((model.nx(), model.nu()), (10, 4));
    assert_eq!(b1_layout().model.nx(), 8);
    assert_eq!(model.contact_rate(&X0, &U, 1), X0[9]);
    assert_eq!(b1_layout().model.contact_rate(&X0[..8], &U, 1), U[3]);
}

/// With the command held, `v(t) = u + (v0 - u) e^{-t/tau}` and
/// `d(t) = d0 + u t + (v0 - u) tau (1 - e^{-t/tau})`; RK4 at 0.05 s matches both over 1 s.
#[test]
fn the_sliding_speeds_follow_the_command_through_a_first_order_lag() {
    let model = lagged_model();
    let dynamics = AutoDiff(PlannerDynamics(model.clone()));
    let p = params(2);
    let r = vec![0.0; 10];
    let ctx = StageContext {
        t: 0.0,
        k: 0,
        dt: 0.05,
        params: &p,
        x_ref: &r,
        u_ref: &[],
        node_flow: None,
    };
    let mut buffers = DiscretizationBuffers::new(10, 4);
    let mut x = X0.to_vec();
    let mut next = vec![0.0; 10];
    let h = 0.05;
    for k in 0..20 {
        discrete_step(
            &dynamics,
            Integrator::Rk4,
            &ctx.with_time(k as f64 * h),
            h,
            &x,
            &U,
            &mut next,
            &mut buffers,
        );
        x.copy_from_slice(&next);
    }
    for i in 0..2 {
        let (d0, v0, u) = (X0[6 + i], X0[8 + i], U[2 + i]);
        let decay = (-1.0 / TAU).exp();
        let v = u + (v0 - u) * decay;
        let d = d0 + u + (v0 - u) * TAU * (1.0 - decay);
        assert!(
            (x[8 + i] - v).abs() < 1e-6,
            "speed {i}: {} vs {v}",
            x[8 + i]
        );
        assert!(
            (x[6 + i] - d).abs() < 1e-6,
            "contact {i}: {} vs {d}",
            x[6 + i]
        );
    }
    // The flow itself, entry by entry.
    let mut xdot = [0.0; 10];
    PlannerDynamics(model).flow(&ctx, &X0, &U, &mut xdot);
    for i in 0..2 {
        assert_eq!(xdot[6 + i], X0[8 + i]);
        assert!((xdot[8 + i] - (U[2 + i] - X0[8 + i]) / TAU).abs() < 1e-12);
    }
}

/// The robot barrier of a lagged model at `(x, v)` is the plain model's with the command set
/// to the lagged speed `v`: the barrier sees where the robots move, not where they are told to.
#[test]
fn the_robot_barriers_read_the_lagged_speed() {
    let p = params(2);
    let r = vec![0.0; 10];
    let ctx = StageContext {
        t: 0.4,
        k: 2,
        dt: 0.1,
        params: &p,
        x_ref: &r,
        u_ref: &[],
        node_flow: None,
    };
    let cbf = |model: ObjectModel| RobotCbf {
        model,
        radii: vec![vec![0.9, 0.9], vec![0.9, 0.9]],
        alpha: 4.0,
        saturation: 0.0,
    };
    let (mut lagged, mut plain) = ([0.0; 4], [0.0; 4]);
    cbf(lagged_model()).constraint(&ctx, &X0, &U, &mut lagged);
    let u_plain = [U[0], U[1], X0[8], X0[9]];
    cbf(b1_layout().model).constraint(&ctx, &X0[..8], &u_plain, &mut plain);
    assert_eq!(lagged, plain);
    // And the command itself does not enter.
    let mut other = [0.0; 4];
    cbf(lagged_model()).constraint(&ctx, &X0, &[U[0], U[1], 0.9, 0.9], &mut other);
    assert_eq!(lagged, other);
}

/// The planner tests' two pushers and one obstacle, with a contact lag of 0.2 s.
fn scenario_text() -> String {
    include_str!("data/two_pushers_one_obstacle.toml")
        .replace("adaptive = true", "adaptive = true\ncontact_lag_s = 0.2")
}

/// A planner built from a scenario with the key plans with the larger state; each tick's plan
/// starts its sliding speeds where the previous plan had them at that time (they are not
/// measured), and the reference holds zeros for them.
#[test]
fn the_planner_starts_the_sliding_speeds_from_the_previous_plan() {
    let s = parse_scenario_str(&scenario_text(), "lag").expect("valid scenario");
    assert_eq!(s.planner.contact_lag_s, 0.2);
    let layout = planner_layout(&s);
    assert_eq!(layout.model.contact_lag_s, Some(0.2));
    let mut planner = Planner::new(
        s.planner.clone(),
        layout,
        [4.0, 4.0, 0.0],
        [s.goal_tolerance_m, s.goal_tolerance_rad],
        [0.25, 0.25],
        PlannerSolverSettings::default(),
    )
    .expect("planner");
    let obs = [ObstacleObservation {
        position: [2.0, 2.0],
        velocity: [0.0; 2],
    }];
    planner
        .tick(0.0, [0.0; 3], [0.0; 3], &obs)
        .expect("first tick");
    let first = planner.plan().clone();
    assert_eq!(first.states[0].len(), 10);
    // The first plan starts at rest.
    assert_eq!((first.states[0][8], first.states[0][9]), (0.0, 0.0));
    let t = 0.01;
    let mut expected = vec![0.0; 10];
    first.state_at(t, &mut expected).unwrap();
    // The first plan's speeds have left zero by then, so the check below can tell a copy
    // from a restart at rest.
    assert!(expected[8].abs() + expected[9].abs() > 1e-6, "{expected:?}");
    planner
        .tick(t, [0.001, 0.001, 0.0], [0.1, 0.1, 0.0], &obs)
        .expect("second tick");
    let second = planner.plan();
    assert_eq!(second.states[0].as_slice()[8..], expected[8..]);
    // The tracking cost leaves the speeds free (weight 0), whatever their reference.
    let problem = planner.mpc().solver().problem();
    let mut r = vec![1.0; 10];
    problem.reference.interpolate(t + 0.5, &mut r, &mut []);
    assert_eq!(r[8..], [0.0, 0.0]);
    let ctx = StageContext {
        t: t + 0.5,
        k: 5,
        dt: 0.1,
        params: &problem.parameters,
        x_ref: &r,
        u_ref: &[],
        node_flow: None,
    };
    let mut scratch = problem.make_scratch();
    let tracking = problem
        .stage_costs
        .get("tracking")
        .expect("tracking cost")
        .term();
    let at = |v: [f64; 2], scratch: &mut _| {
        let mut x = X0;
        x[8..].copy_from_slice(&v);
        tracking.value(&ctx, &x, &U, scratch)
    };
    let still = at([0.0, 0.0], &mut scratch);
    assert_eq!(still, at([0.7, -0.4], &mut scratch));
    // While the contact coordinates are tracked (the cost sees them).
    let mut x = X0;
    x[6] += 0.1;
    assert_ne!(
        tracking.value(&ctx, &x, &U, &mut scratch),
        tracking.value(&ctx, &X0, &U, &mut scratch)
    );
}

/// A closed loop with the lag: 12 s of the scenario at ideal fidelity run, every tick solves, and
/// the box stays until the friction estimate has grown, then moves. When it breaks free is
/// sensitive to rounding (the robots bump the box at rest, and the trajectories of two builds
/// part within a second): over four builds of sessions 34-36, with and without the lag, its
/// first centimetre came at 6.00-6.53 s, and the path by 12 s was 2.05-2.30 m (by 8 s
/// 0.25-0.44 m, too close to the start to test). So the window asked for is 4.5-7.5 s, and the
/// path by 12 s more than 1.5 m.
#[test]
fn a_closed_loop_runs_with_the_lag() {
    let mut s = parse_scenario_str(&scenario_text(), "lag").expect("valid scenario");
    s.duration_s = 12.0;
    let log = run_scenario(&s, RunOptions::default()).expect("runs");
    assert_eq!(log.summary.planner.failures, 0);
    let start = log.ticks[0].q;
    let breakaway = log
        .ticks
        .iter()
        .find(|t| (t.q[0] - start[0]).hypot(t.q[1] - start[1]) > 0.01)
        .map(|t| t.t);
    assert!(
        breakaway.is_some_and(|t| (4.5..=7.5).contains(&t)),
        "first centimetre at {breakaway:?} s"
    );
    assert!(
        log.summary.path_length_m > 1.5,
        "moved {} m",
        log.summary.path_length_m
    );
}

#[test]
fn the_lag_key_is_validated() {
    let with =
        |v: &str| scenario_text().replace("contact_lag_s = 0.2", &format!("contact_lag_s = {v}"));
    assert!(parse_scenario_str(&with("0.0"), "none").is_ok());
    assert!(parse_scenario_str(&with("0.5"), "half").is_ok());
    // The shortest lag RK4 keeps stable at the default dt_s = 0.1: 0.04 s.
    assert!(parse_scenario_str(&with("0.04"), "shortest").is_ok());
    let hard = with("0.2").replace("adaptive = true", "adaptive = true\nhard = [\"robot_cbf\"]");
    let err = parse_scenario_str(&hard, "hard")
        .expect_err("hard robot CBF")
        .to_string();
    assert!(
        err.contains("planner.contact_lag_s") && err.contains("hard"),
        "{err}"
    );
    for bad in ["-0.1", "0.01", "0.0399", "6.0", "inf"] {
        let err = parse_scenario_str(&with(bad), "bad")
            .expect_err(bad)
            .to_string();
        assert!(err.contains("planner.contact_lag_s"), "{bad}: {err}");
    }
}
