//! The real-time iteration: QP solvers against each other and against the QP's
//! KKT conditions, the converged SQP against the nonlinear problem's KKT
//! conditions, and closed-loop tracking on the exact model.

use crate::common;

use common::{random_state, rng, Sinusoid};
use rand::Rng;
use runtime::qp::active_set::ActiveSet;
use runtime::qp::clarabel::ClarabelQp;
use runtime::{ClarabelSettings, Model, QpBackend, QpStatus, Rti, Settings, Status};

use crate::models::Coupled;
use crate::models::Nominal;
use crate::models::Paper;
use crate::models::Rate;

/// Fills a model with a random, inconsistent guess and references far enough
/// away that some inputs saturate.
fn random_problem<M: Model>(m: &mut M, r: &mut rand::rngs::StdRng, spread: f64) {
    let base = random_state(r);
    for (k, row) in m.guess_x_mut().chunks_exact_mut(M::NX).enumerate() {
        for (i, v) in row.iter_mut().enumerate() {
            *v = base[i] + 0.02 * k as f64 * r.random_range(-1.0..1.0);
        }
    }
    for u in m.guess_u_mut() {
        *u = r.random_range(-3.0..3.0);
    }
    let target = random_state(r);
    let (xr, ur) = m.reference_mut();
    for row in xr.chunks_exact_mut(M::NX) {
        for (i, v) in row.iter_mut().enumerate() {
            *v = base[i] + spread * (target[i] - base[i]);
        }
    }
    for u in ur {
        *u = r.random_range(-1.0..1.0);
    }
}

/// max |a - b|
fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The projected-gradient KKT residual of the box QP at `du`.
fn qp_kkt(qp: &runtime::CondensedQp<'_>, dx0: &[f64], du: &[f64]) -> f64 {
    let (nv, nx) = (du.len(), dx0.len());
    let mut worst: f64 = 0.0;
    for i in 0..nv {
        let mut g = qp.g[i];
        for j in 0..nv {
            g += qp.h[i * nv + j] * du[j];
        }
        for c in 0..nx {
            g += qp.g_x0[i * nx + c] * dx0[c];
        }
        let projected = (du[i] - g).clamp(qp.lower[i], qp.upper[i]) - du[i];
        worst = worst.max(projected.abs());
        worst = worst.max((qp.lower[i] - du[i]).max(du[i] - qp.upper[i]).max(0.0));
    }
    worst
}

/// The active-set method and Clarabel (tightened, polished) find the same QP solution,
/// and it satisfies the QP's KKT conditions, with and without active bounds.
fn active_set_matches_clarabel<M: Model>(seed: u64, setup: impl Fn(&mut M)) {
    let mut r = rng(seed);
    let mut saw_active = 0;
    let mut certified = 0;
    for trial in 0..12 {
        let mut m = M::new();
        setup(&mut m);
        random_problem(&mut m, &mut r, if trial % 3 == 0 { 0.05 } else { 1.0 });
        m.linearize();
        m.condense();
        let dx0: Vec<f64> = (0..M::NX).map(|_| r.random_range(-0.2..0.2)).collect();
        let mut fast = ActiveSet::new::<M>(Default::default());
        ActiveSet::clear(&mut m);
        fast.prepare(&mut m);
        let mut du_fast = vec![0.0; M::NV];
        let report = fast.solve(&mut m, &dx0, &mut du_fast);
        assert_eq!(report.status, QpStatus::Solved, "trial {trial}: {report:?}");
        saw_active += (report.active > 0) as usize;

        let tight = ClarabelSettings { tolerance: 1e-11, max_iterations: 500, ..Default::default() };
        let mut oracle = ClarabelQp::new::<M>(&m.qp(), tight).unwrap();
        oracle.prepare(&m.qp()).unwrap();
        let mut du_ref = vec![0.0; M::NV];
        let (status, _) = oracle.solve(&m.qp(), &dx0, &mut du_ref);
        assert_eq!(status, QpStatus::Solved);
        let raw = max_diff(&du_fast, &du_ref);
        // Polished on its own active set (`generic::polish`, independent of the Riccati solver).
        let du_ref = generic::polish::polish(&m.qp(), &dx0, &du_ref).map_or(du_ref, |p| p.du);
        let diff = max_diff(&du_fast, &du_ref);
        let kkt = qp_kkt(&m.qp(), &dx0, &du_fast);
        let kkt_ref = qp_kkt(&m.qp(), &dx0, &du_ref);
        eprintln!(
            "trial {trial}: active {} after {} factorisations, |du - du_clarabel| = {diff:.2e} ({raw:.2e} unpolished), KKT {kkt:.2e} (Clarabel's {kkt_ref:.2e})",
            report.active, report.factorizations
        );
        // The fast path must satisfy the QP's KKT conditions in every trial.
        assert!(kkt < 1e-8, "trial {trial}: KKT residual {kkt:e}");
        // Clarabel is the oracle where it certifies itself: its polished solution
        // satisfies the KKT conditions. (On ill-conditioned QPs it reports Solved at
        // 1e-11 with an argument accurate only to ~1e-4: its tolerances are relative
        // to the objective, not to the solution.)
        if kkt_ref < 1e-8 {
            certified += 1;
            assert!(diff < 1e-6, "trial {trial}: active set and Clarabel differ by {diff:e}");
        }
    }
    assert!(certified >= 10, "only {certified} of 12 trials had a certified Clarabel solution");
    assert!(saw_active >= 4, "the trials must exercise active bounds ({saw_active} did)");
}

