//! The closed loop of section V-C: simulator + controller + metrics, shared by
//! `asv track`, `asv compare` and tests.
//!
//! [`run`] drives a [`Controller`] against the simulator of a scenario along the
//! paper's sinusoid and returns what happened as plain data ([`Run`]); writing
//! files, plots and reports is left to the caller, so every experiment measures
//! the same loop. The controllers are the generated solver of any
//! [`runtime::Model`] ([`Generated`]) and the generic solver for any spec
//! ([`GenericController`]).
//!
//! **May depend on:** `codegen`, `generic`, `learn`, `runtime`, `sim` and
//! `solver_cache`; never on a generated crate (the caller picks the compiled-in
//! model: `solvers`, `asv`) nor on `cli` (`tests/tests/architecture.rs` checks
//! the edges).
//!
//! # Example
//!
//! The nominal model's generated solver (`generated/asv_nominal`) on the paper's
//! scenario for 10 s: it starts the scenario's 0.5 m off the sinusoid, at least
//! halves that distance without a fallback, and never leaves the spec's ±6 N.
//!
//! ```
//! runtime::generated_model!(Nominal = asv_nominal);
//!
//! let src = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../specs/nominal.toml"));
//! let spec = codegen::Spec::parse(src, "nominal.toml").unwrap();
//! let mut scenario = sim::scenario::Scenario::paper();
//! scenario.simulation.duration = 10.0;
//! let settings = runtime::Settings::default();
//! let mut controller = closed_loop::Generated::<Nominal>::new(settings, "nominal".into()).unwrap();
//! let run = closed_loop::run(&spec, &scenario, &mut controller, Default::default()).unwrap();
//!
//! let distance = |k: usize| {
//!     let (q, r) = (run.states[k], run.reference[k]);
//!     (q[0] - r[0]).hypot(q[1] - r[1])
//! };
//! assert_eq!((run.t.len(), run.fallbacks), (100, 0));
//! assert!((distance(0) - 0.5).abs() < 1e-9);
//! assert!(distance(99) < 0.5 * distance(0), "{} m after 10 s", distance(99));
//! assert!(run.commands.iter().all(|f| f.abs() <= 6.0 + 1e-9));
//! ```

#![deny(missing_docs)]

mod compensation;
pub mod dataset;
mod equilibrium;
mod error;
pub mod experiment;
pub mod loaded;
pub mod observer;
pub mod online;
pub mod reference;
pub mod switching;

pub use compensation::Compensated;
pub use equilibrium::model_feedforward;
pub use error::{Error, Missing};
pub use loaded::Loaded;

use runtime::{Model, Mpc, Rti, Settings};
use sim::metrics::{tracking, TrackingMetrics};
use sim::recording::{Recording, Sample};
use sim::reference::Sinusoid;
use sim::scenario::{Scenario, Simulator};

/// What a controller reports about its steps so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Status {
    /// Steps that fell back to the previous plan.
    pub fallbacks: u64,
    /// Whether the last step failed (and fell back).
    pub last_failed: bool,
    /// The last step's preparation (before the measurement) and feedback
    /// times, for controllers that split their step that way.
    pub last_split: Option<(std::time::Duration, std::time::Duration)>,
    /// The learner link's counters, when a learner thread is attached.
    pub link: Option<runtime::LinkCounters>,
}

/// One controller in a closed loop: it plans, is told what was applied, and
/// reports how its steps went. What some controllers can do beyond that is a
/// capability, reached through [`Controller::model`] and [`Controller::learning`].
pub trait Controller {
    /// A short description for reports.
    fn name(&self) -> String;
    /// Resets the plan to the state `q0` (`NX` numbers; a residual's history
    /// window is kept: it records what the vessel did, whoever was in control).
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error>;
    /// One control step: references for the horizon, the measured state (`NX`
    /// numbers); writes the input into `f` (the spec's `NU` numbers).
    /// Generated controllers do not allocate.
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error>;
    /// The command `f` actually applied after the step at the measured state
    /// `x_hat` (the step's own, or a dithered or switched one): the sample the
    /// residual's history window records.
    fn applied(&mut self, x_hat: &[f64], f: &[f64]);
    /// How the steps so far went.
    fn status(&self) -> Status;
    /// The controller's prediction model, when it exposes it (wrappers hand
    /// out their inner controller's).
    fn model(&mut self) -> Option<&mut dyn PredictionModel> {
        None
    }
    /// The controller's prediction model, read-only.
    fn model_ref(&self) -> Option<&dyn PredictionModel> {
        None
    }
    /// Online learning, for controllers that learn or can host a learner thread.
    fn learning(&mut self) -> Option<&mut dyn Learning> {
        None
    }
    /// The guess the last step's QP was built around `(states, inputs)`, when
    /// known (for instance dumps).
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        None
    }
    /// Control periods between the measured state and the state the plan
    /// starts from (see [`Compensated`]); [`run`] gives the references from
    /// that much later.
    fn reference_lead(&self) -> usize {
        0
    }
}

