//! The MLP of one RK4 stage for all 40 intervals: the generated batch kernel
//! (forward pass and the 3-row reverse sweep, what `ocp::linearize` runs once per
//! step for `asv.toml`, whose `[residual] newest` holds the residual over the RK4
//! stages, and once per stage for a general residual), its portable path, 40 per-sample `forward_jac` calls, and
//! faer's matrix multiply on the four 64x64 by 64x40 products the kernel's work
//! is dominated by (a lower bound for a faer version: no tanh, no small
//! products). `cargo bench -p asv-tests --bench mlp_batch`.

use criterion::{criterion_group, criterion_main, Criterion};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use std::hint::black_box;

const B: usize = asv::N;

fn weights() -> Box<asv::ResidualWeights> {
    let flat: Vec<f64> =
        (0..asv::RESIDUAL_WEIGHTS).map(|i| (((i * 7919) % 1000) as f64 / 1000.0 - 0.5) * 0.15).collect();
    let mut w = Box::new(asv::ResidualWeights::ZERO);
    w.copy_from_flat(&flat).unwrap();
    w
}

fn bench(c: &mut Criterion) {
    let w = weights();
    let history = [[0.1, -0.02, 0.05, 0.5, 0.4, -0.3, 0.2]; asv::RESIDUAL_HISTORY];
    let mut term = [0.0; asv::RESIDUAL_HIDDEN[0]];
    asv::residual::history_term(&w, &history, &mut term);
    let features: [[f64; asv::RESIDUAL_FEATURES]; B] =
        std::array::from_fn(|k| std::array::from_fn(|j| 0.1 * ((k * 7 + j) % 11) as f64 - 0.5));
    let mut y = [[0.0; asv::RESIDUAL_OUTPUTS]; B];
    let mut dy = [[[0.0; asv::RESIDUAL_FEATURES]; asv::RESIDUAL_OUTPUTS]; B];
    let mut s = Box::new(asv::residual::BatchScratch::<B>::ZERO);
    let mut group = c.benchmark_group("mlp_stage_40_intervals");
    group.bench_function("generated_batch", |b| {
        b.iter(|| {
            asv::residual::forward_jac_batch(&w, &term, black_box(&features), &mut y, &mut dy, &mut s);
            black_box((&y, &dy));
        })
    });
    group.bench_function("generated_batch_portable", |b| {
        b.iter(|| {
            asv::residual::forward_jac_batch_portable(&w, &term, black_box(&features), &mut y, &mut dy, &mut s);
            black_box((&y, &dy));
        })
    });
    group.bench_function("per_sample_forward_jac", |b| {
        b.iter(|| {
            for k in 0..B {
                let (mut yk, mut dyk) = ([0.0; 3], [[0.0; 7]; 3]);
                asv::residual::forward_jac(&w, &term, black_box(&features[k]), &mut yk, &mut dyk);
                black_box((&yk, &dyk));
            }
        })
    });
    // faer: one 64x64 by 64x40 product for the second layer, and the reverse
    // sweep's 3 x (64x64 by 64x40) as one 64x64 by 64x120 product.
    let w1 = Mat::<f64>::from_fn(64, 64, |i, j| w.w1[i][j]);
    let a0 = Mat::<f64>::from_fn(64, B, |i, j| ((i + j) % 7) as f64 * 0.1);
    let g = Mat::<f64>::from_fn(64, 3 * B, |i, j| ((i * 3 + j) % 5) as f64 * 0.1);
    let (mut z1, mut g0) = (Mat::<f64>::zeros(64, B), Mat::<f64>::zeros(64, 3 * B));
    group.bench_function("faer_products_only", |b| {
        b.iter(|| {
            matmul(z1.as_mut(), Accum::Replace, w1.as_ref(), black_box(a0.as_ref()), 1.0, Par::Seq);
            matmul(g0.as_mut(), Accum::Replace, w1.transpose(), black_box(g.as_ref()), 1.0, Par::Seq);
            black_box((&z1, &g0));
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
