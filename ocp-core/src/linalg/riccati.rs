//! One backward step of the Riccati recursion as a single kernel.
//!
//! The step of an LQ stage (`A`, `B`, `b`, `Q`, `S`, `R`, `q`, `r`) from the next value
//! function (`P'`, `p'`) is written on one stacked matrix, inputs first:
//!
//! ```text
//! G' = [B'; A']   (nz x nx, nz = nu + nx),    M' = G' P'  (= (P' G)', P' symmetric)
//! H  = [R  . | r]   + M' [B A | b] + G' p'     (nz x (nz + 1), lower triangle)
//!      [S' Q | q]
//! ```
//!
//! so that `H = [Quu . | qu; Qxu Qxx | qx]`. A Cholesky factorisation of its first `nu`
//! columns (`Quu = L L'` and `L_xu = Qxu L^{-T}` below it), carried on to the gradient column
//! (`y = L^{-1} qu`, `qx - L_xu y`), leaves the new value function in the rest:
//! `P = Qxx - L_xu L_xu'` and `p = qx - L_xu y`; the policy is `K' = -L_xu L^{-1}`,
//! `k = -L^{-T} y`. Every step reads contiguous columns (no packed transposed products, only
//! the Schur product's right operand read with strides, and no matrix-vector products by
//! rows), and everything runs in one call of one kernel build
//! instead of a dozen, which is what matters at the sizes of optimal control (a few to a few
//! dozen states).

use super::arith::{dispatch, MulAdd};
use super::tiled::{tiled_product, Out, Panel, Strided};
use super::{axpy, gemv_impl, transpose_block, Op};
use nalgebra::DMatrix;

/// One stage of the LQ problem, borrowed (see the module's equations).
#[allow(non_snake_case)]
#[derive(Clone, Copy)]
pub struct RiccatiStage<'a> {
    /// `dF/dx`, `nx x nx`.
    pub A: &'a DMatrix<f64>,
    /// `dF/du`, `nx x nu`.
    pub B: &'a DMatrix<f64>,
    /// The dynamics' affine term, length `nx`.
    pub b: &'a [f64],
    /// State Hessian, `nx x nx` (its lower triangle is read).
    pub Q: &'a DMatrix<f64>,
    /// Mixed Hessian, `nu x nx`.
    pub S: &'a DMatrix<f64>,
    /// Input Hessian, `nu x nu` (its lower triangle is read).
    pub R: &'a DMatrix<f64>,
    /// State gradient, length `nx`.
    pub q: &'a [f64],
    /// Input gradient, length `nu`.
    pub r: &'a [f64],
}

/// What one backward step writes.
#[allow(non_snake_case)]
pub struct RiccatiPolicy<'a> {
    /// The value function's Hessian `P` (`nx x nx`, exactly symmetric).
    pub P: &'a mut DMatrix<f64>,
    /// Its gradient `p`, length `nx`.
    pub p: &'a mut [f64],
    /// The feedback gain `K` (`nu x nx`).
    pub K: &'a mut DMatrix<f64>,
    /// The feed-forward term `k`, length `nu`.
    pub k: &'a mut [f64],
    /// When given (`nu x nu`), receives the Cholesky factor `L` of the (regularised) input
    /// Hessian `Quu = L L'` (zeros above the diagonal), for solving further right-hand sides
    /// with the same stage (an interior-point corrector) by [`super::cholesky_solve_in_place`].
    pub factor: Option<&'a mut DMatrix<f64>>,
}

/// How a step regularises an input Hessian that is not numerically positive definite:
/// `Quu + mu I` with `mu = first * max_i |Quu_ii|`, ten times larger at each retry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Regularization {
    /// The first `mu`, relative to the largest diagonal entry of `Quu`.
    pub first: f64,
    /// Retries before the step gives up.
    pub max_tries: u32,
}

/// Scratch of [`riccati_step`] for one size, allocated once.
#[derive(Debug, Clone)]
pub struct RiccatiScratch {
    nx: usize,
    nu: usize,
    /// `G'`, `nz x nx`.
    gt: Vec<f64>,
    /// `M' = G' P'`, `nz x nx`.
    mt: Vec<f64>,
    /// `P' b + p'`.
    pb: Vec<f64>,
    /// `H`, `nz x (nz + 1)`.
    h: Vec<f64>,
    /// The first `nu` columns of `H`, kept for a regularised retry.
    saved: Vec<f64>,
    /// Reciprocal pivots of `L`.
    inv: Vec<f64>,
    /// `K'`, `nx x nu`.
    kt: Vec<f64>,
    /// The padded buffers of the AVX2 builds' any-size path.
    #[cfg(target_arch = "x86_64")]
    padded: super::riccati_padded::PaddedScratch,
    /// The buffers of the AVX2 builds' 8 x 4 path (only for that size).
    #[cfg(target_arch = "x86_64")]
    avx8x4: Option<Box<super::riccati_avx::Scratch8x4>>,
    /// Use the general path even where a fixed-size one exists (for tests).
    general_only: bool,
}

