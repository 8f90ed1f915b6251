//! Continuous-time dynamics `xdot = f(x, u, t)`.

use crate::approx::{FlowJacobian, HessianBlock};
use crate::autodiff::{
    jacobian, weighted_hessian, AdScratch, AutoDiff, PassTemporaries, Scalar, SecondOrderOut,
    VectorFn,
};
use crate::context::{NodeFlow, StageContext};
use crate::discretization::{step_generic, Integrator};

/// Dynamics written once, generic over the scalar: the user-facing trait.
///
/// Wrap it in [`AutoDiff`] to get a [`Dynamics`] with exact Jacobians (and the Hessians of the
/// discretised step that the exact-Hessian SQP needs).
///
/// # Examples
/// ```
/// use ocp_core::{AutoDiff, Dynamics, DynamicsFn, Scalar, StageContext};
/// /// A damped point mass: x = [position, velocity], u = [force].
/// struct PointMass { mass: f64, damping: f64 }
/// impl DynamicsFn for PointMass {
///     fn nx(&self) -> usize { 2 }
///     fn nu(&self) -> usize { 1 }
///     fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
///         xdot[0] = x[1];
///         xdot[1] = (u[0] - x[1] * self.damping) / self.mass;
///     }
/// }
/// let dynamics = AutoDiff(PointMass { mass: 2.0, damping: 0.5 });
/// assert_eq!(dynamics.nx(), 2);
/// ```
pub trait DynamicsFn: Send + Sync {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Writes `xdot = f(x, u, t)`; `ctx` carries time, parameters and reference.
    fn flow<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]);
    /// How many leading entries of `ctx.params` (the problem's parameters) this term reads;
    /// 0, the default, for a term that reads none. The solver refuses to run a problem whose
    /// parameters are shorter, naming the term, instead of letting the term index past them.
    fn n_params(&self) -> usize {
        0
    }
}

/// Solver-facing dynamics: object safe, `f64` only, derivatives into caller-owned storage.
///
/// Implement it directly to supply analytic derivatives; otherwise wrap a [`DynamicsFn`] in
/// [`AutoDiff`].
pub trait Dynamics: Send + Sync {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Writes `xdot = f(x, u, t)`.
    fn flow(&self, ctx: &StageContext, x: &[f64], u: &[f64], xdot: &mut [f64]);
    /// How many leading entries of `ctx.params` (the problem's parameters) this term reads;
    /// 0, the default, for a term that reads none. The solver refuses to run a problem whose
    /// parameters are shorter, naming the term, instead of letting the term index past them.
    fn n_params(&self) -> usize {
        0
    }
    /// Writes `f` and its Jacobians `df/dx`, `df/du` at `(x, u, t)`.
    fn flow_jacobian(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut FlowJacobian,
        scratch: &mut AdScratch,
    );
    /// The discrete step `F(x, u)` of `integrator` over `dt` and its Jacobians, computed directly
    /// (for example by differentiating through the integrator's stages), into `out`.
    ///
    /// Returns `false` when not provided; [`crate::discrete_jacobian`] then builds them by the
    /// chain rule from [`Dynamics::flow_jacobian`] at each stage. The default returns `false`;
    /// [`crate::AutoDiff`] provides it, which saves the chain rule's matrix products.
    #[allow(clippy::too_many_arguments)]
    fn discrete_step_jacobian(
        &self,
        _ctx: &StageContext,
        _integrator: Integrator,
        _dt: f64,
        _x: &[f64],
        _u: &[f64],
        _out: &mut FlowJacobian,
        _scratch: &mut AdScratch,
    ) -> bool {
        false
    }

    /// [`Dynamics::discrete_step_jacobian`], also recording into `flow` the flow `f(x, u, t)`
    /// at the step's start, for the node's costs and constraints ([`StageContext::flow`]):
    /// its values, and its jets where the step's Jacobian was taken in one pass of jets (the
    /// seeds the node's other terms use). Called with `flow` cleared; the default records
    /// nothing and returns what `discrete_step_jacobian` returns (with `false`,
    /// [`crate::discrete_jacobian_recording_flow`] records the flow from the chain rule's
    /// first stage instead). [`crate::AutoDiff`] records the jets its pass computed anyway.
    #[allow(clippy::too_many_arguments)]
    fn discrete_step_jacobian_recording_flow(
        &self,
        ctx: &StageContext,
        integrator: Integrator,
        dt: f64,
        x: &[f64],
        u: &[f64],
        out: &mut FlowJacobian,
        _flow: &mut NodeFlow,
        scratch: &mut AdScratch,
    ) -> bool {
        self.discrete_step_jacobian(ctx, integrator, dt, x, u, out, scratch)
    }

