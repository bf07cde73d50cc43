//! Fig. 6's experiment: nominal MPC first, then the learning MPC from a given time.

use crate::{Controller, Error, PredictionModel, Status};

/// Runs `first` until `switch_at` seconds, then `second`. Both see every applied
/// sample, so the second's history window is full when it takes over; its plan is
/// restarted from the measured state at the switch.
pub struct Switching {
    first: Box<dyn Controller>,
    second: Box<dyn Controller>,
    switch_step: usize,
    step: usize,
    switch_at: f64,
}

impl Switching {
    /// Switches after `switch_at` seconds of `dt`-long steps.
    pub fn new(first: Box<dyn Controller>, second: Box<dyn Controller>, switch_at: f64, dt: f64) -> Self {
        Self { first, second, switch_step: (switch_at / dt).round().max(0.0) as usize, step: 0, switch_at }
    }

    fn active_mut(&mut self) -> &mut dyn Controller {
        if self.step > self.switch_step {
            &mut *self.second
        } else {
            &mut *self.first
        }
    }

    fn active(&self) -> &dyn Controller {
        if self.step > self.switch_step {
            &*self.second
        } else {
            &*self.first
        }
    }
}

impl Controller for Switching {
    fn name(&self) -> String {
        let (a, b) = (self.first.name(), self.second.name());
        match b.strip_prefix(a.as_str()) {
            // The same solver with other weights: say it once.
            Some(rest) if !rest.is_empty() => format!("{a}: nominal until {} s, then{rest}", self.switch_at),
            _ => format!("{a} until {} s, then {b}", self.switch_at),
        }
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        self.step = 0;
        self.first.initialize(q0)?;
        self.second.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        let k = self.step;
        self.step += 1;
        if k < self.switch_step {
            self.first.step(x_ref, u_ref, x_hat, f)
        } else {
            if k == self.switch_step {
                self.second.initialize(x_hat)?;
            }
            self.second.step(x_ref, u_ref, x_hat, f)
        }
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        self.first.applied(x_hat, f);
        self.second.applied(x_hat, f);
    }
    fn status(&self) -> Status {
        let (a, b) = (self.first.status(), self.second.status());
        let active = self.active().status();
        Status { fallbacks: a.fallbacks + b.fallbacks, ..active }
    }
    // The model of the controller in charge (the first before the loop starts).
    fn model(&mut self) -> Option<&mut dyn PredictionModel> {
        self.active_mut().model()
    }
    fn model_ref(&self) -> Option<&dyn PredictionModel> {
        self.active().model_ref()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.active().last_guess()
    }
    fn reference_lead(&self) -> usize {
        self.active().reference_lead()
    }
}
