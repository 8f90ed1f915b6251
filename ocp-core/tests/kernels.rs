//! Every build of the dense kernels (portable; wide and fused where the CPU has AVX2 and FMA)
//! against nalgebra's products and solves, on every tile shape and remainder, and the wide
//! build bitwise equal to the portable one.
//!
//! A test binary of its own: switching the kernels is process-wide.
use nalgebra::{DMatrix, DVector};
use ocp_core::linalg::{
    active_kernels, cholesky_in_place, cholesky_solve_in_place, cholesky_solve_matrix_in_place,
    gemm, gemv, riccati_rollout_step, riccati_step, schur_update_t, set_kernels, Kernels,
    NotPositiveDefinite, Op, Regularization, RiccatiPolicy, RiccatiScratch, RiccatiStage,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::sync::Mutex;

/// The tests switch the process-wide kernels: one at a time.
static KERNELS: Mutex<()> = Mutex::new(());

fn random(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

fn spd(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let m = random(rng, n, n);
    &m * m.transpose() + DMatrix::identity(n, n) * 0.5
}

/// Every kernel on shapes covering full 8 x 4 and 4 x 4 tiles, each row and column
/// remainder, and inner dimensions longer than the transposed packing stretch (64).
fn check_every_kernel(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let dims = [1usize, 2, 3, 4, 5, 7, 8, 9, 12, 13, 16, 17];
    for &m in &dims {
        for &n in &dims {
            for &k in &[1usize, 3, 8, 15, 70] {
                for (oa, ob) in [
                    (Op::N, Op::N),
                    (Op::T, Op::N),
                    (Op::N, Op::T),
                    (Op::T, Op::T),
                ] {
                    let a = if oa == Op::N {
                        random(&mut rng, m, k)
                    } else {
                        random(&mut rng, k, m)
                    };
                    let b = if ob == Op::N {
                        random(&mut rng, k, n)
                    } else {
                        random(&mut rng, n, k)
                    };
                    let aa = if oa == Op::N {
                        a.clone()
                    } else {
                        a.transpose()
                    };
                    let bb = if ob == Op::N {
                        b.clone()
                    } else {
                        b.transpose()
                    };
                    let c0 = random(&mut rng, m, n);
                    let expected = &c0 * 0.5 - &aa * &bb * 1.5;
                    let mut c = c0.clone();
                    gemm(&mut c, -1.5, &a, oa, &b, ob, 0.5);
                    let err = (&c - &expected).abs().max();
                    assert!(
                        err < 1e-12 * k as f64,
                        "gemm {m}x{n}x{k} {oa:?}{ob:?}: {err:e}"
                    );
                }
            }
            // gemv both ways, m x n matrix
            let a = random(&mut rng, m, n);
            let xn = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
            let xm = DVector::from_fn(m, |_, _| rng.random_range(-1.0..1.0));
            let y0 = DVector::from_fn(m, |_, _| rng.random_range(-1.0..1.0));
            let mut y = y0.clone();
            gemv(y.as_mut_slice(), 2.0, &a, Op::N, xn.as_slice(), -0.5);
            let e = (&y - (&y0 * -0.5 + &a * &xn * 2.0)).abs().max();
            assert!(e < 1e-13 * n as f64, "gemv N {m}x{n}: {e:e}");
            let z0 = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
            let mut z = z0.clone();
            gemv(z.as_mut_slice(), -1.0, &a, Op::T, xm.as_slice(), 1.0);
            let e = (&z - (&z0 - a.transpose() * &xm)).abs().max();
            assert!(e < 1e-13 * m as f64, "gemv T {m}x{n}: {e:e}");
        }
    }
    for &nu in &[1usize, 2, 3, 4, 5, 6, 8, 12, 13, 70] {
        let quu = spd(&mut rng, nu);
        let mut l = quu.clone();
        cholesky_in_place(&mut l).unwrap();
        let ll = l.lower_triangle();
        assert!(
            (&ll * ll.transpose() - &quu).abs().max() < 1e-12,
            "cholesky {nu}"
        );
        let b = DVector::from_fn(nu, |_, _| rng.random_range(-1.0..1.0));
        let mut x = b.clone();
        cholesky_solve_in_place(&l, x.as_mut_slice());
        assert!((&quu * &x - &b).abs().max() < 1e-10, "solve {nu}");
        let bm = random(&mut rng, nu, 5);
        let mut xm = bm.clone();
        cholesky_solve_matrix_in_place(&l, &mut xm);
        assert!((&quu * &xm - &bm).abs().max() < 1e-10, "matrix solve {nu}");
        for &nx in &[1usize, 4, 7, 8, 12, 15] {
            let qux = random(&mut rng, nu, nx);
            let p0 = random(&mut rng, nx, nx);
            let p0 = &p0 + p0.transpose();
            let inv = quu.clone().try_inverse().unwrap();
            let k_expected = -&inv * &qux;
            let p_expected = &p0 + qux.transpose() * &k_expected;
            let mut kt = DMatrix::zeros(nx, nu);
            let mut p = p0.clone();
            schur_update_t(&l, &qux.transpose(), &mut kt, &mut p);
            assert!(
                (kt.transpose() - &k_expected).abs().max() < 1e-10,
                "schur K {nu} {nx}"
            );
            assert!((&p - &p_expected).abs().max() < 1e-10, "schur P {nu} {nx}");
            assert_eq!(p, p.transpose(), "schur P exactly symmetric {nu} {nx}");
        }
    }
}

/// A random LQ stage `(A, B, b, Q, S, R, q, r)` with a convex input block, and a next value
/// function `(P', p')`.
struct Step {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    bv: DVector<f64>,
    q: DMatrix<f64>,
    s: DMatrix<f64>,
    r: DMatrix<f64>,
    qv: DVector<f64>,
    rv: DVector<f64>,
    p1: DMatrix<f64>,
    p1v: DVector<f64>,
}

/// `riccati_rollout_step` into fresh vectors: `(du, lambda, dx')`.
#[allow(clippy::too_many_arguments)]
fn rollout(
    k: &DMatrix<f64>,
    kv: &DVector<f64>,
    p: &DMatrix<f64>,
    pv: &DVector<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    offset: &DVector<f64>,
    dx: &DVector<f64>,
) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    let (nx, nu) = (a.nrows(), b.ncols());
    let (mut du, mut lambda, mut next) =
        (DVector::zeros(nu), DVector::zeros(nx), DVector::zeros(nx));
    riccati_rollout_step(
        k,
        kv.as_slice(),
        p,
        pv.as_slice(),
        a,
        b,
        offset.as_slice(),
        dx.as_slice(),
        du.as_mut_slice(),
        lambda.as_mut_slice(),
        next.as_mut_slice(),
    );
    (du, lambda, next)
}

impl Step {
    fn random(rng: &mut StdRng, nx: usize, nu: usize) -> Self {
        let mut rv = |n| DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
        let (bv, qv, rvec, p1v) = (rv(nx), rv(nx), rv(nu), rv(nx));
        Self {
            a: random(rng, nx, nx),
            b: random(rng, nx, nu),
            bv,
            q: spd(rng, nx),
            s: random(rng, nu, nx) * 0.3,
            r: spd(rng, nu),
            qv,
            rv: rvec,
            p1: spd(rng, nx),
            p1v,
        }
    }

    /// `riccati_step` on this stage: `(P, p, K, k)` or the error, and the regularisations.
    #[allow(clippy::type_complexity)]
    fn run(
        &self,
        reg: Regularization,
    ) -> Result<(DMatrix<f64>, DVector<f64>, DMatrix<f64>, DVector<f64>, u32), NotPositiveDefinite>
    {
        let (nx, nu) = (self.a.nrows(), self.b.ncols());
        self.run_with(reg, RiccatiScratch::new(nx, nu))
    }

    /// [`Step::run`] with the given scratch.
    #[allow(clippy::type_complexity)]
    fn run_with(
        &self,
        reg: Regularization,
        scratch: RiccatiScratch,
    ) -> Result<(DMatrix<f64>, DVector<f64>, DMatrix<f64>, DVector<f64>, u32), NotPositiveDefinite>
    {
        self.run_with_factor(reg, scratch, None)
    }

    /// [`Step::run_with`], asking for `Quu`'s factor into `factor`.
    #[allow(clippy::type_complexity)]
    fn run_with_factor(
        &self,
        reg: Regularization,
        mut scratch: RiccatiScratch,
        factor: Option<&mut DMatrix<f64>>,
    ) -> Result<(DMatrix<f64>, DVector<f64>, DMatrix<f64>, DVector<f64>, u32), NotPositiveDefinite>
    {
        let (nx, nu) = (self.a.nrows(), self.b.ncols());
        let mut p = DMatrix::from_element(nx, nx, f64::NAN);
        let mut pv = DVector::from_element(nx, f64::NAN);
        let mut k = DMatrix::from_element(nu, nx, f64::NAN);
        let mut kv = DVector::from_element(nu, f64::NAN);
        let stage = RiccatiStage {
            A: &self.a,
            B: &self.b,
            b: self.bv.as_slice(),
            Q: &self.q,
            S: &self.s,
            R: &self.r,
            q: self.qv.as_slice(),
            r: self.rv.as_slice(),
        };
        let out = RiccatiPolicy {
            P: &mut p,
            p: pv.as_mut_slice(),
            K: &mut k,
            k: kv.as_mut_slice(),
            factor,
        };
        let tries = riccati_step(stage, &self.p1, self.p1v.as_slice(), reg, &mut scratch, out)?;
        Ok((p, pv, k, kv, tries))
    }

    /// The textbook step with nalgebra, `mu I` added to `Quu`.
    fn reference(&self, mu: f64) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>, DVector<f64>) {
        let (a, b, p1) = (&self.a, &self.b, &self.p1);
        let nu = b.ncols();
        let pb = &self.p1v + p1 * &self.bv;
        let quu = &self.r + b.transpose() * p1 * b + DMatrix::identity(nu, nu) * mu;
        let qux = &self.s + b.transpose() * p1 * a;
        let qxx = &self.q + a.transpose() * p1 * a;
        let qu = &self.rv + b.transpose() * &pb;
        let qx = &self.qv + a.transpose() * &pb;
        let inv = quu.try_inverse().expect("invertible");
        let k = -(&inv * &qux);
        let kv = -(&inv * &qu);
        let p = &qxx + qux.transpose() * &k;
        let pv = &qx + qux.transpose() * &kv;
        (p, pv, k, kv)
    }
}

