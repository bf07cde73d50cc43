//! What a recording determines: the standard error of each scored truth
//! parameter when the truth's own families are fitted to the recording,
//! started at the truth. A tolerance below that error asks the diagnosis for
//! more than the recording holds; the sweep prints it beside each parameter so
//! that a miss can be told apart from a recording that cannot say.
//!
//! Nothing is scored by it: it is the harness's measurement, made with the
//! true families and forms, which no diagnosis knows.

use super::{Case, Truth};
use crate::data::Data;
use crate::family::{Context, Term};
use crate::fit::Problem;
use crate::model::VesselModel;

/// For each of `truths`, the standard error of its parameter with the truth's
/// families fitted on `train` (smoothed over `window` samples, as the
/// diagnosis fitted it), NaN where the reported parameter is not one the
/// family fits directly (a current's speed, a wind's direction). The
/// disturbances the case allows besides its truth (a current, a wind) enter
/// as the diagnosis fitted them, when it named them.
pub fn truth_standard_errors(
    case: &Case,
    truths: &[Truth],
    named: &[Term],
    model: &VesselModel,
    train: &Data,
    window: usize,
) -> Vec<f64> {
    let mut terms: Vec<Term> = Vec::new();
    for tr in truths {
        if terms.iter().any(|t| t.effect == tr.effect) {
            continue;
        }
        let form = case.concealed.iter().find(|c| c.effect == tr.effect).map_or(0, |c| c.form);
        let mut term = Term::neutral_form(tr.effect, form, model);
        let mine: Vec<&Truth> = truths.iter().filter(|t| t.effect == tr.effect).collect();
        for (theta, name) in term.theta.iter_mut().zip(&term.names) {
            if let Some(t) = mine.iter().find(|t| t.parameter == name) {
                *theta = t.value;
            }
        }
        // A per-axis family changes only the truth's axes; the others are the model's.
        if tr.effect.prunes_parameters() {
            for (i, name) in term.names.iter().enumerate() {
                term.active[i] = mine.iter().any(|t| t.parameter == name);
            }
        }
        terms.push(term);
    }
    for t in named.iter().filter(|t| case.allowed_extra.contains(&t.effect)) {
        if !terms.iter().any(|u| u.effect == t.effect) {
            terms.push(t.clone());
        }
    }
    let mut data = train.clone();
    data.window = window.max(1);
    let ctx = Context::new(model, &data);
    let problem = Problem::new(&ctx);
    problem.fit(&mut terms, &problem.points, 30);
    let se = problem.standard_errors(&terms);
    let slot = crate::fit::free(&terms);
    truths
        .iter()
        .map(|tr| {
            let k = terms.iter().position(|t| t.effect == tr.effect);
            let at = k.and_then(|k| {
                let i = terms[k].names.iter().position(|n| n == tr.parameter)?;
                slot.iter().position(|s| *s == (k, i))
            });
            at.and_then(|j| se.get(j).copied()).unwrap_or(f64::NAN)
        })
        .collect()
}
