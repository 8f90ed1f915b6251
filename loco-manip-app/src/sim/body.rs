//! The object as a planar rigid body sliding on the ground (SPEC 3.2, 5).
//!
//! Equations of motion about the footprint centre `p`, world frame:
//! `H(q) qddot + C(q, qdot) qdot = tau`, with `c = R(yaw) r_G`, `I_p = I_G + m |r_G|^2`,
//!
//! ```text
//! H = [[ m,      0,     -m c_y ],      C = [[0, 0, -m omega c_x],
//!      [ 0,      m,      m c_x ],           [0, 0, -m omega c_y],
//!      [ -m c_y, m c_x,  I_p   ]]           [0, 0,  0          ]]
//! ```
//!
//! and `tau = [F_x, F_y, M_p]` the total wrench about `p` (applied forces, ground friction,
//! any external wrench). Friction enters implicitly: per step,
//! `v* = qdot + dt H^-1 (tau_applied - C qdot)` and
//! `v+ = argmin 1/2 (v - v*)^T (H / dt) (v - v*) + D(v)` with `D` the frictional dissipation
//! ([`FrictionPatch::implicit_velocity`]), so a box below breakaway stays exactly at rest; the
//! friction wrench is `H (v+ - v*) / dt`; then `q += dt v+`.

use nalgebra::{Matrix3, Vector3};

use super::friction::{
    FrictionPatch, FrictionSolverSettings, ImplicitOutcome, PressureModel, DEFAULT_GRID_CELLS,
    GRAVITY_MPS2,
};
use super::geometry::Rect;
use super::SimError;

/// Default physics step (s): 1 kHz.
pub const DEFAULT_PHYSICS_DT_S: f64 = 1e-3;

/// Physical properties of the object (the simulator's true values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectProperties {
    /// Box length along body x, width along body y, height (m).
    pub size_m: [f64; 3],
    /// Mass (kg).
    pub mass_kg: f64,
    /// Yaw inertia about the COM, `I_G` (kg m^2).
    pub inertia_com_kgm2: f64,
    /// COM `r_G` in the body frame from the footprint centre `p` (m).
    pub com_offset_m: [f64; 2],
    /// Ground friction coefficient `mu`.
    pub friction: f64,
    /// Pressure distribution over the footprint.
    pub pressure: PressureModel,
}

impl ObjectProperties {
    /// Yaw inertia of a uniform box about its centre: `m (l^2 + w^2) / 12`.
    pub fn uniform_box_inertia(mass_kg: f64, length_m: f64, width_m: f64) -> f64 {
        mass_kg * (length_m * length_m + width_m * width_m) / 12.0
    }

    /// A uniform box: COM at the footprint centre, uniform-box inertia, balanced pressure.
    pub fn uniform_box(size_m: [f64; 3], mass_kg: f64, friction: f64) -> ObjectProperties {
        ObjectProperties {
            size_m,
            mass_kg,
            inertia_com_kgm2: Self::uniform_box_inertia(mass_kg, size_m[0], size_m[1]),
            com_offset_m: [0.0, 0.0],
            friction,
            pressure: PressureModel::Balanced,
        }
    }

    /// Yaw inertia about `p`: `I_p = I_G + m |r_G|^2`.
    pub fn inertia_about_p(&self) -> f64 {
        let [x, y] = self.com_offset_m;
        self.inertia_com_kgm2 + self.mass_kg * (x * x + y * y)
    }

