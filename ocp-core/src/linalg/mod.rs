//! Small dense kernels that never allocate.
//!
//! Stage blocks of optimal-control problems are small (a few to a few dozen rows), where
//! general BLAS paths cost more in set-up than in arithmetic and may allocate packing buffers
//! (nalgebra hands dynamic products above 5x5 to `matrixmultiply`, which does). These kernels
//! work on nalgebra's column-major storage in place, so a solver iteration can run without
//! touching the heap.

use nalgebra::allocator::Allocator;
use nalgebra::{DMatrix, DVector, DefaultAllocator, Dim, OMatrix};
use std::mem::MaybeUninit;

mod arith;
#[cfg(target_arch = "x86_64")]
mod gemv_avx;
mod ln;
mod riccati;
#[cfg(target_arch = "x86_64")]
mod riccati_avx;
#[cfg(target_arch = "x86_64")]
mod riccati_padded;
mod tiled;

pub use arith::{active_kernels, set_kernels, Kernels};
use arith::{dispatch, MulAdd};
pub use ln::{ln, ln_in_place};
pub use riccati::{
    riccati_rollout_step, riccati_step, NotPositiveDefinite, Regularization, RiccatiPolicy,
    RiccatiScratch, RiccatiStage,
};
use tiled::{tiled_product, Out, Panel, Strided, MR};

/// Whether an operand enters a product as is or transposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `A`
    N,
    /// `A^T`
    T,
}

#[inline(always)]
fn axpy<M: MulAdd>(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi = M::madd(alpha, *xi, *yi);
    }
}

/// Dot product with four independent accumulators (a single running sum cannot be
/// vectorised: floating-point addition is not reassociated by the compiler).
#[inline(always)]
fn dot<M: MulAdd>(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut acc = [0.0; 4];
    let mut xc = x.chunks_exact(4);
    let mut yc = y.chunks_exact(4);
    for (a, b) in (&mut xc).zip(&mut yc) {
        for l in 0..4 {
            acc[l] = M::madd(a[l], b[l], acc[l]);
        }
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (a, b) in xc.remainder().iter().zip(yc.remainder()) {
        s = M::madd(*a, *b, s);
    }
    s
}

/// `dst = src` for matrices (or vectors) of the same shape, as one slice copy (nalgebra's
/// `copy_from` goes element by element through its generic indexing).
#[inline]
pub fn copy<R: Dim, C: Dim>(dst: &mut OMatrix<f64, R, C>, src: &OMatrix<f64, R, C>)
where
    DefaultAllocator: Allocator<R, C>,
{
    dst.as_mut_slice().copy_from_slice(src.as_slice());
}

/// Sets every entry to zero through the slice (nalgebra's generic `fill` is far slower on
/// small blocks).
#[inline]
pub fn zero<R: Dim, C: Dim>(m: &mut OMatrix<f64, R, C>)
where
    DefaultAllocator: Allocator<R, C>,
{
    m.as_mut_slice().fill(0.0);
}

/// Whether every entry is finite, in one branch-free pass the compiler vectorises (`x * 0` is
/// NaN exactly when `x` is infinite or NaN, and a NaN survives the sum); solvers run this on
/// every block they are handed.
pub fn all_finite(v: &[f64]) -> bool {
    let mut acc = [0.0f64; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for l in 0..4 {
            acc[l] += c[l] * 0.0;
        }
    }
    let tail: f64 = chunks.remainder().iter().map(|x| x * 0.0).sum();
    !(acc[0] + acc[1] + acc[2] + acc[3] + tail).is_nan()
}

/// Whether `a` and `b` hold the same bits entry by entry (so `-0.0` differs from `0.0`, and a
/// NaN equals a NaN of the same payload): the test that a cached copy derived from `b` is still
/// that of `a`. A branch-free pass over blocks of four; unequal lengths differ.
pub fn same_bits(a: &[f64], b: &[f64]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let mut diff = [0u64; 4];
    let (mut ca, mut cb) = (a.chunks_exact(4), b.chunks_exact(4));
    for (x, y) in (&mut ca).zip(&mut cb) {
        for l in 0..4 {
            diff[l] |= x[l].to_bits() ^ y[l].to_bits();
        }
    }
    let tail = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .fold(0u64, |d, (x, y)| d | (x.to_bits() ^ y.to_bits()));
    (diff[0] | diff[1] | diff[2] | diff[3] | tail) == 0
}

/// `Y *= alpha` through the slice.
#[inline]
pub fn scale<R: Dim, C: Dim>(m: &mut OMatrix<f64, R, C>, alpha: f64)
where
    DefaultAllocator: Allocator<R, C>,
{
    m.as_mut_slice().iter_mut().for_each(|v| *v *= alpha);
}

/// `Y += alpha X` for matrices (or vectors) of the same shape.
pub fn axpy_matrix<R: Dim, C: Dim>(y: &mut OMatrix<f64, R, C>, alpha: f64, x: &OMatrix<f64, R, C>)
where
    DefaultAllocator: Allocator<R, C>,
{
    debug_assert_eq!(y.shape(), x.shape());
    axpy::<arith::Unfused>(alpha, x.as_slice(), y.as_mut_slice());
}

/// Longest stretch of the inner dimension a transposed left operand is packed for at once
/// (on the stack); longer products are accumulated chunk by chunk.
const PACK_K: usize = 64;
/// `C = beta C + alpha op(A) op(B)`.
///
/// `beta = 0` overwrites `C` (NaN in the old `C` does not survive). Products are tiled in
/// registers (4 x 4 tiles, or 8 x 4 with AVX2: see [`Kernels`]); a
/// transposed `A` is packed on the stack in stretches of 64 along the inner dimension, so
/// nothing is allocated.
///
/// # Panics
/// In debug builds, when the shapes do not match.
pub fn gemm(
    c: &mut DMatrix<f64>,
    alpha: f64,
    a: &DMatrix<f64>,
    op_a: Op,
    b: &DMatrix<f64>,
    op_b: Op,
    beta: f64,
) {
    gemm_dispatch(c, alpha, a, op_a, b, op_b, beta)
}

dispatch! {
    fn gemm_dispatch(
        c: &mut DMatrix<f64>,
        alpha: f64,
        a: &DMatrix<f64>,
        op_a: Op,
        b: &DMatrix<f64>,
        op_b: Op,
        beta: f64,
    ) => gemm_impl
}

#[inline(always)]
fn gemm_impl<M: MulAdd>(
    c: &mut DMatrix<f64>,
    alpha: f64,
    a: &DMatrix<f64>,
    op_a: Op,
    b: &DMatrix<f64>,
    op_b: Op,
    beta: f64,
) {
    let (m, n) = c.shape();
    let k = match op_a {
        Op::N => a.ncols(),
        Op::T => a.nrows(),
    };
    debug_assert_eq!(
        match op_a {
            Op::N => a.nrows(),
            Op::T => a.ncols(),
        },
        m
    );
    debug_assert_eq!(
        match op_b {
            Op::N => (b.nrows(), b.ncols()),
            Op::T => (b.ncols(), b.nrows()),
        },
        (k, n)
    );
    if beta == 0.0 {
        c.as_mut_slice().fill(0.0);
    } else if beta != 1.0 {
        c.as_mut_slice().iter_mut().for_each(|v| *v *= beta);
    }
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    let av = a.as_slice();
    let bv = b.as_slice();
    let cv = c.as_mut_slice();
    // B(p, j): N is b[p + j k], T (b is n x k) is b[j + p n].
    let (sp, sj) = match op_b {
        Op::N => (1, k),
        Op::T => (n, 1),
    };
    let b = Strided { b: bv, sp, sj };
    let c = Out { c: cv, ld: m };
    match op_a {
        Op::N => tiled_product::<M>(m, n, k, alpha, Panel { a: av, ld: m }, b, c),
        Op::T => {
            // Not zeroed: every entry the kernel reads is written first (zeroing the 4 KB
            // cost more than small products themselves).
            let mut pack = [const { MaybeUninit::<f64>::uninit() }; MR * PACK_K];
            transposed_product::<M>(m, n, k, alpha, av, b, c, &mut pack);
        }
    }
}

/// `C(m x n) += alpha A^T B` for `a` stored `k x m` (`A^T(i, p) = a[p + i k]`): `MR` rows of
/// `A^T` at a time are packed p-major on the stack, so the kernel reads them as an
/// untransposed panel.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn transposed_product<M: MulAdd>(
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    av: &[f64],
    b: Strided,
    mut c: Out,
    pack: &mut [MaybeUninit<f64>; MR * PACK_K],
) {
    let mut p0 = 0;
    while p0 < k {
        let kc = (k - p0).min(PACK_K);
        let mut i0 = 0;
        while i0 < m {
            let mr = (m - i0).min(MR);
            for ii in 0..mr {
                let src = &av[p0 + (i0 + ii) * k..p0 + (i0 + ii) * k + kc];
                for (p, &v) in src.iter().enumerate() {
                    pack[p * mr + ii] = MaybeUninit::new(v);
                }
            }
            // SAFETY: the loops above wrote entries `p * mr + ii` for every `p < kc`,
            // `ii < mr`, that is all of `pack[..kc * mr]`.
            let packed =
                unsafe { std::slice::from_raw_parts(pack.as_ptr().cast::<f64>(), kc * mr) };
            let panel = Panel { a: packed, ld: mr };
            tiled_product::<M>(mr, n, kc, alpha, panel, b.inner_from(p0), c.at(i0, 0));
            i0 += mr;
        }
        p0 += kc;
    }
}

