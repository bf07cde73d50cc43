//! Actuator compensation: the state the vessel will be in when the command
//! being computed takes effect, and the thrust actually acting until then.
//!
//! With a transport delay `D`, the command solved for now acts `D` later,
//! after the commands already in flight. Solving from the measured state would
//! plan for a vessel that no longer exists; solving from the measured state
//! propagated through the model with the commands in flight plans for the one
//! that will. A first-order thrust lag `tau` (`dT/dt = (command - T) / tau`)
//! makes the thrust acting now a blend of past commands: [`ActuatorPredictor`]
//! keeps that thrust (exactly, for commands held over each control period) and
//! predicts it ahead. A model patched by `asv diagnose` carries an identified
//! delay and lag as the runtime parameters `input_delay` and `actuator_lag`
//! (seconds), which [`ActuatorPredictor::for_model`] reads.
//!
//! In the control loop: predict from the measurement, plan from the predicted
//! state (with the reference taken `lead()` periods later), record the command
//! sent. With a pure delay of three periods the prediction is the model run
//! through the three commands in flight, oldest first:
//!
//! ```
//! use runtime::delay::ActuatorPredictor;
//! use runtime::Model;
//! runtime::generated_model!(Nominal = asv_nominal);
//!
//! let rti = runtime::Rti::<Nominal>::new(runtime::Settings::default()).unwrap();
//! let model = rti.model();
//! // 0.3 s of transport delay at the model's 0.1 s period, no lag.
//! let mut act = ActuatorPredictor::new(Nominal::NX, Nominal::NU, Nominal::DT, 0.3, 0.0).unwrap();
//! assert_eq!(act.lead(), 3);
//! let sent = [[1.0, 1.0, 0.0, 0.0], [2.0, 0.5, 0.3, -0.3], [0.0, 0.0, 1.0, 1.0]];
//! for u in &sent {
//!     act.record(u).unwrap();
//! }
//! let x_hat = [0.0, 0.0, 0.1, 0.3, 0.0, 0.0];
//! let mut x_ahead = [0.0; 6];
//! act.predict(&x_hat, &mut x_ahead, |q, f, q_next| model.rk4_step(q, f, q_next).unwrap()).unwrap();
//!
//! let mut x = x_hat;
//! for u in &sent {
//!     let mut next = [0.0; 6];
//!     model.rk4_step(&x, u, &mut next).unwrap();
//!     x = next;
//! }
//! assert!(x.iter().zip(&x_ahead).all(|(a, b)| (a - b).abs() < 1e-12), "{x:?} against {x_ahead:?}");
//! ```
//!
//! **How far ahead** ([`ActuatorPredictor::lead`]): `round((D + tau) / dt)`
//! control periods. The delay part is exact: the command solved now first acts
//! `D` later. The lag part is the usual dead-time approximation of a first-order
//! lag (`1 / (1 + s tau)` is `exp(-s tau)` to first order): its step response
//! reaches the command's level, on average, `tau` after the step. During the
//! predicted periods the thrust is the exact lag response to the commands in
//! flight, with commands not yet sent taken equal to the last one sent. The
//! prediction feeds the model the mean thrust of each period (what an RK4 step
//! with thrust held over the period can take); the model's own force terms
//! (e.g. thruster efficiency) then act on it, which for a nonlinear thruster
//! map (dead-zone, saturation) is an approximation.

use crate::{InputError, Model};

/// The parameter a transport delay is read from, s.
pub const DELAY_PARAMETER: &str = "input_delay";
/// The parameter a first-order thrust time constant is read from, s.
pub const LAG_PARAMETER: &str = "actuator_lag";

