//! The Riccati interior-point LQ solver of ocp-sqp against Clarabel on random convex box- and
//! general-inequality-constrained LQ problems, written as one sparse QP: the variables are all
//! `x_1..x_N` and `u_0..u_{N-1}`, the dynamics are equality (zero-cone) rows, each finite side
//! of an inequality is one nonnegative-cone row.
//!
//! Tolerances: Clarabel runs with its gap and feasibility tolerances at 1e-10 (tighter than
//! the 1e-8 defaults of both solvers) so that it is the reference. The IPM runs twice: with its
//! defaults (1e-8 relative residuals), whose objective must agree to 1e-7 relative (the
//! objective error is second order in the solution error); and with its tolerances at 1e-10
//! like Clarabel, whose objective must agree to 1e-9 relative, whose primal solution must agree
//! to 1e-6 (infinity norm), and whose active set (rows with a slack below 1e-6) must be
//! identical. The solution is compared at 1e-10 because at the default 1e-8 the residual left
//! is amplified by the inverse reduced Hessian along the horizon: a stationarity residual of
//! 2.8e-8 (inside the default test) moved the solution by 1.0e-6 on seed 2. The random problems are
//! strictly complementary with probability one; rows with a slack between 1e-6 and 1e-4 in
//! either solver would make the active-set comparison ill-posed, and the test fails if it
//! meets one rather than skipping it.

// Index loops mirror the QP assembly (several arrays indexed at once).
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use ocp_sqp::ipm::*;
use ocp_sqp::{LqStage, LqTerminal};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn mat(rng: &mut StdRng, r: usize, c: usize, s: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s))
}
fn vecr(rng: &mut StdRng, n: usize, s: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.random_range(-s..s))
}

/// Bounds around `v` with a random margin; some sides absent.
fn bounds_around(rng: &mut StdRng, v: &DVector<f64>) -> (Vec<f64>, Vec<f64>) {
    let mut lb = vec![0.0; v.len()];
    let mut ub = vec![0.0; v.len()];
    for i in 0..v.len() {
        lb[i] = v[i] - rng.random_range(0.02..0.4);
        ub[i] = v[i] + rng.random_range(0.02..0.4);
        match rng.random_range(0..4) {
            0 => lb[i] = f64::NEG_INFINITY,
            1 => ub[i] = f64::INFINITY,
            _ => {}
        }
    }
    (lb, ub)
}

/// A random convex problem, feasible by construction (bounds around a rolled-out reference),
/// with large linear cost terms so that rows are active.
fn random_problem(
    rng: &mut StdRng,
    nx: usize,
    nu: usize,
    n: usize,
    nc: usize,
) -> (ConstrainedLq, Vec<f64>) {
    let x0: Vec<f64> = (0..nx).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut xr = DVector::from_row_slice(&x0);
    let mut stages = Vec::new();
    for k in 0..n {
        let a = DMatrix::identity(nx, nx) + mat(rng, nx, nx, 0.2);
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
            q: vecr(rng, nx, 3.0),
            r: vecr(rng, nu, 3.0),
        };
        let ur = vecr(rng, nu, 0.3);
        let c = mat(rng, nc, nx, 1.0);
        let d = mat(rng, nc, nu, 1.0);
        let v = &c * &xr + &d * &ur;
        let (lb, ub) = bounds_around(rng, &v);
        let mut ineq = Inequalities::general(c, d, &lb, &ub);
        let (ulb, uub) = bounds_around(rng, &ur);
        ineq = ineq.with_input_bounds(BoxBounds::new((0..nu).collect(), &ulb, &uub));
        if k > 0 {
            let xv = DVector::from_row_slice(&[xr[0]]);
            let (lb, ub) = bounds_around(rng, &xv);
            ineq = ineq.with_state_bounds(BoxBounds::new(vec![0], &lb, &ub));
        }
        stages.push(ConstrainedLqStage::new(lq, ineq).unwrap());
        xr = &a * &xr + &b * &ur + &bb;
    }
    let m = mat(rng, nx, nx, 1.0);
    let term = LqTerminal {
        Q: &m * m.transpose() / nx as f64 + DMatrix::identity(nx, nx) * 0.1,
        q: vecr(rng, nx, 3.0),
    };
    let c = mat(rng, 2, nx, 1.0);
    let (lb, ub) = bounds_around(rng, &(&c * &xr));
    let (blb, bub) = bounds_around(rng, &DVector::from_row_slice(&[xr[nx - 1]]));
    let ineq = Inequalities::general(c, DMatrix::zeros(2, 0), &lb, &ub)
        .with_state_bounds(BoxBounds::new(vec![nx - 1], &blb, &bub));
    let terminal = ConstrainedLqTerminal::new(term, ineq).unwrap();
    (ConstrainedLq::new(stages, terminal).unwrap(), x0)
}

