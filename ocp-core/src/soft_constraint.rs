//! Soft constraint = vector constraint `h(x, u, t) >= 0` + scalar penalty `P`.

use crate::approx::{ConstraintApprox, CostApprox, HessianBlock};
use crate::autodiff::AdScratch;
use crate::constraint::{BoundTarget, Constraint, SingleEntryRow};
use crate::context::StageContext;
use crate::linalg::axpy_matrix;
use crate::penalty::{Penalty, PenaltyValue};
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
    exact_curvature: bool,
}

/// Storage a [`SoftConstraint`] works in at one node, made once by
/// [`SoftConstraint::buffers`].
#[derive(Debug, Clone)]
pub struct SoftConstraintBuffers {
    /// `h` from the last evaluation (times the rows' frozen scales, where the constraint
    /// scales them), and its unscaled Jacobians where the constraint gives no gradient rows
    /// ([`Constraint::gradient_rows`]) and reads more than single entries.
    pub lin: ConstraintApprox,
    /// Second derivatives of `sum_i P'(h_i) h_i`.
    pub hess: HessianBlock,
    /// `P'(h_i)` (times the row's frozen scale, where the constraint scales its rows and the
    /// exact curvature was formed), the weights of that sum.
    pub weights: DVector<f64>,
    /// The rows `[dh_i/dx, dh_i/du]`, contiguous (row-major), for the Gauss-Newton sums.
    rows: Vec<f64>,
    /// The penalty of each row at the last linearisation.
    penalties: Vec<PenaltyValue>,
    /// `scale P''(h_i)` of each row at the last linearisation, the Gauss-Newton weights.
    curvatures: Vec<f64>,
    /// The rows' scales ([`Constraint::frozen_row_scales`]) of the last refresh, or of the
    /// last linearisation while none was made, kept for
    /// [`SoftConstraint::value_at_frozen_scales`].
    scales: Vec<f64>,
    /// Whether the constraint scaled its rows there.
    scaled: bool,
    /// Whether the scales are frozen by a refresh: later linearisations use them instead of
    /// evaluating new ones. Fresh buffers are not frozen, so a standalone linearisation takes
    /// the scales at its own point.
    frozen: bool,
    /// Whether the last [`SoftConstraint::add_gauss_newton_part`] left an exact curvature term
    /// to form ([`SoftConstraint::exact_curvature_pass`]) and add
    /// ([`SoftConstraint::add_exact_curvature`]).
    curvature_pending: bool,
    /// Whether every pass so far formed its share of `hess` (the constraint gives second
    /// derivatives).
    curvature_given: bool,
}

impl SoftConstraintBuffers {
    /// Marks the rows unscaled and frozen, as [`SoftConstraint::refresh_row_scales`] would for
    /// a constraint without row scales (whether a constraint scales its rows does not depend
    /// on the point: [`Constraint::frozen_row_scales`]).
    pub fn freeze_unscaled(&mut self) {
        self.scaled = false;
        self.frozen = true;
    }

    /// Whether the last linearisation or refresh scaled the rows.
    pub fn scaled(&self) -> bool {
        self.scaled
    }

    /// The rows [`SoftConstraint::gauss_newton_rows`] left (`lin.h`) and the slots for their
    /// penalties, which [`SoftConstraint::add_gauss_newton_from_penalties`] reads: for a
    /// solver that evaluates the penalties of many nodes' rows at once
    /// ([`SoftConstraint::penalty_rows`]).
    pub fn rows_and_penalties(&mut self) -> (&[f64], &mut [PenaltyValue]) {
        let nh = self.lin.h.len();
        (&self.lin.h.as_slice()[..nh], &mut self.penalties[..nh])
    }
}

impl SoftConstraint {
    /// Pairs a constraint with a penalty.
    pub fn new(constraint: impl Constraint + 'static, penalty: impl Penalty + 'static) -> Self {
        Self {
            constraint: Box::new(constraint),
            penalty: Box::new(penalty),
            exact_curvature: true,
        }
    }

    /// Whether the exact-Hessian modes add this term's own curvature `sum_i P'(h_i) grad^2 h_i`
    /// (the default). Switched off, the term contributes its Gauss-Newton curvature only, in
    /// every mode, and its second derivatives are never evaluated: worth it for a term whose
    /// curvature is small beside the rest of the stage's Hessian, where it costs an
    /// exact-Hessian iteration much and buys its convergence little (the planner's barrier
    /// terms: docs/performance.md, session 19).
    pub fn exact_curvature(&self) -> bool {
        self.exact_curvature
    }

