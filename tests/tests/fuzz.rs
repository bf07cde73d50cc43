//! Fuzzing (issue 15): many generated cases per input class, each of which must
//! either succeed or return a located error, and never panic or hang.
//!
//! Text and binary formats are fuzzed by mutating valid seeds (the shipped spec,
//! scenarios, weights and a written recording) with the edits of `mutate`, plus
//! structured cases built by proptest strategies; the controller is driven
//! through its public checked API (`runtime::Rti`, `runtime::Mpc`) with random
//! finite and non-finite data. Every test uses a fixed proptest seed (so CI runs
//! the same cases each time; `PROPTEST_CASES=N` runs more by hand) and a watchdog:
//! a case that hangs aborts the test binary with the test's name.
//!
//! `asv solve`'s instance JSON is fuzzed through the binary in `cli/tests/fuzz_instance.rs`.

mod mutate;

use mutate::{apply, config, edits, line_count, Watchdog};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;
use std::path::PathBuf;
use std::time::Duration;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(root().join(path)).unwrap()
}

/// How long one fuzz test may run before its watchdog calls it hung (each takes seconds).
const LIMIT: Duration = Duration::from_secs(180);

// ---------------------------------------------------------------------------
// The spec parser and validator: `codegen::Spec::parse`.

const SPECS: &[&str] = &["asv.toml", "specs/nominal.toml", "specs/coupled.toml"];

/// A parse of `src`: accepted specs build their model graph; rejected ones carry
/// at least one diagnostic inside the file, rendered with `file:line:col`.
fn check_spec(src: &str) -> Result<(), TestCaseError> {
    match codegen::Spec::parse(src, "fuzz.toml") {
        Ok(spec) => {
            // What generation does next must not panic on anything the validator accepted.
            let model = codegen::model::Model::build(&spec);
            let q = [0.1, -0.2, 0.3, 0.2, -0.05, 0.01];
            let _ = model.eval_qdot(&q, &vec![0.5; spec.nu()], &vec![0.0; spec.parameters.len()]);
        }
        Err(e) => {
            prop_assert!(!e.diagnostics.is_empty());
            let rendered = e.render();
            let lines = line_count(src.as_bytes());
            for d in &e.diagnostics {
                prop_assert!(d.span.start <= src.len(), "span {:?} outside the file of {} bytes", d.span, src.len());
                let (line, col) = codegen::diagnostics::line_col(src, d.span.start);
                prop_assert!(line <= lines);
                let at = format!("--> fuzz.toml:{line}:{col}");
                prop_assert!(rendered.contains(&at), "no `{}` in\n{}", at, rendered);
            }
        }
    }
    Ok(())
}

/// 3000 mutated specs (a third per seed), 1-6 edits each.
#[test]
fn spec_parser_mutations() {
    let _w = Watchdog::new("spec_parser_mutations", LIMIT);
    let seeds: Vec<Vec<u8>> = SPECS.iter().map(|p| read(p)).collect();
    let mut runner = TestRunner::new(config(3000));
    let result = runner.run(&(0..seeds.len(), edits(6)), |(s, e)| {
        let bytes = apply(&seeds[s], &e);
        check_spec(&String::from_utf8_lossy(&bytes))
    });
    result.unwrap();
}

/// A `[[vehicle.force]]` expression, generated: names of every kind, functions
/// with any number of arguments, numbers including extremes, operators, and
/// unbalanced parentheses.
fn expression() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        prop::sample::select(vec![
            "u", "v", "r", "x", "y", "psi", "f1", "f4", "f5", "pi", "w", "1", "0", "-1", "1e308", "1e-308", "2.5",
            ".5", "1e", "",
        ])
        .prop_map(str::to_string),
        any::<f64>().prop_map(|v| format!("{v:?}")),
    ];
    leaf.prop_recursive(6, 48, 3, |inner| {
        prop_oneof![
            (inner.clone(), prop::sample::select(vec!["+", "-", "*", "/", "^", " ", ","]), inner.clone())
                .prop_map(|(a, op, b)| format!("{a}{op}{b}")),
            inner.clone().prop_map(|a| format!("({a})")),
            inner.clone().prop_map(|a| format!("-{a}")),
            inner.clone().prop_map(|a| format!("({a}")),
            (
                prop::sample::select(vec!["abs", "sqrt", "exp", "log", "sin", "cos", "tanh", "sign", "atan2", "foo"]),
                prop::collection::vec(inner, 0..3)
            )
                .prop_map(|(f, args)| format!("{f}({})", args.join(", "))),
        ]
    })
}

/// 2000 specs with generated force expressions and parameters.
#[test]
fn spec_expressions() {
    let _w = Watchdog::new("spec_expressions", LIMIT);
    let base = String::from_utf8(read("specs/nominal.toml")).unwrap();
    let mut runner = TestRunner::new(config(2000));
    let strategy = (
        prop::collection::vec((prop::sample::select(vec!["surge", "sway", "yaw", "heave"]), expression()), 0..3),
        prop::option::of(prop::sample::select(vec!["w", "u", "pi", "sqrt", "f2", "1w", "input_delay"])),
    );
    runner
        .run(&strategy, |(forces, param)| {
            let mut src = base.clone();
            if let Some(p) = param {
                src.push_str(&format!("\n[parameters]\n{p} = {{ default = 0.5 }}\n"));
            }
            for (axis, e) in forces {
                let e = e.replace('\\', "").replace('"', "");
                src.push_str(&format!("\n[[vehicle.force]]\naxis = \"{axis}\"\nexpr = \"{e}\"\n"));
            }
            check_spec(&src)
        })
        .unwrap();
}

