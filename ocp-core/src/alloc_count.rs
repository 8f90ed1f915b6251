//! A counting global allocator for tests that check "no allocation after set-up".
//!
//! Install it in a test binary and wrap the code under test:
//!
//! ```ignore
//! use ocp_core::alloc_count::{count_allocations, CountingAllocator};
//! #[global_allocator]
//! static GLOBAL: CountingAllocator = CountingAllocator;
//! let (result, allocations) = count_allocations(|| solver.solve(0.0, &x0));
//! assert_eq!(allocations, 0);
//! ```
//!
//! Only the calling thread counts, so the test harness's other threads do not disturb it
//! ([`count_allocations_all_threads`] counts every thread).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The system allocator, counting allocations and reallocations made by a thread inside
/// [`count_allocations`].
pub struct CountingAllocator;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

/// Set by [`count_allocations_all_threads`]: every thread counts.
static ALL_THREADS: AtomicBool = AtomicBool::new(false);

fn counting() -> bool {
    ALL_THREADS.load(Ordering::Relaxed) || COUNTING.try_with(|c| c.get()).unwrap_or(false)
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counter is a side
// effect only.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns its result with the number of heap allocations (and reallocations) the
/// calling thread made meanwhile. Counts only when [`CountingAllocator`] is the global
/// allocator of the binary.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    COUNTING.with(|c| c.set(true));
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let r = f();
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(false));
    (r, after - before)
}

/// [`count_allocations`] counting the allocations of every thread of the process meanwhile
/// (for code that hands work to other threads). Only meaningful while no unrelated thread
/// allocates, e.g. in a test binary with a single test function.
pub fn count_allocations_all_threads<R>(f: impl FnOnce() -> R) -> (R, usize) {
    ALL_THREADS.store(true, Ordering::SeqCst);
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let r = f();
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    ALL_THREADS.store(false, Ordering::SeqCst);
    (r, after - before)
}
