//! [`Jet`]: a forward-mode dual number with `N` first-derivative directions stored inline, the
//! scalar the framework's Jacobians are taken in.
//!
//! `num-dual`'s `DualSVec64<N>` keeps its derivative part as an `Option` (so that constants
//! carry none), and every operation branches on and moves that option; in the models of
//! optimal control nearly every intermediate value depends on the variables, so the option
//! only costs. [`Jet`] keeps a plain `[f64; N]` and implements `num-dual`'s [`DualNum`], so
//! user functions written for any [`crate::Scalar`] run on it unchanged. Each operation's
//! formula is `num-dual`'s, term for term and in the same order, so the values and
//! derivatives are the same numbers (up to the sign of an exact zero where `num-dual` skips
//! an absent derivative; docs/performance.md, session 11).

use num_dual::{DualNum, DualStruct, Mappable};
use num_traits::{FromPrimitive, Inv, Num, One, Signed, Zero};
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// A dual number `re + sum_i eps[i] e_i` with `N` first-derivative directions.
#[derive(Clone, Copy, Debug)]
pub struct Jet<const N: usize> {
    /// Real part.
    pub re: f64,
    /// Derivatives along each direction.
    pub eps: [f64; N],
}

impl<const N: usize> Jet<N> {
    /// A constant: `re` with zero derivatives.
    #[inline(always)]
    pub fn constant(re: f64) -> Self {
        Self { re, eps: [0.0; N] }
    }

    /// The same real part, seeded as variable `index` (derivative 1 along that direction,
    /// 0 along the others).
    #[inline]
    pub fn derivative(mut self, index: usize) -> Self {
        self.eps = [0.0; N];
        self.eps[index] = 1.0;
        self
    }

    /// `f(x)` from `f0 = f(re)` and `f1 = f'(re)`.
    #[inline(always)]
    fn chain(&self, f0: f64, f1: f64) -> Self {
        let mut eps = self.eps;
        for e in eps.iter_mut() {
            *e *= f1;
        }
        Self { re: f0, eps }
    }

    #[inline(always)]
    fn zip(&self, other: &Self, f: impl Fn(f64, f64) -> f64) -> [f64; N] {
        let mut eps = [0.0; N];
        for i in 0..N {
            eps[i] = f(self.eps[i], other.eps[i]);
        }
        eps
    }

    #[inline(always)]
    fn add_jet(&self, other: &Self) -> Self {
        Self {
            re: self.re + other.re,
            eps: self.zip(other, |a, b| a + b),
        }
    }

    #[inline(always)]
    fn sub_jet(&self, other: &Self) -> Self {
        Self {
            re: self.re - other.re,
            eps: self.zip(other, |a, b| a - b),
        }
    }

    /// Product rule, as `num-dual`: `eps = a.eps b.re + b.eps a.re`.
    #[inline(always)]
    fn mul_jet(&self, other: &Self) -> Self {
        let (ar, br) = (self.re, other.re);
        Self {
            re: ar * br,
            eps: self.zip(other, |a, b| a * br + b * ar),
        }
    }

    /// Quotient rule, as `num-dual`: `eps = (a.eps b.re - b.eps a.re) inv inv`, `inv = 1/b.re`.
    #[inline(always)]
    fn div_jet(&self, other: &Self) -> Self {
        let (ar, br) = (self.re, other.re);
        let inv = br.recip();
        Self {
            re: ar * inv,
            eps: self.zip(other, |a, b| (a * br - b * ar) * inv * inv),
        }
    }

    /// `a - b trunc(a / b)`, differentiated where the quotient's integer part is constant.
    #[inline]
    fn rem_jet(&self, other: &Self) -> Self {
        let q = (self.re / other.re).trunc();
        Self {
            re: self.re % other.re,
            eps: self.zip(other, |a, b| a - q * b),
        }
    }

    #[inline(always)]
    fn map_eps(&self, f: impl Fn(f64) -> f64) -> [f64; N] {
        let mut eps = self.eps;
        for e in eps.iter_mut() {
            *e = f(*e);
        }
        eps
    }
}