/// `y = beta y + alpha op(A) x`.
pub fn gemv(y: &mut [f64], alpha: f64, a: &DMatrix<f64>, op_a: Op, x: &[f64], beta: f64) {
    gemv_dispatch(y, alpha, a, op_a, x, beta)
}

dispatch! {
    fn gemv_dispatch(y: &mut [f64], alpha: f64, a: &DMatrix<f64>, op_a: Op, x: &[f64], beta: f64)
        => gemv_impl
}

#[inline(always)]
fn gemv_impl<M: MulAdd>(
    y: &mut [f64],
    alpha: f64,
    a: &DMatrix<f64>,
    op_a: Op,
    x: &[f64],
    beta: f64,
) {
    let (r, c) = a.shape();
    let av = a.as_slice();
    if beta == 0.0 {
        y.fill(0.0);
    } else if beta != 1.0 {
        y.iter_mut().for_each(|v| *v *= beta);
    }
    if r == 0 || c == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if M::AVX {
        // Each row count up to 16 has its own copy (constant trip counts along the rows; the
        // same operations): the stage-sized products of the solvers are this small.
        // SAFETY (every arm): the AVX builds run only where detection found AVX2 (and FMA for
        // the fused one); the lengths are checked below.
        macro_rules! by_rows {
            ($kernel:ident, $($n:literal)*) => {
                match r {
                    $($n => unsafe { gemv_avx::$kernel::<M>(y, alpha, av, $n, c, x) },)*
                    _ => unsafe { gemv_avx::$kernel::<M>(y, alpha, av, r, c, x) },
                }
            };
        }
        match op_a {
            Op::N => {
                assert!(y.len() >= r && x.len() >= c, "gemv: lengths");
                by_rows!(gemv_n, 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
            }
            Op::T => {
                assert!(y.len() >= c && x.len() >= r, "gemv: lengths");
                by_rows!(gemv_t, 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
            }
        }
        return;
    }
    match op_a {
        Op::N => {
            debug_assert_eq!((y.len(), x.len()), (r, c));
            let y = &mut y[..r];
            let mut cols = av.chunks_exact(4 * r);
            let mut xs = x.chunks_exact(4);
            for (blk, xb) in (&mut cols).zip(&mut xs) {
                let (a0, rest) = blk.split_at(r);
                let (a1, rest) = rest.split_at(r);
                let (a2, a3) = rest.split_at(r);
                let (s0, s1, s2, s3) = (alpha * xb[0], alpha * xb[1], alpha * xb[2], alpha * xb[3]);
                for i in 0..r {
                    y[i] = M::madd4(y[i], [a0[i], a1[i], a2[i], a3[i]], [s0, s1, s2, s3]);
                }
            }
            for (col, &xp) in cols.remainder().chunks_exact(r).zip(xs.remainder()) {
                axpy::<M>(alpha * xp, col, y);
            }
        }
        Op::T => {
            debug_assert_eq!((y.len(), x.len()), (c, r));
            let x = &x[..r];
            for (yi, col) in y.iter_mut().zip(av.chunks_exact(r)) {
                *yi = M::madd(alpha, dot::<M>(col, x), *yi);
            }
        }
    }
}

/// `dst = src^T` (`dst` already shaped as the transpose), in 4 x 4 tiles.
pub fn transpose_into(dst: &mut DMatrix<f64>, src: &DMatrix<f64>) {
    let (r, c) = src.shape();
    assert_eq!(dst.shape(), (c, r), "transpose_into: shapes");
    transpose_block(src.as_slice(), r, r, c, dst.as_mut_slice(), c);
}

/// `dst(j, i) = src(i, j)` for the `r x c` matrix `src` (column-major, leading dimension
/// `lds`) into `dst` (leading dimension `ldd`), in 4 x 4 tiles: four contiguous column pieces
/// read, four contiguous row pieces written, instead of a bounds-checked strided access per
/// entry.
#[inline(always)]
pub(super) fn transpose_block(
    src: &[f64],
    lds: usize,
    r: usize,
    c: usize,
    dst: &mut [f64],
    ldd: usize,
) {
    let (r4, c4) = (r - r % 4, c - c % 4);
    let mut j = 0;
    while j < c4 {
        let mut i = 0;
        while i < r4 {
            let mut t = [[0.0f64; 4]; 4];
            for (jj, tj) in t.iter_mut().enumerate() {
                let col = &src[(j + jj) * lds + i..(j + jj) * lds + i + 4];
                tj.copy_from_slice(col);
            }
            for ii in 0..4 {
                let row = &mut dst[(i + ii) * ldd + j..(i + ii) * ldd + j + 4];
                for (jj, v) in row.iter_mut().enumerate() {
                    *v = t[jj][ii];
                }
            }
            i += 4;
        }
        for i in r4..r {
            for jj in 0..4 {
                dst[i * ldd + j + jj] = src[(j + jj) * lds + i];
            }
        }
        j += 4;
    }
    for j in c4..c {
        for i in 0..r {
            dst[i * ldd + j] = src[j * lds + i];
        }
    }
}

/// Replaces a square matrix by `(A + A^T) / 2`.
pub fn symmetrize(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    debug_assert_eq!(n, a.ncols());
    let v = a.as_mut_slice();
    for j in 0..n {
        for i in (j + 1)..n {
            let s = 0.5 * (v[j * n + i] + v[i * n + j]);
            v[j * n + i] = s;
            v[i * n + j] = s;
        }
    }
}

/// In-place Cholesky factorisation `A = L L^T` of a symmetric positive-definite matrix.
///
/// Reads the lower triangle; on success the lower triangle holds `L` (the strict upper
/// triangle is left as it was). Returns `Err(i)` with the failing pivot when the matrix is not
/// numerically positive definite (or holds NaN).
pub fn cholesky_in_place(a: &mut DMatrix<f64>) -> Result<(), usize> {
    cholesky_dispatch(a)
}

dispatch! {
    fn cholesky_dispatch(a: &mut DMatrix<f64>) -> Result<(), usize> => cholesky_impl
}

#[inline(always)]
fn cholesky_impl<M: MulAdd>(a: &mut DMatrix<f64>) -> Result<(), usize> {
    let n = a.nrows();
    debug_assert_eq!(n, a.ncols());
    let v = a.as_mut_slice();
    for j in 0..n {
        // d = a_jj - sum_k l_jk^2
        let mut d = v[j * n + j];
        for k in 0..j {
            let l = v[k * n + j];
            d = M::madd(-l, l, d);
        }
        if d.is_nan() || d <= 0.0 || d.is_infinite() {
            return Err(j);
        }
        let d = d.sqrt();
        v[j * n + j] = d;
        let inv = 1.0 / d;
        for i in (j + 1)..n {
            let mut s = v[j * n + i];
            for k in 0..j {
                s = M::madd(-v[k * n + i], v[k * n + j], s);
            }
            v[j * n + i] = s * inv;
        }
    }
    Ok(())
}

/// Solves `L L^T x = b` in place for one right-hand side, `L` from [`cholesky_in_place`].
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut [f64]) {
    cholesky_solve_dispatch(l, b)
}

dispatch! {
    fn cholesky_solve_dispatch(l: &DMatrix<f64>, b: &mut [f64]) => cholesky_solve_impl
}

#[inline(always)]
fn cholesky_solve_impl<M: MulAdd>(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    // The reciprocal pivots on the stack, in an array no larger than the factor needs (zeroing
    // 64 entries for a 4 x 4 factor cost more than its substitutions).
    if n <= 8 {
        // Each order up to 8 its own copy (constant trip counts; the same operations): the
        // solvers' input Hessians are this small.
        match n {
            1 => solve_order::<1, M>(l, b),
            2 => solve_order::<2, M>(l, b),
            3 => solve_order::<3, M>(l, b),
            4 => solve_order::<4, M>(l, b),
            5 => solve_order::<5, M>(l, b),
            6 => solve_order::<6, M>(l, b),
            7 => solve_order::<7, M>(l, b),
            8 => solve_order::<8, M>(l, b),
            _ => {}
        }
    } else if n <= 16 {
        solve_small::<16, M>(l, b);
    } else if n <= MAX_SMALL {
        solve_small::<MAX_SMALL, M>(l, b);
    } else {
        let v = l.as_slice();
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s = M::madd(-v[k * n + i], b[k], s);
            }
            b[i] = s / v[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in (i + 1)..n {
                s = M::madd(-v[i * n + k], b[k], s);
            }
            b[i] = s / v[i * n + i];
        }
    }
}

