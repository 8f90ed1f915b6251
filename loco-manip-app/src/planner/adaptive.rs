//! The adaptive law (eqs. 19-24, SPEC 3.5): `Psi_hat <- Psi_hat - dt (Gamma Y_r^T s + sigma Psi_hat)`,
//! clamped to physically sensible bounds, frozen while the plan is blocked.

use crate::object::{friction_regressor, inertial_regressor, InertialParams, Rotation};

/// Standard gravity (m/s^2).
pub const GRAVITY: f64 = 9.81;

/// Online estimate `Psi_hat = [Psi_hat_I (4), Psi_hat_f (3)]`: the inertial deviation from the
/// nominal model and the ground-friction magnitudes.
#[derive(Debug, Clone)]
pub struct AdaptiveLaw {
    /// Gains `Gamma` (diagonal), inertial then friction; zero entries switch a parameter off.
    pub gamma: [f64; 7],
    /// Leakage `sigma` (1/s).
    pub sigma: f64,
    /// Tracking gain `lambda`.
    pub lambda: f64,
    /// Apply the leakage only while the object moves (faster than `rest_speed`).
    pub leak_only_moving: bool,
    /// Speed below which the object counts as at rest (m/s, rad/s).
    pub rest_speed: f64,
    /// Nominal inertial parameters `Psi_bar`.
    pub nominal: InertialParams,
    /// Hold the translational friction estimates (`F_x`, `F_y`) in [`AdaptiveLaw::update`]: set
    /// by the planner while it holds the object's position at the goal, where the tracking error
    /// of a push the plan does not make would otherwise wind them up to their clamps.
    pub hold_translation: bool,
    /// Skip the update (integration and leakage) while the object is at rest and
    /// [`AdaptiveLaw::pushing`] is false (`PlannerConfig::adapt_only_pushing`).
    pub adapt_only_pushing: bool,
    /// Whether the plan pushes the object now: set by the planner before each update.
    pub pushing: bool,
    /// One translational friction magnitude for both axes (`F_x = F_y`, updated with the gain
    /// of `F_x` from `Y_fx s_x + Y_fy s_y`): the Coulomb friction of a box on a uniform floor
    /// is isotropic, and separate per-axis estimates drift apart on a path that is not along an
    /// axis (`PlannerConfig::isotropic_friction`).
    pub isotropic_friction: bool,
    lower: [f64; 7],
    upper: [f64; 7],
    psi_hat: [f64; 7],
}

/// The tracking error of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingError {
    /// `s = qdot_e + lambda q_e`.
    pub s: [f64; 3],
    /// `q_e = q - q_d`.
    pub q_e: [f64; 3],
}

impl AdaptiveLaw {
    /// A law for an object of nominal parameters `nominal` whose footprint has half extents
    /// `half` (m); the bounds follow SPEC 3.5.
    pub fn new(
        gamma: [f64; 7],
        sigma: f64,
        lambda: f64,
        nominal: InertialParams,
        half: [f64; 2],
    ) -> Self {
        let m = nominal.mass();
        let r_fp = half[0].hypot(half[1]);
        let m_max = 2.0 * m;
        let ip = nominal.inertia_p();
        let mg = m * GRAVITY;
        let lower = [
            -0.5 * m,
            0.2 * ip - ip,
            -m_max * half[0] - nominal.0[2],
            -m_max * half[1] - nominal.0[3],
            0.0,
            0.0,
            0.0,
        ];
        let upper = [
            1.0 * m,
            (m_max * r_fp * r_fp).max(2.0 * ip) - ip,
            m_max * half[0] - nominal.0[2],
            m_max * half[1] - nominal.0[3],
            1.5 * mg,
            1.5 * mg,
            1.5 * mg * r_fp,
        ];
        Self {
            gamma,
            sigma,
            lambda,
            leak_only_moving: false,
            rest_speed: 0.01,
            nominal,
            hold_translation: false,
            adapt_only_pushing: false,
            pushing: true,
            isotropic_friction: false,
            lower,
            upper,
            psi_hat: [0.0; 7],
        }
    }

    /// The current estimate.
    pub fn estimate(&self) -> &[f64; 7] {
        &self.psi_hat
    }

