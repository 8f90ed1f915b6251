//! Distributed Coulomb friction between the object's footprint and the ground (SPEC 5).
//!
//! The footprint is split into a grid of cells (or four corner points); each carries a normal
//! force `N_c` and, sliding at the point velocity `v_c`, the friction force
//! `-mu N_c v_c / |v_c|`. The sum of these forces and of their moments about `p` is the
//! limit-surface friction wrench. The frictional dissipation `D(v) = sum_c mu N_c |v_c|` is
//! convex and positively homogeneous in the body twist, which makes the implicit
//! (stick-slip-exact) velocity update of [`FrictionPatch::implicit_velocity`] a small convex
//! problem.
//!
//! Every vector here is in the body frame: a twist is `[u_x, u_y, omega]`, the velocity of `p`
//! in body axes and the yaw rate; a wrench is `[F_x, F_y, M_p]`, force in body axes and moment
//! about `p`; points are measured from `p`.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::SimError;

/// Standard gravity (m/s^2).
pub const GRAVITY_MPS2: f64 = 9.81;

/// Default friction grid: 20 x 20 cells over the footprint, whatever its aspect ratio.
///
/// Measured (midpoint rule): the friction moment of a uniformly loaded square spinning about its
/// centre is 0.094 % below the analytic `mu m g * 0.38260 a`; spinning about any other point
/// inside or near the footprint the error stays within 0.10 % (10 x 10 cells: 0.37 %).
pub const DEFAULT_GRID_CELLS: [usize; 2] = [20, 20];

/// How the object's weight is spread over its footprint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PressureModel {
    /// Linear over the footprint with total `m g`, its centre under the COM shifted by
    /// `-h F_f / (m g)` (the pitch/roll moment of the friction force `F_f` at the COM height
    /// `h`), clipped at zero and renormalised to `m g`.
    #[default]
    Balanced,
    /// Constant `m g / area`.
    Uniform,
    /// `m g / 4` at each of the four corners.
    Corners,
}

/// Settings of the implicit friction solve (damped Newton on the smoothed dissipation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionSolverSettings {
    /// Smoothing speed `eps` of `sqrt(|v_c|^2 + eps^2)` (m/s); default 1e-6.
    pub smoothing_mps: f64,
    /// Newton iterations at most per step; default 60.
    pub max_iterations: usize,
    /// Newton stops when a step changes no point's velocity by more than this (m/s); default
    /// 1e-9.
    pub tolerance_mps: f64,
}

impl Default for FrictionSolverSettings {
    fn default() -> Self {
        FrictionSolverSettings {
            smoothing_mps: 1e-6,
            max_iterations: 60,
            tolerance_mps: 1e-9,
        }
    }
}

/// Result of one implicit velocity update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImplicitOutcome {
    /// The new body twist `v+`.
    pub velocity: [f64; 3],
    /// `v+ = 0` exactly: friction holds the object (stick).
    pub stuck: bool,
    /// Newton iterations spent (0 when a shortcut decided).
    pub iterations: usize,
    /// Newton met its tolerance (or was not needed).
    pub converged: bool,
    /// The smoothed problem's minimiser (or the point that certified the stick): the best
    /// `warm` start for the next step while the object sticks.
    pub smoothed: [f64; 3],
}

/// Points per chunk of [`FrictionPatch::eval`]'s inner loop.
const CHUNK: usize = 16;

/// Partial sums of the pressure distribution's sums over the points (point `c` into sum
/// `c % LANES`): eight independent chains of additions instead of one.
const LANES: usize = 8;

/// The partial sums `s` added in a fixed order (pairwise).
#[inline(always)]
fn lane_sum(s: &[f64; LANES]) -> f64 {
    ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]))
}

/// The footprint's friction points with their normal forces.
#[derive(Debug, Clone)]
pub struct FrictionPatch {
    pressure: PressureModel,
    mu: f64,
    load_n: f64,
    size: [f64; 2],
    points: Vec<[f64; 2]>,
    area_fraction: Vec<f64>,
    normal: Vec<f64>,
    /// The points' coordinates and friction weights `mu N_c`, one array each (the inner loop
    /// of the implicit step reads them in order); refreshed with the normal forces.
    xs: Vec<f64>,
    ys: Vec<f64>,
    weights: Vec<f64>,
    max_radius: f64,
    /// Largest `|x_c|` and `|y_c|` of the points.
    span: [f64; 2],
    /// The last balanced pressure's `[t0, t1, t2]` (warm start of the clipped solve).
    pressure_theta: [f64; 3],
    /// Area-weighted second moments `sum a_c x_c^2`, `sum a_c y_c^2` of the points.
    second_moment: [f64; 2],
    /// The grid's rows and columns (the grid models), for the clipped-pressure solve's sums.
    lattice: Option<Lattice>,
    /// `K = sum_c mu N_c J_c^T J_c` and its inverse (if `K` is positive definite).
    k: Matrix3<f64>,
    k_inv: Option<Matrix3<f64>>,
}

/// Smoothed objective with gradient and Hessian at one twist.
struct Eval {
    f: f64,
    grad: Vector3<f64>,
    hess: Matrix3<f64>,
    /// `sum_c mu N_c J_c^T u_c`, the smoothed friction resistance.
    resistance: Vector3<f64>,
}

