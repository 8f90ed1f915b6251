//! Central finite-difference checks of any term's derivatives, automatic or analytic.
//!
//! The step for variable `z_i` is `cbrt(eps) * max(1, |z_i|)`; an entry's error is
//! `|analytic - fd| / max(1, |fd|)`. Use these checks in the tests of your own terms.
//!
//! These are test helpers: they panic, as the term itself would, when `x`, `u` (or the
//! weights `w`) are not sized for the term.

use crate::approx::{ConstraintApprox, CostApprox, FlowJacobian, HessianBlock};
use crate::autodiff::AdScratch;
use crate::constraint::Constraint;
use crate::context::StageContext;
use crate::cost::Cost;
use crate::discretization::{discrete_jacobian, discrete_step, DiscretizationBuffers, Integrator};
use crate::dynamics::Dynamics;
use nalgebra::{DMatrix, DVector};

/// Result of a derivative check: the worst scaled error and where it occurred.
#[derive(Debug, Clone, PartialEq)]
pub struct DerivativeCheck {
    /// Worst `|analytic - fd| / max(1, |fd|)` over all entries.
    pub max_error: f64,
    /// Which derivative and entry had it.
    pub worst: String,
}

impl DerivativeCheck {
    fn new() -> Self {
        Self {
            max_error: 0.0,
            worst: String::new(),
        }
    }
    fn record(&mut self, what: &str, i: usize, j: usize, analytic: f64, fd: f64) {
        let e = if analytic.is_finite() && fd.is_finite() {
            (analytic - fd).abs() / fd.abs().max(1.0)
        } else {
            f64::INFINITY
        };
        if e > self.max_error || (e.is_infinite() && self.worst.is_empty()) {
            self.max_error = e;
            self.worst =
                format!("{what}[{i},{j}]: analytic {analytic:.9e}, finite difference {fd:.9e}");
        }
    }
    fn merge(&mut self, other: DerivativeCheck) {
        if other.max_error > self.max_error {
            *self = other;
        }
    }
    /// Whether every entry is within `tol`.
    pub fn passed(&self, tol: f64) -> bool {
        self.max_error <= tol
    }
}

/// The finite-difference step used for a variable of value `z`.
pub fn fd_step(z: f64) -> f64 {
    f64::EPSILON.cbrt() * z.abs().max(1.0)
}

/// Central differences of a vector function of `(x, u)`: column `i` of the result is
/// `d out / d z_i`, `z = [x; u]`.
fn central_differences(
    x: &[f64],
    u: &[f64],
    m: usize,
    mut f: impl FnMut(&[f64], &[f64], &mut [f64]),
) -> DMatrix<f64> {
    let (nx, nu) = (x.len(), u.len());
    let mut jac = DMatrix::zeros(m, nx + nu);
    let mut xp = x.to_vec();
    let mut up = u.to_vec();
    let mut fp = vec![0.0; m];
    let mut fm = vec![0.0; m];
    for i in 0..nx + nu {
        let z = if i < nx { x[i] } else { u[i - nx] };
        let h = fd_step(z);
        let set = |xp: &mut Vec<f64>, up: &mut Vec<f64>, v: f64| {
            if i < nx {
                xp[i] = v
            } else {
                up[i - nx] = v
            }
        };
        set(&mut xp, &mut up, z + h);
        f(&xp, &up, &mut fp);
        set(&mut xp, &mut up, z - h);
        f(&xp, &up, &mut fm);
        set(&mut xp, &mut up, z);
        for j in 0..m {
            jac[(j, i)] = (fp[j] - fm[j]) / (2.0 * h);
        }
    }
    jac
}

fn compare_split(
    check: &mut DerivativeCheck,
    what: &str,
    fd: &DMatrix<f64>,
    nx: usize,
    ax: &DMatrix<f64>,
    au: &DMatrix<f64>,
) {
    for r in 0..fd.nrows() {
        for c in 0..fd.ncols() {
            let a = if c < nx { ax[(r, c)] } else { au[(r, c - nx)] };
            check.record(what, r, c, a, fd[(r, c)]);
        }
    }
}

