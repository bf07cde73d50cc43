//! Clarabel on the dense condensed QP, set up once and updated in place, and
//! the settings both Clarabel forms share ([`ClarabelForm`]; the sparse form is
//! [`super::sparse`]).
//!
//! Variables `z = [du; s]`, one slack `s_i >= 0` per soft state-bound row,
//! penalised by `rho (s_i^2 + s_i)`. Constraints, all in the nonnegative cone:
//!
//! ```text
//!  du <= upper,  -du <= -lower,
//!  R_i du - s_i <= upper_i - offset_i - R0_i dx0   (rows with a finite upper bound)
//! -R_i du - s_i <= offset_i + R0_i dx0 - lower_i   (rows with a finite lower bound)
//! -s <= 0
//! ```
//!
//! The sparsity pattern (dense upper triangle of `H`, full state rows) is fixed
//! at setup with presolve and zero-dropping off, so every later step only
//! updates values (`update_P`, `update_A`, `update_q`, `update_b`).

use super::QpStatus;
use crate::{CondensedQp, Model};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSettingsBuilderError, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverError, SolverStatus,
};

/// Which QP Clarabel gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClarabelForm {
    /// The dense condensed QP over the `N * NU` input corrections ([`ClarabelQp`]).
    Dense,
    /// The sparse multiple-shooting QP, states as variables and the dynamics as
    /// equality constraints ([`super::sparse::SparseClarabelQp`]).
    Sparse,
    /// The form that measured faster for the horizon: sparse from
    /// [`ClarabelForm::SPARSE_FROM`] stages on, dense below.
    Auto,
}

impl ClarabelForm {
    /// The horizon from which [`ClarabelForm::Auto`] picks the sparse form: it
    /// measured faster than the dense one at N = 20 and 40 (README,
    /// Benchmarks); below 20 nothing was measured, so the dense form stays.
    pub const SPARSE_FROM: usize = 20;

    /// The form used for a horizon of `n` stages ([`ClarabelForm::Auto`] resolved).
    pub fn resolve(self, n: usize) -> ClarabelForm {
        match self {
            ClarabelForm::Auto if n >= Self::SPARSE_FROM => ClarabelForm::Sparse,
            ClarabelForm::Auto => ClarabelForm::Dense,
            form => form,
        }
    }

    /// The name used by `asv bench` and the CLI: `dense`, `sparse` or `auto`.
    pub fn name(self) -> &'static str {
        match self {
            ClarabelForm::Dense => "dense",
            ClarabelForm::Sparse => "sparse",
            ClarabelForm::Auto => "auto",
        }
    }
}

impl std::str::FromStr for ClarabelForm {
    type Err = ClarabelSetupError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "dense" => Ok(ClarabelForm::Dense),
            "sparse" => Ok(ClarabelForm::Sparse),
            "auto" => Ok(ClarabelForm::Auto),
            _ => Err(ClarabelSetupError::Invalid {
                field: "form",
                value: s.to_string(),
                expected: "`dense`, `sparse` or `auto`",
            }),
        }
    }
}

/// Settings of the Clarabel backend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClarabelSettings {
    /// Absolute and relative gap and feasibility tolerance (default 1e-9). Below
    /// 1e-9 the regularisation and iterative refinement are tightened too.
    pub tolerance: f64,
    /// Iteration limit (default 100).
    pub max_iterations: u32,
    /// Which QP Clarabel solves (default [`ClarabelForm::Auto`]: the one that
    /// measured faster for the horizon).
    pub form: ClarabelForm,
    /// Iterative refinement of every KKT solve at tolerances of 1e-9 and above
    /// (default off; below 1e-9 it is always on, with tightened stops). The
    /// interior point's own stopping test uses the unregularised residuals, so
    /// refinement only sharpens the search directions; on the sparse form it
    /// was two thirds of the solve (its banded KKT is regularised, so every
    /// solve ran out the refinement steps) and changed the commands by nothing
    /// measurable (the `settings_timing` test in `tests/tests/sparse_qp.rs`).
    pub refinement: bool,
    /// Ruiz equilibration of the problem data at setup (default on, Clarabel's default).
    pub equilibrate: bool,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self { tolerance: 1e-9, max_iterations: 100, form: ClarabelForm::Auto, refinement: false, equilibrate: true }
    }
}

