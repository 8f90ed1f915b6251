//! A Riccati-based primal-dual interior-point solver for inequality-constrained LQ problems
//!
//! ```text
//! min  sum_k [ 1/2 x'Q x + u'S x + 1/2 u'R u + q'x + r'u ] + 1/2 x_N'Q_N x_N + q_N'x_N
//! s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,   x_0 given,
//!      lb_k <= C_k x_k + D_k u_k <= ub_k              (general rows, either side may be infinite)
//!      lbx_k <= x_k[idxbx_k] <= ubx_k,  lbu_k <= u_k[idxbu_k] <= ubu_k   (box rows)
//!      the same kinds of rows on x_N (no inputs there).
//! ```
//!
//! The input dimension `nu_k` and the number of rows may differ from stage to stage; the state
//! dimension is the same at every node.
//!
//! Every finite side of a row is one inequality `g_i(z) = a_i'z - beta_i >= 0` with a slack
//! `s_i > 0` (`g_i - s_i = 0`) and a multiplier `lam_i > 0`. Each Newton step of the perturbed
//! KKT conditions (`lam_i s_i = sigma mu`) eliminates slacks and multipliers, which leaves an
//! equality-constrained LQ problem whose stage Hessians carry the barrier curvature
//! `Q + C' diag(lam/s) C` (and `S`, `R` alike) and whose gradients carry the residuals. That
//! problem is solved by one backward Riccati recursion and one forward rollout. Mehrotra's
//! predictor-corrector reuses the factorisation of the predictor for the corrector (only the
//! vector part of the recursion runs twice). See `docs/ipm.md` for the method, the stopping
//! rules and the infeasibility test.
//!
//! All storage is made in [`IpmSolver::new`]; [`IpmSolver::solve`] allocates nothing.
#![allow(non_snake_case)]

use crate::riccati::{LqStage, LqTerminal};
use nalgebra::{DMatrix, DVector};
use ocp_core::linalg::{
    all_finite, cholesky_in_place, cholesky_solve_in_place, gemm, gemv, riccati_rollout_step,
    riccati_step, same_bits, schur_update_t, symmetrize, Op, Regularization, RiccatiPolicy,
    RiccatiScratch, RiccatiStage,
};
use thiserror::Error;

/// Bounds on chosen entries of a vector: `lb[i] <= v[idx[i]] <= ub[i]`.
///
/// Either side may be infinite (absent).
#[derive(Debug, Clone, Default)]
pub struct BoxBounds {
    /// Bounded entries.
    pub idx: Vec<usize>,
    /// Lower bounds, one per entry of `idx` (`-inf` for none).
    pub lb: DVector<f64>,
    /// Upper bounds, one per entry of `idx` (`+inf` for none).
    pub ub: DVector<f64>,
}

impl BoxBounds {
    /// No bounds.
    pub fn none() -> Self {
        Self {
            idx: Vec::new(),
            lb: DVector::zeros(0),
            ub: DVector::zeros(0),
        }
    }

    /// Bounds on the entries `idx`.
    pub fn new(idx: Vec<usize>, lb: &[f64], ub: &[f64]) -> Self {
        Self {
            idx,
            lb: DVector::from_row_slice(lb),
            ub: DVector::from_row_slice(ub),
        }
    }

    /// Number of bounded entries.
    pub fn len(&self) -> usize {
        self.idx.len()
    }

    /// Whether no entry is bounded.
    pub fn is_empty(&self) -> bool {
        self.idx.is_empty()
    }
}

/// The inequalities of one stage: general rows `lb <= C x + D u <= ub` and box bounds.
#[derive(Debug, Clone)]
pub struct Inequalities {
    /// State part of the general rows, `nc x nx`.
    pub C: DMatrix<f64>,
    /// Input part of the general rows, `nc x nu` (`nc x 0` at the terminal node).
    pub D: DMatrix<f64>,
    /// Lower bounds of the general rows (`-inf` for none).
    pub lb: DVector<f64>,
    /// Upper bounds of the general rows (`+inf` for none).
    pub ub: DVector<f64>,
    /// Bounds on state entries.
    pub state_bounds: BoxBounds,
    /// Bounds on input entries (must be empty at the terminal node).
    pub input_bounds: BoxBounds,
}

impl Inequalities {
    /// No inequalities for a stage of `nx` states and `nu` inputs.
    pub fn none(nx: usize, nu: usize) -> Self {
        Self {
            C: DMatrix::zeros(0, nx),
            D: DMatrix::zeros(0, nu),
            lb: DVector::zeros(0),
            ub: DVector::zeros(0),
            state_bounds: BoxBounds::none(),
            input_bounds: BoxBounds::none(),
        }
    }

    /// General rows `lb <= C x + D u <= ub` (no box bounds yet).
    pub fn general(C: DMatrix<f64>, D: DMatrix<f64>, lb: &[f64], ub: &[f64]) -> Self {
        Self {
            C,
            D,
            lb: DVector::from_row_slice(lb),
            ub: DVector::from_row_slice(ub),
            state_bounds: BoxBounds::none(),
            input_bounds: BoxBounds::none(),
        }
    }

    /// Adds (replaces) the state box bounds.
    pub fn with_state_bounds(mut self, bounds: BoxBounds) -> Self {
        self.state_bounds = bounds;
        self
    }

    /// Adds (replaces) the input box bounds.
    pub fn with_input_bounds(mut self, bounds: BoxBounds) -> Self {
        self.input_bounds = bounds;
        self
    }

    /// Number of general rows.
    pub fn rows(&self) -> usize {
        self.C.nrows()
    }

    fn check(&self, stage: usize, nx: usize, nu: usize) -> Result<(), IpmError> {
        let nc = self.C.nrows();
        dim(stage, "C columns", nx, self.C.ncols())?;
        dim(stage, "D rows", nc, self.D.nrows())?;
        dim(stage, "D columns", nu, self.D.ncols())?;
        dim(stage, "lb length", nc, self.lb.len())?;
        dim(stage, "ub length", nc, self.ub.len())?;
        finite(stage, "C", self.C.as_slice())?;
        finite(stage, "D", self.D.as_slice())?;
        for (what, b, n) in [
            ("state bounds", &self.state_bounds, nx),
            ("input bounds", &self.input_bounds, nu),
        ] {
            dim(stage, "box lb length", b.idx.len(), b.lb.len())?;
            dim(stage, "box ub length", b.idx.len(), b.ub.len())?;
            if let Some(&index) = b.idx.iter().find(|&&i| i >= n) {
                return Err(IpmError::BoundIndex {
                    stage,
                    what,
                    index,
                    len: n,
                });
            }
        }
        for (what, lb, ub) in [
            ("general row bounds", &self.lb, &self.ub),
            ("state bounds", &self.state_bounds.lb, &self.state_bounds.ub),
            ("input bounds", &self.input_bounds.lb, &self.input_bounds.ub),
        ] {
            for i in 0..lb.len() {
                // NaN anywhere, a lower bound of +inf or an upper bound of -inf is no bound.
                if lb[i].is_nan() || ub[i].is_nan() || lb[i] == f64::INFINITY {
                    return Err(IpmError::InvalidBound {
                        stage,
                        what,
                        row: i,
                    });
                }
                if ub[i] == f64::NEG_INFINITY {
                    return Err(IpmError::InvalidBound {
                        stage,
                        what,
                        row: i,
                    });
                }
            }
        }
        Ok(())
    }
}

/// One stage of a constrained LQ problem: the LQ data and its inequalities.
#[derive(Debug, Clone)]
pub struct ConstrainedLqStage {
    /// Dynamics and cost.
    pub lq: LqStage,
    /// Inequalities on `x_k`, `u_k`.
    pub ineq: Inequalities,
}

impl ConstrainedLqStage {
    /// A stage, with its dimensions checked (`nx` from `A`, `nu` from `B`).
    ///
    /// # Errors
    /// [`IpmError::Dimension`] on a shape mismatch (stage index reported as 0).
    pub fn new(lq: LqStage, ineq: Inequalities) -> Result<Self, IpmError> {
        let s = Self { lq, ineq };
        s.check(0, s.lq.A.nrows())?;
        Ok(s)
    }

    /// Input dimension of the stage.
    pub fn nu(&self) -> usize {
        self.lq.B.ncols()
    }

    fn check(&self, stage: usize, nx: usize) -> Result<(), IpmError> {
        let s = &self.lq;
        let nu = s.B.ncols();
        dim(stage, "A rows", nx, s.A.nrows())?;
        dim(stage, "A columns", nx, s.A.ncols())?;
        dim(stage, "B rows", nx, s.B.nrows())?;
        dim(stage, "b length", nx, s.b.len())?;
        dim(stage, "Q rows", nx, s.Q.nrows())?;
        dim(stage, "Q columns", nx, s.Q.ncols())?;
        dim(stage, "S rows", nu, s.S.nrows())?;
        dim(stage, "S columns", nx, s.S.ncols())?;
        dim(stage, "R rows", nu, s.R.nrows())?;
        dim(stage, "R columns", nu, s.R.ncols())?;
        dim(stage, "q length", nx, s.q.len())?;
        dim(stage, "r length", nu, s.r.len())?;
        for (what, v) in [
            ("A", s.A.as_slice()),
            ("B", s.B.as_slice()),
            ("b", s.b.as_slice()),
            ("Q", s.Q.as_slice()),
            ("S", s.S.as_slice()),
            ("R", s.R.as_slice()),
            ("q", s.q.as_slice()),
            ("r", s.r.as_slice()),
        ] {
            finite(stage, what, v)?;
        }
        self.ineq.check(stage, nx, nu)
    }
}

/// The terminal node of a constrained LQ problem.
#[derive(Debug, Clone)]
pub struct ConstrainedLqTerminal {
    /// Terminal cost.
    pub lq: LqTerminal,
    /// Inequalities on `x_N` (`D` with zero columns, no input bounds).
    pub ineq: Inequalities,
}

impl ConstrainedLqTerminal {
    /// A terminal node, with its dimensions checked.
    ///
    /// # Errors
    /// [`IpmError::Dimension`] on a shape mismatch.
    pub fn new(lq: LqTerminal, ineq: Inequalities) -> Result<Self, IpmError> {
        let t = Self { lq, ineq };
        t.check(0, t.lq.Q.nrows())?;
        Ok(t)
    }

    fn check(&self, stage: usize, nx: usize) -> Result<(), IpmError> {
        dim(stage, "Q_N rows", nx, self.lq.Q.nrows())?;
        dim(stage, "Q_N columns", nx, self.lq.Q.ncols())?;
        dim(stage, "q_N length", nx, self.lq.q.len())?;
        finite(stage, "Q_N", self.lq.Q.as_slice())?;
        finite(stage, "q_N", self.lq.q.as_slice())?;
        self.ineq.check(stage, nx, 0)
    }
}

/// An inequality-constrained LQ problem over `N = stages.len()` stages.
#[derive(Debug, Clone)]
pub struct ConstrainedLq {
    /// Stages `0..N`.
    pub stages: Vec<ConstrainedLqStage>,
    /// Node `N`.
    pub terminal: ConstrainedLqTerminal,
}

impl ConstrainedLq {
    /// A problem, with every stage's dimensions checked against the terminal's `nx`.
    ///
    /// # Errors
    /// [`IpmError`] naming the stage and the mismatching item.
    pub fn new(
        stages: Vec<ConstrainedLqStage>,
        terminal: ConstrainedLqTerminal,
    ) -> Result<Self, IpmError> {
        let p = Self { stages, terminal };
        p.check()?;
        Ok(p)
    }

    /// State dimension.
    pub fn nx(&self) -> usize {
        self.terminal.lq.Q.nrows()
    }

    /// Number of stages `N`.
    pub fn horizon(&self) -> usize {
        self.stages.len()
    }

    /// Checks shapes, finiteness of the data, and bound sanity.
    ///
    /// # Errors
    /// [`IpmError`] naming the stage and the offending item.
    pub fn check(&self) -> Result<(), IpmError> {
        let nx = self.nx();
        if self.stages.is_empty() {
            return Err(IpmError::Dimension {
                stage: 0,
                what: "horizon",
                expected: 1,
                found: 0,
            });
        }
        for (k, s) in self.stages.iter().enumerate() {
            s.check(k, nx)?;
        }
        self.terminal.check(self.stages.len(), nx)
    }

    /// Objective of a trajectory (`xs` has `N + 1` entries, `us` has `N`).
    ///
    /// # Panics
    /// When the trajectory has fewer entries than that, or entries of other sizes than the
    /// stages'.
    pub fn objective(&self, xs: &[DVector<f64>], us: &[DVector<f64>]) -> f64 {
        self.objective_with(xs, us, |_, _, m, a, b| quad(m, a, b))
    }

    /// [`ConstrainedLq::objective`] with each quadratic form `a' M b` computed by `form(k,
    /// block, M, a, b)` (node `k`, which of `Q`, `S`, `R`); the sums around them in one order.
    fn objective_with(
        &self,
        xs: &[DVector<f64>],
        us: &[DVector<f64>],
        form: impl Fn(usize, Block, &DMatrix<f64>, &DVector<f64>, &DVector<f64>) -> f64,
    ) -> f64 {
        let mut f = 0.0;
        for (k, s) in self.stages.iter().enumerate() {
            let (x, u) = (&xs[k], &us[k]);
            let l = &s.lq;
            f += 0.5 * form(k, Block::Q, &l.Q, x, x)
                + form(k, Block::S, &l.S, u, x)
                + 0.5 * form(k, Block::R, &l.R, u, u);
            f += l.q.dot(x) + l.r.dot(u);
        }
        let n = self.stages.len();
        let x = &xs[n];
        f + 0.5 * form(n, Block::Q, &self.terminal.lq.Q, x, x) + self.terminal.lq.q.dot(x)
    }
}

