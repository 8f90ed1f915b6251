//! Scalar penalties `P(h)` that turn a constraint `h >= 0` into a cost.

use crate::error::OcpError;
use crate::linalg::{ln, ln_in_place};

/// A penalty's value and its first and second derivatives at one `h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PenaltyValue {
    /// `P(h)`.
    pub value: f64,
    /// `P'(h)`.
    pub d1: f64,
    /// `P''(h)` (never negative for the penalties of this crate, so the Gauss-Newton Hessian
    /// `grad h^T P'' grad h` of eq. 53 is positive semi-definite).
    pub d2: f64,
}

/// A scalar penalty on one constraint value `h` (the constraint asks for `h >= 0`).
pub trait Penalty: Send + Sync {
    /// `P(h)`.
    fn value(&self, h: f64) -> f64 {
        self.evaluate(h).value
    }
    /// `P(h)`, `P'(h)`, `P''(h)`.
    fn evaluate(&self, h: f64) -> PenaltyValue;
    /// `out[i] = P(h[i])` for every row, bitwise [`Penalty::value`] of each (`out` as long as
    /// `h`). A penalty with an expensive elementary function overrides it to batch that
    /// function.
    fn values(&self, h: &[f64], out: &mut [f64]) {
        for (o, &hi) in out.iter_mut().zip(h) {
            *o = self.value(hi);
        }
    }
    /// [`Penalty::evaluate`] of every row, bitwise: `out[i]` receives `evaluate(h[i])`.
    fn evaluate_rows(&self, h: &[f64], out: &mut [PenaltyValue]) {
        for (o, &hi) in out.iter_mut().zip(h) {
            *o = self.evaluate(hi);
        }
    }
}

/// The relaxed logarithmic barrier of eq. 47 (Hauser and Saccon 2006; Feller and Ebenbauer
/// 2017): `-rho ln h` for `h >= eps`, extended below `eps` by the quadratic that matches it in
/// value, slope and curvature, so it is `C^2` and defined for every `h`:
///
/// `P(h) = rho/2 (((h - 2 eps) / eps)^2 - 1) - rho ln eps` for `h < eps`.
///
/// Two properties to keep in mind when choosing the units of `h` and `rho`:
/// - `P` is negative for `h > 1` and keeps decreasing as `h` grows (its slope is `-rho / h`
///   everywhere above `eps`): a barrier on a distance in metres keeps rewarding clearance far
///   beyond the obstacle, and the objective can be negative. The pull is weak far away, but
///   it is not zero: scale `h` so that `h = 1` is "comfortably clear", or keep `rho` small
///   against the costs, or saturate the penalty ([`Saturated`]).
/// - It allows `h < 0` at a finite price: a relaxed barrier is a penalty, not a constraint.
///   The solver's report gives each term's least value (`SqpReport::constraints`); a bound
///   that must hold goes in as a hard constraint (`OcpProblem::add_hard_constraint`).
///
/// # Examples
/// ```
/// use ocp_core::{Penalty, RelaxedBarrier};
/// let p = RelaxedBarrier::new(0.8, 0.05).unwrap();
/// assert!((p.value(1.0) - 0.0).abs() < 1e-15);
/// assert!(p.value(-1.0).is_finite());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxedBarrier {
    rho: f64,
    eps: f64,
    /// `ln(eps)`, for the quadratic extension's value (computed once, by the same `ln`).
    ln_eps: f64,
}

impl RelaxedBarrier {
    /// A relaxed barrier with scale `rho` and threshold `eps`.
    ///
    /// # Errors
    /// When `rho` or `eps` is not positive and finite.
    pub fn new(rho: f64, eps: f64) -> Result<Self, OcpError> {
        if !(rho > 0.0 && rho.is_finite()) {
            return Err(OcpError::invalid(
                "RelaxedBarrier::rho",
                format!("must be positive and finite, got {rho}"),
            ));
        }
        if !(eps > 0.0 && eps.is_finite()) {
            return Err(OcpError::invalid(
                "RelaxedBarrier::eps",
                format!("must be positive and finite, got {eps}"),
            ));
        }
        Ok(Self {
            rho,
            eps,
            ln_eps: ln(eps),
        })
    }

