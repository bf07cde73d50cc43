//! Figure size, marker sizes and colours shared by every figure.

use plotters::prelude::*;

/// Pixel size of every figure (the SVG uses the same nominal size).
pub(crate) const SIZE: (u32, u32) = (1200, 800);

/// Radius (px) and opacity of the dots of a scatter series: small and translucent so that dense clouds of
/// thousands of points show their density.
pub(crate) const POINT_RADIUS: u32 = 3;
pub(crate) const POINT_ALPHA: f64 = 0.35;

/// Width and marker radius (px) of the lines drawn over a scatter plot.
pub(crate) const OVERLAY_WIDTH: u32 = 3;
pub(crate) const OVERLAY_MARKER: u32 = 4;

/// The vessel path (lighter before the convergence time), the reference, the start point, thrust bounds and
/// the shading of the excluded initial span.
pub(crate) const VESSEL: RGBColor = RGBColor(31, 119, 180);
pub(crate) const VESSEL_TRANSIENT: RGBColor = RGBColor(160, 196, 226);
pub(crate) const REFERENCE: RGBColor = RGBColor(30, 30, 30);
pub(crate) const START: RGBColor = RGBColor(44, 160, 44);
pub(crate) const BOUND: RGBColor = RGBColor(214, 39, 40);
pub(crate) const EXCLUDED: RGBColor = RGBColor(140, 140, 140);

/// Vertical event markers: dark like the reference, so they read as annotations rather than data.
pub(crate) const MARKER: RGBColor = RGBColor(30, 30, 30);

/// Major and minor grid lines.
pub(crate) const GRID: RGBColor = RGBColor(222, 222, 222);
pub(crate) const GRID_FINE: RGBColor = RGBColor(245, 245, 245);

/// Series colours (the "tab10" palette without red, which marks bounds).
pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
];
