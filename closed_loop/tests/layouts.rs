//! The closed loop for other thruster layouts than the paper's four: a
//! twin-propeller boat (K = 2, no sway force) and a six-thruster vessel, each a
//! spec and a scenario with the same layout, run with the generic solver (no
//! generated crate to build), and the check that refuses mismatched counts.

use closed_loop::{run, Feedforward, GenericController, RunOptions};
use sim::scenario::Scenario;

/// The twin: propellers at y = -0.4 m (f1) and +0.4 m (f2), pointing forward.
const TWIN: &str = "layout = [{ x = 0.0, y = -0.4, angle_deg = 0.0 }, { x = 0.0, y = 0.4, angle_deg = 0.0 }]\n";

/// Six thrusters: a surge pair, a sway pair and two at 45 degrees.
const SIX: &str =
    "layout = [\n  { x = 0.0, y = -0.25, angle_deg = 0.0 },\n  { x = 0.0, y = 0.25, angle_deg = 0.0 },\n  \
                   { x = 0.4, y = 0.0, angle_deg = 90.0 },\n  { x = -0.4, y = 0.0, angle_deg = 90.0 },\n  \
                   { x = 0.3, y = 0.2, angle_deg = 45.0 },\n  { x = -0.3, y = -0.2, angle_deg = -135.0 },\n]\n";

/// The paper's W_Q.
const PAPER_WEIGHTS: &str = "20.0, 20.0, 5.0, 40.0, 40.0, 20.0";

/// A Table I "Model" hull spec with the thrusters `layout` (K of them), horizon
/// 20, and the state weights `state`.
fn spec(name: &str, layout: &str, k: usize, state: &str) -> codegen::Spec {
    let list = |v: &str| vec![v; k].join(", ");
    let src = format!(
        "[solver]\nname = \"{name}\"\nhorizon = 20\ndt = 0.1\nintegrator = \"rk4\"\nsubsteps = 1\nqp = \"active_set\"\n\
         [vehicle]\nmass = [18.0, 36.0, 2.25]\ndamping = [4.0, 5.33, 0.90]\n[vehicle.thrusters]\n{layout}\
         [cost]\nstate = [{state}]\ninput = [{}]\nterminal = [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]\n\
         [bounds.input]\nlower = [{}]\nupper = [{}]\n",
        list("1.0"),
        list("-6.0"),
        list("6.0")
    );
    codegen::Spec::parse(&src, &format!("{name}.toml")).unwrap_or_else(|e| panic!("{}", e.render()))
}

/// Calm water, no noise, the controller's own hull as the truth, the same
/// layout; errors counted from 5 s on, the start `offset` m off the path; the
/// heading along the path (`heading = "path"`: the course reference, the
/// default for the twin, is `tests/course.rs`').
fn scenario(layout: &str, duration: f64, offset: f64) -> Scenario {
    let src = format!(
        "[simulation]\nduration = {duration}\nconvergence_time = 5.0\nstart_offset = {offset}\n\
         [vessel]\nmass = [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]]\ndamping = [4.0, 5.33, 0.90]\n\
         [vessel.thrusters]\n{layout}[waves]\nenabled = false\n[wind]\nenabled = false\n[current]\nenabled = false\n\
         [reference]\nheading = \"path\"\n"
    );
    Scenario::parse(&src, "layout.toml").unwrap_or_else(|e| panic!("{e}"))
}

/// What every run of K thrusters must hold: K numbers per step everywhere, the
/// bounds, the recording's header count, and F_RMS of eq. 35 recomputed here.
fn check_run(r: &closed_loop::Run, k: usize) {
    let steps = r.t.len();
    assert_eq!((r.nu, r.commands.len(), r.recording.nu()), (k, steps * k, k));
    assert!(r.commands.iter().all(|f| f.abs() <= 6.0 + 1e-9));
    let mean_square = r.commands.iter().map(|f| f * f).sum::<f64>() / steps as f64;
    assert!((r.metrics.f_rms - mean_square.sqrt()).abs() < 1e-12);
    let bands = r.metrics.f_rms_bands.iter().map(|b| b * b).sum::<f64>();
    assert!((bands - mean_square).abs() < 1e-9, "the bands' squares add up to F_RMS^2");
    for (s, row) in r.recording.samples.iter().zip(r.command_rows()) {
        assert_eq!(s.f, row);
    }
}

/// The twin follows the sinusoid with the heading along the path: both
/// feedforwards (the Table I form's least-squares allocation and the model's
/// least-squares equilibrium) keep it within 10 cm of the path.
///
/// Not the millimetres of a fully actuated vessel: the reference (heading on
/// the tangent, no sway) is not a motion this boat can make in a turn. With
/// no sway force it slips sideways at `v = -m11 u r / d22` (5 cm/s at the
/// sinusoid's crests, a quarter of the forward speed), so holding the path
/// means heading off the tangent, which the heading weight resists; the MPC
/// settles between the two.
#[test]
fn a_twin_propeller_boat_tracks_the_sinusoid() {
    // The sway velocity weighted lightly: a boat without sway force slips
    // sideways in a turn (v = -m11 u r / d22) and must crab to hold the path.
    let spec = spec("twin", TWIN, 2, "20.0, 20.0, 2.0, 10.0, 1.0, 10.0");
    let sc = scenario(TWIN, 15.0, 0.0);
    for feedforward in [Feedforward::TableI, Feedforward::Model] {
        let mut c = GenericController::new(&spec).unwrap();
        let r = run(&spec, &sc, &mut c, RunOptions { feedforward, ..Default::default() }).unwrap();
        check_run(&r, 2);
        let d = r.metrics.mean_distance_error;
        let h = r.metrics.mean_heading_error;
        eprintln!("{feedforward:?}: distance {d} m, heading {h} rad");
        assert!(d < 0.1 && h < 0.06, "{feedforward:?}: distance {d} m, heading {h} rad");
        assert!(r.fallbacks == 0, "{feedforward:?}: {} fallbacks", r.fallbacks);
    }
}

/// Six thrusters, fully actuated with three redundant directions: tracks the
/// exact model as closely as the paper's four do.
#[test]
fn a_six_thruster_vessel_tracks_the_sinusoid() {
    let spec = spec("six", SIX, 6, PAPER_WEIGHTS);
    let sc = scenario(SIX, 10.0, 0.0);
    let mut c = GenericController::new(&spec).unwrap();
    let r = run(&spec, &sc, &mut c, RunOptions::default()).unwrap();
    check_run(&r, 6);
    let d = r.metrics.mean_distance_error;
    eprintln!("six: distance {d} m");
    assert!(d < 0.01, "distance {d} m on the exact model");
}

/// A spec and a scenario with different thruster counts are refused before
/// anything runs, with both counts and where each comes from.
#[test]
fn mismatched_thruster_counts_are_refused() {
    let twin = spec("twin", TWIN, 2, PAPER_WEIGHTS);
    let mut c = GenericController::new(&twin).unwrap();
    let e = run(&twin, &Scenario::paper(), &mut c, RunOptions::default()).unwrap_err();
    assert!(matches!(e, closed_loop::Error::Mismatch(_)), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("`twin` has 2 thrusters") && msg.contains("has 4 (the paper's four from vessel.a and vessel.b"),
        "{msg}"
    );
    let e = closed_loop::check_thrusters(&spec("six", SIX, 6, PAPER_WEIGHTS), &scenario(TWIN, 1.0, 0.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("has 6 thrusters") && e.contains("has 2 (the entries of [vessel.thrusters] layout)"), "{e}");
}
