//! `diagnose`: when a recording and an `asv.toml` model disagree, say where,
//! say which physics the model left out, write it into the model, and show
//! the fit improve.
//!
//! The stages, each a module:
//!
//! 1. [`data`]: the recording as sampling intervals (mean accelerations,
//!    midpoint states, commands), with the checks that it can support an
//!    identification;
//! 2. [`model`]: the model read by the code generator's front end and
//!    interpreted, plus the actuator dynamics it may declare;
//! 3. [`locate`]: where the residual lives (axes, time, regimes, spectrum);
//! 4. [`family`], [`fit`] and [`select`]: the library of candidate physics,
//!    the cross-validated fit, and the forward selection of the smallest set
//!    that explains the residual;
//! 5. [`patch`]: the patched `asv.toml`, read back through the generator;
//! 6. [`replay`]: one-step and open-loop fit of the original and the patched
//!    model, on the held-out recording when there is one;
//! 7. [`report`]: the JSON and Markdown reports.
//!
//! [`diagnose`] runs them in order and returns an [`Analysis`].
//!
//! **May depend on:** `codegen` (the model's front end) and `sim` (the
//! recording format); nothing of the controller side (`tests/tests/architecture.rs`
//! checks the edges).
//!
//! # Example
//!
//! The locate step on a 60 s recording of the nominal model going straight ahead
//! with its surge speed swinging, the commands those of a vessel that also feels
//! a steady 1 N push forward the model lacks: the residual is in surge alone,
//! `1 N / m11 = 1/18 m/s^2`.
//!
//! ```
//! use diagnose::{data::Data, locate, model::VesselModel, replay};
//! use sim::recording::{Recording, Sample};
//!
//! let model = VesselModel::parse(
//!     r#"
//! [solver]
//! name = "demo"
//! horizon = 10
//! dt = 0.1
//!
//! [vehicle]
//! mass = [18.0, 36.0, 2.25]
//! damping = [4.0, 5.33, 0.90]
//!
//! [vehicle.thrusters]
//! a = 0.45
//! b = 0.90
//!
//! [cost]
//! state = [20.0, 20.0, 5.0, 40.0, 40.0, 20.0]
//! input = [1.0, 1.0, 1.0, 1.0]
//! terminal = [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]
//!
//! [bounds.input]
//! lower = [-6.0, -6.0, -6.0, -6.0]
//! upper = [6.0, 6.0, 6.0, 6.0]
//! "#,
//!     "demo.toml",
//! )
//! .unwrap();
//! let (m, d, dt, push) = (18.0, 4.0, 0.1, 1.0);
//! let speed = |k: usize| 0.5 + 0.2 * (0.5 * k as f64 * dt).sin();
//! let (mut x, mut samples) = (0.0, vec![]);
//! for k in 0..=600 {
//!     let (u, u_next) = (speed(k), speed(k + 1));
//!     // The surge thrust that, with the push, takes u to u_next over the period.
//!     let f = m * (u_next - u) / dt + d * 0.5 * (u + u_next) - push;
//!     samples.push(Sample { t: k as f64 * dt, q: [x, 0.0, 0.0, u, 0.0, 0.0], f: vec![f / 2.0, f / 2.0, 0.0, 0.0] });
//!     x += 0.5 * (u + u_next) * dt;
//! }
//! let data = Data::new(&Recording::new(samples).unwrap(), "push.csv", "training").unwrap();
//!
//! let acc = replay::residual_acceleration(&model, &data);
//! let force: Vec<[f64; 3]> = acc.iter().map(|a| [m * a[0], 36.0 * a[1], 2.25 * a[2]]).collect();
//! let location = locate::locate(&model, &data, &acc, &force);
//! let [surge, sway, yaw] = [0, 1, 2].map(|i| &location.axes[i]);
//! assert!(surge.significant && (surge.rms - push / m).abs() < 1e-9, "{surge:?}");
//! assert!(!sway.significant && !yaw.significant);
//! assert!(location.spectrum.peak.is_none(), "a steady push has no spectral peak");
//! ```
#![deny(missing_docs)]

