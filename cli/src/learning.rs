//! `asv dataset`, `asv train` and `asv compare`: the residual's pretraining
//! data, its training, and the learning MPC against nominal (section V-C).

use crate::controller::{self, QpChoice, SolverChoice};
use closed_loop::dataset::{DatasetConfig, Manifest};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use crate::failure::{bad, failed, Failure};

/// Reads and validates a spec; a bad one gives its rendered diagnostics.
pub fn load_spec(path: &Path) -> Result<codegen::Spec, Failure> {
    let name = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| bad(format!("{name}: {e}")))?;
    codegen::Spec::parse(&src, &name).map_err(|errors| Failure::Spec(errors.render()))
}

/// A TOML file parsed into `T`, with its text; errors name the file and line.
fn read_toml<T: serde::de::DeserializeOwned>(p: &Path) -> Result<(T, String), Failure> {
    let text = std::fs::read_to_string(p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
    let parsed = toml::from_str(&text).map_err(|e| {
        let offset = e.span().map_or(0, |r| r.start).min(text.len());
        let line = text[..offset].matches('\n').count() + 1;
        bad(format!("{}:{line}: {}", p.display(), e.message()))
    })?;
    Ok((parsed, text))
}

/// The online learner's settings: the preset (`paper`: the paper's learning
/// rate), then an `[online]` table from a TOML file, then `lr` over both.
pub fn online_config(
    paper: bool,
    file: Option<&Path>,
    lr: Option<f64>,
) -> Result<learn::online::OnlineConfig, Failure> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct OnlineFile {
        online: learn::online::OnlineConfig,
    }
    let mut cfg = if paper { learn::online::OnlineConfig::paper() } else { learn::online::OnlineConfig::default() };
    if let Some(p) = file {
        cfg = read_toml::<OnlineFile>(p)?.0.online;
    }
    if let Some(lr) = lr {
        cfg.lr = lr;
    }
    learn::online::OnlineLearner::check(&cfg).map_err(|e| bad(e.to_string()))?;
    Ok(cfg)
}

/// The observer's settings: the defaults, or an `[observer]` table from a TOML file.
pub fn observer_config(file: Option<&Path>) -> Result<closed_loop::observer::ObserverConfig, Failure> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct ObserverFile {
        observer: closed_loop::observer::ObserverConfig,
    }
    let Some(p) = file else { return Ok(Default::default()) };
    let (parsed, text) = read_toml::<ObserverFile>(p)?;
    parsed.observer.check().map_err(|e| {
        let key = match &e {
            closed_loop::Error::Setting { key, .. } => key.trim_start_matches("observer."),
            _ => "",
        };
        let offset = sim::scenario::toml_key_offset(&text, &["observer", key]);
        let line = text[..offset].matches('\n').count() + 1;
        bad(format!("{}:{line}: {e}", p.display()))
    })?;
    Ok(parsed.observer)
}

/// The scenario file, or the paper's.
pub fn load_scenario(path: Option<&Path>) -> Result<(sim::scenario::Scenario, String), Failure> {
    match path {
        None => Ok((sim::scenario::Scenario::paper(), "the paper's scenario".to_string())),
        Some(p) => {
            sim::scenario::Scenario::load(p).map(|s| (s, p.display().to_string())).map_err(|e| bad(e.to_string()))
        }
    }
}

