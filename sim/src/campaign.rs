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
    /// A heading hold during the excitation (`None`: the hull turns as the
    /// walk's yaw moment and its own dynamics take it; the paper's crew).
    pub heading_hold: Option<HeadingHold>,
}

/// A heading hold under the excitation: a PD yaw moment towards a slowly
/// wandering reference heading, added to the walk's yaw moment and allocated
/// with it. It keeps the walk's surge and sway forces on the body axes
/// they were drawn for: a lightly damped hull with a larger sway than surge
/// mass is turned broadside by its own Munk moment `(m22 - m11) u v`, and
/// then a surge walk drives mostly sway.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingHold {
    /// Bandwidth of the heading loop, rad/s: gains `I w^2` and `2 I w`
    /// (critically damped on the crew's yaw inertia `I`, its own yaw damping
    /// neglected).
    pub bandwidth: f64,
    /// Stationary standard deviation of the reference heading, rad.
    pub wander: f64,
    /// Correlation time of the reference heading, s.
    pub wander_time: f64,
    /// Cut-off of the wave filter, rad/s: the loop acts on the heading, yaw
    /// rate and velocities through a second-order Butterworth low-pass, as a
    /// DP system acts on its observer's low-frequency estimates, so that its
    /// commands do not answer the first-order wave motion. `None`: the raw
    /// measurements.
    pub wave_filter: Option<f64>,
    /// Cancel the crew's hull's Munk moment `(m11 - m22) u v` (from the
    /// filtered velocities), so that a loop slower than that moment's
    /// negative stiffness still holds the heading.
    pub cancel_munk: bool,
}

