//! Reading the vessel's raw CSV log: the header, the mapped columns, one converted value
//! per mapped column and row.
//!
//! Raw logs come from many loggers, so the reader accepts what loggers commonly write and
//! rejects only what cannot be read unambiguously:
//!
//! - the header is the first line that is neither blank nor a comment (`[log] comment`);
//!   blank and comment lines are skipped anywhere;
//! - fields are separated by `[log] delimiter` (`,` by default) and may be quoted with
//!   `"` (a quote inside a quoted field is written `""`; a quoted field cannot span lines);
//!   whitespace around fields is ignored, and so is a byte order mark;
//! - only the mapped columns are read; the others may hold anything;
//! - an empty field, or `nan` / `NaN`, in a mapped column other than time means "no value
//!   in this row" (multi-rate loggers leave such holes), and that column is interpolated
//!   or held from its neighbours; anything else that is not a finite number is an error
//!   that names the file, line and column;
//! - a row without a time stamp, or whose time is not after the previous kept row's
//!   (a duplicate stamp, a clock step backwards), is dropped and counted in the summary.

use crate::map::{show, Column, Map, Position, TimeFormat};
use crate::ImportError;

/// Rows dropped for one reason: how many and the first one's line.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Dropped {
    /// Rows dropped.
    pub count: usize,
    /// The first dropped row's line (1-based).
    pub first_line: Option<usize>,
}

impl Dropped {
    fn add(&mut self, line: usize) {
        self.count += 1;
        self.first_line.get_or_insert(line);
    }
}

/// One kept row: its time and one SI value per mapped column after time, in
/// [`Map::columns`] order; `NaN` marks "no value in this row" (every read value is finite).
#[derive(Clone, Debug)]
pub struct Row {
    /// The row's line, 1-based.
    pub line: usize,
    /// Time, s (absolute, as the log writes it).
    pub t: f64,
    /// Values, SI (angles in radians, thrusts in N).
    pub values: Vec<f64>,
}

/// The log's rows.
#[derive(Debug)]
pub struct Rows {
    /// Data rows read (after the header; blank and comment lines not counted).
    pub read: usize,
    /// Kept rows, strictly increasing in time.
    pub rows: Vec<Row>,
    /// Rows dropped for an empty time field.
    pub no_time: Dropped,
    /// Rows dropped for a time not after the previous kept row's.
    pub not_increasing: Dropped,
}

/// Splits one line into fields (see the module docs for quoting).
fn split_fields(line: &str, delimiter: char) -> Result<Vec<String>, String> {
    let blank = |c: char| c != delimiter && (c == ' ' || c == '\t');
    let mut fields = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        while chars.peek().is_some_and(|&c| blank(c)) {
            chars.next();
        }
        let mut field = String::new();
        if chars.peek() == Some(&'"') {
            chars.next();
            loop {
                match chars.next() {
                    None => {
                        return Err(format!(
                            "field {}: a quoted field is not closed on this line (a quote inside one is written \"\")",
                            fields.len() + 1
                        ))
                    }
                    Some('"') if chars.peek() == Some(&'"') => {
                        chars.next();
                        field.push('"');
                    }
                    Some('"') => break,
                    Some(c) => field.push(c),
                }
            }
            while chars.peek().is_some_and(|&c| blank(c)) {
                chars.next();
            }
            if chars.peek().is_some_and(|&c| c != delimiter) {
                return Err(format!("field {}: text after the closing quote", fields.len() + 1));
            }
        } else {
            while let Some(&c) = chars.peek() {
                if c == delimiter {
                    break;
                }
                field.push(c);
                chars.next();
            }
            field.truncate(field.trim_end().len());
        }
        fields.push(field);
        if chars.next().is_none() {
            return Ok(fields);
        }
    }
}

/// The header name closest to `name`, if it is a likely typo.
fn closest<'a>(name: &str, header: &'a [String]) -> Option<&'a str> {
    let lower = name.to_lowercase();
    header
        .iter()
        .map(|h| (strsim::normalized_damerau_levenshtein(&lower, &h.to_lowercase()), h))
        .filter(|(score, _)| *score >= 0.5)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, h)| h.as_str())
}

