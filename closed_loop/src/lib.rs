//! The closed loop of section V-C: simulator + controller + metrics, shared by
//! `asv track`, `asv compare` and tests.
//!
//! [`run`] drives a [`Controller`] against the simulator of a scenario along the
//! paper's sinusoid and returns what happened as plain data ([`Run`]); writing
//! files, plots and reports is left to the caller, so every experiment measures
//! the same loop. The controllers are the generated solver of any
//! [`runtime::Model`] ([`Generated`]) and the generic solver for any spec
//! ([`GenericController`]).

#![deny(missing_docs)]

mod compensation;
pub mod dataset;
mod equilibrium;
pub mod loaded;
pub mod online;
pub mod switching;

pub use compensation::Compensated;
pub use equilibrium::model_feedforward;
pub use loaded::Loaded;

use runtime::{Model, Mpc, Rti, Settings};
use sim::metrics::{tracking, TrackingMetrics};
use sim::recording::{Recording, Sample};
use sim::reference::Sinusoid;
use sim::scenario::{Scenario, Simulator};

/// One controller in a closed loop.
pub trait Controller {
    /// A short description for reports.
    fn name(&self) -> String;
    /// Resets the plan to the state `q0` (a residual's history window is kept:
    /// it records what the vessel did, whoever was in control).
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String>;
    /// One control step: references for the horizon, the measured state; writes the
    /// input into `f` (the spec's `NU` numbers). Generated controllers do not allocate.
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6], f: &mut [f64]) -> Result<(), String>;
    /// Steps that fell back to the previous plan.
    fn fallbacks(&self) -> u64;
    /// The guess the last step's QP was built around `(states, inputs)`, when known.
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)>;
    /// Whether the last step failed (and fell back).
    fn last_failed(&self) -> bool;
    /// The command `f` actually applied after the step at the measured state
    /// `x_hat` (the step's own, or a dithered or switched one): the sample the
    /// residual's history window records.
    fn applied(&mut self, _x_hat: &[f64; 6], _f: &[f64]) {}
    /// The residual's history window the last step used (flattened, newest first),
    /// if the controller has a residual.
    fn history(&self) -> Option<&[f64]> {
        None
    }
    /// Swaps in residual weights (`name` labels errors). Controllers without a
    /// residual network refuse.
    fn set_weights(&mut self, _weights: &runtime::WeightsFile, name: &str) -> Result<(), String> {
        Err(format!("{name}: {} has no residual network to load weights into", self.name()))
    }
    /// Connects a learner thread (deployment mode): from now on each step takes
    /// the newest published weights before it plans, and each applied command
    /// is sent to the learner. Controllers without a residual refuse.
    fn attach_learner(&mut self, _link: runtime::LearnerLink) -> Result<(), String> {
        Err(format!("{} has no residual network to learn", self.name()))
    }
    /// The learner link's counters, when a learner is attached.
    fn link_counters(&self) -> Option<runtime::LinkCounters> {
        None
    }
    /// The last step's preparation (before the measurement) and feedback times,
    /// for controllers that split their step that way.
    fn last_split(&self) -> Option<(std::time::Duration, std::time::Duration)> {
        None
    }
    /// What online learning did, for controllers that learn; a learner thread
    /// is stopped here (after it has used every sample sent).
    fn finish_learning(&mut self) -> Option<online::OnlineReport> {
        None
    }
    /// One step of the controller's own model: `q_next` is the RK4 step over
    /// `dt` from `q` with the thrust `u` held, with the model's parameters,
    /// residual weights and history window as they are now. `false` (and
    /// `q_next` untouched) when the controller does not expose its model; then
    /// [`Compensated`] and [`Feedforward::Model`] are unavailable.
    fn model_step(&mut self, _q: &[f64], _u: &[f64], _q_next: &mut [f64]) -> bool {
        false
    }
    /// [`Controller::model_step`] with its sensitivities `a = d q_next / d q`
    /// (`NX x NX`, row-major) and `b = d q_next / d u` (`NX x NU`).
    fn model_step_jac(&mut self, _q: &[f64], _u: &[f64], _q_next: &mut [f64], _a: &mut [f64], _b: &mut [f64]) -> bool {
        false
    }
    /// The value the model's runtime parameter `name` has now, if the model has it.
    fn parameter(&self, _name: &str) -> Option<f64> {
        None
    }
    /// Sets the residual's history window (flattened, newest first) that
    /// [`Controller::model_step`] uses until the next control step, which sets
    /// the measured window again. Without a residual only an empty window is accepted.
    fn set_model_history(&mut self, history: &[f64]) -> Result<(), String> {
        if history.is_empty() {
            Ok(())
        } else {
            Err(format!("{} has no residual whose history window could be set", self.name()))
        }
    }
    /// Control periods between the measured state and the state the plan
    /// starts from (see [`Compensated`]); [`run`] gives the references from
    /// that much later.
    fn reference_lead(&self) -> usize {
        0
    }
}

