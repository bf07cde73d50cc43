//! The experiments of `asv compare` as a library: which controllers, run on
//! which seeds, scored how, and the equal-effort comparison.
//!
//! - [`Kind`] names the controllers a comparison can hold, from the plain
//!   MPC to the classical baselines (an offset-free MPC, a Kalman observer)
//!   and the learning MPCs; [`build`] makes one from a base controller.
//! - [`run_all`] runs a line-up on seeds in parallel, [`summarize`] turns the
//!   runs into the figures of `asv compare` ([`ControllerResult`]).
//! - [`effort_sweep`] scales the input weight `W_R` of every controller
//!   (one generated solver per scale, built into the solver cache), runs the
//!   line-up at each scale, and reads every curve at equal F_RMS
//!   ([`at_equal_f_rms`]): the comparison at equal thrust, which is how a
//!   learning controller must beat a classical one (spending more thrust buys
//!   tracking for any controller).
//!
//! The caller supplies the factory that turns a spec into a base controller
//! (the CLI's: compiled-in solver, else the solver cache), so this crate
//! needs no generated code.

use crate::observer::{Observed, ObserverConfig};
use crate::{Controller, Error, Run, RunOptions};
use learn::online::{OnlineConfig, OnlineStats};
use runtime::WeightsFile;
use serde::Serialize;
use std::collections::BTreeMap;

/// A controller of a comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    /// The plain MPC on the spec's nominal model (residual weights at zero).
    Nominal,
    /// The pretrained residual, fixed.
    Pretrained,
    /// The pretrained residual with the online disturbance estimate (the
    /// `asv compare --online` default: the network's output bias follows what
    /// it leaves unexplained; not the paper's Algorithm 1, see [`Kind::Algorithm1`]).
    Online,
    /// Offset-free MPC: the nominal model with the same output-bias
    /// disturbance estimate and no network.
    OffsetFree,
    /// The nominal model with a Kalman observer: bias and wave oscillators,
    /// the forecast in the plan, the MPC started from the filtered state
    /// ([`crate::observer`]).
    Observer,
    /// The pretrained residual with the Kalman observer.
    NetObserver,
    /// The pretrained residual with the paper's Algorithm 1 (Adam on every
    /// layer, learning rate 3e-7), step-locked.
    Algorithm1,
}

impl Kind {
    /// Every kind, in report order.
    pub const ALL: [Kind; 7] = [
        Kind::Nominal,
        Kind::OffsetFree,
        Kind::Observer,
        Kind::Pretrained,
        Kind::Online,
        Kind::NetObserver,
        Kind::Algorithm1,
    ];

    /// The name in reports and JSON (and on the command line).
    pub fn name(self) -> &'static str {
        match self {
            Kind::Nominal => "nominal",
            Kind::Pretrained => "pretrained",
            Kind::Online => "online",
            Kind::OffsetFree => "offset-free",
            Kind::Observer => "observer",
            Kind::NetObserver => "net+observer",
            Kind::Algorithm1 => "algorithm-1",
        }
    }

    /// The kind of a name, or an error listing the names.
    pub fn parse(name: &str) -> Result<Kind, Error> {
        Kind::ALL.into_iter().find(|k| k.name() == name).ok_or_else(|| Error::Unknown {
            what: "controller",
            name: name.to_string(),
            expected: Kind::ALL.iter().map(|k| k.name()).collect(),
        })
    }

    /// Whether the kind runs the residual network (the others run its weights at zero).
    pub fn uses_network(self) -> bool {
        matches!(self, Kind::Pretrained | Kind::Online | Kind::NetObserver | Kind::Algorithm1)
    }

    /// Whether the kind is a classical baseline (no learned network).
    pub fn is_classical(self) -> bool {
        !self.uses_network()
    }
}

/// What the controllers of a comparison share: the weights and the settings
/// of the online learner and the observer.
#[derive(Clone, Debug)]
pub struct Lineup {
    /// The pretrained residual.
    pub weights: WeightsFile,
    /// Its name in labels and errors (the file).
    pub weights_name: String,
    /// The online disturbance estimate of [`Kind::Online`] and [`Kind::OffsetFree`].
    pub online: OnlineConfig,
    /// The filter of [`Kind::Observer`] and [`Kind::NetObserver`].
    pub observer: ObserverConfig,
}

