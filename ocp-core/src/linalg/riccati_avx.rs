//! The Riccati kernels for stages of exactly 8 states and 4 inputs (a planar body pushed by
//! two robots: the planner's and B1's size), written with 256-bit intrinsics for the AVX2
//! builds.
//!
//! They run the fixed-size path's operations ([`super::riccati`]) in the same order, so their
//! results are bitwise those of the general path, but on the matrices' own column-major
//! storage: each 8-row column is two registers, each stacked 12-row column three, the
//! transposes are register shuffles, only the lower triangles the recursion reads are
//! computed, and nothing is copied entry by entry (the compiler's vectorisation of the
//! fixed-size path spent more instructions on copies than on arithmetic; measured in
//! docs/performance.md, session 11).

#![allow(non_snake_case, clippy::needless_range_loop)]

use super::arith::MulAdd;
use super::riccati::{
    factor_with_retries, pivot_root, write_input_factor, NotPositiveDefinite, Regularization,
    RiccatiPolicy, RiccatiStage,
};
use std::arch::x86_64::{
    __m256d, _mm256_add_pd, _mm256_blend_pd, _mm256_cvtsd_f64, _mm256_loadu_pd, _mm256_mul_pd,
    _mm256_permute2f128_pd, _mm256_permute4x64_pd, _mm256_set1_pd, _mm256_setzero_pd,
    _mm256_storeu_pd, _mm256_sub_pd, _mm256_unpackhi_pd, _mm256_unpacklo_pd, _mm256_xor_pd,
};

type V = __m256d;

/// States, inputs and stacked variables `z = [u; x]` of the kernels.
const X: usize = 8;
const U: usize = 4;
const Z: usize = 12;

/// Four lanes of `s` from `at`.
///
/// # Safety
/// AVX2, and `at + 4 <= s.len()` (checked in debug builds).
#[inline(always)]
unsafe fn ld(s: &[f64], at: usize) -> V {
    debug_assert!(at + 4 <= s.len());
    _mm256_loadu_pd(s.as_ptr().add(at))
}

/// Stores four lanes at `at`.
///
/// # Safety
/// As [`ld`].
#[inline(always)]
unsafe fn st(s: &mut [f64], at: usize, v: V) {
    debug_assert!(at + 4 <= s.len());
    _mm256_storeu_pd(s.as_mut_ptr().add(at), v)
}

/// `x` in every lane.
///
/// # Safety
/// AVX2.
#[inline(always)]
unsafe fn bc(x: f64) -> V {
    _mm256_set1_pd(x)
}

