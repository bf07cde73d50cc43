//! Fuzzing `asv solve --instance` (issue 15) through the binary, where the
//! instance JSON is parsed (`cli/src/solve.rs`): generated and mutated instances
//! for the nominal paper spec and the residual spec `asv.toml`, in both modes.
//! Each run must exit 0 with a solution, or exit 2 with an error that names the
//! instance file (and the field and index, or the JSON line and column); it must
//! never panic (exit 101), die of a signal, or run past its time limit.

#[path = "../../tests/tests/mutate/mod.rs"]
mod mutate;

use proptest::prelude::*;
use proptest::test_runner::TestRunner;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// One run's time limit (a solve takes milliseconds; a process start, a few).
const RUN_LIMIT: Duration = Duration::from_secs(60);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn temp() -> PathBuf {
    let d = std::env::temp_dir().join(format!("asv-fuzz-instance-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A valid instance for a horizon of 40 and four thrusters (the window of
/// `asv.toml`'s residual optional).
fn instance(history: bool) -> Value {
    let n = 40;
    let states: Vec<Vec<f64>> = (0..=n)
        .map(|k| {
            let t = k as f64 * 0.1;
            vec![0.2 * t, 0.3 * (0.6 * t).sin(), 0.1, 0.2, 0.0, 0.0]
        })
        .collect();
    let mut v = json!({
        "q0": [0.0, 0.4, 0.0, 0.0, 0.0, 0.0],
        "reference": { "states": states, "inputs": vec![vec![0.4, 0.4, 0.0, 0.0]; n] },
        "guess": { "states": vec![vec![0.0, 0.4, 0.0, 0.0, 0.0, 0.0]; n + 1], "inputs": vec![vec![0.1, 0.1, 0.0, 0.0]; n] },
    });
    if history {
        v["history"] = json!(vec![vec![0.2, 0.0, 0.0, 0.4, 0.4, 0.0, 0.0]; 22]);
        v["weights"] = json!(root().join("weights/paper.safetensors"));
    }
    v
}

/// A structural edit of an instance's JSON.
#[derive(Clone, Debug)]
enum Edit {
    /// Removes a key of the top level or of `reference` / `guess`.
    Remove(prop::sample::Index),
    /// Sets one number (at a row and column of a matrix field) to a value.
    Number(prop::sample::Index, prop::sample::Index, prop::sample::Index, Value),
    /// Drops or adds a row of a matrix field.
    Row(prop::sample::Index, bool),
    /// Drops or adds a number of one row.
    Column(prop::sample::Index, prop::sample::Index, bool),
    /// Sets a field to a value of another kind.
    Replace(prop::sample::Index, Value),
    /// Adds a parameter (by any name) or an unknown key.
    Extra(String, Value),
}

const FIELDS: &[&str] =
    &["q0", "reference.states", "reference.inputs", "guess.states", "guess.inputs", "history", "parameters", "weights"];

fn value() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => (-10.0f64..10.0).prop_map(|v| json!(v)),
        2 => prop::sample::select(vec![1e308, -1e308, f64::MAX, 5e-324, 1e16, -0.0]).prop_map(|v| json!(v)),
        1 => any::<i64>().prop_map(|v| json!(v)),
        1 => prop::sample::select(vec![
            json!(null), json!("1"), json!("nan"), json!(true), json!([]), json!([1.0]), json!({}), json!([[1.0, 2.0]]),
            json!("weights/paper.safetensors"), json!("missing.safetensors"), json!("/"), json!(""),
        ]),
    ]
}

fn edit() -> impl Strategy<Value = Edit> {
    let index = any::<prop::sample::Index>;
    prop_oneof![
        1 => index().prop_map(Edit::Remove),
        4 => (index(), index(), index(), value()).prop_map(|(f, r, c, v)| Edit::Number(f, r, c, v)),
        2 => (index(), any::<bool>()).prop_map(|(f, add)| Edit::Row(f, add)),
        2 => (index(), index(), any::<bool>()).prop_map(|(f, r, add)| Edit::Column(f, r, add)),
        1 => (index(), value()).prop_map(|(f, v)| Edit::Replace(f, v)),
        1 => (prop::sample::select(vec!["parameters", "unknown", "guess", "reference"]).prop_map(str::to_string), value())
            .prop_map(|(k, v)| Edit::Extra(k, v)),
    ]
}

/// The value at a dotted field path, created as null when missing.
fn field<'a>(v: &'a mut Value, path: &str) -> &'a mut Value {
    path.split('.').fold(v, |v, k| {
        if !v.is_object() {
            *v = json!({});
        }
        &mut v[k]
    })
}

