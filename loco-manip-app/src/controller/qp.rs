//! The loco-manipulation MPC's quadratic program (SPEC 4, the paper's eq. 17), and its condensed
//! form.
//!
//! ```text
//! min  J = sum_{k=1}^{K} |x_k - x_ref,k|^2_Q + alpha sum_{k=0}^{K-1} |f_k - f_ref,k|^2
//! s.t. x_{k+1} = Ad x_k + Bd f_k,  x_0 measured,
//!      |f_x|, |f_y| <= mu f_z,  0 <= f_z <= f_max   for a foot in stance at step k,
//!      f = 0                                         for a foot in swing (not a variable).
//! ```
//!
//! `f_ref` is zero in the published controller (and in Q1); the robots' controllers regularise
//! about the static support share instead (weight and push split over the stance feet), which
//! removes the standing-height bias that `alpha |f|^2` causes at the end of a short horizon
//! (docs/controller.md).
//!
//! Only stance forces are decision variables, so the QP's size follows the gait (a trot: six
//! forces a step). [`CondensedQp`] eliminates the states: with `U` the stacked stance forces,
//! `J = 1/2 U'HU + g'U + c`, `H = 2 (Bqp' L Bqp + alpha I)`, `g = 2 Bqp' L (Aqp x_0 - X_ref)`.
//! Its blocks are sums `W(delta, T) = sum_{t<=T} M_{t+delta}' L M_t` of the impulse responses
//! `M_t = Ad^t Bd`, built once a solve, without allocation.

use nalgebra::{DMatrix, DVector, SMatrix};

use super::srb::{InputMatrix, SrbModel, State, StateMatrix, FEET, NU, NX};

/// Rows of the friction pyramid and force bounds per stance foot.
pub const ROWS_PER_FOOT: usize = 6;

/// Settings of one robot's MPC (SPEC 4 defaults come from [`super::robot::ControllerSettings::for_robot`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LocoMpcSettings {
    /// Steps in the horizon `K`.
    pub horizon: usize,
    /// Step length (s).
    pub dt_s: f64,
    /// Tracking weights on `[rpy, p, omega, v]` (the gravity and push states carry none).
    pub weights: [f64; 12],
    /// Force regularisation `alpha`.
    pub alpha: f64,
    /// The controller's friction coefficient for the pyramid.
    pub mu: f64,
    /// Largest normal force of a stance foot (N).
    pub f_max_n: f64,
}

impl LocoMpcSettings {
    /// The published Aliengo controller's weights (BENCHMARKS Q1), SPEC 4's defaults otherwise.
    pub fn published_weights() -> [f64; 12] {
        [8.0, 5.0, 10.0, 1.5, 1.5, 15.0, 0.0, 0.0, 0.3, 0.4, 0.4, 0.4]
    }

    /// Tracking weights as a diagonal of the 15 states.
    pub fn state_weights(&self) -> [f64; NX] {
        let mut w = [0.0; NX];
        w[..12].copy_from_slice(&self.weights);
        w
    }

    /// Checks the settings; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.horizon == 0 || self.horizon > 100 {
            return Err(format!("horizon: {} is not in 1..=100", self.horizon));
        }
        let positive = [
            ("dt_s", self.dt_s),
            ("mu", self.mu),
            ("f_max_n", self.f_max_n),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{key}: must be finite and positive, got {v}"));
            }
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(format!(
                "alpha: must be finite and positive, got {}",
                self.alpha
            ));
        }
        if self.weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err("weights: must be finite and non-negative".into());
        }
        Ok(())
    }
}

/// One solve's data: the measured state, the reference, the contact table and the linearisation.
#[derive(Debug, Clone, PartialEq)]
pub struct LocoMpcProblem {
    /// The trunk model.
    pub model: SrbModel,
    /// Measured state `x_0` (with `-g` and the push states filled in).
    pub x0: State,
    /// Reference for `x_1..x_K`.
    pub x_ref: Vec<State>,
    /// Which feet (FR, FL, RR, RL) are in stance at steps `0..K-1`.
    pub contact: Vec<[bool; FEET]>,
    /// Yaw the dynamics are linearised at.
    pub yaw: f64,
    /// Feet relative to the centre of mass (world frame), used for the whole horizon.
    pub feet: [[f64; 3]; FEET],
    /// Force regularisation targets `f_ref,k` (swing entries unused); zero in Q1.
    pub force_ref: Vec<[[f64; 3]; FEET]>,
}

impl LocoMpcProblem {
    /// A problem of `horizon` steps with everything zero and all feet in stance.
    pub fn new(model: SrbModel, horizon: usize) -> Self {
        Self {
            model,
            x0: State::zeros(),
            x_ref: vec![State::zeros(); horizon],
            contact: vec![[true; FEET]; horizon],
            yaw: 0.0,
            feet: [[0.0; 3]; FEET],
            force_ref: vec![[[0.0; 3]; FEET]; horizon],
        }
    }