/// Largest factor whose reciprocal diagonal is kept on the stack by the solves.
const MAX_SMALL: usize = 64;

/// [`solve_with_inverse_diagonal`] for a factor of order exactly `N` (`b.len() >= N`).
#[inline(always)]
fn solve_order<const N: usize, M: MulAdd>(l: &DMatrix<f64>, b: &mut [f64]) {
    debug_assert_eq!(l.nrows(), N);
    let v = &l.as_slice()[..N * N];
    let mut inv = [0.0; N];
    for (i, d) in inv.iter_mut().enumerate() {
        *d = 1.0 / v[i * N + i];
    }
    substitute::<M>(v, N, &inv, b);
}

/// [`solve_with_inverse_diagonal`] with the reciprocal pivots in an array of `N >= n` entries.
#[inline(always)]
fn solve_small<const N: usize, M: MulAdd>(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    let mut inv = [0.0; N];
    inverse_diagonal(l, &mut inv[..n]);
    solve_with_inverse_diagonal::<M>(l, &inv[..n], b);
}

fn inverse_diagonal(l: &DMatrix<f64>, inv: &mut [f64]) {
    let n = l.nrows();
    let v = l.as_slice();
    for (i, d) in inv.iter_mut().enumerate() {
        *d = 1.0 / v[i * n + i];
    }
}

