//! The concealed-data proof on the two other vessels, end to end and cheap:
//! the catamaran's spec against a clean recording of itself (no finding) and
//! with a concealed per-thruster efficiency loss, and X4's clean recording, each
//! through the vessel's own crew and campaign (`diagnose::cases::Setup`), the
//! recordings crossing over as CSV. `diagnose-sweep --vessel catamaran|x4` runs
//! every case over more seeds.

use diagnose::cases::{run, Case, Concealed, Setup, Vessel};
use diagnose::family::Effect;

fn check(case: &Case, seed: u64) {
    let o = run(case, seed);
    let report = format!(
        "{} on {} seed {seed}: named {:?} forms {:?}, parameters {:?}, extra {:?}, open loop 5 s {:.3} -> {:.3} m, mismatch {}",
        case.name,
        case.vessel.id(),
        o.named,
        o.forms,
        o.parameters,
        o.extra_parameters,
        o.open_loop.0,
        o.open_loop.1,
        o.mismatch
    );
    eprintln!("{report}");
    assert!(o.passed(case), "{report}");
}

#[test]
fn catamaran_clean_recording_gives_no_finding() {
    check(&Case::clean().on(Vessel::Catamaran), 1);
}

#[test]
fn catamaran_efficiency_loss_is_named_on_its_propeller() {
    check(&Case::concealed(Concealed::of(Effect::ThrusterEfficiency)).on(Vessel::Catamaran), 1);
}

#[test]
fn x4_clean_recording_gives_no_finding() {
    check(&Case::clean().on(Vessel::X4), 1);
}

/// The vessel's campaign stays within the spec's own bounds (the catamaran's
/// are asymmetric), moves the hull, and its scales follow the vessel: the
/// catamaran's 186.4 N range is 15.5 times the paper's 12 N and its yaw
/// authority 73.6 N m is 9.1 times the paper's 8.1 N m.
#[test]
fn a_vessel_campaign_respects_its_bounds_and_scales() {
    let v = Setup::of(Vessel::Catamaran);
    assert!((v.range - 186.4).abs() < 1e-9 && (v.thrust_scale - 186.4 / 12.0).abs() < 1e-12, "{}", v.range);
    assert!((v.yaw_scale - 0.395 * 186.4 / 8.1).abs() < 1e-9, "{}", v.yaw_scale);
    assert!((v.model.thrust_scale() - 119.7 / 6.0).abs() < 1e-12);
    let (s, _) = diagnose::cases::scenario(&Case::clean().on(Vessel::Catamaran), 3);
    let (train, _) = diagnose::cases::vessel_recordings(&v, &s, 3);
    let (lo, hi) = (-66.7, 119.7);
    assert!(train.samples.iter().all(|x| x.f.iter().all(|&f| (lo..=hi).contains(&f))));
    // Both ends of the asymmetric range are used, and the boat moves and turns.
    let fmin = train.samples.iter().flat_map(|x| x.f.iter().copied()).fold(f64::INFINITY, f64::min);
    let fmax = train.samples.iter().flat_map(|x| x.f.iter().copied()).fold(f64::NEG_INFINITY, f64::max);
    assert!(fmin < -20.0 && fmax > 40.0, "commands {fmin}..{fmax} N");
    let umax = train.samples.iter().map(|x| x.q[3].abs()).fold(0.0, f64::max);
    let rmax = train.samples.iter().map(|x| x.q[5].abs()).fold(0.0, f64::max);
    assert!(umax > 0.3 && rmax > 0.2, "max |u| {umax} m/s, max |r| {rmax} rad/s");
}
