//! The one error type of the closed loop: what a controller, a run or an
//! experiment can fail with, as kinds a caller can act on (the CLI maps them to
//! exit codes with [`Error::is_user_error`], never by reading the message).

use std::path::PathBuf;

/// A boxed error from code the closed loop calls back (a step hook).
pub type Source = Box<dyn std::error::Error + Send + Sync>;

/// What a controller lacks, for [`Error::Unsupported`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Missing {
    /// A residual network (weights, a learner, a history window).
    Residual,
    /// Access to its prediction model (a step, its sensitivities, parameters).
    Model,
    /// Per-stage offsets in the plan (a disturbance forecast).
    StageOffsets,
}

impl std::fmt::Display for Missing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Missing::Residual => "has no residual network",
            Missing::Model => "does not expose its prediction model",
            Missing::StageOffsets => "takes no disturbance forecast (stage offsets)",
        })
    }
}

/// Why a closed-loop operation failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The runtime refused an input (a size, a non-finite number).
    #[error(transparent)]
    Input(#[from] runtime::InputError),
    /// The runtime could not set a solver up.
    #[error(transparent)]
    Setup(#[from] runtime::SetupError),
    /// A residual weights file does not fit.
    #[error(transparent)]
    Weights(#[from] runtime::WeightsError),
    /// A residual's feature name the history window does not know.
    #[error(transparent)]
    Feature(#[from] runtime::window::UnknownFeature),
    /// The generic solver failed.
    #[error(transparent)]
    Generic(#[from] generic::GenericError),
    /// A recording could not be built, read or written.
    #[error(transparent)]
    Recording(#[from] sim::recording::RecordingError),
    /// A generated solver from the solver cache could not be opened or created.
    #[error(transparent)]
    Load(#[from] solver_cache::LoadError),
    /// A call into a loaded generated solver was refused.
    #[error(transparent)]
    Call(#[from] solver_cache::CallError),
    /// The solver cache could not generate or build a solver.
    #[error(transparent)]
    Cache(#[from] solver_cache::CacheError),
    /// The online learner refused its settings.
    #[error(transparent)]
    Online(#[from] learn::online::OnlineConfigError),
    /// The online learner's pairs cannot be built for this spec and weights.
    #[error(transparent)]
    Pairs(#[from] learn::online::PairError),
    /// The learner thread could not start.
    #[error(transparent)]
    Spawn(#[from] learn::deploy::SpawnError),
    /// The controller lacks what the operation needs.
    #[error("{controller} {missing}")]
    Unsupported {
        /// The controller's name.
        controller: String,
        /// What it lacks.
        missing: Missing,
    },
    /// A buffer of the wrong length.
    #[error("the {what} holds {got} numbers; {expected} expected")]
    Size {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length the problem needs.
        expected: usize,
    },
    /// A setting out of its range (`key` as written in the TOML, e.g.
    /// `observer.wave_noise`; `reason` says what was expected: "must be ...").
    #[error("{key} {reason}")]
    Setting {
        /// The setting.
        key: String,
        /// What was expected.
        reason: String,
    },
    /// A name that is none of the known ones (a controller kind).
    #[error("unknown {what} `{name}`; expected one of {}", expected.join(", "))]
    Unknown {
        /// What was named.
        what: &'static str,
        /// The name given.
        name: String,
        /// The names known.
        expected: Vec<&'static str>,
    },
    /// The spec, the scenario or the options do not fit together (a `dt`, the
    /// number of thrusters, a duration).
    #[error("{0}")]
    Mismatch(String),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// A file could not be parsed (`file:line: ...` in the message where known).
    #[error("{0}")]
    Parse(String),
    /// An error in a file's content (the file names it; `source` the rest).
    #[error("{file}: {source}")]
    InFile {
        /// The file.
        file: String,
        /// What is wrong in it.
        source: Box<Error>,
    },
    /// A step hook (e.g. `asv track`'s instance dumps) ended the run.
    #[error("{0}")]
    Hook(Source),
}

impl Error {
    /// Whether the input was at fault (a bad file, setting or combination),
    /// rather than the software or the machine.
    pub fn is_user_error(&self) -> bool {
        match self {
            Error::InFile { source, .. } => source.is_user_error(),
            Error::Load(e) => e.is_user_error(),
            Error::Cache(e) => e.is_user_error(),
            Error::Io { .. } | Error::Hook(_) | Error::Call(_) | Error::Spawn(_) => false,
            _ => true,
        }
    }

    /// [`Error::Setting`] from a key and a reason.
    pub fn setting(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Setting { key: key.into(), reason: reason.into() }
    }

    /// [`Error::Unsupported`] for `controller`.
    pub fn unsupported(controller: impl Into<String>, missing: Missing) -> Self {
        Error::Unsupported { controller: controller.into(), missing }
    }

    /// This error in `file`.
    pub fn in_file(self, file: impl Into<String>) -> Self {
        Error::InFile { file: file.into(), source: Box::new(self) }
    }

    /// [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
}
