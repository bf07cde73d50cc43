//! The controller as it runs on a vessel: the real-time iteration, the
//! residual's history window kept from what the vessel did, and optionally a
//! learner link (online learning in deployment mode).
//!
//! This is the one home of a control step's order: take the newest published
//! weights, hand the measured past to the residual, prepare, feed the
//! measurement back; after the command is applied, record it. The closed loop
//! of the experiments (`closed_loop::Generated`) and the C ABI of a generated
//! solver (`<name>_capi`) both run this type, so a C caller and the Rust tests
//! take the same steps.
//!
//! A closed loop of 20 steps onto a line at 0.5 m/s, the vessel here being the
//! model itself (on a vessel, `x_hat` is the measurement and the command goes
//! to the thrusters):
//!
//! ```
//! use runtime::Model;
//! runtime::generated_model!(Nominal = asv_nominal);
//!
//! let (n, nx, nu) = (Nominal::N, Nominal::NX, Nominal::NU);
//! let mut mpc = runtime::Mpc::<Nominal>::new(runtime::Settings::default()).unwrap();
//! let mut x_hat = vec![0.0, 0.3, 0.0, 0.0, 0.0, 0.0]; // 0.3 m off the line, at rest
//! mpc.initialize(&x_hat).unwrap();
//! let u_ref = vec![0.0; n * nu];
//! for k in 0..20 {
//!     let x_ref: Vec<f64> =
//!         (0..=n).flat_map(|i| [0.05 * (k + i) as f64, 0.0, 0.0, 0.5, 0.0, 0.0]).collect();
//!     let report = mpc.step(&x_ref, &u_ref, &x_hat).unwrap();
//!     assert_eq!(report.status, runtime::Status::Solved);
//!     let u = mpc.input().to_vec();
//!     mpc.applied(&x_hat, &u).unwrap();
//!     let mut next = vec![0.0; nx];
//!     mpc.rti().model().rk4_step(&x_hat, &u, &mut next).unwrap();
//!     x_hat = next;
//! }
//! assert!(x_hat[3] > 0.2, "under way: u = {}", x_hat[3]);
//! assert!(x_hat[1].abs() < 0.3, "closer to the line: y = {}", x_hat[1]);
//! ```

use crate::{HistoryWindow, InputError, LearnerLink, Model, Rti, Settings, SetupError, StepReport};

/// The real-time iteration with its residual window and learner link. Allocates
/// only in [`Mpc::new`].
pub struct Mpc<M: Model> {
    rti: Rti<M>,
    window: HistoryWindow,
    link: Option<LearnerLink>,
    /// Commands applied (the sample numbers the learner checks for gaps).
    applied: u64,
    /// References refused for NaN or infinity.
    refused_references: u64,
    /// A zero command of `NU` numbers, for the window's first sample.
    idle: Vec<f64>,
}

impl<M: Model> Mpc<M> {
    /// The controller of model `M` with `settings`, its window empty.
    pub fn new(settings: Settings) -> Result<Self, SetupError> {
        Ok(Self {
            rti: Rti::new(settings)?,
            window: HistoryWindow::for_model::<M>(),
            link: None,
            applied: 0,
            refused_references: 0,
            idle: vec![0.0; M::NU],
        })
    }

    /// Resets the plan to the state `x0` (the window is kept: it records what
    /// the vessel did, whoever was in control).
    pub fn initialize(&mut self, x0: &[f64]) -> Result<(), InputError> {
        self.rti.initialize(x0)
    }

