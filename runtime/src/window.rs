//! The residual's history window (eq. 17), kept from what the vessel did.
//!
//! Each control step the controller knows the measured state `q_k` and, after
//! solving, the command `f_k` it applies. The window the residual sees at step
//! `k` holds the samples `x_{k-1}, x_{k-2}, ..., x_{k-T}`, newest first, where
//! `x_j` is the per-sample features (e.g. `[u, v, r, f1..f4]`) of the measured
//! state and applied command at step `j`. [`HistoryWindow::push`] adds one
//! sample; [`HistoryWindow::as_slice`] is what [`crate::Rti::set_history`] takes.
//!
//! Before `T` samples exist the window is padded with the first sample pushed
//! (the vessel held where it was first seen), so the residual never sees zeros
//! that look like a sudden stop.

/// A rolling window of past feature samples, allocated once.
#[derive(Clone, Debug)]
pub struct HistoryWindow {
    /// Feature indices into `[q; f]` (states 0..6, inputs 6..).
    features: Vec<usize>,
    samples: usize,
    data: Vec<f64>,
    filled: usize,
}

/// A feature name that is neither a state nor an input.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("residual feature `{0}` is neither a state (x, y, psi, u, v, r) nor an input (f1, f2, ...)")]
pub struct UnknownFeature(pub String);

const STATES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];

impl HistoryWindow {
    /// A window of `samples` past samples of the named features (`u`, `f2`, ...).
    pub fn new(feature_names: &[String], samples: usize) -> Result<Self, UnknownFeature> {
        let features = feature_names
            .iter()
            .map(|n| {
                if let Some(i) = STATES.iter().position(|s| s == n) {
                    return Ok(i);
                }
                match n.strip_prefix('f').and_then(|k| k.parse::<usize>().ok()) {
                    Some(k) if k >= 1 => Ok(STATES.len() + k - 1),
                    _ => Err(UnknownFeature(n.clone())),
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        let data = vec![0.0; features.len() * samples];
        Ok(Self { features, samples, data, filled: 0 })
    }

    /// The window of a model's residual (an empty window without one).
    pub fn for_model<M: crate::Model>() -> Self {
        match M::residual_layout() {
            Some(l) => Self::new(&l.features, l.history).expect("generated feature names are states or inputs"),
            None => Self { features: vec![], samples: 0, data: vec![], filled: 0 },
        }
    }

    /// Feature indices into `[q; f]`.
    pub fn feature_indices(&self) -> &[usize] {
        &self.features
    }

    /// Writes the features of `(q, f)` into `out` (`features.len()` numbers).
    /// Indices past the given `q` and `f` read as 0.
    pub fn features_of(&self, q: &[f64], f: &[f64], out: &mut [f64]) {
        for (o, &i) in out.iter_mut().zip(&self.features) {
            *o = if i < STATES.len() { q.get(i) } else { f.get(i - STATES.len()) }.copied().unwrap_or(0.0);
        }
    }

    /// Adds the sample of measured state `q` and applied command `f` as the newest.
    pub fn push(&mut self, q: &[f64], f: &[f64]) {
        let nf = self.features.len();
        if nf == 0 || self.samples == 0 {
            return;
        }
        self.data.copy_within(0..nf * (self.samples - 1), nf);
        let mut row = [0.0; 64];
        let row = &mut row[..nf.min(64)];
        self.features_of(q, f, row);
        if self.filled == 0 {
            // Pad the whole window with the first sample.
            for chunk in self.data.chunks_exact_mut(nf) {
                chunk[..row.len()].copy_from_slice(row);
            }
        } else {
            self.data[..row.len()].copy_from_slice(row);
        }
        self.filled = (self.filled + 1).min(self.samples);
    }

    /// Forgets every sample (the next push pads the window again).
    pub fn clear(&mut self) {
        self.data.fill(0.0);
        self.filled = 0;
    }

    /// Samples pushed, up to the window length.
    pub fn filled(&self) -> usize {
        self.filled
    }

    /// The flattened window, newest sample first.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newest_first_and_padded_with_the_first_sample() {
        let names: Vec<String> = ["u", "r", "f2"].iter().map(|s| s.to_string()).collect();
        let mut w = HistoryWindow::new(&names, 3).unwrap();
        w.push(&[0.0, 0.0, 0.0, 1.0, 2.0, 3.0], &[10.0, 20.0]);
        assert_eq!(w.as_slice(), &[1.0, 3.0, 20.0, 1.0, 3.0, 20.0, 1.0, 3.0, 20.0]);
        w.push(&[0.0, 0.0, 0.0, 4.0, 5.0, 6.0], &[30.0, 40.0]);
        assert_eq!(w.as_slice(), &[4.0, 6.0, 40.0, 1.0, 3.0, 20.0, 1.0, 3.0, 20.0]);
        for k in 0..5 {
            let k = k as f64;
            w.push(&[0.0, 0.0, 0.0, k, 0.0, 0.0], &[0.0, -k]);
        }
        assert_eq!(w.as_slice(), &[4.0, 0.0, -4.0, 3.0, 0.0, -3.0, 2.0, 0.0, -2.0]);
        assert_eq!(w.filled(), 3);
    }

    #[test]
    fn unknown_feature_is_named() {
        let names = vec!["u".to_string(), "speed".to_string()];
        assert_eq!(HistoryWindow::new(&names, 2).unwrap_err(), UnknownFeature("speed".into()));
    }
}
