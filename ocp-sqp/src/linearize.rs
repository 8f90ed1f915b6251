//! Evaluation and linearisation of the nodes: the stage-wise work, a term at a time over a
//! block of stages (blocks may run in parallel), and the terminal node.

use crate::riccati::{LqStage, LqTerminal};
use crate::settings::HessianMode;
use crate::workspace::{NodeBuffers, NodeEval, NodeValues, TermClock};
use nalgebra::DVector;
use ocp_core::linalg::{all_finite, axpy_matrix, copy, project_to_min_eigenvalue};
use ocp_core::{
    discrete_jacobian, discrete_jacobian_recording_flow, discrete_step,
    discrete_step_recording_flow, AdScratch, Curvature, NodeFlow, OcpProblem, PenaltyValue,
    SoftConstraint, StageContext, Term,
};
use std::time::{Duration, Instant};

/// What a node evaluation needs besides the node's own storage.
pub(crate) struct NodeInput<'a> {
    pub problem: &'a OcpProblem,
    pub k: usize,
    pub t: f64,
    pub dt: f64,
    pub x: &'a [f64],
    pub u: &'a [f64],
    /// `x_{k+1}` (stage nodes only).
    pub x_next: &'a [f64],
}

impl<'a> NodeInput<'a> {
    /// Node `k` of the trajectory `xs`, `us` whose first node is at `t0`: a stage, or the
    /// terminal node (no input, no successor) when `k == us.len()`.
    pub fn at(
        problem: &'a OcpProblem,
        xs: &'a [DVector<f64>],
        us: &'a [DVector<f64>],
        t0: f64,
        dt: f64,
        k: usize,
    ) -> Self {
        let at_end = k == us.len();
        NodeInput {
            problem,
            k,
            t: t0 + k as f64 * dt,
            dt,
            x: xs[k].as_slice(),
            u: if at_end { &[] } else { us[k].as_slice() },
            x_next: if at_end { &[] } else { xs[k + 1].as_slice() },
        }
    }
}

/// A clock started when the evaluation is profiled (`P`, [`crate::SqpSettings::profile_terms`]),
/// else nothing: the unprofiled build of each evaluation has no clock code at all.
#[inline(always)]
fn clock<const P: bool>() -> Option<Instant> {
    if P {
        Some(Instant::now())
    } else {
        None
    }
}

/// Adds the time since `start` to clock `i` of `clocks`, its values' or its derivatives' share
/// (nothing without a clock: the index is not even checked then).
#[inline(always)]
fn lap(start: Option<Instant>, clocks: &mut [TermClock], i: usize, values: bool) {
    if let Some(s) = start {
        let c = &mut clocks[i];
        let elapsed: Duration = s.elapsed();
        if values {
            c.values += elapsed;
        } else {
            c.derivatives += elapsed;
        }
    }
}

fn curvature(mode: HessianMode) -> Curvature {
    match mode {
        HessianMode::GaussNewton => Curvature::GaussNewton,
        HessianMode::Exact | HessianMode::ExactObjective => Curvature::Exact,
    }
}

/// The profiling clock of stage soft constraint `j` (after the dynamics' and the costs').
fn constraint_clock(problem: &OcpProblem, j: usize) -> usize {
    1 + problem.stage_costs.len() + j
}

/// A stage's context (time, parameters, its reference) and the parts of its storage that
/// each part of its evaluation writes.
struct StageParts<'c> {
    ctx: StageContext<'c>,
    b: &'c mut NodeBuffers,
    times: &'c mut [TermClock],
    values: &'c mut NodeValues,
}

/// The parts of a stage for its costs and soft constraints: the context carries the flow the
/// stage's dynamics recorded in this pass ([`StageContext::flow`]).
fn stage_parts<'c>(input: &NodeInput<'c>, node: &'c mut NodeEval) -> StageParts<'c> {
    let NodeEval {
        reference,
        buffers,
        values,
        times,
        flow,
    } = node;
    StageParts {
        ctx: stage_context(input, reference, Some(flow)),
        b: buffers,
        times,
        values,
    }
}

/// The parts of a stage for its dynamics, which record the flow (so the context has none).
fn dynamics_parts<'c>(
    input: &NodeInput<'c>,
    node: &'c mut NodeEval,
) -> (StageParts<'c>, &'c mut NodeFlow) {
    let NodeEval {
        reference,
        buffers,
        values,
        times,
        flow,
    } = node;
    let parts = StageParts {
        ctx: stage_context(input, reference, None),
        b: buffers,
        times,
        values,
    };
    (parts, flow)
}

