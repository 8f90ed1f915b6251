//! Small dense kernels that never allocate.
//!
//! Stage blocks of optimal-control problems are small (a few to a few dozen rows), where
//! general BLAS paths cost more in set-up than in arithmetic and may allocate packing buffers
//! (nalgebra hands dynamic products above 5x5 to `matrixmultiply`, which does). These kernels
//! work on nalgebra's column-major storage in place, so a solver iteration can run without
//! touching the heap.

use nalgebra::{DMatrix, DVector};

/// Whether an operand enters a product as is or transposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `A`
    N,
    /// `A^T`
    T,
}

#[inline]
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

#[inline]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

/// `Y += alpha X` for matrices (or vectors) of the same shape.
pub fn axpy_matrix(y: &mut DMatrix<f64>, alpha: f64, x: &DMatrix<f64>) {
    debug_assert_eq!(y.shape(), x.shape());
    axpy(alpha, x.as_slice(), y.as_mut_slice());
}

/// `C = beta C + alpha op(A) op(B)`.
///
/// `beta = 0` overwrites `C` (NaN in the old `C` does not survive).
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
        c.fill(0.0);
    } else if beta != 1.0 {
        *c *= beta;
    }
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    let av = a.as_slice();
    let bv = b.as_slice();
    let cv = c.as_mut_slice();
    match (op_a, op_b) {
        (Op::N, Op::N) => {
            for j in 0..n {
                let cj = &mut cv[j * m..(j + 1) * m];
                for p in 0..k {
                    let s = alpha * bv[j * k + p];
                    if s != 0.0 {
                        axpy(s, &av[p * m..(p + 1) * m], cj);
                    }
                }
            }
        }
        (Op::T, Op::N) => {
            for j in 0..n {
                let bj = &bv[j * k..(j + 1) * k];
                for i in 0..m {
                    cv[j * m + i] += alpha * dot(&av[i * k..(i + 1) * k], bj);
                }
            }
        }
        (Op::N, Op::T) => {
            // b is n x k
            for p in 0..k {
                let ap = &av[p * m..(p + 1) * m];
                for j in 0..n {
                    let s = alpha * bv[p * n + j];
                    if s != 0.0 {
                        axpy(s, ap, &mut cv[j * m..(j + 1) * m]);
                    }
                }
            }
        }
        (Op::T, Op::T) => {
            // c_ij = sum_p a_pi b_jp ; a is k x m, b is n x k
            for j in 0..n {
                for i in 0..m {
                    let mut s = 0.0;
                    for p in 0..k {
                        s += av[i * k + p] * bv[p * n + j];
                    }
                    cv[j * m + i] += alpha * s;
                }
            }
        }
    }
}

/// `y = beta y + alpha op(A) x`.
pub fn gemv(y: &mut [f64], alpha: f64, a: &DMatrix<f64>, op_a: Op, x: &[f64], beta: f64) {
    let (r, c) = a.shape();
    let av = a.as_slice();
    if beta == 0.0 {
        y.fill(0.0);
    } else if beta != 1.0 {
        y.iter_mut().for_each(|v| *v *= beta);
    }
    match op_a {
        Op::N => {
            debug_assert_eq!((y.len(), x.len()), (r, c));
            for p in 0..c {
                let s = alpha * x[p];
                if s != 0.0 {
                    axpy(s, &av[p * r..(p + 1) * r], y);
                }
            }
        }
        Op::T => {
            debug_assert_eq!((y.len(), x.len()), (c, r));
            for (i, yi) in y.iter_mut().enumerate() {
                *yi += alpha * dot(&av[i * r..(i + 1) * r], x);
            }
        }
    }
}

/// Replaces a square matrix by `(A + A^T) / 2`.
pub fn symmetrize(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    for j in 0..n {
        for i in (j + 1)..n {
            let s = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = s;
            a[(j, i)] = s;
        }
    }
}

/// In-place Cholesky factorisation `A = L L^T` of a symmetric positive-definite matrix.
///
/// Reads the lower triangle; on success the lower triangle holds `L` (the strict upper
/// triangle is left as it was). Returns `Err(i)` with the failing pivot when the matrix is not
/// numerically positive definite (or holds NaN).
pub fn cholesky_in_place(a: &mut DMatrix<f64>) -> Result<(), usize> {
    let n = a.nrows();
    debug_assert_eq!(n, a.ncols());
    let v = a.as_mut_slice();
    for j in 0..n {
        // d = a_jj - sum_k l_jk^2
        let mut d = v[j * n + j];
        for k in 0..j {
            let l = v[k * n + j];
            d -= l * l;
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
                s -= v[k * n + i] * v[k * n + j];
            }
            v[j * n + i] = s * inv;
        }
    }
    Ok(())
}

/// Solves `L L^T x = b` in place for one right-hand side, `L` from [`cholesky_in_place`].
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    let v = l.as_slice();
    // forward: L y = b
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= v[k * n + i] * b[k];
        }
        b[i] = s / v[i * n + i];
    }
    // backward: L^T x = y
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= v[i * n + k] * b[k];
        }
        b[i] = s / v[i * n + i];
    }
}

/// Solves `L L^T X = B` in place, column by column.
pub fn cholesky_solve_matrix_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    for j in 0..b.ncols() {
        let col = &mut b.as_mut_slice()[j * n..(j + 1) * n];
        cholesky_solve_in_place(l, col);
    }
}

