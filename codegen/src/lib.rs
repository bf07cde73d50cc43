//! `codegen`: from an `asv.toml` spec to a specialised, allocation-free Rust crate.
//!
//! The pipeline reads as stages, each a module with one job:
//!
//! 1. [`spec`]: TOML to serde mirror structs to a validated [`Spec`], with every
//!    problem reported at its file, line and column;
//! 2. [`model`]: the vessel's equations as a hash-consed [`graph`] of scalar
//!    operations (common subexpressions shared, constants folded), symbolically
//!    differentiated into the continuous-time Jacobians;
//! 3. [`emit`]: the graph and the spec to the files of the generated crate: tera
//!    templates for the skeleton, quote and prettyplease for code;
//! 4. [`output`]: writing those files, touching only the ones that changed, or
//!    checking that a checked-in crate is up to date.
//!
//! [`expr`] is the expression language of `[[vehicle.force]]` terms and
//! [`diagnostics`] the error rendering. Generation ([`generate`]) is a pure
//! function from spec text to files.
//!
//! **May depend on:** no crate of this workspace (the generated crates, the
//! generic solver, the diagnosis and the learner build on it, so it builds on
//! none of them; `tests/tests/architecture.rs` checks the edge).
//!
//! # Example
//!
//! A spec as text to the files of its crate: the constants carry the horizon
//! and the spec's semantic hash.
//!
//! ```
//! let src = r#"
//! [solver]
//! name = "demo"
//! horizon = 10
//! dt = 0.1
//!
//! [vehicle]
//! mass = [18.0, 36.0, 2.25]
//! damping = [4.0, 5.33, 0.90]
//!
//! [vehicle.thrusters]
//! a = 0.45
//! b = 0.90
//!
//! [cost]
//! state = [20.0, 20.0, 5.0, 40.0, 40.0, 20.0]
//! input = [1.0, 1.0, 1.0, 1.0]
//! terminal = [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]
//!
//! [bounds.input]
//! lower = [-6.0, -6.0, -6.0, -6.0]
//! upper = [6.0, 6.0, 6.0, 6.0]
//! "#;
//! let (spec, files) = codegen::generate(src, "demo.toml").unwrap();
//! assert_eq!((spec.name.as_str(), spec.horizon, spec.nu()), ("demo", 10, 4));
//! let consts = files.iter().find(|f| f.path.ends_with("src/consts.rs")).unwrap();
//! assert!(consts.contents.contains("pub const N: usize = 10;"));
//! assert!(consts.contents.contains(&format!("{:#018x}", spec.semantic_hash)));
//! assert!(files.iter().any(|f| f.path.ends_with("Cargo.toml")));
//! ```
#![deny(missing_docs)]

pub mod diagnostics;
pub mod emit;
pub mod expr;
pub mod graph;
pub mod model;
pub mod numerics;
pub mod output;
pub mod physics;
pub mod spec;

pub use emit::{GenerateError, GeneratedFile};
pub use spec::Spec;

use diagnostics::SourceErrors;

/// Everything that can stop a generation.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The spec has errors; render them for the user.
    #[error("{0}")]
    Spec(#[from] SourceErrors),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The generator itself failed (a bug, not a spec problem).
    #[error("internal generator error: {0}")]
    Generate(#[from] GenerateError),
}

impl Error {
    /// Whether the user can fix this by changing their input (exit code 2), as
    /// opposed to a generator failure (exit code 1).
    pub fn is_user_error(&self) -> bool {
        matches!(self, Error::Spec(_) | Error::Io { .. })
    }
}

/// Parses, validates and generates from spec text; `file` names it in errors
/// and in the generated headers.
pub fn generate(src: &str, file: &str) -> Result<(Spec, Vec<GeneratedFile>), Error> {
    let spec = Spec::parse(src, file)?;
    let files = emit::generate(&spec)?;
    Ok((spec, files))
}

/// Reads a spec file and generates from it.
pub fn generate_file(path: &std::path::Path) -> Result<(Spec, Vec<GeneratedFile>), Error> {
    let src = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
    generate(&src, &path.display().to_string())
}
