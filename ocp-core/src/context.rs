//! Per-call data handed to every term: time, node index, parameters, reference and, where the
//! solver has it, the dynamics' flow at the node.

use crate::autodiff::{Jet, Scalar, WideJet, JACOBIAN_CHUNK, JACOBIAN_CHUNK_WIDE};
use std::any::Any;

/// What a term sees besides the differentiated variables `x` and `u`.
///
/// Kept apart from `x` and `u` so that automatic differentiation never seeds it. The solver
/// builds one per node and evaluation; terms must treat it as read-only data.
#[derive(Debug, Clone, Copy)]
pub struct StageContext<'a> {
    /// Absolute time of the evaluation (s). Inside an RK4 step this is the stage's time.
    pub t: f64,
    /// Node index `k` in the horizon (`N` for the terminal node).
    pub k: usize,
    /// Interval length of the discretisation at this node (s).
    pub dt: f64,
    /// The problem's parameter vector: values that change between MPC ticks without a rebuild
    /// (an adaptation estimate, obstacle positions, ...). See [`crate::OcpProblem::parameters`].
    pub params: &'a [f64],
    /// Reference state at `t` (linearly interpolated), length `nx`.
    pub x_ref: &'a [f64],
    /// Reference input at `t` (linearly interpolated), length `nu` (empty at the terminal node).
    pub u_ref: &'a [f64],
    /// The dynamics' flow at this evaluation's `(x, u)` and `t`, where the solver has it: read
    /// it with [`StageContext::flow`]. `None` (and so `flow` returns `None`) in a context a user
    /// builds, inside an integrator's stages and at the terminal node.
    pub node_flow: Option<&'a NodeFlow>,
}

impl<'a> StageContext<'a> {
    /// A context with no parameters and empty references, for tests and one-off evaluations.
    pub fn at_time(t: f64) -> StageContext<'static> {
        StageContext {
            t,
            k: 0,
            dt: 0.0,
            params: &[],
            x_ref: &[],
            u_ref: &[],
            node_flow: None,
        }
    }

    /// The same context at another time (used by integrators for their intermediate stages),
    /// without the node's flow (which holds at the node's own time and point only).
    pub fn with_time(&self, t: f64) -> StageContext<'a> {
        StageContext {
            t,
            node_flow: None,
            ..*self
        }
    }

    /// The dynamics' flow `xdot = f(x, u, t)` at the point this term is being evaluated at, in
    /// the term's scalar type, where the solver has it at hand: in `f64` where it evaluates
    /// the node, and in the first-derivative jets of its Jacobian pass where it linearises
    /// it (the same seeds as the term's, so the flow's derivatives chain into the term's). A
    /// constraint or cost that needs the state's rate (a control barrier function of
    /// relative degree two needs the acceleration) can read it here instead of evaluating the
    /// model again, and must compute it itself when this is `None` (in the exact modes'
    /// second-order types, at the terminal node, in a context built by hand): the two must
    /// agree, as the solver's results are then the same either way.
    pub fn flow<D: Scalar>(&self) -> Option<&'a [D]> {
        self.node_flow?.as_scalars::<D>()
    }
}

/// The dynamics' flow `xdot = f(x, u, t)` at a node, as the solver hands it to the node's costs
/// and constraints through [`StageContext::flow`]: the values after it evaluated the node's
/// step, and the jets of the step's Jacobian pass (of up to [`JACOBIAN_CHUNK_WIDE`] inputs)
/// after it linearised it. Each record replaces the other; the solver clears both when it has
/// gone over its nodes.
#[derive(Debug, Clone)]
pub struct NodeFlow {
    values: Vec<f64>,
    jets: Vec<Jet>,
    wide: Vec<WideJet>,
    holds: Record,
}

/// Which of [`NodeFlow`]'s records holds the flow (the jets come with their values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Record {
    None,
    Values,
    Jets,
    WideJets,
}

impl NodeFlow {
    /// Storage for the flow of `nx` states at a node of `nu` inputs (made once, at set-up).
    pub fn new(nx: usize, nu: usize) -> Self {
        let n = nx + nu;
        let jets = |wanted: bool, len| if wanted { len } else { 0 };
        Self {
            values: vec![0.0; nx],
            jets: vec![Jet::from(0.0); jets(n <= JACOBIAN_CHUNK, nx)],
            wide: vec![
                WideJet::from(0.0);
                jets(n > JACOBIAN_CHUNK && n <= JACOBIAN_CHUNK_WIDE, nx)
            ],
            holds: Record::None,
        }
    }

