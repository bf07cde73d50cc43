//! Online learning (section IV-C, Algorithm 1), step-locked: the residual keeps
//! training on the vessel's own recent data while the controller runs.
//!
//! Each control step the caller pushes the newest pair `(h_{k-1}, eps_{k-1})`
//! (eq. 17 and 19) and calls [`OnlineLearner::step`], which takes Adam steps on
//! minibatches drawn from a bounded replay buffer (the newest training pair
//! always included) in the scaled space the network was pretrained in.
//!
//! **Held-out pairs.** With `holdout_every = k` (default 4), every k-th pair
//! pushed (the 4th, 8th, ...) goes into a ring of the `guard_window` newest
//! held-out pairs instead of the replay buffer. Adam's minibatches draw from
//! the replay buffer only, so the guard rails judge every Adam update on recent
//! pairs it was not trained on. The output bias and last-layer RLS are
//! recursive filters that take each pair once, as it arrives: they follow
//! every pair, held-out ones too (skipping a quarter of the measurements would
//! only make them lag), and one pair moves them by a share of about
//! `1 - forgetting` (RLS: one pair among its `1 / (1 - forgetting)` pairs of
//! memory); they are judged on the same held-out ring. With `method =
//! "adam_and_bias"` the Adam part never sees a held-out pair and the bias part
//! follows all. `holdout_every` 0 or 1 switches holding out off: then every pair
//! trains and the guard judges on the newest `guard_window` pairs of the
//! replay buffer (the rule before 2026-12-19).
//!
//! **Guard rails.** After every update the squared errors (scaled outputs) on
//! the guard window (the newest `guard_window` held-out pairs) are computed
//! for the updated weights (mean `e`), for the weights they replace (`e_prev`),
//! for the nominal model, whose residual is zero (`e_nom`), and for the
//! pretrained network the learner started from (`e_pre`, each pair's once,
//! when it arrives). The world-frame bias is applied to each pair at that
//! pair's heading. The update is **kept** when its outputs there are finite
//! and within `plausible` times the largest |residual| seen, and
//!
//! ```text
//! e is no worse than min(e_nom, e_pre)   or   e < e_prev
//! ```
//!
//! "No worse" is a paired comparison with the better reference: the mean over
//! the window of the per-pair difference of squared errors at most
//! `guard_tolerance` (default 2) standard errors of that mean above zero
//! (`guard_tolerance = 0`: `e <= min(e_nom, e_pre)` as it stands). With the
//! scenario's sensor noise on, the residual targets are dominated by the noise
//! differentiated (about 0.14 m/s^2 from 1 cm/s), and comparing the bare means
//! rolled back a quarter of the output bias's updates as noise fell, which
//! stalled it (seeds 6-10: 0.0339 m against 0.0210 m with no rails; with the
//! tolerance 0.0217 m and 35 rollbacks in 8580). The second condition lets
//! weights already worse than both references (the window moved on, or a bad
//! start) improve. Otherwise the update is **rolled back** and counted: the
//! weights, Adam's moments and step count, the RLS covariance and the output
//! bias all return to what they were before it, so a rolled-back update leaves
//! no trace but the minibatch draws, and the controller keeps the weights it
//! had. With the moments restored, a learning rate whose first Adam step is
//! already harmful is refused for good. `guard_rails = false` keeps every
//! update whose outputs are finite (to measure what the rails prevent; not for
//! a vessel).
//!
//! **What the rails cannot see.** They judge prediction: an update that fits
//! the training pairs but not the held-out ones (too large a step, noise
//! learned) is refused. A network that predicts the closed loop's own data
//! better but steers worse passes: Adam at 1e-3 on the paper's scenario,
//! clean, ends with a held-out error of 0.094 against the pretrained net's
//! 0.126 and 1.72x the pretrained controller's distance error
//! (`tests/tests/guard_rails.rs`), because in the closed loop the thrust
//! features correlate with the disturbance the controller pushes against.
//!
//! A step allocates nothing: the rings, the batch, the copies of the state it
//! may roll back to and the batched passes' scratch are all sized at
//! construction (`tests/tests/guard_rails.rs` counts).
//!
//! **Layout.** [`OnlineLearner`] holds what every method shares (the weights, the copy it rolls back to,
//! the pairs and the guard rails) and one update per method: `adam` (Algorithm 1), `rls` (last-layer
//! recursive least squares), `bias` (the output-bias estimate), or Adam and the bias together. `pairs`
//! keeps the replay buffer and the held-out ring, `guard` judges each update, `pair_builder` turns the
//! measured stream into pairs, and `config` holds the settings and their defaults.

