//! The loco-manipulation QP in its sparse stage-wise form, solved by the Riccati interior-point
//! method of `ocp_sqp::ipm`.
//!
//! Stage `k = 0..K-1` has the state `x_k` (the 12 varying states of the model: the gravity and
//! push states are constant, so they enter as the dynamics' constant term `b`) and the input
//! `u_k`, the stacked forces of the feet in stance at step `k` (`nu_k = 3 x` stance feet, so it
//! follows the gait):
//!
//! ```text
//! x_{k+1} = Ad x_k + Bd_k u_k + b                  (Bd_k: the stance columns of Bd,
//!                                                   b = Ad[:, 12..15] x_0[12..15])
//! cost    = 1/2 x'(2 L)x - (2 L x_ref)'x   on x_1..x_K (L = diag(weights); x_0 is fixed)
//!         + 1/2 u'(2 alpha I)u - (2 alpha f_ref)'u
//! rows    = the four pyramid rows of foot_rows(mu, f_max) per stance foot as D u <= 0
//!           (C = 0, lb = -inf), and 0 <= f_z <= f_max as two input bounds per stance foot
//! ```
//!
//! The force bounds as box bounds rather than general rows: the interior-point solver adds
//! their barrier terms to the diagonal of `R` and never multiplies them through `D` (Q1: 2.1 %
//! fewer instructions a solve, docs/performance.md, session 16). Two one-sided entries on
//! `f_z` rather than one two-sided one, so that each side keeps its own multiplier in the
//! warm start.
//!
//! `J` has no `1/2`, hence the doubled weights; the constants `sum |x_ref|^2_L + alpha |f_ref|^2`
//! are added back, so [`QpInfo::objective`] is `J` exactly.
//!
//! One [`IpmSolver`] (and its problem storage) is kept per contact pattern (the stance count at
//! every step), in a small cache; a new pattern allocates once, a known one reuses everything.

use nalgebra::{DMatrix, DVector};
use ocp_core::linalg::zero;
use ocp_sqp::ipm::{
    BoxBounds, ConstrainedLq, ConstrainedLqStage, ConstrainedLqTerminal, Inequalities, IpmSettings,
    IpmSolver, IpmStatus,
};
use ocp_sqp::{LqStage, LqTerminal};

use super::qp::{foot_rows, LocoMpcProblem, LocoMpcSettings};
use super::srb::{FEET, GRAVITY_STATE, NX};

/// The states that vary along the horizon (all but `-g` and the push states).
const NR: usize = GRAVITY_STATE;
/// General rows per stance foot: the friction pyramid's four (the first four of
/// [`foot_rows`]; its last two, `-f_z <= 0` and `f_z <= f_max`, are input bounds here).
const PYRAMID_ROWS: usize = 4;
/// Input-bound entries per stance foot: `f_z >= 0`, then `f_z <= f_max`.
const BOUNDS_PER_FOOT: usize = 2;
use super::{ForceSolver, MpcError, QpInfo};

const NAME: &str = "riccati_ipm";

/// Contact patterns kept set up at once (a walk cycles through a few).
const CACHE_PATTERNS: usize = 8;

/// How the interior-point iteration starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpmStart {
    /// The IPM's own cold start (zero trajectory, unit multipliers, slacks `max(g, 1)`).
    Cold,
    /// The weight split evenly over the stance feet (strictly inside the friction pyramid),
    /// states rolled out from it, multipliers `mu0 / s` (centred at `mu0`,
    /// [`RiccatiIpmQp::set_support_mu0`], default [`SUPPORT_MU0`]).
    Support,
}

/// The complementarity `s lam` the support start is centred at. Measured over the closed loops
/// of four paper scenarios at the closed-loop tolerance (docs/ipm.md, "Starting point"):
/// 2.0-2.3 interior-point iterations a solve on average (at most 5) against 3.3-3.6 (at most 5)
/// for `mu0 = 1`; smaller values lower the mean a little further but lengthen the tail (0.003:
/// up to 10).
pub const SUPPORT_MU0: f64 = 0.02;