    /// Number of stance-force variables.
    pub fn variables(&self) -> usize {
        self.contact
            .iter()
            .map(|c| 3 * c.iter().filter(|s| **s).count())
            .sum()
    }

    /// `J` of a force sequence (`forces[k][foot]`, swing forces ignored) by simulating the
    /// discrete model: an independent check of the solvers' objectives.
    pub fn objective(&self, settings: &LocoMpcSettings, forces: &[[[f64; 3]; FEET]]) -> f64 {
        let (ad, bd) = self.model.discrete(self.yaw, &self.feet, settings.dt_s);
        let w = settings.state_weights();
        let mut x = self.x0;
        let mut j = 0.0;
        for k in 0..self.contact.len() {
            let mut u = SMatrix::<f64, NU, 1>::zeros();
            for f in 0..FEET {
                if self.contact[k][f] {
                    for a in 0..3 {
                        u[3 * f + a] = forces[k][f][a];
                        let e = forces[k][f][a] - self.force_ref[k][f][a];
                        j += settings.alpha * e * e;
                    }
                }
            }
            x = ad * x + bd * u;
            for i in 0..NX {
                let e = x[i] - self.x_ref[k][i];
                j += w[i] * e * e;
            }
        }
        j
    }

    /// Largest violation of the friction pyramid and force bounds by `forces` (0 if feasible).
    pub fn constraint_violation(
        &self,
        settings: &LocoMpcSettings,
        forces: &[[[f64; 3]; FEET]],
    ) -> f64 {
        let mut worst: f64 = 0.0;
        for (k, c) in self.contact.iter().enumerate() {
            for f in 0..FEET {
                let [fx, fy, fz] = forces[k][f];
                if c[f] {
                    let mu = settings.mu;
                    for v in [
                        fx.abs() - mu * fz,
                        fy.abs() - mu * fz,
                        -fz,
                        fz - settings.f_max_n,
                    ] {
                        worst = worst.max(v);
                    }
                } else {
                    worst = worst.max(fx.abs()).max(fy.abs()).max(fz.abs());
                }
            }
        }
        worst
    }
}

/// The per-foot constraint rows `G f <= h` of a stance foot: the pyramid and the `f_z` bounds.
pub fn foot_rows(mu: f64, f_max: f64) -> ([[f64; 3]; ROWS_PER_FOOT], [f64; ROWS_PER_FOOT]) {
    (
        [
            [1.0, 0.0, -mu],
            [-1.0, 0.0, -mu],
            [0.0, 1.0, -mu],
            [0.0, -1.0, -mu],
            [0.0, 0.0, -1.0],
            [0.0, 0.0, 1.0],
        ],
        [0.0, 0.0, 0.0, 0.0, 0.0, f_max],
    )
}

/// The condensed QP `min 1/2 U'HU + g'U + c` over the stance forces, `G U <= h` row blocks per
/// stance foot ([`foot_rows`]), with buffers sized for every foot in stance at every step.
#[derive(Debug, Clone)]
pub struct CondensedQp {
    horizon: usize,
    /// Number of variables of the last build.
    pub nv: usize,
    /// Hessian (the leading `nv x nv` block is valid).
    pub h: DMatrix<f64>,
    /// Gradient (the first `nv` entries are valid).
    pub g: DVector<f64>,
    /// Constant `sum |Aqp x_0 - x_ref|^2_Q`, so `J = 1/2 U'HU + g'U + c`.
    pub c: f64,
    /// `(step, foot)` of each variable triple.
    pub slots: Vec<(usize, usize)>,
    powers: Vec<StateMatrix>,
    impulse: Vec<InputMatrix>,
    weighted: Vec<InputMatrix>,
    w_blocks: Vec<SMatrix<f64, NU, NU>>,
    free: Vec<State>,
    offsets: Vec<usize>,
}

impl CondensedQp {
    /// Buffers for a horizon of `horizon` steps.
    pub fn new(horizon: usize) -> Self {
        let nmax = 3 * FEET * horizon;
        Self {
            horizon,
            nv: 0,
            h: DMatrix::zeros(nmax, nmax),
            g: DVector::zeros(nmax),
            c: 0.0,
            slots: Vec::with_capacity(FEET * horizon),
            powers: vec![StateMatrix::zeros(); horizon + 1],
            impulse: vec![InputMatrix::zeros(); horizon],
            weighted: vec![InputMatrix::zeros(); horizon],
            w_blocks: vec![SMatrix::zeros(); horizon * horizon],
            free: vec![State::zeros(); horizon],
            offsets: vec![0; horizon + 1],
        }
    }

