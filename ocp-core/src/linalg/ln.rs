//! The natural logarithm of the penalties, one value at a time ([`ln`]) or four to a 256-bit
//! register ([`ln_in_place`]), with the same bits either way.
//!
//! The relaxed barrier takes a logarithm of every penalised row twice per SQP iteration (the
//! linearisation and the line search): the C library's `log`, a call per row, was 6-9 % of a
//! Gauss-Newton iteration (docs/performance.md, session 19). Here `x = 2^e m` with `m` in
//! `[sqrt(2)/2, sqrt(2))`, `f = m - 1`, `s = f / (2 + f)` and
//! `ln(m) = 2 atanh(s) = f - s (f - R(s^2))` with `R(z) = sum_{k=1}^{10} 2 z^k / (2k + 1)`
//! (the series' truncation is below 1e-18 relative for `|s| <= 0.172`), and
//! `ln(x) = e ln2_hi + (ln(m) + e ln2_lo)` with `ln2_hi` short enough that `e ln2_hi` is
//! exact. Only IEEE operations, each rounded once, in one fixed order: the register version
//! computes exactly the scalar one's values lane by lane. The result is within one unit in
//! the last place of the exact logarithm (tested against `f64::ln` on a million points); zero,
//! negative, subnormal, infinite and NaN inputs take `f64::ln`.

use super::arith::{dispatch, MulAdd};

/// `ln 2` to 33 significant bits (32 stored mantissa bits): `e LN2_HI` is exact for every
/// exponent `e`.
const LN2_HI: f64 = 0.6931471804855391;
/// `ln 2 - LN2_HI`.
const LN2_LO: f64 = 7.440617110012397e-11;
/// Mantissas above this are halved (the exponent raised by one).
const SQRT2: f64 = std::f64::consts::SQRT_2;
/// `2 / (2k + 1)` for `k = 1..=10`: the series of `2 atanh(s) / s - 2` in `z = s^2`.
const SERIES: [f64; 10] = [
    2.0 / 3.0,
    2.0 / 5.0,
    2.0 / 7.0,
    2.0 / 9.0,
    2.0 / 11.0,
    2.0 / 13.0,
    2.0 / 15.0,
    2.0 / 17.0,
    2.0 / 19.0,
    2.0 / 21.0,
];
const MANTISSA: u64 = (1 << 52) - 1;
const ONE_BITS: u64 = 0x3ff0_0000_0000_0000;
/// `2^52` as bits: or-ed with a biased exponent it reads `2^52 + exponent` exactly.
const MAGIC_BITS: u64 = 0x4330_0000_0000_0000;
const MAGIC_PLUS_BIAS: f64 = 4503599627370496.0 + 1023.0;

/// Whether `x` is a positive, finite, normal number (the inputs the reduction handles).
#[inline(always)]
fn in_range(x: f64) -> bool {
    (f64::MIN_POSITIVE..=f64::MAX).contains(&x)
}

/// The reduction and series for a positive normal `x`.
#[inline(always)]
fn ln_normal(x: f64) -> f64 {
    let bits = x.to_bits();
    let m = f64::from_bits((bits & MANTISSA) | ONE_BITS);
    let big = m > SQRT2;
    let m = if big { m * 0.5 } else { m };
    let biased = f64::from_bits((bits >> 52) | MAGIC_BITS) - MAGIC_PLUS_BIAS;
    let e = biased + if big { 1.0 } else { 0.0 };
    let f = m - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let mut p = SERIES[9];
    for &c in SERIES[..9].iter().rev() {
        p = c + z * p;
    }
    let r = z * p;
    let t = s * (f - r) - e * LN2_LO;
    e * LN2_HI + (f - t)
}

/// The natural logarithm of `x`, within one unit in the last place (module docs).
#[inline(always)]
pub fn ln(x: f64) -> f64 {
    if in_range(x) {
        ln_normal(x)
    } else {
        x.ln()
    }
}

/// Replaces every entry of `v` by its natural logarithm, bitwise [`ln`] of each.
pub fn ln_in_place(v: &mut [f64]) {
    ln_dispatch(v)
}

dispatch! {
    fn ln_dispatch(v: &mut [f64]) => ln_impl
}

#[inline(always)]
fn ln_impl<M: MulAdd>(v: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if M::AVX {
        // SAFETY: the AVX builds run only where detection found AVX2.
        unsafe { ln_avx(v) };
        return;
    }
    for x in v.iter_mut() {
        *x = ln(*x);
    }
}