#[test]
fn active_set_matches_clarabel_nominal() {
    active_set_matches_clarabel::<Nominal>(21, |_| {});
}

/// With the input-rate cost, the Riccati recursion on the augmented state
/// against Clarabel on the condensed QP, from a previous input drawn at random.
#[test]
fn active_set_matches_clarabel_with_input_rate() {
    let mut r = rng(24);
    let prev: Vec<f64> = (0..Rate::NU).map(|_| r.random_range(-5.0..5.0)).collect();
    active_set_matches_clarabel::<Rate>(25, |m| m.previous_input_mut().copy_from_slice(&prev));
}

#[test]
fn active_set_matches_clarabel_with_residual() {
    let mut r = rng(22);
    // Random weights and history make the residual matter.
    let mut flat: Vec<f64> = (0..asv::RESIDUAL_WEIGHTS).map(|_| r.random_range(-0.05..0.05)).collect();
    common::fit_asv_structure(&mut flat);
    let history: Vec<f64> = (0..Paper::HISTORY_LEN).map(|_| r.random_range(-0.5..0.5)).collect();
    active_set_matches_clarabel::<Paper>(23, |m| {
        m.set_weights(&flat).unwrap();
        m.history_mut().copy_from_slice(&history);
    });
}

/// Converged full-step SQP satisfies the first-order conditions of the nonlinear
/// problem: the plan is an exact RK4 trajectory, and the gradient of eq. 11 with
/// respect to the inputs (by central differences of simulated costs) is zero
/// on free inputs and points outward on bounded ones.
#[test]
fn converged_sqp_satisfies_the_nonlinear_kkt_conditions() {
    let mut mpc = Rti::<Nominal>::new(Settings::default()).unwrap();
    let x0 = [0.0, 0.5, 0.1, 0.0, 0.0, 0.0];
    let path = Sinusoid::new(1.0, 10.0, 0.2, 20.0);
    let (n, nx, nu) = (asv_nominal::N, asv_nominal::NX, asv_nominal::NU);
    let mut x_ref = vec![0.0; (n + 1) * nx];
    let mut u_ref = vec![0.0; n * nu];
    for k in 0..=n {
        x_ref[k * nx..(k + 1) * nx].copy_from_slice(&path.state(k as f64 * asv_nominal::DT));
    }
    // A target beyond the thrusters' reach makes some bounds active.
    for k in 0..=n {
        x_ref[k * nx] += 2.0;
    }
    for u in u_ref.iter_mut() {
        *u = 0.3;
    }
    mpc.initialize(&x0).unwrap();
    mpc.set_reference(&x_ref, &u_ref).unwrap();
    let mut last = f64::INFINITY;
    for it in 0..60 {
        let report = mpc.iterate(&x0);
        assert_eq!(report.status, Status::Solved, "iteration {it}");
        last = mpc.last_correction().iter().fold(0.0, |a: f64, b| a.max(b.abs()));
        if last < 1e-12 {
            break;
        }
    }
    assert!(last < 1e-10, "SQP did not converge: last step {last:e}");
    let u: Vec<f64> = mpc.planned_inputs().to_vec();
    let model = mpc.model();
    let simulate = |u: &[f64]| {
        let mut x = vec![0.0; (n + 1) * nx];
        x[..nx].copy_from_slice(&x0);
        for k in 0..n {
            let (head, tail) = x.split_at_mut((k + 1) * nx);
            model.rk4_step(&head[k * nx..], &u[k * nu..(k + 1) * nu], &mut tail[..nx]).unwrap();
        }
        x
    };
    let x = simulate(&u);
    let defect = max_diff(&x, mpc.planned_states());
    assert!(defect < 1e-9, "plan is not an RK4 trajectory: defect {defect:e}");
    let (worst, at_bounds) = fd_stationarity(model, &x0, &u);
    eprintln!("converged SQP: {at_bounds} inputs at bounds, relative stationarity {worst:.2e}, defect {defect:.2e}");
    assert!(at_bounds > 0, "the test should exercise active bounds");
    assert!(worst < 1e-6, "stationarity residual {worst:e}");
}

