//! The classical baseline a dynamic-positioning engineer builds: a Kalman
//! filter on the controller's own model, augmented with disturbance states,
//! whose forecast enters the MPC as a known time-varying force.
//!
//! The filter's state (15 numbers) is
//!
//! - the vessel state `q = [x, y, psi, u, v, r]`;
//! - a slowly varying bias `b = [F_x, F_y, N]`: a world-frame force (current,
//!   wind and wave drift, which are fixed in the world while the vessel
//!   turns) and a yaw moment, each a random walk;
//! - per axis a second-order wave oscillator `(p, w)` with `p' = w`,
//!   `w' = -omega^2 p - 2 zeta omega w + noise` (the form of eq. 24-25), whose
//!   `w` is the first-order wave force of that axis, N (N m for yaw).
//!
//! Over one control period the disturbance `tau = b + w` adds
//! `G(psi) tau` to the model's step, with
//! `G = [dt^2/2 R M^-1 R^T; dt M^-1 R^T]` (`M` the model's mass matrix, `R` the
//! heading rotation): the acceleration it causes, integrated once for the
//! velocities and twice for the pose. The filter linearises the model's RK4
//! step (`PredictionModel::step_jac`, so a residual network is part of the
//! model it filters with), predicts after each applied command, and corrects
//! with each measurement (all six states measured; the heading's innovation
//! is wrapped).
//!
//! **Forecast.** Each step the bias is held and the oscillators are propagated
//! over the horizon (exactly, by their transition matrix); the force of
//! interval `k` (the mean of its ends) is rotated into the body frame at the
//! reference's heading of that stage and enters the plan as the stage offset
//! `G tau_k` (`runtime::Rti::set_stage_offsets`): the MPC plans against the
//! wave it expects, not a force held in the body frame.
//!
//! **Wave frequency.** `omega` starts at [`ObserverConfig::wave_frequency`]
//! and, with [`ObserverConfig::estimate_frequency`], follows the spectral peak
//! of the recent model residual: the world-frame force the measured
//! velocities demand beyond the model's one-step prediction, over the last
//! [`ObserverConfig::frequency_window`] seconds (Hann window, a 0.01 rad/s
//! grid within [`ObserverConfig::frequency_band`]); a peak is accepted when it
//! stands [`ObserverConfig::frequency_prominence`] times above the median.
//!
//! **State estimate.** With [`ObserverConfig::estimate_state`] the MPC starts
//! from the filtered state and the residual's window records it, instead of
//! the raw measurement.

use crate::{Controller, Error, Learning, PredictionModel, Status};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector};

type Vec15 = SVector<f64, 15>;
type Mat15 = SMatrix<f64, 15, 15>;

/// Index of the bias `[F_x, F_y, N]` in the filter state.
const BIAS: usize = 6;
/// Index of the first wave oscillator `(p, w)`; axis `j` is at `WAVE + 2 j`.
const WAVE: usize = 9;

