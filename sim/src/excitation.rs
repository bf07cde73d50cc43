//! Excitation inputs for identification and pre-training (eq. 32).
//!
//! - random: each control period a fresh command, uniform within the bounds;
//! - random walk: a body-frame force that wanders, `tau' = w_tau - gamma tau`,
//!   mapped to the thrusters through the pseudo-inverse of B and clipped.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// Which excitation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    /// `u = w_u`, uniform in the bounds every period.
    Random,
    /// `u = B^+ tau`, `tau' = w_tau - gamma tau` (eq. 32).
    RandomWalk {
        /// Intensity of `w_tau` per axis, N/sqrt(s) (N m/sqrt(s) for yaw).
        intensity: [f64; 3],
        /// Decay `gamma`, 1/s.
        decay: f64,
    },
}

impl Kind {
    /// The random walk of `asv excite --kind walk`, the pretraining dataset's
    /// walk runs and the identification campaign: 3 N/sqrt(s) in surge and
    /// sway and 0.6 N m/sqrt(s) in yaw, decaying at 0.3/s. The force wanders
    /// on a 3.3 s time scale (`1 / decay`) with a stationary spread
    /// (`intensity / sqrt(2 decay)`) of 3.9 N per axis and 0.77 N m in yaw,
    /// the scale of the paper vessel's 6 N thrust bounds.
    pub const WALK: Kind = Kind::RandomWalk { intensity: [3.0, 3.0, 0.6], decay: 0.3 };
}

/// An excitation source.
#[derive(Clone, Debug)]
pub struct Excitation {
    kind: Kind,
    bound: f64,
    pinv: [[f64; 3]; 4],
    tau: [f64; 3],
    rng: StdRng,
}

/// `B^+ = B' (B B')^-1` of a 3 x 4 allocation matrix.
pub fn pseudo_inverse(b: &[[f64; 4]; 3]) -> [[f64; 3]; 4] {
    let mut bbt = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            bbt[i][j] = (0..4).map(|k| b[i][k] * b[j][k]).sum();
        }
    }
    let inv = crate::vessel::inverse3(&bbt).expect("a thruster layout spanning surge, sway and yaw");
    let mut out = [[0.0; 3]; 4];
    for k in 0..4 {
        for j in 0..3 {
            out[k][j] = (0..3).map(|i| b[i][k] * inv[i][j]).sum();
        }
    }
    out
}

impl Excitation {
    /// An excitation for thrusters with allocation `b` and bounds `±bound`.
    pub fn new(kind: Kind, b: &[[f64; 4]; 3], bound: f64, seed: u64) -> Self {
        Self { kind, bound, pinv: pseudo_inverse(b), tau: [0.0; 3], rng: StdRng::seed_from_u64(seed) }
    }

    /// The command for the next period of `dt` seconds.
    pub fn next(&mut self, dt: f64) -> [f64; 4] {
        match self.kind {
            Kind::Random => std::array::from_fn(|_| self.rng.random_range(-self.bound..=self.bound)),
            Kind::RandomWalk { intensity, decay } => {
                for i in 0..3 {
                    let w: f64 = StandardNormal.sample(&mut self.rng);
                    self.tau[i] += -decay * self.tau[i] * dt + intensity[i] * dt.sqrt() * w;
                }
                std::array::from_fn(|k| {
                    let f: f64 = (0..3).map(|j| self.pinv[k][j] * self.tau[j]).sum();
                    f.clamp(-self.bound, self.bound)
                })
            }
        }
    }
}

/// Drives `scenario`'s simulator from rest with the excitation `kind` (commands
/// within `±bound`, allocated through the paper's nominal thruster layout) for
/// `seconds`, and returns what the sensors and the command log recorded (an
/// error when that is too short to be a recording).
pub fn record(
    scenario: &crate::scenario::Scenario,
    kind: Kind,
    bound: f64,
    seconds: f64,
    seed: u64,
) -> Result<crate::recording::Recording, crate::recording::RecordingError> {
    let b = crate::vessel::thrust_matrix(0.45, 0.90);
    let mut ex = Excitation::new(kind, &b, bound, seed);
    let mut world = crate::scenario::Simulator::new(scenario, [0.0; 6]);
    let dt = scenario.simulation.dt;
    let steps = (seconds / dt).round() as usize;
    let mut samples = Vec::with_capacity(steps);
    for k in 0..steps {
        let q = world.measure();
        let f = ex.next(dt);
        samples.push(crate::recording::Sample { t: k as f64 * dt, q, f: f.to_vec() });
        world.step(&f);
    }
    crate::recording::Recording::new(samples)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pseudo_inverse_is_a_right_inverse() {
        let b = crate::vessel::thrust_matrix(0.45, 0.9);
        let p = pseudo_inverse(&b);
        for i in 0..3 {
            for j in 0..3 {
                let v: f64 = (0..4).map(|k| b[i][k] * p[k][j]).sum();
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn excitations_stay_in_bounds_and_move() {
        let b = crate::vessel::thrust_matrix(0.45, 0.9);
        for kind in [Kind::Random, Kind::RandomWalk { intensity: [3.0, 3.0, 0.5], decay: 0.2 }] {
            let mut e = Excitation::new(kind, &b, 6.0, 3);
            let cmds: Vec<[f64; 4]> = (0..500).map(|_| e.next(0.1)).collect();
            assert!(cmds.iter().flatten().all(|f| f.abs() <= 6.0));
            let spread = cmds.iter().map(|c| c[0]).fold(f64::NEG_INFINITY, f64::max)
                - cmds.iter().map(|c| c[0]).fold(f64::INFINITY, f64::min);
            assert!(spread > 1.0, "{kind:?} barely moves: {spread}");
        }
    }
}
