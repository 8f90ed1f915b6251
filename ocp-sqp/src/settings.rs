//! Solver settings with documented defaults.

use crate::ipm::ColdStart;
use thiserror::Error;

/// How the Hessian of each stage's Lagrangian is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HessianMode {
    /// Exact Hessians of the costs, `grad h^T P'' grad h` for penalties (eq. 53), dynamics
    /// taken as locally linear. Every LQ subproblem is convex when the costs are.
    #[default]
    GaussNewton,
    /// The Lagrangian's second derivatives: costs, penalties with their constraints'
    /// curvature, and `lambda' grad^2 F` of the discretised dynamics, in hyper-dual numbers.
    /// Where the subproblem is not convex the stage blocks are projected onto the
    /// positive-definite cone (eigenvalues raised to [`SqpSettings::min_hessian_eigenvalue`];
    /// when, see [`SqpSettings::convexify`]). Converges in far fewer iterations where the
    /// penalised constraints are far from linear.
    Exact,
    /// The exact Hessian of the objective alone: costs and penalties with their constraints'
    /// curvature `P'(h) grad^2 h`, as [`HessianMode::Exact`], but the dynamics enter through
    /// their Jacobians only (no `lambda' grad^2 F`, no second pass over the nodes waiting for
    /// the adjoint). Its stage blocks are projected at every iteration by default. Where the
    /// nonlinearity that slows Gauss-Newton down is in the penalised constraints, as in the
    /// planner's problem, it converges in about as few iterations as the exact mode at about
    /// two thirds of its cost an iteration; where the dynamics' curvature matters it is
    /// closer to Gauss-Newton (docs/performance.md, session 13).
    ExactObjective,
}

impl Convexify {
    /// The policy [`Convexify::Auto`] stands for in `mode`.
    pub fn resolved(self, mode: HessianMode) -> Self {
        match (self, mode) {
            (Convexify::Auto, HessianMode::ExactObjective) => Convexify::Always,
            (Convexify::Auto, _) => Convexify::WhenIndefinite,
            (other, _) => other,
        }
    }
}

impl HessianMode {
    /// Whether the soft constraints' second derivatives enter the Hessian (and each stage
    /// block is projected onto the positive-definite cone).
    pub fn uses_curvature(self) -> bool {
        !matches!(self, HessianMode::GaussNewton)
    }
}

/// When the exact-Hessian modes convexify the LQ subproblem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Convexify {
    /// [`Convexify::WhenIndefinite`] in [`HessianMode::Exact`], whose blocks are the
    /// Lagrangian's, and [`Convexify::Always`] in [`HessianMode::ExactObjective`], whose blocks
    /// leave the dynamics' curvature out: there a subproblem that is convex without projection
    /// can still be a poor model (unprojected, the unicycle example never converged in that
    /// mode; projected, in 77 iterations).
    #[default]
    Auto,
    /// Only when it needs it: the Riccati recursion first runs on the exact stage blocks, and
    /// only if one of its input Hessians `R + B'PB` is not positive definite (the LQ
    /// subproblem is not convex on the linearised dynamics: it failed or needed a
    /// regularised retry) is every stage block projected and the recursion run again. Near a
    /// solution whose reduced Hessian is positive definite the steps are Newton's, so the
    /// convergence is quadratic; per-block projection alone converges linearly there (B1:
    /// docs/performance.md, session 13). With hard constraints the blocks are always
    /// projected (the interior-point solver needs a convex QP).
    WhenIndefinite,
    /// Every stage block is projected onto the positive-definite cone at every iteration.
    Always,
}

/// How a step length is accepted (see [`crate::linesearch`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineSearch {
    /// Filter on objective and defect with memory over the solve (up to 4096 entries).
    #[default]
    Filter,
    /// Armijo backtracking on the exact-penalty merit `Phi + mu |defects|_1`.
    Merit,
    /// The full step, halved only while it gives non-finite values: the classic real-time
    /// iteration, for warm-started MPC ticks where the previous plan is already near optimal.
    FullStep,
}

