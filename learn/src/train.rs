//! Offline pretraining (section IV-B): Adam on minibatches of the eq. 18 loss,
//! with the learning rate decaying geometrically from `lr_start` to `lr_end`.
//!
//! Inputs are standardised (per column, from the training split) and targets
//! scaled by their standard deviation, so one learning rate suits every axis;
//! the scaling is stored beside the layers ([`runtime::weights::Normalization`])
//! and folded in when the controller loads the file.
//!
//! **The window inside the horizon.** The controller evaluates the residual at
//! every stage of its 4 s horizon with the *measured* history held fixed. A net
//! that also reads the stage's own velocity learns accelerations from the
//! difference between the newest velocity and the history; inside the horizon
//! that difference pairs a planned velocity with a stale history and produces
//! large spurious residuals (measured: tracking 7x worse than nominal). So by
//! default the own sample's state features are *masked*: their first-layer
//! weights are zero and get no gradient. The net then reads the stage's own
//! thrust and the measured history, which stays consistent along the horizon.
//! The alternative, [`WindowMode::Rolling`], keeps the full window and has the
//! controller roll its plan into the window stage by stage (`ocp::linearize_rolling`).

use crate::dataset::Dataset;
use crate::net::{self, Adam, Scratch};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use runtime::weights::{Layer, Normalization};
use runtime::WeightsFile;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;

/// Settings of a training run, with the paper's values as defaults.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Passes over the training split (paper: 3000).
    pub epochs: usize,
    /// Minibatch size (paper: 32).
    pub batch: usize,
    /// Learning rate of the first epoch (paper: 1e-4).
    pub lr_start: f64,
    /// Learning rate of the last epoch (paper: 1e-7).
    pub lr_end: f64,
    /// Fraction of the recordings held out for validation (whole recordings, so
    /// the validation windows never overlap training ones).
    pub validation: f64,
    /// Seeds the initial weights, the split and the batch order.
    pub seed: u64,
    /// How the controller builds the window inside its horizon, see the module
    /// docs: `held` (the measured window at every stage; the own sample's state
    /// features are masked) or `rolling` (the planned samples roll into the window;
    /// the full window is learned).
    pub window: WindowMode,
    /// Measurement noise added to the window's features while training: the
    /// standard deviation per feature name, in that feature's units (`u = 0.01`
    /// is 1 cm/s). Empty by default (the recordings as they are).
    ///
    /// Why: a net trained on clean velocities learns to differentiate them (its
    /// newest-sample gain on `u` was about 4 s^-2 in the shipped weights). The
    /// controller cancels whatever the net predicts, so that gain turns sensor
    /// noise and wave jitter into thrust. Noise on the inputs penalises the
    /// net's input gains (in expectation it adds `sigma^2 |dy/dx|^2` to the
    /// loss), which a real sensor's noise would do anyway. A fresh draw per
    /// batch; the targets and the validation stay clean.
    pub input_noise: BTreeMap<String, f64>,
    /// Features of the window's newest (own) sample the net does not read:
    /// their first-layer weights are zero and get no gradient. `None` (the
    /// default): the state features in `held` mode, nothing in `rolling`.
    ///
    /// Why a thrust may be masked too: with a thruster lag in the vessel, the
    /// command of a period hardly acts within it, so a net that reads it
    /// learns to cancel most of the model's thrust gain (`d eps / d f` near
    /// `-B / M`), and with the window held inside the horizon the plan's
    /// model is left with almost no authority at any stage. A net that
    /// reads only the measured past adds the same offset at every stage, the
    /// model's thrust gain stays the spec's, and the lag is left to the spec
    /// (`actuator_lag`). Only `held` nets may mask thrusts.
    pub masked_own: Option<Vec<String>>,
    /// The vessel's first-order thrust lag (s), when the spec does not carry
    /// it (`[parameters] actuator_lag`): the targets are then measured against
    /// the thrust this lag makes of the commands ([`crate::ActingThrust`]), so
    /// the net learns what the model leaves out besides the lag. `None`: the
    /// spec's `actuator_lag` (0 without). `asv train` applies it when it
    /// builds the pairs.
    ///
    /// Why: measured against the commands, a lag puts most of every command
    /// change into the target, the net learns to cancel the model's thrust
    /// gain (`d eps / d f` of the own sample near `-B / M`), and with the
    /// window held inside the horizon the plan is left without authority.
    pub actuator_lag: Option<f64>,
    /// `[train.observer]`: pairs built with the Kalman observer of the
    /// `observer` and `net+observer` controllers run over each recording
    /// (`closed_loop::observer::observe`). Inactive by default (the pairs as
    /// [`Dataset::add_recording`] builds them). `asv train` applies it.
    pub observer: ObserverTraining,
}

