//! `H(q)`, `C(q, qdot)` and the robots' wrench (eqs. 1-3, 32-33).

use ocp_core::Scalar;

use crate::robots::ContactSite;

/// Inertial parameters `Psi_I = [m, I_p, m r_Gx, m r_Gy]` of SPEC 3.5, in which `H` and `C` are
/// linear: mass, yaw inertia about `p`, and the first mass moment in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertialParams(pub [f64; 4]);

impl InertialParams {
    /// From mass `m`, yaw inertia about the COM `I_G` and COM offset `r_G` (body frame, from `p`).
    pub fn from_physical(mass: f64, inertia_com: f64, com: [f64; 2]) -> Self {
        let r2 = com[0] * com[0] + com[1] * com[1];
        Self([mass, inertia_com + mass * r2, mass * com[0], mass * com[1]])
    }

    /// Mass `m`.
    pub fn mass(&self) -> f64 {
        self.0[0]
    }

    /// Yaw inertia about `p`.
    pub fn inertia_p(&self) -> f64 {
        self.0[1]
    }

    /// The COM offset `r_G` in the body frame.
    pub fn com(&self) -> [f64; 2] {
        [self.0[2] / self.0[0], self.0[3] / self.0[0]]
    }

    /// Yaw inertia about the COM, `I_p - m |r_G|^2`; must be positive for `H` to be invertible.
    pub fn inertia_com(&self) -> f64 {
        let [m, ip, mx, my] = self.0;
        ip - (mx * mx + my * my) / m
    }

    /// Entry-wise sum (nominal plus adapted deviation).
    pub fn plus(&self, delta: &[f64]) -> Self {
        let mut p = self.0;
        for (a, b) in p.iter_mut().zip(delta) {
            *a += *b;
        }
        Self(p)
    }
}

/// The rotation `R(theta)` as its sine and cosine, computed once and shared by every term
/// of a model evaluation.
#[derive(Debug, Clone, Copy)]
pub struct Rotation<D> {
    /// `sin(theta)`.
    pub sin: D,
    /// `cos(theta)`.
    pub cos: D,
}

impl<D: Scalar> Rotation<D> {
    /// `R(theta)`.
    #[inline]
    pub fn new(theta: D) -> Self {
        let (sin, cos) = theta.sin_cos();
        Self { sin, cos }
    }

    /// `R(theta) v` for a body-frame vector of plain numbers.
    #[inline]
    pub fn apply(&self, v: [f64; 2]) -> [D; 2] {
        [
            self.cos * v[0] - self.sin * v[1],
            self.sin * v[0] + self.cos * v[1],
        ]
    }

    /// `R(theta) v` for a body-frame vector of scalars.
    #[inline]
    pub fn apply_d(&self, v: [D; 2]) -> [D; 2] {
        [
            self.cos * v[0] - self.sin * v[1],
            self.sin * v[0] + self.cos * v[1],
        ]
    }
}

/// World-frame first mass moment `m c = R(theta) (m r_G)`.
#[inline]
fn mass_moment<D: Scalar>(psi: &InertialParams, rot: &Rotation<D>) -> [D; 2] {
    rot.apply([psi.0[2], psi.0[3]])
}

/// The mass matrix `H(q)` about `p` (SPEC 3.2).
pub fn mass_matrix<D: Scalar>(psi: &InertialParams, rot: &Rotation<D>) -> [[D; 3]; 3] {
    let mc = mass_moment(psi, rot);
    let m = D::from(psi.mass());
    let zero = D::zero();
    [
        [m, zero, -mc[1]],
        [zero, m, mc[0]],
        [-mc[1], mc[0], D::from(psi.inertia_p())],
    ]
}

