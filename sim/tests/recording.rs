//! The recording format: bit-exact round trips and one test per error class, each
//! checking the variant and that the message points at the right line and column.

use rand::{Rng, SeedableRng};
use sim::recording::{columns, Recording, RecordingError, Sample, COLUMNS, MIN_ROWS};
use std::path::PathBuf;

const HEADER: &str = "t,x,y,psi,u,v,r,f1,f2,f3,f4";

/// A valid file body: `rows` rows at dt = 0.1 starting at t = 0 (no header).
fn rows(n: usize) -> Vec<String> {
    (0..n).map(|k| format!("{:?},1,2,0.5,1.5,-0.1,0.01,10,10,-5,5", k as f64 * 0.1)).collect()
}

/// A file: `header`, then `rows`, each line ending in `\n`.
fn file(header: &str, rows: &[String]) -> String {
    let mut s = format!("{header}\n");
    for r in rows {
        s.push_str(r);
        s.push('\n');
    }
    s
}

fn read(text: &str) -> Result<Recording, RecordingError> {
    Recording::read_csv(text.as_bytes(), "log.csv")
}

/// Reads `text`, expecting an error, and returns it with its message.
fn read_err(text: &str) -> (RecordingError, String) {
    let e = read(text).expect_err("expected the file to be rejected");
    let msg = e.to_string();
    assert!(msg.starts_with("log.csv: "), "message does not name the file: {msg}");
    (e, msg)
}

/// Replaces field `col` of row `row` (0-based data row) with `value`.
fn with_field(mut body: Vec<String>, row: usize, col: usize, value: &str) -> Vec<String> {
    let mut fields: Vec<String> = body[row].split(',').map(str::to_owned).collect();
    fields[col] = value.to_owned();
    body[row] = fields.join(",");
    body
}

fn awkward_samples() -> Vec<Sample> {
    let awkward = [
        1e-300,
        -0.0,
        0.1,
        1e300,
        -1.7976931348623157e308,
        5e-324,
        1.0 / 3.0,
        std::f64::consts::PI,
        123_456_789.123_456_79,
        -2.2250738585072014e-308,
    ];
    (0..12)
        .map(|k| Sample {
            t: 1000.0 + k as f64 * 0.1,
            q: std::array::from_fn(|i| awkward[(k + i) % awkward.len()]),
            f: (0..4).map(|i| -awkward[(k + 2 * i + 1) % awkward.len()]).collect(),
        })
        .collect()
}

fn bits(r: &Recording) -> Vec<u64> {
    r.samples
        .iter()
        .flat_map(|s| std::iter::once(s.t).chain(s.q).chain(s.f.iter().copied()))
        .map(f64::to_bits)
        .collect()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn round_trip_is_bit_exact() {
    let rec = Recording::new(awkward_samples()).unwrap();
    let mut out = Vec::new();
    rec.write_csv(&mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.starts_with(&format!("{HEADER}\n")));
    // Shortest round-trip formatting, and the sign of zero survives.
    assert!(text.contains(",1e-300,") && text.contains(",-0.0,") && text.contains(",0.1,"), "{text}");
    let back = read(&text).unwrap();
    assert_eq!(bits(&back), bits(&rec));
    assert_eq!(back.dt.to_bits(), rec.dt.to_bits());
    assert_eq!(back, rec);
    // Writing again gives the same bytes.
    let mut again = Vec::new();
    back.write_csv(&mut again).unwrap();
    assert_eq!(String::from_utf8(again).unwrap(), text);
}

#[test]
fn save_and_load_round_trip_and_leave_no_temporary_file() {
    let dir = temp_dir("recording_save");
    let path = dir.join("run.csv");
    std::fs::write(&path, "old contents").unwrap();
    let rec = Recording::new(awkward_samples()).unwrap();
    rec.save(&path).unwrap();
    let back = Recording::load(&path).unwrap();
    assert_eq!(bits(&back), bits(&rec));
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("run.csv")]);
}

