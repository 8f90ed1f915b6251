//! One robot's controller: the gait, the legs (Raibert footholds, Bezier swings) and the
//! loco-manipulation MPC that chooses the stance feet's ground reaction forces (SPEC 4).
//!
//! It sees only its own trunk state and its own command (decentralised): a desired trunk
//! position and velocity in the plane, a desired yaw, and the force it is to apply to the object,
//! which enters the MPC as the known external force of eq. 14 (its reaction pushes the robot
//! back, so the MPC leans into it).

use super::gait::{Gait, GaitKind};
use super::qp::{LocoMpcProblem, LocoMpcSettings};
use super::srb::{rot_z, SrbModel, FEET, GRAVITY_STATE, NX, PUSH_STATE};
use super::{ForceSolver, MpcError, QpInfo};
use crate::robots::{RobotKind, RobotModel};
use nalgebra::Vector3;

/// Gravity (m/s^2), as the controllers model it.
pub const GRAVITY: f64 = 9.81;

/// The trunk's state as the controller sees it (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrunkState {
    /// Centre of mass (m).
    pub position: [f64; 3],
    /// Roll, pitch, yaw (ZYX Euler angles, rad).
    pub rpy: [f64; 3],
    /// Linear velocity (m/s).
    pub velocity: [f64; 3],
    /// Angular velocity (rad/s).
    pub omega: [f64; 3],
}

/// What the planner (or a test) asks of one robot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrunkCommand {
    /// Desired trunk position in the plane (m).
    pub position: [f64; 2],
    /// Desired trunk velocity in the plane (m/s).
    pub velocity: [f64; 2],
    /// Desired yaw (rad).
    pub yaw: f64,
    /// Force the robot is to apply to the object, world frame (N).
    pub push_force: [f64; 2],
    /// The face's inward normal (world) while the robot pushes: along it the robot regulates
    /// force rather than position (see [`ControllerSettings::normal_position_gain`]).
    pub push_normal: Option<[f64; 2]>,
}

/// Settings of a robot's controller.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSettings {
    /// The MPC.
    pub mpc: LocoMpcSettings,
    /// The gait.
    pub gait: GaitKind,
    /// Gait period (s); the published controllers' trot is ten MPC steps.
    pub gait_period_s: f64,
    /// Swing apex height (m).
    pub step_height_m: f64,
    /// Largest foothold offset from the hip's projection (m).
    pub max_step_m: f64,
    /// Regularise the forces about the static support share (true) or about zero as the
    /// published controller does (false; biases the height on a short horizon).
    pub regularize_about_support: bool,
    /// While pushing, the fraction of the position error along the push normal the MPC sees
    /// (1: full position tracking, as published; 0: velocity tracking only along the normal, so
    /// the push force is what the model's known external force says). Position tracking along
    /// the normal fights the contact: against a still face the robot holds its reference and
    /// the measured force falls far below the command (docs/controller.md).
    pub normal_position_gain: f64,
    /// How often the MPC is re-solved (Hz); each solve still predicts over steps of `dt_s`.
    /// Re-solving only once a step (20-25 Hz) was measured to let a pushing robot roll over.
    pub mpc_rate_hz: f64,
    /// Stiffness of the robot's pushing pad (N/m): to push with `F` the trunk's reference is
    /// `F / k` past the face, so position tracking presses the pad as much as the push needs.
    pub pad_stiffness_n_per_m: f64,
    /// How far behind the face the reference stands when the commanded push is zero (m),
    /// shrinking linearly to nothing at `RELEASE_FORCE_N`: without it a robot's momentum keeps
    /// pressing on a box the planner wants stopped.
    pub release_gap_m: f64,
    /// Fastest forward (body x) trunk velocity the reference asks for (m/s).
    pub max_speed_mps: f64,
    /// Fastest sideways (body y) trunk velocity the reference asks for (m/s). A commanded
    /// velocity outside the ellipse of the two is scaled down onto it: robots asked to side-step
    /// at about 1 m/s to follow their contact point (the object's motion plus the contact point
    /// sliding along the face) rolled over.
    pub max_lateral_speed_mps: f64,
    /// Largest horizontal position error the reference starts from (m): a command farther away
    /// is moved toward the robot, so a robot that has fallen behind catches up at a walk
    /// instead of lunging.
    pub max_position_error_m: f64,
    /// Integral feedback of the measured push (the pad force the robot senses, handed to it by
    /// [`RobotController::set_measured_push`]): time constant (s) in which a steady shortfall
    /// `F_cmd - F_meas` moves the pad reference by `(F_cmd - F_meas) / k_pad` further into the
    /// face. Position-based force control through a stiff pad leaves the delivered push
    /// depending on millimetres of tracking error; the feedback removes the steady part.
    /// Zero switches it off (no measurement is used).
    pub push_feedback_time_s: f64,
    /// Largest correction of the pad reference by the push feedback (m, either way).
    pub push_feedback_max_m: f64,
    /// Relative tolerance the MPC's QP is solved to ([`super::DEFAULT_QP_TOLERANCE`]).
    pub qp_tolerance: f64,
}

