//! Obstacles: static or moving circles on scripted paths (SPEC 5).

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

use super::SimError;

/// How an obstacle moves, the `motion` key of a scenario's `[[obstacles]]` table.
///
/// TOML spellings: `"static"`, `{ sinusoid = { amplitude_m = [0.0, 2.0], period_s = 10.0 } }`,
/// `{ waypoints = { points = [[0, 0], [1, 1]], speed_mps = 0.5, loop = true } }`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum ObstacleMotion {
    /// Stands at its start position.
    #[default]
    Static,
    /// `position(t) = start + amplitude * sin(2 pi t / period)`.
    Sinusoid {
        /// Amplitude along world x and y (m).
        #[serde(deserialize_with = "crate::scenario::exact::array")]
        amplitude_m: [f64; 2],
        /// Period (s), positive.
        period_s: f64,
    },
    /// From the start position through `points` in order at constant speed; without `looped`
    /// it stops at the last point, with it it returns to the start and repeats.
    Waypoints {
        /// The points to visit after the start (world, m).
        #[serde(deserialize_with = "crate::scenario::exact::list")]
        points: Vec<[f64; 2]>,
        /// Speed along the path (m/s), non-negative.
        speed_mps: f64,
        /// Return to the start after the last point and repeat (`loop` in TOML).
        #[serde(rename = "loop", default)]
        looped: bool,
    },
}

/// A cylindrical obstacle: a circle in the plane on a scripted path.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Position at `t = 0` (world, m).
    pub start: [f64; 2],
    /// Physical radius (m).
    pub radius_m: f64,
    /// How it moves.
    pub motion: ObstacleMotion,
}

impl Obstacle {
    /// A static obstacle.
    pub fn fixed(start: [f64; 2], radius_m: f64) -> Obstacle {
        Obstacle {
            start,
            radius_m,
            motion: ObstacleMotion::Static,
        }
    }

    /// Checks that every number is finite, the radius and a sinusoid's period positive and a
    /// waypoint speed non-negative.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the offending field.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &'static str, reason: &str| {
            Err(SimError::Invalid {
                key,
                reason: reason.to_string(),
            })
        };
        if !(self.start[0].is_finite() && self.start[1].is_finite()) {
            return bad("position", "must be finite");
        }
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) {
            return bad("radius_m", "must be finite and positive");
        }
        match &self.motion {
            ObstacleMotion::Static => {}
            ObstacleMotion::Sinusoid {
                amplitude_m,
                period_s,
            } => {
                if !amplitude_m.iter().all(|a| a.is_finite()) {
                    return bad("motion.sinusoid.amplitude_m", "must be finite");
                }
                if !(period_s.is_finite() && *period_s > 0.0) {
                    return bad("motion.sinusoid.period_s", "must be finite and positive");
                }
            }
            ObstacleMotion::Waypoints {
                points, speed_mps, ..
            } => {
                if !points.iter().flatten().all(|a| a.is_finite()) {
                    return bad("motion.waypoints.points", "must be finite");
                }
                if !(speed_mps.is_finite() && *speed_mps >= 0.0) {
                    return bad(
                        "motion.waypoints.speed_mps",
                        "must be finite and non-negative",
                    );
                }
            }
        }
        Ok(())
    }

    /// Centre at time `t` (s); before `t = 0` a waypoint obstacle waits at its start.
    pub fn position(&self, t: f64) -> [f64; 2] {
        self.state(t).0
    }

    /// Velocity at time `t` (s): the exact derivative of [`Obstacle::position`] (at a waypoint
    /// corner, that of the segment being entered; zero once a non-looped path has ended).
    pub fn velocity(&self, t: f64) -> [f64; 2] {
        self.state(t).1
    }

    /// Position and velocity at time `t`.
    pub fn state(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        let s0 = self.start;
        match &self.motion {
            ObstacleMotion::Static => (s0, [0.0, 0.0]),
            ObstacleMotion::Sinusoid {
                amplitude_m: a,
                period_s,
            } => {
                let w = TAU / period_s;
                let (sn, cs) = (w * t).sin_cos();
                (
                    [s0[0] + a[0] * sn, s0[1] + a[1] * sn],
                    [a[0] * w * cs, a[1] * w * cs],
                )
            }
            ObstacleMotion::Waypoints {
                points,
                speed_mps,
                looped,
            } => waypoint_state(s0, points, *speed_mps, *looped, t),
        }
    }
}

