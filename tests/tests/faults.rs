//! Faults injected into the closed loop (the paper's spec with the shipped
//! weights, against the simulator). For each fault the controller keeps
//! applying finite inputs within the bounds, reports the event in its status or
//! counters, recovers when the fault clears, and never panics:
//!
//! - a NaN, an infinity or a 5 m jump in the measurement;
//! - a non-finite or absurd reference;
//! - QP failures forced at random steps (every Riccati factorisation fails),
//!   and a run of them long enough that the plan is re-initialised;
//! - a failed Clarabel preparation;
//! - weights that are non-finite or give huge outputs, published to the running
//!   controller;
//! - a learner thread that panics.
//!
//! "Recovers" is measured, not eyeballed: the mean distance error over the
//! last 20 s of a 60 s run (the fault at 15-20 s) against the same run without
//! the fault.

use rand::{Rng, SeedableRng};
use runtime::{InputError, Model, Mpc, QpBackend, Settings, Status, WeightsFile};
use std::cell::Cell;
use std::path::PathBuf;

use crate::models::Paper;

thread_local! {
    /// Whether the injected model's Riccati factorisation fails (per test thread).
    static FAIL_RICCATI: Cell<bool> = const { Cell::new(false) };
    /// Whether the injected model's QP is poisoned (NaN condensed Hessian and
    /// NaN sensitivities), so that Clarabel's update fails in either form.
    static POISON_QP: Cell<bool> = const { Cell::new(false) };
}

/// The paper's model with faults on demand: everything is the generated
/// model's, except that `riccati_factor` fails while `FAIL_RICCATI` is set.
struct Faulty {
    inner: Paper,
    poisoned_h: Vec<f64>,
}