/// Set-up for one contact pattern.
struct Pattern {
    counts: Vec<usize>,
    problem: ConstrainedLq,
    solver: IpmSolver,
    xs: Vec<DVector<f64>>,
    us: Vec<DVector<f64>>,
    /// Use stamp for the least-recently-used replacement.
    used: u64,
}

/// The loco-manipulation QP solved by the Riccati interior-point method (stage-wise sparse
/// form, one solver per contact pattern).
pub struct RiccatiIpmQp {
    horizon: usize,
    ipm_settings: IpmSettings,
    start: IpmStart,
    /// Centring of the support start.
    support_mu0: f64,
    patterns: Vec<Pattern>,
    /// Index of the pattern the last build filled.
    current: Option<usize>,
    clock: u64,
    stance: Vec<usize>,
    stance_feet: Vec<[usize; FEET]>,
    x0: [f64; NR],
    constant: f64,
    /// Weight `m g` (N), friction coefficient and force limit of the last build.
    weight: f64,
    mu: f64,
    f_max: f64,
    /// Why the last build could not be used (reported by the next solve).
    build_error: Option<String>,
}

impl RiccatiIpmQp {
    /// Buffers for `horizon` steps, default interior-point settings.
    pub fn new(horizon: usize) -> Self {
        Self::with_settings(horizon, IpmSettings::default())
    }

    /// Buffers for `horizon` steps, every interior-point tolerance (primal, dual,
    /// complementarity) at `tolerance` instead of the default 1e-8.
    pub fn with_tolerance(horizon: usize, tolerance: f64) -> Self {
        Self::with_settings(
            horizon,
            IpmSettings {
                tol_primal: tolerance,
                tol_dual: tolerance,
                tol_mu: tolerance,
                ..IpmSettings::default()
            },
        )
    }

    /// Buffers for `horizon` steps with the given interior-point settings.
    pub fn with_settings(horizon: usize, ipm_settings: IpmSettings) -> Self {
        Self {
            horizon,
            ipm_settings,
            start: IpmStart::Support,
            support_mu0: SUPPORT_MU0,
            patterns: Vec::with_capacity(CACHE_PATTERNS),
            current: None,
            clock: 0,
            stance: vec![0; horizon],
            stance_feet: vec![[0; FEET]; horizon],
            x0: [0.0; NR],
            constant: 0.0,
            weight: 0.0,
            mu: 0.0,
            f_max: 0.0,
            build_error: None,
        }
    }

    /// Chooses the starting point (default [`IpmStart::Support`]).
    pub fn set_start(&mut self, start: IpmStart) {
        self.start = start;
    }

    /// Sets the complementarity `mu0` the support start is centred at (its multipliers are
    /// `mu0 / s`; default [`SUPPORT_MU0`]).
    ///
    /// # Errors
    /// `mu0` not finite and positive.
    pub fn set_support_mu0(&mut self, mu0: f64) -> Result<(), MpcError> {
        if !(mu0.is_finite() && mu0 > 0.0) {
            return Err(MpcError::SolverFailed {
                solver: NAME,
                status: format!("support_mu0 must be finite and positive, got {mu0}"),
            });
        }
        self.support_mu0 = mu0;
        Ok(())
    }

    /// Interior-point settings (applied to every cached solver at the next solve).
    pub fn ipm_settings_mut(&mut self) -> &mut IpmSettings {
        &mut self.ipm_settings
    }

    /// The interior-point solver of the last build's contact pattern, if any.
    pub fn solver(&self) -> Option<&IpmSolver> {
        self.current.map(|i| &self.patterns[i].solver)
    }

    /// The stage-wise problem of the last build, if any.
    pub fn stagewise(&self) -> Option<&ConstrainedLq> {
        self.current.map(|i| &self.patterns[i].problem)
    }

    /// Number of contact patterns set up so far (kept in the cache).
    pub fn cached_patterns(&self) -> usize {
        self.patterns.len()
    }

