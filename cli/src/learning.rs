//! `asv dataset`, `asv train` and `asv compare`: the residual's pretraining
//! data, its training, and the learning MPC against nominal (section V-C).

use crate::controller::{self, QpChoice, SolverChoice};
use closed_loop::dataset::{DatasetConfig, Manifest};
use closed_loop::{Controller, RunOptions};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A failure with its exit code (2: bad input, 1: the run failed).
pub struct Failure {
    /// Exit code.
    pub code: u8,
    /// What to print.
    pub message: String,
}

pub(crate) fn bad(message: impl Into<String>) -> Failure {
    Failure { code: 2, message: message.into() }
}

pub(crate) fn failed(message: impl Into<String>) -> Failure {
    Failure { code: 1, message: message.into() }
}

/// Reads and validates a spec; a bad one gives its rendered diagnostics.
pub fn load_spec(path: &Path) -> Result<codegen::Spec, Failure> {
    let name = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| bad(format!("{name}: {e}")))?;
    codegen::Spec::parse(&src, &name).map_err(|errors| Failure { code: 2, message: errors.render() })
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
        let text = std::fs::read_to_string(p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
        let parsed: OnlineFile = toml::from_str(&text).map_err(|e| {
            let offset = e.span().map_or(0, |r| r.start).min(text.len());
            let line = text[..offset].matches('\n').count() + 1;
            bad(format!("{}:{line}: {}", p.display(), e.message()))
        })?;
        cfg = parsed.online;
    }
    if let Some(lr) = lr {
        cfg.lr = lr;
    }
    learn::online::OnlineLearner::check(&cfg).map_err(bad)?;
    Ok(cfg)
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

/// `asv dataset`: records the runs of a dataset recipe.
pub fn dataset(
    config: Option<&Path>,
    spec: &Path,
    scenario: Option<&Path>,
    out: &Path,
    progress: bool,
) -> Result<Manifest, Failure> {
    let cfg = match config {
        None => DatasetConfig::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
            DatasetConfig::parse(&text, &p.display().to_string()).map_err(bad)?
        }
    };
    let spec = load_spec(spec)?;
    let (base, _) = load_scenario(scenario)?;
    if (spec.dt - base.simulation.dt).abs() > 1e-12 {
        return Err(bad(format!(
            "the spec's dt ({} s) differs from the scenario's ({} s)",
            spec.dt, base.simulation.dt
        )));
    }
    // Fail on a spec without a compiled-in solver before starting the threads.
    controller::for_spec(&spec, SolverChoice::Generated, QpChoice::Spec).map_err(bad)?;
    let pb = bar(cfg.runs as u64, "asv dataset [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})", progress);
    let make = || controller::for_spec(&spec, SolverChoice::Generated, QpChoice::Spec);
    let tick = || pb.inc(1);
    let m = closed_loop::dataset::generate(&spec, &base, &cfg, out, &make, &tick).map_err(failed)?;
    pb.finish_and_clear();
    Ok(m)
}