/// Checks `df/dx`, `df/du` of continuous dynamics.
pub fn check_flow_jacobian(
    dynamics: &dyn Dynamics,
    ctx: &StageContext,
    x: &[f64],
    u: &[f64],
) -> DerivativeCheck {
    let (nx, nu) = (dynamics.nx(), dynamics.nu());
    let mut out = FlowJacobian::zeros(nx, nu);
    let mut scratch = AdScratch::for_sizes(nx + nu, nx, 5 * nx);
    dynamics.flow_jacobian(ctx, x, u, &mut out, &mut scratch);
    let fd = central_differences(x, u, nx, |x, u, f| dynamics.flow(ctx, x, u, f));
    let mut check = DerivativeCheck::new();
    let mut f = vec![0.0; nx];
    dynamics.flow(ctx, x, u, &mut f);
    for i in 0..nx {
        check.record("f", i, 0, out.f[i], f[i]);
    }
    compare_split(&mut check, "df/d[x;u]", &fd, nx, &out.dfdx, &out.dfdu);
    check
}

/// Checks the discrete sensitivities `dF/dx`, `dF/du` of an integrator step.
pub fn check_discrete_jacobian(
    dynamics: &dyn Dynamics,
    integrator: Integrator,
    ctx: &StageContext,
    dt: f64,
    x: &[f64],
    u: &[f64],
) -> DerivativeCheck {
    let (nx, nu) = (dynamics.nx(), dynamics.nu());
    let mut buf = DiscretizationBuffers::new(nx, nu);
    let mut scratch = AdScratch::for_sizes(nx + nu, nx, 5 * nx);
    let mut out = FlowJacobian::zeros(nx, nu);
    discrete_jacobian(
        dynamics,
        integrator,
        ctx,
        dt,
        x,
        u,
        &mut out,
        &mut buf,
        &mut scratch,
    );
    let fd = central_differences(x, u, nx, |x, u, f| {
        discrete_step(dynamics, integrator, ctx, dt, x, u, f, &mut buf)
    });
    let mut check = DerivativeCheck::new();
    compare_split(&mut check, "dF/d[x;u]", &fd, nx, &out.dfdx, &out.dfdu);
    check
}

/// Checks the second derivatives of `lambda' F(x, u)` of an integrator step against central
/// differences of the exact gradient `lambda' dF`. Returns `None` when the dynamics give no
/// second-order information.
pub fn check_discrete_hessian(
    dynamics: &dyn Dynamics,
    integrator: Integrator,
    ctx: &StageContext,
    dt: f64,
    x: &[f64],
    u: &[f64],
    lambda: &[f64],
) -> Option<DerivativeCheck> {
    let (nx, nu) = (dynamics.nx(), dynamics.nu());
    let mut scratch = AdScratch::for_sizes(nx + nu, nx, 5 * nx);
    let mut h = HessianBlock::zeros(nx, nu);
    if !dynamics.discrete_weighted_hessian(ctx, integrator, dt, x, u, lambda, &mut h, &mut scratch)
    {
        return None;
    }
    let mut buf = DiscretizationBuffers::new(nx, nu);
    let mut jac = FlowJacobian::zeros(nx, nu);
    let fd = central_differences(x, u, nx + nu, |x, u, g| {
        discrete_jacobian(
            dynamics,
            integrator,
            ctx,
            dt,
            x,
            u,
            &mut jac,
            &mut buf,
            &mut scratch,
        );
        let l = DVector::from_column_slice(lambda);
        let gx = jac.dfdx.transpose() * &l;
        let gu = jac.dfdu.transpose() * &l;
        g[..nx].copy_from_slice(gx.as_slice());
        g[nx..].copy_from_slice(gu.as_slice());
    });
    let mut check = DerivativeCheck::new();
    compare_hessian(&mut check, &fd, nx, &h);
    Some(check)
}

