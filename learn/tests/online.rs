//! The step-locked online learner: it learns a residual it has not seen, and its
//! guard rails roll back updates that make the recent error worse than nominal.

use learn::online::{OnlineConfig, OnlineConfigError, OnlineLearner};
use rand::{Rng, SeedableRng};
use runtime::{ResidualLayout, WeightsFile};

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
    let cfg = OnlineConfig { lr: 3e-3, buffer: 500, warmup: 32, ..OnlineConfig::adam() };
    let (learner, err, nominal) = run(cfg, 1500);
    assert!(err < 0.1 * nominal, "error {err} against nominal {nominal}");
    let s = learner.stats();
    assert_eq!(s.pairs, 1500);
    assert!(s.updates > 1000, "{s:?}");
}

#[test]
fn diverging_updates_are_rolled_back() {
    let cfg = OnlineConfig { lr: 5.0, buffer: 500, warmup: 32, ..OnlineConfig::adam() };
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
    let err = OnlineLearner::new(&start(), OnlineConfig { lr: 0.0, ..Default::default() }).err().unwrap();
    assert_eq!(err, OnlineConfigError::Invalid { key: "lr", value: 0.0, expected: "must be a positive number" });
    assert_eq!(err.to_string(), "online learning settings: lr must be a positive number, found 0");
    let err = OnlineLearner::check(&OnlineConfig { buffer: 8, batch: 16, ..Default::default() }).unwrap_err();
    assert!(matches!(err, OnlineConfigError::Invalid { key: "buffer", value: 8.0, .. }), "{err}");
}

/// The last hidden layer's activations of `w` at `h` (the features RLS fits on),
/// computed here from the layers directly.
fn last_hidden(w: &WeightsFile, h: &[f64]) -> Vec<f64> {
    let mut a = h.to_vec();
    for layer in &w.layers[..w.layers.len() - 1] {
        a = (0..layer.n_out)
            .map(|o| (layer.b[o] + (0..layer.n_in).map(|j| layer.w[o * layer.n_in + j] * a[j]).sum::<f64>()).tanh())
            .collect();
    }
    a
}

/// Without forgetting, recursive least squares from `P = prior I` is ridge
/// regression with penalty `1 / prior` towards the start: the learned output
/// layer equals that fit, solved here from the normal equations over the same
/// pairs (the ones from the warm-up on), and the hidden layers stay as they were.
#[test]
fn last_layer_rls_is_the_ridge_fit_of_the_pairs_it_saw() {
    use learn::online::OnlineMethod;
    let w0 = start();
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let cfg = OnlineConfig {
        method: OnlineMethod::LastLayerRls,
        forgetting: 1.0,
        prior: 10.0,
        buffer: 200,
        warmup: 32,
        ..Default::default()
    };
    let mut learner = OnlineLearner::new(&w0, cfg).unwrap();
    let m = 17; // 16 hidden features and the bias
    let (mut ata, mut atb) = (vec![0.0; m * m], vec![[0.0; 2]; m]);
    for k in 0..400 {
        let h: Vec<f64> = (0..8).map(|_| rng.random_range(-1.0..1.0)).collect();
        let t = truth(&h);
        learner.push(&h, &t);
        learner.step();
        if k >= 31 {
            let mut phi = last_hidden(&w0, &h);
            phi.push(1.0);
            for i in 0..m {
                for j in 0..m {
                    ata[i * m + j] += phi[i] * phi[j];
                }
                for o in 0..2 {
                    atb[i][o] += phi[i] * t[o];
                }
            }
        }
    }
    assert_eq!(learner.stats().rollbacks, 0);
    // (A'A + I / prior) theta = A'b + theta_0 / prior, where the start's output
    // weights are zero and its bias is theta_0's last row.
    for i in 0..m {
        ata[i * m + i] += 1.0 / 10.0;
    }
    for o in 0..2 {
        atb[16][o] += w0.layers[2].b[o] / 10.0;
    }
    let theta = solve(ata, atb, m);
    let now = learner.weights();
    assert_eq!(now.layers[..2], w0.layers[..2], "RLS moves only the output layer");
    let out = &now.layers[2];
    for o in 0..2 {
        for j in 0..16 {
            assert!(
                (out.w[o * 16 + j] - theta[j][o]).abs() < 1e-8,
                "w[{o}][{j}]: {} against {}",
                out.w[o * 16 + j],
                theta[j][o]
            );
        }
        assert!((out.b[o] - theta[16][o]).abs() < 1e-8);
    }
}

