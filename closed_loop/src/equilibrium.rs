//! The feedforward thrust of the controller's full model along the path.
//!
//! For each control period `t_j = j dt` the reference input `u_j` is the
//! thrust that takes the controller's own model from the reference state at
//! `t_j` to the reference velocities at `t_{j+1}` in one step: the solution of
//! `rk4(x_ref(t_j), u)[u, v, r] = x_ref(t_{j+1})[u, v, r]` with the least
//! input cost `u' R u` (`R` the spec's input weights), by Gauss-Newton on the
//! model's step and its sensitivity (a minimum-norm Newton step per
//! iteration), then clipped to the input bounds. Everything the model has
//! enters: the typed hull terms, `[[vehicle.force]]` expressions, the runtime
//! parameters (current, wind, ...) and the residual. The pair `(x_ref(t_j),
//! u_j)` is then an equilibrium of the controller's discrete model, so a
//! tracking error measures what the model leaves out.
//!
//! **The residual's window.** A residual reads the past (eq. 17). Along the
//! path the feedforward gives it the past of a vessel that has followed the
//! path under this feedforward: the reference states and the feedforward
//! thrusts of the earlier periods, newest first, padded with the first sample
//! (as [`runtime::HistoryWindow`] pads). This is the equilibrium the
//! controller's full model would be in on the path; it is computed once before
//! the loop, so it does not follow what the measured window shows later
//! (weights learned online during the run do not change it either).

use crate::{Controller, Error};
use codegen::model::NX;
use sim::reference::Sinusoid;

/// Gauss-Newton iterations per point at most.
const ITERATIONS: usize = 12;

/// The feedforward of the controller's model for `count` periods from `t = 0`:
/// `count * NU` numbers, period after period. Needs
/// [`crate::PredictionModel::step_jac`] (an error names a controller that does not expose its model); the residual's window (if the spec has a
/// residual) is set with [`crate::PredictionModel::set_history`] while it runs.
pub fn model_feedforward(
    controller: &mut dyn Controller,
    spec: &codegen::Spec,
    path: &Sinusoid,
    count: usize,
) -> Result<Vec<f64>, Error> {
    // The first guess: the Table I form's inverse dynamics at the period's midpoint.
    let guess = crate::table_i_feedforward(spec, path, 0.5 * spec.dt);
    along(controller, spec, &|t| path.state(t), 0.0, count, guess)
}

/// [`model_feedforward`] of the course-based reference with the crab angle
/// `beta` held ([`Sinusoid::crabbed_state`]), for `count` periods from `t0`:
/// [`crate::run`] computes it at every step over the horizon, as `beta` is
/// estimated from the measurements as the loop runs. The residual's window
/// starts at `t0` (padded with the first sample there), so it holds the
/// reference's past within the horizon only.
pub(crate) fn course_model_feedforward(
    controller: &mut dyn Controller,
    spec: &codegen::Spec,
    path: &Sinusoid,
    beta: f64,
    t0: f64,
    count: usize,
) -> Result<Vec<f64>, Error> {
    let guess = crate::course_table_i_feedforward(spec, path, t0 + 0.5 * spec.dt, beta);
    along(controller, spec, &|t| path.crabbed_state(t, beta), t0, count, guess)
}

