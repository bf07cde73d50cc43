//! `asv import` end to end: a raw log written from a simulator run (the truth) in a
//! logger's units, with a gap, through the binary; the recordings it writes must read
//! back strictly and match the simulated states. Bad input exits 2 with a located
//! message and writes nothing.

use sim::recording::Recording;
use sim::scenario::{Scenario, Simulator};
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asv-import-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn asv(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_asv")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// A simulated run of 40 s at the scenario's 0.1 s: `(t, q, f)` per step.
fn run() -> Vec<(f64, [f64; 6], [f64; 4])> {
    let scenario = Scenario::paper();
    let mut sim = Simulator::new(&scenario, [1.0, -2.0, 0.3, 0.0, 0.0, 0.0]);
    (0..400)
        .map(|k| {
            let t = k as f64 * 0.1;
            // A command that turns the vessel while it speeds up and slows down.
            let s = (0.2 * t).sin();
            let f = [2.0 + s, 1.0 - s, 0.5 * s, -0.3];
            let q = sim.state();
            sim.step(&f);
            (t, q, f)
        })
        .collect()
}

const MAP: &str = r#"[time]
column = "time_ms"
unit = "ms"

[position]
north = { column = "north_km", unit = "km" }
east = { column = "east_km", unit = "km" }

[heading]
column = "compass"
unit = "deg"

[velocity]
u = { column = "surge_kn", unit = "kn" }
v = { column = "sway", unit = "m/s" }
r = { column = "rot", unit = "deg/s" }

[[thruster]]
column = "f_port"
unit = "N"
[[thruster]]
column = "f_stbd"
unit = "N"
[[thruster]]
column = "f_bow"
unit = "N"
[[thruster]]
column = "f_stern"
unit = "kN"
"#;

/// The log in a logger's units, without 20.0-23.9 s (a gap).
fn write_log(dir: &Path) -> PathBuf {
    let mut s = String::from("time_ms,north_km,east_km,compass,surge_kn,sway,rot,f_port,f_stbd,f_bow,f_stern\n");
    for (t, q, f) in run() {
        if (20.0..23.95).contains(&t) {
            continue;
        }
        s.push_str(&format!(
            "{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            (t * 1000.0).round() as i64,
            q[0] / 1000.0,
            q[1] / 1000.0,
            q[2].to_degrees().rem_euclid(360.0),
            q[3] / (1852.0 / 3600.0),
            q[4],
            q[5].to_degrees(),
            f[0],
            f[1],
            f[2],
            f[3] / 1000.0
        ));
    }
    let path = dir.join("raw.csv");
    std::fs::write(&path, s).unwrap();
    path
}

fn angle_error(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

#[test]
fn a_simulated_log_imports_to_its_states() {
    let dir = scratch("sim");
    let raw = write_log(&dir);
    let map = dir.join("map.toml");
    std::fs::write(&map, MAP).unwrap();
    let out = dir.join("rec.csv");
    let (code, stdout, stderr) =
        asv(&["import", "--map", map.to_str().unwrap(), raw.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stdout.contains("2 segments"), "{stdout}");
    assert!(stdout.contains("rows read: 360"), "{stdout}");
    let truth = run();
    for (path, first, last) in [(out.clone(), 0.0, 19.9), (dir.join("rec-2.csv"), 24.0, 39.9)] {
        let rec = Recording::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rec.nu(), 4);
        assert!((rec.dt - 0.1).abs() < 1e-9, "{}", rec.dt);
        assert!((rec.samples[0].t - first).abs() < 1e-9 && (rec.samples.last().unwrap().t - last).abs() < 1e-9);
        for s in &rec.samples {
            // The log's rows are the grid's times, so the import is exact up to the
            // unit conversions' rounding.
            let (_, q, f) = truth[(s.t * 10.0).round() as usize];
            assert!((s.q[0] - q[0]).abs() < 1e-9 && (s.q[1] - q[1]).abs() < 1e-9, "{s:?} vs {q:?}");
            assert!(angle_error(s.q[2], q[2]) < 1e-12, "{s:?} vs {q:?}");
            for i in 3..6 {
                assert!((s.q[i] - q[i]).abs() < 1e-12, "{s:?} vs {q:?}");
            }
            for k in 0..4 {
                assert!((s.f[k] - f[k]).abs() < 1e-12, "{s:?} vs {f:?}");
            }
        }
    }

    // Only the second segment, to its own file.
    let only = dir.join("second.csv");
    let (code, stdout, stderr) = asv(&[
        "import",
        "--map",
        map.to_str().unwrap(),
        raw.to_str().unwrap(),
        "--out",
        only.to_str().unwrap(),
        "--segment",
        "2",
    ]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let rec = Recording::load(&only).unwrap();
    assert!((rec.samples[0].t - 24.0).abs() < 1e-9);
    assert!(!dir.join("second-2.csv").exists());
}

#[test]
fn bad_input_exits_2_with_a_located_message() {
    let dir = scratch("bad");
    let raw = write_log(&dir);
    let out = dir.join("rec.csv");
    let cases: [(&str, String, &str); 4] = [
        ("unit", MAP.replace("unit = \"kn\"", "unit = \"knots\""), "map.toml:14: key velocity.u.unit: expected one of"),
        ("column", MAP.replace("\"compass\"", "\"Compass\""), "did you mean 'compass'?"),
        ("segment", MAP.to_string(), "--segment 3: the log has 2 segments"),
        ("thrusters", MAP.split("[[thruster]]").next().unwrap().to_string(), "map.toml:1: key thruster"),
    ];
    for (name, src, expected) in cases {
        let map = dir.join("map.toml");
        std::fs::write(&map, &src).unwrap();
        let mut args =
            vec!["import", "--map", map.to_str().unwrap(), raw.to_str().unwrap(), "--out", out.to_str().unwrap()];
        if name == "segment" {
            args.extend(["--segment", "3"]);
        }
        let (code, stdout, stderr) = asv(&args);
        assert_eq!(code, 2, "{name}: {stdout}{stderr}");
        assert!(stderr.contains(expected), "{name}: {stderr}");
        assert!(!out.exists(), "{name}: wrote {}", out.display());
    }
    // A bad row in the log.
    let map = dir.join("map.toml");
    std::fs::write(&map, MAP).unwrap();
    let text = std::fs::read_to_string(&raw).unwrap();
    let broken = dir.join("broken.csv");
    let mut lines: Vec<&str> = text.lines().collect();
    lines[4] = "400,0.001,0.002,12.0,oops,0,0,1,1,1,0.001";
    std::fs::write(&broken, lines.join("\n")).unwrap();
    let (code, _, stderr) =
        asv(&["import", "--map", map.to_str().unwrap(), broken.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("broken.csv:5: column 'surge_kn': expected a number, found \"oops\""), "{stderr}");
    // A log that is not there.
    let (code, _, stderr) =
        asv(&["import", "--map", map.to_str().unwrap(), "nowhere.csv", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("nowhere.csv"), "{stderr}");
    assert!(!out.exists());
}

/// `asv diagnose` on a campaign imported from a logger's units finds what it finds on
/// the simulator's own recording: the import keeps what the diagnosis needs. The log
/// has ISO-8601 stamps, positions in km, compass degrees and thrusts in kN, and no
/// velocities (derived by the import), so the two recordings differ by the derivation.
#[test]
fn an_imported_campaign_diagnoses_like_the_original() {
    let dir = scratch("diagnose");
    let campaign =
        sim::campaign::Campaign { excitation: 80.0, tracking: 40.0, bound: 6.0, seed: 1, ..Default::default() };
    let original = sim::campaign::record(&Scenario::paper(), &campaign);
    original.save(&dir.join("orig.csv")).unwrap();
    let mut log = String::from("stamp;n_km;e_km;hdg;port;stbd;bow;stern\n");
    for s in &original.samples {
        let ms = (s.t * 1000.0).round() as i64;
        let (sec, frac) = (ms / 1000, ms % 1000);
        log.push_str(&format!(
            "2026-06-01T10:{:02}:{:02}.{frac:03}Z;{:?};{:?};{:?};{:?};{:?};{:?};{:?}\n",
            sec / 60,
            sec % 60,
            s.q[0] / 1000.0,
            s.q[1] / 1000.0,
            s.q[2].to_degrees().rem_euclid(360.0),
            s.f[0] / 1000.0,
            s.f[1] / 1000.0,
            s.f[2] / 1000.0,
            s.f[3] / 1000.0
        ));
    }
    std::fs::write(dir.join("raw.csv"), log).unwrap();
    let map = r#"[log]
delimiter = ";"
[time]
column = "stamp"
unit = "iso8601"
[position]
north = { column = "n_km", unit = "km" }
east = { column = "e_km", unit = "km" }
[heading]
column = "hdg"
unit = "deg"
[[thruster]]
column = "port"
unit = "kN"
[[thruster]]
column = "stbd"
unit = "kN"
[[thruster]]
column = "bow"
unit = "kN"
[[thruster]]
column = "stern"
unit = "kN"
"#;
    std::fs::write(dir.join("map.toml"), map).unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    let (code, stdout, stderr) =
        asv(&["import", "--map", &path("map.toml"), &path("raw.csv"), "--out", &path("imported.csv")]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stdout.contains("derived from positions and heading: u, v, r"), "{stdout}");

    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../specs/nominal.toml");
    let findings = |recording: &str| {
        let json = path(&format!("{recording}.json"));
        let (code, stdout, stderr) = asv(&[
            "diagnose",
            "--model",
            model,
            "--recording",
            &path(recording),
            "--out",
            &path(&format!("{recording}.out")),
            "--json",
            &json,
            "-q",
        ]);
        assert_eq!(code, 0, "{stdout}{stderr}");
        let d: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        d["findings"].as_array().unwrap().clone()
    };
    let (a, b) = (findings("orig.csv"), findings("imported.csv"));
    let effects =
        |f: &[serde_json::Value]| f.iter().map(|x| x["effect"].as_str().unwrap().to_owned()).collect::<Vec<_>>();
    assert_eq!(effects(&a), effects(&b));
    assert!(!a.is_empty());
    for (fa, fb) in a.iter().zip(&b) {
        for (name, va) in fa["parameters"].as_object().unwrap() {
            let (va, vb) = (va.as_f64().unwrap(), fb["parameters"][name].as_f64().unwrap());
            let sigma = fa["uncertainty"][name].as_f64().unwrap_or(0.0);
            eprintln!("{}: {name} = {va} on the original, {vb} imported (+- {sigma})", fa["effect"]);
            // The derivation moves an estimate by much less than its own uncertainty.
            assert!((va - vb).abs() <= 0.25 * sigma + 1e-3 * va.abs(), "{name}: {va} vs {vb} (+- {sigma})");
        }
    }
}