/// The model a controller plans with: its one-step prediction and
/// sensitivities, its runtime parameters, its residual network's weights and
/// history window, and the per-stage offsets of the plan.
pub trait PredictionModel {
    /// One step of the model: `q_next` is the RK4 step over `dt` from `q` with
    /// the thrust `u` held, with the parameters, residual weights and history
    /// window as they are now.
    fn step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> Result<(), Error>;
    /// [`PredictionModel::step`] with its sensitivities `a = d q_next / d q`
    /// (`NX x NX`, row-major) and `b = d q_next / d u` (`NX x NU`).
    fn step_jac(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64], a: &mut [f64], b: &mut [f64])
        -> Result<(), Error>;
    /// The value the runtime parameter `name` has now, if the model has it.
    fn parameter(&self, name: &str) -> Option<f64>;
    /// Swaps in residual weights (`name` labels errors and the controller's
    /// name). Models without a residual network refuse.
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), Error>;
    /// The residual's history window the last step used (flattened, newest
    /// first), if the model has a residual.
    fn history(&self) -> Option<&[f64]>;
    /// Sets the residual's history window that [`PredictionModel::step`] uses
    /// until the next control step, which sets the measured window again.
    /// Without a residual only an empty window is accepted.
    fn set_history(&mut self, history: &[f64]) -> Result<(), Error>;
    /// Sets known per-interval state increments for the horizon (`N * NX`
    /// numbers; `runtime::Rti::set_stage_offsets`): a disturbance forecast the
    /// plan accounts for from the next step on.
    fn set_stage_offsets(&mut self, offsets: &[f64]) -> Result<(), Error>;
}

/// Online learning of a controller's residual.
pub trait Learning {
    /// Connects a learner thread (deployment mode): from now on each step takes
    /// the newest published weights before it plans, and each applied command
    /// is sent to the learner. Controllers without a residual refuse.
    fn attach_learner(&mut self, link: runtime::LearnerLink) -> Result<(), Error>;
    /// What online learning did, for controllers that learn; a learner thread
    /// is stopped here (after it has used every sample sent).
    fn finish_learning(&mut self) -> Option<online::OnlineReport>;
}

/// Shorthands on any controller for what callers ask most.
impl dyn Controller + '_ {
    /// Swaps in residual weights through the controller's model; a controller
    /// without one refuses.
    pub fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), Error> {
        if self.model_ref().is_none() {
            return Err(Error::unsupported(self.name(), Missing::Residual));
        }
        self.require_model()?.set_weights(weights, name)
    }

    /// The model, or [`Error::Unsupported`] (no allocation when it is there:
    /// the observer asks for it every step).
    pub fn require_model(&mut self) -> Result<&mut dyn PredictionModel, Error> {
        if self.model_ref().is_none() {
            return Err(Error::unsupported(self.name(), Missing::Model));
        }
        self.model()
            .ok_or_else(|| Error::unsupported("a controller whose model() and model_ref() disagree", Missing::Model))
    }

    /// The value of the model's runtime parameter `name`, if it has it.
    pub fn parameter(&self, name: &str) -> Option<f64> {
        self.model_ref()?.parameter(name)
    }

    /// The residual's history window the last step used, if any.
    pub fn history(&self) -> Option<&[f64]> {
        self.model_ref()?.history()
    }

    /// What online learning did, for controllers that learn.
    pub fn finish_learning(&mut self) -> Option<online::OnlineReport> {
        self.learning()?.finish_learning()
    }
}

