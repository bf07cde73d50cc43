//! The patched `asv.toml` carries exactly the physics that was fitted: the
//! fit's own formulas (`family::Context::predict`) and the patched spec, read
//! back through the code generator's parser and evaluated by its expression
//! graph, are two implementations of each family, and must agree on every
//! interval of a recording.

use diagnose::cases::SIM_HULL;
use diagnose::data::Data;
use diagnose::family::{Context, Effect, Term};
use diagnose::model::VesselModel;
use sim::campaign::{record, Campaign};
use sim::scenario::Scenario;

fn data() -> Data {
    let mut s = Scenario::paper();
    s.waves.enabled = false;
    s.wind.enabled = false;
    s.current.enabled = false;
    let rec = record(&s, &Campaign { excitation: 50.0, tracking: 20.0, ..Default::default() });
    Data::new(&rec, "x.csv", "training").unwrap()
}

/// Values with at most four significant digits (the patch rounds to four); the
/// current and wave drift are given by speed and direction of four digits.
fn term(effect: Effect, model: &VesselModel) -> Term {
    let mut t = Term::neutral(effect, model);
    t.theta = match effect {
        Effect::QuadraticDamping => vec![3.0, 5.0, 0.4],
        Effect::LinearDampingError => vec![7.0, 9.5, 1.5],
        Effect::InertiaError => vec![14.0, 26.0, 1.7],
        Effect::AddedMassCoupling => vec![0.6],
        Effect::Current => vec![0.1 * 0.9273f64.cos(), 0.1 * 0.9273f64.sin()],
        Effect::Wind => vec![4.0, -1.2, 0.3, 0.8, 0.09],
        Effect::Waves => vec![1.2 * (-2.214f64).cos(), 1.2 * (-2.214f64).sin(), 0.05],
        Effect::ThrusterEfficiency => vec![0.7, 1.0, 0.9, 1.0],
        Effect::ThrusterDeadzone => vec![0.5],
        Effect::ThrusterSaturation => vec![4.0],
        Effect::ActuatorLag => vec![0.25],
        Effect::InputDelay => vec![0.2],
        Effect::ThrusterGeometry => vec![0.5, 0.8],
        Effect::ThrusterAsymmetry => vec![0.7],
        Effect::CrossDamping => vec![0.8, -0.5],
        Effect::CrossQuadraticDamping => vec![2.0, 3.0, 0.5, 0.7, 4.0, 0.3],
        Effect::ThrustSpeedLoss => vec![0.3, 0.2, 0.25, 0.1],
        Effect::Unexplained => unreachable!("not a family of the library"),
    };
    t
}

/// Form `form` of a family, with values as [`term`]'s.
fn term_form(effect: Effect, form: usize, model: &VesselModel) -> Term {
    let mut t = Term::neutral_form(effect, form, model);
    t.theta = match (effect, form) {
        (Effect::ActuatorLag, 1) => vec![0.15, 0.7],
        (Effect::ThrusterAsymmetry, 1) => vec![0.7, 1.0, 0.8, 0.65],
        (Effect::Current, 1) => (0..12).map(|i| if i < 6 { 0.06 + 0.01 * i as f64 } else { 0.05 }).collect(),
        (Effect::ThrustSpeedLoss, 1) => vec![0.4, 0.5, 0.3, 0.6],
        (Effect::ThrusterEfficiency, 1) => vec![0.7, 1.0, 0.9, 1.0, 0.5, 1.0, 0.9, 1.0, 30.0],
        (Effect::LinearDampingError, 1) => vec![7.0, 9.5, 1.5, 0.01, 0.0, 0.002],
        _ => term(effect, model).theta,
    };
    t
}

