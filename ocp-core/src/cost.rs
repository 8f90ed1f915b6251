//! Costs: quadratic tracking against the reference, and general user costs.

use crate::approx::CostApprox;
use crate::autodiff::{weighted_hessian, AdScratch, AutoDiff, Scalar, SecondOrderOut, VectorFn};
use crate::context::StageContext;
use crate::error::OcpError;
use crate::linalg::{copy, zero};
use nalgebra::DMatrix;

/// A scalar cost `l(x, u, t)` written once, generic over the scalar: the user-facing trait.
///
/// Wrap it in [`AutoDiff`] to get a [`Cost`] whose gradient and exact Hessian come from
/// hyper-dual numbers. For a terminal cost `u` is empty and `nu()` is ignored.
pub trait CostFn: Send + Sync {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// The cost's value.
    fn cost<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D]) -> D;
    /// How many leading entries of `ctx.params` (the problem's parameters) this term reads;
    /// 0, the default, for a term that reads none. The solver refuses to run a problem whose
    /// parameters are shorter, naming the term, instead of letting the term index past them.
    fn n_params(&self) -> usize {
        0
    }
}

/// Solver-facing cost term: object safe, `f64`, derivatives into caller-owned storage.
///
/// The solver multiplies stage costs by the interval length `dt`; terminal costs are used as
/// they are. The solver calls its methods with `x` of `nx` entries and `u` of `nu` (none at
/// the terminal node); an implementation may index them freely, and may panic when called
/// directly with shorter slices.
pub trait Cost: Send + Sync {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs (ignored for terminal costs).
    fn nu(&self) -> usize;
    /// How many leading entries of `ctx.params` (the problem's parameters) this term reads;
    /// 0, the default, for a term that reads none. The solver refuses to run a problem whose
    /// parameters are shorter, naming the term, instead of letting the term index past them.
    fn n_params(&self) -> usize {
        0
    }
    /// The cost's value.
    fn value(&self, ctx: &StageContext, x: &[f64], u: &[f64], scratch: &mut AdScratch) -> f64;
    /// Value, gradient and Hessian at `(x, u)`, overwriting `out`.
    fn quadratic_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut CostApprox,
        scratch: &mut AdScratch,
    );
}

/// `1/2 |x - x_ref(t)|^2_Q + 1/2 |u - u_ref(t)|^2_R`, the reference taken from the problem's
/// [`crate::ReferenceTrajectory`] (through [`StageContext::x_ref`], [`StageContext::u_ref`]).
///
/// With `R` of size `0 x 0` it is a terminal cost. Its Hessian is exact (and constant).
///
/// # Examples
/// ```
/// use nalgebra::DMatrix;
/// use ocp_core::{Cost, QuadraticTrackingCost, StageContext, AdScratch};
/// let cost = QuadraticTrackingCost::new(DMatrix::identity(2, 2), DMatrix::identity(1, 1) * 0.1).unwrap();
/// let ctx = StageContext { x_ref: &[1.0, 0.0], u_ref: &[0.0], ..StageContext::at_time(0.0) };
/// let v = cost.value(&ctx, &[2.0, 0.0], &[1.0], &mut AdScratch::default());
/// assert!((v - 0.55).abs() < 1e-12);
/// ```
#[derive(Debug, Clone)]
pub struct QuadraticTrackingCost {
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    /// Both weights are diagonal: values and gradients take O(n), not O(n^2).
    diagonal: bool,
}

fn is_diagonal(m: &DMatrix<f64>) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| i == j || m[(i, j)] == 0.0))
}

fn check_weight(name: &str, m: &DMatrix<f64>) -> Result<(), OcpError> {
    if !m.is_square() {
        return Err(OcpError::invalid(
            name,
            format!("must be square, is {}x{}", m.nrows(), m.ncols()),
        ));
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(OcpError::invalid(name, "has a non-finite entry"));
    }
    let scale = 1.0 + m.abs().max();
    if (m - m.transpose()).abs().max() > 1e-12 * scale {
        return Err(OcpError::invalid(name, "must be symmetric"));
    }
    if m.nrows() > 0 {
        // A weight with a negative eigenvalue makes the objective unbounded below along it:
        // the solver could only fail (or report a meaningless optimum), so refuse it here.
        let least = m.clone().symmetric_eigenvalues().min();
        if least < -1e-12 * scale {
            return Err(OcpError::invalid(
                name,
                format!("must be positive semidefinite, has the eigenvalue {least:e}"),
            ));
        }
    }
    Ok(())
}

impl QuadraticTrackingCost {
    /// A stage cost with state weight `q` (`nx x nx`) and input weight `r` (`nu x nu`).
    ///
    /// # Errors
    /// When a weight is not square, not symmetric, not finite or not positive semidefinite
    /// (a negative weight makes the objective unbounded below).
    pub fn new(q: DMatrix<f64>, r: DMatrix<f64>) -> Result<Self, OcpError> {
        check_weight("QuadraticTrackingCost::q", &q)?;
        check_weight("QuadraticTrackingCost::r", &r)?;
        let diagonal = is_diagonal(&q) && is_diagonal(&r);
        Ok(Self { q, r, diagonal })
    }