/// Forward and backward substitution with multiplications by the reciprocal pivots
/// (a division costs several multiplications' time).
#[inline(always)]
fn solve_with_inverse_diagonal<M: MulAdd>(l: &DMatrix<f64>, inv: &[f64], b: &mut [f64]) {
    substitute::<M>(l.as_slice(), l.nrows(), inv, b);
}

/// [`solve_with_inverse_diagonal`] on the column-major `n x n` factor `v` (inlined, so a
/// constant `n` gives constant trip counts).
#[inline(always)]
fn substitute<M: MulAdd>(v: &[f64], n: usize, inv: &[f64], b: &mut [f64]) {
    let b = &mut b[..n];
    // forward: L y = b, column-oriented (contiguous columns of L)
    for j in 0..n {
        let yj = b[j] * inv[j];
        b[j] = yj;
        let col = &v[j * n + j + 1..(j + 1) * n];
        for (bi, lij) in b[j + 1..].iter_mut().zip(col) {
            *bi = M::madd(-lij, yj, *bi);
        }
    }
    // backward: L^T x = y, row i of L^T is column i of L
    for i in (0..n).rev() {
        let col = &v[i * n + i + 1..(i + 1) * n];
        let s = b[i] - dot::<M>(col, &b[i + 1..]);
        b[i] = s * inv[i];
    }
}

/// Solves `L L^T X = B` in place, column by column.
pub fn cholesky_solve_matrix_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    cholesky_solve_matrix_dispatch(l, b)
}

dispatch! {
    fn cholesky_solve_matrix_dispatch(l: &DMatrix<f64>, b: &mut DMatrix<f64>)
        => cholesky_solve_matrix_impl
}

#[inline(always)]
fn cholesky_solve_matrix_impl<M: MulAdd>(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    if n == 0 {
        return;
    }
    if n <= MAX_SMALL {
        let mut inv = [0.0; MAX_SMALL];
        inverse_diagonal(l, &mut inv[..n]);
        for col in b.as_mut_slice().chunks_exact_mut(n) {
            solve_with_inverse_diagonal::<M>(l, &inv[..n], col);
        }
    } else {
        for col in b.as_mut_slice().chunks_exact_mut(n) {
            cholesky_solve_impl::<M>(l, col);
        }
    }
}

/// The Riccati recursion's Schur-complement step, with the off-diagonal block and the gain
/// stored transposed: from the Cholesky factor `L` of `Quu` and `Qux'` (`nx x nu`),
/// `P <- sym(P) - W W'` with `W = Qux' L^{-T}` and `K' = -W L^{-1} = -(Quu^{-1} Qux)'` (into
/// `kt`, `nx x nu`). Half the work of `K = -Quu^{-1} Qux`, `P += Qux'K` by solves and a
/// general product.
///
/// The triangular solves are updates of contiguous columns of length `nx`, which suits small
/// `nu`; `W W'` is one register-tiled product.
pub fn schur_update_t(
    l: &DMatrix<f64>,
    quxt: &DMatrix<f64>,
    kt: &mut DMatrix<f64>,
    p: &mut DMatrix<f64>,
) {
    schur_dispatch(l, quxt, kt, p)
}

dispatch! {
    fn schur_dispatch(
        l: &DMatrix<f64>,
        quxt: &DMatrix<f64>,
        kt: &mut DMatrix<f64>,
        p: &mut DMatrix<f64>,
    ) => schur_impl
}