fn close(what: &str, got: &DMatrix<f64>, want: &DMatrix<f64>, tol: f64) {
    let scale = want.amax().max(1.0);
    let err = (got - want).amax() / scale;
    assert!(err < tol, "{what}: relative error {err:e}\n{got}\n{want}");
}

const REG: Regularization = Regularization {
    first: 1e-9,
    max_tries: 12,
};

/// `riccati_step` against the textbook recursion on every tile shape and remainder (no
/// inputs, one input, more inputs than states), then its regularisation and its failure.
fn check_riccati_step(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    for &(nx, nu) in &[
        (8, 4),
        (1, 1),
        (3, 5),
        (13, 6),
        (6, 0),
        (17, 9),
        (4, 12),
        (0, 3),
        (0, 6),
    ] {
        let st = Step::random(&mut rng, nx, nu);
        let (p, pv, k, kv, tries) = st.run(REG).unwrap();
        assert_eq!(
            tries, 0,
            "{nx} x {nu}: a convex stage needs no regularisation"
        );
        let (rp, rpv, rk, rkv) = st.reference(0.0);
        close(&format!("P {nx}x{nu}"), &p, &rp, 1e-10);
        assert_eq!(p, p.transpose(), "P exactly symmetric");
        close(&format!("K {nx}x{nu}"), &k, &rk, 1e-10);
        close(
            &format!("p {nx}x{nu}"),
            &DMatrix::from_column_slice(nx, 1, pv.as_slice()),
            &DMatrix::from_column_slice(nx, 1, rpv.as_slice()),
            1e-10,
        );
        close(
            &format!("k {nx}x{nu}"),
            &DMatrix::from_column_slice(nu, 1, kv.as_slice()),
            &DMatrix::from_column_slice(nu, 1, rkv.as_slice()),
            1e-10,
        );
    }
    // The forward pass of one node from the step's policy.
    for &(nx, nu) in &[(8, 4), (5, 0), (3, 7)] {
        let st = Step::random(&mut rng, nx, nu);
        let (p, pv, k, kv, _) = st.run(REG).unwrap();
        let dx = DVector::from_fn(nx, |_, _| rng.random_range(-1.0..1.0));
        let (du, lambda, next) = rollout(&k, &kv, &p, &pv, &st.a, &st.b, &st.bv, &dx);
        let want_du = &k * &dx + &kv;
        let want_next = &st.a * &dx + &st.b * &want_du + &st.bv;
        let as_m = |v: &DVector<f64>| DMatrix::from_column_slice(v.len(), 1, v.as_slice());
        close("du", &as_m(&du), &as_m(&want_du), 1e-13);
        close("lambda", &as_m(&lambda), &as_m(&(&p * &dx + &pv)), 1e-13);
        close("next", &as_m(&next), &as_m(&want_next), 1e-13);
    }
    // Quu = diag(2, -1e-10) (no B): the second pivot fails, one retry with mu = 1e-9 * 2
    // makes it positive.
    let mut st = Step::random(&mut rng, 5, 2);
    st.b.fill(0.0);
    st.r = DMatrix::from_diagonal(&DVector::from_row_slice(&[2.0, -1e-10]));
    let (p, _, k, kv, tries) = st.run(REG).unwrap();
    assert_eq!(tries, 1);
    let (rp, _, rk, rkv) = st.reference(2e-9);
    close("regularised K", &k, &rk, 1e-6);
    close("regularised P", &p, &rp, 1e-6);
    close(
        "regularised k",
        &DMatrix::from_column_slice(2, 1, kv.as_slice()),
        &DMatrix::from_column_slice(2, 1, rkv.as_slice()),
        1e-6,
    );
    // An input Hessian no small shift repairs, and one with NaN: reported with the pivot.
    st.r = DMatrix::from_diagonal(&DVector::from_row_slice(&[-1.0, 1.0]));
    let few = Regularization {
        first: 1e-9,
        max_tries: 3,
    };
    assert_eq!(st.run(few).unwrap_err(), NotPositiveDefinite { pivot: 0 });
    st.r = DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, f64::NAN]));
    assert_eq!(st.run(few).unwrap_err(), NotPositiveDefinite { pivot: 1 });
}