fn apply(mut v: Value, edits: &[Edit]) -> Value {
    for e in edits {
        match e {
            Edit::Remove(i) => {
                let path = FIELDS[i.index(FIELDS.len())];
                let (parent, key) = path.rsplit_once('.').map_or(("", path), |(p, k)| (p, k));
                let p = if parent.is_empty() { &mut v } else { field(&mut v, parent) };
                if let Some(o) = p.as_object_mut() {
                    o.remove(key);
                }
            }
            Edit::Number(f, r, c, x) => {
                let target = field(&mut v, FIELDS[f.index(FIELDS.len())]);
                let rows = match target {
                    Value::Array(rows) if !rows.is_empty() => rows,
                    _ => continue,
                };
                let k = r.index(rows.len());
                match &mut rows[k] {
                    Value::Array(row) if !row.is_empty() => {
                        let j = c.index(row.len());
                        row[j] = x.clone();
                    }
                    other => *other = x.clone(),
                }
            }
            Edit::Row(f, add) => {
                if let Value::Array(rows) = field(&mut v, FIELDS[f.index(FIELDS.len())]) {
                    if *add {
                        let last = rows.last().cloned().unwrap_or(json!([]));
                        rows.push(last);
                    } else {
                        rows.pop();
                    }
                }
            }
            Edit::Column(f, r, add) => {
                if let Value::Array(rows) = field(&mut v, FIELDS[f.index(FIELDS.len())]) {
                    if rows.is_empty() {
                        continue;
                    }
                    let k = r.index(rows.len());
                    if let Value::Array(row) = &mut rows[k] {
                        if *add {
                            row.push(json!(0.5));
                        } else {
                            row.pop();
                        }
                    }
                }
            }
            Edit::Replace(f, x) => *field(&mut v, FIELDS[f.index(FIELDS.len())]) = x.clone(),
            Edit::Extra(k, x) => {
                if k == "parameters" {
                    *field(&mut v, "parameters.current_speed") = x.clone();
                } else if let Some(o) = v.as_object_mut() {
                    o.insert(k.clone(), x.clone());
                }
            }
        }
    }
    v
}

/// One case: the instance's text, the spec, the mode.
#[derive(Clone, Debug)]
struct Case {
    text: Vec<u8>,
    spec: &'static str,
    mode: &'static str,
}

fn case() -> impl Strategy<Value = Case> {
    let spec = prop_oneof![3 => Just("specs/nominal.toml"), 1 => Just("asv.toml")];
    let mode = prop_oneof![3 => Just("rti"), 1 => Just("converged")];
    // Numbers of any finite size in the right shapes (accepted, then solved),
    // structural edits of the JSON value, or byte edits of its text.
    let finite = prop_oneof![
        3 => (-10.0f64..10.0).prop_map(|v| json!(v)),
        2 => prop::sample::select(vec![1e308, -1e308, f64::MAX, 5e-324, 1e16, -1e16, 1e6]).prop_map(|v| json!(v)),
        1 => prop::num::f64::NORMAL.prop_map(|v| json!(v)),
    ];
    let number = (any::<prop::sample::Index>(), any::<prop::sample::Index>(), any::<prop::sample::Index>(), finite)
        .prop_map(|(f, r, c, v)| Edit::Number(f, r, c, v));
    let text = prop_oneof![
        2 => (any::<bool>(), prop::collection::vec(number, 1..6))
            .prop_map(|(h, e)| serde_json::to_vec(&apply(instance(h), &e)).unwrap()),
        2 => (any::<bool>(), prop::collection::vec(edit(), 1..4))
            .prop_map(|(h, e)| serde_json::to_vec(&apply(instance(h), &e)).unwrap()),
        1 => (any::<bool>(), mutate::edits(4)).prop_map(|(h, e)| mutate::apply(&serde_json::to_vec_pretty(&instance(h)).unwrap(), &e)),
    ];
    (text, spec, mode).prop_map(|(text, spec, mode)| Case { text, spec, mode })
}

/// Runs `asv solve` on a case and checks how it ended; returns the exit code.
fn check(dir: &Path, n: usize, c: &Case) -> Result<i32, TestCaseError> {
    let file = dir.join(format!("instance-{n}.json"));
    let out = dir.join(format!("solution-{n}.json"));
    std::fs::write(&file, &c.text).unwrap();
    let _ = std::fs::remove_file(&out);
    let mut child = Command::new(env!("CARGO_BIN_EXE_asv"))
        .current_dir(root())
        .args(["solve", "--spec", c.spec, "--mode", c.mode, "--max-iterations", "20", "--instance"])
        .arg(&file)
        .arg("--json")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > RUN_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            return Err(TestCaseError::fail(format!("asv solve still running after {RUN_LIMIT:?}")));
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    match status.code() {
        Some(0) => {
            let sol: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
            prop_assert!(sol["status"].is_string(), "{}", sol);
            prop_assert_eq!(sol["inputs"].as_array().map(Vec::len), Some(40));
        }
        Some(2) => {
            let name = file.display().to_string();
            // The instance named first; the weights file's own errors name that file.
            let named = stderr.starts_with(&format!("error: {name}: ")) || stderr.contains(".safetensors");
            prop_assert!(named, "the error names no file:\n{}", stderr);
        }
        other => return Err(TestCaseError::fail(format!("exit {other:?} (a panic or a signal):\n{stderr}"))),
    }
    Ok(status.code().unwrap_or(-1))
}

/// The four seeds, then 300 generated instances, each through the binary.
#[test]
fn instances_give_a_solution_or_a_located_error() {
    let _w = mutate::Watchdog::new("instances_give_a_solution_or_a_located_error", Duration::from_secs(300));
    let dir = temp();
    // The seeds themselves solve, for both specs and modes.
    for (spec, history) in [("specs/nominal.toml", false), ("asv.toml", true)] {
        for mode in ["rti", "converged"] {
            let text = serde_json::to_vec(&instance(history)).unwrap();
            assert_eq!(check(&dir, 0, &Case { text, spec, mode }).unwrap(), 0, "{spec} {mode}");
        }
    }
    let (count, solved) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    let mut runner = TestRunner::new(mutate::config(300));
    runner
        .run(&case(), |c| {
            count.set(count.get() + 1);
            solved.set(solved.get() + usize::from(check(&dir, count.get(), &c)? == 0));
            Ok(())
        })
        .unwrap();
    eprintln!(
        "{} instances: {} solved, {} refused with a located error",
        count.get(),
        solved.get(),
        count.get() - solved.get()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
