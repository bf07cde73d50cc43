//! The trainable MLP: batched forward and backward passes and Adam.
//!
//! A batch of `b` samples is a `[width x b]` matrix per layer, and every layer
//! is one matrix-matrix product:
//!
//! - forward: `Z_l = W_l A_{l-1} + b_l 1'`, `A_l = tanh(Z_l)` (no tanh on the output);
//! - backward from the MSE loss `L = mean((Y - T)^2)` over outputs and samples:
//!   `dY = 2 (Y - T) / (B O)`, `dW_l = dZ_l A_{l-1}'`, `db_l = dZ_l 1`,
//!   `dZ_{l-1} = (W_l' dZ_l) .* (1 - A_{l-1}^2)`.
//!
//! Weights are row-major `[out][in]` like nn.Linear. The products are this
//! module's own register-tiled loops ([`kernels`]: AVX2 with FMA where the
//! processor has them, checked at run time, else portable loops), because at
//! batch 32 a general matrix library spends more time on packing and dispatch
//! than on the 64 x 161 by 161 x 32 products themselves. Each product runs
//! along the layout that keeps its inner loop contiguous, so every activation
//! is kept twice: feature-major (`[width][b]`, one row per unit, for the
//! forward products, tanh and `W' dZ`) and sample-major (`[b][width]`, one
//! column per sample, for `dZ A'` and the callers). The activation is the
//! generated crates' branch-free [`tanh`](tanh::tanh).
//!
//! **Determinism.** Every sum runs in a fixed order (each product element over
//! its inner index in order, bias gradients over the samples in order), so the
//! same inputs give the same bits on the same kind of processor. With FMA a
//! product rounds once per step, without it twice, so a processor without
//! AVX2 and FMA gives results that agree to rounding, not bit for bit.

mod kernels;
pub mod tanh;

use kernels::{Isa, Strided};
use runtime::weights::Layer;

/// One batch's scratch: activations and their gradients for every layer.
#[derive(Clone, Debug)]
pub struct Scratch {
    batch: usize,
    /// `a[0]` is the input batch, `a[l]` layer `l`'s output, sample-major
    /// (column-major `[width x batch]`).
    a: Vec<Vec<f64>>,
    /// The same, feature-major (`[width][b]` for a pass of `b` samples).
    fm: Vec<Vec<f64>>,
    /// Gradients of the loss with respect to each layer's pre-activation,
    /// feature-major.
    dz: Vec<Vec<f64>>,
}

impl Scratch {
    /// Buffers for batches up to `batch` samples of a network with `sizes`.
    pub fn new(sizes: &[usize], batch: usize) -> Self {
        Self {
            batch,
            a: sizes.iter().map(|s| vec![0.0; s * batch]).collect(),
            fm: sizes.iter().map(|s| vec![0.0; s * batch]).collect(),
            dz: sizes[1..].iter().map(|s| vec![0.0; s * batch]).collect(),
        }
    }

    /// Largest batch.
    pub fn capacity(&self) -> usize {
        self.batch
    }

    /// The input buffer for `b` samples, column-major `[inputs x b]`.
    pub fn input_mut(&mut self, b: usize) -> &mut [f64] {
        let n = self.a[0].len() / self.batch;
        &mut self.a[0][..n * b]
    }

    /// Layer `l`'s output (0: the input) of the last forward pass of `b`
    /// samples, column-major `[width x b]`.
    pub fn activation(&self, l: usize, b: usize) -> &[f64] {
        let n = self.a[l].len() / self.batch;
        &self.a[l][..n * b]
    }

    /// The outputs of the last forward pass of `b` samples, column-major `[outputs x b]`.
    pub fn output(&self, b: usize) -> &[f64] {
        let last = self.a.last().expect("at least two sizes");
        let n = last.len() / self.batch;
        &last[..n * b]
    }
}

/// Forward pass of `b` samples already in [`Scratch::input_mut`].
pub fn forward(layers: &[Layer], s: &mut Scratch, b: usize) {
    forward_with(Isa::detect(), layers, s, b);
}

fn forward_with(isa: Isa, layers: &[Layer], s: &mut Scratch, b: usize) {
    assert!(b <= s.batch, "batch of {b} in a scratch for {}", s.batch);
    let nl = layers.len();
    kernels::transpose(&s.a[0], b, layers[0].n_in, &mut s.fm[0]);
    for (l, layer) in layers.iter().enumerate() {
        let (n_in, n_out) = (layer.n_in, layer.n_out);
        let (prev, next) = s.fm.split_at_mut(l + 1);
        let (x, z) = (&prev[l], &mut next[0]);
        let w = Strided { data: &layer.w, row: n_in, col: 1 };
        kernels::product(isa, z, b, n_out, b, w, x, b, n_in, &layer.b);
        if l + 1 < nl {
            kernels::tanh_in_place(isa, &mut z[..n_out * b]);
        }
        kernels::transpose(z, n_out, b, &mut s.a[l + 1]);
    }
}

/// Copies `src`'s weights and biases into `dst` in place (no allocation); the
/// shapes must match.
pub fn copy_layers(dst: &mut [Layer], src: &[Layer]) {
    assert_eq!(dst.len(), src.len(), "layer counts differ");
    for (d, s) in dst.iter_mut().zip(src) {
        d.w.copy_from_slice(&s.w);
        d.b.copy_from_slice(&s.b);
    }
}

