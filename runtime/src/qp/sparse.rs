//! Clarabel on the sparse multiple-shooting QP: the states are variables and the
//! dynamics equality constraints, so the KKT system is banded and its
//! factorisation grows linearly with the horizon (the dense condensed QP of
//! [`super::clarabel`] grows like `N^2.6` in Clarabel's sparse LDL).
//!
//! Variables, interleaved stage by stage so the KKT is banded:
//! `z = [du_0, dx_1, s_1, du_1, dx_2, s_2, ..., du_{N-1}, dx_N, s_N]`, with
//! `s_k` one slack per soft state-bound component of stage `k`. The objective is
//! the Gauss-Newton model of eq. 11 at the guess, the condensed QP's objective up
//! to its constant:
//!
//! ```text
//! sum_k  1/2 du_k' 2W_R du_k + g_u,k' du_k
//!      + 1/2 dx_k' 2W_Q dx_k + g_x,k' dx_k     (2 W_NQ at k = N)
//!      + rho (s_k' s_k + 1' s_k)
//!      + 1/2 (du_k - du_{k-1})' 2W_D (du_k - du_{k-1})   (du_{-1} = 0)
//! ```
//!
//! the last line only with an input-rate cost (whose gradient at the guess is
//! in `g_u`, [`Model::cost_gradients`]).
//!
//! Constraints (Clarabel's `A z + s = b`): the zero cone
//! `dx_{k+1} - A_k dx_k - B_k du_k = d_k` (with `A_0 dx_0` moved to the right:
//! `dx_0` is the feedback), then the nonnegative cone per stage
//! `du <= upper`, `-du <= -lower`, `dx_k[c] - s <= upper_c - x_k[c]`,
//! `-dx_k[c] - s <= x_k[c] - lower_c` (finite sides only) and `-s <= 0`.
//!
//! The pattern is fixed at setup (`A_k`, `B_k` as full blocks, presolve and
//! zero-dropping off). The preparation updates `A` and `q`; the feedback only
//! `b` (stage 0's dynamics row takes `A_0 dx_0`). `P` is constant.

use super::clarabel::{settings, ClarabelSettings, ClarabelSetupError};
use super::QpStatus;
use crate::model::{CostHessian, Horizon, SoftStateBounds};
use crate::Model;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT};

/// Clarabel set up for one model's sparse QP.
pub struct SparseClarabelQp {
    solver: DefaultSolver<f64>,
    shape: Shape,
    a_values: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    grad_x: Vec<f64>,
    grad_u: Vec<f64>,
    /// `A_0` and `d_0` of the last preparation, for the feedback's dynamics row.
    a0: Vec<f64>,
    d0: Vec<f64>,
}

/// Sizes and the fixed parts of the problem.
struct Shape {
    n: usize,
    nx: usize,
    nu: usize,
    /// For each state component, its position among the bounded ones.
    bounded: Vec<Option<usize>>,
    bounds: SoftStateBounds,
    hessian: CostHessian,
    input_lower: &'static [f64],
    input_upper: &'static [f64],
    penalty: f64,
    /// Inequality rows of one stage: `2 NU`, the finite soft sides, the slacks.
    stage_rows: usize,
}

impl Shape {
    fn ns(&self) -> usize {
        self.bounds.index.len()
    }
    /// Variables of one stage block `[du_k, dx_{k+1}, s_{k+1}]`.
    fn width(&self) -> usize {
        self.nu + self.nx + self.ns()
    }
    fn variables(&self) -> usize {
        self.n * self.width()
    }
    fn equality_rows(&self) -> usize {
        self.n * self.nx
    }
    fn rows(&self) -> usize {
        self.equality_rows() + self.n * self.stage_rows
    }
    /// First inequality row of stage block `k`.
    fn ineq(&self, k: usize) -> usize {
        self.equality_rows() + k * self.stage_rows
    }
    /// The soft rows of bounded component number `s` in stage block `k`:
    /// (upper side, lower side, the slack's own row).
    fn soft_rows(&self, k: usize, s: usize) -> (Option<usize>, Option<usize>, usize) {
        let mut r = self.ineq(k) + 2 * self.nu;
        let (mut upper, mut lower) = (None, None);
        for (t, &c) in self.bounds.index.iter().enumerate() {
            if self.bounds.upper[c].is_finite() {
                if t == s {
                    upper = Some(r);
                }
                r += 1;
            }
            if self.bounds.lower[c].is_finite() {
                if t == s {
                    lower = Some(r);
                }
                r += 1;
            }
        }
        (upper, lower, r + s)
    }

