//! B1 of `BENCHMARKS.md`: the planner's OCP at one instant, every term on, fixed so any solver
//! can reproduce it.

use ocp_core::{OcpError, OcpProblem};
use ocp_sqp::{Convexify, HessianMode, SqpSettings};

use crate::object::InertialParams;
use crate::planner::{
    build_problem, FrictionPrediction, ObjectModel, ParamLayout, PlannerConfig, PlannerLayout,
};
use crate::robots::ContactSite;

/// Reference speed along each axis, `sqrt(2)/4` exactly.
pub const B1_SPEED: f64 = std::f64::consts::SQRT_2 / 4.0;
/// The static obstacles.
pub const B1_OBSTACLES: [[f64; 2]; 2] = [[2.0, 2.3], [3.5, 1.5]];

/// B1's planner settings: SPEC 3.9 with Table 1's CBF `eps = 0.5`, and none of the closed-loop
/// planner's additions that change the OCP (the CLF does not yield to the barriers and the robot
/// barriers are not saturated: B1 is defined, and measured by the peers, without them).
pub fn b1_config() -> PlannerConfig {
    PlannerConfig {
        cbf_eps: 0.5,
        clf_yield: 1.0,
        terminal_clearance: false,
        // BENCHMARKS.md's weights: `r` on every input.
        r_force: None,
        // BENCHMARKS.md's robot CBF rows `Bdot + alpha B`, not saturated.
        robot_cbf_saturation: 0.0,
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
            friction: FrictionPrediction::Tracking,
            contact_lag_s: None,
        },
        object_radii: vec![1.0, 1.0],
        robot_radii: vec![vec![0.9, 0.9], vec![0.9, 0.9]],
        f_max: vec![70.0, 70.0],
        d_range: vec![[-0.25, 0.25], [-0.25, 0.25]],
        robot_footprints: None,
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

/// Gauss-Newton iterations before the exact-Hessian modes take over in B1's cold solve
/// ([`b1_cold_settings`]). From B1's cold start every count from 4 to 30 converged to the same
/// optimum faster than none; 8 was among the fastest in both exact modes (docs/performance.md,
/// session 16).
pub const B1_COLD_WARMUP: usize = 8;

/// [`b1_settings`] for a cold solve: in the exact-Hessian modes the first [`B1_COLD_WARMUP`]
/// iterations take the Gauss-Newton Hessian ([`SqpSettings::gauss_newton_warmup`]). Set the
/// warm-up back to 0 before warm-started real-time iterations.
pub fn b1_cold_settings(hessian: HessianMode) -> SqpSettings {
    SqpSettings {
        gauss_newton_warmup: B1_COLD_WARMUP,
        ..b1_settings(hessian)
    }
}

/// Obstacle `j` of B1 and of its scaling extension: B1's two, then a grid off the diagonal path.
pub fn b1_obstacle(j: usize) -> [f64; 2] {
    if j < 2 {
        return B1_OBSTACLES[j];
    }
    let k = j - 2;
    let along = 1.0 + 0.5 * (k / 2) as f64;
    let side = if k.is_multiple_of(2) { 1.6 } else { -1.6 };
    // Points along the diagonal (the path), moved off it perpendicular by `side`.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    [along - side * s, along + side * s]
}

/// B1's solver settings in the given Hessian mode: 50 nodes of 0.1 s, B1's convergence test,
/// and the stage blocks projected only where the subproblem is indefinite in both exact modes
/// ([`Convexify::WhenIndefinite`]: the planner's problem needs no projection near its
/// optimum, and so converges in 23 objective-exact iterations against 34 with every block
/// projected, re-measured in session 22; docs/performance.md, session 13).
pub fn b1_settings(hessian: HessianMode) -> SqpSettings {
    SqpSettings {
        max_iterations: 300,
        tol_step: 1e-6,
        tol_cost: 1e-9,
        tol_defect: 1e-8,
        convexify: Convexify::WhenIndefinite,
        ..SqpSettings::default()
    }
    .with_horizon(50, 0.1)
    .with_hessian(hessian)
}

/// B1's layout extended for `planner/scaling/robots_{R}_obstacles_{O}` (`BENCHMARKS.md`,
/// Scaling): `robots` robots spread over the object's four faces and `obstacles` obstacles.
///
/// Robot `k` pushes on face `k mod 4`, in the order of B1's two robots and then on round the
/// square: the faces with inward normals `(1, 0)`, `(0, 1)`, `(-1, 0)`, `(0, -1)`, each with its
/// tangent the normal turned by +90 degrees (B1's two sites are faces 0 and 1). The `m` robots
/// of one face split it into `m` equal segments: robot `s` of the face has its contact origin at
/// the centre of segment `s` and `d` range `+-0.25 / m`, the segment's half-width, so no two
/// robots coincide and every contact stays on the face. Every robot has B1's standoff `0.35`
/// and largest push `70`.
///
/// Obstacle `j` sits at [`b1_obstacle`]`(j)` (set by [`b1_problem_with`]): B1's two, then the
/// grid off the straight path; every obstacle has B1's radii `R_jm = 1.0`, `R_jr = 0.9`.
///
/// `scaling_layout(2, 2)` equals [`b1_layout`].
///
/// # Panics
/// If `robots` is zero.
pub fn scaling_layout(robots: usize, obstacles: usize) -> PlannerLayout {
    assert!(robots > 0, "scaling_layout needs at least one robot");
    const HALF: f64 = 0.25;
    const NORMALS: [[f64; 2]; 4] = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]];
    let mut sites = Vec::with_capacity(robots);
    let mut d_range = Vec::with_capacity(robots);
    for k in 0..robots {
        let face = k % 4;
        // Robots on this face, and this robot's slot among them.
        let on_face = (robots - face).div_ceil(4);
        let slot = k / 4;
        let normal = NORMALS[face];
        let tangent = [-normal[1], normal[0]];
        let half_width = HALF / on_face as f64;
        let offset = -HALF + (2 * slot + 1) as f64 * half_width;
        sites.push(ContactSite {
            normal,
            tangent,
            origin: [
                -HALF * normal[0] + offset * tangent[0],
                -HALF * normal[1] + offset * tangent[1],
            ],
            standoff: 0.35,
        });
        d_range.push([-half_width, half_width]);
    }
    PlannerLayout {
        model: ObjectModel {
            nominal: InertialParams::from_physical(6.0, 1.0, [0.0, 0.0]),
            sites,
            lambda: 3.0,
            contact_range: None,
            friction: FrictionPrediction::Tracking,
            contact_lag_s: None,
        },
        object_radii: vec![1.0; obstacles],
        robot_radii: vec![vec![0.9; obstacles]; robots],
        f_max: vec![70.0; robots],
        d_range,
        robot_footprints: None,
    }
}

