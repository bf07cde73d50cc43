//! A primal-dual active-set method for the box-constrained condensed QP,
//! with every subproblem solved by the generated Riccati recursion.
//!
//! For an active set (inputs held at a bound) the equality-constrained QP is
//! solved by one backward and one forward Riccati pass; the gradient `H du + g`
//! comes from the adjoint recursion. The set is then updated by the rule of
//! Hintermüller, Ito and Kunisch: an input is held at its upper bound when
//! `-grad_i + c (du_i - upper_i) > 0`, at its lower when
//! `-grad_i + c (du_i - lower_i) < 0`, and free otherwise. The method stops when
//! the set repeats, which on a strictly convex QP means the KKT conditions hold.
//! Warm-started from the previous step's set, it usually needs one or two passes.
//!
//! The backward pass does not depend on `dx0`, so the preparation phase runs it
//! for the warm-start set; the feedback phase then needs only a forward pass
//! unless the set changes.

use super::QpStatus;
use crate::model::ExpectSized;
use crate::Model;

/// Settings of the active-set method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveSetSettings {
    /// Primal-dual active-set changes before the primal method takes over (default 10).
    pub pdas_iterations: usize,
    /// Scale `c` of the active-set rule (default 1).
    pub scale: f64,
    /// Tolerance on bound violation and multiplier sign (default 1e-9).
    pub tolerance: f64,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        Self { pdas_iterations: 10, scale: 1.0, tolerance: 1e-9 }
    }
}

/// Preallocated state of the active-set solver.
#[derive(Clone, Debug)]
pub struct ActiveSet {
    settings: ActiveSetSettings,
    grad: Vec<f64>,
    next: Vec<i8>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    next_x: Vec<f64>,
    /// Whether the model's Riccati factor matches its current active set.
    factored: Result<bool, usize>,
}

/// The outcome of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActiveSetReport {
    /// How it ended.
    pub status: QpStatus,
    /// Riccati backward passes performed in this solve (0 when the prepared one held).
    pub factorizations: u32,
    /// Inputs held at a bound in the solution.
    pub active: u32,
}

impl ActiveSet {
    /// Allocates for a model.
    pub fn new<M: Model>(settings: ActiveSetSettings) -> Self {
        let nv = M::NV;
        Self {
            settings,
            grad: vec![0.0; nv],
            next: vec![0; nv],
            lower: vec![0.0; nv],
            upper: vec![0.0; nv],
            next_x: vec![0.0; nv],
            factored: Ok(false),
        }
    }

    /// Shifts the model's active set one stage ahead (the warm start for the next step).
    pub fn shift<M: Model>(model: &mut M) {
        let (nu, nv) = (M::NU, M::NV);
        let active = model.active_mut();
        active.copy_within(nu..nv, 0);
    }

    /// Clears the model's active set (a cold start).
    pub fn clear<M: Model>(model: &mut M) {
        model.active_mut().fill(0);
    }

    /// The preparation phase, after the model was linearised: the bounds of the
    /// corrections and the backward pass for the warm-start active set.
    pub fn prepare<M: Model>(&mut self, model: &mut M) {
        let (lo, hi) = (M::input_lower(), M::input_upper());
        for (i, u) in model.guess_u().iter().enumerate() {
            self.lower[i] = lo[i % M::NU] - u;
            self.upper[i] = hi[i % M::NU] - u;
        }
        self.factored = model.riccati_factor().map(|_| true);
    }

    /// Solves the QP for the feedback `dx0`, writing the corrections into `du`.
    ///
    /// The primal-dual active-set iteration runs first; if its set has not settled
    /// after `pdas_iterations` changes (it can cycle on QPs whose Hessian is not an
    /// M-matrix, e.g. after a large reference jump), a primal active-set method
    /// takes over from the clipped iterate: one bound added or dropped per
    /// Riccati solve, the objective decreasing monotonically, finite termination.
    pub fn solve<M: Model>(&mut self, model: &mut M, dx0: &[f64], du: &mut [f64]) -> ActiveSetReport {
        let mut factorizations = 0;
        if self.factored != Ok(true) {
            self.factored = model.riccati_factor().map(|_| true);
            factorizations += 1;
        }
        let (c, tol) = (self.settings.scale, self.settings.tolerance);
        for _ in 0..self.settings.pdas_iterations {
            if self.factored.is_err() {
                // This active set's reduced Hessian is not positive definite:
                // the primal method, from the last iterate clipped into the box
                // (zero where it is not finite), has other working sets to try.
                for v in du.iter_mut() {
                    if !v.is_finite() {
                        *v = 0.0;
                    }
                }
                return self.primal(model, dx0, du, factorizations);
            }
            model.riccati_forward(dx0, du).expect_sized();
            model.gradient(du, &mut self.grad).expect_sized();
            let (lower, upper) = (&self.lower, &self.upper);
            let mut changed = false;
            let mut active = 0;
            for i in 0..M::NV {
                let mu = -self.grad[i];
                let new = if mu + c * (du[i] - upper[i]) > tol {
                    1
                } else if mu + c * (du[i] - lower[i]) < -tol {
                    -1
                } else {
                    0
                };
                active += u32::from(new != 0);
                self.next[i] = new;
                changed |= new != model.active()[i];
            }
            if !changed {
                return self.finish(du, factorizations, active);
            }
            model.active_mut().copy_from_slice(&self.next);
            self.factored = model.riccati_factor().map(|_| true);
            factorizations += 1;
        }
        self.primal(model, dx0, du, factorizations)
    }

