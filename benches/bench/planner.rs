//! The planner's benchmarks (`BENCHMARKS.md`, B1 and Scaling): `planner/b1_solve_cold`,
//! `planner/b1_rti_iteration`, `planner/scaling/robots_{2,4,8}_obstacles_{2,8,20}` and
//! `planner/horizon/{25,50,100,200}`; beyond BENCHMARKS.md, `planner/b1_rti_iteration/hard_bounds`
//! (issue 5: B1 with its input bounds hard, so each iteration's QP goes to the interior-point
//! solver) and `planner/b1_rti_iteration/two_threads` (the same iteration with
//! `SqpSettings::threads = 2`; BENCHMARKS.md's figures are for one core), and
//! `planner/b1_rti_split/{preparation,feedback}` (the same iteration in two phases,
//! `SqpSolver::prepare` and `SqpSolver::feedback`: the second is the latency from a measured
//! state to the new plan).
//!
//! Every instance is built lazily inside its benchmark's closure, so a filter that skips an id
//! also skips its set-up (the cold solve of an RTI instance). Set-up results (status,
//! iterations, objective) go to stderr.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, SamplingMode};
use loco_manip_app::b1::{
    b1_cold_settings, b1_config, b1_layout, b1_problem_with, b1_settings, scaling_layout,
};
use loco_manip_app::planner::config::{ConstraintFamily, PlannerConfig};
use loco_manip_app::planner::PlannerLayout;
use nalgebra::DVector;
use ocp_sqp::{HessianMode, SqpSettings, SqpSolver, SqpStatus};

/// States or inputs of every node.
type Trajectory = Vec<DVector<f64>>;

/// The planner's problem `config` on `layout` with `nodes` intervals of `dt`, and its solver
/// on `threads` threads (`SqpSettings::threads`).
fn solver_on_threads(
    config: &PlannerConfig,
    layout: &PlannerLayout,
    nodes: usize,
    dt: f64,
    hessian: HessianMode,
    threads: usize,
) -> SqpSolver {
    let problem = b1_problem_with(config, layout, nodes, dt).expect("well formed");
    let settings: SqpSettings = b1_settings(hessian)
        .with_horizon(nodes, dt)
        .with_threads(threads);
    SqpSolver::new(problem, settings).expect("valid settings")
}

/// B1's cold start: `x_k = x_0 = 0`, `u_k = 0`.
fn cold_guess(layout: &PlannerLayout, nodes: usize) -> (Trajectory, Trajectory) {
    let (nx, nu) = (layout.model.nx(), layout.model.nu());
    (
        vec![DVector::zeros(nx); nodes + 1],
        vec![DVector::zeros(nu); nodes],
    )
}

/// A solver ready for one real-time iteration: the converged (or iteration-limited) cold
/// solution shifted by one node (drop the first, repeat the last), `x_0 := x_1*`.
struct Rti {
    solver: SqpSolver,
    shifted_x: Trajectory,
    shifted_u: Trajectory,
    x1: Vec<f64>,
}

impl Rti {
    /// Cold-solves (Gauss-Newton, B1's settings, at most 300 iterations; when that stops at
    /// the limit, at most 300 more exact-Hessian iterations from its last iterate) and shifts.
    /// A set-up that still does not converge is reported on stderr; the iteration is timed
    /// anyway.
    fn new(
        id: &str,
        config: &PlannerConfig,
        layout: &PlannerLayout,
        nodes: usize,
        dt: f64,
        threads: usize,
    ) -> Self {
        let mut solver =
            solver_on_threads(config, layout, nodes, dt, HessianMode::GaussNewton, threads);
        let (xs, us) = cold_guess(layout, nodes);
        solver.set_initial_guess(&xs, &us).expect("sized guess");
        let mut status = cold_solve(id, &mut solver, xs[0].as_slice());
        if status != SqpStatus::Converged {
            solver.settings_mut().hessian = HessianMode::Exact;
            status = cold_solve(id, &mut solver, xs[0].as_slice());
            solver.settings_mut().hessian = HessianMode::GaussNewton;
        }
        if status != SqpStatus::Converged {
            eprintln!("{id}: WARNING the cold solve did not converge; timing the iteration from its last iterate");
        }
        let states = solver.states().to_vec();
        let inputs = solver.inputs().to_vec();
        let mut shifted_x = states[1..].to_vec();
        shifted_x.push(states[nodes].clone());
        let mut shifted_u = inputs[1..].to_vec();
        shifted_u.push(inputs[nodes - 1].clone());
        let x1 = states[1].as_slice().to_vec();
        solver.settings_mut().max_iterations = 1;
        // As in an `Mpc` tick (the dual warm start of a tick is left out: every timed iteration
        // solves the same QP, so the last QP's multipliers would be its exact solution).
        solver.settings_mut().qp_tolerance = ocp_sqp::MpcSettings::default().qp_tolerance;
        let mut rti = Self {
            solver,
            shifted_x,
            shifted_u,
            x1,
        };
        // The timed call must be a full iteration (linearise, LQ solve, line search), not a stop
        // at the KKT test on the shifted guess.
        let r = rti.iterate();
        if r.0 != 1 {
            eprintln!(
                "{id}: WARNING the real-time iteration took no step ({:?})",
                r.1
            );
        }
        // The line search's trials are part of the timed work: report the accepted step.
        let report = rti.solver.report();
        eprintln!(
            "{id}: real-time iteration: step length {}, step norm {:.1e}, {:?}",
            report.step_length, report.step_norm, report.status
        );
        rti
    }

