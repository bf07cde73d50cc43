//! Bad maps and bad logs give errors that name the file, the line, and the key or
//! column, and say what was expected. The lines are counted by hand from the texts below.

use log_import::{import, ImportError, Map};

/// A valid map; line numbers are noted where the tests point at them.
const MAP: &str = r#"[time]
column = "t"
unit = "s"

[position]
north = { column = "n", unit = "m" }
east = { column = "e", unit = "m" }

[heading]
column = "hdg"
unit = "deg"

[velocity]
u = { column = "u", unit = "kn" }

[[thruster]]
column = "f"
unit = "N"
"#;

/// A valid log of 30 rows at 0.1 s.
fn log() -> String {
    let mut s = String::from("t,n,e,hdg,u,f\n");
    for i in 0..30 {
        let t = i as f64 * 0.1;
        s.push_str(&format!("{t:.1},{:.3},{:.3},{},1.0,2.0\n", t, 0.5 * t, 10.0 + t));
    }
    s
}

fn map_error(src: &str) -> String {
    match Map::parse(src, "MAP.toml") {
        Ok(_) => panic!("accepted:\n{src}"),
        Err(e) => e.to_string(),
    }
}

fn log_error(map: &str, log: &str) -> String {
    let map = Map::parse(map, "MAP.toml").unwrap_or_else(|e| panic!("{e}"));
    match import(&map, log.as_bytes(), "RAW.csv") {
        Ok(_) => panic!("accepted:\n{log}"),
        Err(e) => e.to_string(),
    }
}

fn assert_has(message: &str, parts: &[&str]) {
    for p in parts {
        assert!(message.contains(p), "{message:?} lacks {p:?}");
    }
}

#[test]
fn the_valid_pair_imports() {
    let map = Map::parse(MAP, "MAP.toml").unwrap();
    let out = import(&map, log().as_bytes(), "RAW.csv").unwrap();
    assert_eq!(out.recordings.len(), 1);
    assert_eq!(out.recordings[0].samples.len(), 30);
    let q = out.recordings[0].samples[10].q;
    // 1 kn = 1852/3600 m/s; heading 11 deg.
    assert!((q[3] - 1852.0 / 3600.0).abs() < 1e-12);
    assert!((q[2] - 11f64.to_radians()).abs() < 1e-12);
}

#[test]
fn bad_maps_are_located() {
    let cases: &[(&str, &str, &[&str])] = &[
        // A unit that is not one of the quantity's.
        (
            "unit = \"deg\"\n\n[velocity]",
            "unit = \"degrees\"\n\n[velocity]",
            &["MAP.toml:11:", "key heading.unit", "\"deg\", \"rad\"", "\"degrees\""],
        ),
        (
            "u = { column = \"u\", unit = \"kn\" }",
            "u = { column = \"u\", unit = \"knots\" }",
            &["MAP.toml:14:", "key velocity.u.unit", "\"kn\"", "\"knots\""],
        ),
        // A misspelt key (the TOML parser's message, at its line).
        ("unit = \"s\"", "unti = \"s\"", &["MAP.toml:3:", "key time.unti", "unknown field"]),
        // A wrong type.
        ("column = \"f\"", "column = 3", &["MAP.toml:17:", "key thruster[1].column", "expected a string"]),
        // Scale not finite.
        (
            "u = { column = \"u\", unit = \"kn\" }",
            "u = { column = \"u\", unit = \"kn\", scale = nan }",
            &["MAP.toml:14:", "key velocity.u.scale", "expected a finite number"],
        ),
        // Mixed position kinds.
        (
            "east = { column = \"e\", unit = \"m\" }",
            "latitude = { column = \"e\", unit = \"deg\" }",
            &["MAP.toml:5:", "key position", "latitude", "north"],
        ),
        // A heading convention that does not exist.
        (
            "unit = \"deg\"\n\n[velocity]",
            "unit = \"deg\"\nconvention = \"ned\"\n\n[velocity]",
            &["MAP.toml:12:", "key heading.convention", "\"compass\" or \"enu\""],
        ),
        // rpm without a propeller map.
        ("unit = \"N\"", "unit = \"rpm\"", &["MAP.toml:18:", "key thruster[1]", "propeller map"]),
        // A propeller table that is not increasing.
        (
            "unit = \"N\"",
            "unit = \"percent\"\ntable = [[0.0, 0.0],\n  [-10.0, 1.0]]",
            &["MAP.toml:20:", "key thruster[1].table", "point 2", "strictly increasing"],
        ),
        // A negative step.
        ("[position]", "[resample]\ndt = -0.1\n\n[position]", &["MAP.toml:6:", "key resample.dt", "positive", "-0.1"]),
        // max_gap below dt.
        (
            "[position]",
            "[resample]\ndt = 0.5\nmax_gap = 0.2\n\n[position]",
            &["MAP.toml:7:", "key resample.max_gap", "at least"],
        ),
        // A delimiter of two characters.
        ("[time]", "[log]\ndelimiter = \";;\"\n\n[time]", &["MAP.toml:2:", "key log.delimiter", "one character"]),
        // No thruster.
        (
            "[[thruster]]\ncolumn = \"f\"\nunit = \"N\"\n",
            "",
            &["MAP.toml:1:", "key thruster", "at least one [[thruster]]"],
        ),
        // An origin with north/east positions.
        (
            "[heading]",
            "origin = { latitude = 1.0, longitude = 2.0 }\n\n[heading]",
            &["MAP.toml:9:", "key position.origin"],
        ),
        // Not TOML at all.
        ("[time]", "[time", &["MAP.toml:1:"]),
        // iso8601 with a scale.
        ("unit = \"s\"", "unit = \"iso8601\"\nscale = 2.0", &["MAP.toml:4:", "key time", "iso8601"]),
    ];
    for (from, to, parts) in cases {
        assert!(MAP.contains(from), "{from:?}");
        let src = MAP.replacen(from, to, 1);
        let m = map_error(&src);
        eprintln!("{m}");
        assert_has(&m, parts);
    }
}

