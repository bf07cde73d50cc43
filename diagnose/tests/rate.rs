//! The actuator's dynamics decided at the sampling rate (`diagnose::rate`),
//! against the simulator: handed the wrong one of a first-order lag and an
//! input delay, at the true time, the test replaces it with the family the
//! simulator ran, and fits its time within the sweep's tolerance. The truths
//! are drawn from the cases' ranges (`diagnose::cases::draw`: a lag of
//! 0.12-0.5 s, a delay of 0.12-0.45 s) for two seeds each.

use diagnose::cases::{recordings, scenario, Case, Concealed, SIM_HULL};
use diagnose::data::Data;
use diagnose::family::{Context, Effect, Term};
use diagnose::fit::{Fitted, Problem};
use diagnose::model::VesselModel;

fn decide(truth: Effect, form: Option<&str>, handed: Effect, seed: u64) {
    let case = Case::concealed(form.map_or(Concealed::of(truth), |f| Concealed::form(truth, f)));
    let (s, truths) = scenario(&case, seed);
    let value = truths[0].value;
    let (train, _) = recordings(&s, seed);
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let data = Data::new(&train, "train.csv", "training").unwrap();
    let ctx = Context::new(&model, &data);
    let problem = Problem::new(&ctx);
    let mut wrong = Term::neutral_form(handed, 0, &model);
    wrong.theta.iter_mut().for_each(|x| *x = value);
    let terms = vec![wrong];
    let (criterion, cv_mse) = problem.criterion(&terms);
    let fitted = Fitted { sse: problem.sse(&terms, &problem.points), terms, cv_mse, criterion };
    let (kept, decision) = diagnose::rate::resolve(&problem, fitted);
    let decision = decision.expect("a lag or a delay was handed over");
    let r = format!("seed {seed}: truth {} {value:.3} s, handed {}: {decision:?}", truth.id(), handed.id());
    eprintln!("{r}; kept {:?}", kept.terms[0].theta);
    assert_eq!(kept.terms[0].effect, truth, "{r}");
    assert!(decision.z > diagnose::rate::DECISIVE_Z, "{r}");
    let tolerance = truths[0].tolerance;
    assert!(kept.terms[0].theta.iter().all(|t| (t - value).abs() <= tolerance), "{r}; kept {:?}", kept.terms[0].theta);
}

#[test]
fn a_lag_handed_over_as_a_delay_is_found_a_lag() {
    for seed in [11, 12] {
        decide(Effect::ActuatorLag, Some("first_order"), Effect::InputDelay, seed);
    }
}

#[test]
fn a_delay_handed_over_as_a_lag_is_found_a_delay() {
    for seed in [11, 12] {
        decide(Effect::InputDelay, None, Effect::ActuatorLag, seed);
    }
}
