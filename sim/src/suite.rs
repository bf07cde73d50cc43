//! The held-out scenario suite (issue 22): scenarios drawn from documented
//! ranges, for scoring controllers on conditions nobody tuned on, with a small
//! tuning subset set apart.
//!
//! Every scenario is the paper's (the Table I "Sim" vessel, the 0.2 m/s
//! sinusoid from a 0.5 m offset, `dt` 0.1 s, 180 s, metrics after 20 s) with
//! sensor noise on (`[noise] enabled = true`, the default centimetre levels) and
//! these conditions drawn uniformly, each scenario from a random stream of its
//! own (so `draw(4, s)` is the first four of `draw(24, s)`):
//!
//! | condition | key | range |
//! |---|---|---|
//! | wind speed | `wind.speed` | 0-8 m/s |
//! | wind direction | `wind.direction` | uniform on the circle, `[-pi, pi)` |
//! | wave force noise | `waves.force_noise` | 0.5-3 N/s (`waves.moment_noise` = 0.1 x it, Table I's ratio) |
//! | wave direction | `waves.direction` | uniform on the circle |
//! | wave frequency | `waves.frequency` | 1.5-2.5 rad/s |
//! | mean current | `current.mean` | 0-0.2 m/s (`current.limits` = `[0, max(0.15, 2 x mean)]`) |
//! | current direction | `current.direction` | uniform on the circle |
//!
//! and, spread over the suite by a fixed cycle of twelve ([`PATTERN`]: each
//! special alone, each pair, all four, none), the *special* conditions:
//!
//! | special | keys | range |
//! |---|---|---|
//! | gusty wind | `wind.gust_intensity`, `wind.gust_time_constant` | 0.5-1.5 m/s, 2-10 s |
//! | slowly drifting wave drift | `waves.force_drift_noise` (`moment_drift_noise` = 0.1 x it) | 0.05-0.15 N/sqrt(s) |
//! | turning current | `current.turn_rate` | 0.005-0.015 rad/s, either sign (0.9-2.7 rad over the run) |
//! | thruster losing 40 % | `[[change]] efficiency`, one thruster at 0.6 | thruster uniform 1-4, at 60-120 s |
//!
//! Scenario `i` (0-based) has `simulation.seed = 1000 seed + i + 1` (22001-22024
//! for the shipped suite), away from the evaluation seeds 1-5 and 101-110 and
//! the pretraining seeds 1000-1399. Drawn values are rounded to the digits the
//! files print (wind 0.01 m/s, directions 0.001 rad, ...), so a file reads back
//! to exactly the drawn scenario.
//!
//! The shipped suite is `draw(SIZE, SEED)` written by [`files`] into
//! `scenarios/suite/`: one commented TOML per scenario, `suite.toml` (the list,
//! with the tuning flags) and `README.md`. The first [`TUNING`] scenarios
//! (s01-s04, one of each special) are the tuning set; the rest (s05-s24) are for
//! scoring only. `sim/tests/suite.rs` fails when the files are stale and
//! rewrites them with `ASV_BLESS=1`. [`load`] reads the suite back.

use crate::scenario::{Change, Scenario, ScenarioError};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use std::f64::consts::PI;
use std::path::Path;

/// The generator seed of the shipped suite (the issue's number).
pub const SEED: u64 = 22;
/// The number of scenarios in the shipped suite.
pub const SIZE: usize = 24;
/// The first `TUNING` scenarios are the tuning set; the others are for scoring only.
pub const TUNING: usize = 4;

