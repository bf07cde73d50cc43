//! Residual learning against independent truths: a trained network runs the
//! same in the generated kernels, the training pairs are the controller's own
//! windows, targets vanish where the model is exact, a bad weights file leaves
//! the controller's weights untouched, the shipped weights never track worse
//! than nominal on scenarios drawn from their training distribution, and a
//! network trained on a known hull difference predicts that difference's
//! analytic residual and input gains on states another generator produced.

use crate::common;

use rand::{Rng, SeedableRng};
use runtime::{HistoryWindow, Model, Rti, Settings, WeightsFile};
use sim::recording::Recording;
use sim::scenario::Scenario;
use std::path::PathBuf;

use crate::models::Paper;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn spec(path: &str) -> codegen::Spec {
    let p = root().join(path);
    codegen::Spec::parse(&std::fs::read_to_string(&p).unwrap(), path).unwrap()
}

/// A random-walk excitation recording of `scenario` (eq. 32).
fn excitation(scenario: &Scenario, seconds: f64, seed: u64) -> Recording {
    let kind = sim::excitation::Kind::RandomWalk { intensity: [3.0, 3.0, 0.6], decay: 0.3 };
    let b = sim::vessel::thrust_matrix(0.45, 0.9).map(|row| row.to_vec());
    sim::excitation::record(scenario, &b, kind, 6.0, seconds, seed).unwrap()
}

fn quick_trained() -> WeightsFile {
    let spec = spec("asv.toml");
    let mut nominal = learn::NominalModel::new(&spec).unwrap();
    let mut ds = learn::Dataset::new(learn::layout_of(&spec).unwrap());
    for seed in [31, 32, 33] {
        let mut sc = Scenario::paper();
        sc.simulation.seed = seed;
        ds.add_recording(&excitation(&sc, 30.0, seed), &format!("run{seed}"), &mut nominal).unwrap();
    }
    let cfg = learn::TrainConfig { epochs: 3, ..learn::TrainConfig::quick() };
    learn::train(&ds, &cfg, &Default::default(), &mut |_| {}).unwrap().0
}

#[test]
fn a_trained_network_runs_the_same_in_the_generated_kernels() {
    let w = quick_trained();
    // Written and read back as f64, then loaded into the generated weights.
    let back = WeightsFile::from_bytes(&w.to_bytes(runtime::weights::Precision::F64), "mem").unwrap();
    let mut gen = asv::ResidualWeights::ZERO;
    gen.copy_from_flat(&back.flat()).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(17);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let h: Vec<f64> = (0..asv::RESIDUAL_INPUTS)
            .map(|j| if j % 7 < 3 { rng.random_range(-0.4..0.4) } else { rng.random_range(-6.0..6.0) })
            .collect();
        let want = w.forward(&h);
        let mut history: asv::History = [[0.0; 7]; 22];
        history.as_flattened_mut().copy_from_slice(&h[7..]);
        let mut term = [0.0; 64];
        asv::residual::history_term(&gen, &history, &mut term);
        let features: [f64; 7] = h[..7].try_into().unwrap();
        let mut y = [0.0; 3];
        asv::residual::forward(&gen, &term, &features, &mut y);
        for o in 0..3 {
            worst = worst.max((y[o] - want[o]).abs() / (1.0 + want[o].abs()));
        }
    }
    assert!(worst < 1e-12, "generated forward differs from the trained network by {worst:e}");
    // The own-sample velocities are masked: the net does not read them.
    let l0 = &back.folded()[0];
    for o in 0..l0.n_out {
        assert_eq!(&l0.w[o * l0.n_in..o * l0.n_in + 3], &[0.0; 3]);
    }
}

