//! One chart panel: axes, grid, the shaded excluded span, series and markers.

use std::ops::Range;

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::draw::{draw_clouds, draw_lines, draw_markers, Chart, Cloud, Line};
use crate::legend::excluded_fill;
use crate::render::DrawResult;
use crate::style::{GRID, GRID_FINE};
use crate::text::{DESC_PX, FONT, TICK_PX};
use crate::ticks::{log_tick, log_ticks, tick_formatter};

/// One chart over time (or any x) with optional shading of the excluded initial span.
pub(crate) struct Panel {
    pub(crate) x_desc: Option<String>,
    pub(crate) y_desc: String,
    /// Positive if `log_y`.
    pub(crate) y_range: Range<f64>,
    /// Logarithmic y axis.
    pub(crate) log_y: bool,
    /// Scatter series, drawn under the lines.
    pub(crate) clouds: Vec<Cloud>,
    pub(crate) lines: Vec<Line>,
    pub(crate) excluded: Option<Range<f64>>,
    /// Vertical marker lines `(x, label)`, drawn over everything else.
    pub(crate) markers: Vec<(f64, String)>,
}

impl Panel {
    /// A panel with x and y axis descriptions, a linear y axis, no scatter series and no shading.
    pub(crate) fn new(x_desc: &str, y_desc: &str, y_range: Range<f64>, lines: Vec<Line>) -> Self {
        let (x_desc, y_desc) = (Some(x_desc.to_string()), y_desc.to_string());
        Self { x_desc, y_desc, y_range, log_y: false, clouds: vec![], lines, excluded: None, markers: vec![] }
    }
}

pub(crate) fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    x_range: Range<f64>,
    panel: &Panel,
) -> DrawResult<DB> {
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
pub(crate) type Axis<'a> = (usize, &'a dyn Fn(&f64) -> String);

/// Draws the grid, axes, shading and series of `panel` on its freshly built `chart`.
pub(crate) fn fill_panel<DB: DrawingBackend, Y: Ranged<ValueType = f64> + ValueFormatter<f64>>(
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
