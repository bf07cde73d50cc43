//! Held-out bookkeeping: the replay buffer Adam draws from and the ring of held-out pairs the guard rails
//! judge on, both in the network's scaled space.

use runtime::weights::Normalization;

use super::OnlineConfig;

/// The learner's two stores of pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pool {
    /// The replay buffer, which Adam's minibatches draw from.
    Training,
    /// The held-out pairs the guard rails judge on (empty when holding out is off).
    HeldOut,
}

/// A ring of pairs in the network's scaled space; the newest overwrites the oldest.
pub(super) struct Ring {
    cap: usize,
    pub(super) len: usize,
    head: usize,
    ni: usize,
    no: usize,
    pub(super) inputs: Vec<f64>,
    pub(super) targets: Vec<f64>,
    /// The heading of each pair's step, rad.
    pub(super) headings: Vec<f64>,
    /// The pretrained network's squared error on each pair, summed over the
    /// outputs (scaled); kept for the pairs of the ring the guard judges on.
    pub(super) pretrained: Vec<f64>,
}

impl Ring {
    fn new(cap: usize, ni: usize, no: usize) -> Self {
        Self {
            cap,
            len: 0,
            head: 0,
            ni,
            no,
            inputs: vec![0.0; cap * ni],
            targets: vec![0.0; cap * no],
            headings: vec![0.0; cap],
            pretrained: vec![0.0; cap],
        }
    }

    /// The slot of the `i`-th newest pair (0 = newest).
    pub(super) fn newest(&self, i: usize) -> usize {
        (self.head + self.cap - 1 - i) % self.cap
    }

    /// The slot the next pair goes into (the oldest once full).
    fn advance(&mut self) -> usize {
        let slot = self.head;
        self.head = (self.head + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
        slot
    }

    /// Inputs and outputs per pair.
    pub(super) fn widths(&self) -> (usize, usize) {
        (self.ni, self.no)
    }

    /// The scaled input of the pair in `slot`.
    pub(super) fn input(&self, slot: usize) -> &[f64] {
        &self.inputs[slot * self.ni..(slot + 1) * self.ni]
    }

    /// The scaled targets of the pair in `slot`.
    pub(super) fn target(&self, slot: usize) -> &[f64] {
        &self.targets[slot * self.no..(slot + 1) * self.no]
    }
}

/// Where pushed pairs go: with `holdout_every = k` every k-th pair to the held-out ring (capacity
/// `guard_window`), the others to the replay buffer (capacity `buffer`).
pub(super) struct Pairs {
    /// The replay buffer Adam draws from.
    pub(super) train: Ring,
    /// The held-out pairs (capacity `guard_window`, or 0 when holding out is off).
    pub(super) held: Ring,
    /// Whether the newest pair went to the held-out ring.
    newest_held: bool,
    /// `OnlineConfig::holdout_every`, and whether it holds out at all.
    every: u64,
    holds_out: bool,
}

impl Pairs {
    /// Empty stores for pairs of `ni` inputs and `no` outputs.
    pub(super) fn new(cfg: &OnlineConfig, ni: usize, no: usize) -> Self {
        Self {
            train: Ring::new(cfg.buffer, ni, no),
            held: Ring::new(if cfg.holds_out() { cfg.guard_window } else { 0 }, ni, no),
            newest_held: false,
            every: cfg.holdout_every as u64,
            holds_out: cfg.holds_out(),
        }
    }

    /// Stores pair number `index` (0-based count of the pairs pushed before it), scaled by `norm`.
    /// Returns the ring and slot it went to if the guard rails judge on it (held out, or every pair when
    /// holding out is off), so that the caller records the pretrained network's error on it.
    pub(super) fn push(
        &mut self,
        index: u64,
        h: &[f64],
        eps: &[f64],
        psi: f64,
        norm: &Normalization,
    ) -> Option<(&mut Ring, usize)> {
        let held = self.holds_out && (index + 1) % self.every == 0;
        let ring = if held { &mut self.held } else { &mut self.train };
        let (ni, no) = (ring.ni, ring.no);
        let slot = ring.advance();
        ring.headings[slot] = psi;
        for j in 0..ni {
            ring.inputs[slot * ni + j] = (h[j] - norm.input_mean[j]) / norm.input_std[j];
        }
        for o in 0..no {
            ring.targets[slot * no + o] = eps[o] / norm.output_scale[o];
        }
        self.newest_held = held;
        (held || !self.holds_out).then_some((ring, slot))
    }

    /// Pairs held in both stores.
    pub(super) fn total(&self) -> usize {
        self.train.len + self.held.len
    }

    /// The ring the guard rails judge on.
    pub(super) fn guard_ring(&self) -> &Ring {
        if self.holds_out {
            &self.held
        } else {
            &self.train
        }
    }

    /// The ring and slot of the newest pair.
    pub(super) fn newest(&self) -> (&Ring, usize) {
        let ring = if self.newest_held { &self.held } else { &self.train };
        (ring, ring.newest(0))
    }

    /// The store `pool`.
    pub(super) fn ring(&self, pool: Pool) -> &Ring {
        match pool {
            Pool::Training => &self.train,
            Pool::HeldOut => &self.held,
        }
    }

    /// The `i`-th newest pair of `pool` (0 = newest) in physical units: the window `h`, the residual
    /// acceleration `eps` and the heading; `None` past the pool's end.
    pub(super) fn physical(&self, pool: Pool, i: usize, norm: &Normalization) -> Option<(Vec<f64>, Vec<f64>, f64)> {
        let ring = self.ring(pool);
        if i >= ring.len {
            return None;
        }
        let s = ring.newest(i);
        let h = ring.input(s).iter().enumerate().map(|(j, x)| x * norm.input_std[j] + norm.input_mean[j]).collect();
        let eps = ring.target(s).iter().enumerate().map(|(o, t)| t * norm.output_scale[o]).collect();
        Some((h, eps, ring.headings[s]))
    }
}
