//! The course-based reference (`[reference] heading = "course"`) on a boat
//! without sway force, against the analytic crab angle of a steady cross
//! current, and against the path reference (heading along the tangent).
//!
//! **The analytic crab angle.** The truth here is the controller's own hull
//! (the catamaran's of `specs/catamaran.toml`, linear damping only) with two
//! propellers (no sway force) and a steady current `V_c` across
//! a straight path along x (towards +y), no waves, no wind. The truth's
//! dynamics act on the velocity through the water, `nu_r = nu - nu_c`
//! (`sim::vessel`). Moving steadily along the path, `r = 0`, and the sway
//! equation `m22 v_r_dot + m23 r_dot + m11 u_r r + d22 v_r = 0` (no sway
//! force; rates zero in the steady state) leaves `v_r = 0`: the boat moves through the water along its heading `psi`, at
//! `u_r`. Over ground that is `u_r (cos psi, sin psi) + (0, V_c)`, which must be
//! `(U, 0)` for the path's speed `U`: `u_r sin psi = -V_c`, `u_r cos psi = U`,
//! so `psi = -atan(V_c / U)`, the crab angle `beta = chi - psi = atan(V_c / U)`
//! (`chi = 0`; the ground speed is set by the path, so it is the arctangent,
//! not the arcsine of `V_c` over the speed through the water). The measured
//! sideslip `atan2(v, u)` of the velocity over ground is then that same angle,
//! and so is the course reference's estimate.

use closed_loop::experiment::{build, Kind, Lineup};
use closed_loop::{run, Feedforward, GenericController, RunOptions};
use sim::scenario::Scenario;

const TWIN: &str = "layout = [{ x = -0.9, y = -0.395, angle_deg = 0.0 }, { x = -0.9, y = 0.395, angle_deg = 0.0 }]\n";

/// The catamaran's mass matrix and linear damping (`specs/catamaran.toml`).
const MASS: &str = "[[85.3, 0.0, 0.0], [0.0, 162.5, 11.0], [0.0, 11.0, 39.9]]";
const DAMPING: &str = "[77.6, 162.5, 39.9]";

/// Path speed and cross current, m/s (the catamaran's path speed and cross-current scenario).
const SPEED: f64 = 1.0;
const CURRENT: f64 = 0.3;

/// The catamaran's hull, thrusters, weights (heading weighted lightly) and
/// bounds, horizon 40, and a small residual over `u, v, r, f1, f2` (for the
/// offset-free MPC's output bias; its weights stay zero).
fn twin_spec() -> codegen::Spec {
    let src = format!(
        "[solver]\nname = \"twin_course\"\nhorizon = 40\ndt = 0.1\nintegrator = \"rk4\"\nsubsteps = 1\nqp = \"active_set\"\n\
         [vehicle]\nmass_matrix = {MASS}\ndamping = {DAMPING}\n[vehicle.thrusters]\n{TWIN}\
         [cost]\nstate = [20.0, 20.0, 2.0, 10.0, 1.0, 10.0]\ninput = [0.0041, 0.0041]\nterminal = [100.0, 100.0, 10.0, 50.0, 5.0, 50.0]\n\
         [bounds.input]\nlower = [-66.7, -66.7]\nupper = [119.7, 119.7]\n\
         [residual]\nhistory = 0.5\nhidden = [8]\nactivation = \"tanh\"\nfeatures = [\"u\", \"v\", \"r\", \"f1\", \"f2\"]\n\
         outputs = [\"surge\", \"sway\", \"yaw\"]\n"
    );
    codegen::Spec::parse(&src, "twin_course.toml").unwrap_or_else(|e| panic!("{}", e.render()))
}