/// One inequality side as a row of the sparse QP: `coeffs . v <= rhs`.
struct QpRow {
    entries: Vec<(usize, f64)>,
    rhs: f64,
}

struct Qp {
    nv: usize,
    p: Vec<(usize, usize, f64)>,
    q: Vec<f64>,
    constant: f64,
    eq: Vec<QpRow>,
    ineq: Vec<QpRow>,
}

/// Index of `x_k` (`k >= 1`) and `u_k` in the QP's variable vector.
struct Layout {
    nx: usize,
    n: usize,
    u_offset: Vec<usize>,
}

impl Layout {
    fn x(&self, k: usize) -> usize {
        (k - 1) * self.nx
    }
    fn u(&self, k: usize) -> usize {
        self.n * self.nx + self.u_offset[k]
    }
}

fn build_qp(p: &ConstrainedLq, x0: &[f64]) -> (Qp, Layout) {
    let (nx, n) = (p.nx(), p.horizon());
    let mut u_offset = Vec::new();
    let mut off = 0;
    for s in &p.stages {
        u_offset.push(off);
        off += s.nu();
    }
    let lay = Layout { nx, n, u_offset };
    let nv = n * nx + off;
    let x0v = DVector::from_row_slice(x0);
    let mut qp = Qp {
        nv,
        p: Vec::new(),
        q: vec![0.0; nv],
        constant: 0.0,
        eq: Vec::new(),
        ineq: Vec::new(),
    };
    // Objective (upper triangle of P; x blocks come before u blocks).
    for (k, s) in p.stages.iter().enumerate() {
        let l = &s.lq;
        let nu = s.nu();
        if k == 0 {
            qp.constant += 0.5 * x0v.dot(&(&l.Q * &x0v)) + l.q.dot(&x0v);
            let sx = &l.S * &x0v;
            for j in 0..nu {
                qp.q[lay.u(0) + j] += sx[j];
            }
        } else {
            for i in 0..nx {
                qp.q[lay.x(k) + i] += l.q[i];
                for j in i..nx {
                    qp.p.push((lay.x(k) + i, lay.x(k) + j, l.Q[(i, j)]));
                }
                for j in 0..nu {
                    qp.p.push((lay.x(k) + i, lay.u(k) + j, l.S[(j, i)]));
                }
            }
        }
        for i in 0..nu {
            qp.q[lay.u(k) + i] += l.r[i];
            for j in i..nu {
                qp.p.push((lay.u(k) + i, lay.u(k) + j, l.R[(i, j)]));
            }
        }
        // Dynamics: x_{k+1} - A x_k - B u_k = b (+ A x0 at k = 0).
        let ax0 = &l.A * &x0v;
        for i in 0..nx {
            let mut e = vec![(lay.x(k + 1) + i, 1.0)];
            let mut rhs = l.b[i];
            if k == 0 {
                rhs += ax0[i];
            } else {
                for j in 0..nx {
                    e.push((lay.x(k) + j, -l.A[(i, j)]));
                }
            }
            for j in 0..nu {
                e.push((lay.u(k) + j, -l.B[(i, j)]));
            }
            qp.eq.push(QpRow { entries: e, rhs });
        }
    }
    let t = &p.terminal.lq;
    for i in 0..nx {
        qp.q[lay.x(n) + i] += t.q[i];
        for j in i..nx {
            qp.p.push((lay.x(n) + i, lay.x(n) + j, t.Q[(i, j)]));
        }
    }
    // Inequalities, each finite side as `row . v <= rhs`.
    for k in 0..=n {
        let (ineq, nu) = if k < n {
            (&p.stages[k].ineq, p.stages[k].nu())
        } else {
            (&p.terminal.ineq, 0)
        };
        let mut push = |entries: Vec<(usize, f64)>, constant: f64, lb: f64, ub: f64| {
            if ub.is_finite() {
                qp.ineq.push(QpRow {
                    entries: entries.clone(),
                    rhs: ub - constant,
                });
            }
            if lb.is_finite() {
                qp.ineq.push(QpRow {
                    entries: entries.iter().map(|&(i, v)| (i, -v)).collect(),
                    rhs: constant - lb,
                });
            }
        };
        for r in 0..ineq.rows() {
            let mut e = Vec::new();
            let mut constant = 0.0;
            for j in 0..nx {
                if k == 0 {
                    constant += ineq.C[(r, j)] * x0[j];
                } else {
                    e.push((lay.x(k) + j, ineq.C[(r, j)]));
                }
            }
            for j in 0..nu {
                e.push((lay.u(k) + j, ineq.D[(r, j)]));
            }
            push(e, constant, ineq.lb[r], ineq.ub[r]);
        }
        let b = &ineq.state_bounds;
        for i in 0..b.len() {
            if k == 0 {
                push(Vec::new(), x0[b.idx[i]], b.lb[i], b.ub[i]);
            } else {
                push(vec![(lay.x(k) + b.idx[i], 1.0)], 0.0, b.lb[i], b.ub[i]);
            }
        }
        let b = &ineq.input_bounds;
        for i in 0..b.len() {
            push(vec![(lay.u(k) + b.idx[i], 1.0)], 0.0, b.lb[i], b.ub[i]);
        }
    }
    (qp, lay)
}

