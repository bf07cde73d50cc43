//! An independent implementation of the vessel model, written by hand from the
//! paper's equations (eq. 1-5, 15-17) and the specs in this repository, generic
//! over the scalar so the same code gives values (f64) and exact forward-mode
//! derivatives (num-dual). It shares no code with the generator.

#![allow(dead_code)]

use num_dual::{Dual64, DualNum};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// The scalar operations the reference model needs.
pub trait Scalar:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    fn c(v: f64) -> Self;
    fn re(self) -> f64;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn tanh(self) -> Self;
    fn sqrt(self) -> Self;
    fn exp(self) -> Self;
    fn ln(self) -> Self;
    fn atan2(self, x: Self) -> Self;
    fn abs(self) -> Self {
        if self.re() < 0.0 {
            -self
        } else {
            self
        }
    }
}

impl Scalar for f64 {
    fn c(v: f64) -> Self {
        v
    }
    fn re(self) -> f64 {
        self
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
    fn tanh(self) -> Self {
        f64::tanh(self)
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn exp(self) -> Self {
        f64::exp(self)
    }
    fn ln(self) -> Self {
        f64::ln(self)
    }
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
}

impl Scalar for Dual64 {
    fn c(v: f64) -> Self {
        Dual64::from_re(v)
    }
    fn re(self) -> f64 {
        self.re
    }
    fn sin(self) -> Self {
        DualNum::sin(&self)
    }
    fn cos(self) -> Self {
        DualNum::cos(&self)
    }
    fn tanh(self) -> Self {
        DualNum::tanh(&self)
    }
    fn sqrt(self) -> Self {
        DualNum::sqrt(&self)
    }
    fn exp(self) -> Self {
        DualNum::exp(&self)
    }
    fn ln(self) -> Self {
        DualNum::ln(&self)
    }
    fn atan2(self, x: Self) -> Self {
        DualNum::atan2(&self, x)
    }
}

/// Extra force terms of a spec, hand-translated from its `[[vehicle.force]]` entries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Extra {
    None,
    /// specs/coupled.toml; parameters `[current, beta, wind, wind_dir]`.
    Coupled,
}

/// A reference MLP: flat weights in the documented layout (each layer's rows,
/// then its biases) and a history window.
#[derive(Clone, Debug)]
pub struct Mlp {
    /// Layer sizes, input first.
    pub sizes: Vec<usize>,
    pub flat: Vec<f64>,
    /// Past samples, newest first.
    pub history: Vec<Vec<f64>>,
    /// Indices into `[q; f]` of the per-sample features.
    pub features: Vec<usize>,
    /// Rows of `q_dot` the outputs are added to.
    pub rows: Vec<usize>,
}

impl Mlp {
    pub fn random(rng: &mut StdRng, features: Vec<usize>, history: usize, hidden: &[usize], rows: Vec<usize>) -> Mlp {
        let nin = features.len() * (history + 1);
        let mut sizes = vec![nin];
        sizes.extend_from_slice(hidden);
        sizes.push(rows.len());
        let mut flat = Vec::new();
        for w in sizes.windows(2) {
            // PyTorch's default init scale, so pre-activations are O(1) and tanh is not saturated.
            let s = 1.0 / (w[0] as f64).sqrt();
            for _ in 0..w[1] * w[0] {
                flat.push(rng.random_range(-s..s) * 1.5);
            }
            for _ in 0..w[1] {
                flat.push(rng.random_range(-s..s));
            }
        }
        let history = (0..history)
            .map(|_| {
                features
                    .iter()
                    .map(|&z| if z < 6 { rng.random_range(-0.8..0.8) } else { rng.random_range(-6.0..6.0) })
                    .collect()
            })
            .collect();
        Mlp { sizes, flat, history, features, rows }
    }

    /// Zeroes the first layer's columns of the newest sample's features that are not
    /// in `seen` (positions in `features`): weights that fit a `[residual] newest`.
    #[allow(dead_code)]
    pub fn mask_newest(&mut self, seen: &[usize]) {
        let (nin, hidden) = (self.sizes[0], self.sizes[1]);
        for j in (0..self.features.len()).filter(|j| !seen.contains(j)) {
            for o in 0..hidden {
                self.flat[o * nin + j] = 0.0;
            }
        }
    }

