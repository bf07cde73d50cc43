//! `asv diagnose` end to end: a recording with concealed quadratic damping and
//! a clean one through the binary, and every class of bad input, which must
//! exit with code 2, say what is wrong, and leave `--out` untouched.

use sim::campaign::{record, Campaign};
use sim::recording::Recording;
use sim::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::Command;

const SIM_HULL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../diagnose/tests/fixtures/sim_hull.toml");

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asv-diagnose-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn calm(seed: u64) -> Scenario {
    let mut s = Scenario::paper();
    s.simulation.seed = seed;
    s.waves.enabled = false;
    s.wind.enabled = false;
    s.current.enabled = false;
    s.noise.enabled = true;
    s
}

fn save(rec: &Recording, path: &Path) {
    rec.save(path).unwrap();
}

fn asv(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_asv")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// `asv diagnose --quiet` with a model, a training recording, and optionally a
/// held-out recording and a JSON copy.
fn diagnose(
    model: &str,
    train: &Path,
    heldout: Option<&Path>,
    out: &Path,
    json: Option<&Path>,
) -> (i32, String, String) {
    let mut args = vec![
        "diagnose",
        "--model",
        model,
        "--recording",
        train.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    if let Some(h) = heldout {
        args.extend(["--heldout", h.to_str().unwrap()]);
    }
    if let Some(j) = json {
        args.extend(["--json", j.to_str().unwrap()]);
    }
    asv(&args)
}

#[test]
fn concealed_quadratic_damping_is_named_patched_and_the_fit_improves() {
    let dir = scratch("quad");
    let mut s = calm(3);
    s.vessel.damping_quadratic = [5.0, 8.0, 0.5];
    save(&record(&s, &Campaign { seed: 3, ..Default::default() }), &dir.join("train.csv"));
    let mut h = s.clone();
    h.simulation.seed = 33;
    save(
        &record(&h, &Campaign { seed: 33, excitation: 60.0, tracking: 30.0, ..Default::default() }),
        &dir.join("held.csv"),
    );
    let out = dir.join("out");
    let json = dir.join("d.json");
    let (code, stdout, stderr) =
        diagnose(SIM_HULL, &dir.join("train.csv"), Some(&dir.join("held.csv")), &out, Some(&json));
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("quadratic_damping"), "{stdout}");
    let d: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let same: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("diagnosis.json")).unwrap()).unwrap();
    assert_eq!(d, same);
    assert_eq!(d["mismatch"], true);
    let findings = d["findings"].as_array().unwrap();
    assert_eq!(findings.len(), 1, "{findings:?}");
    assert_eq!(findings[0]["effect"], "quadratic_damping");
    assert_eq!(findings[0]["axes"], serde_json::json!(["surge", "sway", "yaw"]));
    let x = findings[0]["parameters"]["X_|u|u"].as_f64().unwrap();
    assert!((x - 5.0).abs() < 0.5, "X_|u|u = {x}");
    assert!(findings[0]["confidence"].as_f64().unwrap() > 0.95);
    assert!(findings[0]["explanation"].as_str().unwrap().contains("square of the speed"));
    assert_eq!(d["fit"]["evaluated_on"], "held-out");
    let five = |which: &str| d["fit"][which]["open_loop"][1]["position_rmse"].as_f64().unwrap();
    assert!(five("after") < 0.5 * five("before"), "{} -> {}", five("before"), five("after"));
    // Weighted by predictability, on the same windows: the patched model within 20 % of the
    // floor start-state noise leaves (the truth here is the patched family itself).
    let c = &d["fit"]["conditioned"];
    let (after, floor) = (c["after"].as_f64().unwrap(), c["floor"].as_f64().unwrap());
    // The same windows but the first two: the first start estimate needs the 2 s before it.
    let arc = (diagnose::replay::START_ARC_SECONDS / diagnose::replay::RESTART_SECONDS).round() as u64;
    assert_eq!(
        c["windows"].as_u64().unwrap() + arc,
        d["fit"]["after"]["open_loop"][1]["windows"].as_u64().unwrap(),
        "{c}"
    );
    assert!(after < 1.2 * floor && after < 0.5 * c["before"].as_f64().unwrap(), "{c}");
    // The patched model is where the JSON says, and the code generator accepts it.
    let patched = PathBuf::from(d["patched_model"].as_str().unwrap());
    assert_eq!(patched, out.join("sim_hull.diagnosed.toml"));
    let src = std::fs::read_to_string(&patched).unwrap();
    assert!(src.contains("damping_quadratic = ["), "{src}");
    let (spec, files) = codegen::generate(&src, "patched").expect("codegen accepts the patched model");
    assert_eq!(spec.name, "asv_sim_hull_diagnosed");
    assert!(!files.is_empty());
    // Report and plots.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("## Findings") && report.contains("quadratic_damping") && report.contains("residual_yaw.png")
    );
    for f in ["residual_surge", "residual_sway", "residual_yaw", "spectrum"] {
        for ext in ["svg", "png"] {
            let p = out.join(format!("{f}.{ext}"));
            assert!(std::fs::metadata(&p).map(|m| m.len() > 1000).unwrap_or(false), "{} missing", p.display());
        }
    }
    assert!(std::fs::read_dir(&out).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().starts_with("regime_")));
    // Nothing is left beside the output folder.
    let leftovers: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_clean_recording_has_no_mismatch_and_no_patch() {
    let dir = scratch("clean");
    save(
        &record(&calm(5), &Campaign { seed: 5, excitation: 60.0, tracking: 30.0, ..Default::default() }),
        &dir.join("train.csv"),
    );
    let out = dir.join("out");
    let (code, stdout, stderr) = diagnose(SIM_HULL, &dir.join("train.csv"), None, &out, None);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("no significant mismatch"), "{stdout}");
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("diagnosis.json")).unwrap()).unwrap();
    assert_eq!(d["mismatch"], false);
    assert_eq!(d["findings"], serde_json::json!([]));
    assert!(d["patched_model"].is_null());
    assert_eq!(d["fit"]["evaluated_on"], "training");
    assert!(!out.join("sim_hull.diagnosed.toml").exists());
    assert!(std::fs::read_to_string(out.join("report.md")).unwrap().contains("No significant mismatch"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A valid 90 s recording's CSV text, to corrupt.
fn good_csv() -> String {
    let rec = record(&calm(9), &Campaign { seed: 9, excitation: 60.0, tracking: 30.0, ..Default::default() });
    let mut buf = Vec::new();
    rec.write_csv(&mut buf).unwrap();
    String::from_utf8(buf).unwrap()
}

fn edit_line(csv: &str, line: usize, f: impl Fn(&str) -> String) -> String {
    csv.lines().enumerate().map(|(i, l)| if i + 1 == line { f(l) } else { l.to_string() } + "\n").collect()
}

/// Runs `asv diagnose` on a bad input with an existing `--out` folder holding a
/// marker file; returns stderr after checking the exit code and that the
/// folder is exactly as it was.
fn rejected(name: &str, model: &str, train_csv: &str, heldout_csv: Option<&str>) -> String {
    let dir = scratch(name);
    let train = dir.join("train.csv");
    std::fs::write(&train, train_csv).unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("marker.txt"), "earlier run").unwrap();
    let held = dir.join("held.csv");
    if let Some(h) = heldout_csv {
        std::fs::write(&held, h).unwrap();
    }
    let (code, stdout, stderr) = diagnose(model, &train, heldout_csv.map(|_| held.as_path()), &out, None);
    assert_eq!(code, 2, "{name}: exit {code}\n{stdout}\n{stderr}");
    let files: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(files, vec!["marker.txt".to_string()], "{name}: --out was touched");
    let beside: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(beside.is_empty(), "{name}: {beside:?}");
    assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    let _ = std::fs::remove_dir_all(&dir);
    stderr
}

#[test]
fn bad_recordings_are_rejected_with_their_line_and_nothing_is_written() {
    let csv = good_csv();
    let nan = edit_line(&csv, 40, |l| {
        let mut f: Vec<&str> = l.split(',').collect();
        f[4] = "NaN";
        f.join(",")
    });
    let e = rejected("nan", SIM_HULL, &nan, None);
    assert!(e.contains("line 40") && e.contains("not finite"), "{e}");
    // A dropped sample: the time step jumps.
    let gap: String = csv.lines().enumerate().filter(|(i, _)| *i != 100).map(|(_, l)| format!("{l}\n")).collect();
    let e = rejected("gap", SIM_HULL, &gap, None);
    assert!(e.contains("line 101") && e.contains("time step"), "{e}");
    // A row stamped before its predecessor: time goes backwards.
    let earlier = csv.lines().nth(198).unwrap().split(',').next().unwrap().to_string();
    let back = edit_line(&csv, 201, |l| format!("{earlier},{}", l.split_once(',').unwrap().1));
    let e = rejected("unsorted", SIM_HULL, &back, None);
    assert!(e.contains("line 201") && e.contains("strictly increasing"), "{e}");
    // Irregular sampling: one stamp off by 30 ms.
    let e = rejected(
        "irregular",
        SIM_HULL,
        &edit_line(&csv, 300, |l| {
            let (t, rest) = l.split_once(',').unwrap();
            format!("{},{rest}", t.parse::<f64>().unwrap() + 0.03)
        }),
        None,
    );
    assert!(e.contains("line 300") && e.contains("time step"), "{e}");
}

#[test]
fn too_short_recordings_say_how_much_is_needed() {
    let csv = good_csv();
    let short: String = csv.lines().take(302).map(|l| format!("{l}\n")).collect();
    let e = rejected("short", SIM_HULL, &short, None);
    assert!(e.contains("30.0 s of data") && e.contains("training recording needs at least 60 s (601 samples"), "{e}");
    let tiny: String = csv.lines().take(5).map(|l| format!("{l}\n")).collect();
    let e = rejected("tiny", SIM_HULL, &tiny, None);
    assert!(e.contains("expected at least"), "{e}");
    let held: String = csv.lines().take(101).map(|l| format!("{l}\n")).collect();
    let e = rejected("short-heldout", SIM_HULL, &csv, Some(&held));
    assert!(e.contains("a held-out recording needs at least 20 s"), "{e}");
    // A recording where nothing is commanded cannot identify anything.
    let idle: String = csv
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                return format!("{l}\n");
            }
            let f: Vec<&str> = l.split(',').collect();
            format!("{},0,0,0,0\n", f[..7].join(","))
        })
        .collect();
    let e = rejected("idle", SIM_HULL, &idle, None);
    assert!(e.contains("every thruster command is constant"), "{e}");
}

#[test]
fn bad_models_are_rejected_with_their_position() {
    let csv = good_csv();
    let dir = scratch("models");
    let typo = dir.join("typo.toml");
    std::fs::write(&typo, std::fs::read_to_string(SIM_HULL).unwrap().replace("damping = [", "dampng = [")).unwrap();
    let e = rejected("typo", typo.to_str().unwrap(), &csv, None);
    assert!(e.contains("typo.toml:") && e.contains("dampng"), "{e}");
    let coupled = concat!(env!("CARGO_MANIFEST_DIR"), "/../specs/coupled.toml");
    let e = rejected("three-thrusters", coupled, &csv, None);
    assert!(e.contains("3 thrusters") && e.contains("4-thruster model"), "{e}");
    let missing = dir.join("nope.toml");
    let e = rejected("missing", missing.to_str().unwrap(), &csv, None);
    assert!(e.contains("nope.toml"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