/// `[train.observer]`: what the observer's pass over a recording changes in its pairs.
///
/// The pass feeds the filter (the deployed observer's default settings, on
/// the spec's nominal model) each recorded state with [`Self::sensor_noise`]
/// added, as a vessel's sensors would report it, and the recorded commands.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverTraining {
    /// What of the observer's disturbance estimate is taken off each target
    /// (`none`, the default; `bias`; `bias+waves`): the acceleration its
    /// forecast for the pair's period adds to the plan's first stage (world
    /// bias, and the wave force's mean over the period, rotated into the body
    /// frame at the estimated heading), so the net learns what the observer
    /// leaves rather than the bias it already carries.
    pub target: ObserverTarget,
    /// The window's state features (`u`, `v`, `r`) from the filter's state
    /// estimate instead of the recording, as `net+observer` builds its window
    /// at run time (default false).
    pub window: bool,
    /// Standard deviation of the Gaussian noise added to each recorded state
    /// before the filter sees it, `[x, y, psi, u, v, r]` in m, rad, m/s, rad/s
    /// (default the paper vessel's sensors, `[noise]` of `scenarios/paper.toml`:
    /// 0.01, 0.01, 0.005, 0.01, 0.01, 0.005; zeros for recordings that are
    /// already measured). The targets stay those of the recording.
    pub sensor_noise: [f64; 6],
    /// Seeds that noise (recording `i` of the run draws from `seed + i`).
    pub seed: u64,
}

impl Default for ObserverTraining {
    fn default() -> Self {
        Self {
            target: ObserverTarget::None,
            window: false,
            sensor_noise: sim::scenario::NoiseParams::default().standard_deviations(),
            seed: 1,
        }
    }
}

impl ObserverTraining {
    /// Whether the observer changes anything (else no pass is run).
    pub fn active(&self) -> bool {
        self.target != ObserverTarget::None || self.window
    }
}

/// What of the observer's disturbance estimate a target loses ([`ObserverTraining::target`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, Serialize)]
pub enum ObserverTarget {
    /// Nothing: the measured residual.
    #[serde(rename = "none")]
    None,
    /// The world-frame bias.
    #[serde(rename = "bias")]
    Bias,
    /// The bias and the wave oscillators' force.
    #[serde(rename = "bias+waves")]
    BiasWaves,
}

/// How the residual's window is built inside the horizon.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WindowMode {
    /// The measured window at every stage; the own sample's states are left out.
    Held,
    /// The plan's samples roll into the window stage by stage.
    Rolling,
}

impl WindowMode {
    /// The metadata value.
    pub fn name(self) -> &'static str {
        match self {
            WindowMode::Held => "held",
            WindowMode::Rolling => "rolling",
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 3000,
            batch: 32,
            lr_start: 1e-4,
            lr_end: 1e-7,
            validation: 0.2,
            seed: 1,
            window: WindowMode::Held,
            input_noise: BTreeMap::new(),
            masked_own: None,
            actuator_lag: None,
            observer: ObserverTraining::default(),
        }
    }
}

impl TrainConfig {
    /// A short run for demos and tests: 40 epochs from 1e-3 to 1e-5.
    pub fn quick() -> Self {
        Self { epochs: 40, lr_start: 1e-3, lr_end: 1e-5, ..Self::default() }
    }

    /// The learning rate of `epoch` (0-based): geometric from `lr_start` to `lr_end`.
    pub fn learning_rate(&self, epoch: usize) -> f64 {
        if self.epochs <= 1 {
            return self.lr_start;
        }
        let s = epoch as f64 / (self.epochs - 1) as f64;
        self.lr_start * (self.lr_end / self.lr_start).powf(s)
    }

