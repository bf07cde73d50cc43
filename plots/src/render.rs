//! Rendering a validated figure to SVG and PNG files.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::style::SIZE;
use crate::text::ensure_font;
use crate::PlotError;

/// Renders a validated `figure` to `<path_without_ext>.{svg,png}`, creating the parent directory if needed.
pub(crate) fn write_figure(path_without_ext: &Path, figure: &impl Figure) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font()?;
    if let Some(parent) = path_without_ext.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|source| PlotError::CreateDir { path: parent.to_path_buf(), source })?;
    }
    Ok(render(path_without_ext, figure)?.into())
}

/// A figure that can be drawn on any plotters backend.
pub(crate) trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

pub(crate) type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Draws `figure` into `<base>.svg` and `<base>.png`.
pub(crate) fn render(base: &Path, figure: &impl Figure) -> Result<[PathBuf; 2], PlotError> {
    fn finish<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, figure: &impl Figure) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        figure.draw(&root)?;
        root.present()
    }
    let svg = with_extension(base, "svg");
    finish(SVGBackend::new(&svg, SIZE).into_drawing_area(), figure)
        .map_err(|e| PlotError::Draw { path: svg.clone(), source: Box::new(e) })?;
    let png = with_extension(base, "png");
    finish(BitMapBackend::new(&png, SIZE).into_drawing_area(), figure)
        .map_err(|e| PlotError::Draw { path: png.clone(), source: Box::new(e) })?;
    Ok([svg, png])
}

/// `base` with `.ext` appended (unlike `Path::with_extension`, keeps any dot already in the name).
pub(crate) fn with_extension(base: &Path, ext: &str) -> PathBuf {
    let mut name = base.as_os_str().to_owned();
    name.push(".");
    name.push(ext);
    PathBuf::from(name)
}
