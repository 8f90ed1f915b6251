//! The Riccati step for stages of any size in the AVX2 builds, on buffers padded to whole
//! registers.
//!
//! The general path ([`super::riccati`]) handles every size with remainder tiles and loops
//! whose bookkeeping costs more than their arithmetic at a dozen states (measured in
//! docs/performance.md, session 12). Here the stacked variables `z = [u; x]` are laid out with
//! the inputs in rows `0..nu` and the states in rows `u4..u4 + nx`, each part padded with
//! zeros to a multiple of four rows, so that every column of `G'`, `M'` and `H` is a whole
//! number of 256-bit registers and every product runs the same register tile with no
//! remainder in the rows. The padding rows only ever receive exact zeros (products of zeros),
//! and every real entry goes through the general path's operations in its order (a product's
//! terms summed from zero in the inner index's order, then added to the result), so the results
//! are bitwise the general path's.

#![allow(non_snake_case, clippy::needless_range_loop)]

use super::arith::MulAdd;
use super::riccati::{
    factor_with_retries, pivot_root, write_input_factor, NotPositiveDefinite, Regularization,
    RiccatiPolicy, RiccatiStage,
};
use super::riccati_avx::{mirror4, transpose4};
use std::arch::x86_64::{
    __m256d, __m256i, _mm256_add_pd, _mm256_loadu_pd, _mm256_maskload_pd, _mm256_maskstore_pd,
    _mm256_mul_pd, _mm256_set1_pd, _mm256_setr_epi64x, _mm256_setzero_pd, _mm256_storeu_pd,
    _mm256_sub_pd,
};

type V = __m256d;

/// `n` rounded up to whole registers of four.
const fn up4(n: usize) -> usize {
    n.div_ceil(4) * 4
}

/// The padded buffers of one stage size (allocated once, with the scratch).
#[derive(Debug, Clone)]
pub(super) struct PaddedScratch {
    /// Padded inputs `u4` and states `x4`; `zp = u4 + x4` rows per stacked column.
    u4: usize,
    x4: usize,
    zp: usize,
    /// `G'`: column `p` is row `p` of `G = [B A]`, `zp x nx`.
    gt: Vec<f64>,
    /// `M' = G' P'`, `zp x nx`.
    mt: Vec<f64>,
    /// `H`: input column `j` at column `j`, state column `j` at column `u4 + j`, the gradient
    /// at column `zp`; `zp x (zp + 1)`.
    h: Vec<f64>,
    /// The input columns of `H`, kept for a regularised retry.
    saved: Vec<f64>,
    /// `K'` by columns, `x4` rows each.
    kt: Vec<f64>,
    /// `P' b + p'`, `x4`.
    pb: Vec<f64>,
    /// Reciprocal pivots.
    inv: Vec<f64>,
}

impl PaddedScratch {
    pub(super) fn new(nx: usize, nu: usize) -> Self {
        let (u4, x4) = (up4(nu), up4(nx));
        let zp = u4 + x4;
        Self {
            u4,
            x4,
            zp,
            gt: vec![0.0; zp * nx],
            mt: vec![0.0; zp * nx],
            h: vec![0.0; zp * (zp + 1)],
            saved: vec![0.0; zp * nu],
            kt: vec![0.0; x4 * nu],
            pb: vec![0.0; x4],
            inv: vec![0.0; nu],
        }
    }
}

/// Four lanes from `p`.
///
/// # Safety
/// AVX2; `p..p + 4` readable.
#[inline(always)]
pub(super) unsafe fn ld(p: *const f64) -> V {
    _mm256_loadu_pd(p)
}

/// Stores four lanes at `p`.
///
/// # Safety
/// AVX2; `p..p + 4` writable.
#[inline(always)]
pub(super) unsafe fn st(p: *mut f64, v: V) {
    _mm256_storeu_pd(p, v)
}

/// `x` in every lane.
///
/// # Safety
/// AVX2.
#[inline(always)]
unsafe fn bc(x: f64) -> V {
    _mm256_set1_pd(x)
}

/// The lanes `0..n` of a register (`n <= 4`) as a mask for the masked loads and stores.
///
/// # Safety
/// AVX2.
#[inline(always)]
pub(super) unsafe fn lanes(n: usize) -> __m256i {
    let on = |i: usize| if i < n { -1i64 } else { 0 };
    _mm256_setr_epi64x(on(0), on(1), on(2), on(3))
}

