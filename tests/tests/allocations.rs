//! The control step never touches the heap: a counting global allocator sees
//! no allocation, reallocation or free on the control thread across thousands
//! of calls of every generated function, and per step of the controller that
//! `asv track --controller online --learner thread` runs, while its learner
//! thread trains and publishes.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

/// Heap calls of one thread: allocations (`alloc`, `alloc_zeroed`),
/// reallocations and frees.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Heap {
    allocs: usize,
    reallocs: usize,
    frees: usize,
}

impl Heap {
    fn total(self) -> usize {
        self.allocs + self.reallocs + self.frees
    }
    fn since(self, before: Heap) -> Heap {
        Heap {
            allocs: self.allocs - before.allocs,
            reallocs: self.reallocs - before.reallocs,
            frees: self.frees - before.frees,
        }
    }
    fn add(&mut self, other: Heap) {
        self.allocs += other.allocs;
        self.reallocs += other.reallocs;
        self.frees += other.frees;
    }
}

thread_local! {
    // Per thread, so the test harness's own threads and the learner thread do not count.
    static HEAP: Cell<Heap> = const { Cell::new(Heap { allocs: 0, reallocs: 0, frees: 0 }) };
}

fn note(f: impl FnOnce(&mut Heap)) {
    let _ = HEAP.try_with(|c| {
        let mut h = c.get();
        f(&mut h);
        c.set(h);
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(|h| h.allocs += 1);
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(|h| h.allocs += 1);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(|h| h.frees += 1);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(|h| h.reallocs += 1);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Heap calls this thread made while running `f`.
fn count(f: impl FnOnce()) -> Heap {
    let before = HEAP.with(Cell::get);
    f();
    HEAP.with(Cell::get).since(before)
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
    // The counter itself works: a Vec allocates once, grows once, is freed once.
    let vec_heap = count(|| {
        let mut v = std::hint::black_box(Vec::<u8>::with_capacity(16));
        v.extend_from_slice(&[1; 32]);
        drop(std::hint::black_box(v));
    });
    assert_eq!(vec_heap, Heap { allocs: 1, reallocs: 1, frees: 1 });
    assert_eq!(n, Heap::default(), "generated code used the heap in {CALLS} rounds of calls");
}

mod common;

runtime::generated_model!(Nominal = asv_nominal);
runtime::generated_model!(Paper = asv, residual);

/// 1000 closed-loop steps of the real-time iteration, after setup: the
/// active-set path (generated model, driver, QP) allocates nothing; Clarabel's
/// allocations are counted and reported.
fn closed_loop_allocations<M: runtime::Model>(backend: runtime::QpBackend, steps: usize) -> Heap {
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
    assert_eq!(closed_loop_allocations::<Nominal>(runtime::QpBackend::ActiveSet, 1000), Heap::default());
    assert_eq!(closed_loop_allocations::<Paper>(runtime::QpBackend::ActiveSet, 1000), Heap::default());
}

#[test]
fn clarabel_allocations_are_measured() {
    let h = closed_loop_allocations::<Nominal>(runtime::QpBackend::Clarabel, 200);
    eprintln!("Clarabel backend: {h:?} in 200 closed-loop steps ({:.1} allocations per step)", h.allocs as f64 / 200.0);
    // Clarabel's solve() allocates once per call (its per-solve timer/info); nothing else should.
    assert!(h.allocs + h.reallocs <= 2 * 200, "{h:?} in 200 steps");
}

/// Deployment mode, as `asv track --controller online --learner thread` runs
/// it: `Compensated(Deployed(Generated<Paper>))` with the shipped pretrained
/// (non-zero) weights, built as cli/src/main.rs builds it, against the
/// simulator while the real learner thread trains and publishes. Stepped
/// through the `Controller` trait as `closed_loop::run` steps it (`step`, then
/// `applied`), after a warm-up: every counted step makes no allocation,
/// reallocation or free on the control thread, while weight sets really
/// arrive inside the counted steps. The references and the simulator are the
/// loop's (see `closed_loop_run_heap_use_per_step_is_the_feedforwards`) and run outside the count.
#[test]
fn the_online_controller_of_asv_track_makes_no_heap_call_per_step() {
    use closed_loop::{Compensated, Controller, Generated};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let spec_src = std::fs::read_to_string(root.join("asv.toml")).unwrap();
    let spec = codegen::Spec::parse(&spec_src, "asv.toml").unwrap();
    let pretrained = runtime::WeightsFile::load(&root.join("weights/paper.safetensors")).unwrap();
    // cli/src/controller.rs `generated::<Paper>(QpChoice::Spec, "asv")`, then `make(true)` and the wrappers.
    let settings = runtime::Settings::for_model::<Paper>();
    let label = format!("generated asv ({:?} QP)", settings.qp);
    let mut inner: Box<dyn Controller> = Box::new(Generated::<Paper>::new(settings, label).unwrap());
    inner.set_weights(&pretrained, "weights/paper.safetensors").unwrap();
    let cfg = learn::online::OnlineConfig::default();
    let deployed =
        closed_loop::online::Deployed::new(inner, &spec, &pretrained, cfg, learn::deploy::DEFAULT_CAPACITY).unwrap();
    let mut c = Compensated::new(Box::new(deployed), &spec).unwrap();
    assert_eq!(c.reference_lead(), 0);

    let scenario = sim::scenario::Scenario::paper();
    let (n, dt) = (spec.horizon, scenario.simulation.dt);
    let (warm_up, steps) = (50, 600);
    let path = sim::reference::Sinusoid::new(scenario.reference.clone(), (warm_up + steps + n + 2) as f64 * dt);
    let q0 = sim::scenario::Simulator::start(&scenario, path.state(0.0));
    let mut world = sim::scenario::Simulator::new(&scenario, q0);
    c.initialize(&q0).unwrap();
    let (mut x_ref, mut u_ref) = (vec![0.0; (n + 1) * 6], vec![0.0; n * 4]);
    let (mut in_step, mut in_applied) = (Heap::default(), Heap::default());
    let mut dirty_steps = Vec::new();
    let mut applied_at_start = 0;
    for step in 0..warm_up + steps {
        if step == warm_up {
            applied_at_start = c.status().link.unwrap().weights_applied;
        }
        let t = step as f64 * dt;
        for k in 0..=n {
            x_ref[k * 6..(k + 1) * 6].copy_from_slice(&path.state(t + k as f64 * dt));
            if k < n {
                u_ref[k * 4..(k + 1) * 4].copy_from_slice(&closed_loop::feedforward(&spec, &path, t + k as f64 * dt));
            }
        }
        let x_hat = world.measure();
        let mut f = [0.0; 4];
        let s = count(|| c.step(&x_ref, &u_ref, &x_hat, &mut f).unwrap());
        let cmd = [f[0], f[1], f[2], f[3]];
        let a = count(|| c.applied(&x_hat, &cmd));
        if step >= warm_up {
            in_step.add(s);
            in_applied.add(a);
            if s.total() + a.total() > 0 && dirty_steps.len() < 10 {
                dirty_steps.push((step, s, a));
            }
        }
        world.step(&cmd);
        // A paced loop's pause (outside the count), so the learner thread runs
        // during the loop even when the test harness loads every core.
        std::thread::sleep(std::time::Duration::from_micros(300));
    }
    let counters = c.status().link.unwrap();
    let report = c.learning().unwrap().finish_learning().expect("an online controller reports its learning");
    eprintln!(
        "{steps} counted steps: step() {in_step:?}, applied() {in_applied:?}; link {counters:?}; learner {:?}",
        report.thread
    );
    assert!(
        dirty_steps.is_empty(),
        "the control thread used the heap in {} of {steps} steps (step, in step(), in applied()): {dirty_steps:?}",
        dirty_steps.len()
    );
    assert_eq!(c.status().fallbacks, 0);
    // Real swaps happened inside the counted steps, of real (non-zero) weights.
    let applied_in_count = counters.weights_applied - applied_at_start;
    assert!(applied_in_count >= 50, "only {applied_in_count} weight sets applied in the counted steps: {counters:?}");
    let thread = report.thread.expect("the learner thread ran to the end");
    assert_eq!(counters.samples_sent + counters.samples_dropped, (warm_up + steps) as u64);
    assert_eq!(thread.samples, counters.samples_sent);
    assert!(thread.learner.updates > 0 && thread.published >= counters.weights_applied);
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
    let mut allocations = Heap::default();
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
        allocations.add(count(|| {
            c.step(&x_ref, &u_ref, &x_hat, &mut f).unwrap();
            c.applied(&x_hat, &f);
        }));
        world.step(&f);
    }
    assert_eq!(allocations, Heap::default());
}

/// The heap calls of `closed_loop::run` itself per step (what the thread of
/// `asv track` and `asv compare` does around the controller): measured on a
/// fresh thread as the difference between a 40 s and a 20 s run, with the
/// generated controller, whose own steps make none (above).
///
/// FOUND: 441 allocations and 441 frees per step. 440 are in the Table I
/// reference inputs: `closed_loop::feedforward` is called for
/// each of the 40 stages every step and makes 11 allocations per call
/// (`codegen::physics::inverse_dynamics` 8: its `vec!` of zero thrust and the
/// `Vec`s of `body_force_at`/`coriolis`; `codegen::physics::allocate` 2; the
/// returned `Vec` 1). Since recordings hold any number of thrusters, each
/// recorded sample owns its command row (`Sample::f`, a `Vec` of K): one
/// allocation per step, freed with the run. The other logs (`t`, states,
/// references, commands) grow without reserved capacity: a few amortised
/// reallocations per run. This checks that nothing else in the loop touches
/// the heap per step.
#[test]
fn closed_loop_run_heap_use_per_step_is_the_feedforwards_and_the_recorded_row() {
    use closed_loop::{Generated, PredictionModel};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let spec = codegen::Spec::parse(&std::fs::read_to_string(root.join("asv.toml")).unwrap(), "asv.toml").unwrap();
    let pretrained = runtime::WeightsFile::load(&root.join("weights/paper.safetensors")).unwrap();
    let path = sim::reference::Sinusoid::new(sim::scenario::Scenario::paper().reference, 10.0);
    let per_call = count(|| drop(std::hint::black_box(closed_loop::feedforward(&spec, &path, 3.0))));
    let run = |seconds: f64| {
        let (spec, pretrained) = (spec.clone(), pretrained.clone());
        std::thread::spawn(move || {
            let mut sc = sim::scenario::Scenario::paper();
            sc.simulation.duration = seconds;
            let mut c = Generated::<Paper>::new(runtime::Settings::for_model::<Paper>(), "asv".into()).unwrap();
            c.set_weights(&pretrained, "weights/paper.safetensors").unwrap();
            count(|| drop(closed_loop::run(&spec, &sc, &mut c, Default::default()).unwrap()))
        })
        .join()
        .unwrap()
    };
    let steps = 200;
    let per_run = run(40.0).since(run(20.0));
    let n = spec.horizon;
    eprintln!(
        "closed_loop::run: {per_run:?} in {steps} steps; closed_loop::feedforward {per_call:?} per call, {n} calls per step"
    );
    // The recorded sample's command row: one allocation per step.
    let sample_row = 1;
    assert!(
        per_run.allocs <= steps * (n * per_call.allocs + sample_row),
        "{per_run:?} beyond {n} feedforward calls {per_call:?} and one recorded row per step"
    );
    assert!(
        per_run.frees <= steps * (n * per_call.frees + sample_row),
        "{per_run:?} beyond {n} feedforward calls {per_call:?} and one recorded row per step"
    );
    assert!(per_run.reallocs <= 20, "{per_run:?}: the loop reallocates every step");
}

/// Step-locked online learning (`asv track --controller online` without
/// `--realtime`, `closed_loop::online::Online`) learns on the loop's own
/// thread, so its `applied` uses the heap; measured and reported here, with
/// the plan (`step`) checked to make no heap call.
///
/// FOUND: about 156 allocations and frees and 2 reallocations per
/// step in `Online::applied`: `learn::online::PairBuilder::observe` about 98
/// per step (the generic solver's nominal prediction), `OnlineLearner::step`
/// about 7, and per kept update `OnlineLearner::weights()` (a `WeightsFile`,
/// about 46) and `Controller::set_weights` of it (`Rti::set_weights_file`,
/// `WeightsFile::flat`/`folded`, the relabelled name: about 23 and 3 reallocations).
#[test]
fn step_locked_online_learning_heap_use_is_measured() {
    use closed_loop::{Controller, Generated};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let spec = codegen::Spec::parse(&std::fs::read_to_string(root.join("asv.toml")).unwrap(), "asv.toml").unwrap();
    let pretrained = runtime::WeightsFile::load(&root.join("weights/paper.safetensors")).unwrap();
    let mut inner: Box<dyn Controller> =
        Box::new(Generated::<Paper>::new(runtime::Settings::for_model::<Paper>(), "asv".into()).unwrap());
    inner.set_weights(&pretrained, "weights/paper.safetensors").unwrap();
    let cfg = learn::online::OnlineConfig::default();
    let mut c = closed_loop::online::Online::new(inner, &spec, &pretrained, cfg).unwrap();
    let scenario = sim::scenario::Scenario::paper();
    let (n, dt, warm_up, steps) = (spec.horizon, spec.dt, 50, 150);
    let path = sim::reference::Sinusoid::new(scenario.reference.clone(), (warm_up + steps + n + 2) as f64 * dt);
    let q0 = sim::scenario::Simulator::start(&scenario, path.state(0.0));
    let mut world = sim::scenario::Simulator::new(&scenario, q0);
    c.initialize(&q0).unwrap();
    let (mut x_ref, mut u_ref) = (vec![0.0; (n + 1) * 6], vec![0.0; n * 4]);
    let (mut in_step, mut in_applied) = (Heap::default(), Heap::default());
    for step in 0..warm_up + steps {
        let t = step as f64 * dt;
        for k in 0..=n {
            x_ref[k * 6..(k + 1) * 6].copy_from_slice(&path.state(t + k as f64 * dt));
            if k < n {
                u_ref[k * 4..(k + 1) * 4].copy_from_slice(&closed_loop::feedforward(&spec, &path, t + k as f64 * dt));
            }
        }
        let x_hat = world.measure();
        let mut f = [0.0; 4];
        let s = count(|| c.step(&x_ref, &u_ref, &x_hat, &mut f).unwrap());
        let a = count(|| c.applied(&x_hat, &f));
        if step >= warm_up {
            in_step.add(s);
            in_applied.add(a);
        }
        world.step(&f);
    }
    let stats = c.stats();
    eprintln!(
        "step-locked online, {steps} steps: step() {in_step:?}, applied() {in_applied:?} ({:.0} heap calls per step); learner {stats:?}",
        in_applied.total() as f64 / steps as f64
    );
    assert_eq!(in_step, Heap::default(), "the plan of a step-locked online controller used the heap");
    assert!(stats.updates > 0, "{stats:?}");
}
