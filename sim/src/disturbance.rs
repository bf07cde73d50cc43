//! Environmental disturbances of section V-A, each switchable and seeded.
//!
//! Stochastic differential equations are integrated by Euler-Maruyama at the
//! simulation substep: a white-noise input of spectral density `s^2` becomes
//! `s * sqrt(h) * N(0, 1)` per step of `h` seconds. The wind gusts
//! ([`WindParams::gust_intensity`]) are the exception: their first-order
//! Gauss-Markov process is stepped by its exact discretisation, so that its
//! statistics do not depend on the substep.
//!
//! **Off means untouched.** The features added for held-out scenarios (gusts,
//! [`WindParams::gust_intensity`]; a turning current, [`CurrentParams::turn_rate`])
//! are off by default, and off they draw nothing and add nothing: a scenario
//! without them gives the trajectories it gave before they existed, bit for bit
//! (`sim/tests/unchanged.rs`). The gusts draw from a random stream of their own,
//! so turning them on leaves the waves' and the current's sequences as they were.

use crate::vessel::Environment;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;

/// Waves: the second-order Pierson-Moskowitz approximation with drift (eq. 24-25),
/// one filter for the force, one for the moment.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaveParams {
    /// Whether waves act.
    pub enabled: bool,
    /// Dominant (encounter) frequency `omega_e`, rad/s (small-lake waves: period about 3 s).
    pub frequency: f64,
    /// Damping ratio `lambda_omega` of the filter.
    pub damping_ratio: f64,
    /// Gain `K_omega` of the filter.
    pub gain: f64,
    /// Intensity of the force filter's white noise `omega_F1`, N/s (Table I: 2.0).
    pub force_noise: f64,
    /// Initial force drift `d_F`, N (Table I: 1.0).
    pub force_drift: f64,
    /// Intensity of the force drift's random walk `omega_F2`, N/sqrt(s).
    pub force_drift_noise: f64,
    /// Intensity of the moment filter's white noise `omega_N1`, N m/s (Table I: 0.2).
    pub moment_noise: f64,
    /// Initial moment drift `d_N`, N m (Table I: 0.1).
    pub moment_drift: f64,
    /// Intensity of the moment drift's random walk `omega_N2`, N m/sqrt(s).
    pub moment_drift_noise: f64,
    /// Direction the waves travel towards, `beta_wave`, rad (inertial frame).
    pub direction: f64,
}

impl Default for WaveParams {
    fn default() -> Self {
        Self {
            enabled: true,
            frequency: 2.0,
            damping_ratio: 0.1,
            gain: 1.0,
            force_noise: 2.0,
            force_drift: 1.0,
            force_drift_noise: 0.0,
            moment_noise: 0.2,
            moment_drift: 0.1,
            moment_drift_noise: 0.0,
            direction: std::f64::consts::FRAC_PI_4,
        }
    }
}

