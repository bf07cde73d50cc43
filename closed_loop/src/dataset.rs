//! Pretraining datasets (section V-B): many simulator runs over disturbance
//! combinations, with the excitations of eq. 32 and closed-loop tracking.
//!
//! Run `i` of a dataset uses the scenario seed `seed + i` and draws its waves,
//! wind and current (intensities from [`Ranges`], directions uniform on the
//! circle) and, for tracking runs, the reference and start offset, from a
//! generator seeded by that seed. Its kind cycles through [`DatasetConfig::kinds`]:
//!
//! - `walk`: the random walk through `B+` of eq. 32;
//! - `random`: a fresh uniform command each period (eq. 32, `u = w_u`);
//! - `track`: the nominal MPC following a sinusoid, with an Ornstein-Uhlenbeck
//!   dither on each thruster so the data shows how the residual depends on the
//!   thrust. This is the regime the learned MPC will see.
//!
//! The evaluation seeds of `asv compare` (1-5 by default) lie far below the
//! default base seed 1000, and [`Manifest::scenario_seeds`] records every seed
//! used, so an overlap is detected rather than assumed away.

use crate::{run, Controller, Error, RunOptions, Status};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use sim::excitation::Kind;
use sim::recording::Recording;
use sim::scenario::Scenario;
use std::f64::consts::PI;
use std::path::Path;

/// What drives a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunKind {
    /// Random walk excitation through `B+` (eq. 32).
    Walk,
    /// Uniform random commands (eq. 32).
    Random,
    /// The nominal MPC tracking a sinusoid, with thrust dither.
    Track,
}

/// Ranges the disturbances and references are drawn from, uniformly. Each is `[low, high]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ranges {
    /// Wave force noise intensity omega_F1, N/s (Table I: 2.0).
    pub wave_force_noise: [f64; 2],
    /// Wave drift force d_F, N (Table I: 1.0).
    pub wave_force_drift: [f64; 2],
    /// Wave moment noise omega_N1, N m/s (Table I: 0.2).
    pub wave_moment_noise: [f64; 2],
    /// Wave drift moment d_N, N m (Table I: 0.1).
    pub wave_moment_drift: [f64; 2],
    /// Wind speed V_w, m/s (Table I: 4.1).
    pub wind_speed: [f64; 2],
    /// Mean current speed, m/s (paper scenario: 0.05).
    pub current_mean: [f64; 2],
    /// Current noise omega_c (Table I: 1.0).
    pub current_noise: [f64; 2],
    /// Sinusoid amplitude of tracking runs, m (paper: 1.0).
    pub reference_amplitude: [f64; 2],
    /// Sinusoid wavelength of tracking runs, m (paper: 10).
    pub reference_wavelength: [f64; 2],
    /// Speed along the sinusoid, m/s (paper: 0.2).
    pub reference_speed: [f64; 2],
    /// Start offset from the reference, m (paper: 0.5).
    pub start_offset: [f64; 2],
}

impl Default for Ranges {
    fn default() -> Self {
        Self {
            wave_force_noise: [0.0, 3.0],
            wave_force_drift: [0.0, 1.5],
            wave_moment_noise: [0.0, 0.3],
            wave_moment_drift: [0.0, 0.15],
            wind_speed: [0.0, 6.0],
            current_mean: [0.0, 0.1],
            current_noise: [0.5, 1.5],
            reference_amplitude: [0.5, 1.5],
            reference_wavelength: [8.0, 12.0],
            reference_speed: [0.15, 0.3],
            start_offset: [0.0, 0.7],
        }
    }
}

