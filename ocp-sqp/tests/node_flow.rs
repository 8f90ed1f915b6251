//! Terms that read the dynamics' flow at their node (`StageContext::flow`): a control barrier
//! function of relative degree two on a point mass with quadratic drag, `h = Bddot + beta Bdot
//! + alpha B` with `B = |p - o| - R`, whose `Bddot` needs the acceleration `f(x, u)`.
//!
//! The solver hands the constraint the flow its dynamics computed: in `f64` where it evaluates
//! a node, in the jets of the Jacobian pass where it linearises one. The test checks that the
//! flow handed over is the dynamics' flow at the constraint's own point (values and
//! derivatives), that it is handed over in both kinds of pass, never inside the integrator's
//! stages or at the terminal node, and that a solve reading it takes the same iterates, to the
//! bit, as one computing the acceleration itself.

use ocp_core::*;
use ocp_sqp::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// `p' = v`, `v' = u - c |v| v`.
#[derive(Clone, Copy)]
struct DraggedMass {
    drag: f64,
}

impl DraggedMass {
    fn acceleration<D: Scalar>(&self, x: &[D], u: &[D]) -> [D; 2] {
        let speed = (x[2] * x[2] + x[3] * x[3] + 1e-9).sqrt();
        [
            u[0] - x[2] * speed * self.drag,
            u[1] - x[3] * speed * self.drag,
        ]
    }
}

impl DynamicsFn for DraggedMass {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        2
    }
    fn flow<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        // An integrator's stages never see a node's flow.
        assert!(ctx.node_flow.is_none(), "a flow inside the dynamics");
        let a = self.acceleration(x, u);
        xdot[0] = x[2];
        xdot[1] = x[3];
        xdot[2] = a[0];
        xdot[3] = a[1];
    }
}

/// What the barrier saw: how often it read a flow in `f64` and in jets, how often it computed
/// the acceleration itself, and how often a flow differed from its own computation.
#[derive(Default)]
struct Seen {
    flow_values: AtomicUsize,
    flow_jets: AtomicUsize,
    own: AtomicUsize,
    mismatches: AtomicUsize,
}

struct Barrier {
    model: DraggedMass,
    obstacle: [f64; 2],
    radius: f64,
    read_flow: bool,
    seen: Arc<Seen>,
}

/// Whether two scalars of one type are the same bits (value and every derivative lane).
fn same<D: Scalar>(a: D, b: D) -> bool {
    let (mut va, mut vb) = (Vec::new(), Vec::new());
    push_parts(a, &mut va);
    push_parts(b, &mut vb);
    va.len() == vb.len() && va.iter().zip(&vb).all(|(p, q)| p.to_bits() == q.to_bits())
}

/// The value and the derivative lanes of a first-order jet (the value alone otherwise).
fn push_parts<D: Scalar>(v: D, out: &mut Vec<f64>) {
    let any: &dyn std::any::Any = &v;
    if let Some(j) = any.downcast_ref::<ocp_core::autodiff::Jet>() {
        out.push(j.re);
        out.extend_from_slice(&j.eps);
    } else {
        out.push(v.re());
    }
}

impl ConstraintFn for Barrier {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        1
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        let own = self.model.acceleration(x, u);
        let a = match ctx.flow::<D>().filter(|_| self.read_flow) {
            Some(xdot) => {
                let any: &dyn std::any::Any = &xdot[0];
                let counter = if any.is::<f64>() {
                    &self.seen.flow_values
                } else {
                    &self.seen.flow_jets
                };
                counter.fetch_add(1, Ordering::Relaxed);
                if !(same(xdot[2], own[0]) && same(xdot[3], own[1])) {
                    self.seen.mismatches.fetch_add(1, Ordering::Relaxed);
                }
                [xdot[2], xdot[3]]
            }
            None => {
                self.seen.own.fetch_add(1, Ordering::Relaxed);
                own
            }
        };
        let e = [x[0] - self.obstacle[0], x[1] - self.obstacle[1]];
        let dist = (e[0] * e[0] + e[1] * e[1]).sqrt();
        let inv = dist.recip();
        let b = dist - self.radius;
        let bdot = (e[0] * x[2] + e[1] * x[3]) * inv;
        let bddot = (x[2] * x[2] + x[3] * x[3] + e[0] * a[0] + e[1] * a[1] - bdot * bdot) * inv;
        h[0] = bddot + bdot * 2.0 + b * 2.0;
    }
}

/// The mass from rest at the origin to `(4, 0)` past an obstacle just off the straight line.
fn problem(read_flow: bool, seen: Arc<Seen>) -> OcpProblem {
    let model = DraggedMass { drag: 0.3 };
    let mut p = OcpProblem::new(AutoDiff(model));
    p.reference = ReferenceTrajectory::constant(&[4.0, 0.0, 0.0, 0.0], &[0.0, 0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0, 1.0, 0.1, 0.1], &[0.05, 0.05]).unwrap(),
    )
    .unwrap();
    p.add_terminal_cost(
        "final",
        QuadraticTrackingCost::diagonal(&[10.0, 10.0, 1.0, 1.0], &[]).unwrap(),
    )
    .unwrap();
    p.add_soft_constraint(
        "barrier",
        AutoDiff(Barrier {
            model,
            obstacle: [2.0, 0.15],
            radius: 0.5,
            read_flow,
            seen,
        }),
        RelaxedBarrier::new(0.1, 0.05).unwrap(),
    )
    .unwrap();
    p
}

