//! The Riccati interior-point solver for inequality-constrained LQ problems: KKT conditions
//! checked independently, agreement with the plain Riccati recursion, an analytic clipped
//! solution, infeasibility and unboundedness reports, stage-varying input dimensions, warm
//! start, bad input, no allocation in `solve`.

use nalgebra::{DMatrix, DVector};
use ocp_core::alloc_count::{count_allocations, CountingAllocator};
use ocp_sqp::ipm::*;
use ocp_sqp::{LqStage, LqTerminal, Riccati};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

// ---------------------------------------------------------------------------------------------
// Counting allocator (only the thread that asks counts).

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

// ---------------------------------------------------------------------------------------------
// Random problems.

fn mat(rng: &mut StdRng, r: usize, c: usize, s: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s))
}
fn vecr(rng: &mut StdRng, n: usize, s: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.random_range(-s..s))
}

/// A random convex problem that is feasible by construction: the bounds are placed around a
/// rolled-out reference trajectory (with a random margin, some sides absent), and the linear
/// cost terms are large enough that some rows are active at the optimum.
fn random_problem(
    rng: &mut StdRng,
    nx: usize,
    nus: &[usize],
    nc: usize,
    with_state_box: bool,
) -> (ConstrainedLq, Vec<f64>) {
    random_problem_with(rng, nx, nus, nc, with_state_box, false)
}

/// [`random_problem`], with `A` sparse when `sparse_a` (its diagonal and entry `(0, 2)`; the
/// reference the bounds are drawn around follows the sparse dynamics).
fn random_problem_with(
    rng: &mut StdRng,
    nx: usize,
    nus: &[usize],
    nc: usize,
    with_state_box: bool,
    sparse_a: bool,
) -> (ConstrainedLq, Vec<f64>) {
    let n = nus.len();
    let x0: Vec<f64> = (0..nx).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut xr = DVector::from_row_slice(&x0);
    let mut stages = Vec::new();
    let bounds_around = |rng: &mut StdRng, v: &DVector<f64>| {
        let mut lb = vec![0.0; v.len()];
        let mut ub = vec![0.0; v.len()];
        for i in 0..v.len() {
            lb[i] = v[i] - rng.random_range(0.05..0.5);
            ub[i] = v[i] + rng.random_range(0.05..0.5);
            match rng.random_range(0..5) {
                0 => lb[i] = f64::NEG_INFINITY,
                1 => ub[i] = f64::INFINITY,
                _ => {}
            }
        }
        (lb, ub)
    };
    for &nu in nus {
        let mut a = DMatrix::identity(nx, nx) + mat(rng, nx, nx, 0.15);
        if sparse_a {
            a = DMatrix::from_fn(nx, nx, |i, j| {
                if i == j || (i, j) == (0, 2) {
                    a[(i, j)]
                } else {
                    0.0
                }
            });
        }
        let b = mat(rng, nx, nu, 0.5);
        let bb = vecr(rng, nx, 0.05);
        let l = mat(rng, nx + nu, nx + nu, 1.0);
        let h = &l * l.transpose() / (nx + nu) as f64 + DMatrix::identity(nx + nu, nx + nu) * 0.1;
        let lq = LqStage {
            A: a.clone(),
            B: b.clone(),
            b: bb.clone(),
            Q: h.view((0, 0), (nx, nx)).into_owned(),
            S: h.view((nx, 0), (nu, nx)).into_owned(),
            R: h.view((nx, nx), (nu, nu)).into_owned(),
            q: vecr(rng, nx, 2.0),
            r: vecr(rng, nu, 2.0),
        };
        let ur = vecr(rng, nu, 0.3);
        let c = mat(rng, nc, nx, 1.0);
        let d = mat(rng, nc, nu, 1.0);
        let v = &c * &xr + &d * &ur;
        let (lb, ub) = bounds_around(rng, &v);
        let mut ineq = Inequalities::general(c, d, &lb, &ub);
        let iu: Vec<usize> = (0..nu).collect();
        let ulb: Vec<f64> = (0..nu).map(|i| ur[i] - 0.4).collect();
        let uub: Vec<f64> = (0..nu).map(|i| ur[i] + 0.4).collect();
        ineq = ineq.with_input_bounds(BoxBounds::new(iu, &ulb, &uub));
        if with_state_box && !stages.is_empty() {
            let ix = vec![0, nx - 1];
            let xv = DVector::from_row_slice(&[xr[0], xr[nx - 1]]);
            let (lb, ub) = bounds_around(rng, &xv);
            ineq = ineq.with_state_bounds(BoxBounds::new(ix, &lb, &ub));
        }
        stages.push(ConstrainedLqStage::new(lq, ineq).unwrap());
        xr = &a * &xr + &b * &ur + &bb;
    }
    let m = mat(rng, nx, nx, 1.0);
    let term = LqTerminal {
        Q: &m * m.transpose() / nx as f64 + DMatrix::identity(nx, nx) * 0.1,
        q: vecr(rng, nx, 2.0),
    };
    let c = mat(rng, 2, nx, 1.0);
    let v = &c * &xr;
    let (lb, ub) = bounds_around(rng, &v);
    let mut ineq = Inequalities::general(c, DMatrix::zeros(2, 0), &lb, &ub);
    if with_state_box {
        let (lb, ub) = bounds_around(rng, &DVector::from_row_slice(&[xr[1]]));
        ineq = ineq.with_state_bounds(BoxBounds::new(vec![1], &lb, &ub));
    }
    let terminal = ConstrainedLqTerminal::new(term, ineq).unwrap();
    assert_eq!(n, stages.len());
    (ConstrainedLq::new(stages, terminal).unwrap(), x0)
}