/// Wind from the relative wind speed and angle of attack (eq. 26-29), with the
/// coefficient curves `C_X = c_x cos(gamma)`, `C_Y = c_y sin(gamma)`,
/// `C_N = c_n sin(2 gamma)` for the flow angle `gamma` of the relative wind in
/// the body frame (forces along the flow), and the areas of a 0.9 x 0.45 x 0.14 m hull.
///
/// **Gusts** (off by default, `gust_intensity = 0`): the wind speed is
/// `V(t) = max(0, V_w + g(t))` with `g` a zero-mean first-order Gauss-Markov
/// process (Ornstein-Uhlenbeck) of standard deviation `sigma = gust_intensity`
/// and time constant `T = gust_time_constant`,
///
/// ```text
/// dg = -g / T dt + sigma sqrt(2 / T) dW,   E[g(t) g(t + tau)] = sigma^2 exp(-|tau| / T),
/// S_g(omega) = 2 sigma^2 T / (1 + (omega T)^2)   (two-sided, per rad/s; integrates to sigma^2),
/// ```
///
/// a Lorentzian spectrum: flat below the corner frequency `1 / T`, falling at
/// 20 dB per decade above it (a Davenport or Harris spectrum falls at about
/// 16.7 dB per decade, `omega^-5/3`; the first-order filter is the usual simple
/// stand-in for them). `g` starts from its stationary distribution `N(0,
/// sigma^2)` and is stepped exactly, `g+ = a g + sigma sqrt(1 - a^2) N(0, 1)` with
/// `a = exp(-h / T)`, from a random stream of its own. The direction stays
/// `direction`; only the speed gusts. The clip at 0 (a gust cannot blow the
/// wind backwards) raises the mean speed above `V_w` when `sigma` is comparable
/// to `V_w`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindParams {
    /// Whether wind acts.
    pub enabled: bool,
    /// Wind speed `V_w`, m/s (Table I: 4.1).
    pub speed: f64,
    /// Direction the wind blows towards, `beta_wind`, rad.
    pub direction: f64,
    /// Air density `rho_a`, kg/m^3.
    pub air_density: f64,
    /// Frontal projected area `A_FW`, m^2 (0.45 m x 0.14 m).
    pub frontal_area: f64,
    /// Lateral projected area `A_LW`, m^2 (0.90 m x 0.14 m).
    pub lateral_area: f64,
    /// Length overall `L_OA`, m.
    pub length: f64,
    /// Peak surge coefficient `c_x`.
    pub cx: f64,
    /// Peak sway coefficient `c_y`.
    pub cy: f64,
    /// Peak yaw coefficient `c_n`.
    pub cn: f64,
    /// Standard deviation `sigma` of the gust speed `g`, m/s (0 = steady wind, the default).
    pub gust_intensity: f64,
    /// Time constant `T` of the gusts' Gauss-Markov process, s (their correlation time).
    pub gust_time_constant: f64,
}

impl Default for WindParams {
    fn default() -> Self {
        Self {
            enabled: true,
            speed: 4.1,
            direction: -std::f64::consts::FRAC_PI_2,
            air_density: 1.225,
            frontal_area: 0.45 * 0.14,
            lateral_area: 0.90 * 0.14,
            length: 0.90,
            cx: 0.5,
            cy: 0.7,
            cn: 0.08,
            gust_intensity: 0.0,
            gust_time_constant: 5.0,
        }
    }
}

/// Current: a first-order Gauss-Markov speed (eq. 30) along a direction
/// (eq. 31), entering the dynamics through the relative velocity.
///
/// Table I's current varies fast around its mean (`mu = 1.8` 1/s). A slowly
/// varying current is the same process with a small `mu` (e.g. 0.02 1/s, a
/// 50 s correlation time), and optionally a direction that wanders too: a
/// first-order Gauss-Markov offset from `direction` with rate
/// `direction_mu` and intensity `direction_noise` (both 0 by default, a fixed direction).
///
/// A current that **turns** steadily is `turn_rate` (rad/s, 0 by default): the
/// direction at time `t` is `direction + turn_rate t` (plus the wandering
/// offset), `t` counted from the start of the run. A `[[change]]` of
/// `current_direction` replaces `direction`, and the turn goes on from there:
/// `current_direction + turn_rate t` with the same `t`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurrentParams {
    /// Whether the current acts.
    pub enabled: bool,
    /// `mu_c`, 1/s (Table I: 1.8).
    pub mu: f64,
    /// White-noise intensity `omega_c` (Table I: 1.0). The stationary standard
    /// deviation of the speed around its mean is `omega_c / sqrt(2 mu_c)`.
    pub noise: f64,
    /// Mean speed the process relaxes to, m/s.
    pub mean: f64,
    /// Speed limits, m/s (Fossen's implementation bounds the process).
    pub limits: [f64; 2],
    /// Direction the current flows towards, `beta_c`, rad (the mean direction when it wanders).
    pub direction: f64,
    /// Rate of the direction's Gauss-Markov offset, 1/s.
    pub direction_mu: f64,
    /// White-noise intensity of the direction's offset, rad/sqrt(s); its
    /// stationary standard deviation is `direction_noise / sqrt(2 direction_mu)`.
    pub direction_noise: f64,
    /// Rate at which the direction turns, rad/s (positive: counter-clockwise, towards +psi).
    pub turn_rate: f64,
}

