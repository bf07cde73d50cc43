//! The feedforward thrust of a model along a reference trajectory.
//!
//! For each period `j` the reference input `u_j` is the thrust that takes the
//! model from the reference state `x_ref[j]` to the reference velocities of
//! `x_ref[j + 1]` in one step: the solution of `rk4(x_ref[j], u)[u, v, r] =
//! x_ref[j + 1][u, v, r]` with the least input cost `u' R u`, by Gauss-Newton
//! on the model's step and its sensitivity, then clipped to the input bounds.
//! Everything the model has enters (force terms, runtime parameters, the
//! residual). The pair `(x_ref[j], u_j)` is then an equilibrium of the model's
//! discrete step, which is what the MPC's `u_ref` should be: tracking errors
//! then measure what the model leaves out, not a feedforward it lacks.
//!
//! This is the runtime's copy of `closed_loop::model_feedforward` (the runtime
//! depends on no other crate of ours), for callers that have a reference
//! trajectory rather than the experiments' path: the C ABI's
//! `<name>_feedforward`. One difference is deliberate: each Gauss-Newton step
//! uses the pseudo-inverse of `S R^-1 S'` (`S` the velocity rows of the input
//! sensitivity), so a vessel with fewer than three independent thrust
//! directions (a twin-propeller catamaran: surge and yaw only) gets the
//! least-squares thrust, closest to the reference velocities with the least
//! cost, where the full-rank form would call the system singular. With three
//! or more independent directions the two agree (the pseudo-inverse is the
//! inverse); `tests/tests/c_abi_feedforward.rs` checks them against each other.
//!
//! **The residual's window.** A residual reads the past. Along the trajectory
//! it sees the past of a vessel that followed it under this feedforward:
//! the reference states and feedforward thrusts of the earlier periods,
//! newest first, padded with `(x_ref[0], 0)` (as [`crate::Mpc`] pads with the
//! first measurement and idle thrusters). The model's own window is restored
//! afterwards.

use crate::{HistoryWindow, InputError, Model};

/// Gauss-Newton iterations per period at most.
const ITERATIONS: usize = 12;

/// Why a feedforward could not be computed.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum FeedforwardError {
    /// A length or a non-finite number in the arguments.
    #[error(transparent)]
    Input(#[from] InputError),
    /// No thrust moves the model's velocities at this period.
    #[error("the model's thrust cannot move its velocities at period {period} (zero sensitivity)")]
    NoAuthority {
        /// The period.
        period: usize,
    },
    /// The iteration left the finite numbers (a model that diverges here).
    #[error("the feedforward is not finite at period {period}")]
    NonFinite {
        /// The period.
        period: usize,
    },
}

/// The feedforward of `model` for the states `x_ref` (`(count + 1) * NX`
/// numbers, `count >= 1`) into `u_ref` (`count * NU` numbers), with the input
/// weights `input_weights` (`NU` numbers; a weight that is not positive counts
/// as 1). Nothing is written on an error.
pub fn model_feedforward<M: Model>(
    model: &mut M,
    input_weights: &[f64],
    x_ref: &[f64],
    u_ref: &mut [f64],
) -> Result<(), FeedforwardError> {
    let (nx, nu) = (M::NX, M::NU);
    if x_ref.len() < 2 * nx || x_ref.len() % nx != 0 {
        let expected = (x_ref.len() / nx).max(2) * nx;
        return Err(
            InputError::Length { what: "x_ref (whole states, at least two)", expected, found: x_ref.len() }.into()
        );
    }
    let count = x_ref.len() / nx - 1;
    if u_ref.len() != count * nu {
        return Err(InputError::Length { what: "u_ref", expected: count * nu, found: u_ref.len() }.into());
    }
    if input_weights.len() != nu {
        return Err(InputError::Length { what: "input weights", expected: nu, found: input_weights.len() }.into());
    }
    let bad =
        |what, v: &[f64]| v.iter().position(|x| !x.is_finite()).map(|index| InputError::NonFinite { what, index });
    if let Some(e) = bad("x_ref", x_ref).or_else(|| bad("input weights", input_weights)) {
        return Err(e.into());
    }
    let saved = model.history_mut().to_vec();
    let mut window = (M::HISTORY_LEN > 0).then(HistoryWindow::for_model::<M>);
    let mut out = vec![0.0; count * nu];
    let result = solve(model, input_weights, x_ref, &mut out, &mut window);
    model.history_mut().copy_from_slice(&saved);
    result?;
    u_ref.copy_from_slice(&out);
    Ok(())
}

