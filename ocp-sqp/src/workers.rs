//! [`Workers`]: helper threads for the stage-wise loops of an SQP iteration (linearisation,
//! trajectory evaluation, Hessian projection).
//!
//! A general pool (rayon) wakes sleeping threads through the operating system for every
//! parallel region. On a horizon of 50 stages a region is 20-120 microseconds of work, and on
//! the 2-core machine here waking the pool cost about as much as it saved (docs/performance.md,
//! session 10). These helpers wait for work by spinning for a short while after each region
//! ([`SPIN`]) and then park; the thread that posts a region does not wait for a parked one.
//!
//! The stages of a region are claimed in blocks (shrinking as the stages run out) from a shared
//! counter by the calling thread and by every helper that is running, so the caller never waits for a helper that
//! has not started: a helper that is parked, or descheduled because the machine is busy,
//! simply takes fewer stages (a static split waited for it, and a run on a machine with one
//! busy core became four times slower than on one thread). A post that no helper has picked
//! up by the time the caller runs out of stages is withdrawn. The caller then waits only
//! for stages a helper is in the middle of.
//!
//! Each stage is computed by the same code on whichever thread, so the results are the same
//! bits as a serial loop. Posting a region allocates nothing.

use std::cell::UnsafeCell;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle helper keeps checking for work before it parks. Short: a parked helper
/// costs a region only the late start of its share (the caller begins at once and the helper
/// joins when it wakes), while a helper that spins longer takes time from other threads on a
/// busy machine. Measured on the ideal Fig. 5 closed loop (docs/performance.md, session 22):
/// with about 30 us, the same speed as with 2 ms on an idle machine, and faster than one
/// thread with another process busy on one of the two cores, where 200 us of spinning was
/// not.
pub const SPIN: Duration = Duration::from_micros(30);

const IDLE: u32 = 0;
const POSTED: u32 = 1;
const RUNNING: u32 = 2;
const DONE: u32 = 3;
const STOP: u32 = 4;
const STARTING: u32 = 5;

/// A job: a pointer to data on the posting thread's stack and the function that runs it.
#[derive(Clone, Copy)]
struct Job {
    data: *const (),
    run: unsafe fn(*const ()),
}

struct Slot {
    state: AtomicU32,
    sleeping: AtomicBool,
    panicked: AtomicBool,
    job: UnsafeCell<Option<Job>>,
}

// SAFETY: `job` is written by the posting thread before it publishes `POSTED` and read by the
// helper only after it has moved the state from `POSTED` to `RUNNING`; the posting thread does
// not touch it again until it has either withdrawn the post (`POSTED` -> `IDLE`, so the helper
// never reads it) or observed `DONE`. The data behind a job is shared under the bounds of
// `Workers::for_each`.
unsafe impl Sync for Slot {}
unsafe impl Send for Slot {}

struct Helper {
    slot: Arc<Slot>,
    thread: Option<JoinHandle<()>>,
}

/// `threads - 1` helper threads; with the calling thread, `threads` take part in each region.
pub struct Workers {
    helpers: Vec<Helper>,
}

impl std::fmt::Debug for Workers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workers")
            .field("threads", &self.threads())
            .finish()
    }
}

/// Helpers per [`Workers`] at most.
pub const MAX_HELPERS: usize = 15;