/// A block of a node's cost Hessian.
#[derive(Clone, Copy)]
enum Block {
    Q,
    S,
    R,
}

/// `a' M b` without temporaries.
fn quad(m: &DMatrix<f64>, a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    let r = m.nrows();
    if r == 0 {
        return 0.0;
    }
    let (a, b) = (&a.as_slice()[..r], b.as_slice());
    let mut s = 0.0;
    for (col, &bj) in m.as_slice().chunks_exact(r).zip(b) {
        let mut c = 0.0;
        for (&ai, &mij) in a.iter().zip(col) {
            c += ai * mij;
        }
        s += c * bj;
    }
    s
}

/// `out = diag(w) m`, column by column through the slices.
fn scale_rows(out: &mut DMatrix<f64>, w: &DVector<f64>, m: &DMatrix<f64>) {
    let r = m.nrows();
    if r == 0 {
        return;
    }
    for (oc, mc) in out
        .as_mut_slice()
        .chunks_exact_mut(r)
        .zip(m.as_slice().chunks_exact(r))
    {
        for ((o, &v), &wi) in oc.iter_mut().zip(mc).zip(w.as_slice()) {
            *o = wi * v;
        }
    }
}

fn dim(stage: usize, what: &'static str, expected: usize, found: usize) -> Result<(), IpmError> {
    if expected == found {
        Ok(())
    } else {
        Err(IpmError::Dimension {
            stage,
            what,
            expected,
            found,
        })
    }
}

fn finite(stage: usize, what: &'static str, v: &[f64]) -> Result<(), IpmError> {
    // A vectorised pass on every solve; the index is searched only when something is wrong.
    if !all_finite(v) {
        let index = v.iter().position(|x| !x.is_finite()).unwrap_or(0);
        return Err(IpmError::NonFinite { stage, what, index });
    }
    Ok(())
}

/// Misuse found before any iteration runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum IpmError {
    /// A block has the wrong shape.
    #[error("stage {stage}: {what} is {found}, expected {expected}")]
    Dimension {
        /// Stage (`N` for the terminal node).
        stage: usize,
        /// Which item.
        what: &'static str,
        /// Needed size.
        expected: usize,
        /// Given size.
        found: usize,
    },
    /// A data block holds NaN or an infinity.
    #[error("stage {stage}: {what} has a non-finite entry at index {index}")]
    NonFinite {
        /// Stage (`N` for the terminal node).
        stage: usize,
        /// Which block.
        what: &'static str,
        /// Column-major index of the first offending entry.
        index: usize,
    },
    /// A box bound names an entry out of range.
    #[error("stage {stage}: {what} index {index} out of range (dimension {len})")]
    BoundIndex {
        /// Stage.
        stage: usize,
        /// Which bounds.
        what: &'static str,
        /// The index.
        index: usize,
        /// The dimension.
        len: usize,
    },
    /// A bound is NaN, a lower bound is `+inf` or an upper bound `-inf`.
    #[error("stage {stage}: {what} row {row} is NaN, a lower bound +inf or an upper bound -inf")]
    InvalidBound {
        /// Stage.
        stage: usize,
        /// Which bounds.
        what: &'static str,
        /// Row.
        row: usize,
    },
    /// The problem's horizon or a stage's size differs from the one the solver was set up for.
    #[error("problem structure changed since set-up: {0}")]
    StructureChanged(&'static str),
    /// The initial state or a guess has the wrong length or is not finite.
    #[error("{0} has the wrong length or a non-finite entry")]
    BadVector(&'static str),
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Settings(&'static str),
}

/// Settings of the interior-point solver.
#[derive(Debug, Clone, PartialEq)]
pub struct IpmSettings {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Tolerance on the primal residual (dynamics and `g - s`, infinity norm), relative to
    /// `1 + ` the largest of `|b|`, `|x_0|` and the finite bounds.
    pub tol_primal: f64,
    /// Tolerance on the stationarity residual (infinity norm), relative to `1 + ` the largest
    /// gradient entry.
    pub tol_dual: f64,
    /// Tolerance on the largest complementarity product `s_i lam_i`, relative to `1 + ` the
    /// largest gradient entry.
    pub tol_mu: f64,
    /// Tolerance of the infeasibility certificate (normalised multipliers).
    pub tol_infeasible: f64,
    /// Fraction-to-boundary factor `tau` in `(0, 1)`.
    pub fraction_to_boundary: f64,
    /// Start from the solver's current primal and dual iterate (the last solution, or what
    /// [`IpmSolver::set_initial_guess`] set) instead of a cold start.
    pub warm_start: bool,
    /// Slacks and multipliers of a warm start are raised to at least this value.
    pub warm_start_margin: f64,
    /// A warm-started solve that goes this many iterations without halving its largest
    /// residual (primal, stationarity or complementarity, each relative to its tolerance)
    /// starts again, once, from the cold start (`0`: never; the iteration limit counts both
    /// parts). A warm start can stall where a row changes activity between solves: on the
    /// planner's hard-bounds closed loops 2 of 2534 (Fig. 5) and 15 of 4399 (team of four)
    /// warm starts ran to the iteration limit, and those 15 converge cold in 4-7 iterations
    /// (docs/ipm.md, "Warm start"). A warm start that fails in another way (a numerical
    /// failure, an infeasibility certificate) is reported, not retried.
    pub warm_start_patience: usize,
    /// Where a cold start puts the slacks and multipliers.
    pub cold_start: ColdStart,
}

/// Where a cold start (no warm start, or a warm start out of patience) puts the slacks and
/// multipliers; the primal iterate starts at zero either way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ColdStart {
    /// `s = max(g, 1)`, `lam = 1` (the interior-point solver's default; the SQP's QPs default
    /// to `Centred`, `SqpSettings::qp_cold_start`).
    Unit,
    /// `s = max(g, slack_floor)`, `lam = mu0 / s`: every side starts with the complementarity
    /// product `mu0`.
    Centred {
        /// The starting complementarity product.
        mu0: f64,
        /// The smallest starting slack.
        slack_floor: f64,
    },
}

impl Default for IpmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tol_primal: 1e-8,
            tol_dual: 1e-8,
            tol_mu: 1e-8,
            tol_infeasible: 1e-9,
            fraction_to_boundary: 0.995,
            warm_start: false,
            warm_start_margin: 1e-2,
            warm_start_patience: 10,
            cold_start: ColdStart::Unit,
        }
    }
}

impl IpmSettings {
    fn check(&self) -> Result<(), IpmError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(pos(self.tol_primal)
            && pos(self.tol_dual)
            && pos(self.tol_mu)
            && pos(self.tol_infeasible))
        {
            return Err(IpmError::Settings("tolerances must be finite and positive"));
        }
        if !(self.fraction_to_boundary > 0.0 && self.fraction_to_boundary < 1.0) {
            return Err(IpmError::Settings("fraction_to_boundary must be in (0, 1)"));
        }
        if !pos(self.warm_start_margin) {
            return Err(IpmError::Settings("warm_start_margin must be positive"));
        }
        if let ColdStart::Centred { mu0, slack_floor } = self.cold_start {
            if !(pos(mu0) && pos(slack_floor)) {
                return Err(IpmError::Settings(
                    "cold_start: mu0 and slack_floor must be finite and positive",
                ));
            }
        }
        Ok(())
    }
}

/// Outcome of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpmStatus {
    /// All residuals below their tolerances.
    Solved,
    /// The iteration limit was reached first.
    MaxIterations,
    /// The inequalities contradict each other or the dynamics: a Farkas certificate was found
    /// (or a row has `lb > ub`); [`IpmReport::infeasible_row`] names the row.
    PrimalInfeasible,
    /// The iterates diverge with a vanishing primal residual: the objective is unbounded
    /// below on the feasible set.
    DualInfeasible,
    /// A factorisation failed beyond regularisation, or a non-finite number appeared.
    NumericalFailure,
    /// The factorisation failed at an iterate whose residuals were all within 100 times the
    /// tolerances: the returned point is that iterate.
    AlmostSolved,
}

/// Kind of an inequality row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// Row `row` of `lb <= C x + D u <= ub`.
    General,
    /// Entry `row` of the state box bounds (state index `state_bounds.idx[row]`).
    StateBound,
    /// Entry `row` of the input box bounds (input index `input_bounds.idx[row]`).
    InputBound,
}

/// Which side of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoundSide {
    /// The lower bound.
    Lower,
    /// The upper bound.
    Upper,
}

/// One side of one inequality row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowRef {
    /// Stage (`N` for the terminal node).
    pub stage: usize,
    /// Kind of row.
    pub kind: RowKind,
    /// Row within its kind (position in the index list for box bounds).
    pub row: usize,
    /// Side.
    pub side: BoundSide,
}

/// Result of [`IpmSolver::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct IpmReport {
    /// Outcome.
    pub status: IpmStatus,
    /// Newton steps taken.
    pub iterations: usize,
    /// Objective at the returned point.
    pub objective: f64,
    /// Primal residual (dynamics and inequality, infinity norm) at the returned point.
    pub primal_residual: f64,
    /// Stationarity residual (infinity norm) at the returned point.
    pub dual_residual: f64,
    /// Mean complementarity `s'lam / m` (0 without inequalities).
    pub mu: f64,
    /// Largest complementarity product `s_i lam_i` (the stopping test uses this one).
    pub complementarity: f64,
    /// For [`IpmStatus::PrimalInfeasible`]: the row with the largest normalised multiplier in
    /// the certificate (or the row with `lb > ub`).
    pub infeasible_row: Option<RowRef>,
    /// For [`IpmStatus::NumericalFailure`]: the stage whose factorisation failed, if any.
    pub failed_stage: Option<usize>,
    /// Regularisations of the Riccati recursion over the solve.
    pub regularizations: usize,
    /// Whether a warm start stalled (`IpmSettings::warm_start_patience`) and the solve started
    /// again cold; `iterations` counts both parts.
    pub restarted: bool,
}

impl IpmReport {
    fn empty() -> Self {
        Self {
            status: IpmStatus::MaxIterations,
            iterations: 0,
            objective: 0.0,
            primal_residual: 0.0,
            dual_residual: 0.0,
            mu: 0.0,
            complementarity: 0.0,
            infeasible_row: None,
            failed_stage: None,
            regularizations: 0,
            restarted: false,
        }
    }
}

/// [`IpmStatus::AlmostSolved`] accepts residuals up to this factor above the tolerances.
const ALMOST_FACTOR: f64 = 100.0;

/// One finite side of a row as `g = sign * (a'z) - beta >= 0`.
#[derive(Debug, Clone, Copy)]
struct Ineq {
    kind: RowKind,
    row: usize,
    /// State or input index for box rows.
    var: usize,
    sign: f64,
    beta: f64,
}

/// Per-node storage (`nu = 0` at the terminal node).
#[derive(Debug, Clone)]
struct Node {
    nu: usize,
    // Barrier-modified Hessians and gradients.
    /// Whether `Qt` and `St` hold the barrier-modified `Q` and `S`. When false the barrier
    /// left them unchanged, they are not formed (they hold stale values from an earlier
    /// iteration), and every reader must take the stage's own `Q` and `S` instead.
    barrier_on_states: bool,
    Qt: DMatrix<f64>,
    St: DMatrix<f64>,
    Rt: DMatrix<f64>,
    qt: DVector<f64>,
    rt: DVector<f64>,
    // Riccati.
    /// The gain transposed, `K'` (`nx x nu`).
    Kt: DMatrix<f64>,
    kff: DVector<f64>,
    P: DMatrix<f64>,
    p: DVector<f64>,
    Quu: DMatrix<f64>,
    /// `Qux' = S' + A' P_{k+1} B` (`nx x nu`).
    Quxt: DMatrix<f64>,
    /// `P_{k+1} A` (`= (A'P_{k+1})'`).
    AtP: DMatrix<f64>,
    /// `P_{k+1} B`.
    PB: DMatrix<f64>,
    /// Whether this stage's Newton steps take the stacked Riccati step
    /// ([`ocp_core::linalg::riccati_step`]) instead of the sparse-aware recursion: decided at
    /// each factorisation, when neither `A` nor `B` is sparse enough for the compressed
    /// products.
    stacked: bool,
    /// The gain `K` of the stacked step (`nu x nx`; `Kt` is its transpose).
    K: DMatrix<f64>,
    /// The stacked step's scratch, for this stage's size.
    ric: RiccatiScratch,
    // Compressed copies of the stage data (refreshed each solve).
    sa: Sparse,
    sb: Sparse,
    sq: Sparse,
    ss: Sparse,
    sr: Sparse,
    sc: Sparse,
    sd: Sparse,
    /// Whether the stage's `A`, `B`, `Q` and `R` are all too dense for the compressed
    /// products: the residuals and the corrector then read the stacked copies `hzz` and `fz`,
    /// three products a stage instead of eight.
    dense_stage: bool,
    /// `[Q S'; S R]` (`nx + nu` square; valid when `dense_stage`).
    hzz: DMatrix<f64>,
    /// `[A B]` (`nx x (nx + nu)`; valid when `dense_stage`).
    fz: DMatrix<f64>,
    /// `(x, u)` stacked, and the products `[Q S'; S R] (x, u)` and `[A B]' v`.
    zv: DVector<f64>,
    hz: DVector<f64>,
    ftv: DVector<f64>,
    pb: DVector<f64>,
    /// `P_{k+1} d_k` (the same for predictor and corrector).
    pd: DVector<f64>,
    diag: DVector<f64>,
    // Inequalities.
    cz: DVector<f64>,
    wrow: DVector<f64>,
    nurow: DVector<f64>,
    WC: DMatrix<f64>,
    WD: DMatrix<f64>,
    ineqs: Vec<Ineq>,
    /// Where the general rows' sides end in `ineqs`, and where the state bounds' end (the
    /// input bounds' follow): `build_ineqs` pushes them in that order, so the per-side loops
    /// run over three ranges of one kind each instead of matching every side's kind.
    kind_ends: [usize; 2],
    az: Vec<f64>,
    s: Vec<f64>,
    lam: Vec<f64>,
    ds: Vec<f64>,
    dlam: Vec<f64>,
    rc: Vec<f64>,
    // Net multipliers per row (lower minus upper).
    y_gen: DVector<f64>,
    y_bx: DVector<f64>,
    y_bu: DVector<f64>,
    /// `g - s` per side.
    rp: Vec<f64>,
    /// Dynamics defect `A x + B u + b - x_{k+1}`.
    defect: DVector<f64>,
    /// Stationarity residuals in `x_k` (zero at `k = 0`) and `u_k`.
    rdx: DVector<f64>,
    rdu: DVector<f64>,
    // Scratch.
    rx: DVector<f64>,
    ru: DVector<f64>,
}

