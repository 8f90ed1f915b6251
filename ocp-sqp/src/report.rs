//! What a solve reports: status, iterations, objective, feasibility, timings, and the worst
//! value of every soft constraint.

use std::time::Duration;

/// How a solve ended. Not converging is an outcome, not an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SqpStatus {
    /// A convergence test passed (see [`crate::SqpSettings`]).
    Converged,
    /// The iteration limit was reached; the iterate is the last accepted one.
    MaxIterations,
    /// No step length down to the minimum decreased the merit function; the iterate is the
    /// last accepted one.
    LineSearchFailed,
    /// A non-finite value appeared (user function, factorisation); the iterate is the last
    /// finite one. See [`SqpReport::failure`].
    NumericalFailure,
    /// The QP subproblem of the hard constraints has no feasible point (constraints that
    /// contradict each other or the linearised dynamics); the iterate is the last accepted
    /// one. [`SqpReport::failure`] names the stage and the constraint.
    Infeasible,
}

/// Which of the convergence tests of [`crate::SqpSettings`] ended a converged solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConvergenceTest {
    /// The first-order optimality residual fell below `tol_kkt`.
    Kkt,
    /// The step's infinity norm fell below `tol_step`.
    Step,
    /// The objective's relative change fell below `tol_cost`.
    Cost,
}

/// Where a numerical failure (or an infeasible hard-constraint QP) was detected.
///
/// Its `Display` reads as one sentence, e.g. `node 20: soft constraint 'obstacle': a
/// derivative is not finite`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Failure {
    /// Node index (`N` for the terminal node).
    pub node: usize,
    /// What failed ("dynamics", "cost", "soft constraint", "riccati", "hard constraint",
    /// "hard constraints infeasible (QP)", "interior point", ...).
    pub what: &'static str,
    /// For an infeasible hard-constraint QP: the hard constraint whose row carries the
    /// largest multiplier of the infeasibility certificate.
    pub constraint: Option<ConstraintRef>,
    /// Name of the term at fault, where the solver could tell: the first cost, soft or hard
    /// constraint of the node whose value or derivative is not finite ("dynamics" for the
    /// dynamics), or the hard constraint of an infeasible QP.
    pub term: Option<String>,
    /// Whether the term's value was finite and one of its derivatives was not (a `sqrt` or
    /// `atan2` at the origin, for instance).
    pub derivative: bool,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "node {}: {}", self.node, self.what)?;
        if let Some(term) = &self.term {
            write!(f, " '{term}'")?;
        }
        if self.derivative {
            write!(f, ": a derivative is not finite")?;
        } else if self.term.is_some() && self.constraint.is_none() {
            write!(f, ": its value is not finite")?;
        }
        Ok(())
    }
}

impl Failure {
    /// A failure at `node` of `what`, with no constraint named.
    pub fn at(node: usize, what: &'static str) -> Self {
        Self {
            node,
            what,
            constraint: None,
            term: None,
            derivative: false,
        }
    }
}

/// A row of a named hard constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConstraintRef {
    /// Whether the term is a terminal one (`OcpProblem::terminal_hard_constraints`) rather
    /// than a stage one (`OcpProblem::hard_constraints`).
    pub terminal: bool,
    /// The term's index in its set (and in `SqpReport::hard_constraints` or
    /// `terminal_hard_constraints`, which carry its name).
    pub term: usize,
    /// The row of the term (`h[row] >= 0`).
    pub row: usize,
}

/// Time spent per phase, summed over the iterations of one solve.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SqpTimings {
    /// Evaluating and differentiating every stage (and the Hessian projection when it is done
    /// up front: `Convexify::Always`, or hard constraints).
    pub linearization: Duration,
    /// Riccati recursion and forward pass of the LQ subproblem (with an on-demand projection
    /// and the recursion run again after it, `Convexify::WhenIndefinite`).
    pub lq_solve: Duration,
    /// Merit evaluations of the line search.
    pub line_search: Duration,
    /// The feedback phase of a two-phase real-time iteration ([`crate::SqpSolver::feedback`]):
    /// the time from the measured state to the new iterate. Zero after a
    /// [`crate::SqpSolver::solve`].
    pub feedback: Duration,
    /// The whole solve.
    pub total: Duration,
}

