//! Line charts (linear or logarithmic y, with vertical markers): one panel with a title and a legend.

use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::data::{line_series, log_padded, padded, time_range, value_range};
use crate::draw::{Cloud, Line};
use crate::legend::legend_strip;
use crate::panel::{draw_panel, Panel};
use crate::render::{write_figure, DrawResult, Figure};
use crate::text::titled;
use crate::PlotError;

/// Writes `<path_without_ext>.svg` and `<path_without_ext>.png`: the labelled (x, y) `series` on one chart
/// with a legend. Creates the parent directory if needed. Returns the paths written.
pub fn write_line_plot(
    path_without_ext: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, &[f64], &[f64])],
) -> Result<Vec<PathBuf>, PlotError> {
    let chart = LineChart { title, x_label, y_label, series, ..LineChart::default() };
    write_figure(path_without_ext, &series_figure(&chart)?)
}

/// Writes `<path_without_ext>.svg` and `<path_without_ext>.png`: like [`write_line_plot`], with a logarithmic
/// y axis. Samples with y <= 0 are skipped like non-finite ones (lines break there); at least one sample
/// with a finite x and a finite positive y is needed. Creates the parent directory if needed. Returns the
/// paths written.
pub fn write_log_plot(
    path_without_ext: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, &[f64], &[f64])],
) -> Result<Vec<PathBuf>, PlotError> {
    let chart = LineChart { title, x_label, y_label, series, log_y: true, ..LineChart::default() };
    write_figure(path_without_ext, &series_figure(&chart)?)
}

/// A vertical line across a [`LineChart`] at `x`, labelled at its top, e.g. "switch to learned MPC" at
/// 90 s. Marks an event on the x axis that no series shows by itself.
#[derive(Clone, Copy, Debug)]
pub struct Marker<'a> {
    /// Where, in x axis units; must be finite. The x axis is widened to include it.
    pub x: f64,
    /// The text written next to the line.
    pub label: &'a str,
}

/// A titled chart of named (x, y) series for [`line_chart`].
///
/// `Default` is an empty linear chart, so callers name only what they set:
/// `LineChart { title, series, log_y: true, ..LineChart::default() }`.
#[derive(Clone, Copy, Debug, Default)]
pub struct LineChart<'a> {
    /// Figure title.
    pub title: &'a str,
    /// x axis description, with unit.
    pub x_label: &'a str,
    /// y axis description, with unit.
    pub y_label: &'a str,
    /// `(label, x, y)`: one line each, in palette order, named in the legend. At least one, each non-empty
    /// with `x` and `y` of equal length.
    pub series: &'a [(&'a str, &'a [f64], &'a [f64])],
    /// Logarithmic y axis (e.g. loss curves, spectra): samples with y <= 0 are skipped like non-finite ones.
    pub log_y: bool,
    /// Vertical marker lines, drawn over the series.
    pub markers: &'a [Marker<'a>],
}

/// Writes `dir/<stem>.svg` and `dir/<stem>.png`: `chart`'s series on one panel with a legend, a linear or
/// logarithmic y axis and its labelled vertical markers. Creates `dir` if needed. Returns the paths written.
///
/// Non-finite samples (and with `log_y` non-positive ones) break the lines; a series with nothing drawable,
/// mismatched lengths and non-finite marker positions are errors, reported before anything is written.
pub fn line_chart(dir: &Path, stem: &str, chart: &LineChart) -> Result<Vec<PathBuf>, PlotError> {
    write_figure(&dir.join(stem), &series_figure(chart)?)
}