#[test]
fn missing_columns_name_the_map_line_and_suggest() {
    let src = MAP.replace("column = \"hdg\"", "column = \"heading\"");
    let renamed = log().replacen("t,n,e,hdg,u,f", "t,n,e,Heading_deg,u,f", 1);
    let m = log_error(&src, &renamed.replacen("Heading_deg", "headin", 1));
    eprintln!("{m}");
    assert_has(
        &m,
        &[
            "MAP.toml:10:",
            "key heading.column",
            "'heading'",
            "RAW.csv's header (line 1)",
            "did you mean 'headin'?",
            "\"t\", \"n\"",
        ],
    );
    // Nothing close: no suggestion, but the names found.
    let m = log_error(&src, &renamed.replacen("Heading_deg", "zzz", 1));
    assert!(!m.contains("did you mean"), "{m}");
    assert_has(&m, &["\"zzz\""]);
    // A column named twice is ambiguous.
    let m = log_error(MAP, &log().replacen("t,n,e,hdg,u,f", "t,n,e,hdg,u,hdg", 1));
    assert_has(&m, &["MAP.toml:10:", "key heading.column", "named twice", "fields 4 and 6"]);
}

#[test]
fn bad_logs_are_located() {
    let good = log();
    let lines: Vec<&str> = good.lines().collect();
    // Line 6 of the file is lines[5].
    let with_line = |n: usize, text: &str| {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        l[n - 1] = text.to_owned();
        l.join("\n") + "\n"
    };
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            with_line(6, "0.5,0.5,0.25,x10.5,1.0,2.0"),
            vec!["RAW.csv:6:", "column 'hdg'", "expected a number", "\"x10.5\""],
        ),
        (
            with_line(7, "0.6,0.6,0.3,10.6,inf,2.0"),
            vec!["RAW.csv:7:", "column 'u'", "expected a finite number", "\"inf\""],
        ),
        (with_line(8, "0.7,0.7,0.35,10.7,1.0"), vec!["RAW.csv:8:", "found 5 fields, expected 6"]),
        (with_line(9, "0.8,0.8,\"0.4,10.8,1.0,2.0"), vec!["RAW.csv:9:", "quoted field is not closed"]),
        (with_line(10, "abc,0.9,0.45,10.9,1.0,2.0"), vec!["RAW.csv:10:", "column 't'", "expected a number"]),
        (with_line(11, "1.0,1e308,0.5,11.0,1.0,2.0"), vec!["RAW.csv:1", "v at t = ", "not a finite number"]),
        (String::new(), vec!["RAW.csv:", "no header"]),
        ("t,n,e,hdg,u,f\n0,0,0,0,0,0\n".to_string(), vec!["RAW.csv:", "at least two"]),
    ];
    for (log, parts) in cases {
        let m = log_error(MAP, &log);
        eprintln!("{m}");
        assert_has(&m, &parts);
    }
    // A huge value times a scale that overflows: located at its row.
    let scaled =
        MAP.replace("u = { column = \"u\", unit = \"kn\" }", "u = { column = \"u\", unit = \"kn\", scale = 1e300 }");
    let m = log_error(&scaled, &with_line(12, "1.1,1.1,0.55,11.1,1e10,2.0"));
    assert_has(&m, &["RAW.csv:12:", "column 'u'", "not a finite number"]);
    // ISO-8601 garbage.
    let iso = MAP.replace("unit = \"s\"", "unit = \"iso8601\"");
    let m = log_error(&iso, "t,n,e,hdg,u,f\n2026-01-01T00:00:00Z,0,0,0,0,0\n2026-13-01T00:00:00Z,0,0,0,0,0\n");
    assert_has(&m, &["RAW.csv:3:", "column 't'", "ISO-8601", "2026-13-01"]);
    // A latitude out of range (lat and lon swapped, say).
    let geo = MAP
        .replace("north = { column = \"n\", unit = \"m\" }", "latitude = { column = \"n\", unit = \"deg\" }")
        .replace("east = { column = \"e\", unit = \"m\" }", "longitude = { column = \"e\", unit = \"deg\" }");
    let m = log_error(&geo, &with_line(5, "0.3,120.0,10.0,10.3,1.0,2.0"));
    assert_has(&m, &["RAW.csv:5:", "column 'n'", "latitude within +-90 deg"]);
    // A command outside the propeller table.
    let table = MAP.replace("unit = \"N\"", "unit = \"percent\"\ntable = [[-100.0, -5.0], [100.0, 5.0]]");
    let m = log_error(&table, &with_line(4, "0.2,0.2,0.1,10.2,1.0,101"));
    assert_has(&m, &["RAW.csv:4:", "column 'f'", "[-100, 100]", "\"101\""]);
    // Too short after a gap everywhere.
    let m = log_error(MAP, "t,n,e,hdg,u,f\n0,0,0,0,0,0\n1,0,0,0,0,0\n2,0,0,0,0,0\n");
    assert_has(&m, &["RAW.csv:", "no stretch of at least 10 samples"]);
}

