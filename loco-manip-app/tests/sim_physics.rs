//! The simulator's physics against analytic facts (SPEC 5): sliding friction, stick below
//! breakaway, the friction moment of a spinning box, turning only off the line through the
//! COM, deceleration to rest, obstacle push-back and the open-loop push driver.

use loco_manip_app::robots::Face;
use loco_manip_app::sim::body::{
    wrench_about_p, AppliedForce, BodySettings, ObjectBody, ObjectProperties,
};
use loco_manip_app::sim::contact::{object_obstacle_push_back, ContactSettings};
use loco_manip_app::sim::friction::{FrictionPatch, PressureModel, DEFAULT_GRID_CELLS};
use loco_manip_app::sim::obstacles::Obstacle;
use loco_manip_app::sim::push::{simulate_pushes, Push};

const G: f64 = 9.81;
const DT: f64 = 1e-3;
const MU: f64 = 0.4;
const MASS: f64 = 8.0;
/// (sqrt 2 + ln(1 + sqrt 2)) / 6: mean distance from the centre of a unit square.
const SPIN_UNIFORM: f64 = 0.382_597_858_232_106;

const MODELS: [PressureModel; 3] = [
    PressureModel::Balanced,
    PressureModel::Uniform,
    PressureModel::Corners,
];

fn box_props(pressure: PressureModel) -> ObjectProperties {
    ObjectProperties {
        pressure,
        ..ObjectProperties::uniform_box([0.5, 0.5, 0.4], MASS, MU)
    }
}

fn body(props: ObjectProperties) -> ObjectBody {
    ObjectBody::new(props, [0.0, 0.0, 0.0], BodySettings::default()).unwrap()
}

/// A force fixed in the body frame along `dir_body` at `point_body`, at the current yaw.
fn body_force(b: &ObjectBody, point_body: [f64; 2], dir_body: [f64; 2], f: f64) -> AppliedForce {
    let (s, c) = b.q()[2].sin_cos();
    AppliedForce {
        point_body,
        force_world: [
            f * (c * dir_body[0] - s * dir_body[1]),
            f * (s * dir_body[0] + c * dir_body[1]),
        ],
    }
}

#[test]
fn push_above_breakaway_through_com_accelerates_at_f_over_m_minus_mu_g() {
    let f = 50.0; // > mu m g = 31.4 N
    let expected = f / MASS - MU * G; // 2.326 m/s^2
    for model in MODELS {
        let mut b = body(box_props(model));
        for _ in 0..1000 {
            let push = body_force(&b, [-0.25, 0.0], [1.0, 0.0], f);
            b.step(DT, &[push], [0.0; 3]);
        }
        let v = b.qdot();
        let rel = (v[0] - expected) / expected;
        eprintln!(
            "{model:?}: v(1 s) = {:.6} m/s, expected {expected:.6}, rel {rel:.2e}",
            v[0]
        );
        // Sliding friction is constant once the box moves: the step's velocity is exact up to
        // the friction's smoothing at breakaway (measured 2.6e-10 relative).
        assert!(rel.abs() < 1e-6, "{model:?}: v = {v:?}");
        assert!(v[1].abs() < 1e-9 && v[2].abs() < 1e-9, "{model:?}: {v:?}");
        // Semi-implicit Euler: v_k = k a dt, so x(N dt) = a dt^2 N (N + 1) / 2
        // = a t^2 / 2 + a t dt / 2.
        let x = b.q()[0];
        let x_expected = 0.5 * expected + 0.5 * expected * DT;
        assert!(
            (x - x_expected).abs() < 1e-6,
            "{model:?}: x = {x}, expected {x_expected}"
        );
    }
}

