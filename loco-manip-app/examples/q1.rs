//! Q1 of BENCHMARKS.md: one loco-manipulation MPC solve (Aliengo, trot, 30 N push), with every
//! QP solver the project has. Prints the JSON line
//! `{"objective": J, "build_us": ..., "solve_us": {"<solver>": ...}, "iterations": {...}}` (medians
//! of 200 solves), every solver to its 1e-8 default, and `riccati_ipm_closed_loop`, the Riccati
//! interior-point solver at the closed loop's QP tolerance, with each solver's objective in
//! `objective_by_solver`.
//!
//! `cargo run --release -p loco-manip-app --example q1`

use std::time::Instant;

use loco_manip_app::controller::srb::FEET;
use loco_manip_app::controller::{
    ClarabelCondensed, ClarabelSparse, ForceSolver, RiccatiIpmQp, DEFAULT_QP_TOLERANCE,
};
use loco_manip_app::q1::q1_problem;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let (settings, problem) = q1_problem();
    let reps = 200;
    let h = settings.horizon;
    let mut solvers: Vec<(&str, Box<dyn ForceSolver>)> = vec![
        ("clarabel_condensed", Box::new(ClarabelCondensed::new(h))),
        ("clarabel_sparse", Box::new(ClarabelSparse::new(h))),
        ("riccati_ipm", Box::new(RiccatiIpmQp::new(h))),
        (
            "riccati_ipm_closed_loop",
            Box::new(RiccatiIpmQp::with_tolerance(h, DEFAULT_QP_TOLERANCE)),
        ),
    ];
    let mut forces = vec![[[0.0; 3]; FEET]; settings.horizon];
    let mut objective = None;
    let mut build = Vec::new();
    let mut solve = Vec::new();
    let mut iterations = Vec::new();
    let mut objectives = Vec::new();
    for (name, solver) in solvers.iter_mut() {
        let name = *name;
        let mut b = Vec::with_capacity(reps);
        let mut s = Vec::with_capacity(reps);
        for _ in 0..reps {
            let t0 = Instant::now();
            solver.build(&settings, &problem);
            let t1 = Instant::now();
            let info = solver
                .solve_built(&settings, &mut forces)
                .unwrap_or_else(|e| panic!("Q1 must solve: {e}"));
            let t2 = Instant::now();
            b.push((t1 - t0).as_secs_f64() * 1e6);
            s.push((t2 - t1).as_secs_f64() * 1e6);
            objective.get_or_insert(info.objective);
            if b.len() == 1 {
                iterations.push((name, info.iterations));
            }
        }
        let j = problem.objective(&settings, &forces);
        let viol = problem.constraint_violation(&settings, &forces);
        eprintln!(
            "{:24} build {:8.1} us  solve {:8.1} us  J = {j:.6}  violation {viol:.1e}",
            name,
            median(b.clone()),
            median(s.clone())
        );
        build.push((name, median(b)));
        solve.push((name, median(s)));
        objectives.push((name, j));
    }
    let solve_json: Vec<String> = solve
        .iter()
        .map(|(n, t)| format!("\"{n}\": {t:.2}"))
        .collect();
    let build_json: Vec<String> = build
        .iter()
        .map(|(n, t)| format!("\"{n}\": {t:.2}"))
        .collect();
    // `build_us` is the build of the fastest solver (build plus solve); each solver's own build
    // is in `build_us_by_solver`.
    let fastest = (0..solve.len())
        .min_by(|&a, &b| (build[a].1 + solve[a].1).total_cmp(&(build[b].1 + solve[b].1)))
        .unwrap_or(0);
    let iter_json: Vec<String> = iterations
        .iter()
        .map(|(n, i)| format!("\"{n}\": {i}"))
        .collect();
    let objective_json: Vec<String> = objectives
        .iter()
        .map(|(n, j)| format!("\"{n}\": {j:.9}"))
        .collect();
    println!(
        "{{\"objective\": {:.9}, \"build_us\": {:.2}, \"solve_us\": {{{}}}, \"build_us_by_solver\": {{{}}}, \"iterations\": {{{}}}, \"objective_by_solver\": {{{}}}, \"fastest\": \"{}\"}}",
        objective.unwrap_or(f64::NAN),
        build[fastest].1,
        solve_json.join(", "),
        build_json.join(", "),
        iter_json.join(", "),
        objective_json.join(", "),
        build[fastest].0
    );
}
