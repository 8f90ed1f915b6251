//! Convergence on nonlinear problems with strongly nonlinear penalties (the examples'
//! problems), in both Hessian modes.
// Both examples load the same SVG helper module.
#![allow(clippy::duplicate_mod)]

#[path = "../examples/cartpole.rs"]
#[allow(dead_code)]
mod cartpole;
#[path = "../examples/unicycle.rs"]
#[allow(dead_code)]
mod unicycle;

use ocp_sqp::*;
use std::f64::consts::PI;

#[test]
fn cartpole_swing_up_converges_to_a_kkt_point() {
    for hessian in [
        HessianMode::GaussNewton,
        HessianMode::Exact,
        HessianMode::ExactObjective,
    ] {
        let (problem, settings, x0) = cartpole::build(hessian);
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let report = solver.solve(0.0, &x0).unwrap().clone();
        assert_eq!(
            report.status,
            SqpStatus::Converged,
            "{hessian:?}: {report:?}"
        );
        assert!(
            report.defect <= 1e-8,
            "{hessian:?}: defect {}",
            report.defect
        );
        // A KKT point: the stationarity residual at the returned iterate (1.6e-6 measured for
        // Gauss-Newton and ExactObjective, which end on the cost test; 1.9e-9 for Exact).
        assert!(
            report.kkt_residual <= 1e-5,
            "{hessian:?}: KKT residual {}",
            report.kkt_residual
        );
        let xn = &solver.states()[50];
        assert!(
            (xn[1] - PI).abs() < 0.02,
            "{hessian:?}: pole ends at {} rad",
            xn[1]
        );
        assert!(
            xn[0].abs() < 0.05 && xn[2].abs() < 0.1 && xn[3].abs() < 0.1,
            "{hessian:?}: final state {xn:?}"
        );
        // The force and rail limits are penalised, not hard: the relaxed barriers let them be
        // violated a little. Each is checked against its own bound (the box's rows are
        // `u + 15, 15 - u, p + 1, 1 - p` at the stage nodes 0..49), to 3 % of the bound:
        // measured, the worst rail excursion is 1.0204 m (2.0 % past the rail, Gauss-Newton
        // and ExactObjective; 0.9963 m for Exact) and the largest force 14.964 N (inside).
        let (force_bound, rail_bound, margin) = (15.0, 1.0, 0.03);
        let force = solver.inputs()[..50]
            .iter()
            .map(|u| u[0].abs())
            .fold(0.0, f64::max);
        let rail = solver.states()[..50]
            .iter()
            .map(|x| x[0].abs())
            .fold(0.0, f64::max);
        assert!(
            force <= force_bound * (1.0 + margin),
            "{hessian:?}: force reaches {force} N"
        );
        assert!(
            rail <= rail_bound * (1.0 + margin),
            "{hessian:?}: cart reaches {rail} m"
        );
        // The report's worst row is that of the trajectory.
        let limits = &report.constraints[0];
        let worst = (force_bound - force).min(rail_bound - rail);
        assert!(
            (limits.min_value - worst).abs() <= 1e-12,
            "{hessian:?}: {limits:?}, worst row of the trajectory {worst}"
        );
    }
}

#[test]
fn unicycle_goes_round_the_obstacles_in_both_hessian_modes() {
    let mut objectives = Vec::new();
    for hessian in [
        HessianMode::GaussNewton,
        HessianMode::Exact,
        HessianMode::ExactObjective,
    ] {
        let (problem, settings, x0) = unicycle::build(hessian);
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let report = solver.solve(0.0, &x0).unwrap().clone();
        assert_eq!(
            report.status,
            SqpStatus::Converged,
            "{hessian:?}: {report:?}"
        );
        // A KKT point whichever test ended the solve: measured 3.7e-6 (Gauss-Newton, ended
        // on the cost test), 3.5e-6 (ExactObjective, cost test), 2.0e-8 (Exact, KKT test).
        assert!(
            report.kkt_residual <= 1e-5,
            "{hessian:?}: KKT residual {}: {report:?}",
            report.kkt_residual
        );
        let clearance = &report.constraints[0];
        assert_eq!(clearance.name, "clearance");
        assert!(
            clearance.min_value > 0.0,
            "{hessian:?}: path enters an obstacle: {clearance:?}"
        );
        let xn = &solver.states()[60];
        assert!(
            (xn[0] - 5.0).abs() < 0.05 && xn[1].abs() < 0.05,
            "{hessian:?}: ends at {xn:?}"
        );
        objectives.push(report.objective);
    }
    // Every mode finds the same local optimum.
    for o in &objectives[1..] {
        assert!(
            (objectives[0] - o).abs() < 1e-6 * objectives[0].abs().max(1.0),
            "{objectives:?}"
        );
    }
}

