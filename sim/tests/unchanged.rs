//! The simulator's trajectories with the suite's features off are those of the
//! code before the features existed (commit 00a7f1a): the final states and a
//! hash of every true and measured state of five runs, recorded then, bit for bit.
//!
//! Each run is a closed loop with a simple PD tracker on the measurements (so
//! sensor noise, disturbances and changes all reach the trajectory), 1800
//! periods of 0.1 s. The values were recorded on x86_64 Linux (glibc's libm);
//! `sin`, `cos`, `atan2` and `exp` come from the platform, so another libm may
//! round differently.

use sim::reference::Sinusoid;
use sim::scenario::{Scenario, Simulator};

/// FNV-1a over the bits of every value.
fn fnv(hash: &mut u64, values: &[f64]) {
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            *hash ^= b as u64;
            *hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// Runs `s` for its duration under a PD tracker; the final true state and the hash.
fn run(s: &Scenario) -> ([u64; 6], u64) {
    let path = Sinusoid::new(s.reference.clone(), s.simulation.duration + 1.0);
    let q0 = Simulator::start(s, path.state(0.0));
    let mut world = Simulator::new(s, q0);
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let steps = (s.simulation.duration / s.simulation.dt).round() as usize;
    for k in 0..steps {
        let t = k as f64 * s.simulation.dt;
        let m = world.measure();
        let r = path.state(t);
        let (sn, cs) = m[2].sin_cos();
        let (ex, ey) = (r[0] - m[0], r[1] - m[1]);
        let (ebx, eby) = (cs * ex + sn * ey, -sn * ex + cs * ey);
        let epsi = sim::metrics::wrap(r[2] - m[2]);
        let fx = 8.0 * ebx + 6.0 * (r[3] - m[3]);
        let fy = 8.0 * eby - 6.0 * m[4];
        let n = 4.0 * epsi + 2.0 * (r[5] - m[5]);
        let c = [fx / 2.0 + n, fx / 2.0 - n, fy / 2.0 + n, fy / 2.0 - n].map(|f: f64| f.clamp(-6.0, 6.0));
        world.step(&c);
        fnv(&mut hash, &m);
        fnv(&mut hash, &world.state());
    }
    (world.state().map(f64::to_bits), hash)
}

/// The five runs: the paper's scenario, with sensor noise, with the wave drift's
/// random walks and a wandering current direction (the optional draws of the old
/// code), and the two mid-run changes (current doubling; a thruster losing 40 %).
fn scenarios() -> Vec<(&'static str, Scenario)> {
    let paper = Scenario::paper();
    let parse = |src: &str| Scenario::parse(src, "unchanged.toml").unwrap();
    vec![
        ("paper", paper),
        ("noise", parse("[noise]\nenabled = true\n")),
        (
            "drift",
            parse(
                "[simulation]\nseed = 7\n[waves]\nforce_drift_noise = 0.1\nmoment_drift_noise = 0.01\n\
                 [current]\ndirection_mu = 0.05\ndirection_noise = 0.05\n[noise]\nenabled = true\n",
            ),
        ),
        (
            "doubling",
            parse(
                "[current]\nmean = 0.15\nlimits = [0.0, 0.3]\n[[change]]\nat = 60.0\ncurrent_mean = 0.3\n\
                 current_limits = [0.0, 0.6]\n",
            ),
        ),
        (
            "thruster",
            parse(
                "[simulation]\nseed = 3\n[noise]\nenabled = true\n[[change]]\nat = 90.0\n\
                 efficiency = [1.0, 0.6, 1.0, 1.0]\n",
            ),
        ),
    ]
}

/// Recorded at commit 00a7f1a, before gusts and the turning current existed:
/// the final true state's bits and the hash of every state and measurement.
const RECORDED: [(&str, [u64; 6], u64); 5] = [
    (
        "paper",
        [
            0x4040801aa2194c92,
            0x3fef69832f79a472,
            0xbfc5ad36afbec20e,
            0x3fcd9a074b8e1266,
            0x3fa338540bdf4669,
            0xbfa438ee59190fd3,
        ],
        0x17bf0d49de425098,
    ),
    (
        "noise",
        [
            0x4040804688836944,
            0x3fef7c7d78aaab3e,
            0xbfc5dc4f188ca032,
            0x3fcd3f294bcb5a00,
            0x3fa2706c6bc9c4d0,
            0xbfa1365f056c2666,
        ],
        0xa8ff46891199a450,
    ),
    (
        "drift",
        [
            0x40409dfacf24fe81,
            0x3ff39cb757eaa0d6,
            0xbfbe1da36d48557e,
            0x3fcb493a4ad9e7e5,
            0x3f935bf67c5d04a0,
            0xbf9c7bf970018cab,
        ],
        0x3ed517fd9696c1a3,
    ),
    (
        "doubling",
        [
            0x40409278b76b887b,
            0x3ff099ecc20bcfdc,
            0xbfca93825ef4a50b,
            0x3fce9eef897108ee,
            0x3faaa231295684d2,
            0xbf8b6497ebe35c3c,
        ],
        0x398ca787dcda6446,
    ),
    (
        "thruster",
        [
            0x40407bf84acd3031,
            0x3fef9a8343286e21,
            0xbfc36cdd51e9cf6e,
            0x3fc2d8d31a66f5a5,
            0xbf9d17e329288a60,
            0xbfa77f9978f783cd,
        ],
        0x081bca447a608058,
    ),
];

/// Checks `run(s)` against the recording of `name`.
fn check(name: &str, s: &Scenario) {
    let (_, q, hash) = RECORDED.iter().find(|r| r.0 == name).unwrap();
    let (got_q, got_hash) = run(s);
    assert_eq!(got_q.map(f64::from_bits), q.map(f64::from_bits), "{name}: final state");
    assert_eq!(got_hash, *hash, "{name}: a state or measurement on the way differs");
}

/// With the new keys left out, every run is the one the code gave before them.
#[test]
fn trajectories_without_the_new_features_are_unchanged() {
    let runs = scenarios();
    assert_eq!(runs.len(), RECORDED.len());
    for (name, s) in &runs {
        check(name, s);
    }
    // The paper's scenario is the built-in default it always was.
    assert_eq!(runs[0].1, Scenario::default());
}

/// Written out as off (zero gusts with any time constant, zero turn rate), the
/// new keys change nothing either.
#[test]
fn the_new_features_written_as_off_change_nothing() {
    for (name, mut s) in scenarios() {
        s.wind.gust_intensity = 0.0;
        s.wind.gust_time_constant = 0.7;
        s.current.turn_rate = 0.0;
        check(name, &s);
    }
    let src = "[wind]\ngust_intensity = 0.0\ngust_time_constant = 0.7\n[current]\nturn_rate = 0.0\n";
    let mut s = Scenario::parse(src, "off.toml").unwrap();
    check("paper", &s);
    s.wind.gust_time_constant = Scenario::paper().wind.gust_time_constant;
    assert_eq!(s, Scenario::paper());
}

/// On, they do change the run (the check above would notice a feature that never acts).
#[test]
fn the_new_features_on_change_the_run() {
    let base = run(&Scenario::paper()).1;
    let mut gusty = Scenario::paper();
    gusty.wind.gust_intensity = 0.5;
    let mut turning = Scenario::paper();
    turning.current.turn_rate = 0.01;
    assert_ne!(run(&gusty).1, base);
    assert_ne!(run(&turning).1, base);
}