fn compare_hessian(check: &mut DerivativeCheck, fd: &DMatrix<f64>, nx: usize, h: &HessianBlock) {
    let n = fd.nrows();
    for r in 0..n {
        for c in 0..n {
            let a = match (r < nx, c < nx) {
                (true, true) => h.dfdxx[(r, c)],
                (false, true) => h.dfdux[(r - nx, c)],
                (true, false) => h.dfdux[(c - nx, r)],
                (false, false) => h.dfduu[(r - nx, c - nx)],
            };
            check.record("hessian", r, c, a, fd[(r, c)]);
        }
    }
}

/// Checks a cost's gradient (against differences of its value) and Hessian (against
/// differences of its gradient).
pub fn check_cost(cost: &dyn Cost, ctx: &StageContext, x: &[f64], u: &[f64]) -> DerivativeCheck {
    let (nx, nu) = (x.len(), u.len());
    let mut scratch = AdScratch::for_sizes(nx + nu, 1, 5 * nx);
    let mut out = CostApprox::zeros(nx, nu);
    cost.quadratic_approximation(ctx, x, u, &mut out, &mut scratch);
    let mut check = DerivativeCheck::new();
    check.record(
        "value",
        0,
        0,
        out.value,
        cost.value(ctx, x, u, &mut scratch),
    );
    let fd = central_differences(x, u, 1, |x, u, v| {
        v[0] = cost.value(ctx, x, u, &mut scratch)
    });
    for c in 0..nx + nu {
        let a = if c < nx {
            out.dfdx[c]
        } else {
            out.dfdu[c - nx]
        };
        check.record("gradient", 0, c, a, fd[(0, c)]);
    }
    let mut tmp = CostApprox::zeros(nx, nu);
    let fdh = central_differences(x, u, nx + nu, |x, u, g| {
        cost.quadratic_approximation(ctx, x, u, &mut tmp, &mut scratch);
        g[..nx].copy_from_slice(tmp.dfdx.as_slice());
        g[nx..].copy_from_slice(tmp.dfdu.as_slice());
    });
    let h = HessianBlock {
        dfdxx: out.dfdxx,
        dfdux: out.dfdux,
        dfduu: out.dfduu,
    };
    compare_hessian(&mut check, &fdh, nx, &h);
    check
}

/// Checks a constraint's Jacobian, and (when it provides one) its weighted Hessian with
/// weights `w` against differences of `w' dh`.
pub fn check_constraint(
    constraint: &dyn Constraint,
    ctx: &StageContext,
    x: &[f64],
    u: &[f64],
    w: &[f64],
) -> DerivativeCheck {
    let (nx, nu, nh) = (x.len(), u.len(), constraint.nh());
    let mut scratch = AdScratch::for_sizes(nx + nu, nh, 5 * nx);
    let mut lin = ConstraintApprox::zeros(nh, nx, nu);
    constraint.linear_approximation(ctx, x, u, &mut lin, &mut scratch);
    let mut check = DerivativeCheck::new();
    let mut h = vec![0.0; nh];
    constraint.value(ctx, x, u, &mut h, &mut scratch);
    for i in 0..nh {
        check.record("h", i, 0, lin.h[i], h[i]);
    }
    let fd = central_differences(x, u, nh, |x, u, h| {
        constraint.value(ctx, x, u, h, &mut scratch)
    });
    compare_split(&mut check, "dh/d[x;u]", &fd, nx, &lin.dhdx, &lin.dhdu);
    let mut hess = HessianBlock::zeros(nx, nu);
    if constraint.weighted_hessian(ctx, x, u, w, &mut hess, &mut scratch) {
        let mut tmp = ConstraintApprox::zeros(nh, nx, nu);
        let wv = DVector::from_column_slice(w);
        let fdh = central_differences(x, u, nx + nu, |x, u, g| {
            constraint.linear_approximation(ctx, x, u, &mut tmp, &mut scratch);
            g[..nx].copy_from_slice((tmp.dhdx.transpose() * &wv).as_slice());
            g[nx..].copy_from_slice((tmp.dhdu.transpose() * &wv).as_slice());
        });
        let mut c2 = DerivativeCheck::new();
        compare_hessian(&mut c2, &fdh, nx, &hess);
        check.merge(c2);
    }
    check
}
