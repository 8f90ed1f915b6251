//! The planner's settings: every number and switch, with the defaults of SPEC 3.9
//! ([`PlannerConfig::default`]) and the paper's Table 1 ([`PlannerConfig::paper`]).

use serde::{Deserialize, Serialize};

/// Which set of defaults fills the `[planner]` keys a file leaves out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// SPEC 3.9: Table 1 with CBF `eps = 0.05` and friction-only adaptation.
    #[default]
    Default,
    /// The paper's Table 1 exactly (see [`PlannerConfig::paper`]).
    Paper,
}

/// A constraint family that can be enforced hard instead of as a relaxed-barrier penalty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintFamily {
    /// Force, contact-range and contact-speed bounds.
    Bounds,
    /// The control Lyapunov function.
    Clf,
    /// The object's obstacle CBFs.
    ObjectCbf,
    /// The robots' obstacle CBFs.
    RobotCbf,
}

impl ConstraintFamily {
    /// The family's name in a scenario file (`planner.hard`).
    pub fn key(self) -> &'static str {
        match self {
            ConstraintFamily::Bounds => "bounds",
            ConstraintFamily::Clf => "clf",
            ConstraintFamily::ObjectCbf => "object_cbf",
            ConstraintFamily::RobotCbf => "robot_cbf",
        }
    }
}

