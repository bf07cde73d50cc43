//! The lock-free weight swap under stress: a publisher thread swaps thousands of
//! weight sets while the controller runs, and after every swap the controller's
//! model computes with exactly the set published under that version, never a mix
//! of two and never the previous one. The truth is the tests' own MLP and vessel
//! model (`common`, written by hand from the paper), evaluated with the weights
//! regenerated from the version number, not with anything read back from the
//! channel or the model.

mod common;

use rand::{Rng, SeedableRng};
use runtime::hot_swap::weights_channel;
use runtime::{Model, Rti, Settings};

runtime::generated_model!(Paper = asv, residual);

/// Set `version`: small random weights from a per-version seed, so that every
/// set differs in every number (and a mix of two is neither).
/// The first layer's columns of the newest sample's features that `asv.toml`'s
/// `[residual] newest` masks are zero, as in every set the model may run (a
/// learner keeps them zero; a weights file with them non-zero is refused).
fn set(version: u64, len: usize) -> Vec<f64> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(version);
    let mut flat: Vec<f64> = (0..len).map(|_| rng.random_range(-0.02..0.02)).collect();
    for row in flat[..asv::RESIDUAL_HIDDEN[0] * asv::RESIDUAL_INPUTS].chunks_exact_mut(asv::RESIDUAL_INPUTS) {
        for (c, w) in row[..asv::RESIDUAL_FEATURES].iter_mut().enumerate() {
            if !asv::RESIDUAL_NEWEST_COLUMNS.contains(&c) {
                *w = 0.0;
            }
        }
    }
    flat
}

/// The paper's residual (eq. 15-17) by hand: 161-64-64-3, per-sample features
/// `u, v, r, f1..f4`, outputs added to the rows of `u, v, r`, with `flat`.
fn reference_mlp(flat: Vec<f64>, history: &[Vec<f64>]) -> common::Mlp {
    common::Mlp {
        sizes: vec![7 * 23, 64, 64, 3],
        flat,
        history: history.to_vec(),
        features: vec![3, 4, 5, 6, 7, 8, 9],
        rows: vec![3, 4, 5],
    }
}

