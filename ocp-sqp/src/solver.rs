//! The multiple-shooting SQP solver.

use crate::hard::{HardConstraints, INFEASIBLE_QP};
use crate::linearize::{
    add_dynamics_curvature, evaluate_stages_by_term, evaluate_terminal, find_culprit,
    linearize_stages_by_term, linearize_terminal, project_stage, project_terminal, NodeInput,
};
use crate::linesearch::{armijo_accepts, updated_penalty, Filter, MeritPoint};
use crate::report::{
    ConstraintReport, ConvergenceTest, Failure, SqpReport, SqpStatus, TermKind, TermTime,
};
use crate::riccati::{LqStage, LqTerminal, Riccati, RiccatiError};
use crate::settings::{Convexify, HessianMode, LineSearch, SettingsError, SqpSettings};
use crate::workers::Workers;
use crate::workspace::{NodeEval, NodeValues, Structure, TermClock};
use nalgebra::{DMatrix, DVector};
use ocp_core::linalg::{axpy_matrix, copy, gemv, zero, Op};
use ocp_core::{OcpError, OcpProblem};
use std::time::Instant;
use thiserror::Error;

/// Misuse of the solver, found before any iteration runs.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SqpError {
    /// The problem definition is inconsistent.
    #[error("invalid problem: {0}")]
    Problem(#[from] OcpError),
    /// A setting is out of range.
    #[error("invalid settings: {0}")]
    Settings(#[from] SettingsError),
    /// An argument has the wrong length.
    #[error("{what} has length {found}, expected {expected}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// Needed length.
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// A node index past the end of a trajectory.
    #[error("{what} {index} is out of range: the trajectory has {len} nodes (0..{len})")]
    IndexOutOfRange {
        /// Which index.
        what: &'static str,
        /// The index given.
        index: usize,
        /// The trajectory's number of nodes.
        len: usize,
    },
    /// An MPC tick's time is earlier than the start of the current plan (the last tick that
    /// produced one).
    #[error("tick time {t} is earlier than the current plan's start {previous}")]
    TimeWentBackwards {
        /// The current plan's start time.
        previous: f64,
        /// The time given.
        t: f64,
    },
    /// An argument holds NaN or an infinity.
    #[error("{what} has a non-finite entry at index {index}")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// First offending index.
        index: usize,
    },
    /// The problem's terms or a structural setting changed since set-up.
    #[error("{0} changed since the solver was set up; build a new solver")]
    StructureChanged(&'static str),
    /// [`SqpSolver::feedback`] without a [`SqpSolver::prepare`] since the last feedback or
    /// solve, or after a change to the problem, the settings or the iterate.
    #[error(
        "feedback without a valid preparation: call prepare first (once per feedback, after \
         any change to the problem, the settings or the guess)"
    )]
    NotPrepared,
    /// The call does not support this problem.
    #[error("not supported: {0}")]
    Unsupported(&'static str),
    /// The worker thread pool could not be built.
    #[error("thread pool: {0}")]
    ThreadPool(String),
}

/// `Err(NonFinite)` naming `what` and the first entry of `v` that is not finite.
pub(crate) fn check_finite(what: &'static str, v: &[f64]) -> Result<(), SqpError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(SqpError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// A multiple-shooting SQP solver for an [`OcpProblem`] over a fixed horizon.
///
/// Each iteration linearises every stage, solves the LQ subproblem by a Riccati recursion,
/// and takes a step along it by a backtracking line search ([`crate::LineSearch`]: a filter
/// with memory by default, or an exact-penalty merit function; [`crate::linesearch`] says
/// why). All storage is made in [`SqpSolver::new`]: with one
/// thread, an iteration allocates nothing.
///
/// # Examples
/// ```
/// use ocp_core::*;
/// use ocp_sqp::{SqpSolver, SqpSettings, SqpStatus};
/// struct Integrator1;
/// impl DynamicsFn for Integrator1 {
///     fn nx(&self) -> usize { 1 }
///     fn nu(&self) -> usize { 1 }
///     fn flow<D: Scalar>(&self, _: &StageContext, _x: &[D], u: &[D], xdot: &mut [D]) { xdot[0] = u[0]; }
/// }
/// let mut problem = OcpProblem::new(AutoDiff(Integrator1));
/// problem.add_stage_cost("track", QuadraticTrackingCost::diagonal(&[1.0], &[0.1]).unwrap()).unwrap();
/// let mut solver = SqpSolver::new(problem, SqpSettings::default().with_horizon(20, 0.1)).unwrap();
/// let report = solver.solve(0.0, &[1.0]).unwrap();
/// assert_eq!(report.status, SqpStatus::Converged);
/// assert!(solver.states()[20][0].abs() < 0.2); // driven towards the zero reference
/// ```
pub struct SqpSolver {
    problem: OcpProblem,
    settings: SqpSettings,
    structural: (usize, f64, usize),
    structure: Structure,
    xs: Vec<DVector<f64>>,
    us: Vec<DVector<f64>>,
    cand_xs: Vec<DVector<f64>>,
    cand_us: Vec<DVector<f64>>,
    dxs: Vec<DVector<f64>>,
    dus: Vec<DVector<f64>>,
    costates: Vec<DVector<f64>>,
    adjoint: Vec<DVector<f64>>,
    lq: Vec<LqStage>,
    lq_terminal: LqTerminal,
    nodes: Vec<NodeEval>,
    terminal: NodeEval,
    riccati: Riccati,
    pool: Option<Workers>,
    report: SqpReport,
    filter: Filter,
    /// Current step damping `lambda` of [`SqpSettings::step_damping`] (0 until first used).
    damping: f64,
    t0: f64,
    /// Hard constraints and the interior-point QP solver; `None` keeps the Riccati-only path.
    hard: Option<HardConstraints>,
    /// The next solve's first hard-constraint QP starts from the last QP's multipliers.
    warm_start_duals: bool,
    /// Where the two-phase real-time iteration stands ([`SqpSolver::prepare`]).
    prepared: Preparation,
}

/// The state of the two-phase real-time iteration between [`SqpSolver::prepare`] and
/// [`SqpSolver::feedback`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Preparation {
    /// No preparation since the last feedback or solve.
    None,
    /// Linearised and factored: the feedback may take its step.
    Ready,
    /// The preparation failed (its report says how); the feedback keeps the iterate.
    Failed,
}

fn run_stages<F>(pool: Option<&Workers>, nodes: &mut [NodeEval], lq: &mut [LqStage], f: F)
where
    F: Fn(usize, &mut NodeEval, &mut LqStage) + Send + Sync,
{
    match pool {
        Some(pool) => pool.for_each(nodes, lq, f),
        None => {
            for (k, (n, l)) in nodes.iter_mut().zip(lq.iter_mut()).enumerate() {
                f(k, n, l);
            }
        }
    }
}

/// [`run_stages`] a block of consecutive stages at a time: `f(k0, nodes, lq)` on blocks that
/// cover every stage once (the whole horizon in one block without helpers).
fn run_blocks<F>(pool: Option<&Workers>, nodes: &mut [NodeEval], lq: &mut [LqStage], f: F)
where
    F: Fn(usize, &mut [NodeEval], &mut [LqStage]) + Send + Sync,
{
    match pool {
        Some(pool) => pool.for_each_block(nodes, lq, f),
        None => {
            let n = nodes.len();
            f(0, nodes, &mut lq[..n]);
        }
    }
}

