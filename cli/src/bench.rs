//! `asv bench`: the paper's closed loop on the generated solver (active-set QP,
//! and Clarabel on the dense condensed and on the sparse multiple-shooting QP)
//! and on the generic solver, for the nominal and the MLP spec, optionally at
//! other horizons, in one run: step time median, p99 and max, the
//! preparation/feedback split, heap allocations per step, and the ratios
//! between the solvers.
//!
//! Every solver runs the same loop (`closed_loop::run` on the paper's scenario,
//! seed 1). The step is timed, and its allocations counted, around
//! `Controller::step` only, which for a generated solver is the real-time
//! iteration itself.

use crate::controller::{self, QpChoice, SolverChoice};
use crate::failure::{bad, Failure};
use closed_loop::{Controller, RunOptions};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

/// Allocations made by this thread so far (the binary's counting allocator).
pub type AllocationCounter = fn() -> u64;

/// One solver on one spec.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRun {
    /// The spec file.
    pub spec: String,
    /// The horizon N (the spec's own, or a `--horizon` variant of it).
    pub horizon: usize,
    /// Whether the spec has the MLP residual.
    pub residual: bool,
    /// The weights file the residual ran with (`None`: zero weights, or no residual).
    pub weights: Option<String>,
    /// `"generated"` (compiled in, or from the solver cache for other specs),
    /// `"cached"` (the solver cache's library for a compiled-in spec) or `"generic"`.
    pub solver: &'static str,
    /// `"active_set"`, `"clarabel_dense"` (the condensed QP) or
    /// `"clarabel_sparse"` (the multiple-shooting QP).
    pub qp: &'static str,
    /// Steps measured.
    pub steps: usize,
    /// Step time median, p99 and max, microseconds.
    pub median_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Median preparation time (linearise, condense; before the measurement), us.
    pub prepare_us: Option<f64>,
    /// Median feedback time (the QP with the measurement), us.
    pub feedback_us: Option<f64>,
    /// Heap allocations per step, mean. `None` for the solver cache's library:
    /// it allocates through its own copy of the standard library, which the
    /// counting allocator of `asv` does not see (its step is `runtime::Mpc`'s,
    /// whose allocation-freedom `tests/tests/allocations.rs` checks).
    pub allocs_per_step: Option<f64>,
    /// Steps that fell back to the previous plan.
    pub fallbacks: u64,
}

/// The `asv bench` JSON.
#[derive(Clone, Debug, Serialize)]
pub struct Bench {
    /// Every run.
    pub runs: Vec<BenchRun>,
    /// Median step ratios, e.g. `"asv.toml: generic / generated active_set"`.
    pub ratios: BTreeMap<String, f64>,
}

/// What to bench.
pub struct BenchRequest<'a> {
    /// Specs (default: the MLP spec `asv.toml` and the nominal `specs/nominal.toml`).
    pub specs: &'a [PathBuf],
    /// Closed-loop steps per run.
    pub steps: usize,
    /// Residual weights for specs with a residual, when the file exists: one
    /// file for every spec, or one per spec.
    pub weights: &'a [PathBuf],
    /// `weights` is the default file, not the user's: a spec whose residual it
    /// does not fit (another network, another `[residual] newest`) runs with
    /// zero weights, with a note, instead of failing.
    pub default_weights: bool,
    /// Also run compiled-in specs through the solver cache's library.
    pub cached: bool,
    /// Horizons to bench each spec at (empty: the spec's own). A horizon other
    /// than the spec's runs a variant of it built into the solver cache.
    pub horizons: &'a [usize],
    /// Allocations of the current thread.
    pub allocations: AllocationCounter,
    /// Progress lines on standard error.
    pub progress: bool,
}

/// A controller whose steps are timed and whose allocations are counted.
struct Measured<'a> {
    inner: Box<dyn Controller>,
    count: AllocationCounter,
    times: &'a mut Vec<f64>,
    splits: &'a mut Vec<(f64, f64)>,
    allocations: &'a mut u64,
}