impl Workers {
    /// Starts `threads - 1` helpers (none for `threads <= 1`; at most [`MAX_HELPERS`]).
    ///
    /// # Errors
    /// When the operating system refuses a thread.
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let count = threads.saturating_sub(1).min(MAX_HELPERS);
        let mut helpers = Vec::with_capacity(count);
        for i in 1..=count {
            let slot = Arc::new(Slot {
                state: AtomicU32::new(STARTING),
                sleeping: AtomicBool::new(false),
                panicked: AtomicBool::new(false),
                job: UnsafeCell::new(None),
            });
            let theirs = Arc::clone(&slot);
            let thread = std::thread::Builder::new()
                .name(format!("ocp-sqp-worker-{i}"))
                .spawn(move || helper_loop(&theirs))?;
            // Each helper's start-up (the runtime's own per-thread set-up allocates) is part
            // of this set-up, not of the first region.
            while slot.state.load(Ordering::Acquire) == STARTING {
                std::thread::yield_now();
            }
            helpers.push(Helper {
                slot,
                thread: Some(thread),
            });
        }
        Ok(Self { helpers })
    }

    /// Threads taking part in a region (the caller included).
    pub fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Runs `f(k, &mut a[k], &mut b[k])` for every `k < a.len()` (`b` at least as long), each
    /// stage on whichever thread claims it first: the caller and the helpers that are awake.
    /// Returns when every stage is done. A panic in a stage is raised again on the caller,
    /// after every thread has left the region.
    pub fn for_each<A, B, F>(&self, a: &mut [A], b: &mut [B], f: F)
    where
        A: Send,
        B: Send,
        F: Fn(usize, &mut A, &mut B) + Sync,
    {
        self.for_each_block(a, b, |k0, a, b| {
            for (i, (x, y)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
                f(k0 + i, x, y);
            }
        });
    }

    /// Runs `f(k0, &mut a[k0..k1], &mut b[k0..k1])` over blocks of consecutive stages that
    /// together cover `0..a.len()` once (`b` at least as long; no call when `a` is empty),
    /// each block on whichever thread claims it: [`Workers::for_each`] for work that runs
    /// better a block at a time (one term over every stage of the block before the next
    /// term, say). The blocks shrink as the stages run out; with one thread, or one stage, it
    /// is one block. Panics as [`Workers::for_each`].
    pub fn for_each_block<A, B, F>(&self, a: &mut [A], b: &mut [B], f: F)
    where
        A: Send,
        B: Send,
        F: Fn(usize, &mut [A], &mut [B]) + Sync,
    {
        let n = a.len();
        let b = &mut b[..n];
        let helpers = &self.helpers[..self.helpers.len().min(n.saturating_sub(1))];
        if n == 0 {
            return;
        }
        if helpers.is_empty() {
            f(0, a, b);
            return;
        }
        let region = Region {
            next: AtomicUsize::new(0),
            n,
            threads: helpers.len() + 1,
            a: a.as_mut_ptr(),
            b: b.as_mut_ptr(),
            f: &f,
        };
        let job = Job {
            data: (&region as *const Region<'_, A, B, F>).cast(),
            run: run_region::<A, B, F>,
        };
        // Waits for (or withdraws) every post also when a stage panics on this thread: the
        // helpers hold pointers into this stack frame.
        let finish = Finish { helpers };
        for h in helpers {
            h.post(job);
        }
        // SAFETY: the region's items are claimed once each (the shared counter), and `a`, `b`
        // are not otherwise touched until every thread has left the region.
        unsafe { region.claim_all() };
        drop(finish);
    }
}

/// One region: stages `0..n`, claimed in blocks through `next`.
struct Region<'a, A, B, F> {
    next: AtomicUsize,
    n: usize,
    /// Threads that may take part (the block size shrinks with the stages left over twice
    /// this: few claims, contiguous stages, and a small last block to wait for).
    threads: usize,
    a: *mut A,
    b: *mut B,
    f: &'a F,
}

impl<A, B, F: Fn(usize, &mut [A], &mut [B])> Region<'_, A, B, F> {
    /// Claims and runs stages until none is left.
    ///
    /// # Safety
    /// `a` and `b` point to `n` items each that nothing else touches during the region except
    /// through this function.
    unsafe fn claim_all(&self) {
        let mut start = self.next.load(Ordering::Relaxed);
        loop {
            if start >= self.n {
                return;
            }
            let size = ((self.n - start) / (2 * self.threads)).max(1);
            match self.next.compare_exchange_weak(
                start,
                start + size,
                Ordering::Relaxed,
                Ordering::Relaxed,
            ) {
                Ok(_) => {
                    // SAFETY: stages `start..start + size` were claimed by this thread alone.
                    let (x, y) = unsafe {
                        (
                            std::slice::from_raw_parts_mut(self.a.add(start), size),
                            std::slice::from_raw_parts_mut(self.b.add(start), size),
                        )
                    };
                    (self.f)(start, x, y);
                    start = self.next.load(Ordering::Relaxed);
                }
                Err(now) => start = now,
            }
        }
    }
}

