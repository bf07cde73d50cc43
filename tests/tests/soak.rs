//! The soak (issue 15): one simulated hour (36,000 control steps) of the paper's
//! scenario with online learning on, through the library loop `closed_loop::run`
//! over the generated solver of `asv.toml` with the shipped weights. The test
//! command runs the deployment mode (the learner thread), which is the one that
//! shows whether the learner keeps up; the step-locked mode (reproducible bit for
//! bit, about 90 s) runs by hand with `cargo test --release -p asv-tests --test soak
//! -- --ignored`, under the same checks except the learner link's.
//!
//! What passes, fixed before the first run (not tuned on its result):
//!
//! - **finite**: every true and measured state, reference, command and metric is
//!   finite, and no weight set a learner published was refused;
//! - **no fallback storm**: at most [`MAX_CONSECUTIVE_FALLBACKS`] consecutive
//!   fallback steps (0.5 s of the plan running open loop) and at most
//!   [`MAX_FALLBACK_FRACTION`] of all steps (36 of 36,000);
//! - **flat memory**: resident memory (`/proc/self/status` `VmRSS`, sampled every
//!   100 steps from the loop's `on_step` hook) at most [`RSS_SLACK`] above the
//!   first ten minutes' peak in the last ten minutes, once the loop's own logs
//!   are allowed for ([`LOG_BYTES_PER_STEP`] per step, twice over for the copies of
//!   a growing vector); and the live heap in allocations under [`SMALL`] bytes,
//!   where a per-step leak would land (the run's logs are larger than that after
//!   the first 2048 steps), at most [`SMALL_HEAP_SLACK`] above its first-ten-minute
//!   peak in the last ten minutes, plus the recording's command rows (K numbers
//!   per step, each a small allocation of its own) (a counting global allocator);
//! - **the learner keeps up** (learner thread): no sample dropped, every sample
//!   sent received, and weight sets still being published and applied in the last
//!   ten minutes;
//! - **tracking holds**: the mean distance error of the last ten minutes is at
//!   most [`TRACKING_MARGIN`] (15 %) above that of the first ten minutes after the
//!   convergence time (20-620 s). The margin covers the disturbances' realisation
//!   differing between two ten-minute windows (across seeds, 160 s means spread by
//!   2-3 %, `asv compare`); a learner that drifts or degrades shows far more.
//!
//! **Pace.** On the vessel a step comes every 100 ms; an hour cannot take an hour
//! here. The learner-thread soak paces the loop at [`PACE`] per step (20 times
//! faster than the vessel, 180 s for the hour), and its ring holds as many
//! samples as the deployed ring (`learn::deploy::DEFAULT_CAPACITY`, 10 s at
//! 10 Hz) holds seconds of wall time at that pace, so a stall of the test
//! machine is absorbed as it would be on the vessel, and a learner slower than
//! the paced loop (not just one that stalls) drops samples. On this project's
//! 2-core machine, shared (load average about 7 while measured), the learner took
//! 2.3-3.1 ms per sample: with a 0.3 ms pause per step (1.7 ms a step) it dropped
//! 23 % of the samples, and at a first pace of 3 ms it kept up in one run and fell behind in
//! the next (1312 dropped); the pace was raised for that, the criterion kept.

use closed_loop::online::{Deployed, Online};
use closed_loop::{Controller, Generated, Learning, PredictionModel, Run, RunOptions};
use learn::online::OnlineConfig;
use runtime::{Settings, WeightsFile};
use sim::scenario::Scenario;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicI64, Ordering};
use std::time::Instant;

runtime::generated_model!(Paper = asv, residual);

/// Consecutive fallback steps that make a storm.
const MAX_CONSECUTIVE_FALLBACKS: usize = 5;
/// Share of fallback steps over the run that makes a storm.
const MAX_FALLBACK_FRACTION: f64 = 0.001;
/// Resident memory the last ten minutes may add over the first ten, beyond the logs.
const RSS_SLACK: i64 = 4 << 20;
/// Bytes `closed_loop::run` keeps per step: time, true and reference state,
/// command and step time in growing vectors, the recording's sample preallocated.
const LOG_BYTES_PER_STEP: i64 = 8 + 48 + 48 + 32 + 8 + 88;
/// Allocations below this size count as small.
const SMALL: usize = 16 << 10;
/// Live small-allocation bytes the last ten minutes may add over the first ten.
const SMALL_HEAP_SLACK: i64 = 64 << 10;
/// Relative margin of the last ten minutes' mean distance error over the first ten's.
const TRACKING_MARGIN: f64 = 0.15;