    /// Finds or creates the pattern of `self.stance`; returns its index.
    fn pattern_index(&mut self) -> Result<usize, String> {
        self.clock += 1;
        if let Some(i) = self
            .patterns
            .iter()
            .position(|p| p.counts[..] == self.stance[..])
        {
            self.patterns[i].used = self.clock;
            return Ok(i);
        }
        // Allocation happens here only: a pattern not seen before.
        let stages: Vec<ConstrainedLqStage> = self
            .stance
            .iter()
            .map(|&n| {
                let nu = 3 * n;
                let nc = PYRAMID_ROWS * n;
                let mut lq = LqStage::zeros(NR, nu);
                lq.A.fill_with_identity();
                let fz: Vec<usize> = (0..n).flat_map(|a| [3 * a + 2; BOUNDS_PER_FOOT]).collect();
                let lb: Vec<f64> = (0..n).flat_map(|_| [0.0, f64::NEG_INFINITY]).collect();
                let ub: Vec<f64> = (0..n).flat_map(|_| [f64::INFINITY, 0.0]).collect();
                let ineq = Inequalities::general(
                    DMatrix::zeros(nc, NR),
                    DMatrix::zeros(nc, nu),
                    &vec![f64::NEG_INFINITY; nc],
                    &vec![0.0; nc],
                )
                .with_input_bounds(BoxBounds::new(fz, &lb, &ub));
                ConstrainedLqStage { lq, ineq }
            })
            .collect();
        let mut tq = LqTerminal::zeros(NR);
        tq.Q.fill_with_identity();
        let terminal = ConstrainedLqTerminal {
            lq: tq,
            ineq: Inequalities::none(NR, 0),
        };
        let problem = ConstrainedLq::new(stages, terminal).map_err(|e| e.to_string())?;
        let solver =
            IpmSolver::new(&problem, self.ipm_settings.clone()).map_err(|e| e.to_string())?;
        let xs = vec![DVector::zeros(NR); self.horizon + 1];
        let us = self.stance.iter().map(|&n| DVector::zeros(3 * n)).collect();
        let entry = Pattern {
            counts: self.stance.clone(),
            problem,
            solver,
            xs,
            us,
            used: self.clock,
        };
        if self.patterns.len() < CACHE_PATTERNS {
            self.patterns.push(entry);
            Ok(self.patterns.len() - 1)
        } else {
            let (i, _) = self
                .patterns
                .iter()
                .enumerate()
                .min_by_key(|(_, p)| p.used)
                .expect("cache is full, so not empty");
            self.patterns[i] = entry;
            Ok(i)
        }
    }