// ---------------------------------------------------------------------------------------------
// Independent KKT check.

struct Kkt {
    stationarity: f64,
    primal: f64,
    complementarity: f64,
    dual_sign: f64,
    active: usize,
}

/// Checks one side pair: value `v` in `[lb, ub]` with net multiplier `y` (positive = lower).
fn row_kkt(k: &mut Kkt, v: f64, lb: f64, ub: f64, y: f64) {
    k.primal = k.primal.max(lb - v).max(v - ub);
    let (ylo, yup) = (y.max(0.0), (-y).max(0.0));
    if lb.is_finite() {
        k.complementarity = k.complementarity.max(ylo * (v - lb).abs());
    } else {
        k.dual_sign = k.dual_sign.max(ylo);
    }
    if ub.is_finite() {
        k.complementarity = k.complementarity.max(yup * (ub - v).abs());
    } else {
        k.dual_sign = k.dual_sign.max(yup);
    }
    if (v - lb).abs() < 1e-6 || (ub - v).abs() < 1e-6 {
        k.active += 1;
    }
}

fn kkt(p: &ConstrainedLq, s: &IpmSolver, x0: &[f64]) -> Kkt {
    let (xs, us, pis) = (s.states(), s.inputs(), s.costates());
    let n = p.horizon();
    let mut out = Kkt {
        stationarity: 0.0,
        primal: 0.0,
        complementarity: 0.0,
        dual_sign: 0.0,
        active: 0,
    };
    out.primal = (&xs[0] - DVector::from_row_slice(x0)).amax();
    for k in 0..=n {
        let ineq = if k < n {
            &p.stages[k].ineq
        } else {
            &p.terminal.ineq
        };
        let x = &xs[k];
        let yg = s.general_multipliers(k);
        let ybx = s.state_bound_multipliers(k);
        let ybu = s.input_bound_multipliers(k);
        // G'y
        let mut gx = ineq.C.transpose() * yg;
        for (i, &j) in ineq.state_bounds.idx.iter().enumerate() {
            gx[j] += ybx[i];
        }
        let v = if k < n {
            &ineq.C * x + &ineq.D * &us[k]
        } else {
            &ineq.C * x
        };
        for j in 0..v.len() {
            row_kkt(&mut out, v[j], ineq.lb[j], ineq.ub[j], yg[j]);
        }
        let b = &ineq.state_bounds;
        for i in 0..b.len() {
            row_kkt(&mut out, x[b.idx[i]], b.lb[i], b.ub[i], ybx[i]);
        }
        if k < n {
            let l = &p.stages[k].lq;
            let u = &us[k];
            let mut gu = ineq.D.transpose() * yg;
            let b = &ineq.input_bounds;
            for i in 0..b.len() {
                gu[b.idx[i]] += ybu[i];
                row_kkt(&mut out, u[b.idx[i]], b.lb[i], b.ub[i], ybu[i]);
            }
            let su = &l.R * u + &l.S * x + &l.r - gu + l.B.transpose() * &pis[k + 1];
            out.stationarity = out.stationarity.max(su.amax());
            if k > 0 {
                let sx = &l.Q * x + l.S.transpose() * u + &l.q - gx + l.A.transpose() * &pis[k + 1]
                    - &pis[k];
                out.stationarity = out.stationarity.max(sx.amax());
            }
            let defect = &l.A * x + &l.B * u + &l.b - &xs[k + 1];
            out.primal = out.primal.max(defect.amax());
        } else {
            let t = &p.terminal.lq;
            let sx = &t.Q * x + &t.q - gx - &pis[k];
            out.stationarity = out.stationarity.max(sx.amax());
        }
    }
    out
}

fn solve(p: &ConstrainedLq, x0: &[f64]) -> IpmSolver {
    let mut s = IpmSolver::new(p, IpmSettings::default()).unwrap();
    let r = s.solve(p, x0).unwrap().clone();
    assert_eq!(r.status, IpmStatus::Solved, "{r:?}");
    assert!(r.objective.is_finite());
    s
}

// ---------------------------------------------------------------------------------------------