mod adam;
mod bias;
mod config;
mod guard;
mod pair_builder;
mod pairs;
mod rls;
#[cfg(test)]
mod tests;

use runtime::weights::{Layer, Normalization};
use runtime::WeightsFile;

use crate::net;
use adam::AdamSteps;
use bias::{BiasState, OutputBias};
pub use config::{BiasFrame, OnlineConfig, OnlineConfigError, OnlineMethod};
use guard::{Candidate, Guard};
pub use pair_builder::{PairBuilder, PairError};
use pairs::Pairs;
pub use pairs::Pool;
use rls::LastLayerRls;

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

/// The guard rails' errors on their window: mean squared error over the
/// window's pairs and outputs, in the network's scaled outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuardErrors {
    /// The weights in use.
    pub weights: f64,
    /// The nominal model (residual zero).
    pub nominal: f64,
    /// The pretrained network the learner started from.
    pub pretrained: f64,
    /// Pairs in the window.
    pub pairs: usize,
}

/// What an update is, with the state it keeps between updates ([`OnlineMethod`]'s variants).
enum Update {
    Adam(AdamSteps),
    LastLayerRls(LastLayerRls),
    OutputBias(OutputBias),
    AdamAndBias(AdamSteps, OutputBias),
}

impl Update {
    fn new(pretrained: &WeightsFile, cfg: &OnlineConfig) -> Self {
        let (sizes, outputs) = (pretrained.layout.sizes(), &pretrained.layout.outputs);
        match cfg.method {
            OnlineMethod::Adam => Update::Adam(AdamSteps::new(pretrained, cfg)),
            OnlineMethod::LastLayerRls => Update::LastLayerRls(LastLayerRls::new(&sizes, cfg.prior)),
            OnlineMethod::OutputBias => Update::OutputBias(OutputBias::new(&sizes, outputs)),
            OnlineMethod::AdamAndBias => {
                Update::AdamAndBias(AdamSteps::new(pretrained, cfg), OutputBias::new(&sizes, outputs))
            }
        }
    }

    /// Remembers the state before an update.
    fn save(&mut self) {
        match self {
            Update::Adam(adam) => adam.save(),
            Update::LastLayerRls(rls) => rls.save(),
            Update::OutputBias(bias) => bias.save(),
            Update::AdamAndBias(adam, bias) => {
                adam.save();
                bias.save();
            }
        }
    }

    /// Returns to the state [`Update::save`] remembered.
    fn restore(&mut self) {
        match self {
            Update::Adam(adam) => adam.restore(),
            Update::LastLayerRls(rls) => rls.restore(),
            Update::OutputBias(bias) => bias.restore(),
            Update::AdamAndBias(adam, bias) => {
                adam.restore();
                bias.restore();
            }
        }
    }

    /// One update of `layers` from `pairs`: Adam on minibatches of the replay buffer, RLS and the bias on
    /// the newest pair (held out or not).
    fn apply(&mut self, layers: &mut [Layer], pairs: &Pairs, norm: &Normalization, cfg: &OnlineConfig) {
        let (ring, slot) = pairs.newest();
        let newest = (ring.input(slot), ring.target(slot), ring.headings[slot]);
        match self {
            Update::Adam(adam) => adam.update(layers, &pairs.train, cfg),
            Update::LastLayerRls(rls) => rls.update(layers, ring, slot, cfg),
            Update::OutputBias(bias) => bias.update(layers, newest, norm, cfg),
            Update::AdamAndBias(adam, bias) => {
                adam.update(layers, &pairs.train, cfg);
                bias.update(layers, newest, norm, cfg);
            }
        }
    }

