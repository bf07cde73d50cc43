//! Issue 24, end to end and cheap (one seed each; `diagnose-sweep` runs
//! every case over more seeds): a thruster that loses thrust partway through
//! is named with the time of the change, a constant efficiency loss or
//! damping error is not reported as changing, and a truth no family has (surge drag cubic in the
//! speed) is reported as unexplained terms with no family in its place.

use diagnose::cases::{run, Beyond, Case, Concealed};
use diagnose::family::Effect;

fn report(case: &Case, o: &diagnose::cases::Outcome) -> String {
    format!(
        "{}: named {:?} forms {:?} dropped {:?}, parameters {:?}, extra {:?}, open loop 5 s {:.3} -> {:.3} m\n{}",
        case.name,
        o.named,
        o.forms,
        o.dropped,
        o.parameters,
        o.extra_parameters,
        o.open_loop.0,
        o.open_loop.1,
        o.explanations.join("\n")
    )
}

#[test]
fn a_thruster_losing_thrust_partway_is_named_with_the_time_of_the_change() {
    let case = Case::concealed(Concealed::form(Effect::ThrusterEfficiency, "step"));
    let o = run(&case, 1);
    let r = report(&case, &o);
    eprintln!("{r}");
    assert!(o.passed(&case), "{r}");
    assert!(o.explanations[0].contains("at t = "), "{r}");
}

/// A constant effect must not be reported as changing: a constant thruster
/// efficiency loss and a constant linear damping error, each drawn at random
/// from its documented range (`diagnose::cases::draw`) for seeds 1-3, are named
/// with the constant form and no time profile.
#[test]
fn a_constant_effect_is_not_reported_as_changing() {
    for effect in [Effect::ThrusterEfficiency, Effect::LinearDampingError] {
        let case = Case::concealed(Concealed::form(effect, "constant"));
        for seed in 1..=3 {
            let o = run(&case, seed);
            let r = format!("seed {seed}: {}", report(&case, &o));
            eprintln!("{r}");
            assert_eq!(o.named, vec![effect.id()], "{r}");
            assert_eq!(o.forms, vec![(effect.id(), "constant")], "{r}");
            assert!(o.explanations.iter().all(|e| !e.contains("at t = ") && !e.contains("%/s")), "{r}");
        }
    }
}

/// ... also when another family is found after it: a quadratic damping the
/// selection adds second, whose missing force a thrust efficiency step fitted
/// better than the constant efficiency (the recording, seed 3, on which a
/// constant efficiency loss was once reported as a step at t = 72 s).
#[test]
fn a_constant_efficiency_loss_found_with_quadratic_damping_is_not_reported_as_changing() {
    let case = Case::pair(Concealed::of(Effect::QuadraticDamping), Concealed::of(Effect::ThrusterEfficiency));
    let o = run(&case, 3);
    let r = report(&case, &o);
    eprintln!("{r}");
    assert!(o.forms.contains(&("thruster_efficiency", "constant")), "{r}");
    assert!(o.passed(&case), "{r}");
}

#[test]
fn a_truth_no_family_has_is_reported_as_unexplained_terms_not_as_hull_errors() {
    let case = Case::beyond(Beyond::CubicSurge);
    let o = run(&case, 1);
    let r = report(&case, &o);
    eprintln!("{r}");
    assert!(o.passed(&case), "{r}");
    assert_eq!(o.named, vec!["unexplained_terms"], "{r}");
    assert!(o.explanations[0].contains("surge:") && o.explanations[0].contains("u u u"), "{r}");
    // The terms are deterministic: the patched model predicts the held-out recording.
    assert!(o.open_loop.1 <= 0.5 * o.open_loop.0, "{r}");
}

/// A truth no family has and too small for the one-step residual to stand
/// out on any axis (the sway force `k D_22 v / u^2` of seed 1, where no family
/// is named and the location finds nothing): the model's 5 s predictions from
/// the estimated start still miss by more than measurement noise allows
/// (weighted 0.056 m against a 0.015 m floor), so the run reports a mismatch
/// no family explains. Before the prediction test it reported none.
#[test]
fn a_small_truth_no_family_has_is_still_a_mismatch_by_its_predictions() {
    let case = Case::beyond(Beyond::SwaySurgeSquared);
    let o = run(&case, 1);
    let r = report(&case, &o);
    eprintln!("{r}");
    assert!(o.named.is_empty() && o.mismatch, "{r}");
    let c = &o.open_loop_conditioned;
    assert!(c.exceeds_floor() && c.before > 2.0 * c.floor, "{c:?}");
    assert!(o.passed(&case), "{r}");
}