#[inline(always)]
fn schur_impl<M: MulAdd>(
    l: &DMatrix<f64>,
    quxt: &DMatrix<f64>,
    kt: &mut DMatrix<f64>,
    p: &mut DMatrix<f64>,
) {
    let nu = l.nrows();
    let nx = quxt.nrows();
    debug_assert_eq!(quxt.ncols(), nu);
    debug_assert_eq!(kt.shape(), (nx, nu));
    debug_assert_eq!(p.shape(), (nx, nx));
    if nu == 0 {
        symmetrize(p);
        return;
    }
    let lv = l.as_slice();
    let mut inv_small = [0.0; MAX_SMALL];
    if nu <= MAX_SMALL {
        inverse_diagonal(l, &mut inv_small[..nu]);
    }
    let inv = |j: usize| {
        if nu <= MAX_SMALL {
            inv_small[j]
        } else {
            1.0 / lv[j * nu + j]
        }
    };
    kt.as_mut_slice().copy_from_slice(quxt.as_slice());
    let w = kt.as_mut_slice();
    // W L^T = Qux', column by column from the left.
    for j in 0..nu {
        let (done, rest) = w.split_at_mut(j * nx);
        let wj = &mut rest[..nx];
        for (k, wk) in done.chunks_exact(nx).enumerate() {
            axpy::<M>(-lv[k * nu + j], wk, wj);
        }
        let d = inv(j);
        wj.iter_mut().for_each(|v| *v *= d);
    }
    // P <- sym(P) - W W' as one register-tiled product: sym(P) is exactly symmetric and
    // entries (i, j) and (j, i) of W W' are the same products summed in the same order, so
    // the result is exactly symmetric too.
    symmetrize(p);
    let w: &[f64] = w;
    let (wl, wr) = (
        Panel { a: w, ld: nx },
        Strided {
            b: w,
            sp: nx,
            sj: 1,
        },
    );
    let out = Out {
        c: p.as_mut_slice(),
        ld: nx,
    };
    tiled_product::<M>(nx, nx, nu, -1.0, wl, wr, out);
    let w = kt.as_mut_slice();
    // K' L = -W, column by column from the right (in place over W; the columns on the right
    // are already negated, so the signs flip: k_i = -(w_i + sum_k l_ki k_k) / l_ii).
    for i in (0..nu).rev() {
        let (head, tail) = w.split_at_mut((i + 1) * nx);
        let xi = &mut head[i * nx..];
        for (k, xk) in tail.chunks_exact(nx).enumerate() {
            axpy::<M>(lv[i * nu + i + 1 + k], xk, xi);
        }
        let d = -inv(i);
        xi.iter_mut().for_each(|v| *v *= d);
    }
}

/// The plane rotation of columns `p < q` of the column-major `n x n` matrix `m`:
/// `(m_kp, m_kq) <- (c m_kp - s m_kq, s m_kp + c m_kq)` for every row `k`.
#[inline(always)]
fn rotate_columns(m: &mut [f64], n: usize, p: usize, q: usize, c: f64, s: f64) {
    let (head, tail) = m.split_at_mut(q * n);
    let (cp, cq) = (&mut head[p * n..(p + 1) * n], &mut tail[..n]);
    for (x, y) in cp.iter_mut().zip(cq.iter_mut()) {
        let (xp, xq) = (*x, *y);
        *x = c * xp - s * xq;
        *y = s * xp + c * xq;
    }
}

/// Largest block [`project_to_min_eigenvalue`] decomposes by tridiagonal QR (its work vectors
/// are on the stack); larger blocks take cyclic Jacobi rotations.
pub const TRIDIAGONAL_QR_MAX: usize = 32;

/// Symmetric eigen-decomposition of the column-major `n x n` matrix `a` (`n <= 32`) with the
/// eigenvector accumulator `v` holding the identity: on return `a`'s diagonal holds the
/// eigenvalues (the rest of `a` is left as the reduction made it) and `v`'s columns the
/// eigenvectors, `a_in = V diag(a) V'`. Householder reduction to tridiagonal form
/// (`A = Q T Q'`, `Q` accumulated into `v`), then implicit QR steps with Wilkinson shifts on
/// `T`, each a chase of plane rotations also applied to `v`'s columns, deflating off-diagonal
/// entries below `eps (|d_i| + |d_i+1|)`.
fn tridiagonal_eigen(a: &mut [f64], v: &mut [f64], n: usize) {
    debug_assert!(n <= TRIDIAGONAL_QR_MAX && a.len() == n * n && v.len() == n * n);
    let mut hv = [0.0f64; TRIDIAGONAL_QR_MAX];
    let mut w = [0.0f64; TRIDIAGONAL_QR_MAX];
    // Householder reduction: step k annihilates column k below row k + 1.
    for k in 0..n.saturating_sub(2) {
        let (lo, m) = (k + 1, n - k - 1);
        let col = &a[k * n + lo..(k + 1) * n];
        let norm = col.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            continue;
        }
        let x0 = col[0];
        let alpha = if x0 >= 0.0 { -norm } else { norm };
        // v = x - alpha e1, beta = 2 / v'v; the reflector (I - beta v v') x = alpha e1.
        hv[..m].copy_from_slice(col);
        hv[0] = x0 - alpha;
        let vtv: f64 = hv[..m].iter().map(|x| x * x).sum();
        if vtv == 0.0 {
            continue;
        }
        let beta = 2.0 / vtv;
        // p = beta A22 v, w = p - (beta p'v / 2) v; A22 -= v w' + w v'. (A22 is symmetric:
        // row i of the product is read down column i, contiguously.)
        for i in 0..m {
            let coli = &a[(lo + i) * n + lo..(lo + i + 1) * n];
            let s: f64 = coli.iter().zip(&hv[..m]).map(|(x, y)| x * y).sum();
            w[i] = beta * s;
        }
        let pv: f64 = (0..m).map(|i| w[i] * hv[i]).sum();
        let half = 0.5 * beta * pv;
        for i in 0..m {
            w[i] -= half * hv[i];
        }
        for j in 0..m {
            let colj = &mut a[(lo + j) * n + lo..(lo + j + 1) * n];
            let (vj, wj) = (hv[j], w[j]);
            for i in 0..m {
                colj[i] -= hv[i] * wj + w[i] * vj;
            }
        }
        a[k * n + lo] = alpha;
        a[lo * n + k] = alpha;
        for i in 1..m {
            a[k * n + lo + i] = 0.0;
            a[(lo + i) * n + k] = 0.0;
        }
        // Q <- Q (I - beta v v') on columns lo..n: q = beta Q v column by column, then
        // Q -= q v'.
        let mut q = [0.0f64; TRIDIAGONAL_QR_MAX];
        for j in 0..m {
            let colj = &v[(lo + j) * n..(lo + j + 1) * n];
            let hj = hv[j];
            for (qr, x) in q[..n].iter_mut().zip(colj) {
                *qr += x * hj;
            }
        }
        for qr in &mut q[..n] {
            *qr *= beta;
        }
        for j in 0..m {
            let colj = &mut v[(lo + j) * n..(lo + j + 1) * n];
            let hj = hv[j];
            for (x, qr) in colj.iter_mut().zip(&q[..n]) {
                *x -= qr * hj;
            }
        }
    }
    // Implicit symmetric QR on the tridiagonal (d, e).
    let mut d = [0.0f64; TRIDIAGONAL_QR_MAX];
    let mut e = [0.0f64; TRIDIAGONAL_QR_MAX];
    for i in 0..n {
        d[i] = a[i * n + i];
        if i + 1 < n {
            e[i] = a[i * n + i + 1];
        }
    }
    let small = |e: f64, a: f64, b: f64| e.abs() <= f64::EPSILON * (a.abs() + b.abs());
    let mut end = n.saturating_sub(1);
    let mut steps = 0;
    while end > 0 && steps < 30 * n {
        if small(e[end - 1], d[end - 1], d[end]) {
            e[end - 1] = 0.0;
            end -= 1;
            continue;
        }
        let mut start = end - 1;
        while start > 0 && !small(e[start - 1], d[start - 1], d[start]) {
            start -= 1;
        }
        steps += 1;
        // Wilkinson shift: the eigenvalue of the trailing 2 x 2 block nearer d[end].
        let delta = 0.5 * (d[end - 1] - d[end]);
        let b2 = e[end - 1] * e[end - 1];
        let sign = if delta >= 0.0 { 1.0 } else { -1.0 };
        // (`sqrt(x^2 + y^2)` rather than `hypot`: a Hessian block's entries are nowhere near
        // 1e150, and `hypot`'s guard costs several times the square root.)
        let mu = d[end] - b2 / (delta + sign * (delta * delta + b2).sqrt());
        let (mut x, mut z) = (d[start] - mu, e[start]);
        for k in start..end {
            let r = (x * x + z * z).sqrt();
            let (c, s) = if r == 0.0 {
                (1.0, 0.0)
            } else {
                (x / r, -z / r)
            };
            if k > start {
                e[k - 1] = r;
            }
            let (dk, ek, dk1) = (d[k], e[k], d[k + 1]);
            let (cc, ss, cs) = (c * c, s * s, c * s);
            d[k] = cc * dk - 2.0 * cs * ek + ss * dk1;
            d[k + 1] = ss * dk + 2.0 * cs * ek + cc * dk1;
            e[k] = cs * (dk - dk1) + (cc - ss) * ek;
            if k + 1 < end {
                let f = e[k + 1];
                z = -s * f;
                e[k + 1] = c * f;
                x = e[k];
            }
            rotate_columns(v, n, k, k + 1, c, s);
        }
    }
    for i in 0..n {
        a[i * n + i] = d[i];
    }
}

