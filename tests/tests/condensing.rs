//! The generated condensing against a naive second implementation that forms
//! the whole block-lower-triangular map `Gamma` and multiplies it out, on
//! random, inconsistent guesses (so the defects matter).

use crate::common;

use common::{random_state, rng};
use rand::Rng;

/// The naive condensed QP: H, g, G (dense, row-major) and the state-bound rows
/// `Gamma_k` rows / `E_k` rows / free response for every stage and component.
struct Naive {
    h: Vec<Vec<f64>>,
    g: Vec<f64>,
    g_x0: Vec<Vec<f64>>,
    /// Row i of the stacked states x_1..x_N: (dependence on du, on dx0, value at 0).
    rows: Vec<(Vec<f64>, Vec<f64>, f64)>,
    cost0: f64,
}

#[allow(clippy::too_many_arguments)]
fn naive(
    n: usize,
    nu: usize,
    a: &[[[f64; 6]; 6]],
    b: &[Vec<[f64; 6]>], // b[k][r] = column r of B_k
    defect: &[[f64; 6]],
    x: &[[f64; 6]],
    u: &[Vec<f64>],
    x_ref: &[[f64; 6]],
    u_ref: &[Vec<f64>],
    wq: &[f64; 6],
    wr: &[f64],
    wn: &[f64; 6],
    wrap: impl Fn(f64) -> f64,
) -> Naive {
    let nv = n * nu;
    // Gamma: rows 6k..6k+6 are stage k+1; E and c likewise.
    let mut gamma = vec![vec![0.0; nv]; 6 * n];
    let mut e = vec![vec![0.0; 6]; 6 * n];
    let mut c = vec![0.0; 6 * n];
    for k in 0..n {
        for i in 0..6 {
            // x_{k+1} = A_k x_k + B_k u_k + d_k, starting from dx_0 (E_0 = I, c_0 = 0).
            for v in 0..nv {
                let mut s = 0.0;
                if k > 0 {
                    for j in 0..6 {
                        s += a[k][i][j] * gamma[6 * (k - 1) + j][v];
                    }
                }
                if v / nu == k {
                    s += b[k][v % nu][i];
                }
                gamma[6 * k + i][v] = s;
            }
            for col in 0..6 {
                let mut s = 0.0;
                for j in 0..6 {
                    let prev = if k == 0 {
                        if j == col {
                            1.0
                        } else {
                            0.0
                        }
                    } else {
                        e[6 * (k - 1) + j][col]
                    };
                    s += a[k][i][j] * prev;
                }
                e[6 * k + i][col] = s;
            }
            let mut s = defect[k][i];
            if k > 0 {
                for j in 0..6 {
                    s += a[k][i][j] * c[6 * (k - 1) + j];
                }
            }
            c[6 * k + i] = s;
        }
    }
    // Weighted residuals and Qbar.
    let mut q = vec![0.0; 6 * n];
    let mut res = vec![0.0; 6 * n];
    let mut cost0 = 0.0;
    for k in 0..n {
        for i in 0..6 {
            let w = if k == n - 1 { wn[i] } else { wq[i] };
            // Linearised at the guess: the heading difference is wrapped there.
            let mut d = x[k + 1][i] - x_ref[k + 1][i];
            if i == 2 {
                d = wrap(d);
            }
            d += c[6 * k + i];
            q[6 * k + i] = w;
            res[6 * k + i] = d;
            cost0 += w * d * d;
        }
    }
    for i in 0..6 {
        let mut d = x[0][i] - x_ref[0][i];
        if i == 2 {
            d = wrap(d);
        }
        cost0 += wq[i] * d * d;
    }
    let mut h = vec![vec![0.0; nv]; nv];
    let mut g = vec![0.0; nv];
    let mut g_x0 = vec![vec![0.0; 6]; nv];
    for v in 0..nv {
        for w in 0..nv {
            let mut s = 0.0;
            for r in 0..6 * n {
                s += gamma[r][v] * q[r] * gamma[r][w];
            }
            h[v][w] = 2.0 * s + if v == w { 2.0 * wr[v % nu] } else { 0.0 };
        }
        let (k, r) = (v / nu, v % nu);
        let sigma = u[k][r] - u_ref[k][r];
        cost0 += wr[r] * sigma * sigma;
        let mut s = 0.0;
        for row in 0..6 * n {
            s += gamma[row][v] * q[row] * res[row];
        }
        g[v] = 2.0 * (s + wr[r] * sigma);
        for col in 0..6 {
            let mut s = 0.0;
            for row in 0..6 * n {
                s += gamma[row][v] * q[row] * e[row][col];
            }
            g_x0[v][col] = 2.0 * s;
        }
    }
    let rows = (0..6 * n).map(|r| (gamma[r].clone(), e[r].clone(), x[r / 6 + 1][r % 6] + c[r])).collect();
    Naive { h, g, g_x0, rows, cost0 }
}

