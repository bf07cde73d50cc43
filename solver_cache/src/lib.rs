//! Any spec at generated speed, with no manual steps.
//!
//! `asv` has a few generated solvers compiled in. For any other spec this
//! crate does what acados does with C: it generates the spec's model crate and
//! its C ABI crate (`codegen --c-api`) into a cache folder keyed by the
//! semantic spec hash, builds the C ABI crate with cargo into a shared library,
//! and loads it ([`Library`], [`LoadedSolver`]).
//!
//! Why a shared library behind a C ABI, and not a Rust `dylib` or a
//! `runtime::Model`-style trait object: the runtime's `Model` trait fixes
//! every size at compile time (associated constants), so a model known only at
//! run time cannot implement it; and Rust has no stable ABI, so a Rust `dylib`
//! must be built by the very same compiler with the very same dependency
//! versions as `asv`, or it is undefined behaviour to load. A C ABI has neither
//! problem: the library carries its own copy of the runtime, the boundary is
//! plain pointers and numbers, and the library checks its own spec hash and
//! interface version when it is opened. The whole control step runs inside the
//! library, so the boundary is crossed a few times per step, not per kernel,
//! and the step runs at the compiled-in crate's speed. The same library is what
//! a C or C++ controller links.
//!
//! A cache entry is `<root>/<name>-<hash>/`: the cargo workspace (`model/`,
//! `capi/`), `build.log` of the last build, the built library, and a stamp of
//! everything the library was built from (generated sources and the runtime's
//! sources). A later run whose stamp matches loads the library without
//! running cargo; any change rebuilds, incrementally, in a target folder that
//! all entries share (so the runtime's dependencies are compiled once).
//!
//! **May depend on:** `codegen` only: it generates crates and loads libraries,
//! and links no solver (not `runtime`, whose sources it builds from, nor a
//! generated crate; `tests/tests/architecture.rs` checks the edge).
//!
//! # Example
//!
//! Where a spec's library lives, without building it (a build takes a minute):
//! the entry is named by the semantic hash, so a spec that differs only in
//! comments and number spelling (`4` for `4.0`) shares it, and one with another
//! damping value does not.
//!
//! ```
//! let spec = |damping: &str, comment: &str| {
//!     let src = format!(
//!         r#"{comment}
//! [solver]
//! name = "demo"
//! horizon = 10
//! dt = 0.1
//!
//! [vehicle]
//! damping = [{damping}]
//! mass = [18.0, 36.0, 2.25]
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
//! "#
//!     );
//!     codegen::Spec::parse(&src, "demo.toml").unwrap()
//! };
//! let root = std::env::temp_dir().join("asv-doc-cache");
//! let cache = solver_cache::Cache::at(&root);
//!
//! let paper = spec("4.0, 5.33, 0.90", "");
//! let entry = cache.entry(&paper);
//! assert_eq!(entry, root.join(format!("demo-{:016x}", paper.semantic_hash)));
//! assert_eq!(cache.entry(&spec("4, 5.33, 0.9", "# the same model")), entry);
//! assert_ne!(cache.entry(&spec("4.5, 5.33, 0.90", "")), entry);
//! ```

#![deny(missing_docs)]

mod build;
mod loaded;

pub use build::{Built, Cache, CacheError};
pub use loaded::{CallError, Library, LoadError, LoadedSolver, Qp, Refusal, Sizes};