struct ClarabelSolution {
    v: Vec<f64>,
    objective: f64,
    /// Slack of each inequality row (`rhs - row . v`).
    slack: Vec<f64>,
}

fn solve_clarabel(qp: &Qp) -> ClarabelSolution {
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for &(i, j, v) in &qp.p {
        pi.push(i);
        pj.push(j);
        pv.push(v);
    }
    let pm = CscMatrix::new_from_triplets(qp.nv, qp.nv, pi, pj, pv);
    let (mut ai, mut aj, mut av, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (r, row) in qp.eq.iter().chain(&qp.ineq).enumerate() {
        for &(j, v) in &row.entries {
            ai.push(r);
            aj.push(j);
            av.push(v);
        }
        b.push(row.rhs);
    }
    let rows = qp.eq.len() + qp.ineq.len();
    let am = CscMatrix::new_from_triplets(rows, qp.nv, ai, aj, av);
    let cones = [
        SupportedConeT::ZeroConeT(qp.eq.len()),
        SupportedConeT::NonnegativeConeT(qp.ineq.len()),
    ];
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-10,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-10,
        max_iter: 500,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pm, &qp.q, &am, &b, &cones, settings).unwrap();
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    let v = solver.solution.x.clone();
    let slack = qp
        .ineq
        .iter()
        .map(|row| row.rhs - row.entries.iter().map(|&(j, c)| c * v[j]).sum::<f64>())
        .collect();
    ClarabelSolution {
        objective: solver.solution.obj_val + qp.constant,
        v,
        slack,
    }
}

