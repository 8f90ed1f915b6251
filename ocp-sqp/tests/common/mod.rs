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

// The cart-pole of the example, shared rather than copied.
#[path = "../../examples/cartpole.rs"]
#[allow(dead_code)]
mod cartpole_example;
#[allow(unused_imports)]
pub use cartpole_example::CartPole;

pub fn seeded(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

pub fn dvec(v: &[f64]) -> DVector<f64> {
    DVector::from_row_slice(v)
}
