//! Plots for the closed-loop experiments and the diagnosis, each written as SVG and as PNG (1200x800 px).
//!
//! Every function takes plain data (slices and the small structs defined here), so any crate can draw
//! without depending on the one that produced the numbers.
//!
//! - [`write_tracking_plots`]: the `asv track` figures (the paper's Fig. 6 and Fig. 8): the trajectory
//!   against the reference (equal aspect), the distance and heading errors, and the thruster commands (one
//!   panel per thruster) with their bounds. The initial span excluded from the statistics
//!   (`t < convergence_time`) is shaded.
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
//!
//! **May depend on:** no crate of this workspace (plain data in, files out;
//! `tests/tests/architecture.rs` checks the edge).
//!
//! # Example
//!
//! A loss curve on a log axis with a marker, into a temporary folder: an SVG that
//! carries the title and the series' label, and a 1200x800 PNG.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("plots-doc-{}", std::process::id()));
//! let epoch: Vec<f64> = (0..20).map(f64::from).collect();
//! let loss: Vec<f64> = epoch.iter().map(|e| (-0.3 * e).exp()).collect();
//! let chart = plots::LineChart {
//!     title: "Training loss",
//!     x_label: "epoch",
//!     y_label: "loss",
//!     series: &[("validation", &epoch, &loss)],
//!     log_y: true,
//!     markers: &[plots::Marker { x: 10.0, label: "decay" }],
//! };
//! let written = plots::line_chart(&dir, "loss", &chart).unwrap();
//! assert_eq!(written, [dir.join("loss.svg"), dir.join("loss.png")]);
//!
//! let svg = std::fs::read_to_string(dir.join("loss.svg")).unwrap();
//! assert!(svg.contains("Training loss") && svg.contains("validation"));
//! let png = std::fs::read(dir.join("loss.png")).unwrap();
//! assert_eq!(&png[1..4], b"PNG");
//! let size = |at: usize| u32::from_be_bytes(png[at..at + 4].try_into().unwrap());
//! assert_eq!((size(16), size(20)), (1200, 800)); // the IHDR chunk's width and height
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

#![deny(missing_docs)]

// Public API: the figures and their inputs.
mod error;
mod line;
mod scatter;
mod tracking;

// Shared internals: style, text, ticks, validation, drawing and rendering.
mod data;
mod draw;
mod legend;
mod panel;
mod render;
mod style;
mod text;
mod ticks;

#[cfg(test)]
mod test_util;

pub use error::PlotError;
pub use line::{line_chart, write_line_plot, write_log_plot, LineChart, Marker};
pub use scatter::write_scatter_plot;
pub use tracking::{write_tracking_plots, TrackingPlot};
