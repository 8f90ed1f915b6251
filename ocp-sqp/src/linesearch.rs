//! Step acceptance: a filter with memory (the default) or an exact-penalty merit function.
//!
//! **Filter** (after Fletcher and Leyffer; Waechter and Biegler's line-search form): a trial
//! point `(theta, phi)` (`theta` the defects' 1-norm, `phi` the objective) is acceptable when no
//! earlier iterate of this solve dominates it, `theta <= (1 - g) theta_i` or
//! `phi <= phi_i - g theta_i` for every stored `(theta_i, phi_i)`, and it improves on the
//! current point the same way. Near feasibility (`theta <= theta_min`) with a descent direction
//! the objective must instead decrease by Armijo's rule (an "f-type" step, not stored);
//! every other accepted step stores the current point. The memory is what prevents cycling:
//! OCS2's rule (take the step if either the cost or the defect decreased, forgetting the
//! past) was measured to loop on the planner's problem. The filter accepts the steps an
//! exact-penalty merit rejects through the Maratos effect (full Newton steps that raise the
//! defect to second order), which made the cart-pole crawl with `alpha = 1/16` for hundreds
//! of iterations under the merit function.
//!
//! Merit `M(alpha) = Phi(alpha) + mu sum_k |F(x_k, u_k) - x_{k+1}|_1`, an exact penalty
//! function of the multiple-shooting NLP (with hard constraints, `mu sum max(0, -h)` is added
//! and counts as infeasibility in the filter too; their linearisation holds along the QP step,
//! so their share of the directional derivative is `-mu sum max(0, -h)` as for the defects). Along the LQ step the defects' directional
//! derivative is `-sum_k |b_k|_1` (the step satisfies the linearised dynamics), so the merit's
//! directional derivative is `D = grad Phi' d - mu sum_k |b_k|_1`, negative once
//! `mu >= |lambda|_inf` for a convex subproblem. A step is taken when
//! `M(alpha) <= M(0) + armijo * alpha * D`. Because `mu` only grows within a solve and every
//! accepted step decreases `M`, iterates cannot cycle (OCS2's memory-less "cost or defect
//! decreased" acceptance can).

/// Merit value of a trajectory: `objective + mu * (defect_l1 + hard_l1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeritPoint {
    pub objective: f64,
    pub penalty: f64,
    pub defect_l1: f64,
    pub defect_inf: f64,
    /// `sum max(0, -h)` over the hard constraints (0 without any).
    pub hard_l1: f64,
    /// `max max(0, -h)` over the hard constraints.
    pub hard_inf: f64,
}

impl MeritPoint {
    /// The infeasibility measure of the merit function and the filter.
    pub fn infeasibility(&self) -> f64 {
        self.defect_l1 + self.hard_l1
    }

    pub fn merit(&self, mu: f64) -> f64 {
        self.objective + mu * self.infeasibility()
    }

    /// Defects and hard-constraint violations below `tol`.
    pub fn feasible(&self, tol: f64) -> bool {
        self.defect_inf <= tol && self.hard_inf <= tol
    }
}

/// Raises the merit penalty to dominate the multipliers: `mu >= 1.1 |lambda|_inf`.
pub(crate) fn updated_penalty(mu: f64, lambda_inf: f64) -> f64 {
    mu.max(1.1 * lambda_inf + 1e-9)
}

/// Whether a trial point passes the Armijo test.
pub(crate) fn armijo_accepts(
    m0: f64,
    m_trial: f64,
    alpha: f64,
    directional: f64,
    armijo: f64,
) -> bool {
    m_trial.is_finite() && m_trial <= m0 + armijo * alpha * directional.min(0.0)
}

/// The filter of one solve: stored `(theta, phi)` pairs, made with a fixed capacity so that
/// storing never allocates (when full, the oldest entry is dropped).
#[derive(Debug, Clone)]
pub(crate) struct Filter {
    entries: Vec<(f64, f64)>,
    capacity: usize,
    theta_min: f64,
    theta_max: f64,
    started: bool,
}

const GAMMA: f64 = 1e-5;

impl Filter {
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            entries: Vec::with_capacity(capacity),
            capacity,
            theta_min: 0.0,
            theta_max: f64::INFINITY,
            started: false,
        }
    }

    pub fn clear(&mut self) {
        self.entries.clear();
        self.started = false;
    }

    pub fn is_empty(&self) -> bool {
        !self.started
    }

    /// Sets the thresholds from the first iterate's infeasibility.
    pub fn start(&mut self, theta0: f64) {
        self.started = true;
        self.theta_min = 1e-4 * theta0.max(1.0);
        self.theta_max = 1e4 * theta0.max(1.0);
    }

    fn dominated(&self, theta: f64, phi: f64) -> bool {
        self.entries
            .iter()
            .any(|&(ti, pi)| !(theta <= (1.0 - GAMMA) * ti || phi <= pi - GAMMA * ti))
    }

    /// Whether `trial` is accepted from `current` with step length `alpha`; stores `current`
    /// when the step is accepted as an infeasibility-reducing ("h-type") step.
    pub fn accepts(
        &mut self,
        current: &MeritPoint,
        trial: &MeritPoint,
        alpha: f64,
        slope: f64,
        armijo: f64,
    ) -> bool {
        let (theta0, phi0) = (current.infeasibility(), current.objective);
        let (theta, phi) = (trial.infeasibility(), trial.objective);
        if !(theta.is_finite() && phi.is_finite())
            || theta > self.theta_max
            || self.dominated(theta, phi)
        {
            return false;
        }
        if slope < 0.0 && theta0 <= self.theta_min {
            return phi <= phi0 + armijo * alpha * slope;
        }
        let ok = theta <= (1.0 - GAMMA) * theta0 || phi <= phi0 - GAMMA * theta0;
        if ok {
            if self.entries.len() == self.capacity {
                self.entries.remove(0);
            }
            self.entries.push((theta0, phi0));
        }
        ok
    }
}
