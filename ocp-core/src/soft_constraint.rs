//! Soft constraint = vector constraint `h(x, u, t) >= 0` + scalar penalty `P`.

use crate::approx::{ConstraintApprox, CostApprox, HessianBlock};
use crate::autodiff::AdScratch;
use crate::constraint::Constraint;
use crate::context::StageContext;
use crate::penalty::Penalty;
use nalgebra::DVector;

/// How second derivatives of a penalised constraint are formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Curvature {
    /// `grad h^T P''(h) grad h` only (eq. 53): always positive semi-definite.
    #[default]
    GaussNewton,
    /// Adds `sum_i P'(h_i) grad^2 h_i` where the constraint provides it: exact, possibly
    /// indefinite (the solver convexifies the stage block).
    Exact,
}

/// A penalised vector constraint: contributes `sum_i P(h_i(x, u, t))` to the stage cost.
pub struct SoftConstraint {
    constraint: Box<dyn Constraint>,
    penalty: Box<dyn Penalty>,
}

/// Storage a [`SoftConstraint`] works in at one node, made once by
/// [`SoftConstraint::buffers`].
#[derive(Debug, Clone)]
pub struct SoftConstraintBuffers {
    /// `h` and its Jacobians from the last evaluation.
    pub lin: ConstraintApprox,
    /// Second derivatives of `sum_i P'(h_i) h_i`.
    pub hess: HessianBlock,
    /// `P'(h_i)`, the weights of that sum.
    pub weights: DVector<f64>,
    /// One row of `[dh/dx, dh/du]`, gathered contiguously for the rank-one updates.
    row: Vec<f64>,
    /// Indices of that row's non-zero entries (the first `count` of them; fixed length, so a
    /// clone keeps its storage).
    nonzero: Vec<usize>,
}

impl SoftConstraint {
    /// Pairs a constraint with a penalty.
    pub fn new(constraint: impl Constraint + 'static, penalty: impl Penalty + 'static) -> Self {
        Self {
            constraint: Box::new(constraint),
            penalty: Box::new(penalty),
        }
    }

    /// The constraint.
    pub fn constraint(&self) -> &dyn Constraint {
        self.constraint.as_ref()
    }

    /// The penalty.
    pub fn penalty(&self) -> &dyn Penalty {
        self.penalty.as_ref()
    }

    /// Number of constraint values.
    pub fn nh(&self) -> usize {
        self.constraint.nh()
    }

    /// Buffers for `nx` states and `nu` inputs (`nu = 0` at the terminal node).
    pub fn buffers(&self, nx: usize, nu: usize) -> SoftConstraintBuffers {
        let nh = self.constraint.nh();
        SoftConstraintBuffers {
            lin: ConstraintApprox::zeros(nh, nx, nu),
            hess: HessianBlock::zeros(nx, nu),
            weights: DVector::zeros(nh),
            row: vec![0.0; nx + nu],
            nonzero: vec![0; nx + nu],
        }
    }

    /// Penalty total `sum_i P(h_i)`; `h` receives the constraint values.
    pub fn value(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        scratch: &mut AdScratch,
    ) -> f64 {
        self.constraint.value(ctx, x, u, h, scratch);
        h.iter().map(|&hi| self.penalty.value(hi)).sum()
    }

    /// Value, gradient and Hessian of the penalty total, overwriting `out`.
    pub fn quadratic_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        curvature: Curvature,
        buf: &mut SoftConstraintBuffers,
        out: &mut CostApprox,
        scratch: &mut AdScratch,
    ) {
        out.set_zero();
        self.add_quadratic_approximation(ctx, x, u, curvature, 1.0, buf, out, scratch);
    }

    /// Adds `scale` times the value, gradient and Hessian of the penalty total to `out` (the
    /// solver accumulates every term of a node this way, without intermediate copies).
    pub fn add_quadratic_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        curvature: Curvature,
        scale: f64,
        buf: &mut SoftConstraintBuffers,
        out: &mut CostApprox,
        scratch: &mut AdScratch,
    ) {
        self.constraint
            .linear_approximation(ctx, x, u, &mut buf.lin, scratch);
        let (nx, nu) = (x.len(), u.len());
        let lin = &buf.lin;
        let n = nx + nu;
        let mut any_curvature = false;
        // Gauss-Newton accumulation `P'' g g^T`, one rank-one update per row on the non-zero
        // entries of its gradient `g = [dh_i/dx, dh_i/du]`, column by contiguous column.
        let (hxx, hux, huu) = (
            out.dfdxx.as_mut_slice(),
            out.dfdux.as_mut_slice(),
            out.dfduu.as_mut_slice(),
        );
        for i in 0..lin.h.len() {
            let p = self.penalty.evaluate(lin.h[i]);
            out.value += scale * p.value;
            buf.weights[i] = scale * p.d1;
            if p.d1 != 0.0 {
                any_curvature = true;
            }
            let (d1, d2) = (scale * p.d1, scale * p.d2);
            let mut count = 0;
            for a in 0..n {
                let g = if a < nx {
                    lin.dhdx[(i, a)]
                } else {
                    lin.dhdu[(i, a - nx)]
                };
                buf.row[a] = g;
                if g != 0.0 {
                    buf.nonzero[count] = a;
                    count += 1;
                }
            }
            let g = &buf.row[..n];
            for &a in &buf.nonzero[..count] {
                let s = d2 * g[a];
                if a < nx {
                    out.dfdx[a] += d1 * g[a];
                    if s != 0.0 {
                        for (c, gb) in hxx[a * nx..(a + 1) * nx].iter_mut().zip(&g[..nx]) {
                            *c += s * gb;
                        }
                        for (c, gb) in hux[a * nu..(a + 1) * nu].iter_mut().zip(&g[nx..]) {
                            *c += s * gb;
                        }
                    }
                } else {
                    let au = a - nx;
                    out.dfdu[au] += d1 * g[a];
                    if s != 0.0 {
                        for (c, gb) in huu[au * nu..(au + 1) * nu].iter_mut().zip(&g[nx..]) {
                            *c += s * gb;
                        }
                    }
                }
            }
        }
        if curvature == Curvature::Exact
            && any_curvature
            && self.constraint.weighted_hessian(
                ctx,
                x,
                u,
                buf.weights.as_slice(),
                &mut buf.hess,
                scratch,
            )
        {
            out.dfdxx += &buf.hess.dfdxx;
            out.dfdux += &buf.hess.dfdux;
            out.dfduu += &buf.hess.dfduu;
        }
    }
}