/// Adaptive Levenberg-Marquardt damping of the SQP step: `lambda I` is added to every node's
/// state and input Hessian blocks in the LQ subproblem (the KKT residual, the convergence
/// tests' values and the line search's merit are unchanged, so the solution is the same).
/// After each line search `lambda` is multiplied by `decrease` when the full step was taken
/// and by `increase` otherwise, within `[min, max]`. It persists across solves, so an MPC loop
/// keeps the damping its model needs from tick to tick. With damping on, only the KKT test
/// ends a solve: the step-size and cost-change tests are skipped, because a damped step can
/// be short because of the damping alone.
///
/// Measured on the planner's Fig. 5 loop (docs/performance.md, session 17): a fixed damping
/// made the real-time iteration's full step acceptable in nearly every tick but delayed the
/// goal by 2-3 s; this adaptive form took the full step in 68-83 % of the ticks instead of
/// 51 %, and still reached the goal 0.6-1.2 s later. Off by default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepDamping {
    /// Smallest damping (also the starting value). Must be positive.
    pub min: f64,
    /// Largest damping, at least `min`.
    pub max: f64,
    /// Factor after a shortened step, greater than 1.
    pub increase: f64,
    /// Factor after a full step, in (0, 1).
    pub decrease: f64,
}

impl Default for StepDamping {
    fn default() -> Self {
        Self {
            min: 1e-6,
            max: 1e3,
            increase: 4.0,
            decrease: 0.5,
        }
    }
}

/// The longest horizon [`SqpSettings::validate`] accepts: a million nodes, gigabytes of
/// workspace for a dozen states (a larger one would overflow or abort in allocation instead of
/// failing with a message).
pub const MAX_HORIZON_NODES: usize = 1_000_000;