fn max_rel(a: f64, b: f64, worst: &mut f64) {
    *worst = worst.max((a - b).abs() / (1.0 + b.abs()));
}

/// One condensing test for a generated crate: `$linearize` calls its
/// `ocp::linearize` (with whatever residual arguments it takes), `$rows`
/// checks its state-bound rows, if it has any.
macro_rules! condensing_case {
    ($name:ident, $g:ident, $seed:expr, $linearize:expr, $rows:expr) => {
        #[test]
        fn $name() {
            use $g as g;
            let mut r = rng($seed);
            for trial in 0..5 {
                let mut lin = Box::new(g::ocp::Linearization::ZERO);
                let mut x_ref = [[0.0; 6]; g::N + 1];
                let mut u_ref = [[0.0; g::NU]; g::N];
                for k in 0..=g::N {
                    lin.x[k] = random_state(&mut r);
                    x_ref[k] = random_state(&mut r);
                }
                for k in 0..g::N {
                    for i in 0..g::NU {
                        lin.u[k][i] = r.random_range(-5.0..5.0);
                        u_ref[k][i] = r.random_range(-2.0..2.0);
                    }
                }
                let p = [0.1; g::NP];
                ($linearize)(&mut *lin, &p);
                let mut qp = Box::new(g::ocp::CondensedQp::ZERO);
                g::ocp::condense(&lin, &x_ref, &u_ref, &mut qp);

                let b: Vec<Vec<[f64; 6]>> = (0..g::N)
                    .map(|k| (0..g::NU).map(|col| std::array::from_fn(|i| lin.b[k][i][col])).collect())
                    .collect();
                let u: Vec<Vec<f64>> = lin.u.iter().map(|x| x.to_vec()).collect();
                let ur: Vec<Vec<f64>> = u_ref.iter().map(|x| x.to_vec()).collect();
                let naive = naive(
                    g::N,
                    g::NU,
                    &lin.a,
                    &b,
                    &lin.defect,
                    &lin.x,
                    &u,
                    &x_ref,
                    &ur,
                    &g::WEIGHT_STATE,
                    &g::WEIGHT_INPUT,
                    &g::WEIGHT_TERMINAL,
                    g::ocp::wrap_angle,
                );
                let mut worst = 0.0;
                for v in 0..g::ocp::NV {
                    for w in 0..g::ocp::NV {
                        max_rel(qp.h[v][w], naive.h[v][w], &mut worst);
                    }
                    max_rel(qp.g[v], naive.g[v], &mut worst);
                    for col in 0..6 {
                        max_rel(qp.g_x0[v][col], naive.g_x0[v][col], &mut worst);
                    }
                    max_rel(qp.lower[v], g::INPUT_LOWER[v % g::NU] - lin.u[v / g::NU][v % g::NU], &mut worst);
                }
                max_rel(qp.cost0, naive.cost0, &mut worst);
                // H is exactly symmetric.
                for v in 0..g::ocp::NV {
                    for w in 0..v {
                        assert_eq!(qp.h[v][w], qp.h[w][v]);
                    }
                }
                // The linear rollout is the naive Gamma du + E dx0 + c.
                let du: [f64; g::ocp::NV] = std::array::from_fn(|_| r.random_range(-1.0..1.0));
                let dx0: [f64; 6] = std::array::from_fn(|_| r.random_range(-0.3..0.3));
                let mut xs = [[0.0; 6]; g::N + 1];
                g::ocp::rollout(&lin, &dx0, &du, &mut xs);
                for (row, (gam, e, off)) in naive.rows.iter().enumerate() {
                    let mut v = *off;
                    for (gi, d) in gam.iter().zip(&du) {
                        v += gi * d;
                    }
                    for (ei, d) in e.iter().zip(&dx0) {
                        v += ei * d;
                    }
                    max_rel(xs[row / 6 + 1][row % 6], v, &mut worst);
                }
                ($rows)(&*qp, &naive, &du, &dx0, &mut worst);
                eprintln!("{} trial {trial}: worst relative difference {worst:e}", stringify!($g));
                assert!(worst < 1e-10, "condensing differs from the naive implementation by {worst:e}");
            }
        }
    };
}

