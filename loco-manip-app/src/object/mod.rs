//! The object rigid-body model (SPEC 3.2-3.5).
