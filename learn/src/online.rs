//! Online learning (section IV-C, Algorithm 1), step-locked: the residual keeps
//! training on the vessel's own recent data while the controller runs.
//!
//! Each control step the caller pushes the newest pair `(h_{k-1}, eps_{k-1})`
//! (eq. 17 and 19) into a bounded replay buffer and calls [`OnlineLearner::step`],
//! which takes Adam steps on minibatches drawn from the buffer (newest pairs
//! always included) in the scaled space the network was pretrained in.
//!
//! **Guard rails.** After every update the network's mean squared error on the
//! most recent pairs is compared with the nominal model's (the residual at zero)
//! and with the previous weights'. An update that makes the recent error worse
//! than the nominal model's (unless it improves on weights that were already
//! worse), produces non-finite outputs, or outputs more than `plausible` times
//! the largest residual the buffer has seen, is rolled back and counted; the
//! controller keeps the weights it had.

use crate::net::{self, Adam, Scratch};
use rand::{Rng, SeedableRng};
use runtime::weights::{Layer, Normalization};
use runtime::WeightsFile;

/// Settings of the online learner.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineConfig {
    /// Adam learning rate (scaled targets).
    pub lr: f64,
    /// Minibatch size.
    pub batch: usize,
    /// Adam steps per control step.
    pub steps_per_tick: usize,
    /// Pairs kept in the replay buffer (oldest dropped first).
    pub buffer: usize,
    /// Pairs before learning starts.
    pub warmup: usize,
    /// Most recent pairs the guard rails judge an update on.
    pub guard_window: usize,
    /// An output larger than this many times the largest |target| seen is implausible.
    pub plausible: f64,
    /// Seeds the minibatch draws.
    pub seed: u64,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            batch: 32,
            steps_per_tick: 1,
            buffer: 3000,
            warmup: 64,
            guard_window: 100,
            plausible: 5.0,
            seed: 1,
        }
    }
}

impl OnlineConfig {
    /// The paper's setting: one pass at learning rate 3e-7 (section IV-C).
    pub fn paper() -> Self {
        Self { lr: 3e-7, ..Self::default() }
    }
}

/// Counters of what the learner did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct OnlineStats {
    /// Pairs pushed.
    pub pairs: u64,
    /// Updates kept.
    pub updates: u64,
    /// Updates rolled back by the guard rails.
    pub rollbacks: u64,
}

/// The step-locked online learner.
pub struct OnlineLearner {
    cfg: OnlineConfig,
    file: WeightsFile,
    norm: Normalization,
    layers: Vec<Layer>,
    previous: Vec<Layer>,
    adam: Adam,
    grads: Vec<Layer>,
    scratch: Scratch,
    eval: Scratch,
    inputs: Vec<f64>,
    targets: Vec<f64>,
    len: usize,
    head: usize,
    x: Vec<f64>,
    t: Vec<f64>,
    rng: rand::rngs::StdRng,
    frozen: Vec<usize>,
    largest_target: Vec<f64>,
    stats: OnlineStats,
    /// Buffer slots of the pairs being batched, reused so a step does not allocate.
    slots: Vec<usize>,
}

impl OnlineLearner {
    /// A learner that starts from `pretrained` (its normalisation, if any, is kept
    /// and the layers train in that scaled space; masked inputs stay masked).
    pub fn new(pretrained: &WeightsFile, cfg: OnlineConfig) -> Result<Self, String> {
        Self::check(&cfg)?;
        let l = &pretrained.layout;
        let (ni, no) = (l.inputs(), l.outputs.len());
        let norm = pretrained.normalization.clone().unwrap_or(Normalization {
            input_mean: vec![0.0; ni],
            input_std: vec![1.0; ni],
            output_scale: vec![1.0; no],
        });
        let first = &pretrained.layers[0];
        // Inputs whose first-layer column is zero were masked in training: keep them so.
        let frozen = (0..ni).filter(|&j| (0..first.n_out).all(|o| first.w[o * ni + j] == 0.0)).collect();
        let sizes = l.sizes();
        let window = cfg.guard_window.max(cfg.batch);
        Ok(Self {
            layers: pretrained.layers.clone(),
            previous: pretrained.layers.clone(),
            adam: Adam::new(&pretrained.layers),
            grads: net::zero_grads(&pretrained.layers),
            scratch: Scratch::new(&sizes, cfg.batch),
            eval: Scratch::new(&sizes, window),
            inputs: vec![0.0; cfg.buffer * ni],
            targets: vec![0.0; cfg.buffer * no],
            len: 0,
            head: 0,
            x: vec![0.0; ni * window],
            t: vec![0.0; no * window],
            rng: rand::rngs::StdRng::seed_from_u64(cfg.seed),
            frozen,
            largest_target: vec![0.0; no],
            stats: OnlineStats::default(),
            slots: Vec::with_capacity(window),
            file: pretrained.clone(),
            norm,
            cfg,
        })
    }