/// Every number and switch the planner uses, resolved from a [`crate::scenario::PlannerSection`] and its preset.
/// Field names are the `[planner]` keys of a scenario file (`crate::scenario`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannerConfig {
    /// The preset the unset keys came from.
    pub preset: Preset,
    /// Nominal mass (kg) of the planner's model.
    pub nominal_mass_kg: f64,
    /// Nominal yaw inertia about `p`, `I_p` (kg m^2).
    pub nominal_inertia_kgm2: f64,
    /// Nominal COM offset in the body frame (m).
    pub nominal_com_offset_m: [f64; 2],
    /// Adaptation on at all (false keeps `Psi_hat = 0`).
    pub adaptive: bool,
    /// CLF penalty on.
    pub clf: bool,
    /// Object CBFs on.
    pub object_cbf: bool,
    /// Robot CBFs on.
    pub robot_cbf: bool,
    /// Friction adaptation (`Gamma_f`), when `adaptive`.
    pub adapt_friction: bool,
    /// Inertial adaptation (`Gamma_I`), when `adaptive`.
    pub adapt_inertial: bool,
    /// Margin added to every barrier radius (m).
    pub safety_margin_m: f64,
    /// Families enforced as hard constraints instead of penalties (once the solver supports them).
    pub hard: Vec<ConstraintFamily>,
    /// Horizon (s).
    pub horizon_s: f64,
    /// Shooting interval (s); divides `horizon_s` into an integer number of nodes.
    pub dt_s: f64,
    /// Planner rate (Hz); the adaptive law steps `1 / rate_hz`.
    pub rate_hz: f64,
    /// SQP iterations per tick (1 = real-time iteration).
    pub sqp_iterations_per_tick: usize,
    /// Average translational speed of the reference (m/s).
    pub v_avg: f64,
    /// Average yaw rate of the reference (rad/s).
    pub omega_avg: f64,
    /// Gains on `Psi_I = [m, I_p, m r_Gx, m r_Gy]` (see [`PlannerConfig::effective_gamma_i`]).
    pub gamma_i: [f64; 4],
    /// Gains on `Psi_f = [F_x, F_y, M_z]` (see [`PlannerConfig::effective_gamma_f`]).
    pub gamma_f: [f64; 3],
    /// Leakage of the adaptive law (1/s).
    pub sigma: f64,
    /// Tracking gain `lambda`.
    pub lambda: f64,
    /// Stage weights on `[x, y, theta, vx, vy, omega]`.
    pub q: [f64; 6],
    /// Terminal weights on `[x, y, theta, vx, vy, omega]`.
    pub qf: [f64; 6],
    /// Weight on `d - d_prev*` (times identity).
    pub qd: f64,
    /// Input weight (times identity).
    pub r: f64,
    /// Weight of the pushing forces when set (`None`, the default: `r` for every input). With
    /// Coulomb friction the force weight leaves a steady-state offset, a plan that would rather
    /// push a little less than the breakaway force and stop short than pay for the last
    /// newtons. 0.005 removes most of it (Fig. 7), but the deterministic full-fidelity demo then
    /// spins the box into a barrier and stalls, so it is opt-in (docs/adaptation.md, "Stopping
    /// short: the force weight").
    pub r_force: Option<f64>,
    /// Largest pushing force (N), before any per-robot grip limit.
    pub f_max_n: f64,
    /// Largest contact-point speed along a face (m/s).
    pub v_max: f64,
    /// CBF `alpha`.
    pub cbf_alpha: f64,
    /// Object CBF `beta`.
    pub cbf_beta: f64,
    /// CBF relaxed-barrier `rho`.
    pub cbf_rho: f64,
    /// CBF relaxed-barrier `eps`.
    pub cbf_eps: f64,
    /// CLF relaxed-barrier `rho`.
    pub clf_rho: f64,
    /// CLF relaxed-barrier `eps`.
    pub clf_eps: f64,
    /// Bounds relaxed-barrier `rho`.
    pub bound_rho: f64,
    /// Bounds relaxed-barrier `eps`.
    pub bound_eps: f64,
    /// CLF decay `K_D` (times identity).
    pub k_d: f64,
    /// Constraint tightening (m): the planner's CBFs use barrier radii this much larger than
    /// the scenario's `R_jm`, `R_jr`, so that the overshoot a relaxed barrier allows stays
    /// inside the tightening and the scenario's barriers hold (docs/safety.md has the study).
    /// 0.02 m by default since session 9 (no ideal-fidelity run of the 112 measured dips below
    /// a barrier, against one at -0.007 m without; docs/safety.md). The paper preset has none.
    pub cbf_tightening_m: f64,
    /// Approach speed of the reference after the pose reference has arrived while the object
    /// is outside the goal tolerance (m/s, rad/s): SPEC 3.6's remedy against stopping short.
    /// Zero in the paper preset.
    pub approach_speed: f64,
    /// Deceleration of the position reference over its last stretch (m/s^2): the reference
    /// slows from the cruise speed to `approach_speed` on arriving (docs/planner.md). Zero, in
    /// the paper preset, is eq. 18's constant speed up to the goal.
    pub approach_deceleration: f64,
    /// Scale of the CLF value at a node whose object or robot is at its barrier (1 = the CLF
    /// never yields). The CLF pulls the plan back to the straight reference and, equal in weight
    /// to the CBFs, outweighs them next to an obstacle (docs/safety.md); below 1, node by node,
    /// `h_clf` is scaled down linearly to this value as the node's least barrier value falls
    /// from `clf_yield_distance_m` to 0 (`ClfYield`). Not in the paper: 0.2 by default (it
    /// tripled the runs that reach the goal without any contact, docs/safety.md), 1 in the
    /// paper preset.
    pub clf_yield: f64,
    /// Barrier value (m) below which the CLF starts to yield.
    pub clf_yield_distance_m: f64,
    /// Route the reference round the first obstacle that blocks the straight line, on the side
    /// the team can push toward (`planner::route`). Not in the paper (whose reference is the
    /// straight line): on by default, off in the paper preset (docs/safety.md).
    pub route_reference: bool,
    /// Extra clearance of the routed waypoint beyond the object barrier radius (m).
    pub route_clearance_m: f64,
    /// Add the clearance barriers `B >= 0` at the terminal node as penalties (relaxed barrier
    /// of the CBFs), so a plan cannot postpone a violation past its horizon. Not in the paper;
    /// off by default and in B1 (docs/safety.md).
    pub terminal_clearance: bool,
    /// Real-time iterations take the full SQP step (the classic RTI scheme, `true`) or keep the
    /// filter line search of the first solve (`false`); docs/safety.md compares both.
    pub rti_full_step: bool,
    /// Apply the adaptation leakage only while the object moves (see `AdaptiveLaw`): at rest a
    /// constant leakage erases the friction estimate a stall needs to break free. On by default
    /// since session 5 (with the rest damping and the goal hold it raised the noisy full-fidelity
    /// study from 17 to 26 of 56 goals, docs/adaptation.md); SPEC 3.5's constant leakage is
    /// `false`. The paper preset has no leakage at all (`sigma = 0`).
    pub leak_only_moving: bool,
    /// The prediction damps the object's velocity where the reference is at rest instead of
    /// reading the friction regressor on `qdot_ref - lambda q_e` there
    /// (`FrictionPrediction::RestDamped`, docs/adaptation.md "The end-game at the goal"). Not in
    /// the paper: on by default, off in the paper preset.
    pub friction_rest_damping: bool,
    /// Where the reference moves, the prediction reads the friction's direction on the
    /// reference velocity plus the predicted velocity instead of on `qdot_ref - lambda q_e`
    /// (`FrictionPrediction::Motion`, which includes the rest damping): no position feedback,
    /// so no negative stiffness across the path. Not in the paper: on by default, off in the
    /// paper preset (docs/adaptation.md, "Friction on the predicted motion": 85 of 112 noisy
    /// full-fidelity runs reach the goal with no obstacle contact, 79 with 7 runs with one).
    pub friction_on_motion: bool,
    /// Speed (m/s) and yaw rate (rad/s) at which that damping equals the adapted friction.
    pub friction_damping_scale: [f64; 2],
    /// Inside this fraction of the position tolerance the position reference holds the current
    /// position (the yaw reference still goes to the goal) and the translational friction
    /// estimates hold, until the object leaves the tolerance (docs/adaptation.md). 0 disables
    /// it (the paper preset): eq. 18 then pulls to the exact goal point, which a team that can
    /// only push may be unable to reach without overshooting.
    pub goal_hold_fraction: f64,
    /// Weight of the CLF penalty while the position reference holds at the goal
    /// (`goal_hold_fraction`), in `[0, 1]`; 1 elsewhere. Applies to the soft CLF only (a hard
    /// one, `hard = ["clf"]`, is left as it is). At the goal the CLF's demanded
    /// decrease cannot be met against static friction: at full weight its violations (to
    /// -160) dominated the end-game plans and, at ideal fidelity, the box stayed 0.1-0.2 rad
    /// off the goal yaw with the robots idle; at weight 0 the full-fidelity runs lost the last
    /// tenth of a radian the CLF had turned them (docs/adaptation.md, session 9, has the
    /// studies of 1, 0.2 and 0). 1 (no change) in the paper preset, which never holds.
    pub goal_hold_clf_weight: f64,
    /// Saturation `c` of the robot CBF rows (0: none, the paper's): each row `h = Bdot + alpha
    /// B` enters its relaxed barrier as `c tanh(h / c)`. The safe set is the same and rows near
    /// zero are unchanged; far from the obstacles the rows flatten, so the barrier's log no
    /// longer pushes robots that are nowhere near an obstacle (at the hardware scenario's goal,
    /// 1.1 m from it, that push was what took the end-game apart: docs/safety.md, "Session 24:
    /// saturated robot barriers"). 1 by default, within [`Self::robot_cbf_saturation_radius_m`]
    /// of the goal; 0 (off) in the paper preset.
    pub robot_cbf_saturation: f64,
    /// Where [`Self::robot_cbf_saturation`] acts: only in ticks whose object is within this
    /// distance (m) of the goal; further away the rows are plain. 1 m by default: saturated
    /// in every tick, the rows cost the full-fidelity runs 1-2.4 s on five scenarios (the
    /// plain rows' far field changes how the plans start); near the goal only, they keep the
    /// end-game's gain and not that cost (docs/safety.md, "Session 25"). Infinite (in code; a
    /// scenario file takes any radius larger than the course): in every
    /// tick.
    pub robot_cbf_saturation_radius_m: f64,
    /// The robots' lag (s) on the sliding of their contact points along their faces, as the
    /// planner's model has it (`ObjectModel::contact_lag_s`): the plan's sliding speeds follow
    /// the commanded ones through a first-order lag of this time constant, and the state holds
    /// them. 0, the default, for none: the plan sets the sliding speeds directly (SPEC 3.4).
    /// docs/controller.md, "The robots' lag in the planner's model". Not with a hard robot CBF:
    /// with the lag its rows read the state alone, so a tick starting inside a barrier would
    /// have no feasible QP (refused by the scenario's validation).
    pub contact_lag_s: f64,
    /// Integrate the adaptive law only while the previous plan pushes (its forces now sum to
    /// more than [`PUSH_GATE_N`]) or the object moves. At rest without a push the tracking
    /// error carries no information about friction, but the prediction's friction (read on the
    /// reference velocity) still makes the plan expect the object to slide back, and that error
    /// wound the friction estimates up to their clamps, after which no push the team can give
    /// looked worth making (docs/adaptation.md). Not in the paper: on by default, off in the
    /// paper preset.
    pub adapt_only_pushing: bool,
    /// One translational friction estimate for both world axes (`F_x = F_y`): Coulomb friction
    /// on a uniform floor does not depend on the direction of sliding, while SPEC 3.5's two
    /// per-axis magnitudes drift apart on a path that is not along an axis (docs/adaptation.md,
    /// "One friction magnitude"). Not in the paper: on by default, off in the paper preset.
    pub isotropic_friction: bool,
    /// Keep the footprints of robots on one face or on adjacent faces apart: a linear penalty
    /// on their contact coordinates (`planner::spacing`). Not in the paper, whose robots may
    /// both slide toward the corner they share (the hardware run at full fidelity: two robots
    /// crowding one corner deliver a fraction of their pushes). On by default since session 8
    /// (104 of 112 noisy full-fidelity runs reach, 85 without; docs/adaptation.md), off in the
    /// paper preset.
    pub robot_spacing: bool,
    /// Room kept between two robots' footprints by `robot_spacing` (m).
    pub robot_spacing_margin_m: f64,
    /// Where the robots' pushes are measured (`full` fidelity), correct the desired motion of
    /// the adaptive law for the difference between the pushes delivered over the last tick and
    /// the ones commanded, so the law does not read the robots' shortfall as friction. Not in
    /// the paper: on by default (it does nothing at `ideal` fidelity, where nothing is
    /// measured), off in the paper preset.
    pub adapt_on_measured_push: bool,
    /// Where the robots' positions are measured (`full` fidelity), start each plan's contact
    /// coordinates from where the robots' fronts are along their faces instead of from the
    /// previous plan, for each robot whose front is within [`Self::contact_from_robots_gap_m`]
    /// of its face (docs/adaptation.md, "Plans that start where the robots are": 79 of 112
    /// noisy full-fidelity runs reach the goal, 46 without, with as many runs with an obstacle
    /// contact). It does nothing at `ideal` fidelity. Not in the paper: on by default, off in
    /// the paper preset.
    pub contact_from_robots: bool,
    /// Largest gap (m) between a robot's front and its face at which
    /// [`Self::contact_from_robots`] reads the robot's contact coordinate; a robot further
    /// away (walking back to its face, or thrown off it) keeps the previous plan's. Without
    /// this gate the measured coordinate of a robot far from its face started the plans, and
    /// the Fig. 10 runs touched the walking people more often (docs/adaptation.md).
    pub contact_from_robots_gap_m: f64,
}

