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
        let mut any_curvature = false;
        for i in 0..lin.h.len() {
            let p = self.penalty.evaluate(lin.h[i]);
            out.value += scale * p.value;
            buf.weights[i] = scale * p.d1;
            if p.d1 != 0.0 {
                any_curvature = true;
            }
            let (d1, d2) = (scale * p.d1, scale * p.d2);
            for a in 0..nx {
                let ga = lin.dhdx[(i, a)];
                if ga == 0.0 {
                    continue;
                }
                out.dfdx[a] += d1 * ga;
                let s = d2 * ga;
                for b in 0..nx {
                    out.dfdxx[(b, a)] += s * lin.dhdx[(i, b)];
                }
                for b in 0..nu {
                    out.dfdux[(b, a)] += s * lin.dhdu[(i, b)];
                }
            }
            for a in 0..nu {
                let ga = lin.dhdu[(i, a)];
                if ga == 0.0 {
                    continue;
                }
                out.dfdu[a] += d1 * ga;
                let s = d2 * ga;
                for b in 0..nu {
                    out.dfduu[(b, a)] += s * lin.dhdu[(i, b)];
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
