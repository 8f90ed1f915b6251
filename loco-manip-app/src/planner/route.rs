//! A reference that routes round obstacles (a feature beyond the paper, `planner.route_reference`).
//!
//! The paper's reference is the straight line to the goal; a local planner tracking it can be
//! held at a barrier (a CBF deadlock) or trapped in the pocket between two obstacles
//! (SCENARIOS.md). The router puts one waypoint beside the first obstacle whose inflated object
//! barrier circle blocks the straight line, on the side the team can push toward (the robots
//! push only along their faces' inward normals), and keeps that side while the obstacle blocks
//! the way, so the reference does not flip between sides.

/// Picks the detour waypoint, remembering the side chosen per obstacle.
#[derive(Debug, Clone, Default)]
pub struct Router {
    /// Extra clearance added to each barrier radius for the waypoint (m).
    pub clearance_m: f64,
    sides: Vec<f64>,
}

impl Router {
    /// A router with `clearance_m` of extra room round each barrier circle.
    pub fn new(clearance_m: f64) -> Self {
        Self {
            clearance_m,
            sides: Vec::new(),
        }
    }

    /// The waypoint from `p0` to `goal` past the first blocking obstacle (`(centre, barrier
    /// radius)`), or `None` when the straight line is clear. `push_dirs` are the world unit
    /// directions the robots push in; the side is the one toward which the team's pushes align
    /// best (positive alignments summed), the shorter detour when both are within 10 %.
    pub fn route(
        &mut self,
        p0: [f64; 2],
        goal: [f64; 2],
        obstacles: &[([f64; 2], f64)],
        push_dirs: &[[f64; 2]],
    ) -> Option<[f64; 2]> {
        self.sides.resize(obstacles.len(), 0.0);
        let d = [goal[0] - p0[0], goal[1] - p0[1]];
        let len = d[0].hypot(d[1]);
        if len < 1e-9 {
            return None;
        }
        let u = [d[0] / len, d[1] / len];
        let left = [-u[1], u[0]];
        // Every obstacle whose inflated circle crosses the straight line; the detour passes
        // all of them on one side (two close obstacles are one wall, not a gap).
        let mut first: Option<(usize, f64)> = None;
        let (mut reach_left, mut reach_right) = (f64::NEG_INFINITY, f64::INFINITY);
        for (j, (o, r)) in obstacles.iter().enumerate() {
            let rel = [o[0] - p0[0], o[1] - p0[1]];
            let along = rel[0] * u[0] + rel[1] * u[1];
            let lateral = rel[0] * left[0] + rel[1] * left[1];
            let r = r + self.clearance_m;
            let blocks = along > 0.0 && along < len && lateral.abs() < r;
            if !blocks {
                self.sides[j] = 0.0;
                continue;
            }
            reach_left = reach_left.max(lateral + r);
            reach_right = reach_right.min(lateral - r);
            if first.is_none_or(|(_, a)| along < a) {
                first = Some((j, along));
            }
        }
        let (j, along) = first?;
        let waypoint = |side: f64| {
            let off = if side > 0.0 { reach_left } else { reach_right };
            [
                p0[0] + u[0] * along + left[0] * off,
                p0[1] + u[1] * along + left[1] * off,
            ]
        };
        if self.sides[j] == 0.0 {
            let score = |side: f64| {
                let w = waypoint(side);
                let (dx, dy) = (w[0] - p0[0], w[1] - p0[1]);
                let n = dx.hypot(dy).max(1e-9);
                // The team's combined push toward the detour: the positive alignments summed.
                let push: f64 = push_dirs
                    .iter()
                    .map(|p| ((p[0] * dx + p[1] * dy) / n).max(0.0))
                    .sum();
                let path = n + (goal[0] - w[0]).hypot(goal[1] - w[1]);
                (push, path)
            };
            let (pl, ll) = score(1.0);
            let (pr, lr) = score(-1.0);
            // The side the team pushes toward better; the shorter detour when within 10 %.
            self.sides[j] = if (pl - pr).abs() <= 0.1 * pl.max(pr) {
                if ll <= lr {
                    1.0
                } else {
                    -1.0
                }
            } else if pl > pr {
                1.0
            } else {
                -1.0
            };
        }
        Some(waypoint(self.sides[j]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: f64 = std::f64::consts::FRAC_1_SQRT_2;

    #[test]
    fn a_clear_line_needs_no_waypoint() {
        let mut r = Router::new(0.3);
        let w = r.route([0.0, 0.0], [5.0, 0.0], &[([2.5, 2.0], 1.0)], &[[1.0, 0.0]]);
        assert_eq!(w, None);
    }

    #[test]
    fn the_waypoint_passes_beside_the_obstacle_on_the_pushable_side() {
        // Obstacle on the line; the team pushes along +x and toward +y only: go left (+y).
        let mut r = Router::new(0.3);
        let obs = [([2.5, 0.1], 1.0)];
        let w = r
            .route([0.0, 0.0], [5.0, 0.0], &obs, &[[1.0, 0.0], [0.0, 1.0]])
            .unwrap();
        assert!((w[0] - 2.5).abs() < 1e-12);
        assert!((w[1] - (0.1 + 1.3)).abs() < 1e-12, "{w:?}");
        // A team that pushes toward -y goes right.
        let mut r = Router::new(0.3);
        let w = r
            .route([0.0, 0.0], [5.0, 0.0], &obs, &[[1.0, 0.0], [0.0, -1.0]])
            .unwrap();
        assert!((w[1] - (0.1 - 1.3)).abs() < 1e-12, "{w:?}");
    }

    #[test]
    fn the_side_is_kept_while_the_obstacle_blocks() {
        let mut r = Router::new(0.3);
        let obs = [([2.5, 0.0], 1.0)];
        let left = r
            .route([0.0, 0.0], [5.0, 0.0], &obs, &[[1.0, 0.0], [0.0, 1.0]])
            .unwrap();
        // Now the team would prefer the right side, but the choice holds.
        let again = r
            .route([0.2, 0.1], [5.0, 0.0], &obs, &[[1.0, 0.0], [0.0, -1.0]])
            .unwrap();
        assert!(left[1] > 0.0 && again[1] > 0.0, "{left:?} {again:?}");
    }

    #[test]
    fn a_wall_of_two_obstacles_is_passed_as_one() {
        // Fig. 6: obstacles at (3, 2) and (2, 3), from the origin to (5, 5).
        let obs = [([3.0, 2.0], 0.754), ([2.0, 3.0], 0.754)];
        let mut r = Router::new(0.3);
        let up_left = [-S, S];
        let w = r
            .route([0.0, 0.0], [5.0, 5.0], &obs, &[[S, S], up_left])
            .unwrap();
        // Beyond the far edge of (2, 3)'s circle, seen from the diagonal.
        let lateral = (w[1] - w[0]) * S;
        assert!(lateral > S + 0.754 + 0.3 - 1e-9, "{w:?}");
        let mut r = Router::new(0.3);
        let w = r
            .route([0.0, 0.0], [5.0, 5.0], &obs, &[[S, S], [S, -S]])
            .unwrap();
        assert!((w[1] - w[0]) * S < -(S + 0.754 + 0.3) + 1e-9, "{w:?}");
    }
}
