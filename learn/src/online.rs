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

/// How the online learner updates the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OnlineMethod {
    /// Algorithm 1 as in the paper: Adam steps on every layer, on minibatches
    /// from the replay buffer.
    Adam,
    /// Recursive least squares on the output layer, with exponential
    /// forgetting: the hidden layers are kept as pretrained features and the
    /// output layer is the exact least-squares fit to the recent pairs,
    /// weighted by `forgetting^age`. It adapts within a few forgetting time
    /// constants, and each update costs `O(hidden^2)`.
    LastLayerRls,
    /// Only the output layer's bias follows the recent error: each pair moves
    /// it by `1 - forgetting` of the network's error there, so the bias is the
    /// exponentially weighted mean of what the network leaves unexplained (a
    /// disturbance estimate, as in offset-free MPC). The network's shape is
    /// kept, so it cannot learn closed-loop correlations between the commands
    /// and the disturbance it is fighting.
    OutputBias,
    /// Both: the Adam steps of Algorithm 1 learn the residual's shape slowly,
    /// and the output bias then follows what they leave, fast.
    AdamAndBias,
}

/// The frame the output bias is tracked in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BiasFrame {
    /// Each output's bias on its own, in the body frame the network predicts in.
    Body,
    /// Surge and sway as one world-frame vector, rotated into the body frame at
    /// the pair's heading (yaw stays as it is): a current or a wave drift is
    /// fixed in the world, so it turns in the body frame as the vessel turns,
    /// and the network's features (body-frame velocities and thrusts) do not
    /// say where the vessel points.
    World,
}

