//! The plant: the object on the ground, obstacles, geometry (SPEC 5).

pub mod geometry;
pub mod obstacles;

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