impl RiccatiScratch {
    /// Scratch for `nx` states and `nu` inputs.
    pub fn new(nx: usize, nu: usize) -> Self {
        let nz = nx + nu;
        Self {
            nx,
            nu,
            gt: vec![0.0; nz * nx],
            mt: vec![0.0; nz * nx],
            pb: vec![0.0; nx],
            h: vec![0.0; nz * (nz + 1)],
            saved: vec![0.0; nz * nu],
            inv: vec![0.0; nu],
            kt: vec![0.0; nx * nu],
            #[cfg(target_arch = "x86_64")]
            padded: super::riccati_padded::PaddedScratch::new(nx, nu),
            #[cfg(target_arch = "x86_64")]
            avx8x4: (nx == 8 && nu == 4).then(Box::default),
            general_only: false,
        }
    }

    /// The same scratch, but [`riccati_step`] always takes its general (any size) path: the
    /// fixed-size paths (stages of up to 4 x 2 and 8 x 4) give bitwise the same results on
    /// finite data, and this is how a test shows it.
    #[doc(hidden)]
    pub fn general_only(mut self) -> Self {
        self.general_only = true;
        self
    }

    /// `(nx, nu)` this scratch was made for.
    pub fn dims(&self) -> (usize, usize) {
        (self.nx, self.nu)
    }
}

/// The input Hessian stayed not positive definite after every regularisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotPositiveDefinite {
    /// The failing pivot of the factorisation.
    pub pivot: usize,
}

/// Writes the input factor `L` (`nu x nu`, zeros above the diagonal) from the first `nu`
/// columns of the stacked matrix `h` (column `j` at `h[ld j..]`) into `out` when one was asked
/// for ([`RiccatiPolicy::factor`]).
#[inline(always)]
pub(super) fn write_input_factor(h: &[f64], ld: usize, nu: usize, out: Option<&mut DMatrix<f64>>) {
    if let Some(l) = out {
        let lv = l.as_mut_slice();
        for j in 0..nu {
            for i in 0..nu {
                lv[i + j * nu] = if i >= j { h[ld * j + i] } else { 0.0 };
            }
        }
    }
}

/// Factors a step's input columns by `attempt(None)` and, while a pivot fails, retries
/// `attempt(Some(mu))` (the caller restores the columns and adds `mu` to their diagonal) with
/// `mu = reg.first * scale`, ten times larger at each retry, at most `reg.max_tries` times.
/// Returns the number of retries. Every path of the step regularises through this.
#[inline(always)]
pub(super) fn factor_with_retries(
    reg: Regularization,
    scale: f64,
    mut attempt: impl FnMut(Option<f64>) -> Result<(), usize>,
) -> Result<u32, NotPositiveDefinite> {
    let mut tries = 0;
    let mut shift = None;
    loop {
        match attempt(shift) {
            Ok(()) => return Ok(tries),
            Err(pivot) => {
                if tries >= reg.max_tries {
                    return Err(NotPositiveDefinite { pivot });
                }
                tries += 1;
                shift = Some(match shift {
                    None => reg.first * scale,
                    Some(mu) => mu * 10.0,
                });
            }
        }
    }
}

/// One backward Riccati step (module docs): from the next value function `P'`, `p'` (`p_next`
/// symmetric) and a stage, the value function and policy of the stage. Returns how many
/// regularisations the input Hessian needed.
///
/// Nothing is allocated.
///
/// # Errors
/// [`NotPositiveDefinite`] when `Quu` stays indefinite after `reg.max_tries` regularisations
/// (or holds NaN).
///
/// # Panics
/// When the shapes disagree with the scratch's.
pub fn riccati_step(
    stage: RiccatiStage<'_>,
    p_next: &DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    scratch: &mut RiccatiScratch,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    let (nx, nu) = scratch.dims();
    // Every shape in one test (no branch per operand); the cold path says which one is off.
    let shapes_agree = (stage.A.shape() == (nx, nx))
        & (stage.B.shape() == (nx, nu))
        & (stage.Q.shape() == (nx, nx))
        & (stage.S.shape() == (nu, nx))
        & (stage.R.shape() == (nu, nu))
        & ((stage.b.len(), stage.q.len(), stage.r.len()) == (nx, nx, nu))
        & (p_next.shape() == (nx, nx))
        & (p_next_vec.len() == nx)
        & (out.P.shape() == (nx, nx))
        & (out.K.shape() == (nu, nx))
        & ((out.p.len(), out.k.len()) == (nx, nu))
        & out.factor.as_ref().is_none_or(|l| l.shape() == (nu, nu));
    if !shapes_agree {
        shape_mismatch(&stage, p_next, p_next_vec, &out, nx, nu);
    }
    step_dispatch(stage, p_next, p_next_vec, reg, scratch, out)
}

