//! Every command for other thruster layouts: `asv track`, `asv excite`,
//! `asv dataset`, `asv train`, `asv compare` and `asv diagnose` for a K = 2 and
//! a K = 6 spec against scenarios with the same layout (the generic solver, so
//! no generated crate is built), and the refusal of a mismatched pair naming
//! both files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn asv() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_asv"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    c
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asv-layouts-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// A spec with the Table I "Model" hull and thrusters given by `thrusters` (K of them).
fn spec(dir: &Path, name: &str, thrusters: &str, k: usize) -> PathBuf {
    let list = |v: &str| vec![v; k].join(", ");
    let src = format!(
        "[solver]\nname = \"{name}\"\nhorizon = 15\ndt = 0.1\nintegrator = \"rk4\"\nsubsteps = 1\nqp = \"active_set\"\n\
         [vehicle]\nmass = [18.0, 36.0, 2.25]\ndamping = [4.0, 5.33, 0.90]\n[vehicle.thrusters]\n{thrusters}\
         [cost]\nstate = [20.0, 20.0, 2.0, 10.0, 1.0, 10.0]\ninput = [{}]\nterminal = [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]\n\
         [bounds.input]\nlower = [{}]\nupper = [{}]\n",
        list("1.0"),
        list("-6.0"),
        list("6.0")
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, src).unwrap();
    path
}

/// The paper's scenario (waves, wind, current) with the thrusters `thrusters`.
fn scenario(dir: &Path, name: &str, thrusters: &str) -> PathBuf {
    let path = dir.join(format!("{name}_scenario.toml"));
    std::fs::write(&path, format!("[vessel.thrusters]\n{thrusters}")).unwrap();
    path
}

/// [`spec`] with a small residual over the velocities and the K thrusts.
fn spec_with_residual(dir: &Path, name: &str, thrusters: &str, k: usize) -> PathBuf {
    let path = spec(dir, name, thrusters, k);
    let forces: Vec<String> = (1..=k).map(|i| format!("\"f{i}\"")).collect();
    let mut src = std::fs::read_to_string(&path).unwrap();
    src.push_str(&format!(
        "[residual]\nhistory = 0.3\nhidden = [8]\nactivation = \"tanh\"\nfeatures = [\"u\", \"v\", \"r\", {}]\n\
         outputs = [\"surge\", \"sway\", \"yaw\"]\n",
        forces.join(", ")
    ));
    std::fs::write(&path, src).unwrap();
    path
}

/// F_RMS (eq. 35) of a recording's `f1..fK` columns, read as plain CSV.
fn f_rms_of_csv(path: &Path, k: usize) -> f64 {
    let csv = std::fs::read_to_string(path).unwrap();
    let mut lines = csv.lines();
    let header: Vec<String> = (1..=k).map(|i| format!("f{i}")).collect();
    assert_eq!(lines.next().unwrap(), format!("t,x,y,psi,u,v,r,{}", header.join(",")));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let sum: f64 = rows.iter().map(|r| r[7..7 + k].iter().map(|f| f * f).sum::<f64>()).sum();
    (sum / rows.len() as f64).sqrt()
}

const TWIN: &str = "matrix = [[1.0, 1.0], [0.0, 0.0], [0.4, -0.4]]\n";
const SIX: &str =
    "layout = [\n  { x = 0.0, y = -0.25, angle_deg = 0.0 },\n  { x = 0.0, y = 0.25, angle_deg = 0.0 },\n  \
                   { x = 0.4, y = 0.0, angle_deg = 90.0 },\n  { x = -0.4, y = 0.0, angle_deg = 90.0 },\n  \
                   { x = 0.3, y = 0.2, angle_deg = 45.0 },\n  { x = -0.3, y = -0.2, angle_deg = -135.0 },\n]\n";

/// `asv track` runs a K = 2 and a K = 6 vessel with waves, wind and current,
/// writes a K-thruster recording and the metrics, within the bounds.
#[test]
fn track_runs_two_and_six_thrusters() {
    for (name, thrusters, k) in [("twin", TWIN, 2), ("six", SIX, 6)] {
        let dir = temp(name);
        let (sp, sc) = (spec(&dir, name, thrusters, k), scenario(&dir, name, thrusters));
        let (out, json) = (dir.join("out"), dir.join("metrics.json"));
        let o = asv()
            .args(["track", "--solver", "generic", "--duration", "8", "--quiet", "--spec"])
            .arg(&sp)
            .arg("--scenario")
            .arg(&sc)
            .arg("--out")
            .arg(&out)
            .arg("--json")
            .arg(&json)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}: {}", text(&o));
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let f = report["metrics"]["f_rms"].as_f64().unwrap();
        assert!(f > 0.0 && f <= 6.0 * (k as f64).sqrt(), "{name}: F_RMS {f}");
        let rec = sim::recording::Recording::load(&out.join("track.csv")).unwrap();
        assert_eq!((rec.nu(), rec.samples.len()), (k, 80), "{name}");
        assert!(rec.samples.iter().all(|s| s.f.iter().all(|f| f.abs() <= 6.0)), "{name}");
    }
}

