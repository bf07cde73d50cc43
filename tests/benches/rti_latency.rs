//! Latency distribution of the closed-loop RTI step: median and tail over
//! thousands of steps, per backend and model, measured in one run.
//! `cargo bench -p asv-tests --bench rti_latency`.

mod common;

use common::{Loop, Nominal, Paper};
use runtime::{Model, QpBackend};
use std::time::Instant;

fn measure<M: Model>(name: &str, backend: QpBackend, residual: bool, steps: usize) {
    let mut l = Loop::<M>::new(backend, residual);
    let mut total = Vec::with_capacity(steps);
    let mut prepare = Vec::with_capacity(steps);
    let mut feedback = Vec::with_capacity(steps);
    for _ in 0..steps {
        let start = Instant::now();
        let r = l.step();
        total.push(start.elapsed().as_secs_f64() * 1e6);
        prepare.push(r.prepare_time.as_secs_f64() * 1e6);
        feedback.push(r.feedback_time.as_secs_f64() * 1e6);
    }
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p).round() as usize]
    };
    println!(
        "{name:<24} step median {:>8.1} us  p99 {:>8.1} us | prepare median {:>8.1} us | feedback median {:>8.1} us  p99 {:>8.1} us",
        pct(&mut total, 0.5),
        pct(&mut total, 0.99),
        pct(&mut prepare, 0.5),
        pct(&mut feedback, 0.5),
        pct(&mut feedback, 0.99),
    );
}

fn main() {
    // `cargo bench` passes `--bench`; a test run (`cargo test --benches`) passes nothing and
    // should stay quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let steps = if quick { 50 } else { 5000 };
    measure::<Nominal>("active_set/nominal", QpBackend::ActiveSet, false, steps);
    measure::<Paper>("active_set/mlp", QpBackend::ActiveSet, true, steps / 5);
    measure::<Nominal>("clarabel/nominal", QpBackend::Clarabel, false, steps / 10);
    measure::<Paper>("clarabel/mlp", QpBackend::Clarabel, true, steps / 20);
}