/// The fixed-size paths (the AVX2 8 x 4 kernel, stages of up to 8 states and 4 inputs) and
/// the AVX2 builds' padded any-size path give bitwise what the general path gives, on every
/// shape up to 8 x 4 and on larger ones with every remainder of four in states and inputs
/// and every state count up to 19, with a regularised retry and a failure.
fn check_fixed_step_is_the_general_one(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let bits = |m: &[f64]| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    let mut shapes: Vec<(usize, usize)> = (0..=8)
        .flat_map(|nx| (0..=4).map(move |nu| (nx, nu)))
        .collect();
    shapes.extend([
        (12, 6),
        (15, 12),
        (9, 5),
        (13, 1),
        (1, 9),
        (16, 8),
        (10, 7),
        (11, 13),
        (0, 7),
        (14, 0),
    ]);
    // The padded path has a copy per state count up to 16 and loops beyond: every count once
    // with more inputs than the fixed paths take, and 17 and 19 states.
    shapes.extend((1..=19).map(|nx| (nx, 5 + nx % 6)));
    for (nx, nu) in shapes {
        {
            for variant in 0..3 {
                let mut st = Step::random(&mut rng, nx, nu);
                if variant == 1 && nu >= 2 {
                    // A retry: Quu = R = diag(2, ..., -1e-10) with no B.
                    st.b.fill(0.0);
                    st.r = DMatrix::identity(nu, nu) * 2.0;
                    st.r[(nu - 1, nu - 1)] = -1e-10;
                }
                if variant == 2 && nu >= 1 {
                    st.b.fill(0.0);
                    st.r = -DMatrix::identity(nu, nu);
                }
                let fixed = st.run_with(REG, RiccatiScratch::new(nx, nu));
                let general = st.run_with(REG, RiccatiScratch::new(nx, nu).general_only());
                match (fixed, general) {
                    (Ok(f), Ok(g)) => {
                        let what = format!("{nx} x {nu}, variant {variant}");
                        assert_eq!(bits(f.0.as_slice()), bits(g.0.as_slice()), "P {what}");
                        assert_eq!(bits(f.1.as_slice()), bits(g.1.as_slice()), "p {what}");
                        assert_eq!(bits(f.2.as_slice()), bits(g.2.as_slice()), "K {what}");
                        assert_eq!(bits(f.3.as_slice()), bits(g.3.as_slice()), "k {what}");
                        assert_eq!(f.4, g.4, "regularisations {what}");
                    }
                    (f, g) => assert_eq!(f.err(), g.err(), "{nx} x {nu}, variant {variant}"),
                }
            }
        }
    }
}

