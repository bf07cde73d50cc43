//! Environmental disturbances of section V-A, each switchable and seeded.
//!
//! Stochastic differential equations are integrated by Euler-Maruyama at the
//! simulation substep: a white-noise input of spectral density `s^2` becomes
//! `s * sqrt(h) * N(0, 1)` per step of `h` seconds.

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
        Disturbances {
            waves,
            wind,
            current,
            wave_force: [0.0, 0.0, df],
            wave_moment: [0.0, 0.0, dn],
            current_speed: vc,
            current_direction_offset: 0.0,
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// The current speed `V_c` now.
    pub fn current_speed(&self) -> f64 {
        self.current_speed
    }

    /// The direction the current flows towards now, rad.
    pub fn current_direction(&self) -> f64 {
        self.current.direction + self.current_direction_offset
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
            let (urw, vrw) = (w.speed * a.cos() - q[3], w.speed * a.sin() - q[4]);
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
}
