//! Single-rigid-body model of a quadruped trunk for convex MPC (Di Carlo et al. 2018), with the
//! gravity state and the manipulation-force states of the paper's eq. 16 (SPEC 4).
//!
//! State (15): `x = [roll, pitch, yaw, p (3), omega (3, world), v (3, world), -g, -f_x/m, -f_y/m]`,
//! where `f = (f_x, f_y)` is the force the robot applies to the object (its reaction pushes the
//! robot back). Input (12): the ground reaction forces of the feet FR, FL, RR, RL in the world
//! frame. Linearised about zero roll and pitch at the current yaw:
//!
//! ```text
//! d/dt rpy   = Rz(yaw)' omega
//! d/dt p     = v
//! d/dt omega = I_w^-1 sum_i r_i x f_i         (I_w = Rz I_body Rz')
//! d/dt v     = sum_i f_i / m + (x[13], x[14], x[12])
//! ```
//!
//! `A` is nilpotent (`A^3 = 0`: only `p <- v <- (g, f/m)` chains), so the matrix exponential of
//! `[[A, B], [0, 0]] dt` is exact in closed form: `Ad = I + A dt + A^2 dt^2/2`,
//! `Bd = (I dt + A dt^2/2) B` (`A^2 B = 0`).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// State dimension of the augmented single-rigid-body model.
pub const NX: usize = 15;
/// Input dimension: three force components for each of four feet.
pub const NU: usize = 12;
/// Number of feet.
pub const FEET: usize = 4;

/// A 15 x 15 matrix.
pub type StateMatrix = SMatrix<f64, NX, NX>;
/// A 15 x 12 matrix.
pub type InputMatrix = SMatrix<f64, NX, NU>;
/// A state vector.
pub type State = SVector<f64, NX>;

/// Index of the gravity state `-g`.
pub const GRAVITY_STATE: usize = 12;
/// Index of `-f_x/m`, the first manipulation-force state.
pub const PUSH_STATE: usize = 13;

/// Mass and body-frame inertia of a trunk, as the controller models it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SrbModel {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Principal inertia about the body axes (kg m^2).
    pub inertia_body: [f64; 3],
}

