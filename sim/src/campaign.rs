//! Recording campaigns: what a crew does on the water to collect data for
//! identification, run in the simulator so that the truth is known.
//!
//! A campaign is a stretch of random-walk excitation (eq. 32), which visits
//! every speed, yaw rate, heading and thrust level, with an independent
//! dither on each thruster (allocation through `B+` alone would always split
//! a yaw moment between the thruster pairs in one ratio, so no recording
//! could tell their moment arms or efficiencies apart), followed by a stretch of
//! tracking the paper's sinusoid with a simple feedback controller, the
//! operating regime the MPC will later see. The vessel starts at rest, the
//! measurements carry the scenario's noise, and the commands are clipped to the
//! thrust bound, as a real log would be.

use crate::allocation::ThrustMatrix;
use crate::excitation::{Excitation, Kind};
use crate::metrics::wrap;
use crate::recording::{Recording, Sample};
use crate::reference::Sinusoid;
use crate::scenario::{Scenario, Simulator};
use crate::vessel::VesselParams;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// What to record.
#[derive(Clone, Debug, PartialEq)]
pub struct Campaign {
    /// Seconds of random-walk excitation at the start.
    pub excitation: f64,
    /// Seconds of sinusoid tracking after it.
    pub tracking: f64,
    /// Thrust bound of every thruster, N.
    pub bound: f64,
    /// Seed of the excitation (the scenario's seed drives the disturbances and noise).
    pub seed: u64,
    /// The thrust matrix the crew allocates through (3 x K, K the scenario
    /// vessel's thrusters); `None`: the nominal one of the scenario's layout,
    /// eq. 2 with the model's a = 0.45 m, b = 0.90 m for the paper's vessel
    /// (whatever its true `a` and `b`), the layout's own `B` otherwise.
    pub thrust_matrix: Option<ThrustMatrix>,
}

impl Default for Campaign {
    /// Three minutes: 120 s of excitation, 60 s of tracking, the paper's 6 N bound.
    fn default() -> Self {
        Campaign { excitation: 120.0, tracking: 60.0, bound: 6.0, seed: 1, thrust_matrix: None }
    }
}

/// The tracking stretch's controller: feedforward of the nominal hull plus a
/// body-frame PD on pose errors, allocated through `B+`. It needs no model
/// beyond Table I's "Model" rows; its only job is to follow the path roughly.
struct Tracker {
    path: Sinusoid,
    /// Table I's "Model" hull.
    hull: VesselParams,
    b: ThrustMatrix,
    pinv: Vec<[f64; 3]>,
}

impl Tracker {
    fn command(&self, t: f64, q: &[f64; 6], bound: f64) -> Vec<f64> {
        let r = self.path.state(t);
        let hull = &self.hull;
        let ff = self.path.feedforward(t, &hull.mass, &hull.damping, &hull.damping_quadratic, &self.b);
        let (s, c) = q[2].sin_cos();
        let (ex, ey) = (r[0] - q[0], r[1] - q[1]);
        let e_body = [c * ex + s * ey, -s * ex + c * ey, wrap(r[2] - q[2])];
        let gains_p = [8.0, 8.0, 3.0];
        let gains_d = [10.0, 10.0, 1.5];
        let tau: [f64; 3] = std::array::from_fn(|i| gains_p[i] * e_body[i] + gains_d[i] * (r[3 + i] - q[3 + i]));
        (0..self.pinv.len())
            .map(|k| {
                let fb: f64 = (0..3).map(|j| self.pinv[k][j] * tau[j]).sum();
                (ff[k] + fb).clamp(-bound, bound)
            })
            .collect()
    }
}

/// Runs `campaign` in `scenario`'s world and returns what the sensors and the
/// command log recorded, one sample per control period.
///
/// # Panics
///
/// If `campaign.thrust_matrix` has another thruster count than the scenario's vessel.
pub fn record(scenario: &Scenario, campaign: &Campaign) -> Recording {
    let dt = scenario.simulation.dt;
    let hull = VesselParams::table_i_model();
    let b = campaign.thrust_matrix.clone().unwrap_or_else(|| scenario.vessel.nominal_thrust_matrix());
    let mut excitation = Excitation::new(Kind::WALK, &b, campaign.bound, campaign.seed);
    // Per-thruster Ornstein-Uhlenbeck dither, standard deviation 1 N, correlation time 2 s.
    let mut rng = StdRng::seed_from_u64(campaign.seed.wrapping_add(0x5eed));
    let mut dither = vec![0.0; b[0].len()];
    let steps_excite = (campaign.excitation / dt).round() as usize;
    let steps_track = (campaign.tracking / dt).round() as usize;
    let path = Sinusoid::new(scenario.reference.clone(), campaign.tracking + 1.0);
    let tracker = Tracker { path, hull, pinv: crate::excitation::pseudo_inverse(&b), b };
    let mut world = Simulator::new(scenario, [0.0; 6]);
    let mut samples = Vec::with_capacity(steps_excite + steps_track);
    // The path is laid out from wherever the excitation left the vessel.
    let mut origin = [0.0; 3];
    for i in 0..steps_excite + steps_track {
        let q = world.measure();
        let f = if i < steps_excite {
            let base = excitation.next(dt);
            base.iter()
                .zip(dither.iter_mut())
                .map(|(&base, dither)| {
                    let w: f64 = StandardNormal.sample(&mut rng);
                    *dither += -0.5 * *dither * dt + dt.sqrt() * w;
                    (base + *dither).clamp(-campaign.bound, campaign.bound)
                })
                .collect()
        } else {
            if i == steps_excite {
                origin = [world.state()[0], world.state()[1], 0.0];
            }
            let t = (i - steps_excite) as f64 * dt;
            let mut local = q;
            local[0] -= origin[0];
            local[1] -= origin[1];
            tracker.command(t, &local, campaign.bound)
        };
        world.step(&f);
        samples.push(Sample { t: i as f64 * dt, q, f });
    }
    Recording::new(samples).expect("a simulated log is regular and finite")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tracking stretch follows the path: in calm water the vessel ends within
    /// half a metre of the reference, and every command respects the bound.
    #[test]
    fn a_campaign_excites_then_tracks() {
        let mut s = Scenario::paper();
        s.waves.enabled = false;
        s.wind.enabled = false;
        s.current.enabled = false;
        let c = Campaign { excitation: 30.0, tracking: 40.0, ..Default::default() };
        let rec = record(&s, &c);
        assert_eq!(rec.samples.len(), 700);
        assert!(rec.samples.iter().all(|x| x.f.iter().all(|f| f.abs() <= 6.0)));
        let spread = rec.samples[..300].iter().map(|x| x.q[3]).fold(0.0f64, |m, u| m.max(u.abs()));
        assert!(spread > 0.2, "the excitation moves the vessel: max |u| = {spread}");
        let last = rec.samples.last().unwrap();
        let origin = [rec.samples[300].q[0], rec.samples[300].q[1]];
        let path = Sinusoid::new(s.reference.clone(), 41.0);
        let r = path.state(last.t - 30.0);
        let d = ((last.q[0] - origin[0] - r[0]).powi(2) + (last.q[1] - origin[1] - r[1]).powi(2)).sqrt();
        assert!(d < 0.5, "tracking error at the end {d} m");
    }
}
