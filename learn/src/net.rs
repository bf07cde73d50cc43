//! The trainable MLP: batched forward and backward passes over faer matrix
//! products, and Adam.
//!
//! Activations are stored column-major, one column per sample, so a batch is a
//! `[width x batch]` matrix and every layer is one matrix-matrix product:
//!
//! - forward: `Z_l = W_l A_{l-1} + b_l 1'`, `A_l = tanh(Z_l)` (no tanh on the output);
//! - backward from the MSE loss `L = mean((Y - T)^2)` over outputs and samples:
//!   `dY = 2 (Y - T) / (B O)`, `dW_l = dZ_l A_{l-1}'`, `db_l = dZ_l 1`,
//!   `dZ_{l-1} = (W_l' dZ_l) .* (1 - A_{l-1}^2)`.
//!
//! Weights are row-major `[out][in]` like nn.Linear, viewed by faer without copies.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use runtime::weights::Layer;

/// One batch's scratch: activations and their gradients for every layer.
#[derive(Clone, Debug)]
pub struct Scratch {
    batch: usize,
    /// `a[0]` is the input batch, `a[l]` layer `l`'s output, column-major `[width x batch]`.
    a: Vec<Vec<f64>>,
    /// Gradients of the loss with respect to each layer's pre-activation.
    dz: Vec<Vec<f64>>,
}

