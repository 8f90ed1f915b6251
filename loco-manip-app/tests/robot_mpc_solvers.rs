//! The Riccati interior-point force solver against Clarabel (condensed) on Q1 and on randomised
//! variants: same objective, forces and active set, feasible forces, no worse than a feasible
//! reference point; errors (never NaN) on bad input; no allocation after set-up.

use loco_manip_app::controller::qp::foot_rows;
use loco_manip_app::controller::srb::{FEET, GRAVITY_STATE, PUSH_STATE};
use loco_manip_app::controller::{
    default_force_solver, ClarabelCondensed, ForceSolver, LocoMpcProblem, LocoMpcSettings,
    MpcError, RiccatiIpmQp, DEFAULT_QP_TOLERANCE,
};
use loco_manip_app::q1::q1_problem;
use ocp_core::alloc_count::{count_allocations, CountingAllocator};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

type Forces = Vec<[[f64; 3]; FEET]>;

/// Relative objective agreement between the two interior-point solvers (both stop at 1e-8
/// relative residuals; the objective is flat to second order there). Largest seen over the
/// cases below: 3.2e-7.
const OBJ_TOL: f64 = 1e-6;
/// Force agreement (N). The objective is nearly flat along internal forces (feet pushing
/// against each other cost only `alpha |f|^2`, curvature `2 alpha = 8e-5`), so a 1e-8
/// stationarity tolerance leaves forces uncertain to ~1e-3..1e-2 N in both solvers (largest
/// difference seen: 1.0e-2 N on forces of ~100 N).
const FORCE_TOL: f64 = 2e-2;
/// Largest constraint violation of the returned forces (N).
const VIOL_TOL: f64 = 1e-7;

/// Largest `|a - b|` over the stance forces.
fn force_diff(p: &LocoMpcProblem, a: &Forces, b: &Forces) -> f64 {
    let mut d: f64 = 0.0;
    for (ak, bk) in a.iter().zip(b).take(p.contact.len()) {
        for (af, bf) in ak.iter().zip(bk) {
            for c in 0..3 {
                d = d.max((af[c] - bf[c]).abs());
            }
        }
    }
    d
}

/// Whether each row `G f <= h` of every stance foot is active (slack below `tol`).
fn active_rows(s: &LocoMpcSettings, p: &LocoMpcProblem, f: &Forces, tol: f64) -> Vec<bool> {
    let (g, h) = foot_rows(s.mu, s.f_max_n);
    let mut out = Vec::new();
    for (contact, fk) in p.contact.iter().zip(f) {
        for (stance, ff) in contact.iter().zip(fk) {
            if !stance {
                continue;
            }
            for (row, hr) in g.iter().zip(h) {
                let v: f64 = (0..3).map(|c| row[c] * ff[c]).sum();
                out.push(hr - v <= tol);
            }
        }
    }
    out
}

/// Weight and push split evenly over the stance feet: a feasible point (friction permitting).
fn even_split(s: &LocoMpcSettings, p: &LocoMpcProblem) -> Forces {
    let m = p.model.mass_kg;
    let mut out = vec![[[0.0; 3]; FEET]; p.contact.len()];
    for (k, c) in p.contact.iter().enumerate() {
        let n = c.iter().filter(|x| **x).count() as f64;
        let fz = (-p.x0[GRAVITY_STATE] * m / n).min(s.f_max_n);
        let mut fx = -p.x0[PUSH_STATE] * m / n;
        let mut fy = -p.x0[PUSH_STATE + 1] * m / n;
        fx = fx.clamp(-s.mu * fz, s.mu * fz);
        fy = fy.clamp(-s.mu * fz, s.mu * fz);
        for foot in 0..FEET {
            if c[foot] {
                out[k][foot] = [fx, fy, fz];
            }
        }
    }
    out
}

