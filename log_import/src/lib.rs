//! `asv import`: a real vessel's log, in whatever columns and units its logger wrote,
//! turned into the recording format (`sim::recording`: `t,x,y,psi,u,v,r,f1..fK`, SI
//! units, a uniform step) that `asv diagnose`, `asv dataset` and `asv train` read.
//!
//! A TOML *map* says which raw column gives each recording column, and in which unit:
//!
//! ```toml
//! [log]
//! delimiter = ","          # optional (default ","): one character, e.g. ";" or "\t"
//! comment = "#"            # optional: lines starting with it are skipped
//!
//! [time]
//! column = "stamp"
//! unit = "iso8601"         # "s", "ms", "us", "ns" or "iso8601" (2024-05-01T12:00:00.25Z)
//!
//! [resample]               # optional
//! dt = 0.1                 # s; default: the median step between the log's rows (6 digits)
//! max_gap = 0.5            # s; default: 3 x the larger of dt and the median step
//!
//! [position]               # either latitude + longitude, or north + east
//! latitude = { column = "lat", unit = "deg" }     # "deg" or "rad"
//! longitude = { column = "lon", unit = "deg" }
//! origin = { latitude = 63.4389, longitude = 10.3987 }  # optional, degrees; default: the first fix
//! # north = { column = "pos_n", unit = "m" }      # "m", "km" or "ft"
//! # east = { column = "pos_e", unit = "m" }
//!
//! [heading]
//! column = "hdg"
//! unit = "deg"             # "deg" or "rad"
//! convention = "compass"   # "compass" (default): 0 = north, clockwise; "enu": 0 = east, counterclockwise
//!
//! [velocity]               # optional; each of u, v, r left out is derived (see below)
//! u = { column = "stw", unit = "kn" }             # "m/s", "kn" or "km/h"
//! r = { column = "gyro_z", unit = "deg/s", scale = -1.0 }   # "rad/s" or "deg/s"
//!
//! [[thruster]]             # f1; one table per thruster, in the recording's order
//! column = "rpm_port"
//! unit = "rpm"             # "N", "kN", or a command through a propeller map: "rpm", "percent"
//! quadratic = { forward = 2.0e-4, reverse = 1.2e-4 }  # thrust = k n |n|, k by the sign of n
//!
//! [[thruster]]             # f2
//! column = "bow_cmd"
//! unit = "percent"
//! table = [[-100.0, -6.0], [0.0, 0.0], [100.0, 9.5]]  # [command, N], interpolated linearly
//! ```
//!
//! Every column entry is `{ column, unit, scale, offset }`: the value used is
//! `(raw * scale + offset)` in `unit` (`scale` 1 and `offset` 0 by default), so any other
//! unit or sign is a scale away (a thrust logged in kgf: `unit = "N", scale = 9.80665`).
//!
//! **Frames and signs.** The recording is the simulator's (`sim::vessel`: `eta_dot =
//! R(psi) nu`): `x` north, `y` east, `psi` the heading from north towards east (a compass
//! heading in radians), `u` forward, `v` to starboard, `r` positive turning to starboard
//! (psi increasing). An ENU log (ROS REP 103: x east, y north, yaw from east
//! counterclockwise, body y to port, z up) maps `north` to its y, `east` to its x, uses
//! `convention = "enu"` (psi = pi/2 - yaw), and `scale = -1.0` on `v` and `r`.
//!
//! **Latitude/longitude** become north/east in the WGS-84 local tangent plane at the
//! origin, exactly (see [`geo`] for the method and its error: about 4 mm at 10 km from
//! the origin), and compass headings are corrected for meridian convergence.
//!
//! **Resampling, gaps, derived velocities**: see [`resample`]. In short, states are
//! interpolated linearly (heading unwrapped first, wrapped back to `(-pi, pi]` after),
//! commands are held until the next one, a step longer than `max_gap` in any mapped
//! column splits the log into segments, and missing body velocities come from central
//! differences of the resampled positions and heading, rotated into the body frame.
//! Times are written relative to the log's first kept row, on one grid `t = j dt` for
//! all segments.
//!
//! **Errors** are located and never panics: a bad map is `MAP.toml:LINE: key K: expected
//! ..., found ...`; a bad log `RAW.csv:LINE: column 'X': expected a number, found "..."`;
//! a mapped column the log lacks names the map's line, the closest header name, and the
//! names found. What the reader accepts is in [`raw`].
//!
//! **May depend on:** `sim` only (for the recording format it writes;
//! `tests/tests/architecture.rs` checks the edge).
//!
//! # Example
//!
//! Twelve rows at 100 ms of a vessel heading east (compass 90 deg) at 0.5 m/s,
//! one thruster logged in kN: one recording, in SI units, with the heading in
//! radians and the surge speed derived from the positions.
//!
//! ```
//! let map = log_import::Map::parse(
//!     r#"
//! [time]
//! column = "ms"
//! unit = "ms"
//!
//! [position]
//! north = { column = "n", unit = "m" }
//! east = { column = "e", unit = "m" }
//!
//! [heading]
//! column = "hdg"
//! unit = "deg"
//!
//! [[thruster]]
//! column = "thrust"
//! unit = "kN"
//! "#,
//!     "map.toml",
//! )
//! .unwrap();
//! let mut csv = String::from("ms,n,e,hdg,thrust\n");
//! for i in 0..12 {
//!     csv += &format!("{},0.0,{},90.0,0.002\n", 100 * i, 0.05 * i as f64);
//! }
//! let import = log_import::import(&map, csv.as_bytes(), "log.csv").unwrap();
//!
//! assert_eq!(import.recordings.len(), 1);
//! let rec = &import.recordings[0];
//! assert_eq!((rec.samples.len(), rec.dt), (12, 0.1));
//! let s = &rec.samples[5];
//! assert!((s.q[1] - 0.25).abs() < 1e-9 && s.q[0].abs() < 1e-9, "{:?}", s.q);
//! assert!((s.q[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
//! assert!((s.q[3] - 0.5).abs() < 1e-6 && s.q[4].abs() < 1e-6, "u, v: {:?}", s.q);
//! assert!((s.f[0] - 2.0).abs() < 1e-9);
//! ```

