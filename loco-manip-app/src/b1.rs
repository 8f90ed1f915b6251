//! B1 of `BENCHMARKS.md`: the planner's OCP at one instant, every term on, fixed so any solver
//! can reproduce it.

use ocp_core::{OcpError, OcpProblem};
use ocp_sqp::{HessianMode, SqpSettings};

use crate::object::InertialParams;
use crate::planner::{build_problem, ObjectModel, ParamLayout, PlannerConfig, PlannerLayout};
use crate::robots::ContactSite;

/// Reference speed along each axis, `sqrt(2)/4` exactly.
pub const B1_SPEED: f64 = std::f64::consts::SQRT_2 / 4.0;
/// The static obstacles.
pub const B1_OBSTACLES: [[f64; 2]; 2] = [[2.0, 2.3], [3.5, 1.5]];

/// B1's planner settings: SPEC 3.9 with Table 1's CBF `eps = 0.5`.
pub fn b1_config() -> PlannerConfig {
    PlannerConfig {
        cbf_eps: 0.5,
        ..PlannerConfig::default()
    }
}

/// B1's team and obstacles.
pub fn b1_layout() -> PlannerLayout {
    let sites = vec![
        ContactSite {
            normal: [1.0, 0.0],
            tangent: [0.0, 1.0],
            origin: [-0.25, 0.0],
            standoff: 0.35,
        },
        ContactSite {
            normal: [0.0, 1.0],
            tangent: [-1.0, 0.0],
            origin: [0.0, -0.25],
            standoff: 0.35,
        },
    ];
    PlannerLayout {
        model: ObjectModel {
            nominal: InertialParams::from_physical(6.0, 1.0, [0.0, 0.0]),
            sites,
            lambda: 3.0,
            contact_range: None,
        },
        object_radii: vec![1.0, 1.0],
        robot_radii: vec![vec![0.9, 0.9], vec![0.9, 0.9]],
        f_max: vec![70.0, 70.0],
        d_range: vec![[-0.25, 0.25], [-0.25, 0.25]],
    }
}

/// B1's problem with its reference and parameters set.
///
/// # Errors
/// Only if the problem definition itself is inconsistent (a bug).
pub fn b1_problem() -> Result<OcpProblem, OcpError> {
    b1_problem_with(&b1_config(), &b1_layout(), 50, 0.1)
}

/// B1's problem for another layout or grid (the scaling benchmarks): reference
/// `q_ref(s) = (v s, v s, 0)`, `qdot_ref = (v, v, 0)`, `d_ref = 0` at `t_k = k dt`; obstacles
/// static at B1's positions, then on a grid off the straight path for more.
///
/// # Errors
/// Only if the problem definition itself is inconsistent (a bug).
pub fn b1_problem_with(
    config: &PlannerConfig,
    layout: &PlannerLayout,
    nodes: usize,
    dt: f64,
) -> Result<OcpProblem, OcpError> {
    let mut problem = build_problem(config, layout)?;
    let nx = layout.model.nx();
    let mut times = Vec::with_capacity(nodes + 1);
    let mut states = Vec::with_capacity((nodes + 1) * nx);
    for k in 0..=nodes {
        let t = k as f64 * dt;
        times.push(t);
        let mut x = vec![0.0; nx];
        x[0] = B1_SPEED * t;
        x[1] = B1_SPEED * t;
        x[3] = B1_SPEED;
        x[4] = B1_SPEED;
        states.extend(x);
    }
    problem.reference.set(&times, &states, &[])?;
    for j in 0..layout.obstacles() {
        ParamLayout::set_obstacle(&mut problem.parameters, j, b1_obstacle(j), [0.0, 0.0]);
    }
    Ok(problem)
}

/// Obstacle `j` of B1 and of its scaling extension: B1's two, then a grid off the diagonal path.
pub fn b1_obstacle(j: usize) -> [f64; 2] {
    if j < 2 {
        return B1_OBSTACLES[j];
    }
    let k = j - 2;
    let along = 1.0 + 0.5 * (k / 2) as f64;
    let side = if k % 2 == 0 { 1.6 } else { -1.6 };
    // Points along the diagonal (the path), moved off it perpendicular by `side`.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    [along - side * s, along + side * s]
}

/// B1's solver settings in the given Hessian mode: 50 nodes of 0.1 s, B1's convergence test.
pub fn b1_settings(hessian: HessianMode) -> SqpSettings {
    SqpSettings {
        max_iterations: 300,
        tol_step: 1e-6,
        tol_cost: 1e-9,
        tol_defect: 1e-8,
        ..SqpSettings::default()
    }
    .with_horizon(50, 0.1)
    .with_hessian(hessian)
}