#[cfg(test)]
mod scaling_tests {
    use super::*;

    #[test]
    fn scaling_layout_2_2_is_b1() {
        let (a, b) = (scaling_layout(2, 2), b1_layout());
        assert_eq!(a.model.sites.len(), b.model.sites.len());
        for (s, t) in a.model.sites.iter().zip(&b.model.sites) {
            for i in 0..2 {
                assert_eq!(s.normal[i], t.normal[i]);
                assert_eq!(s.tangent[i], t.tangent[i]);
                assert_eq!(s.origin[i], t.origin[i]);
            }
            assert_eq!(s.standoff, t.standoff);
        }
        assert_eq!(a.d_range, b.d_range);
        assert_eq!(a.f_max, b.f_max);
        assert_eq!(a.object_radii, b.object_radii);
        assert_eq!(a.robot_radii, b.robot_radii);
    }

    #[test]
    fn scaling_layout_contacts_stay_on_their_faces_and_apart() {
        for robots in 1..=9 {
            let layout = scaling_layout(robots, 3);
            assert_eq!(layout.model.sites.len(), robots);
            assert_eq!(layout.robot_radii.len(), robots);
            assert!(layout.robot_radii.iter().all(|r| r.len() == 3));
            let mut centres = Vec::new();
            for (site, range) in layout.model.sites.iter().zip(&layout.d_range) {
                for d in [range[0], range[1]] {
                    let p = site.point(d);
                    // On the face: along the normal at -0.25, along the tangent within +-0.25.
                    let across = p[0] * site.normal[0] + p[1] * site.normal[1];
                    let along = p[0] * site.tangent[0] + p[1] * site.tangent[1];
                    assert!((across + 0.25).abs() < 1e-12, "{robots}: {p:?}");
                    assert!(along.abs() <= 0.25 + 1e-12, "{robots}: {p:?}");
                }
                centres.push(site.point(0.0));
            }
            for i in 0..robots {
                for j in 0..i {
                    let (a, b) = (centres[i], centres[j]);
                    assert!(
                        (a[0] - b[0]).hypot(a[1] - b[1]) > 0.1,
                        "{robots}: {i} and {j}"
                    );
                }
            }
        }
    }
}
