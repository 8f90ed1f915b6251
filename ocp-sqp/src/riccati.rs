//! Backward Riccati recursion and forward rollout for the equality-constrained LQ subproblem
//!
//! ```text
//! min  sum_k [ 1/2 dx'Q dx + du'S dx + 1/2 du'R du + q'dx + r'du ] + 1/2 dx_N'Q_N dx_N + q_N'dx_N
//! s.t. dx_{k+1} = A_k dx_k + B_k du_k + b_k,   dx_0 given.
//! ```
//!
//! Backward: `P_N = Q_N`, `p_N = q_N`, and for `k = N-1..0`
//! `Quu = R + B'PB`, `Qux = S + B'PA`, `Qxx = Q + A'PA`, `qu = r + B'(p + Pb)`,
//! `qx = q + A'(p + Pb)`, `K = -Quu^{-1} Qux`, `k = -Quu^{-1} qu`, `P = Qxx + Qux'K`,
//! `p = qx + Qux'k`. Forward: `du_k = K_k dx_k + k_k`, and the costates
//! `lambda_k = P_k dx_k + p_k` are the multipliers of the dynamics constraints.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use ocp_core::linalg::{
    all_finite, copy, gemv, riccati_rollout_step, riccati_step, symmetrize, Op, Regularization,
    RiccatiPolicy, RiccatiScratch, RiccatiStage,
};

/// One stage of an LQ problem.
#[derive(Debug, Clone)]
pub struct LqStage {
    /// `dF/dx`, `nx x nx`.
    pub A: DMatrix<f64>,
    /// `dF/du`, `nx x nu`.
    pub B: DMatrix<f64>,
    /// Affine term of the dynamics (the defect), length `nx`.
    pub b: DVector<f64>,
    /// State Hessian, `nx x nx` (symmetric: [`Riccati::backward`] reads its lower triangle).
    pub Q: DMatrix<f64>,
    /// Mixed Hessian, `nu x nx`.
    pub S: DMatrix<f64>,
    /// Input Hessian, `nu x nu` (symmetric: its lower triangle is read).
    pub R: DMatrix<f64>,
    /// State gradient.
    pub q: DVector<f64>,
    /// Input gradient.
    pub r: DVector<f64>,
}

impl LqStage {
    /// Zeroed stage.
    pub fn zeros(nx: usize, nu: usize) -> Self {
        Self {
            A: DMatrix::zeros(nx, nx),
            B: DMatrix::zeros(nx, nu),
            b: DVector::zeros(nx),
            Q: DMatrix::zeros(nx, nx),
            S: DMatrix::zeros(nu, nx),
            R: DMatrix::zeros(nu, nu),
            q: DVector::zeros(nx),
            r: DVector::zeros(nu),
        }
    }
}

/// Terminal stage of an LQ problem.
#[derive(Debug, Clone)]
pub struct LqTerminal {
    /// Terminal Hessian, `nx x nx`.
    pub Q: DMatrix<f64>,
    /// Terminal gradient.
    pub q: DVector<f64>,
}

impl LqTerminal {
    /// Zeroed terminal stage.
    pub fn zeros(nx: usize) -> Self {
        Self {
            Q: DMatrix::zeros(nx, nx),
            q: DVector::zeros(nx),
        }
    }
}

/// Why a Riccati pass failed (more reasons may be added: match with a wildcard arm).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RiccatiError {
    /// The input Hessian of a stage could not be made positive definite.
    #[error("Riccati recursion failed at stage {stage}: input Hessian not positive definite (pivot {pivot})")]
    NotPositiveDefinite {
        /// The stage.
        stage: usize,
        /// The failing Cholesky pivot.
        pivot: usize,
    },
    /// A stage's value gradient or feed-forward term came out NaN or infinite: a value in the
    /// data that the factorisation's pivots did not see, most often a gradient `q`, `r` or a
    /// defect `b` (at this stage, or the terminal `q` for stage `N - 1`), or an overflow.
    #[error("Riccati recursion failed at stage {stage}: its affine terms are not finite (a NaN or infinite value in the data, most often q, r or b)")]
    NonFinite {
        /// The stage.
        stage: usize,
    },
    /// The data do not fit the workspace ([`Riccati::new`]'s `nx`, `nu` and `N`).
    #[error("Riccati recursion: {what} at stage {stage} has {found}, the workspace was made for {expected}")]
    Dimensions {
        /// The stage (`N` for the terminal data and for the number of stages or vectors).
        stage: usize,
        /// What does not fit (`"stages"`, `"A rows"`, ...).
        what: &'static str,
        /// The workspace's size.
        expected: usize,
        /// The data's.
        found: usize,
    },
}

