//! `Controller`: the MPC of a spec, one step at a time or in a closed loop.
//!
//! The controller is built as `asv track` builds it: the base solver of
//! `solvers::for_spec`, the line-up's controller of
//! `closed_loop::experiment::build` (or the learner thread of
//! `closed_loop::online::Deployed`), delay and lag compensation by
//! `closed_loop::Compensated`.

use crate::arrays;
use crate::{asv_err, OnThisThread};
use closed_loop::experiment::{Kind, Lineup};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};
use runtime::WeightsFile;
use serde::Deserialize;
use std::path::PathBuf;

/// How to build a controller (the arguments of `Controller(...)`, and of a
/// sweep's run task).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Options {
    /// `nominal`, `pretrained`, `online`, `offset-free`, `observer`,
    /// `net+observer` (or `net-observer`), `algorithm-1`.
    pub controller: String,
    /// Residual weights (safetensors); needed by the controllers that run the network.
    pub weights: Option<PathBuf>,
    /// `generated` (compiled in, else the solver cache), `cached`, `generic`.
    pub solver: String,
    /// `spec`, `active-set`, `clarabel`.
    pub qp: String,
    /// Compensate the spec's `input_delay` and `actuator_lag` (as `asv track`).
    pub compensation: bool,
    /// With `online`: `step-locked` (reproducible) or `thread` (as deployed).
    pub learner: String,
    /// With `online`: `default` (the output bias) or `paper` (Algorithm 1's Adam).
    pub online_preset: String,
    /// With `online` / `offset-free`: an `[online]` table, replacing the preset's.
    pub online: Option<learn::online::OnlineConfig>,
    /// With `observer` / `net+observer`: an `[observer]` table.
    pub observer: Option<closed_loop::observer::ObserverConfig>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            controller: "nominal".into(),
            weights: None,
            solver: "generated".into(),
            qp: "spec".into(),
            compensation: true,
            learner: "step-locked".into(),
            online_preset: "default".into(),
            online: None,
            observer: None,
        }
    }
}

fn choice<T: Copy>(what: &str, name: &str, table: &[(&str, T)]) -> Result<T, String> {
    table.iter().find(|(n, _)| *n == name).map(|(_, v)| *v).ok_or_else(|| {
        let names: Vec<&str> = table.iter().map(|(n, _)| *n).collect();
        format!("unknown {what} `{name}`; expected one of: {}", names.join(", "))
    })
}

/// The kind of a controller name (the CLI's `net-observer` spelling too).
pub fn kind(name: &str) -> Result<Kind, String> {
    let name = if name == "net-observer" { "net+observer" } else { name };
    Kind::parse(name).map_err(|e| e.to_string())
}

/// The controller `options` describe for `spec`, and its kind.
pub fn build(spec: &codegen::Spec, o: &Options) -> Result<(Box<dyn closed_loop::Controller>, Kind), String> {
    use solvers::{QpChoice, SolverChoice};
    let kind = kind(&o.controller)?;
    let solver = choice(
        "solver",
        &o.solver,
        &[("generated", SolverChoice::Generated), ("cached", SolverChoice::Cached), ("generic", SolverChoice::Generic)],
    )?;
    let qp = choice(
        "qp",
        &o.qp,
        &[("spec", QpChoice::Spec), ("active-set", QpChoice::ActiveSet), ("clarabel", QpChoice::Clarabel)],
    )?;
    let threaded = choice("learner", &o.learner, &[("step-locked", false), ("thread", true)])?;
    let paper = choice("online_preset", &o.online_preset, &[("default", false), ("paper", true)])?;
    let online = match &o.online {
        Some(c) => c.clone(),
        None if paper => learn::online::OnlineConfig::paper(),
        None => learn::online::OnlineConfig::default(),
    };
    learn::online::OnlineLearner::check(&online).map_err(|e| e.to_string())?;
    let observer = o.observer.clone().unwrap_or_default();
    observer.check().map_err(|e| e.to_string())?;
    let (weights, weights_name) = match &o.weights {
        Some(p) => (WeightsFile::load(p).map_err(|e| e.to_string())?, p.display().to_string()),
        None if kind.uses_network() => {
            return Err(format!("controller `{}` runs the residual network: give weights=PATH", kind.name()))
        }
        None => (closed_loop::experiment::no_network(spec), "zero (nominal model)".to_string()),
    };
    let lineup = Lineup { weights, weights_name, online, observer };
    let factory = |s: &codegen::Spec| solvers::for_spec(s, solver, qp);
    let mut c = if threaded && kind == Kind::Online {
        let base =
            closed_loop::experiment::build(Kind::Pretrained, spec, &lineup, &factory).map_err(|e| e.to_string())?;
        Box::new(
            closed_loop::online::Deployed::new(
                base,
                spec,
                &lineup.weights,
                lineup.online.clone(),
                learn::deploy::DEFAULT_CAPACITY,
            )
            .map_err(|e| e.to_string())?,
        )
    } else if threaded {
        return Err("learner=\"thread\" runs the online learner of controller=\"online\"".into());
    } else {
        closed_loop::experiment::build(kind, spec, &lineup, &factory).map_err(|e| e.to_string())?
    };
    if o.compensation {
        c = Box::new(closed_loop::Compensated::new(c, spec).map_err(|e| e.to_string())?);
    }
    Ok((c, kind))
}

