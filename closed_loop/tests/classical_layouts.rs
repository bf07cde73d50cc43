//! The classical baseline (offset-free MPC) on a vessel
//! whose residual differs in shape from the shipped weights: it runs on a zero
//! network of the spec's own shape, and its integral action shrinks the
//! steady offset a constant cross current leaves the plain MPC with.

use closed_loop::experiment::{build, Kind, Lineup};
use closed_loop::{run, GenericController, RunOptions};
use sim::scenario::Scenario;

const TWIN: &str = "layout = [{ x = 0.0, y = -0.4, angle_deg = 0.0 }, { x = 0.0, y = 0.4, angle_deg = 0.0 }]\n";

/// A Table I "Model" hull with twin propellers and a residual over
/// `u, v, r, f1, f2` (five features: the shipped net has seven).
fn twin_spec() -> codegen::Spec {
    let src = format!(
        "[solver]\nname = \"twin_res\"\nhorizon = 40\ndt = 0.1\nintegrator = \"rk4\"\nsubsteps = 1\nqp = \"active_set\"\n\
         [vehicle]\nmass = [18.0, 36.0, 2.25]\ndamping = [4.0, 5.33, 0.90]\n[vehicle.thrusters]\n{TWIN}\
         [cost]\nstate = [20.0, 20.0, 0.0, 10.0, 0.0, 10.0]\ninput = [1.0, 1.0]\nterminal = [100.0, 100.0, 0.0, 50.0, 0.0, 50.0]\n\
         [bounds.input]\nlower = [-6.0, -6.0]\nupper = [6.0, 6.0]\n\
         [residual]\nhistory = 0.5\nhidden = [8]\nactivation = \"tanh\"\nfeatures = [\"u\", \"v\", \"r\", \"f1\", \"f2\"]\n\
         outputs = [\"surge\", \"sway\", \"yaw\"]\n"
    );
    codegen::Spec::parse(&src, "twin_res.toml").unwrap_or_else(|e| panic!("{}", e.render()))
}

/// The model's own hull, calm water but for a steady current across the start
/// of the path (the current's noise off, so its speed stays at the mean).
fn cross_current() -> Scenario {
    let src = format!(
        "[simulation]\nduration = 60.0\nconvergence_time = 30.0\nstart_offset = 0.0\n\
         [vessel]\nmass = [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]]\ndamping = [4.0, 5.33, 0.90]\n\
         [vessel.thrusters]\n{TWIN}[waves]\nenabled = false\n[wind]\nenabled = false\n\
         [current]\nenabled = true\nnoise = 0.0\nmean = 0.08\nlimits = [0.0, 0.2]\ndirection = 1.5707963267948966\n\
         [reference]\namplitude = 0.0\n"
    );
    Scenario::parse(&src, "cross_current.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn classical_baselines_run_on_another_residual_shape_and_remove_the_offset() {
    let spec = twin_spec();
    let sc = cross_current();
    let weights = runtime::WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap();
    assert_ne!(weights.layout.features.len(), 5, "the shipped net must have another shape for this test");
    let lineup = Lineup {
        weights,
        weights_name: "paper.safetensors".into(),
        online: Default::default(),
        observer: Default::default(),
    };
    let factory = |s: &codegen::Spec| -> Result<Box<dyn closed_loop::Controller>, closed_loop::Error> {
        Ok(Box::new(GenericController::new(s)?))
    };
    let mut plain = GenericController::new(&spec).unwrap();
    let nominal = run(&spec, &sc, &mut plain, RunOptions::default()).unwrap().metrics.mean_distance_error;
    // (The observer needs a generated solver's stage offsets; the generic one
    // has none, and says so.)
    for kind in [Kind::OffsetFree] {
        let mut c = build(kind, &spec, &lineup, &factory).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        let d = run(&spec, &sc, c.as_mut(), RunOptions::default()).unwrap().metrics.mean_distance_error;
        eprintln!("{kind:?}: {d:.4} m against the plain MPC's {nominal:.4} m");
        // Integral action shrinks the steady offset the current leaves the plain
        // MPC with. Not to zero: this boat has no sway force, so holding the line
        // means crabbing into the current, and the bias estimate reaches that
        // heading slowly through the yaw (0.19 m against 0.27 m when written).
        assert!(d < nominal, "{kind:?}: {d} m against the plain MPC's {nominal} m");
    }
    // A network trained for another shape is still refused where it is used.
    assert!(build(Kind::Pretrained, &spec, &lineup, &factory).is_err());
}
