//! Assembles the planner's optimal-control problem (SPEC 3.7-3.8) on `ocp-core`.

use nalgebra::DMatrix;
use ocp_core::{
    AutoDiff, BoundTarget, BoxConstraint, OcpError, OcpProblem, QuadraticTrackingCost,
    ReferenceTrajectory, RelaxedBarrier,
};

use super::config::{ConstraintFamily, PlannerConfig};
use super::model::{
    ClfConstraint, ClfYield, ObjectCbf, ObjectModel, ParamLayout, PlannerDynamics, RobotCbf,
    TerminalClearance,
};
use super::spacing::RobotSpacing;

/// Names of the problem's terms, for switching them with `TermSet::set_active`.
pub struct TermNames;

impl TermNames {
    /// Stage tracking cost (Q, Qd, R).
    pub const TRACKING: &'static str = "tracking";
    /// Terminal cost (Qf).
    pub const TERMINAL: &'static str = "terminal";
    /// Input and contact-point bounds (input bounds only when they are hard).
    pub const BOUNDS: &'static str = "bounds";
    /// The contact-point range, a separate penalty when the input bounds are hard.
    pub const CONTACT_RANGE: &'static str = "contact_range";
    /// Control Lyapunov function.
    pub const CLF: &'static str = "clf";
    /// Object-obstacle barriers.
    pub const OBJECT_CBF: &'static str = "object_cbf";
    /// Robot-obstacle barriers.
    pub const ROBOT_CBF: &'static str = "robot_cbf";
    /// Footprint spacing of robots on shared or adjacent faces (`planner::spacing`).
    pub const ROBOT_SPACING: &'static str = "robot_spacing";
    /// Clearance barriers at the terminal node (closed-loop planner only, off in B1).
    pub const TERMINAL_CLEARANCE: &'static str = "terminal_clearance";
}

/// The team and the obstacles as the planner sees them.
#[derive(Debug, Clone)]
pub struct PlannerLayout {
    /// Object model with the contact sites.
    pub model: ObjectModel,
    /// Barrier radius `R_jm` of each obstacle.
    pub object_radii: Vec<f64>,
    /// Barrier radius `R_jr` of obstacle `j` for robot `i`, at `[i][j]`.
    pub robot_radii: Vec<Vec<f64>>,
    /// Largest push of each robot (N).
    pub f_max: Vec<f64>,
    /// Allowed `[d_lo, d_hi]` of each robot.
    pub d_range: Vec<[f64; 2]>,
    /// Footprint `[length, width]` of each robot (m), for the spacing constraints; `None`
    /// (B1) has none.
    pub robot_footprints: Option<Vec<[f64; 2]>>,
}

impl PlannerLayout {
    /// Number of obstacles.
    pub fn obstacles(&self) -> usize {
        self.object_radii.len()
    }

    /// The parameter layout.
    pub fn params(&self) -> ParamLayout {
        ParamLayout {
            obstacles: self.obstacles(),
        }
    }
}