impl Default for CurrentParams {
    fn default() -> Self {
        Self {
            enabled: true,
            mu: 1.8,
            noise: 1.0,
            mean: 0.05,
            limits: [0.0, 0.15],
            direction: 0.5,
            direction_mu: 0.0,
            direction_noise: 0.0,
            turn_rate: 0.0,
        }
    }
}

/// All disturbances, with their states and random sources.
#[derive(Clone, Debug)]
pub struct Disturbances {
    /// Wave parameters.
    pub waves: WaveParams,
    /// Wind parameters.
    pub wind: WindParams,
    /// Current parameters.
    pub current: CurrentParams,
    wave_force: [f64; 3],
    wave_moment: [f64; 3],
    current_speed: f64,
    current_direction_offset: f64,
    rng: StdRng,
    /// The gust speed `g`, m/s.
    gust: f64,
    /// The gusts' own random stream (drawn from only when gusts are on).
    gust_rng: StdRng,
    /// Time since the start, s (the turning current's clock).
    time: f64,
}

/// Seed of the gusts' stream from the disturbances' seed: a stream apart from
/// the one the waves and the current draw from.
fn gust_seed(seed: u64) -> u64 {
    seed.rotate_left(29) ^ 0x6a09_e667_f3bc_c908
}

/// One step of the wave filter `[x1, x2, drift]` under white noise.
fn wave_step(x: &mut [f64; 3], p: &WaveParams, noise: f64, drift_noise: f64, h: f64, rng: &mut StdRng) {
    let w: f64 = StandardNormal.sample(rng);
    let wd: f64 = StandardNormal.sample(rng);
    let (we, l) = (p.frequency, p.damping_ratio);
    let x1 = x[0] + h * x[1];
    let x2 = x[1] + h * (-we * we * x[0] - 2.0 * l * we * x[1]) + p.gain * noise * h.sqrt() * w;
    x[0] = x1;
    x[1] = x2;
    x[2] += drift_noise * h.sqrt() * wd;
}

impl Disturbances {
    /// The disturbances with their initial states, seeded.
    pub fn new(waves: WaveParams, wind: WindParams, current: CurrentParams, seed: u64) -> Self {
        let (df, dn, vc) = (waves.force_drift, waves.moment_drift, current.mean);
        let mut gust_rng = StdRng::seed_from_u64(gust_seed(seed));
        // The stationary start: no transient in the gusts' statistics.
        let gust = if wind.enabled && wind.gust_intensity > 0.0 {
            let w: f64 = StandardNormal.sample(&mut gust_rng);
            wind.gust_intensity * w
        } else {
            0.0
        };
        Disturbances {
            waves,
            wind,
            current,
            wave_force: [0.0, 0.0, df],
            wave_moment: [0.0, 0.0, dn],
            current_speed: vc,
            current_direction_offset: 0.0,
            rng: StdRng::seed_from_u64(seed),
            gust,
            gust_rng,
            time: 0.0,
        }
    }

    /// The gust speed `g` now, m/s (0 without gusts): what the wind speed
    /// deviates from `wind.speed` by, before the clip at 0.
    pub fn gust(&self) -> f64 {
        self.gust
    }

    /// The wind speed acting now, m/s: `max(0, speed + g)` with gusts, `speed` without.
    pub fn wind_speed(&self) -> f64 {
        if self.wind.gust_intensity > 0.0 {
            (self.wind.speed + self.gust).max(0.0)
        } else {
            self.wind.speed
        }
    }