impl FrictionPatch {
    /// Friction points for a footprint of `size = [length, width]` centred on `p`, total normal
    /// load `load_n` (N), friction coefficient `mu`, `grid = [cells along x, cells along y]`
    /// (ignored by [`PressureModel::Corners`]). Starts with uniform pressure for the grid
    /// models (a balanced patch is set by [`FrictionPatch::set_pressure_centre`]).
    ///
    /// # Errors
    /// [`SimError::Invalid`] for a non-positive size or grid, negative or non-finite `mu` or
    /// load.
    pub fn new(
        size: [f64; 2],
        grid: [usize; 2],
        pressure: PressureModel,
        mu: f64,
        load_n: f64,
    ) -> Result<FrictionPatch, SimError> {
        if !size.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(invalid(
                "size_m",
                "length and width must be finite and positive",
            ));
        }
        if !(mu.is_finite() && mu >= 0.0) {
            return Err(invalid(
                "ground_friction",
                "must be finite and non-negative",
            ));
        }
        if !(load_n.is_finite() && load_n >= 0.0) {
            return Err(invalid(
                "mass_kg",
                "normal load must be finite and non-negative",
            ));
        }
        let mut lattice = None;
        let (points, area_fraction) = match pressure {
            PressureModel::Corners => {
                let (hx, hy) = (0.5 * size[0], 0.5 * size[1]);
                (
                    vec![[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]],
                    vec![0.25; 4],
                )
            }
            PressureModel::Uniform | PressureModel::Balanced => {
                if grid[0] == 0 || grid[1] == 0 || grid[0].saturating_mul(grid[1]) > 1 << 20 {
                    return Err(invalid(
                        "grid_cells",
                        "need at least one and at most 2^20 cells",
                    ));
                }
                let n = grid[0] * grid[1];
                let mut pts = Vec::with_capacity(n);
                for i in 0..grid[0] {
                    for j in 0..grid[1] {
                        pts.push([
                            size[0] * ((i as f64 + 0.5) / grid[0] as f64 - 0.5),
                            size[1] * ((j as f64 + 0.5) / grid[1] as f64 - 0.5),
                        ]);
                    }
                }
                lattice = Some(Lattice::new(&pts, grid, 1.0 / n as f64));
                (pts, vec![1.0 / n as f64; n])
            }
        };
        let normal: Vec<f64> = area_fraction.iter().map(|a| a * load_n).collect();
        let max_radius = points.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
        let mut second_moment = [0.0; 2];
        for (p, a) in points.iter().zip(&area_fraction) {
            second_moment[0] += a * p[0] * p[0];
            second_moment[1] += a * p[1] * p[1];
        }
        let span = [
            points.iter().map(|p| p[0].abs()).fold(0.0, f64::max),
            points.iter().map(|p| p[1].abs()).fold(0.0, f64::max),
        ];
        let xs = points.iter().map(|p| p[0]).collect();
        let ys = points.iter().map(|p| p[1]).collect();
        let mut patch = FrictionPatch {
            pressure,
            mu,
            load_n,
            size,
            points,
            area_fraction,
            xs,
            ys,
            weights: normal.iter().map(|n| mu * n).collect(),
            normal,
            max_radius,
            second_moment,
            span,
            pressure_theta: [1.0, 0.0, 0.0],
            lattice,
            k: Matrix3::zeros(),
            k_inv: None,
        };
        patch.scale_normal_and_update_stiffness(1.0);
        Ok(patch)
    }

    /// The pressure model.
    pub fn pressure(&self) -> PressureModel {
        self.pressure
    }

    /// Friction coefficient `mu`.
    pub fn friction(&self) -> f64 {
        self.mu
    }

    /// Total normal load (N).
    pub fn load(&self) -> f64 {
        self.load_n
    }

    /// Footprint length and width (m).
    pub fn size(&self) -> [f64; 2] {
        self.size
    }

    /// Friction points (body frame, from `p`): cell centres or the four corners.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// Normal force on each point (N), in the order of [`FrictionPatch::points`].
    pub fn normal_forces(&self) -> &[f64] {
        &self.normal
    }

    /// The actual centre of pressure (body frame, from `p`).
    pub fn centre_of_pressure(&self) -> [f64; 2] {
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for (p, n) in self.points.iter().zip(&self.normal) {
            sx += n * p[0];
            sy += n * p[1];
            s += n;
        }
        if s > 0.0 {
            [sx / s, sy / s]
        } else {
            [0.0, 0.0]
        }
    }

    /// For [`PressureModel::Balanced`]: the pressure `max(0, t0 + t1 x + t2 y)` over the
    /// footprint with total load [`FrictionPatch::load`] and centre exactly `cop` (body frame).
    /// While `cop` lies in the middle region where the linear pressure stays non-negative this
    /// is the plain linear distribution; beyond it the pressure is clipped at zero and the
    /// linear part re-solved (a small convex problem, warm-started) so that the centre, and
    /// with it the moment balance, stays exact: a renormalised clip would move the centre and
    /// make a sliding box turn by itself. A `cop` outside the grid's points is first pulled
    /// back inside (the real box would tip there; this planar model cannot). Other pressure
    /// models are left unchanged. Does not allocate.
    pub fn set_pressure_centre(&mut self, cop: [f64; 2]) {
        if self.pressure != PressureModel::Balanced {
            return;
        }
        let mut cop = [
            cop[0].clamp(-0.999 * self.span[0], 0.999 * self.span[0]),
            cop[1].clamp(-0.999 * self.span[1], 0.999 * self.span[1]),
        ];
        for k in 0..2 {
            if self.second_moment[k] <= 0.0 || !cop[k].is_finite() {
                cop[k] = 0.0; // one cell across: the centre cannot move that way
            }
        }
        // p(r) = 1 + a x + b y has its centre at (a Sxx, b Syy), Sxx and Syy the area-weighted
        // second moments (of the grid itself, so the discrete centre is exact; l^2 / 12 and
        // w^2 / 12 in the continuum).
        let mut theta = [
            1.0,
            cop[0] / self.second_moment[0].max(f64::MIN_POSITIVE),
            cop[1] / self.second_moment[1].max(f64::MIN_POSITIVE),
        ];
        let clipped = match &self.lattice {
            Some(l) => l.clipped(&theta),
            None => self
                .points
                .iter()
                .any(|p| theta[0] + theta[1] * p[0] + theta[2] * p[1] < 0.0),
        };
        if clipped {
            theta = self.clipped_linear_pressure(cop, theta);
        }
        self.pressure_theta = theta;
        // The normal forces before scaling, and their total in `LANES` partial sums.
        let mut total = [0.0; LANES];
        let t = theta;
        let point_force = |af: f64, x: f64, y: f64| af * (t[0] + t[1] * x + t[2] * y).max(0.0);
        let mut points = self
            .normal
            .chunks_exact_mut(LANES)
            .zip(self.area_fraction.chunks_exact(LANES))
            .zip(self.xs.chunks_exact(LANES).zip(self.ys.chunks_exact(LANES)));
        for ((normal, af), (xs, ys)) in &mut points {
            for l in 0..LANES {
                normal[l] = point_force(af[l], xs[l], ys[l]);
                total[l] += normal[l];
            }
        }
        let tail = self.normal.len() / LANES * LANES;
        for i in tail..self.normal.len() {
            self.normal[i] = point_force(self.area_fraction[i], self.xs[i], self.ys[i]);
            total[i - tail] += self.normal[i];
        }
        let total = lane_sum(&total);
        let scale = if total > 0.0 {
            self.load_n / total
        } else {
            0.0
        };
        self.scale_normal_and_update_stiffness(scale);
    }

    /// Solves `sum_c a_c max(0, theta . phi_c) phi_c = [1, cop_x, cop_y]`, `phi_c = [1, x_c,
    /// y_c]`: the gradient equation of the convex `1/2 sum_c a_c max(0, theta . phi_c)^2 -
    /// theta . b`, by Newton with backtracking from the better of the previous solution and
    /// `unclipped`.
    fn clipped_linear_pressure(&self, cop: [f64; 2], unclipped: [f64; 3]) -> [f64; 3] {
        let b = Vector3::new(1.0, cop[0], cop[1]);
        let eval = |t: &Vector3<f64>, with_hessian: bool| {
            if let Some(l) = &self.lattice {
                let (phi, g, h) = l.clipped_sums(t);
                return (phi - t.dot(&b), g - b, sym3(h));
            }
            let mut phi = 0.0;
            let mut g = Vector3::zeros();
            let mut h = [0.0; 6];
            for (p, a) in self.points.iter().zip(&self.area_fraction) {
                let z = t[0] + t[1] * p[0] + t[2] * p[1];
                if z > 0.0 {
                    phi += 0.5 * a * z * z;
                    g += Vector3::new(1.0, p[0], p[1]) * (a * z);
                    if with_hessian {
                        h[0] += a;
                        h[1] += a * p[0];
                        h[2] += a * p[1];
                        h[3] += a * p[0] * p[0];
                        h[4] += a * p[0] * p[1];
                        h[5] += a * p[1] * p[1];
                    }
                }
            }
            (phi - t.dot(&b), g - b, sym3(h))
        };
        let mut t = Vector3::from(unclipped);
        let mut ev = eval(&t, true);
        let prev = Vector3::from(self.pressure_theta);
        let ep = eval(&prev, true);
        if ep.0 < ev.0 {
            t = prev;
            ev = ep;
        }
        for _ in 0..50 {
            if ev.1.norm() < 1e-13 {
                break;
            }
            let Some(chol) = (ev.2 + Matrix3::identity() * 1e-14).cholesky() else {
                break;
            };
            let d = -chol.solve(&ev.1);
            let slope = ev.1.dot(&d);
            let mut alpha = 1.0;
            let mut moved = false;
            while alpha > 1e-12 {
                let tt = t + d * alpha;
                let et = eval(&tt, true);
                if et.0 <= ev.0 + 1e-4 * alpha * slope {
                    t = tt;
                    ev = et;
                    moved = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !moved {
                break;
            }
        }
        [t[0], t[1], t[2]]
    }

    /// Multiplies the normal forces by `scale`, then sets the friction weights `mu N_c` and
    /// `K = sum_c mu N_c J_c^T J_c` with its inverse. `K`'s sums run in `LANES` partial sums
    /// (added in a fixed order at the end: the same numbers on every machine), so each chain of
    /// additions over the grid is `LANES` times shorter than one accumulator's.
    fn scale_normal_and_update_stiffness(&mut self, scale: f64) {
        // Lanes of sum w, sum w y, sum w x and sum w (x^2 + y^2).
        let (mut sw, mut swy, mut swx, mut swr) =
            ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
        let mu = self.mu;
        let n = self.normal.len();
        let tail = n / LANES * LANES;
        let mut points = self
            .normal
            .chunks_exact_mut(LANES)
            .zip(self.weights.chunks_exact_mut(LANES))
            .zip(self.xs.chunks_exact(LANES).zip(self.ys.chunks_exact(LANES)));
        for ((normal, weights), (xs, ys)) in &mut points {
            let normal: &mut [f64; LANES] = normal.try_into().unwrap();
            let weights: &mut [f64; LANES] = weights.try_into().unwrap();
            let xs: &[f64; LANES] = xs.try_into().unwrap();
            let ys: &[f64; LANES] = ys.try_into().unwrap();
            for l in 0..LANES {
                normal[l] *= scale;
                weights[l] = mu * normal[l];
            }
            for l in 0..LANES {
                let w = weights[l];
                sw[l] += w;
                swy[l] += w * ys[l];
                swx[l] += w * xs[l];
                swr[l] += w * (xs[l] * xs[l] + ys[l] * ys[l]);
            }
        }
        for i in tail..n {
            let l = i - tail;
            self.normal[i] *= scale;
            let w = mu * self.normal[i];
            self.weights[i] = w;
            let (x, y) = (self.xs[i], self.ys[i]);
            sw[l] += w;
            swy[l] += w * y;
            swx[l] += w * x;
            swr[l] += w * (x * x + y * y);
        }
        let sums = [sw, swy, swx, swr];
        let [w, wy, wx, wr] = sums.map(|s| lane_sum(&s));
        self.k = sym3([w, 0.0, -wy, w, wx, wr]);
        self.k_inv = self.k.cholesky().map(|c| c.inverse());
    }

    /// The exact friction wrench (body frame, moment about `p`) for the body twist `twist`:
    /// `sum_c -mu N_c v_c / |v_c|` and its moment; points at rest contribute nothing.
    pub fn wrench(&self, twist: [f64; 3]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (p, n) in self.points.iter().zip(&self.normal) {
            let vx = twist[0] - twist[2] * p[1];
            let vy = twist[1] + twist[2] * p[0];
            let speed = vx.hypot(vy);
            if speed > 0.0 {
                let w = self.mu * n / speed;
                let (fx, fy) = (-w * vx, -w * vy);
                out[0] += fx;
                out[1] += fy;
                out[2] += p[0] * fy - p[1] * fx;
            }
        }
        out
    }

    /// The frictional dissipation `D(twist) = sum_c mu N_c |v_c|` (W).
    pub fn dissipation(&self, twist: [f64; 3]) -> f64 {
        let mut d = 0.0;
        for (p, n) in self.points.iter().zip(&self.normal) {
            let vx = twist[0] - twist[2] * p[1];
            let vy = twist[1] + twist[2] * p[0];
            d += self.mu * n * vx.hypot(vy);
        }
        d
    }

    /// Objective `1/2 |v - v*|_M^2 + D_eps(v)` with gradient and Hessian.
    ///
    /// Two paths: where the CPU has AVX2, the per-point terms four points to a register
    /// ([`smoothed_sums_avx2`], written with intrinsics: the scalar loop as the compiler
    /// vectorised it took 1.5 times the instructions), else the scalar loop. Both compute
    /// every term by the same operations and add them in one order, without fused
    /// multiply-adds, so they give the same bits (test `wide_evaluation_is_bitwise_the_scalar_one`).
    fn eval(&self, m: &Matrix3<f64>, nu_star: &Vector3<f64>, nu: &Vector3<f64>, eps: f64) -> Eval {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            /// # Safety
            /// The CPU supports AVX-512F (and so AVX2).
            #[target_feature(enable = "avx512f")]
            unsafe fn wider(
                patch: &FrictionPatch,
                m: &Matrix3<f64>,
                nu_star: &Vector3<f64>,
                nu: &Vector3<f64>,
                eps: f64,
            ) -> Eval {
                patch.eval_impl::<true, true>(m, nu_star, nu, eps)
            }
            // SAFETY: detection found AVX-512F.
            return unsafe { wider(self, m, nu_star, nu, eps) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            /// # Safety
            /// The CPU supports AVX2.
            #[target_feature(enable = "avx2")]
            unsafe fn wide(
                patch: &FrictionPatch,
                m: &Matrix3<f64>,
                nu_star: &Vector3<f64>,
                nu: &Vector3<f64>,
                eps: f64,
            ) -> Eval {
                patch.eval_impl::<true, false>(m, nu_star, nu, eps)
            }
            // SAFETY: detection found AVX2.
            return unsafe { wide(self, m, nu_star, nu, eps) };
        }
        self.eval_impl::<false, false>(m, nu_star, nu, eps)
    }

    /// `AVX`: the smoothed terms through [`smoothed_sums_avx2`] (call only where the CPU has
    /// AVX2); `AVX512` as well: the whole groups of eight points first through
    /// [`smoothed_sums_avx512`] (only where it has AVX-512F).
    #[inline(always)]
    fn eval_impl<const AVX: bool, const AVX512: bool>(
        &self,
        m: &Matrix3<f64>,
        nu_star: &Vector3<f64>,
        nu: &Vector3<f64>,
        eps: f64,
    ) -> Eval {
        let e = nu - nu_star;
        let me = m * e;
        let quad = 0.5 * e.dot(&me);
        let eps2 = eps * eps;
        let mut d = 0.0;
        let mut g = [0.0; 3];
        let mut h = [0.0; 6];
        if eps > 0.0 {
            // With smoothing every term is finite, zero-load points included, so the loop runs
            // without a branch. Each chunk's terms are computed first (independent per point,
            // so the compiler can pair them in vector registers) and then added into four
            // interleaved partial sums (point `c` into lane `c % 4`; chunks start at multiples
            // of four), combined as `(s0 + s1) + (s2 + s3)`: one order of additions in every
            // build, which the AVX2 build runs four lanes at a time.
            let n = self.xs.len();
            let mut acc = [[0.0; 4]; 10];
            let mut start = 0;
            #[cfg(target_arch = "x86_64")]
            if AVX512 {
                // SAFETY: `AVX512` is set only on the AVX-512F path of `eval`.
                start = unsafe {
                    smoothed_sums_avx512(&self.xs, &self.ys, &self.weights, nu, eps2, &mut acc)
                };
            }
            #[cfg(target_arch = "x86_64")]
            if AVX {
                // SAFETY: `AVX` is set only on the AVX2 and AVX-512F paths of `eval`. The points
                // from `start` (a multiple of four) go into the lanes they would have anyway.
                start += unsafe {
                    smoothed_sums_avx2(
                        &self.xs[start..],
                        &self.ys[start..],
                        &self.weights[start..],
                        nu,
                        eps2,
                        &mut acc,
                    )
                };
            }
            while start < n {
                let len = CHUNK.min(n - start);
                let mut t = [[0.0; CHUNK]; 10];
                let xs = &self.xs[start..start + len];
                let ys = &self.ys[start..start + len];
                let ws = &self.weights[start..start + len];
                for c in 0..len {
                    let (x, y, w) = (xs[c], ys[c], ws[c]);
                    let vx = nu[0] - nu[2] * y;
                    let vy = nu[1] + nu[2] * x;
                    let v2 = vx * vx + vy * vy;
                    let s = (v2 + eps2).sqrt();
                    let inv_s = 1.0 / s;
                    let (ux, uy) = (vx * inv_s, vy * inv_s);
                    // (w / s) J^T (I - u u^T) J with J = [[1, 0, -y], [0, 1, x]].
                    let k = w * inv_s;
                    let p11 = k * (1.0 - ux * ux);
                    let p12 = -k * ux * uy;
                    let p22 = k * (1.0 - uy * uy);
                    t[0][c] = w * s;
                    t[1][c] = w * ux;
                    t[2][c] = w * uy;
                    t[3][c] = w * (x * uy - y * ux);
                    t[4][c] = p11;
                    t[5][c] = p12;
                    t[6][c] = x * p12 - y * p11;
                    t[7][c] = p22;
                    t[8][c] = x * p22 - y * p12;
                    t[9][c] = y * y * p11 - 2.0 * x * y * p12 + x * x * p22;
                }
                if len == CHUNK {
                    for (a, tq) in acc.iter_mut().zip(&t) {
                        for group in tq.chunks_exact(4) {
                            for l in 0..4 {
                                a[l] += group[l];
                            }
                        }
                    }
                } else {
                    // The last, partial chunk: point `c` into lane `c % 4` as well.
                    for (a, tq) in acc.iter_mut().zip(&t) {
                        for (c, v) in tq[..len].iter().enumerate() {
                            a[c % 4] += v;
                        }
                    }
                }
                start += len;
            }
            let total = |a: &[f64; 4]| (a[0] + a[1]) + (a[2] + a[3]);
            d = total(&acc[0]);
            for q in 0..3 {
                g[q] = total(&acc[1 + q]);
            }
            for q in 0..6 {
                h[q] = total(&acc[4 + q]);
            }
        } else {
            for ((&x, &y), &w) in self.xs.iter().zip(&self.ys).zip(&self.weights) {
                if w == 0.0 {
                    continue;
                }
                let vx = nu[0] - nu[2] * y;
                let vy = nu[1] + nu[2] * x;
                let v2 = vx * vx + vy * vy;
                let s = v2.sqrt();
                d += w * s;
                let inv_s = 1.0 / s;
                let (ux, uy) = (vx * inv_s, vy * inv_s);
                g[0] += w * ux;
                g[1] += w * uy;
                g[2] += w * (x * uy - y * ux);
                let k = w * inv_s;
                let p11 = k * (1.0 - ux * ux);
                let p12 = -k * ux * uy;
                let p22 = k * (1.0 - uy * uy);
                h[0] += p11;
                h[1] += p12;
                h[2] += x * p12 - y * p11;
                h[3] += p22;
                h[4] += x * p22 - y * p12;
                h[5] += y * y * p11 - 2.0 * x * y * p12 + x * x * p22;
            }
        }
        let resistance = Vector3::new(g[0], g[1], g[2]);
        Eval {
            f: quad + d,
            grad: me + resistance,
            hess: m + sym3(h),
            resistance,
        }
    }

    /// The exact objective `1/2 |v - v*|_M^2 + D(v)` (unsmoothed dissipation), for the
    /// stick-or-slip decisions; only needed once a solve has converged, so it is not part of
    /// [`FrictionPatch::eval`].
    fn exact_objective(&self, m: &Matrix3<f64>, nu_star: &Vector3<f64>, nu: &Vector3<f64>) -> f64 {
        let e = nu - nu_star;
        let quad = 0.5 * e.dot(&(m * e));
        let mut d = 0.0;
        for ((&x, &y), &w) in self.xs.iter().zip(&self.ys).zip(&self.weights) {
            let vx = nu[0] - nu[2] * y;
            let vy = nu[1] + nu[2] * x;
            d += w * (vx * vx + vy * vy).sqrt();
        }
        quad + d
    }

    /// Damped Newton on the smoothed objective from `(x, ev)`: returns the minimiser, its
    /// evaluation, the iterations and whether it converged.
    fn newton(
        &self,
        m: &Matrix3<f64>,
        nu_star_v: &Vector3<f64>,
        mut x: Vector3<f64>,
        mut ev: Eval,
        eps: f64,
        settings: &FrictionSolverSettings,
    ) -> (Vector3<f64>, Eval, usize, bool) {
        let m = *m;
        let nu_star_v = *nu_star_v;
        let scale = |d: &Vector3<f64>| d[0].abs() + d[1].abs() + d[2].abs() * self.max_radius;
        let mut iterations = 0;
        let mut converged = false;
        while iterations < settings.max_iterations {
            iterations += 1;
            let Some(chol) = ev.hess.cholesky() else {
                break;
            };
            let d = -chol.solve(&ev.grad);
            let slope = ev.grad.dot(&d);
            let size = scale(&d);
            if size <= settings.tolerance_mps {
                // The step would move no point by more than the tolerance: `x` is the answer
                // (taking the step would cost one more evaluation for no velocity that counts).
                converged = true;
                break;
            }
            let mut alpha = 1.0;
            let mut accepted = None;
            while alpha > 1e-10 {
                let xt = x + d * alpha;
                let et = self.eval(&m, &nu_star_v, &xt, eps);
                if et.f <= ev.f + 1e-4 * alpha * slope {
                    accepted = Some((xt, et));
                    break;
                }
                alpha *= 0.5;
            }
            let Some((xt, et)) = accepted else {
                // No decrease left within rounding: as converged as it gets.
                converged = size <= 1e3 * settings.tolerance_mps;
                break;
            };
            x = xt;
            ev = et;
            if alpha * size <= settings.tolerance_mps {
                converged = true;
                break;
            }
        }

        (x, ev, iterations, converged)
    }

    /// Whether `v = 0` is exactly optimal, certified from the smoothed resistance at some
    /// twist: with `u_c = v_c / sqrt(|v_c|^2 + eps^2)` (all `|u_c| < 1`) and the correction
    /// `lambda_c = u_c + J_c K^-1 (g - sum mu N_c J_c^T u_c)`, `sum_c mu N_c J_c^T lambda_c = g`
    /// holds by construction; if every `|lambda_c| <= 1`, `g` lies in the limit surface.
    fn certify_stick(
        &self,
        g: &Vector3<f64>,
        at: &Vector3<f64>,
        resistance: &Vector3<f64>,
        eps: f64,
    ) -> bool {
        let Some(k_inv) = self.k_inv else {
            return false;
        };
        let y = k_inv * (g - resistance);
        let eps2 = eps * eps;
        for (p, n) in self.points.iter().zip(&self.normal) {
            if *n == 0.0 {
                continue;
            }
            let (x, yy) = (p[0], p[1]);
            let vx = at[0] - at[2] * yy;
            let vy = at[1] + at[2] * x;
            let s = (vx * vx + vy * vy + eps2).sqrt();
            let lx = vx / s + y[0] - y[2] * yy;
            let ly = vy / s + y[1] + y[2] * x;
            if lx * lx + ly * ly > 1.0 {
                return false;
            }
        }
        true
    }

    /// The implicit friction step: the new body twist
    /// `v+ = argmin_v 1/2 (v - v*)^T M (v - v*) + D(v)` with `M = H_body / dt` (symmetric
    /// positive definite, row-major) and `D` the exact dissipation.
    ///
    /// Method: `v = 0` is tried first (a certificate that `M v*` lies in the limit surface,
    /// checked at the small-velocity (linear) solution and at `warm`, or no friction at all);
    /// otherwise damped Newton on the smoothed dissipation `sum mu N_c sqrt(|v_c|^2 + eps^2)`,
    /// started from the best of `warm`, the linear solution and the exact minimiser along the
    /// ray through `v*`; finally `v = 0` is taken if the certificate now holds or the exact
    /// objective is no larger there. `warm` is the current twist while sliding and the last
    /// [`ImplicitOutcome::smoothed`] while stuck. No allocation.
    pub fn implicit_velocity(
        &self,
        m: &[[f64; 3]; 3],
        nu_star: [f64; 3],
        warm: [f64; 3],
        settings: &FrictionSolverSettings,
    ) -> ImplicitOutcome {
        self.implicit_velocity_after(m, nu_star, warm, false, settings)
    }

    /// [`FrictionPatch::implicit_velocity`] for a body that stuck at the last step
    /// (`stuck_before`): the stick tests run before the sliding fast path instead of after
    /// it. Either proves its answer (stick by the certificate, slip by an exact objective
    /// below that of `v = 0`), so the order changes the cost, not the outcome: a body held
    /// at rest by friction skips one Newton solve a step.
    pub fn implicit_velocity_after(
        &self,
        m: &[[f64; 3]; 3],
        nu_star: [f64; 3],
        warm: [f64; 3],
        stuck_before: bool,
        settings: &FrictionSolverSettings,
    ) -> ImplicitOutcome {
        let m = Matrix3::from_fn(|i, j| m[i][j]);
        let nu_star_v = Vector3::from(nu_star);
        let stuck = ImplicitOutcome {
            velocity: [0.0; 3],
            stuck: true,
            iterations: 0,
            converged: true,
            smoothed: [0.0; 3],
        };
        if self.k[(0, 0)] <= 0.0 {
            // No friction at all (mu = 0 or no load).
            return ImplicitOutcome {
                velocity: nu_star,
                stuck: false,
                iterations: 0,
                converged: true,
                smoothed: nu_star,
            };
        }
        if nu_star == [0.0; 3] {
            return stuck;
        }
        let eps = settings.smoothing_mps;
        let g = m * nu_star_v;

        let q = nu_star_v.dot(&g);
        let f_zero = 0.5 * q;

        // Sliding fast path: Newton from the previous velocity. The objective is convex, so a
        // converged point whose exact objective is below the one at `v = 0` proves that the
        // body does not stick, and the stick tests and other starts are not needed.
        let warm_v = Vector3::from(warm);
        let slide_from_warm = || {
            if warm_v == Vector3::zeros() {
                return None;
            }
            let e_warm = self.eval(&m, &nu_star_v, &warm_v, eps);
            let (x, ev, iterations, converged) =
                self.newton(&m, &nu_star_v, warm_v, e_warm, eps, settings);
            // The smoothed objective bounds the exact one from above (each point's
            // `sqrt(|v|^2 + eps^2) >= |v|`), so below `f_zero` it decides without the exact
            // pass over the points.
            let slides =
                converged && (ev.f < f_zero || self.exact_objective(&m, &nu_star_v, &x) < f_zero);
            slides.then_some(ImplicitOutcome {
                velocity: [x[0], x[1], x[2]],
                stuck: false,
                iterations,
                converged,
                smoothed: [x[0], x[1], x[2]],
            })
        };
        if !stuck_before {
            if let Some(out) = slide_from_warm() {
                return out;
            }
        }

        // Candidate starts (the ray through `v*` only once the stick tests have failed).
        let lin = (m + self.k / eps)
            .cholesky()
            .map(|c| c.solve(&g))
            .unwrap_or_else(Vector3::zeros);
        let e_lin = self.eval(&m, &nu_star_v, &lin, eps);
        if self.certify_stick(&g, &lin, &e_lin.resistance, eps) {
            return ImplicitOutcome {
                smoothed: [lin[0], lin[1], lin[2]],
                ..stuck
            };
        }
        let warm = warm_v;
        let e_warm = self.eval(&m, &nu_star_v, &warm, eps);
        if warm != Vector3::zeros() && self.certify_stick(&g, &warm, &e_warm.resistance, eps) {
            return ImplicitOutcome {
                smoothed: [warm[0], warm[1], warm[2]],
                ..stuck
            };
        }
        if stuck_before {
            if let Some(out) = slide_from_warm() {
                return out;
            }
        }
        let (mut x, mut ev) = if e_warm.f < e_lin.f {
            (warm, e_warm)
        } else {
            (lin, e_lin)
        };
        let ray = if q > 0.0 {
            nu_star_v * (1.0 - self.dissipation(nu_star) / q).max(0.0)
        } else {
            Vector3::zeros()
        };
        let e_ray = self.eval(&m, &nu_star_v, &ray, eps);
        if e_ray.f < ev.f {
            x = ray;
            ev = e_ray;
        }

        // Damped Newton.
        let (x, ev, iterations, converged) = self.newton(&m, &nu_star_v, x, ev, eps, settings);

        // Stick or slip.
        if self.certify_stick(&g, &x, &ev.resistance, eps)
            || f_zero <= self.exact_objective(&m, &nu_star_v, &x)
        {
            return ImplicitOutcome {
                iterations,
                converged,
                smoothed: [x[0], x[1], x[2]],
                ..stuck
            };
        }
        ImplicitOutcome {
            velocity: [x[0], x[1], x[2]],
            stuck: false,
            iterations,
            converged,
            smoothed: [x[0], x[1], x[2]],
        }
    }
}

/// The ten smoothed terms of [`FrictionPatch::eval`]'s scalar loop for a register of points
/// (`x`, `y`, `w`), written once for both vector widths with their operations passed in: the
/// same expressions, operation for operation (`neg` flips the sign bit, as `-k` does).
#[cfg(target_arch = "x86_64")]
macro_rules! smoothed_terms {
    ($x:expr, $y:expr, $w:expr, [$n0:ident, $n1:ident, $n2:ident], [$one:ident, $two:ident, $e2:ident],
     [$mul:ident, $add:ident, $sub:ident], $sqrt:path, $div:path, $neg:expr) => {{
        let (x, y, w) = ($x, $y, $w);
        let (mul, add, sub) = ($mul, $add, $sub);
        let neg = $neg;
        let vx = sub($n0, mul($n2, y));
        let vy = add($n1, mul($n2, x));
        let v2 = add(mul(vx, vx), mul(vy, vy));
        let s = $sqrt(add(v2, $e2));
        let inv_s = $div($one, s);
        let (ux, uy) = (mul(vx, inv_s), mul(vy, inv_s));
        let k = mul(w, inv_s);
        let p11 = mul(k, sub($one, mul(ux, ux)));
        // -k * ux * uy = ((-k) * ux) * uy, the negation exact.
        let p12 = mul(mul(neg(k), ux), uy);
        let p22 = mul(k, sub($one, mul(uy, uy)));
        [
            mul(w, s),
            mul(w, ux),
            mul(w, uy),
            mul(w, sub(mul(x, uy), mul(y, ux))),
            p11,
            p12,
            sub(mul(x, p12), mul(y, p11)),
            p22,
            sub(mul(x, p22), mul(y, p12)),
            // y * y * p11 - 2.0 * x * y * p12 + x * x * p22, as Rust groups it.
            add(
                sub(mul(mul(y, y), p11), mul(mul(mul($two, x), y), p12)),
                mul(mul(x, x), p22),
            ),
        ]
    }};
}

/// [`FrictionPatch::eval`]'s smoothed terms for the points in whole groups of four, added
/// into lane `c % 4` of `acc` in point order; returns how many points it took (the rest go
/// through the scalar loop). Every term is the scalar loop's expression, operation for
/// operation (IEEE multiplies, adds, square roots and divisions, no fused multiply-add), so the
/// sums are bitwise the scalar code's.
///
/// # Safety
/// The CPU supports AVX2; `xs`, `ys`, `ws` have the same length.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn smoothed_sums_avx2(
    xs: &[f64],
    ys: &[f64],
    ws: &[f64],
    nu: &Vector3<f64>,
    eps2: f64,
    acc: &mut [[f64; 4]; 10],
) -> usize {
    use std::arch::x86_64::*;
    debug_assert!(xs.len() == ys.len() && xs.len() == ws.len());
    let groups = xs.len() / 4;
    let (n0, n1, n2) = (
        _mm256_set1_pd(nu[0]),
        _mm256_set1_pd(nu[1]),
        _mm256_set1_pd(nu[2]),
    );
    let (one, two, e2) = (
        _mm256_set1_pd(1.0),
        _mm256_set1_pd(2.0),
        _mm256_set1_pd(eps2),
    );
    let sign = _mm256_set1_pd(-0.0);
    let mut a = [_mm256_setzero_pd(); 10];
    for (q, lane) in a.iter_mut().enumerate() {
        *lane = _mm256_loadu_pd(acc[q].as_ptr());
    }
    let (mul, add, sub) = (_mm256_mul_pd, _mm256_add_pd, _mm256_sub_pd);
    for g in 0..groups {
        let i = 4 * g;
        let t = smoothed_terms!(
            _mm256_loadu_pd(xs.as_ptr().add(i)),
            _mm256_loadu_pd(ys.as_ptr().add(i)),
            _mm256_loadu_pd(ws.as_ptr().add(i)),
            [n0, n1, n2],
            [one, two, e2],
            [mul, add, sub],
            _mm256_sqrt_pd,
            _mm256_div_pd,
            |k| _mm256_xor_pd(k, sign)
        );
        for q in 0..10 {
            a[q] = add(a[q], t[q]);
        }
    }
    for (q, lane) in a.iter().enumerate() {
        _mm256_storeu_pd(acc[q].as_mut_ptr(), *lane);
    }
    4 * groups
}

