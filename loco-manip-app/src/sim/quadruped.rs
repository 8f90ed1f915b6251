//! A simulated quadruped at `full` fidelity: its controller (gait, legs, MPC at its own rate)
//! driving its trunk body (physics at the simulator's rate).

use crate::controller::robot::{ControllerSettings, RobotController, TrunkCommand, TrunkState};
use crate::controller::srb::FEET;
use crate::controller::{ForceSolver, MpcError, QpInfo};
use crate::robots::RobotModel;
use crate::sim::trunk::{PointForce, TrunkBody};

/// One robot: controller and body.
pub struct Quadruped {
    controller: RobotController,
    body: TrunkBody,
    foot_friction: f64,
    mpc_every: usize,
    steps: usize,
}

impl Quadruped {
    /// `robot` standing at `(x, y, yaw)` at its nominal height, on ground of friction
    /// `foot_friction`, its MPC re-solved at `settings.mpc_rate_hz` (in whole physics steps of
    /// `physics_dt`).
    pub fn new(
        robot: RobotModel,
        settings: ControllerSettings,
        pose: [f64; 3],
        foot_friction: f64,
        physics_dt: f64,
        solver: Option<Box<dyn ForceSolver + Send>>,
    ) -> Self {
        let body = TrunkBody::new(
            robot.mass_kg,
            robot.whole_body_inertia(),
            [pose[0], pose[1], robot.nominal_height_m],
            pose[2],
        );
        let state = body.state();
        let mpc_every = ((1.0 / (settings.mpc_rate_hz * physics_dt)).round() as usize).max(1);
        let controller = match solver {
            Some(s) => RobotController::with_solver(robot, settings, &state, s),
            None => RobotController::new(robot, settings, &state),
        };
        Self {
            controller,
            body,
            foot_friction,
            mpc_every,
            steps: 0,
        }
    }

    /// The trunk's true state.
    pub fn state(&self) -> TrunkState {
        self.body.state()
    }

    /// The controller.
    pub fn controller(&self) -> &RobotController {
        &self.controller
    }

    /// Hands the controller the push its pad measures now (N).
    pub fn set_measured_push(&mut self, force_n: f64) {
        self.controller.set_measured_push(force_n);
    }

    /// The trunk body.
    pub fn body(&self) -> &TrunkBody {
        &self.body
    }

    /// The robot's front (pushing surface centre) in the plane.
    pub fn front(&self) -> [f64; 2] {
        self.controller.front(&self.body.state())
    }

    fn hips(&self, s: &TrunkState) -> [[f64; 3]; FEET] {
        let r = self.controller.robot();
        let (sn, c) = s.rpy[2].sin_cos();
        std::array::from_fn(|i| {
            let o = r.hip_offsets[i];
            [
                s.position[0] + c * o[0] - sn * o[1],
                s.position[1] + sn * o[0] + c * o[1],
                s.position[2],
            ]
        })
    }

    /// One physics step of `dt` at time `t`: the MPC when it is due (on `estimate`, the state
    /// the robot believes it has), the legs, then the body under `external` forces. Returns the
    /// MPC's result when it ran.
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        estimate: &TrunkState,
        cmd: &TrunkCommand,
        external: &[PointForce],
    ) -> Option<Result<QpInfo, MpcError>> {
        let mut result = None;
        if self.steps.is_multiple_of(self.mpc_every) {
            result = Some(self.controller.update_mpc(t, estimate, cmd));
        }
        self.controller.update_legs(t, estimate, cmd);
        let truth = self.body.state();
        let hips = self.hips(&truth);
        let reach = self.controller.robot().leg_reach_m;
        let grf = self.controller.ground_forces(t);
        let feet = *self.controller.feet();
        let stance = self.controller.stance();
        self.body.step(
            dt,
            &feet,
            stance,
            &grf,
            &hips,
            reach,
            self.foot_friction,
            external,
        );
        self.steps += 1;
        result
    }

    /// Adds `dv` to the trunk's velocity and `domega` to its angular velocity (world frame):
    /// a disturbance for tests and studies.
    pub fn kick(&mut self, dv: [f64; 3], domega: [f64; 3]) {
        self.body.kick(dv, domega);
    }

    /// Whether the trunk's state is finite (a diverged simulation is reported, never continued).
    pub fn is_finite(&self) -> bool {
        self.body.is_finite()
    }

    /// Whether the robot has fallen: trunk below half its nominal height or tilted past 45 deg.
    pub fn fallen(&self) -> bool {
        let s = self.body.state();
        s.position[2] < 0.5 * self.controller.robot().nominal_height_m
            || s.rpy[0].abs() > std::f64::consts::FRAC_PI_4
            || s.rpy[1].abs() > std::f64::consts::FRAC_PI_4
    }
}