impl RiccatiError {
    /// The stage the failure is at.
    pub fn stage(&self) -> usize {
        match *self {
            Self::NotPositiveDefinite { stage, .. }
            | Self::NonFinite { stage }
            | Self::Dimensions { stage, .. } => stage,
        }
    }
}

/// `Err(Dimensions)` unless `found == expected`.
fn fits(
    stage: usize,
    what: &'static str,
    expected: usize,
    found: usize,
) -> Result<(), RiccatiError> {
    if expected == found {
        Ok(())
    } else {
        Err(RiccatiError::Dimensions {
            stage,
            what,
            expected,
            found,
        })
    }
}

#[derive(Debug, Clone)]
struct StageWork {
    /// The gain, `nu x nx`.
    K: DMatrix<f64>,
    k: DVector<f64>,
    P: DMatrix<f64>,
    p: DVector<f64>,
}

/// Workspace and result of the Riccati recursion for a fixed horizon and size.
#[derive(Debug, Clone)]
pub struct Riccati {
    work: Vec<StageWork>,
    P_N: DMatrix<f64>,
    p_N: DVector<f64>,
    scratch: RiccatiScratch,
    regularizations: usize,
}

impl Riccati {
    /// Workspace for `n` stages of `nx` states and `nu` inputs.
    pub fn new(nx: usize, nu: usize, n: usize) -> Self {
        let w = StageWork {
            K: DMatrix::zeros(nu, nx),
            k: DVector::zeros(nu),
            P: DMatrix::zeros(nx, nx),
            p: DVector::zeros(nx),
        };
        Self {
            work: vec![w; n],
            P_N: DMatrix::zeros(nx, nx),
            p_N: DVector::zeros(nx),
            scratch: RiccatiScratch::new(nx, nu),
            regularizations: 0,
        }
    }

    /// Number of stages.
    pub fn len(&self) -> usize {
        self.work.len()
    }

    /// Whether there are no stages.
    pub fn is_empty(&self) -> bool {
        self.work.is_empty()
    }

    /// Feedback gain `K_k` of the last backward pass.
    ///
    /// # Panics
    /// When `k` is not a stage (`k >= N`), as slice indexing does.
    pub fn gain(&self, k: usize) -> &DMatrix<f64> {
        &self.work[k].K
    }

    /// The gain storage of stage `k`, for a solver that computed the gains another way (the
    /// SQP stores the interior-point solver's there).
    pub(crate) fn gain_mut(&mut self, k: usize) -> &mut DMatrix<f64> {
        &mut self.work[k].K
    }

    /// Feed-forward term `k_k` of the last backward pass.
    ///
    /// # Panics
    /// When `k >= N`.
    pub fn feedforward(&self, k: usize) -> &DVector<f64> {
        &self.work[k].k
    }

    /// Value-function Hessian `P_k` (`k = N` for the terminal one).
    ///
    /// # Panics
    /// When `k > N`.
    pub fn value_hessian(&self, k: usize) -> &DMatrix<f64> {
        if k == self.work.len() {
            &self.P_N
        } else {
            &self.work[k].P
        }
    }

    /// Regularisations added in the last backward pass.
    pub fn regularizations(&self) -> usize {
        self.regularizations
    }

