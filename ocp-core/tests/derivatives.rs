//! Every built-in term's derivatives (automatic and analytic) against central differences on
//! random points, and the RK4/Euler sensitivities.

use nalgebra::DMatrix;
use ocp_core::testing::{
    check_constraint, check_cost, check_discrete_hessian, check_discrete_jacobian,
    check_flow_jacobian,
};
use ocp_core::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Cart-pole: x = [p, theta, pdot, thetadot], u = [force]; strongly nonlinear in theta.
struct CartPole;
impl DynamicsFn for CartPole {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let (mc, mp, l, g) = (1.0, 0.3, 0.5, 9.81);
        let (s, c) = (x[1].sin(), x[1].cos());
        let damp = ctx.params.first().copied().unwrap_or(0.0);
        let den = (s * s) * mp + mc;
        let pdd = (u[0] + s * mp * (x[3] * x[3] * l + c * g) - x[2] * damp) / den;
        let tdd =
            (-(u[0] * c) - c * s * (x[3] * x[3] * (mp * l)) - s * ((mc + mp) * g)) / (den * l);
        xdot[0] = x[2];
        xdot[1] = x[3];
        xdot[2] = pdd;
        xdot[3] = tdd;
    }
}

/// A distance constraint `|p - o| - r >= 0` of a unicycle to an obstacle, plus a product term
/// that depends on the input, so the Hessian has every block.
struct Clearance;
impl ConstraintFn for Clearance {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        2
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        let (ox, oy, r) = (ctx.params[0], ctx.params[1], ctx.params[2]);
        let dx = x[0] - ox;
        let dy = x[1] - oy;
        h[0] = (dx * dx + dy * dy).sqrt() - r;
        h[1] = u[0] * x[2].cos() * u[1] + x[0].exp() * 0.1;
    }
}

/// A constraint coupling every one of `NX + NU` variables nonlinearly, for Hessians that span
/// several chunks of directions with a partial last one (every block kind: diagonal and
/// off-diagonal, whole and partial).
struct Coupled<const NX: usize, const NU: usize>;
impl<const NX: usize, const NU: usize> ConstraintFn for Coupled<NX, NU> {
    fn nx(&self) -> usize {
        NX
    }
    fn nu(&self) -> usize {
        NU
    }
    fn nh(&self) -> usize {
        2
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        let z: Vec<D> = x.iter().chain(u).copied().collect();
        let mut a = D::from(0.0);
        let mut b = D::from(1.0);
        for (i, zi) in z.iter().enumerate() {
            let next = z[(i + 3) % z.len()];
            a += (*zi * next * (0.3 + 0.1 * i as f64)).sin();
            b *= (*zi * 0.2).exp() + next * next * 0.05;
        }
        h[0] = a;
        h[1] = b.ln() + z[0] / (z[z.len() - 1] * z[z.len() - 1] + 1.5);
    }
}

struct Smooth;
impl CostFn for Smooth {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn cost<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D]) -> D {
        x[0].sin() * x[1] * x[1] + (u[0] * u[1]).cosh() + (x[2] - u[0]).powi(4)
    }
}

fn random_vec(rng: &mut StdRng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

const TOL: f64 = 1e-6;

#[test]
fn autodiff_flow_jacobian_matches_finite_differences() {
    let mut rng = StdRng::seed_from_u64(10);
    let d = AutoDiff(CartPole);
    let params = [0.3];
    let ctx = StageContext {
        params: &params,
        ..StageContext::at_time(0.2)
    };
    for _ in 0..20 {
        let x = random_vec(&mut rng, 4, 3.0);
        let u = random_vec(&mut rng, 1, 10.0);
        let c = check_flow_jacobian(&d, &ctx, &x, &u);
        assert!(c.passed(TOL), "{c:?}");
    }
}

/// Hides `AutoDiff`'s direct step Jacobian, so `discrete_jacobian` takes the chain rule through
/// the stages (the path of dynamics with hand-written continuous Jacobians).
struct ChainRuleOnly(AutoDiff<CartPole>);
impl Dynamics for ChainRuleOnly {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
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
        self.0.flow_jacobian(ctx, x, u, out, scratch)
    }
}

#[test]
fn rk4_and_euler_sensitivities_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(11);
    let direct = AutoDiff(CartPole);
    let chain = ChainRuleOnly(AutoDiff(CartPole));
    let ctx = StageContext::at_time(0.0);
    for integrator in [Integrator::Rk4, Integrator::Euler] {
        for _ in 0..20 {
            let x = random_vec(&mut rng, 4, 3.0);
            let u = random_vec(&mut rng, 1, 10.0);
            for (path, d) in [("direct", &direct as &dyn Dynamics), ("chain rule", &chain)] {
                let c = check_discrete_jacobian(d, integrator, &ctx, 0.05, &x, &u);
                assert!(c.passed(TOL), "{integrator:?} {path}: {c:?}");
            }
        }
    }
}

#[test]
fn discrete_lagrangian_hessian_matches_finite_differences() {
    let mut rng = StdRng::seed_from_u64(12);
    let d = AutoDiff(CartPole);
    let ctx = StageContext::at_time(0.0);
    for integrator in [Integrator::Rk4, Integrator::Euler] {
        for _ in 0..10 {
            let x = random_vec(&mut rng, 4, 3.0);
            let u = random_vec(&mut rng, 1, 10.0);
            let lambda = random_vec(&mut rng, 4, 2.0);
            let c = check_discrete_hessian(&d, integrator, &ctx, 0.05, &x, &u, &lambda)
                .expect("AutoDiff gives curvature");
            assert!(c.passed(1e-5), "{integrator:?}: {c:?}");
        }
    }
}

