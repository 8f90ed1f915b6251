//! Hard constraints in the SQP (QP subproblems solved by the interior-point LQ solver): on the
//! unicycle among obstacles with input limits that the unconstrained optimum exceeds, no bound
//! is violated at any node at convergence, and the objective is no worse than that of the
//! soft-penalty optimum projected onto the bounds (clipped inputs, rolled out: a feasible
//! point of the hard problem). Also: switching by name, an infeasible hard terminal bound,
//! term checks, no allocation in a solve.
// Both examples are loaded for their problems.
#![allow(clippy::duplicate_mod)]

mod common;
#[path = "../examples/unicycle.rs"]
#[allow(dead_code)]
mod unicycle;
use common::*;
use nalgebra::DVector;
use ocp_core::alloc_count::{count_allocations, CountingAllocator};
use ocp_core::*;
use ocp_sqp::*;
use std::f64::consts::PI;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Speed and turn-rate limits, tighter than the unconstrained optimum's 1.22 and 0.79.
const V_MAX: f64 = 1.0;
const W_MAX: f64 = 0.6;

fn limits() -> BoxConstraint {
    BoxConstraint::new(
        3,
        2,
        &[
            (BoundTarget::Input(0), -0.2, V_MAX),
            (BoundTarget::Input(1), -W_MAX, W_MAX),
        ],
    )
    .unwrap()
}

/// The unicycle example without its soft input bounds.
fn base() -> (OcpProblem, SqpSettings, Vec<f64>) {
    let (mut problem, mut settings, x0) = unicycle::build(HessianMode::GaussNewton);
    problem
        .stage_constraints
        .set_active("input_bounds", false)
        .unwrap();
    settings.max_iterations = 300;
    (problem, settings, x0)
}

fn within(u: &DVector<f64>, tol: f64) -> bool {
    u[0] >= -0.2 - tol && u[0] <= V_MAX + tol && u[1].abs() <= W_MAX + tol
}