impl Node {
    fn new(nx: usize, nu: usize, nc: usize, nbx: usize, nbu: usize) -> Self {
        let cap = 2 * (nc + nbx + nbu);
        Self {
            nu,
            barrier_on_states: true,
            Qt: DMatrix::zeros(nx, nx),
            St: DMatrix::zeros(nu, nx),
            Rt: DMatrix::zeros(nu, nu),
            qt: DVector::zeros(nx),
            rt: DVector::zeros(nu),
            Kt: DMatrix::zeros(nx, nu),
            kff: DVector::zeros(nu),
            P: DMatrix::zeros(nx, nx),
            p: DVector::zeros(nx),
            Quu: DMatrix::zeros(nu, nu),
            Quxt: DMatrix::zeros(nx, nu),
            AtP: DMatrix::zeros(nx, nx),
            PB: DMatrix::zeros(nx, nu),
            stacked: false,
            K: DMatrix::zeros(nu, nx),
            ric: RiccatiScratch::new(nx, nu),
            sa: Sparse::new(nx, nx),
            sb: Sparse::new(nx, nu),
            sq: Sparse::new(nx, nx),
            ss: Sparse::new(nu, nx),
            sr: Sparse::new(nu, nu),
            sc: Sparse::new(nc, nx),
            sd: Sparse::with_rows(nc, nu),
            dense_stage: false,
            hzz: DMatrix::zeros(nx + nu, nx + nu),
            fz: DMatrix::zeros(nx, nx + nu),
            zv: DVector::zeros(nx + nu),
            hz: DVector::zeros(nx + nu),
            ftv: DVector::zeros(nx + nu),
            pb: DVector::zeros(nx),
            pd: DVector::zeros(nx),
            diag: DVector::zeros(nu),
            cz: DVector::zeros(nc),
            wrow: DVector::zeros(nc),
            nurow: DVector::zeros(nc),
            WC: DMatrix::zeros(nc, nx),
            WD: DMatrix::zeros(nc, nu),
            ineqs: Vec::with_capacity(cap),
            kind_ends: [0, 0],
            az: vec![0.0; cap],
            s: vec![0.0; cap],
            lam: vec![0.0; cap],
            ds: vec![0.0; cap],
            dlam: vec![0.0; cap],
            rc: vec![0.0; cap],
            y_gen: DVector::zeros(nc),
            y_bx: DVector::zeros(nbx),
            y_bu: DVector::zeros(nbu),
            rp: vec![0.0; cap],
            defect: DVector::zeros(nx),
            rdx: DVector::zeros(nx),
            rdu: DVector::zeros(nu),
            rx: DVector::zeros(nx),
            ru: DVector::zeros(nu),
        }
    }

    fn m(&self) -> usize {
        self.ineqs.len()
    }

    /// Refreshes the compressed copies of stage `k`'s data (node `N`: `Q_N`, `C_N`).
    fn refresh_sparse(&mut self, problem: &ConstrainedLq, k: usize) {
        if k < problem.horizon() {
            let st = &problem.stages[k];
            let l = &st.lq;
            self.sa.refresh(&l.A);
            self.sb.refresh(&l.B);
            self.sq.refresh(&l.Q);
            self.ss.refresh(&l.S);
            self.sr.refresh(&l.R);
            self.sc.refresh(&st.ineq.C);
            self.sd.refresh(&st.ineq.D);
            // (A stage without inputs never qualifies: an empty `B` or `R` counts as sparse.)
            self.dense_stage = !(self.sa.sparse_axpy
                || self.sb.sparse_axpy
                || self.sq.sparse_axpy
                || self.sr.sparse_axpy);
            if self.dense_stage {
                let (nx, nu) = (l.A.nrows(), l.B.ncols());
                // Column-major: `[A B]` is `A`'s columns then `B`'s.
                let f = self.fz.as_mut_slice();
                f[..nx * nx].copy_from_slice(l.A.as_slice());
                f[nx * nx..].copy_from_slice(l.B.as_slice());
                let nz = nx + nu;
                let h = self.hzz.as_mut_slice();
                for j in 0..nx {
                    let col = &mut h[j * nz..(j + 1) * nz];
                    col[..nx].copy_from_slice(&l.Q.as_slice()[j * nx..(j + 1) * nx]);
                    col[nx..].copy_from_slice(&l.S.as_slice()[j * nu..(j + 1) * nu]);
                }
                for j in 0..nu {
                    let col = &mut h[(nx + j) * nz..(nx + j + 1) * nz];
                    for (i, c) in col[..nx].iter_mut().enumerate() {
                        *c = l.S[(j, i)];
                    }
                    col[nx..].copy_from_slice(&l.R.as_slice()[j * nu..(j + 1) * nu]);
                }
            }
        } else {
            let t = &problem.terminal;
            self.sq.refresh(&t.lq.Q);
            self.sc.refresh(&t.ineq.C);
        }
    }

    /// Rebuilds the list of finite sides from the current bounds (within capacity).
    fn build_ineqs(&mut self, ineq: &Inequalities) {
        self.ineqs.clear();
        for j in 0..ineq.lb.len() {
            push_sides(
                &mut self.ineqs,
                RowKind::General,
                j,
                0,
                ineq.lb[j],
                ineq.ub[j],
            );
        }
        self.kind_ends[0] = self.ineqs.len();
        let b = &ineq.state_bounds;
        for i in 0..b.idx.len() {
            push_sides(
                &mut self.ineqs,
                RowKind::StateBound,
                i,
                b.idx[i],
                b.lb[i],
                b.ub[i],
            );
        }
        self.kind_ends[1] = self.ineqs.len();
        let b = &ineq.input_bounds;
        for i in 0..b.idx.len() {
            push_sides(
                &mut self.ineqs,
                RowKind::InputBound,
                i,
                b.idx[i],
                b.lb[i],
                b.ub[i],
            );
        }
        debug_assert!(self.ineqs[..self.kind_ends[0]]
            .iter()
            .all(|c| c.kind == RowKind::General));
        debug_assert!(self.ineqs[self.kind_ends[0]..self.kind_ends[1]]
            .iter()
            .all(|c| c.kind == RowKind::StateBound));
        debug_assert!(self.ineqs[self.kind_ends[1]..]
            .iter()
            .all(|c| c.kind == RowKind::InputBound));
    }

    /// The sides of `ineqs` by kind: general rows, state bounds, input bounds.
    fn kind_ranges(&self) -> [std::ops::Range<usize>; 3] {
        let [g, b] = self.kind_ends;
        [0..g, g..b, b..self.ineqs.len()]
    }

    /// `az_i = sign_i a_i'z` at `(x, u)`.
    fn eval_az(&mut self, ineq: &Inequalities, x: &DVector<f64>, u: &DVector<f64>) {
        self.eval_cz(ineq, x.as_slice(), u.as_slice());
        // Slices, not nalgebra's generic indexing, in the per-row loops.
        let (cz, xv, uv) = (self.cz.as_slice(), x.as_slice(), u.as_slice());
        let [gen, sb, ib] = self.kind_ranges();
        let (az, ineqs) = (self.az.as_mut_slice(), &self.ineqs);
        for (a, c) in az[gen.clone()].iter_mut().zip(&ineqs[gen]) {
            *a = c.sign * cz[c.row];
        }
        for (a, c) in az[sb.clone()].iter_mut().zip(&ineqs[sb]) {
            *a = c.sign * xv[c.var];
        }
        for (a, c) in az[ib.clone()].iter_mut().zip(&ineqs[ib]) {
            *a = c.sign * uv[c.var];
        }
    }

    /// `cz = C x + D u` for the general rows (nothing without them).
    fn eval_cz(&mut self, ineq: &Inequalities, x: &[f64], u: &[f64]) {
        if !self.cz.is_empty() {
            self.cz.as_mut_slice().fill(0.0);
            self.sc.gemv_n(self.cz.as_mut_slice(), 1.0, &ineq.C, x);
            if self.nu > 0 {
                self.sd.gemv_n(self.cz.as_mut_slice(), 1.0, &ineq.D, u);
            }
        }
    }

    /// The sides' part of the residuals at `(x, u)`, one pass per kind: `rp = g - s` after the
    /// slack reset, the complementarity products into `comp` (summed in side order) and
    /// `max_comp`, the largest `|rp|` into `rp_max`, and `G'lam` into `rx`, `ru` (the same
    /// sums as [`IpmSolver::gty_node`]).
    fn side_residuals(
        &mut self,
        ineq: &Inequalities,
        x: &[f64],
        u: &[f64],
        rp_max: &mut f64,
        comp: &mut f64,
        max_comp: &mut f64,
    ) {
        self.eval_cz(ineq, x, u);
        self.rx.as_mut_slice().fill(0.0);
        self.ru.as_mut_slice().fill(0.0);
        self.nurow.as_mut_slice().fill(0.0);
        let [gen, sb, ib] = self.kind_ranges();
        let Node {
            ineqs,
            s,
            lam,
            rp,
            cz,
            rx,
            ru,
            nurow,
            nu,
            sc,
            sd,
            ..
        } = self;
        // One side from its signed row value `az` and multiplier `l`: updates its slack,
        // writes its `g - s`, returns `sign * lam` for `G'lam`.
        let mut side = |az: f64, c: &Ineq, s: &mut f64, l: f64, r_out: &mut f64| -> f64 {
            let g = az - c.beta;
            let r = g - *s;
            // Slack reset: once g - s is down to a small fraction of s (or to round-off),
            // s = g. Otherwise the round-off left in g - s enters the Newton gradients as
            // lam (g - s) / s, which grows without bound as s -> 0 and stalled the
            // stationarity residual near 1e-8.
            let roundoff = 1e-14 * (1.0 + c.beta.abs() + az.abs());
            if g > 0.0 && (r.abs() <= 1e-3 * *s || r.abs() <= roundoff) {
                *s = g;
            }
            *r_out = g - *s;
            *rp_max = rp_max.max(r_out.abs());
            *comp += *s * l;
            *max_comp = max_comp.max(*s * l);
            c.sign * l
        };
        let (czv, rxv, ruv, nr) = (
            cz.as_slice(),
            rx.as_mut_slice(),
            ru.as_mut_slice(),
            nurow.as_mut_slice(),
        );
        for (c, s, l, r) in sides_of(gen, ineqs, s, lam, rp) {
            nr[c.row] += side(c.sign * czv[c.row], c, s, l, r);
        }
        for (c, s, l, r) in sides_of(sb, ineqs, s, lam, rp) {
            rxv[c.var] += side(c.sign * x[c.var], c, s, l, r);
        }
        for (c, s, l, r) in sides_of(ib, ineqs, s, lam, rp) {
            ruv[c.var] += side(c.sign * u[c.var], c, s, l, r);
        }
        if !nurow.is_empty() {
            sc.gemv_t(rx.as_mut_slice(), 1.0, &ineq.C, nurow.as_slice());
            if *nu > 0 {
                sd.gemv_t(ru.as_mut_slice(), 1.0, &ineq.D, nurow.as_slice());
            }
        }
    }

    /// The slack and multiplier steps for the Newton step `(dx, du)`, one pass per kind:
    /// `ds = a'dz + rp`, `dlam = -(rc + lam ds) / s`.
    fn side_steps(&mut self, ineq: &Inequalities, dx: &[f64], du: &[f64]) {
        self.eval_cz(ineq, dx, du);
        let [gen, sb, ib] = self.kind_ranges();
        let Node {
            ineqs,
            s,
            lam,
            rp,
            rc,
            ds,
            dlam,
            cz,
            ..
        } = self;
        let czv = cz.as_slice();
        // Each kind's sides by zipped slices, with the row value `v` read by `value`:
        // ds = sign v + rp, dlam = -(rc + lam ds) / s.
        let mut steps = |r: std::ops::Range<usize>, value: &dyn Fn(&Ineq) -> f64| {
            let sides = ineqs[r.clone()]
                .iter()
                .zip(&s[r.clone()])
                .zip(&lam[r.clone()])
                .zip(&rp[r.clone()])
                .zip(&rc[r.clone()])
                .zip(&mut ds[r.clone()])
                .zip(&mut dlam[r]);
            for ((((((c, s), l), p), q), ds), dl) in sides {
                let d = c.sign * value(c) + p;
                *ds = d;
                *dl = -(q + l * d) / s;
            }
        };
        steps(gen, &|c| czv[c.row]);
        steps(sb, &|c| dx[c.var]);
        steps(ib, &|c| du[c.var]);
    }

