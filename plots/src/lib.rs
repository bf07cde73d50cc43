//! Plots for the closed-loop experiments and the diagnosis, each written as SVG and as PNG (1200x800 px).
//!
//! Every function takes plain data (slices and the small structs defined here), so any crate can draw
//! without depending on the one that produced the numbers.
//!
//! - [`write_tracking_plots`]: the `asv track` figures (the paper's Fig. 6 and Fig. 8): the trajectory
//!   against the reference (equal aspect), the distance and heading errors, and the four thruster commands
//!   with their bounds. The initial span excluded from the statistics (`t < convergence_time`) is shaded.
//! - [`write_line_plot`]: a generic chart of several labelled (x, y) series.
//! - [`write_scatter_plot`]: labelled point clouds (small translucent dots) with optional lines on top
//!   (e.g. binned means, drawn thick with markers).
//! - [`write_log_plot`]: like [`write_line_plot`] with a logarithmic y axis (e.g. power spectral densities);
//!   samples with y <= 0 are skipped like non-finite ones.
//! - [`line_chart`]: the general form of the two above, described by a [`LineChart`]: linear or log y, and
//!   labelled vertical [`Marker`] lines (e.g. the moment a controller is switched).
//!
//! Text is rasterised by plotters' `ab_glyph` backend from an embedded copy of DejaVu Sans
//! (`plots/assets/DejaVuSans.ttf`, license in `plots/assets/DejaVuSans-LICENSE.txt`), so PNG output does not
//! depend on the fonts installed on the machine. Non-finite samples are skipped (lines break there); a
//! series with no finite sample at all, empty input and mismatched lengths are errors.

#![deny(missing_docs)]

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Pixel size of every figure (the SVG uses the same nominal size).
const SIZE: (u32, u32) = (1200, 800);
/// Font family used for all text; the embedded font is registered under this name.
const FONT: &str = "sans-serif";
static FONT_TTF: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

const TITLE_PX: u32 = 30;
const DESC_PX: u32 = 20;
const TICK_PX: u32 = 16;
const LEGEND_PX: u32 = 18;

/// Radius (px) and opacity of the dots of a scatter series: small and translucent so that dense clouds of
/// thousands of points show their density.
const POINT_RADIUS: u32 = 3;
const POINT_ALPHA: f64 = 0.35;
/// Width and marker radius (px) of the lines drawn over a scatter plot.
const OVERLAY_WIDTH: u32 = 3;
const OVERLAY_MARKER: u32 = 4;

const VESSEL: RGBColor = RGBColor(31, 119, 180);
const VESSEL_TRANSIENT: RGBColor = RGBColor(160, 196, 226);
const REFERENCE: RGBColor = RGBColor(30, 30, 30);
const START: RGBColor = RGBColor(44, 160, 44);
const BOUND: RGBColor = RGBColor(214, 39, 40);
const EXCLUDED: RGBColor = RGBColor(140, 140, 140);
/// Vertical event markers: dark like the reference, so they read as annotations rather than data.
const MARKER: RGBColor = RGBColor(30, 30, 30);
/// Major and minor grid lines.
const GRID: RGBColor = RGBColor(222, 222, 222);
const GRID_FINE: RGBColor = RGBColor(245, 245, 245);
/// Series colours (the "tab10" palette without red, which marks bounds).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
];

/// Everything `asv track` plots for one closed-loop run. All series are sampled at the times `t`.
pub struct TrackingPlot<'a> {
    /// Figure title prefix (each figure appends what it shows).
    pub title: &'a str,
    /// Time, s.
    pub t: &'a [f64],
    /// Vessel position x (north), m.
    pub x: &'a [f64],
    /// Vessel position y (east), m.
    pub y: &'a [f64],
    /// Reference position x, m.
    pub x_ref: &'a [f64],
    /// Reference position y, m.
    pub y_ref: &'a [f64],
    /// Distance to the reference, m.
    pub distance_error: &'a [f64],
    /// Heading error, rad (plotted in degrees).
    pub heading_error: &'a [f64],
    /// Thruster commands f1..f4, N.
    pub forces: [&'a [f64]; 4],
    /// Thruster command bound, N: dashed lines at +/- this value.
    pub force_bound: f64,
    /// Initial span excluded from the statistics, s: shaded in the time plots, lighter in the trajectory.
    pub convergence_time: f64,
    /// When the controller switched (e.g. nominal to learned MPC, Fig. 6): a
    /// labelled vertical marker on every time axis.
    pub switch_time: Option<f64>,
}

/// Why a plot could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// An input (named) has no samples.
    #[error("nothing to plot: `{0}` is empty")]
    Empty(String),
    /// Two inputs that are sampled together have different lengths.
    #[error("length mismatch: `{name}` has {len} samples but `{reference}` has {expected}")]
    LengthMismatch {
        /// The input whose length is wrong.
        name: String,
        /// Its length.
        len: usize,
        /// The input it must match.
        reference: String,
        /// That input's length.
        expected: usize,
    },
    /// An input (named) has no sample that can be drawn.
    #[error("nothing to plot: `{0}` has no finite values")]
    NoFiniteData(String),
    /// An input's finite values are so far apart that their span overflows.
    #[error("cannot plot `{0}`: its values span more than the f64 range")]
    Unplottable(String),
    /// A scalar parameter is out of its domain.
    #[error("invalid `{name}` = {value}: {reason}")]
    InvalidValue {
        /// The parameter.
        name: String,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// The output directory could not be created.
    #[error("cannot create directory {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Drawing or writing a file failed.
    #[error("cannot draw {}: {source}", path.display())]
    Draw {
        /// The file.
        path: PathBuf,
        /// The backend's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The embedded font could not be registered, so no text could be drawn.
    #[error("the embedded font could not be registered with plotters")]
    Font,
}

/// Writes `<stem>_trajectory.{svg,png}`, `<stem>_errors.{svg,png}` (distance and heading error over time,
/// two panels) and `<stem>_forces.{svg,png}` (four stacked panels, one per thruster, with the bounds) into
/// `dir`, creating it if needed. Returns the paths written. The input is validated before anything is
/// written.
pub fn write_tracking_plots(dir: &Path, stem: &str, data: &TrackingPlot) -> Result<Vec<PathBuf>, PlotError> {
    let run = Run::new(data)?;
    ensure_font()?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir { path: dir.to_path_buf(), source })?;
    let mut written = Vec::with_capacity(6);
    written.extend(render(&dir.join(format!("{stem}_trajectory")), &TrajectoryFigure(&run))?);
    written.extend(render(&dir.join(format!("{stem}_errors")), &ErrorsFigure(&run))?);
    written.extend(render(&dir.join(format!("{stem}_forces")), &ForcesFigure(&run))?);
    Ok(written)
}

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
fn series_figure<'a>(chart: &LineChart<'a>) -> Result<LineFigure<'a>, PlotError> {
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

