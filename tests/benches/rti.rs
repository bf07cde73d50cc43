//! Criterion benchmarks of the real-time iteration and its parts.
//! `cargo bench -p asv-tests --bench rti`.

mod common;

use common::{Loop, Nominal, Paper};
use criterion::{criterion_group, criterion_main, Criterion};
use runtime::{Model, QpBackend};
use std::hint::black_box;

fn rti_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("rti_step");
    group.sample_size(50);
    let mut l = Loop::<Nominal>::new(QpBackend::ActiveSet, false);
    group.bench_function("active_set/nominal", |b| b.iter(|| black_box(l.step())));
    let mut l = Loop::<Paper>::new(QpBackend::ActiveSet, true);
    group.bench_function("active_set/mlp", |b| b.iter(|| black_box(l.step())));
    let mut l = Loop::<Nominal>::new(QpBackend::Clarabel, false);
    group.bench_function("clarabel/nominal", |b| b.iter(|| black_box(l.step())));
    let mut l = Loop::<Paper>::new(QpBackend::Clarabel, true);
    group.bench_function("clarabel/mlp", |b| b.iter(|| black_box(l.step())));
    group.finish();
}

/// The pieces of one step, on a steady-state problem of the closed loop.
fn breakdown(c: &mut Criterion) {
    let mut group = c.benchmark_group("breakdown");
    let mut l = Loop::<Nominal>::new(QpBackend::ActiveSet, false);
    let m = l.mpc.model_mut();
    group.bench_function("linearize/nominal", |b| b.iter(|| m.linearize()));
    group.bench_function("condense/nominal", |b| b.iter(|| m.condense()));
    group.bench_function("riccati_factor/nominal", |b| b.iter(|| black_box(m.riccati_factor())));
    let dx0 = vec![0.01; 6];
    let mut du = vec![0.0; Nominal::NV];
    group.bench_function("riccati_forward/nominal", |b| b.iter(|| m.riccati_forward(&dx0, &mut du)));
    let mut l = Loop::<Paper>::new(QpBackend::ActiveSet, true);
    let m = l.mpc.model_mut();
    group.bench_function("linearize/mlp", |b| b.iter(|| m.linearize()));
    let mut l = Loop::<Nominal>::new(QpBackend::Clarabel, false);
    let mut qp = runtime::qp::clarabel::ClarabelQp::new::<Nominal>(&l.mpc.model().qp(), Default::default()).unwrap();
    let m = l.mpc.model_mut();
    m.linearize();
    m.condense();
    let mut du = vec![0.0; Nominal::NV];
    group.bench_function("clarabel_solve/nominal", |b| {
        b.iter(|| {
            qp.prepare(&m.qp()).unwrap();
            black_box(qp.solve(&m.qp(), &dx0, &mut du))
        })
    });
    group.finish();
}

criterion_group!(benches, rti_step, breakdown);
criterion_main!(benches);
