//! Diagnosis for thruster layouts other than the paper's four: two stern
//! propellers (K = 2, no sway force: underactuated) and six thrusters (K = 6,
//! two of them oblique), each model a `thrusters.matrix`.
//!
//! The truth is a small simulator written here, independent of the diagnosis
//! and of `sim`: the hull of eq. 3-5 with each thruster at its own mount
//! point and angle, a per-thruster efficiency and reverse-thrust ratio, RK4 at
//! 0.01 s, commands held over each 0.1 s sample, and centimetre-level noise on
//! the recorded states (the levels of `sim`'s default noise). Each case draws
//! one effect on one thruster at random, hands only the model and the
//! recordings over, and requires the right family on the right thruster only,
//! its value within the stated tolerance, and the held-out 5 s open-loop
//! position error the effect adds (over the same recording without it) at
//! least halved.

use diagnose::data::Data;
use diagnose::model::VesselModel;
use diagnose::Finding;

const TWIN: &str = include_str!("fixtures/twin.toml");
const SIX: &str = include_str!("fixtures/six.toml");

/// Mount points and angles of the fixtures' thrusters: `(x, y, angle rad)`.
/// The twin's propellers sit 0.5 m aft, which their columns cannot show.
fn mounts(k: usize) -> Vec<(f64, f64, f64)> {
    let q = std::f64::consts::FRAC_PI_4;
    let h = std::f64::consts::FRAC_PI_2;
    match k {
        2 => vec![(-0.5, -0.3, 0.0), (-0.5, 0.3, 0.0)],
        _ => vec![(-0.5, -0.3, 0.0), (-0.5, 0.3, 0.0), (0.5, 0.0, h), (-0.4, 0.0, h), (0.3, -0.2, q), (0.3, 0.2, -q)],
    }
}