    fn try_build(
        &mut self,
        settings: &LocoMpcSettings,
        problem: &LocoMpcProblem,
    ) -> Result<(), String> {
        settings.validate()?;
        let kh = self.horizon;
        if settings.horizon != kh
            || problem.contact.len() != kh
            || problem.x_ref.len() != kh
            || problem.force_ref.len() != kh
        {
            return Err(format!(
                "horizon: the solver has {kh} steps, the settings {} and the problem {}",
                settings.horizon,
                problem.contact.len()
            ));
        }
        for k in 0..kh {
            let mut n = 0;
            for f in 0..FEET {
                if problem.contact[k][f] {
                    self.stance_feet[k][n] = f;
                    n += 1;
                }
            }
            self.stance[k] = n;
        }
        let idx = self.pattern_index()?;
        self.current = Some(idx);
        let (ad, bd) = problem
            .model
            .discrete(problem.yaw, &problem.feet, settings.dt_s);
        let w = settings.state_weights();
        let (g_rows, h) = foot_rows(settings.mu, settings.f_max_n);
        let alpha = settings.alpha;
        let p = &mut self.patterns[idx].problem;
        let mut constant = 0.0;
        for k in 0..kh {
            let st = &mut p.stages[k];
            let lq = &mut st.lq;
            // Column slices (both column-major): rows 0..NR of each of the first NR columns.
            let (adv, av) = (ad.as_slice(), lq.A.as_mut_slice());
            for c in 0..NR {
                av[NR * c..NR * (c + 1)].copy_from_slice(&adv[NX * c..NX * c + NR]);
            }
            for r in 0..NR {
                lq.b[r] = (NR..NX).map(|c| adv[NX * c + r] * problem.x0[c]).sum();
            }
            // Stage k's state cost is on x_k (k >= 1), with the reference x_ref[k - 1].
            zero(&mut lq.Q);
            zero(&mut lq.q);
            if k > 0 {
                cost_on_state(&mut lq.Q, &mut lq.q, &w, &problem.x_ref[k - 1]);
            }
            zero(&mut lq.R);
            let ineq = &mut st.ineq;
            zero(&mut ineq.D);
            for n in 0..self.stance[k] {
                let f = self.stance_feet[k][n];
                for a in 0..3 {
                    let col = 3 * n + a;
                    let src = NX * (3 * f + a);
                    lq.B.as_mut_slice()[NR * col..NR * (col + 1)]
                        .copy_from_slice(&bd.as_slice()[src..src + NR]);
                    lq.R[(col, col)] = 2.0 * alpha;
                    let fr = problem.force_ref[k][f][a];
                    lq.r[col] = -2.0 * alpha * fr;
                    constant += alpha * fr * fr;
                }
                for (i, row) in g_rows.iter().take(PYRAMID_ROWS).enumerate() {
                    let ri = PYRAMID_ROWS * n + i;
                    for a in 0..3 {
                        ineq.D[(ri, 3 * n + a)] = row[a];
                    }
                    ineq.lb[ri] = f64::NEG_INFINITY;
                    ineq.ub[ri] = h[i];
                }
                ineq.input_bounds.ub[BOUNDS_PER_FOOT * n + 1] = settings.f_max_n;
            }
            if k > 0 {
                constant += state_constant(&w, &problem.x_ref[k - 1]);
            }
        }
        let t = &mut p.terminal.lq;
        zero(&mut t.Q);
        zero(&mut t.q);
        cost_on_state(&mut t.Q, &mut t.q, &w, &problem.x_ref[kh - 1]);
        constant += state_constant(&w, &problem.x_ref[kh - 1]);
        self.constant = constant;
        for i in 0..NR {
            self.x0[i] = problem.x0[i];
        }
        self.weight = (-problem.x0[GRAVITY_STATE] * problem.model.mass_kg).abs();
        self.mu = settings.mu;
        self.f_max = settings.f_max_n;
        Ok(())
    }
}

impl RiccatiIpmQp {
    /// The [`IpmStart::Support`] point into the pattern's guess buffers and the solver.
    fn support_guess(&mut self, idx: usize) {
        let pat = &mut self.patterns[idx];
        let weight = self.weight;
        let f_max = self.f_max;
        pat.xs[0].copy_from_slice(&self.x0);
        for k in 0..self.horizon {
            let n = self.stance[k];
            if n > 0 {
                // Strictly inside 0 < f_z < f_max (and the pyramid, with f_x = f_y = 0).
                let fz = (weight / n as f64).clamp(0.05 * f_max, 0.5 * f_max);
                for a in 0..n {
                    pat.us[k][3 * a] = 0.0;
                    pat.us[k][3 * a + 1] = 0.0;
                    pat.us[k][3 * a + 2] = fz;
                }
            }
            let (head, tail) = pat.xs.split_at_mut(k + 1);
            let next = &mut tail[0];
            let lq = &pat.problem.stages[k].lq;
            next.copy_from(&lq.b);
            next.gemv(1.0, &lq.A, &head[k], 1.0);
            next.gemv(1.0, &lq.B, &pat.us[k], 1.0);
        }
        // The guess is finite and of the right shapes by construction.
        let _ = pat.solver.set_initial_guess(&pat.xs, &pat.us);
        for pi in pat.solver.costates_mut() {
            pi.fill(0.0);
        }
        let (g_rows, h) = foot_rows(self.mu, f_max);
        let mu0 = self.support_mu0;
        for k in 0..self.horizon {
            let (y_gen, _, y_bu) = pat.solver.multipliers_mut(k);
            for a in 0..self.stance[k] {
                let u = &pat.us[k];
                for (i, row) in g_rows.iter().take(PYRAMID_ROWS).enumerate() {
                    let gu: f64 = (0..3).map(|c| row[c] * u[3 * a + c]).sum();
                    let slack = (h[i] - gu).max(1e-8);
                    // Upper-side rows: net multiplier is minus lam.
                    y_gen[PYRAMID_ROWS * a + i] = -mu0 / slack;
                }
                // f_z >= 0 (lower side: net multiplier lam), f_z <= f_max (upper: minus lam).
                let fz = u[3 * a + 2];
                y_bu[BOUNDS_PER_FOOT * a] = mu0 / fz.max(1e-8);
                y_bu[BOUNDS_PER_FOOT * a + 1] = -mu0 / (f_max - fz).max(1e-8);
            }
        }
    }
}

