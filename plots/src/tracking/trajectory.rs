//! Vessel path against the reference path at equal scale.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::Run;
use crate::data::{segments, segments_where, value_range};
use crate::draw::{draw_lines, Line};
use crate::legend::{legend_strip, LegendEntry, Swatch};
use crate::render::{DrawResult, Figure};
use crate::style::{GRID, GRID_FINE, REFERENCE, START, VESSEL, VESSEL_TRANSIENT};
use crate::text::{fmt_num, titled, DESC_PX, FONT, TICK_PX};
use crate::ticks::tick_formatter;

/// Vessel path against the reference path, x/y in metres at equal scale.
pub(crate) struct TrajectoryFigure<'a>(pub(crate) &'a Run<'a>);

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