/// The periods one after the other, warm-starting each from the last.
fn solve<M: Model>(
    model: &mut M,
    input_weights: &[f64],
    x_ref: &[f64],
    out: &mut [f64],
    window: &mut Option<HistoryWindow>,
) -> Result<(), FeedforwardError> {
    let (nx, nu) = (M::NX, M::NU);
    let r_inv: Vec<f64> = input_weights.iter().map(|w| if *w > 0.0 { 1.0 / w } else { 1.0 }).collect();
    let (mut next, mut a, mut b) = (vec![0.0; nx], vec![0.0; nx * nx], vec![0.0; nx * nu]);
    let mut u = vec![0.0; nu];
    let idle = vec![0.0; nu];
    for (j, u_out) in out.chunks_exact_mut(nu).enumerate() {
        let (x, target) = (&x_ref[j * nx..(j + 1) * nx], &x_ref[(j + 1) * nx..(j + 2) * nx]);
        if let Some(w) = window.as_mut() {
            if w.filled() == 0 {
                w.push(x, &idle);
            }
            model.history_mut().copy_from_slice(w.as_slice());
        }
        for _ in 0..ITERATIONS {
            model.rk4_step_jac(x, &u, &mut next, &mut a, &mut b)?;
            // The velocity rows' residual and their sensitivity `S = B[3..6]`.
            let res: [f64; 3] = std::array::from_fn(|i| next[3 + i] - target[3 + i]);
            let s = |i: usize, k: usize| b[(3 + i) * nu + k];
            // The least-R-norm least-squares solution of the linearised rows
            // `S u' = S u - res`: `u' = R^-1 S' (S R^-1 S')^+ (S u - res)`.
            let mut m = [[0.0; 3]; 3];
            for (i, row) in m.iter_mut().enumerate() {
                for (l, e) in row.iter_mut().enumerate() {
                    *e = (0..nu).map(|k| s(i, k) * r_inv[k] * s(l, k)).sum();
                }
            }
            let rhs: [f64; 3] = std::array::from_fn(|i| (0..nu).map(|k| s(i, k) * u[k]).sum::<f64>() - res[i]);
            let y = pinv3_apply(m, rhs).ok_or(FeedforwardError::NoAuthority { period: j })?;
            let mut change = 0.0f64;
            for k in 0..nu {
                let uk = r_inv[k] * (0..3).map(|i| s(i, k) * y[i]).sum::<f64>();
                change = change.max((uk - u[k]).abs());
                u[k] = uk;
            }
            if !u.iter().all(|v| v.is_finite()) {
                return Err(FeedforwardError::NonFinite { period: j });
            }
            if change < 1e-12 {
                break;
            }
        }
        for (k, v) in u_out.iter_mut().enumerate() {
            *v = u[k].clamp(M::input_lower()[k], M::input_upper()[k]);
        }
        if let Some(w) = window.as_mut() {
            w.push(x, u_out);
        }
    }
    Ok(())
}

/// `m^+ rhs` for a symmetric positive semi-definite 3 x 3 `m`: its
/// eigen-decomposition (cyclic Jacobi), with eigenvalues below `1e-10` times
/// the largest taken as zero. `None` when `m` is zero or not finite.
pub fn pinv3_apply(mut m: [[f64; 3]; 3], rhs: [f64; 3]) -> Option<[f64; 3]> {
    let scale = m.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..64 {
        let off = m[0][1].abs() + m[0][2].abs() + m[1][2].abs();
        if off <= 1e-18 * scale {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if m[p][q] == 0.0 {
                continue;
            }
            // The rotation that zeroes m[p][q] (Golub and Van Loan, sym. Schur 2x2).
            let theta = (m[q][q] - m[p][p]) / (2.0 * m[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let sn = t * c;
            for row in m.iter_mut() {
                let (mkp, mkq) = (row[p], row[q]);
                row[p] = c * mkp - sn * mkq;
                row[q] = sn * mkp + c * mkq;
            }
            let (mp, mq) = (m[p], m[q]);
            m[p] = std::array::from_fn(|k| c * mp[k] - sn * mq[k]);
            m[q] = std::array::from_fn(|k| sn * mp[k] + c * mq[k]);
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - sn * vq;
                row[q] = sn * vp + c * vq;
            }
        }
    }
    let largest = (0..3).map(|i| m[i][i]).fold(0.0f64, f64::max);
    // Not positive, or NaN.
    if largest.is_nan() || largest <= 0.0 {
        return None;
    }
    let mut y = [0.0; 3];
    for e in 0..3 {
        let lambda = m[e][e];
        if lambda <= 1e-10 * largest {
            continue;
        }
        // Column e of v is the eigenvector.
        let along = (0..3).map(|i| v[i][e] * rhs[i]).sum::<f64>() / lambda;
        for (i, yi) in y.iter_mut().enumerate() {
            *yi += v[i][e] * along;
        }
    }
    Some(y)
}

#[cfg(test)]
mod tests {
    use super::pinv3_apply;

    fn mul(m: &[[f64; 3]; 3], y: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| (0..3).map(|k| m[i][k] * y[k]).sum())
    }

    #[test]
    fn the_pseudo_inverse_inverts_a_regular_matrix() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let y = [1.0, -2.0, 0.5];
        let got = pinv3_apply(m, mul(&m, &y)).unwrap();
        for i in 0..3 {
            assert!((got[i] - y[i]).abs() < 1e-13, "{got:?}");
        }
    }

    #[test]
    fn the_pseudo_inverse_of_a_rank_two_matrix_is_the_least_squares_minimum_norm_solution() {
        // m = a a' + b b' with a, b spanning a plane; its null direction is a x b.
        let (a, b) = ([1.0, 0.2, 0.6], [0.3, -1.0, 0.1]);
        let m: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|k| a[i] * a[k] + b[i] * b[k]));
        let n = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
        let in_plane = [0.7, -0.4, 1.3];
        let y0 = pinv3_apply(m, mul(&m, &in_plane)).unwrap();
        // The solution has no part along the null direction, and m y0 = m in_plane.
        let along: f64 = (0..3).map(|i| y0[i] * n[i]).sum();
        assert!(along.abs() < 1e-12, "{along}");
        let (r0, r1) = (mul(&m, &y0), mul(&m, &in_plane));
        for i in 0..3 {
            assert!((r0[i] - r1[i]).abs() < 1e-12);
        }
        // A right-hand side along the null direction is answered with zero.
        let z = pinv3_apply(m, n).unwrap();
        assert!(z.iter().all(|v| v.abs() < 1e-12), "{z:?}");
        assert!(pinv3_apply([[0.0; 3]; 3], [1.0, 0.0, 0.0]).is_none());
    }
}