#[test]
fn training_windows_are_the_controllers_windows_and_targets_follow_eq_19() {
    let spec = spec("asv.toml");
    let layout = learn::layout_of(&spec).unwrap();
    let rec = excitation(&Scenario::paper(), 12.0, 3);
    let mut nominal = learn::NominalModel::new(&spec).unwrap();
    let mut ds = learn::Dataset::new(layout.clone());
    let n = ds.add_recording(&rec, "r", &mut nominal).unwrap();
    assert_eq!(n, rec.samples.len() - 23);
    // The controller's window, pushed sample by sample.
    let mut window = HistoryWindow::new(&layout.features, layout.history).unwrap();
    let mut generic = generic::GenericSolver::new(&spec, Default::default()).unwrap();
    for (k, s) in rec.samples.iter().enumerate() {
        if k >= 23 {
            let i = k - 23;
            let h = &ds.inputs[i * 161..(i + 1) * 161];
            // h_{k-1}: the newest sample's features, then the window before it.
            let mut own = [0.0; 7];
            window.features_of(&rec.samples[k - 1].q, &rec.samples[k - 1].f, &mut own);
            assert_eq!(&h[..7], &own);
            // The window the controller holds at step k starts with sample k-1; h_{k-1}
            // continues with k-2, ...: the window of step k-1.
            let mut w_prev = HistoryWindow::new(&layout.features, layout.history).unwrap();
            for s in &rec.samples[..k - 1] {
                w_prev.push(&s.q, &s.f);
            }
            assert_eq!(&h[7..], w_prev.as_slice());
            let pred = generic.step(&rec.samples[k - 1].q, &rec.samples[k - 1].f);
            for o in 0..3 {
                let want = (s.q[3 + o] - pred[3 + o]) / 0.1;
                assert!((ds.targets[i * 3 + o] - want).abs() < 1e-12);
            }
        }
        window.push(&s.q, &s.f);
    }
}

#[test]
fn targets_vanish_where_the_model_is_exact() {
    // The truth set to the spec's hull, calm water: eps is only the RK4 error.
    let spec = spec("asv.toml");
    let mut sc = Scenario::paper();
    sc.vessel.mass = [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]];
    sc.vessel.damping = [4.0, 5.33, 0.9];
    sc.waves.enabled = false;
    sc.wind.enabled = false;
    sc.current.enabled = false;
    let rec = excitation(&sc, 20.0, 5);
    let mut nominal = learn::NominalModel::new(&spec).unwrap();
    let mut ds = learn::Dataset::new(learn::layout_of(&spec).unwrap());
    ds.add_recording(&rec, "exact", &mut nominal).unwrap();
    let worst = ds.targets.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(worst < 1e-4, "largest target {worst} m/s^2 on an exact model");
    // And with the paper's mismatch they are large.
    let rec = excitation(&Scenario::paper(), 20.0, 5);
    let mut ds2 = learn::Dataset::new(learn::layout_of(&spec).unwrap());
    ds2.add_recording(&rec, "paper", &mut nominal).unwrap();
    let rms = (ds2.targets.iter().map(|v| v * v).sum::<f64>() / ds2.targets.len() as f64).sqrt();
    assert!(rms > 0.05, "RMS target {rms} on the paper's mismatch");
}