#[test]
fn hard_input_limits_hold_at_every_node_and_beat_the_projected_soft_optimum() {
    // Unconstrained (no input bounds): the limits must matter.
    let (problem, settings, x0) = base();
    let mut free = SqpSolver::new(problem, settings).unwrap();
    assert_eq!(free.solve(0.0, &x0).unwrap().status, SqpStatus::Converged);
    assert!(
        free.inputs().iter().any(|u| !within(u, 0.05)),
        "the free optimum already satisfies the limits"
    );

    // Soft limits (an exterior squared-hinge penalty, which lets the optimum violate them),
    // then the inputs clipped and rolled out.
    let (mut problem, settings, x0) = base();
    problem
        .add_soft_constraint("limits", limits(), SquaredHinge::new(10.0).unwrap())
        .unwrap();
    let mut soft = SqpSolver::new(problem, settings).unwrap();
    assert_eq!(soft.solve(0.0, &x0).unwrap().status, SqpStatus::Converged);
    assert!(
        soft.inputs().iter().any(|u| !within(u, 1e-6)),
        "the soft optimum does not violate the limits: projecting it tests nothing"
    );
    let us: Vec<DVector<f64>> = soft
        .inputs()
        .iter()
        .map(|u| DVector::from_row_slice(&[u[0].clamp(-0.2, V_MAX), u[1].clamp(-W_MAX, W_MAX)]))
        .collect();
    let n = settings.horizon_nodes;
    let dynamics = AutoDiff(unicycle::Unicycle);
    let mut buffers = DiscretizationBuffers::new(3, 2);
    let mut xs = vec![DVector::from_row_slice(&x0)];
    for k in 0..n {
        let mut next = DVector::zeros(3);
        discrete_step(
            &dynamics,
            Integrator::Rk4,
            &StageContext::at_time(k as f64 * settings.dt),
            settings.dt,
            xs[k].as_slice(),
            us[k].as_slice(),
            next.as_mut_slice(),
            &mut buffers,
        );
        xs.push(next);
    }

    // Hard limits.
    let (mut problem, settings, x0) = base();
    problem.add_hard_constraint("limits", limits()).unwrap();
    // The projected soft optimum's objective, evaluated by the same problem (zero iterations).
    let mut eval_settings = settings;
    eval_settings.max_iterations = 0;
    let (mut eval_problem, _, _) = base();
    eval_problem
        .add_hard_constraint("limits", limits())
        .unwrap();
    let mut eval = SqpSolver::new(eval_problem, eval_settings).unwrap();
    eval.set_initial_guess(&xs, &us).unwrap();
    let er = eval.solve(0.0, &x0).unwrap().clone();
    assert!(er.defect < 1e-12 && er.hard_violation == 0.0, "{er:?}");
    let projected = er.objective;

    let mut hard = SqpSolver::new(problem, settings).unwrap();
    let report = hard.solve(0.0, &x0).unwrap().clone();
    assert_eq!(report.status, SqpStatus::Converged, "{report:?}");
    assert!(report.defect < 1e-6, "defect {}", report.defect);
    assert!(
        report.kkt_residual < 1e-4,
        "KKT residual {}",
        report.kkt_residual
    );
    let mut at_bound = 0;
    for (k, u) in hard.inputs().iter().enumerate() {
        assert!(within(u, 1e-7), "node {k}: u = {u:?}");
        if !within(u, -1e-6) {
            at_bound += 1;
        }
    }
    assert!(
        at_bound >= 2,
        "the limits are active at {at_bound} nodes only"
    );
    let hr = &report.hard_constraints[0];
    assert_eq!(hr.name, "limits");
    assert!(hr.min_value >= -1e-7, "{hr:?}");
    assert!(
        hr.min_value < 1e-6,
        "a bound is active: min h {}",
        hr.min_value
    );
    assert!(report.hard_violation <= 1e-7);
    assert!(
        report.objective <= projected,
        "hard optimum {} worse than the projected soft optimum {projected}",
        report.objective
    );
    eprintln!(
        "hard objective {:.6} ({} iterations, {at_bound} nodes at a bound), projected soft optimum {projected:.6}",
        report.objective, report.iterations
    );

    // Switched off by name, the hard term no longer binds: the free optimum again.
    hard.problem_mut()
        .hard_constraints
        .set_active("limits", false)
        .unwrap();
    hard.set_initial_guess(free.states(), free.inputs())
        .unwrap();
    let r = hard.solve(0.0, &x0).unwrap().clone();
    assert_eq!(r.status, SqpStatus::Converged, "{r:?}");
    let dev = hard
        .inputs()
        .iter()
        .zip(free.inputs())
        .map(|(a, b)| (a - b).amax())
        .fold(0.0, f64::max);
    assert!(
        dev < 1e-4,
        "switched-off hard term changes the solution by {dev}"
    );
    assert!(!r.hard_constraints[0].active);

    // No allocation in a solve with hard constraints after set-up.
    hard.problem_mut()
        .hard_constraints
        .set_active("limits", true)
        .unwrap();
    let (iterations, allocations) =
        count_allocations(|| hard.solve(0.0, &x0).map(|r| r.iterations).unwrap());
    assert!(iterations > 2);
    assert_eq!(
        allocations, 0,
        "{allocations} allocations in {iterations} iterations"
    );
}

fn cartpole_base() -> OcpProblem {
    let mut problem = OcpProblem::new(AutoDiff(CartPole::default()));
    problem.reference = ReferenceTrajectory::constant(&[0.0, PI, 0.0, 0.0], &[0.0]).unwrap();
    problem
        .add_stage_cost(
            "track",
            QuadraticTrackingCost::diagonal(&[1.0, 2.0, 0.05, 0.05], &[0.01]).unwrap(),
        )
        .unwrap();
    problem
}