/// Deeply nested or very long expressions: a located error or a spec, never a
/// stack overflow (which would abort the process, not panic).
#[test]
fn spec_deep_expressions() {
    let _w = Watchdog::new("spec_deep_expressions", LIMIT);
    let base = String::from_utf8(read("specs/nominal.toml")).unwrap();
    let n = 100_000;
    let deep = [
        format!("{}u{}", "(".repeat(n), ")".repeat(n)),
        format!("{}u", "-".repeat(n)),
        format!("{}u", "+".repeat(n)),
        vec!["u"; n].join("^"),
        vec!["u"; n].join("+"),
        vec!["u"; n].join("*"),
        format!("{}u{}", "sin(".repeat(n), ")".repeat(n)),
    ];
    for e in &deep {
        let src = format!("{base}\n[[vehicle.force]]\naxis = \"surge\"\nexpr = \"{e}\"\n");
        check_spec(&src).unwrap();
    }
    // Deep TOML itself: nested arrays and inline tables where numbers belong.
    let n = 10_000;
    for value in [format!("{}1{}", "[".repeat(n), "]".repeat(n)), format!("{}1{}", "{a=".repeat(n), "}".repeat(n))] {
        check_spec(&base.replacen("horizon = 40", &format!("horizon = {value}"), 1)).unwrap();
        check_scenario(&format!("[simulation]\ndt = {value}\n")).unwrap();
    }
}

// ---------------------------------------------------------------------------
// The recording reader: `sim::recording::Recording::read_csv`.

/// A valid recording of `rows` samples (the writer's own format).
fn recording_seed(rows: usize, crlf: bool, extra: bool) -> Vec<u8> {
    let samples = (0..rows)
        .map(|k| {
            let t = k as f64 * 0.1;
            sim::recording::Sample {
                t,
                q: [0.2 * t, (0.3 * t).sin(), 0.1 * t, 0.2, -0.01, 0.02 * t.cos()],
                f: vec![1.0, -0.5, 0.25 * t, -1e-3],
            }
        })
        .collect();
    let mut out = Vec::new();
    sim::recording::Recording::new(samples).unwrap().write_csv(&mut out).unwrap();
    let mut text = String::from_utf8(out).unwrap();
    if extra {
        text = text
            .lines()
            .enumerate()
            .map(|(i, l)| if i == 0 { format!("{l},note\n") } else { format!("{l},x\n") })
            .collect();
    }
    if crlf {
        text = text.replace('\n', "\r\n");
    }
    text.into_bytes()
}

/// The line a recording error names, if it names one, after checking its message says so.
fn check_recording(bytes: &[u8]) -> Result<(), TestCaseError> {
    use sim::recording::{Recording, RecordingError as E};
    match Recording::read_csv(bytes, "fuzz.csv") {
        Ok(r) => {
            prop_assert!(r.samples.len() >= sim::recording::MIN_ROWS);
            prop_assert!(r.dt > 0.0 && r.dt.is_finite());
            for s in &r.samples {
                prop_assert!(s.t.is_finite() && s.q.iter().chain(&s.f).all(|v| v.is_finite()));
            }
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(message.starts_with("fuzz.csv: "), "{}", message);
            let line = match &e {
                E::Io { .. } => return Err(TestCaseError::fail(format!("I/O error from a byte slice: {message}"))),
                E::TooFewRows { .. } => None,
                E::NoHeader { .. }
                | E::MissingColumn { .. }
                | E::UnknownColumn { .. }
                | E::MisplacedColumn { .. }
                | E::ThrusterAfterExtra { .. } => Some(1),
                E::ThrusterCount { .. } => {
                    return Err(TestCaseError::fail(format!("a thruster-count error from the reader: {message}")))
                }
                E::FieldCount { line, .. }
                | E::NotANumber { line, .. }
                | E::NonFinite { line, .. }
                | E::NotIncreasing { line, .. }
                | E::IrregularStep { line, .. } => Some(*line),
            };
            if let Some(line) = line {
                prop_assert!(line >= 1 && line <= line_count(bytes), "line {} of {}", line, line_count(bytes));
                prop_assert!(message.contains(&format!("line {line}")), "{}", message);
            }
            // Value errors also name the column.
            if matches!(
                e,
                E::NotANumber { .. } | E::NonFinite { .. } | E::NotIncreasing { .. } | E::IrregularStep { .. }
            ) {
                prop_assert!(message.contains("column `"), "{}", message);
            }
        }
    }
    Ok(())
}