/// Settings of the [`Observed`] controller's filter, with documented defaults.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverConfig {
    /// Whether the wave oscillators are in the filter (without them it is a
    /// bias observer: offset-free on a world-frame force).
    pub waves: bool,
    /// The wave oscillators' natural frequency to start from, rad/s (default
    /// 2.0: waves of about 3 s period, what a small lake has).
    pub wave_frequency: f64,
    /// The oscillators' damping ratio `zeta` (default 0.1, a narrow-band sea).
    pub wave_damping: f64,
    /// Follow the spectral peak of the recent model residual (default true).
    pub estimate_frequency: bool,
    /// Seconds of residual the frequency is estimated from (default 51.2).
    pub frequency_window: f64,
    /// Seconds between frequency estimates (default 10).
    pub frequency_every: f64,
    /// The band the wave frequency is searched in, rad/s (default 0.8-4).
    pub frequency_band: [f64; 2],
    /// How far above the band's median power a peak must stand (default 8: on
    /// white noise, the summed x-y periodogram's bins are Gamma(2)-distributed,
    /// and the largest of the band's ~50 independent bins passes 8x the median
    /// about once in a thousand estimates; at 4x, a third of them did).
    pub frequency_prominence: f64,
    /// White-noise intensity driving each oscillator's force, N/sqrt(s) for
    /// F_x and F_y, N m/sqrt(s) for yaw (default 1, 1, 0.1: tuned on the
    /// paper scenario's seeds 6-10 with sensor noise, at equal thrust against
    /// 0.5 and 2, which is the simulator's own wave intensity: with the paper's
    /// sensors a narrower filter rejects more noise than it loses wave).
    pub wave_noise: [f64; 3],
    /// Random-walk intensity of the bias, N/sqrt(s) and N m/sqrt(s) (default 0.1, 0.1, 0.02).
    pub bias_noise: [f64; 3],
    /// Standard deviation of the model's one-step error per state (pose in m
    /// and rad, velocities in m/s and rad/s; default 1e-4, 1e-4, 1e-4, 2e-3, 2e-3, 2e-3).
    pub model_noise: [f64; 6],
    /// Standard deviation of the measurement noise per state (default the
    /// paper vessel's sensors: 0.01 m, 0.01 m, 0.005 rad, 0.01 m/s, 0.01 m/s, 0.005 rad/s).
    pub measurement_noise: [f64; 6],
    /// The MPC starts from the filtered state, and the residual's window
    /// records it (default true); `false` passes the raw measurement on.
    pub estimate_state: bool,
}

impl Default for ObserverConfig {
    fn default() -> Self {
        Self {
            waves: true,
            wave_frequency: 2.0,
            wave_damping: 0.1,
            estimate_frequency: true,
            frequency_window: 51.2,
            frequency_every: 10.0,
            frequency_band: [0.8, 4.0],
            frequency_prominence: 8.0,
            wave_noise: [1.0, 1.0, 0.1],
            bias_noise: [0.1, 0.1, 0.02],
            model_noise: [1e-4, 1e-4, 1e-4, 2e-3, 2e-3, 2e-3],
            measurement_noise: [0.01, 0.01, 0.005, 0.01, 0.01, 0.005],
            estimate_state: true,
        }
    }
}

impl ObserverConfig {
    /// The bias observer: the same filter without wave oscillators.
    pub fn bias_only() -> Self {
        Self { waves: false, estimate_frequency: false, ..Self::default() }
    }

    /// Checks the settings; the error names the key.
    pub fn check(&self) -> Result<(), Error> {
        let key = |name: &str| format!("observer.{name}");
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::setting(key(name), format!("must be a positive number, found {v}")))
            }
        };
        positive("wave_frequency", self.wave_frequency)?;
        positive("wave_damping", self.wave_damping)?;
        positive("frequency_window", self.frequency_window)?;
        positive("frequency_every", self.frequency_every)?;
        positive("frequency_prominence", self.frequency_prominence)?;
        let [lo, hi] = self.frequency_band;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return Err(Error::setting(
                key("frequency_band"),
                format!("must be [low, high] with 0 < low < high, found [{lo}, {hi}]"),
            ));
        }
        for (name, v) in [("wave_noise", &self.wave_noise[..]), ("bias_noise", &self.bias_noise[..])]
            .into_iter()
            .chain([("model_noise", &self.model_noise[..]), ("measurement_noise", &self.measurement_noise[..])])
        {
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                return Err(Error::setting(key(name), format!("must hold non-negative numbers, found {x}")));
            }
        }
        if self.measurement_noise.iter().any(|x| *x <= 0.0) {
            return Err(Error::setting(key("measurement_noise"), "must be positive (the filter divides by it)"));
        }
        Ok(())
    }

    /// A short description for reports.
    pub fn describe(&self) -> String {
        let waves = if !self.waves {
            "bias only".to_string()
        } else if self.estimate_frequency {
            format!("bias + waves, omega from {} rad/s estimated", self.wave_frequency)
        } else {
            format!("bias + waves at {} rad/s", self.wave_frequency)
        };
        let state = if self.estimate_state { "filtered state" } else { "raw state" };
        format!("Kalman observer: {waves}, {state}")
    }
}

