//! The map file: which raw column gives each recording column, and in which unit.
//!
//! Parsed with serde into span-carrying structs, then validated by hand so that every
//! error names the map's line and the key (`MAP.toml:LINE: key heading.unit: expected
//! ..., found ...`). The format is documented with an example in the crate docs.

use crate::ImportError;
use serde::Deserialize;
use std::f64::consts::PI;
use toml::Spanned;

/// One raw column and how its text becomes an SI value: `(raw * scale + offset) * factor`,
/// where `factor` comes from the unit (e.g. `kn` -> 1852/3600).
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    /// The column's name in the log's header.
    pub name: String,
    /// The map key that named it (`velocity.u.column`), for messages.
    pub key: String,
    /// The map's line of that key's value, for messages.
    pub line: usize,
    /// Multiplies the raw value (before the unit).
    pub scale: f64,
    /// Added to the scaled raw value (before the unit).
    pub offset: f64,
    /// The unit's factor to SI (or to the propeller map's input unit).
    pub factor: f64,
    /// The unit as written in the map, for the summary.
    pub unit: String,
}

impl Column {
    /// The SI value of a raw value.
    pub fn convert(&self, raw: f64) -> f64 {
        (raw * self.scale + self.offset) * self.factor
    }
}

/// How the time column is written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeFormat {
    /// A number, converted by the column's factor (s, ms, us, ns).
    Number,
    /// An ISO-8601 / RFC 3339 date and time.
    Iso8601,
}

/// Where positions come from.
#[derive(Clone, Debug, PartialEq)]
pub enum Position {
    /// Geodetic latitude and longitude (converted to radians by the columns), mapped to
    /// the local tangent plane around `origin` (radians; the first fix when `None`).
    LatLon {
        /// Latitude column.
        latitude: Column,
        /// Longitude column.
        longitude: Column,
        /// `(latitude, longitude)` of the frame's origin, rad.
        origin: Option<(f64, f64)>,
    },
    /// Local north and east positions, m (recording x = north, y = east).
    NorthEast {
        /// North column.
        north: Column,
        /// East column.
        east: Column,
    },
}

/// What the heading column's zero and sense are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Convention {
    /// 0 = north, clockwise seen from above (compass, NED yaw): the recording's psi.
    Compass,
    /// 0 = east, counterclockwise seen from above (ENU yaw, ROS REP 103): psi = pi/2 - yaw.
    Enu,
}

/// How a thruster column becomes a thrust in newtons.
#[derive(Clone, Debug, PartialEq)]
pub enum ThrustMap {
    /// The column is a thrust already (N after the unit).
    Direct,
    /// `thrust = forward * n * |n|` for `n >= 0`, `reverse * n * |n|` for `n < 0`.
    Quadratic {
        /// Forward coefficient, N per unit^2.
        forward: f64,
        /// Reverse coefficient, N per unit^2.
        reverse: f64,
    },
    /// `(command, thrust)` points, commands strictly increasing, interpolated linearly;
    /// a command outside the table is an error.
    Table(Vec<(f64, f64)>),
}

impl ThrustMap {
    /// The thrust (N) for a command, or `None` outside a table's range.
    pub fn thrust(&self, n: f64) -> Option<f64> {
        match self {
            ThrustMap::Direct => Some(n),
            ThrustMap::Quadratic { forward, reverse } => {
                Some(if n >= 0.0 { forward * n * n.abs() } else { reverse * n * n.abs() })
            }
            ThrustMap::Table(points) => {
                let first = points.first()?;
                let last = points.last()?;
                if !(n >= first.0 && n <= last.0) {
                    return None;
                }
                // points.len() >= 2 and n is inside, so a bracketing pair exists.
                let w = points.windows(2).find(|w| n <= w[1].0)?;
                let ((c0, f0), (c1, f1)) = (w[0], w[1]);
                Some(f0 + (f1 - f0) * (n - c0) / (c1 - c0))
            }
        }
    }
}

/// One thruster: its column and propeller map.
#[derive(Clone, Debug, PartialEq)]
pub struct Thruster {
    /// The command column.
    pub column: Column,
    /// Command to thrust.
    pub map: ThrustMap,
}