/// The input Hessian's factor handed out on request (every path: the AVX2 8 x 4, the fixed
/// 4 x 2 and padded 8 x 4, the general one, and a regularised retry): lower triangular,
/// `L L' = Quu` (plus the regularisation), and the rest of the step unchanged by asking.
fn check_input_factor(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    for &(nx, nu, retry) in &[
        (8, 4, false),
        (3, 2, false),
        (6, 3, false),
        (13, 6, false),
        (5, 2, true),
        (8, 4, true),
    ] {
        let mut st = Step::random(&mut rng, nx, nu);
        if retry {
            // Quu = R = diag(2, ..., -1e-10) with no B: one retry with mu = 2e-9.
            st.b.fill(0.0);
            st.r = DMatrix::identity(nu, nu) * 2.0;
            st.r[(nu - 1, nu - 1)] = -1e-10;
        }
        let mut l = DMatrix::from_element(nu, nu, f64::NAN);
        let (p, pv, k, kv, tries) = st
            .run_with_factor(REG, RiccatiScratch::new(nx, nu), Some(&mut l))
            .unwrap();
        assert_eq!(tries, u32::from(retry), "{nx} x {nu}");
        let what = format!("{nx} x {nu}, {:?}", active_kernels());
        for j in 0..nu {
            for i in 0..j {
                assert_eq!(l[(i, j)], 0.0, "{what}: above the diagonal");
            }
        }
        let mu = if retry { 2e-9 } else { 0.0 };
        let quu = &st.r + st.b.transpose() * &st.p1 * &st.b + DMatrix::identity(nu, nu) * mu;
        close(&format!("L L' {what}"), &(&l * l.transpose()), &quu, 1e-12);
        let (p0, pv0, k0, kv0, _) = st.run(REG).unwrap();
        assert_eq!((p, pv, k, kv), (p0, pv0, k0, kv0), "{what}: unchanged");
    }
}

