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
