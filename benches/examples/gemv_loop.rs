//! Profiling driver: one small matrix-vector product in a loop,
//! `gemv_loop [REPS [ROWS [COLS [t]]]]` (defaults 2 000 000, 8, 8, `A x`; `t` for `A' x`).
use nalgebra::DMatrix;
use ocp_core::linalg::{gemv, Op};
use stack_benches::arg;
use std::hint::black_box;

fn main() {
    let (reps, r, c) = (arg(1, 2_000_000), arg(2, 8), arg(3, 8));
    let op = if std::env::args().nth(4).as_deref() == Some("t") {
        Op::T
    } else {
        Op::N
    };
    let a = DMatrix::from_fn(r, c, |i, j| (i as f64 + 0.3 * j as f64).sin());
    let (nx, ny) = if op == Op::N { (c, r) } else { (r, c) };
    let x: Vec<f64> = (0..nx).map(|i| (i as f64 * 0.7).cos()).collect();
    let mut y = vec![0.0; ny];
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        gemv(&mut y, 0.5, black_box(&a), op, black_box(&x), 1.0);
    }
    println!(
        "{r}x{c} {op:?}: {:.1} ns, y0 {:.3}",
        t0.elapsed().as_secs_f64() * 1e9 / reps as f64,
        y[0]
    );
}
