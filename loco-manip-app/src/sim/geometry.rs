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

    /// The four corners in the world frame, counter-clockwise from `(+x, +y)` of the rectangle.
    pub fn vertices(&self) -> [[f64; 2]; 4] {
        let [hx, hy] = self.half;
        [
            self.to_world([hx, hy]),
            self.to_world([-hx, hy]),
            self.to_world([-hx, -hy]),
            self.to_world([hx, -hy]),
        ]
    }

    /// The rectangle's own unit x and y axes in the world frame.
    pub fn axes(&self) -> [[f64; 2]; 2] {
        let (s, c) = self.yaw.sin_cos();
        [[c, s], [-s, c]]
    }

    /// Whether a world point lies inside or on the boundary.
    pub fn contains(&self, world: [f64; 2]) -> bool {
        let l = self.to_local(world);
        l[0].abs() <= self.half[0] && l[1].abs() <= self.half[1]
    }

    /// Interval `[min, max]` of the rectangle projected onto the unit world direction `axis`.
    fn projection(&self, axis: [f64; 2]) -> (f64, f64) {
        let [ex, ey] = self.axes();
        let mid = self.centre[0] * axis[0] + self.centre[1] * axis[1];
        let reach = self.half[0] * (ex[0] * axis[0] + ex[1] * axis[1]).abs()
            + self.half[1] * (ey[0] * axis[0] + ey[1] * axis[1]).abs();
        (mid - reach, mid + reach)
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

/// Exact signed distance between two rectangles.
///
/// Separated: the Euclidean distance between them, the smallest vertex-to-rectangle distance
/// either way (two disjoint convex polygons have a closest pair with a vertex in it).
/// Overlapping: minus the penetration depth, the shortest translation that separates them,
/// found by separating axes (for two convex polygons the minimum over their edge normals).
/// Touching gives zero.
pub fn rect_rect_signed_distance(a: &Rect, b: &Rect) -> f64 {
    let mut min_overlap = f64::INFINITY;
    for axis in a.axes().into_iter().chain(b.axes()) {
        let (amin, amax) = a.projection(axis);
        let (bmin, bmax) = b.projection(axis);
        let overlap = (amax - bmin).min(bmax - amin);
        min_overlap = min_overlap.min(overlap);
    }
    if min_overlap >= 0.0 {
        return -min_overlap;
    }
    let mut d = f64::INFINITY;
    for v in a.vertices() {
        d = d.min(point_rect_signed_distance(b, v).0);
    }
    for v in b.vertices() {
        d = d.min(point_rect_signed_distance(a, v).0);
    }
    d
}

/// The overlap of two rectangles, `None` when they do not overlap: the penetration depth and
/// the unit separating direction (the axis of least overlap, pointing from `b` toward `a`:
/// translating `a` by `depth * normal` separates them).
pub fn rect_rect_penetration(a: &Rect, b: &Rect) -> Option<(f64, [f64; 2])> {
    let mut best = (f64::INFINITY, [0.0; 2]);
    for axis in a.axes().into_iter().chain(b.axes()) {
        let (amin, amax) = a.projection(axis);
        let (bmin, bmax) = b.projection(axis);
        let overlap = (amax - bmin).min(bmax - amin);
        if overlap <= 0.0 {
            return None;
        }
        if overlap < best.0 {
            let d = [a.centre[0] - b.centre[0], a.centre[1] - b.centre[1]];
            let sign = if d[0] * axis[0] + d[1] * axis[1] >= 0.0 {
                1.0
            } else {
                -1.0
            };
            best = (overlap, [sign * axis[0], sign * axis[1]]);
        }
    }
    Some(best)
}

/// A penetrating contact between a rectangle and a circle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Penetration depth (m, positive): minus the signed distance.
    pub depth: f64,
    /// Unit world direction from the circle into the rectangle: translating the rectangle by
    /// `depth * normal` separates the two (it is the direction the rectangle is pushed).
    pub normal: [f64; 2],
    /// World point where the push acts: the rectangle's boundary point nearest the circle's
    /// centre.
    pub point: [f64; 2],
}

