//! Scatter plots: translucent point clouds with optional lines on top, drawn as a line figure.

use std::path::{Path, PathBuf};

use crate::data::{check_series, padded, segments, value_range};
use crate::draw::{Cloud, Line};
use crate::line::LineFigure;
use crate::panel::Panel;
use crate::render::write_figure;
use crate::style::{OVERLAY_MARKER, OVERLAY_WIDTH, PALETTE};
use crate::PlotError;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::*;
    use crate::write_log_plot;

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
}
