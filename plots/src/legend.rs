//! Legends: entries with their swatches, laid out in centred rows above the plotting areas.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::style::{EXCLUDED, POINT_RADIUS};
use crate::text::{FONT, LEGEND_PX};

pub(crate) enum Swatch {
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

pub(crate) struct LegendEntry {
    pub(crate) label: String,
    pub(crate) swatch: Swatch,
}

impl LegendEntry {
    pub(crate) fn excluded(label: String) -> Self {
        Self { label, swatch: Swatch::Shade(excluded_fill()) }
    }
}

pub(crate) fn excluded_fill() -> RGBAColor {
    EXCLUDED.mix(0.25)
}

/// Draws a horizontal legend (wrapping into rows, each centred) at the top of `area` and returns the area
/// below it. Legends sit outside the plotting areas so that they never hide data.
pub(crate) fn legend_strip<DB: DrawingBackend>(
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
