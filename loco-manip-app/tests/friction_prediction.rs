//! How the planner's prediction model uses the adapted friction (`FrictionPrediction`): the
//! paper's regressor on `qdot_ref - lambda q_e` against the rest-damped variant and the one read
//! on the predicted motion, where the reference is at rest and where it moves.

use loco_manip_app::b1::b1_layout;
use loco_manip_app::planner::*;
use ocp_core::{AdScratch, AutoDiff, Dynamics, DynamicsFn, FlowJacobian, StageContext};

/// Friction estimate `[F_x, F_y, M_z]` of the tests (N, N, N m).
const FRICTION: [f64; 3] = [30.0, 30.0, 6.0];
/// B1's nominal mass and yaw inertia about `p`.
const MASS: f64 = 6.0;
const INERTIA: f64 = 1.0;
const SCALE: [f64; 2] = [0.5, 1.5];

fn model(friction: FrictionPrediction) -> ObjectModel {
    let mut m = b1_layout().model;
    m.friction = friction;
    m
}

fn params() -> Vec<f64> {
    let layout = b1_layout();
    let mut p = vec![0.0; layout.params().len()];
    p[ParamLayout::PSI_F..ParamLayout::PSI_F + 3].copy_from_slice(&FRICTION);
    for j in 0..layout.obstacles() {
        ParamLayout::set_obstacle(&mut p, j, [20.0 + 3.0 * j as f64, 20.0], [0.0, 0.0]);
    }
    p
}

/// `[vx, vy, omega]` rates of the flow at `x` with no push, against the reference `r`.
fn acceleration(model: &ObjectModel, x: &[f64], r: &[f64], dt: f64) -> [f64; 3] {
    let params = params();
    let ctx = StageContext {
        t: 0.0,
        k: 0,
        dt,
        params: &params,
        x_ref: r,
        u_ref: &[],
        node_flow: None,
    };
    let mut xdot = vec![0.0; x.len()];
    PlannerDynamics(model.clone()).flow(&ctx, x, &[0.0; 4], &mut xdot);
    [xdot[3], xdot[4], xdot[5]]
}

fn rest_damped() -> FrictionPrediction {
    FrictionPrediction::new(true, false, SCALE)
}

fn on_motion() -> FrictionPrediction {
    FrictionPrediction::new(true, true, SCALE)
}