/// The header's names for a message: quoted, at most 40 of them.
fn found_names(header: &[String]) -> String {
    let mut names: Vec<String> = header.iter().take(40).map(|h| show(h)).collect();
    if header.len() > 40 {
        names.push(format!("... ({} in all)", header.len()));
    }
    names.join(", ")
}

/// The header's index of every mapped column.
fn resolve(map: &Map, header: &[String], header_line: usize, file: &str) -> Result<Vec<usize>, ImportError> {
    map.columns()
        .into_iter()
        .map(|c| {
            let found: Vec<usize> = (0..header.len()).filter(|&i| header[i] == c.name).collect();
            match found.as_slice() {
                [i] => Ok(*i),
                [] => Err(ImportError::MissingColumn {
                    map: map.file.clone(),
                    line: c.line,
                    key: c.key.clone(),
                    column: c.name.clone(),
                    log: file.to_owned(),
                    header_line,
                    suggestion: closest(&c.name, header).map(str::to_owned),
                    found: found_names(header),
                }),
                [first, second, ..] => Err(ImportError::Map {
                    file: map.file.clone(),
                    line: c.line,
                    key: c.key.clone(),
                    message: format!(
                        "column {} is named twice in {file}'s header (line {header_line}, fields {} and {}); expected a unique name",
                        show(&c.name),
                        first + 1,
                        second + 1
                    ),
                }),
            }
        })
        .collect()
}

/// Parses one mapped value: `Ok(None)` for "no value in this row".
fn number(text: &str, column: &Column, file: &str, line: usize) -> Result<Option<f64>, ImportError> {
    let err = |message: String| ImportError::Log { file: file.to_owned(), line, column: column.name.clone(), message };
    if text.is_empty() || text.eq_ignore_ascii_case("nan") {
        return Ok(None);
    }
    let raw: f64 = text.parse().map_err(|_| err(format!("expected a number, found {}", show(text))))?;
    if !raw.is_finite() {
        return Err(err(format!("expected a finite number, found {}", show(text))));
    }
    let value = column.convert(raw);
    if !value.is_finite() {
        return Err(err(format!(
            "{} times scale {} plus offset {} in {} is not a finite number",
            show(text),
            column.scale,
            column.offset,
            column.unit
        )));
    }
    Ok(Some(value))
}

/// The time of a row, in seconds, or `None` for an empty field. ISO-8601 stamps are
/// counted from `base`, the first stamp's whole second, to keep their precision.
fn time(text: &str, map: &Map, base: &mut Option<i64>, file: &str, line: usize) -> Result<Option<f64>, ImportError> {
    match map.time_format {
        TimeFormat::Number => number(text, &map.time, file, line),
        TimeFormat::Iso8601 if text.is_empty() => Ok(None),
        TimeFormat::Iso8601 => match crate::time::parse_iso8601(text) {
            Some((seconds, fraction)) => Ok(Some((seconds - *base.get_or_insert(seconds)) as f64 + fraction)),
            None => Err(ImportError::Log {
                file: file.to_owned(),
                line,
                column: map.time.name.clone(),
                message: format!("expected an ISO-8601 time such as 2024-05-01T12:00:00.5Z, found {}", show(text)),
            }),
        },
    }
}

