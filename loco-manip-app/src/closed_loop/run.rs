//! A scenario run at `ideal` fidelity: the planner's forces act on the simulated object at the
//! planned contact points, as perfect actuators would (SPEC 5).
//!
//! Timing: the physics steps at `sim.physics_dt_s` (1 kHz by default); the planner ticks at
//! `planner.rate_hz` on the state the simulator has at that instant (plus the configured
//! estimate noise) and its plan acts at once (no computation delay is simulated). Between ticks
//! each robot applies the plan's force of the current interval at the plan's contact point
//! interpolated in time. The robots stand behind their contact points (`Rc_i` of SPEC 3.3),
//! facing the face they push.

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::closed_loop::full::FullTeam;
use crate::closed_loop::record::*;
use crate::object::InertialParams;
use crate::planner::adaptive::GRAVITY;
use crate::planner::reference::wrap_angle;
use crate::planner::{
    FrictionPrediction, ObjectModel, ObstacleObservation, Planner, PlannerLayout,
    PlannerSolverSettings,
};
use crate::robots::ContactSite;
use crate::scenario::{Fidelity, Scenario};
use crate::sim::contact::object_obstacle_push_back;
use crate::sim::geometry::{rect_circle_signed_distance, Rect};
use crate::sim::{
    AppliedForce, BodySettings, ContactSettings, ObjectBody, Obstacle, MAX_OBJECT_SPEED_MPS,
    MAX_OBJECT_SPIN_RADPS,
};

/// The controller friction of SPEC 4 that bounds what a robot may be asked to push.
pub const CONTROLLER_FRICTION: f64 = 0.6;

/// How to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Threads for the planner's stage-wise work ([`PlannerSolverSettings::threads`]): the run
    /// is the same bits with any number, only faster. Default 1.
    pub threads: usize,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            progress: false,
            threads: 1,
        }
    }
}

/// Why a run could not be done (bad set-up that passed validation, or a planner misuse).
#[derive(thiserror::Error)]
pub enum RunError {
    /// The simulator rejected the set-up.
    #[error("simulator: {0}")]
    Sim(#[from] crate::sim::SimError),
    /// The planner could not be built or ticked.
    #[error("planner: {0}")]
    Planner(#[from] ocp_sqp::SqpError),
    /// The simulation diverged (a state became non-finite, or the object faster than the
    /// simulator resolves): reported, never continued. `log` holds the run up to then (its
    /// summary's `stopped` says why).
    #[error("{message}")]
    Diverged {
        /// What diverged, when.
        message: String,
        /// The records and summary up to the divergence.
        log: Box<RunLog>,
    },
    /// The scenario asks for something this build cannot run.
    #[error("{0}")]
    Unsupported(String),
}

/// Written by hand so that a diverged run's error shows its message and summary, not every
/// tick of its log (an `expect` on a run would print thousands of records).
impl std::fmt::Debug for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sim(e) => f.debug_tuple("Sim").field(e).finish(),
            Self::Planner(e) => f.debug_tuple("Planner").field(e).finish(),
            Self::Diverged { message, log } => f
                .debug_struct("Diverged")
                .field("message", message)
                .field("summary", &log.summary)
                .field("ticks", &log.ticks.len())
                .finish_non_exhaustive(),
            Self::Unsupported(m) => f.debug_tuple("Unsupported").field(m).finish(),
        }
    }
}

/// The planner's view of a scenario's team and obstacles.
pub fn planner_layout(scenario: &Scenario) -> PlannerLayout {
    let cfg = &scenario.planner;
    let com = cfg.nominal_com_offset_m;
    let m = cfg.nominal_mass_kg;
    let i_com = cfg.nominal_inertia_kgm2 - m * (com[0] * com[0] + com[1] * com[1]);
    let models = scenario.robot_models();
    let n_obs = scenario.obstacles.len();
    PlannerLayout {
        model: ObjectModel {
            nominal: InertialParams::from_physical(m, i_com, com),
            sites: scenario.contact_sites(),
            lambda: cfg.lambda,
            contact_range: Some(scenario.robots.iter().map(|r| r.d_range_m).collect()),
            friction: FrictionPrediction::new(
                cfg.friction_rest_damping,
                cfg.friction_on_motion,
                cfg.friction_damping_scale,
            ),
            contact_lag_s: (cfg.contact_lag_s > 0.0).then_some(cfg.contact_lag_s),
        },
        object_radii: (0..n_obs)
            .map(|j| scenario.barrier_radius_object(j) + cfg.cbf_tightening_m)
            .collect(),
        robot_radii: (0..models.len())
            .map(|i| {
                (0..n_obs)
                    .map(|j| scenario.barrier_radius_robot(j, i) + cfg.cbf_tightening_m)
                    .collect()
            })
            .collect(),
        f_max: models
            .iter()
            .map(|r| cfg.f_max_n.min(CONTROLLER_FRICTION * r.mass_kg * GRAVITY))
            .collect(),
        d_range: scenario.robots.iter().map(|r| r.d_range_m).collect(),
        robot_footprints: Some(models.iter().map(|r| r.footprint_m).collect()),
    }
}