/// A generated solver through the real-time iteration.
///
/// With a residual, it keeps the history window (eq. 17) from the measured
/// states and applied commands and holds it over the horizon: every stage sees
/// the measured past (see `learn::train` on why the window is held).
pub struct Generated<M: Model> {
    mpc: Mpc<M>,
    label: Label,
    guess: (Vec<f64>, Vec<f64>),
    failed: bool,
    /// The last step's preparation and feedback times.
    split: Option<(std::time::Duration, std::time::Duration)>,
}

impl<M: Model> Generated<M> {
    /// The real-time iteration of `M` with `settings`; `label` is what [`Controller::name`] reports.
    pub fn new(settings: Settings, label: String) -> Result<Self, Error> {
        let mpc = Mpc::<M>::new(settings)?;
        // Sized once here, so that recording the guess in `step` does not allocate.
        let guess = (Vec::with_capacity((M::N + 1) * M::NX), Vec::with_capacity(M::NV));
        Ok(Self { mpc, label: Label::new(label), guess, failed: false, split: None })
    }

    /// The real-time iteration, e.g. for its counters or plan.
    pub fn rti(&self) -> &Rti<M> {
        self.mpc.rti()
    }
}

impl<M: Model> Controller for Generated<M> {
    fn name(&self) -> String {
        self.label.to_string()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        Ok(self.mpc.initialize(q0)?)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        if f.len() != M::NU {
            return Err(Error::Size { what: "input buffer", got: f.len(), expected: M::NU });
        }
        let guess = &mut self.guess;
        let report = self.mpc.step_with(x_ref, u_ref, x_hat, |rti| {
            // The shifted guess this step's QP is built around, for instance dumps.
            guess.0.clear();
            guess.0.extend_from_slice(rti.model().guess_x());
            guess.1.clear();
            guess.1.extend_from_slice(rti.model().guess_u());
        })?;
        self.failed = report.fallback;
        self.split = Some((report.prepare_time, report.feedback_time));
        f.copy_from_slice(self.mpc.input());
        Ok(())
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        // The loop hands over the model's own NU numbers; a wrong length is not recorded.
        let _ = self.mpc.applied(x_hat, f);
    }
    fn status(&self) -> Status {
        Status {
            fallbacks: self.mpc.rti().counters().1,
            last_failed: self.failed,
            last_split: self.split,
            link: self.mpc.link().map(|l| l.counters()),
        }
    }
    fn model(&mut self) -> Option<&mut dyn PredictionModel> {
        Some(self)
    }
    fn model_ref(&self) -> Option<&dyn PredictionModel> {
        Some(self)
    }
    fn learning(&mut self) -> Option<&mut dyn Learning> {
        Some(self)
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        Some(self.guess.clone())
    }
}

impl<M: Model> PredictionModel for Generated<M> {
    fn step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> Result<(), Error> {
        Ok(self.mpc.rti().model().rk4_step(q, u, q_next)?)
    }
    fn step_jac(
        &mut self,
        q: &[f64],
        u: &[f64],
        q_next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<(), Error> {
        Ok(self.mpc.rti().model().rk4_step_jac(q, u, q_next, a, b)?)
    }
    fn parameter(&self, name: &str) -> Option<f64> {
        M::param_names().iter().position(|n| *n == name).map(|i| self.mpc.rti().model().params()[i])
    }
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), Error> {
        self.mpc.rti_mut().set_weights_file(weights, name)?;
        self.label.weights = Some(name.to_string());
        Ok(())
    }
    fn history(&self) -> Option<&[f64]> {
        (M::HISTORY_LEN > 0).then(|| self.mpc.history())
    }
    fn set_history(&mut self, history: &[f64]) -> Result<(), Error> {
        Ok(self.mpc.rti_mut().set_history(history)?)
    }
    fn set_stage_offsets(&mut self, offsets: &[f64]) -> Result<(), Error> {
        Ok(self.mpc.rti_mut().set_stage_offsets(offsets)?)
    }
}

