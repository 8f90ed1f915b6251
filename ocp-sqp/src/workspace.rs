//! Per-node storage, made once at set-up and overwritten by every iteration.

use nalgebra::{DMatrix, DVector};
use ocp_core::linalg::EigenWork;
use ocp_core::{
    AdScratch, CostApprox, DiscretizationBuffers, FlowJacobian, HessianBlock, NodeFlow, OcpProblem,
    SingleEntryRow, SoftConstraintBuffers,
};

/// Reference samples of one node (read by its terms through the stage context).
#[derive(Debug, Clone)]
pub(crate) struct NodeReference {
    pub x_ref: DVector<f64>,
    pub u_ref: DVector<f64>,
}

/// Everything one node needs to evaluate and differentiate its terms.
#[derive(Debug, Clone)]
pub(crate) struct NodeBuffers {
    pub step: FlowJacobian,
    pub disc: DiscretizationBuffers,
    pub scratch: AdScratch,
    pub term: CostApprox,
    pub total: CostApprox,
    pub soft: Vec<SoftConstraintBuffers>,
    /// Constraint values of each soft term at the last evaluated point.
    pub h: Vec<DVector<f64>>,
    pub dyn_hess: HessianBlock,
    pub block: DMatrix<f64>,
    /// Work space of the eigenvalue projection (exact-Hessian modes).
    pub eigen: EigenWork,
    pub f_value: DVector<f64>,
}

/// Time the terms of one node took in one solve ([`crate::SqpSettings::profile_terms`]).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct TermClock {
    /// In linearisations.
    pub derivatives: std::time::Duration,
    /// In trial-point evaluations.
    pub values: std::time::Duration,
}

/// Results of the last evaluation of one node.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct NodeValues {
    /// Sum of the node's costs (times `dt` at a stage node).
    pub cost: f64,
    /// Sum of the node's penalties (times `dt` at a stage node).
    pub penalty: f64,
    /// `|F(x_k, u_k) - x_{k+1}|_inf`.
    pub defect_inf: f64,
    /// `|F(x_k, u_k) - x_{k+1}|_1`.
    pub defect_l1: f64,
    /// What produced a non-finite value, if anything did.
    pub failure: Option<&'static str>,
    /// Eigenvalues raised by the projection.
    pub projected: usize,
}

#[derive(Debug, Clone)]
pub(crate) struct NodeEval {
    pub reference: NodeReference,
    pub buffers: NodeBuffers,
    pub values: NodeValues,
    /// Each term's time in this solve when profiling: a stage node's dynamics, costs and soft
    /// constraints, a terminal node's costs and soft constraints, in the problem's order.
    pub times: Vec<TermClock>,
    /// The dynamics' flow at the stage's start as its step's evaluation or linearisation left
    /// it, for the stage's costs and soft constraints in the same pass
    /// ([`ocp_core::StageContext::flow`]); cleared when the pass is over.
    pub flow: NodeFlow,
}

impl NodeEval {
    pub fn new(problem: &OcpProblem, terminal: bool) -> Self {
        let nx = problem.nx();
        let nu = if terminal { 0 } else { problem.nu() };
        let set = if terminal {
            &problem.terminal_constraints
        } else {
            &problem.stage_constraints
        };
        let soft = set.iter().map(|t| t.term().buffers(nx, nu)).collect();
        let costs = if terminal {
            problem.terminal_costs.len()
        } else {
            problem.stage_costs.len()
        };
        let clocks = usize::from(!terminal) + costs + set.len();
        let h = set.iter().map(|t| DVector::zeros(t.term().nh())).collect();
        let n = nx + nu;
        Self {
            reference: NodeReference {
                x_ref: DVector::zeros(nx),
                u_ref: DVector::zeros(nu),
            },
            buffers: NodeBuffers {
                step: FlowJacobian::zeros(nx, problem.nu()),
                disc: DiscretizationBuffers::new(nx, problem.nu()),
                scratch: problem.make_scratch(),
                term: CostApprox::zeros(nx, nu),
                total: CostApprox::zeros(nx, nu),
                soft,
                h,
                dyn_hess: HessianBlock::zeros(nx, nu),
                block: DMatrix::zeros(n, n),
                eigen: EigenWork::new(n),
                f_value: DVector::zeros(nx),
            },
            values: NodeValues::default(),
            times: vec![TermClock::default(); clocks],
            flow: NodeFlow::new(nx, nu),
        }
    }
}