/// The recordings of a data folder: those its `dataset.json` lists, or every `*.csv` in it.
fn recordings_of(dir: &Path) -> Result<(Vec<PathBuf>, Vec<u64>), Failure> {
    if dir.join("dataset.json").exists() {
        let m = Manifest::load(dir).map_err(bad)?;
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
}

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
    let mut nominal = learn::NominalModel::new(&spec).map_err(failed)?;
    let mut ds = learn::Dataset::new(layout);
    let mut seeds = Vec::new();
    let mut count = 0;
    for dir in req.data {
        let (files, s) = recordings_of(dir)?;
        seeds.extend(s);
        for f in files {
            let rec = sim::recording::Recording::load(&f).map_err(|e| bad(e.to_string()))?;
            ds.add_recording(&rec, &f.display().to_string(), &mut nominal).map_err(|e| bad(e.to_string()))?;
            count += 1;
        }
    }
    let dataset_seconds = t0.elapsed().as_secs_f64();
    seeds.sort_unstable();
    seeds.dedup();
    let mut extra = BTreeMap::new();
    extra.insert("train_scenario_seeds".to_string(), serde_json::to_string(&seeds).expect("numbers serialise"));
    extra.insert("spec".to_string(), spec.source_name.clone());
    let pb =
        bar(cfg.epochs as u64, "asv train [{bar:40}] epoch {pos}/{len}, {msg}, {elapsed} (eta {eta})", req.progress);
    let mut on_epoch = |s: &learn::EpochStats| {
        pb.set_message(format!("loss {:.4e}, validation {:.4e}", s.train_loss, s.validation_loss));
        pb.inc(1);
    };
    let (weights, report) = learn::train(&ds, &cfg, &extra, &mut on_epoch).map_err(failed)?;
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
    let summary = TrainSummary { report, config: cfg, recordings: count, dataset_seconds, files };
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

/// One controller's figures in `asv compare`.
#[derive(Clone, Debug, Serialize)]
pub struct ControllerResult {
    /// Mean over seeds of the mean distance error, m.
    pub distance_mean: f64,
    /// Mean over seeds of the mean |heading error|, rad.
    pub heading_mean: f64,
    /// Mean over seeds of F_RMS, N.
    pub f_rms: f64,
    /// Spread across seeds (sample standard deviation) of the three.
    pub distance_std: f64,
    /// Heading spread.
    pub heading_std: f64,
    /// F_RMS spread.
    pub f_rms_std: f64,
    /// Mean over seeds of F_RMS by frequency band (`sim::metrics::TrackingMetrics::f_rms_bands`), N.
    pub f_rms_bands: [f64; 3],
    /// Median controller step, us (median over seeds).
    pub step_median_us: f64,
    /// Fallbacks over all seeds.
    pub fallbacks: u64,
    /// Online learning over all seeds (pairs, kept updates, rollbacks), for the
    /// controller that learns.
    pub learner: Option<learn::online::OnlineStats>,
    /// Each seed's metrics.
    pub per_seed: Vec<SeedResult>,
}

/// How the error recovers after the scenario's first `[[change]]`: each
/// controller's distance error (mean over seeds) in windows after the change.
#[derive(Clone, Debug, Serialize)]
pub struct AfterChange {
    /// The change's time, s.
    pub at: f64,
    /// The windows, s after the change, `[start, end)`; the first is the 30 s before it.
    pub windows: Vec<[f64; 2]>,
    /// Per controller, the mean distance error in each window, m.
    pub distance: BTreeMap<String, Vec<f64>>,
}

/// One seed's metrics.
#[derive(Clone, Debug, Serialize)]
pub struct SeedResult {
    /// The scenario seed.
    pub seed: u64,
    /// Mean distance error after the convergence time, m.
    pub distance: f64,
    /// Mean |heading error|, rad.
    pub heading: f64,
    /// F_RMS, N.
    pub f_rms: f64,
    /// F_RMS by frequency band, N.
    pub f_rms_bands: [f64; 3],
    /// Fallbacks.
    pub fallbacks: u64,
}

/// Reduction against nominal, as fractions (0.7 = 70 % lower; negative = higher).
#[derive(Clone, Debug, Serialize)]
pub struct Reduction {
    /// Distance error.
    pub distance: f64,
    /// Heading error.
    pub heading: f64,
    /// F_RMS.
    pub f_rms: f64,
}

/// The `asv compare` JSON.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// Scenario seeds evaluated.
    pub seeds: Vec<u64>,
    /// The scenario.
    pub scenario: String,
    /// The weights file of the learned controllers.
    pub weights: String,
    /// Per controller.
    pub controllers: BTreeMap<String, ControllerResult>,
    /// Per learned controller, against nominal.
    pub reduction_vs_nominal: BTreeMap<String, Reduction>,
    /// The online learner's settings, when it ran.
    pub online: Option<learn::online::OnlineConfig>,
    /// The recovery after a mid-run change, when the scenario has one.
    pub after_change: Option<AfterChange>,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (m, s)
}

/// What `asv compare` was asked to do.
pub struct CompareRequest<'a> {
    /// The learning controller's spec (with `[residual]`).
    pub spec: &'a Path,
    /// The weights.
    pub weights: &'a Path,
    /// Scenario (default: the paper's).
    pub scenario: Option<&'a Path>,
    /// How many seeds.
    pub seeds: u64,
    /// The first seed: the run uses `first_seed .. first_seed + seeds`.
    pub first_seed: u64,
    /// Plots folder.
    pub out: &'a Path,
    /// Progress bar.
    pub progress: bool,
    /// Also run the pretrained MPC with online learning (Algorithm 1), with these settings.
    pub online: Option<learn::online::OnlineConfig>,
}