/// Which kind of term a [`TermTime`] is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TermKind {
    /// The dynamics (their discretised step and its sensitivities).
    Dynamics,
    /// A stage cost.
    StageCost,
    /// A soft stage constraint with its penalty.
    StageConstraint,
    /// A terminal cost.
    TerminalCost,
    /// A soft terminal constraint with its penalty.
    TerminalConstraint,
}

/// Time one term took in one solve, summed over its nodes and iterations
/// ([`crate::SqpSettings::profile_terms`]): where a problem's evaluation time goes.
#[derive(Debug, Clone, PartialEq)]
pub struct TermTime {
    /// The term's name in the problem (`"dynamics"` for the dynamics).
    pub name: String,
    /// Its kind.
    pub kind: TermKind,
    /// In the linearisations: the values with their derivatives (Jacobians, Gauss-Newton or exact
    /// Hessians, the dynamics' curvature in the exact mode).
    pub derivatives: Duration,
    /// In the line search's trial points (and the final evaluation of the returned iterate, when
    /// one is needed): the values alone.
    pub values: Duration,
}

/// The worst value of one named soft constraint over the horizon: `min_i min_k h_i(x_k, u_k)`.
///
/// Relaxed barriers allow `h < 0` at a finite cost; this makes such violations visible.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintReport {
    /// The term's name in the problem.
    pub name: String,
    /// Whether it was active during the solve.
    pub active: bool,
    /// Smallest constraint value (negative: violated). `f64::MIN` where the term's value was
    /// not a number (the solve then reports the failure, unless the term is switched off and
    /// so does not count), `+inf` for a switched-off hard term.
    pub min_value: f64,
    /// Node where it occurred: `0..N-1` for a stage term, `N` for a terminal one (so a
    /// report from [`SqpReport::worst_constraint`] tells which it is).
    pub node: usize,
    /// Component of `h` where it occurred.
    pub index: usize,
}