/// `Q = 2 diag(w)`, `q = -2 diag(w) x_ref`.
fn cost_on_state(
    q_mat: &mut DMatrix<f64>,
    q_vec: &mut DVector<f64>,
    w: &[f64; NX],
    x_ref: &super::srb::State,
) {
    for i in 0..NR {
        q_mat[(i, i)] = 2.0 * w[i];
        q_vec[i] = -2.0 * w[i] * x_ref[i];
    }
}

/// `|x_ref|^2_L`.
fn state_constant(w: &[f64; NX], x_ref: &super::srb::State) -> f64 {
    (0..NX).map(|i| w[i] * x_ref[i] * x_ref[i]).sum()
}

impl ForceSolver for RiccatiIpmQp {
    fn name(&self) -> &'static str {
        NAME
    }

    fn build(&mut self, settings: &LocoMpcSettings, problem: &LocoMpcProblem) {
        self.build_error = self.try_build(settings, problem).err();
        if self.build_error.is_some() {
            self.current = None;
        }
    }

    fn solve_built(
        &mut self,
        _settings: &LocoMpcSettings,
        forces: &mut [[[f64; 3]; FEET]],
    ) -> Result<QpInfo, MpcError> {
        let fail = |status: String| MpcError::SolverFailed {
            solver: NAME,
            status,
        };
        if let Some(e) = &self.build_error {
            return Err(fail(e.clone()));
        }
        let idx = self
            .current
            .ok_or_else(|| fail("solve_built before build".into()))?;
        if forces.len() != self.horizon {
            return Err(fail(format!(
                "forces: {} steps, expected {}",
                forces.len(),
                self.horizon
            )));
        }
        if self.start == IpmStart::Support {
            self.support_guess(idx);
        }
        let pat = &mut self.patterns[idx];
        let mut wanted = self.ipm_settings.clone();
        if self.start == IpmStart::Support {
            wanted.warm_start = true;
            wanted.warm_start_margin = 1e-12;
        }
        if pat.solver.settings() != &wanted {
            *pat.solver.settings_mut() = wanted;
        }
        let report = pat
            .solver
            .solve(&pat.problem, &self.x0)
            .map_err(|e| fail(e.to_string()))?;
        match report.status {
            IpmStatus::Solved | IpmStatus::AlmostSolved => {}
            IpmStatus::PrimalInfeasible => return Err(MpcError::Infeasible { solver: NAME }),
            other => return Err(fail(format!("{other:?}"))),
        }
        let objective = report.objective + self.constant;
        let iterations = report.iterations as u32;
        let us = pat.solver.inputs();
        for (k, step) in forces.iter_mut().enumerate() {
            *step = [[0.0; 3]; FEET];
            for n in 0..self.stance[k] {
                let f = self.stance_feet[k][n];
                step[f] = [us[k][3 * n], us[k][3 * n + 1], us[k][3 * n + 2]];
            }
        }
        Ok(QpInfo {
            objective,
            iterations,
        })
    }
}