/// Wind speed `wind.speed`, m/s.
pub const WIND_SPEED: [f64; 2] = [0.0, 8.0];
/// Wave force noise `waves.force_noise`, N/s.
pub const WAVE_FORCE_NOISE: [f64; 2] = [0.5, 3.0];
/// Wave frequency `waves.frequency`, rad/s.
pub const WAVE_FREQUENCY: [f64; 2] = [1.5, 2.5];
/// Mean current `current.mean`, m/s.
pub const CURRENT_MEAN: [f64; 2] = [0.0, 0.2];
/// Gust standard deviation `wind.gust_intensity`, m/s.
pub const GUST_INTENSITY: [f64; 2] = [0.5, 1.5];
/// Gust time constant `wind.gust_time_constant`, s.
pub const GUST_TIME_CONSTANT: [f64; 2] = [2.0, 10.0];
/// Random walk of the wave force drift `waves.force_drift_noise`, N/sqrt(s).
pub const FORCE_DRIFT_NOISE: [f64; 2] = [0.05, 0.15];
/// Magnitude of `current.turn_rate`, rad/s (the sign is drawn too).
pub const TURN_RATE: [f64; 2] = [0.005, 0.015];
/// Time the thruster loses its thrust, s.
pub const LOSS_AT: [f64; 2] = [60.0, 120.0];
/// The efficiency the failing thruster keeps (it loses 40 %).
pub const LOSS_EFFICIENCY: f64 = 0.6;
/// Table I's moment-to-force ratio of the wave intensities (0.2 N m/s to 2 N/s),
/// applied to the drawn noise and drift intensities.
pub const MOMENT_RATIO: f64 = 0.1;

/// Which special conditions a scenario has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Specials {
    /// Gusty wind.
    pub gusts: bool,
    /// Slowly drifting wave drift.
    pub drift: bool,
    /// A turning current.
    pub turn: bool,
    /// A thruster losing 40 % mid-run.
    pub loss: bool,
}

impl Specials {
    /// The special conditions present in `s`, read from its keys.
    pub fn of(s: &Scenario) -> Specials {
        Specials {
            gusts: s.wind.gust_intensity > 0.0,
            drift: s.waves.force_drift_noise > 0.0,
            turn: s.current.turn_rate != 0.0,
            loss: s.changes.iter().any(|c| c.efficiency.is_some()),
        }
    }