/// The scenario's barrier radii `R_jm` (per obstacle) and `R_jr` (per robot and obstacle).
struct Radii {
    object: Vec<f64>,
    robots: Vec<Vec<f64>>,
}

/// The contact coordinate (m along the face from its origin) of a robot whose front is at
/// `front` (world), for an object at `q`; NaN when the front is more than `max_gap` outside
/// the face.
fn measured_contact(site: &ContactSite, front: [f64; 2], q: [f64; 3], max_gap: f64) -> f64 {
    let (s, c) = q[2].sin_cos();
    let (dx, dy) = (front[0] - q[0], front[1] - q[1]);
    let local = [c * dx + s * dy, -s * dx + c * dy];
    let rel = [local[0] - site.origin[0], local[1] - site.origin[1]];
    let gap = -(rel[0] * site.normal[0] + rel[1] * site.normal[1]);
    if gap <= max_gap {
        rel[0] * site.tangent[0] + rel[1] * site.tangent[1]
    } else {
        f64::NAN
    }
}

/// Gaussian sample by Box-Muller (keeps the dependency list short).
fn gaussian(rng: &mut StdRng, std: f64) -> f64 {
    if std == 0.0 {
        return 0.0;
    }
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    std * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A robot's footprint when its contact coordinate is `d` on an object at pose `q`.
fn robot_rect(site: &ContactSite, size: [f64; 2], q: [f64; 3], d: f64) -> Rect {
    let (s, c) = q[2].sin_cos();
    let b = site.robot_centre(d);
    let n = site.normal;
    Rect {
        centre: [q[0] + c * b[0] - s * b[1], q[1] + s * b[0] + c * b[1]],
        yaw: (s * n[0] + c * n[1]).atan2(c * n[0] - s * n[1]),
        half: [0.5 * size[0], 0.5 * size[1]],
    }
}

/// Runs a scenario at `ideal` fidelity and records it.
///
/// # Errors
/// [`RunError`] when the simulator or planner cannot be set up, or the scenario asks for the
/// `full` fidelity (not in this build yet).
pub fn run_scenario(scenario: &Scenario, options: RunOptions) -> Result<RunLog, RunError> {
    let wall = Instant::now();
    let cfg = &scenario.planner;
    let layout = planner_layout(scenario);
    // Barriers are reported with the scenario's radii (the planner's may be tightened).
    let n_obs = scenario.obstacles.len();
    let radii = Radii {
        object: (0..n_obs)
            .map(|j| scenario.barrier_radius_object(j))
            .collect(),
        robots: (0..scenario.robots.len())
            .map(|i| {
                (0..n_obs)
                    .map(|j| scenario.barrier_radius_robot(j, i))
                    .collect()
            })
            .collect(),
    };
    let sites = layout.model.sites.clone();
    let nr = sites.len();
    let models = scenario.robot_models();
    let robot_sizes: Vec<[f64; 2]> = models.iter().map(|m| m.footprint_m).collect();
    let robot_heights: Vec<f64> = models.iter().map(|m| m.nominal_height_m).collect();
    let half = [
        0.5 * scenario.object.length(),
        0.5 * scenario.object.width(),
    ];
    let mut planner = Planner::new(
        cfg.clone(),
        layout.clone(),
        scenario.object.goal,
        [scenario.goal_tolerance_m, scenario.goal_tolerance_rad],
        half,
        PlannerSolverSettings {
            threads: options.threads.max(1),
            ..PlannerSolverSettings::default()
        },
    )?;
    let settings = BodySettings {
        grid_cells: [scenario.sim.friction_grid; 2],
        ..BodySettings::default()
    };
    let mut body = ObjectBody::new(
        scenario.object.properties(),
        scenario.object.start,
        settings,
    )?;
    let obstacles: Vec<Obstacle> = scenario.obstacles.iter().map(|o| o.to_obstacle()).collect();
    let contact = ContactSettings::default();
    let mut rng = StdRng::seed_from_u64(scenario.seed);
    let noise = &scenario.sim;
    let full = scenario.fidelity == Fidelity::Full;
    let mut team = full.then(|| {
        FullTeam::new(scenario, &sites, scenario.sim.physics_dt_s).with_push_limits(&layout.f_max)
    });
    let mut robot_rng = StdRng::seed_from_u64(scenario.seed.wrapping_add(0x9e37_79b9));

    let dt = scenario.sim.physics_dt_s;
    let tick = 1.0 / cfg.rate_hz;
    let steps_per_tick = ((tick / dt).round() as usize).max(1);
    let total_steps = (scenario.duration_s / dt).round() as usize;
    let progress = options.progress.then(|| {
        let bar = ProgressBar::new(total_steps as u64 / steps_per_tick as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{msg:20} [{bar:40}] {pos}/{len} ticks, {elapsed} ({eta} left)",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar.set_message(scenario.name.clone());
        bar
    });

    // Reserve for the whole run, capped: a run may stop early at the goal.
    let mut ticks: Vec<TickRecord> =
        Vec::with_capacity((total_steps / steps_per_tick + 1).min(1 << 16));
    let mut observations = vec![
        ObstacleObservation {
            position: [0.0; 2],
            velocity: [0.0; 2],
        };
        obstacles.len()
    ];
    let mut applied: Vec<AppliedForce> = Vec::with_capacity(nr + obstacles.len());
    let mut x_plan = vec![0.0; layout.model.nx()];
    let mut u_plan = vec![0.0; 2 * nr];
    // The robots' measured pushes summed over the physics steps since the last tick (full).
    let mut push_sum = vec![0.0; nr];
    let mut push_mean = vec![0.0; nr];
    let mut push_steps = 0usize;
    let mut contact_meas = vec![0.0; nr];
    let contact_gap_m = planner.config().contact_from_robots_gap_m;
    let mut collisions = Collisions::default();
    let mut object_touching = vec![false; obstacles.len()];
    let mut robot_touching = vec![vec![false; obstacles.len()]; nr];
    let mut min_clear_object = f64::INFINITY;
    let mut min_clear_robots = vec![f64::INFINITY; nr];
    let mut min_barrier_object = f64::INFINITY;
    let mut min_barrier_robots = vec![f64::INFINITY; nr];
    let mut path_length = 0.0;
    let mut solve_ms = Vec::new();
    let mut failures = 0;
    let mut inside_since: Option<f64> = None;
    let mut time_to_goal = None;
    let goal = scenario.object.goal;
    let within = |q: [f64; 3]| {
        (q[0] - goal[0]).hypot(q[1] - goal[1]) <= scenario.goal_tolerance_m
            && wrap_angle(q[2] - goal[2]).abs() <= scenario.goal_tolerance_rad
    };

    // Why the run stopped before its end, when its simulation diverged: the records up to
    // then are still returned (RunError::Diverged), for a look at what went wrong.
    let mut stopped: Option<String> = None;
    // The object's pose after the last step that stayed finite and resolvable.
    let mut last_pose = body.q();
    let mut step = 0usize;
    while step <= total_steps {
        let t = step as f64 * dt;
        if step.is_multiple_of(steps_per_tick) {
            // Planner tick on the (noisy) estimate.
            let q = body.q();
            let qd = body.qdot();
            let q_est = [
                q[0] + gaussian(&mut rng, noise.position_noise_std_m),
                q[1] + gaussian(&mut rng, noise.position_noise_std_m),
                q[2] + gaussian(&mut rng, noise.yaw_noise_std_rad),
            ];
            let qd_est = [
                qd[0] + gaussian(&mut rng, noise.velocity_noise_std_mps),
                qd[1] + gaussian(&mut rng, noise.velocity_noise_std_mps),
                qd[2] + gaussian(&mut rng, noise.omega_noise_std_radps),
            ];
            for (o, obs) in observations.iter_mut().zip(&obstacles) {
                let (p, v) = obs.state(t);
                o.position = p;
                o.velocity = v;
            }
            if team.is_some() && push_steps > 0 {
                for (m, s) in push_mean.iter_mut().zip(push_sum.iter_mut()) {
                    *m = *s / push_steps as f64;
                    *s = 0.0;
                }
                push_steps = 0;
                planner.set_measured_pushes(&push_mean);
            }
            if let Some(team) = team.as_ref() {
                // Each robot's front along its face, in the object's frame; NaN (keep the
                // plan's coordinate) for a robot whose front is not at its face.
                for (i, site) in sites.iter().enumerate() {
                    contact_meas[i] =
                        measured_contact(site, team.robot_front(i), q_est, contact_gap_m);
                }
                planner.set_measured_contacts(&contact_meas);
            }
            let result = planner.tick(t, q_est, qd_est, &observations)?;
            if let Some(team) = team.as_mut() {
                team.set_commands(t, planner.commands(), q_est);
            }
            let ms = result.solve_time.as_secs_f64() * 1e3;
            solve_ms.push(ms);
            if result.failed {
                failures += 1;
            }
            ticks.push(record_tick(
                t,
                &body,
                &planner,
                &obstacles,
                &sites,
                &robot_sizes,
                &robot_heights,
                &layout,
                &radii,
                ms,
                &result,
                team.as_ref(),
            ));
            if let Some(bar) = &progress {
                bar.inc(1);
            }
            // Goal: inside both tolerances for 1 s.
            if within(q) {
                let since = *inside_since.get_or_insert(t);
                if t - since >= 1.0 - 1e-9 {
                    time_to_goal = Some(since);
                    break;
                }
            } else {
                inside_since = None;
            }
        }
        if step == total_steps {
            break;
        }

        // Physics step: the robots' contact forces (full) or the plan's forces at the plan's
        // contact points (ideal).
        let plan = planner.plan();
        plan.state_at(t, &mut x_plan)?;
        plan.input_at(t, &mut u_plan)?;
        let q = body.q();
        // A robot cannot push beyond its face: the planned contact coordinate is clamped to the
        // allowed range (the planner's bound is soft and may be exceeded a little).
        for (i, d) in x_plan[6..6 + nr].iter_mut().enumerate() {
            *d = d.clamp(layout.d_range[i][0], layout.d_range[i][1]);
        }
        applied.clear();
        if let Some(team) = team.as_mut() {
            let (pos_std, yaw_std) = (noise.position_noise_std_m, noise.yaw_noise_std_rad);
            let (vel_std, om_std) = (noise.velocity_noise_std_mps, noise.omega_noise_std_radps);
            let rng = &mut robot_rng;
            team.step(t, dt, &body, &obstacles, &mut applied, |s| {
                let mut e = *s;
                for a in 0..2 {
                    e.position[a] += gaussian(rng, pos_std);
                    e.velocity[a] += gaussian(rng, vel_std);
                }
                e.rpy[2] += gaussian(rng, yaw_std);
                e.omega[2] += gaussian(rng, om_std);
                e
            });
            for (i, s) in push_sum.iter_mut().enumerate() {
                *s += team.measured_force(i);
            }
            push_steps += 1;
            if let Some((i, at)) = team.diverged {
                stopped = Some(format!(
                    "{}: robot {i}'s simulated state became non-finite at t = {at:.3} s",
                    scenario.file.display()
                ));
                break;
            }
        } else {
            let (s, c) = q[2].sin_cos();
            for (i, site) in sites.iter().enumerate() {
                let f = u_plan[i].max(0.0);
                let n = site.normal;
                applied.push(AppliedForce {
                    point_body: site.point(x_plan[6 + i]),
                    force_world: [f * (c * n[0] - s * n[1]), f * (s * n[0] + c * n[1])],
                });
            }
        }
        for (j, obs) in obstacles.iter().enumerate() {
            let touching = match object_obstacle_push_back(&body, obs, t, &contact) {
                Some(k) => {
                    applied.push(k.applied_on(q));
                    true
                }
                None => false,
            };
            if touching && !object_touching[j] {
                collisions.object_obstacle += 1;
            }
            object_touching[j] = touching;
        }
        body.step(dt, &applied, [0.0; 3]);
        let q_new = body.q();
        let v_new = body.qdot();
        let speed = v_new[0].hypot(v_new[1]);
        let finite = q_new.iter().chain(&v_new).all(|v| v.is_finite());
        if !finite || speed > MAX_OBJECT_SPEED_MPS || v_new[2].abs() > MAX_OBJECT_SPIN_RADPS {
            let push = u_plan[..nr].iter().fold(0.0f64, |m, f| m.max(*f));
            stopped = Some(format!(
                "{}: the object's simulated motion diverged at t = {:.3} s (speed {speed:.3e} m/s, spin {:.3e} rad/s; the plan pushes with up to {push:.3e} N): the planner's model does not fit this object (its nominal mass, inertia or friction?)",
                scenario.file.display(),
                t,
                v_new[2].abs()
            ));
            break;
        }
        last_pose = q_new;
        path_length += (q_new[0] - q[0]).hypot(q_new[1] - q[1]);
        step += 1;

        // Clearances and robot contacts at the new state.
        let tn = step as f64 * dt;
        let rect = body.footprint();
        for (j, obs) in obstacles.iter().enumerate() {
            let (o, _) = obs.state(tn);
            min_clear_object =
                min_clear_object.min(rect_circle_signed_distance(&rect, o, obs.radius_m));
            min_barrier_object =
                min_barrier_object.min((o[0] - q_new[0]).hypot(o[1] - q_new[1]) - radii.object[j]);
            for (i, site) in sites.iter().enumerate() {
                let rr = match team.as_ref() {
                    Some(team) => team.footprint(i),
                    None => robot_rect(site, robot_sizes[i], q_new, x_plan[6 + i]),
                };
                let clear = rect_circle_signed_distance(&rr, o, obs.radius_m);
                min_clear_robots[i] = min_clear_robots[i].min(clear);
                let rc = rr.centre;
                min_barrier_robots[i] = min_barrier_robots[i]
                    .min((o[0] - rc[0]).hypot(o[1] - rc[1]) - radii.robots[i][j]);
                let touching = clear < 0.0;
                if touching && !robot_touching[i][j] {
                    collisions.robot_obstacle += 1;
                }
                robot_touching[i][j] = touching;
            }
        }
    }
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }

    let simulated = step as f64 * dt;
    let q = last_pose;
    let wall_s = wall.elapsed().as_secs_f64();
    let psi = *planner.estimate();
    let robot_mpc = match team.as_ref() {
        Some(team) => {
            let (ms, failures) = team.mpc_stats();
            collisions.robot_obstacle = team.robot_obstacle_events;
            collisions.robot_robot = team.robot_robot_events;
            collisions.robot_object = team.robot_object_events;
            RobotMpcStats {
                solves: ms.len(),
                robots_fallen: team.fallen.iter().filter(|f| **f).count(),
                solve_ms: TimeStats::of(&ms),
                failures,
            }
        }
        None => RobotMpcStats {
            solves: 0,
            robots_fallen: 0,
            solve_ms: None,
            failures: 0,
        },
    };
    let summary = Summary {
        scenario: scenario.name.clone(),
        fidelity: if full { "full" } else { "ideal" }.into(),
        reached_goal: time_to_goal.is_some(),
        time_to_goal_s: time_to_goal,
        final_position_error_m: (q[0] - goal[0]).hypot(q[1] - goal[1]),
        final_yaw_error_rad: wrap_angle(q[2] - goal[2]).abs(),
        path_length_m: path_length,
        min_clearance_object_m: finite_or(min_clear_object),
        min_clearance_robots_m: min_clear_robots.into_iter().map(finite_or).collect(),
        min_barrier_object_m: finite_or(min_barrier_object),
        min_barrier_robots_m: min_barrier_robots.into_iter().map(finite_or).collect(),
        collisions,
        planner: PlannerStats {
            ticks: solve_ms.len(),
            solve_ms: TimeStats::of(&solve_ms),
            failures,
        },
        robot_mpc,
        psi_hat_final: psi.to_vec(),
        simulated_s: simulated,
        wall_s,
        real_time_factor: if wall_s > 0.0 {
            simulated / wall_s
        } else {
            0.0
        },
        stopped: stopped.clone(),
    };
    let log = RunLog {
        ticks,
        summary,
        object_size_m: [scenario.object.length(), scenario.object.width()],
        robot_sizes_m: robot_sizes,
        robot_names: scenario
            .robots
            .iter()
            .map(|r| format!("{:?}", r.model).to_lowercase())
            .collect(),
        obstacle_radii_m: scenario.obstacles.iter().map(|o| o.radius_m).collect(),
        obstacle_barrier_radii_m: radii.object.clone(),
        start: scenario.object.start,
        goal,
        goal_tolerance_m: scenario.goal_tolerance_m,
        footholds: team.map(|t| t.footholds).unwrap_or_default(),
    };
    match stopped {
        None => Ok(log),
        Some(message) => Err(RunError::Diverged {
            message,
            log: Box::new(log),
        }),
    }
}

/// No obstacles: clearances are infinite; JSON has no infinity, so report a large number.
fn finite_or(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        1e9
    }
}