    /// The MLP output at `(q, f)`.
    pub fn eval<T: Scalar>(&self, q: &[T; 6], f: &[T]) -> Vec<T> {
        let mut x: Vec<T> = self.features.iter().map(|&z| if z < 6 { q[z] } else { f[z - 6] }).collect();
        for sample in &self.history {
            x.extend(sample.iter().map(|&v| T::c(v)));
        }
        let mut off = 0;
        let layers = self.sizes.len() - 1;
        for (l, w) in self.sizes.windows(2).enumerate() {
            let (nin, nout) = (w[0], w[1]);
            let weights = &self.flat[off..off + nin * nout];
            let bias = &self.flat[off + nin * nout..off + nin * nout + nout];
            off += nin * nout + nout;
            x = (0..nout)
                .map(|i| {
                    let mut s = T::c(bias[i]);
                    for j in 0..nin {
                        s = s + T::c(weights[i * nin + j]) * x[j];
                    }
                    if l + 1 < layers {
                        s.tanh()
                    } else {
                        s
                    }
                })
                .collect();
        }
        x
    }
}

/// The reference vessel: parameters copied from a spec by hand.
#[derive(Clone, Debug)]
pub struct Vessel {
    pub mass: [[f64; 3]; 3],
    pub damping: [f64; 3],
    pub quadratic: [f64; 3],
    /// Thruster allocation, 3 rows.
    pub thrust: Vec<Vec<f64>>,
    pub extra: Extra,
    pub dt: f64,
    pub substeps: usize,
}

/// Solves `M x = b` for the 3x3 mass matrix by Gaussian elimination with partial pivoting.
fn solve3<T: Scalar>(m: &[[f64; 3]; 3], b: [T; 3]) -> [T; 3] {
    let mut a = *m;
    let mut b = b;
    for k in 0..3 {
        let p = (k..3).max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs())).unwrap();
        a.swap(k, p);
        b.swap(k, p);
        for i in k + 1..3 {
            let l = a[i][k] / a[k][k];
            for j in k..3 {
                a[i][j] -= l * a[k][j];
            }
            b[i] = b[i] - T::c(l) * b[k];
        }
    }
    let mut x = [T::c(0.0); 3];
    for i in (0..3).rev() {
        let mut s = b[i];
        for j in i + 1..3 {
            s = s - T::c(a[i][j]) * x[j];
        }
        x[i] = s / T::c(a[i][i]);
    }
    x
}

