//! The SQP real-time iteration (section IV-D of the paper, acados's RTI scheme).
//!
//! One Gauss-Newton QP per control step, split in two phases:
//!
//! - [`Rti::prepare`], before the measurement: shift the previous solution one
//!   period ahead, linearise the horizon around it, and do everything the QP
//!   solver can do without the current state (the Riccati backward pass for the
//!   warm-start active set, or condensing and Clarabel's matrix updates);
//! - [`Rti::feedback`], when the state estimate arrives: insert it as
//!   `dx0 = x_hat - x_0`, solve, and return the first input.
//!
//! All memory is allocated in [`Rti::new`]. A failed step never panics and never
//! emits garbage: the controller applies the previous plan's next input clipped
//! to the bounds, reports the failure, counts it, and starts the next step from
//! that plan.

use crate::model::ExpectSized;
use crate::qp::active_set::{ActiveSet, ActiveSetSettings};
use crate::qp::clarabel::{ClarabelForm, ClarabelQp, ClarabelSettings, ClarabelSetupError};
use crate::qp::sparse::SparseClarabelQp;
use crate::qp::QpStatus;
use crate::weights::{WeightsError, WeightsFile};
use crate::Model;
use std::time::{Duration, Instant};

/// Which QP solver the iteration uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpBackend {
    /// The active-set method on the generated Riccati recursion (input bounds only).
    ActiveSet,
    /// Clarabel (input and soft state bounds), on the dense condensed QP or the
    /// sparse multiple-shooting one ([`ClarabelSettings::form`]).
    Clarabel,
}

/// Settings of the controller, with documented defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// QP solver (default: [`QpBackend::ActiveSet`]).
    pub qp: QpBackend,
    /// Active-set method settings.
    pub active_set: ActiveSetSettings,
    /// Clarabel settings.
    pub clarabel: ClarabelSettings,
    /// After this many consecutive fallbacks the plan is re-initialised from
    /// the measured state (every stage at it, inputs zero, no active bounds)
    /// instead of shifting the last good plan for ever; 0 never does. Default
    /// 5 (half a second at the paper's 10 Hz: a plan that old is about to run
    /// out, as the horizon holds its last input from then on).
    pub reinitialize_after: u32,
}

impl Settings {
    /// The defaults, with the QP solver the model's spec selects (`solver.qp`).
    pub fn for_model<M: Model>() -> Self {
        Self { qp: M::default_qp(), ..Self::default() }
    }
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            qp: QpBackend::ActiveSet,
            active_set: ActiveSetSettings::default(),
            clarabel: ClarabelSettings::default(),
            reinitialize_after: 5,
        }
    }
}

/// What a control step achieved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The QP was solved; the input is the new plan's first.
    Solved,
    /// The QP solver hit its iteration limit; the fallback input was applied.
    MaxIterations,
    /// The QP was infeasible; the fallback input was applied.
    Infeasible,
    /// A factorisation or the solver failed numerically; the fallback input was applied.
    NumericalError,
    /// The state estimate had a NaN or infinity; the fallback input was applied.
    NonFiniteInput,
    /// The state estimate did not have `NX` numbers; the fallback input was applied.
    WrongLengthInput,
}

impl From<QpStatus> for Status {
    fn from(s: QpStatus) -> Self {
        match s {
            QpStatus::Solved => Status::Solved,
            QpStatus::MaxIterations => Status::MaxIterations,
            QpStatus::Infeasible => Status::Infeasible,
            QpStatus::NumericalError => Status::NumericalError,
        }
    }
}

/// The report of one control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// How it ended.
    pub status: Status,
    /// Whether the fallback input (previous plan, clipped) was applied.
    pub fallback: bool,
    /// QP iterations (active-set changes, or Clarabel iterations).
    pub qp_iterations: u32,
    /// Inputs at a bound in the QP solution (active-set backend).
    pub active_bounds: u32,
    /// Time of the preparation phase that preceded this feedback.
    pub prepare_time: Duration,
    /// Time of the feedback phase.
    pub feedback_time: Duration,
    /// Whether this step ended a run of [`Settings::reinitialize_after`]
    /// fallbacks by re-initialising the plan from the measured state.
    pub reinitialized: bool,
}

