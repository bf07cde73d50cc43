//! `generic`: the same NMPC problem solved without code generation.
//!
//! [`GenericSolver`] takes a spec at run time. It evaluates the vessel model by
//! interpreting the expression graph `codegen` builds (values and symbolic
//! Jacobians), runs the MLP residual with dynamically sized nalgebra matrices,
//! propagates RK4 sensitivities, condenses the horizon by forming the whole
//! block-lower-triangular map `Gamma` and multiplying it out, and solves the
//! QP with Clarabel. It is the baseline that shows what generation buys, and
//! the oracle for the generated code, within limits worth stating:
//!
//! - **Independent of the generated code**: the emitter and everything it emits
//!   (the RK4 step and its sensitivity recursion, the MLP kernels, condensing, the
//!   Riccati recursion) and the runtime's active-set QP solver. A bug in any of
//!   them shows as generic and generated disagreeing.
//! - **Shared with it**: the spec front end and the model graph (`codegen::model`,
//!   built by `codegen::physics`), the runtime's Clarabel wrapper with the same
//!   condensed-QP layout ([`CondensedQp`]), `runtime::wrap_angle` and the converged
//!   mode (`runtime::converged`, which this solver implements). A bug in the front
//!   end is in both, so generic-vs-generated tests cannot catch it; the checks of
//!   the front end against the hand-written model of eq. 1-5
//!   (`tests/tests/front_end.rs`, `tests/tests/sensitivities.rs`) do.
//!
//! **May depend on:** `codegen` (the spec and its model graph) and `runtime`
//! (the Clarabel wrapper, the condensed-QP layout and the converged mode);
//! nothing else of this workspace (`tests/tests/architecture.rs` checks the edges).
//!
//! # Example
//!
//! A spec read at run time (the paper's nominal model, 10 steps): one model step
//! against the closed form of surge under linear damping, `u(t) = F/d (1 -
//! e^(-d t / m))`, then one real-time iteration towards a point 5 m ahead.
//!
//! ```
//! let src = r#"
//! [solver]
//! name = "demo"
//! horizon = 10
//! dt = 0.1
//!
//! [vehicle]
//! mass = [18.0, 36.0, 2.25]
//! damping = [4.0, 5.33, 0.90]
//!
//! [vehicle.thrusters]
//! a = 0.45
//! b = 0.90
//!
//! [cost]
//! state = [20.0, 20.0, 5.0, 40.0, 40.0, 20.0]
//! input = [1.0, 1.0, 1.0, 1.0]
//! terminal = [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]
//!
//! [bounds.input]
//! lower = [-6.0, -6.0, -6.0, -6.0]
//! upper = [6.0, 6.0, 6.0, 6.0]
//! "#;
//! let spec = codegen::Spec::parse(src, "demo.toml").unwrap();
//! let mut solver = generic::GenericSolver::new(&spec, Default::default()).unwrap();
//!
//! // 1 N on each surge thruster for one period from rest.
//! let q = solver.step(&[0.0; 6], &[1.0, 1.0, 0.0, 0.0]);
//! let u = 2.0 / 4.0 * (1.0 - (-4.0 * 0.1 / 18.0_f64).exp());
//! assert!((q[3] - u).abs() < 1e-9, "{} against {u}", q[3]);
//!
//! let mut x_ref = vec![0.0; 11 * 6];
//! x_ref.chunks_mut(6).for_each(|x| x[0] = 5.0);
//! solver.set_reference(&x_ref, &[0.0; 10 * 4]).unwrap();
//! let (status, f) = solver.rti(&[0.0; 6]).unwrap();
//! assert_eq!(status, runtime::QpStatus::Solved);
//! assert!(f.iter().all(|fi| fi.abs() <= 6.0 + 1e-6), "{f:?}");
//! assert!(f[0] > 1.0 && f[1] > 1.0, "surge thrust forward: {f:?}");
//! ```

#![deny(missing_docs)]

use codegen::graph::NodeId;
use codegen::spec::{Spec, ANGLE_STATES};
use nalgebra::{DMatrix, DVector};
use runtime::qp::clarabel::{ClarabelQp, ClarabelSettings, ClarabelSetupError};
use runtime::{wrap_angle as wrap, CondensedQp, QpStatus};

pub mod polish;

const NX: usize = 6;