    /// The names of the conditions present, as `suite.toml` lists them.
    pub fn names(&self) -> Vec<&'static str> {
        [
            (self.gusts, "gusty_wind"),
            (self.drift, "wave_drift"),
            (self.turn, "turning_current"),
            (self.loss, "thruster_loss"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
        .collect()
    }
}

const fn sp(gusts: bool, drift: bool, turn: bool, loss: bool) -> Specials {
    Specials { gusts, drift, turn, loss }
}

/// The cycle of special conditions, scenario `i` taking entry `i % 12`, with the
/// name it is filed under: the four alone first (the tuning set), then every
/// pair, all four, and none.
pub const PATTERN: [(&str, Specials); 12] = [
    ("gusty_wind", sp(true, false, false, false)),
    ("wave_drift", sp(false, true, false, false)),
    ("turning_current", sp(false, false, true, false)),
    ("thruster_loss", sp(false, false, false, true)),
    ("gusts_drift", sp(true, true, false, false)),
    ("turn_loss", sp(false, false, true, true)),
    ("gusts_turn", sp(true, false, true, false)),
    ("drift_loss", sp(false, true, false, true)),
    ("gusts_loss", sp(true, false, false, true)),
    ("drift_turn", sp(false, true, true, false)),
    ("gusts_drift_turn_loss", sp(true, true, true, true)),
    ("baseline", sp(false, false, false, false)),
];

/// `x` rounded to `digits` decimals (the nearest double to the decimal, which
/// prints as it and reads back to itself).
fn round(x: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (x * k).round() / k
}

fn uniform(rng: &mut StdRng, [lo, hi]: [f64; 2], digits: i32) -> f64 {
    round(rng.random_range(lo..hi), digits)
}

fn direction(rng: &mut StdRng) -> f64 {
    // Rounding can reach pi from below; keep the half-open circle.
    let d = round(rng.random_range(-PI..PI), 3);
    if d >= PI {
        round(-PI, 3)
    } else {
        d
    }
}

/// The name of scenario `i` (0-based): `sNN_<specials>`, e.g. `s01_gusty_wind`.
pub fn name(i: usize) -> String {
    format!("s{:02}_{}", i + 1, PATTERN[i % PATTERN.len()].0)
}

/// Scenario `i` of the suite drawn with `seed`.
fn draw_one(i: usize, seed: u64) -> Scenario {
    let specials = PATTERN[i % PATTERN.len()].1;
    // One stream per scenario: every value is drawn whether it is used or not,
    // so the base conditions do not depend on the specials, nor on `n`.
    let stream = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (i as u64 + 1).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    let mut rng = StdRng::seed_from_u64(stream ^ 0x5_1e7e_5717);
    let mut s = Scenario::paper();
    s.simulation.seed = seed.wrapping_mul(1000).wrapping_add(i as u64 + 1);
    s.noise.enabled = true;
    s.wind.speed = uniform(&mut rng, WIND_SPEED, 2);
    s.wind.direction = direction(&mut rng);
    s.waves.force_noise = uniform(&mut rng, WAVE_FORCE_NOISE, 2);
    s.waves.moment_noise = round(MOMENT_RATIO * s.waves.force_noise, 3);
    s.waves.direction = direction(&mut rng);
    s.waves.frequency = uniform(&mut rng, WAVE_FREQUENCY, 2);
    s.current.mean = uniform(&mut rng, CURRENT_MEAN, 3);
    s.current.limits = [0.0, round((2.0 * s.current.mean).max(s.current.limits[1]), 3)];
    s.current.direction = direction(&mut rng);
    let gust_intensity = uniform(&mut rng, GUST_INTENSITY, 2);
    let gust_time_constant = uniform(&mut rng, GUST_TIME_CONSTANT, 1);
    let drift = uniform(&mut rng, FORCE_DRIFT_NOISE, 3);
    let turn_sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let turn_rate = turn_sign * uniform(&mut rng, TURN_RATE, 4);
    let thruster = rng.random_range(0..4usize);
    let at = uniform(&mut rng, LOSS_AT, 1);
    if specials.gusts {
        s.wind.gust_intensity = gust_intensity;
        s.wind.gust_time_constant = gust_time_constant;
    }
    if specials.drift {
        s.waves.force_drift_noise = drift;
        s.waves.moment_drift_noise = round(MOMENT_RATIO * drift, 4);
    }
    if specials.turn {
        s.current.turn_rate = turn_rate;
    }
    if specials.loss {
        let mut efficiency = [1.0; 4];
        efficiency[thruster] = LOSS_EFFICIENCY;
        s.changes.push(Change { at, efficiency: Some(efficiency.into()), ..Default::default() });
    }
    s
}

/// `n` scenarios drawn from the ranges of the module documentation with
/// generator seed `seed`, with their names. Deterministic, and each scenario
/// depends only on its index and `seed`: `draw(4, s)` is the start of `draw(24, s)`.
pub fn draw(n: usize, seed: u64) -> Vec<(String, Scenario)> {
    (0..n).map(|i| (name(i), draw_one(i, seed))).collect()
}

/// A plain-language line per drawn condition of `s` (the file headers' "Drawn:").
fn describe(s: &Scenario) -> Vec<String> {
    let (w, v, c) = (&s.wind, &s.waves, &s.current);
    let mut lines = vec![format!("wind {:?} m/s towards {:?} rad", w.speed, w.direction)];
    if w.gust_intensity > 0.0 {
        lines.push(format!(
            "gusts: standard deviation {:?} m/s, time constant {:?} s (first-order Gauss-Markov)",
            w.gust_intensity, w.gust_time_constant
        ));
    }
    lines.push(format!(
        "waves: force noise {:?} N/s (moment {:?} N m/s), {:?} rad/s, towards {:?} rad",
        v.force_noise, v.moment_noise, v.frequency, v.direction
    ));
    if v.force_drift_noise > 0.0 {
        lines.push(format!(
            "wave drift: random walk {:?} N/sqrt(s) (moment {:?} N m/sqrt(s)), standard deviation {:.2} N after {:?} s",
            v.force_drift_noise,
            v.moment_drift_noise,
            v.force_drift_noise * s.simulation.duration.sqrt(),
            s.simulation.duration
        ));
    }
    lines.push(format!("current: mean {:?} m/s towards {:?} rad", c.mean, c.direction));
    if c.turn_rate != 0.0 {
        lines.push(format!(
            "current turning at {:?} rad/s ({} {:.2} rad over the run)",
            c.turn_rate,
            if c.turn_rate > 0.0 { "counter-clockwise," } else { "clockwise," },
            c.turn_rate.abs() * s.simulation.duration
        ));
    }
    for ch in &s.changes {
        if let Some(e) = &ch.efficiency {
            let k = e.values(s.vessel.nu()).iter().position(|&x| x != 1.0).map_or(0, |k| k + 1);
            lines.push(format!("thruster {k} loses 40 % of its thrust at {:?} s", ch.at));
        }
    }
    lines
}

/// The scenario file of suite entry `i` (0-based) of `n`, drawn with `seed`: a
/// header saying what was drawn, then every key the suite sets, commented.
pub fn render(i: usize, n: usize, seed: u64, name: &str, s: &Scenario) -> String {
    let mut t = String::new();
    let tuning = if i < TUNING {
        format!("TUNING set (s01-s{TUNING:02}): may be tuned on")
    } else {
        format!("scoring only (s{:02}-s{n:02}): never tune on it", TUNING + 1)
    };
    t += &format!("# {name}.toml: held-out scenario {} of {n}, {tuning}.\n", i + 1);
    t += &format!("# Drawn by `sim::suite::draw({n}, {seed})` from the ranges in README.md:\n");
    for line in describe(s) {
        t += &format!("#   {line}\n");
    }
    t += "# Everything else is the paper's scenario (scenarios/paper.toml): the Table I\n";
    t += "# vessel, the sinusoid reference, dt 0.1 s, 180 s, errors after 20 s; sensor noise on.\n";
    t += "# Generated: rewrite with `ASV_BLESS=1 cargo test --release -p sim --test suite`.\n\n";
    let sim = &s.simulation;
    t += "[simulation]\n";
    t += &format!("seed = {:<22} # disturbances, noise and start offset ({seed} x 1000 + {})\n", sim.seed, i + 1);
    t += &format!("duration = {:<18?} # s (the paper's)\n", sim.duration);
    t += &format!("dt = {:<24?} # control period, s (the paper's)\n", sim.dt);
    t += &format!(
        "convergence_time = {:<10?} # s excluded from the error metrics (the paper's)\n",
        sim.convergence_time
    );
    let v = &s.waves;
    t += "\n[waves]\n";
    t += &format!("frequency = {:<17?} # omega_e, rad/s (drawn 1.5-2.5; paper 2.0)\n", v.frequency);
    t += &format!("force_noise = {:<15?} # omega_F1, N/s (drawn 0.5-3; paper 2.0)\n", v.force_noise);
    t += &format!("moment_noise = {:<14?} # omega_N1, N m/s (0.1 x force_noise, Table I's ratio)\n", v.moment_noise);
    t += &format!("direction = {:<17?} # beta_wave, rad (drawn on the circle)\n", v.direction);
    if v.force_drift_noise > 0.0 {
        t += &format!(
            "force_drift_noise = {:<9?} # omega_F2, N/sqrt(s): the drift d_F wanders (drawn 0.05-0.15)\n",
            v.force_drift_noise
        );
        t += &format!(
            "moment_drift_noise = {:<8?} # omega_N2, N m/sqrt(s) (0.1 x force_drift_noise)\n",
            v.moment_drift_noise
        );
    }
    let w = &s.wind;
    t += "\n[wind]\n";
    t += &format!("speed = {:<21?} # V_w, m/s (drawn 0-8; paper 4.1)\n", w.speed);
    t += &format!("direction = {:<17?} # beta_wind, rad: towards (drawn on the circle)\n", w.direction);
    if w.gust_intensity > 0.0 {
        t += &format!(
            "gust_intensity = {:<12?} # standard deviation of the gust speed, m/s (drawn 0.5-1.5)\n",
            w.gust_intensity
        );
        t += &format!(
            "gust_time_constant = {:<8?} # Gauss-Markov time constant, s (drawn 2-10)\n",
            w.gust_time_constant
        );
    }
    let c = &s.current;
    t += "\n[current]\n";
    t += &format!("mean = {:<22?} # m/s (drawn 0-0.2; paper 0.05)\n", c.mean);
    let limits = format!("[{:?}, {:?}]", c.limits[0], c.limits[1]);
    t += &format!("limits = {limits:<20} # m/s: [0, max(0.15, 2 x mean)]\n");
    t += &format!("direction = {:<17?} # beta_c, rad: towards (drawn on the circle)\n", c.direction);
    if c.turn_rate != 0.0 {
        t += &format!(
            "turn_rate = {:<17?} # rad/s: the direction turns linearly in time (|rate| drawn 0.005-0.015)\n",
            c.turn_rate
        );
    }
    t += "\n[noise]\n";
    t += "enabled = true                # sensor noise at the default levels (1 cm, 0.005 rad, 1 cm/s, 0.005 rad/s)\n";
    for ch in &s.changes {
        t += "\n[[change]]\n";
        t += &format!("at = {:<24?} # s (drawn 60-120)\n", ch.at);
        if let Some(e) = &ch.efficiency {
            let e = format!("[{:?}, {:?}, {:?}, {:?}]", e.get(0), e.get(1), e.get(2), e.get(3));
            t += &format!("efficiency = {e:<16} # one thruster keeps 60 % of its thrust (thruster drawn 1-4)\n");
        }
    }
    t
}

/// `suite.toml`: every scenario's name, file, conditions and tuning flag.
fn index(scenarios: &[(String, Scenario)], seed: u64) -> String {
    let n = scenarios.len();
    let mut t = String::new();
    t += "# suite.toml: the held-out scenario suite (issue 22), the list `sim::suite::load` reads.\n";
    t += &format!("# Drawn by `sim::suite::draw({n}, {seed})`; README.md has the ranges.\n");
    t += &format!("# TUNING SET: the scenarios with `tuning = true` (s01-s{TUNING:02}). Tune on those only;\n");
    t += "# the others are for scoring, never for choosing anything.\n";
    t += "# Generated: rewrite with `ASV_BLESS=1 cargo test --release -p sim --test suite`.\n\n";
    t += &format!("seed = {seed}                # generator seed\n");
    for (i, (name, s)) in scenarios.iter().enumerate() {
        let conditions: Vec<String> = Specials::of(s).names().iter().map(|c| format!("\"{c}\"")).collect();
        t += "\n[[scenario]]\n";
        t += &format!("name = \"{name}\"\n");
        t += &format!("file = \"{name}.toml\"\n");
        t += &format!("tuning = {}\n", i < TUNING);
        t += &format!("conditions = [{}]\n", conditions.join(", "));
    }
    t
}

/// `README.md` of the suite: the ranges, the seed, the tuning subset and the files.
fn readme(scenarios: &[(String, Scenario)], seed: u64) -> String {
    let n = scenarios.len();
    let r = |x: [f64; 2]| format!("{}-{}", x[0], x[1]);
    let mut t = String::new();
    t += "# Held-out scenario suite\n\n";
    t += "Scenarios for evaluating controllers on conditions nobody tuned on (issue 22,\n";
    t += &format!("\"held-out conditions\"): {n} scenarios drawn by `sim::suite::draw({n}, {seed})`, generator\n");
    t += &format!("seed **{seed}**, with sensor noise on in all of them. Each file is a complete scenario\n");
    t += "for `--scenario` (`sim::scenario::Scenario::load`); `suite.toml` lists them.\n\n";
    t += "## Tuning subset\n\n";
    t += &format!("**s01-s{TUNING:02} are the tuning set** (`tuning = true` in `suite.toml`, one of each special\n");
    t += &format!(
        "condition). **s{:02}-s{n:02} are for scoring only**: nothing (weights, gains, horizons,\n",
        TUNING + 1
    );
    t += "training settings, online-learning rates) may be chosen on them. Report scores on\n";
    t += "the scoring set; a result chosen on it is no longer held out.\n\n";
    t += "## What is drawn\n\n";
    t += "Every scenario is the paper's (`scenarios/paper.toml`: the Table I \"Sim\" vessel, the\n";
    t += "0.2 m/s sinusoid from a 0.5 m offset, dt 0.1 s, 180 s, errors after 20 s) with\n";
    t += "`[noise] enabled = true` and these conditions drawn uniformly:\n\n";
    t += "| condition | key | range |\n|---|---|---|\n";
    t += &format!("| wind speed | `wind.speed` | {} m/s |\n", r(WIND_SPEED));
    t += "| wind direction | `wind.direction` | uniform on the circle, [-pi, pi) rad |\n";
    t += &format!(
        "| wave force noise | `waves.force_noise` | {} N/s; `moment_noise` = {MOMENT_RATIO} x it (Table I's ratio) |\n",
        r(WAVE_FORCE_NOISE)
    );
    t += "| wave direction | `waves.direction` | uniform on the circle |\n";
    t += &format!("| wave frequency | `waves.frequency` | {} rad/s |\n", r(WAVE_FREQUENCY));
    t += &format!("| mean current | `current.mean` | {} m/s; `limits` = [0, max(0.15, 2 x mean)] |\n", r(CURRENT_MEAN));
    t += "| current direction | `current.direction` | uniform on the circle |\n\n";
    t += "and the special conditions, spread over the suite by a fixed cycle of twelve (each\n";
    t += "alone, each pair, all four, none):\n\n";
    t += "| special | keys | range |\n|---|---|---|\n";
    t += &format!(
        "| gusty wind | `wind.gust_intensity`, `wind.gust_time_constant` | {} m/s, {} s |\n",
        r(GUST_INTENSITY),
        r(GUST_TIME_CONSTANT)
    );
    t += &format!(
        "| slowly drifting wave drift | `waves.force_drift_noise`; `moment_drift_noise` = {MOMENT_RATIO} x it | {} N/sqrt(s) |\n",
        r(FORCE_DRIFT_NOISE)
    );
    t += &format!("| turning current | `current.turn_rate` | {} rad/s, either sign |\n", r(TURN_RATE));
    t += &format!(
        "| a thruster losing 40 % | `[[change]] efficiency` (one thruster at {LOSS_EFFICIENCY}) | thruster 1-4, at {} s |\n\n",
        r(LOSS_AT)
    );
    t += "The gusts are a first-order Gauss-Markov process on the wind speed (standard deviation\n";
    t += "`gust_intensity`, correlation `exp(-tau / gust_time_constant)`, spectrum\n";
    t += "`2 sigma^2 T / (1 + (omega T)^2)`), the wind speed being `max(0, speed + gust)`; the\n";
    t += "turning current's direction is `direction + turn_rate t`. Both are documented in\n";
    t += "`sim::disturbance` and off by default.\n\n";
    t += &format!("Scenario `i` (0-based) runs with `simulation.seed = {seed} x 1000 + i + 1`, away from the\n");
    t += "evaluation seeds (1-5, 101-110) and the pretraining data's (1000-1399). Each scenario has\n";
    t += "a random stream of its own, so the first k of a larger draw are the same scenarios.\n\n";
    t += "## Files\n\n| file | set | special conditions | wind m/s | current m/s | wave N/s, rad/s |\n|---|---|---|---|---|---|\n";
    for (i, (name, s)) in scenarios.iter().enumerate() {
        let sp = Specials::of(s).names();
        let sp = if sp.is_empty() { "none".to_string() } else { sp.join(", ") };
        t += &format!(
            "| `{name}.toml` | {} | {sp} | {:?} | {:?} | {:?}, {:?} |\n",
            if i < TUNING { "tuning" } else { "scoring" },
            s.wind.speed,
            s.current.mean,
            s.waves.force_noise,
            s.waves.frequency
        );
    }
    t += "\nThe files are generated; `sim/tests/suite.rs` fails when they are stale. Rewrite them with\n\n";
    t += "```sh\nASV_BLESS=1 cargo test --release -p sim --test suite\n```\n\n";
    t += "`asv compare` and `asv track` take a file with `--scenario`. `asv compare` replaces the\n";
    t += "scenario's seed with `--first-seed` and the following ones; to run the file at its own\n";
    t += "seed, give that seed and one run:\n\n";
    if let Some((first, s)) = scenarios.get(TUNING) {
        t += &format!(
            "```sh\ncargo run --release --bin asv -- compare --scenario scenarios/suite/{first}.toml --first-seed {} --seeds 1\n```\n",
            s.simulation.seed
        );
    }
    t
}

/// Every file of the suite `draw(n, seed)`: `(file name, contents)` for each
/// scenario's TOML, `suite.toml` and `README.md`, in that order. Deterministic.
pub fn files(n: usize, seed: u64) -> Vec<(String, String)> {
    let scenarios = draw(n, seed);
    let mut out: Vec<(String, String)> = scenarios
        .iter()
        .enumerate()
        .map(|(i, (name, s))| (format!("{name}.toml"), render(i, n, seed, name, s)))
        .collect();
    out.push(("suite.toml".to_string(), index(&scenarios, seed)));
    out.push(("README.md".to_string(), readme(&scenarios, seed)));
    out
}

/// One scenario of a suite as [`load`] reads it.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Its name, e.g. `s01_gusty_wind`.
    pub name: String,
    /// Its file, relative to the suite's folder.
    pub file: String,
    /// Whether it belongs to the tuning set (the others are for scoring only).
    pub tuning: bool,
    /// Its special conditions (`gusty_wind`, `wave_drift`, `turning_current`, `thruster_loss`).
    pub conditions: Vec<String>,
    /// The scenario the file holds.
    pub scenario: Scenario,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IndexFile {
    #[allow(dead_code)]
    seed: u64,
    scenario: Vec<IndexEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IndexEntry {
    name: String,
    file: String,
    tuning: bool,
    #[serde(default)]
    conditions: Vec<String>,
}

/// Reads a suite: `DIR/suite.toml` and every scenario file it lists. Errors
/// point at the file, line and column (a name listed twice, at its second
/// `name`; a file outside the folder, at its `file`).
pub fn load(dir: &Path) -> Result<Vec<Entry>, ScenarioError> {
    let path = dir.join("suite.toml");
    let shown = path.display().to_string();
    let src = std::fs::read_to_string(&path).map_err(|source| ScenarioError::Io { path: shown.clone(), source })?;
    let at = |offset: usize, message: String| {
        let before = &src[..offset.min(src.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        ScenarioError::Invalid { file: shown.clone(), line, column, message }
    };
    let index: IndexFile =
        toml::from_str(&src).map_err(|e| at(e.span().map_or(0, |r| r.start), e.message().to_string()))?;
    // The i-th `[[scenario]]` table's `key`, for errors found after deserialising.
    let key_offset = |i: usize, key: &str| {
        let table = src.match_indices("[[scenario]]").nth(i).map_or(0, |m| m.0);
        src[table..].find(&format!("\n{key}")).map_or(table, |o| table + o + 1)
    };
    let mut entries: Vec<Entry> = Vec::with_capacity(index.scenario.len());
    for (i, e) in index.scenario.into_iter().enumerate() {
        if entries.iter().any(|x| x.name == e.name) {
            return Err(at(key_offset(i, "name"), format!("scenario `{}` is listed twice", e.name)));
        }
        let file = Path::new(&e.file);
        if file.components().count() != 1 || file.is_absolute() {
            return Err(at(key_offset(i, "file"), format!("`{}` must be a file name in the suite's folder", e.file)));
        }
        let scenario = Scenario::load(&dir.join(file))?;
        entries.push(Entry { name: e.name, file: e.file, tuning: e.tuning, conditions: e.conditions, scenario });
    }
    Ok(entries)
}