fn stage_context<'c>(
    input: &NodeInput<'c>,
    reference: &'c crate::workspace::NodeReference,
    flow: Option<&'c NodeFlow>,
) -> StageContext<'c> {
    StageContext {
        t: input.t,
        k: input.k,
        dt: input.dt,
        params: &input.problem.parameters,
        x_ref: reference.x_ref.as_slice(),
        u_ref: reference.u_ref.as_slice(),
        node_flow: flow,
    }
}

/// Linearises stages `k0..k0 + nodes.len()`: dynamics sensitivities, defect, cost and penalty
/// gradients and Hessians of each stage written into its `lq` (scaled by `dt`), its values
/// into `node.values`. One part at a time over the whole block (the dynamics at every stage,
/// then the costs, then each soft constraint in turn, then the checks), with one
/// automatic-differentiation scratch for the block: each term's code stays in the
/// instruction cache, and the scratch in the data cache, over the block instead of being
/// fetched again at every stage (session 33: 91 % fewer instruction-cache misses, about 5 %
/// less time on B1's real-time iteration). Each stage gets the same operations in the same order
/// whatever the block, so the same bits (the thread tests compare blockings).
pub(crate) fn linearize_stages_by_term<'a, const P: bool>(
    input: impl Fn(usize) -> NodeInput<'a>,
    k0: usize,
    mode: HessianMode,
    nodes: &mut [NodeEval],
    lq: &mut [LqStage],
) {
    let Some(first) = nodes.first_mut() else {
        return;
    };
    let problem = input(k0).problem;
    let mut shared = std::mem::take(&mut first.buffers.scratch);
    for (i, (node, lq)) in nodes.iter_mut().zip(lq.iter_mut()).enumerate() {
        linearize_dynamics::<P>(&input(k0 + i), node, lq, &mut shared);
    }
    let ok = |node: &NodeEval| node.values.failure.is_none();
    for (i, node) in nodes.iter_mut().enumerate() {
        if ok(node) {
            linearize_costs::<P>(&input(k0 + i), node, &mut shared);
        }
    }
    let curv = curvature(mode);
    for (j, term) in problem.stage_constraints.iter().enumerate() {
        for (i, node) in nodes.iter_mut().enumerate() {
            if ok(node) {
                linearize_constraint_rows::<P>(&input(k0 + i), j, term, node, &mut shared);
            }
        }
        if term.effective_weight() != 0.0 {
            penalty_rows_over_block::<P>(input(k0).problem, j, term, nodes);
            for (i, node) in nodes.iter_mut().enumerate() {
                if ok(node) {
                    linearize_constraint_finish::<P>(&input(k0 + i), curv, j, term, node);
                }
            }
        }
        if curv == Curvature::Exact && term.effective_weight() != 0.0 {
            exact_curvature_by_pass::<P>(&input, k0, j, term, nodes, &mut shared);
        }
    }
    for (node, lq) in nodes.iter_mut().zip(lq.iter_mut()) {
        if ok(node) {
            finish_stage(node, lq);
        }
        node.flow.clear();
    }
    nodes[0].buffers.scratch = shared;
}

/// The dynamics' part of [`linearize_stages_by_term`]: `A`, `B` and the defect into `lq`, the node's
/// values started. `false` (and the failure noted) when the step is not finite.
fn linearize_dynamics<const P: bool>(
    input: &NodeInput,
    node: &mut NodeEval,
    lq: &mut LqStage,
    scratch: &mut AdScratch,
) -> bool {
    let (
        StageParts {
            ctx,
            b,
            times,
            values,
        },
        flow,
    ) = dynamics_parts(input, node);
    let (x, u, x_next) = (input.x, input.u, input.x_next);
    *values = NodeValues::default();
    let start = clock::<P>();
    discrete_jacobian_recording_flow(
        input.problem.dynamics(),
        input.problem.integrator,
        &ctx,
        input.dt,
        x,
        u,
        &mut b.step,
        &mut b.disc,
        scratch,
        flow,
    );
    lap(start, times, 0, false);
    if !all_finite(b.step.f.as_slice())
        || !all_finite(b.step.dfdx.as_slice())
        || !all_finite(b.step.dfdu.as_slice())
    {
        values.failure = Some("dynamics");
        return false;
    }
    // Swapped, not copied: the step's buffers are rewritten whole at the next linearisation
    // (and receive the previous linearisation's A and B, the same sizes).
    std::mem::swap(&mut lq.A, &mut b.step.dfdx);
    std::mem::swap(&mut lq.B, &mut b.step.dfdu);
    for i in 0..x.len() {
        let d = b.step.f[i] - x_next[i];
        lq.b[i] = d;
        values.defect_inf = values.defect_inf.max(d.abs());
        values.defect_l1 += d.abs();
    }
    true
}