/// Solves with both and checks every agreement; returns the IPM's iterations.
fn compare(s: &LocoMpcSettings, p: &LocoMpcProblem, what: &str) -> u32 {
    let mut fi = vec![[[0.0; 3]; FEET]; s.horizon];
    let mut fc = fi.clone();
    let mut ipm = RiccatiIpmQp::new(s.horizon);
    let mut cl = ClarabelCondensed::new(s.horizon);
    let ii = ipm
        .solve(s, p, &mut fi)
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    let ic = cl
        .solve(s, p, &mut fc)
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    let ji = p.objective(s, &fi);
    let jc = p.objective(s, &fc);
    assert!(ii.objective.is_finite() && ji.is_finite(), "{what}");
    // The reported objective is J of the returned forces.
    assert!(
        (ii.objective - ji).abs() <= 1e-9 * ji.abs().max(1.0),
        "{what}: reported {} vs J(forces) {ji}",
        ii.objective
    );
    assert!(
        (ji - jc).abs() <= OBJ_TOL * jc.abs().max(1.0),
        "{what}: IPM J {ji} vs Clarabel {jc} (reported {})",
        ic.objective
    );
    let df = force_diff(p, &fi, &fc);
    assert!(df <= FORCE_TOL, "{what}: forces differ by {df} N");
    let viol = p.constraint_violation(s, &fi);
    assert!(viol <= VIOL_TOL, "{what}: IPM violation {viol}");
    // Active sets: every row clearly active in one (slack < 1e-4 N) is active in the other
    // within the force tolerance.
    let ai = active_rows(s, p, &fi, 1e-4);
    let ac = active_rows(s, p, &fc, 1e-4);
    let ai_wide = active_rows(s, p, &fi, 2.0 * FORCE_TOL);
    let ac_wide = active_rows(s, p, &fc, 2.0 * FORCE_TOL);
    for r in 0..ai.len() {
        assert!(
            (!ai[r] || ac_wide[r]) && (!ac[r] || ai_wide[r]),
            "{what}: active sets differ at row {r}"
        );
    }
    let reference = even_split(s, p);
    if p.constraint_violation(s, &reference) <= 1e-9 {
        let jr = p.objective(s, &reference);
        assert!(
            ji <= jr + 1e-9 * jr.abs().max(1.0),
            "{what}: IPM {ji} worse than the even split {jr}"
        );
    }
    ii.iterations
}

#[test]
fn q1_matches_clarabel() {
    let (s, p) = q1_problem();
    compare(&s, &p, "Q1");
    let mut f = vec![[[0.0; 3]; FEET]; s.horizon];
    let info = RiccatiIpmQp::new(s.horizon).solve(&s, &p, &mut f).unwrap();
    // BENCHMARKS Q1: J = 7.037470009.
    assert!(
        (info.objective - 7.037470009).abs() < 1e-6,
        "{}",
        info.objective
    );
}

fn gait(rng: &mut StdRng, horizon: usize) -> (Vec<[bool; FEET]>, &'static str) {
    let phase = rng.random_range(0..horizon);
    match rng.random_range(0..3) {
        0 => (vec![[true; FEET]; horizon], "stand"),
        1 => {
            let table = (0..horizon)
                .map(|k| {
                    let first = ((k + phase) / 5) % 2 == 0;
                    [first, !first, !first, first]
                })
                .collect();
            (table, "trot")
        }
        _ => {
            // One foot in swing at a time (FR, RL, FL, RR), three in stance.
            let order = [0, 3, 1, 2];
            let table = (0..horizon)
                .map(|k| {
                    let mut c = [true; FEET];
                    c[order[((k + phase) / 3) % 4]] = false;
                    c
                })
                .collect();
            (table, "walk")
        }
    }
}

fn random_case(rng: &mut StdRng) -> (LocoMpcSettings, LocoMpcProblem, String) {
    let (mut s, mut p) = q1_problem();
    s.mu = rng.random_range(0.2..0.8);
    for i in 0..12 {
        p.x0[i] += rng.random_range(-0.05..0.05);
    }
    for i in 6..12 {
        p.x0[i] += rng.random_range(-0.3..0.3);
    }
    let push = rng.random_range(0.0..60.0);
    let dir: f64 = rng.random_range(-0.6..0.6);
    p.x0[PUSH_STATE] = -push * dir.cos() / p.model.mass_kg;
    p.x0[PUSH_STATE + 1] = -push * dir.sin() / p.model.mass_kg;
    p.yaw = rng.random_range(-3.0..3.0);
    p.x0[2] = p.yaw;
    let (c, name) = gait(rng, s.horizon);
    p.contact = c;
    let (cy, sy) = (p.yaw.cos(), p.yaw.sin());
    for k in 0..s.horizon {
        p.x_ref[k][2] = p.yaw;
        let d = 0.3 * k as f64 * s.dt_s;
        p.x_ref[k][3] = p.x0[3] + cy * d;
        p.x_ref[k][4] = p.x0[4] + sy * d;
        p.x_ref[k][9] = 0.3 * cy;
        p.x_ref[k][10] = 0.3 * sy;
    }
    // The robots' own regularisation target (static support share) in half of the cases.
    if rng.random_bool(0.5) {
        let r = even_split(&s, &p);
        p.force_ref = r;
    }
    let what = format!("{name}, mu {:.2}, push {push:.1} N, yaw {:.2}", s.mu, p.yaw);
    (s, p, what)
}

