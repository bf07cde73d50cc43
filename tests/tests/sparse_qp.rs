//! Clarabel on the sparse multiple-shooting QP (`runtime::qp::sparse`) against
//! the dense condensed QP (Clarabel, `runtime::qp::clarabel`) and the
//! active-set method on the Riccati recursion: the same QP, so the same
//! solution, on random linearisations and in a closed loop, with and without
//! active soft state bounds.

use crate::common;

use common::{random_state, rng, Sinusoid};
use rand::Rng;
use runtime::qp::active_set::ActiveSet;
use runtime::qp::clarabel::{ClarabelQp, ClarabelSetupError};
use runtime::qp::sparse::SparseClarabelQp;
use runtime::{ClarabelForm, ClarabelSettings, Model, QpBackend, QpStatus, Rti, Settings, SetupError, Status};

use crate::models::Coupled;
use crate::models::Nominal;
use crate::models::Paper;
use crate::models::Rate;

fn tight(form: ClarabelForm) -> ClarabelSettings {
    ClarabelSettings { tolerance: 1e-11, max_iterations: 200, form, ..Default::default() }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// A random, inconsistent guess (defects) and references; `speed` scales the
/// velocities of both, which past the coupled spec's soft bounds makes them bind.
fn random_problem<M: Model>(m: &mut M, r: &mut rand::rngs::StdRng, speed: f64) {
    let base = random_state(r);
    for (k, row) in m.guess_x_mut().chunks_exact_mut(M::NX).enumerate() {
        for (i, v) in row.iter_mut().enumerate() {
            let start = if i >= 3 { speed * base[i] } else { base[i] };
            *v = start + 0.02 * k as f64 * r.random_range(-1.0..1.0);
        }
    }
    for u in m.guess_u_mut() {
        *u = r.random_range(-2.0..2.0);
    }
    let target = random_state(r);
    let (xr, ur) = m.reference_mut();
    for row in xr.chunks_exact_mut(M::NX) {
        for (i, v) in row.iter_mut().enumerate() {
            *v = if i >= 3 { speed * target[i] } else { base[i] + 0.5 * (target[i] - base[i]) };
        }
    }
    for u in ur {
        *u = r.random_range(-1.0..1.0);
    }
}

/// Both Clarabel forms on one linearisation: the dense solution, the sparse
/// solver (with its last solve) and its solution.
fn both_forms<M: Model>(m: &mut M, dx0: &[f64]) -> (Vec<f64>, SparseClarabelQp, Vec<f64>) {
    m.linearize();
    m.condense();
    let mut dense = ClarabelQp::new::<M>(&m.qp(), tight(ClarabelForm::Dense)).unwrap();
    dense.prepare(&m.qp()).unwrap();
    let mut du_dense = vec![0.0; M::NV];
    let (status, _) = dense.solve(&m.qp(), dx0, &mut du_dense);
    assert_eq!(status, QpStatus::Solved, "dense: {:?}", dense.last_status());
    let mut sparse = SparseClarabelQp::new(m, tight(ClarabelForm::Sparse)).unwrap();
    sparse.prepare(m).unwrap();
    let mut du_sparse = vec![0.0; M::NV];
    let (status, _) = sparse.solve(dx0, &mut du_sparse);
    assert_eq!(status, QpStatus::Solved, "sparse: {:?}", sparse.last_status());
    (du_dense, sparse, du_sparse)
}

/// The sparse form's state corrections are the linear prediction of its inputs.
fn check_prediction<M: Model>(m: &mut M, dx0: &[f64], sparse: &SparseClarabelQp, du: &[f64]) {
    let mut dx = vec![0.0; M::N * M::NX];
    sparse.state_corrections(&mut dx);
    m.rollout(dx0, du).unwrap();
    let mut x = vec![0.0; (M::N + 1) * M::NX];
    m.predicted_states(&mut x).unwrap();
    let guess = m.guess_x();
    let predicted: Vec<f64> = (M::NX..x.len()).map(|i| x[i] - guess[i]).collect();
    let d = max_diff(&dx, &predicted);
    assert!(d < 1e-7, "the sparse states differ from the rollout of its inputs by {d:e}");
}

/// Polished on its own active set (`generic::polish`, independent of both
/// Clarabel forms and of the Riccati solver), when that satisfies the KKT conditions.
fn polished<M: Model>(m: &M, dx0: &[f64], du: &[f64]) -> Option<Vec<f64>> {
    generic::polish::polish(&m.qp(), dx0, du).filter(|p| p.kkt).map(|p| p.du)
}

/// Random linearisations: without state bounds both forms' solutions, each
/// polished on its own active set, agree to 1e-9 (Clarabel at 1e-11 leaves a
/// weakly active bound up to about 1e-6 away, `generic::polish::HOLD_WITHIN`);
/// with soft state bounds (which the polish does not handle) the raw solutions
/// agree to 1e-7. Returns the trials with a soft bound active.
fn sparse_equals_dense<M: Model>(seed: u64, speed: f64, setup: impl Fn(&mut M)) -> usize {
    let mut r = rng(seed);
    let (mut bound_active, mut certified) = (0, 0);
    for trial in 0..6 {
        let mut m = M::new();
        setup(&mut m);
        random_problem(&mut m, &mut r, speed);
        let dx0: Vec<f64> = (0..M::NX).map(|_| r.random_range(-0.2..0.2)).collect();
        let (dense, qp, sparse) = both_forms(&mut m, &dx0);
        let mut slacks = vec![0.0; M::NSB];
        qp.slacks(&mut slacks);
        let slack = slacks.iter().fold(0.0, |a: f64, &b| a.max(b));
        let raw = max_diff(&dense, &sparse);
        if M::NSB == 0 {
            if let (Some(pd), Some(ps)) = (polished(&m, &dx0, &dense), polished(&m, &dx0, &sparse)) {
                let d = max_diff(&pd, &ps);
                eprintln!("trial {trial}: |du_sparse - du_dense| = {raw:.2e}, polished {d:.2e}");
                assert!(d < 1e-9, "trial {trial}: polished sparse and dense differ by {d:e}");
                certified += 1;
            }
        } else {
            eprintln!("trial {trial}: |du_sparse - du_dense| = {raw:.2e}, largest slack {slack:.2e}");
            assert!(raw < 1e-7, "trial {trial}: sparse and dense differ by {raw:e}");
        }
        bound_active += (slack > 1e-4) as usize;
        check_prediction(&mut m, &dx0, &qp, &sparse);
    }
    assert!(M::NSB > 0 || certified >= 5, "only {certified} of 6 trials polished to a KKT point");
    bound_active
}

#[test]
fn sparse_equals_dense_on_random_linearisations() {
    sparse_equals_dense::<Nominal>(41, 1.0, |_| {});
    // The input rate: P's off-diagonal blocks and its gradient in g_u.
    let mut r = rng(43);
    let prev: Vec<f64> = (0..Rate::NU).map(|_| r.random_range(-5.0..5.0)).collect();
    sparse_equals_dense::<Rate>(44, 1.0, |m| m.previous_input_mut().copy_from_slice(&prev));
    let mut r = rng(42);
    let mut flat: Vec<f64> = (0..asv::RESIDUAL_WEIGHTS).map(|_| r.random_range(-0.05..0.05)).collect();
    common::fit_asv_structure(&mut flat);
    let history: Vec<f64> = (0..Paper::HISTORY_LEN).map(|_| r.random_range(-0.5..0.5)).collect();
    sparse_equals_dense::<Paper>(43, 1.0, |m| {
        m.set_weights(&flat).unwrap();
        m.history_mut().copy_from_slice(&history);
    });
}

/// The coupled spec's soft bounds on u, v, r (1.5, 0.8, 1.0) with guesses and
/// references at up to 2.5 times the random velocities: bounds bind in most trials.
#[test]
fn sparse_equals_dense_with_active_soft_state_bounds() {
    let mut r = rng(44);
    let flat: Vec<f64> = (0..asv_coupled::RESIDUAL_WEIGHTS).map(|_| r.random_range(-0.1..0.1)).collect();
    let history: Vec<f64> = (0..Coupled::HISTORY_LEN).map(|_| r.random_range(-0.5..0.5)).collect();
    let p = [0.2, 0.7, 3.0, -1.2];
    let active = sparse_equals_dense::<Coupled>(45, 2.5, |m| {
        m.set_weights(&flat).unwrap();
        m.history_mut().copy_from_slice(&history);
        m.params_mut().copy_from_slice(&p);
    });
    assert!(active >= 3, "the trials must exercise the soft bounds ({active} of 6 did)");
}

/// Without state bounds the QP is the active-set method's box QP, which the
/// Riccati recursion solves exactly on its final active set: the sparse
/// solution, polished on its own active set, is that solution.
#[test]
fn sparse_equals_the_active_set_solution() {
    let mut r = rng(46);
    let (mut saw_active, mut certified) = (0, 0);
    for trial in 0..8 {
        let mut m = Nominal::new();
        random_problem(&mut m, &mut r, if trial % 2 == 0 { 1.0 } else { 3.0 });
        m.linearize();
        let dx0: Vec<f64> = (0..Nominal::NX).map(|_| r.random_range(-0.2..0.2)).collect();
        let mut fast = ActiveSet::new::<Nominal>(Default::default());
        ActiveSet::clear(&mut m);
        fast.prepare(&mut m);
        let mut du_fast = vec![0.0; Nominal::NV];
        let report = fast.solve(&mut m, &dx0, &mut du_fast);
        assert_eq!(report.status, QpStatus::Solved);
        saw_active += (report.active > 0) as usize;
        let mut sparse = SparseClarabelQp::new(&m, tight(ClarabelForm::Sparse)).unwrap();
        sparse.prepare(&m).unwrap();
        let mut du = vec![0.0; Nominal::NV];
        assert_eq!(sparse.solve(&dx0, &mut du).0, QpStatus::Solved);
        m.condense();
        let mut dense = ClarabelQp::new::<Nominal>(&m.qp(), tight(ClarabelForm::Dense)).unwrap();
        dense.prepare(&m.qp()).unwrap();
        let mut du_dense = vec![0.0; Nominal::NV];
        assert_eq!(dense.solve(&m.qp(), &dx0, &mut du_dense).0, QpStatus::Solved);
        let (raw, raw_dense) = (max_diff(&du, &du_fast), max_diff(&du_dense, &du_fast));
        let polish = polished(&m, &dx0, &du);
        let d = polish.as_ref().map(|p| max_diff(p, &du_fast));
        let shown = d.map_or("-".to_string(), |d| format!("{d:.2e}"));
        eprintln!(
            "trial {trial}: {} active bounds, |du - du_active_set| = {raw:.2e} sparse ({shown} polished), {raw_dense:.2e} dense",
            report.active
        );
        if let Some(d) = d {
            assert!(d < 1e-9, "trial {trial}: polished sparse and active set differ by {d:e}");
            certified += 1;
        }
    }
    assert!(certified >= 6, "only {certified} of 8 sparse solutions polished to a KKT point");
    assert!(saw_active >= 2, "the trials must exercise active input bounds ({saw_active} did)");
}

/// Two controllers in lockstep on the exact model (the same measurement for
/// both, from the first's plant), the sinusoid from 0.5 m off: the largest
/// difference of their commands.
fn lockstep<M: Model>(a: Settings, b: Settings, steps: usize, setup: impl Fn(&mut Rti<M>)) -> f64 {
    let (mut ca, mut cb) = (Rti::<M>::new(a).unwrap(), Rti::<M>::new(b).unwrap());
    setup(&mut ca);
    setup(&mut cb);
    let (n, nx, nu, dt) = (M::N, M::NX, M::NU, M::DT);
    let path = Sinusoid::new(1.0, 10.0, 0.2, (steps + n + 2) as f64 * dt);
    let mut q = path.state(0.0).to_vec();
    q[1] += 0.5;
    ca.initialize(&q).unwrap();
    cb.initialize(&q).unwrap();
    let u_ref = vec![0.2; n * nu];
    let mut next = vec![0.0; nx];
    let mut worst: f64 = 0.0;
    for s in 0..steps {
        let x_ref: Vec<f64> = (0..=n).flat_map(|k| path.state((s + k) as f64 * dt)).collect();
        for c in [&mut ca, &mut cb] {
            c.set_reference(&x_ref, &u_ref).unwrap();
            let report = c.step(&q);
            assert_eq!(report.status, Status::Solved, "step {s}: {report:?}");
        }
        worst = worst.max(max_diff(ca.input(), cb.input()));
        ca.model().rk4_step(&q, ca.input(), &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    worst
}

#[test]
fn closed_loop_sparse_equals_active_set_and_dense() {
    let active_set = Settings { qp: QpBackend::ActiveSet, ..Default::default() };
    let sparse = Settings { qp: QpBackend::Clarabel, clarabel: tight(ClarabelForm::Sparse), ..Default::default() };
    let dense = Settings { qp: QpBackend::Clarabel, clarabel: tight(ClarabelForm::Dense), ..Default::default() };
    let d = lockstep::<Nominal>(sparse, active_set, 60, |_| {});
    eprintln!("nominal, 60 steps: sparse Clarabel against the active set, largest command difference {d:.2e}");
    assert!(d < 1e-6, "{d:e}");
    let mut r = rng(47);
    let flat: Vec<f64> = (0..asv_coupled::RESIDUAL_WEIGHTS).map(|_| r.random_range(-0.1..0.1)).collect();
    let d = lockstep::<Coupled>(sparse, dense, 60, |c| c.set_weights(&flat).unwrap());
    eprintln!(
        "coupled (soft state bounds), 60 steps: sparse against dense Clarabel, largest command difference {d:.2e}"
    );
    assert!(d < 1e-6, "{d:e}");
}

#[test]
fn the_form_in_use_and_bad_settings() {
    let with = |clarabel| Rti::<Nominal>::new(Settings { qp: QpBackend::Clarabel, clarabel, ..Default::default() });
    let form = |f| with(ClarabelSettings { form: f, ..Default::default() }).unwrap().clarabel_form();
    assert_eq!(form(ClarabelForm::Dense), Some(ClarabelForm::Dense));
    assert_eq!(form(ClarabelForm::Sparse), Some(ClarabelForm::Sparse));
    assert_eq!(form(ClarabelForm::Auto), Some(ClarabelForm::Auto.resolve(Nominal::N)));
    assert_eq!(Rti::<Nominal>::new(Settings::default()).unwrap().clarabel_form(), None);
    for (bad, field) in [
        (ClarabelSettings { tolerance: f64::NAN, ..Default::default() }, "tolerance"),
        (ClarabelSettings { tolerance: 0.0, ..Default::default() }, "tolerance"),
        (ClarabelSettings { max_iterations: 0, ..Default::default() }, "max_iterations"),
    ] {
        let e = with(bad).err().expect("refused");
        let text = e.to_string();
        assert!(
            matches!(&e, SetupError::Clarabel(ClarabelSetupError::Invalid { field: f, .. }) if *f == field),
            "{text}"
        );
        assert!(text.contains(field), "{text}");
    }
    assert_eq!("sparse".parse::<ClarabelForm>().unwrap(), ClarabelForm::Sparse);
    let e = "banded".parse::<ClarabelForm>().unwrap_err().to_string();
    assert!(e.contains("`form` is banded") && e.contains("`dense`, `sparse` or `auto`"), "{e}");
}

/// The Clarabel settings' cost and accuracy on the closed loop of [`lockstep`]
/// (nominal model): each form with refinement and equilibration on and off,
/// timed per step (median of 200) and compared with the tight dense solution.
/// Slow and timing-only: `cargo test --release -p asv-tests --test sparse_qp -- --ignored --nocapture`.
#[test]
#[ignore]
fn settings_timing() {
    let reference = Settings { qp: QpBackend::ActiveSet, ..Default::default() };
    for form in [ClarabelForm::Dense, ClarabelForm::Sparse] {
        for (refinement, equilibrate) in [(true, true), (false, true), (true, false), (false, false)] {
            let clarabel = ClarabelSettings { form, refinement, equilibrate, ..Default::default() };
            let s = Settings { qp: QpBackend::Clarabel, clarabel, ..Default::default() };
            let start = std::time::Instant::now();
            let d = lockstep::<Nominal>(s, reference, 200, |_| {});
            let mut c = Rti::<Nominal>::new(s).unwrap();
            let mut times = Vec::new();
            let x0 = [0.0, 0.5, 0.0, 0.2, 0.0, 0.0];
            c.initialize(&x0).unwrap();
            let path = Sinusoid::new(1.0, 10.0, 0.2, 100.0);
            let u_ref = vec![0.2; Nominal::N * Nominal::NU];
            for s in 0..200 {
                let x_ref: Vec<f64> = (0..=Nominal::N).flat_map(|k| path.state((s + k) as f64 * Nominal::DT)).collect();
                c.set_reference(&x_ref, &u_ref).unwrap();
                let r = c.step(&x0);
                times.push((r.prepare_time + r.feedback_time).as_secs_f64() * 1e6);
            }
            times.sort_by(f64::total_cmp);
            eprintln!(
                "{:?} refinement {refinement} equilibrate {equilibrate}: median step {:.0} us, largest command difference to the active set {d:.1e} ({:.1} s)",
                form,
                times[100],
                start.elapsed().as_secs_f64()
            );
        }
    }
}