#[test]
fn new_infers_dt_and_validates_like_the_reader() {
    let samples = awkward_samples();
    let rec = Recording::new(samples.clone()).unwrap();
    assert_eq!(rec.dt, samples[1].t - samples[0].t);
    assert!(rec.extra_columns.is_empty());
    assert!((rec.duration() - 1.1).abs() < 1e-9, "{}", rec.duration());

    let mut samples = awkward_samples();
    samples[5].t += 0.05;
    match Recording::new(samples).unwrap_err() {
        RecordingError::IrregularStep { line, .. } => assert_eq!(line, 7),
        e => panic!("wrong error: {e}"),
    }
    let mut samples = awkward_samples();
    samples[3].q[2] = f64::NAN;
    let e = Recording::new(samples).unwrap_err();
    assert!(matches!(&e, RecordingError::NonFinite { line: 5, column, .. } if column == "psi"), "{e}");
    let e = Recording::new(awkward_samples()[..MIN_ROWS - 1].to_vec()).unwrap_err();
    assert!(matches!(e, RecordingError::TooFewRows { found: 9, needed: 10, .. }), "{e}");
}

#[test]
fn io_error_names_the_file() {
    let dir = temp_dir("recording_io");
    let path = dir.join("missing.csv");
    let e = Recording::load(&path).unwrap_err();
    assert!(matches!(e, RecordingError::Io { .. }), "{e}");
    assert!(e.to_string().contains("missing.csv"), "{e}");

    // A failure in the middle of a stream is an I/O error too, not a format error.
    struct Failing(usize);
    impl std::io::Read for Failing {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.0 == 0 {
                return Err(std::io::Error::other("cable unplugged"));
            }
            self.0 -= 1;
            let line = b"t,x,y,psi,u,v,r,f1,f2,f3,f4\n";
            buf[..line.len()].copy_from_slice(line);
            Ok(line.len())
        }
    }
    let e = Recording::read_csv(Failing(1), "serial").unwrap_err();
    assert!(matches!(e, RecordingError::Io { .. }), "{e}");
    assert!(e.to_string().starts_with("serial: ") && e.to_string().contains("cable unplugged"), "{e}");

    // Saving into a folder that does not exist fails cleanly.
    let e = Recording::new(awkward_samples()).unwrap().save(&dir.join("no/such/dir/run.csv")).unwrap_err();
    assert!(matches!(e, RecordingError::Io { .. }), "{e}");
}

#[test]
fn empty_file_or_blank_first_line_has_no_header() {
    for text in ["", "\n", "   \r\n", "\t\n\n"] {
        let (e, msg) = read_err(text);
        assert!(matches!(e, RecordingError::NoHeader { .. }), "{msg}");
        assert!(msg.contains("line 1") && msg.contains(HEADER), "{msg}");
    }
    // A blank line 1 before the header.
    let (e, _) = read_err(&format!("\n{}", file(HEADER, &rows(12))));
    assert!(matches!(e, RecordingError::NoHeader { .. }));
}

#[test]
fn missing_column_lists_the_expected_header() {
    let (e, msg) = read_err(&file("t,x,y,u,v,r,f1,f2,f3,f4", &rows(12)));
    assert!(matches!(&e, RecordingError::MissingColumn { column, position: 4, .. } if column == "psi"), "{msg}");
    assert!(msg.contains("line 1") && msg.contains("`psi`") && msg.contains(HEADER), "{msg}");

    // A truncated header misses the first column it does not reach.
    let (e, msg) = read_err(&file("t,x,y,psi", &rows(12)));
    assert!(matches!(&e, RecordingError::MissingColumn { column, position: 5, .. } if column == "u"), "{msg}");
}