/// The stationarity residual of eq. 11 at the inputs `u` from `x0` by central
/// differences of simulated costs (zero on free inputs, pointing outward on
/// bounded ones), relative to `max(1, cost)`, and how many inputs are at a bound.
pub(crate) fn fd_stationarity<M: Model>(model: &M, x0: &[f64], u: &[f64]) -> (f64, usize) {
    let (n, nx, nu) = (M::N, M::NX, M::NU);
    let simulate = |u: &[f64]| {
        let mut x = vec![0.0; (n + 1) * nx];
        x[..nx].copy_from_slice(x0);
        for k in 0..n {
            let (head, tail) = x.split_at_mut((k + 1) * nx);
            model.rk4_step(&head[k * nx..], &u[k * nu..(k + 1) * nu], &mut tail[..nx]).unwrap();
        }
        x
    };
    let u = u.to_vec();
    let (lo, hi) = (M::input_lower(), M::input_upper());
    let cost = |u: &[f64]| model.cost(&simulate(u), u).unwrap();
    let scale = cost(&u).abs().max(1.0);
    let mut worst: f64 = 0.0;
    let mut at_bounds = 0;
    for i in 0..n * nu {
        let h = 1e-6;
        let (mut up, mut dn) = (u.clone(), u.clone());
        up[i] += h;
        dn[i] -= h;
        let g = (cost(&up) - cost(&dn)) / (2.0 * h);
        let (l, r) = (lo[i % nu], hi[i % nu]);
        let residual = if u[i] >= r - 1e-9 {
            at_bounds += 1;
            g.max(0.0) // at the upper bound the cost may only fall outward
        } else if u[i] <= l + 1e-9 {
            at_bounds += 1;
            (-g).max(0.0)
        } else {
            g.abs()
        };
        worst = worst.max(residual / scale);
        assert!(u[i] >= l - 1e-12 && u[i] <= r + 1e-12, "input {i} = {} outside the bounds", u[i]);
    }
    (worst, at_bounds)
}

/// The converged mode of `runtime::converged` (what `asv solve --mode converged`
/// runs) on the generated solver: solved, its KKT report small, and stationary by
/// central differences of simulated costs, with active bounds.
#[test]
fn the_converged_mode_solves_to_the_nonlinear_kkt_conditions() {
    let mut settings = Settings::default();
    settings.clarabel.tolerance = 1e-11;
    let mut mpc = Rti::<Nominal>::new(settings).unwrap();
    let x0 = [0.0, 0.5, 0.1, 0.0, 0.0, 0.0];
    let path = Sinusoid::new(1.0, 10.0, 0.2, 20.0);
    let (n, nx, nu) = (asv_nominal::N, asv_nominal::NX, asv_nominal::NU);
    let mut x_ref = vec![0.0; (n + 1) * nx];
    for k in 0..=n {
        x_ref[k * nx..(k + 1) * nx].copy_from_slice(&path.state(k as f64 * asv_nominal::DT));
        x_ref[k * nx] += 2.0;
    }
    let u_ref = vec![0.3; n * nu];
    mpc.set_reference(&x_ref, &u_ref).unwrap();
    let (lo, hi) = (asv_nominal::INPUT_LOWER, asv_nominal::INPUT_UPPER);
    let problem = runtime::converged::Problem {
        q0: &x0,
        x_ref: &x_ref,
        u_ref: &u_ref,
        weight_state: &asv_nominal::WEIGHT_STATE,
        weight_terminal: &asv_nominal::WEIGHT_TERMINAL,
        weight_input: &asv_nominal::WEIGHT_INPUT,
        weight_input_rate: &asv_nominal::WEIGHT_INPUT_RATE,
        previous_input: &[0.0; asv_nominal::NU],
        input_lower: &lo,
        input_upper: &hi,
        horizon: n,
        angle_states: &asv_nominal::ANGLE_STATES,
    };
    let c = runtime::converged::solve(&mut mpc, &problem, &vec![0.0; n * nu], 1e-9, 100);
    assert_eq!(c.outcome, runtime::converged::Outcome::Solved, "after {} iterations", c.iterations);
    let (kkt, active) = runtime::converged::kkt(&mut mpc, &problem, &c.x, &c.u);
    assert!(kkt.max() <= 1e-9 && active > 0, "{kkt:?}, {active} active");
    let (worst, at_bounds) = fd_stationarity(mpc.model(), &x0, &c.u);
    eprintln!("converged mode: {} iterations, {at_bounds} inputs at bounds, stationarity {worst:.2e} by differences, KKT {kkt:?}", c.iterations);
    assert_eq!(at_bounds, active);
    assert!(worst < 1e-6, "stationarity residual {worst:e}");
}