    /// Barrier-modified Hessians from `lam / s`.
    fn form_hessians(
        &mut self,
        ineq: &Inequalities,
        Q: &DMatrix<f64>,
        S: &DMatrix<f64>,
        R: &DMatrix<f64>,
    ) {
        let [gen, sb, ib] = self.kind_ranges();
        // Without state bounds and without a state part in the rows the barrier leaves `Q` and
        // `S` as they are: they are then read from the stage instead of copied.
        self.barrier_on_states = !sb.is_empty() || (!self.wrow.is_empty() && !self.sc.is_zero());
        if self.barrier_on_states {
            self.Qt.as_mut_slice().copy_from_slice(Q.as_slice());
            self.St.as_mut_slice().copy_from_slice(S.as_slice());
        }
        self.Rt.as_mut_slice().copy_from_slice(R.as_slice());
        self.wrow.as_mut_slice().fill(0.0);
        let (nx, nu) = (self.Qt.nrows(), self.Rt.nrows());
        let (wrow, qt, rt) = (
            self.wrow.as_mut_slice(),
            self.Qt.as_mut_slice(),
            self.Rt.as_mut_slice(),
        );
        let (lam, sl) = (self.lam.as_slice(), self.s.as_slice());
        let ineqs = &self.ineqs;
        // Each kind's sides by zipped slices: `(side, lam / s)`.
        let weights = |r: std::ops::Range<usize>| {
            ineqs[r.clone()]
                .iter()
                .zip(&lam[r.clone()])
                .zip(&sl[r])
                .map(|((c, l), s)| (c, l / s))
        };
        for (c, w) in weights(gen) {
            wrow[c.row] += w;
        }
        for (c, w) in weights(sb) {
            qt[c.var * (nx + 1)] += w;
        }
        for (c, w) in weights(ib) {
            rt[c.var * (nu + 1)] += w;
        }
        let nc = self.wrow.len();
        if nc > 0 {
            // Rows without a state part (C = 0, e.g. input-only rows) add to R only.
            if !self.sc.is_zero() {
                scale_rows(&mut self.WC, &self.wrow, &ineq.C);
                self.sc.t_times_dense(&mut self.Qt, &ineq.C, &self.WC);
                if self.nu > 0 {
                    self.sd.t_times_dense(&mut self.St, &ineq.D, &self.WC);
                }
            }
            if self.nu > 0 && !self.sd.is_zero() {
                if self.sd.sparse_axpy {
                    // Rows of a few entries (a friction pyramid's): only their products.
                    self.sd
                        .add_weighted_gram(&mut self.Rt, self.wrow.as_slice());
                } else {
                    scale_rows(&mut self.WD, &self.wrow, &ineq.D);
                    self.sd.t_times_dense(&mut self.Rt, &ineq.D, &self.WD);
                }
            }
        }
    }

    /// Gradients of the Newton LQ problem for the complementarity right-hand side in `rc`:
    /// the stationarity residual plus `G'((rc + lam rp) / s)`.
    fn form_gradients(&mut self, ineq: &Inequalities) {
        self.qt.as_mut_slice().copy_from_slice(self.rdx.as_slice());
        self.rt.as_mut_slice().copy_from_slice(self.rdu.as_slice());
        self.nurow.as_mut_slice().fill(0.0);
        let [gen, sb, ib] = self.kind_ranges();
        let (nurow, qt, rt) = (
            self.nurow.as_mut_slice(),
            self.qt.as_mut_slice(),
            self.rt.as_mut_slice(),
        );
        let (rc, lam, rp, sl) = (
            self.rc.as_slice(),
            self.lam.as_slice(),
            self.rp.as_slice(),
            self.s.as_slice(),
        );
        let ineqs = &self.ineqs;
        // Each kind's sides by zipped slices: `(side, sign (rc + lam rp) / s)`.
        let terms = |r: std::ops::Range<usize>| {
            ineqs[r.clone()]
                .iter()
                .zip(&rc[r.clone()])
                .zip(&lam[r.clone()])
                .zip(&rp[r.clone()])
                .zip(&sl[r])
                .map(|((((c, q), l), p), s)| (c, c.sign * (q + l * p) / s))
        };
        for (c, v) in terms(gen) {
            nurow[c.row] += v;
        }
        for (c, v) in terms(sb) {
            qt[c.var] += v;
        }
        for (c, v) in terms(ib) {
            rt[c.var] += v;
        }
        if !self.nurow.is_empty() {
            self.sc
                .gemv_t(self.qt.as_mut_slice(), 1.0, &ineq.C, self.nurow.as_slice());
            if self.nu > 0 {
                self.sd
                    .gemv_t(self.rt.as_mut_slice(), 1.0, &ineq.D, self.nurow.as_slice());
            }
        }
    }
}

fn push_sides(v: &mut Vec<Ineq>, kind: RowKind, row: usize, var: usize, lb: f64, ub: f64) {
    if lb.is_finite() {
        v.push(Ineq {
            kind,
            row,
            var,
            sign: 1.0,
            beta: lb,
        });
    }
    if ub.is_finite() {
        v.push(Ineq {
            kind,
            row,
            var,
            sign: -1.0,
            beta: -ub,
        });
    }
}

/// The sides in `range` with their slacks, multipliers and `g - s` (zipped slices).
#[inline(always)]
fn sides_of<'a>(
    range: std::ops::Range<usize>,
    ineqs: &'a [Ineq],
    s: &'a mut [f64],
    lam: &'a [f64],
    rp: &'a mut [f64],
) -> impl Iterator<Item = (&'a Ineq, &'a mut f64, f64, &'a mut f64)> {
    ineqs[range.clone()]
        .iter()
        .zip(&mut s[range.clone()])
        .zip(&lam[range.clone()])
        .zip(&mut rp[range])
        .map(|(((c, s), l), r)| (c, s, *l, r))
}

/// `y += alpha x` on slices (nalgebra's element-wise operators cost several times more on
/// vectors of a dozen entries).
fn add(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `y = -y`.
fn neg(y: &mut [f64]) {
    y.iter_mut().for_each(|v| *v = -*v);
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| f64::max(m, x.abs()))
}

/// Largest steps in `(0, 1]` keeping `v + alpha dv >= (1 - tau) v`, for the slacks and the
/// multipliers (equal-length pairs) in one pass.
fn max_steps(s: (&[f64], &[f64]), lam: (&[f64], &[f64]), tau: f64) -> (f64, f64) {
    let (mut a, mut b): (f64, f64) = (1.0, 1.0);
    let sides = s.0.iter().zip(s.1).zip(lam.0.iter().zip(lam.1));
    for ((x, d), (y, e)) in sides {
        if *d < 0.0 {
            a = a.min(-tau * x / d);
        }
        if *e < 0.0 {
            b = b.min(-tau * y / e);
        }
    }
    (a, b)
}

/// Riccati-based primal-dual interior-point solver for a [`ConstrainedLq`] of fixed structure.
///
/// # Examples
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use ocp_sqp::ipm::*;
/// use ocp_sqp::{LqStage, LqTerminal};
/// // x+ = x + u, |u| <= 0.5, cost x^2 + u^2 over 5 stages from x0 = 2.
/// let mut lq = LqStage::zeros(1, 1);
/// lq.A[(0, 0)] = 1.0; lq.B[(0, 0)] = 1.0; lq.Q[(0, 0)] = 1.0; lq.R[(0, 0)] = 1.0;
/// let ineq = Inequalities::none(1, 1).with_input_bounds(BoxBounds::new(vec![0], &[-0.5], &[0.5]));
/// let stage = ConstrainedLqStage::new(lq, ineq).unwrap();
/// let mut term = LqTerminal::zeros(1);
/// term.Q[(0, 0)] = 1.0;
/// let terminal = ConstrainedLqTerminal::new(term, Inequalities::none(1, 0)).unwrap();
/// let problem = ConstrainedLq::new(vec![stage; 5], terminal).unwrap();
/// let mut solver = IpmSolver::new(&problem, IpmSettings::default()).unwrap();
/// let report = solver.solve(&problem, &[2.0]).unwrap();
/// assert_eq!(report.status, IpmStatus::Solved);
/// assert!((solver.inputs()[0][0] + 0.5).abs() < 1e-6); // the bound is active
/// ```
#[derive(Debug, Clone)]
pub struct IpmSolver {
    settings: IpmSettings,
    nx: usize,
    nodes: Vec<Node>,
    xs: Vec<DVector<f64>>,
    us: Vec<DVector<f64>>,
    pis: Vec<DVector<f64>>,
    xp: Vec<DVector<f64>>,
    up: Vec<DVector<f64>>,
    pip: Vec<DVector<f64>>,
    empty_s: DMatrix<f64>,
    empty_r: DMatrix<f64>,
    empty_v: DVector<f64>,
    report: IpmReport,
    regularizations: usize,
    max_comp: f64,
    mu_floor: f64,
}

impl IpmSolver {
    /// Solver for problems of the structure of `problem` (horizon, `nx`, each stage's `nu_k`
    /// and number of rows and box entries).
    ///
    /// # Errors
    /// [`IpmError`] when the problem or the settings are invalid.
    pub fn new(problem: &ConstrainedLq, settings: IpmSettings) -> Result<Self, IpmError> {
        problem.check()?;
        settings.check()?;
        let nx = problem.nx();
        let n = problem.horizon();
        let mut nodes = Vec::with_capacity(n + 1);
        for s in &problem.stages {
            nodes.push(Node::new(
                nx,
                s.nu(),
                s.ineq.rows(),
                s.ineq.state_bounds.len(),
                s.ineq.input_bounds.len(),
            ));
        }
        let t = &problem.terminal.ineq;
        nodes.push(Node::new(nx, 0, t.rows(), t.state_bounds.len(), 0));
        let us: Vec<DVector<f64>> = problem
            .stages
            .iter()
            .map(|s| DVector::zeros(s.nu()))
            .collect();
        Ok(Self {
            settings,
            nx,
            nodes,
            xs: vec![DVector::zeros(nx); n + 1],
            us: us.clone(),
            pis: vec![DVector::zeros(nx); n + 1],
            xp: vec![DVector::zeros(nx); n + 1],
            up: us,
            pip: vec![DVector::zeros(nx); n + 1],
            empty_s: DMatrix::zeros(0, nx),
            empty_r: DMatrix::zeros(0, 0),
            empty_v: DVector::zeros(0),
            report: IpmReport::empty(),
            regularizations: 0,
            max_comp: 0.0,
            mu_floor: 0.0,
        })
    }

    /// Settings.
    pub fn settings(&self) -> &IpmSettings {
        &self.settings
    }

    /// Settings, to change between solves (checked at the next solve).
    pub fn settings_mut(&mut self) -> &mut IpmSettings {
        &mut self.settings
    }

    /// States `x_0..x_N` of the last solve.
    pub fn states(&self) -> &[DVector<f64>] {
        &self.xs
    }

    /// Inputs `u_0..u_{N-1}` of the last solve.
    pub fn inputs(&self) -> &[DVector<f64>] {
        &self.us
    }

    /// The feedback gain `K_k` (`u = K_k x + k_k` for the step; `nu_k x nx`) of the last
    /// factorisation: the Riccati gain of the barrier-modified problem of the last iteration,
    /// i.e. with the curvature `lam / s` of the rows near activity, into `out`.
    ///
    /// # Panics
    /// When `k >= N` or `out` is not `nu_k x nx`.
    pub fn feedback_gain_into(&self, k: usize, out: &mut DMatrix<f64>) {
        let w = &self.nodes[k];
        if w.stacked {
            out.copy_from(&w.K);
        } else {
            out.tr_copy_from(&w.Kt);
        }
    }

    /// Multipliers of the dynamics (`pi_{k+1}` of `x_{k+1} = A x_k + B u_k + b`; the
    /// Lagrangian is `f - y'(g) + sum pi_{k+1}'(A x_k + B u_k + b_k - x_{k+1})`).
    pub fn costates(&self) -> &[DVector<f64>] {
        &self.pis
    }

    /// Costates, to set the dual guess of a warm start (e.g. zero for a primal-only guess).
    pub fn costates_mut(&mut self) -> &mut [DVector<f64>] {
        &mut self.pis
    }

    /// Net multipliers of the general rows of node `k` (lower side minus upper side: positive
    /// when the lower bound is active, negative for the upper one).
    ///
    /// # Panics
    /// When `k > N` (likewise for the other per-node accessors).
    pub fn general_multipliers(&self, k: usize) -> &DVector<f64> {
        &self.nodes[k].y_gen
    }

    /// Net multipliers of the state box bounds of node `k`.
    pub fn state_bound_multipliers(&self, k: usize) -> &DVector<f64> {
        &self.nodes[k].y_bx
    }

    /// Net multipliers of the input box bounds of node `k`.
    pub fn input_bound_multipliers(&self, k: usize) -> &DVector<f64> {
        &self.nodes[k].y_bu
    }

    /// Report of the last solve.
    pub fn report(&self) -> &IpmReport {
        &self.report
    }