macro_rules! jet_binop {
    ($trt:ident, $mth:ident, $imp:ident) => {
        impl<const N: usize> $trt for Jet<N> {
            type Output = Jet<N>;
            #[inline(always)]
            fn $mth(self, rhs: Jet<N>) -> Jet<N> {
                self.$imp(&rhs)
            }
        }
        impl<const N: usize> $trt<&Jet<N>> for Jet<N> {
            type Output = Jet<N>;
            #[inline(always)]
            fn $mth(self, rhs: &Jet<N>) -> Jet<N> {
                self.$imp(rhs)
            }
        }
        impl<const N: usize> $trt<Jet<N>> for &Jet<N> {
            type Output = Jet<N>;
            #[inline(always)]
            fn $mth(self, rhs: Jet<N>) -> Jet<N> {
                self.$imp(&rhs)
            }
        }
        impl<const N: usize> $trt<&Jet<N>> for &Jet<N> {
            type Output = Jet<N>;
            #[inline(always)]
            fn $mth(self, rhs: &Jet<N>) -> Jet<N> {
                self.$imp(rhs)
            }
        }
    };
}

jet_binop!(Add, add, add_jet);
jet_binop!(Sub, sub, sub_jet);
jet_binop!(Mul, mul, mul_jet);
jet_binop!(Div, div, div_jet);
jet_binop!(Rem, rem, rem_jet);

macro_rules! jet_assign {
    ($trt:ident, $mth:ident, $imp:ident) => {
        impl<const N: usize> $trt for Jet<N> {
            #[inline(always)]
            fn $mth(&mut self, rhs: Jet<N>) {
                *self = self.$imp(&rhs);
            }
        }
    };
}

jet_assign!(AddAssign, add_assign, add_jet);
jet_assign!(SubAssign, sub_assign, sub_jet);
jet_assign!(MulAssign, mul_assign, mul_jet);
jet_assign!(DivAssign, div_assign, div_jet);
jet_assign!(RemAssign, rem_assign, rem_jet);

// Operations with a real, as `num-dual`: `+`/`-` change the real part only; `*`/`/` scale
// (divide) every part.
impl<const N: usize> Add<f64> for Jet<N> {
    type Output = Jet<N>;
    #[inline(always)]
    fn add(mut self, rhs: f64) -> Jet<N> {
        self.re += rhs;
        self
    }
}
impl<const N: usize> Sub<f64> for Jet<N> {
    type Output = Jet<N>;
    #[inline(always)]
    fn sub(mut self, rhs: f64) -> Jet<N> {
        self.re -= rhs;
        self
    }
}
impl<const N: usize> Mul<f64> for Jet<N> {
    type Output = Jet<N>;
    #[inline(always)]
    fn mul(mut self, rhs: f64) -> Jet<N> {
        self.re *= rhs;
        for e in self.eps.iter_mut() {
            *e *= rhs;
        }
        self
    }
}
impl<const N: usize> Div<f64> for Jet<N> {
    type Output = Jet<N>;
    #[inline(always)]
    fn div(mut self, rhs: f64) -> Jet<N> {
        self.re /= rhs;
        for e in self.eps.iter_mut() {
            *e /= rhs;
        }
        self
    }
}
impl<const N: usize> Rem<f64> for Jet<N> {
    type Output = Jet<N>;
    #[inline]
    fn rem(mut self, rhs: f64) -> Jet<N> {
        self.re %= rhs;
        self
    }
}
impl<const N: usize> Neg for Jet<N> {
    type Output = Jet<N>;
    #[inline(always)]
    fn neg(self) -> Jet<N> {
        Jet {
            re: -self.re,
            eps: self.map_eps(|e| -e),
        }
    }
}
impl_dual_common!([const N: usize], Jet<N>);

impl<const N: usize> fmt::Display for Jet<N> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{} + {:?}ε", self.re, self.eps)
    }
}

impl<const N: usize> DualNum for Jet<N> {
    type Primitive = f64;
    const NDERIV: usize = 1;
    type InnerDual = f64;

