//! Wall time of a whole diagnosis of a 3-minute recording (1800 samples): the
//! replay, location, forward selection with cross-validation, evidence,
//! patch (parsed and generated) and the before/after replays.
//!
//! `cargo bench -p diagnose --bench diagnose`

use criterion::{criterion_group, criterion_main, Criterion};
use diagnose::cases::{recordings, scenario, Case};
use diagnose::data::Data;
use diagnose::family::Effect;
use diagnose::model::VesselModel;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("diagnose");
    group.sample_size(10);
    let cases = [
        ("clean", Case::clean()),
        ("quadratic_damping", Case::single(Effect::QuadraticDamping)),
        ("current", Case::single(Effect::Current)),
        ("paper", Case::paper()),
    ];
    for (name, case) in cases {
        let (train, heldout) = recordings(&scenario(&case, 1).0, 1);
        let src = if case.table_i_model { diagnose::cases::TABLE_I_MODEL } else { diagnose::cases::SIM_HULL };
        let model = VesselModel::parse(src, "model.toml").unwrap();
        let train = Data::new(&train, "train.csv", "training").unwrap();
        let heldout = Data::new(&heldout, "heldout.csv", "held-out").unwrap();
        group.bench_function(name, |b| {
            b.iter(|| {
                diagnose::diagnose(&model, &train, "train.csv", Some((&heldout, "heldout.csv")), &|_| {}).unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