impl Scratch {
    /// Buffers for batches up to `batch` samples of a network with `sizes`.
    pub fn new(sizes: &[usize], batch: usize) -> Self {
        Self {
            batch,
            a: sizes.iter().map(|s| vec![0.0; s * batch]).collect(),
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

fn view(w: &[f64], rows: usize, cols: usize) -> MatRef<'_, f64> {
    MatRef::from_row_major_slice(w, rows, cols)
}

fn cols(a: &[f64], rows: usize, b: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(&a[..rows * b], rows, b)
}

fn cols_mut(a: &mut [f64], rows: usize, b: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(&mut a[..rows * b], rows, b)
}

/// Forward pass of `b` samples already in [`Scratch::input_mut`].
pub fn forward(layers: &[Layer], s: &mut Scratch, b: usize) {
    let nl = layers.len();
    for (l, layer) in layers.iter().enumerate() {
        let (prev, next) = s.a.split_at_mut(l + 1);
        let (x, z) = (&prev[l], &mut next[0]);
        let mut zm = cols_mut(z, layer.n_out, b);
        matmul(
            zm.as_mut(),
            Accum::Replace,
            view(&layer.w, layer.n_out, layer.n_in),
            cols(x, layer.n_in, b),
            1.0,
            Par::Seq,
        );
        let hidden = l + 1 < nl;
        for col in z[..layer.n_out * b].chunks_exact_mut(layer.n_out) {
            for (v, bias) in col.iter_mut().zip(&layer.b) {
                *v += bias;
                if hidden {
                    *v = v.tanh();
                }
            }
        }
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
    forward(layers, s, b);
    let nl = layers.len();
    let no = layers[nl - 1].n_out;
    let scale = 2.0 / (b * no) as f64;
    let mut loss = 0.0;
    {
        let y = &s.a[nl][..no * b];
        let dz = &mut s.dz[nl - 1][..no * b];
        for i in 0..no * b {
            let e = y[i] - targets[i];
            loss += e * e;
            dz[i] = scale * e;
        }
    }
    for l in (0..nl).rev() {
        let layer = &layers[l];
        let (n_in, n_out) = (layer.n_in, layer.n_out);
        let g = &mut grads[l];
        {
            let dz = cols(&s.dz[l], n_out, b);
            let x = cols(&s.a[l], n_in, b);
            let gw = MatMut::from_row_major_slice_mut(&mut g.w, n_out, n_in);
            matmul(gw, Accum::Replace, dz, x.transpose(), 1.0, Par::Seq);
            g.b.fill(0.0);
            for col in s.dz[l][..n_out * b].chunks_exact(n_out) {
                for (gb, d) in g.b.iter_mut().zip(col) {
                    *gb += d;
                }
            }
        }
        if l > 0 {
            let (lower, upper) = s.dz.split_at_mut(l);
            let dprev = &mut lower[l - 1];
            matmul(
                cols_mut(dprev, n_in, b),
                Accum::Replace,
                view(&layer.w, n_out, n_in).transpose(),
                cols(&upper[0], n_out, b),
                1.0,
                Par::Seq,
            );
            // Through tanh: d tanh(z) = 1 - tanh(z)^2, with tanh(z) the stored activation.
            for (d, a) in dprev[..n_in * b].iter_mut().zip(&s.a[l][..n_in * b]) {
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

    /// One update with learning rate `lr`.
    pub fn step(&mut self, layers: &mut [Layer], grads: &[Layer], lr: f64) {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t);
        let c2 = 1.0 - b2.powi(self.t);
        let step = lr / c1;
        let eps = self.eps;
        let update = |p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64]| {
            for i in 0..p.len() {
                m[i] = b1 * m[i] + (1.0 - b1) * g[i];
                v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
                p[i] -= step * m[i] / ((v[i] / c2).sqrt() + eps);
            }
        };
        for (l, layer) in layers.iter_mut().enumerate() {
            update(&mut layer.w, &grads[l].w, &mut self.m[l].w, &mut self.v[l].w);
            update(&mut layer.b, &grads[l].b, &mut self.m[l].b, &mut self.v[l].b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_net(sizes: &[usize], rng: &mut impl Rng) -> Vec<Layer> {
        sizes
            .windows(2)
            .map(|w| Layer {
                n_in: w[0],
                n_out: w[1],
                w: (0..w[0] * w[1]).map(|_| rng.random_range(-0.8..0.8)).collect(),
                b: (0..w[1]).map(|_| rng.random_range(-0.5..0.5)).collect(),
            })
            .collect()
    }

    fn batch_loss(layers: &[Layer], sizes: &[usize], x: &[f64], t: &[f64], b: usize) -> f64 {
        let mut s = Scratch::new(sizes, b);
        s.input_mut(b).copy_from_slice(x);
        forward(layers, &mut s, b);
        let y = s.output(b);
        y.iter().zip(t).map(|(y, t)| (y - t) * (y - t)).sum::<f64>() / y.len() as f64
    }

    #[test]
    fn gradient_matches_central_differences() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let sizes = [9, 7, 5, 3];
        let b = 6;
        let mut layers = random_net(&sizes, &mut rng);
        let x: Vec<f64> = (0..sizes[0] * b).map(|_| rng.random_range(-1.5..1.5)).collect();
        let t: Vec<f64> = (0..3 * b).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut s = Scratch::new(&sizes, b);
        s.input_mut(b).copy_from_slice(&x);
        let mut g = zero_grads(&layers);
        let loss = loss_and_grad(&layers, &mut s, b, &t, &mut g, &[]);
        assert!((loss - batch_loss(&layers, &sizes, &x, &t, b)).abs() < 1e-14);
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for l in 0..layers.len() {
            for i in 0..layers[l].w.len() + layers[l].b.len() {
                let nw = layers[l].w.len();
                fn get(ls: &mut [Layer], l: usize, i: usize, nw: usize) -> &mut f64 {
                    if i < nw {
                        &mut ls[l].w[i]
                    } else {
                        &mut ls[l].b[i - nw]
                    }
                }
                let p0 = *get(&mut layers, l, i, nw);
                *get(&mut layers, l, i, nw) = p0 + h;
                let fp = batch_loss(&layers, &sizes, &x, &t, b);
                *get(&mut layers, l, i, nw) = p0 - h;
                let fm = batch_loss(&layers, &sizes, &x, &t, b);
                *get(&mut layers, l, i, nw) = p0;
                let fd = (fp - fm) / (2.0 * h);
                let an = if i < nw { g[l].w[i] } else { g[l].b[i - nw] };
                worst = worst.max((fd - an).abs() / (1e-6 + fd.abs().max(an.abs())));
                assert!((fd - an).abs() <= 1e-7 * (1.0 + fd.abs()), "layer {l} param {i}: fd {fd} analytic {an}");
            }
        }
        assert!(worst < 1e-4, "worst relative gradient error {worst}");
    }

    #[test]
    fn frozen_inputs_get_no_gradient() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let sizes = [5, 4, 2];
        let layers = random_net(&sizes, &mut rng);
        let b = 3;
        let mut s = Scratch::new(&sizes, b);
        s.input_mut(b).iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
        let t = vec![0.3; 2 * b];
        let mut g = zero_grads(&layers);
        loss_and_grad(&layers, &mut s, b, &t, &mut g, &[1, 3]);
        for o in 0..4 {
            assert_eq!(g[0].w[o * 5 + 1], 0.0);
            assert_eq!(g[0].w[o * 5 + 3], 0.0);
            assert_ne!(g[0].w[o * 5], 0.0);
        }
    }

    #[test]
    fn batched_forward_equals_the_reference_loop() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let sizes = [14, 8, 8, 3];
        let layers = random_net(&sizes, &mut rng);
        let mut wf = runtime::WeightsFile::zeros(runtime::ResidualLayout {
            features: vec!["u".into(), "f1".into()],
            history: 6,
            dt: 0.1,
            hidden: vec![8, 8],
            outputs: vec!["surge".into(), "sway".into(), "yaw".into()],
        });
        wf.layers = layers.clone();
        let b = 5;
        let x: Vec<f64> = (0..14 * b).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut s = Scratch::new(&sizes, b);
        s.input_mut(b).copy_from_slice(&x);
        forward(&layers, &mut s, b);
        for k in 0..b {
            let want = wf.forward(&x[k * 14..(k + 1) * 14]);
            for o in 0..3 {
                assert!((s.output(b)[k * 3 + o] - want[o]).abs() < 1e-13);
            }
        }
    }
}