/// The exact mode projects its stage blocks only where the Riccati recursion finds the
/// subproblem indefinite: near the optimum its steps are Newton's, and it converges in a
/// fraction of the iterations it takes when every block is projected at every iteration
/// (14 against 87 when this was written), to the same optimum, with the last iterations
/// unprojected.
#[test]
fn exact_mode_projects_only_where_the_subproblem_is_indefinite() {
    let mut runs = Vec::new();
    for convexify in [Convexify::Auto, Convexify::Always] {
        let (problem, mut settings, x0) = unicycle::build(HessianMode::Exact);
        settings.convexify = convexify;
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let report = solver.solve(0.0, &x0).unwrap().clone();
        assert_eq!(report.status, SqpStatus::Converged, "{convexify:?}");
        runs.push(report);
    }
    let (auto, always) = (&runs[0], &runs[1]);
    assert!(
        (auto.objective - always.objective).abs() < 1e-6,
        "{} vs {}",
        auto.objective,
        always.objective
    );
    assert_eq!(auto.projected_eigenvalues, 0, "{auto:?}");
    assert!(always.projected_eigenvalues > 0, "{always:?}");
    assert!(
        3 * auto.iterations < always.iterations,
        "{} against {} iterations",
        auto.iterations,
        always.iterations
    );
    // The setting resolves as documented.
    assert_eq!(
        Convexify::Auto.resolved(HessianMode::Exact),
        Convexify::WhenIndefinite
    );
    assert_eq!(
        Convexify::Auto.resolved(HessianMode::ExactObjective),
        Convexify::Always
    );
}

/// The merit line search reaches the filter's local optimum (Gauss-Newton, default
/// tolerances): the same objective and trajectory, to what the convergence tests leave open.
#[test]
fn merit_line_search_also_converges_on_the_unicycle() {
    let solve = |line_search| {
        let (problem, mut settings, x0) = unicycle::build(HessianMode::GaussNewton);
        settings.line_search = line_search;
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let report = solver.solve(0.0, &x0).unwrap().clone();
        (report, solver.states().to_vec())
    };
    let (filter, xs_filter) = solve(LineSearch::Filter);
    let (merit, xs_merit) = solve(LineSearch::Merit);
    assert_eq!(filter.status, SqpStatus::Converged, "{filter:?}");
    assert_eq!(merit.status, SqpStatus::Converged, "{merit:?}");
    assert!(merit.constraints[0].min_value > 0.0, "{merit:?}");
    // Both Gauss-Newton solves stop on the cost test (relative change below tol_cost = 1e-9)
    // short of the optimum: measured against a solve to a KKT residual of 1e-13 (exact
    // mode), the filter's objective is 8e-9 (relative) above it and its states up to 2.7e-4
    // away, along the slow direction of the linear Gauss-Newton convergence. Two such solves
    // may differ by up to twice that; the tolerances below are about six and two times that.
    // (Measured here, the two line searches take the same steps: no difference at all.) The
    // merit solve cut off after 60 of its 92 iterations is outside them (objective 6e-6,
    // states 7e-3 off); after 80, 9e-8 and 6.5e-4, it is not.
    assert!(
        (merit.objective - filter.objective).abs() <= 1e-7 * filter.objective.abs(),
        "merit {} against filter {}",
        merit.objective,
        filter.objective
    );
    let dx = xs_merit
        .iter()
        .zip(&xs_filter)
        .map(|(a, b)| (a - b).amax())
        .fold(0.0, f64::max);
    assert!(dx <= 1e-3, "states differ by {dx}");
}

