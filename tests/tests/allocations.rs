//! The generated crates never touch the heap: a counting global allocator
//! sees zero allocations across thousands of calls of every public function.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread, so the test harness's own threads do not count.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note_allocation() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations this thread made while running `f`.
fn count(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

const CALLS: usize = 2000;

#[test]
fn generated_code_makes_no_heap_allocation() {
    // Setup may allocate: the weights are boxed here, as a caller would.
    let mut weights = Box::new(asv::ResidualWeights::ZERO);
    let flat: Vec<f64> = (0..asv::RESIDUAL_WEIGHTS).map(|i| ((i % 17) as f64 - 8.0) * 0.01).collect();
    let history = [[0.1; asv::RESIDUAL_FEATURES]; asv::RESIDUAL_HISTORY];
    let mut coupled_weights = Box::new(asv_coupled::ResidualWeights::ZERO);
    let coupled_flat: Vec<f64> = (0..asv_coupled::RESIDUAL_WEIGHTS).map(|i| (i % 5) as f64 * 0.02).collect();
    let coupled_history = [[0.2; asv_coupled::RESIDUAL_FEATURES]; asv_coupled::RESIDUAL_HISTORY];
    let mut flat_out = vec![0.0; asv::RESIDUAL_WEIGHTS];

    let mut checksum = 0.0;
    let n = count(|| {
        weights.copy_from_flat(&flat).unwrap();
        weights.write_flat(&mut flat_out).unwrap();
        coupled_weights.copy_from_flat(&coupled_flat).unwrap();
        let (mut qdot, mut jq, mut q_next, mut a) = ([0.0; 6], [[0.0; 6]; 6], [0.0; 6], [[0.0; 6]; 6]);
        let (mut jf, mut b) = ([[0.0; 4]; 6], [[0.0; 4]; 6]);
        let (mut jf3, mut b3) = ([[0.0; 3]; 6], [[0.0; 3]; 6]);
        let mut term = [0.0; asv::RESIDUAL_HIDDEN[0]];
        let (mut y, mut dy) = ([0.0; 3], [[0.0; 7]; 3]);
        for i in 0..CALLS {
            let s = i as f64 * 1e-3;
            let q = [s, -s, 0.3 + s, 0.2, -0.1, 0.05];
            let f = [1.0, -0.5, 0.25 + s, 2.0];
            asv::dynamics(&q, &f, &[], &weights, &history, &mut qdot);
            asv::dynamics_jac(&q, &f, &[], &weights, &history, &mut qdot, &mut jq, &mut jf);
            asv::rk4_step(&q, &f, &[], &weights, &history, &mut q_next);
            asv::rk4_step_jac(&q, &f, &[], &weights, &history, &mut q_next, &mut a, &mut b);
            asv::residual::history_term(&weights, &history, &mut term);
            asv::residual::forward_jac(&weights, &term, &[0.1; 7], &mut y, &mut dy);
            checksum += q_next[0] + a[0][2] + b[3][0] + dy[0][0];

            asv_nominal::dynamics_jac(&q, &f, &[], &mut qdot, &mut jq, &mut jf);
            asv_nominal::rk4_step_jac(&q, &f, &[], &mut q_next, &mut a, &mut b);
            checksum += q_next[1] + b[5][3];

            let f3 = [f[0], f[1], f[2]];
            let p = [0.3, 0.5, 4.0, -1.0];
            asv_coupled::dynamics_jac(&q, &f3, &p, &coupled_weights, &coupled_history, &mut qdot, &mut jq, &mut jf3);
            asv_coupled::rk4_step_jac(&q, &f3, &p, &coupled_weights, &coupled_history, &mut q_next, &mut a, &mut b3);
            checksum += q_next[2] + b3[4][2];
        }
    });
    assert!(checksum.is_finite());
    // The counter itself works: a Vec allocates once.
    assert_eq!(count(|| drop(std::hint::black_box(vec![1u8; 16]))), 1);
    assert_eq!(n, 0, "generated code allocated {n} times in {CALLS} rounds of calls");
}

mod common;

runtime::generated_model!(Nominal = asv_nominal);
runtime::generated_model!(Paper = asv, residual);

/// 1000 closed-loop steps of the real-time iteration, after setup: the
/// active-set path (generated model, driver, QP) allocates nothing; Clarabel's
/// allocations are counted and reported.
fn closed_loop_allocations<M: runtime::Model>(backend: runtime::QpBackend, steps: usize) -> usize {
    use runtime::{Rti, Settings};
    let mut mpc = Rti::<M>::new(Settings { qp: backend, ..Default::default() }).unwrap();
    let (n, nx, nu, dt) = (M::N, M::NX, M::NU, M::DT);
    let path = common::Sinusoid::new(1.0, 10.0, 0.2, (steps + n + 2) as f64 * dt);
    let windows: Vec<Vec<f64>> =
        (0..steps).map(|s| (0..=n).flat_map(|k| path.state((s + k) as f64 * dt)).collect()).collect();
    let u_ref = vec![0.2; n * nu];
    let mut q = path.state(0.0).to_vec();
    q[1] += 0.5;
    mpc.initialize(&q).unwrap();
    let mut next = vec![0.0; nx];
    let mut fallbacks = 0;
    let n_alloc = count(|| {
        for window in &windows {
            mpc.set_reference(window, &u_ref).unwrap();
            mpc.prepare();
            let report = mpc.feedback(&q);
            fallbacks += report.fallback as usize;
            mpc.model().rk4_step(&q, mpc.input(), &mut next).unwrap();
            q.copy_from_slice(&next);
        }
    });
    assert_eq!(fallbacks, 0);
    n_alloc
}

#[test]
fn closed_loop_active_set_steps_allocate_nothing() {
    assert_eq!(closed_loop_allocations::<Nominal>(runtime::QpBackend::ActiveSet, 1000), 0);
    assert_eq!(closed_loop_allocations::<Paper>(runtime::QpBackend::ActiveSet, 1000), 0);
}

#[test]
fn clarabel_allocations_are_measured() {
    let n = closed_loop_allocations::<Nominal>(runtime::QpBackend::Clarabel, 200);
    eprintln!("Clarabel backend: {n} allocations in 200 closed-loop steps ({:.1} per step)", n as f64 / 200.0);
    // Clarabel's solve() allocates once per call (its per-solve timer/info); nothing else should.
    assert!(n <= 2 * 200, "{n} allocations in 200 steps");
}

/// Deployment mode, as on the vessel: the generated solver with the shipped
/// pretrained (non-zero) weights runs against the simulator while a real
/// learner thread trains and publishes. Everything the control thread does per
/// step (take the newest weights, plan, send the sample) allocates nothing,
/// while weight sets really arrive. The simulator and the reference are the
/// plant's and the caller's business and run outside the count.
#[test]
fn the_control_thread_allocates_nothing_while_a_learner_thread_publishes() {
    use runtime::{HistoryWindow, Rti, Settings};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let spec_src = std::fs::read_to_string(root.join("asv.toml")).unwrap();
    let spec = codegen::Spec::parse(&spec_src, "asv.toml").unwrap();
    let pretrained = runtime::WeightsFile::load(&root.join("weights/paper.safetensors")).unwrap();
    let mut mpc = Rti::<Paper>::new(Settings::for_model::<Paper>()).unwrap();
    mpc.set_weights_file(&pretrained, "paper.safetensors").unwrap();
    let cfg = learn::online::OnlineConfig::default();
    let (mut link, learner) = learn::deploy::spawn(&spec, &pretrained, cfg, 100).unwrap();

    let scenario = sim::scenario::Scenario::paper();
    let (n, dt) = (<Paper as runtime::Model>::N, scenario.simulation.dt);
    let steps = 600;
    let path = sim::reference::Sinusoid::new(scenario.reference.clone(), (steps + n + 2) as f64 * dt);
    let q0 = sim::scenario::Simulator::start(&scenario, path.state(0.0));
    let mut world = sim::scenario::Simulator::new(&scenario, q0);
    mpc.initialize(&q0).unwrap();
    let mut window = HistoryWindow::for_model::<Paper>();
    let (mut x_ref, mut u_ref) = (vec![0.0; (n + 1) * 6], vec![0.0; n * 4]);
    let (mut allocations, mut applied_in_count, mut fallbacks) = (0, 0, 0);
    for step in 0..steps {
        let t = step as f64 * dt;
        for k in 0..=n {
            x_ref[k * 6..(k + 1) * 6].copy_from_slice(&path.state(t + k as f64 * dt));
            if k < n {
                u_ref[k * 4..(k + 1) * 4].copy_from_slice(&closed_loop::feedforward(&spec, &path, t + k as f64 * dt));
            }
        }
        let x_hat = world.measure();
        let mut f = [0.0; 4];
        allocations += count(|| {
            if link.weights.apply(&mut mpc).unwrap().is_some() {
                applied_in_count += 1;
            }
            mpc.set_reference(&x_ref, &u_ref).unwrap();
            if window.filled() == 0 {
                window.push(&x_hat, &[0.0; 4]);
            }
            mpc.set_history(window.as_slice()).unwrap();
            mpc.prepare();
            fallbacks += mpc.feedback(&x_hat).fallback as usize;
            f.copy_from_slice(mpc.input());
            window.push(&x_hat, &f);
            link.samples.send(step as u64, &x_hat, &f);
        });
        world.step(&f);
        // A paced loop's pause (outside the count), so the learner thread runs
        // during the loop even when the test harness loads every core.
        std::thread::sleep(std::time::Duration::from_micros(300));
    }
    let report = learner.stop().expect("the learner thread ran to the end");
    let counters = link.counters();
    eprintln!("learner {report:?}; link {counters:?}; {allocations} allocations on the control thread");
    assert_eq!(allocations, 0, "the control thread allocated {allocations} times in {steps} steps");
    assert_eq!(fallbacks, 0);
    // Real swaps happened inside the counted steps, of real (non-zero) weights.
    assert!(applied_in_count >= 50, "only {applied_in_count} weight sets applied: {counters:?}");
    let mut flat = vec![0.0; <Paper as runtime::Model>::WEIGHTS_LEN];
    runtime::Model::weights(mpc.model(), &mut flat).unwrap();
    assert!(flat.iter().filter(|v| **v != 0.0).count() > flat.len() / 2);
    assert_eq!(counters.samples_sent + counters.samples_dropped, steps as u64);
    assert_eq!(report.samples, counters.samples_sent);
    assert!(report.learner.updates > 0 && report.published >= counters.weights_applied);
}

/// The delay and lag compensation around a generated controller (through the
/// `Controller` trait, as `asv track` runs it): predicting five periods ahead
/// through the model and recording each command allocates nothing per step.
#[test]
fn compensated_generated_steps_allocate_nothing() {
    use closed_loop::{Compensated, Controller, Generated};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let src = std::fs::read_to_string(root.join("specs/nominal.toml")).unwrap();
    let mut spec = codegen::Spec::parse(&src, "specs/nominal.toml").unwrap();
    // The generated nominal model has no such parameters, so the wrapper takes the spec's.
    for (name, default) in [("input_delay", 0.3), ("actuator_lag", 0.2)] {
        spec.parameters.push(codegen::spec::Parameter { name: name.into(), default, doc: None, unit: None });
    }
    let inner = Generated::<Nominal>::new(runtime::Settings::for_model::<Nominal>(), "generated".into()).unwrap();
    let mut c = Compensated::new(Box::new(inner), &spec).unwrap();
    assert_eq!(c.reference_lead(), 5);
    let scenario = sim::scenario::Scenario::paper();
    let (n, dt) = (spec.horizon, spec.dt);
    let path = sim::reference::Sinusoid::new(scenario.reference.clone(), 100.0);
    let q0 = sim::scenario::Simulator::start(&scenario, path.state(0.0));
    let mut world = sim::scenario::Simulator::new(&scenario, q0);
    c.initialize(&q0).unwrap();
    let (mut x_ref, mut u_ref) = (vec![0.0; (n + 1) * 6], vec![0.0; n * 4]);
    let mut allocations = 0;
    for step in 0..300 {
        let t = step as f64 * dt;
        for k in 0..=n {
            x_ref[k * 6..(k + 1) * 6].copy_from_slice(&path.state(t + (k + 5) as f64 * dt));
            if k < n {
                u_ref[k * 4..(k + 1) * 4].copy_from_slice(&closed_loop::feedforward(&spec, &path, t + k as f64 * dt));
            }
        }
        let x_hat = world.measure();
        let mut f = [0.0; 4];
        allocations += count(|| {
            c.step(&x_ref, &u_ref, &x_hat, &mut f).unwrap();
            c.applied(&x_hat, &f);
        });
        world.step(&f);
    }
    assert_eq!(allocations, 0);
}