/// Copies the `n` entries at `src` into the zero-padded `dst` (`up4(n)` entries), by
/// registers: whole ones, then the last one masked (nothing past `src + n` is read).
///
/// # Safety
/// AVX2; `src..src + n` readable, `dst..dst + up4(n)` writable.
#[inline(always)]
unsafe fn copy_padded(src: *const f64, n: usize, dst: *mut f64) {
    let mut i = 0;
    while i + 4 <= n {
        st(dst.add(i), ld(src.add(i)));
        i += 4;
    }
    if i < n {
        st(dst.add(i), _mm256_maskload_pd(src.add(i), lanes(n - i)));
    }
}

/// Rows `i..i + 4` of a column of `n` entries at `col`, the lanes past `n` zero (and not read).
///
/// # Safety
/// AVX2; `col..col + n` readable, `i < n`.
#[inline(always)]
pub(super) unsafe fn ld_rows(col: *const f64, n: usize, i: usize) -> V {
    if i + 4 <= n {
        ld(col.add(i))
    } else {
        _mm256_maskload_pd(col.add(i), lanes(n - i))
    }
}

/// Stores the first `n` lanes (`1 <= n <= 4`) of `v` at `p`.
///
/// # Safety
/// AVX2; `p..p + n` writable.
#[inline(always)]
pub(super) unsafe fn st_lanes(p: *mut f64, n: usize, v: V) {
    if n >= 4 {
        st(p, v)
    } else {
        _mm256_maskstore_pd(p, lanes(n), v)
    }
}

/// The 4 x 4 block of the column-major `m` (`rows` rows, leading dimension `rows`) at rows
/// `i..`, columns `j..j + cols` (`cols <= 4`), by columns: rows past `rows` and columns past
/// `cols` zero.
///
/// # Safety
/// AVX2; the block's real entries inside `m`.
#[inline(always)]
unsafe fn block(m: *const f64, rows: usize, i: usize, j: usize, cols: usize) -> [V; 4] {
    let mut c = [_mm256_setzero_pd(); 4];
    for e in 0..cols.min(4) {
        c[e] = ld_rows(m.add(rows * (j + e)), rows, i);
    }
    c
}

/// Writes the transpose of the column-major `m` (`rows x cols`) into the columns of `dst`
/// (leading dimension `ld`): `dst[ld i + j] = m(i, j)` for `j < up4(cols)`, the entries past
/// `cols` zero. In 4 x 4 register blocks.
///
/// # Safety
/// AVX2; `m` holds `rows x cols`, `dst` has `rows` columns of at least `up4(cols)` entries.
#[inline(always)]
unsafe fn transpose_padded(m: *const f64, rows: usize, cols: usize, dst: *mut f64, ld: usize) {
    let mut i = 0;
    while i < rows {
        let ni = (rows - i).min(4);
        let mut j = 0;
        while j < cols {
            let t = transpose4(block(m, rows, i, j, cols - j));
            for e in 0..ni {
                st(dst.add(ld * (i + e) + j), t[e]);
            }
            j += 4;
        }
        i += 4;
    }
}

/// How a product's sum enters its result.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Finish {
    /// `c = sum + 0` (the general path's product into a zeroed matrix).
    Set,
    /// `c = sum + c`.
    Add,
    /// `c = c - sum`.
    Sub,
}

/// A product's left operand, `A(i, p) = a[i + p ld]` (rows in whole registers).
#[derive(Clone, Copy)]
struct Lhs {
    a: *const f64,
    ld: usize,
}

/// A product's right operand, `B(p, j) = b[p sp + j sj]`.
#[derive(Clone, Copy)]
struct Rhs {
    b: *const f64,
    sp: usize,
    sj: usize,
}

/// A product's result, `C(i, j) = c[i + j ld]`, and how the sum enters it.
#[derive(Clone, Copy)]
struct Res {
    c: *mut f64,
    ld: usize,
    finish: Finish,
}

impl Lhs {
    /// The operand from row `i` on.
    ///
    /// # Safety
    /// `i` inside the operand's storage.
    #[inline(always)]
    unsafe fn rows_from(self, i: usize) -> Self {
        Lhs {
            a: self.a.add(i),
            ..self
        }
    }
}