/// Wall time per step of the learner-thread soak.
const PACE: std::time::Duration = std::time::Duration::from_millis(5);

const STEPS: usize = 36_000;
/// Ten minutes of 0.1 s steps.
const WINDOW: usize = 6_000;
/// Memory sampling period, steps.
const SAMPLE_EVERY: usize = 100;

/// Counts live heap bytes, in total and in small allocations, so a per-step leak
/// shows apart from the run's few large, growing logs.
struct Counting;

static LIVE: AtomicI64 = AtomicI64::new(0);
static SMALL_LIVE: AtomicI64 = AtomicI64::new(0);

fn account(size: usize, sign: i64) {
    LIVE.fetch_add(sign * size as i64, Ordering::Relaxed);
    if size < SMALL {
        SMALL_LIVE.fetch_add(sign * size as i64, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            account(layout.size(), 1);
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            account(layout.size(), 1);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        account(layout.size(), -1);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            account(layout.size(), -1);
            account(new_size, 1);
        }
        p
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Resident set size, bytes (`VmRSS` of `/proc/self/status`).
fn rss() -> i64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status (Linux)");
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).expect("VmRSS in /proc/self/status");
    let kb: i64 = line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).expect("VmRSS in kB");
    kb * 1024
}

/// What the hook saw during a run.
#[derive(Default)]
struct Watch {
    /// `(step, rss, small live heap, whole live heap)` every `SAMPLE_EVERY` steps.
    memory: Vec<(usize, i64, i64, i64)>,
    /// Longest run of consecutive fallback steps.
    longest_fallback_run: usize,
    /// Non-finite values the hook saw (measured states, references).
    non_finite: usize,
    /// `(step, steps minus the weight-set version in use)` every `SAMPLE_EVERY`
    /// steps with a learner link: how far the learner's weights trail the loop
    /// (about 23 steps fill the window before the first pair; one set per update).
    lag: Vec<(usize, i64)>,
    /// The learner link's weight-set version at the start of the last ten minutes.
    version_at_last_window: Option<u64>,
}

fn setup() -> (codegen::Spec, WeightsFile, Scenario) {
    let text = std::fs::read_to_string(root().join("asv.toml")).unwrap();
    let spec = codegen::Spec::parse(&text, "asv.toml").unwrap();
    let weights = WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap();
    let mut sc = Scenario::paper();
    sc.simulation.duration = STEPS as f64 * sc.simulation.dt;
    (spec, weights, sc)
}

fn pretrained(weights: &WeightsFile) -> Box<dyn Controller> {
    let mut c = Generated::<Paper>::new(Settings::for_model::<Paper>(), "asv".into()).unwrap();
    c.set_weights(weights, "paper.safetensors").unwrap();
    Box::new(c)
}

