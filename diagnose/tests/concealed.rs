//! The proof on concealed data: recordings from a simulator with truth effects
//! switched on (two minutes of random-walk excitation with per-thruster
//! dither, one minute of tracking, centimetre-level measurement noise), and
//! only the model and the recording handed to the diagnosis. Each case must
//! name exactly its families, recover their values within the tolerances of
//! `diagnose::cases`, and at least halve the held-out 5 s open-loop position
//! error; a clean recording must give no finding.
//!
//! Truths are drawn from documented ranges (not the fit's starting grids),
//! every family in every form it takes; two seeds per single case here, one
//! per pair; `cargo run --release -p diagnose --bin diagnose-sweep` runs every
//! case over more seeds and prints the pass rate per family and form.

use diagnose::cases::{run, Case, Concealed, Outcome};
use diagnose::family::Effect;

/// Seeds every case runs with here (the sweep runs more). Each seed draws
/// other truths from the case's documented ranges (`diagnose::cases::draw`)
/// and other recordings; held-out recordings use `seed + 1000`.
const SEEDS: [u64; 2] = [1, 2];

fn check_seed(case: &Case, seed: u64) -> Outcome {
    let o = run(case, seed);
    let report = format!(
        "{} seed {seed}: named {:?} forms {:?} (true {:?} {:?}), dropped {:?}, parameters {:?}, open loop 5 s {:.3} -> {:.3} m, one-step {:?} -> {:?}, mismatch {}",
        case.name,
        o.named,
        o.forms,
        case.effects.iter().map(|e| e.id()).collect::<Vec<_>>(),
        case.forms(),
        o.dropped,
        o.parameters,
        o.open_loop.0,
        o.open_loop.1,
        o.one_step.0,
        o.one_step.1,
        o.mismatch
    );
    if !case.excluded_forms.is_empty() {
        assert!(o.passed(case), "a truth outside the library must be named without hull changes: {report}");
        if !o.dropped.is_empty() {
            assert!(
                o.explanations.iter().any(|e| e.contains("dropped as compensation")),
                "the explanation must say a hull change was dropped: {:?}",
                o.explanations
            );
        }
        return o;
    }
    assert!(o.set_correct, "wrong families: {report}");
    assert!(o.forms_correct, "wrong form: {report}");
    for (effect, parameter, truth, fitted, within) in &o.parameters {
        assert!(within, "{effect}.{parameter} = {fitted} but the truth is {truth}: {report}");
    }
    assert!(o.extra_parameters.is_empty(), "parameters the truth does not change: {:?}: {report}", o.extra_parameters);
    assert!(o.improves(case), "the held-out fit does not improve enough: {report}");
    assert!(o.passed(case), "{report}");
    o
}

fn check(case: &Case) -> Vec<Outcome> {
    SEEDS.iter().map(|&seed| check_seed(case, seed)).collect()
}

macro_rules! single {
    ($($name:ident: $effect:expr,)*) => {$(
        #[test]
        fn $name() {
            check(&Case::single($effect));
        }
    )*};
}

single! {
    quadratic_damping_is_found: Effect::QuadraticDamping,
    linear_damping_error_is_found: Effect::LinearDampingError,
    inertia_error_is_found: Effect::InertiaError,
    added_mass_coupling_is_found: Effect::AddedMassCoupling,
    wind_is_found: Effect::Wind,
    waves_are_found: Effect::Waves,
    thruster_efficiency_is_found: Effect::ThrusterEfficiency,
    input_delay_is_found: Effect::InputDelay,
    thruster_geometry_is_found: Effect::ThrusterGeometry,
}

macro_rules! form {
    ($($name:ident: $effect:expr, $form:expr;)*) => {$(
        #[test]
        fn $name() {
            check(&Case::concealed(Concealed::form($effect, $form)));
        }
    )*};
}