/// Writes `<path_without_ext>.svg` and `<path_without_ext>.png`: each of the labelled (x, y) `points` series
/// as small translucent dots, then each of the `lines` series as a thick line with markers on top of them
/// (e.g. binned means), with one legend for all. Either list may be empty, not both; every series needs at
/// least one finite sample. Both axes span the finite data of all series plus a small margin. Creates the
/// parent directory if needed. Returns the paths written.
///
/// Every series gets its own palette colour, the `points` series first, so that a line stands out against
/// the cloud it summarises.
pub fn write_scatter_plot(
    path_without_ext: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(&str, &[f64], &[f64])],
    lines: &[(&str, &[f64], &[f64])],
) -> Result<Vec<PathBuf>, PlotError> {
    if points.is_empty() && lines.is_empty() {
        return Err(PlotError::Empty("points and lines".into()));
    }
    let color = |k: usize| PALETTE[k % PALETTE.len()];
    let mut clouds = Vec::with_capacity(points.len());
    for (k, &(label, x, y)) in points.iter().enumerate() {
        check_series(label, x, y)?;
        let cloud = Cloud { label: label.to_string(), points: segments(x, y).concat(), color: color(k) };
        if cloud.points.is_empty() {
            return Err(PlotError::NoFiniteData(format!("series `{label}`")));
        }
        clouds.push(cloud);
    }
    let mut overlays = Vec::with_capacity(lines.len());
    for (k, &(label, x, y)) in lines.iter().enumerate() {
        check_series(label, x, y)?;
        let line = Line::solid(Some(label.to_string()), segments(x, y), color(points.len() + k), OVERLAY_WIDTH)
            .with_markers(OVERLAY_MARKER);
        if line.segments.is_empty() {
            return Err(PlotError::NoFiniteData(format!("series `{label}`")));
        }
        overlays.push(line);
    }
    let all = || {
        let dots = clouds.iter().flat_map(|c| c.points.iter());
        dots.chain(overlays.iter().flat_map(|l| l.segments.iter().flatten()))
    };
    // Unlike a time axis, x gets a margin too: dots at the extremes would otherwise be cut in half.
    let x_range = padded(value_range("x of all series", all().map(|p| p.0))?, 0.03);
    let y_range = padded(value_range("y of all series", all().map(|p| p.1))?, 0.05);
    let mut panel = Panel::new(x_label, y_label, y_range, overlays);
    panel.clouds = clouds;
    write_figure(path_without_ext, &LineFigure { title, panel, x_range })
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

/// Renders a validated `figure` to `<path_without_ext>.{svg,png}`, creating the parent directory if needed.
fn write_figure(path_without_ext: &Path, figure: &impl Figure) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font()?;
    if let Some(parent) = path_without_ext.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|source| PlotError::CreateDir { path: parent.to_path_buf(), source })?;
    }
    Ok(render(path_without_ext, figure)?.into())
}

/// Registers the embedded font for [`FONT`] with plotters, once per process.
fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_TTF).is_ok()) {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// A figure that can be drawn on any plotters backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Draws `figure` into `<base>.svg` and `<base>.png`.
fn render(base: &Path, figure: &impl Figure) -> Result<[PathBuf; 2], PlotError> {
    fn finish<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, figure: &impl Figure) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        figure.draw(&root)?;
        root.present()
    }
    let svg = with_extension(base, "svg");
    finish(SVGBackend::new(&svg, SIZE).into_drawing_area(), figure)
        .map_err(|e| PlotError::Draw { path: svg.clone(), source: Box::new(e) })?;
    let png = with_extension(base, "png");
    finish(BitMapBackend::new(&png, SIZE).into_drawing_area(), figure)
        .map_err(|e| PlotError::Draw { path: png.clone(), source: Box::new(e) })?;
    Ok([svg, png])
}

/// `base` with `.ext` appended (unlike `Path::with_extension`, keeps any dot already in the name).
fn with_extension(base: &Path, ext: &str) -> PathBuf {
    let mut name = base.as_os_str().to_owned();
    name.push(".");
    name.push(ext);
    PathBuf::from(name)
}

// ---------------------------------------------------------------------------------------------------------
// Input validation and preparation
// ---------------------------------------------------------------------------------------------------------

fn check_len(name: &str, len: usize, reference: &str, expected: usize) -> Result<(), PlotError> {
    if len == expected {
        Ok(())
    } else {
        Err(PlotError::LengthMismatch { name: name.into(), len, reference: reference.into(), expected })
    }
}

/// A labelled (x, y) series must not be empty and its x and y must have the same length.
fn check_series(label: &str, x: &[f64], y: &[f64]) -> Result<(), PlotError> {
    if x.is_empty() {
        return Err(PlotError::Empty(format!("x of series `{label}`")));
    }
    check_len(&format!("y of series `{label}`"), y.len(), &format!("x of series `{label}`"), x.len())
}