    /// One real-time iteration from the shifted guess; (iterations, status).
    fn iterate(&mut self) -> (usize, SqpStatus) {
        self.solver
            .set_initial_guess(&self.shifted_x, &self.shifted_u)
            .expect("sized guess");
        let r = self.solver.solve(0.0, &self.x1).expect("RTI step");
        (r.iterations, r.status)
    }

    /// The preparation phase of the same iteration from the shifted guess (predicted state
    /// `x_1*`); its status (`MaxIterations` when ready).
    fn prepare(&mut self) -> SqpStatus {
        self.solver
            .set_initial_guess(&self.shifted_x, &self.shifted_u)
            .expect("sized guess");
        self.solver.prepare(0.0).expect("prepares").status
    }

    /// The feedback phase from `measured` after [`Rti::prepare`]; the step's norm.
    fn feedback(&mut self, measured: &[f64]) -> f64 {
        let r = self.solver.feedback(measured).expect("prepared");
        assert_eq!(r.iterations, 1, "the feedback takes its step");
        r.step_norm
    }
}

/// Solves from the solver's current iterate and reports the result on stderr.
fn cold_solve(id: &str, solver: &mut SqpSolver, x0: &[f64]) -> SqpStatus {
    let mode = solver.settings().hessian;
    let start = Instant::now();
    let r = solver.solve(0.0, x0).expect("solves");
    eprintln!(
        "{id}: set-up solve ({mode:?}) {:?} after {} iterations, objective {:.6}, defect {:.1e}, {:.1} ms",
        r.status,
        r.iterations,
        r.objective,
        r.defect,
        start.elapsed().as_secs_f64() * 1e3
    );
    r.status
}

/// Times one RTI iteration of the instance `make` builds (lazily, once). The guess is reset
/// inside the timed closure (`set_initial_guess`: copying `N + 1` states and `N` inputs, well
/// under 1 % of an iteration), as the B1 example does.
fn bench_rti(
    group: &mut BenchmarkGroup<'_, WallTime>,
    id: &str,
    label: &str,
    make: impl Fn() -> (PlannerConfig, PlannerLayout, usize, f64),
) {
    bench_rti_on(group, id, label, 1, make);
}

/// [`bench_rti`] with the solver on `threads` threads.
fn bench_rti_on(
    group: &mut BenchmarkGroup<'_, WallTime>,
    id: &str,
    label: &str,
    threads: usize,
    make: impl Fn() -> (PlannerConfig, PlannerLayout, usize, f64),
) {
    let mut state: Option<Rti> = None;
    group.bench_function(id, |b| {
        let rti = state.get_or_insert_with(|| {
            let (config, layout, nodes, dt) = make();
            Rti::new(label, &config, &layout, nodes, dt, threads)
        });
        b.iter(|| black_box(rti.iterate()))
    });
}

/// `planner/b1_solve_cold` (the objective's exact Hessian after B1's Gauss-Newton warm-up, the
/// fastest configuration: 8 + 10 iterations; `.../two_threads` the same with
/// `SqpSettings::threads = 2`), `planner/b1_solve_cold/exact_warmup` (the full
/// exact Hessian after the same warm-up) and `planner/b1_solve_cold/{gauss_newton,exact,
/// exact_objective}` (each mode alone from the start: 248, 21 and 23 iterations); the cold
/// guess is set inside the timed closure. In the exact modes the obstacle barriers take
/// Gauss-Newton curvature, as the planner's problem sets them
/// (`planner::problem::set_barrier_exact_curvature`; docs/performance.md, session 19).
fn solve_cold(c: &mut Criterion) {
    let mut group = c.benchmark_group("planner");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    let layout = b1_layout();
    for (id, mode, warmup, threads) in [
        ("b1_solve_cold", HessianMode::ExactObjective, true, 1),
        (
            "b1_solve_cold/two_threads",
            HessianMode::ExactObjective,
            true,
            2,
        ),
        ("b1_solve_cold/exact_warmup", HessianMode::Exact, true, 1),
        (
            "b1_solve_cold/gauss_newton",
            HessianMode::GaussNewton,
            false,
            1,
        ),
        ("b1_solve_cold/exact", HessianMode::Exact, false, 1),
        (
            "b1_solve_cold/exact_objective",
            HessianMode::ExactObjective,
            false,
            1,
        ),
    ] {
        let mut state: Option<(SqpSolver, Trajectory, Trajectory)> = None;
        group.bench_function(id, |b| {
            let (solver, xs, us) = state.get_or_insert_with(|| {
                let (xs, us) = cold_guess(&layout, 50);
                let mut solver = solver_on_threads(&b1_config(), &layout, 50, 0.1, mode, threads);
                if warmup {
                    solver.settings_mut().gauss_newton_warmup =
                        b1_cold_settings(mode).gauss_newton_warmup;
                }
                (solver, xs, us)
            });
            b.iter(|| {
                solver.set_initial_guess(xs, us).expect("sized guess");
                let r = solver.solve(0.0, xs[0].as_slice()).expect("solves");
                assert_eq!(r.status, SqpStatus::Converged, "B1 converges");
                black_box(r.iterations)
            })
        });
    }
    group.finish();
}

