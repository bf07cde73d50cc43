//! The step-locked online learner: it learns a residual it has not seen, and its
//! guard rails roll back updates that make the recent error worse than nominal.

use learn::online::{OnlineConfig, OnlineLearner};
use rand::{Rng, SeedableRng};
use runtime::{ResidualLayout, WeightsFile};

fn start() -> WeightsFile {
    let layout = ResidualLayout {
        features: vec!["u".into(), "f1".into()],
        history: 3,
        dt: 0.1,
        hidden: vec![16, 16],
        outputs: vec!["surge".into(), "yaw".into()],
    };
    let mut w = WeightsFile::zeros(layout.clone());
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    w.layers = learn::train::init_layers(&layout.sizes(), &mut rng);
    // A network that predicts nothing useful yet: its output layer is zero.
    let last = w.layers.last_mut().unwrap();
    last.w.iter_mut().for_each(|v| *v = 0.0);
    w
}

/// The residual the vessel "has": a smooth function of the window.
fn truth(h: &[f64]) -> [f64; 2] {
    [0.4 * (h[0] + 0.5 * h[3]).tanh() + 0.1, -0.3 * h[1] * h[2].cos()]
}

fn run(cfg: OnlineConfig, steps: usize) -> (OnlineLearner, f64, f64) {
    let w = start();
    let mut learner = OnlineLearner::new(&w, cfg).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    for _ in 0..steps {
        let h: Vec<f64> = (0..8).map(|_| rng.random_range(-1.0..1.0)).collect();
        learner.push(&h, &truth(&h));
        learner.step();
    }
    // Fresh pairs, never pushed: the learned net against the truth.
    let now = learner.weights();
    let (mut err, mut nominal) = (0.0, 0.0);
    for _ in 0..500 {
        let h: Vec<f64> = (0..8).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (y, t) = (now.forward(&h), truth(&h));
        for o in 0..2 {
            err += (y[o] - t[o]).powi(2);
            nominal += t[o].powi(2);
        }
    }
    (learner, err, nominal)
}

#[test]
fn it_learns_a_residual_it_has_not_seen() {
    let cfg = OnlineConfig { lr: 3e-3, buffer: 500, warmup: 32, ..Default::default() };
    let (learner, err, nominal) = run(cfg, 1500);
    assert!(err < 0.1 * nominal, "error {err} against nominal {nominal}");
    let s = learner.stats();
    assert_eq!(s.pairs, 1500);
    assert!(s.updates > 1000, "{s:?}");
}

#[test]
fn diverging_updates_are_rolled_back() {
    let cfg = OnlineConfig { lr: 5.0, buffer: 500, warmup: 32, ..Default::default() };
    let (learner, err, nominal) = run(cfg, 300);
    let s = learner.stats();
    assert!(s.rollbacks > 0, "{s:?}");
    assert!(err.is_finite());
    // Every kept update beat nominal or the weights before it on recent data;
    // on fresh data it stays within a small factor of it.
    assert!(err < 3.0 * nominal, "error {err} against nominal {nominal}");
}

#[test]
fn bad_pairs_are_ignored() {
    let mut learner = OnlineLearner::new(&start(), OnlineConfig::default()).unwrap();
    learner.push(&[f64::NAN; 8], &[0.0, 0.0]);
    learner.push(&[0.0; 7], &[0.0, 0.0]);
    assert_eq!(learner.stats().pairs, 0);
    assert!(OnlineLearner::new(&start(), OnlineConfig { lr: 0.0, ..Default::default() }).is_err());
}
