//! Automatic derivatives through `num-dual`: the user writes a function once, generic over
//! [`Scalar`], and [`AutoDiff`] turns it into a solver-facing term with exact Jacobians and
//! Hessians.
//!
//! Derivatives are taken in chunks of directions with stack-allocated dual numbers: [`Jet`]
//! ([`JACOBIAN_CHUNK`] directions) for Jacobians, [`WideJet`] ([`JACOBIAN_CHUNK_WIDE`]) for
//! Jacobians of more inputs, [`SymJet`] and [`HyperJet`] ([`HESSIAN_CHUNK`] x
//! [`HESSIAN_CHUNK`]) for Hessian blocks. A Jacobian of up to [`JACOBIAN_CHUNK_WIDE`] inputs
//! costs one evaluation of the function, and nothing is allocated per call: every buffer of
//! dual numbers lives in an [`AdScratch`] made at set-up.

use nalgebra::DMatrix;
use num_dual::DualNum;

/// The scalar type a user function is generic over: `f64` itself or one of `num-dual`'s dual
/// numbers over `f64`.
///
/// Write arithmetic with `f64` data as `x * 2.0` (not `2.0 * x`), lift a constant with
/// `D::from(c)`, and read a value with `x.re()`.
pub trait Scalar: DualNum<Primitive = f64> + Copy + Send + Sync + 'static {}
impl<T: DualNum<Primitive = f64> + Copy + Send + Sync + 'static> Scalar for T {}

/// Directions of each side of a Hessian block: a [`SymJet`]'s on the diagonal, a
/// [`HyperJet`]'s off it. Six (session 13, with [`SymJet`] on the diagonal: the planner's
/// objective-exact iteration took 10.65 M instructions at 6, 11.06 M at 4, 10.77 M at 12 and
/// 12.64 M at 3; docs/performance.md).
pub const HESSIAN_CHUNK: usize = 6;

/// First-derivative directions carried by one [`Jet`]: twelve, so that a stage of 8 states and
/// 4 inputs takes one pass (the real parts and elementary functions computed once; with inline
/// derivatives, a wider jet costs only its extra lanes: docs/performance.md, session 11).
pub const JACOBIAN_CHUNK: usize = 12;

/// Dual number carrying [`JACOBIAN_CHUNK`] first-derivative directions (inline, without
/// `num-dual`'s optional derivative part: [`crate::jet`]).
pub type Jet = crate::jet::Jet<JACOBIAN_CHUNK>;
/// Directions of the wider jet that functions of more than [`JACOBIAN_CHUNK`] inputs take:
/// twenty (five AVX2 registers), so a stage of up to twenty states and inputs (the team of
/// four's 10 + 8) takes one pass instead of two, and larger ones fewer passes. A lane's
/// derivative is computed by the same operations whatever the width, so the results are
/// bitwise those of the narrower passes (docs/performance.md, session 19).
pub const JACOBIAN_CHUNK_WIDE: usize = 20;
/// Dual number carrying [`JACOBIAN_CHUNK_WIDE`] first-derivative directions.
pub type WideJet = crate::jet::Jet<JACOBIAN_CHUNK_WIDE>;
/// Hyper-dual number carrying a `HESSIAN_CHUNK x HESSIAN_CHUNK` block of second derivatives.
pub type HyperJet = crate::hyperjet::HyperJet<HESSIAN_CHUNK, HESSIAN_CHUNK>;
/// Second-order jet in `HESSIAN_CHUNK` directions with its symmetric block of second
/// derivatives stored once: the diagonal blocks of a chunked Hessian.
pub type SymJet = crate::symjet::SymJet<HESSIAN_CHUNK, { HESSIAN_CHUNK * (HESSIAN_CHUNK + 1) / 2 }>;

/// Buffers of dual numbers (and plain reals) used by automatic differentiation.
///
/// The solver makes one per node at set-up, sized by [`AdScratch::for_sizes`], so evaluating a
/// term never allocates. A term that needs more grows the buffer once (it never shrinks).
#[derive(Debug, Clone, Default)]
pub struct AdScratch {
    jets: Vec<Jet>,
    /// The unit seeds `e_0..e_{JACOBIAN_CHUNK - 1}` of a single-pass Jacobian: only their real
    /// parts change from call to call, so their derivative parts are written once.
    seeds: Vec<Jet>,
    /// The wide jets, and their unit seeds, for functions of more than [`JACOBIAN_CHUNK`]
    /// inputs (empty until one is differentiated).
    wide: Vec<WideJet>,
    wide_seeds: Vec<WideJet>,
    hyper: Vec<HyperJet>,
    sym: Vec<SymJet>,
    reals: Vec<f64>,
}

