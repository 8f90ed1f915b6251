//! # ocp-sqp: multiple-shooting SQP with a Riccati recursion
//!
//! Solves problems defined with `ocp-core`,
//!
//! ```text
//! min  S(x_N) + sum_k dt [ l(x_k, u_k, t_k) + sum_j P_j(h_j(x_k, u_k, t_k)) ]
//! s.t. x_{k+1} = F(x_k, u_k, t_k),  x_0 = measured state,
//! ```
//!
//! by sequential quadratic programming: each iteration linearises every stage (dynamics
//! sensitivities, cost and penalty gradients, a Gauss-Newton or exact Lagrangian Hessian),
//! solves the equality-constrained LQ subproblem by a backward Riccati recursion and a forward
//! rollout ([`riccati`]), then takes a step by a backtracking line search: a filter on the
//! objective and the dynamics defect with memory over the solve by default, an exact-penalty
//! merit function with Armijo's rule as the alternative ([`linesearch`], [`LineSearch`]). With
//! hard constraints the subproblem is a QP solved by the Riccati interior-point method
//! ([`ipm`]). [`Mpc`] runs the solver as real-time model predictive control.
//!
//! docs/framework.md in the repository is the user guide: a problem from scratch, the report,
//! real-time MPC, hard constraints, and what to do when a solve fails.
//!
//! After [`SqpSolver::new`], iterations allocate nothing on the heap (with one thread).
#![warn(missing_docs)]
// Index loops mirror the equations (and index several arrays at once) in numerical kernels;
// stage functions take the node data they work on explicitly.
#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

mod hard;
pub mod ipm;
mod linearize;
pub mod linesearch;
pub mod mpc;
pub mod report;
pub mod riccati;
pub mod settings;
pub mod solver;
pub mod workers;
mod workspace;

pub use ipm::{
    BoundSide, BoxBounds, ColdStart, ConstrainedLq, ConstrainedLqStage, ConstrainedLqTerminal,
    Inequalities, IpmError, IpmReport, IpmSettings, IpmSolver, IpmStatus, RowKind, RowRef,
};
pub use mpc::{Mpc, MpcPreparation, MpcSettings, MpcTick, Plan};
pub use report::{
    ConstraintRef, ConstraintReport, ConvergenceTest, Failure, SqpReport, SqpStatus, SqpTimings,
    TermKind, TermTime,
};
pub use riccati::{LqStage, LqTerminal, Riccati, RiccatiError};
pub use settings::{
    Convexify, HessianMode, LineSearch, SettingsError, SqpSettings, StepDamping, MAX_HORIZON_NODES,
};
pub use solver::{SqpError, SqpSolver};
