//! The recording format: one CSV file per run, written bit-exactly and read strictly.
//!
//! A recording is a CSV file whose first line is the header
//!
//! ```text
//! t,x,y,psi,u,v,r,f1,f2,...,fK
//! ```
//!
//! followed by one row per sample, in SI units and radians: the state
//! `q = [x, y, psi, u, v, r]` at time `t` and the command of each of the vessel's `K >= 1`
//! thrusters `f = [f1, ..., fK]` applied from `t` to `t + dt` (the paper's vessel has
//! four: `t,x,y,psi,u,v,r,f1,f2,f3,f4`). `K` is read from the header: the thruster
//! columns are the consecutive run `f1, f2, ...` right after `r`. The time stamps
//! increase by a constant step `dt`.
//!
//! Users bring these files from real vessels, so [`Recording::read_csv`] is strict: every
//! deviation is a [`RecordingError`] that names the file, the line (1-based, the header is
//! line 1) and the column, and says what was expected. Silently "repairing" a log would
//! let a wrong unit, a dropped sample or a shuffled column poison an identification run
//! without anyone noticing. The few liberties the reader takes are all harmless:
//!
//! - whitespace around fields is ignored (this includes the `\r` of CRLF line ends);
//! - blank lines at the end of the file are ignored (blank lines elsewhere are errors);
//! - a UTF-8 byte order mark before the header is ignored, as spreadsheet programs add it;
//! - columns after the thruster columns are allowed: their names are kept in
//!   [`Recording::extra_columns`] so the caller can say they are ignored, and their
//!   values are never parsed.
//!
//! `#` comment lines are not part of the format and are rejected like any other malformed
//! line. Invalid UTF-8 is decoded lossily (as U+FFFD) so that it is reported as a bad
//! column name or value at its line rather than as an opaque I/O error.
//!
//! Time stamps should be relative (for example starting at 0): the step tolerance is
//! `1e-6 * dt + 1e-9` s, finer than the resolution of `f64` at absolute epoch times.

use std::borrow::Cow;
use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// The columns every recording starts with: time and the state, in this order.
pub const STATE_COLUMNS: [&str; 7] = ["t", "x", "y", "psi", "u", "v", "r"];

/// The header of a recording of the paper's four-thruster vessel (see [`columns`] for any
/// thruster count).
pub const COLUMNS: [&str; 11] = ["t", "x", "y", "psi", "u", "v", "r", "f1", "f2", "f3", "f4"];

/// The header of a recording with `nu` thrusters: [`STATE_COLUMNS`], then `f1..f{nu}`.
pub fn columns(nu: usize) -> Vec<String> {
    STATE_COLUMNS.iter().map(|c| c.to_string()).chain((1..=nu).map(|k| format!("f{k}"))).collect()
}

/// The fewest data rows a recording may have.
///
/// Anything shorter is almost certainly a truncated or mis-exported log, and is too
/// short to identify or evaluate anything on.
pub const MIN_ROWS: usize = 10;

/// The file name used in messages about recordings built in memory by [`Recording::new`].
const IN_MEMORY: &str = "<in-memory recording>";

/// How many characters of a user's text an error keeps: enough to recognise the text,
/// few enough that a megabyte-long garbage field does not end up in a log message.
const SHOWN_CHARS: usize = 40;

/// One row of a recording: the state at time `t` and the command applied from `t` on.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Time stamp, s.
    pub t: f64,
    /// State `[x, y, psi, u, v, r]`: position (m), heading (rad), surge and sway
    /// velocity (m/s) and yaw rate (rad/s).
    pub q: [f64; 6],
    /// Thruster commands `[f1, ..., fK]` (N), held from `t` to `t + dt`; every sample of
    /// a [`Recording`] has the same length, [`Recording::nu`].
    pub f: Vec<f64>,
}

