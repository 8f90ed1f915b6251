//! After construction, the object simulation's step allocates nothing on the heap (SPEC 5 /
//! STYLE 4): counted through a global allocator, on the thread under test only.

use loco_manip_app::sim::body::{AppliedForce, BodySettings, ObjectBody, ObjectProperties};
use loco_manip_app::sim::contact::{object_obstacle_push_back, ContactSettings};
use loco_manip_app::sim::friction::PressureModel;
use loco_manip_app::sim::obstacles::Obstacle;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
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

#[test]
fn object_step_does_not_allocate() {
    for pressure in [
        PressureModel::Balanced,
        PressureModel::Uniform,
        PressureModel::Corners,
    ] {
        let props = ObjectProperties {
            com_offset_m: [0.05, -0.08],
            pressure,
            ..ObjectProperties::uniform_box([0.6, 0.4, 0.5], 8.0, 0.4)
        };
        let mut body = ObjectBody::new(props, [0.0; 3], BodySettings::default()).unwrap();
        let obstacle = Obstacle::fixed([0.9, 0.0], 0.3);
        let settings = ContactSettings::default();
        // Stick (small push), break away, slide and turn (large off-centre push), hit the
        // obstacle, coast to rest: every branch of the friction solve.
        let (_, n) = count(|| {
            for k in 0..3000 {
                let f = if k < 500 {
                    5.0
                } else if k < 1500 {
                    60.0
                } else {
                    0.0
                };
                let (s, c) = body.q()[2].sin_cos();
                let mut applied = [AppliedForce {
                    point_body: [-0.3, 0.1],
                    force_world: [f * c, f * s],
                }; 2];
                let contact = object_obstacle_push_back(&body, &obstacle, 0.0, &settings);
                let n = match contact {
                    Some(c) => {
                        applied[1] = c.applied_on(body.q());
                        2
                    }
                    None => 1,
                };
                body.step(1e-3, &applied[..n], [0.0; 3]);
            }
        });
        assert_eq!(n, 0, "{pressure:?}: {n} allocations in 3000 steps");
    }
}
