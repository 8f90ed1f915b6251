//! [`HyperJet`]: a hyper-dual number with an `M x N` block of second derivatives stored inline,
//! the scalar the framework's Hessians are taken in.
//!
//! The second-order counterpart of [`crate::jet::Jet`]: `num-dual`'s `HyperDualSVec64<M, N>`
//! keeps each derivative part as an `Option` (so that constants carry none), and every
//! operation branches on and moves those options (measured: its arithmetic and the moves were
//! about 30 % of the exact-Hessian mode's time, docs/performance.md, session 12). [`HyperJet`]
//! keeps plain arrays and implements `num-dual`'s [`DualNum`], so user functions written for
//! any [`crate::Scalar`] run on it unchanged. Each operation's formula is `num-dual`'s, term
//! for term and in the same order, so the values and derivatives are the same numbers (up to
//! the sign of an exact zero where `num-dual` skips an absent part).

use num_dual::{DualNum, DualStruct, Mappable};
use num_traits::{FromPrimitive, Inv, Num, One, Signed, Zero};
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// A hyper-dual number `re + eps1 e1 + eps2 e2 + eps1eps2 e1 e2` with `M` first directions,
/// `N` second directions and the `M x N` block of mixed second derivatives.
#[derive(Clone, Copy, Debug)]
pub struct HyperJet<const M: usize, const N: usize> {
    /// Real part.
    pub re: f64,
    /// Derivatives along the first directions.
    pub eps1: [f64; M],
    /// Derivatives along the second directions.
    pub eps2: [f64; N],
    /// Mixed second derivatives, `eps1eps2[p][q]` along first direction `p` and second `q`.
    pub eps1eps2: [[f64; N]; M],
}

impl<const M: usize, const N: usize> HyperJet<M, N> {
    /// A constant: `re` with zero derivatives.
    #[inline(always)]
    pub fn constant(re: f64) -> Self {
        Self {
            re,
            eps1: [0.0; M],
            eps2: [0.0; N],
            eps1eps2: [[0.0; N]; M],
        }
    }

    /// Seeds first direction `index` (derivative 1 there, 0 along the others).
    #[inline]
    pub fn derivative1(mut self, index: usize) -> Self {
        self.eps1 = [0.0; M];
        self.eps1[index] = 1.0;
        self
    }

    /// Seeds second direction `index`.
    #[inline]
    pub fn derivative2(mut self, index: usize) -> Self {
        self.eps2 = [0.0; N];
        self.eps2[index] = 1.0;
        self
    }

    /// `f(x)` from `f0 = f(re)`, `f1 = f'(re)`, `f2 = f''(re)`, as `num-dual`:
    /// `eps1eps2 f1 + (eps1 eps2') f2`.
    #[inline(always)]
    fn chain(&self, f0: f64, f1: f64, f2: f64) -> Self {
        let mut out = *self;
        out.re = f0;
        for e in out.eps1.iter_mut() {
            *e *= f1;
        }
        for e in out.eps2.iter_mut() {
            *e *= f1;
        }
        for p in 0..M {
            for q in 0..N {
                out.eps1eps2[p][q] = self.eps1eps2[p][q] * f1 + self.eps1[p] * self.eps2[q] * f2;
            }
        }
        out
    }

    /// Every part of `self` and `other` combined entry by entry.
    #[inline(always)]
    fn zip(&self, other: &Self, re: f64, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut out = Self::constant(re);
        for p in 0..M {
            out.eps1[p] = f(self.eps1[p], other.eps1[p]);
        }
        for q in 0..N {
            out.eps2[q] = f(self.eps2[q], other.eps2[q]);
        }
        for p in 0..M {
            for q in 0..N {
                out.eps1eps2[p][q] = f(self.eps1eps2[p][q], other.eps1eps2[p][q]);
            }
        }
        out
    }

