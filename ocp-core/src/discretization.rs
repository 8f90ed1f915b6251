//! Discretisation of continuous dynamics: explicit Euler and RK4 with zero-order hold on `u`,
//! with exact discrete sensitivities by the chain rule through the integrator's stages.

use crate::approx::FlowJacobian;
use crate::autodiff::{AdScratch, Scalar};
use crate::context::{NodeFlow, StageContext};
use crate::dynamics::Dynamics;
use crate::linalg::{axpy_matrix, copy, gemm, scale, zero, Op};
use nalgebra::{DMatrix, DVector};

/// Explicit one-step integrators (one step per shooting interval, input held constant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// `F = x + dt f(x, u, t)`.
    Euler,
    /// Classical fourth-order Runge-Kutta.
    #[default]
    Rk4,
}

impl Integrator {
    /// Scalars of temporary storage [`step_generic`] needs for `nx` states.
    pub fn temporaries(self, nx: usize) -> usize {
        match self {
            Integrator::Euler => nx,
            Integrator::Rk4 => 5 * nx,
        }
    }
}

/// One integrator step written for any scalar type: `out = F(x, u)`.
///
/// `flow(dt_offset, state, xdot)` evaluates the continuous dynamics at time `t + dt_offset`;
/// `tmp` holds [`Integrator::temporaries`] scalars. Used by [`crate::AutoDiff`] to take exact
/// second derivatives through the whole step.
pub fn step_generic<D: Scalar>(
    integrator: Integrator,
    dt: f64,
    x: &[D],
    _u: &[D],
    out: &mut [D],
    tmp: &mut [D],
    mut flow: impl FnMut(f64, &[D], &mut [D]),
) {
    let nx = x.len();
    match integrator {
        Integrator::Euler => {
            let k1 = &mut tmp[..nx];
            flow(0.0, x, k1);
            for i in 0..nx {
                out[i] = x[i] + k1[i] * dt;
            }
        }
        Integrator::Rk4 => {
            let (k1, rest) = tmp.split_at_mut(nx);
            let (k2, rest) = rest.split_at_mut(nx);
            let (k3, rest) = rest.split_at_mut(nx);
            let (k4, rest) = rest.split_at_mut(nx);
            let s = &mut rest[..nx];
            let h2 = 0.5 * dt;
            flow(0.0, x, k1);
            for i in 0..nx {
                s[i] = x[i] + k1[i] * h2;
            }
            flow(h2, s, k2);
            for i in 0..nx {
                s[i] = x[i] + k2[i] * h2;
            }
            flow(h2, s, k3);
            for i in 0..nx {
                s[i] = x[i] + k3[i] * dt;
            }
            flow(dt, s, k4);
            let h6 = dt / 6.0;
            for i in 0..nx {
                out[i] = x[i] + (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * h6;
            }
        }
    }
}

/// Buffers for the discrete step and its sensitivities, made once per node.
#[derive(Debug, Clone)]
pub struct DiscretizationBuffers {
    flow: FlowJacobian,
    k: [DVector<f64>; 4],
    dkx: [DMatrix<f64>; 4],
    dku: [DMatrix<f64>; 4],
    s: DVector<f64>,
    dsx: DMatrix<f64>,
    dsu: DMatrix<f64>,
    tmp: Vec<f64>,
}

impl DiscretizationBuffers {
    /// Buffers for `nx` states and `nu` inputs.
    pub fn new(nx: usize, nu: usize) -> Self {
        let v = || DVector::zeros(nx);
        let mx = || DMatrix::zeros(nx, nx);
        let mu = || DMatrix::zeros(nx, nu);
        Self {
            flow: FlowJacobian::zeros(nx, nu),
            k: [v(), v(), v(), v()],
            dkx: [mx(), mx(), mx(), mx()],
            dku: [mu(), mu(), mu(), mu()],
            s: v(),
            dsx: mx(),
            dsu: mu(),
            tmp: vec![0.0; 5 * nx],
        }
    }
}

/// `out = F(x, u)`: one step of `integrator` over `dt` from time `ctx.t`.
///
/// # Panics
/// When `x`, `u`, `out` or `buffers` are not sized for the dynamics (`nx`, `nu`; the
/// buffers from [`DiscretizationBuffers::new`] with the same sizes). The solvers size them
/// themselves; this is for calling the discretisation directly.
pub fn discrete_step(
    dynamics: &dyn Dynamics,
    integrator: Integrator,
    ctx: &StageContext,
    dt: f64,
    x: &[f64],
    u: &[f64],
    out: &mut [f64],
    buffers: &mut DiscretizationBuffers,
) {
    let tmp = &mut buffers.tmp[..integrator.temporaries(x.len())];
    step_generic(integrator, dt, x, u, out, tmp, |off, s, k| {
        dynamics.flow(&ctx.with_time(ctx.t + off), s, u, k)
    });
}

/// [`discrete_step`], also recording the flow at the step's start (the integrator's first
/// stage, `f(x, u, t)`) into `flow` as values, for the node's costs and constraints
/// ([`StageContext::flow`]).
///
/// # Panics
/// As [`discrete_step`]; and when `flow` was not made for `nx` states.
#[allow(clippy::too_many_arguments)]
pub fn discrete_step_recording_flow(
    dynamics: &dyn Dynamics,
    integrator: Integrator,
    ctx: &StageContext,
    dt: f64,
    x: &[f64],
    u: &[f64],
    out: &mut [f64],
    buffers: &mut DiscretizationBuffers,
    flow: &mut NodeFlow,
) {
    discrete_step(dynamics, integrator, ctx, dt, x, u, out, buffers);
    // Both integrators keep their first stage, `k1 = f(x, u, t)`, first in the temporaries.
    flow.set_values(&buffers.tmp[..x.len()]);
}

/// [`discrete_jacobian`], also recording the flow at the step's start into `flow`: the
/// dynamics' own record ([`Dynamics::discrete_step_jacobian_recording_flow`]: jets for
/// [`crate::AutoDiff`]), or, on the chain rule's path, jets made of the first stage's flow and
/// its Jacobian.
///
/// # Panics
/// As [`discrete_jacobian`]; and when `flow` was not made for `nx` states.
#[allow(clippy::too_many_arguments)]
pub fn discrete_jacobian_recording_flow(
    dynamics: &dyn Dynamics,
    integrator: Integrator,
    ctx: &StageContext,
    dt: f64,
    x: &[f64],
    u: &[f64],
    out: &mut FlowJacobian,
    buffers: &mut DiscretizationBuffers,
    scratch: &mut AdScratch,
    flow: &mut NodeFlow,
) {
    flow.clear();
    if dynamics.discrete_step_jacobian_recording_flow(ctx, integrator, dt, x, u, out, flow, scratch)
    {
        return;
    }
    chain_rule_jacobian(dynamics, integrator, ctx, dt, x, u, out, buffers, scratch);
    let b = buffers;
    match integrator {
        Integrator::Euler => {
            flow.set_from_jacobian(b.flow.f.as_slice(), &b.flow.dfdx, &b.flow.dfdu)
        }
        Integrator::Rk4 => flow.set_from_jacobian(b.k[0].as_slice(), &b.dkx[0], &b.dku[0]),
    }
}

/// `F(x, u)` and its exact sensitivities `dF/dx`, `dF/du` (stored in `out.f`, `out.dfdx`,
/// `out.dfdu`): from [`Dynamics::discrete_step_jacobian`] when the dynamics provide it,
/// otherwise by the chain rule through the integrator's stages from the continuous Jacobians.
///
/// # Panics
/// As [`discrete_step`], when the arguments are not sized for the dynamics.
#[allow(clippy::too_many_arguments)]
pub fn discrete_jacobian(
    dynamics: &dyn Dynamics,
    integrator: Integrator,
    ctx: &StageContext,
    dt: f64,
    x: &[f64],
    u: &[f64],
    out: &mut FlowJacobian,
    buffers: &mut DiscretizationBuffers,
    scratch: &mut AdScratch,
) {
    if dynamics.discrete_step_jacobian(ctx, integrator, dt, x, u, out, scratch) {
        return;
    }
    chain_rule_jacobian(dynamics, integrator, ctx, dt, x, u, out, buffers, scratch);
}

/// [`discrete_jacobian`]'s chain rule through the integrator's stages from the continuous
/// Jacobians (the stages' flows and Jacobians left in `buffers`).
#[allow(clippy::too_many_arguments)]
fn chain_rule_jacobian(
    dynamics: &dyn Dynamics,
    integrator: Integrator,
    ctx: &StageContext,
    dt: f64,
    x: &[f64],
    u: &[f64],
    out: &mut FlowJacobian,
    buffers: &mut DiscretizationBuffers,
    scratch: &mut AdScratch,
) {
    let nx = x.len();
    let b = buffers;
    match integrator {
        Integrator::Euler => {
            dynamics.flow_jacobian(ctx, x, u, &mut b.flow, scratch);
            for i in 0..nx {
                out.f[i] = x[i] + dt * b.flow.f[i];
            }
            copy(&mut out.dfdx, &b.flow.dfdx);
            scale(&mut out.dfdx, dt);
            for i in 0..nx {
                out.dfdx[(i, i)] += 1.0;
            }
            copy(&mut out.dfdu, &b.flow.dfdu);
            scale(&mut out.dfdu, dt);
        }
        Integrator::Rk4 => {
            let offsets = [0.0, 0.5 * dt, 0.5 * dt, dt];
            let next = [0.5 * dt, 0.5 * dt, dt];
            b.s.as_mut_slice().copy_from_slice(x);
            for stage in 0..4 {
                dynamics.flow_jacobian(
                    &ctx.with_time(ctx.t + offsets[stage]),
                    b.s.as_slice(),
                    u,
                    &mut b.flow,
                    scratch,
                );
                copy(&mut b.k[stage], &b.flow.f);
                if stage == 0 {
                    copy(&mut b.dkx[0], &b.flow.dfdx);
                    copy(&mut b.dku[0], &b.flow.dfdu);
                } else {
                    // dk = A [dsx | dsu] + [0 | B]
                    gemm(
                        &mut b.dkx[stage],
                        1.0,
                        &b.flow.dfdx,
                        Op::N,
                        &b.dsx,
                        Op::N,
                        0.0,
                    );
                    copy(&mut b.dku[stage], &b.flow.dfdu);
                    gemm(
                        &mut b.dku[stage],
                        1.0,
                        &b.flow.dfdx,
                        Op::N,
                        &b.dsu,
                        Op::N,
                        1.0,
                    );
                }
                if stage < 3 {
                    let a = next[stage];
                    for i in 0..nx {
                        b.s[i] = x[i] + a * b.k[stage][i];
                    }
                    copy(&mut b.dsx, &b.dkx[stage]);
                    scale(&mut b.dsx, a);
                    for i in 0..nx {
                        b.dsx[(i, i)] += 1.0;
                    }
                    copy(&mut b.dsu, &b.dku[stage]);
                    scale(&mut b.dsu, a);
                }
            }
            let h6 = dt / 6.0;
            let w = [h6, 2.0 * h6, 2.0 * h6, h6];
            for i in 0..nx {
                out.f[i] = x[i]
                    + w[0] * b.k[0][i]
                    + w[1] * b.k[1][i]
                    + w[2] * b.k[2][i]
                    + w[3] * b.k[3][i];
            }
            zero(&mut out.dfdx);
            zero(&mut out.dfdu);
            for stage in 0..4 {
                axpy_matrix(&mut out.dfdx, w[stage], &b.dkx[stage]);
                axpy_matrix(&mut out.dfdu, w[stage], &b.dku[stage]);
            }
            for i in 0..nx {
                out.dfdx[(i, i)] += 1.0;
            }
        }
    }
}