/// The costs' part of [`linearize_stages_by_term`]: the node's total approximation restarted with them.
fn linearize_costs<const P: bool>(input: &NodeInput, node: &mut NodeEval, scratch: &mut AdScratch) {
    let StageParts {
        ctx,
        b,
        times,
        values,
    } = stage_parts(input, node);
    let (x, u, dt) = (input.x, input.u, input.dt);
    b.total.set_zero();
    for (i, term) in input.problem.stage_costs.iter().enumerate() {
        let w = term.effective_weight();
        if w == 0.0 {
            continue;
        }
        let start = clock::<P>();
        term.term()
            .quadratic_approximation(&ctx, x, u, &mut b.term, scratch);
        b.total.add_scaled(w * dt, &b.term);
        lap(start, times, 1 + i, false);
    }
    values.cost = b.total.value;
}

/// Rows of penalties evaluated together by [`add_block_penalties`] and
/// [`penalty_rows_over_block`] (on the stack).
const PENALTY_BATCH: usize = 64;

/// The end of the batch of consecutive nodes that starts at `first` (of `n`): the nodes
/// `first..end` whose rows (`rows_of`) fit in [`PENALTY_BATCH`] together. `end == first` when
/// node `first` alone has more rows than that (it then takes its own call).
fn batch_end(first: usize, n: usize, rows_of: impl Fn(usize) -> usize) -> usize {
    let (mut end, mut rows) = (first, 0);
    while end < n && rows + rows_of(end) <= PENALTY_BATCH {
        rows += rows_of(end);
        end += 1;
    }
    end
}

/// Soft constraint `j`'s rows at one node, the first phase of its part of
/// [`linearize_stages_by_term`]: values and gradients at the frozen row scales
/// ([`SoftConstraint::gauss_newton_rows`]), or the values alone for a term switched off.
fn linearize_constraint_rows<const P: bool>(
    input: &NodeInput,
    j: usize,
    term: &Term<SoftConstraint>,
    node: &mut NodeEval,
    scratch: &mut AdScratch,
) {
    let StageParts { ctx, b, times, .. } = stage_parts(input, node);
    let (x, u) = (input.x, input.u);
    let clock_of = constraint_clock(input.problem, j);
    let soft = term.term();
    let start = clock::<P>();
    if term.effective_weight() == 0.0 {
        // Still report its values (scaled where it was evaluated: it has no frozen scales).
        soft.value(&ctx, x, u, b.h[j].as_mut_slice(), scratch);
    } else {
        soft.gauss_newton_rows(&ctx, x, u, &mut b.soft[j], scratch);
    }
    lap(start, times, clock_of, false);
}

/// The penalties of soft constraint `j`'s rows at every stage of the block that has them
/// ([`linearize_constraint_rows`] left them in `buf.lin.h`), consecutive stages' rows up to
/// [`PENALTY_BATCH`] at a time in one [`SoftConstraint::penalty_rows`] call (a logarithm a
/// register of four rows even where a stage has fewer), into each stage's `buf.penalties`:
/// bitwise the penalties of each row on its own. A stage with more rows than a batch, or a
/// failed one, takes its own (or no) call.
fn penalty_rows_over_block<const P: bool>(
    problem: &OcpProblem,
    j: usize,
    term: &Term<SoftConstraint>,
    nodes: &mut [NodeEval],
) {
    let start = clock::<P>();
    let soft = term.term();
    let zero = PenaltyValue {
        value: 0.0,
        d1: 0.0,
        d2: 0.0,
    };
    let (mut hs, mut ps) = ([0.0; PENALTY_BATCH], [zero; PENALTY_BATCH]);
    let rows_of = |node: &NodeEval| {
        if node.values.failure.is_none() {
            node.buffers.soft[j].lin.h.len()
        } else {
            0
        }
    };
    let mut first = 0;
    while first < nodes.len() {
        let end = batch_end(first, nodes.len(), |k| rows_of(&nodes[k]));
        if end == first {
            // More rows than a batch: this stage alone, in place.
            let (h, p) = nodes[first].buffers.soft[j].rows_and_penalties();
            soft.penalty_rows(h, p);
            first += 1;
            continue;
        }
        let mut rows = 0;
        for node in &nodes[first..end] {
            let len = rows_of(node);
            hs[rows..rows + len].copy_from_slice(&node.buffers.soft[j].lin.h.as_slice()[..len]);
            rows += len;
        }
        soft.penalty_rows(&hs[..rows], &mut ps[..rows]);
        let mut at = 0;
        for node in &mut nodes[first..end] {
            let len = rows_of(node);
            let (_, p) = node.buffers.soft[j].rows_and_penalties();
            p[..len].copy_from_slice(&ps[at..at + len]);
            at += len;
        }
        first = end;
    }
    if let Some(node) = nodes.first_mut() {
        lap(start, &mut node.times, constraint_clock(problem, j), false);
    }
}