/// Largest relative disagreement in the acceleration over all intervals.
fn disagreement(model: &VesselModel, data: &Data, terms: &[Term]) -> f64 {
    let patch = diagnose::patch::patch(model, terms, None, "x.csv").unwrap();
    let patched = VesselModel::parse(&patch.source, "patched.toml").unwrap_or_else(|e| panic!("{e}\n{}", patch.source));
    let ctx = Context::new(model, data);
    let change = ctx.predict(terms);
    let minv = codegen::model::inverse3(&model.mass());
    let chain = diagnose::family::chain_of(terms, model);
    // The patched model's own replay: its reserved lag / delay parameters.
    assert_eq!((patched.actuators.lag, patched.actuators.delay), (chain.lag, chain.delay));
    assert_eq!(patched.actuators.damping_ratio, chain.damping_ratio);
    let thrust = patched.actuators.delivered(&data.f[..data.intervals()], data.dt);
    let mut worst = 0.0f64;
    for k in 0..data.intervals() {
        let force: [f64; 3] = std::array::from_fn(|i| ctx.base_force[k][i] + change[k][i]);
        let fitted: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| minv[i][j] * force[j]).sum());
        let written = patched.qdot(&data.mid[k], &thrust[k]);
        for i in 0..3 {
            worst = worst.max((fitted[i] - written[3 + i]).abs() / (1e-3 + fitted[i].abs()));
        }
    }
    worst
}

#[test]
fn each_family_written_into_the_model_is_the_family_that_was_fitted() {
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let data = data();
    for effect in Effect::ALL {
        // Lag in the patched model acts before the static map; alone it is the same chain.
        let d = disagreement(&model, &data, &[term(effect, &model)]);
        assert!(d < 1e-9, "{}: relative disagreement {d:e}", effect.id());
    }
}

/// Every form of every family with more than one (the slowly varying current
/// is written as its mean, so it is compared with the constant current there).
#[test]
fn each_form_written_into_the_model_is_the_form_that_was_fitted() {
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let data = data();
    for effect in Effect::ALL {
        for form in 1..effect.forms().len() {
            let t = term_form(effect, form, &model);
            let d = if effect == Effect::Current {
                let patch = diagnose::patch::patch(&model, std::slice::from_ref(&t), None, "x.csv").unwrap();
                let mut mean = Term::neutral(Effect::Current, &model);
                mean.theta = vec![t.theta[..6].iter().sum::<f64>() / 6.0, 0.05];
                let constant = diagnose::patch::patch(&model, &[mean], None, "x.csv").unwrap();
                let body = |s: &str| s.lines().filter(|l| !l.starts_with('#')).collect::<Vec<_>>().join("\n");
                assert_eq!(body(&patch.source), body(&constant.source), "the varying current is written as its mean");
                0.0
            } else if let Some((last, _)) = diagnose::time_forms::final_form(&t, &model) {
                // A spec has no time: a time-varying form is written at its final value.
                assert_eq!(last.form, 0);
                disagreement(&model, &data, &[last])
            } else {
                disagreement(&model, &data, &[t])
            };
            assert!(d < 1e-9, "{}/{}: relative disagreement {d:e}", effect.id(), effect.forms()[form]);
        }
    }
}

#[test]
fn all_families_at_once_are_written_consistently() {
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let data = data();
    // Everything but the lag (whose place in the chain the spec cannot express
    // relative to the static thruster map).
    let terms: Vec<Term> =
        Effect::ALL.into_iter().filter(|e| *e != Effect::ActuatorLag).map(|e| term(e, &model)).collect();
    let d = disagreement(&model, &data, &terms);
    assert!(d < 1e-9, "relative disagreement {d:e}");
}

/// The unexplained structured terms (every dictionary term at once, with a
/// current and a changed thruster map so that the terms act on the velocity
/// through the water and the delivered thrust) are written as they were fitted.
#[test]
fn unexplained_terms_written_into_the_model_are_the_terms_that_were_fitted() {
    let model = VesselModel::parse(SIM_HULL, "sim_hull.toml").unwrap();
    let data = data();
    let mut t = Term::neutral(Effect::Unexplained, &model);
    let n = t.theta.len();
    t.theta = (0..n).map(|j| [0.3, -0.2, 0.15, -0.05][j % 4] * (1.0 + (j / 4) as f64 * 0.01)).collect();
    t.theta.iter_mut().for_each(|x| *x = diagnose::patch::sig4(*x));
    let terms = [t, term(Effect::Current, &model), term(Effect::ThrusterEfficiency, &model)];
    let d = disagreement(&model, &data, &terms);
    assert!(d < 1e-9, "relative disagreement {d:e}");
}