    /// Primal guess for the next warm-started solve (`xs` with `N + 1` entries, `us` with `N`;
    /// `xs[0]` is replaced by the initial state). The multipliers kept are those of the last
    /// solve (or set through [`IpmSolver::multipliers_mut`]).
    ///
    /// # Errors
    /// [`IpmError::BadVector`] on a length mismatch or a non-finite entry.
    pub fn set_initial_guess(
        &mut self,
        xs: &[DVector<f64>],
        us: &[DVector<f64>],
    ) -> Result<(), IpmError> {
        if xs.len() != self.xs.len() || us.len() != self.us.len() {
            return Err(IpmError::BadVector("initial guess"));
        }
        for (a, b) in xs.iter().zip(&self.xs).chain(us.iter().zip(&self.us)) {
            if a.len() != b.len() || a.iter().any(|v| !v.is_finite()) {
                return Err(IpmError::BadVector("initial guess"));
            }
        }
        for (a, b) in self.xs.iter_mut().zip(xs) {
            a.as_mut_slice().copy_from_slice(b.as_slice());
        }
        for (a, b) in self.us.iter_mut().zip(us) {
            a.as_mut_slice().copy_from_slice(b.as_slice());
        }
        Ok(())
    }

    /// Sets the primal guess of the next warm-started solve to zero (the multipliers of the
    /// last solve stay): the guess for a QP in step variables whose expansion point has moved
    /// by the last step, as in the next SQP solve of a real-time iteration.
    pub fn zero_primal_guess(&mut self) {
        for v in self.xs.iter_mut().chain(self.us.iter_mut()) {
            v.as_mut_slice().fill(0.0);
        }
    }

    /// Net multipliers of node `k` (general rows, state bounds, input bounds) to set a dual
    /// guess for a warm start.
    ///
    /// # Panics
    /// When `k > N`.
    pub fn multipliers_mut(
        &mut self,
        k: usize,
    ) -> (&mut DVector<f64>, &mut DVector<f64>, &mut DVector<f64>) {
        let n = &mut self.nodes[k];
        (&mut n.y_gen, &mut n.y_bx, &mut n.y_bu)
    }

    fn check_structure(&self, problem: &ConstrainedLq) -> Result<(), IpmError> {
        if problem.horizon() + 1 != self.nodes.len() {
            return Err(IpmError::StructureChanged("horizon"));
        }
        if problem.nx() != self.nx {
            return Err(IpmError::StructureChanged("state dimension"));
        }
        for k in 0..=problem.horizon() {
            let (nu, ineq) = self.data(problem, k);
            let n = &self.nodes[k];
            if nu != n.nu
                || ineq.rows() != n.cz.len()
                || ineq.state_bounds.len() != n.y_bx.len()
                || ineq.input_bounds.len() != n.y_bu.len()
            {
                return Err(IpmError::StructureChanged("stage sizes"));
            }
        }
        Ok(())
    }