/// A K = 2 spec against the paper's four-thruster scenario: refused before
/// anything runs, naming both files and both counts; `asv excite --spec` too.
#[test]
fn a_mismatched_spec_and_scenario_are_refused() {
    let dir = temp("mismatch");
    let sp = spec(&dir, "twin", TWIN, 2);
    let o = asv()
        .args(["track", "--solver", "generic", "--duration", "1", "--quiet", "--scenario", "scenarios/paper.toml"])
        .arg("--spec")
        .arg(&sp)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let msg = text(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(msg.contains("twin.toml against scenarios/paper.toml") && msg.contains("has 2 thrusters"), "{msg}");
    assert!(msg.contains("has 4 (the paper's four"), "{msg}");
    let o = asv()
        .args(["excite", "--duration", "2", "--spec"])
        .arg(&sp)
        .arg("--out")
        .arg(dir.join("x.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    // With the matching scenario, excite writes f1, f2.
    let sc = scenario(&dir, "twin", TWIN);
    let o = asv()
        .args(["excite", "--duration", "2", "--null-dither", "0.5", "--spec"])
        .arg(&sp)
        .arg("--scenario")
        .arg(&sc)
        .arg("--out")
        .arg(dir.join("x.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(sim::recording::Recording::load(&dir.join("x.csv")).unwrap().nu(), 2);
}

/// The learning pipeline and the diagnosis for K = 2 and K = 6: `asv dataset`
/// records K-thruster runs, `asv train` fits a residual over `f1..fK`, `asv
/// compare --solver generic` runs the classical and learned controllers (each
/// seed's figures equal `asv track` of that seed and controller, and F_RMS is
/// what the track recording's K columns give), and `asv diagnose` reads a
/// K-column identification campaign and writes a model with K thrusters.
#[test]
fn learning_and_diagnosis_run_for_two_and_six_thrusters() {
    for (name, thrusters, k) in [("twin", TWIN, 2), ("six", SIX, 6)] {
        let dir = temp(&format!("learn-{name}"));
        let sp = spec_with_residual(&dir, name, thrusters, k);
        let sc = dir.join("short.toml");
        std::fs::write(
            &sc,
            format!("[simulation]\nduration = 12.0\nconvergence_time = 4.0\n[vessel.thrusters]\n{thrusters}"),
        )
        .unwrap();
        let (cfg, data) = (dir.join("data.toml"), dir.join("data"));
        std::fs::write(
            &cfg,
            "[dataset]\nruns = 3\nduration = 20.0\nseed = 7000\nkinds = [\"track\", \"walk\", \"random\"]\n",
        )
        .unwrap();
        let o = asv()
            .args(["dataset", "-q", "--solver", "generic", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&data)
            .arg("--spec")
            .arg(&sp)
            .arg("--scenario")
            .arg(&sc)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name} dataset: {}", text(&o));
        for i in 0..3 {
            let rec = sim::recording::Recording::load(&data.join(format!("run_{i:04}.csv"))).unwrap();
            assert_eq!((rec.nu(), rec.samples.len()), (k, 200), "{name} run {i}");
        }
        let w = dir.join("w.safetensors");
        let o = asv()
            .args(["train", "-q", "--quick", "--epochs", "2", "--spec"])
            .arg(&sp)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&w)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name} train: {}", text(&o));
        let weights = runtime::WeightsFile::load(&w).unwrap();
        assert_eq!(weights.layout.features.len(), 3 + k, "{name}");
        assert_eq!(weights.extra["train_scenario_seeds"], "[7000,7001,7002]", "{name}");

        let json = dir.join("compare.json");
        let o = asv()
            .args(["compare", "-q", "--solver", "generic", "--seeds", "1", "--first-seed", "101"])
            .args(["--controllers", "nominal,offset-free,pretrained,online", "--spec"])
            .arg(&sp)
            .arg("--scenario")
            .arg(&sc)
            .arg("--weights")
            .arg(&w)
            .arg("--out")
            .arg(dir.join("compare"))
            .arg("--json")
            .arg(&json)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name} compare: {}", text(&o));
        let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        for kind in ["nominal", "offset-free", "pretrained"] {
            let entry = &c["controllers"][kind]["per_seed"][0];
            assert_eq!(entry["seed"], 101, "{name} {kind}");
            let out = dir.join(format!("track-{kind}"));
            let o = asv()
                .args(["track", "-q", "--solver", "generic", "--feedforward", "table-i", "--seed", "101"])
                .args(["--controller", kind, "--spec"])
                .arg(&sp)
                .arg("--scenario")
                .arg(&sc)
                .arg("--weights")
                .arg(&w)
                .arg("--out")
                .arg(&out)
                .arg("--json")
                .arg(out.join("track.json"))
                .output()
                .unwrap();
            assert!(o.status.success(), "{name} track {kind}: {}", text(&o));
            let track: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("track.json")).unwrap()).unwrap();
            let (figure, tracked) =
                (entry["distance"].as_f64().unwrap(), track["metrics"]["mean_distance_error"].as_f64().unwrap());
            assert!((figure - tracked).abs() <= 1e-12 * tracked, "{name} {kind}: compare {figure}, track {tracked}");
            let f = entry["f_rms"].as_f64().unwrap();
            let from_csv = f_rms_of_csv(&out.join("track.csv"), k);
            assert!((f - from_csv).abs() <= 1e-9 * from_csv, "{name} {kind}: F_RMS {f}, from the recording {from_csv}");
        }
        // The observer's forecast needs a generated solver: a named refusal.
        let o = asv()
            .args([
                "compare",
                "-q",
                "--solver",
                "generic",
                "--seeds",
                "1",
                "--first-seed",
                "101",
                "--controllers",
                "observer",
            ])
            .arg("--spec")
            .arg(&sp)
            .arg("--scenario")
            .arg(&sc)
            .arg("--weights")
            .arg(&w)
            .arg("--out")
            .arg(dir.join("refused"))
            .output()
            .unwrap();
        assert!(!o.status.success() && text(&o).contains("stage offsets"), "{name}: {}", text(&o));

        // Diagnosis of a K-column campaign against the model without the residual.
        let model = spec(&dir, &format!("{name}_model"), thrusters, k);
        let (rec, held) = (dir.join("campaign.csv"), dir.join("heldout.csv"));
        for (file, seed) in [(&rec, "3"), (&held, "4")] {
            let o = asv()
                .args(["excite", "--kind", "campaign", "--duration", "90", "--null-dither", "0.5", "--seed", seed])
                .arg("--spec")
                .arg(&model)
                .arg("--scenario")
                .arg(&sc)
                .arg("--out")
                .arg(file)
                .output()
                .unwrap();
            assert!(o.status.success(), "{name} excite: {}", text(&o));
        }
        let out = dir.join("diagnosis");
        let o = asv()
            .args(["diagnose", "-q", "--model"])
            .arg(&model)
            .arg("--recording")
            .arg(&rec)
            .arg("--heldout")
            .arg(&held)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name} diagnose: {}", text(&o));
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("diagnosis.json")).unwrap()).unwrap();
        // The truth's hull is Table I's "Sim", the model's its "Model": something is found.
        assert!(!report["findings"].as_array().unwrap().is_empty(), "{name}: {report}");
        let patched = report["patched_model"].as_str().unwrap_or_else(|| panic!("{name}: no patched model: {report}"));
        let src = std::fs::read_to_string(patched).unwrap();
        let patched = codegen::Spec::parse(&src, patched).unwrap_or_else(|e| panic!("{name}: {}", e.render()));
        assert_eq!(patched.nu(), k, "{name}");
    }
}

/// `asv bench --weights` is one file for every spec or one per `--spec`;
/// another count is refused before anything is built.
#[test]
fn bench_weights_are_one_or_one_per_spec() {
    let o = asv()
        .args(["bench", "-q", "--steps", "10", "--spec", "specs/catamaran.toml", "--spec", "specs/x4.toml"])
        .args(["--weights", "weights/catamaran.safetensors", "--weights", "weights/x4.safetensors"])
        .args(["--weights", "weights/paper.safetensors"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--weights was given 3 times for 2 specs"), "{}", text(&o));
}