impl ClarabelSettings {
    /// Checks the settings: a finite positive tolerance, at least one iteration.
    pub fn validate(&self) -> Result<(), ClarabelSetupError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(ClarabelSetupError::Invalid {
                field: "tolerance",
                value: self.tolerance.to_string(),
                expected: "a finite number above 0",
            });
        }
        if self.max_iterations == 0 {
            return Err(ClarabelSetupError::Invalid {
                field: "max_iterations",
                value: "0".to_string(),
                expected: "at least 1",
            });
        }
        Ok(())
    }
}

/// Clarabel set up for one model's QP shape.
pub struct ClarabelQp {
    solver: DefaultSolver<f64>,
    layout: Layout,
    p_values: Vec<f64>,
    a_values: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

/// Where everything sits in Clarabel's problem data.
struct Layout {
    nv: usize,
    nx: usize,
    /// For each soft state row: its A row for the upper side and for the lower side.
    upper_rows: Vec<Option<usize>>,
    lower_rows: Vec<Option<usize>>,
    penalty: f64,
}

/// Setup failed: Clarabel refused the settings or the problem data. Each
/// variant keeps Clarabel's own error as its source.
#[derive(Debug, thiserror::Error)]
pub enum ClarabelSetupError {
    /// Clarabel's settings builder refused the settings (its error names the field).
    #[error("Clarabel setup failed: {0}")]
    Settings(#[from] DefaultSettingsBuilderError),
    /// Clarabel's setup refused the problem data (`SolverError::BadInputData`,
    /// which says what is inconsistent) or a setting (`SolverError::SettingsError`,
    /// which names the field).
    #[error("Clarabel setup failed: {0}")]
    Solver(#[from] SolverError),
    /// A setting of [`ClarabelSettings`] is out of its range.
    #[error("Clarabel setting `{field}` is {value}; it must be {expected}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// The value given.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
}

/// Clarabel's settings for ours (both forms use the same).
pub(super) fn settings(s: &ClarabelSettings) -> Result<DefaultSettings<f64>, ClarabelSetupError> {
    s.validate()?;
    // Below the default tolerances, the static regularisation and the refinement
    // stop are what limit accuracy: tighten them with the tolerance.
    let precise = s.tolerance < 1e-9;
    let mut builder = DefaultSettingsBuilder::default();
    builder
        .verbose(false)
        .static_regularization_constant(if precise { 1e-12 } else { 1e-8 })
        .iterative_refinement_reltol(if precise { 1e-16 } else { 1e-13 })
        .iterative_refinement_abstol(if precise { 1e-16 } else { 1e-12 })
        .iterative_refinement_max_iter(if precise { 50 } else { 10 })
        .iterative_refinement_enable(precise || s.refinement)
        .equilibrate_enable(s.equilibrate)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .tol_gap_abs(s.tolerance)
        .tol_gap_rel(s.tolerance)
        .tol_feas(s.tolerance)
        .tol_infeas_abs(s.tolerance)
        .tol_infeas_rel(s.tolerance)
        .max_iter(s.max_iterations);
    // The builder's own check first: `build` would turn its typed error (which
    // names the field) into text.
    builder.validate().map_err(SolverError::from)?;
    Ok(builder.build()?)
}

impl ClarabelQp {
    /// Sets Clarabel up for the shape of `M`'s QP, with the data of `qp` (which
    /// must have the final row structure: which state rows have finite bounds).
    pub fn new<M: Model>(qp: &CondensedQp<'_>, cfg: ClarabelSettings) -> Result<Self, ClarabelSetupError> {
        Self::with_sizes(M::NV, M::NX, M::NSB, M::state_penalty(), qp, cfg)
    }

    /// [`ClarabelQp::new`] for sizes known only at run time: `nv` QP variables,
    /// `nx` states, `nsb` soft state rows with slack penalty `penalty`.
    pub fn with_sizes(
        nv: usize,
        nx: usize,
        nsb: usize,
        penalty: f64,
        qp: &CondensedQp<'_>,
        cfg: ClarabelSettings,
    ) -> Result<Self, ClarabelSetupError> {
        let n = nv + nsb;
        // Row layout of A.
        let mut upper_rows = vec![None; nsb];
        let mut lower_rows = vec![None; nsb];
        let mut m = 2 * nv;
        for i in 0..nsb {
            if qp.state_upper[i].is_finite() {
                upper_rows[i] = Some(m);
                m += 1;
            }
            if qp.state_lower[i].is_finite() {
                lower_rows[i] = Some(m);
                m += 1;
            }
        }
        let slack_rows = m;
        m += nsb;
        let layout = Layout { nv, nx, upper_rows, lower_rows, penalty };
        // P: dense upper triangle of H, then the slack diagonal.
        let (mut colptr, mut rowval) = (vec![0], Vec::new());
        for j in 0..n {
            if j < nv {
                rowval.extend(0..=j);
            } else {
                rowval.push(j);
            }
            colptr.push(rowval.len());
        }
        let mut p_values = Vec::with_capacity(rowval.len());
        layout.fill_p(qp, &mut p_values);
        let p = CscMatrix::new(n, n, colptr, rowval, p_values.clone());
        // A, column by column, in the order `fill_a` writes values.
        let (mut colptr, mut rowval) = (vec![0], Vec::new());
        for j in 0..n {
            let rows = |i: usize| layout.upper_rows[i].into_iter().chain(layout.lower_rows[i]);
            if j < nv {
                rowval.push(j);
                rowval.push(nv + j);
                for i in 0..nsb {
                    rowval.extend(rows(i));
                }
            } else {
                let i = j - nv;
                rowval.extend(rows(i));
                rowval.push(slack_rows + i);
            }
            colptr.push(rowval.len());
        }
        let mut a_values = Vec::with_capacity(rowval.len());
        layout.fill_a(qp, &mut a_values);
        let a = CscMatrix::new(m, n, colptr, rowval, a_values.clone());
        let (mut q, mut b) = (vec![0.0; n], vec![0.0; m]);
        layout.fill_q(qp, &vec![0.0; nx], &mut q);
        layout.fill_b(qp, &vec![0.0; nx], &mut b);
        let cones = [NonnegativeConeT(m)];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings(&cfg)?)?;
        Ok(Self { solver, layout, p_values, a_values, q, b })
    }

    /// The preparation phase: new Hessian and state rows (they depend on the
    /// linearisation, not on the measurement).
    ///
    /// Non-finite data (a linearisation gone wrong) is refused before it
    /// reaches Clarabel: taken in, it stays in the solver's scaled data and
    /// every later solve fails, even after the data is good again (found by
    /// `tests/tests/faults.rs`).
    pub fn prepare(&mut self, qp: &CondensedQp<'_>) -> Result<(), QpStatus> {
        self.layout.fill_p(qp, &mut self.p_values);
        self.layout.fill_a(qp, &mut self.a_values);
        if self.p_values.iter().chain(&self.a_values).any(|v| !v.is_finite()) {
            return Err(QpStatus::NumericalError);
        }
        self.solver.update_P(&self.p_values).map_err(|_| QpStatus::NumericalError)?;
        self.solver.update_A(&self.a_values).map_err(|_| QpStatus::NumericalError)
    }

    /// The feedback phase: gradient and bounds for `dx0`, then the solve. Writes
    /// `du` and returns the status and Clarabel's iteration count.
    pub fn solve(&mut self, qp: &CondensedQp<'_>, dx0: &[f64], du: &mut [f64]) -> (QpStatus, u32) {
        self.layout.fill_q(qp, dx0, &mut self.q);
        self.layout.fill_b(qp, dx0, &mut self.b);
        if self.q.iter().chain(&self.b).any(|v| !v.is_finite()) {
            return (QpStatus::NumericalError, 0);
        }
        if self.solver.update_q(&self.q).is_err() || self.solver.update_b(&self.b).is_err() {
            return (QpStatus::NumericalError, 0);
        }
        self.solver.solve();
        let sol = &self.solver.solution;
        let status = qp_status(sol.status);
        if status == QpStatus::Solved {
            du.copy_from_slice(&sol.x[..self.layout.nv]);
            if du.iter().any(|v| !v.is_finite()) {
                return (QpStatus::NumericalError, sol.iterations);
            }
        }
        (status, sol.iterations)
    }

    /// Clarabel's own status and iteration count of the last solve.
    pub fn last_status(&self) -> (SolverStatus, u32) {
        (self.solver.solution.status, self.solver.solution.iterations)
    }

    /// The slack values of the last solve (how far soft state bounds were exceeded).
    pub fn slacks(&self) -> &[f64] {
        &self.solver.solution.x[self.layout.nv..]
    }
}

impl Layout {
    fn fill_p(&self, qp: &CondensedQp<'_>, out: &mut Vec<f64>) {
        let nv = self.nv;
        out.clear();
        for j in 0..nv {
            for i in 0..=j {
                out.push(qp.h[i * nv + j]);
            }
        }
        out.extend(std::iter::repeat_n(2.0 * self.penalty, self.upper_rows.len()));
    }

