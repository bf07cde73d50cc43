//! Online learning (Algorithm 1) in the closed loop, in both modes: the
//! step-locked mode reproduces bit for bit; it learns from exactly the pairs of
//! eq. 17 and 19 of its run (rebuilt here with an independent RK4) and what it
//! learned predicts the run's later residual better than the pretrained
//! weights; the deployment mode learns on a real thread from as many pairs; a
//! learner that falls behind drops and counts samples and the control loop goes on.

use closed_loop::online::{Deployed, Online};
use closed_loop::{Controller, Generated, Learning, PredictionModel, Run};
use learn::online::{OnlineConfig, Pool};
use runtime::{Settings, WeightsFile};
use sim::scenario::Scenario;
use std::path::PathBuf;

use crate::common;

use crate::models::Paper;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn setup() -> (codegen::Spec, WeightsFile, Scenario) {
    let text = std::fs::read_to_string(root().join("asv.toml")).unwrap();
    let spec = codegen::Spec::parse(&text, "asv.toml").unwrap();
    let weights = WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap();
    // Beyond the pretraining data, so that there is something to learn.
    let mut sc = Scenario::load(&root().join("scenarios/current_doubles.toml")).unwrap();
    sc.simulation.duration = 40.0;
    sc.simulation.seed = 7;
    (spec, weights, sc)
}

fn pretrained(weights: &WeightsFile) -> Box<dyn Controller> {
    let mut c = Generated::<Paper>::new(Settings::for_model::<Paper>(), "asv".into()).unwrap();
    c.set_weights(weights, "paper.safetensors").unwrap();
    Box::new(c)
}

/// The shipped default (the world-frame output bias).
fn cfg() -> OnlineConfig {
    OnlineConfig::default()
}

#[test]
fn step_locked_learning_reproduces_bit_for_bit_and_changes_the_run() {
    let (spec, weights, sc) = setup();
    let run = |learning: bool| -> (Run, Option<closed_loop::online::OnlineReport>) {
        let mut c: Box<dyn Controller> = if learning {
            Box::new(Online::new(pretrained(&weights), &spec, &weights, cfg()).unwrap())
        } else {
            pretrained(&weights)
        };
        let r = closed_loop::run(&spec, &sc, c.as_mut(), Default::default()).unwrap();
        (r, c.finish_learning())
    };
    let (a, ra) = run(true);
    let (b, rb) = run(true);
    let (off, none) = run(false);
    assert_eq!(a.states, b.states);
    assert_eq!(a.commands, b.commands);
    let (ra, rb) = (ra.unwrap(), rb.unwrap());
    assert_eq!(ra.learner, rb.learner);
    assert!(none.is_none());
    // The learner really learned: its updates changed what the controller did.
    assert!(ra.learner.updates > 100, "{:?}", ra.learner);
    assert_ne!(a.commands, off.commands);
}

/// A step-locked controller that keeps the learner's weights after `at` steps.
struct Snapshot {
    inner: Online,
    at: usize,
    steps: usize,
    weights: Option<WeightsFile>,
}

impl Controller for Snapshot {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), closed_loop::Error> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), closed_loop::Error> {
        self.inner.step(x_ref, u_ref, x_hat, f)
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        self.inner.applied(x_hat, f);
        self.steps += 1;
        if self.steps == self.at {
            self.weights = Some(self.inner.learner().weights());
        }
    }
    fn status(&self) -> closed_loop::Status {
        self.inner.status()
    }
    fn learning(&mut self) -> Option<&mut dyn Learning> {
        self.inner.learning()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
}

/// The pair of eq. 17 and 19 for step `k` of a run, built here from what the
/// controller measured and applied: the window `h_k` (the features u, v, r,
/// f1-f4 of step k, then of the `history` steps before, newest first), the
/// residual acceleration `eps_k = (v_{k+1} - v_pred) / dt` with `v_pred` from an
/// RK4 step of the hand-written Table I model (`common::Vessel`), and the
/// heading at step k.
fn independent_pair(samples: &[sim::recording::Sample], k: usize, history: usize) -> (Vec<f64>, [f64; 3], f64) {
    let model = common::Vessel::paper_model();
    let mut h = Vec::new();
    for j in (k - history..=k).rev() {
        let (q, f) = (samples[j].q, &samples[j].f);
        h.extend_from_slice(&[q[3], q[4], q[5], f[0], f[1], f[2], f[3]]);
    }
    let (q, f) = (samples[k].q, &samples[k].f);
    let pred = model.rk4(&q, &f, &[], None);
    let next = samples[k + 1].q;
    let eps = std::array::from_fn(|i| (next[3 + i] - pred[3 + i]) / model.dt);
    (h, eps, q[2])
}

