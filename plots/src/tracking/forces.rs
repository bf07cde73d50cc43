//! The thruster commands over time, one stacked panel each, with the bounds.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{switch_marker, Run};
use crate::data::segments;
use crate::draw::Line;
use crate::legend::{legend_strip, LegendEntry};
use crate::panel::{draw_panel, Panel};
use crate::render::{DrawResult, Figure};
use crate::style::{BOUND, PALETTE};
use crate::text::{fmt_num, titled};

/// The thruster commands over time, one stacked panel per thruster (`f1`..`fK`, in palette order), on a
/// common scale with the +/- bound.
pub(crate) struct ForcesFigure<'a>(pub(crate) &'a Run<'a>);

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
                x_desc: (k + 1 == d.forces.len()).then(|| "time (s)".into()),
                y_desc: format!("f{} (N)", k + 1),
                y_range: y_range.clone(),
                log_y: false,
                clouds: vec![],
                lines: vec![
                    Line::solid(Some(format!("f{}", k + 1)), segments(d.t, f), PALETTE[k % PALETTE.len()], 2),
                    bound_lines(),
                ],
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
        // `Run::new` checked that there is at least one thruster.
        let (last, above) = panels.split_last().ok_or(DrawingAreaErrorKind::LayoutError)?;
        let panel_h = (area.dim_in_pixel().1 as i32 - 28) / panels.len() as i32;
        let mut rest = area;
        for panel in above {
            let (sub, below) = rest.split_vertically(panel_h);
            draw_panel(&sub, run.t_range.clone(), panel)?;
            rest = below;
        }
        draw_panel(&rest, run.t_range.clone(), last)
    }
}