/// Setup failures.
#[derive(Debug, thiserror::Error)]
pub enum GenericError {
    /// Clarabel rejected the problem.
    #[error(transparent)]
    Clarabel(#[from] ClarabelSetupError),
    /// Data of the wrong length.
    #[error("{what} needs {expected} numbers, found {found}")]
    Length {
        /// Which input.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        found: usize,
    },
}

/// The MLP residual with runtime weights.
struct Mlp {
    /// Layer weights (out x in) and biases.
    layers: Vec<(DMatrix<f64>, DVector<f64>)>,
    features: Vec<usize>,
    rows: Vec<usize>,
    history: DVector<f64>,
}

impl Mlp {
    /// Output and Jacobian with respect to the newest sample's features.
    fn eval(&self, z: &[f64]) -> (DVector<f64>, DMatrix<f64>) {
        let nf = self.features.len();
        let feat = DVector::from_iterator(nf, self.features.iter().map(|&i| z[i]));
        let input = DVector::from_iterator(nf + self.history.len(), feat.iter().chain(self.history.iter()).copied());
        let mut a = input;
        // d a / d features, forward mode: starts as the selection of the first nf inputs.
        let mut jac = DMatrix::<f64>::zeros(a.len(), nf);
        for j in 0..nf {
            jac[(j, j)] = 1.0;
        }
        let last = self.layers.len() - 1;
        for (l, (w, b)) in self.layers.iter().enumerate() {
            let z = w * &a + b;
            jac = w * &jac;
            if l < last {
                a = z.map(f64::tanh);
                for (i, ai) in a.iter().enumerate() {
                    let s = 1.0 - ai * ai;
                    jac.row_mut(i).scale_mut(s);
                }
            } else {
                a = z;
            }
        }
        (a, jac)
    }
}

/// The generic solver for one spec.
pub struct GenericSolver {
    spec: Spec,
    model: codegen::model::Model,
    outputs: Vec<NodeId>,
    scratch: Vec<f64>,
    n: usize,
    nu: usize,
    nv: usize,
    nsb_rows: Vec<(usize, usize)>,
    mlp: Option<Mlp>,
    x: Vec<DVector<f64>>,
    u: Vec<DVector<f64>>,
    x_ref: Vec<DVector<f64>>,
    u_ref: Vec<DVector<f64>>,
    /// `u_{-1}` of the input-rate cost.
    u_prev: DVector<f64>,
    p: Vec<f64>,
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    defect: Vec<DVector<f64>>,
    h: Vec<f64>,
    g: Vec<f64>,
    g_x0: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    rows: Vec<f64>,
    rows_x0: Vec<f64>,
    offset: Vec<f64>,
    row_lower: Vec<f64>,
    row_upper: Vec<f64>,
    qp: Option<ClarabelQp>,
    settings: ClarabelSettings,
}

impl GenericSolver {
    /// A solver for `spec`, with the guess at the origin and zero inputs.
    pub fn new(spec: &Spec, settings: ClarabelSettings) -> Result<Self, GenericError> {
        let model = codegen::model::Model::build(spec);
        let nu = spec.nu();
        let mut outputs: Vec<NodeId> = model.qdot.to_vec();
        for i in 0..NX {
            outputs.extend_from_slice(&model.jac_q[i]);
            outputs.extend_from_slice(&model.jac_u[i]);
        }
        let n = spec.horizon;
        let mlp = spec.residual.as_ref().map(|r| {
            let mut sizes = vec![r.inputs()];
            sizes.extend(&r.hidden);
            sizes.push(r.outputs.len());
            Mlp {
                layers: sizes.windows(2).map(|w| (DMatrix::zeros(w[1], w[0]), DVector::zeros(w[1]))).collect(),
                features: r.features.clone(),
                rows: r.outputs.iter().map(|a| 3 + a.index()).collect(),
                history: DVector::zeros(r.inputs() - r.features.len()),
            }
        });
        let nsb_rows: Vec<(usize, usize)> = match &spec.state_bounds {
            None => vec![],
            Some(sb) => (1..=n)
                .flat_map(|k| {
                    (0..NX).filter(|&i| sb.lower[i].is_finite() || sb.upper[i].is_finite()).map(move |i| (k, i))
                })
                .collect(),
        };
        let nv = n * nu;
        let nsb = nsb_rows.len();
        let mut me = Self {
            spec: spec.clone(),
            model,
            outputs,
            scratch: Vec::new(),
            n,
            nu,
            nv,
            nsb_rows,
            mlp,
            x: vec![DVector::zeros(NX); n + 1],
            u: vec![DVector::zeros(nu); n],
            x_ref: vec![DVector::zeros(NX); n + 1],
            u_ref: vec![DVector::zeros(nu); n],
            u_prev: DVector::zeros(nu),
            p: spec.parameters.iter().map(|p| p.default).collect(),
            a: vec![DMatrix::zeros(NX, NX); n],
            b: vec![DMatrix::zeros(NX, nu); n],
            defect: vec![DVector::zeros(NX); n],
            h: vec![0.0; nv * nv],
            g: vec![0.0; nv],
            g_x0: vec![0.0; nv * NX],
            lower: vec![0.0; nv],
            upper: vec![0.0; nv],
            rows: vec![0.0; nsb * nv],
            rows_x0: vec![0.0; nsb * NX],
            offset: vec![0.0; nsb],
            row_lower: vec![0.0; nsb],
            row_upper: vec![0.0; nsb],
            qp: None,
            settings,
        };
        me.linearize();
        me.condense();
        let penalty = spec.state_bounds.as_ref().map_or(0.0, |b| b.penalty);
        me.qp = Some(ClarabelQp::with_sizes(nv, NX, nsb, penalty, &me.view(), settings)?);
        Ok(me)
    }

