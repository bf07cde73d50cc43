//! `asv`: experiments and tools over the generated ASV solvers.
//!
//! Exit codes: 0 success, 1 a run failed, 2 bad input (arguments, spec, scenario).

mod bench;
mod controller;
mod diagnosis;
mod failure;
mod import;
mod learning;
mod solve;
mod track;

use clap::{Parser, Subcommand};
use controller::{QpChoice, SolverChoice};
use failure::{fail, Failure};
use std::path::PathBuf;
use std::process::ExitCode;

/// Counts heap allocations per thread, for `asv bench`'s allocations per step.
/// The cost is one thread-local increment per allocation.
mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    }

    pub struct Counting;

    // SAFETY: every call is forwarded to the system allocator unchanged.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: the caller's `layout` contract (non-zero size) is passed on unchanged.
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: `ptr` came from this allocator, i.e. from `System`, with this `layout`.
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: `ptr` came from `System` with `layout`, and the caller's
            // `new_size` contract is passed on unchanged.
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }

    /// Allocations this thread has made.
    pub fn allocations() -> u64 {
        ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
    }
}

#[global_allocator]
static ALLOCATOR: counting::Counting = counting::Counting;

#[derive(Parser)]
#[command(name = "asv", version, about = "Closed-loop experiments and tools for the generated ASV MPC")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Benchmark the closed loop: generated solver (active set; Clarabel dense and sparse) against
    /// the generic solver, on the nominal and the MLP spec, in one run.
    Bench(BenchArgs),
    /// Run the MPC of a spec against the simulator following the paper's sinusoid.
    Track(track::TrackArgs),
    /// Record a pretraining dataset: simulator runs over disturbance combinations
    /// (excitations of eq. 32 and nominal-MPC tracking), in parallel.
    Dataset(DatasetArgs),
    /// Pretrain the spec's residual network on recordings (eq. 17-19, Adam).
    Train(TrainArgs),
    /// Controllers on the same scenario and disturbance seeds (the paper's experiment by default),
    /// at equal thrust with --effort-sweep, over a scenario suite with --suite.
    Compare(CompareArgs),
    /// Solve one optimal-control instance (JSON) and write its solution (JSON).
    Solve(SolveArgs),
    /// Locate where a recording and a model differ, name the physics the model left out,
    /// write the patched model, and show the fit improve (report, plots, JSON).
    Diagnose(DiagnoseArgs),
    /// Drive the simulator with excitation inputs (eq. 32) and write the recording.
    Excite(ExciteArgs),
    /// Turn a vessel's own log (any CSV columns and units, through a TOML map) into
    /// recordings for diagnose, dataset and train.
    Import(import::ImportArgs),
}