/// Makes base controllers for a spec (the caller's choice of solver).
pub type Factory<'a> = dyn Fn(&codegen::Spec) -> Result<Box<dyn Controller>, Error> + Sync + 'a;

/// The weights file with every layer at zero: the network's output is zero
/// (the output scale only multiplies), so the model is the nominal one, and
/// an output bias on it is a pure disturbance estimate.
pub fn zero_weights(w: &WeightsFile) -> WeightsFile {
    let mut z = w.clone();
    for l in &mut z.layers {
        l.w.fill(0.0);
        l.b.fill(0.0);
    }
    z
}

/// The weights of a line-up with no trained net, for the classical
/// controllers only: zeros of `spec`'s residual shape (a spec without a
/// residual gets an empty network, which nothing reads).
pub fn no_network(spec: &codegen::Spec) -> WeightsFile {
    let layout = learn::dataset::layout_of(spec).unwrap_or(runtime::ResidualLayout {
        features: Vec::new(),
        history: 0,
        dt: spec.dt,
        hidden: Vec::new(),
        outputs: Vec::new(),
        newest: Vec::new(),
    });
    WeightsFile::zeros(layout)
}

/// Controller `kind` for `spec` (which must have the lineup's residual).
pub fn build(
    kind: Kind,
    spec: &codegen::Spec,
    lineup: &Lineup,
    factory: &Factory<'_>,
) -> Result<Box<dyn Controller>, Error> {
    let mut c = factory(spec)?;
    // The classical controllers need no trained net, only zeros of the spec's
    // own residual shape: the lineup's weights may be another vessel's.
    let zero = match learn::dataset::layout_of(spec) {
        Some(layout) if lineup.weights.check(&layout, &lineup.weights_name).is_err() => WeightsFile::zeros(layout),
        _ => zero_weights(&lineup.weights),
    };
    let weights = if kind.uses_network() { &lineup.weights } else { &zero };
    // The plain MPC keeps the solver's own zero weights (its label stays the
    // solver's), and so do the classical controllers of a spec without a residual.
    if kind != Kind::Nominal && (kind.uses_network() || spec.residual.is_some()) {
        let name = if kind.uses_network() { lineup.weights_name.clone() } else { "zero (nominal model)".to_string() };
        c.set_weights(weights, &name)?;
    }
    Ok(match kind {
        Kind::Nominal | Kind::Pretrained => c,
        Kind::Online => Box::new(crate::online::Online::new(c, spec, weights, lineup.online.clone())?),
        Kind::OffsetFree => {
            // Always the output bias: on a zero network, Adam would be learning from scratch.
            let cfg = OnlineConfig { method: learn::online::OnlineMethod::OutputBias, ..lineup.online.clone() };
            Box::new(crate::online::Online::new(c, spec, weights, cfg)?)
        }
        Kind::Algorithm1 => Box::new(crate::online::Online::new(c, spec, weights, OnlineConfig::paper())?),
        Kind::Observer | Kind::NetObserver => Box::new(Observed::new(c, spec, lineup.observer.clone())?),
    })
}

/// One run of a line-up.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The controller.
    pub kind: Kind,
    /// The scenario seed it ran on.
    pub seed: u64,
    /// What happened.
    pub run: Run,
    /// What online learning did, for the controllers that learn.
    pub learner: Option<OnlineStats>,
}

/// Runs every kind of `kinds` on every seed (the scenario's seed replaced),
/// in parallel; `tick` is called after each run. Errors end the runs.
pub fn run_all(
    spec: &codegen::Spec,
    base: &sim::scenario::Scenario,
    kinds: &[Kind],
    seeds: &[u64],
    lineup: &Lineup,
    factory: &Factory<'_>,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<Outcome>, Error> {
    use rayon::prelude::*;
    let jobs: Vec<(usize, u64)> = (0..kinds.len()).flat_map(|c| seeds.iter().map(move |&s| (c, s))).collect();
    jobs.par_iter()
        .map(|&(c, seed)| {
            let mut sc = base.clone();
            sc.simulation.seed = seed;
            let mut ctl = build(kinds[c], spec, lineup, factory)?;
            let r = crate::run(spec, &sc, ctl.as_mut(), RunOptions::default())?;
            tick();
            Ok(Outcome { kind: kinds[c], seed, run: r, learner: ctl.finish_learning().map(|o| o.learner) })
        })
        .collect()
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
    pub learner: Option<OnlineStats>,
    /// Each seed's metrics.
    pub per_seed: Vec<SeedResult>,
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

/// Mean and sample standard deviation (0 for one value).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (m, s)
}

