//! The diagnosis reaches the control loop, proved in closed loop: for
//! concealed effects of several families, on one truth scenario and seed,
//! 1. record a campaign (`sim::campaign`, what `asv excite --kind campaign` writes),
//! 2. diagnose it against the model that lacks the effect (`asv diagnose`),
//! 3. track the paper's sinusoid with the patched spec (`asv track --spec <patched>`),
//! and the mean tracking error must drop against the unpatched spec.
//!
//! The truth scenario is calm water (no waves, no wind, no current) with the
//! centimetre measurement noise on, so that the concealed effect is the main
//! mismatch; the current and wind families switch on only their own effect.
//! The model is the Table I "Sim" hull (`diagnose/tests/fixtures/sim_hull.toml`):
//! the truth vessel without the concealed effect. Both runs use what `asv
//! track` uses: the spec's generated solver (a patched spec is not compiled
//! into `asv`, so it is built into the solver cache and loaded), the model
//! feedforward and the delay and lag compensation.
//! Seed 1 for everything, as in `diagnose/tests/concealed.rs`.

use closed_loop::{Compensated, Feedforward, Loaded, RunOptions};
use sim::recording::Recording;
use sim::scenario::Scenario;

mod cache;

/// Tracking seconds per run (the first 20 s are the convergence time the metrics skip).
const DURATION: f64 = 80.0;
const SEED: u64 = 1;

struct Family {
    name: &'static str,
    setup: fn(&mut Scenario),
}

fn quiet(s: &mut Scenario) {
    s.waves.enabled = false;
    s.wind.enabled = false;
    s.current.enabled = false;
    s.noise.enabled = true;
}

/// Mean distance error (m) of `spec` tracking in `truth`, as `asv track` runs it.
fn track(spec: &codegen::Spec, truth: &Scenario) -> (f64, String) {
    let inner = Box::new(
        Loaded::new(&cache::library(spec), spec, solver_cache::Qp::Spec, format!("generated {}", spec.name)).unwrap(),
    );
    let mut c = Compensated::new(inner, spec).unwrap();
    let mut sc = truth.clone();
    sc.simulation.duration = DURATION;
    let options = RunOptions { feedforward: Feedforward::Model, ..RunOptions::default() };
    let run = closed_loop::run(spec, &sc, &mut c, options).unwrap();
    (run.metrics.mean_distance_error, closed_loop::Controller::name(&c))
}

fn through_csv(r: &Recording, name: &str) -> diagnose::data::Data {
    let mut bytes = Vec::new();
    r.write_csv(&mut bytes).unwrap();
    let r = Recording::read_csv(bytes.as_slice(), name).unwrap();
    diagnose::data::Data::new(&r, name, "recording").unwrap()
}

/// Before and after, in metres, and what the diagnosis named.
fn prove(family: &Family) -> (f64, f64, Vec<&'static str>) {
    let mut truth = Scenario::paper();
    truth.simulation.seed = SEED;
    quiet(&mut truth);
    (family.setup)(&mut truth);
    let (train, heldout) = diagnose::cases::recordings(&truth, SEED);
    let (train, heldout) = (through_csv(&train, "train.csv"), through_csv(&heldout, "heldout.csv"));
    let model = diagnose::model::VesselModel::parse(diagnose::cases::SIM_HULL, "sim_hull.toml").unwrap();
    let a = diagnose::diagnose(&model, &train, "train.csv", Some((&heldout, "heldout.csv")), &|_| {}).unwrap();
    let named: Vec<&'static str> = a.diagnosis.findings.iter().map(|f| f.effect).collect();
    let patched_src = a.patched_source.unwrap_or_else(|| panic!("{}: nothing patched, named {named:?}", family.name));
    let patched = codegen::Spec::parse(&patched_src, "patched.toml").unwrap_or_else(|e| panic!("{}", e.render()));
    let (before, _) = track(&model.spec, &truth);
    let (after, label) = track(&patched, &truth);
    eprintln!("{}: named {named:?}, mean distance error {before:.4} -> {after:.4} m ({label})", family.name);
    (before, after, named)
}

macro_rules! families {
    ($($test:ident: $name:literal, $setup:expr;)*) => {$(
        #[test]
        fn $test() {
            let family = Family { name: $name, setup: $setup };
            let (before, after, named) = prove(&family);
            assert!(named.contains(&$name), "{}: the diagnosis named {named:?}", $name);
            assert!(after < before, "{}: mean distance error {before} m unpatched, {after} m patched", $name);
        }
    )*};
}

families! {
    quadratic_damping_patched_tracks_better: "quadratic_damping", |s| s.vessel.damping_quadratic = [4.0, 6.0, 0.4];
    thruster_efficiency_patched_tracks_better: "thruster_efficiency", |s| s.vessel.actuators.efficiency = [0.7, 1.0, 1.0, 1.0].into();
    current_patched_tracks_better: "current", |s| {
        s.current.enabled = true;
        s.current.mean = 0.08;
        s.current.noise = 0.01;
    };
    input_delay_patched_tracks_better: "input_delay", |s| s.vessel.actuators.delay = 0.27.into();
    inertia_error_patched_tracks_better: "inertia_error", |s| s.vessel.mass = [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]];
    actuator_lag_patched_tracks_better: "actuator_lag", |s| s.vessel.actuators.lag = 0.23.into();
    wind_patched_tracks_better: "wind", |s| s.wind.enabled = true;
}
