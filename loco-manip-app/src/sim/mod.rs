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
/// diverged.
pub const MAX_OBJECT_SPEED_MPS: f64 = 50.0;
/// A pushed object spinning faster than this (rad/s) has left physics, as above.
pub const MAX_OBJECT_SPIN_RADPS: f64 = 500.0;
/// Most an open-loop push may turn the object in one physics step (rad): beyond it the
/// pushes' body-fixed directions are not resolved ([`SimError::Diverged`]).
pub const MAX_TURN_PER_STEP_RAD: f64 = 0.1;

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
    /// The object's motion left what the simulator resolves: its state is no longer finite, or
    /// it spins so fast that one physics step turns it by more than
    /// [`MAX_TURN_PER_STEP_RAD`] (the pushes' directions, fixed in the body, can no longer
    /// follow it). The simulation stops there instead of writing a trajectory that means
    /// nothing. (A closed-loop run stops earlier, at [`MAX_OBJECT_SPEED_MPS`] and
    /// [`MAX_OBJECT_SPIN_RADPS`]: with the robots' bounded pushes such speeds mean the loop
    /// has diverged.)
    #[error("the object's motion diverged at t = {t:.3} s: {reason}")]
    Diverged {
        /// Simulated time (s).
        t: f64,
        /// What left the simulator's range.
        reason: String,
    },
}
