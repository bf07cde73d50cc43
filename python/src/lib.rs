//! `asv_nmpc`: the controller, the simulator, recordings, diagnosis, training
//! pairs and residual weights from Python and NumPy.
//!
//! Every function here calls the library functions the `asv` command calls
//! (`closed_loop`, `solvers`, `sim`, `learn`, `diagnose`, `runtime`); nothing
//! is computed twice. Errors are Python exceptions carrying the library's
//! message: [`AsvError`] for what the libraries refuse (a bad spec names the
//! file, line and key), `ValueError` for arrays of the wrong shape or with
//! non-finite values, `TypeError` (NumPy's) for the wrong dtype.
//!
//! Long work (a simulation, a sweep, a diagnosis, building a solver) runs with
//! the GIL released.
//!
//! **May depend on:** every library crate `cli` uses for the same work
//! (`closed_loop`, `codegen`, `diagnose`, `learn`, `runtime`, `sim`,
//! `solver_cache`, `solvers`), and nothing depends on it
//! (`tests/tests/architecture.rs` checks the edges).
//!
//! # Example
//!
//! No Rust doctest here (`doctest = false` in `Cargo.toml`, on purpose): the
//! crate is an extension module that does not link libpython (the interpreter
//! that imports it provides the symbols), so a doctest binary fails to link,
//! with pyo3's `Py*` symbols undefined. The examples are Python's, run by
//! pytest (`python/tests`) against the built wheel; a closed loop of the
//! nominal controller, as `python/tests/test_controller.py` runs it:
//!
//! ```python
//! import asv_nmpc as a
//!
//! spec = a.Spec.load("specs/nominal.toml")
//! scenario = a.Scenario.from_dict({"simulation": {"duration": 2.0, "convergence_time": 1.0}})
//! run = a.simulate(scenario, a.Controller(spec, "nominal"), seed=4)
//! assert run["fallbacks"] == 0 and run["metrics"]["samples"] > 0
//! ```

#![deny(missing_docs)]

mod arrays;
mod controller;
mod data;
mod simulate;
mod spec;
mod tasks;

use pyo3::prelude::*;

pyo3::create_exception!(
    asv_nmpc,
    AsvError,
    pyo3::exceptions::PyException,
    "What the asv libraries refused, with their message (a spec error names the file, line and key)."
);

/// An [`AsvError`] carrying `e`'s message.
pub(crate) fn asv_err(e: impl std::fmt::Display) -> PyErr {
    AsvError::new_err(e.to_string())
}

/// A value the caller moves into [`Python::detach`] although it is not `Send`.
///
/// `detach` runs its closure synchronously on the calling thread (it only
/// releases the GIL around it), so the value never leaves the thread that owns
/// it; the `unsendable` classes holding such values are never touched from
/// another thread either (pyo3 checks).
pub(crate) struct OnThisThread<T>(pub T);

// SAFETY: see the type's documentation: the wrapped value is only used inside
// `Python::detach`'s closure, which runs on the thread that owns the value.
unsafe impl<T> Send for OnThisThread<T> {}

/// The compiled module, `asv_nmpc._native` (the package `asv_nmpc` wraps it).
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("AsvError", m.py().get_type::<AsvError>())?;
    m.add("NX", codegen::model::NX)?;
    m.add_class::<spec::Spec>()?;
    m.add_class::<controller::Controller>()?;
    m.add_class::<simulate::Scenario>()?;
    m.add_class::<simulate::Simulator>()?;
    m.add_function(wrap_pyfunction!(simulate::simulate_json, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::reference_window, m)?)?;
    m.add_function(wrap_pyfunction!(data::read_recording, m)?)?;
    m.add_function(wrap_pyfunction!(data::write_recording, m)?)?;
    m.add_function(wrap_pyfunction!(data::training_pairs, m)?)?;
    m.add_function(wrap_pyfunction!(data::save_weights_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(data::load_weights_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(tasks::diagnose_json, m)?)?;
    m.add_function(wrap_pyfunction!(tasks::run_task_json, m)?)?;
    m.add_function(wrap_pyfunction!(tasks::run_tasks_json, m)?)?;
    Ok(())
}