/// The group settings of the RTI benchmarks.
fn rti_group<'a>(c: &'a mut Criterion, name: &str) -> BenchmarkGroup<'a, WallTime> {
    let mut group = c.benchmark_group(name);
    group
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    group
}

/// `planner/b1_rti_iteration`: one warm-started real-time iteration of B1, Gauss-Newton.
fn rti_iteration(c: &mut Criterion) {
    let mut group = rti_group(c, "planner");
    bench_rti(
        &mut group,
        "b1_rti_iteration",
        "planner/b1_rti_iteration",
        || (b1_config(), b1_layout(), 50, 0.1),
    );
    bench_rti(
        &mut group,
        "b1_rti_iteration/hard_bounds",
        "planner/b1_rti_iteration/hard_bounds",
        || {
            let mut config = b1_config();
            config.hard = vec![ConstraintFamily::Bounds];
            (config, b1_layout(), 50, 0.1)
        },
    );
    bench_rti_on(
        &mut group,
        "b1_rti_iteration/two_threads",
        "planner/b1_rti_iteration/two_threads",
        2,
        || (b1_config(), b1_layout(), 50, 0.1),
    );
    group.finish();
}

/// `planner/b1_rti_split/preparation` (the guess reset and [`SqpSolver::prepare`]) and
/// `planner/b1_rti_split/feedback` ([`SqpSolver::feedback`] from a measured state 1 cm and
/// 0.01 rad off the prediction; each preparation it needs is made outside the timer).
fn rti_split(c: &mut Criterion) {
    let mut group = rti_group(c, "planner");
    let mut state: Option<Rti> = None;
    let mut setup = || {
        Rti::new(
            "planner/b1_rti_split",
            &b1_config(),
            &b1_layout(),
            50,
            0.1,
            1,
        )
    };
    group.bench_function("b1_rti_split/preparation", |b| {
        let rti = state.get_or_insert_with(&mut setup);
        b.iter(|| black_box(rti.prepare()))
    });
    group.bench_function("b1_rti_split/feedback", |b| {
        let rti = state.get_or_insert_with(&mut setup);
        let mut measured = rti.x1.clone();
        measured[0] += 0.01;
        measured[2] += 0.01;
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                assert_eq!(rti.prepare(), SqpStatus::MaxIterations, "prepared");
                let start = Instant::now();
                black_box(rti.feedback(black_box(&measured)));
                spent += start.elapsed();
            }
            spent
        })
    });
    group.finish();
}

/// `planner/scaling/robots_{2,4,8}_obstacles_{2,8,20}`: one RTI iteration on
/// [`scaling_layout`], 50 nodes of 0.1 s.
fn scaling(c: &mut Criterion) {
    let mut group = rti_group(c, "planner/scaling");
    for robots in [2usize, 4, 8] {
        for obstacles in [2usize, 8, 20] {
            let name = format!("robots_{robots}_obstacles_{obstacles}");
            let label = format!("planner/scaling/{name}");
            bench_rti(&mut group, &name, &label, move || {
                (b1_config(), scaling_layout(robots, obstacles), 50, 0.1)
            });
        }
    }
    group.finish();
}

/// `planner/horizon/{25,50,100,200}`: one RTI iteration of B1 with `N` nodes of `5 / N`.
fn horizon(c: &mut Criterion) {
    let mut group = rti_group(c, "planner/horizon");
    for nodes in [25usize, 50, 100, 200] {
        bench_rti(
            &mut group,
            &nodes.to_string(),
            &format!("planner/horizon/{nodes}"),
            move || (b1_config(), b1_layout(), nodes, 5.0 / nodes as f64),
        );
    }
    group.finish();
}

criterion::criterion_group!(
    benches,
    solve_cold,
    rti_iteration,
    rti_split,
    scaling,
    horizon
);
