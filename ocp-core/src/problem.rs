//! The problem container: one dynamics, named costs and soft constraints, a reference and a
//! parameter vector.

use crate::autodiff::AdScratch;
use crate::collection::TermSet;
use crate::constraint::Constraint;
use crate::cost::Cost;
use crate::discretization::Integrator;
use crate::dynamics::Dynamics;
use crate::error::OcpError;
use crate::penalty::Penalty;
use crate::reference::ReferenceTrajectory;
use crate::soft_constraint::SoftConstraint;

/// An optimal-control problem
///
/// `min S(x_N, t_N) + sum_k dt [ l(x_k, u_k, t_k) + sum_j P_j(h_j(x_k, u_k, t_k)) ]`
/// subject to `x_{k+1} = F(x_k, u_k, t_k)`, `x_0` given, and the hard constraints
/// `g(x_k, u_k, t_k) >= 0`, `g_N(x_N, t_N) >= 0` if any, without its horizon (that is the
/// solver's setting).
///
/// Terms are held by name in [`TermSet`]s, so a user can switch one off (or reweight it)
/// between solves without rebuilding anything.
pub struct OcpProblem {
    dynamics: Box<dyn Dynamics>,
    /// How the continuous dynamics are discretised.
    pub integrator: Integrator,
    /// Stage costs `l`, multiplied by `dt` in the objective.
    pub stage_costs: TermSet<dyn Cost>,
    /// Terminal costs `S` (evaluated with an empty `u`).
    pub terminal_costs: TermSet<dyn Cost>,
    /// Penalised stage constraints, multiplied by `dt` in the objective.
    pub stage_constraints: TermSet<SoftConstraint>,
    /// Penalised terminal constraints (evaluated with an empty `u`).
    pub terminal_constraints: TermSet<SoftConstraint>,
    /// Hard stage constraints `h(x_k, u_k, t_k) >= 0` at every stage node: the solver keeps
    /// them satisfied (to its tolerance) instead of penalising them. Switch them by name with
    /// [`TermSet::set_active`]; their weight is not used.
    pub hard_constraints: TermSet<dyn Constraint>,
    /// Hard terminal constraints `h(x_N, t_N) >= 0` (evaluated with an empty `u`).
    pub terminal_hard_constraints: TermSet<dyn Constraint>,
    /// Reference seen by every term through [`crate::StageContext`].
    pub reference: ReferenceTrajectory,
    /// Parameters seen by every term through [`crate::StageContext::params`]; change their
    /// values between solves freely. Each term declares how many it reads (`n_params`, 0 by
    /// default); every solve checks that this vector is at least that long, and that the
    /// number has not changed since the solver's set-up.
    pub parameters: Vec<f64>,
}

impl OcpProblem {
    /// A problem with the given dynamics (RK4), no terms, a zero reference and no parameters.
    pub fn new(dynamics: impl Dynamics + 'static) -> Self {
        Self::from_boxed(Box::new(dynamics))
    }

    /// As [`OcpProblem::new`] from boxed dynamics.
    pub fn from_boxed(dynamics: Box<dyn Dynamics>) -> Self {
        let (nx, nu) = (dynamics.nx(), dynamics.nu());
        Self {
            dynamics,
            integrator: Integrator::Rk4,
            stage_costs: TermSet::new(),
            terminal_costs: TermSet::new(),
            stage_constraints: TermSet::new(),
            terminal_constraints: TermSet::new(),
            hard_constraints: TermSet::new(),
            terminal_hard_constraints: TermSet::new(),
            reference: ReferenceTrajectory::new(nx, nu, vec![], vec![], vec![])
                .expect("empty reference is valid"),
            parameters: Vec::new(),
        }
    }

    /// The dynamics.
    pub fn dynamics(&self) -> &dyn Dynamics {
        self.dynamics.as_ref()
    }

    /// Number of states.
    pub fn nx(&self) -> usize {
        self.dynamics.nx()
    }

    /// Number of inputs.
    pub fn nu(&self) -> usize {
        self.dynamics.nu()
    }

    /// Adds a stage cost.
    ///
    /// # Errors
    /// Duplicate name, or dimensions that differ from the dynamics'.
    pub fn add_stage_cost(
        &mut self,
        name: &str,
        cost: impl Cost + 'static,
    ) -> Result<&mut Self, OcpError> {
        check_dims(name, self.nx(), self.nu(), cost.nx(), Some(cost.nu()))?;
        self.stage_costs.add(name, Box::new(cost))?;
        Ok(self)
    }