    /// Scale `rho > 0`.
    pub fn rho(&self) -> f64 {
        self.rho
    }

    /// Relaxation threshold `eps > 0`.
    pub fn eps(&self) -> f64 {
        self.eps
    }
}

impl RelaxedBarrier {
    /// The penalty's value alone at `h` given `ln_h = ln(h)` when `h >= eps` (read only then):
    /// the value of [`RelaxedBarrier::evaluate_with`] without the derivatives' divisions.
    #[inline(always)]
    fn value_with(&self, h: f64, ln_h: f64) -> f64 {
        let (rho, eps) = (self.rho, self.eps);
        if h >= eps {
            -rho * ln_h
        } else {
            let r = (h - 2.0 * eps) / eps;
            0.5 * rho * (r * r - 1.0) - rho * self.ln_eps
        }
    }

    /// The penalty at `h` given `ln_h = ln(h)` when `h >= eps` (read only then).
    #[inline(always)]
    fn evaluate_with(&self, h: f64, ln_h: f64) -> PenaltyValue {
        let (rho, eps) = (self.rho, self.eps);
        let value = self.value_with(h, ln_h);
        if h >= eps {
            PenaltyValue {
                value,
                d1: -rho / h,
                d2: rho / (h * h),
            }
        } else {
            let r = (h - 2.0 * eps) / eps;
            PenaltyValue {
                value,
                d1: rho * r / eps,
                d2: rho / (eps * eps),
            }
        }
    }

    /// `out[i] = ln(h[i])` where `h[i] >= eps` (1 elsewhere: not read), all rows at once.
    #[inline(always)]
    fn logs(&self, h: &[f64], out: &mut [f64]) {
        for (o, &hi) in out.iter_mut().zip(h) {
            *o = if hi >= self.eps { hi } else { 1.0 };
        }
        ln_in_place(out);
    }
}

/// Fewer rows than this take [`ln`] one by one: below one register of four the batch's call
/// and copies cost more than they save.
const BATCH_MIN_ROWS: usize = 4;

impl Penalty for RelaxedBarrier {
    fn value(&self, h: f64) -> f64 {
        self.value_with(h, if h >= self.eps { ln(h) } else { 0.0 })
    }

    fn evaluate(&self, h: f64) -> PenaltyValue {
        self.evaluate_with(h, if h >= self.eps { ln(h) } else { 0.0 })
    }

    fn values(&self, h: &[f64], out: &mut [f64]) {
        if h.len() < BATCH_MIN_ROWS {
            for (o, &hi) in out.iter_mut().zip(h) {
                *o = self.value(hi);
            }
            return;
        }
        self.logs(h, out);
        for (o, &hi) in out.iter_mut().zip(h) {
            *o = self.value_with(hi, *o);
        }
    }

    fn evaluate_rows(&self, h: &[f64], out: &mut [PenaltyValue]) {
        if h.len() < BATCH_MIN_ROWS {
            for (o, &hi) in out.iter_mut().zip(h) {
                *o = self.evaluate(hi);
            }
            return;
        }
        // The logarithms of a block of rows at once, through a buffer on the stack.
        const BLOCK: usize = 32;
        let mut logs = [0.0; BLOCK];
        for (hb, ob) in h.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
            let l = &mut logs[..hb.len()];
            self.logs(hb, l);
            for ((o, &hi), &li) in ob.iter_mut().zip(hb).zip(l.iter()) {
                *o = self.evaluate_with(hi, li);
            }
        }
    }
}

/// `P(h) = w/2 h^2`: pulls `h` to zero from both sides (a soft equality `h = 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadraticPenalty {
    weight: f64,
}

impl QuadraticPenalty {
    /// A quadratic penalty of weight `weight`.
    ///
    /// # Errors
    /// When `weight` is not positive and finite.
    pub fn new(weight: f64) -> Result<Self, OcpError> {
        if !(weight > 0.0 && weight.is_finite()) {
            return Err(OcpError::invalid(
                "QuadraticPenalty::weight",
                format!("must be positive and finite, got {weight}"),
            ));
        }
        Ok(Self { weight })
    }

    /// Weight `w > 0`.
    pub fn weight(&self) -> f64 {
        self.weight
    }
}

