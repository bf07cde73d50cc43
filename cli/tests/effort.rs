//! `asv compare --effort-sweep` and the classical controllers, end to end.

use std::path::{Path, PathBuf};
use std::process::Command;

fn asv() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_asv"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    // The solver cache of the tests: in this profile's temporary folder, building
    // in the workspace's target folder (whose compiled dependencies it reuses).
    let target = Path::new(env!("CARGO_BIN_EXE_asv")).ancestors().nth(2).unwrap().to_path_buf();
    c.env("ASV_CACHE_DIR", Path::new(env!("CARGO_TARGET_TMPDIR")).join("asv-cache"))
        .env("ASV_CACHE_TARGET_DIR", target);
    c
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asv-effort-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn compare(dir: &Path, spec: &str, extra: &[&str]) -> serde_json::Value {
    let json = dir.join(format!("{}.json", extra.join("_").replace([',', '/', '.'], "-")));
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, "[simulation]\nduration = 40.0\nconvergence_time = 10.0\n[noise]\nenabled = true\n")
        .unwrap();
    let mut args = vec!["compare", "--spec", spec, "--seeds", "2", "--first-seed", "6", "-q"];
    args.extend(["--scenario", scenario.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    args.extend(["--json", json.to_str().unwrap()]);
    args.extend(extra);
    let out = asv().args(&args).output().unwrap();
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

/// The sweep at W_R x 0.5 is the comparison of a spec whose input weights
/// are halved in its file (a different path: parsed, hashed and built on its
/// own); the sweep's scale 1 is the plain comparison; the at-equal table reads
/// the curves where they are.
#[test]
fn effort_sweep_scales_the_input_weight_and_reads_curves_at_equal_thrust() {
    let dir = temp("sweep");
    let kinds = "nominal,offset-free,observer";
    let swept = compare(&dir, "asv.toml", &["--controllers", kinds, "--effort-sweep", "0.5,1", "--levels", "0.5,0.9"]);
    let plain = compare(&dir, "asv.toml", &["--controllers", kinds]);
    let src = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../asv.toml")).unwrap();
    let halved_src = src.replace("input = [1.0, 1.0, 1.0, 1.0]", "input = [0.5, 0.5, 0.5, 0.5]");
    assert_ne!(src, halved_src, "asv.toml's cost.input line changed; update this test");
    let halved_spec = dir.join("halved.toml");
    std::fs::write(&halved_spec, halved_src.replace("name = \"asv\"", "name = \"asv_halved\"")).unwrap();
    let halved = compare(&dir, halved_spec.to_str().unwrap(), &["--controllers", kinds]);

    let sweep = &swept["effort_sweep"];
    assert_eq!(sweep["scales"], serde_json::json!([0.5, 1.0]));
    for name in ["nominal", "offset-free", "observer"] {
        let pts = sweep["controllers"][name].as_array().unwrap();
        assert_eq!(pts.len(), 2);
        for (pt, other) in [(&pts[0], &halved), (&pts[1], &plain)] {
            let c = &other["controllers"][name];
            for key in ["distance_mean", "heading_mean", "f_rms"] {
                assert_eq!(pt[key], c[key], "{name} {key}: sweep {} vs {}", pt[key], c[key]);
            }
        }
        // A lower input weight buys tracking with thrust.
        assert!(pts[0]["f_rms"].as_f64() > pts[1]["f_rms"].as_f64(), "{name}: {pts:?}");
        // The table: linear interpolation between the two points, null outside.
        let (f0, f1) = (pts[1]["f_rms"].as_f64().unwrap(), pts[0]["f_rms"].as_f64().unwrap());
        let (d0, d1) = (pts[1]["distance_mean"].as_f64().unwrap(), pts[0]["distance_mean"].as_f64().unwrap());
        let at = &sweep["at_equal_f_rms"]["distance"][name];
        for (i, level) in [0.5, 0.9].into_iter().enumerate() {
            if level >= f0 && level <= f1 {
                let want = d0 + (d1 - d0) * (level - f0) / (f1 - f0);
                assert!((at[i].as_f64().unwrap() - want).abs() < 1e-12, "{name} at {level}: {}", at[i]);
            } else {
                assert!(at[i].is_null(), "{name} at {level} N: {} outside [{f0}, {f1}]", at[i]);
            }
        }
    }
    assert!(dir.join("effort_distance.png").exists() && dir.join("effort_heading.svg").exists());
    // Without the sweep the JSON has no sweep key (the paper's JSON is unchanged).
    assert!(plain.get("effort_sweep").is_none());
    assert!(plain["observer"].is_object());
}

/// Bad sweep and controller arguments are errors with exit code 2 and a message.
#[test]
fn bad_sweep_and_controller_arguments_exit_2() {
    let dir = temp("bad");
    let obs = dir.join("observer.toml");
    std::fs::write(&obs, "[observer]\nwave_frequency = 2.0\nwave_damping = -1.0\n").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--controllers", "nominal,plain"], "unknown controller `plain`"),
        (vec!["--effort-sweep", "0.5,-1"], "positive number"),
        (vec!["--effort-sweep", "abc"], "invalid value"),
        (vec!["--controllers", "observer", "--observer-config", obs.to_str().unwrap()], ":3: observer.wave_damping"),
    ];
    for (extra, want) in cases {
        let mut args = vec!["compare", "--seeds", "1", "--first-seed", "6", "-q", "--out", dir.to_str().unwrap()];
        args.extend(&extra);
        let out = asv().args(&args).output().unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {text}");
        assert!(text.contains(want), "{extra:?}: `{want}` not in {text}");
    }
}

/// `--suite`: each scenario's figures are those of `asv compare --scenario`
/// on that file at its own seed, and the mean is their mean; `--suite-set`
/// picks the tuning or scoring scenarios.
#[test]
fn suite_runs_each_scenario_at_its_own_seed_and_averages_them() {
    let dir = temp("suite");
    let scenarios = [
        ("a_calm", 31_001, "[waves]\nforce_noise = 0.5\n", true),
        ("b_windy", 31_002, "[wind]\nspeed = 6.0\n", false),
        ("c_turning", 31_003, "[current]\nturn_rate = 0.01\n", false),
    ];
    let mut index = String::from("seed = 1\n");
    for (name, seed, extra, tuning) in scenarios {
        std::fs::write(
            dir.join(format!("{name}.toml")),
            format!("[simulation]\nseed = {seed}\nduration = 30.0\nconvergence_time = 10.0\n[noise]\nenabled = true\n{extra}"),
        )
        .unwrap();
        index.push_str(&format!("\n[[scenario]]\nname = \"{name}\"\nfile = \"{name}.toml\"\ntuning = {tuning}\n"));
    }
    std::fs::write(dir.join("suite.toml"), index).unwrap();
    let json = dir.join("suite.json");
    let out = asv()
        .args(["compare", "-q", "--seeds", "1", "--controllers", "nominal,observer", "--suite", dir.to_str().unwrap()])
        .args(["--out", dir.to_str().unwrap(), "--json", json.to_str().unwrap()])
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    assert!(text.contains("b_windy") && !text.contains("a_calm"), "the scoring set only: {text}");
    let suite: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let ran = suite["scenarios"].as_array().unwrap();
    assert_eq!(ran.len(), 2);
    for (sc, (name, seed, _, _)) in ran.iter().zip(&scenarios[1..]) {
        assert_eq!(sc["name"], *name);
        let one = dir.join(format!("{name}.json"));
        let out = asv()
            .args(["compare", "-q", "--controllers", "nominal,observer", "--seeds", "1"])
            .args(["--first-seed", &seed.to_string(), "--scenario", dir.join(format!("{name}.toml")).to_str().unwrap()])
            .args(["--out", dir.to_str().unwrap(), "--json", one.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(out.status.success());
        let single: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&one).unwrap()).unwrap();
        for c in ["nominal", "observer"] {
            for key in ["distance_mean", "heading_mean", "f_rms"] {
                assert_eq!(sc["comparison"]["controllers"][c][key], single["controllers"][c][key], "{name} {c} {key}");
            }
        }
    }
    for c in ["nominal", "observer"] {
        let mean: f64 =
            ran.iter().map(|s| s["comparison"]["controllers"][c]["distance_mean"].as_f64().unwrap()).sum::<f64>() / 2.0;
        assert!((suite["mean"][c]["distance_mean"].as_f64().unwrap() - mean).abs() < 1e-15);
    }
    let tuning = asv()
        .args([
            "compare",
            "-q",
            "--seeds",
            "1",
            "--controllers",
            "nominal",
            "--suite",
            dir.to_str().unwrap(),
            "--suite-set",
            "tuning",
        ])
        .args(["--out", dir.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&tuning.stdout);
    assert!(tuning.status.success() && text.contains("a_calm") && !text.contains("b_windy"), "{text}");
}

/// `asv track` runs the classical controllers by name, on a spec with or
/// without a residual and refuses to dump the observer's steps; the observer is the default.
#[test]
fn track_runs_the_classical_controllers() {
    let dir = temp("track");
    for (spec, kind, label) in [
        ("asv.toml", "offset-free", "output bias"),
        ("asv.toml", "observer", "Kalman observer"),
        ("specs/nominal.toml", "observer", "Kalman observer"),
        ("asv.toml", "net-observer", "residual weights/paper.safetensors + Kalman observer"),
    ] {
        let out = asv()
            .args(["track", "-q", "--duration", "20", "--spec", spec, "--controller", kind, "--out"])
            .arg(dir.join(kind))
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success() && text.contains(label), "{spec} {kind}: {text}");
    }
    let out = asv().args(["track", "-q", "--controller", "observer", "--dump"]).arg(dir.join("dump")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot be dumped"));
    // The default is the observer (the best measured at equal thrust), and the
    // plain MPC where the observer cannot run: with --dump and the generic solver.
    for (extra, observer) in [(&[][..], true), (&["--dump", "DUMP"][..], false), (&["--solver", "generic"][..], false)]
    {
        let extra: Vec<String> = extra.iter().map(|a| a.replace("DUMP", dir.join("dump").to_str().unwrap())).collect();
        let out = asv()
            .args(["track", "-q", "--duration", "5", "--out"])
            .arg(dir.join("default"))
            .args(&extra)
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "{extra:?}: {text}");
        assert_eq!(text.contains("Kalman observer"), observer, "{extra:?}: {text}");
    }
}
