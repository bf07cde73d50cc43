//! Scenarios, the closed loop of `asv track` (`closed_loop::run`) and a
//! stepwise simulator for the Gymnasium-style environment.

use crate::arrays;
use crate::controller::{default_feedforward, Controller};
use crate::{asv_err, OnThisThread};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;

/// A simulation scenario (the TOML of `scenarios/paper.toml`), validated as
/// `asv track` validates it.
#[pyclass(module = "asv_nmpc")]
#[derive(Clone)]
pub struct Scenario {
    pub(crate) scenario: sim::scenario::Scenario,
    pub(crate) name: String,
}

/// A scenario from TOML text (`file` names it in errors).
pub fn parse(text: &str, file: &str) -> Result<sim::scenario::Scenario, String> {
    sim::scenario::Scenario::parse(text, file).map_err(|e| e.to_string())
}

/// A scenario from the JSON of a dict of its TOML tables.
pub fn from_json(json: &str) -> Result<sim::scenario::Scenario, String> {
    let value: serde_json::Value = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let text = toml::to_string(&value).map_err(|e| format!("the scenario dict is not a TOML document: {e}"))?;
    parse(&text, "<scenario dict>")
}

#[pymethods]
impl Scenario {
    /// The paper's scenario (`scenarios/paper.toml`'s defaults).
    #[staticmethod]
    fn paper() -> Scenario {
        Scenario { scenario: sim::scenario::Scenario::paper(), name: "the paper's scenario".into() }
    }

    /// Reads a scenario file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Scenario> {
        let s = sim::scenario::Scenario::load(&path).map_err(asv_err)?;
        Ok(Scenario { scenario: s, name: path.display().to_string() })
    }

    /// A scenario from TOML text.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Scenario> {
        Ok(Scenario { scenario: parse(text, "<scenario text>").map_err(asv_err)?, name: "<scenario text>".into() })
    }

    /// A scenario from a dict of its tables (`{"simulation": {"duration": 5.0}, ...}`;
    /// missing keys take their defaults, unknown keys are errors).
    #[staticmethod]
    fn from_dict(d: &Bound<'_, PyAny>) -> PyResult<Scenario> {
        let json: String = d.py().import("json")?.call_method1("dumps", (d,))?.extract()?;
        Ok(Scenario { scenario: from_json(&json).map_err(asv_err)?, name: "<scenario dict>".into() })
    }

    /// The disturbances' seed.
    #[getter]
    fn get_seed(&self) -> u64 {
        self.scenario.simulation.seed
    }

    #[setter]
    fn set_seed(&mut self, seed: u64) {
        self.scenario.simulation.seed = seed;
    }

    /// Simulated seconds.
    #[getter]
    fn get_duration(&self) -> f64 {
        self.scenario.simulation.duration
    }

    #[setter]
    fn set_duration(&mut self, d: f64) -> PyResult<()> {
        check_duration(d)?;
        self.scenario.simulation.duration = d;
        Ok(())
    }

    /// The simulation period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.scenario.simulation.dt
    }

    /// Thrusters of the simulated vessel.
    #[getter]
    fn nu(&self) -> usize {
        self.scenario.vessel.nu()
    }

    /// Seconds after which the errors count.
    #[getter]
    fn convergence_time(&self) -> f64 {
        self.scenario.simulation.convergence_time
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, seed={}, duration={})",
            self.name, self.scenario.simulation.seed, self.scenario.simulation.duration
        )
    }
}

fn check_duration(d: f64) -> PyResult<()> {
    if d > 0.0 && d <= sim::scenario::MAX_DURATION {
        Ok(())
    } else {
        Err(PyValueError::new_err("duration must be a positive number of seconds, at most 86400 (one day)"))
    }
}

/// Parses a feedforward name.
pub fn feedforward(name: &str) -> Result<closed_loop::Feedforward, String> {
    match name {
        "model" => Ok(closed_loop::Feedforward::Model),
        "table-i" => Ok(closed_loop::Feedforward::TableI),
        other => Err(format!("unknown feedforward `{other}`; expected `model` or `table-i`")),
    }
}

/// What `asv track` reports of a run, as JSON (the arrays go separately).
pub fn report_json(
    run: &closed_loop::Run,
    name: &str,
    online: Option<closed_loop::online::OnlineReport>,
) -> Result<serde_json::Value, String> {
    Ok(serde_json::json!({
        "controller": name,
        "metrics": serde_json::to_value(&run.metrics).map_err(|e| e.to_string())?,
        "fallbacks": run.fallbacks,
        "step_time_median_us": run.step_time_median_us,
        "step_time_p99_us": run.step_time_p99_us,
        "step_time_max_us": run.step_time_max_us,
        "deadline_misses": run.deadline_misses,
        "online": online.map(|o| serde_json::to_value(&o)).transpose().map_err(|e| e.to_string())?,
    }))
}

