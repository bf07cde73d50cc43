//! Tick positions and labels: linear axes with a fixed number of decimals, and logarithmic axes.

use std::ops::Range;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::text::fmt_num;

/// Tick label for a logarithmic axis: plain decimals from 0.001 to 99999, otherwise (e.g. `1e-8`, `2.5e6`)
/// scientific; at most three significant digits, no trailing zeros.
pub(crate) fn log_tick(v: &f64) -> String {
    let v = *v;
    if !(v > 0.0 && v.is_finite()) {
        return fmt_num(v);
    }
    let trim = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    let exponent = v.log10().floor();
    if (-3.0..=4.0).contains(&exponent) {
        let decimals = (2.0 - exponent).max(0.0) as usize;
        trim(&format!("{v:.decimals$}"))
    } else {
        let s = format!("{v:.2e}");
        let (mantissa, exponent) = s.split_once('e').expect("`{:e}` output has an exponent");
        format!("{}e{exponent}", trim(mantissa))
    }
}

/// Tick values of a logarithmic axis.
pub(crate) struct LogTicks {
    /// Labelled, with a major grid line.
    pub(crate) bold: Vec<f64>,
    /// Minor grid lines.
    pub(crate) light: Vec<f64>,
    /// `bold` are linear ticks (the range is too narrow for anything else): label them as such.
    pub(crate) linear: bool,
}

/// Ticks of a logarithmic axis over the positive `range`, at most `max_labels` labelled: the densest of
/// powers of ten (every few decades if there are too many; evenly spaced, they may be up to 1.5 times
/// `max_labels`), 1-2-5 and 1..9 times powers of ten that fits, provided it gives at least 3 ticks; otherwise
/// (less than about a factor 1.5) linear ticks.
pub(crate) fn log_ticks(range: &Range<f64>, max_labels: usize) -> LogTicks {
    let (lo, hi) = (range.start.min(range.end), range.start.max(range.end));
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    // `m * 10^k` for every k that is a multiple of `every`, parsed from decimal so that e.g. 1e-8 is exact.
    let multiples = |mantissas: &[u32], every: i32| -> Vec<f64> {
        (k0..=k1)
            .filter(|k| k.rem_euclid(every) == 0)
            .flat_map(|k| mantissas.iter().map(move |m| format!("{m}e{k}").parse::<f64>().unwrap_or(f64::NAN)))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let all_mantissas: Vec<u32> = (1..=9).collect();
    let decades = multiples(&[1], 1);
    let every = decades.len().div_ceil((max_labels + max_labels / 2).max(1)).max(1) as i32;
    let decade_ticks = (multiples(&[1], every), every == 1);
    // Denser sets, the densest first; each is a superset of `decade_ticks` when `every` is 1.
    let denser =
        if every == 1 { vec![(multiples(&all_mantissas, 1), false), (multiples(&[1, 2, 5], 1), true)] } else { vec![] };
    let (bold, minor_by_mantissa) =
        denser.into_iter().find(|(bold, _)| bold.len() <= max_labels).unwrap_or(decade_ticks);
    if bold.len() < 3 {
        let linear = RangedCoordf64::from(lo..hi);
        return LogTicks { bold: linear.key_points(max_labels), light: vec![], linear: true };
    }
    let light = if !minor_by_mantissa {
        decades
    } else if k1 - k0 <= 40 {
        multiples(&all_mantissas, 1)
    } else {
        vec![]
    };
    LogTicks { bold, light, linear: false }
}

/// Tick label formatter for an axis over `range` with at most `labels` ticks: as many decimals as the
/// tick spacing needs (plotters picks spacings of 1, 2 or 5 times a power of ten), the same for every tick.
pub(crate) fn tick_formatter(range: &Range<f64>, labels: usize) -> impl Fn(&f64) -> String {
    let step = (range.end - range.start).abs() / labels.max(1) as f64;
    let decimals = if step > 0.0 && step.is_finite() { (-step.log10()).ceil().clamp(0.0, 9.0) as usize } else { 3 };
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        // No "-0" / "-0.00" for values that round to zero.
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::log_padded;

    #[test]
    fn log_ticks_are_compact() {
        let cases = [
            (1e-8, "1e-8"),
            (3.0000000000000004e-8, "3e-8"),
            (2.5e6, "2.5e6"),
            (1e-3, "0.001"),
            (0.02, "0.02"),
            (1.0, "1"),
            (2.5, "2.5"),
            (100.0, "100"),
            (1e4, "10000"),
            (1e5, "1e5"),
        ];
        for (v, s) in cases {
            assert_eq!(log_tick(&v), s, "{v:e}");
        }
        let r = log_padded((1e-8, 1e2), 0.05);
        assert!((r.start.log10() + 8.5).abs() < 1e-9 && (r.end.log10() - 2.5).abs() < 1e-9, "{r:?}");
        let r = log_padded((4.0, 4.0), 0.05);
        assert!((r.start - 2.0).abs() < 1e-12 && (r.end - 8.0).abs() < 1e-12, "{r:?}");

        // Eleven decades (a typical PSD): all labelled, minor lines at 2..9 times each.
        let ticks = log_ticks(&log_padded((1e-8, 1e2), 0.05), 10);
        assert_eq!(ticks.bold, [1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2]);
        // 4e-9..9e-9, 1e-8..9e1 and 1e2..3e2.
        assert_eq!(ticks.light.len(), 6 + 10 * 9 + 3);
        assert!(!ticks.linear);
        // Twenty decades: every other one labelled, all of them as grid lines.
        let ticks = log_ticks(&(1e-10..1e10), 10);
        assert_eq!(ticks.bold.len(), 11);
        assert_eq!(ticks.bold[..3], [1e-10, 1e-8, 1e-6]);
        assert_eq!(ticks.light.len(), 21);
        // Six decades: all labelled, minor lines at 2..9 times each.
        let ticks = log_ticks(&(1e-3..1e3), 10);
        assert_eq!(ticks.bold, [1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3]);
        assert_eq!(ticks.light.len(), 6 * 9 + 1);
        assert_eq!(log_ticks(&(0.5..15.0), 10).bold, [0.5, 1.0, 2.0, 5.0, 10.0]);
        // No power of ten in the range.
        assert_eq!(log_ticks(&(1.91..5.23), 10).bold, [2.0, 3.0, 4.0, 5.0]);
        assert_eq!(log_ticks(&(150.0..450.0), 6).bold, [200.0, 300.0, 400.0]);
        // Too narrow for anything but linear ticks.
        let ticks = log_ticks(&(2.1..2.4), 10);
        assert!(ticks.linear && ticks.bold.len() >= 3, "{:?}", ticks.bold);
        assert!(ticks.bold.iter().all(|v| (2.1..=2.4).contains(v)), "{:?}", ticks.bold);
    }
}
