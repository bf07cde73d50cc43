//! The online learner's guard rails in the closed loop (the generated `asv`
//! model with the shipped weights, against the simulator of the paper's
//! scenario), against the truth of the run itself: the tracking error the
//! simulator measures, with the pretrained controller on the same scenario as
//! the reference.
//!
//! - Poisoned data: a surge-velocity sensor reading 0.05 m/s high, and a stuck
//!   thruster (thruster 2 delivers nothing whatever it is commanded). With Adam
//!   on the whole network at an aggressive learning rate (1e-2), learning
//!   without the rails makes the tracking visibly worse (measured 1.35x and
//!   2.08x the pretrained controller's distance error, seed 1); with them every
//!   update is judged worse than the pretrained net on the held-out pairs and
//!   rolled back, and the tracking is the pretrained controller's (1.00x).
//! - What the rails cannot see: at 1e-3, on clean data, the updates predict
//!   the held-out pairs better than the pretrained net and are kept, and the
//!   tracking is still worse (1.72x): the network learns closed-loop
//!   correlations (the README's online learning section), which a held-out
//!   prediction error does not reveal.
//! - A learner step allocates nothing of its own (only faer's matrix products
//!   do), rollbacks included, for every method.

use closed_loop::online::Online;
use closed_loop::{Controller, Generated, PredictionModel};
use learn::online::{GuardErrors, OnlineConfig, OnlineLearner, OnlineMethod, OnlineStats};
use rand::{Rng, SeedableRng};
use runtime::{Settings, WeightsFile};
use sim::scenario::Scenario;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

runtime::generated_model!(Paper = asv, residual);

struct Counting;

thread_local! {
    // Per thread, so the other tests' threads do not count.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn spec() -> codegen::Spec {
    let text = std::fs::read_to_string(root().join("asv.toml")).unwrap();
    codegen::Spec::parse(&text, "asv.toml").unwrap()
}

fn weights() -> WeightsFile {
    WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap()
}

fn pretrained(weights: &WeightsFile) -> Generated<Paper> {
    let mut c = Generated::<Paper>::new(Settings::for_model::<Paper>(), "asv".into()).unwrap();
    c.set_weights(weights, "paper.safetensors").unwrap();
    c
}

/// A controller behind a sensor with a constant offset: it (and so the
/// learner's pairs, through `applied`) sees the state plus `offset`.
struct Biased<C: Controller> {
    inner: C,
    offset: [f64; 6],
}

impl<C: Controller> Biased<C> {
    fn seen(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.offset).map(|(x, o)| x + o).collect()
    }
}

impl<C: Controller> Controller for Biased<C> {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), closed_loop::Error> {
        let q = self.seen(q0);
        self.inner.initialize(&q)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), closed_loop::Error> {
        let q = self.seen(x_hat);
        self.inner.step(x_ref, u_ref, &q, f)
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        let q = self.seen(x_hat);
        self.inner.applied(&q, f)
    }
    fn status(&self) -> closed_loop::Status {
        self.inner.status()
    }
    fn learning(&mut self) -> Option<&mut dyn closed_loop::Learning> {
        self.inner.learning()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
}

/// What one closed loop gave: the mean distance error, and with learning the
/// learner's counters and its guard errors at the end.
struct Outcome {
    distance: f64,
    learned: Option<(OnlineStats, Option<GuardErrors>)>,
}

fn run(sc: &Scenario, offset: [f64; 6], cfg: Option<OnlineConfig>) -> Outcome {
    let (spec, w) = (spec(), weights());
    match cfg {
        Some(cfg) => {
            let mut c = Biased { inner: Online::new(Box::new(pretrained(&w)), &spec, &w, cfg).unwrap(), offset };
            let r = closed_loop::run(&spec, sc, &mut c, Default::default()).unwrap();
            let learner = c.inner.learner_mut();
            Outcome {
                distance: r.metrics.mean_distance_error,
                learned: Some((learner.stats(), learner.guard_errors())),
            }
        }
        None => {
            let mut c = Biased { inner: pretrained(&w), offset };
            let r = closed_loop::run(&spec, sc, &mut c, Default::default()).unwrap();
            Outcome { distance: r.metrics.mean_distance_error, learned: None }
        }
    }
}

