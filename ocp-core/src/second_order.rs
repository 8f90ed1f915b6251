//! The operations and elementary functions the framework's second-order dual numbers
//! ([`crate::hyperjet::HyperJet`], [`crate::symjet::SymJet`]) share: every one is written in
//! terms of a few kernels each type provides (`constant`, `chain`, `zip`, `map_parts`,
//! `add_hyper`, `sub_hyper`, `mul_hyper`, `div_hyper`, `rem_hyper`), with `num-dual`'s
//! formulas (`f0`, `f1`, `f2` of every function, in its order).

macro_rules! second_order_binop {
    ([$($g:tt)*], $t:ty, $trt:ident, $mth:ident, $imp:ident) => {
        impl<$($g)*> $trt for $t {
            type Output = $t;
            #[inline(always)]
            fn $mth(self, rhs: $t) -> $t {
                self.$imp(&rhs)
            }
        }
        impl<$($g)*> $trt<&$t> for $t {
            type Output = $t;
            #[inline(always)]
            fn $mth(self, rhs: &$t) -> $t {
                self.$imp(rhs)
            }
        }
        impl<$($g)*> $trt<$t> for &$t {
            type Output = $t;
            #[inline(always)]
            fn $mth(self, rhs: $t) -> $t {
                self.$imp(&rhs)
            }
        }
        impl<$($g)*> $trt<&$t> for &$t {
            type Output = $t;
            #[inline(always)]
            fn $mth(self, rhs: &$t) -> $t {
                self.$imp(rhs)
            }
        }
    };
}

macro_rules! second_order_assign {
    ([$($g:tt)*], $t:ty, $trt:ident, $mth:ident, $imp:ident) => {
        impl<$($g)*> $trt for $t {
            #[inline(always)]
            fn $mth(&mut self, rhs: $t) {
                *self = self.$imp(&rhs);
            }
        }
    };
}

