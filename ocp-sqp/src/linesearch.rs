//! The merit function and its Armijo test.
//!
//! Merit `M(alpha) = Phi(alpha) + mu sum_k |F(x_k, u_k) - x_{k+1}|_1`, an exact penalty
//! function of the multiple-shooting NLP. Along the LQ step the defects' directional
//! derivative is `-sum_k |b_k|_1` (the step satisfies the linearised dynamics), so the merit's
//! directional derivative is `D = grad Phi' d - mu sum_k |b_k|_1`, negative once
//! `mu >= |lambda|_inf` for a convex subproblem. A step is taken when
//! `M(alpha) <= M(0) + armijo * alpha * D`. Because `mu` only grows within a solve and every
//! accepted step decreases `M`, iterates cannot cycle (OCS2's memory-less "cost or defect
//! decreased" acceptance can).

/// Merit value of a trajectory: `objective + mu * defect_l1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeritPoint {
    pub objective: f64,
    pub penalty: f64,
    pub defect_l1: f64,
    pub defect_inf: f64,
}

impl MeritPoint {
    pub fn merit(&self, mu: f64) -> f64 {
        self.objective + mu * self.defect_l1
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
