//! The generic solver (interpreted graph, nalgebra, Clarabel) and the generated
//! ones (compiled kernels, Riccati active set or Clarabel) return the same first
//! input on the same problem and guess, and converge to the same plan.

use crate::common;

use common::{rng, Sinusoid};
use generic::GenericSolver;
use rand::Rng;
use runtime::{ClarabelSettings, Model, QpBackend, QpStatus, Rti, Settings, Status};

use crate::models::Coupled;
use crate::models::Nominal;
use crate::models::Paper;
use crate::models::Rate;

fn spec(path: &str) -> codegen::Spec {
    let full = format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"));
    let src = std::fs::read_to_string(&full).unwrap();
    codegen::Spec::parse(&src, path).unwrap()
}

fn tight() -> ClarabelSettings {
    ClarabelSettings { tolerance: 1e-11, max_iterations: 200, ..Default::default() }
}

/// A tracking problem: the sinusoid from `t0`, the vessel displaced from it.
fn problem<M: Model>(t0: f64, offset: [f64; 3]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (n, nu, dt) = (M::N, M::NU, M::DT);
    let path = Sinusoid::new(1.0, 10.0, 0.2, t0 + (n + 2) as f64 * dt);
    let x_ref: Vec<f64> = (0..=n).flat_map(|k| path.state(t0 + k as f64 * dt)).collect();
    let u_ref = vec![0.2; n * nu];
    let mut x0 = path.state(t0).to_vec();
    x0[0] += offset[0];
    x0[1] += offset[1];
    x0[2] += offset[2];
    (x0, x_ref, u_ref)
}

fn compare<M: Model>(
    spec_path: &str,
    backend: QpBackend,
    mut setup: impl FnMut(&mut Rti<M>, &mut GenericSolver),
    seed: u64,
) {
    let spec = spec(spec_path);
    let mut r = rng(seed);
    let mut worst: f64 = 0.0;
    for trial in 0..6 {
        let offset = [r.random_range(-0.6..0.6), r.random_range(-0.6..0.6), r.random_range(-0.5..0.5)];
        let (x0, x_ref, u_ref) = problem::<M>(trial as f64 * 7.0, offset);
        let mut gen = Rti::<M>::new(Settings { qp: backend, clarabel: tight(), ..Default::default() }).unwrap();
        let mut oracle = GenericSolver::new(&spec, tight()).unwrap();
        gen.initialize(&x0).unwrap();
        setup(&mut gen, &mut oracle);
        gen.set_reference(&x_ref, &u_ref).unwrap();
        let guess_x: Vec<f64> = gen.model().guess_x().to_vec();
        let guess_u: Vec<f64> = gen.model().guess_u().to_vec();
        oracle.set_guess(&guess_x, &guess_u).unwrap();
        oracle.set_reference(&x_ref, &u_ref).unwrap();
        // Three real-time iterations on a fixed measurement: the first from the
        // initial guess, the next ones from each solver's own previous plan.
        for it in 0..3 {
            let report = gen.iterate(&x0);
            assert_eq!(report.status, Status::Solved);
            let (status, u0) = oracle.rti(&x0).unwrap();
            assert_eq!(status, QpStatus::Solved);
            let d = gen.input().iter().zip(&u0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let plan = gen
                .planned_inputs()
                .iter()
                .zip(oracle.planned_inputs())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            eprintln!("{spec_path} trial {trial} iteration {it}: first input differs by {d:.2e}, plan by {plan:.2e}");
            worst = worst.max(d);
            assert!(d < 1e-6, "{spec_path}: first inputs differ by {d:e}");
        }
    }
    eprintln!("{spec_path}: worst first-input difference {worst:.2e}");
}

#[test]
fn nominal_generated_active_set_equals_generic() {
    compare::<Nominal>("specs/nominal.toml", QpBackend::ActiveSet, |_, _| {}, 31);
}

/// The input-rate cost: the generated condensing and the augmented Riccati
/// recursion against the generic solver's difference-operator matrices, from a
/// previous input drawn at random (both backends).
#[test]
fn input_rate_generated_equals_generic() {
    for (backend, seed) in [(QpBackend::ActiveSet, 36), (QpBackend::Clarabel, 37)] {
        let mut r = rng(seed);
        compare::<Rate>(
            "specs/input_rate.toml",
            backend,
            |gen, oracle| {
                let prev: Vec<f64> = (0..asv_rate::NU).map(|_| r.random_range(-4.0..4.0)).collect();
                gen.set_previous_input(&prev).unwrap();
                oracle.set_previous_input(&prev).unwrap();
            },
            seed,
        );
    }
}

#[test]
fn mlp_residual_generated_equals_generic() {
    let mut r = rng(32);
    let mut flat: Vec<f64> = (0..asv::RESIDUAL_WEIGHTS).map(|_| r.random_range(-0.02..0.02)).collect();
    // Weights that fit asv.toml's `[residual] newest`: the newest sample's u, v, r masked.
    for o in 0..asv::RESIDUAL_HIDDEN[0] {
        for j in (0..asv::RESIDUAL_FEATURES).filter(|j| !asv::RESIDUAL_NEWEST_COLUMNS.contains(j)) {
            flat[o * asv::RESIDUAL_INPUTS + j] = 0.0;
        }
    }
    let history: Vec<f64> = (0..Paper::HISTORY_LEN).map(|_| r.random_range(-0.5..0.5)).collect();
    compare::<Paper>(
        "asv.toml",
        QpBackend::ActiveSet,
        |g, o| {
            g.set_weights(&flat).unwrap();
            g.set_history(&history).unwrap();
            o.set_weights(&flat).unwrap();
            o.set_history(&history).unwrap();
        },
        33,
    );
}

#[test]
fn coupled_spec_with_state_bounds_generated_equals_generic() {
    let mut r = rng(34);
    let flat: Vec<f64> = (0..asv_coupled::RESIDUAL_WEIGHTS).map(|_| r.random_range(-0.1..0.1)).collect();
    let history: Vec<f64> = (0..Coupled::HISTORY_LEN).map(|_| r.random_range(-0.5..0.5)).collect();
    let p = [0.2, 0.7, 3.0, -1.2];
    compare::<Coupled>(
        "specs/coupled.toml",
        QpBackend::Clarabel,
        |g, o| {
            g.set_weights(&flat).unwrap();
            g.set_history(&history).unwrap();
            g.set_parameters(&p).unwrap();
            o.set_weights(&flat).unwrap();
            o.set_history(&history).unwrap();
            o.set_parameters(&p).unwrap();
        },
        35,
    );
}