impl<M: Model> Learning for Generated<M> {
    fn attach_learner(&mut self, link: runtime::LearnerLink) -> Result<(), Error> {
        self.mpc.attach_learner(link).map_err(|_| Error::unsupported(self.label.to_string(), Missing::Residual))
    }
    fn finish_learning(&mut self) -> Option<online::OnlineReport> {
        None
    }
}

/// A controller's name: its solver's, and the residual weights it runs.
#[derive(Clone, Debug)]
pub(crate) struct Label {
    /// The solver's description.
    pub solver: String,
    /// The weights file or source (`"online"`) the residual runs, once set.
    pub weights: Option<String>,
}

impl Label {
    /// A solver's label without weights.
    pub fn new(solver: String) -> Self {
        Self { solver, weights: None }
    }
}

impl std::fmt::Display for Label {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.weights {
            Some(w) => write!(f, "{} with residual {w}", self.solver),
            None => f.write_str(&self.solver),
        }
    }
}

/// The generic solver, one real-time iteration per step with the plan shifted.
pub struct GenericController {
    solver: generic::GenericSolver,
    spec: codegen::Spec,
    started: bool,
    fallbacks: u64,
    /// The residual's history window (as [`Generated`] keeps it), when the spec has one.
    window: Option<runtime::HistoryWindow>,
    label: Label,
}

impl GenericController {
    /// The generic solver of `spec` with its default options: any spec, no code generation.
    pub fn new(spec: &codegen::Spec) -> Result<Self, Error> {
        let solver = generic::GenericSolver::new(spec, Default::default())?;
        let window = match learn::layout_of(spec) {
            Some(l) => Some(runtime::HistoryWindow::new(&l.features, l.history)?),
            None => None,
        };
        let label = Label::new(format!("generic solver ({}, Clarabel)", spec.name));
        Ok(Self { solver, spec: spec.clone(), started: false, fallbacks: 0, window, label })
    }
}

impl Controller for GenericController {
    fn name(&self) -> String {
        self.label.to_string()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        let (n, nu, nx) = (self.spec.horizon, self.spec.nu(), codegen::model::NX);
        if q0.len() != nx {
            return Err(Error::Size { what: "initial state", got: q0.len(), expected: nx });
        }
        let x: Vec<f64> = (0..=n).flat_map(|_| q0.iter().copied()).collect();
        self.solver.set_guess(&x, &vec![0.0; n * nu])?;
        self.started = false;
        Ok(())
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        if self.started {
            self.solver.shift();
        }
        self.started = true;
        self.solver.set_reference(x_ref, u_ref)?;
        if let Some(w) = &mut self.window {
            if w.filled() == 0 {
                w.push(x_hat, &vec![0.0; self.spec.nu()]);
            }
            self.solver.set_history(w.as_slice())?;
        }
        let (status, u0) = self.solver.rti(x_hat)?;
        if status != runtime::QpStatus::Solved {
            self.fallbacks += 1;
        }
        // The plan's first input (the previous one, shifted, on failure), within the bounds.
        if f.len() != u0.len() {
            return Err(Error::Size { what: "input buffer", got: f.len(), expected: u0.len() });
        }
        for (i, (out, v)) in f.iter_mut().zip(&u0).enumerate() {
            *out = v.clamp(self.spec.input_lower[i], self.spec.input_upper[i]);
        }
        Ok(())
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        if let Some(w) = &mut self.window {
            w.push(x_hat, f);
        }
    }
    fn status(&self) -> Status {
        Status { fallbacks: self.fallbacks, ..Status::default() }
    }
    fn model(&mut self) -> Option<&mut dyn PredictionModel> {
        Some(self)
    }
    fn model_ref(&self) -> Option<&dyn PredictionModel> {
        Some(self)
    }
}