pub mod cases;
pub mod data;
pub mod family;
pub mod fit;
pub mod floor;
pub mod locate;
pub mod model;
pub mod patch;
pub mod rate;
pub mod replay;
pub mod report;
pub mod select;
pub mod sparse;
pub mod split;
pub mod time_forms;

use data::Data;
use family::{Context, Effect, Term};
use fit::Problem;
use locate::{Location, Peak};
use model::VesselModel;
use replay::FitStats;
use serde::Serialize;
use std::collections::BTreeMap;

/// Window length of [`Fit::conditioned`], s.
pub const CONDITIONED_HORIZON: f64 = 5.0;

/// Parameter correlation above which two findings are reported as confounded.
pub const CONFOUNDED_CORRELATION: f64 = 0.9;

/// A finding: one family of missing physics.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Finding {
    /// Family id (see [`Effect::id`]).
    pub effect: &'static str,
    /// The family's form (see [`Effect::forms`]), `None` for a family with one form.
    pub form: Option<&'static str>,
    /// Axes it acts on.
    pub axes: Vec<&'static str>,
    /// Fitted values, SI units and radians.
    pub parameters: BTreeMap<String, f64>,
    /// One standard deviation of each fitted value.
    pub uncertainty: BTreeMap<String, f64>,
    /// Posterior probability that the family belongs in the model, from the
    /// criterion's rise without it (BIC approximation), 0..1.
    pub confidence: f64,
    /// What is missing, in words.
    pub explanation: String,
    /// Other findings this one cannot be told apart from on this recording
    /// (a parameter correlation above 0.9): their sum is well determined, the
    /// split between them is not.
    pub confounded_with: Vec<&'static str>,
    /// What the forces or this recording cannot tell about the family, each
    /// with its reason (e.g. a thruster's position along its own thrust
    /// line); such parameters are not fitted and get no value.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub not_identifiable: Vec<String>,
    /// Fitted parameters that sit at the edge of the range the fit searches
    /// ([`family::term_bounds`]; a physical zero such as no damping or no lag
    /// is not an edge). The recording asks for more than the range holds:
    /// a change beyond any plausible one or, more often, a family standing in
    /// for an effect outside the named ones; a symptom, not a measurement.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub at_bound: Vec<String>,
}

/// A hull change the selection found but the compensation check dropped
/// (see [`fit::Problem::check_compensation`]).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Dropped {
    /// Family id.
    pub effect: &'static str,
    /// Its fitted values before it was dropped.
    pub parameters: BTreeMap<String, f64>,
    /// Why it was dropped, in words.
    pub reason: String,
}

/// Fit before and after.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Fit {
    /// Which recording the fit is measured on: "held-out" or "training".
    pub evaluated_on: &'static str,
    /// The model as given.
    pub before: FitStats,
    /// The patched model.
    pub after: FitStats,
    /// The 5 s open-loop position error of both, each window started from the
    /// state each model estimates from the 2 s before it and weighted by how
    /// well that estimate's noise lets it be predicted at all
    /// ([`replay::conditioned_open_loop`]): where the hull is directionally
    /// unstable at speed, a few windows end metres off for any model, even the
    /// truth's, and decide the plain RMS.
    pub conditioned: replay::Conditioned,
}

/// Facts about a recording.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RecordingInfo {
    /// The file.
    pub file: String,
    /// Samples.
    pub samples: usize,
    /// Length, s.
    pub duration: f64,
    /// Sampling step, s.
    pub dt: f64,
}