#[test]
fn switching_a_term_off_changes_the_solution_without_a_rebuild() {
    let (problem, settings, x0) = unicycle::build(HessianMode::GaussNewton);
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    solver
        .problem_mut()
        .stage_constraints
        .set_active("clearance", false)
        .unwrap();
    let report = solver.solve(0.0, &x0).unwrap().clone();
    assert_eq!(report.status, SqpStatus::Converged);
    // Without the clearance penalty the straight line goes through the first obstacle, and the
    // (inactive) term's report says so.
    let c = &report.constraints[0];
    assert!(!c.active);
    assert!(c.min_value < 0.0, "{c:?}");
    // A structural change is refused rather than mis-sized.
    solver
        .problem_mut()
        .stage_constraints
        .remove("clearance")
        .unwrap();
    assert!(matches!(
        solver.solve(0.0, &x0),
        Err(SqpError::StructureChanged(_))
    ));
}

/// Linearising the stages on a thread pool changes nothing but the time: every stage is
/// computed by the same code from the same data, so the iterates are bitwise those of the
/// serial solve, in both Hessian modes (the exact mode adds a second parallel pass).
#[test]
fn parallel_linearisation_reproduces_the_serial_solve_bitwise() {
    for hessian in [
        HessianMode::GaussNewton,
        HessianMode::Exact,
        HessianMode::ExactObjective,
    ] {
        // (status, iterations, the bits of the objective and of every state and input)
        let run = |threads: usize| {
            let (problem, mut settings, x0) = cartpole::build(hessian);
            settings = settings.with_threads(threads);
            settings.parallel_min_nodes = 1;
            let mut solver = SqpSolver::new(problem, settings).unwrap();
            let report = solver.solve(0.0, &x0).unwrap().clone();
            let bits: Vec<u64> = std::iter::once(report.objective)
                .chain(solver.states().iter().flat_map(|x| x.iter().copied()))
                .chain(solver.inputs().iter().flat_map(|u| u.iter().copied()))
                .map(f64::to_bits)
                .collect();
            (report.status, report.iterations, bits)
        };
        let serial = run(1);
        assert_eq!(serial.0, SqpStatus::Converged, "{hessian:?}");
        for threads in [2, 3, 4] {
            assert_eq!(
                serial,
                run(threads),
                "{hessian:?}: the solve on {threads} threads differs"
            );
        }
    }
}

#[test]
fn gauss_newton_warmup_hands_over_to_the_exact_mode() {
    let solve = |mode, warmup, max_iterations: Option<usize>| {
        let (problem, mut settings, x0) = unicycle::build(mode);
        settings.gauss_newton_warmup = warmup;
        if let Some(m) = max_iterations {
            settings.max_iterations = m;
        }
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        solver.solve(0.0, &x0).unwrap().clone()
    };
    // In Gauss-Newton mode the setting changes nothing.
    let gn = solve(HessianMode::GaussNewton, 0, None);
    let gn_warm = solve(HessianMode::GaussNewton, 5, None);
    assert_eq!(gn.iterations, gn_warm.iterations);
    assert_eq!(gn.objective.to_bits(), gn_warm.objective.to_bits());
    // A warm-up as long as the iteration limit is Gauss-Newton throughout, bit for bit.
    let gn_20 = solve(HessianMode::GaussNewton, 0, Some(20));
    let exact_all_warm = solve(HessianMode::Exact, 20, Some(20));
    assert_eq!(gn_20.iterations, exact_all_warm.iterations);
    assert_eq!(
        gn_20.objective.to_bits(),
        exact_all_warm.objective.to_bits()
    );
    // After the warm-up the exact mode takes over and converges to the exact mode's optimum,
    // in fewer iterations than Gauss-Newton alone.
    let exact = solve(HessianMode::Exact, 0, None);
    let handed_over = solve(HessianMode::Exact, 5, None);
    eprintln!(
        "GN {} iterations, exact {}, exact after a warm-up of 5: {}",
        gn.iterations, exact.iterations, handed_over.iterations
    );
    assert_eq!(exact.status, SqpStatus::Converged);
    assert_eq!(handed_over.status, SqpStatus::Converged);
    assert!(
        (handed_over.objective - exact.objective).abs() < 1e-6,
        "{} vs {}",
        handed_over.objective,
        exact.objective
    );
    assert!(handed_over.iterations > 5);
    assert!(
        handed_over.iterations < gn.iterations,
        "{} against Gauss-Newton's {}",
        handed_over.iterations,
        gn.iterations
    );
}

