//! The planner at run time: at each tick it updates the adaptation, the reference and the
//! obstacle predictions, runs the real-time SQP iterations and hands each robot its command.

use std::time::Duration;

use nalgebra::DVector;
use ocp_sqp::{HessianMode, Mpc, MpcSettings, Plan, SqpError, SqpSettings, SqpSolver, SqpStatus};

use super::adaptive::AdaptiveLaw;
use super::config::{ConstraintFamily, PlannerConfig};
use super::model::{ParamLayout, RobotCbf};
use super::problem::{build_problem, PlannerLayout, TermNames};
use super::reference::ReferenceGenerator;
use crate::object::Rotation;

/// What the planner observes of an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleObservation {
    /// Position (m).
    pub position: [f64; 2],
    /// Velocity (m/s), extrapolated constant over the horizon.
    pub velocity: [f64; 2],
}

/// One robot's command: the force, its contact point along the face and the point's motion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotCommand {
    /// Pushing force `f_i >= 0` (N) along the face's inward normal.
    pub force_n: f64,
    /// The plan's force before the clamp at zero that gives `force_n` (N): negative where a
    /// soft force bound let the plan pull; a hard bound keeps it in `[0, F_max]`.
    pub planned_force_n: f64,
    /// Contact coordinate `d_i` along the face (m).
    pub d: f64,
    /// Rate of `d_i` (m/s) commanded to the robot: the plan's input. With a contact lag
    /// (`planner.contact_lag_s`) the plan's model expects the robot to reach it through the
    /// lag, so this is the command the lag acts on, not the plan's lagged rate.
    pub d_rate: f64,
    /// Contact point in the world (m).
    pub contact_world: [f64; 2],
    /// Contact point's world velocity (m/s), the object's motion included, with `d_rate` as the
    /// sliding speed.
    pub contact_velocity_world: [f64; 2],
    /// The robot's desired centre `Rc_i` in the world (m).
    pub robot_centre_world: [f64; 2],
    /// Desired robot yaw: facing the pushing direction (rad).
    pub robot_yaw: f64,
}

/// What one tick did.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerTick {
    /// How the SQP iterations ended.
    pub status: SqpStatus,
    /// SQP iterations run.
    pub iterations: usize,
    /// Wall time of the whole tick (adaptation, reference, solve).
    pub solve_time: Duration,
    /// Whether the solve failed and the previous plan was kept.
    pub failed: bool,
    /// Whether the adaptation was frozen (plan blocked at a barrier).
    pub adaptation_frozen: bool,
    /// Tracking error `s` of the adaptive law (zero before the first plan).
    pub s: [f64; 3],
    /// Step length the line search accepted in the last SQP iteration (1 = full step).
    pub step_length: f64,
}

/// Settings of the planner's solver and its first (cold) solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSolverSettings {
    /// Hessian approximation of the real-time iterations.
    pub hessian: HessianMode,
    /// Iteration limit of the first solve from rest (before the loop starts).
    pub initial_iterations: usize,
    /// Hessian approximation of the first solve (independent of `hessian`). Default
    /// [`HessianMode::ExactObjective`] after a Gauss-Newton warm-up: on nine of the ten
    /// shipped scenarios it converges (in 16-31 iterations on seven of them, 8-22 ms), where
    /// 200 Gauss-Newton iterations converge on one (docs/performance.md, session 23).
    pub initial_hessian: HessianMode,
    /// Gauss-Newton iterations that open the first solve when `initial_hessian` is an exact
    /// mode ([`ocp_sqp::SqpSettings::gauss_newton_warmup`]). Default 8, as B1's cold solve.
    pub initial_gauss_newton_warmup: usize,
    /// Threads that linearise and evaluate the horizon's stages
    /// ([`ocp_sqp::SqpSettings::threads`]; the plans are the same bits with any number).
    /// Default 1.
    pub threads: usize,
}