/// The diagnosis, as written to JSON.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Diagnosis {
    /// Whether the model and the recording differ by more than measurement noise.
    pub mismatch: bool,
    /// Whether the model as given predicts the evaluation recording's 5 s
    /// windows worse than measurement noise allows
    /// ([`replay::Conditioned::exceeds_floor`]): a mismatch even where no axis
    /// of the one-step residual stands out.
    pub prediction_mismatch: bool,
    /// The missing physics, strongest evidence first.
    pub findings: Vec<Finding>,
    /// Hull changes found together with an actuator or environment family
    /// and dropped because they compensated for its form.
    pub compensation: Vec<Dropped>,
    /// How the lag or delay the selection named was decided again on the
    /// unsmoothed residual ([`rate::resolve`]); absent without either.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actuator_dynamics: Option<rate::RateDecision>,
    /// One-step and open-loop fit before and after the patch.
    pub fit: Fit,
    /// Path of the patched model, when one was written.
    pub patched_model: Option<String>,
    /// What the patch changed, one line each.
    pub patch: Vec<String>,
    /// Axes still above the noise floor after the patch (on the training recording).
    pub unexplained_axes: Vec<&'static str>,
    /// Where the mismatch is, on the training recording with the model as given.
    pub location: Location,
    /// Where the residual is after the patch.
    pub location_after: Location,
    /// The model file.
    pub model: String,
    /// The training recording.
    pub training: RecordingInfo,
    /// The held-out recording.
    pub heldout: Option<RecordingInfo>,
    /// Smoothing window of the fits, s (one wave period when waves are found).
    pub window_seconds: f64,
}

/// Series for plots.
#[derive(Clone, Debug)]
pub struct Series {
    /// Times of the smoothed residuals, s (window centres).
    pub t: Vec<f64>,
    /// Smoothed residual acceleration before the patch, per interval.
    pub before: Vec<[f64; 3]>,
    /// And after.
    pub after: Vec<[f64; 3]>,
    /// The regime variables, smoothed like the residuals.
    pub regimes: Vec<(String, Vec<f64>)>,
    /// Spectrum of the residual force before and after.
    pub spectrum_before: locate::Spectrum,
    /// And after.
    pub spectrum_after: locate::Spectrum,
}

/// Everything a diagnosis produced.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// The report.
    pub diagnosis: Diagnosis,
    /// The fitted explanation.
    pub terms: Vec<Term>,
    /// The patched model's source, when there is something to patch.
    pub patched_source: Option<String>,
    /// Plot data.
    pub series: Series,
}

