//! The controllers `asv` can run: a generated solver compiled into this binary
//! (chosen by the spec's hash), or the generic solver for any spec. The
//! controllers themselves live in `closed_loop`; this is the choice among them,
//! which needs the generated crates compiled in here.

use closed_loop::{Controller, Generated, GenericController};
use runtime::{Model, QpBackend, Settings};

runtime::generated_model!(pub Paper = asv, residual);
runtime::generated_model!(pub Nominal = asv_nominal);
runtime::generated_model!(pub Coupled = asv_coupled, residual);

/// Which solver to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SolverChoice {
    /// The generated solver compiled into `asv` for this spec (by its hash).
    Generated,
    /// The generic solver (any spec, much slower).
    Generic,
}

/// The QP solver of a generated controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum QpChoice {
    /// The spec's `solver.qp`.
    Spec,
    /// The active-set method on the Riccati recursion.
    ActiveSet,
    /// Clarabel on the dense condensed QP.
    Clarabel,
}

fn generated<M: Model + 'static>(qp: QpChoice, name: &str) -> Result<Box<dyn Controller>, String> {
    let mut settings = Settings::for_model::<M>();
    match qp {
        QpChoice::Spec => {}
        QpChoice::ActiveSet => settings.qp = QpBackend::ActiveSet,
        QpChoice::Clarabel => settings.qp = QpBackend::Clarabel,
    }
    let label = format!("generated {name} ({:?} QP)", settings.qp);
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
pub fn with_generated<W: WithModel>(spec: &codegen::Spec, what: W) -> Result<W::Output, String> {
    match spec.semantic_hash {
        h if h == asv::SPEC_HASH => Ok(what.build::<Paper>("asv")),
        h if h == asv_nominal::SPEC_HASH => Ok(what.build::<Nominal>("asv_nominal")),
        h if h == asv_coupled::SPEC_HASH => Ok(what.build::<Coupled>("asv_coupled")),
        _ => Err(format!(
            "no generated solver for this spec is compiled into asv (spec hash {:#018x}); generate it with \
             `cargo run -p codegen -- <spec>`, add it to cli/Cargo.toml and rebuild, or run with --solver generic",
            spec.semantic_hash
        )),
    }
}

/// The controller for `spec`: the compiled-in generated solver whose spec hash
/// matches, or the generic solver.
pub fn for_spec(spec: &codegen::Spec, solver: SolverChoice, qp: QpChoice) -> Result<Box<dyn Controller>, String> {
    if solver == SolverChoice::Generic {
        return Ok(Box::new(GenericController::new(spec)?));
    }
    struct Build(QpChoice);
    impl WithModel for Build {
        type Output = Result<Box<dyn Controller>, String>;
        fn build<M: Model + 'static>(self, name: &'static str) -> Self::Output {
            generated::<M>(self.0, name)
        }
    }
    with_generated(spec, Build(qp))?
}
