//! What a case's diagnosis got right and wrong, and the criteria a run passes by.

use super::{Case, Score};
use crate::family::Effect;

/// What a case's diagnosis got right and wrong.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The families named.
    pub named: Vec<&'static str>,
    /// The form named for each family with forms: `(family, form)`.
    pub forms: Vec<(&'static str, &'static str)>,
    /// Whether every concealed form was named as its own form.
    pub forms_correct: bool,
    /// Hull findings dropped as compensation for another family's form.
    pub dropped: Vec<&'static str>,
    /// The findings' explanations.
    pub explanations: Vec<String>,
    /// Whether they are the true set (plus allowed extras).
    pub set_correct: bool,
    /// Each truth: (family, parameter, true, fitted or NaN, within tolerance).
    pub parameters: Vec<(&'static str, &'static str, f64, f64, bool)>,
    /// Per-axis or per-thruster parameters reported that the truth does not
    /// change (e.g. a healthy thruster's efficiency): `family.parameter`.
    pub extra_parameters: Vec<String>,
    /// Held-out 5 s open-loop position error before and after.
    pub open_loop: (f64, f64),
    /// The same windows weighted by how well start-state noise lets each be
    /// predicted ([`crate::replay::conditioned_open_loop`]): what the fit
    /// criterion reads.
    pub open_loop_conditioned: crate::replay::Conditioned,
    /// The model's held-out 5 s open-loop error on the same vessel, seed, crew
    /// and environment without the concealed effects: what noise and the
    /// disturbances leave, which no patch removes. NaN where the base truth is
    /// not the model's own hull (Table I's "Model" against "Sim", a vessel's
    /// whole truth) or the case is scored on the one-step residual. Printed
    /// beside [`crate::replay::Conditioned::floor`] as an independent check of
    /// it (a second recording, not the model's sigma points); no criterion reads it.
    pub open_loop_floor: f64,
    /// Held-out one-step residual RMS per axis before and after.
    pub one_step: ([f64; 3], [f64; 3]),
    /// The mismatch flag.
    pub mismatch: bool,
    /// Wall time of the diagnosis, s.
    pub seconds: f64,
    /// Per truth parameter (as [`Outcome::parameters`]): its standard error
    /// with the truth's own families fitted to the training recording, what
    /// the recording determines (NaN where the family does not fit that
    /// parameter directly), and the case's tolerance for it. Empty unless
    /// measured ([`super::run_measuring`]).
    pub truth_se: Vec<(f64, f64)>,
}

impl Outcome {
    /// Whether the fit improves as the case demands: the held-out 5 s
    /// open-loop error at most half of what it was, or the one-step residual
    /// lower on every axis (always true without findings to make).
    pub fn improves(&self, case: &Case) -> bool {
        case.effects.is_empty() && case.beyond.is_none()
            || match case.score {
                Score::OpenLoop => {
                    let c = &self.open_loop_conditioned;
                    c.after <= 0.5 * c.before && c.weights_hold()
                }
                Score::OneStep => (0..3).all(|i| self.one_step.1[i] < self.one_step.0[i]),
            }
    }

    /// [`Outcome::improves`] with the noise floor taken off: the conditioned
    /// open-loop error the effects add over what start-state noise leaves on the
    /// same windows ([`crate::replay::Conditioned::floor`]) at most halves, in
    /// quadrature. On a hull whose clean 5 s error is already most of the error
    /// with the effect (X4's 36 s surge time constant), halving the whole error
    /// asks for more than any model can predict.
    pub fn improves_over_floor(&self, case: &Case) -> bool {
        if (case.effects.is_empty() && case.beyond.is_none()) || case.score != Score::OpenLoop {
            return self.improves(case);
        }
        // The conditioned error over the floor start-state noise leaves on the same windows, in quadrature.
        let c = &self.open_loop_conditioned;
        let excess = |e: f64| (e * e - c.floor * c.floor).max(0.0).sqrt();
        excess(c.after) <= 0.5 * excess(c.before) && c.weights_hold()
    }

    /// Whether a hull family (inertia, damping) was named that the truth does not have.
    pub fn hull_extra(&self, case: &Case) -> bool {
        self.named.iter().any(|n| {
            Effect::from_id(n)
                .is_some_and(|e| e.is_hull() && !case.effects.contains(&e) && !case.allowed_extra.contains(&e))
        })
    }

    /// Everything the proof demands: the set and the forms, the values, and
    /// (with findings) the fit improving. For a truth outside the library:
    /// its family named and no hull change with it.
    pub fn passed(&self, case: &Case) -> bool {
        self.passed_by(case, self.improves(case))
    }

    /// [`Outcome::passed`] with [`Outcome::improves_over_floor`] as the fit criterion.
    pub fn passed_over_floor(&self, case: &Case) -> bool {
        self.passed_by(case, self.improves_over_floor(case))
    }

    /// For a truth no family has: whether a family was named at all (a fake one).
    pub fn fake_family(&self) -> bool {
        self.named.iter().any(|n| *n != Effect::Unexplained.id())
    }

    fn passed_by(&self, case: &Case, improves: bool) -> bool {
        if case.beyond.is_some() {
            return !self.fake_family() && self.mismatch;
        }
        if !case.excluded_forms.is_empty() {
            return case.effects.iter().all(|e| self.named.contains(&e.id())) && !self.hull_extra(case);
        }
        let flag = self.mismatch == !case.effects.is_empty();
        self.set_correct
            && self.forms_correct
            && self.parameters.iter().all(|p| p.4)
            && self.extra_parameters.is_empty()
            && improves
            && flag
    }
}
