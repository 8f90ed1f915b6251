//! Profiling driver: one backward Riccati step (`ocp_core::linalg::riccati_step`) in a loop:
//! `step_loop [REPS [NX [NU]]]` (defaults 2 000 000, 8, 4).
use nalgebra::DMatrix;
use ocp_core::linalg::{riccati_step, Regularization, RiccatiPolicy, RiccatiScratch, RiccatiStage};
use stack_benches::arg;
use std::hint::black_box;

fn main() {
    let (nx, nu) = (arg(2, 8), arg(3, 4));
    let (stages, terminal) = stack_benches::random_lq(1, nx, nu);
    let s = &stages[0];
    let mut scratch = RiccatiScratch::new(nx, nu);
    let (mut p, mut pv, mut k, mut kv) = (
        DMatrix::zeros(nx, nx),
        vec![0.0; nx],
        DMatrix::zeros(nu, nx),
        vec![0.0; nu],
    );
    let reg = Regularization {
        first: 1e-9,
        max_tries: 12,
    };
    let reps = arg(1, 2_000_000);
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        let stage = RiccatiStage {
            A: black_box(&s.A),
            B: &s.B,
            b: s.b.as_slice(),
            Q: &s.Q,
            S: &s.S,
            R: &s.R,
            q: s.q.as_slice(),
            r: s.r.as_slice(),
        };
        let out = RiccatiPolicy {
            P: &mut p,
            p: &mut pv,
            K: &mut k,
            k: &mut kv,
            factor: None,
        };
        riccati_step(
            stage,
            &terminal.Q,
            terminal.q.as_slice(),
            reg,
            &mut scratch,
            out,
        )
        .unwrap();
        black_box(&p);
    }
    println!(
        "{:.1} ns per step; k0 = {:.6}",
        t0.elapsed().as_secs_f64() * 1e9 / reps as f64,
        kv[0]
    );
}