#[test]
fn an_unreachable_hard_terminal_state_is_reported() {
    // |u| <= 0.1 cannot swing the pole up: a hard terminal bound theta_N >= 3 is infeasible
    // for the linearised subproblem, reported as such with the node.
    let mut problem = cartpole_base();
    problem
        .add_hard_constraint(
            "force",
            BoxConstraint::new(4, 1, &[(BoundTarget::Input(0), -0.1, 0.1)]).unwrap(),
        )
        .unwrap();
    problem
        .add_terminal_hard_constraint(
            "up",
            BoxConstraint::new(4, 0, &[(BoundTarget::State(1), 3.0, f64::INFINITY)]).unwrap(),
        )
        .unwrap();
    let settings = SqpSettings::default().with_horizon(50, 0.05);
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    let r = solver.solve(0.0, &[0.0; 4]).unwrap().clone();
    assert_eq!(r.status, SqpStatus::Infeasible, "{r:?}");
    let f = r.failure.clone().unwrap();
    assert_eq!(f.what, "hard constraints infeasible (QP)");
    assert!(r.objective.is_finite());
    // The cause is named: the constraint whose row carries the largest multiplier of the
    // infeasibility certificate, one of the two contradicting terms, with its name in the
    // report.
    let c = f.constraint.expect("the failure names a constraint");
    let name = if c.terminal {
        &r.terminal_hard_constraints[c.term].name
    } else {
        &r.hard_constraints[c.term].name
    };
    assert!(
        (c.terminal && name == "up" && f.node == 50) || (!c.terminal && name == "force"),
        "{f:?} names {name}"
    );
    assert_eq!(c.row, 0);
    // The failure carries the name itself, and reads as a sentence.
    assert_eq!(f.term.as_deref(), Some(name.as_str()));
    // The worst hard value is the terminal bound's, violated by the iterate: theta_N < 3.
    let worst = r.worst_hard_constraint().expect("hard terms");
    assert_eq!(worst.name, "up");
    assert!(worst.min_value < 0.0, "{worst:?}");
    assert!(r.worst_constraint().is_none(), "no soft terms");
    assert!(f.to_string().contains(&format!("'{name}'")), "{f}");
}

#[test]
fn hard_constraint_terms_are_checked_and_named() {
    let mut problem = cartpole_base();
    assert!(!problem.has_hard_constraints());
    let wrong = BoxConstraint::new(3, 1, &[(BoundTarget::Input(0), -1.0, 1.0)]).unwrap();
    assert!(matches!(
        problem.add_hard_constraint("wrong", wrong),
        Err(OcpError::DimensionMismatch { what: "nx", .. })
    ));
    let force = || BoxConstraint::new(4, 1, &[(BoundTarget::Input(0), -4.0, 4.0)]).unwrap();
    problem.add_hard_constraint("force", force()).unwrap();
    assert!(matches!(
        problem.add_hard_constraint("force", force()),
        Err(OcpError::DuplicateName(_))
    ));
    assert!(problem.hard_constraints.set_active("nope", false).is_err());
    assert!(problem.has_hard_constraints());
    problem.validate().unwrap();
}

/// Real-time iteration with hard input limits in closed loop (the unicycle driven by its
/// plan's first input): warm-starting each tick's QP from the last tick's multipliers gives
/// the same plans as cold starts, and the limits hold at every tick. The QPs are solved tightly
/// here (1e-10) so that the comparison is about the starting point: at the default 1e-6 the
/// two runs' real-time iterates drift apart by a few 1e-3 over 40 ticks, as they would for
/// any two QP solutions within that tolerance.
#[test]
fn mpc_ticks_with_warm_duals_match_cold_ones_and_keep_the_limits() {
    let closed_loop = |warm: bool| -> Vec<DVector<f64>> {
        let (mut problem, mut settings, x0) = base();
        problem.add_hard_constraint("limits", limits()).unwrap();
        settings.max_iterations = 300;
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        assert_eq!(solver.solve(0.0, &x0).unwrap().status, SqpStatus::Converged);
        let mut mpc = Mpc::new(
            solver,
            MpcSettings {
                warm_start_duals: warm,
                qp_tolerance: 1e-10,
                ..Default::default()
            },
        );
        let dynamics = AutoDiff(unicycle::Unicycle);
        let mut buffers = DiscretizationBuffers::new(3, 2);
        let (tick, dt) = (0.05, settings.dt);
        let mut x = x0.clone();
        let mut first_inputs = Vec::new();
        for i in 0..40 {
            let t = i as f64 * tick;
            let r = mpc.tick(t, &x).unwrap();
            assert!(!r.kept_previous_plan, "tick {i}: {r:?}");
            let plan = mpc.plan();
            for (k, u) in plan.inputs.iter().enumerate() {
                assert!(within(u, 1e-5), "tick {i}, node {k}: u = {u:?}");
            }
            let u = plan.inputs[0].clone();
            let mut next = vec![0.0; 3];
            let ctx = StageContext::at_time(t);
            // One tick of the true system: a step of `tick` (shorter than the plan's `dt`).
            discrete_step(
                &dynamics,
                Integrator::Rk4,
                &ctx,
                tick.min(dt),
                &x,
                u.as_slice(),
                &mut next,
                &mut buffers,
            );
            x = next;
            first_inputs.push(u);
        }
        first_inputs
    };
    let cold = closed_loop(false);
    let warm = closed_loop(true);
    let dev = cold
        .iter()
        .zip(&warm)
        .map(|(a, b)| (a - b).amax())
        .fold(0.0, f64::max);
    eprintln!("warm and cold duals: largest difference in an applied input {dev:.2e}");
    assert!(
        dev < 1e-5,
        "warm and cold duals differ by {dev} in an applied input"
    );
    assert!(
        cold.iter().any(|u| !within(u, -1e-3)),
        "no limit was active in the closed loop"
    );
}

