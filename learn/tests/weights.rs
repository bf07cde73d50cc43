//! Weights files: PyTorch interop (fixtures written by Python's safetensors
//! package, `learn/python/write_fixture.py`), round trips, and every class of
//! bad file rejected with a message.

use runtime::weights::{Precision, ResidualLayout, WeightsError, WeightsFile};
use std::collections::HashMap;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

#[derive(serde::Deserialize)]
struct Expected {
    inputs: Vec<Vec<f64>>,
    outputs: Vec<Vec<f64>>,
}

fn paper_layout() -> ResidualLayout {
    ResidualLayout {
        features: ["u", "v", "r", "f1", "f2", "f3", "f4"].iter().map(|s| s.to_string()).collect(),
        history: 22,
        dt: 0.1,
        hidden: vec![64, 64],
        outputs: vec!["surge".into(), "sway".into(), "yaw".into()],
        newest: ["u", "v", "r", "f1", "f2", "f3", "f4"].iter().map(|s| s.to_string()).collect(),
    }
}

fn check_against_python(file: &str, expected: &str, normalised: bool) {
    let w = WeightsFile::load(&fixture(file)).unwrap();
    assert_eq!(w.normalization.is_some(), normalised);
    w.check(&paper_layout(), file).unwrap();
    let e: Expected = serde_json::from_str(&std::fs::read_to_string(fixture(expected)).unwrap()).unwrap();
    assert_eq!(e.inputs.len(), 20);
    for (h, want) in e.inputs.iter().zip(&e.outputs) {
        let got = w.forward(h);
        for o in 0..3 {
            assert!(
                (got[o] - want[o]).abs() <= 1e-12 * (1.0 + want[o].abs()),
                "{file}: output {o}: {} vs {}",
                got[o],
                want[o]
            );
        }
    }
}

#[test]
fn a_torch_state_dict_with_normalisation_gives_pythons_forward_pass() {
    check_against_python("torch_residual.safetensors", "torch_residual_expected.json", true);
}

#[test]
fn a_float64_torch_state_dict_gives_pythons_forward_pass() {
    check_against_python("torch_residual_f64.safetensors", "torch_residual_f64_expected.json", false);
}

#[test]
fn round_trips_keep_every_weight_and_the_metadata() {
    let w = WeightsFile::load(&fixture("torch_residual_f64.safetensors")).unwrap();
    let mut w2 = w.clone();
    w2.extra.insert("train_seeds".into(), "[1000, 1001]".into());
    let back = WeightsFile::from_bytes(&w2.to_bytes(Precision::F64), "mem").unwrap();
    assert_eq!(back, w2);
    // F32 rounds each weight to the nearest float.
    let back32 = WeightsFile::from_bytes(&w2.to_bytes(Precision::F32), "mem").unwrap();
    for (a, b) in back32.layers.iter().zip(&w2.layers) {
        for (x, y) in a.w.iter().zip(&b.w) {
            assert_eq!(*x, *y as f32 as f64);
        }
    }
    // Writing is deterministic.
    assert_eq!(w2.to_bytes(Precision::F64), w2.to_bytes(Precision::F64));
}

/// A safetensors file with the given tensors (F64) and metadata, written by the crate.
fn file_with(tensors: &[(&str, Vec<usize>, Vec<f64>)], meta: &[(&str, &str)]) -> Vec<u8> {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(n, s, v)| (n.to_string(), s.clone(), v.iter().flat_map(|x| x.to_le_bytes()).collect()))
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
        .iter()
        .map(|(n, s, d)| {
            (n.clone(), safetensors::tensor::TensorView::new(safetensors::Dtype::F64, s.clone(), d).unwrap())
        })
        .collect();
    let meta: HashMap<String, String> = meta.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    safetensors::serialize(views, Some(meta)).unwrap()
}

const META: [(&str, &str); 4] =
    [("features", "[\"u\",\"f1\"]"), ("history", "1"), ("dt", "0.1"), ("outputs", "[\"surge\",\"yaw\"]")];

