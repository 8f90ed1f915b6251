//! Profiling driver: the time of each B1 planner term's Jacobian rows and value, and of the RK4 step
//! with and without its Jacobian, at one point (`cargo run --release -p stack-benches --example
//! term_probe`).
use loco_manip_app::b1::{b1_config, b1_layout, b1_problem_with};
use ocp_core::{Integrator, StageContext};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let layout = b1_layout();
    let problem = b1_problem_with(&b1_config(), &layout, 50, 0.1).unwrap();
    let (nx, nu) = (problem.nx(), problem.nu());
    let x: Vec<f64> = (0..nx).map(|i| 0.3 + 0.1 * i as f64).collect();
    let u: Vec<f64> = (0..nu).map(|i| 5.0 + 0.05 * i as f64).collect();
    let xr = vec![0.2; nx];
    let ur = vec![0.0; nu];
    let ctx = StageContext {
        t: 1.0,
        k: 10,
        dt: 0.1,
        params: &problem.parameters,
        x_ref: &xr,
        u_ref: &ur,
        node_flow: None,
    };
    let mut scratch = problem.make_scratch();
    let reps = 200_000;
    for term in problem.stage_constraints.iter() {
        let c = term.term().constraint();
        let nh = c.nh();
        let mut h = vec![0.0; nh];
        let mut rows = vec![0.0; nh * (nx + nu)];
        let t0 = Instant::now();
        for _ in 0..reps {
            c.gradient_rows(&ctx, black_box(&x), &u, &mut h, &mut rows, &mut scratch);
        }
        let tg = t0.elapsed().as_secs_f64() * 1e9 / reps as f64;
        let t0 = Instant::now();
        for _ in 0..reps {
            c.value(&ctx, black_box(&x), &u, &mut h, &mut scratch);
        }
        let tv = t0.elapsed().as_secs_f64() * 1e9 / reps as f64;
        println!(
            "{:20} nh {nh:2}: rows {tg:7.1} ns, value {tv:6.1} ns",
            term.name()
        );
    }
    let dynamics = problem.dynamics();
    let mut out = ocp_core::FlowJacobian::zeros(nx, nu);
    let t0 = Instant::now();
    for _ in 0..reps {
        dynamics.discrete_step_jacobian(
            &ctx,
            Integrator::Rk4,
            0.1,
            black_box(&x),
            &u,
            &mut out,
            &mut scratch,
        );
    }
    let tg = t0.elapsed().as_secs_f64() * 1e9 / reps as f64;
    let mut xn = vec![0.0; nx];
    let mut buffers = ocp_core::DiscretizationBuffers::new(nx, nu);
    let t0 = Instant::now();
    for _ in 0..reps {
        ocp_core::discrete_step(
            dynamics,
            Integrator::Rk4,
            &ctx,
            0.1,
            black_box(&x),
            &u,
            &mut xn,
            &mut buffers,
        );
    }
    let tv = t0.elapsed().as_secs_f64() * 1e9 / reps as f64;
    println!(
        "{:20}      : rk4 jac {tg:7.1} ns, step {tv:6.1} ns",
        "dynamics"
    );
}