#[test]
fn push_below_breakaway_holds_the_box_without_creep_or_chatter() {
    for model in MODELS {
        // Through the COM at 90 % of mu m g, and an off-centre push of 10 N.
        for (point, f) in [([-0.25, 0.0], 0.9 * MU * MASS * G), ([-0.25, 0.2], 10.0)] {
            let mut b = body(box_props(model));
            let mut moving_steps = 0;
            let mut max_iterations = 0;
            for _ in 0..3000 {
                let push = body_force(&b, point, [1.0, 0.0], f);
                b.step(DT, &[push], [0.0; 3]);
                if b.qdot() != [0.0; 3] {
                    moving_steps += 1;
                }
                max_iterations = max_iterations.max(b.last_solve().iterations);
            }
            let q = b.q();
            let disp = q[0].hypot(q[1]);
            eprintln!(
                "{model:?} F = {f:.1} N at {point:?}: displacement {disp:.1e} m, yaw {:.1e}, \
                 steps with non-zero velocity {moving_steps}, Newton iterations <= {max_iterations}",
                q[2]
            );
            assert!(disp < 1e-4 && q[2].abs() < 1e-4, "{model:?}: {q:?}");
            assert_eq!(moving_steps, 0, "{model:?}: creep or chatter");
            // Friction balances the push exactly.
            let fr = b.last_friction_wrench();
            assert!((fr[0] + f).abs() < 1e-9 * f, "{fr:?}");
        }
    }
}

#[test]
fn friction_moment_of_a_spinning_square() {
    let a = 0.5;
    let load = MASS * G;
    for (model, coefficient) in [
        (PressureModel::Uniform, SPIN_UNIFORM),
        (PressureModel::Corners, 1.0 / 2f64.sqrt()),
    ] {
        let patch = FrictionPatch::new([a, a], DEFAULT_GRID_CELLS, model, MU, load).unwrap();
        let exact = MU * load * coefficient * a;
        let w = patch.wrench([0.0, 0.0, 1.5]);
        let rel = (-w[2] - exact) / exact;
        eprintln!(
            "{model:?}: spinning moment {:.6} N m, analytic {exact:.6}, rel {rel:.2e}",
            -w[2]
        );
        assert!(rel.abs() < 0.005, "{model:?}: {rel}");
        assert!(w[0].abs() < 1e-9 && w[1].abs() < 1e-9);
    }
    // Through the body: the same number in the world frame at any yaw.
    let mut b = body(box_props(PressureModel::Uniform));
    b.set_state([1.0, 2.0, 0.7], [0.0, 0.0, 0.0]);
    let w = b.friction_wrench_for_twist([0.0, 0.0, -2.0]);
    let exact = MU * load * SPIN_UNIFORM * a;
    assert!(((w[2] - exact) / exact).abs() < 0.005, "{w:?}");
    // A spin above the friction capacity decelerates at that moment over I_p.
    let i_p = b.properties().inertia_about_p();
    b.set_state([0.0, 0.0, 0.0], [0.0, 0.0, 3.0]);
    b.step(DT, &[], [0.0; 3]);
    let alpha = (b.qdot()[2] - 3.0) / DT;
    let expected = -w[2] / i_p;
    assert!(
        ((alpha - expected) / expected).abs() < 1e-3,
        "{alpha} {expected}"
    );
}

#[test]
fn push_through_the_com_does_not_turn_one_off_it_does() {
    // Centred COM, all pressure models.
    for model in MODELS {
        let mut b = body(box_props(model));
        for _ in 0..2000 {
            let push = body_force(&b, [-0.25, 0.0], [1.0, 0.0], 50.0);
            b.step(DT, &[push], [0.0; 3]);
        }
        assert!(b.q()[2].abs() < 1e-9, "{model:?}: {:?}", b.q());
        let mut b = body(box_props(model));
        for _ in 0..2000 {
            let push = body_force(&b, [-0.25, 0.15], [1.0, 0.0], 50.0);
            b.step(DT, &[push], [0.0; 3]);
        }
        // The push at +y of the COM along +x has a negative moment: the box turns clockwise.
        eprintln!("{model:?}: yaw after 2 s off-centre {:.4} rad", b.q()[2]);
        assert!(b.q()[2] < -0.05, "{model:?}: {:?}", b.q());
    }
    // Offset COM, balanced pressure (its centre under the COM): a push on the line through
    // the COM does not turn the box, the same push through the footprint centre does.
    let props = ObjectProperties {
        com_offset_m: [0.05, 0.1],
        ..box_props(PressureModel::Balanced)
    };
    let mut through_com = body(props);
    let mut through_p = body(props);
    for _ in 0..2000 {
        let f = body_force(&through_com, [-0.25, 0.1], [1.0, 0.0], 50.0);
        through_com.step(DT, &[f], [0.0; 3]);
        let f = body_force(&through_p, [-0.25, 0.0], [1.0, 0.0], 50.0);
        through_p.step(DT, &[f], [0.0; 3]);
    }
    eprintln!(
        "offset COM: yaw through COM {:.2e} rad, through p {:.4} rad",
        through_com.q()[2],
        through_p.q()[2]
    );
    assert!(through_com.q()[2].abs() < 1e-6, "{:?}", through_com.q());
    assert!(through_p.q()[2] > 0.05, "{:?}", through_p.q());
}

