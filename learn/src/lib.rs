//! `learn`: the residual network of section IV-A, trained offline (section IV-B).
//!
//! - [`dataset`]: training pairs from recordings, the window of eq. 17 and the
//!   residual acceleration of eq. 19 against the spec's nominal model;
//! - [`net`]: the batched forward and backward passes (register-tiled products, AVX2
//!   with FMA where the processor has them) and Adam;
//! - [`train`]: the training run: standardisation, split by recording, learning-rate
//!   decay, the kept weights as a [`runtime::WeightsFile`];
//! - [`online`]: Algorithm 1 (section IV-C): the replay buffer, the guard rails and
//!   the pairs of the running vessel, step-locked;
//! - [`deploy`]: the same learner in its own thread, publishing weights to the
//!   control thread without a lock.
//!
//! The weights file format itself lives in [`runtime::weights`], so a deployed
//! controller reads files without this crate.
#![deny(missing_docs)]

pub mod authority;
pub mod dataset;
pub mod deploy;
pub mod net;
pub mod online;
pub mod train;

pub use dataset::{layout_of, ActingThrust, Dataset, DatasetError, NominalError, NominalModel};
pub use train::{train, EpochStats, InvalidSetting, TrainConfig, TrainError, TrainReport, WindowMode};