/// A finite-difference check that can fail: a wrong analytic Jacobian is caught.
struct WrongJacobian;
impl Dynamics for WrongJacobian {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow(&self, _: &StageContext, x: &[f64], u: &[f64], xdot: &mut [f64]) {
        xdot[0] = x[0] * x[0] + u[0];
    }
    fn flow_jacobian(
        &self,
        ctx: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut FlowJacobian,
        _: &mut AdScratch,
    ) {
        self.flow(ctx, x, u, out.f.as_mut_slice());
        out.dfdx[(0, 0)] = x[0]; // should be 2 x
        out.dfdu[(0, 0)] = 1.0;
    }
}

#[test]
fn a_wrong_jacobian_fails_the_check() {
    let c = check_flow_jacobian(&WrongJacobian, &StageContext::at_time(0.0), &[1.5], &[0.0]);
    assert!(!c.passed(1e-3), "{c:?}");
    assert!(c.worst.contains("df/d[x;u][0,0]"));
}

#[test]
fn autodiff_cost_gradient_and_hessian_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(13);
    let cost = AutoDiff(Smooth);
    let ctx = StageContext::at_time(0.0);
    for _ in 0..20 {
        let x = random_vec(&mut rng, 3, 1.5);
        let u = random_vec(&mut rng, 2, 1.5);
        let c = check_cost(&cost, &ctx, &x, &u);
        assert!(c.passed(TOL), "{c:?}");
    }
}

#[test]
fn quadratic_tracking_cost_derivatives_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(14);
    let m = DMatrix::from_fn(3, 3, |_, _| rng.random_range(-1.0..1.0));
    let q = &m * m.transpose();
    let cost = QuadraticTrackingCost::new(q, DMatrix::from_diagonal_element(2, 2, 0.3)).unwrap();
    let (xr, ur) = (random_vec(&mut rng, 3, 1.0), random_vec(&mut rng, 2, 1.0));
    let ctx = StageContext {
        x_ref: &xr,
        u_ref: &ur,
        ..StageContext::at_time(0.0)
    };
    for _ in 0..10 {
        let x = random_vec(&mut rng, 3, 2.0);
        let u = random_vec(&mut rng, 2, 2.0);
        let c = check_cost(&cost, &ctx, &x, &u);
        assert!(c.passed(TOL), "{c:?}");
    }
    // terminal form
    let term = QuadraticTrackingCost::terminal(DMatrix::identity(3, 3)).unwrap();
    let c = check_cost(&term, &ctx, &[0.1, 0.2, 0.3], &[]);
    assert!(c.passed(TOL), "{c:?}");
}

#[test]
fn constraint_jacobians_and_weighted_hessians_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(15);
    let params = [0.7, -0.4, 0.5];
    let ctx = StageContext {
        params: &params,
        ..StageContext::at_time(0.0)
    };
    let clearance = AutoDiff(Clearance);
    let boxed = BoxConstraint::new(
        3,
        2,
        &[
            (BoundTarget::State(1), -1.0, 2.0),
            (BoundTarget::Input(1), f64::NEG_INFINITY, 3.0),
        ],
    )
    .unwrap();
    for _ in 0..20 {
        let x = random_vec(&mut rng, 3, 2.0);
        let u = random_vec(&mut rng, 2, 2.0);
        let w = random_vec(&mut rng, 2, 1.0);
        let c = check_constraint(&clearance, &ctx, &x, &u, &w);
        assert!(c.passed(TOL), "{c:?}");
        let w3 = random_vec(&mut rng, 3, 1.0);
        let c = check_constraint(&boxed, &ctx, &x, &u, &w3);
        assert!(c.passed(TOL), "{c:?}");
    }
}

/// Weighted Hessians over several chunks of directions (7, 13 and 20 variables with chunks of
/// `HESSIAN_CHUNK`), against differences of the Jacobian.
#[test]
fn weighted_hessians_across_chunks_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(21);
    let ctx = StageContext::at_time(0.0);
    fn check<const NX: usize, const NU: usize>(rng: &mut StdRng, ctx: &StageContext) {
        let term = AutoDiff(Coupled::<NX, NU>);
        for _ in 0..5 {
            let x = random_vec(rng, NX, 1.0);
            let u = random_vec(rng, NU, 1.0);
            let w = random_vec(rng, 2, 1.0);
            let c = check_constraint(&term, ctx, &x, &u, &w);
            assert!(c.passed(TOL), "{NX} + {NU}: {c:?}");
        }
    }
    check::<4, 3>(&mut rng, &ctx);
    check::<9, 4>(&mut rng, &ctx);
    check::<12, 8>(&mut rng, &ctx);
    check::<14, 16>(&mut rng, &ctx);
}