    /// Sets [`SoftConstraint::exact_curvature`].
    pub fn set_exact_curvature(&mut self, on: bool) {
        self.exact_curvature = on;
    }

    /// [`SoftConstraint::set_exact_curvature`] by value, for building.
    pub fn with_exact_curvature(mut self, on: bool) -> Self {
        self.exact_curvature = on;
        self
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
            penalties: vec![
                PenaltyValue {
                    value: 0.0,
                    d1: 0.0,
                    d2: 0.0
                };
                nh
            ],
            rows: vec![0.0; nh * (nx + nu)],
            curvatures: vec![0.0; nh],
            scales: vec![1.0; nh],
            scaled: false,
            frozen: false,
            curvature_pending: false,
            curvature_given: false,
        }
    }

    /// Penalty total `sum_i P(s_i h_i)`; `h` receives the (scaled) constraint values, with
    /// the row scales `s_i` of [`Constraint::frozen_row_scales`] evaluated at `(x, u)`.
    pub fn value(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        scratch: &mut AdScratch,
    ) -> f64 {
        self.constraint.value(ctx, x, u, h, scratch);
        let s = scratch.reals(h.len());
        if self.constraint.frozen_row_scales(ctx, x, u, s) {
            for (h, s) in h.iter_mut().zip(s.iter()) {
                *h *= s;
            }
        }
        self.penalty_total(h, scratch)
    }

    /// [`SoftConstraint::value`] with the row scales of the last linearisation in `buf`
    /// instead of scales at `(x, u)`: what a line search compares with that linearisation's
    /// point.
    pub fn value_at_frozen_scales(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        buf: &SoftConstraintBuffers,
        scratch: &mut AdScratch,
    ) -> f64 {
        self.rows_at_frozen_scales(ctx, x, u, h, buf, scratch);
        self.penalty_total(h, scratch)
    }

    /// The first half of [`SoftConstraint::value_at_frozen_scales`]: `h` receives the rows it
    /// penalises (the constraint values times the frozen row scales in `buf`), and no penalty
    /// is evaluated. With [`SoftConstraint::penalty_values`] over the rows of many nodes at
    /// once, the sum of each node's part is bitwise its `value_at_frozen_scales`.
    pub fn rows_at_frozen_scales(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        buf: &SoftConstraintBuffers,
        scratch: &mut AdScratch,
    ) {
        self.constraint.value(ctx, x, u, h, scratch);
        if buf.scaled {
            for (h, s) in h.iter_mut().zip(&buf.scales) {
                *h *= s;
            }
        }
    }

    /// `out[i] = P(h[i])` for every row (`out` as long as `h`): the rows may be those of many
    /// nodes, so that a penalty with a batched elementary function (the relaxed barrier's
    /// logarithm) takes them together; bitwise the penalty of each row on its own.
    pub fn penalty_values(&self, h: &[f64], out: &mut [f64]) {
        self.penalty.values(h, out);
    }

    /// `sum_i P(h_i)` of the values `h`.
    #[inline]
    fn penalty_total(&self, h: &[f64], scratch: &mut AdScratch) -> f64 {
        let p = scratch.reals(h.len());
        self.penalty.values(h, p);
        p.iter().sum()
    }

    /// Evaluates the row scales ([`Constraint::frozen_row_scales`]) at `(x, u)` into `buf`
    /// and freezes them there: later linearisations and
    /// [`SoftConstraint::value_at_frozen_scales`] with `buf` use them. The SQP solver refreshes
    /// every node's scales at the first iterate of each solve, so that one solve minimises one
    /// objective (its filter compares values across iterations).
    #[inline]
    pub fn refresh_row_scales(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        buf: &mut SoftConstraintBuffers,
    ) {
        buf.scaled = self
            .constraint
            .frozen_row_scales(ctx, x, u, &mut buf.scales);
        buf.frozen = true;
    }

    /// Evaluates the row scales at `(x, u)` into `buf` (unless they are frozen) and applies
    /// them to the values in `buf.lin.h` and to the first `n` entries of each row of `rows`
    /// (none for the single-entry path).
    #[inline(always)]
    fn apply_row_scales(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        buf: &mut SoftConstraintBuffers,
        n: usize,
    ) {
        if !buf.frozen {
            buf.scaled = self
                .constraint
                .frozen_row_scales(ctx, x, u, &mut buf.scales);
        }
        if !buf.scaled {
            return;
        }
        for (i, &s) in buf.scales.iter().enumerate() {
            buf.lin.h[i] *= s;
            for g in &mut buf.rows[i * n..(i + 1) * n] {
                *g *= s;
            }
        }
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
    ///
    /// The same as [`SoftConstraint::add_gauss_newton_part`], then every
    /// [`SoftConstraint::exact_curvature_pass`] and [`SoftConstraint::add_exact_curvature`],
    /// which a solver may instead run one part at a time over many points.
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
        self.add_gauss_newton_part(ctx, x, u, curvature, scale, buf, out, scratch);
        for pass in 0..self.exact_curvature_passes(buf, x.len() + u.len()) {
            self.exact_curvature_pass(pass, ctx, x, u, buf, scratch);
        }
        self.add_exact_curvature(buf, out);
    }

    /// The first part of [`SoftConstraint::add_quadratic_approximation`]: the values, the
    /// gradient and the Gauss-Newton term `P'' g g^T` added to `out`, and with
    /// [`Curvature::Exact`] the weights of the exact curvature term kept in `buf` for the
    /// passes that form it. The same as [`SoftConstraint::gauss_newton_rows`], the penalties of
    /// the rows it leaves in `buf` ([`SoftConstraint::penalty_rows`]) and
    /// [`SoftConstraint::add_gauss_newton_from_penalties`] in turn, which a solver may run over
    /// many nodes a phase at a time.
    #[allow(clippy::too_many_arguments)]
    pub fn add_gauss_newton_part(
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
        self.gauss_newton_rows(ctx, x, u, buf, scratch);
        let (h, p) = buf.rows_and_penalties();
        self.penalty.evaluate_rows(h, p);
        self.add_gauss_newton_from_penalties(x, u, curvature, scale, buf, out);
    }

    /// The rows' phase of [`SoftConstraint::add_gauss_newton_part`]: the values `buf.lin.h`
    /// (times their row scales) and, unless each row reads one entry
    /// ([`Constraint::single_entry_rows`]), their gradients, in `buf`.
    pub fn gauss_newton_rows(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        buf: &mut SoftConstraintBuffers,
        scratch: &mut AdScratch,
    ) {
        if self.constraint.single_entry_rows().is_some() {
            self.constraint
                .value(ctx, x, u, buf.lin.h.as_mut_slice(), scratch);
            self.apply_row_scales(ctx, x, u, buf, 0);
            return;
        }
        let (nx, nu) = (x.len(), u.len());
        let n = nx + nu;
        let nh = buf.lin.h.len();
        // The rows `g = [dh_i/dx, dh_i/du]`, from the constraint directly where it gives them
        // (automatic derivatives: each output's dual part), else gathered from its Jacobians.
        let rows = &mut buf.rows[..nh * n];
        let by_rows =
            self.constraint
                .gradient_rows(ctx, x, u, buf.lin.h.as_mut_slice(), rows, scratch);
        if !by_rows {
            self.constraint
                .linear_approximation(ctx, x, u, &mut buf.lin, scratch);
            let (dhdx, dhdu) = (buf.lin.dhdx.as_slice(), buf.lin.dhdu.as_slice());
            for i in 0..nh {
                let row = &mut rows[i * n..(i + 1) * n];
                for a in 0..nx {
                    row[a] = dhdx[i + a * nh];
                }
                for a in 0..nu {
                    row[nx + a] = dhdu[i + a * nh];
                }
            }
        }
        self.apply_row_scales(ctx, x, u, buf, n);
    }

    /// `out[i] = (P(h_i), P'(h_i), P''(h_i))` for rows `h` of any number of nodes (bitwise the
    /// penalty of each row on its own): the middle phase of
    /// [`SoftConstraint::add_gauss_newton_part`], whose rows [`SoftConstraint::gauss_newton_rows`]
    /// leaves in `buf.lin.h` and whose results go to `buf.penalties`.
    pub fn penalty_rows(&self, h: &[f64], out: &mut [PenaltyValue]) {
        self.penalty.evaluate_rows(h, out);
    }

    /// The last phase of [`SoftConstraint::add_gauss_newton_part`], from the rows
    /// [`SoftConstraint::gauss_newton_rows`] left in `buf` and their penalties in
    /// `buf.penalties`: the value, the gradient and the Gauss-Newton term added to `out`.
    pub fn add_gauss_newton_from_penalties(
        &self,
        x: &[f64],
        u: &[f64],
        curvature: Curvature,
        scale: f64,
        buf: &mut SoftConstraintBuffers,
        out: &mut CostApprox,
    ) {
        if let Some(rows) = self.constraint.single_entry_rows() {
            self.add_single_entry_approximation(u.len(), curvature, scale, rows, buf, out);
            return;
        }
        let n = x.len() + u.len();
        let nh = buf.lin.h.len();
        let mut any_curvature = false;
        for i in 0..nh {
            let (d1, d2) =
                Self::row_penalty(buf.penalties[i], scale, &mut out.value, &mut buf.weights[i]);
            any_curvature |= d1 != 0.0;
            buf.curvatures[i] = d2;
        }
        // Gauss-Newton accumulation `P'' g g^T` of all rows at once, a column of the blocks at
        // a time (each cell receives the rows' products in the rows' order, as one rank-one
        // update per row would give it, but the column stays in registers across the rows).
        let mut sums = RowSums {
            gx: out.dfdx.as_mut_slice(),
            gu: out.dfdu.as_mut_slice(),
            hxx: out.dfdxx.as_mut_slice(),
            hux: out.dfdux.as_mut_slice(),
            huu: out.dfduu.as_mut_slice(),
        };
        sums.add_rows(
            x.len(),
            buf.weights.as_slice(),
            &buf.curvatures,
            &buf.rows[..nh * n],
        );
        self.prepare_exact_curvature(curvature, any_curvature, buf);
    }

    /// [`SoftConstraint::add_gauss_newton_from_penalties`] for a constraint whose rows each
    /// read one entry (`rows`, from [`Constraint::single_entry_rows`]): the gradient and the
    /// diagonal of the Gauss-Newton term row by row, no Jacobian (the same sums, in the same
    /// order, as the general path's rank-one updates of one non-zero). `buf.lin.h` has the
    /// values; its Jacobians are not written.
    fn add_single_entry_approximation(
        &self,
        nu: usize,
        curvature: Curvature,
        scale: f64,
        rows: &[SingleEntryRow],
        buf: &mut SoftConstraintBuffers,
        out: &mut CostApprox,
    ) {
        let mut any_curvature = false;
        for (i, row) in rows.iter().enumerate() {
            let (d1, d2) =
                Self::row_penalty(buf.penalties[i], scale, &mut out.value, &mut buf.weights[i]);
            any_curvature |= d1 != 0.0;
            let c = if buf.scaled {
                row.coefficient * buf.scales[i]
            } else {
                row.coefficient
            };
            match row.target {
                BoundTarget::State(j) => {
                    out.dfdx[j] += d1 * c;
                    out.dfdxx[(j, j)] += (d2 * c) * c;
                }
                // No input at the terminal node: the row has no gradient there.
                BoundTarget::Input(j) if j < nu => {
                    out.dfdu[j] += d1 * c;
                    out.dfduu[(j, j)] += (d2 * c) * c;
                }
                BoundTarget::Input(_) => {}
            }
        }
        self.prepare_exact_curvature(curvature, any_curvature, buf);
    }

    /// One row's penalty `p = P(h)`: adds `scale P(h)` to `value`, sets `weight = scale P'(h)`
    /// and returns `(scale P'(h), scale P''(h))`.
    #[inline]
    fn row_penalty(p: PenaltyValue, scale: f64, value: &mut f64, weight: &mut f64) -> (f64, f64) {
        *value += scale * p.value;
        *weight = scale * p.d1;
        (scale * p.d1, scale * p.d2)
    }

    /// Whether an exact curvature term is to be formed after the Gauss-Newton part, and its
    /// weights: `P'(s_i h_i) s_i` where the rows are `s_i h_i` with `s_i` constant.
    #[inline(always)]
    fn prepare_exact_curvature(
        &self,
        curvature: Curvature,
        any_curvature: bool,
        buf: &mut SoftConstraintBuffers,
    ) {
        buf.curvature_pending =
            curvature == Curvature::Exact && self.exact_curvature && any_curvature;
        buf.curvature_given = false;
        if buf.curvature_pending && buf.scaled {
            // The rows are `s_i h_i` with `s_i` constant: `sum_i P'(s_i h_i) s_i grad^2 h_i`.
            for (w, s) in buf.weights.iter_mut().zip(&buf.scales) {
                *w *= s;
            }
        }
    }

    /// How many [`SoftConstraint::exact_curvature_pass`]es the last
    /// [`SoftConstraint::add_gauss_newton_part`] into `buf` left, at a point of `n` variables
    /// (0 when it left no exact curvature term: Gauss-Newton, a term without it, or no row
    /// with `P' != 0`).
    pub fn exact_curvature_passes(&self, buf: &SoftConstraintBuffers, n: usize) -> usize {
        if buf.curvature_pending {
            self.constraint.hessian_passes(n)
        } else {
            0
        }
    }

    /// Pass `pass` of the exact curvature term `sum_i P'(h_i) grad^2 h_i`, into `buf` (at the
    /// point of the last [`SoftConstraint::add_gauss_newton_part`] into it; see
    /// [`Constraint::weighted_hessian_pass`]).
    pub fn exact_curvature_pass(
        &self,
        pass: usize,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        buf: &mut SoftConstraintBuffers,
        scratch: &mut AdScratch,
    ) {
        let given = self.constraint.weighted_hessian_pass(
            pass,
            ctx,
            x,
            u,
            buf.weights.as_slice(),
            &mut buf.hess,
            scratch,
        );
        buf.curvature_given = given && (pass == 0 || buf.curvature_given);
    }

    /// The last part of [`SoftConstraint::add_quadratic_approximation`]: the exact curvature
    /// term its passes formed in `buf`, added to `out` (nothing when none was left to form or
    /// the constraint gives no second derivatives).
    pub fn add_exact_curvature(&self, buf: &mut SoftConstraintBuffers, out: &mut CostApprox) {
        if buf.curvature_pending && buf.curvature_given {
            axpy_matrix(&mut out.dfdxx, 1.0, &buf.hess.dfdxx);
            axpy_matrix(&mut out.dfdux, 1.0, &buf.hess.dfdux);
            axpy_matrix(&mut out.dfduu, 1.0, &buf.hess.dfduu);
        }
        buf.curvature_pending = false;
    }
}