/// `H(q) v` (SPEC 3.2) without forming `H`.
pub fn mass_matrix_times<D: Scalar>(psi: &InertialParams, rot: &Rotation<D>, v: [D; 3]) -> [D; 3] {
    let (m, i_p) = (psi.mass(), psi.inertia_p());
    if psi.0[2] == 0.0 && psi.0[3] == 0.0 {
        // Centre of mass at `p`: `H` is diagonal.
        return [v[0] * m, v[1] * m, v[2] * i_p];
    }
    let mc = mass_moment(psi, rot);
    [
        v[0] * m - mc[1] * v[2],
        v[1] * m + mc[0] * v[2],
        -(mc[1] * v[0]) + mc[0] * v[1] + v[2] * i_p,
    ]
}

/// `C(q, qdot) v` with `C = [[0, 0, -m omega c_x], [0, 0, -m omega c_y], [0, 0, 0]]`.
pub fn coriolis_times<D: Scalar>(
    psi: &InertialParams,
    rot: &Rotation<D>,
    omega: D,
    v: [D; 3],
) -> [D; 3] {
    if psi.0[2] == 0.0 && psi.0[3] == 0.0 {
        // Centre of mass at `p`: no Coriolis term (the general formula gives exact zeros).
        return [D::zero(); 3];
    }
    let mc = mass_moment(psi, rot);
    [-(mc[0] * omega * v[2]), -(mc[1] * omega * v[2]), D::zero()]
}

/// Solves `H(q) a = rhs` in closed form (`H` is positive definite whenever `I_G > 0`).
pub fn solve_mass_matrix<D: Scalar>(
    psi: &InertialParams,
    rot: &Rotation<D>,
    rhs: [D; 3],
) -> [D; 3] {
    let m = psi.mass();
    if psi.0[2] == 0.0 && psi.0[3] == 0.0 {
        // Centre of mass at `p`: `H` is diagonal (the general formula reduces to this exactly).
        return [rhs[0] / m, rhs[1] / m, rhs[2] / psi.inertia_p()];
    }
    let mc = mass_moment(psi, rot);
    // Rows 1-2 give a_x, a_y in terms of alpha; row 3 then reads I_G alpha = rhs_3 + ...
    let i_g = D::from(psi.inertia_p()) - (mc[0] * mc[0] + mc[1] * mc[1]) / m;
    let alpha = (rhs[2] + (mc[1] * rhs[0] - mc[0] * rhs[1]) / m) / i_g;
    let ax = (rhs[0] + mc[1] * alpha) / m;
    let ay = (rhs[1] - mc[0] * alpha) / m;
    [ax, ay, alpha]
}

/// The wrench `tau = [F_x, F_y, M_p]` of frictionless pushes `f_i n_i` at `r_i = r_io + d_i t_i`
/// (eqs. 32-33): world-frame force and moment about `p`.
pub fn robot_wrench<D: Scalar>(
    rot: &Rotation<D>,
    sites: &[ContactSite],
    f: &[D],
    d: &[D],
) -> [D; 3] {
    robot_wrench_with(rot, sites, f, |i| d[i])
}

/// [`robot_wrench`] with the contact coordinates given by a function of the robot index (so a
/// caller can saturate them without a buffer).
pub fn robot_wrench_with<D: Scalar>(
    rot: &Rotation<D>,
    sites: &[ContactSite],
    f: &[D],
    d: impl Fn(usize) -> D,
) -> [D; 3] {
    let mut fb = [D::zero(); 2];
    let mut moment = D::zero();
    for (i, site) in sites.iter().enumerate() {
        let (n, t, o) = (site.normal, site.tangent, site.origin);
        // Body-frame components of f n (a face's normal has a zero component: its product
        // is skipped).
        for (c, &nc) in fb.iter_mut().zip(&n) {
            if nc != 0.0 {
                *c += f[i] * nc;
            }
        }
        // r x (f n) with r = o + d t, that is (d (t x n) + o x n) f, in the body frame (equal to
        // the world-frame moment: rotation keeps it).
        let lever = d(i) * (t[0] * n[1] - t[1] * n[0]) + (o[0] * n[1] - o[1] * n[0]);
        moment += lever * f[i];
    }
    let fw = rot.apply_d(fb);
    [fw[0], fw[1], moment]
}