/// The passes of `Constraint::weighted_hessian_pass` (the Hessian's blocks), run in any order
/// (here backwards, over stale contents), write bitwise what `weighted_hessian` writes in one
/// call, with one pass or several (terminal nodes: no inputs), and a pass count of 1 without
/// variables' blocks to split.
#[test]
fn weighted_hessian_passes_in_any_order_are_the_whole_hessian() {
    let mut rng = StdRng::seed_from_u64(33);
    let ctx = StageContext::at_time(0.0);
    fn check<const NX: usize, const NU: usize>(rng: &mut StdRng, ctx: &StageContext, nu: usize) {
        let term = AutoDiff(Coupled::<NX, NU>);
        let x = random_vec(rng, NX, 1.0);
        let u = random_vec(rng, nu, 1.0);
        let w = random_vec(rng, 2, 1.0);
        let mut scratch = AdScratch::for_sizes(NX + NU, 2, 0);
        let mut whole = HessianBlock::zeros(NX, nu);
        assert!(term.weighted_hessian(ctx, &x, &u, &w, &mut whole, &mut scratch));
        let passes = term.hessian_passes(NX + nu);
        let nc = (NX + nu).div_ceil(6);
        assert_eq!(passes, nc * (nc + 1) / 2, "{NX} + {nu}");
        let mut split = HessianBlock::zeros(NX, nu);
        for m in [&mut split.dfdxx, &mut split.dfdux, &mut split.dfduu] {
            m.fill(f64::NAN);
        }
        for pass in (0..passes).rev() {
            assert!(term.weighted_hessian_pass(pass, ctx, &x, &u, &w, &mut split, &mut scratch));
        }
        for (a, b) in [
            (&whole.dfdxx, &split.dfdxx),
            (&whole.dfdux, &split.dfdux),
            (&whole.dfduu, &split.dfduu),
        ] {
            assert!(
                linalg::same_bits(a.as_slice(), b.as_slice()),
                "{NX} + {nu}: {a} against {b}"
            );
        }
    }
    check::<4, 1>(&mut rng, &ctx, 1);
    check::<8, 4>(&mut rng, &ctx, 4);
    check::<8, 4>(&mut rng, &ctx, 0);
    check::<9, 4>(&mut rng, &ctx, 4);
    check::<14, 16>(&mut rng, &ctx, 16);
}

/// Jacobians of more than `JACOBIAN_CHUNK` inputs (one wide pass up to
/// `JACOBIAN_CHUNK_WIDE`, several beyond) are bitwise those of passes of `JACOBIAN_CHUNK`
/// directions, computed here by hand: each lane's derivative comes from the same operations.
#[test]
fn wide_jacobians_are_bitwise_the_narrow_passes() {
    use ocp_core::autodiff::{Jet, JACOBIAN_CHUNK, JACOBIAN_CHUNK_WIDE};
    let mut rng = StdRng::seed_from_u64(29);
    let ctx = StageContext::at_time(0.0);
    fn check<const NX: usize, const NU: usize>(rng: &mut StdRng, ctx: &StageContext) {
        let term = AutoDiff(Coupled::<NX, NU>);
        let x = random_vec(rng, NX, 1.0);
        let u = random_vec(rng, NU, 1.0);
        let n = NX + NU;
        let mut lin = ConstraintApprox::zeros(2, NX, NU);
        term.linear_approximation(ctx, &x, &u, &mut lin, &mut AdScratch::default());
        for start in (0..n).step_by(JACOBIAN_CHUNK) {
            let seed = |i: usize, v: f64| {
                let j = Jet::from(v);
                if (start..start + JACOBIAN_CHUNK).contains(&i) {
                    j.derivative(i - start)
                } else {
                    j
                }
            };
            let xs: Vec<Jet> = x.iter().enumerate().map(|(i, &v)| seed(i, v)).collect();
            let us: Vec<Jet> = u
                .iter()
                .enumerate()
                .map(|(i, &v)| seed(NX + i, v))
                .collect();
            let mut h = [Jet::from(0.0); 2];
            Coupled::<NX, NU>.constraint(ctx, &xs, &us, &mut h);
            for (i, hi) in h.iter().enumerate() {
                assert_eq!(hi.re.to_bits(), lin.h[i].to_bits());
                for a in start..(start + JACOBIAN_CHUNK).min(n) {
                    let got = if a < NX {
                        lin.dhdx[(i, a)]
                    } else {
                        lin.dhdu[(i, a - NX)]
                    };
                    assert_eq!(
                        got.to_bits(),
                        hi.eps[a - start].to_bits(),
                        "{NX} + {NU}: row {i}, column {a}"
                    );
                }
            }
        }
    }
    const { assert!(JACOBIAN_CHUNK_WIDE > JACOBIAN_CHUNK) };
    check::<10, 8>(&mut rng, &ctx);
    check::<12, 8>(&mut rng, &ctx);
    check::<14, 16>(&mut rng, &ctx);
    check::<30, 15>(&mut rng, &ctx);
}

