//! Real-time iteration: the `Mpc` loop wrapper.

use crate::report::SqpStatus;
use crate::solver::{SqpError, SqpSolver};
use nalgebra::{DMatrix, DVector};
use std::time::Duration;

/// Settings of the MPC loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcSettings {
    /// SQP iterations per tick (1 is the real-time iteration scheme). Default 1. A tick that
    /// uses them all reports [`SqpStatus::MaxIterations`]: for a real-time iteration that is
    /// the normal outcome, not a failure.
    pub iterations_per_tick: usize,
    /// SQP iterations of the first tick, which has no previous plan to start from (the
    /// solver's current iterate is the warm start): enough to converge there, so that the
    /// real-time iterations start from a solution. Default 100; the solve stops earlier
    /// when it converges.
    pub first_tick_iterations: usize,
    /// The first hard-constraint QP of a tick starts from the last tick's multipliers (and a
    /// zero step) instead of a cold start. Default true; no effect without hard constraints.
    pub warm_start_duals: bool,
    /// QP tolerance of the hard-constraint interior-point solves during a tick (replaces
    /// `SqpSettings::qp_tolerance` for the tick). Default 1e-6: a real-time iteration takes one
    /// step per tick, and resolving its QP to 1e-8 cost 8.6 instead of 6.3 interior-point
    /// iterations a tick on the Fig. 5 planner with hard bounds (docs/performance.md).
    pub qp_tolerance: f64,
}

impl MpcSettings {
    /// Checks the values (named `MpcSettings::...` in the error, so that they are not taken for
    /// the solver's own settings of the same name).
    ///
    /// # Errors
    /// The first invalid field.
    pub fn validate(&self) -> Result<(), crate::settings::SettingsError> {
        for (name, n) in [
            ("MpcSettings::iterations_per_tick", self.iterations_per_tick),
            (
                "MpcSettings::first_tick_iterations",
                self.first_tick_iterations,
            ),
        ] {
            if n == 0 {
                return Err(crate::settings::SettingsError {
                    name,
                    reason: "must be at least 1 (a tick takes at least one iteration)".into(),
                });
            }
        }
        if !(self.qp_tolerance > 0.0 && self.qp_tolerance.is_finite()) {
            return Err(crate::settings::SettingsError {
                name: "MpcSettings::qp_tolerance",
                reason: format!("must be positive and finite, got {}", self.qp_tolerance),
            });
        }
        Ok(())
    }
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            iterations_per_tick: 1,
            first_tick_iterations: 100,
            warm_start_duals: true,
            qp_tolerance: 1e-6,
        }
    }
}

/// A plan: state and input trajectories on the grid `t0 + k dt` with the Riccati feedback
/// gains of the solve that produced it.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Time of node 0.
    pub t0: f64,
    /// Interval length.
    pub dt: f64,
    /// `x_0..x_N`.
    pub states: Vec<DVector<f64>>,
    /// `u_0..u_{N-1}`.
    pub inputs: Vec<DVector<f64>>,
    /// `K_0..K_{N-1}`: `u = u_k + K_k (x - x_k)`.
    pub gains: Vec<DMatrix<f64>>,
}

impl Plan {
    fn interval(&self, t: f64) -> (usize, f64) {
        let n = self.inputs.len();
        let s = ((t - self.t0) / self.dt).max(0.0);
        let i = s.floor();
        if i as usize >= n {
            (n, 0.0)
        } else {
            (i as usize, s - i)
        }
    }

    /// `Ok` when the plan has at least one interval and one state more than intervals.
    fn check_shape(&self) -> Result<(), SqpError> {
        if self.inputs.is_empty() || self.states.len() != self.inputs.len() + 1 {
            return Err(SqpError::DimensionMismatch {
                what: "Plan::states (one more than Plan::inputs, which must not be empty)",
                expected: self.inputs.len() + 1,
                found: self.states.len(),
            });
        }
        Ok(())
    }

    /// `Ok` when `t` is a number (a NaN time would read node 0 silently; an infinite one is
    /// beyond either end of the plan, and reads that end).
    fn check_time(what: &'static str, t: f64) -> Result<(), SqpError> {
        if t.is_nan() {
            return Err(SqpError::NonFinite { what, index: 0 });
        }
        Ok(())
    }