/// Algorithm 1 at learning rate `lr`.
fn adam(lr: f64) -> OnlineConfig {
    OnlineConfig { method: OnlineMethod::Adam, lr, ..OnlineConfig::default() }
}

/// Poisoned data with Adam at 1e-2: without the rails the tracking is at least
/// 1.2x the pretrained controller's; with them it stays within 1.05x (every
/// update is rolled back, so the run is the pretrained one: measured 1.00x; the
/// margin allows a few kept updates), and the rollbacks are counted.
fn guard_rails_hold_the_pretrained_controller(case: &str, sc: &Scenario, offset: [f64; 6]) {
    let reference = run(sc, offset, None).distance;
    let free = run(sc, offset, Some(OnlineConfig { guard_rails: false, ..adam(1e-2) }));
    let guarded = run(sc, offset, Some(adam(1e-2)));
    let (stats, errors) = guarded.learned.unwrap();
    let free_stats = free.learned.unwrap().0;
    eprintln!(
        "{case}: pretrained {reference:.4} m; without the rails {:.4} m ({:.2}x, {free_stats:?}); \
         with them {:.4} m ({:.2}x, {stats:?}, guard errors at the end {errors:?})",
        free.distance,
        free.distance / reference,
        guarded.distance,
        guarded.distance / reference
    );
    assert_eq!(free_stats.rollbacks, 0);
    assert!(free.distance > 1.2 * reference, "{case}: learning without the rails did not degrade the tracking");
    assert!(stats.rollbacks > 0, "{case}: {stats:?}");
    assert!(guarded.distance < 1.05 * reference, "{case}: {} against {reference}", guarded.distance);
}

#[test]
fn a_biased_surge_sensor_with_aggressive_adam_is_rolled_back() {
    let mut offset = [0.0; 6];
    offset[3] = 0.05;
    guard_rails_hold_the_pretrained_controller("surge sensor +0.05 m/s", &Scenario::paper(), offset);
}

#[test]
fn a_stuck_thruster_with_aggressive_adam_is_rolled_back() {
    let mut sc = Scenario::paper();
    sc.vessel.actuators.efficiency.set(1, 0.0, 4);
    guard_rails_hold_the_pretrained_controller("thruster 2 stuck", &sc, [0.0; 6]);
}

/// The limit of a prediction-error guard, pinned so that a change to it is
/// noticed: Adam at 1e-3 on the clean paper scenario predicts the held-out
/// pairs better than the pretrained net (so the rails keep nearly every
/// update), and yet the tracking is worse than the pretrained controller's
/// (measured 1.72x, seed 1).
#[test]
fn what_held_out_judging_cannot_see() {
    let sc = Scenario::paper();
    let reference = run(&sc, [0.0; 6], None).distance;
    let guarded = run(&sc, [0.0; 6], Some(adam(1e-3)));
    let (stats, errors) = guarded.learned.unwrap();
    let errors = errors.unwrap();
    eprintln!("pretrained {reference:.4} m; Adam at 1e-3 {:.4} m, {stats:?}, {errors:?}", guarded.distance);
    assert!(stats.updates > 9 * stats.rollbacks, "{stats:?}");
    assert!(errors.weights < errors.pretrained.min(errors.nominal), "{errors:?}");
    assert!(guarded.distance > 1.3 * reference, "{} against {reference}", guarded.distance);
}