/// The wave frequency from the spectral peak of the recent model residual.
struct FrequencyTracker {
    /// World-frame residual force samples `(F_x, F_y)`, a ring of `len`.
    ring: Vec<[f64; 2]>,
    head: usize,
    filled: usize,
    since: usize,
    every: usize,
    band: [f64; 2],
    prominence: f64,
    dt: f64,
    /// The power on the frequency grid, reused.
    power: Vec<f64>,
    sorted: Vec<f64>,
    /// Accepted estimates.
    estimates: u64,
}

impl FrequencyTracker {
    fn new(cfg: &ObserverConfig, dt: f64) -> Self {
        let len = ((cfg.frequency_window / dt).round() as usize).max(16);
        let grid = (((cfg.frequency_band[1] - cfg.frequency_band[0]) / 0.01).floor() as usize) + 1;
        Self {
            ring: vec![[0.0; 2]; len],
            head: 0,
            filled: 0,
            since: 0,
            every: ((cfg.frequency_every / dt).round() as usize).max(1),
            band: cfg.frequency_band,
            prominence: cfg.frequency_prominence,
            dt,
            power: vec![0.0; grid],
            sorted: vec![0.0; grid],
            estimates: 0,
        }
    }

    /// Adds a sample; returns a new frequency estimate when one is due and clear.
    fn push(&mut self, f: [f64; 2]) -> Option<f64> {
        let len = self.ring.len();
        self.ring[self.head] = f;
        self.head = (self.head + 1) % len;
        self.filled = (self.filled + 1).min(len);
        self.since += 1;
        if self.filled < len || self.since < self.every {
            return None;
        }
        self.since = 0;
        self.peak()
    }

    /// The periodogram's peak over the band (Hann window, mean removed).
    fn peak(&mut self) -> Option<f64> {
        let len = self.ring.len();
        let mut mean = [0.0; 2];
        for s in &self.ring {
            mean[0] += s[0] / len as f64;
            mean[1] += s[1] / len as f64;
        }
        for (g, p) in self.power.iter_mut().enumerate() {
            let omega = self.band[0] + 0.01 * g as f64;
            let (mut re, mut im) = ([0.0; 2], [0.0; 2]);
            for k in 0..len {
                // Oldest first.
                let s = self.ring[(self.head + k) % len];
                let hann = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / (len - 1) as f64).cos();
                let (sin, cos) = (omega * k as f64 * self.dt).sin_cos();
                for a in 0..2 {
                    let v = hann * (s[a] - mean[a]);
                    re[a] += v * cos;
                    im[a] -= v * sin;
                }
            }
            *p = re[0] * re[0] + im[0] * im[0] + re[1] * re[1] + im[1] * im[1];
        }
        let (best, &top) = self.power.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        self.sorted.copy_from_slice(&self.power);
        // Unstable: in place, no allocation in the control step.
        self.sorted.sort_unstable_by(f64::total_cmp);
        let median = self.sorted[self.sorted.len() / 2];
        if !(top > self.prominence * median) {
            return None;
        }
        // Parabolic refinement between the neighbours of the peak.
        let omega = self.band[0] + 0.01 * best as f64;
        let refined = if best > 0 && best + 1 < self.power.len() {
            let (l, c, r) = (self.power[best - 1], top, self.power[best + 1]);
            let den = l - 2.0 * c + r;
            if den < 0.0 {
                omega + 0.01 * 0.5 * (l - r) / den
            } else {
                omega
            }
        } else {
            omega
        };
        self.estimates += 1;
        Some(refined)
    }
}