    fn data<'a>(&self, problem: &'a ConstrainedLq, k: usize) -> (usize, &'a Inequalities) {
        if k < problem.horizon() {
            (problem.stages[k].nu(), &problem.stages[k].ineq)
        } else {
            (0, &problem.terminal.ineq)
        }
    }

    /// Solves the problem from the initial state `x0`.
    ///
    /// Iteration failures (infeasibility, numerical trouble) come back as a status in the
    /// report, with finite numbers only.
    ///
    /// # Errors
    /// [`IpmError`] when the problem does not have the structure the solver was set up for,
    /// holds non-finite data, or `x0` is bad.
    pub fn solve(&mut self, problem: &ConstrainedLq, x0: &[f64]) -> Result<&IpmReport, IpmError> {
        problem.check()?;
        self.settings.check()?;
        self.check_structure(problem)?;
        if x0.len() != self.nx || x0.iter().any(|v| !v.is_finite()) {
            return Err(IpmError::BadVector("x0"));
        }
        self.run(problem, x0);
        Ok(&self.report)
    }

    fn run(&mut self, problem: &ConstrainedLq, x0: &[f64]) {
        let n = problem.horizon();
        let set = self.settings.clone();
        self.report = IpmReport::empty();
        self.regularizations = 0;
        let mut m_total = 0usize;
        // Scales of the relative tolerances.
        let mut scale_p = inf_norm(x0);
        let mut scale_d: f64 = 0.0;
        for k in 0..=n {
            let (_, ineq) = self.data(problem, k);
            self.nodes[k].build_ineqs(ineq);
            self.nodes[k].refresh_sparse(problem, k);
            m_total += self.nodes[k].m();
            for c in &self.nodes[k].ineqs {
                scale_p = scale_p.max(c.beta.abs());
            }
            if k < n {
                let l = &problem.stages[k].lq;
                scale_p = scale_p.max(inf_norm(l.b.as_slice()));
                scale_d = scale_d
                    .max(inf_norm(l.q.as_slice()))
                    .max(inf_norm(l.r.as_slice()));
            } else {
                scale_d = scale_d.max(inf_norm(problem.terminal.lq.q.as_slice()));
            }
        }
        scale_p += 1.0;
        scale_d += 1.0;
        self.mu_floor = 0.1 * set.tol_mu * scale_d;
        // An empty interval is infeasible before any iteration.
        if let Some(row) = self.empty_interval(problem) {
            self.report.status = IpmStatus::PrimalInfeasible;
            self.report.infeasible_row = Some(row);
            return;
        }
        let mut warm = set.warm_start;
        self.initialize(problem, x0, warm);

        let mut status = IpmStatus::MaxIterations;
        let mut iterations = 0;
        let mut almost;
        let (mut best_ratio, mut progress_at) = (f64::INFINITY, 0);
        loop {
            let (rp, rd, mu) = self.residuals(problem, m_total);
            self.report.primal_residual = rp;
            self.report.dual_residual = rd;
            self.report.mu = mu;
            self.report.complementarity = self.max_comp;
            if !(rp.is_finite() && rd.is_finite() && self.max_comp.is_finite()) {
                status = IpmStatus::NumericalFailure;
                break;
            }
            if rp <= set.tol_primal * scale_p
                && rd <= set.tol_dual * scale_d
                && self.max_comp <= set.tol_mu * scale_d
            {
                status = IpmStatus::Solved;
                break;
            }
            almost = rp <= ALMOST_FACTOR * set.tol_primal * scale_p
                && rd <= ALMOST_FACTOR * set.tol_dual * scale_d
                && self.max_comp <= ALMOST_FACTOR * set.tol_mu * scale_d;
            if m_total > 0 {
                if let Some(row) = self.infeasibility_certificate(problem, x0) {
                    status = IpmStatus::PrimalInfeasible;
                    self.report.infeasible_row = Some(row);
                    break;
                }
            }
            // (The primal size only matters, and is only computed, once primal feasible.)
            if rp <= set.tol_primal * scale_p && self.primal_size() > 1e12 * scale_p.max(scale_d) {
                status = IpmStatus::DualInfeasible;
                break;
            }
            if iterations >= set.max_iterations {
                break;
            }
            // Progress: the largest residual relative to its tolerance, halved at least once
            // every `warm_start_patience` iterations.
            let ratio = (rp / (set.tol_primal * scale_p))
                .max(rd / (set.tol_dual * scale_d))
                .max(self.max_comp / (set.tol_mu * scale_d));
            if ratio <= 0.5 * best_ratio {
                best_ratio = ratio;
                progress_at = iterations;
            }
            if warm
                && set.warm_start_patience > 0
                && iterations - progress_at >= set.warm_start_patience
            {
                // A stalled warm start: once, from the cold start (the iterations go on).
                warm = false;
                self.report.restarted = true;
                self.initialize(problem, x0, false);
                best_ratio = f64::INFINITY;
                progress_at = iterations;
                continue;
            }
            iterations += 1;
            if let Err(stage) = self.newton_step(problem, mu, m_total) {
                // The iterate is unchanged: if it is nearly optimal, say so.
                status = if almost {
                    IpmStatus::AlmostSolved
                } else {
                    IpmStatus::NumericalFailure
                };
                self.report.failed_stage = stage;
                break;
            }
        }
        self.report.status = status;
        self.report.iterations = iterations;
        self.report.regularizations = self.regularizations;
        let f = self.objective(problem);
        self.report.objective = if f.is_finite() { f } else { f64::MAX };
        if !self.report.primal_residual.is_finite() {
            self.report.primal_residual = f64::MAX;
        }
        if !self.report.dual_residual.is_finite() {
            self.report.dual_residual = f64::MAX;
        }
        if !self.report.mu.is_finite() {
            self.report.mu = f64::MAX;
        }
        if !self.report.complementarity.is_finite() {
            self.report.complementarity = f64::MAX;
        }
        // Net multipliers per row.
        for node in self.nodes.iter_mut() {
            node.y_gen.as_mut_slice().fill(0.0);
            node.y_bx.as_mut_slice().fill(0.0);
            node.y_bu.as_mut_slice().fill(0.0);
            for (i, c) in node.ineqs.iter().enumerate() {
                let v = c.sign * node.lam[i];
                match c.kind {
                    RowKind::General => node.y_gen[c.row] += v,
                    RowKind::StateBound => node.y_bx[c.row] += v,
                    RowKind::InputBound => node.y_bu[c.row] += v,
                }
            }
        }
    }

    /// [`ConstrainedLq::objective`] of the iterate, through the compressed copies where the
    /// products take them (a diagonal `Q`, a zero `S`): the same sums with the zero products
    /// left out, so the same value (up to the sign of an exactly zero total).
    fn objective(&self, problem: &ConstrainedLq) -> f64 {
        problem.objective_with(&self.xs, &self.us, |k, block, m, a, b| {
            let node = &self.nodes[k];
            match block {
                Block::Q => node.sq.quad(m, a, b),
                Block::S => node.ss.quad(m, a, b),
                Block::R => node.sr.quad(m, a, b),
            }
        })
    }

    fn empty_interval(&self, problem: &ConstrainedLq) -> Option<RowRef> {
        for k in 0..=problem.horizon() {
            let (_, ineq) = self.data(problem, k);
            for (kind, lb, ub) in [
                (RowKind::General, &ineq.lb, &ineq.ub),
                (
                    RowKind::StateBound,
                    &ineq.state_bounds.lb,
                    &ineq.state_bounds.ub,
                ),
                (
                    RowKind::InputBound,
                    &ineq.input_bounds.lb,
                    &ineq.input_bounds.ub,
                ),
            ] {
                for i in 0..lb.len() {
                    if lb[i] > ub[i] {
                        return Some(RowRef {
                            stage: k,
                            kind,
                            row: i,
                            side: BoundSide::Lower,
                        });
                    }
                }
            }
        }
        None
    }

    fn primal_size(&self) -> f64 {
        let mut m: f64 = 0.0;
        for v in self.xs.iter().chain(&self.us) {
            m = m.max(inf_norm(v.as_slice()));
        }
        m
    }

    /// Cold start (zero trajectory, unit slacks and multipliers raised to the constraint
    /// values) or, when `warm`, a start from the current iterate and net multipliers.
    fn initialize(&mut self, problem: &ConstrainedLq, x0: &[f64], warm: bool) {
        let n = problem.horizon();
        let margin = self.settings.warm_start_margin;
        let cold = self.settings.cold_start;
        if !warm {
            for v in self.xs.iter_mut().chain(self.us.iter_mut()) {
                v.as_mut_slice().fill(0.0);
            }
            for v in self.pis.iter_mut() {
                v.as_mut_slice().fill(0.0);
            }
        }
        self.xs[0].copy_from_slice(x0);
        for k in 0..=n {
            let (_, ineq) = self.data(problem, k);
            let x = &self.xs[k];
            let u = if k < n { &self.us[k] } else { &self.empty_v };
            let node = &mut self.nodes[k];
            node.eval_az(ineq, x, u);
            for i in 0..node.m() {
                let c = node.ineqs[i];
                let g = node.az[i] - c.beta;
                if warm {
                    let y = match c.kind {
                        RowKind::General => node.y_gen[c.row],
                        RowKind::StateBound => node.y_bx[c.row],
                        RowKind::InputBound => node.y_bu[c.row],
                    };
                    let y = if y.is_finite() { y } else { 0.0 };
                    node.s[i] = g.max(margin);
                    node.lam[i] = (c.sign * y).max(margin);
                } else {
                    match cold {
                        ColdStart::Unit => {
                            node.s[i] = g.max(1.0);
                            node.lam[i] = 1.0;
                        }
                        ColdStart::Centred { mu0, slack_floor } => {
                            node.s[i] = g.max(slack_floor);
                            node.lam[i] = mu0 / node.s[i];
                        }
                    }
                }
            }
        }
    }

    /// Primal residual, dual residual and mean complementarity at the current iterate.
    fn residuals(&mut self, problem: &ConstrainedLq, m_total: usize) -> (f64, f64, f64) {
        let n = problem.horizon();
        self.max_comp = 0.0;
        let mut rp: f64 = 0.0;
        let mut rd: f64 = 0.0;
        let mut comp = 0.0;
        for k in 0..=n {
            let (_, ineq) = self.data(problem, k);
            let x = &self.xs[k];
            let u = if k < n { &self.us[k] } else { &self.empty_v };
            let node = &mut self.nodes[k];
            // The sides, and G'lam into rx, ru for the stationarity residuals.
            node.side_residuals(
                ineq,
                x.as_slice(),
                u.as_slice(),
                &mut rp,
                &mut comp,
                &mut self.max_comp,
            );
            node.rdu.as_mut_slice().copy_from_slice(node.ru.as_slice());
            node.rdx.as_mut_slice().copy_from_slice(node.rx.as_slice());
            if k == 0 {
                // x_0 is fixed: its step is zero and its gradient irrelevant.
                node.rdx.as_mut_slice().fill(0.0);
            }
            if k < n && node.dense_stage {
                // The same sums through the stacked copies: H (x, u), [A B]' pi_{k+1} and
                // [A B] (x, u), three products instead of eight.
                let l = &problem.stages[k].lq;
                let nx = self.nx;
                let z = node.zv.as_mut_slice();
                z[..nx].copy_from_slice(self.xs[k].as_slice());
                z[nx..].copy_from_slice(self.us[k].as_slice());
                gemv(
                    node.hz.as_mut_slice(),
                    1.0,
                    &node.hzz,
                    Op::N,
                    node.zv.as_slice(),
                    0.0,
                );
                gemv(
                    node.ftv.as_mut_slice(),
                    1.0,
                    &node.fz,
                    Op::T,
                    self.pis[k + 1].as_slice(),
                    0.0,
                );
                let (hz, ftv) = (node.hz.as_slice(), node.ftv.as_slice());
                let sums = hz[nx..].iter().zip(l.r.as_slice()).zip(&ftv[nx..]);
                for (v, ((h, r), f)) in node.rdu.as_mut_slice().iter_mut().zip(sums) {
                    *v = (h - *v) + r + f;
                }
                rd = rd.max(inf_norm(node.rdu.as_slice()));
                node.defect.as_mut_slice().copy_from_slice(l.b.as_slice());
                gemv(
                    node.defect.as_mut_slice(),
                    1.0,
                    &node.fz,
                    Op::N,
                    node.zv.as_slice(),
                    1.0,
                );
                add(-1.0, self.xs[k + 1].as_slice(), node.defect.as_mut_slice());
                rp = rp.max(inf_norm(node.defect.as_slice()));
                if k > 0 {
                    let pk = self.pis[k].as_slice();
                    let sums = hz[..nx].iter().zip(l.q.as_slice()).zip(&ftv[..nx]).zip(pk);
                    for (v, (((h, q), f), p)) in node.rdx.as_mut_slice().iter_mut().zip(sums) {
                        *v = (h - *v) + q + f - p;
                    }
                    rd = rd.max(inf_norm(node.rdx.as_slice()));
                }
            } else if k < n {
                let l = &problem.stages[k].lq;
                // ru = R u + S x + r - G_u'lam + B'pi_{k+1}
                neg(node.rdu.as_mut_slice());
                node.sr
                    .gemv_n(node.rdu.as_mut_slice(), 1.0, &l.R, self.us[k].as_slice());
                node.ss
                    .gemv_n(node.rdu.as_mut_slice(), 1.0, &l.S, self.xs[k].as_slice());
                add(1.0, l.r.as_slice(), node.rdu.as_mut_slice());
                node.sb.gemv_t(
                    node.rdu.as_mut_slice(),
                    1.0,
                    &l.B,
                    self.pis[k + 1].as_slice(),
                );
                rd = rd.max(inf_norm(node.rdu.as_slice()));
                // Dynamics defect A x + B u + b - x_{k+1}.
                node.defect.as_mut_slice().copy_from_slice(l.b.as_slice());
                node.sa
                    .gemv_n(node.defect.as_mut_slice(), 1.0, &l.A, self.xs[k].as_slice());
                node.sb
                    .gemv_n(node.defect.as_mut_slice(), 1.0, &l.B, self.us[k].as_slice());
                add(-1.0, self.xs[k + 1].as_slice(), node.defect.as_mut_slice());
                rp = rp.max(inf_norm(node.defect.as_slice()));
                if k > 0 {
                    // rx = Q x + S'u + q - G_x'lam + A'pi_{k+1} - pi_k (x_0 is fixed)
                    neg(node.rdx.as_mut_slice());
                    node.sq
                        .gemv_n(node.rdx.as_mut_slice(), 1.0, &l.Q, self.xs[k].as_slice());
                    node.ss
                        .gemv_t(node.rdx.as_mut_slice(), 1.0, &l.S, self.us[k].as_slice());
                    add(1.0, l.q.as_slice(), node.rdx.as_mut_slice());
                    node.sa.gemv_t(
                        node.rdx.as_mut_slice(),
                        1.0,
                        &l.A,
                        self.pis[k + 1].as_slice(),
                    );
                    add(-1.0, self.pis[k].as_slice(), node.rdx.as_mut_slice());
                    rd = rd.max(inf_norm(node.rdx.as_slice()));
                }
            } else {
                let t = &problem.terminal.lq;
                neg(node.rdx.as_mut_slice());
                node.sq
                    .gemv_n(node.rdx.as_mut_slice(), 1.0, &t.Q, self.xs[k].as_slice());
                add(1.0, t.q.as_slice(), node.rdx.as_mut_slice());
                add(-1.0, self.pis[k].as_slice(), node.rdx.as_mut_slice());
                rd = rd.max(inf_norm(node.rdx.as_slice()));
            }
        }
        let mu = if m_total > 0 {
            comp / m_total as f64
        } else {
            0.0
        };
        (rp, rd, mu)
    }

    /// `G_k' lam_k` into the node's `rx`, `ru`.
    fn gty_node(&mut self, problem: &ConstrainedLq, k: usize) {
        let (_, ineq) = self.data(problem, k);
        let node = &mut self.nodes[k];
        // Multipliers are read through a copy-free split of the node's fields.
        let Node {
            ineqs,
            kind_ends,
            lam,
            rx,
            ru,
            nurow,
            nu,
            sc,
            sd,
            ..
        } = node;
        rx.as_mut_slice().fill(0.0);
        ru.as_mut_slice().fill(0.0);
        nurow.as_mut_slice().fill(0.0);
        let [g, b] = *kind_ends;
        for i in 0..g {
            nurow[ineqs[i].row] += ineqs[i].sign * lam[i];
        }
        for i in g..b {
            rx[ineqs[i].var] += ineqs[i].sign * lam[i];
        }
        for i in b..ineqs.len() {
            ru[ineqs[i].var] += ineqs[i].sign * lam[i];
        }
        if !nurow.is_empty() {
            sc.gemv_t(rx.as_mut_slice(), 1.0, &ineq.C, nurow.as_slice());
            if *nu > 0 {
                sd.gemv_t(ru.as_mut_slice(), 1.0, &ineq.D, nurow.as_slice());
            }
        }
    }

    /// Farkas test on the normalised multipliers: `y = lam / t`, `pi / t` with
    /// `t = max |lam|`, homogeneous stationarity `-G'y + E'pi ~ 0` and
    /// `phi(0) = y'(g(z_0)) - pi'(dyn(z_0)) < 0` at `z_0 = (x0, 0, ..., 0)`: no feasible point
    /// exists. Returns the row with the largest multiplier.
    fn infeasibility_certificate(&mut self, problem: &ConstrainedLq, x0: &[f64]) -> Option<RowRef> {
        let n = problem.horizon();
        let mut t: f64 = 0.0;
        let mut arg = None;
        for (k, node) in self.nodes.iter().enumerate() {
            for i in 0..node.m() {
                if node.lam[i] > t {
                    t = node.lam[i];
                    arg = Some((k, i));
                }
            }
        }
        let (ka, ia) = arg?;
        // Only meaningful once the multipliers have grown well beyond the data.
        if !(t.is_finite() && t > 1e3) {
            return None;
        }
        let inv = 1.0 / t;
        let mut res: f64 = 0.0;
        let mut phi = 0.0;
        let mut pimax: f64 = 0.0;
        for k in 0..=n {
            self.gty_node(problem, k);
            let node = &mut self.nodes[k];
            for i in 0..node.m() {
                phi -= node.lam[i] * inv * node.ineqs[i].beta;
            }
            if k == 0 {
                // g at x0 with u = 0: the state part of stage 0's rows.
                let ineq = &problem.stages[0].ineq;
                for i in 0..node.m() {
                    let c = node.ineqs[i];
                    let v = match c.kind {
                        RowKind::General => {
                            let mut s = 0.0;
                            for j in 0..self.nx {
                                s += ineq.C[(c.row, j)] * x0[j];
                            }
                            s
                        }
                        RowKind::StateBound => x0[c.var],
                        RowKind::InputBound => 0.0,
                    };
                    phi += node.lam[i] * inv * c.sign * v;
                }
            }
            pimax = pimax.max(inf_norm(self.pis[k].as_slice()) * inv);
            if k < n {
                let l = &problem.stages[k].lq;
                // u: -G_u'y + B'pi_{k+1}
                node.ru.scale_mut(-inv);
                gemv(
                    node.ru.as_mut_slice(),
                    inv,
                    &l.B,
                    Op::T,
                    self.pis[k + 1].as_slice(),
                    1.0,
                );
                res = res.max(inf_norm(node.ru.as_slice()));
                if k > 0 {
                    node.rx.scale_mut(-inv);
                    gemv(
                        node.rx.as_mut_slice(),
                        inv,
                        &l.A,
                        Op::T,
                        self.pis[k + 1].as_slice(),
                        1.0,
                    );
                    node.rx.axpy(-inv, &self.pis[k], 1.0);
                    res = res.max(inf_norm(node.rx.as_slice()));
                } else {
                    // - pi_1'(A_0 x0 + b_0)
                    let mut s = 0.0;
                    for i in 0..self.nx {
                        let mut ax = l.b[i];
                        for j in 0..self.nx {
                            ax += l.A[(i, j)] * x0[j];
                        }
                        s += self.pis[1][i] * ax;
                    }
                    phi -= inv * s;
                }
                if k > 0 {
                    phi -= inv * self.pis[k + 1].dot(&l.b);
                }
            } else {
                node.rx.scale_mut(-inv);
                node.rx.axpy(-inv, &self.pis[k], 1.0);
                res = res.max(inf_norm(node.rx.as_slice()));
            }
        }
        let tol = self.settings.tol_infeasible;
        if res <= tol * (1.0 + pimax) && phi < -tol.sqrt() * (1.0 + pimax) && phi.is_finite() {
            let c = self.nodes[ka].ineqs[ia];
            Some(RowRef {
                stage: ka,
                kind: c.kind,
                row: c.row,
                side: if c.sign > 0.0 {
                    BoundSide::Lower
                } else {
                    BoundSide::Upper
                },
            })
        } else {
            None
        }
    }

    /// Backward factorisation of the barrier-modified LQ problem (`W = lam / s`).
    fn factor(&mut self, problem: &ConstrainedLq) -> Result<(), Option<usize>> {
        let n = problem.horizon();
        {
            let t = &problem.terminal;
            let node = &mut self.nodes[n];
            node.form_hessians(&t.ineq, &t.lq.Q, &self.empty_s, &self.empty_r);
            if node.barrier_on_states {
                node.P.copy_from(&node.Qt);
            } else {
                node.P.copy_from(&t.lq.Q);
            }
            symmetrize(&mut node.P);
        }
        // The stacked step for stages of at most `STACKED_MAX_VARIABLES` states and inputs,
        // and for larger ones when no stage's dynamics are sparse enough for the compressed
        // products; for every stage or none: a stage factored here reads the next stage's
        // `P`, which a stacked stage only forms in `solve_newton`. The choice depends on the
        // problem only, never on the kernel build, so every build gives the same results.
        let stacked = self.nodes[..n].iter().all(|w| {
            let dense = |m: &Sparse| !m.sparse && !m.sparse_axpy;
            w.sa.nrows + w.nu <= STACKED_MAX_VARIABLES
                || (dense(&w.sa) && (w.nu == 0 || dense(&w.sb)))
        });
        for k in (0..n).rev() {
            let (head, tail) = self.nodes.split_at_mut(k + 1);
            let P1 = &tail[0].P;
            let w = &mut head[k];
            let st = &problem.stages[k];
            let s = &st.lq;
            w.form_hessians(&st.ineq, &s.Q, &s.S, &s.R);
            // Dense dynamics: the whole step (matrix and vector parts) is done by the stacked
            // Riccati kernel in `solve_newton`, once per right-hand side.
            w.stacked = stacked;
            if stacked {
                continue;
            }
            // P1 symmetric: B'P1 A = B'(P1 A), A'P1 A = A'(P1 A); with sparse A and B the
            // products cost nx nnz instead of nx^3.
            // Qux' = S' + A'(P1 B): nnz(A) nu instead of nu nx^2.
            w.sa.dense_times(&mut w.AtP, P1, &s.A);
            w.sb.dense_times(&mut w.PB, P1, &s.B);
            w.Quu.as_mut_slice().copy_from_slice(w.Rt.as_slice());
            w.sb.t_times_dense(&mut w.Quu, &s.B, &w.PB);
            if w.barrier_on_states {
                w.Quxt.tr_copy_from(&w.St);
                w.P.as_mut_slice().copy_from_slice(w.Qt.as_slice());
            } else {
                w.Quxt.tr_copy_from(&s.S);
                w.P.as_mut_slice().copy_from_slice(s.Q.as_slice());
            }
            w.sa.t_times_dense(&mut w.Quxt, &s.A, &w.PB);
            w.sa.t_times_dense(&mut w.P, &s.A, &w.AtP);
            symmetrize(&mut w.Quu);
            let nu = w.nu;
            let scale = (0..nu).map(|i| w.Quu[(i, i)].abs()).fold(1e-12, f64::max);
            if !scale.is_finite() {
                return Err(Some(k));
            }
            for i in 0..nu {
                w.diag[i] = w.Quu[(i, i)];
            }
            let mut reg = 0.0;
            let mut tries = 0;
            while cholesky_in_place(&mut w.Quu).is_err() {
                tries += 1;
                // At most 1e-4 of the pivot scale: an input Hessian that needs more is not
                // convex, and a Newton step with it would not be one.
                if tries > 7 {
                    return Err(Some(k));
                }
                self.regularizations += 1;
                reg = if reg == 0.0 {
                    1e-10 * scale
                } else {
                    reg * 10.0
                };
                for j in 0..nu {
                    w.Quu[(j, j)] = w.diag[j] + reg;
                    for i in (j + 1)..nu {
                        w.Quu[(i, j)] = w.Quu[(j, i)];
                    }
                }
            }
            schur_update_t(&w.Quu, &w.Quxt, &mut w.Kt, &mut w.P);
        }
        Ok(())
    }

    /// Vector part of the recursion (gradients from `rc`), then the forward rollout of the
    /// step into `xp`, `up`, `pip`, then the slack and multiplier steps into `ds`, `dlam`.
    /// `P_{k+1} d_k` is computed when `first` and reused otherwise (the corrector).
    fn solve_newton(&mut self, problem: &ConstrainedLq, first: bool) -> Result<(), Option<usize>> {
        let n = problem.horizon();
        {
            let node = &mut self.nodes[n];
            node.form_gradients(&problem.terminal.ineq);
            node.p.as_mut_slice().copy_from_slice(node.qt.as_slice());
        }
        for k in (0..n).rev() {
            let (head, tail) = self.nodes.split_at_mut(k + 1);
            let (P1, p1) = (&tail[0].P, &tail[0].p);
            let w = &mut head[k];
            let st = &problem.stages[k];
            let s = &st.lq;
            w.form_gradients(&st.ineq);
            if first {
                // P_{k+1} d, the same for the corrector.
                gemv(
                    w.pd.as_mut_slice(),
                    1.0,
                    P1,
                    Op::N,
                    w.defect.as_slice(),
                    0.0,
                );
            }
            if w.stacked {
                if first {
                    let (Q, S) = if w.barrier_on_states {
                        (&w.Qt, &w.St)
                    } else {
                        (&s.Q, &s.S)
                    };
                    let stage = RiccatiStage {
                        A: &s.A,
                        B: &s.B,
                        b: w.defect.as_slice(),
                        Q,
                        S,
                        R: &w.Rt,
                        q: w.qt.as_slice(),
                        r: w.rt.as_slice(),
                    };
                    let policy = RiccatiPolicy {
                        P: &mut w.P,
                        p: w.p.as_mut_slice(),
                        K: &mut w.K,
                        k: w.kff.as_mut_slice(),
                        factor: Some(&mut w.Quu),
                    };
                    // As the sparse-aware path: mu from 1e-10 of the pivot scale, at most 1e-4.
                    let reg = Regularization {
                        first: 1e-10,
                        max_tries: 7,
                    };
                    match riccati_step(stage, P1, p1.as_slice(), reg, &mut w.ric, policy) {
                        Ok(tries) => self.regularizations += tries as usize,
                        Err(_) => return Err(Some(k)),
                    }
                } else {
                    // The corrector: the same matrices, a new gradient. With g_u = r + B'pb,
                    // k = -Quu^{-1} g_u (Quu's factor from the predictor) and
                    // p = q + A'pb + Qux'k = q + A'pb + K'g_u (Qux = -Quu K).
                    w.pb.as_mut_slice().copy_from_slice(p1.as_slice());
                    add(1.0, w.pd.as_slice(), w.pb.as_mut_slice());
                    w.ru.as_mut_slice().copy_from_slice(w.rt.as_slice());
                    w.p.as_mut_slice().copy_from_slice(w.qt.as_slice());
                    if w.dense_stage {
                        // [A B]' pb in one product.
                        let nx = self.nx;
                        gemv(
                            w.ftv.as_mut_slice(),
                            1.0,
                            &w.fz,
                            Op::T,
                            w.pb.as_slice(),
                            0.0,
                        );
                        add(1.0, &w.ftv.as_slice()[nx..], w.ru.as_mut_slice());
                        add(1.0, &w.ftv.as_slice()[..nx], w.p.as_mut_slice());
                    } else {
                        gemv(w.ru.as_mut_slice(), 1.0, &s.B, Op::T, w.pb.as_slice(), 1.0);
                        gemv(w.p.as_mut_slice(), 1.0, &s.A, Op::T, w.pb.as_slice(), 1.0);
                    }
                    w.kff.as_mut_slice().copy_from_slice(w.ru.as_slice());
                    neg(w.kff.as_mut_slice());
                    cholesky_solve_in_place(&w.Quu, w.kff.as_mut_slice());
                    gemv(w.p.as_mut_slice(), 1.0, &w.K, Op::T, w.ru.as_slice(), 1.0);
                }
                continue;
            }
            w.pb.as_mut_slice().copy_from_slice(p1.as_slice());
            add(1.0, w.pd.as_slice(), w.pb.as_mut_slice());
            // k = -Quu^{-1}(rt + B'pb); p = qt + A'pb + Qux'k
            w.kff.as_mut_slice().copy_from_slice(w.rt.as_slice());
            w.sb.gemv_t(w.kff.as_mut_slice(), 1.0, &s.B, w.pb.as_slice());
            neg(w.kff.as_mut_slice());
            cholesky_solve_in_place(&w.Quu, w.kff.as_mut_slice());
            w.p.as_mut_slice().copy_from_slice(w.qt.as_slice());
            w.sa.gemv_t(w.p.as_mut_slice(), 1.0, &s.A, w.pb.as_slice());
            gemv(
                w.p.as_mut_slice(),
                1.0,
                &w.Quxt,
                Op::N,
                w.kff.as_slice(),
                1.0,
            );
        }
        self.xp[0].as_mut_slice().fill(0.0);
        for k in 0..n {
            let w = &self.nodes[k];
            let s = &problem.stages[k].lq;
            let (xk, xn) = self.xp.split_at_mut(k + 1);
            let xk = &xk[k];
            if w.stacked {
                riccati_rollout_step(
                    &w.K,
                    w.kff.as_slice(),
                    &w.P,
                    w.p.as_slice(),
                    &s.A,
                    &s.B,
                    w.defect.as_slice(),
                    xk.as_slice(),
                    self.up[k].as_mut_slice(),
                    self.pip[k].as_mut_slice(),
                    xn[0].as_mut_slice(),
                );
                continue;
            }
            self.up[k].as_mut_slice().copy_from_slice(w.kff.as_slice());
            gemv(
                self.up[k].as_mut_slice(),
                1.0,
                &w.Kt,
                Op::T,
                xk.as_slice(),
                1.0,
            );
            self.pip[k].as_mut_slice().copy_from_slice(w.p.as_slice());
            gemv(
                self.pip[k].as_mut_slice(),
                1.0,
                &w.P,
                Op::N,
                xk.as_slice(),
                1.0,
            );
            let next = &mut xn[0];
            next.as_mut_slice().copy_from_slice(w.defect.as_slice());
            w.sa.gemv_n(next.as_mut_slice(), 1.0, &s.A, xk.as_slice());
            w.sb.gemv_n(next.as_mut_slice(), 1.0, &s.B, self.up[k].as_slice());
        }
        {
            let w = &self.nodes[n];
            self.pip[n].as_mut_slice().copy_from_slice(w.p.as_slice());
            gemv(
                self.pip[n].as_mut_slice(),
                1.0,
                &w.P,
                Op::N,
                self.xp[n].as_slice(),
                1.0,
            );
        }
        // ds = a'dz + rp, dlam = -(rc + lam ds) / s.
        for k in 0..=n {
            let (_, ineq) = self.data(problem, k);
            let x = self.xp[k].as_slice();
            let u = if k < n {
                self.up[k].as_slice()
            } else {
                self.empty_v.as_slice()
            };
            self.nodes[k].side_steps(ineq, x, u);
        }
        Ok(())
    }

    /// One Mehrotra predictor-corrector step. `Err(stage)` on a failed factorisation.
    fn newton_step(
        &mut self,
        problem: &ConstrainedLq,
        mu: f64,
        m_total: usize,
    ) -> Result<(), Option<usize>> {
        let n = problem.horizon();
        // Fraction to the boundary, tending to 1 with mu (a fixed tau caps the convergence
        // rate at 1 - tau per step).
        let tau = f64::max(self.settings.fraction_to_boundary, 1.0 - mu).min(1.0 - 1e-10);
        self.factor(problem)?;
        // Predictor (affine scaling): rc = lam s.
        for node in self.nodes.iter_mut() {
            let m = node.m();
            for ((rc, l), s) in node.rc[..m]
                .iter_mut()
                .zip(&node.lam[..m])
                .zip(&node.s[..m])
            {
                *rc = l * s;
            }
        }
        self.solve_newton(problem, true)?;
        if m_total > 0 {
            let (mut ap, mut ad): (f64, f64) = (1.0, 1.0);
            for node in &self.nodes {
                let m = node.m();
                let (a, b) = max_steps(
                    (&node.s[..m], &node.ds[..m]),
                    (&node.lam[..m], &node.dlam[..m]),
                    1.0,
                );
                ap = ap.min(a);
                ad = ad.min(b);
            }
            let mut comp = 0.0;
            for node in &self.nodes {
                let m = node.m();
                for (((s, ds), l), dl) in node.s[..m]
                    .iter()
                    .zip(&node.ds[..m])
                    .zip(&node.lam[..m])
                    .zip(&node.dlam[..m])
                {
                    comp += (s + ap * ds) * (l + ad * dl);
                }
            }
            let mu_aff = comp / m_total as f64;
            let sigma = if mu > 0.0 {
                (mu_aff / mu).clamp(0.0, 1.0).powi(3)
            } else {
                0.0
            };
            // Corrector: rc = lam s + ds dlam - sigma mu (the predictor's ds, dlam), same
            // factorisation. The centring target stays above a tenth of the complementarity tolerance: driving
            // s lam to round-off before the stationarity residual has converged makes lam / s
            // so large that the next steps lose the dual (measured: the residual rose from
            // 3e-9 to 1e-1 once s lam reached 1e-15).
            let target = (sigma * mu).max(self.mu_floor);
            for node in self.nodes.iter_mut() {
                let m = node.m();
                for ((((rc, l), s), ds), dl) in node.rc[..m]
                    .iter_mut()
                    .zip(&node.lam[..m])
                    .zip(&node.s[..m])
                    .zip(&node.ds[..m])
                    .zip(&node.dlam[..m])
                {
                    *rc = l * s + ds * dl - target;
                }
            }
            self.solve_newton(problem, false)?;
        }
        // A non-finite step is not taken: the iterate stays finite. Fast test first: a sum is
        // finite when every term is (a NaN or an infinity makes it NaN or infinite). Only a
        // sum that is not finite, which finite terms near 1e308 can also give by overflow, is
        // followed by the test entry by entry.
        let sum = |v: &[DVector<f64>]| {
            v.iter()
                .map(|x| x.as_slice().iter().sum::<f64>())
                .sum::<f64>()
        };
        let mut total = sum(&self.xp) + sum(&self.up) + sum(&self.pip);
        for node in &self.nodes {
            let m = node.m();
            total += node.ds[..m].iter().sum::<f64>() + node.dlam[..m].iter().sum::<f64>();
        }
        if !total.is_finite() {
            let finite = |v: &[DVector<f64>]| v.iter().all(|x| all_finite(x.as_slice()));
            if !(finite(&self.xp) && finite(&self.up) && finite(&self.pip))
                || self.nodes.iter().any(|node| {
                    let m = node.m();
                    !(all_finite(&node.ds[..m]) && all_finite(&node.dlam[..m]))
                })
            {
                return Err(None);
            }
        }
        // One step length for primal and dual (fraction to the boundary). Separate lengths
        // were measured: the stationarity residual then picks up (a_p - a_d) H dz and rose
        // near convergence on the 200-stage benchmark problem until the factorisation failed;
        // with one length it shrinks by (1 - a) every step.
        let mut alpha: f64 = 1.0;
        for node in &self.nodes {
            let m = node.m();
            let (a, b) = max_steps(
                (&node.s[..m], &node.ds[..m]),
                (&node.lam[..m], &node.dlam[..m]),
                tau,
            );
            alpha = alpha.min(a).min(b);
        }
        let (ap, ad) = (alpha, alpha);
        for k in 0..=n {
            add(ap, self.xp[k].as_slice(), self.xs[k].as_mut_slice());
            add(ad, self.pip[k].as_slice(), self.pis[k].as_mut_slice());
            if k < n {
                add(ap, self.up[k].as_slice(), self.us[k].as_mut_slice());
            }
            let node = &mut self.nodes[k];
            let m = node.m();
            add(ap, &node.ds[..m], &mut node.s[..m]);
            add(ad, &node.dlam[..m], &mut node.lam[..m]);
        }
        Ok(())
    }
}

