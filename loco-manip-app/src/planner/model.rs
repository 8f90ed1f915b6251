//! The planner's prediction model and its penalised constraints (SPEC 3.4, 3.8), written once
//! over [`Scalar`] so that `ocp-core` derives them exactly.
//!
//! State `x = [x, y, theta, vx, vy, omega, d_1..d_Nr]`, input `u = [f_1..f_Nr, ddot_1..ddot_Nr]`.
//! With a contact lag ([`ObjectModel::contact_lag_s`]) the state also holds the contact
//! points' sliding speeds, `x = [..., d_1..d_Nr, v_1..v_Nr]`, and `ddot_i` is the speed
//! commanded to robot `i`, which `v_i` follows through a first-order lag.
//! The reference state of each stage (`ctx.x_ref`) is `[q_ref, qdot_ref, d_prev*]` (and zeros
//! for the speeds); the parameter vector (`ctx.params`) follows [`ParamLayout`].

use ocp_core::{ConstraintFn, DynamicsFn, Scalar, StageContext};

use crate::object::{
    coriolis_times, friction_regressor, mass_matrix_times, robot_wrench_with, solve_mass_matrix,
    InertialParams, Rotation, FRICTION_SMOOTHING,
};
use crate::robots::ContactSite;

/// Where each value sits in the problem's parameter vector (updated every tick, no rebuild).
///
/// `[Psi_hat_I (4), Psi_hat_f (3), t0, saturation off, then per obstacle (O_x, O_y, V_x, V_y) at
/// t0]`: the adapted inertial deviation and friction, whether this tick suspends the robot
/// barriers' saturation (1) or not (0), and each obstacle's position and velocity at `t0`, from
/// which the model predicts it at constant velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamLayout {
    /// Number of obstacles.
    pub obstacles: usize,
}

impl ParamLayout {
    /// Offset of `Psi_hat_I`.
    pub const PSI_I: usize = 0;
    /// Offset of `Psi_hat_f`.
    pub const PSI_F: usize = 4;
    /// Offset of `t0`, the time the obstacle data refer to.
    pub const T0: usize = 7;
    /// Offset of the switch that suspends the robot barriers' saturation for this tick (a
    /// value > 0 suspends it: `PlannerConfig::robot_cbf_saturation_radius_m`).
    pub const SATURATION_OFF: usize = 8;
    /// Offset of the first obstacle's data.
    pub const OBSTACLES: usize = 9;

    /// Length of the parameter vector.
    pub fn len(&self) -> usize {
        Self::OBSTACLES + 4 * self.obstacles
    }

    /// Always false: the vector holds at least the adaptation estimate.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Writes obstacle `j`'s position and velocity at `t0`.
    pub fn set_obstacle(params: &mut [f64], j: usize, position: [f64; 2], velocity: [f64; 2]) {
        let o = Self::OBSTACLES + 4 * j;
        params[o..o + 4].copy_from_slice(&[position[0], position[1], velocity[0], velocity[1]]);
    }

    /// Obstacle `j`'s predicted position and velocity at time `t` (constant velocity).
    pub fn obstacle_at(params: &[f64], j: usize, t: f64) -> ([f64; 2], [f64; 2]) {
        let o = Self::OBSTACLES + 4 * j;
        let dt = t - params[Self::T0];
        let v = [params[o + 2], params[o + 3]];
        ([params[o] + v[0] * dt, params[o + 1] + v[1] * dt], v)
    }
}

/// Everything the model, cost-free, knows about the object and the team: nominal inertial
/// parameters, the contact sites, and the tracking gain `lambda`.
#[derive(Debug, Clone)]
pub struct ObjectModel {
    /// Nominal inertial parameters `Psi_bar`.
    pub nominal: InertialParams,
    /// Contact site of each robot.
    pub sites: Vec<ContactSite>,
    /// Tracking-error gain `lambda` of `s = qdot_e + lambda q_e`.
    pub lambda: f64,
    /// When set, the contact coordinate of robot `i` saturates at `contact_range[i]` in the
    /// wrench and in the robot's position, as it does on the real object (a robot cannot push
    /// beyond its face, whatever a soft bound lets the plan ask for). `None` keeps `d` as is
    /// (B1's definition).
    pub contact_range: Option<Vec<[f64; 2]>>,
    /// How the prediction evaluates the adapted friction (docs/adaptation.md).
    pub friction: FrictionPrediction,
    /// The robots' lag `tau` (s) on the sliding of their contact points: when set, each contact
    /// point slides at a state `v_i` that follows the commanded speed `ddot_i` as
    /// `v_i' = (ddot_i - v_i) / tau`, and `d_i' = v_i` (a walking robot side-steps with a lag;
    /// docs/controller.md, "The robots' lag in the planner's model"). `None`: `d_i' = ddot_i`
    /// (SPEC 3.4, B1). A lag must be positive (the scenario key is validated).
    pub contact_lag_s: Option<f64>,
}

