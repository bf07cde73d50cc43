//! The library loop on its own, without the CLI: what `Run` holds, the hook, the checks.

use closed_loop::{feedforward, run, Controller, Generated, GenericController, RunOptions};
use std::path::Path;

runtime::generated_model!(Nominal = asv_nominal);

fn nominal_spec() -> codegen::Spec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../specs/nominal.toml");
    let src = std::fs::read_to_string(&path).unwrap();
    codegen::Spec::parse(&src, "specs/nominal.toml").unwrap_or_else(|e| panic!("{}", e.render()))
}

/// Calm water, no noise, and the controller's own vessel as the truth.
fn exact_calm(duration: f64) -> sim::scenario::Scenario {
    let src = "[vessel]\nmass = [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]]\ndamping = [4.0, 5.33, 0.90]\n\
               [waves]\nenabled = false\n[wind]\nenabled = false\n[current]\nenabled = false\n";
    let mut sc = sim::scenario::Scenario::parse(src, "calm.toml").unwrap();
    sc.simulation.duration = duration;
    sc
}

fn generated() -> Generated<Nominal> {
    let settings = runtime::Settings::for_model::<Nominal>();
    Generated::<Nominal>::new(settings, "generated asv_nominal".into()).unwrap()
}

#[test]
fn exact_model_run_is_logged_and_tracks() {
    let spec = nominal_spec();
    let sc = exact_calm(40.0);
    let mut ctl = generated();
    let mut calls = Vec::new();
    let mut hook = |step: usize, measured: &[f64], x_ref: &[f64], u_ref: &[f64], c: &dyn Controller| {
        assert_eq!(x_ref.len(), (spec.horizon + 1) * 6);
        assert_eq!(u_ref.len(), spec.horizon * 4);
        assert!(c.last_guess().is_some());
        calls.push((step, measured.to_vec()));
        Ok(())
    };
    let options = RunOptions { on_step: Some(&mut hook), ..RunOptions::default() };
    let r = run(&spec, &sc, &mut ctl, options).unwrap();
    let steps = 400;
    assert_eq!((r.t.len(), r.states.len(), r.reference.len(), r.command_rows().len()), (steps, steps, steps, steps));
    assert_eq!(r.recording.samples.len(), steps);
    assert!((r.recording.dt - 0.1).abs() < 1e-12);
    // The hook saw every step, with the state the controller was given.
    assert_eq!(calls.len(), steps);
    assert!(calls.iter().enumerate().all(|(k, (step, q))| *step == k && *q == r.recording.samples[k].q));
    assert!(r.commands.len() == steps * r.nu && r.commands.iter().all(|f| f.abs() <= 6.0));
    assert_eq!(r.fallbacks, 0);
    assert!(r.step_time_median_us > 0.0 && r.step_time_max_us >= r.step_time_median_us);
    let d = r.metrics.mean_distance_error;
    assert!(d < 0.01, "mean distance error {d} m on the exact model");
}

#[test]
fn generic_controller_runs_the_same_loop() {
    let spec = nominal_spec();
    let sc = exact_calm(2.0);
    let mut generic = GenericController::new(&spec).unwrap();
    let g = run(&spec, &sc, &mut generic, RunOptions::default()).unwrap();
    let mut ctl = generated();
    let r = run(&spec, &sc, &mut ctl, RunOptions::default()).unwrap();
    assert_eq!(g.command_rows().len(), 20);
    // The same problem solved by both: the same commands up to solver tolerances.
    for (a, b) in g.commands.iter().zip(&r.commands) {
        assert!((a - b).abs() < 1e-3, "generic {a} vs generated {b}");
    }
}

#[test]
fn hook_errors_and_bad_setups_end_the_run() {
    let spec = nominal_spec();
    let mut sc = exact_calm(2.0);
    let mut hook = |step: usize, _: &[f64], _: &[f64], _: &[f64], _: &dyn Controller| {
        if step == 3 {
            Err(closed_loop::Error::Hook("stop at 3".into()))
        } else {
            Ok(())
        }
    };
    let options = RunOptions { on_step: Some(&mut hook), ..RunOptions::default() };
    let err = run(&spec, &sc, &mut generated(), options).unwrap_err();
    assert!(matches!(err, closed_loop::Error::Hook(_)) && err.to_string() == "stop at 3", "{err:?}");
    sc.simulation.dt = 0.05;
    let err = run(&spec, &sc, &mut generated(), RunOptions::default()).unwrap_err();
    assert!(matches!(err, closed_loop::Error::Mismatch(_)) && err.to_string().contains("differ"), "{err}");
}