/// The validated figure of a [`LineChart`], shared by [`line_chart`], [`write_line_plot`] and
/// [`write_log_plot`] so that the three draw identically.
pub(crate) fn series_figure<'a>(chart: &LineChart<'a>) -> Result<LineFigure<'a>, PlotError> {
    for m in chart.markers {
        if !m.x.is_finite() {
            let name = format!("marker `{}`", m.label);
            return Err(PlotError::InvalidValue { name, value: m.x, reason: "must be finite" });
        }
    }
    let marker_x = || chart.markers.iter().map(|m| m.x);
    let (lines, y_range, x_range);
    if chart.log_y {
        lines = line_series(chart.series, |y| y > 0.0)?;
        let all = || lines.iter().flat_map(|l| l.segments.iter().flatten());
        y_range = log_padded(value_range("positive y of all series", all().map(|p| p.1))?, 0.05);
        x_range = time_range("x of all series", all().map(|p| p.0).chain(marker_x()))?;
    } else {
        lines = line_series(chart.series, |_| true)?;
        let all = || lines.iter().flat_map(|l| l.segments.iter().flatten());
        x_range = time_range("x of all series", all().map(|p| p.0).chain(marker_x()))?;
        y_range = padded(value_range("y of all series", all().map(|p| p.1))?, 0.05);
    }
    let mut panel = Panel::new(chart.x_label, chart.y_label, y_range, lines);
    panel.log_y = chart.log_y;
    panel.markers = chart.markers.iter().map(|m| (m.x, m.label.to_string())).collect();
    Ok(LineFigure { title: chart.title, panel, x_range })
}

/// One panel with a title and a legend of its series (lines, or scatter dots with lines on top).
pub(crate) struct LineFigure<'a> {
    pub(crate) title: &'a str,
    pub(crate) panel: Panel,
    pub(crate) x_range: Range<f64>,
}