    /// Whether `cfg` is usable; the error says which setting is not.
    pub fn check(cfg: &OnlineConfig) -> Result<(), String> {
        let problems = [
            (cfg.lr > 0.0 && cfg.lr.is_finite(), "lr must be a positive number"),
            (cfg.batch >= 1, "batch must be at least 1"),
            (cfg.buffer >= cfg.batch, "buffer must hold at least one batch"),
            (cfg.steps_per_tick >= 1, "steps_per_tick must be at least 1"),
            (cfg.guard_window >= 1, "guard_window must be at least 1"),
            (cfg.plausible > 0.0, "plausible must be positive"),
        ];
        match problems.iter().find(|p| !p.0) {
            Some((_, what)) => Err(format!("online learning settings: {what}")),
            None => Ok(()),
        }
    }

    /// Adds the pair of raw window `h` and residual acceleration `eps`.
    pub fn push(&mut self, h: &[f64], eps: &[f64]) {
        let (ni, no) = (self.norm.input_mean.len(), self.norm.output_scale.len());
        if h.len() != ni || eps.len() != no || h.iter().chain(eps).any(|v| !v.is_finite()) {
            return;
        }
        let slot = self.head;
        for j in 0..ni {
            self.inputs[slot * ni + j] = (h[j] - self.norm.input_mean[j]) / self.norm.input_std[j];
        }
        for o in 0..no {
            self.targets[slot * no + o] = eps[o] / self.norm.output_scale[o];
            self.largest_target[o] = self.largest_target[o].max(eps[o].abs());
        }
        self.head = (self.head + 1) % self.cfg.buffer;
        self.len = (self.len + 1).min(self.cfg.buffer);
        self.stats.pairs += 1;
    }

    /// The slot of the `i`-th newest pair (0 = newest).
    fn newest(&self, i: usize) -> usize {
        (self.head + self.cfg.buffer - 1 - i) % self.cfg.buffer
    }

    fn fill(&mut self, slots: &[usize]) {
        let (ni, no) = (self.norm.input_mean.len(), self.norm.output_scale.len());
        for (c, &s) in slots.iter().enumerate() {
            self.x[c * ni..(c + 1) * ni].copy_from_slice(&self.inputs[s * ni..(s + 1) * ni]);
            self.t[c * no..(c + 1) * no].copy_from_slice(&self.targets[s * no..(s + 1) * no]);
        }
    }

    /// Mean squared error (scaled) on the most recent pairs of `layers`, and of the
    /// nominal model (residual zero); `None` when an output is non-finite or implausible.
    fn recent_error(&mut self, which: Which) -> Option<(f64, f64)> {
        let (ni, no) = (self.norm.input_mean.len(), self.norm.output_scale.len());
        let n = self.cfg.guard_window.min(self.len);
        let mut slots = std::mem::take(&mut self.slots);
        slots.clear();
        slots.extend((0..n).map(|i| self.newest(i)));
        self.fill(&slots);
        self.slots = slots;
        self.eval.input_mut(n).copy_from_slice(&self.x[..ni * n]);
        let layers = match which {
            Which::Current => &self.layers,
            Which::Previous => &self.previous,
        };
        net::forward(layers, &mut self.eval, n);
        let y = self.eval.output(n);
        let (mut err, mut nominal) = (0.0, 0.0);
        for c in 0..n {
            for o in 0..no {
                let v = y[c * no + o];
                let limit = self.cfg.plausible * self.largest_target[o] / self.norm.output_scale[o];
                if !v.is_finite() || v.abs() > limit.max(1e-9) {
                    return None;
                }
                let t = self.t[c * no + o];
                err += (v - t) * (v - t);
                nominal += t * t;
            }
        }
        Some((err / (n * no) as f64, nominal / (n * no) as f64))
    }

