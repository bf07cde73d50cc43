//! The controllers `asv` and the Python package can run: a generated solver
//! compiled in (chosen by the spec's semantic hash), a generated solver built
//! for any other spec into the solver cache and loaded (`solver_cache`), or the
//! generic solver. The controllers themselves live in `closed_loop`; this is the
//! choice among them, which needs the generated crates compiled in here.
//!
//! **May depend on:** `closed_loop`, `solver_cache`, `codegen`, `runtime` and the
//! compiled-in generated crates (`asv`, `asv_nominal`, `asv_coupled`); only `cli`
//! and the Python package depend on it (`tests/tests/architecture.rs` checks the
//! edges).
//!
//! # Example
//!
//! The choice for two specs, with no library built: `specs/nominal.toml`, with a
//! comment added, is still `asv_nominal`'s spec by its semantic hash and gets the
//! compiled-in solver; the same spec with another damping is not compiled in
//! (asking for it as [`SolverChoice::Generated`] would build it into the solver
//! cache, a minute), and the generic solver takes any spec.
//!
//! ```
//! use solvers::{for_spec, is_compiled_in, QpChoice, SolverChoice};
//!
//! let nominal = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../specs/nominal.toml"));
//! let spec = codegen::Spec::parse(&format!("# a comment\n{nominal}"), "nominal.toml").unwrap();
//! assert_eq!(spec.semantic_hash, asv_nominal::SPEC_HASH);
//! assert!(is_compiled_in(&spec));
//! let controller = for_spec(&spec, SolverChoice::Generated, QpChoice::Spec).unwrap();
//! assert_eq!(controller.name(), "generated asv_nominal (ActiveSet QP)");
//!
//! let other = nominal.replace("damping = [4.0,", "damping = [4.5,");
//! let other = codegen::Spec::parse(&other, "other.toml").unwrap();
//! assert!(!is_compiled_in(&other));
//! let controller = for_spec(&other, SolverChoice::Generic, QpChoice::Spec).unwrap();
//! assert_eq!(controller.name(), "generic solver (asv_nominal, Clarabel)");
//! ```

#![deny(missing_docs)]

use closed_loop::{Controller, Error, Generated, GenericController};
use runtime::{ClarabelForm, Model, QpBackend, Settings};

runtime::generated_model!(
    /// The paper's spec (`asv.toml`), with the MLP residual.
    pub Paper = asv, residual
);
runtime::generated_model!(
    /// The nominal spec (`specs/nominal.toml`).
    pub Nominal = asv_nominal
);
runtime::generated_model!(
    /// The coupled spec (`specs/coupled.toml`), with the MLP residual.
    pub Coupled = asv_coupled, residual
);

/// Which solver to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum SolverChoice {
    /// The generated solver for this spec: compiled into `asv` (by its hash),
    /// else generated and built into the solver cache on first use, and loaded.
    Generated,
    /// The generated solver from the solver cache, even when one is compiled in
    /// (to compare the two).
    Cached,
    /// The generic solver (any spec, much slower).
    Generic,
}

/// The QP solver of a generated controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum QpChoice {
    /// The spec's `solver.qp`.
    Spec,
    /// The active-set method on the Riccati recursion.
    ActiveSet,
    /// Clarabel, on the form that measured faster for the horizon
    /// (`runtime::ClarabelForm::Auto`: sparse from N = 20 on).
    Clarabel,
    /// Clarabel on the dense condensed QP.
    ClarabelDense,
    /// Clarabel on the sparse multiple-shooting QP.
    ClarabelSparse,
}

impl QpChoice {
    /// Sets the QP backend (and Clarabel's form) of `settings`.
    pub fn apply(self, settings: &mut Settings) {
        match self {
            QpChoice::Spec => {}
            QpChoice::ActiveSet => settings.qp = QpBackend::ActiveSet,
            QpChoice::Clarabel => settings.qp = QpBackend::Clarabel,
            QpChoice::ClarabelDense => {
                settings.qp = QpBackend::Clarabel;
                settings.clarabel.form = ClarabelForm::Dense;
            }
            QpChoice::ClarabelSparse => {
                settings.qp = QpBackend::Clarabel;
                settings.clarabel.form = ClarabelForm::Sparse;
            }
        }
    }
}

/// A generated controller's label: the crate, the QP and Clarabel's form.
pub fn label<M: Model>(name: &str, settings: &Settings) -> String {
    match settings.qp {
        QpBackend::ActiveSet => format!("generated {name} (ActiveSet QP)"),
        QpBackend::Clarabel => {
            format!("generated {name} (Clarabel QP, {} form)", settings.clarabel.form.resolve(M::N).name())
        }
    }
}

fn generated<M: Model + 'static>(qp: QpChoice, name: &str) -> Result<Box<dyn Controller>, Error> {
    let mut settings = Settings::for_model::<M>();
    qp.apply(&mut settings);
    let label = label::<M>(name, &settings);
    Ok(Box::new(Generated::<M>::new(settings, label)?))
}

