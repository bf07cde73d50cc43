//! Algorithm 1 in the closed loop, step-locked: after every control step the
//! residual error of the previous step (eq. 19) trains the network, and the
//! controller plans the next step with the updated weights. Everything runs on
//! the loop's thread in a fixed order, so a run is reproducible bit for bit.

use crate::Controller;
use learn::online::{OnlineConfig, OnlineLearner, OnlineStats};
use runtime::{HistoryWindow, WeightsFile};

/// A controller with a residual whose weights learn online.
pub struct Online {
    inner: Box<dyn Controller>,
    learner: OnlineLearner,
    nominal: learn::NominalModel,
    window: HistoryWindow,
    dt: f64,
    rows: Vec<usize>,
    name: String,
    /// The previous step's measured state, applied command and window `h_{k-1}`.
    last: Option<([f64; 6], Vec<f64>, Vec<f64>)>,
}

impl Online {
    /// `inner` must already run `pretrained`; `spec` gives the nominal model of eq. 19.
    pub fn new(
        inner: Box<dyn Controller>,
        spec: &codegen::Spec,
        pretrained: &WeightsFile,
        cfg: OnlineConfig,
    ) -> Result<Self, String> {
        let layout = &pretrained.layout;
        let window = HistoryWindow::new(&layout.features, layout.history).map_err(|e| e.to_string())?;
        let rows = layout
            .outputs
            .iter()
            .map(|o| ["surge", "sway", "yaw"].iter().position(|a| a == o).map(|i| 3 + i))
            .collect::<Option<Vec<_>>>()
            .ok_or("unknown output axis")?;
        let name = format!("{} + online learning (lr {:e})", inner.name(), cfg.lr);
        Ok(Self {
            learner: OnlineLearner::new(pretrained, cfg)?,
            nominal: learn::NominalModel::new(spec)?,
            window,
            dt: spec.dt,
            rows,
            inner,
            name,
            last: None,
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
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6]) -> Result<Vec<f64>, String> {
        self.inner.step(x_ref, u_ref, x_hat)
    }
    fn applied(&mut self, x_hat: &[f64; 6], f: &[f64]) {
        self.inner.applied(x_hat, f);
        // eps_{k-1} from the previous sample and this measurement (eq. 19), then one
        // learning step, then the new weights for the next plan (Algorithm 1).
        if let Some((q, fp, h)) = self.last.take() {
            let pred = self.nominal.predict(&q, &fp);
            let eps: Vec<f64> = self.rows.iter().map(|&r| (x_hat[r] - pred[r]) / self.dt).collect();
            self.learner.push(&h, &eps);
            if self.learner.step() {
                // The learner guarantees shapes and finiteness; a refusal keeps the old weights.
                let _ = self.inner.set_weights(&self.learner.weights(), "online");
            }
        }
        // h_k: this sample's features, then the window before it.
        let nf = self.window.feature_indices().len();
        let mut h = vec![0.0; nf];
        if self.window.filled() == 0 {
            self.window.push(x_hat, &vec![0.0; f.len()]);
        }
        self.window.features_of(x_hat, f, &mut h);
        h.extend_from_slice(self.window.as_slice());
        self.window.push(x_hat, f);
        if self.window.filled() >= self.window.as_slice().len() / nf.max(1) {
            self.last = Some((*x_hat, f.to_vec(), h));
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
}
