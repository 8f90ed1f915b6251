//! Misuse found by a review of the public API (session 30): each call below used to panic,
//! or to answer with a NaN or a wrong result, and is now refused with an error naming what is
//! wrong.

use ocp_core::*;
use ocp_sqp::*;

/// `x' = u`.
struct Integrator1;

impl DynamicsFn for Integrator1 {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn flow<D: Scalar>(&self, _: &StageContext, _x: &[D], u: &[D], xdot: &mut [D]) {
        xdot[0] = u[0];
    }
}

fn problem() -> OcpProblem {
    let mut p = OcpProblem::new(AutoDiff(Integrator1));
    p.add_stage_cost(
        "track",
        QuadraticTrackingCost::diagonal(&[1.0], &[0.1]).unwrap(),
    )
    .unwrap();
    p
}

fn settings(n: usize) -> SqpSettings {
    SqpSettings::default().with_horizon(n, 0.1)
}

/// The plan's queries between ticks refuse a NaN time, and the policy a state that is not
/// finite: the command would be NaN.
#[test]
fn the_plan_refuses_a_nan_time_or_state() {
    let mut mpc = Mpc::new(
        SqpSolver::new(problem(), settings(5)).unwrap(),
        MpcSettings::default(),
    );
    mpc.tick(0.0, &[1.0]).unwrap();
    let plan = mpc.plan();
    let mut u = [0.0];
    for x in [f64::NAN, f64::INFINITY] {
        match plan.policy(0.05, &[x], &mut u) {
            Err(SqpError::NonFinite { what, .. }) => assert!(what.contains("state"), "{what}"),
            other => panic!("policy at x = {x}: {other:?}, u = {u:?}"),
        }
    }
    assert!(matches!(
        plan.policy(f64::NAN, &[1.0], &mut u),
        Err(SqpError::NonFinite { .. })
    ));
    let mut x = [0.0];
    assert!(matches!(
        plan.state_at(f64::NAN, &mut x),
        Err(SqpError::NonFinite { .. })
    ));
    assert!(matches!(
        plan.input_at(f64::NAN, &mut u),
        Err(SqpError::NonFinite { .. })
    ));
    // A finite query still answers, and an infinite time reads the plan's end.
    plan.policy(0.05, &[1.0], &mut u).unwrap();
    assert!(u[0].is_finite());
    plan.state_at(f64::INFINITY, &mut x).unwrap();
    assert_eq!(x[0], plan.states.last().unwrap()[0]);
}

/// Settings that cannot be allocated are refused by name instead of overflowing (the
/// horizon), and an iteration limit as large as `usize::MAX` builds a solver that works (its
/// filter's memory is bounded).
#[test]
fn huge_settings_are_refused_or_bounded() {
    match SqpSolver::new(problem(), settings(usize::MAX)) {
        Err(SqpError::Settings(e)) => assert_eq!(e.name, "horizon_nodes"),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("a horizon of usize::MAX nodes was accepted"),
    }
    assert!(SqpSolver::new(problem(), settings(MAX_HORIZON_NODES + 1)).is_err());
    let s = SqpSettings {
        max_iterations: usize::MAX,
        ..settings(5)
    };
    let mut solver = SqpSolver::new(problem(), s).unwrap();
    let status = solver.solve(0.0, &[1.0]).unwrap().status;
    assert_eq!(status, SqpStatus::Converged);
}