/// The parts of a problem's structure that size the workspace; checked before every solve.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Structure {
    pub nx: usize,
    pub nu: usize,
    pub stage_costs: usize,
    pub terminal_costs: usize,
    pub stage_nh: Vec<usize>,
    pub terminal_nh: Vec<usize>,
    pub hard_nh: Vec<usize>,
    /// Each stage hard term's box rows at set-up (`None`: laid out as general rows): which rows
    /// are box bounds, and on which entries, is fixed then ([`crate::hard`]), so a boxed term
    /// swapped for one with other rows must be refused, not solved with the old layout. A term
    /// laid out as general rows is solved right whatever it declares later.
    pub hard_rows: Vec<Option<Vec<SingleEntryRow>>>,
    pub terminal_hard_nh: Vec<usize>,
    /// Length of the problem's parameter vector.
    pub n_params: usize,
}

impl Structure {
    pub fn of(problem: &OcpProblem) -> Self {
        Self {
            nx: problem.nx(),
            nu: problem.nu(),
            stage_costs: problem.stage_costs.len(),
            terminal_costs: problem.terminal_costs.len(),
            stage_nh: problem
                .stage_constraints
                .iter()
                .map(|t| t.term().nh())
                .collect(),
            terminal_nh: problem
                .terminal_constraints
                .iter()
                .map(|t| t.term().nh())
                .collect(),
            hard_nh: problem
                .hard_constraints
                .iter()
                .map(|t| t.term().nh())
                .collect(),
            hard_rows: problem
                .hard_constraints
                .iter()
                .map(|t| {
                    crate::hard::boxed_rows(t.term(), problem.nx(), problem.nu())
                        .map(<[SingleEntryRow]>::to_vec)
                })
                .collect(),
            terminal_hard_nh: problem
                .terminal_hard_constraints
                .iter()
                .map(|t| t.term().nh())
                .collect(),
            n_params: problem.parameters.len(),
        }
    }

    /// Compares without allocating.
    pub fn matches(&self, problem: &OcpProblem) -> bool {
        self.nx == problem.nx()
            && self.nu == problem.nu()
            && self.stage_costs == problem.stage_costs.len()
            && self.terminal_costs == problem.terminal_costs.len()
            && self.stage_nh.len() == problem.stage_constraints.len()
            && self.terminal_nh.len() == problem.terminal_constraints.len()
            && self
                .stage_nh
                .iter()
                .zip(problem.stage_constraints.iter())
                .all(|(n, t)| *n == t.term().nh())
            && self
                .terminal_nh
                .iter()
                .zip(problem.terminal_constraints.iter())
                .all(|(n, t)| *n == t.term().nh())
            && self.hard_nh.len() == problem.hard_constraints.len()
            && self.terminal_hard_nh.len() == problem.terminal_hard_constraints.len()
            && self
                .hard_nh
                .iter()
                .zip(problem.hard_constraints.iter())
                .all(|(n, t)| *n == t.term().nh())
            && self
                .hard_rows
                .iter()
                .zip(problem.hard_constraints.iter())
                .all(|(rows, t)| match rows {
                    Some(rows) => t.term().single_entry_rows() == Some(rows.as_slice()),
                    None => true,
                })
            && self
                .terminal_hard_nh
                .iter()
                .zip(problem.terminal_hard_constraints.iter())
                .all(|(n, t)| *n == t.term().nh())
    }
}
