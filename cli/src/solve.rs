//! `asv solve`: one instance of the MPC's optimal-control problem in, its
//! solution out, for checking and reproducing a controller's step outside the loop.
//!
//! The problem is eq. 11 in single-shooting form: the states follow from `q0`
//! and the inputs by the spec's RK4 step; the inputs are bounded.
//!
//! - `rti`: exactly one real-time iteration from the guess (the controller's step);
//! - `converged`: Gauss-Newton SQP on the simulated trajectory with an Armijo
//!   line search on the cost until the KKT residuals are below the tolerance
//!   ([`runtime::converged`], the library this command parses and prints around).

use crate::controller::{QpChoice, SolverChoice, WithModel};
use runtime::converged::{self, Kkt, OcpSolver};
use runtime::{Model, QpStatus, Rti, Settings};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// The instance file.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Instance {
    /// Initial state `[x, y, psi, u, v, r]`.
    pub q0: Vec<f64>,
    /// The references.
    pub reference: Trajectory,
    /// Optional guess (default: `q0` repeated and zero inputs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guess: Option<Trajectory>,
    /// Runtime parameters by name (default: the spec's defaults).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parameters: BTreeMap<String, f64>,
    /// Residual weights file (safetensors), relative to the instance file; `--weights`
    /// overrides it. Without either a residual runs with zero weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<String>,
    /// The residual's history window: `history` rows of the spec's residual features,
    /// newest past sample first (default: `q0`'s features with zero thrust, as the
    /// controller starts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<Vec<Vec<f64>>>,
    /// The input applied before the horizon, `u_{-1}` of the input-rate cost
    /// (`[cost] input_rate`; default: zero thrust).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub previous_input: Option<Vec<f64>>,
}

/// States and inputs, row by row.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    /// `N + 1` rows of 6.
    pub states: Vec<Vec<f64>>,
    /// `N` rows of `NU`.
    pub inputs: Vec<Vec<f64>>,
}

/// The solution file.
#[derive(Debug, Serialize)]
pub struct Solution {
    /// `solved`, `max_iterations`, `line_search_failed`, or the QP's failure.
    pub status: String,
    /// SQP iterations (QP solves).
    pub iterations: usize,
    /// `N` rows of `NU`.
    pub inputs: Vec<Vec<f64>>,
    /// `N + 1` rows of 6.
    pub states: Vec<Vec<f64>>,
    /// Eq. 11 as written (no 1/2, no dt, heading wrapped) for the returned states and inputs.
    pub cost: f64,
    /// KKT residuals at the returned point.
    pub kkt: Kkt,
    /// Inputs at a bound (within 1e-9).
    pub active_bounds: usize,
    /// Wall time of the solve, seconds.
    pub time_s: f64,
    /// Which solver.
    pub solver: String,
}

/// A bad instance: which field, which index, what was expected.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct InstanceError {
    /// The instance file.
    pub file: String,
    /// What is wrong.
    pub message: String,
}