impl Default for PlannerSolverSettings {
    fn default() -> Self {
        Self {
            hessian: HessianMode::GaussNewton,
            initial_iterations: 200,
            initial_hessian: HessianMode::ExactObjective,
            initial_gauss_newton_warmup: 8,
            threads: 1,
        }
    }
}

/// The planner: the OCP in an [`Mpc`] with the adaptive law and the reference generator.
pub struct Planner {
    config: PlannerConfig,
    layout: PlannerLayout,
    mpc: Mpc,
    adaptive: AdaptiveLaw,
    reference: ReferenceGenerator,
    goal: [f64; 3],
    tolerance: [f64; 2],
    initial_iterations: usize,
    initial_hessian: HessianMode,
    initial_warmup: usize,
    nodes: usize,
    d_prev: Vec<f64>,
    x0: Vec<f64>,
    scratch: Vec<f64>,
    holding: bool,
    commands: Vec<RobotCommand>,
    input_buf: Vec<f64>,
    router: super::route::Router,
    route_buf: Vec<([f64; 2], f64)>,
    push_buf: Vec<[f64; 2]>,
    /// The pushes the robots delivered since the last tick (mean, N), when measured.
    measured_push: Option<Vec<f64>>,
    /// The pushes commanded at the last tick (N).
    commanded_push: Vec<f64>,
    push_delta: Vec<f64>,
    /// Where the robots' fronts are along their faces (contact coordinates, m), when measured.
    measured_contact: Option<Vec<f64>>,
}

impl Planner {
    /// A planner for the team and obstacles of `layout`, steering to `goal` (x, y, yaw) with the
    /// goal tolerances `[m, rad]`; `half` is half the object's footprint (for the adaptation
    /// bounds).
    ///
    /// # Errors
    /// When the configuration makes an invalid problem or invalid solver settings.
    pub fn new(
        config: PlannerConfig,
        layout: PlannerLayout,
        goal: [f64; 3],
        tolerance: [f64; 2],
        half: [f64; 2],
        solver_settings: PlannerSolverSettings,
    ) -> Result<Self, SqpError> {
        let problem = build_problem(&config, &layout).map_err(SqpError::Problem)?;
        let nodes = config.horizon_nodes();
        let settings = SqpSettings::default()
            .with_horizon(nodes, config.dt_s)
            .with_hessian(solver_settings.hessian)
            .with_threads(solver_settings.threads);
        let solver = SqpSolver::new(problem, settings)?;
        let mpc = Mpc::new(
            solver,
            MpcSettings {
                iterations_per_tick: config.sqp_iterations_per_tick,
                ..Default::default()
            },
        );
        let (gi, gf) = (config.effective_gamma_i(), config.effective_gamma_f());
        let gamma = [gi[0], gi[1], gi[2], gi[3], gf[0], gf[1], gf[2]];
        let mut adaptive = AdaptiveLaw::new(
            gamma,
            config.sigma,
            config.lambda,
            layout.model.nominal,
            half,
        );
        adaptive.leak_only_moving = config.leak_only_moving;
        adaptive.adapt_only_pushing = config.adapt_only_pushing;
        adaptive.isotropic_friction = config.isotropic_friction;
        let nr = layout.model.robots();
        let mut reference =
            ReferenceGenerator::new(config.v_avg, config.omega_avg, config.approach_speed);
        reference.approach_deceleration = config.approach_deceleration;
        reference.contact_speeds = layout.model.contact_lag_s.is_some();
        Ok(Self {
            reference,
            adaptive,
            goal,
            tolerance,
            initial_iterations: solver_settings.initial_iterations,
            initial_hessian: solver_settings.initial_hessian,
            initial_warmup: solver_settings.initial_gauss_newton_warmup,
            nodes,
            d_prev: vec![0.0; (nodes + 1) * nr],
            x0: vec![0.0; layout.model.nx()],
            scratch: vec![0.0; layout.model.nx()],
            holding: false,
            commands: vec![RobotCommand::default(); nr],
            input_buf: vec![0.0; layout.model.nu()],
            router: super::route::Router::new(config.route_clearance_m),
            route_buf: Vec::with_capacity(layout.obstacles()),
            push_buf: Vec::with_capacity(layout.model.robots()),
            measured_push: None,
            commanded_push: vec![0.0; nr],
            push_delta: Vec::with_capacity(nr),
            measured_contact: None,
            config,
            layout,
            mpc,
        })
    }