/// The validated labelled (x, y) `series` as solid lines in palette order, keeping the finite samples whose y
/// satisfies `keep_y` (the others break the line).
fn line_series(series: &[(&str, &[f64], &[f64])], keep_y: impl Fn(f64) -> bool) -> Result<Vec<Line>, PlotError> {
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
fn segments(x: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    segments_where(x, y, |_| true)
}

/// Like [`segments`], restricted to the indices where `keep` holds.
fn segments_where(x: &[f64], y: &[f64], keep: impl Fn(usize) -> bool) -> Vec<Vec<(f64, f64)>> {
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
fn value_range(what: &str, values: impl Iterator<Item = f64>) -> Result<(f64, f64), PlotError> {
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
fn padded((lo, hi): (f64, f64), frac: f64) -> Range<f64> {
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
fn log_padded((lo, hi): (f64, f64), frac: f64) -> Range<f64> {
    let (a, b) = (lo.ln(), hi.ln());
    let pad = if b > a { (b - a) * frac } else { std::f64::consts::LN_2 };
    let start = (a - pad).exp();
    // Subnormal data may underflow to 0, which has no place on a log axis.
    (if start > 0.0 { start } else { lo })..(b + pad).exp().min(f64::MAX)
}

/// A time axis: the exact data range, widened only if it is a single instant.
fn time_range(what: &str, values: impl Iterator<Item = f64>) -> Result<Range<f64>, PlotError> {
    let (lo, hi) = value_range(what, values)?;
    Ok(if hi > lo { lo..hi } else { padded((lo, hi), 0.0) })
}

/// Formats a number compactly for labels: at most three decimals, no trailing zeros.
fn fmt_num(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { &s };
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Tick label for a logarithmic axis: plain decimals from 0.001 to 99999, otherwise (e.g. `1e-8`, `2.5e6`)
/// scientific; at most three significant digits, no trailing zeros.
fn log_tick(v: &f64) -> String {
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
struct LogTicks {
    /// Labelled, with a major grid line.
    bold: Vec<f64>,
    /// Minor grid lines.
    light: Vec<f64>,
    /// `bold` are linear ticks (the range is too narrow for anything else): label them as such.
    linear: bool,
}

/// Ticks of a logarithmic axis over the positive `range`, at most `max_labels` labelled: the densest of
/// powers of ten (every few decades if there are too many; evenly spaced, they may be up to 1.5 times
/// `max_labels`), 1-2-5 and 1..9 times powers of ten that fits, provided it gives at least 3 ticks; otherwise
/// (less than about a factor 1.5) linear ticks.
fn log_ticks(range: &Range<f64>, max_labels: usize) -> LogTicks {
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
fn tick_formatter(range: &Range<f64>, labels: usize) -> impl Fn(&f64) -> String {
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

/// The switch marker of a tracking plot's time axes, if it has one.
fn switch_marker(d: &TrackingPlot<'_>) -> Vec<(f64, String)> {
    d.switch_time.filter(|t| t.is_finite()).map(|t| (t, format!("switch at {} s", fmt_num(t)))).into_iter().collect()
}

/// A validated [`TrackingPlot`] with the pieces every figure needs.
struct Run<'a> {
    data: &'a TrackingPlot<'a>,
    t_range: Range<f64>,
    heading_deg: Vec<f64>,
    /// `t_range.start..convergence_time` (clamped) if that span is not empty.
    excluded: Option<Range<f64>>,
}

impl<'a> Run<'a> {
    fn new(data: &'a TrackingPlot<'a>) -> Result<Self, PlotError> {
        let n = data.t.len();
        if n == 0 {
            return Err(PlotError::Empty("t".into()));
        }
        let mut named: Vec<(String, &[f64])> = vec![
            ("x".into(), data.x),
            ("y".into(), data.y),
            ("x_ref".into(), data.x_ref),
            ("y_ref".into(), data.y_ref),
            ("distance_error".into(), data.distance_error),
            ("heading_error".into(), data.heading_error),
        ];
        named.extend(data.forces.iter().enumerate().map(|(k, f)| (format!("forces[{k}]"), *f)));
        for (name, values) in &named {
            check_len(name, values.len(), "t", n)?;
        }
        if !(data.force_bound.is_finite() && data.force_bound > 0.0) {
            return Err(PlotError::InvalidValue {
                name: "force_bound".into(),
                value: data.force_bound,
                reason: "must be finite and positive",
            });
        }
        if !(data.convergence_time.is_finite() && data.convergence_time >= 0.0) {
            return Err(PlotError::InvalidValue {
                name: "convergence_time".into(),
                value: data.convergence_time,
                reason: "must be finite and non-negative",
            });
        }
        let t_range = time_range("t", data.t.iter().copied())?;
        // Every plotted series needs at least one finite sample at a finite time.
        let plotted = |x: &[f64], y: &[f64], name: &str| {
            let xs = x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite());
            value_range(name, xs.map(|(_, b)| *b)).map(|_| ())
        };
        plotted(data.x, data.y, "x, y")?;
        plotted(data.x_ref, data.y_ref, "x_ref, y_ref")?;
        for (name, values) in &named[4..] {
            plotted(data.t, values, name)?;
        }
        let tc = data.convergence_time;
        let excluded = (tc > t_range.start).then(|| t_range.start..tc.min(t_range.end));
        let heading_deg = data.heading_error.iter().map(|h| h.to_degrees()).collect();
        Ok(Self { data, t_range, heading_deg, excluded })
    }

    fn excluded_label(&self) -> String {
        format!("excluded initial span (t < {} s)", fmt_num(self.data.convergence_time))
    }
}

// ---------------------------------------------------------------------------------------------------------
// Drawing helpers
// ---------------------------------------------------------------------------------------------------------

/// A polyline series (possibly broken into pieces at non-finite samples).
struct Line {
    label: Option<String>,
    segments: Vec<Vec<(f64, f64)>>,
    color: RGBColor,
    width: u32,
    dashed: bool,
    /// Radius (px) of a filled circle drawn at every sample, if any.
    marker: Option<u32>,
}

impl Line {
    fn solid(label: Option<String>, segments: Vec<Vec<(f64, f64)>>, color: RGBColor, width: u32) -> Self {
        Self { label, segments, color, width, dashed: false, marker: None }
    }

    fn dashed(label: Option<String>, segments: Vec<Vec<(f64, f64)>>, color: RGBColor, width: u32) -> Self {
        Self { label, segments, color, width, dashed: true, marker: None }
    }

    fn with_markers(self, radius: u32) -> Self {
        Self { marker: Some(radius), ..self }
    }

    fn swatch(&self) -> Option<LegendEntry> {
        let label = self.label.clone()?;
        let (color, width, dashed, marker) = (self.color, self.width, self.dashed, self.marker);
        Some(LegendEntry { label, swatch: Swatch::Line { color, width, dashed, marker } })
    }
}

/// A scatter series: finite points drawn as small translucent dots.
struct Cloud {
    label: String,
    points: Vec<(f64, f64)>,
    color: RGBColor,
}

impl Cloud {
    fn swatch(&self) -> LegendEntry {
        LegendEntry { label: self.label.clone(), swatch: Swatch::Dots(self.color) }
    }
}

enum Swatch {
    Line {
        color: RGBColor,
        width: u32,
        dashed: bool,
        marker: Option<u32>,
    },
    Shade(RGBAColor),
    Marker(RGBColor),
    /// A few scatter dots (drawn opaque, to be legible).
    Dots(RGBColor),
}

struct LegendEntry {
    label: String,
    swatch: Swatch,
}

impl LegendEntry {
    fn excluded(label: String) -> Self {
        Self { label, swatch: Swatch::Shade(excluded_fill()) }
    }
}

fn excluded_fill() -> RGBAColor {
    EXCLUDED.mix(0.25)
}

/// A chart with a linear x axis and a linear (default) or other y axis.
type Chart<'a, DB, Y = RangedCoordf64> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>;

fn draw_lines<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart<'_, DB, Y>,
    lines: &[Line],
) -> DrawResult<DB> {
    for line in lines {
        let style = line.color.stroke_width(line.width);
        for piece in &line.segments {
            if let [point] = piece[..] {
                // An isolated finite sample (between non-finite ones) would be an invisible 1-point path.
                chart.draw_series(std::iter::once(Circle::new(point, line.width + 1, style.filled())))?;
            } else if line.dashed {
                chart.draw_series(DashedLineSeries::new(piece.iter().copied(), 12, 7, style))?;
            } else {
                chart.draw_series(LineSeries::new(piece.iter().copied(), style))?;
            }
            if let Some(radius) = line.marker {
                chart.draw_series(piece.iter().map(|&p| Circle::new(p, radius, style.filled())))?;
            }
        }
    }
    Ok(())
}

fn draw_clouds<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart<'_, DB, Y>,
    clouds: &[Cloud],
) -> DrawResult<DB> {
    for cloud in clouds {
        let style = cloud.color.mix(POINT_ALPHA).filled();
        chart.draw_series(cloud.points.iter().map(|&p| Circle::new(p, POINT_RADIUS, style)))?;
    }
    Ok(())
}

/// Draws the figure title at the top of `root` and returns the area below it.
fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    // A long title shrinks to fit the width rather than being cut off at both ends.
    let width = root.dim_in_pixel().0 as f64 - 24.0;
    let natural = root.estimate_text_size(title, &TextStyle::from((FONT, TITLE_PX).into_font()))?.0 as f64;
    let px = if natural > width { (TITLE_PX as f64 * width / natural).floor().max(12.0) } else { TITLE_PX as f64 };
    root.margin(8, 0, 0, 0).titled(title, (FONT, px))
}

/// Draws a horizontal legend (wrapping into rows, each centred) at the top of `area` and returns the area
/// below it. Legends sit outside the plotting areas so that they never hide data.
fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    const SWATCH_W: i32 = 36;
    const TEXT_GAP: i32 = 8;
    const ENTRY_GAP: i32 = 36;
    const ROW_H: i32 = 30;
    const SIDE: i32 = 20;
    if entries.is_empty() {
        return Ok(area.clone());
    }
    let style = TextStyle::from((FONT, LEGEND_PX).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    let (width, _) = area.dim_in_pixel();
    let mut rows: Vec<Vec<(&LegendEntry, i32)>> = vec![vec![]];
    let mut row_w = 0;
    for entry in entries {
        let w = SWATCH_W + TEXT_GAP + area.estimate_text_size(&entry.label, &style)?.0 as i32;
        let row = rows.last_mut().expect("rows is never empty");
        if !row.is_empty() && row_w + ENTRY_GAP + w > width as i32 - 2 * SIDE {
            rows.push(vec![(entry, w)]);
            row_w = w;
        } else {
            row_w += if row.is_empty() { w } else { ENTRY_GAP + w };
            row.push((entry, w));
        }
    }
    let height = rows.len() as i32 * ROW_H + 6;
    let (strip, rest) = area.split_vertically(height);
    for (r, row) in rows.iter().enumerate() {
        let total: i32 = row.iter().map(|(_, w)| w).sum::<i32>() + ENTRY_GAP * (row.len() as i32 - 1);
        let mut x = (width as i32 - total) / 2;
        let y = r as i32 * ROW_H + ROW_H / 2;
        for (entry, w) in row {
            match entry.swatch {
                Swatch::Line { color, width, dashed, marker } => {
                    let style = color.stroke_width(width);
                    if dashed {
                        strip.draw(&PathElement::new(vec![(x, y), (x + 12, y)], style))?;
                        strip.draw(&PathElement::new(vec![(x + 20, y), (x + SWATCH_W, y)], style))?;
                    } else {
                        strip.draw(&PathElement::new(vec![(x, y), (x + SWATCH_W, y)], style))?;
                    }
                    if let Some(radius) = marker {
                        strip.draw(&Circle::new((x + SWATCH_W / 2, y), radius + 1, style.filled()))?;
                    }
                }
                Swatch::Shade(color) => {
                    strip.draw(&Rectangle::new([(x, y - 9), (x + SWATCH_W, y + 9)], color.filled()))?;
                }
                Swatch::Marker(color) => {
                    strip.draw(&Circle::new((x + SWATCH_W / 2, y), 7, color.filled()))?;
                }
                Swatch::Dots(color) => {
                    for (dx, dy) in [(5, 3), (13, -4), (20, 2), (28, -3), (32, 4)] {
                        strip.draw(&Circle::new((x + dx, y + dy), POINT_RADIUS, color.filled()))?;
                    }
                }
            }
            // `VPos::Center` centres the font's full em box; +3 px puts the swatch at mid x-height.
            strip.draw_text(&entry.label, &style, (x + SWATCH_W + TEXT_GAP, y + 3))?;
            x += w + ENTRY_GAP;
        }
    }
    Ok(rest)
}

/// One chart over time (or any x) with optional shading of the excluded initial span.
struct Panel {
    x_desc: Option<String>,
    y_desc: String,
    /// Positive if `log_y`.
    y_range: Range<f64>,
    /// Logarithmic y axis.
    log_y: bool,
    /// Scatter series, drawn under the lines.
    clouds: Vec<Cloud>,
    lines: Vec<Line>,
    excluded: Option<Range<f64>>,
    /// Vertical marker lines `(x, label)`, drawn over everything else.
    markers: Vec<(f64, String)>,
}

impl Panel {
    /// A panel with x and y axis descriptions, a linear y axis, no scatter series and no shading.
    fn new(x_desc: &str, y_desc: &str, y_range: Range<f64>, lines: Vec<Line>) -> Self {
        let (x_desc, y_desc) = (Some(x_desc.to_string()), y_desc.to_string());
        Self { x_desc, y_desc, y_range, log_y: false, clouds: vec![], lines, excluded: None, markers: vec![] }
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, x_range: Range<f64>, panel: &Panel) -> DrawResult<DB> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin_top(8)
        .margin_bottom(4)
        .margin_left(12)
        .margin_right(30)
        .x_label_area_size(if panel.x_desc.is_some() { 58 } else { 30 })
        .y_label_area_size(90);
    // Fewer y ticks in the short stacked panels.
    let (x_labels, y_labels) = (12, if area.dim_in_pixel().1 > 400 { 10 } else { 6 });
    let x_fmt = tick_formatter(&x_range, x_labels);
    let x_axis = (x_labels, &x_fmt as &dyn Fn(&f64) -> String);
    if panel.log_y {
        // Own ticks: plotters' log axis has none if the range contains no power of ten.
        let ticks = log_ticks(&panel.y_range, y_labels);
        let linear_fmt = tick_formatter(&panel.y_range, y_labels);
        let y_fmt: &dyn Fn(&f64) -> String = if ticks.linear { &linear_fmt } else { &log_tick };
        let y_axis = panel.y_range.clone().log_scale().with_key_points(ticks.bold).with_light_points(ticks.light);
        let chart = builder.build_cartesian_2d(x_range.clone(), y_axis)?;
        fill_panel(chart, panel, x_axis, (y_labels, y_fmt))
    } else {
        let chart = builder.build_cartesian_2d(x_range.clone(), panel.y_range.clone())?;
        let y_fmt = tick_formatter(&panel.y_range, y_labels);
        fill_panel(chart, panel, x_axis, (y_labels, &y_fmt))
    }
}

/// Tick count and label formatter of an axis.
type Axis<'a> = (usize, &'a dyn Fn(&f64) -> String);

/// Draws the grid, axes, shading and series of `panel` on its freshly built `chart`.
fn fill_panel<DB: DrawingBackend, Y: Ranged<ValueType = f64> + ValueFormatter<f64>>(
    mut chart: Chart<'_, DB, Y>,
    panel: &Panel,
    (x_labels, x_fmt): Axis,
    (y_labels, y_fmt): Axis,
) -> DrawResult<DB> {
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(panel.y_desc.as_str())
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, DESC_PX))
        .light_line_style(GRID_FINE)
        .bold_line_style(GRID)
        .x_labels(x_labels)
        .y_labels(y_labels)
        .x_label_formatter(x_fmt)
        .y_label_formatter(y_fmt);
    if let Some(x_desc) = &panel.x_desc {
        mesh.x_desc(x_desc.as_str());
    }
    mesh.draw()?;
    if let Some(span) = &panel.excluded {
        let (y0, y1) = (panel.y_range.start, panel.y_range.end);
        chart.draw_series(std::iter::once(Rectangle::new(
            [(span.start, y0), (span.end, y1)],
            excluded_fill().filled(),
        )))?;
    }
    draw_clouds(&mut chart, &panel.clouds)?;
    draw_lines(&mut chart, &panel.lines)?;
    draw_markers(&mut chart, &panel.markers)
}