/// Sums the node values into a merit point; the first failure wins.
fn sum_values(nodes: &[NodeEval], terminal: &NodeValues) -> (MeritPoint, Option<Failure>) {
    let mut p = MeritPoint {
        objective: terminal.cost + terminal.penalty,
        penalty: terminal.penalty,
        defect_l1: 0.0,
        defect_inf: 0.0,
        hard_l1: 0.0,
        hard_inf: 0.0,
    };
    let mut failure = None;
    for (k, n) in nodes.iter().enumerate() {
        let v = &n.values;
        p.objective += v.cost + v.penalty;
        p.penalty += v.penalty;
        p.defect_l1 += v.defect_l1;
        p.defect_inf = p.defect_inf.max(v.defect_inf);
        if failure.is_none() {
            if let Some(what) = v.failure {
                failure = Some(Failure::at(k, what));
            }
        }
    }
    if failure.is_none() {
        if let Some(what) = terminal.failure {
            failure = Some(Failure::at(nodes.len(), what));
        }
    }
    (p, failure)
}

/// Checks index, length and finiteness, then copies `value` into `trajectory[k]`.
fn set_node_guess(
    trajectory: &mut [DVector<f64>],
    k: usize,
    value: &[f64],
    what: (&'static str, &'static str),
) -> Result<(), SqpError> {
    let len = trajectory.len();
    let node = trajectory.get_mut(k).ok_or(SqpError::IndexOutOfRange {
        what: what.0,
        index: k,
        len,
    })?;
    if value.len() != node.len() {
        return Err(SqpError::DimensionMismatch {
            what: what.1,
            expected: node.len(),
            found: value.len(),
        });
    }
    check_finite(what.1, value)?;
    node.as_mut_slice().copy_from_slice(value);
    Ok(())
}

fn inf_norm(v: &[DVector<f64>]) -> f64 {
    v.iter()
        .flat_map(|x| x.iter())
        .fold(0.0, |m, x| m.max(x.abs()))
}

impl SqpSolver {
    /// Validates the problem and settings and makes every buffer.
    ///
    /// The initial guess is `x_k = 0`, `u_k = 0`; set another with
    /// [`SqpSolver::set_initial_guess`].
    ///
    /// # Errors
    /// [`SqpError::Problem`], [`SqpError::Settings`], [`SqpError::ThreadPool`].
    pub fn new(problem: OcpProblem, settings: SqpSettings) -> Result<Self, SqpError> {
        problem.validate()?;
        settings.validate()?;
        let (nx, nu, n) = (problem.nx(), problem.nu(), settings.horizon_nodes);
        let vx = || vec![DVector::zeros(nx); n + 1];
        let vu = || vec![DVector::zeros(nu); n];
        let pool = if settings.threads > 1 {
            Some(Workers::new(settings.threads).map_err(|e| SqpError::ThreadPool(e.to_string()))?)
        } else {
            None
        };
        let names = |set: &ocp_core::TermSet<ocp_core::SoftConstraint>| {
            set.iter().map(|t| t.name().to_string()).collect::<Vec<_>>()
        };
        let hard_names = |set: &ocp_core::TermSet<dyn ocp_core::Constraint>| {
            set.iter().map(|t| t.name().to_string()).collect::<Vec<_>>()
        };
        let report = SqpReport::new(
            names(&problem.stage_constraints),
            names(&problem.terminal_constraints),
            hard_names(&problem.hard_constraints),
            hard_names(&problem.terminal_hard_constraints),
        );
        let hard = HardConstraints::new(&problem, n)
            .map_err(|e| SqpError::Problem(OcpError::invalid("hard constraints", e.to_string())))?;
        let node = NodeEval::new(&problem, false);
        Ok(Self {
            structure: Structure::of(&problem),
            structural: (settings.horizon_nodes, settings.dt, settings.threads),
            xs: vx(),
            us: vu(),
            cand_xs: vx(),
            cand_us: vu(),
            dxs: vx(),
            dus: vu(),
            costates: vx(),
            adjoint: vx(),
            lq: vec![LqStage::zeros(nx, nu); n],
            lq_terminal: LqTerminal::zeros(nx),
            nodes: vec![node; n],
            terminal: NodeEval::new(&problem, true),
            riccati: Riccati::new(nx, nu, n),
            pool,
            report,
            // At most 4096 entries (the oldest is dropped when full), so a huge
            // `max_iterations` does not allocate for it.
            filter: Filter::with_capacity(settings.max_iterations.clamp(64, 4096)),
            damping: 0.0,
            settings,
            problem,
            t0: 0.0,
            hard,
            warm_start_duals: false,
            prepared: Preparation::None,
        })
    }

    /// The problem (terms, reference, parameters).
    pub fn problem(&self) -> &OcpProblem {
        &self.problem
    }

    /// The problem, mutably: change parameters, the reference, term weights and active flags
    /// between solves. Adding or removing terms makes the next solve return
    /// [`SqpError::StructureChanged`]; build a new solver for that. Discards a preparation
    /// ([`SqpSolver::prepare`]): it was made with the problem as it was.
    pub fn problem_mut(&mut self) -> &mut OcpProblem {
        self.prepared = Preparation::None;
        &mut self.problem
    }

    /// Gives the problem back.
    pub fn into_problem(self) -> OcpProblem {
        self.problem
    }

    /// The settings.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }

    /// The settings, mutably (tolerances, iteration limit, Hessian mode, line search; the
    /// structural fields `horizon_nodes`, `dt`, `threads` must stay as they were). Discards a
    /// preparation ([`SqpSolver::prepare`]): it was made with the settings as they were.
    pub fn settings_mut(&mut self) -> &mut SqpSettings {
        self.prepared = Preparation::None;
        &mut self.settings
    }

    /// Whether the next [`SqpSolver::solve`] starts its first hard-constraint QP from the last
    /// QP's multipliers and a zero step ([`crate::Mpc`] sets it for each tick after the first
    /// and clears it after the tick; off by default: a solve from scratch starts the interior
    /// point cold).
    pub fn set_dual_warm_start(&mut self, on: bool) {
        self.warm_start_duals = on;
    }

    /// Number of intervals `N`.
    pub fn horizon_nodes(&self) -> usize {
        self.xs.len() - 1
    }

    /// Start time of the last solve.
    pub fn start_time(&self) -> f64 {
        self.t0
    }

    /// Time of node `k` in the last solve.
    pub fn node_time(&self, k: usize) -> f64 {
        self.t0 + k as f64 * self.settings.dt
    }

    /// State trajectory `x_0..x_N` (the current iterate).
    pub fn states(&self) -> &[DVector<f64>] {
        &self.xs
    }

    /// Input trajectory `u_0..u_{N-1}` (the current iterate).
    pub fn inputs(&self) -> &[DVector<f64>] {
        &self.us
    }

