//! The held-out suite `scenarios/suite/`: the checked-in files are what the
//! generator writes (rewritten with `ASV_BLESS=1`), they read back to the drawn
//! scenarios, the draws lie in the documented ranges (the numbers of issue 22,
//! written here independently of the generator's constants), and every special
//! condition acts in the simulator as its file says.

use sim::scenario::{Scenario, Simulator};
use sim::suite::{self, Specials};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn suite_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/suite")
}

/// The generated files, written to a fresh temporary folder and read back.
fn regenerate() -> (PathBuf, Vec<(String, String)>) {
    let dir = std::env::temp_dir().join(format!("asv-suite-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let files = suite::files(suite::SIZE, suite::SEED);
    for (name, text) in &files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let read: Vec<(String, String)> =
        files.iter().map(|(name, _)| (name.clone(), std::fs::read_to_string(dir.join(name)).unwrap())).collect();
    (dir, read)
}

/// The checked-in files equal the generator's output byte for byte, and the
/// folder holds nothing else; `ASV_BLESS=1` rewrites them (and removes stale ones).
#[test]
fn the_checked_in_suite_is_fresh() {
    let (tmp, files) = regenerate();
    let dir = suite_dir();
    let expected: BTreeSet<String> = files.iter().map(|f| f.0.clone()).collect();
    if std::env::var("ASV_BLESS").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(&dir).unwrap();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let name = entry.unwrap().file_name().to_string_lossy().into_owned();
            if name.ends_with(".toml") && !expected.contains(&name) {
                std::fs::remove_file(dir.join(&name)).unwrap();
            }
        }
        for (name, text) in &files {
            std::fs::write(dir.join(name), text).unwrap();
        }
        eprintln!("wrote {} files to {}", files.len(), dir.display());
    }
    let mut stale = Vec::new();
    for (name, text) in &files {
        match std::fs::read(dir.join(name)) {
            Ok(bytes) if bytes == text.as_bytes() => {}
            _ => stale.push(name.clone()),
        }
    }
    let present: BTreeSet<String> = std::fs::read_dir(&dir)
        .map(|d| d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    let extra: Vec<&String> = present.difference(&expected).collect();
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(
        stale.is_empty() && extra.is_empty(),
        "scenarios/suite is stale: {stale:?} differ or are missing, {extra:?} should not be there; \
         rewrite with `ASV_BLESS=1 cargo test --release -p sim --test suite`"
    );
}

/// Generating is a pure function of `(n, seed)`; each scenario depends only on
/// its index, so a shorter draw is the start of a longer one; another seed draws
/// other conditions.
#[test]
fn the_draw_is_deterministic_and_prefix_stable() {
    assert_eq!(suite::files(24, 22), suite::files(24, 22));
    let long = suite::draw(30, 22);
    assert_eq!(suite::draw(4, 22)[..], long[..4]);
    assert_eq!(suite::draw(24, 22)[..], long[..24]);
    let other = suite::draw(24, 23);
    assert!(other.iter().zip(&long).all(|(a, b)| a.0 == b.0 && a.1.wind.speed != b.1.wind.speed));
    let names: BTreeSet<&String> = long.iter().map(|(n, _)| n).collect();
    assert_eq!(names.len(), long.len(), "unique names");
}

/// `suite::load` reads the checked-in suite back to exactly the drawn scenarios,
/// with the tuning set s01-s04 flagged, and every file on its own through
/// `Scenario::load` too.
#[test]
fn the_files_read_back_to_the_drawn_scenarios() {
    let dir = suite_dir();
    let entries = suite::load(&dir).unwrap();
    let drawn = suite::draw(suite::SIZE, suite::SEED);
    assert_eq!(entries.len(), 24);
    for (i, (e, (name, s))) in entries.iter().zip(&drawn).enumerate() {
        assert_eq!(&e.name, name);
        assert_eq!(e.file, format!("{name}.toml"));
        assert_eq!(&e.scenario, s, "{name}");
        assert_eq!(Scenario::load(&dir.join(&e.file)).unwrap(), *s);
        assert_eq!(e.tuning, i < 4, "{name}: s01-s04 are the tuning set, s05-s24 score only");
        assert_eq!(e.conditions, Specials::of(s).names(), "{name}");
        assert!(name.starts_with(&format!("s{:02}_", i + 1)), "{name}");
    }
    assert_eq!(entries[0].name, "s01_gusty_wind");
    // The tuning set has each special once.
    let tuning: Vec<Vec<String>> = entries.iter().filter(|e| e.tuning).map(|e| e.conditions.clone()).collect();
    assert_eq!(tuning, [["gusty_wind"], ["wave_drift"], ["turning_current"], ["thruster_loss"]]);
}

/// Errors in `suite.toml` are located like a scenario's.
#[test]
fn a_bad_suite_index_is_located() {
    let dir = std::env::temp_dir().join(format!("asv-suite-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("a.toml"), "[noise]\nenabled = true\n").unwrap();
    let cases = [
        ("seed = 1\n[[scenario]]\nname = \"a\"\nfile = \"a.toml\"\ntuning = 1\n", "suite.toml:5:10:"),
        (
            "seed = 1\n[[scenario]]\nname = \"a\"\nfile = \"a.toml\"\ntuning = true\n[[scenario]]\nname = \"a\"\nfile = \"a.toml\"\ntuning = false\n",
            "suite.toml:7:1:",
        ),
        ("seed = 1\n[[scenario]]\nname = \"a\"\nfile = \"../a.toml\"\ntuning = true\n", "suite.toml:4:1:"),
        ("seed = 1\n[[scenario]]\nname = \"a\"\nfile = \"a.toml\"\ntunning = true\n", "suite.toml:5:1:"),
    ];
    for (src, location) in cases {
        std::fs::write(dir.join("suite.toml"), src).unwrap();
        let e = suite::load(&dir).unwrap_err().to_string();
        assert!(e.contains(location), "{e}");
    }
    // A bad scenario file is located in that file.
    std::fs::write(dir.join("suite.toml"), "seed = 1\n[[scenario]]\nname = \"a\"\nfile = \"a.toml\"\ntuning = true\n")
        .unwrap();
    assert_eq!(suite::load(&dir).unwrap().len(), 1);
    std::fs::write(dir.join("a.toml"), "[wind]\ngust_intensity = -1.0\n").unwrap();
    let e = suite::load(&dir).unwrap_err().to_string();
    assert!(e.contains("a.toml:2:1:") && e.contains("gust_intensity"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every scenario of large draws (three seeds, 300 scenarios) lies in the ranges
/// of issue 22, keeps the paper's vessel, reference and timing, has sensor
/// noise on, and the specials come in the documented cycle.
#[test]
fn draws_lie_in_the_documented_ranges() {
    let pi = std::f64::consts::PI;
    let paper = Scenario::paper();
    let inside = |x: f64, lo: f64, hi: f64| (lo..=hi).contains(&x);
    for seed in [22, 1, 987_654_321] {
        let drawn = suite::draw(100, seed);
        let mut count = [0usize; 4];
        for (i, (name, s)) in drawn.iter().enumerate() {
            assert!(s.noise.enabled && s.noise == sim::scenario::NoiseParams { enabled: true, ..paper.noise.clone() });
            assert_eq!((&s.vessel, &s.reference), (&paper.vessel, &paper.reference), "{name}");
            let t = &s.simulation;
            assert_eq!((t.dt, t.duration, t.convergence_time, t.substeps), (0.1, 180.0, 20.0, 10), "{name}");
            assert_eq!(t.seed, seed.wrapping_mul(1000) + i as u64 + 1);
            assert!(inside(s.wind.speed, 0.0, 8.0), "{name}: wind {}", s.wind.speed);
            assert!(inside(s.waves.force_noise, 0.5, 3.0), "{name}");
            assert!(inside(s.waves.frequency, 1.5, 2.5), "{name}");
            assert!(inside(s.current.mean, 0.0, 0.2), "{name}");
            assert!(s.current.limits[0] == 0.0 && s.current.limits[1] >= 2.0 * s.current.mean - 1e-12);
            for d in [s.wind.direction, s.waves.direction, s.current.direction] {
                assert!((-pi..pi).contains(&d), "{name}: direction {d}");
            }
            let sp = Specials::of(s);
            assert_eq!(sp, suite::PATTERN[i % 12].1, "{name}");
            if sp.gusts {
                assert!(inside(s.wind.gust_intensity, 0.5, 1.5) && inside(s.wind.gust_time_constant, 2.0, 10.0));
                count[0] += 1;
            } else {
                assert_eq!((s.wind.gust_intensity, s.wind.gust_time_constant), (0.0, paper.wind.gust_time_constant));
            }
            if sp.drift {
                assert!(inside(s.waves.force_drift_noise, 0.05, 0.15) && s.waves.moment_drift_noise > 0.0);
                count[1] += 1;
            } else {
                assert_eq!(s.waves.moment_drift_noise, 0.0);
            }
            if sp.turn {
                assert!(inside(s.current.turn_rate.abs(), 0.005, 0.015), "{name}");
                count[2] += 1;
            }
            if sp.loss {
                assert_eq!(s.changes.len(), 1);
                let c = &s.changes[0];
                let e = c.efficiency.as_ref().unwrap().values(4);
                assert!(inside(c.at, 60.0, 120.0), "{name}: at {}", c.at);
                assert_eq!(e.iter().filter(|&&x| x == 0.6).count(), 1, "{name}: {e:?}");
                assert_eq!(e.iter().filter(|&&x| x == 1.0).count(), 3, "{name}: {e:?}");
                assert!(c.current_mean.is_none() && c.wind_speed.is_none() && c.current_direction.is_none());
                count[3] += 1;
            } else {
                assert!(s.changes.is_empty());
            }
        }
        // Each special in half of the cycle's twelve (alone, in three pairs, in all four... ).
        assert!(count.iter().all(|&c| c >= 40), "{count:?}");
    }
    // Over many draws the turn goes both ways and the failing thruster is any of the four.
    let drawn = suite::draw(400, 5);
    let signs: BTreeSet<bool> =
        drawn.iter().filter(|d| d.1.current.turn_rate != 0.0).map(|d| d.1.current.turn_rate > 0.0).collect();
    assert_eq!(signs.len(), 2);
    let failing: BTreeSet<usize> = drawn
        .iter()
        .flat_map(|d| {
            d.1.changes
                .iter()
                .filter_map(|c| c.efficiency.as_ref())
                .map(|e| e.values(4).iter().position(|&x| x == 0.6).unwrap())
        })
        .collect();
    assert_eq!(failing.len(), 4);
}

/// The shipped suite's specials act in the simulator over the 180 s: gusts make
/// the wind speed wander with about their standard deviation, the wave drift
/// moves away from its start, the current's direction after 180 s is
/// `direction + turn_rate 180`, and the failing thruster delivers 60 % of its
/// command from its time on; a scenario without a special shows none of it.
#[test]
fn the_specials_act_as_their_files_say() {
    let command = [1.0, 1.2, -0.8, 0.6];
    for e in suite::load(&suite_dir()).unwrap() {
        let s = &e.scenario;
        let sp = Specials::of(s);
        let mut world = Simulator::new(s, [0.0; 6]);
        let mut speeds = Vec::new();
        let steps = (s.simulation.duration / s.simulation.dt).round() as usize;
        for k in 0..steps {
            let _ = world.measure();
            world.step(&command);
            speeds.push(world.disturbances.wind_speed());
            let t = k as f64 * s.simulation.dt;
            let expected = match s.changes.first() {
                Some(c) if t >= c.at - 1e-9 => {
                    let eff = c.efficiency.as_ref().unwrap();
                    std::array::from_fn(|i| eff.get(i) * command[i])
                }
                _ => command,
            };
            assert_eq!(world.vessel.thrust, expected, "{}: thrust at {t} s", e.name);
        }
        let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
        let sd = (speeds.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / speeds.len() as f64).sqrt();
        if sp.gusts {
            // 180 s is 18-90 time constants: the sample spread is within a factor of 2
            // of sigma, and above a quarter of it unless the clip at 0 bites (light wind).
            let sigma = s.wind.gust_intensity;
            let clipped = speeds.contains(&0.0);
            assert!(sd < 2.0 * sigma && (clipped || sd > 0.25 * sigma), "{}: gust spread {sd} vs {sigma}", e.name);
            assert!(sd > 0.1 * sigma, "{}: gusts hardly act ({sd})", e.name);
        } else {
            assert!(speeds.iter().all(|&v| v == s.wind.speed), "{}: a steady wind", e.name);
        }
        let drift = world.disturbances.wave_drift();
        if sp.drift {
            assert!(drift[0] != s.waves.force_drift && drift[1] != s.waves.moment_drift, "{}", e.name);
        } else {
            assert_eq!(drift, [s.waves.force_drift, s.waves.moment_drift], "{}", e.name);
        }
        let turned = world.disturbances.current_direction() - s.current.direction;
        let expected = s.current.turn_rate * s.simulation.duration;
        assert!((turned - expected).abs() < 1e-9, "{}: turned {turned} rad, expected {expected}", e.name);
        assert_eq!(sp.turn, expected != 0.0);
    }
}
