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
//!
//! **May depend on:** `codegen` (the spec), `generic` (the nominal model's RK4),
//! `runtime` (the weights format and the history window) and `sim` (the
//! recording format); nothing else of this workspace (`tests/tests/architecture.rs`
//! checks the edges).
//!
//! # Example
//!
//! Training pairs from a short recording of the paper's nominal model coasting
//! at 0.2 m/s with its thrusters idle: something the model lacks holds the
//! speed, so each pair's surge target (eq. 19) is the speed the linear damping
//! would have taken away in one period, `0.2 (1 - e^(-d dt / m)) / dt`, and the
//! sway and yaw targets are zero.
//!
//! ```
//! use sim::recording::{Recording, Sample};
//!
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
//!
//! [residual]
//! history = 0.2
//! hidden = [8]
//! features = ["u", "v", "r", "f1", "f2", "f3", "f4"]
//! outputs = ["surge", "sway", "yaw"]
//! "#;
//! let spec = codegen::Spec::parse(src, "demo.toml").unwrap();
//! let samples = (0..12)
//!     .map(|k| {
//!         let t = 0.1 * k as f64;
//!         Sample { t, q: [0.2 * t, 0.0, 0.0, 0.2, 0.0, 0.0], f: vec![0.0; 4] }
//!     })
//!     .collect();
//! let recording = Recording::new(samples).unwrap();
//!
//! let mut nominal = learn::NominalModel::new(&spec).unwrap();
//! let mut pairs = learn::Dataset::new(learn::layout_of(&spec).unwrap());
//! let added = pairs.add_recording(&recording, "coast.csv", &mut nominal).unwrap();
//! assert_eq!(added, 12 - 3); // a window is the newest sample and 2 before it
//! assert_eq!(pairs.inputs.len(), added * 3 * 7);
//! let surge = 0.2 * (1.0 - (-4.0 * 0.1 / 18.0_f64).exp()) / 0.1;
//! for eps in pairs.targets.chunks(3) {
//!     assert!((eps[0] - surge).abs() < 1e-9, "{} against {surge}", eps[0]);
//!     assert!(eps[1].abs() < 1e-12 && eps[2].abs() < 1e-12);
//! }
//! ```
#![deny(missing_docs)]

pub mod authority;
pub mod dataset;
pub mod deploy;
pub mod net;
pub mod online;
pub mod train;

pub use dataset::Observation;
pub use dataset::{layout_of, ActingThrust, Dataset, DatasetError, NominalError, NominalModel};
pub use train::{
    train, EpochStats, InvalidSetting, ObserverTarget, ObserverTraining, TrainConfig, TrainError, TrainReport,
    WindowMode,
};
