//! Vector constraints `h(x, u, t) >= 0` (made soft by a [`crate::Penalty`]).

use crate::approx::{ConstraintApprox, HessianBlock};
use crate::autodiff::{
    hessian_blocks, jacobian, jacobian_rows, weighted_hessian_block, AdScratch, AutoDiff, Scalar,
    SecondOrderOut, VectorFn,
};
use crate::context::StageContext;
use crate::error::OcpError;
use crate::linalg::zero;

/// A vector constraint `h(x, u, t) >= 0` written once, generic over the scalar: the
/// user-facing trait. Wrap it in [`AutoDiff`] to get a [`Constraint`].
pub trait ConstraintFn: Send + Sync {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Number of constraint values.
    fn nh(&self) -> usize;
    /// Writes `h(x, u, t)`.
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], h: &mut [D]);
    /// How many leading entries of `ctx.params` (the problem's parameters) this term reads;
    /// 0, the default, for a term that reads none. The solver refuses to run a problem whose
    /// parameters are shorter, naming the term, instead of letting the term index past them.
    fn n_params(&self) -> usize {
        0
    }

    /// Positive scales `s_i` of the rows, for a row weighted by the state it is evaluated at
    /// but not to be optimised through that weight: see [`Constraint::frozen_row_scales`].
    /// Returns `false` (the default) when the rows are not scaled.
    fn frozen_row_scales(
        &self,
        _ctx: &StageContext,
        _x: &[f64],
        _u: &[f64],
        _scales: &mut [f64],
    ) -> bool {
        false
    }
}

/// Solver-facing vector constraint `h(x, u, t) >= 0`: object safe, `f64`.
pub trait Constraint: Send + Sync {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs (ignored at the terminal node, where `u` is empty).
    fn nu(&self) -> usize;
    /// Number of constraint values.
    fn nh(&self) -> usize;
    /// How many leading entries of `ctx.params` (the problem's parameters) this term reads;
    /// 0, the default, for a term that reads none. The solver refuses to run a problem whose
    /// parameters are shorter, naming the term, instead of letting the term index past them.
    fn n_params(&self) -> usize {
        0
    }
    /// Writes `h(x, u, t)`.
    fn value(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        scratch: &mut AdScratch,
    );
    /// Writes `h` and its Jacobians.
    fn linear_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut ConstraintApprox,
        scratch: &mut AdScratch,
    );
    /// Writes `h` and its gradients by rows: row `i` of `rows` (`nh x (nx + nu)` with
    /// `nu = u.len()`, row-major) receives `[dh_i/dx, dh_i/du]`, the same numbers as
    /// [`Constraint::linear_approximation`]'s Jacobians. Returns `false` when the term does
    /// not provide this layout (the default); the penalties' Gauss-Newton terms are then
    /// formed from [`Constraint::linear_approximation`].
    fn gradient_rows(
        &self,
        _ctx: &StageContext,
        _x: &[f64],
        _u: &[f64],
        _h: &mut [f64],
        _rows: &mut [f64],
        _scratch: &mut AdScratch,
    ) -> bool {
        false
    }

    /// Writes the second derivatives of `sum_i w_i h_i(x, u)` into `out`.
    ///
    /// Returns `false` when the term provides no second-order information (the default); the
    /// exact-Hessian solver then uses the Gauss-Newton approximation for it. Linear constraints
    /// return `true` with zeros.
    fn weighted_hessian(
        &self,
        _ctx: &StageContext,
        _x: &[f64],
        _u: &[f64],
        _w: &[f64],
        _out: &mut HessianBlock,
        _scratch: &mut AdScratch,
    ) -> bool {
        false
    }

    /// How many passes [`Constraint::weighted_hessian_pass`] takes the Hessian of
    /// [`Constraint::weighted_hessian`] in, at points of `n` variables (`x` and `u` together:
    /// a terminal node has no inputs). 1, the default: the whole of it in one.
    fn hessian_passes(&self, n: usize) -> usize {
        let _ = n;
        1
    }

    /// Pass `pass` (`< hessian_passes(x.len() + u.len())`) of [`Constraint::weighted_hessian`]: each pass
    /// writes its own entries of `out`, and all of them together what
    /// [`Constraint::weighted_hessian`] writes, the same numbers. A solver may run one pass
    /// over many points before the next (the automatic derivatives' passes are the Hessian's
    /// blocks, each in one dual-number type, whose code then stays in the instruction cache).
    /// Returns what [`Constraint::weighted_hessian`] returns, at every pass. The default runs
    /// the whole Hessian at pass 0 and nothing at the others.
    #[allow(clippy::too_many_arguments)]
    fn weighted_hessian_pass(
        &self,
        pass: usize,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        w: &[f64],
        out: &mut HessianBlock,
        scratch: &mut AdScratch,
    ) -> bool {
        if pass == 0 {
            self.weighted_hessian(ctx, x, u, w, out, scratch)
        } else {
            true
        }
    }

    /// Scales `s_i` of the rows at `(x, u)`: the term is `s_i h_i`, with `s_i` held constant
    /// in every derivative (a weight that depends on where the row is evaluated, not a
    /// function to optimise: the optimiser is not rewarded for moving the weight). Returns
    /// `false` (the default) when the rows are not scaled, and then leaves `scales` alone;
    /// the answer must be the same at every point (solvers may ask once a solve).
    ///
    /// The SQP solver evaluates the scales at each solve's first iterate and keeps them for
    /// the whole solve, line-search trial points included, so that the objective its line
    /// search and filter compare is the one the derivatives describe (scales re-evaluated at
    /// every trial point made the planner's first solves fail their line search, and scales
    /// re-evaluated at every linearisation blocked the filter: docs/safety.md). An MPC
    /// re-evaluates them at every tick. Hard constraints take the scales at the point they are
    /// evaluated at.
    fn frozen_row_scales(
        &self,
        _ctx: &StageContext,
        _x: &[f64],
        _u: &[f64],
        _scales: &mut [f64],
    ) -> bool {
        false
    }

    /// When every row reads one entry of `x` or `u` with a constant coefficient (a box:
    /// `h_i = c_i (z_i - b_i)`), those rows in order. A penalty of such a constraint then takes
    /// its Gauss-Newton term without a Jacobian (one diagonal entry a row). `None`, the
    /// default, for any other constraint.
    fn single_entry_rows(&self) -> Option<&[SingleEntryRow]> {
        None
    }
}