    fn bias(&self) -> Option<&OutputBias> {
        match self {
            Update::OutputBias(bias) | Update::AdamAndBias(_, bias) => Some(bias),
            Update::Adam(_) | Update::LastLayerRls(_) => None,
        }
    }

    fn adam(&self) -> Option<&AdamSteps> {
        match self {
            Update::Adam(adam) | Update::AdamAndBias(adam, _) => Some(adam),
            Update::LastLayerRls(_) | Update::OutputBias(_) => None,
        }
    }
}

/// The weights now, or those before the last update.
#[derive(Clone, Copy)]
enum Which {
    Current,
    Previous,
}

/// The step-locked online learner.
pub struct OnlineLearner {
    cfg: OnlineConfig,
    file: WeightsFile,
    norm: Normalization,
    layers: Vec<Layer>,
    /// The weights before the last update, restored on a rollback.
    previous: Vec<Layer>,
    update: Update,
    pairs: Pairs,
    guard: Guard,
    stats: OnlineStats,
}

impl OnlineLearner {
    /// A learner that starts from `pretrained` (its normalisation, if any, is kept
    /// and the layers train in that scaled space; masked inputs stay masked).
    pub fn new(pretrained: &WeightsFile, cfg: OnlineConfig) -> Result<Self, OnlineConfigError> {
        Self::check(&cfg)?;
        let l = &pretrained.layout;
        let (ni, no) = (l.inputs(), l.outputs.len());
        let norm = pretrained.normalization.clone().unwrap_or(Normalization {
            input_mean: vec![0.0; ni],
            input_std: vec![1.0; ni],
            output_scale: vec![1.0; no],
        });
        Ok(Self {
            layers: pretrained.layers.clone(),
            previous: pretrained.layers.clone(),
            update: Update::new(pretrained, &cfg),
            pairs: Pairs::new(&cfg, ni, no),
            guard: Guard::new(&pretrained.layers, &l.sizes(), cfg.guard_window),
            stats: OnlineStats::default(),
            file: pretrained.clone(),
            norm,
            cfg,
        })
    }

    /// Whether `cfg` is usable; the error names the first setting that is not
    /// (the same as [`OnlineConfig::validate`]).
    pub fn check(cfg: &OnlineConfig) -> Result<(), OnlineConfigError> {
        cfg.validate()
    }

    /// Adds the pair of raw window `h` and residual acceleration `eps` (the
    /// heading is taken as 0: see [`OnlineLearner::push_at`]).
    pub fn push(&mut self, h: &[f64], eps: &[f64]) {
        self.push_at(h, eps, 0.0);
    }

    /// Adds a pair whose step started at heading `psi` (rad), which the
    /// world-frame bias needs. Every `holdout_every`-th pair goes to the
    /// held-out ring, the others to the replay buffer.
    pub fn push_at(&mut self, h: &[f64], eps: &[f64], psi: f64) {
        let (ni, no) = (self.norm.input_mean.len(), self.norm.output_scale.len());
        if h.len() != ni || eps.len() != no || h.iter().chain(eps).any(|v| !v.is_finite()) || !psi.is_finite() {
            return;
        }
        self.guard.saw_targets(eps);
        if let Some((ring, slot)) = self.pairs.push(self.stats.pairs, h, eps, psi, &self.norm) {
            // A pair the guard judges on.
            self.guard.score_pretrained(ring, slot);
        }
        self.stats.pairs += 1;
    }

    /// The weights `which` with the world-frame bias they carry, for the guard rails.
    fn candidate<'a>(layers: &'a [Layer], update: &'a Update, cfg: &OnlineConfig, which: Which) -> Candidate<'a> {
        let world = match update.bias() {
            Some(bias) if cfg.frame == BiasFrame::World => bias.planar.map(|ij| {
                let state: &BiasState = match which {
                    Which::Current => &bias.now,
                    Which::Previous => &bias.previous,
                };
                (ij, state)
            }),
            _ => None,
        };
        (layers, world)
    }