/// The last phase of soft constraint `j`'s part of [`linearize_stages_by_term`] at one node:
/// its value, gradient and Gauss-Newton term into the stage's total from the rows and their
/// penalties ([`SoftConstraint::add_gauss_newton_from_penalties`]), its values kept for the
/// report. The exact curvature term, if any, follows over the whole block
/// (`exact_curvature_by_pass`).
fn linearize_constraint_finish<const P: bool>(
    input: &NodeInput,
    curv: Curvature,
    j: usize,
    term: &Term<SoftConstraint>,
    node: &mut NodeEval,
) {
    let StageParts { b, times, .. } = stage_parts(input, node);
    let start = clock::<P>();
    term.term().add_gauss_newton_from_penalties(
        input.x,
        input.u,
        curv,
        term.effective_weight() * input.dt,
        &mut b.soft[j],
        &mut b.total,
    );
    copy(&mut b.h[j], &b.soft[j].lin.h);
    lap(start, times, constraint_clock(input.problem, j), false);
}

/// Soft constraint `j`'s exact curvature term at every stage of the block, one pass
/// ([`SoftConstraint::exact_curvature_pass`]: a block of the Hessian in one dual-number type)
/// over all the stages before the next, then added to each stage's total: the same numbers
/// as [`SoftConstraint::add_quadratic_approximation`] stage by stage, with one type's code in
/// the instruction cache at a time.
fn exact_curvature_by_pass<'a, const P: bool>(
    input: &impl Fn(usize) -> NodeInput<'a>,
    k0: usize,
    j: usize,
    term: &Term<SoftConstraint>,
    nodes: &mut [NodeEval],
    scratch: &mut AdScratch,
) {
    let soft = term.term();
    let clock_of = constraint_clock(input(k0).problem, j);
    for pass in 0.. {
        let mut any = false;
        for (i, node) in nodes.iter_mut().enumerate() {
            if node.values.failure.is_some() {
                continue;
            }
            let inp = input(k0 + i);
            let StageParts { ctx, b, times, .. } = stage_parts(&inp, node);
            if pass >= soft.exact_curvature_passes(&b.soft[j], inp.x.len() + inp.u.len()) {
                continue;
            }
            any = true;
            let start = clock::<P>();
            soft.exact_curvature_pass(pass, &ctx, inp.x, inp.u, &mut b.soft[j], scratch);
            lap(start, times, clock_of, false);
        }
        if !any {
            break;
        }
    }
    for node in nodes.iter_mut() {
        if node.values.failure.is_none() {
            let b = &mut node.buffers;
            soft.add_exact_curvature(&mut b.soft[j], &mut b.total);
        }
    }
}

/// The last part of [`linearize_stages_by_term`]: the penalty total, the finiteness check and the
/// node's Hessians and gradients into `lq`.
fn finish_stage(node: &mut NodeEval, lq: &mut LqStage) {
    let NodeEval {
        buffers: b, values, ..
    } = node;
    values.penalty = b.total.value - values.cost;
    let t = &b.total;
    if !t.value.is_finite()
        || !all_finite(t.dfdx.as_slice())
        || !all_finite(t.dfdu.as_slice())
        || !all_finite(t.dfdxx.as_slice())
        || !all_finite(t.dfdux.as_slice())
        || !all_finite(t.dfduu.as_slice())
    {
        values.failure = Some("cost or soft constraint");
        return;
    }
    // Swapped, not copied: `total` is zeroed before its next accumulation.
    let t = &mut b.total;
    std::mem::swap(&mut lq.Q, &mut t.dfdxx);
    std::mem::swap(&mut lq.S, &mut t.dfdux);
    std::mem::swap(&mut lq.R, &mut t.dfduu);
    std::mem::swap(&mut lq.q, &mut t.dfdx);
    std::mem::swap(&mut lq.r, &mut t.dfdu);
}

