//! `asv dataset`, `asv train`, `asv compare` and the learning options of
//! `asv track` and `asv solve`, end to end, with every bad-input class.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn asv() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_asv"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    c
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asv-learning-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    asv().args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Mean distance error (m), mean |heading error| (rad) after `convergence`
/// seconds, and F_RMS (N) of a recording `asv track` wrote, read as plain CSV
/// and scored against the paper's reference (section V-C) integrated here: the
/// sinusoid `y = A sin(2 pi x / L)` (A = 1 m, L = 10 m) followed at 0.2 m/s
/// along the path, heading along the path. The scenario's sensors are exact
/// (no noise by default), so the recorded states are the true ones.
fn metrics_from_csv(path: &Path, convergence: f64) -> (f64, f64, f64) {
    let (a, k, speed) = (1.0, 2.0 * std::f64::consts::PI / 10.0, 0.2);
    let csv = std::fs::read_to_string(path).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,x,y,psi,u,v,r,f1,f2,f3,f4"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    // x(t) along the path: dx/dt = speed / sqrt(1 + (A k cos kx)^2), RK4 of 1 ms.
    let rate = |x: f64| speed / (1.0 + (a * k * (k * x).cos()).powi(2)).sqrt();
    let (mut x, mut t, h) = (0.0, 0.0, 1e-3);
    let (mut dist, mut head, mut effort, mut n) = (0.0, 0.0, 0.0, 0.0);
    for row in &rows {
        while t < row[0] - 1e-9 {
            let k1 = rate(x);
            let k2 = rate(x + h / 2.0 * k1);
            let k3 = rate(x + h / 2.0 * k2);
            let k4 = rate(x + h * k3);
            x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            t += h;
        }
        effort += row[7..11].iter().map(|f| f * f).sum::<f64>();
        if row[0] >= convergence {
            let (y, psi) = (a * (k * x).sin(), (a * k * (k * x).cos()).atan());
            dist += ((row[1] - x).powi(2) + (row[2] - y).powi(2)).sqrt();
            let e = (row[3] - psi).rem_euclid(2.0 * std::f64::consts::PI);
            head += e.min(2.0 * std::f64::consts::PI - e);
            n += 1.0;
        }
    }
    (dist / n, head / n, (effort / rows.len() as f64).sqrt())
}

