//! The input-rate cost `[cost] input_rate` (`specs/input_rate.toml`, the
//! nominal spec plus `W_D` on `f_k - f_{k-1}`): its condensed terms against the
//! difference operator written out, the converged solution against finite
//! differences of the cost, and the previous input the real-time iteration
//! counts from.

use crate::common;

use common::{random_state, rng, Sinusoid};
use rand::Rng;
use runtime::{Model, Rti, Settings, Status};

use crate::models::Nominal;
use crate::models::Rate;

/// The same random, inconsistent guess and references in both models (whose
/// dynamics, state and input weights are the same).
fn same_problem(nominal: &mut Nominal, rate: &mut Rate, r: &mut rand::rngs::StdRng) {
    let base = random_state(r);
    let mut x = Vec::with_capacity((Rate::N + 1) * Rate::NX);
    for k in 0..=Rate::N {
        x.extend(base.iter().map(|b| b + 0.02 * k as f64 * r.random_range(-1.0..1.0)));
    }
    let u: Vec<f64> = (0..Rate::NV).map(|_| r.random_range(-3.0..3.0)).collect();
    let target = random_state(r);
    let x_ref: Vec<f64> = (0..=Rate::N).flat_map(|_| target).collect();
    let u_ref: Vec<f64> = (0..Rate::NV).map(|_| r.random_range(-1.0..1.0)).collect();
    condense_at(nominal, &x, &u, &x_ref, &u_ref);
    condense_at(rate, &x, &u, &x_ref, &u_ref);
}

fn condense_at<M: Model>(m: &mut M, x: &[f64], u: &[f64], x_ref: &[f64], u_ref: &[f64]) {
    m.guess_x_mut().copy_from_slice(x);
    m.guess_u_mut().copy_from_slice(u);
    let (xr, ur) = m.reference_mut();
    xr.copy_from_slice(x_ref);
    ur.copy_from_slice(u_ref);
    m.linearize();
    m.condense();
}