/// The figures of each kind's runs, by the kind's name.
pub fn summarize(kinds: &[Kind], runs: &[Outcome]) -> BTreeMap<String, ControllerResult> {
    let mut controllers = BTreeMap::new();
    for kind in kinds {
        let mine: Vec<&Outcome> = runs.iter().filter(|o| o.kind == *kind).collect();
        let per_seed: Vec<SeedResult> = mine
            .iter()
            .map(|Outcome { seed, run: r, .. }| SeedResult {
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
        let stats: Vec<OnlineStats> = mine.iter().filter_map(|o| o.learner).collect();
        let learner = (!stats.is_empty()).then(|| OnlineStats {
            pairs: stats.iter().map(|s| s.pairs).sum(),
            updates: stats.iter().map(|s| s.updates).sum(),
            rollbacks: stats.iter().map(|s| s.rollbacks).sum(),
        });
        let mut steps: Vec<f64> = mine.iter().map(|o| o.run.step_time_median_us).collect();
        steps.sort_by(f64::total_cmp);
        controllers.insert(
            kind.name().to_string(),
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
                step_median_us: steps.get(steps.len() / 2).copied().unwrap_or(f64::NAN),
                fallbacks: per_seed.iter().map(|s| s.fallbacks).sum(),
                learner,
                per_seed,
            },
        );
    }
    controllers
}

/// One point of a controller's effort curve.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EffortPoint {
    /// The factor on `W_R`.
    pub scale: f64,
    /// Mean over seeds of the mean distance error, m.
    pub distance_mean: f64,
    /// Mean over seeds of the mean |heading error|, rad.
    pub heading_mean: f64,
    /// Mean over seeds of F_RMS, N.
    pub f_rms: f64,
}

/// The curves read at common F_RMS levels (`None` where a curve does not reach a level).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AtEqual {
    /// The F_RMS levels, N.
    pub levels: Vec<f64>,
    /// Per controller, the distance error at each level, m.
    pub distance: BTreeMap<String, Vec<Option<f64>>>,
    /// Per controller, the |heading error| at each level, rad.
    pub heading: BTreeMap<String, Vec<Option<f64>>>,
}

/// The equal-effort comparison.
#[derive(Clone, Debug, Serialize)]
pub struct EffortSweep {
    /// The factors on `W_R`, as given.
    pub scales: Vec<f64>,
    /// Per controller, one point per scale.
    pub controllers: BTreeMap<String, Vec<EffortPoint>>,
    /// The curves at equal F_RMS.
    pub at_equal_f_rms: AtEqual,
}

/// `value` of a curve at F_RMS `level`, by linear interpolation between the
/// two neighbouring points of the curve sorted by F_RMS (the first such
/// segment); `None` outside the curve's F_RMS range.
pub fn interpolate(points: &[(f64, f64)], level: f64) -> Option<f64> {
    let mut p: Vec<(f64, f64)> = points.iter().copied().filter(|(f, v)| f.is_finite() && v.is_finite()).collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in p.windows(2) {
        let ((f0, v0), (f1, v1)) = (w[0], w[1]);
        if level >= f0 && level <= f1 {
            return Some(if f1 > f0 { v0 + (v1 - v0) * (level - f0) / (f1 - f0) } else { v0 });
        }
    }
    // A single point (or a level exactly at a lone point) is read as it is.
    p.iter().find(|(f, _)| *f == level).map(|(_, v)| *v)
}

/// Most levels of the default grid of [`at_equal_f_rms`].
pub const MAX_DEFAULT_LEVELS: usize = 20;