impl Vessel {
    /// The paper's controller model (Table I "Model", a = 0.45, b = 0.9).
    pub fn paper_model() -> Vessel {
        let (a, b) = (0.45, 0.9);
        Vessel {
            mass: [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]],
            damping: [4.0, 5.33, 0.90],
            quadratic: [0.0; 3],
            thrust: vec![
                vec![1.0, 1.0, 0.0, 0.0],
                vec![0.0, 0.0, 1.0, 1.0],
                vec![a / 2.0, -a / 2.0, b / 2.0, -b / 2.0],
            ],
            extra: Extra::None,
            dt: 0.1,
            substeps: 1,
        }
    }

    /// specs/coupled.toml.
    pub fn coupled() -> Vessel {
        Vessel {
            mass: [[25.0, 0.0, 0.0], [0.0, 33.0, 1.1], [0.0, 1.1, 3.2]],
            damping: [6.0, 8.0, 1.35],
            quadratic: [7.5, 12.0, 0.4],
            thrust: vec![vec![1.0, 1.0, 0.0], vec![0.0, 0.0, 1.0], vec![0.25, -0.25, 0.4]],
            extra: Extra::Coupled,
            dt: 0.05,
            substeps: 2,
        }
    }

    pub fn nu(&self) -> usize {
        self.thrust[0].len()
    }

    fn extra<T: Scalar>(&self, q: &[T; 6], f: &[T], p: &[f64]) -> [T; 3] {
        let c = T::c;
        match self.extra {
            Extra::None => [c(0.0); 3],
            Extra::Coupled => {
                let (psi, u, v, r) = (q[2], q[3], q[4], q[5]);
                let (current, beta, wind, wind_dir) = (c(p[0]), c(p[1]), c(p[2]), c(p[3]));
                let ur = u - current * (beta - psi).cos();
                let vr = v - current * (beta - psi).sin();
                let surge = c(-3.0) * ur * (ur * ur + vr * vr + c(0.01)).sqrt();
                let gamma = (wind_dir - psi).sin().atan2((wind_dir - psi).cos());
                let sway = c(0.02) * wind * wind * gamma.sin() - c(0.5) * v * v * v;
                let yaw = c(-0.1) * (c(5.0) * r).tanh() * (-(u * u)).exp()
                    + c(0.01) * f[0] * f[1] / (c(1.0) + (c(1.0) + f[2] * f[2]).ln());
                [surge, sway, yaw]
            }
        }
    }

    /// Eq. 5 with the skew-symmetric Coriolis matrix built from M, linear and
    /// quadratic damping and the extra terms, plus the MLP residual on the
    /// acceleration rows (eq. 15-16).
    pub fn dynamics<T: Scalar>(&self, q: &[T; 6], f: &[T], p: &[f64], mlp: Option<&Mlp>) -> [T; 6] {
        let c = T::c;
        let nu = [q[3], q[4], q[5]];
        let m = &self.mass;
        // C(nu) = [[0, 0, -a2], [0, 0, a1], [a2, -a1, 0]], a = M nu (Fossen's 3-DOF form).
        let a1 = c(m[0][0]) * nu[0] + c(m[0][1]) * nu[1] + c(m[0][2]) * nu[2];
        let a2 = c(m[1][0]) * nu[0] + c(m[1][1]) * nu[1] + c(m[1][2]) * nu[2];
        let zero = c(0.0);
        let cm = [[zero, zero, -a2], [zero, zero, a1], [a2, -a1, zero]];
        let extra = self.extra(q, f, p);
        let mut rhs = [zero; 3];
        for i in 0..3 {
            let mut tau = zero;
            for (k, fk) in f.iter().enumerate() {
                tau = tau + c(self.thrust[i][k]) * *fk;
            }
            let coriolis = cm[i][0] * nu[0] + cm[i][1] * nu[1] + cm[i][2] * nu[2];
            let damping = c(self.damping[i]) * nu[i] + c(self.quadratic[i]) * nu[i].abs() * nu[i];
            rhs[i] = tau + extra[i] - coriolis - damping;
        }
        let acc = solve3(m, rhs);
        let (s, co) = (q[2].sin(), q[2].cos());
        let mut qdot = [co * nu[0] - s * nu[1], s * nu[0] + co * nu[1], nu[2], acc[0], acc[1], acc[2]];
        if let Some(mlp) = mlp {
            for (y, &row) in mlp.eval(q, f).into_iter().zip(&mlp.rows) {
                qdot[row] = qdot[row] + y;
            }
        }
        qdot
    }

    /// One control period of classic RK4 in `substeps` steps.
    pub fn rk4<T: Scalar>(&self, q: &[T; 6], f: &[T], p: &[f64], mlp: Option<&Mlp>) -> [T; 6] {
        let h = self.dt / self.substeps as f64;
        let mut x = *q;
        let add = |a: &[T; 6], k: &[T; 6], s: f64| -> [T; 6] { std::array::from_fn(|i| a[i] + T::c(s) * k[i]) };
        for _ in 0..self.substeps {
            let k1 = self.dynamics(&x, f, p, mlp);
            let k2 = self.dynamics(&add(&x, &k1, h / 2.0), f, p, mlp);
            let k3 = self.dynamics(&add(&x, &k2, h / 2.0), f, p, mlp);
            let k4 = self.dynamics(&add(&x, &k3, h), f, p, mlp);
            x = std::array::from_fn(|i| x[i] + T::c(h / 6.0) * (k1[i] + T::c(2.0) * k2[i] + T::c(2.0) * k3[i] + k4[i]));
        }
        x
    }

    /// `d F / d (q, f)` by forward-mode AD, one dual pass per column; `F` is
    /// either the dynamics or the RK4 step. Returns 6 rows of 6 + NU columns.
    pub fn jacobian(
        &self,
        q: &[f64; 6],
        f: &[f64],
        p: &[f64],
        mlp: Option<&Mlp>,
        step: bool,
    ) -> ([f64; 6], Vec<Vec<f64>>) {
        let n = 6 + f.len();
        let mut jac = vec![vec![0.0; n]; 6];
        let mut value = [0.0; 6];
        for j in 0..n {
            let seed = |i: usize, v: f64| Dual64::new(v, if i == j { 1.0 } else { 0.0 });
            let qd: [Dual64; 6] = std::array::from_fn(|i| seed(i, q[i]));
            let fd: Vec<Dual64> = f.iter().enumerate().map(|(k, &v)| seed(6 + k, v)).collect();
            let out = if step { self.rk4(&qd, &fd, p, mlp) } else { self.dynamics(&qd, &fd, p, mlp) };
            for i in 0..6 {
                jac[i][j] = out[i].eps;
                value[i] = out[i].re;
            }
        }
        (value, jac)
    }
}