fn bar(len: u64, template: &str, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(len);
    b.set_style(
        indicatif::ProgressStyle::with_template(template)
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    b
}

/// The spec's thruster count against the scenario vessel's (`closed_loop::check_thrusters`),
/// before anything runs, with both files named.
pub fn check_thrusters(
    spec: &codegen::Spec,
    spec_path: &Path,
    scenario: &sim::scenario::Scenario,
    scenario_name: &str,
) -> Result<(), Failure> {
    closed_loop::check_thrusters(spec, scenario)
        .map_err(|e| bad(format!("{} against {scenario_name}: {e}", spec_path.display())))
}

/// `asv dataset`: records the runs of a dataset recipe; returns the manifest and
/// the period the runs were recorded at (the spec's, checked against the scenario's).
pub fn dataset(
    config: Option<&Path>,
    spec: &Path,
    scenario: Option<&Path>,
    out: &Path,
    solver: SolverChoice,
    progress: bool,
) -> Result<(Manifest, f64), Failure> {
    let cfg = match config {
        None => DatasetConfig::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
            DatasetConfig::parse(&text, &p.display().to_string())?
        }
    };
    let spec_path = spec;
    let spec = load_spec(spec)?;
    let (base, sc_name) = load_scenario(scenario)?;
    check_thrusters(&spec, spec_path, &base, &sc_name)?;
    if (spec.dt - base.simulation.dt).abs() > 1e-12 {
        return Err(bad(format!(
            "the spec's dt ({} s) differs from the scenario's ({} s)",
            spec.dt, base.simulation.dt
        )));
    }
    // Fail on a solver that cannot be had (or built) before starting the threads.
    controller::for_spec(&spec, solver, QpChoice::Spec)?;
    let pb = bar(cfg.runs as u64, "asv dataset [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})", progress);
    let make = || controller::for_spec(&spec, solver, QpChoice::Spec);
    let tick = || pb.inc(1);
    let m = closed_loop::dataset::generate(&spec, &base, &cfg, out, &make, &tick)?;
    pb.finish_and_clear();
    Ok((m, spec.dt))
}