impl Rhs {
    /// The operand from column `j` on.
    ///
    /// # Safety
    /// `j` inside the operand's storage.
    #[inline(always)]
    unsafe fn cols_from(self, j: usize) -> Self {
        Rhs {
            b: self.b.add(j * self.sj),
            ..self
        }
    }
}

impl Res {
    /// The result from row `i`, column `j` on.
    ///
    /// # Safety
    /// `(i, j)` inside the result's storage.
    #[inline(always)]
    unsafe fn at(self, i: usize, j: usize) -> Self {
        Res {
            c: self.c.add(i + j * self.ld),
            ..self
        }
    }
}

/// Register tile: `C[0..4 RV, 0..CN] (finish)= sum_{p < k} A[0..4 RV, p] B(p, 0..CN)`.
///
/// # Safety
/// AVX2; every index touched in bounds (the callers' padded layouts).
#[inline(always)]
unsafe fn tile<M: MulAdd, const RV: usize, const CN: usize>(k: usize, a: Lhs, b: Rhs, c: Res) {
    let zero = _mm256_setzero_pd();
    let mut acc = [[zero; RV]; CN];
    for p in 0..k {
        let ap = a.a.add(p * a.ld);
        let mut av = [zero; RV];
        for r in 0..RV {
            av[r] = ld(ap.add(4 * r));
        }
        for jj in 0..CN {
            let s = bc(*b.b.add(p * b.sp + jj * b.sj));
            for r in 0..RV {
                acc[jj][r] = M::vmadd(av[r], s, acc[jj][r]);
            }
        }
    }
    for jj in 0..CN {
        let cj = c.c.add(jj * c.ld);
        for r in 0..RV {
            let at = cj.add(4 * r);
            let v = match c.finish {
                Finish::Set => _mm256_add_pd(acc[jj][r], zero),
                Finish::Add => _mm256_add_pd(acc[jj][r], ld(at)),
                Finish::Sub => _mm256_sub_pd(ld(at), acc[jj][r]),
            };
            st(at, v);
        }
    }
}

/// The tiles of `CN` columns over `rv` row registers: two registers at a time, then one.
///
/// # Safety
/// As [`tile`].
#[inline(always)]
unsafe fn column_group<M: MulAdd, const CN: usize>(rv: usize, k: usize, a: Lhs, b: Rhs, c: Res) {
    let mut r = 0;
    while r + 2 <= rv {
        tile::<M, 2, CN>(k, a.rows_from(4 * r), b, c.at(4 * r, 0));
        r += 2;
    }
    if r < rv {
        tile::<M, 1, CN>(k, a.rows_from(4 * r), b, c.at(4 * r, 0));
    }
}

/// `C[0..4 rv, 0..n] (finish)= A B` over the inner dimension `k`, in column groups of four and
/// a remainder group.
///
/// # Safety
/// As [`tile`].
#[inline(always)]
unsafe fn product<M: MulAdd>(rv: usize, n: usize, k: usize, a: Lhs, b: Rhs, c: Res) {
    let mut j = 0;
    while j + 4 <= n {
        column_group::<M, 4>(rv, k, a, b.cols_from(j), c.at(0, j));
        j += 4;
    }
    let (b, c) = (b.cols_from(j), c.at(0, j));
    match n - j {
        1 => column_group::<M, 1>(rv, k, a, b, c),
        2 => column_group::<M, 2>(rv, k, a, b, c),
        3 => column_group::<M, 3>(rv, k, a, b, c),
        _ => {}
    }
}

/// The lower block triangle of the square `n x n` result (`n` states, rows padded to
/// `up4(n)`): column block `jb` (columns `4 jb..4 jb + 4`) from row `4 jb` down. `A`'s rows are
/// those of the result.
///
/// # Safety
/// As [`tile`].
#[inline(always)]
unsafe fn lower_product<M: MulAdd>(n: usize, k: usize, a: Lhs, b: Rhs, c: Res) {
    let rv = n.div_ceil(4);
    let mut jb = 0;
    while 4 * jb < n {
        let j = 4 * jb;
        let w = (n - j).min(4);
        product::<M>(rv - jb, w, k, a.rows_from(j), b.cols_from(j), c.at(j, j));
        jb += 1;
    }
}