    /// Checks the properties: positive finite sizes, mass and inertia, finite non-negative
    /// friction, a finite COM over the footprint.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the key as the scenario file spells it.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &'static str, reason: &str| {
            Err(SimError::Invalid {
                key,
                reason: reason.to_string(),
            })
        };
        if !self.size_m.iter().all(|s| s.is_finite() && *s > 0.0) {
            return bad("size_m", "every dimension must be finite and positive");
        }
        if !(self.mass_kg.is_finite() && self.mass_kg > 0.0) {
            return bad("mass_kg", "must be finite and positive");
        }
        if !(self.inertia_com_kgm2.is_finite() && self.inertia_com_kgm2 > 0.0) {
            return bad("inertia_kgm2", "must be finite and positive");
        }
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return bad("ground_friction", "must be finite and non-negative");
        }
        let [x, y] = self.com_offset_m;
        if !(x.is_finite() && y.is_finite()) {
            return bad("com_offset_m", "must be finite");
        }
        if x.abs() > 0.5 * self.size_m[0] || y.abs() > 0.5 * self.size_m[1] {
            return bad("com_offset_m", "the COM must lie over the footprint");
        }
        Ok(())
    }

    /// The mass matrix `H` in the body frame (constant): `H(q) = T^T H_body T`,
    /// `T = diag(R(yaw)^T, 1)`.
    pub fn mass_matrix_body(&self) -> [[f64; 3]; 3] {
        mass_matrix_with_offset(self, self.com_offset_m)
    }

    /// The mass matrix `H(q)` of SPEC 3.2 (world frame) at `yaw`.
    pub fn mass_matrix(&self, yaw: f64) -> [[f64; 3]; 3] {
        mass_matrix_with_offset(self, rotate(yaw, self.com_offset_m))
    }

    /// The Coriolis/centripetal matrix `C(q, qdot)` of SPEC 3.2 at `yaw` and yaw rate `omega`.
    pub fn coriolis_matrix(&self, yaw: f64, omega: f64) -> [[f64; 3]; 3] {
        let c = rotate(yaw, self.com_offset_m);
        let m = self.mass_kg;
        [
            [0.0, 0.0, -m * omega * c[0]],
            [0.0, 0.0, -m * omega * c[1]],
            [0.0, 0.0, 0.0],
        ]
    }
}

fn mass_matrix_with_offset(p: &ObjectProperties, c: [f64; 2]) -> [[f64; 3]; 3] {
    let m = p.mass_kg;
    [
        [m, 0.0, -m * c[1]],
        [0.0, m, m * c[0]],
        [-m * c[1], m * c[0], p.inertia_about_p()],
    ]
}

/// `R(yaw) v`.
fn rotate(yaw: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// A force on the object at a body-fixed point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedForce {
    /// Point of application in the body frame, from `p` (m).
    pub point_body: [f64; 2],
    /// Force in the world frame (N).
    pub force_world: [f64; 2],
}

/// The wrench about `p` of forces at body points, the object at pose `q = [x, y, yaw]`:
/// `[sum F_x, sum F_y, sum (R r) x F]`.
pub fn wrench_about_p(q: [f64; 3], applied: &[AppliedForce]) -> [f64; 3] {
    let mut w = [0.0; 3];
    for a in applied {
        let r = rotate(q[2], a.point_body);
        w[0] += a.force_world[0];
        w[1] += a.force_world[1];
        w[2] += r[0] * a.force_world[1] - r[1] * a.force_world[0];
    }
    w
}

/// Settings of the object simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySettings {
    /// Friction grid (cells along body x, along body y); default [`DEFAULT_GRID_CELLS`]
    /// (20 x 20, friction moment within 0.1 % of the analytic value).
    pub grid_cells: [usize; 2],
    /// Gravity (m/s^2); default 9.81.
    pub gravity_mps2: f64,
    /// The implicit friction solve.
    pub solver: FrictionSolverSettings,
}

impl Default for BodySettings {
    fn default() -> Self {
        BodySettings {
            grid_cells: DEFAULT_GRID_CELLS,
            gravity_mps2: GRAVITY_MPS2,
            solver: FrictionSolverSettings::default(),
        }
    }
}

/// The object: a planar rigid body with distributed Coulomb ground friction.
#[derive(Debug, Clone)]
pub struct ObjectBody {
    props: ObjectProperties,
    settings: BodySettings,
    q: [f64; 3],
    qdot: [f64; 3],
    patch: FrictionPatch,
    h_body: Matrix3<f64>,
    h_body_inv: Matrix3<f64>,
    last_friction: [f64; 3],
    last_outcome: ImplicitOutcome,
}

