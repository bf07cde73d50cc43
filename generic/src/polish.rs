//! Polishing an interior-point solution of the box-constrained condensed QP on
//! its active set (as OSQP does), the one routine the generic solver and the
//! tests' Clarabel oracle use. Interior-point solutions of degenerate QPs (a
//! bound weakly active) are accurate only to about the square root of the gap;
//! this is the standard repair, and it shares nothing with the runtime's Riccati
//! active-set method it is compared with.

use nalgebra::{DMatrix, DVector};
use runtime::CondensedQp;

/// Bounds a solution comes within this distance of are held. Clarabel at a
/// 1e-11 tolerance leaves a weakly active bound up to about 1e-6 away (the tests'
/// QPs show it), so a tighter threshold frees that bound and the polished point
/// leaves the box; a bound held wrongly fails the multiplier-sign test of
/// [`Polished::kkt`], and the generic solver then keeps the unpolished point.
pub const HOLD_WITHIN: f64 = 1e-5;

/// A polished point.
#[derive(Clone, Debug)]
pub struct Polished {
    /// The input corrections: held bounds exact, the free part from the reduced KKT system.
    pub du: Vec<f64>,
    /// Whether it satisfies the QP's KKT conditions: inside the box (to 1e-12),
    /// and the gradient pointing outward on every held bound (to 1e-9).
    pub kkt: bool,
}

/// Polishes `du`, a solution of the input-bounded QP `qp` (dense Hessian, no state
/// rows) for the initial-state deviation `dx0`: bounds within [`HOLD_WITHIN`] are
/// held, the free inputs solve the reduced KKT system by a dense Cholesky
/// factorisation. `None` when that system is not positive definite.
pub fn polish(qp: &CondensedQp<'_>, dx0: &[f64], du: &[f64]) -> Option<Polished> {
    let (nv, nx) = (du.len(), dx0.len());
    let mut grad0 = DVector::from_row_slice(qp.g);
    for v in 0..nv {
        for c in 0..nx {
            grad0[v] += qp.g_x0[v * nx + c] * dx0[c];
        }
    }
    let h = DMatrix::from_row_slice(nv, nv, qp.h);
    let held: Vec<i8> = (0..nv)
        .map(|i| {
            if (du[i] - qp.upper[i]).abs() < HOLD_WITHIN {
                1
            } else if (du[i] - qp.lower[i]).abs() < HOLD_WITHIN {
                -1
            } else {
                0
            }
        })
        .collect();
    let free: Vec<usize> = (0..nv).filter(|&i| held[i] == 0).collect();
    let mut x = DVector::from_row_slice(du);
    for i in 0..nv {
        match held[i] {
            1 => x[i] = qp.upper[i],
            -1 => x[i] = qp.lower[i],
            _ => {}
        }
    }
    if !free.is_empty() {
        let m = free.len();
        let mut a = DMatrix::<f64>::zeros(m, m);
        let mut rhs = DVector::<f64>::zeros(m);
        for (r, &i) in free.iter().enumerate() {
            let mut b = -grad0[i];
            for j in 0..nv {
                if held[j] != 0 {
                    b -= h[(i, j)] * x[j];
                }
            }
            rhs[r] = b;
            for (c, &j) in free.iter().enumerate() {
                a[(r, c)] = h[(i, j)];
            }
        }
        let chol = a.cholesky()?;
        let sol = chol.solve(&rhs);
        for (r, &i) in free.iter().enumerate() {
            x[i] = sol[r];
        }
    }
    let grad = &h * &x + &grad0;
    let kkt = (0..nv).all(|i| match held[i] {
        0 => x[i] >= qp.lower[i] - 1e-12 && x[i] <= qp.upper[i] + 1e-12,
        1 => grad[i] <= 1e-9,
        _ => grad[i] >= -1e-9,
    });
    Some(Polished { du: x.as_slice().to_vec(), kkt })
}