/// Names the first operand of [`riccati_step`] whose shape disagrees with the scratch's.
#[cold]
#[inline(never)]
fn shape_mismatch(
    stage: &RiccatiStage<'_>,
    p_next: &DMatrix<f64>,
    p_next_vec: &[f64],
    out: &RiccatiPolicy<'_>,
    nx: usize,
    nu: usize,
) -> ! {
    assert_eq!(stage.A.shape(), (nx, nx), "riccati_step: A");
    assert_eq!(stage.B.shape(), (nx, nu), "riccati_step: B");
    assert_eq!(stage.Q.shape(), (nx, nx), "riccati_step: Q");
    assert_eq!(stage.S.shape(), (nu, nx), "riccati_step: S");
    assert_eq!(stage.R.shape(), (nu, nu), "riccati_step: R");
    assert_eq!(
        (stage.b.len(), stage.q.len(), stage.r.len()),
        (nx, nx, nu),
        "riccati_step: vectors"
    );
    assert_eq!(p_next.shape(), (nx, nx), "riccati_step: P'");
    assert_eq!(p_next_vec.len(), nx, "riccati_step: p'");
    assert_eq!(out.P.shape(), (nx, nx), "riccati_step: P");
    assert_eq!(out.K.shape(), (nu, nx), "riccati_step: K");
    assert_eq!((out.p.len(), out.k.len()), (nx, nu), "riccati_step: p, k");
    if let Some(l) = &out.factor {
        assert_eq!(l.shape(), (nu, nu), "riccati_step: factor");
    }
    unreachable!("riccati_step: a shape disagreed and then agreed")
}

dispatch! {
    fn step_dispatch(
        stage: RiccatiStage<'_>,
        p_next: &DMatrix<f64>,
        p_next_vec: &[f64],
        reg: Regularization,
        scratch: &mut RiccatiScratch,
        out: RiccatiPolicy<'_>,
    ) -> Result<u32, NotPositiveDefinite> => step_impl
}

/// `C += alpha A B` on the lower block triangle of the square `n x n` result, in column blocks
/// of four (the blocks above the diagonal are left as they were).
#[inline(always)]
fn lower_product<M: MulAdd>(n: usize, k: usize, alpha: f64, a: Panel, b: Strided, mut c: Out) {
    let mut j = 0;
    while j < n {
        let w = (n - j).min(4);
        tiled_product::<M>(
            n - j,
            w,
            k,
            alpha,
            Panel {
                a: &a.a[j..],
                ld: a.ld,
            },
            Strided {
                b: &b.b[j * b.sj..],
                ..b
            },
            c.at(j, j),
        );
        j += w;
    }
}