/// Every curve at the F_RMS `levels`; `levels` empty: a grid over the range
/// the curves span together, of the finest step among 0.1, 0.2, 0.5, 1, 2, 5,
/// 10 ... N that gives at most [`MAX_DEFAULT_LEVELS`] levels (0.1 N for the
/// paper's vessel; 10 or 20 N for a vessel of hundreds of newtons).
pub fn at_equal_f_rms(curves: &BTreeMap<String, Vec<EffortPoint>>, levels: &[f64]) -> AtEqual {
    let levels: Vec<f64> = if levels.is_empty() {
        let all = curves.values().flatten().map(|p| p.f_rms).filter(|f| f.is_finite());
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| (lo.min(f), hi.max(f)));
        if lo.is_finite() {
            // The step as a whole number of tenths of a newton, so the levels are exact decimals.
            let tenths = (0..)
                .flat_map(|e: u32| [1u64, 2, 5].map(|m| m * 10u64.pow(e)))
                .find(|&t| ((hi - lo) * 10.0 / t as f64).floor() as usize + 1 <= MAX_DEFAULT_LEVELS)
                .unwrap_or(1);
            let (a, b) = ((lo * 10.0 / tenths as f64).ceil() as i64, (hi * 10.0 / tenths as f64).floor() as i64);
            (a..=b).map(|i| (i * tenths as i64) as f64 / 10.0).collect()
        } else {
            vec![]
        }
    } else {
        levels.to_vec()
    };
    let read = |get: fn(&EffortPoint) -> f64| -> BTreeMap<String, Vec<Option<f64>>> {
        curves
            .iter()
            .map(|(name, pts)| {
                let xy: Vec<(f64, f64)> = pts.iter().map(|p| (p.f_rms, get(p))).collect();
                (name.clone(), levels.iter().map(|&l| interpolate(&xy, l)).collect())
            })
            .collect()
    };
    AtEqual { distance: read(|p| p.distance_mean), heading: read(|p| p.heading_mean), levels }
}

/// `spec` with its input weight `W_R` (and its input-rate weight `W_D`, so the
/// two keep their ratio) times `scale`, as a solver of its own (name and
/// semantic hash), so the solver cache builds one per scale.
pub fn scaled_spec(spec: &codegen::Spec, scale: f64) -> codegen::Spec {
    let mut s = spec.clone();
    if scale != 1.0 {
        for w in s.weight_input.iter_mut().chain(&mut s.weight_input_rate) {
            *w *= scale;
        }
        let tag: String = format!("{scale}").chars().map(|c| if c.is_ascii_alphanumeric() { c } else { 'p' }).collect();
        s.name = format!("{}_wr{tag}", spec.name);
        s.semantic_hash = s.semantic_hash();
    }
    s
}

/// The line-up at each `W_R` scale on the same seeds. `prepared(scale)` is
/// called once per scale before its runs (after its solver exists), `tick`
/// after every run. Returns the sweep and every scale's runs.
#[allow(clippy::too_many_arguments)]
pub fn effort_sweep(
    spec: &codegen::Spec,
    base: &sim::scenario::Scenario,
    kinds: &[Kind],
    seeds: &[u64],
    scales: &[f64],
    levels: &[f64],
    lineup: &Lineup,
    factory: &Factory<'_>,
    prepared: &mut dyn FnMut(f64),
    tick: &(dyn Fn() + Sync),
) -> Result<(EffortSweep, Vec<(f64, Vec<Outcome>)>), Error> {
    if scales.is_empty() {
        return Err(Error::setting("the effort sweep", "needs at least one scale"));
    }
    if let Some(s) = scales.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(Error::setting("an effort-sweep scale", format!("must be a positive number, found {s}")));
    }
    let mut controllers: BTreeMap<String, Vec<EffortPoint>> = BTreeMap::new();
    let mut all = Vec::new();
    for &scale in scales {
        let s = scaled_spec(spec, scale);
        // Builds (or opens) the scale's solver once, before the parallel runs.
        factory(&s)?;
        prepared(scale);
        let runs = run_all(&s, base, kinds, seeds, lineup, factory, tick)?;
        for (name, r) in summarize(kinds, &runs) {
            controllers.entry(name).or_default().push(EffortPoint {
                scale,
                distance_mean: r.distance_mean,
                heading_mean: r.heading_mean,
                f_rms: r.f_rms,
            });
        }
        all.push((scale, runs));
    }
    let at_equal_f_rms = at_equal_f_rms(&controllers, levels);
    Ok((EffortSweep { scales: scales.to_vec(), controllers, at_equal_f_rms }, all))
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

/// Each controller's reduction against `baseline` (which is left out).
pub fn reductions(controllers: &BTreeMap<String, ControllerResult>, baseline: &str) -> BTreeMap<String, Reduction> {
    let Some(base) = controllers.get(baseline) else { return BTreeMap::new() };
    controllers
        .iter()
        .filter(|(name, _)| name.as_str() != baseline)
        .map(|(name, r)| {
            (
                name.clone(),
                Reduction {
                    distance: 1.0 - r.distance_mean / base.distance_mean,
                    heading: 1.0 - r.heading_mean / base.heading_mean,
                    f_rms: 1.0 - r.f_rms / base.f_rms,
                },
            )
        })
        .collect()
}