/// Why a checked instance could not be solved.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// The converged mode was asked for a spec with soft state bounds.
    #[error(
        "the converged mode handles input bounds; this spec has soft state bounds ([bounds.state]), use --mode rti"
    )]
    ConvergedWithStateBounds,
    /// A compiled-in generated solver could not be set up.
    #[error(transparent)]
    Setup(#[from] runtime::SetupError),
    /// A compiled-in generated solver refused the parameters, references, weights or history.
    #[error(transparent)]
    Input(#[from] runtime::InputError),
    /// The generic solver could not be set up or refused the data.
    #[error(transparent)]
    Generic(#[from] generic::GenericError),
    /// The spec's generated solver could not be found, built or opened
    /// (the error of [`crate::controller`]'s lookup or of the solver cache).
    #[error("{0}")]
    Solver(Box<dyn std::error::Error + Send + Sync>),
    /// The solver cache's library could not make a solver.
    #[error(transparent)]
    Load(#[from] solver_cache::LoadError),
    /// The solver cache's library refused the parameters, references, weights or history.
    #[error(transparent)]
    Call(#[from] solver_cache::CallError),
    /// The residual weights file does not load or does not fit the spec.
    #[error(transparent)]
    Weights(#[from] runtime::WeightsError),
}

impl SolveError {
    /// Whether the user can fix this by changing the spec, the instance, the
    /// weights or the options, as opposed to a failure of asv or its build.
    /// (`asv solve` exits 2 on every failure for now; this is the kind to map
    /// exit codes from, never the message.)
    #[allow(dead_code)]
    pub fn is_user_error(&self) -> bool {
        match self {
            SolveError::ConvergedWithStateBounds
            | SolveError::Setup(_)
            | SolveError::Input(_)
            | SolveError::Generic(_)
            | SolveError::Weights(_) => true,
            SolveError::Load(e) => e.is_user_error(),
            SolveError::Call(e) => e.is_user_error(),
            SolveError::Solver(_) => false,
        }
    }

    /// [`SolveError::Solver`] from the controller lookup's error.
    fn solver(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        SolveError::Solver(e.into())
    }
}

fn shape(file: &str, field: &str, rows: &[Vec<f64>], n: usize, m: usize) -> Result<(), InstanceError> {
    let err = |message: String| InstanceError { file: file.to_string(), message };
    if rows.len() != n {
        return Err(err(format!("`{field}` needs {n} rows, found {}", rows.len())));
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != m {
            return Err(err(format!("`{field}[{i}]` needs {m} numbers, found {}", row.len())));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(err(format!("`{field}[{i}][{j}]` is not a finite number")));
        }
    }
    Ok(())
}

/// A checked problem: everything flattened for the solvers.
pub struct Problem {
    /// Initial state.
    pub q0: Vec<f64>,
    /// `(N + 1) * 6` references.
    pub x_ref: Vec<f64>,
    /// `N * NU` references.
    pub u_ref: Vec<f64>,
    /// Guess states.
    pub x_guess: Vec<f64>,
    /// Guess inputs.
    pub u_guess: Vec<f64>,
    /// Parameters in the spec's order.
    pub p: Vec<f64>,
    /// The residual's history window, flattened (empty without a residual).
    pub history: Vec<f64>,
    /// The weights file named by the instance, resolved against its folder.
    pub weights: Option<std::path::PathBuf>,
    /// `u_{-1}` of the input-rate cost, `NU`.
    pub previous_input: Vec<f64>,
}

impl Instance {
    /// Parses and checks an instance for `spec`.
    pub fn parse(text: &str, file: &str, spec: &codegen::Spec) -> Result<(Instance, Problem), InstanceError> {
        let err = |message: String| InstanceError { file: file.to_string(), message };
        let inst: Instance =
            serde_json::from_str(text).map_err(|e| err(format!("line {}, column {}: {e}", e.line(), e.column())))?;
        let (n, nu) = (spec.horizon, spec.nu());
        shape(file, "q0", std::slice::from_ref(&inst.q0), 1, 6)?;
        shape(file, "reference.states", &inst.reference.states, n + 1, 6)?;
        shape(file, "reference.inputs", &inst.reference.inputs, n, nu)?;
        let (x_guess, u_guess) = match &inst.guess {
            Some(g) => {
                shape(file, "guess.states", &g.states, n + 1, 6)?;
                shape(file, "guess.inputs", &g.inputs, n, nu)?;
                (g.states.concat(), g.inputs.concat())
            }
            None => (inst.q0.repeat(n + 1), vec![0.0; n * nu]),
        };
        let mut p: Vec<f64> = spec.parameters.iter().map(|p| p.default).collect();
        for (name, value) in &inst.parameters {
            let Some(i) = spec.parameters.iter().position(|q| &q.name == name) else {
                let known: Vec<&str> = spec.parameters.iter().map(|p| p.name.as_str()).collect();
                return Err(err(format!(
                    "`parameters.{name}` is not a parameter of the spec (it has: {})",
                    if known.is_empty() { "none".to_string() } else { known.join(", ") }
                )));
            };
            if !value.is_finite() {
                return Err(err(format!("`parameters.{name}` is not a finite number")));
            }
            p[i] = *value;
        }
        let history = match (&spec.residual, &inst.history) {
            (None, Some(_)) => return Err(err("`history` is given, but the spec has no [residual]".into())),
            (None, None) => vec![],
            (Some(r), Some(h)) => {
                shape(file, "history", h, r.history_samples, r.features.len())?;
                h.concat()
            }
            (Some(r), None) => {
                let row: Vec<f64> = r.features.iter().map(|&i| if i < 6 { inst.q0[i] } else { 0.0 }).collect();
                row.repeat(r.history_samples)
            }
        };
        if inst.weights.is_some() && spec.residual.is_none() {
            return Err(err("`weights` is given, but the spec has no [residual]".into()));
        }
        let previous_input = match &inst.previous_input {
            Some(u) => {
                shape(file, "previous_input", std::slice::from_ref(u), 1, nu)?;
                u.clone()
            }
            None => vec![0.0; nu],
        };
        let dir = std::path::Path::new(file).parent().unwrap_or(std::path::Path::new(""));
        let problem = Problem {
            previous_input,
            history,
            weights: inst.weights.as_ref().map(|w| dir.join(w)),
            q0: inst.q0.clone(),
            x_ref: inst.reference.states.concat(),
            u_ref: inst.reference.inputs.concat(),
            x_guess,
            u_guess,
            p,
        };
        Ok((inst, problem))
    }
}

/// What `asv solve` needs of a solver beyond the converged mode's
/// [`OcpSolver`]: a name, the references and the residual.
trait SolveSolver {
    fn name(&self) -> String;
    /// Sets the references.
    fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), SolveError>;
    /// Sets `u_{-1}` of the input-rate cost.
    fn set_previous_input(&mut self, u: &[f64]) -> Result<(), SolveError>;
    /// Loads residual weights (folded, flat layout) and the history window.
    fn set_residual(&mut self, flat: &[f64], history: &[f64]) -> Result<(), SolveError>;
    /// The solver as the converged mode drives it.
    fn as_ocp(&mut self) -> &mut dyn OcpSolver;
}

struct GeneratedOcp<M: Model> {
    rti: Rti<M>,
    label: String,
}

impl<M: Model> SolveSolver for GeneratedOcp<M> {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), SolveError> {
        Ok(self.rti.set_reference(x_ref, u_ref)?)
    }
    fn set_previous_input(&mut self, u: &[f64]) -> Result<(), SolveError> {
        Ok(self.rti.set_previous_input(u)?)
    }
    fn set_residual(&mut self, flat: &[f64], history: &[f64]) -> Result<(), SolveError> {
        self.rti.set_weights(flat)?;
        Ok(self.rti.set_history(history)?)
    }
    fn as_ocp(&mut self) -> &mut dyn OcpSolver {
        &mut self.rti
    }
}

impl SolveSolver for generic::GenericSolver {
    fn name(&self) -> String {
        "generic solver (Clarabel)".into()
    }
    fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), SolveError> {
        Ok(generic::GenericSolver::set_reference(self, x_ref, u_ref)?)
    }
    fn set_previous_input(&mut self, u: &[f64]) -> Result<(), SolveError> {
        Ok(generic::GenericSolver::set_previous_input(self, u)?)
    }
    fn set_residual(&mut self, flat: &[f64], history: &[f64]) -> Result<(), SolveError> {
        self.set_weights(flat)?;
        Ok(self.set_history(history)?)
    }
    fn as_ocp(&mut self) -> &mut dyn OcpSolver {
        self
    }
}

/// A generated solver from the solver cache, through its C ABI.
struct LoadedOcp {
    solver: solver_cache::LoadedSolver,
    label: String,
}

impl OcpSolver for LoadedOcp {
    fn rti(&mut self, q0: &[f64]) -> (QpStatus, Vec<f64>, Vec<f64>) {
        let status = match self.solver.iterate(q0) {
            Ok(0) => QpStatus::Solved,
            Ok(1) => QpStatus::MaxIterations,
            Ok(2) => QpStatus::Infeasible,
            _ => QpStatus::NumericalError,
        };
        let (x, u) = self.solver.plan();
        (status, u, x)
    }
    fn set_guess(&mut self, x: &[f64], u: &[f64]) {
        let _ = self.solver.set_guess(x, u);
    }
    fn gradient(&mut self) -> Vec<f64> {
        self.solver.gradient()
    }
    fn step(&mut self, q: &[f64], u: &[f64]) -> Vec<f64> {
        let mut next = vec![0.0; 6];
        let _ = self.solver.model_step(q, u, &mut next);
        next
    }
}

impl SolveSolver for LoadedOcp {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), SolveError> {
        Ok(self.solver.set_reference(x_ref, u_ref)?)
    }
    fn set_previous_input(&mut self, u: &[f64]) -> Result<(), SolveError> {
        Ok(self.solver.set_previous_input(u)?)
    }
    fn set_residual(&mut self, flat: &[f64], history: &[f64]) -> Result<(), SolveError> {
        self.solver.set_weights(flat)?;
        Ok(self.solver.set_history(history)?)
    }
    fn as_ocp(&mut self) -> &mut dyn OcpSolver {
        self
    }
}

/// Settings of a solve.
pub struct SolveOptions {
    /// `rti` or converged.
    pub converged: bool,
    /// KKT tolerance of the converged mode.
    pub tolerance: f64,
    /// Iteration limit of the converged mode.
    pub max_iterations: usize,
    /// Which solver.
    pub solver: SolverChoice,
    /// Which QP solver for a generated solver.
    pub qp: QpChoice,
    /// Residual weights file (overrides the instance's `weights`).
    pub weights: Option<std::path::PathBuf>,
}

fn generated<M: Model + 'static>(qp: QpChoice, name: &str, p: &[f64]) -> Result<Box<dyn SolveSolver>, SolveError> {
    let mut settings = Settings::for_model::<M>();
    settings.clarabel.tolerance = 1e-11;
    settings.clarabel.max_iterations = 200;
    qp.apply(&mut settings);
    let mut rti = Rti::<M>::new(settings)?;
    rti.set_parameters(p)?;
    Ok(Box::new(GeneratedOcp { rti, label: crate::controller::label::<M>(name, &settings) }))
}