    /// Walks `A` column by column, each column's rows ascending: `emit(row,
    /// value)` per entry and `end()` after each column. The pattern and the
    /// values come from this one walk, so they always agree.
    fn walk_a(&self, h: &Horizon<'_>, mut emit: impl FnMut(usize, f64), mut end: impl FnMut()) {
        let (n, nx, nu) = (self.n, self.nx, self.nu);
        for k in 0..n {
            let b = &h.b[k * nx * nu..(k + 1) * nx * nu];
            for r in 0..nu {
                for i in 0..nx {
                    emit(k * nx + i, -b[i * nu + r]);
                }
                emit(self.ineq(k) + r, 1.0);
                emit(self.ineq(k) + nu + r, -1.0);
                end();
            }
            for j in 0..nx {
                emit(k * nx + j, 1.0);
                if k + 1 < n {
                    let a = &h.a[(k + 1) * nx * nx..(k + 2) * nx * nx];
                    for i in 0..nx {
                        emit((k + 1) * nx + i, -a[i * nx + j]);
                    }
                }
                if let Some(s) = self.bounded[j] {
                    let (upper, lower, _) = self.soft_rows(k, s);
                    if let Some(r) = upper {
                        emit(r, 1.0);
                    }
                    if let Some(r) = lower {
                        emit(r, -1.0);
                    }
                }
                end();
            }
            for s in 0..self.ns() {
                let (upper, lower, own) = self.soft_rows(k, s);
                for r in upper.into_iter().chain(lower).chain([own]) {
                    emit(r, -1.0);
                }
                end();
            }
        }
    }

    /// `P`, upper triangle, column by column: the diagonal, and with an
    /// input-rate cost `-2 W_D` between `du_{k-1}` and `du_k` (above the
    /// diagonal of `du_k`'s column) and `2 W_D` once more on every `du_k` but the
    /// last (it appears in stage `k`'s rate and in stage `k + 1`'s).
    fn p_matrix(&self) -> CscMatrix<f64> {
        let (n, nu, w) = (self.n, self.nu, self.width());
        let rate = self.hessian.has_input_rate();
        let (mut colptr, mut rowval, mut values) = (vec![0], Vec::new(), Vec::new());
        for k in 0..n {
            for r in 0..nu {
                let mut diagonal = self.hessian.input[r];
                if rate {
                    let d = self.hessian.input_rate[r];
                    diagonal += if k + 1 < n { 2.0 * d } else { d };
                    if k > 0 {
                        rowval.push((k - 1) * w + r);
                        values.push(-d);
                    }
                }
                rowval.push(k * w + r);
                values.push(diagonal);
                colptr.push(rowval.len());
            }
            let state = if k + 1 == n { self.hessian.terminal } else { self.hessian.state };
            let diagonals = state.iter().copied().chain(std::iter::repeat_n(2.0 * self.penalty, self.ns()));
            for (j, v) in diagonals.enumerate() {
                rowval.push(k * w + nu + j);
                values.push(v);
                colptr.push(rowval.len());
            }
        }
        let nv = self.variables();
        CscMatrix::new(nv, nv, colptr, rowval, values)
    }