#[test]
fn every_build_hands_out_the_input_factor() {
    let _one = KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    for k in [Kernels::Portable, Kernels::Wide, Kernels::Fused] {
        set_kernels(k);
        check_input_factor(9);
    }
}

/// The forward node (its fixed-size path at 8 states and 4 inputs included) gives bitwise the
/// composition of the matrix-vector products it replaces.
fn check_rollout_is_the_composed_products(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let bits = |m: &DVector<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    // Every state count up to 16 (each has its own copy in the AVX2 builds) and beyond.
    let shapes = [(8, 4), (8, 3), (7, 4), (4, 2), (12, 4), (3, 0), (12, 0)]
        .into_iter()
        .chain((1..=18).map(|nx| (nx, nx % 7)));
    for (nx, nu) in shapes {
        let (k, p, a, b) = (
            random(&mut rng, nu, nx),
            random(&mut rng, nx, nx),
            random(&mut rng, nx, nx),
            random(&mut rng, nx, nu),
        );
        let vec = |rng: &mut StdRng, n| DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
        let (kv, pv, off, dx) = (
            vec(&mut rng, nu),
            vec(&mut rng, nx),
            vec(&mut rng, nx),
            vec(&mut rng, nx),
        );
        let (du, lambda, next) = rollout(&k, &kv, &p, &pv, &a, &b, &off, &dx);
        let (mut want_du, mut want_lambda, mut want_next) = (kv.clone(), pv.clone(), off.clone());
        gemv(want_du.as_mut_slice(), 1.0, &k, Op::N, dx.as_slice(), 1.0);
        gemv(
            want_lambda.as_mut_slice(),
            1.0,
            &p,
            Op::N,
            dx.as_slice(),
            1.0,
        );
        gemv(want_next.as_mut_slice(), 1.0, &a, Op::N, dx.as_slice(), 1.0);
        gemv(
            want_next.as_mut_slice(),
            1.0,
            &b,
            Op::N,
            want_du.as_slice(),
            1.0,
        );
        let what = format!("{nx} x {nu}, {:?}", active_kernels());
        assert_eq!(bits(&du), bits(&want_du), "du {what}");
        assert_eq!(bits(&lambda), bits(&want_lambda), "lambda {what}");
        assert_eq!(bits(&next), bits(&want_next), "next {what}");
    }
}

#[test]
fn every_build_of_the_rollout_is_bitwise_its_products() {
    let _one = KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    for k in [Kernels::Portable, Kernels::Wide, Kernels::Fused] {
        set_kernels(k);
        check_rollout_is_the_composed_products(5);
    }
}

