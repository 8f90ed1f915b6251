//! The object's rigid-body model (SPEC 3.2-3.5): mass matrix `H`, Coriolis matrix `C`, the
//! wrench of the robots' pushes, and the regressors of the adaptive law.
//!
//! Everything is generic over [`ocp_core::Scalar`] in the state (so the planner gets exact
//! derivatives) and takes the parameters as plain `f64`, because they are held fixed over the
//! planner's horizon.

mod model;
mod regressor;

pub use model::{
    coriolis_times, mass_matrix, mass_matrix_times, robot_wrench, robot_wrench_with,
    solve_mass_matrix, InertialParams, Rotation,
};
pub use regressor::{friction_regressor, inertial_regressor, FRICTION_SMOOTHING};