    /// The guard window's sums for the current or previous weights.
    fn window_sums(&mut self, which: Which) -> Option<guard::WindowSums> {
        let layers = match which {
            Which::Current => &self.layers,
            Which::Previous => &self.previous,
        };
        let candidate = Self::candidate(layers, &self.update, &self.cfg, which);
        self.guard.window_sums(candidate, self.pairs.guard_ring(), &self.norm, &self.cfg)
    }

    /// Takes the configured update; returns whether the weights changed (the
    /// caller then publishes [`OnlineLearner::weights`]).
    pub fn step(&mut self) -> bool {
        if self.pairs.total() < self.cfg.warmup.max(self.cfg.batch)
            || self.pairs.train.len == 0
            || self.pairs.guard_ring().len == 0
        {
            return false;
        }
        net::copy_layers(&mut self.previous, &self.layers);
        self.update.save();
        self.update.apply(&mut self.layers, &self.pairs, &self.norm, &self.cfg);
        self.judge()
    }

    /// The guard rails on the update just taken: kept, or rolled back (see the
    /// module documentation for the rule).
    fn judge(&mut self) -> bool {
        let current = Self::candidate(&self.layers, &self.update, &self.cfg, Which::Current);
        let previous = Self::candidate(&self.previous, &self.update, &self.cfg, Which::Previous);
        if self.guard.keeps(current, previous, self.pairs.guard_ring(), &self.norm, &self.cfg) {
            self.stats.updates += 1;
            true
        } else {
            net::copy_layers(&mut self.layers, &self.previous);
            self.update.restore();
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

    /// The mean squared errors (scaled) of the weights before the last update
    /// and of the nominal model on the guard window, for reports; `None` before
    /// the window has a pair, or when those weights' outputs are not plausible.
    pub fn recent_errors(&mut self) -> Option<(f64, f64)> {
        if self.pairs.guard_ring().len == 0 {
            return None;
        }
        let s = self.window_sums(Which::Previous)?;
        let d = (s.n * self.norm.output_scale.len()) as f64;
        Some((s.err / d, s.nominal / d))
    }

    /// The guard rails' errors of the weights in use on their window (the
    /// newest `guard_window` held-out pairs); `None` before the window has a
    /// pair, or when the outputs are not plausible.
    pub fn guard_errors(&mut self) -> Option<GuardErrors> {
        if self.pairs.guard_ring().len == 0 {
            return None;
        }
        let s = self.window_sums(Which::Current)?;
        let d = (s.n * self.norm.output_scale.len()) as f64;
        Some(GuardErrors { weights: s.err / d, nominal: s.nominal / d, pretrained: s.pretrained / d, pairs: s.n })
    }

    /// Pairs `pool` holds now.
    pub fn pool_len(&self, pool: Pool) -> usize {
        self.pairs.ring(pool).len
    }

    /// The `i`-th newest pair of `pool` (0 = newest) as it was pushed, in
    /// physical units (up to the rounding of the scaling): the window `h`, the
    /// residual acceleration `eps` and the heading; `None` past the pool's end.
    pub fn pair(&self, pool: Pool, i: usize) -> Option<(Vec<f64>, Vec<f64>, f64)> {
        self.pairs.physical(pool, i, &self.norm)
    }

    /// Adam's state now (moments and step count), e.g. to check a rollback
    /// restored it; `None` for a method without Adam steps.
    pub fn adam_state(&self) -> Option<(&[Layer], &[Layer], i32)> {
        self.update.adam().map(AdamSteps::state)
    }

    /// The settings.
    pub fn config(&self) -> &OnlineConfig {
        &self.cfg
    }

    /// What the learner did so far.
    pub fn stats(&self) -> OnlineStats {
        self.stats
    }
}