/// Draws each marker as a dashed vertical line over the full height with its label beside the top, one
/// label row per marker so that labels of nearby markers do not overlap. A label goes to the line's left
/// in the right half of the chart, so that it stays inside the plotting area, and sits on a translucent
/// white box, so that it stays legible where it crosses a series (loss curves start high at the left).
fn draw_markers<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart<'_, DB, Y>,
    markers: &[(f64, String)],
) -> DrawResult<DB> {
    const GAP: i32 = 6;
    let style = MARKER.stroke_width(2);
    let (x_range, y_range) = (chart.x_range(), chart.y_range());
    let (y0, y1) = (y_range.start.min(y_range.end), y_range.start.max(y_range.end));
    for (k, (x, label)) in markers.iter().enumerate() {
        chart.draw_series(DashedLineSeries::new([(*x, y0), (*x, y1)], 12, 7, style))?;
        let right_half = *x > (x_range.start + x_range.end) / 2.0;
        let (hpos, dx) = if right_half { (HPos::Right, -GAP) } else { (HPos::Left, GAP) };
        let text = TextStyle::from((FONT, LEGEND_PX).into_font()).color(&MARKER).pos(Pos::new(hpos, VPos::Top));
        let dy = GAP + k as i32 * (LEGEND_PX as i32 + GAP);
        let (w, h) = chart.plotting_area().estimate_text_size(label, &text)?;
        let (w, h) = (w as i32, h as i32);
        let x0 = if right_half { dx - w } else { dx };
        let backdrop = Rectangle::new([(x0 - 3, dy - 2), (x0 + w + 3, dy + h + 2)], WHITE.mix(0.85).filled());
        let element = EmptyElement::at((*x, y1)) + backdrop + Text::new(label.clone(), (dx, dy), text);
        chart.draw_series(std::iter::once(element))?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------------------
// Figures
// ---------------------------------------------------------------------------------------------------------

/// One panel with a title and a legend of its series (lines, or scatter dots with lines on top).
struct LineFigure<'a> {
    title: &'a str,
    panel: Panel,
    x_range: Range<f64>,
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

/// Vessel path against the reference path, x/y in metres at equal scale.
struct TrajectoryFigure<'a>(&'a Run<'a>);

impl Figure for TrajectoryFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let run = self.0;
        let d = run.data;
        let tc = d.convergence_time;
        // Transient: samples before the convergence time, plus the first one after so the path is continuous.
        let transient = |i: usize| d.t[i] < tc || (i > 0 && d.t[i - 1] < tc);
        let mut lines = vec![];
        if run.excluded.is_some() {
            let pieces = segments_where(d.x, d.y, transient);
            let label = format!("vessel, t < {} s (excluded)", fmt_num(tc));
            lines.push(Line::solid(Some(label), pieces, VESSEL_TRANSIENT, 3));
        }
        lines.push(Line::solid(Some("vessel".into()), segments_where(d.x, d.y, |i| !(d.t[i] < tc)), VESSEL, 3));
        // The reference goes on top (dashed) so it stays visible where the vessel tracks it.
        lines.push(Line::dashed(Some("reference".into()), segments(d.x_ref, d.y_ref), REFERENCE, 2));
        let start = d.x.iter().zip(d.y).map(|(&x, &y)| (x, y)).find(|(x, y)| x.is_finite() && y.is_finite());

        let mut entries: Vec<_> = lines.iter().filter_map(Line::swatch).collect();
        entries.push(LegendEntry { label: "start".into(), swatch: Swatch::Marker(START) });

        let area = titled(root, &format!("{}: trajectory", d.title))?;
        let area = legend_strip(&area, &entries)?;

        // Bounding box of everything drawn (validated to be non-empty and finite), then widened along one
        // axis so that a metre has the same length in pixels on both axes.
        let points = || lines.iter().flat_map(|l| l.segments.iter().flatten());
        let (x0, x1) = value_range("x", points().map(|p| p.0)).map_err(|_| DrawingAreaErrorKind::LayoutError)?;
        let (y0, y1) = value_range("y", points().map(|p| p.1)).map_err(|_| DrawingAreaErrorKind::LayoutError)?;
        let pad = 0.05 * (x1 - x0).max(y1 - y0);
        let pad = if pad > 0.0 { pad } else { 1.0 };
        let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);

        let mut builder = ChartBuilder::on(&area);
        builder.margin_top(8).margin_bottom(4).margin_left(12).margin_right(30);
        builder.x_label_area_size(58).y_label_area_size(90);
        let (pw, ph) = builder.build_cartesian_2d(0.0..1.0, 0.0..1.0)?.plotting_area().dim_in_pixel();
        let metres_per_px = ((x1 - x0) / pw.max(1) as f64).max((y1 - y0) / ph.max(1) as f64);
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let (hw, hh) = (metres_per_px * pw as f64 / 2.0, metres_per_px * ph as f64 / 2.0);
        let (x_range, y_range) = ((cx - hw)..(cx + hw), (cy - hh)..(cy + hh));
        let (x_labels, y_labels) = (14, 10);
        let (x_fmt, y_fmt) = (tick_formatter(&x_range, x_labels), tick_formatter(&y_range, y_labels));
        let mut chart = builder.build_cartesian_2d(x_range, y_range)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style((FONT, TICK_PX))
            .axis_desc_style((FONT, DESC_PX))
            .light_line_style(GRID_FINE)
            .bold_line_style(GRID)
            .x_labels(x_labels)
            .y_labels(y_labels)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .draw()?;
        draw_lines(&mut chart, &lines)?;
        if let Some(p) = start {
            chart.draw_series(std::iter::once(Circle::new(p, 7, START.filled())))?;
        }
        Ok(())
    }
}