/// Implements the arithmetic operators, the traits of [`impl_dual_common`] and `num-dual`'s
/// `DualNum` for the second-order dual number `$t` with generic parameters `[$g]`, from the
/// type's kernels (see the module documentation).
macro_rules! impl_second_order_dual {
    ([$($g:tt)*], $t:ty) => {
        second_order_binop!([$($g)*], $t, Add, add, add_hyper);
        second_order_binop!([$($g)*], $t, Sub, sub, sub_hyper);
        second_order_binop!([$($g)*], $t, Mul, mul, mul_hyper);
        second_order_binop!([$($g)*], $t, Div, div, div_hyper);
        second_order_binop!([$($g)*], $t, Rem, rem, rem_hyper);

        second_order_assign!([$($g)*], $t, AddAssign, add_assign, add_hyper);
        second_order_assign!([$($g)*], $t, SubAssign, sub_assign, sub_hyper);
        second_order_assign!([$($g)*], $t, MulAssign, mul_assign, mul_hyper);
        second_order_assign!([$($g)*], $t, DivAssign, div_assign, div_hyper);
        second_order_assign!([$($g)*], $t, RemAssign, rem_assign, rem_hyper);

        // Operations with a real, as `num-dual`: `+`/`-` change the real part only; `*`/`/` scale
        // (divide) every part.
        impl<$($g)*> Add<f64> for $t {
            type Output = $t;
            #[inline(always)]
            fn add(mut self, rhs: f64) -> $t {
                self.re += rhs;
                self
            }
        }
        impl<$($g)*> Sub<f64> for $t {
            type Output = $t;
            #[inline(always)]
            fn sub(mut self, rhs: f64) -> $t {
                self.re -= rhs;
                self
            }
        }
        impl<$($g)*> Mul<f64> for $t {
            type Output = $t;
            #[inline(always)]
            fn mul(self, rhs: f64) -> $t {
                self.map_parts(self.re * rhs, |e| e * rhs)
            }
        }
        impl<$($g)*> Div<f64> for $t {
            type Output = $t;
            #[inline(always)]
            fn div(self, rhs: f64) -> $t {
                self.map_parts(self.re / rhs, |e| e / rhs)
            }
        }
        impl<$($g)*> Rem<f64> for $t {
            type Output = $t;
            #[inline]
            fn rem(mut self, rhs: f64) -> $t {
                self.re %= rhs;
                self
            }
        }
        impl<$($g)*> Neg for $t {
            type Output = $t;
            #[inline(always)]
            fn neg(self) -> $t {
                self.map_parts(-self.re, |e| -e)
            }
        }
        impl_dual_common!([$($g)*], $t);

        // The elementary functions: `num-dual`'s `f0`, `f1`, `f2` for each, in its order.
        impl<$($g)*> DualNum for $t {
            type Primitive = f64;
            const NDERIV: usize = 2;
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
                let f0 = rec;
                let f1 = -f0 * rec;
                let f2 = -f1 * rec * 2.0;
                self.chain(f0, f1, f2)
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
                        let f0 = pow3 * re * re * re;
                        let f1 = pow3 * re * re * n as f64;
                        let f2 = pow3 * re * (n * (n - 1)) as f64;
                        self.chain(f0, f1, f2)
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
                    let n1 = n - 1.0;
                    let n2 = n1 - 1.0;
                    let n3 = n2 - 1.0;
                    let pow3 = self.re.powf(n3);
                    let re = self.re;
                    let f0 = pow3 * re * re * re;
                    let f1 = pow3 * re * re * n;
                    let f2 = pow3 * re * n * n1;
                    self.chain(f0, f1, f2)
                }
            }
            #[inline]
            fn sqrt(&self) -> Self {
                let rec = self.re.recip();
                let half = 0.5;
                let f0 = self.re.sqrt();
                let f1 = f0 * rec * half;
                let f2 = -f1 * rec * half;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn cbrt(&self) -> Self {
                let rec = self.re.recip();
                let third = 1.0 / 3.0;
                let f0 = self.re.cbrt();
                let f1 = f0 * rec * third;
                let f2 = f1 * rec * (third - 1.0);
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn exp(&self) -> Self {
                let f = self.re.exp();
                self.chain(f, f, f)
            }
            #[inline]
            fn exp2(&self) -> Self {
                let ln2 = 2.0f64.ln();
                let f0 = self.re.exp2();
                let f1 = f0 * ln2;
                let f2 = f1 * ln2;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn exp_m1(&self) -> Self {
                let f0 = self.re.exp_m1();
                let f1 = self.re.exp();
                self.chain(f0, f1, f1)
            }
            #[inline]
            fn ln(&self) -> Self {
                let rec = self.re.recip();
                let f0 = self.re.ln();
                let f1 = rec;
                let f2 = -f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn log(&self, base: f64) -> Self {
                let rec = self.re.recip();
                let f0 = self.re.log(base);
                let f1 = rec / base.ln();
                let f2 = -f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn log2(&self) -> Self {
                let rec = self.re.recip();
                let f0 = self.re.log2();
                let f1 = rec / (1.0f64 + 1.0).ln();
                let f2 = -f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn log10(&self) -> Self {
                let rec = self.re.recip();
                let f0 = self.re.log10();
                let f1 = rec / std::f64::consts::LN_10;
                let f2 = -f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn ln_1p(&self) -> Self {
                let rec = (self.re + 1.0).recip();
                let f0 = self.re.ln_1p();
                let f1 = rec;
                let f2 = -f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn sin(&self) -> Self {
                let (s, c) = self.re.sin_cos();
                self.chain(s, c, -s)
            }
            #[inline]
            fn cos(&self) -> Self {
                let (s, c) = self.re.sin_cos();
                self.chain(c, -s, -c)
            }
            #[inline]
            fn sin_cos(&self) -> (Self, Self) {
                let (s, c) = self.re.sin_cos();
                (self.chain(s, c, -s), self.chain(c, -s, -c))
            }
            #[inline]
            fn tan(&self) -> Self {
                let (s, c) = self.sin_cos();
                s / c
            }
            #[inline]
            fn asin(&self) -> Self {
                let rec = (1.0 - self.re * self.re).recip();
                let f0 = self.re.asin();
                let f1 = rec.sqrt();
                let f2 = self.re * f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn acos(&self) -> Self {
                let rec = (1.0 - self.re * self.re).recip();
                let f0 = self.re.acos();
                let f1 = -rec.sqrt();
                let f2 = self.re * f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn atan(&self) -> Self {
                let rec = (1.0 + self.re * self.re).recip();
                let f0 = self.re.atan();
                let f1 = rec;
                let two = 1.0 + 1.0;
                let f2 = -self.re * f1 * rec * two;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn atan2(&self, other: Self) -> Self {
                let mut res = (self / other).atan();
                res.re = self.re.atan2(other.re);
                res
            }
            #[inline]
            fn sinh(&self) -> Self {
                let s = self.re.sinh();
                let c = self.re.cosh();
                self.chain(s, c, s)
            }
            #[inline]
            fn cosh(&self) -> Self {
                let s = self.re.sinh();
                let c = self.re.cosh();
                self.chain(c, s, c)
            }
            #[inline]
            fn tanh(&self) -> Self {
                self.sinh() / self.cosh()
            }
            #[inline]
            fn asinh(&self) -> Self {
                let rec = (1.0 + self.re * self.re).recip();
                let f0 = self.re.asinh();
                let f1 = rec.sqrt();
                let f2 = -self.re * f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn acosh(&self) -> Self {
                let rec = (self.re * self.re - 1.0).recip();
                let f0 = self.re.acosh();
                let f1 = rec.sqrt();
                let f2 = -self.re * f1 * rec;
                self.chain(f0, f1, f2)
            }
            #[inline]
            fn atanh(&self) -> Self {
                let rec = (1.0 - self.re * self.re).recip();
                let f0 = self.re.atanh();
                let f1 = rec;
                let two = 1.0 + 1.0;
                let f2 = self.re * f1 * rec * two;
                self.chain(f0, f1, f2)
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
    };
}
