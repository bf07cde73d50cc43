//! The actuator dynamics a spec carries as parameters, compensated in the loop.
//!
//! A spec patched by `asv diagnose` holds an identified transport delay and
//! first-order thrust lag as the reserved parameters `input_delay` and
//! `actuator_lag` (s). The solvers see them as parameters only: their
//! dynamics hold each command over its period from the moment it is sent.
//! [`Compensated`] wraps any [`Controller`] that exposes its model
//! ([`Controller::model`]) and closes that gap with
//! [`runtime::ActuatorPredictor`]: it keeps the thrust actually acting (the
//! commands sent, delayed and lagged), predicts the state `lead =
//! round((delay + lag) / dt)` periods ahead through the controller's own model
//! under that thrust, and plans from there; [`crate::run`] gives the plan the
//! reference from `lead` periods later ([`Controller::reference_lead`]). See
//! `runtime::delay` for why the lag counts as a dead time of `tau`.

use crate::{Controller, Error, Learning, PredictionModel, Status};
use codegen::model::NX;
use runtime::{ActuatorPredictor, DELAY_PARAMETER, LAG_PARAMETER};

/// A controller planning from the state its command will act on.
pub struct Compensated {
    inner: Box<dyn Controller>,
    predictor: ActuatorPredictor,
    x_ahead: Vec<f64>,
    label: String,
}

impl Compensated {
    /// Wraps `inner` with the delay and lag of its model's `input_delay` and
    /// `actuator_lag` parameters (the spec's defaults when the controller
    /// does not report its parameters; 0 when the spec has neither). Fails on
    /// a delay or lag that is not a time, or when there is one to compensate
    /// and `inner` does not expose its model.
    pub fn new(mut inner: Box<dyn Controller>, spec: &codegen::Spec) -> Result<Self, Error> {
        let value = |name: &str| {
            inner.parameter(name).or_else(|| spec.parameters.iter().find(|p| p.name == name).map(|p| p.default))
        };
        let (delay, lag) = (value(DELAY_PARAMETER).unwrap_or(0.0), value(LAG_PARAMETER).unwrap_or(0.0));
        let predictor = ActuatorPredictor::new(NX, spec.nu(), spec.dt, delay, lag)
            .map_err(|e| Error::setting(format!("{}: parameter", spec.source_name), e.to_string()))?;
        let mut label = inner.name();
        if !predictor.is_identity() {
            let (q, u, mut next) = ([0.0; NX], vec![0.0; spec.nu()], [0.0; NX]);
            let exposed = inner.model().map(|m| m.step(&q, &u, &mut next).is_ok()).unwrap_or(false);
            if !exposed {
                return Err(Error::Mismatch(format!(
                    "{}: the spec has input_delay = {delay} s and actuator_lag = {lag} s, but {} does not expose its \
                     model, so the commands in flight cannot be predicted",
                    spec.source_name, label
                )));
            }
            label = format!(
                "{label}, compensating input_delay {delay} s and actuator_lag {lag} s ({} periods ahead)",
                predictor.lead()
            );
        }
        Ok(Self { inner, predictor, x_ahead: vec![0.0; NX], label })
    }

    /// The actuator predictor (delay, lag, lead, the thrust acting now).
    pub fn predictor(&self) -> &ActuatorPredictor {
        &self.predictor
    }

    /// The state the last step planned from.
    pub fn planned_from(&self) -> &[f64] {
        &self.x_ahead
    }
}

impl Controller for Compensated {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        // The vessel starts with its thrusters idle and nothing in flight.
        self.predictor.reset();
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        // With a delay or lag to compensate, `new` checked that the model is
        // exposed (a controller that exposes it does so every step); without,
        // the predictor does not step it.
        let mut model = self.inner.model();
        self.predictor.predict(x_hat, &mut self.x_ahead, |q, u, q_next| {
            if let Some(m) = model.as_mut() {
                let _ = m.step(q, u, q_next);
            }
        })?;
        self.inner.step(x_ref, u_ref, &self.x_ahead, f)
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        // The loop hands over the model's own NU numbers; a wrong length is not recorded.
        let _ = self.predictor.record(f);
        self.inner.applied(x_hat, f);
    }
    fn status(&self) -> Status {
        self.inner.status()
    }
    fn model(&mut self) -> Option<&mut dyn PredictionModel> {
        self.inner.model()
    }
    fn model_ref(&self) -> Option<&dyn PredictionModel> {
        self.inner.model_ref()
    }
    fn learning(&mut self) -> Option<&mut dyn Learning> {
        self.inner.learning()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
    fn reference_lead(&self) -> usize {
        self.predictor.lead() + self.inner.reference_lead()
    }
}
