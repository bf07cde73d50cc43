//! `[train.observer]` on the pairs, against the pairs built without it:
//!
//! - an observation that changes nothing (the recorded states as the
//!   estimate, a zero disturbance) gives `add_recording`'s pairs bit for bit;
//! - a disturbance is taken off each target and nothing else, bit for bit,
//!   the period's own (the entry of the pair's older sample);
//! - an estimate replaces the window's states and nothing else;
//! - a wrong length is refused, and the settings parse and are checked.

use learn::{layout_of, Dataset, NominalModel, Observation, ObserverTarget, TrainConfig};
use rand::{Rng, SeedableRng};
use sim::scenario::Scenario;

fn spec() -> codegen::Spec {
    let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../asv.toml")).unwrap();
    codegen::Spec::parse(&src, "asv.toml").unwrap()
}

fn recording() -> sim::recording::Recording {
    let sc = Scenario::paper();
    let kind = sim::excitation::Kind::RandomWalk { intensity: [3.0, 3.0, 0.6], decay: 0.3 };
    let b = sim::vessel::thrust_matrix(0.45, 0.9).map(|row| row.to_vec());
    sim::excitation::record(&sc, &b, kind, 6.0, 20.0, 11).unwrap()
}

fn pairs(rec: &sim::recording::Recording, o: Option<&Observation>) -> Dataset {
    let spec = spec();
    let mut nominal = NominalModel::new(&spec).unwrap();
    let mut ds = Dataset::new(layout_of(&spec).unwrap());
    match o {
        None => ds.add_recording(rec, "r", &mut nominal).unwrap(),
        Some(o) => ds.add_observed(rec, "r", &mut nominal, o).unwrap(),
    };
    ds
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn an_observation_that_changes_nothing_gives_todays_pairs_bit_for_bit() {
    let rec = recording();
    let n = rec.samples.len();
    let today = pairs(&rec, None);
    assert!(today.len() > 100);
    let same =
        Observation { states: Some(rec.samples.iter().map(|s| s.q).collect()), disturbance: Some(vec![[0.0; 3]; n]) };
    let observed = pairs(&rec, Some(&same));
    assert_eq!(bits(&observed.inputs), bits(&today.inputs));
    assert_eq!(bits(&observed.targets), bits(&today.targets));
    assert_eq!(observed.groups, today.groups);
    let empty = pairs(&rec, Some(&Observation::default()));
    assert_eq!(bits(&empty.targets), bits(&today.targets));
    assert_eq!(bits(&empty.inputs), bits(&today.inputs));
}

#[test]
fn a_disturbance_leaves_the_target_of_its_own_period_and_nothing_else() {
    let rec = recording();
    let n = rec.samples.len();
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let d: Vec<[f64; 3]> = (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-0.5..0.5))).collect();
    let today = pairs(&rec, None);
    let observed = pairs(&rec, Some(&Observation { states: None, disturbance: Some(d.clone()) }));
    assert_eq!(bits(&observed.inputs), bits(&today.inputs));
    let history = today.layout.history;
    for i in 0..today.len() {
        // Pair i is the period from sample k - 1 to k, k = history + 1 + i.
        let k = history + 1 + i;
        for j in 0..3 {
            assert_eq!(observed.targets[i * 3 + j].to_bits(), (today.targets[i * 3 + j] - d[k - 1][j]).to_bits());
        }
    }
}

#[test]
fn an_estimate_replaces_the_windows_states_and_nothing_else() {
    let rec = recording();
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let est: Vec<[f64; 6]> =
        rec.samples.iter().map(|s| std::array::from_fn(|i| s.q[i] + rng.random_range(-0.02..0.02))).collect();
    let today = pairs(&rec, None);
    let observed = pairs(&rec, Some(&Observation { states: Some(est.clone()), disturbance: None }));
    assert_eq!(bits(&observed.targets), bits(&today.targets));
    let l = &today.layout;
    let (nf, ni) = (l.features.len(), l.inputs());
    let column = |name: &str| l.features.iter().position(|f| f == name).unwrap();
    let (u, f1) = (column("u"), column("f1"));
    for i in [0, 17, today.len() - 1] {
        let k = l.history + 1 + i;
        for j in 0..=l.history {
            let at = i * ni + j * nf;
            // Newest first: sample k - 1 - j.
            let s = k - 1 - j;
            assert_eq!(observed.inputs[at + u], est[s][3]);
            assert_eq!(today.inputs[at + u], rec.samples[s].q[3]);
            assert_eq!(observed.inputs[at + f1], rec.samples[s].f[0]);
            assert_ne!(observed.inputs[at + u], today.inputs[at + u]);
        }
    }
}

#[test]
fn a_short_observation_is_refused_and_the_settings_parse() {
    let rec = recording();
    let spec = spec();
    let mut nominal = NominalModel::new(&spec).unwrap();
    let mut ds = Dataset::new(layout_of(&spec).unwrap());
    let short = Observation { states: None, disturbance: Some(vec![[0.0; 3]; 5]) };
    let e = ds.add_observed(&rec, "r.csv", &mut nominal, &short).unwrap_err().to_string();
    assert!(e.contains("r.csv") && e.contains("disturbance") && e.contains("5 entries"), "{e}");
    assert!(ds.is_empty() && ds.sources.is_empty());

    // The keys as `[train.observer]` spells them (serde's names; TOML maps onto the same).
    let parse = |json: &str| serde_json::from_str::<TrainConfig>(json);
    let cfg = parse(r#"{"epochs": 2, "observer": {"target": "bias+waves", "window": true}}"#).unwrap();
    let o = &cfg.observer;
    assert_eq!((o.target, o.window, o.sensor_noise[3]), (ObserverTarget::BiasWaves, true, 0.01));
    assert!(o.active() && !TrainConfig::default().observer.active());
    assert_eq!(parse(r#"{"observer": {"target": "bias"}}"#).unwrap().observer.target, ObserverTarget::Bias);
    assert!(parse(r#"{"observer": {"target": "waves"}}"#).is_err());
    assert!(parse(r#"{"observer": {"windows": true}}"#).is_err());
    let mut bad = TrainConfig::default();
    bad.observer.sensor_noise[4] = -1.0;
    let e = bad.validate(&layout_of(&spec).unwrap()).unwrap_err();
    assert_eq!(e.key, ["observer", "sensor_noise"]);
}