/// Left-looking Cholesky factorisation of the `nu` input columns of the padded `h` (as the
/// general path's, on whole padded columns: the entries above the diagonal change too, and
/// are not read).
///
/// # Safety
/// AVX2; `h` of the padded layout with `zp` rows per column.
#[inline(always)]
unsafe fn factor_inputs<M: MulAdd>(
    h: &mut [f64],
    inv: &mut [f64],
    zp: usize,
    nu: usize,
) -> Result<(), usize> {
    let hp = h.as_mut_ptr();
    for j in 0..nu {
        let cj = hp.add(zp * j);
        for k in 0..j {
            let s = bc(-*hp.add(zp * k + j));
            let ck = hp.add(zp * k);
            let mut v = 0;
            while v < zp {
                st(cj.add(v), M::vmadd(s, ld(ck.add(v)), ld(cj.add(v))));
                v += 4;
            }
        }
        let d = *cj.add(j);
        if !(d > 0.0 && d.is_finite()) {
            return Err(j);
        }
        let (d, r) = pivot_root(d);
        let s = bc(r);
        let mut v = 0;
        while v < zp {
            st(cj.add(v), _mm256_mul_pd(ld(cj.add(v)), s));
            v += 4;
        }
        *cj.add(j) = d;
        inv[j] = r;
    }
    Ok(())
}

/// The backward step of [`super::riccati_step`] for any `nx >= 1`, `nu >= 1`, bitwise the
/// general path's.
///
/// # Safety
/// AVX2 (and FMA for the fused build): call only from a build with [`MulAdd::AVX`]. The
/// shapes are those of `s`'s size (checked by the caller), `nx >= 1`, `nu >= 1`.
#[inline(always)]
pub(super) unsafe fn step_padded<M: MulAdd>(
    stage: RiccatiStage<'_>,
    p_next: &nalgebra::DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    s: &mut PaddedScratch,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    // Out of line, so that the copies below do not crowd the code they are called from
    // (inlined beside the 8 x 4 kernel they cost its `riccati_loop` 0.3 %).
    if M::FMA {
        step_padded_fma::<M>(stage, p_next, p_next_vec, reg, s, out)
    } else {
        step_padded_avx2::<M>(stage, p_next, p_next_vec, reg, s, out)
    }
}

/// [`step_by_states`] compiled with AVX2 and FMA (the fused build).
///
/// # Safety
/// As [`step_padded`], on a CPU with FMA.
#[inline(never)]
#[target_feature(enable = "avx2,fma")]
unsafe fn step_padded_fma<M: MulAdd>(
    stage: RiccatiStage<'_>,
    p_next: &nalgebra::DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    s: &mut PaddedScratch,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    step_by_states::<M>(stage, p_next, p_next_vec, reg, s, out)
}

/// [`step_by_states`] compiled with AVX2 (the wide build).
///
/// # Safety
/// As [`step_padded`].
#[inline(never)]
#[target_feature(enable = "avx2")]
unsafe fn step_padded_avx2<M: MulAdd>(
    stage: RiccatiStage<'_>,
    p_next: &nalgebra::DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    s: &mut PaddedScratch,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    step_by_states::<M>(stage, p_next, p_next_vec, reg, s, out)
}

