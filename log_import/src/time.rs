//! ISO-8601 time stamps, without a date-time crate: the importer needs only "seconds
//! since an epoch" from one fixed family of layouts, so a small strict parser is less
//! to trust than a general one.
//!
//! Accepted: `YYYY-MM-DD`, then `T`, `t` or one space, then `HH:MM:SS` with an optional
//! fraction (`.` or `,`, any number of digits), then an optional zone: `Z`, `z`,
//! `+HH:MM`, `+HHMM` or `+HH` (or `-`). A stamp without a zone is taken as UTC; since
//! only differences between stamps matter, that is right whenever the whole log is in
//! one zone. Leap seconds (`:60`) are rejected: a log that has one would repeat a second.

/// Days from 1970-01-01 to the given civil date (proleptic Gregorian).
///
/// Counting from March makes the leap day the last day of the counted year, so the day
/// of the year is a fixed formula of the month: `(153 m + 2) / 5` days precede month `m`
/// (March = 0), which reproduces the 31/30 pattern March..February.
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let m = (month + 9) % 12;
    let day_of_year = (153 * m + 2) / 5 + day - 1;
    let leap_days = y.div_euclid(4) - y.div_euclid(100) + y.div_euclid(400);
    // 719_468 = days from 0000-03-01 to 1970-01-01 in this count.
    365 * y + leap_days + day_of_year - 719_468
}

fn days_in_month(year: i64, month: i64) -> i64 {
    let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
    match month {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Reads exactly `n` ASCII digits at `*at`.
fn digits(b: &[u8], at: &mut usize, n: usize) -> Option<i64> {
    let slice = b.get(*at..*at + n)?;
    if !slice.iter().all(u8::is_ascii_digit) {
        return None;
    }
    *at += n;
    Some(slice.iter().fold(0, |acc, &d| acc * 10 + i64::from(d - b'0')))
}

fn expect(b: &[u8], at: &mut usize, c: u8) -> Option<()> {
    (b.get(*at) == Some(&c)).then(|| *at += 1)
}

/// `(whole seconds, fraction)` since 1970-01-01T00:00:00Z of an ISO-8601 stamp, or
/// `None` if it is not one. The whole seconds stay an integer so that differences of
/// stamps keep the fraction's full precision (an `f64` of 1.8e9 s resolves only 0.2 us).
pub fn parse_iso8601(text: &str) -> Option<(i64, f64)> {
    let b = text.as_bytes();
    let mut at = 0;
    let year = digits(b, &mut at, 4)?;
    expect(b, &mut at, b'-')?;
    let month = digits(b, &mut at, 2)?;
    expect(b, &mut at, b'-')?;
    let day = digits(b, &mut at, 2)?;
    if !(1..=12).contains(&month) || !(1..=days_in_month(year, month)).contains(&day) {
        return None;
    }
    match b.get(at) {
        Some(b'T' | b't' | b' ') => at += 1,
        _ => return None,
    }
    let hour = digits(b, &mut at, 2)?;
    expect(b, &mut at, b':')?;
    let minute = digits(b, &mut at, 2)?;
    expect(b, &mut at, b':')?;
    let second = digits(b, &mut at, 2)?;
    if hour > 23 || minute > 59 || second > 59 {
        return None;
    }
    let mut fraction = 0.0;
    if matches!(b.get(at), Some(b'.' | b',')) {
        at += 1;
        let start = at;
        let mut scale = 0.1;
        while let Some(d) = b.get(at).filter(|d| d.is_ascii_digit()) {
            fraction += f64::from(d - b'0') * scale;
            scale *= 0.1;
            at += 1;
        }
        if at == start {
            return None;
        }
    }
    let zone = match b.get(at) {
        None => 0,
        Some(b'Z' | b'z') => {
            at += 1;
            0
        }
        Some(&sign @ (b'+' | b'-')) => {
            at += 1;
            let zh = digits(b, &mut at, 2)?;
            let zm = if at == b.len() {
                0
            } else {
                let _ = expect(b, &mut at, b':');
                digits(b, &mut at, 2)?
            };
            if zh > 23 || zm > 59 {
                return None;
            }
            let offset = zh * 3600 + zm * 60;
            if sign == b'+' {
                offset
            } else {
                -offset
            }
        }
        Some(_) => return None,
    };
    if at != b.len() {
        return None;
    }
    let seconds = days_from_civil(year, month, day) * 86_400 + hour * 3600 + minute * 60 + second - zone;
    Some((seconds, fraction))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Days from 1970-01-01 by walking the calendar one month at a time: a second,
    /// independent count to check the closed formula against.
    fn days_by_walking(year: i64, month: i64, day: i64) -> i64 {
        let mut days = 0;
        let (mut y, mut m) = (1970, 1);
        while (y, m) < (year, month) {
            days += days_in_month(y, m);
            m += 1;
            if m == 13 {
                (y, m) = (y + 1, 1);
            }
        }
        days + day - 1
    }

    #[test]
    fn formula_matches_walking_the_calendar() {
        for year in 1970..2101 {
            for month in 1..=12 {
                for day in [1, 15, days_in_month(year, month)] {
                    assert_eq!(
                        days_from_civil(year, month, day),
                        days_by_walking(year, month, day),
                        "{year}-{month}-{day}"
                    );
                }
            }
        }
    }

    fn seconds(text: &str) -> Option<f64> {
        parse_iso8601(text).map(|(s, f)| s as f64 + f)
    }

    #[test]
    fn known_epoch_seconds() {
        // Widely published Unix times.
        assert_eq!(seconds("1970-01-01T00:00:00Z"), Some(0.0));
        assert_eq!(seconds("2000-01-01T00:00:00Z"), Some(946_684_800.0));
        assert_eq!(seconds("2001-09-09T01:46:40Z"), Some(1_000_000_000.0));
        assert_eq!(seconds("2038-01-19T03:14:07Z"), Some(2_147_483_647.0));
        // The same instant in other zones and layouts.
        assert_eq!(seconds("2001-09-09T03:46:40+02:00"), Some(1_000_000_000.0));
        assert_eq!(seconds("2001-09-08 20:16:40-0530"), Some(1_000_000_000.0));
        assert_eq!(seconds("2001-09-09t01:46:40"), Some(1_000_000_000.0));
        let t = seconds("2024-02-29T12:00:00.25Z").unwrap();
        assert!((t - 1_709_208_000.25).abs() < 1e-6, "{t}");
        let t = seconds("2024-02-29T12:00:00,125+01").unwrap();
        assert!((t - (1_709_208_000.125 - 3600.0)).abs() < 1e-6, "{t}");
    }

    #[test]
    fn rejects_what_is_not_a_stamp() {
        for bad in [
            "",
            "2024-02-30T00:00:00Z",
            "2023-02-29T00:00:00Z",
            "2024-13-01T00:00:00Z",
            "2024-01-01",
            "2024-01-01T24:00:00Z",
            "2024-01-01T12:00:60Z",
            "2024-01-01T12:00:00.Z",
            "2024-01-01T12:00:00ZZ",
            "2024-01-01T12:00:00+2",
            "2024-1-01T12:00:00Z",
            "12:00:00",
            "1700000000",
            "2024-01-01T12:00:00 Z",
            "２024-01-01T12:00:00Z",
        ] {
            assert_eq!(seconds(bad), None, "{bad:?}");
        }
    }
}
