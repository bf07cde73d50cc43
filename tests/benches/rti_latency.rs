//! Latency distribution of the closed-loop RTI step: median and tail over
//! thousands of steps, per backend and model, measured in one run.
//! `cargo bench -p asv-tests --bench rti_latency`.

mod common;

use common::{Loop, Nominal, Paper};
use runtime::{Model, QpBackend};
use std::time::Instant;

fn measure<M: Model>(name: &str, backend: QpBackend, residual: bool, steps: usize) -> f64 {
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
    pct(&mut total, 0.5)
}

/// The generic solver on the same closed loop: one RTI step (linearise, condense,
/// Clarabel) per control period, no shift (its guess is its last plan).
fn measure_generic(name: &str, spec_path: &str, residual: bool, steps: usize) -> f64 {
    let src = std::fs::read_to_string(format!("{}/../{spec_path}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let spec = codegen::Spec::parse(&src, spec_path).unwrap();
    let mut solver = generic::GenericSolver::new(&spec, Default::default()).unwrap();
    if residual {
        let (w, h) = common::residual_data();
        solver.set_weights(&w).unwrap();
        solver.set_history(&h).unwrap();
    }
    let mut l = Loop::<Nominal>::new(QpBackend::ActiveSet, false);
    let n = spec.horizon;
    let x_ref: Vec<f64> = l.mpc.model().reference().0.to_vec();
    let u_ref = vec![0.2; n * 4];
    solver.set_reference(&x_ref, &u_ref).unwrap();
    let guess_x = l.mpc.planned_states().to_vec();
    let guess_u = l.mpc.planned_inputs().to_vec();
    solver.set_guess(&guess_x, &guess_u).unwrap();
    let mut times = Vec::with_capacity(steps);
    for _ in 0..steps {
        let start = Instant::now();
        let _ = solver.rti(&l.q).unwrap();
        times.push(start.elapsed().as_secs_f64() * 1e6);
        l.step();
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "{name:<24} step median {median:>8.1} us  p99 {:>8.1} us",
        times[((times.len() - 1) as f64 * 0.99) as usize]
    );
    median
}

fn main() {
    // `cargo bench` passes `--bench`; a test run (`cargo test --benches`) passes nothing and
    // should stay quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let steps = if quick { 50 } else { 5000 };
    let fast = measure::<Nominal>("active_set/nominal", QpBackend::ActiveSet, false, steps);
    let fast_mlp = measure::<Paper>("active_set/mlp", QpBackend::ActiveSet, true, steps / 5);
    let clarabel = measure::<Nominal>("clarabel/nominal", QpBackend::Clarabel, false, steps / 10);
    let clarabel_mlp = measure::<Paper>("clarabel/mlp", QpBackend::Clarabel, true, steps / 20);
    let generic = measure_generic("generic/nominal", "specs/nominal.toml", false, steps / 20);
    let generic_mlp = measure_generic("generic/mlp", "asv.toml", true, steps / 50);
    println!(
        "generic / generated (same QP solver, Clarabel): nominal {:.1}x, mlp {:.1}x; generic / generated active set: nominal {:.0}x, mlp {:.1}x",
        generic / clarabel,
        generic_mlp / clarabel_mlp,
        generic / fast,
        generic_mlp / fast_mlp
    );
}