#[test]
fn wrap_angle_maps_to_the_half_open_interval() {
    use std::f64::consts::PI;
    let w = asv::ocp::wrap_angle;
    assert_eq!(w(PI), PI);
    assert_eq!(w(-PI), PI);
    assert_eq!(w(3.0 * PI), PI);
    assert!((w(2.0 * PI + 0.5) - 0.5).abs() < 1e-15);
    assert!((w(-PI - 0.25) - (PI - 0.25)).abs() < 1e-14);
    for i in -1000..1000 {
        let a = i as f64 * 0.0137;
        let v = w(a);
        assert!(v > -PI && v <= PI, "{a} -> {v}");
        let k = ((a - v) / (2.0 * PI)).round();
        assert!((a - v - 2.0 * PI * k).abs() < 1e-12);
    }
}

condensing_case!(
    nominal_matches_naive_condensing,
    asv_nominal,
    11,
    |lin: &mut asv_nominal::ocp::Linearization, p: &[f64; 0]| asv_nominal::ocp::linearize(lin, p),
    |_: &asv_nominal::ocp::CondensedQp, _: &Naive, _: &[f64; asv_nominal::ocp::NV], _: &[f64; 6], _: &mut f64| {}
);

fn coupled_residual() -> (Box<asv_coupled::ResidualWeights>, asv_coupled::History) {
    let mut r = rng(12);
    let mlp = common::Mlp::random(
        &mut r,
        vec![3, 5, 8],
        asv_coupled::RESIDUAL_HISTORY,
        &asv_coupled::RESIDUAL_HIDDEN,
        vec![4, 5],
    );
    let mut w = Box::new(asv_coupled::ResidualWeights::ZERO);
    w.copy_from_flat(&mlp.flat).unwrap();
    (w, std::array::from_fn(|k| std::array::from_fn(|j| mlp.history[k][j])))
}

// The coupled spec: residual, parameters, and soft state bounds on u, v, r.
condensing_case!(
    coupled_matches_naive_condensing,
    asv_coupled,
    13,
    |lin: &mut asv_coupled::ocp::Linearization, p: &[f64; 4]| {
        let (w, h) = coupled_residual();
        asv_coupled::ocp::linearize(lin, p, &w, &h)
    },
    |qp: &asv_coupled::ocp::CondensedQp,
     naive: &Naive,
     _: &[f64; asv_coupled::ocp::NV],
     _: &[f64; 6],
     worst: &mut f64| {
        use asv_coupled::ocp::{NSB, NSB_STAGE, STATE_BOUND_INDEX};
        assert_eq!(STATE_BOUND_INDEX, [3, 4, 5]);
        for row in 0..NSB {
            let (stage, comp) = (row / NSB_STAGE + 1, STATE_BOUND_INDEX[row % NSB_STAGE]);
            let (gam, e, off) = &naive.rows[6 * (stage - 1) + comp];
            for v in 0..asv_coupled::ocp::NV {
                max_rel(qp.state_rows[row][v], gam[v], worst);
            }
            for c in 0..6 {
                max_rel(qp.state_rows_x0[row][c], e[c], worst);
            }
            max_rel(qp.state_offset[row], *off, worst);
            assert_eq!(qp.state_upper[row], asv_coupled::STATE_UPPER[comp]);
        }
    }
);