impl PredictionModel for GenericController {
    fn step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> Result<(), Error> {
        let (nx, nu) = (codegen::model::NX, self.spec.nu());
        for (what, got, expected) in [("state", q.len(), nx), ("input", u.len(), nu), ("next state", q_next.len(), nx)]
        {
            if got != expected {
                return Err(Error::Size { what, got, expected });
            }
        }
        q_next.copy_from_slice(&self.solver.step(q, u));
        Ok(())
    }
    fn step_jac(
        &mut self,
        q: &[f64],
        u: &[f64],
        q_next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<(), Error> {
        let (nx, nu) = (codegen::model::NX, self.spec.nu());
        for (what, got, expected) in [
            ("state", q.len(), nx),
            ("input", u.len(), nu),
            ("next state", q_next.len(), nx),
            ("a", a.len(), nx * nx),
            ("b", b.len(), nx * nu),
        ] {
            if got != expected {
                return Err(Error::Size { what, got, expected });
            }
        }
        let (next, am, bm) = self.solver.rk4_step_jac(&q.to_vec().into(), &u.to_vec().into());
        q_next.copy_from_slice(next.as_slice());
        for i in 0..nx {
            for j in 0..nx {
                a[i * nx + j] = am[(i, j)];
            }
            for k in 0..nu {
                b[i * nu + k] = bm[(i, k)];
            }
        }
        Ok(())
    }
    fn parameter(&self, name: &str) -> Option<f64> {
        self.spec.parameters.iter().position(|p| p.name == name).map(|i| self.solver.parameters()[i])
    }
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), Error> {
        let layout = learn::layout_of(&self.spec)
            .ok_or_else(|| Error::unsupported(self.label.to_string(), Missing::Residual))?;
        weights.check(&layout, name)?;
        self.solver.set_weights(&weights.flat())?;
        self.label.weights = Some(name.to_string());
        Ok(())
    }
    fn history(&self) -> Option<&[f64]> {
        self.window.as_ref().map(|w| w.as_slice())
    }
    fn set_history(&mut self, history: &[f64]) -> Result<(), Error> {
        Ok(self.solver.set_history(history)?)
    }
    fn set_stage_offsets(&mut self, _offsets: &[f64]) -> Result<(), Error> {
        Err(Error::unsupported(self.label.to_string(), Missing::StageOffsets))
    }
}

/// The feedforward thrust of the controller's own model for the reference at
/// `t`: inverse dynamics of eq. 5 through the pseudo-inverse of B. With it the
/// reference is an equilibrium of the controller model, so tracking errors
/// measure the model mismatch and the disturbances, not the cost trade-off.
///
/// This is the Table I form only (mass, damping, quadratic damping, thrust
/// matrix): it ignores `[[vehicle.force]]` terms, parameters and the residual.
/// [`model_feedforward`] ([`Feedforward::Model`]) uses the full model.
///
/// Any thruster layout: through `B' (B B')^-1` when B spans surge, sway and
/// yaw (the paper's four thrusters, bit for bit as before), else the
/// least-squares allocation `B^+ tau` of an underactuated layout (a
/// twin-propeller boat: the path's surge force and yaw moment exactly, the
/// centripetal sway force of a turn, which no command gives, dropped).
pub fn feedforward(spec: &codegen::Spec, path: &Sinusoid, t: f64) -> Vec<f64> {
    let f = table_i_feedforward(spec, path, t);
    f.iter().enumerate().map(|(c, v)| v.clamp(spec.input_lower[c], spec.input_upper[c])).collect()
}

/// [`feedforward`] of the course-based reference with the crab angle `beta`
/// held ([`Sinusoid::crabbed_state`], [`reference`]): the Table I form's
/// inverse dynamics of the body velocities over ground `[U cos beta, U sin
/// beta, r]`. The model knows no current, so it takes them for velocities
/// through the water: for a boat without sway force the sway force they need
/// is dropped by the least-squares allocation, and the yaw moment includes the
/// Munk moment of that sway; what the current really does is left to the
/// feedback and the disturbance estimates.
pub fn course_feedforward(spec: &codegen::Spec, path: &Sinusoid, t: f64, beta: f64) -> Vec<f64> {
    let f = course_table_i_feedforward(spec, path, t, beta);
    f.iter().enumerate().map(|(c, v)| v.clamp(spec.input_lower[c], spec.input_upper[c])).collect()
}

/// [`feedforward`] before clipping to the input bounds.
/// (`codegen::physics`' inverse dynamics and allocation: the model's own force balance).
pub(crate) fn table_i_feedforward(spec: &codegen::Spec, path: &Sinusoid, t: f64) -> Vec<f64> {
    let (nu, nu_dot) = path.body_motion(t);
    inverse_allocation(spec, &nu, &nu_dot)
}

