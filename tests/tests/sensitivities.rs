//! The generated crates against independent truths, at 1000 random points each:
//!
//! - values of the dynamics and the RK4 step against the hand-written reference
//!   model of `common` (eq. 5 written directly from the paper);
//! - the exact sensitivities `A = dq+/dq`, `B = dq+/df` against forward-mode AD
//!   (num-dual) of that reference, and against central finite differences of
//!   the generated step itself.
//!
//! Errors are `|a - b| / (1 + |b|)` per entry (see `common::rel`).

use crate::common;

use common::{random_input, random_state, rel, rng, Mlp, Vessel};
use rand::rngs::StdRng;
use rand::Rng;

const POINTS: usize = 1000;

/// Largest errors seen, for the report and the assertions.
#[derive(Default, Debug)]
struct Worst {
    dynamics: f64,
    dynamics_jac_ad: f64,
    step: f64,
    step_jac_ad: f64,
    step_jac_fd: f64,
}

/// Adapters from a generated crate's fixed-size API to one the checks can share.
struct Generated<'a, const NU: usize, const NP: usize> {
    dynamics: &'a dyn Fn(&[f64; 6], &[f64; NU], &[f64; NP]) -> [f64; 6],
    dynamics_jac: &'a dyn Fn(&[f64; 6], &[f64; NU], &[f64; NP]) -> ([f64; 6], [[f64; 6]; 6], [[f64; NU]; 6]),
    step: &'a dyn Fn(&[f64; 6], &[f64; NU], &[f64; NP]) -> [f64; 6],
    step_jac: &'a dyn Fn(&[f64; 6], &[f64; NU], &[f64; NP]) -> ([f64; 6], [[f64; 6]; 6], [[f64; NU]; 6]),
}

fn max_err_jac<const NU: usize>(a: &[[f64; 6]; 6], b: &[[f64; NU]; 6], reference: &[Vec<f64>]) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..6 {
        for j in 0..6 {
            worst = worst.max(rel(a[i][j], reference[i][j]));
        }
        for k in 0..NU {
            worst = worst.max(rel(b[i][k], reference[i][6 + k]));
        }
    }
    worst
}

fn check<const NU: usize, const NP: usize>(
    name: &str,
    vessel: &Vessel,
    mlp: Option<&Mlp>,
    gen: Generated<NU, NP>,
    rng: &mut StdRng,
    params: impl Fn(&mut StdRng) -> [f64; NP],
) -> Worst {
    let mut w = Worst::default();
    for _ in 0..POINTS {
        let q = random_state(rng);
        let f: [f64; NU] = random_input(rng);
        let p = params(rng);

        // Continuous dynamics and their Jacobians.
        let qdot = (gen.dynamics)(&q, &f, &p);
        let reference = vessel.dynamics(&q, &f, &p, mlp);
        let (qdot2, jq, jf) = (gen.dynamics_jac)(&q, &f, &p);
        let (_, jac_ad) = vessel.jacobian(&q, &f, &p, mlp, false);
        for i in 0..6 {
            w.dynamics = w.dynamics.max(rel(qdot[i], reference[i])).max(rel(qdot2[i], reference[i]));
        }
        w.dynamics_jac_ad = w.dynamics_jac_ad.max(max_err_jac(&jq, &jf, &jac_ad));

        // One RK4 step and its sensitivities.
        let next = (gen.step)(&q, &f, &p);
        let reference = vessel.rk4(&q, &f, &p, mlp);
        let (next2, a, b) = (gen.step_jac)(&q, &f, &p);
        for i in 0..6 {
            w.step = w.step.max(rel(next[i], reference[i])).max(rel(next2[i], reference[i]));
        }
        let (_, step_ad) = vessel.jacobian(&q, &f, &p, mlp, true);
        w.step_jac_ad = w.step_jac_ad.max(max_err_jac(&a, &b, &step_ad));

        // Central differences of the generated step.
        let mut fd = vec![vec![0.0; 6 + NU]; 6];
        for j in 0..6 + NU {
            let x = if j < 6 { q[j] } else { f[j - 6] };
            let h = 1e-6 * (1.0 + x.abs());
            let (mut qp, mut qm, mut fp, mut fm) = (q, q, f, f);
            if j < 6 {
                qp[j] += h;
                qm[j] -= h;
            } else {
                fp[j - 6] += h;
                fm[j - 6] -= h;
            }
            let (plus, minus) = ((gen.step)(&qp, &fp, &p), (gen.step)(&qm, &fm, &p));
            for i in 0..6 {
                fd[i][j] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
        w.step_jac_fd = w.step_jac_fd.max(max_err_jac(&a, &b, &fd));
    }
    eprintln!("{name}: worst errors over {POINTS} points: {w:?}");
    assert!(w.dynamics < 1e-12, "{name}: dynamics differ from the reference: {w:?}");
    assert!(w.step < 1e-12, "{name}: RK4 step differs from the reference: {w:?}");
    assert!(w.dynamics_jac_ad < 1e-10, "{name}: dynamics Jacobians differ from forward AD: {w:?}");
    assert!(w.step_jac_ad < 1e-10, "{name}: RK4 sensitivities differ from forward AD: {w:?}");
    assert!(w.step_jac_fd < 1e-6, "{name}: RK4 sensitivities differ from finite differences: {w:?}");
    w
}

/// The adapter for a generated crate with a residual: the same calls with the
/// weights and history passed through.
macro_rules! with_residual {
    ($g:ident, $w:expr, $h:expr) => {{
        let (w, h) = ($w, $h);
        Generated::<{ $g::NU }, { $g::NP }> {
            dynamics: &move |q, f, p| {
                let mut out = [0.0; 6];
                $g::dynamics(q, f, p, w, h, &mut out);
                out
            },
            dynamics_jac: &move |q, f, p| {
                let (mut out, mut jq, mut jf) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; $g::NU]; 6]);
                $g::dynamics_jac(q, f, p, w, h, &mut out, &mut jq, &mut jf);
                (out, jq, jf)
            },
            step: &move |q, f, p| {
                let mut out = [0.0; 6];
                $g::rk4_step(q, f, p, w, h, &mut out);
                out
            },
            step_jac: &move |q, f, p| {
                let (mut out, mut a, mut b) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; $g::NU]; 6]);
                $g::rk4_step_jac(q, f, p, w, h, &mut out, &mut a, &mut b);
                (out, a, b)
            },
        }
    }};
}