/// A small dataset, a quick training on it, and the comparison it feeds.
#[test]
fn dataset_train_compare_pipeline() {
    let dir = temp("pipeline");
    let cfg = dir.join("data.toml");
    std::fs::write(&cfg, "[dataset]\nruns = 4\nduration = 30.0\nseed = 500\n").unwrap();
    let data = dir.join("data");
    let o = run(&["dataset", "--quiet", "--config", cfg.to_str().unwrap(), "--out", data.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(manifest["scenario_seeds"], serde_json::json!([500, 501, 502, 503]));
    for i in 0..4 {
        let rec = sim::recording::Recording::load(&data.join(format!("run_{i:04}.csv"))).unwrap();
        assert_eq!(rec.samples.len(), 300);
    }
    // Reproducible: the same recipe writes the same recordings.
    let again = dir.join("again");
    assert!(run(&["dataset", "-q", "--config", cfg.to_str().unwrap(), "--out", again.to_str().unwrap()])
        .status
        .success());
    for f in ["run_0000.csv", "run_0003.csv", "dataset.json"] {
        assert_eq!(std::fs::read(data.join(f)).unwrap(), std::fs::read(again.join(f)).unwrap(), "{f}");
    }

    let w = dir.join("w.safetensors");
    let o = run(&[
        "train",
        "-q",
        "--quick",
        "--epochs",
        "3",
        "--data",
        data.to_str().unwrap(),
        "--out",
        w.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("validation RMS"), "{}", text(&o));
    for f in ["w.safetensors", "w_loss.svg", "w_loss.png", "w_train.json"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let weights = runtime::WeightsFile::load(&w).unwrap();
    assert_eq!(weights.extra["train_scenario_seeds"], "[500,501,502,503]");
    // Reproducible from the seed.
    let w2 = dir.join("w2.safetensors");
    let o = run(&[
        "train",
        "-q",
        "--quick",
        "--epochs",
        "3",
        "--data",
        data.to_str().unwrap(),
        "--out",
        w2.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert_eq!(std::fs::read(&w).unwrap(), std::fs::read(&w2).unwrap());

    let json = dir.join("compare.json");
    let out = dir.join("compare");
    let o = run(&[
        "compare",
        "-q",
        "--seeds",
        "2",
        "--online",
        "--weights",
        w.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("nominal") && t.contains("pretrained"), "{t}");
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(c["seeds"], serde_json::json!([1, 2]));
    let nominal = &c["controllers"]["nominal"];
    assert_eq!(nominal["per_seed"].as_array().unwrap().len(), 2);
    assert_eq!(c["controllers"]["online"]["per_seed"].as_array().unwrap().len(), 2);
    assert!(c["reduction_vs_nominal"]["online"]["distance"].is_f64());
    // Each seed's figures against `asv track` of that seed and controller (the
    // same loop through another command), and against what its recording
    // says: the metrics recomputed here from track.csv and the paper's
    // reference path, integrated here.
    let tracks: Vec<(&str, u64, PathBuf)> = ["nominal", "pretrained"]
        .into_iter()
        .flat_map(|kind| [1, 2].map(|seed| (kind, seed, dir.join(format!("track_{kind}_{seed}")))))
        .collect();
    let children: Vec<_> = tracks
        .iter()
        .map(|(kind, seed, out)| {
            asv()
                .args(["track", "-q", "--controller", kind, "--weights", w.to_str().unwrap(), "--seed"])
                .arg(seed.to_string())
                // What `asv compare` runs: the Table I feedforward for both.
                .args(["--feedforward", "table-i", "--out", out.to_str().unwrap(), "--json"])
                .arg(out.join("track.json"))
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut from_csv = std::collections::BTreeMap::new();
    for ((kind, seed, out), child) in tracks.iter().zip(children) {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "track {kind} seed {seed}: {}", text(&o));
        let per_seed = c["controllers"][kind]["per_seed"].as_array().unwrap();
        let entry = per_seed.iter().find(|e| e["seed"] == *seed).unwrap_or_else(|| panic!("{kind}: no seed {seed}"));
        let track: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("track.json")).unwrap()).unwrap();
        let m = &track["metrics"];
        let recomputed = metrics_from_csv(&out.join("track.csv"), 20.0);
        for (key, in_track, mine) in [
            ("distance", "mean_distance_error", recomputed.0),
            ("heading", "mean_heading_error", recomputed.1),
            ("f_rms", "f_rms", recomputed.2),
        ] {
            let figure = entry[key].as_f64().unwrap();
            let tracked = m[in_track].as_f64().unwrap();
            assert!(
                (figure - tracked).abs() <= 1e-12 * tracked.abs(),
                "{kind} seed {seed} {key}: compare {figure}, track {tracked}"
            );
            assert!((figure - mine).abs() < 1e-10, "{kind} seed {seed} {key}: compare {figure}, from track.csv {mine}");
        }
        from_csv.insert((*kind, *seed), recomputed.0);
    }
    // The reduction is what the recordings say.
    let mean = |kind| (from_csv[&(kind, 1)] + from_csv[&(kind, 2)]) / 2.0;
    let red = c["reduction_vs_nominal"]["pretrained"]["distance"].as_f64().unwrap();
    let want = 1.0 - mean("pretrained") / mean("nominal");
    assert!((red - want).abs() < 1e-8, "reduction {red}, from the recordings {want}");
    for f in ["compare_distance.svg", "compare_distance.png", "compare_heading.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }

    // Weights trained on an evaluation seed are refused.
    let cfg1 = dir.join("data1.toml");
    std::fs::write(&cfg1, "[dataset]\nruns = 1\nduration = 30.0\nseed = 2\n").unwrap();
    let data1 = dir.join("data1");
    assert!(run(&["dataset", "-q", "--config", cfg1.to_str().unwrap(), "--out", data1.to_str().unwrap()])
        .status
        .success());
    let w1 = dir.join("w1.safetensors");
    let o = run(&[
        "train",
        "-q",
        "--quick",
        "--epochs",
        "1",
        "--data",
        data1.to_str().unwrap(),
        "--out",
        w1.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&["compare", "-q", "--seeds", "3", "--weights", w1.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("was trained on scenario seed 2, which this comparison evaluates"), "{}", text(&o));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_learning_inputs_exit_2_with_a_message() {
    let dir = temp("bad");
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "[dataset]\nruns = 4\ndurations = 30.0\n").unwrap();
    let o = run(&["dataset", "-q", "--config", cfg.to_str().unwrap(), "--out", dir.join("d").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("bad.toml") && text(&o).contains("durations"), "{}", text(&o));
    std::fs::write(&cfg, "[dataset]\n[dataset.ranges]\nwind_speed = [5.0, 1.0]\n").unwrap();
    let o = run(&["dataset", "-q", "--config", cfg.to_str().unwrap(), "--out", dir.join("d").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("wind_speed must be [low, high]"), "{}", text(&o));

    // A spec without a residual has nothing to train.
    let rec_dir = dir.join("recs");
    std::fs::create_dir_all(&rec_dir).unwrap();
    let o = run(&["excite", "--duration", "20", "--out", rec_dir.join("a.csv").to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&[
        "train",
        "-q",
        "--spec",
        "specs/nominal.toml",
        "--data",
        rec_dir.to_str().unwrap(),
        "--out",
        "/dev/null",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no [residual] section"), "{}", text(&o));
    // A folder without recordings.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o =
        run(&["train", "-q", "--data", empty.to_str().unwrap(), "--out", dir.join("x.safetensors").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no dataset.json and no .csv recordings"), "{}", text(&o));
    // A broken recording is named with its line.
    std::fs::write(rec_dir.join("b.csv"), "t,x,y,psi,u,v,r,f1,f2,f3,f4\n0,0,0,0,0,0,0,0,0,0,nan\n").unwrap();
    let o = run(&[
        "train",
        "-q",
        "--data",
        rec_dir.to_str().unwrap(),
        "--out",
        dir.join("x.safetensors").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("b.csv"), "{}", text(&o));
    // Training noise on a feature the net does not have, or a negative one, and
    // a negative sensor noise for the observer's pass, are named with their file
    // and line before any recording is read.
    for (table, expected) in [
        ("[train.input_noise]\nu = 0.01\nw = 0.01\n", "noise.toml:4: [train] input_noise.w: `w` is not one of"),
        ("[train.input_noise]\nr = -0.01\n", "noise.toml:3: [train] input_noise.r must be a standard deviation"),
        (
            "[train.observer]\nwindow = true\nsensor_noise = [0.01, 0.01, 0.005, -0.01, 0.01, 0.005]\n",
            "noise.toml:4: [train] observer.sensor_noise must hold six",
        ),
    ] {
        let cfg = dir.join("noise.toml");
        std::fs::write(&cfg, format!("[train]\n{table}")).unwrap();
        let o = run(&[
            "train",
            "-q",
            "--data",
            empty.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            dir.join("x.safetensors").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2));
        assert!(text(&o).contains(expected), "{}", text(&o));
    }

    // Weights files: missing, garbage, for another model.
    let garbage = dir.join("garbage.safetensors");
    std::fs::write(&garbage, b"not weights").unwrap();
    for (w, msg) in
        [(dir.join("missing.safetensors"), "missing.safetensors"), (garbage.clone(), "not a valid safetensors file")]
    {
        let o =
            run(&["track", "-q", "--duration", "2", "--controller", "pretrained", "--weights", w.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains(msg), "{}", text(&o));
        let o = run(&["compare", "-q", "--weights", w.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    }
    let o = run(&[
        "track",
        "-q",
        "--duration",
        "2",
        "--spec",
        "specs/nominal.toml",
        "--controller",
        "pretrained",
        "--weights",
        "learn/tests/fixtures/torch_residual.safetensors",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("has no residual"), "{}", text(&o));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn track_switches_from_nominal_to_pretrained() {
    let dir = temp("switch");
    let json = dir.join("t.json");
    let o = run(&[
        "track",
        "-q",
        "--duration",
        "30",
        "--switch-at",
        "15",
        "--out",
        dir.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("nominal until 15 s, then with residual weights/paper.safetensors"), "{}", text(&o));
    let svg = std::fs::read_to_string(dir.join("track_errors.svg")).unwrap();
    assert!(svg.contains("switch at 15 s"));
    // Up to the switch the run is the nominal controller's, to the bit (with
    // the reference inputs a run with a network gets by default).
    let nominal = dir.join("nominal");
    let o = run(&[
        "track",
        "-q",
        "--controller",
        "nominal",
        "--duration",
        "30",
        "--feedforward",
        "table-i",
        "--out",
        nominal.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let a = sim::recording::Recording::load(&dir.join("track.csv")).unwrap();
    let b = sim::recording::Recording::load(&nominal.join("track.csv")).unwrap();
    assert_eq!(a.samples[..150], b.samples[..150]);
    assert_ne!(a.samples[160..], b.samples[160..]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn solve_takes_weights_and_history() {
    let dir = temp("solve");
    // One step's instance from a short pretrained run.
    let dump = dir.join("dump");
    let o = run(&[
        "track",
        "-q",
        "--duration",
        "3",
        "--controller",
        "pretrained",
        "--dump",
        dump.to_str().unwrap(),
        "--dump-all",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let inst = dump.join("step_00020.json");
    // The dump carries the window and the weights, and replays to the applied command.
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&inst).unwrap()).unwrap();
    assert_eq!(v["history"].as_array().unwrap().len(), 22);
    assert!(v["weights"].as_str().unwrap().ends_with("weights/paper.safetensors"));
    let replay = run(&["solve", "--instance", inst.to_str().unwrap(), "--mode", "rti"]);
    assert!(replay.status.success(), "{}", text(&replay));
    let rec = sim::recording::Recording::load(&dir.join("track.csv")).unwrap();
    let u0: Vec<f64> = serde_json::from_slice::<serde_json::Value>(&replay.stdout).unwrap()["inputs"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (a, &b) in u0.iter().zip(&rec.samples[20].f) {
        assert!((a - b.clamp(-6.0, 6.0)).abs() < 1e-9, "{u0:?} vs {:?}", rec.samples[20].f);
    }
    v.as_object_mut().unwrap().remove("weights");
    let plain_inst = dir.join("plain.json");
    std::fs::write(&plain_inst, v.to_string()).unwrap();
    let plain = run(&["solve", "--instance", plain_inst.to_str().unwrap(), "--mode", "rti"]);
    assert!(plain.status.success(), "{}", text(&plain));
    let with = run(&[
        "solve",
        "--instance",
        plain_inst.to_str().unwrap(),
        "--mode",
        "rti",
        "--weights",
        "weights/paper.safetensors",
    ]);
    assert!(with.status.success(), "{}", text(&with));
    let u = |o: &Output| -> serde_json::Value {
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["inputs"].clone()
    };
    assert_ne!(u(&plain), u(&with), "the weights change the plan");
    // The generic solver agrees with the generated one under the same weights.
    let generic = run(&[
        "solve",
        "--instance",
        inst.to_str().unwrap(),
        "--mode",
        "rti",
        "--solver",
        "generic",
        "--weights",
        "weights/paper.safetensors",
    ]);
    assert!(generic.status.success(), "{}", text(&generic));
    let (a, b) = (u(&with), u(&generic));
    let first =
        |v: &serde_json::Value| v[0].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>();
    for (x, y) in first(&a).iter().zip(first(&b)) {
        assert!((x - y).abs() < 1e-4, "{a} vs {b}");
    }
    // A history of the wrong shape is named.
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&inst).unwrap()).unwrap();
    v["history"] = serde_json::json!(vec![vec![0.0; 7]; 3]);
    let bad = dir.join("bad.json");
    std::fs::write(&bad, v.to_string()).unwrap();
    let o = run(&["solve", "--instance", bad.to_str().unwrap(), "--mode", "rti"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("`history` needs 22 rows, found 3"), "{}", text(&o));
    std::fs::remove_dir_all(&dir).ok();
}

/// `asv track --controller online` in both learner modes, on a scenario with a
/// mid-run change; `asv compare` reports the recovery after it; bad online
/// settings are located errors.
#[test]
fn online_learning_in_track_and_compare() {
    let dir = temp("online");
    let sc = dir.join("change.toml");
    std::fs::write(
        &sc,
        "[simulation]\nduration = 40.0\n[[change]]\nat = 25.0\ncurrent_mean = 0.2\ncurrent_limits = [0.0, 0.4]\n",
    )
    .unwrap();
    for mode in ["thread", "step-locked"] {
        let json = dir.join(format!("{mode}.json"));
        let o = run(&[
            "track",
            "-q",
            "--controller",
            "online",
            "--learner",
            mode,
            "--scenario",
            sc.to_str().unwrap(),
            "--out",
            dir.join(mode).to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains("online learning"), "{}", text(&o));
        let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let online = &r["online"];
        assert!(online["learner"]["updates"].as_u64().unwrap() > 0, "{online}");
        assert_eq!(r["deadline_misses"].as_u64(), Some(0), "{r}");
        assert!(r["step_time_p99_us"].as_f64().unwrap() >= r["step_time_median_us"].as_f64().unwrap());
        if mode == "thread" {
            let link = &online["link"];
            assert_eq!(link["samples_sent"].as_u64().unwrap() + link["samples_dropped"].as_u64().unwrap(), 400);
            assert!(link["weights_applied"].as_u64().unwrap() > 0, "{link}");
            assert_eq!(online["thread"]["samples"], link["samples_sent"]);
        } else {
            assert!(online["link"].is_null());
        }
    }

    let json = dir.join("compare.json");
    let o = run(&[
        "compare",
        "-q",
        "--seeds",
        "1",
        "--online",
        "--scenario",
        sc.to_str().unwrap(),
        "--out",
        dir.join("compare").to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("around the change at 25 s"), "{}", text(&o));
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let after = &c["after_change"];
    assert_eq!(after["at"].as_f64(), Some(25.0));
    // The 30 s before the change are cut at the start; windows end at the run's end.
    assert_eq!(after["windows"], serde_json::json!([[0.0, 10.0], [10.0, 15.0]]));
    assert_eq!(after["distance"]["online"].as_array().unwrap().len(), 2);
    assert_eq!(c["online"]["method"], "output_bias");
    assert!(c["controllers"]["online"]["learner"]["pairs"].as_u64().unwrap() > 0);

    // Bad settings: a located error, exit 2, for both commands.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[online]\nforgetting = 0.98\nmethod = \"sgd\"\n").unwrap();
    for cmd in [&["track", "--controller", "online"][..], &["compare", "--online"][..]] {
        let mut args = cmd.to_vec();
        args.extend(["-q", "--online-config", bad.to_str().unwrap()]);
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains("bad.toml:3"), "{}", text(&o));
    }
    std::fs::write(&bad, "[online]\nforgetting = 1.5\n").unwrap();
    let o = run(&["track", "--controller", "online", "-q", "--online-config", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("forgetting must be in (0, 1]"), "{}", text(&o));
    let o = run(&["track", "--controller", "online", "-q", "--online-lr", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("lr must be a positive number"), "{}", text(&o));
}

/// `asv train` warns when the trained net cancels the model's thrust gain
/// through the newest thrusts (what a thruster lag the spec lacks teaches it,
/// and what leaves the plan without authority), and not when the vessel has
/// no lag: the same three-thruster boat and recipe, with a 0.2 s lag in the
/// truth or none.
#[test]
fn train_warns_when_the_net_cancels_the_thrust_gain() {
    let dir = temp("authority");
    let target = Path::new(env!("CARGO_BIN_EXE_asv")).ancestors().nth(2).unwrap().to_path_buf();
    let spec = dir.join("boat.toml");
    std::fs::write(
        &spec,
        "[solver]\nname = \"authority_boat\"\nhorizon = 40\ndt = 0.1\n\n\
         [vehicle]\nmass = [26.25, 40.0, 3.25]\ndamping = [8.0, 30.0, 3.0]\n\n\
         [vehicle.thrusters]\nlayout = [{ x = -0.5, y = -0.15, angle_deg = 0.0 }, { x = -0.5, y = 0.15, angle_deg = 0.0 }, { x = 0.45, y = 0.0, angle_deg = 90.0 }]\n\n\
         [cost]\nstate = [20.0, 20.0, 10.0, 5.0, 1.0, 5.0]\nterminal = [100.0, 100.0, 50.0, 25.0, 5.0, 25.0]\n\n\
         [bounds.input]\nlower = [-10.0, -10.0, -6.0]\nupper = [20.0, 20.0, 6.0]\n\n\
         [residual]\nhistory = 2.2\nhidden = [64, 64]\nfeatures = [\"u\", \"v\", \"r\", \"f1\", \"f2\", \"f3\"]\nnewest = [\"f1\", \"f2\", \"f3\"]\n",
    )
    .unwrap();
    let recipe = dir.join("recipe.toml");
    std::fs::write(&recipe, "[dataset]\nruns = 40\nduration = 60.0\nseed = 1000\n").unwrap();
    let mut gains = Vec::new();
    for lag in [0.2, 0.0] {
        let truth = dir.join(format!("truth-{lag}.toml"));
        std::fs::write(
            &truth,
            format!(
                "[vessel]\nmass = [[26.25, 0.0, 0.0], [0.0, 40.0, 0.0], [0.0, 0.0, 3.25]]\ndamping = [8.0, 30.0, 3.0]\n\
                 damping_quadratic = [6.0, 40.0, 2.0]\n\n[vessel.thrusters]\n\
                 layout = [{{ x = -0.5, y = -0.15, angle_deg = 0.0 }}, {{ x = -0.5, y = 0.15, angle_deg = 0.0 }}, {{ x = 0.45, y = 0.0, angle_deg = 90.0 }}]\n\n\
                 [vessel.actuators]\nlag = {lag}\nthrust_min = [-10.0, -10.0, -6.0]\nthrust_max = [20.0, 20.0, 6.0]\n"
            ),
        )
        .unwrap();
        let data = dir.join(format!("data-{lag}"));
        let weights = dir.join(format!("w-{lag}.safetensors"));
        let cache = |c: &mut Command| {
            c.env("ASV_CACHE_DIR", Path::new(env!("CARGO_TARGET_TMPDIR")).join("asv-cache"))
                .env("ASV_CACHE_TARGET_DIR", &target);
        };
        let mut c = asv();
        cache(&mut c);
        let out = c
            .args(["dataset", "-q", "--config", recipe.to_str().unwrap(), "--spec", spec.to_str().unwrap()])
            .args(["--scenario", truth.to_str().unwrap(), "--out", data.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", text(&out));
        let out = run(&[
            "train",
            "-q",
            "--quick",
            "--data",
            data.to_str().unwrap(),
            "--spec",
            spec.to_str().unwrap(),
            "--out",
            weights.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", text(&out));
        let warned = String::from_utf8_lossy(&out.stderr).contains("warning: the net cancels");
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(format!("w-{lag}_train.json"))).unwrap()).unwrap();
        let c = json["cancelled_thrust_gain"].as_f64().unwrap();
        assert_eq!(warned, c > 0.5, "lag {lag}: cancelled {c}, warned {warned}: {}", text(&out));
        gains.push(c);
    }
    // Measured: 0.92 with the lag and 0.015 without.
    assert!(gains[0] > 0.5 && gains[1] < 0.2, "cancelled thrust gain with the lag {}, without {}", gains[0], gains[1]);
}

/// `[train.observer]` end to end: the same pairs (as many), the targets
/// changed by the observer's forecast, the window by its estimate, the
/// settings in the weights' metadata, and reproducible from its seed.
#[test]
fn train_runs_the_observer_over_the_recordings() {
    let dir = temp("observer");
    let cfg = dir.join("data.toml");
    std::fs::write(&cfg, "[dataset]\nruns = 3\nduration = 30.0\nseed = 600\n").unwrap();
    let data = dir.join("data");
    let o = run(&["dataset", "-q", "--config", cfg.to_str().unwrap(), "--out", data.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let train = |name: &str, table: &str| -> (serde_json::Value, runtime::WeightsFile) {
        let cfg = dir.join(format!("{name}.toml"));
        std::fs::write(&cfg, format!("[train]\nepochs = 1\n{table}")).unwrap();
        let w = dir.join(format!("{name}.safetensors"));
        let o = run(&[
            "train",
            "-q",
            "--data",
            data.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            w.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let summary = std::fs::read_to_string(dir.join(format!("{name}_train.json"))).unwrap();
        (serde_json::from_str(&summary).unwrap(), runtime::WeightsFile::load(&w).unwrap())
    };
    let (plain, plain_w) = train("plain", "");
    let (target, target_w) = train("target", "[train.observer]\ntarget = \"bias+waves\"\n");
    let (window, _) = train("window", "[train.observer]\nwindow = true\n");
    let (again, again_w) = train("again", "[train.observer]\ntarget = \"bias+waves\"\n");
    let pairs = |s: &serde_json::Value| s["report"]["train_pairs"].as_u64().unwrap();
    let nominal = |s: &serde_json::Value| s["report"]["validation_rms_nominal"].clone();
    assert!(pairs(&plain) > 0);
    assert_eq!((pairs(&target), pairs(&window)), (pairs(&plain), pairs(&plain)));
    // The observer's forecast changes the targets; the window leaves them alone.
    assert_ne!(nominal(&target), nominal(&plain));
    assert_eq!(nominal(&window), nominal(&plain));
    assert!(!plain_w.extra.contains_key("train_observer"));
    let meta: serde_json::Value = serde_json::from_str(&target_w.extra["train_observer"]).unwrap();
    assert_eq!((meta["target"].as_str(), meta["window"].as_bool()), (Some("bias+waves"), Some(false)));
    assert_eq!(target["config"]["observer"]["target"], "bias+waves");
    assert_eq!(target_w.flat(), again_w.flat());
    assert_eq!(nominal(&again), nominal(&target));
    std::fs::remove_dir_all(&dir).ok();
}
