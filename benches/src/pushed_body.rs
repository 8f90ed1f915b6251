//! A generic problem of B1's size (8 states, 4 inputs, 50 nodes, 20 penalised constraints a
//! stage) for benchmarking the framework before the planner exists: a planar body pushed by
//! two contact forces whose contact points slide along its faces, kept clear of two circular
//! obstacles (body and both pushers), with box bounds on forces, contact offsets and sliding
//! rates. Same shapes of nonlinearity as the planner (rotation, moments of the forces, distance
//! barriers), none of its model.

use ocp_core::*;

/// `x = [px, py, theta, vx, vy, omega, d1, d2]`, `u = [f1, f2, dd1, dd2]`.
pub struct PushedBody {
    pub mass: f64,
    pub inertia: f64,
}

impl DynamicsFn for PushedBody {
    fn nx(&self) -> usize {
        8
    }
    fn nu(&self) -> usize {
        4
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let (s, c) = (x[2].sin(), x[2].cos());
        // Body-frame force: robot 1 pushes along +x at (-0.25, d1), robot 2 along +y at (-d2, -0.25).
        let fx = u[0];
        let fy = u[1];
        // moments about the centre: r x f with r1 = (-0.25, d1), f1 = (f1, 0); r2 = (-d2, -0.25), f2 = (0, f2)
        let moment = -(x[6] * u[0]) - x[7] * u[1];
        xdot[0] = x[3];
        xdot[1] = x[4];
        xdot[2] = x[5];
        xdot[3] = (fx * c - fy * s) / self.mass;
        xdot[4] = (fx * s + fy * c) / self.mass;
        xdot[5] = moment / self.inertia;
        xdot[6] = u[2];
        xdot[7] = u[3];
    }
}

/// Clearances of the body and of both pushers to the obstacles in the parameters
/// (`[ox, oy, r_body, r_robot]` each): 2 obstacles x 3 bodies = 6 values, plus 2 speed limits.
pub struct Clearances;

impl ConstraintFn for Clearances {
    fn nx(&self) -> usize {
        8
    }
    fn nu(&self) -> usize {
        4
    }
    fn nh(&self) -> usize {
        8
    }
    fn n_params(&self) -> usize {
        8
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        let (s, c) = (x[2].sin(), x[2].cos());
        // pusher centres, 0.35 m behind their contact points
        let p1 = (-0.6, x[6]);
        let p2 = (-(x[7]), D::from(-0.6));
        let pts = [
            (x[0], x[1]),
            (x[0] + c * p1.0 - s * p1.1, x[1] + s * p1.0 + c * p1.1),
            (x[0] + c * p2.0 - s * p2.1, x[1] + s * p2.0 + c * p2.1),
        ];
        for j in 0..2 {
            let o = &ctx.params[4 * j..4 * j + 4];
            for (b, (px, py)) in pts.iter().enumerate() {
                let dx = *px - o[0];
                let dy = *py - o[1];
                let r = if b == 0 { o[2] } else { o[3] };
                h[3 * j + b] = (dx * dx + dy * dy).sqrt() - r;
            }
        }
        // speed limit |v| <= 1 and |omega| <= 1 written smoothly
        h[6] = -(x[3] * x[3] + x[4] * x[4]) + 1.0;
        h[7] = -(x[5] * x[5]) + 1.0;
    }
}

/// Builds the problem (`N = 50`, `dt = 0.1`) and its initial state.
pub fn problem(hessian: ocp_sqp::HessianMode) -> (OcpProblem, ocp_sqp::SqpSettings, Vec<f64>) {
    let mut p = OcpProblem::new(AutoDiff(PushedBody {
        mass: 6.0,
        inertia: 1.0,
    }));
    p.parameters = vec![2.0, 2.3, 1.0, 0.9, 3.5, 1.5, 1.0, 0.9];
    let v = 2f64.sqrt() / 4.0;
    let times: Vec<f64> = vec![0.0, 5.0];
    let states = vec![
        0.0,
        0.0,
        0.0,
        v,
        v,
        0.0,
        0.0,
        0.0,
        5.0 * v,
        5.0 * v,
        0.0,
        v,
        v,
        0.0,
        0.0,
        0.0,
    ];
    p.reference = ReferenceTrajectory::new(8, 4, times, states, vec![]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[2.0, 2.2, 0.2, 0.3, 0.3, 0.1, 0.1, 0.1], &[0.01; 4])
            .unwrap(),
    )
    .unwrap();
    p.add_terminal_cost(
        "final",
        QuadraticTrackingCost::terminal(nalgebra::DMatrix::from_diagonal(
            &nalgebra::DVector::from_row_slice(&[150.0, 150.0, 3.0, 3.0, 3.0, 8.0, 0.0, 0.0]),
        ))
        .unwrap(),
    )
    .unwrap();
    let bounds = [
        (BoundTarget::Input(0), 0.0, 70.0),
        (BoundTarget::Input(1), 0.0, 70.0),
        (BoundTarget::Input(2), -1.0, 1.0),
        (BoundTarget::Input(3), -1.0, 1.0),
        (BoundTarget::State(6), -0.25, 0.25),
        (BoundTarget::State(7), -0.25, 0.25),
    ];
    p.add_soft_constraint(
        "bounds",
        BoxConstraint::new(8, 4, &bounds).unwrap(),
        RelaxedBarrier::new(0.1, 0.01).unwrap(),
    )
    .unwrap();
    p.add_soft_constraint(
        "clearances",
        AutoDiff(Clearances),
        RelaxedBarrier::new(0.8, 0.05).unwrap(),
    )
    .unwrap();
    let settings = ocp_sqp::SqpSettings::default()
        .with_horizon(50, 0.1)
        .with_hessian(hessian)
        .with_max_iterations(300);
    (p, settings, vec![0.0; 8])
}