#[test]
fn sliding_box_decelerates_at_mu_g_stops_and_stays_stopped() {
    for model in MODELS {
        let v0 = 1.0;
        let dir = [0.6, 0.8];
        let mut b = body(box_props(model));
        b.set_state([0.0, 0.0, 0.3], [v0 * dir[0], v0 * dir[1], 0.0]);
        let mut energy = b.kinetic_energy();
        let mut stop_time = None;
        for k in 1..=2000 {
            b.step(DT, &[], [0.0; 3]);
            let e = b.kinetic_energy();
            assert!(e <= energy + 1e-12, "energy grew at step {k}");
            energy = e;
            if k == 100 {
                let v = b.qdot();
                let speed = v[0].hypot(v[1]);
                let expected = v0 - MU * G * 0.1;
                assert!(
                    (speed - expected).abs() < 1e-6,
                    "{model:?}: {speed} vs {expected}"
                );
                assert!(v[2].abs() < 1e-9);
            }
            if stop_time.is_none() && b.qdot() == [0.0; 3] {
                stop_time = Some(k as f64 * DT);
            }
            if let Some(ts) = stop_time {
                assert_eq!(b.qdot(), [0.0; 3], "{model:?}: moved again after {ts} s");
            }
        }
        let ts = stop_time.expect("stops");
        let q = b.q();
        let dist = q[0].hypot(q[1]);
        let (ts_exact, d_exact) = (v0 / (MU * G), v0 * v0 / (2.0 * MU * G));
        eprintln!(
            "{model:?}: stop at {ts:.3} s (analytic {ts_exact:.4}), distance {dist:.5} m \
             (analytic {d_exact:.5})"
        );
        assert!((ts - ts_exact).abs() <= 2.0 * DT);
        assert!((dist - d_exact).abs() < 0.01 * d_exact);
        assert!(
            (q[1] / q[0] - dir[1] / dir[0]).abs() < 1e-9,
            "straight line"
        );
        assert!((q[2] - 0.3).abs() < 1e-12);
    }
}

#[test]
fn spinning_and_sliding_box_loses_energy_and_stops() {
    let props = ObjectProperties {
        com_offset_m: [0.08, -0.05],
        ..box_props(PressureModel::Balanced)
    };
    let mut b = body(props);
    b.set_state([0.0, 0.0, 0.0], [0.8, -0.3, 4.0]);
    let mut energy = b.kinetic_energy();
    let mut max_iterations = 0;
    for k in 0..1500 {
        b.step(DT, &[], [0.0; 3]);
        let e = b.kinetic_energy();
        assert!(
            e <= energy + 1e-9,
            "energy grew at step {k}: {energy} -> {e}"
        );
        energy = e;
        max_iterations = max_iterations.max(b.last_solve().iterations);
    }
    eprintln!(
        "spin and slide: stopped {:?}, Newton iterations <= {max_iterations}",
        b.qdot()
    );
    assert_eq!(b.qdot(), [0.0; 3]);
    assert!(max_iterations < 60);
}

#[test]
fn hdot_minus_two_c_is_skew_symmetric() {
    let props = ObjectProperties {
        com_offset_m: [0.07, -0.12],
        ..box_props(PressureModel::Balanced)
    };
    for (yaw, omega) in [(0.3, 1.7), (-2.0, -0.4), (1.1, 3.0)] {
        let h = 1e-6;
        let hp = props.mass_matrix(yaw + h);
        let hm = props.mass_matrix(yaw - h);
        let c = props.coriolis_matrix(yaw, omega);
        let mut s = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] = (hp[i][j] - hm[i][j]) / (2.0 * h) * omega - 2.0 * c[i][j];
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                assert!((s[i][j] + s[j][i]).abs() < 1e-6, "{s:?}");
            }
        }
    }
}

