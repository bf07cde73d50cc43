//! The forward selection of the families: at each step every absent family
//! is fitted on top of the explanation so far, and the one that lowers the
//! criterion most joins if it lowers it by its margin ([`crate::fit::STRONG_EVIDENCE`],
//! waves none). Then changes too small to matter go, a time-varying form must
//! beat its constant form, and one backward pass drops what later families
//! made redundant.
//!
//! A greedy path can go wrong where two steps are nearly equal: the
//! catamaran's whole truth chooses between a current and the waves at its
//! first step by 0.2 criterion units. Following both paths at such a near tie
//! (within 2 units) was tried and is not done: it lowers the criterion, and on
//! X4's whole truth that means a fake inertia error more often (diagnosis.md,
//! "The near tie").

use crate::family::{Effect, Term};
use crate::fit::{margin, Fitted, Problem, MIN_RELATIVE_CHANGE};

impl Problem<'_> {
    /// Forward selection from the empty explanation over `allowed` families
    /// (see the module). Returns the chosen explanation and the criterion of
    /// the empty one. `progress` hears about each candidate as it is tried.
    pub fn select(&self, allowed: &[Effect], progress: &dyn Fn(&str)) -> (Fitted, f64) {
        let (c0, cv0) = self.criterion(&[]);
        let empty = Fitted { terms: Vec::new(), sse: self.sse(&[], &self.points), cv_mse: cv0, criterion: c0 };
        let mut current = self.forward(empty, allowed, progress);
        // Changes too small to matter are not findings, whatever the criterion says.
        let model = self.ctx.model;
        let mut dropped = false;
        for t in current.terms.iter_mut().filter(|t| t.effect.prunes_parameters()) {
            for i in 0..t.theta.len() {
                let neutral = Term::neutral_value(t.effect, t.form, model, i);
                if t.active[i] && neutral != 0.0 && (t.theta[i] - neutral).abs() < MIN_RELATIVE_CHANGE * neutral.abs() {
                    t.active[i] = false;
                    t.theta[i] = neutral;
                    dropped = true;
                }
            }
        }
        current.terms.retain(|t| t.dof() > 0);
        // A time-varying form whose change was pruned is the constant form.
        for t in current.terms.iter_mut() {
            if let Some(c) = crate::time_forms::constant_form(t, model) {
                *t = c;
                dropped = true;
            }
        }
        if dropped {
            self.fit(&mut current.terms, &self.points, 30);
            let (criterion, cv_mse) = self.criterion(&current.terms);
            current = Fitted { sse: self.sse(&current.terms, &self.points), terms: current.terms, cv_mse, criterion };
        }
        // A time-varying form chosen early must still beat its constant form with the others in.
        current = crate::time_forms::settle(self, current);
        // One backward pass: a family made redundant by later ones goes.
        progress("checking each family is still needed");
        loop {
            let mut improved = None;
            for k in 0..current.terms.len() {
                let mut terms = current.terms.clone();
                terms.remove(k);
                self.fit(&mut terms, &self.points, 30);
                let (criterion, cv_mse) = self.criterion(&terms);
                // Drop a family whose evidence is no longer strong.
                if criterion < current.criterion + margin(&current.terms[k])
                    && improved.as_ref().is_none_or(|b: &Fitted| criterion < b.criterion)
                {
                    let sse = self.sse(&terms, &self.points);
                    improved = Some(Fitted { terms, sse, cv_mse, criterion });
                }
            }
            match improved {
                Some(b) => current = b,
                None => break,
            }
        }
        (current, c0)
    }

    /// Forward steps from `current` until the best step does not lower the
    /// criterion by its margin.
    fn forward(&self, mut current: Fitted, allowed: &[Effect], progress: &dyn Fn(&str)) -> Fitted {
        while let Some(b) = self.best_step(&current, allowed, progress) {
            if b.criterion >= current.criterion - margin(&b.terms[b.terms.len() - 1]) {
                break;
            }
            current = self.repruned(b);
        }
        current
    }

    /// The best forward step from `current`: every absent family (and the
    /// inertia and damping pair) fitted on top of it, the three with the
    /// lowest sums of squares pruned and scored, the lowest criterion kept
    /// (of equal criteria, the lower sum of squares).
    fn best_step(&self, current: &Fitted, allowed: &[Effect], progress: &dyn Fn(&str)) -> Option<Fitted> {
        let mut trials: Vec<(f64, Vec<Term>, usize)> = Vec::new();
        // A family whose every form is left out of the library is not a candidate.
        let in_library = |e: &Effect| (0..e.forms().len().max(1)).any(|f| !self.excluded_forms.contains(&(*e, f)));
        let absent =
            |e: &Effect| !current.terms.iter().any(|t| t.effect == *e) && e.applies_to(self.ctx.model) && in_library(e);
        for &e in allowed.iter().filter(|e| absent(e)) {
            progress(&format!("step {}: fitting {}", current.terms.len() + 1, e.id()));
            let terms = self.add(&current.terms, e);
            let sse = self.sse(&terms, &self.points);
            trials.push((sse, terms, 1));
        }
        // Mass and damping errors of a hull usually come together, and either
        // alone fits the other's signature badly: try the pair as one step.
        let pair = [Effect::InertiaError, Effect::LinearDampingError];
        if pair.iter().all(|e| allowed.contains(e) && absent(e)) {
            let terms = self.add(&self.add(&current.terms, pair[0]), pair[1]);
            let sse = self.sse(&terms, &self.points);
            trials.push((sse, terms, 2));
        }
        trials.sort_by(|a, b| a.0.total_cmp(&b.0));
        let trace = std::env::var_os("DIAGNOSE_TRACE").is_some();
        if trace {
            for (sse, terms, _) in &trials {
                eprintln!(
                    "    trial {:?} sse {sse:.1} {:?}",
                    terms[terms.len() - 1].effect,
                    terms[terms.len() - 1].theta
                );
            }
        }
        let mut best: Option<Fitted> = None;
        for (sse, terms, added) in trials.into_iter().take(3) {
            let which: Vec<usize> = (terms.len() - added..terms.len()).collect();
            let Some(terms) = self.prune(terms, &which) else { continue };
            let (criterion, cv_mse) = self.criterion(&terms);
            if trace {
                let last = &terms[terms.len() - 1];
                eprintln!(
                    "  try {:?} sse {sse:.1} criterion {criterion:.1} (now {:.1}) {:?}",
                    last.effect, current.criterion, last.theta
                );
            }
            if best.as_ref().is_none_or(|b| criterion < b.criterion) {
                let sse = self.sse(&terms, &self.points);
                best = Some(Fitted { terms, sse, cv_mse, criterion });
            }
        }
        best
    }

    /// A chosen step with every per-axis family repruned ([`Problem::reprune`]),
    /// when that lowers the criterion.
    fn repruned(&self, b: Fitted) -> Fitted {
        let terms = self.reprune(&b.terms);
        let (criterion, cv_mse) = self.criterion(&terms);
        if criterion < b.criterion {
            let sse = self.sse(&terms, &self.points);
            Fitted { terms, sse, cv_mse, criterion }
        } else {
            b
        }
    }
}