/// [`smoothed_sums_avx2`] eight points at a time: each group's terms in 512-bit registers, then
/// added into `acc` as the 256-bit routine adds them, its first four points and then its last
/// four (point `c` into lane `c % 4`, in point order), so the sums are bitwise the scalar
/// code's too. Returns how many points it took (a multiple of eight).
///
/// # Safety
/// The CPU supports AVX-512F; `xs`, `ys`, `ws` have the same length.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn smoothed_sums_avx512(
    xs: &[f64],
    ys: &[f64],
    ws: &[f64],
    nu: &Vector3<f64>,
    eps2: f64,
    acc: &mut [[f64; 4]; 10],
) -> usize {
    use std::arch::x86_64::*;
    debug_assert!(xs.len() == ys.len() && xs.len() == ws.len());
    let groups = xs.len() / 8;
    let (n0, n1, n2) = (
        _mm512_set1_pd(nu[0]),
        _mm512_set1_pd(nu[1]),
        _mm512_set1_pd(nu[2]),
    );
    let (one, two, e2) = (
        _mm512_set1_pd(1.0),
        _mm512_set1_pd(2.0),
        _mm512_set1_pd(eps2),
    );
    // The sign bit, flipped with an integer exclusive or (AVX-512F has no `xor_pd`).
    let sign = _mm512_set1_epi64(i64::MIN);
    let mut a = [_mm256_setzero_pd(); 10];
    for (q, lane) in a.iter_mut().enumerate() {
        *lane = _mm256_loadu_pd(acc[q].as_ptr());
    }
    let (mul, add, sub) = (_mm512_mul_pd, _mm512_add_pd, _mm512_sub_pd);
    for g in 0..groups {
        let i = 8 * g;
        let t = smoothed_terms!(
            _mm512_loadu_pd(xs.as_ptr().add(i)),
            _mm512_loadu_pd(ys.as_ptr().add(i)),
            _mm512_loadu_pd(ws.as_ptr().add(i)),
            [n0, n1, n2],
            [one, two, e2],
            [mul, add, sub],
            _mm512_sqrt_pd,
            _mm512_div_pd,
            |k| _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(k), sign))
        );
        for q in 0..10 {
            a[q] = _mm256_add_pd(a[q], _mm512_castpd512_pd256(t[q]));
            a[q] = _mm256_add_pd(a[q], _mm512_extractf64x4_pd::<1>(t[q]));
        }
    }
    for (q, lane) in a.iter().enumerate() {
        _mm256_storeu_pd(acc[q].as_mut_ptr(), *lane);
    }
    8 * groups
}

