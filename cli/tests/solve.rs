//! `asv solve`: instances in, solutions out, checked against independent truths.

use std::path::{Path, PathBuf};
use std::process::Command;

fn asv() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_asv"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    c
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asv-solve-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An instance of the paper's problem: the sinusoid ahead, the vessel off it,
/// and a far target at the end so some inputs saturate.
fn instance(far: bool) -> serde_json::Value {
    let n = 40;
    let states: Vec<Vec<f64>> = (0..=n)
        .map(|k| {
            let t = k as f64 * 0.1;
            let x = 0.2 * t + if far { 1.5 } else { 0.0 };
            vec![x, 0.3 * (0.6 * t).sin(), 0.1, 0.2, 0.0, 0.0]
        })
        .collect();
    let inputs = vec![vec![0.4, 0.4, 0.0, 0.0]; n];
    serde_json::json!({ "q0": [0.0, 0.4, 0.0, 0.0, 0.0, 0.0], "reference": { "states": states, "inputs": inputs } })
}

fn run_solve(dir: &Path, inst: &serde_json::Value, args: &[&str]) -> serde_json::Value {
    run_solve_spec(dir, "specs/nominal.toml", inst, args)
}

/// The solver cache of the tests: in this profile's temporary folder, building
/// in the workspace's target folder (whose compiled dependencies it reuses).
pub fn with_test_cache(c: &mut Command) -> &mut Command {
    let target = Path::new(env!("CARGO_BIN_EXE_asv")).ancestors().nth(2).unwrap().to_path_buf();
    c.env("ASV_CACHE_DIR", Path::new(env!("CARGO_TARGET_TMPDIR")).join("asv-cache")).env("ASV_CACHE_TARGET_DIR", target)
}

fn run_solve_spec(dir: &Path, spec: &str, inst: &serde_json::Value, args: &[&str]) -> serde_json::Value {
    let file = dir.join(format!("instance-{spec}.json").replace('/', "_"));
    std::fs::write(&file, inst.to_string()).unwrap();
    let out = dir.join(format!("solution-{}-{}.json", spec, args.join("-")).replace('/', "_"));
    let r = with_test_cache(&mut asv())
        .args(["solve", "--spec", spec, "--instance"])
        .arg(&file)
        .args(args)
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap()
}

fn matrix(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()).collect()
}

/// The paper's controller model (Table I "Model", a = 0.45, b = 0.9), written here
/// again: one RK4 step of 0.1 s.
fn rk4(q: &[f64], f: &[f64]) -> Vec<f64> {
    let (m, d) = ([18.0, 36.0, 2.25], [4.0, 5.33, 0.90]);
    let (a, b) = (0.45, 0.9);
    let qdot = |q: &[f64]| -> Vec<f64> {
        let (psi, u, v, r) = (q[2], q[3], q[4], q[5]);
        let tau = [f[0] + f[1], f[2] + f[3], a / 2.0 * (f[0] - f[1]) + b / 2.0 * (f[2] - f[3])];
        vec![
            u * psi.cos() - v * psi.sin(),
            u * psi.sin() + v * psi.cos(),
            r,
            (tau[0] + m[1] * v * r - d[0] * u) / m[0],
            (tau[1] - m[0] * u * r - d[1] * v) / m[1],
            (tau[2] - (m[1] - m[0]) * u * v - d[2] * r) / m[2],
        ]
    };
    let h = 0.1;
    let add = |x: &[f64], k: &[f64], s: f64| x.iter().zip(k).map(|(a, b)| a + s * b).collect::<Vec<f64>>();
    let k1 = qdot(q);
    let k2 = qdot(&add(q, &k1, h / 2.0));
    let k3 = qdot(&add(q, &k2, h / 2.0));
    let k4 = qdot(&add(q, &k3, h));
    (0..6).map(|i| q[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])).collect()
}