/// Outcome of [`crate::SqpSolver::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct SqpReport {
    /// How the solve ended.
    pub status: SqpStatus,
    /// SQP iterations performed (steps computed).
    pub iterations: usize,
    /// Objective `Phi` at the returned iterate (costs and penalties). This, `penalty`,
    /// `defect` and `hard_violation` are never NaN: a value that is not finite, or one of an
    /// iterate that cannot be evaluated (a failure at the first linearisation, or no solve
    /// yet), reads `f64::MAX`.
    pub objective: f64,
    /// Penalty share of the objective.
    pub penalty: f64,
    /// Largest dynamics defect `|F(x_k, u_k) - x_{k+1}|_inf`.
    pub defect: f64,
    /// First-order optimality residual at the last linearisation; `+inf` when no
    /// linearisation of this solve succeeded.
    pub kkt_residual: f64,
    /// Infinity norm of the last step taken (after the step length).
    pub step_norm: f64,
    /// Step length of the last line search.
    pub step_length: f64,
    /// Riccati regularisations needed (input Hessian not positive definite), in the recursion
    /// whose step was taken (an on-demand projection replaces the first one's).
    pub regularizations: usize,
    /// Eigenvalues raised by the Hessian projection in the last iteration.
    pub projected_eigenvalues: usize,
    /// Interior-point iterations spent on the QP subproblems of this solve (0 without hard
    /// constraints: the Riccati recursion solves the subproblem directly).
    pub qp_iterations: usize,
    /// Where a numerical failure happened, if one did; for [`SqpStatus::Infeasible`], the
    /// stage and constraint of the infeasibility; for [`SqpStatus::LineSearchFailed`], where
    /// the last trial point that was not finite failed, if any was (see
    /// [`SqpReport::nonfinite_trials`]).
    pub failure: Option<Failure>,
    /// Which test ended a converged solve (`None` unless [`SqpStatus::Converged`]).
    pub converged_by: Option<ConvergenceTest>,
    /// Line-search trial points rejected because a value there was not finite (NaN or an
    /// infinity from a user function), over the whole solve. Such trials only shorten the step;
    /// a count that grows tick after tick points at a model that is not defined everywhere.
    pub nonfinite_trials: usize,
    /// Line-search trial points evaluated over the whole solve (at least one an iteration
    /// that reached the line search): more than the iterations means full steps were
    /// rejected and shortened. Each costs one trajectory evaluation.
    pub trial_points: usize,
    /// Time per phase.
    pub timings: SqpTimings,
    /// Worst value of every stage soft constraint (in the problem's order).
    pub constraints: Vec<ConstraintReport>,
    /// Worst value of every terminal soft constraint.
    pub terminal_constraints: Vec<ConstraintReport>,
    /// Worst value of every hard stage constraint (its min `h` over the nodes, and where).
    pub hard_constraints: Vec<ConstraintReport>,
    /// Worst value of every hard terminal constraint.
    pub terminal_hard_constraints: Vec<ConstraintReport>,
    /// Largest hard-constraint violation `max(0, -h)` over the active hard terms (0 without
    /// any).
    pub hard_violation: f64,
    /// Each term's share of the evaluation time, in the order dynamics, stage costs, stage
    /// constraints, terminal costs, terminal constraints; empty unless
    /// [`crate::SqpSettings::profile_terms`] is set. Hard constraints are not timed per term
    /// (only in [`SqpTimings::total`]). With several threads the sums add up each thread's time,
    /// so they can exceed the wall-clock [`SqpTimings`].
    pub term_times: Vec<TermTime>,
}

impl SqpReport {
    pub(crate) fn new(
        stage_names: Vec<String>,
        terminal_names: Vec<String>,
        hard_names: Vec<String>,
        terminal_hard_names: Vec<String>,
    ) -> Self {
        let make = |names: Vec<String>| {
            names
                .into_iter()
                .map(|name| ConstraintReport {
                    name,
                    active: true,
                    min_value: f64::INFINITY,
                    node: 0,
                    index: 0,
                })
                .collect()
        };
        Self {
            status: SqpStatus::MaxIterations,
            iterations: 0,
            objective: f64::MAX,
            penalty: 0.0,
            defect: 0.0,
            kkt_residual: f64::INFINITY,
            step_norm: 0.0,
            step_length: 0.0,
            regularizations: 0,
            projected_eigenvalues: 0,
            qp_iterations: 0,
            failure: None,
            converged_by: None,
            nonfinite_trials: 0,
            trial_points: 0,
            timings: SqpTimings::default(),
            constraints: make(stage_names),
            terminal_constraints: make(terminal_names),
            hard_constraints: make(hard_names),
            terminal_hard_constraints: make(terminal_hard_names),
            hard_violation: 0.0,
            term_times: Vec::new(),
        }
    }

    /// Whether the solve converged.
    pub fn converged(&self) -> bool {
        self.status == SqpStatus::Converged
    }

    /// The worst (smallest) value over every active soft constraint, with its report.
    pub fn worst_constraint(&self) -> Option<&ConstraintReport> {
        self.constraints
            .iter()
            .chain(&self.terminal_constraints)
            .filter(|c| c.active)
            .min_by(|a, b| a.min_value.total_cmp(&b.min_value))
    }

    /// The worst (smallest) value over every active hard constraint, stage and terminal, with
    /// its report (`None` without any).
    pub fn worst_hard_constraint(&self) -> Option<&ConstraintReport> {
        self.hard_constraints
            .iter()
            .chain(&self.terminal_hard_constraints)
            .filter(|c| c.active)
            .min_by(|a, b| a.min_value.total_cmp(&b.min_value))
    }
}