/// 5000 mutated recordings (three seeds: plain, CRLF with an extra column, the
/// minimum length), 1-6 edits each.
#[test]
fn recording_reader_mutations() {
    let _w = Watchdog::new("recording_reader_mutations", LIMIT);
    let seeds = [recording_seed(30, false, false), recording_seed(12, true, true), recording_seed(10, false, false)];
    for s in &seeds {
        check_recording(s).unwrap();
    }
    let mut runner = TestRunner::new(config(5000));
    runner.run(&(0..seeds.len(), edits(6)), |(s, e)| check_recording(&apply(&seeds[s], &e))).unwrap();
}

/// 2000 structured recordings: rows of random fields (numbers of any size, NaN,
/// infinities, junk, missing and extra fields) under a random header.
#[test]
fn recording_reader_structured() {
    let _w = Watchdog::new("recording_reader_structured", LIMIT);
    let field = prop_oneof![
        6 => any::<f64>().prop_map(|v| format!("{v:?}")),
        2 => (-1e3f64..1e3).prop_map(|v| format!("{v}")),
        1 => prop::sample::select(mutate::NUMBERS.to_vec()).prop_map(str::to_string),
        1 => "[ -~]{0,6}",
    ];
    let row = prop::collection::vec(field, 9..13);
    let header = prop_oneof![
        4 => Just(sim::recording::COLUMNS.join(",")),
        1 => prop::collection::vec(prop::sample::select(sim::recording::COLUMNS.to_vec()), 9..13).prop_map(|c| c.join(",")),
    ];
    let strategy = (header, prop::collection::vec(row, 0..16), any::<bool>());
    let mut runner = TestRunner::new(config(2000));
    runner
        .run(&strategy, |(header, rows, regular_time)| {
            let mut text = header + "\n";
            for (k, mut r) in rows.into_iter().enumerate() {
                if regular_time {
                    r[0] = format!("{:?}", k as f64 * 0.1);
                }
                text += &(r.join(",") + "\n");
            }
            check_recording(text.as_bytes())
        })
        .unwrap();
}

// ---------------------------------------------------------------------------
// The scenario TOML: `sim::scenario::Scenario::parse`, with `[[change]]`.

const SCENARIOS: &[&str] =
    &["scenarios/paper.toml", "scenarios/current_doubles.toml", "scenarios/beyond_pretraining.toml"];

/// A parse of `src`: an accepted scenario builds its simulator and runs 20
/// periods (past the changes due by then); a rejected one is located in the file.
fn check_scenario(src: &str) -> Result<(), TestCaseError> {
    use sim::scenario::{Scenario, ScenarioError, Simulator};
    match Scenario::parse(src, "fuzz.toml") {
        Ok(mut s) => {
            // Bounded work: the changes come due within the 20 periods.
            for c in &mut s.changes {
                c.at = c.at.min(1.0);
            }
            let start = Simulator::start(&s, [0.0; 6]);
            let mut world = Simulator::new(&s, start);
            for k in 0..20 {
                world.step(&[1.0, -1.0, 0.5 * (k as f64).sin(), 6.0]);
                let _ = world.measure();
            }
        }
        Err(ScenarioError::Invalid { file, line, column, message }) => {
            prop_assert_eq!(file, "fuzz.toml");
            prop_assert!(line >= 1 && line <= line_count(src.as_bytes()), "line {}", line);
            prop_assert!(column >= 1, "column {}", column);
            prop_assert!(!message.is_empty());
        }
        Err(e) => return Err(TestCaseError::fail(format!("not a located error: {e}"))),
    }
    Ok(())
}

/// A seed with several `[[change]]` tables (every key), for the mutations to break.
const CHANGES: &str = "[simulation]\nduration = 30.0\n[current]\nmean = 0.1\nlimits = [0.0, 0.2]\n\
[[change]]\nat = 0.5\ncurrent_mean = 0.3\ncurrent_limits = [0.0, 0.6]\ncurrent_direction = 1.0\n\
[[change]]\nat = 1.0\nwind_speed = 6.0\nwind_direction = -1.5\nefficiency = [0.7, 1.0, 1.0, 0.9]\n\
[[change]]\nat = 1.0\ncurrent_mean = 0.0\n";

/// 4000 mutated scenarios (four seeds), 1-6 edits each.
#[test]
fn scenario_mutations() {
    let _w = Watchdog::new("scenario_mutations", LIMIT);
    let mut seeds: Vec<Vec<u8>> = SCENARIOS.iter().map(|p| read(p)).collect();
    seeds.push(CHANGES.as_bytes().to_vec());
    for s in &seeds {
        check_scenario(std::str::from_utf8(s).unwrap()).unwrap();
    }
    let mut runner = TestRunner::new(config(4000));
    runner
        .run(&(0..seeds.len(), edits(6)), |(s, e)| check_scenario(&String::from_utf8_lossy(&apply(&seeds[s], &e))))
        .unwrap();
}

