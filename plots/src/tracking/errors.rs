//! Distance and heading error over time, two panels.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{switch_marker, Run};
use crate::data::{padded, segments, value_range};
use crate::draw::Line;
use crate::legend::{legend_strip, LegendEntry};
use crate::panel::{draw_panel, Panel};
use crate::render::{DrawResult, Figure};
use crate::style::PALETTE;
use crate::text::titled;

/// Distance error (m) and heading error (deg) over time, two panels.
pub(crate) struct ErrorsFigure<'a>(pub(crate) &'a Run<'a>);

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
