//! Recordings (`sim::recording`), training pairs (`learn::Dataset`, eq. 17-19)
//! and residual weights files (`runtime::WeightsFile`, PyTorch state-dict names).

use crate::arrays;
use crate::asv_err;
use numpy::{PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};
use runtime::WeightsFile;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Reads a recording (the strict CSV reader of `asv`): returns
/// `(t, states, commands, dt)` with `states` (n, 6) and `commands` (n, K).
#[pyfunction]
#[allow(clippy::type_complexity)]
pub fn read_recording<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, f64)> {
    let rec = sim::recording::Recording::load(&path).map_err(asv_err)?;
    let nu = rec.nu();
    let t: Vec<f64> = rec.samples.iter().map(|s| s.t).collect();
    let q: Vec<f64> = rec.samples.iter().flat_map(|s| s.q).collect();
    let f: Vec<f64> = rec.samples.iter().flat_map(|s| s.f.iter().copied()).collect();
    Ok((
        arrays::to_vector(py, t).into_any(),
        arrays::to_matrix(py, q, codegen::model::NX)?.into_any(),
        arrays::to_matrix(py, f, nu)?.into_any(),
        rec.dt,
    ))
}

/// The recording of arrays, checked as `asv` checks one (regular increasing
/// time, finite values, at least 10 rows).
pub fn recording_of(
    t: &PyReadonlyArray1<'_, f64>,
    states: &PyReadonlyArray2<'_, f64>,
    commands: &PyReadonlyArray2<'_, f64>,
) -> PyResult<sim::recording::Recording> {
    let n = t.len();
    let t = arrays::vector(t, "t", n)?;
    let q = arrays::matrix(states, "states", Some(n), codegen::model::NX)?;
    let nu = commands.shape()[1];
    let f = arrays::matrix(commands, "commands", Some(n), nu)?;
    let samples = (0..n)
        .map(|i| sim::recording::Sample {
            t: t[i],
            q: q[i * 6..(i + 1) * 6].try_into().expect("six states"),
            f: f[i * nu..(i + 1) * nu].to_vec(),
        })
        .collect();
    sim::recording::Recording::new(samples).map_err(asv_err)
}

/// Writes a recording: `t` (n,), `states` (n, 6), `commands` (n, K), in the
/// CSV `asv` reads (`t,x,y,psi,u,v,r,f1..fK`).
#[pyfunction]
pub fn write_recording(
    path: PathBuf,
    t: PyReadonlyArray1<'_, f64>,
    states: PyReadonlyArray2<'_, f64>,
    commands: PyReadonlyArray2<'_, f64>,
) -> PyResult<()> {
    recording_of(&t, &states, &commands)?.save(&path).map_err(asv_err)
}

/// The training pairs (eq. 17-19) of recordings for the spec's residual, as
/// `asv train` builds them: `X` (pairs, inputs) the history windows `h_{k-1}`,
/// `Y` (pairs, outputs) the residual accelerations `eps_{k-1}`, and the index
/// of each pair's recording. `actuator_lag` (s) is `[train] actuator_lag`.
/// The GIL is released while the pairs are built.
#[pyfunction]
#[pyo3(signature = (spec, recordings, actuator_lag = None))]
#[allow(clippy::type_complexity)]
pub fn training_pairs<'py>(
    py: Python<'py>,
    spec: &crate::spec::Spec,
    recordings: Vec<PathBuf>,
    actuator_lag: Option<f64>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let spec = &spec.spec;
    let layout = learn::layout_of(spec).ok_or_else(|| {
        asv_err(format!("{}: the spec has no [residual] section, so there is no network to train", spec.source_name))
    })?;
    let (ni, no) = (layout.inputs(), layout.outputs.len());
    let ds = py
        .detach(|| -> Result<learn::Dataset, String> {
            let mut nominal = learn::NominalModel::new(spec).map_err(|e| e.to_string())?;
            if let Some(lag) = actuator_lag {
                nominal = nominal.with_lag(lag);
            }
            let mut ds = learn::Dataset::new(layout);
            for f in &recordings {
                let rec = sim::recording::Recording::load(f).map_err(|e| e.to_string())?;
                ds.add_recording(&rec, &f.display().to_string(), &mut nominal).map_err(|e| e.to_string())?;
            }
            Ok(ds)
        })
        .map_err(asv_err)?;
    let groups: Vec<f64> = ds.groups.iter().map(|&g| g as f64).collect();
    Ok((
        arrays::to_matrix(py, ds.inputs, ni)?.into_any(),
        arrays::to_matrix(py, ds.targets, no)?.into_any(),
        arrays::to_vector(py, groups).call_method1("astype", ("int64",))?,
    ))
}