/// Settings of [`crate::SqpSolver`].
///
/// `horizon_nodes`, `dt` and `threads` are structural: they size the workspace and are fixed
/// at construction. Everything else may change between solves through
/// [`crate::SqpSolver::settings_mut`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpSettings {
    /// Number of shooting intervals `N` (structural). Default 50.
    pub horizon_nodes: usize,
    /// Interval length `dt` in seconds (structural). Default 0.1.
    pub dt: f64,
    /// Iteration limit of one `solve`. Default 50.
    pub max_iterations: usize,
    /// Converged when the infinity norm of the accepted step is below this (with the defect
    /// below `tol_defect`). Default 1e-6.
    pub tol_step: f64,
    /// Converged when the relative change of the objective is below this (with the defect
    /// below `tol_defect`). Default 1e-9.
    pub tol_cost: f64,
    /// Largest dynamics defect `|F(x_k, u_k) - x_{k+1}|_inf` counted as feasible. Default 1e-8.
    pub tol_defect: f64,
    /// Converged when the first-order optimality residual (`|grad_u L|_inf` with the adjoint
    /// multipliers) is below this, with the defect below `tol_defect`. Default 1e-6.
    pub tol_kkt: f64,
    /// Relative tolerance (primal, dual, complementarity) of the interior-point solves of the
    /// hard-constraint QPs. Default 1e-8; [`crate::Mpc`] ticks use `MpcSettings::qp_tolerance`.
    pub qp_tolerance: f64,
    /// Where the interior-point solver starts a hard-constraint QP that is not warm-started
    /// (the first QP of a solve, unless [`crate::Mpc`] keeps the last tick's duals; later QPs
    /// of a solve start from the previous one). Default
    /// `ColdStart::Centred { mu0: 0.1, slack_floor: 0.1 }`: on B1 with hard input bounds a
    /// cold QP takes 5 interior-point iterations instead of the unit start's 7, and the SQP
    /// hard-constraint tests' solves 5.6 % fewer in all (docs/ipm.md, "Cold start").
    pub qp_cold_start: ColdStart,
    /// Hessian approximation. Default [`HessianMode::GaussNewton`].
    pub hessian: HessianMode,
    /// In the exact-Hessian modes, the first this many iterations of every `solve` take the
    /// Gauss-Newton Hessian instead; then the filter and the merit weight restart from the
    /// iterate reached, and the iterations go on in `hessian`'s mode. The stopping tests apply
    /// throughout: a warm-up iteration that converges (or whose line search fails) ends the
    /// solve there. For cold solves: far from a solution the exact blocks are indefinite,
    /// their projection slows the convergence, and a Gauss-Newton iteration costs a quarter of
    /// an objective-exact one (B1 from its cold start with 8: 8 Gauss-Newton and 10
    /// objective-exact iterations against 21 objective-exact ones, 80 M instructions against
    /// 180 M; docs/performance.md, session 16). Keep it 0 for warm-started MPC ticks: with
    /// one iteration a tick, any warm-up makes every tick a Gauss-Newton one. Default 0.
    pub gauss_newton_warmup: usize,
    /// Smallest eigenvalue a stage block keeps after projection in the exact-Hessian modes.
    /// Default 1e-6.
    pub min_hessian_eigenvalue: f64,
    /// When the exact-Hessian modes project the stage blocks. Default [`Convexify::Auto`].
    pub convexify: Convexify,
    /// Step acceptance rule. Default [`LineSearch::Filter`].
    pub line_search: LineSearch,
    /// Armijo constant of the merit line search (sufficient decrease). Default 1e-4.
    pub armijo: f64,
    /// Backtracking factor of the line search, in (0, 1). Default 0.5.
    pub backtracking: f64,
    /// Smallest step length tried before the line search gives up. Default 1e-4.
    pub min_step_length: f64,
    /// Adaptive damping of the step ([`StepDamping`]). Default `None` (no damping).
    pub step_damping: Option<StepDamping>,
    /// Initial weight of the defect's 1-norm in the merit function; raised as the multipliers
    /// require within a solve. Default 1.
    pub merit_penalty: f64,
    /// Print one line per iteration to stderr (merit, slope, step length, step norm, KKT
    /// residual, defect). Default false.
    pub print_iterations: bool,
    /// Time each term (dynamics, costs, soft constraints) at every node and report the sums in
    /// [`crate::SqpReport::term_times`]: where a problem's evaluation time goes. Two clock
    /// reads per term and node; default false.
    pub profile_terms: bool,
    /// Threads for the stage-wise work of an iteration (structural): the linearisation, the
    /// line search's trajectory evaluations and the Hessian projection, each split into
    /// contiguous chunks of stages, one a thread ([`crate::workers`]). The results are the
    /// same bits with any number; an iteration allocates nothing either way. 1 to 16;
    /// default 1.
    pub threads: usize,
    /// With `threads > 1`, the stages are split only from this horizon length on. Default 8:
    /// on the planner's problem on this 2-core machine two threads took 45 -> 35 us an
    /// iteration at 10 nodes and 183 -> 108 us at 50 (`docs/performance.md`, session 22).
    pub parallel_min_nodes: usize,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            horizon_nodes: 50,
            dt: 0.1,
            max_iterations: 50,
            tol_step: 1e-6,
            tol_cost: 1e-9,
            tol_defect: 1e-8,
            tol_kkt: 1e-6,
            qp_tolerance: 1e-8,
            qp_cold_start: ColdStart::Centred {
                mu0: 0.1,
                slack_floor: 0.1,
            },
            hessian: HessianMode::GaussNewton,
            gauss_newton_warmup: 0,
            min_hessian_eigenvalue: 1e-6,
            convexify: Convexify::Auto,
            line_search: LineSearch::Filter,
            armijo: 1e-4,
            backtracking: 0.5,
            min_step_length: 1e-4,
            step_damping: None,
            merit_penalty: 1.0,
            print_iterations: false,
            profile_terms: false,
            threads: 1,
            parallel_min_nodes: 8,
        }
    }
}