    /// The wave drifts `[d_F, d_N]` now, N and N m: their initial values, moved by
    /// the random walks of `force_drift_noise` and `moment_drift_noise`.
    pub fn wave_drift(&self) -> [f64; 2] {
        [self.wave_force[2], self.wave_moment[2]]
    }

    /// Time the disturbances have been stepped for, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The current speed `V_c` now.
    pub fn current_speed(&self) -> f64 {
        self.current_speed
    }

    /// The direction the current flows towards now, rad.
    pub fn current_direction(&self) -> f64 {
        let d = self.current.direction + self.current_direction_offset;
        // Added only when turning, so that a fixed direction is the same number as before.
        if self.current.turn_rate != 0.0 {
            d + self.current.turn_rate * self.time
        } else {
            d
        }
    }

    /// The forces and current acting on a vessel at `q` now (eq. 25, 26-29, 31).
    pub fn environment(&self, q: &[f64; 6]) -> Environment {
        let psi = q[2];
        let mut env = Environment::default();
        if self.waves.enabled {
            let f = self.wave_force[1] + self.wave_force[2];
            let n = self.wave_moment[1] + self.wave_moment[2];
            let a = self.waves.direction - psi;
            env.tau[0] += f * a.cos();
            env.tau[1] += f * a.sin();
            env.tau[2] += n;
        }
        if self.wind.enabled {
            let w = &self.wind;
            let a = w.direction - psi;
            let speed = self.wind_speed();
            let (urw, vrw) = (speed * a.cos() - q[3], speed * a.sin() - q[4]);
            let v2 = urw * urw + vrw * vrw;
            let gamma = vrw.atan2(urw);
            let qd = 0.5 * w.air_density * v2;
            env.tau[0] += qd * w.cx * gamma.cos() * w.frontal_area;
            env.tau[1] += qd * w.cy * gamma.sin() * w.lateral_area;
            env.tau[2] += qd * w.cn * (2.0 * gamma).sin() * w.lateral_area * w.length;
        }
        if self.current.enabled {
            let a = self.current_direction() - psi;
            env.current = [self.current_speed * a.cos(), self.current_speed * a.sin()];
        }
        env
    }