/// Settings of the online learner.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineConfig {
    /// What an update is.
    pub method: OnlineMethod,
    /// Adam learning rate (scaled targets).
    pub lr: f64,
    /// RLS: the weight of a pair one step older (time constant `dt / (1 - forgetting)`).
    pub forgetting: f64,
    /// RLS: the initial covariance `P = prior I` (larger trusts the first pairs more),
    /// and `P`'s trace is kept below `prior` times its size, so that directions the
    /// data stop exciting do not wind up.
    pub prior: f64,
    /// Output bias: the frame it is tracked in.
    pub frame: BiasFrame,
    /// Minibatch size.
    pub batch: usize,
    /// Adam steps per control step (the bias and RLS methods take one update per pair).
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
    /// The world-frame output bias with a 5 s time constant (forgetting 0.98 at
    /// 10 Hz): on the paper's scenario and with the current doubling mid-run it
    /// tracked better than Adam on the whole network (Algorithm 1 as in the
    /// paper) at every learning rate tried, and than last-layer RLS; see the
    /// README's online learning section for the figures. The Adam settings
    /// (`lr` 1e-5, batch 32, a 3000-pair buffer) are the best measured for
    /// `method = "adam"`.
    fn default() -> Self {
        Self {
            method: OnlineMethod::OutputBias,
            lr: 1e-5,
            forgetting: 0.98,
            prior: 1.0,
            frame: BiasFrame::World,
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
    /// The paper's setting: Adam on the whole network at learning rate 3e-7
    /// (section IV-C, Algorithm 1).
    pub fn paper() -> Self {
        Self { method: OnlineMethod::Adam, lr: 3e-7, ..Self::default() }
    }

    /// A short description for reports, e.g. "output bias (world frame, forgetting 0.98)".
    pub fn describe(&self) -> String {
        match self.method {
            OnlineMethod::Adam => format!("Adam, lr {:e}", self.lr),
            OnlineMethod::LastLayerRls => format!("last-layer RLS, forgetting {}", self.forgetting),
            OnlineMethod::OutputBias => {
                format!("output bias ({:?} frame, forgetting {})", self.frame, self.forgetting).to_lowercase()
            }
            OnlineMethod::AdamAndBias => format!(
                "Adam, lr {:e}, and output bias ({} frame, forgetting {})",
                self.lr,
                format!("{:?}", self.frame).to_lowercase(),
                self.forgetting
            ),
        }
    }

    /// Algorithm 1 with the best learning rate measured here (1e-5).
    pub fn adam() -> Self {
        Self { method: OnlineMethod::Adam, ..Self::default() }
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
    /// RLS: the covariance of the output layer's `[weights | bias]`, row-major
    /// `m x m` with `m` the last hidden width + 1, and two work vectors.
    rls_p: Vec<f64>,
    /// The covariance before the last update, restored with the weights on a rollback.
    rls_p_previous: Vec<f64>,
    rls_phi: Vec<f64>,
    rls_pphi: Vec<f64>,
    /// The scratch of a one-sample forward pass.
    one: Scratch,
    /// The heading of each buffered pair's step, rad.
    headings: Vec<f64>,
    /// The tracked output offsets, and those before the last update.
    bias: BiasState,
    bias_previous: BiasState,
    /// Indices of the surge and sway outputs, when the network has both.
    planar: Option<(usize, usize)>,
    /// The bias methods' per-output error, reused so a step does not allocate.
    bias_err: Vec<f64>,
}

/// The output offsets the bias methods track, in physical units (m/s^2, rad/s^2).
#[derive(Clone, Debug, Default)]
struct BiasState {
    /// Per output, in the body frame (what is added to the pretrained bias).
    body: Vec<f64>,
    /// The world-frame surge-sway offset (world frame only).
    world: [f64; 2],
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
            rls_p: {
                let m = sizes[sizes.len() - 2] + 1;
                let mut p = vec![0.0; m * m];
                (0..m).for_each(|i| p[i * m + i] = cfg.prior);
                p
            },
            rls_p_previous: Vec::new(),
            rls_phi: vec![0.0; sizes[sizes.len() - 2] + 1],
            rls_pphi: vec![0.0; sizes[sizes.len() - 2] + 1],
            one: Scratch::new(&sizes, 1),
            headings: vec![0.0; cfg.buffer],
            bias: BiasState { body: vec![0.0; no], world: [0.0; 2] },
            bias_previous: BiasState::default(),
            bias_err: Vec::with_capacity(no),
            planar: {
                let at = |n: &str| l.outputs.iter().position(|o| o == n);
                at("surge").zip(at("sway"))
            },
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
            (cfg.forgetting > 0.0 && cfg.forgetting <= 1.0, "forgetting must be in (0, 1]"),
            (cfg.prior > 0.0 && cfg.prior.is_finite(), "prior must be a positive number"),
        ];
        match problems.iter().find(|p| !p.0) {
            Some((_, what)) => Err(format!("online learning settings: {what}")),
            None => Ok(()),
        }
    }

    /// Adds the pair of raw window `h` and residual acceleration `eps` (the
    /// heading is taken as 0: see [`OnlineLearner::push_at`]).
    pub fn push(&mut self, h: &[f64], eps: &[f64]) {
        self.push_at(h, eps, 0.0);
    }

    /// Adds a pair whose step started at heading `psi` (rad), which the
    /// world-frame bias needs.
    pub fn push_at(&mut self, h: &[f64], eps: &[f64], psi: f64) {
        let (ni, no) = (self.norm.input_mean.len(), self.norm.output_scale.len());
        if h.len() != ni || eps.len() != no || h.iter().chain(eps).any(|v| !v.is_finite()) || !psi.is_finite() {
            return;
        }
        let slot = self.head;
        self.headings[slot] = psi;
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
        self.bias_previous.clone_from(&self.bias);
        match self.cfg.method {
            OnlineMethod::Adam => self.adam_steps(ni, no),
            OnlineMethod::LastLayerRls => self.rls_step(ni, no),
            OnlineMethod::OutputBias => self.bias_step(ni, no),
            OnlineMethod::AdamAndBias => {
                self.adam_steps(ni, no);
                self.bias_step(ni, no);
            }
        }
        self.judge()
    }

    /// The configured Adam steps on minibatches (the newest pair always in).
    fn adam_steps(&mut self, ni: usize, no: usize) {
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
    }

    /// One recursive-least-squares update of the output layer on the newest pair.
    fn rls_step(&mut self, ni: usize, no: usize) {
        self.rls_p_previous.clone_from(&self.rls_p);
        let slot = self.newest(0);
        self.one.input_mut(1).copy_from_slice(&self.inputs[slot * ni..(slot + 1) * ni]);
        let last = self.layers.len() - 1;
        net::forward(&self.layers, &mut self.one, 1);
        let m = self.rls_phi.len();
        self.rls_phi[..m - 1].copy_from_slice(self.one.activation(last, 1));
        self.rls_phi[m - 1] = 1.0;
        let (p, phi, pphi) = (&mut self.rls_p, &self.rls_phi, &mut self.rls_pphi);
        for i in 0..m {
            pphi[i] = (0..m).map(|j| p[i * m + j] * phi[j]).sum();
        }
        let lambda = self.cfg.forgetting;
        let denom = lambda + phi.iter().zip(pphi.iter()).map(|(a, b)| a * b).sum::<f64>();
        let y = self.one.output(1);
        let layer = &mut self.layers[last];
        for o in 0..no {
            // The a-priori error of output o, and its gain k = P phi / denom.
            let e = self.targets[slot * no + o] - y[o];
            for j in 0..m - 1 {
                layer.w[o * (m - 1) + j] += e * pphi[j] / denom;
            }
            layer.b[o] += e * pphi[m - 1] / denom;
        }
        // P = (P - P phi phi' P / denom) / lambda, then its trace bounded.
        let mut trace = 0.0;
        for i in 0..m {
            for j in 0..m {
                p[i * m + j] = (p[i * m + j] - pphi[i] * pphi[j] / denom) / lambda;
            }
            trace += p[i * m + i];
        }
        let cap = self.cfg.prior * m as f64;
        if trace > cap {
            p.iter_mut().for_each(|v| *v *= cap / trace);
        }
    }

    /// The output bias moved towards the newest pair's error.
    fn bias_step(&mut self, ni: usize, no: usize) {
        let slot = self.newest(0);
        let world = self.cfg.frame == BiasFrame::World && self.planar.is_some();
        let (c, s) = (self.headings[slot].cos(), self.headings[slot].sin());
        if world {
            // The world-frame offset as it acts at this pair's heading.
            self.rotate_world_bias(c, s);
        }
        self.one.input_mut(1).copy_from_slice(&self.inputs[slot * ni..(slot + 1) * ni]);
        net::forward(&self.layers, &mut self.one, 1);
        let gain = 1.0 - self.cfg.forgetting;
        // The network's error on the pair, in physical units (reused buffer).
        let mut e = std::mem::take(&mut self.bias_err);
        e.clear();
        e.extend((0..no).map(|o| (self.targets[slot * no + o] - self.one.output(1)[o]) * self.norm.output_scale[o]));
        match (world, self.planar) {
            (true, Some((i, j))) => {
                // The body-frame error turned into the world frame, R(psi) e.
                self.bias.world[0] += gain * (c * e[i] - s * e[j]);
                self.bias.world[1] += gain * (s * e[i] + c * e[j]);
                self.rotate_world_bias(c, s);
                for o in (0..no).filter(|&o| o != i && o != j) {
                    self.set_offset(o, self.bias.body[o] + gain * e[o]);
                }
            }
            _ => {
                for (o, e) in e.iter().enumerate() {
                    self.set_offset(o, self.bias.body[o] + gain * e);
                }
            }
        }
        self.bias_err = e;
    }

    /// Sets output `o`'s tracked offset (physical units), moving the output
    /// layer's bias by the change (so Adam's own bias updates are kept).
    fn set_offset(&mut self, o: usize, value: f64) {
        let last = self.layers.len() - 1;
        self.layers[last].b[o] += (value - self.bias.body[o]) / self.norm.output_scale[o];
        self.bias.body[o] = value;
    }

    /// Sets the surge and sway offsets to the world-frame offset seen at heading
    /// `(cos, sin)`: `R(psi)' w`.
    fn rotate_world_bias(&mut self, c: f64, s: f64) {
        let Some((i, j)) = self.planar else { return };
        let w = self.bias.world;
        self.set_offset(i, c * w[0] + s * w[1]);
        self.set_offset(j, -s * w[0] + c * w[1]);
    }

    /// The guard rails on the update just taken: kept, or rolled back.
    fn judge(&mut self) -> bool {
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
            if self.cfg.method == OnlineMethod::LastLayerRls {
                self.rls_p.clone_from(&self.rls_p_previous);
            }
            self.bias.clone_from(&self.bias_previous);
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
    /// Also returns the heading the pair's step started at.
    pub fn observe(&mut self, x: &[f64; 6], f: &[f64]) -> Option<(&[f64], &[f64], f64)> {
        let previous = self.last.take();
        let mut pair = None;
        if let Some((q, fp, h)) = &previous {
            let pred = self.nominal.predict(q, fp);
            for (e, &r) in self.eps.iter_mut().zip(&self.rows) {
                *e = (x[r] - pred[r]) / self.dt;
            }
            self.h.clone_from(h);
            pair = Some(q[2]);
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
        pair.map(|psi| (self.h.as_slice(), self.eps.as_slice(), psi))
    }
}
