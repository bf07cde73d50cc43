//! Input validation and preparation: lengths, finite samples, polyline pieces and axis ranges.

use std::ops::Range;

use crate::draw::Line;
use crate::style::PALETTE;
use crate::PlotError;

pub(crate) fn check_len(name: &str, len: usize, reference: &str, expected: usize) -> Result<(), PlotError> {
    if len == expected {
        Ok(())
    } else {
        Err(PlotError::LengthMismatch { name: name.into(), len, reference: reference.into(), expected })
    }
}

/// A labelled (x, y) series must not be empty and its x and y must have the same length.
pub(crate) fn check_series(label: &str, x: &[f64], y: &[f64]) -> Result<(), PlotError> {
    if x.is_empty() {
        return Err(PlotError::Empty(format!("x of series `{label}`")));
    }
    check_len(&format!("y of series `{label}`"), y.len(), &format!("x of series `{label}`"), x.len())
}

/// The validated labelled (x, y) `series` as solid lines in palette order, keeping the finite samples whose y
/// satisfies `keep_y` (the others break the line).
pub(crate) fn line_series(
    series: &[(&str, &[f64], &[f64])],
    keep_y: impl Fn(f64) -> bool,
) -> Result<Vec<Line>, PlotError> {
    if series.is_empty() {
        return Err(PlotError::Empty("series".into()));
    }
    let line = |k: usize, &(label, x, y): &(&str, &[f64], &[f64])| {
        check_series(label, x, y)?;
        let pieces = segments_where(x, y, |i| keep_y(y[i]));
        Ok(Line::solid(Some(label.to_string()), pieces, PALETTE[k % PALETTE.len()], 3))
    };
    series.iter().enumerate().map(|(k, s)| line(k, s)).collect()
}

/// Polyline pieces of the finite points `(x[i], y[i])`; a non-finite coordinate ends a piece.
pub(crate) fn segments(x: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    segments_where(x, y, |_| true)
}

/// Like [`segments`], restricted to the indices where `keep` holds.
pub(crate) fn segments_where(x: &[f64], y: &[f64], keep: impl Fn(usize) -> bool) -> Vec<Vec<(f64, f64)>> {
    let mut pieces = Vec::new();
    let mut current = Vec::new();
    for (i, (&xi, &yi)) in x.iter().zip(y).enumerate() {
        if keep(i) && xi.is_finite() && yi.is_finite() {
            current.push((xi, yi));
        } else if !current.is_empty() {
            pieces.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        pieces.push(current);
    }
    pieces
}

/// Smallest and largest finite value, or an error naming `what`.
pub(crate) fn value_range(what: &str, values: impl Iterator<Item = f64>) -> Result<(f64, f64), PlotError> {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        Err(PlotError::NoFiniteData(what.into()))
    } else if !(hi - lo).is_finite() {
        Err(PlotError::Unplottable(what.into()))
    } else {
        Ok((lo, hi))
    }
}

/// `[lo, hi]` widened by `frac` of its span on both sides (or by a unit-ish amount if the span is zero).
pub(crate) fn padded((lo, hi): (f64, f64), frac: f64) -> Range<f64> {
    let span = hi - lo;
    let pad = if span > 0.0 {
        span * frac
    } else if lo == 0.0 {
        1.0
    } else {
        lo.abs() * 0.1
    };
    (lo - pad)..(hi + pad)
}

/// A logarithmic axis over the positive `[lo, hi]`, widened on both sides by `frac` of its span in decades
/// (by a factor of 2 if the span is zero).
pub(crate) fn log_padded((lo, hi): (f64, f64), frac: f64) -> Range<f64> {
    let (a, b) = (lo.ln(), hi.ln());
    let pad = if b > a { (b - a) * frac } else { std::f64::consts::LN_2 };
    let start = (a - pad).exp();
    // Subnormal data may underflow to 0, which has no place on a log axis.
    (if start > 0.0 { start } else { lo })..(b + pad).exp().min(f64::MAX)
}

/// A time axis: the exact data range, widened only if it is a single instant.
pub(crate) fn time_range(what: &str, values: impl Iterator<Item = f64>) -> Result<Range<f64>, PlotError> {
    let (lo, hi) = value_range(what, values)?;
    Ok(if hi > lo { lo..hi } else { padded((lo, hi), 0.0) })
}
