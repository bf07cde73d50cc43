//! A thruster lag in the vessel, against the training targets and the net.
//!
//! - [`ActingThrust`] is the mean over each period of the first-order lag
//!   `T f_dot = f_c - f`, checked against a fine Euler integration of that ODE.
//! - A vessel that is the spec's hull with only a lag: measured against the
//!   commands, the targets carry the lag; against the thrust the spec's
//!   `actuator_lag` makes of them, they vanish (the RK4 error is left).
//! - `masked_own` with a thrust: the trained net does not read the own
//!   sample's thrust (its first-layer weights there are zero), and the
//!   settings that cannot work are refused.

use learn::{layout_of, ActingThrust, Dataset, NominalModel, TrainConfig};
use rand::{Rng, SeedableRng};
use sim::scenario::Scenario;

fn spec(extra: &str) -> codegen::Spec {
    let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../asv.toml")).unwrap();
    codegen::Spec::parse(&format!("{src}\n{extra}"), "asv.toml").unwrap()
}

#[test]
fn acting_thrust_is_the_period_mean_of_the_lag() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    for _ in 0..20 {
        let (lag, dt) = (rng.random_range(0.05..0.6), 0.1);
        let mut acting = ActingThrust::new(lag, dt);
        let commands: Vec<[f64; 2]> =
            (0..30).map(|_| [rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0)]).collect();
        // The lag starts at the first command held (as ActingThrust takes it).
        let mut f = commands[0];
        let n = 20_000;
        let h = dt / n as f64;
        for c in &commands {
            let mut sum = [0.0; 2];
            for _ in 0..n {
                for k in 0..2 {
                    let next = f[k] + h * (c[k] - f[k]) / lag;
                    sum[k] += 0.5 * (f[k] + next) * h;
                    f[k] = next;
                }
            }
            let mean = acting.period(c);
            for k in 0..2 {
                let want = sum[k] / dt;
                assert!((mean[k] - want).abs() < 1e-4 * (1.0 + want.abs()), "lag {lag}: {} vs {want}", mean[k]);
            }
        }
    }
    // Without a lag the command is the thrust.
    let mut none = ActingThrust::new(0.0, 0.1);
    assert_eq!(none.period(&[1.5, -2.0]), &[1.5, -2.0]);
}

#[test]
fn targets_vanish_on_a_lagged_hull_when_the_spec_carries_the_lag() {
    // The truth is the spec's hull in calm water with a 0.3 s propeller lag.
    let mut sc = Scenario::paper();
    sc.vessel.mass = [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]];
    sc.vessel.damping = [4.0, 5.33, 0.9];
    sc.vessel.actuators.lag = 0.3.into();
    sc.waves.enabled = false;
    sc.wind.enabled = false;
    sc.current.enabled = false;
    let kind = sim::excitation::Kind::RandomWalk { intensity: [3.0, 3.0, 0.6], decay: 0.3 };
    let b = sim::vessel::thrust_matrix(0.45, 0.9).map(|row| row.to_vec());
    let rec = sim::excitation::record(&sc, &b, kind, 6.0, 30.0, 5).unwrap();
    let rms_with = |spec: &codegen::Spec, lag: Option<f64>| {
        let mut nominal = NominalModel::new(spec).unwrap();
        if let Some(l) = lag {
            nominal = nominal.with_lag(l);
        }
        let mut ds = Dataset::new(layout_of(spec).unwrap());
        ds.add_recording(&rec, "lagged", &mut nominal).unwrap();
        (ds.targets.iter().map(|v| v * v).sum::<f64>() / ds.targets.len() as f64).sqrt()
    };
    let rms = |spec: &codegen::Spec| rms_with(spec, None);
    let blind = rms(&spec(""));
    let aware = rms(&spec("[parameters]\nactuator_lag = { default = 0.3 }\n"));
    // `[train] actuator_lag` on a spec without the parameter measures the same targets.
    assert_eq!(rms_with(&spec(""), Some(0.3)), aware);
    assert!(blind > 0.05, "RMS target {blind} with the lag left out of the spec");
    assert!(aware < 0.02 * blind, "RMS target {aware} with the lag in the spec ({blind} without)");
}

#[test]
fn a_masked_own_thrust_is_not_read() {
    let spec = spec("");
    let layout = layout_of(&spec).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let mut ds = Dataset::new(layout.clone());
    ds.sources = (0..5).map(|g| format!("run_{g}")).collect();
    let ni = layout.inputs();
    for i in 0..500 {
        let h: Vec<f64> = (0..ni).map(|_| rng.random_range(-1.0..1.0)).collect();
        // The target depends on the own thrust f1 (column 3) and a past one.
        ds.targets.extend_from_slice(&[h[3] + h[10], 0.0, 0.0]);
        ds.inputs.extend_from_slice(&h);
        ds.groups.push(i % 5);
    }
    let own: Vec<String> = ["u", "v", "r", "f1", "f2", "f3", "f4"].iter().map(|s| s.to_string()).collect();
    let cfg = TrainConfig { epochs: 3, masked_own: Some(own), ..TrainConfig::quick() };
    let (w, _) = learn::train(&ds, &cfg, &Default::default(), &mut |_| {}).unwrap();
    let l0 = &w.folded()[0];
    for o in 0..l0.n_out {
        assert!(l0.w[o * ni..o * ni + 7].iter().all(|&x| x == 0.0), "own-sample weights of unit {o} not zero");
        assert!(l0.w[o * ni + 7..(o + 1) * ni].iter().any(|&x| x != 0.0));
    }
    assert_eq!(w.extra["masked_own_features"], r#"["u","v","r","f1","f2","f3","f4"]"#);
    // A held net must keep its own velocities masked; a rolling net reads its own thrust.
    let held = TrainConfig { masked_own: Some(vec!["f1".into()]), ..TrainConfig::quick() };
    assert_eq!(held.validate(&layout).unwrap_err().key, vec!["masked_own"]);
    let rolling =
        TrainConfig { window: learn::WindowMode::Rolling, masked_own: Some(vec!["f1".into()]), ..TrainConfig::quick() };
    assert!(rolling.validate(&layout).unwrap_err().message.contains("rolling"));
    let negative = TrainConfig { actuator_lag: Some(-0.1), ..TrainConfig::quick() };
    assert_eq!(negative.validate(&layout).unwrap_err().key, vec!["actuator_lag"]);
    let unknown = TrainConfig { masked_own: Some(vec!["w".into()]), ..TrainConfig::quick() };
    assert!(unknown.validate(&layout).unwrap_err().message.contains("`w`"));
}
