//! The planner's CLF and CBFs: values against finite differences of `V` and `B` along simulated
//! trajectories, and their automatic derivatives against finite differences.

use loco_manip_app::b1::b1_layout;
use loco_manip_app::planner::*;
use ocp_core::testing::check_constraint;
use ocp_core::{AutoDiff, ConstraintFn, DynamicsFn, StageContext};

fn params_with_obstacle(
    layout: &PlannerLayout,
    pos: [f64; 2],
    vel: [f64; 2],
    friction: [f64; 3],
) -> Vec<f64> {
    let mut p = vec![0.0; layout.params().len()];
    p[4..7].copy_from_slice(&friction);
    for j in 0..layout.obstacles() {
        ParamLayout::set_obstacle(&mut p, j, [pos[0] + 3.0 * j as f64, pos[1]], vel);
    }
    p
}

/// RK4 of the planner dynamics with a time-varying reference `[q0 + v t, v, 0]`.
fn simulate(
    model: &ObjectModel,
    params: &[f64],
    x0: &[f64],
    u: &[f64],
    xref: impl Fn(f64) -> Vec<f64>,
    h: f64,
    steps: usize,
) -> Vec<Vec<f64>> {
    let dynamics = PlannerDynamics(model.clone());
    let nx = x0.len();
    let mut xs = vec![x0.to_vec()];
    let mut x = x0.to_vec();
    for k in 0..steps {
        let t = k as f64 * h;
        let f = |t: f64, x: &[f64]| {
            let r = xref(t);
            let ctx = StageContext {
                t,
                k: 0,
                dt: h,
                params,
                x_ref: &r,
                u_ref: &[],
                node_flow: None,
            };
            let mut out = vec![0.0; nx];
            dynamics.flow(&ctx, x, u, &mut out);
            out
        };
        let k1 = f(t, &x);
        let x2: Vec<f64> = (0..nx).map(|i| x[i] + 0.5 * h * k1[i]).collect();
        let k2 = f(t + 0.5 * h, &x2);
        let x3: Vec<f64> = (0..nx).map(|i| x[i] + 0.5 * h * k2[i]).collect();
        let k3 = f(t + 0.5 * h, &x3);
        let x4: Vec<f64> = (0..nx).map(|i| x[i] + h * k3[i]).collect();
        let k4 = f(t + h, &x4);
        for i in 0..nx {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        xs.push(x.clone());
    }
    xs
}

const X0: [f64; 8] = [0.3, -0.2, 0.4, 0.5, 0.3, 0.6, 0.05, -0.1];
const U: [f64; 4] = [30.0, 20.0, 0.2, -0.3];

#[test]
fn object_cbf_matches_derivatives_of_b_along_a_trajectory() {
    let layout = b1_layout();
    let model = layout.model.clone();
    let (o0, ov) = ([2.0, 1.5], [-0.3, 0.2]);
    let mut params = params_with_obstacle(&layout, o0, ov, [5.0, 4.0, 1.0]);
    // The obstacle data refer to t0 = -0.8 s (a closed loop's tick time): the prediction is
    // `o0 + ov (t - t0)`, which a prediction that ignored t0 would miss by 0.29 m.
    let t0 = -0.8;
    params[ParamLayout::T0] = t0;
    let xref = |t: f64| vec![0.1 * t, 0.1 * t, 0.0, 0.1, 0.1, 0.0, 0.0, 0.0];
    let h = 1e-3;
    let xs = simulate(&model, &params, &X0, &U, xref, h, 400);
    let (alpha, beta) = (4.0, 3.0);
    let cbf = ObjectCbf {
        model: model.clone(),
        radii: vec![1.0, 1.0],
        alpha,
        beta,
    };
    let b = |k: usize| {
        let t = k as f64 * h;
        let o = [o0[0] + ov[0] * (t - t0), o0[1] + ov[1] * (t - t0)];
        (xs[k][0] - o[0]).hypot(xs[k][1] - o[1]) - 1.0
    };
    for k in [50, 150, 300] {
        let t = k as f64 * h;
        let bdot = (b(k + 1) - b(k - 1)) / (2.0 * h);
        let bddot = (b(k + 1) - 2.0 * b(k) + b(k - 1)) / (h * h);
        let r = xref(t);
        let ctx = StageContext {
            t,
            k: 0,
            dt: 0.1,
            params: &params,
            x_ref: &r,
            u_ref: &[],
            node_flow: None,
        };
        let mut hv = [0.0; 2];
        cbf.constraint(&ctx, &xs[k], &U, &mut hv);
        let expected = bddot + beta * bdot + alpha * b(k);
        assert!(
            (hv[0] - expected).abs() < 1e-4 * (1.0 + expected.abs()),
            "k={k}: h {} vs FD {expected}",
            hv[0]
        );
        // And the barrier is not trivially satisfied: B changes along the path.
        assert!(bdot.abs() > 1e-3);
    }
}

#[test]
fn robot_cbf_matches_derivative_of_b_along_a_trajectory() {
    let layout = b1_layout();
    let model = layout.model.clone();
    let (o0, ov) = ([1.0, -1.2], [0.2, 0.4]);
    let params = params_with_obstacle(&layout, o0, ov, [0.0; 3]);
    let xref = |_t: f64| vec![0.0; 8];
    let h = 1e-3;
    let xs = simulate(&model, &params, &X0, &U, xref, h, 300);
    let alpha = 4.0;
    let cbf = RobotCbf {
        model: model.clone(),
        radii: vec![vec![0.9, 0.9], vec![0.9, 0.9]],
        alpha,
        saturation: 0.0,
    };
    for k in [40, 120, 250] {
        let t = k as f64 * h;
        // B1's robots from BENCHMARKS.md, written out here (not the layout's code):
        // `Rc_i = p + R(theta) (r_o + d_i t - 0.35 n)`; obstacle j at `o0 + (3 j, 0) + ov t`.
        let b = |k: usize, i: usize, j: usize| {
            let t = k as f64 * h;
            let (n, tg, ro) = [
                ([1.0, 0.0], [0.0, 1.0], [-0.25, 0.0]),
                ([0.0, 1.0], [-1.0, 0.0], [0.0, -0.25]),
            ][i];
            let d = xs[k][6 + i];
            let (bx, by) = (
                ro[0] + d * tg[0] - 0.35 * n[0],
                ro[1] + d * tg[1] - 0.35 * n[1],
            );
            let (sn, cs) = xs[k][2].sin_cos();
            let c = [xs[k][0] + cs * bx - sn * by, xs[k][1] + sn * bx + cs * by];
            let o = [o0[0] + 3.0 * j as f64 + ov[0] * t, o0[1] + ov[1] * t];
            (c[0] - o[0]).hypot(c[1] - o[1]) - 0.9
        };
        let r = xref(t);
        let ctx = StageContext {
            t,
            k: 0,
            dt: 0.1,
            params: &params,
            x_ref: &r,
            u_ref: &[],
            node_flow: None,
        };
        let mut hv = [0.0; 4];
        cbf.constraint(&ctx, &xs[k], &U, &mut hv);
        for i in 0..2 {
            for j in 0..2 {
                let bdot = (b(k + 1, i, j) - b(k - 1, i, j)) / (2.0 * h);
                let expected = bdot + alpha * b(k, i, j);
                // Robot-major rows: robot i, obstacle j.
                assert!(
                    (hv[2 * i + j] - expected).abs() < 1e-5 * (1.0 + expected.abs()),
                    "robot {i}, obstacle {j}: {} vs {expected}",
                    hv[2 * i + j]
                );
            }
        }
    }
}

#[test]
fn clf_is_minus_vdot_minus_decay_along_a_trajectory() {
    // With the prediction model as the truth, V = 1/2 s' H s satisfies
    // Vdot = -h_clf - 1/2 s' K_D s exactly (the skew-symmetry of Hdot - 2C).
    let layout = b1_layout();
    let mut model = layout.model.clone();
    model.nominal = loco_manip_app::object::InertialParams::from_physical(6.0, 0.6, [0.05, -0.08]);
    let mut params = params_with_obstacle(&layout, [9.0, 9.0], [0.0, 0.0], [6.0, 3.0, 1.5]);
    // An adapted inertia off the nominal one (deviations of m, I_p, m r_Gx, m r_Gy): the
    // CLF's `Hbar qddot_r + Cbar qdot_r + Y_I Psi_hat_I` is exercised, and `V` is built on the
    // same adapted model as the prediction (a CLF on the nominal inertia fails this test).
    params[ParamLayout::PSI_I..ParamLayout::PSI_I + 4].copy_from_slice(&[0.8, 0.1, 0.03, -0.02]);
    let adapted = model.predicted_inertia(&params);
    assert!((adapted.mass() - model.nominal.mass()).abs() > 0.5);
    let v = [0.2, -0.1, 0.3];
    let q0 = [0.1, 0.05, 0.2];
    let xref = move |t: f64| {
        vec![
            q0[0] + v[0] * t,
            q0[1] + v[1] * t,
            q0[2] + v[2] * t,
            v[0],
            v[1],
            v[2],
            0.0,
            0.0,
        ]
    };
    let h = 1e-3;
    let xs = simulate(&model, &params, &X0, &U, xref, h, 300);
    let k_d = [3.0, 2.0, 1.0];
    let clf = ClfConstraint {
        model: model.clone(),
        k_d,
        yield_to_barriers: None,
    };
    let lyapunov = |k: usize| {
        let t = k as f64 * h;
        let r = xref(t);
        let ctx = StageContext {
            t,
            k: 0,
            dt: 0.1,
            params: &params,
            x_ref: &r,
            u_ref: &[],
            node_flow: None,
        };
        let s = model.tracking(&ctx, &xs[k]).s;
        let hm = loco_manip_app::object::mass_matrix(
            &adapted,
            &loco_manip_app::object::Rotation::new(xs[k][2]),
        );
        let mut value = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                value += 0.5 * s[i] * hm[i][j] * s[j];
            }
        }
        (value, s)
    };
    for k in [30, 150, 280] {
        let t = k as f64 * h;
        let vdot = (lyapunov(k + 1).0 - lyapunov(k - 1).0) / (2.0 * h);
        let s = lyapunov(k).1;
        let decay: f64 = (0..3).map(|i| 0.5 * k_d[i] * s[i] * s[i]).sum();
        let r = xref(t);
        let ctx = StageContext {
            t,
            k: 0,
            dt: 0.1,
            params: &params,
            x_ref: &r,
            u_ref: &[],
            node_flow: None,
        };
        let mut hv = [0.0];
        clf.constraint(&ctx, &xs[k], &U, &mut hv);
        let expected = -vdot - decay;
        assert!(
            (hv[0] - expected).abs() < 1e-4 * (1.0 + expected.abs()),
            "k={k}: h_clf {} vs -Vdot - decay {expected}",
            hv[0]
        );
    }
}

