//! Fuzzing the importer: random bytes and random mutations (the shared edits of
//! `tests/tests/mutate`) of valid logs and maps must give recordings that the strict
//! recording reader accepts back, or an error that names the file and, where it names a
//! line, a line the file has. Never a panic, never a hang.

#[path = "../../tests/tests/mutate/mod.rs"]
mod mutate;

use log_import::{import, ImportError, Map};
use mutate::{apply, config, edits, line_count, Watchdog};
use proptest::prelude::*;
use proptest::test_runner::{TestCaseError, TestRunner};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(600);

/// A lat/lon log with ISO-8601 stamps, holes and a text column, and its map.
fn geo_seed() -> (String, Vec<u8>) {
    let map = r##"[log]
comment = "#"

[time]
column = "when"
unit = "iso8601"

[resample]
dt = 0.2

[position]
latitude = { column = "lat", unit = "deg" }
longitude = { column = "lon", unit = "deg" }

[heading]
column = "hdg"
unit = "deg"

[velocity]
u = { column = "sog", unit = "kn" }

[[thruster]]
column = "rpm"
unit = "rpm"
quadratic = { forward = 2e-4, reverse = 1e-4 }

[[thruster]]
column = "pct"
unit = "percent"
table = [[-100, -5], [0, 0], [100, 8]]
"##;
    let mut log = String::from("# exported\nwhen,lat,lon,hdg,sog,rpm,pct,note\n");
    for i in 0..40 {
        let t = i as f64 * 0.1;
        let sog = if i % 5 == 3 { String::new() } else { format!("{:.3}", 2.0 + 0.1 * t) };
        log.push_str(&format!(
            "2026-06-01T10:00:{:02}.{:03}Z,{:.8},{:.8},{:.2},{sog},{:.1},{:.1},\"a, b\"\n",
            i / 10,
            (i % 10) * 100,
            63.4 + 1e-5 * t,
            10.4 + 2e-5 * t,
            (350.0 + 5.0 * t) % 360.0,
            100.0 * (0.3 * t).sin(),
            50.0 * (0.2 * t).cos()
        ));
    }
    (map.to_string(), log.into_bytes())
}

/// A north/east log in seconds with a `;` delimiter and derived velocities, and its map.
fn local_seed() -> (String, Vec<u8>) {
    let map = r#"[log]
delimiter = ";"

[time]
column = "t"
unit = "ms"

[position]
north = { column = "x", unit = "m" }
east = { column = "y", unit = "m" }

[heading]
column = "yaw"
unit = "rad"
convention = "enu"

[[thruster]]
column = "f"
unit = "N"
"#;
    let mut log = String::from("t;x;y;yaw;f\r\n");
    for i in 0..25 {
        let t = i * 100 + if i % 2 == 0 { 3 } else { -4 };
        log.push_str(&format!(
            "{t};{:.3};{:.3};{:.4};{:.2}\r\n",
            0.01 * t as f64,
            0.5,
            1.0 + 0.01 * i as f64,
            i as f64
        ));
    }
    (map.to_string(), log.into_bytes())
}

/// Checks one import's outcome.
fn check(map_src: &str, log: &[u8]) -> Result<(), TestCaseError> {
    let map = match Map::parse(map_src, "MAP.toml") {
        Ok(m) => m,
        Err(e) => return check_error(&e, map_src.as_bytes(), log),
    };
    match import(&map, log, "RAW.csv") {
        Ok(out) => {
            prop_assert_eq!(out.recordings.len(), out.summary.segments.len());
            for rec in &out.recordings {
                prop_assert_eq!(rec.nu(), map.thrusters.len());
                // The shared strict checks: what was imported reads back as a recording.
                let mut csv = Vec::new();
                rec.write_csv(&mut csv).unwrap();
                let back = sim::recording::Recording::read_csv(csv.as_slice(), "back.csv");
                prop_assert!(back.is_ok(), "{:?}", back.err().map(|e| e.to_string()));
            }
            Ok(())
        }
        Err(e) => check_error(&e, map_src.as_bytes(), log),
    }
}

