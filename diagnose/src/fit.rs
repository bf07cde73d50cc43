//! Fitting candidate explanations and choosing among them.
//!
//! Every fit matches the smoothed measured residual force with the smoothed
//! change a candidate predicts (the same moving average on both sides, see
//! [`crate::data`]), weighted per axis by the noise floor, by
//! Levenberg-Marquardt with forward-difference Jacobians and parameters held
//! inside physical bounds. Threshold-like parameters (dead-zone, saturation,
//! lag, delay, wind direction) are started from a grid.
//!
//! Selection is forward stepwise on a cross-validated criterion: contiguous
//! folds (five on a recording of up to 180 s, one per 36 s beyond, see
//! [`folds`]), each fitted without the fold and a window either side,
//! scored on the fold; the criterion is `n ln(cv_mse) + p ln(n)` with `n` the
//! number of independent windows, so a family must predict unseen data better
//! by more than its parameters cost. Parameter uncertainty is the
//! heteroscedasticity-and-autocorrelation-consistent (Newey-West) covariance,
//! because the smoothed residuals are correlated over a window.

use crate::family::{term_bounds, Context, Effect, Term};

/// The fewest folds of the cross-validation.
pub const MIN_FOLDS: usize = 5;

/// Folds of the cross-validation on a recording of `seconds`: one per knot
/// interval of the slowly varying current ([`crate::family::current_knots`]),
/// at least [`MIN_FOLDS`]. A contiguous fold leaves the current's knots inside
/// it to their neighbours, so a fold longer than the current's correlation
/// time scores the varying form on a current it cannot know, however well
/// the form fits: on X4's 440 s recording five 88 s folds made a 50 s current
/// cost more than a wind and a thruster family. A 180 s recording keeps five.
pub fn folds(seconds: f64) -> usize {
    (crate::family::current_knots(seconds) - 1).max(MIN_FOLDS)
}
/// A family is named only when it lowers the criterion by this much: "strong"
/// evidence on the usual BIC scale (Kass and Raftery: a difference above 6),
/// so that a small systematic misfit of one family is not patched by another.
pub const STRONG_EVIDENCE: f64 = 6.0;
/// A hull parameter moves on a split of the recording when its fits on the
/// two parts differ by more than this many standard errors and by more than
/// half its change from the model.
pub const COMPENSATION_Z: f64 = 3.0;
/// Hull changes are compensation when some hull parameter moves on at least
/// this many of the three splits (halves in time, thrust level, speed): a
/// real hull error is the same everywhere, and one split alone can move with
/// a disturbance that changes over the recording.
pub const COMPENSATION_SPLITS: usize = 2;
/// A per-thruster parameter is not identifiable from a recording when its
/// Jacobian column keeps less than this fraction of its length after
/// projecting out the family's earlier parameters (a correlation above
/// 0.9999995: only exact dependence, a weak one is left to the |z| pruning).
pub const IDENTIFIABLE: f64 = 1e-3;
/// Parameters of per-axis or per-thruster families are kept only above this |z|.
pub const KEEP_Z: f64 = 3.0;
/// ... and only when they change the model's value by more than this fraction:
/// a 0.2 % weaker thruster may be statistically detectable on a long recording
/// but is within what any model is accurate to, and not worth a finding.
pub const MIN_RELATIVE_CHANGE: f64 = 0.02;

/// The fitting problem of one recording.
pub struct Problem<'a> {
    /// Model and data.
    pub ctx: &'a Context<'a>,
    /// Smoothed measured residual force.
    pub target: Vec<[f64; 3]>,
    /// Per-axis weights, 1 / noise floor.
    pub weights: [f64; 3],
    /// Indices into the smoothed series used in fits (every `stride`-th).
    pub points: Vec<usize>,
    /// Number of independent windows, the `n` of the criterion.
    pub n_eff: f64,
    /// Folds of the cross-validation ([`folds`]).
    pub folds: usize,
    /// Newey-West lag in points.
    pub hac_lag: usize,
    /// Forms left out of the library `(family, form)`: to test what the
    /// diagnosis does when the truth takes a form it does not know.
    pub excluded_forms: Vec<(Effect, usize)>,
}

/// A fitted candidate.
#[derive(Clone, Debug)]
pub struct Fitted {
    /// The terms with their fitted values.
    pub terms: Vec<Term>,
    /// Weighted sum of squares on all points.
    pub sse: f64,
    /// Cross-validated mean square (weighted, per residual entry).
    pub cv_mse: f64,
    /// The selection criterion.
    pub criterion: f64,
}

/// Grid of the start of a step's time: this many parts of the recording.
pub const STEP_GRID: usize = 16;