/// Commanded push (N) above which the release gap is gone.
pub const RELEASE_FORCE_N: f64 = 10.0;

impl ControllerSettings {
    /// These settings with gait `gait` at its period: a trot of ten MPC steps, a walk of twelve
    /// (so each foot's swing spans whole MPC steps), a stand.
    pub fn with_gait(mut self, gait: GaitKind) -> Self {
        self.gait = gait;
        let steps = match gait {
            GaitKind::Trot | GaitKind::Stand => 10.0,
            GaitKind::Walk => 12.0,
        };
        self.gait_period_s = steps * self.mpc.dt_s;
        self
    }

    /// Tracking weights of the simulated robots: the published Aliengo weights with the
    /// position weights raised from 1.5 to 10 and the horizontal velocity weights from 0.4 to 2.
    /// With the published ones a standing Aliengo kicked at 0.2 m/s sideways drifted off its
    /// support and fell, and a pushing robot delivered 87 % of its push instead of 95 %
    /// (docs/controller.md).
    pub const STACK_WEIGHTS: [f64; 12] = [
        8.0, 5.0, 10.0, 10.0, 10.0, 15.0, 0.0, 0.0, 0.3, 2.0, 2.0, 0.4,
    ];

    /// SPEC 4's defaults for `kind`: horizon 10 at 0.04 s (A1, Go1) or 0.05 s (Aliengo),
    /// [`Self::STACK_WEIGHTS`], `alpha = 4e-5`, controller friction 0.6, trot of ten MPC steps,
    /// re-solved at 100 Hz.
    pub fn for_robot(kind: RobotKind) -> Self {
        let model = RobotModel::of(kind);
        let dt = match kind {
            RobotKind::Aliengo => 0.05,
            RobotKind::A1 | RobotKind::Go1 => 0.04,
        };
        Self {
            mpc: LocoMpcSettings {
                horizon: 10,
                dt_s: dt,
                weights: Self::STACK_WEIGHTS,
                alpha: 4e-5,
                mu: 0.6,
                f_max_n: 2.0 * model.mass_kg * GRAVITY,
            },
            gait: GaitKind::Trot,
            gait_period_s: 10.0 * dt,
            step_height_m: 0.08,
            max_step_m: 0.25,
            regularize_about_support: true,
            normal_position_gain: 1.0,
            mpc_rate_hz: 100.0,
            pad_stiffness_n_per_m: crate::sim::robot_contact::FaceContactSettings::default()
                .stiffness_n_per_m,
            release_gap_m: 0.02,
            max_speed_mps: 0.8,
            max_lateral_speed_mps: 0.4,
            max_position_error_m: 0.15,
            push_feedback_time_s: 0.0,
            push_feedback_max_m: 0.03,
            qp_tolerance: super::DEFAULT_QP_TOLERANCE,
        }
    }
}

/// Controller statistics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControllerStats {
    /// QP solves attempted.
    pub solves: usize,
    /// Solves that failed (the previous forces were kept).
    pub failures: usize,
    /// Wall time of each solve (ms).
    pub solve_ms: Vec<f64>,
}

/// A robot's decentralised controller.
pub struct RobotController {
    robot: RobotModel,
    settings: ControllerSettings,
    gait: Gait,
    solver: Box<dyn ForceSolver + Send>,
    problem: LocoMpcProblem,
    plan: Vec<[[f64; 3]; FEET]>,
    feet: [[f64; 3]; FEET],
    liftoff: [[f64; 3]; FEET],
    stance: [bool; FEET],
    grf: [[f64; 3]; FEET],
    applied_plan: Vec<[[f64; 3]; FEET]>,
    solve_time: Option<f64>,
    stats: ControllerStats,
    /// The push the pad measured at the last physics step (N).
    measured_push_n: f64,
    /// The push feedback's correction of the pad reference (m, toward the face).
    push_correction_m: f64,
}