#[test]
fn nominal_paper_model() {
    use asv_nominal as g;
    let vessel = Vessel::paper_model();
    let gen = Generated::<{ g::NU }, { g::NP }> {
        dynamics: &|q, f, p| {
            let mut out = [0.0; 6];
            g::dynamics(q, f, p, &mut out);
            out
        },
        dynamics_jac: &|q, f, p| {
            let (mut out, mut jq, mut jf) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; g::NU]; 6]);
            g::dynamics_jac(q, f, p, &mut out, &mut jq, &mut jf);
            (out, jq, jf)
        },
        step: &|q, f, p| {
            let mut out = [0.0; 6];
            g::rk4_step(q, f, p, &mut out);
            out
        },
        step_jac: &|q, f, p| {
            let (mut out, mut a, mut b) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; g::NU]; 6]);
            g::rk4_step_jac(q, f, p, &mut out, &mut a, &mut b);
            (out, a, b)
        },
    };
    check("asv_nominal", &vessel, None, gen, &mut rng(1), |_| []);
}

/// The paper's model with its 161-64-64-3 tanh residual and random weights.
#[test]
fn paper_model_with_mlp_residual() {
    use asv as g;
    let vessel = Vessel::paper_model();
    let mut r = rng(2);
    let mut mlp =
        Mlp::random(&mut r, vec![3, 4, 5, 6, 7, 8, 9], g::RESIDUAL_HISTORY, &g::RESIDUAL_HIDDEN, vec![3, 4, 5]);
    // Weights that fit asv.toml's `[residual] newest` (its `rk4_step` holds the residual
    // over the stages); the dynamics and the per-stage sensitivities are the general ones.
    mlp.mask_newest(&g::RESIDUAL_NEWEST_COLUMNS);
    let mut weights = Box::new(g::ResidualWeights::ZERO);
    weights.copy_from_flat(&mlp.flat).expect("reference and generated weight counts agree");
    let history: g::History = std::array::from_fn(|k| std::array::from_fn(|j| mlp.history[k][j]));
    let gen = with_residual!(g, &*weights, &history);
    check("asv", &vessel, Some(&mlp), gen, &mut r, |_| []);
}

/// Coupled mass matrix, quadratic damping, three thrusters, parameters, force
/// expressions, two RK4 substeps and a 9-12-2 residual.
#[test]
fn coupled_model_with_forces_parameters_and_residual() {
    use asv_coupled as g;
    let vessel = Vessel::coupled();
    let mut r = rng(3);
    let mlp = Mlp::random(&mut r, vec![3, 5, 8], g::RESIDUAL_HISTORY, &g::RESIDUAL_HIDDEN, vec![4, 5]);
    let mut weights = Box::new(g::ResidualWeights::ZERO);
    weights.copy_from_flat(&mlp.flat).expect("reference and generated weight counts agree");
    let history: g::History = std::array::from_fn(|k| std::array::from_fn(|j| mlp.history[k][j]));
    let gen = with_residual!(g, &*weights, &history);
    let params = |r: &mut StdRng| {
        let pi = std::f64::consts::PI;
        [r.random_range(0.0..0.5), r.random_range(-pi..pi), r.random_range(0.0..6.0), r.random_range(-pi..pi)]
    };
    check("asv_coupled", &vessel, Some(&mlp), gen, &mut r, params);
}

