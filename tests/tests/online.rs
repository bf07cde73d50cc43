//! Online learning (Algorithm 1) in the closed loop, in both modes: the
//! step-locked mode reproduces bit for bit; the deployment mode learns on a real
//! thread from exactly the step-locked mode's pairs; a learner that falls behind
//! drops and counts samples and the control loop goes on.

use closed_loop::online::{Deployed, Online};
use closed_loop::{Controller, Generated, Run};
use learn::online::OnlineConfig;
use runtime::{Settings, WeightsFile};
use sim::scenario::Scenario;
use std::path::PathBuf;

runtime::generated_model!(Paper = asv, residual);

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

#[test]
fn the_learner_thread_learns_from_the_step_locked_pairs_and_its_weights_reach_the_controller() {
    let (spec, weights, sc) = setup();
    let steps = (sc.simulation.duration / sc.simulation.dt).round() as u64;
    let mut locked = Online::new(pretrained(&weights), &spec, &weights, cfg()).unwrap();
    closed_loop::run(&spec, &sc, &mut locked, Default::default()).unwrap();
    let locked = locked.finish_learning().unwrap().learner;

    let mut deployed = Deployed::new(pretrained(&weights), &spec, &weights, cfg(), 200).unwrap();
    // A short pause per step, as a paced loop has, so the learner thread runs
    // during the loop even when the test harness loads every core.
    let mut pause = |_: usize, _: &[f64; 6], _: &[f64], _: &[f64], _: &dyn Controller| {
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
