//! The output-bias estimate: the exponentially weighted mean of what the network leaves unexplained, a
//! disturbance estimate as in offset-free MPC, in the body frame or with surge and sway as one world-frame
//! vector.

use runtime::weights::{Layer, Normalization};

use super::{BiasFrame, OnlineConfig};
use crate::net::{self, Scratch};

/// The output offsets the bias tracks, in physical units (m/s^2, rad/s^2).
#[derive(Clone, Debug, Default)]
pub(super) struct BiasState {
    /// Per output, in the body frame (what is added to the pretrained bias).
    pub(super) body: Vec<f64>,
    /// The world-frame surge-sway offset (world frame only).
    pub(super) world: [f64; 2],
}

impl BiasState {
    /// Becomes a copy of `other` without allocating (same number of outputs).
    fn copy_from(&mut self, other: &BiasState) {
        self.body.copy_from_slice(&other.body);
        self.world = other.world;
    }
}

/// The tracked offsets, those before the last update, and the buffers of an update.
pub(super) struct OutputBias {
    pub(super) now: BiasState,
    /// The offsets before the last update, restored with the weights on a rollback.
    pub(super) previous: BiasState,
    /// Indices of the surge and sway outputs, when the network has both.
    pub(super) planar: Option<(usize, usize)>,
    /// The per-output error, reused so a step does not allocate.
    err: Vec<f64>,
    /// The scratch of a one-sample forward pass.
    one: Scratch,
}

impl OutputBias {
    /// Zero offsets for a network of layer `sizes` with the named `outputs`.
    pub(super) fn new(sizes: &[usize], outputs: &[String]) -> Self {
        let no = outputs.len();
        let bias = BiasState { body: vec![0.0; no], world: [0.0; 2] };
        let at = |n: &str| outputs.iter().position(|o| o == n);
        Self {
            previous: bias.clone(),
            now: bias,
            planar: at("surge").zip(at("sway")),
            err: Vec::with_capacity(no),
            one: Scratch::new(sizes, 1),
        }
    }

    /// Remembers the offsets before an update.
    pub(super) fn save(&mut self) {
        self.previous.copy_from(&self.now);
    }

    /// Returns to the offsets [`OutputBias::save`] remembered.
    pub(super) fn restore(&mut self) {
        self.now.copy_from(&self.previous);
    }

    /// Moves the offsets towards the network's error on the scaled pair (`input`, `target`) whose step
    /// started at heading `psi`, and the output layer's bias of `layers` with them.
    pub(super) fn update(
        &mut self,
        layers: &mut [Layer],
        (input, target, psi): (&[f64], &[f64], f64),
        norm: &Normalization,
        cfg: &OnlineConfig,
    ) {
        let no = target.len();
        let world = cfg.frame == BiasFrame::World && self.planar.is_some();
        let (c, s) = (psi.cos(), psi.sin());
        if world {
            // The world-frame offset as it acts at this pair's heading.
            self.rotate_world_bias(layers, norm, c, s);
        }
        // The network's error on the pair, in physical units (reused buffer).
        let mut e = std::mem::take(&mut self.err);
        self.one.input_mut(1).copy_from_slice(input);
        net::forward(layers, &mut self.one, 1);
        e.clear();
        e.extend((0..no).map(|o| (target[o] - self.one.output(1)[o]) * norm.output_scale[o]));
        let gain = 1.0 - cfg.forgetting;
        match (world, self.planar) {
            (true, Some((i, j))) => {
                // The body-frame error turned into the world frame, R(psi) e.
                self.now.world[0] += gain * (c * e[i] - s * e[j]);
                self.now.world[1] += gain * (s * e[i] + c * e[j]);
                self.rotate_world_bias(layers, norm, c, s);
                for o in (0..no).filter(|&o| o != i && o != j) {
                    self.set_offset(layers, norm, o, self.now.body[o] + gain * e[o]);
                }
            }
            _ => {
                for (o, e) in e.iter().enumerate() {
                    self.set_offset(layers, norm, o, self.now.body[o] + gain * e);
                }
            }
        }
        self.err = e;
    }

    /// Sets output `o`'s tracked offset (physical units), moving the output
    /// layer's bias by the change (so Adam's own bias updates are kept).
    fn set_offset(&mut self, layers: &mut [Layer], norm: &Normalization, o: usize, value: f64) {
        let last = layers.len() - 1;
        layers[last].b[o] += (value - self.now.body[o]) / norm.output_scale[o];
        self.now.body[o] = value;
    }

    /// Sets the surge and sway offsets to the world-frame offset seen at heading
    /// `(cos, sin)`: `R(psi)' w`.
    fn rotate_world_bias(&mut self, layers: &mut [Layer], norm: &Normalization, c: f64, s: f64) {
        let Some((i, j)) = self.planar else { return };
        let w = self.now.world;
        self.set_offset(layers, norm, i, c * w[0] + s * w[1]);
        self.set_offset(layers, norm, j, -s * w[0] + c * w[1]);
    }
}
