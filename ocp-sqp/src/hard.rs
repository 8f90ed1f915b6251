//! Hard constraints in the SQP: linearised into the inequality rows of the QP subproblem,
//! which the interior-point LQ solver ([`crate::ipm`]) solves instead of the plain Riccati
//! recursion.
//!
//! At a node, the hard terms' values stack into one block of general rows,
//! `h(x, u) + dh/dx dx + dh/du du >= 0`, i.e. `C = dh/dx`, `D = dh/du`, `lb = -h`, `ub = +inf`;
//! a switched-off term keeps its rows with `lb = -inf` (no side), so switching allocates
//! nothing. A stage term whose rows each read one entry ([`Constraint::single_entry_rows`], a
//! [`ocp_core::BoxConstraint`]) becomes box bounds of the QP instead: `h + c dz_j >= 0` is
//! `dz_j >= -h / c` (`c > 0`) or `dz_j <= -h / c` (`c < 0`), which the interior-point solver
//! folds into the diagonal of the stage Hessian, with no `C` and `D` products.

use crate::ipm::{
    BoxBounds, ColdStart, ConstrainedLq, ConstrainedLqStage, ConstrainedLqTerminal, Inequalities,
    IpmError, IpmSettings, IpmSolver, IpmStatus, RowKind, RowRef,
};
use crate::report::{ConstraintRef, Failure};

/// [`Failure::what`] of a hard-constraint QP without a feasible point.
pub(crate) const INFEASIBLE_QP: &str = "hard constraints infeasible (QP)";
use crate::riccati::{LqStage, LqTerminal};
use crate::workspace::NodeEval;
use nalgebra::{DMatrix, DVector};
use ocp_core::linalg::{all_finite, gemv, Op};
use ocp_core::{
    BoundTarget, Constraint, ConstraintApprox, OcpProblem, SingleEntryRow, StageContext,
};

/// Where a stage term's rows sit in the QP's inequalities.
#[derive(Debug, Clone)]
enum TermRows {
    /// General rows from this row of `C` and `D` on.
    General(usize),
    /// One box bound per row (as the term's rows are ordered).
    Boxed(Vec<BoxRow>),
}

/// A single-entry row as a box bound: `slot` of the state (or input) bounds, `dh/dz`.
#[derive(Debug, Clone, Copy)]
struct BoxRow {
    state: bool,
    slot: usize,
    coefficient: f64,
}

/// The single-entry rows of `c` when the QP takes them as box bounds: one a row of `h`, each
/// on an existing entry with a non-zero coefficient (`None` lays the term out as general rows).
pub(crate) fn boxed_rows(c: &dyn Constraint, nx: usize, nu: usize) -> Option<&[SingleEntryRow]> {
    let rows = c.single_entry_rows()?;
    if rows.len() != c.nh()
        || rows
            .iter()
            .any(|r| r.coefficient == 0.0 || !r.target.fits(nx, nu))
    {
        return None;
    }
    Some(rows)
}

/// The rows of `c` as box bounds ([`boxed_rows`]); pushes their targets onto `state_idx` and
/// `input_idx`.
fn box_rows(
    c: &dyn Constraint,
    nx: usize,
    nu: usize,
    state_idx: &mut Vec<usize>,
    input_idx: &mut Vec<usize>,
) -> Option<Vec<BoxRow>> {
    let rows = boxed_rows(c, nx, nu)?;
    Some(
        rows.iter()
            .map(|r| match r.target {
                BoundTarget::State(j) => {
                    state_idx.push(j);
                    BoxRow {
                        state: true,
                        slot: state_idx.len() - 1,
                        coefficient: r.coefficient,
                    }
                }
                BoundTarget::Input(j) => {
                    input_idx.push(j);
                    BoxRow {
                        state: false,
                        slot: input_idx.len() - 1,
                        coefficient: r.coefficient,
                    }
                }
            })
            .collect(),
    )
}