/// [`course_feedforward`] before clipping to the input bounds.
pub(crate) fn course_table_i_feedforward(spec: &codegen::Spec, path: &Sinusoid, t: f64, beta: f64) -> Vec<f64> {
    let (nu, nu_dot) = path.crabbed_body_motion(t, beta);
    inverse_allocation(spec, &nu, &nu_dot)
}

/// The Table I form's thrust for the body motion `nu`, `nu_dot`.
fn inverse_allocation(spec: &codegen::Spec, nu: &[f64; 3], nu_dot: &[f64; 3]) -> Vec<f64> {
    let tau = codegen::physics::inverse_dynamics(&codegen::physics::Hull::of(spec), nu, nu_dot);
    codegen::physics::allocate(&spec.thrust_matrix, &tau)
        .unwrap_or_else(|| least_squares_allocation(&spec.thrust_matrix, &tau))
}

/// `B^+ tau` by the SVD (singular values below `1e-12` of the largest
/// dropped): the least-squares, least-norm thrust of a rank-deficient layout.
/// Zero thrust when B is zero.
pub(crate) fn least_squares_allocation(b: &[Vec<f64>; 3], tau: &[f64; 3]) -> Vec<f64> {
    let k = b[0].len();
    let m = nalgebra::DMatrix::from_fn(3, k, |i, j| b[i][j]);
    let largest = m.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    match m.svd(true, true).pseudo_inverse(1e-12 * largest.max(f64::MIN_POSITIVE)) {
        Ok(pinv) => (pinv * nalgebra::DVector::from_column_slice(tau)).iter().copied().collect(),
        Err(_) => vec![0.0; k],
    }
}

/// Where [`run`]'s reference inputs come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Feedforward {
    /// [`feedforward`]: inverse dynamics of the Table I form, continuous, at
    /// each stage's time (what `asv compare`, `asv dataset` and the published
    /// figures use).
    #[default]
    TableI,
    /// [`model_feedforward`]: the least-cost thrust that keeps the controller's
    /// full discrete model on the path (force terms, parameters, residual),
    /// computed once for the whole run before the loop.
    Model,
}

/// Called after every control step with the step's index, the measured state, the
/// horizon's reference states and inputs and the controller (for its guess and
/// status). An error ends the run with that error. `asv track` writes `asv solve`
/// instances from here, which keeps the instance format out of this crate.
pub type StepHook<'a> = dyn FnMut(usize, &[f64], &[f64], &[f64], &dyn Controller) -> Result<(), Error> + 'a;

/// How [`run`] runs; `Default` is silent with no hook.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Called after every step with the steps done and the steps in all
    /// (the CLI draws its progress bar from it).
    pub progress: Option<&'a dyn Fn(usize, usize)>,
    /// Called after every control step, before the command is applied.
    pub on_step: Option<&'a mut StepHook<'a>>,
    /// Paces the loop at the wall clock: each step starts one `dt` after the
    /// previous one, as on the vessel (a 180 s scenario takes 180 s). Without it
    /// the loop runs as fast as it can.
    pub realtime: bool,
    /// The reference inputs.
    pub feedforward: Feedforward,
}

/// What a closed-loop run produced, one entry per control step of `dt`.
#[derive(Clone, Debug)]
pub struct Run {
    /// Time of each step, s.
    pub t: Vec<f64>,
    /// The simulator's true state at `t` (before the step's command), `[x, y, psi, u, v, r]`.
    pub states: Vec<[f64; 6]>,
    /// The reference state at `t` (on the course-based reference, with the
    /// crab angle of the step at `t`: its heading is `chi - beta`).
    pub reference: Vec<[f64; 6]>,
    /// The commands applied from `t` to `t + dt`, N: [`Run::nu`] numbers per
    /// step, step after step (one flat row each; [`Run::command_rows`]).
    pub commands: Vec<f64>,
    /// Inputs per command.
    pub nu: usize,
    /// What the controller saw: the measured states with the commands.
    pub recording: Recording,
    /// The metrics of the run (errors after the scenario's convergence time, F_RMS).
    pub metrics: TrackingMetrics,
    /// Median controller time per step, microseconds.
    pub step_time_median_us: f64,
    /// 99th percentile of the controller time per step, microseconds.
    pub step_time_p99_us: f64,
    /// Largest controller time per step, microseconds.
    pub step_time_max_us: f64,
    /// Steps whose controller time exceeded the control period `dt` (the
    /// command would not have been ready at the next tick).
    pub deadline_misses: u64,
    /// Steps whose QP failed and fell back to the previous plan.
    pub fallbacks: u64,
    /// The learner link's counters at the end, when a learner thread was attached.
    pub link: Option<runtime::LinkCounters>,
}

