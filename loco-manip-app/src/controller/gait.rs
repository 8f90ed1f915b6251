//! Periodic gaits: which feet are in stance when (SPEC 4: trot by default, stand and walk too).
//!
//! A gait is a period, a duty factor (the stance fraction of the period) and a phase offset per
//! leg (FR, FL, RR, RL). Leg `i` is in stance while `(t / period + offset_i) mod 1 < duty`.

use serde::{Deserialize, Serialize};

use super::srb::FEET;

/// The gaits a robot can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GaitKind {
    /// All four feet on the ground.
    Stand,
    /// Diagonal pairs (FR+RL, FL+RR) alternate, half the period each.
    #[default]
    Trot,
    /// One foot in swing at a time (duty 0.75): RR, FL, RL, FR in turn.
    Walk,
}

/// A periodic contact schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Which gait.
    pub kind: GaitKind,
    /// Period (s).
    pub period_s: f64,
    /// Stance fraction of the period, in (0, 1].
    pub duty: f64,
    /// Phase offset of each leg, in [0, 1).
    pub offsets: [f64; FEET],
}

impl Gait {
    /// The gait `kind` with period `period_s`.
    pub fn new(kind: GaitKind, period_s: f64) -> Self {
        let (duty, offsets) = match kind {
            GaitKind::Stand => (1.0, [0.0; FEET]),
            GaitKind::Trot => (0.5, [0.0, 0.5, 0.5, 0.0]),
            GaitKind::Walk => (0.75, [0.0, 0.5, 0.75, 0.25]),
        };
        Self {
            kind,
            period_s,
            duty,
            offsets,
        }
    }

    /// Phase of leg `leg` at time `t`, in [0, 1).
    pub fn phase(&self, t: f64, leg: usize) -> f64 {
        (t / self.period_s + self.offsets[leg]).rem_euclid(1.0)
    }

    /// Whether leg `leg` is in stance at `t`.
    pub fn in_stance(&self, t: f64, leg: usize) -> bool {
        self.duty >= 1.0 || self.phase(t, leg) < self.duty
    }

    /// Stance flags of the four legs at `t`.
    pub fn contact(&self, t: f64) -> [bool; FEET] {
        std::array::from_fn(|leg| self.in_stance(t, leg))
    }

    /// Progress through the current swing of `leg` at `t`, in [0, 1); `None` in stance.
    pub fn swing_progress(&self, t: f64, leg: usize) -> Option<f64> {
        if self.in_stance(t, leg) {
            return None;
        }
        Some((self.phase(t, leg) - self.duty) / (1.0 - self.duty))
    }

    /// Duration of one stance (s).
    pub fn stance_time(&self) -> f64 {
        self.duty * self.period_s
    }

    /// Duration of one swing (s).
    pub fn swing_time(&self) -> f64 {
        (1.0 - self.duty) * self.period_s
    }

    /// The contact table of the MPC: stance flags at `t0 + (k + 1/2) dt`, `k = 0..out.len()`
    /// (each step's midpoint, so a switch is never sampled exactly on its edge).
    pub fn table(&self, t0: f64, dt: f64, out: &mut [[bool; FEET]]) {
        for (k, row) in out.iter_mut().enumerate() {
            *row = self.contact(t0 + (k as f64 + 0.5) * dt);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trot_alternates_diagonal_pairs() {
        let g = Gait::new(GaitKind::Trot, 0.5);
        assert_eq!(g.contact(0.1), [true, false, false, true]);
        assert_eq!(g.contact(0.3), [false, true, true, false]);
        let mut table = [[false; FEET]; 10];
        g.table(0.0, 0.05, &mut table);
        for (k, row) in table.iter().enumerate() {
            let first = k < 5;
            assert_eq!(*row, [first, !first, !first, first], "step {k}");
        }
        let p = g.swing_progress(0.375, 0).unwrap();
        assert!((p - 0.5).abs() < 1e-12);
    }

    #[test]
    fn walk_keeps_three_feet_down_and_stand_four() {
        let w = Gait::new(GaitKind::Walk, 0.8);
        for i in 0..80 {
            let c = w.contact(i as f64 * 0.01 + 0.005);
            assert_eq!(
                c.iter().filter(|s| **s).count(),
                3,
                "t = {}",
                i as f64 * 0.01
            );
        }
        let s = Gait::new(GaitKind::Stand, 0.5);
        assert_eq!(s.contact(0.37), [true; FEET]);
        assert!(s.swing_progress(0.2, 1).is_none());
    }
}
