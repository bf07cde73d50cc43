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

/// How the crew drives a vessel other than the paper's, beyond what
/// [`Campaign`] says: per-thruster command limits, the hull its tracking
/// feedforward and gains assume, and the scale of its excitation.
/// [`Crew::paper`] is what [`record`] uses.
#[derive(Clone, Debug, PartialEq)]
pub struct Crew {
    /// Lowest command of each thruster, N.
    pub lower: Vec<f64>,
    /// Highest command of each thruster, N.
    pub upper: Vec<f64>,
    /// The hull the tracker's feedforward uses; its PD gains scale with this
    /// hull's inertia against Table I's "Model" (the paper's gains at 1).
    pub hull: VesselParams,
    /// The excitation's random walk (eq. 32).
    pub walk: Kind,
    /// Stationary standard deviation of the per-thruster dither, N.
    pub dither: f64,
    /// Line-of-sight distance of the tracker, m: on a layout without sway
    /// authority (a twin-propeller boat) the sway error is steered out, the
    /// heading aiming at the path with the angle `atan(e_y / L)`. `None`: no
    /// line of sight (the paper's crew; a sway error the layout cannot push
    /// out is left to the damping).
    pub lookahead: Option<f64>,
}

impl Crew {
    /// The paper's crew: `±bound` on each of `nu` thrusters, Table I's "Model"
    /// hull, the walk [`Kind::WALK`] and a 1 N dither.
    pub fn paper(bound: f64, nu: usize) -> Crew {
        Crew {
            lower: vec![-bound; nu],
            upper: vec![bound; nu],
            hull: VesselParams::table_i_model(),
            walk: Kind::WALK,
            dither: 1.0,
            lookahead: None,
        }
    }
}

/// The tracking stretch's controller: feedforward of the crew's hull plus a
/// body-frame PD on pose errors, allocated through `B+`. It needs no model
/// beyond the crew's hull; its only job is to follow the path roughly.
struct Tracker {
    path: Sinusoid,
    hull: VesselParams,
    b: ThrustMatrix,
    pinv: Vec<[f64; 3]>,
    /// The PD gains' scale per axis (the crew's hull against Table I's "Model").
    scale: [f64; 3],
    /// Line-of-sight distance, m (`None` with sway authority).
    lookahead: Option<f64>,
}

impl Tracker {
    fn command(&self, t: f64, q: &[f64; 6], lower: &[f64], upper: &[f64]) -> Vec<f64> {
        let r = self.path.state(t);
        let hull = &self.hull;
        let ff = self.path.feedforward(t, &hull.mass, &hull.damping, &hull.damping_quadratic, &self.b);
        let (s, c) = q[2].sin_cos();
        let (ex, ey) = (r[0] - q[0], r[1] - q[1]);
        let mut e_body = [c * ex + s * ey, -s * ex + c * ey, wrap(r[2] - q[2])];
        if let Some(l) = self.lookahead {
            e_body[2] = wrap(e_body[2] + (e_body[1] / l).atan());
        }
        let gains_p = [8.0 * self.scale[0], 8.0 * self.scale[1], 3.0 * self.scale[2]];
        let gains_d = [10.0 * self.scale[0], 10.0 * self.scale[1], 1.5 * self.scale[2]];
        let tau: [f64; 3] = std::array::from_fn(|i| gains_p[i] * e_body[i] + gains_d[i] * (r[3 + i] - q[3 + i]));
        (0..self.pinv.len())
            .map(|k| {
                let fb: f64 = (0..3).map(|j| self.pinv[k][j] * tau[j]).sum();
                (ff[k] + fb).clamp(lower[k], upper[k])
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
    let nu = campaign
        .thrust_matrix
        .as_ref()
        .map_or_else(|| scenario.vessel.nominal_thrust_matrix()[0].len(), |b| b[0].len());
    record_by(scenario, campaign, &Crew::paper(campaign.bound, nu))
}

/// [`record`] by the crew `crew`: its limits (`campaign.bound` is not used),
/// hull and excitation scale.
///
/// # Panics
///
/// If `campaign.thrust_matrix` has another thruster count than the scenario's
/// vessel, or `crew`'s limits another count than the thrust matrix.
pub fn record_by(scenario: &Scenario, campaign: &Campaign, crew: &Crew) -> Recording {
    let dt = scenario.simulation.dt;
    let b = campaign.thrust_matrix.clone().unwrap_or_else(|| scenario.vessel.nominal_thrust_matrix());
    assert!(crew.lower.len() == b[0].len() && crew.upper.len() == b[0].len(), "one limit per thruster");
    let (lower, upper) = (&crew.lower, &crew.upper);
    // The walk is clipped to the widest limit, then each command to its own.
    let bound = lower.iter().chain(upper.iter()).fold(0.0f64, |m, x| m.max(x.abs()));
    let mut excitation = Excitation::new(crew.walk, &b, bound, campaign.seed);
    // Per-thruster Ornstein-Uhlenbeck dither, standard deviation `crew.dither`, correlation time 2 s.
    let mut rng = StdRng::seed_from_u64(campaign.seed.wrapping_add(0x5eed));
    let mut dither = vec![0.0; b[0].len()];
    let steps_excite = (campaign.excitation / dt).round() as usize;
    let steps_track = (campaign.tracking / dt).round() as usize;
    let path = Sinusoid::new(scenario.reference.clone(), campaign.tracking + 1.0);
    let model = VesselParams::table_i_model();
    let scale = std::array::from_fn(|i| crew.hull.mass[i][i] / model.mass[i][i]);
    let tracker = Tracker {
        path,
        hull: crew.hull.clone(),
        pinv: crate::excitation::pseudo_inverse(&b),
        b,
        scale,
        lookahead: crew.lookahead,
    };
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
                .enumerate()
                .map(|(k, (&base, dither))| {
                    let w: f64 = StandardNormal.sample(&mut rng);
                    *dither += -0.5 * *dither * dt + crew.dither * dt.sqrt() * w;
                    (base + *dither).clamp(lower[k], upper[k])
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
            tracker.command(t, &local, lower, upper)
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
