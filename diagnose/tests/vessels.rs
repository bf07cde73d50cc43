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

/// The largest `|row . f|` over the corners of the box `lower..upper`, by
/// enumerating all 2^K corners (a linear function's extremes over a box sit
/// at corners): an independent check of `axis_authority`'s per-thruster sum.
fn corner_authority(row: &[f64], lower: &[f64], upper: &[f64]) -> f64 {
    let k = row.len();
    (0..1u32 << k)
        .map(|corner| {
            (0..k).map(|j| row[j] * if corner >> j & 1 == 1 { upper[j] } else { lower[j] }).sum::<f64>().abs()
        })
        .fold(0.0, f64::max)
}

/// The crew's walk is scaled by each axis's authority against the paper's
/// (12 N, 12 N, 8.1 N m): by corner enumeration on both vessels, and X4's by
/// hand (four 2.5 N thrusters at 45 degrees: 4 x 2.5 cos 45 = 7.07 N in surge
/// and sway). The catamaran's sway scale is zero (no sway force).
#[test]
fn the_walk_scales_with_each_axis_authority() {
    let paper = Setup::of(Vessel::Paper);
    assert_eq!(paper.walk_scale, [1.0, 1.0, 1.0]);
    let p = &paper.model.spec;
    for vessel in [Vessel::Catamaran, Vessel::X4] {
        let v = Setup::of(vessel);
        let s = &v.model.spec;
        for i in 0..3 {
            let own = corner_authority(&s.thrust_matrix[i], &s.input_lower, &s.input_upper);
            let theirs = corner_authority(&p.thrust_matrix[i], &p.input_lower, &p.input_upper);
            assert!((v.walk_scale[i] - own / theirs).abs() < 1e-12, "{} axis {i}: {:?}", vessel.id(), v.walk_scale);
        }
    }
    let x4 = Setup::of(Vessel::X4);
    let surge = 4.0 * 2.5 * std::f64::consts::FRAC_1_SQRT_2 / 12.0;
    assert!(
        (x4.walk_scale[0] - surge).abs() < 1e-12 && (x4.walk_scale[1] - surge).abs() < 1e-12,
        "{:?}",
        x4.walk_scale
    );
    assert_eq!(Setup::of(Vessel::Catamaran).walk_scale[1], 0.0);
}

/// The training campaign is long enough for the hull: ten of its slowest
/// time constants where that exceeds the paper's 120 s (X4's sway,
/// 33.8 kg / 0.88965 kg/s = 38.0 s, gives 380 s), and the recording is that
/// long plus the 60 s of tracking.
#[test]
fn the_campaign_spans_ten_slowest_time_constants() {
    assert_eq!(Setup::of(Vessel::X4).excitation, 380.0);
    assert_eq!(Setup::of(Vessel::Catamaran).excitation, 120.0);
    let v = Setup::of(Vessel::X4);
    let (s, _) = diagnose::cases::scenario(&Case::clean().on(Vessel::X4), 2);
    let (train, heldout) = diagnose::cases::vessel_recordings(&v, &s, 2);
    assert_eq!(train.samples.len(), ((380.0 + 60.0) / 0.1f64).round() as usize);
    assert_eq!(heldout.samples.len(), ((60.0 + 60.0) / 0.1f64).round() as usize);
}