/// `--solver cached` runs the spec's generated solver built into the solver
/// cache and loaded through its C ABI; on the paper's spec with the shipped
/// weights it gives the compiled-in solver's solution, in both modes.
#[test]
fn the_cached_library_solves_as_the_compiled_in_solver() {
    let dir = temp("cached");
    for far in [false, true] {
        let inst = instance(far);
        for mode in ["rti", "converged"] {
            let w = ["--mode", mode, "--weights", "weights/paper.safetensors"];
            let gen = run_solve_spec(&dir, "asv.toml", &inst, &[&w[..], &["--solver", "generated"]].concat());
            let cached = run_solve_spec(&dir, "asv.toml", &inst, &[&w[..], &["--solver", "cached"]].concat());
            assert!(cached["solver"].as_str().unwrap().contains("cached library"), "{cached}");
            assert_eq!(gen["status"], cached["status"]);
            for key in ["inputs", "states"] {
                let (a, b) = (matrix(&gen[key]), matrix(&cached[key]));
                let d = a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
                assert!(d <= 1e-12, "{mode}, far {far}: {key} differ by {d:e}");
            }
            assert_eq!(gen["cost"], cached["cost"]);
        }
    }
}

#[test]
fn converged_solutions_are_exact_trajectories_with_the_reported_cost() {
    let dir = temp("converged");
    for far in [false, true] {
        let inst = instance(far);
        let gen = run_solve(&dir, &inst, &["--mode", "converged", "--solver", "generated"]);
        let generic = run_solve(&dir, &inst, &["--mode", "converged", "--solver", "generic"]);
        assert_eq!(gen["status"], "solved", "{gen}");
        assert_eq!(generic["status"], "solved");
        let (u, x) = (matrix(&gen["inputs"]), matrix(&gen["states"]));
        let (ug, xg) = (matrix(&generic["inputs"]), matrix(&generic["states"]));
        let diff = u.iter().flatten().zip(ug.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(diff < 1e-6, "generated and generic differ by {diff}");
        let dx = x.iter().flatten().zip(xg.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(dx < 1e-6);
        // Re-simulated by the RK4 above: defects below 1e-9.
        let mut defect: f64 = 0.0;
        for k in 0..40 {
            let next = rk4(&x[k], &u[k]);
            for i in 0..6 {
                defect = defect.max((next[i] - x[k + 1][i]).abs());
            }
        }
        assert!(defect < 1e-9, "defect {defect}");
        assert!(u.iter().flatten().all(|f| f.abs() <= 6.0 + 1e-12));
        if far {
            assert!(gen["active_bounds"].as_u64().unwrap() > 0, "the far target should saturate some inputs");
        }
        // The cost recomputed from eq. 11 as written.
        let xr = matrix(&inst["reference"]["states"]);
        let ur = matrix(&inst["reference"]["inputs"]);
        let (wq, wr, wn) = ([20.0, 20.0, 5.0, 40.0, 40.0, 20.0], [1.0; 4], [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]);
        let mut cost = 0.0;
        for k in 0..=40 {
            let w = if k == 40 { wn } else { wq };
            for i in 0..6 {
                let mut e = x[k][i] - xr[k][i];
                if i == 2 {
                    e = (e + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
                }
                cost += w[i] * e * e;
            }
            if k < 40 {
                for i in 0..4 {
                    cost += wr[i] * (u[k][i] - ur[k][i]).powi(2);
                }
            }
        }
        let reported = gen["cost"].as_f64().unwrap();
        assert!((cost - reported).abs() < 1e-9 * (1.0 + cost), "cost {cost} vs reported {reported}");
        assert!(gen["kkt"]["stationarity"].as_f64().unwrap() <= 1e-9);
        // Independently: the gradient of eq. 11 by central differences of the cost
        // of trajectories simulated by the RK4 above vanishes on the free inputs.
        let cost_of = |u: &[Vec<f64>]| {
            let mut x = vec![vec![0.0, 0.4, 0.0, 0.0, 0.0, 0.0]];
            for k in 0..40 {
                let next = rk4(&x[k], &u[k]);
                x.push(next);
            }
            let mut c = 0.0;
            for k in 0..=40 {
                let w = if k == 40 { wn } else { wq };
                for i in 0..6 {
                    let e = x[k][i] - xr[k][i];
                    c += w[i] * e * e;
                }
                if k < 40 {
                    for i in 0..4 {
                        c += wr[i] * (u[k][i] - ur[k][i]).powi(2);
                    }
                }
            }
            c
        };
        let mut worst: f64 = 0.0;
        for k in 0..40 {
            for i in 0..4 {
                if u[k][i].abs() >= 6.0 - 1e-9 {
                    continue;
                }
                let (mut up, mut dn) = (u.clone(), u.clone());
                up[k][i] += 1e-6;
                dn[k][i] -= 1e-6;
                worst = worst.max(((cost_of(&up) - cost_of(&dn)) / 2e-6).abs() / cost.max(1.0));
            }
        }
        assert!(worst < 1e-6, "finite-difference stationarity {worst:e}");
    }
}

#[test]
fn a_dumped_track_step_replays_to_the_same_first_input() {
    let dir = temp("replay");
    let r = asv()
        .args(["track", "--spec", "specs/nominal.toml", "--duration", "4", "--quiet", "--dump-all", "--dump"])
        .arg(dir.join("inst"))
        .arg("--out")
        .arg(dir.join("track"))
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rec = std::fs::read_to_string(dir.join("track/track.csv")).unwrap();
    for step in [0usize, 7, 25] {
        let line: Vec<f64> = rec.lines().nth(step + 1).unwrap().split(',').map(|v| v.trim().parse().unwrap()).collect();
        let out = dir.join(format!("sol{step}.json"));
        let s = asv()
            .args(["solve", "--spec", "specs/nominal.toml", "--mode", "rti", "--instance"])
            .arg(dir.join(format!("inst/step_{step:05}.json")))
            .arg("--json")
            .arg(&out)
            .output()
            .unwrap();
        assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
        let sol: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let u0 = matrix(&sol["inputs"])[0].clone();
        for i in 0..4 {
            assert!((u0[i] - line[7 + i]).abs() < 1e-6, "step {step}: replayed {u0:?} vs applied {:?}", &line[7..]);
        }
    }
}

#[test]
fn every_bad_instance_class_gets_its_error() {
    let dir = temp("bad");
    let good = instance(false);
    let cases: Vec<(serde_json::Value, &str)> = vec![
        (
            {
                let mut v = good.clone();
                v["q0"] = serde_json::json!([0.0, 1.0]);
                v
            },
            "`q0[0]` needs 6 numbers, found 2",
        ),
        (
            {
                let mut v = good.clone();
                v["reference"]["states"].as_array_mut().unwrap().pop();
                v
            },
            "`reference.states` needs 41 rows, found 40",
        ),
        (
            {
                let mut v = good.clone();
                v["reference"]["inputs"][3] = serde_json::json!([1.0, 2.0, 3.0]);
                v
            },
            "`reference.inputs[3]` needs 4 numbers, found 3",
        ),
        (
            {
                let mut v = good.clone();
                v["guess"] = serde_json::json!({"states": vec![vec![0.0; 6]; 41], "inputs": vec![vec![0.0; 4]; 39]});
                v
            },
            "`guess.inputs` needs 40 rows, found 39",
        ),
        (
            {
                let mut v = good.clone();
                v["parameters"] = serde_json::json!({"current": 0.3});
                v
            },
            "`parameters.current` is not a parameter of the spec",
        ),
        (
            {
                let mut v = good.clone();
                v["extra"] = serde_json::json!(1);
                v
            },
            "unknown field `extra`",
        ),
    ];
    for (inst, expect) in cases {
        let file = dir.join("i.json");
        std::fs::write(&file, inst.to_string()).unwrap();
        let r = asv().args(["solve", "--spec", "specs/nominal.toml", "--instance"]).arg(&file).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{expect}: {err}");
        assert!(err.contains(expect), "expected `{expect}` in: {err}");
    }
    // Malformed JSON and non-finite numbers: the position in the file.
    let file = dir.join("j.json");
    std::fs::write(&file, "{\"q0\": [0, 0, 0, 0, 0, 1e999]}").unwrap();
    let r = asv().args(["solve", "--spec", "specs/nominal.toml", "--instance"]).arg(&file).output().unwrap();
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("line 1, column"), "{}", String::from_utf8_lossy(&r.stderr));
    std::fs::write(&file, "{\"q0\": [0, 0,\n 0, NaN]}").unwrap();
    let r = asv().args(["solve", "--spec", "specs/nominal.toml", "--instance"]).arg(&file).output().unwrap();
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("line 2"), "{}", String::from_utf8_lossy(&r.stderr));
}
