//! [`SymJet`]: a second-order dual number with one set of `N` directions, its symmetric block
//! of second derivatives stored as the `T = N (N + 1) / 2` entries of the upper triangle.
//!
//! A [`crate::hyperjet::HyperJet`] seeded with the same directions on both sides
//! (`eps1 = eps2`) carries its gradient twice and its symmetric Hessian block in full: 25 lanes
//! for 4 directions where 15 hold the information. The diagonal blocks of a Hessian taken in
//! chunks are exactly that case, so [`crate::autodiff::weighted_hessian`] takes them in this
//! type. Every formula is the hyper-dual one with `eps1 = eps2 = eps`, term for term in the
//! same order, so each entry is the same number the [`crate::hyperjet::HyperJet`] gives for
//! entry `(p, q)`, `p <= q` (unit test below).

use num_dual::{DualNum, DualStruct, Mappable};
use num_traits::{FromPrimitive, Inv, Num, One, Signed, Zero};
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// A second-order dual number `re + eps e + 1/2 e' H e` in `N` directions; `hess` holds the
/// upper triangle of `H` row by row: `(0, 0), (0, 1), ..., (0, N-1), (1, 1), ...`.
/// `T` must be `N (N + 1) / 2` (checked when a number is made).
#[derive(Clone, Copy, Debug)]
pub struct SymJet<const N: usize, const T: usize> {
    /// Real part.
    pub re: f64,
    /// First derivatives.
    pub eps: [f64; N],
    /// Second derivatives, the upper triangle row by row (see [`SymJet::index`]).
    pub hess: [f64; T],
}

impl<const N: usize, const T: usize> SymJet<N, T> {
    const SIZES_AGREE: () = assert!(T == N * (N + 1) / 2, "T must be N (N + 1) / 2");