/// How the prediction model turns the adapted friction `Psi_hat_f` into a force and moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrictionPrediction {
    /// `Y_f(qdot_r) Psi_hat_f` with the stage's `qdot_r = qdot_ref - lambda q_e`, the adaptive
    /// law's regressor used as is (the paper's preset). Where the reference is at rest this is
    /// a negative stiffness: a predicted drift `q_e` turns the friction into a push along the
    /// drift, of slope `Psi_hat_f lambda / eps_f`.
    Tracking,
    /// The same while the stage reference moves; where it is at rest (per component, weighted by
    /// `w = |v_ref| / sqrt(|v_ref|^2 + eps_f^2)`) the `lambda q_e` term fades out and a viscous
    /// damping of the predicted velocity, `Psi_hat_f / scale`, fades in (capped so that RK4 at
    /// the stage's `dt` stays stable): an object at rest that is pushed a little moves a
    /// little, as under Coulomb friction, instead of sliding away.
    RestDamped {
        /// Speed (m/s) at which the translational damping equals the friction magnitude.
        speed: f64,
        /// Yaw rate (rad/s) at which the yaw damping equals the friction moment.
        rate: f64,
    },
    /// As [`FrictionPrediction::RestDamped`] where the reference rests, but where it moves the
    /// direction is read on `qdot_ref + w qdot`, the reference velocity plus the predicted one,
    /// instead of on `qdot_ref - w lambda q_e`. The friction then depends on the predicted
    /// velocity only, never on the position: the position feedback of the other readings is a
    /// negative stiffness of slope `Psi_hat_f lambda / |v_ref|` across the reference's
    /// direction (150 N/m for 25 N at 0.5 m/s, an unstable pole of 5 /s for a 6 kg object),
    /// and the plans it shaped diverged for seconds on end (docs/adaptation.md, "Friction on
    /// the predicted motion").
    Motion {
        /// Speed (m/s) at which the translational damping at a resting reference equals the
        /// friction magnitude.
        speed: f64,
        /// Yaw rate (rad/s) at which the yaw damping equals the friction moment.
        rate: f64,
    },
}

impl FrictionPrediction {
    /// The paper's reading ([`FrictionPrediction::Tracking`]) or a damped one with its scales:
    /// [`FrictionPrediction::Motion`] when `on_motion` (which includes the rest damping),
    /// else [`FrictionPrediction::RestDamped`] when `rest_damped`.
    pub fn new(rest_damped: bool, on_motion: bool, scale: [f64; 2]) -> Self {
        let (speed, rate) = (scale[0], scale[1]);
        if on_motion {
            FrictionPrediction::Motion { speed, rate }
        } else if rest_damped {
            FrictionPrediction::RestDamped { speed, rate }
        } else {
            FrictionPrediction::Tracking
        }
    }
}

/// Tracking quantities of one stage against its reference (SPEC 3.5).
#[derive(Debug, Clone, Copy)]
pub struct Tracking<D> {
    /// `s = qdot_e + lambda q_e`.
    pub s: [D; 3],
    /// `qdot_r = qdot_d - lambda q_e`.
    pub qdot_r: [D; 3],
    /// `qddot_r = qddot_d - lambda qdot_e` (the stage reference has `qddot_d = 0`).
    pub qddot_r: [D; 3],
}

impl ObjectModel {
    /// Number of robots.
    pub fn robots(&self) -> usize {
        self.sites.len()
    }

    /// State dimension: `6 + N_r`, or `6 + 2 N_r` with a contact lag.
    pub fn nx(&self) -> usize {
        let n = self.sites.len();
        if self.contact_lag_s.is_some() {
            6 + 2 * n
        } else {
            6 + n
        }
    }

