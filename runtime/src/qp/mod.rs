//! QP solvers for the real-time iteration.
//!
//! All solve the same problem, the Gauss-Newton QP of eq. 11 (the condensed QP
//! of [`crate::CondensedQp`], or its multiple-shooting form):
//! - [`active_set`]: a primal-dual active-set method whose subproblems are
//!   solved by the generated Riccati recursion, `O(N (NX + NU)^3)` each, with
//!   no dense `NV x NV` matrix; warm-started from the previous active set. The
//!   fast path; input bounds only.
//! - [`clarabel`]: Clarabel's interior-point method on the dense condensed QP,
//!   set up once and updated in place; handles soft state bounds. The oracle.
//! - [`sparse`]: Clarabel on the sparse multiple-shooting QP (states as
//!   variables, the dynamics as equality constraints, a banded KKT system):
//!   the same soft state bounds at a cost linear in the horizon.

pub mod active_set;
pub mod clarabel;
pub mod sparse;

/// How a QP solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to tolerance.
    Solved,
    /// Stopped at the iteration limit.
    MaxIterations,
    /// The QP is infeasible (cannot happen with input bounds only).
    Infeasible,
    /// A factorisation failed or the solver reported a numerical problem.
    NumericalError,
}