#[test]
fn unknown_column_suggests_the_closest_name_and_gives_the_position() {
    let (e, msg) = read_err(&file("t,x,y,PSI,u,v,r,f1,f2,f3,f4", &rows(12)));
    assert!(matches!(&e, RecordingError::UnknownColumn { position: 4, expected, suggestion: Some(s), .. }
        if expected == "psi" && s == "psi"));
    assert!(msg.contains("line 1, column 4") && msg.contains("`PSI` is not a recording column; did you mean `psi`?"));

    let (e, msg) = read_err(&file("t,x,y,psy,u,v,r,f1,f2,f3,f4", &rows(12)));
    assert!(matches!(&e, RecordingError::UnknownColumn { suggestion: Some(s), .. } if s == "psi"), "{msg}");
    assert!(msg.contains("did you mean `psi`?"), "{msg}");

    // `yaw` shares no letter with `psi`: no suggestion, but the message says what belongs there.
    let (e, msg) = read_err(&file("t,x,y,yaw,u,v,r,f1,f2,f3,f4", &rows(12)));
    assert!(matches!(e, RecordingError::UnknownColumn { suggestion: None, position: 4, .. }), "{msg}");
    assert!(msg.contains("`yaw` is not a recording column; column 4 must be `psi`"), "{msg}");
    assert!(!msg.contains("did you mean"), "{msg}");

    // A misspelt first thruster column.
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r,F1,f2,f3,f4", &rows(12)));
    assert!(
        matches!(&e, RecordingError::UnknownColumn { position: 8, expected, suggestion: Some(s), .. }
            if expected == "f1" && s == "f1"),
        "{msg}"
    );

    // A skipped thruster number: `f4` is missing, not `f5` an extra column.
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r,f1,f2,f3,f5", &rows(12)));
    assert!(matches!(&e, RecordingError::MissingColumn { position: 11, column, .. } if column == "f4"), "{msg}");

    // A `#` comment in place of the header is not a header.
    let (e, msg) = read_err(&file("# exported by logger 2.1", &rows(12)));
    assert!(matches!(e, RecordingError::UnknownColumn { position: 1, .. }), "{msg}");
}

#[test]
fn swapped_columns_are_misplaced() {
    let (e, msg) = read_err(&file("t,y,x,psi,u,v,r,f1,f2,f3,f4", &rows(12)));
    assert!(
        matches!(&e, RecordingError::MisplacedColumn { found, position: 2, expected, belongs: 3, .. }
            if found == "y" && expected == "x"),
        "{msg}"
    );
    assert!(msg.contains("line 1, column 2") && msg.contains(HEADER), "{msg}");
}

#[test]
fn wrong_number_of_fields_names_the_line() {
    let mut body = rows(12);
    body[3] = "0.3,1,2,0.5,1.5,-0.1,0.01,10,10,-5".to_owned();
    let (e, msg) = read_err(&file(HEADER, &body));
    assert!(matches!(e, RecordingError::FieldCount { line: 5, found: 10, expected: 11, .. }), "{msg}");
    assert!(msg.contains("line 5") && msg.contains("found 10 fields, expected 11"), "{msg}");

    // With extra columns, every row must have them too.
    let (e, _) = read_err(&file(&format!("{HEADER},depth"), &rows(12)));
    assert!(matches!(e, RecordingError::FieldCount { line: 2, found: 11, expected: 12, .. }));

    // A `#` comment line among the rows is rejected.
    let mut body = rows(12);
    body.insert(4, "# thrusters off".to_owned());
    let (e, _) = read_err(&file(HEADER, &body));
    assert!(matches!(e, RecordingError::FieldCount { line: 6, found: 1, .. }));

    // A blank line before the end is a row with no fields.
    let mut body = rows(12);
    body.insert(4, "  ".to_owned());
    let (e, msg) = read_err(&file(HEADER, &body));
    assert!(matches!(e, RecordingError::FieldCount { line: 6, found: 0, .. }), "{msg}");
    assert!(msg.contains("blank lines are only allowed at the end"), "{msg}");
}