#[test]
fn random_problems_satisfy_kkt_conditions() {
    let mut total_active = 0;
    for seed in 0..12u64 {
        let mut rng = StdRng::seed_from_u64(seed);
        let n = [3, 10, 25][seed as usize % 3];
        let nx = 2 + seed as usize % 4;
        let nu = 1 + seed as usize % 3;
        let (p, x0) = random_problem(&mut rng, nx, &vec![nu; n], 3, seed % 2 == 0);
        let s = solve(&p, &x0);
        let k = kkt(&p, &s, &x0);
        // The solver stops at 1e-8 relative residuals; the data are O(1)-O(10).
        assert!(
            k.stationarity < 1e-6,
            "seed {seed}: stationarity {:e}",
            k.stationarity
        );
        assert!(k.primal < 1e-7, "seed {seed}: primal {:e}", k.primal);
        assert!(
            k.complementarity < 1e-6,
            "seed {seed}: complementarity {:e}",
            k.complementarity
        );
        assert!(
            k.dual_sign < 1e-7,
            "seed {seed}: multiplier of an absent side {:e}",
            k.dual_sign
        );
        total_active += k.active;
        assert!(
            s.report().iterations < 40,
            "seed {seed}: {} iterations",
            s.report().iterations
        );
    }
    assert!(
        total_active > 20,
        "too few active rows ({total_active}) for the test to mean much"
    );
}

#[test]
fn unconstrained_problem_matches_riccati() {
    let mut rng = StdRng::seed_from_u64(7);
    let (mut p, x0) = random_problem(&mut rng, 4, &[2; 15], 2, false);
    for s in &mut p.stages {
        let (nx, nu) = (s.lq.A.nrows(), s.nu());
        s.ineq = Inequalities::none(nx, nu);
    }
    p.terminal.ineq = Inequalities::none(4, 0);
    let s = solve(&p, &x0);
    assert_eq!(
        s.report().iterations,
        1,
        "an unconstrained LQ is one Newton step"
    );
    let stages: Vec<LqStage> = p.stages.iter().map(|s| s.lq.clone()).collect();
    let mut ric = Riccati::new(4, 2, 15);
    ric.backward(&stages, &p.terminal.lq).unwrap();
    let mut dx = vec![DVector::zeros(4); 16];
    let mut du = vec![DVector::zeros(2); 15];
    let mut lam = vec![DVector::zeros(4); 16];
    dx[0] = DVector::from_row_slice(&x0);
    ric.forward(&stages, &mut dx, &mut du, &mut lam).unwrap();
    let mut worst: f64 = 0.0;
    for k in 0..15 {
        worst = worst.max((&du[k] - &s.inputs()[k]).amax());
        worst = worst.max((&dx[k + 1] - &s.states()[k + 1]).amax());
        worst = worst.max((&lam[k + 1] - &s.costates()[k + 1]).amax());
    }
    assert!(
        worst < 1e-10,
        "deviation from the Riccati solution {worst:e}"
    );
}

fn scalar_stage(a: f64, b: f64, q: f64, r: f64, qlin: f64, rlin: f64) -> LqStage {
    let mut lq = LqStage::zeros(1, 1);
    lq.A[(0, 0)] = a;
    lq.B[(0, 0)] = b;
    lq.Q[(0, 0)] = q;
    lq.R[(0, 0)] = r;
    lq.q[0] = qlin;
    lq.r[0] = rlin;
    lq
}

fn input_box(lo: f64, hi: f64) -> Inequalities {
    Inequalities::none(1, 1).with_input_bounds(BoxBounds::new(vec![0], &[lo], &[hi]))
}