/// Implements the model methods of [`Controller`] (`model_step`,
/// `model_step_jac`, `parameter`, `set_model_history`) by forwarding, for
/// wrappers: `forward_model!(inner)` to the field `inner`, or
/// `forward_model!([active_mut()] [active()])` to a mutable and a shared accessor.
macro_rules! forward_model {
    ($field:ident) => {
        $crate::forward_model!([$field] [$field]);
    };
    ([$($m:tt)+] [$($r:tt)+]) => {
        fn model_step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> bool {
            self.$($m)+.model_step(q, u, q_next)
        }
        fn model_step_jac(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64], a: &mut [f64], b: &mut [f64]) -> bool {
            self.$($m)+.model_step_jac(q, u, q_next, a, b)
        }
        fn parameter(&self, name: &str) -> Option<f64> {
            self.$($r)+.parameter(name)
        }
        fn set_model_history(&mut self, history: &[f64]) -> Result<(), String> {
            self.$($m)+.set_model_history(history)
        }
    };
}
pub(crate) use forward_model;

/// A generated solver through the real-time iteration.
///
/// With a residual, it keeps the history window (eq. 17) from the measured
/// states and applied commands and holds it over the horizon: every stage sees
/// the measured past (see `learn::train` on why the window is held).
pub struct Generated<M: Model> {
    mpc: Mpc<M>,
    label: String,
    guess: (Vec<f64>, Vec<f64>),
    failed: bool,
    /// The last step's preparation and feedback times.
    split: Option<(std::time::Duration, std::time::Duration)>,
}

impl<M: Model> Generated<M> {
    /// The real-time iteration of `M` with `settings`; `label` is what [`Controller::name`] reports.
    pub fn new(settings: Settings, label: String) -> Result<Self, String> {
        let mpc = Mpc::<M>::new(settings).map_err(|e| e.to_string())?;
        // Sized once here, so that recording the guess in `step` does not allocate.
        let guess = (Vec::with_capacity((M::N + 1) * M::NX), Vec::with_capacity(M::NV));
        Ok(Self { mpc, label, guess, failed: false, split: None })
    }

    /// The real-time iteration, e.g. for its counters or plan.
    pub fn rti(&self) -> &Rti<M> {
        self.mpc.rti()
    }
}