    /// Tracking error of the measured motion `(q, qdot)` against the desired `(q_d, qdot_d)`.
    pub fn tracking_error(
        &self,
        q: [f64; 3],
        qdot: [f64; 3],
        q_d: [f64; 3],
        qdot_d: [f64; 3],
    ) -> TrackingError {
        let q_e: [f64; 3] = std::array::from_fn(|i| q[i] - q_d[i]);
        TrackingError {
            s: std::array::from_fn(|i| qdot[i] - qdot_d[i] + self.lambda * q_e[i]),
            q_e,
        }
    }

    /// One update over `dt` against the desired motion `(q_d, qdot_d, qddot_d)`; `frozen`
    /// skips the integration (the plan is blocked). Returns the tracking error.
    pub fn update(
        &mut self,
        dt: f64,
        q: [f64; 3],
        qdot: [f64; 3],
        q_d: [f64; 3],
        qdot_d: [f64; 3],
        qddot_d: [f64; 3],
        frozen: bool,
    ) -> TrackingError {
        let err = self.tracking_error(q, qdot, q_d, qdot_d);
        if frozen {
            return err;
        }
        let qdot_r: [f64; 3] = std::array::from_fn(|i| qdot_d[i] - self.lambda * err.q_e[i]);
        let qddot_r: [f64; 3] =
            std::array::from_fn(|i| qddot_d[i] - self.lambda * (qdot[i] - qdot_d[i]));
        let yi = inertial_regressor(&Rotation::new(q[2]), qdot[2], qdot_r, qddot_r);
        let yf = friction_regressor(qdot_r);
        let s = err.s;
        // Leakage acts while the object moves: at rest the regressor signal of a stall is one
        // tick of planned motion, and a constant leakage would erase the estimate that is
        // needed to break free (docs/adaptation.md).
        let moving = qdot[0].hypot(qdot[1]) > self.rest_speed || qdot[2].abs() > self.rest_speed;
        if self.adapt_only_pushing && !self.pushing && !moving {
            return err;
        }
        let leak = if moving || !self.leak_only_moving {
            self.sigma
        } else {
            0.0
        };
        for j in 0..7 {
            if self.hold_translation && (j == 4 || j == 5) {
                continue;
            }
            if self.isotropic_friction && j == 5 {
                // The shared magnitude was updated as F_x.
                self.psi_hat[5] = self.psi_hat[4];
                continue;
            }
            let yts = if j < 4 {
                (0..3).map(|i| yi[i][j] * s[i]).sum::<f64>()
            } else if self.isotropic_friction && j == 4 {
                yf[0] * s[0] + yf[1] * s[1]
            } else {
                yf[j - 4] * s[j - 4]
            };
            let step = if self.gamma[j] == 0.0 {
                // Off: hold at zero (no leakage needed).
                -self.psi_hat[j] / dt
            } else {
                self.gamma[j] * yts + leak * self.psi_hat[j]
            };
            self.psi_hat[j] = (self.psi_hat[j] - dt * step).clamp(self.lower[j], self.upper[j]);
        }
        self.keep_inertia_positive();
        err
    }