/// A controller whose MPC plans against a Kalman filter's disturbance
/// forecast, optionally from the filter's state estimate (see the module doc).
pub struct Observed {
    inner: Box<dyn Controller>,
    cfg: ObserverConfig,
    n: usize,
    nu: usize,
    dt: f64,
    mass_inv: Matrix3<f64>,
    mass: Matrix3<f64>,
    omega: f64,
    /// The oscillators' one-period transition matrix at `omega`.
    wave_step: Matrix2<f64>,
    z: Vec15,
    p: Mat15,
    q_noise: Mat15,
    r_noise: SMatrix<f64, 6, 6>,
    started: bool,
    /// The filtered state the last step used (what the window records).
    estimate: [f64; 6],
    /// The last raw measurement and the command applied after it (for the residual).
    last_measured: Option<([f64; 6], Vec<f64>)>,
    offsets: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    q_next: Vec<f64>,
    tracker: FrequencyTracker,
    /// Steps whose model step or forecast failed (the filter then holds its prior).
    model_failures: u64,
}

impl Observed {
    /// Wraps `inner` (which must expose its model and take stage offsets);
    /// `spec` is the controller's spec (its mass matrix, horizon and period).
    pub fn new(inner: Box<dyn Controller>, spec: &codegen::Spec, cfg: ObserverConfig) -> Result<Self, Error> {
        cfg.check()?;
        let mass = Matrix3::from_fn(|i, j| spec.mass[i][j]);
        let mass_inv =
            mass.try_inverse().ok_or_else(|| Error::Mismatch("the spec's mass matrix is singular".to_string()))?;
        let (n, nu, dt) = (spec.horizon, spec.nu(), spec.dt);
        let mut q_noise = Mat15::zeros();
        for i in 0..6 {
            q_noise[(i, i)] = cfg.model_noise[i].powi(2);
        }
        for j in 0..3 {
            q_noise[(BIAS + j, BIAS + j)] = cfg.bias_noise[j].powi(2) * dt;
            // White noise on w' integrated over a period: the (p, w) covariance.
            let s2 = if cfg.waves { cfg.wave_noise[j].powi(2) } else { 0.0 };
            let (pi, wi) = (WAVE + 2 * j, WAVE + 2 * j + 1);
            q_noise[(pi, pi)] = s2 * dt.powi(3) / 3.0;
            q_noise[(pi, wi)] = s2 * dt.powi(2) / 2.0;
            q_noise[(wi, pi)] = s2 * dt.powi(2) / 2.0;
            q_noise[(wi, wi)] = s2 * dt;
        }
        let r_noise =
            SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::from_fn(|i, _| cfg.measurement_noise[i].powi(2)));
        let tracker = FrequencyTracker::new(&cfg, dt);
        let omega = cfg.wave_frequency;
        let mut me = Self {
            inner,
            n,
            nu,
            dt,
            mass_inv,
            mass,
            omega,
            wave_step: Matrix2::identity(),
            z: Vec15::zeros(),
            p: Mat15::zeros(),
            q_noise,
            r_noise,
            started: false,
            estimate: [0.0; 6],
            last_measured: None,
            offsets: vec![0.0; n * 6],
            a: vec![0.0; 36],
            b: vec![0.0; 6 * nu],
            q_next: vec![0.0; 6],
            tracker,
            model_failures: 0,
            cfg,
        };
        me.set_frequency(omega);
        // A probe: the inner controller must expose its model and take offsets.
        let q = [0.0; 6];
        let u = vec![0.0; nu];
        let mut q_next = [0.0; 6];
        if me.inner.require_model()?.step(&q, &u, &mut q_next).is_err() {
            return Err(Error::unsupported(me.inner.name(), crate::Missing::Model));
        }
        me.inner.require_model()?.set_stage_offsets(&vec![0.0; n * 6])?;
        Ok(me)
    }

    /// The filter's current wave frequency, rad/s.
    pub fn wave_frequency(&self) -> f64 {
        self.omega
    }

    /// The filter's estimate of the world-frame bias `[F_x, F_y, N]` and the
    /// wave forces `[F_x, F_y, N]` now.
    pub fn disturbance(&self) -> ([f64; 3], [f64; 3]) {
        let b = [self.z[BIAS], self.z[BIAS + 1], self.z[BIAS + 2]];
        let w = std::array::from_fn(|j| self.z[WAVE + 2 * j + 1]);
        (b, w)
    }

    /// Steps where the model step failed (the filter held its prior).
    pub fn model_failures(&self) -> u64 {
        self.model_failures
    }

    fn set_frequency(&mut self, omega: f64) {
        self.omega = omega;
        let (w2, c) = (omega * omega, 2.0 * self.cfg.wave_damping * omega);
        // The oscillator's continuous matrix [[0, 1], [-w^2, -2 zeta w]], exactly discretised.
        let a = Matrix2::new(0.0, 1.0, -w2, -c) * self.dt;
        self.wave_step = a.exp();
    }

    /// `G(psi)`: the pose and velocity change over one period caused by a
    /// world-frame force `[F_x, F_y, N]` held over it.
    fn disturbance_gain(&self, psi: f64) -> SMatrix<f64, 6, 3> {
        let (s, c) = psi.sin_cos();
        let rot = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let body = self.mass_inv * rot.transpose();
        let pose = rot * body * (0.5 * self.dt * self.dt);
        let vel = body * self.dt;
        let mut g = SMatrix::<f64, 6, 3>::zeros();
        g.fixed_view_mut::<3, 3>(0, 0).copy_from(&pose);
        g.fixed_view_mut::<3, 3>(3, 0).copy_from(&vel);
        g
    }

    /// The disturbance force `b + w` in the filter state.
    fn force(z: &Vec15) -> SVector<f64, 3> {
        SVector::<f64, 3>::from_fn(|j, _| z[BIAS + j] + z[WAVE + 2 * j + 1])
    }

    fn start(&mut self, measured: &[f64; 6]) {
        self.z = Vec15::zeros();
        for i in 0..6 {
            self.z[i] = measured[i];
        }
        self.p = Mat15::zeros();
        for i in 0..6 {
            self.p[(i, i)] = self.cfg.measurement_noise[i].powi(2);
        }
        for j in 0..3 {
            // A few newtons of unknown bias, and a wave of unknown phase.
            let scale = if j < 2 { 1.0 } else { 0.1 };
            self.p[(BIAS + j, BIAS + j)] = (2.0 * scale) * (2.0 * scale);
            if self.cfg.waves {
                let sw = 2.0 * scale;
                self.p[(WAVE + 2 * j, WAVE + 2 * j)] = (sw / self.omega).powi(2);
                self.p[(WAVE + 2 * j + 1, WAVE + 2 * j + 1)] = sw * sw;
            }
        }
        self.started = true;
    }

    /// The measurement update with `y`.
    fn correct(&mut self, y: &[f64; 6]) {
        let mut innov = SVector::<f64, 6>::from_fn(|i, _| y[i] - self.z[i]);
        innov[2] = sim::metrics::wrap(innov[2]);
        let ph = self.p.fixed_view::<15, 6>(0, 0).into_owned();
        let s = self.p.fixed_view::<6, 6>(0, 0).into_owned() + self.r_noise;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = ph * s_inv;
        self.z += k * innov;
        // Joseph form: stays symmetric and positive semi-definite.
        let mut ikh = Mat15::identity();
        let left = ikh.fixed_view::<15, 6>(0, 0) - k;
        ikh.fixed_view_mut::<15, 6>(0, 0).copy_from(&left);
        self.p = ikh * self.p * ikh.transpose() + k * self.r_noise * k.transpose();
    }

    /// The time update over one period with the applied command `f`.
    fn predict(&mut self, f: &[f64]) {
        let q: [f64; 6] = std::array::from_fn(|i| self.z[i]);
        let Some(model) = self.inner.model() else { return };
        if model.step_jac(&q, f, &mut self.q_next, &mut self.a, &mut self.b).is_err() {
            self.model_failures += 1;
            self.p += self.q_noise;
            return;
        }
        let g = self.disturbance_gain(q[2]);
        let tau = Self::force(&self.z);
        let push = g * tau;
        let mut f_mat = Mat15::identity();
        for i in 0..6 {
            for j in 0..6 {
                f_mat[(i, j)] = self.a[i * 6 + j];
            }
        }
        f_mat.fixed_view_mut::<6, 3>(0, BIAS).copy_from(&g);
        let mut next = self.z;
        for i in 0..6 {
            next[i] = self.q_next[i] + push[i];
        }
        if self.cfg.waves {
            for j in 0..3 {
                let (pi, wi) = (WAVE + 2 * j, WAVE + 2 * j + 1);
                for r in 0..6 {
                    f_mat[(r, wi)] = g[(r, j)];
                }
                f_mat.fixed_view_mut::<2, 2>(pi, pi).copy_from(&self.wave_step);
                let pw = self.wave_step * nalgebra::Vector2::new(self.z[pi], self.z[wi]);
                next[pi] = pw[0];
                next[wi] = pw[1];
            }
        }
        self.z = next;
        self.p = f_mat * self.p * f_mat.transpose() + self.q_noise;
    }

    /// The world-frame force the measurement `y` demands beyond the model's
    /// step from the previous measurement: what the frequency is estimated from.
    fn residual_force(&mut self, y: &[f64; 6]) -> Option<[f64; 2]> {
        let (prev, u) = self.last_measured.as_ref()?;
        let mut pred = [0.0; 6];
        if self.inner.model()?.step(prev, u, &mut pred).is_err() {
            return None;
        }
        let dv = nalgebra::Vector3::new(y[3] - pred[3], y[4] - pred[4], y[5] - pred[5]) / self.dt;
        let body = self.mass * dv;
        let (s, c) = prev[2].sin_cos();
        Some([c * body[0] - s * body[1], s * body[0] + c * body[1]])
    }

    /// The step's filter work before the MPC plans: the measurement update
    /// with `x_hat`, the wave frequency, the forecast handed to the model as
    /// stage offsets, and the state the plan starts from.
    fn update(&mut self, x_ref: &[f64], x_hat: &[f64]) -> Result<(), Error> {
        // The filter is the 3-DOF vessel's: six states.
        let x_hat: [f64; 6] =
            x_hat.try_into().map_err(|_| Error::Size { what: "measured state", got: x_hat.len(), expected: 6 })?;
        let finite = x_hat.iter().all(|v| v.is_finite());
        if finite {
            if !self.started {
                self.start(&x_hat);
            } else {
                self.correct(&x_hat);
            }
            if self.cfg.estimate_frequency && self.cfg.waves {
                if let Some(r) = self.residual_force(&x_hat) {
                    if let Some(omega) = self.tracker.push(r) {
                        self.set_frequency(omega);
                    }
                }
            }
        }
        self.forecast(x_ref);
        self.inner.require_model()?.set_stage_offsets(&self.offsets)?;
        self.estimate =
            if self.cfg.estimate_state && self.started && finite { std::array::from_fn(|i| self.z[i]) } else { x_hat };
        Ok(())
    }

    /// The state estimate the last step planned from (the filtered state
    /// with [`ObserverConfig::estimate_state`], else the measurement).
    pub fn estimate(&self) -> [f64; 6] {
        self.estimate
    }

    /// The body-frame acceleration `[surge, sway, yaw]` the forecast adds
    /// over the plan's first period, split into the bias's and the wave
    /// oscillators' parts (zero without waves): `M^-1 R(psi)^T tau` with
    /// `tau` the held bias and the oscillators' mean force over the period,
    /// at the heading `psi` of the filter's state. The velocity rows of the
    /// first stage offset divided by `dt`, when the reference's heading is the
    /// filter's.
    pub fn first_stage_acceleration(&self) -> ([f64; 3], [f64; 3]) {
        let (s, c) = self.z[2].sin_cos();
        let rot = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let body = self.mass_inv * rot.transpose();
        let b = body * SVector::<f64, 3>::from_fn(|j, _| self.z[BIAS + j]);
        let mut w = SVector::<f64, 3>::zeros();
        if self.cfg.waves {
            for j in 0..3 {
                let pw = nalgebra::Vector2::new(self.z[WAVE + 2 * j], self.z[WAVE + 2 * j + 1]);
                w[j] = 0.5 * (pw[1] + (self.wave_step * pw)[1]);
            }
            w = body * w;
        }
        ([b[0], b[1], b[2]], [w[0], w[1], w[2]])
    }

    /// The stage offsets of the forecast, along the references' headings.
    fn forecast(&mut self, x_ref: &[f64]) {
        let b = SVector::<f64, 3>::from_fn(|j, _| self.z[BIAS + j]);
        let mut pw: [nalgebra::Vector2<f64>; 3] =
            std::array::from_fn(|j| nalgebra::Vector2::new(self.z[WAVE + 2 * j], self.z[WAVE + 2 * j + 1]));
        for k in 0..self.n {
            let psi = x_ref.get(k * 6 + 2).copied().unwrap_or(self.z[2]);
            let mut tau = b;
            if self.cfg.waves {
                for (j, s) in pw.iter_mut().enumerate() {
                    let next = self.wave_step * *s;
                    tau[j] += 0.5 * (s[1] + next[1]);
                    *s = next;
                }
            }
            let o = self.disturbance_gain(psi) * tau;
            self.offsets[k * 6..(k + 1) * 6].copy_from_slice(o.as_slice());
        }
    }
}

