//! Text: the embedded font, its sizes, number formatting for labels and figure titles.

use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;

use crate::PlotError;

/// Font family used for all text; the embedded font is registered under this name.
pub(crate) const FONT: &str = "sans-serif";

/// DejaVu Sans, embedded so that PNG output does not depend on the fonts installed on the machine.
static FONT_TTF: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Text sizes (px): figure titles, axis descriptions, tick labels, legend and marker labels.
pub(crate) const TITLE_PX: u32 = 30;
pub(crate) const DESC_PX: u32 = 20;
pub(crate) const TICK_PX: u32 = 16;
pub(crate) const LEGEND_PX: u32 = 18;

/// Registers the embedded font for [`FONT`] with plotters, once per process.
pub(crate) fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_TTF).is_ok()) {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// Formats a number compactly for labels: at most three decimals, no trailing zeros.
pub(crate) fn fmt_num(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { &s };
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Draws the figure title at the top of `root` and returns the area below it.
pub(crate) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    // A long title shrinks to fit the width rather than being cut off at both ends.
    let width = root.dim_in_pixel().0 as f64 - 24.0;
    let natural = root.estimate_text_size(title, &TextStyle::from((FONT, TITLE_PX).into_font()))?.0 as f64;
    let px = if natural > width { (TITLE_PX as f64 * width / natural).floor().max(12.0) } else { TITLE_PX as f64 };
    root.margin(8, 0, 0, 0).titled(title, (FONT, px))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::style::SIZE;
    use crate::test_util::*;

    /// Text alone must put pixels into a PNG, i.e. the embedded font is registered and rasterised.
    #[test]
    fn text_renders_in_png() {
        let dir = fresh_dir("text");
        std::fs::create_dir_all(&dir).unwrap();
        ensure_font().unwrap();
        ensure_font().unwrap();
        let blank = blank_png_len(&dir);
        let path = dir.join("text.png");
        let root = BitMapBackend::new(&path, SIZE).into_drawing_area();
        root.fill(&WHITE).unwrap();
        for row in 0..20 {
            root.draw_text(
                "The quick brown fox, 0123456789 (m) ±°",
                &(FONT, 30).into_text_style(&root),
                (20, 40 * row),
            )
            .unwrap();
        }
        root.present().unwrap();
        drop(root);
        assert!(std::fs::metadata(&path).unwrap().len() > 4 * blank);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
