//! Diagnosis (`diagnose::diagnose`) and the independent tasks of sweeps.
//!
//! The work that outgrows one machine is embarrassingly parallel: closed-loop
//! runs (a seed, a suite scenario, an effort scale, a controller), dataset
//! runs and diagnoses. Each is a [`Task`], a plain dict in Python (so it
//! pickles to a Ray worker), whose result is JSON. [`run_tasks_json`] runs
//! many on this machine's threads (rayon); the Python package's `sweep` hands
//! the same tasks to Ray instead. A task's result does not depend on where or
//! alongside what it runs.

use crate::asv_err;
use crate::controller::{self, Options};
use pyo3::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A scenario given to a task: a file, a dict of its tables, or none (the paper's).
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum ScenarioSource {
    /// A scenario file.
    File(PathBuf),
    /// The tables, as `Scenario.from_dict` takes them.
    Tables(serde_json::Map<String, serde_json::Value>),
}

fn scenario(s: &Option<ScenarioSource>) -> Result<sim::scenario::Scenario, String> {
    match s {
        None => Ok(sim::scenario::Scenario::paper()),
        Some(ScenarioSource::File(p)) => sim::scenario::Scenario::load(p).map_err(|e| e.to_string()),
        Some(ScenarioSource::Tables(t)) => {
            crate::simulate::from_json(&serde_json::Value::Object(t.clone()).to_string())
        }
    }
}

/// One independent piece of a sweep.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "task", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Task {
    /// One closed-loop run, as `asv track` (and one cell of `asv compare`,
    /// `--suite` and `--effort-sweep`): returns the report of `simulate`.
    Run {
        /// The controller's spec file.
        spec: PathBuf,
        /// The scenario (default: the paper's).
        #[serde(default)]
        scenario: Option<ScenarioSource>,
        /// Replaces the scenario's seed.
        #[serde(default)]
        seed: Option<u64>,
        /// Replaces the scenario's duration, s.
        #[serde(default)]
        duration: Option<f64>,
        /// The factor on the input weights W_R (an effort sweep's scale; a
        /// scale other than 1 runs its solver from the solver cache).
        #[serde(default)]
        wr_scale: Option<f64>,
        /// `model` or `table-i` (default: as `asv track` picks).
        #[serde(default)]
        feedforward: Option<String>,
        /// The controller (the arguments of `Controller`).
        #[serde(default)]
        options: Options,
    },
    /// One run of a dataset recipe (`asv dataset`): writes its recording into
    /// `out` and returns its manifest entry.
    Dataset {
        /// The spec of the recording controller.
        spec: PathBuf,
        /// The base scenario (default: the paper's).
        #[serde(default)]
        scenario: Option<ScenarioSource>,
        /// The recipe file (`datasets/paper.toml`; default: the built-in one).
        #[serde(default)]
        config: Option<PathBuf>,
        /// The run's index in the recipe.
        index: usize,
        /// The folder of the recordings.
        out: PathBuf,
    },
    /// One diagnosis (`asv diagnose`): returns its report.
    Diagnose {
        /// The model (a spec file).
        model: PathBuf,
        /// The recording fitted.
        recording: PathBuf,
        /// A held-out recording, scored and not fitted.
        #[serde(default)]
        heldout: Option<PathBuf>,
    },
}

fn spec(path: &Path) -> Result<codegen::Spec, String> {
    let name = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| format!("{name}: {e}"))?;
    codegen::Spec::parse(&src, &name).map_err(|errors| errors.render())
}

/// The diagnosis of `recording` against the model, as `asv diagnose` runs it
/// (the loading and thruster checks of the CLI, then `diagnose::diagnose`):
/// the report (`diagnosis.json`), with the patched model's TOML under
/// `patched_source` when there is something to patch.
pub fn diagnose(model: &Path, recording: &Path, heldout: Option<&Path>) -> Result<serde_json::Value, String> {
    use diagnose::data::Data;
    let m = diagnose::model::VesselModel::load(model).map_err(|e| match e {
        diagnose::model::ModelError::Spec(rendered) => rendered,
        other => other.to_string(),
    })?;
    let load = |p: &Path, role: &'static str| -> Result<Data, String> {
        let rec = sim::recording::Recording::load(p).map_err(|e| e.to_string())?;
        let d = Data::new(&rec, &p.display().to_string(), role).map_err(|e| e.to_string())?;
        d.check_thrusters(&p.display().to_string(), &m).map_err(|e| e.to_string())?;
        Ok(d)
    };
    let train = load(recording, "training")?;
    let held = match heldout {
        Some(p) => Some((load(p, "held-out")?, p.display().to_string())),
        None => None,
    };
    let name = recording.display().to_string();
    let a = diagnose::diagnose(&m, &train, &name, held.as_ref().map(|(d, f)| (d, f.as_str())), &|_: &str| {})
        .map_err(|e| e.to_string())?;
    let mut v = serde_json::to_value(&a.diagnosis).map_err(|e| e.to_string())?;
    if let (Some(src), Some(obj)) = (a.patched_source, v.as_object_mut()) {
        obj.insert("patched_source".into(), serde_json::Value::String(src));
    }
    Ok(v)
}