#[allow(non_snake_case)]
#[inline(always)]
fn step_impl<M: MulAdd>(
    stage: RiccatiStage<'_>,
    p_next: &DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    s: &mut RiccatiScratch,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    let (nx, nu) = (s.nx, s.nu);
    // Fixed-size paths: the AVX2 kernel of exactly 8 states and 4 inputs; at most 4 states and
    // 2 inputs; in the AVX2 builds the padded path for every other size with states and
    // inputs, elsewhere at most 8 and 4 (a stage padded to the larger one when it fits the
    // smaller cost more than the general path). Each where it was measured the fastest
    // (docs/performance.md, sessions 11 and 12).
    if !s.general_only {
        #[cfg(target_arch = "x86_64")]
        if M::AVX {
            if let Some(buffers) = s.avx8x4.as_deref_mut() {
                // SAFETY: the AVX builds run only where detection found AVX2 (and FMA for the
                // fused one); the buffers exist only for 8 x 4, and `riccati_step` checked
                // the shapes.
                return unsafe {
                    super::riccati_avx::step_8x4::<M>(stage, p_next, p_next_vec, reg, buffers, out)
                };
            }
        }
        if nx <= 4 && nu <= 2 {
            return step_fixed::<M, 4, 2, 6>(stage, p_next, p_next_vec, reg, nx, nu, out);
        }
        #[cfg(target_arch = "x86_64")]
        if M::AVX && nx >= 1 && nu >= 1 {
            // SAFETY: as above; the padded scratch was made for this size.
            return unsafe {
                super::riccati_padded::step_padded::<M>(
                    stage,
                    p_next,
                    p_next_vec,
                    reg,
                    &mut s.padded,
                    out,
                )
            };
        }
        if nx <= 8 && nu <= 4 {
            return step_fixed::<M, 8, 4, 12>(stage, p_next, p_next_vec, reg, nx, nu, out);
        }
    }
    let nz = nx + nu;
    let (a, b, p1) = (stage.A.as_slice(), stage.B.as_slice(), p_next.as_slice());
    // G' = [B'; A'].
    transpose_block(b, nx, nx, nu, &mut s.gt, nz);
    if nx > 0 {
        transpose_block(a, nx, nx, nx, &mut s.gt[nu..], nz);
    }
    // M' = G' P' (P' symmetric: M' = (P' G)').
    s.mt.fill(0.0);
    if nx > 0 {
        tiled_product::<M>(
            nz,
            nx,
            nx,
            1.0,
            Panel { a: &s.gt, ld: nz },
            Strided {
                b: p1,
                sp: 1,
                sj: nx,
            },
            Out {
                c: &mut s.mt,
                ld: nz,
            },
        );
    }
    // pb = P' b + p'.
    s.pb.copy_from_slice(p_next_vec);
    for (j, &bj) in stage.b.iter().enumerate() {
        axpy::<M>(bj, &p1[j * nx..(j + 1) * nx], &mut s.pb);
    }
    // H's constant part: [R . | r; S' Q | q] (lower triangle and gradient column).
    let (r, sm, q) = (stage.R.as_slice(), stage.S.as_slice(), stage.Q.as_slice());
    let h = &mut s.h;
    for j in 0..nu {
        let col = &mut h[j * nz..(j + 1) * nz];
        // Whole columns, so the unread upper entries stay bounded.
        col[..nu].copy_from_slice(&r[j * nu..(j + 1) * nu]);
        for i in 0..nx {
            col[nu + i] = sm[j + i * nu];
        }
    }
    for j in 0..nx {
        h[(nu + j) * nz + nu..(nu + j + 1) * nz].copy_from_slice(&q[j * nx..(j + 1) * nx]);
    }
    {
        let g = &mut h[nz * nz..];
        g[..nu].copy_from_slice(stage.r);
        g[nu..].copy_from_slice(stage.q);
    }
    if nx > 0 {
        let mt = Panel { a: &s.mt, ld: nz };
        // Input columns: [Quu; Qxu] += M' B (all rows).
        if nu > 0 {
            tiled_product::<M>(
                nz,
                nu,
                nx,
                1.0,
                mt,
                Strided { b, sp: 1, sj: nx },
                Out { c: h, ld: nz },
            );
        }
        // State columns, lower block triangle: Qxx += A'P'A.
        lower_product::<M>(
            nx,
            nx,
            1.0,
            Panel {
                a: &s.mt[nu..],
                ld: nz,
            },
            Strided {
                b: a,
                sp: 1,
                sj: nx,
            },
            Out {
                c: &mut h[nu * nz + nu..],
                ld: nz,
            },
        );
        // Gradient column: [qu; qx] += G' pb.
        tiled_product::<M>(
            nz,
            1,
            nx,
            1.0,
            Panel { a: &s.gt, ld: nz },
            Strided {
                b: &s.pb,
                sp: 1,
                sj: 1,
            },
            Out {
                c: &mut h[nz * nz..],
                ld: nz,
            },
        );
    }
    // Factor the input columns, regularising Quu when a pivot fails.
    let mut regularizations = 0;
    if nu > 0 {
        let scale = (0..nu).map(|i| h[i * nz + i].abs()).fold(1e-12, f64::max);
        s.saved.copy_from_slice(&h[..nu * nz]);
        let (saved, inv) = (&s.saved, &mut s.inv);
        regularizations = factor_with_retries(reg, scale, |shift| {
            if let Some(mu) = shift {
                h[..nu * nz].copy_from_slice(saved);
                for i in 0..nu {
                    h[i * nz + i] += mu;
                }
            }
            factor_input_columns::<M>(h, inv, nz, nu)
        })?;
        // y = L^{-1} qu and qx - L_xu y, column by column.
        let (cols, g) = h.split_at_mut(nz * nz);
        for k in 0..nu {
            let yk = g[k] * s.inv[k];
            g[k] = yk;
            axpy::<M>(-yk, &cols[k * nz + k + 1..(k + 1) * nz], &mut g[k + 1..]);
        }
        // P = Qxx - L_xu L_xu' (lower block triangle).
        let (lcols, rest) = h.split_at_mut(nu * nz);
        let lxu = &lcols[nu..];
        lower_product::<M>(
            nx,
            nu,
            -1.0,
            Panel { a: lxu, ld: nz },
            Strided {
                b: lxu,
                sp: nz,
                sj: 1,
            },
            Out {
                c: &mut rest[nu..],
                ld: nz,
            },
        );
        // K' = -L_xu L^{-1}: K' L = -L_xu, from the rightmost column (nothing without states).
        if nx > 0 {
            for j in 0..nu {
                s.kt[j * nx..(j + 1) * nx].copy_from_slice(&h[j * nz + nu..(j + 1) * nz]);
            }
            for i in (0..nu).rev() {
                let (head, tail) = s.kt.split_at_mut((i + 1) * nx);
                let xi = &mut head[i * nx..];
                for (m, xm) in tail.chunks_exact(nx).enumerate() {
                    // K'_i = -(L_xu,i + sum_{m > i} K'_m L_mi) / L_ii.
                    axpy::<M>(h[i * nz + i + 1 + m], xm, xi);
                }
                let d = -s.inv[i];
                xi.iter_mut().for_each(|v| *v *= d);
            }
        }
        // k = -z with L'z = y: z_i = (y_i + sum_{m > i} L_mi k_m) / L_ii.
        let g = &h[nz * nz..];
        for i in (0..nu).rev() {
            let mut v = g[i];
            for m in (i + 1)..nu {
                v = M::madd(h[i * nz + m], out.k[m], v);
            }
            out.k[i] = -v * s.inv[i];
        }
        transpose_block(&s.kt, nx, nx, nu, out.K.as_mut_slice(), nu);
    }
    write_input_factor(h, nz, nu, out.factor);
    // P (mirror the lower triangle) and p.
    let pv = out.P.as_mut_slice();
    for j in 0..nx {
        for i in j..nx {
            let v = h[(nu + j) * nz + nu + i];
            pv[i + j * nx] = v;
            pv[j + i * nx] = v;
        }
    }
    out.p.copy_from_slice(&h[nz * nz + nu..]);
    Ok(regularizations)
}

