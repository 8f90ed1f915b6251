//! Profiling driver: the `ocp/riccati/50` workload in a loop (for callgrind / perf).
use nalgebra::DVector;
use ocp_sqp::Riccati;
use std::hint::black_box;

fn main() {
    let (n, nx, nu) = (50, 8, 4);
    let reps = stack_benches::arg(1, 1000);
    let (stages, terminal) = stack_benches::random_lq(n, nx, nu);
    let mut ric = Riccati::new(nx, nu, n);
    let mut dx = vec![DVector::zeros(nx); n + 1];
    let mut du = vec![DVector::zeros(nu); n];
    let mut lam = vec![DVector::zeros(nx); n + 1];
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        ric.backward(black_box(&stages), &terminal).unwrap();
        ric.forward(&stages, &mut dx, &mut du, &mut lam).unwrap();
        black_box(&du);
    }
    println!(
        "{:.2} us per pass; du0 = {:?}",
        t0.elapsed().as_secs_f64() * 1e6 / reps as f64,
        du[0].as_slice()
    );
}