impl Run {
    /// The command of each step ([`Run::nu`] numbers).
    pub fn command_rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.commands.chunks_exact(self.nu.max(1))
    }
}

/// Checks that the controller's spec drives as many thrusters as the
/// scenario's vessel has: the loop hands the controller's command to the
/// simulator as it is, thruster for thruster. (The two layouts' matrices may
/// differ, as a model's geometry may be wrong; only the count must agree.)
pub fn check_thrusters(spec: &codegen::Spec, scenario: &Scenario) -> Result<(), Error> {
    let (model, truth) = (spec.nu(), scenario.vessel.nu());
    if model == truth {
        return Ok(());
    }
    let source = match &scenario.vessel.thrusters {
        None => "the paper's four from vessel.a and vessel.b, as no [vessel.thrusters] is given",
        Some(t) if t.matrix.is_some() => "the columns of [vessel.thrusters] matrix",
        Some(_) => "the entries of [vessel.thrusters] layout",
    };
    Err(Error::Mismatch(format!(
        "the spec `{}` has {model} thrusters (its [vehicle.thrusters]) but the scenario's vessel has {truth} \
         ({source}); give the scenario a [vessel.thrusters] matrix or layout with {model} thrusters",
        spec.name
    )))
}

/// Runs `controller` against the simulator of `scenario` for
/// `scenario.simulation.duration`, following the scenario's sinusoid from its start
/// offset, with the feedforward of `options.feedforward` as the reference inputs
/// (both from [`Controller::reference_lead`] periods later than the measurement).
/// The heading of the reference is the scenario's `[reference] heading`
/// ([`reference::heading_mode`]): the path's tangent, or the course-based
/// reference with the crab angle estimated from each step's measurement and
/// held over the horizon; the feedforward follows the same reference, and the
/// errors are measured against it ([`Run::reference`]).
///
/// The controller runs once per simulation period, so the spec's `dt` must equal
/// the scenario's, and it must drive as many thrusters as the scenario's vessel
/// has ([`check_thrusters`]). Errors of the controller or the hook end the run.
pub fn run(
    spec: &codegen::Spec,
    scenario: &Scenario,
    controller: &mut dyn Controller,
    mut options: RunOptions<'_>,
) -> Result<Run, Error> {
    check_thrusters(spec, scenario)?;
    let duration = scenario.simulation.duration;
    if !(duration > 0.0 && duration <= sim::scenario::MAX_DURATION) {
        return Err(Error::Mismatch(format!(
            "the simulation's duration must be positive and at most {} s (one day), found {duration} s",
            sim::scenario::MAX_DURATION
        )));
    }
    if (spec.dt - scenario.simulation.dt).abs() > 1e-12 {
        return Err(Error::Mismatch(format!(
            "the spec's dt ({} s) and the scenario's simulation.dt ({} s) differ; the controller runs once per simulation period",
            spec.dt, scenario.simulation.dt
        )));
    }
    let (n, dt) = (spec.horizon, spec.dt);
    let steps = (duration / dt).round() as usize;
    // A compensating controller plans from a state `lead` periods ahead, along
    // the reference from then on.
    let lead = controller.reference_lead();
    // Long enough for the last step's horizon.
    let path = Sinusoid::new(scenario.reference.clone(), duration + (n + lead + 2) as f64 * dt);
    let q0 = Simulator::start(scenario, path.state(0.0));
    let mut world = Simulator::new(scenario, q0);
    controller.initialize(&q0)?;
    // The course-based reference: the heading crabs by the estimated crab angle,
    // held over the horizon ([`reference`]); `None` is the path's reference.
    let mut crab = match reference::heading_mode(spec, &scenario.reference) {
        sim::reference::Heading::Course => Some(reference::CrabEstimator::new(&scenario.reference, dt)),
        _ => None,
    };
    // The model's feedforward along the path, once; along the course reference
    // it follows the crab angle, so it is computed at every step instead.
    let table = match options.feedforward {
        Feedforward::Model if crab.is_none() => Some(model_feedforward(controller, spec, &path, steps + lead + n)?),
        _ => None,
    };
    let (nx, nu) = (codegen::model::NX, spec.nu());
    let (mut t_log, mut q_true, mut q_ref_log) = (vec![], vec![], vec![]);
    let mut f_log = Vec::with_capacity(steps * nu);
    let mut samples = Vec::with_capacity(steps);
    let mut times = Vec::with_capacity(steps);
    let mut x_ref = vec![0.0; (n + 1) * nx];
    let mut u_ref = vec![0.0; n * nu];
    let mut f = vec![0.0; nu];
    let clock = std::time::Instant::now();
    for step in 0..steps {
        let t = step as f64 * dt;
        if options.realtime {
            let due = std::time::Duration::from_secs_f64(t);
            if let Some(wait) = due.checked_sub(clock.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let measured = world.measure();
        let beta = crab.as_mut().map(|c| c.update(&measured));
        for k in 0..=n {
            let tk = t + (lead + k) as f64 * dt;
            let q = match beta {
                Some(beta) => path.crabbed_state(tk, beta),
                None => path.state(tk),
            };
            x_ref[k * nx..(k + 1) * nx].copy_from_slice(&q);
        }
        let course_model = match (beta, options.feedforward) {
            (Some(beta), Feedforward::Model) => {
                Some(equilibrium::course_model_feedforward(controller, spec, &path, beta, t + lead as f64 * dt, n)?)
            }
            _ => None,
        };
        for k in 0..n {
            let u = &mut u_ref[k * nu..(k + 1) * nu];
            let tk = t + (lead + k) as f64 * dt;
            match (&table, &course_model, beta) {
                (Some(table), _, _) => u.copy_from_slice(&table[(step + lead + k) * nu..(step + lead + k + 1) * nu]),
                (_, Some(course), _) => u.copy_from_slice(&course[k * nu..(k + 1) * nu]),
                (_, _, Some(beta)) => u.copy_from_slice(&course_feedforward(spec, &path, tk, beta)),
                _ => u.copy_from_slice(&feedforward(spec, &path, tk)),
            }
        }
        let start = std::time::Instant::now();
        controller.step(&x_ref, &u_ref, &measured, &mut f)?;
        times.push(start.elapsed().as_secs_f64() * 1e6);
        if let Some(hook) = options.on_step.as_mut() {
            hook(step, &measured, &x_ref, &u_ref, &*controller)?;
        }
        controller.applied(&measured, &f);
        // The truth vessel's command, thruster for thruster (counts checked above).
        samples.push(Sample { t, q: measured, f: f.clone() });
        t_log.push(t);
        q_true.push(world.state());
        // The reference the errors are measured against: the controller's own
        // (with the crab angle of this step on the course reference).
        q_ref_log.push(match beta {
            Some(beta) => path.crabbed_state(t, beta),
            None => path.state(t),
        });
        f_log.extend_from_slice(&f);
        world.step(&f);
        if let Some(progress) = options.progress {
            progress(step + 1, steps);
        }
    }
    let metrics = tracking(&t_log, &q_true, &q_ref_log, &f_log, nu, scenario.simulation.convergence_time);
    let recording = Recording::new(samples)?;
    let deadline_misses = times.iter().filter(|&&us| us > dt * 1e6).count() as u64;
    times.sort_by(f64::total_cmp);
    let percentile =
        |p: f64| times.get(((times.len() as f64 * p) as usize).min(times.len().saturating_sub(1))).copied();
    Ok(Run {
        t: t_log,
        states: q_true,
        reference: q_ref_log,
        commands: f_log,
        nu,
        recording,
        metrics,
        step_time_median_us: percentile(0.5).unwrap_or(0.0),
        step_time_p99_us: percentile(0.99).unwrap_or(0.0),
        step_time_max_us: times.last().copied().unwrap_or(0.0),
        deadline_misses,
        fallbacks: controller.status().fallbacks,
        link: controller.status().link,
    })
}