/// [`step_impl`] for stages of at most `FX` states and `FU` inputs (`FZ = FX + FU`), on
/// stack arrays of those sizes: inputs padded with decoupled unit pivots, states with zeros,
/// so every loop has a constant trip count. Each real entry goes through the same operations
/// in the same order as in the general path (the padding adds exact zeros after the real
/// terms), so the results are bitwise the same.
#[allow(
    non_snake_case,
    clippy::too_many_arguments,
    clippy::needless_range_loop
)]
#[inline(always)]
fn step_fixed<M: MulAdd, const FX: usize, const FU: usize, const FZ: usize>(
    stage: RiccatiStage<'_>,
    p_next: &DMatrix<f64>,
    p_next_vec: &[f64],
    reg: Regularization,
    nx: usize,
    nu: usize,
    out: RiccatiPolicy<'_>,
) -> Result<u32, NotPositiveDefinite> {
    debug_assert!(nx <= FX && nu <= FU && FZ == FX + FU);
    let (a, b, p1) = (stage.A.as_slice(), stage.B.as_slice(), p_next.as_slice());
    let (q, sm, r) = (stage.Q.as_slice(), stage.S.as_slice(), stage.R.as_slice());
    // Columns: `x[c][row]`. z = [u (FU); x (FX)].
    let mut gt = [[0.0f64; FZ]; FX]; // G' columns: gt[l][z] = G(l, z)
    let mut pm = [[0.0f64; FX]; FX]; // P'
    let mut am = [[0.0f64; FX]; FX]; // A
    let mut bm = [[0.0f64; FX]; FU]; // B
    if nx == FX && nu == FU {
        // Exactly the fixed size: constant-length column copies (no padding).
        for j in 0..FX {
            pm[j].copy_from_slice(&p1[j * FX..(j + 1) * FX]);
            am[j].copy_from_slice(&a[j * FX..(j + 1) * FX]);
        }
        for j in 0..FU {
            bm[j].copy_from_slice(&b[j * FX..(j + 1) * FX]);
        }
        for j in 0..FX {
            for i in 0..FX {
                gt[i][FU + j] = am[j][i];
            }
        }
        for j in 0..FU {
            for i in 0..FX {
                gt[i][j] = bm[j][i];
            }
        }
    } else {
        for j in 0..nx {
            for i in 0..nx {
                pm[j][i] = p1[i + j * nx];
                am[j][i] = a[i + j * nx];
                gt[i][FU + j] = a[i + j * nx];
            }
        }
        for j in 0..nu {
            for i in 0..nx {
                bm[j][i] = b[i + j * nx];
                gt[i][j] = b[i + j * nx];
            }
        }
    }
    // M' = G' P'.
    let mut mt = [[0.0f64; FZ]; FX];
    for j in 0..FX {
        let mut acc = [0.0f64; FZ];
        for p in 0..FX {
            for i in 0..FZ {
                acc[i] = M::madd(gt[p][i], pm[j][p], acc[i]);
            }
        }
        for i in 0..FZ {
            mt[j][i] = M::madd(1.0, acc[i], 0.0);
        }
    }
    // pb = P' b + p'.
    let mut pb = [0.0f64; FX];
    pb[..nx].copy_from_slice(p_next_vec);
    for (j, &bj) in stage.b.iter().enumerate() {
        for i in 0..FX {
            pb[i] = M::madd(bj, pm[j][i], pb[i]);
        }
    }
    // H = [R . | r; S' Q | q] + M'[B A | 0] + G'pb.
    let mut h = [[0.0f64; FZ]; FZ];
    let mut g = [0.0f64; FZ];
    for j in 0..FU {
        if j < nu {
            for i in 0..nu {
                h[j][i] = r[i + j * nu];
            }
            for i in 0..nx {
                h[j][FU + i] = sm[j + i * nu];
            }
        } else {
            h[j][j] = 1.0;
        }
    }
    if nx == FX {
        for j in 0..FX {
            h[FU + j][FU..].copy_from_slice(&q[j * FX..(j + 1) * FX]);
        }
    } else {
        for j in 0..nx {
            for i in 0..nx {
                h[FU + j][FU + i] = q[i + j * nx];
            }
        }
    }
    g[..nu].copy_from_slice(stage.r);
    g[FU..FU + nx].copy_from_slice(stage.q);
    for j in 0..FU {
        let mut acc = [0.0f64; FZ];
        for p in 0..FX {
            for i in 0..FZ {
                acc[i] = M::madd(mt[p][i], bm[j][p], acc[i]);
            }
        }
        for i in 0..FZ {
            h[j][i] = M::madd(1.0, acc[i], h[j][i]);
        }
    }
    for j in 0..FX {
        let mut acc = [0.0f64; FX];
        for p in 0..FX {
            for i in 0..FX {
                acc[i] = M::madd(mt[p][FU + i], am[j][p], acc[i]);
            }
        }
        for i in 0..FX {
            h[FU + j][FU + i] = M::madd(1.0, acc[i], h[FU + j][FU + i]);
        }
    }
    {
        let mut acc = [0.0f64; FZ];
        for p in 0..FX {
            for i in 0..FZ {
                acc[i] = M::madd(gt[p][i], pb[p], acc[i]);
            }
        }
        for i in 0..FZ {
            g[i] = M::madd(1.0, acc[i], g[i]);
        }
    }
    // Factor the input columns (the padded ones are unit pivots), regularising Quu.
    let mut regularizations = 0;
    let mut inv = [0.0f64; FU];
    if nu > 0 {
        let scale = (0..nu).map(|i| h[i][i].abs()).fold(1e-12, f64::max);
        // The factorisation changes the input columns only.
        let mut saved = [[0.0f64; FZ]; FU];
        saved.copy_from_slice(&h[..FU]);
        regularizations = factor_with_retries(reg, scale, |shift| {
            if let Some(mu) = shift {
                h[..FU].copy_from_slice(&saved);
                for i in 0..nu {
                    h[i][i] += mu;
                }
            }
            factor_fixed::<M, FU, FZ>(&mut h, &mut inv)
        })?;
        // y = L^{-1} qu and qx - L_xu y.
        for k in 0..FU {
            let yk = g[k] * inv[k];
            g[k] = yk;
            for i in k + 1..FZ {
                g[i] = M::madd(-yk, h[k][i], g[i]);
            }
        }
        // P = Qxx - L_xu L_xu'.
        for j in 0..FX {
            let mut acc = [0.0f64; FX];
            for p in 0..FU {
                for i in 0..FX {
                    acc[i] = M::madd(h[p][FU + i], h[p][FU + j], acc[i]);
                }
            }
            for i in 0..FX {
                h[FU + j][FU + i] = M::madd(-1.0, acc[i], h[FU + j][FU + i]);
            }
        }
        // K' = -L_xu L^{-1}, from the rightmost column.
        let mut kt = [[0.0f64; FX]; FU];
        for j in 0..FU {
            kt[j].copy_from_slice(&h[j][FU..]);
        }
        for i in (0..FU).rev() {
            for m in i + 1..FU {
                let l = h[i][m];
                for e in 0..FX {
                    kt[i][e] = M::madd(l, kt[m][e], kt[i][e]);
                }
            }
            let d = -inv[i];
            for e in 0..FX {
                kt[i][e] *= d;
            }
        }
        // k = -z with L'z = y.
        let mut kv = [0.0f64; FU];
        for i in (0..FU).rev() {
            let mut v = g[i];
            for m in i + 1..FU {
                v = M::madd(h[i][m], kv[m], v);
            }
            kv[i] = -v * inv[i];
        }
        out.k.copy_from_slice(&kv[..nu]);
        if let Some(l) = out.factor {
            let lv = l.as_mut_slice();
            for j in 0..nu {
                for i in 0..nu {
                    lv[i + j * nu] = if i >= j { h[j][i] } else { 0.0 };
                }
            }
        }
        let kout = out.K.as_mut_slice();
        if nx == FX && nu == FU {
            for j in 0..FX {
                for i in 0..FU {
                    kout[i + j * FU] = kt[i][j];
                }
            }
        } else {
            for j in 0..nx {
                for i in 0..nu {
                    kout[i + j * nu] = kt[i][j];
                }
            }
        }
    }
    let pv = out.P.as_mut_slice();
    if nx == FX {
        let mut pf = [[0.0f64; FX]; FX];
        for j in 0..FX {
            for i in j..FX {
                let v = h[FU + j][FU + i];
                pf[j][i] = v;
                pf[i][j] = v;
            }
        }
        for j in 0..FX {
            pv[j * FX..(j + 1) * FX].copy_from_slice(&pf[j]);
        }
    } else {
        for j in 0..nx {
            for i in j..nx {
                let v = h[FU + j][FU + i];
                pv[i + j * nx] = v;
                pv[j + i * nx] = v;
            }
        }
    }
    out.p.copy_from_slice(&g[FU..FU + nx]);
    Ok(regularizations)
}