/// A setting out of its valid range.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("setting '{name}': {reason}")]
pub struct SettingsError {
    /// Field name.
    pub name: &'static str,
    /// Why the value is invalid.
    pub reason: String,
}

fn in_open_unit_interval(name: &'static str, v: f64) -> Result<(), SettingsError> {
    if v > 0.0 && v < 1.0 {
        Ok(())
    } else {
        Err(SettingsError {
            name,
            reason: format!("must be in (0, 1), got {v}"),
        })
    }
}

fn positive(name: &'static str, v: f64) -> Result<(), SettingsError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(SettingsError {
            name,
            reason: format!("must be positive and finite, got {v}"),
        })
    }
}

impl SqpSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// The first field out of range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.horizon_nodes == 0 || self.horizon_nodes > MAX_HORIZON_NODES {
            return Err(SettingsError {
                name: "horizon_nodes",
                reason: format!(
                    "must be in 1..={MAX_HORIZON_NODES}, got {}",
                    self.horizon_nodes
                ),
            });
        }
        positive("dt", self.dt)?;
        positive("tol_step", self.tol_step)?;
        positive("tol_cost", self.tol_cost)?;
        positive("tol_defect", self.tol_defect)?;
        positive("tol_kkt", self.tol_kkt)?;
        positive("qp_tolerance", self.qp_tolerance)?;
        if let ColdStart::Centred { mu0, slack_floor } = self.qp_cold_start {
            positive("qp_cold_start.mu0", mu0)?;
            positive("qp_cold_start.slack_floor", slack_floor)?;
        }
        positive("min_hessian_eigenvalue", self.min_hessian_eigenvalue)?;
        positive("merit_penalty", self.merit_penalty)?;
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return Err(SettingsError {
                name: "armijo",
                reason: format!("must be in (0, 0.5), got {}", self.armijo),
            });
        }
        in_open_unit_interval("backtracking", self.backtracking)?;
        if !(self.min_step_length > 0.0 && self.min_step_length <= 1.0) {
            return Err(SettingsError {
                name: "min_step_length",
                reason: format!("must be in (0, 1], got {}", self.min_step_length),
            });
        }
        if let Some(d) = self.step_damping {
            positive("step_damping.min", d.min)?;
            positive("step_damping.max", d.max)?;
            if d.max < d.min {
                return Err(SettingsError {
                    name: "step_damping.max",
                    reason: format!(
                        "must be at least step_damping.min ({}), got {}",
                        d.min, d.max
                    ),
                });
            }
            if !(d.increase > 1.0 && d.increase.is_finite()) {
                return Err(SettingsError {
                    name: "step_damping.increase",
                    reason: format!("must be finite and greater than 1, got {}", d.increase),
                });
            }
            in_open_unit_interval("step_damping.decrease", d.decrease)?;
        }
        if self.threads == 0 || self.threads > crate::workers::MAX_HELPERS + 1 {
            return Err(SettingsError {
                name: "threads",
                reason: format!(
                    "must be between 1 and {}, got {}",
                    crate::workers::MAX_HELPERS + 1,
                    self.threads
                ),
            });
        }
        Ok(())
    }

    /// Sets the horizon (nodes and interval length).
    pub fn with_horizon(mut self, nodes: usize, dt: f64) -> Self {
        self.horizon_nodes = nodes;
        self.dt = dt;
        self
    }

    /// Sets the Hessian mode.
    pub fn with_hessian(mut self, hessian: HessianMode) -> Self {
        self.hessian = hessian;
        self
    }

    /// Sets the iteration limit.
    pub fn with_max_iterations(mut self, n: usize) -> Self {
        self.max_iterations = n;
        self
    }

    /// Sets the number of worker threads.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads;
        self
    }
}