#[test]
fn soft_constraint_gradient_and_exact_hessian_match_finite_differences() {
    // The penalised constraint as a cost: sum_i P(h_i). Its exact Hessian (Curvature::Exact)
    // must match differences of its gradient; its Gauss-Newton Hessian must be PSD.
    let mut rng = StdRng::seed_from_u64(16);
    let params = [0.7, -0.4, 0.5];
    let penalties: Vec<Box<dyn Fn() -> SoftConstraint>> = vec![
        Box::new(|| {
            SoftConstraint::new(AutoDiff(Clearance), RelaxedBarrier::new(0.8, 0.05).unwrap())
        }),
        Box::new(|| SoftConstraint::new(AutoDiff(Clearance), SquaredHinge::new(3.0).unwrap())),
        Box::new(|| SoftConstraint::new(AutoDiff(Clearance), QuadraticPenalty::new(2.0).unwrap())),
    ];
    struct AsCost(SoftConstraint);
    impl Cost for AsCost {
        fn nx(&self) -> usize {
            3
        }
        fn nu(&self) -> usize {
            2
        }
        fn value(&self, ctx: &StageContext, x: &[f64], u: &[f64], scratch: &mut AdScratch) -> f64 {
            let mut h = [0.0; 2];
            self.0.value(ctx, x, u, &mut h, scratch)
        }
        fn quadratic_approximation(
            &self,
            ctx: &StageContext,
            x: &[f64],
            u: &[f64],
            out: &mut CostApprox,
            scratch: &mut AdScratch,
        ) {
            let mut buf = self.0.buffers(3, 2);
            self.0
                .quadratic_approximation(ctx, x, u, Curvature::Exact, &mut buf, out, scratch);
        }
    }
    let ctx = StageContext {
        params: &params,
        ..StageContext::at_time(0.0)
    };
    let mut curved = 0;
    for make in &penalties {
        let cost = AsCost(make());
        for _ in 0..20 {
            // Stay away from h = 0 for the hinge's kink and from h = eps: both are fine, but
            // differences straddling a C^1 kink are not exact.
            let x = random_vec(&mut rng, 3, 2.0);
            let u = random_vec(&mut rng, 2, 2.0);
            let mut h = [0.0; 2];
            AutoDiff(Clearance).value(&ctx, &x, &u, &mut h, &mut AdScratch::default());
            if h.iter().any(|v| v.abs() < 1e-3 || (v - 0.05).abs() < 1e-3) {
                continue;
            }
            let c = check_cost(&cost, &ctx, &x, &u);
            assert!(c.passed(1e-5), "{c:?}");
            // The Gauss-Newton Hessian `sum P''(h) g g'` is positive semi-definite (the
            // penalties are convex: P'' >= 0).
            let sc = make();
            let mut buf = sc.buffers(3, 2);
            let mut gn = CostApprox::zeros(3, 2);
            sc.quadratic_approximation(
                &ctx,
                &x,
                &u,
                Curvature::GaussNewton,
                &mut buf,
                &mut gn,
                &mut AdScratch::default(),
            );
            let mut h = DMatrix::zeros(5, 5);
            h.view_mut((0, 0), (3, 3)).copy_from(&gn.dfdxx);
            h.view_mut((3, 0), (2, 3)).copy_from(&gn.dfdux);
            h.view_mut((0, 3), (3, 2)).copy_from(&gn.dfdux.transpose());
            h.view_mut((3, 3), (2, 2)).copy_from(&gn.dfduu);
            let scale = h.amax().max(1.0);
            assert!(scale.is_finite(), "{h}");
            if h.amax() > 0.0 {
                curved += 1;
            }
            let least = h.symmetric_eigenvalues().min();
            assert!(
                least >= -1e-12 * scale,
                "Gauss-Newton Hessian not PSD: {least}"
            );
        }
    }
    // (The hinge has no curvature where both rows hold; the check must have met curvature.)
    assert!(
        curved > 20,
        "only {curved} samples with a Gauss-Newton curvature"
    );
}

/// A constraint with only the required methods and second derivatives: no single-entry rows,
/// no gradient rows, so a penalty takes its general path (the Jacobians' rows gathered).
struct Plain<C>(C);
impl<C: Constraint> Constraint for Plain<C> {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn nh(&self) -> usize {
        self.0.nh()
    }
    fn value(&self, c: &StageContext, x: &[f64], u: &[f64], h: &mut [f64], s: &mut AdScratch) {
        self.0.value(c, x, u, h, s)
    }
    fn linear_approximation(
        &self,
        c: &StageContext,
        x: &[f64],
        u: &[f64],
        out: &mut ConstraintApprox,
        s: &mut AdScratch,
    ) {
        self.0.linear_approximation(c, x, u, out, s)
    }
    fn weighted_hessian(
        &self,
        c: &StageContext,
        x: &[f64],
        u: &[f64],
        w: &[f64],
        out: &mut HessianBlock,
        s: &mut AdScratch,
    ) -> bool {
        self.0.weighted_hessian(c, x, u, w, out, s)
    }
}

/// A term with its exact curvature switched off contributes in the exact mode exactly what it
/// contributes in the Gauss-Newton mode; switched on, its curvature changes the Hessian.
#[test]
fn a_term_without_exact_curvature_is_gauss_newton_in_the_exact_mode() {
    let mut rng = StdRng::seed_from_u64(23);
    let params = [0.7, -0.4, 0.5];
    let ctx = StageContext {
        params: &params,
        ..StageContext::at_time(0.0)
    };
    let bits = |a: &CostApprox| {
        [
            a.dfdxx.as_slice(),
            a.dfdux.as_slice(),
            a.dfduu.as_slice(),
            a.dfdx.as_slice(),
            a.dfdu.as_slice(),
            &[a.value],
        ]
        .concat()
        .iter()
        .map(|v| v.to_bits())
        .collect::<Vec<_>>()
    };
    let on = SoftConstraint::new(AutoDiff(Clearance), RelaxedBarrier::new(0.8, 0.05).unwrap());
    assert!(on.exact_curvature());
    let off = SoftConstraint::new(AutoDiff(Clearance), RelaxedBarrier::new(0.8, 0.05).unwrap())
        .with_exact_curvature(false);
    let mut differs = 0;
    for _ in 0..20 {
        let x = random_vec(&mut rng, 3, 2.0);
        let u = random_vec(&mut rng, 2, 2.0);
        let run = |soft: &SoftConstraint, curvature| {
            let mut buf = soft.buffers(3, 2);
            let mut out = CostApprox::zeros(3, 2);
            let mut scratch = AdScratch::default();
            soft.quadratic_approximation(&ctx, &x, &u, curvature, &mut buf, &mut out, &mut scratch);
            out
        };
        let gauss_newton = run(&on, Curvature::GaussNewton);
        assert_eq!(bits(&run(&off, Curvature::Exact)), bits(&gauss_newton));
        assert_eq!(
            bits(&run(&off, Curvature::GaussNewton)),
            bits(&gauss_newton)
        );
        let exact = run(&on, Curvature::Exact);
        if (&exact.dfdxx - &gauss_newton.dfdxx).abs().max() > 1e-9 {
            differs += 1;
        }
    }
    assert!(
        differs >= 15,
        "the exact curvature changed only {differs} of 20 Hessians"
    );
}