/// A grid of equal cells: point `i gy + j` at `(x_i, y_j)`, each with area fraction `a`. The
/// clipped-pressure solve sums `max(0, z)` terms of a linear `z = t0 + t1 x + t2 y` over the
/// points; along one row (`x_i` fixed) `z` is monotone in `j`, so the points where `z > 0` are
/// a run of consecutive `j`, and the row's sums follow from prefix sums of `1, y, y^2`: `gx`
/// terms instead of `gx gy`.
#[derive(Debug, Clone)]
struct Lattice {
    xs: Vec<f64>,
    ys: Vec<f64>,
    /// `sum_{j' < j} y_j'` and `sum_{j' < j} y_j'^2`, `gy + 1` entries each.
    y1: Vec<f64>,
    y2: Vec<f64>,
    area: f64,
}

impl Lattice {
    fn new(points: &[[f64; 2]], grid: [usize; 2], area: f64) -> Self {
        let xs: Vec<f64> = (0..grid[0]).map(|i| points[i * grid[1]][0]).collect();
        let ys: Vec<f64> = (0..grid[1]).map(|j| points[j][1]).collect();
        let mut y1 = vec![0.0; grid[1] + 1];
        let mut y2 = vec![0.0; grid[1] + 1];
        for (j, y) in ys.iter().enumerate() {
            y1[j + 1] = y1[j] + y;
            y2[j + 1] = y2[j] + y * y;
        }
        Lattice {
            xs,
            ys,
            y1,
            y2,
            area,
        }
    }