    /// Checks the settings against the network they will train (`asv train`
    /// calls this before it reads any recording).
    pub fn validate(&self, layout: &runtime::weights::ResidualLayout) -> Result<(), InvalidSetting> {
        let bad = |key: &[&str], message: String| {
            Err(InvalidSetting { key: key.iter().map(|k| k.to_string()).collect(), message })
        };
        for (key, n) in [("epochs", self.epochs), ("batch", self.batch)] {
            if n == 0 {
                return bad(&[key], format!("{key} must be at least 1"));
            }
        }
        for (key, lr) in [("lr_start", self.lr_start), ("lr_end", self.lr_end)] {
            if !(lr > 0.0 && lr.is_finite()) {
                return bad(&[key], format!("{key} must be a positive learning rate, found {lr}"));
            }
        }
        if !(0.0..1.0).contains(&self.validation) {
            return bad(&["validation"], format!("validation must be a fraction in [0, 1), found {}", self.validation));
        }
        for (name, &sigma) in &self.input_noise {
            if !layout.features.contains(name) {
                let features = layout.features.join(", ");
                return bad(
                    &["input_noise", name],
                    format!("input_noise.{name}: `{name}` is not one of the residual's features ({features})"),
                );
            }
            if !(sigma.is_finite() && sigma >= 0.0) {
                return bad(
                    &["input_noise", name],
                    format!("input_noise.{name} must be a standard deviation (finite, at least 0), found {sigma}"),
                );
            }
        }
        if let Some(lag) = self.actuator_lag.filter(|l| !(l.is_finite() && *l >= 0.0)) {
            return bad(
                &["actuator_lag"],
                format!("actuator_lag must be a time constant (finite, at least 0 s), found {lag}"),
            );
        }
        if let Some(sd) = self.observer.sensor_noise.iter().find(|s| !(s.is_finite() && **s >= 0.0)) {
            return bad(
                &["observer", "sensor_noise"],
                format!("observer.sensor_noise must hold six standard deviations (finite, at least 0), found {sd}"),
            );
        }
        if self.observer.window && !layout.features.iter().any(|f| STATE_FEATURES.contains(&f.as_str())) {
            return bad(
                &["observer", "window"],
                "observer.window: the residual's window has no state feature for the estimate to replace".to_string(),
            );
        }
        if let Some(masked) = &self.masked_own {
            if let Some(name) = masked.iter().find(|n| !layout.features.contains(n)) {
                let features = layout.features.join(", ");
                return bad(
                    &["masked_own"],
                    format!("masked_own: `{name}` is not one of the residual's features ({features})"),
                );
            }
            let held = self.window == WindowMode::Held;
            if held && !state_masked(masked, layout) {
                return bad(
                    &["masked_own"],
                    "masked_own: a `held` net must mask every state feature of its own sample (the plan's velocity \
                     would meet a stale history)"
                        .to_string(),
                );
            }
            if let Some(name) = masked.iter().find(|n| !held && !STATE_FEATURES.contains(&n.as_str())) {
                return bad(
                    &["masked_own"],
                    format!("masked_own: `{name}`: a `rolling` net reads the plan's own thrust; only `held` nets mask thrusts"),
                );
            }
        }
        Ok(())
    }

    /// The columns of the window's newest sample the net does not read.
    pub fn masked_columns(&self, layout: &runtime::weights::ResidualLayout) -> Vec<usize> {
        let default = |f: &str| self.window == WindowMode::Held && STATE_FEATURES.contains(&f);
        layout
            .features
            .iter()
            .enumerate()
            .filter(|(_, f)| match &self.masked_own {
                Some(m) => m.contains(f),
                None => default(f),
            })
            .map(|(j, _)| j)
            .collect()
    }
}

/// The feature names that are states (the rest are thrusts).
const STATE_FEATURES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];

/// Whether `masked` names every state feature of `layout`.
fn state_masked(masked: &[String], layout: &runtime::weights::ResidualLayout) -> bool {
    layout.features.iter().filter(|f| STATE_FEATURES.contains(&f.as_str())).all(|f| masked.contains(f))
}

/// A training setting that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct InvalidSetting {
    /// Where it sits under `[train]`, e.g. `["input_noise", "w"]`.
    pub key: Vec<String>,
    /// What was expected.
    pub message: String,
}