pub mod geo;
pub mod map;
pub mod raw;
pub mod resample;
pub mod time;

pub use map::Map;
use std::fmt;
use std::path::Path;

/// Why an import failed. Every message names the file and, where there is one, the line.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// The map is not valid TOML, or a key holds what the map does not allow.
    #[error("{file}:{line}: {}{message}", key_prefix(.key))]
    Map {
        /// The map file.
        file: String,
        /// Its line, 1-based.
        line: usize,
        /// The offending key (`heading.unit`), empty when the TOML parser reported it.
        key: String,
        /// What was expected and found.
        message: String,
    },
    /// A column the map names is not in the log's header.
    #[error(
        "{map}:{line}: key {key}: column '{column}' is not in {log}'s header (line {header_line}); {}columns found: {found}",
        suggest(.suggestion)
    )]
    MissingColumn {
        /// The map file.
        map: String,
        /// The map's line naming the column.
        line: usize,
        /// The map key (`heading.column`).
        key: String,
        /// The column name.
        column: String,
        /// The log file.
        log: String,
        /// The header's line in the log.
        header_line: usize,
        /// The closest header name, if it looks like a typo of the column.
        suggestion: Option<String>,
        /// The header's names, quoted, comma-separated.
        found: String,
    },
    /// A row of the log cannot be read.
    #[error("{file}:{line}: {}{message}", column_prefix(.column))]
    Log {
        /// The log file.
        file: String,
        /// The line, 1-based.
        line: usize,
        /// The column, empty for a row-level problem (field count, quoting).
        column: String,
        /// What was expected and found.
        message: String,
    },
    /// The log reads, but holds nothing to write.
    #[error("{file}: {message}")]
    Data {
        /// The log file.
        file: String,
        /// Why.
        message: String,
    },
}

fn key_prefix(key: &str) -> String {
    if key.is_empty() {
        String::new()
    } else {
        format!("key {key}: ")
    }
}

fn column_prefix(column: &str) -> String {
    if column.is_empty() {
        String::new()
    } else {
        format!("column '{column}': ")
    }
}

fn suggest(s: &Option<String>) -> String {
    s.as_ref().map(|s| format!("did you mean '{s}'? ")).unwrap_or_default()
}

/// One written segment, for the summary.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentInfo {
    /// Start, s after the log's first kept row.
    pub start: f64,
    /// Samples.
    pub samples: usize,
    /// Duration, s.
    pub duration: f64,
    /// First and last log line inside it.
    pub lines: (usize, usize),
}

/// What an import did.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Data rows read.
    pub rows_read: usize,
    /// Rows dropped for an empty time field.
    pub no_time: raw::Dropped,
    /// Rows dropped for a time not after the previous row's.
    pub not_increasing: raw::Dropped,
    /// Kept rows outside every written segment (in gaps, or in stretches too short).
    pub outside: usize,
    /// Stretches between gaps dropped for being shorter than `MIN_ROWS` samples.
    pub short_stretches: usize,
    /// The resampling step, s, and whether it was the median raw step.
    pub dt: f64,
    /// Whether `dt` was the log's median step (not given in the map).
    pub dt_is_median: bool,
    /// The gap threshold, s.
    pub max_gap: f64,
    /// The recording columns computed rather than read (`u`, `v`, `r`).
    pub derived: Vec<&'static str>,
    /// The local frame's origin, degrees (lat/lon logs).
    pub origin: Option<(f64, f64)>,
    /// The segments, in time order.
    pub segments: Vec<SegmentInfo>,
}