/// A positive pivot's square root and its reciprocal, `(sqrt(d), 1 / sqrt(d))`, for every
/// path of the input factor (so that they round alike). The reciprocal is `sqrt(d) * (1 / d)`:
/// the root and the division run side by side instead of one after the other on the step's
/// dependency chain (within two ulps of `1 / sqrt(d)`). Where `1 / d` is not a normal number
/// (`d` outside about [5.6e-309, 4.5e307]) it is the plain `1 / sqrt(d)`.
#[inline(always)]
pub(super) fn pivot_root(d: f64) -> (f64, f64) {
    let rd = 1.0 / d;
    let root = d.sqrt();
    let r = if rd.is_normal() {
        root * rd
    } else {
        1.0 / root
    };
    (root, r)
}

/// [`factor_input_columns`] on the fixed-size stacked matrix (all `FU` input columns: the
/// padded ones are unit pivots).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn factor_fixed<M: MulAdd, const FU: usize, const FZ: usize>(
    h: &mut [[f64; FZ]; FZ],
    inv: &mut [f64; FU],
) -> Result<(), usize> {
    for j in 0..FU {
        for k in 0..j {
            let ljk = h[k][j];
            for i in j..FZ {
                h[j][i] = M::madd(-ljk, h[k][i], h[j][i]);
            }
        }
        let d = h[j][j];
        if d.is_nan() || d <= 0.0 || d.is_infinite() {
            return Err(j);
        }
        let (d, r) = pivot_root(d);
        h[j][j] = d;
        for i in j + 1..FZ {
            h[j][i] *= r;
        }
        inv[j] = r;
    }
    Ok(())
}