/// A box penalised through the single-entry path (`Constraint::single_entry_rows`) gives
/// bitwise what the general path (its Jacobian, rank-one updates) gives: value, gradient and
/// every Hessian block, at stage and terminal nodes, in both curvature modes, with two rows on
/// one entry and one-sided bounds (the general path's derivatives are checked against
/// differences above).
#[test]
fn a_box_penalty_takes_the_single_entry_path_with_the_general_paths_result() {
    let bounds = [
        (BoundTarget::State(1), -0.5, 0.5),
        (BoundTarget::Input(0), 0.0, 2.0),
        (BoundTarget::State(1), -0.2, f64::INFINITY),
        (BoundTarget::Input(1), -1.0, 1.0),
        (BoundTarget::State(2), f64::NEG_INFINITY, 0.3),
    ];
    let make = || BoxConstraint::new(3, 2, &bounds).unwrap();
    assert!(make().single_entry_rows().is_some());
    let fast = SoftConstraint::new(make(), RelaxedBarrier::new(0.1, 0.05).unwrap());
    let slow = SoftConstraint::new(Plain(make()), RelaxedBarrier::new(0.1, 0.05).unwrap());
    let ctx = StageContext::at_time(0.0);
    let mut rng = StdRng::seed_from_u64(23);
    for trial in 0..40 {
        let x = random_vec(&mut rng, 3, 1.0);
        let u = if trial % 4 == 3 {
            Vec::new() // the terminal node
        } else {
            random_vec(&mut rng, 2, 1.5)
        };
        for curvature in [Curvature::GaussNewton, Curvature::Exact] {
            let (mut a, mut b) = (CostApprox::zeros(3, u.len()), CostApprox::zeros(3, u.len()));
            let (mut ba, mut bb) = (fast.buffers(3, u.len()), slow.buffers(3, u.len()));
            let mut scratch = AdScratch::default();
            fast.add_quadratic_approximation(
                &ctx,
                &x,
                &u,
                curvature,
                0.7,
                &mut ba,
                &mut a,
                &mut scratch,
            );
            slow.add_quadratic_approximation(
                &ctx,
                &x,
                &u,
                curvature,
                0.7,
                &mut bb,
                &mut b,
                &mut scratch,
            );
            let bits = |m: &CostApprox| -> Vec<u64> {
                std::iter::once(m.value)
                    .chain(m.dfdx.iter().copied())
                    .chain(m.dfdu.iter().copied())
                    .chain(m.dfdxx.iter().copied())
                    .chain(m.dfdux.iter().copied())
                    .chain(m.dfduu.iter().copied())
                    .map(f64::to_bits)
                    .collect()
            };
            assert_eq!(bits(&a), bits(&b), "trial {trial}, {curvature:?}");
            assert_eq!(ba.lin.h, bb.lin.h, "values");
            assert_eq!(ba.weights, bb.weights, "weights");
        }
    }
}