#[test]
fn after_every_swap_the_model_computes_with_exactly_the_new_set() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let len = Paper::WEIGHTS_LEN;
    let vessel = common::Vessel::paper_model();
    assert_eq!(len, reference_mlp(vec![], &[]).sizes.windows(2).map(|w| w[1] * (w[0] + 1)).sum::<usize>());
    let (mut tx, mut rx) = weights_channel(len);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // The publisher swaps as fast as it can until the controller is done.
    let publisher = std::thread::spawn(move || {
        let mut v = 0;
        while !flag.load(Ordering::Relaxed) {
            v += 1;
            assert_eq!(tx.publish(&set(v, len)).unwrap(), v);
        }
        v
    });
    let mut mpc = Rti::<Paper>::new(Settings::for_model::<Paper>()).unwrap();
    let q0 = [0.0, 0.0, 0.0, 0.5, 0.0, 0.0];
    mpc.initialize(&q0).unwrap();
    // A fixed measured past for the residual, so the probe below reads every input.
    let mut rng = common::rng(41);
    let history: Vec<Vec<f64>> = (0..22)
        .map(|_| {
            (0..7).map(|j| if j < 3 { rng.random_range(-0.5..0.5) } else { rng.random_range(-6.0..6.0) }).collect()
        })
        .collect();
    mpc.set_history(&history.concat()).unwrap();
    // The probe: one model step from a fixed state and input.
    let (q_probe, f_probe) = ([0.3, -0.2, 0.4, 0.6, -0.1, 0.2], [2.0, -1.0, 3.0, 0.5]);
    let probe = |mpc: &Rti<Paper>| {
        let mut next = [0.0; 6];
        mpc.model().rk4_step(&q_probe, &f_probe, &mut next).unwrap();
        next
    };
    let truth = |v: u64| vessel.rk4(&q_probe, &f_probe, &[], Some(&reference_mlp(set(v, len), &history)));
    // Before any swap the model runs its zero weights: the nominal hull.
    let zero = vessel.rk4(&q_probe, &f_probe, &[], None);
    assert!(probe(&mpc).iter().zip(&zero).all(|(a, b)| common::rel(*a, *b) < 1e-12));

    let (n, nx, nu) = (Paper::N, Paper::NX, Paper::NU);
    let x_ref: Vec<f64> = (0..=n).flat_map(|k| [0.05 * k as f64, 0.0, 0.0, 0.5, 0.0, 0.0]).collect();
    let u_ref = vec![0.5; n * nu];
    let (mut q, mut next) = (q0.to_vec(), vec![0.0; nx]);
    // The version in use and what the model must compute with it.
    let (mut last, mut expected) = (0, zero);
    let (mut taken, mut worst, mut smallest_change) = (0, 0.0f64, f64::INFINITY);
    // At least STEPS control steps and at least SWAPS swaps taken: how many
    // steps find a new set depends on how the machine schedules the publisher
    // (on a loaded 2-core machine 41 of 2500 did), so a busy machine runs more
    // steps rather than fewer swaps; MAX_STEPS bounds a publisher that never runs.
    const STEPS: usize = 2500;
    const SWAPS: usize = 100;
    const MAX_STEPS: usize = 200_000;
    let mut steps = 0;
    for step in 1..=MAX_STEPS {
        if step > STEPS && taken >= SWAPS {
            break;
        }
        steps = step;
        if let Some(set) = rx.poll() {
            assert!(set.version > last, "versions go forwards: {} after {last}", set.version);
            let v = set.version;
            mpc.set_weights(&set.flat).unwrap();
            let want = truth(v);
            // The swap changed what the model computes...
            let change = want.iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            smallest_change = smallest_change.min(change);
            (last, expected) = (v, want);
            taken += 1;
        }
        // ...and every step until the next swap computes with exactly that set.
        let got = probe(&mpc);
        for i in 0..6 {
            let e = common::rel(got[i], expected[i]);
            worst = worst.max(e);
            assert!(
                e < 1e-12,
                "step {step}, version {last}: q_next[{i}] = {}, the set's own MLP gives {}",
                got[i],
                expected[i]
            );
        }
        mpc.set_reference(&x_ref, &u_ref).unwrap();
        mpc.step(&q);
        assert!(mpc.input().iter().all(|f| f.is_finite()));
        mpc.model().rk4_step(&q, mpc.input(), &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    stop.store(true, Ordering::Relaxed);
    let published = publisher.join().unwrap();
    eprintln!(
        "{published} sets published, {taken} taken by {steps} control steps; model vs reference MLP within {worst:e}, \
         each swap moved the probe by at least {smallest_change:e}"
    );
    assert!(taken >= SWAPS, "only {taken} swaps taken in {steps} steps");
    // Each swap is visible: far above the agreement with the reference.
    assert!(smallest_change > 1e-6, "a swap moved the model step by only {smallest_change:e}");
}

/// A flat set that does not fit the structure (one masked first-layer column
/// not zero) is refused by the raw `Rti::set_weights` path too, with the
/// feature named, and the set in use is kept. The truth is the spec's own
/// column names and the shipped file's set, read back unchanged.
#[test]
fn a_flat_set_with_a_masked_column_is_refused_and_the_set_in_use_kept() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let good = runtime::WeightsFile::load(&root.join("weights/paper.safetensors")).unwrap().flat();
    let mut mpc = Rti::<Paper>::new(Settings::for_model::<Paper>()).unwrap();
    mpc.set_weights(&good).unwrap();
    let masked: Vec<usize> =
        (0..asv::RESIDUAL_FEATURES).filter(|c| !asv::RESIDUAL_NEWEST_COLUMNS.contains(c)).collect();
    assert!(!masked.is_empty(), "asv.toml's [residual] newest masks the newest u, v, r");
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    for _ in 0..20 {
        let column = masked[rng.random_range(0..masked.len())];
        let row = rng.random_range(0..asv::RESIDUAL_HIDDEN[0]);
        let value = rng.random_range(1e-9..1.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let mut bad = good.clone();
        bad[row * asv::RESIDUAL_INPUTS + column] = value;
        match mpc.set_weights(&bad) {
            Err(runtime::InputError::MaskedColumn { feature, magnitude, .. }) => {
                assert_eq!(feature, asv::RESIDUAL_FEATURE_NAMES[column]);
                assert_eq!(magnitude, value.abs());
            }
            other => panic!("a non-zero `{}` column was not refused: {other:?}", asv::RESIDUAL_FEATURE_NAMES[column]),
        }
        let mut in_use = vec![0.0; Paper::WEIGHTS_LEN];
        mpc.model().weights(&mut in_use).unwrap();
        assert_eq!(in_use, good, "the refused set replaced the one in use");
    }
    // The live columns and every later layer are the network's to learn: changed, they are taken.
    let mut live = good.clone();
    live[asv::RESIDUAL_NEWEST_COLUMNS[0]] += 0.25;
    live[Paper::WEIGHTS_LEN - 1] -= 0.25;
    mpc.set_weights(&live).unwrap();
}