impl AdScratch {
    /// Scratch for functions of at most `n_in` inputs, `n_out` outputs and `n_tmp`
    /// temporaries.
    pub fn for_sizes(n_in: usize, n_out: usize, n_tmp: usize) -> Self {
        let len = n_in + n_out + n_tmp;
        Self {
            jets: vec![Jet::from(0.0); len],
            seeds: unit_seeds(),
            wide: if n_in > JACOBIAN_CHUNK {
                vec![WideJet::from(0.0); len]
            } else {
                Vec::new()
            },
            wide_seeds: if n_in > JACOBIAN_CHUNK {
                unit_seeds()
            } else {
                Vec::new()
            },
            hyper: vec![HyperJet::from(0.0); len],
            sym: vec![SymJet::from(0.0); len],
            reals: vec![0.0; len],
        }
    }

    fn jets(&mut self, len: usize) -> &mut [Jet] {
        if self.jets.len() < len {
            self.jets.resize(len, Jet::from(0.0));
        }
        &mut self.jets[..len]
    }

    /// The unit seeds of `n <= JACOBIAN_CHUNK` inputs (derivative `i` of input `i`, the real
    /// parts left to the caller) and `len` further jets.
    fn seeds_and_jets(&mut self, n: usize, len: usize) -> (&mut [Jet], &mut [Jet]) {
        seeds_and_buffer(&mut self.seeds, &mut self.jets, n, len)
    }

    /// As [`AdScratch::seeds_and_jets`] for wide jets (`n <= JACOBIAN_CHUNK_WIDE`).
    fn wide_seeds_and_jets(&mut self, n: usize, len: usize) -> (&mut [WideJet], &mut [WideJet]) {
        seeds_and_buffer(&mut self.wide_seeds, &mut self.wide, n, len)
    }

    /// The temporaries (`t` of them after `m` outputs) of the last Jacobian pass this scratch
    /// ran for a function of `n` inputs: narrow jets for one narrow pass, wide jets for one
    /// wide pass or the last of several (whose derivative lanes are that pass's directions
    /// only), nothing without inputs.
    pub(crate) fn last_pass_temporaries(
        &self,
        n: usize,
        m: usize,
        t: usize,
    ) -> PassTemporaries<'_> {
        if n == 0 {
            PassTemporaries::None
        } else if n <= JACOBIAN_CHUNK {
            PassTemporaries::Narrow(&self.jets[m..m + t])
        } else if n <= JACOBIAN_CHUNK_WIDE {
            PassTemporaries::Wide(&self.wide[m..m + t])
        } else {
            PassTemporaries::Wide(&self.wide[n + m..n + m + t])
        }
    }

    fn wide(&mut self, len: usize) -> &mut [WideJet] {
        if self.wide.len() < len {
            self.wide.resize(len, WideJet::from(0.0));
        }
        &mut self.wide[..len]
    }

    fn hyper(&mut self, len: usize) -> &mut [HyperJet] {
        if self.hyper.len() < len {
            self.hyper.resize(len, HyperJet::from(0.0));
        }
        &mut self.hyper[..len]
    }

    fn sym(&mut self, len: usize) -> &mut [SymJet] {
        if self.sym.len() < len {
            self.sym.resize(len, SymJet::from(0.0));
        }
        &mut self.sym[..len]
    }

    /// A slice of `len` reals, for temporaries of an `f64` evaluation.
    pub fn reals(&mut self, len: usize) -> &mut [f64] {
        if self.reals.len() < len {
            self.reals.resize(len, 0.0);
        }
        &mut self.reals[..len]
    }
}

/// `e_0..e_{N - 1}` as jets of real part zero.
fn unit_seeds<const N: usize>() -> Vec<crate::jet::Jet<N>> {
    (0..N)
        .map(|i| crate::jet::Jet::from(0.0).derivative(i))
        .collect()
}

/// The first `n` unit seeds (made on first use) and `len` jets of `buf` (grown on first use).
fn seeds_and_buffer<'a, const N: usize>(
    seeds: &'a mut Vec<crate::jet::Jet<N>>,
    buf: &'a mut Vec<crate::jet::Jet<N>>,
    n: usize,
    len: usize,
) -> (&'a mut [crate::jet::Jet<N>], &'a mut [crate::jet::Jet<N>]) {
    debug_assert!(n <= N);
    if seeds.len() < N {
        *seeds = unit_seeds();
    }
    if buf.len() < len {
        buf.resize(len, crate::jet::Jet::from(0.0));
    }
    (&mut seeds[..n], &mut buf[..len])
}