#[test]
fn random_variants_match_clarabel() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut max_iter = 0;
    for i in 0..40 {
        let (s, p, what) = random_case(&mut rng);
        let it = compare(&s, &p, &format!("case {i}: {what}"));
        max_iter = max_iter.max(it);
    }
    assert!(max_iter <= 30, "{max_iter} iterations");
}

/// A stand on a tiny friction cone with a push it cannot resist still solves (the push is a
/// state, not a constraint), and matches Clarabel.
#[test]
fn friction_limited_push_matches_clarabel() {
    let (mut s, mut p) = q1_problem();
    s.mu = 0.2;
    p.contact = vec![[true; FEET]; s.horizon];
    p.x0[PUSH_STATE] = -200.0 / p.model.mass_kg;
    compare(&s, &p, "stand, 200 N push");
}

#[test]
fn build_and_solve_allocate_nothing_after_the_first_solve_of_a_pattern() {
    let mut rng = StdRng::seed_from_u64(3);
    let (s, p) = q1_problem();
    let mut ipm = RiccatiIpmQp::new(s.horizon);
    let mut f = vec![[[0.0; 3]; FEET]; s.horizon];
    // A second pattern too (a stand), so switching between known patterns is covered.
    let mut stand = p.clone();
    stand.contact = vec![[true; FEET]; s.horizon];
    ipm.solve(&s, &p, &mut f).unwrap();
    ipm.solve(&s, &stand, &mut f).unwrap();
    let mut variants = Vec::new();
    for _ in 0..5 {
        let mut q = if rng.random_bool(0.5) {
            p.clone()
        } else {
            stand.clone()
        };
        q.x0[6] += rng.random_range(-0.3..0.3);
        q.yaw = rng.random_range(-1.0..1.0);
        variants.push(q);
    }
    let (ok, n) = count_allocations(|| {
        let mut ok = true;
        for q in &variants {
            ok &= ipm.solve(&s, q, &mut f).is_ok();
        }
        ok
    });
    assert!(ok);
    assert_eq!(n, 0, "{n} allocations in build + solve");
    assert_eq!(ipm.cached_patterns(), 2);
}

#[test]
fn bad_input_is_an_error_not_nan() {
    let (s, p) = q1_problem();
    let mut f = vec![[[0.0; 3]; FEET]; s.horizon];
    let mut ipm = RiccatiIpmQp::new(s.horizon);
    // f_max < 0 contradicts f_z >= 0: rejected by the settings' validation.
    let mut bad = s.clone();
    bad.f_max_n = -1.0;
    let e = ipm.solve(&bad, &p, &mut f).unwrap_err();
    assert!(matches!(e, MpcError::SolverFailed { .. }), "{e:?}");
    assert!(e.to_string().contains("f_max_n"), "{e}");
    // A negative friction coefficient: also rejected.
    let mut bad = s.clone();
    bad.mu = -0.5;
    assert!(ipm.solve(&bad, &p, &mut f).is_err());
    // NaN in the measured state.
    let mut nan = p.clone();
    nan.x0[3] = f64::NAN;
    assert!(ipm.solve(&s, &nan, &mut f).is_err());
    // A contact table of the wrong length.
    let mut short = p.clone();
    short.contact.pop();
    assert!(ipm.solve(&s, &short, &mut f).is_err());
    // Still fine afterwards, finite forces.
    let info = ipm.solve(&s, &p, &mut f).unwrap();
    assert!(info.objective.is_finite());
    assert!(f.iter().flatten().flatten().all(|v| v.is_finite()));
}