fn solver_for(spec: &codegen::Spec, o: &SolveOptions, pr: &Problem) -> Result<Box<dyn SolveSolver>, SolveError> {
    let mut s: Box<dyn SolveSolver> = match o.solver {
        SolverChoice::Generic => {
            let settings = runtime::ClarabelSettings { tolerance: 1e-11, max_iterations: 200, ..Default::default() };
            let mut solver = generic::GenericSolver::new(spec, settings)?;
            solver.set_parameters(&pr.p)?;
            Box::new(solver)
        }
        SolverChoice::Generated if crate::controller::is_compiled_in(spec) => {
            struct Build<'a>(QpChoice, &'a [f64]);
            impl WithModel for Build<'_> {
                type Output = Result<Box<dyn SolveSolver>, SolveError>;
                fn build<M: Model + 'static>(self, name: &'static str) -> Self::Output {
                    generated::<M>(self.0, name, self.1)
                }
            }
            crate::controller::with_generated(spec, Build(o.qp, &pr.p)).map_err(SolveError::solver)??
        }
        SolverChoice::Generated | SolverChoice::Cached => {
            let library = crate::controller::cached_library(spec).map_err(SolveError::solver)?;
            let qp = crate::controller::loaded_qp(o.qp).map_err(SolveError::solver)?;
            let mut solver = library.solver_with(qp, 1e-11, 200)?;
            solver.set_parameters(&pr.p)?;
            Box::new(LoadedOcp { solver, label: format!("generated {} (cached library, {:?} QP)", spec.name, o.qp) })
        }
    };
    s.set_reference(&pr.x_ref, &pr.u_ref)?;
    s.set_previous_input(&pr.previous_input)?;
    s.as_ocp().set_guess(&pr.x_guess, &pr.u_guess);
    if let Some(r) = &spec.residual {
        let mut flat = vec![0.0; learn::layout_of(spec).map(|l| l.flat_len()).unwrap_or(0)];
        if let Some(path) = o.weights.as_ref().or(pr.weights.as_ref()) {
            let w = runtime::WeightsFile::load(path)?;
            let layout = learn::layout_of(spec).expect("the spec has a residual");
            w.check(&layout, &path.display().to_string())?;
            flat = w.flat();
        }
        debug_assert_eq!(pr.history.len(), r.history_samples * r.features.len());
        s.set_residual(&flat, &pr.history)?;
    }
    Ok(s)
}

