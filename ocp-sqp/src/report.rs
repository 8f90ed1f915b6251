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
}

/// Where a numerical failure was detected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Failure {
    /// Node index (`N` for the terminal node).
    pub node: usize,
    /// What failed ("dynamics", "cost", "soft constraint", "riccati", "hard constraint",
    /// "hard constraints infeasible (QP)", "interior point", ...).
    pub what: &'static str,
    /// For an infeasible hard-constraint QP: the hard constraint whose row carries the
    /// largest multiplier of the infeasibility certificate.
    pub constraint: Option<ConstraintRef>,
}

impl Failure {
    /// A failure at `node` of `what`, with no constraint named.
    pub fn at(node: usize, what: &'static str) -> Self {
        Self {
            node,
            what,
            constraint: None,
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
    /// The whole solve.
    pub total: Duration,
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
    /// not a number (the solve then reports the failure), `+inf` for a switched-off hard term.
    pub min_value: f64,
    /// Node where it occurred.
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
    /// Objective `Phi` at the returned iterate (costs and penalties). This and the other
    /// figures of the report are never NaN: a value that is not finite (a failure at the
    /// first linearisation, or no solve yet) reads `f64::MAX`.
    pub objective: f64,
    /// Penalty share of the objective.
    pub penalty: f64,
    /// Largest dynamics defect `|F(x_k, u_k) - x_{k+1}|_inf`.
    pub defect: f64,
    /// First-order optimality residual at the last linearisation.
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
    /// Where a numerical failure happened, if one did.
    pub failure: Option<Failure>,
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
            timings: SqpTimings::default(),
            constraints: make(stage_names),
            terminal_constraints: make(terminal_names),
            hard_constraints: make(hard_names),
            terminal_hard_constraints: make(terminal_hard_names),
            hard_violation: 0.0,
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
}