/// `asv track`'s closed loop: `closed_loop::run` of `controller` on the
/// scenario (seed and duration replaced when given), with the feedforward
/// `asv track` picks for the controller unless one is named. Returns the
/// report's JSON and the arrays `t`, `states`, `reference`, `commands`,
/// `measured`. The GIL is released while it runs.
#[pyfunction]
#[pyo3(signature = (scenario, controller, seed = None, duration = None, feedforward = None))]
#[allow(clippy::type_complexity)]
pub fn simulate_json<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    controller: &mut Controller,
    seed: Option<u64>,
    duration: Option<f64>,
    feedforward: Option<&str>,
) -> PyResult<(String, Vec<Bound<'py, PyAny>>)> {
    let mut sc = scenario.scenario.clone();
    if let Some(s) = seed {
        sc.simulation.seed = s;
    }
    if let Some(d) = duration {
        check_duration(d)?;
        sc.simulation.duration = d;
    }
    let ff = match feedforward {
        Some(n) => self::feedforward(n).map_err(PyValueError::new_err)?,
        None => default_feedforward(controller.kind),
    };
    let spec = &controller.spec;
    let inner = OnThisThread(&mut controller.inner);
    let result = py.detach(move || {
        let inner = inner;
        let ctl = inner.0;
        let options = closed_loop::RunOptions { feedforward: ff, ..Default::default() };
        let run = closed_loop::run(spec, &sc, ctl.as_mut(), options).map_err(|e| e.to_string())?;
        let online = ctl.finish_learning();
        let report = report_json(&run, &ctl.name(), online)?;
        Ok::<_, String>((run, report))
    });
    let (run, report) = result.map_err(asv_err)?;
    let nx = codegen::model::NX;
    let flat = |rows: &[[f64; 6]]| rows.iter().flatten().copied().collect::<Vec<f64>>();
    let measured: Vec<f64> = run.recording.samples.iter().flat_map(|s| s.q).collect();
    let arrays = vec![
        arrays::to_vector(py, run.t.clone()).into_any(),
        arrays::to_matrix(py, flat(&run.states), nx)?.into_any(),
        arrays::to_matrix(py, flat(&run.reference), nx)?.into_any(),
        arrays::to_matrix(py, run.commands.clone(), run.nu)?.into_any(),
        arrays::to_matrix(py, measured, nx)?.into_any(),
    ];
    Ok((report.to_string(), arrays))
}

/// The horizon's references at time `t` along the scenario's path, as
/// `closed_loop::run` gives them without a crab angle: the states of the
/// sinusoid at `t, t + dt, ..., t + N dt` (N+1, 6) and the Table I
/// feedforward (N, nu).
#[pyfunction]
pub fn reference_window<'py>(
    py: Python<'py>,
    spec: &crate::spec::Spec,
    scenario: &Scenario,
    t: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let spec = &spec.spec;
    if !t.is_finite() || t < 0.0 {
        return Err(PyValueError::new_err("t must be a time in seconds >= 0"));
    }
    let (n, dt, nu) = (spec.horizon, spec.dt, spec.nu());
    let path = sim::reference::Sinusoid::new(scenario.scenario.reference.clone(), t + (n + 2) as f64 * dt);
    let mut x = Vec::with_capacity((n + 1) * 6);
    for k in 0..=n {
        x.extend_from_slice(&path.state(t + k as f64 * dt));
    }
    let mut u = Vec::with_capacity(n * nu);
    for k in 0..n {
        u.extend(closed_loop::feedforward(spec, &path, t + k as f64 * dt));
    }
    Ok((arrays::to_matrix(py, x, 6)?.into_any(), arrays::to_matrix(py, u, nu)?.into_any()))
}

/// The simulator of a scenario, one period at a time, along the scenario's
/// path from its start offset (the environment's engine).
#[pyclass(module = "asv_nmpc")]
pub struct Simulator {
    world: sim::scenario::Simulator,
    path: sim::reference::Sinusoid,
    nu: usize,
    dt: f64,
    duration: f64,
}

#[pymethods]
impl Simulator {
    /// Starts the scenario's vessel at its start offset from the path
    /// (`seed` replaces the scenario's).
    #[new]
    #[pyo3(signature = (scenario, seed = None))]
    fn new(scenario: &Scenario, seed: Option<u64>) -> Simulator {
        let mut sc = scenario.scenario.clone();
        if let Some(s) = seed {
            sc.simulation.seed = s;
        }
        let duration = sc.simulation.duration;
        let path = sim::reference::Sinusoid::new(sc.reference.clone(), duration + 100.0 * sc.simulation.dt);
        let q0 = sim::scenario::Simulator::start(&sc, path.state(0.0));
        let world = sim::scenario::Simulator::new(&sc, q0);
        Simulator { world, path, nu: sc.vessel.nu(), dt: sc.simulation.dt, duration }
    }

    /// Simulated time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.world.time()
    }

    /// The scenario's duration, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.duration
    }

    /// The period of one `step`, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    /// Thrusters.
    #[getter]
    fn nu(&self) -> usize {
        self.nu
    }

    /// The true state `[x, y, psi, u, v, r]`.
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.world.state())
    }

    /// The measured state (with the scenario's sensor noise, when enabled).
    fn measure<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.world.measure())
    }

    /// The path's reference state at time `t`.
    fn reference<'py>(&self, py: Python<'py>, t: f64) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.path.state(t))
    }

    /// Applies the thrust `f` (nu numbers, N) for one period.
    fn step(&mut self, f: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let f = arrays::vector(&f, "action", self.nu)?;
        self.world.step(f);
        Ok(())
    }
}