/// A gradient or defect that is not finite comes out of the public Riccati recursion as an
/// error naming the stage, not as a NaN step.
#[test]
fn a_nan_gradient_in_the_riccati_recursion_is_an_error() {
    let stage = |q: f64, b: f64| {
        let mut s = LqStage::zeros(1, 1);
        s.A[(0, 0)] = 1.0;
        s.B[(0, 0)] = 0.1;
        s.Q[(0, 0)] = 1.0;
        s.R[(0, 0)] = 0.1;
        s.q[0] = q;
        s.b[0] = b;
        s
    };
    let terminal = LqTerminal::zeros(1);
    let mut riccati = Riccati::new(1, 1, 3);
    let clean = vec![stage(0.5, 0.1); 3];
    riccati.backward(&clean, &terminal).unwrap();
    for (bad_q, bad_b) in [(f64::NAN, 0.1), (0.5, f64::NAN), (f64::INFINITY, 0.1)] {
        let mut stages = clean.clone();
        stages[1] = stage(bad_q, bad_b);
        match riccati.backward(&stages, &terminal) {
            Err(RiccatiError::NonFinite { stage }) => assert_eq!(stage, 1),
            other => panic!("q = {bad_q}, b = {bad_b}: {other:?}"),
        }
    }
    let mut terminal = LqTerminal::zeros(1);
    terminal.q[0] = f64::NAN;
    match riccati.backward(&clean, &terminal) {
        Err(RiccatiError::NonFinite { stage }) => assert_eq!(stage, 2),
        other => panic!("terminal q NaN: {other:?}"),
    }
}

/// A constraint that declares one row on `x_0` for each of `rows` entries, with `nh` rows.
struct DeclaredRows {
    rows: Vec<SingleEntryRow>,
    nh: usize,
}

impl Constraint for DeclaredRows {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn nh(&self) -> usize {
        self.nh
    }
    fn value(&self, _: &StageContext, x: &[f64], _: &[f64], h: &mut [f64], _: &mut AdScratch) {
        h.fill(x[0] + 1.0);
    }
    fn linear_approximation(
        &self,
        _: &StageContext,
        x: &[f64],
        _: &[f64],
        out: &mut ConstraintApprox,
        _: &mut AdScratch,
    ) {
        out.h.fill(x[0] + 1.0);
        out.dhdx.fill(1.0);
        out.dhdu.fill(0.0);
    }
    fn single_entry_rows(&self) -> Option<&[SingleEntryRow]> {
        Some(&self.rows)
    }
}

/// A constraint whose declared single-entry rows do not fit it (more rows than `nh`, an entry
/// the problem does not have) is refused with its name, soft or hard, before any solve (the
/// soft path panicked on too many rows or a missing state, and skipped a missing input's row).
#[test]
fn single_entry_rows_that_do_not_fit_are_refused_by_name() {
    let row = |target| SingleEntryRow {
        target,
        coefficient: 1.0,
    };
    let cases = [
        (
            vec![row(BoundTarget::State(0)), row(BoundTarget::State(0))],
            1,
            "nh = 1",
        ),
        (vec![row(BoundTarget::State(3))], 1, "State(3)"),
        (vec![row(BoundTarget::Input(2))], 1, "Input(2)"),
    ];
    for (rows, nh, says) in cases {
        let mut soft = problem();
        let c = DeclaredRows {
            rows: rows.clone(),
            nh,
        };
        soft.add_soft_constraint("declared", c, RelaxedBarrier::new(0.1, 0.01).unwrap())
            .unwrap();
        let mut hard = problem();
        hard.add_hard_constraint("declared", DeclaredRows { rows, nh })
            .unwrap();
        for p in [soft, hard] {
            match SqpSolver::new(p, settings(5)) {
                Err(e) => {
                    let m = e.to_string();
                    assert!(m.contains("declared") && m.contains(says), "{m}");
                }
                Ok(_) => panic!("accepted rows that do not fit ({says})"),
            }
        }
    }
    // At the terminal node there is no input to bound.
    let mut p = problem();
    let input_box = BoxConstraint::new(1, 1, &[(BoundTarget::Input(0), -1.0, 1.0)]).unwrap();
    p.add_terminal_hard_constraint("terminal input", input_box)
        .unwrap();
    let e = SqpSolver::new(p, settings(5)).err().expect("refused");
    assert!(e.to_string().contains("terminal input"), "{e}");
}

