//! A random-but-seeded inequality-constrained LQ problem for the interior-point benchmark:
//! 12 states, 4 inputs, every input boxed, 3 general rows a stage (one-sided or two-sided), a
//! boxed terminal state entry. The bounds are placed around a rolled-out reference trajectory
//! (so the problem is feasible) and the linear cost terms pull against them (so rows are
//! active at the optimum).

use nalgebra::{DMatrix, DVector};
use ocp_sqp::ipm::{
    BoxBounds, ConstrainedLq, ConstrainedLqStage, ConstrainedLqTerminal, Inequalities,
};
use ocp_sqp::{LqStage, LqTerminal};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// State dimension.
pub const NX: usize = 12;
/// Input dimension.
pub const NU: usize = 4;
/// General rows a stage.
pub const NC: usize = 3;

fn mat(rng: &mut StdRng, r: usize, c: usize, s: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s))
}

fn vecr(rng: &mut StdRng, n: usize, s: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.random_range(-s..s))
}

fn around(rng: &mut StdRng, v: &DVector<f64>, one_sided: bool) -> (Vec<f64>, Vec<f64>) {
    let lb = v.iter().map(|x| x - rng.random_range(0.05..0.3)).collect();
    let ub = v
        .iter()
        .map(|x| {
            if one_sided {
                f64::INFINITY
            } else {
                x + rng.random_range(0.05..0.3)
            }
        })
        .collect();
    (lb, ub)
}

/// The problem over `n` stages and its initial state (seed 0).
pub fn problem(n: usize) -> (ConstrainedLq, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(0);
    let x0: Vec<f64> = (0..NX).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut xr = DVector::from_row_slice(&x0);
    let mut stages = Vec::with_capacity(n);
    for k in 0..n {
        let a = DMatrix::identity(NX, NX) + mat(&mut rng, NX, NX, 0.05);
        let b = mat(&mut rng, NX, NU, 0.3);
        let bb = vecr(&mut rng, NX, 0.01);
        let m = mat(&mut rng, NX, NX, 1.0);
        let mr = mat(&mut rng, NU, NU, 1.0);
        let lq = LqStage {
            A: a.clone(),
            B: b.clone(),
            b: bb.clone(),
            Q: &m * m.transpose() / NX as f64 + DMatrix::identity(NX, NX) * 0.1,
            S: DMatrix::zeros(NU, NX),
            R: &mr * mr.transpose() / NU as f64 + DMatrix::identity(NU, NU) * 0.1,
            q: vecr(&mut rng, NX, 2.0),
            r: vecr(&mut rng, NU, 2.0),
        };
        let ur = vecr(&mut rng, NU, 0.3);
        let c = mat(&mut rng, NC, NX, 1.0);
        let d = mat(&mut rng, NC, NU, 1.0);
        let (lb, ub) = around(&mut rng, &(&c * &xr + &d * &ur), k % 2 == 0);
        let (ulb, uub) = around(&mut rng, &ur, false);
        let ineq = Inequalities::general(c, d, &lb, &ub).with_input_bounds(BoxBounds::new(
            (0..NU).collect(),
            &ulb,
            &uub,
        ));
        stages.push(ConstrainedLqStage::new(lq, ineq).expect("consistent stage"));
        xr = &a * &xr + &b * &ur + &bb;
    }
    let (lb, ub) = around(&mut rng, &DVector::from_row_slice(&[xr[0]]), false);
    let terminal = ConstrainedLqTerminal::new(
        LqTerminal {
            Q: DMatrix::identity(NX, NX),
            q: vecr(&mut rng, NX, 1.0),
        },
        Inequalities::none(NX, 0).with_state_bounds(BoxBounds::new(vec![0], &lb, &ub)),
    )
    .expect("consistent terminal node");
    (
        ConstrainedLq::new(stages, terminal).expect("consistent problem"),
        x0,
    )
}