    /// `Ok` when `found` is `expected` long.
    fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), SqpError> {
        if expected == found {
            Ok(())
        } else {
            Err(SqpError::DimensionMismatch {
                what,
                expected,
                found,
            })
        }
    }

    /// The planned state at time `t` (linear between nodes, held outside the horizon) into
    /// `out`.
    ///
    /// # Errors
    /// [`SqpError::DimensionMismatch`] when `out`'s length is not that of the plan's states
    /// it reads (or the plan has no interval, or not one state more than inputs);
    /// [`SqpError::NonFinite`] when `t` is NaN.
    pub fn state_at(&self, t: f64, out: &mut [f64]) -> Result<(), SqpError> {
        self.check_shape()?;
        Self::check_time("Plan::state_at's time", t)?;
        let (i, w) = self.interval(t);
        Self::check_len("Plan::state_at's output", self.states[i].len(), out.len())?;
        if i + 1 < self.states.len() && w > 0.0 {
            Self::check_len("Plan::states' entries", out.len(), self.states[i + 1].len())?;
        }
        self.state_into(t, out);
        Ok(())
    }

    /// [`Plan::state_at`] on a plan and buffer known to fit (the solver's own).
    fn state_into(&self, t: f64, out: &mut [f64]) {
        let (i, w) = self.interval(t);
        let a = &self.states[i];
        if i + 1 < self.states.len() && w > 0.0 {
            let b = &self.states[i + 1];
            for (j, o) in out.iter_mut().enumerate() {
                *o = a[j] + w * (b[j] - a[j]);
            }
        } else {
            out.copy_from_slice(a.as_slice());
        }
    }

    /// The index of the input held at `t`.
    fn input_index(&self, t: f64) -> usize {
        self.interval(t).0.min(self.inputs.len() - 1)
    }

    /// The planned input at time `t` (held over each interval, the last one beyond the end)
    /// into `out`.
    ///
    /// # Errors
    /// [`SqpError::DimensionMismatch`] when `out`'s length is not the input's (or the plan
    /// has no interval); [`SqpError::NonFinite`] when `t` is NaN.
    pub fn input_at(&self, t: f64, out: &mut [f64]) -> Result<(), SqpError> {
        self.check_shape()?;
        Self::check_time("Plan::input_at's time", t)?;
        let i = self.input_index(t);
        Self::check_len("Plan::input_at's output", self.inputs[i].len(), out.len())?;
        out.copy_from_slice(self.inputs[i].as_slice());
        Ok(())
    }

    /// [`Plan::input_at`] on a plan and buffer known to fit.
    fn input_into(&self, t: f64, out: &mut [f64]) {
        out.copy_from_slice(self.inputs[self.input_index(t)].as_slice());
    }

    /// The locally optimal feedback policy `u = u_k + K_k (x - x_k)` of the interval holding
    /// `t`, with `x_k` the node state of that interval, into `out`.
    ///
    /// # Errors
    /// [`SqpError::DimensionMismatch`] when `x` is not a state or `out` not an input of that
    /// interval, or its gain is not `nu x nx` (or the plan has no interval);
    /// [`SqpError::NonFinite`] when `t` is NaN or `x` not finite (a measurement gone bad must
    /// not reach the actuators as a NaN command).
    pub fn policy(&self, t: f64, x: &[f64], out: &mut [f64]) -> Result<(), SqpError> {
        self.check_shape()?;
        Self::check_time("Plan::policy's time", t)?;
        crate::solver::check_finite("Plan::policy's state", x)?;
        let i = self.input_index(t);
        Self::check_len("Plan::policy's output", self.inputs[i].len(), out.len())?;
        Self::check_len("Plan::policy's state", self.states[i].len(), x.len())?;
        Self::check_len(
            "Plan::gains (one matrix an interval)",
            self.inputs.len(),
            self.gains.len(),
        )?;
        let k = &self.gains[i];
        if k.shape() != (out.len(), x.len()) {
            return Err(SqpError::DimensionMismatch {
                what: "Plan::gains' entries (nu x nx)",
                expected: out.len() * x.len(),
                found: k.len(),
            });
        }
        out.copy_from_slice(self.inputs[i].as_slice());
        let xi = &self.states[i];
        for c in 0..k.ncols() {
            let e = x[c] - xi[c];
            for (r, o) in out.iter_mut().enumerate() {
                *o += k[(r, c)] * e;
            }
        }
        Ok(())
    }
}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcTick {
    /// How the solve ended.
    pub status: SqpStatus,
    /// Iterations performed.
    pub iterations: usize,
    /// Whether the solve failed (numerically, or an infeasible hard-constraint QP) and the
    /// previous plan was kept.
    pub kept_previous_plan: bool,
    /// Wall time of the tick.
    pub solve_time: Duration,
}