/// Exact-Hessian mode, second pass of stage `k`: adds `lambda' grad^2 F` with the adjoint
/// `lambda = lambda_{k+1}`.
pub(crate) fn add_dynamics_curvature<const P: bool>(
    input: &NodeInput,
    lambda: &DVector<f64>,
    node: &mut NodeEval,
    lq: &mut LqStage,
) {
    let NodeInput {
        problem, dt, x, u, ..
    } = *input;
    let NodeEval {
        reference,
        buffers: b,
        times,
        ..
    } = node;
    let ctx = stage_context(input, reference, None);
    let start = clock::<P>();
    let provided = problem.dynamics().discrete_weighted_hessian(
        &ctx,
        problem.integrator,
        dt,
        x,
        u,
        lambda.as_slice(),
        &mut b.dyn_hess,
        &mut b.scratch,
    );
    lap(start, times, 0, false);
    if provided
        && all_finite(b.dyn_hess.dfdxx.as_slice())
        && all_finite(b.dyn_hess.dfdux.as_slice())
        && all_finite(b.dyn_hess.dfduu.as_slice())
    {
        axpy_matrix(&mut lq.Q, 1.0, &b.dyn_hess.dfdxx);
        axpy_matrix(&mut lq.S, 1.0, &b.dyn_hess.dfdux);
        axpy_matrix(&mut lq.R, 1.0, &b.dyn_hess.dfduu);
    }
}

/// Projects the stage block `[Q S'; S R]` of `lq` onto the positive-definite cone (eigenvalues
/// raised to `min_eigenvalue`); returns how many were raised.
pub(crate) fn project_stage(min_eigenvalue: f64, node: &mut NodeEval, lq: &mut LqStage) -> usize {
    let (nx, nu) = (lq.A.ncols(), lq.B.ncols());
    let b = &mut node.buffers;
    for j in 0..nx {
        for i in 0..nx {
            b.block[(i, j)] = lq.Q[(i, j)];
        }
        for i in 0..nu {
            b.block[(nx + i, j)] = lq.S[(i, j)];
            b.block[(j, nx + i)] = lq.S[(i, j)];
        }
    }
    for j in 0..nu {
        for i in 0..nu {
            b.block[(nx + i, nx + j)] = lq.R[(i, j)];
        }
    }
    let raised = project_to_min_eigenvalue(&mut b.block, &mut b.eigen, min_eigenvalue);
    if raised > 0 {
        for j in 0..nx {
            for i in 0..nx {
                lq.Q[(i, j)] = b.block[(i, j)];
            }
            for i in 0..nu {
                lq.S[(i, j)] = b.block[(nx + i, j)];
            }
        }
        for j in 0..nu {
            for i in 0..nu {
                lq.R[(i, j)] = b.block[(nx + i, nx + j)];
            }
        }
    }
    raised
}

/// Projects the terminal Hessian onto the positive-definite cone; returns how many eigenvalues
/// were raised.
pub(crate) fn project_terminal(
    min_eigenvalue: f64,
    node: &mut NodeEval,
    lq: &mut LqTerminal,
) -> usize {
    project_to_min_eigenvalue(&mut lq.Q, &mut node.buffers.eigen, min_eigenvalue)
}

/// Linearises the terminal node into `lq`.
pub(crate) fn linearize_terminal<const P: bool>(
    input: &NodeInput,
    mode: HessianMode,
    node: &mut NodeEval,
    lq: &mut LqTerminal,
) -> NodeValues {
    let NodeInput {
        problem,
        k,
        t,
        dt,
        x,
        ..
    } = *input;
    let NodeEval {
        reference,
        buffers: b,
        times,
        ..
    } = node;
    let ctx = StageContext {
        t,
        k,
        dt,
        params: &problem.parameters,
        x_ref: reference.x_ref.as_slice(),
        u_ref: &[],
        node_flow: None,
    };
    let mut values = NodeValues::default();
    b.total.set_zero();
    let n_costs = problem.terminal_costs.len();
    for (i, term) in problem.terminal_costs.iter().enumerate() {
        let w = term.effective_weight();
        if w == 0.0 {
            continue;
        }
        let start = clock::<P>();
        term.term()
            .quadratic_approximation(&ctx, x, &[], &mut b.term, &mut b.scratch);
        b.total.add_scaled(w, &b.term);
        lap(start, times, i, false);
    }
    values.cost = b.total.value;
    let curv = curvature(mode);
    for (j, term) in problem.terminal_constraints.iter().enumerate() {
        let w = term.effective_weight();
        let soft = term.term();
        let start = clock::<P>();
        if w == 0.0 {
            soft.value(&ctx, x, &[], b.h[j].as_mut_slice(), &mut b.scratch);
            lap(start, times, n_costs + j, false);
            continue;
        }
        soft.add_quadratic_approximation(
            &ctx,
            x,
            &[],
            curv,
            w,
            &mut b.soft[j],
            &mut b.total,
            &mut b.scratch,
        );
        copy(&mut b.h[j], &b.soft[j].lin.h);
        lap(start, times, n_costs + j, false);
    }
    values.penalty = b.total.value - values.cost;
    if !b.total.value.is_finite()
        || !all_finite(b.total.dfdx.as_slice())
        || !all_finite(b.total.dfdxx.as_slice())
    {
        values.failure = Some("terminal cost or soft constraint");
        return values;
    }
    copy(&mut lq.Q, &b.total.dfdxx);
    copy(&mut lq.q, &b.total.dfdx);
    values
}