    /// Clips rounding off the held inputs and checks the result.
    fn finish(&self, du: &mut [f64], factorizations: u32, active: u32) -> ActiveSetReport {
        for (d, (lo, hi)) in du.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *d = d.clamp(*lo, *hi);
        }
        let status = if du.iter().all(|v| v.is_finite()) { QpStatus::Solved } else { QpStatus::NumericalError };
        ActiveSetReport { status, factorizations, active }
    }

    /// The primal active-set method from the current iterate clipped into the box.
    fn primal<M: Model>(
        &mut self,
        model: &mut M,
        dx0: &[f64],
        du: &mut [f64],
        mut factorizations: u32,
    ) -> ActiveSetReport {
        let tol = self.settings.tolerance;
        // A feasible start: the last iterate clipped; the clipped entries form the working set.
        let mut x = std::mem::take(&mut self.next_x);
        x.resize(M::NV, 0.0);
        for i in 0..M::NV {
            let v = du[i];
            let (l, u) = (self.lower[i], self.upper[i]);
            let (value, set) = if v >= u {
                (u, 1)
            } else if v <= l {
                (l, -1)
            } else {
                (v, 0)
            };
            x[i] = value;
            model.active_mut()[i] = set;
        }
        let limit = 4 * M::NV + 10;
        let mut status = QpStatus::MaxIterations;
        for _ in 0..limit {
            if model.riccati_factor().is_err() {
                status = QpStatus::NumericalError;
                break;
            }
            factorizations += 1;
            model.riccati_forward(dx0, du).expect_sized();
            // Step from x towards the equality-constrained minimiser du, stopping at the first bound.
            let (mut alpha, mut blocking) = (1.0, None);
            for i in 0..M::NV {
                if model.active()[i] != 0 {
                    continue;
                }
                let p = du[i] - x[i];
                if p > 0.0 && x[i] + p > self.upper[i] {
                    let a = (self.upper[i] - x[i]) / p;
                    if a < alpha {
                        (alpha, blocking) = (a, Some((i, 1)));
                    }
                } else if p < 0.0 && x[i] + p < self.lower[i] {
                    let a = (self.lower[i] - x[i]) / p;
                    if a < alpha {
                        (alpha, blocking) = (a, Some((i, -1)));
                    }
                }
            }
            if let Some((i, side)) = blocking {
                for j in 0..M::NV {
                    x[j] += alpha * (du[j] - x[j]);
                }
                x[i] = if side > 0 { self.upper[i] } else { self.lower[i] };
                model.active_mut()[i] = side;
                continue;
            }
            // Full step: du is the working set's minimiser; check the bounds' multipliers.
            x.copy_from_slice(du);
            model.gradient(du, &mut self.grad).expect_sized();
            let mut worst = (tol, None);
            for i in 0..M::NV {
                // Held at the upper bound the gradient must be <= 0, at the lower >= 0.
                let wrong = match model.active()[i] {
                    1 => self.grad[i],
                    -1 => -self.grad[i],
                    _ => continue,
                };
                if wrong > worst.0 {
                    worst = (wrong, Some(i));
                }
            }
            match worst.1 {
                Some(i) => model.active_mut()[i] = 0,
                None => {
                    status = QpStatus::Solved;
                    break;
                }
            }
        }
        self.next_x = x;
        self.factored = Ok(false);
        let active = model.active().iter().filter(|&&a| a != 0).count() as u32;
        if status == QpStatus::Solved {
            return self.finish(du, factorizations, active);
        }
        ActiveSetReport { status, factorizations, active }
    }
}