#[test]
fn feedforward_is_within_the_bounds() {
    let spec = nominal_spec();
    let path = sim::reference::Sinusoid::new(Default::default(), 100.0);
    for k in 0..100 {
        let f = feedforward(&spec, &path, k as f64);
        assert_eq!(f.len(), 4);
        assert!(f.iter().enumerate().all(|(c, f)| (spec.input_lower[c]..=spec.input_upper[c]).contains(f)));
    }
}

#[test]
fn the_dataset_recipe_file_is_the_built_in_default() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/paper.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let parsed = closed_loop::dataset::DatasetConfig::parse(&text, "datasets/paper.toml").unwrap();
    assert_eq!(parsed, closed_loop::dataset::DatasetConfig::default());
}

#[test]
fn dataset_runs_draw_their_conditions_from_the_ranges_and_keep_the_vessel() {
    let cfg = closed_loop::dataset::DatasetConfig::default();
    let base = sim::scenario::Scenario::paper();
    let mut seen_dirs = Vec::new();
    for i in 0..50 {
        let (s, kind, c) = closed_loop::dataset::run_scenario(&base, &cfg, i);
        assert_eq!(s.simulation.seed, cfg.seed + i as u64);
        assert_eq!(kind, cfg.kinds[i % cfg.kinds.len()]);
        assert_eq!(s.vessel, base.vessel);
        let r = &cfg.ranges;
        assert!(c.wind_speed >= r.wind_speed[0] && c.wind_speed <= r.wind_speed[1]);
        assert!(c.current_mean >= r.current_mean[0] && c.current_mean <= r.current_mean[1]);
        assert!(c.wave_force_noise >= r.wave_force_noise[0] && c.wave_force_noise <= r.wave_force_noise[1]);
        assert!(c.wind_direction.abs() <= std::f64::consts::PI);
        seen_dirs.push(c.wind_direction);
        // Reproducible from the seed.
        assert_eq!(closed_loop::dataset::run_scenario(&base, &cfg, i).2, c);
    }
    // Directions cover the circle (50 uniform draws leave no half-plane empty).
    assert!(seen_dirs.iter().any(|d| *d > 1.5) && seen_dirs.iter().any(|d| *d < -1.5));
}

/// The walk runs take `[dataset] walk_intensity`: the walk is linear in its
/// intensity (the same seeded draws), so with the bounds out of reach doubling
/// the intensity doubles every command exactly, and the default is eq. 32's walk
/// of `Kind::WALK`.
#[test]
fn dataset_walk_intensity_scales_the_walk() {
    use closed_loop::dataset::{record_run, DatasetConfig, RunKind};
    let spec = codegen::Spec::parse(
        &std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../specs/nominal.toml"))
            .unwrap(),
        "nominal.toml",
    )
    .unwrap();
    let base = sim::scenario::Scenario::paper();
    let never = || -> Result<Box<dyn closed_loop::Controller>, closed_loop::Error> {
        unreachable!("walk runs need no controller")
    };
    let record = |intensity: [f64; 3]| {
        let cfg = DatasetConfig {
            kinds: vec![RunKind::Walk],
            walk_intensity: intensity,
            duration: 20.0,
            ..Default::default()
        };
        record_run(&spec, &base, &cfg, 0, &never).unwrap().0
    };
    let (small, double) = (record([0.1, 0.1, 0.02]), record([0.2, 0.2, 0.04]));
    let mut largest: f64 = 0.0;
    for (a, b) in small.samples.iter().zip(&double.samples) {
        for (fa, fb) in a.f.iter().zip(&b.f) {
            assert!((fb - 2.0 * fa).abs() <= 1e-12 * fa.abs().max(1.0), "{fb} vs 2 x {fa}");
            largest = largest.max(fb.abs());
        }
    }
    assert!(largest > 0.05 && largest < 6.0, "the walk moved ({largest} N) and stayed inside the bounds");
    assert_eq!(
        sim::excitation::Kind::WALK,
        sim::excitation::Kind::RandomWalk {
            intensity: DatasetConfig::default().walk_intensity,
            decay: DatasetConfig::default().walk_decay
        }
    );
    let bad = "[dataset]\nwalk_intensity = [1.0, -1.0, 0.0]\n";
    let e = DatasetConfig::parse(bad, "bad.toml").unwrap_err().to_string();
    assert!(e.contains("walk_intensity") && e.contains("bad.toml"), "{e}");
}
