//! Recursive least squares on the output layer, with exponential forgetting: the hidden layers stay the
//! pretrained features.

use runtime::weights::Layer;

use super::pairs::Ring;
use super::OnlineConfig;
use crate::net::{self, Scratch};

/// The covariance of the output layer's `[weights | bias]` and the work vectors of an update.
pub(super) struct LastLayerRls {
    /// Row-major `m x m`, with `m` the last hidden width + 1.
    p: Vec<f64>,
    /// The covariance before the last update, restored with the weights on a rollback.
    previous: Vec<f64>,
    /// The regressor `[last hidden activations | 1]` and `P phi`.
    phi: Vec<f64>,
    pphi: Vec<f64>,
    /// The scratch of a one-sample forward pass.
    one: Scratch,
}

impl LastLayerRls {
    /// `P = prior I` for a network of layer `sizes`.
    pub(super) fn new(sizes: &[usize], prior: f64) -> Self {
        let m = sizes[sizes.len() - 2] + 1;
        let mut p = vec![0.0; m * m];
        (0..m).for_each(|i| p[i * m + i] = prior);
        Self { previous: p.clone(), p, phi: vec![0.0; m], pphi: vec![0.0; m], one: Scratch::new(sizes, 1) }
    }

    /// Remembers the covariance before an update.
    pub(super) fn save(&mut self) {
        self.previous.copy_from_slice(&self.p);
    }

    /// Returns to the covariance [`LastLayerRls::save`] remembered.
    pub(super) fn restore(&mut self) {
        self.p.copy_from_slice(&self.previous);
    }

    /// One update of the output layer of `layers` on the pair in `slot` of `ring` (the newest).
    pub(super) fn update(&mut self, layers: &mut [Layer], ring: &Ring, slot: usize, cfg: &OnlineConfig) {
        let (_, no) = ring.widths();
        self.one.input_mut(1).copy_from_slice(ring.input(slot));
        let last = layers.len() - 1;
        net::forward(layers, &mut self.one, 1);
        let m = self.phi.len();
        self.phi[..m - 1].copy_from_slice(self.one.activation(last, 1));
        self.phi[m - 1] = 1.0;
        let (p, phi, pphi) = (&mut self.p, &self.phi, &mut self.pphi);
        for i in 0..m {
            pphi[i] = (0..m).map(|j| p[i * m + j] * phi[j]).sum();
        }
        let lambda = cfg.forgetting;
        let denom = lambda + phi.iter().zip(pphi.iter()).map(|(a, b)| a * b).sum::<f64>();
        let y = self.one.output(1);
        let layer = &mut layers[last];
        for o in 0..no {
            // The a-priori error of output o, and its gain k = P phi / denom.
            let e = ring.targets[slot * no + o] - y[o];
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
        let cap = cfg.prior * m as f64;
        if trace > cap {
            p.iter_mut().for_each(|v| *v *= cap / trace);
        }
    }
}
