//! Matrix-vector products in the AVX2 builds: [`super::gemv`]'s operations in its order, four
//! rows (or four dot-product accumulators) to a register, the last rows of a column read and
//! written with masks, so the results are bitwise the portable build's at every size.

use super::arith::MulAdd;
use super::riccati_avx::transpose4;
use super::riccati_padded::{lanes, ld, st};
use std::arch::x86_64::{
    __m256d, _mm256_add_pd, _mm256_castpd256_pd128, _mm256_extractf128_pd, _mm256_maskload_pd,
    _mm256_maskstore_pd, _mm256_set1_pd, _mm256_setr_pd, _mm256_setzero_pd, _mm_add_pd,
    _mm_cvtsd_f64, _mm_unpackhi_pd,
};

/// `y += alpha A x` for the column-major `r x c` matrix `a` (`r, c >= 1`): per entry of `y`, the
/// columns in blocks of four summed in pairs ([`MulAdd::madd4`]), then the remaining columns
/// one by one, as the portable kernel.
///
/// # Safety
/// AVX2 (and FMA for the fused build); `a.len() >= r c`, `x.len() >= c`, `y.len() >= r`.
#[inline(always)]
pub(super) unsafe fn gemv_n<M: MulAdd>(
    y: &mut [f64],
    alpha: f64,
    a: &[f64],
    r: usize,
    c: usize,
    x: &[f64],
) {
    debug_assert!(a.len() >= r * c && x.len() >= c && y.len() >= r);
    let (ap, yp) = (a.as_ptr(), y.as_mut_ptr());
    let (r4, tail) = (r - r % 4, r % 4);
    let mask = lanes(tail);
    let mut j = 0;
    while j + 4 <= c {
        let s = [
            _mm256_set1_pd(alpha * x[j]),
            _mm256_set1_pd(alpha * x[j + 1]),
            _mm256_set1_pd(alpha * x[j + 2]),
            _mm256_set1_pd(alpha * x[j + 3]),
        ];
        let cols = [
            ap.add(r * j),
            ap.add(r * (j + 1)),
            ap.add(r * (j + 2)),
            ap.add(r * (j + 3)),
        ];
        let mut i = 0;
        while i < r4 {
            let col = [
                ld(cols[0].add(i)),
                ld(cols[1].add(i)),
                ld(cols[2].add(i)),
                ld(cols[3].add(i)),
            ];
            st(yp.add(i), M::vmadd4(ld(yp.add(i)), col, s));
            i += 4;
        }
        if tail > 0 {
            let col = [
                _mm256_maskload_pd(cols[0].add(i), mask),
                _mm256_maskload_pd(cols[1].add(i), mask),
                _mm256_maskload_pd(cols[2].add(i), mask),
                _mm256_maskload_pd(cols[3].add(i), mask),
            ];
            let v = M::vmadd4(_mm256_maskload_pd(yp.add(i), mask), col, s);
            _mm256_maskstore_pd(yp.add(i), mask, v);
        }
        j += 4;
    }
    while j < c {
        let s = _mm256_set1_pd(alpha * x[j]);
        let col = ap.add(r * j);
        let mut i = 0;
        while i < r4 {
            st(yp.add(i), M::vmadd(s, ld(col.add(i)), ld(yp.add(i))));
            i += 4;
        }
        if tail > 0 {
            let v = M::vmadd(
                s,
                _mm256_maskload_pd(col.add(i), mask),
                _mm256_maskload_pd(yp.add(i), mask),
            );
            _mm256_maskstore_pd(yp.add(i), mask, v);
        }
        j += 1;
    }
}

/// `y += alpha A' x` for the column-major `r x c` matrix `a` (`r, c >= 1`): each entry a dot
/// product with four accumulators (one register), combined as `(a0 + a2) + (a1 + a3)`, then
/// the last `r % 4` terms one by one, as the portable kernel.
///
/// # Safety
/// As [`gemv_n`], with `x.len() >= r`, `y.len() >= c`.
#[inline(always)]
pub(super) unsafe fn gemv_t<M: MulAdd>(
    y: &mut [f64],
    alpha: f64,
    a: &[f64],
    r: usize,
    c: usize,
    x: &[f64],
) {
    debug_assert!(a.len() >= r * c && x.len() >= r && y.len() >= c);
    let (ap, xp) = (a.as_ptr(), x.as_ptr());
    let r4 = r - r % 4;
    // The dot product of column `j` from its accumulator register.
    let finish = |j: usize, acc: __m256d| {
        let col = ap.add(r * j);
        // [a0 + a2, a1 + a3], then their sum.
        let pair = _mm_add_pd(_mm256_castpd256_pd128(acc), _mm256_extractf128_pd::<1>(acc));
        let mut s = _mm_cvtsd_f64(pair) + _mm_cvtsd_f64(_mm_unpackhi_pd(pair, pair));
        for i in r4..r {
            s = M::madd(*col.add(i), x[i], s);
        }
        s
    };
    let mut j = 0;
    while j + 4 <= c {
        let cols = [
            ap.add(r * j),
            ap.add(r * (j + 1)),
            ap.add(r * (j + 2)),
            ap.add(r * (j + 3)),
        ];
        let mut acc = [_mm256_setzero_pd(); 4];
        let mut i = 0;
        while i < r4 {
            let xv = ld(xp.add(i));
            for e in 0..4 {
                acc[e] = M::vmadd(ld(cols[e].add(i)), xv, acc[e]);
            }
            i += 4;
        }
        // The four sums at once: lane `l` of `t[l']` is accumulator `l'` of column `j + l`, so
        // `(t0 + t2) + (t1 + t3)` is each column's `(a0 + a2) + (a1 + a3)`.
        let t = transpose4(acc);
        let mut sum = _mm256_add_pd(_mm256_add_pd(t[0], t[2]), _mm256_add_pd(t[1], t[3]));
        for i in r4..r {
            let col = _mm256_setr_pd(
                *cols[0].add(i),
                *cols[1].add(i),
                *cols[2].add(i),
                *cols[3].add(i),
            );
            sum = M::vmadd(col, _mm256_set1_pd(x[i]), sum);
        }
        let yp = y.as_mut_ptr().add(j);
        st(yp, M::vmadd(_mm256_set1_pd(alpha), sum, ld(yp)));
        j += 4;
    }
    while j < c {
        let col = ap.add(r * j);
        let mut acc = _mm256_setzero_pd();
        let mut i = 0;
        while i < r4 {
            acc = M::vmadd(ld(col.add(i)), ld(xp.add(i)), acc);
            i += 4;
        }
        y[j] = M::madd(alpha, finish(j, acc), y[j]);
        j += 1;
    }
}