/// Prior scale of an environmental force (wind coefficients, wave drift), N,
/// on the paper's vessel; times [`crate::model::VesselModel::thrust_scale`] on another.
pub const PRIOR_FORCE: f64 = 3.0;
/// Prior scale of an environmental yaw moment, N m, on the paper's vessel;
/// times [`crate::model::VesselModel::yaw_scale`] on another.
pub const PRIOR_MOMENT: f64 = 0.5;

/// Prior scale of the change of a slowly varying current from one knot to the
/// next, m/s: a random walk between knots, so that a knot the data of a
/// cross-validation fold leave undetermined follows its neighbours instead of
/// running off.
pub const PRIOR_CURRENT_STEP: f64 = 0.03;

/// A weak zero-mean Gaussian prior on the environmental forces, as residual
/// terms (`theta / scale`). Wind at high speed and wave drift both push with a
/// heading-dependent force; with both in the model, two large opposite forces
/// fit as well as the true small ones, and the prior picks the small ones. A
/// force of one newton costs 0.1 of one residual sample's variance (on the
/// paper's vessel; the scales follow the vessel's thrust and yaw authority).
fn prior(terms: &[Term], model: &crate::model::VesselModel) -> Vec<f64> {
    let (force, moment) = (PRIOR_FORCE * model.thrust_scale(), PRIOR_MOMENT * model.yaw_scale());
    let mut out = Vec::new();
    for t in terms {
        match t.effect {
            Effect::Wind => out.extend([t.theta[2] / force, t.theta[3] / force, t.theta[4] / moment]),
            Effect::Waves => out.extend([t.theta[0] / force, t.theta[1] / force, t.theta[2] / moment]),
            Effect::Current if t.form == 1 => {
                let k = t.theta.len() / 2;
                for c in 0..2 {
                    for j in 0..k - 1 {
                        out.push((t.theta[c * k + j + 1] - t.theta[c * k + j]) / PRIOR_CURRENT_STEP);
                    }
                }
            }
            _ => {}
        }
    }
    out
}

/// How much a family must lower the criterion. Waves are only ever candidates
/// when the spectrum shows their peak, which is strong evidence of its own; the
/// criterion then only has to say that their drift terms predict better.
pub(crate) fn margin(term: &Term) -> f64 {
    if term.effect == Effect::Waves {
        0.0
    } else {
        STRONG_EVIDENCE
    }
}

/// Where each free parameter lives: (term, parameter), in the order of
/// [`Problem::covariance`] and [`Problem::standard_errors`].
pub fn free(terms: &[Term]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (t, term) in terms.iter().enumerate() {
        for (i, a) in term.active.iter().enumerate() {
            if *a {
                out.push((t, i));
            }
        }
    }
    out
}

fn fd_step(effect: Effect, i: usize, value: f64, model: &crate::model::VesselModel) -> f64 {
    match (effect, i) {
        // The time of a step: a tenth of a second (the step is spread over the interval it falls in).
        (Effect::ThrusterEfficiency, i) if i == 2 * model.nu() => 0.1,
        (Effect::ActuatorLag, 1) => 0.02,
        // 0.05 N at the paper's 6 N bound.
        (Effect::ThrusterDeadzone, _) | (Effect::ThrusterSaturation, _) => 0.05 * model.thrust_scale(),
        (Effect::ActuatorLag, _) | (Effect::InputDelay, _) => 0.01,
        (Effect::Wind, 1) => 1e-3,
        (Effect::Wind, 0) => 1e-2,
        _ => 1e-6 * value.abs().max(1.0),
    }
}

/// Solves the symmetric positive-definite system `a x = b` by Cholesky; `None` if it is not.
pub fn cholesky_solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    codegen::numerics::cholesky_solve(a, b)
}

fn inverse(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut cols = Vec::with_capacity(n);
    for j in 0..n {
        let e: Vec<f64> = (0..n).map(|i| if i == j { 1.0 } else { 0.0 }).collect();
        cols.push(cholesky_solve(a, &e)?);
    }
    Some((0..n).map(|i| (0..n).map(|j| cols[j][i]).collect()).collect())
}