#[test]
fn scalar_problem_has_the_clipped_analytic_solution() {
    // One stage: min 1/2 u^2 + w/2 (x0 + u)^2, |u| <= 1: u* = clip(-w x0 / (1 + w), -1, 1).
    let w = 3.0;
    for x0 in [-4.0, -1.0, -0.3, 0.0, 0.5, 1.2, 10.0] {
        let stage = ConstrainedLqStage::new(
            scalar_stage(1.0, 1.0, 0.0, 1.0, 0.0, 0.0),
            input_box(-1.0, 1.0),
        )
        .unwrap();
        let mut t = LqTerminal::zeros(1);
        t.Q[(0, 0)] = w;
        let p = ConstrainedLq::new(
            vec![stage],
            ConstrainedLqTerminal::new(t, Inequalities::none(1, 0)).unwrap(),
        )
        .unwrap();
        let s = solve(&p, &[x0]);
        let expected = f64::clamp(-w * x0 / (1.0 + w), -1.0, 1.0);
        let u = s.inputs()[0][0];
        assert!(
            (u - expected).abs() < 1e-8,
            "x0 {x0}: u {u}, expected {expected}"
        );
        let obj = 0.5 * expected * expected + 0.5 * w * (x0 + expected).powi(2);
        assert!((s.report().objective - obj).abs() < 1e-8);
        // The multiplier is the gradient of the cost at the bound (u* = -1 at x0 = 10).
        let y = s.input_bound_multipliers(0)[0];
        let grad = expected + w * (x0 + expected);
        assert!(
            (y - grad).abs() < 1e-6,
            "x0 {x0}: multiplier {y}, gradient {grad}"
        );
    }
    // Separable inputs over 8 stages: min sum 1/2 (u_k - ref_k)^2, |u_k| <= 1 gives
    // u_k = clip(ref_k). A reference exactly at a bound is degenerate (active with a zero
    // multiplier): there an interior point converges as u - lb = s = lam = sqrt(s lam), so
    // those stages are checked against the square root of the final complementarity; the
    // others against what the final complementarity implies.
    let refs = [-3.0, -1.0, -0.99, 0.0, 0.4, 1.0, 1.5, 7.0];
    let stages = refs
        .iter()
        .map(|&r| {
            ConstrainedLqStage::new(
                scalar_stage(1.0, 1.0, 0.0, 1.0, 0.0, -r),
                input_box(-1.0, 1.0),
            )
            .unwrap()
        })
        .collect();
    let p = ConstrainedLq::new(
        stages,
        ConstrainedLqTerminal::new(LqTerminal::zeros(1), Inequalities::none(1, 0)).unwrap(),
    )
    .unwrap();
    let s = solve(&p, &[0.0]);
    let degenerate_tol = 1.01 * s.report().complementarity.sqrt();
    assert!(degenerate_tol < 1e-3);
    for (k, &r) in refs.iter().enumerate() {
        let u = s.inputs()[k][0];
        // Away from degeneracy the error is the slack of an active bound (s = comp / lam,
        // lam = |ref| - 1) or the multiplier of an inactive one (lam = comp / s, s = 1 - |ref|).
        let gap = (r.abs() - 1.0_f64).abs();
        let tol = if gap == 0.0 {
            degenerate_tol
        } else {
            1e-10 + 1.01 * s.report().complementarity / gap
        };
        assert!(
            (u - r.clamp(-1.0, 1.0)).abs() < tol,
            "stage {k}: u {u}, ref {r}"
        );
    }
}

/// `x+ = x + u/2`, `|u| <= 1`, from `x0 = 0` over 5 stages, with `x_3 >= lower`.
fn reach_problem(lower: f64) -> ConstrainedLq {
    let stages = (0..5)
        .map(|k| {
            let mut ineq = input_box(-1.0, 1.0);
            if k == 3 {
                ineq = ineq.with_state_bounds(BoxBounds::new(vec![0], &[lower], &[f64::INFINITY]));
            }
            ConstrainedLqStage::new(scalar_stage(1.0, 0.5, 1.0, 1.0, 0.0, 0.0), ineq).unwrap()
        })
        .collect();
    ConstrainedLq::new(
        stages,
        ConstrainedLqTerminal::new(LqTerminal::zeros(1), Inequalities::none(1, 0)).unwrap(),
    )
    .unwrap()
}

#[test]
fn bounds_that_contradict_the_dynamics_are_reported_with_stage_and_row() {
    // Reachable: x_3 <= 1.5; at 1.4 the problem is feasible, the state bound and the inputs
    // before it are active.
    let p = reach_problem(1.4);
    let s = solve(&p, &[0.0]);
    assert!((s.states()[3][0] - 1.4).abs() < 1e-7);
    let p = reach_problem(10.0);
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    let r = s.solve(&p, &[0.0]).unwrap().clone();
    assert_eq!(r.status, IpmStatus::PrimalInfeasible, "{r:?}");
    assert_eq!(
        r.infeasible_row,
        Some(RowRef {
            stage: 3,
            kind: RowKind::StateBound,
            row: 0,
            side: BoundSide::Lower
        }),
        "{r:?}"
    );
    assert!(
        r.objective.is_finite() && r.primal_residual.is_finite() && r.dual_residual.is_finite()
    );
    assert!(
        r.iterations < 100,
        "detected only at the iteration limit: {r:?}"
    );

    // A terminal general row against the input bounds of a 2-state integrator chain.
    let mut stages = Vec::new();
    for _ in 0..6 {
        let mut lq = LqStage::zeros(2, 1);
        lq.A = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        lq.B = DMatrix::from_row_slice(2, 1, &[0.0, 0.1]);
        lq.Q = DMatrix::identity(2, 2);
        lq.R = DMatrix::identity(1, 1);
        let ineq =
            Inequalities::none(2, 1).with_input_bounds(BoxBounds::new(vec![0], &[-1.0], &[1.0]));
        stages.push(ConstrainedLqStage::new(lq, ineq).unwrap());
    }
    let c = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
    let term = Inequalities::general(
        c,
        DMatrix::zeros(2, 0),
        &[f64::NEG_INFINITY, -10.0],
        &[f64::INFINITY, -5.0],
    );
    let p = ConstrainedLq::new(
        stages,
        ConstrainedLqTerminal::new(LqTerminal::zeros(2), term).unwrap(),
    )
    .unwrap();
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    let r = s.solve(&p, &[0.0, 0.0]).unwrap().clone();
    assert_eq!(r.status, IpmStatus::PrimalInfeasible, "{r:?}");
    let row = r.infeasible_row.unwrap();
    assert_eq!(
        (row.stage, row.kind, row.row, row.side),
        (6, RowKind::General, 1, BoundSide::Upper),
        "{r:?}"
    );

    // An empty interval is reported before any iteration.
    let mut p = reach_problem(0.0);
    p.stages[2].ineq.input_bounds.lb[0] = 2.0;
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    let r = s.solve(&p, &[0.0]).unwrap().clone();
    assert_eq!(r.status, IpmStatus::PrimalInfeasible);
    assert_eq!(r.iterations, 0);
    assert_eq!(
        r.infeasible_row.map(|r| (r.stage, r.kind)),
        Some((2, RowKind::InputBound))
    );
}