/// The automatic derivatives of the dynamics, the CLF and the object and robot barriers of
/// `model` against central finite differences at `(x, u)`, with the stage reference `r`.
fn check_every_term(model: &ObjectModel, x: &[f64], u: &[f64], r: &[f64]) {
    let layout = b1_layout();
    let params = params_with_obstacle(&layout, [2.0, 1.5], [-0.3, 0.2], [5.0, 4.0, 1.0]);
    let ctx = StageContext {
        t: 0.7,
        k: 3,
        dt: 0.1,
        params: &params,
        x_ref: r,
        u_ref: &[],
        node_flow: None,
    };
    let clf = AutoDiff(ClfConstraint {
        model: model.clone(),
        k_d: [3.0; 3],
        yield_to_barriers: None,
    });
    let ocbf = AutoDiff(ObjectCbf {
        model: model.clone(),
        radii: vec![1.0, 1.0],
        alpha: 4.0,
        beta: 4.0,
    });
    let rcbf = AutoDiff(RobotCbf {
        model: model.clone(),
        radii: vec![vec![0.9, 0.9], vec![0.9, 0.9]],
        alpha: 4.0,
        // Saturated, so that the derivatives of `c tanh(h / c)` are checked as well.
        saturation: 0.5,
    });
    let dynamics = AutoDiff(PlannerDynamics(model.clone()));
    for (name, check) in [
        ("clf", check_constraint(&clf, &ctx, x, u, &[1.0])),
        (
            "object_cbf",
            check_constraint(&ocbf, &ctx, x, u, &[0.7, 1.3]),
        ),
        (
            "robot_cbf",
            check_constraint(&rcbf, &ctx, x, u, &[0.5, 1.0, 1.5, 2.0]),
        ),
        (
            "dynamics",
            ocp_core::testing::check_flow_jacobian(&dynamics, &ctx, x, u),
        ),
    ] {
        assert!(check.passed(1e-5), "{name}: {check:?}");
    }
}