/// Each state count up to 16 gets its own copy with `nx` a constant: every loop over the
/// states then has a fixed trip count and unrolls (Q1's 12 x 6 stage: 10 % fewer
/// instructions a solve, docs/performance.md, session 15); more states take the loops.
///
/// # Safety
/// As [`step_padded`].
#[inline(always)]
unsafe fn step_by_states<M: MulAdd>(
    stage: RiccatiStage<'_>,
    p_next: &nalgebra::DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    s: &mut PaddedScratch,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    let (nx, nu) = (stage.A.nrows(), stage.B.ncols());
    macro_rules! by_states {
        ($($n:literal)*) => {
            match nx {
                $($n => step_padded_sized::<M>($n, nu, stage, p_next, p_next_vec, reg, s, out),)*
                _ => step_padded_sized::<M>(nx, nu, stage, p_next, p_next_vec, reg, s, out),
            }
        };
    }
    by_states!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

/// The padded step's body for `nx` states and `nu` inputs (constants in the copies of
/// [`step_by_states`]).
///
/// # Safety
/// As [`step_padded`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn step_padded_sized<M: MulAdd>(
    nx: usize,
    nu: usize,
    stage: RiccatiStage<'_>,
    p_next: &nalgebra::DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    s: &mut PaddedScratch,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    let (u4, x4) = (s.u4, up4(nx));
    let zp = u4 + x4;
    debug_assert!(nx >= 1 && nu >= 1 && u4 == up4(nu) && x4 == s.x4 && zp == s.zp);
    let (a, b, p1) = (stage.A.as_slice(), stage.B.as_slice(), p_next.as_slice());
    let (q, sm, r) = (stage.Q.as_slice(), stage.S.as_slice(), stage.R.as_slice());
    let (ap, bp, p1p) = (a.as_ptr(), b.as_ptr(), p1.as_ptr());
    // G' = [B'; A'] by columns: gt[zp p + i] = B(p, i), gt[zp p + u4 + j] = A(p, j), the
    // padding rows zero.
    let gtw = s.gt.as_mut_ptr();
    transpose_padded(bp, nx, nu, gtw, zp);
    transpose_padded(ap, nx, nx, gtw.add(u4), zp);
    // M' = G' P' (P' symmetric).
    let mtp = s.mt.as_mut_ptr();
    let gtp = s.gt.as_ptr();
    let gtl = Lhs { a: gtp, ld: zp };
    let mtl = Lhs { a: mtp, ld: zp };
    let by_columns = |m: *const f64, rows: usize| Rhs {
        b: m,
        sp: 1,
        sj: rows,
    };
    let into = |c: *mut f64, finish: Finish| Res { c, ld: zp, finish };
    product::<M>(
        zp / 4,
        nx,
        nx,
        gtl,
        by_columns(p1p, nx),
        into(mtp, Finish::Set),
    );
    // pb = P' b + p', by columns of P' (the last register of each masked).
    {
        let pbp = s.pb.as_mut_ptr();
        copy_padded(p_next_vec.as_ptr(), nx, pbp);
        let tail = lanes(nx % 4);
        for j in 0..nx {
            let sj = bc(stage.b[j]);
            let col = p1p.add(nx * j);
            let mut v = 0;
            while v + 4 <= nx {
                st(pbp.add(v), M::vmadd(sj, ld(col.add(v)), ld(pbp.add(v))));
                v += 4;
            }
            if v < nx {
                let x = _mm256_maskload_pd(col.add(v), tail);
                st(pbp.add(v), M::vmadd(sj, x, ld(pbp.add(v))));
            }
        }
    }
    // H's constant part: [R . | r; S' Q | q] (the state columns' input rows stay zero and
    // unread).
    let hp = s.h.as_mut_ptr();
    for j in 0..nu {
        copy_padded(r.as_ptr().add(nu * j), nu, hp.add(zp * j));
    }
    // S' by rows: input column j, state rows, is row j of S.
    transpose_padded(sm.as_ptr(), nu, nx, hp.add(u4), zp);
    for j in 0..nx {
        copy_padded(q.as_ptr().add(nx * j), nx, hp.add(zp * (u4 + j) + u4));
    }
    copy_padded(stage.r.as_ptr(), nu, hp.add(zp * zp));
    copy_padded(stage.q.as_ptr(), nx, hp.add(zp * zp + u4));
    // Input columns: [Quu; Qxu] += M' B (all rows).
    product::<M>(
        zp / 4,
        nu,
        nx,
        mtl,
        by_columns(bp, nx),
        into(hp, Finish::Add),
    );
    // State columns, lower block triangle: Qxx += A'P'A.
    lower_product::<M>(
        nx,
        nx,
        mtl.rows_from(u4),
        by_columns(ap, nx),
        into(hp.add(zp * u4 + u4), Finish::Add),
    );
    // Gradient column: [qu; qx] += G' pb.
    product::<M>(
        zp / 4,
        1,
        nx,
        gtl,
        by_columns(s.pb.as_ptr(), 1),
        into(hp.add(zp * zp), Finish::Add),
    );
    // Factor the input columns, regularising Quu when a pivot fails.
    let scale = (0..nu).map(|i| s.h[zp * i + i].abs()).fold(1e-12, f64::max);
    s.saved.copy_from_slice(&s.h[..zp * nu]);
    let (h, saved, inv) = (&mut s.h, &s.saved, &mut s.inv);
    let regularizations = factor_with_retries(reg, scale, |shift| {
        if let Some(mu) = shift {
            h[..zp * nu].copy_from_slice(saved);
            for i in 0..nu {
                h[zp * i + i] += mu;
            }
        }
        factor_inputs::<M>(h, inv, zp, nu)
    })?;
    let hp = s.h.as_mut_ptr();
    let g = hp.add(zp * zp);
    // y = L^{-1} qu and qx - L_xu y.
    for k in 0..nu {
        let yk = *g.add(k) * s.inv[k];
        *g.add(k) = yk;
        let ck = hp.add(zp * k);
        for i in k + 1..nu {
            *g.add(i) = M::madd(-yk, *ck.add(i), *g.add(i));
        }
        let sk = bc(-yk);
        let mut v = u4;
        while v < zp {
            st(g.add(v), M::vmadd(sk, ld(ck.add(v)), ld(g.add(v))));
            v += 4;
        }
    }
    // P = Qxx - L_xu L_xu' (lower block triangle).
    lower_product::<M>(
        nx,
        nu,
        Lhs {
            a: hp.add(u4),
            ld: zp,
        },
        Rhs {
            b: hp.add(u4),
            sp: zp,
            sj: 1,
        },
        into(hp.add(zp * u4 + u4), Finish::Sub),
    );
    // K' = -L_xu L^{-1}, from the rightmost column; K is its transpose.
    let ktp = s.kt.as_mut_ptr();
    for i in (0..nu).rev() {
        let ci = ktp.add(x4 * i);
        copy_padded(hp.add(zp * i + u4), x4, ci);
        for m in i + 1..nu {
            let l = bc(*hp.add(zp * i + m));
            let cm = ktp.add(x4 * m);
            let mut v = 0;
            while v < x4 {
                st(ci.add(v), M::vmadd(l, ld(cm.add(v)), ld(ci.add(v))));
                v += 4;
            }
        }
        let d = bc(-s.inv[i]);
        let mut v = 0;
        while v < x4 {
            st(ci.add(v), _mm256_mul_pd(ld(ci.add(v)), d));
            v += 4;
        }
    }
    // K = (K')': K' has nu columns of x4 rows.
    let kout = out.K.as_mut_slice().as_mut_ptr();
    let mut i = 0;
    while i < nu {
        let ni = (nu - i).min(4);
        let mut c = 0;
        while c < nx {
            let t = transpose4(block(ktp, x4, c, i, ni));
            for e in 0..(nx - c).min(4) {
                st_lanes(kout.add(nu * (c + e) + i), ni, t[e]);
            }
            c += 4;
        }
        i += 4;
    }
    // k = -z with L'z = y.
    for i in (0..nu).rev() {
        let mut v = *g.add(i);
        for m in i + 1..nu {
            v = M::madd(s.h[zp * i + m], out.k[m], v);
        }
        out.k[i] = -v * s.inv[i];
    }
    write_input_factor(&s.h, zp, nu, out.factor);
    // P, mirrored from the lower triangle in 4 x 4 blocks, and p.
    let pv = out.P.as_mut_slice().as_mut_ptr();
    let hs = s.h.as_ptr().add(zp * u4 + u4);
    let mut j = 0;
    while j < nx {
        let nj = (nx - j).min(4);
        // The diagonal block: lanes on and below the diagonal from the columns, above it from
        // the rows.
        let mut d = [_mm256_setzero_pd(); 4];
        for e in 0..nj {
            d[e] = ld(hs.add(zp * (j + e) + j));
        }
        let full = mirror4(d, transpose4(d));
        for e in 0..nj {
            st_lanes(pv.add(nx * (j + e) + j), nj, full[e]);
        }
        // The blocks below it, and their transposes to the right.
        let mut i = j + 4;
        while i < nx {
            let ni = (nx - i).min(4);
            let mut l = [_mm256_setzero_pd(); 4];
            for e in 0..nj {
                l[e] = ld(hs.add(zp * (j + e) + i));
                st_lanes(pv.add(nx * (j + e) + i), ni, l[e]);
            }
            let t = transpose4(l);
            for e in 0..ni {
                st_lanes(pv.add(nx * (i + e) + j), nj, t[e]);
            }
            i += 4;
        }
        j += 4;
    }
    let gx = g.add(u4);
    let mut v = 0;
    while v + 4 <= nx {
        st(out.p.as_mut_ptr().add(v), ld(gx.add(v)));
        v += 4;
    }
    if v < nx {
        _mm256_maskstore_pd(out.p.as_mut_ptr().add(v), lanes(nx - v), ld(gx.add(v)));
    }
    Ok(regularizations)
}