/// QP data, solver and per-node storage of the hard constraints.
pub(crate) struct HardConstraints {
    pub qp: ConstrainedLq,
    pub ipm: IpmSolver,
    /// Linearisation scratch per stage term and per terminal term.
    lin: Vec<ConstraintApprox>,
    lin_terminal: Vec<ConstraintApprox>,
    /// Values of every term at every node at the last evaluation (`h[N]` holds the terminal
    /// terms).
    pub h: Vec<Vec<DVector<f64>>>,
    zero_x0: Vec<f64>,
    /// Where each stage term's rows are (terminal terms are always general rows).
    layout: Vec<TermRows>,
    /// Whether the last QP solve succeeded (its multipliers can seed the next solve).
    last_qp_solved: bool,
    /// Interior-point iterations of the last QP solve.
    last_qp_iterations: usize,
}

/// Violation of the hard constraints: `sum max(0, -h)` and `max max(0, -h)` over active terms.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Violation {
    pub l1: f64,
    pub inf: f64,
}

fn rows(set: &ocp_core::TermSet<dyn ocp_core::Constraint>) -> usize {
    set.iter().map(|t| t.term().nh()).sum()
}

impl HardConstraints {
    /// Storage for `n` stages; `None` when the problem has no hard constraint.
    pub fn new(problem: &OcpProblem, n: usize) -> Result<Option<Self>, IpmError> {
        if !problem.has_hard_constraints() {
            return Ok(None);
        }
        let (nx, nu) = (problem.nx(), problem.nu());
        let (mut state_idx, mut input_idx) = (Vec::new(), Vec::new());
        let mut nc = 0;
        let layout: Vec<TermRows> = problem
            .hard_constraints
            .iter()
            .map(|t| {
                let c = t.term();
                match box_rows(c, nx, nu, &mut state_idx, &mut input_idx) {
                    Some(b) => TermRows::Boxed(b),
                    None => {
                        nc += c.nh();
                        TermRows::General(nc - c.nh())
                    }
                }
            })
            .collect();
        let nct = rows(&problem.terminal_hard_constraints);
        let general = |nc: usize, nu: usize| {
            Inequalities::general(
                DMatrix::zeros(nc, nx),
                DMatrix::zeros(nc, nu),
                &vec![f64::NEG_INFINITY; nc],
                &vec![f64::INFINITY; nc],
            )
        };
        let unbounded = |idx: &Vec<usize>| {
            let n = idx.len();
            BoxBounds::new(
                idx.clone(),
                &vec![f64::NEG_INFINITY; n],
                &vec![f64::INFINITY; n],
            )
        };
        let stage = ConstrainedLqStage {
            lq: LqStage::zeros(nx, nu),
            ineq: general(nc, nu)
                .with_state_bounds(unbounded(&state_idx))
                .with_input_bounds(unbounded(&input_idx)),
        };
        let terminal = ConstrainedLqTerminal {
            lq: LqTerminal::zeros(nx),
            ineq: general(nct, 0),
        };
        let qp = ConstrainedLq {
            stages: vec![stage; n],
            terminal,
        };
        let ipm = IpmSolver::new(&qp, IpmSettings::default())?;
        let stage_h: Vec<DVector<f64>> = problem
            .hard_constraints
            .iter()
            .map(|t| DVector::zeros(t.term().nh()))
            .collect();
        let mut h = vec![stage_h; n];
        h.push(
            problem
                .terminal_hard_constraints
                .iter()
                .map(|t| DVector::zeros(t.term().nh()))
                .collect(),
        );
        Ok(Some(Self {
            qp,
            ipm,
            lin: problem
                .hard_constraints
                .iter()
                .map(|t| ConstraintApprox::zeros(t.term().nh(), nx, nu))
                .collect(),
            lin_terminal: problem
                .terminal_hard_constraints
                .iter()
                .map(|t| ConstraintApprox::zeros(t.term().nh(), nx, 0))
                .collect(),
            h,
            zero_x0: vec![0.0; nx],
            layout,
            last_qp_solved: false,
            last_qp_iterations: 0,
        }))
    }

