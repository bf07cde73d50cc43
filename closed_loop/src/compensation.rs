//! The actuator dynamics a spec carries as parameters, compensated in the loop.
//!
//! A spec patched by `asv diagnose` holds an identified transport delay and
//! first-order thrust lag as the reserved parameters `input_delay` and
//! `actuator_lag` (s). The solvers see them as parameters only: their
//! dynamics hold each command over its period from the moment it is sent.
//! [`Compensated`] wraps any [`Controller`] that exposes its model
//! ([`Controller::model_step`]) and closes that gap with
//! [`runtime::ActuatorPredictor`]: it keeps the thrust actually acting (the
//! commands sent, delayed and lagged), predicts the state `lead =
//! round((delay + lag) / dt)` periods ahead through the controller's own model
//! under that thrust, and plans from there; [`crate::run`] gives the plan the
//! reference from `lead` periods later ([`Controller::reference_lead`]). See
//! `runtime::delay` for why the lag counts as a dead time of `tau`.

use crate::Controller;
use runtime::{ActuatorPredictor, DELAY_PARAMETER, LAG_PARAMETER};

/// A controller planning from the state its command will act on.
pub struct Compensated {
    inner: Box<dyn Controller>,
    predictor: ActuatorPredictor,
    x_ahead: [f64; 6],
    label: String,
}

impl Compensated {
    /// Wraps `inner` with the delay and lag of its model's `input_delay` and
    /// `actuator_lag` parameters (the spec's defaults when the controller
    /// does not report its parameters; 0 when the spec has neither). Fails on
    /// a delay or lag that is not a time, or when there is one to compensate
    /// and `inner` does not expose its model.
    pub fn new(mut inner: Box<dyn Controller>, spec: &codegen::Spec) -> Result<Self, String> {
        let value = |name: &str| {
            inner.parameter(name).or_else(|| spec.parameters.iter().find(|p| p.name == name).map(|p| p.default))
        };
        let (delay, lag) = (value(DELAY_PARAMETER).unwrap_or(0.0), value(LAG_PARAMETER).unwrap_or(0.0));
        let predictor = ActuatorPredictor::new(6, spec.nu(), spec.dt, delay, lag)
            .map_err(|e| format!("{}: parameter {e}", spec.source_name))?;
        let mut label = inner.name();
        if !predictor.is_identity() {
            let (q, u, mut next) = ([0.0; 6], vec![0.0; spec.nu()], [0.0; 6]);
            if !inner.model_step(&q, &u, &mut next) {
                return Err(format!(
                    "{}: the spec has input_delay = {delay} s and actuator_lag = {lag} s, but {} does not expose its \
                     model, so the commands in flight cannot be predicted",
                    spec.source_name, label
                ));
            }
            label = format!(
                "{label}, compensating input_delay {delay} s and actuator_lag {lag} s ({} periods ahead)",
                predictor.lead()
            );
        }
        Ok(Self { inner, predictor, x_ahead: [0.0; 6], label })
    }

    /// The actuator predictor (delay, lag, lead, the thrust acting now).
    pub fn predictor(&self) -> &ActuatorPredictor {
        &self.predictor
    }

    /// The state the last step planned from.
    pub fn planned_from(&self) -> &[f64; 6] {
        &self.x_ahead
    }
}

impl Controller for Compensated {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        // The vessel starts with its thrusters idle and nothing in flight.
        self.predictor.reset();
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6], f: &mut [f64]) -> Result<(), String> {
        let inner = &mut self.inner;
        self.predictor
            .predict(x_hat, &mut self.x_ahead, |q, u, q_next| {
                // Checked in `new` (a controller that exposes its model does so every step).
                inner.model_step(q, u, q_next);
            })
            .map_err(|e| e.to_string())?;
        self.inner.step(x_ref, u_ref, &self.x_ahead, f)
    }
    fn applied(&mut self, x_hat: &[f64; 6], f: &[f64]) {
        // The loop hands over the model's own NU numbers; a wrong length is not recorded.
        let _ = self.predictor.record(f);
        self.inner.applied(x_hat, f);
    }
    fn fallbacks(&self) -> u64 {
        self.inner.fallbacks()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
    fn last_failed(&self) -> bool {
        self.inner.last_failed()
    }
    fn history(&self) -> Option<&[f64]> {
        self.inner.history()
    }
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), String> {
        self.inner.set_weights(weights, name)
    }
    fn attach_learner(&mut self, link: runtime::LearnerLink) -> Result<(), String> {
        self.inner.attach_learner(link)
    }
    fn link_counters(&self) -> Option<runtime::LinkCounters> {
        self.inner.link_counters()
    }
    fn last_split(&self) -> Option<(std::time::Duration, std::time::Duration)> {
        self.inner.last_split()
    }
    fn finish_learning(&mut self) -> Option<crate::online::OnlineReport> {
        self.inner.finish_learning()
    }
    crate::forward_model!(inner);
    fn reference_lead(&self) -> usize {
        self.predictor.lead() + self.inner.reference_lead()
    }
}
