//! The `[planner]` table: the raw section as written ([`PlannerSection`], every key optional)
//! and the resolved settings ([`PlannerConfig`], every value filled from the preset).

use serde::Deserialize;

pub use crate::planner::config::{ConstraintFamily, PlannerConfig, Preset};

/// The `[planner]` table exactly as written in the file: `None` for every key left out.
/// [`PlannerSection::resolve`] fills the gaps from the preset.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSection {
    /// Nominal mass (kg) of the planner's model.
    pub nominal_mass_kg: Option<f64>,
    /// Nominal yaw inertia about `p`, `I_p` (kg m^2).
    pub nominal_inertia_kgm2: Option<f64>,
    /// Nominal COM offset in the body frame (m).
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    pub nominal_com_offset_m: Option<[f64; 2]>,
    /// Adaptation on at all.
    pub adaptive: Option<bool>,
    /// CLF penalty on.
    pub clf: Option<bool>,
    /// Object CBFs on.
    pub object_cbf: Option<bool>,
    /// Robot CBFs on.
    pub robot_cbf: Option<bool>,
    /// Preset that supplies the defaults.
    pub preset: Option<Preset>,
    /// Friction adaptation (SPEC 3.5).
    pub adapt_friction: Option<bool>,
    /// Inertial adaptation (SPEC 3.5).
    pub adapt_inertial: Option<bool>,
    /// Margin added to the barrier radii (m).
    pub safety_margin_m: Option<f64>,
    /// Families enforced as hard constraints.
    pub hard: Option<Vec<ConstraintFamily>>,
    /// Horizon (s).
    pub horizon_s: Option<f64>,
    /// Shooting interval (s).
    pub dt_s: Option<f64>,
    /// Planner rate (Hz).
    pub rate_hz: Option<f64>,
    /// SQP iterations per tick.
    pub sqp_iterations_per_tick: Option<usize>,
    /// Reference speed (m/s).
    pub v_avg: Option<f64>,
    /// Reference yaw rate (rad/s).
    pub omega_avg: Option<f64>,
    /// Inertial adaptation gains.
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    pub gamma_i: Option<[f64; 4]>,
    /// Friction adaptation gains.
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    pub gamma_f: Option<[f64; 3]>,
    /// Leakage (1/s).
    pub sigma: Option<f64>,
    /// Tracking gain `lambda`.
    pub lambda: Option<f64>,
    /// Stage weights.
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    pub q: Option<[f64; 6]>,
    /// Terminal weights.
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    pub qf: Option<[f64; 6]>,
    /// Weight on `d - d_prev*`.
    pub qd: Option<f64>,
    /// Input weight.
    pub r: Option<f64>,
    /// Force weight; see `PlannerConfig::r_force`.
    pub r_force: Option<f64>,
    /// Largest pushing force (N).
    pub f_max_n: Option<f64>,
    /// Largest contact-point speed (m/s).
    pub v_max: Option<f64>,
    /// CBF `alpha`.
    pub cbf_alpha: Option<f64>,
    /// CBF `beta`.
    pub cbf_beta: Option<f64>,
    /// CBF relaxed-barrier `rho`.
    pub cbf_rho: Option<f64>,
    /// CBF relaxed-barrier `eps`.
    pub cbf_eps: Option<f64>,
    /// CLF relaxed-barrier `rho`.
    pub clf_rho: Option<f64>,
    /// CLF relaxed-barrier `eps`.
    pub clf_eps: Option<f64>,
    /// Bounds relaxed-barrier `rho`.
    pub bound_rho: Option<f64>,
    /// Bounds relaxed-barrier `eps`.
    pub bound_eps: Option<f64>,
    /// CLF decay `K_D`.
    pub k_d: Option<f64>,
    /// Constraint tightening of the planner's barriers (m); see `PlannerConfig::cbf_tightening_m`.
    pub cbf_tightening_m: Option<f64>,
    /// Reference approach speed near the goal; see `PlannerConfig::approach_speed`.
    pub approach_speed: Option<f64>,
    /// Reference deceleration on arrival; see `PlannerConfig::approach_deceleration`.
    pub approach_deceleration: Option<f64>,
    /// Leakage only while moving; see `PlannerConfig::leak_only_moving`.
    pub leak_only_moving: Option<bool>,
    /// Velocity damping where the reference rests; see `PlannerConfig::friction_rest_damping`.
    pub friction_rest_damping: Option<bool>,
    /// Scales of that damping; see `PlannerConfig::friction_damping_scale`.
    #[serde(default, deserialize_with = "crate::scenario::exact::optional")]
    pub friction_damping_scale: Option<[f64; 2]>,
    /// Friction read on the predicted motion; see `PlannerConfig::friction_on_motion`.
    pub friction_on_motion: Option<bool>,
    /// Position hold near the goal; see `PlannerConfig::goal_hold_fraction`.
    pub goal_hold_fraction: Option<f64>,
    /// The CLF's weight while the position holds; see `PlannerConfig::goal_hold_clf_weight`.
    pub goal_hold_clf_weight: Option<f64>,
    /// Saturation of the robot CBF rows; see `PlannerConfig::robot_cbf_saturation`.
    pub robot_cbf_saturation: Option<f64>,
    /// Where the saturation acts; see `PlannerConfig::robot_cbf_saturation_radius_m`.
    pub robot_cbf_saturation_radius_m: Option<f64>,
    /// The robots' lag on their contact points' sliding; see `PlannerConfig::contact_lag_s`.
    pub contact_lag_s: Option<f64>,
    /// Adaptation only while the plan pushes or the object moves; see
    /// `PlannerConfig::adapt_only_pushing`.
    pub adapt_only_pushing: Option<bool>,
    /// One friction magnitude for both axes; see `PlannerConfig::isotropic_friction`.
    pub isotropic_friction: Option<bool>,
    /// Robot footprint spacing; see `PlannerConfig::robot_spacing`.
    pub robot_spacing: Option<bool>,
    /// Its margin; see `PlannerConfig::robot_spacing_margin_m`.
    pub robot_spacing_margin_m: Option<f64>,
    /// Adaptation corrected for the measured pushes; see `PlannerConfig::adapt_on_measured_push`.
    pub adapt_on_measured_push: Option<bool>,
    /// Contact coordinates from the robots; see `PlannerConfig::contact_from_robots`.
    pub contact_from_robots: Option<bool>,
    /// Its gate; see `PlannerConfig::contact_from_robots_gap_m`.
    pub contact_from_robots_gap_m: Option<f64>,
    /// Full steps in the real-time iterations; see `PlannerConfig::rti_full_step`.
    pub rti_full_step: Option<bool>,
    /// Terminal clearance barriers; see `PlannerConfig::terminal_clearance`.
    pub terminal_clearance: Option<bool>,
    /// Routed reference; see `PlannerConfig::route_reference`.
    pub route_reference: Option<bool>,
    /// Clearance of the routed waypoint; see `PlannerConfig::route_clearance_m`.
    pub route_clearance_m: Option<f64>,
    /// CLF weight at a barrier; see `PlannerConfig::clf_yield`.
    pub clf_yield: Option<f64>,
    /// Where the CLF starts to yield; see `PlannerConfig::clf_yield_distance_m`.
    pub clf_yield_distance_m: Option<f64>,
}