/// A dataset's recipe (`[dataset]` of a TOML file; every key has a default).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    /// Number of runs.
    pub runs: usize,
    /// Seconds per run.
    pub duration: f64,
    /// Scenario seed of run 0; run `i` uses `seed + i`.
    pub seed: u64,
    /// Run kinds, cycled over the runs.
    pub kinds: Vec<RunKind>,
    /// Standard deviation of the per-thruster dither of tracking runs, N (correlation time 2 s).
    pub dither: f64,
    /// Intensity of the walk runs' body-force random walk (eq. 32), surge and
    /// sway N/sqrt(s), yaw N m/sqrt(s). The default is the paper vessel's
    /// ([`Kind::WALK`]); scale it with the vessel's thrust, or the walk is lost
    /// under a large vessel's bounds or clipped by a small one's.
    pub walk_intensity: [f64; 3],
    /// Decay of that walk, 1/s (its time scale is `1 / walk_decay`).
    pub walk_decay: f64,
    /// Disturbance and reference ranges.
    pub ranges: Ranges,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            runs: 400,
            duration: 60.0,
            seed: 1000,
            kinds: vec![RunKind::Track, RunKind::Track, RunKind::Walk, RunKind::Track, RunKind::Track, RunKind::Random],
            dither: 0.5,
            walk_intensity: WALK_INTENSITY,
            walk_decay: WALK_DECAY,
            ranges: Ranges::default(),
        }
    }
}

/// [`Kind::WALK`]'s intensity, the default of `walk_intensity`.
const WALK_INTENSITY: [f64; 3] = match Kind::WALK {
    Kind::RandomWalk { intensity, .. } => intensity,
    Kind::Random => [0.0; 3],
};

/// [`Kind::WALK`]'s decay, the default of `walk_decay`.
const WALK_DECAY: f64 = match Kind::WALK {
    Kind::RandomWalk { decay, .. } => decay,
    Kind::Random => 1.0,
};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    dataset: DatasetConfig,
}

impl DatasetConfig {
    /// Parses a TOML file's text (`[dataset]` and `[dataset.ranges]`); errors name the file, line and column.
    pub fn parse(src: &str, file: &str) -> Result<Self, Error> {
        let f: File = toml::from_str(src).map_err(|e| Error::Parse(format!("{file}: {e}")))?;
        f.dataset.check().map_err(|e| e.in_file(file))?;
        Ok(f.dataset)
    }

    fn check(&self) -> Result<(), Error> {
        if self.runs == 0 {
            return Err(Error::setting("dataset.runs", "must be at least 1"));
        }
        if !(self.duration >= 10.0 && self.duration.is_finite()) {
            return Err(Error::setting("dataset.duration", format!("must be at least 10 s, found {}", self.duration)));
        }
        if self.kinds.is_empty() {
            return Err(Error::setting("dataset.kinds", "must name at least one of \"walk\", \"random\", \"track\""));
        }
        if !(self.dither >= 0.0 && self.dither.is_finite()) {
            return Err(Error::setting("dataset.dither", format!("must be >= 0, found {}", self.dither)));
        }
        if !self.walk_intensity.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(Error::setting(
                "dataset.walk_intensity",
                format!(
                    "must be three numbers >= 0 (surge, sway N/sqrt(s), yaw N m/sqrt(s)), found {:?}",
                    self.walk_intensity
                ),
            ));
        }
        if !(self.walk_decay > 0.0 && self.walk_decay.is_finite()) {
            return Err(Error::setting("dataset.walk_decay", format!("must be > 0 (1/s), found {}", self.walk_decay)));
        }
        let r = &self.ranges;
        for (name, [lo, hi]) in [
            ("wave_force_noise", r.wave_force_noise),
            ("wave_force_drift", r.wave_force_drift),
            ("wave_moment_noise", r.wave_moment_noise),
            ("wave_moment_drift", r.wave_moment_drift),
            ("wind_speed", r.wind_speed),
            ("current_mean", r.current_mean),
            ("current_noise", r.current_noise),
            ("reference_amplitude", r.reference_amplitude),
            ("reference_wavelength", r.reference_wavelength),
            ("reference_speed", r.reference_speed),
            ("start_offset", r.start_offset),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                return Err(Error::setting(
                    format!("dataset.ranges.{name}"),
                    format!("must be [low, high] with 0 <= low <= high, found [{lo}, {hi}]"),
                ));
            }
        }
        if r.reference_wavelength[0] <= 0.0 || r.reference_speed[0] <= 0.0 {
            return Err(Error::setting("dataset.ranges.reference_wavelength and reference_speed", "must be positive"));
        }
        Ok(())
    }

    /// The scenario seeds the runs use.
    pub fn scenario_seeds(&self) -> Vec<u64> {
        (0..self.runs as u64).map(|i| self.seed + i).collect()
    }
}