/// A slowly varying current (speed and direction correlated over 50 s) on
/// X4's 440 s recording: the varying form has a knot every 36 s (13 knots; a
/// 180 s recording keeps 6) and cross-validation a fold per knot interval, and
/// the diagnosis names it, its mean within the case's tolerances of the mean of
/// the simulator's own current, replayed from the recording's commands. With 6
/// knots and 5 folds over 440 s (88 s apart) it named a wind, a thruster
/// efficiency step and an inertia error instead. How closely the knots follow
/// the current is printed, not asserted: X4's linear damping (0.72 kg/s in
/// surge) turns a 0.1 m/s current into 0.07 N, so its changes over a knot
/// interval barely show in the forces (seed 1: the knots miss the current by
/// 0.019 m/s RMS where it varies by 0.040 m/s about its mean; 0.034 m/s with
/// the crew's heading hold before its wave filter).
#[test]
fn x4_varying_current_is_named_over_a_long_recording() {
    assert_eq!(diagnose::family::current_knots(179.9), 6);
    assert_eq!(diagnose::family::current_knots(439.9), 13);
    assert_eq!((diagnose::fit::folds(179.9), diagnose::fit::folds(439.9)), (5, 12));
    let case = Case::concealed(Concealed::form(Effect::Current, "varying")).on(Vessel::X4);
    let setup = Setup::of(Vessel::X4);
    let seed = 1;
    let (s, truths) = diagnose::cases::scenario(&case, seed);
    let (train, _) = diagnose::cases::vessel_recordings(&setup, &s, seed);
    // The simulator's current at each sample, replayed through the recorded commands.
    let mut world = sim::scenario::Simulator::new(&s, [0.0; 6]);
    let mut truth = Vec::with_capacity(train.samples.len());
    for sample in &train.samples {
        let q = world.state();
        assert!((q[0] - sample.q[0]).abs() < 0.1 && (q[1] - sample.q[1]).abs() < 0.1, "the replay is the recording");
        let (speed, direction) = (world.disturbances.current_speed(), world.disturbances.current_direction());
        truth.push([speed * direction.cos(), speed * direction.sin()]);
        world.step(&sample.f);
    }
    let data = diagnose::data::Data::new(&train, "train.csv", "training").unwrap();
    let a = diagnose::diagnose_with(&setup.model, &data, "train.csv", None, &[], &|_| {}).unwrap();
    let named: Vec<&str> = a.diagnosis.findings.iter().map(|f| f.effect).collect();
    let term =
        a.terms.iter().find(|t| t.effect == Effect::Current).unwrap_or_else(|| panic!("no current in {named:?}"));
    assert_eq!((term.form, term.theta.len()), (1, 26), "the varying form with 13 knots, in {named:?}");
    let n = data.intervals();
    let mean: [f64; 2] = std::array::from_fn(|c| truth[..n].iter().map(|v| v[c]).sum::<f64>() / n as f64);
    let finding = a.diagnosis.findings.iter().find(|f| f.effect == "current").unwrap();
    let tolerance = |p: &str| truths.iter().find(|t| t.parameter == p).unwrap().tolerance;
    let (speed, direction) = (finding.parameters["speed"], finding.parameters["direction"]);
    let (true_speed, true_direction) = (mean[0].hypot(mean[1]), mean[1].atan2(mean[0]));
    let (mut error, mut spread) = (0.0, 0.0);
    for (k, v) in truth[..n].iter().enumerate() {
        let fit = diagnose::family::current_at(term, k, n);
        error += (fit[0] - v[0]).powi(2) + (fit[1] - v[1]).powi(2);
        spread += (mean[0] - v[0]).powi(2) + (mean[1] - v[1]).powi(2);
    }
    eprintln!(
        "named {named:?}; mean {speed:.4} m/s towards {direction:.3} rad for the simulator's {true_speed:.4} m/s towards {true_direction:.3} rad; the knots miss the current by {:.4} m/s RMS, which varies by {:.4} m/s about its mean",
        (error / n as f64).sqrt(),
        (spread / n as f64).sqrt()
    );
    assert!((speed - true_speed).abs() < tolerance("speed"), "speed {speed} for {true_speed}");
    assert!(
        sim::metrics::wrap(direction - true_direction).abs() < tolerance("direction"),
        "direction {direction} for {true_direction}"
    );
}

/// A replacement by unexplained terms whose patched model runs away in open
/// loop is not kept: on the catamaran's whole truth, seed 4, the sparse
/// regression's yaw moment `806 v r` (with `|v| r` in surge) fitted the
/// one-step forces better than the families, and the patched model diverged
/// in every 5 s window of the held-out recording. The families stay, and the
/// patched model's open-loop error is finite and lower than the given model's.
#[test]
fn a_replacement_whose_model_runs_away_is_not_kept() {
    let case = Case::truth(Vessel::Catamaran);
    let o = run(&case, 4);
    let r = format!("named {:?}, open loop 5 s {:.3} -> {:.3} m", o.named, o.open_loop.0, o.open_loop.1);
    eprintln!("{r}");
    assert!(!o.named.contains(&"unexplained_terms"), "{r}");
    assert!(o.open_loop.1.is_finite() && o.open_loop.1 < o.open_loop.0, "{r}");
}