#[test]
fn automatic_derivatives_of_every_term_match_finite_differences() {
    let r = [0.2, 0.1, 0.05, 0.3, 0.3, 0.0, 0.02, -0.01];
    check_every_term(&b1_layout().model, &X0, &U, &r);
}

/// The same with the robots' lag in the model (`planner.contact_lag_s`): 10 states, the
/// sliding speeds after the contact coordinates (tests/contact_lag.rs tests the lag itself).
#[test]
fn automatic_derivatives_with_a_contact_lag_match_finite_differences() {
    let mut model = b1_layout().model;
    model.contact_lag_s = Some(0.25);
    let mut x = X0.to_vec();
    x.extend([0.12, -0.3]);
    let mut r = vec![0.2, 0.1, 0.05, 0.3, 0.3, 0.0, 0.02, -0.01];
    r.extend([0.0, 0.0]);
    check_every_term(&model, &x, &[30.0, 20.0, 0.2, -0.4], &r);
}

#[test]
fn clf_yields_to_the_barriers_node_by_node() {
    use loco_manip_app::planner::model::ClfYield;
    let layout = b1_layout();
    let model = layout.model.clone();
    // One obstacle at the origin of the x axis; object barrier radius 1.0.
    let mut params = vec![0.0; layout.params().len()];
    ParamLayout::set_obstacle(&mut params, 0, [0.0, 0.0], [0.0, 0.0]);
    ParamLayout::set_obstacle(&mut params, 1, [100.0, 100.0], [0.0, 0.0]);
    let y = ClfYield {
        weight: 0.2,
        distance_m: 0.5,
        object_radii: vec![1.0, 1.0],
        robot_radii: vec![vec![0.0, 0.0], vec![0.0, 0.0]],
    };
    let at = |px: f64| {
        let x = [px, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        y.scale(&model, &params, 0.0, &x)
    };
    // Robots stand 0.6 m behind p: their barrier (radius 0) is never the least here.
    assert!((at(3.0) - 1.0).abs() < 1e-12, "far: {}", at(3.0));
    assert!((at(1.25) - 0.6).abs() < 1e-12, "halfway: {}", at(1.25));
    assert!((at(0.9) - 0.2).abs() < 1e-12, "inside: {}", at(0.9));
    // And the constraint applies it as a frozen row scale: its own row is the plain CLF's,
    // the penalised term's row is scaled by exactly that factor.
    let r = vec![1.25, 0.2, 0.0, 0.3, 0.1, 0.0, 0.0, 0.0];
    let ctx = StageContext {
        t: 0.0,
        k: 0,
        dt: 0.1,
        params: &params,
        x_ref: &r,
        u_ref: &[],
        node_flow: None,
    };
    let x = [1.25, 0.0, 0.0, 0.1, 0.2, 0.05, 0.0, 0.0];
    let u = [10.0, 5.0, 0.0, 0.0];
    let plain = ClfConstraint {
        model: model.clone(),
        k_d: [3.0; 3],
        yield_to_barriers: None,
    };
    let yielding = ClfConstraint {
        model: model.clone(),
        k_d: [3.0; 3],
        yield_to_barriers: Some(y.clone()),
    };
    let (mut h0, mut h1) = ([0.0f64], [0.0f64]);
    plain.constraint(&ctx, &x, &u, &mut h0);
    yielding.constraint(&ctx, &x, &u, &mut h1);
    assert!(h0[0] != 0.0);
    assert_eq!(h1, h0);
    let mut s = [0.0];
    assert!(!plain.frozen_row_scales(&ctx, &x, &u, &mut s));
    assert!(yielding.frozen_row_scales(&ctx, &x, &u, &mut s));
    assert!((s[0] - 0.6).abs() < 1e-12, "{s:?}");
    let penalised = ocp_core::SoftConstraint::new(
        AutoDiff(yielding),
        ocp_core::RelaxedBarrier::new(1.0, 0.1).unwrap(),
    );
    let mut h = [0.0];
    penalised.value(&ctx, &x, &u, &mut h, &mut ocp_core::AdScratch::default());
    assert!(
        (h[0] - 0.6 * h0[0]).abs() < 1e-12 * h0[0].abs().max(1.0),
        "{} vs {}",
        h[0],
        h0[0]
    );
}

/// A saturated robot barrier row is `c tanh(h / c)` of the plain row `h`: the same sign (so the
/// same safe set), within `c`, and `h` to first order near zero; its derivatives match finite
/// differences where the saturation is active (rows between -2c and 2c here).
#[test]
fn robot_barriers_saturate_without_changing_their_sign() {
    let layout = b1_layout();
    let model = layout.model.clone();
    let c = 0.5;
    let cbf = |saturation: f64| RobotCbf {
        model: model.clone(),
        radii: vec![vec![0.9, 0.9], vec![0.9, 0.9]],
        alpha: 4.0,
        saturation,
    };
    let (plain, saturated) = (cbf(0.0), cbf(c));
    let mut active = 0;
    // Obstacles placed round the robots, so that the rows range over both signs.
    for (ox, oy) in [(-0.2, -0.9), (-1.0, 0.4), (0.1, -1.1), (-0.5, -0.5)] {
        let params = params_with_obstacle(&layout, [ox, oy], [0.2, -0.1], [5.0, 4.0, 1.0]);
        let ctx = StageContext {
            t: 0.7,
            k: 3,
            dt: 0.1,
            params: &params,
            x_ref: &[],
            u_ref: &[],
            node_flow: None,
        };
        let (mut h, mut hs) = ([0.0; 4], [0.0; 4]);
        plain.constraint(&ctx, &X0, &U, &mut h);
        saturated.constraint(&ctx, &X0, &U, &mut hs);
        for (a, b) in h.iter().zip(&hs) {
            assert!(
                (b - c * (a / c).tanh()).abs() < 1e-12,
                "{b} vs c tanh({a} / c)"
            );
            assert!(
                b.abs() <= c && (a.signum() == b.signum() || *a == 0.0),
                "{a} -> {b}"
            );
            if a.abs() < 2.0 * c {
                active += 1;
            }
        }
        let check = check_constraint(&AutoDiff(cbf(c)), &ctx, &X0, &U, &[0.5, 1.0, 1.5, 2.0]);
        assert!(check.passed(1e-5), "({ox}, {oy}): {check:?}");
    }
    assert!(active >= 4, "only {active} rows where the saturation bends");
    let small: f64 = 1e-4;
    assert!((saturated.saturate(small) - small).abs() < 1e-11);

    // A tick may suspend the saturation through its parameters (away from the goal,
    // `PlannerConfig::robot_cbf_saturation_radius_m`): the rows are then the plain ones.
    let mut params = params_with_obstacle(&layout, [-1.0, 0.4], [0.2, -0.1], [5.0, 4.0, 1.0]);
    params[ParamLayout::SATURATION_OFF] = 1.0;
    let ctx = StageContext {
        t: 0.7,
        k: 3,
        dt: 0.1,
        params: &params,
        x_ref: &[],
        u_ref: &[],
        node_flow: None,
    };
    let (mut h, mut hs) = ([0.0; 4], [0.0; 4]);
    plain.constraint(&ctx, &X0, &U, &mut h);
    saturated.constraint(&ctx, &X0, &U, &mut hs);
    assert_eq!(h, hs);
    assert!(
        h.iter().any(|v| v.abs() > c),
        "{h:?}: no row the saturation would bend"
    );
}