    /// Advances the stochastic states by `h` seconds.
    pub fn step(&mut self, h: f64) {
        if self.waves.enabled {
            let p = self.waves.clone();
            wave_step(&mut self.wave_force, &p, p.force_noise, p.force_drift_noise, h, &mut self.rng);
            wave_step(&mut self.wave_moment, &p, p.moment_noise, p.moment_drift_noise, h, &mut self.rng);
        }
        if self.current.enabled {
            let c = &self.current;
            let w: f64 = StandardNormal.sample(&mut self.rng);
            let v = self.current_speed + h * (-c.mu * (self.current_speed - c.mean)) + c.noise * h.sqrt() * w;
            self.current_speed = v.clamp(c.limits[0], c.limits[1]);
            // Drawn only when the direction wanders, so that a fixed direction
            // leaves every other random sequence as it was.
            if c.direction_noise > 0.0 {
                let w: f64 = StandardNormal.sample(&mut self.rng);
                let d = self.current_direction_offset;
                self.current_direction_offset = d - h * c.direction_mu * d + c.direction_noise * h.sqrt() * w;
            }
        }
        if self.wind.enabled && self.wind.gust_intensity > 0.0 {
            let (sigma, tc) = (self.wind.gust_intensity, self.wind.gust_time_constant);
            let a = (-h / tc).exp();
            let w: f64 = StandardNormal.sample(&mut self.gust_rng);
            self.gust = a * self.gust + sigma * (1.0 - a * a).sqrt() * w;
        }
        self.time += h;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn off() -> (WaveParams, WindParams, CurrentParams) {
        (
            WaveParams { enabled: false, ..Default::default() },
            WindParams { enabled: false, ..Default::default() },
            CurrentParams { enabled: false, ..Default::default() },
        )
    }

    /// The Gauss-Markov current's stationary variance is `omega^2 / (2 mu)`.
    #[test]
    fn current_has_its_stationary_variance() {
        let (w, wi, _) = off();
        let c = CurrentParams { noise: 0.02, limits: [-10.0, 10.0], mean: 0.0, ..Default::default() };
        let mut d = Disturbances::new(w, wi, c.clone(), 7);
        let h = 0.01;
        let (mut s, mut s2, mut n) = (0.0, 0.0, 0.0);
        for i in 0..2_000_000 {
            d.step(h);
            if i > 1000 {
                let v = d.current_speed();
                s += v;
                s2 += v * v;
                n += 1.0;
            }
        }
        let var = s2 / n - (s / n).powi(2);
        let expected = c.noise * c.noise / (2.0 * c.mu);
        assert!((var / expected - 1.0).abs() < 0.05, "variance {var:e} vs {expected:e}");
        assert!((s / n).abs() < 0.005);
    }

    /// The wave filter's output `x2` has the variance of a second-order
    /// resonator driven by white noise, `K^2 s^2 / (4 lambda omega_e)`, and its
    /// spectrum peaks at `omega_e`.
    #[test]
    fn wave_filter_variance_and_peak_frequency() {
        let p = WaveParams { force_drift: 0.0, ..Default::default() };
        let (_, wi, c) = off();
        let mut d = Disturbances::new(p.clone(), wi, CurrentParams { enabled: false, ..c }, 11);
        let h = 0.001;
        let n = 1 << 21;
        let mut xs = Vec::with_capacity(n);
        for _ in 0..n + 20_000 {
            d.step(h);
            xs.push(d.wave_force[1]);
        }
        let xs = &xs[20_000..];
        let var = xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64;
        let expected = p.gain.powi(2) * p.force_noise.powi(2) / (4.0 * p.damping_ratio * p.frequency);
        assert!((var / expected - 1.0).abs() < 0.1, "variance {var} vs {expected}");
        // Spectrum by averaged periodograms of decimated blocks; find the peak.
        let dec: Vec<f64> = xs.chunks(50).map(|c| c.iter().sum::<f64>() / c.len() as f64).collect();
        let dt = h * 50.0;
        let block = 1024;
        let mut best = (0.0, 0.0);
        for k in 1..block / 8 {
            let omega = 2.0 * std::f64::consts::PI * k as f64 / (block as f64 * dt);
            let mut power = 0.0;
            for b in dec.chunks_exact(block) {
                let (mut re, mut im) = (0.0, 0.0);
                for (i, x) in b.iter().enumerate() {
                    let a = omega * i as f64 * dt;
                    re += x * a.cos();
                    im += x * a.sin();
                }
                power += re * re + im * im;
            }
            if power > best.1 {
                best = (omega, power);
            }
        }
        assert!((best.0 - p.frequency).abs() < 0.15, "spectral peak at {} rad/s", best.0);
    }

    /// Wind on a vessel at rest, heading into the wind: pure surge drag `1/2 rho V^2 c_x A_FW`
    /// pointing downwind; beam wind: pure sway force.
    #[test]
    fn wind_forces_for_head_and_beam_wind() {
        let (w, _, c) = off();
        let wind = WindParams::default();
        let d = Disturbances::new(w, wind.clone(), c, 1);
        let q = [0.0, 0.0, wind.direction, 0.0, 0.0, 0.0];
        let env = d.environment(&q);
        let qd = 0.5 * wind.air_density * wind.speed * wind.speed;
        assert!((env.tau[0] - qd * wind.cx * wind.frontal_area).abs() < 1e-12);
        assert!(env.tau[1].abs() < 1e-12 && env.tau[2].abs() < 1e-12);
        let q = [0.0, 0.0, wind.direction - std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
        let env = d.environment(&q);
        assert!(env.tau[0].abs() < 1e-12);
        assert!((env.tau[1] - qd * wind.cy * wind.lateral_area).abs() < 1e-12);
    }

    /// The gust speed of a long run against the analytic first-order
    /// Gauss-Markov values: mean 0, standard deviation `sigma`, and the
    /// autocorrelation `exp(-tau / T)` at `tau = T / 2, T, 2 T`. Sampled at 0.05 s
    /// over 2 * 10^5 s (50,000 correlation times; the sampling errors are
    /// about 0.5 % of `sigma` and 0.005 in the correlation).
    #[test]
    fn gusts_have_the_gauss_markov_statistics() {
        let (waves, _, current) = off();
        let wind = WindParams { gust_intensity: 1.3, gust_time_constant: 4.0, ..Default::default() };
        let mut d = Disturbances::new(waves, wind.clone(), current, 5);
        let h = 0.05;
        let n = 4_000_000;
        let mut g = Vec::with_capacity(n);
        for _ in 0..n {
            g.push(d.gust());
            d.step(h);
        }
        let mean = g.iter().sum::<f64>() / n as f64;
        let var = g.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let sigma = wind.gust_intensity;
        assert!(mean.abs() < 0.05 * sigma, "mean {mean}");
        assert!((var.sqrt() / sigma - 1.0).abs() < 0.025, "std {} vs {sigma}", var.sqrt());
        for lag_s in [2.0, 4.0, 8.0] {
            let lag = (lag_s / h) as usize;
            let c = g[..n - lag].iter().zip(&g[lag..]).map(|(a, b)| (a - mean) * (b - mean)).sum::<f64>()
                / (n - lag) as f64;
            let rho = c / var;
            let expected = (-lag_s / wind.gust_time_constant).exp();
            assert!((rho - expected).abs() < 0.03, "autocorrelation at {lag_s} s: {rho} vs {expected}");
        }
        // The stationary start: the first samples of many seeds have the stationary spread
        // (sampling error 0.35 %).
        let first: Vec<f64> =
            (0..40_000).map(|seed| Disturbances::new(off().0, wind.clone(), off().2, seed).gust()).collect();
        let s0 = (first.iter().map(|x| x * x).sum::<f64>() / first.len() as f64).sqrt();
        assert!((s0 / sigma - 1.0).abs() < 0.02, "initial spread {s0}");
    }

    /// With gusts the wind force is the steady wind's at the gusting speed
    /// `max(0, V_w + g)`, eq. 26-29 unchanged otherwise.
    #[test]
    fn gusty_wind_is_the_steady_wind_at_the_gust_speed() {
        let (waves, _, current) = off();
        let wind = WindParams { speed: 1.0, gust_intensity: 1.5, gust_time_constant: 2.0, ..Default::default() };
        let mut d = Disturbances::new(waves.clone(), wind.clone(), current.clone(), 9);
        let q = [0.3, -0.2, 0.7, 0.25, -0.05, 0.1];
        let mut clipped = 0;
        for _ in 0..2000 {
            d.step(0.01);
            let speed = (wind.speed + d.gust()).max(0.0);
            clipped += usize::from(speed == 0.0);
            assert_eq!(d.wind_speed(), speed);
            let steady = WindParams { speed, gust_intensity: 0.0, ..wind.clone() };
            let reference = Disturbances::new(waves.clone(), steady, current.clone(), 1);
            assert_eq!(d.environment(&q), reference.environment(&q));
        }
        assert!(clipped > 0, "a 1.5 m/s gust on 1 m/s wind stalls it sometimes");
    }

    /// Gusts draw from their own stream: the waves and the current evolve
    /// exactly as without gusts; and without gusts the wind speed is `speed`.
    #[test]
    fn gusts_leave_the_other_random_sequences_alone() {
        let current = CurrentParams { direction_noise: 0.1, direction_mu: 0.1, ..Default::default() };
        let waves = WaveParams { force_drift_noise: 0.2, ..Default::default() };
        let steady = WindParams::default();
        let gusty = WindParams { gust_intensity: 1.0, ..Default::default() };
        let mut a = Disturbances::new(waves.clone(), steady, current.clone(), 3);
        let mut b = Disturbances::new(waves, gusty, current, 3);
        for _ in 0..5000 {
            a.step(0.01);
            b.step(0.01);
            assert_eq!((a.wave_force, a.wave_moment), (b.wave_force, b.wave_moment));
            assert_eq!((a.current_speed, a.current_direction()), (b.current_speed, b.current_direction()));
            assert_eq!((a.gust(), a.wind_speed()), (0.0, a.wind.speed));
        }
        assert!(b.gust() != 0.0);
    }

    /// A turning current's direction after `T` seconds is `direction + turn_rate T`,
    /// and the body-frame current is the speed along it; without a turn it stays put.
    #[test]
    fn a_turning_current_turns_at_its_rate() {
        let (waves, wind, _) = off();
        for turn_rate in [0.01, -0.0037, 0.0] {
            let c = CurrentParams { turn_rate, ..Default::default() };
            let mut d = Disturbances::new(waves.clone(), wind.clone(), c.clone(), 2);
            let h = 0.01;
            for k in 1..=18_000 {
                d.step(h);
                if k % 3000 == 0 {
                    let t = k as f64 * h;
                    let expected = c.direction + turn_rate * t;
                    assert!((d.current_direction() - expected).abs() < 1e-9, "{} vs {expected}", d.current_direction());
                    let psi = 0.4;
                    let env = d.environment(&[0.0, 0.0, psi, 0.0, 0.0, 0.0]);
                    let (s, co) = (expected - psi).sin_cos();
                    let v = d.current_speed();
                    assert!((env.current[0] - v * co).abs() < 1e-9 && (env.current[1] - v * s).abs() < 1e-9);
                }
            }
            assert!((d.time() - 180.0).abs() < 1e-9);
            if turn_rate == 0.0 {
                assert_eq!(d.current_direction(), c.direction);
            }
        }
    }

    /// The slowly drifting wave drift (`force_drift_noise`, `moment_drift_noise`)
    /// is a random walk: its increments over 1 s are independent with variance
    /// `omega^2 * 1 s` (checked on 2 * 10^4 increments, errors about 1 %), and the
    /// drift acts in the wave force of the environment.
    #[test]
    fn the_wave_drift_is_a_random_walk() {
        let p = WaveParams { force_drift_noise: 0.3, moment_drift_noise: 0.04, ..Default::default() };
        let (_, wind, current) = off();
        let mut d = Disturbances::new(p.clone(), wind, current, 13);
        let (h, per) = (0.01, 100);
        let (mut force, mut moment) = (vec![d.wave_force[2]], vec![d.wave_moment[2]]);
        for k in 1..=20_000 * per {
            d.step(h);
            if k % per == 0 {
                force.push(d.wave_force[2]);
                moment.push(d.wave_moment[2]);
            }
        }
        for (x, omega) in [(&force, p.force_drift_noise), (&moment, p.moment_drift_noise)] {
            let inc: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
            let n = inc.len() as f64;
            let mean = inc.iter().sum::<f64>() / n;
            let var = inc.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            assert!((var / (omega * omega) - 1.0).abs() < 0.04, "increment variance {var} vs {}", omega * omega);
            let lag1 = inc.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / (n - 1.0) / var;
            assert!(lag1.abs() < 0.03, "increments correlated: {lag1}");
        }
        let env = d.environment(&[0.0, 0.0, p.direction, 0.0, 0.0, 0.0]);
        assert!((env.tau[0] - (d.wave_force[1] + d.wave_force[2])).abs() < 1e-12);
        assert!((env.tau[2] - (d.wave_moment[1] + d.wave_moment[2])).abs() < 1e-12);
    }
}