/// What to build from a compiled-in generated model: [`with_generated`] calls
/// `build` with the model whose spec matches.
pub trait WithModel {
    /// What is built.
    type Output;
    /// Builds it from model `M` (`name`: the generated crate).
    fn build<M: Model + 'static>(self, name: &'static str) -> Self::Output;
}

/// The one table of the generated crates compiled into `asv`, keyed by the
/// semantic spec hash (comments and formatting do not matter).
pub fn with_generated<W: WithModel>(spec: &codegen::Spec, what: W) -> Result<W::Output, NotCompiledIn> {
    match spec.semantic_hash {
        h if h == asv::SPEC_HASH => Ok(what.build::<Paper>("asv")),
        h if h == asv_nominal::SPEC_HASH => Ok(what.build::<Nominal>("asv_nominal")),
        h if h == asv_coupled::SPEC_HASH => Ok(what.build::<Coupled>("asv_coupled")),
        hash => Err(NotCompiledIn { hash }),
    }
}

/// No generated solver for a spec is compiled into `asv`.
#[derive(Debug, thiserror::Error)]
#[error("no generated solver for this spec is compiled into asv (spec hash {hash:#018x})")]
pub struct NotCompiledIn {
    /// The spec's semantic hash.
    pub hash: u64,
}

/// Whether a generated crate for `spec` is compiled into `asv`.
pub fn is_compiled_in(spec: &codegen::Spec) -> bool {
    struct Yes;
    impl WithModel for Yes {
        type Output = ();
        fn build<M: Model + 'static>(self, _name: &'static str) {}
    }
    with_generated(spec, Yes).is_ok()
}

/// The controller for `spec`: the compiled-in generated solver whose spec hash
/// matches, else the one from the solver cache; or the generic solver.
pub fn for_spec(spec: &codegen::Spec, solver: SolverChoice, qp: QpChoice) -> Result<Box<dyn Controller>, Error> {
    struct Build(QpChoice);
    impl WithModel for Build {
        type Output = Result<Box<dyn Controller>, Error>;
        fn build<M: Model + 'static>(self, name: &'static str) -> Self::Output {
            generated::<M>(self.0, name)
        }
    }
    match solver {
        SolverChoice::Generic => Ok(Box::new(GenericController::new(spec)?)),
        SolverChoice::Generated if is_compiled_in(spec) => {
            with_generated(spec, Build(qp)).map_err(|e| Error::Mismatch(e.to_string()))?
        }
        SolverChoice::Generated | SolverChoice::Cached => {
            let loaded = loaded_qp(qp)?;
            let library = cached_library(spec)?;
            let label = format!("generated {} (cached library, {qp:?} QP)", spec.name);
            Ok(Box::new(closed_loop::Loaded::new(&library, spec, loaded, label)?))
        }
    }
}

/// The loaded solver's QP of a QP choice (the C ABI's `<name>_new` codes
/// select Clarabel's form too, so every choice has one; the `Result` is kept
/// for choices a library may not offer).
pub fn loaded_qp(qp: QpChoice) -> Result<solver_cache::Qp, Error> {
    Ok(match qp {
        QpChoice::Spec => solver_cache::Qp::Spec,
        QpChoice::ActiveSet => solver_cache::Qp::ActiveSet,
        QpChoice::Clarabel => solver_cache::Qp::Clarabel,
        QpChoice::ClarabelDense => solver_cache::Qp::ClarabelDense,
        QpChoice::ClarabelSparse => solver_cache::Qp::ClarabelSparse,
    })
}

/// The solver cache's library for `spec`, built on first use and opened once
/// per process (every controller of a run shares it).
pub fn cached_library(spec: &codegen::Spec) -> Result<solver_cache::Library, Error> {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static OPEN: OnceLock<Mutex<HashMap<u64, solver_cache::Library>>> = OnceLock::new();
    let mut open = OPEN.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
    if let Some(lib) = open.get(&spec.semantic_hash) {
        return Ok(lib.clone());
    }
    let cache = solver_cache::Cache::at(solver_cache::Cache::default_root());
    let built = cache.build(spec, |dir| {
        eprintln!(
            "asv: no generated solver for spec `{}` (hash {:#018x}) is compiled in or cached; generating and \
                 building one into {} (later runs reuse it)",
            spec.name,
            spec.semantic_hash,
            dir.display()
        )
    })?;
    if let Some(t) = built.build_time {
        eprintln!(
            "asv: generated and built `{}` in {:.1} s ({}; log {})",
            spec.name,
            t.as_secs_f64(),
            built.library.display(),
            built.log.display()
        );
    }
    let lib = solver_cache::Library::open(&built)?;
    open.insert(spec.semantic_hash, lib.clone());
    Ok(lib)
}