    /// Backward pass: value functions and the affine feedback policy.
    ///
    /// When a stage's input Hessian `Quu` is not positive definite it is regularised by
    /// `mu I` (`mu` from `1e-9` times its scale, growing tenfold, at most 12 times).
    ///
    /// # Errors
    /// [`RiccatiError::NotPositiveDefinite`] when regularisation does not help (NaN in the
    /// Hessians, for example); [`RiccatiError::NonFinite`] when a stage's affine terms are not
    /// finite (NaN in a gradient or defect, or a NaN elsewhere that the pivots did not see);
    /// [`RiccatiError::Dimensions`] when the number of stages or the terminal data do not fit
    /// the workspace (a stage matrix of the wrong size panics in the step kernel, naming it).
    pub fn backward(
        &mut self,
        stages: &[LqStage],
        terminal: &LqTerminal,
    ) -> Result<(), RiccatiError> {
        self.check(stages, terminal)?;
        self.regularizations = 0;
        copy(&mut self.P_N, &terminal.Q);
        symmetrize(&mut self.P_N);
        copy(&mut self.p_N, &terminal.q);
        let n = stages.len();
        let reg = Regularization {
            first: 1e-9,
            max_tries: 12,
        };
        for kk in (0..n).rev() {
            let (head, tail) = self.work.split_at_mut(kk + 1);
            let (P1, p1) = match tail.first() {
                Some(w) => (&w.P, &w.p),
                None => (&self.P_N, &self.p_N),
            };
            let w = &mut head[kk];
            let s = &stages[kk];
            let stage = RiccatiStage {
                A: &s.A,
                B: &s.B,
                b: s.b.as_slice(),
                Q: &s.Q,
                S: &s.S,
                R: &s.R,
                q: s.q.as_slice(),
                r: s.r.as_slice(),
            };
            let policy = RiccatiPolicy {
                P: &mut w.P,
                p: w.p.as_mut_slice(),
                K: &mut w.K,
                k: w.k.as_mut_slice(),
                factor: None,
            };
            match riccati_step(stage, P1, p1.as_slice(), reg, &mut self.scratch, policy) {
                Ok(tries) => self.regularizations += tries as usize,
                Err(e) => {
                    return Err(RiccatiError::NotPositiveDefinite {
                        stage: kk,
                        pivot: e.pivot,
                    })
                }
            }
            // A NaN gradient or defect passes the pivots' checks; it shows here first (the
            // affine terms carry every later stage's into this one).
            if !(all_finite(w.p.as_slice()) && all_finite(w.k.as_slice())) {
                return Err(RiccatiError::NonFinite { stage: kk });
            }
        }
        Ok(())
    }

    /// The number of stages and the terminal data's sizes against the workspace (each stage's
    /// shapes are checked by the step kernel, which panics naming the operand).
    fn check(&self, stages: &[LqStage], terminal: &LqTerminal) -> Result<(), RiccatiError> {
        let n = self.work.len();
        let nx = self.P_N.nrows();
        fits(n, "stages", n, stages.len())?;
        fits(n, "terminal Q rows", nx, terminal.Q.nrows())?;
        fits(n, "terminal Q columns", nx, terminal.Q.ncols())?;
        fits(n, "terminal q", nx, terminal.q.len())
    }

    /// Forward pass from `dx[0]` (set by the caller): the step `dx`, `du` and the costates
    /// `lambda`.
    ///
    /// `dx` and `lambda` have `N + 1` entries, `du` has `N`.
    ///
    /// # Errors
    /// [`RiccatiError::Dimensions`] when the number of stages or of vectors does not fit the
    /// workspace (a vector or stage matrix of the wrong size panics in the rollout kernel,
    /// naming it).
    pub fn forward(
        &self,
        stages: &[LqStage],
        dx: &mut [DVector<f64>],
        du: &mut [DVector<f64>],
        lambda: &mut [DVector<f64>],
    ) -> Result<(), RiccatiError> {
        let n = self.work.len();
        let nx = self.P_N.nrows();
        fits(n, "stages", n, stages.len())?;
        fits(n, "dx entries", n + 1, dx.len())?;
        fits(n, "du entries", n, du.len())?;
        fits(n, "lambda entries", n + 1, lambda.len())?;
        fits(n, "dx", nx, dx[n].len())?;
        fits(n, "lambda", nx, lambda[n].len())?;
        for k in 0..n {
            let w = &self.work[k];
            let s = &stages[k];
            let (dxk, dxn) = dx.split_at_mut(k + 1);
            riccati_rollout_step(
                &w.K,
                w.k.as_slice(),
                &w.P,
                w.p.as_slice(),
                &s.A,
                &s.B,
                s.b.as_slice(),
                dxk[k].as_slice(),
                du[k].as_mut_slice(),
                lambda[k].as_mut_slice(),
                dxn[0].as_mut_slice(),
            );
        }
        copy(&mut lambda[n], &self.p_N);
        gemv(
            lambda[n].as_mut_slice(),
            1.0,
            &self.P_N,
            Op::N,
            dx[n].as_slice(),
            1.0,
        );
        Ok(())
    }
}