/// Work space of [`project_to_min_eigenvalue`] for blocks of one size (allocated once).
#[derive(Debug, Clone)]
pub struct EigenWork {
    /// The eigenvectors by columns, after a decomposition.
    pub vectors: DMatrix<f64>,
    /// The eigenvalues before clipping, after a decomposition.
    pub values: DVector<f64>,
    /// The copy that is factorised or reduced.
    reduced: DMatrix<f64>,
}

impl EigenWork {
    /// Work space for `n x n` blocks.
    pub fn new(n: usize) -> Self {
        Self {
            vectors: DMatrix::zeros(n, n),
            values: DVector::zeros(n),
            reduced: DMatrix::zeros(n, n),
        }
    }
}

/// Raises every eigenvalue of a symmetric matrix to at least `min_eigenvalue`, in place: the
/// projection of an indefinite Hessian block onto the positive-definite cone. Returns how many
/// eigenvalues were raised.
///
/// A block that is already positive definite beyond the bound (`a - min_eigenvalue I` has a
/// Cholesky factor, about a twentieth of the cost of a decomposition) is left as it is, only
/// symmetrised. Any other block is decomposed by [`symmetric_eigen_in_place`] (on a copy) and
/// corrected by the rank-`r` update `a += sum (min_eigenvalue - l_k) v_k v_k'` over its `r`
/// eigenpairs below the bound, so the part of `a` that needs no correction keeps its entries
/// instead of being rebuilt from the decomposition's rounding. A block with a non-finite entry
/// is left alone (returns 0).
pub fn project_to_min_eigenvalue(
    a: &mut DMatrix<f64>,
    work: &mut EigenWork,
    min_eigenvalue: f64,
) -> usize {
    let n = a.nrows();
    debug_assert_eq!(work.reduced.shape(), (n, n));
    symmetrize(a);
    work.reduced.copy_from(a);
    for i in 0..n {
        work.reduced[(i, i)] -= min_eigenvalue;
    }
    if cholesky_in_place(&mut work.reduced).is_ok() {
        return 0;
    }
    work.reduced.copy_from(a);
    if !symmetric_eigen_in_place(&mut work.reduced, &mut work.vectors, &mut work.values) {
        return 0;
    }
    let (av, vv) = (a.as_mut_slice(), work.vectors.as_slice());
    let mut raised = 0;
    for k in 0..n {
        let lift = min_eigenvalue - work.values[k];
        if lift <= 0.0 {
            continue;
        }
        raised += 1;
        let vk = &vv[k * n..(k + 1) * n];
        for j in 0..n {
            let s = lift * vk[j];
            for (aij, vi) in av[j * n + j..(j + 1) * n].iter_mut().zip(&vk[j..]) {
                *aij += vi * s;
            }
        }
    }
    // The lower triangle was updated: mirror it.
    for j in 0..n {
        for i in (j + 1)..n {
            av[i * n + j] = av[j * n + i];
        }
    }
    raised
}