/// Stages of at most this many states and inputs take the stacked Riccati step even when their
/// dynamics are sparse: on the quadruped's MPC (12 states, 6 inputs, `Ad` a fifth and `Bd`
/// half non-zero) it took 1.71 M instructions a solve against 1.89 M for the compressed
/// products (docs/performance.md, session 12). Larger sparse stages were not measured, and keep
/// the compressed products.
const STACKED_MAX_VARIABLES: usize = 32;

/// Column-compressed copy of a stage matrix, refreshed from the dense one at every solve (no
/// allocation: the buffers hold every entry). The products use it when at most a quarter (dot
/// kernels) or a third (column kernels) of the entries are non-zero (the quadruped's `Ad`,
/// diagonal `Q`, zero `S` and `C`) and the dense kernels otherwise (its half-full `Bd`, dense
/// problems): at half full the register-tiled dense products were faster (docs/performance.md).
#[derive(Debug, Clone)]
struct Sparse {
    nrows: usize,
    ncols: usize,
    ptr: Vec<usize>,
    idx: Vec<usize>,
    val: Vec<f64>,
    /// Use the compressed form in dot-product kernels (`M'x`, `M'D`): at most a quarter
    /// non-zero (denser matrices go faster through the dense register-tiled kernels).
    sparse: bool,
    /// Use it in column kernels (`M x`, `D M`): at most a third non-zero.
    sparse_axpy: bool,
    /// Non-zero entries at the last refresh.
    nnz: usize,
    /// Whether `refresh` also writes the row copy (`rptr`, `ridx`, `rval`) when the matrix is
    /// sparse enough for the compressed copy.
    with_rows: bool,
    /// The non-zeros by rows: row `r` holds `ridx[rptr[r]..rptr[r + 1]]` (columns, ascending).
    rptr: Vec<usize>,
    ridx: Vec<usize>,
    rval: Vec<f64>,
    /// The dense matrix of the last refresh (valid once `seen_once`): a refresh of the same
    /// bits has nothing to do, which spares the solves of a controller whose costs, constraint
    /// rows or dynamics stay the same between solves their counting and compaction.
    seen: Vec<f64>,
    seen_once: bool,
}

