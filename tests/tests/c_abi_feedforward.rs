//! The feedforward and the delay and lag compensation of the C ABI (ABI
//! version 3), through `generated/asv_capi`'s own exported functions, against
//! second implementations:
//!
//! - `asv_feedforward` against `closed_loop::model_feedforward` (its own
//!   Gauss-Newton on the model, with a full-rank solve) on random sinusoids;
//!   and, with the shipped residual weights, against the defining property:
//!   the generated RK4 step from each reference state, under the feedforward
//!   and the window the header documents (built here with `HistoryWindow`),
//!   reaches the next reference's velocities;
//! - `asv_set_compensation` against `runtime::ActuatorPredictor` fed the same
//!   commands, and, for a delay of whole periods, against the model stepped by
//!   hand through the commands in flight.

use asv_capi::*;
use closed_loop::{model_feedforward, Generated};
use rand::{Rng, SeedableRng};
use sim::reference::{Sinusoid, SinusoidParams};
use std::path::Path;

use crate::models::Paper;

const NX: usize = 6;
const NU: usize = 4;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn asv_spec() -> codegen::Spec {
    let src = std::fs::read_to_string(root().join("asv.toml")).unwrap();
    codegen::Spec::parse(&src, "asv.toml").unwrap_or_else(|e| panic!("{}", e.render()))
}

/// `count + 1` states of `path` from `t = 0`, flattened.
fn states(path: &Sinusoid, count: usize) -> Vec<f64> {
    (0..=count).flat_map(|j| path.state(j as f64 * asv::DT)).collect()
}

#[test]
fn the_c_feedforward_equals_the_closed_loop_model_feedforward_on_random_paths() {
    let spec = asv_spec();
    let mut rng = rand::rngs::StdRng::seed_from_u64(23);
    let count = 120;
    for case in 0..4 {
        let params = SinusoidParams {
            amplitude: rng.random_range(0.2..1.5),
            wavelength: rng.random_range(6.0..20.0),
            speed: rng.random_range(0.1..0.5),
            ..Default::default()
        };
        let path = Sinusoid::new(params.clone(), (count + 2) as f64 * asv::DT);
        let mut generated =
            Generated::<Paper>::new(runtime::Settings::for_model::<Paper>(), "generated".into()).unwrap();
        let truth = model_feedforward(&mut generated, &spec, &path, count).unwrap();

        let x_ref = states(&path, count);
        let mut u_ref = vec![f64::NAN; count * NU];
        let s = asv_new(0);
        // SAFETY: `s` is a live solver; the buffers hold the lengths passed.
        let status = unsafe { asv_feedforward(s, x_ref.as_ptr(), x_ref.len(), u_ref.as_mut_ptr(), u_ref.len()) };
        assert_eq!(status, 0);
        // SAFETY: `s` came from asv_new and is freed once.
        unsafe { asv_free(s) };
        let worst = truth.iter().zip(&u_ref).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let largest = truth.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // Two Gauss-Newton iterations from different first guesses, each to a
        // step below 1e-12 N: they meet far below a micronewton.
        assert!(worst < 1e-9, "case {case} {params:?}: C and Rust feedforwards differ by {worst:e} N");
        assert!(largest > 0.1, "case {case}: the feedforward is (almost) zero: {largest}");
    }
}

#[test]
fn with_trained_weights_the_c_feedforward_is_the_model_s_equilibrium_on_the_path() {
    let flat = runtime::WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap().flat();
    let path = Sinusoid::new(SinusoidParams::default(), 20.0);
    let count = 60;
    let x_ref = states(&path, count);
    let mut u_ref = vec![0.0; count * NU];
    let s = asv_new(0);
    // SAFETY: `s` is a live solver; the buffers hold the lengths passed.
    unsafe {
        assert_eq!(asv_set_weights(s, flat.as_ptr(), flat.len()), 0);
        assert_eq!(asv_feedforward(s, x_ref.as_ptr(), x_ref.len(), u_ref.as_mut_ptr(), u_ref.len()), 0);
        asv_free(s);
    }
    let mut weights = Box::new(asv::ResidualWeights::ZERO);
    weights.copy_from_flat(&flat).unwrap();
    let mut window = runtime::HistoryWindow::for_model::<Paper>();
    let mut worst = 0.0f64;
    for j in 0..count {
        let (x, u) = (&x_ref[j * NX..(j + 1) * NX], &u_ref[j * NU..(j + 1) * NU]);
        if window.filled() == 0 {
            window.push(x, &[0.0; NU]);
        }
        let mut history = [[0.0; asv::RESIDUAL_FEATURES]; asv::RESIDUAL_HISTORY];
        for (row, chunk) in history.iter_mut().zip(window.as_slice().chunks(asv::RESIDUAL_FEATURES)) {
            row.copy_from_slice(chunk);
        }
        let mut next = [0.0; NX];
        asv::rk4_step(
            x.try_into().unwrap(),
            u.try_into().unwrap(),
            &asv::PARAM_DEFAULTS,
            &weights,
            &history,
            &mut next,
        );
        let clipped = u.iter().any(|v| v.abs() >= 6.0);
        if !clipped {
            for i in 3..6 {
                worst = worst.max((next[i] - x_ref[(j + 1) * NX + i]).abs());
            }
        }
        window.push(x, u);
    }
    assert!(worst < 1e-9, "the model under the feedforward misses the reference velocities by {worst:e}");
}

