//! The guard rails and the held-out pairs, checked against the learner's internals.

use super::*;
use rand::{Rng, SeedableRng};
use runtime::ResidualLayout;

/// A small network of 8 inputs (the features `u` and `f1` over 4 samples) and
/// two outputs, drawn at random (its output layer too).
fn start() -> WeightsFile {
    let layout = ResidualLayout {
        features: vec!["u".into(), "f1".into()],
        history: 3,
        dt: 0.1,
        hidden: vec![16, 16],
        outputs: vec!["surge".into(), "yaw".into()],
        newest: vec!["u".into(), "f1".into()],
    };
    let mut w = WeightsFile::zeros(layout.clone());
    w.layers = crate::train::init_layers(&layout.sizes(), &mut rand::rngs::StdRng::seed_from_u64(4));
    w
}

/// The residual the "vessel" has: a smooth function of the window.
fn truth(h: &[f64]) -> [f64; 2] {
    [0.4 * (h[0] + 0.5 * h[3]).tanh() + 0.1, -0.3 * h[1] * h[2].cos()]
}

fn window(rng: &mut impl Rng) -> Vec<f64> {
    (0..8).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn bits(layers: &[Layer]) -> Vec<u64> {
    layers.iter().flat_map(|l| l.w.iter().chain(&l.b)).map(|v| v.to_bits()).collect()
}

/// A learning rate of 1000 for one step: the guard rails roll it back, and
/// the weights and Adam's moments and step count are what they were before,
/// bit for bit. The same step with the rails off shows it was harmful.
#[test]
fn a_harmful_update_is_rolled_back_with_adams_moments_bit_for_bit() {
    let cfg = OnlineConfig { lr: 1e-3, buffer: 300, warmup: 32, ..OnlineConfig::adam() };
    let mut learner = OnlineLearner::new(&start(), cfg).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    for _ in 0..200 {
        let h = window(&mut rng);
        learner.push(&h, &truth(&h));
        learner.step();
    }
    let s = learner.stats();
    assert!(s.updates > 100, "{s:?}");
    let (m, v, t) = learner.adam_state().unwrap();
    let before = (bits(m), bits(v), t, bits(&learner.layers));
    assert!(t > 100 && before.0.iter().any(|&b| b != 0), "Adam has moments to restore");
    let h = window(&mut rng);
    learner.push(&h, &truth(&h));
    learner.cfg.lr = 1e3;
    assert!(!learner.step(), "the harmful step was kept");
    assert_eq!(learner.stats().rollbacks, s.rollbacks + 1);
    let (m, v, t) = learner.adam_state().unwrap();
    assert_eq!((bits(m), bits(v), t, bits(&learner.layers)), before);
    // The same step kept: the guard window's error jumps far above the pretrained net's.
    learner.cfg.guard_rails = false;
    assert!(learner.step());
    assert_eq!(learner.adam_state().unwrap().2, before.2 + 1);
    let e = learner.guard_errors().unwrap();
    assert!(e.weights > 10.0 * e.pretrained.max(e.nominal), "{e:?}");
}

/// Every 4th pair held out with wildly wrong targets (the truth + 5): no
/// minibatch ever holds one (the batch's targets are checked after every
/// step), the network learns the truth on the held-out inputs rather than the
/// poison, and the guard's window is exactly the newest `guard_window`
/// held-out pairs (its nominal error recomputed here from what was pushed).
#[test]
fn held_out_pairs_are_never_trained_on_and_are_what_the_guard_judges() {
    let cfg = OnlineConfig {
        lr: 3e-3,
        buffer: 500,
        warmup: 32,
        guard_window: 50,
        guard_rails: false,
        ..OnlineConfig::adam()
    };
    let w0 = start();
    let mut learner = OnlineLearner::new(&w0, cfg).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(12);
    let mut held = Vec::new();
    for k in 1..=1600 {
        let h = window(&mut rng);
        let t = truth(&h);
        if k % 4 == 0 {
            let poison = [t[0] + 5.0, t[1] + 5.0];
            learner.push(&h, &poison);
            held.push((h, t, poison));
        } else {
            learner.push(&h, &t);
        }
        learner.step();
        let b = learner.cfg.batch;
        let adam = learner.update.adam().unwrap();
        assert!(adam.batch_targets[..2 * b].iter().all(|v| v.abs() < 1.0), "a held-out pair was drawn at pair {k}");
    }
    assert_eq!(learner.pool_len(Pool::HeldOut), 50);
    assert_eq!(learner.pool_len(Pool::Training), 500);
    assert!(learner.stats().updates > 1000);
    // On the held-out inputs the net learned the truth, not the poison.
    let now = learner.weights();
    let (mut to_truth, mut to_poison, mut start_truth) = (0.0, 0.0, 0.0);
    for (h, t, p) in &held {
        let (y, y0) = (now.forward(h), w0.forward(h));
        for o in 0..2 {
            to_truth += (y[o] - t[o]).powi(2);
            to_poison += (y[o] - p[o]).powi(2);
            start_truth += (y0[o] - t[o]).powi(2);
        }
    }
    assert!(to_truth < 0.1 * start_truth, "{to_truth} against {start_truth} at the start");
    assert!(to_poison > 100.0 * to_truth, "{to_poison} against {to_truth}");
    // The guard sees the newest 50 held-out (poisoned) pairs.
    let want: f64 = held[held.len() - 50..].iter().map(|(_, _, p)| p[0] * p[0] + p[1] * p[1]).sum::<f64>() / 100.0;
    let e = learner.guard_errors().unwrap();
    assert_eq!(e.pairs, 50);
    assert!((e.nominal - want).abs() <= 1e-12 * want, "{} against {want}", e.nominal);
    let (h, eps, _) = learner.pair(Pool::HeldOut, 0).unwrap();
    let last = held.last().unwrap();
    assert!(h.iter().zip(&last.0).all(|(a, b)| (a - b).abs() < 1e-15));
    assert!((eps[0] - last.2[0]).abs() < 1e-15 && (eps[1] - last.2[1]).abs() < 1e-15);
}

/// Held-out targets the pretrained net predicts exactly, training targets
/// 0.1 above them on the first output: every Adam update moves towards the
/// offset, so on the held-out pairs it is worse than the pretrained net,
/// though better than the nominal model (which the rule before compared
/// with). All are rolled back and the weights stay the pretrained ones bit
/// for bit; with the rails off the same updates are kept.
#[test]
fn an_update_worse_than_the_pretrained_net_is_rolled_back_even_when_better_than_nominal() {
    let w0 = start();
    let cfg = OnlineConfig { lr: 1e-3, buffer: 300, warmup: 32, ..OnlineConfig::adam() };
    let run = |cfg: OnlineConfig| {
        let mut learner = OnlineLearner::new(&w0, cfg).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        for k in 1..=400 {
            let h = window(&mut rng);
            let mut t = w0.forward(&h);
            if k % 4 != 0 {
                t[0] += 0.1;
            }
            learner.push(&h, &t);
            learner.step();
        }
        learner
    };
    let mut guarded = run(cfg.clone());
    let s = guarded.stats();
    assert_eq!((s.updates, s.rollbacks), (0, 400 - 31), "{s:?}");
    assert_eq!(bits(&guarded.layers), bits(&w0.layers));
    let e = guarded.guard_errors().unwrap();
    assert!(e.pretrained < 1e-25 && e.nominal > 0.01, "{e:?}");
    let mut free = run(OnlineConfig { guard_rails: false, ..cfg });
    assert_eq!(free.stats().updates, 400 - 31);
    let e = free.guard_errors().unwrap();
    assert!(e.weights < 0.5 * e.nominal && e.weights > 1e-4, "{e:?}");
}

/// A pretrained net far off (its output bias 1 too high): every update is
/// worse than the nominal model at first, but the ones that improve on the
/// weights they replace are kept, so the learner climbs out.
#[test]
fn a_start_worse_than_both_references_can_still_improve() {
    let mut w0 = start();
    w0.layers[2].b.iter_mut().for_each(|b| *b += 1.0);
    let cfg = OnlineConfig { lr: 3e-3, buffer: 300, warmup: 32, ..OnlineConfig::adam() };
    let mut learner = OnlineLearner::new(&w0, cfg).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(6);
    for _ in 0..600 {
        let h = window(&mut rng);
        learner.push(&h, &truth(&h));
        learner.step();
    }
    let e = learner.guard_errors().unwrap();
    assert!(learner.stats().updates > 300, "{:?}", learner.stats());
    assert!(e.pretrained > 0.5 && e.pretrained > 5.0 * e.nominal, "{e:?}");
    assert!(e.weights < 0.05 * e.pretrained, "{e:?}");
}

/// Adam on all layers keeps a masked input masked: with the newest `u`'s column
/// of the first layer zero (a net for `[residual] newest = ["f1"]`), every update
/// leaves that column zero while the others learn, so what the learner publishes
/// still fits the structure ([`WeightsFile::check`] would refuse it otherwise).
#[test]
fn updates_keep_a_masked_column_zero() {
    let mut w = start();
    let first = &mut w.layers[0];
    let n_in = first.n_in;
    for o in 0..first.n_out {
        first.w[o * n_in] = 0.0;
    }
    let structured = ResidualLayout { newest: vec!["f1".into()], ..w.layout.clone() };
    w.check(&structured, "start").unwrap();
    let cfg = OnlineConfig { lr: 3e-3, buffer: 300, warmup: 32, guard_rails: false, ..OnlineConfig::adam() };
    let mut learner = OnlineLearner::new(&w, cfg).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for _ in 0..200 {
        let h = window(&mut rng);
        learner.push(&h, &truth(&h));
        learner.step();
    }
    assert!(learner.stats().updates > 100, "{:?}", learner.stats());
    let (before, after) = (&w.layers[0], &learner.layers[0]);
    assert!((0..after.n_out).all(|o| after.w[o * n_in] == 0.0), "a masked column learned");
    assert!((0..after.n_out).any(|o| after.w[o * n_in + 1] != before.w[o * n_in + 1]), "nothing learned");
    let mut published = w.clone();
    published.layers = learner.layers.clone();
    published.check(&structured, "published").unwrap();
}