    /// Second derivatives of `lambda' F(x, u)`, `F` the discretised step of `integrator` over
    /// `dt` (the dynamics' share of the Lagrangian Hessian).
    ///
    /// Returns `false` when the term provides no second-order information; the exact-Hessian
    /// solver then treats the dynamics as locally linear (Gauss-Newton) for this term. The
    /// default returns `false`.
    #[allow(clippy::too_many_arguments)]
    fn discrete_weighted_hessian(
        &self,
        _ctx: &StageContext,
        _integrator: Integrator,
        _dt: f64,
        _x: &[f64],
        _u: &[f64],
        _lambda: &[f64],
        _out: &mut HessianBlock,
        _scratch: &mut AdScratch,
    ) -> bool {
        false
    }
}

struct FlowAsVectorFn<'a, T> {
    f: &'a T,
    ctx: &'a StageContext<'a>,
}

impl<T: DynamicsFn> VectorFn for FlowAsVectorFn<'_, T> {
    fn nx(&self) -> usize {
        self.f.nx()
    }
    fn nu(&self) -> usize {
        self.f.nu()
    }
    fn n_out(&self) -> usize {
        self.f.nx()
    }
    fn eval<D: Scalar>(&self, z: &[D], out: &mut [D], _tmp: &mut [D]) {
        let (x, u) = z.split_at(self.f.nx());
        self.f.flow(self.ctx, x, u, out);
    }
}

struct StepAsVectorFn<'a, T> {
    f: &'a T,
    ctx: &'a StageContext<'a>,
    integrator: Integrator,
    dt: f64,
}

impl<T: DynamicsFn> VectorFn for StepAsVectorFn<'_, T> {
    fn nx(&self) -> usize {
        self.f.nx()
    }
    fn nu(&self) -> usize {
        self.f.nu()
    }
    fn n_out(&self) -> usize {
        self.f.nx()
    }
    fn n_tmp(&self) -> usize {
        self.integrator.temporaries(self.f.nx())
    }
    fn eval<D: Scalar>(&self, z: &[D], out: &mut [D], tmp: &mut [D]) {
        let (x, u) = z.split_at(self.f.nx());
        step_generic(self.integrator, self.dt, x, u, out, tmp, |dt_off, s, k| {
            self.f
                .flow(&self.ctx.with_time(self.ctx.t + dt_off), s, u, k)
        });
    }
}

impl<T: DynamicsFn> Dynamics for AutoDiff<T> {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn n_params(&self) -> usize {
        self.0.n_params()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn flow(&self, ctx: &StageContext, x: &[f64], u: &[f64], xdot: &mut [f64]) {
        self.0.flow(ctx, x, u, xdot)
    }
    fn flow_jacobian(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut FlowJacobian,
        scratch: &mut AdScratch,
    ) {
        let g = FlowAsVectorFn { f: &self.0, ctx };
        jacobian(
            &g,
            x,
            u,
            out.f.as_mut_slice(),
            &mut out.dfdx,
            &mut out.dfdu,
            scratch,
        );
    }
    fn discrete_step_jacobian(
        &self,
        ctx: &StageContext,
        integrator: Integrator,
        dt: f64,
        x: &[f64],
        u: &[f64],
        out: &mut FlowJacobian,
        scratch: &mut AdScratch,
    ) -> bool {
        let g = StepAsVectorFn {
            f: &self.0,
            ctx,
            integrator,
            dt,
        };
        jacobian(
            &g,
            x,
            u,
            out.f.as_mut_slice(),
            &mut out.dfdx,
            &mut out.dfdu,
            scratch,
        );
        true
    }
    fn discrete_step_jacobian_recording_flow(
        &self,
        ctx: &StageContext,
        integrator: Integrator,
        dt: f64,
        x: &[f64],
        u: &[f64],
        out: &mut FlowJacobian,
        flow: &mut NodeFlow,
        scratch: &mut AdScratch,
    ) -> bool {
        self.discrete_step_jacobian(ctx, integrator, dt, x, u, out, scratch);
        // The integrator's first temporaries are the flow at the step's start (`k1`), as the
        // pass computed them.
        let (nx, n) = (x.len(), x.len() + u.len());
        match scratch.last_pass_temporaries(n, nx, integrator.temporaries(nx)) {
            PassTemporaries::Narrow(tmp) => flow.set_jets(&tmp[..nx], n),
            PassTemporaries::Wide(tmp) => flow.set_jets(&tmp[..nx], n),
            PassTemporaries::None => {}
        }
        true
    }
    fn discrete_weighted_hessian(
        &self,
        ctx: &StageContext,
        integrator: Integrator,
        dt: f64,
        x: &[f64],
        u: &[f64],
        lambda: &[f64],
        out: &mut HessianBlock,
        scratch: &mut AdScratch,
    ) -> bool {
        let g = StepAsVectorFn {
            f: &self.0,
            ctx,
            integrator,
            dt,
        };
        let mut value = 0.0;
        weighted_hessian(
            &g,
            x,
            u,
            lambda,
            SecondOrderOut {
                value: &mut value,
                gx: None,
                gu: None,
                hxx: &mut out.dfdxx,
                hux: &mut out.dfdux,
                huu: &mut out.dfduu,
            },
            scratch,
        );
        true
    }
}
