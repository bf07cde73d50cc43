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
//! ```ignore
//! runtime::generated_model!(pub Paper = asv_nominal);
//! let mut mpc = runtime::Rti::<Paper>::new(runtime::Settings::default())?;
//! mpc.initialize(&x0)?;
//! loop {
//!     mpc.set_reference(&x_ref, &u_ref)?;
//!     mpc.prepare();                  // before the measurement
//!     let report = mpc.feedback(&x_hat);
//!     apply(mpc.input());
//! }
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