/// Distance error (m) and heading error (deg) over time, two panels.
struct ErrorsFigure<'a>(&'a Run<'a>);

impl Figure for ErrorsFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let run = self.0;
        let d = run.data;
        let layout = |_| DrawingAreaErrorKind::LayoutError;
        let distance = Line::solid(Some("distance error".into()), segments(d.t, d.distance_error), PALETTE[0], 2);
        let heading = Line::solid(Some("heading error".into()), segments(d.t, &run.heading_deg), PALETTE[1], 2);
        let (lo, hi) = value_range("distance_error", d.distance_error.iter().copied()).map_err(layout)?;
        let distance_range = padded((lo.min(0.0), hi), 0.05);
        let heading_range =
            padded(value_range("heading_error", run.heading_deg.iter().copied()).map_err(layout)?, 0.05);

        let mut entries = vec![distance.swatch(), heading.swatch()].into_iter().flatten().collect::<Vec<_>>();
        if run.excluded.is_some() {
            entries.push(LegendEntry::excluded(run.excluded_label()));
        }
        let area = titled(root, &format!("{}: tracking errors", d.title))?;
        let area = legend_strip(&area, &entries)?;
        let panels = [
            Panel {
                x_desc: Some("time (s)".into()),
                y_desc: "distance error (m)".into(),
                y_range: distance_range,
                log_y: false,
                clouds: vec![],
                lines: vec![distance],
                excluded: run.excluded.clone(),
                markers: switch_marker(run.data),
            },
            Panel {
                x_desc: Some("time (s)".into()),
                y_desc: "heading error (deg)".into(),
                y_range: heading_range,
                log_y: false,
                clouds: vec![],
                lines: vec![heading],
                excluded: run.excluded.clone(),
                markers: switch_marker(run.data),
            },
        ];
        for (sub, panel) in area.split_evenly((2, 1)).iter().zip(&panels) {
            draw_panel(sub, run.t_range.clone(), panel)?;
        }
        Ok(())
    }
}