    /// A terminal cost `1/2 |x - x_ref(T)|^2_Qf`.
    ///
    /// # Errors
    /// As [`QuadraticTrackingCost::new`].
    pub fn terminal(qf: DMatrix<f64>) -> Result<Self, OcpError> {
        Self::new(qf, DMatrix::zeros(0, 0))
    }

    /// A stage cost with diagonal weights.
    ///
    /// # Errors
    /// As [`QuadraticTrackingCost::new`].
    pub fn diagonal(q: &[f64], r: &[f64]) -> Result<Self, OcpError> {
        Self::new(
            DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(q)),
            DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(r)),
        )
    }

    /// State weight.
    pub fn q(&self) -> &DMatrix<f64> {
        &self.q
    }

    /// Input weight.
    pub fn r(&self) -> &DMatrix<f64> {
        &self.r
    }
}

#[inline]
fn err(v: &[f64], reference: &[f64], i: usize) -> f64 {
    v[i] - reference.get(i).copied().unwrap_or(0.0)
}

fn quad_form(w: &DMatrix<f64>, diagonal: bool, v: &[f64], reference: &[f64]) -> f64 {
    let n = w.nrows();
    // Entry (i, j) at `i + n j` of the column-major slice (nalgebra's checked 2-D index costs
    // several times more).
    let ws = w.as_slice();
    if diagonal {
        return 0.5
            * (0..n)
                .map(|i| {
                    let e = err(v, reference, i);
                    ws[i * (n + 1)] * e * e
                })
                .sum::<f64>();
    }
    let mut s = 0.0;
    for j in 0..n {
        let ej = err(v, reference, j);
        if ej == 0.0 {
            continue;
        }
        let mut c = 0.0;
        for i in 0..n {
            c += ws[i + n * j] * err(v, reference, i);
        }
        s += ej * c;
    }
    0.5 * s
}

impl Cost for QuadraticTrackingCost {
    fn nx(&self) -> usize {
        self.q.nrows()
    }
    fn nu(&self) -> usize {
        self.r.nrows()
    }
    fn value(&self, ctx: &StageContext, x: &[f64], u: &[f64], _scratch: &mut AdScratch) -> f64 {
        let mut v = quad_form(&self.q, self.diagonal, x, ctx.x_ref);
        if !u.is_empty() {
            v += quad_form(&self.r, self.diagonal, u, ctx.u_ref);
        }
        v
    }
    fn quadratic_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut CostApprox,
        scratch: &mut AdScratch,
    ) {
        out.value = self.value(ctx, x, u, scratch);
        let nx = self.q.nrows();
        let qs = self.q.as_slice();
        for i in 0..nx {
            out.dfdx[i] = if self.diagonal {
                qs[i * (nx + 1)] * err(x, ctx.x_ref, i)
            } else {
                (0..nx).map(|j| qs[i + nx * j] * err(x, ctx.x_ref, j)).sum()
            };
        }
        copy(&mut out.dfdxx, &self.q);
        zero(&mut out.dfdux);
        if u.is_empty() {
            return;
        }
        let nu = self.r.nrows();
        let rs = self.r.as_slice();
        for i in 0..nu {
            out.dfdu[i] = if self.diagonal {
                rs[i * (nu + 1)] * err(u, ctx.u_ref, i)
            } else {
                (0..nu).map(|j| rs[i + nu * j] * err(u, ctx.u_ref, j)).sum()
            };
        }
        copy(&mut out.dfduu, &self.r);
    }
}

struct CostAsVectorFn<'a, T> {
    f: &'a T,
    ctx: &'a StageContext<'a>,
    nu: usize,
}

impl<T: CostFn> VectorFn for CostAsVectorFn<'_, T> {
    fn nx(&self) -> usize {
        self.f.nx()
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn n_out(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, z: &[D], out: &mut [D], _tmp: &mut [D]) {
        let (x, u) = z.split_at(self.f.nx());
        out[0] = self.f.cost(self.ctx, x, u);
    }
}

impl<T: CostFn> Cost for AutoDiff<T> {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn n_params(&self) -> usize {
        self.0.n_params()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn value(&self, ctx: &StageContext, x: &[f64], u: &[f64], _scratch: &mut AdScratch) -> f64 {
        self.0.cost(ctx, x, u)
    }
    fn quadratic_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut CostApprox,
        scratch: &mut AdScratch,
    ) {
        let g = CostAsVectorFn {
            f: &self.0,
            ctx,
            nu: u.len(),
        };
        weighted_hessian(
            &g,
            x,
            u,
            &[1.0],
            SecondOrderOut {
                value: &mut out.value,
                gx: Some(out.dfdx.as_mut_slice()),
                gu: Some(out.dfdu.as_mut_slice()),
                hxx: &mut out.dfdxx,
                hux: &mut out.dfdux,
                huu: &mut out.dfduu,
            },
            scratch,
        );
    }
}