#[test]
fn stage_varying_input_dimension() {
    // nu_k cycling 2, 0, 1, 3 (as with feet entering and leaving stance, and a flight phase).
    // The same problem padded to nu = 3 with inert inputs (zero B, S, D columns; unit R; zero
    // r) has the same solution with the padding at zero. Run with dense dynamics, with a
    // sparse A (diagonal plus one entry) at 3 states (the stacked Riccati step) and at 31
    // (more than the stacked step's 32 variables: the solver's compressed sparse products).
    for (sparse_a, nx) in [(false, 3), (true, 3), (true, 31)] {
        stage_varying_input_dimension_case(sparse_a, nx);
    }
}

fn stage_varying_input_dimension_case(sparse_a: bool, nx: usize) {
    let mut rng = StdRng::seed_from_u64(11);
    let nus: Vec<usize> = (0..12).map(|k| [2, 0, 1, 3][k % 4]).collect();
    let (p, x0) = random_problem_with(&mut rng, nx, &nus, 2, true, sparse_a);
    let s = solve(&p, &x0);
    let k = kkt(&p, &s, &x0);
    assert!(
        k.stationarity < 1e-6 && k.primal < 1e-7 && k.complementarity < 1e-6,
        "{:e} {:e} {:e}",
        k.stationarity,
        k.primal,
        k.complementarity
    );
    assert!(k.active > 0);
    for (k, u) in s.inputs().iter().enumerate() {
        assert_eq!(u.len(), nus[k]);
    }
    let mut padded = p.clone();
    for st in &mut padded.stages {
        let nu = st.nu();
        let pad = |m: &DMatrix<f64>, r: usize, c: usize| {
            let mut o = DMatrix::zeros(r, c);
            o.view_mut((0, 0), m.shape()).copy_from(m);
            o
        };
        let nx = st.lq.A.nrows();
        st.lq.B = pad(&st.lq.B, nx, 3);
        st.lq.S = pad(&st.lq.S, 3, nx);
        let mut r = pad(&st.lq.R, 3, 3);
        for i in nu..3 {
            r[(i, i)] = 1.0;
        }
        st.lq.R = r;
        let mut rl = DVector::zeros(3);
        rl.rows_mut(0, nu).copy_from(&st.lq.r);
        st.lq.r = rl;
        st.ineq.D = pad(&st.ineq.D, st.ineq.rows(), 3);
    }
    padded.check().unwrap();
    let sp = solve(&padded, &x0);
    for (k, &nu) in nus.iter().enumerate() {
        let d = (s.inputs()[k].clone() - sp.inputs()[k].rows(0, nu)).amax();
        assert!(d < 1e-7, "stage {k}: {d:e}");
        assert!(sp.inputs()[k].rows(nu, 3 - nu).amax() < 1e-7);
    }
}

/// The problem of [`random_problem_with`] with a sparse `A` at 31 states (the compressed
/// products) and 3 (the stacked step), `Q` made diagonal but for two coupled pairs, `R`
/// diagonal and `S` zero, so that the solver's compressed copies carry the stage data.
fn sparse_cost_problem(seed: u64, nx: usize) -> (ConstrainedLq, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut p, x0) = random_problem_with(&mut rng, nx, &[2, 3, 1, 2, 3], 2, true, true);
    for st in &mut p.stages {
        let l = &mut st.lq;
        l.Q = DMatrix::from_diagonal(&l.Q.diagonal());
        // Two coupled pairs, so that a column has three terms to sum in some order (positive
        // definite still: scaled to a unit diagonal, the eigenvalues are 1 and 1 +- 0.3 sqrt 2).
        for j in [1, nx - 1] {
            let c = 0.3 * (l.Q[(0, 0)] * l.Q[(j, j)]).sqrt();
            l.Q[(0, j)] = c;
            l.Q[(j, 0)] = c;
        }
        l.R = DMatrix::from_diagonal(&l.R.diagonal());
        l.S.fill(0.0);
    }
    (p, x0)
}

/// Everything a solve leaves behind, as bits.
fn solve_bits(s: &IpmSolver) -> Vec<u64> {
    let r = s.report();
    let mut v = vec![r.objective.to_bits(), r.iterations as u64];
    for x in s.states().iter().chain(s.inputs()).chain(s.costates()) {
        v.extend(x.iter().map(|e| e.to_bits()));
    }
    v
}

