//! A saturated barrier removes the closed-loop offset that a plain relaxed barrier's far field
//! causes (the quadrotor MPC example's two flights).

#[path = "../examples/quadrotor_mpc.rs"]
#[allow(dead_code)]
mod quadrotor_mpc;

use quadrotor_mpc::fly;

#[test]
fn saturated_barriers_remove_the_closed_loop_offset_of_plain_ones() {
    let plain = fly(None, 12.0).unwrap();
    let saturated = fly(Some(0.3), 12.0).unwrap();
    // The plain barrier's push from 1.7 m away holds the hover 0.24 m off the goal (measured
    // 0.2355 m); through the saturation its slope there is 3e-4 of what it was, and the hover
    // settles on the goal.
    assert!(plain.final_error > 0.1, "{plain:?}");
    assert!(saturated.final_error < 1e-3, "{saturated:?}");
    // Near the obstacle the saturated barrier is the plain one: both flights keep clear.
    for flight in [&plain, &saturated] {
        assert!(flight.least_clearance > 0.0, "{flight:?}");
        assert_eq!(flight.failed_ticks, 0);
    }
}