#[test]
fn non_numeric_value_names_line_column_and_text() {
    let (e, msg) = read_err(&file(HEADER, &with_field(rows(12), 2, 5, "abc")));
    assert!(
        matches!(&e, RecordingError::NotANumber { line: 4, column, text, .. } if text == "abc" && column == "v"),
        "{msg}"
    );
    assert!(msg.contains("line 4, column `v`: `abc` is not a number"), "{msg}");

    let (e, msg) = read_err(&file(HEADER, &with_field(rows(12), 0, 8, "")));
    assert!(matches!(&e, RecordingError::NotANumber { line: 2, column, .. } if column == "f2"), "{msg}");

    // Decimal commas, units and quotes are not numbers.
    for text in ["\"1.5\"", "1.5 m", "0x10", "1,5e"] {
        let body = with_field(rows(12), 1, 1, text);
        let (e, msg) = read_err(&file(HEADER, &body));
        assert!(
            matches!(e, RecordingError::NotANumber { line: 3, .. } | RecordingError::FieldCount { line: 3, .. }),
            "{text}: {msg}"
        );
    }
}

#[test]
fn nan_and_infinite_values_are_rejected() {
    for (text, col, name) in [("NaN", 3, "psi"), ("inf", 1, "x"), ("-infinity", 10, "f4"), ("1e400", 0, "t")] {
        let (e, msg) = read_err(&file(HEADER, &with_field(rows(12), 6, col, text)));
        assert!(matches!(e, RecordingError::NonFinite { line: 8, column, .. } if column == name), "{text}: {msg}");
        assert!(msg.contains(&format!("line 8, column `{name}`: `{text}` is not finite")), "{msg}");
    }
}

#[test]
fn time_must_strictly_increase() {
    let (e, msg) = read_err(&file(HEADER, &with_field(rows(12), 4, 0, "0.3")));
    assert!(matches!(e, RecordingError::NotIncreasing { line: 6, t: 0.3, .. }), "{msg}");
    assert!(msg.contains("line 6, column `t`"), "{msg}");

    let (e, _) = read_err(&file(HEADER, &with_field(rows(12), 4, 0, "0.1")));
    assert!(matches!(e, RecordingError::NotIncreasing { line: 6, t: 0.1, .. }));

    // The first interval too.
    let (e, _) = read_err(&file(HEADER, &with_field(rows(12), 1, 0, "0")));
    assert!(matches!(e, RecordingError::NotIncreasing { line: 3, .. }));
}

#[test]
fn time_jitter_within_tolerance_is_accepted_and_beyond_rejected() {
    // dt = 0.1 s: tolerance 1e-6 * 0.1 + 1e-9 = 1.01e-7 s.
    let jittered = |k: usize, by: f64| with_field(rows(12), k, 0, &format!("{:?}", k as f64 * 0.1 + by));
    let rec = read(&file(HEADER, &jittered(5, 9e-8))).unwrap();
    assert_eq!(rec.samples.len(), 12);
    assert_eq!(rec.dt, 0.1);
    read(&file(HEADER, &jittered(5, -9e-8))).unwrap();

    let (e, msg) = read_err(&file(HEADER, &jittered(5, 1.2e-7)));
    match e {
        RecordingError::IrregularStep { line, step, expected, .. } => {
            assert_eq!(line, 7);
            assert!((step - (0.1 + 1.2e-7)).abs() < 1e-12, "{step}");
            assert_eq!(expected, 0.1);
        }
        e => panic!("wrong error: {e}"),
    }
    assert!(msg.contains("line 7, column `t`") && msg.contains("expected the constant step 0.1 s"), "{msg}");

    // A dropped sample is a doubled step.
    let mut body = rows(12);
    body.remove(6);
    let (e, _) = read_err(&file(HEADER, &body));
    assert!(matches!(e, RecordingError::IrregularStep { line: 8, .. }));
}

#[test]
fn ten_rows_are_enough_and_nine_are_not() {
    assert_eq!(MIN_ROWS, 10);
    let rec = read(&file(HEADER, &rows(10))).unwrap();
    assert_eq!(rec.samples.len(), 10);
    assert!((rec.duration() - 0.9).abs() < 1e-12);

    let (e, msg) = read_err(&file(HEADER, &rows(9)));
    assert!(matches!(e, RecordingError::TooFewRows { found: 9, needed: 10, .. }), "{msg}");
    assert!(msg.contains("9 data rows, expected at least 10"), "{msg}");

    let (e, _) = read_err(HEADER);
    assert!(matches!(e, RecordingError::TooFewRows { found: 0, .. }));
}