impl ObjectBody {
    /// The object at rest at pose `q0 = [x, y, yaw]` of `p`.
    ///
    /// # Errors
    /// [`SimError::Invalid`] for invalid properties or settings (non-finite pose, empty grid,
    /// non-positive gravity).
    pub fn new(
        props: ObjectProperties,
        q0: [f64; 3],
        settings: BodySettings,
    ) -> Result<ObjectBody, SimError> {
        props.validate()?;
        if !q0.iter().all(|v| v.is_finite()) {
            return Err(SimError::Invalid {
                key: "start",
                reason: "must be finite".into(),
            });
        }
        if !(settings.gravity_mps2.is_finite() && settings.gravity_mps2 > 0.0) {
            return Err(SimError::Invalid {
                key: "gravity",
                reason: "must be finite and positive".into(),
            });
        }
        let s = settings.solver;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(s.smoothing_mps) && positive(s.tolerance_mps)) {
            return Err(SimError::Invalid {
                key: "solver",
                reason: "smoothing and tolerance must be finite and positive".into(),
            });
        }
        let mut patch = FrictionPatch::new(
            [props.size_m[0], props.size_m[1]],
            settings.grid_cells,
            props.pressure,
            props.friction,
            props.mass_kg * settings.gravity_mps2,
        )?;
        patch.set_pressure_centre(props.com_offset_m);
        let hb = props.mass_matrix_body();
        let h_body = Matrix3::from_fn(|i, j| hb[i][j]);
        let h_body_inv = h_body.try_inverse().ok_or_else(|| SimError::Invalid {
            key: "inertia_kgm2",
            reason: "singular mass matrix".into(),
        })?;
        Ok(ObjectBody {
            props,
            settings,
            q: q0,
            qdot: [0.0; 3],
            patch,
            h_body,
            h_body_inv,
            last_friction: [0.0; 3],
            last_outcome: ImplicitOutcome::default(),
        })
    }

    /// Advances by `dt` seconds under forces at body points and an extra world wrench about
    /// `p` (e.g. obstacle push-back), ground friction implicit. A non-positive or non-finite
    /// `dt` does nothing. Does not allocate.
    pub fn step(&mut self, dt: f64, applied: &[AppliedForce], external_wrench_about_p: [f64; 3]) {
        let w = wrench_about_p(self.q, applied);
        let tau = [
            w[0] + external_wrench_about_p[0],
            w[1] + external_wrench_about_p[1],
            w[2] + external_wrench_about_p[2],
        ];
        self.step_with_wrench(dt, tau);
    }

    /// Advances by `dt` under the total non-friction wrench `tau` about `p` (world frame).
    pub fn step_with_wrench(&mut self, dt: f64, tau: [f64; 3]) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let m = self.props.mass_kg;
        let (s, c) = self.q[2].sin_cos();
        let om = self.qdot[2];
        let cw = rotate(self.q[2], self.props.com_offset_m);
        // tau - C qdot, with C qdot = [-m omega^2 c_x, -m omega^2 c_y, 0].
        let rhs = [
            tau[0] + m * om * om * cw[0],
            tau[1] + m * om * om * cw[1],
            tau[2],
        ];
        let rhs_b = Vector3::new(c * rhs[0] + s * rhs[1], -s * rhs[0] + c * rhs[1], rhs[2]);
        let nu0 = [
            c * self.qdot[0] + s * self.qdot[1],
            -s * self.qdot[0] + c * self.qdot[1],
            om,
        ];
        let nu_star = Vector3::from(nu0) + self.h_body_inv * rhs_b * dt;

        if self.props.pressure == PressureModel::Balanced {
            // Centre of pressure under the COM, shifted by -h F_f / (m g) (lagged F_f).
            let h = 0.5 * self.props.size_m[2];
            let k = -h / (m * self.settings.gravity_mps2);
            let f = self.last_friction;
            let shift_b = [k * (c * f[0] + s * f[1]), k * (-s * f[0] + c * f[1])];
            let r = self.props.com_offset_m;
            self.patch
                .set_pressure_centre([r[0] + shift_b[0], r[1] + shift_b[1]]);
        }

        let m_dt = self.h_body / dt;
        let m_rows = [
            [m_dt[(0, 0)], m_dt[(0, 1)], m_dt[(0, 2)]],
            [m_dt[(1, 0)], m_dt[(1, 1)], m_dt[(1, 2)]],
            [m_dt[(2, 0)], m_dt[(2, 1)], m_dt[(2, 2)]],
        ];
        let at_rest = self.last_outcome.stuck && self.qdot == [0.0; 3];
        let warm = if at_rest {
            self.last_outcome.smoothed
        } else {
            nu0
        };
        let out = self.patch.implicit_velocity_after(
            &m_rows,
            [nu_star[0], nu_star[1], nu_star[2]],
            warm,
            at_rest,
            &self.settings.solver,
        );
        let nu = Vector3::from(out.velocity);
        let fr = m_dt * (nu - nu_star);
        self.last_friction = [c * fr[0] - s * fr[1], s * fr[0] + c * fr[1], fr[2]];
        self.qdot = [c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]];
        for i in 0..3 {
            self.q[i] += dt * self.qdot[i];
        }
        self.last_outcome = out;
    }

    /// Pose of `p`: `[x, y, yaw]` (yaw not wrapped).
    pub fn q(&self) -> [f64; 3] {
        self.q
    }

    /// World-frame velocity `[vx, vy, omega]` of `p`.
    pub fn qdot(&self) -> [f64; 3] {
        self.qdot
    }

    /// Sets pose and velocity (the friction history is kept).
    pub fn set_state(&mut self, q: [f64; 3], qdot: [f64; 3]) {
        self.q = q;
        self.qdot = qdot;
    }

    /// COM position in the world frame: `p + R(yaw) r_G`.
    pub fn com_world(&self) -> [f64; 2] {
        let c = rotate(self.q[2], self.props.com_offset_m);
        [self.q[0] + c[0], self.q[1] + c[1]]
    }

    /// The ground friction wrench of the last step (world force, moment about `p`).
    pub fn last_friction_wrench(&self) -> [f64; 3] {
        self.last_friction
    }

    /// How the last step's friction solve went (stick, Newton iterations).
    pub fn last_solve(&self) -> ImplicitOutcome {
        self.last_outcome
    }

    /// The footprint rectangle (centre `p`, the object's yaw, half length and width).
    pub fn footprint(&self) -> Rect {
        Rect {
            centre: [self.q[0], self.q[1]],
            yaw: self.q[2],
            half: [0.5 * self.props.size_m[0], 0.5 * self.props.size_m[1]],
        }
    }

    /// The object's properties.
    pub fn properties(&self) -> &ObjectProperties {
        &self.props
    }

    /// The friction points and their current normal forces.
    pub fn friction_patch(&self) -> &FrictionPatch {
        &self.patch
    }

    /// Kinetic energy `1/2 qdot^T H qdot` (J).
    pub fn kinetic_energy(&self) -> f64 {
        let h = self.props.mass_matrix(self.q[2]);
        let v = self.qdot;
        let mut e = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                e += v[i] * h[i][j] * v[j];
            }
        }
        0.5 * e
    }

    /// The exact sliding-friction wrench (world force, moment about `p`) the current pressure
    /// gives for the world twist `qdot` (no stick-slip: zero only at zero twist).
    pub fn friction_wrench_for_twist(&self, qdot: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.q[2].sin_cos();
        let nu = [
            c * qdot[0] + s * qdot[1],
            -s * qdot[0] + c * qdot[1],
            qdot[2],
        ];
        let w = self.patch.wrench(nu);
        [c * w[0] - s * w[1], s * w[0] + c * w[1], w[2]]
    }
}