/// The model's own hull, calm water, `[reference]` with `reference` appended;
/// a steady current across the path when `current` is given (towards +y,
/// noise off, so its speed stays at the mean).
fn scenario(duration: f64, convergence: f64, current: Option<f64>, reference: &str) -> Scenario {
    let current = match current {
        Some(v) => format!(
            "[current]\nenabled = true\nnoise = 0.0\nmean = {v}\nlimits = [0.0, 0.5]\ndirection = 1.5707963267948966\n"
        ),
        None => "[current]\nenabled = false\n".to_string(),
    };
    let src = format!(
        "[simulation]\nduration = {duration}\nconvergence_time = {convergence}\nstart_offset = 0.0\n\
         [vessel]\nmass = {MASS}\ndamping = {DAMPING}\n\
         [vessel.thrusters]\n{TWIN}[waves]\nenabled = false\n[wind]\nenabled = false\n{current}\
         [reference]\n{reference}"
    );
    Scenario::parse(&src, "course.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn lineup() -> Lineup {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    Lineup {
        weights: runtime::WeightsFile::load(&root.join("weights/paper.safetensors")).unwrap(),
        weights_name: "paper.safetensors".into(),
        online: Default::default(),
        observer: Default::default(),
    }
}

/// Mean |cross-track error| (the path is y = 0) and mean heading of the true
/// states after the convergence time, and the mean crab estimate (the
/// reference heading is `-beta`).
fn settled(r: &closed_loop::Run, from: f64) -> (f64, f64, f64) {
    let idx: Vec<usize> = (0..r.t.len()).filter(|&i| r.t[i] >= from).collect();
    let mean = |f: &dyn Fn(usize) -> f64| idx.iter().map(|&i| f(i)).sum::<f64>() / idx.len() as f64;
    (mean(&|i| r.states[i][1].abs()), mean(&|i| r.states[i][2]), mean(&|i| -r.reference[i][2]))
}

/// Under a steady cross current the course reference's heading converges to
/// the analytic crab angle, its estimate too, and the cross-track error is
/// smaller than the path reference's (less than half with integral action and
/// the Table I feedforward): for the plain MPC and the offset-free MPC
/// with the Table I feedforward, and the offset-free MPC with the model's
/// (recomputed at every step along the crabbed reference). The crab filter's
/// time constant is 4 s here, so that the 20 s before the errors count are
/// five of them.
#[test]
fn the_course_reference_crabs_by_the_analytic_angle_and_holds_the_path() {
    let spec = twin_spec();
    let crab = (CURRENT / SPEED).atan();
    let (duration, from) = (35.0, 20.0);
    let path_sc =
        scenario(duration, from, Some(CURRENT), &format!("amplitude = 0.0\nspeed = {SPEED}\nheading = \"path\"\n"));
    // "auto" is the course reference on this boat (no sway force).
    let course_sc = scenario(
        duration,
        from,
        Some(CURRENT),
        &format!("amplitude = 0.0\nspeed = {SPEED}\ncrab_time_constant = 4.0\n"),
    );
    let lineup = lineup();
    let factory = |s: &codegen::Spec| -> Result<Box<dyn closed_loop::Controller>, closed_loop::Error> {
        Ok(Box::new(GenericController::new(s)?))
    };
    for (kind, feedforward) in [
        (Kind::Nominal, Feedforward::TableI),
        (Kind::OffsetFree, Feedforward::TableI),
        (Kind::OffsetFree, Feedforward::Model),
    ] {
        {
            let go = |sc: &Scenario| {
                let mut c = build(kind, &spec, &lineup, &factory).unwrap();
                let r = run(&spec, sc, c.as_mut(), RunOptions { feedforward, ..Default::default() }).unwrap();
                assert_eq!(r.fallbacks, 0, "{kind:?} {feedforward:?}");
                r
            };
            let (path_y, path_psi, path_beta) = settled(&go(&path_sc), from);
            let (course_y, course_psi, course_beta) = settled(&go(&course_sc), from);
            eprintln!(
                "{kind:?} {feedforward:?}: cross-track path {path_y:.4} m, course {course_y:.4} m; heading path \
                 {path_psi:.4}, course {course_psi:.4}, estimate {course_beta:.4}, analytic -{crab:.4} rad"
            );
            // The path reference asks for no crab at all.
            assert_eq!(path_beta, 0.0);
            // The steady heading is the analytic crab (the physics of a boat moving
            // steadily along the path), and the estimate has converged to it.
            assert!((course_psi + crab).abs() < 0.01, "{kind:?} {feedforward:?}: heading {course_psi} rad");
            assert!((course_beta - crab).abs() < 0.01, "{kind:?} {feedforward:?}: estimate {course_beta} rad");
            // Holding the tangent's heading costs the path reference a steady
            // offset; the course reference plans the crab and, with the offset-free
            // MPC's integral action, stays near the path. The plain MPC's model knows
            // no current: it predicts the crabbed heading to carry it off the path
            // (its sway decays through the water it thinks is still), so it holds a
            // steady offset either way, smaller on the course reference.
            // (Measured when written: 0.72 against 0.88 m plain, 0.030 against 0.111 m
            // offset-free with the Table I feedforward, 0.100 against 0.111 m with the
            // model's. The model's feedforward is a least-squares fit in velocity
            // space: it spends some yaw moment chasing the crab's sway velocity, which
            // the model, knowing no current, cannot reach; the Table I form drops the
            // unreachable sway force instead.)
            let ratio = match (kind, feedforward) {
                (Kind::Nominal, _) => 0.9,
                (_, Feedforward::TableI) => 0.5,
                _ => 1.0,
            };
            assert!(
                course_y < ratio * path_y,
                "{kind:?} {feedforward:?}: cross-track {course_y} m against the path reference's {path_y} m"
            );
        }
    }
}