/// Runs one task; its result as JSON.
pub fn run(task: &Task) -> Result<serde_json::Value, String> {
    match task {
        Task::Run { spec: path, scenario: sc, seed, duration, wr_scale, feedforward, options } => {
            let mut s = spec(path)?;
            if let Some(k) = wr_scale {
                if !(k.is_finite() && *k > 0.0) {
                    return Err(format!("wr_scale must be a positive number, found {k}"));
                }
                s = closed_loop::experiment::scaled_spec(&s, *k);
            }
            let mut sc = scenario(sc)?;
            if let Some(seed) = seed {
                sc.simulation.seed = *seed;
            }
            if let Some(d) = duration {
                sc.simulation.duration = *d;
            }
            let (mut c, kind) = controller::build(&s, options)?;
            let ff = match feedforward {
                Some(n) => crate::simulate::feedforward(n)?,
                None => controller::default_feedforward(kind),
            };
            let opts = closed_loop::RunOptions { feedforward: ff, ..Default::default() };
            let r = closed_loop::run(&s, &sc, c.as_mut(), opts).map_err(|e| e.to_string())?;
            let online = c.finish_learning();
            let mut v = crate::simulate::report_json(&r, &c.name(), online)?;
            v["seed"] = sc.simulation.seed.into();
            v["wr_scale"] = wr_scale.unwrap_or(1.0).into();
            Ok(v)
        }
        Task::Dataset { spec: path, scenario: sc, config, index, out } => {
            let s = spec(path)?;
            let base = scenario(sc)?;
            let cfg = match config {
                None => closed_loop::dataset::DatasetConfig::default(),
                Some(p) => {
                    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
                    closed_loop::dataset::DatasetConfig::parse(&text, &p.display().to_string())
                        .map_err(|e| e.to_string())?
                }
            };
            if *index >= cfg.runs {
                return Err(format!("index {index} is past the recipe's {} runs", cfg.runs));
            }
            let make = || solvers::for_spec(&s, solvers::SolverChoice::Generated, solvers::QpChoice::Spec);
            let (rec, info) =
                closed_loop::dataset::record_run(&s, &base, &cfg, *index, &make).map_err(|e| e.to_string())?;
            std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
            rec.save(&out.join(&info.file)).map_err(|e| e.to_string())?;
            serde_json::to_value(&info).map_err(|e| e.to_string())
        }
        Task::Diagnose { model, recording, heldout } => diagnose(model, recording, heldout.as_deref()),
    }
}

fn parse(json: &str) -> Result<Task, String> {
    serde_json::from_str(json).map_err(|e| format!("a bad task: {e}"))
}

/// Runs the task given as JSON (GIL released); returns the result's JSON.
#[pyfunction]
pub fn run_task_json(py: Python<'_>, task: &str) -> PyResult<String> {
    let t = parse(task).map_err(asv_err)?;
    py.detach(|| run(&t)).map(|v| v.to_string()).map_err(asv_err)
}

/// Runs the tasks given as JSON on this machine's threads (rayon; `threads`
/// of them, default all), GIL released; returns each result's JSON in order.
/// The first error ends the sweep with its message and the task's index.
#[pyfunction]
#[pyo3(signature = (tasks, threads = None))]
pub fn run_tasks_json(py: Python<'_>, tasks: Vec<String>, threads: Option<usize>) -> PyResult<Vec<String>> {
    use rayon::prelude::*;
    let parsed = tasks.iter().map(|t| parse(t)).collect::<Result<Vec<_>, _>>().map_err(asv_err)?;
    let work = || -> Result<Vec<String>, String> {
        parsed
            .par_iter()
            .enumerate()
            .map(|(i, t)| run(t).map(|v| v.to_string()).map_err(|e| format!("task {i}: {e}")))
            .collect()
    };
    py.detach(|| match threads {
        None => work(),
        Some(n) => rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| e.to_string())?.install(work),
    })
    .map_err(asv_err)
}

/// The diagnosis of a recording against a model as JSON (GIL released).
#[pyfunction]
#[pyo3(signature = (model, recording, heldout = None))]
pub fn diagnose_json(py: Python<'_>, model: PathBuf, recording: PathBuf, heldout: Option<PathBuf>) -> PyResult<String> {
    py.detach(|| diagnose(&model, &recording, heldout.as_deref())).map(|v| v.to_string()).map_err(asv_err)
}