/// Total planned push (N) below which the plan counts as not pushing
/// ([`PlannerConfig::adapt_only_pushing`]).
pub const PUSH_GATE_N: f64 = 1.0;

impl Default for PlannerConfig {
    /// SPEC 3.9.
    fn default() -> Self {
        PlannerConfig {
            preset: Preset::Default,
            nominal_mass_kg: 6.0,
            nominal_inertia_kgm2: 1.0,
            nominal_com_offset_m: [0.0, 0.0],
            adaptive: true,
            clf: true,
            object_cbf: true,
            robot_cbf: true,
            adapt_friction: true,
            adapt_inertial: false,
            safety_margin_m: 0.1,
            hard: Vec::new(),
            horizon_s: 5.0,
            dt_s: 0.1,
            rate_hz: 100.0,
            sqp_iterations_per_tick: 1,
            v_avg: 0.5,
            omega_avg: 0.8,
            gamma_i: [300.0, 200.0, 100.0, 100.0],
            gamma_f: [200.0, 200.0, 20.0],
            sigma: 0.05,
            lambda: 3.0,
            q: [2.0, 2.2, 0.2, 0.3, 0.3, 0.1],
            qf: [150.0, 150.0, 3.0, 3.0, 3.0, 8.0],
            qd: 0.1,
            r: 0.01,
            r_force: None,
            f_max_n: 70.0,
            v_max: 1.0,
            cbf_alpha: 4.0,
            cbf_beta: 4.0,
            cbf_rho: 0.8,
            cbf_eps: 0.05,
            clf_rho: 1.0,
            clf_eps: 0.5,
            bound_rho: 0.1,
            bound_eps: 0.01,
            k_d: 3.0,
            cbf_tightening_m: 0.02,
            approach_speed: 0.15,
            approach_deceleration: 0.4,
            rti_full_step: false,
            terminal_clearance: false,
            route_reference: true,
            route_clearance_m: 0.3,
            clf_yield: 0.2,
            clf_yield_distance_m: 0.5,
            leak_only_moving: true,
            friction_rest_damping: true,
            friction_on_motion: true,
            friction_damping_scale: [0.5, 1.5],
            goal_hold_fraction: 0.8,
            goal_hold_clf_weight: 0.2,
            robot_cbf_saturation: 1.0,
            robot_cbf_saturation_radius_m: 1.0,
            contact_lag_s: 0.0,
            adapt_only_pushing: true,
            isotropic_friction: true,
            robot_spacing: true,
            robot_spacing_margin_m: 0.05,
            adapt_on_measured_push: true,
            contact_from_robots: true,
            contact_from_robots_gap_m: 0.03,
        }
    }
}