#[test]
fn extra_columns_are_listed_and_their_values_not_parsed() {
    let body: Vec<String> = rows(12).into_iter().map(|r| format!("{r},n/a, ok ")).collect();
    let rec = read(&file(&format!("{HEADER}, depth ,note"), &body)).unwrap();
    assert_eq!(rec.extra_columns, vec!["depth".to_owned(), "note".to_owned()]);
    assert_eq!(rec.samples.len(), 12);
    assert_eq!(rec.samples[3].q, [1.0, 2.0, 0.5, 1.5, -0.1, 0.01]);
    assert_eq!(rec.samples[3].f, [10.0, 10.0, -5.0, 5.0]);
    assert_eq!(rec.nu(), 4);
}

#[test]
fn whitespace_crlf_byte_order_mark_and_trailing_blank_lines_are_allowed() {
    let body: Vec<String> = rows(12).iter().map(|r| format!(" {}\r", r.replace(',', " ,\t"))).collect();
    let text = format!("\u{feff} {} \r\n{}\n\n  \r\n", HEADER.replace(',', " , "), body.join("\n"));
    let rec = read(&text).unwrap();
    let plain = read(&file(HEADER, &rows(12))).unwrap();
    assert_eq!(rec, plain);
    assert_eq!(COLUMNS.join(","), HEADER);
    assert_eq!(columns(4).join(","), HEADER);
}

#[test]
fn adversarial_inputs_are_errors_not_panics() {
    let mut garbage = vec![0u8, 0xff, 0xfe, b',', 0x80, b'\n', 0xc3, 0x28, b'\r', b'\n'];
    garbage.extend((0..=255u8).cycle().take(4096));
    assert!(matches!(
        Recording::read_csv(garbage.as_slice(), "g").unwrap_err(),
        RecordingError::UnknownColumn { position: 1, .. }
    ));

    // Invalid UTF-8 in a value is a non-numeric value at its line.
    let mut bytes = file(HEADER, &rows(12)).into_bytes();
    let at = bytes.iter().rposition(|&b| b == b'5').unwrap();
    bytes[at] = 0xff;
    let e = Recording::read_csv(bytes.as_slice(), "g").unwrap_err();
    assert!(matches!(&e, RecordingError::NotANumber { line: 13, column, .. } if column == "f4"), "{e}");

    // Very long lines: a megabyte field (shortened in the message) and a huge header.
    let long = "9".repeat(1 << 20);
    let (e, msg) = read_err(&file(HEADER, &with_field(rows(12), 2, 2, &format!("{long}x"))));
    assert!(matches!(&e, RecordingError::NotANumber { line: 4, column, .. } if column == "y"));
    assert!(msg.len() < 400, "message not shortened: {} bytes", msg.len());
    let (e, _) = read_err(&file(HEADER, &with_field(rows(12), 2, 2, &long)));
    assert!(matches!(e, RecordingError::NonFinite { line: 4, .. }), "1e(2^20) overflows");
    let wide = format!("{HEADER}{}", ",c".repeat(100_000));
    let (e, _) = read_err(&file(&wide, &rows(12)));
    assert!(matches!(e, RecordingError::FieldCount { line: 2, found: 11, expected: 100_011, .. }));

    // Unicode: names and values, including multi-byte characters at the shortening boundary.
    let (e, msg) = read_err(&file("t,x,y,ψ,u,v,r,f1,f2,f3,f4", &rows(12)));
    assert!(matches!(e, RecordingError::UnknownColumn { position: 4, .. }) && msg.contains("`ψ`"), "{msg}");
    let (e, _) = read_err(&file(HEADER, &with_field(rows(12), 0, 4, &"é".repeat(100))));
    assert!(matches!(&e, RecordingError::NotANumber { text, .. } if text.chars().count() == 41), "{e}");
    let (e, msg) = read_err(&file("\u{202e}t,x", &rows(12)));
    assert!(matches!(e, RecordingError::UnknownColumn { .. }) && msg.contains("\\u{202e}"), "{msg}");

    // Time stamps near f64::MAX whose difference overflows.
    let mut body = rows(12);
    body = with_field(body, 0, 0, "-1.5e308");
    body = with_field(body, 1, 0, "1.5e308");
    let (e, _) = read_err(&file(HEADER, &body));
    assert!(matches!(&e, RecordingError::NonFinite { line: 3, column, .. } if column == "t"), "{e}");

    // Header only, with and without a newline; lone carriage returns; NUL bytes.
    for text in [HEADER.to_owned(), format!("{HEADER}\n"), "\r\r\r".to_owned(), "\0\0\0\n\0".to_owned()] {
        assert!(read(&text).is_err(), "{text:?}");
    }
}