/// The distance error of run `r` at step `k`, m.
pub fn distance_at(r: &Run, k: usize) -> f64 {
    let (q, p) = (r.states[k], r.reference[k]);
    ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt()
}

/// The recovery after the scenario's first change, when it has one.
pub fn after_change(base: &sim::scenario::Scenario, kinds: &[Kind], runs: &[Outcome]) -> Option<AfterChange> {
    let change = base.changes.first()?;
    let end = base.simulation.duration - change.at;
    let windows: Vec<[f64; 2]> = [[-30.0, 0.0], [0.0, 10.0], [10.0, 20.0], [20.0, 40.0], [40.0, 80.0], [80.0, end]]
        .into_iter()
        .filter(|w| w[0] < end && w[0] + change.at >= 0.0)
        .map(|w| [w[0], w[1].min(end)])
        .collect();
    let mut per = BTreeMap::new();
    for kind in kinds {
        let mine: Vec<&Run> = runs.iter().filter(|o| o.kind == *kind).map(|o| &o.run).collect();
        let means = windows
            .iter()
            .map(|w| {
                let (mut sum, mut n) = (0.0, 0);
                for r in &mine {
                    for (k, t) in r.t.iter().enumerate() {
                        if *t >= change.at + w[0] && *t < change.at + w[1] {
                            sum += distance_at(r, k);
                            n += 1;
                        }
                    }
                }
                sum / n.max(1) as f64
            })
            .collect();
        per.insert(kind.name().to_string(), means);
    }
    Some(AfterChange { at: change.at, windows, distance: per })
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
    /// Per controller other than nominal (learned and classical alike), its
    /// reduction against nominal; empty when nominal is not in the line-up.
    pub reduction_vs_nominal: BTreeMap<String, Reduction>,
    /// The online learner's settings, when it ran.
    pub online: Option<OnlineConfig>,
    /// The recovery after a mid-run change, when the scenario has one.
    pub after_change: Option<AfterChange>,
    /// The observer's settings, when an observer ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observer: Option<ObserverConfig>,
    /// The equal-effort comparison, with `--effort-sweep`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effort_sweep: Option<EffortSweep>,
}

/// A comparison of `kinds` on `seeds`, scored: the runs are returned too (for plots).
#[allow(clippy::too_many_arguments)]
pub fn compare(
    spec: &codegen::Spec,
    base: &sim::scenario::Scenario,
    scenario_name: &str,
    kinds: &[Kind],
    seeds: &[u64],
    lineup: &Lineup,
    online_ran: bool,
    factory: &Factory<'_>,
    tick: &(dyn Fn() + Sync),
) -> Result<(Comparison, Vec<Outcome>), Error> {
    let runs = run_all(spec, base, kinds, seeds, lineup, factory, tick)?;
    let controllers = summarize(kinds, &runs);
    let observer =
        kinds.iter().any(|k| matches!(k, Kind::Observer | Kind::NetObserver)).then(|| lineup.observer.clone());
    let comparison = Comparison {
        seeds: seeds.to_vec(),
        scenario: scenario_name.to_string(),
        weights: lineup.weights_name.clone(),
        reduction_vs_nominal: reductions(&controllers, Kind::Nominal.name()),
        controllers,
        online: online_ran.then(|| lineup.online.clone()),
        after_change: after_change(base, kinds, &runs),
        observer,
        effort_sweep: None,
    };
    Ok((comparison, runs))
}

/// A controller's figures averaged over the scenarios of a suite.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SuiteMean {
    /// Mean over scenarios of the mean distance error, m.
    pub distance_mean: f64,
    /// Mean over scenarios of the mean |heading error|, rad.
    pub heading_mean: f64,
    /// Mean over scenarios of F_RMS, N.
    pub f_rms: f64,
}

/// One scenario of a suite comparison.
#[derive(Clone, Debug, Serialize)]
pub struct SuiteScenario {
    /// The scenario's name.
    pub name: String,
    /// Its special conditions.
    pub conditions: Vec<String>,
    /// The comparison on it.
    pub comparison: Comparison,
}

