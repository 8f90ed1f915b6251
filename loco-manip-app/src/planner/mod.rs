//! The adaptive safety-critical planner (SPEC 3): model, constraints, reference, adaptation.

pub mod adaptive;
pub mod config;
pub mod model;
pub mod problem;
pub mod reference;
pub mod route;
pub mod runtime;
pub mod spacing;

pub use config::PlannerConfig;
pub use model::{
    ClfConstraint, FrictionPrediction, ObjectCbf, ObjectModel, ParamLayout, PlannerDynamics,
    RobotCbf,
};
pub use problem::{build_problem, PlannerLayout, TermNames};
pub use runtime::{ObstacleObservation, Planner, PlannerSolverSettings, PlannerTick, RobotCommand};