/// Rows whose gradients are dense, sparse or in between depending on the point: each row is a
/// weighted sum of squares over its own subset of `z = [x; u]`, so an entry of `z` that is
/// exactly zero zeroes that row's gradient entry.
struct VaryingSparsity {
    nx: usize,
    nu: usize,
}
impl ConstraintFn for VaryingSparsity {
    fn nx(&self) -> usize {
        self.nx
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn nh(&self) -> usize {
        4
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        let z: Vec<D> = x.iter().chain(u).copied().collect();
        let pick = |row: usize, j: usize| match row {
            0 => true,                   // every entry
            1 => j < 2,                  // two states
            2 => j % 2 == 1,             // every other entry
            _ => j == 3 || j >= self.nx, // one state and the inputs
        };
        for (row, hr) in h.iter_mut().enumerate() {
            let mut v = D::from(0.4 + 0.3 * row as f64);
            for (j, &zj) in z.iter().enumerate() {
                if pick(row, j) {
                    v -= zj * zj * (0.2 + 0.1 * ((row + j) % 3) as f64);
                }
            }
            *hr = v;
        }
    }
}

/// The Gauss-Newton accumulation is, bit for bit, the plain sum over the rows in order of
/// `P'(h_i) g_i` and `(P''(h_i) g_ia) g_ib` into a sum that starts at zero, whatever the rows'
/// sparsity (it changes from call to call here, so the columns' skips of zero entries vary;
/// with and without inputs, with buffers reused), for a fixed-size kernel with an odd state
/// count (two-column tiles and a single last column) and for the general one, and whether the
/// rows come from the constraint ([`Constraint::gradient_rows`]) or are gathered from its
/// Jacobians.
#[test]
fn gauss_newton_accumulation_is_the_plain_sum_of_the_rows_outer_products() {
    let penalty = || RelaxedBarrier::new(0.1, 0.05).unwrap();
    // 5 + 3 takes the fixed-size dense kernel, 18 + 9 the general one.
    for (nx, nu) in [(5, 3), (18, 9)] {
        let f = || VaryingSparsity { nx, nu };
        for soft in [
            SoftConstraint::new(AutoDiff(f()), penalty()),
            SoftConstraint::new(Plain(AutoDiff(f())), penalty()),
        ] {
            check_gauss_newton_sums(&soft, nx, nu);
        }
    }
}

fn check_gauss_newton_sums(soft: &SoftConstraint, nx: usize, nu_full: usize) {
    let ctx = StageContext::at_time(0.0);
    let mut rng = StdRng::seed_from_u64(5);
    for nu in [nu_full, 0] {
        let mut buf = soft.buffers(nx, nu);
        let mut scratch = AdScratch::default();
        let mut lin = ConstraintApprox::zeros(4, nx, nu);
        for trial in 0..60 {
            let mut z = random_vec(&mut rng, nx + nu, 1.0);
            for zj in z.iter_mut() {
                if rng.random::<f64>() < 0.4 {
                    *zj = 0.0;
                }
            }
            let (x, u) = z.split_at(nx);
            let scale = 0.3;
            let mut out = CostApprox::zeros(nx, nu);
            soft.add_quadratic_approximation(
                &ctx,
                x,
                u,
                Curvature::GaussNewton,
                scale,
                &mut buf,
                &mut out,
                &mut scratch,
            );
            // The reference: every product, zeros included, row after row; `hess[(a, b)]`
            // sums `(P'' g_a) g_b`, which the solver's column-major blocks hold at `(b, a)`.
            soft.constraint()
                .linear_approximation(&ctx, x, u, &mut lin, &mut scratch);
            let n = nx + nu;
            let mut value = 0.0;
            let mut grad = vec![0.0; n];
            let mut hess = DMatrix::<f64>::zeros(n, n);
            for i in 0..4 {
                let p = soft.penalty().evaluate(lin.h[i]);
                value += scale * p.value;
                let (d1, d2) = (scale * p.d1, scale * p.d2);
                let g: Vec<f64> = (0..n)
                    .map(|a| {
                        if a < nx {
                            lin.dhdx[(i, a)]
                        } else {
                            lin.dhdu[(i, a - nx)]
                        }
                    })
                    .collect();
                for a in 0..n {
                    grad[a] += d1 * g[a];
                    let s = d2 * g[a];
                    if s != 0.0 {
                        for b in 0..n {
                            hess[(a, b)] += s * g[b];
                        }
                    }
                }
            }
            let bits = |v: f64| v.to_bits();
            assert_eq!(
                bits(out.value),
                bits(value),
                "trial {trial}, nu {nu}: value"
            );
            for a in 0..nx {
                assert_eq!(bits(out.dfdx[a]), bits(grad[a]), "trial {trial}: dfdx[{a}]");
                for b in 0..nx {
                    let (got, want) = (out.dfdxx[(a, b)], hess[(b, a)]);
                    assert_eq!(bits(got), bits(want), "trial {trial}: dfdxx[({a}, {b})]");
                }
            }
            for a in 0..nu {
                assert_eq!(
                    bits(out.dfdu[a]),
                    bits(grad[nx + a]),
                    "trial {trial}: dfdu[{a}]"
                );
                for b in 0..nx {
                    let (got, want) = (out.dfdux[(a, b)], hess[(b, nx + a)]);
                    assert_eq!(bits(got), bits(want), "trial {trial}: dfdux[({a}, {b})]");
                }
                for b in 0..nu {
                    let (got, want) = (out.dfduu[(a, b)], hess[(nx + b, nx + a)]);
                    assert_eq!(bits(got), bits(want), "trial {trial}: dfduu[({a}, {b})]");
                }
            }
        }
    }
}

/// `AutoDiff`'s gradient rows are its Jacobians' rows, bit for bit, in one pass of directions
/// and across several (7, 13 and 20 variables), with and without inputs.
#[test]
fn gradient_rows_are_the_jacobians_rows() {
    let mut rng = StdRng::seed_from_u64(8);
    let ctx = StageContext::at_time(0.0);
    fn check<const NX: usize, const NU: usize>(rng: &mut StdRng, ctx: &StageContext) {
        let term = AutoDiff(Coupled::<NX, NU>);
        let mut scratch = AdScratch::default();
        for nu in [NU, 0] {
            let x = random_vec(rng, NX, 1.0);
            let u = random_vec(rng, nu, 1.0);
            let n = NX + nu;
            let mut lin = ConstraintApprox::zeros(2, NX, nu);
            term.linear_approximation(ctx, &x, &u, &mut lin, &mut scratch);
            let mut h = vec![0.0; 2];
            let mut rows = vec![f64::NAN; 2 * n];
            assert!(term.gradient_rows(ctx, &x, &u, &mut h, &mut rows, &mut scratch));
            for i in 0..2 {
                assert_eq!(h[i].to_bits(), lin.h[i].to_bits(), "{NX} + {nu}: h[{i}]");
                for a in 0..n {
                    let want = if a < NX {
                        lin.dhdx[(i, a)]
                    } else {
                        lin.dhdu[(i, a - NX)]
                    };
                    assert_eq!(
                        rows[i * n + a].to_bits(),
                        want.to_bits(),
                        "{NX} + {nu}: ({i}, {a})"
                    );
                }
            }
        }
    }
    check::<4, 3>(&mut rng, &ctx);
    check::<9, 4>(&mut rng, &ctx);
    check::<12, 8>(&mut rng, &ctx);
}

/// [`Clearance`] with state-dependent row scales (`Constraint::frozen_row_scales`): weights
/// that depend on where the rows are evaluated.
struct ScaledClearance;
impl ConstraintFn for ScaledClearance {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        2
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        Clearance.constraint(ctx, x, u, h)
    }
    fn frozen_row_scales(&self, _: &StageContext, x: &[f64], u: &[f64], s: &mut [f64]) -> bool {
        s[0] = 1.0 + 0.5 * x[0] * x[0];
        s[1] = 2.0 + (x[1] + u[0]).sin();
        true
    }
}