impl Figure for LineFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = titled(root, self.title)?;
        let mut entries: Vec<_> = self.panel.clouds.iter().map(Cloud::swatch).collect();
        entries.extend(self.panel.lines.iter().filter_map(Line::swatch));
        let area = legend_strip(&area, &entries)?;
        draw_panel(&area, self.x_range.clone(), &self.panel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::*;

    #[test]
    fn bad_line_input_is_an_error() {
        let dir = fresh_dir("bad-line");
        let x = [0.0, 1.0, 2.0];
        assert!(matches!(
            write_line_plot(&dir.join("line"), "t", "x", "y", &[("a", &x, &x[..2])]),
            Err(PlotError::LengthMismatch { .. })
        ));
        assert!(matches!(write_line_plot(&dir.join("line"), "t", "x", "y", &[]), Err(PlotError::Empty(_))));
        assert!(matches!(
            write_line_plot(&dir.join("line"), "t", "x", "y", &[("a", &[], &[])]),
            Err(PlotError::Empty(_))
        ));
        let nan = [f64::NAN; 3];
        assert!(matches!(
            write_line_plot(&dir.join("line"), "t", "x", "y", &[("a", &x, &nan)]),
            Err(PlotError::NoFiniteData(_))
        ));
        // Validation happens before anything is written.
        assert!(!dir.exists());
    }

    #[test]
    fn line_plot_is_written() {
        let dir = fresh_dir("line");
        let n = [10.0, 20.0, 40.0, 80.0, 160.0];
        let solve_ms = [0.4, 0.7, 1.5, 3.2, 6.9];
        let sqp_ms = [0.9, 1.6, f64::NAN, 6.5, 13.1];
        let written = write_line_plot(
            &dir.join("sub").join("timing.v1"),
            "Solve time vs horizon",
            "horizon N (steps)",
            "solve time (ms)",
            &[("PANOC", &n, &solve_ms), ("SQP", &n, &sqp_ms)],
        )
        .unwrap();
        assert_eq!(written, [dir.join("sub/timing.v1.svg"), dir.join("sub/timing.v1.png")]);
        assert_png_drawn(&written[1], blank_png_len(&dir));
        assert_svg_contains(
            &written[0],
            &["Solve time vs horizon", "horizon N (steps)", "solve time (ms)", "PANOC", "SQP"],
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn line_chart_with_log_y_and_marker_is_written() {
        let dir = fresh_dir("line-chart");
        // Two loss curves over epochs, decaying over four decades, one with a non-positive sample.
        let epoch: Vec<f64> = (0..200).map(|i| i as f64).collect();
        let train: Vec<f64> = epoch.iter().map(|e| 10.0 * (-e / 20.0).exp() + 1e-3).collect();
        let mut held: Vec<f64> = epoch.iter().map(|e| 12.0 * (-e / 25.0).exp() + 3e-3).collect();
        held[50] = 0.0;
        let series: [(&str, &[f64], &[f64]); 2] = [("training loss", &epoch, &train), ("held-out loss", &epoch, &held)];
        let markers = [Marker { x: 90.0, label: "switch to learned MPC at 90 s" }];
        let chart = LineChart {
            title: "Residual training",
            x_label: "epoch",
            y_label: "loss (m²/s⁴)",
            series: &series,
            log_y: true,
            markers: &markers,
        };
        let written = line_chart(&dir, "loss", &chart).unwrap();
        assert_eq!(written, [dir.join("loss.svg"), dir.join("loss.png")]);
        assert!(written.iter().all(|p| p.is_file()));
        assert_png_drawn(&written[1], blank_png_len(&dir));
        assert_svg_contains(
            &written[0],
            &["Residual training", "epoch", "training loss", "held-out loss", "switch to learned MPC at 90 s"],
        );

        // A marker beyond the data widens the x axis instead of disappearing; linear y works the same way.
        let late = [Marker { x: 250.0, label: "end" }, Marker { x: 10.0, label: "start" }];
        let linear = LineChart { series: &series[..1], markers: &late, ..chart };
        let linear = LineChart { log_y: false, ..linear };
        assert!(line_chart(&dir, "linear", &linear).unwrap().iter().all(|p| p.is_file()));

        let bad = [Marker { x: f64::NAN, label: "nowhere" }];
        let err = line_chart(&dir.join("bad"), "bad", &LineChart { markers: &bad, ..chart }).unwrap_err();
        assert!(matches!(&err, PlotError::InvalidValue { name, .. } if name.contains("nowhere")), "{err}");
        assert!(!dir.join("bad").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn log_plot_is_written() {
        let dir = fresh_dir("log");
        // Power spectral densities from about 1e2 down to 1e-8, with samples a log axis cannot show.
        let f: Vec<f64> = (0..513).map(|i| i as f64 * 5.0 / 512.0).collect();
        let psd_a: Vec<f64> = f.iter().map(|f| 1e2 / (1.0 + (f / 0.02).powi(6)) + 1e-8).collect();
        let mut psd_b: Vec<f64> = f.iter().map(|f| 1e-1 * (-3.0 * f).exp() + 1e-7).collect();
        psd_b[0] = 0.0;
        psd_b[100] = -1e-3;
        psd_b[200] = f64::NAN;
        let written = write_log_plot(
            &dir.join("psd"),
            "Heading error spectrum",
            "frequency (Hz)",
            "PSD (rad²/Hz)",
            &[("nominal", &f, &psd_a), ("coupled", &f, &psd_b)],
        )
        .unwrap();
        assert_eq!(written, [dir.join("psd.svg"), dir.join("psd.png")]);
        assert!(written.iter().all(|p| std::fs::metadata(p).unwrap().len() > 0));
        assert_png_drawn(&written[1], blank_png_len(&dir));
        assert_svg_contains(
            &written[0],
            &["Heading error spectrum", "frequency (Hz)", "PSD (rad²/Hz)", "nominal", "coupled", "1e-8", "100"],
        );
        // Less than a decade, and a single positive value.
        let narrow = write_log_plot(&dir.join("narrow"), "Narrow", "x", "y", &[("a", &[1.0, 2.0], &[2.0, 5.0])]);
        assert!(narrow.unwrap().iter().all(|p| p.is_file()));
        let single = write_log_plot(&dir.join("single"), "Single", "x", "y", &[("a", &[1.0, 2.0], &[0.0, 3.0])]);
        assert!(single.unwrap().iter().all(|p| p.is_file()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