/// The converged mode's view of the instance.
fn problem<'a>(spec: &'a codegen::Spec, pr: &'a Problem) -> converged::Problem<'a> {
    converged::Problem {
        q0: &pr.q0,
        x_ref: &pr.x_ref,
        u_ref: &pr.u_ref,
        weight_state: &spec.weight_state,
        weight_terminal: &spec.weight_terminal,
        weight_input: &spec.weight_input,
        weight_input_rate: &spec.weight_input_rate,
        previous_input: &pr.previous_input,
        input_lower: &spec.input_lower,
        input_upper: &spec.input_upper,
        horizon: spec.horizon,
        angle_states: &codegen::spec::ANGLE_STATES,
    }
}

/// Solves an instance.
pub fn solve(spec: &codegen::Spec, pr: &Problem, o: &SolveOptions) -> Result<Solution, SolveError> {
    if o.converged && spec.state_bounds.is_some() {
        return Err(SolveError::ConvergedWithStateBounds);
    }
    let start = Instant::now();
    let mut s = solver_for(spec, o, pr)?;
    let (n, nu) = (spec.horizon, spec.nu());
    let ocp = problem(spec, pr);
    let (status, iterations, x, u) = if !o.converged {
        let (st, u, x) = s.as_ocp().rti(&pr.q0);
        (converged::qp_status_name(st), 1, x, u)
    } else {
        let c = converged::solve(s.as_ocp(), &ocp, &pr.u_guess, o.tolerance, o.max_iterations);
        (c.outcome.name(), c.iterations, c.x, c.u)
    };
    let (k, active_bounds) = converged::kkt(s.as_ocp(), &ocp, &x, &u);
    Ok(Solution {
        status,
        iterations,
        inputs: u.chunks(nu).map(|c| c.to_vec()).collect(),
        states: x.chunks(6).map(|c| c.to_vec()).collect(),
        cost: converged::cost(&ocp, &x, &u),
        kkt: k,
        active_bounds,
        time_s: start.elapsed().as_secs_f64(),
        solver: s.name(),
    })
    .map(|sol| {
        debug_assert_eq!(sol.inputs.len(), n);
        sol
    })
}

/// The instance of one control step, for `asv track --dump`.
pub fn instance(q0: &[f64], x_ref: &[f64], u_ref: &[f64], guess: Option<(&[f64], &[f64])>, nu: usize) -> Instance {
    let rows = |v: &[f64], m: usize| v.chunks(m).map(|c| c.to_vec()).collect::<Vec<_>>();
    Instance {
        q0: q0.to_vec(),
        reference: Trajectory { states: rows(x_ref, 6), inputs: rows(u_ref, nu) },
        guess: guess.map(|(x, u)| Trajectory { states: rows(x, 6), inputs: rows(u, nu) }),
        parameters: BTreeMap::new(),
        weights: None,
        history: None,
        previous_input: None,
    }
}