/// A node's gradient and Hessian blocks (column-major; the mixed block `d2/du dx`, `nu x
/// nx`), to which the Gauss-Newton terms of penalised rows are added.
struct RowSums<'a> {
    gx: &'a mut [f64],
    gu: &'a mut [f64],
    hxx: &'a mut [f64],
    hux: &'a mut [f64],
    huu: &'a mut [f64],
}

impl RowSums<'_> {
    /// Adds `sum_i d1_i g_i` and `sum_i d2_i g_i g_i^T` for the rows `g_i = [gx_i, gu_i]`
    /// (`rows`, row-major, `nx + nu` entries each). Every cell receives the rows' products in
    /// the rows' order, and a column `a` skips the rows with `d2_i g_ia = 0`: the sums of one
    /// rank-one update per row, formed a column at a time. Stages of up to 16 states and 8
    /// inputs take a kernel compiled for their size (the column in registers across the
    /// rows); larger ones the general loops, which do the same operations in the same order.
    #[inline]
    fn add_rows(&mut self, nx: usize, d1: &[f64], d2: &[f64], rows: &[f64]) {
        let nu = self.gu.len();
        macro_rules! sizes {
            ($(($nx:literal, [$($nu:literal),*])),*) => {
                match (nx, nu) {
                    $($(($nx, $nu) => self.add_rows_fixed::<$nx, $nu>(d1, d2, rows),)*)*
                    _ => self.add_rows_any(nx, d1, d2, rows),
                }
            };
        }
        sizes!(
            (1, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (2, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (3, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (4, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (5, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (6, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (7, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (8, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (9, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (10, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (11, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (12, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (13, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (14, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (15, [0, 1, 2, 3, 4, 5, 6, 7, 8]),
            (16, [0, 1, 2, 3, 4, 5, 6, 7, 8])
        )
    }

    /// [`RowSums::add_rows`] for `NX` states and `NU` inputs.
    #[inline(always)]
    fn add_rows_fixed<const NX: usize, const NU: usize>(
        &mut self,
        d1: &[f64],
        d2: &[f64],
        rows: &[f64],
    ) {
        let n = NX + NU;
        let gxo: &mut [f64; NX] = (&mut *self.gx).try_into().unwrap();
        let guo: &mut [f64; NU] = (&mut *self.gu).try_into().unwrap();
        // The sums in registers across the rows (through the references they were loaded and
        // stored at every row).
        let (mut sx, mut su) = (*gxo, *guo);
        for (row, &w) in rows.chunks_exact(n).zip(d1) {
            let (gx, gu) = split_row::<NX, NU>(row);
            for a in 0..NX {
                sx[a] += w * gx[a];
            }
            for a in 0..NU {
                su[a] += w * gu[a];
            }
        }
        *gxo = sx;
        *guo = su;
        // Two columns at a time (then one): each row's entries are loaded once for both (four
        // at a time measured the same).
        let mut a = 0;
        while a + 2 <= NX {
            self.state_columns::<NX, NU, 2>(a, d2, rows);
            a += 2;
        }
        while a < NX {
            self.state_columns::<NX, NU, 1>(a, d2, rows);
            a += 1;
        }
        // The input block: all its columns at once (at most 8 x 8).
        let huu = &mut self.huu[..NU * NU];
        let mut suu = [[0.0f64; NU]; NU];
        for (a, col) in suu.iter_mut().enumerate() {
            col.copy_from_slice(&huu[a * NU..(a + 1) * NU]);
        }
        for (row, &c) in rows.chunks_exact(n).zip(d2) {
            let (_, gu) = split_row::<NX, NU>(row);
            for a in 0..NU {
                let s = c * gu[a];
                if s != 0.0 {
                    for b in 0..NU {
                        suu[a][b] += s * gu[b];
                    }
                }
            }
        }
        for (a, col) in suu.iter().enumerate() {
            huu[a * NU..(a + 1) * NU].copy_from_slice(col);
        }
    }

    /// The state columns `a..a + T` of the blocks `hxx`, `hux` of [`RowSums::add_rows_fixed`],
    /// their sums in registers across the rows.
    #[inline(always)]
    fn state_columns<const NX: usize, const NU: usize, const T: usize>(
        &mut self,
        a: usize,
        d2: &[f64],
        rows: &[f64],
    ) {
        let n = NX + NU;
        let mut sxx = [[0.0f64; NX]; T];
        let mut sux = [[0.0f64; NU]; T];
        for t in 0..T {
            sxx[t].copy_from_slice(&self.hxx[(a + t) * NX..(a + t + 1) * NX]);
            sux[t].copy_from_slice(&self.hux[(a + t) * NU..(a + t + 1) * NU]);
        }
        for (row, &c) in rows.chunks_exact(n).zip(d2) {
            let (gx, gu) = split_row::<NX, NU>(row);
            for t in 0..T {
                let s = c * gx[a + t];
                if s != 0.0 {
                    for b in 0..NX {
                        sxx[t][b] += s * gx[b];
                    }
                    for b in 0..NU {
                        sux[t][b] += s * gu[b];
                    }
                }
            }
        }
        for t in 0..T {
            self.hxx[(a + t) * NX..(a + t + 1) * NX].copy_from_slice(&sxx[t]);
            self.hux[(a + t) * NU..(a + t + 1) * NU].copy_from_slice(&sux[t]);
        }
    }

    /// [`RowSums::add_rows`] for any size.
    #[inline]
    fn add_rows_any(&mut self, nx: usize, d1: &[f64], d2: &[f64], rows: &[f64]) {
        let nu = self.gu.len();
        let n = nx + nu;
        for (row, &w) in rows.chunks_exact(n).zip(d1) {
            let (gx, gu) = row.split_at(nx);
            axpy_slice(self.gx, w, gx);
            axpy_slice(self.gu, w, gu);
        }
        for a in 0..nx {
            let cxx = &mut self.hxx[a * nx..(a + 1) * nx];
            let cux = &mut self.hux[a * nu..(a + 1) * nu];
            for (row, &c) in rows.chunks_exact(n).zip(d2) {
                let (gx, gu) = row.split_at(nx);
                let s = c * gx[a];
                if s != 0.0 {
                    axpy_slice(cxx, s, gx);
                    axpy_slice(cux, s, gu);
                }
            }
        }
        for a in 0..nu {
            let cuu = &mut self.huu[a * nu..(a + 1) * nu];
            for (row, &c) in rows.chunks_exact(n).zip(d2) {
                let gu = &row[nx..];
                let s = c * gu[a];
                if s != 0.0 {
                    axpy_slice(cuu, s, gu);
                }
            }
        }
    }
}

/// A row `[gx, gu]` of `NX + NU` entries as its two parts.
#[inline(always)]
fn split_row<const NX: usize, const NU: usize>(row: &[f64]) -> (&[f64; NX], &[f64; NU]) {
    let (gx, gu) = row.split_at(NX);
    (gx.try_into().unwrap(), gu.try_into().unwrap())
}

/// `c += s g` entry by entry.
#[inline(always)]
fn axpy_slice(c: &mut [f64], s: f64, g: &[f64]) {
    for (c, &g) in c.iter_mut().zip(g) {
        *c += s * g;
    }
}
