//! Compliant, frictionless push-back between a footprint rectangle and an obstacle circle
//! (SPEC 5): a collision is counted and visible in the trajectory, never hidden.
//!
//! Force along the contact normal `n` (from the circle into the rectangle) at the contact
//! point: `max(0, k d + c d_dot) n`, with `d` the penetration depth and `d_dot` its rate from
//! the relative normal velocity (unilateral: the damper never pulls).

use super::body::{AppliedForce, ObjectBody};
use super::geometry::{rect_circle_contact, Rect};
use super::obstacles::Obstacle;

/// Spring and damper of the push-back contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSettings {
    /// Normal stiffness `k` (N/m); default 5e4: an 8 kg box hitting a fixed obstacle at 1 m/s
    /// penetrates about 1.2 cm.
    pub stiffness_n_per_m: f64,
    /// Normal damping `c` (N s/m); default 500 (damping ratio about 0.4 for 8 kg; explicit
    /// and stable at a 1 ms step down to well below 1 kg).
    pub damping_ns_per_m: f64,
}

impl Default for ContactSettings {
    fn default() -> Self {
        ContactSettings {
            stiffness_n_per_m: 5e4,
            damping_ns_per_m: 500.0,
        }
    }
}

/// A penetrating contact and the force it exerts on the rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForce {
    /// Penetration depth (m, positive).
    pub depth: f64,
    /// Unit world normal from the circle into the rectangle (the push direction).
    pub normal: [f64; 2],
    /// World point where the force acts (the rectangle's boundary point nearest the circle).
    pub point_world: [f64; 2],
    /// Force on the rectangle (world, N); zero when the damper would pull.
    pub force_world: [f64; 2],
}

impl ContactForce {
    /// The force as an [`AppliedForce`] on a body whose reference point is at pose `q`.
    pub fn applied_on(&self, q: [f64; 3]) -> AppliedForce {
        let (s, c) = q[2].sin_cos();
        let dx = self.point_world[0] - q[0];
        let dy = self.point_world[1] - q[1];
        AppliedForce {
            point_body: [c * dx + s * dy, -s * dx + c * dy],
            force_world: self.force_world,
        }
    }

    /// The force's wrench (world force, moment) about the world point `about`.
    pub fn wrench_about(&self, about: [f64; 2]) -> [f64; 3] {
        let r = [
            self.point_world[0] - about[0],
            self.point_world[1] - about[1],
        ];
        let f = self.force_world;
        [f[0], f[1], r[0] * f[1] - r[1] * f[0]]
    }
}

/// The push-back on a rectangle moving with world twist `[vx, vy, omega]` of its centre from a
/// circle at `centre` with `radius` moving at `circle_velocity`; `None` unless they overlap.
pub fn circle_push_back(
    rect: &Rect,
    rect_twist: [f64; 3],
    centre: [f64; 2],
    radius: f64,
    circle_velocity: [f64; 2],
    settings: &ContactSettings,
) -> Option<ContactForce> {
    let k = rect_circle_contact(rect, centre, radius)?;
    let r = [k.point[0] - rect.centre[0], k.point[1] - rect.centre[1]];
    let v_point = [
        rect_twist[0] - rect_twist[2] * r[1],
        rect_twist[1] + rect_twist[2] * r[0],
    ];
    // The depth grows when the rectangle moves against n relative to the circle.
    let depth_rate = -((v_point[0] - circle_velocity[0]) * k.normal[0]
        + (v_point[1] - circle_velocity[1]) * k.normal[1]);
    let magnitude =
        (settings.stiffness_n_per_m * k.depth + settings.damping_ns_per_m * depth_rate).max(0.0);
    Some(ContactForce {
        depth: k.depth,
        normal: k.normal,
        point_world: k.point,
        force_world: [magnitude * k.normal[0], magnitude * k.normal[1]],
    })
}

/// The push-back of `obstacle` at time `t` on the object's footprint.
pub fn object_obstacle_push_back(
    body: &ObjectBody,
    obstacle: &Obstacle,
    t: f64,
    settings: &ContactSettings,
) -> Option<ContactForce> {
    let (centre, velocity) = obstacle.state(t);
    circle_push_back(
        &body.footprint(),
        body.qdot(),
        centre,
        obstacle.radius_m,
        velocity,
        settings,
    )
}

/// Penetration depth of a circle into a (kinematic) footprint, e.g. a robot's: zero when
/// apart.
pub fn penetration_depth(rect: &Rect, centre: [f64; 2], radius: f64) -> f64 {
    rect_circle_contact(rect, centre, radius).map_or(0.0, |k| k.depth)
}