/// At a reference at rest, an object at rest 2 cm beside it: the paper's regressor reads
/// `qdot_r = -lambda q_e` and its friction pushes the object further off (a negative stiffness);
/// the rest-damped prediction leaves an object at rest at rest.
#[test]
fn at_a_resting_reference_a_displaced_object_stays_put_only_when_rest_damped() {
    let r = [5.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let x = [5.02, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let paper = acceleration(&model(FrictionPrediction::Tracking), &x, &r, 0.1);
    assert!(
        paper[0] > 1.0,
        "the paper's regressor accelerates the object away from the goal: {paper:?}"
    );
    for f in [rest_damped(), on_motion()] {
        let damped = acceleration(&model(f), &x, &r, 0.1);
        assert!(damped.iter().all(|a| a.abs() < 1e-12), "{f:?}: {damped:?}");
    }
}

/// At a reference at rest, a moving object decelerates like a viscous damper of rate
/// `Psi_hat_f / (scale * inertia)`, and where that rate would make RK4 unstable at the stage's
/// `dt` it is capped at `1.5 / dt`.
#[test]
fn at_a_resting_reference_the_prediction_damps_the_velocity() {
    let r = [0.0; 8];
    let x = [0.0, 0.0, 0.0, 0.1, -0.05, 0.2, 0.0, 0.0];
    for f in [rest_damped(), on_motion()] {
        let a = acceleration(&model(f), &x, &r, 0.1);
        let expect = [
            -FRICTION[0] / SCALE[0] / MASS * x[3],
            -FRICTION[1] / SCALE[0] / MASS * x[4],
            -FRICTION[2] / SCALE[1] / INERTIA * x[5],
        ];
        for i in 0..3 {
            assert!((a[i] - expect[i]).abs() < 1e-9, "{i}: {a:?} vs {expect:?}");
        }
        // A long stage: 30 N / (0.5 m/s * 6 kg) = 10 /s exceeds 1.5 / 0.5 s = 3 /s.
        let a = acceleration(&model(f), &x, &r, 0.5);
        assert!((a[0] + 3.0 * x[3]).abs() < 1e-9, "{a:?}");
    }
}

/// While the reference moves at cruise speed the two readings agree to within the damping's
/// weight `1 - w` (0.5 % at 0.5 m/s; measured 0.46 % along x, 0.08 % along y): the adaptive law
/// and the prediction keep the same friction.
#[test]
fn at_cruise_speed_both_readings_agree() {
    let r = [1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0];
    let x = [1.01, 0.02, 0.01, 0.45, 0.01, 0.0, 0.0, 0.0];
    let paper = acceleration(&model(FrictionPrediction::Tracking), &x, &r, 0.1);
    let damped = acceleration(&model(rest_damped()), &x, &r, 0.1);
    // Friction decelerates at about F_x / m = 5 m/s^2 here.
    assert!(paper[0] < -4.0, "{paper:?}");
    for i in 0..2 {
        assert!(
            (paper[i] - damped[i]).abs() < 0.005 * paper[0].abs(),
            "{i}: {paper:?} vs {damped:?}"
        );
    }
}

/// The rest-damped and motion readings' automatic derivatives against finite differences,
/// where the reference moves slowly (both parts of the blend active).
#[test]
fn damped_readings_derivatives_match_finite_differences() {
    let params = params();
    let r = [0.2, 0.1, 0.05, 0.03, -0.02, 0.04, 0.02, -0.01];
    let ctx = StageContext {
        t: 0.7,
        k: 3,
        dt: 0.1,
        params: &params,
        x_ref: &r,
        u_ref: &[],
        node_flow: None,
    };
    let x = [0.25, 0.08, 0.1, 0.05, 0.02, -0.1, 0.05, -0.1];
    let u = [30.0, 20.0, 0.2, -0.3];
    for f in [rest_damped(), on_motion()] {
        let dynamics = AutoDiff(PlannerDynamics(model(f)));
        let check = ocp_core::testing::check_flow_jacobian(&dynamics, &ctx, &x, &u);
        assert!(check.passed(1e-5), "{f:?}: {check:?}");
    }
}

/// A reference moving along `+x` at cruise speed, an object at rest 2 cm to its side: read on
/// `qdot_ref - lambda q_e`, the friction pushes the object further off across the path (the
/// negative stiffness that made the Fig. 10 plans diverge); read on the predicted motion, no
/// force acts across the path, and the push needed along it is the friction magnitude.
#[test]
fn beside_a_moving_reference_only_the_motion_reading_has_no_lateral_push() {
    let r = [1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0];
    let x = [1.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    for f in [FrictionPrediction::Tracking, rest_damped()] {
        let a = acceleration(&model(f), &x, &r, 0.1);
        // F lambda q_e / |v_ref| / m = 30 * 3 * 0.02 / 0.5 / 6 = 0.6 m/s^2, away from the path.
        assert!(a[1] > 0.5, "{f:?}: {a:?}");
    }
    let a = acceleration(&model(on_motion()), &x, &r, 0.1);
    assert!(a[1].abs() < 1e-12, "{a:?}");
    assert!(
        (a[0] + FRICTION[0] / MASS).abs() < 0.01 * FRICTION[0] / MASS,
        "{a:?}"
    );
}

/// Read on the predicted motion, the friction does not depend on the object's position at all
/// (zero stiffness), and its velocity Jacobian is a damping: the symmetric part of
/// `d qddot / d qdot` (translational block) is negative semi-definite, at random states around a
/// moving reference.
#[test]
fn the_motion_reading_has_no_stiffness_and_damps() {
    let params = params();
    let r = [0.4, -0.1, 0.1, 0.45, 0.1, 0.0, 0.0, 0.0];
    let dynamics = AutoDiff(PlannerDynamics(model(on_motion())));
    let mut seed = 7u64;
    let mut rand = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for _ in 0..20 {
        let x: Vec<f64> = (0..8)
            .map(|i| r[i] + if i < 6 { 0.4 * rand() } else { 0.1 * rand() })
            .collect();
        let ctx = StageContext {
            t: 0.0,
            k: 0,
            dt: 0.1,
            params: &params,
            x_ref: &r,
            u_ref: &[],
            node_flow: None,
        };
        let mut out = FlowJacobian::zeros(8, 4);
        let mut scratch = AdScratch::for_sizes(12, 8, 40);
        dynamics.flow_jacobian(&ctx, &x, &[0.0; 4], &mut out, &mut scratch);
        let jx = &out.dfdx;
        for row in 3..5 {
            for col in 0..2 {
                assert!(
                    jx[(row, col)].abs() < 1e-12,
                    "stiffness {row},{col}: {}",
                    jx[(row, col)]
                );
            }
        }
        let (a, b, c) = (jx[(3, 3)], 0.5 * (jx[(3, 4)] + jx[(4, 3)]), jx[(4, 4)]);
        assert!(
            a <= 1e-12 && c <= 1e-12 && a * c - b * b >= -1e-9,
            "{a} {b} {c} at {x:?}"
        );
    }
}