/// In still water the course reference is harmless: the crab estimate stays
/// within the turn's own slip, and the catamaran's sinusoid is tracked as
/// closely as with the path reference.
///
/// The slip of a turn: with no sway force, a steady turn at the rate `r`
/// leaves `m11 u r + d22 v = 0` in sway (linear damping), a sideslip
/// `atan(m11 r / d22)` (`u` cancels); the path's largest turn rate bounds it.
#[test]
fn without_a_current_the_course_reference_tracks_as_the_path_reference_does() {
    let spec = twin_spec();
    let sinusoid = "amplitude = 3.0\nwavelength = 40.0\nspeed = 1.0\n";
    let mut distance = vec![];
    for heading in ["path", "course"] {
        let sc = scenario(20.0, 5.0, None, &format!("{sinusoid}heading = \"{heading}\"\n"));
        let mut c = GenericController::new(&spec).unwrap();
        let r = run(&spec, &sc, &mut c, RunOptions::default()).unwrap();
        let path = sim::reference::Sinusoid::new(sc.reference.clone(), 21.0);
        let r_max = r.t.iter().map(|t| path.state(*t)[5].abs()).fold(0.0f64, f64::max);
        let slip = (85.3 * r_max / 162.5).atan();
        let largest =
            r.reference.iter().zip(&r.t).map(|(q, t)| (path.state(*t)[2] - q[2]).abs()).fold(0.0f64, f64::max);
        eprintln!(
            "{heading}: distance {:.4} m, largest crab estimate {largest:.4} rad (turn slip {slip:.4})",
            r.metrics.mean_distance_error
        );
        assert!(largest <= slip, "{heading}: crab estimate {largest} rad in still water, the turn's slip {slip} rad");
        distance.push(r.metrics.mean_distance_error);
    }
    assert!(distance[1] < 1.1 * distance[0], "course {} m against path {} m", distance[1], distance[0]);
}

/// `"auto"` is the course reference for a boat whose thrusters give no sway
/// force and the path reference for the paper's four thrusters.
#[test]
fn auto_resolves_by_the_thrusters() {
    use sim::reference::{Heading, SinusoidParams};
    let paper =
        codegen::Spec::parse(include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../asv.toml")), "asv.toml").unwrap();
    let auto = SinusoidParams::default();
    assert_eq!(closed_loop::reference::heading_mode(&paper, &auto), Heading::Path);
    assert_eq!(closed_loop::reference::heading_mode(&twin_spec(), &auto), Heading::Course);
    let path = SinusoidParams { heading: Heading::Path, ..Default::default() };
    assert_eq!(closed_loop::reference::heading_mode(&twin_spec(), &path), Heading::Path);
    let course = SinusoidParams { heading: Heading::Course, ..Default::default() };
    assert_eq!(closed_loop::reference::heading_mode(&paper, &course), Heading::Course);
}
