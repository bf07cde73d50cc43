//! The actuator's dynamics at the sampling rate.
//!
//! A first-order lag, a second-order lag and an input delay of the same time
//! shift the delivered thrust alike at low frequency: all three lose `tau dF`
//! of impulse after a change `dF`, and differ first in the second moment
//! (`tau^2 / 2` for the delay, `tau^2` for the lag), that is in the thrust's
//! high-frequency part. The selection's fits average the residual over 1 s
//! (a wave period under waves), where that part is gone: on X4's whole truth
//! its 0.1 s lag was named a 0.1 s delay on three seeds of three, and a lag's
//! time constant fitted there comes out high (0.118-0.144 s for 0.1 s).
//!
//! So once the selection has named a lag or a delay, the family, its form and
//! its time are decided again on the unsmoothed residual, one point per
//! sampling interval, with every other family held at its fitted value (the
//! hull and environment terms are identified at low frequency, and at the
//! sampling rate a wave force drives the very accelerations they would be
//! fitted to). The candidates are compared by Vuong's test for non-nested
//! models: the mean per-point difference of their squared residuals over its
//! long-run (Newey-West) standard error, because the unsmoothed residuals are
//! correlated through the waves and the differenced velocity noise. The
//! candidate kept is the simplest (fewest parameters) that the best does not
//! beat by [`DECISIVE_Z`]; it replaces the named one only when it beats that
//! by [`DECISIVE_Z`] in turn, and brings the time fitted there. A named family
//! the test keeps keeps the selection's time: on the paper's cases the two
//! agree to 0.001-0.02 s, and where the truth has a form the library lacks
//! the smoothed time predicts the 5 s windows better.

use crate::family::{Context, Effect, Term};
use crate::fit::{Fitted, Problem};
use serde::Serialize;

/// Vuong statistic above which another actuator family or form replaces the
/// named one (a one-sided p of about 0.1 %).
pub const DECISIVE_Z: f64 = 3.0;

/// Lags of the Newey-West long-run variance, s: the correlation of the
/// unsmoothed residuals under waves (a 0.1 damping ratio at 2 rad/s rings
/// for about 5 s).
pub const LONG_RUN_SECONDS: f64 = 5.0;

/// The candidates: (family, form index).
const CANDIDATES: [(Effect, usize); 3] = [(Effect::ActuatorLag, 0), (Effect::ActuatorLag, 1), (Effect::InputDelay, 0)];

/// What the sampling-rate test decided.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RateDecision {
    /// What the selection named: family id and form.
    pub selected: String,
    /// What the sampling-rate test keeps.
    pub kept: String,
    /// Vuong statistic of the kept against the selected (0 when they are the same).
    pub z: f64,
    /// Each candidate's weighted sum of squares on the unsmoothed residual.
    pub sse: Vec<(String, f64)>,
    /// The unsmoothed points compared.
    pub points: usize,
}

fn label(effect: Effect, form: usize) -> String {
    match effect.form_name(form) {
        Some(f) => format!("{}/{f}", effect.id()),
        None => effect.id().to_string(),
    }
}

/// Per point, the sum over the three axes of the squared weighted residual.
fn losses(p: &Problem, terms: &[Term]) -> Vec<f64> {
    p.residuals(terms, &p.points).chunks(3).map(|c| c.iter().map(|r| r * r).sum()).collect()
}

/// Vuong's statistic that `b` fits better than `a`: the sum of the per-point
/// loss differences over its Newey-West standard error with `lags` lags.
pub fn vuong(a: &[f64], b: &[f64], lags: usize) -> f64 {
    let n = a.len();
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let mean = d.iter().sum::<f64>() / n as f64;
    let gamma = |l: usize| (l..n).map(|k| (d[k] - mean) * (d[k - l] - mean)).sum::<f64>() / n as f64;
    let mut lrv = gamma(0);
    for l in 1..=lags.min(n.saturating_sub(1)) {
        lrv += 2.0 * (1.0 - l as f64 / (lags + 1) as f64) * gamma(l);
    }
    if lrv <= 0.0 {
        return 0.0;
    }
    mean * (n as f64 / lrv).sqrt()
}