    /// The iterate, mutably (discards a preparation).
    pub(crate) fn trajectories_mut(&mut self) -> (&mut [DVector<f64>], &mut [DVector<f64>]) {
        self.prepared = Preparation::None;
        (&mut self.xs, &mut self.us)
    }

    /// Costates `lambda_0..lambda_N` of the last LQ subproblem (multipliers of the dynamics).
    pub fn costates(&self) -> &[DVector<f64>] {
        &self.costates
    }

    /// Riccati feedback gain `K_k` of the last solve: `u = u_k + K_k (x - x_k)` is the
    /// locally optimal policy around the plan. With hard constraints, the interior-point
    /// solver's last gains; after a solve that converged without an LQ solve, those of one
    /// backward pass at its solution.
    ///
    /// # Panics
    /// When `k` is not a stage (`k >= horizon_nodes`), as slice indexing does.
    pub fn feedback_gain(&self, k: usize) -> &DMatrix<f64> {
        self.riccati.gain(k)
    }

    /// The report of the last solve.
    pub fn report(&self) -> &SqpReport {
        &self.report
    }

    /// Sets the whole initial guess (`N + 1` states, `N` inputs). Discards a preparation
    /// ([`SqpSolver::prepare`]): it linearised the old iterate.
    ///
    /// # Errors
    /// Wrong lengths or non-finite entries; the guess (and a preparation) is unchanged then.
    pub fn set_initial_guess(
        &mut self,
        states: &[DVector<f64>],
        inputs: &[DVector<f64>],
    ) -> Result<(), SqpError> {
        let n = self.horizon_nodes();
        if states.len() != n + 1 {
            return Err(SqpError::DimensionMismatch {
                what: "state guess",
                expected: n + 1,
                found: states.len(),
            });
        }
        if inputs.len() != n {
            return Err(SqpError::DimensionMismatch {
                what: "input guess",
                expected: n,
                found: inputs.len(),
            });
        }
        for x in states {
            if x.len() != self.structure.nx {
                return Err(SqpError::DimensionMismatch {
                    what: "state guess entry",
                    expected: self.structure.nx,
                    found: x.len(),
                });
            }
            check_finite("state guess", x.as_slice())?;
        }
        for u in inputs {
            if u.len() != self.structure.nu {
                return Err(SqpError::DimensionMismatch {
                    what: "input guess entry",
                    expected: self.structure.nu,
                    found: u.len(),
                });
            }
            check_finite("input guess", u.as_slice())?;
        }
        for (d, s) in self.xs.iter_mut().zip(states) {
            copy(d, s);
        }
        for (d, s) in self.us.iter_mut().zip(inputs) {
            copy(d, s);
        }
        self.prepared = Preparation::None;
        Ok(())
    }

    /// Sets the guess of one node's state (discards a preparation, as
    /// [`SqpSolver::set_initial_guess`]).
    ///
    /// # Errors
    /// Index out of range, wrong length or non-finite entries.
    pub fn set_state_guess(&mut self, k: usize, x: &[f64]) -> Result<(), SqpError> {
        set_node_guess(&mut self.xs, k, x, ("state node index", "state guess"))?;
        self.prepared = Preparation::None;
        Ok(())
    }

    /// Sets the guess of one node's input (discards a preparation, as
    /// [`SqpSolver::set_initial_guess`]).
    ///
    /// # Errors
    /// Index out of range, wrong length or non-finite entries.
    pub fn set_input_guess(&mut self, k: usize, u: &[f64]) -> Result<(), SqpError> {
        set_node_guess(&mut self.us, k, u, ("input node index", "input guess"))?;
        self.prepared = Preparation::None;
        Ok(())
    }