/// A validated recording: samples at a constant time step.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// The samples, in file order (strictly increasing time).
    pub samples: Vec<Sample>,
    /// The sampling step, s: the first interval, `samples[1].t - samples[0].t`, which
    /// every other interval matches within `1e-6 * dt + 1e-9` s.
    pub dt: f64,
    /// Names of the columns after the thruster columns, in file order. Their values
    /// were not parsed and are not kept; [`Recording::write_csv`] does not write them.
    pub extra_columns: Vec<String>,
}

/// Why a recording could not be read, written or built.
///
/// Every message names the file, and where it applies the line (1-based, header =
/// line 1) and the column, and says what was expected. Recordings built by
/// [`Recording::new`] are named `<in-memory recording>`, and their line numbers are the
/// ones the samples would have in a written file (sample `i` is on line `i + 2`).
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be opened, read, written or renamed.
    #[error("{file}: I/O error: {source}")]
    Io {
        /// The file.
        file: String,
        /// What the operating system reported.
        #[source]
        source: io::Error,
    },

    /// The file is empty or its first line is blank, so there is no header.
    #[error("{file}: line 1: no header (the file is empty or its first line is blank); expected {}", HEADER_HELP)]
    NoHeader {
        /// The file.
        file: String,
    },

    /// A state column, the first thruster column `f1`, or a thruster column inside the
    /// run `f1..fK` (`f1,f3` lacks `f2`) is not in the header.
    #[error(
        "{file}: line 1: the header lacks column `{column}` (expected as column {position}); \
         expected {}, optionally followed by extra columns",
        HEADER_HELP
    )]
    MissingColumn {
        /// The file.
        file: String,
        /// The missing column.
        column: String,
        /// Where it belongs, 1-based.
        position: usize,
    },

    /// A name among the state columns, or where `f1` belongs, is not a recording column.
    #[error(
        "{file}: line 1, column {position}: {}; {}column {position} must be `{expected}` (expected {})",
        unknown_name(.found), did_you_mean(.suggestion.as_deref()), HEADER_HELP
    )]
    UnknownColumn {
        /// The file.
        file: String,
        /// The name found, shortened to 40 characters.
        found: String,
        /// Its position in the header, 1-based.
        position: usize,
        /// The name expected at that position.
        expected: String,
        /// The closest expected name, if it is close enough to be a likely typo.
        suggestion: Option<String>,
    },

    /// A recording column appears among the state or thruster columns, but in the wrong
    /// place (columns swapped or duplicated).
    #[error(
        "{file}: line 1, column {position}: found `{found}` where `{expected}` belongs (`{found}` is column {belongs}); \
         expected {}",
        HEADER_HELP
    )]
    MisplacedColumn {
        /// The file.
        file: String,
        /// The column name found.
        found: String,
        /// Its position in the header, 1-based.
        position: usize,
        /// The name expected at that position.
        expected: String,
        /// Where `found` belongs, 1-based.
        belongs: usize,
    },

    /// A thruster column after an extra column: the thruster columns must be one
    /// consecutive run, or a column between them would silently end the run and drop
    /// the thrusters after it.
    #[error(
        "{file}: line 1, column {position}: thruster column `{column}` after the extra column `{extra}` \
         (column {extra_position}); the thruster columns f1..fK must be consecutive, right after `r`"
    )]
    ThrusterAfterExtra {
        /// The file.
        file: String,
        /// The thruster column.
        column: String,
        /// Its position in the header, 1-based.
        position: usize,
        /// The first extra column, shortened to 40 characters.
        extra: String,
        /// Its position, 1-based.
        extra_position: usize,
    },

    /// A sample given to [`Recording::new`] has a different number of thruster commands
    /// than the first sample (or the first sample has none).
    #[error(
        "{file}: line {line}: {found} thruster commands, expected {expected} \
         (the first sample's count; a recording has at least one thruster)"
    )]
    ThrusterCount {
        /// The file.
        file: String,
        /// The line the sample would have in a written file, 1-based.
        line: usize,
        /// Commands in this sample.
        found: usize,
        /// Commands expected: the first sample's count (at least 1).
        expected: usize,
    },

    /// A row has a different number of fields than the header (a blank line before the
    /// end of the file counts as a row with 0 fields).
    #[error("{file}: line {line}: found {found} fields, expected {expected} (one per header column){}", blank_note(*.found))]
    FieldCount {
        /// The file.
        file: String,
        /// The line, 1-based.
        line: usize,
        /// Fields found.
        found: usize,
        /// Fields expected: the number of header columns, extra columns included.
        expected: usize,
    },

    /// A value is not a decimal number.
    #[error(
        "{file}: line {line}, column `{column}`: {} is not a number; expected a decimal number such as `0.25` or `-1.5e-3`",
        quoted(.text)
    )]
    NotANumber {
        /// The file.
        file: String,
        /// The line, 1-based.
        line: usize,
        /// The column.
        column: String,
        /// The text found, shortened to 40 characters.
        text: String,
    },

    /// A value is NaN or infinite (written so, or too large for `f64`). Also reported for
    /// the time step between two rows whose difference overflows `f64`.
    #[error("{file}: line {line}, column `{column}`: {} is not finite; expected a finite number", quoted(.text))]
    NonFinite {
        /// The file.
        file: String,
        /// The line, 1-based.
        line: usize,
        /// The column.
        column: String,
        /// The text found (or the value, for [`Recording::new`]), shortened to 40 characters.
        text: String,
    },

    /// A time stamp is not larger than the one before it.
    #[error(
        "{file}: line {line}, column `t`: time {t:?} s is not after the previous row's {previous:?} s; \
         expected strictly increasing time stamps"
    )]
    NotIncreasing {
        /// The file.
        file: String,
        /// The line, 1-based.
        line: usize,
        /// The time stamp on this line, s.
        t: f64,
        /// The time stamp on the line before, s.
        previous: f64,
    },

    /// The step from the previous row differs from the sampling step by more than
    /// `1e-6 * dt + 1e-9` s.
    #[error(
        "{file}: line {line}, column `t`: time step {step:?} s, expected the constant step {expected:?} s \
         of the first two rows (tolerance {:?} s)",
        step_tolerance(*.expected)
    )]
    IrregularStep {
        /// The file.
        file: String,
        /// The line, 1-based.
        line: usize,
        /// The step from the previous row, s.
        step: f64,
        /// The sampling step, inferred from the first interval, s.
        expected: f64,
    },

    /// The recording has fewer than [`MIN_ROWS`] data rows.
    #[error("{file}: {found} data rows, expected at least {needed}")]
    TooFewRows {
        /// The file.
        file: String,
        /// Data rows found.
        found: usize,
        /// Data rows needed: [`MIN_ROWS`].
        needed: usize,
    },
}