/// `asv bench`'s arguments.
#[derive(clap::Args)]
struct BenchArgs {
    /// A spec to bench (repeatable; default: asv.toml and specs/nominal.toml).
    #[arg(long)]
    pub spec: Vec<PathBuf>,
    /// Closed-loop steps per solver (of the paper's scenario, 10 Hz).
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
    /// Residual weights for specs with a residual (used when the file exists):
    /// one file for every spec, or one per --spec, in the same order. Default:
    /// weights/paper.safetensors for the specs whose residual it fits, zero
    /// weights for the others (with a note).
    #[arg(long)]
    pub weights: Vec<PathBuf>,
    /// Also run each compiled-in spec's generated solver from the solver
    /// cache (the shared library `asv` builds for other specs), to compare.
    #[arg(long)]
    pub cached: bool,
    /// Bench each spec at this horizon N instead of its own (repeatable:
    /// `--horizon 20 --horizon 40 --horizon 80`). A horizon other than the
    /// spec's runs a variant of it from the solver cache (built on first use,
    /// about a minute each).
    #[arg(long)]
    pub horizon: Vec<usize>,
    /// Also write the results as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// No progress lines.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `asv dataset`'s arguments.
#[derive(clap::Args)]
struct DatasetArgs {
    /// The recipe (TOML, `[dataset]`; default: the built-in one, = datasets/paper.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The tracking runs' controller spec.
    #[arg(long, default_value = "specs/nominal.toml")]
    pub spec: PathBuf,
    /// Base scenario (vessel, timing); disturbances are drawn per run.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Output folder: run_NNNN.csv and dataset.json.
    #[arg(long, default_value = "out/dataset")]
    pub out: PathBuf,
    /// The tracking runs' solver: `generated` (compiled in, else built into the
    /// solver cache on first use, about a minute), `cached`, or `generic` (no
    /// compilation, several times slower per step).
    #[arg(long, value_enum, default_value_t = SolverChoice::Generated)]
    pub solver: SolverChoice,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `asv train`'s arguments.
#[derive(clap::Args)]
struct TrainArgs {
    /// The controller spec; its [residual] fixes the network.
    #[arg(long, default_value = "asv.toml")]
    pub spec: PathBuf,
    /// Data folders (an `asv dataset` output, or any folder of recordings); repeatable.
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Training settings (TOML, `[train]`); default: 3000 epochs, batch 32, 1e-4 -> 1e-7.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A short run for demos and tests (40 epochs, 1e-3 -> 1e-5).
    #[arg(long, conflicts_with = "config")]
    pub quick: bool,
    /// Epochs (overrides the config).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The weights file to write; the loss curve and report go beside it.
    #[arg(long, default_value = "out/weights.safetensors")]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `asv excite`'s arguments.
#[derive(clap::Args)]
struct ExciteArgs {
    /// Scenario file (default: the paper's).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// `random` (fresh uniform command each period), `walk` (random walk
    /// through B+), or `campaign` (an identification campaign for `asv
    /// diagnose`: the random walk with a per-thruster dither for the first
    /// two thirds of --duration, then tracking the scenario's sinusoid with
    /// a simple feedback controller, as `sim::campaign`).
    #[arg(long, value_enum, default_value_t = ExciteKind::Walk)]
    pub kind: ExciteKind,
    /// Simulated seconds.
    #[arg(long, default_value_t = 120.0)]
    pub duration: f64,
    /// Seed of the excitation (the scenario's seeds the disturbances).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Thrust bound, N.
    #[arg(long, default_value_t = 6.0)]
    pub bound: f64,
    /// A controller spec whose thrust matrix the excitation allocates through
    /// (its thruster count must be the scenario vessel's). Default: the
    /// scenario's nominal layout (the paper's eq. 2 with a = 0.45 m, b = 0.90 m
    /// for the paper's vessel, a `[vessel.thrusters]` layout's own B otherwise).
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Standard deviation (N) of a dither in the null space of B added to
    /// `random` and `walk` (2 s correlation time): moves redundant thrusters
    /// against each other without changing the body force, only where the
    /// layout has more thrusters than independent directions. 0 = off.
    #[arg(long, default_value_t = 0.0)]
    pub null_dither: f64,
    /// The recording to write.
    #[arg(long, default_value = "out/excite.csv")]
    pub out: PathBuf,
}

/// `asv solve`'s arguments.
#[derive(clap::Args)]
struct SolveArgs {
    /// The controller's spec (model, weights, horizon, dt, bounds).
    #[arg(long, default_value = "asv.toml")]
    pub spec: PathBuf,
    /// The instance: q0, reference.states, reference.inputs, optional guess and parameters.
    #[arg(long)]
    pub instance: PathBuf,
    /// `converged`: SQP with line search to the tolerance; `rti`: one real-time iteration.
    #[arg(long, value_enum, default_value_t = Mode::Converged)]
    pub mode: Mode,
    /// Which solver.
    #[arg(long, value_enum, default_value_t = SolverChoice::Generated)]
    pub solver: SolverChoice,
    /// QP solver of the generated solver.
    #[arg(long, value_enum, default_value_t = QpChoice::Spec)]
    pub qp: QpChoice,
    /// KKT tolerance of the converged mode.
    #[arg(long, default_value_t = 1e-9)]
    pub tol: f64,
    /// Iteration limit of the converged mode (Gauss-Newton converges linearly, slowly
    /// when the optimal residuals are large).
    #[arg(long, default_value_t = 300)]
    pub max_iterations: usize,
    /// Where to write the solution (default: standard output).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Residual weights (safetensors); overrides the instance's `weights`.
    #[arg(long)]
    pub weights: Option<PathBuf>,
}

/// `asv diagnose`'s arguments.
#[derive(clap::Args)]
struct DiagnoseArgs {
    /// The model: an asv.toml spec, with as many thrusters as the recording has command columns.
    #[arg(long)]
    pub model: PathBuf,
    /// The training recording (CSV: t,x,y,psi,u,v,r,f1,...,fK; the paper's vessel: f1,f2,f3,f4), at least 60 s.
    #[arg(long)]
    pub recording: PathBuf,
    /// A held-out recording the fit before and after is measured on (at least 20 s).
    #[arg(long)]
    pub heldout: Option<PathBuf>,
    /// Output folder: report.md, diagnosis.json, the patched model, plots. Replaced as a whole.
    #[arg(long, default_value = "out/diagnose")]
    pub out: PathBuf,
    /// Also write the diagnosis JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// No progress display.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `asv compare`'s arguments.
#[derive(clap::Args)]
struct CompareArgs {
    /// The learning controller's spec.
    #[arg(long, default_value = "asv.toml")]
    pub spec: PathBuf,
    /// Residual weights (safetensors).
    #[arg(long, default_value = "weights/paper.safetensors")]
    pub weights: PathBuf,
    /// Scenario file (default: the paper's).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// How many disturbance seeds (consecutive, from --first-seed).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// The first seed.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Folder for the plots.
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
    /// Also write the comparison as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also run `online`: the pretrained MPC with the online disturbance estimate
    /// (by default the network's output bias follows what it leaves unexplained, a
    /// disturbance estimate, not the paper's Algorithm 1; `--online-preset paper`
    /// is Algorithm 1's Adam updates). Step-locked, so it reproduces bit for bit.
    #[arg(long)]
    pub online: bool,
    /// With --online: the settings (`default`: the output-bias disturbance
    /// estimate; `paper`: Algorithm 1, Adam at learning rate 3e-7).
    #[arg(long, value_enum, default_value_t = OnlinePreset::Default)]
    pub online_preset: OnlinePreset,
    /// With --online: an `[online]` table of settings, replacing the preset's.
    #[arg(long, value_name = "FILE")]
    pub online_config: Option<PathBuf>,
    /// With --online: the learning rate (overrides the preset's and the file's).
    #[arg(long)]
    pub online_lr: Option<f64>,
    /// The controllers, comma-separated, from: nominal (plain MPC), offset-free
    /// (output-bias disturbance estimate, no network), observer (Kalman filter with
    /// bias and wave oscillators, forecast in the plan), pretrained, online (the
    /// pretrained net with the output-bias estimate), net+observer, algorithm-1 (the
    /// paper's Adam updates). Default: nominal,pretrained, and online with --online.
    #[arg(long, value_delimiter = ',')]
    pub controllers: Vec<String>,
    /// Scale W_R by each factor (comma-separated) for every controller and run them
    /// all again at each: the comparison at equal thrust (one solver per scale,
    /// built into the solver cache on first use).
    #[arg(long, value_delimiter = ',', value_name = "S1,S2,...")]
    pub effort_sweep: Vec<f64>,
    /// With --effort-sweep: the F_RMS levels (N) to compare at; default a 0.1 N grid.
    #[arg(long, value_delimiter = ',')]
    pub levels: Vec<f64>,
    /// Turn the scenario's sensor noise on ([noise] enabled = true).
    #[arg(long)]
    pub noise: bool,
    /// Run every scenario of a suite folder (its `suite.toml`, e.g. scenarios/suite)
    /// instead of one scenario, each on --seeds seeds from its own seed; prints a
    /// table per scenario and the mean.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scenario", "first_seed"])]
    pub suite: Option<PathBuf>,
    /// With --suite: `scoring` (the scenarios nothing was tuned on), `tuning` or `all`.
    #[arg(long, value_enum, default_value_t = SuiteSet::Scoring, requires = "suite")]
    pub suite_set: SuiteSet,
    /// An `[observer]` table of the observer's settings (default: documented in
    /// closed_loop::observer::ObserverConfig).
    #[arg(long, value_name = "FILE")]
    pub observer_config: Option<PathBuf>,
    /// The solver of every controller: `generated` (compiled in, else built into
    /// the solver cache on first use, about a minute per spec and effort scale),
    /// `cached`, or `generic` (no compilation, several times slower per step; not
    /// for `observer` and `net+observer`, whose forecast needs a generated solver).
    #[arg(long, value_enum, default_value_t = SolverChoice::Generated)]
    pub solver: SolverChoice,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Mode {
    Converged,
    Rti,
}

/// Which scenarios of a suite `asv compare --suite` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum SuiteSet {
    /// The scenarios nothing was tuned on (`tuning = false` in suite.toml).
    Scoring,
    /// The tuning set.
    Tuning,
    /// Every scenario.
    All,
}

/// Online learning settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum OnlinePreset {
    /// `learn::online::OnlineConfig::default()`: the network's output bias follows
    /// what it leaves unexplained (a world-frame disturbance estimate, 5 s time
    /// constant); not the paper's Algorithm 1.
    Default,
    /// The paper's Algorithm 1: Adam on every layer, learning rate 3e-7.
    Paper,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ExciteKind {
    Random,
    Walk,
    Campaign,
}

/// F_RMS by frequency band, as `asv track` and `asv compare` print it.
pub(crate) fn thrust_split(bands: &[f64; 3]) -> String {
    let [lo, hi] = sim::metrics::THRUST_BAND_EDGES_HZ;
    format!(
        "F_RMS by frequency: {:.3} N below {lo} Hz (holding the path), {:.3} N at {lo}-{hi} Hz (the wave band), {:.3} N above",
        bands[0], bands[1], bands[2]
    )
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Diagnose(args) => diagnose(args),
        Command::Excite(args) => excite(args),
        Command::Solve(args) => solve(args),
        Command::Dataset(args) => dataset(args),
        Command::Train(args) => train(args),
        Command::Bench(args) => bench(args),
        Command::Compare(args) => compare(args),
        Command::Track(args) => track::command(args),
        Command::Import(args) => import::command(args),
    }
}

pub(crate) fn learning_fail(f: Failure) -> ExitCode {
    f.report()
}

/// Writes `value` as pretty JSON to `path` (when given) and says so.
pub(crate) fn write_json(path: Option<&std::path::Path>, value: &impl serde::Serialize) -> ExitCode {
    let Some(path) = path else { return ExitCode::SUCCESS };
    let text = serde_json::to_string_pretty(value).unwrap_or_default();
    if let Err(e) = std::fs::write(path, text + "\n") {
        return fail(1, &format!("{}: {e}", path.display()));
    }
    println!("  wrote {}", path.display());
    ExitCode::SUCCESS
}

/// Runs `asv bench`.
fn bench(args: BenchArgs) -> ExitCode {
    let BenchArgs { spec, steps, weights, cached, horizon, json, quiet } = args;
    let specs =
        if spec.is_empty() { vec![PathBuf::from("asv.toml"), PathBuf::from("specs/nominal.toml")] } else { spec };
    let default_weights = weights.is_empty();
    let weights = if default_weights { vec![PathBuf::from("weights/paper.safetensors")] } else { weights };
    let req = bench::BenchRequest {
        specs: &specs,
        steps,
        weights: &weights,
        default_weights,
        cached,
        horizons: &horizon,
        allocations: counting::allocations,
        progress: !quiet,
    };
    match bench::bench(&req) {
        Ok(b) => {
            print!("{}", bench::table(&b));
            write_json(json.as_deref(), &b)
        }
        Err(f) => learning_fail(f),
    }
}

/// Runs `asv dataset`.
fn dataset(args: DatasetArgs) -> ExitCode {
    let DatasetArgs { config, spec, scenario, out, solver, quiet } = args;
    let t0 = std::time::Instant::now();
    match learning::dataset(config.as_deref(), &spec, scenario.as_deref(), &out, solver, !quiet) {
        Ok((m, dt)) => {
            // Every run is recorded at the spec's period (checked against the scenario's).
            let samples: f64 = (m.config.duration / dt).round() * m.runs.len() as f64;
            println!(
                "asv dataset: {} runs ({:.0} samples, seeds {}..{}) in {:.1} s, written to {}",
                m.runs.len(),
                samples,
                m.scenario_seeds.first().copied().unwrap_or(0),
                m.scenario_seeds.last().copied().unwrap_or(0),
                t0.elapsed().as_secs_f64(),
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(f) => learning_fail(f),
    }
}

/// Runs `asv train`.
fn train(args: TrainArgs) -> ExitCode {
    let TrainArgs { spec, data, config, quick, epochs, seed, out, quiet } = args;
    let req = learning::TrainRequest {
        spec: &spec,
        data: &data,
        config: config.as_deref(),
        quick,
        epochs,
        seed,
        out: &out,
        progress: !quiet,
    };
    match learning::train(&req) {
        Ok(s) => {
            let r = &s.report;
            println!(
                "asv train: {} recordings, {} training and {} validation pairs (built in {:.1} s)",
                s.recordings, r.train_pairs, r.validation_pairs, s.dataset_seconds
            );
            println!(
                "  {} epochs in {:.1} s, {:.0} samples/s (batch {}); kept epoch {}",
                s.config.epochs, r.seconds, r.samples_per_second, s.config.batch, r.best_epoch
            );
            let fmt = |v: &[f64]| v.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(" / ");
            println!(
                "  validation RMS (surge m/s^2 / sway m/s^2 / yaw rad/s^2): nominal {} -> trained {}",
                fmt(&r.validation_rms_nominal),
                fmt(&r.validation_rms_trained)
            );
            if let Some(c) = s.cancelled_thrust_gain.filter(|c| *c > learning::CANCELLED_THRUST_WARNING) {
                eprintln!(
                    "asv train: warning: the net cancels {:.0} % of the model's thrust gain through the newest thrusts, so the plan \
                     keeps {:.0} % of its authority and the closed loop will suffer. A thruster lag the spec lacks teaches \
                     a net this: identify it (asv diagnose) and set [parameters] actuator_lag in the spec, or [train] \
                     actuator_lag; or leave the thrusts out of [residual] newest.",
                    100.0 * c,
                    100.0 * (1.0 - c).max(0.0)
                );
            }
            for f in &s.files {
                println!("  wrote {}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(f) => learning_fail(f),
    }
}

/// Runs `asv excite`.
fn excite(args: ExciteArgs) -> ExitCode {
    let ExciteArgs { scenario, kind, duration, seed, bound, spec, null_dither, out } = args;
    let sc = match &scenario {
        None => sim::scenario::Scenario::paper(),
        Some(p) => match sim::scenario::Scenario::load(p) {
            Ok(s) => s,
            Err(e) => return fail(2, &e.to_string()),
        },
    };
    if !(duration > 0.0 && duration <= sim::scenario::MAX_DURATION && bound > 0.0 && bound.is_finite()) {
        return fail(2, "--duration (at most 86400 s, one day) and --bound must be positive");
    }
    if !(null_dither >= 0.0 && null_dither.is_finite()) {
        return fail(2, "--null-dither must be a finite standard deviation >= 0 N");
    }
    // The experimenter's thrust matrix: the spec's, else the scenario's nominal layout.
    let b = match &spec {
        None => sc.vessel.nominal_thrust_matrix(),
        Some(p) => {
            let name = p.display().to_string();
            let parsed = match std::fs::read_to_string(p) {
                Ok(src) => match codegen::Spec::parse(&src, &name) {
                    Ok(s) => s,
                    Err(errors) => {
                        eprint!("{}", errors.render());
                        return ExitCode::from(2);
                    }
                },
                Err(e) => return fail(2, &format!("{name}: {e}")),
            };
            if let Err(e) = closed_loop::check_thrusters(&parsed, &sc) {
                let against = scenario.as_ref().map_or("the paper's scenario".to_string(), |p| p.display().to_string());
                return fail(2, &format!("{name} against {against}: {e}"));
            }
            parsed.thrust_matrix
        }
    };
    if kind == ExciteKind::Campaign && duration < 10.0 * sc.simulation.dt {
        return fail(2, "--kind campaign needs a --duration of at least 10 control periods");
    }
    let recording = match kind {
        ExciteKind::Campaign => {
            let excitation = (duration * 2.0 / 3.0 / sc.simulation.dt).round() * sc.simulation.dt;
            let campaign = sim::campaign::Campaign {
                excitation,
                tracking: duration - excitation,
                bound,
                seed,
                thrust_matrix: Some(b),
            };
            Ok(sim::campaign::record(&sc, &campaign))
        }
        ExciteKind::Random | ExciteKind::Walk => {
            let ex_kind =
                if kind == ExciteKind::Walk { sim::excitation::Kind::WALK } else { sim::excitation::Kind::Random };
            let mut ex = sim::excitation::Excitation::new(ex_kind, &b, bound, seed);
            if null_dither > 0.0 {
                ex = ex.with_null_dither(&b, null_dither, 2.0, seed.wrapping_add(0xd1_7e));
            }
            sim::excitation::record_with(&sc, ex, duration)
        }
    };
    let recording = match recording {
        Ok(r) => r,
        Err(e) => return fail(2, &e.to_string()),
    };
    let (steps, dt) = (recording.samples.len(), recording.dt);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Err(e) = std::fs::create_dir_all(dir) {
            return fail(1, &format!("{}: {e}", dir.display()));
        }
    }
    match recording.save(&out) {
        Ok(()) => {
            println!("asv excite: {steps} samples of {dt} s written to {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => fail(1, &e.to_string()),
    }
}

/// Runs `asv solve`.
fn solve(args: SolveArgs) -> ExitCode {
    let SolveArgs { spec, instance, mode, solver, qp, tol, max_iterations, json, weights } = args;
    let spec_name = spec.display().to_string();
    let parsed = match std::fs::read_to_string(&spec) {
        Ok(src) => match codegen::Spec::parse(&src, &spec_name) {
            Ok(s) => s,
            Err(errors) => {
                eprint!("{}", errors.render());
                return ExitCode::from(2);
            }
        },
        Err(e) => return fail(2, &format!("{spec_name}: {e}")),
    };
    let text = match std::fs::read_to_string(&instance) {
        Ok(t) => t,
        Err(e) => return fail(2, &format!("{}: {e}", instance.display())),
    };
    let (_, problem) = match solve::Instance::parse(&text, &instance.display().to_string(), &parsed) {
        Ok(x) => x,
        Err(e) => return fail(2, &e.to_string()),
    };
    if !(tol > 0.0 && tol.is_finite()) {
        return fail(2, "--tol must be positive");
    }
    let options =
        solve::SolveOptions { converged: mode == Mode::Converged, tolerance: tol, max_iterations, solver, qp, weights };
    match solve::solve(&parsed, &problem, &options) {
        Ok(sol) => {
            let text = match serde_json::to_string_pretty(&sol) {
                Ok(t) => t + "\n",
                Err(e) => return fail(1, &e.to_string()),
            };
            match &json {
                Some(path) => {
                    if let Err(e) = std::fs::write(path, &text) {
                        return fail(1, &format!("{}: {e}", path.display()));
                    }
                    eprintln!(
                        "asv solve: {} after {} iterations, cost {:.6e}, KKT {:.1e}/{:.1e}/{:.1e}/{:.1e}",
                        sol.status,
                        sol.iterations,
                        sol.cost,
                        sol.kkt.stationarity,
                        sol.kkt.equality,
                        sol.kkt.inequality,
                        sol.kkt.complementarity
                    );
                }
                None => print!("{text}"),
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail(2, &e.to_string()),
    }
}

/// Runs `asv diagnose`.
fn diagnose(args: DiagnoseArgs) -> ExitCode {
    let DiagnoseArgs { model, recording, heldout, out, json, quiet } = args;
    let req = diagnosis::Request {
        model: &model,
        recording: &recording,
        heldout: heldout.as_deref(),
        out: &out,
        json: json.as_deref(),
        progress: !quiet,
    };
    match diagnosis::run(&req) {
        Ok((analysis, written)) => {
            print!("{}", diagnosis::summary(&analysis, &written));
            ExitCode::SUCCESS
        }
        Err(f) => f.report(),
    }
}

/// Runs `asv compare`.
fn compare(args: CompareArgs) -> ExitCode {
    let CompareArgs {
        spec,
        weights,
        scenario,
        seeds,
        first_seed,
        out,
        json,
        online,
        online_preset,
        online_config,
        online_lr,
        controllers,
        effort_sweep,
        levels,
        noise,
        suite,
        suite_set,
        observer_config,
        solver,
        quiet,
    } = args;
    let cfg = match learning::online_config(online_preset == OnlinePreset::Paper, online_config.as_deref(), online_lr) {
        Ok(c) => c,
        Err(f) => return learning_fail(f),
    };
    let kinds = if controllers.is_empty() {
        let mut k = vec![learning::Kind::Nominal, learning::Kind::Pretrained];
        if online {
            k.push(learning::Kind::Online);
        }
        Ok(k)
    } else {
        controllers.iter().map(|c| learning::Kind::parse(c.trim())).collect::<Result<Vec<_>, _>>()
    };
    let kinds = match kinds {
        Ok(k) => k,
        Err(e) => return learning_fail(learning::bad(format!("--controllers: {e}"))),
    };
    let observer = match learning::observer_config(observer_config.as_deref()) {
        Ok(c) => c,
        Err(f) => return learning_fail(f),
    };
    let req = learning::CompareRequest {
        spec: &spec,
        weights: &weights,
        scenario: scenario.as_deref(),
        noise,
        seeds,
        first_seed,
        out: &out,
        progress: !quiet,
        online_given: online || kinds.contains(&learning::Kind::Online),
        kinds,
        online: cfg,
        observer,
        effort_sweep,
        levels,
        solver,
    };
    if let Some(dir) = &suite {
        let set = match suite_set {
            SuiteSet::Scoring => "scoring",
            SuiteSet::Tuning => "tuning",
            SuiteSet::All => "all",
        };
        return match learning::compare_suite(&req, dir, set) {
            Ok((c, files)) => {
                print!("{}", learning::suite_table(&c));
                for f in &files {
                    println!("  wrote {}", f.display());
                }
                write_json(json.as_deref(), &c)
            }
            Err(f) => learning_fail(f),
        };
    }
    match learning::compare(&req) {
        Ok((c, files)) => {
            print!("{}", learning::table(&c));
            for f in &files {
                println!("  wrote {}", f.display());
            }
            write_json(json.as_deref(), &c)
        }
        Err(f) => learning_fail(f),
    }
}