impl Default for HeadingHold {
    /// A DP system's heading loop: 0.5 rad/s, below the wave band (waves of
    /// 1.6-2.4 rad/s in the diagnosis's cases), on measurements through a
    /// 1.2 rad/s wave filter, with the Munk moment cancelled (at 0.5 rad/s the
    /// loop's stiffness `I w^2` is below that moment's negative stiffness
    /// `(m22 - m11) U^2` on X4 at 0.5 m/s); a reference wandering 0.5 rad over
    /// 20 s. A hold at the wave frequency (2 rad/s on the raw measurements,
    /// this default before) answers the wave moment, and in that closed loop
    /// the commands correlate with a force no family predicts: on X4's whole
    /// truth the diagnosis then named a fake yaw inertia and lost the yaw drag
    /// (the diagnosis chapter, "The heading hold below the wave band").
    fn default() -> Self {
        HeadingHold { bandwidth: 0.5, wander: 0.5, wander_time: 20.0, wave_filter: Some(1.2), cancel_munk: true }
    }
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
            heading_hold: None,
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
    // The heading hold's reference, from its own random source (the walk's and the dither's draws are unchanged).
    let mut hold_rng = StdRng::seed_from_u64(campaign.seed.wrapping_add(0x401d));
    let mut heading_ref = 0.0f64;
    let hold_gains = crew.heading_hold.map(|h| {
        let inertia = crew.hull.mass[2][2];
        (inertia * h.bandwidth.powi(2), 2.0 * inertia * h.bandwidth)
    });
    // The hold's wave filter: one low-pass per signal (heading error, r, u, v).
    let mut filters = crew.heading_hold.and_then(|h| h.wave_filter).map(|cutoff| [LowPass::new(cutoff); 4]);
    // The path is laid out from wherever the excitation left the vessel.
    let mut origin = [0.0; 3];
    for i in 0..steps_excite + steps_track {
        let q = world.measure();
        let f = if i < steps_excite {
            let mut base = excitation.next(dt);
            if let (Some(h), Some((kp, kd))) = (&crew.heading_hold, hold_gains) {
                let w: f64 = StandardNormal.sample(&mut hold_rng);
                heading_ref += -heading_ref / h.wander_time * dt + h.wander * (2.0 / h.wander_time * dt).sqrt() * w;
                let raw = [wrap(heading_ref - q[2]), q[5], q[3], q[4]];
                let [e, r, u, v] = match filters.as_mut() {
                    // The heading error is an angle: filtered as a continuous one, so that
                    // crossing +-pi is not a 2 pi step through the filter (the raw value
                    // itself wherever it is within pi of the filter's state).
                    Some([fe, fr, fu, fv]) => [
                        {
                            let near = (raw[0] - fe.x).abs() <= std::f64::consts::PI;
                            wrap(fe.step(if near { raw[0] } else { fe.x + wrap(raw[0] - fe.x) }, dt))
                        },
                        fr.step(raw[1], dt),
                        fu.step(raw[2], dt),
                        fv.step(raw[3], dt),
                    ],
                    None => raw,
                };
                let mut moment = kp * e - kd * r;
                if h.cancel_munk {
                    moment -= (crew.hull.mass[0][0] - crew.hull.mass[1][1]) * u * v;
                }
                for (k, fk) in base.iter_mut().enumerate() {
                    *fk += tracker.pinv[k][2] * moment;
                }
            }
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

/// A second-order Butterworth low-pass (damping ratio 1/sqrt 2), stepped
/// semi-implicitly in ten substeps per sample: `x'' = wc^2 (input - x) - sqrt(2) wc x'`.
/// It starts at its first input, at rest.
#[derive(Clone, Copy, Debug)]
struct LowPass {
    cutoff: f64,
    x: f64,
    xd: f64,
    started: bool,
}

impl LowPass {
    fn new(cutoff: f64) -> Self {
        LowPass { cutoff, x: 0.0, xd: 0.0, started: false }
    }

    fn step(&mut self, input: f64, dt: f64) -> f64 {
        if !self.started {
            self.x = input;
            self.started = true;
        }
        let (wc, n) = (self.cutoff, 10);
        let h = dt / n as f64;
        for _ in 0..n {
            self.xd += h * (wc * wc * (input - self.x) - std::f64::consts::SQRT_2 * wc * self.xd);
            self.x += h * self.xd;
        }
        self.x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's scenario in calm water: no waves, wind or current.
    fn calm() -> Scenario {
        let mut s = Scenario::paper();
        s.waves.enabled = false;
        s.wind.enabled = false;
        s.current.enabled = false;
        s
    }

    /// The tracking stretch follows the path: in calm water the vessel ends within
    /// half a metre of the reference, and every command respects the bound.
    #[test]
    fn a_campaign_excites_then_tracks() {
        let s = calm();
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

    /// The heading's standard deviation under `hold` by linear theory, on
    /// the yaw loop `I psi'' + (N_r + k_d F) psi' + k_p F psi = N` (`F` the
    /// wave filter's low-pass, 1 without it, and the half-period delay of
    /// holding each command over `dt`), `N` the walk's and the dither's yaw
    /// moments: two independent Ornstein-Uhlenbeck processes (the walk's
    /// 0.6 N m/sqrt(s) at 0.3 1/s, the dither's 1 N per thruster at 0.5 1/s
    /// through the yaw row). The heading's variance is the integral of their
    /// spectra through the loop, computed in the frequency domain.
    fn linear_heading_sd(s: &Scenario, hold: &HeadingHold) -> f64 {
        use num_complex::Complex64 as C;
        let (inertia, w) = (s.vessel.mass[2][2], hold.bandwidth);
        let (kp, kd) = (inertia * w * w, 2.0 * inertia * w);
        let yaw_row = s.vessel.nominal_thrust_matrix()[2].clone();
        let sources = [(0.3, 0.6f64.powi(2) / 0.6), (0.5, yaw_row.iter().map(|b| b * b).sum::<f64>())];
        // var = (1/pi) int_0^inf S(w) |H(iw)|^2 dw, S(w) = 2 g var / (g^2 + w^2).
        let (n, top) = (200_000, 200.0);
        (0..n)
            .map(|i| {
                let om = (i as f64 + 0.5) * top / n as f64;
                let jw = C::new(0.0, om);
                let filter = hold
                    .wave_filter
                    .map_or(C::new(1.0, 0.0), |wc| wc * wc / (jw * jw + std::f64::consts::SQRT_2 * wc * jw + wc * wc));
                let held = (-jw * s.simulation.dt / 2.0).exp();
                let loop_ = inertia * jw * jw + s.vessel.damping[2] * jw + filter * held * (kp + kd * jw);
                let spectrum: f64 = sources.iter().map(|(g, v)| 2.0 * g * v / (g * g + om * om)).sum();
                spectrum / loop_.norm_sqr() * top / n as f64
            })
            .sum::<f64>()
            .sqrt()
            / std::f64::consts::PI.sqrt()
    }

    /// The heading hold against linear theory ([`linear_heading_sd`]): with
    /// the reference held at zero (no wander) on a hull without Munk moment
    /// (`m11 = m22`), a hold on the raw measurements at 2 rad/s and the
    /// default's, 0.5 rad/s through the 1.2 rad/s wave filter. Without the
    /// hold the same hull turns freely, many times further.
    #[test]
    fn the_heading_hold_matches_the_linear_yaw_loop() {
        let mut s = calm();
        s.noise.enabled = false;
        s.vessel.mass = [[12.0, 0.0, 0.0], [0.0, 12.0, 0.0], [0.0, 0.0, 1.5]];
        s.vessel.damping_quadratic = [0.0; 3];
        let c = Campaign { excitation: 600.0, tracking: 0.0, ..Default::default() };
        let mut crew = Crew::paper(6.0, 4);
        crew.hull.mass = s.vessel.mass;
        let sd = |x: &[f64]| {
            let m = x.iter().sum::<f64>() / x.len() as f64;
            (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
        };
        let heading = |r: &Recording| r.samples[100..].iter().map(|x| x.q[2]).collect::<Vec<_>>();
        let raw = HeadingHold { bandwidth: 2.0, wander: 0.0, wave_filter: None, ..HeadingHold::default() };
        let filtered = HeadingHold { wander: 0.0, ..HeadingHold::default() };
        // The slower loop on a yaw inertia of 12 kg m^2, so that its heading
        // stays in the linear range (on 1.5 its theory is 1.6 rad).
        for (hold, inertia) in [(raw, 1.5), (filtered, 12.0)] {
            s.vessel.mass[2][2] = inertia;
            crew.hull.mass = s.vessel.mass;
            crew.heading_hold = None;
            let free = sd(&heading(&record_by(&s, &c, &crew)));
            crew.heading_hold = Some(hold);
            let held = sd(&heading(&record_by(&s, &c, &crew)));
            let expected = linear_heading_sd(&s, &hold);
            assert!(
                (held / expected - 1.0).abs() < 0.1,
                "{hold:?}: heading sd {held} rad, linear theory {expected} rad"
            );
            assert!(free > 5.0 * held, "free heading sd {free} rad against held {held} rad");
        }
    }
}