/// A TOML value for a scenario key: numbers of any size and sign, NaN,
/// infinities, arrays of any length, other types.
fn toml_value() -> impl Strategy<Value = String> {
    let number = prop_oneof![
        4 => (-2.0f64..2.0).prop_map(|v| format!("{v:?}")),
        2 => any::<f64>().prop_map(|v| if v.is_finite() { format!("{v:?}") } else if v.is_nan() { "nan".into() } else if v > 0.0 { "inf".into() } else { "-inf".into() }),
        1 => prop::sample::select(vec!["nan", "inf", "-inf", "0", "-1", "1e308", "5e-324", "1000000"]).prop_map(str::to_string),
        1 => any::<i64>().prop_map(|v| v.to_string()),
    ];
    prop_oneof![
        6 => number.clone(),
        2 => prop::collection::vec(number.clone(), 0..5).prop_map(|v| format!("[{}]", v.join(", "))),
        1 => prop::collection::vec(prop::collection::vec(number, 3), 3).prop_map(|m| format!("[{}]", m.iter().map(|r| format!("[{}]", r.join(", "))).collect::<Vec<_>>().join(", "))),
        1 => prop::sample::select(vec!["true", "false", "\"x\"", "{}", "[[1]]"]).prop_map(str::to_string),
    ]
}

/// 4000 structured scenarios: random values for the keys that reach the
/// simulator's arithmetic, and random `[[change]]` lists (times in and out of
/// order, non-finite values, limits reversed).
#[test]
fn scenario_structured() {
    let _w = Watchdog::new("scenario_structured", LIMIT);
    let keys: Vec<(&str, &str)> = vec![
        ("simulation", "dt"),
        ("simulation", "substeps"),
        ("simulation", "start_offset"),
        ("simulation", "seed"),
        ("vessel", "mass"),
        ("vessel", "damping"),
        ("vessel", "damping_quadratic"),
        ("vessel.actuators", "efficiency"),
        ("vessel.actuators", "deadzone"),
        ("vessel.actuators", "saturation"),
        ("vessel.actuators", "lag"),
        ("vessel.actuators", "delay"),
        ("current", "mean"),
        ("current", "limits"),
        ("current", "mu"),
        ("current", "noise"),
        ("waves", "frequency"),
        ("waves", "damping_ratio"),
        ("wind", "speed"),
        ("noise", "enabled"),
        ("noise", "position"),
        ("reference", "speed"),
        ("reference", "wavelength"),
        ("reference", "amplitude"),
    ];
    let change_keys = vec![
        "current_mean",
        "current_limits",
        "current_direction",
        "wind_speed",
        "wind_direction",
        "efficiency",
        "gust",
    ];
    let strategy = (
        prop::collection::vec((prop::sample::select(keys), toml_value()), 0..4),
        prop::collection::vec(
            (toml_value(), prop::collection::vec((prop::sample::select(change_keys), toml_value()), 0..3)),
            0..4,
        ),
    );
    let mut runner = TestRunner::new(config(4000));
    runner
        .run(&strategy, |(values, changes)| {
            // One table per key (a table may not be opened twice).
            let mut src = String::new();
            for ((table, key), value) in &values {
                src += &format!("[{table}]\n{key} = {value}\n");
            }
            for (at, entries) in &changes {
                src += &format!("[[change]]\nat = {at}\n");
                for (k, v) in entries {
                    src += &format!("{k} = {v}\n");
                }
            }
            check_scenario(&src)
        })
        .unwrap();
}

// ---------------------------------------------------------------------------
// The weights file: `runtime::WeightsFile::from_bytes` (what `load` reads).

runtime::generated_model!(Paper = asv, residual);
runtime::generated_model!(Nominal = asv_nominal);

/// A parse of a weights file's bytes: an error names the file; an accepted file
/// is finite, and if it fits the paper model it loads into a controller, which
/// then steps within its bounds.
fn check_weights(bytes: &[u8], rti: &std::cell::RefCell<runtime::Rti<Paper>>) -> Result<(), TestCaseError> {
    let rti = &mut *rti.borrow_mut();
    match runtime::WeightsFile::from_bytes(bytes, "fuzz.safetensors") {
        Ok(w) => {
            let flat = w.flat();
            prop_assert!(flat.iter().all(|v| v.is_finite()) || w.normalization.is_some());
            if rti.set_weights_file(&w, "fuzz.safetensors").is_ok() {
                let x = [0.1, 0.0, 0.0, 0.2, 0.0, 0.0];
                rti.initialize(&x).unwrap();
                let r = rti.step(&x);
                let (lo, hi) = (<Paper as runtime::Model>::input_lower(), <Paper as runtime::Model>::input_upper());
                for (i, u) in rti.input().iter().enumerate() {
                    prop_assert!(u.is_finite() && *u >= lo[i] && *u <= hi[i], "input {} = {} ({:?})", i, u, r.status);
                }
            }
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(message.starts_with("fuzz.safetensors: "), "{}", message);
        }
    }
    Ok(())
}

/// The safetensors header of `bytes` as JSON, and where the data starts.
fn header(bytes: &[u8]) -> (serde_json::Map<String, serde_json::Value>, usize) {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    (serde_json::from_slice(&bytes[8..8 + n]).unwrap(), 8 + n)
}