impl RobotController {
    /// A controller for `robot` standing at `state` with its feet below its hips, solving its QP
    /// with the fastest solver measured ([`super::default_force_solver`]).
    pub fn new(robot: RobotModel, settings: ControllerSettings, state: &TrunkState) -> Self {
        let solver = super::default_force_solver(settings.mpc.horizon, settings.qp_tolerance);
        Self::with_solver(robot, settings, state, solver)
    }

    /// As [`RobotController::new`] with a chosen QP solver.
    pub fn with_solver(
        robot: RobotModel,
        settings: ControllerSettings,
        state: &TrunkState,
        solver: Box<dyn ForceSolver + Send>,
    ) -> Self {
        let model = SrbModel {
            mass_kg: robot.mass_kg,
            inertia_body: robot.whole_body_inertia(),
        };
        let gait = Gait::new(settings.gait, settings.gait_period_s);
        let horizon = settings.mpc.horizon;
        let mut this = Self {
            robot,
            gait,
            solver,
            problem: LocoMpcProblem::new(model, horizon),
            plan: vec![[[0.0; 3]; FEET]; horizon],
            feet: [[0.0; 3]; FEET],
            liftoff: [[0.0; 3]; FEET],
            stance: [true; FEET],
            grf: [[0.0; 3]; FEET],
            applied_plan: vec![[[0.0; 3]; FEET]; horizon],
            solve_time: None,
            stats: ControllerStats::default(),
            measured_push_n: 0.0,
            push_correction_m: 0.0,
            settings,
        };
        for leg in 0..FEET {
            let h = this.hip_world(state, leg);
            this.feet[leg] = [h[0], h[1], 0.0];
        }
        this.liftoff = this.feet;
        let w = robot.mass_kg * GRAVITY / FEET as f64;
        this.grf = [[0.0, 0.0, w]; FEET];
        this
    }

    /// The robot model.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// The gait.
    pub fn gait(&self) -> &Gait {
        &self.gait
    }

    /// World positions of the feet.
    pub fn feet(&self) -> &[[f64; 3]; FEET] {
        &self.feet
    }

    /// Stance flags of the feet at the last leg update.
    pub fn stance(&self) -> [bool; FEET] {
        self.stance
    }

    /// Ground reaction forces the stance feet are to apply at time `t` (world, N): the last
    /// solve's plan for the MPC step that contains `t` (so a foot that lands between solves
    /// pushes as planned), zero for swing feet.
    pub fn ground_forces(&self, t: f64) -> [[f64; 3]; FEET] {
        let mut f = match self.solve_time {
            Some(t0) => {
                let k = ((t - t0) / self.settings.mpc.dt_s).floor().max(0.0) as usize;
                self.applied_plan[k.min(self.applied_plan.len() - 1)]
            }
            None => self.grf,
        };
        for leg in 0..FEET {
            if !self.stance[leg] {
                f[leg] = [0.0; 3];
            }
        }
        f
    }

    /// Solve statistics.
    pub fn stats(&self) -> &ControllerStats {
        &self.stats
    }