/// Values only of stages `k0..k0 + nodes.len()` (dynamics defect, costs, penalties at the
/// frozen row scales) into each `node.values`: the line search's merit evaluation, one part at
/// a time over the block as [`linearize_stages_by_term`].
pub(crate) fn evaluate_stages_by_term<'a, const P: bool>(
    input: impl Fn(usize) -> NodeInput<'a>,
    k0: usize,
    nodes: &mut [NodeEval],
) {
    let Some(first) = nodes.first_mut() else {
        return;
    };
    let problem = input(k0).problem;
    let mut shared = std::mem::take(&mut first.buffers.scratch);
    for (i, node) in nodes.iter_mut().enumerate() {
        evaluate_dynamics::<P>(&input(k0 + i), node);
    }
    for (i, node) in nodes.iter_mut().enumerate() {
        evaluate_costs::<P>(&input(k0 + i), node, &mut shared);
    }
    for (j, term) in problem.stage_constraints.iter().enumerate() {
        for (i, node) in nodes.iter_mut().enumerate() {
            evaluate_constraint::<P>(&input(k0 + i), j, term, node, &mut shared);
        }
        if term.effective_weight() != 0.0 {
            add_block_penalties::<P>(&input, k0, j, term, nodes, &mut shared);
        }
    }
    nodes[0].buffers.scratch = shared;
    nodes.iter_mut().for_each(finish_evaluation);
}

/// Soft constraint `j`'s penalties over the block, from the rows [`evaluate_constraint`] left in
/// each node: consecutive nodes' rows, up to [`PENALTY_BATCH`] at a time, in one
/// [`SoftConstraint::penalty_values`] call (so that a logarithm runs four rows to a register
/// even where a node has fewer), then each node's sum over its own rows, added to its penalty as
/// [`SoftConstraint::value_at_frozen_scales`] would have (the same bits). A node with more rows
/// than a batch takes its own call.
fn add_block_penalties<'a, const P: bool>(
    input: &impl Fn(usize) -> NodeInput<'a>,
    k0: usize,
    j: usize,
    term: &Term<SoftConstraint>,
    nodes: &mut [NodeEval],
    scratch: &mut AdScratch,
) {
    let start = clock::<P>();
    let w = term.effective_weight();
    let (mut hs, mut ps) = ([0.0; PENALTY_BATCH], [0.0; PENALTY_BATCH]);
    let mut first = 0;
    while first < nodes.len() {
        let end = batch_end(first, nodes.len(), |k| nodes[k].buffers.h[j].len());
        if end == first {
            // More rows than a batch: this node alone (as `value_at_frozen_scales` does).
            let node = &mut nodes[first];
            let h = node.buffers.h[j].as_slice();
            let p = scratch.reals(h.len());
            term.term().penalty_values(h, p);
            let sum: f64 = p.iter().sum();
            node.values.penalty += w * input(k0 + first).dt * sum;
            first += 1;
            continue;
        }
        let mut rows = 0;
        for node in &nodes[first..end] {
            let h = node.buffers.h[j].as_slice();
            hs[rows..rows + h.len()].copy_from_slice(h);
            rows += h.len();
        }
        term.term().penalty_values(&hs[..rows], &mut ps[..rows]);
        let mut at = 0;
        for (i, node) in nodes.iter_mut().enumerate().take(end).skip(first) {
            let len = node.buffers.h[j].len();
            let sum: f64 = ps[at..at + len].iter().sum();
            node.values.penalty += w * input(k0 + i).dt * sum;
            at += len;
        }
        first = end;
    }
    // The batches' time goes to the block's first node (the report sums the nodes' clocks).
    if let Some(node) = nodes.first_mut() {
        let clock_of = constraint_clock(input(k0).problem, j);
        lap(start, &mut node.times, clock_of, true);
    }
}