fn small(w0_cols: usize, w0_value: f64) -> Vec<(&'static str, Vec<usize>, Vec<f64>)> {
    vec![
        ("0.weight", vec![3, w0_cols], vec![w0_value; 3 * w0_cols]),
        ("0.bias", vec![3], vec![0.1; 3]),
        ("2.weight", vec![2, 3], vec![0.2; 6]),
        ("2.bias", vec![2], vec![0.0; 2]),
    ]
}

fn error_of(bytes: &[u8]) -> String {
    WeightsFile::from_bytes(bytes, "bad.safetensors").unwrap_err().to_string()
}

#[test]
fn a_valid_small_file_loads() {
    let w = WeightsFile::from_bytes(&file_with(&small(4, 0.5), &META), "ok").unwrap();
    assert_eq!(w.layout.hidden, vec![3]);
    assert_eq!(w.layout.inputs(), 4);
}

#[test]
fn wrong_shapes_are_named() {
    let e = error_of(&file_with(&small(5, 0.5), &META));
    assert!(e.contains("`0.weight` has shape [3, 5]; [out, 4] expected"), "{e}");
    let mut t = small(4, 0.5);
    t[3] = ("2.bias", vec![3], vec![0.0; 3]);
    let e = error_of(&file_with(&t, &META));
    assert!(e.contains("`2.bias` has shape [3]; [2] expected"), "{e}");
    let mut t = small(4, 0.5);
    t[2] = ("2.weight", vec![3, 3], vec![0.2; 9]);
    t[3] = ("2.bias", vec![3], vec![0.0; 3]);
    let e = error_of(&file_with(&t, &META));
    assert!(e.contains("3 outputs, but metadata `outputs` names 2"), "{e}");
    let e = error_of(&file_with(&small(4, 0.5)[..3], &META));
    assert!(e.contains("`2.bias` is missing"), "{e}");
}

/// A layer with no outputs would free the input size from the data: a tiny file
/// claiming a history of 10^12 samples made the loader allocate its scaling (56 TB).
#[test]
fn a_layer_without_outputs_is_rejected() {
    let mut meta = META.to_vec();
    let history = ("history", "1000000000000");
    meta.retain(|(k, _)| *k != "history");
    meta.push(history);
    let n_in = 2 * (1_000_000_000_000 + 1);
    let t = vec![
        ("0.weight", vec![0, n_in], vec![]),
        ("0.bias", vec![0], vec![]),
        ("2.weight", vec![2, 0], vec![]),
        ("2.bias", vec![2], vec![0.0; 2]),
        ("output_scale", vec![2], vec![1.0; 2]),
    ];
    let e = error_of(&file_with(&t, &meta));
    assert!(e.contains("`0.weight` has shape [0, 2000000000002]; a layer needs at least one output"), "{e}");
}

#[test]
fn non_finite_values_are_rejected() {
    let e = error_of(&file_with(&small(4, f64::NAN), &META));
    assert!(e.contains("`0.weight` has a non-finite value at flat index 0"), "{e}");
    let mut t = small(4, 0.5);
    t.push(("input_std", vec![4], vec![1.0, 0.0, 1.0, 1.0]));
    let e = error_of(&file_with(&t, &META));
    assert!(e.contains("input_std[1] = 0 must be positive"), "{e}");
}

#[test]
fn truncated_and_garbage_files_are_rejected() {
    let good = file_with(&small(4, 0.5), &META);
    for cut in [good.len() - 1, good.len() / 2, 20, 7, 0] {
        let e = error_of(&good[..cut]);
        assert!(e.contains("not a valid safetensors file"), "cut at {cut}: {e}");
    }
    let e = error_of(b"this is not a weights file at all");
    assert!(e.contains("not a valid safetensors file"), "{e}");
}