/// A vector function `out = g(x, u)` written once for any [`Scalar`]: the shape every
/// automatic derivative in this crate is taken of.
///
/// `z = [x; u]` arrives as one slice; `tmp` is a buffer of `n_tmp()` scalars of the same type
/// for intermediate values (an integrator's stages), so that generic code needs no
/// allocation.
pub trait VectorFn {
    /// Length of `x` (the first part of `z`).
    fn nx(&self) -> usize;
    /// Length of `u` (the second part of `z`).
    fn nu(&self) -> usize;
    /// Length of `out`.
    fn n_out(&self) -> usize;
    /// Length of `tmp`.
    fn n_tmp(&self) -> usize {
        0
    }
    /// Evaluates `out = g(z)`.
    fn eval<D: Scalar>(&self, z: &[D], out: &mut [D], tmp: &mut [D]);
}

#[inline]
fn input(x: &[f64], u: &[f64], i: usize) -> f64 {
    if i < x.len() {
        x[i]
    } else {
        u[i - x.len()]
    }
}

/// Evaluates `g` at `(x, u)` in jets: one pass of [`Jet`]s for at most [`JACOBIAN_CHUNK`]
/// inputs, else [`WideJet`]s, [`JACOBIAN_CHUNK_WIDE`] directions a pass. Writes `value` from
/// the first pass and hands every pass's outputs to `take`, whose dual parts hold the
/// derivatives along directions `start..start + width` of `[x; u]`.
#[inline(always)]
fn jacobian_passes<G: VectorFn, T: TakeJets>(
    g: &G,
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    scratch: &mut AdScratch,
    take: &mut T,
) {
    let (nx, nu, m, t) = (g.nx(), g.nu(), g.n_out(), g.n_tmp());
    let n = nx + nu;
    debug_assert_eq!((x.len(), u.len(), value.len()), (nx, nu, m));
    if n == 0 {
        let buf = scratch.jets(m + t);
        let (out, tmp) = buf.split_at_mut(m);
        g.eval(&[] as &[Jet], out, tmp);
        for (v, o) in value.iter_mut().zip(out.iter()) {
            *v = o.re;
        }
        return;
    }
    if n <= JACOBIAN_CHUNK {
        // One pass: the seeds keep their derivative parts between calls (writing them was 3 %
        // of the planner's Gauss-Newton iteration).
        let (zd, rest) = scratch.seeds_and_jets(n, m + t);
        one_pass(g, x, u, value, zd, rest, m, take);
        return;
    }
    if n <= JACOBIAN_CHUNK_WIDE {
        let (zd, rest) = scratch.wide_seeds_and_jets(n, m + t);
        one_pass(g, x, u, value, zd, rest, m, take);
        return;
    }
    let buf = scratch.wide(n + m + t);
    let (zd, rest) = buf.split_at_mut(n);
    let (out, tmp) = rest.split_at_mut(m);
    let mut start = 0;
    while start < n {
        let width = JACOBIAN_CHUNK_WIDE.min(n - start);
        for (i, zi) in zd.iter_mut().enumerate() {
            let v = WideJet::from(input(x, u, i));
            *zi = if i >= start && i < start + width {
                v.derivative(i - start)
            } else {
                v
            };
        }
        g.eval(zd, out, tmp);
        if start == 0 {
            for (v, o) in value.iter_mut().zip(out.iter()) {
                *v = o.re;
            }
        }
        take.take(start, width, out);
        start += width;
    }
}

/// One pass over all `n` inputs with the unit seeds `zd` (their real parts set here).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn one_pass<G: VectorFn, T: TakeJets, const N: usize>(
    g: &G,
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    zd: &mut [crate::jet::Jet<N>],
    rest: &mut [crate::jet::Jet<N>],
    m: usize,
    take: &mut T,
) {
    let (out, tmp) = rest.split_at_mut(m);
    for (i, zi) in zd.iter_mut().enumerate() {
        zi.re = input(x, u, i);
    }
    g.eval(zd, out, tmp);
    for (v, o) in value.iter_mut().zip(out.iter()) {
        *v = o.re;
    }
    take.take(0, zd.len(), out);
}

