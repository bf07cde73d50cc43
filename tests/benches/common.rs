//! A closed loop for the benchmarks: the paper's sinusoid tracked by the
//! controller on its own model, so every timed step is a realistic RTI step
//! (warm-started, shifted, with a moving reference).

#![allow(dead_code)]

#[path = "../tests/common/mod.rs"]
mod reference;

use runtime::{Model, QpBackend, Rti, Settings};

runtime::generated_model!(pub Nominal = asv_nominal);
runtime::generated_model!(pub Paper = asv, residual);

/// Deterministic residual weights of PyTorch's init scale and a history window.
/// They fit asv.toml's `[residual] newest`: the newest sample's masked columns are zero.
pub fn residual_data() -> (Vec<f64>, Vec<f64>) {
    let mut flat: Vec<f64> =
        (0..asv::RESIDUAL_WEIGHTS).map(|i| (((i * 7919) % 1000) as f64 / 1000.0 - 0.5) * 0.02).collect();
    for o in 0..asv::RESIDUAL_HIDDEN[0] {
        for j in (0..asv::RESIDUAL_FEATURES).filter(|j| !asv::RESIDUAL_NEWEST_COLUMNS.contains(j)) {
            flat[o * asv::RESIDUAL_INPUTS + j] = 0.0;
        }
    }
    let history = (0..asv::RESIDUAL_FEATURES * asv::RESIDUAL_HISTORY).map(|i| ((i % 7) as f64 - 3.0) * 0.05).collect();
    (flat, history)
}

/// A controller in a closed loop with its model as the plant.
pub struct Loop<M: Model> {
    pub mpc: Rti<M>,
    windows: Vec<Vec<f64>>,
    u_ref: Vec<f64>,
    pub q: Vec<f64>,
    next: Vec<f64>,
    step: usize,
}

impl<M: Model> Loop<M> {
    pub fn new(backend: QpBackend, residual: bool) -> Self {
        let mut mpc = Rti::<M>::new(Settings { qp: backend, ..Default::default() }).unwrap();
        if residual {
            let (w, h) = residual_data();
            mpc.set_weights(&w).unwrap();
            mpc.set_history(&h).unwrap();
        }
        let (n, dt) = (M::N, M::DT);
        let steps = 3000;
        let path = reference::Sinusoid::new(1.0, 10.0, 0.2, (steps + n + 2) as f64 * dt);
        let windows = (0..steps).map(|s| (0..=n).flat_map(|k| path.state((s + k) as f64 * dt)).collect()).collect();
        let mut q = path.state(0.0).to_vec();
        q[1] += 0.5;
        mpc.initialize(&q).unwrap();
        let mut me = Self { mpc, windows, u_ref: vec![0.2; n * M::NU], q, next: vec![0.0; M::NX], step: 0 };
        // Settle past the initial transient so the timed steps are steady-state ones.
        for _ in 0..100 {
            me.step();
        }
        me
    }

    /// One control period: new reference window, prepare, feedback, plant step.
    pub fn step(&mut self) -> runtime::StepReport {
        let w = &self.windows[self.step % self.windows.len()];
        self.mpc.set_reference(w, &self.u_ref).unwrap();
        self.mpc.prepare();
        let report = self.mpc.feedback(&self.q);
        self.mpc.model().rk4_step(&self.q, self.mpc.input(), &mut self.next).unwrap();
        self.q.copy_from_slice(&self.next);
        self.step += 1;
        if self.step % self.windows.len() == 0 {
            // Wrap around: restart the loop on the reference.
            let q0 = &self.windows[0][..M::NX];
            self.q.copy_from_slice(q0);
            self.mpc.initialize(q0).unwrap();
        }
        report
    }
}
