//! User-facing errors that point into a source file.
//!
//! A [`Diagnostic`] is a message, a byte span of the file and an optional hint.
//! It renders like a compiler error, with file, line and column and the line
//! itself underlined, because a spec author fixes an error fastest when shown
//! where it is.

use std::fmt::Write as _;
use std::ops::Range;

/// One error in a source file.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// What is wrong, as one sentence.
    pub message: String,
    /// Byte range in the source the error is about.
    pub span: Range<usize>,
    /// How to fix it, when we can tell.
    pub help: Option<String>,
}

impl Diagnostic {
    /// An error at `span`.
    pub fn new(message: impl Into<String>, span: Range<usize>) -> Self {
        Self { message: message.into(), span, help: None }
    }

    /// Adds a hint.
    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }
}

/// Line and column (both 1-based, column in characters) of a byte offset.
pub fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let offset = floor_char_boundary(src, offset.min(src.len()));
    let before = &src[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let col = src[line_start..offset].chars().count() + 1;
    (line, col)
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Errors found in one file, rendered together.
#[derive(Clone, Debug)]
pub struct SourceErrors {
    /// The file's name as the user gave it.
    pub file: String,
    /// The file's text.
    pub src: String,
    /// The errors, in file order.
    pub diagnostics: Vec<Diagnostic>,
}

impl SourceErrors {
    /// Renders every diagnostic, compiler style.
    pub fn render(&self) -> String {
        let mut out = String::new();
        for d in &self.diagnostics {
            render_one(&mut out, &self.file, &self.src, d);
        }
        if self.diagnostics.len() > 1 {
            let _ = writeln!(out, "error: {} has {} errors", self.file, self.diagnostics.len());
        }
        out
    }
}

impl std::fmt::Display for SourceErrors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.render())
    }
}

impl std::error::Error for SourceErrors {}

fn render_one(out: &mut String, file: &str, src: &str, d: &Diagnostic) {
    let (line, col) = line_col(src, d.span.start);
    let _ = writeln!(out, "error: {}", d.message);
    let _ = writeln!(out, "  --> {file}:{line}:{col}");
    let text = src.lines().nth(line - 1).unwrap_or("").trim_end_matches('\r');
    let gutter = line.to_string().len();
    let _ = writeln!(out, "{:gutter$} |", "");
    let _ = writeln!(out, "{line} | {text}");
    // Underline to the end of the span or of the line, whichever comes first.
    let (end_line, end_col) = line_col(src, d.span.end.max(d.span.start + 1));
    let width = if end_line == line {
        end_col.saturating_sub(col).max(1)
    } else {
        (text.chars().count() + 1).saturating_sub(col)
    };
    let _ = writeln!(out, "{:gutter$} | {:pad$}{}", "", "", "^".repeat(width.max(1)), pad = col - 1);
    if let Some(help) = &d.help {
        let _ = writeln!(out, "{:gutter$} = help: {help}", "");
    }
    out.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_are_one_based() {
        let src = "a = 1\nbb = [1, 2]\n";
        assert_eq!(line_col(src, 0), (1, 1));
        assert_eq!(line_col(src, 6), (2, 1));
        assert_eq!(line_col(src, 11), (2, 6));
    }

    #[test]
    fn rendering_shows_file_line_and_caret() {
        let src = "[solver]\nhorizon = 0\n";
        let e = SourceErrors {
            file: "asv.toml".into(),
            src: src.into(),
            diagnostics: vec![Diagnostic::new("horizon must be at least 1", 19..20).with_help("N = 40 in the paper")],
        };
        let r = e.render();
        assert!(r.contains("--> asv.toml:2:11"), "{r}");
        assert!(r.contains("2 | horizon = 0"), "{r}");
        assert!(r.contains("  |           ^\n"), "{r}");
        assert!(r.contains("= help: N = 40"), "{r}");
    }
}
