//! The optimal-control problem of one step solved to convergence, for checking
//! and reproducing a controller's step outside the loop (`asv solve --mode
//! converged`), over any solver that can do one real-time iteration.
//!
//! The problem is eq. 11 in single-shooting form: the states follow from `q0`
//! and the inputs by the model's RK4 step; the inputs are bounded. [`solve`] runs
//! Gauss-Newton SQP on the simulated trajectory with an Armijo line search on the
//! cost (the merit function: the states are eliminated, so the only constraints
//! are the bounds, which every trial point keeps), until the KKT residuals
//! ([`kkt`]) are below the tolerance.
//!
//! A solver takes part through [`OcpSolver`]: a generated [`Rti`] implements it
//! here, the generic solver and a loaded solver-cache library where they live.
//! This is the one home of the converged mode, the KKT check and the eq. 11
//! cost as written ([`cost`]).

use crate::model::ExpectSized;
use crate::{wrap_angle, Model, QpStatus, Rti, Status};

/// What the converged mode needs of a solver whose reference, parameters and
/// residual are already set.
pub trait OcpSolver {
    /// One real-time iteration from the guess (no shift) for the state `q0`:
    /// the QP's status, the new inputs `N * NU` and the new (predicted) states `(N + 1) * 6`.
    fn rti(&mut self, q0: &[f64]) -> (QpStatus, Vec<f64>, Vec<f64>);
    /// Sets the guess: states `(N + 1) * 6` and inputs `N * NU`.
    fn set_guess(&mut self, x: &[f64], u: &[f64]);
    /// Gradient of eq. 11 with respect to the inputs at the guess (exact for a
    /// guess that is an RK4 trajectory).
    fn gradient(&mut self) -> Vec<f64>;
    /// One RK4 step of the model (with its substeps) from `q` with input `u`.
    fn step(&mut self, q: &[f64], u: &[f64]) -> Vec<f64>;
}

/// The problem: the initial state, references, weights and bounds of eq. 11.
#[derive(Clone, Copy, Debug)]
pub struct Problem<'a> {
    /// Initial state `[x, y, psi, u, v, r]`.
    pub q0: &'a [f64],
    /// `(N + 1) * 6` reference states.
    pub x_ref: &'a [f64],
    /// `N * NU` reference inputs.
    pub u_ref: &'a [f64],
    /// Stage state weights `Q` (diagonal).
    pub weight_state: &'a [f64; 6],
    /// Terminal state weights `Q_N` (diagonal).
    pub weight_terminal: &'a [f64; 6],
    /// Input weights `R` (diagonal), `NU`.
    pub weight_input: &'a [f64],
    /// Input-rate weights `W_D` (diagonal), `NU`, on `u_k - u_{k-1}`: zeros
    /// without `[cost] input_rate`.
    pub weight_input_rate: &'a [f64],
    /// The input applied before the horizon, `u_{-1}` of the rate cost, `NU`.
    pub previous_input: &'a [f64],
    /// Input lower bounds, `NU`.
    pub input_lower: &'a [f64],
    /// Input upper bounds, `NU`.
    pub input_upper: &'a [f64],
    /// Horizon `N`.
    pub horizon: usize,
    /// The states that are angles, whose errors are wrapped to (-pi, pi]
    /// (the generated crate's `ANGLE_STATES`: the heading).
    pub angle_states: &'a [usize],
}

impl Problem<'_> {
    fn nu(&self) -> usize {
        self.weight_input.len()
    }

    /// `u` clipped to the input bounds.
    pub fn clip(&self, u: &[f64]) -> Vec<f64> {
        let nu = self.nu();
        u.iter().enumerate().map(|(v, f)| f.clamp(self.input_lower[v % nu], self.input_upper[v % nu])).collect()
    }
}

/// Eq. 11 as written (no 1/2, no dt, heading error wrapped to (-pi, pi]) for
/// states `x` and inputs `u`, with the input-rate cost `||u_k - u_{k-1}||^2_{W_D}`.
pub fn cost(p: &Problem<'_>, x: &[f64], u: &[f64]) -> f64 {
    let (n, nu) = (p.horizon, p.nu());
    let mut c = 0.0;
    for k in 0..=n {
        let w = if k == n { p.weight_terminal } else { p.weight_state };
        for i in 0..6 {
            let mut d = x[k * 6 + i] - p.x_ref[k * 6 + i];
            if p.angle_states.contains(&i) {
                d = wrap_angle(d);
            }
            c += w[i] * d * d;
        }
    }
    for v in 0..n * nu {
        let d = u[v] - p.u_ref[v];
        c += p.weight_input[v % nu] * d * d;
        let prev = if v < nu { p.previous_input[v] } else { u[v - nu] };
        let e = u[v] - prev;
        c += p.weight_input_rate[v % nu] * e * e;
    }
    c
}

