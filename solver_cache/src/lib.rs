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

#![deny(missing_docs)]

mod build;
mod loaded;

pub use build::{Built, Cache, CacheError};
pub use loaded::{CallError, Library, LoadError, LoadedSolver, Qp, Refusal, Sizes};