/// The equilibrium thrusts along the reference states `reference(t)` at
/// `t0 + j dt`, `j < count`, from the first guess `u`.
fn along(
    controller: &mut dyn Controller,
    spec: &codegen::Spec,
    reference: &dyn Fn(f64) -> [f64; 6],
    t0: f64,
    count: usize,
    mut u: Vec<f64>,
) -> Result<Vec<f64>, Error> {
    let (nu, dt) = (spec.nu(), spec.dt);
    let mut window = match learn::layout_of(spec) {
        Some(l) => Some(runtime::HistoryWindow::new(&l.features, l.history)?),
        None => None,
    };
    let model = controller.require_model()?;
    let r_inv: Vec<f64> = spec.weight_input.iter().map(|w| if *w > 0.0 { 1.0 / w } else { 1.0 }).collect();
    let (mut next, mut a, mut b) = (vec![0.0; NX], vec![0.0; NX * NX], vec![0.0; NX * nu]);
    let mut out = Vec::with_capacity(count * nu);
    for j in 0..count {
        let t = t0 + j as f64 * dt;
        let (x, target) = (reference(t), reference(t + dt));
        if let Some(w) = &mut window {
            if w.filled() == 0 {
                w.push(&x, &u);
            }
            model.set_history(w.as_slice())?;
        }
        for _ in 0..ITERATIONS {
            model.step_jac(&x, &u, &mut next, &mut a, &mut b)?;
            // Residual of the velocity rows and their sensitivity `S = B[3..6]`.
            let res: [f64; 3] = std::array::from_fn(|i| next[3 + i] - target[3 + i]);
            let s = |i: usize, k: usize| b[(3 + i) * nu + k];
            // Minimum-R-norm solution of the linearised rows: `S u' = S u - res`,
            // `u' = R^-1 S' (S R^-1 S')^-1 (S u - res)`.
            let mut m = [[0.0; 3]; 3];
            for (i, row) in m.iter_mut().enumerate() {
                for (l, e) in row.iter_mut().enumerate() {
                    *e = (0..nu).map(|k| s(i, k) * r_inv[k] * s(l, k)).sum();
                }
            }
            let rhs: [f64; 3] = std::array::from_fn(|i| (0..nu).map(|k| s(i, k) * u[k]).sum::<f64>() - res[i]);
            // Singular for an underactuated layout (a twin-propeller boat's thrust
            // cannot move its sway velocity): then the least-squares step, which
            // matches the rows the thrust reaches and leaves the others' residual.
            let Some(y) = solve3(m, rhs).or_else(|| least_squares3(m, rhs)) else {
                return Err(Error::Mismatch(format!(
                    "the model's thrust cannot move its velocities at t = {t} s (zero sensitivity)"
                )));
            };
            let mut change = 0.0f64;
            for k in 0..nu {
                let uk = r_inv[k] * (0..3).map(|i| s(i, k) * y[i]).sum::<f64>();
                change = change.max((uk - u[k]).abs());
                u[k] = uk;
            }
            if !u.iter().all(|v| v.is_finite()) {
                return Err(Error::Mismatch(format!("the feedforward of the model is not finite at t = {t} s")));
            }
            if change < 1e-12 {
                break;
            }
        }
        let clipped: Vec<f64> =
            u.iter().enumerate().map(|(k, v)| v.clamp(spec.input_lower[k], spec.input_upper[k])).collect();
        out.extend_from_slice(&clipped);
        if let Some(w) = &mut window {
            w.push(&x, &clipped);
        }
    }
    Ok(out)
}

/// Solves the symmetric positive semi-definite 3 x 3 system `m y = rhs` by
/// Gaussian elimination with partial pivoting; `None` when it is singular.
fn solve3(mut m: [[f64; 3]; 3], mut rhs: [f64; 3]) -> Option<[f64; 3]> {
    let scale = m.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    for c in 0..3 {
        let p = (c..3).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[p][c].abs() <= 1e-13 * scale {
            return None;
        }
        m.swap(c, p);
        rhs.swap(c, p);
        for r in c + 1..3 {
            let f = m[r][c] / m[c][c];
            for k in c..3 {
                m[r][k] -= f * m[c][k];
            }
            rhs[r] -= f * rhs[c];
        }
    }
    let mut y = [0.0; 3];
    for c in (0..3).rev() {
        y[c] = (rhs[c] - (c + 1..3).map(|k| m[c][k] * y[k]).sum::<f64>()) / m[c][c];
    }
    Some(y)
}

/// The minimum-norm least-squares solution of the symmetric 3 x 3 system
/// `m y = rhs` (`m^+ rhs`, singular values below `1e-12` of the largest
/// dropped); `None` when `m` is zero or not finite.
pub(crate) fn least_squares3(m: [[f64; 3]; 3], rhs: [f64; 3]) -> Option<[f64; 3]> {
    let a = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let largest = a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    if !(largest > 0.0 && largest.is_finite()) {
        return None;
    }
    let pinv = a.svd(true, true).pseudo_inverse(1e-12 * largest).ok()?;
    let y = pinv * nalgebra::Vector3::from(rhs);
    Some([y[0], y[1], y[2]])
}

#[cfg(test)]
mod tests {
    use super::{least_squares3, solve3};

    /// A rank-2 system with a consistent right-hand side is solved exactly,
    /// with no component along the null direction (the minimum norm).
    #[test]
    fn least_squares3_solves_rank_deficient_systems_with_the_least_norm() {
        // m = [[2, 1, 0], [1, 3, 0], [0, 0, 0]]: the third direction is the null space.
        let m = [[2.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 0.0]];
        let y = least_squares3(m, [3.0, 4.0, 0.0]).unwrap();
        // By hand: 2 a + b = 3, a + 3 b = 4 -> a = 1, b = 1; and 0 along the null space.
        for (got, want) in y.iter().zip([1.0, 1.0, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{y:?}");
        }
        // An inconsistent part of the right-hand side (outside the range) is dropped.
        let y = least_squares3(m, [3.0, 4.0, 7.0]).unwrap();
        assert!((y[0] - 1.0).abs() < 1e-12 && (y[1] - 1.0).abs() < 1e-12 && y[2].abs() < 1e-12, "{y:?}");
        assert!(least_squares3([[0.0; 3]; 3], [1.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn solve3_solves_and_refuses_singular_systems() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let y = [1.0, -2.0, 0.5];
        let rhs: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| m[i][k] * y[k]).sum());
        let got = solve3(m, rhs).unwrap();
        for i in 0..3 {
            assert!((got[i] - y[i]).abs() < 1e-14);
        }
        assert!(solve3([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0]], [1.0, 1.0, 1.0]).is_none());
    }
}