/// The planner's OCP: dynamics (RK4), tracking and terminal costs, and the four penalised
/// families, each active according to `config` (inactive terms stay in the problem, so a user
/// can switch them on later). The reference is left constant at zero and the parameters at
/// zero: the planner fills them every tick.
///
/// # Errors
/// When a weight or penalty parameter is invalid.
pub fn build_problem(
    config: &PlannerConfig,
    layout: &PlannerLayout,
) -> Result<OcpProblem, OcpError> {
    let model = &layout.model;
    let (nx, nu, nr) = (model.nx(), model.nu(), model.robots());
    let mut problem = OcpProblem::new(AutoDiff(PlannerDynamics(model.clone())));

    let mut qd = config.q.to_vec();
    qd.extend(std::iter::repeat_n(config.qd, nr));
    // The lagged sliding speeds, when the model has them, are not tracked.
    qd.resize(nx, 0.0);
    problem.add_stage_cost(
        TermNames::TRACKING,
        QuadraticTrackingCost::diagonal(
            &qd,
            &(0..nu)
                .map(|i| match config.r_force {
                    Some(rf) if i < nr => rf,
                    _ => config.r,
                })
                .collect::<Vec<_>>(),
        )?,
    )?;
    let mut qf = config.qf.to_vec();
    qf.resize(nx, 0.0);
    problem.add_terminal_cost(
        TermNames::TERMINAL,
        QuadraticTrackingCost::terminal(DMatrix::from_diagonal(&nalgebra::DVector::from_vec(qf)))?,
    )?;

    let hard = |f: ConstraintFamily| config.is_hard(f);
    let mut inputs = Vec::with_capacity(2 * nr);
    for i in 0..nr {
        inputs.push((BoundTarget::Input(i), 0.0, layout.f_max[i]));
    }
    for i in 0..nr {
        inputs.push((BoundTarget::Input(nr + i), -config.v_max, config.v_max));
    }
    let contact: Vec<_> = (0..nr)
        .map(|i| {
            (
                BoundTarget::State(6 + i),
                layout.d_range[i][0],
                layout.d_range[i][1],
            )
        })
        .collect();
    let bounds_penalty = RelaxedBarrier::new(config.bound_rho, config.bound_eps)?;
    if hard(ConstraintFamily::Bounds) {
        // Hard input bounds; the contact range (a state bound, which the measured initial
        // state may already violate) stays a penalty.
        problem.add_hard_constraint(TermNames::BOUNDS, BoxConstraint::new(nx, nu, &inputs)?)?;
        problem.add_soft_constraint(
            TermNames::CONTACT_RANGE,
            BoxConstraint::new(nx, nu, &contact)?,
            bounds_penalty,
        )?;
    } else {
        let mut bounds = inputs[..nr].to_vec();
        bounds.extend_from_slice(&contact);
        bounds.extend_from_slice(&inputs[nr..]);
        problem.add_soft_constraint(
            TermNames::BOUNDS,
            BoxConstraint::new(nx, nu, &bounds)?,
            bounds_penalty,
        )?;
    }
    if let Some(footprints) = &layout.robot_footprints {
        let spacing = RobotSpacing::new(
            &model.sites,
            footprints,
            &layout.d_range,
            config.robot_spacing_margin_m,
            nx,
            nu,
        );
        if config.robot_spacing && !spacing.rows().is_empty() {
            problem.add_soft_constraint(
                TermNames::ROBOT_SPACING,
                AutoDiff(spacing),
                RelaxedBarrier::new(config.bound_rho, config.bound_eps)?,
            )?;
        }
    }
    let clf = AutoDiff(ClfConstraint {
        model: model.clone(),
        k_d: [config.k_d; 3],
        yield_to_barriers: (config.clf_yield < 1.0 && layout.obstacles() > 0).then(|| ClfYield {
            weight: config.clf_yield,
            distance_m: config.clf_yield_distance_m,
            object_radii: layout.object_radii.clone(),
            robot_radii: layout.robot_radii.clone(),
        }),
    });
    if hard(ConstraintFamily::Clf) {
        if config.clf {
            problem.add_hard_constraint(TermNames::CLF, clf)?;
        }
    } else {
        problem.add_soft_constraint(
            TermNames::CLF,
            clf,
            RelaxedBarrier::new(config.clf_rho, config.clf_eps)?,
        )?;
        problem
            .stage_constraints
            .set_active(TermNames::CLF, config.clf)?;
    }
    if layout.obstacles() > 0 {
        let object_cbf = AutoDiff(ObjectCbf {
            model: model.clone(),
            radii: layout.object_radii.clone(),
            alpha: config.cbf_alpha,
            beta: config.cbf_beta,
        });
        let robot_cbf = AutoDiff(RobotCbf {
            model: model.clone(),
            radii: layout.robot_radii.clone(),
            alpha: config.cbf_alpha,
            saturation: config.robot_cbf_saturation,
        });
        let cbf_penalty = RelaxedBarrier::new(config.cbf_rho, config.cbf_eps)?;
        if hard(ConstraintFamily::ObjectCbf) {
            if config.object_cbf {
                problem.add_hard_constraint(TermNames::OBJECT_CBF, object_cbf)?;
            }
        } else {
            problem.add_soft_constraint(TermNames::OBJECT_CBF, object_cbf, cbf_penalty)?;
            problem
                .stage_constraints
                .set_active(TermNames::OBJECT_CBF, config.object_cbf)?;
        }
        if hard(ConstraintFamily::RobotCbf) {
            if config.robot_cbf {
                problem.add_hard_constraint(TermNames::ROBOT_CBF, robot_cbf)?;
            }
        } else {
            problem.add_soft_constraint(TermNames::ROBOT_CBF, robot_cbf, cbf_penalty)?;
            problem
                .stage_constraints
                .set_active(TermNames::ROBOT_CBF, config.robot_cbf)?;
        }
        if config.terminal_clearance && (config.object_cbf || config.robot_cbf) {
            let on = |flag: bool, v: &Vec<f64>| if flag { v.clone() } else { Vec::new() };
            problem.add_terminal_soft_constraint(
                TermNames::TERMINAL_CLEARANCE,
                AutoDiff(TerminalClearance {
                    model: model.clone(),
                    object_radii: on(config.object_cbf, &layout.object_radii),
                    robot_radii: layout
                        .robot_radii
                        .iter()
                        .map(|r| on(config.robot_cbf, r))
                        .collect(),
                }),
                RelaxedBarrier::new(config.cbf_rho, config.cbf_eps)?,
            )?;
        }
    }
    set_barrier_exact_curvature(&mut problem, false);
    problem.reference = ReferenceTrajectory::constant(&vec![0.0; nx], &vec![0.0; nu])?;
    problem.parameters = vec![0.0; layout.params().len()];
    problem.validate()?;
    Ok(problem)
}

/// Whether the exact-Hessian modes take the penalised obstacle barriers' own curvature
/// (`SoftConstraint::exact_curvature`): the stage terms [`TermNames::OBJECT_CBF`] and
/// [`TermNames::ROBOT_CBF`] (the terminal clearance and the robots' spacing, which B1 does not
/// have, keep theirs). [`build_problem`] switches it off: on B1 their
/// curvature is 0.1-2 % (robot barriers 0.2-0.7 %) of the stage Hessian against up to 6 times it
/// for the CLF's, the cold solve converges in the same 18 iterations to the same optimum
/// without it, and the objective-exact iteration takes half the instructions
/// (docs/performance.md, session 19). Only the exact modes see a difference: the Gauss-Newton
/// iterations of the closed loop never read it.
pub fn set_barrier_exact_curvature(problem: &mut OcpProblem, on: bool) {
    for name in [TermNames::OBJECT_CBF, TermNames::ROBOT_CBF] {
        if let Ok(term) = problem.stage_constraints.get_mut(name) {
            term.term_mut().set_exact_curvature(on);
        }
    }
}