    fn fill_a(&self, qp: &CondensedQp<'_>, out: &mut Vec<f64>) {
        let (nv, nsb) = (self.nv, self.upper_rows.len());
        out.clear();
        for j in 0..nv {
            out.push(1.0);
            out.push(-1.0);
            for i in 0..nsb {
                let rij = qp.state_rows[i * nv + j];
                if self.upper_rows[i].is_some() {
                    out.push(rij);
                }
                if self.lower_rows[i].is_some() {
                    out.push(-rij);
                }
            }
        }
        for i in 0..nsb {
            if self.upper_rows[i].is_some() {
                out.push(-1.0);
            }
            if self.lower_rows[i].is_some() {
                out.push(-1.0);
            }
            out.push(-1.0);
        }
    }

    fn fill_q(&self, qp: &CondensedQp<'_>, dx0: &[f64], q: &mut [f64]) {
        let (nv, nx) = (self.nv, self.nx);
        for (v, qv) in q[..nv].iter_mut().enumerate() {
            let mut s = qp.g[v];
            for (g, d) in qp.g_x0[v * nx..(v + 1) * nx].iter().zip(&dx0[..nx]) {
                s += g * d;
            }
            *qv = s;
        }
        for s in &mut q[nv..] {
            *s = self.penalty;
        }
    }