/// Model predictive control by (real-time) SQP iterations.
///
/// Each [`Mpc::tick`] shifts the last plan to the new start time as warm start, runs a
/// bounded number of SQP iterations from the measured state, and keeps the result as the new
/// plan. A numerical failure never reaches the plan: it is reported and the previous plan kept.
pub struct Mpc {
    solver: SqpSolver,
    settings: MpcSettings,
    plan: Plan,
    has_plan: bool,
}

impl Mpc {
    /// Wraps a solver; its current iterate is the first tick's warm start.
    pub fn new(solver: SqpSolver, settings: MpcSettings) -> Self {
        let n = solver.horizon_nodes();
        let (nx, nu) = (solver.problem().nx(), solver.problem().nu());
        let plan = Plan {
            t0: 0.0,
            dt: solver.settings().dt,
            states: solver.states().to_vec(),
            inputs: solver.inputs().to_vec(),
            gains: vec![DMatrix::zeros(nu, nx); n],
        };
        Self {
            solver,
            settings,
            plan,
            has_plan: false,
        }
    }

    /// The solver (problem, settings, last report).
    pub fn solver(&self) -> &SqpSolver {
        &self.solver
    }

    /// The solver, mutably: update parameters and references between ticks.
    pub fn solver_mut(&mut self) -> &mut SqpSolver {
        &mut self.solver
    }

    /// The loop settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The loop settings, mutably.
    pub fn settings_mut(&mut self) -> &mut MpcSettings {
        &mut self.settings
    }

    /// The current plan: the last tick's unless it failed (`NumericalFailure`, `Infeasible`),
    /// in which case the one before. Before any tick has produced one ([`Mpc::has_plan`]
    /// false) it holds the solver's iterate at construction with zero gains: read it only
    /// once there is a plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Whether a tick has produced a plan yet: any tick that did not fail numerically or
    /// with an infeasible QP does (a `LineSearchFailed` tick's plan is its iterate, evaluated
    /// and finite, where the line search stopped).
    pub fn has_plan(&self) -> bool {
        self.has_plan
    }

    /// One MPC tick at time `t` from the measured state `x`.
    ///
    /// # Errors
    /// Misuse only (wrong state length, non-finite state, changed structure, invalid
    /// [`MpcSettings`], a time earlier than the last plan's); the plan is kept then as well.
    pub fn tick(&mut self, t: f64, x: &[f64]) -> Result<MpcTick, SqpError> {
        let start = std::time::Instant::now();
        self.check_time(t)?;
        self.shift_to(t);
        let max_iter = self.solver.settings().max_iterations;
        let qp_tol = self.solver.settings().qp_tolerance;
        let iterations = if self.has_plan {
            self.settings.iterations_per_tick
        } else {
            self.settings.first_tick_iterations
        };
        // (At least one: `check_time` validated the settings.)
        self.solver.settings_mut().max_iterations = iterations;
        self.solver.settings_mut().qp_tolerance = self.settings.qp_tolerance;
        self.solver
            .set_dual_warm_start(self.settings.warm_start_duals && self.has_plan);
        let result = self.solver.solve(t, x).map(|r| (r.status, r.iterations));
        self.solver.settings_mut().max_iterations = max_iter;
        self.solver.settings_mut().qp_tolerance = qp_tol;
        // A solve outside a tick starts cold again.
        self.solver.set_dual_warm_start(false);
        let (status, iterations) = result?;
        Ok(self.finish_tick(t, status, iterations, start))
    }

    /// The preparation phase of a tick in two phases (real-time iteration with the
    /// preparation ahead of the measurement): shifts the plan to `t` as [`Mpc::tick`] does and
    /// runs [`SqpSolver::prepare`], so that the [`Mpc::feedback`] that follows, once the
    /// state at `t` is measured, costs one forward Riccati pass. Set the problem's parameters
    /// and reference for the tick before this call: the preparation linearises with them.
    ///
    /// The first tick has no plan to shift and should be an [`Mpc::tick`], which converges;
    /// without one the preparation starts from the solver's current iterate.
    ///
    /// # Errors
    /// As [`Mpc::tick`], and [`SqpError::Unsupported`] for a problem with hard constraints.
    pub fn prepare(&mut self, t: f64) -> Result<MpcPreparation, SqpError> {
        let start = std::time::Instant::now();
        self.check_time(t)?;
        // Refused before the shift, so that an error leaves the iterate as it was.
        self.solver.check_preparable()?;
        self.shift_to(t);
        let status = self.solver.prepare(t)?.status;
        Ok(MpcPreparation {
            status,
            time: start.elapsed(),
        })
    }