/// An actuator delay or lag that is not a time (negative or not finite).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{name} = {value} s: an actuator delay or lag must be a finite number of seconds >= 0")]
pub struct ActuatorError {
    /// The parameter.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

/// The thrust acting on the vessel, from the commands sent, and the state
/// prediction through it. Allocates once, at construction.
#[derive(Clone, Debug)]
pub struct ActuatorPredictor {
    nu: usize,
    nx: usize,
    dt: f64,
    delay: f64,
    lag: f64,
    /// Whole periods of delay, `floor(D / dt)`.
    whole: usize,
    /// The rest of the delay, s, in `[0, dt)`.
    frac: f64,
    lead: usize,
    /// The last `whole + 2` commands sent, oldest first (zero before any):
    /// the ones that still set the thrust of the period that starts now.
    sent: Vec<f64>,
    /// The lagged thrust at the current time (the start of the next period).
    thrust: Vec<f64>,
    /// Scratch: thrust, the period's mean thrust, two states.
    scratch_thrust: Vec<f64>,
    mean: Vec<f64>,
    xa: Vec<f64>,
    xb: Vec<f64>,
}

impl ActuatorPredictor {
    /// A predictor for `nu` commands and `nx` states, control period `dt`,
    /// transport delay `delay` and first-order time constant `lag` (s), with
    /// the thrusters idle and no command in flight.
    pub fn new(nx: usize, nu: usize, dt: f64, delay: f64, lag: f64) -> Result<Self, ActuatorError> {
        for (name, value) in [(DELAY_PARAMETER, delay), (LAG_PARAMETER, lag)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ActuatorError { name, value });
            }
        }
        // A delay of whole periods computed in floating point (0.3 / 0.1 =
        // 2.9999999999999996) is whole periods.
        let periods = delay / dt;
        let whole = (periods + 1e-9).floor() as usize;
        let frac = ((periods - whole as f64) * dt).max(0.0);
        let frac = if frac < 1e-9 * dt { 0.0 } else { frac };
        let lead = ((delay + lag) / dt).round() as usize;
        Ok(Self {
            nu,
            nx,
            dt,
            delay,
            lag,
            whole,
            frac,
            lead,
            sent: vec![0.0; (whole + 2) * nu],
            thrust: vec![0.0; nu],
            scratch_thrust: vec![0.0; nu],
            mean: vec![0.0; nu],
            xa: vec![0.0; nx],
            xb: vec![0.0; nx],
        })
    }

    /// A predictor for model `M` with its `input_delay` and `actuator_lag`
    /// parameters (0 for a parameter the model does not have).
    pub fn for_model<M: Model>(model: &M) -> Result<Self, ActuatorError> {
        let param = |name: &str| M::param_names().iter().position(|n| *n == name).map_or(0.0, |i| model.params()[i]);
        Self::new(M::NX, M::NU, M::DT, param(DELAY_PARAMETER), param(LAG_PARAMETER))
    }

    /// Control periods between the measurement and the state [`Self::predict`]
    /// returns: `round((delay + lag) / dt)`.
    pub fn lead(&self) -> usize {
        self.lead
    }

    /// The transport delay, s.
    pub fn delay(&self) -> f64 {
        self.delay
    }

    /// The first-order time constant, s.
    pub fn lag(&self) -> f64 {
        self.lag
    }

    /// Whether the predictor changes nothing (no delay, no lag).
    pub fn is_identity(&self) -> bool {
        self.whole == 0 && self.frac == 0.0 && self.lag == 0.0
    }

    /// The thrust acting now, after the commands recorded so far (lagged and delayed).
    pub fn thrust(&self) -> &[f64] {
        &self.thrust
    }

    /// Forgets every command: thrusters idle, nothing in flight.
    pub fn reset(&mut self) {
        self.sent.fill(0.0);
        self.thrust.fill(0.0);
    }

    /// Thrust `k` of command `j` of `sent` (oldest first); commands not sent
    /// yet are the last one sent.
    fn command(sent: &[f64], nu: usize, j: usize, k: usize) -> f64 {
        let last = sent.len() / nu - 1;
        sent[j.min(last) * nu + k]
    }

    /// Advances `thrust` over one period whose target is `sent[j]` for the
    /// first `frac` seconds and `sent[j + 1]` for the rest (a delay of
    /// `whole` periods and `frac` seconds), and writes its mean into `mean`.
    /// With `sent` oldest first and its newest command just sent, `j = 0` is
    /// the period that starts now; before the next command is sent, the
    /// period `p` ahead is `j = p + 1`.
    fn advance(&self, sent: &[f64], j: usize, thrust: &mut [f64], mean: &mut [f64]) {
        let pieces = [(self.frac, j), (self.dt - self.frac, j + 1)];
        mean.fill(0.0);
        for (h, j) in pieces {
            if h <= 0.0 {
                continue;
            }
            for k in 0..self.nu {
                let target = Self::command(sent, self.nu, j, k);
                let piece_mean = if self.lag > 0.0 {
                    let e = (-h / self.lag).exp();
                    let m = target + (thrust[k] - target) * self.lag / h * (1.0 - e);
                    thrust[k] = target + (thrust[k] - target) * e;
                    m
                } else {
                    thrust[k] = target;
                    target
                };
                mean[k] += piece_mean * h / self.dt;
            }
        }
    }

    /// The state [`Self::lead`] periods after the measured `x_hat`: `step(q,
    /// f, q_next)` (one period of the model with thrust `f` held) applied to
    /// the mean thrust of each period. `x_ahead = x_hat` without delay and lag.
    /// Both must hold `NX` numbers (else nothing is written).
    pub fn predict(
        &mut self,
        x_hat: &[f64],
        x_ahead: &mut [f64],
        mut step: impl FnMut(&[f64], &[f64], &mut [f64]),
    ) -> Result<(), InputError> {
        let nx = self.nx;
        for (what, len) in [("x_hat", x_hat.len()), ("x_ahead", x_ahead.len())] {
            if len != nx {
                return Err(InputError::Length { what, expected: nx, found: len });
            }
        }
        let mut thrust = std::mem::take(&mut self.scratch_thrust);
        let mut mean = std::mem::take(&mut self.mean);
        let (mut a, mut b) = (std::mem::take(&mut self.xa), std::mem::take(&mut self.xb));
        thrust.copy_from_slice(&self.thrust);
        a.copy_from_slice(&x_hat[..nx]);
        for p in 0..self.lead {
            self.advance(&self.sent, p + 1, &mut thrust, &mut mean);
            step(&a, &mean, &mut b);
            std::mem::swap(&mut a, &mut b);
        }
        x_ahead.copy_from_slice(&a);
        (self.scratch_thrust, self.mean, self.xa, self.xb) = (thrust, mean, a, b);
        Ok(())
    }

    /// The mean thrust of the next `out.len() / nu` periods if no other
    /// command were sent than those recorded (the last one held).
    pub fn delivered_ahead(&mut self, out: &mut [f64]) {
        let mut thrust = std::mem::take(&mut self.scratch_thrust);
        thrust.copy_from_slice(&self.thrust);
        for (p, chunk) in out.chunks_exact_mut(self.nu).enumerate() {
            self.advance(&self.sent, p + 1, &mut thrust, chunk);
        }
        self.scratch_thrust = thrust;
    }

    /// Records the command just sent (held over the period that starts now);
    /// the thrust moves on to the end of that period. `u` must hold `NU` numbers.
    pub fn record(&mut self, u: &[f64]) -> Result<(), InputError> {
        let nu = self.nu;
        if u.len() != nu {
            return Err(InputError::Length { what: "command", expected: nu, found: u.len() });
        }
        self.sent.copy_within(nu.., 0);
        let end = self.sent.len();
        self.sent[end - nu..].copy_from_slice(u);
        let mut thrust = std::mem::take(&mut self.thrust);
        let mut mean = std::mem::take(&mut self.mean);
        self.advance(&self.sent, 0, &mut thrust, &mut mean);
        (self.thrust, self.mean) = (thrust, mean);
        Ok(())
    }
}