/// [`ln`] four entries at a time; a register with an entry out of range, and the last
/// `len % 4` entries, one at a time.
///
/// # Safety
/// AVX2.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn ln_avx(v: &mut [f64]) {
    use std::arch::x86_64::*;
    let mut chunks = v.chunks_exact_mut(4);
    let lo = _mm256_set1_pd(f64::MIN_POSITIVE);
    let hi = _mm256_set1_pd(f64::MAX);
    for c in &mut chunks {
        let x = _mm256_loadu_pd(c.as_ptr());
        // All four positive, finite and normal (false for NaN).
        let ok = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(x, lo),
            _mm256_cmp_pd::<_CMP_LE_OQ>(x, hi),
        );
        if _mm256_movemask_pd(ok) != 0b1111 {
            for e in c.iter_mut() {
                *e = ln(*e);
            }
            continue;
        }
        let bits = _mm256_castpd_si256(x);
        let mant = _mm256_or_si256(
            _mm256_and_si256(bits, _mm256_set1_epi64x(MANTISSA as i64)),
            _mm256_set1_epi64x(ONE_BITS as i64),
        );
        let m = _mm256_castsi256_pd(mant);
        let big = _mm256_cmp_pd::<_CMP_GT_OQ>(m, _mm256_set1_pd(SQRT2));
        let m = _mm256_blendv_pd(m, _mm256_mul_pd(m, _mm256_set1_pd(0.5)), big);
        let biased = _mm256_sub_pd(
            _mm256_castsi256_pd(_mm256_or_si256(
                _mm256_srli_epi64::<52>(bits),
                _mm256_set1_epi64x(MAGIC_BITS as i64),
            )),
            _mm256_set1_pd(MAGIC_PLUS_BIAS),
        );
        let e = _mm256_add_pd(biased, _mm256_and_pd(big, _mm256_set1_pd(1.0)));
        let one = _mm256_set1_pd(1.0);
        let f = _mm256_sub_pd(m, one);
        let s = _mm256_div_pd(f, _mm256_add_pd(_mm256_set1_pd(2.0), f));
        let z = _mm256_mul_pd(s, s);
        let mut p = _mm256_set1_pd(SERIES[9]);
        for &k in SERIES[..9].iter().rev() {
            p = _mm256_add_pd(_mm256_set1_pd(k), _mm256_mul_pd(z, p));
        }
        let r = _mm256_mul_pd(z, p);
        let t = _mm256_sub_pd(
            _mm256_mul_pd(s, _mm256_sub_pd(f, r)),
            _mm256_mul_pd(e, _mm256_set1_pd(LN2_LO)),
        );
        let y = _mm256_add_pd(
            _mm256_mul_pd(e, _mm256_set1_pd(LN2_HI)),
            _mm256_sub_pd(f, t),
        );
        _mm256_storeu_pd(c.as_mut_ptr(), y);
    }
    for e in chunks.into_remainder() {
        *e = ln(*e);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// Distance in units in the last place between two finite doubles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        let key = |x: f64| {
            let b = x.to_bits() as i64;
            if b < 0 {
                i64::MIN - b
            } else {
                b
            }
        };
        key(a).abs_diff(key(b))
    }

    /// Points spread over every binade of the normal range, around 1 (where the result
    /// cancels), around the mantissa switch at `sqrt(2)`, and the barrier's usual range.
    fn samples() -> Vec<f64> {
        let mut rng = StdRng::seed_from_u64(19);
        let mut v = Vec::new();
        for _ in 0..400_000 {
            v.push(2f64.powf(rng.random_range(-1021.0..1023.0)));
        }
        for _ in 0..200_000 {
            v.push(1.0 + rng.random_range(-0.3..0.42));
        }
        for _ in 0..200_000 {
            v.push(rng.random_range(1e-3..50.0));
        }
        for _ in 0..100_000 {
            let m = SQRT2 * (1.0 + rng.random_range(-1e-12..1e-12));
            v.push(m * 2f64.powi(rng.random_range(-20..20)));
        }
        for _ in 0..100_000 {
            v.push(1.0 + rng.random_range(-1e-9..1e-9));
        }
        v.extend([
            1.0,
            2.0,
            0.5,
            SQRT2,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::EPSILON,
        ]);
        v
    }

    #[test]
    fn ln_is_within_one_ulp_of_the_library_logarithm() {
        let mut worst = (0, 0.0);
        for x in samples() {
            let d = ulps(ln(x), x.ln());
            if d > worst.0 {
                worst = (d, x);
            }
        }
        assert!(worst.0 <= 1, "{} ulps at {:e}", worst.0, worst.1);
        assert_eq!(ln(1.0).to_bits(), 0.0f64.to_bits());
    }

    #[test]
    fn ln_of_special_inputs_is_the_library_value() {
        for x in [
            0.0,
            -0.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e-310,
            5e-324,
        ] {
            assert_eq!(ln(x).to_bits(), x.ln().to_bits(), "{x:e}");
        }
        assert!(ln(f64::NAN).is_nan());
    }

    /// The portable and the AVX2 build compute [`ln`]'s bits, whole registers, registers
    /// holding a special input, and the tail alike. (Called directly, not through the global
    /// kernel switch, which other tests running at the same time read.)
    #[test]
    fn both_builds_of_ln_in_place_are_bitwise_the_scalar_ln() {
        let mut xs = samples();
        xs.truncate(10_001);
        xs[5] = -2.0;
        xs[9] = f64::NAN;
        xs[14] = 0.0;
        xs[10_000] = 3.0;
        let want: Vec<u64> = xs.iter().map(|&x| ln(x).to_bits()).collect();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        let mut portable = xs.clone();
        ln_impl::<super::super::arith::Unfused>(&mut portable);
        assert!(bits(&portable) == want, "portable");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            #[target_feature(enable = "avx2")]
            unsafe fn wide(v: &mut [f64]) {
                ln_impl::<super::super::arith::Wide>(v)
            }
            let mut w = xs.clone();
            // SAFETY: AVX2 detected.
            unsafe { wide(&mut w) };
            assert!(bits(&w) == want, "wide");
        }
    }
}