/// A file from a header and data (the header padded to 8 bytes, as the format has it).
fn assemble(h: &serde_json::Map<String, serde_json::Value>, data: &[u8]) -> Vec<u8> {
    let mut text = serde_json::to_string(h).unwrap();
    while text.len() % 8 != 0 {
        text.push(' ');
    }
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(data);
    out
}

/// One structural edit of a safetensors file.
#[derive(Clone, Debug)]
enum HeaderEdit {
    /// Sets a tensor's dtype.
    Dtype(prop::sample::Index, &'static str),
    /// Sets a tensor's shape.
    Shape(prop::sample::Index, Vec<u64>),
    /// Shifts a tensor's start or end offset.
    Offset(prop::sample::Index, bool, i64),
    /// Removes a tensor.
    Remove(prop::sample::Index),
    /// Sets (or with `None` removes) a metadata entry.
    Meta(&'static str, Option<&'static str>),
    /// Writes a NaN, an infinity or a huge value over one stored number.
    Poison(prop::sample::Index, u8),
    /// Sets the header length field.
    HeaderLength(u64),
}

fn header_edit() -> impl Strategy<Value = HeaderEdit> {
    use prop::sample::select;
    let dims = prop::collection::vec(prop_oneof![0u64..200, Just(u64::MAX), Just(1 << 40), Just(161), Just(64)], 0..4);
    prop_oneof![
        (any::<prop::sample::Index>(), select(vec!["F16", "BF16", "F64", "F32", "I64", "U8", "BOOL", "F8_E4M3", "X"]))
            .prop_map(|(i, d)| HeaderEdit::Dtype(i, d)),
        (any::<prop::sample::Index>(), dims).prop_map(|(i, s)| HeaderEdit::Shape(i, s)),
        (any::<prop::sample::Index>(), any::<bool>(), prop_oneof![-64i64..64, Just(i64::MAX), Just(i64::MIN + 1)])
            .prop_map(|(i, end, d)| HeaderEdit::Offset(i, end, d)),
        any::<prop::sample::Index>().prop_map(HeaderEdit::Remove),
        (
            select(vec!["features", "history", "dt", "outputs", "activation", "format", "window", "hidden"]),
            prop::option::of(select(vec![
                "",
                "22",
                "0",
                "-1",
                "18446744073709551615",
                "18446744073709551616",
                "1000000000000",
                "0.1",
                "nan",
                "inf",
                "-0.1",
                "1e-300",
                "[\"u\",\"v\",\"r\",\"f1\",\"f2\",\"f3\",\"f4\"]",
                "[\"surge\"]",
                "[]",
                "[1,2]",
                "{",
                "rolling",
                "held",
                "relu",
                "tanh",
                "asv-residual-v2",
            ]))
        )
            .prop_map(|(k, v)| HeaderEdit::Meta(k, v)),
        (any::<prop::sample::Index>(), 0u8..4).prop_map(|(i, k)| HeaderEdit::Poison(i, k)),
        prop_oneof![Just(0u64), Just(7), Just(u64::MAX), 0u64..70_000].prop_map(HeaderEdit::HeaderLength),
    ]
}

fn apply_header_edits(seed: &[u8], edits: &[HeaderEdit]) -> Vec<u8> {
    let (mut h, start) = header(seed);
    let mut data = seed[start..].to_vec();
    let mut length: Option<u64> = None;
    for e in edits {
        let names: Vec<String> = h.keys().filter(|k| *k != "__metadata__").cloned().collect();
        let pick = |i: &prop::sample::Index| names.get(i.index(names.len().max(1))).cloned();
        match e {
            HeaderEdit::Dtype(i, d) => {
                if let Some(n) = pick(i) {
                    h[&n]["dtype"] = (*d).into();
                }
            }
            HeaderEdit::Shape(i, s) => {
                if let Some(n) = pick(i) {
                    h[&n]["shape"] = s.clone().into();
                }
            }
            HeaderEdit::Offset(i, end, d) => {
                if let Some(n) = pick(i) {
                    let k = usize::from(*end);
                    let v = h[&n]["data_offsets"][k].as_u64().unwrap_or(0) as i64;
                    h[&n]["data_offsets"][k] = (v.saturating_add(*d).max(0) as u64).into();
                }
            }
            HeaderEdit::Remove(i) => {
                if let Some(n) = pick(i) {
                    h.remove(&n);
                }
            }
            HeaderEdit::Meta(k, v) => {
                let meta = h.entry("__metadata__").or_insert_with(|| serde_json::json!({}));
                if let Some(m) = meta.as_object_mut() {
                    match v {
                        Some(v) => m.insert(k.to_string(), (*v).into()),
                        None => m.remove(*k),
                    };
                }
            }
            HeaderEdit::Poison(i, kind) => {
                // The stored numbers are F32 in the shipped file.
                if data.len() >= 4 {
                    let at = 4 * i.index(data.len() / 4);
                    let v = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX][*kind as usize];
                    data[at..at + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            HeaderEdit::HeaderLength(n) => length = Some(*n),
        }
    }
    let mut out = assemble(&h, &data);
    if let Some(n) = length {
        out[..8].copy_from_slice(&n.to_le_bytes());
    }
    out
}

/// 1000 byte-level mutations of the shipped weights (flips, truncation, junk) and
/// 2000 structural ones (dtypes, shapes, offsets, missing tensors, metadata,
/// non-finite values, the header length).
#[test]
fn weights_file_mutations() {
    let _w = Watchdog::new("weights_file_mutations", LIMIT);
    let seed = read("weights/paper.safetensors");
    let rti = std::cell::RefCell::new(runtime::Rti::<Paper>::new(runtime::Settings::for_model::<Paper>()).unwrap());
    check_weights(&seed, &rti).unwrap();
    let (_, start) = header(&seed);
    let mut runner = TestRunner::new(config(1000));
    // Byte edits aimed at the header (where the structure is) as often as at the data.
    let strategy = (any::<bool>(), edits(4));
    runner
        .run(&strategy, |(in_header, e)| {
            let bytes = if in_header {
                let mut head = apply(&seed[..start], &e);
                head.extend_from_slice(&seed[start..]);
                head
            } else {
                apply(&seed, &e)
            };
            check_weights(&bytes, &rti)
        })
        .unwrap();
    let mut runner = TestRunner::new(config(2000));
    runner
        .run(&prop::collection::vec(header_edit(), 1..5), |e| check_weights(&apply_header_edits(&seed, &e), &rti))
        .unwrap();
}

/// Files that parse as safetensors but describe absurd networks: layers with no
/// outputs, a history of 10^12 samples, every normalisation tensor missing but one (64 cases).
#[test]
fn weights_file_absurd_layouts() {
    let _w = Watchdog::new("weights_file_absurd_layouts", LIMIT);
    let rti = std::cell::RefCell::new(runtime::Rti::<Paper>::new(runtime::Settings::for_model::<Paper>()).unwrap());
    let strategy = (
        prop_oneof![Just(0u64), Just(22), Just(1_000_000_000_000), Just(u64::MAX / 8)],
        prop::collection::vec(prop_oneof![Just(0usize), Just(1), Just(3), Just(64)], 0..3),
        any::<bool>(),
    );
    let mut runner = TestRunner::new(config(64));
    runner
        .run(&strategy, |(history, hidden, scale)| {
            let features = 7u64;
            let n_in = features.wrapping_mul(history.wrapping_add(1));
            let mut h = serde_json::Map::new();
            h.insert(
                "__metadata__".into(),
                serde_json::json!({
                    "features": "[\"u\",\"v\",\"r\",\"f1\",\"f2\",\"f3\",\"f4\"]",
                    "history": history.to_string(),
                    "dt": "0.1",
                    "outputs": "[\"surge\",\"sway\",\"yaw\"]",
                }),
            );
            let mut sizes = vec![n_in];
            sizes.extend(hidden.iter().map(|&v| v as u64));
            sizes.push(3);
            let mut data = Vec::new();
            let mut tensor = |name: String, shape: Vec<u64>, data: &mut Vec<u8>| {
                let count = shape.iter().try_fold(1u64, |a, &b| a.checked_mul(b));
                // Only tensors with a storable number of elements (an empty one when any dimension is 0).
                let Some(count) = count.filter(|c| *c <= 1 << 20) else { return };
                let start = data.len();
                data.extend(std::iter::repeat_n(0u8, 4 * count as usize));
                h.insert(
                    name,
                    serde_json::json!({"dtype": "F32", "shape": shape, "data_offsets": [start, data.len()]}),
                );
            };
            for (l, w) in sizes.windows(2).enumerate() {
                tensor(format!("{}.weight", 2 * l), vec![w[1], w[0]], &mut data);
                tensor(format!("{}.bias", 2 * l), vec![w[1]], &mut data);
            }
            if scale {
                tensor("output_scale".into(), vec![3], &mut data);
            }
            check_weights(&assemble(&h, &data), &rti)
        })
        .unwrap();
}

// ---------------------------------------------------------------------------
// The controller: `runtime::Rti` and `runtime::Mpc` through their checked API.

/// A number: mostly ordinary, sometimes extreme, sometimes NaN or infinite.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -3.0f64..3.0,
        2 => prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
        1 => prop::sample::select(vec![1e300, -1e300, f64::MAX, f64::MIN, f64::MIN_POSITIVE, 1e16, -1e16]),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN]),
    ]
}