/// [`limits`] written as a general constraint (automatic derivatives, no single-entry rows),
/// which the SQP hands to the QP as general rows where the box constraint becomes box bounds.
struct LimitsAsRows;

impl ConstraintFn for LimitsAsRows {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        4
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, _x: &[D], u: &[D], h: &mut [D]) {
        h[0] = u[0] + 0.2;
        h[1] = -u[0] + V_MAX;
        h[2] = u[1] + W_MAX;
        h[3] = -u[1] + W_MAX;
    }
}

/// A speed cap below [`V_MAX`], as a general row: `0.9 - v >= 0`.
struct SpeedCap;

impl ConstraintFn for SpeedCap {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        1
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, _x: &[D], u: &[D], h: &mut [D]) {
        h[0] = -u[0] + 0.9;
    }
}

fn solve_hard(terms: &[(&str, bool)]) -> (SqpReport, Vec<DVector<f64>>) {
    let (mut problem, settings, x0) = base();
    for &(name, boxed) in terms {
        match (name, boxed) {
            ("limits", true) => problem.add_hard_constraint(name, limits()).unwrap(),
            ("limits", false) => problem
                .add_hard_constraint(name, AutoDiff(LimitsAsRows))
                .unwrap(),
            _ => problem
                .add_hard_constraint(name, AutoDiff(SpeedCap))
                .unwrap(),
        };
    }
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    let report = solver.solve(0.0, &x0).unwrap().clone();
    (report, solver.inputs().to_vec())
}

/// A box constraint made hard reaches the QP as box bounds, a general constraint as general
/// rows: the same limits either way give the same solution, alone and beside a general term.
#[test]
fn hard_box_bounds_and_the_same_general_rows_give_the_same_solution() {
    for extra in [false, true] {
        let with = |boxed| {
            let mut terms = vec![("limits", boxed)];
            if extra {
                terms.push(("cap", false));
            }
            solve_hard(&terms)
        };
        let (rb, ub) = with(true);
        let (rg, ug) = with(false);
        for r in [&rb, &rg] {
            assert_eq!(r.status, SqpStatus::Converged, "{r:?}");
            assert!(r.hard_violation < 1e-9, "{r:?}");
        }
        assert!(
            (rb.objective - rg.objective).abs() <= 1e-8 * rg.objective.abs().max(1.0),
            "objectives {} and {}",
            rb.objective,
            rg.objective
        );
        let worst = ub
            .iter()
            .zip(&ug)
            .map(|(a, b)| (a - b).amax())
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "inputs differ by {worst:e} (cap: {extra})");
        if extra {
            assert!(ub.iter().all(|u| u[0] <= 0.9 + 1e-7), "the cap holds");
            assert!(
                ub.iter().any(|u| u[0] > 0.9 - 1e-4),
                "the cap is active somewhere"
            );
        }
    }
}