/// A nearly empty feasible set (f_max of 1e-9 N: the forces are pinned at zero, the trunk
/// falls): either solved with feasible, finite forces or an error, never NaN.
#[test]
fn degenerate_force_limit_is_finite_or_an_error() {
    let (mut s, p) = q1_problem();
    let mut ipm = RiccatiIpmQp::new(s.horizon);
    let mut f = vec![[[0.0; 3]; FEET]; s.horizon];
    for f_max in [1e-9, 1e-300] {
        s.f_max_n = f_max;
        match ipm.solve(&s, &p, &mut f) {
            Ok(info) => {
                assert!(info.objective.is_finite());
                assert!(f.iter().flatten().flatten().all(|v| v.is_finite()));
                assert!(p.constraint_violation(&s, &f) <= 1e-7);
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
}

/// The closed loop's solver: to 1e-8 it finds Q1's optimum; at the closed loop's default
/// tolerance its objective stays within 0.2 % above it (0.09 % measured) and its forces inside
/// every bound and pyramid.
#[test]
fn default_solver_solves_q1() {
    let (s, p) = q1_problem();
    let optimum = 7.037470009;
    let mut f = vec![[[0.0; 3]; FEET]; s.horizon];
    let info = default_force_solver(s.horizon, 1e-8)
        .solve(&s, &p, &mut f)
        .unwrap();
    assert!((info.objective - optimum).abs() < 1e-6);
    let mut solver = default_force_solver(s.horizon, DEFAULT_QP_TOLERANCE);
    let info = solver.solve(&s, &p, &mut f).unwrap();
    let j = p.objective(&s, &f);
    assert!(
        (j - info.objective).abs() < 1e-9 * (1.0 + j),
        "{j} vs {}",
        info.objective
    );
    assert!(j >= optimum - 1e-6 && j <= optimum * 1.002, "{j}");
    assert!(p.constraint_violation(&s, &f) <= 1e-12);
}

/// The support start's centring: at the closed loop's tolerance, over Q1 and the random
/// variants, the default `mu0` takes at most three quarters of the interior-point iterations
/// that centring at 1 (the start before session 17) takes (68 against 111 measured), every
/// solve stays feasible, and the default's worst objective excess over the optimum
/// (Clarabel's, to 1e-8) stays below 0.5 % (0.24 % measured; 0.57 % when centred at 1). A `mu0`
/// that is not finite and positive is refused.
#[test]
fn support_start_centring_saves_iterations_at_the_closed_loop_tolerance() {
    use loco_manip_app::controller::ipm_qp::SUPPORT_MU0;
    let mut rng = StdRng::seed_from_u64(11);
    let mut cases = vec![q1_problem()];
    for _ in 0..30 {
        let (s, p, _) = random_case(&mut rng);
        cases.push((s, p));
    }
    let mut total = [0u32; 2];
    let mut worst = [0.0f64; 2];
    for (i, (s, p)) in cases.iter().enumerate() {
        let mut fc = vec![[[0.0; 3]; FEET]; s.horizon];
        ClarabelCondensed::new(s.horizon)
            .solve(s, p, &mut fc)
            .unwrap();
        let optimum = p.objective(s, &fc);
        for (slot, mu0) in [(0, SUPPORT_MU0), (1, 1.0)] {
            let mut ipm = RiccatiIpmQp::with_tolerance(s.horizon, DEFAULT_QP_TOLERANCE);
            ipm.set_support_mu0(mu0).unwrap();
            let mut f = vec![[[0.0; 3]; FEET]; s.horizon];
            let info = ipm
                .solve(s, p, &mut f)
                .unwrap_or_else(|e| panic!("case {i}, mu0 {mu0}: {e}"));
            let j = p.objective(s, &f);
            let scale = optimum.abs().max(1.0);
            assert!(j >= optimum - 1e-6 * scale, "case {i}, mu0 {mu0}: J {j}");
            worst[slot] = worst[slot].max((j - optimum) / scale);
            assert!(p.constraint_violation(s, &f) <= VIOL_TOL, "case {i}");
            total[slot] += info.iterations;
        }
    }
    assert!(
        4 * total[0] <= 3 * total[1],
        "mu0 {SUPPORT_MU0}: {} iterations, mu0 1: {}",
        total[0],
        total[1]
    );
    assert!(
        worst[0] < 5e-3,
        "worst relative objective excess: mu0 {SUPPORT_MU0} {}, mu0 1 {}",
        worst[0],
        worst[1]
    );
    let mut ipm = RiccatiIpmQp::new(10);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(ipm.set_support_mu0(bad).is_err(), "{bad}");
    }
}
