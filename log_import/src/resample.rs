//! From irregular per-column samples to recordings at a uniform step.
//!
//! Every mapped quantity is its own series (the rows where it has a value), so a
//! multi-rate log loses nothing to rows that hold only some columns. Then:
//!
//! 1. **Gaps.** A step longer than `max_gap` between two consecutive samples of any
//!    series splits the log there. The stretches every series covers without such a gap
//!    are the candidate segments; one shorter than [`MIN_ROWS`] samples is dropped.
//! 2. **Grid.** One grid for the whole log, `t = j dt` from its first row: each
//!    segment gets the grid times inside its stretch (from the latest of the series'
//!    first samples after the gap to the earliest of their last before the next).
//! 3. **States** (positions, heading, logged velocities) are interpolated linearly
//!    between the two samples around each grid time. The heading is unwrapped first
//!    (each step taken as the shorter way round, so samples must be less than half a
//!    turn apart), interpolated, corrected for meridian convergence, and wrapped back to
//!    `(-pi, pi]`.
//! 4. **Commands** are held (zero-order hold): the value at a grid time is the last
//!    command logged at or before it, as a command acts until the next one.
//! 5. **Derived velocities.** A velocity the map does not give is computed on the grid
//!    from the interpolated positions and the unwrapped heading: the time derivatives
//!    `x_dot, y_dot, psi_dot` by central differences `(s[k+1] - s[k-1]) / (2 dt)` (the
//!    second-order one-sided `(-3 s[0] + 4 s[1] - s[2]) / (2 dt)` at the ends), then
//!    rotated into the body frame, `u = cos(psi) x_dot + sin(psi) y_dot`,
//!    `v = -sin(psi) x_dot + cos(psi) y_dot`, `r = psi_dot` (the inverse of the
//!    simulator's `eta_dot = R(psi) nu`). The truncation error is `dt^2 / 6` times the
//!    third derivative; no filter is applied, so position noise of `s` metres becomes
//!    velocity noise of about `s / (dt sqrt 2)`: choose a `dt` that averages it down, or
//!    map logged velocities.

use crate::geo::Frame;
use crate::map::{Convention, Map, Position};
use crate::raw::Rows;
use crate::ImportError;
use sim::recording::{Recording, Sample, MIN_ROWS};
use std::f64::consts::PI;

/// The most samples one import writes (about 1 GB in memory): a guard against a `dt`
/// far below the log's step.
pub const MAX_SAMPLES: usize = 10_000_000;

/// One quantity's samples.
#[derive(Clone, Debug, Default)]
struct Series {
    t: Vec<f64>,
    v: Vec<f64>,
}

impl Series {
    fn push(&mut self, t: f64, v: f64) {
        self.t.push(t);
        self.v.push(v);
    }

    /// The stretches `[first, last]` without a step longer than `max_gap`.
    fn runs(&self, max_gap: f64) -> Vec<(f64, f64)> {
        let mut runs = Vec::new();
        let Some(&first) = self.t.first() else { return runs };
        let mut start = first;
        for w in self.t.windows(2) {
            if w[1] - w[0] > max_gap {
                runs.push((start, w[0]));
                start = w[1];
            }
        }
        runs.push((start, *self.t.last().unwrap_or(&first)));
        runs
    }

    /// The index of the last sample at or before `t`, advancing `cursor` (grid times
    /// only increase, so each lookup starts where the last one ended). A sample within
    /// a nanosecond after `t` counts as at it, so a command logged at a grid time up to
    /// the rounding of `start + k dt` is held from that grid time.
    fn before(&self, t: f64, cursor: &mut usize) -> usize {
        let t = t + 1e-9 + 1e-12 * t.abs();
        while *cursor + 1 < self.t.len() && self.t[*cursor + 1] <= t {
            *cursor += 1;
        }
        *cursor
    }

    /// Linear interpolation at `t` (clamped to the ends).
    fn linear(&self, t: f64, cursor: &mut usize) -> f64 {
        let i = self.before(t, cursor);
        match (self.t.get(i), self.t.get(i + 1)) {
            (Some(&t0), Some(&t1)) if t > t0 => {
                let w = ((t - t0) / (t1 - t0)).min(1.0);
                self.v[i] + w * (self.v[i + 1] - self.v[i])
            }
            _ => self.v.get(i).copied().unwrap_or(0.0),
        }
    }