#[test]
fn the_fixed_size_riccati_step_is_bitwise_the_general_one() {
    let _one = KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    for k in [Kernels::Portable, Kernels::Wide, Kernels::Fused] {
        set_kernels(k);
        check_fixed_step_is_the_general_one(11);
    }
}

/// Input pivots at the ends of the range: 3e-309 (its reciprocal overflows: the plain
/// `1 / sqrt(d)` must be taken, the case that fails without the factor's guard), 1.7e308 (its
/// reciprocal is subnormal) and 1e-300, with ordinary ones, in every shape and so on every path
/// (the 8 x 4 kernel, the fixed 2- and 4-input ones, the padded and the general one): `Quu`
/// diagonal (no `B`), each input's cross terms and gradient scaled by `sqrt(d)`, so each row of
/// `K` and `k` is of size `1 / sqrt(d)` and `P` of size one; each row against the textbook
/// recursion.
fn check_extreme_pivots(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let pivots = [1.7e308, 2.0, 3e-309, 0.5, 1e-300, 7.0];
    for &(nx, nu) in &[(8, 4), (3, 3), (5, 2), (13, 6)] {
        let mut st = Step::random(&mut rng, nx, nu);
        st.b.fill(0.0);
        // Every shape's pivots include 3e-309 (`pivots[2]`).
        let offset = 3 - nu.min(3);
        let d: Vec<f64> = (0..nu)
            .map(|i| pivots[(i + offset) % pivots.len()])
            .collect();
        assert!(d.contains(&3e-309));
        st.r = DMatrix::from_diagonal(&DVector::from_column_slice(&d));
        for (i, di) in d.iter().enumerate() {
            let root = di.sqrt();
            st.rv[i] *= root;
            for j in 0..nx {
                st.s[(i, j)] *= root;
            }
        }
        let what = format!("{nx} x {nu}, {:?}", active_kernels());
        let (p, _, k, kv, tries) = st.run(REG).unwrap();
        assert_eq!(tries, 0, "{what}");
        // The textbook step with `Quu = diag(d)` and `B = 0` (nalgebra's inverse overflows on
        // these pivots): `K_i = -S_i / d_i`, `k_i = -r_i / d_i`, `P = Q + A' P' A + S' K`.
        let mut rk = st.s.clone();
        let mut rkv = st.rv.clone();
        for (i, di) in d.iter().enumerate() {
            rk.row_mut(i).iter_mut().for_each(|v| *v = -*v / di);
            rkv[i] = -rkv[i] / di;
        }
        let rp = &st.q + st.a.transpose() * &st.p1 * &st.a + st.s.transpose() * &rk;
        close(&format!("P {what}"), &p, &rp, 1e-12);
        for i in 0..nu {
            let row = |m: &DMatrix<f64>| m.rows(i, 1).into_owned();
            let scale = rk.row(i).amax().max(rkv[i].abs());
            let err = (row(&k) - row(&rk)).amax().max((kv[i] - rkv[i]).abs()) / scale;
            assert!(
                err < 1e-12,
                "{what}: row {i} (pivot {:e}) error {err:e}",
                d[i]
            );
        }
    }
}

#[test]
fn every_build_takes_pivots_whose_reciprocal_is_not_normal() {
    let _one = KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    for k in [Kernels::Portable, Kernels::Wide, Kernels::Fused] {
        set_kernels(k);
        check_extreme_pivots(21);
    }
}

#[test]
fn every_build_of_the_riccati_step_matches_the_textbook_recursion() {
    let _one = KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    for k in [Kernels::Portable, Kernels::Wide, Kernels::Fused] {
        set_kernels(k);
        eprintln!("asked for {k:?}, running {:?}", active_kernels());
        check_riccati_step(3);
    }
}

#[test]
fn every_kernel_build_matches_nalgebra() {
    let _one = KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    set_kernels(Kernels::Portable);
    assert_eq!(active_kernels(), Kernels::Portable);
    check_every_kernel(1);
    for k in [Kernels::Wide, Kernels::Fused] {
        set_kernels(k);
        eprintln!("asked for {k:?}, running {:?}", active_kernels());
        check_every_kernel(2);
    }
}