/// The mean of `w`'s error on the pairs, per output (the part a bias can
/// remove), and the mean squared error over pairs and outputs.
fn errors(w: &WeightsFile, pairs: &[(Vec<f64>, [f64; 3], f64)]) -> ([f64; 3], f64) {
    let (mut mean, mut sq) = ([0.0; 3], 0.0);
    for (h, eps, _) in pairs {
        let y = w.forward(h);
        for o in 0..3 {
            mean[o] += (eps[o] - y[o]) / pairs.len() as f64;
            sq += (eps[o] - y[o]).powi(2) / (3 * pairs.len()) as f64;
        }
    }
    (mean, sq)
}

/// The step-locked learner learns from exactly the pairs of eq. 17 and 19 of
/// its own run, every 4th held out (checked against the pairs rebuilt from the
/// run's recording with an independent RK4 of the Table I model); the weights
/// it had learned after 30 s leave less than 0.6x the pretrained weights' mean
/// error on the residual of the 10 s after (pairs they never saw, rebuilt the
/// same way); and the learner thread, fed
/// the same samples, learns from as many pairs and its weights reach the
/// controller.
#[test]
fn the_learner_thread_learns_from_the_step_locked_pairs_and_its_weights_reach_the_controller() {
    let (spec, weights, sc) = setup();
    let steps = (sc.simulation.duration / sc.simulation.dt).round() as u64;
    let inner = Online::new(pretrained(&weights), &spec, &weights, cfg()).unwrap();
    let mut locked = Snapshot { inner, at: 300, steps: 0, weights: None };
    let run = closed_loop::run(&spec, &sc, &mut locked, Default::default()).unwrap();
    let samples = &run.recording.samples;
    let (history, every) = (weights.layout.history, cfg().holdout_every);
    assert_eq!(weights.layout.features, ["u", "v", "r", "f1", "f2", "f3", "f4"]);
    let learner = locked.inner.learner();
    // The newest pair is that of the second-to-last step; pair p (counted from
    // the first, 0-based) is held out when p + 1 is a multiple of `every`.
    let total = learner.stats().pairs as usize;
    let first = samples.len() - 1 - total;
    let (mut index, mut checked, mut worst) = ([0, 0], [0, 0], [0.0f64; 2]);
    for p in (0..total).rev() {
        let k = first + p;
        let (pool, at) = if (p + 1) % every == 0 { (Pool::HeldOut, 1) } else { (Pool::Training, 0) };
        let Some((h, eps, psi)) = learner.pair(pool, index[at]) else { continue };
        index[at] += 1;
        if k < history {
            continue; // its window reaches back before the run's first sample
        }
        let (h_want, eps_want, psi_want) = independent_pair(samples, k, history);
        assert_eq!(psi, psi_want, "pair {p} (step {k}): heading");
        for (a, b) in h.iter().zip(&h_want) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "pair {p} (step {k}): window {a} against {b}");
        }
        for (a, b) in eps.iter().zip(&eps_want) {
            worst[at] = worst[at].max((a - b).abs());
            assert!((a - b).abs() < 1e-9, "pair {p} (step {k}): eps {a} against {b} (eq. 19)");
        }
        checked[at] += 1;
    }
    eprintln!("checked {checked:?} (training, held out) pairs against eq. 19; worst eps difference {worst:?}");
    eprintln!("{total} pairs, the first of step {first}; pools hold {index:?}");
    assert_eq!(learner.pool_len(Pool::HeldOut), cfg().guard_window.min(total / every));
    assert!(checked[0] > 250 && checked[1] >= 90, "{checked:?}");
    // The residual of the last 10 s, which the weights of 30 s had not seen.
    let later: Vec<_> = (locked.at..samples.len() - 1).map(|k| independent_pair(samples, k, history)).collect();
    let (learned, before) = (errors(locked.weights.as_ref().unwrap(), &later), errors(&weights, &later));
    let norm = |m: [f64; 3]| m.iter().map(|v| v * v).sum::<f64>().sqrt();
    eprintln!(
        "later residual: mean error {:?} (norm {:.4}) learned, {:?} (norm {:.4}) pretrained; mean squared {:.5} and {:.5}",
        learned.0,
        norm(learned.0),
        before.0,
        norm(before.0),
        learned.1,
        before.1
    );
    // Measured 0.45x. The default method moves only the output bias, so the mean
    // squared error changes by exactly the squared mean's change (the wave-band
    // residual, most of it, is the pretrained net's business).
    assert!(norm(learned.0) < 0.6 * norm(before.0), "{learned:?} against pretrained {before:?}");
    let locked = locked.learning().unwrap().finish_learning().unwrap().learner;

    let mut deployed = Deployed::new(pretrained(&weights), &spec, &weights, cfg(), 200).unwrap();
    // A short pause per step, as a paced loop has, so the learner thread runs
    // during the loop even when the test harness loads every core.
    let mut pause = |_: usize, _: &[f64], _: &[f64], _: &[f64], _: &dyn Controller| {
        std::thread::sleep(std::time::Duration::from_micros(300));
        Ok(())
    };
    let options = closed_loop::RunOptions { on_step: Some(&mut pause), ..Default::default() };
    let run = closed_loop::run(&spec, &sc, &mut deployed, options).unwrap();
    let report = deployed.finish_learning().unwrap();
    let (thread, link) = (report.thread.expect("the learner thread did not panic"), report.link.unwrap());
    eprintln!("thread {thread:?}\nlink {link:?}\nstep-locked {locked:?}");
    // Every sample is accounted for, on both sides.
    assert_eq!(link.samples_sent + link.samples_dropped, steps);
    assert_eq!(thread.samples, link.samples_sent);
    assert!(thread.gaps <= link.samples_dropped);
    // Weights were published and applied at later steps; none refused.
    assert!(thread.published > 0 && link.weights_applied > 0, "{thread:?} {link:?}");
    assert!(link.weights_applied <= thread.published);
    assert_eq!(link.weights_rejected, 0);
    assert_eq!(run.link, Some(link));
    if link.samples_dropped == 0 {
        // Same stream, same pairs: the thread saw what the step-locked loop saw.
        assert_eq!(thread.learner.pairs, locked.pairs);
    }
}