/// The QPs' cold start (`SqpSettings::qp_cold_start`): the default centred start and the unit
/// start reach the same hard-limited optimum of the unicycle; invalid values are refused.
#[test]
fn the_qp_cold_start_changes_the_path_not_the_optimum() {
    let solve_with = |cold: ColdStart| {
        let (mut problem, mut settings, x0) = base();
        problem.add_hard_constraint("limits", limits()).unwrap();
        settings.qp_cold_start = cold;
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let report = solver.solve(0.0, &x0).unwrap().clone();
        assert_eq!(report.status, SqpStatus::Converged, "{cold:?}: {report:?}");
        assert!(
            solver.inputs().iter().all(|u| within(u, 1e-6)),
            "{cold:?}: a limit is violated"
        );
        (report, solver.inputs().to_vec())
    };
    let (centred, uc) = solve_with(SqpSettings::default().qp_cold_start);
    let (unit, uu) = solve_with(ColdStart::Unit);
    assert!(
        (centred.objective - unit.objective).abs() <= 1e-6 * (1.0 + unit.objective.abs()),
        "objective {} against the unit start's {}",
        centred.objective,
        unit.objective
    );
    for (a, b) in uc.iter().zip(&uu) {
        assert!((a - b).amax() < 1e-3, "inputs {a} against {b}");
    }
    // The setting reaches the QPs: their iterations differ.
    assert_ne!(
        centred.qp_iterations, unit.qp_iterations,
        "the same interior-point iterations: is the cold start ignored?"
    );
    assert!(matches!(
        SqpSettings::default().qp_cold_start,
        ColdStart::Centred { .. }
    ));
    for bad in [
        ColdStart::Centred {
            mu0: 0.0,
            slack_floor: 0.1,
        },
        ColdStart::Centred {
            mu0: 0.1,
            slack_floor: f64::NAN,
        },
    ] {
        let (problem, mut settings, _) = base();
        settings.qp_cold_start = bad;
        assert!(
            matches!(
                SqpSolver::new(problem, settings),
                Err(SqpError::Settings(_))
            ),
            "{bad:?} accepted"
        );
    }
}

/// Switching a hard constraint off between solves takes effect: the next solve starts from the
/// constrained solution, whose multipliers belong to rows that no longer exist, and must not
/// take them for the optimum. (It did: the KKT test at iteration 0 used the last QP's
/// multipliers without their complementarity, and reported the old solution converged.)
#[test]
fn a_hard_term_switched_off_between_solves_is_no_longer_enforced() {
    for boxed in [true, false] {
        let (problem, settings, x0) = base();
        let free = {
            let mut s = SqpSolver::new(problem, settings).unwrap();
            assert_eq!(s.solve(0.0, &x0).unwrap().status, SqpStatus::Converged);
            (s.report().objective, s.inputs().to_vec())
        };
        let (mut problem, settings, x0) = base();
        if boxed {
            problem.add_hard_constraint("cap", limits()).unwrap();
        } else {
            problem
                .add_hard_constraint("cap", AutoDiff(LimitsAsRows))
                .unwrap();
        }
        let mut s = SqpSolver::new(problem, settings).unwrap();
        assert_eq!(s.solve(0.0, &x0).unwrap().status, SqpStatus::Converged);
        let capped = s.report().objective;
        assert!(
            s.inputs().iter().any(|u| u[0] > V_MAX - 1e-4),
            "the limit must be active for the test to mean anything"
        );
        assert!(capped > free.0 + 1e-3, "{capped} vs {}", free.0);
        s.problem_mut()
            .hard_constraints
            .set_active("cap", false)
            .unwrap();
        let r = s.solve(0.0, &x0).unwrap().clone();
        assert_eq!(r.status, SqpStatus::Converged, "boxed {boxed}");
        assert!(r.iterations > 0, "boxed {boxed}: converged without a step");
        assert!(
            (r.objective - free.0).abs() <= 1e-6 * (1.0 + free.0.abs()),
            "boxed {boxed}: {} against the unconstrained {}",
            r.objective,
            free.0
        );
        let worst = s
            .inputs()
            .iter()
            .zip(&free.1)
            .map(|(a, b)| (a - b).amax())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "boxed {boxed}: inputs differ by {worst}");
    }
}