/// Invalid data handed to the controller.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum InputError {
    /// A slice had the wrong length.
    #[error("{what} needs {expected} numbers, found {found}")]
    Length {
        /// Which input.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// Weights were given to a model that has no residual network.
    #[error("this model has no residual network, so it takes no {what}")]
    NoResidual {
        /// Which input.
        what: &'static str,
    },
    /// Residual weights that do not fit the model's structure: a first-layer
    /// column of a newest-sample feature that `[residual] newest` masks is not
    /// zero (the generated code would not read it, so the set is not the
    /// network it claims to be).
    #[error(
        "{what}: the first-layer column of the newest sample's `{feature}` must be zero ([residual] newest masks it), \
         its largest magnitude is {magnitude:e}"
    )]
    MaskedColumn {
        /// Which input.
        what: &'static str,
        /// The masked feature.
        feature: &'static str,
        /// The largest magnitude in its column.
        magnitude: f64,
    },
    /// A value was NaN or infinite.
    #[error("{what}[{index}] is not finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// First bad index.
        index: usize,
    },
}

/// Setup failures.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The active-set backend handles input bounds only.
    #[error(
        "the model has {0} soft state-bound rows; the active-set QP handles input bounds only, use QpBackend::Clarabel"
    )]
    StateBoundsNeedClarabel(usize),
    /// Clarabel rejected the setup.
    #[error(transparent)]
    Clarabel(#[from] ClarabelSetupError),
}

enum Backend {
    ActiveSet(ActiveSet),
    Clarabel(Box<ClarabelQp>),
    ClarabelSparse(Box<SparseClarabelQp>),
}

/// The real-time iteration over a model `M`.
pub struct Rti<M: Model> {
    model: M,
    backend: Backend,
    du: Vec<f64>,
    dx0: Vec<f64>,
    input: Vec<f64>,
    /// The input applied over the last period (the last command unless
    /// [`Rti::set_previous_input`] says otherwise): the next QP's `u_{-1}`.
    applied: Vec<f64>,
    x_plan: Vec<f64>,
    /// Known per-interval state increments added to the defects ([`Rti::set_stage_offsets`]), `N * NX`.
    stage_offsets: Vec<f64>,
    /// Whether [`Rti::stage_offsets`] are in use (without them the defects are the model's alone).
    offsets_on: bool,
    prepared: bool,
    shift_pending: bool,
    prepare_time: Duration,
    /// Why the last preparation failed (Clarabel's update), reported by the next feedback.
    prepare_failed: Option<QpStatus>,
    reinitialize_after: u32,
    consecutive_fallbacks: u32,
    reinitializations: u64,
    steps: u64,
    failures: u64,
}

