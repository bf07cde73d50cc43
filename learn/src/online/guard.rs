//! The guard rails: every update is judged on the guard window against the nominal model, the pretrained
//! network and the weights it replaces, and kept or rolled back (the rule is in the module documentation of
//! [`crate::online`]).

use runtime::weights::{Layer, Normalization};

use super::bias::BiasState;
use super::pairs::Ring;
use super::OnlineConfig;
use crate::net::{self, Scratch};

/// A set of weights to judge: the layers, and the world-frame output bias they carry (the surge and sway
/// output indices and the offsets) if the method tracks one in the world frame.
pub(super) type Candidate<'a> = (&'a [Layer], Option<((usize, usize), &'a BiasState)>);

/// The references the guard rails compare with and the buffers of an evaluation, sized once.
pub(super) struct Guard {
    /// The network the learner started from, the second reference.
    pretrained: Vec<Layer>,
    /// The scratch of a forward pass over the guard window.
    eval: Scratch,
    /// The scratch of the one-sample pass that scores the pretrained network on a new pair.
    one: Scratch,
    /// The largest |target| seen per output (physical units), the scale of a plausible output.
    largest_target: Vec<f64>,
}

/// The errors of one set of layers on the guard window (sums, scaled).
#[derive(Clone, Copy)]
pub(super) struct WindowSums {
    pub(super) err: f64,
    pub(super) nominal: f64,
    pub(super) pretrained: f64,
    pub(super) n: usize,
    /// Per pair, the weights' squared error minus the nominal model's: sum and sum of squares.
    d_nominal: (f64, f64),
    /// The same against the pretrained network.
    d_pretrained: (f64, f64),
}

impl WindowSums {
    /// Whether the weights' error is no worse than the better reference's:
    /// the mean per-pair difference against it at most `z` standard errors
    /// above zero (`z` = 0: the mean errors compared as they are).
    fn no_worse_than_references(&self, z: f64) -> bool {
        let (sum, sq) = if self.nominal <= self.pretrained { self.d_nominal } else { self.d_pretrained };
        let n = self.n as f64;
        let mean = sum / n;
        let var = if self.n > 1 { ((sq - n * mean * mean) / (n - 1.0)).max(0.0) } else { 0.0 };
        mean <= z * (var / n).sqrt()
    }
}

impl Guard {
    /// The guard rails of a learner that starts from `pretrained` (layer `sizes`) and judges on up to
    /// `window` pairs.
    pub(super) fn new(pretrained: &[Layer], sizes: &[usize], window: usize) -> Self {
        let no = sizes[sizes.len() - 1];
        Self {
            pretrained: pretrained.to_vec(),
            eval: Scratch::new(sizes, window),
            one: Scratch::new(sizes, 1),
            largest_target: vec![0.0; no],
        }
    }

    /// Takes note of a new pair's residual acceleration `eps` (physical units).
    pub(super) fn saw_targets(&mut self, eps: &[f64]) {
        for (m, e) in self.largest_target.iter_mut().zip(eps) {
            *m = m.max(e.abs());
        }
    }

    /// Records the pretrained network's squared error on the pair in `slot` of `ring`, once, when the pair
    /// arrives (those weights never change).
    pub(super) fn score_pretrained(&mut self, ring: &mut Ring, slot: usize) {
        self.one.input_mut(1).copy_from_slice(ring.input(slot));
        net::forward(&self.pretrained, &mut self.one, 1);
        let (y, t) = (self.one.output(1), ring.target(slot));
        ring.pretrained[slot] = y.iter().zip(t).map(|(y, t)| (y - t) * (y - t)).sum();
    }

    /// Sums of squared errors of `candidate` on the guard window (the newest pairs of `ring`), with the
    /// nominal model's and the pretrained network's; `None` when an output is non-finite, or (with the
    /// guard rails on) implausible.
    pub(super) fn window_sums(
        &mut self,
        (layers, world): Candidate,
        ring: &Ring,
        norm: &Normalization,
        cfg: &OnlineConfig,
    ) -> Option<WindowSums> {
        let (ni, no) = ring.widths();
        let n = cfg.guard_window.min(ring.len);
        let (mut nominal, mut pretrained) = (0.0, 0.0);
        let input = self.eval.input_mut(n);
        for c in 0..n {
            let s = ring.newest(c);
            input[c * ni..(c + 1) * ni].copy_from_slice(ring.input(s));
            pretrained += ring.pretrained[s];
            nominal += ring.target(s).iter().map(|t| t * t).sum::<f64>();
        }
        net::forward(layers, &mut self.eval, n);
        let y = self.eval.output(n);
        // The world-frame bias acts on each pair at that pair's heading, while the
        // layers carry it at the newest pair's: swap the one for the other.
        let (mut err, mut d_nominal, mut d_pretrained) = (0.0, (0.0, 0.0), (0.0, 0.0));
        for c in 0..n {
            let s = ring.newest(c);
            let mut pair = 0.0;
            let mut shift = [0.0; 2];
            if let Some(((i, j), bias)) = world {
                let (cs, sn, w) = (ring.headings[s].cos(), ring.headings[s].sin(), bias.world);
                shift[0] = (cs * w[0] + sn * w[1] - bias.body[i]) / norm.output_scale[i];
                shift[1] = (-sn * w[0] + cs * w[1] - bias.body[j]) / norm.output_scale[j];
            }
            for o in 0..no {
                let v = match world {
                    Some(((i, _), _)) if o == i => y[c * no + o] + shift[0],
                    Some(((_, j), _)) if o == j => y[c * no + o] + shift[1],
                    _ => y[c * no + o],
                };
                let limit = cfg.plausible * self.largest_target[o] / norm.output_scale[o];
                if !v.is_finite() || (cfg.guard_rails && v.abs() > limit.max(1e-9)) {
                    return None;
                }
                let t = ring.targets[s * no + o];
                pair += (v - t) * (v - t);
            }
            err += pair;
            let nom = ring.target(s).iter().map(|t| t * t).sum::<f64>();
            let (dn, dp) = (pair - nom, pair - ring.pretrained[s]);
            d_nominal = (d_nominal.0 + dn, d_nominal.1 + dn * dn);
            d_pretrained = (d_pretrained.0 + dp, d_pretrained.1 + dp * dp);
        }
        Some(WindowSums { err, nominal, pretrained, n, d_nominal, d_pretrained })
    }

    /// Whether the update that turned `previous` into `current` is kept: its outputs on the window are
    /// finite and (rails on) plausible, and it is no worse than the better reference or better than the
    /// weights it replaces (a start worse than both must be able to improve). The previous weights are
    /// evaluated only when that decides.
    pub(super) fn keeps(
        &mut self,
        current: Candidate,
        previous: Candidate,
        ring: &Ring,
        norm: &Normalization,
        cfg: &OnlineConfig,
    ) -> bool {
        match self.window_sums(current, ring, norm, cfg) {
            None => false,
            Some(_) if !cfg.guard_rails => true,
            Some(now) => {
                now.no_worse_than_references(cfg.guard_tolerance)
                    || self.window_sums(previous, ring, norm, cfg).is_none_or(|p| now.err < p.err)
            }
        }
    }
}