#[test]
fn frozen_row_scales_are_constants_of_the_linearisation() {
    // Linearised at z0 = (x0, u0), a penalised constraint with row scales s(z) describes
    // F(z) = sum_i P(s_i(z0) h_i(z)): its gradient and exact Hessian must be those of F (the
    // scales held constant), `value_at_frozen_scales` must evaluate F, `value` the term with
    // scales where it is evaluated, and frozen buffers must keep s(z0) at other points.
    let params = [0.7, -0.4, 0.5];
    let ctx = StageContext {
        params: &params,
        ..StageContext::at_time(0.0)
    };
    let sc = SoftConstraint::new(
        AutoDiff(ScaledClearance),
        RelaxedBarrier::new(0.8, 0.05).unwrap(),
    );
    let mut rng = StdRng::seed_from_u64(23);
    let mut scratch = AdScratch::default();
    for _ in 0..10 {
        let z0 = random_vec(&mut rng, 5, 1.5);
        let (x0, u0) = z0.split_at(3);
        let mut buf = sc.buffers(3, 2);
        let mut out = CostApprox::zeros(3, 2);
        sc.quadratic_approximation(
            &ctx,
            x0,
            u0,
            Curvature::Exact,
            &mut buf,
            &mut out,
            &mut scratch,
        );
        let mut s0 = [0.0; 2];
        ScaledClearance.frozen_row_scales(&ctx, x0, u0, &mut s0);
        // F by hand: the plain rows, scaled by s(z0), penalised.
        let barrier = RelaxedBarrier::new(0.8, 0.05).unwrap();
        let f = |z: &[f64]| {
            let mut h = [0.0; 2];
            AutoDiff(Clearance).value(&ctx, &z[..3], &z[3..], &mut h, &mut AdScratch::default());
            let hs = [s0[0] * h[0], s0[1] * h[1]];
            let mut p = [0.0; 2];
            barrier.values(&hs, &mut p);
            p[0] + p[1]
        };
        assert!((out.value - f(&z0)).abs() <= 1e-12 * f(&z0).abs().max(1.0));
        // The gradient and the exact Hessian against central differences of F (the Hessian's
        // from differences of the frozen linearisation's gradient).
        let grad = |z: &[f64], b: &mut SoftConstraintBuffers| {
            let mut o = CostApprox::zeros(3, 2);
            sc.quadratic_approximation(
                &ctx,
                &z[..3],
                &z[3..],
                Curvature::Exact,
                b,
                &mut o,
                &mut AdScratch::default(),
            );
            let mut g = o.dfdx.as_slice().to_vec();
            g.extend_from_slice(o.dfdu.as_slice());
            g
        };
        // From here on the buffers keep s(z0) wherever they are used.
        sc.refresh_row_scales(&ctx, x0, u0, &mut buf);
        let g0: Vec<f64> = out.dfdx.iter().chain(out.dfdu.iter()).copied().collect();
        let mut hess = DMatrix::zeros(5, 5);
        hess.view_mut((0, 0), (3, 3)).copy_from(&out.dfdxx);
        hess.view_mut((3, 0), (2, 3)).copy_from(&out.dfdux);
        hess.view_mut((0, 3), (3, 2))
            .copy_from(&out.dfdux.transpose());
        hess.view_mut((3, 3), (2, 2)).copy_from(&out.dfduu);
        for a in 0..5 {
            let step = 1e-6 * (1.0 + z0[a].abs());
            let (mut zp, mut zm) = (z0.clone(), z0.clone());
            zp[a] += step;
            zm[a] -= step;
            let fd = (f(&zp) - f(&zm)) / (2.0 * step);
            assert!(
                (g0[a] - fd).abs() <= 1e-5 * (1.0 + fd.abs()),
                "d/dz{a}: {} vs {fd}",
                g0[a]
            );
            let (gp, gm) = (grad(&zp, &mut buf), grad(&zm, &mut buf));
            for b in 0..5 {
                let fd2 = (gp[b] - gm[b]) / (2.0 * step);
                assert!(
                    (hess[(b, a)] - fd2).abs() <= 1e-4 * (1.0 + fd2.abs()),
                    "d2/dz{b}dz{a}: {} vs {fd2}",
                    hess[(b, a)]
                );
            }
        }
        // Elsewhere: the frozen value is F, the plain value uses the scales found there.
        let z1 = random_vec(&mut rng, 5, 1.5);
        let mut h = [0.0; 2];
        let frozen =
            sc.value_at_frozen_scales(&ctx, &z1[..3], &z1[3..], &mut h, &buf, &mut scratch);
        assert!((frozen - f(&z1)).abs() <= 1e-12 * f(&z1).abs().max(1.0));
        let fresh = sc.value(&ctx, &z1[..3], &z1[3..], &mut h, &mut scratch);
        let mut s1 = [0.0; 2];
        ScaledClearance.frozen_row_scales(&ctx, &z1[..3], &z1[3..], &mut s1);
        let mut plain = [0.0; 2];
        AutoDiff(Clearance).value(&ctx, &z1[..3], &z1[3..], &mut plain, &mut scratch);
        assert_eq!(h, [s1[0] * plain[0], s1[1] * plain[1]]);
        assert!(
            (fresh - frozen).abs() > 1e-6,
            "the scales differ between z0 and z1"
        );
    }
}