impl Sparse {
    fn new(nrows: usize, ncols: usize) -> Self {
        Self {
            nrows,
            ncols,
            ptr: vec![0; ncols + 1],
            // One slot per entry: the compaction writes every entry before it counts it.
            idx: vec![0; nrows * ncols],
            val: vec![0.0; nrows * ncols],
            sparse: false,
            sparse_axpy: false,
            nnz: 0,
            with_rows: false,
            rptr: Vec::new(),
            ridx: Vec::new(),
            rval: Vec::new(),
            seen: vec![0.0; nrows * ncols],
            seen_once: false,
        }
    }

    /// As [`Sparse::new`], with the row copy as well (for [`Sparse::add_weighted_gram`]).
    fn with_rows(nrows: usize, ncols: usize) -> Self {
        Self {
            with_rows: true,
            rptr: vec![0; nrows + 1],
            ridx: vec![0; nrows * ncols],
            rval: vec![0.0; nrows * ncols],
            ..Self::new(nrows, ncols)
        }
    }

    /// Re-reads the pattern and values of `m` (same shape as at construction), unless they are
    /// the bits of the last refresh. The compressed copy is only written when a kernel will
    /// read it (the matrix is sparse enough); the non-zeros are counted first.
    fn refresh(&mut self, m: &DMatrix<f64>) {
        debug_assert_eq!(m.shape(), (self.nrows, self.ncols));
        let v = m.as_slice();
        if self.seen_once && same_bits(&self.seen, v) {
            // Everything below is a function of these bits.
            return;
        }
        self.seen.copy_from_slice(v);
        self.seen_once = true;
        let count = v.iter().map(|&x| usize::from(x != 0.0)).sum::<usize>();
        let size = self.nrows * self.ncols;
        self.nnz = count;
        self.sparse = 4 * count <= size;
        self.sparse_axpy = 3 * count <= size;
        if !self.sparse_axpy {
            // Dense: the products take the dense kernels and never read the copy.
            return;
        }
        if count == 0 {
            // All zeros (a zero `S` or `C`): every column (and row) empty.
            self.ptr.fill(0);
            self.rptr.fill(0);
            return;
        }
        let mut nnz = 0;
        for j in 0..self.ncols {
            self.ptr[j] = nnz;
            // Branch-free compaction: every entry is written at the next free slot, and the
            // slot is kept only when the entry is non-zero; stretches of four zeros (most of
            // a sparse column) are skipped in one test.
            let col = &v[j * self.nrows..(j + 1) * self.nrows];
            let mut chunks = col.chunks_exact(4);
            let mut i0 = 0;
            for c in &mut chunks {
                if c.iter().any(|&x| x != 0.0) {
                    for (l, &x) in c.iter().enumerate() {
                        self.idx[nnz] = i0 + l;
                        self.val[nnz] = x;
                        nnz += usize::from(x != 0.0);
                    }
                }
                i0 += 4;
            }
            for (l, &x) in chunks.remainder().iter().enumerate() {
                self.idx[nnz] = i0 + l;
                self.val[nnz] = x;
                nnz += usize::from(x != 0.0);
            }
        }
        self.ptr[self.ncols] = nnz;
        debug_assert_eq!(nnz, count);
        if self.with_rows {
            // Rows from the columns: count per row, offsets, then the entries in column order
            // (so each row's columns ascend).
            self.rptr.fill(0);
            for &i in &self.idx[..nnz] {
                self.rptr[i + 1] += 1;
            }
            for r in 0..self.nrows {
                self.rptr[r + 1] += self.rptr[r];
            }
            for j in 0..self.ncols {
                for p in self.ptr[j]..self.ptr[j + 1] {
                    let i = self.idx[p];
                    // rptr[i] is used as the row's fill position, restored below.
                    let at = self.rptr[i];
                    self.ridx[at] = j;
                    self.rval[at] = self.val[p];
                    self.rptr[i] += 1;
                }
            }
            // Each rptr[i] now points at the end of row i, i.e. the start of row i + 1.
            for r in (1..=self.nrows).rev() {
                self.rptr[r] = self.rptr[r - 1];
            }
            self.rptr[0] = 0;
        }
    }

    fn is_zero(&self) -> bool {
        self.nnz == 0
    }

    /// `a' M b` as [`quad`] computes it, over the compressed columns when the column kernels
    /// take them (each column's non-zeros in the same order, so the same value but for the
    /// sign of a zero).
    fn quad(&self, m: &DMatrix<f64>, a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        if self.is_zero() {
            return 0.0;
        }
        if !self.sparse_axpy {
            return quad(m, a, b);
        }
        let a = a.as_slice();
        let mut s = 0.0;
        for (&bj, ends) in b.as_slice().iter().zip(self.ptr.windows(2)) {
            let range = ends[0]..ends[1];
            if range.is_empty() {
                continue;
            }
            let mut c = 0.0;
            for (&i, &v) in self.idx[range.clone()].iter().zip(&self.val[range]) {
                c += a[i] * v;
            }
            s += c * bj;
        }
        s
    }

    /// `c += M' diag(w) M` from the row copy (only valid when `sparse_axpy` and built with
    /// rows): each row's products of entry pairs, each pair's once into both triangles (so
    /// exactly symmetric when `c` was).
    fn add_weighted_gram(&self, c: &mut DMatrix<f64>, w: &[f64]) {
        debug_assert!(self.sparse_axpy && self.with_rows);
        debug_assert!(c.nrows() == self.ncols && c.ncols() == self.ncols);
        let n = self.ncols;
        let cv = c.as_mut_slice();
        for (r, &wr) in w.iter().enumerate().take(self.nrows) {
            let row = self.rptr[r]..self.rptr[r + 1];
            let (cols, vals) = (&self.ridx[row.clone()], &self.rval[row]);
            for (a, (&ca, &va)) in cols.iter().zip(vals).enumerate() {
                let wa = wr * va;
                cv[ca + ca * n] += wa * va;
                for (&cb, &vb) in cols[a + 1..].iter().zip(&vals[a + 1..]) {
                    let t = wa * vb;
                    cv[ca + cb * n] += t;
                    cv[cb + ca * n] += t;
                }
            }
        }
    }

    /// `y += alpha M x`.
    fn gemv_n(&self, y: &mut [f64], alpha: f64, m: &DMatrix<f64>, x: &[f64]) {
        if self.is_zero() {
            return;
        }
        if !self.sparse_axpy {
            gemv(y, alpha, m, Op::N, x, 1.0);
            return;
        }
        // Each column's entries through one pair of slices (the same operations in the same
        // order as indexing entry by entry, without its bounds checks on `idx` and `val`).
        for (&xj, ends) in x[..self.ncols].iter().zip(self.ptr.windows(2)) {
            let s = alpha * xj;
            if s != 0.0 {
                let range = ends[0]..ends[1];
                for (&i, &v) in self.idx[range.clone()].iter().zip(&self.val[range]) {
                    y[i] += s * v;
                }
            }
        }
    }

    /// `y += alpha M' x`.
    fn gemv_t(&self, y: &mut [f64], alpha: f64, m: &DMatrix<f64>, x: &[f64]) {
        if self.is_zero() {
            return;
        }
        if !self.sparse {
            gemv(y, alpha, m, Op::T, x, 1.0);
            return;
        }
        for (yj, ends) in y.iter_mut().take(self.ncols).zip(self.ptr.windows(2)) {
            let range = ends[0]..ends[1];
            let mut s = 0.0;
            for (&i, &v) in self.idx[range.clone()].iter().zip(&self.val[range]) {
                s += v * x[i];
            }
            *yj += alpha * s;
        }
    }

    /// `c = d M` (overwrites `c`; `d` dense, `nrows(d) x nrows(M)`).
    fn dense_times(&self, c: &mut DMatrix<f64>, d: &DMatrix<f64>, m: &DMatrix<f64>) {
        if !self.sparse_axpy {
            gemm(c, 1.0, d, Op::N, m, Op::N, 0.0);
            return;
        }
        let r = d.nrows();
        c.as_mut_slice().fill(0.0);
        let dv = d.as_slice();
        let cv = c.as_mut_slice();
        for j in 0..self.ncols {
            let cj = &mut cv[j * r..(j + 1) * r];
            for p in self.ptr[j]..self.ptr[j + 1] {
                let a = self.val[p];
                let i = self.idx[p];
                for (ci, di) in cj.iter_mut().zip(&dv[i * r..(i + 1) * r]) {
                    *ci += a * di;
                }
            }
        }
    }

    /// `c += M' d` (`d` dense, `nrows(M) x ncols(c)`).
    fn t_times_dense(&self, c: &mut DMatrix<f64>, m: &DMatrix<f64>, d: &DMatrix<f64>) {
        if self.is_zero() || c.ncols() == 0 {
            return;
        }
        if !self.sparse {
            gemm(c, 1.0, m, Op::T, d, Op::N, 1.0);
            return;
        }
        // Row i of the result gains val * row idx of d for every entry (idx, i) of M: one pass
        // over the entries instead of a short sparse dot product per result entry.
        let r = d.nrows();
        let (cr, n) = c.shape();
        debug_assert_eq!(d.ncols(), n);
        let dv = d.as_slice();
        let cv = c.as_mut_slice();
        assert!(self.ncols <= cr && self.nrows <= r, "t_times_dense: shapes");
        for i in 0..self.ncols {
            let range = self.ptr[i]..self.ptr[i + 1];
            for (&row, &a) in self.idx[range.clone()].iter().zip(&self.val[range]) {
                // Plain strided indices (a `step_by` iterator pair costs several times more).
                for j in 0..n {
                    cv[i + j * cr] += a * dv[row + j * r];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `rows x cols` matrix with about `density` of its entries non-zero (deterministic).
    fn sparse_matrix(rows: usize, cols: usize, density: f64, seed: u64) -> DMatrix<f64> {
        let mut state = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        DMatrix::from_fn(rows, cols, |_, _| {
            if next() < density {
                2.0 * next() - 1.0
            } else {
                0.0
            }
        })
    }

    #[test]
    fn row_copy_and_weighted_gram_match_the_dense_product() {
        let mut checked = 0;
        for (seed, (rows, cols, density)) in [
            (12, 6, 0.28),
            (8, 6, 0.33),
            (5, 9, 0.2),
            (16, 4, 0.3),
            (7, 7, 0.1),
        ]
        .into_iter()
        .enumerate()
        {
            let mut s = Sparse::with_rows(rows, cols);
            for round in 0..20u64 {
                let m = sparse_matrix(rows, cols, density, 100 * seed as u64 + round);
                s.refresh(&m);
                if !s.sparse_axpy {
                    continue;
                }
                checked += 1;
                // The row copy holds exactly the non-zeros, columns ascending in each row.
                for r in 0..rows {
                    let range = s.rptr[r]..s.rptr[r + 1];
                    let cols_r: Vec<usize> = s.ridx[range.clone()].to_vec();
                    let want: Vec<usize> = (0..cols).filter(|&j| m[(r, j)] != 0.0).collect();
                    assert_eq!(cols_r, want, "row {r} of {m}");
                    for (&j, &v) in s.ridx[range.clone()].iter().zip(&s.rval[range]) {
                        assert_eq!(v, m[(r, j)]);
                    }
                }
                // c += M' diag(w) M against the dense product, exactly symmetric.
                let w = DVector::from_fn(rows, |i, _| 0.5 + i as f64);
                let base = DMatrix::from_fn(cols, cols, |i, j| (i + j) as f64);
                let mut c = base.clone();
                s.add_weighted_gram(&mut c, w.as_slice());
                let want = &base + m.transpose() * DMatrix::from_diagonal(&w) * &m;
                for i in 0..cols {
                    for j in 0..cols {
                        assert!(
                            (c[(i, j)] - want[(i, j)]).abs() <= 1e-12 * (1.0 + want[(i, j)].abs()),
                            "({i}, {j}): {} against {}",
                            c[(i, j)],
                            want[(i, j)]
                        );
                        assert_eq!(c[(i, j)].to_bits(), c[(j, i)].to_bits());
                    }
                }
            }
        }
        assert!(checked >= 40, "only {checked} sparse cases");
    }
}
