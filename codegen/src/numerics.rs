//! The small numerics of the model side, written once: the 3x3 inverse and the
//! dense Cholesky factorisation and solve that the validator, the model graph,
//! the feedforward and the diagnosis's fits use.
//!
//! The truth simulator keeps its own (`sim::vessel::inverse3`), on purpose: it
//! shares no code with what it checks. The controller side (the runtime) cannot
//! depend on this crate; its one small routine of this kind is
//! `runtime::wrap_angle`.

/// Inverse of a symmetric positive-definite 3x3 matrix by cofactors, for a
/// matrix the validator has accepted (no check; see [`try_inverse3`]). A
/// diagonal matrix gets exact reciprocals, which keeps the common case free of
/// rounding in the off-diagonal zeros.
pub fn inverse3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let diagonal = (0..3).all(|i| (0..3).all(|j| i == j || m[i][j] == 0.0));
    if diagonal {
        let mut inv = [[0.0; 3]; 3];
        for i in 0..3 {
            inv[i][i] = 1.0 / m[i][i];
        }
        return inv;
    }
    let det = det3(m);
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inv[i][j] = cofactor3(m, j, i) / det;
        }
    }
    inv
}

/// [`inverse3`], or `None` when the determinant is not positive and finite (a
/// singular matrix, or one no positive-definite matrix can be) or the inverse
/// overflows.
pub fn try_inverse3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = det3(m);
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let inv = inverse3(m);
    inv.iter().flatten().all(|v| v.is_finite()).then_some(inv)
}

fn cofactor3(m: &[[f64; 3]; 3], i: usize, j: usize) -> f64 {
    let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
    let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
    m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]
}

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * cofactor3(m, 0, 0) + m[0][1] * cofactor3(m, 0, 1) + m[0][2] * cofactor3(m, 0, 2)
}

/// The lower Cholesky factor `L` (`a = L L'`) of the symmetric `n x n` matrix
/// `a` (its lower triangle is read), or `None` if a pivot is not positive and finite.
pub fn cholesky(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if !(s > 0.0) || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

/// Solves `L L' x = b` for a factor from [`cholesky`].
pub fn cholesky_substitute(l: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = (b[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>()) / l[i][i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (y[i] - (i + 1..n).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
    }
    x
}

/// Solves the symmetric positive-definite system `a x = b` by Cholesky; `None` if it is not.
pub fn cholesky_solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    Some(cholesky_substitute(&cholesky(a)?, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (no dependency), uniform in [-1, 1).
    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// A random SPD matrix `G G' + n I`.
    fn spd(n: usize, state: &mut u64) -> Vec<Vec<f64>> {
        let g: Vec<Vec<f64>> = (0..n).map(|_| (0..n).map(|_| lcg(state)).collect()).collect();
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| (0..n).map(|k| g[i][k] * g[j][k]).sum::<f64>() + if i == j { n as f64 } else { 0.0 })
                    .collect()
            })
            .collect()
    }

    /// Naive Gaussian elimination with partial pivoting, the reference.
    fn gauss(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut m: Vec<Vec<f64>> = (0..n).map(|i| a[i].iter().copied().chain([b[i]]).collect()).collect();
        for k in 0..n {
            let p = (k..n).max_by(|&i, &j| m[i][k].abs().total_cmp(&m[j][k].abs())).unwrap();
            m.swap(k, p);
            for i in k + 1..n {
                let f = m[i][k] / m[k][k];
                for j in k..=n {
                    m[i][j] -= f * m[k][j];
                }
            }
        }
        let mut x = vec![0.0; n];
        for k in (0..n).rev() {
            x[k] = (m[k][n] - (k + 1..n).map(|j| m[k][j] * x[j]).sum::<f64>()) / m[k][k];
        }
        x
    }

    #[test]
    fn cholesky_solve_agrees_with_gaussian_elimination() {
        let mut state = 3;
        for trial in 0..200 {
            let n = 1 + trial % 9;
            let a = spd(n, &mut state);
            let b: Vec<f64> = (0..n).map(|_| lcg(&mut state)).collect();
            let x = cholesky_solve(&a, &b).unwrap();
            let r = gauss(&a, &b);
            for i in 0..n {
                assert!((x[i] - r[i]).abs() < 1e-12 * (1.0 + r[i].abs()), "trial {trial}: {x:?} vs {r:?}");
            }
            let l = cholesky(&a).unwrap();
            for i in 0..n {
                for j in 0..n {
                    let p: f64 = (0..n).map(|k| l[i][k] * l[j][k]).sum();
                    assert!((p - a[i][j]).abs() < 1e-12 * n as f64, "L L' = A");
                }
            }
        }
    }

    #[test]
    fn cholesky_rejects_what_is_not_positive_definite() {
        assert!(cholesky(&[vec![1.0, 2.0], vec![2.0, 1.0]]).is_none());
        assert!(cholesky(&[vec![0.0]]).is_none());
        assert!(cholesky(&[vec![f64::NAN]]).is_none());
        assert!(cholesky(&[vec![f64::INFINITY]]).is_none());
        assert!(cholesky_solve(&[vec![-1.0]], &[1.0]).is_none());
    }

    #[test]
    fn inverse3_agrees_with_gaussian_elimination() {
        let mut state = 11;
        for trial in 0..300 {
            let a = spd(3, &mut state);
            let mut m = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    // Every third trial diagonal: the exact-reciprocal path.
                    m[i][j] = if trial % 3 == 0 && i != j { 0.0 } else { a[i][j] };
                }
            }
            let inv = try_inverse3(&m).unwrap();
            assert_eq!(inv, inverse3(&m));
            let rows: Vec<Vec<f64>> = m.iter().map(|r| r.to_vec()).collect();
            for j in 0..3 {
                let e: Vec<f64> = (0..3).map(|i| if i == j { 1.0 } else { 0.0 }).collect();
                let col = gauss(&rows, &e);
                for i in 0..3 {
                    assert!((inv[i][j] - col[i]).abs() < 1e-13, "trial {trial}");
                }
            }
        }
        assert!(try_inverse3(&[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_none());
        assert!(try_inverse3(&[[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).is_none());
    }
}