impl<'a> Problem<'a> {
    /// The problem of `ctx`'s recording.
    pub fn new(ctx: &'a Context<'a>) -> Problem<'a> {
        let w = ctx.data.window;
        let target = crate::data::moving_average(&ctx.residual, w);
        let weights =
            crate::floor::force_floor(ctx.model, crate::floor::noise_floor(ctx.model, ctx.data, w)).map(|s| 1.0 / s);
        let stride = (w / 2).max(1);
        let points: Vec<usize> = (0..target.len()).step_by(stride).collect();
        let n_eff = (ctx.data.intervals() as f64 / w as f64).max(2.0);
        let hac_lag = (2 * w).div_ceil(stride);
        let folds = folds(ctx.data.intervals() as f64 * ctx.data.dt);
        Problem { ctx, target, weights, points, n_eff, folds, hac_lag, excluded_forms: Vec::new() }
    }

    /// Weighted residuals `w (target - prediction)` at `subset`, three per point.
    pub fn residuals(&self, terms: &[Term], subset: &[usize]) -> Vec<f64> {
        let pred = crate::data::moving_average(&self.ctx.predict(terms), self.ctx.data.window);
        let mut out = Vec::with_capacity(3 * subset.len());
        for &j in subset {
            for i in 0..3 {
                out.push(self.weights[i] * (self.target[j][i] - pred[j][i]));
            }
        }
        out
    }

    /// Weighted sum of squares at `subset`.
    pub fn sse(&self, terms: &[Term], subset: &[usize]) -> f64 {
        self.residuals(terms, subset).iter().map(|r| r * r).sum()
    }

    /// The fit's objective: the weighted residuals and the prior's terms.
    fn objective(&self, terms: &[Term], subset: &[usize]) -> Vec<f64> {
        let mut r = self.residuals(terms, subset);
        r.extend(prior(terms, self.ctx.model));
        r
    }

    fn jacobian(&self, terms: &[Term], subset: &[usize], r0: &[f64], with_prior: bool) -> Vec<Vec<f64>> {
        let model = self.ctx.model;
        free(terms)
            .into_iter()
            .map(|(t, i)| {
                let mut moved = terms.to_vec();
                let x = moved[t].theta[i];
                let (lo, hi) = term_bounds(&moved[t], i, model);
                let mut h = fd_step(moved[t].effect, i, x, model);
                if x + h > hi {
                    h = -h;
                }
                moved[t].theta[i] = (x + h).clamp(lo, hi);
                let h = moved[t].theta[i] - x;
                let r = if with_prior { self.objective(&moved, subset) } else { self.residuals(&moved, subset) };
                // r is target - prediction; the column is d r / d theta.
                r.iter().zip(r0).map(|(a, b)| (a - b) / h).collect()
            })
            .collect()
    }

    /// Levenberg-Marquardt on the active parameters of `terms` over `subset`,
    /// at most `max_iter` iterations; returns the final sum of squares.
    pub fn fit(&self, terms: &mut [Term], subset: &[usize], max_iter: usize) -> f64 {
        let model = self.ctx.model;
        let idx = free(terms);
        let mut r = self.objective(terms, subset);
        let mut sse: f64 = r.iter().map(|x| x * x).sum();
        if idx.is_empty() {
            return sse;
        }
        let mut lambda = 1e-3;
        for _ in 0..max_iter {
            let jac = self.jacobian(terms, subset, &r, true);
            let p = idx.len();
            let mut a = vec![vec![0.0; p]; p];
            let mut g = vec![0.0; p];
            for i in 0..p {
                for j in 0..=i {
                    let s: f64 = jac[i].iter().zip(&jac[j]).map(|(x, y)| x * y).sum();
                    a[i][j] = s;
                    a[j][i] = s;
                }
                g[i] = -jac[i].iter().zip(&r).map(|(x, y)| x * y).sum::<f64>();
            }
            let mut improved = false;
            for _ in 0..12 {
                let mut damped = a.clone();
                for i in 0..p {
                    damped[i][i] += lambda * a[i][i].max(1e-12) + 1e-12;
                }
                let Some(step) = cholesky_solve(&damped, &g) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut trial = terms.to_vec();
                for (k, &(t, i)) in idx.iter().enumerate() {
                    let (lo, hi) = term_bounds(&trial[t], i, model);
                    trial[t].theta[i] = (trial[t].theta[i] + step[k]).clamp(lo, hi);
                }
                trial.iter_mut().for_each(crate::family::project_joint);
                let rt = self.objective(&trial, subset);
                let st: f64 = rt.iter().map(|x| x * x).sum();
                if st < sse {
                    let gain = (sse - st) / sse.max(1e-300);
                    terms.clone_from_slice(&trial);
                    r = rt;
                    sse = st;
                    lambda = (lambda / 3.0).max(1e-9);
                    improved = gain > 1e-9;
                    break;
                }
                lambda *= 4.0;
            }
            if !improved {
                break;
            }
        }
        sse
    }

    /// One standard deviation per active parameter of the fitted `terms`, in order.
    pub fn standard_errors(&self, terms: &[Term]) -> Vec<f64> {
        let c = self.covariance(terms);
        (0..c.len()).map(|i| c[i][i].max(0.0).sqrt()).collect()
    }

    /// Newey-West covariance of the active parameters at the fitted `terms`, over all points.
    pub fn covariance(&self, terms: &[Term]) -> Vec<Vec<f64>> {
        self.covariance_on(terms, &self.points)
    }

    /// Newey-West covariance of the active parameters of `terms` fitted on `subset`.
    pub fn covariance_on(&self, terms: &[Term], subset: &[usize]) -> Vec<Vec<f64>> {
        let idx = free(terms);
        if idx.is_empty() {
            return Vec::new();
        }
        let r = self.residuals(terms, subset);
        let jac = self.jacobian(terms, subset, &r, false);
        let p = idx.len();
        let npts = subset.len();
        let mut a = vec![vec![0.0; p]; p];
        for i in 0..p {
            for j in 0..p {
                a[i][j] = jac[i].iter().zip(&jac[j]).map(|(x, y)| x * y).sum();
            }
        }
        // Score contributions per point.
        let scores: Vec<Vec<f64>> = (0..npts)
            .map(|t| (0..p).map(|i| (0..3).map(|c| jac[i][3 * t + c] * r[3 * t + c]).sum()).collect())
            .collect();
        let mut s = vec![vec![0.0; p]; p];
        for lag in 0..=self.hac_lag {
            let w = if lag == 0 { 1.0 } else { 1.0 - lag as f64 / (self.hac_lag as f64 + 1.0) };
            for t in lag..npts {
                for i in 0..p {
                    for j in 0..p {
                        let v = scores[t][i] * scores[t - lag][j];
                        s[i][j] += w * v;
                        if lag > 0 {
                            s[j][i] += w * v;
                        }
                    }
                }
            }
        }
        let Some(ainv) = inverse(&a) else {
            return (0..p).map(|i| (0..p).map(|j| if i == j { f64::INFINITY } else { 0.0 }).collect()).collect();
        };
        // A^-1 S A^-1 (the sandwich; J here is d r / d theta with r = target - prediction).
        (0..p)
            .map(|i| {
                (0..p)
                    .map(|j| (0..p).map(|k| (0..p).map(|l| ainv[i][k] * s[k][l] * ainv[l][j]).sum::<f64>()).sum())
                    .collect()
            })
            .collect()
    }

    /// Cross-validated mean square of `terms`, each fold fitted from `terms`' values.
    pub fn cv_mse(&self, terms: &[Term]) -> f64 {
        let n = self.points.len();
        let w = self.ctx.data.window;
        let mut total = 0.0;
        let mut count = 0usize;
        for fold in 0..self.folds {
            let (lo, hi) = (fold * n / self.folds, (fold + 1) * n / self.folds);
            let (t_lo, t_hi) = (self.points[lo], self.points[hi - 1]);
            let test: Vec<usize> = self.points[lo..hi].to_vec();
            let train: Vec<usize> = self.points.iter().copied().filter(|&j| j + w <= t_lo || j >= t_hi + w).collect();
            let mut fitted = terms.to_vec();
            if !free(&fitted).is_empty() {
                self.fit(&mut fitted, &train, 6);
            }
            total += self.sse(&fitted, &test);
            count += 3 * test.len();
        }
        total / count as f64
    }

    /// The criterion of a fitted candidate.
    pub fn criterion(&self, terms: &[Term]) -> (f64, f64) {
        let cv = self.cv_mse(terms);
        let p: usize = terms.iter().map(|t| t.dof()).sum();
        (self.n_eff * cv.max(1e-300).ln() + p as f64 * self.n_eff.ln(), cv)
    }

    /// In-sample information criterion of fitted `terms`, the quick stand-in
    /// for [`Problem::criterion`] when choosing between the forms of a family:
    /// `n ln(sse / points) + p ln(n)`.
    pub fn quick_criterion(&self, terms: &[Term]) -> f64 {
        let p: usize = terms.iter().map(|t| t.dof()).sum();
        let sse = self.sse(terms, &self.points) / (3 * self.points.len()) as f64;
        self.n_eff * sse.max(1e-300).ln() + p as f64 * self.n_eff.ln()
    }

    /// Starts family `effect` on top of the fitted `base` in each of its forms
    /// and keeps the form with the lowest [`Problem::quick_criterion`].
    /// The other forms are tried only when the first form the library has
    /// improves on `base` at all: a family that explains nothing in one form
    /// does not in another, and the varying current and the second-order lag
    /// are the costliest fits of the library.
    pub fn add(&self, base: &[Term], effect: Effect) -> Vec<Term> {
        let forms = effect.forms().len().max(1);
        let base_criterion = self.quick_criterion(base);
        let mut best: Option<(f64, Vec<Term>)> = None;
        for form in (0..forms).filter(|f| !self.excluded_forms.contains(&(effect, *f))) {
            if best.as_ref().is_some_and(|b| b.0 >= base_criterion) {
                break;
            }
            let first = best.as_ref().map(|b| &b.1[b.1.len() - 1]);
            let terms = self.add_form_from(base, effect, form, first);
            // A change over time must be strongly evidenced against the constant form.
            let varying = matches!((effect, form), (Effect::ThrusterEfficiency, 1) | (Effect::LinearDampingError, 1));
            let c = self.quick_criterion(&terms) + if varying { STRONG_EVIDENCE } else { 0.0 };
            if std::env::var_os("DIAGNOSE_TRACE").is_some() && forms > 1 {
                eprintln!("    form {:?} {:?}: quick criterion {c:.1}", effect, effect.form_name(form));
            }
            if best.as_ref().is_none_or(|b| c < b.0) {
                best = Some((c, terms));
            }
        }
        best.expect("a library keeps at least one form of every family").1
    }

    /// Starts form `form` of family `effect` on top of the fitted `base`: grid
    /// search of its threshold-like parameter, then a joint fit of everything.
    pub fn add_form(&self, base: &[Term], effect: Effect, form: usize) -> Vec<Term> {
        self.add_form_from(base, effect, form, None)
    }

    /// [`Problem::add_form`], the varying current started from `constant`
    /// (a fitted constant current) when given.
    fn add_form_from(&self, base: &[Term], effect: Effect, form: usize, constant: Option<&Term>) -> Vec<Term> {
        let model = self.ctx.model;
        let mut terms = base.to_vec();
        let mut term = Term::neutral_form(effect, form, model);
        if effect == Effect::Current && form == 1 {
            // The varying current starts from the constant one at every knot.
            let fitted;
            let constant = match constant.filter(|t| t.form == 0) {
                Some(t) => t,
                None => {
                    fitted = self.add_form(base, effect, 0);
                    &fitted[fitted.len() - 1]
                }
            };
            let c = &constant.theta;
            let data = self.ctx.data;
            let k = crate::family::current_knots(data.intervals() as f64 * data.dt);
            term.theta = (0..2 * k).map(|i| c[i / k]).collect();
            term.active = vec![true; 2 * k];
            term.names = crate::family::current_varying_names(k);
        }
        let grid: Vec<f64> = match effect {
            Effect::ActuatorLag => vec![0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.45, 0.7, 1.0],
            Effect::InputDelay => (1..=20).map(|k| 0.05 * k as f64).collect(),
            // 0.1-3 N at the paper's 6 N bound.
            Effect::ThrusterDeadzone => {
                let scale = self.ctx.model.thrust_scale();
                (1..=30).map(|k| 0.1 * k as f64 * scale).collect()
            }
            Effect::ThrusterAsymmetry => (1..=12).map(|k| 0.2 * k as f64).collect(),
            Effect::ThrusterSaturation => {
                let fmax = self.ctx.data.f.iter().flatten().fold(0.0f64, |m, f| m.max(f.abs()));
                let scale = self.ctx.model.thrust_scale();
                (1..).map(|k| 0.25 * k as f64 * scale).take_while(|s| *s < fmax).collect()
            }
            _ => Vec::new(),
        };
        if !grid.is_empty() {
            // A common value for every parameter of the form (per-thruster
            // ratios start equal); a second-order lag also tries two damping ratios.
            let zetas: &[f64] = if effect == Effect::ActuatorLag && form == 1 { &[0.6, 1.0] } else { &[f64::NAN] };
            let mut best = (f64::INFINITY, term.theta.clone());
            for g in grid {
                for &zeta in zetas {
                    let mut trial_term = term.clone();
                    if effect == Effect::ActuatorLag {
                        trial_term.theta[0] = g;
                        if form == 1 {
                            trial_term.theta[1] = zeta;
                        }
                    } else {
                        trial_term.theta.iter_mut().for_each(|x| *x = g);
                    }
                    let mut trial = terms.clone();
                    trial.push(trial_term.clone());
                    let s = self.sse(&trial, &self.points);
                    if s < best.0 {
                        best = (s, trial_term.theta);
                    }
                }
            }
            term.theta = best.1;
        }
        if effect == Effect::Wind {
            // Direction and speed from a grid, the three coefficients fitted at each.
            let mut best = (f64::INFINITY, term.clone());
            for speed in [3.0, 8.0] {
                for k in 0..12 {
                    let mut t = term.clone();
                    t.theta[0] = speed;
                    t.theta[1] = -std::f64::consts::PI + k as f64 * std::f64::consts::PI / 6.0;
                    t.active = vec![false, false, true, true, true];
                    let mut trial = terms.clone();
                    trial.push(t);
                    let s = self.fit(&mut trial, &self.points, 2);
                    if s < best.0 {
                        let mut t = trial.pop().expect("pushed above");
                        t.active = vec![true; 5];
                        best = (s, t);
                    }
                }
            }
            term = best.1;
        }
        if effect == Effect::ThrusterEfficiency && form == 1 {
            // The time of the step from a grid over the recording, the values fitted at each.
            let nu = model.nu();
            let (t0, t1) = (self.ctx.data.t[0], self.ctx.data.t[self.ctx.data.intervals()]);
            let mut best = (f64::INFINITY, term.clone());
            for k in 1..STEP_GRID {
                let mut t = term.clone();
                t.theta[2 * nu] = t0 + (t1 - t0) * k as f64 / STEP_GRID as f64;
                t.active[2 * nu] = false;
                let mut trial = terms.clone();
                trial.push(t);
                let s = self.fit(&mut trial, &self.points, 3);
                if s < best.0 {
                    let mut t = trial.pop().expect("pushed above");
                    t.active[2 * nu] = true;
                    best = (s, t);
                }
            }
            term = best.1;
        }
        if effect.is_per_thruster() {
            self.mark_unidentifiable(&terms, &mut term);
        }
        terms.push(term);
        self.fit(&mut terms, &self.points, 30);
        if effect == Effect::ThrusterEfficiency && form == 1 {
            self.refine_step(&mut terms);
            self.fit(&mut terms, &self.points, 30);
        }
        terms
    }

    /// Refines the time of the last term's step (a piecewise-linear function
    /// of it, which the Gauss-Newton steps barely move) by scans of narrowing
    /// spacing, from the grid's spacing down to a tenth of a second.
    fn refine_step(&self, terms: &mut [Term]) {
        let nu = self.ctx.model.nu();
        let last = terms.len() - 1;
        let i = 2 * nu;
        let span = self.ctx.data.t[self.ctx.data.intervals()] - self.ctx.data.t[0];
        let mut spacing = span / STEP_GRID as f64;
        while spacing > 0.05 {
            let centre = terms[last].theta[i];
            let step = spacing / 5.0;
            let mut best = (self.sse(terms, &self.points), centre);
            for k in -5..=5 {
                let mut trial = terms.to_vec();
                trial[last].theta[i] = centre + k as f64 * step;
                let s = self.sse(&trial, &self.points);
                if s < best.0 {
                    best = (s, trial[last].theta[i]);
                }
            }
            terms[last].theta[i] = best.1;
            spacing = step;
        }
    }

    /// Switches off the parameters of `term` (a per-thruster family started
    /// on top of `base`) that this recording cannot tell apart: one whose
    /// effect on the fit is nil (a thruster never commanded, no reverse
    /// thrust), or the same as a combination of the family's other
    /// parameters' (two thrusters always commanded alike). Gram-Schmidt on
    /// the columns of the Jacobian, in parameter order; the later of two
    /// dependent parameters goes, with a note saying why.
    pub fn mark_unidentifiable(&self, base: &[Term], term: &mut Term) {
        let model = self.ctx.model;
        let mut probe: Vec<Term> = base.to_vec();
        probe.iter_mut().for_each(|t| t.active.iter_mut().for_each(|a| *a = false));
        probe.push(term.clone());
        let r0 = self.residuals(&probe, &self.points);
        let columns = self.jacobian(&probe, &self.points, &r0, false);
        let active: Vec<usize> = (0..term.theta.len()).filter(|&i| term.active[i]).collect();
        let mut basis: Vec<Vec<f64>> = Vec::new();
        for (c, &i) in columns.iter().zip(&active) {
            let norm = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            let mut rest = c.clone();
            for b in &basis {
                let dot: f64 = rest.iter().zip(b).map(|(x, y)| x * y).sum();
                rest.iter_mut().zip(b).for_each(|(x, y)| *x -= dot * y);
            }
            let left = rest.iter().map(|x| x * x).sum::<f64>().sqrt();
            let name = &term.names[i];
            if norm == 0.0 || !norm.is_finite() || left < IDENTIFIABLE * norm {
                let why = if norm == 0.0 {
                    format!("{name}: not identifiable from this recording (changing it changes no force the recording shows)")
                } else {
                    format!("{name}: not identifiable from this recording (its effect is that of the family's other parameters combined, e.g. thrusters always commanded alike)")
                };
                term.active[i] = false;
                term.theta[i] = Term::neutral_value(term.effect, term.form, model, i);
                term.unidentified.push(i);
                term.notes.push((None, why));
            } else {
                basis.push(rest.into_iter().map(|x| x / left).collect());
            }
        }
    }

    /// Drops insignificant parameters of the per-axis families among `which`
    /// (term indices), the least significant first, refitting after each (two
    /// collinear parameters can each look insignificant while one of them is
    /// needed). `None` if a family in `which` is left with no parameter.
    pub fn prune(&self, mut terms: Vec<Term>, which: &[usize]) -> Option<Vec<Term>> {
        let model = self.ctx.model;
        loop {
            let se = self.standard_errors(&terms);
            let weakest = free(&terms)
                .into_iter()
                .enumerate()
                .filter(|(_, (t, i))| {
                    which.contains(t)
                        && terms[*t].effect.prunes_parameters()
                        && terms[*t].effect.prunable(terms[*t].form, *i, model)
                })
                .map(|(k, (t, i))| {
                    let neutral = Term::neutral_value(terms[t].effect, terms[t].form, model, i);
                    let change = terms[t].theta[i] - neutral;
                    let z = (change / se[k]).abs();
                    let z = if z.is_nan() { 0.0 } else { z };
                    // Too small to matter counts as insignificant, weakest of all.
                    let small = neutral != 0.0 && change.abs() < MIN_RELATIVE_CHANGE * neutral.abs();
                    (if small { -1.0 } else { z }, t, i)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            match weakest {
                Some((z, t, i)) if z < KEEP_Z => {
                    terms[t].active[i] = false;
                    terms[t].theta[i] = Term::neutral_value(terms[t].effect, terms[t].form, model, i);
                    if terms[t].dof() == 0 {
                        return None;
                    }
                    self.fit(&mut terms, &self.points, 30);
                }
                _ => return Some(terms),
            }
        }
    }

    /// Gives every per-axis family all its parameters back, refits, and prunes
    /// again: an axis dropped early may be needed once other families are in,
    /// and one kept early may have been standing in for a family added since.
    pub fn reprune(&self, terms: &[Term]) -> Vec<Term> {
        let mut all = terms.to_vec();
        for t in all.iter_mut().filter(|t| t.effect.prunes_parameters()) {
            for i in 0..t.active.len() {
                t.active[i] = !t.unidentified.contains(&i);
            }
        }
        self.fit(&mut all, &self.points, 30);
        let which: Vec<usize> = (0..all.len()).collect();
        match self.prune(all, &which) {
            Some(p) => p,
            None => terms.to_vec(),
        }
    }

    /// Tests whether the hull changes of `fitted` (inertia, damping) survive
    /// when an actuator or environment family was found with them: a wrong
    /// form of that family is fitted best with compensating hull "errors"
    /// that do not exist. Two tests, each refitting everything else:
    ///
    /// 1. **the other forms**: the found family in each of its other forms,
    ///    without the hull changes; if that explains the recording nearly as
    ///    well (criterion within [`STRONG_EVIDENCE`]), the hull changes go and
    ///    the family takes that form;
    /// 2. **separate segments and regimes**: the whole explanation refitted on
    ///    the first and the second half of the recording, and on its low and
    ///    high halves of thrust level and of speed; a real hull error is the
    ///    same on both, a compensating one moves with what it compensates.
    ///    When hull parameters move (two fits differing by more than
    ///    [`COMPENSATION_Z`] standard errors and by more than half the change)
    ///    on at least [`COMPENSATION_SPLITS`] splits, the hull changes go.
    ///
    /// Returns the explanation kept and the hull terms dropped, each with the reason.
    pub fn check_compensation(&self, fitted: Fitted) -> (Fitted, Vec<(Term, String)>) {
        let model = self.ctx.model;
        let is_hull = |t: &Term| t.effect.is_hull();
        let external = |t: &Term| t.effect.is_external();
        if !fitted.terms.iter().any(is_hull) || !fitted.terms.iter().any(external) {
            return (fitted, Vec::new());
        }
        let trace = std::env::var_os("DIAGNOSE_TRACE").is_some();
        let mut dropped: Vec<(Term, String)> = Vec::new();
        let mut current = fitted;
        let refit = |terms: Vec<Term>| -> Fitted {
            let mut terms = terms;
            self.fit(&mut terms, &self.points, 30);
            let (criterion, cv_mse) = self.criterion(&terms);
            Fitted { sse: self.sse(&terms, &self.points), terms, cv_mse, criterion }
        };
        // 1. The other forms of each found actuator or environment family, without the hull.
        let mut best: Option<(Fitted, String)> = None;
        for (k, term) in current.terms.iter().enumerate().filter(|(_, t)| external(t)) {
            let known = |f: &usize| *f != term.form && !self.excluded_forms.contains(&(term.effect, *f));
            for form in (0..term.effect.forms().len()).filter(known) {
                let base: Vec<Term> = current
                    .terms
                    .iter()
                    .enumerate()
                    .filter(|(j, t)| *j != k && !is_hull(t))
                    .map(|(_, t)| t.clone())
                    .collect();
                let candidate = refit(self.add_form(&base, term.effect, form));
                if trace {
                    eprintln!(
                        "  compensation: {} as {:?} without the hull: criterion {:.1} (now {:.1})",
                        term.effect.id(),
                        term.effect.form_name(form),
                        candidate.criterion,
                        current.criterion
                    );
                }
                if candidate.criterion < current.criterion + STRONG_EVIDENCE
                    && best.as_ref().is_none_or(|b| candidate.criterion < b.0.criterion)
                {
                    let why = format!(
                        "with {} in the form `{}` instead of `{}` the recording is explained without it",
                        term.effect.id(),
                        term.effect.form_name(form).unwrap_or(""),
                        term.form_name().unwrap_or("")
                    );
                    best = Some((candidate, why));
                }
            }
        }
        if let Some((kept, why)) = best {
            for t in current.terms.iter().filter(|t| is_hull(t)) {
                dropped.push((t.clone(), why.clone()));
            }
            return (kept, dropped);
        }
        // 2. Stability over segments and regimes.
        let n = self.points.len();
        let level = |j: usize, f: &dyn Fn(usize) -> f64| -> f64 {
            let w = self.ctx.data.window;
            (j..(j + w).min(self.ctx.data.intervals())).map(f).sum::<f64>() / w as f64
        };
        let thrust = |k: usize| self.ctx.data.f[k].iter().map(|x| x.abs()).sum::<f64>();
        let speed = |k: usize| self.ctx.data.mid[k][3].abs() + self.ctx.data.mid[k][4].abs();
        let by = |f: &dyn Fn(usize) -> f64, name: &str| -> (String, Vec<usize>, Vec<usize>) {
            let values: Vec<f64> = self.points.iter().map(|&j| level(j, f)).collect();
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[n / 2];
            let (lo, hi): (Vec<(usize, f64)>, Vec<(usize, f64)>) =
                self.points.iter().copied().zip(values).partition(|(_, v)| *v < median);
            (name.to_string(), lo.into_iter().map(|x| x.0).collect(), hi.into_iter().map(|x| x.0).collect())
        };
        let splits = [
            ("first and second half".to_string(), self.points[..n / 2].to_vec(), self.points[n / 2..].to_vec()),
            by(&thrust, "low and high thrust"),
            by(&speed, "low and high speed"),
        ];
        // (split, move) for every hull parameter that moves on a split.
        let mut moves: Vec<(usize, String)> = Vec::new();
        for (split, (name, a, b)) in splits.iter().enumerate() {
            let fit_on = |subset: &[usize]| {
                let mut terms = current.terms.clone();
                self.fit(&mut terms, subset, 30);
                let se: Vec<f64> = {
                    let c = self.covariance_on(&terms, subset);
                    (0..c.len()).map(|i| c[i][i].max(0.0).sqrt()).collect()
                };
                (terms, se)
            };
            let ((ta, sa), (tb, sb)) = (fit_on(a), fit_on(b));
            let mut k = 0;
            for (ti, term) in current.terms.iter().enumerate() {
                for i in 0..term.theta.len() {
                    if !term.active[i] {
                        continue;
                    }
                    if is_hull(term) {
                        let neutral = Term::neutral_value(term.effect, term.form, model, i);
                        let change = (term.theta[i] - neutral).abs();
                        let diff = (ta[ti].theta[i] - tb[ti].theta[i]).abs();
                        let z = diff / (sa[k].powi(2) + sb[k].powi(2)).sqrt().max(1e-300);
                        if trace {
                            eprintln!(
                                "  compensation: {} {} on the {name}: {:.4} vs {:.4} (z {z:.1}, change {change:.4})",
                                term.effect.id(),
                                term.parameter_names()[i],
                                ta[ti].theta[i],
                                tb[ti].theta[i]
                            );
                        }
                        if z > COMPENSATION_Z && diff > 0.5 * change {
                            moves.push((
                                split,
                                format!(
                                    "{} = {} on the {} and {} on the {} part",
                                    term.parameter_names()[i],
                                    crate::report::short(ta[ti].theta[i]),
                                    name.split(" and ").next().unwrap_or(""),
                                    crate::report::short(tb[ti].theta[i]),
                                    name.split(" and ").nth(1).unwrap_or("")
                                ),
                            ));
                        }
                    }
                    k += 1;
                }
            }
        }
        let mut splits_moved: Vec<usize> = moves.iter().map(|m| m.0).collect();
        splits_moved.dedup();
        if splits_moved.len() < COMPENSATION_SPLITS {
            return (current, dropped);
        }
        // The hull changes move together with what they compensate: all go.
        let why = format!(
            "the hull changes do not hold on separate parts of the recording ({})",
            moves.iter().map(|m| m.1.as_str()).collect::<Vec<_>>().join("; ")
        );
        let mut kept = Vec::new();
        for t in &current.terms {
            if is_hull(t) {
                dropped.push((t.clone(), why.clone()));
            } else {
                kept.push(t.clone());
            }
        }
        current = refit(kept);
        (current, dropped)
    }

    /// For each term of `fitted`, how much the criterion rises without it
    /// (the others refitted): the evidence for that family.
    pub fn evidence(&self, fitted: &Fitted) -> Vec<f64> {
        (0..fitted.terms.len())
            .map(|k| {
                let mut terms = fitted.terms.clone();
                terms.remove(k);
                self.fit(&mut terms, &self.points, 30);
                self.criterion(&terms).0 - fitted.criterion
            })
            .collect()
    }
}