/// The rate spec's condensed QP minus the nominal one's is the difference
/// operator's `2 D' W_D D` in `H`, `2 D' W_D (D u - u_prev e_0)` in `g`, nothing
/// in `G`, and the rate cost of the guess in `cost0`: `D` written out as a
/// matrix, independently of the generated loops.
#[test]
fn the_condensed_rate_terms_are_the_difference_operator() {
    let mut r = rng(61);
    let (nv, nu) = (Rate::NV, Rate::NU);
    let wd = asv_rate::WEIGHT_INPUT_RATE;
    assert!(wd.iter().all(|&w| w > 0.0), "the spec must weigh the rate");
    for trial in 0..5 {
        let (mut nominal, mut rate) = (Nominal::new(), Rate::new());
        let prev: Vec<f64> = (0..nu).map(|_| r.random_range(-5.0..5.0)).collect();
        rate.previous_input_mut().copy_from_slice(&prev);
        same_problem(&mut nominal, &mut rate, &mut r);
        let u = rate.guess_u().to_vec();
        // D as a dense matrix: (D u)_k = u_k - u_{k-1}, with u_{-1} moved to the right.
        let mut d = vec![0.0; nv * nv];
        for v in 0..nv {
            d[v * nv + v] = 1.0;
            if v >= nu {
                d[v * nv + v - nu] = -1.0;
            }
        }
        let mut du_rate = vec![0.0; nv];
        for v in 0..nv {
            du_rate[v] = (0..nv).map(|w| d[v * nv + w] * u[w]).sum::<f64>() - if v < nu { prev[v] } else { 0.0 };
        }
        let (qn, qr) = (nominal.qp(), rate.qp());
        let scale = qn.h.iter().fold(1.0f64, |a, b| a.max(b.abs()));
        let mut worst_h: f64 = 0.0;
        for i in 0..nv {
            for j in 0..nv {
                let expected: f64 = (0..nv).map(|k| 2.0 * d[k * nv + i] * wd[k % nu] * d[k * nv + j]).sum();
                let found = qr.h[i * nv + j] - qn.h[i * nv + j];
                worst_h = worst_h.max((found - expected).abs() / scale);
            }
        }
        let mut worst_g: f64 = 0.0;
        for i in 0..nv {
            let expected: f64 = (0..nv).map(|k| 2.0 * d[k * nv + i] * wd[k % nu] * du_rate[k]).sum();
            let found = qr.g[i] - qn.g[i];
            worst_g = worst_g.max((found - expected).abs() / (1.0 + expected.abs()));
        }
        let g_x0 = qr.g_x0.iter().zip(qn.g_x0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let cost_rate: f64 = (0..nv).map(|v| wd[v % nu] * du_rate[v] * du_rate[v]).sum();
        let cost0 = ((qr.cost0 - qn.cost0) - cost_rate).abs() / cost_rate;
        eprintln!("trial {trial}: H {worst_h:.1e}, g {worst_g:.1e}, G {g_x0:.1e}, cost0 {cost0:.1e} (relative)");
        assert!(worst_h < 1e-13, "trial {trial}: H's rate part off by {worst_h:e}");
        assert!(worst_g < 1e-11, "trial {trial}: g's rate part off by {worst_g:e}");
        assert_eq!(g_x0, 0.0, "trial {trial}: the rate does not depend on dx0");
        assert!(cost0 < 1e-12, "trial {trial}: cost0's rate part off by {cost0:e}");
    }
}

/// Converged SQP with the rate cost (the augmented Riccati recursion, from a
/// random previous input) is stationary for eq. 11 plus the rate cost by central
/// differences of simulated costs, with active bounds; the rate cost pulls the
/// first input towards the previous one compared with the nominal solution.
#[test]
fn the_converged_rate_solution_is_stationary_by_finite_differences() {
    let mut r = rng(62);
    let x0 = [0.0, 0.5, 0.1, 0.0, 0.0, 0.0];
    let path = Sinusoid::new(1.0, 10.0, 0.2, 20.0);
    let (n, nx, nu) = (Rate::N, Rate::NX, Rate::NU);
    let mut x_ref: Vec<f64> = (0..=n).flat_map(|k| path.state(k as f64 * Rate::DT)).collect();
    for k in 0..=n {
        // A target beyond the thrusters' reach makes some bounds active (3 m: from
        // 4 m on, full steps without a line search converge too slowly for the test).
        x_ref[k * nx] += 3.0;
    }
    let u_ref = vec![0.3; n * nu];
    let prev: Vec<f64> = (0..nu).map(|_| r.random_range(-5.0..5.0)).collect();
    let solve = |rate: bool| -> (Vec<f64>, f64, usize) {
        fn converge<M: Model>(x0: &[f64], x_ref: &[f64], u_ref: &[f64], prev: &[f64]) -> (Vec<f64>, f64, usize) {
            let mut mpc = Rti::<M>::new(Settings::default()).unwrap();
            mpc.initialize(x0).unwrap();
            mpc.set_previous_input(prev).unwrap();
            mpc.set_reference(x_ref, u_ref).unwrap();
            let mut last = f64::INFINITY;
            for it in 0..80 {
                let report = mpc.iterate(x0);
                assert_eq!(report.status, Status::Solved, "iteration {it}");
                last = mpc.last_correction().iter().fold(0.0, |a: f64, b| a.max(b.abs()));
                if last < 1e-12 {
                    break;
                }
            }
            assert!(last < 1e-10, "SQP did not converge: last step {last:e}");
            assert_eq!(mpc.model().previous_input(), prev, "iterating must not move u_-1");
            let u = mpc.planned_inputs().to_vec();
            let (worst, at_bounds) = crate::rti::fd_stationarity(mpc.model(), x0, &u);
            (u, worst, at_bounds)
        }
        if rate {
            converge::<Rate>(&x0, &x_ref, &u_ref, &prev)
        } else {
            converge::<Nominal>(&x0, &x_ref, &u_ref, &prev)
        }
    };
    let (u_rate, worst, at_bounds) = solve(true);
    let (u_nominal, _, _) = solve(false);
    eprintln!("input rate: {at_bounds} inputs at bounds, relative stationarity {worst:.2e}");
    assert!(at_bounds > 0, "the test should exercise active bounds");
    assert!(worst < 1e-6, "stationarity residual {worst:e}");
    let step = |u: &[f64]| (0..nu).map(|i| (u[i] - prev[i]).powi(2)).sum::<f64>().sqrt();
    eprintln!("|f_0 - f_-1|: {:.3} with the rate cost, {:.3} without", step(&u_rate), step(&u_nominal));
    assert!(step(&u_rate) < step(&u_nominal), "the rate cost must pull f_0 towards f_-1");
}

/// The real-time iteration counts the rate from the command it emitted, or
/// from the one the caller says was applied; a re-initialisation counts from rest.
#[test]
fn the_next_qp_counts_from_the_applied_command() {
    let path = Sinusoid::new(1.0, 10.0, 0.2, 20.0);
    let (n, nu) = (Rate::N, Rate::NU);
    let mut mpc = Rti::<Rate>::new(Settings::default()).unwrap();
    let x0 = path.state(0.0);
    mpc.initialize(&x0).unwrap();
    assert_eq!(mpc.previous_input(), &[0.0; 4], "at rest before the first step");
    let u_ref = vec![0.0; n * nu];
    let mut x = x0;
    for step in 0..20 {
        let t = step as f64 * Rate::DT;
        let x_ref: Vec<f64> = (0..=n).flat_map(|k| path.state(t + k as f64 * Rate::DT)).collect();
        mpc.set_reference(&x_ref, &u_ref).unwrap();
        let report = mpc.step(&x);
        assert_eq!(report.status, Status::Solved);
        let command = mpc.input().to_vec();
        assert_eq!(mpc.previous_input(), &command[..], "step {step}: the next QP counts from the command");
        if step == 10 {
            // Something else reached the thrusters: the next QP counts from that.
            let other = [1.0, -1.0, 0.5, -0.5];
            mpc.set_previous_input(&other).unwrap();
            mpc.prepare();
            assert_eq!(mpc.model().previous_input(), &other);
        } else {
            mpc.prepare();
            assert_eq!(mpc.model().previous_input(), &command[..], "step {step}: u_-1 in the model");
        }
        let mut next = [0.0; 6];
        mpc.model().rk4_step(&x, &command, &mut next).unwrap();
        x = next;
    }
    assert!(mpc.set_previous_input(&[0.0; 3]).is_err(), "a wrong length is refused");
    mpc.initialize(&x).unwrap();
    assert_eq!(mpc.model().previous_input(), &[0.0; 4], "initialize starts from rest");
}
