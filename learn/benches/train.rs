//! Training throughput of the paper's 161-64-64-3 tanh residual: one Adam step
//! on a batch of 32 (forward, backward, update), the unit PyTorch's
//! `learn/python/bench_torch.py` times for the same network. Samples per second
//! is 32 / (time per step).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use learn::net::{self, Adam, Scratch};
use rand::{Rng, SeedableRng};

fn train_step(c: &mut Criterion) {
    let sizes = [161usize, 64, 64, 3];
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut layers = learn::train::init_layers(&sizes, &mut rng);
    let batch = 32;
    let n = 20_000;
    let x: Vec<f64> = (0..n * 161).map(|_| rng.random_range(-1.0..1.0)).collect();
    let t: Vec<f64> = (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut scratch = Scratch::new(&sizes, batch);
    let mut grads = net::zero_grads(&layers);
    let mut adam = Adam::new(&layers);
    let mut at = 0;
    let mut group = c.benchmark_group("train");
    group.throughput(Throughput::Elements(batch as u64));
    group.bench_function("adam_step_batch32_161_64_64_3_f64", |b| {
        b.iter(|| {
            let i = at % (n / batch);
            at += 1;
            scratch.input_mut(batch).copy_from_slice(&x[i * batch * 161..(i + 1) * batch * 161]);
            let tb = &t[i * batch * 3..(i + 1) * batch * 3];
            let loss = net::loss_and_grad(&layers, &mut scratch, batch, tb, &mut grads, &[]);
            adam.step(&mut layers, &grads, 1e-4);
            loss
        })
    });
    group.finish();
}

criterion_group!(benches, train_step);
criterion_main!(benches);
