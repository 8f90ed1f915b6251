//! The planner's settings with the defaults of SPEC 3.9 and the paper's Table 1 preset.

/// Every number the planner uses. [`PlannerConfig::default`] is SPEC 3.9;
/// [`PlannerConfig::paper`] is the paper's Table 1 exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Horizon length (s).
    pub horizon_s: f64,
    /// Shooting interval (s).
    pub dt_s: f64,
    /// Planner rate (Hz); also the adaptive law's step `1 / rate`.
    pub rate_hz: f64,
    /// SQP iterations per tick (1 = real-time iteration).
    pub sqp_iterations_per_tick: usize,
    /// Average translational speed of the reference (m/s).
    pub v_avg: f64,
    /// Average yaw rate of the reference (rad/s).
    pub omega_avg: f64,
    /// Adaptation gains on `Psi_I = [m, I_p, m r_Gx, m r_Gy]` (used when `adapt_inertial`).
    pub gamma_i: [f64; 4],
    /// Adaptation gains on `Psi_f = [F_x, F_y, M_z]` (used when `adapt_friction`).
    pub gamma_f: [f64; 3],
    /// Leakage of the adaptive law (1/s).
    pub sigma: f64,
    /// Tracking gain `lambda` of `s = qdot_e + lambda q_e`.
    pub lambda: f64,
    /// Stage weights on `[x, y, theta, vx, vy, omega]`.
    pub q: [f64; 6],
    /// Terminal weights on `[x, y, theta, vx, vy, omega]`.
    pub qf: [f64; 6],
    /// Weight on `d - d_prev*`.
    pub qd: f64,
    /// Weight on every input.
    pub r: f64,
    /// Largest pushing force (N), before each robot's grip limit.
    pub f_max_n: f64,
    /// Largest contact-point speed along the face (m/s).
    pub v_max: f64,
    /// CBF `alpha`.
    pub cbf_alpha: f64,
    /// Object CBF `beta`.
    pub cbf_beta: f64,
    /// CBF relaxed-barrier scale.
    pub cbf_rho: f64,
    /// CBF relaxed-barrier threshold (0.05 by default; Table 1's 0.5 in the paper preset).
    pub cbf_eps: f64,
    /// CLF relaxed-barrier scale.
    pub clf_rho: f64,
    /// CLF relaxed-barrier threshold.
    pub clf_eps: f64,
    /// Bound relaxed-barrier scale.
    pub bound_rho: f64,
    /// Bound relaxed-barrier threshold.
    pub bound_eps: f64,
    /// CLF decay `K_D` (times identity).
    pub k_d: f64,
    /// Adaptation on at all (false keeps `Psi_hat = 0`).
    pub adaptive: bool,
    /// Friction adaptation.
    pub adapt_friction: bool,
    /// Inertial adaptation.
    pub adapt_inertial: bool,
    /// CLF penalty on.
    pub clf: bool,
    /// Object CBFs on.
    pub object_cbf: bool,
    /// Robot CBFs on.
    pub robot_cbf: bool,
    /// Margin added to every barrier radius (m).
    pub safety_margin_m: f64,
    /// Nominal mass (kg).
    pub nominal_mass_kg: f64,
    /// Nominal yaw inertia about `p` (kg m^2).
    pub nominal_inertia_kgm2: f64,
    /// Nominal COM offset in the body frame (m).
    pub nominal_com_offset_m: [f64; 2],
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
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
            adaptive: true,
            adapt_friction: true,
            adapt_inertial: false,
            clf: true,
            object_cbf: true,
            robot_cbf: true,
            safety_margin_m: 0.1,
            nominal_mass_kg: 6.0,
            nominal_inertia_kgm2: 1.0,
            nominal_com_offset_m: [0.0, 0.0],
        }
    }
}

impl PlannerConfig {
    /// The paper's Table 1 literally: CBF `eps = 0.5`, inertial adaptation with Table 1's
    /// `Gamma`, no friction adaptation (the paper adapts the inertial parameters only), no
    /// leakage.
    pub fn paper() -> Self {
        Self {
            cbf_eps: 0.5,
            adapt_inertial: true,
            adapt_friction: false,
            sigma: 0.0,
            ..Self::default()
        }
    }

    /// Number of shooting intervals, `horizon / dt` rounded.
    pub fn horizon_nodes(&self) -> usize {
        (self.horizon_s / self.dt_s).round() as usize
    }
}