/// `[v]x`, the cross-product matrix.
pub fn skew(v: Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

/// Rotation about the world z axis.
pub fn rot_z(yaw: f64) -> Matrix3<f64> {
    let (s, c) = yaw.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

impl SrbModel {
    /// World-frame inertia at yaw `yaw` (roll and pitch taken as zero).
    pub fn inertia_world(&self, yaw: f64) -> Matrix3<f64> {
        let r = rot_z(yaw);
        let ib = Matrix3::from_diagonal(&Vector3::from(self.inertia_body));
        r * ib * r.transpose()
    }

    /// Continuous-time `A` and `B` at yaw `yaw` with the feet at `feet` (world-frame vectors from
    /// the centre of mass to each foot, order FR, FL, RR, RL).
    pub fn continuous(&self, yaw: f64, feet: &[[f64; 3]; FEET]) -> (StateMatrix, InputMatrix) {
        let mut a = StateMatrix::zeros();
        let rz_t = rot_z(yaw).transpose();
        a.fixed_view_mut::<3, 3>(0, 6).copy_from(&rz_t);
        for i in 0..3 {
            a[(3 + i, 9 + i)] = 1.0;
        }
        a[(11, GRAVITY_STATE)] = 1.0;
        a[(9, PUSH_STATE)] = 1.0;
        a[(10, PUSH_STATE + 1)] = 1.0;

        let mut b = InputMatrix::zeros();
        // The inertia is positive definite by construction (validated positive entries); fall
        // back to a zero angular block rather than propagating a NaN if it is not.
        let i_inv = self
            .inertia_world(yaw)
            .try_inverse()
            .unwrap_or_else(Matrix3::zeros);
        for (f, r) in feet.iter().enumerate() {
            let block = i_inv * skew(Vector3::from(*r));
            b.fixed_view_mut::<3, 3>(6, 3 * f).copy_from(&block);
            for i in 0..3 {
                b[(9 + i, 3 * f + i)] = 1.0 / self.mass_kg;
            }
        }
        (a, b)
    }

    /// Exact zero-order-hold discretisation over `dt` (see the module documentation).
    pub fn discretize(a: &StateMatrix, b: &InputMatrix, dt: f64) -> (StateMatrix, InputMatrix) {
        let a2 = a * a;
        let ad = StateMatrix::identity() + a * dt + a2 * (0.5 * dt * dt);
        let bd = b * dt + (a * b) * (0.5 * dt * dt);
        (ad, bd)
    }

    /// `(Ad, Bd)` at yaw `yaw` with the feet at `feet`, over `dt`.
    pub fn discrete(
        &self,
        yaw: f64,
        feet: &[[f64; 3]; FEET],
        dt: f64,
    ) -> (StateMatrix, InputMatrix) {
        let (a, b) = self.continuous(yaw, feet);
        Self::discretize(&a, &b, dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn model() -> SrbModel {
        SrbModel {
            mass_kg: 20.0,
            inertia_body: [0.0875, 1.293, 1.338],
        }
    }

    fn feet() -> [[f64; 3]; FEET] {
        [
            [0.2399, -0.051, -0.35],
            [0.2399, 0.051, -0.35],
            [-0.2399, -0.051, -0.35],
            [-0.2399, 0.051, -0.35],
        ]
    }

    /// The closed form equals a long Taylor series of the augmented matrix exponential.
    #[test]
    fn discretisation_is_the_matrix_exponential() {
        let (a, b) = model().continuous(0.7, &feet());
        let dt = 0.05;
        let n = NX + NU;
        let mut m = DMatrix::zeros(n, n);
        m.view_mut((0, 0), (NX, NX)).copy_from(&(a * dt));
        m.view_mut((0, NX), (NX, NU)).copy_from(&(b * dt));
        let mut term = DMatrix::identity(n, n);
        let mut e = DMatrix::identity(n, n);
        for k in 1..30 {
            term = &term * &m / k as f64;
            e += &term;
        }
        let (ad, bd) = SrbModel::discretize(&a, &b, dt);
        let err_a = (e.view((0, 0), (NX, NX)) - ad).abs().max();
        let err_b = (e.view((0, NX), (NX, NU)) - bd).abs().max();
        assert!(err_a < 1e-14, "Ad error {err_a}");
        assert!(err_b < 1e-14, "Bd error {err_b}");
        assert!((a * a * a).abs().max() == 0.0, "A is nilpotent of order 3");
    }

    /// Standing forces that balance gravity and the push keep the trunk still.
    #[test]
    fn balanced_forces_are_an_equilibrium() {
        let m = model();
        let (ad, bd) = m.discrete(0.0, &feet(), 0.05);
        let mut x = State::zeros();
        x[5] = 0.35;
        x[GRAVITY_STATE] = -9.81;
        x[PUSH_STATE] = -30.0 / 20.0;
        // Each foot carries a quarter of the weight and leans +7.5 N along x into the push.
        let mut u = SVector::<f64, NU>::zeros();
        for f in 0..FEET {
            u[3 * f] = 7.5;
            u[3 * f + 2] = 20.0 * 9.81 / 4.0;
        }
        let next = ad * x + bd * u;
        // The +x forces at the feet pitch the trunk (they act below the COM): only the linear
        // part is balanced.
        for i in [3, 4, 5, 9, 10, 11] {
            assert!(
                (next[i] - x[i]).abs() < 1e-12,
                "state {i} moved: {}",
                next[i] - x[i]
            );
        }
        assert!(
            next[7].abs() > 1e-3,
            "a horizontal force below the COM must pitch the trunk"
        );
    }
}
