//! The proof on concealed data: recordings from a simulator with truth effects
//! switched on (two minutes of random-walk excitation with per-thruster
//! dither, one minute of tracking, centimetre-level measurement noise), and
//! only the model and the recording handed to the diagnosis. Each case must
//! name exactly its families, recover their values within the tolerances of
//! `diagnose::cases`, and at least halve the held-out 5 s open-loop position
//! error; a clean recording must give no finding.
//!
//! One seed per case here; `cargo run --release -p diagnose --bin diagnose-sweep`
//! runs every case over more seeds.

use diagnose::cases::{run, Case, Outcome};
use diagnose::family::Effect;
use sim::scenario::Scenario;

fn check(case: &Case, extra: &[fn(&mut Scenario)]) -> Outcome {
    let o = run(case, extra, 1);
    let report = format!(
        "named {:?} (true {:?}), parameters {:?}, open loop 5 s {:.3} -> {:.3} m, mismatch {}",
        o.named,
        case.effects.iter().map(|e| e.id()).collect::<Vec<_>>(),
        o.parameters,
        o.open_loop.0,
        o.open_loop.1,
        o.mismatch
    );
    assert!(o.set_correct, "wrong families: {report}");
    for (effect, parameter, truth, fitted, within) in &o.parameters {
        assert!(within, "{effect}.{parameter} = {fitted} but the truth is {truth}: {report}");
    }
    assert!(o.extra_parameters.is_empty(), "parameters the truth does not change: {:?}: {report}", o.extra_parameters);
    if !case.effects.is_empty() {
        assert!(o.open_loop.1 <= 0.5 * o.open_loop.0, "held-out open-loop error does not halve: {report}");
    }
    assert!(o.passed(case), "{report}");
    o
}

macro_rules! single {
    ($($name:ident: $effect:expr,)*) => {$(
        #[test]
        fn $name() {
            check(&Case::single($effect), &[]);
        }
    )*};
}

single! {
    quadratic_damping_is_found: Effect::QuadraticDamping,
    linear_damping_error_is_found: Effect::LinearDampingError,
    inertia_error_is_found: Effect::InertiaError,
    added_mass_coupling_is_found: Effect::AddedMassCoupling,
    current_is_found: Effect::Current,
    wind_is_found: Effect::Wind,
    waves_are_found: Effect::Waves,
    thruster_efficiency_is_found: Effect::ThrusterEfficiency,
    thruster_deadzone_is_found: Effect::ThrusterDeadzone,
    thruster_saturation_is_found: Effect::ThrusterSaturation,
    actuator_lag_is_found: Effect::ActuatorLag,
    input_delay_is_found: Effect::InputDelay,
    thruster_geometry_is_found: Effect::ThrusterGeometry,
}

macro_rules! pair {
    ($($name:ident: $a:expr, $b:expr;)*) => {$(
        #[test]
        fn $name() {
            let (case, sa, sb) = Case::pair($a, $b);
            check(&case, &[sa, sb]);
        }
    )*};
}

pair! {
    quadratic_damping_and_a_weak_thruster: Effect::QuadraticDamping, Effect::ThrusterEfficiency;
    current_and_actuator_lag: Effect::Current, Effect::ActuatorLag;
    inertia_error_and_deadzone: Effect::InertiaError, Effect::ThrusterDeadzone;
    wind_and_hidden_saturation: Effect::Wind, Effect::ThrusterSaturation;
    thruster_geometry_and_input_delay: Effect::ThrusterGeometry, Effect::InputDelay;
    added_mass_coupling_and_linear_damping_error: Effect::AddedMassCoupling, Effect::LinearDampingError;
}

/// Only measurement noise: no finding, no mismatch, no patch.
#[test]
fn a_clean_recording_gives_no_finding() {
    let o = check(&Case::clean(), &[]);
    assert!(o.named.is_empty() && !o.mismatch);
}

/// The paper's own case: Table I "Model" parameters against the "Sim" vessel
/// in waves, wind and current. The hull errors and the waves must be named
/// with their values; the current and the wind may be (they overlap with the
/// wave drift on a recording this long); no actuator family may be.
#[test]
fn the_papers_model_against_the_sim_vessel_in_disturbances() {
    check(&Case::paper(), &[]);
}

/// Diagnosing again with the patched model finds nothing left: the patch
/// carries the whole mismatch (here a current, written as force expressions
/// over runtime parameters, so the second pass also runs the model through
/// the code generator's graph rather than the written-out force balance).
#[test]
fn the_patched_model_leaves_nothing_to_find() {
    use diagnose::cases::{recordings, scenario, SIM_HULL};
    use diagnose::data::Data;
    use diagnose::model::VesselModel;
    let case = Case::single(Effect::Current);
    let (train, _) = recordings(&scenario(&case, &[], 1), 1);
    let train = Data::new(&train, "train.csv", "training").unwrap();
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let first = diagnose::diagnose(&model, &train, "train.csv", None, &|_| {}).unwrap();
    assert_eq!(first.diagnosis.findings.len(), 1);
    let patched = VesselModel::parse(first.patched_source.as_deref().unwrap(), "patched.toml").unwrap();
    assert!(!patched.spec.forces.is_empty());
    let second = diagnose::diagnose(&patched, &train, "train.csv", None, &|_| {}).unwrap();
    let named: Vec<&str> = second.diagnosis.findings.iter().map(|f| f.effect).collect();
    assert!(named.is_empty() && !second.diagnosis.mismatch, "the patched model still shows {named:?}");
}