/// Gaussian elimination with partial pivoting for two right-hand sides.
fn solve(mut a: Vec<f64>, mut b: Vec<[f64; 2]>, m: usize) -> Vec<[f64; 2]> {
    for c in 0..m {
        let p = (c..m).max_by(|&i, &j| a[i * m + c].abs().total_cmp(&a[j * m + c].abs())).unwrap();
        for j in 0..m {
            a.swap(c * m + j, p * m + j);
        }
        b.swap(c, p);
        for r in c + 1..m {
            let f = a[r * m + c] / a[c * m + c];
            for j in c..m {
                a[r * m + j] -= f * a[c * m + j];
            }
            for o in 0..2 {
                b[r][o] -= f * b[c][o];
            }
        }
    }
    let mut x = vec![[0.0; 2]; m];
    for r in (0..m).rev() {
        for o in 0..2 {
            let s: f64 = (r + 1..m).map(|j| a[r * m + j] * x[j][o]).sum();
            x[r][o] = (b[r][o] - s) / a[r * m + r];
        }
    }
    x
}

/// A constant offset on top of what the network already predicts: the
/// output-bias method converges to it geometrically, at `forgetting` per pair.
#[test]
fn the_output_bias_follows_a_constant_offset_at_its_rate() {
    use learn::online::OnlineMethod;
    let w0 = start();
    let offset = [0.25, -0.4];
    let cfg = OnlineConfig { method: OnlineMethod::OutputBias, forgetting: 0.95, warmup: 32, ..Default::default() };
    let mut learner = OnlineLearner::new(&w0, cfg).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let steps = 200;
    for _ in 0..steps {
        let h: Vec<f64> = (0..8).map(|_| rng.random_range(-1.0..1.0)).collect();
        let y = w0.forward(&h);
        learner.push(&h, &[y[0] + offset[0], y[1] + offset[1]]);
        learner.step();
    }
    let (b0, b1) = (&w0.layers[2].b, &learner.weights().layers[2].b);
    // Learning starts at the warmup's 32nd pair; the gap left is 0.95^(steps - 31).
    let left = 0.95f64.powi(steps - 31);
    for o in 0..2 {
        let moved = b1[o] - b0[o];
        assert!((moved - offset[o]).abs() <= 1.01 * left * offset[o].abs() + 1e-12, "bias {o} moved {moved}");
    }
}

/// A force fixed in the world (a current's drag, a wave drift) seen from a
/// turning vessel: in the body frame it rotates with the heading. The
/// world-frame bias recovers the world vector, so the bias at any heading is
/// `R(psi)' w`; the body-frame bias only averages what it saw recently.
#[test]
fn the_world_frame_bias_recovers_a_force_fixed_in_the_world() {
    use learn::online::{BiasFrame, OnlineMethod};
    let layout = ResidualLayout {
        features: vec!["u".into()],
        history: 1,
        dt: 0.1,
        hidden: vec![4],
        outputs: vec!["surge".into(), "sway".into(), "yaw".into()],
        newest: vec!["u".into()],
    };
    let mut w0 = WeightsFile::zeros(layout.clone());
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    w0.layers = learn::train::init_layers(&layout.sizes(), &mut rng);
    let (w, yaw) = ([0.3, -0.2], 0.05);
    let run = |frame: BiasFrame| {
        let cfg =
            OnlineConfig { method: OnlineMethod::OutputBias, frame, forgetting: 0.9, warmup: 32, ..Default::default() };
        let mut learner = OnlineLearner::new(&w0, cfg).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut psi = 0.0;
        for _ in 0..400 {
            // The vessel turns steadily; what the network already predicts plus R(psi)' w.
            psi += 0.05;
            let h = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let y = w0.forward(&h);
            let (c, s) = (f64::cos(psi), f64::sin(psi));
            learner.push_at(&h, &[y[0] + c * w[0] + s * w[1], y[1] - s * w[0] + c * w[1], y[2] + yaw], psi);
            learner.step();
        }
        // The offset now in the output bias, at the last heading.
        let b = learner.weights().layers[1].b.clone();
        let (c, s) = (f64::cos(psi), f64::sin(psi));
        let truth = [c * w[0] + s * w[1], -s * w[0] + c * w[1], yaw];
        (0..3).map(|o| (b[o] - w0.layers[1].b[o] - truth[o]).abs()).fold(0.0, f64::max)
    };
    let (world, body) = (run(BiasFrame::World), run(BiasFrame::Body));
    assert!(world < 1e-9, "world-frame bias off by {world}");
    assert!(body > 0.05, "the body-frame bias lags the turning offset by only {body}");
}