impl PlannerConfig {
    /// The paper's Table 1 exactly (`preset = "paper"`): SPEC 3.9 except CBF `eps = 0.5`,
    /// inertial adaptation **on** with Table 1's `Gamma_I = diag(300, 200, 100, 100)`, friction
    /// adaptation **off** (the paper adapts the inertial parameters only) and no leakage
    /// (`sigma = 0`). `F_max` stays 70 N (Table 1's 0.7 is a typo, SPEC 3.9).
    pub fn paper() -> Self {
        PlannerConfig {
            preset: Preset::Paper,
            cbf_eps: 0.5,
            adapt_inertial: true,
            adapt_friction: false,
            sigma: 0.0,
            approach_speed: 0.0,
            approach_deceleration: 0.0,
            clf_yield: 1.0,
            route_reference: false,
            friction_rest_damping: false,
            friction_on_motion: false,
            goal_hold_fraction: 0.0,
            goal_hold_clf_weight: 1.0,
            robot_cbf_saturation: 0.0,
            // Unused without a saturation; finite, so that `check`'s resolved scenario reads
            // back (a scenario file takes no infinity).
            robot_cbf_saturation_radius_m: 1.0,
            adapt_only_pushing: false,
            isotropic_friction: false,
            robot_spacing: false,
            adapt_on_measured_push: false,
            contact_from_robots: false,
            r_force: None,
            cbf_tightening_m: 0.0,
            ..PlannerConfig::default()
        }
    }

