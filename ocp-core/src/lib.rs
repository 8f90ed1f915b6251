//! # ocp-core: defining nonlinear optimal-control problems
//!
//! A problem over a horizon of `N` intervals of length `dt`:
//!
//! ```text
//! min  S(x_N, t_N) + sum_{k=0}^{N-1} dt [ l(x_k, u_k, t_k) + sum_j P_j(h_j(x_k, u_k, t_k)) ]
//! s.t. x_{k+1} = F(x_k, u_k, t_k),   x_0 given,
//! ```
//!
//! with `F` the discretised continuous dynamics `xdot = f(x, u, t)` (explicit Euler or RK4,
//! zero-order hold), `l` and `S` costs, `h_j >= 0` constraints made soft by penalties `P_j`
//! (the relaxed barrier of eq. 47 among them).
//!
//! Every function is written once, generic over the [`Scalar`] type of `num-dual`
//! ([`DynamicsFn`], [`CostFn`], [`ConstraintFn`]); wrapping it in [`AutoDiff`] gives the
//! object-safe solver-facing term ([`Dynamics`], [`Cost`], [`Constraint`]) with exact
//! Jacobians and Hessians. Users with analytic derivatives implement the solver-facing traits
//! directly. [`testing`] checks either against finite differences.
//!
//! This crate has no solver: `ocp-sqp` solves the problems defined here.
//!
//! ```
//! use ocp_core::*;
//! struct Integrator1;
//! impl DynamicsFn for Integrator1 {
//!     fn nx(&self) -> usize { 1 }
//!     fn nu(&self) -> usize { 1 }
//!     fn flow<D: Scalar>(&self, _: &StageContext, _x: &[D], u: &[D], xdot: &mut [D]) {
//!         xdot[0] = u[0];
//!     }
//! }
//! let mut problem = OcpProblem::new(AutoDiff(Integrator1));
//! problem.add_stage_cost("effort", QuadraticTrackingCost::diagonal(&[1.0], &[0.1]).unwrap()).unwrap();
//! problem.add_soft_constraint(
//!     "u_max",
//!     BoxConstraint::new(1, 1, &[(BoundTarget::Input(0), -1.0, 1.0)]).unwrap(),
//!     RelaxedBarrier::new(0.1, 0.01).unwrap(),
//! ).unwrap();
//! problem.validate().unwrap();
//! ```
#![warn(missing_docs)]
// Index loops mirror the equations (and index several arrays at once) in numerical kernels;
// stage functions take the node data they work on explicitly.
#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

pub mod alloc_count;
pub mod approx;
pub mod autodiff;
pub mod collection;
pub mod constraint;
pub mod context;
pub mod cost;
pub mod discretization;
pub mod dynamics;
pub mod error;
#[macro_use]
mod dual_common;
#[macro_use]
mod second_order;
#[cfg(test)]
#[macro_use]
mod dual_checks;
pub mod hyperjet;
pub mod jet;
pub mod linalg;
pub mod penalty;
pub mod problem;
pub mod reference;
pub mod soft_constraint;
pub mod symjet;
pub mod testing;

pub use approx::{ConstraintApprox, CostApprox, FlowJacobian, HessianBlock};
pub use autodiff::{AdScratch, AutoDiff, Scalar, VectorFn};
pub use collection::{Term, TermSet};
pub use constraint::{BoundTarget, BoxConstraint, Constraint, ConstraintFn, SingleEntryRow};
pub use context::{NodeFlow, StageContext};
pub use cost::{Cost, CostFn, QuadraticTrackingCost};
pub use discretization::{
    discrete_jacobian, discrete_jacobian_recording_flow, discrete_step,
    discrete_step_recording_flow, DiscretizationBuffers, Integrator,
};
pub use dynamics::{Dynamics, DynamicsFn};
pub use error::OcpError;
pub use penalty::{
    Penalty, PenaltyValue, QuadraticPenalty, RelaxedBarrier, Saturated, SquaredHinge,
};
pub use problem::OcpProblem;
pub use reference::ReferenceTrajectory;
pub use soft_constraint::{Curvature, SoftConstraint, SoftConstraintBuffers};

/// Re-export of `nalgebra`, the matrix type of every approximation struct.
pub use nalgebra;
/// Re-export of `num-dual`, so users name the same version of its types.
pub use num_dual;