/// Why a training run failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrainError {
    /// A setting cannot be used with this network.
    #[error(transparent)]
    Setting(#[from] InvalidSetting),
    /// The dataset has no pair for the training split.
    #[error("no training pairs (the dataset is empty)")]
    NoTrainingPairs,
    /// An epoch's mean training loss was not finite.
    #[error("training diverged at epoch {epoch} (loss {loss}); lower the learning rate")]
    Diverged {
        /// The 1-based epoch.
        epoch: usize,
        /// Its mean training loss.
        loss: f64,
    },
}

/// One epoch's figures.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct EpochStats {
    /// 1-based epoch.
    pub epoch: usize,
    /// Its learning rate.
    pub lr: f64,
    /// Mean training loss over the epoch's batches (scaled targets).
    pub train_loss: f64,
    /// Validation loss after the epoch (scaled targets; NaN without validation data).
    pub validation_loss: f64,
}

/// What a training run did.
#[derive(Clone, Debug, Serialize)]
pub struct TrainReport {
    /// Every epoch.
    pub epochs: Vec<EpochStats>,
    /// The epoch whose weights were kept (lowest validation loss, or the last).
    pub best_epoch: usize,
    /// Training pairs and validation pairs.
    pub train_pairs: usize,
    /// Validation pairs.
    pub validation_pairs: usize,
    /// Recordings used for validation.
    pub validation_sources: Vec<String>,
    /// Validation RMS error per output before training (the nominal model alone)
    /// and with the kept weights, in m/s^2 and rad/s^2.
    pub validation_rms_nominal: Vec<f64>,
    /// With the kept weights.
    pub validation_rms_trained: Vec<f64>,
    /// Training throughput, samples per second (forward, backward and Adam; batch size as configured).
    pub samples_per_second: f64,
    /// Wall time of the whole run, s.
    pub seconds: f64,
}

fn split(ds: &Dataset, cfg: &TrainConfig) -> (Vec<usize>, Vec<usize>, Vec<String>) {
    let n = ds.len();
    let nsrc = ds.sources.len();
    if cfg.validation == 0.0 {
        return ((0..n).collect(), vec![], vec![]);
    }
    if nsrc >= 2 {
        let mut order: Vec<usize> = (0..nsrc).collect();
        order.shuffle(&mut rand::rngs::StdRng::seed_from_u64(cfg.seed ^ 0x5eed_5eed));
        let nval = ((cfg.validation * nsrc as f64).round() as usize).clamp(1, nsrc - 1);
        let held: Vec<bool> = (0..nsrc).map(|s| order[..nval].contains(&s)).collect();
        let (tr, va) = (0..n).partition(|&i| !held[ds.groups[i]]);
        let names = order[..nval].iter().map(|&s| ds.sources[s].clone()).collect();
        return (tr, va, names);
    }
    // One recording: its last part validates (contiguous, so windows barely overlap).
    let cut = ((1.0 - cfg.validation) * n as f64).round() as usize;
    ((0..cut).collect(), (cut..n).collect(), ds.sources.iter().map(|s| format!("{s} (last part)")).collect())
}

fn column_stats(data: &[f64], width: usize, rows: &[usize]) -> (Vec<f64>, Vec<f64>) {
    let mut mean = vec![0.0; width];
    let mut sq = vec![0.0; width];
    for &i in rows {
        for j in 0..width {
            mean[j] += data[i * width + j];
        }
    }
    let n = rows.len().max(1) as f64;
    mean.iter_mut().for_each(|m| *m /= n);
    for &i in rows {
        for j in 0..width {
            let d = data[i * width + j] - mean[j];
            sq[j] += d * d;
        }
    }
    let std = sq.iter().map(|s| (s / n).sqrt()).map(|s| if s > 1e-9 { s } else { 1.0 }).collect();
    (mean, std)
}

/// Scaled inputs and targets of `rows` into a batch's column-major buffers.
struct Batcher<'a> {
    ds: &'a Dataset,
    norm: &'a Normalization,
}

impl Batcher<'_> {
    fn fill(&self, rows: &[usize], x: &mut [f64], t: &mut [f64]) {
        let (ni, no) = (self.ds.layout.inputs(), self.ds.layout.outputs.len());
        let n = self.norm;
        for (c, &i) in rows.iter().enumerate() {
            let src = &self.ds.inputs[i * ni..(i + 1) * ni];
            for j in 0..ni {
                x[c * ni + j] = (src[j] - n.input_mean[j]) / n.input_std[j];
            }
            for o in 0..no {
                t[c * no + o] = self.ds.targets[i * no + o] / n.output_scale[o];
            }
        }
    }
}