/// `asv compare`: nominal and pretrained MPC on the same scenario and seeds.
pub fn compare(req: &CompareRequest<'_>) -> Result<(Comparison, Vec<PathBuf>), Failure> {
    use rayon::prelude::*;
    let spec = load_spec(req.spec)?;
    if spec.residual.is_none() {
        return Err(bad(format!("{}: the spec has no [residual]; the learning MPC needs one", req.spec.display())));
    }
    let (base, sc_name) = load_scenario(req.scenario)?;
    let weights = load_weights(req.weights)?;
    let wname = req.weights.display().to_string();
    if req.seeds == 0 {
        return Err(bad("--seeds must be at least 1"));
    }
    let seeds: Vec<u64> = (req.first_seed..req.first_seed + req.seeds).collect();
    let trained_on = training_seeds(&weights);
    if let Some(s) = seeds.iter().find(|s| trained_on.contains(s)) {
        return Err(bad(format!(
            "{wname} was trained on scenario seed {s}, which this comparison evaluates; evaluate on other seeds or retrain"
        )));
    }
    // Build one controller first so bad weights or a missing solver fail before the runs.
    let make = |kind: usize| -> Result<Box<dyn Controller>, String> {
        let mut c = controller::for_spec(&spec, SolverChoice::Generated, QpChoice::Spec)?;
        if kind >= 1 {
            c.set_weights(&weights, &wname)?;
        }
        if kind == 2 {
            let cfg = req.online.clone().unwrap_or_default();
            return Ok(Box::new(closed_loop::online::Online::new(c, &spec, &weights, cfg)?));
        }
        Ok(c)
    };
    make(1).map_err(bad)?;
    let names: &[&str] =
        if req.online.is_some() { &["nominal", "pretrained", "online"] } else { &["nominal", "pretrained"] };
    let jobs: Vec<(usize, u64)> =
        names.iter().enumerate().flat_map(|(c, _)| seeds.iter().map(move |&s| (c, s))).collect();
    let pb = bar(jobs.len() as u64, "asv compare [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})", req.progress);
    let results: Vec<(usize, u64, closed_loop::Run, Option<learn::online::OnlineStats>)> = jobs
        .par_iter()
        .map(|&(c, seed)| {
            let mut sc = base.clone();
            sc.simulation.seed = seed;
            let mut ctl = make(c)?;
            let r = closed_loop::run(&spec, &sc, ctl.as_mut(), RunOptions::default())?;
            pb.inc(1);
            Ok((c, seed, r, ctl.finish_learning().map(|o| o.learner)))
        })
        .collect::<Result<_, String>>()
        .map_err(failed)?;
    let learned: Vec<Option<learn::online::OnlineStats>> = results.iter().map(|r| r.3).collect();
    let runs: Vec<(usize, u64, closed_loop::Run)> = results.into_iter().map(|(c, s, r, _)| (c, s, r)).collect();
    pb.finish_and_clear();
    let mut controllers = BTreeMap::new();
    for (c, name) in names.iter().enumerate() {
        let mine: Vec<&(usize, u64, closed_loop::Run)> = runs.iter().filter(|r| r.0 == c).collect();
        let per_seed: Vec<SeedResult> = mine
            .iter()
            .map(|(_, seed, r)| SeedResult {
                seed: *seed,
                distance: r.metrics.mean_distance_error,
                heading: r.metrics.mean_heading_error,
                f_rms: r.metrics.f_rms,
                f_rms_bands: r.metrics.f_rms_bands,
                fallbacks: r.fallbacks,
            })
            .collect();
        let (dm, ds) = mean_std(&per_seed.iter().map(|s| s.distance).collect::<Vec<_>>());
        let (hm, hs) = mean_std(&per_seed.iter().map(|s| s.heading).collect::<Vec<_>>());
        let (fm, fs) = mean_std(&per_seed.iter().map(|s| s.f_rms).collect::<Vec<_>>());
        let stats: Vec<learn::online::OnlineStats> =
            runs.iter().zip(&learned).filter(|(r, _)| r.0 == c).filter_map(|(_, l)| *l).collect();
        let learner = (!stats.is_empty()).then(|| learn::online::OnlineStats {
            pairs: stats.iter().map(|s| s.pairs).sum(),
            updates: stats.iter().map(|s| s.updates).sum(),
            rollbacks: stats.iter().map(|s| s.rollbacks).sum(),
        });
        let mut steps: Vec<f64> = mine.iter().map(|r| r.2.step_time_median_us).collect();
        steps.sort_by(f64::total_cmp);
        controllers.insert(
            name.to_string(),
            ControllerResult {
                distance_mean: dm,
                heading_mean: hm,
                f_rms: fm,
                distance_std: ds,
                heading_std: hs,
                f_rms_std: fs,
                f_rms_bands: std::array::from_fn(|b| {
                    per_seed.iter().map(|s| s.f_rms_bands[b]).sum::<f64>() / per_seed.len().max(1) as f64
                }),
                step_median_us: steps[steps.len() / 2],
                fallbacks: per_seed.iter().map(|s| s.fallbacks).sum(),
                learner,
                per_seed,
            },
        );
    }
    let nominal = controllers["nominal"].clone();
    let mut reduction_vs_nominal = BTreeMap::new();
    for (name, r) in &controllers {
        if name != "nominal" {
            reduction_vs_nominal.insert(
                name.clone(),
                Reduction {
                    distance: 1.0 - r.distance_mean / nominal.distance_mean,
                    heading: 1.0 - r.heading_mean / nominal.heading_mean,
                    f_rms: 1.0 - r.f_rms / nominal.f_rms,
                },
            );
        }
    }
    // The distance error of run `r` at step `k`.
    let distance = |r: &closed_loop::Run, k: usize| {
        let (q, p) = (r.states[k], r.reference[k]);
        ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt()
    };
    let after_change = base.changes.first().map(|change| {
        let end = base.simulation.duration - change.at;
        let windows: Vec<[f64; 2]> = [[-30.0, 0.0], [0.0, 10.0], [10.0, 20.0], [20.0, 40.0], [40.0, 80.0], [80.0, end]]
            .into_iter()
            .filter(|w| w[0] < end && w[0] + change.at >= 0.0)
            .map(|w| [w[0], w[1].min(end)])
            .collect();
        let mut per = BTreeMap::new();
        for (c, name) in names.iter().enumerate() {
            let mine: Vec<&closed_loop::Run> = runs.iter().filter(|r| r.0 == c).map(|r| &r.2).collect();
            let means = windows
                .iter()
                .map(|w| {
                    let (mut sum, mut n) = (0.0, 0);
                    for r in &mine {
                        for (k, t) in r.t.iter().enumerate() {
                            if *t >= change.at + w[0] && *t < change.at + w[1] {
                                sum += distance(r, k);
                                n += 1;
                            }
                        }
                    }
                    sum / n.max(1) as f64
                })
                .collect();
            per.insert(name.to_string(), means);
        }
        AfterChange { at: change.at, windows, distance: per }
    });
    // Error over time, per controller: the first seed's run, and the mean over seeds.
    std::fs::create_dir_all(req.out).map_err(|e| failed(format!("{}: {e}", req.out.display())))?;
    let mut files = Vec::new();
    for (what, label, unit) in [(0, "distance error", "m"), (1, "|heading error|", "rad")] {
        let mut curves: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
        for (c, name) in names.iter().enumerate() {
            let mine: Vec<&closed_loop::Run> = runs.iter().filter(|r| r.0 == c).map(|r| &r.2).collect();
            let t = mine[0].t.clone();
            let err = |r: &closed_loop::Run, k: usize| {
                if what == 0 {
                    distance(r, k)
                } else {
                    let (q, p) = (r.states[k], r.reference[k]);
                    sim::metrics::wrap(q[2] - p[2]).abs()
                }
            };
            let mean: Vec<f64> =
                (0..t.len()).map(|k| mine.iter().map(|r| err(r, k)).sum::<f64>() / mine.len() as f64).collect();
            curves.push((format!("{name} (mean of {} seeds)", mine.len()), t, mean));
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
        files.extend(plots::line_chart(req.out, stem, &chart).map_err(|e| failed(e.to_string()))?);
    }
    let comparison = Comparison {
        seeds,
        scenario: sc_name,
        weights: wname,
        controllers,
        reduction_vs_nominal,
        online: req.online.clone(),
        after_change,
    };
    Ok((comparison, files))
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