#[test]
fn a_reused_solver_rereads_changed_data_and_reports_the_exact_objective() {
    // The solver keeps compressed copies of the stage matrices and skips re-reading the ones
    // whose bits did not change since its last solve. A solver reused on changed data (one
    // ulp of one entry, a new non-zero in the sparse `A` and in the zero `S`, a changed
    // diagonal of `Q`, changed entries of the dense `C`, `D` and terminal `Q`) must solve
    // exactly as a fresh solver does; its reported objective is `ConstrainedLq::objective`
    // of its iterate, to the bit. (At 31 states `A` and `Q` take the compressed copies; at 3
    // most matrices are dense enough for the dense kernels.)
    for nx in [3, 31] {
        let (mut p, x0) = sparse_cost_problem(21, nx);
        let mut reused = IpmSolver::new(&p, IpmSettings::default()).unwrap();
        let edits: [&dyn Fn(&mut ConstrainedLq); 6] = [
            &|_| {},
            &|p| {
                let a = &mut p.stages[2].lq.A;
                a[(1, 1)] = f64::from_bits(a[(1, 1)].to_bits() + 1);
            },
            &|p| p.stages[1].lq.A[(2, 0)] = 0.05,
            &|p| p.stages[3].lq.Q[(0, 0)] *= 1.5,
            &|p| p.stages[0].lq.S[(0, 1)] = 0.02,
            &|p| {
                p.stages[4].ineq.D[(1, 0)] *= -0.5;
                p.stages[4].ineq.C[(0, 1)] = 0.0;
                p.terminal.lq.Q[(0, 0)] *= 2.0;
            },
        ];
        for (e, edit) in edits.iter().enumerate() {
            edit(&mut p);
            p.check().unwrap();
            let r = reused.solve(&p, &x0).unwrap().clone();
            assert_eq!(r.status, IpmStatus::Solved, "edit {e}: {r:?}");
            let fresh = solve(&p, &x0);
            assert_eq!(solve_bits(&reused), solve_bits(&fresh), "nx {nx}, edit {e}");
            let f = p.objective(reused.states(), reused.inputs());
            assert_eq!(r.objective.to_bits(), f.to_bits(), "nx {nx}, edit {e}");
        }
    }
}

#[test]
fn dimension_mismatches_and_bad_data_are_errors() {
    let mut rng = StdRng::seed_from_u64(3);
    let (p, x0) = random_problem(&mut rng, 3, &[2; 4], 2, true);
    let mut bad = p.clone();
    bad.stages[2].ineq.D = DMatrix::zeros(2, 3);
    assert!(matches!(
        bad.check(),
        Err(IpmError::Dimension {
            stage: 2,
            what: "D columns",
            ..
        })
    ));
    let mut bad = p.clone();
    bad.stages[1].lq.Q[(0, 1)] = f64::NAN;
    let nx = bad.nx();
    assert_eq!(
        bad.check(),
        Err(IpmError::NonFinite {
            stage: 1,
            what: "Q",
            index: nx, // column-major (0, 1)
        })
    );
    // Infinities too, anywhere in a block (here past the first stretch of four entries).
    let mut bad = p.clone();
    let last = bad.stages[3].lq.B.len() - 1;
    bad.stages[3].lq.B.as_mut_slice()[last] = f64::NEG_INFINITY;
    assert_eq!(
        bad.check(),
        Err(IpmError::NonFinite {
            stage: 3,
            what: "B",
            index: last,
        })
    );
    let mut bad = p.clone();
    bad.stages[0].ineq.input_bounds.idx[0] = 5;
    assert!(matches!(
        bad.check(),
        Err(IpmError::BoundIndex { stage: 0, .. })
    ));
    let mut bad = p.clone();
    bad.stages[3].ineq.lb[0] = f64::NAN;
    assert!(matches!(
        bad.check(),
        Err(IpmError::InvalidBound { stage: 3, .. })
    ));
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    assert!(matches!(
        s.solve(&bad, &x0),
        Err(IpmError::InvalidBound { .. })
    ));
    assert!(matches!(
        s.solve(&p, &[f64::NAN, 0.0, 0.0]),
        Err(IpmError::BadVector(_))
    ));
    let (other, _) = random_problem(&mut rng, 3, &[2; 5], 2, true);
    assert!(matches!(
        s.solve(&other, &x0),
        Err(IpmError::StructureChanged(_))
    ));
    let (other, _) = random_problem(&mut rng, 3, &[2, 2, 1, 2], 2, true);
    assert!(matches!(
        s.solve(&other, &x0),
        Err(IpmError::StructureChanged(_))
    ));
    // A non-convex stage comes back as a status, not a panic or NaN.
    let mut nc = p.clone();
    nc.stages[1].lq.R = -DMatrix::identity(2, 2) * 1e3;
    let r = s.solve(&nc, &x0).unwrap();
    assert_eq!(r.status, IpmStatus::NumericalFailure, "{r:?}");
    assert_eq!(r.failed_stage, Some(1));
    assert!(r.objective.is_finite());
    assert!(s.solve(&p, &x0).unwrap().status == IpmStatus::Solved);
}