/// Transport-delay compensation for a generated model: an [`ActuatorPredictor`]
/// with a delay of whole control periods and no lag.
#[derive(Clone, Debug)]
pub struct DelayCompensator {
    inner: ActuatorPredictor,
}

impl DelayCompensator {
    /// A compensator for a delay of `steps` control periods of model `M`, with
    /// zero commands in flight.
    pub fn new<M: Model>(steps: usize) -> DelayCompensator {
        let inner = ActuatorPredictor::new(M::NX, M::NU, M::DT, steps as f64 * M::DT, 0.0)
            .expect("a whole number of periods is a valid delay");
        DelayCompensator { inner }
    }

    /// A compensator for the model's `input_delay` parameter (rounded to whole
    /// control periods; none when the model has no such parameter or it is not
    /// a time).
    pub fn for_model<M: Model>(model: &M) -> DelayCompensator {
        let delay = M::param_names().iter().position(|n| *n == DELAY_PARAMETER).map_or(0.0, |i| model.params()[i]);
        let steps = if delay.is_finite() && delay > 0.0 { (delay / M::DT).round() as usize } else { 0 };
        DelayCompensator::new::<M>(steps)
    }

    /// Control periods of delay.
    pub fn steps(&self) -> usize {
        self.inner.lead()
    }

