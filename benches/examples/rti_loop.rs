//! Profiling driver: the `planner/b1_rti_iteration` workload in a loop (for perf /
//! callgrind), printing the solver's own split of the iteration's time.
//!
//! `cargo run --release -p stack-benches --example rti_loop -- REPS [THREADS [NODES]]`
//! (defaults 2000, 1, 50; the horizon is 5 s whatever the number of nodes, and with
//! `THREADS > 1` every horizon is linearised in parallel). `RTI_HARD_BOUNDS=1` makes the input
//! bounds hard (`planner/b1_rti_iteration/hard_bounds`); `RTI_EXACT=1` repeats exact-Hessian
//! iterations instead of Gauss-Newton ones (the `b1` example's exact RTI iteration);
//! `RTI_PROFILE=1` times each term (`SqpSettings::profile_terms`) and prints their shares;
//! `RTI_SPLIT=1` runs each iteration in two phases (`SqpSolver::prepare`, then
//! `SqpSolver::feedback` from a state 1 cm and 0.01 rad off the prediction;
//! `planner/b1_rti_split/...`) and prints the feedback phase's own time too.
use loco_manip_app::b1::{b1_config, b1_layout, b1_problem_with, b1_settings};
use nalgebra::DVector;
use ocp_sqp::{HessianMode, SqpSolver, SqpStatus};
use stack_benches::{arg, split_times};
use std::hint::black_box;

fn main() {
    let (reps, threads, nodes) = (arg(1, 2000), arg(2, 1), arg(3, 50));
    let layout = b1_layout();
    let dt = 5.0 / nodes as f64;
    let mut config = b1_config();
    if std::env::var_os("RTI_HARD_BOUNDS").is_some() {
        config.hard = vec![loco_manip_app::planner::config::ConstraintFamily::Bounds];
    }
    let problem = b1_problem_with(&config, &layout, nodes, dt).expect("well formed");
    let mut settings = b1_settings(HessianMode::GaussNewton)
        .with_horizon(nodes, dt)
        .with_threads(threads);
    settings.parallel_min_nodes = 0;
    let mut solver = SqpSolver::new(problem, settings).expect("valid settings");
    let (nx, nu) = (layout.model.nx(), layout.model.nu());
    let xs = vec![DVector::zeros(nx); nodes + 1];
    let us = vec![DVector::zeros(nu); nodes];
    solver.set_initial_guess(&xs, &us).unwrap();
    let status = solver.solve(0.0, xs[0].as_slice()).unwrap().status;
    if status != SqpStatus::Converged {
        // As the benchmark: exact-Hessian iterations from where Gauss-Newton stopped.
        solver.settings_mut().hessian = HessianMode::Exact;
        let status = solver.solve(0.0, xs[0].as_slice()).unwrap().status;
        solver.settings_mut().hessian = HessianMode::GaussNewton;
        if status != SqpStatus::Converged {
            eprintln!("warning: the set-up solve stopped with {status:?}");
        }
    }
    let states = solver.states().to_vec();
    let inputs = solver.inputs().to_vec();
    let mut sx = states[1..].to_vec();
    sx.push(states[nodes].clone());
    let mut su = inputs[1..].to_vec();
    su.push(inputs[nodes - 1].clone());
    let x1 = states[1].as_slice().to_vec();
    solver.settings_mut().max_iterations = 1;
    // RTI_EXACT=1: exact-Hessian iterations; RTI_EXACT=objective: the objective's alone.
    match std::env::var("RTI_EXACT").as_deref() {
        Ok("objective") => solver.settings_mut().hessian = HessianMode::ExactObjective,
        Ok(_) => solver.settings_mut().hessian = HessianMode::Exact,
        Err(_) => {}
    }
    solver.settings_mut().qp_tolerance = ocp_sqp::MpcSettings::default().qp_tolerance;
    let profile = std::env::var_os("RTI_PROFILE").is_some();
    solver.settings_mut().profile_terms = profile;
    let mut term_times: Vec<(String, f64, f64)> = Vec::new();
    let t0 = std::time::Instant::now();
    let mut qp_iterations = 0;
    let two_phase = std::env::var_os("RTI_SPLIT").is_some();
    if two_phase && !config.hard.is_empty() {
        eprintln!("RTI_SPLIT: the two-phase iteration refuses hard constraints (use solve)");
        std::process::exit(2);
    }
    let mut measured = x1.clone();
    measured[0] += 0.01;
    measured[2] += 0.01;
    let mut feedback = std::time::Duration::ZERO;
    let split = split_times(reps, || {
        solver.set_initial_guess(&sx, &su).unwrap();
        let report = if two_phase {
            solver.prepare(0.0).unwrap();
            let report = solver.feedback(black_box(&measured)).unwrap();
            feedback += report.timings.feedback;
            report
        } else {
            solver.solve(0.0, black_box(&x1)).unwrap()
        };
        qp_iterations = report.qp_iterations;
        if profile {
            if term_times.is_empty() {
                term_times = report
                    .term_times
                    .iter()
                    .map(|t| (t.name.clone(), 0.0, 0.0))
                    .collect();
            }
            for (acc, t) in term_times.iter_mut().zip(&report.term_times) {
                acc.1 += t.derivatives.as_secs_f64();
                acc.2 += t.values.as_secs_f64();
            }
        }
        report.timings
    });
    let wall = t0.elapsed().as_secs_f64() * 1e6 / reps as f64;
    println!(
        "nx {nx}, nu {nu}, {nodes} nodes, {threads} threads; per iteration: wall {wall:.1} us, {split}; {qp_iterations} interior-point iterations"
    );
    if two_phase {
        let us = feedback.as_secs_f64() * 1e6 / reps as f64;
        println!("  two phases: feedback {us:.2} us of the total");
    }
    for (name, derivatives, values) in &term_times {
        let us = |s: f64| s * 1e6 / reps as f64;
        println!(
            "  {name:16} linearisation {:6.1} us, line search {:6.1} us",
            us(*derivatives),
            us(*values)
        );
    }
}
