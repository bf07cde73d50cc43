//! One RK4 step with exact sensitivities, as the SQP preparation phase calls it
//! N = 40 times per control step: the nominal paper model and the model with
//! the 161-64-64-3 tanh residual. `cargo bench -p asv-tests --bench rk4`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn weights() -> Box<asv::ResidualWeights> {
    // Deterministic, non-trivial weights of PyTorch's init scale.
    let flat: Vec<f64> =
        (0..asv::RESIDUAL_WEIGHTS).map(|i| (((i * 7919) % 1000) as f64 / 1000.0 - 0.5) * 0.15).collect();
    let mut w = Box::new(asv::ResidualWeights::ZERO);
    w.copy_from_flat(&flat).unwrap();
    w
}

fn bench(c: &mut Criterion) {
    let q = [0.3, -0.2, 0.7, 0.25, -0.05, 0.1];
    let f = [1.0, 0.8, -0.4, 0.3];
    let mut group = c.benchmark_group("rk4_step_jac");
    group.bench_function("nominal", |b| {
        let (mut next, mut a, mut bm) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; 4]; 6]);
        b.iter(|| {
            asv_nominal::rk4_step_jac(black_box(&q), black_box(&f), &[], &mut next, &mut a, &mut bm);
            black_box((&next, &a, &bm));
        })
    });
    let w = weights();
    let history = [[0.1, -0.02, 0.05, 0.5, 0.4, -0.3, 0.2]; asv::RESIDUAL_HISTORY];
    group.bench_function("mlp_residual", |b| {
        let (mut next, mut a, mut bm) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; 4]; 6]);
        b.iter(|| {
            asv::rk4_step_jac(black_box(&q), black_box(&f), &[], &w, &history, &mut next, &mut a, &mut bm);
            black_box((&next, &a, &bm));
        })
    });
    group.finish();

    let mut group = c.benchmark_group("rk4_step");
    group.bench_function("nominal", |b| {
        let mut next = [0.0; 6];
        b.iter(|| {
            asv_nominal::rk4_step(black_box(&q), black_box(&f), &[], &mut next);
            black_box(&next);
        })
    });
    group.bench_function("mlp_residual", |b| {
        let mut next = [0.0; 6];
        b.iter(|| {
            asv::rk4_step(black_box(&q), black_box(&f), &[], &w, &history, &mut next);
            black_box(&next);
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