/// SplitMix64, with Gaussian draws by Box-Muller.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(1e-12, 1.0), self.uniform(0.0, 1.0));
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
    fn index(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// The true vessel: the "Sim" hull and each thruster's mount, angle,
/// efficiency and reverse ratio.
#[derive(Clone)]
struct Truth {
    mounts: Vec<(f64, f64, f64)>,
    efficiency: Vec<f64>,
    reverse: Vec<f64>,
}

impl Truth {
    fn nominal(k: usize) -> Truth {
        Truth { mounts: mounts(k), efficiency: vec![1.0; k], reverse: vec![1.0; k] }
    }

    /// `nu_dot` of eq. 3-5 with M = diag(12, 24, 1.5), D = diag(6, 8, 1.35).
    fn qdot(&self, q: &[f64; 6], f: &[f64]) -> [f64; 6] {
        let (m, d) = ([12.0, 24.0, 1.5], [6.0, 8.0, 1.35]);
        let (psi, u, v, r) = (q[2], q[3], q[4], q[5]);
        let mut tau = [0.0; 3];
        for (k, &(x, y, a)) in self.mounts.iter().enumerate() {
            let mut t = self.efficiency[k] * f[k];
            if t < 0.0 {
                t *= self.reverse[k];
            }
            let (s, c) = a.sin_cos();
            tau[0] += c * t;
            tau[1] += s * t;
            tau[2] += (x * s - y * c) * t;
        }
        // C(nu) nu for a diagonal M: [-m22 v r, m11 u r, (m22 - m11) u v].
        let coriolis = [-m[1] * v * r, m[0] * u * r, (m[1] - m[0]) * u * v];
        let nu = [u, v, r];
        let acc: [f64; 3] = std::array::from_fn(|i| (tau[i] - coriolis[i] - d[i] * nu[i]) / m[i]);
        let (s, c) = psi.sin_cos();
        [u * c - v * s, u * s + v * c, r, acc[0], acc[1], acc[2]]
    }

    fn step(&self, q: &[f64; 6], f: &[f64], h: f64) -> [f64; 6] {
        let add = |a: &[f64; 6], b: &[f64; 6], s: f64| -> [f64; 6] { std::array::from_fn(|i| a[i] + s * b[i]) };
        let k1 = self.qdot(q, f);
        let k2 = self.qdot(&add(q, &k1, 0.5 * h), f);
        let k3 = self.qdot(&add(q, &k2, 0.5 * h), f);
        let k4 = self.qdot(&add(q, &k3, h), f);
        std::array::from_fn(|i| q[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// A recording of `seconds` at 0.1 s: per thruster an Ornstein-Uhlenbeck
    /// command (s.d. about 2.5 N) plus a +-1 N dither that flips at random
    /// every 0.5-2 s, clipped to the 6 N bound; noisy states.
    fn record(&self, seconds: f64, seed: u64, name: &str) -> Data {
        let k = self.mounts.len();
        let mut rng = Rng(seed ^ 0x5151_7a7a);
        let dt = 0.1;
        let n = (seconds / dt).round() as usize + 1;
        let mut q = [0.0; 6];
        let mut ou = vec![0.0; k];
        let mut dither: Vec<f64> = (0..k).map(|_| if rng.uniform(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 }).collect();
        let mut flip: Vec<f64> = (0..k).map(|_| rng.uniform(0.5, 2.0)).collect();
        let (mut ts, mut qs, mut fs) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            let t = i as f64 * dt;
            let f: Vec<f64> = (0..k)
                .map(|j| {
                    ou[j] += -0.3 * ou[j] * dt + 1.9 * dt.sqrt() * rng.gauss();
                    flip[j] -= dt;
                    if flip[j] <= 0.0 {
                        dither[j] = -dither[j];
                        flip[j] = rng.uniform(0.5, 2.0);
                    }
                    (ou[j] + dither[j]).clamp(-6.0, 6.0)
                })
                .collect();
            let noise = [0.01, 0.01, 0.005, 0.01, 0.01, 0.005];
            let measured: [f64; 6] = std::array::from_fn(|j| q[j] + noise[j] * rng.gauss());
            ts.push(t);
            qs.push(measured);
            fs.push(f.clone());
            for _ in 0..10 {
                q = self.step(&q, &f, dt / 10.0);
            }
        }
        Data::from_samples(ts, qs, fs, dt, name, if seconds >= 60.0 { "training" } else { "held-out" })
            .expect("a driven recording of the right length")
    }
}

/// The effect a case conceals.
#[derive(Clone, Copy, Debug)]
enum Effect {
    Efficiency,
    Reverse,
    Angle,
}

struct Outcome {
    findings: Vec<Finding>,
    /// Held-out 5 s open-loop position error: model as given, patched, and
    /// the model as given on the same held-out recording without the effect
    /// (same commands and noise: what noise alone leaves).
    open_loop: (f64, f64, f64),
    patched: Option<String>,
}

fn diagnose(model_src: &str, truth: &Truth, seed: u64) -> Outcome {
    let model = VesselModel::parse(model_src, "model.toml").expect("the fixture specs are valid");
    let train = truth.record(180.0, seed, "train.csv");
    let heldout = truth.record(60.0, seed + 1000, "heldout.csv");
    let a = diagnose::diagnose(&model, &train, "train.csv", Some((&heldout, "heldout.csv")), &|_| {})
        .expect("the diagnosis runs");
    let five = |f: &diagnose::replay::FitStats| {
        f.open_loop.iter().find(|o| o.horizon == 5.0).map_or(f64::NAN, |o| o.position_rmse)
    };
    // The commands and the noise draw from their own sequence, so the nominal
    // vessel's recording with the same seed is this one without the effect.
    let clean = Truth::nominal(truth.mounts.len()).record(60.0, seed + 1000, "clean.csv");
    let floor = five(&diagnose::replay::fit_stats(&model, &clean));
    let d = a.diagnosis;
    Outcome {
        open_loop: (five(&d.fit.before), five(&d.fit.after), floor),
        findings: d.findings,
        patched: a.patched_source,
    }
}

/// The true column of thruster `k`.
fn column(truth: &Truth, k: usize) -> [f64; 3] {
    let (x, y, a) = truth.mounts[k];
    let (s, c) = a.sin_cos();
    [c, s, x * s - y * c]
}

/// Draws the case's truth on a random thruster, diagnoses, and checks it.
/// Returns a line of figures for the test output.
fn check(kind: Effect, model_src: &str, nu: usize, seed: u64) -> String {
    let mut rng = Rng(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ nu as u64);
    let mut truth = Truth::nominal(nu);
    let k = rng.index(nu);
    let n = k + 1;
    let (family, parameter, value, tolerance) = match kind {
        Effect::Efficiency => {
            let e = rng.uniform(0.5, 0.8);
            truth.efficiency[k] = e;
            ("thruster_efficiency", format!("f{n}"), e, 0.03)
        }
        Effect::Reverse => {
            let r = rng.uniform(0.55, 0.8);
            truth.reverse[k] = r;
            ("thruster_asymmetry", format!("r{n}"), r, 0.05)
        }
        Effect::Angle => {
            let sign = if rng.uniform(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
            let da = sign * rng.uniform(0.06, 0.15);
            truth.mounts[k].2 += da;
            ("thruster_geometry", format!("angle{n}"), da, 0.015)
        }
    };
    let o = diagnose(model_src, &truth, seed);
    let named: Vec<&str> = o.findings.iter().map(|f| f.effect).collect();
    let report = format!(
        "K = {nu}, {kind:?} on thruster {n} (seed {seed}): truth {parameter} = {value:.4}; named {named:?}, parameters {:?} +- {:?}, open loop 5 s {:.3} -> {:.3} m (without the effect {:.3} m)",
        o.findings.iter().map(|f| &f.parameters).collect::<Vec<_>>(),
        o.findings.iter().map(|f| &f.uncertainty).collect::<Vec<_>>(),
        o.open_loop.0,
        o.open_loop.1,
        o.open_loop.2
    );
    assert_eq!(named, vec![family], "{report}");
    let f = &o.findings[0];
    let fitted = f.parameters.get(&parameter).copied().unwrap_or(f64::NAN);
    assert!((fitted - value).abs() <= tolerance, "{parameter} = {fitted}, truth {value} +- {tolerance}: {report}");
    // Only the true thruster: every reported parameter ends in its number
    // (a common reverse ratio would name every thruster at once).
    for name in f.parameters.keys() {
        let digits: String = name.chars().filter(|c| c.is_ascii_digit()).collect();
        assert_eq!(digits, n.to_string(), "parameter {name} of another thruster: {report}");
    }
    if let Effect::Angle = kind {
        // The patched model's column is the true one (the position shift the
        // turn about the true mount implies included), and the coordinate
        // along the thrust line is reported as not identifiable.
        let patched = VesselModel::parse(o.patched.as_deref().expect("a patch"), "patched.toml").expect("valid");
        let true_column = column(&truth, k);
        let b = &patched.spec.thrust_matrix;
        for r in 0..3 {
            assert!(
                (b[r][k] - true_column[r]).abs() < 0.01,
                "column {n} row {r}: {} vs {}: {report}",
                b[r][k],
                true_column[r]
            );
        }
        let axis_note = match truth.mounts[k].2.to_degrees().round() as i64 {
            -10..=10 => format!("x{n}:"),
            80..=100 => format!("y{n}:"),
            _ => format!("x{n}, y{n}:"),
        };
        assert!(f.not_identifiable.iter().any(|w| w.starts_with(&axis_note)), "{axis_note} {:?}", f.not_identifiable);
    }
    // The error the effect adds over what noise leaves at least halves.
    let (before, after, floor) = o.open_loop;
    assert!(after - floor <= 0.5 * (before - floor), "the held-out fit does not improve enough: {report}");
    format!("{report}; fitted {fitted:.4}")
}

/// Seeds every case runs with (`LAYOUT_SEEDS=1-8` runs more).
fn seeds() -> Vec<u64> {
    match std::env::var("LAYOUT_SEEDS").ok().and_then(|s| {
        let (a, b) = s.split_once('-')?;
        Some(a.parse::<u64>().ok()?..=b.parse::<u64>().ok()?)
    }) {
        Some(r) => r.collect(),
        None => vec![1, 2],
    }
}

macro_rules! cases {
    ($($name:ident: $kind:expr, $src:expr, $nu:expr;)*) => {$(
        #[test]
        fn $name() {
            for seed in seeds() {
                eprintln!("{}", check($kind, $src, $nu, seed));
            }
        }
    )*};
}

cases! {
    twin_efficiency_loss_is_found_on_its_thruster: Effect::Efficiency, TWIN, 2;
    twin_reverse_asymmetry_is_found_on_its_thruster: Effect::Reverse, TWIN, 2;
    twin_angle_error_is_found_on_its_thruster: Effect::Angle, TWIN, 2;
    six_efficiency_loss_is_found_on_its_thruster: Effect::Efficiency, SIX, 6;
    six_reverse_asymmetry_is_found_on_its_thruster: Effect::Reverse, SIX, 6;
    six_angle_error_is_found_on_its_thruster: Effect::Angle, SIX, 6;
}

/// The model as given explains a clean recording of itself: no finding.
#[test]
fn clean_six_thruster_recording_gives_no_finding() {
    let o = diagnose(SIX, &Truth::nominal(6), 3);
    assert!(o.findings.is_empty(), "{:?}", o.findings.iter().map(|f| f.effect).collect::<Vec<_>>());
}

/// A recording with another number of commands than the model has thrusters
/// is refused with the file, its header line and both counts.
#[test]
fn thruster_count_mismatch_is_a_located_error() {
    let model = VesselModel::parse(SIX, "six.toml").unwrap();
    let train = Truth::nominal(2).record(60.0, 1, "twin.csv");
    let e = diagnose::diagnose(&model, &train, "twin.csv", None, &|_| {}).err().expect("refused").to_string();
    assert!(e.starts_with("twin.csv:1: the header `t,x,y,psi,u,v,r,f1,f2`"), "{e}");
    assert!(e.contains("2 thruster command(s)") && e.contains("six.toml has 6 thrusters"), "{e}");
}

/// The six-thruster fixture with its thrusters given by place (`layout`), the
/// stern propellers 0.5 m aft as the truth has them.
fn six_layout() -> String {
    let start = SIX.find("matrix = [").expect("the fixture's matrix");
    let end = start + SIX[start..].find("],\n]").expect("its end") + 4;
    let entries: Vec<String> = mounts(6)
        .iter()
        .map(|(x, y, a)| format!("  {{ x = {x:?}, y = {y:?}, angle_deg = {:?} }},", a.to_degrees()))
        .collect();
    format!("{}layout = [\n{}\n]{}", &SIX[..start], entries.join("\n"), &SIX[end..])
}

/// Largest disagreement in the acceleration (m/s^2, rad/s^2) between the fit's own
/// formulas (`Context::predict`) and the patched spec read back through the
/// code generator, over every interval of a recording.
fn disagreement(model: &VesselModel, data: &Data, terms: &[diagnose::family::Term]) -> (f64, String) {
    let patch = diagnose::patch::patch(model, terms, None, "x.csv").unwrap();
    let patched = VesselModel::parse(&patch.source, "patched.toml").unwrap_or_else(|e| panic!("{e}\n{}", patch.source));
    let ctx = diagnose::family::Context::new(model, data);
    let change = ctx.predict(terms);
    let minv = codegen::model::inverse3(&model.mass());
    let thrust = patched.actuators.delivered(&data.f[..data.intervals()], data.dt);
    let mut worst = 0.0f64;
    for k in 0..data.intervals() {
        let force: [f64; 3] = std::array::from_fn(|i| ctx.base_force[k][i] + change[k][i]);
        let fitted: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| minv[i][j] * force[j]).sum());
        let written = patched.qdot(&data.mid[k], &thrust[k]);
        for i in 0..3 {
            worst = worst.max((fitted[i] - written[3 + i]).abs());
        }
    }
    (worst, patch.source)
}

/// Per-thruster efficiency, per-thruster reverse ratio and the geometry
/// (random angle and position errors on every thruster) written into a K = 2
/// and a K = 6 model, as a matrix and as a layout, are what was fitted. The
/// matrix and layout entries are written to six significant digits: an
/// entry of 0.3 off by 5e-7, times 6 N over the 1.5 kg m^2 yaw inertia, is
/// 2e-6 rad/s^2, a thousandth of the noise floor the fits work at.
#[test]
fn per_thruster_families_written_into_a_k_thruster_model_are_the_ones_fitted() {
    use diagnose::family::{Effect as E, Term};
    let layout = six_layout();
    let mut rng = Rng(77);
    for (src, nu) in [(TWIN, 2), (SIX, 6), (layout.as_str(), 6)] {
        let model = VesselModel::parse(src, "model.toml").unwrap();
        let data = Truth::nominal(nu).record(60.0, 5, "x.csv");
        let mut eff = Term::neutral(E::ThrusterEfficiency, &model);
        eff.theta = (0..nu).map(|k| [0.7, 1.0, 0.85][k % 3]).collect();
        let mut rev = Term::neutral_form(E::ThrusterAsymmetry, 1, &model);
        rev.theta = (0..nu).map(|k| [0.65, 0.8, 1.0][k % 3]).collect();
        let mut geo = Term::neutral(E::ThrusterGeometry, &model);
        assert_eq!(geo.theta.len(), 2 * nu, "an angle and one position per thruster");
        geo.theta =
            (0..2 * nu).map(|i| if i % 2 == 0 { rng.uniform(-0.15, 0.15) } else { rng.uniform(-0.1, 0.1) }).collect();
        for terms in [vec![eff.clone()], vec![rev.clone()], vec![geo.clone()], vec![eff, rev, geo.clone()]] {
            let (d, source) = disagreement(&model, &data, &terms);
            let names: Vec<&str> = terms.iter().map(|t| t.effect.id()).collect();
            assert!(d < 1e-5, "K = {nu} {names:?}: disagreement {d:e}\n{source}");
        }
        if src.contains("layout = [") {
            // The stern propellers' x (along their thrust) stays as written.
            let (_, source) = disagreement(&model, &data, &[geo]);
            let patched = VesselModel::parse(&source, "patched.toml").unwrap();
            for k in 0..2 {
                let p = patched.thrusters[k].placement.expect("placed");
                assert_eq!(p.x, -0.5, "thruster {}: {source}", k + 1);
            }
        }
    }
}

/// The recording as a user's file: written in the CSV format (header
/// `t,x,y,psi,u,v,r,f1..fK`) and read back.
fn through_csv(rec: &sim::recording::Recording, name: &str, role: &'static str) -> Data {
    let mut bytes = Vec::new();
    rec.write_csv(&mut bytes).expect("writing to memory");
    let header = String::from_utf8_lossy(&bytes).lines().next().unwrap_or_default().to_string();
    let nu = rec.samples[0].f.len();
    assert!(header.ends_with(&format!(",f{nu}")), "{header}");
    let back = sim::recording::Recording::read_csv(bytes.as_slice(), name).expect("a written recording reads back");
    Data::from_samples(
        back.samples.iter().map(|s| s.t).collect(),
        back.samples.iter().map(|s| s.q).collect(),
        back.samples.iter().map(|s| s.f.to_vec()).collect(),
        back.dt,
        name,
        role,
    )
    .expect("a campaign is long enough")
}

/// The same three effects with the truth simulator `sim` instead (its own
/// force balance, its campaign: random walk with per-thruster dither, then
/// tracking through the nominal layout's pseudo-inverse), the recordings
/// crossing over as CSV files: the right family on the right thruster, its
/// value within the tolerances above.
#[test]
fn sim_truths_for_two_and_six_thrusters_are_named_on_their_thruster() {
    use sim::campaign::{record, Campaign};
    use sim::vessel::{Placement, Thrusters};
    for (src, nu) in [(TWIN, 2), (SIX, 6)] {
        let model = VesselModel::parse(src, "model.toml").unwrap();
        for (case, kind) in [Effect::Efficiency, Effect::Reverse, Effect::Angle].into_iter().enumerate() {
            let seed = 11 + case as u64;
            let mut rng = Rng(seed * 7919 + nu as u64);
            let k = rng.index(nu);
            let mut s = sim::scenario::Scenario::paper();
            s.simulation.seed = seed;
            s.waves.enabled = false;
            s.wind.enabled = false;
            s.current.enabled = false;
            s.noise.enabled = true;
            let mut placements: Vec<Placement> =
                mounts(nu).iter().map(|&(x, y, a)| Placement { x, y, angle_deg: a.to_degrees() }).collect();
            let nominal = {
                let b = &model.spec.thrust_matrix;
                std::array::from_fn(|i| b[i].clone())
            };
            let (parameter, value, tolerance) = match kind {
                Effect::Efficiency => {
                    let e = rng.uniform(0.5, 0.8);
                    s.vessel.actuators.efficiency.set(k, e, nu);
                    (format!("f{}", k + 1), e, 0.03)
                }
                Effect::Reverse => {
                    let r = rng.uniform(0.55, 0.8);
                    s.vessel.actuators.reverse_ratio.set(k, r, nu);
                    (format!("r{}", k + 1), r, 0.05)
                }
                Effect::Angle => {
                    let da = if rng.uniform(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 } * rng.uniform(0.06, 0.15);
                    placements[k].angle_deg += da.to_degrees();
                    (format!("angle{}", k + 1), da, 0.015)
                }
            };
            s.vessel.thrusters = Some(Thrusters { matrix: None, layout: Some(placements) });
            // The crew allocates through the layout it believes in, the model's.
            let campaign = Campaign { seed, thrust_matrix: Some(nominal), ..Default::default() };
            let train = through_csv(&record(&s, &campaign), "train.csv", "training");
            let mut other = s.clone();
            other.simulation.seed = seed + 1000;
            let held_campaign = Campaign { seed: seed + 1000, excitation: 60.0, tracking: 60.0, ..campaign };
            let heldout = through_csv(&record(&other, &held_campaign), "heldout.csv", "held-out");
            let a = diagnose::diagnose(&model, &train, "train.csv", Some((&heldout, "heldout.csv")), &|_| {})
                .expect("the diagnosis runs");
            let d = &a.diagnosis;
            let named: Vec<&str> = d.findings.iter().map(|f| f.effect).collect();
            let fitted = d.findings.first().and_then(|f| f.parameters.get(&parameter)).copied().unwrap_or(f64::NAN);
            let report = format!(
                "sim, K = {nu}, {kind:?} on thruster {} (seed {seed}): truth {parameter} = {value:.4}, fitted {fitted:.4}; named {named:?} {:?}",
                k + 1,
                d.findings.iter().map(|f| &f.parameters).collect::<Vec<_>>()
            );
            eprintln!("{report}");
            let family = match kind {
                Effect::Efficiency => "thruster_efficiency",
                Effect::Reverse => "thruster_asymmetry",
                Effect::Angle => "thruster_geometry",
            };
            assert_eq!(named, vec![family], "{report}");
            assert!((fitted - value).abs() <= tolerance, "{report}");
            for name in d.findings[0].parameters.keys() {
                let digits: String = name.chars().filter(|c| c.is_ascii_digit()).collect();
                assert_eq!(digits, (k + 1).to_string(), "parameter {name} of another thruster: {report}");
            }
        }
    }
}
