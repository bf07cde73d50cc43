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
/// common scale with each thruster's bounds.
pub(crate) struct ForcesFigure<'a>(pub(crate) &'a Run<'a>);

impl Figure for ForcesFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let run = self.0;
        let d = run.data;
        // One scale for every panel: all bounds and all commands, with a margin.
        let finite = d.forces.iter().flat_map(|f| f.iter()).copied().filter(|v| v.is_finite());
        let (lo, hi) = d
            .force_bounds
            .iter()
            .flat_map(|b| b.iter().copied())
            .chain(finite)
            .fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let margin = 0.075 * (hi - lo);
        let y_range = lo - margin..hi + margin;
        let (t0, t1) = (run.t_range.start, run.t_range.end);
        let symmetric = d.force_bounds.iter().all(|[l, u]| *l == -*u);
        let same = d.force_bounds.windows(2).all(|w| w[0] == w[1]);
        let label = match d.force_bounds.first() {
            Some([_, u]) if same && symmetric => format!("bound ±{} N", fmt_num(*u)),
            Some([l, u]) if same => format!("bounds {} .. {} N", fmt_num(*l), fmt_num(*u)),
            _ => "bounds (per thruster)".to_string(),
        };
        let bound_lines = |k: usize| {
            let [l, u] = d.force_bounds[k];
            Line::dashed(Some(label.clone()), vec![vec![(t0, u), (t1, u)], vec![(t0, l), (t1, l)]], BOUND, 2)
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
                    bound_lines(k),
                ],
                excluded: run.excluded.clone(),
                markers: switch_marker(run.data),
            })
            .collect();
        let mut entries: Vec<_> = panels.iter().filter_map(|p| p.lines[0].swatch()).collect();
        entries.extend(bound_lines(0).swatch());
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