/// The report, the iterate's bits, what the barrier saw, and the path's least clearance
/// `|p - o| - R`.
fn solve(read_flow: bool, hessian: HessianMode) -> (SqpReport, Vec<Vec<u64>>, Arc<Seen>, f64) {
    let seen = Arc::new(Seen::default());
    let settings = SqpSettings {
        hessian,
        max_iterations: 60,
        ..SqpSettings::default().with_horizon(30, 0.1)
    };
    let mut solver = SqpSolver::new(problem(read_flow, seen.clone()), settings).unwrap();
    let report = solver.solve(0.0, &[0.0; 4]).unwrap().clone();
    let bits = solver
        .states()
        .iter()
        .chain(solver.inputs())
        .map(|v| v.iter().map(|x| x.to_bits()).collect())
        .collect();
    let clearance = solver
        .states()
        .iter()
        .map(|x| (x[0] - 2.0).hypot(x[1] - 0.15) - 0.5)
        .fold(f64::INFINITY, f64::min);
    (report, bits, seen, clearance)
}

#[test]
fn a_barrier_reading_the_flow_takes_the_same_iterates_as_one_computing_it() {
    for hessian in [HessianMode::GaussNewton, HessianMode::ExactObjective] {
        let (with, bits_with, seen, clearance) = solve(true, hessian);
        let (without, bits_without, seen_without, _) = solve(false, hessian);
        assert_eq!(with.status, SqpStatus::Converged, "{hessian:?}: {with:?}");
        assert!(with.iterations > 3, "{hessian:?}: a real solve");
        assert_eq!(with.iterations, without.iterations, "{hessian:?}");
        assert_eq!(
            with.objective.to_bits(),
            without.objective.to_bits(),
            "{hessian:?}"
        );
        assert!(
            bits_with == bits_without,
            "{hessian:?}: the iterates differ"
        );
        // The flow was handed over in both kinds of pass and always matched.
        let values = seen.flow_values.load(Ordering::Relaxed);
        let jets = seen.flow_jets.load(Ordering::Relaxed);
        assert!(
            values >= 30 * with.iterations,
            "{hessian:?}: {values} f64 flows"
        );
        assert!(
            jets >= 30 * with.iterations,
            "{hessian:?}: {jets} jet flows"
        );
        assert_eq!(seen.mismatches.load(Ordering::Relaxed), 0, "{hessian:?}");
        // The second-order passes of the exact mode compute it themselves.
        let own = seen.own.load(Ordering::Relaxed);
        if hessian == HessianMode::GaussNewton {
            assert_eq!(own, 0, "the Gauss-Newton solve always had the flow");
        } else {
            assert!(
                own > 0,
                "the exact curvature's passes compute the acceleration"
            );
        }
        assert_eq!(seen_without.flow_values.load(Ordering::Relaxed), 0);
        // The barrier acts: the straight path to the goal crosses the obstacle, the solution
        // keeps clear of it.
        assert!(clearance > 0.0, "{hessian:?}: clearance {clearance}");
    }
}