/// Why a diagnosis could not run.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The model.
    #[error("{0}")]
    Model(#[from] model::ModelError),
    /// A recording.
    #[error("{0}")]
    Data(#[from] data::DataError),
    /// The patch could not be written into the model's document.
    #[error("{0}")]
    Patch(#[from] patch::PatchError),
    /// The patched model did not validate (a bug in the patch writer).
    #[error("the patched model does not validate (this is a bug in asv diagnose):\n{0}")]
    Patched(#[source] model::ModelError),
    /// The patched model's solver could not be generated (a bug in the patch writer).
    #[error("the patched model's solver cannot be generated (this is a bug in asv diagnose):\n{0}")]
    Generate(#[source] codegen::GenerateError),
}

/// A recording's facts.
pub fn info(data: &Data, file: &str) -> RecordingInfo {
    RecordingInfo {
        file: file.to_string(),
        samples: data.q.len(),
        duration: data.t.last().copied().unwrap_or(0.0) - data.t[0],
        dt: data.dt,
    }
}

fn acc_residual(model: &VesselModel, data: &Data) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let acc = replay::residual_acceleration(model, data);
    let m = model.mass();
    let force = acc.iter().map(|a| std::array::from_fn(|i| (0..3).map(|j| m[i][j] * a[j]).sum())).collect();
    (acc, force)
}

/// Runs the whole diagnosis of `model` on the `train` recording (file name
/// `train_file`), measuring the fit on `heldout` when given; `progress` hears
/// what is being done.
pub fn diagnose(
    model: &VesselModel,
    train: &Data,
    train_file: &str,
    heldout: Option<(&Data, &str)>,
    progress: &dyn Fn(&str),
) -> Result<Analysis, Error> {
    diagnose_with(model, train, train_file, heldout, &[], progress)
}

/// [`diagnose`] with the forms `excluded_forms` (`(family, form index)`) left
/// out of the candidate library: how the diagnosis behaves when the truth
/// takes a form it does not know (the concealed-data proof of the
/// compensation check).
pub fn diagnose_with(
    model: &VesselModel,
    train: &Data,
    train_file: &str,
    heldout: Option<(&Data, &str)>,
    excluded_forms: &[(Effect, usize)],
    progress: &dyn Fn(&str),
) -> Result<Analysis, Error> {
    train.check_thrusters(train_file, model)?;
    if let Some((d, file)) = heldout {
        d.check_thrusters(file, model)?;
    }
    progress("replaying the recording through the model");
    let (acc0, force0) = acc_residual(model, train);
    let location = locate::locate(model, train, &acc0, &force0);
    // A wave peak may stand out only once the larger hull errors are explained:
    // without one in the raw residual, select without waves first and look again.
    let mut peak = location.spectrum.peak.clone();
    let without_waves = |window: usize| -> (Data, Vec<Effect>) {
        let mut d = train.clone();
        d.window = window;
        (d, Effect::ALL.into_iter().filter(|e| *e != Effect::Waves && e.applies_to(model)).collect())
    };
    let mut first_pass = None;
    if peak.is_none() {
        let (d, allowed) = without_waves(train.window);
        let ctx = Context::new(model, &d);
        let mut problem = Problem::new(&ctx);
        problem.excluded_forms = excluded_forms.to_vec();
        let (fitted, _) = problem.select(&allowed, progress);
        let pred = ctx.predict(&fitted.terms);
        let remaining: Vec<[f64; 3]> =
            ctx.residual.iter().zip(&pred).map(|(r, p)| std::array::from_fn(|i| r[i] - p[i])).collect();
        peak = locate::spectrum(&remaining, &d.f[..d.intervals()], d.dt).peak;
        if peak.is_none() {
            first_pass = Some(fitted);
        }
    }
    // With a wave peak, smooth over one wave period: the moving average has a
    // zero there, so the random oscillation stops looking like noise to the fit.
    let mut data = train.clone();
    if let Some(p) = &peak {
        data.window = ((p.period / data.dt).round() as usize).max(data.window);
    }
    let ctx = Context::new(model, &data);
    let mut problem = Problem::new(&ctx);
    problem.excluded_forms = excluded_forms.to_vec();
    let fitted = match first_pass {
        Some(f) => f,
        None => {
            let allowed: Vec<Effect> = Effect::ALL.into_iter().filter(|e| e.applies_to(model)).collect();
            problem.select(&allowed, progress).0
        }
    };
    progress("checking that hull changes are not compensating another family's form");
    // DIAGNOSE_NO_COMPENSATION_CHECK switches the check off, to measure what it does.
    let (fitted, mut dropped) = if std::env::var_os("DIAGNOSE_NO_COMPENSATION_CHECK").is_some() {
        (fitted, Vec::new())
    } else {
        problem.check_compensation(fitted)
    };
    progress("deciding the actuator's dynamics at the sampling rate");
    let (fitted, actuator_dynamics) = rate::resolve(&problem, fitted);
    progress("checking whether terms no family has explain the residual better");
    // DIAGNOSE_NO_SPARSE switches the sparse regression off, to measure what it does.
    let mut r_squared = None;
    let replacement = bounded_replacement(&problem, &fitted, peak.as_ref(), (train, train_file), progress)?;
    let (fitted, replacement_patched) = match replacement {
        Some((r, patched)) => {
            dropped.extend(r.dropped);
            r_squared = Some(r.r_squared);
            (r.fitted, Some(patched))
        }
        None => (fitted, None),
    };
    let compensation: Vec<Dropped> = dropped
        .iter()
        .map(|(t, why)| {
            let values = t.parameter_names().iter().zip(&t.theta).zip(&t.active).filter(|(_, a)| **a);
            Dropped {
                effect: t.effect.id(),
                parameters: values.map(|((n, v), _)| (n.to_string(), *v)).collect(),
                reason: why.clone(),
            }
        })
        .collect();
    progress("weighing the evidence for each finding");
    let evidence = problem.evidence(&fitted);
    let cov = problem.covariance(&fitted.terms);
    let se: Vec<f64> = (0..cov.len()).map(|i| cov[i][i].max(0.0).sqrt()).collect();
    let wind_drift = split::split(&fitted.terms, &cov);
    let mut ranges = Vec::new();
    let mut start = 0;
    for term in &fitted.terms {
        ranges.push(start..start + term.dof());
        start += term.dof();
    }
    let confounded = |a: usize| -> Vec<&'static str> {
        (0..fitted.terms.len())
            .filter(|&b| b != a)
            .filter(|&b| {
                ranges[a]
                    .clone()
                    .any(|i| ranges[b].clone().any(|j| (cov[i][j] / (se[i] * se[j])).abs() > CONFOUNDED_CORRELATION))
            })
            .map(|b| fitted.terms[b].effect.id())
            .collect()
    };

    let mut findings: Vec<(f64, Finding)> = Vec::new();
    let mut k = 0;
    for (i, term) in fitted.terms.iter().enumerate() {
        let n = term.dof();
        let errors = &se[k..k + n];
        k += n;
        let axes = axes_of(&ctx, &problem, term);
        let mut f = finding(term, errors, evidence[i], axes, model, peak.as_ref());
        if let (Effect::Unexplained, Some(r2)) = (term.effect, r_squared) {
            let per_axis: Vec<String> = (0..3)
                .filter(|&a| term.active.iter().zip(sparse::dictionary(model)).any(|(on, f)| *on && f.axis == a))
                .map(|a| format!("{} {:.2}", locate::AXES[a], r2[a]))
                .collect();
            f.explanation.push_str(&format!(" R\u{b2} of the residual: {}.", per_axis.join(", ")));
        }
        if let Some(w) = wind_drift {
            add_wind_drift_split(&mut f, term.effect, &w);
        }
        f.confounded_with = confounded(i);
        if !f.confounded_with.is_empty() {
            f.explanation.push_str(&format!(
                " On this recording it overlaps with {}: their combined effect is well determined, the split between them less so.",
                f.confounded_with.join(" and ")
            ));
        }
        if term.effect.is_external() || term.effect == Effect::Unexplained {
            for d in &compensation {
                f.explanation
                    .push_str(&format!(" The {} found with it was dropped as compensation: {}.", d.effect, d.reason));
            }
        }
        findings.push((evidence[i], f));
    }
    findings.sort_by(|a, b| b.0.total_cmp(&a.0));
    let findings: Vec<Finding> = findings.into_iter().map(|(_, f)| f).collect();

    progress("writing and validating the patched model");
    let (patched_source, patched, patch_changes) = match replacement_patched {
        Some(p) => p,
        None => patched_model(model, &fitted.terms, peak.as_ref(), train_file)?,
    };

    let (eval, evaluated_on) = match heldout {
        Some((d, _)) => (d, "held-out"),
        None => (train, "training"),
    };
    progress("measuring the fit before and after");
    // Nothing to patch: the patched model is the model, and each replay runs once.
    let unchanged = patched_source.is_none();
    let patched = if unchanged { model } else { &patched };
    let before = replay::fit_stats(model, eval);
    let after = if unchanged { before.clone() } else { replay::fit_stats(patched, eval) };
    let conditioned = replay::conditioned_open_loop(model, patched, eval, CONDITIONED_HORIZON);
    let (acc1, force1) = acc_residual(patched, train);
    let location_after = locate::locate(patched, train, &acc1, &force1);
    let unexplained_axes = location_after.axes.iter().filter(|a| a.significant).map(|a| a.axis).collect();
    let prediction_mismatch = conditioned.exceeds_floor();
    let mismatch = !findings.is_empty() || location.axes.iter().any(|a| a.significant) || prediction_mismatch;

    let w = train.window;
    let t: Vec<f64> = (0..acc0.len() + 1 - w.min(acc0.len())).map(|k| train.t[k] + 0.5 * w as f64 * train.dt).collect();
    let regimes = locate::regime_variables(train);
    let series = Series {
        t,
        before: train.smooth(&acc0),
        after: train.smooth(&acc1),
        regimes,
        spectrum_before: location.spectrum.clone(),
        spectrum_after: location_after.spectrum.clone(),
    };
    let diagnosis = Diagnosis {
        mismatch,
        prediction_mismatch,
        findings,
        compensation,
        actuator_dynamics,
        fit: Fit { evaluated_on, before, after, conditioned },
        patched_model: None,
        patch: patch_changes,
        unexplained_axes,
        location,
        location_after,
        model: model.file.clone(),
        training: info(train, train_file),
        heldout: heldout.map(|(d, f)| info(d, f)),
        window_seconds: data.window as f64 * data.dt,
    };
    Ok(Analysis { diagnosis, terms: fitted.terms, patched_source, series })
}

/// What a wind found with a wave drift can and cannot say ([`split`]): the
/// determined combinations go into the wind's parameters, and both findings
/// say how the steady push is shared.
fn add_wind_drift_split(f: &mut Finding, effect: Effect, w: &split::WindDriftSplit) {
    match effect {
        Effect::Wind => {
            for (name, value, se) in [
                ("anisotropy", w.anisotropy, w.anisotropy_se),
                ("steady_force", w.steady_force, w.steady_force_se),
                ("steady_direction", w.steady_direction, w.steady_direction_se),
            ] {
                f.parameters.insert(name.into(), value);
                f.uncertainty.insert(name.into(), se);
            }
            f.explanation.push_str(&format!(
                " Found with a wave drift, which pushes as the wind's heading-independent part (X_wind + Y_wind) / 2 \
                 does: the recording determines the heading-dependent part, Y_wind - X_wind = {:.3} ± {:.3} N \
                 (`anisotropy`) and N_wind, and the two steady pushes together, {:.3} ± {:.3} N towards {:.0}° \
                 in the world frame (`steady_force`, `steady_direction`); of it the wind is given {:.3} ± {:.3} N, \
                 the drift the rest.",
                w.anisotropy,
                w.anisotropy_se,
                w.steady_force,
                w.steady_force_se,
                w.steady_direction.to_degrees(),
                w.wind_mean,
                w.wind_mean_se
            ));
        }
        Effect::Waves => f.explanation.push_str(
            " Its steady drift shares its push with the wind's heading-independent part; the wind finding gives their sum.",
        ),
        _ => {}
    }
}

/// The sparse regression's replacement of the families ([`sparse::replace`];
/// none under `DIAGNOSE_NO_SPARSE`, which measures what it does), kept only
/// when its patched model stays finite in the training recording's open-loop
/// windows: a replacement that runs away does not explain the recording,
/// however well its one-step forces fit (a yaw moment in `v r` can feed the
/// turn it grows with).
fn bounded_replacement(
    problem: &Problem,
    fitted: &fit::Fitted,
    peak: Option<&locate::Peak>,
    (train, train_file): (&Data, &str),
    progress: &dyn Fn(&str),
) -> Result<Option<(sparse::Replacement, Patched)>, Error> {
    if std::env::var_os("DIAGNOSE_NO_SPARSE").is_some() {
        return Ok(None);
    }
    let Some(r) = sparse::replace(problem, fitted) else { return Ok(None) };
    let patched = patched_model(problem.ctx.model, &r.fitted.terms, peak, train_file)?;
    if replay::fit_stats(&patched.1, train).open_loop.iter().all(|o| o.position_rmse.is_finite()) {
        Ok(Some((r, patched)))
    } else {
        progress("the unexplained terms' model runs away in open loop; the families are kept");
        Ok(None)
    }
}

/// A patched model: its spec's text (none when nothing was found), the model,
/// and the changes in words ([`patched_model`]).
type Patched = (Option<String>, VesselModel, Vec<String>);

/// The model with `terms` written into its spec, the spec's text and the
/// changes in words; the model itself when nothing was found. A time-varying
/// term goes into the spec at its final value, with a warning. The patched
/// spec must parse and generate, so it runs on a generated solver.
fn patched_model(
    model: &VesselModel,
    terms: &[Term],
    peak: Option<&locate::Peak>,
    train_file: &str,
) -> Result<Patched, Error> {
    if terms.is_empty() {
        return Ok((None, model.clone(), Vec::new()));
    }
    let mut warnings = Vec::new();
    let terms: Vec<Term> = terms
        .iter()
        .map(|t| match time_forms::final_form(t, model) {
            Some((c, why)) => {
                warnings.push(format!("{} (warning: {why})", t.effect.id()));
                c
            }
            None => t.clone(),
        })
        .collect();
    let mut p = patch::patch(model, &terms, peak, train_file)?;
    p.changes.extend(warnings);
    let parsed = VesselModel::parse(&p.source, "patched model").map_err(Error::Patched)?;
    codegen::emit::generate(&parsed.spec).map_err(Error::Generate)?;
    Ok((Some(p.source), parsed, p.changes))
}

/// Axes on which `term` alone changes the prediction by at least half the noise floor.
fn axes_of(ctx: &Context, problem: &Problem, term: &Term) -> Vec<&'static str> {
    let pred = data::moving_average(&ctx.predict(std::slice::from_ref(term)), ctx.data.window);
    let n = pred.len().max(1) as f64;
    let rms: [f64; 3] =
        std::array::from_fn(|i| (pred.iter().map(|p| p[i] * p[i]).sum::<f64>() / n).sqrt() * problem.weights[i]);
    let top = rms.iter().copied().fold(0.0, f64::max);
    (0..3).filter(|&i| rms[i] >= 0.5 && rms[i] >= 0.1 * top).map(|i| locate::AXES[i]).collect()
}

/// Reported parameters of a fitted term with their standard deviations.
fn parameters(term: &Term, se: &[f64], peak: Option<&Peak>) -> (BTreeMap<String, f64>, BTreeMap<String, f64>) {
    let names = term.parameter_names();
    let mut values = BTreeMap::new();
    let mut errors = BTreeMap::new();
    let mut k = 0;
    let mut raw = Vec::new();
    for (i, active) in term.active.iter().enumerate() {
        if *active {
            raw.push((i, term.theta[i], se[k]));
            k += 1;
        }
    }
    let polar = |x: f64, y: f64, sx: f64, sy: f64| {
        let r = x.hypot(y);
        let sr = ((x * sx).powi(2) + (y * sy).powi(2)).sqrt() / r.max(1e-12);
        let sa = ((y * sx).powi(2) + (x * sy).powi(2)).sqrt() / (r * r).max(1e-24);
        (r, y.atan2(x), sr, sa)
    };
    match term.effect {
        Effect::Current if term.form == 1 => {
            // The mean velocity over the knots, and how far speed and direction range.
            let k = term.theta.len() / 2;
            let mean = |c: usize| term.theta[c * k..(c + 1) * k].iter().sum::<f64>() / k as f64;
            let mean_se = |c: usize| (raw[c * k..(c + 1) * k].iter().map(|r| r.2 * r.2).sum::<f64>()).sqrt() / k as f64;
            let (r, a, sr, sa) = polar(mean(0), mean(1), mean_se(0), mean_se(1));
            values.insert("speed".into(), r);
            errors.insert("speed".into(), sr);
            values.insert("direction".into(), a);
            errors.insert("direction".into(), sa);
            let speeds: Vec<f64> = (0..k).map(|j| term.theta[j].hypot(term.theta[k + j])).collect();
            let angles: Vec<f64> =
                (0..k).map(|j| sim::metrics::wrap(term.theta[k + j].atan2(term.theta[j]) - a)).collect();
            let range = |x: &[f64]| {
                x.iter().copied().fold(f64::NEG_INFINITY, f64::max) - x.iter().copied().fold(f64::INFINITY, f64::min)
            };
            values.insert("speed_range".into(), range(&speeds));
            values.insert("direction_range".into(), range(&angles));
        }
        Effect::Current => {
            let (r, a, sr, sa) = polar(term.theta[0], term.theta[1], raw[0].2, raw[1].2);
            values.insert("speed".into(), r);
            errors.insert("speed".into(), sr);
            values.insert("direction".into(), a);
            errors.insert("direction".into(), sa);
        }
        Effect::Waves => {
            let (r, a, sr, sa) = polar(term.theta[0], term.theta[1], raw[0].2, raw[1].2);
            values.insert("drift_force".into(), r);
            errors.insert("drift_force".into(), sr);
            values.insert("drift_direction".into(), a);
            errors.insert("drift_direction".into(), sa);
            values.insert("drift_moment".into(), term.theta[2]);
            errors.insert("drift_moment".into(), raw[2].2);
            if let Some(p) = peak {
                values.insert("frequency".into(), p.omega);
                values.insert("period".into(), p.period);
                values.insert("force_rms".into(), p.band_rms[0].hypot(p.band_rms[1]));
                values.insert("moment_rms".into(), p.band_rms[2]);
            }
        }
        Effect::Wind => {
            for (i, v, s) in raw {
                let v = if i == 1 { sim::metrics::wrap(v) } else { v };
                values.insert(names[i].to_string(), v);
                errors.insert(names[i].to_string(), s);
            }
        }
        _ => {
            for (i, v, s) in raw {
                values.insert(names[i].to_string(), v);
                errors.insert(names[i].to_string(), s);
            }
        }
    }
    (values, errors)
}

fn finding(
    term: &Term,
    se: &[f64],
    evidence: f64,
    axes: Vec<&'static str>,
    model: &VesselModel,
    peak: Option<&Peak>,
) -> Finding {
    let (parameters, uncertainty) = parameters(term, se, peak);
    let confidence = 1.0 / (1.0 + (-0.5 * evidence).exp());
    let mut explanation = report::explain(term, &parameters, &uncertainty, model);
    let not_identifiable = term.relevant_notes(model);
    if !not_identifiable.is_empty() {
        explanation.push_str(&format!(" Not identifiable, so not given a value: {}.", not_identifiable.join("; ")));
    }
    let edges = at_bound(term, model);
    if !edges.is_empty() {
        let each: Vec<String> = edges
            .iter()
            .map(|(name, v, (lo, hi))| {
                format!("{name} = {} (searched {} to {})", report::short(*v), report::short(*lo), report::short(*hi))
            })
            .collect();
        explanation.push_str(&format!(
            " At the edge of the range the fit searches: {}. The recording asks for more than the range \
             holds: either the change is larger than any plausible one or, more often, the family is standing \
             in for an effect outside the named ones. Read it as a symptom, not a measurement.",
            each.join(", ")
        ));
    }
    Finding {
        effect: term.effect.id(),
        form: term.form_name(),
        axes,
        parameters,
        uncertainty,
        confidence,
        explanation,
        confounded_with: Vec::new(),
        not_identifiable,
        at_bound: edges.into_iter().map(|e| e.0).collect(),
    }
}

/// The active parameters of `term` that sit at a nonzero edge of
/// [`family::term_bounds`], with their values and the range: `(name, value, (lo, hi))`.
fn at_bound(term: &Term, model: &VesselModel) -> Vec<(String, f64, (f64, f64))> {
    let names = term.parameter_names();
    (0..term.theta.len())
        .filter(|&i| term.active[i])
        .filter_map(|i| {
            let (lo, hi) = family::term_bounds(term, i, model);
            let v = term.theta[i];
            let at = |b: f64| b != 0.0 && (v - b).abs() <= 1e-6 * b.abs();
            (at(lo) || at(hi)).then(|| (names[i].to_string(), v, (lo, hi)))
        })
        .collect()
}