/// A time in seconds for people: at most 6 significant digits, so that a
/// computed `3 x 0.1` reads 0.3, not 0.30000000000000004.
fn seconds(t: f64) -> String {
    let s = format!("{t:.6e}");
    s.parse::<f64>().map_or(s, |v| v.to_string())
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let source = if self.dt_is_median { " (the log's median step)" } else { "" };
        writeln!(
            f,
            "  rows read: {}, resampled at dt = {} s{source}, gaps over {} s split",
            self.rows_read,
            seconds(self.dt),
            seconds(self.max_gap)
        )?;
        let line = |d: &raw::Dropped| d.first_line.map_or(String::new(), |l| format!(", first at line {l}"));
        if self.no_time.count > 0 {
            writeln!(f, "  dropped {} rows without a time stamp{}", self.no_time.count, line(&self.no_time))?;
        }
        if self.not_increasing.count > 0 {
            writeln!(
                f,
                "  dropped {} rows whose time was not after the previous row's{}",
                self.not_increasing.count,
                line(&self.not_increasing)
            )?;
        }
        if self.outside > 0 || self.short_stretches > 0 {
            writeln!(
                f,
                "  dropped {} rows in gaps or in {} stretches shorter than {} samples",
                self.outside,
                self.short_stretches,
                sim::recording::MIN_ROWS
            )?;
        }
        if let Some((lat, lon)) = self.origin {
            writeln!(f, "  local frame origin: {lat:.7} deg N, {lon:.7} deg E (x north, y east)")?;
        }
        if !self.derived.is_empty() {
            writeln!(f, "  derived from positions and heading: {}", self.derived.join(", "))?;
        }
        let total: f64 = self.segments.iter().map(|s| s.duration).sum();
        writeln!(f, "  {} segments, {:.1} s in all", self.segments.len(), total)?;
        for (i, s) in self.segments.iter().enumerate() {
            writeln!(
                f,
                "    segment {}: {} samples, {:.1} s from t = {:.3} s (log lines {}-{})",
                i + 1,
                s.samples,
                s.duration,
                s.start,
                s.lines.0,
                s.lines.1
            )?;
        }
        Ok(())
    }
}

/// An import's result: one recording per segment, and the summary.
#[derive(Debug)]
pub struct Import {
    /// The recordings, in time order.
    pub recordings: Vec<sim::recording::Recording>,
    /// What was done.
    pub summary: Summary,
}

/// Imports `log` (the raw CSV's bytes, named `log_name` in errors) through `map`.
pub fn import(map: &Map, log: &[u8], log_name: &str) -> Result<Import, ImportError> {
    let rows = raw::read(map, log, log_name)?;
    let Some(median) = resample::median_step(&rows) else {
        return Err(ImportError::Data {
            file: log_name.to_owned(),
            message: format!("{} rows with a usable time stamp, expected at least two", rows.rows.len()),
        });
    };
    let dt = map.dt.unwrap_or(median);
    let max_gap = map.max_gap.unwrap_or(3.0 * dt.max(median));
    let out = resample::resample(map, &rows, dt, max_gap, log_name)?;
    if out.segments.is_empty() {
        return Err(ImportError::Data {
            file: log_name.to_owned(),
            message: format!(
                "no stretch of at least {} samples at dt = {dt} s in which every mapped column has values at most \
                 max_gap = {max_gap} s apart ({} shorter stretches); expected a longer log, a smaller dt or a larger max_gap",
                sim::recording::MIN_ROWS,
                out.short
            ),
        });
    }
    let derived = ["u", "v", "r"].into_iter().zip(&map.velocity).filter(|(_, c)| c.is_none()).map(|(n, _)| n).collect();
    let summary = Summary {
        rows_read: rows.read,
        no_time: rows.no_time,
        not_increasing: rows.not_increasing,
        outside: out.outside,
        short_stretches: out.short,
        dt,
        dt_is_median: map.dt.is_none(),
        max_gap,
        derived,
        origin: out.origin,
        segments: out
            .segments
            .iter()
            .map(|s| SegmentInfo {
                start: s.start,
                samples: s.recording.samples.len(),
                duration: s.recording.duration(),
                lines: s.lines,
            })
            .collect(),
    };
    Ok(Import { recordings: out.segments.into_iter().map(|s| s.recording).collect(), summary })
}

/// Reads a file whole; errors name it.
fn read(path: &Path) -> Result<Vec<u8>, ImportError> {
    std::fs::read(path).map_err(|source| ImportError::Io { file: path.display().to_string(), source })
}

/// Reads the map at `map` and the log at `log`, and imports.
pub fn import_files(map: &Path, log: &Path) -> Result<Import, ImportError> {
    let map_name = map.display().to_string();
    let src = read(map)?;
    let src = String::from_utf8(src).map_err(|e| ImportError::Map {
        file: map_name.clone(),
        line: 1,
        key: String::new(),
        message: format!("expected UTF-8 text (TOML), found invalid UTF-8 at byte {}", e.utf8_error().valid_up_to()),
    })?;
    let map = Map::parse(&src, &map_name)?;
    import(&map, &read(log)?, &log.display().to_string())
}