/// Decides the actuator's dynamics of `fitted` at the sampling rate of
/// `problem`'s recording (see the module). Returns `fitted` unchanged when it
/// has no lag and no delay, or has both.
pub fn resolve(problem: &Problem, fitted: Fitted) -> (Fitted, Option<RateDecision>) {
    let is_dynamics = |t: &Term| matches!(t.effect, Effect::ActuatorLag | Effect::InputDelay);
    let at: Vec<usize> = (0..fitted.terms.len()).filter(|&i| is_dynamics(&fitted.terms[i])).collect();
    let [pos] = at[..] else { return (fitted, None) };
    let ctx = problem.ctx;
    let mut data = ctx.data.clone();
    data.window = 1;
    let fine_ctx = Context::new(ctx.model, &data);
    let mut fine = Problem::new(&fine_ctx);
    fine.excluded_forms = problem.excluded_forms.clone();
    let base: Vec<Term> = fitted
        .terms
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != pos)
        .map(|(_, t)| {
            let mut t = t.clone();
            t.active.iter_mut().for_each(|a| *a = false);
            t
        })
        .collect();
    let named = (fitted.terms[pos].effect, fitted.terms[pos].form);
    let mut trials: Vec<((Effect, usize), Term, Vec<f64>)> = Vec::new();
    for (effect, form) in CANDIDATES {
        if problem.excluded_forms.contains(&(effect, form)) {
            continue;
        }
        let terms = fine.add_form(&base, effect, form);
        let loss = losses(&fine, &terms);
        trials.push(((effect, form), terms[terms.len() - 1].clone(), loss));
    }
    let total = |l: &[f64]| l.iter().sum::<f64>();
    let Some(selected) = trials.iter().position(|t| t.0 == named) else { return (fitted, None) };
    let best = (0..trials.len())
        .min_by(|&a, &b| total(&trials[a].2).total_cmp(&total(&trials[b].2)))
        .expect("the named family is a candidate");
    let lags = (LONG_RUN_SECONDS / data.dt).round() as usize;
    // The simplest candidate the best does not beat decisively (a second-order
    // lag nests the first-order one, and wins its sum of squares by a little).
    let mut order: Vec<usize> = (0..trials.len()).collect();
    order.sort_by(|&a, &b| {
        let dof = |i: usize| trials[i].1.dof();
        dof(a).cmp(&dof(b)).then(total(&trials[a].2).total_cmp(&total(&trials[b].2)))
    });
    let best = order
        .into_iter()
        .find(|&c| c == best || vuong(&trials[c].2, &trials[best].2, lags) <= DECISIVE_Z)
        .unwrap_or(best);
    let z = if best == selected { 0.0 } else { vuong(&trials[selected].2, &trials[best].2, lags) };
    let keep = if z > DECISIVE_Z { best } else { selected };
    let decision = RateDecision {
        selected: label(named.0, named.1),
        kept: label(trials[keep].0 .0, trials[keep].0 .1),
        z: if keep == selected { 0.0 } else { z },
        sse: trials.iter().map(|t| (label(t.0 .0, t.0 .1), total(&t.2))).collect(),
        points: fine.points.len(),
    };
    if std::env::var_os("DIAGNOSE_TRACE").is_some() {
        eprintln!("  sampling rate: {decision:?}; kept {:?}", trials[keep].1.theta);
    }
    if keep == selected {
        return (fitted, Some(decision));
    }
    let mut term = trials[keep].1.clone();
    term.active = vec![true; term.theta.len()];
    let mut terms = fitted.terms.clone();
    terms[pos] = term;
    let (criterion, cv_mse) = problem.criterion(&terms);
    let sse = problem.sse(&terms, &problem.points);
    (Fitted { terms, sse, cv_mse, criterion }, Some(decision))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Vuong's statistic against a direct computation on independent draws:
    /// with no lags it is the mean difference over its standard error, and a
    /// constant shift of `s` in `n` unit-variance draws gives about `s sqrt(n)`.
    #[test]
    fn the_statistic_is_the_mean_difference_over_its_standard_error() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let n = 4000;
        let shift = rng.random_range(0.05..0.15);
        let a: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0) * 3f64.sqrt() + shift).collect();
        let b = vec![0.0; n];
        let z = vuong(&a, &b, 0);
        let mean = a.iter().sum::<f64>() / n as f64;
        let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!((z - mean / (var / n as f64).sqrt()).abs() < 1e-9);
        assert!((z / (shift * (n as f64).sqrt()) - 1.0).abs() < 0.35, "z {z} for a shift {shift}");
        // Positively correlated differences (each draw repeated 10 times) widen the error
        // by about sqrt(10) once the lags cover the repeats.
        let rep: Vec<f64> = a.iter().flat_map(|x| std::iter::repeat_n(*x, 10)).collect();
        let zero = vec![0.0; rep.len()];
        let (naive, long) = (vuong(&rep, &zero, 0), vuong(&rep, &zero, 30));
        assert!((naive / long / 10f64.sqrt() - 1.0).abs() < 0.25, "naive {naive}, long-run {long}");
    }
}