/// Allocations this thread makes while running `f`.
fn count(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

/// Pushing a pair allocates nothing, and neither does a step: the network's
/// batched passes allocate nothing (measured here on their own), and each
/// step's count is that of its Adam passes and of one or two guard-window
/// forward passes (the previous weights' only when the rule needs them). So the
/// learner's own bookkeeping (rings, batch, the copies it rolls back to, Adam's
/// moments) allocates nothing, for every method, with updates kept and rolled
/// back (a learning rate of 0.05 makes many Adam updates fail), holding out
/// on and off.
#[test]
fn a_learner_step_allocates_only_in_its_matrix_products() {
    let w = weights();
    let (ni, no, sizes) = (w.layout.inputs(), w.layout.outputs.len(), w.layout.sizes());
    let cfg0 = OnlineConfig { lr: 5e-2, buffer: 400, ..OnlineConfig::default() };
    let (window, batch) = (cfg0.guard_window, cfg0.batch);
    // The passes' own allocations, on the same shapes.
    let mut s = learn::net::Scratch::new(&sizes, window);
    learn::net::forward(&w.layers, &mut s, window);
    let forward = count(|| learn::net::forward(&w.layers, &mut s, window));
    let mut s = learn::net::Scratch::new(&sizes, batch);
    let (mut g, t) = (learn::net::zero_grads(&w.layers), vec![0.0; no * batch]);
    learn::net::loss_and_grad(&w.layers, &mut s, batch, &t, &mut g, &[]);
    let adam = count(|| {
        learn::net::loss_and_grad(&w.layers, &mut s, batch, &t, &mut g, &[]);
    });
    eprintln!("a guard-window forward pass allocates {forward} times, an Adam pass {adam}");
    assert_eq!((forward, adam), (0, 0), "the batched passes allocate");
    let norm = w.normalization.clone().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let pairs: Vec<_> = (0..800)
        .map(|_| {
            // Windows as the pretraining data spread them, residuals near what the net predicts.
            let h: Vec<f64> =
                (0..ni).map(|j| norm.input_mean[j] + norm.input_std[j] * rng.random_range(-1.0..1.0)).collect();
            let y = w.forward(&h);
            let eps: Vec<f64> =
                (0..no).map(|o| y[o] + 0.1 * norm.output_scale[o] * rng.random_range(-1.0..1.0)).collect();
            (h, eps, rng.random_range(-3.0..3.0))
        })
        .collect();
    let (mut kept, mut rolled_back) = (0, 0);
    let methods = [OnlineMethod::Adam, OnlineMethod::AdamAndBias, OnlineMethod::OutputBias, OnlineMethod::LastLayerRls];
    for (method, holdout_every, lr) in methods.iter().flat_map(|&m| [(m, 4, 1e-5), (m, 0, 1e-5), (m, 4, 5e-2)]) {
        let cfg = OnlineConfig { method, holdout_every, lr, ..cfg0.clone() };
        let mut learner = OnlineLearner::new(&w, cfg).unwrap();
        // Until the guard window and the buffer are full (the window's passes then have their full size).
        for (h, eps, psi) in &pairs[..500] {
            learner.push_at(h, eps, *psi);
            learner.step();
        }
        let uses_adam = matches!(method, OnlineMethod::Adam | OnlineMethod::AdamAndBias);
        let passes = if uses_adam { adam } else { 0 };
        let allowed = [passes + forward, passes + 2 * forward];
        let before = learner.stats();
        for (k, (h, eps, psi)) in pairs[500..].iter().enumerate() {
            assert_eq!(count(|| learner.push_at(h, eps, *psi)), 0, "{method:?}: push {k}");
            let n = count(|| {
                learner.step();
            });
            assert!(allowed.contains(&n), "{method:?}, holdout_every {holdout_every}, step {k}: {n} allocations");
        }
        let s = learner.stats();
        eprintln!("{method:?}, holdout_every {holdout_every}, lr {lr:e}: {s:?}");
        assert_eq!(s.updates + s.rollbacks - before.updates - before.rollbacks, 300);
        if uses_adam {
            kept += s.updates - before.updates;
            rolled_back += s.rollbacks - before.rollbacks;
        }
    }
    assert!(kept > 0 && rolled_back > 0, "Adam: {kept} kept, {rolled_back} rolled back");
}
