//! Why a plot could not be written.

use std::path::PathBuf;

/// Why a plot could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// An input (named) has no samples.
    #[error("nothing to plot: `{0}` is empty")]
    Empty(String),
    /// Two inputs that are sampled together have different lengths.
    #[error("length mismatch: `{name}` has {len} samples but `{reference}` has {expected}")]
    LengthMismatch {
        /// The input whose length is wrong.
        name: String,
        /// Its length.
        len: usize,
        /// The input it must match.
        reference: String,
        /// That input's length.
        expected: usize,
    },
    /// An input (named) has no sample that can be drawn.
    #[error("nothing to plot: `{0}` has no finite values")]
    NoFiniteData(String),
    /// An input's finite values are so far apart that their span overflows.
    #[error("cannot plot `{0}`: its values span more than the f64 range")]
    Unplottable(String),
    /// A scalar parameter is out of its domain.
    #[error("invalid `{name}` = {value}: {reason}")]
    InvalidValue {
        /// The parameter.
        name: String,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// The output directory could not be created.
    #[error("cannot create directory {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Drawing or writing a file failed.
    #[error("cannot draw {}: {source}", path.display())]
    Draw {
        /// The file.
        path: PathBuf,
        /// The backend's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The embedded font could not be registered, so no text could be drawn.
    #[error("the embedded font could not be registered with plotters")]
    Font,
}