/// Eigen-decomposes a symmetric matrix in place by cyclic Jacobi rotations and rebuilds it with
/// every eigenvalue raised to at least `min_eigenvalue`: the projection of an indefinite
/// Hessian block onto the positive-definite cone.
///
/// `vectors` (same shape as `a`) receives the eigenvectors and `values` (length `n`) the
/// eigenvalues before clipping. Returns how many eigenvalues were raised.
pub fn project_to_min_eigenvalue(
    a: &mut DMatrix<f64>,
    vectors: &mut DMatrix<f64>,
    values: &mut DVector<f64>,
    min_eigenvalue: f64,
) -> usize {
    let n = a.nrows();
    debug_assert_eq!(vectors.shape(), (n, n));
    debug_assert_eq!(values.len(), n);
    symmetrize(a);
    vectors.fill(0.0);
    for i in 0..n {
        vectors[(i, i)] = 1.0;
    }
    let scale: f64 = a.iter().map(|v| v.abs()).fold(0.0, f64::max);
    if !scale.is_finite() {
        return 0;
    }
    if scale > 0.0 {
        for _sweep in 0..60 {
            let mut off = 0.0;
            for j in 0..n {
                for i in (j + 1)..n {
                    off += a[(i, j)] * a[(i, j)];
                }
            }
            if off.sqrt() <= 1e-15 * scale {
                break;
            }
            for p in 0..n {
                for q in (p + 1)..n {
                    let apq = a[(p, q)];
                    if apq.abs() <= 1e-300 {
                        continue;
                    }
                    let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                    let t = if theta == 0.0 {
                        1.0
                    } else {
                        theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                    };
                    let c = 1.0 / (t * t + 1.0).sqrt();
                    let s = t * c;
                    for k in 0..n {
                        let akp = a[(k, p)];
                        let akq = a[(k, q)];
                        a[(k, p)] = c * akp - s * akq;
                        a[(k, q)] = s * akp + c * akq;
                    }
                    for k in 0..n {
                        let apk = a[(p, k)];
                        let aqk = a[(q, k)];
                        a[(p, k)] = c * apk - s * aqk;
                        a[(q, k)] = s * apk + c * aqk;
                    }
                    for k in 0..n {
                        let vkp = vectors[(k, p)];
                        let vkq = vectors[(k, q)];
                        vectors[(k, p)] = c * vkp - s * vkq;
                        vectors[(k, q)] = s * vkp + c * vkq;
                    }
                }
            }
        }
    }
    let mut raised = 0;
    for k in 0..n {
        values[k] = a[(k, k)];
        if values[k] < min_eigenvalue {
            raised += 1;
        }
    }
    if raised == 0 {
        // Rebuild from the decomposition anyway would only add round-off: undo the rotations.
        for j in 0..n {
            for i in 0..=j {
                let mut s = 0.0;
                for k in 0..n {
                    s += vectors[(i, k)] * values[k] * vectors[(j, k)];
                }
                a[(i, j)] = s;
                a[(j, i)] = s;
            }
        }
        return 0;
    }
    for j in 0..n {
        for i in 0..=j {
            let mut s = 0.0;
            for k in 0..n {
                s += vectors[(i, k)] * values[k].max(min_eigenvalue) * vectors[(j, k)];
            }
            a[(i, j)] = s;
            a[(j, i)] = s;
        }
    }
    raised
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn random(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
    }

    #[test]
    fn gemm_matches_nalgebra_for_every_op() {
        let mut rng = StdRng::seed_from_u64(0);
        for &(m, n, k) in &[(3, 4, 5), (8, 8, 8), (1, 7, 2), (6, 1, 9)] {
            for &(oa, ob) in &[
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
                let c0 = random(&mut rng, m, n);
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
                let expected = &c0 * 0.5 + &aa * &bb * 2.0;
                let mut c = c0.clone();
                gemm(&mut c, 2.0, &a, oa, &b, ob, 0.5);
                assert!((c - expected).abs().max() < 1e-12);
            }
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

    #[test]
    fn projection_raises_negative_eigenvalues_and_keeps_the_rest() {
        let mut rng = StdRng::seed_from_u64(3);
        let q = random(&mut rng, 7, 7).qr().q();
        let eig = [3.0, -2.0, 0.5, -1e-3, 1.0, 2.0, -5.0];
        let d = DMatrix::from_diagonal(&DVector::from_row_slice(&eig));
        let a0 = &q * d * q.transpose();
        let mut a = a0.clone();
        let mut w = DMatrix::zeros(7, 7);
        let mut l = DVector::zeros(7);
        let raised = project_to_min_eigenvalue(&mut a, &mut w, &mut l, 1e-2);
        assert_eq!(raised, 3);
        let clipped: Vec<f64> = eig.iter().map(|&l| f64::max(l, 1e-2)).collect();
        let expected =
            &q * DMatrix::from_diagonal(&DVector::from_row_slice(&clipped)) * q.transpose();
        assert!((a - expected).abs().max() < 1e-10);
        // A positive-definite matrix comes back unchanged.
        let spd = &q * DMatrix::from_diagonal(&DVector::from_row_slice(&clipped)) * q.transpose();
        let mut b = spd.clone();
        assert_eq!(project_to_min_eigenvalue(&mut b, &mut w, &mut l, 1e-3), 0);
        assert!((b - spd).abs().max() < 1e-10);
    }
}
