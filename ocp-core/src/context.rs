//! Per-call data handed to every term: time, node index, parameters and reference.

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
        }
    }

    /// The same context at another time (used by integrators for their intermediate stages).
    pub fn with_time(&self, t: f64) -> StageContext<'a> {
        StageContext { t, ..*self }
    }
}