/// How far an interval may deviate from the sampling step `dt` and still count as
/// regular: a relative part for rounding in the logger's clock arithmetic and an
/// absolute part for time stamps printed with a few decimals.
fn step_tolerance(dt: f64) -> f64 {
    1e-6 * dt + 1e-9
}

/// What a header must look like, for messages that cannot know the thruster count.
const HEADER_HELP: &str =
    "the header `t,x,y,psi,u,v,r,f1,...,fK` (K >= 1 thrusters; four: `t,x,y,psi,u,v,r,f1,f2,f3,f4`)";

/// The 1-based index `k` of a thruster column name `fk`, written canonically (`f1`,
/// not `f01` or `f0`).
fn thruster_index(name: &str) -> Option<usize> {
    let k: usize = name.strip_prefix('f')?.parse().ok()?;
    (k >= 1 && format!("f{k}") == name).then_some(k)
}

/// Where a recording column belongs, 0-based: a state column's place, or `6 + k` for `fk`.
fn place_of(name: &str) -> Option<usize> {
    STATE_COLUMNS.iter().position(|&c| c == name).or_else(|| thruster_index(name).map(|k| 6 + k))
}

/// User text for a message: shortened, with control and invisible characters escaped so
/// that garbage, a stray byte order mark or a terminal escape sequence shows as what it is.
struct Shown<'a>(&'a str);