    /// The Clarabel settings in use.
    pub fn settings(&self) -> ClarabelSettings {
        self.settings
    }

    fn check(what: &'static str, v: &[f64], expected: usize) -> Result<(), GenericError> {
        if v.len() == expected {
            Ok(())
        } else {
            Err(GenericError::Length { what, expected, found: v.len() })
        }
    }

    /// Sets the guess: `(N + 1) * 6` states and `N * NU` inputs, flattened.
    pub fn set_guess(&mut self, x: &[f64], u: &[f64]) -> Result<(), GenericError> {
        Self::check("x guess", x, (self.n + 1) * NX)?;
        Self::check("u guess", u, self.n * self.nu)?;
        for (k, row) in x.chunks_exact(NX).enumerate() {
            self.x[k].copy_from_slice(row);
        }
        for (k, row) in u.chunks_exact(self.nu).enumerate() {
            self.u[k].copy_from_slice(row);
        }
        Ok(())
    }

    /// Sets the references, flattened like the guess.
    pub fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), GenericError> {
        Self::check("x_ref", x_ref, (self.n + 1) * NX)?;
        Self::check("u_ref", u_ref, self.n * self.nu)?;
        for (k, row) in x_ref.chunks_exact(NX).enumerate() {
            self.x_ref[k].copy_from_slice(row);
        }
        for (k, row) in u_ref.chunks_exact(self.nu).enumerate() {
            self.u_ref[k].copy_from_slice(row);
        }
        Ok(())
    }

    /// Sets the input applied before the horizon, `u_{-1}` of the input-rate cost
    /// (`[cost] input_rate`; zero until set).
    pub fn set_previous_input(&mut self, u: &[f64]) -> Result<(), GenericError> {
        Self::check("previous input", u, self.nu)?;
        self.u_prev.copy_from_slice(u);
        Ok(())
    }

    /// Sets the runtime parameters.
    pub fn set_parameters(&mut self, p: &[f64]) -> Result<(), GenericError> {
        Self::check("parameters", p, self.p.len())?;
        self.p.copy_from_slice(p);
        Ok(())
    }

    /// The runtime parameters in use (the spec's defaults unless set).
    pub fn parameters(&self) -> &[f64] {
        &self.p
    }

    /// Loads residual weights in the generated crates' flat layout (each layer's
    /// `[out][in]` weight rows, then its biases).
    pub fn set_weights(&mut self, flat: &[f64]) -> Result<(), GenericError> {
        let Some(mlp) = &mut self.mlp else {
            return Err(GenericError::Length { what: "weights", expected: 0, found: flat.len() });
        };
        let total: usize = mlp.layers.iter().map(|(w, b)| w.len() + b.len()).sum();
        Self::check("weights", flat, total)?;
        let mut rest = flat;
        for (w, b) in &mut mlp.layers {
            let (rows, cols) = w.shape();
            *w = DMatrix::from_row_slice(rows, cols, &rest[..rows * cols]);
            rest = &rest[rows * cols..];
            *b = DVector::from_row_slice(&rest[..rows]);
            rest = &rest[rows..];
        }
        Ok(())
    }