form! {
    current_constant_is_found: Effect::Current, "constant";
    current_varying_is_found: Effect::Current, "varying";
    thruster_deadzone_cut_is_found: Effect::ThrusterDeadzone, "cut";
    thruster_deadzone_band_is_found: Effect::ThrusterDeadzone, "band";
    thruster_saturation_hard_is_found: Effect::ThrusterSaturation, "hard";
    thruster_saturation_smooth_is_found: Effect::ThrusterSaturation, "smooth";
    actuator_lag_first_order_is_found: Effect::ActuatorLag, "first_order";
    actuator_lag_second_order_is_found: Effect::ActuatorLag, "second_order";
    thruster_asymmetry_common_is_found: Effect::ThrusterAsymmetry, "common";
    thruster_asymmetry_per_thruster_is_found: Effect::ThrusterAsymmetry, "per_thruster";
}

macro_rules! pair {
    ($($name:ident: $a:expr, $b:expr;)*) => {$(
        #[test]
        fn $name() {
            check_seed(&Case::pair(Concealed::of($a), Concealed::of($b)), 1);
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
    linear_damping_error_and_asymmetric_thrust: Effect::LinearDampingError, Effect::ThrusterAsymmetry;
}

/// Wind, current and waves together. The wind's heading-independent part
/// pushes as a wave drift does, so the case is scored on what a recording
/// determines of the two (`diagnose::split`): the wind's direction, `N_wind`,
/// `Y_wind - X_wind` and their summed steady push; the finding must say so.
#[test]
fn wind_current_and_waves_together() {
    let case = Case::combined([Effect::Wind, Effect::Current, Effect::Waves].into_iter().map(Concealed::of).collect());
    for o in check(&case) {
        assert!(
            o.explanations.iter().any(|e| e.contains("Found with a wave drift")),
            "the wind finding must say what the recording splits: {:?}",
            o.explanations
        );
    }
}

/// Only measurement noise: no finding, no mismatch, no patch.
#[test]
fn a_clean_recording_gives_no_finding() {
    for o in check(&Case::clean()) {
        assert!(o.named.is_empty() && !o.mismatch);
    }
}

/// The paper's own case: Table I "Model" parameters against the "Sim" vessel
/// in waves, wind and current. The hull errors and the waves must be named
/// with their values; the current and the wind may be (they overlap with the
/// wave drift on a recording this long); no actuator family may be. The hull
/// errors are real here, so the compensation check must keep them.
#[test]
fn the_papers_model_against_the_sim_vessel_in_disturbances() {
    let o = check_seed(&Case::paper(), 1);
    assert!(o.dropped.is_empty(), "real hull errors dropped as compensation: {:?}", o.dropped);
}

/// Truths in forms the library before issue 14 did not have (a dead band, a
/// smooth saturation, a slowly varying current), with those forms left out of
/// the library again: the family is still named, and no compensating hull
/// change is reported with it. At seed 2 the selection finds inertia and
/// damping "errors" with the wrong-form dead-zone and saturation, and the
/// compensation check must drop them and say so (without the check they are
/// reported; `diagnose-sweep` with `DIAGNOSE_NO_COMPENSATION_CHECK=1`).
macro_rules! outside {
    ($($name:ident: $effect:expr, $form:expr, seed $seed:expr, drops $drops:expr;)*) => {$(
        #[test]
        fn $name() {
            let o = check_seed(&Case::outside(Concealed::form($effect, $form)), $seed);
            if $drops {
                assert!(!o.dropped.is_empty(), "the compensation check should have dropped hull changes: {:?}", o.named);
            }
        }
    )*};
}

outside! {
    a_dead_band_outside_the_library_brings_no_hull_change: Effect::ThrusterDeadzone, "band", seed 2, drops true;
    a_smooth_saturation_outside_the_library_brings_no_hull_change: Effect::ThrusterSaturation, "smooth", seed 2, drops true;
    a_varying_current_outside_the_library_brings_no_hull_change: Effect::Current, "varying", seed 1, drops false;
}

/// Diagnosing again with the patched model finds nothing left: the patch
/// carries the whole systematic mismatch (here a current, written as force
/// expressions over runtime parameters, so the second pass also runs the model
/// through the code generator's graph rather than the written-out force
/// balance): no family, no axis of the one-step residual above its floor.
/// What it cannot carry is the current's fast 0.01 m/s fluctuation about its
/// mean, and the prediction test sees that: the 5 s predictions miss by 1.48
/// times the floor (0.0225 against 0.0152 m over 173 windows), above the
/// 1.38 that chance allows there, so the run still reports a mismatch no
/// family explains.
#[test]
fn the_patched_model_leaves_nothing_to_find() {
    use diagnose::cases::{recordings, scenario, SIM_HULL};
    use diagnose::data::Data;
    use diagnose::model::VesselModel;
    let case = Case::single(Effect::Current);
    let (train, _) = recordings(&scenario(&case, 1).0, 1);
    let train = Data::new(&train, "train.csv", "training").unwrap();
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let first = diagnose::diagnose(&model, &train, "train.csv", None, &|_| {}).unwrap();
    assert_eq!(first.diagnosis.findings.len(), 1);
    let patched = VesselModel::parse(first.patched_source.as_deref().unwrap(), "patched.toml").unwrap();
    assert!(!patched.spec.forces.is_empty());
    let second = diagnose::diagnose(&patched, &train, "train.csv", None, &|_| {}).unwrap();
    let named: Vec<&str> = second.diagnosis.findings.iter().map(|f| f.effect).collect();
    let d = &second.diagnosis;
    assert!(named.is_empty(), "the patched model still shows {named:?}");
    assert!(d.location.axes.iter().all(|a| !a.significant), "{:?}", d.location.axes);
    let c = &d.fit.conditioned;
    assert!(d.prediction_mismatch && c.before < 1.6 * c.floor, "{c:?}");
}

/// A family left out of the library in every form (a one-form family and a
/// two-form one) is no candidate at all: the diagnosis of a recording that
/// conceals it runs and never names it. (Before, the selection asked the
/// library for the family's best form and stopped on finding none.)
#[test]
fn a_family_left_out_in_every_form_is_never_named() {
    for (effect, forms) in [(Effect::InertiaError, 1), (Effect::Current, 2)] {
        let mut case = Case::single(effect);
        case.excluded_forms = (0..forms).map(|f| (effect, f)).collect();
        let o = run(&case, 3);
        assert!(!o.named.contains(&effect.id()), "{} named although left out: {:?}", effect.id(), o.named);
    }
}

/// A truth beyond the range the fit searches is flagged, not passed off as a
/// measurement: the simulator's yaw inertia at 30 times the model's (the fit
/// searches 0.05 to 20 times) leaves the fitted `m33` at the edge, and the
/// finding says so in `at_bound` and in words. An inertia error drawn inside
/// the range (the concealed case's own) is not flagged.
#[test]
fn a_parameter_at_the_edge_of_its_search_range_is_flagged() {
    use diagnose::cases::{recordings, scenario, SIM_HULL};
    use diagnose::data::Data;
    use diagnose::model::VesselModel;
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let m33 = model.spec.mass[2][2];
    let case = Case::single(Effect::InertiaError);
    for (seed, factor) in [(4, None), (4, Some(30.0))] {
        let (mut s, _) = scenario(&case, seed);
        if let Some(f) = factor {
            s.vessel.mass[2][2] = f * m33;
        }
        let (train, _) = recordings(&s, seed);
        let train = Data::new(&train, "train.csv", "training").unwrap();
        let a = diagnose::diagnose(&model, &train, "train.csv", None, &|_| {}).unwrap();
        let inertia = a.diagnosis.findings.iter().find(|f| f.effect == "inertia_error");
        let inertia = inertia.unwrap_or_else(|| panic!("no inertia error named: {:?}", a.diagnosis.findings));
        match factor {
            None => assert!(inertia.at_bound.is_empty(), "flagged inside the range: {inertia:?}"),
            Some(_) => {
                assert_eq!(inertia.parameters["m33"], 20.0 * m33, "{inertia:?}");
                assert_eq!(inertia.at_bound, vec!["m33".to_string()], "{inertia:?}");
                assert!(inertia.explanation.contains("symptom, not a measurement"), "{}", inertia.explanation);
            }
        }
        for f in &a.diagnosis.findings {
            assert!(f.effect == "inertia_error" || f.at_bound.is_empty(), "{f:?}");
        }
    }
}
