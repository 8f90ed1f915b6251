//! Set-ups that are valid but cannot work (`loco-manip check`).

use super::{robot_footprint, Scenario};
use crate::robots::Face;

/// Gravity (m/s^2) for the breakaway estimate.
const G: f64 = 9.81;

pub(crate) fn scenario_warnings(s: &Scenario) -> Vec<String> {
    let mut w = Vec::new();
    let obj = &s.object;
    let (l, wd) = (obj.length(), obj.width());
    let sites = s.contact_sites();

    // Frictionless ground: a push direction without its opposite cannot be braked.
    if obj.ground_friction == 0.0 {
        let has = |f: Face| s.robots.iter().any(|r| r.face == f);
        let mut missing = Vec::new();
        // A robot on -x pushes along +x; braking +x motion needs one on +x (pushing along -x).
        if has(Face::MinusX) && !has(Face::PlusX) {
            missing.push("-x");
        }
        if has(Face::PlusX) && !has(Face::MinusX) {
            missing.push("+x");
        }
        if has(Face::MinusY) && !has(Face::PlusY) {
            missing.push("-y");
        }
        if has(Face::PlusY) && !has(Face::MinusY) {
            missing.push("+y");
        }
        if !missing.is_empty() {
            w.push(format!(
                "object.ground_friction is 0 and no robot can push along {} (body frame): nothing can brake the object against the pushes, so it cannot stop at the goal",
                missing.join(", ")
            ));
        }
    }

    // Pushing toward the goal: direction, and force against breakaway.
    let (sx, sy, syaw) = (obj.start[0], obj.start[1], obj.start[2]);
    let (dx, dy) = (obj.goal[0] - sx, obj.goal[1] - sy);
    let dist = dx.hypot(dy);
    let yaw_off = crate::planner::reference::wrap_angle(obj.goal[2] - syaw).abs();
    if dist <= s.goal_tolerance_m && yaw_off <= s.goal_tolerance_rad {
        w.push(format!(
            "the start is already within goal_tolerance_m = {} m and goal_tolerance_rad = {} rad of the goal ({dist:.3} m, {yaw_off:.3} rad off): the run counts as reached once it has stayed there 1 s",
            s.goal_tolerance_m, s.goal_tolerance_rad
        ));
    }
    if dist > s.goal_tolerance_m {
        let (sn, cs) = syaw.sin_cos();
        let u = [(cs * dx + sn * dy) / dist, (-sn * dx + cs * dy) / dist];
        let along: Vec<f64> = sites
            .iter()
            .map(|c| c.normal[0] * u[0] + c.normal[1] * u[1])
            .collect();
        if along.iter().all(|a| *a <= 1e-9) {
            w.push(format!(
                "no robot can push toward the goal: in the body frame at the start the goal lies along ({:.2}, {:.2}) and the robots push along {}",
                u[0],
                u[1],
                sites
                    .iter()
                    .map(|c| format!("({:.0}, {:.0})", c.normal[0], c.normal[1]))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        } else {
            let capacity: f64 = s
                .robots
                .iter()
                .zip(&along)
                .map(|(r, a)| {
                    let grip = r.foot_friction * r.model_data().mass_kg * G;
                    s.planner.f_max_n.min(grip) * a.max(0.0)
                })
                .sum();
            let breakaway = obj.ground_friction * obj.mass_kg * G;
            if capacity <= breakaway {
                w.push(format!(
                    "the robots can push at most {capacity:.1} N toward the goal (f_max_n and foot grip), but the object needs ground_friction * m g = {breakaway:.1} N to break free"
                ));
            }
        }
    }
    for (i, r) in s.robots.iter().enumerate() {
        if r.foot_friction == 0.0 {
            w.push(format!(
                "robots[{i}].foot_friction is 0: the robot cannot push at all"
            ));
        }
    }

    // Robots sharing a face.
    for i in 0..s.robots.len() {
        for k in i + 1..s.robots.len() {
            let (a, b) = (&s.robots[i], &s.robots[k]);
            if a.face != b.face {
                continue;
            }
            let ra = [a.offset_m + a.d_range_m[0], a.offset_m + a.d_range_m[1]];
            let rb = [b.offset_m + b.d_range_m[0], b.offset_m + b.d_range_m[1]];
            if ra[0] < rb[1] && rb[0] < ra[1] {
                w.push(format!(
                    "robots[{i}] and robots[{k}] share face {} with overlapping contact ranges [{:.3}, {:.3}] and [{:.3}, {:.3}] along it: nothing keeps them apart",
                    a.face.name(),
                    ra[0],
                    ra[1],
                    rb[0],
                    rb[1]
                ));
            }
            let half_widths = 0.5 * (a.model_data().footprint_m[1] + b.model_data().footprint_m[1]);
            if (a.offset_m - b.offset_m).abs() < half_widths {
                w.push(format!(
                    "robots[{i}] and robots[{k}] on face {} start {:.3} m apart along it, less than their half widths {half_widths:.3} m: they stand in each other's way",
                    a.face.name(),
                    (a.offset_m - b.offset_m).abs()
                ));
            }
        }
    }

    // Barriers at the start and the goal (static obstacles for the goal and the pairs).
    let r_fp = obj.enclosing_radius();
    for (j, o) in s.obstacles.iter().enumerate() {
        let rjm = s.barrier_radius_object(j);
        let ds = (o.position[0] - sx).hypot(o.position[1] - sy);
        if ds < rjm {
            w.push(format!(
                "the object starts inside obstacles[{j}]'s barrier (centre {ds:.3} m away, barrier radius {rjm:.3} m = radius + footprint radius {r_fp:.3} + margin): its CBF is violated from the first tick"
            ));
        }
        for (i, _) in s.robots.iter().enumerate() {
            let rjr = s.barrier_radius_robot(j, i);
            let c = robot_footprint(&s.robots[i], l, wd, obj.start, 0.0).centre;
            let d = (o.position[0] - c[0]).hypot(o.position[1] - c[1]);
            if d < rjr {
                w.push(format!(
                    "robots[{i}] starts inside obstacles[{j}]'s robot barrier ({d:.3} m < {rjr:.3} m): its CBF is violated from the first tick"
                ));
            }
        }
        if !o.is_static() {
            continue;
        }
        let dg = (o.position[0] - obj.goal[0]).hypot(o.position[1] - obj.goal[1]);
        if dg < rjm {
            w.push(format!(
                "the goal lies inside obstacles[{j}]'s barrier (centre {dg:.3} m away, barrier radius {rjm:.3} m): the object CBF keeps the object from reaching it"
            ));
        }
        for (i, _) in s.robots.iter().enumerate() {
            let rjr = s.barrier_radius_robot(j, i);
            let c = robot_footprint(&s.robots[i], l, wd, obj.goal, 0.0).centre;
            let d = (o.position[0] - c[0]).hypot(o.position[1] - c[1]);
            if d < rjr {
                w.push(format!(
                    "at the goal robots[{i}] would stand inside obstacles[{j}]'s robot barrier ({d:.3} m < {rjr:.3} m): its CBF keeps the object from reaching the goal"
                ));
            }
        }
        for k in j + 1..s.obstacles.len() {
            let p = &s.obstacles[k];
            if !p.is_static() {
                continue;
            }
            let rkm = s.barrier_radius_object(k);
            let d = (o.position[0] - p.position[0]).hypot(o.position[1] - p.position[1]);
            if d < rjm + rkm {
                w.push(format!(
                    "the barrier circles of obstacles[{j}] and obstacles[{k}] overlap (centres {d:.3} m apart, barrier radii {rjm:.3} + {rkm:.3} m): the gap between them is closed to the object, and a local planner can get trapped against them"
                ));
            }
        }
    }

    // A family declared hard while it is switched off: the declaration does nothing.
    {
        use crate::planner::config::ConstraintFamily as F;
        let p = &s.planner;
        for (family, on) in [
            (F::Clf, p.clf),
            (F::ObjectCbf, p.object_cbf),
            (F::RobotCbf, p.robot_cbf),
        ] {
            let key = family.key();
            if !on && p.hard.contains(&family) {
                w.push(format!(
                    "planner.hard lists \"{key}\" but planner.{key} = false: the family is off, so nothing is enforced"
                ));
            }
        }
    }

    // Planner work: one SQP iteration on B1's 50 nodes takes about 0.2 ms on this project's
    // machines, and the cost grows with nodes x iterations x rate.
    {
        let p = &s.planner;
        let work = p.horizon_nodes() as f64 * p.sqp_iterations_per_tick as f64 * p.rate_hz;
        // 50 nodes x 1 iteration x 100 Hz = 5000 (the default) runs at about 40x real time.
        let slowdown = work / 5000.0 * 0.025;
        if slowdown > 1.0 {
            w.push(format!(
                "planner: {} nodes x {} SQP iterations a tick x {} Hz is about {:.0} times the default's work: expect roughly {slowdown:.0} s of planning a simulated second",
                p.horizon_nodes(),
                p.sqp_iterations_per_tick,
                p.rate_hz,
                work / 5000.0
            ));
        }
    }

    // Simulator work: the object's friction is summed over the grid's cells at every physics
    // step. The default (1 ms steps, 20 x 20 cells) takes about 4 ms a simulated second;
    // measured, 100 times the steps or 100 times the cells about 0.45 s, both together 40 s.
    {
        let work = (1e-3 / s.sim.physics_dt_s) * (s.sim.friction_grid as f64 / 20.0).powi(2);
        let seconds = work * 0.004;
        if seconds > 1.0 {
            w.push(format!(
                "sim: physics_dt_s = {} s with a {}-cell friction_grid is about {work:.0} times the default's work: expect roughly {seconds:.0} s of simulation a simulated second",
                s.sim.physics_dt_s, s.sim.friction_grid
            ));
        }
    }

    // Timing.
    let t_ref = s.reference_time_s();
    if t_ref > s.duration_s {
        w.push(format!(
            "duration_s = {} s is shorter than the reference's {t_ref:.1} s from start to goal at v_avg / omega_avg",
            s.duration_s
        ));
    }
    let ratio = s.planner.tick_s() / s.sim.physics_dt_s;
    if ratio < 1.0 - 1e-9 {
        w.push(format!(
            "sim.physics_dt_s = {} s is longer than the planner tick {} s",
            s.sim.physics_dt_s,
            s.planner.tick_s()
        ));
    } else if (ratio - ratio.round()).abs() > 1e-6 * ratio {
        w.push(format!(
            "the planner tick {} s is not a whole number of physics steps ({} s)",
            s.planner.tick_s(),
            s.sim.physics_dt_s
        ));
    }
    w
}
