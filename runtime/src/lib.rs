//! `runtime`: SQP real-time iteration for the solvers `codegen` generates.
//!
//! - [`Model`]: the interface a generated model implements (through
//!   [`generated_model!`]): linearise the horizon, condense it, run the Riccati
//!   recursion, with all storage owned by the model;
//! - [`Rti`]: the real-time iteration over a model, with preparation and
//!   feedback phases, statuses, timing and a safe fallback;
//! - [`weights`]: residual weights files (safetensors, PyTorch names), checked
//!   against the model and folded into the generated layout;
//! - [`window`]: the residual's history window, kept from measurements and commands;
//! - [`Mpc`]: the controller as it runs on a vessel: the iteration with its
//!   window and learner link, one home for the order of a control step;
//! - [`hot_swap`]: online learning in deployment mode: weights from a learner
//!   thread and samples to it, with no lock, allocation or free on the control thread;
//! - [`delay`]: input-delay compensation, the state when the next command acts;
//! - [`feedforward`]: the model's equilibrium thrust along a reference trajectory;
//! - [`qp`]: the QP solvers: an active-set method on the Riccati recursion (the
//!   fast path) and Clarabel on the dense condensed QP or the sparse
//!   multiple-shooting QP (the oracle, and the one for soft state bounds).
//!
//! **May depend on:** no crate of this workspace. The runtime is what a vessel
//! embeds, and the solver cache builds it from its sources alone; a generated
//! crate comes in through [`generated_model!`] in the crate that uses both
//! (`tests/tests/architecture.rs` checks the edge).
//!
//! # Example
//!
//! The nominal model's controller (`generated/asv_nominal`, thrust bounds
//! ±6 N) one step from rest, asked to hold a point 5 m ahead: both surge
//! thrusters (`B`'s first row is `[1, 1, 0, 0]`) push forward, within the
//! bounds. [`Rti`] splits the same step into `prepare` (before the measurement)
//! and `feedback`.
//!
//! ```
//! use runtime::Model;
//! runtime::generated_model!(Nominal = asv_nominal);
//!
//! let (n, nx, nu) = (Nominal::N, Nominal::NX, Nominal::NU);
//! let mut mpc = runtime::Mpc::<Nominal>::new(runtime::Settings::default()).unwrap();
//! let x0 = [0.0; 6]; // x, y, psi, u, v, r
//! mpc.initialize(&x0).unwrap();
//!
//! let mut x_ref = vec![0.0; (n + 1) * nx];
//! x_ref.chunks_mut(nx).for_each(|x| x[0] = 5.0);
//! let u_ref = vec![0.0; n * nu];
//! let report = mpc.step(&x_ref, &u_ref, &x0).unwrap();
//! let f = mpc.input().to_vec();
//! mpc.applied(&x0, &f).unwrap();
//!
//! assert_eq!(report.status, runtime::Status::Solved);
//! assert!(f.iter().all(|fi| fi.abs() <= 6.0 + 1e-9), "{f:?}");
//! assert!(f[0] > 1.0 && f[1] > 1.0, "surge thrust forward: {f:?}");
//! ```
#![deny(missing_docs)]

pub mod converged;
pub mod delay;
pub mod feedforward;
pub mod hot_swap;
pub mod model;
pub mod mpc;
pub mod qp;
pub mod rti;
pub mod weights;
pub mod window;

pub use delay::{ActuatorError, ActuatorPredictor, DelayCompensator, DELAY_PARAMETER, LAG_PARAMETER};
pub use feedforward::{model_feedforward, FeedforwardError};
pub use hot_swap::{LearnerLink, LinkCounters};
pub use model::{CondensedQp, CostHessian, Horizon, Model, SoftStateBounds, WeightsLenError};
pub use mpc::Mpc;
pub use qp::active_set::ActiveSetSettings;
pub use qp::clarabel::{ClarabelForm, ClarabelSettings};
pub use qp::QpStatus;
pub use rti::{wrap_angle, InputError, QpBackend, Rti, Settings, SetupError, Status, StepReport};
pub use weights::{ResidualLayout, WeightsError, WeightsFile};
pub use window::HistoryWindow;