    /// The QP solver's name.
    pub fn solver_name(&self) -> &'static str {
        self.solver.name()
    }

    /// World position of leg `leg`'s nominal foothold point (below its hip, the thigh offset
    /// outward) at the height of the trunk.
    fn hip_world(&self, state: &TrunkState, leg: usize) -> [f64; 3] {
        let o = self.robot.nominal_feet()[leg];
        let (s, c) = state.rpy[2].sin_cos();
        [
            state.position[0] + c * o[0] - s * o[1],
            state.position[1] + s * o[0] + c * o[1],
            state.position[2],
        ]
    }

    /// Raibert foothold with the capture-point term for a swing of `leg` that lands in
    /// `remaining` seconds: below the hip where it will be, plus half a stance of travel, plus
    /// `sqrt(h/g) (v - v_des)`, within `max_step_m` of the hip.
    fn foothold(
        &self,
        state: &TrunkState,
        cmd: &TrunkCommand,
        leg: usize,
        remaining: f64,
    ) -> [f64; 3] {
        let hip = self.hip_world(state, leg);
        let v = state.velocity;
        let k = (self.robot.nominal_height_m / GRAVITY).sqrt();
        let t_st = self.gait.stance_time();
        let (_, v_des) = Self::saturate(&self.settings, state, cmd.position, cmd.velocity);
        let mut off = [0.0; 2];
        for a in 0..2 {
            off[a] = v[a] * remaining + 0.5 * t_st * v[a] + k * (v[a] - v_des[a]);
        }
        let n = off[0].hypot(off[1]);
        if n > self.settings.max_step_m {
            let s = self.settings.max_step_m / n;
            off = [off[0] * s, off[1] * s];
        }
        [hip[0] + off[0], hip[1] + off[1], 0.0]
    }

    /// Advances the legs to time `t`: lift-offs, touchdowns, swing-foot positions along cubic
    /// Bezier curves toward the (continually updated) foothold. Call every physics step.
    pub fn update_legs(&mut self, t: f64, state: &TrunkState, cmd: &TrunkCommand) {
        for leg in 0..FEET {
            let stance_now = self.gait.in_stance(t, leg);
            if !stance_now && self.stance[leg] {
                self.liftoff[leg] = self.feet[leg];
            }
            if let Some(s) = self.gait.swing_progress(t, leg) {
                let remaining = (1.0 - s) * self.gait.swing_time();
                let target = self.foothold(state, cmd, leg, remaining);
                let b = bezier(s);
                let l = self.liftoff[leg];
                let z = if s < 0.5 {
                    bezier(2.0 * s)
                } else {
                    bezier(2.0 - 2.0 * s)
                };
                self.feet[leg] = [
                    l[0] + (target[0] - l[0]) * b,
                    l[1] + (target[1] - l[1]) * b,
                    self.settings.step_height_m * z,
                ];
            } else if !self.stance[leg] {
                // Touchdown: the foot lands where it is, on the ground.
                self.feet[leg][2] = 0.0;
            }
            self.stance[leg] = stance_now;
        }
    }

    /// The push the robot's pad measures now (N), for the push feedback
    /// ([`ControllerSettings::push_feedback_time_s`]).
    pub fn set_measured_push(&mut self, force_n: f64) {
        self.measured_push_n = if force_n.is_finite() { force_n } else { 0.0 };
    }

    /// Runs the MPC at time `t` and sets the ground reaction forces it chose for the first step.
    /// On a solver failure the previous forces are kept (and the failure counted and returned).
    ///
    /// # Errors
    /// The solver's [`MpcError`].
    pub fn update_mpc(
        &mut self,
        t: f64,
        state: &TrunkState,
        cmd: &TrunkCommand,
    ) -> Result<QpInfo, MpcError> {
        let dt = self.settings.mpc.dt_s;
        let horizon = self.settings.mpc.horizon;
        let m = self.robot.mass_kg;
        let p = &mut self.problem;
        p.x0[0] = state.rpy[0];
        p.x0[1] = state.rpy[1];
        p.x0[2] = state.rpy[2];
        for a in 0..3 {
            p.x0[3 + a] = state.position[a];
            p.x0[6 + a] = state.omega[a];
            p.x0[9 + a] = state.velocity[a];
        }
        p.x0[GRAVITY_STATE] = -GRAVITY;
        p.x0[PUSH_STATE] = -cmd.push_force[0] / m;
        p.x0[PUSH_STATE + 1] = -cmd.push_force[1] / m;
        let yaw_ref = state.rpy[2] + crate::planner::reference::wrap_angle(cmd.yaw - state.rpy[2]);
        // Along the push normal the reference starts from where the robot is, moved by only
        // `normal_position_gain` of its error toward the command.
        let mut p_cmd = cmd.position;
        let mut v_cmd = cmd.velocity;
        if let Some(n) = cmd.push_normal {
            let f = cmd.push_force[0] * n[0] + cmd.push_force[1] * n[1];
            let f = f.max(0.0);
            let released = 1.0 - (f / RELEASE_FORCE_N).min(1.0);
            let release = self.settings.release_gap_m * released;
            // Not pushing: no feed-forward toward the face. A robot that keeps walking at the
            // planned speed runs into a box that friction stops sooner than planned.
            let v_in = (v_cmd[0] * n[0] + v_cmd[1] * n[1]).max(0.0);
            v_cmd = [
                v_cmd[0] - released * v_in * n[0],
                v_cmd[1] - released * v_in * n[1],
            ];
            let k_pad = self.settings.pad_stiffness_n_per_m;
            let tau = self.settings.push_feedback_time_s;
            if tau > 0.0 && f > RELEASE_FORCE_N {
                let since = self.solve_time.map_or(0.0, |t0| (t - t0).clamp(0.0, 0.05));
                let max = self.settings.push_feedback_max_m;
                self.push_correction_m = (self.push_correction_m
                    + (f - self.measured_push_n) / (k_pad * tau) * since)
                    .clamp(-max, max);
            } else {
                self.push_correction_m = 0.0;
            }
            let preload = f / k_pad - release + self.push_correction_m;
            p_cmd = [p_cmd[0] + preload * n[0], p_cmd[1] + preload * n[1]];
            let e = (state.position[0] - p_cmd[0]) * n[0] + (state.position[1] - p_cmd[1]) * n[1];
            let keep = (1.0 - self.settings.normal_position_gain) * e;
            p_cmd = [p_cmd[0] + keep * n[0], p_cmd[1] + keep * n[1]];
        }
        let (p_cmd, v_cmd) = Self::saturate(&self.settings, state, p_cmd, v_cmd);
        for k in 0..horizon {
            let r = &mut p.x_ref[k];
            for i in 0..NX {
                r[i] = 0.0;
            }
            let tk = (k + 1) as f64 * dt;
            r[2] = yaw_ref;
            r[3] = p_cmd[0] + v_cmd[0] * tk;
            r[4] = p_cmd[1] + v_cmd[1] * tk;
            r[5] = self.robot.nominal_height_m;
            r[9] = v_cmd[0];
            r[10] = v_cmd[1];
        }
        self.gait.table(t, dt, &mut p.contact);
        p.yaw = state.rpy[2];
        // Regularise about the static support share: weight and the push's reaction split over
        // the stance feet of each step.
        for k in 0..horizon {
            let n = p.contact[k].iter().filter(|s| **s).count().max(1) as f64;
            let share = [
                cmd.push_force[0] / n,
                cmd.push_force[1] / n,
                m * GRAVITY / n,
            ];
            for leg in 0..FEET {
                p.force_ref[k][leg] = if self.settings.regularize_about_support {
                    share
                } else {
                    [0.0; 3]
                };
            }
        }
        let mut at = [[0.0; 3]; FEET];
        for leg in 0..FEET {
            // A swinging foot is linearised where it will land.
            at[leg] = match self.gait.swing_progress(t, leg) {
                None => self.feet[leg],
                Some(s) => self.foothold(state, cmd, leg, (1.0 - s) * self.gait.swing_time()),
            };
        }
        let p = &mut self.problem;
        for leg in 0..FEET {
            for a in 0..3 {
                p.feet[leg][a] = at[leg][a] - state.position[a];
            }
        }
        let p = &self.problem;
        self.stats.solves += 1;
        let start = std::time::Instant::now();
        let result = self.solver.solve(&self.settings.mpc, p, &mut self.plan);
        self.stats
            .solve_ms
            .push(start.elapsed().as_secs_f64() * 1e3);
        match result {
            Ok(info) => {
                self.grf = self.plan[0];
                self.applied_plan.copy_from_slice(&self.plan);
                self.solve_time = Some(t);
                Ok(info)
            }
            Err(e) => {
                self.stats.failures += 1;
                Err(e)
            }
        }
    }

    /// The commanded position and velocity limited to what the robot is asked to walk:
    /// the position error to `max_position_error_m`, the velocity to the ellipse of
    /// `max_speed_mps` forward and `max_lateral_speed_mps` sideways.
    fn saturate(
        settings: &ControllerSettings,
        state: &TrunkState,
        p_cmd: [f64; 2],
        v_cmd: [f64; 2],
    ) -> ([f64; 2], [f64; 2]) {
        let e = [p_cmd[0] - state.position[0], p_cmd[1] - state.position[1]];
        let dist = e[0].hypot(e[1]);
        let lim = settings.max_position_error_m;
        let p = if dist > lim {
            let s = lim / dist;
            [state.position[0] + s * e[0], state.position[1] + s * e[1]]
        } else {
            p_cmd
        };
        let (sn, cs) = state.rpy[2].sin_cos();
        let forward = cs * v_cmd[0] + sn * v_cmd[1];
        let lateral = -sn * v_cmd[0] + cs * v_cmd[1];
        let over =
            (forward / settings.max_speed_mps).hypot(lateral / settings.max_lateral_speed_mps);
        let v = if over > 1.0 {
            [v_cmd[0] / over, v_cmd[1] / over]
        } else {
            v_cmd
        };
        (p, v)
    }

    /// The yaw rotation of the trunk's heading.
    pub fn heading(state: &TrunkState) -> nalgebra::Matrix3<f64> {
        rot_z(state.rpy[2])
    }

    /// The trunk's front (its pushing surface's centre) in the plane, `push_offset_m` ahead.
    pub fn front(&self, state: &TrunkState) -> [f64; 2] {
        let d = Self::heading(state) * Vector3::new(self.robot.push_offset_m, 0.0, 0.0);
        [state.position[0] + d[0], state.position[1] + d[1]]
    }
}

/// The cubic Bezier with control values 0, 0, 1, 1: `3s^2 - 2s^3` (zero slope at both ends).
pub fn bezier(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}