impl fmt::Display for Shown<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`", self.0.escape_debug())
    }
}

fn quoted(text: &str) -> Shown<'_> {
    Shown(text)
}

fn unknown_name(found: &str) -> String {
    if found.is_empty() {
        "the column has no name".to_owned()
    } else {
        format!("{} is not a recording column", Shown(found))
    }
}

fn did_you_mean(suggestion: Option<&str>) -> String {
    suggestion.map(|s| format!("did you mean `{s}`? ")).unwrap_or_default()
}

fn blank_note(found: usize) -> &'static str {
    if found == 0 {
        "; blank lines are only allowed at the end of the file"
    } else {
        ""
    }
}

/// `text` cut to [`SHOWN_CHARS`] characters (on a character boundary, so never a panic),
/// with an ellipsis when something was cut.
fn shorten(text: &str) -> String {
    match text.char_indices().nth(SHOWN_CHARS) {
        Some((end, _)) => format!("{}…", &text[..end]),
        None => text.to_owned(),
    }
}

/// The expected column closest to `name`, if it is a likely typo of it: among the state
/// columns and `f1` (the only thruster column an unknown name can stand for, as a
/// misspelt later one ends the thruster run and becomes an extra column).
///
/// The names are one to three characters long, so an absolute edit distance (as the
/// spec parser uses) would call almost anything close; a normalised similarity of at
/// least one half is required instead, on lowercased names so `PSI` suggests `psi`. Ties
/// go to the column expected at `position`, the most likely intent.
fn closest_column(name: &str, position: usize) -> Option<String> {
    let lower = name.to_lowercase();
    let mut best: Option<(f64, &'static str)> = None;
    for (i, &c) in STATE_COLUMNS.iter().chain(&["f1"]).enumerate() {
        let score = strsim::normalized_damerau_levenshtein(&lower, c);
        let better = match best {
            None => true,
            Some((b, _)) => score > b || (score == b && i == position),
        };
        if better {
            best = Some((score, c));
        }
    }
    best.filter(|&(score, _)| score >= 0.5).map(|(_, c)| c.to_owned())
}

/// A checked header: the thruster count and the extra columns' names.
struct Header {
    nu: usize,
    extra_columns: Vec<String>,
}

/// The error for `found` at 0-based `position` where `expected` belongs: a known column
/// in the wrong place is misplaced (if `expected` is elsewhere in the header) or says that
/// `expected` was dropped; anything else is unknown.
fn wrong_column(file: &str, names: &[&str], position: usize, found: &str, expected: String) -> RecordingError {
    match place_of(found) {
        Some(belongs) if names.contains(&expected.as_str()) => RecordingError::MisplacedColumn {
            file: file.to_owned(),
            found: found.to_owned(),
            position: position + 1,
            expected,
            belongs: belongs + 1,
        },
        Some(_) => RecordingError::MissingColumn { file: file.to_owned(), column: expected, position: position + 1 },
        None => RecordingError::UnknownColumn {
            file: file.to_owned(),
            found: shorten(found),
            position: position + 1,
            suggestion: closest_column(found, position),
            expected,
        },
    }
}

/// Checks the header (line 1, already trimmed): the state columns, then the run
/// `f1..fK` (`K >= 1`), then extra columns, none of them a thruster column.
fn check_header(file: &str, line: &str) -> Result<Header, RecordingError> {
    let names: Vec<&str> = line.split(',').map(str::trim).collect();
    for (i, &expected) in STATE_COLUMNS.iter().enumerate() {
        let Some(&found) = names.get(i) else {
            return Err(RecordingError::MissingColumn {
                file: file.to_owned(),
                column: expected.to_owned(),
                position: i + 1,
            });
        };
        if found != expected {
            return Err(wrong_column(file, &names, i, found, expected.to_owned()));
        }
    }
    let first = STATE_COLUMNS.len();
    let mut nu = 0;
    while let Some(&found) = names.get(first + nu) {
        let expected = format!("f{}", nu + 1);
        if found == expected {
            nu += 1;
            continue;
        }
        match thruster_index(found) {
            // Past `f1`, any other name ends the run (extra columns may repeat a state
            // column's name, as they always could); `f1` itself must be there.
            None if nu > 0 => break,
            // A thruster column repeated.
            Some(k) if k <= nu => {
                return Err(RecordingError::MisplacedColumn {
                    file: file.to_owned(),
                    found: found.to_owned(),
                    position: first + nu + 1,
                    expected,
                    belongs: first + k,
                })
            }
            _ => return Err(wrong_column(file, &names, first + nu, found, expected)),
        }
    }
    if nu == 0 {
        return Err(RecordingError::MissingColumn {
            file: file.to_owned(),
            column: "f1".to_owned(),
            position: first + 1,
        });
    }
    let extra = &names[first + nu..];
    if let Some(at) = extra.iter().position(|n| thruster_index(n).is_some()) {
        return Err(RecordingError::ThrusterAfterExtra {
            file: file.to_owned(),
            column: extra[at].to_owned(),
            position: first + nu + at + 1,
            extra: shorten(extra[0]),
            extra_position: first + nu + 1,
        });
    }
    Ok(Header { nu, extra_columns: extra.iter().map(|s| s.to_string()).collect() })
}

/// Parses one value of a data row.
fn parse_value(file: &str, line: usize, column: &str, text: &str) -> Result<f64, RecordingError> {
    // `f64::from_str` also accepts `inf`, `NaN` and overflowing literals such as `1e400`;
    // they parse, so they are reported as non-finite rather than as non-numeric.
    let value: f64 = text.parse().map_err(|_| RecordingError::NotANumber {
        file: file.to_owned(),
        line,
        column: column.to_owned(),
        text: shorten(text),
    })?;
    if !value.is_finite() {
        return Err(RecordingError::NonFinite {
            file: file.to_owned(),
            line,
            column: column.to_owned(),
            text: shorten(text),
        });
    }
    Ok(value)
}

/// The time-stamp checks shared by the reader and [`Recording::new`], fed one sample at
/// a time so the reader reports the first bad line without collecting the whole file.
#[derive(Default)]
struct Clock {
    previous: Option<f64>,
    dt: Option<f64>,
}

impl Clock {
    fn tick(&mut self, file: &str, line: usize, t: f64) -> Result<(), RecordingError> {
        if let Some(previous) = self.previous {
            if t <= previous {
                return Err(RecordingError::NotIncreasing { file: file.to_owned(), line, t, previous });
            }
            let step = t - previous;
            // Only possible for |t| near f64::MAX; an infinite dt would make the tolerance
            // infinite and accept anything after it.
            if !step.is_finite() {
                return Err(RecordingError::NonFinite {
                    file: file.to_owned(),
                    line,
                    column: "t".to_owned(),
                    text: shorten(&format!("{t:?} - {previous:?}")),
                });
            }
            match self.dt {
                None => self.dt = Some(step),
                Some(dt) => {
                    if (step - dt).abs() > step_tolerance(dt) {
                        return Err(RecordingError::IrregularStep { file: file.to_owned(), line, step, expected: dt });
                    }
                }
            }
        }
        self.previous = Some(t);
        Ok(())
    }
}

/// The line number of sample `index` in a written file (the header is line 1).
fn line_of(index: usize) -> usize {
    index + 2
}

/// Distinguishes the temporary files of concurrent saves from one process.
static SAVE_COUNTER: AtomicU64 = AtomicU64::new(0);

impl Recording {
    /// A recording of `samples`, validated like [`Recording::read_csv`] validates a file:
    /// at least [`MIN_ROWS`] samples, the same number `K >= 1` of thruster commands in
    /// each (the first sample's), finite values, strictly increasing time at a constant
    /// step. `dt` is inferred from the first interval and `extra_columns` is empty.
    ///
    /// Checking the same things as the reader means whatever `new` accepts can be written
    /// and read back. Errors name the file `<in-memory recording>` and sample `i` line `i + 2`.
    pub fn new(samples: Vec<Sample>) -> Result<Recording, RecordingError> {
        let mut clock = Clock::default();
        let nu = samples.first().map_or(1, |s| s.f.len().max(1));
        let names = columns(nu);
        for (index, sample) in samples.iter().enumerate() {
            let line = line_of(index);
            if sample.f.len() != nu {
                return Err(RecordingError::ThrusterCount {
                    file: IN_MEMORY.to_owned(),
                    line,
                    found: sample.f.len(),
                    expected: nu,
                });
            }
            let values = std::iter::once(&sample.t).chain(&sample.q).chain(&sample.f);
            for (&value, column) in values.zip(&names) {
                if !value.is_finite() {
                    return Err(RecordingError::NonFinite {
                        file: IN_MEMORY.to_owned(),
                        line,
                        column: column.clone(),
                        text: format!("{value:?}"),
                    });
                }
            }
            clock.tick(IN_MEMORY, line, sample.t)?;
        }
        Self::finish(IN_MEMORY, samples, clock, Vec::new())
    }

    /// The final checks shared by [`Recording::new`] and the reader.
    fn finish(
        file: &str,
        samples: Vec<Sample>,
        clock: Clock,
        extra_columns: Vec<String>,
    ) -> Result<Recording, RecordingError> {
        if samples.len() < MIN_ROWS {
            return Err(RecordingError::TooFewRows { file: file.to_owned(), found: samples.len(), needed: MIN_ROWS });
        }
        // MIN_ROWS >= 2, so the clock has seen an interval.
        let dt = clock.dt.unwrap_or(0.0);
        Ok(Recording { samples, dt, extra_columns })
    }

    /// Writes the header and one row per sample to `w`.
    ///
    /// Numbers are written with Rust's shortest round-trip formatting (`{:?}`: `0.1`,
    /// `1e-300`, `-0.0`), so reading the file back gives the same bits, sign of zero
    /// included. `extra_columns` are not written: their values were never kept. Lines end
    /// in `\n`. The rows are written as they are, without validation.
    pub fn write_csv<W: Write>(&self, w: W) -> io::Result<()> {
        // One `write!` per number would be one system call each on an unbuffered file.
        let mut w = BufWriter::new(w);
        writeln!(w, "{}", columns(self.nu()).join(","))?;
        for sample in &self.samples {
            write!(w, "{:?}", sample.t)?;
            for value in sample.q.iter().chain(&sample.f) {
                write!(w, ",{value:?}")?;
            }
            writeln!(w)?;
        }
        // Flushed here, not on drop, because a drop swallows the error.
        w.flush()
    }

    /// Writes the recording to `path`, replacing any file there.
    ///
    /// The data goes to a temporary file in the same folder, is synced to disk, and is
    /// then renamed over `path`: a crash or a full disk leaves either the old file or the
    /// new one, never half a recording. Same folder, because a rename across file systems
    /// is not atomic (or fails).
    pub fn save(&self, path: &Path) -> Result<(), RecordingError> {
        let file = path.display().to_string();
        let io_error = |source| RecordingError::Io { file: file.clone(), source };
        let Some(name) = path.file_name() else {
            return Err(io_error(io::Error::new(io::ErrorKind::InvalidInput, "the path does not name a file")));
        };
        let mut temp_name = std::ffi::OsString::from(".");
        temp_name.push(name);
        temp_name.push(format!(".{}-{}.tmp", std::process::id(), SAVE_COUNTER.fetch_add(1, Ordering::Relaxed)));
        let temp = path.with_file_name(temp_name);

        let written = (|| {
            let mut out = File::create(&temp)?;
            self.write_csv(&mut out)?;
            out.sync_all()?;
            drop(out);
            std::fs::rename(&temp, path)
        })();
        if let Err(source) = written {
            // Best effort: the temporary file may not even exist, and the original error
            // is the one worth reporting.
            let _ = std::fs::remove_file(&temp);
            return Err(io_error(source));
        }
        Ok(())
    }

    /// Reads a recording from `r`, strictly (see the [module docs](self)); `name` is the
    /// file name used in error messages.
    ///
    /// Never panics, whatever the input: malformed input is a [`RecordingError`].
    pub fn read_csv<R: Read>(r: R, name: &str) -> Result<Recording, RecordingError> {
        let mut reader = BufReader::new(r);
        let mut buf = Vec::new();
        let mut read_line = |buf: &mut Vec<u8>| {
            buf.clear();
            reader.read_until(b'\n', buf).map_err(|source| RecordingError::Io { file: name.to_owned(), source })
        };

        if read_line(&mut buf)? == 0 {
            return Err(RecordingError::NoHeader { file: name.to_owned() });
        }
        let text = String::from_utf8_lossy(&buf);
        let text = text.strip_prefix('\u{feff}').unwrap_or(&text).trim();
        if text.is_empty() {
            return Err(RecordingError::NoHeader { file: name.to_owned() });
        }
        let Header { nu, extra_columns } = check_header(name, text)?;
        let names = columns(nu);
        let fields = names.len() + extra_columns.len();

        let mut samples = Vec::new();
        let mut clock = Clock::default();
        let mut line = 1;
        // The first blank line seen: harmless if only blank lines follow, an error otherwise.
        let mut blank: Option<usize> = None;
        while read_line(&mut buf)? > 0 {
            line += 1;
            let text: Cow<str> = String::from_utf8_lossy(&buf);
            let text = text.trim();
            if text.is_empty() {
                blank.get_or_insert(line);
                continue;
            }
            if let Some(blank) = blank {
                return Err(RecordingError::FieldCount {
                    file: name.to_owned(),
                    line: blank,
                    found: 0,
                    expected: fields,
                });
            }
            let found = text.split(',').count();
            if found != fields {
                return Err(RecordingError::FieldCount { file: name.to_owned(), line, found, expected: fields });
            }
            let mut sample = Sample { t: 0.0, q: [0.0; 6], f: vec![0.0; nu] };
            let slots = std::iter::once(&mut sample.t).chain(&mut sample.q).chain(&mut sample.f);
            for ((slot, column), field) in slots.zip(&names).zip(text.split(',')) {
                *slot = parse_value(name, line, column, field.trim())?;
            }
            clock.tick(name, line, sample.t)?;
            samples.push(sample);
        }
        Self::finish(name, samples, clock, extra_columns)
    }

    /// Reads the recording at `path` (see [`Recording::read_csv`]); messages name the path.
    pub fn load(path: &Path) -> Result<Recording, RecordingError> {
        let file = path.display().to_string();
        let f = File::open(path).map_err(|source| RecordingError::Io { file: file.clone(), source })?;
        Self::read_csv(f, &file)
    }

    /// The number of thrusters `K`: the length of every sample's `f` (0 only for a
    /// recording whose fields were emptied by hand; one from [`Recording::new`] or the
    /// reader has at least [`MIN_ROWS`] samples and `K >= 1`).
    pub fn nu(&self) -> usize {
        self.samples.first().map_or(0, |s| s.f.len())
    }

    /// The time the samples span, s: last time stamp minus first (0 with fewer than two
    /// samples). The last command acts for one more `dt` beyond it.
    pub fn duration(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(first), Some(last)) => last.t - first.t,
            _ => 0.0,
        }
    }
}