impl Controller for Observed {
    fn name(&self) -> String {
        // The inner controller's name changes with its weights.
        format!("{} + {}", self.inner.name(), self.cfg.describe())
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        self.update(x_ref, x_hat)?;
        let start = self.estimate;
        self.inner.step(x_ref, u_ref, &start, f)
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        let Ok(x_hat) = <[f64; 6]>::try_from(x_hat) else { return };
        let recorded = if self.cfg.estimate_state { self.estimate } else { x_hat };
        self.inner.applied(&recorded, f);
        if f.len() != self.nu || !self.started {
            return;
        }
        if x_hat.iter().all(|v| v.is_finite()) {
            match &mut self.last_measured {
                Some((q, u)) => {
                    *q = x_hat;
                    u.copy_from_slice(f);
                }
                None => self.last_measured = Some((x_hat, f.to_vec())),
            }
        }
        self.predict(f);
    }
    fn status(&self) -> Status {
        self.inner.status()
    }
    fn model(&mut self) -> Option<&mut dyn PredictionModel> {
        self.inner.model()
    }
    fn model_ref(&self) -> Option<&dyn PredictionModel> {
        self.inner.model_ref()
    }
    fn learning(&mut self) -> Option<&mut dyn Learning> {
        self.inner.learning()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
    fn reference_lead(&self) -> usize {
        self.inner.reference_lead()
    }
}

/// What the observer made of a recorded run, one entry per sample: the
/// state estimate after the sample's measurement, and the body-frame
/// accelerations of its forecast for the period that follows
/// ([`Observed::first_stage_acceleration`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Track {
    /// The filtered state, `[x, y, psi, u, v, r]`.
    pub states: Vec<[f64; 6]>,
    /// The bias's acceleration, `[surge, sway, yaw]`, m/s^2 and rad/s^2.
    pub bias: Vec<[f64; 3]>,
    /// The wave oscillators' acceleration over the period.
    pub waves: Vec<[f64; 3]>,
}