/// A row `h = coefficient * (z - b)` on the single entry `z` named by `target`
/// ([`Constraint::single_entry_rows`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingleEntryRow {
    /// The entry.
    pub target: BoundTarget,
    /// `dh/dz`.
    pub coefficient: f64,
}

struct ConstraintAsVectorFn<'a, T> {
    f: &'a T,
    ctx: &'a StageContext<'a>,
    nu: usize,
}

impl<T: ConstraintFn> VectorFn for ConstraintAsVectorFn<'_, T> {
    fn nx(&self) -> usize {
        self.f.nx()
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn n_out(&self) -> usize {
        self.f.nh()
    }
    fn eval<D: Scalar>(&self, z: &[D], out: &mut [D], _tmp: &mut [D]) {
        let (x, u) = z.split_at(self.f.nx());
        self.f.constraint(self.ctx, x, u, out);
    }
}

impl<T: ConstraintFn> Constraint for AutoDiff<T> {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn n_params(&self) -> usize {
        self.0.n_params()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn nh(&self) -> usize {
        self.0.nh()
    }
    fn value(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        _scratch: &mut AdScratch,
    ) {
        self.0.constraint(ctx, x, u, h)
    }
    fn frozen_row_scales(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        scales: &mut [f64],
    ) -> bool {
        self.0.frozen_row_scales(ctx, x, u, scales)
    }
    fn linear_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut ConstraintApprox,
        scratch: &mut AdScratch,
    ) {
        let g = ConstraintAsVectorFn {
            f: &self.0,
            ctx,
            nu: u.len(),
        };
        jacobian(
            &g,
            x,
            u,
            out.h.as_mut_slice(),
            &mut out.dhdx,
            &mut out.dhdu,
            scratch,
        );
    }
    fn gradient_rows(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        rows: &mut [f64],
        scratch: &mut AdScratch,
    ) -> bool {
        let g = ConstraintAsVectorFn {
            f: &self.0,
            ctx,
            nu: u.len(),
        };
        jacobian_rows(&g, x, u, h, rows, scratch);
        true
    }
    fn weighted_hessian(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        w: &[f64],
        out: &mut HessianBlock,
        scratch: &mut AdScratch,
    ) -> bool {
        // The passes in turn: `autodiff::weighted_hessian`'s blocks in its order.
        for pass in 0..self.hessian_passes(x.len() + u.len()) {
            self.weighted_hessian_pass(pass, ctx, x, u, w, out, scratch);
        }
        true
    }
    fn hessian_passes(&self, n: usize) -> usize {
        hessian_blocks(n)
    }
    fn weighted_hessian_pass(
        &self,
        pass: usize,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        w: &[f64],
        out: &mut HessianBlock,
        scratch: &mut AdScratch,
    ) -> bool {
        let g = ConstraintAsVectorFn {
            f: &self.0,
            ctx,
            nu: u.len(),
        };
        let mut value = 0.0;
        weighted_hessian_block(
            &g,
            x,
            u,
            w,
            pass,
            &mut SecondOrderOut {
                value: &mut value,
                gx: None,
                gu: None,
                hxx: &mut out.dfdxx,
                hux: &mut out.dfdux,
                huu: &mut out.dfduu,
            },
            scratch,
        );
        true
    }
}

