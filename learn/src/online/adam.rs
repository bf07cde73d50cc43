//! Algorithm 1's update: Adam steps on every layer, on minibatches drawn from the replay buffer.

use rand::{Rng, SeedableRng};
use runtime::weights::Layer;
use runtime::WeightsFile;

use super::pairs::Ring;
use super::OnlineConfig;
use crate::net::{self, Adam, Scratch};

/// Adam's state, the copy an update may roll back to, and the buffers of a minibatch, all sized once.
pub(super) struct AdamSteps {
    adam: Adam,
    /// Adam's state before the last update, restored with the weights on a rollback.
    previous: Adam,
    grads: Vec<Layer>,
    scratch: Scratch,
    /// A minibatch's targets.
    pub(super) batch_targets: Vec<f64>,
    rng: rand::rngs::StdRng,
    /// Inputs whose first-layer column is zero (masked in training), kept so.
    frozen: Vec<usize>,
    /// Buffer slots of the pairs being batched, reused so a step does not allocate.
    slots: Vec<usize>,
}

impl AdamSteps {
    /// Adam from zero moments on `pretrained`'s layers, the minibatch draws seeded by `cfg.seed`.
    pub(super) fn new(pretrained: &WeightsFile, cfg: &OnlineConfig) -> Self {
        let (ni, no) = (pretrained.layout.inputs(), pretrained.layout.outputs.len());
        let first = &pretrained.layers[0];
        let frozen = (0..ni).filter(|&j| (0..first.n_out).all(|o| first.w[o * ni + j] == 0.0)).collect();
        let adam = Adam::new(&pretrained.layers);
        Self {
            previous: adam.clone(),
            adam,
            grads: net::zero_grads(&pretrained.layers),
            scratch: Scratch::new(&pretrained.layout.sizes(), cfg.batch),
            batch_targets: vec![0.0; no * cfg.batch],
            rng: rand::rngs::StdRng::seed_from_u64(cfg.seed),
            frozen,
            slots: Vec::with_capacity(cfg.batch),
        }
    }

    /// Remembers the state before an update.
    pub(super) fn save(&mut self) {
        self.previous.copy_from(&self.adam);
    }

    /// Returns to the state [`AdamSteps::save`] remembered.
    pub(super) fn restore(&mut self) {
        self.adam.copy_from(&self.previous);
    }

    /// The configured Adam steps on minibatches of the replay buffer `train` (its newest pair always in;
    /// held-out pairs are never in it).
    pub(super) fn update(&mut self, layers: &mut [Layer], train: &Ring, cfg: &OnlineConfig) {
        let b = cfg.batch;
        let (ni, no) = train.widths();
        for _ in 0..cfg.steps_per_tick {
            let mut slots = std::mem::take(&mut self.slots);
            slots.clear();
            slots.push(train.newest(0));
            while slots.len() < b {
                let i = self.rng.random_range(0..train.len);
                slots.push(train.newest(i));
            }
            let input = self.scratch.input_mut(b);
            for (c, &s) in slots.iter().enumerate() {
                input[c * ni..(c + 1) * ni].copy_from_slice(train.input(s));
                self.batch_targets[c * no..(c + 1) * no].copy_from_slice(train.target(s));
            }
            self.slots = slots;
            let t = &self.batch_targets[..no * b];
            net::loss_and_grad(layers, &mut self.scratch, b, t, &mut self.grads, &self.frozen);
            self.adam.step(layers, &self.grads, cfg.lr);
        }
    }

    /// Adam's moments and step count.
    pub(super) fn state(&self) -> (&[Layer], &[Layer], i32) {
        self.adam.state()
    }
}