#[test]
fn random_mutations_of_a_valid_file_never_panic() {
    let valid = file(&format!("{HEADER},extra"), &rows(12).into_iter().map(|r| r + ",z").collect::<Vec<_>>());
    let alphabet = b"0123456789.,-+eE \t\r\n#naif\xff\x00";
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut accepted = 0;
    for _ in 0..3000 {
        let mut bytes = valid.clone().into_bytes();
        for _ in 0..rng.random_range(1..4) {
            let at = rng.random_range(0..bytes.len());
            match rng.random_range(0..3) {
                0 => bytes[at] = alphabet[rng.random_range(0..alphabet.len())],
                1 => {
                    bytes.remove(at);
                }
                _ => bytes.insert(at, alphabet[rng.random_range(0..alphabet.len())]),
            }
        }
        match Recording::read_csv(bytes.as_slice(), "m") {
            // Whatever is accepted satisfies the format's promises.
            Ok(rec) => {
                accepted += 1;
                assert!(rec.samples.len() >= MIN_ROWS);
                assert!(rec.dt > 0.0 && rec.dt.is_finite());
                assert!(rec.samples.windows(2).all(|w| w[1].t > w[0].t));
                assert!(bits(&rec).iter().all(|&b| f64::from_bits(b).is_finite()));
            }
            Err(e) => assert!(e.to_string().starts_with("m: "), "{e}"),
        }
    }
    // Some mutations (inside the ignored extra column, or to trailing whitespace) are harmless.
    assert!(accepted > 0);
}

/// Samples with `nu` thruster commands each, awkward values included.
fn samples_with(nu: usize) -> Vec<Sample> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(nu as u64);
    (0..12)
        .map(|k| Sample {
            t: k as f64 * 0.05,
            q: std::array::from_fn(|_| rng.random_range(-10.0..10.0)),
            f: (0..nu).map(|i| if i == k % nu { -0.0 } else { rng.random_range(-6.0..6.0) }).collect(),
        })
        .collect()
}