/// The contact between a rectangle and a circle of `radius` at `centre`, `None` unless they
/// overlap (signed distance below zero).
///
/// Circle centre outside the rectangle: the normal points from the centre to the nearest
/// boundary point. Centre inside: the normal is the inward normal of the nearest face (the
/// rectangle is pushed so that face passes the centre), and the depth is the radius plus the
/// centre's distance to that face.
pub fn rect_circle_contact(rect: &Rect, centre: [f64; 2], radius: f64) -> Option<Contact> {
    let (sd, closest) = point_rect_signed_distance(rect, centre);
    let depth = radius - sd;
    if depth <= 0.0 {
        return None;
    }
    let dx = closest[0] - centre[0];
    let dy = closest[1] - centre[1];
    let dist = dx.hypot(dy);
    let normal = if sd > 0.0 && dist > 1e-12 {
        [dx / dist, dy / dist]
    } else {
        // On or inside the boundary: minus the outward normal of the nearest face.
        let l = rect.to_local(centre);
        let qx = l[0].abs() - rect.half[0];
        let qy = l[1].abs() - rect.half[1];
        let [ex, ey] = rect.axes();
        if qx > qy {
            let s = -(1.0f64).copysign(l[0]);
            [s * ex[0], s * ex[1]]
        } else {
            let s = -(1.0f64).copysign(l[1]);
            [s * ey[0], s * ey[1]]
        }
    };
    Some(Contact {
        depth,
        normal,
        point: closest,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// Corners computed independently of `Rect::to_world`, counter-clockwise.
    fn corners(r: &Rect) -> [[f64; 2]; 4] {
        let (c, s) = (r.yaw.cos(), r.yaw.sin());
        let mut out = [[0.0; 2]; 4];
        for (k, (sx, sy)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .into_iter()
            .enumerate()
        {
            let (x, y) = (sx * r.half[0], sy * r.half[1]);
            out[k] = [r.centre[0] + c * x - s * y, r.centre[1] + s * x + c * y];
        }
        out
    }

    fn inside(r: &Rect, p: [f64; 2]) -> bool {
        let v = corners(r);
        (0..4).all(|i| {
            let a = v[i];
            let b = v[(i + 1) % 4];
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0
        })
    }

    /// Boundary point at arc parameter `u` in [0, 4) (one unit per edge).
    fn boundary(r: &Rect, u: f64) -> [f64; 2] {
        let v = corners(r);
        let u = u.rem_euclid(4.0);
        let i = (u.floor() as usize).min(3);
        let f = u - i as f64;
        let a = v[i];
        let b = v[(i + 1) % 4];
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    /// Distance from a point to a rectangle's boundary by sampling, refined around the best
    /// sample.
    fn brute_boundary_distance(r: &Rect, p: [f64; 2]) -> f64 {
        let n = 800;
        let (mut best, mut bu) = (f64::INFINITY, 0.0);
        for k in 0..n {
            let u = 4.0 * k as f64 / n as f64;
            let d = dist(boundary(r, u), p);
            if d < best {
                best = d;
                bu = u;
            }
        }
        let h = 4.0 / n as f64;
        for k in 0..=400 {
            let u = bu - h + 2.0 * h * k as f64 / 400.0;
            best = best.min(dist(boundary(r, u), p));
        }
        best
    }

    fn brute_point_sd(r: &Rect, p: [f64; 2]) -> f64 {
        let d = brute_boundary_distance(r, p);
        if inside(r, p) {
            -d
        } else {
            d
        }
    }

    /// Rectangle-rectangle signed distance by brute force: overlap decided by sampled boundary
    /// points inside the other; depth as the smallest support of the Minkowski difference over
    /// sampled directions; separation as the closest pair of sampled boundary points.
    fn brute_rect_rect(a: &Rect, b: &Rect) -> f64 {
        let n = 400;
        let sa: Vec<[f64; 2]> = (0..n)
            .map(|k| boundary(a, 4.0 * k as f64 / n as f64))
            .collect();
        let sb: Vec<[f64; 2]> = (0..n)
            .map(|k| boundary(b, 4.0 * k as f64 / n as f64))
            .collect();
        let overlap = sa.iter().any(|&p| inside(b, p)) || sb.iter().any(|&p| inside(a, p));
        if overlap {
            let support = |s: &[[f64; 2]], d: [f64; 2]| {
                s.iter()
                    .map(|p| p[0] * d[0] + p[1] * d[1])
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let h = |phi: f64| {
                let d = [phi.cos(), phi.sin()];
                support(&sb, d) + support(&sa, [-d[0], -d[1]])
            };
            let m = 3600;
            let (mut best, mut bphi) = (f64::INFINITY, 0.0);
            for k in 0..m {
                let phi = std::f64::consts::TAU * k as f64 / m as f64;
                let v = h(phi);
                if v < best {
                    best = v;
                    bphi = phi;
                }
            }
            let dphi = std::f64::consts::TAU / m as f64;
            for k in 0..=200 {
                best = best.min(h(bphi - dphi + 2.0 * dphi * k as f64 / 200.0));
            }
            -best
        } else {
            let (mut best, mut bi, mut bj) = (f64::INFINITY, 0, 0);
            for (i, p) in sa.iter().enumerate() {
                for (j, q) in sb.iter().enumerate() {
                    let d = dist(*p, *q);
                    if d < best {
                        best = d;
                        bi = i;
                        bj = j;
                    }
                }
            }
            let h = 4.0 / n as f64;
            let (ua, ub) = (4.0 * bi as f64 / n as f64, 4.0 * bj as f64 / n as f64);
            for k in 0..=100 {
                let pa = boundary(a, ua - h + 2.0 * h * k as f64 / 100.0);
                for l in 0..=100 {
                    let pb = boundary(b, ub - h + 2.0 * h * l as f64 / 100.0);
                    best = best.min(dist(pa, pb));
                }
            }
            best
        }
    }

    fn random_rect(rng: &mut StdRng, spread: f64) -> Rect {
        Rect {
            centre: [
                rng.random_range(-spread..spread),
                rng.random_range(-spread..spread),
            ],
            yaw: rng.random_range(-3.2..3.2),
            half: [rng.random_range(0.05..0.6), rng.random_range(0.05..0.6)],
        }
    }

    #[test]
    fn point_rect_matches_brute_force() {
        let mut rng = StdRng::seed_from_u64(0);
        for _ in 0..200 {
            let r = random_rect(&mut rng, 0.5);
            let p = [rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)];
            let (sd, closest) = point_rect_signed_distance(&r, p);
            assert!((sd - brute_point_sd(&r, p)).abs() < 1e-3);
            assert!(brute_boundary_distance(&r, closest) < 1e-3);
            assert!((dist(closest, p) - sd.abs()).abs() < 1e-9);
        }
    }

    #[test]
    fn rect_rect_matches_brute_force() {
        let mut rng = StdRng::seed_from_u64(1);
        let (mut n_overlap, mut n_apart, mut worst) = (0, 0, 0.0f64);
        for _ in 0..150 {
            let a = random_rect(&mut rng, 0.8);
            let b = random_rect(&mut rng, 0.8);
            let exact = rect_rect_signed_distance(&a, &b);
            let brute = brute_rect_rect(&a, &b);
            worst = worst.max((exact - brute).abs());
            assert!(
                (exact - brute).abs() < 1e-3,
                "{a:?} {b:?}: exact {exact}, brute force {brute}"
            );
            // Symmetric.
            assert!((exact - rect_rect_signed_distance(&b, &a)).abs() < 1e-12);
            if exact < 0.0 {
                n_overlap += 1;
            } else {
                n_apart += 1;
            }
        }
        // Both regimes exercised.
        eprintln!(
            "rect-rect: {n_overlap} overlapping, {n_apart} apart, worst |error| {worst:.2e} m"
        );
        assert!(n_overlap > 20 && n_apart > 20, "{n_overlap} {n_apart}");
        assert!(worst < 1e-3);
    }

    #[test]
    fn rect_rect_simple_cases() {
        let a = Rect {
            centre: [0.0, 0.0],
            yaw: 0.0,
            half: [1.0, 1.0],
        };
        let mut b = a;
        b.centre = [3.0, 0.0];
        assert!((rect_rect_signed_distance(&a, &b) - 1.0).abs() < 1e-12);
        b.centre = [3.0, 3.0]; // corner to corner
        assert!((rect_rect_signed_distance(&a, &b) - 2f64.sqrt()).abs() < 1e-12);
        b.centre = [1.5, 0.2]; // overlap 0.5 along x
        assert!((rect_rect_signed_distance(&a, &b) + 0.5).abs() < 1e-12);
        b.centre = [0.0, 0.0];
        assert!((rect_rect_signed_distance(&a, &b) + 2.0).abs() < 1e-12);
    }

    #[test]
    fn rect_circle_contact_matches_brute_force() {
        let mut rng = StdRng::seed_from_u64(2);
        let (mut n_inside, mut n_outside, mut worst) = (0, 0, 0.0f64);
        for _ in 0..300 {
            let r = random_rect(&mut rng, 0.3);
            let c = [rng.random_range(-1.2..1.2), rng.random_range(-1.2..1.2)];
            let radius = rng.random_range(0.05..0.6);
            let brute = brute_point_sd(&r, c) - radius;
            assert!((rect_circle_signed_distance(&r, c, radius) - brute).abs() < 1e-3);
            match rect_circle_contact(&r, c, radius) {
                None => assert!(brute > -1e-3),
                Some(k) => {
                    assert!(brute < 1e-3);
                    assert!((k.depth + brute).abs() < 1e-3, "{} {}", k.depth, brute);
                    worst = worst.max((k.depth + brute).abs());
                    assert!((k.normal[0].hypot(k.normal[1]) - 1.0).abs() < 1e-12);
                    // The point is on the boundary and within the circle.
                    assert!(brute_boundary_distance(&r, k.point) < 1e-3);
                    assert!(dist(k.point, c) <= radius + 1e-9);
                    // Translating the rectangle by depth * normal makes them just touch.
                    let mut moved = r;
                    moved.centre[0] += k.depth * k.normal[0];
                    moved.centre[1] += k.depth * k.normal[1];
                    let after = brute_point_sd(&moved, c) - radius;
                    assert!(after.abs() < 1e-3, "after push-back {after}");
                    if inside(&r, c) {
                        n_inside += 1;
                    } else {
                        n_outside += 1;
                    }
                }
            }
        }
        eprintln!("rect-circle contacts: centre inside {n_inside}, outside {n_outside}, worst depth error {worst:.2e} m");
        assert!(n_inside > 10 && n_outside > 10, "{n_inside} {n_outside}");
    }
}