/// With all weights zero the residual adds nothing: the augmented model is the
/// nominal one, bit for bit.
#[test]
fn zero_weights_give_the_nominal_model() {
    let weights = Box::new(asv::ResidualWeights::ZERO);
    let history = [[0.3; asv::RESIDUAL_FEATURES]; asv::RESIDUAL_HISTORY];
    let mut r = rng(4);
    for _ in 0..100 {
        let q = random_state(&mut r);
        let f: [f64; 4] = random_input(&mut r);
        let (mut a, mut b) = ([0.0; 6], [0.0; 6]);
        asv::rk4_step(&q, &f, &[], &weights, &history, &mut a);
        asv_nominal::rk4_step(&q, &f, &[], &mut b);
        assert_eq!(a, b);
    }
}

/// The flat weight layout round-trips and wrong lengths are refused.
#[test]
fn flat_weights_round_trip() {
    let mut r = rng(5);
    let flat: Vec<f64> = (0..asv::RESIDUAL_WEIGHTS).map(|_| r.random_range(-1.0..1.0)).collect();
    let mut weights = Box::new(asv::ResidualWeights::ZERO);
    weights.copy_from_flat(&flat).unwrap();
    assert_eq!(weights.w0[1][0], flat[asv::RESIDUAL_INPUTS], "rows are contiguous, `[out][in]`");
    assert_eq!(weights.b0[0], flat[asv::RESIDUAL_INPUTS * asv::RESIDUAL_HIDDEN[0]], "biases follow the weights");
    let mut back = vec![0.0; asv::RESIDUAL_WEIGHTS];
    weights.write_flat(&mut back).unwrap();
    assert_eq!(back, flat);
    let err = weights.copy_from_flat(&flat[1..]).unwrap_err();
    assert_eq!((err.expected, err.found), (asv::RESIDUAL_WEIGHTS, asv::RESIDUAL_WEIGHTS - 1));
    // 161-64-64-3: 64*162 + 64*65 + 3*65.
    assert_eq!(asv::RESIDUAL_INPUTS, 161);
    assert_eq!(asv::RESIDUAL_WEIGHTS, 64 * 162 + 64 * 65 + 3 * 65);
}