/// Which variable a bound acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoundTarget {
    /// State entry `x[i]`.
    State(usize),
    /// Input entry `u[i]`.
    Input(usize),
}

impl BoundTarget {
    /// Whether the entry exists among `nx` states and `nu` inputs.
    pub fn fits(self, nx: usize, nu: usize) -> bool {
        match self {
            BoundTarget::State(i) => i < nx,
            BoundTarget::Input(i) => i < nu,
        }
    }
}

/// Double-sided box bounds `lo <= z_i <= hi` on chosen state and input entries, as
/// constraints `h = [z_i - lo, hi - z_i, ...] >= 0` (an infinite side is left out).
///
/// Linear, with analytic derivatives. Pair it with any [`crate::Penalty`] in a
/// [`crate::SoftConstraint`].
///
/// # Examples
/// ```
/// use ocp_core::{BoxConstraint, BoundTarget, Constraint, StageContext, AdScratch};
/// let b = BoxConstraint::new(2, 1, &[(BoundTarget::Input(0), -1.0, 1.0)]).unwrap();
/// let mut h = [0.0; 2];
/// b.value(&StageContext::at_time(0.0), &[0.0, 0.0], &[0.5], &mut h, &mut AdScratch::default());
/// assert_eq!(h, [1.5, 0.5]);
/// ```
#[derive(Debug, Clone)]
pub struct BoxConstraint {
    nx: usize,
    nu: usize,
    // (target, sign, bound): h = sign * (z - bound)
    rows: Vec<(BoundTarget, f64, f64)>,
    // The same rows as `(target, sign)`.
    entries: Vec<SingleEntryRow>,
}

impl BoxConstraint {
    /// Bounds `(target, lo, hi)` for a problem of `nx` states and `nu` inputs.
    ///
    /// # Errors
    /// When an index is out of range, `lo > hi`, a bound is NaN, or no side is finite.
    pub fn new(nx: usize, nu: usize, bounds: &[(BoundTarget, f64, f64)]) -> Result<Self, OcpError> {
        let mut rows = Vec::new();
        for (n, &(target, lo, hi)) in bounds.iter().enumerate() {
            if !target.fits(nx, nu) {
                return Err(OcpError::invalid(
                    format!("BoxConstraint bound {n}"),
                    format!("{target:?} is out of range"),
                ));
            }
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(OcpError::invalid(
                    format!("BoxConstraint bound {n}"),
                    format!("needs lo <= hi, got [{lo}, {hi}]"),
                ));
            }
            if lo.is_finite() {
                rows.push((target, 1.0, lo));
            }
            if hi.is_finite() {
                rows.push((target, -1.0, hi));
            }
        }
        if rows.is_empty() {
            return Err(OcpError::invalid("BoxConstraint", "has no finite bound"));
        }
        let entries = rows
            .iter()
            .map(|&(target, coefficient, _)| SingleEntryRow {
                target,
                coefficient,
            })
            .collect();
        Ok(Self {
            nx,
            nu,
            rows,
            entries,
        })
    }
}

impl Constraint for BoxConstraint {
    fn nx(&self) -> usize {
        self.nx
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn nh(&self) -> usize {
        self.rows.len()
    }
    fn value(
        &self,
        _ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        _scratch: &mut AdScratch,
    ) {
        for (hi, &(target, sign, bound)) in h.iter_mut().zip(&self.rows) {
            let z = match target {
                BoundTarget::State(i) => x[i],
                BoundTarget::Input(i) => u.get(i).copied().unwrap_or(bound),
            };
            *hi = sign * (z - bound);
        }
    }
    fn linear_approximation(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut ConstraintApprox,
        scratch: &mut AdScratch,
    ) {
        self.value(ctx, x, u, out.h.as_mut_slice(), scratch);
        zero(&mut out.dhdx);
        zero(&mut out.dhdu);
        for (r, &(target, sign, _)) in self.rows.iter().enumerate() {
            match target {
                BoundTarget::State(i) => out.dhdx[(r, i)] = sign,
                BoundTarget::Input(i) => {
                    if i < out.dhdu.ncols() {
                        out.dhdu[(r, i)] = sign
                    }
                }
            }
        }
    }
    fn weighted_hessian(
        &self,
        _: &StageContext,
        _: &[f64],
        _: &[f64],
        _: &[f64],
        out: &mut HessianBlock,
        _: &mut AdScratch,
    ) -> bool {
        out.set_zero();
        true
    }
    fn single_entry_rows(&self) -> Option<&[SingleEntryRow]> {
        Some(&self.entries)
    }
}
