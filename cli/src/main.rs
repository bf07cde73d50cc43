//! `asv`: experiments and tools over the generated ASV solvers.
//!
//! Exit codes: 0 success, 1 a run failed, 2 bad input (arguments, spec, scenario).

mod controller;
mod diagnosis;
mod plots;
mod solve;
mod track;

use clap::{Parser, Subcommand};
use controller::{QpChoice, SolverChoice};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "asv", version, about = "Closed-loop experiments and tools for the generated ASV MPC")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
        /// `random` (fresh uniform command each period) or `walk` (random walk through B+).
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
enum ExciteKind {
    Random,
    Walk,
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
            if !(duration > 0.0 && duration.is_finite() && bound > 0.0) {
                return fail(2, "--duration and --bound must be positive");
            }
            let kind = match kind {
                ExciteKind::Random => sim::excitation::Kind::Random,
                ExciteKind::Walk => sim::excitation::Kind::RandomWalk { intensity: [3.0, 3.0, 0.6], decay: 0.3 },
            };
            let b = sim::vessel::thrust_matrix(0.45, 0.90);
            let mut ex = sim::excitation::Excitation::new(kind, &b, bound, seed);
            let mut world = sim::scenario::Simulator::new(&sc, [0.0; 6]);
            let dt = sc.simulation.dt;
            let steps = (duration / dt).round() as usize;
            let mut samples = Vec::with_capacity(steps);
            for i in 0..steps {
                let f = ex.next(dt);
                samples.push(sim::recording::Sample { t: i as f64 * dt, q: world.measure(), f });
                world.step(&f);
            }
            if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
                if let Err(e) = std::fs::create_dir_all(dir) {
                    return fail(1, &format!("{}: {e}", dir.display()));
                }
            }
            match sim::recording::Recording::new(samples).and_then(|r| r.save(&out)) {
                Ok(()) => {
                    println!("asv excite: {steps} samples of {dt} s written to {}", out.display());
                    ExitCode::SUCCESS
                }
                Err(e) => fail(1, &e.to_string()),
            }
        }
        Command::Solve { spec, instance, mode, solver, qp, tol, max_iterations, json } => {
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
                solve::SolveOptions { converged: mode == Mode::Converged, tolerance: tol, max_iterations, solver, qp };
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
        Command::Track { spec, scenario, duration, seed, out, json, solver, qp, quiet, dump, dump_all } => {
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
                if !(d > 0.0 && d.is_finite()) {
                    return fail(2, "--duration must be a positive number of seconds");
                }
                sc.simulation.duration = d;
            }
            if let Some(s) = seed {
                sc.simulation.seed = s;
            }
            let mut ctl = match controller::for_spec(&parsed, solver, qp) {
                Ok(c) => c,
                Err(e) => return fail(2, &e),
            };
            let progress = !quiet;
            let dump = track::Dump { dir: dump, all: dump_all };
            match track::run(&spec_name, &parsed, &sc_name, &sc, ctl.as_mut(), &out, json.as_deref(), progress, &dump) {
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
                        "  F_RMS {:.3} N; controller step median {:.1} us, max {:.1} us; {} fallbacks",
                        m.f_rms, r.step_time_median_us, r.step_time_max_us, r.fallbacks
                    );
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

fn fail(code: u8, message: &str) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(code)
}