/// The dynamics' part of [`evaluate_stages_by_term`]: the node's values restarted with the defect.
fn evaluate_dynamics<const P: bool>(input: &NodeInput, node: &mut NodeEval) {
    let (
        StageParts {
            ctx,
            b,
            times,
            values,
        },
        flow,
    ) = dynamics_parts(input, node);
    let (x, x_next) = (input.x, input.x_next);
    *values = NodeValues::default();
    let start = clock::<P>();
    discrete_step_recording_flow(
        input.problem.dynamics(),
        input.problem.integrator,
        &ctx,
        input.dt,
        x,
        input.u,
        b.f_value.as_mut_slice(),
        &mut b.disc,
        flow,
    );
    lap(start, times, 0, true);
    for i in 0..x.len() {
        let d = b.f_value[i] - x_next[i];
        values.defect_inf = values.defect_inf.max(d.abs());
        values.defect_l1 += d.abs();
    }
    if !values.defect_l1.is_finite() {
        values.failure = Some("dynamics");
    }
}

/// The costs' part of [`evaluate_stages_by_term`].
fn evaluate_costs<const P: bool>(input: &NodeInput, node: &mut NodeEval, scratch: &mut AdScratch) {
    let StageParts {
        ctx, times, values, ..
    } = stage_parts(input, node);
    let (x, u, dt) = (input.x, input.u, input.dt);
    for (i, term) in input.problem.stage_costs.iter().enumerate() {
        let w = term.effective_weight();
        if w != 0.0 {
            let start = clock::<P>();
            values.cost += w * dt * term.term().value(&ctx, x, u, scratch);
            lap(start, times, 1 + i, true);
        }
    }
}

/// Soft constraint `j`'s part of [`evaluate_stages_by_term`] at one node: its rows kept (its
/// penalty follows in [`add_block_penalties`]).
fn evaluate_constraint<const P: bool>(
    input: &NodeInput,
    j: usize,
    term: &Term<SoftConstraint>,
    node: &mut NodeEval,
    scratch: &mut AdScratch,
) {
    let StageParts { ctx, b, times, .. } = stage_parts(input, node);
    let (x, u) = (input.x, input.u);
    let clock_of = constraint_clock(input.problem, j);
    let w = term.effective_weight();
    // The row scales frozen for this solve: the objective its steps are made for.
    let h = b.h[j].as_mut_slice();
    let start = clock::<P>();
    if w == 0.0 {
        // Switched off: reported only, with no frozen scales of its own.
        term.term().value(&ctx, x, u, h, scratch);
    } else {
        // The rows only: their penalties follow over the block (`add_block_penalties`).
        term.term()
            .rows_at_frozen_scales(&ctx, x, u, h, &b.soft[j], scratch);
    }
    lap(start, times, clock_of, true);
}

/// The last part of [`evaluate_stages_by_term`]: a non-finite objective noted.
fn finish_evaluation(node: &mut NodeEval) {
    node.flow.clear();
    let values = &mut node.values;
    if !(values.cost + values.penalty).is_finite() && values.failure.is_none() {
        values.failure = Some("cost or soft constraint");
    }
}

/// Values only of the terminal node.
pub(crate) fn evaluate_terminal<const P: bool>(
    input: &NodeInput,
    node: &mut NodeEval,
) -> NodeValues {
    let NodeInput {
        problem,
        k,
        t,
        dt,
        x,
        ..
    } = *input;
    let NodeEval {
        reference,
        buffers: b,
        times,
        ..
    } = node;
    let ctx = StageContext {
        t,
        k,
        dt,
        params: &problem.parameters,
        x_ref: reference.x_ref.as_slice(),
        u_ref: &[],
        node_flow: None,
    };
    let mut values = NodeValues::default();
    let n_costs = problem.terminal_costs.len();
    for (i, term) in problem.terminal_costs.iter().enumerate() {
        let w = term.effective_weight();
        if w != 0.0 {
            let start = clock::<P>();
            values.cost += w * term.term().value(&ctx, x, &[], &mut b.scratch);
            lap(start, times, i, true);
        }
    }
    for (j, term) in problem.terminal_constraints.iter().enumerate() {
        let w = term.effective_weight();
        let h = b.h[j].as_mut_slice();
        let start = clock::<P>();
        if w == 0.0 {
            term.term().value(&ctx, x, &[], h, &mut b.scratch);
        } else {
            values.penalty +=
                w * term
                    .term()
                    .value_at_frozen_scales(&ctx, x, &[], h, &b.soft[j], &mut b.scratch);
        }
        lap(start, times, n_costs + j, true);
    }
    if !(values.cost + values.penalty).is_finite() {
        values.failure = Some("terminal cost or soft constraint");
    }
    values
}