impl Controller for Measured<'_> {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), closed_loop::Error> {
        self.inner.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), closed_loop::Error> {
        let before = (self.count)();
        let start = Instant::now();
        let r = self.inner.step(x_ref, u_ref, x_hat, f);
        let elapsed = start.elapsed().as_secs_f64() * 1e6;
        *self.allocations += (self.count)() - before;
        // Pushed into storage reserved up front, outside the counted span.
        self.times.push(elapsed);
        if let Some((p, fb)) = self.inner.status().last_split {
            self.splits.push((p.as_secs_f64() * 1e6, fb.as_secs_f64() * 1e6));
        }
        r
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        self.inner.applied(x_hat, f);
    }
    fn status(&self) -> closed_loop::Status {
        self.inner.status()
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Runs every solver on every spec; the table is [`table`].
pub fn bench(req: &BenchRequest<'_>) -> Result<Bench, Failure> {
    if req.steps < 10 {
        return Err(bad("--steps must be at least 10"));
    }
    if !(req.weights.len() == 1 || req.weights.len() == req.specs.len()) {
        return Err(bad(format!(
            "--weights was given {} times for {} specs: give one file for every spec, or one per --spec in order",
            req.weights.len(),
            req.specs.len()
        )));
    }
    if let Some(n) = req.horizons.iter().find(|&&n| n < 2) {
        return Err(bad(format!("--horizon {n}: the horizon must be at least 2")));
    }
    let mut runs = Vec::new();
    for (i, spec_path) in req.specs.iter().enumerate() {
        let base = crate::learning::load_spec(spec_path)?;
        let residual = base.residual.is_some();
        let weights_path = &req.weights[if req.weights.len() == 1 { 0 } else { i }];
        let mut weights =
            if residual && weights_path.exists() { Some(crate::learning::load_weights(weights_path)?) } else { None };
        if let (true, Some(w), Some(layout)) = (req.default_weights, &weights, learn::dataset::layout_of(&base)) {
            if let Err(e) = w.check(&layout, &weights_path.display().to_string()) {
                eprintln!(
                    "asv bench: {}: zero residual weights (the default file does not fit: {e})",
                    spec_path.display()
                );
                weights = None;
            }
        }
        let own = [base.horizon];
        let horizons = if req.horizons.is_empty() { &own[..] } else { req.horizons };
        for &horizon in horizons {
            let spec = with_horizon(&base, horizon);
            let mut scenario = sim::scenario::Scenario::paper();
            // Timing only: the world steps at the spec's period (specs/coupled.toml's is 0.05 s).
            scenario.simulation.dt = spec.dt;
            scenario.simulation.duration = req.steps as f64 * scenario.simulation.dt;
            // Timing only: a spec of another layout runs the paper's world with its own thrusters.
            if spec.nu() != scenario.vessel.nu() {
                let matrix = Some(spec.thrust_matrix.to_vec());
                scenario.vessel.thrusters = Some(sim::vessel::Thrusters { matrix, layout: None });
            }
            for (solver, qp, solver_name, qp_name) in choices(&spec, horizon == base.horizon, req.cached) {
                let mut ctl = controller::for_spec(&spec, solver, qp)?;
                if let Some(w) = &weights {
                    ctl.set_weights(w, &weights_path.display().to_string())?;
                }
                if req.progress {
                    eprintln!(
                        "asv bench: {} on {} at N = {horizon} ({} steps)",
                        ctl.name(),
                        spec_path.display(),
                        req.steps
                    );
                }
                let (mut times, mut splits, mut allocations) =
                    (Vec::with_capacity(req.steps), Vec::with_capacity(req.steps), 0u64);
                let mut measured = Measured {
                    inner: ctl,
                    count: req.allocations,
                    times: &mut times,
                    splits: &mut splits,
                    allocations: &mut allocations,
                };
                let run = closed_loop::run(&spec, &scenario, &mut measured, RunOptions::default())?;
                let fallbacks = measured.status().fallbacks;
                times.sort_by(f64::total_cmp);
                let median_of = |mut v: Vec<f64>| {
                    v.sort_by(f64::total_cmp);
                    (!v.is_empty()).then(|| percentile(&v, 0.5))
                };
                runs.push(BenchRun {
                    spec: spec_path.display().to_string(),
                    horizon,
                    residual,
                    weights: weights.as_ref().map(|_| weights_path.display().to_string()),
                    solver: solver_name,
                    qp: qp_name,
                    steps: times.len(),
                    median_us: percentile(&times, 0.5),
                    p99_us: percentile(&times, 0.99),
                    max_us: *times.last().unwrap_or(&0.0),
                    prepare_us: median_of(splits.iter().map(|s| s.0).collect()),
                    feedback_us: median_of(splits.iter().map(|s| s.1).collect()),
                    allocs_per_step: (solver == SolverChoice::Generated && controller::is_compiled_in(&spec)
                        || solver == SolverChoice::Generic)
                        .then(|| allocations as f64 / run.t.len().max(1) as f64),
                    fallbacks,
                });
            }
        }
    }
    let mut ratios = BTreeMap::new();
    let mut keys: Vec<(String, usize)> = runs.iter().map(|r| (r.spec.clone(), r.horizon)).collect();
    keys.dedup();
    for (spec, horizon) in keys {
        let median = |solver: &str, qp: &str| {
            runs.iter()
                .find(|r| r.spec == spec && r.horizon == horizon && r.solver == solver && r.qp == qp)
                .map(|r| r.median_us)
        };
        let at = format!("{spec} N={horizon}");
        let fast = median("generated", "active_set");
        let (dense, sparse) = (median("generated", "clarabel_dense"), median("generated", "clarabel_sparse"));
        if let (Some(fast), Some(generic)) = (fast, median("generic", "clarabel_dense")) {
            ratios.insert(format!("{at}: generic / generated active_set"), generic / fast);
        }
        if let (Some(fast), Some(dense)) = (fast, dense) {
            ratios.insert(format!("{at}: generated clarabel_dense / generated active_set"), dense / fast);
        }
        if let (Some(fast), Some(sparse)) = (fast, sparse) {
            ratios.insert(format!("{at}: generated clarabel_sparse / generated active_set"), sparse / fast);
        }
        if let (Some(dense), Some(sparse)) = (dense, sparse) {
            ratios.insert(format!("{at}: generated clarabel_dense / generated clarabel_sparse"), dense / sparse);
        }
        if let (Some(fast), Some(cached)) = (fast, median("cached", "active_set")) {
            ratios.insert(format!("{at}: cached / generated active_set"), cached / fast);
        }
    }
    Ok(Bench { runs, ratios })
}

/// `spec` with the horizon `n` (itself when that is its own): its own name and
/// hash, so the solver cache builds it as a solver of its own.
pub fn with_horizon(spec: &codegen::Spec, n: usize) -> codegen::Spec {
    let mut s = spec.clone();
    if n != spec.horizon {
        s.horizon = n;
        s.name = format!("{}_n{n}", spec.name);
        s.semantic_hash = s.semantic_hash();
    }
    s
}

/// The runs of one spec at one horizon: (solver, QP, the JSON's names).
/// - A compiled-in spec runs the active set (not for a spec with soft state
///   bounds) and both Clarabel forms, then the generic solver (with `cached`,
///   also the active set from the solver cache).
/// - Any other spec runs from the solver cache: the active set and both
///   Clarabel forms (selected through the C ABI's QP codes, see
///   [`controller::loaded_qp`]); the generic solver only at the spec's own
///   horizon (`own`).
fn choices(spec: &codegen::Spec, own: bool, cached: bool) -> Vec<(SolverChoice, QpChoice, &'static str, &'static str)> {
    // The active set handles input bounds only.
    let active_set = spec.state_bounds.is_none();
    let mut c = Vec::new();
    if active_set {
        c.push((SolverChoice::Generated, QpChoice::ActiveSet, "generated", "active_set"));
    }
    if controller::is_compiled_in(spec) && cached && active_set {
        c.push((SolverChoice::Cached, QpChoice::ActiveSet, "cached", "active_set"));
    }
    c.push((SolverChoice::Generated, QpChoice::ClarabelDense, "generated", "clarabel_dense"));
    c.push((SolverChoice::Generated, QpChoice::ClarabelSparse, "generated", "clarabel_sparse"));
    if own {
        c.push((SolverChoice::Generic, QpChoice::Spec, "generic", "clarabel_dense"));
    }
    c
}

/// The bench as a table.
pub fn table(b: &Bench) -> String {
    let mut s = format!(
        "  {:<20} {:>4} {:<9} {:<15} {:>10} {:>10} {:>10} {:>11} {:>11} {:>12}\n",
        "spec", "N", "solver", "qp", "median us", "p99 us", "max us", "prepare us", "feedback us", "allocs/step"
    );
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    for r in &b.runs {
        let spec = if r.weights.is_some() { format!("{} (weights)", r.spec) } else { r.spec.clone() };
        s.push_str(&format!(
            "  {:<20} {:>4} {:<9} {:<15} {:>10.1} {:>10.1} {:>10.1} {:>11} {:>11} {:>12}\n",
            spec,
            r.horizon,
            r.solver,
            r.qp,
            r.median_us,
            r.p99_us,
            r.max_us,
            opt(r.prepare_us),
            opt(r.feedback_us),
            opt(r.allocs_per_step)
        ));
    }
    for (k, v) in &b.ratios {
        s.push_str(&format!("  {k}: {v:.3}x\n"));
    }
    s
}