/// A hard box swapped after set-up for one on another entry (same name, same row count) is
/// refused: the box rows' layout is fixed at set-up, and the new bound was applied to the old
/// entry (the state ran to 0.89 past a bound of 0.5).
#[test]
fn a_hard_box_swapped_for_another_entry_is_refused() {
    let mut p = problem();
    p.reference = ReferenceTrajectory::constant(&[5.0], &[0.0]).unwrap();
    let input_box = BoxConstraint::new(1, 1, &[(BoundTarget::Input(0), -0.1, 0.1)]).unwrap();
    p.add_hard_constraint("limit", input_box).unwrap();
    let mut solver = SqpSolver::new(p, settings(10)).unwrap();
    solver.solve(0.0, &[0.0]).unwrap();
    let terms = &mut solver.problem_mut().hard_constraints;
    terms.remove("limit").unwrap();
    let state_box = BoxConstraint::new(1, 1, &[(BoundTarget::State(0), -10.0, 0.5)]).unwrap();
    terms.add("limit", Box::new(state_box)).unwrap();
    assert!(matches!(
        solver.solve(0.0, &[0.0]),
        Err(SqpError::StructureChanged(_))
    ));
    // The same box put back is accepted.
    let terms = &mut solver.problem_mut().hard_constraints;
    terms.remove("limit").unwrap();
    let input_box = BoxConstraint::new(1, 1, &[(BoundTarget::Input(0), -0.2, 0.2)]).unwrap();
    terms.add("limit", Box::new(input_box)).unwrap();
    solver.solve(0.0, &[0.0]).unwrap();
}

/// Reference sizes whose product overflows are an error, not an arithmetic overflow.
#[test]
fn a_reference_of_impossible_size_is_an_error() {
    assert!(ReferenceTrajectory::new(usize::MAX, 0, vec![0.0, 1.0], vec![], vec![]).is_err());
    assert!(
        ReferenceTrajectory::new(1, usize::MAX, vec![0.0, 1.0], vec![0.0; 2], vec![0.0]).is_err()
    );
}

/// What the checks above must still accept: a stage box with input rows reused as a soft
/// terminal penalty (its input rows are inert there), and a hard term laid out as general rows
/// (it declared none) swapped for one that declares box rows (the general rows solve it right).
#[test]
fn legitimate_uses_next_to_the_refused_ones_are_accepted() {
    let mixed = || {
        BoxConstraint::new(
            1,
            1,
            &[
                (BoundTarget::State(0), -2.0, 2.0),
                (BoundTarget::Input(0), -1.0, 1.0),
            ],
        )
        .unwrap()
    };
    let mut p = problem();
    p.add_terminal_soft_constraint("terminal box", mixed(), SquaredHinge::new(10.0).unwrap())
        .unwrap();
    let mut solver = SqpSolver::new(p, settings(5)).unwrap();
    assert_eq!(
        solver.solve(0.0, &[1.0]).unwrap().status,
        SqpStatus::Converged
    );

    let mut p = problem();
    // The same four rows as the box, written as a plain function (no declared rows).
    p.add_hard_constraint("band", AutoDiff(Band)).unwrap();
    let mut solver = SqpSolver::new(p, settings(5)).unwrap();
    solver.solve(0.0, &[1.0]).unwrap();
    let terms = &mut solver.problem_mut().hard_constraints;
    terms.remove("band").unwrap();
    terms.add("band", Box::new(mixed())).unwrap();
    assert_eq!(
        solver.solve(0.0, &[1.0]).unwrap().status,
        SqpStatus::Converged
    );
}

/// `-2 <= x_0 <= 2`, `-1 <= u_0 <= 1` as a plain function of four rows (no declared
/// single-entry rows).
struct Band;

impl ConstraintFn for Band {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn nh(&self) -> usize {
        4
    }
    fn constraint<D: Scalar>(&self, _: &StageContext, x: &[D], u: &[D], h: &mut [D]) {
        h[0] = x[0] + 2.0;
        h[1] = -x[0] + 2.0;
        h[2] = u[0] + 1.0;
        h[3] = -u[0] + 1.0;
    }
}