/// Gradient storage with the layers' shapes.
pub fn zero_grads(layers: &[Layer]) -> Vec<Layer> {
    layers
        .iter()
        .map(|l| Layer { n_in: l.n_in, n_out: l.n_out, w: vec![0.0; l.w.len()], b: vec![0.0; l.b.len()] })
        .collect()
}

/// Forward and backward pass of `b` samples against `targets` (column-major
/// `[outputs x b]`): writes the gradient of the mean squared error into `grads`
/// and returns the loss. Columns of the first layer listed in `frozen_inputs`
/// get no gradient (they stay as they are, zero for a masked input).
pub fn loss_and_grad(
    layers: &[Layer],
    s: &mut Scratch,
    b: usize,
    targets: &[f64],
    grads: &mut [Layer],
    frozen_inputs: &[usize],
) -> f64 {
    loss_and_grad_with(Isa::detect(), layers, s, b, targets, grads, frozen_inputs)
}

fn loss_and_grad_with(
    isa: Isa,
    layers: &[Layer],
    s: &mut Scratch,
    b: usize,
    targets: &[f64],
    grads: &mut [Layer],
    frozen_inputs: &[usize],
) -> f64 {
    forward_with(isa, layers, s, b);
    let nl = layers.len();
    let no = layers[nl - 1].n_out;
    let scale = 2.0 / (b * no) as f64;
    let mut loss = 0.0;
    {
        let y = &s.a[nl][..no * b];
        let dz = &mut s.dz[nl - 1][..no * b];
        for c in 0..b {
            for o in 0..no {
                let e = y[c * no + o] - targets[c * no + o];
                loss += e * e;
                dz[o * b + c] = scale * e;
            }
        }
    }
    for l in (0..nl).rev() {
        let layer = &layers[l];
        let (n_in, n_out) = (layer.n_in, layer.n_out);
        let g = &mut grads[l];
        let dz = &s.dz[l][..n_out * b];
        // dW = dZ A': row o of dZ (feature-major) against the samples' inputs.
        let dzs = Strided { data: dz, row: b, col: 1 };
        kernels::product(isa, &mut g.w, n_in, n_out, n_in, dzs, &s.a[l], n_in, b, &[]);
        for (gb, row) in g.b.iter_mut().zip(dz.chunks_exact(b)) {
            *gb = 0.0;
            for d in row {
                *gb += d;
            }
        }
        if l > 0 {
            let (lower, upper) = s.dz.split_at_mut(l);
            let dprev = &mut lower[l - 1][..n_in * b];
            // W' dZ: element (i, o) of W' is w[o * n_in + i].
            let wt = Strided { data: &layer.w, row: 1, col: n_in };
            kernels::product(isa, dprev, b, n_in, b, wt, &upper[0], b, n_out, &[]);
            // Through tanh: d tanh(z) = 1 - tanh(z)^2, with tanh(z) the stored activation.
            for (d, a) in dprev.iter_mut().zip(&s.fm[l][..n_in * b]) {
                *d *= 1.0 - a * a;
            }
        }
    }
    let first = &mut grads[0];
    for o in 0..first.n_out {
        for &j in frozen_inputs {
            first.w[o * first.n_in + j] = 0.0;
        }
    }
    loss / (b * no) as f64
}

/// Adam (Kingma and Ba), with PyTorch's defaults: beta1 0.9, beta2 0.999, eps 1e-8.
#[derive(Clone, Debug)]
pub struct Adam {
    m: Vec<Layer>,
    v: Vec<Layer>,
    t: i32,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator guard.
    pub eps: f64,
}

impl Adam {
    /// Optimiser state for `layers`, all moments zero.
    pub fn new(layers: &[Layer]) -> Self {
        Self { m: zero_grads(layers), v: zero_grads(layers), t: 0, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }

    /// Makes this state a copy of `other`'s (moments, step count and
    /// constants) without allocating; both must belong to the same layer shapes.
    pub fn copy_from(&mut self, other: &Adam) {
        copy_layers(&mut self.m, &other.m);
        copy_layers(&mut self.v, &other.v);
        self.t = other.t;
        (self.beta1, self.beta2, self.eps) = (other.beta1, other.beta2, other.eps);
    }

    /// The optimiser's state: the first and second moments (with the layers'
    /// shapes) and the number of steps taken.
    pub fn state(&self) -> (&[Layer], &[Layer], i32) {
        (&self.m, &self.v, self.t)
    }

    /// One update with learning rate `lr`: per parameter, `m = b1 m + (1 - b1) g`,
    /// `v = b2 v + (1 - b2) g^2`, `p -= lr / (1 - b1^t) m / (sqrt(v (1 / (1 - b2^t))) + eps)`.
    pub fn step(&mut self, layers: &mut [Layer], grads: &[Layer], lr: f64) {
        self.step_with(Isa::detect(), layers, grads, lr);
    }

    fn step_with(&mut self, isa: Isa, layers: &mut [Layer], grads: &[Layer], lr: f64) {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t);
        let c2 = 1.0 - b2.powi(self.t);
        let a = kernels::AdamStep { b1, b2, inv_c2: 1.0 / c2, step: lr / c1, eps: self.eps };
        for (l, layer) in layers.iter_mut().enumerate() {
            kernels::adam_update(isa, a, &mut layer.w, &grads[l].w, &mut self.m[l].w, &mut self.v[l].w);
            kernels::adam_update(isa, a, &mut layer.b, &grads[l].b, &mut self.m[l].b, &mut self.v[l].b);
        }
    }
}

#[cfg(test)]
mod tests;
