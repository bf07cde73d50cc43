//! Series drawn on a chart: polylines, scatter clouds and vertical event markers.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::legend::{LegendEntry, Swatch};
use crate::render::DrawResult;
use crate::style::{MARKER, POINT_ALPHA, POINT_RADIUS};
use crate::text::{FONT, LEGEND_PX};

/// A polyline series (possibly broken into pieces at non-finite samples).
pub(crate) struct Line {
    pub(crate) label: Option<String>,
    pub(crate) segments: Vec<Vec<(f64, f64)>>,
    pub(crate) color: RGBColor,
    pub(crate) width: u32,
    pub(crate) dashed: bool,
    /// Radius (px) of a filled circle drawn at every sample, if any.
    pub(crate) marker: Option<u32>,
}

impl Line {
    pub(crate) fn solid(label: Option<String>, segments: Vec<Vec<(f64, f64)>>, color: RGBColor, width: u32) -> Self {
        Self { label, segments, color, width, dashed: false, marker: None }
    }

    pub(crate) fn dashed(label: Option<String>, segments: Vec<Vec<(f64, f64)>>, color: RGBColor, width: u32) -> Self {
        Self { label, segments, color, width, dashed: true, marker: None }
    }

    pub(crate) fn with_markers(self, radius: u32) -> Self {
        Self { marker: Some(radius), ..self }
    }

    pub(crate) fn swatch(&self) -> Option<LegendEntry> {
        let label = self.label.clone()?;
        let (color, width, dashed, marker) = (self.color, self.width, self.dashed, self.marker);
        Some(LegendEntry { label, swatch: Swatch::Line { color, width, dashed, marker } })
    }
}

/// A scatter series: finite points drawn as small translucent dots.
pub(crate) struct Cloud {
    pub(crate) label: String,
    pub(crate) points: Vec<(f64, f64)>,
    pub(crate) color: RGBColor,
}

impl Cloud {
    pub(crate) fn swatch(&self) -> LegendEntry {
        LegendEntry { label: self.label.clone(), swatch: Swatch::Dots(self.color) }
    }
}

/// A chart with a linear x axis and a linear (default) or other y axis.
pub(crate) type Chart<'a, DB, Y = RangedCoordf64> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>;

pub(crate) fn draw_lines<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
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

pub(crate) fn draw_clouds<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart<'_, DB, Y>,
    clouds: &[Cloud],
) -> DrawResult<DB> {
    for cloud in clouds {
        let style = cloud.color.mix(POINT_ALPHA).filled();
        chart.draw_series(cloud.points.iter().map(|&p| Circle::new(p, POINT_RADIUS, style)))?;
    }
    Ok(())
}

/// Draws each marker as a dashed vertical line over the full height with its label beside the top, one
/// label row per marker so that labels of nearby markers do not overlap. A label goes to the line's left
/// in the right half of the chart, so that it stays inside the plotting area, and sits on a translucent
/// white box, so that it stays legible where it crosses a series (loss curves start high at the left).
pub(crate) fn draw_markers<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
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