impl Track {
    /// The [`learn::Observation`] that `[train.observer]` asks for: the
    /// estimate as the window's states with `window`, the bias (and the
    /// waves') acceleration as the targets' offset with `target`.
    pub fn observation(&self, training: &learn::ObserverTraining) -> learn::Observation {
        use learn::ObserverTarget as T;
        let disturbance = match training.target {
            T::None => None,
            T::Bias => Some(self.bias.clone()),
            T::BiasWaves => {
                Some(self.bias.iter().zip(&self.waves).map(|(b, w)| std::array::from_fn(|j| b[j] + w[j])).collect())
            }
        };
        learn::Observation { states: training.window.then(|| self.states.clone()), disturbance }
    }
}

/// Runs the filter of [`Observed`] alone over `measured` (the states a
/// vessel's sensors reported and the commands applied after them): each
/// sample is a control step's measurement update and forecast, then the time
/// update with its command, as in the closed loop. The forecast's rotation
/// uses the filter's own heading (there is no reference). `inner` gives the
/// model it filters with (`observer`'s: the spec's model with zero residual
/// weights) and is never asked to plan.
pub fn observe(
    inner: Box<dyn Controller>,
    spec: &codegen::Spec,
    cfg: ObserverConfig,
    measured: &sim::recording::Recording,
) -> Result<Track, Error> {
    let mut o = Observed::new(inner, spec, cfg)?;
    let n = measured.samples.len();
    let mut track = Track { states: Vec::with_capacity(n), bias: Vec::with_capacity(n), waves: Vec::with_capacity(n) };
    for smp in &measured.samples {
        o.update(&[], &smp.q)?;
        track.states.push(o.estimate());
        let (b, w) = o.first_stage_acceleration();
        track.bias.push(b);
        track.waves.push(w);
        o.applied(&smp.q, &smp.f);
    }
    Ok(track)
}

