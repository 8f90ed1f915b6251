//! The line search's penalties are evaluated over many nodes at once (the rows of consecutive
//! nodes batched, so that the relaxed barrier's logarithm runs a register at a time): the
//! penalty the solver reports is bitwise what the soft constraints give node by node, for
//! terms of one row, of a dozen rows and of more rows than one batch holds, on one and two
//! threads. (The total's own rounding can hide a last-bit difference in one node's sum: a
//! relative error of 1e-12 in either path fails the test, a reversed order of a node's sum
//! did not; the planner's scenario runs, bitwise unchanged, are the finer check.)

use ocp_core::*;
use ocp_sqp::*;

/// A planar point mass `x = [px, py, vx, vy]`, `u = [ax, ay]`.
struct PointMass2;
impl DynamicsFn for PointMass2 {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        2
    }
    fn flow<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = x[2];
        xdot[1] = x[3];
        xdot[2] = u[0];
        xdot[3] = u[1];
    }
}

/// `rows` clearances `|p - c_i| - r_i` from obstacles spread along the path (some of the rows
/// below the barrier's threshold along the way, most above it).
struct Clearances {
    rows: usize,
}
impl ConstraintFn for Clearances {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        self.rows
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        for (i, hi) in h.iter_mut().enumerate() {
            let c = 0.3 + 3.4 * i as f64 / self.rows as f64;
            let (dx, dy) = (x[0] - c, x[1] - 0.4 * (i % 3) as f64 + 0.4);
            *hi = (dx * dx + dy * dy + 1e-6).sqrt() - 0.25;
        }
    }
}

/// From the origin to (4, 0) with 1-, 12- and 70-row barrier terms (the last more than one
/// batch of rows holds) and a squared-hinge input term.
fn problem() -> (OcpProblem, SqpSettings) {
    let mut p = OcpProblem::new(AutoDiff(PointMass2));
    p.reference = ReferenceTrajectory::constant(&[4.0, 0.0, 0.0, 0.0], &[0.0, 0.0]).unwrap();
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0, 1.0, 0.1, 0.1], &[0.01, 0.01]).unwrap(),
    )
    .unwrap();
    for (name, rows) in [("one", 1), ("few", 12), ("many", 70)] {
        p.add_soft_constraint(
            name,
            AutoDiff(Clearances { rows }),
            RelaxedBarrier::new(0.05, 0.02).unwrap(),
        )
        .unwrap();
    }
    (p, SqpSettings::default().with_horizon(30, 0.1))
}

/// The report's penalty recomputed node by node, term by term, as the solver sums it.
fn penalty_node_by_node(solver: &SqpSolver) -> f64 {
    let p = solver.problem();
    let dt = solver.settings().dt;
    let mut scratch = AdScratch::default();
    let mut total = 0.0;
    for (k, (x, u)) in solver.states().iter().zip(solver.inputs()).enumerate() {
        let ctx = StageContext {
            t: solver.node_time(k),
            k,
            dt,
            params: &p.parameters,
            x_ref: &[],
            u_ref: &[],
            node_flow: None,
        };
        let mut node = 0.0;
        for term in p.stage_constraints.iter() {
            let mut h = vec![0.0; term.term().constraint().nh()];
            let v = term
                .term()
                .value(&ctx, x.as_slice(), u.as_slice(), &mut h, &mut scratch);
            node += term.effective_weight() * dt * v;
        }
        total += node;
    }
    total
}

#[test]
fn the_batched_penalties_are_bitwise_the_node_by_node_ones() {
    for threads in [1, 2] {
        let (p, mut settings) = problem();
        settings.threads = threads;
        settings.parallel_min_nodes = 1;
        let mut solver = SqpSolver::new(p, settings).unwrap();
        let r = solver.solve(0.0, &[0.0; 4]).unwrap().clone();
        assert!(r.iterations > 1, "{threads} threads: {r:?}");
        let want = penalty_node_by_node(&solver);
        assert!(want.is_finite() && want != 0.0, "{want}");
        assert_eq!(
            r.penalty.to_bits(),
            want.to_bits(),
            "{threads} threads: reported {} against {want} node by node",
            r.penalty
        );
        // The rows sit on both sides of the barrier's threshold somewhere along the plan.
        let below = solver.states().iter().any(|x| {
            let mut h = vec![0.0; 70];
            Clearances { rows: 70 }.constraint(
                &StageContext {
                    t: 0.0,
                    k: 0,
                    dt: 0.1,
                    params: &[],
                    x_ref: &[],
                    u_ref: &[],
                    node_flow: None,
                },
                x.as_slice(),
                &[0.0, 0.0],
                &mut h,
            );
            h.iter().any(|&v| v < 0.02)
        });
        assert!(
            below,
            "{threads} threads: no row below eps, the test covers less"
        );
    }
}