#[test]
fn ipm_matches_clarabel_on_random_constrained_lq_problems() {
    let mut total_active = 0;
    let mut cases = 0;
    for (seed, nx, nu, n, nc) in [
        (1u64, 3, 2, 5, 2),
        (2, 4, 2, 15, 3),
        (3, 2, 1, 30, 1),
        (4, 5, 3, 10, 4),
        (5, 4, 2, 40, 2),
        (6, 3, 3, 20, 2),
    ] {
        let mut rng = StdRng::seed_from_u64(seed);
        let (p, x0) = random_problem(&mut rng, nx, nu, n, nc);
        // Default tolerances: the objective.
        let mut ipm = IpmSolver::new(&p, IpmSettings::default()).unwrap();
        let default_report = ipm.solve(&p, &x0).unwrap().clone();
        assert_eq!(
            default_report.status,
            IpmStatus::Solved,
            "seed {seed}: {default_report:?}"
        );
        // Tolerances of the reference: objective, solution and active set.
        let tight = IpmSettings {
            tol_primal: 1e-10,
            tol_dual: 1e-10,
            tol_mu: 1e-10,
            ..IpmSettings::default()
        };
        let mut ipm = IpmSolver::new(&p, tight).unwrap();
        let report = ipm.solve(&p, &x0).unwrap().clone();
        assert_eq!(report.status, IpmStatus::Solved, "seed {seed}: {report:?}");
        let (qp, lay) = build_qp(&p, &x0);
        let cl = solve_clarabel(&qp);

        let rel = (default_report.objective - cl.objective).abs() / (1.0 + cl.objective.abs());
        assert!(
            rel < 1e-7,
            "seed {seed}: objective {} (IPM, default tolerances) vs {} (Clarabel)",
            default_report.objective,
            cl.objective
        );
        let rel = (report.objective - cl.objective).abs() / (1.0 + cl.objective.abs());
        assert!(
            rel < 1e-9,
            "seed {seed}: objective {} (IPM) vs {} (Clarabel)",
            report.objective,
            cl.objective
        );
        let mut v = vec![0.0; qp.nv];
        for k in 1..=n {
            for i in 0..nx {
                v[lay.x(k) + i] = ipm.states()[k][i];
            }
        }
        for k in 0..n {
            for i in 0..nu {
                v[lay.u(k) + i] = ipm.inputs()[k][i];
            }
        }
        let dev = v
            .iter()
            .zip(&cl.v)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(dev < 1e-6, "seed {seed}: primal deviation {dev:e}");
        // Active sets.
        let mut active = 0;
        for (r, row) in qp.ineq.iter().enumerate() {
            let s_ipm = row.rhs - row.entries.iter().map(|&(j, c)| c * v[j]).sum::<f64>();
            let s_cl = cl.slack[r];
            for s in [s_ipm, s_cl] {
                assert!(
                    !(1e-6..1e-4).contains(&s),
                    "seed {seed}: row {r} is nearly active (slack {s:e}); the active-set comparison is ill-posed"
                );
            }
            assert_eq!(
                s_ipm < 1e-6,
                s_cl < 1e-6,
                "seed {seed}: row {r} slack {s_ipm:e} (IPM) vs {s_cl:e} (Clarabel)"
            );
            assert!(
                s_ipm > -1e-7,
                "seed {seed}: IPM violates row {r} by {s_ipm:e}"
            );
            if s_cl < 1e-6 {
                active += 1;
            }
        }
        assert!(active > 0, "seed {seed}: no active row");
        total_active += active;
        cases += 1;
        eprintln!(
            "seed {seed}: N {n}, {} rows, {active} active, IPM {} iterations ({} at 1e-10), objective {:.6}, deviation {dev:.1e}",
            qp.ineq.len(),
            default_report.iterations,
            report.iterations,
            report.objective
        );
    }
    assert_eq!(cases, 6);
    assert!(total_active >= 12);
}