    /// Forgets what it held.
    pub fn clear(&mut self) {
        self.holds = Record::None;
    }

    /// Records the flow's values (`nx` of them); forgets any jets.
    pub fn set_values(&mut self, xdot: &[f64]) {
        self.values.copy_from_slice(xdot);
        self.holds = Record::Values;
    }

    /// Records the flow as the jets of a Jacobian pass over `n_inputs` inputs (each `xdot_i`
    /// with its derivatives along the pass's unit seeds), and its values; a pass of more
    /// inputs than one wide pass takes is not recorded (only the values are).
    pub(crate) fn set_jets<const N: usize>(
        &mut self,
        xdot: &[crate::jet::Jet<N>],
        n_inputs: usize,
    ) {
        for (v, j) in self.values.iter_mut().zip(xdot) {
            *v = j.re;
        }
        // The pass's jet type is the narrow one up to `JACOBIAN_CHUNK` inputs, the wide one up
        // to `JACOBIAN_CHUNK_WIDE`; beyond, several passes of other seeds, not recorded.
        let fits = |width: usize| N == width && n_inputs >= 1 && n_inputs <= width;
        // Every lane as the pass left it (those past the inputs are the term's own pass's too).
        self.record_jets(
            N,
            fits(JACOBIAN_CHUNK),
            fits(JACOBIAN_CHUNK_WIDE),
            |i| xdot[i].re,
            |i, l| xdot[i].eps[l],
        );
    }

    /// Records the flow `f` with its Jacobians `df/dx`, `df/du` as the jets of a pass over
    /// `[x; u]` with unit seeds (the derivatives exact, as given), where one pass of jets
    /// takes that many inputs; else its values only.
    pub(crate) fn set_from_jacobian(
        &mut self,
        f: &[f64],
        dfdx: &nalgebra::DMatrix<f64>,
        dfdu: &nalgebra::DMatrix<f64>,
    ) {
        let nx = dfdx.ncols();
        let n = nx + dfdu.ncols();
        self.values.copy_from_slice(f);
        self.record_jets(
            n,
            n <= JACOBIAN_CHUNK,
            n > JACOBIAN_CHUNK && n <= JACOBIAN_CHUNK_WIDE,
            |i| f[i],
            |i, l| {
                if l < nx {
                    dfdx[(i, l)]
                } else {
                    dfdu[(i, l - nx)]
                }
            },
        );
    }

    /// With the values recorded: the jets (`re(i)`, lane `l < n` of output `i` `lane(i, l)`,
    /// the lanes past `n` zero) into the narrow or the wide record, as `narrow` or `wide` says
    /// and the storage was made for; neither (or no lanes): the values only.
    fn record_jets(
        &mut self,
        n: usize,
        narrow: bool,
        wide: bool,
        re: impl Fn(usize) -> f64,
        lane: impl Fn(usize, usize) -> f64,
    ) {
        fn fill<const M: usize>(
            jets: &mut [crate::jet::Jet<M>],
            n: usize,
            re: impl Fn(usize) -> f64,
            lane: impl Fn(usize, usize) -> f64,
        ) {
            for (i, d) in jets.iter_mut().enumerate() {
                d.re = re(i);
                d.eps = std::array::from_fn(|l| if l < n { lane(i, l) } else { 0.0 });
            }
        }
        let nx = self.values.len();
        self.holds = Record::Values;
        if n == 0 {
            return;
        }
        if narrow && self.jets.len() == nx {
            fill(&mut self.jets, n, re, lane);
            self.holds = Record::Jets;
        } else if wide && self.wide.len() == nx {
            fill(&mut self.wide, n, re, lane);
            self.holds = Record::WideJets;
        }
    }

    /// The recorded flow in the scalar type `D`, if it holds one of that type.
    pub fn as_scalars<D: Scalar>(&self) -> Option<&[D]> {
        let jets: &dyn Any = match self.holds {
            Record::None => return None,
            Record::Jets => &self.jets,
            Record::WideJets => &self.wide,
            Record::Values => &(),
        };
        let values: &dyn Any = &self.values;
        jets.downcast_ref::<Vec<D>>()
            .or_else(|| values.downcast_ref::<Vec<D>>())
            .map(Vec::as_slice)
    }
}
