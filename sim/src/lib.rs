//! `sim`: the vessel the controller does not know.
//!
//! - [`vessel`]: eq. 1-5 with the "Sim" rows of Table I and switchable truth
//!   effects (quadratic damping, thruster efficiency, dead-zone, saturation, lag,
//!   input delay, added-mass coupling, thruster geometry error), integrated by
//!   RK4 at a substep finer than the control period with thrust held, for the
//!   paper's four thrusters or any layout of K ([`allocation`]: `B` from
//!   positions and angles, the least-squares pseudo-inverse for full-rank and
//!   underactuated layouts; [`actuators`]: each effect per thruster);
//! - [`disturbance`]: waves (eq. 24-25), wind (eq. 26-29) and current (eq. 30-31),
//!   each switchable and seeded;
//! - [`excitation`]: the random and random-walk inputs of eq. 32, and [`campaign`]:
//!   recordings of excitation then tracking, the data diagnosis is proven on;
//! - [`scenario`]: all of it from a TOML file, the paper's as the default, and the
//!   [`scenario::Simulator`] that steps it;
//! - [`recording`]: the CSV format of recordings, written and read strictly;
//! - [`reference`](mod@reference) and [`metrics`]: the paper's sinusoid and its tracking metrics;
//! - [`suite`]: the held-out scenario suite (`scenarios/suite/`), drawn from
//!   documented ranges, with its tuning subset.
//!
//! **Independent on purpose.** This crate depends on no other crate of the
//! workspace and writes its own force balance, RK4, 3x3 inverse, angle wrap and
//! feedforward, although `codegen::physics` and `codegen::numerics` (the model
//! side's single copies) and `runtime::wrap_angle` compute the same things: the
//! truth must not share code with the models it checks, or a bug in that code
//! would be in both and invisible. Tests in `tests/tests/front_end.rs` check the
//! copies agree where they should.
//!
//! **May depend on:** no crate of this workspace (it uses `codegen` only in its
//! tests; `tests/tests/architecture.rs` checks the edge).
//!
//! # Example
//!
//! The paper's scenario with the waves and wind switched off, the vessel at
//! rest with its four thrusters idle for 5 s: the current (towards 0.5 rad, at
//! most 0.15 m/s) carries it downstream, into the first quadrant and no
//! faster than the current's limit.
//!
//! ```
//! use sim::scenario::{Scenario, Simulator};
//!
//! let mut scenario = Scenario::paper();
//! scenario.waves.enabled = false;
//! scenario.wind.enabled = false;
//! let mut sim = Simulator::new(&scenario, [0.0; 6]);
//! while sim.time() < 5.0 - 1e-9 {
//!     sim.step(&[0.0; 4]);
//! }
//! let [x, y, ..] = sim.state();
//! let drift = x.hypot(y);
//! assert!(x > 0.0 && y > 0.0, "downstream: ({x}, {y})");
//! assert!(drift > 0.01 && drift < 0.15 * 5.0, "{drift} m");
//! ```

#![deny(missing_docs)]
// The numerics index small fixed-size matrices by row and column as the equations
// do, and reject NaN with `!(x > 0.0)` on purpose (a NaN fails every comparison):
// the two style lints against those idioms are off here, as in the generated crates.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod actuators;
pub mod allocation;
pub mod campaign;
pub mod disturbance;
pub mod excitation;
pub mod metrics;
pub mod recording;
pub mod reference;
pub mod scenario;
pub mod suite;
pub mod vessel;