/// The recordings of a data folder: those its `dataset.json` lists, or every `*.csv` in it.
fn recordings_of(dir: &Path) -> Result<(Vec<PathBuf>, Vec<u64>), Failure> {
    if dir.join("dataset.json").exists() {
        let m = Manifest::load(dir)?;
        return Ok((m.runs.iter().map(|r| dir.join(&r.file)).collect(), m.scenario_seeds));
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| bad(format!("{}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(bad(format!("{}: no dataset.json and no .csv recordings", dir.display())));
    }
    Ok((files, vec![]))
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainFile {
    train: learn::TrainConfig,
}

/// What `asv train` was asked to do.
pub struct TrainRequest<'a> {
    /// The controller spec (its `[residual]` fixes the network).
    pub spec: &'a Path,
    /// Data folders.
    pub data: &'a [PathBuf],
    /// A `[train]` TOML file.
    pub config: Option<&'a Path>,
    /// The `--quick` preset.
    pub quick: bool,
    /// Overrides.
    pub epochs: Option<usize>,
    /// Seed override.
    pub seed: Option<u64>,
    /// The weights file to write.
    pub out: &'a Path,
    /// Progress bar.
    pub progress: bool,
}

/// What `asv train` did.
#[derive(Serialize)]
pub struct TrainSummary {
    /// The run's figures.
    pub report: learn::TrainReport,
    /// The settings used.
    pub config: learn::TrainConfig,
    /// Recordings read.
    pub recordings: usize,
    /// Seconds spent building the pairs.
    pub dataset_seconds: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// The fraction of the model's thrust gain the net cancels through the
    /// newest thrusts ([`learn::authority::cancelled_thrust_gain`]).
    pub cancelled_thrust_gain: Option<f64>,
}

/// Above this [`TrainSummary::cancelled_thrust_gain`], `asv train` warns: the
/// plan would keep less than half the model's thrust authority.
pub const CANCELLED_THRUST_WARNING: f64 = 0.5;

/// `asv train`: pretrains the spec's residual on recordings.
pub fn train(req: &TrainRequest<'_>) -> Result<TrainSummary, Failure> {
    let spec = load_spec(req.spec)?;
    let layout = learn::layout_of(&spec).ok_or_else(|| {
        bad(format!("{}: the spec has no [residual] section, so there is no network to train", req.spec.display()))
    })?;
    let mut cfg = if req.quick { learn::TrainConfig::quick() } else { learn::TrainConfig::default() };
    let mut text = String::new();
    if let Some(p) = req.config {
        text = std::fs::read_to_string(p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
        cfg = toml::from_str::<TrainFile>(&text).map_err(|e| bad(format!("{}: {e}", p.display())))?.train;
    }
    if let Some(e) = req.epochs {
        cfg.epochs = e;
    }
    if let Some(s) = req.seed {
        cfg.seed = s;
    }
    cfg.validate(&layout).map_err(|e| {
        let Some(p) = req.config else { return bad(format!("the training settings: {e}")) };
        let mut path = vec!["train"];
        path.extend(e.key.iter().map(String::as_str));
        let offset = sim::scenario::toml_key_offset(&text, &path);
        let line = text[..offset].matches('\n').count() + 1;
        bad(format!("{}:{line}: [train] {e}", p.display()))
    })?;
    if req.data.is_empty() {
        return Err(bad("give at least one --data folder"));
    }
    let t0 = std::time::Instant::now();
    let mut nominal = learn::NominalModel::new(&spec).map_err(|e| failed(e.to_string()))?;
    if let Some(lag) = cfg.actuator_lag {
        nominal = nominal.with_lag(lag);
    }
    let mut ds = learn::Dataset::new(layout);
    let mut seeds = Vec::new();
    let mut files = Vec::new();
    for dir in req.data {
        let (f, s) = recordings_of(dir)?;
        seeds.extend(s);
        files.extend(f);
    }
    let recordings: Vec<sim::recording::Recording> = files
        .iter()
        .map(|f| sim::recording::Recording::load(f).map_err(|e| bad(e.to_string())))
        .collect::<Result<_, _>>()?;
    // `[train.observer]`: the deployed observer's filter over each recording
    // (with its sensor noise), in parallel; none when inactive.
    let observations: Vec<learn::Observation> = if cfg.observer.active() {
        use rayon::prelude::*;
        let obs = &cfg.observer;
        // The filter steps the spec's generated solver; have it (or build it
        // into the solver cache) before starting the threads.
        controller::for_spec(&spec, SolverChoice::Generated, QpChoice::Spec)?;
        recordings
            .par_iter()
            .enumerate()
            .map(|(i, rec)| {
                let inner = controller::for_spec(&spec, SolverChoice::Generated, QpChoice::Spec)?;
                closed_loop::observer::observe_for_training(inner, &spec, rec, obs, i as u64)
                    .map_err(|e| bad(format!("{}: the observer's pass: {e}", files[i].display())))
            })
            .collect::<Result<_, Failure>>()?
    } else {
        vec![learn::Observation::default(); recordings.len()]
    };
    for ((rec, f), o) in recordings.iter().zip(&files).zip(&observations) {
        ds.add_observed(rec, &f.display().to_string(), &mut nominal, o).map_err(|e| bad(e.to_string()))?;
    }
    let count = recordings.len();
    let dataset_seconds = t0.elapsed().as_secs_f64();
    seeds.sort_unstable();
    seeds.dedup();
    let mut extra = BTreeMap::new();
    extra.insert("train_scenario_seeds".to_string(), serde_json::to_string(&seeds).expect("numbers serialise"));
    extra.insert("spec".to_string(), spec.source_name.clone());
    if cfg.observer.active() {
        let o = serde_json::to_string(&cfg.observer).expect("settings serialise");
        extra.insert("train_observer".to_string(), o);
    }
    let pb =
        bar(cfg.epochs as u64, "asv train [{bar:40}] epoch {pos}/{len}, {msg}, {elapsed} (eta {eta})", req.progress);
    let mut on_epoch = |s: &learn::EpochStats| {
        pb.set_message(format!("loss {:.4e}, validation {:.4e}", s.train_loss, s.validation_loss));
        pb.inc(1);
    };
    let (weights, report) = learn::train(&ds, &cfg, &extra, &mut on_epoch).map_err(|e| failed(e.to_string()))?;
    pb.finish_and_clear();
    weights.save(req.out, runtime::weights::Precision::F32).map_err(|e| failed(e.to_string()))?;
    let mut files = vec![req.out.to_path_buf()];
    let epochs: Vec<f64> = report.epochs.iter().map(|e| e.epoch as f64).collect();
    let tl: Vec<f64> = report.epochs.iter().map(|e| e.train_loss).collect();
    let vl: Vec<f64> = report.epochs.iter().map(|e| e.validation_loss).collect();
    let mut series: Vec<(&str, &[f64], &[f64])> = vec![("training", &epochs, &tl)];
    if vl.iter().all(|v| v.is_finite()) {
        series.push(("validation", &epochs, &vl));
    }
    let best = [plots::Marker { x: report.best_epoch as f64, label: "kept weights" }];
    let chart = plots::LineChart {
        title: "asv train: loss (scaled residual acceleration, MSE)",
        x_label: "epoch",
        y_label: "loss",
        series: &series,
        log_y: true,
        markers: &best,
    };
    let dir = req.out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let stem = format!("{}_loss", req.out.file_stem().and_then(|s| s.to_str()).unwrap_or("weights"));
    files.extend(plots::line_chart(dir, &stem, &chart).map_err(|e| failed(e.to_string()))?);
    let cancelled_thrust_gain = learn::authority::cancelled_on_dataset(&weights, &spec, &ds, 400);
    let summary =
        TrainSummary { report, config: cfg, recordings: count, dataset_seconds, files, cancelled_thrust_gain };
    let json = dir.join(format!("{}_train.json", req.out.file_stem().and_then(|s| s.to_str()).unwrap_or("weights")));
    let text = serde_json::to_string_pretty(&summary).map_err(|e| failed(e.to_string()))?;
    std::fs::write(&json, text + "\n").map_err(|e| failed(format!("{}: {e}", json.display())))?;
    Ok(summary)
}

/// Reads a weights file for a controller, with a message naming the file.
pub fn load_weights(path: &Path) -> Result<runtime::WeightsFile, Failure> {
    runtime::WeightsFile::load(path).map_err(|e| bad(e.to_string()))
}

/// The training scenario seeds a weights file records (empty when it records none).
pub fn training_seeds(w: &runtime::WeightsFile) -> Vec<u64> {
    w.extra.get("train_scenario_seeds").and_then(|s| serde_json::from_str(s).ok()).unwrap_or_default()
}

pub use closed_loop::experiment::{Comparison, Kind};

/// What `asv compare` was asked to do.
pub struct CompareRequest<'a> {
    /// The learning controller's spec (with `[residual]`).
    pub spec: &'a Path,
    /// The weights.
    pub weights: &'a Path,
    /// Scenario (default: the paper's).
    pub scenario: Option<&'a Path>,
    /// Turn the scenario's sensor noise on.
    pub noise: bool,
    /// How many seeds.
    pub seeds: u64,
    /// The first seed: the run uses `first_seed .. first_seed + seeds`.
    pub first_seed: u64,
    /// Plots folder.
    pub out: &'a Path,
    /// Progress bar.
    pub progress: bool,
    /// The controllers, in report order.
    pub kinds: Vec<Kind>,
    /// The online disturbance estimate's settings (of `online` and `offset-free`).
    pub online: learn::online::OnlineConfig,
    /// Whether `--online` was given (the settings are then in the JSON).
    pub online_given: bool,
    /// The observer's settings.
    pub observer: closed_loop::observer::ObserverConfig,
    /// `--effort-sweep`: factors on W_R, each run for every controller.
    pub effort_sweep: Vec<f64>,
    /// F_RMS levels to read the sweep at (empty: a 0.1 N grid).
    pub levels: Vec<f64>,
    /// The solver every controller runs on (`Generic`: no compilation, slower,
    /// and no observer: it has no stage offsets for the forecast).
    pub solver: SolverChoice,
}

/// The spec and the controllers' shared settings of a comparison, checked.
fn prepare(req: &CompareRequest<'_>) -> Result<(codegen::Spec, closed_loop::experiment::Lineup), Failure> {
    let spec = load_spec(req.spec)?;
    // A line-up of classical controllers needs no network: neither a [residual]
    // nor, when the file is not there (outside the repository), the weights.
    let classical = !req.kinds.is_empty() && req.kinds.iter().all(|k| k.is_classical());
    if spec.residual.is_none() && !classical {
        return Err(bad(format!(
            "{}: the spec has no [residual]; the learning MPC needs one (a line-up of classical controllers, e.g. --controllers nominal,observer, does not)",
            req.spec.display()
        )));
    }
    let (weights, wname) = if classical && !req.weights.exists() {
        (closed_loop::experiment::no_network(&spec), "none (classical controllers only)".to_string())
    } else {
        (load_weights(req.weights)?, req.weights.display().to_string())
    };
    if req.seeds == 0 {
        return Err(bad("--seeds must be at least 1"));
    }
    if req.kinds.is_empty() {
        return Err(bad("--controllers names no controller"));
    }
    req.observer.check()?;
    if let Some(s) = req.effort_sweep.iter().chain(&req.levels).find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(bad(format!("--effort-sweep scales and --levels must be positive numbers, found {s}")));
    }
    let lineup = closed_loop::experiment::Lineup {
        weights,
        weights_name: wname,
        online: req.online.clone(),
        observer: req.observer.clone(),
    };
    let factory = |s: &codegen::Spec| controller::for_spec(s, req.solver, QpChoice::Spec);
    // Build each controller once first, so bad weights or a missing solver fail before the runs.
    for &k in &req.kinds {
        closed_loop::experiment::build(k, &spec, &lineup, &factory)?;
    }
    Ok((spec, lineup))
}

/// Refuses seeds the weights were trained on.
fn check_seeds(lineup: &closed_loop::experiment::Lineup, seeds: &[u64]) -> Result<(), Failure> {
    let trained_on = training_seeds(&lineup.weights);
    if let Some(s) = seeds.iter().find(|s| trained_on.contains(s)) {
        return Err(bad(format!(
            "{} was trained on scenario seed {s}, which this comparison evaluates; evaluate on other seeds or retrain",
            lineup.weights_name
        )));
    }
    Ok(())
}

/// `asv compare --suite DIR`: the controllers on every scenario of the suite's
/// `set` (`scoring`, `tuning` or `all`), each on `--seeds` seeds from its own seed.
pub fn compare_suite(
    req: &CompareRequest<'_>,
    dir: &Path,
    set: &str,
) -> Result<(closed_loop::experiment::SuiteComparison, Vec<PathBuf>), Failure> {
    let (spec, lineup) = prepare(req)?;
    let all = sim::suite::load(dir).map_err(|e| bad(e.to_string()))?;
    let entries: Vec<(String, Vec<String>, sim::scenario::Scenario)> = all
        .into_iter()
        .filter(|e| match set {
            "tuning" => e.tuning,
            "scoring" => !e.tuning,
            _ => true,
        })
        .map(|e| {
            let mut sc = e.scenario;
            if req.noise {
                sc.noise.enabled = true;
            }
            (e.name, e.conditions, sc)
        })
        .collect();
    if entries.is_empty() {
        return Err(bad(format!("{}: no scenario in the `{set}` set", dir.display())));
    }
    for (_, _, sc) in &entries {
        let seeds: Vec<u64> = (sc.simulation.seed..sc.simulation.seed + req.seeds).collect();
        check_seeds(&lineup, &seeds)?;
    }
    let factory = |s: &codegen::Spec| controller::for_spec(s, req.solver, QpChoice::Spec);
    let total = entries.len() * req.kinds.len() * req.seeds as usize * (1 + req.effort_sweep.len());
    let pb = bar(total as u64, "asv compare --suite [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})", req.progress);
    let tick = || pb.inc(1);
    let result = closed_loop::experiment::suite(
        &spec,
        &dir.display().to_string(),
        set,
        &entries,
        &req.kinds,
        req.seeds,
        &req.effort_sweep,
        &req.levels,
        &lineup,
        &factory,
        &tick,
    )?;
    pb.finish_and_clear();
    std::fs::create_dir_all(req.out).map_err(|e| failed(format!("{}: {e}", req.out.display())))?;
    let mut files = Vec::new();
    if let Some(sweep) = &result.effort_sweep {
        let title = format!("the {set} suite's mean ({} scenarios)", result.scenarios.len());
        files.extend(effort_plots(sweep, &title, req.out)?);
    }
    Ok((result, files))
}

/// The suite comparison as tables: one line per scenario, then the mean.
pub fn suite_table(c: &closed_loop::experiment::SuiteComparison) -> String {
    let names: Vec<&String> = c.mean.keys().collect();
    let mut s = format!(
        "asv compare --suite {}: {} scenarios of the `{}` set; distance error (m), mean over seeds\n",
        c.suite,
        c.scenarios.len(),
        c.set
    );
    s.push_str(&format!("  {:<28}", "scenario"));
    for n in &names {
        s.push_str(&format!(" {n:>12}"));
    }
    s.push('\n');
    for sc in &c.scenarios {
        s.push_str(&format!("  {:<28}", sc.name));
        for n in &names {
            match sc.comparison.controllers.get(*n) {
                Some(r) => s.push_str(&format!(" {:>12.4}", r.distance_mean)),
                None => s.push_str(&format!(" {:>12}", "-")),
            }
        }
        s.push('\n');
    }
    for (label, get) in [
        ("mean distance error (m)", (|m: &closed_loop::experiment::SuiteMean| m.distance_mean) as fn(&_) -> f64),
        ("mean |heading error| (rad)", |m| m.heading_mean),
        ("mean F_RMS (N)", |m| m.f_rms),
    ] {
        s.push_str(&format!("  {label:<28}"));
        for n in &names {
            s.push_str(&format!(" {:>12.4}", get(&c.mean[*n])));
        }
        s.push('\n');
    }
    if let Some(e) = &c.effort_sweep {
        s.push_str(&at_equal_table(e));
    }
    s
}

/// `asv compare`: the controllers of the request on the same scenario and seeds.
pub fn compare(req: &CompareRequest<'_>) -> Result<(Comparison, Vec<PathBuf>), Failure> {
    let (spec, lineup) = prepare(req)?;
    let (mut base, sc_name) = load_scenario(req.scenario)?;
    check_thrusters(&spec, req.spec, &base, &sc_name)?;
    if req.noise {
        base.noise.enabled = true;
    }
    let seeds: Vec<u64> = (req.first_seed..req.first_seed + req.seeds).collect();
    check_seeds(&lineup, &seeds)?;
    let factory = |s: &codegen::Spec| controller::for_spec(s, req.solver, QpChoice::Spec);
    let runs_per_scale = req.kinds.len() * seeds.len();
    let total = runs_per_scale * (1 + req.effort_sweep.len());
    let pb = bar(total as u64, "asv compare [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})", req.progress);
    let tick = || pb.inc(1);
    let (mut comparison, runs) = closed_loop::experiment::compare(
        &spec,
        &base,
        &sc_name,
        &req.kinds,
        &seeds,
        &lineup,
        req.online_given,
        &factory,
        &tick,
    )?;
    let mut files = Vec::new();
    std::fs::create_dir_all(req.out).map_err(|e| failed(format!("{}: {e}", req.out.display())))?;
    if !req.effort_sweep.is_empty() {
        let mut prepared = |scale: f64| pb.set_message(format!("W_R x {scale}"));
        let (sweep, _) = closed_loop::experiment::effort_sweep(
            &spec,
            &base,
            &req.kinds,
            &seeds,
            &req.effort_sweep,
            &req.levels,
            &lineup,
            &factory,
            &mut prepared,
            &tick,
        )?;
        files.extend(effort_plots(&sweep, &sc_name, req.out)?);
        comparison.effort_sweep = Some(sweep);
    }
    pb.finish_and_clear();
    files.extend(time_plots(&base, &sc_name, &req.kinds, &runs, req.out)?);
    Ok((comparison, files))
}

/// Distance and heading error against F_RMS, one curve per controller.
fn effort_plots(
    sweep: &closed_loop::experiment::EffortSweep,
    sc_name: &str,
    out: &Path,
) -> Result<Vec<PathBuf>, Failure> {
    let mut files = Vec::new();
    for (what, label, unit, stem) in
        [(0, "distance error", "m", "effort_distance"), (1, "|heading error|", "rad", "effort_heading")]
    {
        let curves: Vec<(String, Vec<f64>, Vec<f64>)> = sweep
            .controllers
            .iter()
            .map(|(name, pts)| {
                let mut p: Vec<(f64, f64)> =
                    pts.iter().map(|p| (p.f_rms, if what == 0 { p.distance_mean } else { p.heading_mean })).collect();
                p.sort_by(|a, b| a.0.total_cmp(&b.0));
                (name.clone(), p.iter().map(|x| x.0).collect(), p.iter().map(|x| x.1).collect())
            })
            .collect();
        let series: Vec<(&str, &[f64], &[f64])> =
            curves.iter().map(|(n, x, y)| (n.as_str(), x.as_slice(), y.as_slice())).collect();
        let title = format!("asv compare --effort-sweep: {label} against thrust, {sc_name}");
        let ylabel = format!("{label} ({unit}), mean over seeds");
        let chart = plots::LineChart {
            title: &title,
            x_label: "F_RMS (N), W_R scaled",
            y_label: &ylabel,
            series: &series,
            log_y: true,
            markers: &[],
        };
        files.extend(plots::line_chart(out, stem, &chart).map_err(|e| failed(e.to_string()))?);
    }
    Ok(files)
}

/// Error over time, per controller: the mean over seeds.
fn time_plots(
    base: &sim::scenario::Scenario,
    sc_name: &str,
    kinds: &[Kind],
    runs: &[closed_loop::experiment::Outcome],
    out: &Path,
) -> Result<Vec<PathBuf>, Failure> {
    let mut files = Vec::new();
    for (what, label, unit) in [(0, "distance error", "m"), (1, "|heading error|", "rad")] {
        let mut curves: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
        for kind in kinds {
            let mine: Vec<&closed_loop::Run> = runs.iter().filter(|o| o.kind == *kind).map(|o| &o.run).collect();
            let t = mine[0].t.clone();
            let err = |r: &closed_loop::Run, k: usize| {
                if what == 0 {
                    closed_loop::experiment::distance_at(r, k)
                } else {
                    let (q, p) = (r.states[k], r.reference[k]);
                    sim::metrics::wrap(q[2] - p[2]).abs()
                }
            };
            let mean: Vec<f64> =
                (0..t.len()).map(|k| mine.iter().map(|r| err(r, k)).sum::<f64>() / mine.len() as f64).collect();
            curves.push((format!("{} (mean of {} seeds)", kind.name(), mine.len()), t, mean));
        }
        let series: Vec<(&str, &[f64], &[f64])> =
            curves.iter().map(|(n, t, e)| (n.as_str(), t.as_slice(), e.as_slice())).collect();
        let title = format!("asv compare: {label} over time, {sc_name}");
        let ylabel = format!("{label} ({unit})");
        let change_labels: Vec<String> = base.changes.iter().map(|c| format!("change at {} s", c.at)).collect();
        let mut conv = vec![plots::Marker { x: base.simulation.convergence_time, label: "metrics from here" }];
        conv.extend(base.changes.iter().zip(&change_labels).map(|(c, l)| plots::Marker { x: c.at, label: l }));
        let chart = plots::LineChart {
            title: &title,
            x_label: "t (s)",
            y_label: &ylabel,
            series: &series,
            log_y: false,
            markers: &conv,
        };
        let stem = if what == 0 { "compare_distance" } else { "compare_heading" };
        files.extend(plots::line_chart(out, stem, &chart).map_err(|e| failed(e.to_string()))?);
    }
    Ok(files)
}

/// The comparison as a table.
pub fn table(c: &Comparison) -> String {
    let mut s = format!(
        "asv compare: {} seeds ({}) of {}, weights {}\n",
        c.seeds.len(),
        c.seeds.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
        c.scenario,
        c.weights
    );
    s.push_str(&format!(
        "  {:<11} {:>22} {:>24} {:>20} {:>10}\n",
        "controller", "distance error (m)", "|heading error| (rad)", "F_RMS (N)", "step (us)"
    ));
    for (name, r) in &c.controllers {
        let red = c.reduction_vs_nominal.get(name);
        let pct = |v: Option<f64>| match v {
            Some(v) => format!("{:+.0}%", -100.0 * v),
            None => String::new(),
        };
        s.push_str(&format!(
            "  {:<11} {:>7.4} ±{:<6.4} {:>6} {:>7.4} ±{:<6.4} {:>7} {:>6.3} ±{:<5.3} {:>5} {:>10.0}\n",
            name,
            r.distance_mean,
            r.distance_std,
            pct(red.map(|r| r.distance)),
            r.heading_mean,
            r.heading_std,
            pct(red.map(|r| r.heading)),
            r.f_rms,
            r.f_rms_std,
            pct(red.map(|r| r.f_rms)),
            r.step_median_us
        ));
    }
    s.push_str("  (mean over seeds ± spread across seeds; % against nominal)\n");
    for (name, r) in &c.controllers {
        s.push_str(&format!("  {name:<11} {}\n", crate::thrust_split(&r.f_rms_bands)));
    }
    if let Some(a) = &c.after_change {
        s.push_str(&format!("  distance error (m) around the change at {} s, mean over seeds:\n", a.at));
        s.push_str(&format!("  {:<11}", "controller"));
        for w in &a.windows {
            s.push_str(&format!(" {:>11}", format!("{:+.0}..{:+.0} s", w[0], w[1])));
        }
        s.push('\n');
        for (name, v) in &a.distance {
            s.push_str(&format!("  {name:<11}"));
            for e in v {
                s.push_str(&format!(" {e:>11.4}"));
            }
            s.push('\n');
        }
    }
    if let Some(e) = &c.effort_sweep {
        s.push_str(&at_equal_table(e));
    }
    for (name, r) in &c.controllers {
        if let Some(l) = &r.learner {
            s.push_str(&format!(
                "  {name}: {} pairs learned from, {} updates kept, {} rolled back by the guard rails\n",
                l.pairs, l.updates, l.rollbacks
            ));
        }
    }
    s
}

/// The effort sweep: each scale's points (the error and the thrust it cost),
/// then the curves at equal F_RMS, as tables.
fn at_equal_table(e: &closed_loop::experiment::EffortSweep) -> String {
    let mut s = String::new();
    s.push_str(
        "  each scale of W_R (the spec's input weights times it): distance error (m) @ F_RMS (N), mean over seeds:\n",
    );
    s.push_str(&format!("  {:<9}", "scale"));
    for name in e.controllers.keys() {
        s.push_str(&format!(" {name:>19}"));
    }
    s.push('\n');
    for scale in &e.scales {
        s.push_str(&format!("  {:<9}", scale.to_string()));
        for points in e.controllers.values() {
            match points.iter().find(|p| p.scale == *scale) {
                Some(p) => s.push_str(&format!(" {:>19}", format!("{:.4} @ {:.3}", p.distance_mean, p.f_rms))),
                None => s.push_str(&format!(" {:>19}", "-")),
            }
        }
        s.push('\n');
    }
    let a = &e.at_equal_f_rms;
    s.push_str(&format!(
        "  at equal thrust (W_R x {}), distance error (m), mean over seeds; - where a curve does not reach:\n",
        e.scales.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", ")
    ));
    s.push_str(&format!("  {:<13}", "F_RMS (N)"));
    for l in &a.levels {
        s.push_str(&format!(" {l:>7.2}"));
    }
    s.push('\n');
    for (name, v) in &a.distance {
        s.push_str(&format!("  {name:<13}"));
        for d in v {
            match d {
                Some(d) => s.push_str(&format!(" {d:>7.4}")),
                None => s.push_str(&format!(" {:>7}", "-")),
            }
        }
        s.push('\n');
    }
    s
}
