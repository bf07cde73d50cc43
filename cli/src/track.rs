//! `asv track`: the closed loop of section V-C, the MPC of a spec against the
//! simulator of a scenario, following the paper's sinusoid. The loop is
//! `closed_loop::run`; this writes what it produced (recording, plots, JSON,
//! instance dumps).

use crate::controller::{self, QpChoice, SolverChoice};
use crate::failure::{bad, failed, Failure};
use crate::{learning, thrust_split, OnlinePreset};
use closed_loop::{Controller, RunOptions};
use plots::{write_tracking_plots, TrackingPlot};
use serde::Serialize;
use sim::metrics::TrackingMetrics;
use sim::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// What a run produced.
#[derive(Serialize)]
pub struct TrackReport {
    /// The spec file.
    pub spec: String,
    /// The scenario (file, or "paper" for the built-in default).
    pub scenario: String,
    /// Which solver ran.
    pub solver: String,
    /// Simulated seconds.
    pub duration: f64,
    /// The metrics.
    pub metrics: TrackingMetrics,
    /// Steps whose QP failed and fell back to the previous plan.
    pub fallbacks: u64,
    /// Median controller time per step, microseconds.
    pub step_time_median_us: f64,
    /// 99th percentile of the controller time per step, microseconds.
    pub step_time_p99_us: f64,
    /// Largest controller time per step, microseconds.
    pub step_time_max_us: f64,
    /// Steps whose controller time exceeded the control period.
    pub deadline_misses: u64,
    /// Whether the loop was paced at the wall clock (`--realtime`).
    pub realtime: bool,
    /// What online learning did (`--controller online`).
    pub online: Option<closed_loop::online::OnlineReport>,
    /// The reference inputs: `"model"` (the controller's full model) or `"table-i"`.
    pub feedforward: &'static str,
    /// The runtime parameters the controller's model ran with, by name.
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// Control periods the controller planned ahead of the measurement
    /// (delay and lag compensation; 0 without).
    pub reference_lead: usize,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Which control steps to write as `asv solve` instances.
#[derive(Clone, Debug, Default)]
pub struct Dump {
    /// Folder for `step_<k>.json` (none: no dumps).
    pub dir: Option<PathBuf>,
    /// Every step, not only those whose QP failed.
    pub all: bool,
    /// The residual weights file the controller runs with, recorded in each instance.
    pub weights: Option<PathBuf>,
}

/// Runs the experiment and writes the recording, plots and (optionally) JSON.
#[allow(clippy::too_many_arguments)]
pub fn run(
    spec_path: &str,
    spec: &codegen::Spec,
    scenario_name: &str,
    scenario: &Scenario,
    controller: &mut dyn Controller,
    out: &Path,
    json: Option<&Path>,
    progress: bool,
    dump: &Dump,
    switch_at: Option<f64>,
    realtime: bool,
    feedforward: closed_loop::Feedforward,
) -> Result<TrackReport, Failure> {
    use closed_loop::Error;
    if let Some(d) = &dump.dir {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    // closed_loop::run checks this too; checked here first so that the message names both files.
    if let Err(e) = closed_loop::check_thrusters(spec, scenario) {
        return Err(bad(format!("{spec_path} against {scenario_name}: {e}")));
    }
    // Each instance dump records the parameters by name, so that it is self-contained.
    let mut write_dump = |step: usize, measured: &[f64], x_ref: &[f64], u_ref: &[f64], c: &dyn Controller| {
        let Some(dir) = &dump.dir else { return Ok(()) };
        if !(dump.all || c.status().last_failed) {
            return Ok(());
        }
        let guess = c.last_guess();
        let mut inst = crate::solve::instance(
            measured,
            x_ref,
            u_ref,
            guess.as_ref().map(|(x, u)| (x.as_slice(), u.as_slice())),
            spec.nu(),
        );
        if let (Some(h), Some(r)) = (c.history(), &spec.residual) {
            inst.history = Some(h.chunks(r.features.len()).map(|c| c.to_vec()).collect());
            // Absolute, so the instance replays from wherever it is moved.
            inst.weights =
                dump.weights.as_ref().map(|w| std::path::absolute(w).unwrap_or(w.clone()).display().to_string());
        }
        for p in &spec.parameters {
            inst.parameters.insert(p.name.clone(), p.default);
        }
        let text = serde_json::to_string_pretty(&inst).map_err(|e| Error::Hook(e.into()))?;
        let file = dir.join(format!("step_{step:05}.json"));
        std::fs::write(&file, text + "\n").map_err(|e| Error::io(&file, e))
    };
    let bar = progress_bar(progress);
    let tick = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let options = RunOptions { progress: Some(&tick), on_step: Some(&mut write_dump), realtime, feedforward };
    // What the model runs with: the spec's defaults unless the controller says otherwise.
    let parameters =
        spec.parameters.iter().map(|p| (p.name.clone(), controller.parameter(&p.name).unwrap_or(p.default))).collect();
    let reference_lead = controller.reference_lead();
    let run = closed_loop::run(spec, scenario, controller, options)?;
    bar.finish_and_clear();
    let online = controller.finish_learning();
    let duration = scenario.simulation.duration;
    let (t_log, q_true, q_ref_log) = (&run.t, &run.states, &run.reference);

    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let mut files = Vec::new();
    let csv = out.join("track.csv");
    run.recording.save(&csv).map_err(Error::from)?;
    files.push(csv);
    let col = |i: usize| q_true.iter().map(|q| q[i]).collect::<Vec<f64>>();
    let colr = |i: usize| q_ref_log.iter().map(|q| q[i]).collect::<Vec<f64>>();
    let dist: Vec<f64> =
        q_true.iter().zip(q_ref_log).map(|(q, r)| ((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2)).sqrt()).collect();
    let head: Vec<f64> = q_true.iter().zip(q_ref_log).map(|(q, r)| sim::metrics::wrap(q[2] - r[2])).collect();
    let forces: Vec<Vec<f64>> = (0..run.nu).map(|k| run.command_rows().map(|f| f[k]).collect()).collect();
    let (x, y, xr, yr) = (col(0), col(1), colr(0), colr(1));
    let title = format!("{} on {}", controller.name(), scenario_name);
    let plot = TrackingPlot {
        title: &title,
        t: t_log,
        x: &x,
        y: &y,
        x_ref: &xr,
        y_ref: &yr,
        distance_error: &dist,
        heading_error: &head,
        forces: &forces.iter().map(Vec::as_slice).collect::<Vec<_>>(),
        force_bounds: &spec.input_lower.iter().zip(&spec.input_upper).map(|(l, u)| [*l, *u]).collect::<Vec<_>>(),
        convergence_time: scenario.simulation.convergence_time,
        switch_time: switch_at,
    };
    files.extend(write_tracking_plots(out, "track", &plot).map_err(|e| failed(e.to_string()))?);
    let report = TrackReport {
        spec: spec_path.to_string(),
        scenario: scenario_name.to_string(),
        solver: controller.name(),
        duration,
        metrics: run.metrics,
        fallbacks: run.fallbacks,
        step_time_median_us: run.step_time_median_us,
        step_time_p99_us: run.step_time_p99_us,
        step_time_max_us: run.step_time_max_us,
        deadline_misses: run.deadline_misses,
        realtime,
        online,
        feedforward: match feedforward {
            closed_loop::Feedforward::Model => "model",
            closed_loop::Feedforward::TableI => "table-i",
        },
        parameters,
        reference_lead,
        files,
    };
    if let Some(json) = json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| failed(e.to_string()))?;
        std::fs::write(json, text + "\n").map_err(|e| Error::io(json, e))?;
    }
    Ok(report)
}