    /// Solves from state `x0` at time `t0`, starting at the current iterate (the initial
    /// guess, or the previous solution: a warm start).
    ///
    /// Runs at most [`SqpSettings::max_iterations`] iterations. The returned report says how
    /// it ended; the iterate always stays finite.
    ///
    /// # Errors
    /// Misuse only: wrong `x0` length, non-finite `x0` or `t0`, a problem whose structure or
    /// a structural setting changed since set-up, or invalid settings.
    pub fn solve(&mut self, t0: f64, x0: &[f64]) -> Result<&SqpReport, SqpError> {
        let start = Instant::now();
        self.check_state("x0", x0)?;
        check_finite("t0", &[t0])?;
        self.check_ready()?;
        self.prepared = Preparation::None;
        self.t0 = t0;
        self.xs[0].as_mut_slice().copy_from_slice(x0);
        self.fill_references();
        let s = self.settings;
        let n = self.horizon_nodes();
        self.reset_report();
        let mut mu = s.merit_penalty;
        self.filter.clear();
        // Row scales: evaluated at the solve's first iterate, frozen for the whole solve.
        self.refresh_row_scales();
        if let Some(hard) = self.hard.as_mut() {
            hard.start_solve(self.warm_start_duals, s.qp_tolerance, s.qp_cold_start);
        }
        let mut current: Option<MeritPoint> = None;
        // Whether this solve's LQ subproblem was solved (and so the gains are this solve's).
        let mut lq_solved = false;
        let mut values_current = false;
        let warmup = if s.hessian.uses_curvature() {
            s.gauss_newton_warmup
        } else {
            0
        };
        for iter in 0..s.max_iterations {
            let mode = if iter < warmup {
                HessianMode::GaussNewton
            } else {
                s.hessian
            };
            if warmup > 0 && iter == warmup {
                // The switch from the Gauss-Newton warm-up: a restart from the iterate reached
                // (the warm-up's filter entries and merit weight belong to another model).
                self.filter.clear();
                mu = s.merit_penalty;
            }
            // 1. Linearise every node at the current iterate.
            let tl = Instant::now();
            let (point, failure, kkt) = self.linearize_all(mode, s.parallel(n));
            // Convexification up front: always with hard constraints (the interior-point
            // solver needs a convex QP) or when asked; otherwise only if the Riccati recursion
            // finds the subproblem indefinite (below).
            let curved = mode.uses_curvature();
            let mut projected = 0;
            let convexify = s.convexify.resolved(mode);
            if failure.is_none()
                && curved
                && (self.hard.is_some() || convexify == Convexify::Always)
            {
                projected = self.project_all(s.min_hessian_eigenvalue, s.parallel(n));
            }
            self.report.timings.linearization += tl.elapsed();
            if let Some(mut f) = failure {
                self.name_failure(&mut f, false);
                self.report.status = SqpStatus::NumericalFailure;
                self.report.failure = Some(f);
                values_current = false;
                break;
            }
            let (mut point, mut kkt) = (point, kkt);
            if let Some(hard) = self.hard.as_mut() {
                match hard.evaluate(
                    &self.problem,
                    &mut self.nodes,
                    &mut self.terminal,
                    &self.xs,
                    &self.us,
                    self.t0,
                    s.dt,
                    true,
                ) {
                    Ok(v) => {
                        point.hard_l1 = v.l1;
                        point.hard_inf = v.inf;
                    }
                    Err(f) => {
                        self.report.status = SqpStatus::NumericalFailure;
                        self.report.failure = Some(f);
                        values_current = false;
                        break;
                    }
                }
                // The KKT residual with the hard constraints' multipliers (of the last QP).
                kkt = hard.kkt(&self.lq, &self.lq_terminal, &mut self.adjoint);
            }
            values_current = true;
            current = Some(point);
            self.report.kkt_residual = kkt;
            self.report.projected_eigenvalues = projected;
            if kkt <= s.tol_kkt && point.feasible(s.tol_defect) {
                self.report.status = SqpStatus::Converged;
                self.report.converged_by = Some(ConvergenceTest::Kkt);
                break;
            }
            // Step damping: `lambda I` on the state and input blocks of the LQ subproblem
            // only (the values, the KKT residual and the merit above are the problem's own).
            let damped = self.add_step_damping();
            // 2. LQ subproblem (a QP with the interior-point solver when there are hard
            // constraints).
            let tq = Instant::now();
            if let Some(hard) = self.hard.as_mut() {
                hard.load_lq(&self.lq, &self.lq_terminal);
                let qp = hard.solve_qp();
                self.report.qp_iterations += hard.last_qp_iterations();
                if let Err(mut f) = qp {
                    self.report.timings.lq_solve += tq.elapsed();
                    self.report.status = if f.what == INFEASIBLE_QP {
                        SqpStatus::Infeasible
                    } else {
                        SqpStatus::NumericalFailure
                    };
                    if let Some(c) = f.constraint {
                        let names = if c.terminal {
                            &self.report.terminal_hard_constraints
                        } else {
                            &self.report.hard_constraints
                        };
                        f.term = names.get(c.term).map(|r| r.name.clone());
                    }
                    self.report.failure = Some(f);
                    break;
                }
                for (d, v) in self.dxs.iter_mut().zip(hard.ipm.states()) {
                    copy(d, v);
                }
                for (d, v) in self.dus.iter_mut().zip(hard.ipm.inputs()) {
                    copy(d, v);
                }
                for (d, v) in self.costates.iter_mut().zip(hard.ipm.costates()) {
                    copy(d, v);
                }
                // The plan's feedback: the QP's last Riccati gains.
                for k in 0..n {
                    hard.ipm.feedback_gain_into(k, self.riccati.gain_mut(k));
                }
            }
            let lq_ok = if self.hard.is_some() {
                Ok(())
            } else {
                let retry = curved && convexify == Convexify::WhenIndefinite;
                self.factor_lq(retry, s.parallel(n), &mut projected)
            };
            self.report.projected_eigenvalues = projected;
            self.report.regularizations += self.riccati.regularizations();
            if let Err(e) = lq_ok {
                self.report.timings.lq_solve += tq.elapsed();
                self.report.status = SqpStatus::NumericalFailure;
                self.report.failure = Some(Failure::at(e.stage(), "riccati"));
                break;
            }
            lq_solved = true;
            // x_0 is the measured state, so dx_0 = 0.
            zero(&mut self.dxs[0]);
            if self.hard.is_none() {
                self.riccati
                    .forward(&self.lq, &mut self.dxs, &mut self.dus, &mut self.costates)
                    .expect("the solver's own buffers fit its workspace");
            }
            self.report.timings.lq_solve += tq.elapsed();
            let step_norm = inf_norm(&self.dxs).max(inf_norm(&self.dus));
            if !step_norm.is_finite() {
                self.report.status = SqpStatus::NumericalFailure;
                self.report.failure = Some(Failure::at(0, "riccati"));
                break;
            }
            if !damped && step_norm <= s.tol_step && point.feasible(s.tol_defect) {
                self.report.step_norm = step_norm;
                self.report.status = SqpStatus::Converged;
                self.report.converged_by = Some(ConvergenceTest::Step);
                break;
            }
            // 3. Line search (filter or merit function), backtracking from the full step.
            let ts = Instant::now();
            let mut objective_slope = 0.0;
            for k in 0..n {
                objective_slope += self.lq[k].q.dot(&self.dxs[k]) + self.lq[k].r.dot(&self.dus[k]);
            }
            objective_slope += self.lq_terminal.q.dot(&self.dxs[n]);
            let mut lambda_inf = inf_norm(&self.costates[1..]);
            if let Some(hard) = &self.hard {
                lambda_inf = lambda_inf.max(hard.multiplier_inf());
            }
            mu = updated_penalty(mu, lambda_inf);
            let directional = objective_slope - mu * point.infeasibility();
            let m0 = point.merit(mu);
            if self.filter.is_empty() {
                self.filter.start(point.infeasibility());
            }
            let mut alpha = 1.0;
            let mut accepted: Option<MeritPoint> = None;
            // The last trial whose point was not finite: its step length and failure.
            let mut nonfinite = None;
            while alpha >= s.min_step_length {
                let trial = self.evaluate_candidate(alpha);
                self.report.trial_points += 1;
                values_current = false;
                match trial {
                    Err(f) => {
                        self.report.nonfinite_trials += 1;
                        nonfinite = Some((alpha, f));
                    }
                    Ok(t) => {
                        let ok = match s.line_search {
                            LineSearch::Merit => {
                                armijo_accepts(m0, t.merit(mu), alpha, directional, s.armijo)
                            }
                            LineSearch::Filter => {
                                self.filter
                                    .accepts(&point, &t, alpha, objective_slope, s.armijo)
                            }
                            LineSearch::FullStep => true,
                        };
                        if ok {
                            accepted = Some(t);
                            break;
                        }
                    }
                }
                alpha *= s.backtracking;
            }
            self.report.timings.line_search += ts.elapsed();
            if let Some(d) = s.step_damping {
                let full = accepted.is_some() && alpha >= 1.0;
                let factor = if full { d.decrease } else { d.increase };
                self.damping = (self.damping * factor).clamp(d.min, d.max);
            }
            let Some(new_point) = accepted else {
                self.report.status = SqpStatus::LineSearchFailed;
                self.report.step_length = 0.0;
                if let Some((a, mut f)) = nonfinite {
                    // Name the term where that trial failed, at its point.
                    self.set_candidate(a);
                    self.name_failure(&mut f, true);
                    self.report.failure = Some(f);
                }
                break;
            };
            if s.print_iterations {
                eprintln!("iter {} merit {m0:.6e} D {objective_slope:.3e} alpha {alpha} step {step_norm:.3e} kkt {:.3e} defect {:.3e} mu {mu:.3e} obj {:.6e} proj {} reg {}", self.report.iterations, self.report.kkt_residual, point.defect_inf, new_point.objective, self.report.projected_eigenvalues, self.riccati.regularizations());
            }
            std::mem::swap(&mut self.xs, &mut self.cand_xs);
            std::mem::swap(&mut self.us, &mut self.cand_us);
            values_current = true;
            self.report.iterations += 1;
            self.report.step_length = alpha;
            self.report.step_norm = alpha * step_norm;
            let old = current.replace(new_point).expect("set above");
            let rel_change =
                (new_point.objective - old.objective).abs() / old.objective.abs().max(1.0);
            if !damped
                && new_point.feasible(s.tol_defect)
                && (alpha * step_norm <= s.tol_step || rel_change <= s.tol_cost)
            {
                self.report.status = SqpStatus::Converged;
                self.report.converged_by = Some(if alpha * step_norm <= s.tol_step {
                    ConvergenceTest::Step
                } else {
                    ConvergenceTest::Cost
                });
                break;
            }
        }
        if !lq_solved && self.report.status == SqpStatus::Converged {
            // Converged at the first KKT test: the gains are still those of an earlier solve
            // (or zero). One backward pass on this solve's LQ data (the linearisation at the
            // solution) gives the plan its feedback; with hard constraints it is the Riccati
            // gain without their curvature. A pass that fails leaves the old gains.
            let _ = self.riccati.backward(&self.lq, &self.lq_terminal);
        }
        // Whether the returned iterate itself cannot be evaluated (a failure at its first
        // linearisation): its sums would leave the failing node out.
        let mut unevaluable = false;
        if !values_current {
            let p = self.evaluate_current();
            current = Some(p.0);
            unevaluable = p.1.is_some();
            if self.report.failure.is_none() {
                self.report.failure = p.1;
            }
        }
        if let Some(p) = current {
            self.set_report_values(p, unevaluable);
        }
        self.collect_constraint_reports();
        self.collect_term_times();
        self.report.timings.total = start.elapsed();
        Ok(&self.report)
    }