    /// The pushes the robots delivered since the last tick (mean of the measured pad forces
    /// along each face's normal, N, one a robot), for `PlannerConfig::adapt_on_measured_push`.
    /// A slice of the wrong length or with a non-finite entry clears the measurement.
    pub fn set_measured_pushes(&mut self, pushes: &[f64]) {
        store_measurement(&mut self.measured_push, pushes, self.layout.model.robots());
    }

    /// The contact coordinates the robots' fronts are at now (m along each face from its contact
    /// origin, one a robot), for `PlannerConfig::contact_from_robots`. A non-finite entry
    /// means that robot is not at its face (its plan coordinate is kept); a slice of the wrong
    /// length clears the measurement.
    pub fn set_measured_contacts(&mut self, d: &[f64]) {
        store_slice(&mut self.measured_contact, d, self.layout.model.robots());
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The team and obstacle layout.
    pub fn layout(&self) -> &PlannerLayout {
        &self.layout
    }

    /// The current plan.
    pub fn plan(&self) -> &Plan {
        self.mpc.plan()
    }

    /// The MPC (solver, problem, last report).
    pub fn mpc(&self) -> &Mpc {
        &self.mpc
    }

    /// The adaptation estimate `[Psi_hat_I, Psi_hat_f]`.
    pub fn estimate(&self) -> &[f64; 7] {
        self.adaptive.estimate()
    }

    /// The commands of the last tick, one per robot.
    pub fn commands(&self) -> &[RobotCommand] {
        &self.commands
    }

    /// The goal pose.
    pub fn goal(&self) -> [f64; 3] {
        self.goal
    }

    /// One tick at time `t` from the measured object state `(q, qdot)` and the obstacles.
    ///
    /// # Errors
    /// Misuse only (non-finite measurements, wrong number of obstacles); a failed solve is
    /// reported in the tick and the previous plan kept.
    pub fn tick(
        &mut self,
        t: f64,
        q: [f64; 3],
        qdot: [f64; 3],
        obstacles: &[ObstacleObservation],
    ) -> Result<PlannerTick, SqpError> {
        let start = std::time::Instant::now();
        let nr = self.layout.model.robots();
        let nx = self.layout.model.nx();
        if obstacles.len() != self.layout.obstacles() {
            return Err(SqpError::DimensionMismatch {
                what: "obstacle observations",
                expected: self.layout.obstacles(),
                found: obstacles.len(),
            });
        }
        let has_plan = self.mpc.has_plan();

        // Adaptive law against the previous plan's motion at this time.
        let mut frozen = false;
        let mut s = [0.0; 3];
        if has_plan {
            // The desired motion: the previous tick's plan at this time.
            let plan = self.mpc.plan();
            plan.state_at(t, &mut self.scratch)?;
            // With a contact lag, the contact points' sliding speeds start where the previous
            // plan has them now (the model's own state: the robots' side-stepping speed is not
            // measured).
            self.x0[6 + nr..nx].copy_from_slice(&self.scratch[6 + nr..nx]);
            let q_d = [self.scratch[0], self.scratch[1], self.scratch[2]];
            let qdot_d = [self.scratch[3], self.scratch[4], self.scratch[5]];
            let (k, _) = node_of(plan, t);
            let a = &plan.states[k.min(self.nodes - 1)];
            let b = &plan.states[(k + 1).min(self.nodes)];
            let mut qddot_d: [f64; 3] = std::array::from_fn(|i| (b[3 + i] - a[3 + i]) / plan.dt);
            let (mut q_d, mut qdot_d) = (q_d, qdot_d);
            if let (true, Some(measured)) =
                (self.config.adapt_on_measured_push, &self.measured_push)
            {
                // The previous plan predicted this tick's motion under the pushes it commanded;
                // the robots delivered `measured`. Move the desired motion by what the
                // difference does over the tick, so the tracking error left is the model's
                // (friction, inertia) and not the robots' shortfall.
                let h = 1.0 / self.config.rate_hz;
                let df = &mut self.push_delta;
                df.clear();
                df.extend((0..nr).map(|i| measured[i] - self.commanded_push[i]));
                let rot = Rotation::new(q_d[2]);
                let d = &self.scratch[6..6 + nr];
                let tau = crate::object::robot_wrench(&rot, &self.layout.model.sites, df, d);
                let psi = self
                    .layout
                    .model
                    .nominal
                    .plus(&self.adaptive.estimate()[..4]);
                let acc = crate::object::solve_mass_matrix(&psi, &rot, tau);
                for i in 0..3 {
                    qddot_d[i] += acc[i];
                    qdot_d[i] += h * acc[i];
                    q_d[i] += 0.5 * h * h * acc[i];
                }
            }
            frozen = self.plan_blocked(q);
            let dist = (q[0] - self.goal[0]).hypot(q[1] - self.goal[1]);
            self.holding = super::reference::goal_hold(
                self.holding,
                dist,
                self.tolerance[0],
                self.config.goal_hold_fraction,
            );
            self.adaptive.hold_translation = self.holding;
            plan.input_at(t, &mut self.input_buf)?;
            let push: f64 = self.input_buf[..nr].iter().map(|f| f.max(0.0)).sum();
            self.adaptive.pushing = push > super::config::PUSH_GATE_N;
            let dt = 1.0 / self.config.rate_hz;
            s = self
                .adaptive
                .update(dt, q, qdot, q_d, qdot_d, qddot_d, frozen)
                .s;
            let plan = self.mpc.plan();
            // d and its reference from the previous plan.
            for k in 0..=self.nodes {
                plan.state_at(t + k as f64 * self.config.dt_s, &mut self.scratch)?;
                self.d_prev[k * nr..(k + 1) * nr].copy_from_slice(&self.scratch[6..6 + nr]);
            }
        }
        self.x0[..3].copy_from_slice(&q);
        self.x0[3..6].copy_from_slice(&qdot);
        // The robots stand where they can: on their faces (the planned d may exceed its soft bound).
        // With `contact_from_robots`, from where the robots' fronts are (a walking robot lags
        // a contact point that the plan slides along its face).
        for i in 0..nr {
            let [lo, hi] = self.layout.d_range[i];
            let d = match (&self.measured_contact, self.config.contact_from_robots) {
                (Some(m), true) if m[i].is_finite() => m[i],
                _ => self.d_prev[i],
            };
            self.x0[6 + i] = d.clamp(lo, hi);
        }

        // Reference, parameters.
        let outside = [
            (q[0] - self.goal[0]).hypot(q[1] - self.goal[1]) > self.tolerance[0],
            super::reference::wrap_angle(q[2] - self.goal[2]).abs() > self.tolerance[1],
        ];
        if self.config.route_reference {
            let (sn, cs) = q[2].sin_cos();
            self.push_buf.clear();
            self.push_buf
                .extend(self.layout.model.sites.iter().map(|site| {
                    let n = site.normal;
                    [cs * n[0] - sn * n[1], sn * n[0] + cs * n[1]]
                }));
            self.route_buf.clear();
            self.route_buf.extend(
                obstacles
                    .iter()
                    .zip(&self.layout.object_radii)
                    .map(|(o, &r)| (o.position, r)),
            );
            self.reference.via = self.router.route(
                [q[0], q[1]],
                [self.goal[0], self.goal[1]],
                &self.route_buf,
                &self.push_buf,
            );
        }
        let target = if self.holding {
            [q[0], q[1], self.goal[2]]
        } else {
            self.goal
        };
        self.reference.fill(
            t,
            self.config.dt_s,
            self.nodes,
            q,
            target,
            &self.d_prev,
            outside,
        );
        let (times, states) = self.reference.samples();
        let solver = self.mpc.solver_mut();
        let problem = solver.problem_mut();
        let w = self.config.goal_hold_clf_weight;
        let soft_clf = self.config.clf && !self.config.is_hard(ConstraintFamily::Clf);
        if soft_clf && w != 1.0 {
            // At the goal only the turn is left: a lighter CLF penalty (`goal_hold_clf_weight`;
            // a hard CLF has no weight and is left as it is).
            problem
                .stage_constraints
                .set_weight(TermNames::CLF, if self.holding { w } else { 1.0 })
                .map_err(SqpError::Problem)?;
        }
        problem
            .reference
            .set(times, states, &[])
            .map_err(SqpError::Problem)?;
        let params = &mut problem.parameters;
        params[..7].copy_from_slice(self.adaptive.estimate());
        params[ParamLayout::T0] = t;
        let from_goal = (q[0] - self.goal[0]).hypot(q[1] - self.goal[1]);
        params[ParamLayout::SATURATION_OFF] =
            if from_goal <= self.config.robot_cbf_saturation_radius_m {
                0.0
            } else {
                1.0
            };
        for (j, o) in obstacles.iter().enumerate() {
            ParamLayout::set_obstacle(params, j, o.position, o.velocity);
        }

        // The first tick solves from rest to convergence (the loop starts from a plan).
        let (status, iterations, failed) = if has_plan {
            let tick = self.mpc.tick(t, &self.x0)?;
            (tick.status, tick.iterations, tick.kept_previous_plan)
        } else {
            let solver = self.mpc.solver_mut();
            let states = vec![DVector::from_column_slice(&self.x0); self.nodes + 1];
            let inputs = vec![DVector::zeros(2 * nr); self.nodes];
            solver.set_initial_guess(&states, &inputs)?;
            self.mpc.settings_mut().first_tick_iterations = self.initial_iterations;
            let tick_settings = *self.mpc.solver().settings();
            {
                let s = self.mpc.solver_mut().settings_mut();
                s.hessian = self.initial_hessian;
                s.gauss_newton_warmup = self.initial_warmup;
                // The filter, even when a failed first tick left the full-step setting of the
                // real-time iterations behind.
                s.line_search = ocp_sqp::LineSearch::Filter;
                if s.hessian.uses_curvature() {
                    // Projected only where the exact blocks make the subproblem indefinite:
                    // the planner's problem needs no projection near its optimum (B1).
                    s.convexify = ocp_sqp::Convexify::WhenIndefinite;
                }
            }
            let mut tick = self.mpc.tick(t, &self.x0);
            if matches!(&tick, Ok(r) if r.kept_previous_plan) {
                // The first solve ended in a numerical failure (seen with Gauss-Newton, hard
                // force bounds and a halved force weight): the exact Hessian, from where it
                // stopped.
                let s = self.mpc.solver_mut().settings_mut();
                s.hessian = HessianMode::Exact;
                s.gauss_newton_warmup = 0;
                tick = self.mpc.tick(t, &self.x0);
            }
            *self.mpc.solver_mut().settings_mut() = tick_settings;
            if self.config.rti_full_step {
                self.mpc.solver_mut().settings_mut().line_search = ocp_sqp::LineSearch::FullStep;
            }
            let tick = tick?;
            (tick.status, tick.iterations, tick.kept_previous_plan)
        };
        self.update_commands(t, nx)?;
        Ok(PlannerTick {
            status,
            iterations,
            solve_time: start.elapsed(),
            failed,
            adaptation_frozen: frozen,
            s,
            step_length: self.mpc.solver().report().step_length,
        })
    }

    /// The plan is blocked when it barely moves the object over its first second while the
    /// object sits near an obstacle's barrier and outside the goal tolerance.
    fn plan_blocked(&self, q: [f64; 3]) -> bool {
        let plan = self.mpc.plan();
        let steps = ((1.0 / plan.dt).round() as usize).min(plan.states.len() - 1);
        let speed = plan.states[..=steps]
            .iter()
            .map(|x| x[3].hypot(x[4]))
            .fold(0.0, f64::max);
        let at_goal = (q[0] - self.goal[0]).hypot(q[1] - self.goal[1]) <= self.tolerance[0];
        let params = &self.mpc.solver().problem().parameters;
        let near_barrier = (0..self.layout.obstacles()).any(|j| {
            let o = &params[ParamLayout::OBSTACLES + 4 * j..];
            (q[0] - o[0]).hypot(q[1] - o[1]) - self.layout.object_radii[j] < 0.3
        });
        speed < 0.05 && near_barrier && !at_goal
    }

    fn update_commands(&mut self, t: f64, nx: usize) -> Result<(), SqpError> {
        let nr = self.layout.model.robots();
        let plan = self.mpc.plan();
        let x = &mut self.scratch[..nx];
        plan.state_at(t, x)?;
        plan.input_at(t, &mut self.input_buf)?;
        for (i, site) in self.layout.model.sites.iter().enumerate() {
            self.commands[i] = command_for(site, x, i, self.input_buf[i], self.input_buf[nr + i]);
            self.commanded_push[i] = self.commands[i].force_n.min(self.layout.f_max[i]);
        }
        Ok(())
    }
}

/// A robot's command from the planned state `x` and its input.
pub fn command_for(
    site: &crate::robots::ContactSite,
    x: &[f64],
    i: usize,
    force: f64,
    d_rate: f64,
) -> RobotCommand {
    let d = x[6 + i];
    let (s, c) = x[2].sin_cos();
    let r = site.point(d);
    let rw = [c * r[0] - s * r[1], s * r[0] + c * r[1]];
    let tw = [
        c * site.tangent[0] - s * site.tangent[1],
        s * site.tangent[0] + c * site.tangent[1],
    ];
    let w = x[5];
    let (centre, _) = RobotCbf::robot_centre(site, &Rotation::new(x[2]), x, d, d_rate);
    let nw = [
        c * site.normal[0] - s * site.normal[1],
        s * site.normal[0] + c * site.normal[1],
    ];
    RobotCommand {
        force_n: force.max(0.0),
        planned_force_n: force,
        d,
        d_rate,
        contact_world: [x[0] + rw[0], x[1] + rw[1]],
        contact_velocity_world: [
            x[3] - w * rw[1] + tw[0] * d_rate,
            x[4] + w * rw[0] + tw[1] * d_rate,
        ],
        robot_centre_world: centre,
        robot_yaw: nw[1].atan2(nw[0]),
    }
}

fn node_of(plan: &Plan, t: f64) -> (usize, f64) {
    let s = ((t - plan.t0) / plan.dt).max(0.0);
    (s.floor() as usize, s - s.floor())
}

/// Stores one value a robot in `slot` (reusing its buffer), or clears it when `values` has the
/// wrong length or a non-finite entry.
fn store_measurement(slot: &mut Option<Vec<f64>>, values: &[f64], robots: usize) {
    if values.iter().any(|v| !v.is_finite()) {
        *slot = None;
        return;
    }
    store_slice(slot, values, robots);
}

/// Stores one value a robot into `slot` (reusing its buffer); a slice of the wrong length
/// clears it.
fn store_slice(slot: &mut Option<Vec<f64>>, values: &[f64], robots: usize) {
    if values.len() != robots {
        *slot = None;
        return;
    }
    match slot {
        Some(v) => v.copy_from_slice(values),
        None => *slot = Some(values.to_vec()),
    }
}