/// `asv compare --suite`: every scenario, their mean, and the equal-effort
/// comparison of the mean curves.
#[derive(Clone, Debug, Serialize)]
pub struct SuiteComparison {
    /// The suite's folder.
    pub suite: String,
    /// Which scenarios ran: `scoring`, `tuning` or `all`.
    pub set: String,
    /// Per scenario.
    pub scenarios: Vec<SuiteScenario>,
    /// Per controller, the mean over scenarios (at the spec's `W_R`).
    pub mean: BTreeMap<String, SuiteMean>,
    /// With scales: per controller and scale, the mean over scenarios, read at equal F_RMS.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effort_sweep: Option<EffortSweep>,
}

/// The mean of each controller's figures over `results`.
pub fn suite_mean<'a>(
    results: impl Iterator<Item = &'a BTreeMap<String, ControllerResult>>,
) -> BTreeMap<String, SuiteMean> {
    let mut sums: BTreeMap<String, (f64, f64, f64, usize)> = BTreeMap::new();
    for r in results {
        for (name, c) in r {
            let e = sums.entry(name.clone()).or_default();
            e.0 += c.distance_mean;
            e.1 += c.heading_mean;
            e.2 += c.f_rms;
            e.3 += 1;
        }
    }
    sums.into_iter()
        .map(|(name, (d, h, f, n))| {
            let n = n as f64;
            (name, SuiteMean { distance_mean: d / n, heading_mean: h / n, f_rms: f / n })
        })
        .collect()
}

