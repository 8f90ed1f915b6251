//! Problems shared by the solver tests.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use ocp_core::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// `xdot = A x + B u` with matrices fixed at construction.
pub struct LinearDynamics {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
}

impl DynamicsFn for LinearDynamics {
    fn nx(&self) -> usize {
        self.a.nrows()
    }
    fn nu(&self) -> usize {
        self.b.ncols()
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        for (i, xd) in xdot.iter_mut().enumerate() {
            let mut s = D::from(0.0);
            for (j, xj) in x.iter().enumerate() {
                s += *xj * self.a[(i, j)];
            }
            for (j, uj) in u.iter().enumerate() {
                s += *uj * self.b[(i, j)];
            }
            *xd = s;
        }
    }
}

pub fn random_matrix(rng: &mut StdRng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-scale..scale))
}

pub fn random_spd(rng: &mut StdRng, n: usize, floor: f64) -> DMatrix<f64> {
    let m = random_matrix(rng, n, n, 1.0);
    &m * m.transpose() + DMatrix::identity(n, n) * floor
}

// The cart-pole of the example, shared rather than copied.
#[path = "../../examples/cartpole.rs"]
#[allow(dead_code)]
mod cartpole_example;
#[allow(unused_imports)]
pub use cartpole_example::CartPole;

pub fn seeded(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

pub fn dvec(v: &[f64]) -> DVector<f64> {
    DVector::from_row_slice(v)
}

/// The cart-pole held upright: tracking `[0, pi, 0, 0]`, 40 nodes of 50 ms.
pub fn upright_cartpole() -> ocp_sqp::SqpSolver {
    let mut p = OcpProblem::new(AutoDiff(CartPole::default()));
    p.reference =
        ReferenceTrajectory::constant(&[0.0, std::f64::consts::PI, 0.0, 0.0], &[0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0, 5.0, 0.1, 0.1], &[0.01]).unwrap(),
    )
    .unwrap();
    p.add_terminal_cost(
        "final",
        QuadraticTrackingCost::terminal(DMatrix::identity(4, 4) * 20.0).unwrap(),
    )
    .unwrap();
    ocp_sqp::SqpSolver::new(p, ocp_sqp::SqpSettings::default().with_horizon(40, 0.05)).unwrap()
}

/// The upright cart-pole's MPC with one SQP iteration in every tick, the first included (real-
/// time iterations from a cold start), and the closed loops' start 0.3 rad off upright.
pub fn upright_rti() -> (ocp_sqp::Mpc, Vec<f64>) {
    let mpc = ocp_sqp::Mpc::new(
        upright_cartpole(),
        ocp_sqp::MpcSettings {
            first_tick_iterations: 1,
            ..Default::default()
        },
    );
    (mpc, vec![0.0, std::f64::consts::PI - 0.3, 0.0, 0.0])
}

/// Panics unless `x` is the cart-pole upright at the origin (1 cm, 5 cm).
#[track_caller]
pub fn assert_upright(x: &[f64]) {
    assert!(
        (x[1] - std::f64::consts::PI).abs() < 0.01 && x[0].abs() < 0.05,
        "not stabilised: {x:?}"
    );
}

/// The cart-pole plant from `t` for `steps` RK4 steps of 1 ms under `plan`'s feedback policy;
/// `x` is the state, advanced in place.
pub fn follow_plan(plan: &ocp_sqp::Plan, t: f64, steps: usize, x: &mut [f64]) {
    let plant = AutoDiff(CartPole::default());
    let mut buf = DiscretizationBuffers::new(4, 1);
    let (mut u, mut next) = ([0.0], [0.0; 4]);
    for step in 0..steps {
        let ts = t + step as f64 * 1e-3;
        plan.policy(ts, x, &mut u).unwrap();
        discrete_step(
            &plant,
            Integrator::Rk4,
            &StageContext::at_time(ts),
            1e-3,
            x,
            &u,
            &mut next,
            &mut buf,
        );
        x.copy_from_slice(&next);
    }
}