    /// Robot `i`'s contact point's sliding speed `d_i'`: the lagged state `v_i` with a contact
    /// lag, else the commanded `ddot_i`.
    #[inline]
    pub fn contact_rate<D: Scalar>(&self, x: &[D], u: &[D], i: usize) -> D {
        let n = self.sites.len();
        if self.contact_lag_s.is_some() {
            x[6 + n + i]
        } else {
            u[n + i]
        }
    }

    /// Input dimension `2 N_r`.
    pub fn nu(&self) -> usize {
        2 * self.sites.len()
    }

    /// The prediction's inertial parameters `Psi_bar + Psi_hat_I`.
    pub fn predicted_inertia(&self, params: &[f64]) -> InertialParams {
        self.nominal
            .plus(&params[ParamLayout::PSI_I..ParamLayout::PSI_I + 4])
    }

    /// `s`, `qdot_r`, `qddot_r` of the stage state against the stage reference.
    pub fn tracking<D: Scalar>(&self, ctx: &StageContext, x: &[D]) -> Tracking<D> {
        let r = ctx.x_ref;
        let qe: [D; 3] = std::array::from_fn(|i| x[i] - r[i]);
        let qde: [D; 3] = std::array::from_fn(|i| x[3 + i] - r[3 + i]);
        Tracking {
            s: std::array::from_fn(|i| qde[i] + qe[i] * self.lambda),
            qdot_r: std::array::from_fn(|i| -(qe[i] * self.lambda) + r[3 + i]),
            qddot_r: std::array::from_fn(|i| -(qde[i] * self.lambda)),
        }
    }

    /// `qdot_r` of [`ObjectModel::tracking`] alone (the friction prediction needs only it; the
    /// same operations, so the same values).
    pub fn reference_velocity<D: Scalar>(&self, ctx: &StageContext, x: &[D]) -> [D; 3] {
        let r = ctx.x_ref;
        std::array::from_fn(|i| -((x[i] - r[i]) * self.lambda) + r[3 + i])
    }

    /// Robot `i`'s contact coordinate as it acts: saturated when [`ObjectModel::contact_range`]
    /// is set.
    #[inline]
    pub fn contact<D: Scalar>(&self, x: &[D], i: usize) -> D {
        let d = x[6 + i];
        match &self.contact_range {
            Some(r) if d.re() > r[i][1] => D::from(r[i][1]),
            Some(r) if d.re() < r[i][0] => D::from(r[i][0]),
            _ => d,
        }
    }

    /// The robots' wrench `tau(x, u)` about `p`.
    pub fn wrench<D: Scalar>(&self, rot: &Rotation<D>, x: &[D], u: &[D]) -> [D; 3] {
        let n = self.sites.len();
        robot_wrench_with(rot, &self.sites, &u[..n], |i| self.contact(x, i))
    }

    /// The factors the prediction multiplies `Psi_hat_f` by (per component, the friction force
    /// is `-factor * Psi_hat_f`), see [`FrictionPrediction`].
    pub fn friction_directions<D: Scalar>(
        &self,
        ctx: &StageContext,
        psi: &InertialParams,
        pf: &[f64],
        x: &[D],
    ) -> [D; 3] {
        let (speed, rate, on_motion) = match self.friction {
            FrictionPrediction::Tracking => {
                return friction_regressor(self.reference_velocity(ctx, x));
            }
            FrictionPrediction::RestDamped { speed, rate } => (speed, rate, false),
            FrictionPrediction::Motion { speed, rate } => (speed, rate, true),
        };
        let r = ctx.x_ref;
        let e2 = FRICTION_SMOOTHING * FRICTION_SMOOTHING;
        let v_ref = distance(r[3], r[4]);
        let w_t = v_ref / (v_ref * v_ref + e2).sqrt();
        let w = [w_t, w_t, r[5].abs() / (r[5] * r[5] + e2).sqrt()];
        let qdot_r: [D; 3] = std::array::from_fn(|i| {
            if on_motion {
                x[3 + i] * w[i] + r[3 + i]
            } else {
                -((x[i] - r[i]) * (self.lambda * w[i])) + r[3 + i]
            }
        });
        let g = friction_regressor(qdot_r);
        let inertia = [psi.mass(), psi.mass(), psi.inertia_p()];
        let scale = [speed, speed, rate];
        std::array::from_fn(|i| {
            // Damping per unit of Psi_hat_f: 1 / scale, at most 1.5 inertia / (dt Psi_hat_f).
            let k = if pf[i] > 1e-9 {
                (1.0 / scale[i]).min(1.5 * inertia[i].max(1e-6) / (ctx.dt.max(1e-6) * pf[i]))
            } else {
                0.0
            };
            g[i] + x[3 + i] * (k * (1.0 - w[i]))
        })
    }