    /// The settings of a preset with no key overridden.
    pub fn from_preset(preset: Preset) -> Self {
        match preset {
            Preset::Default => PlannerConfig::default(),
            Preset::Paper => PlannerConfig::paper(),
        }
    }

    /// Number of shooting intervals `horizon_s / dt_s` (validated to be an integer on load).
    pub fn horizon_nodes(&self) -> usize {
        let n = (self.horizon_s / self.dt_s).round();
        if n.is_finite() && n >= 1.0 {
            n as usize
        } else {
            1
        }
    }

    /// Planner tick `1 / rate_hz` (s).
    pub fn tick_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// `Gamma_I` as the adaptive law uses it: `gamma_i` when `adaptive && adapt_inertial`, else 0.
    pub fn effective_gamma_i(&self) -> [f64; 4] {
        if self.adaptive && self.adapt_inertial {
            self.gamma_i
        } else {
            [0.0; 4]
        }
    }

    /// `Gamma_f` as the adaptive law uses it: `gamma_f` when `adaptive && adapt_friction`, else 0.
    pub fn effective_gamma_f(&self) -> [f64; 3] {
        if self.adaptive && self.adapt_friction {
            self.gamma_f
        } else {
            [0.0; 3]
        }
    }

    /// Whether `family` is to be enforced as a hard constraint.
    pub fn is_hard(&self, family: ConstraintFamily) -> bool {
        self.hard.contains(&family)
    }
}
