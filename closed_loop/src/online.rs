//! Algorithm 1 in the closed loop, in its two modes.
//!
//! - [`Online`], step-locked: after every control step the residual error of
//!   the previous step (eq. 19) trains the network, and the controller plans the
//!   next step with the updated weights. Everything runs on the loop's thread in
//!   a fixed order, so a run is reproducible bit for bit.
//! - [`Deployed`], deployment mode: the same learner runs in its own thread
//!   ([`learn::deploy`]); the controller sends it samples and picks up its
//!   weights at the next step, without waiting for it.

use crate::{Controller, Error, Learning, PredictionModel, Status};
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
    ) -> Result<Self, Error> {
        // The learned corrections (the network's weights, its output bias) act
        // through the spec's residual: without one they would change nothing.
        if spec.residual.is_none() {
            return Err(Error::unsupported(inner.name(), crate::Missing::Residual));
        }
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

    /// The learner (its pairs, guard errors and weights).
    pub fn learner(&self) -> &OnlineLearner {
        &self.learner
    }

    /// The learner, mutably (e.g. for [`OnlineLearner::guard_errors`]).
    pub fn learner_mut(&mut self) -> &mut OnlineLearner {
        &mut self.learner
    }
}

impl Controller for Online {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        self.inner.step(x_ref, u_ref, x_hat, f)
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        self.inner.applied(x_hat, f);
        // eps_{k-1} from the previous sample and this measurement (eq. 19), then one
        // learning step, then the new weights for the next plan (Algorithm 1).
        let Ok(x_hat) = <&[f64; 6]>::try_from(x_hat) else { return };
        if let Some((h, eps, psi)) = self.pairs.observe(x_hat, f) {
            self.learner.push_at(h, eps, psi);
            if self.learner.step() {
                // The learner guarantees shapes and finiteness; a refusal keeps the old weights.
                let _ = self.inner.set_weights(&self.learner.weights(), "online");
            }
        }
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
        Some(self)
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
    fn reference_lead(&self) -> usize {
        self.inner.reference_lead()
    }
}

impl Learning for Online {
    fn attach_learner(&mut self, _link: runtime::LearnerLink) -> Result<(), Error> {
        // It learns on the loop's thread; a second learner would fight it.
        Err(Error::Mismatch(format!("{} learns step-locked and takes no learner thread", self.name)))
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
    ) -> Result<Self, Error> {
        if spec.residual.is_none() {
            return Err(Error::unsupported(inner.name(), crate::Missing::Residual));
        }
        let name = format!("{} + online learning (learner thread, {})", inner.name(), cfg.describe());
        let (link, thread) = learn::deploy::spawn(spec, pretrained, cfg.clone(), capacity)?;
        let label = inner.name();
        inner.learning().ok_or_else(|| Error::unsupported(label, crate::Missing::Residual))?.attach_learner(link)?;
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
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        self.inner.step(x_ref, u_ref, x_hat, f)
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        self.inner.applied(x_hat, f);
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
        Some(self)
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.last_guess()
    }
    fn reference_lead(&self) -> usize {
        self.inner.reference_lead()
    }
}

impl Learning for Deployed {
    fn attach_learner(&mut self, _link: runtime::LearnerLink) -> Result<(), Error> {
        Err(Error::Mismatch(format!("{} already has its learner thread", self.name)))
    }
    fn finish_learning(&mut self) -> Option<OnlineReport> {
        let thread = self.stop_learner();
        let link = self.inner.status().link;
        Some(OnlineReport {
            mode: "learner thread",
            config: self.cfg.clone(),
            learner: thread.map(|t| t.learner).unwrap_or_default(),
            thread,
            link,
        })
    }
}