    /// Sets the residual history (flattened, newest past sample first).
    pub fn set_history(&mut self, history: &[f64]) -> Result<(), GenericError> {
        let Some(mlp) = &mut self.mlp else {
            return Self::check("history", history, 0);
        };
        Self::check("history", history, mlp.history.len())?;
        mlp.history.copy_from_slice(history);
        Ok(())
    }

    /// Continuous dynamics and Jacobians at `(q, u)` by interpreting the graph,
    /// plus the residual.
    fn dynamics(&mut self, q: &DVector<f64>, u: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>, DMatrix<f64>) {
        let nu = self.nu;
        let vars: Vec<f64> = q.iter().chain(u.iter()).chain(self.p.iter()).copied().collect();
        let mut out = vec![0.0; self.outputs.len()];
        self.model.graph.eval_into(&vars, &self.outputs, &mut self.scratch, &mut out);
        let mut f = DVector::from_row_slice(&out[..NX]);
        let mut jq = DMatrix::zeros(NX, NX);
        let mut ju = DMatrix::zeros(NX, nu);
        let mut at = NX;
        for i in 0..NX {
            for j in 0..NX {
                jq[(i, j)] = out[at + j];
            }
            at += NX;
            for k in 0..nu {
                ju[(i, k)] = out[at + k];
            }
            at += nu;
        }
        if let Some(mlp) = &self.mlp {
            let z: Vec<f64> = q.iter().chain(u.iter()).copied().collect();
            let (y, dy) = mlp.eval(&z);
            for (o, &row) in mlp.rows.iter().enumerate() {
                f[row] += y[o];
                for (k, &zi) in mlp.features.iter().enumerate() {
                    if zi < NX {
                        jq[(row, zi)] += dy[(o, k)];
                    } else {
                        ju[(row, zi - NX)] += dy[(o, k)];
                    }
                }
            }
        }
        (f, jq, ju)
    }

