//! Profiling driver: one small dense product in a loop.
use nalgebra::DMatrix;
use ocp_core::linalg::{gemm, Op};
use std::hint::black_box;

fn main() {
    for (m, n, k) in [
        (8, 8, 8),
        (8, 4, 8),
        (12, 12, 12),
        (12, 6, 12),
        (16, 16, 16),
    ] {
        let a = DMatrix::from_fn(m, k, |i, j| (i as f64 + 0.3 * j as f64).sin());
        let b = DMatrix::from_fn(k, n, |i, j| (i as f64 * 0.7 - j as f64).cos());
        let mut c = DMatrix::zeros(m, n);
        let reps = 2_000_000;
        let t0 = std::time::Instant::now();
        for _ in 0..reps {
            gemm(&mut c, 1.0, black_box(&a), Op::N, black_box(&b), Op::N, 1.0);
        }
        let ns = t0.elapsed().as_secs_f64() * 1e9 / reps as f64;
        println!(
            "{m}x{n}x{k}: {ns:.1} ns, {:.2} FMA/ns, c00 {:.3}",
            (m * n * k) as f64 / ns,
            c[(0, 0)]
        );
    }
}