#[test]
fn a_learner_that_falls_behind_drops_samples_and_the_loop_goes_on() {
    let (spec, weights, mut sc) = setup();
    sc.simulation.duration = 30.0;
    // 400 Adam steps per pair: far slower than the control loop; a ring of 4.
    let slow = OnlineConfig { steps_per_tick: 400, warmup: 32, ..OnlineConfig::adam() };
    let mut deployed = Deployed::new(pretrained(&weights), &spec, &weights, slow, 4).unwrap();
    let run = closed_loop::run(&spec, &sc, &mut deployed, Default::default()).unwrap();
    let report = deployed.finish_learning().unwrap();
    let (thread, link) = (report.thread.unwrap(), report.link.unwrap());
    eprintln!("thread {thread:?}\nlink {link:?}; step median {:.0} us", run.step_time_median_us);
    assert_eq!(run.t.len(), 300);
    assert!(link.samples_dropped > 0, "{link:?}");
    assert_eq!(link.samples_sent + link.samples_dropped, 300);
    assert_eq!(thread.samples, link.samples_sent);
    // A run of drops is a gap only if a later sample arrives (here the ring may
    // stay full to the end); `gaps_restart_the_window` checks the restart itself.
    assert!(thread.gaps <= link.samples_dropped);
    assert!(run.metrics.mean_distance_error.is_finite());
}

/// Samples sent straight into a learner thread, with steps 40-44 missing: the
/// learner sees one gap and restarts its window there, so each side of the gap
/// gives the pairs a gap-free stream of its length gives, and no pair straddles it.
#[test]
fn gaps_restart_the_window() {
    let (spec, weights, _) = setup();
    let feed = |steps: &[u64]| {
        let (mut link, thread) = learn::deploy::spawn(&spec, &weights, cfg(), 200).unwrap();
        for &k in steps {
            let t = k as f64 * 0.1;
            let x = [t * 0.2, 0.01 * t, 0.1, 0.2, 0.01, 0.02 * t.sin()];
            assert!(link.samples.send(k, &x, &[1.0, 1.0, 0.5 * t.cos(), -0.5]));
        }
        thread.stop().unwrap()
    };
    let whole: Vec<u64> = (0..80).collect();
    let full = feed(&whole);
    assert_eq!(full.gaps, 0);
    // Pairs a gap-free stream of `len` samples gives: len minus the samples it takes
    // to fill the window.
    let fill = 80 - full.learner.pairs;
    let split: Vec<u64> = (0..40).chain(45..80).collect();
    let gapped = feed(&split);
    assert_eq!(gapped.gaps, 1);
    assert_eq!(gapped.samples, 75);
    assert_eq!(gapped.learner.pairs, (40 - fill) + (35 - fill));
}