    /// `z` at point `(i, j)`, evaluated as the per-point loops do (so the same sign).
    #[inline]
    fn z(t: &[f64], x: f64, y: f64) -> f64 {
        t[0] + t[1] * x + t[2] * y
    }

    /// Whether `z < 0` at some point: along each row the smallest `z` is at an end.
    fn clipped(&self, t: &[f64; 3]) -> bool {
        let y = if t[2] >= 0.0 {
            self.ys[0]
        } else {
            self.ys[self.ys.len() - 1]
        };
        self.xs.iter().any(|&x| Self::z(t, x, y) < 0.0)
    }

    /// The first `j` of the row at `x` where `z > 0` and one past the last.
    fn positive_run(&self, t: &[f64], x: f64) -> (usize, usize) {
        let n = self.ys.len();
        let positive = |j: usize| Self::z(t, x, self.ys[j]) > 0.0;
        // z is non-decreasing in j for t2 >= 0 (rounding is monotone), non-increasing
        // otherwise: the positive points are a suffix or a prefix, found by bisection.
        if t[2] >= 0.0 {
            let (mut lo, mut hi) = (0, n);
            while lo < hi {
                let mid = (lo + hi) / 2;
                if positive(mid) {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            (lo, n)
        } else {
            let (mut lo, mut hi) = (0, n);
            while lo < hi {
                let mid = (lo + hi) / 2;
                if positive(mid) {
                    lo = mid + 1;
                } else {
                    hi = mid;
                }
            }
            (0, lo)
        }
    }

    /// `sum a max(0, z)^2 / 2`, `sum a max(0, z) phi` and the upper triangle of
    /// `sum_{z > 0} a phi phi'`, `phi = [1, x, y]`.
    fn clipped_sums(&self, t: &Vector3<f64>) -> (f64, Vector3<f64>, [f64; 6]) {
        let t = [t[0], t[1], t[2]];
        let mut phi = 0.0;
        let mut g = [0.0; 3];
        let mut h = [0.0; 6];
        for &x in &self.xs {
            let (j0, j1) = self.positive_run(&t, x);
            if j0 >= j1 {
                continue;
            }
            let count = (j1 - j0) as f64;
            let sy = self.y1[j1] - self.y1[j0];
            let syy = self.y2[j1] - self.y2[j0];
            // z = c + t2 y along the row.
            let c = t[0] + t[1] * x;
            let sz = count * c + t[2] * sy;
            let szy = c * sy + t[2] * syy;
            let szz = count * c * c + 2.0 * c * t[2] * sy + t[2] * t[2] * syy;
            phi += 0.5 * szz;
            g[0] += sz;
            g[1] += x * sz;
            g[2] += szy;
            h[0] += count;
            h[1] += x * count;
            h[2] += sy;
            h[3] += x * x * count;
            h[4] += x * sy;
            h[5] += syy;
        }
        let a = self.area;
        (
            a * phi,
            Vector3::new(a * g[0], a * g[1], a * g[2]),
            h.map(|v| a * v),
        )
    }
}

/// Symmetric 3 x 3 matrix from its upper triangle `[a00, a01, a02, a11, a12, a22]`.
fn sym3(h: [f64; 6]) -> Matrix3<f64> {
    Matrix3::new(h[0], h[1], h[2], h[1], h[3], h[4], h[2], h[4], h[5])
}

fn invalid(key: &'static str, reason: &str) -> SimError {
    SimError::Invalid {
        key,
        reason: reason.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2x3;

    const SPIN_UNIFORM: f64 = 0.382_597_858_232_106; // (sqrt 2 + ln(1 + sqrt 2)) / 6

    #[test]
    fn spin_constant() {
        let exact = (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 6.0;
        assert!((exact - SPIN_UNIFORM).abs() < 1e-14);
    }

    #[test]
    fn uniform_square_spinning_moment() {
        let (a, mu, load) = (0.5, 0.4, 78.48);
        let p = FrictionPatch::new([a, a], DEFAULT_GRID_CELLS, PressureModel::Uniform, mu, load)
            .unwrap();
        let w = p.wrench([0.0, 0.0, 2.0]);
        let exact = mu * load * SPIN_UNIFORM * a;
        let rel = (-w[2] - exact) / exact;
        assert!(rel.abs() < 0.005, "relative error {rel}");
        assert!(w[0].abs() < 1e-9 && w[1].abs() < 1e-9);
        // The moment opposes the spin.
        assert!(p.wrench([0.0, 0.0, -1.0])[2] > 0.0);
    }

    #[test]
    fn balanced_pressure_centre_and_clipping() {
        let mut p =
            FrictionPatch::new([0.5, 0.4], [20, 20], PressureModel::Balanced, 0.5, 100.0).unwrap();
        p.set_pressure_centre([0.03, -0.02]);
        let c = p.centre_of_pressure();
        assert!(
            (c[0] - 0.03).abs() < 1e-14 && (c[1] + 0.02).abs() < 1e-14,
            "{c:?}"
        );
        let total: f64 = p.normal_forces().iter().sum();
        assert!((total - 100.0).abs() < 1e-9);
        // Beyond the middle region: clipped, non-negative, total and centre exact.
        for target in [[0.2, 0.0], [0.1, 0.12], [-0.2, -0.15], [0.1, 0.0]] {
            p.set_pressure_centre(target);
            assert!(p.normal_forces().iter().all(|n| *n >= 0.0));
            assert!(p.normal_forces().contains(&0.0), "{target:?}");
            let total: f64 = p.normal_forces().iter().sum();
            assert!((total - 100.0).abs() < 1e-9);
            let c = p.centre_of_pressure();
            assert!(
                (c[0] - target[0]).abs() < 1e-9 && (c[1] - target[1]).abs() < 1e-9,
                "{target:?}: {c:?}"
            );
        }
        // Outside the footprint: pulled inside, still a valid distribution.
        p.set_pressure_centre([0.5, 0.0]);
        let c = p.centre_of_pressure();
        assert!(c[0] > 0.2 && c[0] < 0.25, "{c:?}");
    }

    /// The stiffness `K = sum_c mu N_c J_c^T J_c` and the friction weights after a pressure
    /// update (summed in `LANES` partial sums) against the plain point-by-point sums, on grids
    /// whose point counts leave every remainder modulo `LANES`, clipped and not.
    #[test]
    fn stiffness_sums_equal_the_point_sums() {
        // 400, 15, 63, 1, 8, 25, 10, 3, 4, 5 and 6 points: every remainder modulo `LANES`.
        for grid in [
            [20, 20],
            [3, 5],
            [7, 9],
            [1, 1],
            [2, 4],
            [5, 5],
            [2, 5],
            [3, 1],
            [1, 4],
            [5, 1],
            [2, 3],
        ] {
            let mu = 0.4;
            let mut p =
                FrictionPatch::new([0.5, 0.4], grid, PressureModel::Balanced, mu, 80.0).unwrap();
            for cop in [[0.0, 0.0], [0.03, -0.02], [0.15, 0.1], [-0.2, 0.05]] {
                p.set_pressure_centre(cop);
                let mut k = Matrix3::zeros();
                for (pt, n) in p.points().iter().zip(p.normal_forces()) {
                    let j = Matrix2x3::new(1.0, 0.0, -pt[1], 0.0, 1.0, pt[0]);
                    k += j.transpose() * j * (mu * n);
                }
                // The error bound of summing the points' terms one after the other.
                let bound = p.points().len() as f64 * f64::EPSILON * k.abs().max();
                assert!(
                    (p.k - k).abs().max() <= bound,
                    "grid {grid:?}, cop {cop:?}: {:?} against {:?}",
                    p.k.as_slice(),
                    k.as_slice()
                );
                for (w, n) in p.weights.iter().zip(p.normal_forces()) {
                    assert_eq!(*w, mu * n);
                }
                let total: f64 = p.normal_forces().iter().sum();
                assert!((total - 80.0).abs() < 1e-12, "grid {grid:?}: {total}");
            }
        }
    }

    /// The AVX2 evaluation (four points to a register) is bitwise the scalar one, on grids
    /// whose point counts are and are not multiples of four, at random twists.
    #[test]
    fn wide_evaluation_is_bitwise_the_scalar_one() {
        use rand::{Rng, SeedableRng};
        #[cfg(target_arch = "x86_64")]
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("skipped: no AVX2 here, so no wide evaluation to compare");
            return;
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let m = Matrix3::new(8.0, 0.0, 0.3, 0.0, 8.0, -0.2, 0.3, -0.2, 0.4);
        for grid in [[20, 20], [9, 5], [7, 5], [3, 4], [3, 1], [1, 1]] {
            let mut p =
                FrictionPatch::new([0.5, 0.4], grid, PressureModel::Balanced, 0.5, 80.0).unwrap();
            p.set_pressure_centre([0.02, -0.01]);
            for _ in 0..200 {
                let mut r = || rng.random_range(-1.0..1.0);
                let nu = Vector3::new(r(), r(), 3.0 * r());
                let nu_star = Vector3::new(r(), r(), r());
                let eps = if rng.random_bool(0.2) { 0.0 } else { 1e-3 };
                let scalar = p.eval_impl::<false, false>(&m, &nu_star, &nu, eps);
                // The best build here (the 512-bit one where the CPU has it), and the 256-bit
                // one alone.
                let wide = p.eval(&m, &nu_star, &nu, eps);
                let avx2 = p.eval_impl::<true, false>(&m, &nu_star, &nu, eps);
                let bits = |e: &Eval| {
                    let mut v = vec![e.f.to_bits()];
                    v.extend(e.grad.iter().map(|x| x.to_bits()));
                    v.extend(e.hess.iter().map(|x| x.to_bits()));
                    v
                };
                assert_eq!(bits(&scalar), bits(&wide), "grid {grid:?}, nu {nu:?}");
                assert_eq!(bits(&scalar), bits(&avx2), "grid {grid:?}, nu {nu:?}");
            }
        }
    }

    /// The clipped-pressure sums by rows of the grid equal the point-by-point sums (the same
    /// points counted: the clipping test exactly; the sums to rounding), on grids of both
    /// parities and random linear pressures cutting the footprint anywhere.
    #[test]
    fn lattice_sums_are_the_point_sums() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for (size, grid) in [
            ([0.5, 0.4], [20, 20]),
            ([0.3, 0.7], [7, 12]),
            ([1.0, 1.0], [1, 5]),
        ] {
            let p = FrictionPatch::new(size, grid, PressureModel::Balanced, 0.5, 10.0).unwrap();
            let l = p.lattice.as_ref().unwrap();
            for _ in 0..2000 {
                let t = [
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-10.0..10.0),
                    if rng.random_bool(0.1) {
                        0.0
                    } else {
                        rng.random_range(-10.0..10.0)
                    },
                ];
                let brute_clipped = p
                    .points
                    .iter()
                    .any(|q| t[0] + t[1] * q[0] + t[2] * q[1] < 0.0);
                assert_eq!(l.clipped(&t), brute_clipped, "{t:?}");
                let (mut phi, mut g, mut h) = (0.0, [0.0; 3], [0.0; 6]);
                for (q, a) in p.points.iter().zip(&p.area_fraction) {
                    let z = t[0] + t[1] * q[0] + t[2] * q[1];
                    if z > 0.0 {
                        phi += 0.5 * a * z * z;
                        for (k, f) in [1.0, q[0], q[1]].into_iter().enumerate() {
                            g[k] += a * z * f;
                        }
                        let f = [1.0, q[0], q[1]];
                        let upper = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
                        for (k, (r, c)) in upper.into_iter().enumerate() {
                            h[k] += a * f[r] * f[c];
                        }
                    }
                }
                let (lphi, lg, lh) = l.clipped_sums(&Vector3::from(t));
                let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * (1.0 + y.abs());
                assert!(close(lphi, phi), "phi {t:?}: {lphi} vs {phi}");
                for k in 0..3 {
                    assert!(close(lg[k], g[k]), "g{k} {t:?}: {} vs {}", lg[k], g[k]);
                }
                for k in 0..6 {
                    assert!(close(lh[k], h[k]), "h{k} {t:?}: {} vs {}", lh[k], h[k]);
                }
            }
        }
    }

    /// Running the stick tests before the sliding fast path (a body that stuck at the last
    /// step) gives the same outcome as the default order, at random pushes and moments around
    /// the breakaway, from the warm starts a stuck and a sliding body would have.
    #[test]
    fn stick_tests_first_give_the_same_outcome() {
        use rand::{Rng, SeedableRng};
        let (m, dt, mu, g) = (8.0, 1e-3, 0.4, 9.81);
        let p =
            FrictionPatch::new([0.5, 0.4], [20, 16], PressureModel::Balanced, mu, m * g).unwrap();
        let inertia = m * (0.25 + 0.16) / 12.0;
        let mm = [
            [m / dt, 0.0, 0.0],
            [0.0, m / dt, 0.0],
            [0.0, 0.0, inertia / dt],
        ];
        let s = FrictionSolverSettings::default();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let (mut stuck, mut slid) = (0, 0);
        for _ in 0..300 {
            let f = [
                rng.random_range(-1.5..1.5) * mu * m * g,
                rng.random_range(-1.5..1.5) * mu * m * g,
                rng.random_range(-1.5..1.5) * 0.2 * mu * m * g,
            ];
            let nu_star = [dt * f[0] / m, dt * f[1] / m, dt * f[2] / inertia];
            let warm = [
                rng.random_range(-1e-3..1e-3),
                rng.random_range(-1e-3..1e-3),
                rng.random_range(-1e-3..1e-3),
            ];
            let a = p.implicit_velocity_after(&mm, nu_star, warm, false, &s);
            let b = p.implicit_velocity_after(&mm, nu_star, warm, true, &s);
            assert_eq!(a.stuck, b.stuck, "{f:?}: {a:?} vs {b:?}");
            for i in 0..3 {
                assert!(
                    (a.velocity[i] - b.velocity[i]).abs() <= 1e-9 * (1e-6 + a.velocity[i].abs()),
                    "{f:?}: {a:?} vs {b:?}"
                );
            }
            if a.stuck {
                stuck += 1;
            } else {
                slid += 1;
            }
        }
        // Both branches are exercised.
        assert!(stuck > 30 && slid > 30, "stuck {stuck}, slid {slid}");
    }

    #[test]
    fn implicit_sticks_exactly_below_breakaway_and_slides_above() {
        let (m, dt, mu, g) = (8.0, 1e-3, 0.4, 9.81);
        let p =
            FrictionPatch::new([0.5, 0.5], [20, 20], PressureModel::Uniform, mu, m * g).unwrap();
        let inertia = m * 0.5 / 12.0 + 0.0;
        let mm = [
            [m / dt, 0.0, 0.0],
            [0.0, m / dt, 0.0],
            [0.0, 0.0, inertia / dt],
        ];
        let s = FrictionSolverSettings::default();
        for ratio in [0.1, 0.9, 0.999] {
            let f = ratio * mu * m * g;
            let out = p.implicit_velocity(&mm, [dt * f / m, 0.0, 0.0], [0.0; 3], &s);
            assert!(out.stuck, "ratio {ratio}: {out:?}");
        }
        let f = 1.5 * mu * m * g;
        let out = p.implicit_velocity(&mm, [dt * f / m, 0.0, 0.0], [0.0; 3], &s);
        assert!(!out.stuck);
        let expected = dt * (f / m - mu * g);
        assert!(
            (out.velocity[0] - expected).abs() < 1e-6 * expected,
            "{out:?}"
        );
        // A pure moment below the spinning capacity (0.38 mu m g a) sticks, above it slips.
        let cap = mu * m * g * SPIN_UNIFORM * 0.5;
        for (ratio, stick) in [(0.5, true), (0.95, true), (1.05, false)] {
            let mz = ratio * cap;
            let out = p.implicit_velocity(&mm, [0.0, 0.0, dt * mz / inertia], [0.0; 3], &s);
            assert_eq!(out.stuck, stick, "moment ratio {ratio}: {out:?}");
        }
    }
}