fn check_error(e: &ImportError, map: &[u8], log: &[u8]) -> Result<(), TestCaseError> {
    let message = e.to_string();
    let located = |prefix: &str, line: usize, text: &[u8]| -> Result<(), TestCaseError> {
        prop_assert!(message.starts_with(&format!("{prefix}:{line}: ")), "{}", message);
        prop_assert!(line >= 1 && line <= line_count(text), "line {} of {}: {}", line, line_count(text), message);
        Ok(())
    };
    match e {
        ImportError::Io { .. } => return Err(TestCaseError::fail(format!("I/O error from memory: {message}"))),
        ImportError::Map { line, .. } | ImportError::MissingColumn { line, .. } => located("MAP.toml", *line, map)?,
        ImportError::Log { line, .. } => located("RAW.csv", *line, log)?,
        ImportError::Data { .. } => prop_assert!(message.starts_with("RAW.csv: "), "{}", message),
    }
    Ok(())
}

#[test]
fn seeds_import() {
    for (map, log) in [geo_seed(), local_seed()] {
        let m = Map::parse(&map, "MAP.toml").unwrap_or_else(|e| panic!("{e}"));
        let out = import(&m, &log, "RAW.csv").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out.recordings.len(), 1, "{}", out.summary);
    }
}

/// 3000 mutated logs under their valid maps, 1-6 edits each.
#[test]
fn log_mutations() {
    let _w = Watchdog::new("log_mutations", LIMIT);
    let seeds = [geo_seed(), local_seed()];
    let mut runner = TestRunner::new(config(3000));
    runner.run(&(0..seeds.len(), edits(6)), |(s, e)| check(&seeds[s].0, &apply(&seeds[s].1, &e))).unwrap();
}

/// 3000 mutated maps over their valid logs, 1-6 edits each.
#[test]
fn map_mutations() {
    let _w = Watchdog::new("map_mutations", LIMIT);
    let seeds = [geo_seed(), local_seed()];
    let mut runner = TestRunner::new(config(3000));
    runner
        .run(&(0..seeds.len(), edits(6)), |(s, e)| {
            let map = String::from_utf8_lossy(&apply(seeds[s].0.as_bytes(), &e)).into_owned();
            check(&map, &seeds[s].1)
        })
        .unwrap();
}

/// 1000 random byte strings as logs and as maps.
#[test]
fn random_bytes() {
    let _w = Watchdog::new("random_bytes", LIMIT);
    let (map, _) = local_seed();
    let mut runner = TestRunner::new(config(1000));
    runner
        .run(&prop::collection::vec(any::<u8>(), 0..400), |bytes| {
            check(&map, &bytes)?;
            check(&String::from_utf8_lossy(&bytes), &local_seed().1)
        })
        .unwrap();
}

/// 1000 logs of random rows: fields of numbers of any size, NaN, empty, junk, under the
/// local seed's header, in random order of time.
#[test]
fn random_rows() {
    let _w = Watchdog::new("random_rows", LIMIT);
    let (map, _) = local_seed();
    let field = prop_oneof![
        4 => (-1e4f64..1e4).prop_map(|v| format!("{v}")),
        2 => prop::sample::select(mutate::NUMBERS.to_vec()).prop_map(str::to_string),
        1 => "[ -~]{0,6}",
    ];
    let row = prop::collection::vec(field, 4..7).prop_map(|f| f.join(";"));
    let mut runner = TestRunner::new(config(1000));
    runner
        .run(&prop::collection::vec(row, 0..60), |rows| {
            let log = format!("t;x;y;yaw;f\n{}\n", rows.join("\n"));
            check(&map, log.as_bytes())
        })
        .unwrap();
}
