//! Output structs for values and derivatives, sized once and overwritten in place.
//!
//! Derivative names follow OCS2: `dfdx` is the Jacobian with respect to `x`, `dfdux` the mixed
//! second derivative (rows `u`, columns `x`).

use crate::linalg::{axpy_matrix, zero};
use nalgebra::{DMatrix, DVector};

/// Continuous-time flow `f(x, u, t)` and its Jacobians.
#[derive(Debug, Clone)]
pub struct FlowJacobian {
    /// `f(x, u, t)`, length `nx`.
    pub f: DVector<f64>,
    /// `df/dx`, `nx x nx`.
    pub dfdx: DMatrix<f64>,
    /// `df/du`, `nx x nu`.
    pub dfdu: DMatrix<f64>,
}

impl FlowJacobian {
    /// Zeroed storage for `nx` states and `nu` inputs.
    pub fn zeros(nx: usize, nu: usize) -> Self {
        Self {
            f: DVector::zeros(nx),
            dfdx: DMatrix::zeros(nx, nx),
            dfdu: DMatrix::zeros(nx, nu),
        }
    }
}

/// A scalar function's value, gradient and Hessian with respect to `x` and `u`.
#[derive(Debug, Clone)]
pub struct CostApprox {
    /// Value.
    pub value: f64,
    /// Gradient with respect to `x`, length `nx`.
    pub dfdx: DVector<f64>,
    /// Gradient with respect to `u`, length `nu`.
    pub dfdu: DVector<f64>,
    /// Hessian block `d2f/dx2`, `nx x nx`.
    pub dfdxx: DMatrix<f64>,
    /// Mixed block `d2f/du dx`, `nu x nx`.
    pub dfdux: DMatrix<f64>,
    /// Hessian block `d2f/du2`, `nu x nu`.
    pub dfduu: DMatrix<f64>,
}

impl CostApprox {
    /// Zeroed storage for `nx` states and `nu` inputs.
    pub fn zeros(nx: usize, nu: usize) -> Self {
        Self {
            value: 0.0,
            dfdx: DVector::zeros(nx),
            dfdu: DVector::zeros(nu),
            dfdxx: DMatrix::zeros(nx, nx),
            dfdux: DMatrix::zeros(nu, nx),
            dfduu: DMatrix::zeros(nu, nu),
        }
    }

    /// Sets every entry to zero, keeping the storage.
    pub fn set_zero(&mut self) {
        self.value = 0.0;
        zero(&mut self.dfdx);
        zero(&mut self.dfdu);
        zero(&mut self.dfdxx);
        zero(&mut self.dfdux);
        zero(&mut self.dfduu);
    }

    /// `self += scale * other`, entry by entry.
    pub fn add_scaled(&mut self, scale: f64, other: &CostApprox) {
        self.value += scale * other.value;
        axpy_matrix(&mut self.dfdx, scale, &other.dfdx);
        axpy_matrix(&mut self.dfdu, scale, &other.dfdu);
        axpy_matrix(&mut self.dfdxx, scale, &other.dfdxx);
        axpy_matrix(&mut self.dfdux, scale, &other.dfdux);
        axpy_matrix(&mut self.dfduu, scale, &other.dfduu);
    }
}

/// A vector constraint `h(x, u, t)` and its Jacobians.
#[derive(Debug, Clone)]
pub struct ConstraintApprox {
    /// `h(x, u, t)`, length `nh`.
    pub h: DVector<f64>,
    /// `dh/dx`, `nh x nx`.
    pub dhdx: DMatrix<f64>,
    /// `dh/du`, `nh x nu`.
    pub dhdu: DMatrix<f64>,
}

impl ConstraintApprox {
    /// Zeroed storage.
    pub fn zeros(nh: usize, nx: usize, nu: usize) -> Self {
        Self {
            h: DVector::zeros(nh),
            dhdx: DMatrix::zeros(nh, nx),
            dhdu: DMatrix::zeros(nh, nu),
        }
    }
}

/// Second derivatives of a scalar function of `(x, u)` (for example `lambda' F(x, u)`).
#[derive(Debug, Clone)]
pub struct HessianBlock {
    /// `d2/dx2`, `nx x nx`.
    pub dfdxx: DMatrix<f64>,
    /// `d2/du dx`, `nu x nx`.
    pub dfdux: DMatrix<f64>,
    /// `d2/du2`, `nu x nu`.
    pub dfduu: DMatrix<f64>,
}

impl HessianBlock {
    /// Zeroed storage.
    pub fn zeros(nx: usize, nu: usize) -> Self {
        Self {
            dfdxx: DMatrix::zeros(nx, nx),
            dfdux: DMatrix::zeros(nu, nx),
            dfduu: DMatrix::zeros(nu, nu),
        }
    }

    /// Sets every entry to zero, keeping the storage.
    pub fn set_zero(&mut self) {
        zero(&mut self.dfdxx);
        zero(&mut self.dfdux);
        zero(&mut self.dfduu);
    }
}