    fn fill_b(&self, qp: &CondensedQp<'_>, dx0: &[f64], b: &mut [f64]) {
        let (nv, nx, nsb) = (self.nv, self.nx, self.upper_rows.len());
        for v in 0..nv {
            b[v] = qp.upper[v];
            b[nv + v] = -qp.lower[v];
        }
        for i in 0..nsb {
            let mut value = qp.state_offset[i];
            for (r, d) in qp.state_rows_x0[i * nx..(i + 1) * nx].iter().zip(&dx0[..nx]) {
                value += r * d;
            }
            if let Some(r) = self.upper_rows[i] {
                b[r] = qp.state_upper[i] - value;
            }
            if let Some(r) = self.lower_rows[i] {
                b[r] = value - qp.state_lower[i];
            }
        }
        let len = b.len();
        for s in &mut b[len - nsb..] {
            *s = 0.0;
        }
    }
}

/// Clarabel's status as the QP status of a step: "almost" solved counts as
/// solved, an iteration or time limit as [`QpStatus::MaxIterations`], any
/// (almost) infeasibility as [`QpStatus::Infeasible`], the rest as a numerical error.
pub(crate) fn qp_status(status: SolverStatus) -> QpStatus {
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Solved,
        SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::MaxIterations,
        SolverStatus::PrimalInfeasible
        | SolverStatus::DualInfeasible
        | SolverStatus::AlmostPrimalInfeasible
        | SolverStatus::AlmostDualInfeasible => QpStatus::Infeasible,
        _ => QpStatus::NumericalError,
    }
}
