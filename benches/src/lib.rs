//! Problem instances shared by the benchmarks.

pub mod constrained_lq;
pub mod pushed_body;

use nalgebra::{DMatrix, DVector};
use ocp_sqp::{LqStage, LqTerminal};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The seeded random LQ problem of `ocp/riccati/*`: `n` stages of `nx` states and `nu` inputs,
/// stable-ish dynamics `I + 0.1 rand`, positive-definite weights.
pub fn random_lq(n: usize, nx: usize, nu: usize) -> (Vec<LqStage>, LqTerminal) {
    let mut rng = StdRng::seed_from_u64(0);
    let mut r = |a: usize, b: usize, s: f64| DMatrix::from_fn(a, b, |_, _| rng.random_range(-s..s));
    let stages = (0..n)
        .map(|_| {
            let mq = r(nx, nx, 1.0);
            let mr = r(nu, nu, 1.0);
            LqStage {
                A: DMatrix::identity(nx, nx) + r(nx, nx, 0.1),
                B: r(nx, nu, 0.1),
                b: DVector::from_column_slice(r(nx, 1, 0.01).as_slice()),
                Q: &mq * mq.transpose() + DMatrix::identity(nx, nx) * 0.1,
                S: DMatrix::zeros(nu, nx),
                R: &mr * mr.transpose() + DMatrix::identity(nu, nu) * 0.1,
                q: DVector::from_column_slice(r(nx, 1, 1.0).as_slice()),
                r: DVector::from_column_slice(r(nu, 1, 1.0).as_slice()),
            }
        })
        .collect();
    (
        stages,
        LqTerminal {
            Q: DMatrix::identity(nx, nx),
            q: DVector::zeros(nx),
        },
    )
}

/// Command-line argument `i` of a profiling driver as a number, `default` when absent.
pub fn arg(i: usize, default: usize) -> usize {
    std::env::args()
        .nth(i)
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Runs `reps` solves from `iterate` and formats the solver's own split of their time, per
/// solve: total, linearisation, LQ solve, line search (microseconds).
pub fn split_times(reps: usize, mut iterate: impl FnMut() -> ocp_sqp::SqpTimings) -> String {
    use std::time::Duration;
    let mut sum = [Duration::ZERO; 4];
    for _ in 0..reps {
        let t = iterate();
        for (s, d) in sum
            .iter_mut()
            .zip([t.total, t.linearization, t.lq_solve, t.line_search])
        {
            *s += d;
        }
    }
    let per = |d: Duration| d.as_secs_f64() * 1e6 / reps as f64;
    format!(
        "total {:.1} us, linearisation {:.1}, LQ {:.1}, line search {:.1}",
        per(sum[0]),
        per(sum[1]),
        per(sum[2]),
        per(sum[3])
    )
}
