//! The one failure type of every `asv` command, and how it is printed: the exit
//! code follows from the kind (2: the input was at fault, 1: the run failed),
//! never from the message's text.

use std::process::ExitCode;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// Bad input: a file, a flag, a combination of them (exit 2).
    #[error("{0}")]
    Usage(String),
    /// A spec that does not validate, with its diagnostics rendered as
    /// compiler-style reports that already say "error" (exit 2).
    #[error("{0}")]
    Spec(String),
    /// The closed loop's errors: exit 2 for the user's errors, 1 otherwise
    /// (`closed_loop::Error::is_user_error`).
    #[error(transparent)]
    Loop(#[from] closed_loop::Error),
    /// The run itself failed (exit 1).
    #[error("{0}")]
    Run(String),
}

impl Failure {
    /// The process exit code.
    pub fn code(&self) -> u8 {
        match self {
            Failure::Usage(_) | Failure::Spec(_) => 2,
            Failure::Loop(e) if e.is_user_error() => 2,
            Failure::Loop(_) | Failure::Run(_) => 1,
        }
    }

    /// Prints the failure on standard error and returns its exit code.
    pub fn report(&self) -> ExitCode {
        match self {
            Failure::Spec(rendered) => eprint!("{rendered}"),
            other => eprintln!("error: {other}"),
        }
        ExitCode::from(self.code())
    }
}

/// [`Failure::Usage`].
pub fn bad(message: impl Into<String>) -> Failure {
    Failure::Usage(message.into())
}

/// [`Failure::Run`].
pub fn failed(message: impl Into<String>) -> Failure {
    Failure::Run(message.into())
}

/// Prints `message` as a failure with exit `code`.
pub fn fail(code: u8, message: &str) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(code)
}