    /// Adds a terminal cost.
    ///
    /// # Errors
    /// Duplicate name, or a state dimension that differs from the dynamics'.
    pub fn add_terminal_cost(
        &mut self,
        name: &str,
        cost: impl Cost + 'static,
    ) -> Result<&mut Self, OcpError> {
        check_dims(name, self.nx(), self.nu(), cost.nx(), None)?;
        self.terminal_costs.add(name, Box::new(cost))?;
        Ok(self)
    }

    /// Adds a penalised stage constraint `h(x, u, t) >= 0`.
    ///
    /// # Errors
    /// Duplicate name, or dimensions that differ from the dynamics'.
    pub fn add_soft_constraint(
        &mut self,
        name: &str,
        constraint: impl Constraint + 'static,
        penalty: impl Penalty + 'static,
    ) -> Result<&mut Self, OcpError> {
        check_dims(
            name,
            self.nx(),
            self.nu(),
            constraint.nx(),
            Some(constraint.nu()),
        )?;
        self.stage_constraints
            .add(name, Box::new(SoftConstraint::new(constraint, penalty)))?;
        Ok(self)
    }

    /// Adds a penalised terminal constraint `h(x, t) >= 0`.
    ///
    /// # Errors
    /// Duplicate name, or a state dimension that differs from the dynamics'.
    pub fn add_terminal_soft_constraint(
        &mut self,
        name: &str,
        constraint: impl Constraint + 'static,
        penalty: impl Penalty + 'static,
    ) -> Result<&mut Self, OcpError> {
        check_dims(name, self.nx(), self.nu(), constraint.nx(), None)?;
        self.terminal_constraints
            .add(name, Box::new(SoftConstraint::new(constraint, penalty)))?;
        Ok(self)
    }

    /// Adds a hard stage constraint `h(x, u, t) >= 0` (possibly nonlinear), kept satisfied at
    /// every stage node by solvers that support hard constraints (ocp-sqp solves its QP
    /// subproblems with an interior-point method when any exists).
    ///
    /// # Errors
    /// Duplicate name, or dimensions that differ from the dynamics'.
    pub fn add_hard_constraint(
        &mut self,
        name: &str,
        constraint: impl Constraint + 'static,
    ) -> Result<&mut Self, OcpError> {
        check_dims(
            name,
            self.nx(),
            self.nu(),
            constraint.nx(),
            Some(constraint.nu()),
        )?;
        self.hard_constraints.add(name, Box::new(constraint))?;
        Ok(self)
    }

    /// Adds a hard terminal constraint `h(x_N, t) >= 0`.
    ///
    /// # Errors
    /// Duplicate name, or a state dimension that differs from the dynamics'.
    pub fn add_terminal_hard_constraint(
        &mut self,
        name: &str,
        constraint: impl Constraint + 'static,
    ) -> Result<&mut Self, OcpError> {
        check_dims(name, self.nx(), self.nu(), constraint.nx(), None)?;
        self.terminal_hard_constraints
            .add(name, Box::new(constraint))?;
        Ok(self)
    }

    /// Whether the problem has any hard constraint term (active or not).
    pub fn has_hard_constraints(&self) -> bool {
        !self.hard_constraints.is_empty() || !self.terminal_hard_constraints.is_empty()
    }

    /// Checks every term's dimensions against the dynamics and the reference's.
    ///
    /// # Errors
    /// The first mismatch found, naming the term.
    pub fn validate(&self) -> Result<(), OcpError> {
        let (nx, nu) = (self.nx(), self.nu());
        for t in &self.stage_costs {
            check_dims(t.name(), nx, nu, t.term().nx(), Some(t.term().nu()))?;
        }
        for t in &self.terminal_costs {
            check_dims(t.name(), nx, nu, t.term().nx(), None)?;
        }
        for t in &self.stage_constraints {
            let c = t.term().constraint();
            check_dims(t.name(), nx, nu, c.nx(), Some(c.nu()))?;
            check_single_entry_rows(t.name(), c, nx, nu)?;
        }
        for t in &self.terminal_constraints {
            let c = t.term().constraint();
            check_dims(t.name(), nx, nu, c.nx(), None)?;
            // A soft terminal term may keep a stage box's input rows: with no input at the
            // terminal node they read the bound itself and are inert.
            check_single_entry_rows(t.name(), c, nx, nu)?;
        }
        for t in &self.hard_constraints {
            check_dims(t.name(), nx, nu, t.term().nx(), Some(t.term().nu()))?;
            check_single_entry_rows(t.name(), t.term(), nx, nu)?;
        }
        for t in &self.terminal_hard_constraints {
            check_dims(t.name(), nx, nu, t.term().nx(), None)?;
            check_single_entry_rows(t.name(), t.term(), nx, 0)?;
        }
        if self.reference.nx() != nx {
            return Err(OcpError::DimensionMismatch {
                term: "reference".into(),
                what: "nx",
                expected: nx,
                found: self.reference.nx(),
            });
        }
        if self.reference.nu() != nu {
            return Err(OcpError::DimensionMismatch {
                term: "reference".into(),
                what: "nu",
                expected: nu,
                found: self.reference.nu(),
            });
        }
        self.check_parameter_count()?;
        if let Some(i) = self.parameters.iter().position(|p| !p.is_finite()) {
            return Err(OcpError::invalid(
                format!("parameters[{i}]"),
                "is not finite",
            ));
        }
        Ok(())
    }