    /// The feedback phase of a tick in two phases: [`SqpSolver::feedback`] from the state `x`
    /// measured at the prepared time, one full step. The result becomes the plan; a failed
    /// preparation or step keeps the previous plan (`kept_previous_plan`). `solve_time` is this
    /// phase's time alone: the latency from the measurement to the new plan.
    ///
    /// # Errors
    /// [`SqpError::NotPrepared`] without an [`Mpc::prepare`] since the last feedback or tick
    /// (or after a change to the solver's problem, settings or iterate through
    /// [`Mpc::solver_mut`]); a wrong length or non-finite entries in `x` (the preparation
    /// stays); [`SqpError::TimeWentBackwards`] for a preparation made, through
    /// [`Mpc::solver_mut`], before the plan's start.
    pub fn feedback(&mut self, x: &[f64]) -> Result<MpcTick, SqpError> {
        let start = std::time::Instant::now();
        // The prepared time (a preparation through `solver_mut` may have bypassed the check).
        let t = self.solver.start_time();
        self.check_not_before_plan(t)?;
        let report = self.solver.feedback(x)?;
        let (status, iterations) = (report.status, report.iterations);
        Ok(self.finish_tick(t, status, iterations, start))
    }

    /// Keeps the solver's iterate as the plan from `t` unless `status` is a failure, and
    /// reports the tick that began at `start`.
    fn finish_tick(
        &mut self,
        t: f64,
        status: SqpStatus,
        iterations: usize,
        start: std::time::Instant,
    ) -> MpcTick {
        let failed = self.keep_solution(t, status);
        MpcTick {
            status,
            iterations,
            kept_previous_plan: failed,
            solve_time: start.elapsed(),
        }
    }

    /// `t` is not before the current plan's start.
    fn check_not_before_plan(&self, t: f64) -> Result<(), SqpError> {
        if self.has_plan && t < self.plan.t0 {
            return Err(SqpError::TimeWentBackwards {
                previous: self.plan.t0,
                t,
            });
        }
        Ok(())
    }

    /// The settings are valid and `t` is finite and not before the current plan's start.
    fn check_time(&self, t: f64) -> Result<(), SqpError> {
        self.settings.validate()?;
        if !t.is_finite() {
            return Err(SqpError::NonFinite {
                what: "tick time",
                index: 0,
            });
        }
        self.check_not_before_plan(t)
    }

    /// The warm start at `t`: the plan evaluated on the new grid (when there is a plan).
    fn shift_to(&mut self, t: f64) {
        if self.has_plan {
            let n = self.solver.horizon_nodes();
            let dt = self.plan.dt;
            let (xs, us) = self.solver.trajectories_mut();
            for k in 0..=n {
                self.plan
                    .state_into(t + k as f64 * dt, xs[k].as_mut_slice());
            }
            for (k, u) in us.iter_mut().enumerate() {
                self.plan.input_into(t + k as f64 * dt, u.as_mut_slice());
            }
        }
    }

    /// Makes the solver's iterate the plan from `t` unless `status` is a failure; whether it
    /// was one.
    fn keep_solution(&mut self, t: f64, status: SqpStatus) -> bool {
        let failed = matches!(status, SqpStatus::NumericalFailure | SqpStatus::Infeasible);
        if !failed {
            self.plan.t0 = t;
            for (p, s) in self.plan.states.iter_mut().zip(self.solver.states()) {
                p.copy_from(s);
            }
            for (p, s) in self.plan.inputs.iter_mut().zip(self.solver.inputs()) {
                p.copy_from(s);
            }
            for (k, g) in self.plan.gains.iter_mut().enumerate() {
                g.copy_from(self.solver.feedback_gain(k));
            }
            self.has_plan = true;
        }
        failed
    }
}

/// What the preparation phase of a two-phase tick did ([`Mpc::prepare`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcPreparation {
    /// `MaxIterations` when the feedback may take its step, `NumericalFailure` when the
    /// linearisation or the factorisation failed (the solver's report says where). The
    /// feedback phase does not evaluate its new iterate, so after a two-phase tick a failed
    /// linearisation may come from the kept plan itself: a tick that fails at its first
    /// linearisation too means the plan needs a new guess (`Mpc::solver_mut`).
    pub status: SqpStatus,
    /// Wall time of the preparation (the plan's shift included).
    pub time: std::time::Duration,
}