struct Tracking {
    mean_error: f64,
    max_abs_input: f64,
    saturated_steps: usize,
    fallbacks: u64,
}

/// A plant whose commands arrive `steps` control periods late, and whether the
/// controller compensates it with `runtime::DelayCompensator`.
#[derive(Clone, Copy, Default)]
struct Delay {
    steps: usize,
    compensate: bool,
}

/// Closed loop: the plant is the controller's own model (no mismatch, no
/// disturbance, optionally a command delay), the reference the paper's sinusoid
/// at 0.2 m/s, the start 0.5 m off.
fn track<M: Model>(backend: QpBackend, seconds: f64, jump_at: Option<f64>, delay: Delay) -> Tracking {
    let mut mpc = Rti::<M>::new(Settings { qp: backend, ..Default::default() }).unwrap();
    let (n, nx, nu, dt) = (M::N, M::NX, M::NU, M::DT);
    let path = Sinusoid::new(1.0, 10.0, 0.2, seconds + n as f64 * dt + 1.0);
    let b = asv_nominal::THRUST_MATRIX.iter().map(|r| r.to_vec()).collect::<Vec<_>>();
    let reference = |t: f64| {
        let mut s = path.state(t);
        if jump_at.is_some_and(|j| t >= j) {
            s[0] += 6.0;
            s[1] += 8.0;
        }
        s
    };
    let mut q: Vec<f64> = path.state(0.0).to_vec();
    q[1] += 0.5;
    mpc.initialize(&q).unwrap();
    let mut compensator = runtime::DelayCompensator::new::<M>(if delay.compensate { delay.steps } else { 0 });
    let mut ahead = vec![0.0; nx];
    let mut plant_queue: std::collections::VecDeque<Vec<f64>> = (0..delay.steps).map(|_| vec![0.0; nu]).collect();
    let mut x_ref = vec![0.0; (n + 1) * nx];
    let mut u_ref = vec![0.0; n * nu];
    let steps = (seconds / dt).round() as usize;
    let (mut err_sum, mut err_count, mut max_abs, mut saturated) = (0.0, 0, 0.0f64, 0);
    for step in 0..steps {
        let t = step as f64 * dt;
        // A compensated controller plans from the state the commands in flight
        // lead to, so its horizon starts that much later.
        let t_plan = t + compensator.steps() as f64 * dt;
        for k in 0..=n {
            x_ref[k * nx..(k + 1) * nx].copy_from_slice(&reference(t_plan + k as f64 * dt));
        }
        for k in 0..n {
            let f = path.thrust(t_plan + k as f64 * dt, &asv_nominal::MASS, &asv_nominal::DAMPING, &b);
            u_ref[k * nu..(k + 1) * nu].copy_from_slice(&f);
        }
        mpc.set_reference(&x_ref, &u_ref).unwrap();
        mpc.prepare();
        compensator.predict(mpc.model(), &q, &mut ahead).unwrap();
        let report = mpc.feedback(&ahead);
        assert!(report.status == Status::Solved || report.fallback, "{report:?}");
        if report.fallback {
            eprintln!("step {step}: {report:?}");
        }
        let u = mpc.input().to_vec();
        for (i, &v) in u.iter().enumerate() {
            let (l, h) = (M::input_lower()[i], M::input_upper()[i]);
            assert!(v >= l && v <= h, "step {step}: input {i} = {v} outside [{l}, {h}]");
            max_abs = max_abs.max(v.abs());
        }
        saturated += u.iter().any(|v| v.abs() >= 6.0 - 1e-9) as usize;
        compensator.record(&u).unwrap();
        plant_queue.push_back(u);
        let acting = plant_queue.pop_front().expect("the queue holds the delay");
        let mut next = vec![0.0; nx];
        mpc.model().rk4_step(&q, &acting, &mut next).unwrap();
        q = next;
        let r = reference(t + dt);
        if t > 30.0 && jump_at.is_none() {
            err_sum += ((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2)).sqrt();
            err_count += 1;
        }
    }
    Tracking {
        mean_error: if err_count > 0 { err_sum / err_count as f64 } else { f64::NAN },
        max_abs_input: max_abs,
        saturated_steps: saturated,
        fallbacks: mpc.counters().1,
    }
}

