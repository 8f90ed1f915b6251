//! The paper's system: an adaptive, safety-critical nonlinear-MPC planner that steers an object
//! pushed by a team of quadrupeds among obstacles, the simulator that closes the loop, scenario
//! files and the `loco-manip` command line.
//!
//! Module map (concept -> module):
//! - [`object`]: the object's rigid-body model `H`, `C`, the robots' wrench, regressors;
//! - [`robots`]: robot models, faces and contact sites;
//! - [`planner`]: adaptive law, reference generator, CLF/CBF penalties, the OCP and the MPC tick;
//! - [`controller`]: each robot's loco-manipulation MPC, gait and legs;
//! - [`sim`]: the plant: planar rigid body with distributed ground friction, geometry, obstacles,
//!   the robots' trunks and their push contact;
//! - [`scenario`]: the scenario and push file formats with validation;
//! - [`output`]: summaries, CSV logs and figures.
#![warn(missing_docs)]
#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

pub mod b1;
pub mod cli;
pub mod closed_loop;
pub mod controller;
pub mod object;
pub mod output;
pub mod planner;
pub mod q1;
pub mod robots;
pub mod scenario;
pub mod sim;