/// The adaptive step damping changes the path, not the solution: on the unicycle (strongly
/// nonlinear penalties) the damped solve converges to the undamped optimum, in either Hessian
/// mode, and bad damping settings are refused by name. (That `None` leaves the solver as it
/// was is shown by every other test: their recorded iterates and optima are unchanged.)
#[test]
fn step_damping_changes_the_path_not_the_solution() {
    use ocp_sqp::StepDamping;
    let solve = |mode, damping: Option<StepDamping>| {
        let (problem, mut settings, x0) = unicycle::build(mode);
        settings.step_damping = damping;
        settings.max_iterations = 500;
        if damping.is_some() {
            // With damping only the KKT test ends the solve.
            settings.tol_kkt = 1e-8;
        }
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let report = solver.solve(0.0, &x0).unwrap().clone();
        (report, solver.states().to_vec())
    };
    for mode in [HessianMode::GaussNewton, HessianMode::Exact] {
        let (plain, xs_plain) = solve(mode, None);
        for damping in [
            StepDamping::default(),
            StepDamping {
                min: 1e-2,
                max: 1e2,
                increase: 10.0,
                decrease: 0.3,
            },
        ] {
            let (damped, xs_damped) = solve(mode, Some(damping));
            assert_eq!(damped.status, SqpStatus::Converged, "{mode:?} {damping:?}");
            eprintln!(
                "{mode:?} {damping:?}: {} iterations (undamped {}), KKT {:.1e} ({:.1e})",
                damped.iterations, plain.iterations, damped.kkt_residual, plain.kkt_residual
            );
            assert!(
                (damped.objective - plain.objective).abs() <= 1e-6 * plain.objective.abs().max(1.0),
                "{mode:?} {damping:?}: {} against {}",
                damped.objective,
                plain.objective
            );
            // The exact mode's undamped solve ends at a KKT residual of 2e-8: the trajectories
            // agree. (Gauss-Newton's stops on its step test at 4e-6, too loose to compare
            // states.)
            if mode == HessianMode::Exact {
                let dx = xs_damped
                    .iter()
                    .zip(&xs_plain)
                    .map(|(a, b)| (a - b).amax())
                    .fold(0.0, f64::max);
                assert!(dx <= 1e-5, "{mode:?} {damping:?}: states differ by {dx}");
            }
        }
    }
    let (problem, mut settings, _) = unicycle::build(HessianMode::GaussNewton);
    for (bad, name) in [
        (
            StepDamping {
                min: 0.0,
                ..StepDamping::default()
            },
            "step_damping.min",
        ),
        (
            StepDamping {
                max: 1e-9,
                ..StepDamping::default()
            },
            "step_damping.max",
        ),
        (
            StepDamping {
                increase: 1.0,
                ..StepDamping::default()
            },
            "step_damping.increase",
        ),
        (
            StepDamping {
                decrease: 1.0,
                ..StepDamping::default()
            },
            "step_damping.decrease",
        ),
    ] {
        settings.step_damping = Some(bad);
        let e = settings.validate().unwrap_err();
        assert_eq!(e.name, name);
    }
    settings.step_damping = None;
    assert!(SqpSolver::new(problem, settings).is_ok());
}

/// The unicycle's corridor `1 - y^2 >= 0`, its row scaled by `scale(px)`: by frozen row
/// scales (`frozen = true`: `1.5 + px` where the row is evaluated) or by the constant 1.5.
struct Corridor {
    frozen: bool,
}

impl ocp_core::ConstraintFn for Corridor {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        1
    }
    fn constraint<D: ocp_core::Scalar>(
        &self,
        _: &ocp_core::StageContext,
        x: &[D],
        _: &[D],
        h: &mut [D],
    ) {
        let row = -(x[1] * x[1]) + 1.0;
        h[0] = if self.frozen { row } else { row * 1.5 };
    }
    fn frozen_row_scales(
        &self,
        _: &ocp_core::StageContext,
        x: &[f64],
        _: &[f64],
        s: &mut [f64],
    ) -> bool {
        s[0] = 1.5 + x[0];
        self.frozen
    }
}