impl PlannerSection {
    /// Fill every key the file left out from the preset (`preset`, default [`Preset::Default`]).
    /// Does not validate; [`crate::scenario::load_scenario`] does.
    pub fn resolve(&self) -> PlannerConfig {
        let mut s = PlannerConfig::from_preset(self.preset.unwrap_or_default());
        macro_rules! take {
            ($($f:ident),*) => {
                $( if let Some(v) = self.$f { s.$f = v; } )*
            };
        }
        if self.r_force.is_some() {
            s.r_force = self.r_force;
        }
        take!(
            nominal_mass_kg,
            nominal_inertia_kgm2,
            nominal_com_offset_m,
            adaptive,
            clf,
            object_cbf,
            robot_cbf,
            adapt_friction,
            adapt_inertial,
            safety_margin_m,
            horizon_s,
            dt_s,
            rate_hz,
            sqp_iterations_per_tick,
            v_avg,
            omega_avg,
            gamma_i,
            gamma_f,
            sigma,
            lambda,
            q,
            qf,
            qd,
            r,
            f_max_n,
            v_max,
            cbf_alpha,
            cbf_beta,
            cbf_rho,
            cbf_eps,
            clf_rho,
            clf_eps,
            bound_rho,
            bound_eps,
            k_d,
            cbf_tightening_m,
            approach_speed,
            approach_deceleration,
            leak_only_moving,
            friction_rest_damping,
            friction_on_motion,
            friction_damping_scale,
            goal_hold_fraction,
            goal_hold_clf_weight,
            robot_cbf_saturation,
            robot_cbf_saturation_radius_m,
            contact_lag_s,
            adapt_only_pushing,
            isotropic_friction,
            robot_spacing,
            robot_spacing_margin_m,
            adapt_on_measured_push,
            contact_from_robots,
            contact_from_robots_gap_m,
            rti_full_step,
            terminal_clearance,
            clf_yield,
            clf_yield_distance_m,
            route_reference,
            route_clearance_m
        );
        if let Some(h) = &self.hard {
            s.hard = h.clone();
        }
        s
    }
}