/// The states from `q0` under the inputs `u` by the solver's RK4 step: `(N + 1) * 6`.
pub fn simulate(s: &mut dyn OcpSolver, p: &Problem<'_>, q0: &[f64], u: &[f64]) -> Vec<f64> {
    let nu = p.nu();
    let mut x = q0.to_vec();
    for k in 0..p.horizon {
        let q = x[k * 6..(k + 1) * 6].to_vec();
        let next = s.step(&q, &u[k * nu..(k + 1) * nu]);
        x.extend(next);
    }
    x
}

/// The KKT residuals of the nonlinear problem at a point.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Kkt {
    /// Largest gradient component of eq. 11 on free inputs (or pointing into the box on
    /// bounded ones), divided by `max(1, cost)` so the test is independent of the cost's scale.
    pub stationarity: f64,
    /// Largest dynamics defect `|x_{k+1} - Phi(x_k, u_k)|` of the returned states (and `|x_0 - q0|`).
    pub equality: f64,
    /// Largest bound violation.
    pub inequality: f64,
    /// Largest `|multiplier * distance to its bound|`.
    pub complementarity: f64,
}

impl Kkt {
    /// The largest of the four residuals.
    pub fn max(&self) -> f64 {
        self.stationarity.max(self.equality).max(self.inequality).max(self.complementarity)
    }
}

/// The KKT residuals at states `x` and inputs `u`, and the number of inputs at a
/// bound (within 1e-9). Leaves the solver's guess at `u`'s simulated trajectory.
pub fn kkt(s: &mut dyn OcpSolver, p: &Problem<'_>, x: &[f64], u: &[f64]) -> (Kkt, usize) {
    let q0 = p.q0;
    let (n, nu) = (p.horizon, p.nu());
    let mut k = Kkt::default();
    // Equality: the returned states against the model.
    for i in 0..6 {
        k.equality = k.equality.max((x[i] - q0[i]).abs());
    }
    for st in 0..n {
        let next = s.step(&x[st * 6..(st + 1) * 6], &u[st * nu..(st + 1) * nu]);
        for i in 0..6 {
            k.equality = k.equality.max((x[(st + 1) * 6 + i] - next[i]).abs());
        }
    }
    // Stationarity and complementarity from the exact gradient at the simulated trajectory.
    let xs = simulate(s, p, q0, u);
    s.set_guess(&xs, u);
    let g = s.gradient();
    let mut active = 0;
    for v in 0..n * nu {
        let (lo, hi) = (p.input_lower[v % nu], p.input_upper[v % nu]);
        k.inequality = k.inequality.max((lo - u[v]).max(u[v] - hi).max(0.0));
        let at_hi = u[v] >= hi - 1e-9;
        let at_lo = u[v] <= lo + 1e-9;
        active += usize::from(at_hi || at_lo);
        // Multipliers: mu_hi = max(-g, 0) at the upper bound, mu_lo = max(g, 0) at the lower.
        let (residual, mu, gap) = if at_hi {
            (g[v].max(0.0), (-g[v]).max(0.0), hi - u[v])
        } else if at_lo {
            ((-g[v]).max(0.0), g[v].max(0.0), u[v] - lo)
        } else {
            (g[v].abs(), 0.0, 0.0)
        };
        k.stationarity = k.stationarity.max(residual);
        k.complementarity = k.complementarity.max((mu * gap).abs());
    }
    let scale = cost(p, &xs, u).max(1.0);
    k.stationarity /= scale;
    k.complementarity /= scale;
    (k, active)
}

/// How a converged solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The KKT residuals are below the tolerance.
    Solved,
    /// The iteration limit was reached first.
    MaxIterations,
    /// No step length down to 1e-12 decreased the cost enough.
    LineSearchFailed,
    /// A QP failed (its status).
    Qp(QpStatus),
}

impl Outcome {
    /// The name `asv solve` reports: `solved`, `max_iterations` (of the SQP),
    /// `line_search_failed`, or a QP's failure as `qp_` and its
    /// [`qp_status_name`] (`qp_max_iterations`, `qp_infeasible`,
    /// `qp_numerical_error`).
    pub fn name(&self) -> String {
        match self {
            Outcome::Solved => "solved".into(),
            Outcome::MaxIterations => "max_iterations".into(),
            Outcome::LineSearchFailed => "line_search_failed".into(),
            Outcome::Qp(QpStatus::Solved) => "solved".into(),
            Outcome::Qp(s) => format!("qp_{}", qp_status_name(*s)),
        }
    }
}