    /// Zero-order hold at `t`.
    fn hold(&self, t: f64, cursor: &mut usize) -> f64 {
        let i = self.before(t, cursor);
        self.v.get(i).copied().unwrap_or(0.0)
    }
}

/// The stretches both lists cover (each sorted and disjoint).
fn intersect(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let (mut i, mut j, mut out) = (0, 0, Vec::new());
    while i < a.len() && j < b.len() {
        let (lo, hi) = (a[i].0.max(b[j].0), a[i].1.min(b[j].1));
        if lo <= hi {
            out.push((lo, hi));
        }
        if a[i].1 < b[j].1 {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

/// `a` wrapped to `(-pi, pi]`.
pub fn wrap(a: f64) -> f64 {
    let w = a - 2.0 * PI * ((a + PI) / (2.0 * PI)).floor();
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// Time derivative of uniformly sampled `s` (see the module docs); `s.len() >= 3`.
fn derivative(s: &[f64], dt: f64) -> Vec<f64> {
    let n = s.len();
    (0..n)
        .map(|k| {
            if k == 0 {
                (-3.0 * s[0] + 4.0 * s[1] - s[2]) / (2.0 * dt)
            } else if k == n - 1 {
                (3.0 * s[n - 1] - 4.0 * s[n - 2] + s[n - 3]) / (2.0 * dt)
            } else {
                (s[k + 1] - s[k - 1]) / (2.0 * dt)
            }
        })
        .collect()
}

/// The series of one import: position (north, east, north angle), heading, velocities,
/// thrusters.
struct AllSeries {
    north: Series,
    east: Series,
    north_angle: Series,
    heading: Series,
    velocity: [Option<Series>; 3],
    thrusters: Vec<Series>,
    /// The frame's origin, degrees, for lat/lon logs.
    origin: Option<(f64, f64)>,
}

fn series(map: &Map, rows: &Rows) -> AllSeries {
    let mut s = AllSeries {
        north: Series::default(),
        east: Series::default(),
        north_angle: Series::default(),
        heading: Series::default(),
        velocity: std::array::from_fn(|i| map.velocity[i].as_ref().map(|_| Series::default())),
        thrusters: vec![Series::default(); map.thrusters.len()],
        origin: None,
    };
    let mut frame: Option<Frame> = None;
    if let Position::LatLon { origin: Some((lat0, lon0)), .. } = map.position {
        frame = Some(Frame::new(lat0, lon0));
        s.origin = Some((lat0.to_degrees(), lon0.to_degrees()));
    }
    let mut heading = Series::default();
    // Times relative to the first row: the grid's steps are then exact to far below the
    // recording's tolerance, which absolute epoch times (1.8e9 s) would not be.
    let t0 = rows.rows.first().map_or(0.0, |r| r.t);
    for row in &rows.rows {
        let v = &row.values;
        let t = row.t - t0;
        if !v[0].is_nan() && !v[1].is_nan() {
            let (n, e, gamma) = match map.position {
                Position::NorthEast { .. } => (v[0], v[1], 0.0),
                Position::LatLon { .. } => {
                    let f = *frame.get_or_insert_with(|| {
                        s.origin = Some((v[0].to_degrees(), v[1].to_degrees()));
                        Frame::new(v[0], v[1])
                    });
                    let [n, e] = f.north_east(v[0], v[1]);
                    (n, e, f.north_angle(v[0], v[1]))
                }
            };
            s.north.push(t, n);
            s.east.push(t, e);
            s.north_angle.push(t, gamma);
        }
        if !v[2].is_nan() {
            let psi = match map.convention {
                Convention::Compass => v[2],
                Convention::Enu => PI / 2.0 - v[2],
            };
            heading.push(t, psi);
        }
        // After position and heading come the mapped velocities, then the thrusters.
        let rest = s.velocity.iter_mut().flatten().chain(&mut s.thrusters);
        for (series, &value) in rest.zip(&v[3..]) {
            if !value.is_nan() {
                series.push(t, value);
            }
        }
    }
    // Unwrap: each step the shorter way round.
    let mut previous: Option<f64> = None;
    for (&t, &psi) in heading.t.iter().zip(&heading.v) {
        let value = match previous {
            None => psi,
            Some(p) => p + wrap(psi - p),
        };
        s.heading.push(t, value);
        previous = Some(value);
    }
    s
}

/// The median step between kept rows, rounded to 6 significant digits (so that a
/// logger's 100 ms, read as `0.100000000000000009`, is 0.1), or `None` with fewer than
/// two rows.
pub fn median_step(rows: &Rows) -> Option<f64> {
    let mut steps: Vec<f64> = rows.rows.windows(2).map(|w| w[1].t - w[0].t).collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    // Formatting and parsing a finite positive number cannot fail; the fallback is
    // the unrounded median.
    Some(format!("{median:.5e}").parse().unwrap_or(median))
}

/// A written segment: where it starts in the log and its recording.
#[derive(Debug)]
pub struct Segment {
    /// Start time relative to the first kept row, s (the recording's first `t`).
    pub start: f64,
    /// First and last log line inside it.
    pub lines: (usize, usize),
    /// The recording.
    pub recording: Recording,
}

/// The outcome of resampling.
#[derive(Debug)]
pub struct Resampled {
    /// Segments of at least [`MIN_ROWS`] samples, in time order.
    pub segments: Vec<Segment>,
    /// Stretches dropped for having fewer than [`MIN_ROWS`] samples.
    pub short: usize,
    /// Kept rows outside every written segment.
    pub outside: usize,
    /// The frame's origin (degrees) for lat/lon logs.
    pub origin: Option<(f64, f64)>,
}

/// Resamples `rows` at `dt` with gaps longer than `max_gap`; `file` names the log.
pub fn resample(map: &Map, rows: &Rows, dt: f64, max_gap: f64, file: &str) -> Result<Resampled, ImportError> {
    let s = series(map, rows);
    let mut all: Vec<&Series> = vec![&s.north, &s.heading];
    all.extend(s.velocity.iter().flatten());
    all.extend(&s.thrusters);
    // A column without a single value is worth naming (a wrong column mapped, say).
    let mut names: Vec<&str> = match &map.position {
        Position::LatLon { latitude, .. } => vec![&latitude.name],
        Position::NorthEast { north, .. } => vec![&north.name],
    };
    names.push(&map.heading.name);
    names.extend(map.velocity.iter().flatten().map(|c| c.name.as_str()));
    names.extend(map.thrusters.iter().map(|t| t.column.name.as_str()));
    if let Some(i) = all.iter().position(|series| series.t.is_empty()) {
        let (name, what) = (names[i], if i == 0 { " (with its pair, in the same rows)" } else { "" });
        return Err(ImportError::Data {
            file: file.to_owned(),
            message: format!("column '{name}'{what} has no values in any row with a time stamp"),
        });
    }
    let mut spans = s.north.runs(max_gap);
    for series in &all[1..] {
        spans = intersect(&spans, &series.runs(max_gap));
    }
    let t0 = rows.rows.first().map_or(0.0, |r| r.t);
    // Samples of each stretch: every grid time up to its end (a hair of slack so a span
    // of exactly n dt, up to rounding, gets its last sample).
    // All segments share one grid, the multiples of dt from the first row: index range
    // of a stretch, with a hair of slack for rounding at its ends.
    let first = |a: f64| (a / dt - 1e-9).ceil();
    let count = |(a, b): (f64, f64)| (b / dt + 1e-9).floor() - first(a) + 1.0;
    let total: f64 = spans.iter().map(|&span| count(span)).filter(|&n| n >= MIN_ROWS as f64).sum();
    if total > MAX_SAMPLES as f64 {
        return Err(ImportError::Data {
            file: file.to_owned(),
            message: format!(
                "resampling at dt = {dt} s would write {total:.0} samples (more than {MAX_SAMPLES}); expected a larger resample.dt"
            ),
        });
    }
    let mut out = Resampled { segments: Vec::new(), short: 0, outside: 0, origin: s.origin };
    let mut kept = Vec::new();
    for &(a, b) in &spans {
        let n = count((a, b));
        if n < MIN_ROWS as f64 {
            out.short += 1;
            continue;
        }
        let n = n as usize;
        let j0 = first(a);
        let grid: Vec<f64> = (0..n).map(|k| (j0 + k as f64) * dt).collect();
        let samples = segment(map, &s, &grid, dt);
        let start = grid[0];
        // Finite inputs can still overflow in a difference (positions near 1e308).
        let bad = samples.iter().find_map(|x| {
            let names = ["x", "y", "psi", "u", "v", "r"];
            x.q.iter().zip(names).find(|(v, _)| !v.is_finite()).map(|(_, name)| (x.t, name))
        });
        if let Some((t, name)) = bad {
            let line = rows.rows.iter().find(|r| r.t - t0 >= t).map_or(0, |r| r.line);
            return Err(ImportError::Log {
                file: file.to_owned(),
                line,
                column: String::new(),
                message: format!(
                    "{name} at t = {t:.3} s is not a finite number; expected positions and headings whose \
                     differences fit in a 64-bit float"
                ),
            });
        }
        let recording = Recording::new(samples).map_err(|e| ImportError::Data {
            file: file.to_owned(),
            message: format!("the segment starting {start:.3} s into the log is not a valid recording: {e}"),
        })?;
        let inside = |t: f64| t - t0 >= a && t - t0 <= b;
        let first = rows.rows.iter().find(|r| inside(r.t)).map_or(0, |r| r.line);
        let last = rows.rows.iter().rev().find(|r| inside(r.t)).map_or(0, |r| r.line);
        out.segments.push(Segment { start, lines: (first, last), recording });
        kept.push((a, b));
    }
    // A row counts as used when it falls inside a written segment's stretch.
    out.outside = rows.rows.iter().filter(|r| !kept.iter().any(|&(a, b)| r.t - t0 >= a && r.t - t0 <= b)).count();
    Ok(out)
}

/// The samples of one segment at the grid times.
fn segment(map: &Map, s: &AllSeries, grid: &[f64], dt: f64) -> Vec<Sample> {
    let mut c = [0usize; 4];
    let mut x = Vec::with_capacity(grid.len());
    let mut y = Vec::with_capacity(grid.len());
    let mut psi = Vec::with_capacity(grid.len());
    for &t in grid {
        x.push(s.north.linear(t, &mut c[0]));
        y.push(s.east.linear(t, &mut c[1]));
        psi.push(s.heading.linear(t, &mut c[2]) + s.north_angle.linear(t, &mut c[3]));
    }
    let (xd, yd, rd) = (derivative(&x, dt), derivative(&y, dt), derivative(&psi, dt));
    let mut logged: Vec<(Option<&crate::map::Column>, Option<&Series>, usize)> = Vec::new();
    for i in 0..3 {
        logged.push((map.velocity[i].as_ref(), s.velocity[i].as_ref(), 0));
    }
    let mut thrust_cursor = vec![0usize; s.thrusters.len()];
    grid.iter()
        .enumerate()
        .map(|(k, &t)| {
            let (sn, cs) = psi[k].sin_cos();
            let derived = [cs * xd[k] + sn * yd[k], -sn * xd[k] + cs * yd[k], rd[k]];
            let mut nu = [0.0; 3];
            for (i, (_, series, cursor)) in logged.iter_mut().enumerate() {
                nu[i] = match series {
                    Some(series) => series.linear(t, cursor),
                    None => derived[i],
                };
            }
            let f = s.thrusters.iter().zip(&mut thrust_cursor).map(|(series, cur)| series.hold(t, cur)).collect();
            Sample { t, q: [x[k], y[k], wrap(psi[k]), nu[0], nu[1], nu[2]], f }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intersections_and_runs() {
        let s = Series { t: vec![0.0, 1.0, 2.0, 6.0, 7.0, 20.0], v: vec![0.0; 6] };
        assert_eq!(s.runs(1.5), vec![(0.0, 2.0), (6.0, 7.0), (20.0, 20.0)]);
        let a = [(0.0, 2.0), (6.0, 7.0), (20.0, 20.0)];
        let b = [(1.0, 6.5), (19.0, 30.0)];
        assert_eq!(intersect(&a, &b), vec![(1.0, 2.0), (6.0, 6.5), (20.0, 20.0)]);
    }

    #[test]
    fn derivative_is_exact_on_quadratics() {
        // Central and second-order one-sided differences are exact for polynomials of
        // degree two.
        let dt = 0.1;
        let s: Vec<f64> = (0..10)
            .map(|k| {
                let t = k as f64 * dt;
                3.0 * t * t - 2.0 * t + 1.0
            })
            .collect();
        for (k, d) in derivative(&s, dt).iter().enumerate() {
            let t = k as f64 * dt;
            assert!((d - (6.0 * t - 2.0)).abs() < 1e-9, "{k}: {d}");
        }
    }

    #[test]
    fn wrap_range() {
        for a in [-10.0, -PI, -3.0, 0.0, 3.0, PI, 7.0, 1e6] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / (2.0 * PI)).fract().abs() < 1e-6 || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-6);
        }
    }
}