#[test]
fn wrench_about_p_sums_forces_and_moments() {
    let q = [1.0, 2.0, std::f64::consts::FRAC_PI_2];
    let applied = [
        AppliedForce {
            point_body: [0.5, 0.0], // world offset (0, 0.5)
            force_world: [2.0, 0.0],
        },
        AppliedForce {
            point_body: [0.0, -0.5], // world offset (0.5, 0)
            force_world: [0.0, 3.0],
        },
    ];
    let w = wrench_about_p(q, &applied);
    assert!((w[0] - 2.0).abs() < 1e-12 && (w[1] - 3.0).abs() < 1e-12);
    assert!((w[2] - (-1.0 + 1.5)).abs() < 1e-12, "{w:?}");
}

#[test]
fn obstacle_pushes_the_box_back_with_small_penetration() {
    // An 8 kg box meets a fixed obstacle at 1 m/s (its +x face at x = 0.25 touches the circle
    // of radius 0.3 at x = 0.55 at t = 0), with ground friction and without.
    for mu in [MU, 0.0] {
        let props = ObjectProperties {
            friction: mu,
            ..box_props(PressureModel::Balanced)
        };
        let mut b = body(props);
        b.set_state([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        let obstacle = Obstacle::fixed([0.55, 0.0], 0.3);
        let settings = ContactSettings::default();
        let (mut max_depth, mut steps_in_contact, mut t) = (0.0f64, 0, 0.0);
        for _ in 0..1000 {
            let contact = object_obstacle_push_back(&b, &obstacle, t, &settings);
            let mut applied = Vec::new();
            if let Some(c) = contact {
                steps_in_contact += 1;
                max_depth = max_depth.max(c.depth);
                assert!(
                    c.force_world[0] <= 0.0 && c.force_world[1].abs() <= 1e-9,
                    "pushes back: {c:?}"
                );
                applied.push(c.applied_on(b.q()));
            }
            b.step(DT, &applied, [0.0; 3]);
            t += DT;
            assert!(b.q().iter().all(|v| v.is_finite()));
        }
        let (q, v) = (b.q(), b.qdot());
        eprintln!(
            "obstacle, mu = {mu}: max penetration {max_depth:.4} m, {steps_in_contact} steps in \
             contact, final x {:.4} m, vx {:.4} m/s",
            q[0], v[0]
        );
        assert!(steps_in_contact > 5);
        assert!(max_depth < 0.03, "{max_depth}");
        // Pushed back, never through; head-on, so no turning.
        assert!(
            q[0] < 0.0 + 0.01 && q[2].abs() < 1e-9 && q[1].abs() < 1e-12,
            "{q:?}"
        );
        if mu > 0.0 {
            assert_eq!(v, [0.0; 3], "comes to rest");
        } else {
            // Frictionless: bounces off more slowly than it came (the damper), clear of it.
            assert!(v[0] < 0.0 && v[0] > -1.0, "{v:?}");
            assert!(object_obstacle_push_back(&b, &obstacle, t, &settings).is_none());
        }
    }
}

#[test]
fn simulate_pushes_samples_at_100_hz_and_matches_the_analytic_motion() {
    let props = box_props(PressureModel::Balanced);
    let pushes = [Push {
        face: Face::MinusX,
        offset_m: 0.0,
        force_n: 50.0,
        start_s: 0.5,
        end_s: 1.5,
    }];
    let samples = simulate_pushes(&props, [0.0, 0.0, 0.0], &pushes, 3.0, DT).unwrap();
    assert_eq!(samples.len(), 301);
    for (k, s) in samples.iter().enumerate() {
        assert!((s.t - k as f64 * 0.01).abs() < 1e-12);
        assert!((s.com_x - s.x).abs() < 1e-12 && (s.com_y - s.y).abs() < 1e-12);
    }
    // At rest before the push; accelerating at F/m - mu g for 1 s; braking at mu g after.
    assert_eq!(samples[50].x, 0.0);
    let a = 50.0 / MASS - MU * G;
    let v_end = a * 1.0;
    let at = |t: f64| samples[(t * 100.0).round() as usize];
    assert!((at(1.5).vx - v_end).abs() < 0.01 * v_end, "{:?}", at(1.5));
    let t_stop = 1.5 + v_end / (MU * G);
    let x_stop = 0.5 * a + v_end * v_end / (2.0 * MU * G);
    let last = samples.last().unwrap();
    assert!(t_stop < 3.0 && last.vx == 0.0);
    assert!(
        (last.x - x_stop).abs() < 0.01 * x_stop,
        "{} vs {x_stop}",
        last.x
    );
    // A push off the face centre turns the box; the COM column follows the offset COM.
    let props = ObjectProperties {
        com_offset_m: [0.1, 0.0],
        ..props
    };
    let pushes = [Push {
        offset_m: 0.15,
        start_s: 0.0,
        ..pushes[0]
    }];
    let samples = simulate_pushes(&props, [0.0, 0.0, 0.0], &pushes, 1.0, DT).unwrap();
    let s = samples.last().unwrap();
    assert!(s.yaw < -0.01, "{s:?}");
    assert!((s.com_x - (s.x + 0.1 * s.yaw.cos())).abs() < 1e-12);
    assert!((s.com_y - (s.y + 0.1 * s.yaw.sin())).abs() < 1e-12);
}

/// A long push on frictionless ground is plain `v = F t / m` however fast it gets; a push that
/// spins the object faster than one physics step can follow stops as diverged.
#[test]
fn fast_sliding_is_simulated_and_unresolved_spin_is_refused() {
    let props = ObjectProperties::uniform_box([0.5, 0.5, 0.4], MASS, 0.0);
    let pushes = [Push {
        face: Face::MinusX,
        offset_m: 0.0,
        force_n: 50.0,
        start_s: 0.0,
        end_s: 10.0,
    }];
    let samples = simulate_pushes(&props, [0.0, 0.0, 0.0], &pushes, 10.0, DT).unwrap();
    let last = samples.last().unwrap();
    let v = 50.0 * 10.0 / MASS;
    assert!(v > 50.0, "beyond the closed loop's divergence speed");
    assert!((last.vx - v).abs() < 1e-9 * v, "{} vs {v}", last.vx);
    // (the position to the step's order: 1e-4 of it at 1 ms steps over 10 s)
    assert!(
        (last.x - 0.5 * v * 10.0).abs() < 2e-4 * last.x,
        "{}",
        last.x
    );
    // 100 kN off the centre of a 0.1 kg box: thousands of radians a second within a step.
    let light = ObjectProperties::uniform_box([0.5, 0.5, 0.4], 0.1, MU);
    let flung = [Push {
        offset_m: 0.2,
        force_n: 1e5,
        ..pushes[0]
    }];
    match simulate_pushes(&light, [0.0; 3], &flung, 1.0, DT) {
        Err(e @ loco_manip_app::sim::SimError::Diverged { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("pushes.force_n") && msg.contains("rad/s"),
                "{msg}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut p = box_props(PressureModel::Balanced);
    p.mass_kg = -1.0;
    assert!(ObjectBody::new(p, [0.0; 3], BodySettings::default()).is_err());
    let mut p = box_props(PressureModel::Balanced);
    p.friction = f64::NAN;
    assert!(ObjectBody::new(p, [0.0; 3], BodySettings::default()).is_err());
    let mut p = box_props(PressureModel::Balanced);
    p.com_offset_m = [0.3, 0.0];
    assert!(ObjectBody::new(p, [0.0; 3], BodySettings::default()).is_err());
    let settings = BodySettings {
        grid_cells: [0, 10],
        ..BodySettings::default()
    };
    assert!(ObjectBody::new(box_props(PressureModel::Uniform), [0.0; 3], settings).is_err());
    let push = Push {
        face: Face::PlusY,
        offset_m: 0.3, // beyond the 0.25 half face
        force_n: 10.0,
        start_s: 0.0,
        end_s: 1.0,
    };
    assert!(simulate_pushes(
        &box_props(PressureModel::Uniform),
        [0.0; 3],
        &[push],
        1.0,
        DT
    )
    .is_err());
}