#[test]
fn a_bad_weights_file_leaves_the_controllers_weights_in_use() {
    // The shipped weights: they fit `asv.toml`'s `[residual] newest` (the torch
    // fixture sees u, v, r of the newest sample, which that structure masks).
    let good = root().join("weights/paper.safetensors");
    let mut rti = Rti::<Paper>::new(Settings::for_model::<Paper>()).unwrap();
    rti.load_weights(&good).unwrap();
    let q = [0.1, -0.2, 0.3, 0.2, 0.05, -0.1];
    let f = [1.0, -0.5, 0.3, 0.7];
    let step = |rti: &Rti<Paper>| {
        let mut next = [0.0; 6];
        rti.model().rk4_step(&q, &f, &mut next).unwrap();
        next
    };
    let before = step(&rti);
    let dir = std::env::temp_dir().join(format!("asv-bad-weights-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() - 100]).unwrap();
    let e = rti.load_weights(&truncated).unwrap_err().to_string();
    assert!(e.contains("not a valid safetensors file"), "{e}");
    // A network for another window (history 10 samples).
    let mut other = WeightsFile::load(&good).unwrap();
    other.layout.history = 10;
    let mut l0 = other.layers[0].clone();
    l0.n_in = 77;
    l0.w = vec![0.1; 64 * 77];
    other.layers[0] = l0;
    other.normalization = None;
    let wrong = dir.join("wrong.safetensors");
    other.save(&wrong, runtime::weights::Precision::F32).unwrap();
    let e = rti.load_weights(&wrong).unwrap_err().to_string();
    assert!(e.contains("history of 10 samples, but the model has 22"), "{e}");
    assert_eq!(step(&rti), before);
    // A nominal model has no residual to load into.
    use crate::models::Nominal;
    let mut nominal = Rti::<Nominal>::new(Settings::default()).unwrap();
    let e = nominal.load_weights(&good).unwrap_err().to_string();
    assert!(e.contains("the model has no residual network"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The shipped weights against nominal on scenarios drawn from the pretraining
/// distribution (datasets/paper.toml's ranges) with seeds the data never used.
#[test]
fn learned_weights_never_track_worse_than_nominal_in_distribution() {
    let spec = spec("asv.toml");
    let weights = WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap();
    let cfg_text = std::fs::read_to_string(root().join("datasets/paper.toml")).unwrap();
    let mut cfg = closed_loop::dataset::DatasetConfig::parse(&cfg_text, "datasets/paper.toml").unwrap();
    let trained: Vec<u64> = serde_json_seeds(&weights);
    cfg.seed = 70_000;
    cfg.duration = 80.0;
    cfg.kinds = vec![closed_loop::dataset::RunKind::Track];
    for i in 0..4 {
        let (mut sc, _, cond) = closed_loop::dataset::run_scenario(&Scenario::paper(), &cfg, i);
        assert!(!trained.contains(&sc.simulation.seed));
        sc.simulation.convergence_time = 20.0;
        let mut errs = [0.0; 2];
        for (c, err) in errs.iter_mut().enumerate() {
            let mut ctl = closed_loop::Generated::<Paper>::new(Settings::for_model::<Paper>(), "asv".into()).unwrap();
            if c == 1 {
                closed_loop::PredictionModel::set_weights(&mut ctl, &weights, "weights/paper.safetensors").unwrap();
            }
            let run = closed_loop::run(&spec, &sc, &mut ctl, Default::default()).unwrap();
            *err = run.metrics.mean_distance_error;
        }
        assert!(errs[1] <= errs[0], "scenario {i} ({cond:?}): learned {} m, nominal {} m", errs[1], errs[0]);
    }
}

fn serde_json_seeds(w: &WeightsFile) -> Vec<u64> {
    let text = w.extra.get("train_scenario_seeds").expect("the shipped weights record their seeds");
    text.trim_matches(['[', ']'])
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().unwrap())
        .collect()
}

/// The rolled window of `ocp::linearize_rolling` against windows built by hand:
/// interval `k` sees the planned samples `k-1 .. 0`, then the measured history.
#[test]
fn the_rolling_window_is_the_plan_then_the_measured_past() {
    let w = WeightsFile::load(&root().join("learn/tests/fixtures/torch_residual.safetensors")).unwrap();
    let mut weights = asv::ResidualWeights::ZERO;
    weights.copy_from_flat(&w.flat()).unwrap();
    // Zero the first-layer columns `asv.toml`'s `[residual] newest` masks, as in
    // every set the model may run: the held path does not read them.
    for row in weights.w0.iter_mut() {
        for (c, v) in row[..asv::RESIDUAL_FEATURES].iter_mut().enumerate() {
            if !asv::RESIDUAL_NEWEST_COLUMNS.contains(&c) {
                *v = 0.0;
            }
        }
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(23);
    let mut history: asv::History = [[0.0; 7]; 22];
    for row in history.iter_mut() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = if j < 3 { rng.random_range(-0.3..0.3) } else { rng.random_range(-6.0..6.0) };
        }
    }
    let mut lin = asv::ocp::Linearization::ZERO;
    for k in 0..=asv::N {
        lin.x[k] = std::array::from_fn(|i| rng.random_range(-0.5..0.5) * if i < 3 { 4.0 } else { 1.0 });
    }
    for k in 0..asv::N {
        lin.u[k] = std::array::from_fn(|_| rng.random_range(-6.0..6.0));
    }
    let p = [0.0; asv::NP];
    asv::ocp::linearize_rolling(&mut lin, &p, &weights, &history);
    for k in 0..asv::N {
        let mut window: asv::History = [[0.0; 7]; 22];
        for (j, row) in window.iter_mut().enumerate() {
            *row = if j < k {
                asv::model::residual_features(&lin.x[k - 1 - j], &lin.u[k - 1 - j])
            } else {
                history[j - k]
            };
        }
        let (mut next, mut a, mut b) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; 4]; 6]);
        asv::rk4_step_jac(&lin.x[k], &lin.u[k], &p, &weights, &window, &mut next, &mut a, &mut b);
        for i in 0..6 {
            assert!((lin.defect[k][i] - (next[i] - lin.x[k + 1][i])).abs() < 1e-13, "stage {k}");
            for j in 0..6 {
                assert!((lin.a[k][i][j] - a[i][j]).abs() < 1e-13);
            }
            for j in 0..4 {
                assert!((lin.b[k][i][j] - b[i][j]).abs() < 1e-13);
            }
        }
    }
    // Held, every stage sees the measured history.
    let mut held = lin.clone();
    asv::ocp::linearize(&mut held, &p, &weights, &history);
    let (mut next, mut a, mut b) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; 4]; 6]);
    asv::rk4_step_jac(&held.x[7], &held.u[7], &p, &weights, &history, &mut next, &mut a, &mut b);
    assert!((held.defect[7][4] - (next[4] - held.x[8][4])).abs() < 1e-13);
    assert!((held.defect[7][4] - lin.defect[7][4]).abs() > 1e-9, "rolling and held differ inside the horizon");
}

