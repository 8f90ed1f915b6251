//! Problem instances shared by the benchmarks.

pub mod constrained_lq;
pub mod pushed_body;