/// Mean loss (scaled targets) and per-output RMS (physical units) of `layers` on `rows`.
fn evaluate(layers: &[Layer], b: &Batcher<'_>, rows: &[usize], sizes: &[usize]) -> (f64, Vec<f64>) {
    let no = b.ds.layout.outputs.len();
    if rows.is_empty() {
        return (f64::NAN, vec![f64::NAN; no]);
    }
    let chunk = 512;
    let mut s = Scratch::new(sizes, chunk);
    let ni = b.ds.layout.inputs();
    let mut x = vec![0.0; ni * chunk];
    let mut t = vec![0.0; no * chunk];
    let (mut loss, mut sq) = (0.0, vec![0.0; no]);
    for part in rows.chunks(chunk) {
        let k = part.len();
        b.fill(part, &mut x[..ni * k], &mut t[..no * k]);
        s.input_mut(k).copy_from_slice(&x[..ni * k]);
        net::forward(layers, &mut s, k);
        let y = s.output(k);
        for c in 0..k {
            for o in 0..no {
                let e = y[c * no + o] - t[c * no + o];
                loss += e * e;
                let phys = e * b.norm.output_scale[o];
                sq[o] += phys * phys;
            }
        }
    }
    let n = rows.len() as f64;
    (loss / (n * no as f64), sq.iter().map(|s| (s / n).sqrt()).collect())
}

/// The input columns `cfg.input_noise` perturbs, each with its standard
/// deviation in scaled units: every sample of a named feature in the window,
/// except masked columns (their weights are zero, so noise there changes nothing).
fn noise_columns(
    cfg: &TrainConfig,
    layout: &runtime::weights::ResidualLayout,
    norm: &Normalization,
    frozen: &[usize],
) -> Vec<(usize, f64)> {
    let nf = layout.features.len();
    let mut columns = Vec::new();
    for (name, &sigma) in &cfg.input_noise {
        let f = layout.features.iter().position(|n| n == name).expect("validated");
        if sigma == 0.0 {
            continue;
        }
        for sample in 0..=layout.history {
            let j = sample * nf + f;
            if !frozen.contains(&j) {
                columns.push((j, sigma / norm.input_std[j]));
            }
        }
    }
    columns.sort_by_key(|c| c.0);
    columns
}

/// Layers of `sizes` initialised as PyTorch's nn.Linear: weights and biases
/// uniform in `(-1/sqrt(fan_in), 1/sqrt(fan_in))`.
pub fn init_layers(sizes: &[usize], rng: &mut impl Rng) -> Vec<Layer> {
    sizes
        .windows(2)
        .map(|w| {
            let bound = 1.0 / (w[0] as f64).sqrt();
            Layer {
                n_in: w[0],
                n_out: w[1],
                w: (0..w[0] * w[1]).map(|_| rng.random_range(-bound..bound)).collect(),
                b: (0..w[1]).map(|_| rng.random_range(-bound..bound)).collect(),
            }
        })
        .collect()
}