    /// Predicted acceleration (certainty equivalence, SPEC 3.4):
    /// `H qddot = tau - C qdot - Y_f(qdot_r) Psi_hat_f` with `H`, `C` at `Psi_bar + Psi_hat_I`.
    pub fn acceleration<D: Scalar>(
        &self,
        ctx: &StageContext,
        rot: &Rotation<D>,
        x: &[D],
        u: &[D],
    ) -> [D; 3] {
        let psi = self.predicted_inertia(ctx.params);
        let pf = &ctx.params[ParamLayout::PSI_F..ParamLayout::PSI_F + 3];
        let yf = self.friction_directions(ctx, &psi, pf, x);
        let tau = self.wrench(rot, x, u);
        let cq = coriolis_times(&psi, rot, x[5], [x[3], x[4], x[5]]);
        let rhs: [D; 3] = std::array::from_fn(|i| tau[i] - cq[i] - yf[i] * pf[i]);
        solve_mass_matrix(&psi, rot, rhs)
    }
}

/// The planner's dynamics `xdot = [qdot, qddot(x, u), ddot]`, or with a contact lag
/// (`ObjectModel::contact_lag_s = Some(tau)`) `xdot = [qdot, qddot(x, u), v, (ddot - v) / tau]`.
#[derive(Debug, Clone)]
pub struct PlannerDynamics(pub ObjectModel);

impl DynamicsFn for PlannerDynamics {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn n_params(&self) -> usize {
        // The adapted inertia and friction.
        ParamLayout::T0
    }
    fn flow<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let n = self.0.robots();
        let a = self.0.acceleration(ctx, &Rotation::new(x[2]), x, u);
        // Entry by entry: `copy_from_slice` of jets is a `memcpy` call each (2 % of an RTI
        // iteration's instructions).
        let (xd, rest) = xdot.split_at_mut(6);
        #[allow(clippy::manual_memcpy)]
        for i in 0..3 {
            xd[i] = x[3 + i];
            xd[3 + i] = a[i];
        }
        match self.0.contact_lag_s {
            None => {
                for (d, &v) in rest[..n].iter_mut().zip(&u[n..2 * n]) {
                    *d = v;
                }
            }
            Some(tau) => {
                debug_assert!(tau > 0.0, "contact lag {tau} s: must be > 0");
                let rate = tau.recip();
                let (dd, vd) = rest.split_at_mut(n);
                for i in 0..n {
                    let v = x[6 + n + i];
                    dd[i] = v;
                    vd[i] = (u[n + i] - v) * rate;
                }
            }
        }
    }
}

/// The CLF constraint (eq. 44):
/// `h = s^T [ -tau + H qddot_r + C qdot_r + Y_f Psi_hat_f ] - 1/2 s^T K_D s >= 0`, with `H`, `C`
/// at the adapted inertia (so `Hbar qddot_r + Cbar qdot_r + Y_I Psi_hat_I` by linearity).
#[derive(Debug, Clone)]
pub struct ClfConstraint {
    /// The shared object model.
    pub model: ObjectModel,
    /// `K_D` (diagonal).
    pub k_d: [f64; 3],
    /// Priority of the CBFs over the CLF, node by node (`None`: the CLF never yields).
    pub yield_to_barriers: Option<ClfYield>,
}

/// Where the CLF yields to the barriers: at a node whose object or robot barrier value `B`
/// is below `distance_m`, `h_clf` is scaled by `weight + (1 - weight) B / distance_m`
/// (clamped), so its penalty no longer pulls the plan back to the reference next to an
/// obstacle. The scale is a frozen row scale ([`ocp_core::ConstraintFn::frozen_row_scales`]):
/// evaluated on the node's state at each solve's first iterate (every tick: the shifted plan),
/// held constant in the derivatives like a weight, and kept for the whole solve.
#[derive(Debug, Clone)]
pub struct ClfYield {
    /// Scale at the barrier (0..1).
    pub weight: f64,
    /// Barrier value where yielding starts (m).
    pub distance_m: f64,
    /// `R_jm` per obstacle.
    pub object_radii: Vec<f64>,
    /// `R_jr` per robot and obstacle.
    pub robot_radii: Vec<Vec<f64>>,
}