#[test]
fn missing_or_malformed_metadata_is_named() {
    let e = error_of(&file_with(&small(4, 0.5), &META[..3]));
    assert!(e.contains("metadata `outputs` is missing"), "{e}");
    let mut m = META;
    m[1] = ("history", "two");
    let e = error_of(&file_with(&small(4, 0.5), &m));
    assert!(e.contains("`history` must be a whole number"), "{e}");
    let mut m = META;
    m[0] = ("features", "u,f1");
    let e = error_of(&file_with(&small(4, 0.5), &m));
    assert!(e.contains("`features` must be a JSON list"), "{e}");
    let mut m = META.to_vec();
    m.push(("activation", "relu"));
    let e = error_of(&file_with(&small(4, 0.5), &m));
    assert!(e.contains("activation `relu` is not supported"), "{e}");
}

#[test]
fn a_network_for_another_model_is_a_named_mismatch() {
    let w = WeightsFile::load(&fixture("torch_residual.safetensors")).unwrap();
    let mut other = paper_layout();
    other.history = 21;
    match w.check(&other, "w.safetensors") {
        Err(e @ WeightsError::Mismatch { .. }) => {
            assert_eq!(
                e.to_string(),
                "w.safetensors: trained for a history of 22 samples, but the model has 21 samples"
            )
        }
        r => panic!("{r:?}"),
    }
    let mut other = paper_layout();
    other.dt = 0.05;
    assert!(w.check(&other, "w").unwrap_err().to_string().contains("period dt of 0.1 s, but the model has 0.05 s"));
    let mut other = paper_layout();
    other.outputs.pop();
    assert!(w.check(&other, "w").unwrap_err().to_string().contains("outputs"));
}

/// Weights that see a feature of the newest sample which the model's `[residual]
/// newest` leaves out are refused, naming the file, the feature and the largest
/// magnitude in its column; the shipped weights fit every spec that sets the key.
#[test]
fn weights_that_see_a_masked_feature_are_refused() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let layout_of = |spec: &str| {
        let src = std::fs::read_to_string(root.join(spec)).unwrap();
        learn::layout_of(&codegen::Spec::parse(&src, spec).unwrap()).unwrap()
    };
    let layout = layout_of("asv.toml");
    assert_eq!(layout.newest, ["f1", "f2", "f3", "f4"]);
    for (spec, weights) in [
        ("asv.toml", "weights/paper.safetensors"),
        ("asv.toml", "weights/sensor_noise.safetensors"),
        ("specs/catamaran.toml", "weights/catamaran.safetensors"),
        ("specs/x4.toml", "weights/x4.safetensors"),
        ("specs/own_velocity.toml", "weights/own_velocity.safetensors"),
    ] {
        let w = WeightsFile::load(&root.join(weights)).unwrap();
        w.check(&layout_of(spec), weights).unwrap_or_else(|e| panic!("{e}"));
    }
    let w = WeightsFile::load(&root.join("weights/paper.safetensors")).unwrap();
    let n_in = w.layers[0].n_in;
    // Units 5 and 7 see the newest `v` (feature 1).
    let mut bad = w.clone();
    bad.layers[0].w[5 * n_in + 1] = -0.25;
    bad.layers[0].w[7 * n_in + 1] = 0.125;
    // Also after a round trip through a file.
    let bad = WeightsFile::from_bytes(&bad.to_bytes(Precision::F64), "bad.safetensors").unwrap();
    let e = bad.check(&layout, "bad.safetensors").unwrap_err();
    assert!(
        matches!(&e, WeightsError::MaskedColumn { file, feature, magnitude }
            if file == "bad.safetensors" && feature == "v" && *magnitude == 0.25),
        "{e:?}"
    );
    let text = e.to_string();
    for part in ["bad.safetensors", "newest sample's `v`", "2.5e-1", "newest leaves `v` out"] {
        assert!(text.contains(part), "`{part}` not in: {text}");
    }
    // The general structure (every feature seen) takes them.
    let general = ResidualLayout { newest: layout.features.clone(), ..layout.clone() };
    bad.check(&general, "bad.safetensors").unwrap();
    // A past sample's `v` is not masked.
    let mut past = w.clone();
    past.layers[0].w[5 * n_in + 7 + 1] = 0.3;
    past.check(&layout, "past.safetensors").unwrap();
}