    /// Takes the configured Adam steps; returns whether the weights changed (the
    /// caller then publishes [`OnlineLearner::weights`]).
    pub fn step(&mut self) -> bool {
        if self.len < self.cfg.warmup.max(self.cfg.batch) {
            return false;
        }
        let ni = self.norm.input_mean.len();
        let no = self.norm.output_scale.len();
        self.previous.clone_from(&self.layers);
        for _ in 0..self.cfg.steps_per_tick {
            // The newest pair always, the rest drawn from the buffer.
            let b = self.cfg.batch;
            let mut slots = std::mem::take(&mut self.slots);
            slots.clear();
            slots.push(self.newest(0));
            while slots.len() < b {
                let i = self.rng.random_range(0..self.len);
                slots.push(self.newest(i));
            }
            self.fill(&slots);
            self.slots = slots;
            self.scratch.input_mut(b).copy_from_slice(&self.x[..ni * b]);
            net::loss_and_grad(&self.layers, &mut self.scratch, b, &self.t[..no * b], &mut self.grads, &self.frozen);
            self.adam.step(&mut self.layers, &self.grads, self.cfg.lr);
        }
        // Kept when it is no worse than nominal, or better than the weights it
        // replaces (a start worse than nominal must be able to improve).
        let keep = match (self.recent_error(Which::Current), self.recent_error(Which::Previous)) {
            (None, _) => false,
            (Some((err, nominal)), previous) => err <= nominal || previous.is_none_or(|(p, _)| err < p),
        };
        if keep {
            self.stats.updates += 1;
            true
        } else {
            self.layers.clone_from(&self.previous);
            self.stats.rollbacks += 1;
            false
        }
    }

    /// The current weights as a file (the pretrained metadata and normalisation kept).
    pub fn weights(&self) -> WeightsFile {
        let mut f = self.file.clone();
        f.layers.clone_from(&self.layers);
        f
    }

    /// The previous weights' recent error, for reports.
    pub fn recent_errors(&mut self) -> Option<(f64, f64)> {
        self.recent_error(Which::Previous)
    }

    /// What the learner did so far.
    pub fn stats(&self) -> OnlineStats {
        self.stats
    }
}

#[derive(Clone, Copy)]
enum Which {
    Current,
    Previous,
}

/// Turns the stream of measured states and applied commands into the pairs of
/// eq. 17-19: on the sample of step `k` it returns `(h_{k-1}, eps_{k-1})`, the
/// window before step `k - 1` and the residual acceleration the nominal model
/// left unexplained over that step. Both online modes use it, so the learner
/// thread and the step-locked loop learn from exactly the same pairs.
pub struct PairBuilder {
    nominal: crate::NominalModel,
    window: runtime::HistoryWindow,
    dt: f64,
    /// State rows of the residual's outputs.
    rows: Vec<usize>,
    /// The previous step's state, command and window `h_{k-1}`.
    last: Option<([f64; 6], Vec<f64>, Vec<f64>)>,
    h: Vec<f64>,
    eps: Vec<f64>,
}

impl PairBuilder {
    /// Pairs for `layout`'s network against the nominal model of `spec`.
    pub fn new(spec: &codegen::Spec, layout: &runtime::ResidualLayout) -> Result<Self, String> {
        let window = runtime::HistoryWindow::new(&layout.features, layout.history).map_err(|e| e.to_string())?;
        let rows = layout
            .outputs
            .iter()
            .map(|o| ["surge", "sway", "yaw"].iter().position(|a| a == o).map(|i| 3 + i))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| format!("unknown output axis in {:?}", layout.outputs))?;
        Ok(Self {
            nominal: crate::NominalModel::new(spec)?,
            window,
            dt: spec.dt,
            eps: vec![0.0; rows.len()],
            rows,
            last: None,
            h: Vec::new(),
        })
    }

    /// Forgets the stream (after a gap: samples were dropped, or a new run starts).
    pub fn reset(&mut self) {
        self.window.clear();
        self.last = None;
    }

    /// Takes the sample of the next step (measured state `x`, command `f`
    /// applied from it); returns the pair it completes, once the window is full.
    pub fn observe(&mut self, x: &[f64; 6], f: &[f64]) -> Option<(&[f64], &[f64])> {
        let previous = self.last.take();
        let mut pair = false;
        if let Some((q, fp, h)) = &previous {
            let pred = self.nominal.predict(q, fp);
            for (e, &r) in self.eps.iter_mut().zip(&self.rows) {
                *e = (x[r] - pred[r]) / self.dt;
            }
            self.h.clone_from(h);
            pair = true;
        }
        // h_k: this sample's features, then the window before it (reusing the
        // previous pair's buffer).
        let nf = self.window.feature_indices().len();
        let mut h = previous.map(|p| p.2).unwrap_or_default();
        h.resize(nf, 0.0);
        if self.window.filled() == 0 {
            self.window.push(x, &vec![0.0; f.len()]);
        }
        self.window.features_of(x, f, &mut h);
        h.extend_from_slice(self.window.as_slice());
        self.window.push(x, f);
        if self.window.filled() >= self.window.as_slice().len() / nf.max(1) {
            self.last = Some((*x, f.to_vec(), h));
        }
        pair.then_some((self.h.as_slice(), self.eps.as_slice()))
    }
}
