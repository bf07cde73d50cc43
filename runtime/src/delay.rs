//! Input-delay compensation: the state the vessel will be in when the command
//! being computed takes effect.
//!
//! With a transport delay of `n` control periods, the command solved for now
//! acts `n` periods later, after the `n` commands already in flight. Solving
//! from the measured state would plan for a vessel that no longer exists;
//! solving from the measured state propagated through the model with the
//! commands in flight plans for the one that will. A model patched by
//! `asv diagnose` carries an identified delay as the runtime parameter
//! `input_delay` (seconds), which [`DelayCompensator::for_model`] reads.
//!
//! ```ignore
//! let mut delay = DelayCompensator::for_model(mpc.model());
//! loop {
//!     delay.predict(mpc.model(), &x_hat, &mut x_ahead);
//!     mpc.feedback(&x_ahead);
//!     delay.record(mpc.input());
//!     apply(mpc.input());
//! }
//! ```

use crate::Model;

/// The parameter a delay is read from, s.
pub const DELAY_PARAMETER: &str = "input_delay";

/// Commands in flight and the prediction through them. Allocates once, at construction.
#[derive(Clone, Debug)]
pub struct DelayCompensator {
    steps: usize,
    nu: usize,
    /// Ring buffer of the last `steps` commands, oldest at `head`.
    in_flight: Vec<f64>,
    head: usize,
    scratch: Vec<f64>,
}

impl DelayCompensator {
    /// A compensator for a delay of `steps` control periods of model `M`, with
    /// zero commands in flight.
    pub fn new<M: Model>(steps: usize) -> DelayCompensator {
        DelayCompensator {
            steps,
            nu: M::NU,
            in_flight: vec![0.0; steps * M::NU],
            head: 0,
            scratch: vec![0.0; 2 * M::NX],
        }
    }

    /// A compensator for the model's `input_delay` parameter (rounded to whole
    /// control periods; none when the model has no such parameter).
    pub fn for_model<M: Model>(model: &M) -> DelayCompensator {
        let delay = M::param_names().iter().position(|n| *n == DELAY_PARAMETER).map_or(0.0, |i| model.params()[i]);
        let steps = if delay.is_finite() && delay > 0.0 { (delay / M::DT).round() as usize } else { 0 };
        DelayCompensator::new::<M>(steps)
    }

    /// Control periods of delay.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The state after the commands in flight, from the measured `x_hat`
    /// (`x_ahead = x_hat` without delay).
    pub fn predict<M: Model>(&mut self, model: &M, x_hat: &[f64], x_ahead: &mut [f64]) {
        let nx = M::NX;
        let (a, b) = self.scratch.split_at_mut(nx);
        a.copy_from_slice(&x_hat[..nx]);
        for k in 0..self.steps {
            let slot = (self.head + k) % self.steps;
            model.rk4_step(a, &self.in_flight[slot * self.nu..(slot + 1) * self.nu], b);
            a.copy_from_slice(b);
        }
        x_ahead[..nx].copy_from_slice(a);
    }

    /// Records the command just sent (it joins the end of the queue; the oldest
    /// one has now reached the thrusters).
    pub fn record(&mut self, u: &[f64]) {
        if self.steps == 0 {
            return;
        }
        let slot = self.head;
        self.in_flight[slot * self.nu..(slot + 1) * self.nu].copy_from_slice(&u[..self.nu]);
        self.head = (self.head + 1) % self.steps;
    }
}