/// Eigen-decomposition of the symmetric matrix `a` (its lower triangle is read): the
/// eigenvectors into the columns of `vectors` (same shape as `a`) and the eigenvalues into
/// `values`, `a_in = V diag(values) V'`; `a` is overwritten by the reduction. Blocks of up to
/// [`TRIDIAGONAL_QR_MAX`] rows are decomposed by Householder tridiagonalisation and implicit
/// symmetric QR steps with Wilkinson shifts (a few rotations per eigenvalue), larger ones by
/// cyclic Jacobi rotations. Returns `false` (with `vectors` the identity and `values` zero)
/// when `a` has a non-finite entry.
pub fn symmetric_eigen_in_place(
    a: &mut DMatrix<f64>,
    vectors: &mut DMatrix<f64>,
    values: &mut DVector<f64>,
) -> bool {
    let n = a.nrows();
    debug_assert_eq!(vectors.shape(), (n, n));
    debug_assert_eq!(values.len(), n);
    symmetrize(a);
    vectors.fill(0.0);
    for i in 0..n {
        vectors[(i, i)] = 1.0;
    }
    values.fill(0.0);
    if !all_finite(a.as_slice()) {
        return false;
    }
    let scale: f64 = a.iter().map(|v| v.abs()).fold(0.0, f64::max);
    if scale > 0.0 && n <= TRIDIAGONAL_QR_MAX {
        tridiagonal_eigen(a.as_mut_slice(), vectors.as_mut_slice(), n);
    } else if scale > 0.0 {
        let (av, vv) = (a.as_mut_slice(), vectors.as_mut_slice());
        for _sweep in 0..60 {
            let mut off = 0.0;
            for j in 0..n {
                for &x in &av[j * n + j + 1..(j + 1) * n] {
                    off += x * x;
                }
            }
            if off.sqrt() <= 1e-15 * scale {
                break;
            }
            for p in 0..n {
                for q in (p + 1)..n {
                    let apq = av[p + q * n];
                    if apq.abs() <= 1e-300 {
                        continue;
                    }
                    let theta = (av[q + q * n] - av[p + p * n]) / (2.0 * apq);
                    let t = if theta == 0.0 {
                        1.0
                    } else {
                        theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                    };
                    let c = 1.0 / (t * t + 1.0).sqrt();
                    let s = t * c;
                    // Columns p and q (contiguous), then rows p and q, then the eigenvectors'
                    // columns: every entry is touched once per pass, so the passes' element
                    // order does not matter.
                    rotate_columns(av, n, p, q, c, s);
                    for k in 0..n {
                        let (ip, iq) = (p + k * n, q + k * n);
                        let (apk, aqk) = (av[ip], av[iq]);
                        av[ip] = c * apk - s * aqk;
                        av[iq] = s * apk + c * aqk;
                    }
                    rotate_columns(vv, n, p, q, c, s);
                }
            }
        }
    }
    for k in 0..n {
        values[k] = a[(k, k)];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn random(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
    }

    // Products against nalgebra, every operand form and tile shape, in every kernel build:
    // `ocp-core/tests/kernels.rs`.

    #[test]
    fn all_finite_finds_every_non_finite_entry_wherever_it_is() {
        assert!(all_finite(&[]));
        for len in 1..12 {
            let mut v: Vec<f64> = (0..len)
                .map(|i| if i % 2 == 0 { 1e308 } else { -0.0 })
                .collect();
            assert!(all_finite(&v), "{v:?}");
            for at in 0..len {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let keep = v[at];
                    v[at] = bad;
                    assert!(!all_finite(&v), "{bad} at {at} of {len}");
                    v[at] = keep;
                }
            }
        }
    }

    #[test]
    fn same_bits_finds_every_changed_entry_wherever_it_is() {
        assert!(same_bits(&[], &[]));
        assert!(!same_bits(&[1.0], &[]));
        for len in 1..11 {
            let v: Vec<f64> = (0..len).map(|i| 0.25 * i as f64 - 1.0).collect();
            assert!(same_bits(&v, &v.clone()), "{len}");
            for at in 0..len {
                // One ulp, a sign of zero, and a NaN against itself.
                let mut w = v.clone();
                w[at] = f64::from_bits(w[at].to_bits() ^ 1);
                assert!(!same_bits(&v, &w), "ulp at {at} of {len}");
                let (mut z, mut nz) = (v.clone(), v.clone());
                z[at] = 0.0;
                nz[at] = -0.0;
                assert!(!same_bits(&z, &nz), "signed zero at {at} of {len}");
                let mut n = v.clone();
                n[at] = f64::NAN;
                assert!(same_bits(&n, &n.clone()), "NaN at {at} of {len}");
            }
        }
    }

    #[test]
    fn transpose_into_matches_nalgebra() {
        let mut rng = StdRng::seed_from_u64(5);
        for &(r, c) in &[
            (1, 1),
            (4, 8),
            (8, 4),
            (3, 5),
            (0, 2),
            (5, 9),
            (9, 6),
            (12, 13),
        ] {
            let a = random(&mut rng, r, c);
            let mut t = DMatrix::from_element(c, r, f64::NAN);
            transpose_into(&mut t, &a);
            assert_eq!(t, a.transpose());
        }
    }

    #[test]
    fn gemv_matches_nalgebra() {
        let mut rng = StdRng::seed_from_u64(1);
        let a = random(&mut rng, 5, 3);
        let x3 = DVector::from_fn(3, |_, _| rng.random_range(-1.0..1.0));
        let x5 = DVector::from_fn(5, |_, _| rng.random_range(-1.0..1.0));
        let mut y = DVector::from_element(5, 1.0);
        gemv(y.as_mut_slice(), 3.0, &a, Op::N, x3.as_slice(), 2.0);
        assert!(
            (y - (DVector::from_element(5, 2.0) + &a * &x3 * 3.0))
                .abs()
                .max()
                < 1e-12
        );
        let mut z = DVector::zeros(3);
        gemv(z.as_mut_slice(), 1.0, &a, Op::T, x5.as_slice(), 0.0);
        assert!((z - a.transpose() * &x5).abs().max() < 1e-12);
    }

    #[test]
    fn cholesky_solves_spd_systems_and_rejects_indefinite() {
        let mut rng = StdRng::seed_from_u64(2);
        let m = random(&mut rng, 6, 6);
        let spd = &m * m.transpose() + DMatrix::identity(6, 6) * 0.1;
        let b = DVector::from_fn(6, |_, _| rng.random_range(-1.0..1.0));
        let mut l = spd.clone();
        cholesky_in_place(&mut l).unwrap();
        let mut x = b.clone();
        cholesky_solve_in_place(&l, x.as_mut_slice());
        assert!((&spd * &x - &b).abs().max() < 1e-10);
        let mut ind = DMatrix::<f64>::identity(3, 3);
        ind[(1, 1)] = -1.0;
        assert_eq!(cholesky_in_place(&mut ind), Err(1));
        let mut nan = DMatrix::<f64>::identity(2, 2);
        nan[(0, 0)] = f64::NAN;
        assert_eq!(cholesky_in_place(&mut nan), Err(0));
    }

    // The Schur step and the matrix solves against the explicit formulas, in every kernel
    // build: `ocp-core/tests/kernels.rs`.

    /// The decomposition behind the projection (tridiagonal QR up to 32 rows, Jacobi above)
    /// on random symmetric matrices of every size from 1 to 20 and of 32, 33 and 40, on ones
    /// with repeated eigenvalues (a multiple of the identity, a rank-one matrix, a matrix
    /// with eigenvalues in equal pairs) and on a diagonal one: orthonormal eigenvectors,
    /// `V diag(l) V' = A`, and the eigenvalues of nalgebra's independent solver.
    #[test]
    fn the_eigen_decomposition_is_exact_on_every_size_and_repeated_eigenvalues() {
        let mut rng = StdRng::seed_from_u64(17);
        let mut cases: Vec<DMatrix<f64>> = Vec::new();
        for n in (1..=20).chain([32, 33, 40]) {
            let m = random(&mut rng, n, n);
            cases.push(&m + m.transpose());
        }
        cases.push(DMatrix::identity(12, 12) * 3.0);
        let u = DVector::from_fn(12, |_, _| rng.random_range(-1.0..1.0));
        cases.push(&u * u.transpose());
        let q = random(&mut rng, 12, 12).qr().q();
        let pairs = DVector::from_fn(12, |i, _| (i / 2) as f64 - 2.0);
        cases.push(&q * DMatrix::from_diagonal(&pairs) * q.transpose());
        cases.push(DMatrix::from_diagonal(&DVector::from_fn(9, |i, _| {
            [4.0, -1.0, 0.0, 2.5, -3.0, 1.0, 0.5, -0.5, 7.0][i]
        })));
        for a0 in cases {
            let n = a0.nrows();
            let scale = a0.abs().max().max(1.0);
            let mut a = a0.clone();
            let mut v = DMatrix::zeros(n, n);
            let mut l = DVector::zeros(n);
            assert!(symmetric_eigen_in_place(&mut a, &mut v, &mut l), "n = {n}");
            let orth = (v.transpose() * &v - DMatrix::identity(n, n)).abs().max();
            assert!(orth < 1e-13, "n = {n}: V'V - I = {orth:e}");
            let rebuilt = &v * DMatrix::from_diagonal(&l) * v.transpose();
            let err = (rebuilt - &a0).abs().max() / scale;
            assert!(err < 1e-13, "n = {n}: V L V' - A = {err:e}");
            let mut mine: Vec<f64> = l.iter().copied().collect();
            let mut theirs: Vec<f64> = a0
                .clone()
                .symmetric_eigen()
                .eigenvalues
                .iter()
                .copied()
                .collect();
            mine.sort_by(f64::total_cmp);
            theirs.sort_by(f64::total_cmp);
            for (x, y) in mine.iter().zip(&theirs) {
                assert!(
                    (x - y).abs() / scale < 1e-12,
                    "n = {n}: eigenvalue {x} vs {y}"
                );
            }
        }
    }

    #[test]
    fn projection_raises_negative_eigenvalues_and_keeps_the_rest() {
        let mut rng = StdRng::seed_from_u64(3);
        let q = random(&mut rng, 7, 7).qr().q();
        let eig = [3.0, -2.0, 0.5, -1e-3, 1.0, 2.0, -5.0];
        let d = DMatrix::from_diagonal(&DVector::from_row_slice(&eig));
        let a0 = &q * d * q.transpose();
        let mut a = a0.clone();
        let mut w = EigenWork::new(7);
        let raised = project_to_min_eigenvalue(&mut a, &mut w, 1e-2);
        assert_eq!(raised, 3);
        let clipped: Vec<f64> = eig.iter().map(|&l| f64::max(l, 1e-2)).collect();
        let expected =
            &q * DMatrix::from_diagonal(&DVector::from_row_slice(&clipped)) * q.transpose();
        assert!((a - expected).abs().max() < 1e-10);
        // A positive-definite matrix comes back exactly as it was (symmetrised).
        let mut spd =
            &q * DMatrix::from_diagonal(&DVector::from_row_slice(&clipped)) * q.transpose();
        symmetrize(&mut spd);
        let mut b = spd.clone();
        assert_eq!(project_to_min_eigenvalue(&mut b, &mut w, 1e-3), 0);
        assert_eq!(b, spd);
        // Positive definite, but with eigenvalues below the bound: raised, the rest kept.
        let mut c = spd.clone();
        assert_eq!(project_to_min_eigenvalue(&mut c, &mut w, 0.75), 4);
        let lifted: Vec<f64> = clipped.iter().map(|&l| f64::max(l, 0.75)).collect();
        let expected =
            &q * DMatrix::from_diagonal(&DVector::from_row_slice(&lifted)) * q.transpose();
        assert!((c - expected).abs().max() < 1e-10);
        // A non-finite block is reported as nothing raised and left alone.
        let mut bad = spd.clone();
        bad[(2, 3)] = f64::NAN;
        assert_eq!(project_to_min_eigenvalue(&mut bad, &mut w, 1e-3), 0);
    }
}
