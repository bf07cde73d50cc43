//! The passes against central differences, a plain-loop reference and the
//! weights file's own forward pass; every kernel path the processor has.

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
        newest: vec!["u".into(), "f1".into()],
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

/// The instruction sets this processor can run: the portable loops, and AVX2
/// with FMA where it has them.
fn paths() -> Vec<Isa> {
    let mut v = vec![Isa::Portable];
    if Isa::detect() != Isa::Portable {
        v.push(Isa::detect());
    }
    v
}

/// The straightforward passes: per sample, per unit, sums in index order and
/// the standard library's tanh. Returns the loss, the gradients and the outputs
/// (column-major).
fn reference(layers: &[Layer], x: &[f64], t: &[f64], b: usize) -> (f64, Vec<Layer>, Vec<f64>) {
    let nl = layers.len();
    let no = layers[nl - 1].n_out;
    let mut grads = zero_grads(layers);
    let mut loss = 0.0;
    let mut outputs = Vec::new();
    for c in 0..b {
        // acts[l]: the input of layer l.
        let mut acts = vec![x[c * layers[0].n_in..(c + 1) * layers[0].n_in].to_vec()];
        for (l, layer) in layers.iter().enumerate() {
            let a = &acts[l];
            let z: Vec<f64> = (0..layer.n_out)
                .map(|o| {
                    let dot: f64 = (0..layer.n_in).map(|i| layer.w[o * layer.n_in + i] * a[i]).sum();
                    layer.b[o] + dot
                })
                .collect();
            acts.push(if l + 1 < nl { z.iter().map(|v| v.tanh()).collect() } else { z });
        }
        let y = &acts[nl];
        outputs.extend_from_slice(y);
        let mut delta: Vec<f64> = (0..no)
            .map(|o| {
                let e = y[o] - t[c * no + o];
                loss += e * e;
                2.0 * e / (b * no) as f64
            })
            .collect();
        for l in (0..nl).rev() {
            let layer = &layers[l];
            for o in 0..layer.n_out {
                grads[l].b[o] += delta[o];
                for i in 0..layer.n_in {
                    grads[l].w[o * layer.n_in + i] += delta[o] * acts[l][i];
                }
            }
            if l > 0 {
                delta = (0..layer.n_in)
                    .map(|i| {
                        let back: f64 = (0..layer.n_out).map(|o| layer.w[o * layer.n_in + i] * delta[o]).sum();
                        back * (1.0 - acts[l][i] * acts[l][i])
                    })
                    .collect();
            }
        }
    }
    (loss / (b * no) as f64, grads, outputs)
}

/// The largest difference between `a` and `want`, relative to `want`'s largest magnitude.
fn normwise(a: &[f64], want: &[f64]) -> f64 {
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.iter().zip(want).fold(0.0f64, |m, (a, w)| m.max((a - w).abs())) / scale
}

/// Random nets of random sizes (every tile shape and remainder of the
/// products), random batches up to and below the scratch's capacity: each
/// kernel path's loss, gradient and outputs equal the plain reference to 1e-12,
/// and a second pass gives the same bits.
#[test]
fn every_path_equals_the_plain_reference_on_random_nets() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    for case in 0..60 {
        let depth = rng.random_range(1..4);
        let mut sizes = vec![rng.random_range(1..170)];
        for _ in 0..depth {
            sizes.push(rng.random_range(1..70));
        }
        sizes.push(rng.random_range(1..6));
        let cap = rng.random_range(1..45);
        let b = if case % 3 == 0 { cap } else { rng.random_range(1..=cap) };
        let layers = random_net(&sizes, &mut rng);
        let x: Vec<f64> = (0..sizes[0] * b).map(|_| rng.random_range(-1.5..1.5)).collect();
        let t: Vec<f64> = (0..sizes[sizes.len() - 1] * b).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (want_loss, want, want_y) = reference(&layers, &x, &t, b);
        for isa in paths() {
            let mut s = Scratch::new(&sizes, cap);
            let mut g = zero_grads(&layers);
            s.input_mut(b).copy_from_slice(&x);
            let loss = loss_and_grad_with(isa, &layers, &mut s, b, &t, &mut g, &[]);
            let what = format!("case {case} {isa:?} sizes {sizes:?} batch {b}");
            assert!((loss - want_loss).abs() <= 1e-12 * want_loss, "{what}: loss {loss} against {want_loss}");
            assert!(normwise(s.output(b), &want_y) < 1e-12, "{what}: outputs");
            for l in 0..layers.len() {
                let (ew, eb) = (normwise(&g[l].w, &want[l].w), normwise(&g[l].b, &want[l].b));
                assert!(ew < 1e-12 && eb < 1e-12, "{what}: layer {l} weights {ew:e}, biases {eb:e}");
            }
            let mut g2 = zero_grads(&layers);
            s.input_mut(b).copy_from_slice(&x);
            let again = loss_and_grad_with(isa, &layers, &mut s, b, &t, &mut g2, &[]);
            assert_eq!(again.to_bits(), loss.to_bits(), "{what}");
            assert!(g.iter().zip(&g2).all(|(a, b)| a.w == b.w && a.b == b.b), "{what}: not deterministic");
        }
    }
}

/// Adam's update gives the same bits on every path, and equals the textbook
/// update written out here.
#[test]
fn adam_is_the_same_update_on_every_path() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    let sizes = [13, 7, 3];
    let start = random_net(&sizes, &mut rng);
    let grads: Vec<Vec<Layer>> = (0..3).map(|_| random_net(&sizes, &mut rng)).collect();
    let lr = 1e-2;
    let mut results = Vec::new();
    for isa in paths() {
        let mut layers = start.clone();
        let mut adam = Adam::new(&layers);
        for g in &grads {
            adam.step_with(isa, &mut layers, g, lr);
        }
        results.push(layers);
    }
    // The textbook update, one parameter at a time.
    let mut want = start.clone();
    let flat = |ls: &[Layer]| ls.iter().flat_map(|l| l.w.iter().chain(&l.b).copied()).collect::<Vec<f64>>();
    let mut p = flat(&want);
    let (mut m, mut v) = (vec![0.0; p.len()], vec![0.0; p.len()]);
    for (step, g) in grads.iter().enumerate() {
        let g = flat(g);
        let t = step as i32 + 1;
        let (c1, c2) = (1.0 - 0.9f64.powi(t), 1.0 - 0.999f64.powi(t));
        for i in 0..p.len() {
            m[i] = 0.9 * m[i] + (1.0 - 0.9) * g[i];
            v[i] = 0.999 * v[i] + (1.0 - 0.999) * g[i] * g[i];
            p[i] -= lr / c1 * m[i] / ((v[i] * (1.0 / c2)).sqrt() + 1e-8);
        }
    }
    let mut at = 0;
    for l in &mut want {
        for x in l.w.iter_mut().chain(l.b.iter_mut()) {
            *x = p[at];
            at += 1;
        }
    }
    for r in &results {
        assert_eq!(flat(r), flat(&want));
    }
}