#[test]
fn a_dt_far_below_the_log_step_is_refused_not_allocated() {
    let src = MAP.replace("[position]", "[resample]\ndt = 1e-9\nmax_gap = 1.0\n\n[position]");
    let map = Map::parse(&src, "MAP.toml").unwrap();
    let e = import(&map, log().as_bytes(), "RAW.csv").unwrap_err();
    assert!(matches!(e, ImportError::Data { .. }), "{e}");
    assert!(e.to_string().contains("larger resample.dt"), "{e}");
}

#[test]
fn lenient_where_loggers_differ() {
    // Comments, a BOM, CRLF, quotes, blank lines, holes (multi-rate) and nan.
    let src = MAP.replace("[time]", "[log]\ncomment = \"#\"\ndelimiter = \";\"\n\n[time]");
    let map = Map::parse(&src, "MAP.toml").unwrap();
    let mut log = String::from("\u{feff}# logger v2\r\n\"t\";n;e;hdg;u;f\r\n");
    for i in 0..30 {
        let t = i as f64 * 0.1;
        let u = if i % 4 == 1 {
            String::new()
        } else if i % 4 == 3 {
            "NaN".into()
        } else {
            "1.0".into()
        };
        log.push_str(&format!("{t:.1}; \"{:.3}\" ;{:.3};{};{u};2.0\r\n", t, 0.5 * t, 10.0 + t));
        if i == 12 {
            log.push_str("\r\n# a note\r\n");
        }
    }
    let out = import(&map, log.as_bytes(), "RAW.csv").unwrap_or_else(|e| panic!("{e}"));
    // u has values at even rows up to row 28 (t = 2.8 s): the segment ends there.
    assert_eq!(out.recordings[0].samples.len(), 29, "{}", out.summary);
    assert_eq!(out.summary.rows_read, 30);
}
