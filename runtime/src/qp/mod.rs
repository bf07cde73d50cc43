//! QP solvers for the real-time iteration.
//!
//! Both solve the same problem, the condensed QP of [`crate::CondensedQp`]:
//! - [`active_set`]: a primal-dual active-set method whose subproblems are
//!   solved by the generated Riccati recursion, `O(N (NX + NU)^3)` each, with
//!   no dense `NV x NV` matrix; warm-started from the previous active set. The
//!   fast path; input bounds only.
//! - [`clarabel`]: Clarabel's interior-point method on the dense condensed QP,
//!   set up once and updated in place; handles soft state bounds. The oracle.

pub mod active_set;
pub mod clarabel;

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
