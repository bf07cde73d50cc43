//! The controllers `asv` can run: the choice among the compiled-in generated
//! solvers, the solver cache and the generic solver lives in the `solvers`
//! crate, which the Python package shares.

pub use solvers::*;