    /// Every derivative part mapped.
    #[inline(always)]
    fn map_parts(&self, re: f64, f: impl Fn(f64) -> f64) -> Self {
        let mut out = *self;
        out.re = re;
        for e in out.eps1.iter_mut() {
            *e = f(*e);
        }
        for e in out.eps2.iter_mut() {
            *e = f(*e);
        }
        for row in out.eps1eps2.iter_mut() {
            for e in row.iter_mut() {
                *e = f(*e);
            }
        }
        out
    }

    #[inline(always)]
    fn add_hyper(&self, other: &Self) -> Self {
        self.zip(other, self.re + other.re, |a, b| a + b)
    }

    #[inline(always)]
    fn sub_hyper(&self, other: &Self) -> Self {
        self.zip(other, self.re - other.re, |a, b| a - b)
    }

    /// Product rule, as `num-dual`: `eps1 = b.eps1 a.re + a.eps1 b.re` (and `eps2`),
    /// `eps1eps2 = b.eps1eps2 a.re + a.eps1 b.eps2' + b.eps1 a.eps2' + a.eps1eps2 b.re`.
    #[inline(always)]
    fn mul_hyper(&self, other: &Self) -> Self {
        let (a, b) = (self, other);
        let mut out = Self::constant(a.re * b.re);
        for p in 0..M {
            out.eps1[p] = b.eps1[p] * a.re + a.eps1[p] * b.re;
        }
        for q in 0..N {
            out.eps2[q] = b.eps2[q] * a.re + a.eps2[q] * b.re;
        }
        // Each entry is ((b.e12 a.re + a.eps1_p b.eps2_q) + b.eps1_p a.eps2_q) + a.e12 b.re, in
        // three passes over the block.
        for p in 0..M {
            for q in 0..N {
                out.eps1eps2[p][q] = b.eps1eps2[p][q] * a.re;
            }
        }
        for p in 0..M {
            let (ap, bp) = (a.eps1[p], b.eps1[p]);
            for q in 0..N {
                out.eps1eps2[p][q] = out.eps1eps2[p][q] + ap * b.eps2[q] + bp * a.eps2[q];
            }
        }
        for p in 0..M {
            for q in 0..N {
                out.eps1eps2[p][q] += a.eps1eps2[p][q] * b.re;
            }
        }
        out
    }

    /// Quotient rule, as `num-dual`, with `inv = 1 / b.re`, `inv2 = inv inv`.
    #[inline(always)]
    fn div_hyper(&self, other: &Self) -> Self {
        let (a, b) = (self, other);
        let inv = b.re.recip();
        let inv2 = inv * inv;
        let mut out = Self::constant(a.re * inv);
        for p in 0..M {
            out.eps1[p] = (a.eps1[p] * b.re - b.eps1[p] * a.re) * inv2;
        }
        for q in 0..N {
            out.eps2[q] = (a.eps2[q] * b.re - b.eps2[q] * a.re) * inv2;
        }
        let c = (1.0 + 1.0) * a.re * inv2 * inv;
        for p in 0..M {
            for q in 0..N {
                out.eps1eps2[p][q] = a.eps1eps2[p][q] * inv
                    - (b.eps1eps2[p][q] * a.re + a.eps1[p] * b.eps2[q] + b.eps1[p] * a.eps2[q])
                        * inv2
                    + b.eps1[p] * b.eps2[q] * c;
            }
        }
        out
    }

    /// `a - b trunc(a / b)`, differentiated where the quotient's integer part is constant.
    #[inline]
    fn rem_hyper(&self, other: &Self) -> Self {
        let q = (self.re / other.re).trunc();
        self.zip(other, self.re % other.re, |a, b| a - q * b)
    }
}

impl_second_order_dual!([const M: usize, const N: usize], HyperJet<M, N>);

