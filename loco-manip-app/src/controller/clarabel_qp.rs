//! The loco-manipulation QP solved by Clarabel, in its condensed and its sparse form.
//!
//! Both keep one Clarabel solver per sparsity pattern (the number of stance feet at each step)
//! and overwrite its data between solves (`update_P/q/A/b`, presolve off), so the symbolic
//! factorisation is done once per gait pattern, not once per solve.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::qp::{foot_rows, CondensedQp, LocoMpcProblem, LocoMpcSettings, ROWS_PER_FOOT};
use super::srb::{SrbModel, FEET, NX};
use super::{ForceSolver, MpcError, QpInfo};

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .max_iter(100)
        .build()
        .expect("valid Clarabel settings")
}

/// Column-compressed storage built from triplets once, with the position of every triplet in
/// the value array, so later value updates (same triplet order) allocate nothing.
#[derive(Debug, Clone)]
struct Pattern {
    matrix: CscMatrix<f64>,
    position: Vec<usize>,
}

impl Pattern {
    fn new(m: usize, n: usize, triplets: &[(usize, usize, f64)]) -> Self {
        let mut order: Vec<usize> = (0..triplets.len()).collect();
        order.sort_by_key(|&i| (triplets[i].1, triplets[i].0));
        let mut colptr = vec![0usize; n + 1];
        let mut rowval = Vec::with_capacity(triplets.len());
        let mut nzval = Vec::with_capacity(triplets.len());
        let mut position = vec![0usize; triplets.len()];
        let mut last: Option<(usize, usize)> = None;
        for &i in &order {
            let (r, c, v) = triplets[i];
            if last == Some((r, c)) {
                // Duplicate entry: accumulate into the same slot.
                let slot = nzval.len() - 1;
                nzval[slot] += v;
                position[i] = slot;
                continue;
            }
            last = Some((r, c));
            rowval.push(r);
            nzval.push(v);
            position[i] = nzval.len() - 1;
            colptr[c + 1] += 1;
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        Self {
            matrix: CscMatrix::new(m, n, colptr, rowval, nzval),
            position,
        }
    }

    /// Overwrites the values from triplets in the original order.
    fn fill(&mut self, triplets: &[(usize, usize, f64)]) {
        self.matrix.nzval.iter_mut().for_each(|v| *v = 0.0);
        for (i, t) in triplets.iter().enumerate() {
            self.matrix.nzval[self.position[i]] += t.2;
        }
    }
}

fn status_error(solver: &'static str, status: SolverStatus) -> MpcError {
    match status {
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            MpcError::Infeasible { solver }
        }
        other => MpcError::SolverFailed {
            solver,
            status: format!("{other:?}"),
        },
    }
}

fn accepted(status: SolverStatus) -> bool {
    matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

/// Constraint rows `G U <= h` of `n_feet` stance-foot variable triples (block diagonal).
fn inequality_triplets(
    mu: f64,
    f_max: f64,
    row0: usize,
    col_of: impl Fn(usize) -> usize,
    n_feet: usize,
    out: &mut Vec<(usize, usize, f64)>,
    b: &mut Vec<f64>,
) {
    let (g, h) = foot_rows(mu, f_max);
    for a in 0..n_feet {
        for (r, row) in g.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                if *v != 0.0 {
                    out.push((row0 + ROWS_PER_FOOT * a + r, col_of(a) + c, *v));
                }
            }
            b.push(h[r]);
        }
    }
}

/// Clarabel on the condensed QP (dense Hessian of the stance forces).
pub struct ClarabelCondensed {
    qp: CondensedQp,
    cached: Option<(usize, DefaultSolver<f64>)>,
    p_values: Vec<f64>,
    g_values: Vec<f64>,
}

impl ClarabelCondensed {
    /// Buffers for `horizon` steps.
    pub fn new(horizon: usize) -> Self {
        let nmax = 3 * FEET * horizon;
        Self {
            qp: CondensedQp::new(horizon),
            cached: None,
            p_values: Vec::with_capacity(nmax * (nmax + 1) / 2),
            g_values: Vec::with_capacity(nmax),
        }
    }

    /// The condensed QP of the last solve.
    pub fn condensed(&self) -> &CondensedQp {
        &self.qp
    }

    fn upper_values(&mut self) {
        let nv = self.qp.nv;
        self.p_values.clear();
        for c in 0..nv {
            for r in 0..=c {
                self.p_values.push(self.qp.h[(r, c)]);
            }
        }
    }