    /// The state after the commands in flight, from the measured `x_hat`
    /// (`x_ahead = x_hat` without delay).
    pub fn predict<M: Model>(&mut self, model: &M, x_hat: &[f64], x_ahead: &mut [f64]) -> Result<(), InputError> {
        // The predictor's sizes are the model's, so the step's lengths hold.
        self.inner.predict(x_hat, x_ahead, |q, f, q_next| {
            let _ = model.rk4_step(q, f, q_next);
        })
    }

    /// Records the command just sent (it joins the end of the queue; the oldest
    /// one has now reached the thrusters). `u` must hold `NU` numbers.
    pub fn record(&mut self, u: &[f64]) -> Result<(), InputError> {
        self.inner.record(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_lengths_are_errors_and_change_nothing() {
        let mut a = ActuatorPredictor::new(2, 1, 0.1, 0.2, 0.1).unwrap();
        a.record(&[1.0]).unwrap();
        let before = a.thrust().to_vec();
        assert!(matches!(a.record(&[1.0, 2.0]), Err(InputError::Length { expected: 1, found: 2, .. })));
        assert_eq!(a.thrust(), &before[..]);
        let mut out = [0.0; 2];
        let step = |q: &[f64], _: &[f64], qn: &mut [f64]| qn.copy_from_slice(q);
        assert!(matches!(a.predict(&[0.0], &mut out, step), Err(InputError::Length { what: "x_hat", .. })));
        assert!(matches!(a.predict(&[0.0; 2], &mut [0.0; 3], step), Err(InputError::Length { what: "x_ahead", .. })));
        assert_eq!(out, [0.0; 2]);
        a.predict(&[1.0, 2.0], &mut out, step).unwrap();
        assert_eq!(out, [1.0, 2.0]);
    }

    /// The thrust of `commands` (one per period, held) through a delay and a
    /// lag, by explicit Euler on a fine grid: an independent integration of
    /// `dT/dt = (c(t - D) - T) / tau`. Returns the mean thrust per period.
    fn fine(commands: &[f64], dt: f64, delay: f64, lag: f64, periods: usize) -> Vec<f64> {
        let sub = 20_000;
        let h = dt / sub as f64;
        let mut t = 0.0;
        let mut out = Vec::new();
        for p in 0..periods {
            let mut sum = 0.0;
            for i in 0..sub {
                let s = p as f64 * dt + (i as f64 + 0.5) * h - delay;
                let c = if s < 0.0 { 0.0 } else { commands[((s / dt).floor() as usize).min(commands.len() - 1)] };
                if lag > 0.0 {
                    // Midpoint of the exact update keeps the grid error at O(h^2).
                    let next = c + (t - c) * (-h / lag).exp();
                    sum += 0.5 * (t + next) * h;
                    t = next;
                } else {
                    sum += c * h;
                }
            }
            out.push(sum / dt);
        }
        out
    }

    fn commands() -> Vec<f64> {
        vec![1.0, 3.0, -2.0, -2.0, 0.5, 4.0, 4.0, -1.0, 0.0, 2.5, -3.5, 1.0]
    }

    /// The recorded thrust, the prediction's mean thrust per period and the
    /// lead against the fine integration, for whole and fractional delays
    /// with and without lag.
    #[test]
    fn delivered_thrust_matches_a_fine_integration() {
        let dt = 0.1;
        let c = commands();
        for (delay, lag) in [(0.0, 0.0), (0.3, 0.0), (0.27, 0.0), (0.0, 0.23), (0.3, 0.2), (0.14, 0.35)] {
            let mut a = ActuatorPredictor::new(1, 1, dt, delay, lag).unwrap();
            assert_eq!(a.lead(), ((delay + lag) / dt).round() as usize);
            for k in 0..c.len() {
                // Before command k is sent: the next 8 periods, with the last
                // command held, against the truth where the commands after
                // k - 1 are c[k - 1] (only the delayed ones matter).
                let mut held = c[..k].to_vec();
                held.resize(k + 40, if k == 0 { 0.0 } else { c[k - 1] });
                let truth_held = fine(&held, dt, delay, lag, k + 8);
                let mut ahead = vec![0.0; 8];
                a.delivered_ahead(&mut ahead);
                for p in 0..8 {
                    let e = (ahead[p] - truth_held[k + p]).abs();
                    assert!(e < 1e-6, "delay {delay}, lag {lag}, k {k}, p {p}: {} vs {}", ahead[p], truth_held[k + p]);
                }
                a.record(&[c[k]]).unwrap();
            }
            // The mean over the first period after the record is the truth's.
            let mut ahead = vec![0.0; 1];
            a.delivered_ahead(&mut ahead);
            let mut held = c.clone();
            held.resize(c.len() + 40, c[c.len() - 1]);
            let e = (ahead[0] - fine(&held, dt, delay, lag, c.len() + 1)[c.len()]).abs();
            assert!(e < 1e-6, "delay {delay}, lag {lag}: {e}");
        }
    }

    /// A first-order lag's step response is `c (1 - exp(-t / tau))` (by hand).
    #[test]
    fn the_lag_state_is_the_analytic_step_response() {
        let (dt, tau) = (0.1, 0.3);
        let mut a = ActuatorPredictor::new(1, 2, dt, 0.0, tau).unwrap();
        for k in 1..=20 {
            a.record(&[2.0, -1.0]).unwrap();
            let t = k as f64 * dt;
            let want = 1.0 - (-t / tau).exp();
            assert!((a.thrust()[0] - 2.0 * want).abs() < 1e-12);
            assert!((a.thrust()[1] + want).abs() < 1e-12);
        }
    }

    /// Through an integrator model `q+ = q + dt f`, the prediction is the
    /// measured state plus `dt` times the thrusts in flight (a pure delay of
    /// three periods, by hand).
    #[test]
    fn prediction_integrates_the_commands_in_flight() {
        let dt = 0.1;
        let mut a = ActuatorPredictor::new(1, 1, dt, 0.3, 0.0).unwrap();
        for c in [1.0, 2.0, 4.0, 8.0] {
            a.record(&[c]).unwrap();
        }
        let mut x = [0.0];
        a.predict(&[10.0], &mut x, |q, f, qn| qn[0] = q[0] + dt * f[0]).unwrap();
        // In flight: 2, 4, 8 (1 has reached the thrusters).
        assert!((x[0] - (10.0 + dt * 14.0)).abs() < 1e-12, "{}", x[0]);
        // Without delay or lag the state is the measurement.
        let mut b = ActuatorPredictor::new(1, 1, dt, 0.0, 0.0).unwrap();
        b.record(&[5.0]).unwrap();
        b.predict(&[3.0], &mut x, |_, _, qn| qn[0] = f64::NAN).unwrap();
        assert_eq!(x[0], 3.0);
        assert!(b.is_identity());
    }

    #[test]
    fn negative_or_non_finite_times_are_refused() {
        assert!(ActuatorPredictor::new(6, 4, 0.1, -0.1, 0.0).is_err());
        let e = ActuatorPredictor::new(6, 4, 0.1, 0.0, f64::NAN).unwrap_err();
        assert_eq!(e.name, LAG_PARAMETER);
    }
}