fn record_tick(
    t: f64,
    body: &ObjectBody,
    planner: &Planner,
    obstacles: &[Obstacle],
    sites: &[ContactSite],
    robot_sizes: &[[f64; 2]],
    robot_heights: &[f64],
    layout: &PlannerLayout,
    radii: &Radii,
    ms: f64,
    result: &crate::planner::PlannerTick,
    team: Option<&FullTeam>,
) -> TickRecord {
    let q = body.q();
    let rect = body.footprint();
    let obs: Vec<[f64; 2]> = obstacles.iter().map(|o| o.position(t)).collect();
    let mut clearance_object = f64::INFINITY;
    let mut barrier_object = f64::INFINITY;
    for (j, o) in obs.iter().enumerate() {
        clearance_object = clearance_object.min(rect_circle_signed_distance(
            &rect,
            *o,
            obstacles[j].radius_m,
        ));
        barrier_object = barrier_object.min((o[0] - q[0]).hypot(o[1] - q[1]) - radii.object[j]);
    }
    let mut barrier_robots = Vec::with_capacity(sites.len());
    let robots = planner
        .commands()
        .iter()
        .enumerate()
        .map(|(i, cmd)| {
            let d = cmd.d.clamp(layout.d_range[i][0], layout.d_range[i][1]);
            let rr = match team {
                Some(team) => team.footprint(i),
                None => robot_rect(&sites[i], robot_sizes[i], q, d),
            };
            let mut clear = f64::INFINITY;
            let mut barrier = f64::INFINITY;
            for (j, o) in obs.iter().enumerate() {
                clear = clear.min(rect_circle_signed_distance(&rr, *o, obstacles[j].radius_m));
                barrier = barrier
                    .min((o[0] - rr.centre[0]).hypot(o[1] - rr.centre[1]) - radii.robots[i][j]);
            }
            barrier_robots.push(finite_or(barrier));
            let (s, c) = q[2].sin_cos();
            let r = sites[i].point(d);
            RobotRecord {
                force_cmd_n: cmd.force_n,
                force_plan_n: cmd.planned_force_n,
                force_meas_n: team.map_or(cmd.force_n, |t| t.measured_force(i)),
                grf_n: team.map_or([0.0; 3], |t| t.ground_force(i)),
                trunk_height_tilt: team
                    .map_or([robot_heights[i], 0.0, 0.0], |t| t.trunk_height_tilt(i)),
                d_m: d,
                contact_world: [q[0] + c * r[0] - s * r[1], q[1] + s * r[0] + c * r[1]],
                pose: [rr.centre[0], rr.centre[1], rr.yaw],
                clearance_m: finite_or(clear),
            }
        })
        .collect();
    TickRecord {
        t,
        q,
        qdot: body.qdot(),
        robots,
        obstacles: obs,
        solve_ms: ms,
        iterations: result.iterations,
        failed: result.failed,
        step_length: result.step_length,
        adaptation_frozen: result.adaptation_frozen,
        psi_hat: *planner.estimate(),
        s: result.s,
        clearance_object_m: finite_or(clearance_object),
        barrier_object_m: finite_or(barrier_object),
        barrier_robots_m: barrier_robots,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `-y` face of a 0.5 m box (inward normal `+y`, tangent `-x`), the object turned by
    /// 90 degrees and moved: a front on the face reads its coordinate, one 5 cm out does not.
    #[test]
    fn a_front_reads_its_face_coordinate_only_at_the_face() {
        let site = ContactSite {
            normal: [0.0, 1.0],
            tangent: [-1.0, 0.0],
            origin: [0.0, -0.25],
            standoff: 0.35,
        };
        let q = [1.0, 2.0, std::f64::consts::FRAC_PI_2];
        // Body (-0.1, -0.25 - gap) in the world: rotated by 90 degrees, then moved by (1, 2).
        let world = |bx: f64, by: f64| [1.0 - by, 2.0 + bx];
        let on_face = measured_contact(&site, world(-0.1, -0.25), q, 0.03);
        assert!((on_face - 0.1).abs() < 1e-12, "{on_face}");
        let near = measured_contact(&site, world(-0.1, -0.27), q, 0.03);
        assert!((near - 0.1).abs() < 1e-12, "{near}");
        // Pressed 1 cm into the (compliant) face: still at it.
        let pressed = measured_contact(&site, world(0.05, -0.24), q, 0.03);
        assert!((pressed + 0.05).abs() < 1e-12, "{pressed}");
        assert!(measured_contact(&site, world(-0.1, -0.30), q, 0.03).is_nan());
    }
}