/// `len` numbers, or (sometimes) a wrong length.
fn numbers(len: usize) -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        8 => prop::collection::vec(-3.0f64..3.0, len),
        4 => prop::collection::vec(number(), len),
        // Ordinary values with one bad one.
        3 => (prop::collection::vec(-3.0f64..3.0, len), any::<prop::sample::Index>(), number()).prop_map(|(mut v, i, x)| {
            if !v.is_empty() {
                let k = i.index(v.len());
                v[k] = x;
            }
            v
        }),
        1 => prop::collection::vec(-3.0f64..3.0, 0..len + 3),
    ]
}

/// One call on the controller.
#[derive(Clone, Debug)]
enum Op {
    Initialize(Vec<f64>),
    Reference(Vec<f64>, Vec<f64>),
    Parameters(Vec<f64>),
    History(Vec<f64>),
    /// The pretrained weights scaled, with one value replaced (or not).
    Weights(f64, Option<(prop::sample::Index, f64)>),
    /// Weights of a wrong length.
    WeightsLength(usize),
    Rolling(bool),
    Prepare,
    Feedback(Vec<f64>),
    Step(Vec<f64>),
    Iterate(Vec<f64>),
}

fn ops<M: runtime::Model>(max: usize) -> impl Strategy<Value = Vec<Op>> {
    let (nx, n, nu) = (M::NX, M::N, M::NU);
    let state = move || numbers(nx);
    let op = prop_oneof![
        2 => state().prop_map(Op::Initialize),
        3 => (numbers((n + 1) * nx), numbers(n * nu)).prop_map(|(x, u)| Op::Reference(x, u)),
        1 => numbers(M::NP).prop_map(Op::Parameters),
        2 => numbers(M::HISTORY_LEN).prop_map(Op::History),
        1 => (prop_oneof![Just(1.0), Just(0.0), Just(-1.0), Just(100.0), Just(1e10)], prop::option::of((any::<prop::sample::Index>(), number())))
            .prop_map(|(s, p)| Op::Weights(s, p)),
        1 => (0usize..3).prop_map(Op::WeightsLength),
        1 => any::<bool>().prop_map(Op::Rolling),
        1 => Just(Op::Prepare),
        4 => state().prop_map(Op::Feedback),
        6 => state().prop_map(Op::Step),
        2 => state().prop_map(Op::Iterate),
    ];
    prop::collection::vec(op, 1..=max)
}