/// Table I's "Sim" hull (the simulator's truth) by hand, in the tests' own
/// model of eq. 1-5, integrated as the simulator does (10 RK4 substeps).
fn table_i_sim_hull() -> common::Vessel {
    common::Vessel {
        mass: [[12.0, 0.0, 0.0], [0.0, 24.0, 0.0], [0.0, 0.0, 1.5]],
        damping: [6.0, 8.0, 1.35],
        substeps: 10,
        ..common::Vessel::paper_model()
    }
}

/// A residual trained (`learn::train`, the deployed held window) on simulated
/// calm-water recordings, where the only mismatch is the hull (Table I "Sim"
/// against "Model": 2/3 the mass, 1.5x the damping), against the analytic
/// residual of that known difference, on states the simulator never produced.
///
/// - The held-out trajectories come from another generator: the tests' own
///   hand-written vessel (`common::Vessel`) with the Sim hull, driven by a fresh
///   random-walk excitation; the windows are built here by hand.
/// - Values: the residual of eq. 19 the hull difference gives at each held-out
///   `(q, f)`, `(rk4_sim(q, f) - rk4_model(q, f))[u, v, r] / dt`, both from
///   the hand-written model. The learned net must be within 15 % RMS of it on
///   every axis (a net at zero is 100 % off, one with a wrong sign 200 %).
/// - Input gains: for a decoupled hull `m v' = tau - d v` with `tau` held over
///   the period, the residual's gain on `tau` is, in closed form,
///   `((1 - exp(-d_s dt / m_s)) / d_s - (1 - exp(-d_m dt / m_m)) / d_m) / dt`
///   per axis (about `1/m_s - 1/m_m`: 0.026, 0.013, 0.20), and zero across
///   axes. The net's own-thrust sensitivity along `B^+ e_j` (finite
///   differences) must match within 15 % on the diagonal and stay under 20 %
///   of the diagonal across axes.
#[test]
fn a_trained_residual_learns_the_known_hull_difference() {
    let spec = spec("asv.toml");
    let layout = learn::layout_of(&spec).unwrap();
    assert_eq!(layout.features, ["u", "v", "r", "f1", "f2", "f3", "f4"]);
    assert_eq!(layout.outputs, ["surge", "sway", "yaw"]);
    let (dt, history) = (spec.dt, layout.history);
    // The simulator's truth is Table I "Sim" with ideal thrusters; calm water
    // and no sensor noise leave the hull as the only mismatch.
    let mut sc = Scenario::paper();
    let sim_hull = table_i_sim_hull();
    assert_eq!(sc.vessel.mass, sim_hull.mass);
    assert_eq!(sc.vessel.damping, sim_hull.damping);
    assert_eq!((sc.vessel.damping_quadratic, sc.vessel.a, sc.vessel.b), ([0.0; 3], 0.45, 0.9));
    assert_eq!(sc.vessel.actuators, sim::vessel::Actuators::default());
    assert_eq!(sc.simulation.substeps, sim_hull.substeps);
    assert!(!sc.noise.enabled);
    sc.waves.enabled = false;
    sc.wind.enabled = false;
    sc.current.enabled = false;
    let model_hull = common::Vessel::paper_model();
    assert_eq!(spec.dt, model_hull.dt);

    let mut nominal = learn::NominalModel::new(&spec).unwrap();
    let mut ds = learn::Dataset::new(layout.clone());
    for seed in 41..46 {
        sc.simulation.seed = seed;
        ds.add_recording(&excitation(&sc, 60.0, seed), &format!("run{seed}"), &mut nominal).unwrap();
    }
    let cfg = learn::TrainConfig { epochs: 80, ..learn::TrainConfig::quick() };
    assert_eq!(cfg.window, learn::WindowMode::Held);
    let (w, _) = learn::train(&ds, &cfg, &Default::default(), &mut |_| {}).unwrap();

    // Held-out states from the hand-written Sim hull, from rest.
    let b = sim::vessel::thrust_matrix(0.45, 0.9).map(|row| row.to_vec());
    let pinv = sim::excitation::pseudo_inverse(&b);
    let kind = sim::excitation::Kind::RandomWalk { intensity: [3.0, 3.0, 0.6], decay: 0.3 };
    let mut ex = sim::excitation::Excitation::new(kind, &b, 6.0, 9_001);
    let (mut q, mut states, mut inputs) = ([0.0; 6], vec![], vec![]);
    for _ in 0..400 {
        let f = ex.next(dt);
        states.push(q);
        q = sim_hull.rk4(&q, &f, &[], None);
        inputs.push(f);
    }
    // The residual of eq. 19 the hull difference gives at (q, f).
    let analytic = |q: &[f64; 6], f: &[f64]| -> [f64; 3] {
        let (s, m) = (sim_hull.rk4(q, f, &[], None), model_hull.rk4(q, f, &[], None));
        std::array::from_fn(|o| (s[3 + o] - m[3 + o]) / dt)
    };
    let gain = |m: f64, d: f64| (1.0 - (-d * dt / m).exp()) / d;
    let closed_form: [f64; 3] = std::array::from_fn(|i| {
        (gain(sim_hull.mass[i][i], sim_hull.damping[i]) - gain(model_hull.mass[i][i], model_hull.damping[i])) / dt
    });
    let (mut err2, mut ref2, mut sens, mut n) = ([0.0; 3], [0.0; 3], [[0.0; 3]; 3], 0.0);
    for k in history + 1..states.len() {
        // h_{k-1}: (u, v, r, f) of samples k-1, k-2, ..., k-1-T, newest first.
        let h: Vec<f64> = (0..=history)
            .flat_map(|j| {
                let (q, f) = (&states[k - 1 - j], &inputs[k - 1 - j]);
                [q[3], q[4], q[5], f[0], f[1], f[2], f[3]]
            })
            .collect();
        let (q, f) = (&states[k - 1], &inputs[k - 1]);
        let (y, want) = (w.forward(&h), analytic(q, f));
        for o in 0..3 {
            err2[o] += (y[o] - want[o]).powi(2);
            ref2[o] += want[o].powi(2);
        }
        // The own thrust moved along B^+ e_j: a unit generalised force on axis j.
        let d = 1e-3;
        for (j, row) in sens.iter_mut().enumerate() {
            let (mut hp, mut hm) = (h.clone(), h.clone());
            for t in 0..4 {
                hp[3 + t] += d * pinv[t][j];
                hm[3 + t] -= d * pinv[t][j];
            }
            let (yp, ym) = (w.forward(&hp), w.forward(&hm));
            for o in 0..3 {
                row[o] += (yp[o] - ym[o]) / (2.0 * d);
            }
        }
        n += 1.0;
    }
    for o in 0..3 {
        let (rms_err, rms_ref) = ((err2[o] / n).sqrt(), (ref2[o] / n).sqrt());
        eprintln!("axis {o}: analytic residual RMS {rms_ref:.4}, learned off by {rms_err:.4} RMS");
        assert!(rms_ref > 0.02, "axis {o}: the hull difference gives a residual of only {rms_ref} RMS");
        assert!(rms_err < 0.15 * rms_ref, "axis {o}: learned residual off by {rms_err} RMS, analytic {rms_ref} RMS");
    }
    for i in 0..3 {
        let diag = sens[i][i] / n;
        eprintln!("gain on axis {i}: learned {diag:.5}, closed form {:.5}", closed_form[i]);
        assert!(
            (diag - closed_form[i]).abs() < 0.15 * closed_form[i],
            "axis {i}: gain {diag}, closed form {}",
            closed_form[i]
        );
        for o in (0..3).filter(|&o| o != i) {
            let cross = sens[i][o] / n;
            assert!(cross.abs() < 0.2 * closed_form[o], "force on axis {i} moves axis {o} by {cross}");
        }
    }
}