    /// The preparation phase of a real-time iteration in two phases (Diehl's scheme, as in
    /// acados' SQP-RTI): everything that does not need the measured state, done before it
    /// arrives. Linearises every stage at the current iterate (node 0 at its predicted state
    /// `x_0`), with the references and parameters as they are now, and factors the LQ
    /// subproblem (the backward Riccati pass). [`SqpSolver::feedback`] then takes the step from
    /// the measured state at the cost of one forward pass.
    ///
    /// The report says how the preparation went: `MaxIterations` when it is ready, or
    /// `NumericalFailure` with the failure (the feedback then keeps the iterate). Its objective,
    /// penalty, defect, KKT residual and constraint reports are those of the prepared iterate.
    ///
    /// # Errors
    /// As [`SqpSolver::solve`] (without `x0`), and [`SqpError::Unsupported`] for a problem with
    /// hard constraints: their QP's active set depends on the measured state, so it cannot be
    /// factored ahead of it (use [`SqpSolver::solve`]).
    pub fn prepare(&mut self, t0: f64) -> Result<&SqpReport, SqpError> {
        let start = Instant::now();
        self.prepared = Preparation::None;
        check_finite("t0", &[t0])?;
        self.check_preparable()?;
        self.prepared = Preparation::Failed;
        self.t0 = t0;
        self.fill_references();
        let s = self.settings;
        let n = self.horizon_nodes();
        self.reset_report();
        self.refresh_row_scales();
        // The first iteration of a solve: Gauss-Newton when a warm-up is asked for.
        let mode = if s.hessian.uses_curvature() && s.gauss_newton_warmup > 0 {
            HessianMode::GaussNewton
        } else {
            s.hessian
        };
        let tl = Instant::now();
        let (point, failure, kkt) = self.linearize_all(mode, s.parallel(n));
        let curved = mode.uses_curvature();
        let convexify = s.convexify.resolved(mode);
        let mut projected = 0;
        if failure.is_none() && curved && convexify == Convexify::Always {
            projected = self.project_all(s.min_hessian_eigenvalue, s.parallel(n));
        }
        self.report.timings.linearization += tl.elapsed();
        let current = if let Some(mut f) = failure {
            self.name_failure(&mut f, false);
            self.report.status = SqpStatus::NumericalFailure;
            self.report.failure = Some(f);
            let (p, unevaluable) = self.evaluate_current();
            (p, unevaluable.is_some())
        } else {
            self.report.kkt_residual = kkt;
            self.add_step_damping();
            let tq = Instant::now();
            let retry = curved && convexify == Convexify::WhenIndefinite;
            let ok = self.factor_lq(retry, s.parallel(n), &mut projected);
            self.report.projected_eigenvalues = projected;
            self.report.regularizations += self.riccati.regularizations();
            self.report.timings.lq_solve += tq.elapsed();
            match ok {
                Ok(()) => self.prepared = Preparation::Ready,
                Err(e) => {
                    self.report.status = SqpStatus::NumericalFailure;
                    self.report.failure = Some(Failure::at(e.stage(), "riccati"));
                }
            }
            (point, false)
        };
        self.set_report_values(current.0, current.1);
        self.collect_constraint_reports();
        self.collect_term_times();
        self.report.timings.total = start.elapsed();
        Ok(&self.report)
    }

    /// The feedback phase of a real-time iteration in two phases: the step of the LQ subproblem
    /// that [`SqpSolver::prepare`] factored, from the measured state `x0` (one forward Riccati
    /// pass with `dx_0 = x0 - x_0`), taken in full. There is no line search: like any
    /// real-time iteration without globalisation, it relies on the iterate staying close to
    /// the solution from tick to tick, and the next preparation evaluates the new iterate. The
    /// new iterate starts at `x0` exactly.
    ///
    /// The report is the preparation's, with the step added: `iterations` 1, `step_length` 1,
    /// `step_norm`, the forward pass in `timings.lq_solve`, `timings.feedback` for this phase
    /// alone and `timings.total` for both. Its objective, penalty, defect, KKT residual and
    /// constraint reports stay those of the prepared iterate, before the step: the new
    /// iterate is not evaluated (the next preparation does that). `NumericalFailure` (a failed
    /// preparation, or a step that is not finite) leaves the iterate as it was. A finite step
    /// into a region where the problem's functions give NaN is not detected here; the next
    /// preparation reports it.
    ///
    /// # Errors
    /// [`SqpError::NotPrepared`] without a preparation since the last feedback or solve, or
    /// after anything that changed the problem, the settings or the iterate
    /// ([`SqpSolver::problem_mut`], [`SqpSolver::settings_mut`], the guess setters); a wrong
    /// length or non-finite entries in `x0` (the preparation stays).
    pub fn feedback(&mut self, x0: &[f64]) -> Result<&SqpReport, SqpError> {
        let start = Instant::now();
        self.check_state("x0", x0)?;
        match self.prepared {
            Preparation::None => return Err(SqpError::NotPrepared),
            Preparation::Failed => {
                self.prepared = Preparation::None;
                self.report.timings.feedback = start.elapsed();
                self.report.timings.total += self.report.timings.feedback;
                return Ok(&self.report);
            }
            Preparation::Ready => self.prepared = Preparation::None,
        }
        for ((d, &x), &xp) in self.dxs[0].iter_mut().zip(x0).zip(self.xs[0].iter()) {
            *d = x - xp;
        }
        let tq = Instant::now();
        self.riccati
            .forward(&self.lq, &mut self.dxs, &mut self.dus, &mut self.costates)
            .expect("the solver's own buffers fit its workspace");
        self.report.timings.lq_solve += tq.elapsed();
        let step_norm = inf_norm(&self.dxs).max(inf_norm(&self.dus));
        if step_norm.is_finite() {
            for (x, dx) in self.xs.iter_mut().zip(&self.dxs) {
                axpy_matrix(x, 1.0, dx);
            }
            for (u, du) in self.us.iter_mut().zip(&self.dus) {
                axpy_matrix(u, 1.0, du);
            }
            self.xs[0].as_mut_slice().copy_from_slice(x0);
            if let Some(d) = self.settings.step_damping {
                // A full step, as the line search's acceptance of one.
                self.damping = (self.damping * d.decrease).clamp(d.min, d.max);
            }
            self.report.iterations = 1;
            self.report.step_length = 1.0;
            self.report.step_norm = step_norm;
        } else {
            self.report.status = SqpStatus::NumericalFailure;
            self.report.failure = Some(Failure::at(0, "riccati"));
        }
        self.report.timings.feedback = start.elapsed();
        self.report.timings.total += self.report.timings.feedback;
        Ok(&self.report)
    }