/// Every scenario of `entries` (name, conditions, scenario), each on `seeds`
/// seeds from its own `simulation.seed`; with `scales`, the effort sweep on
/// each, averaged over the scenarios per scale. `tick` after every run.
#[allow(clippy::too_many_arguments)]
pub fn suite(
    spec: &codegen::Spec,
    suite_name: &str,
    set: &str,
    entries: &[(String, Vec<String>, sim::scenario::Scenario)],
    kinds: &[Kind],
    seeds: u64,
    scales: &[f64],
    levels: &[f64],
    lineup: &Lineup,
    factory: &Factory<'_>,
    tick: &(dyn Fn() + Sync),
) -> Result<SuiteComparison, Error> {
    let mut scenarios = Vec::with_capacity(entries.len());
    let mut swept: Vec<EffortSweep> = Vec::new();
    for (name, conditions, sc) in entries {
        let first = sc.simulation.seed;
        let seeds: Vec<u64> = (first..first + seeds).collect();
        let (comparison, _) =
            compare(spec, sc, name, kinds, &seeds, lineup, kinds.contains(&Kind::Online), factory, tick)?;
        if !scales.is_empty() {
            let (sweep, _) = effort_sweep(spec, sc, kinds, &seeds, scales, levels, lineup, factory, &mut |_| {}, tick)?;
            swept.push(sweep);
        }
        scenarios.push(SuiteScenario { name: name.clone(), conditions: conditions.clone(), comparison });
    }
    let mean = suite_mean(scenarios.iter().map(|s| &s.comparison.controllers));
    let effort_sweep = (!swept.is_empty()).then(|| {
        let mut controllers: BTreeMap<String, Vec<EffortPoint>> = BTreeMap::new();
        for (i, &scale) in scales.iter().enumerate() {
            let mut sums: BTreeMap<&str, (f64, f64, f64)> = BTreeMap::new();
            for sw in &swept {
                for (name, pts) in &sw.controllers {
                    let e = sums.entry(name.as_str()).or_default();
                    e.0 += pts[i].distance_mean;
                    e.1 += pts[i].heading_mean;
                    e.2 += pts[i].f_rms;
                }
            }
            let n = swept.len() as f64;
            for (name, (d, h, f)) in sums {
                controllers.entry(name.to_string()).or_default().push(EffortPoint {
                    scale,
                    distance_mean: d / n,
                    heading_mean: h / n,
                    f_rms: f / n,
                });
            }
        }
        let at_equal_f_rms = at_equal_f_rms(&controllers, levels);
        EffortSweep { scales: scales.to_vec(), controllers, at_equal_f_rms }
    });
    Ok(SuiteComparison { suite: suite_name.to_string(), set: set.to_string(), scenarios, mean, effort_sweep })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// On a random straight line the interpolation is exact, in any point order.
    #[test]
    fn interpolation_is_exact_on_lines() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for _ in 0..200 {
            let (a, b) = (rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
            let mut pts: Vec<(f64, f64)> = (0..6)
                .map(|_| {
                    let f = rng.random_range(0.5..2.5);
                    (f, a + b * f)
                })
                .collect();
            pts.sort_by(|x, y| x.0.total_cmp(&y.0));
            let (lo, hi) = (pts[0].0, pts[5].0);
            // Shuffle: the function sorts by F_RMS itself.
            pts.swap(0, 4);
            let level = rng.random_range(lo..hi);
            let v = interpolate(&pts, level).unwrap();
            assert!((v - (a + b * level)).abs() < 1e-12, "{v} vs {}", a + b * level);
            assert_eq!(interpolate(&pts, hi + 0.01), None);
            assert_eq!(interpolate(&pts, lo - 0.01), None);
        }
    }

    #[test]
    fn levels_default_to_the_common_grid_and_unreached_levels_are_null() {
        let pt = |f: f64, d: f64| EffortPoint { scale: 1.0, distance_mean: d, heading_mean: d / 2.0, f_rms: f };
        let mut curves = BTreeMap::new();
        curves.insert("a".to_string(), vec![pt(0.95, 0.2), pt(1.35, 0.1)]);
        curves.insert("b".to_string(), vec![pt(1.15, 0.05), pt(1.62, 0.01)]);
        let e = at_equal_f_rms(&curves, &[]);
        assert_eq!(e.levels, vec![1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6]);
        let a = &e.distance["a"];
        assert!((a[0].unwrap() - (0.2 - 0.1 * 0.05 / 0.4)).abs() < 1e-12);
        assert_eq!(a[4], None);
        assert_eq!(e.distance["b"][0], None);
        assert!((e.heading["b"][6].unwrap() - 0.5 * (0.05 - 0.04 * 0.45 / 0.47)).abs() < 1e-12);
    }

    /// A vessel of hundreds of newtons gets a coarser grid, not thousands of levels.
    #[test]
    fn the_default_grid_has_at_most_twenty_levels() {
        let pt = |f: f64| EffortPoint { scale: 1.0, distance_mean: 0.1, heading_mean: 0.1, f_rms: f };
        for (lo, hi, want) in
            [(41.7, 253.0, vec![60.0, 80.0, 240.0]), (0.93, 41.2, vec![5.0, 10.0, 40.0]), (0.0, 0.0, vec![0.0])]
        {
            let mut curves = BTreeMap::new();
            curves.insert("a".to_string(), vec![pt(lo), pt(hi)]);
            let e = at_equal_f_rms(&curves, &[]);
            assert!(!e.levels.is_empty() && e.levels.len() <= MAX_DEFAULT_LEVELS, "{lo}-{hi}: {:?}", e.levels);
            assert!(e.levels.iter().all(|l| (lo..=hi).contains(l)), "{lo}-{hi}: {:?}", e.levels);
            assert_eq!(
                (e.levels[0], e.levels.get(1).copied(), *e.levels.last().unwrap()),
                (want[0], want.get(1).copied(), want[want.len() - 1]),
                "{lo}-{hi}: {:?}",
                e.levels
            );
        }
    }

    #[test]
    fn scaled_specs_are_solvers_of_their_own() {
        let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../asv.toml")).unwrap();
        let spec = codegen::Spec::parse(&src, "asv.toml").unwrap();
        let same = scaled_spec(&spec, 1.0);
        assert_eq!(same.semantic_hash, spec.semantic_hash);
        let half = scaled_spec(&spec, 0.5);
        assert_eq!(half.name, "asv_wr0p5");
        assert_eq!(half.weight_input, vec![0.5; 4]);
        assert_ne!(half.semantic_hash, spec.semantic_hash);
        assert_eq!(half.semantic_hash, half.semantic_hash());
        let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../specs/input_rate.toml")).unwrap();
        let rate = codegen::Spec::parse(&src, "input_rate.toml").unwrap();
        let half = scaled_spec(&rate, 0.5);
        assert_eq!((half.weight_input.clone(), half.weight_input_rate.clone()), (vec![0.5; 4], vec![1.0; 4]));
    }

    #[test]
    fn kinds_round_trip_their_names() {
        for k in Kind::ALL {
            assert_eq!(Kind::parse(k.name()).ok(), Some(k));
        }
        let e = Kind::parse("plain").unwrap_err();
        assert!(matches!(e, Error::Unknown { .. }) && e.to_string().contains("offset-free"), "{e}");
    }
}
