//! `Spec`: a parsed and validated controller spec (`asv.toml`).

use crate::asv_err;
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// A controller spec, parsed and validated as `asv` does (a bad one raises
/// `AsvError` with the rendered diagnostics: file, line, key path).
#[pyclass(frozen, module = "asv_nmpc")]
#[derive(Clone)]
pub struct Spec {
    pub(crate) spec: codegen::Spec,
    pub(crate) path: PathBuf,
}

/// Reads and validates a spec file.
pub fn load(path: &Path) -> PyResult<codegen::Spec> {
    let name = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| asv_err(format!("{name}: {e}")))?;
    codegen::Spec::parse(&src, &name).map_err(|errors| asv_err(errors.render()))
}

#[pymethods]
impl Spec {
    /// Reads and validates the spec at `path`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Spec> {
        Ok(Spec { spec: load(&path)?, path })
    }

    /// The spec's name (`[solver] name`, the generated crate's).
    #[getter]
    fn name(&self) -> String {
        self.spec.name.clone()
    }

    /// The file it was read from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// States (6: x, y, psi, u, v, r).
    #[getter]
    fn nx(&self) -> usize {
        codegen::model::NX
    }

    /// Inputs (thrusters).
    #[getter]
    fn nu(&self) -> usize {
        self.spec.nu()
    }

    /// Horizon N.
    #[getter]
    fn horizon(&self) -> usize {
        self.spec.horizon
    }

    /// Control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.spec.dt
    }

    /// The state names, in order.
    #[getter]
    fn state_names(&self) -> Vec<&'static str> {
        vec!["x", "y", "psi", "u", "v", "r"]
    }

    /// The input names (`f1..fK`, the recordings' command columns).
    #[getter]
    fn input_names(&self) -> Vec<String> {
        (1..=self.spec.nu()).map(|k| format!("f{k}")).collect()
    }

    /// The runtime parameters with their defaults, by name.
    #[getter]
    fn parameters(&self) -> Vec<(String, f64)> {
        self.spec.parameters.iter().map(|p| (p.name.clone(), p.default)).collect()
    }

    /// The input bounds `(lower, upper)`, N.
    #[getter]
    fn input_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (self.spec.input_lower.clone(), self.spec.input_upper.clone())
    }

    /// The semantic hash (comments, formatting and key order do not change it).
    #[getter]
    fn semantic_hash(&self) -> u64 {
        self.spec.semantic_hash
    }

    /// Whether the spec has a `[residual]` network.
    #[getter]
    fn has_residual(&self) -> bool {
        self.spec.residual.is_some()
    }

    /// The residual network's layout (features, history, dt, hidden, outputs,
    /// newest), or None without `[residual]`.
    #[getter]
    fn residual(&self) -> Option<(Vec<String>, usize, f64, Vec<usize>, Vec<String>, Vec<String>)> {
        learn::layout_of(&self.spec).map(|l| (l.features, l.history, l.dt, l.hidden, l.outputs, l.newest))
    }

    /// Whether a generated solver for this spec is compiled into the package.
    #[getter]
    fn compiled_in(&self) -> bool {
        solvers::is_compiled_in(&self.spec)
    }

    /// Generates the spec's solver crates into the solver cache, builds them
    /// into a shared library and loads it (the `asv` cache: later calls and
    /// runs reuse it). Returns the library's path. The GIL is released.
    fn build(&self, py: Python<'_>) -> PyResult<PathBuf> {
        let spec = &self.spec;
        let lib = py.detach(|| solvers::cached_library(spec)).map_err(asv_err)?;
        Ok(lib.path().to_path_buf())
    }

    fn __repr__(&self) -> String {
        format!(
            "Spec({:?}, name={:?}, nu={}, horizon={}, dt={}, semantic_hash={:#018x})",
            self.path.display().to_string(),
            self.spec.name,
            self.spec.nu(),
            self.spec.horizon,
            self.spec.dt,
            self.spec.semantic_hash
        )
    }
}