    /// Adds the step damping's `lambda I` ([`SqpSettings::step_damping`]) to the state and
    /// input blocks of the LQ subproblem; whether it did.
    fn add_step_damping(&mut self) -> bool {
        match self.settings.step_damping {
            Some(d) => {
                self.damping = self.damping.clamp(d.min, d.max);
                let lambda = self.damping;
                for st in self.lq.iter_mut() {
                    add_to_diagonal(&mut st.Q, lambda);
                    add_to_diagonal(&mut st.R, lambda);
                }
                add_to_diagonal(&mut self.lq_terminal.Q, lambda);
                true
            }
            None => false,
        }
    }

    /// The report's objective, penalty, defect and hard violation from `p` (`f64::MAX` for a
    /// value that is not finite, or for all of them when the iterate cannot be evaluated).
    fn set_report_values(&mut self, p: MeritPoint, unevaluable: bool) {
        let finite_or_max = |v: f64| {
            if v.is_finite() && !unevaluable {
                v
            } else {
                f64::MAX
            }
        };
        self.report.objective = finite_or_max(p.objective);
        self.report.penalty = finite_or_max(p.penalty);
        self.report.defect = finite_or_max(p.defect_inf);
        self.report.hard_violation = finite_or_max(p.hard_inf);
    }

    /// `x` has the problem's state size and finite entries.
    fn check_state(&self, what: &'static str, x: &[f64]) -> Result<(), SqpError> {
        if x.len() != self.structure.nx {
            return Err(SqpError::DimensionMismatch {
                what,
                expected: self.structure.nx,
                found: x.len(),
            });
        }
        check_finite(what, x)
    }

    /// The checks of [`SqpSolver::prepare`] before it touches the iterate: those of a solve,
    /// and no hard constraints.
    pub(crate) fn check_preparable(&self) -> Result<(), SqpError> {
        self.check_ready()?;
        if self.hard.is_some() {
            return Err(SqpError::Unsupported(
                "the two-phase real-time iteration (prepare, feedback) of a problem with hard \
                 constraints: their QP depends on the measured state; use solve",
            ));
        }
        Ok(())
    }

    /// The checks of every solve before it touches the iterate: the structure, the parameters
    /// and the settings.
    fn check_ready(&self) -> Result<(), SqpError> {
        if !self.structure.matches(&self.problem) {
            return Err(SqpError::StructureChanged("the problem's terms"));
        }
        if self.problem.parameters.len() != self.structure.n_params {
            return Err(SqpError::StructureChanged(
                "the number of problem parameters",
            ));
        }
        if (
            self.settings.horizon_nodes,
            self.settings.dt,
            self.settings.threads,
        ) != self.structural
        {
            return Err(SqpError::StructureChanged(
                "a structural setting (horizon_nodes, dt, threads)",
            ));
        }
        self.settings.validate()?;
        if let Some(i) = self.problem.parameters.iter().position(|p| !p.is_finite()) {
            return Err(SqpError::NonFinite {
                what: "problem parameters",
                index: i,
            });
        }
        // Terms swapped through the public containers keep their count and `nh` but may not
        // fit the dynamics (a cost of another `nx`, a reference of another size): checked
        // here, allocation-free, instead of indexing out of bounds in the linearisation.
        self.problem.validate()?;
        Ok(())
    }

    /// Clears the report's per-solve fields.
    fn reset_report(&mut self) {
        let s = &self.settings;
        let report = &mut self.report;
        report.status = SqpStatus::MaxIterations;
        report.iterations = 0;
        report.failure = None;
        report.converged_by = None;
        report.nonfinite_trials = 0;
        report.trial_points = 0;
        report.regularizations = 0;
        report.projected_eigenvalues = 0;
        report.qp_iterations = 0;
        report.step_norm = 0.0;
        report.step_length = 0.0;
        report.kkt_residual = f64::INFINITY;
        report.timings = Default::default();
        if s.profile_terms {
            for node in self
                .nodes
                .iter_mut()
                .chain(std::iter::once(&mut self.terminal))
            {
                node.times.fill(TermClock::default());
            }
        }
    }

    /// Evaluates every node's soft-constraint row scales
    /// ([`ocp_core::Constraint::frozen_row_scales`]) at the current iterate and freezes them:
    /// one solve minimises one objective, so its filter and its line search compare values of
    /// the same function, and a report made without a linearisation (no iteration, or a node
    /// whose dynamics failed first) uses this solve's scales too. (Scales refreshed at every
    /// linearisation moved the objective under the filter's stored points, which then blocked
    /// every step: docs/safety.md.)
    fn refresh_row_scales(&mut self) {
        let n = self.nodes.len();
        let dt = self.settings.dt;
        let problem = &self.problem;
        // Whether a term scales its rows does not depend on the point: asked at node 0, the
        // other nodes only for the terms that do (most have no scales).
        for (j, term) in problem.stage_constraints.iter().enumerate() {
            let soft = term.term();
            for k in 0..n {
                if k > 0 && !self.nodes[0].buffers.soft[j].scaled() {
                    self.nodes[k].buffers.soft[j].freeze_unscaled();
                    continue;
                }
                let node = &mut self.nodes[k];
                let ctx = ocp_core::StageContext {
                    t: self.t0 + k as f64 * dt,
                    k,
                    dt,
                    params: &problem.parameters,
                    x_ref: node.reference.x_ref.as_slice(),
                    u_ref: node.reference.u_ref.as_slice(),
                    node_flow: None,
                };
                let (x, u) = (self.xs[k].as_slice(), self.us[k].as_slice());
                soft.refresh_row_scales(&ctx, x, u, &mut node.buffers.soft[j]);
            }
        }
        let node = &mut self.terminal;
        let ctx = ocp_core::StageContext {
            t: self.t0 + n as f64 * dt,
            k: n,
            dt,
            params: &problem.parameters,
            x_ref: node.reference.x_ref.as_slice(),
            u_ref: &[],
            node_flow: None,
        };
        let x = self.xs[n].as_slice();
        for (term, buf) in problem
            .terminal_constraints
            .iter()
            .zip(node.buffers.soft.iter_mut())
        {
            term.term().refresh_row_scales(&ctx, x, &[], buf);
        }
    }

