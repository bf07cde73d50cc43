//! The proof on concealed data: simulator scenarios with known truth effects,
//! recordings made from them, and the check that a diagnosis names exactly
//! those effects with their values. The tests run these cases; the
//! `diagnose-sweep` command runs them over many seeds.
//!
//! The model handed to the diagnosis is [`SIM_HULL`]: the Table I "Sim" hull
//! with none of the truth effects, so that whatever the recording shows
//! beyond it is the concealed effect. The paper's case instead hands over the
//! Table I "Model" spec (`specs/nominal.toml`) with the "Sim" vessel and all
//! disturbances in the water.

use crate::family::Effect;
use sim::campaign::{record, Campaign};
use sim::recording::Recording;
use sim::scenario::Scenario;

/// The Table I "Sim" hull as a model (`diagnose/tests/fixtures/sim_hull.toml`).
pub const SIM_HULL: &str = include_str!("../tests/fixtures/sim_hull.toml");
/// The Table I "Model" spec (`specs/nominal.toml`).
pub const TABLE_I_MODEL: &str = include_str!("../../specs/nominal.toml");

/// A parameter the diagnosis must recover.
#[derive(Clone, Copy, Debug)]
pub struct Truth {
    /// The family.
    pub effect: Effect,
    /// Its reported parameter.
    pub parameter: &'static str,
    /// The true value.
    pub value: f64,
    /// Allowed absolute error.
    pub tolerance: f64,
}

/// One concealed-data case.
#[derive(Clone, Debug)]
pub struct Case {
    /// Name.
    pub name: &'static str,
    /// The families that must be named, and no others.
    pub effects: Vec<Effect>,
    /// Families that may also be named (disturbances that overlap).
    pub allowed_extra: Vec<Effect>,
    /// Values to recover.
    pub truths: Vec<Truth>,
    /// Whether the model is the Table I "Model" spec rather than the "Sim" hull.
    pub table_i_model: bool,
    setup: fn(&mut Scenario),
}

fn t(effect: Effect, parameter: &'static str, value: f64, tolerance: f64) -> Truth {
    Truth { effect, parameter, value, tolerance }
}

fn quiet(s: &mut Scenario) {
    s.waves.enabled = false;
    s.wind.enabled = false;
    s.current.enabled = false;
    s.noise.enabled = true;
}

/// The effect of one family as a scenario change, with the values to recover.
fn single(effect: Effect) -> (fn(&mut Scenario), Vec<Truth>) {
    use Effect::*;
    match effect {
        QuadraticDamping => (
            |s| s.vessel.damping_quadratic = [5.0, 8.0, 0.5],
            vec![t(effect, "X_|u|u", 5.0, 0.75), t(effect, "Y_|v|v", 8.0, 1.2), t(effect, "N_|r|r", 0.5, 0.075)],
        ),
        LinearDampingError => (
            |s| {
                s.vessel.damping[0] = 8.0;
                s.vessel.damping[2] = 1.8;
            },
            vec![t(effect, "X_u", 8.0, 0.8), t(effect, "N_r", 1.8, 0.18)],
        ),
        InertiaError => (|s| s.vessel.mass[0][0] = 15.0, vec![t(effect, "m11", 15.0, 1.0)]),
        AddedMassCoupling => (
            |s| {
                s.vessel.mass[1][2] = 0.8;
                s.vessel.mass[2][1] = 0.8;
            },
            vec![t(effect, "m23", 0.8, 0.1)],
        ),
        Current => (
            |s| {
                s.current.enabled = true;
                s.current.noise = 0.01;
                s.current.mean = 0.1;
            },
            vec![t(effect, "speed", 0.1, 0.015), t(effect, "direction", 0.5, 0.1)],
        ),
        Wind => (
            |s| s.wind.enabled = true,
            vec![
                t(effect, "direction", -std::f64::consts::FRAC_PI_2, 0.15),
                t(effect, "X_wind", 0.324, 0.1),
                t(effect, "Y_wind", 0.908, 0.15),
                t(effect, "N_wind", 0.0934, 0.02),
            ],
        ),
        // Table I's drift with half its oscillation intensity: at the full
        // intensity the random 2 s oscillation, which no model can predict,
        // is most of the 5 s open-loop error (the paper case keeps it).
        Waves => (
            |s| {
                s.waves.enabled = true;
                s.waves.force_noise = 1.0;
                s.waves.moment_noise = 0.1;
            },
            vec![
                t(effect, "frequency", 2.0, 0.25),
                t(effect, "drift_force", 1.0, 0.2),
                t(effect, "drift_direction", std::f64::consts::FRAC_PI_4, 0.2),
                t(effect, "drift_moment", 0.1, 0.02),
            ],
        ),
        ThrusterEfficiency => {
            (|s| s.vessel.actuators.efficiency = [0.6, 1.0, 1.0, 1.0], vec![t(effect, "f1", 0.6, 0.03)])
        }
        ThrusterDeadzone => (|s| s.vessel.actuators.deadzone = 1.0, vec![t(effect, "deadzone", 1.0, 0.1)]),
        ThrusterSaturation => (|s| s.vessel.actuators.saturation = 3.5, vec![t(effect, "saturation", 3.5, 0.2)]),
        ActuatorLag => (|s| s.vessel.actuators.lag = 0.3, vec![t(effect, "time_constant", 0.3, 0.03)]),
        InputDelay => (|s| s.vessel.actuators.delay = 0.3, vec![t(effect, "delay", 0.3, 0.03)]),
        ThrusterGeometry => (|s| s.vessel.b = 0.6, vec![t(effect, "b", 0.6, 0.03)]),
    }
}