/// The unicycle (Gauss-Newton) with the corridor at every stage and at the terminal node.
fn unicycle_with_corridor(frozen: bool) -> (ocp_core::OcpProblem, SqpSettings, Vec<f64>) {
    let (mut problem, settings, x0) = unicycle::build(HessianMode::GaussNewton);
    problem
        .add_soft_constraint(
            "corridor",
            ocp_core::AutoDiff(Corridor { frozen }),
            ocp_core::RelaxedBarrier::new(0.05, 0.02).unwrap(),
        )
        .unwrap()
        .add_terminal_soft_constraint(
            "corridor_end",
            ocp_core::AutoDiff(Corridor { frozen }),
            ocp_core::RelaxedBarrier::new(0.05, 0.02).unwrap(),
        )
        .unwrap();
    (problem, settings, x0)
}

/// Row scales are frozen at a solve's first iterate: from the initial guess `x_k = 0` the
/// scaled corridor's solve (stage and terminal rows) is the one with the constant scale
/// `1.5 + 0`, although `px` runs to 5 along the way (scales refreshed at the iterates, or at
/// the line search's trial points, would make it another problem). The next solve takes the
/// scales at its own first iterate, the previous solution.
#[test]
fn frozen_row_scales_hold_for_a_whole_solve() {
    let solve = |frozen: bool| {
        let (problem, settings, x0) = unicycle_with_corridor(frozen);
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let first = solver.solve(0.0, &x0).unwrap().clone();
        let states = solver.states().to_vec();
        let second = solver.solve(0.0, &x0).unwrap().clone();
        (first, states, second)
    };
    let (scaled, scaled_states, scaled_again) = solve(true);
    let (constant, constant_states, constant_again) = solve(false);
    assert_eq!(scaled.status, SqpStatus::Converged, "{scaled:?}");
    assert_eq!(scaled.iterations, constant.iterations);
    assert_eq!(scaled.objective, constant.objective);
    assert_eq!(scaled_states, constant_states);
    assert!(scaled_states[60][0] > 4.9, "{:?}", scaled_states[60]);
    // Warm from the solution, the scaled problem's scales are now 1.5 + px (up to 6.5).
    assert!(
        (scaled_again.objective - constant_again.objective).abs() > 1e-3,
        "{} vs {}",
        scaled_again.objective,
        constant_again.objective
    );
}

/// A solve of no iteration reports the objective at the initial guess with the scales found
/// there: the same as the constant-scale twin's, on a fresh solver and on one whose earlier
/// solve froze other scales.
#[test]
fn a_solve_without_iterations_reports_with_the_scales_of_its_iterate() {
    let objective_at_guess = |frozen: bool, solve_first: bool| {
        let (problem, mut settings, x0) = unicycle_with_corridor(frozen);
        settings.max_iterations = 0;
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        if solve_first {
            solver.settings_mut().max_iterations = 200;
            solver.solve(0.0, &x0).unwrap();
            solver.settings_mut().max_iterations = 0;
            let n = solver.states().len();
            let states = vec![nalgebra::DVector::zeros(3); n];
            let inputs = vec![nalgebra::DVector::zeros(2); n - 1];
            solver.set_initial_guess(&states, &inputs).unwrap();
        }
        let report = solver.solve(0.0, &x0).unwrap();
        assert_eq!(report.iterations, 0);
        (report.objective, report.penalty)
    };
    let constant = objective_at_guess(false, false);
    assert_eq!(objective_at_guess(true, false), constant);
    assert_eq!(objective_at_guess(true, true), constant);
}

/// A hard box row with the constant scale 2 ([`ocp_core::Constraint::frozen_row_scales`]).
struct ScaledHardBox(ocp_core::BoxConstraint);