/// Left-looking Cholesky factorisation of the first `nu` columns of the `nz`-row column-major
/// `h` (the whole columns below the diagonal: `L` and `L_xu`), with the reciprocal pivots in
/// `inv`. `Err(j)`: pivot `j` is not positive (or not finite).
#[inline(always)]
fn factor_input_columns<M: MulAdd>(
    h: &mut [f64],
    inv: &mut [f64],
    nz: usize,
    nu: usize,
) -> Result<(), usize> {
    for j in 0..nu {
        let (done, rest) = h.split_at_mut(j * nz);
        let cj = &mut rest[j..nz];
        for k in 0..j {
            let ljk = done[k * nz + j];
            axpy::<M>(-ljk, &done[k * nz + j..(k + 1) * nz], cj);
        }
        let d = cj[0];
        if d.is_nan() || d <= 0.0 || d.is_infinite() {
            return Err(j);
        }
        let (d, r) = pivot_root(d);
        cj[0] = d;
        cj[1..].iter_mut().for_each(|v| *v *= r);
        inv[j] = r;
    }
    Ok(())
}

/// One node of the forward pass of the Riccati recursion, as one kernel: from the state step
/// `dx` and the node's policy (`gain` `K`, `feedforward` `k`), value function (`hessian` `P`,
/// `gradient` `p`) and dynamics (`a`, `b`, `offset`), the input step `du = K dx + k`, the
/// costate `lambda = P dx + p` and the next state step `dx' = A dx + B du + offset`.
///
/// # Panics
/// When the shapes disagree.
#[allow(clippy::too_many_arguments)]
pub fn riccati_rollout_step(
    gain: &DMatrix<f64>,
    feedforward: &[f64],
    hessian: &DMatrix<f64>,
    gradient: &[f64],
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    offset: &[f64],
    dx: &[f64],
    du: &mut [f64],
    lambda: &mut [f64],
    dx_next: &mut [f64],
) {
    let (nx, nu) = (a.nrows(), b.ncols());
    // One test for every shape (no branch per operand), the messages on the cold path.
    let shapes_agree = (gain.shape() == (nu, nx))
        & (hessian.shape() == (nx, nx))
        & (a.ncols() == nx)
        & (b.nrows() == nx)
        & (feedforward.len() == nu)
        & (gradient.len() == nx)
        & (offset.len() == nx)
        & (dx.len() == nx)
        & (du.len() == nu)
        & (lambda.len() == nx)
        & (dx_next.len() == nx);
    if !shapes_agree {
        rollout_shape_mismatch(
            [gain.shape(), hessian.shape(), a.shape(), b.shape()],
            [
                feedforward.len(),
                gradient.len(),
                offset.len(),
                dx.len(),
                du.len(),
                lambda.len(),
                dx_next.len(),
            ],
        );
    }
    rollout_dispatch(
        gain,
        feedforward,
        hessian,
        gradient,
        a,
        b,
        offset,
        dx,
        du,
        lambda,
        dx_next,
    )
}