/// The two soaks run one after the other, so each has the process (its memory
/// figures) and the second core (the learner thread) to itself.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs the hour; with `pace`, each step ends no earlier than `pace` after the previous one.
fn soak(controller: &mut dyn Controller, pace: Option<std::time::Duration>) -> (Run, Watch, f64) {
    let _alone = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (spec, _, sc) = setup();
    let mut watch = Watch::default();
    let mut consecutive = 0;
    let start = Instant::now();
    let mut hook = |step: usize, x_hat: &[f64], x_ref: &[f64], u_ref: &[f64], c: &dyn Controller| {
        if c.status().last_failed {
            consecutive += 1;
            watch.longest_fallback_run = watch.longest_fallback_run.max(consecutive);
        } else {
            consecutive = 0;
        }
        if step % SAMPLE_EVERY == 0 {
            // Cheap: the hook samples a few hundred times per run, and the
            // non-finite scan of the horizon is a few hundred comparisons.
            watch.memory.push((step, rss(), SMALL_LIVE.load(Ordering::Relaxed), LIVE.load(Ordering::Relaxed)));
            if let Some(l) = c.status().link {
                watch.lag.push((step, step as i64 - l.weights_version as i64));
            }
            watch.non_finite += x_ref.iter().chain(u_ref).filter(|v| !v.is_finite()).count();
        }
        watch.non_finite += x_hat.iter().filter(|v| !v.is_finite()).count();
        if step == STEPS - WINDOW {
            watch.version_at_last_window = c.status().link.map(|l| l.weights_version);
        }
        if let Some(p) = pace {
            let due = p * (step as u32 + 1);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        Ok(())
    };
    let options = RunOptions { on_step: Some(&mut hook), ..Default::default() };
    let run = closed_loop::run(&spec, &sc, controller, options).unwrap();
    (run, watch, start.elapsed().as_secs_f64())
}

/// The checks every mode shares; returns the report line.
fn check(mode: &str, run: &Run, watch: &Watch, seconds: f64) -> String {
    assert_eq!(run.t.len(), STEPS);
    // Finite everywhere.
    let bad = run.states.iter().flatten().chain(run.reference.iter().flatten()).chain(run.commands.iter());
    let bad = bad.filter(|v| !v.is_finite()).count() + watch.non_finite;
    let m = &run.metrics;
    assert_eq!(bad, 0, "{mode}: {bad} non-finite values");
    assert!([m.mean_distance_error, m.rms_distance_error, m.mean_heading_error, m.f_rms].iter().all(|v| v.is_finite()));
    // Fallbacks.
    let fraction = run.fallbacks as f64 / STEPS as f64;
    assert!(
        watch.longest_fallback_run <= MAX_CONSECUTIVE_FALLBACKS && fraction <= MAX_FALLBACK_FRACTION,
        "{mode}: fallback storm: {} fallbacks, longest run {}",
        run.fallbacks,
        watch.longest_fallback_run
    );
    // Memory: peaks of the first and the last ten minutes.
    let peak = |from: usize, to: usize, pick: fn(&(usize, i64, i64, i64)) -> i64| {
        watch.memory.iter().filter(|s| s.0 >= from && s.0 < to).map(pick).max().unwrap()
    };
    let (rss_first, rss_last) = (peak(0, WINDOW, |s| s.1), peak(STEPS - WINDOW, STEPS, |s| s.1));
    let (small_first, small_last) = (peak(0, WINDOW, |s| s.2), peak(STEPS - WINDOW, STEPS, |s| s.2));
    let (live_first, live_last) = (peak(0, WINDOW, |s| s.3), peak(STEPS - WINDOW, STEPS, |s| s.3));
    let logs = 2 * LOG_BYTES_PER_STEP * (STEPS - WINDOW) as i64;
    let mib = |b: i64| b as f64 / (1 << 20) as f64;
    assert!(
        rss_last - rss_first <= logs + RSS_SLACK,
        "{mode}: resident memory grew from {:.1} MiB to {:.1} MiB (logs allowed for: {:.1} MiB)",
        mib(rss_first),
        mib(rss_last),
        mib(logs)
    );
    // The run's recording keeps each sample's command row (`Sample::f`, K
    // numbers in a small allocation of its own since recordings hold any K):
    // log data that grows with the steps, like the logs allowed for above.
    let recorded_rows = (STEPS - WINDOW) as i64 * (run.nu * std::mem::size_of::<f64>()) as i64;
    assert!(
        small_last - small_first <= SMALL_HEAP_SLACK + recorded_rows,
        "{mode}: live small-allocation heap grew from {small_first} to {small_last} bytes \
         (recorded command rows allowed for: {recorded_rows} bytes)"
    );
    // Tracking: the first ten minutes after convergence against the last ten.
    let nu = run.nu;
    let window = |from: usize, to: usize| {
        let conv = run.t[from];
        sim::metrics::tracking(
            &run.t[..to],
            &run.states[..to],
            &run.reference[..to],
            &run.commands[..to * nu],
            nu,
            conv,
        )
    };
    let conv = (run.metrics.convergence_time / 0.1).round() as usize;
    let (first, last) = (window(conv, conv + WINDOW), window(STEPS - WINDOW, STEPS));
    let (d0, d1) = (first.mean_distance_error, last.mean_distance_error);
    assert_eq!(last.samples, WINDOW);
    assert!(
        d1 <= d0 * (1.0 + TRACKING_MARGIN),
        "{mode}: the last ten minutes track worse: {d1:.4} m against {d0:.4} m in the first ten"
    );
    format!(
        "{mode}: {STEPS} steps in {seconds:.1} s ({:.0} us/step wall); step median {:.0} us, p99 {:.0} us, max {:.0} us; \
         fallbacks {} (longest run {}); RSS first 10 min peak {:.1} MiB, last 10 min peak {:.1} MiB ({:+.2} MiB); \
         small-allocation heap {small_first} -> {small_last} bytes ({:+}); whole live heap {:.1} -> {:.1} MiB; mean distance error 20-620 s {d0:.4} m, \
         last 10 min {d1:.4} m ({:+.1} %), whole run {:.4} m; mean |heading error| {:.4} -> {:.4} rad; F_RMS {:.3} N",
        seconds * 1e6 / STEPS as f64,
        run.step_time_median_us,
        run.step_time_p99_us,
        run.step_time_max_us,
        run.fallbacks,
        watch.longest_fallback_run,
        mib(rss_first),
        mib(rss_last),
        mib(rss_last - rss_first),
        small_last - small_first,
        mib(live_first),
        mib(live_last),
        100.0 * (d1 / d0 - 1.0),
        run.metrics.mean_distance_error,
        first.mean_heading_error,
        last.mean_heading_error,
        run.metrics.f_rms,
    )
}

#[test]
#[ignore = "about 90 s: the hour in the step-locked mode, by hand (see the module docs)"]
fn one_hour_step_locked() {
    let (spec, weights, _) = setup();
    let mut c = Online::new(pretrained(&weights), &spec, &weights, OnlineConfig::default()).unwrap();
    let (run, watch, seconds) = soak(&mut c, None);
    let line = check("step-locked", &run, &watch, seconds);
    let stats = c.finish_learning().unwrap().learner;
    eprintln!("soak {line}\n  learner {stats:?}");
    assert!(stats.pairs as usize > STEPS - 100, "{stats:?}");
}

#[test]
fn one_hour_learner_thread() {
    let (spec, weights, _) = setup();
    // The deployed ring's wall-time slack at the soak's pace (see the module docs).
    let dt = std::time::Duration::from_millis(100);
    let capacity = learn::deploy::DEFAULT_CAPACITY * (dt.as_micros() / PACE.as_micros()) as usize;
    let mut c = Deployed::new(pretrained(&weights), &spec, &weights, OnlineConfig::default(), capacity).unwrap();
    let (run, watch, seconds) = soak(&mut c, Some(PACE));
    let line = check("learner thread", &run, &watch, seconds);
    let report = c.finish_learning().unwrap();
    let (thread, link) = (report.thread.expect("the learner thread did not panic"), report.link.unwrap());
    let lag = |from: usize, to: usize| watch.lag.iter().filter(|l| l.0 >= from && l.0 < to).map(|l| l.1).max().unwrap();
    eprintln!(
        "  learner lag (steps minus the version in use), largest: first 10 min {}, last 10 min {}",
        lag(0, WINDOW),
        lag(STEPS - WINDOW, STEPS)
    );
    eprintln!("soak {line}\n  ring {capacity} samples\n  thread {thread:?}\n  link {link:?}");
    // The learner kept up: nothing dropped, everything sent received, and it
    // was still publishing (and the controller applying) in the last ten minutes.
    assert_eq!(link.samples_dropped, 0, "{link:?}");
    assert_eq!(link.samples_sent, STEPS as u64);
    assert_eq!(thread.samples, link.samples_sent);
    assert_eq!(link.weights_rejected, 0, "{link:?}");
    let at_last_window = watch.version_at_last_window.unwrap();
    assert!(link.weights_version > at_last_window, "no weights applied in the last ten minutes: {link:?}");
}
