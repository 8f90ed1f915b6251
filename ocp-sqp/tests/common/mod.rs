//! Problems shared by the solver tests.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use ocp_core::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// `xdot = A x + B u` with matrices fixed at construction.
pub struct LinearDynamics {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
}

impl DynamicsFn for LinearDynamics {
    fn nx(&self) -> usize {
        self.a.nrows()
    }
    fn nu(&self) -> usize {
        self.b.ncols()
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        for (i, xd) in xdot.iter_mut().enumerate() {
            let mut s = D::from(0.0);
            for (j, xj) in x.iter().enumerate() {
                s += *xj * self.a[(i, j)];
            }
            for (j, uj) in u.iter().enumerate() {
                s += *uj * self.b[(i, j)];
            }
            *xd = s;
        }
    }
}

pub fn random_matrix(rng: &mut StdRng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-scale..scale))
}

pub fn random_spd(rng: &mut StdRng, n: usize, floor: f64) -> DMatrix<f64> {
    let m = random_matrix(rng, n, n, 1.0);
    &m * m.transpose() + DMatrix::identity(n, n) * floor
}

/// Cart-pole: x = [p, theta, pdot, thetadot] (theta = 0 hanging down), u = [force].
pub struct CartPole {
    pub cart_mass: f64,
    pub pole_mass: f64,
    pub length: f64,
}

impl Default for CartPole {
    fn default() -> Self {
        Self {
            cart_mass: 1.0,
            pole_mass: 0.3,
            length: 0.5,
        }
    }
}

impl DynamicsFn for CartPole {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, 9.81);
        let (s, c) = (x[1].sin(), x[1].cos());
        let den = s * s * mp + mc;
        xdot[0] = x[2];
        xdot[1] = x[3];
        xdot[2] = (u[0] + s * mp * (x[3] * x[3] * l + c * g)) / den;
        xdot[3] = (-(u[0] * c) - c * s * x[3] * x[3] * (mp * l) - s * ((mc + mp) * g)) / (den * l);
    }
}

pub fn seeded(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

pub fn dvec(v: &[f64]) -> DVector<f64> {
    DVector::from_row_slice(v)
}