/// A constraint passed through with row scales `1.5 + 0.3 i + x0^2`: without gradient rows
/// (its penalty gathers its Jacobians' rows) and, unless `general`, with the wrapped box's
/// single-entry rows.
struct WithScales<C> {
    inner: C,
    general: bool,
}
impl<C: Constraint> Constraint for WithScales<C> {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn nh(&self) -> usize {
        self.inner.nh()
    }
    fn value(&self, c: &StageContext, x: &[f64], u: &[f64], h: &mut [f64], s: &mut AdScratch) {
        self.inner.value(c, x, u, h, s)
    }
    fn linear_approximation(
        &self,
        c: &StageContext,
        x: &[f64],
        u: &[f64],
        o: &mut ConstraintApprox,
        s: &mut AdScratch,
    ) {
        self.inner.linear_approximation(c, x, u, o, s)
    }
    fn weighted_hessian(
        &self,
        c: &StageContext,
        x: &[f64],
        u: &[f64],
        w: &[f64],
        o: &mut HessianBlock,
        s: &mut AdScratch,
    ) -> bool {
        self.inner.weighted_hessian(c, x, u, w, o, s)
    }
    fn single_entry_rows(&self) -> Option<&[SingleEntryRow]> {
        if self.general {
            None
        } else {
            self.inner.single_entry_rows()
        }
    }
    fn frozen_row_scales(&self, _: &StageContext, x: &[f64], _: &[f64], s: &mut [f64]) -> bool {
        for (i, si) in s.iter_mut().enumerate() {
            *si = 1.5 + 0.3 * i as f64 + x[0] * x[0];
        }
        true
    }
}

/// The box `-0.5 <= z <= 0.6` on `z = x2` or `z = u1` with the constant row scales `s` built
/// into the function, for automatic derivatives.
struct ScaledBoxRows {
    s: [f64; 2],
    input: bool,
}
impl ConstraintFn for ScaledBoxRows {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        2
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        if self.input && u.is_empty() {
            // No input at the terminal node: the box has no rows there.
            h[0] = D::from(0.0);
            h[1] = D::from(0.0);
            return;
        }
        let z = if self.input { u[1] } else { x[2] };
        h[0] = (z + 0.5) * self.s[0];
        h[1] = (-z + 0.6) * self.s[1];
    }
}

#[test]
fn row_scales_apply_alike_on_every_penalty_path() {
    // The single-entry path (a box) and the path that gathers Jacobian rows (no gradient rows),
    // at a stage and at the terminal node, against automatic derivatives of the rows with the
    // scales built in as constants: the same value, gradient and Hessian in both curvature
    // modes.
    let x = [0.7, -0.2, 0.9];
    let s = [1.5 + 0.49, 1.8 + 0.49];
    for input in [false, true] {
        let target = if input {
            BoundTarget::Input(1)
        } else {
            BoundTarget::State(2)
        };
        let boxed = || BoxConstraint::new(3, 2, &[(target, -0.5, 0.6)]).unwrap();
        let terms = [
            (
                "single-entry",
                WithScales {
                    inner: boxed(),
                    general: false,
                },
            ),
            (
                "gathered",
                WithScales {
                    inner: boxed(),
                    general: true,
                },
            ),
        ];
        for (path, term) in terms {
            let scaled = SoftConstraint::new(term, SquaredHinge::new(2.0).unwrap());
            let reference = SoftConstraint::new(
                AutoDiff(ScaledBoxRows { s, input }),
                SquaredHinge::new(2.0).unwrap(),
            );
            for u in [&[0.1, 0.9][..], &[][..]] {
                for curvature in [Curvature::GaussNewton, Curvature::Exact] {
                    let approx = |sc: &SoftConstraint| {
                        let mut buf = sc.buffers(3, u.len());
                        let mut out = CostApprox::zeros(3, u.len());
                        let ctx = StageContext::at_time(0.0);
                        sc.quadratic_approximation(
                            &ctx,
                            &x,
                            u,
                            curvature,
                            &mut buf,
                            &mut out,
                            &mut AdScratch::default(),
                        );
                        out
                    };
                    let (a, r) = (approx(&scaled), approx(&reference));
                    let what = format!("{path}, input {input}, nu {}, {curvature:?}", u.len());
                    if !(input && u.is_empty()) {
                        assert!(r.value > 0.0, "{what}: a row must be violated");
                    }
                    for (p, q) in [
                        (&[a.value][..], &[r.value][..]),
                        (a.dfdx.as_slice(), r.dfdx.as_slice()),
                        (a.dfdu.as_slice(), r.dfdu.as_slice()),
                        (a.dfdxx.as_slice(), r.dfdxx.as_slice()),
                        (a.dfdux.as_slice(), r.dfdux.as_slice()),
                        (a.dfduu.as_slice(), r.dfduu.as_slice()),
                    ] {
                        for (v, w) in p.iter().zip(q) {
                            assert!(
                                (v - w).abs() <= 1e-12 * (1.0 + w.abs()),
                                "{what}: {v} vs {w}"
                            );
                        }
                    }
                }
            }
        }
    }
}