impl Model for Faulty {
    const NX: usize = Paper::NX;
    const NU: usize = Paper::NU;
    const N: usize = Paper::N;
    const NP: usize = Paper::NP;
    const NV: usize = Paper::NV;
    const NSB: usize = Paper::NSB;
    const DT: f64 = Paper::DT;
    const WEIGHTS_LEN: usize = Paper::WEIGHTS_LEN;
    const HISTORY_LEN: usize = Paper::HISTORY_LEN;
    const ANGLE_STATES: &'static [usize] = Paper::ANGLE_STATES;
    fn input_lower() -> &'static [f64] {
        Paper::input_lower()
    }
    fn input_upper() -> &'static [f64] {
        Paper::input_upper()
    }
    fn param_names() -> &'static [&'static str] {
        Paper::param_names()
    }
    fn state_penalty() -> f64 {
        Paper::state_penalty()
    }
    fn default_qp() -> QpBackend {
        Paper::default_qp()
    }
    fn residual_layout() -> Option<runtime::ResidualLayout> {
        Paper::residual_layout()
    }
    fn new() -> Self {
        Self { inner: Paper::new(), poisoned_h: vec![f64::NAN; Paper::NV * Paper::NV] }
    }
    fn guess_x(&self) -> &[f64] {
        self.inner.guess_x()
    }
    fn guess_x_mut(&mut self) -> &mut [f64] {
        self.inner.guess_x_mut()
    }
    fn guess_u(&self) -> &[f64] {
        self.inner.guess_u()
    }
    fn guess_u_mut(&mut self) -> &mut [f64] {
        self.inner.guess_u_mut()
    }
    fn reference(&self) -> (&[f64], &[f64]) {
        self.inner.reference()
    }
    fn reference_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        self.inner.reference_mut()
    }
    fn params(&self) -> &[f64] {
        self.inner.params()
    }
    fn params_mut(&mut self) -> &mut [f64] {
        self.inner.params_mut()
    }
    fn history_mut(&mut self) -> &mut [f64] {
        self.inner.history_mut()
    }
    fn set_weights(&mut self, flat: &[f64]) -> Result<(), runtime::WeightsLenError> {
        self.inner.set_weights(flat)
    }
    fn weights(&self, out: &mut [f64]) -> Result<(), runtime::WeightsLenError> {
        self.inner.weights(out)
    }
    fn set_rolling_window(&mut self, rolling: bool) -> bool {
        self.inner.set_rolling_window(rolling)
    }
    fn linearize(&mut self) {
        self.inner.linearize()
    }
    fn defects_mut(&mut self) -> &mut [f64] {
        self.inner.defects_mut()
    }
    fn shift(&mut self) {
        self.inner.shift()
    }
    fn condense(&mut self) {
        self.inner.condense()
    }
    fn qp(&self) -> runtime::CondensedQp<'_> {
        let mut qp = self.inner.qp();
        if POISON_QP.get() {
            qp.h = &self.poisoned_h;
        }
        qp
    }
    fn horizon(&self) -> runtime::model::Horizon<'_> {
        let mut h = self.inner.horizon();
        if POISON_QP.get() {
            h.a = &self.poisoned_h[..h.a.len()];
        }
        h
    }
    fn cost_gradients(&self, grad_x: &mut [f64], grad_u: &mut [f64]) -> Result<(), InputError> {
        self.inner.cost_gradients(grad_x, grad_u)
    }
    fn previous_input(&self) -> &[f64] {
        self.inner.previous_input()
    }
    fn previous_input_mut(&mut self) -> &mut [f64] {
        self.inner.previous_input_mut()
    }
    fn cost_hessian() -> runtime::model::CostHessian {
        Paper::cost_hessian()
    }
    fn soft_state_bounds() -> runtime::model::SoftStateBounds {
        Paper::soft_state_bounds()
    }
    fn active_mut(&mut self) -> &mut [i8] {
        self.inner.active_mut()
    }
    fn active(&self) -> &[i8] {
        self.inner.active()
    }
    fn riccati_factor(&mut self) -> Result<(), usize> {
        if FAIL_RICCATI.get() {
            return Err(0);
        }
        self.inner.riccati_factor()
    }
    fn riccati_forward(&mut self, dx0: &[f64], du: &mut [f64]) -> Result<(), InputError> {
        self.inner.riccati_forward(dx0, du)
    }
    fn rollout(&mut self, dx0: &[f64], du: &[f64]) -> Result<(), InputError> {
        self.inner.rollout(dx0, du)
    }
    fn gradient(&self, du: &[f64], grad: &mut [f64]) -> Result<(), InputError> {
        self.inner.gradient(du, grad)
    }
    fn predicted_states(&self, x: &mut [f64]) -> Result<(), InputError> {
        self.inner.predicted_states(x)
    }
    fn cost(&self, x: &[f64], u: &[f64]) -> Result<f64, InputError> {
        self.inner.cost(x, u)
    }
    fn rk4_step(&self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> Result<(), InputError> {
        self.inner.rk4_step(q, u, q_next)
    }
    fn rk4_step_jac(
        &self,
        q: &[f64],
        u: &[f64],
        q_next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<(), InputError> {
        self.inner.rk4_step_jac(q, u, q_next, a, b)
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn weights() -> WeightsFile {
    WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap()
}

/// What can go wrong at a step.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fault {
    None,
    MeasurementNan,
    MeasurementInf,
    MeasurementJump,
    ReferenceNan,
    ReferenceAbsurd,
    Riccati,
    ClarabelPrepare,
    WeightsNan,
    WeightsHuge,
}

/// What a run did.
struct Outcome {
    /// Mean distance error over the last 20 s.
    tail_error: f64,
    fallbacks: u64,
    reinitializations: u64,
    refused_references: u64,
    weights_applied: u64,
    weights_rejected: u64,
    statuses: Vec<Status>,
}

/// 60 s of the paper's scenario, seed 3, with `fault` at the steps `faulty`
/// says; the controller is `runtime::Mpc` over the faulty model, as the C ABI
/// and `closed_loop::Generated` run it.
fn run(fault: Fault, qp: QpBackend, faulty: impl Fn(usize) -> bool) -> Outcome {
    let spec = codegen::Spec::parse(&std::fs::read_to_string(root().join("asv.toml")).unwrap(), "asv.toml").unwrap();
    let mut scenario = sim::scenario::Scenario::paper();
    scenario.simulation.seed = 3;
    let dt = spec.dt;
    let steps = 600;
    let path = sim::reference::Sinusoid::new(scenario.reference.clone(), (steps + spec.horizon + 2) as f64 * dt);
    let q0 = sim::scenario::Simulator::start(&scenario, path.state(0.0));
    let mut world = sim::scenario::Simulator::new(&scenario, q0);
    let mut mpc = Mpc::<Faulty>::new(Settings { qp, ..Settings::for_model::<Faulty>() }).unwrap();
    let good = weights();
    mpc.rti_mut().set_weights_file(&good, "paper").unwrap();
    let (mut publisher, receiver) = runtime::hot_swap::weights_channel(Faulty::WEIGHTS_LEN);
    let (sender, _samples) = runtime::hot_swap::sample_channel(6, 4, 64);
    mpc.attach_learner(runtime::LearnerLink { samples: sender, weights: receiver }).unwrap();
    mpc.initialize(&q0).unwrap();
    let (lo, hi) = (Faulty::input_lower(), Faulty::input_upper());
    let n = spec.horizon;
    let (mut x_ref, mut u_ref) = (vec![0.0; (n + 1) * 6], vec![0.0; n * 4]);
    let (mut errors, mut statuses) = (Vec::new(), Vec::new());
    let mut was_faulty = false;
    for step in 0..steps {
        let t = step as f64 * dt;
        for k in 0..=n {
            x_ref[k * 6..(k + 1) * 6].copy_from_slice(&path.state(t + k as f64 * dt));
        }
        for k in 0..n {
            u_ref[k * 4..(k + 1) * 4].copy_from_slice(&closed_loop::feedforward(&spec, &path, t + k as f64 * dt));
        }
        let mut measured = world.measure();
        let on = faulty(step);
        if on {
            match fault {
                Fault::MeasurementNan => measured[1] = f64::NAN,
                Fault::MeasurementInf => measured[3] = f64::INFINITY,
                Fault::MeasurementJump => measured[0] += 5.0,
                Fault::ReferenceNan => x_ref[7] = f64::NAN,
                Fault::ReferenceAbsurd => {
                    for k in 0..=n {
                        x_ref[k * 6] += 1e6;
                    }
                }
                _ => {}
            }
        }
        FAIL_RICCATI.set(on && fault == Fault::Riccati);
        POISON_QP.set(on && fault == Fault::ClarabelPrepare);
        if on != was_faulty {
            // Published once when the fault starts, the good set once when it clears.
            let bad: Option<Vec<f64>> = match fault {
                Fault::WeightsNan => Some(vec![f64::NAN; Faulty::WEIGHTS_LEN]),
                Fault::WeightsHuge => Some(good.flat().iter().map(|w| w * 1e3).collect()),
                _ => None,
            };
            if let Some(bad) = bad {
                let set = if on { bad } else { good.flat() };
                publisher.publish(&set).unwrap();
            }
            was_faulty = on;
        }
        let report =
            mpc.step(&x_ref, &u_ref, &measured).expect("a step with data of the right lengths is never an error");
        statuses.push(report.status);
        let u = mpc.input().to_vec();
        for (i, v) in u.iter().enumerate() {
            assert!(v.is_finite() && *v >= lo[i] && *v <= hi[i], "{fault:?} step {step}: command {u:?}");
        }
        let _ = mpc.applied(&measured, &u);
        let q = world.state();
        let r = path.state(t);
        errors.push(((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2)).sqrt());
        world.step(&[u[0], u[1], u[2], u[3]]);
    }
    let tail = &errors[steps - 200..];
    let counters = mpc.link().unwrap().counters();
    Outcome {
        tail_error: tail.iter().sum::<f64>() / tail.len() as f64,
        fallbacks: mpc.rti().counters().1,
        reinitializations: mpc.rti().reinitializations(),
        refused_references: mpc.refused_references(),
        weights_applied: counters.weights_applied,
        weights_rejected: counters.weights_rejected,
        statuses,
    }
}

/// The fault at 15-20 s (steps 150-199).
fn window(step: usize) -> bool {
    (150..200).contains(&step)
}

fn recovered(fault: Fault, qp: QpBackend, o: &Outcome) {
    let clean = run(Fault::None, qp, |_| false);
    assert_eq!(clean.fallbacks, 0);
    assert!(
        o.tail_error <= 1.5 * clean.tail_error + 0.005,
        "{fault:?}: the last 20 s track at {:.4} m, {:.4} m without the fault",
        o.tail_error,
        clean.tail_error
    );
}

#[test]
fn measurement_faults_fall_back_and_recover() {
    for fault in [Fault::MeasurementNan, Fault::MeasurementInf] {
        let o = run(fault, QpBackend::ActiveSet, window);
        // Every faulty step is reported as such and falls back; no other step does.
        for (k, s) in o.statuses.iter().enumerate() {
            assert_eq!(*s == Status::NonFiniteInput, window(k), "{fault:?} step {k}: {s:?}");
        }
        assert_eq!(o.fallbacks, 50, "{fault:?}");
        // A non-finite measurement cannot restart the plan: it is not a state.
        assert_eq!(o.reinitializations, 0);
        recovered(fault, QpBackend::ActiveSet, &o);
    }
    // A 5 m jump is a finite state: the controller plans from it (the QP
    // solves, commands stay in bounds) and tracks again once it is gone.
    let o = run(Fault::MeasurementJump, QpBackend::ActiveSet, window);
    assert_eq!(o.fallbacks, 0);
    recovered(Fault::MeasurementJump, QpBackend::ActiveSet, &o);
}

#[test]
fn reference_faults_are_refused_or_bounded_and_recover() {
    let o = run(Fault::ReferenceNan, QpBackend::ActiveSet, window);
    assert_eq!(o.refused_references, 50, "each NaN reference is refused and counted");
    recovered(Fault::ReferenceNan, QpBackend::ActiveSet, &o);
    let o = run(Fault::ReferenceAbsurd, QpBackend::ActiveSet, window);
    assert_eq!(o.refused_references, 0, "a finite reference, however far, is planned for");
    recovered(Fault::ReferenceAbsurd, QpBackend::ActiveSet, &o);
}

#[test]
fn qp_failures_at_random_steps_fall_back_and_are_counted() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let failing: Vec<bool> = (0..600).map(|_| rng.random::<f64>() < 0.05).collect();
    let count = failing.iter().filter(|&&f| f).count() as u64;
    let o = run(Fault::Riccati, QpBackend::ActiveSet, |k| failing[k]);
    for (k, s) in o.statuses.iter().enumerate() {
        assert_eq!(*s == Status::NumericalError, failing[k], "step {k}: {s:?}");
    }
    assert_eq!(o.fallbacks, count);
    recovered(Fault::Riccati, QpBackend::ActiveSet, &o);
}

/// A run of 50 failing steps: after `reinitialize_after` (5) consecutive
/// fallbacks the plan restarts from the measurement, again every 5 while the
/// fault lasts, and tracking resumes when it clears.
#[test]
fn a_run_of_fallbacks_reinitializes_the_plan_and_tracking_resumes() {
    let o = run(Fault::Riccati, QpBackend::ActiveSet, window);
    assert_eq!(o.fallbacks, 50);
    assert_eq!(o.reinitializations, 10);
    recovered(Fault::Riccati, QpBackend::ActiveSet, &o);
}

#[test]
fn a_failed_clarabel_preparation_is_the_step_s_status() {
    let o = run(Fault::ClarabelPrepare, QpBackend::Clarabel, window);
    for (k, s) in o.statuses.iter().enumerate() {
        assert_eq!(*s != Status::Solved, window(k), "step {k}: {s:?}");
    }
    assert_eq!(o.fallbacks, 50);
    recovered(Fault::ClarabelPrepare, QpBackend::Clarabel, &o);
}

#[test]
fn bad_weights_published_to_a_running_controller() {
    // A non-finite set is refused by the controller's receiver and counted; the
    // weights in use stay, so nothing falls back; the good set published when
    // the fault clears is taken.
    let o = run(Fault::WeightsNan, QpBackend::ActiveSet, window);
    assert_eq!(o.fallbacks, 0);
    assert_eq!((o.weights_rejected, o.weights_applied), (1, 1));
    recovered(Fault::WeightsNan, QpBackend::ActiveSet, &o);
    // Finite weights a thousand times too large are taken (they are numbers);
    // the residual's outputs are huge, the commands stay in bounds, and the
    // good set published when the fault clears restores tracking.
    let o = run(Fault::WeightsHuge, QpBackend::ActiveSet, window);
    assert_eq!(o.weights_applied, 2, "the huge set and the good one");
    recovered(Fault::WeightsHuge, QpBackend::ActiveSet, &o);
}

/// A learner thread that panics mid-run: its ends of the channels go away with
/// it; the controller keeps stepping (its samples are dropped and counted once
/// the ring is full) and keeps the last weights it took.
#[test]
fn a_learner_that_panics_does_not_stop_the_controller() {
    let spec = codegen::Spec::parse(&std::fs::read_to_string(root().join("asv.toml")).unwrap(), "asv.toml").unwrap();
    let w = weights();
    let (mut publisher, receiver) = runtime::hot_swap::weights_channel(Paper::WEIGHTS_LEN);
    let (sender, mut samples) = runtime::hot_swap::sample_channel(6, 4, 32);
    let learner = std::thread::spawn(move || {
        let (mut x, mut u) = ([0.0; 6], [0.0; 4]);
        let mut seen = 0;
        loop {
            if samples.recv(&mut x, &mut u).is_some() {
                seen += 1;
                if seen == 50 {
                    let _ = publisher.publish(&vec![0.0; Paper::WEIGHTS_LEN]);
                    panic!("the learner fails (injected)");
                }
            } else {
                std::thread::sleep(std::time::Duration::from_micros(100));
            }
        }
    });
    let mut c = closed_loop::Generated::<Paper>::new(Settings::for_model::<Paper>(), "asv".into()).unwrap();
    closed_loop::PredictionModel::set_weights(&mut c, &w, "paper").unwrap();
    closed_loop::Learning::attach_learner(&mut c, runtime::LearnerLink { samples: sender, weights: receiver }).unwrap();
    let mut scenario = sim::scenario::Scenario::paper();
    scenario.simulation.duration = 40.0;
    let mut pause = |_: usize, _: &[f64], _: &[f64], _: &[f64], _: &dyn closed_loop::Controller| {
        std::thread::sleep(std::time::Duration::from_micros(200));
        Ok(())
    };
    let run = closed_loop::run(
        &spec,
        &scenario,
        &mut c,
        closed_loop::RunOptions { on_step: Some(&mut pause), ..Default::default() },
    )
    .unwrap();
    assert!(learner.join().is_err(), "the learner thread panicked");
    let link = run.link.unwrap();
    assert_eq!(run.t.len(), 400);
    assert_eq!(link.samples_sent + link.samples_dropped, 400);
    assert!(link.samples_dropped > 0, "{link:?}");
    assert!(run.commands.iter().all(|f| f.is_finite() && f.abs() <= 6.0));
    assert!(run.metrics.mean_distance_error.is_finite());
}