/// What a checked setter must return for `values` of required length `len`.
fn expected(values: &[f64], len: usize) -> Result<(), runtime::InputError> {
    if values.len() != len {
        return Err(runtime::InputError::Length { what: "", expected: len, found: values.len() });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(runtime::InputError::NonFinite { what: "", index }),
        None => Ok(()),
    }
}

/// What `Rti::set_weights` must answer for `w`: [`expected`], then the
/// structure of `[residual] newest` (a non-zero first-layer column of a masked
/// newest-sample feature is refused), read from the model's layout (owned
/// names, not the allocation-free check the runtime uses).
fn expected_weights<M: runtime::Model>(w: &[f64]) -> Result<(), runtime::InputError> {
    expected(w, M::WEIGHTS_LEN)?;
    let Some(layout) = M::residual_layout() else { return Ok(()) };
    let (inputs, rows) = (layout.inputs(), layout.hidden[0]);
    for (j, name) in layout.features.iter().enumerate().filter(|(_, n)| !layout.newest.contains(n)) {
        let magnitude = (0..rows).map(|o| w[o * inputs + j].abs()).fold(0.0, f64::max);
        if magnitude != 0.0 {
            let feature = M::residual_structure().unwrap().features[j];
            assert_eq!(feature, name);
            return Err(runtime::InputError::MaskedColumn { what: "", feature, magnitude });
        }
    }
    Ok(())
}

/// The same error class and numbers, whatever the `what`.
fn same(got: &Result<(), runtime::InputError>, want: &Result<(), runtime::InputError>) -> bool {
    use runtime::InputError as E;
    match (got, want) {
        (Ok(()), Ok(())) => true,
        (Err(E::Length { expected: a, found: b, .. }), Err(E::Length { expected: c, found: d, .. })) => {
            a == c && b == d
        }
        (Err(E::NonFinite { index: a, .. }), Err(E::NonFinite { index: b, .. })) => a == b,
        (
            Err(E::MaskedColumn { feature: a, magnitude: m, .. }),
            Err(E::MaskedColumn { feature: b, magnitude: n, .. }),
        ) => a == b && m == n,
        _ => false,
    }
}

/// The command is within the input bounds and finite.
fn in_bounds<M: runtime::Model>(u: &[f64]) -> Result<(), TestCaseError> {
    let (lo, hi) = (M::input_lower(), M::input_upper());
    prop_assert_eq!(u.len(), M::NU);
    for i in 0..M::NU {
        prop_assert!(
            u[i].is_finite() && u[i] >= lo[i] && u[i] <= hi[i],
            "input {} = {} outside [{}, {}]",
            i,
            u[i],
            lo[i],
            hi[i]
        );
    }
    Ok(())
}

