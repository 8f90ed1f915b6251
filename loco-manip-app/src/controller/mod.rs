//! Each quadruped's decentralised loco-manipulation controller (SPEC 4, the paper's eqs. 14-17):
//! a convex MPC on the single-rigid-body model that leans into the planner's push, a gait
//! scheduler, swing-foot trajectories and Raibert footholds.
//!
//! - [`srb`]: the trunk model with the gravity and manipulation-force states, exact
//!   discretisation;
//! - [`qp`]: the MPC's QP, its data and its condensed form;
//! - [`clarabel_qp`]: the QP solved by Clarabel (condensed and sparse forms);
//! - [`ipm_qp`]: the QP in stage-wise form solved by the Riccati interior-point method.

pub mod clarabel_qp;
pub mod gait;
pub mod ipm_qp;
pub mod qp;
pub mod robot;
pub mod srb;

pub use clarabel_qp::{ClarabelCondensed, ClarabelSparse};
pub use ipm_qp::{IpmStart, RiccatiIpmQp};
pub use qp::{CondensedQp, LocoMpcProblem, LocoMpcSettings};
pub use srb::SrbModel;

use srb::FEET;

/// What a QP solve reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpInfo {
    /// The objective `J` of the QP (SPEC 4 / BENCHMARKS Q1 definition, constants included).
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Why a robot's MPC produced no forces.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// The QP has no feasible point.
    #[error("{solver}: the QP is infeasible")]
    Infeasible {
        /// Which solver said so.
        solver: &'static str,
    },
    /// The solver stopped without a solution (or was given a setting it cannot use).
    #[error("{solver}: {status}")]
    SolverFailed {
        /// Which solver.
        solver: &'static str,
        /// Its status or error.
        status: String,
    },
}

/// A solver of the loco-manipulation QP: builds its own form of the problem, then solves it.
pub trait ForceSolver {
    /// Short name (`summary.json`, benchmarks).
    fn name(&self) -> &'static str;
    /// Builds the solver's matrices for `problem` (no allocation once set up).
    fn build(&mut self, settings: &LocoMpcSettings, problem: &LocoMpcProblem);
    /// Solves what [`ForceSolver::build`] built; writes `forces[k][foot]` (swing feet zero).
    ///
    /// # Errors
    /// [`MpcError`] when the solver finds the QP infeasible or fails.
    fn solve_built(
        &mut self,
        settings: &LocoMpcSettings,
        forces: &mut [[[f64; 3]; FEET]],
    ) -> Result<QpInfo, MpcError>;
    /// Builds and solves.
    ///
    /// # Errors
    /// As [`ForceSolver::solve_built`].
    fn solve(
        &mut self,
        settings: &LocoMpcSettings,
        problem: &LocoMpcProblem,
        forces: &mut [[[f64; 3]; FEET]],
    ) -> Result<QpInfo, MpcError> {
        self.build(settings, problem);
        self.solve_built(settings, forces)
    }
}

/// The fastest force solver on Q1 (build plus solve): the Riccati interior-point method
/// (criterion `robot_mpc/q1_solve/total/riccati_ipm`, about 0.25 ms at the 1e-8 tolerance,
/// against 1.2 ms for either Clarabel form; docs/performance.md, "Loco-manipulation MPC
/// (Q1)"), solved to `tolerance` (relative; [`DEFAULT_QP_TOLERANCE`] in the closed loop).
pub fn default_force_solver(horizon: usize, tolerance: f64) -> Box<dyn ForceSolver + Send> {
    Box::new(RiccatiIpmQp::with_tolerance(horizon, tolerance))
}

/// The relative tolerance each robot's MPC solves its QP to in the closed loop
/// (`ControllerSettings::qp_tolerance`, scenario key `robots.qp_tolerance`). On Q1 it takes 4
/// interior-point iterations instead of 8 and leaves the objective 0.09 % above the 1e-8
/// optimum, every constraint satisfied (an interior point never leaves its bounds); over 112
/// noisy full-fidelity runs the outcomes did not get worse (docs/performance.md, session 8).
pub const DEFAULT_QP_TOLERANCE: f64 = 1e-4;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::q1::q1_problem;

    /// Condensed and sparse Clarabel agree on Q1, their objectives equal the objective of their
    /// forces simulated through the model, and the forces are feasible.
    #[test]
    fn q1_condensed_and_sparse_agree() {
        let (settings, problem) = q1_problem();
        let mut fc = vec![[[0.0; 3]; FEET]; settings.horizon];
        let mut fs = fc.clone();
        let mut c = ClarabelCondensed::new(settings.horizon);
        let mut s = ClarabelSparse::new(settings.horizon);
        let ic = c.solve(&settings, &problem, &mut fc).unwrap();
        let is = s.solve(&settings, &problem, &mut fs).unwrap();
        let jc = problem.objective(&settings, &fc);
        let js = problem.objective(&settings, &fs);
        assert!(
            (ic.objective - jc).abs() < 1e-6 * jc.max(1.0),
            "{} vs {jc}",
            ic.objective
        );
        assert!(
            (is.objective - js).abs() < 1e-6 * js.max(1.0),
            "{} vs {js}",
            is.objective
        );
        assert!((jc - js).abs() < 1e-6 * jc.max(1.0), "{jc} vs {js}");
        assert!(problem.constraint_violation(&settings, &fc) < 1e-6);
        assert!(problem.constraint_violation(&settings, &fs) < 1e-6);
        // A second solve reuses the set-up and gives the same answer.
        let again = c.solve(&settings, &problem, &mut fs).unwrap();
        assert!((again.objective - ic.objective).abs() < 1e-9 * jc.max(1.0));
    }
}