/// Trains a residual network on `ds`. `extra` metadata goes into the file
/// (e.g. the dataset's scenario seeds). `progress` sees every epoch.
pub fn train(
    ds: &Dataset,
    cfg: &TrainConfig,
    extra: &std::collections::BTreeMap<String, String>,
    progress: &mut dyn FnMut(&EpochStats),
) -> Result<(WeightsFile, TrainReport), TrainError> {
    cfg.validate(&ds.layout)?;
    let start = Instant::now();
    let layout = ds.layout.clone();
    let (ni, no) = (layout.inputs(), layout.outputs.len());
    let (train_rows, val_rows, val_names) = split(ds, cfg);
    if train_rows.is_empty() {
        return Err(TrainError::NoTrainingPairs);
    }
    let (mut mean, mut std) = column_stats(&ds.inputs, ni, &train_rows);
    let (_, tstd) = column_stats(&ds.targets, no, &train_rows);
    let frozen = cfg.masked_columns(&layout);
    for &j in &frozen {
        mean[j] = 0.0;
        std[j] = 1.0;
    }
    let norm = Normalization { input_mean: mean, input_std: std, output_scale: tstd };

    let mut rng = rand::rngs::StdRng::seed_from_u64(cfg.seed);
    let sizes = layout.sizes();
    let mut layers = init_layers(&sizes, &mut rng);
    for o in 0..layers[0].n_out {
        for &j in &frozen {
            layers[0].w[o * ni + j] = 0.0;
        }
    }
    let noise = noise_columns(cfg, &layout, &norm, &frozen);
    let mut noise_rng = rand::rngs::StdRng::seed_from_u64(cfg.seed ^ 0x0153_0153_0153_0153);
    let batcher = Batcher { ds, norm: &norm };
    let zero = net::zero_grads(&layers);
    let nominal_rms = evaluate(&zero, &batcher, &val_rows, &sizes).1;

    let mut adam = Adam::new(&layers);
    let mut grads = net::zero_grads(&layers);
    let mut scratch = Scratch::new(&sizes, cfg.batch);
    let mut t = vec![0.0; no * cfg.batch];
    let mut order = train_rows.clone();
    let mut stats = Vec::with_capacity(cfg.epochs);
    let (mut best, mut best_epoch, mut best_loss) = (layers.clone(), 0, f64::INFINITY);
    let mut train_time = 0.0;
    for epoch in 0..cfg.epochs {
        let lr = cfg.learning_rate(epoch);
        order.shuffle(&mut rng);
        let t0 = Instant::now();
        let (mut sum, mut batches) = (0.0, 0);
        for rows in order.chunks(cfg.batch) {
            let b = rows.len();
            let x = scratch.input_mut(b);
            batcher.fill(rows, x, &mut t[..no * b]);
            for c in 0..b {
                for &(j, sigma) in &noise {
                    let w: f64 = StandardNormal.sample(&mut noise_rng);
                    x[c * ni + j] += sigma * w;
                }
            }
            sum += net::loss_and_grad(&layers, &mut scratch, b, &t[..no * b], &mut grads, &frozen);
            adam.step(&mut layers, &grads, lr);
            batches += 1;
        }
        train_time += t0.elapsed().as_secs_f64();
        let train_loss = sum / batches as f64;
        if !train_loss.is_finite() {
            return Err(TrainError::Diverged { epoch: epoch + 1, loss: train_loss });
        }
        let val = evaluate(&layers, &batcher, &val_rows, &sizes).0;
        let criterion = if val_rows.is_empty() { train_loss } else { val };
        if criterion <= best_loss {
            best_loss = criterion;
            best_epoch = epoch + 1;
            best.clone_from(&layers);
        }
        let s = EpochStats { epoch: epoch + 1, lr, train_loss, validation_loss: val };
        progress(&s);
        stats.push(s);
    }
    let trained_rms = evaluate(&best, &batcher, &val_rows, &sizes).1;
    let mut file = WeightsFile::zeros(layout);
    file.layers = best;
    file.normalization = Some(norm);
    file.extra = extra.clone();
    file.extra.insert("train_seed".into(), cfg.seed.to_string());
    file.extra.insert("train_epochs".into(), format!("{} (kept epoch {best_epoch})", cfg.epochs));
    file.extra.insert("train_pairs".into(), train_rows.len().to_string());
    // How the controller must build the window inside its horizon.
    file.extra.insert("window".into(), cfg.window.name().into());
    if !cfg.input_noise.is_empty() {
        let noise = serde_json::to_string(&cfg.input_noise).expect("numbers serialise");
        file.extra.insert("train_input_noise".into(), noise);
    }
    if let Some(lag) = cfg.actuator_lag {
        file.extra.insert("train_actuator_lag".into(), lag.to_string());
    }
    let masked: Vec<&String> = frozen.iter().map(|&j| &file.layout.features[j]).collect();
    file.extra.insert("masked_own_features".into(), serde_json::to_string(&masked).expect("strings serialise"));
    let report = TrainReport {
        epochs: stats,
        best_epoch,
        train_pairs: train_rows.len(),
        validation_pairs: val_rows.len(),
        validation_sources: val_names,
        validation_rms_nominal: nominal_rms,
        validation_rms_trained: trained_rms,
        samples_per_second: (train_rows.len() * cfg.epochs) as f64 / train_time.max(1e-12),
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((file, report))
}