/// One run as recorded in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Recording file, relative to the dataset folder.
    pub file: String,
    /// Scenario seed (disturbances, start offset, excitation).
    pub seed: u64,
    /// What drove it.
    pub kind: RunKind,
    /// The drawn conditions: `[wave force noise, wave drift, wave direction, wind speed,
    /// wind direction, current mean, current direction]`.
    pub conditions: Conditions,
}

/// The conditions a run drew.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Conditions {
    /// omega_F1, N/s.
    pub wave_force_noise: f64,
    /// d_F, N.
    pub wave_force_drift: f64,
    /// beta_wave, rad.
    pub wave_direction: f64,
    /// V_w, m/s.
    pub wind_speed: f64,
    /// beta_wind, rad.
    pub wind_direction: f64,
    /// Mean current speed, m/s.
    pub current_mean: f64,
    /// beta_c, rad.
    pub current_direction: f64,
}

/// `dataset.json`: what a dataset folder holds and how it was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The recipe.
    pub config: DatasetConfig,
    /// Every run.
    pub runs: Vec<RunInfo>,
    /// Every scenario seed used (for the evaluation's disjointness check).
    pub scenario_seeds: Vec<u64>,
}

impl Manifest {
    /// Reads `DIR/dataset.json`.
    pub fn load(dir: &Path) -> Result<Self, Error> {
        let path = dir.join("dataset.json");
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::Parse(format!("{}: {e}", path.display())))
    }
}

fn draw(rng: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// The scenario of run `i`: `base` with the drawn conditions.
pub fn run_scenario(base: &Scenario, cfg: &DatasetConfig, i: usize) -> (Scenario, RunKind, Conditions) {
    let seed = cfg.seed + i as u64;
    let kind = cfg.kinds[i % cfg.kinds.len()];
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0xda7a_5e7);
    let r = &cfg.ranges;
    let mut s = base.clone();
    s.simulation.seed = seed;
    s.simulation.duration = cfg.duration;
    s.waves.force_noise = draw(&mut rng, r.wave_force_noise);
    s.waves.force_drift = draw(&mut rng, r.wave_force_drift);
    s.waves.moment_noise = draw(&mut rng, r.wave_moment_noise);
    s.waves.moment_drift = draw(&mut rng, r.wave_moment_drift);
    s.waves.direction = rng.random_range(-PI..PI);
    s.wind.speed = draw(&mut rng, r.wind_speed);
    s.wind.direction = rng.random_range(-PI..PI);
    s.current.mean = draw(&mut rng, r.current_mean);
    s.current.noise = draw(&mut rng, r.current_noise);
    s.current.direction = rng.random_range(-PI..PI);
    s.current.limits[1] = s.current.limits[1].max(s.current.mean * 2.0);
    s.reference.amplitude = draw(&mut rng, r.reference_amplitude);
    s.reference.wavelength = draw(&mut rng, r.reference_wavelength);
    s.reference.speed = draw(&mut rng, r.reference_speed);
    s.simulation.start_offset = draw(&mut rng, r.start_offset);
    let c = Conditions {
        wave_force_noise: s.waves.force_noise,
        wave_force_drift: s.waves.force_drift,
        wave_direction: s.waves.direction,
        wind_speed: s.wind.speed,
        wind_direction: s.wind.direction,
        current_mean: s.current.mean,
        current_direction: s.current.direction,
    };
    (s, kind, c)
}