    #[inline(always)]
    fn from_re(re: f64) -> Self {
        Self::constant(re)
    }
    #[inline]
    fn scale(self, factor: &f64) -> Self {
        self * *factor
    }
    #[inline]
    fn recip(&self) -> Self {
        let rec = self.re.recip();
        self.chain(rec, -rec * rec)
    }
    #[inline]
    fn powi(&self, n: i32) -> Self {
        match n {
            0 => Self::one(),
            1 => *self,
            2 => self * self,
            _ => {
                let pow3 = self.re.powi(n - 3);
                let re = self.re;
                self.chain(pow3 * re * re * re, pow3 * re * re * n as f64)
            }
        }
    }
    #[inline]
    fn powf(&self, n: f64) -> Self {
        if n == 0.0 {
            Self::one()
        } else if n == 1.0 {
            *self
        } else if (n - 1.0 - 1.0).abs() < f64::EPSILON {
            self * self
        } else {
            let pow3 = self.re.powf(n - 1.0 - 1.0 - 1.0);
            let re = self.re;
            self.chain(pow3 * re * re * re, pow3 * re * re * n)
        }
    }
    #[inline]
    fn sqrt(&self) -> Self {
        let rec = self.re.recip();
        let f0 = self.re.sqrt();
        self.chain(f0, f0 * rec * 0.5)
    }
    #[inline]
    fn cbrt(&self) -> Self {
        let rec = self.re.recip();
        let f0 = self.re.cbrt();
        self.chain(f0, f0 * rec * (1.0 / 3.0))
    }
    #[inline]
    fn exp(&self) -> Self {
        let f = self.re.exp();
        self.chain(f, f)
    }
    #[inline]
    fn exp2(&self) -> Self {
        let f0 = self.re.exp2();
        self.chain(f0, f0 * 2.0f64.ln())
    }
    #[inline]
    fn exp_m1(&self) -> Self {
        self.chain(self.re.exp_m1(), self.re.exp())
    }
    #[inline]
    fn ln(&self) -> Self {
        let rec = self.re.recip();
        self.chain(self.re.ln(), rec)
    }
    #[inline]
    fn log(&self, base: f64) -> Self {
        let rec = self.re.recip();
        self.chain(self.re.log(base), rec / base.ln())
    }
    #[inline]
    fn log2(&self) -> Self {
        let rec = self.re.recip();
        self.chain(self.re.log2(), rec / (1.0f64 + 1.0).ln())
    }
    #[inline]
    fn log10(&self) -> Self {
        let rec = self.re.recip();
        self.chain(self.re.log10(), rec / std::f64::consts::LN_10)
    }
    #[inline]
    fn ln_1p(&self) -> Self {
        let rec = (self.re + 1.0).recip();
        self.chain(self.re.ln_1p(), rec)
    }
    #[inline]
    fn sin(&self) -> Self {
        let (s, c) = self.re.sin_cos();
        self.chain(s, c)
    }
    #[inline]
    fn cos(&self) -> Self {
        let (s, c) = self.re.sin_cos();
        self.chain(c, -s)
    }
    #[inline]
    fn tan(&self) -> Self {
        let (s, c) = self.sin_cos();
        s / c
    }
    #[inline]
    fn sin_cos(&self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (self.chain(s, c), self.chain(c, -s))
    }
    #[inline]
    fn asin(&self) -> Self {
        let rec = (1.0 - self.re * self.re).recip();
        self.chain(self.re.asin(), rec.sqrt())
    }
    #[inline]
    fn acos(&self) -> Self {
        let rec = (1.0 - self.re * self.re).recip();
        self.chain(self.re.acos(), -rec.sqrt())
    }
    #[inline]
    fn atan(&self) -> Self {
        let rec = (1.0 + self.re * self.re).recip();
        self.chain(self.re.atan(), rec)
    }
    #[inline]
    fn atan2(&self, other: Self) -> Self {
        let mut res = (self / other).atan();
        res.re = self.re.atan2(other.re);
        res
    }
    #[inline]
    fn sinh(&self) -> Self {
        self.chain(self.re.sinh(), self.re.cosh())
    }
    #[inline]
    fn cosh(&self) -> Self {
        self.chain(self.re.cosh(), self.re.sinh())
    }
    #[inline]
    fn tanh(&self) -> Self {
        self.sinh() / self.cosh()
    }
    #[inline]
    fn asinh(&self) -> Self {
        let rec = (1.0 + self.re * self.re).recip();
        self.chain(self.re.asinh(), rec.sqrt())
    }
    #[inline]
    fn acosh(&self) -> Self {
        let rec = (self.re * self.re - 1.0).recip();
        self.chain(self.re.acosh(), rec.sqrt())
    }
    #[inline]
    fn atanh(&self) -> Self {
        let rec = (1.0 - self.re * self.re).recip();
        self.chain(self.re.atanh(), rec)
    }
    fn sph_j0(&self) -> Self {
        if self.re.abs() < f64::EPSILON {
            Self::one() - self * self / 6.0
        } else {
            self.sin() / self
        }
    }
    fn sph_j1(&self) -> Self {
        if self.re.abs() < f64::EPSILON {
            *self / 3.0
        } else {
            let (s, c) = self.sin_cos();
            (s - self * c) / (self * self)
        }
    }
    fn sph_j2(&self) -> Self {
        if self.re.abs() < f64::EPSILON {
            self * self / 15.0
        } else {
            let (s, c) = self.sin_cos();
            let s2 = self * self;
            ((s - self * c) * 3.0 - s2 * s) / (s2 * self)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::{Derivative, DualSVec64};

    type J = Jet<3>;
    type D = DualSVec64<3>;

    fn pair(re: f64, eps: [f64; 3]) -> (J, D) {
        (
            J { re, eps },
            D::new(re, Derivative::some(nalgebra::SVector::from(eps))),
        )
    }

    fn same(what: &str, j: J, d: D) {
        let de: [f64; 3] = d.eps.0.map(|e| [e[0], e[1], e[2]]).unwrap_or([0.0; 3]);
        assert_eq!(
            j.re.to_bits(),
            d.re.to_bits(),
            "{what}: value {} vs {}",
            j.re,
            d.re
        );
        for i in 0..3 {
            // The same number; an exact zero may differ in sign where num-dual had none.
            assert!(
                j.eps[i].to_bits() == de[i].to_bits() || (j.eps[i] == 0.0 && de[i] == 0.0),
                "{what}: derivative {i}: {} vs {}",
                j.eps[i],
                de[i]
            );
        }
    }

    /// Every operation and elementary function gives num-dual's numbers, bit for bit.
    #[test]
    fn every_operation_is_num_duals() {
        let (a, da) = pair(0.37, [1.0, -0.25, 2.5]);
        let (b, db) = pair(-1.9, [0.5, 3.0, -0.75]);
        let (c, dc) = pair(1.6, [0.0, 1.0, 0.3]);
        let (s, ds) = pair(0.42, [-2.0, 0.1, 0.7]);
        check_every_operation!(same, a, da, b, db, c, dc, s, ds);
    }

    /// The remainder's derivative where the quotient's integer part is constant, against a
    /// central difference.
    #[test]
    fn remainder_is_differentiated() {
        let a = Jet::<1>::constant(7.3).derivative(0);
        let b = Jet::<1>::constant(2.0);
        let r = a % b;
        assert!((r.re - 1.3).abs() < 1e-12);
        let h = 1e-6;
        let fd = ((7.3 + h) % 2.0 - (7.3 - h) % 2.0) / (2.0 * h);
        assert!((r.eps[0] - fd).abs() < 1e-6);
        let r = b % a;
        assert_eq!(r.re, 2.0);
        assert_eq!(r.eps[0], 0.0);
    }

    #[test]
    fn seeding_sets_one_direction() {
        let j = Jet::<4>::constant(2.0).derivative(2);
        assert_eq!(j.eps, [0.0, 0.0, 1.0, 0.0]);
        assert_eq!(j.re, 2.0);
        assert_eq!(
            "1.5"
                .parse::<f64>()
                .ok()
                .and_then(Jet::<2>::from_f64)
                .unwrap()
                .re,
            1.5
        );
        assert_eq!(Jet::<2>::from_str_radix("2.5", 10).unwrap().re, 2.5);
    }
}
