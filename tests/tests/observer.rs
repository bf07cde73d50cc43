//! Stage offsets (a disturbance forecast in the plan) and the Kalman
//! observer, against independent truths: the converged plan against an
//! independent RK4 of the model plus the offsets, and the observer's
//! estimates against the disturbance an independent plant was driven with.

use crate::common;

use closed_loop::observer::{Observed, ObserverConfig};
use closed_loop::{Controller, Generated};
use common::{rng, Sinusoid, Vessel};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use runtime::{Model, Rti, Settings};

use crate::models::Nominal;

fn spec(path: &str) -> codegen::Spec {
    let src = std::fs::read_to_string(format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    codegen::Spec::parse(&src, path).unwrap()
}

/// Converged SQP iterations with random offsets: the plan satisfies
/// `x_{k+1} = Phi(x_k, u_k) + o_k`, with `Phi` an independent RK4 of the
/// Table I model; cleared, it satisfies the model alone.
#[test]
fn the_converged_plan_follows_the_model_plus_the_offsets() {
    let truth = Vessel::paper_model();
    let (n, nx, nu) = (Nominal::N, Nominal::NX, Nominal::NU);
    for seed in 0..4 {
        let mut r = rng(100 + seed);
        let mut rti = Rti::<Nominal>::new(Settings::default()).unwrap();
        let x0: Vec<f64> = (0..nx).map(|_| r.random_range(-0.3..0.3)).collect();
        rti.initialize(&x0).unwrap();
        let path = Sinusoid::new(1.0, 10.0, 0.2, 20.0);
        let x_ref: Vec<f64> = (0..=n).flat_map(|k| path.state(k as f64 * 0.1)).collect();
        rti.set_reference(&x_ref, &vec![0.5; n * nu]).unwrap();
        let offsets: Vec<f64> = (0..n * nx).map(|_| r.random_range(-0.01..0.01)).collect();
        for with in [true, false] {
            if with {
                rti.set_stage_offsets(&offsets).unwrap();
            } else {
                rti.clear_stage_offsets();
                assert!(rti.stage_offsets().is_none());
            }
            for _ in 0..40 {
                rti.iterate(&x0);
            }
            let (x, u) = (rti.planned_states().to_vec(), rti.planned_inputs().to_vec());
            let mut worst: f64 = 0.0;
            for k in 0..n {
                let q: [f64; 6] = x[k * nx..(k + 1) * nx].try_into().unwrap();
                let next = truth.rk4(&q, &u[k * nu..(k + 1) * nu], &[], None);
                for i in 0..nx {
                    let o = if with { offsets[k * nx + i] } else { 0.0 };
                    worst = worst.max((x[(k + 1) * nx + i] - next[i] - o).abs());
                }
            }
            assert!(worst < 1e-8, "seed {seed}, offsets {with}: the plan misses the model by {worst:e}");
        }
        // A NaN is refused and the offsets in use are kept.
        rti.set_stage_offsets(&offsets).unwrap();
        let mut bad = offsets.clone();
        bad[7] = f64::NAN;
        assert!(rti.set_stage_offsets(&bad).is_err());
        assert_eq!(rti.stage_offsets().unwrap(), &offsets[..]);
        assert!(rti.set_stage_offsets(&offsets[1..]).is_err());
    }
}

/// The world-frame disturbance of the plant: a bias and a wave along `beta`.
struct Disturbance {
    bias: [f64; 3],
    amplitude: [f64; 3],
    omega: f64,
    phase: f64,
    beta: f64,
}

impl Disturbance {
    fn bias(&self) -> [f64; 3] {
        self.bias
    }
    fn wave(&self, t: f64) -> [f64; 3] {
        let s = (self.omega * t + self.phase).sin();
        [self.amplitude[0] * self.beta.cos() * s, self.amplitude[0] * self.beta.sin() * s, self.amplitude[2] * s]
    }
}

/// One control period of the plant: the controller's own hull (an independent
/// implementation) with the disturbance force, 10 RK4 substeps.
fn plant_step(v: &Vessel, q: &[f64; 6], f: &[f64], d: &Disturbance, t0: f64) -> [f64; 6] {
    let h = 0.01;
    let deriv = |q: &[f64; 6], t: f64| -> [f64; 6] {
        let mut dq = v.dynamics(q, f, &[], None);
        let (w, b) = (d.wave(t), d.bias());
        let tau = [b[0] + w[0], b[1] + w[1], b[2] + w[2]];
        let (s, c) = q[2].sin_cos();
        let body = [c * tau[0] + s * tau[1], -s * tau[0] + c * tau[1], tau[2]];
        for i in 0..3 {
            dq[3 + i] += body[i] / v.mass[i][i];
        }
        dq
    };
    let mut x = *q;
    for s in 0..10 {
        let t = t0 + s as f64 * h;
        let add = |a: &[f64; 6], k: &[f64; 6], c: f64| -> [f64; 6] { std::array::from_fn(|i| a[i] + c * k[i]) };
        let k1 = deriv(&x, t);
        let k2 = deriv(&add(&x, &k1, h / 2.0), t + h / 2.0);
        let k3 = deriv(&add(&x, &k2, h / 2.0), t + h / 2.0);
        let k4 = deriv(&add(&x, &k3, h), t + h);
        x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    x
}

/// What the observer made of one closed-loop run against the plant.
struct Found {
    /// RMS of (estimated - true) force per axis, and the wave's RMS, after 100 s.
    error: [f64; 3],
    wave: [f64; 3],
    /// Largest bias error after 100 s.
    bias: [f64; 3],
    omega: f64,
}

/// 150 s in closed loop on a plant that is the controller's hull plus `d`,
/// measured with `sensor` times the paper's sensor noise.
fn run_observer(d: &Disturbance, sensor: f64, seed: u64) -> Found {
    let spec = spec("specs/nominal.toml");
    let hull = Vessel::paper_model();
    let mut r = rng(seed);
    let inner = Box::new(Generated::<Nominal>::new(Settings::default(), "nominal".into()).unwrap());
    let mut obs = Observed::new(inner, &spec, ObserverConfig::default()).unwrap();
    let path = Sinusoid::new(1.0, 10.0, 0.2, 200.0);
    let noise: Vec<Normal<f64>> =
        [0.01, 0.01, 0.005, 0.01, 0.01, 0.005].iter().map(|s| Normal::new(0.0, *s).unwrap()).collect();
    let mut q = path.state(0.0);
    obs.initialize(&q).unwrap();
    let (n, dt) = (spec.horizon, spec.dt);
    let mut f = [0.0; 4];
    let (mut err2, mut wave2, mut bias) = ([0.0; 3], [0.0; 3], [0.0f64; 3]);
    let mut count = 0;
    for step in 0..1500 {
        let t = step as f64 * dt;
        let x_ref: Vec<f64> = (0..=n).flat_map(|k| path.state(t + k as f64 * dt)).collect();
        let u_ref: Vec<f64> =
            (0..n).flat_map(|k| path.thrust(t + k as f64 * dt, &hull.mass, &hull.damping, &hull.thrust)).collect();
        let y: [f64; 6] = std::array::from_fn(|i| q[i] + sensor * noise[i].sample(&mut r));
        obs.step(&x_ref, &u_ref, &y, &mut f).unwrap();
        if t >= 100.0 {
            let (b, w) = obs.disturbance();
            let wt = d.wave(t);
            for j in 0..3 {
                err2[j] += (b[j] + w[j] - d.bias[j] - wt[j]).powi(2);
                wave2[j] += wt[j].powi(2);
                bias[j] = bias[j].max((b[j] - d.bias[j]).abs());
            }
            count += 1;
        }
        obs.applied(&y, &f);
        q = plant_step(&hull, &q, &f, &d, t);
    }
    let rms = |s: f64| (s / count as f64).sqrt();
    Found { error: err2.map(rms), wave: wave2.map(rms), bias, omega: obs.wave_frequency() }
}

/// A plant that is the controller's hull plus a bias and a wave of random
/// size, direction and phase at 1.6 rad/s (the filter starts from 2.0): with
/// exact measurements the filter finds the wave force to a fifth of its size
/// (measured: 8-17 % of its RMS), the bias to 0.05 N and the frequency to 0.01
/// rad/s. With the paper's sensor noise (1 cm, 1 cm/s) the wave force is only
/// partly observable on this 18 kg hull (it moves the vessel about 3 cm and 5
/// cm/s): the error must stay below 0.8 of the wave's RMS on every axis
/// (measured 0.38-0.71, the yaw moment the worst), the bias within 0.3 N, the
/// frequency within 0.05 rad/s.
#[test]
fn the_observer_finds_a_bias_and_a_wave_it_was_not_told() {
    let mut r = rng(7);
    for trial in 0..2 {
        let d = Disturbance {
            bias: [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), r.random_range(-0.05..0.05)],
            amplitude: [r.random_range(1.0..2.0), 0.0, r.random_range(0.05..0.15)],
            omega: 1.6,
            phase: r.random_range(0.0..std::f64::consts::TAU),
            beta: r.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        };
        for (sensor, wave_share, bias_tol, omega_tol) in
            [(0.0, 0.2, [0.05, 0.05, 0.01], 0.01), (1.0, 0.8, [0.3, 0.3, 0.03], 0.05)]
        {
            let found = run_observer(&d, sensor, 50 + trial);
            for j in 0..3 {
                // Axes the wave hardly moves are judged against a floor of its scale.
                let scale = found.wave[j].max(if j < 2 { 0.3 } else { 0.03 });
                assert!(
                    found.error[j] < wave_share * scale,
                    "trial {trial}, sensor noise x{sensor}, axis {j}: force error {:.4} against wave RMS {:.4}",
                    found.error[j],
                    found.wave[j]
                );
                assert!(found.bias[j] < bias_tol[j], "trial {trial}, x{sensor}: bias off by {:?}", found.bias);
            }
            assert!((found.omega - 1.6).abs() < omega_tol, "trial {trial}, x{sensor}: omega {}", found.omega);
        }
    }
}