    /// Checks that [`OcpProblem::parameters`] holds at least as many entries as every term
    /// reads (`n_params` of the dynamics and of each term, switched on or off).
    ///
    /// # Errors
    /// The first term that reads more parameters than the problem has, by name.
    pub fn check_parameter_count(&self) -> Result<(), OcpError> {
        let have = self.parameters.len();
        let too_few = |name: &str, need: usize| {
            Err(OcpError::invalid(
                "parameters",
                format!(
                    "term '{name}' reads {need} parameter(s) but the problem has {have}; \
                     set `OcpProblem::parameters` before solving"
                ),
            ))
        };
        if self.dynamics.n_params() > have {
            return too_few("dynamics", self.dynamics.n_params());
        }
        for t in self.stage_costs.iter().chain(&self.terminal_costs) {
            if t.term().n_params() > have {
                return too_few(t.name(), t.term().n_params());
            }
        }
        for t in self
            .stage_constraints
            .iter()
            .chain(&self.terminal_constraints)
        {
            let need = t.term().constraint().n_params();
            if need > have {
                return too_few(t.name(), need);
            }
        }
        for t in self
            .hard_constraints
            .iter()
            .chain(&self.terminal_hard_constraints)
        {
            if t.term().n_params() > have {
                return too_few(t.name(), t.term().n_params());
            }
        }
        Ok(())
    }

    /// Largest number of values of any soft or hard constraint.
    pub fn max_nh(&self) -> usize {
        self.stage_constraints
            .iter()
            .chain(self.terminal_constraints.iter())
            .map(|t| t.term().nh())
            .chain(
                self.hard_constraints
                    .iter()
                    .chain(self.terminal_hard_constraints.iter())
                    .map(|t| t.term().nh()),
            )
            .max()
            .unwrap_or(0)
    }

    /// Automatic-differentiation scratch large enough for every term of this problem.
    pub fn make_scratch(&self) -> AdScratch {
        let (nx, nu) = (self.nx(), self.nu());
        AdScratch::for_sizes(nx + nu, nx.max(self.max_nh()).max(1), 5 * nx)
    }
}

/// A constraint's [`Constraint::single_entry_rows`], when it declares them, must list one row
/// per `h` entry, each on an entry that exists (`nu = 0` for a hard terminal term: there is no
/// input at the terminal node to bound): the solvers index by them.
fn check_single_entry_rows(
    name: &str,
    c: &dyn Constraint,
    nx: usize,
    nu: usize,
) -> Result<(), OcpError> {
    let Some(rows) = c.single_entry_rows() else {
        return Ok(());
    };
    if rows.len() != c.nh() {
        return Err(OcpError::invalid(
            name,
            format!(
                "single_entry_rows lists {} row(s) but the constraint has nh = {}",
                rows.len(),
                c.nh()
            ),
        ));
    }
    for (i, r) in rows.iter().enumerate() {
        if !r.target.fits(nx, nu) || !r.coefficient.is_finite() {
            return Err(OcpError::invalid(
                name,
                format!(
                    "single_entry_rows[{i}] reads {:?} with coefficient {} (nx = {nx}, nu = {nu})",
                    r.target, r.coefficient
                ),
            ));
        }
    }
    Ok(())
}

fn check_dims(
    name: &str,
    nx: usize,
    nu: usize,
    tnx: usize,
    tnu: Option<usize>,
) -> Result<(), OcpError> {
    if tnx != nx {
        return Err(OcpError::DimensionMismatch {
            term: name.into(),
            what: "nx",
            expected: nx,
            found: tnx,
        });
    }
    if let Some(tnu) = tnu {
        if tnu != nu {
            return Err(OcpError::DimensionMismatch {
                term: name.into(),
                what: "nu",
                expected: nu,
                found: tnu,
            });
        }
    }
    Ok(())
}