impl ocp_core::Constraint for ScaledHardBox {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn nh(&self) -> usize {
        self.0.nh()
    }
    fn value(
        &self,
        c: &ocp_core::StageContext,
        x: &[f64],
        u: &[f64],
        h: &mut [f64],
        s: &mut ocp_core::AdScratch,
    ) {
        self.0.value(c, x, u, h, s)
    }
    fn linear_approximation(
        &self,
        c: &ocp_core::StageContext,
        x: &[f64],
        u: &[f64],
        o: &mut ocp_core::ConstraintApprox,
        s: &mut ocp_core::AdScratch,
    ) {
        self.0.linear_approximation(c, x, u, o, s)
    }
    fn single_entry_rows(&self) -> Option<&[ocp_core::SingleEntryRow]> {
        self.0.single_entry_rows()
    }
    fn frozen_row_scales(
        &self,
        _: &ocp_core::StageContext,
        _: &[f64],
        _: &[f64],
        s: &mut [f64],
    ) -> bool {
        s.fill(2.0);
        true
    }
}

/// Hard rows take their scales where they are evaluated, the same at the stages (box rows)
/// and at the terminal node (general rows): the report reads `2 (y + 10)`.
#[test]
fn hard_rows_are_reported_with_their_scales_at_every_node() {
    let (mut problem, settings, x0) = unicycle::build(HessianMode::GaussNewton);
    let floor = || {
        ScaledHardBox(
            ocp_core::BoxConstraint::new(
                3,
                2,
                &[(ocp_core::BoundTarget::State(1), -10.0, f64::INFINITY)],
            )
            .unwrap(),
        )
    };
    problem
        .add_hard_constraint("floor", floor())
        .unwrap()
        .add_terminal_hard_constraint("floor_end", floor())
        .unwrap();
    let mut solver = SqpSolver::new(problem, settings).unwrap();
    let report = solver.solve(0.0, &x0).unwrap().clone();
    assert_eq!(report.status, SqpStatus::Converged, "{report:?}");
    let stage = &report.hard_constraints[0];
    let end = &report.terminal_hard_constraints[0];
    let ys = solver.states();
    let least_y = ys[..60].iter().map(|x| x[1]).fold(f64::INFINITY, f64::min);
    assert!(
        (stage.min_value - 2.0 * (least_y + 10.0)).abs() < 1e-9,
        "{stage:?}"
    );
    assert!(
        (end.min_value - 2.0 * (ys[60][1] + 10.0)).abs() < 1e-9,
        "{end:?}"
    );
}

/// `SqpReport::trial_points` counts every trial point of the line searches: the solve's count
/// equals the sum over its iterations of `1 + log2(1 / alpha_i)` (halving from the full step),
/// each `alpha_i` read from a fresh solve stopped after `i` iterations (the same iterates up to
/// there). The unicycle's cold solve shortens some of its steps; with full steps
/// (`LineSearch::FullStep`) there is one trial point an iteration.
#[test]
fn trial_points_count_every_point_the_line_search_tried() {
    let hessian = HessianMode::Exact;
    let solve = |max_iterations: usize, line_search: LineSearch| {
        let (problem, mut settings, x0) = unicycle::build(hessian);
        settings.max_iterations = max_iterations;
        settings.line_search = line_search;
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        solver.solve(0.0, &x0).unwrap().clone()
    };
    let full = solve(200, LineSearch::Filter);
    assert_eq!(full.status, SqpStatus::Converged, "{full:?}");
    assert_eq!(full.nonfinite_trials, 0);
    let mut expected = 0;
    let mut shortened = 0;
    for i in 1..=full.iterations {
        let r = solve(i, LineSearch::Filter);
        assert_eq!(r.iterations, i, "{r:?}");
        let halvings = (1.0 / r.step_length).log2().round() as usize;
        assert_eq!(
            r.step_length,
            0.5f64.powi(halvings as i32),
            "iteration {i}: {r:?}"
        );
        expected += 1 + halvings;
        shortened += usize::from(halvings > 0);
    }
    assert!(
        shortened > 0,
        "no step was shortened: the test shows nothing"
    );
    assert_eq!(full.trial_points, expected, "{full:?}");

    let r = solve(10, LineSearch::FullStep);
    assert_eq!(r.trial_points, r.iterations, "{r:?}");
}