    fn fill_references(&mut self) {
        let dt = self.settings.dt;
        for (k, node) in self.nodes.iter_mut().enumerate() {
            let t = self.t0 + k as f64 * dt;
            let r = &mut node.reference;
            self.problem
                .reference
                .interpolate(t, r.x_ref.as_mut_slice(), r.u_ref.as_mut_slice());
        }
        let n = self.nodes.len();
        let r = &mut self.terminal.reference;
        self.problem.reference.interpolate(
            self.t0 + n as f64 * dt,
            r.x_ref.as_mut_slice(),
            &mut [],
        );
    }

    /// Linearises all nodes; returns the merit point, the first failure and the KKT residual.
    fn linearize_all(
        &mut self,
        mode: HessianMode,
        parallel: bool,
    ) -> (MeritPoint, Option<Failure>, f64) {
        let n = self.nodes.len();
        let Self {
            problem,
            settings,
            xs,
            us,
            lq,
            lq_terminal,
            nodes,
            terminal,
            pool,
            adjoint,
            t0,
            ..
        } = self;
        let dt = settings.dt;
        let profile = settings.profile_terms;
        let pool = if parallel { pool.as_ref() } else { None };
        let problem = &*problem;
        let (xs_r, us_r) = (&*xs, &*us);
        let t0 = *t0;
        let input = |k: usize| NodeInput::at(problem, xs_r, us_r, t0, dt, k);
        run_blocks(pool, nodes, lq, |k0, nodes, lq| {
            if profile {
                linearize_stages_by_term::<true>(input, k0, mode, nodes, lq)
            } else {
                linearize_stages_by_term::<false>(input, k0, mode, nodes, lq)
            }
        });
        let input = NodeInput::at(problem, xs, us, t0, dt, n);
        terminal.values = if profile {
            linearize_terminal::<true>(&input, mode, terminal, lq_terminal)
        } else {
            linearize_terminal::<false>(&input, mode, terminal, lq_terminal)
        };
        let (point, failure) = sum_values(nodes, &terminal.values);
        if failure.is_some() {
            return (point, failure, f64::INFINITY);
        }
        // Adjoint multipliers at this point: lambda_N = q_N, lambda_k = q_k + A_k' lambda_{k+1};
        // the KKT residual is max_k |r_k + B_k' lambda_{k+1}|_inf.
        copy(&mut adjoint[n], &lq_terminal.q);
        let mut kkt: f64 = 0.0;
        for k in (0..n).rev() {
            let (head, tail) = adjoint.split_at_mut(k + 1);
            let next = &tail[0];
            let a = &mut head[k];
            copy(a, &lq[k].q);
            gemv(a.as_mut_slice(), 1.0, &lq[k].A, Op::T, next.as_slice(), 1.0);
            // residual r + B' lambda, computed into costates' storage-free loop
            let b = &lq[k].B;
            for j in 0..b.ncols() {
                let mut g = lq[k].r[j];
                for i in 0..b.nrows() {
                    g += b[(i, j)] * next[i];
                }
                kkt = kkt.max(g.abs());
            }
        }
        if mode == HessianMode::Exact {
            let adj = &*adjoint;
            run_stages(pool, nodes, lq, |k, node, lq| {
                let input = NodeInput::at(problem, xs_r, us_r, t0, dt, k);
                if profile {
                    add_dynamics_curvature::<true>(&input, &adj[k + 1], node, lq);
                } else {
                    add_dynamics_curvature::<false>(&input, &adj[k + 1], node, lq);
                }
            });
        }
        (point, None, kkt)
    }

    /// The backward Riccati pass on the LQ subproblem. With `retry_projected`, a pass that
    /// fails or needs regularisation (not convex on the linearised dynamics) is redone after
    /// projecting every block; `projected` then holds how many eigenvalues were raised.
    fn factor_lq(
        &mut self,
        retry_projected: bool,
        parallel: bool,
        projected: &mut usize,
    ) -> Result<(), RiccatiError> {
        let ok = self.riccati.backward(&self.lq, &self.lq_terminal);
        // Projection makes an indefinite subproblem convex; it cannot mend a NaN.
        let indefinite = matches!(ok, Err(RiccatiError::NotPositiveDefinite { .. }))
            || (ok.is_ok() && self.riccati.regularizations() > 0);
        if retry_projected && indefinite {
            *projected = self.project_all(self.settings.min_hessian_eigenvalue, parallel);
            return self.riccati.backward(&self.lq, &self.lq_terminal);
        }
        ok
    }

    /// Projects every stage block and the terminal Hessian onto the positive-definite cone;
    /// returns how many eigenvalues were raised.
    fn project_all(&mut self, min_eig: f64, parallel: bool) -> usize {
        let pool = if parallel { self.pool.as_ref() } else { None };
        run_stages(pool, &mut self.nodes, &mut self.lq, |_, node, lq| {
            node.values.projected = project_stage(min_eig, node, lq);
        });
        self.nodes.iter().map(|n| n.values.projected).sum::<usize>()
            + project_terminal(min_eig, &mut self.terminal, &mut self.lq_terminal)
    }

    /// Names the term behind `f`, a failure of a node's evaluation (dynamics, costs, soft
    /// constraints: [`sum_values`]), by evaluating that node's terms one by one at the current
    /// iterate, or at the candidate when `candidate`: the slow path, after a failure only. `f`
    /// is left as it is when every term is finite there.
    fn name_failure(&mut self, f: &mut Failure, candidate: bool) {
        let n = self.nodes.len();
        let k = f.node;
        let Self {
            problem,
            settings,
            xs,
            us,
            cand_xs,
            cand_us,
            nodes,
            terminal,
            t0,
            ..
        } = self;
        let (xs, us) = if candidate {
            (&*cand_xs, &*cand_us)
        } else {
            (&*xs, &*us)
        };
        let at_end = k == n;
        let input = NodeInput::at(problem, xs, us, *t0, settings.dt, k);
        let node = if at_end { terminal } else { &mut nodes[k] };
        if let Some(c) = find_culprit(&input, at_end, node) {
            f.what = c.what;
            f.term = Some(c.name);
            f.derivative = c.derivative;
        }
    }

    /// Writes `x + alpha dx`, `u + alpha du` into the candidate trajectories.
    fn set_candidate(&mut self, alpha: f64) {
        for k in 0..self.xs.len() {
            copy(&mut self.cand_xs[k], &self.xs[k]);
            axpy_matrix(&mut self.cand_xs[k], alpha, &self.dxs[k]);
        }
        for k in 0..self.us.len() {
            copy(&mut self.cand_us[k], &self.us[k]);
            axpy_matrix(&mut self.cand_us[k], alpha, &self.dus[k]);
        }
    }

    /// Evaluates the candidate `x + alpha dx`, `u + alpha du`: its merit point, or where a
    /// value there is not finite.
    fn evaluate_candidate(&mut self, alpha: f64) -> Result<MeritPoint, Failure> {
        self.set_candidate(alpha);
        match self.evaluate_trajectory(true) {
            (p, None) => Ok(p),
            (_, Some(f)) => Err(f),
        }
    }

    fn evaluate_current(&mut self) -> (MeritPoint, Option<Failure>) {
        self.evaluate_trajectory(false)
    }