/// `rec` as sensors with Gaussian noise of standard deviation `sd` (per
/// state, `[x, y, psi, u, v, r]`) would have reported it, from a generator
/// seeded with `seed`.
pub fn with_sensor_noise(rec: &sim::recording::Recording, sd: [f64; 6], seed: u64) -> sim::recording::Recording {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut out = rec.clone();
    for smp in &mut out.samples {
        for (q, s) in smp.q.iter_mut().zip(sd) {
            let w: f64 = StandardNormal.sample(&mut rng);
            *q += s * w;
        }
    }
    out
}

/// The observation `[train.observer]` asks for of recording number `index`
/// of a training run: the recording with its sensor noise (seeded `seed +
/// index`), filtered by the deployed observer's default settings on the
/// model of `inner`.
pub fn observe_for_training(
    inner: Box<dyn Controller>,
    spec: &codegen::Spec,
    rec: &sim::recording::Recording,
    training: &learn::ObserverTraining,
    index: u64,
) -> Result<learn::Observation, Error> {
    let measured = with_sensor_noise(rec, training.sensor_noise, training.seed.wrapping_add(index));
    Ok(observe(inner, spec, ObserverConfig::default(), &measured)?.observation(training))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    /// A world-frame force oscillating at a random frequency in white noise
    /// of its own size: the tracker finds the frequency to 0.02 rad/s, and
    /// reports nothing for noise alone.
    #[test]
    fn the_frequency_tracker_finds_a_random_peak_and_not_noise() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let cfg = ObserverConfig::default();
        for _ in 0..20 {
            let omega = rng.random_range(1.2..3.5);
            let (amp, beta, phase) =
                (rng.random_range(0.5..2.0), rng.random_range(-3.0..3.0), rng.random_range(0.0..6.3));
            let noise = Normal::new(0.0, amp).unwrap();
            let mut t = FrequencyTracker::new(&cfg, 0.1);
            let mut found = None;
            for k in 0..2000 {
                let s = amp * (omega * k as f64 * 0.1 + phase).sin();
                let f = [s * f64::cos(beta) + noise.sample(&mut rng), s * f64::sin(beta) + noise.sample(&mut rng)];
                if let Some(w) = t.push(f) {
                    found = Some(w);
                }
            }
            let w = found.expect("a clear peak is reported");
            assert!((w - omega).abs() < 0.02, "found {w}, truth {omega}");
        }
        let mut t = FrequencyTracker::new(&cfg, 0.1);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let reported = (0..5000).filter_map(|_| t.push([noise.sample(&mut rng), noise.sample(&mut rng)])).count();
        // White noise has no peak that prominent, bar a rare one (about 1 in 1000 estimates).
        assert!(reported <= 1, "{reported} of 45 estimates reported on white noise");
    }
}