/// `(shape, values)` of an array-like: a NumPy array, a PyTorch tensor
/// (detached, moved to the CPU) or anything `numpy.asarray` takes.
fn values(v: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let py = v.py();
    let mut v = v.clone();
    if v.hasattr("detach")? && v.hasattr("cpu")? {
        v = v.call_method0("detach")?.call_method0("cpu")?.call_method0("double")?.call_method0("numpy")?;
    }
    let np = py.import("numpy")?;
    let a = np.call_method1("ascontiguousarray", (v,))?;
    let dtype: String = a.getattr("dtype")?.getattr("kind")?.extract()?;
    if dtype != "f" {
        return Err(PyValueError::new_err(format!(
            "`{name}` must hold floating-point numbers, found dtype kind `{dtype}`"
        )));
    }
    let a = a.call_method1("astype", ("float64",))?;
    let a = a.cast_into::<numpy::PyArrayDyn<f64>>().map_err(|e| PyValueError::new_err(e.to_string()))?;
    let ro = a.readonly();
    let shape = ro.shape().to_vec();
    let data = ro.as_slice().map_err(|e| PyValueError::new_err(e.to_string()))?.to_vec();
    Ok((shape, data))
}

/// The bytes of a safetensors file of `tensors` (name, shape, f64 values) and `meta`.
fn safetensors_bytes(tensors: &[(String, Vec<usize>, Vec<f64>)], meta: BTreeMap<String, String>) -> PyResult<Vec<u8>> {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(n, s, v)| (n.clone(), s.clone(), v.iter().flat_map(|x| x.to_le_bytes()).collect()))
        .collect();
    let views = bytes
        .iter()
        .map(|(n, s, b)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F64, s.clone(), b).map(|v| (n.clone(), v))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(asv_err)?;
    safetensors::serialize(views, Some(meta.into_iter().collect())).map_err(asv_err)
}

/// A weights file of a state dict: the tensors, the metadata (the spec's
/// residual layout when a spec is given, then `metadata`), read back by the
/// Rust loader (`WeightsFile::from_bytes`, every check of `asv`), then
/// checked against the spec's layout.
pub fn weights_of(
    state_dict: &Bound<'_, PyDict>,
    spec: Option<&codegen::Spec>,
    metadata: Option<&Bound<'_, PyDict>>,
    name: &str,
) -> PyResult<WeightsFile> {
    let mut meta = BTreeMap::new();
    let layout = spec.and_then(learn::layout_of);
    if let Some(s) = spec {
        let l =
            layout.as_ref().ok_or_else(|| asv_err(format!("{}: the spec has no [residual] section", s.source_name)))?;
        meta.insert("features".to_string(), serde_json::to_string(&l.features).map_err(asv_err)?);
        meta.insert("history".to_string(), l.history.to_string());
        meta.insert("dt".to_string(), format!("{:?}", l.dt));
        meta.insert("outputs".to_string(), serde_json::to_string(&l.outputs).map_err(asv_err)?);
        meta.insert("spec".to_string(), s.source_name.clone());
    }
    if let Some(m) = metadata {
        for (k, v) in m.iter() {
            let k: String = k.extract()?;
            let v: String = match v.extract::<String>() {
                Ok(s) => s,
                Err(_) => v.py().import("json")?.call_method1("dumps", (v,))?.extract()?,
            };
            meta.insert(k, v);
        }
    }
    let mut tensors = Vec::new();
    for (k, v) in state_dict.iter() {
        let k: String = k.extract()?;
        let (shape, data) = values(&v, &k)?;
        tensors.push((k, shape, data));
    }
    let bytes = safetensors_bytes(&tensors, meta)?;
    let w = WeightsFile::from_bytes(&bytes, name).map_err(asv_err)?;
    let names: std::collections::BTreeSet<String> = w
        .layers
        .iter()
        .enumerate()
        .flat_map(|(i, _)| [format!("{}.weight", 2 * i), format!("{}.bias", 2 * i)])
        .chain(
            w.normalization.iter().flat_map(|_| ["input_mean".to_string(), "input_std".into(), "output_scale".into()]),
        )
        .collect();
    if let Some((k, _, _)) = tensors.iter().find(|(k, _, _)| !names.contains(k)) {
        return Err(asv_err(format!(
            "{name}: tensor `{k}` is not a layer of the network (0.weight, 0.bias, 2.weight, ...: an nn.Sequential of \
             Linear and Tanh) nor input_mean, input_std or output_scale"
        )));
    }
    if let Some(l) = &layout {
        w.check(l, name).map_err(asv_err)?;
    }
    Ok(w)
}