impl<const M: usize, const N: usize> fmt::Display for HyperJet<M, N> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "{} + {:?}ε1 + {:?}ε2 + {:?}ε1ε2",
            self.re, self.eps1, self.eps2, self.eps1eps2
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::{Derivative, HyperDualSVec64};

    type H = HyperJet<2, 3>;
    type D = HyperDualSVec64<2, 3>;

    fn pair(re: f64, e1: [f64; 2], e2: [f64; 3], e12: [[f64; 3]; 2]) -> (H, D) {
        let m = nalgebra::SMatrix::<f64, 2, 3>::from_fn(|p, q| e12[p][q]);
        (
            H {
                re,
                eps1: e1,
                eps2: e2,
                eps1eps2: e12,
            },
            D::new(
                re,
                Derivative::some(nalgebra::SVector::from(e1)),
                Derivative::some(nalgebra::RowSVector::<f64, 3>::from_row_slice(&e2)),
                Derivative::some(m),
            ),
        )
    }

    fn same(what: &str, h: H, d: D) {
        let bits = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a == 0.0 && b == 0.0);
        assert!(bits(h.re, d.re), "{what}: value {} vs {}", h.re, d.re);
        for p in 0..2 {
            let v = d.eps1.0.as_ref().map_or(0.0, |e| e[p]);
            assert!(bits(h.eps1[p], v), "{what}: eps1[{p}] {} vs {v}", h.eps1[p]);
        }
        for q in 0..3 {
            let v = d.eps2.0.as_ref().map_or(0.0, |e| e[q]);
            assert!(bits(h.eps2[q], v), "{what}: eps2[{q}] {} vs {v}", h.eps2[q]);
        }
        for p in 0..2 {
            for q in 0..3 {
                let v = d.eps1eps2.0.as_ref().map_or(0.0, |e| e[(p, q)]);
                assert!(
                    bits(h.eps1eps2[p][q], v),
                    "{what}: eps1eps2[{p}][{q}] {} vs {v}",
                    h.eps1eps2[p][q]
                );
            }
        }
    }

    /// Every operation and elementary function gives num-dual's numbers, bit for bit (an exact
    /// zero may differ in sign where num-dual had no part).
    #[test]
    fn every_operation_is_num_duals() {
        let (a, da) = pair(
            0.37,
            [1.0, -0.25],
            [2.5, 0.5, -1.0],
            [[0.3, -0.2, 0.1], [0.0, 0.7, -0.4]],
        );
        let (b, db) = pair(
            -1.9,
            [0.5, 3.0],
            [-0.75, 0.25, 1.5],
            [[-0.6, 0.9, 0.2], [1.1, -0.3, 0.05]],
        );
        let (c, dc) = pair(
            1.6,
            [0.0, 1.0],
            [0.3, -0.8, 0.6],
            [[0.4, 0.0, -0.5], [0.2, 0.3, 0.1]],
        );
        let (s, ds) = pair(
            0.42,
            [-2.0, 0.1],
            [0.7, 0.2, -0.3],
            [[0.15, -0.35, 0.45], [-0.25, 0.55, 0.65]],
        );
        check_every_operation!(same, a, da, b, db, c, dc, s, ds);
    }

    /// The remainder's derivatives where the quotient's integer part is constant: those of
    /// `a - 3 b` there.
    #[test]
    fn remainder_is_differentiated() {
        let a = HyperJet::<1, 1>::constant(7.3)
            .derivative1(0)
            .derivative2(0);
        let a2 = a * a;
        let b = HyperJet::<1, 1>::constant(20.0);
        let r = a2 % b;
        let want = a2 - b * 2.0;
        assert!((r.re - want.re).abs() < 1e-12);
        assert_eq!(r.eps1, want.eps1);
        assert_eq!(r.eps1eps2, want.eps1eps2);
        assert_eq!(r.eps1eps2[0][0], 2.0);
    }

    #[test]
    fn seeding_sets_one_direction_each() {
        let h = HyperJet::<3, 2>::constant(2.0)
            .derivative1(1)
            .derivative2(0);
        assert_eq!(h.eps1, [0.0, 1.0, 0.0]);
        assert_eq!(h.eps2, [1.0, 0.0]);
        assert_eq!(h.eps1eps2, [[0.0; 2]; 3]);
        let sq = h * h;
        assert_eq!(sq.eps1eps2[1][0], 2.0);
    }
}