/// Checks a converted value against what its quantity allows (latitudes, propeller tables).
fn check(
    map: &Map,
    columns: &[&Column],
    slot: usize,
    value: f64,
    text: &str,
    file: &str,
    line: usize,
) -> Result<f64, ImportError> {
    let column = columns[slot + 1];
    let err = |message: String| ImportError::Log { file: file.to_owned(), line, column: column.name.clone(), message };
    if let Position::LatLon { .. } = map.position {
        let limit = if slot == 0 { 90.0 } else { 360.0 };
        if slot < 2 && value.abs() > f64::to_radians(limit) {
            let what = if slot == 0 { "latitude" } else { "longitude" };
            return Err(err(format!(
                "expected a {what} within +-{limit} deg, found {} ({} deg)",
                show(text),
                value.to_degrees()
            )));
        }
    }
    let first_thruster = columns.len() - map.thrusters.len() - 1;
    if slot >= first_thruster {
        let thruster = &map.thrusters[slot - first_thruster];
        return thruster.map.thrust(value).filter(|f| f.is_finite()).ok_or_else(|| {
            let range = match &thruster.map {
                crate::map::ThrustMap::Table(p) => format!(
                    "within the propeller table's commands [{}, {}]",
                    p.first().map_or(0.0, |p| p.0),
                    p.last().map_or(0.0, |p| p.0)
                ),
                _ => "whose thrust is finite".to_owned(),
            };
            err(format!("expected a command {range}, found {} ({value} {})", show(text), column.unit))
        });
    }
    Ok(value)
}

/// Reads the log `bytes`; `file` names it in errors.
pub fn read(map: &Map, bytes: &[u8], file: &str) -> Result<Rows, ImportError> {
    let text = String::from_utf8_lossy(bytes);
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let skipped = |l: &str| {
        let l = l.trim();
        l.is_empty() || map.comment.as_deref().is_some_and(|c| l.starts_with(c))
    };
    let mut lines = text.split('\n').enumerate().map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)));
    let Some((header_line, header)) = lines.by_ref().find(|(_, l)| !skipped(l)) else {
        return Err(ImportError::Data { file: file.to_owned(), message: "no header line (the log is empty)".into() });
    };
    let header = split_fields(header, map.delimiter).map_err(|message| ImportError::Log {
        file: file.to_owned(),
        line: header_line,
        column: String::new(),
        message,
    })?;
    let index = resolve(map, &header, header_line, file)?;
    let columns = map.columns();

    let mut base = None;
    let mut rows = Rows { read: 0, rows: Vec::new(), no_time: Dropped::default(), not_increasing: Dropped::default() };
    for (line, text) in lines {
        if skipped(text) {
            continue;
        }
        rows.read += 1;
        let fields = split_fields(text, map.delimiter).map_err(|message| ImportError::Log {
            file: file.to_owned(),
            line,
            column: String::new(),
            message,
        })?;
        if fields.len() != header.len() {
            return Err(ImportError::Log {
                file: file.to_owned(),
                line,
                column: String::new(),
                message: format!("found {} fields, expected {} (one per header column)", fields.len(), header.len()),
            });
        }
        let Some(t) = time(&fields[index[0]], map, &mut base, file, line)? else {
            rows.no_time.add(line);
            continue;
        };
        let mut values = Vec::with_capacity(index.len() - 1);
        for (slot, (&i, column)) in index.iter().zip(&columns).skip(1).enumerate() {
            let text = &fields[i];
            values.push(match number(text, column, file, line)? {
                Some(v) => check(map, &columns, slot, v, text, file, line)?,
                None => f64::NAN,
            });
        }
        if rows.rows.last().is_some_and(|r: &Row| t <= r.t) {
            rows.not_increasing.add(line);
            continue;
        }
        rows.rows.push(Row { line, t, values });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::split_fields;

    #[test]
    fn fields_with_quotes_and_blanks() {
        let f = split_fields(r#" a , "b,c" ,"say ""hi""",,  "#, ',').unwrap();
        assert_eq!(f, vec!["a", "b,c", "say \"hi\"", "", ""]);
        assert_eq!(split_fields("1\t2\t", '\t').unwrap(), vec!["1", "2", ""]);
        assert_eq!(split_fields("", ',').unwrap(), vec![""]);
        assert!(split_fields(r#"a,"open"#, ',').unwrap_err().contains("field 2"));
        assert!(split_fields(r#""x" y,1"#, ',').unwrap_err().contains("after the closing quote"));
    }
}