/// Writes a weights file (safetensors) of a PyTorch `nn.Sequential` state dict
/// or a dict of NumPy arrays (`0.weight` (out, in), `0.bias`, `2.weight`, ...;
/// optional `input_mean`, `input_std`, `output_scale`), with the spec's
/// residual layout as metadata, after the Rust loader's checks.
/// `precision` is `f32` (as `asv train` writes) or `f64`.
#[pyfunction]
#[pyo3(signature = (path, state_dict, spec = None, metadata = None, precision = "f32"))]
pub fn save_weights_arrays(
    path: PathBuf,
    state_dict: &Bound<'_, PyDict>,
    spec: Option<&crate::spec::Spec>,
    metadata: Option<&Bound<'_, PyDict>>,
    precision: &str,
) -> PyResult<()> {
    let precision = match precision {
        "f32" => runtime::weights::Precision::F32,
        "f64" => runtime::weights::Precision::F64,
        other => return Err(PyValueError::new_err(format!("precision `{other}`: `f32` or `f64` expected"))),
    };
    let w = weights_of(state_dict, spec.map(|s| &s.spec), metadata, &path.display().to_string())?;
    w.save(&path, precision).map_err(asv_err)
}

/// Reads a weights file (the Rust loader, checked against `spec` when
/// given): returns `(state_dict, metadata)`, the state dict as float64 NumPy
/// arrays under PyTorch's names and the metadata as strings.
#[pyfunction]
#[pyo3(signature = (path, spec = None))]
pub fn load_weights_arrays<'py>(
    py: Python<'py>,
    path: PathBuf,
    spec: Option<&crate::spec::Spec>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let w = load_checked(&path, spec.map(|s| &s.spec))?;
    let state = PyDict::new(py);
    for (i, l) in w.layers.iter().enumerate() {
        state.set_item(format!("{}.weight", 2 * i), arrays::to_matrix(py, l.w.clone(), l.n_in)?)?;
        state.set_item(format!("{}.bias", 2 * i), arrays::to_vector(py, l.b.clone()))?;
    }
    if let Some(n) = &w.normalization {
        state.set_item("input_mean", arrays::to_vector(py, n.input_mean.clone()))?;
        state.set_item("input_std", arrays::to_vector(py, n.input_std.clone()))?;
        state.set_item("output_scale", arrays::to_vector(py, n.output_scale.clone()))?;
    }
    let meta = PyDict::new(py);
    let l = &w.layout;
    meta.set_item("features", serde_json::to_string(&l.features).map_err(asv_err)?)?;
    meta.set_item("history", l.history.to_string())?;
    meta.set_item("dt", format!("{:?}", l.dt))?;
    meta.set_item("hidden", serde_json::to_string(&l.hidden).map_err(asv_err)?)?;
    meta.set_item("outputs", serde_json::to_string(&l.outputs).map_err(asv_err)?)?;
    meta.set_item("activation", "tanh")?;
    for (k, v) in &w.extra {
        meta.set_item(k, v)?;
    }
    Ok((state, meta))
}

/// A weights file, checked against the spec's layout when given.
pub fn load_checked(path: &Path, spec: Option<&codegen::Spec>) -> PyResult<WeightsFile> {
    let w = WeightsFile::load(path).map_err(asv_err)?;
    if let Some(s) = spec {
        let l = learn::layout_of(s)
            .ok_or_else(|| asv_err(format!("{}: the spec has no [residual] section", s.source_name)))?;
        w.check(&l, &path.display().to_string()).map_err(asv_err)?;
    }
    Ok(w)
}