/// Results of every kernel on fixed random data, in one vector.
fn every_result() -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(7);
    let mut out = Vec::new();
    for &(m, n, k) in &[(8, 8, 8), (12, 6, 12), (13, 9, 70), (5, 3, 2), (16, 17, 15)] {
        let a = random(&mut rng, m, k);
        let at = random(&mut rng, k, m);
        let b = random(&mut rng, k, n);
        let mut c = random(&mut rng, m, n);
        let bt = random(&mut rng, n, k);
        gemm(&mut c, 0.7, &a, Op::N, &b, Op::N, 1.0);
        gemm(&mut c, -0.3, &at, Op::T, &b, Op::N, 1.0);
        gemm(&mut c, 0.4, &a, Op::N, &bt, Op::T, 1.0);
        gemm(&mut c, 0.2, &at, Op::T, &bt, Op::T, 1.0);
        out.extend_from_slice(c.as_slice());
        let x = DVector::from_fn(k, |_, _| rng.random_range(-1.0..1.0));
        let mut y = DVector::zeros(m);
        gemv(y.as_mut_slice(), 1.3, &a, Op::N, x.as_slice(), 0.0);
        gemv(y.as_mut_slice(), 0.6, &at, Op::T, x.as_slice(), 1.0);
        out.extend_from_slice(y.as_slice());
    }
    // gemv has a copy per row count up to 16: every count both ways, and 17.
    for r in 1..=17 {
        let c = (3 * r) % 7 + 1;
        let a = random(&mut rng, r, c);
        let xc = DVector::from_fn(c, |_, _| rng.random_range(-1.0..1.0));
        let xr = DVector::from_fn(r, |_, _| rng.random_range(-1.0..1.0));
        let mut y = DVector::from_fn(r, |_, _| rng.random_range(-1.0..1.0));
        gemv(y.as_mut_slice(), 0.9, &a, Op::N, xc.as_slice(), 1.0);
        let mut z = DVector::from_fn(c, |_, _| rng.random_range(-1.0..1.0));
        gemv(z.as_mut_slice(), -1.1, &a, Op::T, xr.as_slice(), 1.0);
        out.extend(y.iter().chain(z.iter()));
    }
    for &(nu, nx) in &[(4, 8), (6, 12), (13, 5)] {
        let mut l = spd(&mut rng, nu);
        cholesky_in_place(&mut l).unwrap();
        let qux = random(&mut rng, nx, nu);
        let mut kt = DMatrix::zeros(nx, nu);
        let mut p = spd(&mut rng, nx);
        schur_update_t(&l, &qux, &mut kt, &mut p);
        let mut v = DVector::from_fn(nu, |_, _| rng.random_range(-1.0..1.0));
        cholesky_solve_in_place(&l, v.as_mut_slice());
        let mut xm = random(&mut rng, nu, 3);
        cholesky_solve_matrix_in_place(&l, &mut xm);
        out.extend(
            l.iter()
                .chain(kt.iter())
                .chain(p.iter())
                .chain(v.iter())
                .chain(xm.iter()),
        );
    }
    for &(nx, nu) in &[(8, 4), (13, 6), (3, 5)] {
        let (p, pv, k, kv, _) = Step::random(&mut rng, nx, nu).run(REG).unwrap();
        out.extend(p.iter().chain(pv.iter()).chain(k.iter()).chain(kv.iter()));
    }
    // A factor beyond the solves' stack-held reciprocals (more than 64 rows).
    let mut l = spd(&mut rng, 70);
    cholesky_in_place(&mut l).unwrap();
    let mut v = DVector::from_fn(70, |_, _| rng.random_range(-1.0..1.0));
    cholesky_solve_in_place(&l, v.as_mut_slice());
    out.extend(l.iter().chain(v.iter()));
    out
}

#[test]
fn the_wide_build_rounds_exactly_as_the_portable_one() {
    let _one = KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    set_kernels(Kernels::Portable);
    let portable = every_result();
    set_kernels(Kernels::Wide);
    if active_kernels() != Kernels::Wide {
        eprintln!("no AVX2 here: only the portable build runs");
    }
    let wide = every_result();
    let differ = portable
        .iter()
        .zip(&wide)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert_eq!(differ, 0, "{differ} of {} results differ", portable.len());
    set_kernels(Kernels::Fused);
    let fused = every_result();
    let worst = portable
        .iter()
        .zip(&fused)
        .map(|(a, b)| (a - b).abs() / a.abs().max(1.0))
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "fused differs from portable by {worst:e}");
}
