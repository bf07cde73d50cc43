//! Helpers shared by the tests of every figure.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::style::SIZE;

/// A directory under the system temp dir that does not exist yet.
pub(crate) fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("plots-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub(crate) fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert!(bytes.len() > 24, "{} is too short for a PNG", path.display());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (width, height)
}

/// Size of a blank white PNG of [`SIZE`], for comparison.
pub(crate) fn blank_png_len(dir: &Path) -> u64 {
    let path = dir.join("blank.png");
    let root = BitMapBackend::new(&path, SIZE).into_drawing_area();
    root.fill(&WHITE).unwrap();
    root.present().unwrap();
    drop(root);
    std::fs::metadata(&path).unwrap().len()
}

pub(crate) fn assert_png_drawn(path: &Path, blank_len: u64) {
    assert_eq!(png_size(path), SIZE, "{}", path.display());
    let len = std::fs::metadata(path).unwrap().len();
    assert!(len > 4 * blank_len, "{} looks blank: {len} bytes vs {blank_len} for a blank image", path.display());
}

pub(crate) fn assert_svg_contains(path: &Path, texts: &[&str]) {
    let svg = std::fs::read_to_string(path).unwrap();
    assert!(svg.starts_with("<svg"), "{} is not an SVG", path.display());
    for text in texts {
        assert!(svg.contains(text), "{} lacks the text {text:?}", path.display());
    }
}
