//! Algorithm 1 in the closed loop, in its two modes.
//!
//! - [`Online`], step-locked: after every control step the residual error of
//!   the previous step (eq. 19) trains the network, and the controller plans the
//!   next step with the updated weights. Everything runs on the loop's thread in
//!   a fixed order, so a run is reproducible bit for bit.
//! - [`Deployed`], deployment mode: the same learner runs in its own thread
//!   ([`learn::deploy`]); the controller sends it samples and picks up its
//!   weights at the next step, without waiting for it.

use crate::Controller;
use learn::deploy::{LearnerReport, LearnerThread};
use learn::online::{OnlineConfig, OnlineLearner, OnlineStats, PairBuilder};
use runtime::WeightsFile;

/// What online learning did in a run (the JSON of `asv track` and `asv compare`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct OnlineReport {
    /// `"step-locked"` or `"learner thread"`.
    pub mode: &'static str,
    /// The settings.
    pub config: OnlineConfig,
    /// Pairs learned from, updates kept, updates rolled back by the guard rails.
    pub learner: OnlineStats,
    /// Learner thread only: samples it received, gaps (dropped samples) where
    /// its window restarted, weight sets it published; `None` if it panicked.
    pub thread: Option<LearnerReport>,
    /// Learner thread only: the control thread's side (samples sent and
    /// dropped, weight sets applied and refused, the version in use).
    pub link: Option<runtime::LinkCounters>,
}

/// A controller with a residual whose weights learn online, step-locked.
pub struct Online {
    inner: Box<dyn Controller>,
    learner: OnlineLearner,
    pairs: PairBuilder,
    name: String,
    cfg: OnlineConfig,
}

impl Online {
    /// `inner` must already run `pretrained`; `spec` gives the nominal model of eq. 19.
    pub fn new(
        inner: Box<dyn Controller>,
        spec: &codegen::Spec,
        pretrained: &WeightsFile,
        cfg: OnlineConfig,
    ) -> Result<Self, String> {
        let name = format!("{} + online learning (step-locked, {})", inner.name(), cfg.describe());
        Ok(Self {
            learner: OnlineLearner::new(pretrained, cfg.clone())?,
            cfg,
            pairs: PairBuilder::new(spec, &pretrained.layout)?,
            inner,
            name,
        })
    }

    /// What the learner did.
    pub fn stats(&self) -> OnlineStats {
        self.learner.stats()
    }
}

impl Controller for Online {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6], f: &mut [f64]) -> Result<(), String> {
        self.inner.step(x_ref, u_ref, x_hat, f)
    }
    fn applied(&mut self, x_hat: &[f64; 6], f: &[f64]) {
        self.inner.applied(x_hat, f);
        // eps_{k-1} from the previous sample and this measurement (eq. 19), then one
        // learning step, then the new weights for the next plan (Algorithm 1).
        if let Some((h, eps, psi)) = self.pairs.observe(x_hat, f) {
            self.learner.push_at(h, eps, psi);
            if self.learner.step() {
                // The learner guarantees shapes and finiteness; a refusal keeps the old weights.
                let _ = self.inner.set_weights(&self.learner.weights(), "online");
            }
        }
    }
    fn fallbacks(&self) -> u64 {
        self.inner.fallbacks()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
    fn last_failed(&self) -> bool {
        self.inner.last_failed()
    }
    fn history(&self) -> Option<&[f64]> {
        self.inner.history()
    }
    fn set_weights(&mut self, weights: &WeightsFile, name: &str) -> Result<(), String> {
        self.inner.set_weights(weights, name)
    }
    crate::forward_model!(inner);
    fn reference_lead(&self) -> usize {
        self.inner.reference_lead()
    }
    fn finish_learning(&mut self) -> Option<OnlineReport> {
        Some(OnlineReport {
            mode: "step-locked",
            config: self.cfg.clone(),
            learner: self.learner.stats(),
            thread: None,
            link: None,
        })
    }
}

/// A controller with a residual whose weights a learner thread trains
/// (deployment mode).
pub struct Deployed {
    inner: Box<dyn Controller>,
    thread: Option<LearnerThread>,
    name: String,
    cfg: OnlineConfig,
    report: Option<LearnerReport>,
}

impl Deployed {
    /// `inner` must already run `pretrained`; the learner thread starts here,
    /// with a ring of `capacity` samples.
    pub fn new(
        mut inner: Box<dyn Controller>,
        spec: &codegen::Spec,
        pretrained: &WeightsFile,
        cfg: OnlineConfig,
        capacity: usize,
    ) -> Result<Self, String> {
        let name = format!("{} + online learning (learner thread, {})", inner.name(), cfg.describe());
        let (link, thread) = learn::deploy::spawn(spec, pretrained, cfg.clone(), capacity)?;
        inner.attach_learner(link)?;
        Ok(Self { inner, thread: Some(thread), name, cfg, report: None })
    }

    /// Stops the learner thread (after it has used every sample sent) and
    /// returns what it did; `None` if it panicked. Later calls return the same.
    pub fn stop_learner(&mut self) -> Option<LearnerReport> {
        if let Some(t) = self.thread.take() {
            self.report = t.stop();
        }
        self.report
    }
}

impl Controller for Deployed {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6], f: &mut [f64]) -> Result<(), String> {
        self.inner.step(x_ref, u_ref, x_hat, f)
    }
    fn applied(&mut self, x_hat: &[f64; 6], f: &[f64]) {
        self.inner.applied(x_hat, f);
    }
    fn fallbacks(&self) -> u64 {
        self.inner.fallbacks()
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
    fn last_failed(&self) -> bool {
        self.inner.last_failed()
    }
    fn history(&self) -> Option<&[f64]> {
        self.inner.history()
    }
    fn link_counters(&self) -> Option<runtime::LinkCounters> {
        self.inner.link_counters()
    }
    crate::forward_model!(inner);
    fn reference_lead(&self) -> usize {
        self.inner.reference_lead()
    }
    fn finish_learning(&mut self) -> Option<OnlineReport> {
        let thread = self.stop_learner();
        Some(OnlineReport {
            mode: "learner thread",
            config: self.cfg.clone(),
            learner: thread.map(|t| t.learner).unwrap_or_default(),
            thread,
            link: self.inner.link_counters(),
        })
    }
}
