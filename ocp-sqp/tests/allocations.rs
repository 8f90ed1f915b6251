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

use ocp_sqp::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Only the thread under test counts: the test harness's own threads may allocate at any
    // time (the solver runs serially, on the calling thread).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn counting() -> bool {
    COUNTING.try_with(|c| c.get()).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::SeqCst))
}

// One test function: the counter is global, and the harness runs tests in parallel threads.
#[test]
fn solves_and_ticks_allocate_nothing_after_set_up() {
    // The counter itself works.
    let (_, n) = count(|| std::hint::black_box(vec![1u8; 4]));
    assert!(n > 0, "the counting allocator sees nothing");
    for line_search in [LineSearch::Filter, LineSearch::Merit] {
        for hessian in [HessianMode::GaussNewton, HessianMode::Exact] {
            let (problem, mut settings, x0) = unicycle::build(hessian);
            settings.line_search = line_search;
            let mut solver = SqpSolver::new(problem, settings).unwrap();
            let (status, n) = count(|| {
                solver
                    .solve(0.0, &x0)
                    .map(|r| (r.status, r.iterations))
                    .unwrap()
            });
            assert_eq!(status.0, SqpStatus::Converged);
            assert!(
                status.1 > 10,
                "the solve must iterate for the test to mean anything"
            );
            assert_eq!(
                n, 0,
                "unicycle {hessian:?} {line_search:?}: {n} allocations in {} iterations",
                status.1
            );

            let (problem, settings, x0) = cartpole::build(hessian);
            let mut solver = SqpSolver::new(problem, settings).unwrap();
            let (_, n) = count(|| solver.solve(0.0, &x0).map(|r| r.iterations).unwrap());
            assert_eq!(
                n, 0,
                "cartpole {hessian:?} {line_search:?}: {n} allocations"
            );
        }
    }
    // MPC ticks: shift, one iteration, plan copy.
    let (problem, settings, x0) = unicycle::build(HessianMode::GaussNewton);
    let mut mpc = Mpc::new(
        SqpSolver::new(problem, settings).unwrap(),
        MpcSettings::default(),
    );
    let (_, n) = count(|| {
        for i in 0..20 {
            mpc.tick(0.1 * i as f64, &x0).unwrap();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 20 MPC ticks");
}