    fn set_up(&mut self, settings: &LocoMpcSettings) -> Result<DefaultSolver<f64>, MpcError> {
        let nv = self.qp.nv;
        let mut p_trip = Vec::with_capacity(nv * (nv + 1) / 2);
        for c in 0..nv {
            for r in 0..=c {
                p_trip.push((r, c, self.qp.h[(r, c)]));
            }
        }
        let p = Pattern::new(nv, nv, &p_trip).matrix;
        let n_feet = nv / 3;
        let mut a_trip = Vec::new();
        let mut b = Vec::new();
        inequality_triplets(
            settings.mu,
            settings.f_max_n,
            0,
            |a| 3 * a,
            n_feet,
            &mut a_trip,
            &mut b,
        );
        let a = Pattern::new(ROWS_PER_FOOT * n_feet, nv, &a_trip).matrix;
        let cones = [SupportedConeT::NonnegativeConeT(ROWS_PER_FOOT * n_feet)];
        DefaultSolver::new(
            &p,
            &self.qp.g.as_slice()[..nv],
            &a,
            &b,
            &cones,
            self::settings(),
        )
        .map_err(|e| MpcError::SolverFailed {
            solver: "clarabel_condensed",
            status: e.to_string(),
        })
    }
}

impl ForceSolver for ClarabelCondensed {
    fn name(&self) -> &'static str {
        "clarabel_condensed"
    }

    fn build(&mut self, settings: &LocoMpcSettings, problem: &LocoMpcProblem) {
        self.qp.build(settings, problem);
    }

    fn solve_built(
        &mut self,
        settings: &LocoMpcSettings,
        forces: &mut [[[f64; 3]; FEET]],
    ) -> Result<QpInfo, MpcError> {
        let nv = self.qp.nv;
        if self.cached.as_ref().map(|c| c.0) != Some(nv) {
            let solver = self.set_up(settings)?;
            self.cached = Some((nv, solver));
        } else {
            self.upper_values();
            self.g_values.clear();
            self.g_values.extend_from_slice(&self.qp.g.as_slice()[..nv]);
            let (_, solver) = self.cached.as_mut().expect("cached above");
            let update = solver
                .update_P(&self.p_values)
                .and_then(|_| solver.update_q(&self.g_values));
            update.map_err(|e| MpcError::SolverFailed {
                solver: "clarabel_condensed",
                status: e.to_string(),
            })?;
        }
        let (_, solver) = self.cached.as_mut().expect("set up above");
        solver.solve();
        let sol = &solver.solution;
        if !accepted(sol.status) {
            return Err(status_error("clarabel_condensed", sol.status));
        }
        self.qp.unpack(&sol.x, forces);
        Ok(QpInfo {
            objective: sol.obj_val + self.qp.c,
            iterations: sol.iterations,
        })
    }
}

/// Clarabel on the sparse form: states and stance forces both variables, the dynamics as
/// equality rows, interleaved `[u_0, x_1, u_1, x_2, ...]` so the KKT matrix is banded.
pub struct ClarabelSparse {
    horizon: usize,
    cached: Option<SparseCache>,
    p_trip: Vec<(usize, usize, f64)>,
    a_trip: Vec<(usize, usize, f64)>,
    q: Vec<f64>,
    b: Vec<f64>,
    c: f64,
    u_offset: Vec<usize>,
    x_offset: Vec<usize>,
    stance: Vec<usize>,
    stance_feet: Vec<[usize; FEET]>,
    foot_cols: Vec<usize>,
}

struct SparseCache {
    counts: Vec<usize>,
    solver: DefaultSolver<f64>,
    p: Pattern,
    a: Pattern,
}

impl ClarabelSparse {
    /// Buffers for `horizon` steps.
    pub fn new(horizon: usize) -> Self {
        let n = horizon * (NX + 3 * FEET);
        Self {
            horizon,
            cached: None,
            p_trip: Vec::with_capacity(n),
            a_trip: Vec::with_capacity(horizon * (NX + NX * NX + NX * 3 * FEET + 8 * FEET)),
            q: Vec::with_capacity(n),
            b: Vec::with_capacity(horizon * (NX + ROWS_PER_FOOT * FEET)),
            c: 0.0,
            u_offset: vec![0; horizon],
            x_offset: vec![0; horizon],
            stance: vec![0; horizon],
            stance_feet: vec![[0; FEET]; horizon],
            foot_cols: Vec::with_capacity(FEET * horizon),
        }
    }

