//! Exact signed distances between footprints: oriented rectangles and circles.

/// An oriented rectangle in the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Centre (world frame).
    pub centre: [f64; 2],
    /// Orientation (rad).
    pub yaw: f64,
    /// Half extents along the rectangle's own x and y axes.
    pub half: [f64; 2],
}

impl Rect {
    /// A point given in the rectangle's frame, expressed in the world frame.
    pub fn to_world(&self, local: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [
            self.centre[0] + c * local[0] - s * local[1],
            self.centre[1] + s * local[0] + c * local[1],
        ]
    }

    /// A world point expressed in the rectangle's frame.
    pub fn to_local(&self, world: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let dx = world[0] - self.centre[0];
        let dy = world[1] - self.centre[1];
        [c * dx + s * dy, -s * dx + c * dy]
    }
}

/// Signed distance from a point to the rectangle (negative inside), with the closest boundary
/// point in the world frame.
pub fn point_rect_signed_distance(rect: &Rect, point: [f64; 2]) -> (f64, [f64; 2]) {
    let l = rect.to_local(point);
    let qx = l[0].abs() - rect.half[0];
    let qy = l[1].abs() - rect.half[1];
    if qx > 0.0 || qy > 0.0 {
        let cx = l[0].clamp(-rect.half[0], rect.half[0]);
        let cy = l[1].clamp(-rect.half[1], rect.half[1]);
        let d = qx.max(0.0).hypot(qy.max(0.0));
        (d, rect.to_world([cx, cy]))
    } else {
        // Inside: the nearest face is the one with the largest (least negative) q.
        let closest = if qx > qy {
            [rect.half[0].copysign(l[0]), l[1]]
        } else {
            [l[0], rect.half[1].copysign(l[1])]
        };
        (qx.max(qy), rect.to_world(closest))
    }
}

/// Signed distance between a rectangle and a circle of `radius` at `centre` (negative when they
/// overlap: minus the penetration depth).
pub fn rect_circle_signed_distance(rect: &Rect, centre: [f64; 2], radius: f64) -> f64 {
    point_rect_signed_distance(rect, centre).0 - radius
}
