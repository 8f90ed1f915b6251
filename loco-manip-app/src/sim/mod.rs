//! The plant: the object on the ground, obstacles, geometry (SPEC 5).

pub mod geometry;