#[test]
fn tracks_the_sinusoid_on_the_exact_model_to_a_centimetre() {
    let t = track::<Nominal>(QpBackend::ActiveSet, 90.0, None, Delay::default());
    eprintln!(
        "active set: mean distance error after 30 s {:.3e} m, max |f| {:.2} N, fallbacks {}",
        t.mean_error, t.max_abs_input, t.fallbacks
    );
    assert!(t.mean_error < 0.01, "mean distance error {} m", t.mean_error);
    assert_eq!(t.fallbacks, 0);
}

/// A 0.3 s command delay (three periods): planning from the measured state
/// tracks far worse than planning from the state the commands in flight lead
/// to, which tracks as well as without delay.
#[test]
fn delay_compensation_restores_tracking() {
    let plain = track::<Nominal>(QpBackend::ActiveSet, 90.0, None, Delay { steps: 3, compensate: false });
    let compensated = track::<Nominal>(QpBackend::ActiveSet, 90.0, None, Delay { steps: 3, compensate: true });
    eprintln!(
        "0.3 s delay: mean distance error after 30 s {:.3e} m uncompensated, {:.3e} m compensated",
        plain.mean_error, compensated.mean_error
    );
    assert!(compensated.mean_error < 1e-3, "compensated: {} m", compensated.mean_error);
    assert!(!(plain.mean_error < 5.0 * compensated.mean_error), "uncompensated: {} m", plain.mean_error);
}

#[test]
fn clarabel_backend_tracks_too() {
    let t = track::<Nominal>(QpBackend::Clarabel, 40.0, None, Delay::default());
    eprintln!("clarabel: max |f| {:.2} N, fallbacks {}", t.max_abs_input, t.fallbacks);
    assert_eq!(t.fallbacks, 0);
}

#[test]
fn a_reference_jump_saturates_the_thrusters_within_bounds() {
    let t = track::<Nominal>(QpBackend::ActiveSet, 50.0, Some(20.0), Delay::default());
    eprintln!(
        "jump: {} saturated steps, max |f| {:.3} N, fallbacks {}",
        t.saturated_steps, t.max_abs_input, t.fallbacks
    );
    assert!(t.saturated_steps > 5, "the jump should saturate the thrusters");
    assert!(t.max_abs_input <= 6.0);
    assert_eq!(t.fallbacks, 0);
}