/// The rows of the 4 x 4 block whose columns are `c`.
///
/// # Safety
/// AVX2.
#[inline(always)]
pub(super) unsafe fn transpose4(c: [V; 4]) -> [V; 4] {
    let t0 = _mm256_unpacklo_pd(c[0], c[1]);
    let t1 = _mm256_unpackhi_pd(c[0], c[1]);
    let t2 = _mm256_unpacklo_pd(c[2], c[3]);
    let t3 = _mm256_unpackhi_pd(c[2], c[3]);
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

/// The columns of the symmetric 4 x 4 block whose lower triangle is in the columns `d`, and
/// whose rows are `t` (`transpose4(d)`): lanes on and below the diagonal from `d`, above it
/// from `t`.
///
/// # Safety
/// AVX2.
#[inline(always)]
pub(super) unsafe fn mirror4(d: [V; 4], t: [V; 4]) -> [V; 4] {
    [
        d[0],
        _mm256_blend_pd::<0b1110>(t[1], d[1]),
        _mm256_blend_pd::<0b1100>(t[2], d[2]),
        _mm256_blend_pd::<0b1000>(t[3], d[3]),
    ]
}

/// The buffers of [`step_8x4`] that every call writes in full before it reads them, kept with
/// the step's scratch so that no call spends its time zeroing them (they were 60 % of the
/// step's `memset`s).
#[derive(Debug, Clone)]
pub(super) struct Scratch8x4 {
    /// `G'` by columns.
    gt: [f64; Z * X],
    /// `M' = G' P'` by columns.
    mt: [f64; Z * X],
}

impl Default for Scratch8x4 {
    fn default() -> Self {
        Self {
            gt: [0.0; Z * X],
            mt: [0.0; Z * X],
        }
    }
}

/// The backward step of [`super::riccati_step`] for `nx = 8`, `nu = 4`.
///
/// # Safety
/// AVX2 (and FMA for the fused build): call only from a build with [`MulAdd::AVX`]. The
/// shapes are those of `nx = 8`, `nu = 4` (checked by the caller).
#[inline(always)]
pub(super) unsafe fn step_8x4<M: MulAdd>(
    stage: RiccatiStage<'_>,
    p_next: &nalgebra::DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    scratch: &mut Scratch8x4,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    let Scratch8x4 { gt, mt } = scratch;
    // As arrays of their sizes, so that indexing by the loops' counters needs no bounds checks
    // (they were 8 % of the step's instructions).
    let a = fixed::<{ X * X }>(stage.A.as_slice());
    let b = fixed::<{ X * U }>(stage.B.as_slice());
    let p1 = fixed::<{ X * X }>(p_next.as_slice());
    let q = fixed::<{ X * X }>(stage.Q.as_slice());
    let sm = fixed::<{ U * X }>(stage.S.as_slice());
    let r = fixed::<{ U * U }>(stage.R.as_slice());
    let (sb, sq, sr) = (
        fixed::<X>(stage.b),
        fixed::<X>(stage.q),
        fixed::<U>(stage.r),
    );
    let p_next_vec = fixed::<X>(p_next_vec);
    let zero = _mm256_setzero_pd();
    // G' = [B'; A'] by columns: gt[Z p + z] = G(p, z), G = [B A].
    for rb in 0..2 {
        let o = 4 * rb;
        let t = transpose4([ld(b, o), ld(b, X + o), ld(b, 2 * X + o), ld(b, 3 * X + o)]);
        for m in 0..4 {
            st(gt, Z * (o + m), t[m]);
        }
        for cb in 0..2 {
            let c = X * 4 * cb + o;
            let t = transpose4([ld(a, c), ld(a, c + X), ld(a, c + 2 * X), ld(a, c + 3 * X)]);
            for m in 0..4 {
                st(gt, Z * (o + m) + U + 4 * cb, t[m]);
            }
        }
    }
    // M' = G' P' by columns (P' symmetric), each column finished as `1 * acc + 0`.
    for j in 0..X {
        let mut acc = [zero; 3];
        for p in 0..X {
            let s = bc(p1[p + X * j]);
            for v in 0..3 {
                acc[v] = M::vmadd(ld(gt, Z * p + 4 * v), s, acc[v]);
            }
        }
        for v in 0..3 {
            st(mt, Z * j + 4 * v, _mm256_add_pd(acc[v], zero));
        }
    }
    // pb = P' b + p'.
    let mut pbv = [ld(p_next_vec, 0), ld(p_next_vec, 4)];
    for j in 0..X {
        let s = bc(sb[j]);
        for v in 0..2 {
            pbv[v] = M::vmadd(s, ld(p1, X * j + 4 * v), pbv[v]);
        }
    }
    let mut pb = [0.0f64; X];
    st(&mut pb, 0, pbv[0]);
    st(&mut pb, 4, pbv[1]);
    // H = [R . | r; S' Q | q] by columns (h[Z j + i]). Every entry is stored once before
    // anything reads it: the input columns in full (R and S' here, `+= M'B` below), the state
    // columns' state rows from Q, and zeros in the state columns' input rows above the
    // diagonal, which nothing reads. (Zeroing the whole array first was a `memset` call a
    // step; kept in the scratch instead, the step cost more instructions than with it.)
    let s0 = transpose4([ld(sm, 0), ld(sm, 4), ld(sm, 8), ld(sm, 12)]);
    let s1 = transpose4([ld(sm, 16), ld(sm, 20), ld(sm, 24), ld(sm, 28)]);
    // `[Quu; Qxu] = [R; S'] + M'B` into the input columns, the same operations at every call
    // (a regularised retry rebuilds them instead of keeping a copy).
    let input_columns = |h: *mut f64| {
        for j in 0..U {
            let mut acc = [zero; 3];
            for p in 0..X {
                let s = bc(b[p + X * j]);
                for v in 0..3 {
                    acc[v] = M::vmadd(ld(mt, Z * p + 4 * v), s, acc[v]);
                }
            }
            let constant = [ld(r, U * j), s0[j], s1[j]];
            for v in 0..3 {
                _mm256_storeu_pd(h.add(Z * j + 4 * v), _mm256_add_pd(acc[v], constant[v]));
            }
        }
    };
    let mut h_columns = std::mem::MaybeUninit::<[f64; Z * Z]>::uninit();
    {
        let hp = h_columns.as_mut_ptr().cast::<f64>();
        input_columns(hp);
        for j in 0..X {
            _mm256_storeu_pd(hp.add(Z * (U + j)), zero);
            _mm256_storeu_pd(hp.add(Z * (U + j) + U), ld(q, X * j));
            _mm256_storeu_pd(hp.add(Z * (U + j) + U + 4), ld(q, X * j + 4));
        }
    }
    // SAFETY: the stores above wrote all Z * Z entries (input columns: three stores of four
    // in each of the U columns; state columns: three of four in each of the X columns).
    let h = h_columns.assume_init_mut();
    let mut g = [0.0f64; Z];
    st(&mut g, 0, ld(sr, 0));
    st(&mut g, U, ld(sq, 0));
    st(&mut g, U + 4, ld(sq, 4));
    // State columns, lower block triangle: Qxx += A'P'A (the upper right block is not read).
    for j in 0..4 {
        let mut acc = [zero; 2];
        for p in 0..X {
            let s = bc(a[p + X * j]);
            for v in 0..2 {
                acc[v] = M::vmadd(ld(mt, Z * p + U + 4 * v), s, acc[v]);
            }
        }
        for v in 0..2 {
            let at = Z * (U + j) + U + 4 * v;
            let sum = _mm256_add_pd(acc[v], ld(h, at));
            st(h, at, sum);
        }
    }
    for j in 4..X {
        let mut acc = zero;
        for p in 0..X {
            acc = M::vmadd(ld(mt, Z * p + U + 4), bc(a[p + X * j]), acc);
        }
        let at = Z * (U + j) + U + 4;
        let sum = _mm256_add_pd(acc, ld(h, at));
        st(h, at, sum);
    }
    // Gradient column: [qu; qx] += G' pb.
    {
        let mut acc = [zero; 3];
        for p in 0..X {
            let s = bc(pb[p]);
            for v in 0..3 {
                acc[v] = M::vmadd(ld(gt, Z * p + 4 * v), s, acc[v]);
            }
        }
        for v in 0..3 {
            let sum = _mm256_add_pd(acc[v], ld(&g, 4 * v));
            st(&mut g, 4 * v, sum);
        }
    }
    // Factor the input columns, regularising Quu when a pivot fails.
    let mut inv = [0.0f64; U];
    let scale = (0..U).map(|i| h[Z * i + i].abs()).fold(1e-12, f64::max);
    let regularizations = factor_with_retries(reg, scale, |shift| {
        if let Some(mu) = shift {
            input_columns(h.as_mut_ptr());
            for i in 0..U {
                h[Z * i + i] += mu;
            }
        }
        factor_inputs::<M>(h, &mut inv)
    })?;
    // y = L^{-1} qu and qx - L_xu y.
    let mut gx = [ld(&g, U), ld(&g, U + 4)];
    for k in 0..U {
        let yk = g[k] * inv[k];
        g[k] = yk;
        for i in k + 1..U {
            g[i] = M::madd(-yk, h[Z * k + i], g[i]);
        }
        let s = bc(-yk);
        for v in 0..2 {
            gx[v] = M::vmadd(s, ld(h, Z * k + U + 4 * v), gx[v]);
        }
    }
    // P = Qxx - L_xu L_xu' (lower block triangle).
    for j in 0..4 {
        let mut acc = [zero; 2];
        for p in 0..U {
            let s = bc(h[Z * p + U + j]);
            for v in 0..2 {
                acc[v] = M::vmadd(ld(h, Z * p + U + 4 * v), s, acc[v]);
            }
        }
        for v in 0..2 {
            let at = Z * (U + j) + U + 4 * v;
            let diff = _mm256_sub_pd(ld(h, at), acc[v]);
            st(h, at, diff);
        }
    }
    for j in 4..X {
        let mut acc = zero;
        for p in 0..U {
            acc = M::vmadd(ld(h, Z * p + U + 4), bc(h[Z * p + U + j]), acc);
        }
        let at = Z * (U + j) + U + 4;
        let diff = _mm256_sub_pd(ld(h, at), acc);
        st(h, at, diff);
    }
    // K' = -L_xu L^{-1}, from the rightmost column; K is its transpose.
    let mut kt = [[zero; 2]; U];
    for i in 0..U {
        kt[i] = [ld(h, Z * i + U), ld(h, Z * i + U + 4)];
    }
    for i in (0..U).rev() {
        for m in i + 1..U {
            let l = bc(h[Z * i + m]);
            for v in 0..2 {
                kt[i][v] = M::vmadd(l, kt[m][v], kt[i][v]);
            }
        }
        let d = bc(-inv[i]);
        for v in 0..2 {
            kt[i][v] = _mm256_mul_pd(kt[i][v], d);
        }
    }
    let kout = out.K.as_mut_slice();
    for v in 0..2 {
        let t = transpose4([kt[0][v], kt[1][v], kt[2][v], kt[3][v]]);
        for e in 0..4 {
            st(kout, U * (4 * v + e), t[e]);
        }
    }
    // k = -z with L'z = y.
    let mut kv = [0.0f64; U];
    for i in (0..U).rev() {
        let mut v = g[i];
        for m in i + 1..U {
            v = M::madd(h[Z * i + m], kv[m], v);
        }
        kv[i] = -v * inv[i];
    }
    out.k.copy_from_slice(&kv);
    write_input_factor(h, Z, U, out.factor);
    // P, mirrored from the lower triangle in 4 x 4 blocks, and p.
    let (d0, l10, d1) = (
        state_block(h, 0, 0),
        state_block(h, 0, 1),
        state_block(h, 4, 1),
    );
    let p00 = mirror4(d0, transpose4(d0));
    let p11 = mirror4(d1, transpose4(d1));
    let p01 = transpose4(l10);
    let pv = out.P.as_mut_slice();
    for c in 0..4 {
        st(pv, X * c, p00[c]);
        st(pv, X * c + 4, l10[c]);
        st(pv, X * (4 + c), p01[c]);
        st(pv, X * (4 + c) + 4, p11[c]);
    }
    st(out.p, 0, gx[0]);
    st(out.p, 4, gx[1]);
    Ok(regularizations)
}

/// `s` as an array of its length `N` (checked by the caller, once per step).
#[inline(always)]
fn fixed<const N: usize>(s: &[f64]) -> &[f64; N] {
    s.try_into().expect("the shapes of an 8 x 4 stage")
}

/// The 4 x 4 block of `H`'s state columns `j0..j0 + 4`, state rows `4 v..4 v + 4`, by columns.
///
/// # Safety
/// AVX2.
#[inline(always)]
unsafe fn state_block(h: &[f64; Z * Z], j0: usize, v: usize) -> [V; 4] {
    let at = |j: usize| Z * (U + j0 + j) + U + 4 * v;
    [ld(h, at(0)), ld(h, at(1)), ld(h, at(2)), ld(h, at(3))]
}

/// Four broadcast entries `x[o..o + 4]`.
///
/// # Safety
/// AVX2.
#[inline(always)]
unsafe fn bc4(x: &[f64], o: usize) -> [V; 4] {
    [bc(x[o]), bc(x[o + 1]), bc(x[o + 2]), bc(x[o + 3])]
}

/// Rows `o..o + 4` of the columns `4 blk..4 blk + 4` of the column-major `m` with `rows` rows.
///
/// # Safety
/// AVX2, and the block inside `m`.
#[inline(always)]
unsafe fn cols4(m: &[f64], rows: usize, o: usize, blk: usize) -> [V; 4] {
    let c = rows * 4 * blk + o;
    [
        ld(m, c),
        ld(m, c + rows),
        ld(m, c + 2 * rows),
        ld(m, c + 3 * rows),
    ]
}

/// Left-looking Cholesky factorisation of the four input columns of `h` (as the fixed-size
/// path's, on whole columns: the entries above the diagonal change too, and are not read).
///
/// # Safety
/// As [`step_8x4`].
#[inline(always)]
unsafe fn factor_inputs<M: MulAdd>(h: &mut [f64; Z * Z], inv: &mut [f64; U]) -> Result<(), usize> {
    // The factored columns stay in registers too: each pivot reads the earlier columns' entries
    // and its own diagonal from them, not from the stores just made (the same values).
    let mut l = [[_mm256_setzero_pd(); 3]; U];
    for j in 0..U {
        let mut c = [ld(h, Z * j), ld(h, Z * j + 4), ld(h, Z * j + 8)];
        for k in 0..j {
            // `-L(j, k)` in every lane: lane `j` of the factored column `k`'s first register.
            let s = _mm256_xor_pd(splat_lane(l[k][0], j), _mm256_set1_pd(-0.0));
            for v in 0..3 {
                c[v] = M::vmadd(s, l[k][v], c[v]);
            }
        }
        for v in 0..3 {
            st(h, Z * j + 4 * v, c[v]);
        }
        let d = _mm256_cvtsd_f64(splat_lane(c[0], j));
        if !(d > 0.0 && d.is_finite()) {
            return Err(j);
        }
        let (d, r) = pivot_root(d);
        let s = bc(r);
        for v in 0..3 {
            l[j][v] = _mm256_mul_pd(c[v], s);
            st(h, Z * j + 4 * v, l[j][v]);
        }
        h[Z * j + j] = d;
        inv[j] = r;
    }
    Ok(())
}

/// Lane `lane` (`< 4`) of `v` in every lane.
///
/// # Safety
/// AVX2.
#[inline(always)]
unsafe fn splat_lane(v: V, lane: usize) -> V {
    match lane {
        0 => _mm256_permute4x64_pd::<0x00>(v),
        1 => _mm256_permute4x64_pd::<0x55>(v),
        2 => _mm256_permute4x64_pd::<0xAA>(v),
        _ => _mm256_permute4x64_pd::<0xFF>(v),
    }
}

/// The forward node of [`super::riccati_rollout_step`] for `nx = 8`, `nu = 4` (the matrix-vector
/// products in [`super::gemv`]'s order).
///
/// # Safety
/// As [`step_8x4`]; the slices have the lengths of `nx = 8`, `nu = 4` (checked by the caller).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) unsafe fn rollout_8x4<M: MulAdd>(
    gain: &[f64],
    feedforward: &[f64],
    hessian: &[f64],
    gradient: &[f64],
    a: &[f64],
    b: &[f64],
    offset: &[f64],
    dx: &[f64],
    du: &mut [f64],
    lambda: &mut [f64],
    dx_next: &mut [f64],
) {
    // Blocks of four columns times four broadcast entries of the vector.
    let sx = [bc4(dx, 0), bc4(dx, 4)];
    // du = K dx + k.
    let mut u = ld(feedforward, 0);
    for blk in 0..2 {
        u = M::vmadd4(u, cols4(gain, U, 0, blk), sx[blk]);
    }
    st(du, 0, u);
    // lambda = P dx + p and dx' = A dx + B du + offset.
    let su = bc4(du, 0);
    for v in 0..2 {
        let o = 4 * v;
        let mut l = ld(gradient, o);
        let mut n = ld(offset, o);
        for blk in 0..2 {
            l = M::vmadd4(l, cols4(hessian, X, o, blk), sx[blk]);
            n = M::vmadd4(n, cols4(a, X, o, blk), sx[blk]);
        }
        n = M::vmadd4(n, cols4(b, X, o, 0), su);
        st(lambda, o, l);
        st(dx_next, o, n);
    }
}
