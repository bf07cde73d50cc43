//! `asv`: experiments and tools over the generated ASV solvers.
//!
//! Exit codes: 0 success, 1 a run failed, 2 bad input (arguments, spec, scenario).

mod bench;
mod controller;
mod diagnosis;
mod learning;
mod solve;
mod track;

use clap::{Parser, Subcommand};
use controller::{QpChoice, SolverChoice};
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
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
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
    /// Benchmark the closed loop: generated solver (active set; Clarabel) against
    /// the generic solver, on the nominal and the MLP spec, in one run.
    Bench {
        /// A spec to bench (repeatable; default: asv.toml and specs/nominal.toml).
        #[arg(long)]
        spec: Vec<PathBuf>,
        /// Closed-loop steps per solver (of the paper's scenario, 10 Hz).
        #[arg(long, default_value_t = 300)]
        steps: usize,
        /// Residual weights for specs with a residual (used when the file exists).
        #[arg(long, default_value = "weights/paper.safetensors")]
        weights: PathBuf,
        /// Also run each compiled-in spec's generated solver from the solver
        /// cache (the shared library `asv` builds for other specs), to compare.
        #[arg(long)]
        cached: bool,
        /// Also write the results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// No progress lines.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run the MPC of a spec against the simulator following the paper's sinusoid.
    Track {
        /// The controller's spec.
        #[arg(long, default_value = "asv.toml")]
        spec: PathBuf,
        /// Scenario file (default: the paper's: Table I "Sim" vessel, waves, wind, current).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Simulated seconds (default: the scenario's, 180 s for the paper's).
        #[arg(long)]
        duration: Option<f64>,
        /// Seed of the disturbances and the start offset (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Folder for the recording and the plots.
        #[arg(long, default_value = "out/track")]
        out: PathBuf,
        /// Also write the metrics as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Which solver.
        #[arg(long, value_enum, default_value_t = SolverChoice::Generated)]
        solver: SolverChoice,
        /// QP solver of the generated controller.
        #[arg(long, value_enum, default_value_t = QpChoice::Spec)]
        qp: QpChoice,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
        /// Write the instance of every failed control step as `DIR/step_<k>.json` (see `asv solve`).
        #[arg(long, value_name = "DIR")]
        dump: Option<PathBuf>,
        /// With --dump: write every step's instance, not only failed ones.
        #[arg(long, requires = "dump")]
        dump_all: bool,
        /// `nominal`: the spec's model alone (a residual runs with zero weights);
        /// `pretrained`: with the residual weights of --weights; `online`:
        /// pretrained, and learning online (Algorithm 1).
        #[arg(long, value_enum, default_value_t = ControllerKind::Nominal)]
        controller: ControllerKind,
        /// With --controller online: where the learner runs.
        #[arg(long, value_enum, default_value_t = LearnerMode::Thread)]
        learner: LearnerMode,
        /// With --controller online: the settings (`paper`: learning rate 3e-7).
        #[arg(long, value_enum, default_value_t = OnlinePreset::Default)]
        online_preset: OnlinePreset,
        /// With --controller online: an `[online]` table of settings (see
        /// `learn::online::OnlineConfig`), replacing the preset's.
        #[arg(long, value_name = "FILE")]
        online_config: Option<PathBuf>,
        /// With --controller online: the learning rate (overrides the preset's and the file's).
        #[arg(long)]
        online_lr: Option<f64>,
        /// Pace the loop at the wall clock, one step per control period, as on the
        /// vessel (for timing with a learner thread; a 180 s run takes 180 s).
        #[arg(long)]
        realtime: bool,
        /// Residual weights (safetensors) for the pretrained controller.
        #[arg(long, default_value = "weights/paper.safetensors")]
        weights: PathBuf,
        /// The reference inputs: `model`, the least-cost thrust that keeps the
        /// controller's full model on the path (force terms, parameters such as
        /// an identified current or wind, the residual); `table-i`, inverse
        /// dynamics of the mass, damping and thrust matrix only (as `asv compare`).
        #[arg(long, value_enum, default_value_t = FeedforwardChoice::Model)]
        feedforward: FeedforwardChoice,
        /// Do not compensate the spec's `input_delay` and `actuator_lag`
        /// parameters (by default the controller plans from the state its
        /// command will act on).
        #[arg(long)]
        no_compensation: bool,
        /// Run nominal MPC until this time, then the pretrained one (Fig. 6).
        #[arg(long, value_name = "SECONDS")]
        switch_at: Option<f64>,
    },
    /// Record a pretraining dataset: simulator runs over disturbance combinations
    /// (excitations of eq. 32 and nominal-MPC tracking), in parallel.
    Dataset {
        /// The recipe (TOML, `[dataset]`; default: the built-in one, = datasets/paper.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The tracking runs' controller spec.
        #[arg(long, default_value = "specs/nominal.toml")]
        spec: PathBuf,
        /// Base scenario (vessel, timing); disturbances are drawn per run.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Output folder: run_NNNN.csv and dataset.json.
        #[arg(long, default_value = "out/dataset")]
        out: PathBuf,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Pretrain the spec's residual network on recordings (eq. 17-19, Adam).
    Train {
        /// The controller spec; its [residual] fixes the network.
        #[arg(long, default_value = "asv.toml")]
        spec: PathBuf,
        /// Data folders (an `asv dataset` output, or any folder of recordings); repeatable.
        #[arg(long, required = true)]
        data: Vec<PathBuf>,
        /// Training settings (TOML, `[train]`); default: 3000 epochs, batch 32, 1e-4 -> 1e-7.
        #[arg(long)]
        config: Option<PathBuf>,
        /// A short run for demos and tests (40 epochs, 1e-3 -> 1e-5).
        #[arg(long, conflicts_with = "config")]
        quick: bool,
        /// Epochs (overrides the config).
        #[arg(long)]
        epochs: Option<usize>,
        /// Seed (overrides the config).
        #[arg(long)]
        seed: Option<u64>,
        /// The weights file to write; the loss curve and report go beside it.
        #[arg(long, default_value = "out/weights.safetensors")]
        out: PathBuf,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Nominal against pretrained MPC on the same scenario and disturbance seeds: one table.
    Compare {
        /// The learning controller's spec.
        #[arg(long, default_value = "asv.toml")]
        spec: PathBuf,
        /// Residual weights (safetensors).
        #[arg(long, default_value = "weights/paper.safetensors")]
        weights: PathBuf,
        /// Scenario file (default: the paper's).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// How many disturbance seeds (consecutive, from --first-seed).
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// The first seed.
        #[arg(long, default_value_t = 1)]
        first_seed: u64,
        /// Folder for the plots.
        #[arg(long, default_value = "out/compare")]
        out: PathBuf,
        /// Also write the comparison as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Also run the pretrained MPC with online learning (Algorithm 1, step-locked,
        /// so the comparison reproduces bit for bit).
        #[arg(long)]
        online: bool,
        /// With --online: the settings (`paper`: learning rate 3e-7).
        #[arg(long, value_enum, default_value_t = OnlinePreset::Default)]
        online_preset: OnlinePreset,
        /// With --online: an `[online]` table of settings, replacing the preset's.
        #[arg(long, value_name = "FILE")]
        online_config: Option<PathBuf>,
        /// With --online: the learning rate (overrides the preset's and the file's).
        #[arg(long)]
        online_lr: Option<f64>,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Solve one optimal-control instance (JSON) and write its solution (JSON).
    Solve {
        /// The controller's spec (model, weights, horizon, dt, bounds).
        #[arg(long, default_value = "asv.toml")]
        spec: PathBuf,
        /// The instance: q0, reference.states, reference.inputs, optional guess and parameters.
        #[arg(long)]
        instance: PathBuf,
        /// `converged`: SQP with line search to the tolerance; `rti`: one real-time iteration.
        #[arg(long, value_enum, default_value_t = Mode::Converged)]
        mode: Mode,
        /// Which solver.
        #[arg(long, value_enum, default_value_t = SolverChoice::Generated)]
        solver: SolverChoice,
        /// QP solver of the generated solver.
        #[arg(long, value_enum, default_value_t = QpChoice::Spec)]
        qp: QpChoice,
        /// KKT tolerance of the converged mode.
        #[arg(long, default_value_t = 1e-9)]
        tol: f64,
        /// Iteration limit of the converged mode (Gauss-Newton converges linearly, slowly
        /// when the optimal residuals are large).
        #[arg(long, default_value_t = 300)]
        max_iterations: usize,
        /// Where to write the solution (default: standard output).
        #[arg(long)]
        json: Option<PathBuf>,
        /// Residual weights (safetensors); overrides the instance's `weights`.
        #[arg(long)]
        weights: Option<PathBuf>,
    },
    /// Locate where a recording and a model differ, name the physics the model left out,
    /// write the patched model, and show the fit improve (report, plots, JSON).
    Diagnose {
        /// The model: an asv.toml spec with four thrusters.
        #[arg(long)]
        model: PathBuf,
        /// The training recording (CSV: t,x,y,psi,u,v,r,f1,f2,f3,f4), at least 60 s.
        #[arg(long)]
        recording: PathBuf,
        /// A held-out recording the fit before and after is measured on (at least 20 s).
        #[arg(long)]
        heldout: Option<PathBuf>,
        /// Output folder: report.md, diagnosis.json, the patched model, plots. Replaced as a whole.
        #[arg(long, default_value = "out/diagnose")]
        out: PathBuf,
        /// Also write the diagnosis JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// No progress display.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Drive the simulator with excitation inputs (eq. 32) and write the recording.
    Excite {
        /// Scenario file (default: the paper's).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// `random` (fresh uniform command each period), `walk` (random walk
        /// through B+), or `campaign` (an identification campaign for `asv
        /// diagnose`: the random walk with a per-thruster dither for the first
        /// two thirds of --duration, then tracking the scenario's sinusoid with
        /// a simple feedback controller, as `sim::campaign`).
        #[arg(long, value_enum, default_value_t = ExciteKind::Walk)]
        kind: ExciteKind,
        /// Simulated seconds.
        #[arg(long, default_value_t = 120.0)]
        duration: f64,
        /// Seed of the excitation (the scenario's seeds the disturbances).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Thrust bound, N.
        #[arg(long, default_value_t = 6.0)]
        bound: f64,
        /// The recording to write.
        #[arg(long, default_value = "out/excite.csv")]
        out: PathBuf,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Mode {
    Converged,
    Rti,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ControllerKind {
    Nominal,
    Pretrained,
    /// Pretrained, and learning online (Algorithm 1).
    Online,
}

/// Where the online learner runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum LearnerMode {
    /// In its own thread, publishing weights to the control thread (deployment).
    Thread,
    /// Synchronously after each control step (reproducible bit for bit).
    StepLocked,
}

/// Online learning settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum OnlinePreset {
    /// `learn::online::OnlineConfig::default()`.
    Default,
    /// The paper's: learning rate 3e-7.
    Paper,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum FeedforwardChoice {
    /// The controller's full model.
    Model,
    /// The Table I form (mass, damping, thrust matrix).
    TableI,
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
        Command::Diagnose { model, recording, heldout, out, json, quiet } => {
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
                Err(f) => {
                    if f.code == 2 && f.message.contains("-->") {
                        // Rendered spec diagnostics already say "error".
                        eprint!("{}", f.message);
                        ExitCode::from(2)
                    } else {
                        fail(f.code, &f.message)
                    }
                }
            }
        }
        Command::Excite { scenario, kind, duration, seed, bound, out } => {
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
            if kind == ExciteKind::Campaign && duration < 10.0 * sc.simulation.dt {
                return fail(2, "--kind campaign needs a --duration of at least 10 control periods");
            }
            let recording = match kind {
                ExciteKind::Campaign => {
                    let excitation = (duration * 2.0 / 3.0 / sc.simulation.dt).round() * sc.simulation.dt;
                    let campaign = sim::campaign::Campaign { excitation, tracking: duration - excitation, bound, seed };
                    Ok(sim::campaign::record(&sc, &campaign))
                }
                ExciteKind::Random => {
                    sim::excitation::record(&sc, sim::excitation::Kind::Random, bound, duration, seed)
                }
                ExciteKind::Walk => {
                    let walk = sim::excitation::Kind::RandomWalk { intensity: [3.0, 3.0, 0.6], decay: 0.3 };
                    sim::excitation::record(&sc, walk, bound, duration, seed)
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
        Command::Solve { spec, instance, mode, solver, qp, tol, max_iterations, json, weights } => {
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
            let options = solve::SolveOptions {
                converged: mode == Mode::Converged,
                tolerance: tol,
                max_iterations,
                solver,
                qp,
                weights,
            };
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
                Err(e) => fail(2, &e),
            }
        }
        Command::Dataset { config, spec, scenario, out, quiet } => {
            let t0 = std::time::Instant::now();
            match learning::dataset(config.as_deref(), &spec, scenario.as_deref(), &out, !quiet) {
                Ok(m) => {
                    let samples: f64 = m.config.duration / 0.1 * m.runs.len() as f64;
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
        Command::Train { spec, data, config, quick, epochs, seed, out, quiet } => {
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
                    for f in &s.files {
                        println!("  wrote {}", f.display());
                    }
                    ExitCode::SUCCESS
                }
                Err(f) => learning_fail(f),
            }
        }
        Command::Bench { spec, steps, weights, cached, json, quiet } => {
            let specs = if spec.is_empty() {
                vec![PathBuf::from("asv.toml"), PathBuf::from("specs/nominal.toml")]
            } else {
                spec
            };
            let req = bench::BenchRequest {
                specs: &specs,
                steps,
                weights: &weights,
                cached,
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
        Command::Compare {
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
            quiet,
        } => {
            let cfg = match learning::online_config(
                online_preset == OnlinePreset::Paper,
                online_config.as_deref(),
                online_lr,
            ) {
                Ok(c) => c,
                Err(f) => return learning_fail(f),
            };
            let req = learning::CompareRequest {
                spec: &spec,
                weights: &weights,
                scenario: scenario.as_deref(),
                seeds,
                first_seed,
                out: &out,
                progress: !quiet,
                online: online.then_some(cfg),
            };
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
        Command::Track {
            spec,
            scenario,
            duration,
            seed,
            out,
            json,
            solver,
            qp,
            quiet,
            dump,
            dump_all,
            controller: kind,
            learner,
            online_preset,
            online_config,
            online_lr,
            realtime,
            weights,
            switch_at,
            feedforward,
            no_compensation,
        } => {
            let spec_src = match std::fs::read_to_string(&spec) {
                Ok(s) => s,
                Err(e) => return fail(2, &format!("{}: {e}", spec.display())),
            };
            let spec_name = spec.display().to_string();
            let parsed = match codegen::Spec::parse(&spec_src, &spec_name) {
                Ok(s) => s,
                Err(errors) => {
                    eprint!("{}", errors.render());
                    return ExitCode::from(2);
                }
            };
            let (mut sc, sc_name) = match &scenario {
                None => (sim::scenario::Scenario::paper(), "the paper's scenario".to_string()),
                Some(p) => match sim::scenario::Scenario::load(p) {
                    Ok(s) => (s, p.display().to_string()),
                    Err(e) => return fail(2, &e.to_string()),
                },
            };
            if let Some(d) = duration {
                if !(d > 0.0 && d <= sim::scenario::MAX_DURATION) {
                    return fail(2, "--duration must be a positive number of seconds, at most 86400 (one day)");
                }
                sc.simulation.duration = d;
            }
            if let Some(s) = seed {
                sc.simulation.seed = s;
            }
            let make = |learned: bool| -> Result<Box<dyn closed_loop::Controller>, learning::Failure> {
                let mut c =
                    controller::for_spec(&parsed, solver, qp).map_err(|e| learning::Failure { code: 2, message: e })?;
                if learned {
                    let w = learning::load_weights(&weights)?;
                    c.set_weights(&w, &weights.display().to_string())
                        .map_err(|e| learning::Failure { code: 2, message: e })?;
                }
                Ok(c)
            };
            let online = match learning::online_config(
                online_preset == OnlinePreset::Paper,
                online_config.as_deref(),
                online_lr,
            ) {
                Ok(c) => c,
                Err(f) => return learning_fail(f),
            };
            let built = match (kind, switch_at) {
                (ControllerKind::Nominal, None) => make(false),
                (ControllerKind::Pretrained, None) => make(true),
                (ControllerKind::Online, None) => make(true).and_then(|c| {
                    let w = learning::load_weights(&weights)?;
                    let wrapped: Result<Box<dyn closed_loop::Controller>, String> = match learner {
                        LearnerMode::StepLocked => {
                            closed_loop::online::Online::new(c, &parsed, &w, online).map(|o| Box::new(o) as _)
                        }
                        LearnerMode::Thread => {
                            closed_loop::online::Deployed::new(c, &parsed, &w, online, learn::deploy::DEFAULT_CAPACITY)
                                .map(|o| Box::new(o) as _)
                        }
                    };
                    wrapped.map_err(|e| learning::Failure { code: 2, message: e })
                }),
                (ControllerKind::Online, Some(_)) => {
                    return fail(
                        2,
                        "--switch-at switches nominal to pretrained; it does not combine with --controller online",
                    )
                }
                (_, Some(at)) => {
                    if !(at >= 0.0 && at.is_finite()) {
                        return fail(2, "--switch-at must be a time in seconds >= 0");
                    }
                    match (make(false), make(true)) {
                        (Ok(a), Ok(b)) => Ok(Box::new(closed_loop::switching::Switching::new(a, b, at, parsed.dt))
                            as Box<dyn closed_loop::Controller>),
                        (Err(e), _) | (_, Err(e)) => Err(e),
                    }
                }
            };
            let mut ctl = match built {
                Ok(c) if no_compensation => c,
                Ok(c) => match closed_loop::Compensated::new(c, &parsed) {
                    Ok(c) => Box::new(c),
                    Err(e) => return fail(2, &e),
                },
                Err(f) => return learning_fail(f),
            };
            if dump.is_some() && ctl.reference_lead() > 0 {
                // An instance holds the measured state, but the compensated
                // controller solved from the state predicted ahead of it.
                return fail(
                    2,
                    "--dump writes instances from the measured state, which a controller compensating input_delay /                      actuator_lag does not solve from; add --no-compensation to dump",
                );
            }
            let feedforward = match feedforward {
                FeedforwardChoice::Model => closed_loop::Feedforward::Model,
                FeedforwardChoice::TableI => closed_loop::Feedforward::TableI,
            };
            let progress = !quiet;
            let learned = kind != ControllerKind::Nominal || switch_at.is_some();
            let dump = track::Dump { dir: dump, all: dump_all, weights: learned.then(|| weights.clone()) };
            match track::run(
                &spec_name,
                &parsed,
                &sc_name,
                &sc,
                ctl.as_mut(),
                &out,
                json.as_deref(),
                progress,
                &dump,
                switch_at,
                realtime,
                feedforward,
            ) {
                Ok(r) => {
                    let m = &r.metrics;
                    println!("asv track: {} on {}, {:.0} s", r.solver, r.scenario, r.duration);
                    println!(
                        "  after {:.0} s: mean distance error {:.4} m, RMS {:.4} m, mean |heading error| {:.4} rad ({:.2} deg)",
                        m.convergence_time,
                        m.mean_distance_error,
                        m.rms_distance_error,
                        m.mean_heading_error,
                        m.mean_heading_error.to_degrees()
                    );
                    println!(
                        "  F_RMS {:.3} N; controller step median {:.1} us, p99 {:.1} us, max {:.1} us; {} deadline misses at {:.0} Hz; {} fallbacks",
                        m.f_rms,
                        r.step_time_median_us,
                        r.step_time_p99_us,
                        r.step_time_max_us,
                        r.deadline_misses,
                        1.0 / parsed.dt,
                        r.fallbacks
                    );
                    println!("  {}", thrust_split(&m.f_rms_bands));
                    let params: Vec<String> = r.parameters.iter().map(|(n, v)| format!("{n} = {v}")).collect();
                    println!(
                        "  feedforward: {}; model parameters: {}; planned {} periods ahead of the measurement",
                        r.feedforward,
                        if params.is_empty() { "none".to_string() } else { params.join(", ") },
                        r.reference_lead
                    );
                    if let Some(o) = &r.online {
                        println!(
                            "  online learning ({}): {} pairs, {} updates kept, {} rolled back",
                            o.mode, o.learner.pairs, o.learner.updates, o.learner.rollbacks
                        );
                        if let (Some(t), Some(l)) = (&o.thread, &o.link) {
                            println!(
                                "  learner thread: {} samples sent, {} dropped, {} gaps; {} weight sets published, {} applied, {} refused",
                                l.samples_sent, l.samples_dropped, t.gaps, t.published, l.weights_applied, l.weights_rejected
                            );
                        }
                    }
                    for f in &r.files {
                        println!("  wrote {}", f.display());
                    }
                    if let Some(j) = &json {
                        println!("  wrote {}", j.display());
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => fail(1, &e),
            }
        }
    }
}

fn learning_fail(f: learning::Failure) -> ExitCode {
    if f.message.contains("-->") {
        // Rendered spec diagnostics already say "error".
        eprint!("{}", f.message);
        ExitCode::from(f.code)
    } else {
        fail(f.code, &f.message)
    }
}

/// Writes `value` as pretty JSON to `path` (when given) and says so.
fn write_json(path: Option<&std::path::Path>, value: &impl serde::Serialize) -> ExitCode {
    let Some(path) = path else { return ExitCode::SUCCESS };
    let text = serde_json::to_string_pretty(value).unwrap_or_default();
    if let Err(e) = std::fs::write(path, text + "\n") {
        return fail(1, &format!("{}: {e}", path.display()));
    }
    println!("  wrote {}", path.display());
    ExitCode::SUCCESS
}

fn fail(code: u8, message: &str) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(code)
}
