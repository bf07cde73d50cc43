//! `TrainConfig::input_noise` against the analytic case it reduces to.
//!
//! A target that is a linear function of one window feature, `y = a u_{k-1}`,
//! with `u_{k-1} ~ N(0, s^2)`: trained on clean inputs the net's gain on
//! `u_{k-1}` is `a`. With noise `N(0, sigma^2)` added to that feature, the least
//! squares gain is the attenuated one, `a s^2 / (s^2 + sigma^2)` (errors in
//! variables). The slope, signal level and noise are drawn at random.

use learn::{train, Dataset, InvalidSetting, TrainConfig, TrainError};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use runtime::weights::ResidualLayout;
use std::collections::BTreeMap;

fn layout() -> ResidualLayout {
    ResidualLayout {
        features: vec!["u".into(), "f1".into()],
        history: 1,
        dt: 0.1,
        hidden: vec![8],
        outputs: vec!["surge".into()],
        newest: vec!["u".into(), "f1".into()],
    }
}

/// `n` pairs of `[u_own, f1_own, u_{k-1}, f1_{k-1}]` with target `a u_{k-1}`,
/// from `groups` recordings (so the validation split has whole ones).
fn linear_dataset(a: f64, s: f64, n: usize, rng: &mut impl Rng) -> Dataset {
    let mut ds = Dataset::new(layout());
    let groups = 10;
    ds.sources = (0..groups).map(|g| format!("run_{g}")).collect();
    for i in 0..n {
        let h: Vec<f64> = (0..4)
            .map(|j| {
                let w: f64 = StandardNormal.sample(rng);
                if j % 2 == 0 {
                    s * w
                } else {
                    2.0 * w
                }
            })
            .collect();
        ds.targets.push(a * h[2]);
        ds.inputs.extend_from_slice(&h);
        ds.groups.push(i % groups);
    }
    ds
}

/// The least-squares slope of the trained net's output on `u_{k-1}` over clean inputs.
fn fitted_gain(file: &runtime::WeightsFile, s: f64, rng: &mut impl Rng) -> f64 {
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for _ in 0..2000 {
        let mut h = [0.0; 4];
        for (j, v) in h.iter_mut().enumerate() {
            let w: f64 = StandardNormal.sample(rng);
            *v = if j % 2 == 0 { s * w } else { 2.0 * w };
        }
        let y = file.forward(&h)[0];
        sxy += y * h[2];
        sxx += h[2] * h[2];
    }
    sxy / sxx
}

fn trained_gain(ds: &Dataset, noise: Option<f64>, s: f64, rng: &mut impl Rng) -> f64 {
    let mut cfg = TrainConfig { epochs: 12, lr_start: 3e-3, lr_end: 3e-4, ..TrainConfig::default() };
    if let Some(sigma) = noise {
        cfg.input_noise = BTreeMap::from([("u".to_string(), sigma)]);
    }
    let (file, _) = train(ds, &cfg, &BTreeMap::new(), &mut |_| {}).expect("trains");
    if let Some(sigma) = noise {
        assert_eq!(file.extra.get("train_input_noise").map(String::as_str), Some(&*format!("{{\"u\":{sigma}}}")));
    }
    fitted_gain(&file, s, rng)
}

#[test]
fn input_noise_attenuates_the_learned_gain_as_errors_in_variables_predict() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x1a9e);
    for _ in 0..2 {
        let a: f64 = rng.random_range(1.0..5.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let s: f64 = rng.random_range(0.01..0.05);
        let sigma: f64 = s * rng.random_range(0.6..1.5);
        let ds = linear_dataset(a, s, 6000, &mut rng);
        let clean = trained_gain(&ds, None, s, &mut rng);
        let noisy = trained_gain(&ds, Some(sigma), s, &mut rng);
        let expected = a * s * s / (s * s + sigma * sigma);
        assert!((clean - a).abs() < 0.05 * a.abs(), "clean gain {clean}, slope {a}");
        assert!(
            (noisy - expected).abs() < 0.08 * a.abs(),
            "gain with noise {sigma} on a signal of {s}: {noisy}, expected {expected} (slope {a})"
        );
    }
}

#[test]
fn input_noise_names_a_feature_and_a_standard_deviation() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let ds = linear_dataset(1.0, 0.02, 200, &mut rng);
    let run = |name: &str, sigma: f64| {
        let cfg = TrainConfig {
            epochs: 1,
            input_noise: BTreeMap::from([(name.to_string(), sigma)]),
            ..TrainConfig::default()
        };
        match train(&ds, &cfg, &BTreeMap::new(), &mut |_| {}) {
            Ok(_) => None,
            Err(TrainError::Setting(InvalidSetting { key, message })) => Some((key, message)),
            Err(e) => panic!("not a setting error: {e}"),
        }
    };
    let (key, unknown) = run("w", 0.01).expect("refused");
    assert_eq!(key, ["input_noise", "w"]);
    assert!(unknown.contains("input_noise.w") && unknown.contains("u, f1"), "{unknown}");
    for bad in [-0.01, f64::NAN, f64::INFINITY] {
        let (key, e) = run("u", bad).expect("refused");
        assert_eq!(key, ["input_noise", "u"]);
        assert!(e.contains("input_noise.u") && e.contains("standard deviation"), "{e}");
    }
    assert_eq!(run("u", 0.0), None);
}