#[test]
fn any_thruster_count_round_trips_bit_exactly() {
    for nu in [1, 2, 6, 12] {
        let rec = Recording::new(samples_with(nu)).unwrap();
        assert_eq!(rec.nu(), nu);
        let mut out = Vec::new();
        rec.write_csv(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        // The header, written by hand: the state, then f1..f{nu}.
        let mut header = "t,x,y,psi,u,v,r".to_owned();
        for k in 1..=nu {
            header += &format!(",f{k}");
        }
        assert_eq!(text.lines().next().unwrap(), header);
        assert!(text.lines().skip(1).all(|l| l.split(',').count() == 7 + nu));
        let back = read(&text).unwrap();
        assert_eq!(back.nu(), nu);
        assert_eq!(bits(&back), bits(&rec));
        assert_eq!(back, rec);
    }
    // K = 2 with an extra column after the thrusters; a state name may be repeated there.
    let body: Vec<String> = (0..12).map(|k| format!("{:?},1,2,0.5,1.5,-0.1,0.01,3,-4,7,8", k as f64 * 0.1)).collect();
    let rec = read(&file("t,x,y,psi,u,v,r,f1,f2,depth,x", &body)).unwrap();
    assert_eq!(rec.nu(), 2);
    assert_eq!(rec.samples[0].f, [3.0, -4.0]);
    assert_eq!(rec.extra_columns, ["depth", "x"]);
}

#[test]
fn thruster_columns_must_be_f1_to_fk_consecutive() {
    let body = |n: usize| -> Vec<String> {
        (0..12).map(|k| format!("{:?},1,2,0.5,1.5,-0.1,0.01{}", k as f64 * 0.1, ",1".repeat(n))).collect()
    };
    // f1, f3: f2 is missing, at column 9.
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r,f1,f3", &body(2)));
    assert!(matches!(&e, RecordingError::MissingColumn { column, position: 9, .. } if column == "f2"), "{msg}");
    assert!(msg.contains("line 1") && msg.contains("`f2`"), "{msg}");
    // No thruster at all.
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r", &body(0)));
    assert!(matches!(&e, RecordingError::MissingColumn { column, position: 8, .. } if column == "f1"), "{msg}");
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r,depth", &body(1)));
    assert!(matches!(&e, RecordingError::UnknownColumn { position: 8, expected, .. } if expected == "f1"), "{msg}");
    // Starting at f2, or at f0.
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r,f2,f3", &body(2)));
    assert!(matches!(&e, RecordingError::MissingColumn { column, position: 8, .. } if column == "f1"), "{msg}");
    let (e, _) = read_err(&file("t,x,y,psi,u,v,r,f0,f1", &body(2)));
    assert!(matches!(&e, RecordingError::UnknownColumn { position: 8, .. }), "{e}");
    // A repeated thruster column.
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r,f1,f2,f2", &body(3)));
    assert!(
        matches!(&e, RecordingError::MisplacedColumn { found, expected, position: 10, belongs: 9, .. }
            if found == "f2" && expected == "f3"),
        "{msg}"
    );
    // A thruster column after an extra column.
    let (e, msg) = read_err(&file("t,x,y,psi,u,v,r,f1,f2,depth,f3", &body(4)));
    assert!(
        matches!(&e, RecordingError::ThrusterAfterExtra { column, position: 11, extra_position: 10, .. }
            if column == "f3"),
        "{msg}"
    );
    assert!(msg.contains("line 1, column 11") && msg.contains("`depth`"), "{msg}");
    // A row short of one thruster value.
    let mut rows6 = body(6);
    rows6[4] = "0.4,1,2,0.5,1.5,-0.1,0.01,1,1,1,1,1".to_owned();
    let (e, msg) = read_err(&file(&columns(6).join(","), &rows6));
    assert!(matches!(e, RecordingError::FieldCount { line: 6, found: 12, expected: 13, .. }), "{msg}");
}

#[test]
fn new_refuses_samples_with_different_thruster_counts() {
    let mut samples = samples_with(6);
    samples[4].f.pop();
    let e = Recording::new(samples).unwrap_err();
    assert!(matches!(e, RecordingError::ThrusterCount { line: 6, found: 5, expected: 6, .. }), "{e}");
    assert!(e.to_string().starts_with("<in-memory recording>: line 6: 5 thruster commands, expected 6"), "{e}");
    // None at all.
    let samples: Vec<Sample> = samples_with(2).into_iter().map(|s| Sample { f: Vec::new(), ..s }).collect();
    let e = Recording::new(samples).unwrap_err();
    assert!(matches!(e, RecordingError::ThrusterCount { line: 2, found: 0, expected: 1, .. }), "{e}");
    // A NaN in the sixth thruster names `f6`.
    let mut samples = samples_with(6);
    samples[2].f[5] = f64::NAN;
    let e = Recording::new(samples).unwrap_err();
    assert!(matches!(&e, RecordingError::NonFinite { line: 4, column, .. } if column == "f6"), "{e}");
}