/// The run's progress bar on standard error (hidden without `show`).
fn progress_bar(show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(0);
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} steps, {elapsed} (eta {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    b.set_message("asv track");
    b
}

/// `asv track`'s arguments.
#[derive(clap::Args)]
pub struct TrackArgs {
    /// The controller's spec.
    #[arg(long, default_value = "asv.toml")]
    pub spec: PathBuf,
    /// Scenario file (default: the paper's: Table I "Sim" vessel, waves, wind, current).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Simulated seconds (default: the scenario's, 180 s for the paper's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Seed of the disturbances and the start offset (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Folder for the recording and the plots.
    #[arg(long, default_value = "out/track")]
    pub out: PathBuf,
    /// Also write the metrics as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Which solver.
    #[arg(long, value_enum, default_value_t = SolverChoice::Generated)]
    pub solver: SolverChoice,
    /// QP solver of the generated controller.
    #[arg(long, value_enum, default_value_t = QpChoice::Spec)]
    pub qp: QpChoice,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write the instance of every failed control step as `DIR/step_<k>.json` (see `asv solve`).
    #[arg(long, value_name = "DIR")]
    pub dump: Option<PathBuf>,
    /// With --dump: write every step's instance, not only failed ones.
    #[arg(long, requires = "dump")]
    pub dump_all: bool,
    /// `nominal`: the spec's model alone (a residual runs with zero weights);
    /// `pretrained`: with the residual weights of --weights; `online`:
    /// pretrained, with the online disturbance estimate of --online-preset
    /// (default: the output bias; `paper` is Algorithm 1's Adam updates);
    /// `offset-free`: the nominal model with that output-bias estimate;
    /// `observer`: the nominal model with a Kalman observer (bias and wave
    /// oscillators, its forecast in the plan, the MPC started from its
    /// estimate); `net-observer`: the pretrained residual with the observer.
    /// Default: `observer`, the best controller measured at equal thrust over
    /// the held-out scenario suite (see the README's headline); `nominal` with
    /// --solver generic, --dump or --switch-at, which the observer does not
    /// support.
    #[arg(long, value_enum)]
    pub controller: Option<ControllerKind>,
    /// With --controller online: where the learner runs. Default: its own
    /// thread with --realtime (as on the vessel); step-locked otherwise, so
    /// that a loop faster than real time loses no samples to its own speed
    /// and a run is reproducible.
    #[arg(long, value_enum)]
    pub learner: Option<LearnerMode>,
    /// With --controller observer or net-observer: an `[observer]` table of settings.
    #[arg(long, value_name = "FILE")]
    pub observer_config: Option<PathBuf>,
    /// With --controller online: the settings (`default`: the output-bias
    /// disturbance estimate; `paper`: Algorithm 1, Adam at learning rate 3e-7).
    #[arg(long, value_enum, default_value_t = OnlinePreset::Default)]
    pub online_preset: OnlinePreset,
    /// With --controller online: an `[online]` table of settings (see
    /// `learn::online::OnlineConfig`), replacing the preset's.
    #[arg(long, value_name = "FILE")]
    pub online_config: Option<PathBuf>,
    /// With --controller online: the learning rate (overrides the preset's and the file's).
    #[arg(long)]
    pub online_lr: Option<f64>,
    /// Pace the loop at the wall clock, one step per control period, as on the
    /// vessel (for timing with a learner thread; a 180 s run takes 180 s).
    #[arg(long)]
    pub realtime: bool,
    /// Residual weights (safetensors) for the pretrained controller.
    #[arg(long, default_value = "weights/paper.safetensors")]
    pub weights: PathBuf,
    /// The reference inputs: `model`, the least-cost thrust that keeps the
    /// controller's full model on the path (force terms, parameters such as
    /// an identified current or wind, the residual); `table-i`, inverse
    /// dynamics of the mass, damping and thrust matrix only (as `asv compare`).
    /// Default: `table-i` for controllers that run the residual network
    /// (measured better with it: the model feedforward folds the network's
    /// steady output into the reference), `model` otherwise.
    #[arg(long, value_enum)]
    pub feedforward: Option<FeedforwardChoice>,
    /// Do not compensate the spec's `input_delay` and `actuator_lag`
    /// parameters (by default the controller plans from the state its
    /// command will act on).
    #[arg(long)]
    pub no_compensation: bool,
    /// Run nominal MPC until this time, then the pretrained one (Fig. 6).
    #[arg(long, value_name = "SECONDS")]
    pub switch_at: Option<f64>,
}

/// Runs `asv track`.
pub fn command(args: TrackArgs) -> ExitCode {
    match execute(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => f.report(),
    }
}

impl TrackArgs {
    /// The controller to run: the one asked for, else the observer (the best
    /// measured at equal thrust), else the plain MPC where the observer cannot
    /// run: it plans with a forecast the generic solver cannot take and from
    /// an estimate an instance dump does not hold.
    fn kind(&self) -> ControllerKind {
        self.controller.unwrap_or(
            if self.solver == SolverChoice::Generic || self.dump.is_some() || self.switch_at.is_some() {
                ControllerKind::Nominal
            } else {
                ControllerKind::Observer
            },
        )
    }

    /// The scenario with --duration and --seed applied, and its name.
    fn scenario(&self) -> Result<(Scenario, String), Failure> {
        let (mut sc, name) = match &self.scenario {
            None => (Scenario::paper(), "the paper's scenario".to_string()),
            Some(p) => (Scenario::load(p).map_err(|e| bad(e.to_string()))?, p.display().to_string()),
        };
        if let Some(d) = self.duration {
            if !(d > 0.0 && d <= sim::scenario::MAX_DURATION) {
                return Err(bad("--duration must be a positive number of seconds, at most 86400 (one day)"));
            }
            sc.simulation.duration = d;
        }
        if let Some(s) = self.seed {
            sc.simulation.seed = s;
        }
        Ok((sc, name))
    }

    /// The reference inputs: the one asked for, else `table-i` for
    /// controllers that run the residual network (measured better with it),
    /// `model` otherwise.
    fn feedforward(&self, kind: ControllerKind) -> closed_loop::Feedforward {
        let runs_network =
            matches!(kind, ControllerKind::Pretrained | ControllerKind::Online | ControllerKind::NetObserver)
                || self.switch_at.is_some();
        match self.feedforward {
            Some(FeedforwardChoice::Model) => closed_loop::Feedforward::Model,
            Some(FeedforwardChoice::TableI) => closed_loop::Feedforward::TableI,
            None if runs_network => closed_loop::Feedforward::TableI,
            None => closed_loop::Feedforward::Model,
        }
    }
}

fn execute(args: &TrackArgs) -> Result<(), Failure> {
    let kind = args.kind();
    let spec_name = args.spec.display().to_string();
    let parsed = learning::load_spec(&args.spec)?;
    let (sc, sc_name) = args.scenario()?;
    let mut ctl = build_controller(args, kind, &parsed)?;
    if !args.no_compensation {
        ctl = Box::new(closed_loop::Compensated::new(ctl, &parsed)?);
    }
    if args.dump.is_some() && ctl.reference_lead() > 0 {
        // An instance holds the measured state, but the compensated
        // controller solved from the state predicted ahead of it.
        return Err(bad(
            "--dump writes instances from the measured state, which a controller compensating input_delay / \
             actuator_lag does not solve from; add --no-compensation to dump",
        ));
    }
    if args.dump.is_some() && matches!(kind, ControllerKind::Observer | ControllerKind::NetObserver) {
        // The observer's MPC starts from its estimate and plans with its
        // forecast (stage offsets), neither of which an instance holds.
        return Err(bad(
            "--dump writes instances from the measured state without a disturbance forecast; the observer's MPC \
             solves from its estimate with its forecast, so it cannot be dumped",
        ));
    }
    let learned = kind != ControllerKind::Nominal || args.switch_at.is_some();
    let dump = Dump { dir: args.dump.clone(), all: args.dump_all, weights: learned.then(|| args.weights.clone()) };
    let r = run(
        &spec_name,
        &parsed,
        &sc_name,
        &sc,
        ctl.as_mut(),
        &args.out,
        args.json.as_deref(),
        !args.quiet,
        &dump,
        args.switch_at,
        args.realtime,
        args.feedforward(kind),
    )?;
    print_report(&r, parsed.dt, args.json.as_deref());
    Ok(())
}

/// The controller of `kind` for the spec (before delay and lag compensation).
fn build_controller(
    args: &TrackArgs,
    kind: ControllerKind,
    parsed: &codegen::Spec,
) -> Result<Box<dyn Controller>, Failure> {
    let (solver, qp, weights) = (args.solver, args.qp, &args.weights);
    let make = |learned: bool| -> Result<Box<dyn Controller>, Failure> {
        let mut c = controller::for_spec(parsed, solver, qp)?;
        if learned {
            let w = learning::load_weights(weights)?;
            c.set_weights(&w, &weights.display().to_string())?;
        }
        Ok(c)
    };
    let online = learning::online_config(
        args.online_preset == OnlinePreset::Paper,
        args.online_config.as_deref(),
        args.online_lr,
    )?;
    let learner = args.learner.unwrap_or(if args.realtime { LearnerMode::Thread } else { LearnerMode::StepLocked });
    match (kind, args.switch_at) {
        (ControllerKind::Nominal, None) => make(false),
        (ControllerKind::Pretrained, None) => make(true),
        (ControllerKind::Online, None) => {
            let c = make(true)?;
            let w = learning::load_weights(weights)?;
            Ok(match learner {
                LearnerMode::StepLocked => Box::new(closed_loop::online::Online::new(c, parsed, &w, online)?),
                LearnerMode::Thread => Box::new(closed_loop::online::Deployed::new(
                    c,
                    parsed,
                    &w,
                    online,
                    learn::deploy::DEFAULT_CAPACITY,
                )?),
            })
        }
        (k @ (ControllerKind::OffsetFree | ControllerKind::Observer | ControllerKind::NetObserver), None) => {
            let kind = match k {
                ControllerKind::OffsetFree => learning::Kind::OffsetFree,
                ControllerKind::Observer => learning::Kind::Observer,
                _ => learning::Kind::NetObserver,
            };
            // The classical controllers run no trained net: outside the repository
            // (no weights/paper.safetensors) they run on zeros of the spec's shape.
            let lineup_weights = if weights.exists() || kind.uses_network() {
                learning::load_weights(weights)?
            } else {
                closed_loop::experiment::no_network(parsed)
            };
            let lineup = closed_loop::experiment::Lineup {
                weights: lineup_weights,
                weights_name: weights.display().to_string(),
                online,
                observer: learning::observer_config(args.observer_config.as_deref())?,
            };
            let factory = |s: &codegen::Spec| controller::for_spec(s, solver, qp);
            Ok(closed_loop::experiment::build(kind, parsed, &lineup, &factory)?)
        }
        (ControllerKind::Online, Some(_)) => {
            Err(bad("--switch-at switches nominal to pretrained; it does not combine with --controller online"))
        }
        (ControllerKind::Nominal | ControllerKind::Pretrained, Some(at)) => {
            if !(at >= 0.0 && at.is_finite()) {
                return Err(bad("--switch-at must be a time in seconds >= 0"));
            }
            Ok(Box::new(closed_loop::switching::Switching::new(make(false)?, make(true)?, at, parsed.dt)))
        }
        (_, Some(_)) => {
            Err(bad("--switch-at switches nominal to pretrained; it does not combine with another --controller"))
        }
    }
}

/// What `asv track` prints after a run.
fn print_report(r: &TrackReport, dt: f64, json: Option<&Path>) {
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
        1.0 / dt,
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
    if let Some(j) = json {
        println!("  wrote {}", j.display());
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerKind {
    Nominal,
    Pretrained,
    /// Pretrained, with the online disturbance estimate (or Algorithm 1 with --online-preset paper).
    Online,
    /// The nominal model with the output-bias disturbance estimate.
    OffsetFree,
    /// The nominal model with the Kalman observer.
    Observer,
    /// The pretrained residual with the Kalman observer.
    NetObserver,
}

/// Where the online learner runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LearnerMode {
    /// In its own thread, publishing weights to the control thread (deployment).
    Thread,
    /// Synchronously after each control step (reproducible bit for bit).
    StepLocked,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FeedforwardChoice {
    /// The controller's full model.
    Model,
    /// The Table I form (mass, damping, thrust matrix).
    TableI,
}