impl Penalty for QuadraticPenalty {
    fn evaluate(&self, h: f64) -> PenaltyValue {
        PenaltyValue {
            value: 0.5 * self.weight * h * h,
            d1: self.weight * h,
            d2: self.weight,
        }
    }
}

/// `P(h) = w/2 min(h, 0)^2`: zero where the constraint holds, quadratic where it is violated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquaredHinge {
    weight: f64,
}

impl SquaredHinge {
    /// A squared hinge of weight `weight`.
    ///
    /// # Errors
    /// When `weight` is not positive and finite.
    pub fn new(weight: f64) -> Result<Self, OcpError> {
        if !(weight > 0.0 && weight.is_finite()) {
            return Err(OcpError::invalid(
                "SquaredHinge::weight",
                format!("must be positive and finite, got {weight}"),
            ));
        }
        Ok(Self { weight })
    }

    /// Weight `w > 0`.
    pub fn weight(&self) -> f64 {
        self.weight
    }
}

impl Penalty for SquaredHinge {
    fn evaluate(&self, h: f64) -> PenaltyValue {
        if h >= 0.0 {
            PenaltyValue {
                value: 0.0,
                d1: 0.0,
                d2: 0.0,
            }
        } else {
            PenaltyValue {
                value: 0.5 * self.weight * h * h,
                d1: self.weight * h,
                d2: self.weight,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The relaxed barrier's value-only paths (`value`, `values` on short and long batches)
    /// give bitwise the value of `evaluate` and `evaluate_rows`, on both sides of `eps`, at
    /// it, far out and at non-finite `h`.
    #[test]
    fn relaxed_barrier_values_are_bitwise_the_evaluations() {
        let p = RelaxedBarrier::new(0.8, 0.05).unwrap();
        let hs = [
            -3.0,
            -1e-9,
            0.0,
            0.01,
            0.05,
            0.05 * (1.0 + f64::EPSILON),
            0.3,
            1.0,
            7.5,
            1e300,
            f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        let want: Vec<u64> = hs.iter().map(|&h| p.evaluate(h).value.to_bits()).collect();
        let one: Vec<u64> = hs.iter().map(|&h| p.value(h).to_bits()).collect();
        assert_eq!(one, want, "value");
        let mut batch = vec![0.0; hs.len()];
        p.values(&hs, &mut batch);
        let batch: Vec<u64> = batch.iter().map(|v| v.to_bits()).collect();
        assert_eq!(batch, want, "values, long batch");
        for (c, w) in hs
            .chunks(BATCH_MIN_ROWS - 1)
            .zip(want.chunks(BATCH_MIN_ROWS - 1))
        {
            let mut short = vec![0.0; c.len()];
            p.values(c, &mut short);
            let short: Vec<u64> = short.iter().map(|v| v.to_bits()).collect();
            assert_eq!(short, w, "values, short batch");
        }
        let mut rows = vec![
            PenaltyValue {
                value: 0.0,
                d1: 0.0,
                d2: 0.0
            };
            hs.len()
        ];
        p.evaluate_rows(&hs, &mut rows);
        let rows: Vec<u64> = rows.iter().map(|r| r.value.to_bits()).collect();
        assert_eq!(rows, want, "evaluate_rows");
    }

    #[test]
    fn relaxed_barrier_is_c2_at_eps_and_a_log_above() {
        for &(rho, eps) in &[(0.8, 0.05), (0.1, 0.01), (1.0, 0.5)] {
            let p = RelaxedBarrier::new(rho, eps).unwrap();
            let above = p.evaluate(eps);
            let below = p.evaluate(eps * (1.0 - 1e-12));
            assert!((above.value - below.value).abs() < 1e-9, "value jumps");
            assert!(
                (above.d1 - below.d1).abs() < 1e-7 * above.d1.abs(),
                "slope jumps"
            );
            assert!(
                (above.d2 - below.d2).abs() < 1e-7 * above.d2,
                "curvature jumps"
            );
            for &h in &[eps, 2.0 * eps, 1.0, 7.5] {
                assert!((p.value(h) + rho * f64::ln(h)).abs() < 1e-14);
            }
            // Derivatives are the derivatives of the value on both sides (central differences).
            for &h in &[-1.0, 0.0, 0.5 * eps, 1.5 * eps, 3.0] {
                let d = 1e-6 * eps;
                let fd1 = (p.value(h + d) - p.value(h - d)) / (2.0 * d);
                let fd2 = (p.evaluate(h + d).d1 - p.evaluate(h - d).d1) / (2.0 * d);
                let e = p.evaluate(h);
                assert!((fd1 - e.d1).abs() < 1e-5 * (1.0 + e.d1.abs()), "d1 at {h}");
                assert!((fd2 - e.d2).abs() < 1e-5 * (1.0 + e.d2.abs()), "d2 at {h}");
            }
        }
    }

    #[test]
    fn the_saturated_barrier_has_the_composite_derivatives_and_no_far_field() {
        for &(rho, eps, c) in &[(0.8, 0.05, 0.3), (0.1, 0.01, 1.0), (0.05, 0.02, 0.05)] {
            let plain = RelaxedBarrier::new(rho, eps).unwrap();
            let p = Saturated::new(plain, c).unwrap();
            // The value is the barrier at `c tanh(h / c)` above zero and the barrier below.
            for &h in &[0.3 * eps, eps, 2.0 * c, 10.0] {
                let s = c * (h / c).tanh();
                assert_eq!(p.value(h), plain.value(s), "value at {h}");
            }
            for &h in &[-2.0, -1e-3, 0.0] {
                assert_eq!(p.evaluate(h), plain.evaluate(h), "violated side at {h}");
            }
            // Central differences of the value and of the slope, on both sides of 0 and eps.
            for &h in &[
                -0.4,
                -0.5 * eps,
                1e-4 * eps,
                0.5 * eps,
                1.5 * eps,
                0.5 * c,
                3.0 * c,
            ] {
                let d = 1e-6 * eps.min(c);
                let fd1 = (p.value(h + d) - p.value(h - d)) / (2.0 * d);
                let fd2 = (p.evaluate(h + d).d1 - p.evaluate(h - d).d1) / (2.0 * d);
                let e = p.evaluate(h);
                assert!(
                    (fd1 - e.d1).abs() < 1e-5 * (1.0 + e.d1.abs()),
                    "d1 at {h}: {fd1} vs {e:?}"
                );
                assert!(
                    (fd2 - e.d2).abs() < 1e-5 * (1.0 + e.d2.abs()),
                    "d2 at {h}: {fd2} vs {e:?}"
                );
            }
            // C^2 at zero: the two sides meet in value, slope and curvature.
            let (l, r) = (p.evaluate(-1e-12), p.evaluate(1e-12));
            assert!((l.value - r.value).abs() < 1e-9);
            assert!((l.d1 - r.d1).abs() < 1e-7 * l.d1.abs());
            assert!((l.d2 - r.d2).abs() < 1e-6 * l.d2);
            // Far from the boundary the push is gone: the slope at `s` times `sech^2(h / c)`,
            // `4 e^{-2h/c}` times the barrier's slope at `c` to within 0.1 % five scales out.
            let h = 5.0 * c.max(eps);
            let far = p.evaluate(h).d1;
            let approx = 4.0 * (-2.0 * h / c).exp() * plain.evaluate(c).d1;
            assert!((far / approx - 1.0).abs() < 1e-3, "{far} against {approx}");
            assert!(far.abs() < 1e-3 * plain.evaluate(h).d1.abs());
        }
        // A penalty that grows with h gets its concave part floored.
        let q = Saturated::new(QuadraticPenalty::new(1.0).unwrap(), 1.0).unwrap();
        assert_eq!(q.evaluate(2.0).d2, 0.0);
        assert!(Saturated::new(QuadraticPenalty::new(1.0).unwrap(), 0.0).is_err());
        assert!(Saturated::new(SquaredHinge::new(1.0).unwrap(), f64::NAN).is_err());
        assert!(Saturated::new(SquaredHinge::new(1.0).unwrap(), 1.0)
            .unwrap()
            .evaluate(f64::NAN)
            .value
            .is_nan());
    }

    #[test]
    fn penalties_reject_bad_parameters() {
        assert!(RelaxedBarrier::new(0.0, 0.1).is_err());
        assert!(RelaxedBarrier::new(1.0, f64::NAN).is_err());
        assert!(QuadraticPenalty::new(-1.0).is_err());
        assert!(SquaredHinge::new(f64::INFINITY).is_err());
    }

    #[test]
    fn squared_hinge_is_zero_when_satisfied() {
        let p = SquaredHinge::new(4.0).unwrap();
        assert_eq!(
            p.evaluate(0.3),
            PenaltyValue {
                value: 0.0,
                d1: 0.0,
                d2: 0.0
            }
        );
        assert_eq!(
            p.evaluate(-0.5),
            PenaltyValue {
                value: 0.5,
                d1: -2.0,
                d2: 4.0
            }
        );
        let q = QuadraticPenalty::new(2.0).unwrap();
        assert_eq!(q.evaluate(-0.5).value, 0.25);
    }
}

/// A penalty whose far field is cut off: `P(s(h))` with `s(h) = c tanh(h / c)` for `h >= 0`
/// and `s(h) = h` below.
///
/// A relaxed barrier's slope `-rho / h` never reaches zero, so in closed loop it keeps pushing
/// the system away from a constraint it is nowhere near, and the MPC settles off its set-point
/// where that push balances the tracking cost (`ocp-sqp/examples/quadrotor_mpc.rs` measures
/// it). Through `s` the slope becomes `P'(s(h)) sech^2(h / c)`: unchanged near the boundary,
/// and beyond a few `c` about `4 e^{-2 h / c} P'(c)`, exponentially small. The violated side is left as it is, so a deep
/// violation is still penalised in full, and `s` is `C^2` at 0 (`s'(0) = 1`, `s''(0) = 0`
/// from both sides), so a `C^2` penalty stays `C^2`.
///
/// The curvature is the composite's exact `P''(s) s'^2 + P'(s) s''`, floored at zero so that
/// the Gauss-Newton Hessian stays positive semi-definite: for a penalty that falls with `h`
/// (the relaxed barrier) the floor never acts, since `P' <= 0` and `s'' <= 0` there; for one
/// that grows with `h` (`QuadraticPenalty`) it can.
///
/// # Examples
/// ```
/// use ocp_core::{Penalty, RelaxedBarrier, Saturated};
/// let plain = RelaxedBarrier::new(0.1, 0.01).unwrap();
/// let cut = Saturated::new(plain, 0.2).unwrap();
/// // Near the boundary the two agree; a metre away the saturated one no longer pushes.
/// assert!((cut.evaluate(1e-3).d1 - plain.evaluate(1e-3).d1).abs() < 1e-3 * plain.evaluate(1e-3).d1.abs());
/// assert!(cut.evaluate(1.0).d1.abs() < 1e-3 * plain.evaluate(1.0).d1.abs());
/// // Violations cost the same.
/// assert_eq!(cut.evaluate(-0.5), plain.evaluate(-0.5));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saturated<P> {
    inner: P,
    scale: f64,
}

impl<P: Penalty> Saturated<P> {
    /// `inner` applied to `c tanh(h / c)` where `h >= 0`, with `c = scale`.
    ///
    /// # Errors
    /// When `scale` is not positive and finite.
    pub fn new(inner: P, scale: f64) -> Result<Self, OcpError> {
        if !(scale > 0.0 && scale.is_finite()) {
            return Err(OcpError::invalid(
                "Saturated::scale",
                format!("must be positive and finite, got {scale}"),
            ));
        }
        Ok(Self { inner, scale })
    }

    /// The saturation scale `c`.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The penalty applied to the saturated value.
    pub fn inner(&self) -> &P {
        &self.inner
    }
}

impl<P: Penalty> Penalty for Saturated<P> {
    fn evaluate(&self, h: f64) -> PenaltyValue {
        if h <= 0.0 || h.is_nan() {
            // Zero, the violated side, and NaN (passed on for the solver to report).
            return self.inner.evaluate(h);
        }
        let c = self.scale;
        let t = (h / c).tanh();
        let ds = 1.0 - t * t;
        let d2s = -2.0 * t * ds / c;
        let p = self.inner.evaluate(c * t);
        PenaltyValue {
            value: p.value,
            d1: p.d1 * ds,
            d2: (p.d2 * ds * ds + p.d1 * d2s).max(0.0),
        }
    }
}