/// A controller whose commands carry a per-thruster Ornstein-Uhlenbeck dither
/// (standard deviation `sigma`, correlation time 2 s), clipped to the bounds.
struct Dithered {
    inner: Box<dyn Controller>,
    sigma: f64,
    /// Each input's dither (an Ornstein-Uhlenbeck process).
    state: Vec<f64>,
    rng: rand::rngs::StdRng,
    dt: f64,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Controller for Dithered {
    fn name(&self) -> String {
        format!("{} with {} N dither", self.inner.name(), self.sigma)
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        self.inner.step(x_ref, u_ref, x_hat, f)?;
        let tau = 2.0;
        for (k, fk) in f.iter_mut().enumerate().take(self.state.len()) {
            let w: f64 = StandardNormal.sample(&mut self.rng);
            self.state[k] += -self.state[k] / tau * self.dt + self.sigma * (2.0 * self.dt / tau).sqrt() * w;
            *fk = (*fk + self.state[k]).clamp(self.lower[k], self.upper[k]);
        }
        Ok(())
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        self.inner.applied(x_hat, f);
    }
    fn status(&self) -> Status {
        self.inner.status()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
}

/// Records run `i` of `cfg`. `spec` is the tracking controller's spec (its
/// feedforward shapes the reference inputs) and `controller` makes that controller.
pub fn record_run(
    spec: &codegen::Spec,
    base: &Scenario,
    cfg: &DatasetConfig,
    i: usize,
    controller: &(dyn Fn() -> Result<Box<dyn Controller>, Error> + Sync),
) -> Result<(Recording, RunInfo), Error> {
    let (scenario, kind, conditions) = run_scenario(base, cfg, i);
    let seed = scenario.simulation.seed;
    let bound = spec.input_upper.iter().chain(spec.input_lower.iter()).fold(f64::INFINITY, |m, v| m.min(v.abs()));
    let rec = match kind {
        RunKind::Track => {
            let inner = controller()?;
            let mut c = Dithered {
                inner,
                sigma: cfg.dither,
                state: vec![0.0; spec.nu()],
                rng: rand::rngs::StdRng::seed_from_u64(seed ^ 0xd17e),
                dt: spec.dt,
                lower: spec.input_lower.clone(),
                upper: spec.input_upper.clone(),
            };
            run(spec, &scenario, &mut c, RunOptions::default())?.recording
        }
        RunKind::Walk | RunKind::Random => {
            let ex_kind = if kind == RunKind::Walk {
                Kind::RandomWalk { intensity: cfg.walk_intensity, decay: cfg.walk_decay }
            } else {
                Kind::Random
            };
            // The experimenter allocates through the spec's B, on the scenario's vessel.
            crate::check_thrusters(spec, &scenario)?;
            sim::excitation::record(&scenario, &spec.thrust_matrix, ex_kind, bound, cfg.duration, seed)?
        }
    };
    let info = RunInfo { file: format!("run_{i:04}.csv"), seed, kind, conditions };
    Ok((rec, info))
}

/// Records every run of `cfg` in parallel (rayon) into `out` as CSV recordings
/// plus `dataset.json`; `progress` is called once per finished run.
pub fn generate(
    spec: &codegen::Spec,
    base: &Scenario,
    cfg: &DatasetConfig,
    out: &Path,
    controller: &(dyn Fn() -> Result<Box<dyn Controller>, Error> + Sync),
    progress: &(dyn Fn() + Sync),
) -> Result<Manifest, Error> {
    use rayon::prelude::*;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let runs: Vec<RunInfo> = (0..cfg.runs)
        .into_par_iter()
        .map(|i| {
            let (rec, info) = record_run(spec, base, cfg, i, controller)?;
            rec.save(&out.join(&info.file))?;
            progress();
            Ok(info)
        })
        .collect::<Result<_, Error>>()?;
    let manifest = Manifest { config: cfg.clone(), scenario_seeds: runs.iter().map(|r| r.seed).collect(), runs };
    let path = out.join("dataset.json");
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| Error::Parse(e.to_string()))?;
    std::fs::write(&path, text + "\n").map_err(|e| Error::io(&path, e))?;
    Ok(manifest)
}
