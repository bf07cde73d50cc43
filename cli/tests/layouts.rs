//! `asv track` and `asv excite` for other thruster layouts: a K = 2 and a
//! K = 6 spec against scenarios with the same layout (the generic solver, so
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