#[test]
fn warm_start_from_the_previous_solution_takes_fewer_iterations() {
    let mut rng = StdRng::seed_from_u64(21);
    let (mut p, x0) = random_problem(&mut rng, 4, &[2; 20], 2, true);
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    let cold = s.solve(&p, &x0).unwrap().iterations;
    // Perturb the linear terms slightly (as between two MPC ticks) and solve again.
    for st in &mut p.stages {
        st.lq.q *= 1.02;
    }
    let cold2 = s.solve(&p, &x0).unwrap().iterations;
    let obj_cold = s.report().objective;
    for st in &mut p.stages {
        st.lq.q /= 1.02;
    }
    s.solve(&p, &x0).unwrap();
    for st in &mut p.stages {
        st.lq.q *= 1.02;
    }
    s.settings_mut().warm_start = true;
    let warm = s.solve(&p, &x0).unwrap().clone();
    assert_eq!(warm.status, IpmStatus::Solved);
    assert!((warm.objective - obj_cold).abs() < 1e-7 * (1.0 + obj_cold.abs()));
    eprintln!(
        "iterations: cold {cold}, cold perturbed {cold2}, warm perturbed {}",
        warm.iterations
    );
    assert!(
        warm.iterations < cold2,
        "warm {} vs cold {cold2}",
        warm.iterations
    );
}

#[test]
fn a_warm_start_out_of_patience_restarts_cold_once() {
    // A warm start far from the solution (states and inputs off by 30, every net multiplier
    // 1e6) does not halve its largest relative residual in its first 3 iterations: with a
    // patience of 3 the solve starts again cold there, and from there replays a fresh
    // solver's cold solve to the bit. Without patience it does not restart, and takes longer
    // than the restarted solve.
    let mut rng = StdRng::seed_from_u64(8);
    let (p, x0) = random_problem(&mut rng, 4, &[2; 12], 2, true);
    let cold = solve(&p, &x0);
    let far = |v: &[DVector<f64>]| -> Vec<DVector<f64>> {
        v.iter().map(|x| x.add_scalar(30.0)).collect()
    };
    let run = |patience: usize| {
        let settings = IpmSettings {
            warm_start: true,
            warm_start_patience: patience,
            ..IpmSettings::default()
        };
        let mut s = IpmSolver::new(&p, settings).unwrap();
        s.set_initial_guess(&far(cold.states()), &far(cold.inputs()))
            .unwrap();
        for k in 0..=p.horizon() {
            let (g, bx, bu) = s.multipliers_mut(k);
            for y in g.iter_mut().chain(bx.iter_mut()).chain(bu.iter_mut()) {
                *y = 1e6;
            }
        }
        let r = s.solve(&p, &x0).unwrap().clone();
        (s, r)
    };
    let (restarted, r) = run(3);
    assert!(r.restarted, "{r:?}");
    assert_eq!(r.status, IpmStatus::Solved);
    assert_eq!(r.iterations, 3 + cold.report().iterations);
    assert_eq!(r.objective.to_bits(), cold.report().objective.to_bits());
    assert_eq!(solve_bits(&restarted)[2..], solve_bits(&cold)[2..]);
    let (_, patient) = run(0);
    eprintln!(
        "cold {} iterations; far warm start {} without patience, 3 + {} with",
        cold.report().iterations,
        patient.iterations,
        r.iterations - 3
    );
    assert!(!patient.restarted);
    assert_eq!(patient.status, IpmStatus::Solved);
    assert!(patient.iterations > r.iterations, "{patient:?}");
}

#[test]
fn solve_allocates_nothing_after_set_up() {
    let (_, n) = count_allocations(|| std::hint::black_box(vec![1u8; 4]));
    assert!(n > 0, "the counting allocator sees nothing");
    let mut rng = StdRng::seed_from_u64(5);
    let nus: Vec<usize> = (0..15).map(|k| [2, 3][k % 2]).collect();
    let (p, x0) = random_problem(&mut rng, 4, &nus, 3, true);
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    let (r, n) = count_allocations(|| s.solve(&p, &x0).map(|r| (r.status, r.iterations)).unwrap());
    assert_eq!(r.0, IpmStatus::Solved);
    assert!(
        r.1 > 3,
        "the solve must iterate for the test to mean anything"
    );
    assert_eq!(n, 0, "{n} allocations in a solve of {} iterations", r.1);
    s.settings_mut().warm_start = true;
    let (_, n) = count_allocations(|| s.solve(&p, &x0).map(|r| r.iterations).unwrap());
    assert_eq!(n, 0, "{n} allocations in a warm-started solve");
    // The infeasible path too.
    let p = reach_problem(10.0);
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    let (r, n) = count_allocations(|| s.solve(&p, &[0.0]).map(|r| r.status).unwrap());
    assert_eq!(r, IpmStatus::PrimalInfeasible);
    assert_eq!(n, 0, "{n} allocations in an infeasible solve");
}

