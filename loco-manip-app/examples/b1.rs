//! B1 of BENCHMARKS.md: solves the planner's OCP from its cold start in both Hessian modes,
//! times the cold solve and one warm-started real-time iteration, and prints the JSON line.
//! The exact modes' cold solves begin with `B1_COLD_WARMUP` Gauss-Newton iterations
//! (`b1_cold_settings`; `B1_NO_WARMUP=1` runs them without); the real-time iterations never do.
//! The exact modes leave the obstacle barriers' curvature to Gauss-Newton, as the planner's
//! problem does (`planner::problem::set_barrier_exact_curvature`); `B1_BARRIER_CURVATURE=1` adds
//! it back (B1 has no other barrier, so the objective is then exact, as the modes' names say). `B1_PRINT=1` prints every iteration of the
//! cold solves.
//!
//! `cargo run --release -p loco-manip-app --example b1 [-- gauss-newton|exact|exact-objective]`

use std::time::Instant;

use loco_manip_app::b1::{b1_cold_settings, b1_problem};
use loco_manip_app::planner::problem::set_barrier_exact_curvature;
use nalgebra::DVector;
use ocp_sqp::{HessianMode, SqpSolver};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Result {
    objective: f64,
    iterations: usize,
    status: String,
    x_final: Vec<f64>,
    solve_ms: f64,
    rti_us: f64,
    clearance: f64,
    /// Gauss-Newton warm-up iterations of the cold solve (at most).
    warmup: usize,
}

fn run(mode: HessianMode) -> Result {
    let x0 = vec![0.0; 8];
    let mut settings = b1_cold_settings(mode);
    if std::env::var_os("B1_NO_WARMUP").is_some() {
        settings.gauss_newton_warmup = 0;
    }
    if std::env::var_os("B1_PRINT").is_some() {
        settings.print_iterations = true;
    }
    let mut problem = b1_problem().expect("B1 is well formed");
    if std::env::var_os("B1_BARRIER_CURVATURE").is_some() {
        set_barrier_exact_curvature(&mut problem, true);
    }
    let mut solver = SqpSolver::new(problem, settings).expect("B1 settings are valid");
    let cold_states = vec![DVector::from_vec(x0.clone()); 51];
    let cold_inputs = vec![DVector::zeros(4); 50];
    let mut times = Vec::new();
    let mut report = None;
    // B1_QUICK=1: one cold solve and 20 iterations (for instruction counting under callgrind).
    let quick = std::env::var_os("B1_QUICK").is_some();
    let (cold_reps, rti_reps) = if quick { (1, 20) } else { (5, 200) };
    for _ in 0..cold_reps {
        solver
            .set_initial_guess(&cold_states, &cold_inputs)
            .unwrap();
        let start = Instant::now();
        let r = solver.solve(0.0, &x0).expect("B1 solves").clone();
        times.push(start.elapsed().as_secs_f64() * 1e3);
        report = Some(r);
    }
    let report = report.unwrap();
    let states: Vec<_> = solver.states().to_vec();
    let inputs: Vec<_> = solver.inputs().to_vec();
    let clearance = report
        .constraints
        .iter()
        .filter(|c| c.name.contains("cbf"))
        .map(|c| c.min_value)
        .fold(f64::INFINITY, f64::min);

    // One real-time iteration from the converged solution shifted by one node.
    let mut shifted_x: Vec<_> = states[1..].to_vec();
    shifted_x.push(states[50].clone());
    let mut shifted_u: Vec<_> = inputs[1..].to_vec();
    shifted_u.push(inputs[49].clone());
    let x1 = states[1].as_slice().to_vec();
    solver.settings_mut().max_iterations = 1;
    solver.settings_mut().gauss_newton_warmup = 0;
    let mut rti = Vec::new();
    for _ in 0..rti_reps {
        solver.set_initial_guess(&shifted_x, &shifted_u).unwrap();
        let start = Instant::now();
        solver.solve(0.0, &x1).expect("RTI step");
        rti.push(start.elapsed().as_secs_f64() * 1e6);
    }
    if std::env::var_os("B1_TIMINGS").is_some() {
        eprintln!("{mode:?} RTI phases: {:?}", solver.report().timings);
    }
    Result {
        objective: report.objective,
        iterations: report.iterations,
        status: format!("{:?}", report.status),
        x_final: states[50].as_slice().to_vec(),
        solve_ms: median(times),
        rti_us: median(rti),
        clearance,
        warmup: settings.gauss_newton_warmup.min(report.iterations),
    }
}

fn main() {
    let arg = std::env::args().nth(1);
    let modes: Vec<HessianMode> = match arg.as_deref() {
        Some("gauss-newton") => vec![HessianMode::GaussNewton],
        Some("exact") => vec![HessianMode::Exact],
        Some("exact-objective") => vec![HessianMode::ExactObjective],
        None => vec![
            HessianMode::GaussNewton,
            HessianMode::Exact,
            HessianMode::ExactObjective,
        ],
        Some(other) => {
            eprintln!("b1: unknown mode {other:?} (gauss-newton | exact | exact-objective)");
            std::process::exit(2);
        }
    };
    let mut results = Vec::new();
    for mode in modes {
        let r = run(mode);
        let warmup = if mode == HessianMode::GaussNewton || r.warmup == 0 {
            String::new()
        } else {
            format!(" ({} of them Gauss-Newton)", r.warmup)
        };
        println!(
            "{mode:?}: {} after {} iterations{warmup}, objective {:.6}, cold solve {:.2} ms, RTI iteration {:.1} us, least CBF h {:.3}",
            r.status, r.iterations, r.objective, r.solve_ms, r.rti_us, r.clearance
        );
        results.push((mode, r));
    }
    // The JSON line reports the mode whose cold solve converged fastest in wall time (all are
    // printed above); its real-time iteration is timed in the same mode.
    let (mode, best) = results
        .iter()
        .min_by(|(_, a), (_, b)| {
            (a.status != "Converged", a.solve_ms)
                .partial_cmp(&(b.status != "Converged", b.solve_ms))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .unwrap();
    let hessian = match mode {
        HessianMode::GaussNewton => "gauss_newton",
        HessianMode::Exact => "exact",
        HessianMode::ExactObjective => "exact_objective",
    };
    let json = serde_json::json!({
        "objective": best.objective,
        "iterations": best.iterations,
        "status": best.status,
        "hessian": hessian,
        "x_final": best.x_final,
        "solve_ms": best.solve_ms,
        "rti_iteration_us": best.rti_us,
    });
    println!("{json}");
}