/// [`AdScratch::last_pass_temporaries`].
pub(crate) enum PassTemporaries<'a> {
    None,
    Narrow(&'a [Jet]),
    Wide(&'a [WideJet]),
}

/// What a Jacobian pass does with its outputs, for jets of any width.
trait TakeJets {
    /// `out`'s dual parts hold the derivatives along directions `start..start + width`.
    fn take<const N: usize>(&mut self, start: usize, width: usize, out: &[crate::jet::Jet<N>]);
}

/// Writes the passes into the column-major Jacobians `jx`, `ju` (`m` rows).
struct IntoColumns<'a> {
    nx: usize,
    m: usize,
    jxs: &'a mut [f64],
    jus: &'a mut [f64],
}

impl TakeJets for IntoColumns<'_> {
    #[inline(always)]
    fn take<const N: usize>(&mut self, start: usize, width: usize, out: &[crate::jet::Jet<N>]) {
        let (nx, m) = (self.nx, self.m);
        // Directions `start..start + width`: the columns of `jx` below `nx`, of `ju` above.
        let in_x = nx.saturating_sub(start).min(width);
        for l in 0..in_x {
            let col = &mut self.jxs[(start + l) * m..(start + l + 1) * m];
            for (c, o) in col.iter_mut().zip(out.iter()) {
                *c = o.eps[l];
            }
        }
        for l in in_x..width {
            let cu = start + l - nx;
            let col = &mut self.jus[cu * m..(cu + 1) * m];
            for (c, o) in col.iter_mut().zip(out.iter()) {
                *c = o.eps[l];
            }
        }
    }
}

/// Writes the passes into the row-major rows `[dg_i/dx, dg_i/du]` (`n` entries each).
struct IntoRows<'a> {
    n: usize,
    rows: &'a mut [f64],
}

impl TakeJets for IntoRows<'_> {
    #[inline(always)]
    fn take<const N: usize>(&mut self, start: usize, width: usize, out: &[crate::jet::Jet<N>]) {
        if start == 0 && width == N && self.n == N {
            // Every direction in one pass of full width (the planner's 8 + 4): whole-array
            // copies, which compile to vector moves instead of a `memcpy` call a row.
            for (row, o) in self.rows.chunks_exact_mut(N).zip(out.iter()) {
                let row: &mut [f64; N] = row.try_into().unwrap();
                *row = o.eps;
            }
            return;
        }
        for (row, o) in self.rows.chunks_exact_mut(self.n).zip(out.iter()) {
            row[start..start + width].copy_from_slice(&o.eps[..width]);
        }
    }
}

/// Value and Jacobian of `g` at `(x, u)`: `value = g`, `jx = dg/dx`, `ju = dg/du`.
///
/// Costs one evaluation of `g` in [`Jet`] arithmetic for at most [`JACOBIAN_CHUNK`] inputs,
/// else `ceil((nx + nu) / JACOBIAN_CHUNK_WIDE)` in [`WideJet`] arithmetic.
pub fn jacobian<G: VectorFn>(
    g: &G,
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    jx: &mut DMatrix<f64>,
    ju: &mut DMatrix<f64>,
    scratch: &mut AdScratch,
) {
    let (nx, m) = (g.nx(), g.n_out());
    debug_assert_eq!((jx.shape(), ju.shape()), ((m, nx), (m, g.nu())));
    let mut take = IntoColumns {
        nx,
        m,
        jxs: jx.as_mut_slice(),
        jus: ju.as_mut_slice(),
    };
    jacobian_passes(g, x, u, value, scratch, &mut take);
}

/// As [`jacobian`], with the derivatives by rows: row `i` of `rows` (`m x (nx + nu)`,
/// row-major) receives `[dg_i/dx, dg_i/du]`, each pass's directions copied from one output's
/// dual part as it stands (the same numbers as [`jacobian`]'s).
pub fn jacobian_rows<G: VectorFn>(
    g: &G,
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    rows: &mut [f64],
    scratch: &mut AdScratch,
) {
    let n = g.nx() + g.nu();
    debug_assert_eq!(rows.len(), g.n_out() * n);
    jacobian_passes(g, x, u, value, scratch, &mut IntoRows { n, rows });
}

/// Where [`weighted_hessian`] writes: gradient and Hessian blocks of a scalar of `(x, u)`.
pub struct SecondOrderOut<'a> {
    /// Value.
    pub value: &'a mut f64,
    /// Gradient with respect to `x` (skipped when `None`).
    pub gx: Option<&'a mut [f64]>,
    /// Gradient with respect to `u` (skipped when `None`).
    pub gu: Option<&'a mut [f64]>,
    /// `d2/dx2`.
    pub hxx: &'a mut DMatrix<f64>,
    /// `d2/du dx` (`nu x nx`).
    pub hux: &'a mut DMatrix<f64>,
    /// `d2/du2`.
    pub huu: &'a mut DMatrix<f64>,
}