/// The chain rule's path (dynamics with analytic Jacobians, no jets of their own): the flow is
/// recorded from the first stage's Jacobian, and equals the automatic one's jets.
#[test]
fn analytic_dynamics_hand_over_their_flow_as_jets_of_the_first_stage() {
    let model = DraggedMass { drag: 0.3 };
    let (x, u) = ([0.3, -0.2, 0.7, -0.4], [0.5, 1.5]);
    let ctx = StageContext::at_time(0.2);
    let mut flows = Vec::new();
    for dynamics in [
        Box::new(ByStages(model)) as Box<dyn Dynamics>,
        Box::new(AutoDiff(model)),
    ] {
        let mut out = FlowJacobian::zeros(4, 2);
        let mut buffers = DiscretizationBuffers::new(4, 2);
        let mut scratch = AdScratch::for_sizes(6, 4, 20);
        let mut flow = NodeFlow::new(4, 2);
        discrete_jacobian_recording_flow(
            dynamics.as_ref(),
            Integrator::Rk4,
            &ctx,
            0.1,
            &x,
            &u,
            &mut out,
            &mut buffers,
            &mut scratch,
            &mut flow,
        );
        let jets: Vec<ocp_core::autodiff::Jet> = flow.as_scalars().expect("jets recorded").to_vec();
        let values: Vec<f64> = flow.as_scalars().expect("values too").to_vec();
        assert!(flow.as_scalars::<ocp_core::autodiff::WideJet>().is_none());
        let mut xdot = [0.0; 4];
        model.flow(&ctx, &x, &u, &mut xdot);
        assert_eq!(values, xdot, "the values are the flow's");
        flows.push(jets);
        flow.clear();
        assert!(flow.as_scalars::<f64>().is_none(), "cleared");
    }
    for (a, b) in flows[0].iter().zip(&flows[1]) {
        assert_eq!(a.re.to_bits(), b.re.to_bits());
        for l in 0..6 {
            assert!(
                (a.eps[l] - b.eps[l]).abs() <= 1e-15,
                "{:?} {:?}",
                a.eps,
                b.eps
            );
        }
        assert!(
            a.eps[6..].iter().all(|&e| e == 0.0),
            "lanes past the inputs are zero"
        );
    }
    // Recording values replaces the jets: a jet reader then sees none.
    let mut flow = NodeFlow::new(4, 2);
    flow.set_values(&[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(flow.as_scalars::<f64>(), Some(&[1.0, 2.0, 3.0, 4.0][..]));
    assert!(flow.as_scalars::<ocp_core::autodiff::Jet>().is_none());
}

/// A coupled chain of `nx` states driven by `nu` inputs, for the wide and the chunked passes.
#[derive(Clone)]
struct Chain {
    nx: usize,
    nu: usize,
}

impl DynamicsFn for Chain {
    fn nx(&self) -> usize {
        self.nx
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn flow<D: Scalar>(&self, _ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        for i in 0..self.nx {
            xdot[i] = x[i].sin() * u[i % self.nu] + x[(i + 1) % self.nx] * 0.5;
        }
    }
}

/// Dynamics through the chain rule's path: `Dynamics` implemented by hand, the continuous
/// Jacobians taken from `AutoDiff`'s flow pass, no jets of their own for the step.
struct ByStages<T>(T);

impl<T: DynamicsFn + Clone> Dynamics for ByStages<T> {
    fn nx(&self) -> usize {
        self.0.nx()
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
        AutoDiff(self.0.clone()).flow_jacobian(ctx, x, u, out, scratch)
    }
}

/// Of more inputs than a narrow jet takes: wide jets up to `JACOBIAN_CHUNK_WIDE` (from the
/// automatic pass and from the chain rule alike, equal), the values only beyond.
#[test]
fn wide_passes_hand_over_wide_jets_and_longer_ones_the_values() {
    use ocp_core::autodiff::{Jet, WideJet, JACOBIAN_CHUNK_WIDE};
    for (nx, nu) in [(10, 6), (14, 6), (15, 7)] {
        let n = nx + nu;
        let x: Vec<f64> = (0..nx).map(|i| 0.1 * i as f64 - 0.3).collect();
        let u: Vec<f64> = (0..nu).map(|i| 0.2 * i as f64 + 0.5).collect();
        let ctx = StageContext::at_time(0.0);
        let mut xdot = vec![0.0; nx];
        Chain { nx, nu }.flow(&ctx, &x, &u, &mut xdot);
        let mut recorded = Vec::new();
        for by_stages in [false, true] {
            let dynamics: Box<dyn Dynamics> = if by_stages {
                Box::new(ByStages(Chain { nx, nu }))
            } else {
                Box::new(AutoDiff(Chain { nx, nu }))
            };
            let mut flow = NodeFlow::new(nx, nu);
            discrete_jacobian_recording_flow(
                dynamics.as_ref(),
                Integrator::Rk4,
                &ctx,
                0.05,
                &x,
                &u,
                &mut FlowJacobian::zeros(nx, nu),
                &mut DiscretizationBuffers::new(nx, nu),
                &mut AdScratch::for_sizes(n, nx, 5 * nx),
                &mut flow,
            );
            assert_eq!(flow.as_scalars::<f64>(), Some(&xdot[..]), "{nx} x {nu}");
            assert!(
                flow.as_scalars::<Jet>().is_none(),
                "{nx} x {nu}: no narrow jets"
            );
            let wide = flow.as_scalars::<WideJet>();
            assert_eq!(wide.is_some(), n <= JACOBIAN_CHUNK_WIDE, "{nx} x {nu}");
            if let Some(w) = wide {
                for (j, v) in w.iter().zip(&xdot) {
                    assert_eq!(j.re.to_bits(), v.to_bits());
                    assert!(j.eps[n..].iter().all(|&e| e == 0.0));
                }
                recorded.push(w.to_vec());
            }
        }
        if let [a, b] = &recorded[..] {
            for (p, q) in a.iter().zip(b) {
                for l in 0..n {
                    assert!(
                        (p.eps[l] - q.eps[l]).abs() <= 1e-14,
                        "{nx} x {nu}, lane {l}"
                    );
                }
            }
            // The derivative of xdot_0 = sin(x_0) u_0 + x_1 / 2 along x_0 and x_1.
            assert!((a[0].eps[0] - x[0].cos() * u[0]).abs() < 1e-15);
            assert_eq!(a[0].eps[1], 0.5);
        }
    }
}
