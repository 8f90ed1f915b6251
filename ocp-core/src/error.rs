//! Errors found while a problem is defined or checked.

use thiserror::Error;

/// Everything that can be wrong with a problem definition.
///
/// These are found at set-up (when a term is added or the problem is validated), never inside a
/// solver iteration.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum OcpError {
    /// A term's dimension does not match the dynamics'.
    #[error("term '{term}': {what} is {found}, the dynamics need {expected}")]
    DimensionMismatch {
        /// Name of the offending term (or "dynamics", "reference", ...).
        term: String,
        /// Which dimension ("nx", "nu", "parameters", ...).
        what: &'static str,
        /// The dimension the problem needs.
        expected: usize,
        /// The dimension the term has.
        found: usize,
    },
    /// A term of that name exists already in the set.
    #[error("a term named '{0}' exists already")]
    DuplicateName(String),
    /// No term of that name exists in the set.
    #[error("no term named '{0}'")]
    UnknownName(String),
    /// A numeric setting or datum is out of its valid range.
    #[error("{what}: {reason}")]
    InvalidValue {
        /// What was wrong ("RelaxedBarrier::rho", "reference times", ...).
        what: String,
        /// Why it is invalid.
        reason: String,
    },
}

impl OcpError {
    /// Shorthand for [`OcpError::InvalidValue`].
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        OcpError::InvalidValue {
            what: what.into(),
            reason: reason.into(),
        }
    }
}