    fn fill_q(&self, grad_x: &[f64], grad_u: &[f64], q: &mut [f64]) {
        let (nx, nu, w) = (self.nx, self.nu, self.width());
        for k in 0..self.n {
            let z = &mut q[k * w..(k + 1) * w];
            z[..nu].copy_from_slice(&grad_u[k * nu..(k + 1) * nu]);
            z[nu..nu + nx].copy_from_slice(&grad_x[(k + 1) * nx..(k + 2) * nx]);
            z[nu + nx..].fill(self.penalty);
        }
    }

    /// `b` without the feedback's `A_0 dx_0`.
    fn fill_b(&self, h: &Horizon<'_>, b: &mut [f64]) {
        let (nx, nu) = (self.nx, self.nu);
        b[..self.equality_rows()].copy_from_slice(h.defect);
        for k in 0..self.n {
            let r0 = self.ineq(k);
            for r in 0..nu {
                let u = h.u[k * nu + r];
                b[r0 + r] = self.input_upper[r] - u;
                b[r0 + nu + r] = u - self.input_lower[r];
            }
            let x = &h.x[(k + 1) * nx..(k + 2) * nx];
            for (s, &c) in self.bounds.index.iter().enumerate() {
                let (upper, lower, own) = self.soft_rows(k, s);
                if let Some(r) = upper {
                    b[r] = self.bounds.upper[c] - x[c];
                }
                if let Some(r) = lower {
                    b[r] = x[c] - self.bounds.lower[c];
                }
                b[own] = 0.0;
            }
        }
    }
}

