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

/// A pushed object faster than this (m/s) has left physics: a closed-loop run stops as
/// diverged, and so does an open-loop push.
pub const MAX_OBJECT_SPEED_MPS: f64 = 50.0;
/// A pushed object spinning faster than this (rad/s) has left physics, as above.
pub const MAX_OBJECT_SPIN_RADPS: f64 = 500.0;

/// Invalid simulator input (found at construction), or a simulation that left the range the
/// simulator resolves.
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
    /// The object's motion left what the simulator resolves (faster than
    /// [`MAX_OBJECT_SPEED_MPS`] or spinning faster than
    /// [`MAX_OBJECT_SPIN_RADPS`], or not finite): the simulation stops
    /// there instead of writing a trajectory that means nothing.
    #[error(
        "the object's motion diverged at t = {t:.3} s (speed {speed:.3e} m/s, spin {spin:.3e} rad/s): the pushes are far too strong for this object (pushes.force_n against object.mass_kg)"
    )]
    Diverged {
        /// Simulated time (s).
        t: f64,
        /// Speed of the object's centre then (m/s).
        speed: f64,
        /// Yaw rate then (rad/s).
        spin: f64,
    },
}