/// The first term of a node whose value or derivative is not finite, and which: the slow path
/// taken once a node has failed, so that the report can name the culprit.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Culprit {
    /// "dynamics", "cost", "soft constraint", "terminal cost", "terminal soft constraint".
    pub what: &'static str,
    /// The term's name ("dynamics" for the dynamics).
    pub name: String,
    /// The value was finite, a derivative was not.
    pub derivative: bool,
}

/// Evaluates the node's terms one by one (dynamics, costs, soft constraints, each value first
/// and then its derivatives) and returns the first that is not finite. `input.u` is empty at
/// the terminal node. Active terms only; `None` if every term is finite here (the failure
/// came from their sum or from elsewhere).
pub(crate) fn find_culprit(
    input: &NodeInput,
    terminal: bool,
    node: &mut NodeEval,
) -> Option<Culprit> {
    let NodeInput {
        problem,
        k,
        t,
        dt,
        x,
        u,
        ..
    } = *input;
    let NodeEval {
        reference,
        buffers: b,
        ..
    } = node;
    let ctx = StageContext {
        t,
        k,
        dt,
        params: &problem.parameters,
        x_ref: reference.x_ref.as_slice(),
        u_ref: if terminal {
            &[]
        } else {
            reference.u_ref.as_slice()
        },
        node_flow: None,
    };
    let culprit = |what: &'static str, name: &str, derivative: bool| {
        Some(Culprit {
            what,
            name: name.to_owned(),
            derivative,
        })
    };
    if !terminal {
        let dynamics = problem.dynamics();
        discrete_step(
            dynamics,
            problem.integrator,
            &ctx,
            dt,
            x,
            u,
            b.f_value.as_mut_slice(),
            &mut b.disc,
        );
        if !all_finite(b.f_value.as_slice()) {
            return culprit("dynamics", "dynamics", false);
        }
        discrete_jacobian(
            dynamics,
            problem.integrator,
            &ctx,
            dt,
            x,
            u,
            &mut b.step,
            &mut b.disc,
            &mut b.scratch,
        );
        if !all_finite(b.step.dfdx.as_slice()) || !all_finite(b.step.dfdu.as_slice()) {
            return culprit("dynamics", "dynamics", true);
        }
    }
    let (costs, constraints, cost_what, constraint_what) = if terminal {
        (
            &problem.terminal_costs,
            &problem.terminal_constraints,
            "terminal cost",
            "terminal soft constraint",
        )
    } else {
        (
            &problem.stage_costs,
            &problem.stage_constraints,
            "cost",
            "soft constraint",
        )
    };
    for term in costs.iter().filter(|t| t.effective_weight() != 0.0) {
        let c = term.term();
        if !c.value(&ctx, x, u, &mut b.scratch).is_finite() {
            return culprit(cost_what, term.name(), false);
        }
        c.quadratic_approximation(&ctx, x, u, &mut b.term, &mut b.scratch);
        let a = &b.term;
        if ![&a.dfdx, &a.dfdu].iter().all(|v| all_finite(v.as_slice()))
            || ![&a.dfdxx, &a.dfdux, &a.dfduu]
                .iter()
                .all(|m| all_finite(m.as_slice()))
        {
            return culprit(cost_what, term.name(), true);
        }
    }
    for (j, term) in constraints.iter().enumerate() {
        if term.effective_weight() == 0.0 {
            continue;
        }
        let soft = term.term();
        let lin = &mut b.soft[j].lin;
        soft.value(&ctx, x, u, lin.h.as_mut_slice(), &mut b.scratch);
        if !all_finite(lin.h.as_slice()) {
            return culprit(constraint_what, term.name(), false);
        }
        soft.constraint()
            .linear_approximation(&ctx, x, u, lin, &mut b.scratch);
        if !all_finite(lin.dhdx.as_slice()) || !all_finite(lin.dhdu.as_slice()) {
            return culprit(constraint_what, term.name(), true);
        }
    }
    None
}