impl<M: Model> Controller for Generated<M> {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        self.mpc.initialize(q0).map_err(|e| e.to_string())
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6], f: &mut [f64]) -> Result<(), String> {
        if f.len() != M::NU {
            return Err(format!("the input buffer holds {} numbers; the model has {} inputs", f.len(), M::NU));
        }
        let guess = &mut self.guess;
        let report = self
            .mpc
            .step_with(x_ref, u_ref, x_hat, |rti| {
                // The shifted guess this step's QP is built around, for instance dumps.
                guess.0.clear();
                guess.0.extend_from_slice(rti.model().guess_x());
                guess.1.clear();
                guess.1.extend_from_slice(rti.model().guess_u());
            })
            .map_err(|e| e.to_string())?;
        self.failed = report.fallback;
        self.split = Some((report.prepare_time, report.feedback_time));
        f.copy_from_slice(self.mpc.input());
        Ok(())
    }
    fn last_split(&self) -> Option<(std::time::Duration, std::time::Duration)> {
        self.split
    }
    fn fallbacks(&self) -> u64 {
        self.mpc.rti().counters().1
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        Some(self.guess.clone())
    }
    fn last_failed(&self) -> bool {
        self.failed
    }
    fn applied(&mut self, x_hat: &[f64; 6], f: &[f64]) {
        // The loop hands over the model's own NU numbers; a wrong length is not recorded.
        let _ = self.mpc.applied(x_hat, f);
    }
    fn history(&self) -> Option<&[f64]> {
        (M::HISTORY_LEN > 0).then(|| self.mpc.history())
    }
    fn attach_learner(&mut self, link: runtime::LearnerLink) -> Result<(), String> {
        self.mpc.attach_learner(link).map_err(|_| format!("{} has no residual network to learn", self.label))
    }
    fn link_counters(&self) -> Option<runtime::LinkCounters> {
        self.mpc.link().map(|l| l.counters())
    }
    fn model_step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> bool {
        self.mpc.rti().model().rk4_step(q, u, q_next).is_ok()
    }
    fn model_step_jac(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64], a: &mut [f64], b: &mut [f64]) -> bool {
        self.mpc.rti().model().rk4_step_jac(q, u, q_next, a, b).is_ok()
    }
    fn parameter(&self, name: &str) -> Option<f64> {
        M::param_names().iter().position(|n| *n == name).map(|i| self.mpc.rti().model().params()[i])
    }
    fn set_model_history(&mut self, history: &[f64]) -> Result<(), String> {
        self.mpc.rti_mut().set_history(history).map_err(|e| e.to_string())
    }
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), String> {
        self.mpc.rti_mut().set_weights_file(weights, name).map_err(|e| e.to_string())?;
        self.label = relabel(&self.label, name);
        Ok(())
    }
}

/// A controller's label with the residual weights it now runs.
pub(crate) fn relabel(label: &str, weights: &str) -> String {
    let base = label.split(" with residual ").next().unwrap_or_default();
    format!("{base} with residual {weights}")
}

/// The generic solver, one real-time iteration per step with the plan shifted.
pub struct GenericController {
    solver: generic::GenericSolver,
    spec: codegen::Spec,
    started: bool,
    fallbacks: u64,
    /// The residual's history window (as [`Generated`] keeps it), when the spec has one.
    window: Option<runtime::HistoryWindow>,
    label: String,
}

impl GenericController {
    /// The generic solver of `spec` with its default options: any spec, no code generation.
    pub fn new(spec: &codegen::Spec) -> Result<Self, String> {
        let solver = generic::GenericSolver::new(spec, Default::default()).map_err(|e| e.to_string())?;
        let window = match learn::layout_of(spec) {
            Some(l) => Some(runtime::HistoryWindow::new(&l.features, l.history).map_err(|e| e.to_string())?),
            None => None,
        };
        let label = format!("generic solver ({}, Clarabel)", spec.name);
        Ok(Self { solver, spec: spec.clone(), started: false, fallbacks: 0, window, label })
    }
}