/// A QP status as `asv solve` and the C ABI name it: `solved`,
/// `max_iterations`, `infeasible`, `numerical_error`.
pub fn qp_status_name(s: QpStatus) -> String {
    match s {
        QpStatus::Solved => "solved",
        QpStatus::MaxIterations => "max_iterations",
        QpStatus::Infeasible => "infeasible",
        QpStatus::NumericalError => "numerical_error",
    }
    .to_string()
}

/// The converged solution.
#[derive(Clone, Debug)]
pub struct Converged {
    /// How it ended.
    pub outcome: Outcome,
    /// SQP iterations (QP solves).
    pub iterations: usize,
    /// `(N + 1) * 6` states (the inputs' RK4 trajectory).
    pub x: Vec<f64>,
    /// `N * NU` inputs.
    pub u: Vec<f64>,
}

/// Gauss-Newton SQP from the guess `u_guess` (clipped to the bounds) until the
/// KKT residuals are at most `tolerance` or `max_iterations` QPs were solved:
/// each iterate is the simulated trajectory of its inputs, each step the QP's
/// correction scaled by the first of 1, 1/2, 1/4, ... that passes an Armijo test
/// on the cost.
pub fn solve(
    s: &mut dyn OcpSolver,
    p: &Problem<'_>,
    u_guess: &[f64],
    tolerance: f64,
    max_iterations: usize,
) -> Converged {
    let mut u = p.clip(u_guess);
    let mut x = simulate(s, p, p.q0, &u);
    let mut outcome = Outcome::MaxIterations;
    let mut iterations = 0;
    for _ in 0..max_iterations {
        let (k, _) = kkt(s, p, &x, &u);
        if k.max() <= tolerance {
            outcome = Outcome::Solved;
            break;
        }
        s.set_guess(&x, &u);
        let g = s.gradient();
        s.set_guess(&x, &u);
        let (st, u_plan, _) = s.rti(p.q0);
        iterations += 1;
        if st != QpStatus::Solved {
            outcome = Outcome::Qp(st);
            break;
        }
        let du: Vec<f64> = u_plan.iter().zip(&u).map(|(a, b)| a - b).collect();
        let slope: f64 = g.iter().zip(&du).map(|(a, b)| a * b).sum();
        let j0 = cost(p, &x, &u);
        let mut alpha = 1.0;
        let accepted = loop {
            let trial = p.clip(&u.iter().zip(&du).map(|(a, d)| a + alpha * d).collect::<Vec<f64>>());
            let xt = simulate(s, p, p.q0, &trial);
            let jt = cost(p, &xt, &trial);
            // Armijo on the cost; a non-descent step (slope >= 0) only passes if the cost drops.
            if jt <= j0 + 1e-4 * alpha * slope.min(0.0) {
                break Some((trial, xt));
            }
            alpha *= 0.5;
            if alpha < 1e-12 {
                break None;
            }
        };
        match accepted {
            Some((ut, xt)) => {
                u = ut;
                x = xt;
            }
            None => {
                outcome = Outcome::LineSearchFailed;
                break;
            }
        }
    }
    Converged { outcome, iterations, x, u }
}

/// A generated solver: one [`Rti::iterate`], the model's RK4 step and the exact
/// gradient of its condensed QP.
impl<M: Model> OcpSolver for Rti<M> {
    fn rti(&mut self, q0: &[f64]) -> (QpStatus, Vec<f64>, Vec<f64>) {
        let r = self.iterate(q0);
        let status = match r.status {
            Status::Solved => QpStatus::Solved,
            Status::MaxIterations => QpStatus::MaxIterations,
            Status::Infeasible => QpStatus::Infeasible,
            _ => QpStatus::NumericalError,
        };
        (status, self.planned_inputs().to_vec(), self.planned_states().to_vec())
    }
    fn set_guess(&mut self, x: &[f64], u: &[f64]) {
        let m = self.model_mut();
        m.guess_x_mut().copy_from_slice(x);
        m.guess_u_mut().copy_from_slice(u);
    }
    fn gradient(&mut self) -> Vec<f64> {
        let m = self.model_mut();
        m.linearize();
        let (dx0, du) = (vec![0.0; M::NX], vec![0.0; M::NV]);
        m.rollout(&dx0, &du).expect_sized();
        let mut g = vec![0.0; M::NV];
        m.gradient(&du, &mut g).expect_sized();
        g
    }
    fn step(&mut self, q: &[f64], u: &[f64]) -> Vec<f64> {
        let mut next = vec![0.0; M::NX];
        // A wrong-length state or input leaves NaN, which the solve then reports.
        if self.model().rk4_step(q, u, &mut next).is_err() {
            next.fill(f64::NAN);
        }
        next
    }
}
