//! Excitation inputs for identification and pre-training (eq. 32).
//!
//! - random: each control period a fresh command, uniform within the bounds;
//! - random walk: a body-frame force that wanders, `tau' = w_tau - gamma tau`,
//!   mapped to the thrusters through the pseudo-inverse of B and clipped;
//!   optionally with a dither in the null space of B for layouts with more
//!   thrusters than independent directions ([`Excitation::with_null_dither`]).

use crate::allocation::ThrustMatrix;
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
    pinv: Vec<[f64; 3]>,
    tau: [f64; 3],
    rng: StdRng,
    /// The null-space dither: its projector `I - B^+ B`, standard deviation (N)
    /// and correlation time (s), with its own random source and state.
    dither: Option<NullDither>,
}

#[derive(Clone, Debug)]
struct NullDither {
    projector: Vec<Vec<f64>>,
    sd: f64,
    correlation_time: f64,
    state: Vec<f64>,
    rng: StdRng,
}

/// The pseudo-inverse `B^+` (K rows of 3) of a 3 x K allocation matrix: the
/// least-squares, least-norm allocation, for underactuated layouts too
/// ([`crate::allocation::pseudo_inverse`]).
pub fn pseudo_inverse(b: &ThrustMatrix) -> Vec<[f64; 3]> {
    crate::allocation::pseudo_inverse(b)
}

impl Excitation {
    /// An excitation for thrusters with allocation `b` (3 x K) and bounds `±bound`.
    pub fn new(kind: Kind, b: &ThrustMatrix, bound: f64, seed: u64) -> Self {
        Self { kind, bound, pinv: pseudo_inverse(b), tau: [0.0; 3], rng: StdRng::seed_from_u64(seed), dither: None }
    }

    /// Adds a dither in the null space of `b`: a per-thruster Ornstein-Uhlenbeck
    /// process of standard deviation `sd` (N) and correlation time
    /// `correlation_time` (s), projected by `I - B^+ B` so it moves the thrusters
    /// against each other without changing the body force `B f` (before the
    /// clip to the bounds). The allocation `B^+ tau` alone always splits a force
    /// between redundant thrusters in one ratio, so no recording could tell them
    /// apart; only where K > rank B is there anything to dither. Its random
    /// source is its own (seeded from `seed`), so the rest of the excitation is
    /// the one without it.
    pub fn with_null_dither(mut self, b: &ThrustMatrix, sd: f64, correlation_time: f64, seed: u64) -> Self {
        let nu = b[0].len();
        self.dither = Some(NullDither {
            projector: crate::allocation::null_space_projector(b),
            sd,
            correlation_time,
            state: vec![0.0; nu],
            rng: StdRng::seed_from_u64(seed),
        });
        self
    }

    /// The thruster count K.
    pub fn nu(&self) -> usize {
        self.pinv.len()
    }

    /// The command for the next period of `dt` seconds (K numbers).
    pub fn next(&mut self, dt: f64) -> Vec<f64> {
        let nu = self.nu();
        let mut f: Vec<f64> = match self.kind {
            Kind::Random => (0..nu).map(|_| self.rng.random_range(-self.bound..=self.bound)).collect(),
            Kind::RandomWalk { intensity, decay } => {
                for i in 0..3 {
                    let w: f64 = StandardNormal.sample(&mut self.rng);
                    self.tau[i] += -decay * self.tau[i] * dt + intensity[i] * dt.sqrt() * w;
                }
                (0..nu).map(|k| (0..3).map(|j| self.pinv[k][j] * self.tau[j]).sum()).collect()
            }
        };
        if let Some(d) = &mut self.dither {
            // dz = -z / T dt + sd sqrt(2 / T) dW: stationary standard deviation `sd`.
            let t = d.correlation_time;
            for z in d.state.iter_mut() {
                let w: f64 = StandardNormal.sample(&mut d.rng);
                *z += -*z / t * dt + d.sd * (2.0 / t * dt).sqrt() * w;
            }
            for (k, fk) in f.iter_mut().enumerate() {
                *fk += (0..nu).map(|j| d.projector[k][j] * d.state[j]).sum::<f64>();
            }
        }
        match self.kind {
            // Uniform draws are already within the bounds.
            Kind::Random if self.dither.is_none() => f,
            _ => f.into_iter().map(|x| x.clamp(-self.bound, self.bound)).collect(),
        }
    }
}

/// Drives `scenario`'s simulator from rest with the excitation `kind` (commands
/// within `±bound`, allocated through the experimenter's thrust matrix `b`, the
/// controller spec's, whose thruster count must be the scenario vessel's) for
/// `seconds`, and returns what the sensors and the command log recorded (an
/// error when that is too short to be a recording).
///
/// # Panics
///
/// If `b`'s thruster count is not the scenario vessel's (see [`crate::scenario::Simulator::step`]).
pub fn record(
    scenario: &crate::scenario::Scenario,
    b: &ThrustMatrix,
    kind: Kind,
    bound: f64,
    seconds: f64,
    seed: u64,
) -> Result<crate::recording::Recording, crate::recording::RecordingError> {
    record_with(scenario, Excitation::new(kind, b, bound, seed), seconds)
}

/// [`record`] with an excitation built by the caller (for instance one
/// [`Excitation::with_null_dither`]).
pub fn record_with(
    scenario: &crate::scenario::Scenario,
    mut ex: Excitation,
    seconds: f64,
) -> Result<crate::recording::Recording, crate::recording::RecordingError> {
    let mut world = crate::scenario::Simulator::new(scenario, [0.0; 6]);
    let dt = scenario.simulation.dt;
    let steps = (seconds / dt).round() as usize;
    let mut samples = Vec::with_capacity(steps);
    for k in 0..steps {
        let q = world.measure();
        let f = ex.next(dt);
        world.step(&f);
        samples.push(crate::recording::Sample { t: k as f64 * dt, q, f });
    }
    crate::recording::Recording::new(samples)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> ThrustMatrix {
        crate::vessel::thrust_matrix(0.45, 0.9).map(|r| r.to_vec())
    }

    #[test]
    fn pseudo_inverse_is_a_right_inverse() {
        let b = paper();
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
        let b = paper();
        for kind in [Kind::Random, Kind::RandomWalk { intensity: [3.0, 3.0, 0.5], decay: 0.2 }] {
            let mut e = Excitation::new(kind, &b, 6.0, 3);
            let cmds: Vec<Vec<f64>> = (0..500).map(|_| e.next(0.1)).collect();
            assert!(cmds.iter().flatten().all(|f| f.abs() <= 6.0));
            let spread = cmds.iter().map(|c| c[0]).fold(f64::NEG_INFINITY, f64::max)
                - cmds.iter().map(|c| c[0]).fold(f64::INFINITY, f64::min);
            assert!(spread > 1.0, "{kind:?} barely moves: {spread}");
        }
    }
}