    /// Evaluates (and with `linearize`, linearises into the QP rows) every hard term along
    /// `xs`, `us`. Returns the violation, or the node where a value was not finite.
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &mut self,
        problem: &OcpProblem,
        nodes: &mut [NodeEval],
        terminal: &mut NodeEval,
        xs: &[DVector<f64>],
        us: &[DVector<f64>],
        t0: f64,
        dt: f64,
        linearize: bool,
    ) -> Result<Violation, Failure> {
        let n = nodes.len();
        let mut v = Violation::default();
        for k in 0..=n {
            let (node, set, lins) = if k < n {
                (&mut nodes[k], &problem.hard_constraints, &mut self.lin)
            } else {
                (
                    &mut *terminal,
                    &problem.terminal_hard_constraints,
                    &mut self.lin_terminal,
                )
            };
            let ctx = StageContext {
                t: t0 + k as f64 * dt,
                k,
                dt,
                params: &problem.parameters,
                x_ref: node.reference.x_ref.as_slice(),
                u_ref: node.reference.u_ref.as_slice(),
                node_flow: None,
            };
            let x = xs[k].as_slice();
            let u: &[f64] = if k < n { us[k].as_slice() } else { &[] };
            let ineq = if k < n {
                &mut self.qp.stages[k].ineq
            } else {
                &mut self.qp.terminal.ineq
            };
            let mut row = 0;
            for (j, term) in set.iter().enumerate() {
                let c = term.term();
                let hj = &mut self.h[k][j];
                let boxed = match self.layout.get(j) {
                    Some(TermRows::Boxed(b)) if k < n => Some(b),
                    Some(TermRows::General(r)) if k < n => {
                        row = *r;
                        None
                    }
                    _ => None,
                };
                if !term.active() {
                    // Switched off: not evaluated (a term that fails where it is not enforced
                    // must not fail the solve); its rows are unbounded and carry no data, and
                    // its report reads "nowhere active" (+inf).
                    hj.fill(f64::INFINITY);
                    if linearize {
                        if let Some(b) = boxed {
                            for br in b.iter() {
                                let bounds = if br.state {
                                    &mut ineq.state_bounds
                                } else {
                                    &mut ineq.input_bounds
                                };
                                bounds.lb[br.slot] = f64::NEG_INFINITY;
                                bounds.ub[br.slot] = f64::INFINITY;
                            }
                        } else {
                            for i in 0..c.nh() {
                                for m in 0..x.len() {
                                    ineq.C[(row + i, m)] = 0.0;
                                }
                                for m in 0..u.len() {
                                    ineq.D[(row + i, m)] = 0.0;
                                }
                                ineq.lb[row + i] = f64::NEG_INFINITY;
                            }
                        }
                    }
                } else if let Some(b) = boxed {
                    c.value(&ctx, x, u, hj.as_mut_slice(), &mut node.buffers.scratch);
                    if linearize {
                        for (br, &h) in b.iter().zip(hj.iter()) {
                            let edge = -h / br.coefficient;
                            let (lb, ub) = if !edge.is_finite() {
                                (f64::NEG_INFINITY, f64::INFINITY)
                            } else if br.coefficient > 0.0 {
                                (edge, f64::INFINITY)
                            } else {
                                (f64::NEG_INFINITY, edge)
                            };
                            let bounds = if br.state {
                                &mut ineq.state_bounds
                            } else {
                                &mut ineq.input_bounds
                            };
                            bounds.lb[br.slot] = lb;
                            bounds.ub[br.slot] = ub;
                        }
                    }
                    // The bounds above are those of the scaled rows as well (`-s h / (s c)` is
                    // `-h / c`); the values, which the merit, the filter and the report read,
                    // are scaled as the general rows' are.
                    scale_values(c, &ctx, x, u, hj.as_mut_slice(), &mut node.buffers.scratch);
                } else if linearize {
                    let lin = &mut lins[j];
                    c.linear_approximation(&ctx, x, u, lin, &mut node.buffers.scratch);
                    let scales = node.buffers.scratch.reals(c.nh());
                    if c.frozen_row_scales(&ctx, x, u, scales) {
                        // Rows `s_i h_i`, the scales taken where the rows are evaluated.
                        for (i, &s) in scales.iter().enumerate() {
                            lin.h[i] *= s;
                            for m in 0..x.len() {
                                lin.dhdx[(i, m)] *= s;
                            }
                            for m in 0..u.len() {
                                lin.dhdu[(i, m)] *= s;
                            }
                        }
                    }
                    hj.copy_from(&lin.h);
                    let finite = all_finite(lin.dhdx.as_slice()) && all_finite(lin.dhdu.as_slice());
                    if !finite {
                        return Err(Failure {
                            term: Some(term.name().to_owned()),
                            derivative: all_finite(lin.h.as_slice()),
                            ..Failure::at(k, "hard constraint")
                        });
                    }
                    for i in 0..c.nh() {
                        for m in 0..x.len() {
                            ineq.C[(row + i, m)] = lin.dhdx[(i, m)];
                        }
                        for m in 0..u.len() {
                            ineq.D[(row + i, m)] = lin.dhdu[(i, m)];
                        }
                        ineq.lb[row + i] = -lin.h[i];
                    }
                } else {
                    c.value(&ctx, x, u, hj.as_mut_slice(), &mut node.buffers.scratch);
                    scale_values(c, &ctx, x, u, hj.as_mut_slice(), &mut node.buffers.scratch);
                }
                if term.active() && hj.iter().any(|h| !h.is_finite()) {
                    return Err(Failure {
                        term: Some(term.name().to_owned()),
                        ..Failure::at(k, "hard constraint")
                    });
                }
                if term.active() {
                    for &h in hj.iter() {
                        let viol = (-h).max(0.0);
                        v.l1 += viol;
                        v.inf = v.inf.max(viol);
                    }
                }
                if boxed.is_none() {
                    row += c.nh();
                }
            }
        }
        Ok(v)
    }

    /// Copies the LQ data of the SQP into the QP.
    pub fn load_lq(&mut self, lq: &[LqStage], lq_terminal: &LqTerminal) {
        for (s, l) in self.qp.stages.iter_mut().zip(lq) {
            let t = &mut s.lq;
            t.A.copy_from(&l.A);
            t.B.copy_from(&l.B);
            t.b.copy_from(&l.b);
            t.Q.copy_from(&l.Q);
            t.S.copy_from(&l.S);
            t.R.copy_from(&l.R);
            t.q.copy_from(&l.q);
            t.r.copy_from(&l.r);
        }
        self.qp.terminal.lq.Q.copy_from(&lq_terminal.Q);
        self.qp.terminal.lq.q.copy_from(&lq_terminal.q);
    }

    /// Called at the start of every SQP solve, with the QP tolerance and cold start of the
    /// solve (`SqpSettings::qp_tolerance`, `SqpSettings::qp_cold_start`). With `keep_duals`
    /// (and a previous QP solved successfully) the first QP starts from a zero step and the
    /// last QP's multipliers (an MPC tick: the problem moved a little); otherwise from a cold
    /// start.
    pub fn start_solve(&mut self, keep_duals: bool, tolerance: f64, cold_start: ColdStart) {
        let warm = keep_duals && self.last_qp_solved;
        let settings = self.ipm.settings_mut();
        settings.warm_start = warm;
        settings.cold_start = cold_start;
        settings.tol_primal = tolerance;
        settings.tol_dual = tolerance;
        settings.tol_mu = tolerance;
        if warm {
            self.ipm.zero_primal_guess();
        }
    }

    /// Solves the QP subproblem (from `dx_0 = 0`), warm-started from the previous QP of the
    /// same SQP solve: measured on the unicycle and cart-pole hard-limit problems, 234 -> 150,
    /// 219 -> 217, 406 -> 387, 1278 -> 651, 254 -> 232 interior-point iterations per SQP
    /// solve, never more, with the same SQP iterates (measured with the unit cold start, before
    /// `SqpSettings::qp_cold_start`). On failure, the node and what failed.
    pub fn solve_qp(&mut self) -> Result<(), Failure> {
        let res = self
            .ipm
            .solve(&self.qp, &self.zero_x0)
            .map(|r| (r.status, r.infeasible_row, r.failed_stage, r.iterations));
        self.last_qp_iterations = res.as_ref().map_or(0, |r| r.3);
        let res = res.map(|r| (r.0, r.1, r.2));
        // Later QPs of the same SQP solve start from this one's step and multipliers.
        self.ipm.settings_mut().warm_start = true;
        self.last_qp_solved =
            matches!(res, Ok((IpmStatus::Solved | IpmStatus::AlmostSolved, _, _)));
        match res {
            Err(_) => Err(Failure::at(0, "hard-constraint QP data")),
            Ok((status, infeasible_row, failed_stage)) => match status {
                IpmStatus::Solved | IpmStatus::AlmostSolved => Ok(()),
                IpmStatus::PrimalInfeasible => Err(Failure {
                    constraint: infeasible_row.and_then(|row| self.locate(row)),
                    ..Failure::at(
                        infeasible_row.map(|row| row.stage).unwrap_or(0),
                        INFEASIBLE_QP,
                    )
                }),
                IpmStatus::NumericalFailure => {
                    Err(Failure::at(failed_stage.unwrap_or(0), "interior point"))
                }
                IpmStatus::MaxIterations => Err(Failure::at(0, "interior point: iteration limit")),
                IpmStatus::DualInfeasible => Err(Failure::at(
                    0,
                    "interior point: unbounded QP (dual infeasible)",
                )),
            },
        }
    }

    /// The hard term and its row behind the QP row `r` (`None` for a row no term owns).
    fn locate(&self, r: RowRef) -> Option<ConstraintRef> {
        let n = self.h.len() - 1;
        if r.stage >= n {
            // Terminal terms are general rows, in the set's order.
            if r.kind != RowKind::General {
                return None;
            }
            let mut start = 0;
            for (j, hj) in self.h[n].iter().enumerate() {
                if r.row < start + hj.len() {
                    return Some(ConstraintRef {
                        terminal: true,
                        term: j,
                        row: r.row - start,
                    });
                }
                start += hj.len();
            }
            return None;
        }
        for (j, rows) in self.layout.iter().enumerate() {
            match rows {
                TermRows::General(start) if r.kind == RowKind::General => {
                    let nh = self.h[r.stage][j].len();
                    if r.row >= *start && r.row < start + nh {
                        return Some(ConstraintRef {
                            terminal: false,
                            term: j,
                            row: r.row - start,
                        });
                    }
                }
                TermRows::Boxed(b) if r.kind != RowKind::General => {
                    let state = r.kind == RowKind::StateBound;
                    if let Some(i) = b
                        .iter()
                        .position(|br| br.state == state && br.slot == r.row)
                    {
                        return Some(ConstraintRef {
                            terminal: false,
                            term: j,
                            row: i,
                        });
                    }
                }
                _ => {}
            }
        }
        None
    }

    /// Interior-point iterations of the last QP solve (0 if its data were rejected).
    pub fn last_qp_iterations(&self) -> usize {
        self.last_qp_iterations
    }

    /// Largest multiplier of the last QP solve.
    pub fn multiplier_inf(&self) -> f64 {
        let n = self.qp.stages.len();
        (0..=n)
            .map(|k| {
                let general = self.ipm.general_multipliers(k).amax();
                if k < n {
                    general
                        .max(self.ipm.state_bound_multipliers(k).amax())
                        .max(self.ipm.input_bound_multipliers(k).amax())
                } else {
                    general
                }
            })
            .fold(0.0, f64::max)
    }

    /// KKT residual with the hard-constraint multipliers of the last QP solve:
    /// `lambda_N = q_N - C_N'y_N`, `lambda_k = q_k - C_k'y_k + A_k'lambda_{k+1}`, residual
    /// `max_k |r_k - D_k'y_k + B_k'lambda_{k+1}|_inf`, and the complementarity of every row at
    /// the current point (`|y| times` the slack of the side `y` belongs to). Without the
    /// latter, multipliers of an earlier solve whose rows had since been loosened or switched
    /// off passed the test at iteration 0 and returned the old solution as converged.
    pub fn kkt(
        &self,
        lq: &[LqStage],
        lq_terminal: &LqTerminal,
        adjoint: &mut [DVector<f64>],
    ) -> f64 {
        let n = lq.len();
        adjoint[n].copy_from(&lq_terminal.q);
        let t = &self.qp.terminal.ineq;
        gemv(
            adjoint[n].as_mut_slice(),
            -1.0,
            &t.C,
            Op::T,
            self.ipm.general_multipliers(n).as_slice(),
            1.0,
        );
        let mut kkt: f64 = 0.0;
        for k in (0..n).rev() {
            let (head, tail) = adjoint.split_at_mut(k + 1);
            let next = &tail[0];
            let a = &mut head[k];
            let y = self.ipm.general_multipliers(k).as_slice();
            let ineq = &self.qp.stages[k].ineq;
            a.copy_from(&lq[k].q);
            gemv(a.as_mut_slice(), 1.0, &lq[k].A, Op::T, next.as_slice(), 1.0);
            gemv(a.as_mut_slice(), -1.0, &ineq.C, Op::T, y, 1.0);
            let (ybx, ybu) = (
                self.ipm.state_bound_multipliers(k),
                self.ipm.input_bound_multipliers(k),
            );
            for (&j, &yb) in ineq.state_bounds.idx.iter().zip(ybx.iter()) {
                a[j] -= yb;
            }
            let b = &lq[k].B;
            for j in 0..b.ncols() {
                let mut g = lq[k].r[j];
                for i in 0..b.nrows() {
                    g += b[(i, j)] * next[i];
                }
                for i in 0..ineq.D.nrows() {
                    g -= ineq.D[(i, j)] * y[i];
                }
                for (&jb, &yb) in ineq.input_bounds.idx.iter().zip(ybu.iter()) {
                    if jb == j {
                        g -= yb;
                    }
                }
                kkt = kkt.max(g.abs());
            }
        }
        // Complementarity at the current point (the QP's zero step): a row's net multiplier
        // `y = lam_lower - lam_upper` times the slack of the side it belongs to, `-lb` for the
        // lower side and `ub` for the upper one (infinite where that side does not exist, as
        // for a row loosened or switched off since the multipliers were computed).
        for k in 0..=n {
            let ineq = if k < n {
                &self.qp.stages[k].ineq
            } else {
                &self.qp.terminal.ineq
            };
            let comp = |y: f64, lb: f64, ub: f64| -> f64 {
                if y > 0.0 {
                    y * -lb
                } else if y < 0.0 {
                    -y * ub
                } else {
                    0.0
                }
            };
            let y = self.ipm.general_multipliers(k);
            for (i, &yi) in y.iter().enumerate() {
                kkt = kkt.max(comp(yi, ineq.lb[i], ineq.ub[i]).abs());
            }
            let b = &ineq.state_bounds;
            for (i, &yi) in self.ipm.state_bound_multipliers(k).iter().enumerate() {
                kkt = kkt.max(comp(yi, b.lb[i], b.ub[i]).abs());
            }
            if k < n {
                let b = &ineq.input_bounds;
                for (i, &yi) in self.ipm.input_bound_multipliers(k).iter().enumerate() {
                    kkt = kkt.max(comp(yi, b.lb[i], b.ub[i]).abs());
                }
            }
        }
        kkt
    }
}

/// Multiplies a hard constraint's values `h` at `(x, u)` by its row scales there, if it has
/// any ([`ocp_core::Constraint::frozen_row_scales`]).
fn scale_values(
    c: &dyn ocp_core::Constraint,
    ctx: &ocp_core::StageContext,
    x: &[f64],
    u: &[f64],
    h: &mut [f64],
    scratch: &mut ocp_core::AdScratch,
) {
    let scales = scratch.reals(h.len());
    if c.frozen_row_scales(ctx, x, u, scales) {
        for (h, &s) in h.iter_mut().zip(scales.iter()) {
            *h *= s;
        }
    }
}