#[test]
fn an_unbounded_objective_is_reported_as_dual_infeasible() {
    // x+ = x + u, cost u (linear, R = 0) with only u <= 1: the objective goes to -inf.
    let stages = (0..3)
        .map(|_| {
            ConstrainedLqStage::new(
                scalar_stage(1.0, 1.0, 0.0, 0.0, 0.0, 1.0),
                input_box(f64::NEG_INFINITY, 1.0),
            )
            .unwrap()
        })
        .collect();
    let p = ConstrainedLq::new(
        stages,
        ConstrainedLqTerminal::new(LqTerminal::zeros(1), Inequalities::none(1, 0)).unwrap(),
    )
    .unwrap();
    let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
    let r = s.solve(&p, &[0.0]).unwrap().clone();
    assert_eq!(r.status, IpmStatus::DualInfeasible, "{r:?}");
    assert!(r.objective.is_finite() && r.dual_residual.is_finite());
}

/// The centred cold start (`ColdStart::Centred`, the SQP's default for its QPs) reaches the
/// same optimum as the unit start on the random problems, and invalid values are refused.
#[test]
fn the_centred_cold_start_reaches_the_unit_start_optimum() {
    let mut total_active = 0;
    let mut iterations = (0, 0);
    for seed in 0..12u64 {
        let mut rng = StdRng::seed_from_u64(100 + seed);
        let n = [3, 10, 25][seed as usize % 3];
        let nx = 2 + seed as usize % 4;
        let nu = 1 + seed as usize % 3;
        let (p, x0) = random_problem(&mut rng, nx, &vec![nu; n], 3, seed % 2 == 0);
        let unit = solve(&p, &x0);
        let settings = IpmSettings {
            cold_start: ColdStart::Centred {
                mu0: 0.1,
                slack_floor: 0.1,
            },
            ..IpmSettings::default()
        };
        let mut centred = IpmSolver::new(&p, settings).unwrap();
        let r = centred.solve(&p, &x0).unwrap().clone();
        assert_eq!(r.status, IpmStatus::Solved, "seed {seed}: {r:?}");
        let k = kkt(&p, &centred, &x0);
        assert!(k.stationarity < 1e-6, "seed {seed}: {:e}", k.stationarity);
        assert!(k.primal < 1e-7, "seed {seed}: {:e}", k.primal);
        assert!(
            k.complementarity < 1e-6,
            "seed {seed}: {:e}",
            k.complementarity
        );
        let (a, b) = (unit.report().objective, r.objective);
        assert!(
            (a - b).abs() <= 1e-7 * (1.0 + a.abs()),
            "seed {seed}: objective {b} against the unit start's {a}"
        );
        for (u, v) in unit.inputs().iter().zip(centred.inputs()) {
            assert!((u - v).amax() < 1e-4, "seed {seed}: inputs {u} against {v}");
        }
        total_active += k.active;
        iterations.0 += unit.report().iterations;
        iterations.1 += r.iterations;
    }
    assert!(total_active > 20, "too few active rows ({total_active})");
    // The setting reaches the solver: the iterations differ.
    assert_ne!(iterations.0, iterations.1, "is the cold start ignored?");
    // Every side starts with the product mu0: the starting point's mean and largest
    // complementarity (a solve of zero iterations reports them).
    let mut rng = StdRng::seed_from_u64(5);
    let (p, x0) = random_problem(&mut rng, 3, &[2; 8], 3, true);
    for mu0 in [0.1, 0.02] {
        let settings = IpmSettings {
            cold_start: ColdStart::Centred {
                mu0,
                slack_floor: 0.1,
            },
            max_iterations: 0,
            ..IpmSettings::default()
        };
        let mut s = IpmSolver::new(&p, settings).unwrap();
        let r = s.solve(&p, &x0).unwrap();
        assert_eq!(r.iterations, 0);
        assert!(
            (r.mu - mu0).abs() <= 1e-12 * mu0,
            "mean {} against {mu0}",
            r.mu
        );
        assert!(
            (r.complementarity - mu0).abs() <= 1e-12 * mu0,
            "largest {} against {mu0}",
            r.complementarity
        );
    }
    let mut rng = StdRng::seed_from_u64(1);
    let (p, _) = random_problem(&mut rng, 2, &[1; 3], 3, true);
    for (mu0, slack_floor) in [
        (0.0, 0.1),
        (0.1, -1.0),
        (f64::NAN, 0.1),
        (0.1, f64::INFINITY),
    ] {
        let settings = IpmSettings {
            cold_start: ColdStart::Centred { mu0, slack_floor },
            ..IpmSettings::default()
        };
        assert!(
            matches!(IpmSolver::new(&p, settings), Err(IpmError::Settings(_))),
            "mu0 {mu0}, slack_floor {slack_floor} accepted"
        );
    }
}
