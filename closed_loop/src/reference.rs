//! The reference [`crate::run`] hands the controller: the path's (heading
//! along the tangent) or the course-based one, whose heading crabs by a crab
//! angle estimated here from the measurements (`[reference] heading`,
//! [`sim::reference::Heading`]).
//!
//! **Why a course-based reference.** A vessel without sway force (a
//! twin-propeller catamaran) moves sideways through the water only by
//! turning. Under a cross current it holds a path only by heading into the
//! current: its velocity through the water points along the heading, and the
//! current adds the rest, so the velocity over ground holds the path's course
//! `chi` while the heading is `psi = chi - beta`. The path reference (heading
//! on the tangent, no sway) asks for a motion such a vessel cannot make, and the
//! controller then settles between the heading cost and the position cost,
//! off the path. The course reference plans the crab, as the
//! sideslip-compensated guidance laws of marine craft do (Fossen's integral
//! LOS, Fossen, Pettersen and Galeazzi 2015; Fossen 2021, ch. 12): position
//! on the path, heading `chi - beta`, body velocities over ground
//! `[U cos beta, U sin beta, r]` ([`sim::reference::Sinusoid::crabbed_state`]).
//!
//! **Where `beta` comes from.** The crab angle is the sideslip of the velocity
//! over ground, `atan2(v, u)` of the measured body velocities: the state every
//! controller measures, so the plain, offset-free, observer and learned MPCs
//! run the same reference from the same data (a disturbance estimate is what
//! only some of them have, and it is a force, which needs the model to turn
//! into an angle; the sideslip is the angle itself). It is the right fixed
//! point: a vessel holding the path at the speed `U` with the heading
//! `chi - beta` moves over ground along `chi`, so its measured sideslip is
//! `beta`; for a steady current across a straight path and no sway through the
//! water in the steady state, `beta = atan2(V_perp, U - V_par)`.
//!
//! **Filtered and bounded**, as the heading reference then depends on a
//! measurement: a first-order low pass of time constant `crab_time_constant`
//! (default [`sim::reference::CRAB_TIME_CONSTANT`], 10 s: slow against the
//! waves and the hull's sway and yaw transients, so those are not fed back
//! into the heading), each measured angle clipped to `crab_limit` (default
//! [`sim::reference::CRAB_LIMIT`]) before it enters, so the estimate stays
//! within it and moves at most `2 crab_limit / crab_time_constant` rad/s. It is
//! held (not updated) while the vessel moves forward at less than half the
//! path speed, where `atan2(v, u)` says nothing about a crab (the start, a
//! stop). It starts at 0, so in still water (sideslip about 0) the course
//! reference stays the path reference to within the turn's own slip.

use sim::reference::{Heading, SinusoidParams};

/// Whether the spec's thrusters can give every combination of surge force,
/// sway force and yaw moment: the thrust matrix B (3 x K) has rank 3
/// (singular values above `1e-9` of the largest). A twin-propeller boat's
/// has rank 2 (no sway force).
pub fn fully_actuated(spec: &codegen::Spec) -> bool {
    let b = &spec.thrust_matrix;
    let k = b[0].len();
    let m = nalgebra::DMatrix::from_fn(3, k, |i, j| b[i][j]);
    let sv = m.singular_values();
    let largest = sv.iter().fold(0.0f64, |s, v| s.max(*v));
    largest > 0.0 && sv.iter().filter(|v| **v > 1e-9 * largest).count() == 3
}

/// The heading mode `params.heading` resolves to for `spec`: `"auto"` is
/// [`Heading::Course`] for a vessel that is not [`fully_actuated`] and
/// [`Heading::Path`] otherwise (so the paper's four-thruster vessel keeps the
/// paper's reference); `"path"` and `"course"` are themselves.
pub fn heading_mode(spec: &codegen::Spec, params: &SinusoidParams) -> Heading {
    match params.heading {
        Heading::Auto if fully_actuated(spec) => Heading::Path,
        Heading::Auto => Heading::Course,
        other => other,
    }
}

/// The crab-angle estimate of the course reference: a low-pass filtered,
/// bounded sideslip of the measured velocity over ground (see the module
/// documentation).
#[derive(Clone, Debug)]
pub struct CrabEstimator {
    /// Weight of a new measurement per step, `1 - exp(-dt / tau)`.
    gain: f64,
    /// `crab_limit`, rad.
    limit: f64,
    /// Below this forward speed the estimate is held, m/s.
    min_speed: f64,
    beta: f64,
}

impl CrabEstimator {
    /// The estimator of `params` (its `crab_time_constant`, `crab_limit` and
    /// `speed`) sampled every `dt` seconds, starting at `beta = 0`.
    pub fn new(params: &SinusoidParams, dt: f64) -> Self {
        Self {
            gain: 1.0 - (-dt / params.crab_time_constant).exp(),
            limit: params.crab_limit,
            min_speed: 0.5 * params.speed,
            beta: 0.0,
        }
    }

    /// Takes one measured state `[x, y, psi, u, v, r]` (body velocities over
    /// ground) and returns the new estimate, rad.
    pub fn update(&mut self, measured: &[f64]) -> f64 {
        let (u, v) = (measured[3], measured[4]);
        if u.is_finite() && v.is_finite() && u >= self.min_speed {
            let sideslip = v.atan2(u).clamp(-self.limit, self.limit);
            self.beta += self.gain * (sideslip - self.beta);
        }
        self.beta
    }

    /// The estimate now, rad (`beta = chi - psi`: positive when the velocity
    /// over ground points to port of the heading).
    pub fn beta(&self) -> f64 {
        self.beta
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A steady sideslip is reached as a first-order step response of the
    /// time constant; a larger one is held at the bound; a slow vessel's
    /// measurement is not taken.
    #[test]
    fn the_estimate_is_a_bounded_first_order_lag_of_the_sideslip() {
        let params = SinusoidParams { speed: 1.0, crab_time_constant: 10.0, crab_limit: 0.5, ..Default::default() };
        let mut e = CrabEstimator::new(&params, 0.1);
        let beta = 0.3f64;
        let q = [0.0, 0.0, 0.0, beta.cos(), beta.sin(), 0.0];
        for _ in 0..100 {
            e.update(&q);
        }
        // After one time constant: 1 - 1/e of the way.
        let want = beta * (1.0 - (-1.0f64).exp());
        assert!((e.beta() - want).abs() < 1e-12, "{} against {want}", e.beta());
        for _ in 0..1000 {
            e.update(&[0.0, 0.0, 0.0, 1.0, 5.0, 0.0]);
        }
        assert!(e.beta() <= 0.5 && e.beta() > 0.5 - 1e-3, "{}", e.beta());
        let held = e.beta();
        assert_eq!(e.update(&[0.0, 0.0, 0.0, 0.3, -1.0, 0.0]), held, "below half the path speed");
        assert_eq!(e.update(&[0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0]), held);
    }
}