/// The reference inputs `asv track` uses by default for a kind: the Table I
/// form for the controllers that run the residual network (measured better
/// with it), the controller's own model otherwise.
pub fn default_feedforward(kind: Kind) -> closed_loop::Feedforward {
    if kind.uses_network() {
        closed_loop::Feedforward::TableI
    } else {
        closed_loop::Feedforward::Model
    }
}

/// The MPC of a spec.
///
/// `Controller(spec, controller="nominal", weights=None, solver="generated",
/// qp="spec", compensation=True, learner="step-locked", online_preset="default",
/// online=None, observer=None)`; `online` and `observer` are dicts of the
/// `[online]` and `[observer]` tables. `step(x, x_ref, u_ref)` returns the
/// command; `simulate(scenario, controller)` runs it in the closed loop.
#[pyclass(unsendable, module = "asv_nmpc")]
pub struct Controller {
    pub(crate) inner: Box<dyn closed_loop::Controller>,
    pub(crate) spec: codegen::Spec,
    pub(crate) kind: Kind,
    initialized: bool,
    steps: u64,
    last_step_ns: u64,
    total_step_ns: u64,
    f: Vec<f64>,
}

/// Options from keyword arguments, through the same serde path as a task.
fn options_of(controller: &str, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Options> {
    let py_json = |v: &Bound<'_, PyAny>| -> PyResult<String> {
        let json = v.py().import("json")?;
        json.call_method1("dumps", (v,))?.extract::<String>()
    };
    let mut o = match kwargs {
        Some(k) => {
            let d = k.copy()?;
            d.set_item("controller", controller)?;
            for key in ["weights"] {
                if let Some(v) = d.get_item(key)? {
                    if !v.is_none() {
                        let s = v.py().import("os")?.call_method1("fspath", (v,))?;
                        d.set_item(key, s)?;
                    }
                }
            }
            serde_json::from_str::<Options>(&py_json(d.as_any())?).map_err(|e| PyValueError::new_err(e.to_string()))?
        }
        None => Options::default(),
    };
    o.controller = controller.to_string();
    Ok(o)
}