/// Runs `ops` on a fresh `Rti<M>` and checks every documented outcome.
fn drive<M: runtime::Model>(ops: &[Op], pretrained: &[f64]) -> Result<(), TestCaseError> {
    use runtime::{InputError, Status};
    let mut rti = runtime::Rti::<M>::new(runtime::Settings::for_model::<M>()).unwrap();
    in_bounds::<M>(rti.input())?;
    let mut steps = 0;
    for op in ops {
        match op {
            Op::Initialize(x) => prop_assert!(same(&rti.initialize(x), &expected(x, M::NX))),
            Op::Reference(x, u) => {
                let want = expected(x, (M::N + 1) * M::NX).and(expected(u, M::N * M::NU));
                prop_assert!(same(&rti.set_reference(x, u), &want));
            }
            Op::Parameters(p) => prop_assert!(same(&rti.set_parameters(p), &expected(p, M::NP))),
            Op::History(h) => prop_assert!(same(&rti.set_history(h), &expected(h, M::HISTORY_LEN))),
            Op::Weights(scale, poison) => {
                let mut w: Vec<f64> = pretrained.iter().map(|v| v * scale).collect();
                if let (Some((i, v)), false) = (poison, w.is_empty()) {
                    let k = i.index(w.len());
                    w[k] = *v;
                }
                let got = rti.set_weights(&w);
                if M::WEIGHTS_LEN == 0 {
                    let refused = matches!(got, Err(InputError::NoResidual { .. }));
                    prop_assert!(refused, "{:?}", got);
                } else {
                    prop_assert!(same(&got, &expected_weights::<M>(&w)), "{:?}", got);
                }
            }
            Op::WeightsLength(k) => {
                let w = vec![0.1; M::WEIGHTS_LEN + 1 + k];
                prop_assert!(rti.set_weights(&w).is_err());
            }
            Op::Rolling(r) => prop_assert_eq!(rti.set_rolling_window(*r), M::WEIGHTS_LEN > 0),
            Op::Prepare => rti.prepare(),
            Op::Feedback(x) | Op::Step(x) | Op::Iterate(x) => {
                let r = match op {
                    Op::Feedback(_) => rti.feedback(x),
                    Op::Step(_) => rti.step(x),
                    _ => rti.iterate(x),
                };
                steps += 1;
                let want = if x.len() != M::NX {
                    Some(Status::WrongLengthInput)
                } else if x.iter().any(|v| !v.is_finite()) {
                    Some(Status::NonFiniteInput)
                } else {
                    None
                };
                if let Some(s) = want {
                    prop_assert_eq!(r.status, s);
                }
                prop_assert_eq!(r.fallback, r.status != Status::Solved);
                prop_assert_eq!(rti.counters().0, steps);
            }
        }
        in_bounds::<M>(rti.input())?;
    }
    Ok(())
}

fn pretrained_flat() -> Vec<f64> {
    runtime::WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap().flat()
}

/// 3000 sequences of up to 12 calls on the nominal model's `Rti`.
#[test]
fn rti_nominal_random_calls() {
    let _w = Watchdog::new("rti_nominal_random_calls", LIMIT);
    let mut runner = TestRunner::new(config(3000));
    runner.run(&ops::<Nominal>(12), |ops| drive::<Nominal>(&ops, &[])).unwrap();
}

/// 1000 sequences of up to 10 calls on the paper model's `Rti` (the residual:
/// weights, history, the rolling window).
#[test]
fn rti_residual_random_calls() {
    let _w = Watchdog::new("rti_residual_random_calls", LIMIT);
    let flat = pretrained_flat();
    let mut runner = TestRunner::new(config(1000));
    runner.run(&ops::<Paper>(10), |ops| drive::<Paper>(&ops, &flat)).unwrap();
}

/// 800 closed-loop sequences (up to 11 steps) through `runtime::Mpc`: references, measurements and
/// applied commands with random finite and non-finite values, over the paper
/// model with the shipped weights; every step either returns a documented
/// error or a report, and the command stays finite and within bounds.
#[test]
fn mpc_random_loops() {
    let _w = Watchdog::new("mpc_random_loops", LIMIT);
    type M = Paper;
    use runtime::Model;
    let flat = pretrained_flat();
    let (nx, n, nu) = (M::NX, M::N, M::NU);
    let step = (numbers((n + 1) * nx), numbers(n * nu), numbers(nx), numbers(nx), numbers(nu), any::<bool>());
    let mut runner = TestRunner::new(config(800));
    runner
        .run(&prop::collection::vec(step, 1..12), |steps| {
            let mut mpc = runtime::Mpc::<M>::new(runtime::Settings::for_model::<M>()).unwrap();
            mpc.rti_mut().set_weights(&flat).unwrap();
            mpc.initialize(&[0.0, 0.5, 0.0, 0.2, 0.0, 0.0]).unwrap();
            for (x_ref, u_ref, x_hat, x_applied, f, apply_own) in &steps {
                let r = mpc.step(x_ref, u_ref, x_hat);
                match &r {
                    Ok(report) => prop_assert_eq!(report.fallback, report.status != runtime::Status::Solved),
                    // Non-finite references and measurements degrade (refused or
                    // fallen back on); only a wrong length is an error.
                    Err(e) => prop_assert!(matches!(e, runtime::InputError::Length { .. }), "{:?}", e),
                }
                in_bounds::<M>(mpc.input())?;
                let cmd = if *apply_own { mpc.input().to_vec() } else { f.clone() };
                let got = mpc.applied(x_applied, &cmd);
                // A non-finite sample is refused too: it would poison the window.
                let finite = x_applied.iter().chain(&cmd).all(|v| v.is_finite());
                prop_assert_eq!(got.is_err(), x_applied.len() != nx || cmd.len() != nu || !finite, "{:?}", got);
                prop_assert!(mpc.history().iter().all(|v| v.is_finite()), "a non-finite value entered the window");
                prop_assert_eq!(mpc.history().len(), M::HISTORY_LEN);
            }
            Ok(())
        })
        .unwrap();
}