/// Random measurements near a moving vessel.
fn measurement(rng: &mut rand::rngs::StdRng, k: usize) -> [f64; NX] {
    let t = k as f64 * asv::DT;
    [0.3 * t, rng.random_range(-0.2..0.2), rng.random_range(-0.1..0.1), 0.3, rng.random_range(-0.05..0.05), 0.02]
}

/// The model's step with zero residual weights (what a fresh solver runs).
fn model_step(q: &[f64], f: &[f64], out: &mut [f64]) {
    let weights = asv::ResidualWeights::ZERO;
    let history = [[0.0; asv::RESIDUAL_FEATURES]; asv::RESIDUAL_HISTORY];
    let mut next = [0.0; NX];
    asv::rk4_step(q.try_into().unwrap(), f.try_into().unwrap(), &asv::PARAM_DEFAULTS, &weights, &history, &mut next);
    out.copy_from_slice(&next);
}

/// Runs `steps` control steps with compensation `(delay, lag)`; returns, per
/// step, the measurement, the state the C solver planned from, and the command.
fn compensated_run(delay: f64, lag: f64, steps: usize) -> Vec<([f64; NX], [f64; NX], [f64; NU])> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(6);
    let s = asv_new(0);
    let mut out = Vec::new();
    // SAFETY: `s` is a live solver; every buffer holds the count the header states.
    unsafe {
        assert_eq!(asv_set_compensation(s, delay, lag), 0);
        let (mut d, mut l, mut lead) = (0.0, 0.0, 0usize);
        assert_eq!(asv_compensation(s, &mut d, &mut l, &mut lead), 0);
        assert_eq!((d, l, lead), (delay, lag, ((delay + lag) / asv::DT).round() as usize));
        assert_eq!(asv_initialize(s, measurement(&mut rng, 0).as_ptr()), 0);
        for k in 0..steps {
            let x_hat = measurement(&mut rng, k);
            let x_ref: Vec<f64> =
                (0..=asv::N).flat_map(|i| [0.3 * (k + i) as f64 * asv::DT, 0.0, 0.0, 0.3, 0.0, 0.0]).collect();
            let u_ref = vec![0.0; asv::N * NU];
            let mut u = [0.0; NU];
            let status = asv_step(s, x_ref.as_ptr(), u_ref.as_ptr(), x_hat.as_ptr(), u.as_mut_ptr());
            assert_eq!(status, 0, "step {k}");
            let mut from = [0.0; NX];
            assert_eq!(asv_planned_from(s, from.as_mut_ptr()), 0);
            assert_eq!(asv_applied(s, x_hat.as_ptr(), u.as_ptr()), 0);
            out.push((x_hat, from, u));
        }
        asv_free(s);
    }
    out
}

#[test]
fn the_c_compensation_plans_from_the_actuator_predictor_s_state() {
    let (delay, lag) = (0.25, 0.15);
    let run = compensated_run(delay, lag, 25);
    let mut predictor = runtime::ActuatorPredictor::new(NX, NU, asv::DT, delay, lag).unwrap();
    let mut worst = 0.0f64;
    for (k, (x_hat, from, u)) in run.iter().enumerate() {
        let mut ahead = [0.0; NX];
        predictor.predict(x_hat, &mut ahead, model_step).unwrap();
        for i in 0..NX {
            worst = worst.max((ahead[i] - from[i]).abs());
        }
        if k > 5 {
            assert!((0..NX).any(|i| (ahead[i] - x_hat[i]).abs() > 1e-3), "step {k}: no prediction");
        }
        predictor.record(u).unwrap();
    }
    assert!(worst <= 1e-12, "the C solver's planning state differs from ActuatorPredictor's by {worst:e}");
}

#[test]
fn a_whole_period_delay_plans_from_the_model_stepped_through_the_commands_in_flight() {
    // Two periods of delay, no lag: the command solved at step k acts from k + 2,
    // so the plan starts from x_hat stepped under u_{k-2}, then u_{k-1} (zero before any).
    let run = compensated_run(0.2, 0.0, 12);
    for (k, (x_hat, from, _)) in run.iter().enumerate() {
        let sent = |j: isize| if j < 0 { [0.0; NU] } else { run[j as usize].2 };
        let (mut a, mut b) = ([0.0; NX], [0.0; NX]);
        model_step(x_hat, &sent(k as isize - 2), &mut a);
        model_step(&a, &sent(k as isize - 1), &mut b);
        let worst = (0..NX).map(|i| (b[i] - from[i]).abs()).fold(0.0, f64::max);
        assert!(worst <= 1e-12, "step {k}: the planning state differs from the hand prediction by {worst:e}");
    }
}
