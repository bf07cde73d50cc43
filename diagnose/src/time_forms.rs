//! The constant forms of the time-varying families (a thruster efficiency step,
//! a linear damping trend): the form a change that is gone falls back to, and
//! the value at the recording's end that a spec, which has no time, can hold.

use crate::family::{Effect, Term};

/// The constant form of a time-varying `term` whose change is gone (a step
/// with no value after it that differs from before, a trend with no rate),
/// `None` if it still changes or has no time-varying form.
pub fn constant_form(term: &Term, model: &crate::model::VesselModel) -> Option<Term> {
    let nu = model.nu();
    let mut c = match (term.effect, term.form) {
        (Effect::ThrusterEfficiency, 1) => {
            if (0..nu).any(|k| term.active[nu + k] && term.theta[nu + k] != term.theta[k]) {
                return None;
            }
            let mut c = Term::neutral_form(term.effect, 0, model);
            c.theta = term.theta[..nu].to_vec();
            c.active = term.active[..nu].to_vec();
            c
        }
        (Effect::LinearDampingError, 1) => {
            if term.active[3..].iter().any(|a| *a) {
                return None;
            }
            let mut c = Term::neutral_form(term.effect, 0, model);
            c.theta = term.theta[..3].to_vec();
            c.active = term.active[..3].to_vec();
            c
        }
        _ => return None,
    };
    c.notes = term.notes.clone();
    c.unidentified = term.unidentified.iter().copied().filter(|&i| i < c.theta.len()).collect();
    Some(c)
}

/// The constant form of a time-varying `term` at its value at the end of the
/// recording (what a spec can hold), with what it leaves out in words; `None`
/// for a term that does not change over time.
pub fn final_form(term: &Term, model: &crate::model::VesselModel) -> Option<(Term, String)> {
    let nu = model.nu();
    let mut c = Term::neutral_form(term.effect, 0, model);
    let why = match (term.effect, term.form) {
        (Effect::ThrusterEfficiency, 1) => {
            c.theta = term.theta[nu..2 * nu].to_vec();
            c.active = (0..nu).map(|k| term.active[k] || term.active[nu + k]).collect();
            format!(
                "the thruster efficiency changed at t = {} s; the model holds the value after the change (a spec has no time)",
                crate::report::short(term.theta[2 * nu])
            )
        }
        (Effect::LinearDampingError, 1) => {
            c.theta = term.theta[..3].to_vec();
            c.active = (0..3).map(|i| term.active[i] || term.active[3 + i]).collect();
            "the linear damping drifted during the recording; the model holds its value at the recording's end and will go on drifting from it".to_string()
        }
        _ => return None,
    };
    c.notes = term.notes.clone();
    Some((c, why))
}

/// Weighs each time-varying term of `fitted` again against its constant form,
/// now that every other family is in: the form was chosen when the family was
/// added, and a step or a trend then may have stood in for a family added
/// later (a quadratic damping, found second, whose missing force a thrust
/// efficiency step fitted better than a constant efficiency). The constant
/// form starts from the values before the change (a step) or at the
/// recording's end (a trend), on every thruster or axis the term changes, is
/// refitted with the others and pruned; the time-varying form stays only when
/// its criterion is lower by [`crate::fit::STRONG_EVIDENCE`], the margin it
/// had to earn when it was added.
pub fn settle(problem: &crate::fit::Problem, fitted: crate::fit::Fitted) -> crate::fit::Fitted {
    let model = problem.ctx.model;
    let nu = model.nu();
    let mut current = fitted;
    for k in 0..current.terms.len() {
        let term = &current.terms[k];
        let mut c = match (term.effect, term.form) {
            (Effect::ThrusterEfficiency, 1) => {
                let mut c = Term::neutral_form(term.effect, 0, model);
                c.theta = term.theta[..nu].to_vec();
                c.active = (0..nu).map(|j| term.active[j] || term.active[nu + j]).collect();
                for j in (0..nu).filter(|&j| !term.active[j] && term.active[nu + j]) {
                    c.theta[j] = term.theta[nu + j];
                }
                c
            }
            (Effect::LinearDampingError, 1) => {
                let mut c = Term::neutral_form(term.effect, 0, model);
                c.theta = term.theta[..3].to_vec();
                c.active = (0..3).map(|i| term.active[i] || term.active[3 + i]).collect();
                c
            }
            _ => continue,
        };
        c.notes = term.notes.clone();
        c.unidentified = term.unidentified.iter().copied().filter(|&i| i < c.theta.len()).collect();
        let mut terms = current.terms.clone();
        terms[k] = c;
        problem.fit(&mut terms, &problem.points, 30);
        let Some(terms) = problem.prune(terms, &[k]) else { continue };
        let (criterion, cv_mse) = problem.criterion(&terms);
        if std::env::var_os("DIAGNOSE_TRACE").is_some() {
            eprintln!(
                "  {} in its constant form with the others in: criterion {criterion:.1} (time-varying {:.1})",
                current.terms[k].effect.id(),
                current.criterion
            );
        }
        if criterion < current.criterion + crate::fit::STRONG_EVIDENCE {
            let sse = problem.sse(&terms, &problem.points);
            current = crate::fit::Fitted { terms, sse, cv_mse, criterion };
        }
    }
    current
}