/// `sqrt(dx^2 + dy^2)` without `hypot`'s overflow guard, which costs several times more (the
/// planner's distances are metres and its speeds metres a second, nowhere near overflow).
#[inline]
fn distance(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

impl ClfYield {
    /// The scale at state `x` (plain numbers) and time `t`.
    pub fn scale(&self, model: &ObjectModel, params: &[f64], t: f64, x: &[f64]) -> f64 {
        let mut least = f64::INFINITY;
        let rot = Rotation::new(x[2]);
        for (j, &radius) in self.object_radii.iter().enumerate() {
            let (o, _) = ParamLayout::obstacle_at(params, j, t);
            least = least.min(distance(x[0] - o[0], x[1] - o[1]) - radius);
            for (i, site) in model.sites.iter().enumerate() {
                let (c, _) = RobotCbf::robot_centre(site, &rot, x, model.contact(x, i), 0.0);
                least = least.min(distance(c[0] - o[0], c[1] - o[1]) - self.robot_radii[i][j]);
            }
        }
        let blend = (least / self.distance_m).clamp(0.0, 1.0);
        self.weight + (1.0 - self.weight) * blend
    }
}

impl ConstraintFn for ClfConstraint {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn n_params(&self) -> usize {
        match &self.yield_to_barriers {
            Some(y) => ParamLayout {
                obstacles: y.object_radii.len(),
            }
            .len(),
            None => ParamLayout::T0,
        }
    }
    fn nh(&self) -> usize {
        1
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        let m = &self.model;
        let psi = m.predicted_inertia(ctx.params);
        let tr = m.tracking(ctx, x);
        let rot = Rotation::new(x[2]);
        // Y_I Psi = H qddot_r + C qdot_r (the regressor's identity, tested), formed directly:
        // with the centre of mass at `p` both are a few products.
        let h_a = mass_matrix_times(&psi, &rot, tr.qddot_r);
        let c_v = coriolis_times(&psi, &rot, x[5], tr.qdot_r);
        let yf = friction_regressor(tr.qdot_r);
        let pf = &ctx.params[ParamLayout::PSI_F..ParamLayout::PSI_F + 3];
        let tau = m.wrench(&rot, x, u);
        let mut value = D::zero();
        for i in 0..3 {
            let feed = yf[i] * pf[i] - tau[i] + h_a[i] + c_v[i];
            value += tr.s[i] * feed - tr.s[i] * tr.s[i] * (0.5 * self.k_d[i]);
        }
        h[0] = value;
    }

    fn frozen_row_scales(
        &self,
        ctx: &StageContext,
        x: &[f64],
        _u: &[f64],
        scales: &mut [f64],
    ) -> bool {
        match &self.yield_to_barriers {
            Some(y) => {
                scales[0] = y.scale(&self.model, ctx.params, ctx.t, x);
                true
            }
            None => false,
        }
    }
}

/// Distance-type barrier `B = |e| - R` and its time derivatives for a relative position `e`,
/// velocity `edot` and acceleration `eddot`: returns `(B, Bdot, Bddot)`.
pub fn distance_barrier<D: Scalar>(
    e: [D; 2],
    edot: [D; 2],
    eddot: [D; 2],
    radius: f64,
) -> (D, D, D) {
    let dist = (e[0] * e[0] + e[1] * e[1]).sqrt();
    let inv = dist.recip();
    let b = dist - radius;
    let bdot = (e[0] * edot[0] + e[1] * edot[1]) * inv;
    // (|edot|^2 + e . eddot) / |e| - (e . edot)^2 / |e|^3, with (e . edot) / |e| = Bdot.
    let bddot = (edot[0] * edot[0] + edot[1] * edot[1] + e[0] * eddot[0] + e[1] * eddot[1]
        - bdot * bdot)
        * inv;
    (b, bdot, bddot)
}

/// Object CBFs of relative degree 2 (eqs. 45a, 46a), one per obstacle:
/// `B = |O_j - p| - R_jm`, `h = Bddot + beta Bdot + alpha B`, `Bddot` through the predicted
/// `qddot(x, u)` and the obstacle's constant-velocity motion.
///
/// `qddot` is the planner dynamics' flow where the solver hands it over
/// ([`ocp_core::StageContext::flow`]), else [`ObjectModel::acceleration`] of `model`: the two
/// are the same numbers only if `model` is the problem's dynamics' model, as
/// [`crate::planner::build_problem`] makes it.
#[derive(Debug, Clone)]
pub struct ObjectCbf {
    /// The shared object model.
    pub model: ObjectModel,
    /// Barrier radius `R_jm` of each obstacle.
    pub radii: Vec<f64>,
    /// `alpha`.
    pub alpha: f64,
    /// `beta`.
    pub beta: f64,
}

impl ConstraintFn for ObjectCbf {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn n_params(&self) -> usize {
        ParamLayout {
            obstacles: self.radii.len(),
        }
        .len()
    }
    fn nh(&self) -> usize {
        self.radii.len()
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        // The predicted acceleration: the planner dynamics' own (`xdot[3..6]`, the same
        // function at the same point), where the solver hands their flow over.
        let a = match ctx.flow::<D>() {
            Some(xdot) => [xdot[3], xdot[4]],
            None => {
                let a = self.model.acceleration(ctx, &Rotation::new(x[2]), x, u);
                [a[0], a[1]]
            }
        };
        for (j, &radius) in self.radii.iter().enumerate() {
            let (o, v) = ParamLayout::obstacle_at(ctx.params, j, ctx.t);
            let e = [x[0] - o[0], x[1] - o[1]];
            let edot = [x[3] - v[0], x[4] - v[1]];
            let (b, bd, bdd) = distance_barrier(e, edot, a, radius);
            h[j] = bdd + bd * self.beta + b * self.alpha;
        }
    }
}

/// Robot CBFs of relative degree 1 (eqs. 45b, 46b), one per robot and obstacle (robot-major):
/// `B = |O_j - Rc_i| - R_jr`, `h = Bdot + alpha B`, `Rc_i = p + R(theta) (r_i - l_i n_i)`.
#[derive(Debug, Clone)]
pub struct RobotCbf {
    /// The shared object model.
    pub model: ObjectModel,
    /// Barrier radius `R_jr` for robot `i` and obstacle `j` at `[i][j]`.
    pub radii: Vec<Vec<f64>>,
    /// `alpha`.
    pub alpha: f64,
    /// Saturation `c` of the rows (0: none): each row is `c tanh(h / c)` instead of `h`. The
    /// rows keep their sign, so the barrier's safe set is the same, and near `h = 0` they are
    /// `h`; far from the obstacle they flatten at `c`, where the relaxed barrier's gradient
    /// `-rho / h` would otherwise keep pushing the robots away from an obstacle they are
    /// nowhere near (`PlannerConfig::robot_cbf_saturation`).
    pub saturation: f64,
}

impl RobotCbf {
    /// A row's value from `h = Bdot + alpha B`: `h`, or `c tanh(h / c)` with a saturation `c`.
    #[inline]
    pub fn saturate<D: Scalar>(&self, h: D) -> D {
        Self::saturate_with(self.saturation, h)
    }

    /// `c tanh(h / c)`, or `h` for `c = 0`.
    #[inline]
    fn saturate_with<D: Scalar>(c: f64, h: D) -> D {
        if c > 0.0 {
            (h * c.recip()).tanh() * c
        } else {
            h
        }
    }

    /// The saturation in effect at a stage: [`RobotCbf::saturation`], unless the tick's
    /// parameters suspend it ([`ParamLayout::SATURATION_OFF`]).
    #[inline]
    pub fn saturation_at(&self, params: &[f64]) -> f64 {
        if params[ParamLayout::SATURATION_OFF] > 0.0 {
            0.0
        } else {
            self.saturation
        }
    }

    /// Robot `i`'s centre `Rc_i` and its velocity.
    pub fn robot_centre<D: Scalar>(
        site: &ContactSite,
        rot: &Rotation<D>,
        x: &[D],
        d: D,
        ddot: D,
    ) -> ([D; 2], [D; 2]) {
        let cb = [
            d * site.tangent[0] + site.origin[0] - site.standoff * site.normal[0],
            d * site.tangent[1] + site.origin[1] - site.standoff * site.normal[1],
        ];
        let cw = rot.apply_d(cb);
        let tw = rot.apply(site.tangent);
        let w = x[5];
        let pos = [x[0] + cw[0], x[1] + cw[1]];
        let vel = [
            x[3] - w * cw[1] + tw[0] * ddot,
            x[4] + w * cw[0] + tw[1] * ddot,
        ];
        (pos, vel)
    }
}

impl ConstraintFn for RobotCbf {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn n_params(&self) -> usize {
        ParamLayout {
            obstacles: self.radii.iter().map(Vec::len).max().unwrap_or(0),
        }
        .len()
    }
    fn nh(&self) -> usize {
        self.radii.iter().map(Vec::len).sum()
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        let mut row = 0;
        let rot = Rotation::new(x[2]);
        let c = self.saturation_at(ctx.params);
        for (i, site) in self.model.sites.iter().enumerate() {
            let (pos, vel) = Self::robot_centre(
                site,
                &rot,
                x,
                self.model.contact(x, i),
                self.model.contact_rate(x, u, i),
            );
            for (j, &radius) in self.radii[i].iter().enumerate() {
                let (o, v) = ParamLayout::obstacle_at(ctx.params, j, ctx.t);
                let e = [pos[0] - o[0], pos[1] - o[1]];
                let edot = [vel[0] - v[0], vel[1] - v[1]];
                let dist = (e[0] * e[0] + e[1] * e[1]).sqrt();
                let b = dist - radius;
                let bdot = (e[0] * edot[0] + e[1] * edot[1]) / dist;
                h[row] = Self::saturate_with(c, bdot + b * self.alpha);
                row += 1;
            }
        }
    }
}

/// Clearance barriers at the end of the horizon: `B = |O_j - p| - R_jm` for the object and
/// `B = |O_j - Rc_i| - R_jr` for each robot, `>= 0` (no input: the terminal node's). The
/// closed-loop planner adds them as terminal penalties so that a plan cannot postpone a
/// violation past its horizon (B1 has none).
#[derive(Debug, Clone)]
pub struct TerminalClearance {
    /// The shared object model.
    pub model: ObjectModel,
    /// Barrier radius `R_jm` of each obstacle.
    pub object_radii: Vec<f64>,
    /// Barrier radius `R_jr` for robot `i` and obstacle `j` at `[i][j]` (empty: object only).
    pub robot_radii: Vec<Vec<f64>>,
}

impl ConstraintFn for TerminalClearance {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn n_params(&self) -> usize {
        ParamLayout {
            obstacles: self.object_radii.len(),
        }
        .len()
    }
    fn nh(&self) -> usize {
        self.object_radii.len() + self.robot_radii.iter().map(Vec::len).sum::<usize>()
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        let mut row = 0;
        for (j, &radius) in self.object_radii.iter().enumerate() {
            let (o, _) = ParamLayout::obstacle_at(ctx.params, j, ctx.t);
            let (ex, ey) = (x[0] - o[0], x[1] - o[1]);
            h[row] = (ex * ex + ey * ey).sqrt() - radius;
            row += 1;
        }
        let rot = Rotation::new(x[2]);
        for (i, site) in self.model.sites.iter().enumerate() {
            let (pos, _) =
                RobotCbf::robot_centre(site, &rot, x, self.model.contact(x, i), D::zero());
            for (j, &radius) in self.robot_radii[i].iter().enumerate() {
                let (o, _) = ParamLayout::obstacle_at(ctx.params, j, ctx.t);
                let (ex, ey) = (pos[0] - o[0], pos[1] - o[1]);
                h[row] = (ex * ex + ey * ey).sqrt() - radius;
                row += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::b1::b1_layout;
    use ocp_core::autodiff::Jet;

    /// The friction prediction's shortcut gives exactly `tracking`'s `qdot_r`, values and
    /// derivatives.
    #[test]
    fn reference_velocity_is_trackings_qdot_r() {
        let model = b1_layout().model;
        let x_ref = [0.3, -0.2, 0.1, 0.4, 0.5, -0.6, 0.0, 0.0];
        let ctx = StageContext {
            x_ref: &x_ref,
            ..StageContext::at_time(0.0)
        };
        let x: Vec<Jet> = [1.1, -0.7, 0.4, 0.2, -0.3, 0.9, 0.05, -0.1]
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let j = Jet::from(v);
                if i < 6 {
                    j.derivative(i % 6)
                } else {
                    j
                }
            })
            .collect();
        let full = model.tracking(&ctx, &x).qdot_r;
        let short = model.reference_velocity(&ctx, &x);
        for (a, b) in full.iter().zip(&short) {
            assert_eq!(a.re.to_bits(), b.re.to_bits());
            assert_eq!(a.eps, b.eps);
        }
    }
}
