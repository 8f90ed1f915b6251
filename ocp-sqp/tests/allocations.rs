//! After set-up, SQP iterations and MPC ticks allocate nothing on the heap: counted through a
//! global allocator.
// Both examples load the same SVG helper module.
#![allow(clippy::duplicate_mod)]

#[path = "../examples/cartpole.rs"]
#[allow(dead_code)]
mod cartpole;
#[path = "../examples/unicycle.rs"]
#[allow(dead_code)]
mod unicycle;

use ocp_core::alloc_count::{count_allocations, count_allocations_all_threads, CountingAllocator};
use ocp_core::OcpProblem;
use ocp_sqp::*;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Solves `problem` from `x0` after set-up and asserts that the solve converged after more than
/// ten iterations (a solve that stopped at its first would allocate nothing too; measured 51-92)
/// and allocated nothing.
fn assert_converged_without_allocating(
    what: &str,
    problem: OcpProblem,
    settings: SqpSettings,
    x0: &[f64],
) {
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    let ((status, iterations), n) = count_allocations(|| {
        solver
            .solve(0.0, x0)
            .map(|r| (r.status, r.iterations))
            .unwrap()
    });
    assert_eq!(status, SqpStatus::Converged, "{what}: {status:?}");
    assert!(
        iterations > 10,
        "{what}: {iterations} iterations, too few for the test to mean anything"
    );
    assert_eq!(n, 0, "{what}: {n} allocations in {iterations} iterations");
}

// One test function: the counter is global, and the harness runs tests in parallel threads.
#[test]
fn solves_and_ticks_allocate_nothing_after_set_up() {
    // The counter itself works.
    let (_, n) = count_allocations(|| std::hint::black_box(vec![1u8; 4]));
    assert!(n > 0, "the counting allocator sees nothing");
    for line_search in [LineSearch::Filter, LineSearch::Merit] {
        for hessian in [
            HessianMode::GaussNewton,
            HessianMode::Exact,
            HessianMode::ExactObjective,
        ] {
            let (problem, mut settings, x0) = unicycle::build(hessian);
            settings.line_search = line_search;
            assert_converged_without_allocating(
                &format!("unicycle {hessian:?} {line_search:?}"),
                problem,
                settings,
                &x0,
            );
        }
    }
    // The cart-pole with its own (filter) line search: the merit search does not converge on
    // it (measured: 200 iterations for Gauss-Newton, a failed line search for Exact).
    for hessian in [
        HessianMode::GaussNewton,
        HessianMode::Exact,
        HessianMode::ExactObjective,
    ] {
        let (problem, settings, x0) = cartpole::build(hessian);
        assert_converged_without_allocating(
            &format!("cartpole {hessian:?}"),
            problem,
            settings,
            &x0,
        );
    }
    // Profiling the terms: the first profiled solve makes the report's list, later ones only
    // overwrite its durations.
    let (problem, mut settings, x0) = unicycle::build(HessianMode::GaussNewton);
    settings.profile_terms = true;
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    solver.solve(0.0, &x0).unwrap();
    let (entries, n) = count_allocations(|| solver.solve(0.0, &x0).unwrap().term_times.len());
    assert!(entries > 1, "{entries} profiled terms");
    assert_eq!(n, 0, "{n} allocations in a profiled solve");
    // MPC ticks: shift, one iteration, plan copy.
    let (problem, settings, x0) = unicycle::build(HessianMode::GaussNewton);
    let mut mpc = Mpc::new(
        SqpSolver::new(problem, settings).unwrap(),
        MpcSettings::default(),
    );
    let (_, n) = count_allocations(|| {
        for i in 0..20 {
            mpc.tick(0.1 * i as f64, &x0).unwrap();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 20 MPC ticks");
    // Ticks in two phases: a preparation, then the feedback from the measured state.
    let (_, n) = count_allocations(|| {
        for i in 20..40 {
            mpc.prepare(0.1 * i as f64).unwrap();
            mpc.feedback(&x0).unwrap();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 20 two-phase MPC ticks");
    // With worker threads (every horizon split): posting a region allocates nothing either.
    // The counter sees every thread here; the second solve starts after the helper has
    // parked, so waking it is covered too.
    let (problem, mut settings, x0) = unicycle::build(HessianMode::Exact);
    settings.threads = 2;
    settings.parallel_min_nodes = 0;
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    let (xs, us) = (solver.states().to_vec(), solver.inputs().to_vec());
    for pause in [false, true] {
        if pause {
            std::thread::sleep(ocp_sqp::workers::SPIN * 3);
        }
        solver.set_initial_guess(&xs, &us).unwrap();
        let (iterations, n) =
            count_allocations_all_threads(|| solver.solve(0.0, &x0).map(|r| r.iterations).unwrap());
        assert!(iterations > 10, "{iterations} iterations");
        assert_eq!(n, 0, "unicycle on two threads: {n} allocations");
    }
}