    /// Keeps `I_G = I_p - |m r_G|^2 / m` above a tenth of the nominal `I_p`.
    fn keep_inertia_positive(&mut self) {
        let p = self.nominal.plus(&self.psi_hat[..4]);
        let floor = 0.1 * self.nominal.inertia_p();
        if p.inertia_com() < floor {
            let m = p.mass();
            let need = (p.0[2] * p.0[2] + p.0[3] * p.0[3]) / m + floor;
            self.psi_hat[1] = need - self.nominal.inertia_p();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inertial half of the law (eq. 24 with `Gamma_I` on), one step against
    /// `psi - dt (Gamma Y_I' s + sigma psi)`, with `Y_I` taken independently of the regressor
    /// code, column by column, as `H(e_j) qddot_r + C(e_j) qdot_r` (the dynamics are linear
    /// in `Psi_I`).
    #[test]
    fn the_inertial_update_is_the_step_of_eq_24() {
        let gamma = [300.0, 200.0, 100.0, 100.0, 0.0, 0.0, 0.0];
        let (sigma, lambda) = (0.05, 3.0);
        let nominal = InertialParams::from_physical(6.0, 1.0, [0.03, -0.02]);
        let mut law = AdaptiveLaw::new(gamma, sigma, lambda, nominal, [0.25, 0.25]);
        let psi0 = [0.3, 0.05, 0.02, -0.01, 0.0, 0.0, 0.0];
        law.psi_hat = psi0;
        let dt = 0.01;
        let (q, qdot) = ([0.1, -0.2, 0.3], [0.4, -0.1, 0.2]);
        let (q_d, qdot_d, qddot_d) = ([0.12, -0.18, 0.25], [0.35, -0.05, 0.1], [0.1, 0.2, -0.3]);
        law.update(dt, q, qdot, q_d, qdot_d, qddot_d, false);
        let q_e: [f64; 3] = std::array::from_fn(|i| q[i] - q_d[i]);
        let s: [f64; 3] = std::array::from_fn(|i| qdot[i] - qdot_d[i] + lambda * q_e[i]);
        let qdot_r: [f64; 3] = std::array::from_fn(|i| qdot_d[i] - lambda * q_e[i]);
        let qddot_r: [f64; 3] =
            std::array::from_fn(|i| qddot_d[i] - lambda * (qdot[i] - qdot_d[i]));
        let rot = Rotation::new(q[2]);
        for j in 0..4 {
            let mut e = [0.0; 4];
            e[j] = 1.0;
            let unit = InertialParams(e);
            let h = crate::object::mass_matrix_times(&unit, &rot, qddot_r);
            let c = crate::object::coriolis_times(&unit, &rot, qdot[2], qdot_r);
            let yts: f64 = (0..3).map(|i| (h[i] + c[i]) * s[i]).sum();
            let want = psi0[j] - dt * (gamma[j] * yts + sigma * psi0[j]);
            let got = law.estimate()[j];
            assert!(
                (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
                "Psi_I[{j}]: {got} vs {want}"
            );
            // The step is not the leakage alone: the regressor term moves it.
            assert!((gamma[j] * yts).abs() > 1e-3, "column {j}: no signal");
        }
        // Friction entries with their gains off stay at zero.
        assert_eq!(&law.estimate()[4..], &[0.0; 3]);
    }

    /// With no tracking error the law only leaks, `psi (1 - dt sigma)`, while the object
    /// moves; with `leak_only_moving` it holds at rest; a frozen update changes nothing.
    #[test]
    fn leakage_and_freezing() {
        let psi0 = [0.0, 0.0, 0.0, 0.0, 5.0, 4.0, 1.0];
        let (dt, v) = (0.01, [0.2, 0.1, 0.05]);
        let mut moving = law();
        moving.psi_hat = psi0;
        // q = q_d and qdot = qdot_d: s = 0.
        moving.update(dt, [0.5; 3], v, [0.5; 3], v, [0.0; 3], false);
        for j in 4..7 {
            let want = psi0[j] - dt * (0.0 + 0.05 * psi0[j]);
            assert_eq!(moving.estimate()[j], want, "entry {j}");
        }
        let mut resting = law();
        resting.leak_only_moving = true;
        resting.psi_hat = psi0;
        resting.update(dt, [0.5; 3], [0.0; 3], [0.5; 3], [0.0; 3], [0.0; 3], false);
        assert_eq!(resting.estimate(), &psi0);
        let mut frozen = law();
        frozen.psi_hat = psi0;
        let err = frozen.update(dt, [0.0; 3], [0.0; 3], [0.3; 3], [0.5; 3], [0.0; 3], true);
        assert!(err.s.iter().any(|v| v.abs() > 0.1), "{err:?}");
        assert_eq!(frozen.estimate(), &psi0);
    }

    fn law() -> AdaptiveLaw {
        let gamma = [0.0, 0.0, 0.0, 0.0, 200.0, 200.0, 20.0];
        AdaptiveLaw::new(
            gamma,
            0.05,
            3.0,
            InertialParams::from_physical(6.0, 1.0, [0.0, 0.0]),
            [0.25, 0.25],
        )
    }

    /// The object lags a plan that moves along `+x` and turns: friction estimates grow, and
    /// with `hold_translation` only the moment estimate does.
    #[test]
    fn holding_translation_keeps_the_sliding_friction_estimates() {
        let step = |law: &mut AdaptiveLaw| {
            for _ in 0..50 {
                law.update(
                    0.01,
                    [0.0; 3],
                    [0.0; 3],
                    [0.05, 0.05, 0.05],
                    [0.3, 0.3, 0.3],
                    [0.0; 3],
                    false,
                );
            }
        };
        let mut free = law();
        step(&mut free);
        let e = free.estimate();
        assert!(e[4] > 1.0 && e[5] > 1.0 && e[6] > 0.1, "{e:?}");
        let mut held = law();
        held.hold_translation = true;
        step(&mut held);
        let h = held.estimate();
        assert_eq!((h[4], h[5]), (0.0, 0.0));
        assert!((h[6] - e[6]).abs() < 1e-12, "{h:?} vs {e:?}");
    }

    /// At rest, a plan that does not push teaches nothing: with `adapt_only_pushing` the
    /// estimate stays put (no integration, no leakage) however far the plan's motion is from
    /// the object's; once the plan pushes (or the object moves) the law integrates as before.
    #[test]
    fn a_resting_object_without_a_push_leaves_the_estimate_unchanged() {
        let run = |law: &mut AdaptiveLaw, qdot: [f64; 3]| {
            for _ in 0..50 {
                law.update(0.01, [0.0; 3], qdot, [-0.05; 3], [-0.3; 3], [0.0; 3], false);
            }
        };
        let mut gated = law();
        gated.adapt_only_pushing = true;
        gated.pushing = false;
        run(&mut gated, [0.0; 3]);
        assert_eq!(gated.estimate(), &[0.0; 7]);
        // Pushing, or moving, the same error drives the estimate.
        gated.pushing = true;
        run(&mut gated, [0.0; 3]);
        let pushed = *gated.estimate();
        assert!(pushed[4] > 1.0 && pushed[5] > 1.0, "{pushed:?}");
        let mut moving = law();
        moving.adapt_only_pushing = true;
        moving.pushing = false;
        run(&mut moving, [0.02, 0.02, 0.02]);
        assert!(moving.estimate()[4] > 1.0, "{:?}", moving.estimate());
        // Without the gate the resting, unpushed object winds the estimate up.
        let mut plain = law();
        plain.pushing = false;
        run(&mut plain, [0.0; 3]);
        assert!(plain.estimate()[4] > 1.0, "{:?}", plain.estimate());
    }

    /// A box dragged behind a plan along `+x` only: the per-axis law raises `F_x` and leaves
    /// `F_y` at zero; the isotropic law raises one magnitude for both, by the same step as
    /// the per-axis `F_x` (the `y` error is zero), and later `y` errors feed the same value.
    #[test]
    fn isotropic_friction_shares_one_magnitude() {
        let drag = |law: &mut AdaptiveLaw, dir: [f64; 2]| {
            for _ in 0..50 {
                law.update(
                    0.01,
                    [0.0; 3],
                    [0.0; 3],
                    [0.05 * dir[0], 0.05 * dir[1], 0.0],
                    [0.3 * dir[0], 0.3 * dir[1], 0.0],
                    [0.0; 3],
                    false,
                );
            }
        };
        let mut axis = law();
        drag(&mut axis, [1.0, 0.0]);
        let a = *axis.estimate();
        assert!(a[4] > 1.0 && a[5] == 0.0, "{a:?}");
        let mut iso = law();
        iso.isotropic_friction = true;
        drag(&mut iso, [1.0, 0.0]);
        let b = *iso.estimate();
        assert_eq!(b[4], b[5]);
        assert!((b[4] - a[4]).abs() < 1e-12, "{b:?} vs {a:?}");
        // A lag along y now raises the shared magnitude further.
        drag(&mut iso, [0.0, 1.0]);
        let c = *iso.estimate();
        assert_eq!(c[4], c[5]);
        assert!(c[4] > b[4] + 1.0, "{c:?} vs {b:?}");
    }
}