impl SparseClarabelQp {
    /// Sets Clarabel up for `model`'s sparse QP, with the data of its last
    /// linearisation (which must be finite: linearise first).
    pub fn new<M: Model>(model: &M, cfg: ClarabelSettings) -> Result<Self, ClarabelSetupError> {
        let bounds = M::soft_state_bounds();
        let mut bounded = vec![None; M::NX];
        for (s, &c) in bounds.index.iter().enumerate() {
            bounded[c] = Some(s);
        }
        let sides =
            bounds.index.iter().map(|&c| bounds.upper[c].is_finite() as usize + bounds.lower[c].is_finite() as usize);
        let stage_rows = 2 * M::NU + sides.sum::<usize>() + bounds.index.len();
        let shape = Shape {
            n: M::N,
            nx: M::NX,
            nu: M::NU,
            bounded,
            bounds,
            hessian: M::cost_hessian(),
            input_lower: M::input_lower(),
            input_upper: M::input_upper(),
            penalty: M::state_penalty(),
            stage_rows,
        };
        let (nv, m) = (shape.variables(), shape.rows());
        let h = model.horizon();
        let p = shape.p_matrix();
        let (mut colptr, mut rowval, mut a_values) = (vec![0], Vec::new(), Vec::new());
        // Entries so far, read by the column ends while the entries are pushed.
        let entries = std::cell::Cell::new(0);
        shape.walk_a(
            &h,
            |r, v| {
                rowval.push(r);
                a_values.push(v);
                entries.set(entries.get() + 1);
            },
            || colptr.push(entries.get()),
        );
        let a = CscMatrix::new(m, nv, colptr, rowval, a_values.clone());
        let (mut grad_x, mut grad_u) = (vec![0.0; (M::N + 1) * M::NX], vec![0.0; M::N * M::NU]);
        // Sized from the model's constants, so this cannot fail.
        model.cost_gradients(&mut grad_x, &mut grad_u).expect("gradient buffers sized from the model");
        let (mut q, mut b) = (vec![0.0; nv], vec![0.0; m]);
        shape.fill_q(&grad_x, &grad_u, &mut q);
        shape.fill_b(&h, &mut b);
        let cones = [ZeroConeT(shape.equality_rows()), NonnegativeConeT(m - shape.equality_rows())];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings(&cfg)?)?;
        Ok(Self {
            solver,
            a0: h.a[..M::NX * M::NX].to_vec(),
            d0: h.defect[..M::NX].to_vec(),
            shape,
            a_values,
            q,
            b,
            grad_x,
            grad_u,
        })
    }

    /// The preparation phase: the sensitivities, the gradient and every bound
    /// that does not depend on the measurement. Non-finite data is refused
    /// before it reaches Clarabel (see [`super::clarabel::ClarabelQp::prepare`]).
    pub fn prepare<M: Model>(&mut self, model: &M) -> Result<(), QpStatus> {
        let h = model.horizon();
        let values = &mut self.a_values;
        values.clear();
        self.shape.walk_a(&h, |_, v| values.push(v), || {});
        if model.cost_gradients(&mut self.grad_x, &mut self.grad_u).is_err() {
            return Err(QpStatus::NumericalError);
        }
        self.shape.fill_q(&self.grad_x, &self.grad_u, &mut self.q);
        self.shape.fill_b(&h, &mut self.b);
        let nx = self.shape.nx;
        self.a0.copy_from_slice(&h.a[..nx * nx]);
        self.d0.copy_from_slice(&h.defect[..nx]);
        if self.a_values.iter().chain(&self.q).chain(&self.b).any(|v| !v.is_finite()) {
            return Err(QpStatus::NumericalError);
        }
        self.solver.update_A(&self.a_values).map_err(|_| QpStatus::NumericalError)?;
        self.solver.update_q(&self.q).map_err(|_| QpStatus::NumericalError)
    }

    /// The feedback phase: stage 0's dynamics row for `dx0`, then the solve.
    /// Writes `du` (`N * NU`) and returns the status and Clarabel's iteration count.
    pub fn solve(&mut self, dx0: &[f64], du: &mut [f64]) -> (QpStatus, u32) {
        let nx = self.shape.nx;
        for i in 0..nx {
            let mut s = self.d0[i];
            for (a, d) in self.a0[i * nx..(i + 1) * nx].iter().zip(&dx0[..nx]) {
                s += a * d;
            }
            self.b[i] = s;
        }
        if self.b[..nx].iter().any(|v| !v.is_finite()) {
            return (QpStatus::NumericalError, 0);
        }
        if self.solver.update_b(&self.b).is_err() {
            return (QpStatus::NumericalError, 0);
        }
        self.solver.solve();
        let sol = &self.solver.solution;
        let status = super::clarabel::qp_status(sol.status);
        if status == QpStatus::Solved {
            let (nu, w) = (self.shape.nu, self.shape.width());
            for (k, d) in du.chunks_exact_mut(nu).enumerate() {
                d.copy_from_slice(&sol.x[k * w..k * w + nu]);
            }
            if du.iter().any(|v| !v.is_finite()) {
                return (QpStatus::NumericalError, sol.iterations);
            }
        }
        (status, sol.iterations)
    }

    /// Clarabel's own status and iteration count of the last solve.
    pub fn last_status(&self) -> (SolverStatus, u32) {
        (self.solver.solution.status, self.solver.solution.iterations)
    }

    /// The state corrections `dx_1 .. dx_N` of the last solve, into `dx` (`N * NX`).
    pub fn state_corrections(&self, dx: &mut [f64]) {
        let (nx, nu, w) = (self.shape.nx, self.shape.nu, self.shape.width());
        for (k, d) in dx.chunks_exact_mut(nx).enumerate() {
            d.copy_from_slice(&self.solver.solution.x[k * w + nu..k * w + nu + nx]);
        }
    }

    /// The slacks `s_1 .. s_N` of the last solve (how far the soft state bounds
    /// were exceeded), stage by stage, into `s` (`NSB`).
    pub fn slacks(&self, s: &mut [f64]) {
        let (ns, w) = (self.shape.ns(), self.shape.width());
        if ns == 0 {
            return;
        }
        for (k, d) in s.chunks_exact_mut(ns).enumerate() {
            d.copy_from_slice(&self.solver.solution.x[(k + 1) * w - ns..(k + 1) * w]);
        }
    }
}