/// A validated map.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    /// The map file's name, for messages.
    pub file: String,
    /// The log's field separator.
    pub delimiter: char,
    /// Lines starting with this are skipped (none when `None`).
    pub comment: Option<String>,
    /// The time column.
    pub time: Column,
    /// How it is written.
    pub time_format: TimeFormat,
    /// The resampling step, s (the median raw step when `None`).
    pub dt: Option<f64>,
    /// A raw step longer than this splits the log, s (default: 3 x max(dt, median step)).
    pub max_gap: Option<f64>,
    /// Positions.
    pub position: Position,
    /// The heading column (radians after the unit).
    pub heading: Column,
    /// Its convention.
    pub convention: Convention,
    /// Surge, sway and yaw-rate columns; `None` = derived from positions and heading.
    pub velocity: [Option<Column>; 3],
    /// The thrusters, f1..fK in map order.
    pub thrusters: Vec<Thruster>,
}

/// A column entry as written: `{ column = "...", unit = "...", scale = .., offset = .. }`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    column: Spanned<String>,
    unit: Spanned<String>,
    scale: Option<Spanned<f64>>,
    offset: Option<Spanned<f64>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct LogSection {
    delimiter: Option<Spanned<String>>,
    comment: Option<Spanned<String>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ResampleSection {
    dt: Option<Spanned<f64>>,
    max_gap: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Origin {
    latitude: Spanned<f64>,
    longitude: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PositionSection {
    latitude: Option<Spanned<Spec>>,
    longitude: Option<Spanned<Spec>>,
    origin: Option<Spanned<Origin>>,
    north: Option<Spanned<Spec>>,
    east: Option<Spanned<Spec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HeadingSection {
    column: Spanned<String>,
    unit: Spanned<String>,
    scale: Option<Spanned<f64>>,
    offset: Option<Spanned<f64>>,
    convention: Option<Spanned<String>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct VelocitySection {
    u: Option<Spec>,
    v: Option<Spec>,
    r: Option<Spec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Quadratic {
    forward: Spanned<f64>,
    reverse: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ThrusterSection {
    column: Spanned<String>,
    unit: Spanned<String>,
    scale: Option<Spanned<f64>>,
    offset: Option<Spanned<f64>>,
    quadratic: Option<Spanned<Quadratic>>,
    table: Option<Spanned<Vec<Spanned<Vec<f64>>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    log: LogSection,
    time: Spec,
    #[serde(default)]
    resample: ResampleSection,
    position: Spanned<PositionSection>,
    heading: HeadingSection,
    #[serde(default)]
    velocity: VelocitySection,
    thruster: Option<Spanned<Vec<Spanned<ThrusterSection>>>>,
}

/// Units of one quantity: (name, factor to SI).
type Units = &'static [(&'static str, f64)];

const TIME_UNITS: Units = &[("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9), ("iso8601", 1.0)];
const LENGTH_UNITS: Units = &[("m", 1.0), ("km", 1000.0), ("ft", 0.3048)];
const ANGLE_UNITS: Units = &[("deg", PI / 180.0), ("rad", 1.0)];
const SPEED_UNITS: Units = &[("m/s", 1.0), ("kn", 1852.0 / 3600.0), ("km/h", 1.0 / 3.6)];
const RATE_UNITS: Units = &[("rad/s", 1.0), ("deg/s", PI / 180.0)];
/// `rpm` and `percent` are the propeller map's input units, not converted.
const THRUST_UNITS: Units = &[("N", 1.0), ("kN", 1000.0), ("rpm", 1.0), ("percent", 1.0)];

/// The 1-based line of a byte offset.
pub(crate) fn line_at(src: &str, offset: usize) -> usize {
    let end = offset.min(src.len());
    src.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

/// The dotted key (`velocity.u.unit`, `thruster[2].column`) whose key or value spans
/// `offset`, the innermost one; empty if none does (or the text is not TOML). Used to
/// name the key in the TOML deserializer's errors, which carry only a span.
fn key_at(src: &str, offset: usize) -> String {
    use toml::de::{DeTable, DeValue};
    // A table's own span need not cover its keys (a `[header]` table spans its header),
    // so every child is searched, and the innermost match wins.
    fn find(value: &DeValue, offset: usize) -> Option<String> {
        let inside = |span: std::ops::Range<usize>| span.start <= offset && offset < span.end.max(span.start + 1);
        let children: Vec<(String, &toml::Spanned<DeValue>, Option<std::ops::Range<usize>>)> = match value {
            DeValue::Table(table) => table.iter().map(|(k, v)| (k.get_ref().to_string(), v, Some(k.span()))).collect(),
            DeValue::Array(items) => items.iter().enumerate().map(|(i, v)| (format!("[{}]", i + 1), v, None)).collect(),
            _ => return None,
        };
        for (name, v, key_span) in children {
            let join = |sub: String| {
                if sub.starts_with('[') || sub.is_empty() {
                    name.clone() + &sub
                } else {
                    format!("{name}.{sub}")
                }
            };
            if let Some(sub) = find(v.get_ref(), offset) {
                return Some(join(sub));
            }
            if key_span.is_some_and(inside) || inside(v.span()) {
                return Some(join(String::new()));
            }
        }
        None
    }
    let Ok(root) = DeTable::parse(src) else { return String::new() };
    find(&DeValue::Table(root.get_ref().clone()), offset).unwrap_or_default()
}

/// Builds located map errors.
struct Ctx<'a> {
    src: &'a str,
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, offset: usize, key: &str, message: String) -> ImportError {
        ImportError::Map { file: self.file.to_owned(), line: line_at(self.src, offset), key: key.to_owned(), message }
    }

    /// A finite number, or an error at its span.
    fn finite(&self, value: &Spanned<f64>, key: &str, what: &str) -> Result<f64, ImportError> {
        let v = *value.get_ref();
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(value.span().start, key, format!("expected {what}, found {v}")))
        }
    }

    fn positive(&self, value: &Spanned<f64>, key: &str) -> Result<f64, ImportError> {
        let v = self.finite(value, key, "a positive number of seconds")?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(value.span().start, key, format!("expected a positive number of seconds, found {v}")))
        }
    }

    fn unit(&self, unit: &Spanned<String>, key: &str, units: Units) -> Result<f64, ImportError> {
        let found = unit.get_ref();
        match units.iter().find(|(name, _)| name == found) {
            Some(&(_, factor)) => Ok(factor),
            None => {
                let names: Vec<String> = units.iter().map(|(n, _)| format!("\"{n}\"")).collect();
                Err(self.err(
                    unit.span().start,
                    key,
                    format!("expected one of {}, found {}", names.join(", "), show(found)),
                ))
            }
        }
    }

    /// A column from its parts; `key` is the entry's key (`velocity.u`).
    fn column(
        &self,
        key: &str,
        name: &Spanned<String>,
        unit: &Spanned<String>,
        scale: Option<&Spanned<f64>>,
        offset: Option<&Spanned<f64>>,
        units: Units,
    ) -> Result<Column, ImportError> {
        let factor = self.unit(unit, &format!("{key}.unit"), units)?;
        if name.get_ref().trim().is_empty() {
            return Err(self.err(
                name.span().start,
                &format!("{key}.column"),
                "expected a column name, found \"\"".into(),
            ));
        }
        let scale = match scale {
            Some(s) => self.finite(s, &format!("{key}.scale"), "a finite number")?,
            None => 1.0,
        };
        let offset = match offset {
            Some(s) => self.finite(s, &format!("{key}.offset"), "a finite number")?,
            None => 0.0,
        };
        Ok(Column {
            name: name.get_ref().trim().to_owned(),
            key: format!("{key}.column"),
            line: line_at(self.src, name.span().start),
            scale,
            offset,
            factor,
            unit: unit.get_ref().clone(),
        })
    }

    fn spec(&self, key: &str, spec: &Spec, units: Units) -> Result<Column, ImportError> {
        self.column(key, &spec.column, &spec.unit, spec.scale.as_ref(), spec.offset.as_ref(), units)
    }
}

/// User text in a message, escaped and shortened.
pub(crate) fn show(text: &str) -> String {
    let short: String = text.chars().take(40).collect();
    let ellipsis = if short.len() < text.len() { "..." } else { "" };
    format!("\"{}{ellipsis}\"", short.escape_debug())
}

impl Map {
    /// Parses and validates a map; `file` names it in errors.
    pub fn parse(src: &str, file: &str) -> Result<Map, ImportError> {
        let cx = Ctx { src, file };
        let raw: File = toml::from_str(src).map_err(|e| {
            let offset = e.span().map_or(0, |r| r.start);
            ImportError::Map {
                file: file.to_owned(),
                line: line_at(src, offset),
                key: key_at(src, offset),
                message: e.message().trim().to_owned(),
            }
        })?;

        let delimiter = match &raw.log.delimiter {
            None => ',',
            Some(d) => {
                let mut chars = d.get_ref().chars();
                match (chars.next(), chars.next()) {
                    (Some(c), None) if c != '"' && c != '\n' && c != '\r' => c,
                    _ => {
                        return Err(cx.err(
                            d.span().start,
                            "log.delimiter",
                            format!("expected one character (not a quote or line end), found {}", show(d.get_ref())),
                        ))
                    }
                }
            }
        };
        let comment = match &raw.log.comment {
            None => None,
            Some(c) if c.get_ref().is_empty() => {
                return Err(cx.err(c.span().start, "log.comment", "expected a non-empty prefix, found \"\"".into()))
            }
            Some(c) => Some(c.get_ref().clone()),
        };

        let time = cx.spec("time", &raw.time, TIME_UNITS)?;
        let time_format = if raw.time.unit.get_ref() == "iso8601" {
            if let Some(s) = raw.time.scale.as_ref().or(raw.time.offset.as_ref()) {
                return Err(cx.err(
                    s.span().start,
                    if raw.time.scale.is_some() { "time.scale" } else { "time.offset" },
                    "expected no scale or offset with unit \"iso8601\" (time stamps are absolute)".into(),
                ));
            }
            TimeFormat::Iso8601
        } else {
            TimeFormat::Number
        };

        let dt = raw.resample.dt.as_ref().map(|d| cx.positive(d, "resample.dt")).transpose()?;
        let max_gap = raw.resample.max_gap.as_ref().map(|d| cx.positive(d, "resample.max_gap")).transpose()?;
        if let (Some(dt), Some(gap)) = (dt, &raw.resample.max_gap) {
            if *gap.get_ref() < dt {
                return Err(cx.err(
                    gap.span().start,
                    "resample.max_gap",
                    format!("expected at least resample.dt = {dt} s, found {}", gap.get_ref()),
                ));
            }
        }

        let position = position(&cx, &raw.position)?;
        let h = &raw.heading;
        let heading = cx.column("heading", &h.column, &h.unit, h.scale.as_ref(), h.offset.as_ref(), ANGLE_UNITS)?;
        let convention = match &h.convention {
            None => Convention::Compass,
            Some(c) => match c.get_ref().as_str() {
                "compass" => Convention::Compass,
                "enu" => Convention::Enu,
                other => {
                    return Err(cx.err(
                        c.span().start,
                        "heading.convention",
                        format!("expected \"compass\" or \"enu\", found {}", show(other)),
                    ))
                }
            },
        };

        let vel = &raw.velocity;
        let velocity = [
            vel.u.as_ref().map(|s| cx.spec("velocity.u", s, SPEED_UNITS)).transpose()?,
            vel.v.as_ref().map(|s| cx.spec("velocity.v", s, SPEED_UNITS)).transpose()?,
            vel.r.as_ref().map(|s| cx.spec("velocity.r", s, RATE_UNITS)).transpose()?,
        ];

        let no_thrusters = Spanned::new(0..0, Vec::new());
        let thrusters = raw.thruster.as_ref().unwrap_or(&no_thrusters);
        if thrusters.get_ref().is_empty() {
            return Err(cx.err(
                thrusters.span().start,
                "thruster",
                "expected at least one [[thruster]] table (the recording's f1..fK)".into(),
            ));
        }
        let thrusters =
            thrusters.get_ref().iter().enumerate().map(|(k, t)| thruster(&cx, k, t)).collect::<Result<Vec<_>, _>>()?;

        Ok(Map {
            file: file.to_owned(),
            delimiter,
            comment,
            time,
            time_format,
            dt,
            max_gap,
            position,
            heading,
            convention,
            velocity,
            thrusters,
        })
    }

    /// Every column the map reads, in a fixed order: time, the two position columns,
    /// heading, the mapped velocities, the thrusters.
    pub fn columns(&self) -> Vec<&Column> {
        let (a, b) = match &self.position {
            Position::LatLon { latitude, longitude, .. } => (latitude, longitude),
            Position::NorthEast { north, east } => (north, east),
        };
        let mut all = vec![&self.time, a, b, &self.heading];
        all.extend(self.velocity.iter().flatten());
        all.extend(self.thrusters.iter().map(|t| &t.column));
        all
    }
}

fn position(cx: &Ctx, p: &Spanned<PositionSection>) -> Result<Position, ImportError> {
    let s = p.get_ref();
    let at = p.span().start;
    let expected = "expected either `latitude` and `longitude` or `north` and `east`";
    match (&s.latitude, &s.longitude, &s.north, &s.east) {
        (Some(lat), Some(lon), None, None) => {
            let latitude = cx.spec("position.latitude", lat.get_ref(), ANGLE_UNITS)?;
            let longitude = cx.spec("position.longitude", lon.get_ref(), ANGLE_UNITS)?;
            let origin = match &s.origin {
                None => None,
                Some(o) => {
                    let o = o.get_ref();
                    let la = cx.finite(&o.latitude, "position.origin.latitude", "a latitude in degrees")?;
                    let lo = cx.finite(&o.longitude, "position.origin.longitude", "a longitude in degrees")?;
                    if la.abs() > 90.0 {
                        return Err(cx.err(
                            o.latitude.span().start,
                            "position.origin.latitude",
                            format!("expected degrees in [-90, 90], found {la}"),
                        ));
                    }
                    if lo.abs() > 360.0 {
                        return Err(cx.err(
                            o.longitude.span().start,
                            "position.origin.longitude",
                            format!("expected degrees in [-360, 360], found {lo}"),
                        ));
                    }
                    Some((la.to_radians(), lo.to_radians()))
                }
            };
            Ok(Position::LatLon { latitude, longitude, origin })
        }
        (None, None, Some(n), Some(e)) => {
            if let Some(o) = &s.origin {
                return Err(cx.err(
                    o.span().start,
                    "position.origin",
                    "expected no origin with north/east positions (they are local already)".into(),
                ));
            }
            let north = cx.spec("position.north", n.get_ref(), LENGTH_UNITS)?;
            let east = cx.spec("position.east", e.get_ref(), LENGTH_UNITS)?;
            Ok(Position::NorthEast { north, east })
        }
        (lat, lon, n, e) => {
            let given: Vec<&str> = [("latitude", lat.is_some()), ("longitude", lon.is_some())]
                .into_iter()
                .chain([("north", n.is_some()), ("east", e.is_some())])
                .filter(|(_, g)| *g)
                .map(|(k, _)| k)
                .collect();
            let found = if given.is_empty() { "none of them".to_owned() } else { given.join(", ") };
            Err(cx.err(at, "position", format!("{expected}, found {found}")))
        }
    }
}

fn thruster(cx: &Ctx, k: usize, t: &Spanned<ThrusterSection>) -> Result<Thruster, ImportError> {
    let key = format!("thruster[{}]", k + 1);
    let s = t.get_ref();
    let column = cx.column(&key, &s.column, &s.unit, s.scale.as_ref(), s.offset.as_ref(), THRUST_UNITS)?;
    let force = matches!(s.unit.get_ref().as_str(), "N" | "kN");
    if force {
        let extra = s.quadratic.as_ref().map(|q| q.span().start).or(s.table.as_ref().map(|t| t.span().start));
        if let Some(at) = extra {
            return Err(cx.err(at, &key, "expected no propeller map with a thrust unit (N, kN)".into()));
        }
        return Ok(Thruster { column, map: ThrustMap::Direct });
    }
    let map = match (&s.quadratic, &s.table) {
        (None, None) => {
            return Err(cx.err(
                s.unit.span().start,
                &key,
                format!(
                    "expected a propeller map (`quadratic = {{ forward = .., reverse = .. }}` or \
                     `table = [[command, N], ..]`) for unit {}",
                    show(s.unit.get_ref())
                ),
            ))
        }
        (Some(_), Some(t)) => {
            return Err(cx.err(t.span().start, &key, "expected `quadratic` or `table`, found both".into()));
        }
        (Some(q), None) => {
            let q = q.get_ref();
            let forward = cx.finite(&q.forward, &format!("{key}.quadratic.forward"), "a finite coefficient")?;
            let reverse = cx.finite(&q.reverse, &format!("{key}.quadratic.reverse"), "a finite coefficient")?;
            ThrustMap::Quadratic { forward, reverse }
        }
        (None, Some(table)) => ThrustMap::Table(thrust_table(cx, &format!("{key}.table"), table)?),
    };
    Ok(Thruster { column, map })
}

fn thrust_table(cx: &Ctx, key: &str, table: &Spanned<Vec<Spanned<Vec<f64>>>>) -> Result<Vec<(f64, f64)>, ImportError> {
    let rows = table.get_ref();
    if rows.len() < 2 {
        return Err(cx.err(
            table.span().start,
            key,
            format!("expected at least two [command, thrust] points, found {}", rows.len()),
        ));
    }
    let mut points = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        let at = row.span().start;
        let &[c, f] = row.get_ref().as_slice() else {
            return Err(cx.err(
                at,
                key,
                format!("point {}: expected [command, thrust], found {} numbers", i + 1, row.get_ref().len()),
            ));
        };
        if !(c.is_finite() && f.is_finite()) {
            return Err(cx.err(at, key, format!("point {}: expected finite numbers, found [{c}, {f}]", i + 1)));
        }
        if let Some(&(previous, _)) = points.last() {
            if c <= previous {
                return Err(cx.err(
                    at,
                    key,
                    format!("point {}: expected commands strictly increasing, found {c} after {previous}", i + 1),
                ));
            }
        }
        points.push((c, f));
    }
    Ok(points)
}