    /// A constant: `re` with zero derivatives.
    #[inline(always)]
    pub fn constant(re: f64) -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::SIZES_AGREE;
        Self {
            re,
            eps: [0.0; N],
            hess: [0.0; T],
        }
    }

    /// Seeds direction `index` (derivative 1 there, 0 along the others).
    #[inline]
    pub fn derivative(mut self, index: usize) -> Self {
        self.eps = [0.0; N];
        self.eps[index] = 1.0;
        self
    }

    /// Where entry `(p, q)`, `p <= q`, of the second derivatives is stored in `hess`.
    #[inline(always)]
    pub const fn index(p: usize, q: usize) -> usize {
        p * N - p * (p + 1) / 2 + q
    }

    /// Second derivative along directions `p` and `q` (either order).
    #[inline]
    pub fn second(&self, p: usize, q: usize) -> f64 {
        let (p, q) = if p <= q { (p, q) } else { (q, p) };
        self.hess[Self::index(p, q)]
    }

    /// `f(x)` from `f0 = f(re)`, `f1 = f'(re)`, `f2 = f''(re)`: `hess f1 + (eps eps') f2`.
    #[inline(always)]
    fn chain(&self, f0: f64, f1: f64, f2: f64) -> Self {
        let mut out = *self;
        out.re = f0;
        for e in out.eps.iter_mut() {
            *e *= f1;
        }
        // hess f1 + (eps_p eps_q) f2, the first product over the whole contiguous triangle.
        for t in 0..T {
            out.hess[t] = self.hess[t] * f1;
        }
        let mut t = 0;
        for p in 0..N {
            let ep = self.eps[p];
            for q in p..N {
                out.hess[t] += ep * self.eps[q] * f2;
                t += 1;
            }
        }
        out
    }

    /// Every part of `self` and `other` combined entry by entry.
    #[inline(always)]
    fn zip(&self, other: &Self, re: f64, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut out = Self::constant(re);
        for p in 0..N {
            out.eps[p] = f(self.eps[p], other.eps[p]);
        }
        for t in 0..T {
            out.hess[t] = f(self.hess[t], other.hess[t]);
        }
        out
    }

    /// Every derivative part mapped.
    #[inline(always)]
    fn map_parts(&self, re: f64, f: impl Fn(f64) -> f64) -> Self {
        let mut out = *self;
        out.re = re;
        for e in out.eps.iter_mut() {
            *e = f(*e);
        }
        for e in out.hess.iter_mut() {
            *e = f(*e);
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

    /// Product rule: `eps = b.eps a.re + a.eps b.re`,
    /// `hess = b.hess a.re + a.eps b.eps' + b.eps a.eps' + a.hess b.re`.
    #[inline(always)]
    fn mul_hyper(&self, other: &Self) -> Self {
        let (a, b) = (self, other);
        let mut out = Self::constant(a.re * b.re);
        for p in 0..N {
            out.eps[p] = b.eps[p] * a.re + a.eps[p] * b.re;
        }
        // Each entry is ((b.hess a.re + a.eps_p b.eps_q) + b.eps_p a.eps_q) + a.hess b.re, in
        // three passes so that the first and last run over the whole contiguous triangle.
        for t in 0..T {
            out.hess[t] = b.hess[t] * a.re;
        }
        let mut t = 0;
        for p in 0..N {
            let (ap, bp) = (a.eps[p], b.eps[p]);
            for q in p..N {
                out.hess[t] = out.hess[t] + ap * b.eps[q] + bp * a.eps[q];
                t += 1;
            }
        }
        for t in 0..T {
            out.hess[t] += a.hess[t] * b.re;
        }
        out
    }

    /// Quotient rule with `inv = 1 / b.re`, `inv2 = inv inv`.
    #[inline(always)]
    fn div_hyper(&self, other: &Self) -> Self {
        let (a, b) = (self, other);
        let inv = b.re.recip();
        let inv2 = inv * inv;
        let mut out = Self::constant(a.re * inv);
        for p in 0..N {
            out.eps[p] = (a.eps[p] * b.re - b.eps[p] * a.re) * inv2;
        }
        let c = (1.0 + 1.0) * a.re * inv2 * inv;
        let mut t = 0;
        for p in 0..N {
            for q in p..N {
                out.hess[t] = a.hess[t] * inv
                    - (b.hess[t] * a.re + a.eps[p] * b.eps[q] + b.eps[p] * a.eps[q]) * inv2
                    + b.eps[p] * b.eps[q] * c;
                t += 1;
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

impl_second_order_dual!([const N: usize, const T: usize], SymJet<N, T>);

impl<const N: usize, const T: usize> fmt::Display for SymJet<N, T> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{} + {:?}ε + {:?}εε", self.re, self.eps, self.hess)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hyperjet::HyperJet;

    type S = SymJet<3, 6>;
    type H = HyperJet<3, 3>;

    /// The same number as a symmetric jet and as a hyper-dual one seeded alike on both sides.
    fn pair(re: f64, eps: [f64; 3], upper: [f64; 6]) -> (S, H) {
        let s = S {
            re,
            eps,
            hess: upper,
        };
        let mut h = H::constant(re);
        h.eps1 = eps;
        h.eps2 = eps;
        for p in 0..3 {
            for q in 0..3 {
                h.eps1eps2[p][q] = s.second(p, q);
            }
        }
        (s, h)
    }

    fn same(what: &str, s: S, h: H) {
        let bits = |a: f64, b: f64| a.to_bits() == b.to_bits();
        assert!(bits(s.re, h.re), "{what}: value {} vs {}", s.re, h.re);
        for p in 0..3 {
            assert!(
                bits(s.eps[p], h.eps1[p]) && bits(s.eps[p], h.eps2[p]),
                "{what}: eps[{p}] {} vs {} / {}",
                s.eps[p],
                h.eps1[p],
                h.eps2[p]
            );
            for q in p..3 {
                assert!(
                    bits(s.second(p, q), h.eps1eps2[p][q]),
                    "{what}: hess[{p}][{q}] {} vs {}",
                    s.second(p, q),
                    h.eps1eps2[p][q]
                );
            }
        }
    }

    /// Every operation and elementary function gives the hyper-dual number's value, gradient
    /// and upper triangle, bit for bit.
    #[test]
    fn every_operation_is_the_hyper_duals() {
        let (a, ha) = pair(0.37, [1.0, -0.25, 0.5], [0.3, -0.2, 0.1, 0.7, -0.4, 0.2]);
        let (b, hb) = pair(-1.9, [0.5, 3.0, -0.75], [-0.6, 0.9, 0.2, -0.3, 0.05, 1.1]);
        let (c, hc) = pair(1.6, [0.0, 1.0, 0.3], [0.4, 0.0, -0.5, 0.3, 0.1, -0.8]);
        let (s, hs) = pair(
            0.42,
            [-2.0, 0.1, 0.7],
            [0.15, -0.35, 0.45, 0.55, 0.65, -0.25],
        );
        check_every_operation!(same, a, ha, b, hb, c, hc, s, hs);
    }

    /// Seeded directions give the Hessian of a function of three variables.
    #[test]
    fn seeding_gives_the_hessian() {
        let x = [0.7, -1.2, 2.0];
        let z: Vec<S> = (0..3).map(|i| S::constant(x[i]).derivative(i)).collect();
        // f = x0^2 x1 + sin(x1 x2)
        let f = z[0] * z[0] * z[1] + (z[1] * z[2]).sin();
        let c = (x[1] * x[2]).cos();
        let sn = (x[1] * x[2]).sin();
        let want = [
            [2.0 * x[1], 2.0 * x[0], 0.0],
            [2.0 * x[0], -x[2] * x[2] * sn, c - x[1] * x[2] * sn],
            [0.0, c - x[1] * x[2] * sn, -x[1] * x[1] * sn],
        ];
        for p in 0..3 {
            for q in 0..3 {
                assert!(
                    (f.second(p, q) - want[p][q]).abs() < 1e-14,
                    "({p}, {q}): {} vs {}",
                    f.second(p, q),
                    want[p][q]
                );
            }
        }
        assert_eq!(S::index(0, 0), 0);
        assert_eq!(S::index(1, 1), 3);
        assert_eq!(S::index(2, 2), 5);
    }
}