/// Pairs the tests and the sweep run: different mechanisms that could mask
/// each other (hull and actuator, environment and actuator, two actuators).
pub const PAIRS: [(Effect, Effect); 6] = [
    (Effect::QuadraticDamping, Effect::ThrusterEfficiency),
    (Effect::Current, Effect::ActuatorLag),
    (Effect::InertiaError, Effect::ThrusterDeadzone),
    (Effect::Wind, Effect::ThrusterSaturation),
    (Effect::ThrusterGeometry, Effect::InputDelay),
    (Effect::AddedMassCoupling, Effect::LinearDampingError),
];

impl Case {
    /// One family alone.
    pub fn single(effect: Effect) -> Case {
        let (setup, truths) = single(effect);
        Case {
            name: effect.id(),
            effects: vec![effect],
            allowed_extra: Vec::new(),
            truths,
            table_i_model: false,
            setup,
        }
    }

    /// Two families together; both setups apply (each touches its own keys).
    pub fn pair(a: Effect, b: Effect) -> (Case, fn(&mut Scenario), fn(&mut Scenario)) {
        let (sa, ta) = single(a);
        let (sb, tb) = single(b);
        let mut truths = ta;
        truths.extend(tb);
        (
            Case {
                name: "pair",
                effects: vec![a, b],
                allowed_extra: Vec::new(),
                truths,
                table_i_model: false,
                setup: |_| {},
            },
            sa,
            sb,
        )
    }

    /// No effect: the recording is the model plus noise.
    pub fn clean() -> Case {
        Case {
            name: "clean",
            effects: Vec::new(),
            allowed_extra: Vec::new(),
            truths: Vec::new(),
            table_i_model: false,
            setup: |_| {},
        }
    }

    /// The paper's: Table I "Model" spec, "Sim" vessel, waves, wind and current.
    pub fn paper() -> Case {
        use Effect::*;
        Case {
            name: "paper",
            effects: vec![InertiaError, LinearDampingError, Waves],
            allowed_extra: vec![Current, Wind],
            truths: vec![
                t(InertiaError, "m11", 12.0, 1.2),
                t(InertiaError, "m22", 24.0, 2.4),
                t(InertiaError, "m33", 1.5, 0.15),
                t(LinearDampingError, "X_u", 6.0, 0.6),
                t(LinearDampingError, "Y_v", 8.0, 0.8),
                t(LinearDampingError, "N_r", 1.35, 0.135),
                t(Waves, "frequency", 2.0, 0.25),
                t(Waves, "drift_moment", 0.1, 0.03),
            ],
            table_i_model: true,
            setup: |s| s.noise.enabled = true,
        }
    }
}

/// The scenario of a case (`extra` setups applied after the case's own).
pub fn scenario(case: &Case, extra: &[fn(&mut Scenario)], seed: u64) -> Scenario {
    let mut s = Scenario::paper();
    s.simulation.seed = seed;
    if !case.table_i_model {
        quiet(&mut s);
    }
    (case.setup)(&mut s);
    for f in extra {
        f(&mut s);
    }
    s
}

/// The training recording (120 s excitation, 60 s tracking) and the held-out
/// one (60 s and 60 s, other seeds) of a scenario.
pub fn recordings(scenario: &Scenario, seed: u64) -> (Recording, Recording) {
    let train = record(scenario, &Campaign { seed, ..Default::default() });
    let mut other = scenario.clone();
    other.simulation.seed = seed.wrapping_add(1000);
    let heldout = record(
        &other,
        &Campaign { seed: seed.wrapping_add(1000), excitation: 60.0, tracking: 60.0, ..Default::default() },
    );
    (train, heldout)
}

