//! The plant: the object on the ground, obstacles, geometry (SPEC 5).

pub mod body;
pub mod contact;
pub mod friction;
pub mod geometry;
pub mod obstacles;
pub mod push;
pub mod quadruped;
pub mod robot_contact;
pub mod trunk;

pub use body::{
    wrench_about_p, AppliedForce, BodySettings, ObjectBody, ObjectProperties, DEFAULT_PHYSICS_DT_S,
};
pub use contact::{ContactForce, ContactSettings};
pub use friction::{FrictionPatch, PressureModel};
pub use geometry::{Contact, Rect};
pub use obstacles::{Obstacle, ObstacleMotion};
pub use push::{simulate_pushes, simulate_pushes_with, Push, PushSample};

/// Invalid simulator input, found at construction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A parameter is out of range; `key` names it as the scenario file does.
    #[error("{key}: {reason}")]
    Invalid {
        /// The parameter (scenario key spelling, e.g. `mass_kg`).
        key: &'static str,
        /// Why it was rejected.
        reason: String,
    },
}
