//! `[train.observer]` against an independent truth: a vessel that is the
//! spec's own model plus a known constant world-frame force.
//!
//! - Today's targets are that force's body-frame acceleration (which checks
//!   the construction); with the observer's bias (and its waves) taken off,
//!   what is left is 1e-7 of it once the filter has converged, 8 % with the
//!   paper's sensor noise on the filter's input.
//! - With the paper's sensor noise, the filter's state estimate, which the
//!   window then holds, is closer to the true velocities than the noisy
//!   measurements are.

use closed_loop::observer::{observe, observe_for_training, with_sensor_noise, ObserverConfig};
use closed_loop::Generated;
use learn::{Dataset, NominalModel, Observation, ObserverTarget, ObserverTraining};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use sim::recording::{Recording, Sample};
use std::path::Path;

runtime::generated_model!(Nominal = asv_nominal);

fn spec(file: &str) -> codegen::Spec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(file);
    let src = std::fs::read_to_string(&path).unwrap();
    codegen::Spec::parse(&src, file).unwrap_or_else(|e| panic!("{}", e.render()))
}

fn inner() -> Box<dyn closed_loop::Controller> {
    Box::new(Generated::<Nominal>::new(runtime::Settings::for_model::<Nominal>(), "nominal".into()).unwrap())
}

/// The force, N, N, N m, fixed in the world.
const FORCE: [f64; 3] = [0.8, -0.5, 0.06];

/// The acceleration `M^-1 R(psi)^T F` of [`FORCE`] in the body frame.
fn body_acceleration(spec: &codegen::Spec, psi: f64) -> [f64; 3] {
    let (s, c) = psi.sin_cos();
    let body = [c * FORCE[0] + s * FORCE[1], -s * FORCE[0] + c * FORCE[1], FORCE[2]];
    // The paper's mass matrix is diagonal.
    std::array::from_fn(|i| body[i] / spec.mass[i][i])
}

/// 90 s of the spec's model under smooth random commands, each period's
/// velocities pushed by [`FORCE`]'s acceleration (and the pose by its
/// double integral), from rest.
fn truth(spec: &codegen::Spec) -> Recording {
    let mut model = NominalModel::new(spec).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let dt = spec.dt;
    let mut q = [0.0, 0.0, 0.3, 0.1, 0.0, 0.0];
    let mut f = [0.0; 4];
    let mut samples = Vec::new();
    for k in 0..900 {
        for fj in &mut f {
            let w: f64 = StandardNormal.sample(&mut rng);
            *fj = (*fj * (1.0 - dt / 2.0) + 1.5 * (dt).sqrt() * w).clamp(-3.0, 3.0);
        }
        samples.push(Sample { t: k as f64 * dt, q, f: f.to_vec() });
        let mut next = model.predict(&q, &f);
        let a = body_acceleration(spec, q[2]);
        let (s, c) = q[2].sin_cos();
        let world = [c * a[0] - s * a[1], s * a[0] + c * a[1], a[2]];
        for i in 0..3 {
            next[i] += 0.5 * dt * dt * world[i];
            next[3 + i] += dt * a[i];
        }
        q = next;
    }
    Recording::new(samples).unwrap()
}

fn targets(rec: &Recording, o: &Observation) -> (Dataset, usize) {
    let nominal_spec = spec("specs/nominal.toml");
    let layout = learn::layout_of(&spec("asv.toml")).unwrap();
    let mut nominal = NominalModel::new(&nominal_spec).unwrap();
    let mut ds = Dataset::new(layout);
    ds.add_observed(rec, "truth", &mut nominal, o).unwrap();
    let first = ds.layout.history + 1;
    (ds, first)
}

#[test]
fn the_observers_bias_leaves_the_target_of_a_known_world_force() {
    let spec = spec("specs/nominal.toml");
    let rec = truth(&spec);
    let (today, first) = targets(&rec, &Observation::default());
    // Today's target is the force's acceleration at the period's start heading.
    let mut truth2 = 0.0;
    for i in 0..today.len() {
        let a = body_acceleration(&spec, rec.samples[first + i - 1].q[2]);
        for j in 0..3 {
            assert!((today.targets[i * 3 + j] - a[j]).abs() < 1e-9, "pair {i} axis {j}");
            truth2 += a[j] * a[j];
        }
    }
    // The vessel turns, so the body-frame force is not a constant.
    let psi: Vec<f64> = rec.samples.iter().map(|s| s.q[2]).collect();
    let turned =
        psi.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - psi.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(turned > 1.0, "the heading spans only {turned} rad");
    let paper = ObserverTraining::default().sensor_noise;
    // Without sensor noise the filter finds the force to rounding (1e-7 of
    // it measured). With the paper's, the bias's estimate wanders around it
    // (8 % left), and the wave oscillators turn noise into a wave that is not
    // there (44 % left with them).
    for (target, sd, limit) in [
        (ObserverTarget::Bias, 0.0, 1e-4),
        (ObserverTarget::BiasWaves, 0.0, 1e-4),
        (ObserverTarget::Bias, 1.0, 0.15),
        (ObserverTarget::BiasWaves, 1.0, 0.6),
    ] {
        let training = ObserverTraining { target, sensor_noise: paper.map(|s| s * sd), ..ObserverTraining::default() };
        let o = observe_for_training(inner(), &spec, &rec, &training, 0).unwrap();
        assert!(o.states.is_none());
        let (left, _) = targets(&rec, &o);
        assert_eq!(left.inputs, today.inputs);
        // After 20 s (200 samples) of convergence.
        let skip = 200 - first;
        let (mut left2, mut want2) = (0.0, 0.0);
        for i in skip..left.len() {
            for j in 0..3 {
                left2 += left.targets[i * 3 + j].powi(2);
                want2 += today.targets[i * 3 + j].powi(2);
            }
        }
        let ratio = (left2 / want2).sqrt();
        assert!(ratio < limit, "{target:?}, noise {sd}: {ratio} of the force's acceleration left in the targets");
        assert!(truth2 > 0.0);
    }
}

#[test]
fn the_filtered_velocities_are_closer_to_the_truth_than_the_measured_ones() {
    let spec = spec("specs/nominal.toml");
    let rec = truth(&spec);
    let training = ObserverTraining { window: true, ..ObserverTraining::default() };
    let o = observe_for_training(inner(), &spec, &rec, &training, 3).unwrap();
    assert!(o.disturbance.is_none());
    let est = o.states.unwrap();
    // The same noise as the pass drew (seed + index).
    let measured = with_sensor_noise(&rec, training.sensor_noise, training.seed + 3);
    let again = observe(inner(), &spec, ObserverConfig::default(), &measured).unwrap();
    assert_eq!(again.states, est);
    for axis in 3..6 {
        let (mut e_est, mut e_meas) = (0.0, 0.0);
        for k in 200..rec.samples.len() {
            e_est += (est[k][axis] - rec.samples[k].q[axis]).powi(2);
            e_meas += (measured.samples[k].q[axis] - rec.samples[k].q[axis]).powi(2);
        }
        let n = (rec.samples.len() - 200) as f64;
        let (e_est, e_meas) = ((e_est / n).sqrt(), (e_meas / n).sqrt());
        // The measurement's error is the sensor's standard deviation.
        let sd = training.sensor_noise[axis];
        assert!((e_meas / sd - 1.0).abs() < 0.1, "axis {axis}: measured {e_meas}, sd {sd}");
        // Measured: 0.60, 0.49 and 0.66 of it.
        assert!(e_est < 0.8 * e_meas, "axis {axis}: estimate {e_est} against measured {e_meas}");
    }
}