/// Runs a [`Region`] posted by [`Workers::for_each`] on a helper.
///
/// # Safety
/// `data` points to a live `Region<A, B, F>` whose poster waits for this helper's `DONE`.
unsafe fn run_region<A, B, F>(data: *const ())
where
    F: Fn(usize, &mut [A], &mut [B]),
{
    // SAFETY: see above.
    unsafe { (*(data as *const Region<'_, A, B, F>)).claim_all() };
}

impl Helper {
    fn post(&self, job: Job) {
        let slot = &*self.slot;
        // SAFETY: the slot is idle (the last region withdrew the post or waited for `DONE`),
        // so the helper does not read `job` until the store below publishes it.
        unsafe { *slot.job.get() = Some(job) };
        slot.state.store(POSTED, Ordering::SeqCst);
        if slot.sleeping.load(Ordering::SeqCst) {
            if let Some(t) = &self.thread {
                t.thread().unpark();
            }
        }
    }

    /// Withdraws the post if the helper has not taken it, else waits until it is done.
    fn finish(&self) {
        let slot = &*self.slot;
        if slot
            .state
            .compare_exchange(POSTED, IDLE, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
        {
            return;
        }
        let mut spins = 0u32;
        while slot.state.load(Ordering::Acquire) != DONE {
            if spins < 1 << 12 {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::yield_now();
            }
        }
        slot.state.store(IDLE, Ordering::Release);
    }
}

/// Ends a region for every helper (also while unwinding from a panic on the caller), then
/// raises a helper's panic.
struct Finish<'a> {
    helpers: &'a [Helper],
}

impl Drop for Finish<'_> {
    fn drop(&mut self) {
        for h in self.helpers {
            h.finish();
        }
        let panicked = self
            .helpers
            .iter()
            .any(|h| h.slot.panicked.swap(false, Ordering::Relaxed));
        if panicked && !std::thread::panicking() {
            resume_unwind(Box::new("a worker thread panicked"));
        }
    }
}

fn helper_loop(slot: &Slot) {
    // Touch what the loop uses once (the clock, the thread handle of the park path), then
    // report ready.
    let _ = Instant::now();
    let _ = std::thread::current();
    slot.state.store(IDLE, Ordering::Release);
    loop {
        let idle_since = Instant::now();
        let mut spins = 0u32;
        loop {
            match slot.state.load(Ordering::Acquire) {
                STOP => return,
                POSTED => {
                    if slot
                        .state
                        .compare_exchange(POSTED, RUNNING, Ordering::AcqRel, Ordering::Acquire)
                        .is_ok()
                    {
                        break;
                    }
                    // Withdrawn meanwhile: wait for the next one.
                    continue;
                }
                _ => {}
            }
            spins += 1;
            if spins % 64 != 0 || idle_since.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                slot.sleeping.store(true, Ordering::SeqCst);
                let s = slot.state.load(Ordering::SeqCst);
                if s != POSTED && s != STOP {
                    std::thread::park();
                }
                slot.sleeping.store(false, Ordering::SeqCst);
            }
        }
        // SAFETY: the post was taken (`POSTED` -> `RUNNING`), so the job is this region's.
        let job = unsafe { *slot.job.get() };
        if let Some(job) = job {
            // SAFETY: the poster keeps the job's data alive until `DONE`.
            let outcome = catch_unwind(AssertUnwindSafe(|| unsafe { (job.run)(job.data) }));
            if outcome.is_err() {
                slot.panicked.store(true, Ordering::Relaxed);
            }
        }
        slot.state.store(DONE, Ordering::Release);
    }
}

impl Drop for Workers {
    fn drop(&mut self) {
        for h in &mut self.helpers {
            h.slot.state.store(STOP, Ordering::SeqCst);
            if let Some(t) = h.thread.take() {
                t.thread().unpark();
                let _ = t.join();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_index_is_visited_once_with_its_own_items() {
        for threads in 1..=4 {
            let w = Workers::new(threads).unwrap();
            for n in [0usize, 1, 2, 3, 7, 50, 51] {
                let mut a: Vec<usize> = vec![usize::MAX; n];
                let mut b: Vec<f64> = (0..n + 2).map(|i| i as f64).collect();
                w.for_each(&mut a, &mut b, |k, x, y| {
                    assert_eq!(*x, usize::MAX, "stage {k} visited twice");
                    *x = k;
                    *y *= 2.0;
                });
                assert_eq!(a, (0..n).collect::<Vec<_>>());
                for (i, y) in b.iter().enumerate() {
                    let want = if i < n { 2.0 * i as f64 } else { i as f64 };
                    assert_eq!(*y, want);
                }
            }
        }
    }

    #[test]
    fn blocks_cover_every_stage_once_in_order_with_their_own_items() {
        for threads in 1..=4 {
            let w = Workers::new(threads).unwrap();
            for n in [0usize, 1, 2, 3, 7, 50, 51] {
                let mut a: Vec<usize> = vec![usize::MAX; n];
                let mut b: Vec<f64> = (0..n + 2).map(|i| i as f64).collect();
                let blocks = AtomicUsize::new(0);
                w.for_each_block(&mut a, &mut b, |k0, x, y| {
                    assert_eq!(x.len(), y.len());
                    assert!(!x.is_empty(), "an empty block at {k0}");
                    blocks.fetch_add(1, Ordering::Relaxed);
                    for (i, (x, y)) in x.iter_mut().zip(y.iter_mut()).enumerate() {
                        assert_eq!(*x, usize::MAX, "stage {} visited twice", k0 + i);
                        assert_eq!(
                            *y,
                            (k0 + i) as f64,
                            "block at {k0}: item {i} is not its own"
                        );
                        *x = k0 + i;
                        *y *= 2.0;
                    }
                });
                assert_eq!(a, (0..n).collect::<Vec<_>>());
                for (i, y) in b.iter().enumerate() {
                    let want = if i < n { 2.0 * i as f64 } else { i as f64 };
                    assert_eq!(*y, want);
                }
                let blocks = blocks.into_inner();
                if threads == 1 || n <= 1 {
                    assert_eq!(blocks, n.min(1), "{threads} threads, {n} stages");
                }
            }
        }
    }

    #[test]
    fn a_helper_takes_stages_when_awake() {
        // Slow stages (40 ms in all, the caller sleeping) give the helper, woken by the post,
        // time to claim some even on a busy machine.
        let w = Workers::new(2).unwrap();
        let caller = std::thread::current().id();
        let mut a = vec![false; 40];
        let mut b = vec![0u8; 40];
        w.for_each(&mut a, &mut b, |_, on_caller, _| {
            *on_caller = std::thread::current().id() == caller;
            std::thread::sleep(Duration::from_millis(1));
        });
        let by_helper = a.iter().filter(|c| !**c).count();
        assert!(by_helper > 0, "the helper took no stage of 40");
        assert!(by_helper < 40, "the caller took no stage of 40");
    }

    #[test]
    fn a_panic_in_a_stage_reaches_the_caller_and_the_workers_go_on() {
        let w = Workers::new(2).unwrap();
        let mut a = vec![0u8; 10];
        let mut b = vec![0u8; 10];
        for bad in [0, 9] {
            let r = catch_unwind(AssertUnwindSafe(|| {
                w.for_each(&mut a, &mut b, |k, _, _| {
                    std::thread::sleep(Duration::from_micros(50));
                    if k == bad {
                        panic!("stage {bad}");
                    }
                })
            }));
            assert!(r.is_err());
        }
        // The next region runs normally.
        w.for_each(&mut a, &mut b, |k, x, _| *x = k as u8);
        assert_eq!(a, (0..10).collect::<Vec<u8>>());
    }

    #[test]
    fn a_parked_helper_wakes_for_the_next_region() {
        // A post that no helper picks up is withdrawn and the caller runs every stage, so the
        // results alone would not show that the parked helper woke: the test checks that it
        // took stages. Before each region it waits until the helper has gone to sleep (its
        // `sleeping` flag, set on the way into `park`), and the region's stages are slow (40
        // of 2 ms, the caller sleeping through them) so that a woken helper has 80 ms to be
        // scheduled and claim one. On a loaded 2-core machine a wake can still come late, so
        // up to five parked regions are tried (400 ms in all); a helper that is never woken
        // by a post takes no stage in any of them and fails the test.
        let w = Workers::new(2).unwrap();
        let slot = &*w.helpers[0].slot;
        let caller = std::thread::current().id();
        let mut count = vec![0u32; 40];
        let mut on_caller = vec![true; 40];
        // A first region, after which the helper spins for `SPIN` and parks.
        w.for_each(&mut count, &mut on_caller, |_, c, _| *c += 1);
        let mut regions = 1;
        let mut by_helper = 0;
        for _ in 0..5 {
            let deadline = Instant::now() + Duration::from_secs(10);
            while !slot.sleeping.load(Ordering::SeqCst) {
                assert!(Instant::now() < deadline, "the helper never went to sleep");
                std::thread::sleep(Duration::from_millis(1));
            }
            // Past the flag and into `park` (nothing is posted, so it stays there).
            std::thread::sleep(SPIN * 100);
            w.for_each(&mut count, &mut on_caller, |_, c, here| {
                *here = std::thread::current().id() == caller;
                *c += 1;
                std::thread::sleep(Duration::from_millis(2));
            });
            regions += 1;
            // Every stage ran once in every region, on whichever thread.
            assert_eq!(count, vec![regions; 40]);
            by_helper = on_caller.iter().filter(|c| !**c).count();
            if by_helper > 0 {
                break;
            }
        }
        assert!(
            by_helper > 0,
            "the parked helper took no stage of 40 in {} regions",
            regions - 1
        );
    }
}
