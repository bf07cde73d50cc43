//! The lock-free weight swap under stress: a publisher thread swaps thousands of
//! weight sets while the controller runs, and every step provably ran with one
//! whole set, never a mix of two (each set carries its checksum; the model's own
//! weights are read back after every swap and checked against it).

use rand::{Rng, SeedableRng};
use runtime::hot_swap::{checksum, weights_channel};
use runtime::{Model, Rti, Settings};

runtime::generated_model!(Paper = asv, residual);

/// Set `version`: small random weights from a per-version seed, so that every
/// set differs in every number and a mix of two has neither's checksum.
fn set(version: u64, len: usize) -> Vec<f64> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(version);
    (0..len).map(|_| rng.random_range(-0.02..0.02)).collect()
}

#[test]
fn thousands_of_swaps_never_give_a_step_a_half_written_set() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let len = Paper::WEIGHTS_LEN;
    let (mut tx, mut rx) = weights_channel(len);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // The publisher swaps as fast as it can until the controller is done,
    // storing every set's checksum as it goes, for the check below.
    let publisher = std::thread::spawn(move || {
        let mut sums = Vec::new();
        let mut v = 0;
        while !flag.load(Ordering::Relaxed) {
            v += 1;
            let flat = set(v, len);
            sums.push(checksum(&flat));
            assert_eq!(tx.publish(&flat).unwrap(), v);
        }
        sums
    });
    let mut mpc = Rti::<Paper>::new(Settings::for_model::<Paper>()).unwrap();
    let q0 = [0.0, 0.0, 0.0, 0.5, 0.0, 0.0];
    mpc.initialize(&q0).unwrap();
    let (n, nx, nu) = (Paper::N, Paper::NX, Paper::NU);
    let x_ref: Vec<f64> = (0..=n).flat_map(|k| [0.05 * k as f64, 0.0, 0.0, 0.5, 0.0, 0.0]).collect();
    let u_ref = vec![0.5; n * nu];
    let (mut q, mut next, mut flat) = (q0.to_vec(), vec![0.0; nx], vec![0.0; len]);
    let mut seen: Vec<(u64, u64)> = Vec::new();
    let mut last = 0;
    // Until 2000 swaps were taken (how many steps that needs depends on the
    // machine's load; the cap only keeps a broken channel from hanging the test).
    const TAKEN: usize = 2000;
    let mut steps = 0;
    while seen.len() < TAKEN && steps < 50 * TAKEN {
        steps += 1;
        // The set this step takes must be whole, and newer than the last.
        if let Some(set) = rx.poll() {
            assert!(set.is_intact(), "set {} read half-written", set.version);
            assert!(set.version > last, "versions go forwards: {} after {last}", set.version);
            let (v, sum) = (set.version, set.checksum);
            mpc.set_weights(&set.flat).unwrap();
            seen.push((v, sum));
            last = v;
        }
        // What the model runs this step with is exactly the last set taken.
        mpc.model().weights(&mut flat).unwrap();
        if let Some(&(v, sum)) = seen.last() {
            assert_eq!(checksum(&flat), sum, "a step after swap {v} runs a mixed set");
        }
        mpc.set_reference(&x_ref, &u_ref).unwrap();
        mpc.step(&q);
        assert!(mpc.input().iter().all(|f| f.is_finite()));
        mpc.model().rk4_step(&q, mpc.input(), &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    stop.store(true, Ordering::Relaxed);
    let sums = publisher.join().unwrap();
    // Each set taken was the one published under its version.
    for (v, sum) in &seen {
        assert_eq!(sums[*v as usize - 1], *sum, "version {v}");
    }
    eprintln!("{} sets published, {} taken by {steps} control steps", sums.len(), seen.len());
    assert_eq!(seen.len(), TAKEN, "only {} swaps taken in {steps} steps", seen.len());
}
