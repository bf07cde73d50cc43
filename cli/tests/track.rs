//! `asv track` end to end: a short closed loop of the paper's experiment.

use std::path::Path;
use std::process::Command;

fn asv() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_asv"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    c
}

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("asv-track-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The nominal MPC on the Table I mismatch with waves, wind and current: it
/// converges and tracks to within decimetres, with bounded thrust.
#[test]
fn short_paper_run_lands_in_a_sane_range() {
    let out = temp("paper");
    let json = out.join("metrics.json");
    let status = asv()
        .args([
            "track",
            "--controller",
            "nominal",
            "--spec",
            "specs/nominal.toml",
            "--duration",
            "60",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&status.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let m = &report["metrics"];
    let d = m["mean_distance_error"].as_f64().unwrap();
    let f = m["f_rms"].as_f64().unwrap();
    eprintln!("{stdout}");
    assert!(d > 1e-3 && d < 0.5, "mean distance error {d} m");
    assert!(m["mean_heading_error"].as_f64().unwrap() < 0.5);
    assert!(f > 0.1 && f < 12.0, "F_RMS {f} N");
    assert_eq!(report["fallbacks"].as_u64(), Some(0));
    for file in ["track.csv", "track_trajectory.svg", "track_trajectory.png", "track_errors.png", "track_forces.svg"] {
        assert!(out.join(file).exists(), "{file} missing");
    }
    // The recording reads back strictly, 600 rows of 0.1 s.
    let rec = sim::recording::Recording::load(&out.join("track.csv")).unwrap();
    assert_eq!(rec.samples.len(), 600);
    assert!((rec.dt - 0.1).abs() < 1e-12);
    assert!(rec.samples.iter().all(|s| s.f.iter().all(|f| f.abs() <= 6.0)));
}

#[test]
fn calm_water_exact_model_is_tracked_closely() {
    // Without disturbances and with the controller's own parameters as the truth,
    // the feedforward makes the reference an equilibrium: millimetre tracking.
    let out = temp("calm");
    let scenario = out.with_extension("toml");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    std::fs::write(
        &scenario,
        "[vessel]\nmass = [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]]\ndamping = [4.0, 5.33, 0.90]\n\
         [waves]\nenabled = false\n[wind]\nenabled = false\n[current]\nenabled = false\n",
    )
    .unwrap();
    let json = out.join("m.json");
    let status = asv()
        .args([
            "track",
            "--controller",
            "nominal",
            "--spec",
            "specs/nominal.toml",
            "--duration",
            "60",
            "--quiet",
            "--scenario",
        ])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let d = report["metrics"]["mean_distance_error"].as_f64().unwrap();
    assert!(d < 0.01, "mean distance error {d} m on the exact model");
}

#[test]
fn bad_inputs_exit_2() {
    let out = asv().args(["track", "--spec", "/no/such.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    for d in ["-1", "1e9"] {
        let out = asv().args(["track", "--spec", "specs/nominal.toml", &format!("--duration={d}")]).output().unwrap();
        assert_eq!(out.status.code(), Some(2));
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("at most 86400"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let bad = temp("bad").with_extension("toml");
    std::fs::write(&bad, "[wind]\nspeeed = 1.0\n").unwrap();
    let out = asv().args(["track", "--spec", "specs/nominal.toml", "--scenario"]).arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains(":2:1:"));
}

#[test]
fn excitation_runs_write_readable_recordings() {
    let out = temp("excite").with_extension("csv");
    for kind in ["random", "walk"] {
        let status = asv().args(["excite", "--kind", kind, "--duration", "20", "--out"]).arg(&out).output().unwrap();
        assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
        let rec = sim::recording::Recording::load(&out).unwrap();
        assert_eq!(rec.samples.len(), 200);
        assert!(rec.samples.iter().all(|s| s.f.iter().all(|f| f.abs() <= 6.0)));
        // The vessel moves under the excitation.
        let last = rec.samples.last().unwrap().q;
        assert!(last[0].hypot(last[1]) > 0.05, "{kind}: the vessel did not move");
    }
}

/// `asv bench`: every solver on both default specs, in one run, with the JSON the
/// README documents; the generated active-set step allocates nothing, even with
/// the shipped (non-zero) weights.
#[test]
fn bench_runs_every_solver_and_writes_the_json() {
    let dir = std::env::temp_dir().join(format!("asv-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("bench.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_asv"))
        .current_dir(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(["bench", "-q", "--steps", "12", "--json", json.to_str().unwrap()])
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = b["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 8, "{b}");
    for spec in ["asv.toml", "specs/nominal.toml"] {
        let qps: Vec<&str> = runs.iter().filter(|r| r["spec"] == spec).map(|r| r["qp"].as_str().unwrap()).collect();
        assert_eq!(qps, ["active_set", "clarabel_dense", "clarabel_sparse", "clarabel_dense"], "{spec}: {b}");
    }
    for r in runs {
        assert_eq!(r["steps"], 12);
        assert_eq!(r["horizon"], 40);
        assert_eq!(r["fallbacks"], 0, "{r}");
        let (median, p99, max) =
            (r["median_us"].as_f64().unwrap(), r["p99_us"].as_f64().unwrap(), r["max_us"].as_f64().unwrap());
        assert!(0.0 < median && median <= p99 && p99 <= max, "{r}");
        if r["solver"] == "generated" {
            assert!(r["prepare_us"].as_f64().unwrap() > 0.0 && r["feedback_us"].as_f64().unwrap() > 0.0, "{r}");
        } else {
            assert!(r["prepare_us"].is_null());
            assert!(r["allocs_per_step"].as_f64().unwrap() > 0.0, "the generic solver allocates: {r}");
        }
        if r["solver"] == "generated" && r["qp"] == "active_set" {
            assert_eq!(r["allocs_per_step"].as_f64(), Some(0.0), "{r}");
        }
        assert_eq!(r["residual"].as_bool(), Some(r["spec"] == "asv.toml"));
        assert_eq!(r["weights"].is_string(), r["spec"] == "asv.toml");
    }
    let ratio = b["ratios"]["asv.toml N=40: generic / generated active_set"].as_f64().unwrap();
    assert!(ratio > 1.0, "{ratio}");
    assert!(b["ratios"]["asv.toml N=40: generated clarabel_dense / generated clarabel_sparse"].is_f64(), "{b}");
    // Bad input: a located message and exit 2.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_asv"))
        .current_dir(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(["bench", "-q", "--steps", "3"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--steps must be at least 10"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_asv"))
        .current_dir(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(["bench", "-q", "--horizon", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--horizon 1: the horizon must be at least 2"));
}

/// The default weights file serves the specs whose residual it fits; another
/// spec's residual runs with zero weights and says so, while a file the user
/// names must fit.
#[test]
fn bench_default_weights_only_where_they_fit() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let json = std::env::temp_dir().join(format!("asv-bench-default-{}.json", std::process::id()));
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_asv"))
            .current_dir(&root)
            .args(["bench", "-q", "--steps", "10", "--spec", "specs/coupled.toml", "--json", json.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("specs/coupled.toml: zero residual weights (the default file does not fit"), "{err}");
    let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = b["runs"].as_array().unwrap();
    assert!(!runs.is_empty() && runs.iter().all(|r| r["weights"].is_null()), "{b}");
    let out = run(&["--weights", "weights/paper.safetensors"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("weights/paper.safetensors"));
}

/// A spec that differs from `asv.toml` only in comments and formatting still runs
/// on the compiled-in generated solver (the dispatch keys on the semantic hash).
#[test]
fn an_edited_comment_keeps_the_generated_solver() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = std::env::temp_dir().join(format!("asv-semantic-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("my_asv.toml");
    let text = std::fs::read_to_string(root.join("asv.toml")).unwrap();
    std::fs::write(&spec, format!("# my vessel, my notes\n\n{}", text.replace("= [", "=  ["))).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_asv"))
        .current_dir(&root)
        .args([
            "track",
            "-q",
            "--duration",
            "25",
            "--spec",
            spec.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    assert!(text.contains("generated asv (ActiveSet QP)"), "{text}");
}

/// `asv.toml` without its `[residual]` is compiled in nowhere: `asv track`
/// generates and builds its solver into the solver cache and runs it (before,
/// it stopped with "no generated solver ... use --solver generic"). The same
/// run on the generic solver gives the same metrics.
#[test]
fn a_spec_compiled_in_nowhere_runs_on_its_generated_solver_from_the_cache() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = std::env::temp_dir().join(format!("asv-cached-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root.join("asv.toml")).unwrap();
    let start = text.find("[residual]").expect("asv.toml has a [residual] table");
    let end = text[start + 1..].find("\n[").map_or(text.len(), |i| start + 2 + i);
    let spec = dir.join("no_residual.toml");
    std::fs::write(&spec, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let target = std::path::Path::new(env!("CARGO_BIN_EXE_asv")).ancestors().nth(2).unwrap().to_path_buf();
    let track = |solver: &str| {
        let json = dir.join(format!("{solver}.json"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_asv"))
            .current_dir(&root)
            .env("ASV_CACHE_DIR", std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("asv-cache"))
            .env("ASV_CACHE_TARGET_DIR", &target)
            .args([
                "track",
                "-q",
                "--controller",
                "nominal",
                "--duration",
                "25",
                "--solver",
                solver,
                "--qp",
                "clarabel",
                "--spec",
            ])
            .arg(&spec)
            .arg("--out")
            .arg(dir.join(solver))
            .arg("--json")
            .arg(&json)
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "{text}");
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let cached = track("generated");
    assert!(cached["solver"].as_str().unwrap().contains("cached library"), "{cached}");
    let generic = track("generic");
    for key in ["mean_distance_error", "mean_heading_error", "f_rms"] {
        let (a, b) = (cached["metrics"][key].as_f64().unwrap(), generic["metrics"][key].as_f64().unwrap());
        assert!((a - b).abs() <= 1e-6 * b.abs().max(1e-3), "{key}: cached {a}, generic {b}");
    }
}

/// The three-command workflow on a concealed 0.3 s command delay: `asv excite
/// --kind campaign`, `asv diagnose`, `asv track --spec <patched>`. The patched
/// spec carries the delay as `input_delay`, and `asv track` runs with it: the
/// parameter it reports is the identified one and it plans three periods
/// ahead; `--no-compensation` plans from the measurement.
#[test]
fn diagnosed_delay_reaches_asv_track() {
    let out = temp("workflow");
    std::fs::create_dir_all(&out).unwrap();
    let scenario = out.join("delay.toml");
    std::fs::write(
        &scenario,
        "[vessel.actuators]\ndelay = 0.3\n[waves]\nenabled = false\n[wind]\nenabled = false\n\
         [current]\nenabled = false\n[noise]\nenabled = true\n",
    )
    .unwrap();
    let train = out.join("train.csv");
    let run = |c: &mut Command| {
        let o = c.output().unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "{text}");
        text
    };
    let text = run(asv()
        .args(["excite", "--kind", "campaign", "--duration", "90", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&train));
    assert!(text.contains("900 samples"), "{text}");
    let diag = out.join("diag");
    let text = run(asv()
        .args(["diagnose", "--quiet", "--model", "diagnose/tests/fixtures/sim_hull.toml", "--recording"])
        .arg(&train)
        .arg("--out")
        .arg(&diag));
    assert!(text.contains("input_delay"), "{text}");
    let patched = diag.join("sim_hull.diagnosed.toml");
    let track = |extra: &[&str], name: &str| -> serde_json::Value {
        let json = out.join(format!("{name}.json"));
        run(asv()
            .args(["track", "--solver", "generic", "--duration", "25", "--quiet", "--spec"])
            .arg(&patched)
            .arg("--scenario")
            .arg(&scenario)
            .arg("--out")
            .arg(out.join(name))
            .arg("--json")
            .arg(&json)
            .args(extra));
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let r = track(&[], "compensated");
    let delay = r["parameters"]["input_delay"].as_f64().unwrap();
    assert!((delay - 0.3).abs() < 0.03, "identified delay {delay} s");
    assert_eq!(r["reference_lead"].as_u64(), Some(3));
    assert_eq!(r["feedforward"].as_str(), Some("model"));
    assert!(r["solver"].as_str().unwrap().contains("compensating input_delay"), "{}", r["solver"]);
    let r = track(&["--no-compensation", "--feedforward", "table-i"], "plain");
    assert_eq!(r["reference_lead"].as_u64(), Some(0));
    assert_eq!(r["feedforward"].as_str(), Some("table-i"));
}

/// Outside the repository (no `weights/paper.safetensors`), the classical
/// controllers of a spec without a residual run in `asv track` and `asv
/// compare`, with the observer the same run as inside it; the learning ones,
/// which act through a residual, refuse the spec by name.
#[test]
fn classical_controllers_run_outside_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = temp("outside");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(root.join("specs/nominal.toml"), dir.join("boat.toml")).unwrap();
    let run = |cwd: &Path, spec: &Path, args: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_asv"));
        c.current_dir(cwd).args(args).arg("--spec").arg(spec).args(["--quiet", "--out"]).arg(dir.join("out"));
        c.output().unwrap()
    };
    let metrics = |cwd: &Path, spec: &Path, name: &str| -> serde_json::Value {
        let json = dir.join(name);
        let out = run(
            cwd,
            spec,
            &["track", "--controller", "observer", "--duration", "30", "--json", json.to_str().unwrap()],
        );
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let outside = metrics(&dir, Path::new("boat.toml"), "outside.json");
    let inside = metrics(&root, &root.join("specs/nominal.toml"), "inside.json");
    for key in ["mean_distance_error", "mean_heading_error", "f_rms"] {
        let (a, b) = (&outside["metrics"][key], &inside["metrics"][key]);
        assert_eq!(a, b, "{key}: {outside} against {inside}");
        assert!(a.as_f64().is_some_and(|v| v.is_finite() && v > 0.0), "{key}: {outside}");
    }

    let out = run(&dir, Path::new("boat.toml"), &["compare", "--controllers", "nominal,observer", "--seeds", "1"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("weights none (classical controllers only)") && text.contains("observer"), "{text}");

    for args in [
        &["track", "--controller", "offset-free", "--duration", "5"][..],
        &["compare", "--controllers", "nominal,offset-free", "--seeds", "1"][..],
    ] {
        let out = run(&dir, Path::new("boat.toml"), args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("has no residual network"), "{args:?}: {err}");
    }
    let out = run(&dir, Path::new("boat.toml"), &["compare", "--controllers", "nominal,pretrained", "--seeds", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("the spec has no [residual]"));
}
