//! The register-tiled product `C += alpha A B` behind [`super::gemm`] and the Riccati
//! kernels: 4 x 4 tiles in the portable build, 8 x 4 in the AVX2 ones (each tile column is
//! then two 256-bit registers; one fused multiply-add each per inner index in the fused
//! build). See [`super::arith`].

use super::arith::MulAdd;

/// Rows of a packed transposed panel: the AVX2 builds' tallest tile (two of the portable
/// build's).
pub(super) const MR: usize = 8;
/// Columns of the register tile.
const NR: usize = 4;

/// A left operand read column-major: `A(i, p) = a[i + p * ld]`.
#[derive(Clone, Copy)]
pub(super) struct Panel<'a> {
    pub(super) a: &'a [f64],
    pub(super) ld: usize,
}

/// A right operand read with strides: `B(p, j) = b[p * sp + j * sj]` (`sp = 1, sj = k` for `B`,
/// `sp = n, sj = 1` for a transposed one).
#[derive(Clone, Copy)]
pub(super) struct Strided<'a> {
    pub(super) b: &'a [f64],
    pub(super) sp: usize,
    pub(super) sj: usize,
}

impl Panel<'_> {
    /// The panel from row `i` on.
    #[inline(always)]
    fn rows_from(self, i: usize) -> Self {
        Panel {
            a: &self.a[i..],
            ld: self.ld,
        }
    }
}

impl Strided<'_> {
    /// The operand from column `j` on.
    #[inline(always)]
    fn cols_from(self, j: usize) -> Self {
        Strided {
            b: &self.b[j * self.sj..],
            ..self
        }
    }

    /// The operand from inner index `p` on.
    #[inline(always)]
    pub(super) fn inner_from(self, p: usize) -> Self {
        Strided {
            b: &self.b[p * self.sp..],
            ..self
        }
    }
}

/// The result, column-major with leading dimension `ld`.
pub(super) struct Out<'a> {
    pub(super) c: &'a mut [f64],
    pub(super) ld: usize,
}

impl Out<'_> {
    /// The result from row `i`, column `j` on.
    #[inline(always)]
    pub(super) fn at(&mut self, i: usize, j: usize) -> Out<'_> {
        Out {
            c: &mut self.c[i + j * self.ld..],
            ld: self.ld,
        }
    }
}

/// Register-tiled micro-kernel: `C[0..R, 0..S] += alpha sum_p A[0..R, p] B[p, 0..S]`.
///
/// # Safety
/// The caller guarantees every index touched is in bounds: `(k - 1) * a.ld + R <= a.a.len()`,
/// `(k - 1) * b.sp + (S - 1) * b.sj < b.b.len()`, `(S - 1) * c.ld + R <= c.c.len()`.
#[inline(always)]
unsafe fn micro_kernel<M: MulAdd, const R: usize, const S: usize>(
    k: usize,
    alpha: f64,
    a: Panel,
    b: Strided,
    c: Out,
) {
    let mut acc = [[0.0f64; R]; S];
    for p in 0..k {
        // SAFETY: bounds as documented, checked by the caller.
        let ap: [f64; R] = unsafe { *(a.a.as_ptr().add(p * a.ld) as *const [f64; R]) };
        for (jj, accj) in acc.iter_mut().enumerate() {
            let bv = unsafe { *b.b.get_unchecked(p * b.sp + jj * b.sj) };
            for ii in 0..R {
                accj[ii] = M::madd(ap[ii], bv, accj[ii]);
            }
        }
    }
    for (jj, accj) in acc.iter().enumerate() {
        let cj = unsafe { c.c.get_unchecked_mut(jj * c.ld..jj * c.ld + R) };
        for ii in 0..R {
            cj[ii] = M::madd(alpha, accj[ii], cj[ii]);
        }
    }
}

/// Runs the micro-kernel with the tile width `S` over rows: tiles of `M::TALL` rows, then
/// one of 4 (AVX2 builds), then the remainder.
///
/// # Safety
/// As [`micro_kernel`], for rows `0..m`.
#[inline(always)]
unsafe fn row_tiles<M: MulAdd, const S: usize>(
    m: usize,
    k: usize,
    alpha: f64,
    a: Panel,
    b: Strided,
    mut c: Out,
) {
    let mut i = 0;
    unsafe {
        if M::TALL == 8 {
            while i + 8 <= m {
                micro_kernel::<M, 8, S>(k, alpha, a.rows_from(i), b, c.at(i, 0));
                i += 8;
            }
        }
        while i + 4 <= m {
            micro_kernel::<M, 4, S>(k, alpha, a.rows_from(i), b, c.at(i, 0));
            i += 4;
        }
        match m - i {
            1 => micro_kernel::<M, 1, S>(k, alpha, a.rows_from(i), b, c.at(i, 0)),
            2 => micro_kernel::<M, 2, S>(k, alpha, a.rows_from(i), b, c.at(i, 0)),
            3 => micro_kernel::<M, 3, S>(k, alpha, a.rows_from(i), b, c.at(i, 0)),
            _ => {}
        }
    }
}

/// The tiled product in one build (bounds already checked).
///
/// # Safety
/// As [`micro_kernel`], for the whole `m x n` result.
#[inline(always)]
unsafe fn tiles<M: MulAdd>(
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: Panel,
    b: Strided,
    mut c: Out,
) {
    let mut j = 0;
    unsafe {
        while j + NR <= n {
            row_tiles::<M, NR>(m, k, alpha, a, b.cols_from(j), c.at(0, j));
            j += NR;
        }
        if j == n {
            return;
        }
        let (bj, cj) = (b.cols_from(j), c.at(0, j));
        match n - j {
            1 => row_tiles::<M, 1>(m, k, alpha, a, bj, cj),
            2 => row_tiles::<M, 2>(m, k, alpha, a, bj, cj),
            3 => row_tiles::<M, 3>(m, k, alpha, a, bj, cj),
            _ => {}
        }
    }
}

/// `C(m x n) += alpha A B` (`A` is `m x k`), tiled in registers.
#[inline(always)]
pub(super) fn tiled_product<M: MulAdd>(
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: Panel,
    b: Strided,
    c: Out,
) {
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    // One check for every unchecked access below.
    assert!(
        (k - 1) * a.ld + m <= a.a.len(),
        "gemm: left operand too short"
    );
    assert!(
        (k - 1) * b.sp + (n - 1) * b.sj < b.b.len(),
        "gemm: right operand too short"
    );
    assert!((n - 1) * c.ld + m <= c.c.len(), "gemm: result too short");
    // SAFETY: the three assertions bound every index the kernels touch.
    unsafe { tiles::<M>(m, n, k, alpha, a, b, c) }
}