impl Controller {
    /// Builds a controller for `spec` (the GIL released: a solver may be built).
    pub fn new_from(py: Python<'_>, spec: &codegen::Spec, options: Options) -> PyResult<Controller> {
        let built = py.detach(|| build(spec, &options).map(OnThisThread)).map_err(crate::asv_err)?.0;
        let (inner, kind) = built;
        Ok(Controller {
            inner,
            spec: spec.clone(),
            kind,
            initialized: false,
            steps: 0,
            last_step_ns: 0,
            total_step_ns: 0,
            f: vec![0.0; spec.nu()],
        })
    }
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (spec, controller = "nominal", **kwargs))]
    fn new(
        py: Python<'_>,
        spec: &crate::spec::Spec,
        controller: &str,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Controller> {
        let o = options_of(controller, kwargs)?;
        Controller::new_from(py, &spec.spec, o)
    }

    /// Resets the plan to the state `q0` (6 numbers; the residual's history
    /// window is kept). The first `step` resets from its `x` when this was not called.
    fn reset(&mut self, q0: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let q0 = arrays::vector(&q0, "q0", codegen::model::NX)?;
        self.inner.initialize(q0).map_err(asv_err)?;
        self.initialized = true;
        Ok(())
    }

    /// One control step from the measured state `x` (6) along the horizon's
    /// reference states `x_ref` (N+1, 6) and inputs `u_ref` (N, nu); returns the
    /// command (nu), which is recorded as applied (the residual's history).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: PyReadonlyArray1<'_, f64>,
        x_ref: PyReadonlyArray2<'_, f64>,
        u_ref: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.spec.horizon;
        let nx = codegen::model::NX;
        let x = arrays::vector(&x, "x", nx)?;
        let x_ref = arrays::matrix(&x_ref, "x_ref", Some(n + 1), nx)?;
        let u_ref = arrays::matrix(&u_ref, "u_ref", Some(n), self.spec.nu())?;
        if !self.initialized {
            self.inner.initialize(x).map_err(asv_err)?;
            self.initialized = true;
        }
        let start = std::time::Instant::now();
        self.inner.step(x_ref, u_ref, x, &mut self.f).map_err(asv_err)?;
        let ns = start.elapsed().as_nanos() as u64;
        self.inner.applied(x, &self.f);
        self.steps += 1;
        self.last_step_ns = ns;
        self.total_step_ns += ns;
        Ok(PyArray1::from_slice(py, &self.f))
    }

    /// Swaps in residual weights: a safetensors file, or a state dict with
    /// PyTorch's names (the checks of `save_weights` run on it).
    fn set_weights(&mut self, weights: &Bound<'_, PyAny>) -> PyResult<()> {
        let (w, name) = match weights.cast::<PyDict>() {
            Ok(d) => (crate::data::weights_of(d, Some(&self.spec), None, "<state dict>")?, "<state dict>".to_string()),
            Err(_) => {
                let path: PathBuf = weights.extract()?;
                (crate::data::load_checked(&path, None)?, path.display().to_string())
            }
        };
        self.inner.set_weights(&w, &name).map_err(asv_err)
    }

    /// A short description (the solver, QP and wrappers).
    #[getter]
    fn name(&self) -> String {
        self.inner.name()
    }

    /// The controller kind (`nominal`, `pretrained`, ...).
    #[getter]
    fn kind(&self) -> &'static str {
        self.kind.name()
    }

    /// Steps taken through `step`.
    #[getter]
    fn steps(&self) -> u64 {
        self.steps
    }

    /// The last `step`'s controller time, microseconds (inside Rust, without the call).
    #[getter]
    fn last_step_us(&self) -> f64 {
        self.last_step_ns as f64 / 1e3
    }

    /// The mean controller time of the `step` calls so far, microseconds.
    #[getter]
    fn mean_step_us(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.total_step_ns as f64 / self.steps as f64 / 1e3
        }
    }

    /// Control periods the plan starts ahead of the measurement (delay and lag compensation).
    #[getter]
    fn reference_lead(&self) -> usize {
        self.inner.reference_lead()
    }

    /// How the steps went: `fallbacks` (QP failures that kept the previous
    /// plan), `last_failed`, `last_split_us` (preparation, feedback) when the
    /// step is split, the learner link's counters.
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.status();
        let d = PyDict::new(py);
        d.set_item("fallbacks", s.fallbacks)?;
        d.set_item("last_failed", s.last_failed)?;
        d.set_item("steps", self.steps)?;
        d.set_item("last_split_us", s.last_split.map(|(a, b)| (a.as_secs_f64() * 1e6, b.as_secs_f64() * 1e6)))?;
        if let Some(l) = s.link {
            let j = serde_json::to_string(&l).map_err(asv_err)?;
            d.set_item("link", py.import("json")?.call_method1("loads", (j,))?)?;
        }
        Ok(d)
    }

    /// The residual's history window the last step used (flattened, newest first), if any.
    fn history<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.model_ref().and_then(|m| m.history()).map(|h| PyArray1::from_slice(py, h))
    }

    /// Ends online learning (joins a learner thread) and returns what it did,
    /// as `asv track`'s JSON `online` (None for controllers that do not learn).
    fn finish_learning(&mut self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        let inner = OnThisThread(&mut self.inner);
        let report = py.detach(move || {
            let inner = inner;
            OnThisThread(inner.0.finish_learning())
        });
        match report.0 {
            None => Ok(None),
            Some(r) => {
                let j = serde_json::to_string(&r).map_err(asv_err)?;
                Ok(Some(py.import("json")?.call_method1("loads", (j,))?.unbind()))
            }
        }
    }

    fn __repr__(&self) -> String {
        format!("Controller({:?}, controller={:?})", self.spec.name, self.kind.name())
    }
}