    /// `W(delta, T)` storage index.
    fn w_index(&self, delta: usize, t: usize) -> usize {
        delta * self.horizon + t
    }

    /// Builds `H`, `g`, `c` for `problem` (whose horizon must equal this builder's).
    ///
    /// # Panics
    /// If the problem's horizon differs from the builder's (a programming error).
    pub fn build(&mut self, settings: &LocoMpcSettings, problem: &LocoMpcProblem) {
        let kh = self.horizon;
        assert_eq!(problem.contact.len(), kh, "contact table length");
        assert_eq!(problem.x_ref.len(), kh, "reference length");
        let (ad, bd) = problem
            .model
            .discrete(problem.yaw, &problem.feet, settings.dt_s);
        let w = settings.state_weights();

        // Powers, impulse responses M_t = Ad^t Bd and L M_t.
        self.powers[0] = StateMatrix::identity();
        for t in 1..=kh {
            self.powers[t] = ad * self.powers[t - 1];
        }
        for t in 0..kh {
            self.impulse[t] = self.powers[t] * bd;
            let mut lm = self.impulse[t];
            for i in 0..NX {
                lm.row_mut(i).scale_mut(w[i]);
            }
            self.weighted[t] = lm;
        }
        // W(delta, T) = W(delta, T-1) + M_{T+delta}' L M_T for delta + T <= K-1.
        for delta in 0..kh {
            let mut acc = SMatrix::<f64, NU, NU>::zeros();
            for t in 0..kh - delta {
                acc += self.impulse[t + delta].transpose() * self.weighted[t];
                let idx = self.w_index(delta, t);
                self.w_blocks[idx] = acc;
            }
        }
        // Free response residuals e_i = Ad^i x_0 - x_ref,i (i = 1..K) and the constant.
        self.c = 0.0;
        for i in 0..kh {
            self.free[i] = self.powers[i + 1] * problem.x0 - problem.x_ref[i];
            for s in 0..NX {
                self.c += w[s] * self.free[i][s] * self.free[i][s];
            }
        }
        // Variable layout.
        self.slots.clear();
        for k in 0..kh {
            self.offsets[k] = 3 * self.slots.len();
            for f in 0..FEET {
                if problem.contact[k][f] {
                    self.slots.push((k, f));
                }
            }
        }
        self.offsets[kh] = 3 * self.slots.len();
        self.nv = 3 * self.slots.len();

        // H blocks: for slots a (step j, foot fa) and b (step l, foot fb) with j <= l,
        // H = 2 W(l - j, K-1-l)[fa, fb] (+ 2 alpha I on the diagonal).
        for a in 0..self.slots.len() {
            let (j, fa) = self.slots[a];
            for b in a..self.slots.len() {
                let (l, fb) = self.slots[b];
                let wb = &self.w_blocks[self.w_index(l - j, kh - 1 - l)];
                for r in 0..3 {
                    for c in 0..3 {
                        let v = 2.0 * wb[(3 * fa + r, 3 * fb + c)];
                        self.h[(3 * a + r, 3 * b + c)] = v;
                        self.h[(3 * b + c, 3 * a + r)] = v;
                    }
                }
            }
            for r in 0..3 {
                self.h[(3 * a + r, 3 * a + r)] += 2.0 * settings.alpha;
            }
        }
        // g_j = 2 S_j' sum_{t=0}^{K-1-j} M_t' L e_{t+j+1}.
        for a in 0..self.slots.len() {
            let (j, fa) = self.slots[a];
            for r in 0..3 {
                let col = 3 * fa + r;
                let mut acc = 0.0;
                for t in 0..kh - j {
                    let lm = &self.weighted[t];
                    let e = &self.free[t + j];
                    for s in 0..NX {
                        acc += lm[(s, col)] * e[s];
                    }
                }
                let f_ref = problem.force_ref[j][fa][r];
                self.g[3 * a + r] = 2.0 * acc - 2.0 * settings.alpha * f_ref;
                self.c += settings.alpha * f_ref * f_ref;
            }
        }
    }

    /// Offsets of each step's first variable (length `K + 1`).
    pub fn step_offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// Writes the variables `u` (length `nv`) into `forces[k][foot]` (swing feet zero).
    pub fn unpack(&self, u: &[f64], forces: &mut [[[f64; 3]; FEET]]) {
        for step in forces.iter_mut() {
            *step = [[0.0; 3]; FEET];
        }
        for (a, &(k, f)) in self.slots.iter().enumerate() {
            forces[k][f] = [u[3 * a], u[3 * a + 1], u[3 * a + 2]];
        }
    }
}