/// Value, gradient and Hessian of the weighted sum `s(x, u) = sum_j w_j g_j(x, u)`.
///
/// This is how the Hessian of a scalar cost (`w = [1]`), of a penalty's curvature term
/// (`w = P'(h)`) or of the dynamics' Lagrangian term (`w = lambda`) is taken. Costs
/// `nc (nc + 1) / 2` evaluations with `nc = ceil((nx + nu) / HESSIAN_CHUNK)`: the `nc` diagonal
/// blocks in [`SymJet`] arithmetic (each symmetric block stored once), the others in
/// [`HyperJet`] arithmetic.
pub fn weighted_hessian<G: VectorFn>(
    g: &G,
    x: &[f64],
    u: &[f64],
    w: &[f64],
    mut out: SecondOrderOut<'_>,
    scratch: &mut AdScratch,
) {
    let n = g.nx() + g.nu();
    if n == 0 {
        let (m, t) = (g.n_out(), g.n_tmp());
        let buf = scratch.hyper(m + t);
        let (vals, tmp) = buf.split_at_mut(m);
        g.eval(&[], vals, tmp);
        *out.value = weighted_sum(vals, w).re;
        return;
    }
    // Every diagonal block first, then every off-diagonal one: each pass writes its own
    // entries, so the order changes no number, and the passes of one scalar type run back to
    // back with their code still in the instruction cache (the two types' code of a large
    // term does not fit in it together: B1's objective-exact iteration missed it 70 000
    // times with the blocks in row order, session 33).
    for block in 0..hessian_blocks(n) {
        weighted_hessian_block(g, x, u, w, block, &mut out, scratch);
    }
}

/// The number of blocks [`weighted_hessian`] takes a Hessian of `n` variables in:
/// `nc (nc + 1) / 2` with `nc = ceil(n / HESSIAN_CHUNK)` (0 without variables).
pub fn hessian_blocks(n: usize) -> usize {
    let nc = n.div_ceil(HESSIAN_CHUNK);
    nc * (nc + 1) / 2
}