    /// Values (cost, penalties, defects) of the current or the candidate trajectory, split over
    /// the worker threads as the linearisation is (`SqpSettings::parallel`).
    fn evaluate_trajectory(&mut self, candidate: bool) -> (MeritPoint, Option<Failure>) {
        let n = self.nodes.len();
        let Self {
            problem,
            settings,
            xs,
            us,
            cand_xs,
            cand_us,
            lq,
            nodes,
            terminal,
            pool,
            t0,
            ..
        } = self;
        let pool = if settings.parallel(n) {
            pool.as_ref()
        } else {
            None
        };
        let (xs, us) = if candidate {
            (&*cand_xs, &*cand_us)
        } else {
            (&*xs, &*us)
        };
        let dt = settings.dt;
        let profile = settings.profile_terms;
        let problem = &*problem;
        let t0 = *t0;
        let input = |k: usize| NodeInput::at(problem, xs, us, t0, dt, k);
        run_blocks(pool, nodes, lq, |k0, nodes, _| {
            if profile {
                evaluate_stages_by_term::<true>(input, k0, nodes)
            } else {
                evaluate_stages_by_term::<false>(input, k0, nodes)
            }
        });
        let input = NodeInput::at(problem, xs, us, t0, dt, n);
        terminal.values = if profile {
            evaluate_terminal::<true>(&input, terminal)
        } else {
            evaluate_terminal::<false>(&input, terminal)
        };
        let (mut p, failure) = sum_values(nodes, &terminal.values);
        if failure.is_some() {
            return (p, failure);
        }
        if let Some(hard) = self.hard.as_mut() {
            match hard.evaluate(problem, nodes, terminal, xs, us, t0, dt, false) {
                Ok(v) => {
                    p.hard_l1 = v.l1;
                    p.hard_inf = v.inf;
                }
                Err(f) => return (p, Some(f)),
            }
        }
        (p, None)
    }

    /// Sums the nodes' term clocks into [`SqpReport::term_times`] (cleared when not profiling).
    /// The list is made at the first profiled solve; later ones only overwrite its durations.
    fn collect_term_times(&mut self) {
        let times = &mut self.report.term_times;
        if !self.settings.profile_terms {
            times.clear();
            return;
        }
        let p = &self.problem;
        let (nc, ns) = (p.stage_costs.len(), p.stage_constraints.len());
        let (tc, ts) = (p.terminal_costs.len(), p.terminal_constraints.len());
        if times.len() != 1 + nc + ns + tc + ts {
            times.clear();
            let entry = |name: &str, kind| TermTime {
                name: name.to_string(),
                kind,
                derivatives: Default::default(),
                values: Default::default(),
            };
            times.push(entry("dynamics", TermKind::Dynamics));
            times.extend(
                p.stage_costs
                    .iter()
                    .map(|t| entry(t.name(), TermKind::StageCost)),
            );
            times.extend(
                p.stage_constraints
                    .iter()
                    .map(|t| entry(t.name(), TermKind::StageConstraint)),
            );
            times.extend(
                p.terminal_costs
                    .iter()
                    .map(|t| entry(t.name(), TermKind::TerminalCost)),
            );
            times.extend(
                p.terminal_constraints
                    .iter()
                    .map(|t| entry(t.name(), TermKind::TerminalConstraint)),
            );
        }
        for t in times.iter_mut() {
            t.derivatives = Default::default();
            t.values = Default::default();
        }
        // Stage nodes: [dynamics, costs, constraints]; the terminal node: [costs, constraints].
        for node in &self.nodes {
            for (t, c) in times[..1 + nc + ns].iter_mut().zip(&node.times) {
                t.derivatives += c.derivatives;
                t.values += c.values;
            }
        }
        for (t, c) in times[1 + nc + ns..].iter_mut().zip(&self.terminal.times) {
            t.derivatives += c.derivatives;
            t.values += c.values;
        }
    }

    fn collect_constraint_reports(&mut self) {
        let fill = |reports: &mut [ConstraintReport],
                    set: &ocp_core::TermSet<ocp_core::SoftConstraint>,
                    nodes: &mut dyn Iterator<Item = (usize, &NodeEval)>| {
            for (r, t) in reports.iter_mut().zip(set.iter()) {
                r.active = t.active() && t.weight() > 0.0;
                r.min_value = f64::INFINITY;
            }
            for (k, node) in nodes {
                for (j, r) in reports.iter_mut().enumerate() {
                    let h = node.buffers.h[j].as_slice();
                    // A branch-free pass first: most nodes neither hold a NaN nor beat the
                    // minimum so far, and then the scan below would change nothing.
                    let (least, nan) = h.iter().fold((f64::INFINITY, false), |(m, nan), &v| {
                        (if v < m { v } else { m }, nan | v.is_nan())
                    });
                    if !nan && least >= r.min_value {
                        continue;
                    }
                    for (i, &h) in h.iter().enumerate() {
                        if h < r.min_value || (h.is_nan() && !r.min_value.is_nan()) {
                            r.min_value = h;
                            r.node = k;
                            r.index = i;
                        }
                    }
                }
            }
        };
        let n = self.nodes.len();
        // (A NaN value wins the minimum, so that its node is the one reported, and is then
        // written as f64::MIN: the report holds no NaN.)
        fill(
            &mut self.report.constraints,
            &self.problem.stage_constraints,
            &mut self.nodes.iter().enumerate(),
        );
        fill(
            &mut self.report.terminal_constraints,
            &self.problem.terminal_constraints,
            &mut std::iter::once((n, &self.terminal)),
        );
        if let Some(hard) = &self.hard {
            let fill_hard = |reports: &mut [ConstraintReport],
                             set: &ocp_core::TermSet<dyn ocp_core::Constraint>,
                             nodes: std::ops::Range<usize>| {
                for (j, (r, t)) in reports.iter_mut().zip(set.iter()).enumerate() {
                    r.active = t.active();
                    r.min_value = f64::INFINITY;
                    for k in nodes.clone() {
                        for (i, &h) in hard.h[k][j].iter().enumerate() {
                            if h < r.min_value || (h.is_nan() && !r.min_value.is_nan()) {
                                r.min_value = h;
                                r.node = k;
                                r.index = i;
                            }
                        }
                    }
                }
            };
            fill_hard(
                &mut self.report.hard_constraints,
                &self.problem.hard_constraints,
                0..n,
            );
            fill_hard(
                &mut self.report.terminal_hard_constraints,
                &self.problem.terminal_hard_constraints,
                n..n + 1,
            );
        }
        let r = &mut self.report;
        for c in r
            .constraints
            .iter_mut()
            .chain(r.terminal_constraints.iter_mut())
            .chain(r.hard_constraints.iter_mut())
            .chain(r.terminal_hard_constraints.iter_mut())
        {
            if c.min_value.is_nan() {
                c.min_value = f64::MIN;
            }
        }
    }
}

impl SqpSettings {
    fn parallel(&self, nodes: usize) -> bool {
        self.threads > 1 && nodes >= self.parallel_min_nodes
    }
}

/// `m += lambda I` (square `m`).
fn add_to_diagonal(m: &mut DMatrix<f64>, lambda: f64) {
    let n = m.nrows().min(m.ncols());
    for i in 0..n {
        m[(i, i)] += lambda;
    }
}