/// Segment `k` of the path start -> points[0] -> ... (-> start when looped).
fn segment(start: [f64; 2], points: &[[f64; 2]], looped: bool, k: usize) -> ([f64; 2], [f64; 2]) {
    let node = |i: usize| if i == 0 { start } else { points[i - 1] };
    let n = points.len();
    let a = node(k);
    let b = if k < n {
        node(k + 1)
    } else {
        debug_assert!(looped);
        start
    };
    (a, b)
}

fn waypoint_state(
    start: [f64; 2],
    points: &[[f64; 2]],
    speed: f64,
    looped: bool,
    t: f64,
) -> ([f64; 2], [f64; 2]) {
    let n_seg = if looped {
        points.len() + 1
    } else {
        points.len()
    };
    let seg_len = |k: usize| {
        let (a, b) = segment(start, points, looped, k);
        (b[0] - a[0]).hypot(b[1] - a[1])
    };
    let total: f64 = (0..n_seg).map(seg_len).sum();
    if points.is_empty() || total <= 0.0 || speed <= 0.0 || t <= 0.0 {
        return (start, [0.0, 0.0]);
    }
    let mut s = speed * t;
    if looped {
        s = s.rem_euclid(total);
    } else if s >= total {
        return (*points.last().unwrap(), [0.0, 0.0]);
    }
    for k in 0..n_seg {
        let len = seg_len(k);
        if len <= 0.0 {
            continue;
        }
        if s < len || k + 1 == n_seg {
            let (a, b) = segment(start, points, looped, k);
            let f = (s / len).min(1.0);
            let u = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
            return (
                [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])],
                [speed * u[0], speed * u[1]],
            );
        }
        s -= len;
    }
    (start, [0.0, 0.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
        (a[0] - b[0]).abs() < tol && (a[1] - b[1]).abs() < tol
    }

    /// Central difference of the position.
    fn fd_velocity(o: &Obstacle, t: f64) -> [f64; 2] {
        let h = 1e-6;
        let (p, m) = (o.position(t + h), o.position(t - h));
        [(p[0] - m[0]) / (2.0 * h), (p[1] - m[1]) / (2.0 * h)]
    }

    #[test]
    fn static_obstacle_stays() {
        let o = Obstacle::fixed([1.0, 2.0], 0.5);
        assert_eq!(o.position(7.0), [1.0, 2.0]);
        assert_eq!(o.velocity(7.0), [0.0, 0.0]);
        o.validate().unwrap();
    }

    #[test]
    fn sinusoid_position_and_derivative() {
        let o = Obstacle {
            start: [1.0, -1.0],
            radius_m: 0.3,
            motion: ObstacleMotion::Sinusoid {
                amplitude_m: [0.5, 2.0],
                period_s: 4.0,
            },
        };
        assert!(close(o.position(0.0), [1.0, -1.0], 1e-12));
        assert!(close(o.position(1.0), [1.5, 1.0], 1e-12)); // quarter period: full amplitude
        assert!(close(o.position(2.0), [1.0, -1.0], 1e-12));
        assert!(close(o.position(3.0), [0.5, -3.0], 1e-12));
        for k in 0..40 {
            let t = 0.173 * k as f64;
            assert!(close(o.velocity(t), fd_velocity(&o, t), 1e-6));
        }
        let w = TAU / 4.0;
        assert!(close(o.velocity(0.0), [0.5 * w, 2.0 * w], 1e-12));
    }

    #[test]
    fn waypoints_open_path_stops_at_the_end() {
        let o = Obstacle {
            start: [0.0, 0.0],
            radius_m: 0.3,
            motion: ObstacleMotion::Waypoints {
                points: vec![[2.0, 0.0], [2.0, 1.0]],
                speed_mps: 0.5,
                looped: false,
            },
        };
        assert!(close(o.position(0.0), [0.0, 0.0], 1e-12));
        assert!(close(o.position(-1.0), [0.0, 0.0], 1e-12));
        assert!(close(o.position(2.0), [1.0, 0.0], 1e-12));
        assert!(close(o.velocity(2.0), [0.5, 0.0], 1e-12));
        assert!(close(o.position(5.0), [2.0, 0.5], 1e-12));
        assert!(close(o.velocity(5.0), [0.0, 0.5], 1e-12));
        // Path length 3 m at 0.5 m/s: done at t = 6 s.
        assert!(close(o.position(6.0), [2.0, 1.0], 1e-12));
        assert!(close(o.position(60.0), [2.0, 1.0], 1e-12));
        assert_eq!(o.velocity(60.0), [0.0, 0.0]);
        for t in [0.7, 3.3, 4.9, 5.5] {
            assert!(close(o.velocity(t), fd_velocity(&o, t), 1e-6));
        }
    }

    #[test]
    fn waypoints_loop_returns_to_start_and_repeats() {
        let o = Obstacle {
            start: [0.0, 0.0],
            radius_m: 0.3,
            motion: ObstacleMotion::Waypoints {
                points: vec![[3.0, 0.0], [3.0, 4.0]],
                speed_mps: 1.0,
                looped: true,
            },
        };
        // Loop length 3 + 4 + 5 = 12 m.
        assert!(close(o.position(3.0), [3.0, 0.0], 1e-12));
        assert!(close(o.position(5.0), [3.0, 2.0], 1e-12));
        assert!(close(o.position(9.5), [1.5, 2.0], 1e-12)); // half way back along the diagonal
        assert!(close(o.velocity(9.5), [-0.6, -0.8], 1e-12));
        assert!(close(o.position(12.0), [0.0, 0.0], 1e-9));
        assert!(close(o.position(12.0 + 5.0), [3.0, 2.0], 1e-9));
        for t in [0.4, 4.1, 10.2, 13.0, 25.7] {
            assert!(close(o.velocity(t), fd_velocity(&o, t), 1e-6));
        }
    }

    #[test]
    fn parses_the_scenario_spellings() {
        #[derive(Deserialize)]
        struct T {
            motion: ObstacleMotion,
        }
        let s: T = toml::from_str(r#"motion = "static""#).unwrap();
        assert_eq!(s.motion, ObstacleMotion::Static);
        let s: T = toml::from_str(
            r#"motion = { sinusoid = { amplitude_m = [0.0, 2.0], period_s = 10.0 } }"#,
        )
        .unwrap();
        assert_eq!(
            s.motion,
            ObstacleMotion::Sinusoid {
                amplitude_m: [0.0, 2.0],
                period_s: 10.0
            }
        );
        let s: T = toml::from_str(
            r#"motion = { waypoints = { points = [[0,0],[1,1]], speed_mps = 0.5, loop = true } }"#,
        )
        .unwrap();
        assert_eq!(
            s.motion,
            ObstacleMotion::Waypoints {
                points: vec![[0.0, 0.0], [1.0, 1.0]],
                speed_mps: 0.5,
                looped: true
            }
        );
        assert!(toml::from_str::<T>(
            r#"motion = { sinusoid = { amplitude = [0.0, 2.0], period_s = 10.0 } }"#
        )
        .is_err());
    }

    #[test]
    fn validation_names_the_key() {
        let mut o = Obstacle::fixed([0.0, 0.0], -1.0);
        assert!(matches!(
            o.validate(),
            Err(SimError::Invalid {
                key: "radius_m",
                ..
            })
        ));
        o.radius_m = 1.0;
        o.motion = ObstacleMotion::Sinusoid {
            amplitude_m: [1.0, 0.0],
            period_s: 0.0,
        };
        assert!(o.validate().is_err());
    }
}
