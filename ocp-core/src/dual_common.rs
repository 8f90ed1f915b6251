//! The traits the framework's dual numbers ([`crate::jet::Jet`], [`crate::hyperjet::HyperJet`])
//! share word for word: operations with a real, constants, signs, sums and products, and
//! comparisons on the real part.

/// Implements the shared traits for `$t` with generic parameters `[$g]`; the type has a
/// `re: f64` field, `constant(re)`, `Neg`, `Add`, `Sub`, `Mul`, `Div`, `Rem` with itself and
/// with `f64`, and `DualNum::recip` in scope at the call.
macro_rules! impl_dual_common {
    ([$($g:tt)*], $t:ty) => {
        impl<$($g)*> AddAssign<f64> for $t {
            #[inline(always)]
            fn add_assign(&mut self, rhs: f64) {
                *self = *self + rhs;
            }
        }
        impl<$($g)*> SubAssign<f64> for $t {
            #[inline(always)]
            fn sub_assign(&mut self, rhs: f64) {
                *self = *self - rhs;
            }
        }
        impl<$($g)*> MulAssign<f64> for $t {
            #[inline(always)]
            fn mul_assign(&mut self, rhs: f64) {
                *self = *self * rhs;
            }
        }
        impl<$($g)*> DivAssign<f64> for $t {
            #[inline(always)]
            fn div_assign(&mut self, rhs: f64) {
                *self = *self / rhs;
            }
        }
        impl<$($g)*> RemAssign<f64> for $t {
            #[inline]
            fn rem_assign(&mut self, rhs: f64) {
                *self = *self % rhs;
            }
        }

        impl<$($g)*> Neg for &$t {
            type Output = $t;
            #[inline(always)]
            fn neg(self) -> $t {
                -*self
            }
        }

        impl<$($g)*> From<f64> for $t {
            #[inline(always)]
            fn from(re: f64) -> Self {
                Self::constant(re)
            }
        }

        impl<$($g)*> Zero for $t {
            #[inline(always)]
            fn zero() -> Self {
                Self::constant(0.0)
            }
            #[inline]
            fn is_zero(&self) -> bool {
                self.re.is_zero()
            }
        }

        impl<$($g)*> One for $t {
            #[inline(always)]
            fn one() -> Self {
                Self::constant(1.0)
            }
            #[inline]
            fn is_one(&self) -> bool {
                self.re.is_one()
            }
        }

        impl<$($g)*> Num for $t {
            type FromStrRadixErr = <f64 as Num>::FromStrRadixErr;
            /// A constant parsed as `f64` would be.
            fn from_str_radix(s: &str, radix: u32) -> Result<Self, Self::FromStrRadixErr> {
                f64::from_str_radix(s, radix).map(Self::constant)
            }
        }

        impl<$($g)*> Signed for $t {
            #[inline]
            fn abs(&self) -> Self {
                if self.is_positive() {
                    *self
                } else {
                    -self
                }
            }
            #[inline]
            fn abs_sub(&self, other: &Self) -> Self {
                if self.re > other.re {
                    self - other
                } else {
                    Self::zero()
                }
            }
            #[inline]
            fn signum(&self) -> Self {
                if self.is_positive() {
                    Self::one()
                } else if self.is_zero() {
                    Self::zero()
                } else {
                    -Self::one()
                }
            }
            #[inline]
            fn is_positive(&self) -> bool {
                Signed::is_positive(&self.re)
            }
            #[inline]
            fn is_negative(&self) -> bool {
                Signed::is_negative(&self.re)
            }
        }

        impl<$($g)*> Inv for $t {
            type Output = Self;
            #[inline]
            fn inv(self) -> Self {
                self.recip()
            }
        }

        impl<$($g)*> Sum for $t {
            fn sum<I: Iterator<Item = Self>>(iter: I) -> Self {
                iter.fold(Self::zero(), |acc, c| acc + c)
            }
        }
        impl<'a, $($g)*> Sum<&'a $t> for $t {
            fn sum<I: Iterator<Item = &'a $t>>(iter: I) -> Self {
                iter.fold(Self::zero(), |acc, c| acc + c)
            }
        }
        impl<$($g)*> Product for $t {
            fn product<I: Iterator<Item = Self>>(iter: I) -> Self {
                iter.fold(Self::one(), |acc, c| acc * c)
            }
        }
        impl<'a, $($g)*> Product<&'a $t> for $t {
            fn product<I: Iterator<Item = &'a $t>>(iter: I) -> Self {
                iter.fold(Self::one(), |acc, c| acc * c)
            }
        }

        impl<$($g)*> FromPrimitive for $t {
            fn from_i64(n: i64) -> Option<Self> {
                f64::from_i64(n).map(Self::constant)
            }
            fn from_u64(n: u64) -> Option<Self> {
                f64::from_u64(n).map(Self::constant)
            }
            fn from_f64(n: f64) -> Option<Self> {
                Some(Self::constant(n))
            }
        }

        impl<$($g)*> DualStruct for $t {
            type Real = f64;
            type Inner = f64;
            #[inline(always)]
            fn re(&self) -> f64 {
                self.re
            }
            #[inline(always)]
            fn from_inner(inner: &f64) -> Self {
                Self::constant(*inner)
            }
        }

        impl<$($g)*> Mappable<Self> for $t {
            type Output<O> = O;
            #[inline]
            fn map_dual<G: Fn(Self) -> O, O>(self, g: G) -> O {
                g(self)
            }
        }

        /// Comparisons look at the real part only, so that dual code takes the branches real code
        /// takes.
        impl<$($g)*> PartialEq for $t {
            #[inline]
            fn eq(&self, other: &Self) -> bool {
                self.re == other.re
            }
        }
        impl<$($g)*> PartialEq<f64> for $t {
            #[inline]
            fn eq(&self, other: &f64) -> bool {
                self.re == *other
            }
        }
        impl<$($g)*> PartialOrd for $t {
            #[inline]
            fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
                self.re.partial_cmp(&other.re)
            }
        }
        impl<$($g)*> PartialOrd<f64> for $t {
            #[inline]
            fn partial_cmp(&self, other: &f64) -> Option<std::cmp::Ordering> {
                self.re.partial_cmp(other)
            }
        }
    };
}