#[test]
fn bad_measurements_fall_back_to_the_previous_plan() {
    let mut mpc = Rti::<Nominal>::new(Settings::default()).unwrap();
    let x0 = [0.0, 0.5, 0.0, 0.1, 0.0, 0.0];
    mpc.initialize(&x0).unwrap();
    let (n, nx, nu) = (asv_nominal::N, asv_nominal::NX, asv_nominal::NU);
    let mut x_ref = vec![0.0; (n + 1) * nx];
    for k in 0..=n {
        x_ref[k * nx] = 0.2 * k as f64 * 0.1;
    }
    mpc.set_reference(&x_ref, &vec![0.0; n * nu]).unwrap();
    assert_eq!(mpc.step(&x0).status, Status::Solved);
    let plan: Vec<f64> = mpc.planned_inputs().to_vec();
    let report = mpc.step(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(report.status, Status::NonFiniteInput);
    assert!(report.fallback);
    // The applied input is the old plan's second one (it was shifted), clipped.
    assert_eq!(mpc.input(), &plan[nu..2 * nu]);
    assert_eq!(mpc.counters(), (2, 1));
    // And the controller recovers on the next step.
    assert_eq!(mpc.step(&x0).status, Status::Solved);
    // A measurement of the wrong length is its own status, and falls back too.
    let report = mpc.step(&x0[..5]);
    assert_eq!(report.status, Status::WrongLengthInput);
    assert!(report.fallback);
    assert_eq!(mpc.step(&x0).status, Status::Solved);
    // Weights for a model without a residual: an error that says so.
    let e = mpc.set_weights(&[]).unwrap_err();
    assert_eq!(e.to_string(), "this model has no residual network, so it takes no weights");
    // Wrong lengths are input errors, not panics.
    assert!(mpc.set_reference(&x_ref[1..], &vec![0.0; n * nu]).is_err());
    assert!(mpc.set_parameters(&[1.0]).is_err());
    assert!(Rti::<Coupled>::new(Settings::default()).is_err(), "state bounds need Clarabel");
    // The spec's `solver.qp` picks the backend.
    assert_eq!(Settings::for_model::<Coupled>().qp, QpBackend::Clarabel);
    assert_eq!(Settings::for_model::<Nominal>().qp, QpBackend::ActiveSet);
    assert!(Rti::<Coupled>::new(Settings::for_model::<Coupled>()).is_ok());
}

/// Every `Model` method that takes caller slices (reachable through
/// `Rti::model_mut`) returns a length error for each wrong length, for both
/// kinds of generated model, and writes nothing: no panic through the public API.
#[test]
fn model_methods_refuse_wrong_lengths_instead_of_panicking() {
    fn check<M: Model>() {
        let mut mpc = Rti::<M>::new(Settings::for_model::<M>()).unwrap();
        let (nx, nu, nv, n) = (M::NX, M::NU, M::NV, M::N);
        let m = mpc.model_mut();
        let short = |len: usize| vec![0.0; len.saturating_sub(1)];
        let long = |len: usize| vec![0.0; len + 1];
        for bad in [short as fn(usize) -> Vec<f64>, long] {
            let mut out = vec![7.0; nx];
            assert!(m.rk4_step(&bad(nx), &vec![0.0; nu], &mut out).is_err());
            assert!(m.rk4_step(&vec![0.0; nx], &bad(nu), &mut out).is_err());
            assert!(m.rk4_step(&vec![0.0; nx], &vec![0.0; nu], &mut bad(nx)).is_err());
            assert_eq!(out, vec![7.0; nx], "a refused call wrote");
            let (mut a, mut b) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
            assert!(m.rk4_step_jac(&vec![0.0; nx], &vec![0.0; nu], &mut out, &mut bad(nx * nx), &mut b).is_err());
            assert!(m.rk4_step_jac(&vec![0.0; nx], &vec![0.0; nu], &mut out, &mut a, &mut bad(nx * nu)).is_err());
            assert!(m.riccati_forward(&bad(nx), &mut vec![0.0; nv]).is_err());
            assert!(m.riccati_forward(&vec![0.0; nx], &mut bad(nv)).is_err());
            assert!(m.rollout(&bad(nx), &vec![0.0; nv]).is_err());
            assert!(m.rollout(&vec![0.0; nx], &bad(nv)).is_err());
            assert!(m.gradient(&bad(nv), &mut vec![0.0; nv]).is_err());
            assert!(m.gradient(&vec![0.0; nv], &mut bad(nv)).is_err());
            assert!(m.predicted_states(&mut bad((n + 1) * nx)).is_err());
            assert!(m.cost(&bad((n + 1) * nx), &vec![0.0; nv]).is_err());
            assert!(m.cost(&vec![0.0; (n + 1) * nx], &bad(nv)).is_err());
        }
        // The right lengths work.
        let mut out = vec![0.0; nx];
        m.rk4_step(&vec![0.0; nx], &vec![0.0; nu], &mut out).unwrap();
        assert!(m.cost(&vec![0.0; (n + 1) * nx], &vec![0.0; nv]).unwrap().is_finite());
    }
    check::<Nominal>();
    check::<Paper>();
    check::<Coupled>();
}