    /// One RK4 step of `dt` (with the spec's substeps) and its sensitivities.
    pub fn rk4_step_jac(&mut self, q: &DVector<f64>, u: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>, DMatrix<f64>) {
        let h = self.spec.dt / self.spec.substeps as f64;
        let nz = NX + self.nu;
        let mut x = q.clone();
        let mut s = DMatrix::<f64>::zeros(NX, nz);
        for i in 0..NX {
            s[(i, i)] = 1.0;
        }
        for _ in 0..self.spec.substeps {
            // A stage slope and its sensitivity K = J_q S + [0 | J_u].
            let stage = |me: &mut Self, xs: &DVector<f64>, ss: &DMatrix<f64>| {
                let (f, jq, ju) = me.dynamics(xs, u);
                let mut ks = &jq * ss;
                let mut input_part = ks.view_mut((0, NX), (NX, me.nu));
                input_part += ju;
                (f, ks)
            };
            let (k1, s1) = stage(self, &x, &s);
            let (k2, s2) = stage(self, &(&x + &k1 * (h / 2.0)), &(&s + &s1 * (h / 2.0)));
            let (k3, s3) = stage(self, &(&x + &k2 * (h / 2.0)), &(&s + &s2 * (h / 2.0)));
            let (k4, s4) = stage(self, &(&x + &k3 * h), &(&s + &s3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            s += (s1 + s2 * 2.0 + s3 * 2.0 + s4) * (h / 6.0);
        }
        let a = s.columns(0, NX).into_owned();
        let b = s.columns(NX, self.nu).into_owned();
        (x, a, b)
    }

    fn linearize(&mut self) {
        for k in 0..self.n {
            let (xk, uk) = (self.x[k].clone(), self.u[k].clone());
            let (next, a, b) = self.rk4_step_jac(&xk, &uk);
            self.defect[k] = next - &self.x[k + 1];
            self.a[k] = a;
            self.b[k] = b;
        }
    }

    /// Condensing by forming `Gamma`, `E` and the free response explicitly.
    fn condense(&mut self) {
        let (n, nu, nv) = (self.n, self.nu, self.nv);
        let mut gamma = DMatrix::<f64>::zeros(n * NX, nv);
        let mut e = DMatrix::<f64>::zeros(n * NX, NX);
        let mut c = DVector::<f64>::zeros(n * NX);
        let mut prev_e = DMatrix::<f64>::identity(NX, NX);
        let mut prev_c = DVector::<f64>::zeros(NX);
        for k in 0..n {
            let ek = &self.a[k] * &prev_e;
            let ck = &self.a[k] * &prev_c + &self.defect[k];
            e.view_mut((k * NX, 0), (NX, NX)).copy_from(&ek);
            c.rows_mut(k * NX, NX).copy_from(&ck);
            if k > 0 {
                let prev = gamma.view(((k - 1) * NX, 0), (NX, nv)).clone_owned();
                let row = &self.a[k] * prev;
                gamma.view_mut((k * NX, 0), (NX, nv)).copy_from(&row);
            }
            gamma.view_mut((k * NX, k * nu), (NX, nu)).copy_from(&self.b[k]);
            prev_e = ek;
            prev_c = ck;
        }
        // Residuals linearised at the guess (heading wrapped there), plus the free response.
        let mut q = DVector::<f64>::zeros(n * NX);
        let mut res = DVector::<f64>::zeros(n * NX);
        for k in 0..n {
            let w = if k == n - 1 { self.spec.weight_terminal } else { self.spec.weight_state };
            for i in 0..NX {
                let mut d = self.x[k + 1][i] - self.x_ref[k + 1][i];
                if ANGLE_STATES.contains(&i) {
                    d = wrap(d);
                }
                q[k * NX + i] = w[i];
                res[k * NX + i] = d + c[k * NX + i];
            }
        }
        let qg = DMatrix::from_diagonal(&q) * &gamma;
        let mut h = (gamma.transpose() * &qg) * 2.0;
        let mut g = gamma.transpose() * q.component_mul(&res) * 2.0;
        // The input rate: the difference operator `D` (`(D u)_k = u_k - u_{k-1}`)
        // as a matrix, `u_{-1}` moved into the residual.
        if self.spec.has_input_rate() {
            let mut d = DMatrix::<f64>::identity(nv, nv);
            for v in nu..nv {
                d[(v, v - nu)] = -1.0;
            }
            let wd = DVector::from_iterator(nv, (0..nv).map(|v| self.spec.weight_input_rate[v % nu]));
            let u = DVector::from_iterator(nv, self.u.iter().flat_map(|u| u.iter().copied()));
            let mut rate = &d * u;
            for r in 0..nu {
                rate[r] -= self.u_prev[r];
            }
            let wdd = DMatrix::from_diagonal(&wd) * &d;
            h += d.transpose() * &wdd * 2.0;
            g += d.transpose() * wd.component_mul(&rate) * 2.0;
        }
        let gx = gamma.transpose() * DMatrix::from_diagonal(&q) * &e * 2.0;
        for v in 0..nv {
            let (k, r) = (v / nu, v % nu);
            let wr = self.spec.weight_input[r];
            for w in 0..nv {
                self.h[v * nv + w] = h[(v, w)] + if v == w { 2.0 * wr } else { 0.0 };
            }
            self.g[v] = g[v] + 2.0 * wr * (self.u[k][r] - self.u_ref[k][r]);
            for col in 0..NX {
                self.g_x0[v * NX + col] = gx[(v, col)];
            }
            self.lower[v] = self.spec.input_lower[r] - self.u[k][r];
            self.upper[v] = self.spec.input_upper[r] - self.u[k][r];
        }
        if let Some(sb) = &self.spec.state_bounds {
            for (row, &(k, i)) in self.nsb_rows.iter().enumerate() {
                let r = (k - 1) * NX + i;
                for v in 0..nv {
                    self.rows[row * nv + v] = gamma[(r, v)];
                }
                for col in 0..NX {
                    self.rows_x0[row * NX + col] = e[(r, col)];
                }
                self.offset[row] = self.x[k][i] + c[r];
                self.row_lower[row] = sb.lower[i];
                self.row_upper[row] = sb.upper[i];
            }
        }
    }

    fn view(&self) -> CondensedQp<'_> {
        CondensedQp {
            h: &self.h,
            g: &self.g,
            g_x0: &self.g_x0,
            lower: &self.lower,
            upper: &self.upper,
            state_rows: &self.rows,
            state_rows_x0: &self.rows_x0,
            state_offset: &self.offset,
            state_lower: &self.row_lower,
            state_upper: &self.row_upper,
            cost0: 0.0,
        }
    }

    /// One real-time iteration from the current guess (no shift): linearise,
    /// condense, solve the QP for `x_hat`, and move the guess to the new plan.
    /// Returns the QP status and the plan's first input.
    pub fn rti(&mut self, x_hat: &[f64]) -> Result<(QpStatus, Vec<f64>), GenericError> {
        Self::check("x_hat", x_hat, NX)?;
        self.linearize();
        self.condense();
        let mut dx0: Vec<f64> = (0..NX).map(|i| x_hat[i] - self.x[0][i]).collect();
        for &i in &ANGLE_STATES {
            dx0[i] = wrap(dx0[i]);
        }
        let mut du = vec![0.0; self.nv];
        let mut qp = self.qp.take().expect("set up in new");
        let status = match qp.prepare(&self.view()) {
            Ok(()) => qp.solve(&self.view(), &dx0, &mut du).0,
            Err(s) => s,
        };
        self.qp = Some(qp);
        if status == QpStatus::Solved && self.nsb_rows.is_empty() {
            if let Some(p) = polish::polish(&self.view(), &dx0, &du).filter(|p| p.kkt) {
                du = p.du;
            }
        }
        if status == QpStatus::Solved {
            // The plan: inputs corrected, states by the linear prediction.
            let mut dx = DVector::from_row_slice(&dx0);
            self.x[0] += &dx;
            for k in 0..self.n {
                let duk = DVector::from_row_slice(&du[k * self.nu..(k + 1) * self.nu]);
                dx = &self.a[k] * &dx + &self.b[k] * &duk + &self.defect[k];
                self.u[k] += duk;
                self.x[k + 1] += &dx;
            }
        }
        Ok((status, self.u[0].iter().copied().collect()))
    }

    /// The gradient of the QP at `du = 0, dx0 = 0` for the current guess: for a
    /// guess that is an exact RK4 trajectory, the exact gradient of eq. 11 with
    /// respect to the inputs (Gauss-Newton is exact for the gradient).
    pub fn gradient(&mut self) -> Vec<f64> {
        self.linearize();
        self.condense();
        self.g.clone()
    }

    /// One RK4 step (with the spec's substeps) from `q` with input `u`.
    pub fn step(&mut self, q: &[f64], u: &[f64]) -> Vec<f64> {
        let (next, _, _) = self.rk4_step_jac(&DVector::from_row_slice(q), &DVector::from_row_slice(u));
        next.iter().copied().collect()
    }

    /// Simulates the model from `q0` with the inputs `u` (flattened): `(N + 1) * 6` states.
    pub fn simulate(&mut self, q0: &[f64], u: &[f64]) -> Vec<f64> {
        let mut x = DVector::from_row_slice(q0);
        let mut out: Vec<f64> = q0.to_vec();
        for k in 0..self.n {
            let uk = DVector::from_row_slice(&u[k * self.nu..(k + 1) * self.nu]);
            let (next, _, _) = self.rk4_step_jac(&x, &uk);
            out.extend(next.iter());
            x = next;
        }
        out
    }

    /// Shifts the plan one period ahead for the next real-time iteration: states
    /// and inputs move up a stage, the last input repeats and the last state is
    /// simulated with it.
    pub fn shift(&mut self) {
        let n = self.n;
        self.x.rotate_left(1);
        self.u.rotate_left(1);
        self.u[n - 1] = self.u[n - 2].clone();
        let (xl, ul) = (self.x[n - 1].clone(), self.u[n - 1].clone());
        let (next, _, _) = self.rk4_step_jac(&xl, &ul);
        self.x[n] = next;
    }

    /// The planned inputs, flattened.
    pub fn planned_inputs(&self) -> Vec<f64> {
        self.u.iter().flat_map(|u| u.iter().copied()).collect()
    }

    /// The planned states, flattened.
    pub fn planned_states(&self) -> Vec<f64> {
        self.x.iter().flat_map(|x| x.iter().copied()).collect()
    }
}

/// The converged mode over the generic solver: its real-time iteration, RK4
/// step and condensed gradient.
impl runtime::converged::OcpSolver for GenericSolver {
    fn rti(&mut self, q0: &[f64]) -> (QpStatus, Vec<f64>, Vec<f64>) {
        let status = match GenericSolver::rti(self, q0) {
            Ok((s, _)) => s,
            Err(_) => QpStatus::NumericalError,
        };
        (status, self.planned_inputs(), self.planned_states())
    }
    fn set_guess(&mut self, x: &[f64], u: &[f64]) {
        let _ = GenericSolver::set_guess(self, x, u);
    }
    fn gradient(&mut self) -> Vec<f64> {
        GenericSolver::gradient(self)
    }
    fn step(&mut self, q: &[f64], u: &[f64]) -> Vec<f64> {
        GenericSolver::step(self, q, u)
    }
}