/// The batched RK4 step (every interval's stage at once, the MLP as products over
/// the batch; for `asv`, whose `[residual] newest` names thrusts only, the MLP once
/// per interval and held over the stages) against the general per-interval step and
/// against forward AD of the reference, at random points in batches, with weights
/// that fit the crate's structure; and the batched horizon linearisation against
/// the per-interval one on random guesses.
macro_rules! batched_equals_per_interval {
    ($g:ident, $vessel:expr, $features:expr, $rows:expr, $seed:expr, $params:expr) => {{
        use $g as g;
        // A full block of 8 columns and a narrower one of 3.
        const B: usize = 11;
        let vessel = $vessel;
        let mut r = rng($seed);
        let mut mlp = Mlp::random(&mut r, $features, g::RESIDUAL_HISTORY, &g::RESIDUAL_HIDDEN, $rows);
        // Weights that fit the crate's `[residual] newest` (the loader refuses others).
        mlp.mask_newest(&g::RESIDUAL_NEWEST_COLUMNS);
        let mut weights = Box::new(g::ResidualWeights::ZERO);
        weights.copy_from_flat(&mlp.flat).unwrap();
        let history: g::History = std::array::from_fn(|k| std::array::from_fn(|j| mlp.history[k][j]));
        let mut term = [0.0; g::RESIDUAL_HIDDEN[0]];
        g::residual::history_term(&weights, &history, &mut term);
        let mut work = Box::new(g::rk4::StepBatch::<B>::ZERO);
        let (mut per, mut ad) = (0.0f64, 0.0f64);
        for _ in 0..POINTS / B {
            let p = $params(&mut r);
            let q: [[f64; 6]; B] = std::array::from_fn(|_| random_state(&mut r));
            let f: [[f64; g::NU]; B] = std::array::from_fn(|_| random_input(&mut r));
            let (mut next, mut a, mut b) = ([[0.0; 6]; B], [[[0.0; 6]; 6]; B], [[[0.0; g::NU]; 6]; B]);
            g::rk4::rk4_step_jac_batch(&q, &f, &p, &weights, &term, &mut next, &mut a, &mut b, &mut work);
            for c in 0..B {
                let (mut n1, mut a1, mut b1) = ([0.0; 6], [[0.0; 6]; 6], [[0.0; g::NU]; 6]);
                g::rk4::rk4_step_jac_with_term(&q[c], &f[c], &p, &weights, &term, &mut n1, &mut a1, &mut b1);
                for i in 0..6 {
                    per = per.max(rel(next[c][i], n1[i]));
                    for j in 0..6 {
                        per = per.max(rel(a[c][i][j], a1[i][j]));
                    }
                    for j in 0..g::NU {
                        per = per.max(rel(b[c][i][j], b1[i][j]));
                    }
                }
                let (_, step_ad) = vessel.jacobian(&q[c], &f[c], &p, Some(&mlp), true);
                ad = ad.max(max_err_jac(&a[c], &b[c], &step_ad));
            }
        }
        // A call that went non-finite leaves nothing behind in the scratch: the
        // next finite call gives what a fresh scratch gives.
        {
            let p = $params(&mut r);
            let q: [[f64; 6]; B] = std::array::from_fn(|_| random_state(&mut r));
            let f: [[f64; g::NU]; B] = std::array::from_fn(|_| random_input(&mut r));
            let mut bad = q;
            bad[0][3] = f64::NAN;
            let (mut n1, mut a1, mut b1) = ([[0.0; 6]; B], [[[0.0; 6]; 6]; B], [[[0.0; g::NU]; 6]; B]);
            g::rk4::rk4_step_jac_batch(&bad, &f, &p, &weights, &term, &mut n1, &mut a1, &mut b1, &mut work);
            g::rk4::rk4_step_jac_batch(&q, &f, &p, &weights, &term, &mut n1, &mut a1, &mut b1, &mut work);
            let mut fresh = Box::new(g::rk4::StepBatch::<B>::ZERO);
            let (mut n2, mut a2, mut b2) = ([[0.0; 6]; B], [[[0.0; 6]; 6]; B], [[[0.0; g::NU]; 6]; B]);
            g::rk4::rk4_step_jac_batch(&q, &f, &p, &weights, &term, &mut n2, &mut a2, &mut b2, &mut fresh);
            assert_eq!((n1, a1, b1), (n2, a2, b2), "state left in the scratch changed the step");
        }
        // The whole horizon, on random guesses.
        let mut lin = Box::new(g::ocp::Linearization::ZERO);
        let mut lin2 = Box::new(g::ocp::Linearization::ZERO);
        let mut horizon = 0.0f64;
        for _ in 0..5 {
            let p = $params(&mut r);
            for k in 0..=g::N {
                lin.x[k] = random_state(&mut r);
            }
            for k in 0..g::N {
                lin.u[k] = random_input(&mut r);
            }
            lin2.x = lin.x;
            lin2.u = lin.u;
            g::ocp::linearize(&mut lin, &p, &weights, &history);
            g::ocp::linearize_per_interval(&mut lin2, &p, &weights, &history);
            for k in 0..g::N {
                for i in 0..6 {
                    horizon = horizon.max(rel(lin.defect[k][i], lin2.defect[k][i]));
                    for j in 0..6 {
                        horizon = horizon.max(rel(lin.a[k][i][j], lin2.a[k][i][j]));
                    }
                    for j in 0..g::NU {
                        horizon = horizon.max(rel(lin.b[k][i][j], lin2.b[k][i][j]));
                    }
                }
            }
        }
        eprintln!(
            "{}: batched against per-interval {per:e}, against forward AD {ad:e}, horizon {horizon:e}",
            stringify!($g)
        );
        assert!(per < 1e-14, "batched step differs from the per-interval one by {per:e}");
        assert!(ad < 1e-10, "batched sensitivities differ from forward AD by {ad:e}");
        assert!(horizon < 1e-14, "batched linearisation differs from the per-interval one by {horizon:e}");
    }};
}

#[test]
fn batched_linearisation_equals_the_per_interval_one() {
    batched_equals_per_interval!(
        asv,
        Vessel::paper_model(),
        vec![3, 4, 5, 6, 7, 8, 9],
        vec![3, 4, 5],
        11,
        |_: &mut StdRng| []
    );
    let params = |r: &mut StdRng| {
        let pi = std::f64::consts::PI;
        [r.random_range(0.0..0.5), r.random_range(-pi..pi), r.random_range(0.0..6.0), r.random_range(-pi..pi)]
    };
    batched_equals_per_interval!(asv_coupled, Vessel::coupled(), vec![3, 5, 8], vec![4, 5], 12, params);
}
