//! Problem instances shared by the benchmarks.

pub mod pushed_body;
