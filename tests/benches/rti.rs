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
    // The generic solver: one RTI (linearise, condense, Clarabel) from a steady-state guess.
    for (name, spec_path, residual) in
        [("generic/nominal", "specs/nominal.toml", false), ("generic/mlp", "asv.toml", true)]
    {
        let src = std::fs::read_to_string(format!("{}/../{spec_path}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let spec = codegen::Spec::parse(&src, spec_path).unwrap();
        let mut solver = generic::GenericSolver::new(&spec, Default::default()).unwrap();
        if residual {
            let (w, h) = common::residual_data();
            solver.set_weights(&w).unwrap();
            solver.set_history(&h).unwrap();
        }
        let l = Loop::<Nominal>::new(QpBackend::ActiveSet, false);
        let (x_ref, _) = l.mpc.model().reference();
        solver.set_reference(x_ref, &vec![0.2; Nominal::NV]).unwrap();
        let (gx, gu) = (l.mpc.planned_states().to_vec(), l.mpc.planned_inputs().to_vec());
        let q = l.q.clone();
        group.bench_function(name, |b| {
            b.iter(|| {
                solver.set_guess(&gx, &gu).unwrap();
                black_box(solver.rti(&q).unwrap())
            })
        });
    }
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
