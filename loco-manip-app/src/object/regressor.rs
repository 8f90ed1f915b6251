//! Regressors of the adaptive law (SPEC 3.5): `H qddot_r + C qdot_r = Y_I Psi_I` and the
//! friction regressor `Y_f(qdot_r)`.

use ocp_core::Scalar;

use super::model::Rotation;

/// Smoothing speed `eps_f` of the friction regressor (m/s and rad/s).
pub const FRICTION_SMOOTHING: f64 = 0.05;

/// `Y_I(q, qdot, qdot_r, qddot_r)`, 3 x 4, with `H(q; Psi) qddot_r + C(q, qdot; Psi) qdot_r =
/// Y_I Psi` for `Psi = [m, I_p, m r_Gx, m r_Gy]`. `omega` is the measured yaw rate in `C`.
pub fn inertial_regressor<D: Scalar>(
    rot: &Rotation<D>,
    omega: D,
    qdot_r: [D; 3],
    qddot_r: [D; 3],
) -> [[D; 4]; 3] {
    let (s, c) = (rot.sin, rot.cos);
    let [a0, a1, a2] = qddot_r;
    let wv = omega * qdot_r[2];
    let zero = D::zero();
    // d(m c)/d(m r_Gx) = (c, s), d(m c)/d(m r_Gy) = (-s, c).
    [
        [a0, zero, -(s * a2) - c * wv, -(c * a2) + s * wv],
        [a1, zero, c * a2 - s * wv, -(s * a2) - c * wv],
        [zero, a2, -(s * a0) + c * a1, -(c * a0) - s * a1],
    ]
}

/// `Y_f(qdot_r)`, 3 x 3 diagonal (returned as its diagonal): Coulomb-like friction directions
/// on the reference velocity, smoothed by [`FRICTION_SMOOTHING`].
pub fn friction_regressor<D: Scalar>(qdot_r: [D; 3]) -> [D; 3] {
    let e2 = FRICTION_SMOOTHING * FRICTION_SMOOTHING;
    let inv_n = (qdot_r[0] * qdot_r[0] + qdot_r[1] * qdot_r[1] + e2)
        .sqrt()
        .recip();
    let w = (qdot_r[2] * qdot_r[2] + e2).sqrt();
    [qdot_r[0] * inv_n, qdot_r[1] * inv_n, qdot_r[2] / w]
}