/// What a case's diagnosis got right and wrong.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The families named.
    pub named: Vec<&'static str>,
    /// Whether they are the true set (plus allowed extras).
    pub set_correct: bool,
    /// Each truth: (family, parameter, true, fitted or NaN, within tolerance).
    pub parameters: Vec<(&'static str, &'static str, f64, f64, bool)>,
    /// Per-axis or per-thruster parameters reported that the truth does not
    /// change (e.g. a healthy thruster's efficiency): `family.parameter`.
    pub extra_parameters: Vec<String>,
    /// Held-out 5 s open-loop position error before and after.
    pub open_loop: (f64, f64),
    /// The mismatch flag.
    pub mismatch: bool,
    /// Wall time of the diagnosis, s.
    pub seconds: f64,
}

impl Outcome {
    /// Everything the proof demands: the set, the values, and (with findings)
    /// the held-out 5 s open-loop error at most half of what it was.
    pub fn passed(&self, case: &Case) -> bool {
        let improves = case.effects.is_empty() || self.open_loop.1 <= 0.5 * self.open_loop.0;
        let flag = self.mismatch == !case.effects.is_empty();
        self.set_correct && self.parameters.iter().all(|p| p.4) && self.extra_parameters.is_empty() && improves && flag
    }
}

/// Runs a case with `seed`: records, writes and reads the CSV, diagnoses with
/// only the model and the recordings, and compares with the truth.
pub fn run(case: &Case, extra: &[fn(&mut Scenario)], seed: u64) -> Outcome {
    let s = scenario(case, extra, seed);
    let (train, heldout) = recordings(&s, seed);
    // Only the CSV crosses over: write each recording and read it back as a user's file would be.
    let through_csv = |r: &Recording, name: &str| {
        let mut bytes = Vec::new();
        r.write_csv(&mut bytes).expect("writing to memory");
        Recording::read_csv(bytes.as_slice(), name).expect("a written recording reads back")
    };
    let (train, heldout) = (through_csv(&train, "train.csv"), through_csv(&heldout, "heldout.csv"));
    let model_src = if case.table_i_model { TABLE_I_MODEL } else { SIM_HULL };
    let model = crate::model::VesselModel::parse(model_src, "model.toml").expect("the fixture specs are valid");
    let train = crate::data::Data::new(&train, "train.csv", "training").expect("a campaign is long enough");
    let heldout = crate::data::Data::new(&heldout, "heldout.csv", "held-out").expect("a campaign is long enough");
    let t0 = std::time::Instant::now();
    let a = crate::diagnose(&model, &train, "train.csv", Some((&heldout, "heldout.csv")), &|_| {})
        .expect("the diagnosis runs");
    let seconds = t0.elapsed().as_secs_f64();
    let d = &a.diagnosis;
    if std::env::var_os("DIAGNOSE_TRACE").is_some() {
        for f in &d.findings {
            eprintln!("  finding {} {:?} confounded with {:?}", f.effect, f.parameters, f.confounded_with);
        }
    }
    let named: Vec<&'static str> = d.findings.iter().map(|f| f.effect).collect();
    let must: Vec<&str> = case.effects.iter().map(|e| e.id()).collect();
    let may: Vec<&str> = case.allowed_extra.iter().map(|e| e.id()).collect();
    let set_correct =
        must.iter().all(|m| named.contains(m)) && named.iter().all(|n| must.contains(n) || may.contains(n));
    let parameters = case
        .truths
        .iter()
        .map(|tr| {
            let fitted = d
                .findings
                .iter()
                .find(|f| f.effect == tr.effect.id())
                .and_then(|f| f.parameters.get(tr.parameter))
                .copied()
                .unwrap_or(f64::NAN);
            (tr.effect.id(), tr.parameter, tr.value, fitted, (fitted - tr.value).abs() <= tr.tolerance)
        })
        .collect();
    let mut extra_parameters = Vec::new();
    for f in &d.findings {
        let Some(effect) = Effect::from_id(f.effect) else { continue };
        if !effect.prunes_parameters() || !case.effects.contains(&effect) {
            continue;
        }
        for name in f.parameters.keys() {
            if !case.truths.iter().any(|t| t.effect == effect && t.parameter == name) {
                extra_parameters.push(format!("{}.{name}", f.effect));
            }
        }
    }
    let five = |f: &crate::replay::FitStats| {
        f.open_loop.iter().find(|o| o.horizon == 5.0).map_or(f64::NAN, |o| o.position_rmse)
    };
    Outcome {
        named,
        set_correct,
        parameters,
        extra_parameters,
        open_loop: (five(&d.fit.before), five(&d.fit.after)),
        mismatch: d.mismatch,
        seconds,
    }
}