fn check(what: &'static str, values: &[f64], expected: usize) -> Result<(), InputError> {
    if values.len() != expected {
        return Err(InputError::Length { what, expected, found: values.len() });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(InputError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// `a` wrapped to (-pi, pi], the convention of the generated `ocp::wrap_angle`.
pub fn wrap_angle(a: f64) -> f64 {
    let pi = std::f64::consts::PI;
    let w = a - 2.0 * pi * ((a + pi) / (2.0 * pi)).floor();
    if w <= -pi {
        w + 2.0 * pi
    } else {
        w
    }
}

impl<M: Model> Rti<M> {
    /// Allocates the controller. The guess starts at the origin with inputs at
    /// zero (clipped into the bounds); call [`Rti::initialize`] with the first state.
    pub fn new(settings: Settings) -> Result<Self, SetupError> {
        let mut model = M::new();
        let (lo, hi) = (M::input_lower(), M::input_upper());
        for (i, u) in model.guess_u_mut().iter_mut().enumerate() {
            *u = 0.0f64.clamp(lo[i % M::NU], hi[i % M::NU]);
        }
        let rest: Vec<f64> = (0..M::NU).map(|i| 0.0f64.clamp(lo[i], hi[i])).collect();
        model.previous_input_mut().copy_from_slice(&rest);
        let backend = match settings.qp {
            QpBackend::ActiveSet => {
                if M::NSB > 0 {
                    return Err(SetupError::StateBoundsNeedClarabel(M::NSB));
                }
                Backend::ActiveSet(ActiveSet::new::<M>(settings.active_set))
            }
            QpBackend::Clarabel => {
                settings.clarabel.validate()?;
                model.linearize();
                if settings.clarabel.form.resolve(M::N) == ClarabelForm::Sparse {
                    Backend::ClarabelSparse(Box::new(SparseClarabelQp::new(&model, settings.clarabel)?))
                } else {
                    model.condense();
                    Backend::Clarabel(Box::new(ClarabelQp::new::<M>(&model.qp(), settings.clarabel)?))
                }
            }
        };
        Ok(Self {
            model,
            backend,
            du: vec![0.0; M::NV],
            dx0: vec![0.0; M::NX],
            input: vec![0.0; M::NU],
            applied: rest,
            x_plan: vec![0.0; (M::N + 1) * M::NX],
            stage_offsets: vec![0.0; M::N * M::NX],
            offsets_on: false,
            prepared: false,
            shift_pending: false,
            prepare_time: Duration::ZERO,
            prepare_failed: None,
            reinitialize_after: settings.reinitialize_after,
            consecutive_fallbacks: 0,
            reinitializations: 0,
            steps: 0,
            failures: 0,
        })
    }

    /// Resets the guess: every state `x0`, every input zero (clipped into the
    /// bounds), no active bounds.
    pub fn initialize(&mut self, x0: &[f64]) -> Result<(), InputError> {
        check("x0", x0, M::NX)?;
        for row in self.model.guess_x_mut().chunks_exact_mut(M::NX) {
            row.copy_from_slice(x0);
        }
        let (lo, hi) = (M::input_lower(), M::input_upper());
        for (i, u) in self.model.guess_u_mut().iter_mut().enumerate() {
            *u = 0.0f64.clamp(lo[i % M::NU], hi[i % M::NU]);
        }
        self.model.active_mut().fill(0);
        self.set_resting_input();
        self.shift_pending = false;
        self.prepared = false;
        Ok(())
    }

    /// The input-rate cost's `u_{-1}` back at rest: zero thrust, clipped into the bounds.
    fn set_resting_input(&mut self) {
        let (lo, hi) = (M::input_lower(), M::input_upper());
        for (i, u) in self.applied.iter_mut().enumerate() {
            *u = 0.0f64.clamp(lo[i], hi[i]);
        }
        self.model.previous_input_mut().copy_from_slice(&self.applied);
    }

    /// The input that was really applied over the last period, for the input-rate
    /// cost (`[cost] input_rate`) of the next step. By default it is the command
    /// [`Rti::input`] emitted; call this after [`Rti::feedback`] when something
    /// else reached the thrusters (a manual override, an allocator of your own).
    pub fn set_previous_input(&mut self, u: &[f64]) -> Result<(), InputError> {
        check("previous input", u, M::NU)?;
        self.applied.copy_from_slice(u);
        if !self.shift_pending {
            // The next QP is built on the unshifted plan: it takes the input now.
            self.model.previous_input_mut().copy_from_slice(u);
            self.prepared = false;
        }
        Ok(())
    }

    /// The input the input-rate cost of the next QP counts from, `u_{-1}`.
    pub fn previous_input(&self) -> &[f64] {
        &self.applied
    }

    /// Sets the reference window for the next step: `(N + 1) * NX` states and `N * NU` inputs.
    pub fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), InputError> {
        check("x_ref", x_ref, (M::N + 1) * M::NX)?;
        check("u_ref", u_ref, M::N * M::NU)?;
        let (xr, ur) = self.model.reference_mut();
        xr.copy_from_slice(x_ref);
        ur.copy_from_slice(u_ref);
        self.prepared = false;
        Ok(())
    }

    /// Sets the runtime parameters (`NP` numbers, in the spec's order).
    pub fn set_parameters(&mut self, p: &[f64]) -> Result<(), InputError> {
        check("parameters", p, M::NP)?;
        self.model.params_mut().copy_from_slice(p);
        self.prepared = false;
        Ok(())
    }

    /// Sets known per-interval state increments `o_k` (`N * NX` numbers, interval
    /// by interval): from the next preparation on the horizon's model is
    /// `x_{k+1} = Phi(x_k, u_k) + o_k`, until [`Rti::clear_stage_offsets`].
    ///
    /// This is how a disturbance forecast enters the plan (a state observer's
    /// bias and wave prediction, say, integrated over each interval along the
    /// planned heading): it is added to the defects between linearising and
    /// condensing, so it costs `N * NX` additions per step, and its dependence
    /// on the state is not in the sensitivities (the caller recomputes it every
    /// step around the latest plan). Non-finite values are refused and the
    /// offsets in use are kept.
    pub fn set_stage_offsets(&mut self, offsets: &[f64]) -> Result<(), InputError> {
        check("stage offsets", offsets, M::N * M::NX)?;
        self.stage_offsets.copy_from_slice(offsets);
        self.offsets_on = true;
        self.prepared = false;
        Ok(())
    }

    /// Drops the stage offsets: the horizon's model is the model's own again.
    pub fn clear_stage_offsets(&mut self) {
        self.offsets_on = false;
        self.stage_offsets.fill(0.0);
        self.prepared = false;
    }

    /// The stage offsets in use (`N * NX`), `None` when none are set.
    pub fn stage_offsets(&self) -> Option<&[f64]> {
        self.offsets_on.then_some(self.stage_offsets.as_slice())
    }

    /// Sets the residual's history window (flattened, newest past sample first).
    pub fn set_history(&mut self, history: &[f64]) -> Result<(), InputError> {
        check("history", history, M::HISTORY_LEN)?;
        self.model.history_mut().copy_from_slice(history);
        self.prepared = false;
        Ok(())
    }

    /// Swaps in new residual weights (flat layout); no regeneration, no recompilation.
    /// A set with a wrong length, a NaN or infinity, or a non-zero column that the
    /// residual's structure masks ([`InputError::MaskedColumn`]) is refused, and
    /// the weights in use are kept. The check allocates nothing.
    pub fn set_weights(&mut self, flat: &[f64]) -> Result<(), InputError> {
        if M::WEIGHTS_LEN == 0 {
            return Err(InputError::NoResidual { what: "weights" });
        }
        check("weights", flat, M::WEIGHTS_LEN)?;
        if let Some((feature, magnitude)) = M::residual_structure().and_then(|s| s.first_violation(flat)) {
            return Err(InputError::MaskedColumn { what: "weights", feature, magnitude });
        }
        self.model.set_weights(flat).map_err(|e| InputError::Length {
            what: "weights",
            expected: e.expected,
            found: e.found,
        })?;
        self.prepared = false;
        Ok(())
    }

    /// Checks a weights file's network against the model's residual (window,
    /// period, sizes, outputs) and swaps it in, normalisation folded. On any
    /// error the weights in use are kept. `name` labels errors (the file name).
    pub fn set_weights_file(&mut self, weights: &WeightsFile, name: &str) -> Result<(), WeightsError> {
        let layout = M::residual_layout().ok_or_else(|| WeightsError::NoResidual { file: name.to_string() })?;
        weights.check(&layout, name)?;
        let window = weights.window(name)?;
        let flat = weights.flat();
        self.set_weights(&flat).map_err(|source| WeightsError::Refused { file: name.to_string(), source })?;
        // How the window is built inside the horizon is part of what the net was trained for.
        self.model.set_rolling_window(window.is_rolling());
        Ok(())
    }

    /// Rolls the residual's window along the plan inside the horizon (`true`), or
    /// holds the measured window at every stage (`false`, the default). A weights
    /// file sets this from its `window` metadata. Returns whether the model has a residual.
    pub fn set_rolling_window(&mut self, rolling: bool) -> bool {
        self.prepared = false;
        self.model.set_rolling_window(rolling)
    }

    /// Reads a safetensors weights file and swaps it in ([`Rti::set_weights_file`]);
    /// returns what was loaded. On any error the weights in use are kept.
    pub fn load_weights(&mut self, path: &std::path::Path) -> Result<WeightsFile, WeightsError> {
        let weights = WeightsFile::load(path)?;
        self.set_weights_file(&weights, &path.display().to_string())?;
        Ok(weights)
    }

    /// The preparation phase: shift the last plan, linearise, and prepare the QP.
    pub fn prepare(&mut self) {
        let start = Instant::now();
        if self.shift_pending {
            self.model.shift();
            self.model.previous_input_mut().copy_from_slice(&self.applied);
            if let Backend::ActiveSet(_) = self.backend {
                ActiveSet::shift(&mut self.model);
            }
            self.shift_pending = false;
        }
        self.model.linearize();
        if self.offsets_on {
            for (d, o) in self.model.defects_mut().iter_mut().zip(&self.stage_offsets) {
                *d += o;
            }
        }
        self.prepare_failed = match &mut self.backend {
            Backend::ActiveSet(solver) => {
                solver.prepare(&mut self.model);
                None
            }
            Backend::Clarabel(solver) => {
                self.model.condense();
                // A failed update is the next feedback's status: it does not solve a stale QP.
                solver.prepare(&self.model.qp()).err()
            }
            // No condensing: the sparse QP takes the sensitivities as they are.
            Backend::ClarabelSparse(solver) => solver.prepare(&self.model).err(),
        };
        self.prepared = true;
        self.prepare_time = start.elapsed();
    }

    /// The feedback phase: solve for the state estimate `x_hat` and return the report;
    /// the input to apply is [`Rti::input`]. Prepares first if [`Rti::prepare`] was not
    /// called since the last feedback.
    pub fn feedback(&mut self, x_hat: &[f64]) -> StepReport {
        if !self.prepared {
            self.prepare();
        }
        let start = Instant::now();
        self.steps += 1;
        let mut report = StepReport {
            status: Status::Solved,
            fallback: false,
            qp_iterations: 0,
            active_bounds: 0,
            prepare_time: self.prepare_time,
            feedback_time: Duration::ZERO,
            reinitialized: false,
        };
        let status = if x_hat.len() != M::NX {
            Status::WrongLengthInput
        } else if check("x_hat", x_hat, M::NX).is_err() {
            Status::NonFiniteInput
        } else {
            let x0 = &self.model.guess_x()[..M::NX];
            for i in 0..M::NX {
                self.dx0[i] = x_hat[i] - x0[i];
            }
            // Angles (the heading) are compared on the circle: a measurement 2 pi away
            // is the same pose.
            for &i in M::ANGLE_STATES {
                self.dx0[i] = wrap_angle(self.dx0[i]);
            }
            match &mut self.backend {
                Backend::ActiveSet(solver) => {
                    let r = solver.solve(&mut self.model, &self.dx0, &mut self.du);
                    report.qp_iterations = r.factorizations;
                    report.active_bounds = r.active;
                    r.status.into()
                }
                Backend::Clarabel(_) | Backend::ClarabelSparse(_) if self.prepare_failed.is_some() => {
                    self.prepare_failed.take().map_or(Status::NumericalError, Status::from)
                }
                Backend::ClarabelSparse(solver) => {
                    let (s, it) = solver.solve(&self.dx0, &mut self.du);
                    report.qp_iterations = it;
                    if s == QpStatus::Solved {
                        self.model.rollout(&self.dx0, &self.du).expect_sized();
                    }
                    s.into()
                }
                Backend::Clarabel(solver) => {
                    let (s, it) = solver.solve(&self.model.qp(), &self.dx0, &mut self.du);
                    report.qp_iterations = it;
                    if s == QpStatus::Solved {
                        self.model.rollout(&self.dx0, &self.du).expect_sized();
                    }
                    s.into()
                }
            }
        };
        report.status = status;
        let (lo, hi) = (M::input_lower(), M::input_upper());
        if status == Status::Solved {
            // The plan becomes the guess: inputs, and the QP's linear state prediction.
            self.model.predicted_states(&mut self.x_plan).expect_sized();
            for (u, d) in self.model.guess_u_mut().iter_mut().zip(&self.du) {
                *u += d;
            }
            self.model.guess_x_mut().copy_from_slice(&self.x_plan);
        } else {
            // Fallback: the previous plan (already shifted by the preparation) stands.
            report.fallback = true;
            self.failures += 1;
            self.x_plan.copy_from_slice(self.model.guess_x());
        }
        let u0 = &self.model.guess_u()[..M::NU];
        for i in 0..M::NU {
            // Input bounds hold in the emitted command whatever the solver returned.
            self.input[i] = u0[i].clamp(lo[i], hi[i]);
        }
        self.applied.copy_from_slice(&self.input);
        self.shift_pending = true;
        self.prepared = false;
        if report.fallback {
            self.consecutive_fallbacks += 1;
            // Only a measurement that can be planned from restarts the plan.
            let usable = x_hat.len() == M::NX && x_hat.iter().all(|v| v.is_finite());
            if self.reinitialize_after > 0 && self.consecutive_fallbacks >= self.reinitialize_after && usable {
                self.reinitialize(x_hat);
                report.reinitialized = true;
            }
        } else {
            self.consecutive_fallbacks = 0;
        }
        report.feedback_time = start.elapsed();
        report
    }

    /// Restarts the plan from `x_hat` after a run of fallbacks (the command of
    /// this step stays the fallback's).
    fn reinitialize(&mut self, x_hat: &[f64]) {
        for row in self.model.guess_x_mut().chunks_exact_mut(M::NX) {
            row.copy_from_slice(x_hat);
        }
        let (lo, hi) = (M::input_lower(), M::input_upper());
        for (i, u) in self.model.guess_u_mut().iter_mut().enumerate() {
            *u = 0.0f64.clamp(lo[i % M::NU], hi[i % M::NU]);
        }
        self.model.active_mut().fill(0);
        // No shift follows, so the fallback's command, which was applied, is the
        // input-rate cost's `u_{-1}` now.
        self.model.previous_input_mut().copy_from_slice(&self.applied);
        self.shift_pending = false;
        self.consecutive_fallbacks = 0;
        self.reinitializations += 1;
    }

    /// Times the plan was re-initialised after [`Settings::reinitialize_after`]
    /// consecutive fallbacks.
    pub fn reinitializations(&self) -> u64 {
        self.reinitializations
    }

    /// [`Rti::prepare`] then [`Rti::feedback`].
    pub fn step(&mut self, x_hat: &[f64]) -> StepReport {
        self.prepare();
        self.feedback(x_hat)
    }

    /// One full-step SQP iteration without shifting: linearise at the current plan and
    /// solve. Repeating it converges to the solution of the nonlinear problem for a
    /// fixed `x_hat` (used by the converged mode and the tests).
    pub fn iterate(&mut self, x_hat: &[f64]) -> StepReport {
        self.shift_pending = false;
        self.prepare();
        let report = self.feedback(x_hat);
        self.shift_pending = false;
        report
    }

    /// The Clarabel form in use (`None` on the active-set backend): the
    /// settings' [`ClarabelForm::Auto`] resolved for the horizon.
    pub fn clarabel_form(&self) -> Option<ClarabelForm> {
        match self.backend {
            Backend::ActiveSet(_) => None,
            Backend::Clarabel(_) => Some(ClarabelForm::Dense),
            Backend::ClarabelSparse(_) => Some(ClarabelForm::Sparse),
        }
    }

    /// The input to apply now (the plan's first, within the bounds).
    pub fn input(&self) -> &[f64] {
        &self.input
    }

    /// The planned inputs, `N * NU`.
    pub fn planned_inputs(&self) -> &[f64] {
        self.model.guess_u()
    }

    /// The planned states, `(N + 1) * NX` (the QP's linear prediction).
    pub fn planned_states(&self) -> &[f64] {
        &self.x_plan
    }

    /// The last QP's input corrections `du`.
    pub fn last_correction(&self) -> &[f64] {
        &self.du
    }

    /// Steps taken and steps that fell back.
    pub fn counters(&self) -> (u64, u64) {
        (self.steps, self.failures)
    }

    /// The model, e.g. to evaluate costs or simulate with its parameters.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The model, mutably (advanced use: guesses, active sets).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }
}
