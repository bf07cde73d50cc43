//! The pairs of eq. 17-19 from the stream of measured states and applied commands.

/// Why a [`PairBuilder`] cannot be made for a network.
#[derive(Debug, thiserror::Error)]
pub enum PairError {
    /// The window names a feature that is neither a state nor an input.
    #[error(transparent)]
    Feature(#[from] runtime::window::UnknownFeature),
    /// An output is not one of the axes `surge`, `sway`, `yaw`.
    #[error("unknown output axis `{0}` (expected surge, sway or yaw)")]
    UnknownOutput(String),
    /// The nominal model the targets are measured against.
    #[error(transparent)]
    Nominal(#[from] crate::NominalError),
}

/// Turns the stream of measured states and applied commands into the pairs of
/// eq. 17-19: on the sample of step `k` it returns `(h_{k-1}, eps_{k-1})`, the
/// window before step `k - 1` and the residual acceleration the nominal model
/// left unexplained over that step. Both online modes use it, so the learner
/// thread and the step-locked loop learn from exactly the same pairs.
pub struct PairBuilder {
    nominal: crate::NominalModel,
    /// The thrust the spec's `actuator_lag` makes of the commands, and its
    /// mean over the period of the last command observed.
    acting: crate::dataset::ActingThrust,
    acting_mean: Vec<f64>,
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
    pub fn new(spec: &codegen::Spec, layout: &runtime::ResidualLayout) -> Result<Self, PairError> {
        let window = runtime::HistoryWindow::new(&layout.features, layout.history)?;
        let rows = layout
            .outputs
            .iter()
            .map(|o| {
                let axis = ["surge", "sway", "yaw"].iter().position(|a| a == o);
                axis.map(|i| 3 + i).ok_or_else(|| PairError::UnknownOutput(o.clone()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let nominal = crate::NominalModel::new(spec)?;
        Ok(Self {
            acting: crate::dataset::ActingThrust::new(nominal.lag(), spec.dt),
            acting_mean: Vec::with_capacity(spec.nu()),
            nominal,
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
        self.acting.reset();
    }

    /// Takes the sample of the next step (measured state `x`, command `f`
    /// applied from it); returns the pair it completes, once the window is full.
    /// Also returns the heading the pair's step started at.
    pub fn observe(&mut self, x: &[f64; 6], f: &[f64]) -> Option<(&[f64], &[f64], f64)> {
        let previous = self.last.take();
        let mut pair = None;
        if let Some((q, fp, h)) = &previous {
            // The thrust acting over the previous step (its command `fp`
            // when the spec has no lag).
            debug_assert_eq!(self.acting_mean.len(), fp.len());
            let pred = self.nominal.predict(q, &self.acting_mean);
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
        let mean = self.acting.period(f);
        self.acting_mean.clear();
        self.acting_mean.extend_from_slice(mean);
        if self.window.filled() >= self.window.as_slice().len() / nf.max(1) {
            self.last = Some((*x, f.to_vec(), h));
        }
        pair.map(|psi| (self.h.as_slice(), self.eps.as_slice(), psi))
    }
}