/// The four thruster commands over time, stacked, on a common scale with the +/- bound.
struct ForcesFigure<'a>(&'a Run<'a>);

impl Figure for ForcesFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let run = self.0;
        let d = run.data;
        let b = d.force_bound;
        let peak = d.forces.iter().flat_map(|f| f.iter()).filter(|v| v.is_finite()).fold(b, |m, v| m.max(v.abs()));
        let y_range = -1.15 * peak..1.15 * peak;
        let (t0, t1) = (run.t_range.start, run.t_range.end);
        let bound_lines = || {
            let label = format!("bound ±{} N", fmt_num(b));
            Line::dashed(Some(label), vec![vec![(t0, b), (t1, b)], vec![(t0, -b), (t1, -b)]], BOUND, 2)
        };

        let panels: Vec<Panel> = d
            .forces
            .iter()
            .enumerate()
            .map(|(k, f)| Panel {
                x_desc: (k == 3).then(|| "time (s)".into()),
                y_desc: format!("f{} (N)", k + 1),
                y_range: y_range.clone(),
                log_y: false,
                clouds: vec![],
                lines: vec![Line::solid(Some(format!("f{}", k + 1)), segments(d.t, f), PALETTE[k], 2), bound_lines()],
                excluded: run.excluded.clone(),
                markers: switch_marker(run.data),
            })
            .collect();
        let mut entries: Vec<_> = panels.iter().filter_map(|p| p.lines[0].swatch()).collect();
        entries.extend(bound_lines().swatch());
        if run.excluded.is_some() {
            entries.push(LegendEntry::excluded(run.excluded_label()));
        }
        let area = titled(root, &format!("{}: thruster commands", d.title))?;
        let area = legend_strip(&area, &entries)?;
        // The bottom panel also carries the time axis label.
        let panel_h = (area.dim_in_pixel().1 as i32 - 28) / 4;
        let mut rest = area;
        for panel in &panels[..3] {
            let (sub, below) = rest.split_vertically(panel_h);
            draw_panel(&sub, run.t_range.clone(), panel)?;
            rest = below;
        }
        draw_panel(&rest, run.t_range.clone(), &panels[3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A directory under the system temp dir that does not exist yet.
    fn fresh_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("plots-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// A synthetic run: sine reference, a vessel converging to it, forces saturating early then within bounds.
    struct Synthetic {
        t: Vec<f64>,
        x: Vec<f64>,
        y: Vec<f64>,
        x_ref: Vec<f64>,
        y_ref: Vec<f64>,
        dist: Vec<f64>,
        heading: Vec<f64>,
        forces: [Vec<f64>; 4],
    }

    impl Synthetic {
        fn new(n: usize) -> Self {
            let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
            let x_ref: Vec<f64> = t.iter().map(|&t| t).collect();
            let y_ref: Vec<f64> = t.iter().map(|&t| 5.0 * (2.0 * std::f64::consts::PI * t / 30.0).sin()).collect();
            let x: Vec<f64> = t.iter().zip(&x_ref).map(|(&t, &r)| r - 3.0 * (-t / 5.0).exp()).collect();
            let y: Vec<f64> = t.iter().zip(&y_ref).map(|(&t, &r)| r - 8.0 * (-t / 4.0).exp()).collect();
            let dist = (0..n).map(|i| (x[i] - x_ref[i]).hypot(y[i] - y_ref[i])).collect();
            let heading =
                t.iter().map(|&t| 0.8 * (-t / 5.0).exp() * (0.8 * t).cos() + 0.02 * (0.5 * t).sin()).collect();
            let forces = std::array::from_fn(|k| {
                t.iter()
                    .map(|&t| ((9.0 * (-t / 6.0).exp() + 2.0) * (0.4 * t + k as f64).sin()).clamp(-6.0, 6.0))
                    .collect()
            });
            Self { t, x, y, x_ref, y_ref, dist, heading, forces }
        }

        fn plot(&self) -> TrackingPlot<'_> {
            TrackingPlot {
                title: "Synthetic run",
                t: &self.t,
                x: &self.x,
                y: &self.y,
                x_ref: &self.x_ref,
                y_ref: &self.y_ref,
                distance_error: &self.dist,
                heading_error: &self.heading,
                forces: std::array::from_fn(|k| self.forces[k].as_slice()),
                force_bound: 6.0,
                convergence_time: 10.0,
                switch_time: Some(30.0),
            }
        }
    }

    fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > 24, "{} is too short for a PNG", path.display());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
        assert_eq!(&bytes[12..16], b"IHDR");
        let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        (width, height)
    }

    /// Size of a blank white PNG of [`SIZE`], for comparison.
    fn blank_png_len(dir: &Path) -> u64 {
        let path = dir.join("blank.png");
        let root = BitMapBackend::new(&path, SIZE).into_drawing_area();
        root.fill(&WHITE).unwrap();
        root.present().unwrap();
        drop(root);
        std::fs::metadata(&path).unwrap().len()
    }

    fn assert_png_drawn(path: &Path, blank_len: u64) {
        assert_eq!(png_size(path), SIZE, "{}", path.display());
        let len = std::fs::metadata(path).unwrap().len();
        assert!(len > 4 * blank_len, "{} looks blank: {len} bytes vs {blank_len} for a blank image", path.display());
    }

    fn assert_svg_contains(path: &Path, texts: &[&str]) {
        let svg = std::fs::read_to_string(path).unwrap();
        assert!(svg.starts_with("<svg"), "{} is not an SVG", path.display());
        for text in texts {
            assert!(svg.contains(text), "{} lacks the text {text:?}", path.display());
        }
    }

    #[test]
    fn tracking_plots_are_written() {
        let dir = fresh_dir("tracking");
        let run = Synthetic::new(601);
        let written = write_tracking_plots(&dir, "run", &run.plot()).unwrap();
        let names: Vec<_> = written.iter().map(|p| p.file_name().unwrap().to_str().unwrap().to_string()).collect();
        assert_eq!(
            names,
            [
                "run_trajectory.svg",
                "run_trajectory.png",
                "run_errors.svg",
                "run_errors.png",
                "run_forces.svg",
                "run_forces.png"
            ]
        );
        let blank = blank_png_len(&dir);
        for path in &written {
            assert!(path.is_file(), "{} missing", path.display());
            assert!(path.starts_with(&dir));
            if path.extension().unwrap() == "png" {
                assert_png_drawn(path, blank);
            }
        }
        assert_svg_contains(&written[0], &["Synthetic run", "x (m)", "y (m)", "reference", "vessel"]);
        assert_svg_contains(
            &written[2],
            &["Synthetic run", "time (s)", "distance error (m)", "heading error (deg)", "excluded"],
        );
        assert_svg_contains(
            &written[4],
            &["Synthetic run", "time (s)", "f1 (N)", "f2 (N)", "f3 (N)", "f4 (N)", "bound ±6 N"],
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn nan_samples_are_skipped() {
        let dir = fresh_dir("nan");
        let mut run = Synthetic::new(301);
        for i in (50..60).chain([0, 300]) {
            run.x[i] = f64::NAN;
            run.dist[i] = f64::NAN;
            run.heading[i] = f64::INFINITY;
            run.forces[2][i] = f64::NAN;
        }
        run.t[120] = f64::NAN;
        let written = write_tracking_plots(&dir, "nan", &run.plot()).unwrap();
        assert_eq!(written.len(), 6);
        assert!(written.iter().all(|p| p.is_file()));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_input_is_an_error() {
        let dir = fresh_dir("bad");
        let run = Synthetic::new(100);
        let mut plot = run.plot();
        plot.y_ref = &run.y_ref[..99];
        let err = write_tracking_plots(&dir, "bad", &plot).unwrap_err();
        assert!(
            matches!(&err, PlotError::LengthMismatch { name, len: 99, expected: 100, .. } if name == "y_ref"),
            "{err}"
        );

        let mut plot = run.plot();
        plot.forces[3] = &run.forces[3][..10];
        assert!(matches!(write_tracking_plots(&dir, "bad", &plot), Err(PlotError::LengthMismatch { .. })));

        let mut plot = run.plot();
        let empty: [f64; 0] = [];
        plot.t = &empty;
        assert!(matches!(write_tracking_plots(&dir, "bad", &plot), Err(PlotError::Empty(_))));

        let nan = vec![f64::NAN; 100];
        let mut plot = run.plot();
        plot.distance_error = &nan;
        let err = write_tracking_plots(&dir, "bad", &plot).unwrap_err();
        assert!(matches!(&err, PlotError::NoFiniteData(name) if name == "distance_error"), "{err}");

        let mut plot = run.plot();
        plot.force_bound = f64::NAN;
        assert!(matches!(write_tracking_plots(&dir, "bad", &plot), Err(PlotError::InvalidValue { .. })));
        let mut plot = run.plot();
        plot.convergence_time = -1.0;
        assert!(matches!(write_tracking_plots(&dir, "bad", &plot), Err(PlotError::InvalidValue { .. })));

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

    /// Deterministic pseudo-random numbers in [0, 1) (a 64-bit LCG), for synthetic scatter data.
    fn uniform(n: usize, seed: u64) -> Vec<f64> {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|_| {
                state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                (state >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect()
    }

    #[test]
    fn scatter_plot_is_written() {
        let dir = fresh_dir("scatter");
        let n = 5000;
        // Three clouds of solve time against distance error, with a few non-finite samples.
        let clouds: Vec<(Vec<f64>, Vec<f64>)> = (0..3)
            .map(|k| {
                let x: Vec<f64> = uniform(n, 2 * k).iter().map(|u| 4.0 * u * u).collect();
                let noise = uniform(n, 2 * k + 1);
                let mut y: Vec<f64> =
                    x.iter().zip(&noise).map(|(x, e)| (1.0 + k as f64) * (0.5 + 0.3 * x) + 0.8 * (e - 0.5)).collect();
                y[17] = f64::NAN;
                y[n - 1] = f64::INFINITY;
                (x, y)
            })
            .collect();
        // Binned means of the first two clouds, with an empty bin.
        let bins: Vec<f64> = (0..8).map(|b| 0.25 + 0.5 * b as f64).collect();
        let means: Vec<Vec<f64>> = (0..2)
            .map(|k| {
                let mut m: Vec<f64> = bins.iter().map(|x| (1.0 + k as f64) * (0.5 + 0.3 * x)).collect();
                m[5] = f64::NAN;
                m
            })
            .collect();
        let written = write_scatter_plot(
            &dir.join("scatter"),
            "Solve time vs distance error",
            "distance error (m)",
            "solve time (ms)",
            &[
                ("PANOC", &clouds[0].0, &clouds[0].1),
                ("SQP", &clouds[1].0, &clouds[1].1),
                ("IPOPT", &clouds[2].0, &clouds[2].1),
            ],
            &[("PANOC mean", &bins, &means[0]), ("SQP mean", &bins, &means[1])],
        )
        .unwrap();
        assert_eq!(written, [dir.join("scatter.svg"), dir.join("scatter.png")]);
        for path in &written {
            assert!(std::fs::metadata(path).unwrap().len() > 0, "{} is empty", path.display());
        }
        assert_png_drawn(&written[1], blank_png_len(&dir));
        assert_svg_contains(
            &written[0],
            &[
                "Solve time vs distance error",
                "distance error (m)",
                "solve time (ms)",
                "PANOC",
                "SQP",
                "IPOPT",
                "PANOC mean",
                "SQP mean",
            ],
        );
        // Points only, and lines only.
        let only_points =
            write_scatter_plot(&dir.join("points"), "Points only", "x", "y", &[("a", &clouds[0].0, &clouds[0].1)], &[])
                .unwrap();
        let only_lines =
            write_scatter_plot(&dir.join("lines"), "Lines only", "x", "y", &[], &[("mean", &bins, &means[0])]).unwrap();
        for (written, title) in [(&only_points, "Points only"), (&only_lines, "Lines only")] {
            assert!(written.iter().all(|p| std::fs::metadata(p).unwrap().len() > 0));
            assert_svg_contains(&written[0], &[title]);
        }
        // A single point (zero spans on both axes) still makes a chart.
        let single = write_scatter_plot(&dir.join("single"), "One point", "x", "y", &[("p", &[2.0], &[3.0])], &[]);
        assert!(single.unwrap().iter().all(|p| p.is_file()));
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

    #[test]
    fn bad_scatter_and_log_input_is_an_error() {
        let dir = fresh_dir("bad-scatter-log");
        let path = dir.join("plot");
        let x = [0.0, 1.0, 2.0];
        let y = [1.0, 2.0, 3.0];
        let nan = [f64::NAN; 3];
        let non_positive = [0.0, -1.0, f64::NAN];
        let scatter = |points: &[(&str, &[f64], &[f64])], lines: &[(&str, &[f64], &[f64])]| {
            write_scatter_plot(&path, "t", "x", "y", points, lines).unwrap_err()
        };
        let log = |series: &[(&str, &[f64], &[f64])]| write_log_plot(&path, "t", "x", "y", series).unwrap_err();

        assert!(matches!(scatter(&[], &[]), PlotError::Empty(_)));
        assert!(matches!(scatter(&[("a", &[], &[])], &[]), PlotError::Empty(_)));
        let err = scatter(&[("a", &x, &y[..2])], &[]);
        assert!(matches!(&err, PlotError::LengthMismatch { len: 2, expected: 3, .. }), "{err}");
        assert!(matches!(scatter(&[("a", &x, &y)], &[("m", &x[..1], &y)]), PlotError::LengthMismatch { .. }));
        // A series with no finite sample is an error even if the others have data.
        let err = scatter(&[("a", &x, &y), ("b", &nan, &y)], &[]);
        assert!(matches!(&err, PlotError::NoFiniteData(name) if name.contains("`b`")), "{err}");
        let err = scatter(&[("a", &x, &y)], &[("m", &x, &nan)]);
        assert!(matches!(&err, PlotError::NoFiniteData(name) if name.contains("`m`")), "{err}");

        assert!(matches!(log(&[]), PlotError::Empty(_)));
        assert!(matches!(log(&[("a", &[], &[])]), PlotError::Empty(_)));
        assert!(matches!(log(&[("a", &x, &y[..1])]), PlotError::LengthMismatch { .. }));
        assert!(matches!(log(&[("a", &x, &nan)]), PlotError::NoFiniteData(_)));
        let err = log(&[("a", &x, &non_positive), ("b", &x, &[0.0; 3])]);
        assert!(matches!(&err, PlotError::NoFiniteData(name) if name.contains("positive")), "{err}");
        // Validation happens before anything is written.
        assert!(!dir.exists());
    }

    /// Text alone must put pixels into a PNG, i.e. the embedded font is registered and rasterised.
    #[test]
    fn text_renders_in_png() {
        let dir = fresh_dir("text");
        std::fs::create_dir_all(&dir).unwrap();
        ensure_font().unwrap();
        ensure_font().unwrap();
        let blank = blank_png_len(&dir);
        let path = dir.join("text.png");
        let root = BitMapBackend::new(&path, SIZE).into_drawing_area();
        root.fill(&WHITE).unwrap();
        for row in 0..20 {
            root.draw_text(
                "The quick brown fox, 0123456789 (m) ±°",
                &(FONT, 30).into_text_style(&root),
                (20, 40 * row),
            )
            .unwrap();
        }
        root.present().unwrap();
        drop(root);
        assert!(std::fs::metadata(&path).unwrap().len() > 4 * blank);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