/// The panic of [`riccati_rollout_step`] when a shape disagrees.
#[cold]
#[inline(never)]
fn rollout_shape_mismatch(matrices: [(usize, usize); 4], vectors: [usize; 7]) -> ! {
    let (nx, nu) = (matrices[2].0, matrices[3].1);
    assert_eq!(
        matrices,
        [(nu, nx), (nx, nx), (nx, nx), (nx, nu)],
        "riccati_rollout_step: matrices"
    );
    assert_eq!(
        vectors,
        [nu, nx, nx, nx, nu, nx, nx],
        "riccati_rollout_step: vectors"
    );
    unreachable!("riccati_rollout_step: a shape disagreed and then agreed")
}

dispatch! {
    fn rollout_dispatch(
        gain: &DMatrix<f64>,
        feedforward: &[f64],
        hessian: &DMatrix<f64>,
        gradient: &[f64],
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        offset: &[f64],
        dx: &[f64],
        du: &mut [f64],
        lambda: &mut [f64],
        dx_next: &mut [f64],
    ) => rollout_impl
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn rollout_impl<M: MulAdd>(
    gain: &DMatrix<f64>,
    feedforward: &[f64],
    hessian: &DMatrix<f64>,
    gradient: &[f64],
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    offset: &[f64],
    dx: &[f64],
    du: &mut [f64],
    lambda: &mut [f64],
    dx_next: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if M::AVX && a.nrows() == 8 && b.ncols() == 4 {
        // SAFETY: as in `step_impl`; `riccati_rollout_step` checked the shapes.
        unsafe {
            super::riccati_avx::rollout_8x4::<M>(
                gain.as_slice(),
                feedforward,
                hessian.as_slice(),
                gradient,
                a.as_slice(),
                b.as_slice(),
                offset,
                dx,
                du,
                lambda,
                dx_next,
            )
        };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if M::AVX && (1..=16).contains(&a.nrows()) {
        let (nx, nu) = (a.nrows(), b.ncols());
        // Each state count up to 16 with its own copy, as the padded Riccati step: the same
        // products as below (`gemv_impl`'s AVX2 kernels), with constant trip counts.
        macro_rules! by_states {
            ($($n:literal)*) => {
                match nx {
                    $($n => rollout_avx_sized::<M>(
                        $n, nu, gain.as_slice(), feedforward, hessian.as_slice(), gradient,
                        a.as_slice(), b.as_slice(), offset, dx, du, lambda, dx_next,
                    ),)*
                    _ => unreachable!("state count checked above"),
                }
            };
        }
        // SAFETY: as in `step_impl`; `riccati_rollout_step` checked the shapes.
        unsafe { by_states!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16) };
        return;
    }
    du.copy_from_slice(feedforward);
    gemv_impl::<M>(du, 1.0, gain, Op::N, dx, 1.0);
    lambda.copy_from_slice(gradient);
    gemv_impl::<M>(lambda, 1.0, hessian, Op::N, dx, 1.0);
    dx_next.copy_from_slice(offset);
    gemv_impl::<M>(dx_next, 1.0, a, Op::N, dx, 1.0);
    gemv_impl::<M>(dx_next, 1.0, b, Op::N, du, 1.0);
}

/// [`rollout_impl`]'s products for `nx >= 1` states through the AVX2 matrix-vector kernels
/// (those `gemv_impl` takes in these builds, in its order: the same bits).
///
/// # Safety
/// AVX2 (and FMA for the fused build); the shapes of [`riccati_rollout_step`].
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn rollout_avx_sized<M: MulAdd>(
    nx: usize,
    nu: usize,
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
    use super::gemv_avx::gemv_n;
    du.copy_from_slice(feedforward);
    if nu > 0 {
        gemv_n::<M>(du, 1.0, gain, nu, nx, dx);
    }
    lambda.copy_from_slice(gradient);
    gemv_n::<M>(lambda, 1.0, hessian, nx, nx, dx);
    dx_next.copy_from_slice(offset);
    gemv_n::<M>(dx_next, 1.0, a, nx, nx, dx);
    if nu > 0 {
        gemv_n::<M>(dx_next, 1.0, b, nx, nu, du);
    }
}
