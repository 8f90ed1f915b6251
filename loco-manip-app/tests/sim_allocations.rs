//! After construction, the object simulation's step allocates nothing on the heap (SPEC 5 /
//! STYLE 4): counted through a global allocator, on the thread under test only.

use loco_manip_app::sim::body::{AppliedForce, BodySettings, ObjectBody, ObjectProperties};
use loco_manip_app::sim::contact::{object_obstacle_push_back, ContactSettings};
use loco_manip_app::sim::friction::PressureModel;
use loco_manip_app::sim::obstacles::Obstacle;
use ocp_core::alloc_count::{count_allocations, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn object_step_does_not_allocate() {
    // The counter counts on this thread (else every check below would pass vacuously).
    let (_, seen) = count_allocations(|| std::hint::black_box(vec![1u8; 4]));
    assert!(seen >= 1, "the allocation counter saw nothing");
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
        let mut contact_steps = 0;
        let (_, n) = count_allocations(|| {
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
                        contact_steps += 1;
                        2
                    }
                    None => 1,
                };
                body.step(1e-3, &applied[..n], [0.0; 3]);
            }
        });
        assert_eq!(n, 0, "{pressure:?}: {n} allocations in 3000 steps");
        assert!(
            contact_steps > 0,
            "{pressure:?}: the box never reached the obstacle"
        );
        assert_eq!(
            body.qdot(),
            [0.0; 3],
            "{pressure:?}: the box did not come to rest"
        );
    }
}