impl Controller for GenericController {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        let (n, nu) = (self.spec.horizon, self.spec.nu());
        let x: Vec<f64> = (0..=n).flat_map(|_| q0.iter().copied()).collect();
        self.solver.set_guess(&x, &vec![0.0; n * nu]).map_err(|e| e.to_string())?;
        self.started = false;
        Ok(())
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6], f: &mut [f64]) -> Result<(), String> {
        if self.started {
            self.solver.shift();
        }
        self.started = true;
        self.solver.set_reference(x_ref, u_ref).map_err(|e| e.to_string())?;
        if let Some(w) = &mut self.window {
            if w.filled() == 0 {
                w.push(x_hat, &[0.0; 16][..self.spec.nu()]);
            }
            self.solver.set_history(w.as_slice()).map_err(|e| e.to_string())?;
        }
        let (status, u0) = self.solver.rti(x_hat).map_err(|e| e.to_string())?;
        if status != runtime::QpStatus::Solved {
            self.fallbacks += 1;
        }
        // The plan's first input (the previous one, shifted, on failure), within the bounds.
        if f.len() != u0.len() {
            return Err(format!("the input buffer holds {} numbers; the spec has {} inputs", f.len(), u0.len()));
        }
        for (i, (out, v)) in f.iter_mut().zip(&u0).enumerate() {
            *out = v.clamp(self.spec.input_lower[i], self.spec.input_upper[i]);
        }
        Ok(())
    }
    fn fallbacks(&self) -> u64 {
        self.fallbacks
    }
    fn applied(&mut self, x_hat: &[f64; 6], f: &[f64]) {
        if let Some(w) = &mut self.window {
            w.push(x_hat, f);
        }
    }
    fn history(&self) -> Option<&[f64]> {
        self.window.as_ref().map(|w| w.as_slice())
    }
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), String> {
        let layout = learn::layout_of(&self.spec)
            .ok_or_else(|| format!("{name}: {} has no residual network to load weights into", self.label))?;
        weights.check(&layout, name).map_err(|e| e.to_string())?;
        self.solver.set_weights(&weights.flat()).map_err(|e| format!("{name}: {e}"))?;
        self.label = relabel(&self.label, name);
        Ok(())
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        None
    }
    fn last_failed(&self) -> bool {
        false
    }
    fn model_step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> bool {
        if q.len() != 6 || u.len() != self.spec.nu() || q_next.len() != 6 {
            return false;
        }
        q_next.copy_from_slice(&self.solver.step(q, u));
        true
    }
    fn model_step_jac(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64], a: &mut [f64], b: &mut [f64]) -> bool {
        let nu = self.spec.nu();
        if q.len() != 6 || u.len() != nu || q_next.len() != 6 || a.len() != 36 || b.len() != 6 * nu {
            return false;
        }
        let (next, am, bm) = self.solver.rk4_step_jac(&q.to_vec().into(), &u.to_vec().into());
        q_next.copy_from_slice(next.as_slice());
        for i in 0..6 {
            for j in 0..6 {
                a[i * 6 + j] = am[(i, j)];
            }
            for k in 0..nu {
                b[i * nu + k] = bm[(i, k)];
            }
        }
        true
    }
    fn parameter(&self, name: &str) -> Option<f64> {
        self.spec.parameters.iter().position(|p| p.name == name).map(|i| self.solver.parameters()[i])
    }
    fn set_model_history(&mut self, history: &[f64]) -> Result<(), String> {
        self.solver.set_history(history).map_err(|e| e.to_string())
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
pub fn feedforward(spec: &codegen::Spec, path: &Sinusoid, t: f64) -> Vec<f64> {
    let f = table_i_feedforward(spec, path, t);
    f.iter().enumerate().map(|(c, v)| v.clamp(spec.input_lower[c], spec.input_upper[c])).collect()
}

/// [`feedforward`] before clipping to the input bounds.
/// (`codegen::physics`' inverse dynamics and allocation: the model's own force balance).
pub(crate) fn table_i_feedforward(spec: &codegen::Spec, path: &Sinusoid, t: f64) -> Vec<f64> {
    let (nu, nu_dot) = path.body_motion(t);
    let tau = codegen::physics::inverse_dynamics(&codegen::physics::Hull::of(spec), &nu, &nu_dot);
    codegen::physics::allocate(&spec.thrust_matrix, &tau).unwrap_or_else(|| vec![0.0; spec.nu()])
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
pub type StepHook<'a> = dyn FnMut(usize, &[f64; 6], &[f64], &[f64], &dyn Controller) -> Result<(), String> + 'a;

/// How [`run`] runs; `Default` is silent with no hook.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Show a progress bar (on the terminal's standard error) while the loop runs.
    pub progress: bool,
    /// The progress bar's message, e.g. the command's name.
    pub label: &'a str,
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
    /// The reference state at `t`.
    pub reference: Vec<[f64; 6]>,
    /// The command applied from `t` to `t + dt`, N.
    pub commands: Vec<[f64; 4]>,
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

/// Runs `controller` against the simulator of `scenario` for
/// `scenario.simulation.duration`, following the scenario's sinusoid from its start
/// offset, with the feedforward of `options.feedforward` as the reference inputs
/// (both from [`Controller::reference_lead`] periods later than the measurement).
///
/// The controller runs once per simulation period, so the spec's `dt` must equal
/// the scenario's, and it must drive the paper's four thrusters. Errors of the
/// controller or the hook end the run.
pub fn run(
    spec: &codegen::Spec,
    scenario: &Scenario,
    controller: &mut dyn Controller,
    mut options: RunOptions<'_>,
) -> Result<Run, String> {
    if spec.nu() != 4 {
        return Err(format!("the closed loop drives the paper's four thrusters; this spec has {}", spec.nu()));
    }
    let duration = scenario.simulation.duration;
    if !(duration > 0.0 && duration <= sim::scenario::MAX_DURATION) {
        return Err(format!(
            "the simulation's duration must be positive and at most {} s (one day), found {duration} s",
            sim::scenario::MAX_DURATION
        ));
    }
    if (spec.dt - scenario.simulation.dt).abs() > 1e-12 {
        return Err(format!(
            "the spec's dt ({} s) and the scenario's simulation.dt ({} s) differ; the controller runs once per simulation period",
            spec.dt, scenario.simulation.dt
        ));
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
    let table = match options.feedforward {
        Feedforward::TableI => None,
        Feedforward::Model => Some(model_feedforward(controller, spec, &path, steps + lead + n)?),
    };
    let bar = if options.progress {
        let b = indicatif::ProgressBar::new(steps as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} steps, {elapsed} (eta {eta})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b.set_message(options.label.to_string());
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let (mut t_log, mut q_true, mut q_ref_log, mut f_log) = (vec![], vec![], vec![], vec![]);
    let mut samples = Vec::with_capacity(steps);
    let mut times = Vec::with_capacity(steps);
    let mut x_ref = vec![0.0; (n + 1) * 6];
    let mut u_ref = vec![0.0; n * 4];
    let mut f = [0.0; 4];
    let clock = std::time::Instant::now();
    for step in 0..steps {
        let t = step as f64 * dt;
        if options.realtime {
            let due = std::time::Duration::from_secs_f64(t);
            if let Some(wait) = due.checked_sub(clock.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        for k in 0..=n {
            x_ref[k * 6..(k + 1) * 6].copy_from_slice(&path.state(t + (lead + k) as f64 * dt));
        }
        for k in 0..n {
            let u = &mut u_ref[k * 4..(k + 1) * 4];
            match &table {
                Some(table) => u.copy_from_slice(&table[(step + lead + k) * 4..(step + lead + k + 1) * 4]),
                None => u.copy_from_slice(&feedforward(spec, &path, t + (lead + k) as f64 * dt)),
            }
        }
        let measured = world.measure();
        let start = std::time::Instant::now();
        controller.step(&x_ref, &u_ref, &measured, &mut f)?;
        times.push(start.elapsed().as_secs_f64() * 1e6);
        if let Some(hook) = options.on_step.as_mut() {
            hook(step, &measured, &x_ref, &u_ref, &*controller)?;
        }
        let cmd = [f[0], f[1], f[2], f[3]];
        controller.applied(&measured, &cmd);
        samples.push(Sample { t, q: measured, f: cmd });
        t_log.push(t);
        q_true.push(world.state());
        q_ref_log.push(path.state(t));
        f_log.push(cmd);
        world.step(&cmd);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let metrics = tracking(&t_log, &q_true, &q_ref_log, &f_log, scenario.simulation.convergence_time);
    let recording = Recording::new(samples).map_err(|e| e.to_string())?;
    let deadline_misses = times.iter().filter(|&&us| us > dt * 1e6).count() as u64;
    times.sort_by(f64::total_cmp);
    let percentile =
        |p: f64| times.get(((times.len() as f64 * p) as usize).min(times.len().saturating_sub(1))).copied();
    Ok(Run {
        t: t_log,
        states: q_true,
        reference: q_ref_log,
        commands: f_log,
        recording,
        metrics,
        step_time_median_us: percentile(0.5).unwrap_or(0.0),
        step_time_p99_us: percentile(0.99).unwrap_or(0.0),
        step_time_max_us: times.last().copied().unwrap_or(0.0),
        deadline_misses,
        fallbacks: controller.fallbacks(),
        link: controller.link_counters(),
    })
}