/// A seeded random source for test points.
pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// A random state in the ASV's operating range.
pub fn random_state(rng: &mut StdRng) -> [f64; 6] {
    [
        rng.random_range(-5.0..5.0),
        rng.random_range(-5.0..5.0),
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        rng.random_range(-1.0..1.0),
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.8..0.8),
    ]
}

/// Random thruster forces inside ±6 N.
pub fn random_input<const NU: usize>(rng: &mut StdRng) -> [f64; NU] {
    std::array::from_fn(|_| rng.random_range(-6.0..6.0))
}

/// `|a - b| / (1 + |b|)`: relative error with a floor, so entries near zero
/// are compared absolutely.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + b.abs())
}

/// The paper's tracking reference, from the simulator crate: the sinusoid of
/// amplitude `amplitude`, wavelength `wavelength`, followed at `speed`.
pub struct Sinusoid(pub sim::reference::Sinusoid);

impl Sinusoid {
    pub fn new(amplitude: f64, wavelength: f64, speed: f64, duration: f64) -> Sinusoid {
        Sinusoid(sim::reference::Sinusoid::new(
            sim::reference::SinusoidParams { amplitude, wavelength, speed, ..Default::default() },
            duration,
        ))
    }

    /// Reference state `[x, y, psi, u, v, r]` at time `t`.
    pub fn state(&self, t: f64) -> [f64; 6] {
        self.0.state(t)
    }

    /// Feedforward thrust of a vessel with diagonal-or-coupled `mass`, linear `damping`, allocation `b`.
    pub fn thrust(&self, t: f64, mass: &[[f64; 3]; 3], damping: &[f64; 3], b: &[Vec<f64>]) -> Vec<f64> {
        self.0.feedforward(t, mass, damping, &[0.0; 3], &std::array::from_fn(|i| b[i].clone()))
    }
}

/// Zeroes the first-layer columns of the newest sample's features that
/// `asv.toml`'s `[residual] newest` masks, so that a random flat set for the
/// `asv` crate fits its structure (as every set the model may run does: a
/// learner keeps them zero, and `Rti::set_weights` refuses a set without them).
pub fn fit_asv_structure(flat: &mut [f64]) {
    for row in flat[..asv::RESIDUAL_HIDDEN[0] * asv::RESIDUAL_INPUTS].chunks_exact_mut(asv::RESIDUAL_INPUTS) {
        for (c, w) in row[..asv::RESIDUAL_FEATURES].iter_mut().enumerate() {
            if !asv::RESIDUAL_NEWEST_COLUMNS.contains(&c) {
                *w = 0.0;
            }
        }
    }
}