    /// One control step for the horizon's references and the measured state
    /// `x_hat`; the command is then [`Mpc::input`]. [`Mpc::step_with`] without a hook.
    pub fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64]) -> Result<StepReport, InputError> {
        self.step_with(x_ref, u_ref, x_hat, |_| {})
    }

    /// One control step; `prepared` sees the iteration after its preparation
    /// and before the feedback (e.g. to record the guess the QP is built around).
    ///
    /// References of the wrong length are an error (nothing is done). A
    /// reference with a NaN or infinity is a data fault: it is refused and
    /// counted ([`Mpc::refused_references`]), and the step runs on the previous
    /// references, so the vessel keeps getting commands. Then the newest weights a learner published are taken (a refused set is
    /// counted by the link, and the weights in use stay); the window goes to
    /// the residual, padded with `(x_hat, 0)` before any command was applied
    /// (the vessel as first seen, thrusters idle); then prepare and feedback.
    pub fn step_with(
        &mut self,
        x_ref: &[f64],
        u_ref: &[f64],
        x_hat: &[f64],
        prepared: impl FnOnce(&Rti<M>),
    ) -> Result<StepReport, InputError> {
        match self.rti.set_reference(x_ref, u_ref) {
            Ok(()) => {}
            Err(InputError::NonFinite { .. }) => self.refused_references += 1,
            Err(e) => return Err(e),
        }
        if let Some(link) = &mut self.link {
            let _ = link.weights.apply(&mut self.rti);
        }
        self.sync_history(x_hat)?;
        self.rti.prepare();
        prepared(&self.rti);
        Ok(self.rti.feedback(x_hat))
    }

    /// Hands the window to the residual, padded with `(x_hat, 0)` when no
    /// command was applied yet.
    fn sync_history(&mut self, x_hat: &[f64]) -> Result<(), InputError> {
        if M::HISTORY_LEN == 0 {
            return Ok(());
        }
        if self.window.filled() == 0 {
            if x_hat.len() != M::NX {
                return Err(InputError::Length { what: "x_hat", expected: M::NX, found: x_hat.len() });
            }
            if x_hat.iter().any(|v| !v.is_finite()) {
                // A bad first measurement: nothing to pad with yet; the
                // feedback reports it and falls back.
                return Ok(());
            }
            self.window.push(x_hat, &self.idle);
        }
        self.rti.set_history(self.window.as_slice())
    }

    /// The command to apply (the plan's first, within the bounds).
    pub fn input(&self) -> &[f64] {
        self.rti.input()
    }

    /// Records the command `f` applied after the step at the measured state
    /// `x_hat` (the step's own or any other): it joins the window and, with a
    /// learner attached, is sent to it (wait-free; a full ring drops it and counts).
    pub fn applied(&mut self, x_hat: &[f64], f: &[f64]) -> Result<(), InputError> {
        if x_hat.len() != M::NX {
            return Err(InputError::Length { what: "x_hat", expected: M::NX, found: x_hat.len() });
        }
        if f.len() != M::NU {
            return Err(InputError::Length { what: "applied command", expected: M::NU, found: f.len() });
        }
        // A NaN in the window would poison every later step's residual: such a
        // sample (a measurement fault) is not recorded.
        // Its number is used up, so a learner sees the gap.
        let bad =
            |what, v: &[f64]| v.iter().position(|x| !x.is_finite()).map(|index| InputError::NonFinite { what, index });
        if let Some(e) = bad("x_hat", x_hat).or_else(|| bad("applied command", f)) {
            self.applied += 1;
            return Err(e);
        }
        self.window.push(x_hat, f);
        // What reached the thrusters is the input-rate cost's `u_{-1}` of the next step.
        self.rti.set_previous_input(f)?;
        if let Some(link) = &mut self.link {
            link.samples.send(self.applied, x_hat, f);
        }
        self.applied += 1;
        Ok(())
    }

    /// Steps whose references had a NaN or infinity (they ran on the previous ones).
    pub fn refused_references(&self) -> u64 {
        self.refused_references
    }

    /// The residual's window as the next step will see it (flattened, newest
    /// first; empty without a residual).
    pub fn history(&self) -> &[f64] {
        self.window.as_slice()
    }

    /// Connects a learner thread. Refused (and the link dropped) when the
    /// model has no residual network.
    pub fn attach_learner(&mut self, link: LearnerLink) -> Result<(), InputError> {
        if M::WEIGHTS_LEN == 0 {
            return Err(InputError::NoResidual { what: "a learner link" });
        }
        self.link = Some(link);
        Ok(())
    }

    /// The learner link, when one is attached.
    pub fn link(&self) -> Option<&LearnerLink> {
        self.link.as_ref()
    }

    /// The real-time iteration (plan, counters, model).
    pub fn rti(&self) -> &Rti<M> {
        &self.rti
    }

    /// The real-time iteration, mutably (weights, parameters, settings of the plan).
    pub fn rti_mut(&mut self) -> &mut Rti<M> {
        &mut self.rti
    }
}