/// Block `block` (`< hessian_blocks(nx + nu)`) of [`weighted_hessian`]: the diagonal blocks
/// come first (`block < nc`, in symmetric jets; block 0 also writes the value, and each
/// diagonal block its share of the gradient), then the off-diagonal ones row by row (in
/// hyper-dual numbers). Each block writes only its own entries of `out` (both triangles), so
/// the blocks may run in any order, each over many points before the next (the solver runs
/// each block of a term over a horizon's stages: one scalar type's code in the instruction
/// cache at a time), and together they write what [`weighted_hessian`] writes.
pub fn weighted_hessian_block<G: VectorFn>(
    g: &G,
    x: &[f64],
    u: &[f64],
    w: &[f64],
    block: usize,
    out: &mut SecondOrderOut<'_>,
    scratch: &mut AdScratch,
) {
    let (nx, nu, m, t) = (g.nx(), g.nu(), g.n_out(), g.n_tmp());
    let n = nx + nu;
    debug_assert_eq!((x.len(), u.len(), w.len()), (nx, nu, m));
    debug_assert!(
        block < hessian_blocks(n),
        "block {block} of {}",
        hessian_blocks(n)
    );
    let SecondOrderOut {
        value,
        gx,
        gu,
        hxx,
        hux,
        huu,
    } = out;
    debug_assert_eq!(hxx.shape(), (nx, nx));
    debug_assert_eq!(hux.shape(), (nu, nx));
    debug_assert_eq!(huu.shape(), (nu, nu));
    // Column-major slices: entry (i, j) of an `r`-row block at `i + r j`.
    let (hxx, hux, huu) = (hxx.as_mut_slice(), hux.as_mut_slice(), huu.as_mut_slice());
    let mut put = |r: usize, c: usize, h: f64| {
        // r, c index z = [x; u]; store both (r, c) and (c, r) in the right block.
        match (r < nx, c < nx) {
            (true, true) => {
                hxx[r + nx * c] = h;
                hxx[c + nx * r] = h;
            }
            (false, true) => hux[(r - nx) + nu * c] = h,
            (true, false) => hux[(c - nx) + nu * r] = h,
            (false, false) => {
                huu[(r - nx) + nu * (c - nx)] = h;
                huu[(c - nx) + nu * (r - nx)] = h;
            }
        }
    };
    let nc = n.div_ceil(HESSIAN_CHUNK);
    if block < nc {
        // The diagonal block (a, a) in symmetric jets: value, gradient and upper triangle.
        let a = block * HESSIAN_CHUNK;
        let wa = HESSIAN_CHUNK.min(n - a);
        let buf = scratch.sym(n + m + t);
        let (zd, rest) = buf.split_at_mut(n);
        let (vals, tmp) = rest.split_at_mut(m);
        for (i, zi) in zd.iter_mut().enumerate() {
            let mut v = SymJet::from(input(x, u, i));
            if i >= a && i < a + wa {
                v = v.derivative(i - a);
            }
            *zi = v;
        }
        g.eval(zd, vals, tmp);
        let s = weighted_sum(vals, w);
        if a == 0 {
            **value = s.re;
        }
        for l in 0..wa {
            let d = s.eps[l];
            if a + l < nx {
                if let Some(gx) = gx.as_deref_mut() {
                    gx[a + l] = d;
                }
            } else if let Some(gu) = gu.as_deref_mut() {
                gu[a + l - nx] = d;
            }
        }
        for p in 0..wa {
            for q in p..wa {
                put(a + p, a + q, s.second(p, q));
            }
        }
        return;
    }
    // The off-diagonal block number `block - nc` in row order: (a, b), b > a.
    let mut k = block - nc;
    let mut ai = 0;
    while k >= nc - 1 - ai {
        k -= nc - 1 - ai;
        ai += 1;
    }
    let bi = ai + 1 + k;
    let (a, b) = (ai * HESSIAN_CHUNK, bi * HESSIAN_CHUNK);
    let (wa, wb) = (HESSIAN_CHUNK.min(n - a), HESSIAN_CHUNK.min(n - b));
    let buf = scratch.hyper(n + m + t);
    let (zd, rest) = buf.split_at_mut(n);
    let (vals, tmp) = rest.split_at_mut(m);
    for (i, zi) in zd.iter_mut().enumerate() {
        let mut v = HyperJet::from(input(x, u, i));
        if i >= a && i < a + wa {
            v = v.derivative1(i - a);
        }
        if i >= b && i < b + wb {
            v = v.derivative2(i - b);
        }
        *zi = v;
    }
    g.eval(zd, vals, tmp);
    let s = weighted_sum(vals, w);
    for p in 0..wa {
        for q in 0..wb {
            put(a + p, b + q, s.eps1eps2[p][q]);
        }
    }
}

/// `sum_j w_j vals_j`, skipping zero weights.
#[inline]
fn weighted_sum<D: Scalar>(vals: &[D], w: &[f64]) -> D {
    let mut s = D::from(0.0);
    for (o, wj) in vals.iter().zip(w) {
        if *wj != 0.0 {
            s += *o * *wj;
        }
    }
    s
}

/// Wraps a user function written once over [`Scalar`] (a [`crate::DynamicsFn`],
/// [`crate::CostFn`] or [`crate::ConstraintFn`]) into the solver-facing term
/// ([`crate::Dynamics`], [`crate::Cost`], [`crate::Constraint`]) with exact automatic
/// derivatives.
///
/// # Examples
/// ```
/// use ocp_core::{AutoDiff, CostFn, Cost, CostApprox, Scalar, StageContext, AdScratch};
/// struct Bowl;
/// impl CostFn for Bowl {
///     fn nx(&self) -> usize { 1 }
///     fn nu(&self) -> usize { 1 }
///     fn cost<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D]) -> D {
///         x[0] * x[0] * u[0]
///     }
/// }
/// let term = AutoDiff(Bowl);
/// let mut out = CostApprox::zeros(1, 1);
/// let mut scratch = AdScratch::for_sizes(2, 1, 0);
/// term.quadratic_approximation(&StageContext::at_time(0.0), &[3.0], &[2.0], &mut out, &mut scratch);
/// assert_eq!(out.value, 18.0);
/// assert_eq!(out.dfdx[0], 12.0); // 2 x u
/// assert_eq!(out.dfdux[(0, 0)], 6.0); // 2 x
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct AutoDiff<T>(pub T);

/// Extracts the value of a scalar for diagnostics in generic code.
#[inline]
pub fn real<D: Scalar>(x: D) -> f64 {
    x.re()
}