    /// Fills the triplets and vectors in a fixed order for the problem's pattern.
    fn assemble(&mut self, settings: &LocoMpcSettings, problem: &LocoMpcProblem) {
        let kh = self.horizon;
        let (ad, bd) = problem
            .model
            .discrete(problem.yaw, &problem.feet, settings.dt_s);
        // Structural pattern of Ad and Bd: taken from a generic linearisation, so a zero that
        // happens at this yaw keeps its slot.
        let generic = SrbModel {
            mass_kg: 1.0,
            inertia_body: [1.0, 2.0, 3.0],
        };
        let (ag, bg) = generic.discrete(0.3, &[[0.3, -0.2, -0.3]; FEET], 0.05);
        let w = settings.state_weights();
        let mut col = 0;
        for k in 0..kh {
            let mut n = 0;
            for f in 0..FEET {
                if problem.contact[k][f] {
                    self.stance_feet[k][n] = f;
                    n += 1;
                }
            }
            self.stance[k] = n;
            self.u_offset[k] = col;
            col += 3 * n;
            self.x_offset[k] = col;
            col += NX;
        }
        let nz = col;
        self.p_trip.clear();
        self.q.clear();
        self.q.resize(nz, 0.0);
        self.c = 0.0;
        for k in 0..kh {
            for n in 0..self.stance[k] {
                let f_ref = problem.force_ref[k][self.stance_feet[k][n]];
                for a in 0..3 {
                    let j = self.u_offset[k] + 3 * n + a;
                    self.p_trip.push((j, j, 2.0 * settings.alpha));
                    self.q[j] = -2.0 * settings.alpha * f_ref[a];
                    self.c += settings.alpha * f_ref[a] * f_ref[a];
                }
            }
            for s in 0..NX {
                let j = self.x_offset[k] + s;
                self.p_trip.push((j, j, 2.0 * w[s]));
                self.q[j] = -2.0 * w[s] * problem.x_ref[k][s];
                self.c += w[s] * problem.x_ref[k][s] * problem.x_ref[k][s];
            }
        }
        // Equalities x_{k+1} - Ad x_k - Bd S_k u_k = (Ad x_0 if k = 0).
        self.a_trip.clear();
        self.b.clear();
        let x0 = ad * problem.x0;
        for k in 0..kh {
            let row0 = NX * k;
            for s in 0..NX {
                self.a_trip.push((row0 + s, self.x_offset[k] + s, 1.0));
                self.b.push(if k == 0 { x0[s] } else { 0.0 });
            }
            if k > 0 {
                let xc = self.x_offset[k - 1];
                for c in 0..NX {
                    for r in 0..NX {
                        if ag[(r, c)] != 0.0 {
                            self.a_trip.push((row0 + r, xc + c, -ad[(r, c)]));
                        }
                    }
                }
            }
            for n in 0..self.stance[k] {
                let f = self.stance_feet[k][n];
                for a in 0..3 {
                    let cb = 3 * f + a;
                    for r in 0..NX {
                        if bg[(r, cb)] != 0.0 {
                            self.a_trip.push((
                                row0 + r,
                                self.u_offset[k] + 3 * n + a,
                                -bd[(r, cb)],
                            ));
                        }
                    }
                }
            }
        }
        // Inequalities on every stance triple.
        let row0 = NX * kh;
        self.foot_cols.clear();
        for k in 0..kh {
            for n in 0..self.stance[k] {
                self.foot_cols.push(self.u_offset[k] + 3 * n);
            }
        }
        let cols = &self.foot_cols;
        inequality_triplets(
            settings.mu,
            settings.f_max_n,
            row0,
            |a| cols[a],
            cols.len(),
            &mut self.a_trip,
            &mut self.b,
        );
    }
}

impl ForceSolver for ClarabelSparse {
    fn name(&self) -> &'static str {
        "clarabel_sparse"
    }

    fn build(&mut self, settings: &LocoMpcSettings, problem: &LocoMpcProblem) {
        self.assemble(settings, problem);
    }

    fn solve_built(
        &mut self,
        _settings: &LocoMpcSettings,
        forces: &mut [[[f64; 3]; FEET]],
    ) -> Result<QpInfo, MpcError> {
        let fail = |e: String| MpcError::SolverFailed {
            solver: "clarabel_sparse",
            status: e,
        };
        let same = self
            .cached
            .as_ref()
            .is_some_and(|c| c.counts[..] == self.stance[..]);
        if same {
            let cache = self.cached.as_mut().expect("checked");
            cache.p.fill(&self.p_trip);
            cache.a.fill(&self.a_trip);
            let solver = &mut cache.solver;
            solver
                .update_P(&cache.p.matrix.nzval)
                .and_then(|_| solver.update_q(&self.q))
                .and_then(|_| solver.update_A(&cache.a.matrix.nzval))
                .and_then(|_| solver.update_b(&self.b))
                .map_err(|e| fail(e.to_string()))?;
        } else {
            let nz = self.q.len();
            let p = Pattern::new(nz, nz, &self.p_trip);
            let a = Pattern::new(self.b.len(), nz, &self.a_trip);
            let n_eq = NX * self.horizon;
            let cones = [
                SupportedConeT::ZeroConeT(n_eq),
                SupportedConeT::NonnegativeConeT(self.b.len() - n_eq),
            ];
            let solver =
                DefaultSolver::new(&p.matrix, &self.q, &a.matrix, &self.b, &cones, settings())
                    .map_err(|e| fail(e.to_string()))?;
            self.cached = Some(SparseCache {
                counts: self.stance.clone(),
                solver,
                p,
                a,
            });
        }
        let cache = self.cached.as_mut().expect("set up above");
        cache.solver.solve();
        let sol = &cache.solver.solution;
        if !accepted(sol.status) {
            return Err(status_error("clarabel_sparse", sol.status));
        }
        for step in forces.iter_mut() {
            *step = [[0.0; 3]; FEET];
        }
        for k in 0..self.horizon {
            for n in 0..self.stance[k] {
                let f = self.stance_feet[k][n];
                let o = self.u_offset[k] + 3 * n;
                forces[k][f] = [sol.x[o], sol.x[o + 1], sol.x[o + 2]];
            }
        }
        Ok(QpInfo {
            objective: sol.obj_val + self.c,
            iterations: sol.iterations,
        })
    }
}
