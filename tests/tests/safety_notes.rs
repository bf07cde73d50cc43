//! Every `unsafe` block and `unsafe impl` says why it is sound.
//!
//! The scan covers the generated crates (`generated/`), the static sources that
//! codegen copies into them (`templates/static/`), the C ABI template and every
//! workspace crate's `src/`. An `unsafe {` or `unsafe impl` on a line needs a
//! `// SAFETY:` comment in the run of comment and attribute lines directly above
//! that line (or on the line itself, before the keyword). Text inside string
//! literals and comments is not code and is skipped.
//!
//! The checker is tested on synthetic inputs first, so that a checker that
//! finds nothing cannot pass for a clean tree.

use std::fs;
use std::path::{Path, PathBuf};

/// A line that needs a note and has none: `(line number, the line)`.
type Missing = Vec<(usize, String)>;

/// The lines of `src` with an `unsafe` block or impl that no `// SAFETY:` comment
/// explains.
fn missing_notes(src: &str) -> Missing {
    let lines: Vec<&str> = src.lines().collect();
    let code = code_only(src);
    let mut missing = Vec::new();
    for (i, line) in code.iter().enumerate() {
        let Some(at) = unsafe_use(line) else { continue };
        let same_line = lines[i][..at].contains("SAFETY:") || lines[i][..at].contains("/* SAFETY");
        let above = lines[..i]
            .iter()
            .rev()
            .map(|l| l.trim_start())
            .take_while(|l| l.starts_with("//") || l.starts_with("#[") || l.starts_with("#!["))
            .any(|l| l.starts_with("// SAFETY:") || l.starts_with("//SAFETY:"));
        if !(same_line || above) {
            missing.push((i + 1, lines[i].trim().to_string()));
        }
    }
    missing
}

/// Byte offset of an `unsafe {` (any spacing) or `unsafe impl` in a line of code.
fn unsafe_use(code: &str) -> Option<usize> {
    let bytes = code.as_bytes();
    let mut from = 0;
    while let Some(k) = code[from..].find("unsafe") {
        let at = from + k;
        let end = at + "unsafe".len();
        let word = (at == 0 || !is_ident(bytes[at - 1])) && bytes.get(end).is_none_or(|&b| !is_ident(b));
        let after = code[end..].trim_start();
        let impl_kw = after.strip_prefix("impl").is_some_and(|r| r.bytes().next().is_none_or(|b| !is_ident(b)));
        if word && (after.starts_with('{') || impl_kw) {
            return Some(at);
        }
        from = end;
    }
    None
}

fn is_ident(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// Each line of `src` with comments and the contents of string and character
/// literals blanked out (so `"unsafe {"` in a string is not code). Handles `//`,
/// nested `/* */`, `"..."` with escapes and raw strings `r#"..."#`; lifetimes
/// (`'a`) are told from character literals by the closing quote.
fn code_only(src: &str) -> Vec<String> {
    #[derive(Clone, Copy, PartialEq)]
    enum In {
        Code,
        Block(usize),
        Str,
        Raw(usize),
    }
    let mut state = In::Code;
    let mut out = Vec::new();
    for line in src.lines() {
        let b: Vec<char> = line.chars().collect();
        let mut o = String::with_capacity(line.len());
        let mut i = 0;
        while i < b.len() {
            let c = b[i];
            let next = b.get(i + 1).copied();
            match state {
                In::Code => {
                    if c == '/' && next == Some('/') {
                        break;
                    } else if c == '/' && next == Some('*') {
                        state = In::Block(1);
                        i += 2;
                        continue;
                    } else if c == '"' {
                        state = In::Str;
                    } else if c == 'r'
                        && (next == Some('"') || next == Some('#'))
                        && (i == 0 || !is_ident(b[i - 1] as u8))
                    {
                        let hashes = b[i + 1..].iter().take_while(|&&h| h == '#').count();
                        if b.get(i + 1 + hashes) == Some(&'"') {
                            state = In::Raw(hashes);
                            i += 2 + hashes;
                            o.push(' ');
                            continue;
                        }
                    } else if c == '\'' {
                        // A character literal: 'x', '\n', '\u{..}'; otherwise a lifetime.
                        let close = if next == Some('\\') {
                            b[i + 2..].iter().position(|&q| q == '\'').map(|p| i + 2 + p)
                        } else if b.get(i + 2) == Some(&'\'') {
                            Some(i + 2)
                        } else {
                            None
                        };
                        if let Some(end) = close {
                            o.push(' ');
                            i = end + 1;
                            continue;
                        }
                    }
                    o.push(c);
                }
                In::Block(depth) => {
                    if c == '*' && next == Some('/') {
                        state = if depth == 1 { In::Code } else { In::Block(depth - 1) };
                        i += 2;
                        continue;
                    } else if c == '/' && next == Some('*') {
                        state = In::Block(depth + 1);
                        i += 2;
                        continue;
                    }
                }
                In::Str => {
                    if c == '\\' {
                        i += 2;
                        continue;
                    } else if c == '"' {
                        state = In::Code;
                        o.push(c);
                    }
                }
                In::Raw(hashes) => {
                    if c == '"' && b[i + 1..].iter().take(hashes).filter(|&&h| h == '#').count() == hashes {
                        state = In::Code;
                        i += 1 + hashes;
                        continue;
                    }
                }
            }
            i += 1;
        }
        out.push(o);
    }
    out
}

/// Every `.rs` (and `.rs.tera`) file under `dir`, sorted, skipping build output.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if p.is_dir() {
            if name != "target" && !name.starts_with('.') {
                rust_files(&p, out);
            }
        } else if name.ends_with(".rs") || name.ends_with(".rs.tera") {
            out.push(p);
        }
    }
}

/// The workspace root (this crate is `tests/`).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// The files the scan covers: generated crates, codegen's templates and every
/// workspace member's `src/`.
fn scanned_files() -> Vec<PathBuf> {
    let root = root();
    let mut files = Vec::new();
    rust_files(&root.join("generated"), &mut files);
    rust_files(&root.join("templates"), &mut files);
    let mut members: Vec<PathBuf> = fs::read_dir(&root)
        .expect("workspace root")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("Cargo.toml").is_file() && p.join("src").is_dir())
        .filter(|p| p.file_name().is_some_and(|n| n != "generated"))
        .collect();
    members.sort();
    for m in members {
        rust_files(&m.join("src"), &mut files);
    }
    files
}

#[test]
fn the_checker_finds_an_unexplained_unsafe_block() {
    let src = "fn f(p: *const u8) -> u8 {\n    unsafe { *p }\n}\n";
    assert_eq!(missing_notes(src), vec![(2, "unsafe { *p }".to_string())]);
    let src = "fn f(p: *const u8) -> u8 {\n    let x = 1;\n    unsafe{ *p }\n}\n";
    assert_eq!(missing_notes(src).len(), 1, "no space before the brace");
}

#[test]
fn the_checker_finds_an_unexplained_unsafe_impl() {
    let src = "struct S;\nunsafe impl Send for S {}\n";
    assert_eq!(missing_notes(src), vec![(2, "unsafe impl Send for S {}".to_string())]);
    // A note above a different item does not count once code intervenes.
    let src = "// SAFETY: for A.\nunsafe impl Send for A {}\nunsafe impl Sync for A {}\n";
    assert_eq!(missing_notes(src), vec![(3, "unsafe impl Sync for A {}".to_string())]);
}

#[test]
fn the_checker_accepts_explained_unsafe() {
    let src = "\
fn f(p: *const u8) -> u8 {
    // SAFETY: the caller passes a valid pointer;
    // it is read once.
    unsafe { *p }
}
// SAFETY: no thread affinity.
#[cfg(unix)]
unsafe impl Send for S {}
fn g(p: *const u8) -> u8 {
    // SAFETY: as above.
    let v = call(unsafe {
        *p
    });
    v
}
";
    assert!(missing_notes(src).is_empty(), "{:?}", missing_notes(src));
}

#[test]
fn the_checker_needs_the_note_directly_above() {
    // A note two statements up, with code between, explains nothing here.
    let src = "fn f(p: *const u8) -> u8 {\n    // SAFETY: p is valid.\n    let q = p;\n    unsafe { *q }\n}\n";
    assert_eq!(missing_notes(src).len(), 1);
    // A comment that is not a SAFETY note does not count.
    let src = "fn f(p: *const u8) -> u8 {\n    // Reads p.\n    unsafe { *p }\n}\n";
    assert_eq!(missing_notes(src).len(), 1);
}

#[test]
fn the_checker_skips_strings_comments_and_other_words() {
    let src = r####"
fn f() {
    let s = "unsafe { not code }";
    let r = r#"unsafe impl Not for Code {}"#;
    // unsafe { in a comment }
    /* unsafe { in a block comment } */
    let c = '{';
    let q = quote!(unsafe_fn { x });
    let lifetime: &'static str = "x";
}
unsafe fn declared_not_used() {}
pub unsafe extern "C" fn ffi() {}
"####;
    assert!(missing_notes(src).is_empty(), "{:?}", missing_notes(src));
}

#[test]
fn the_scan_covers_the_generated_kernels_and_every_crate() {
    let files = scanned_files();
    let root = root();
    for must in [
        "generated/asv/src/kernels.rs",
        "generated/asv/src/cpu.rs",
        "generated/asv_coupled/src/kernels.rs",
        "templates/static/kernels.rs",
        "templates/capi/ffi.rs.tera",
        "runtime/src/lib.rs",
        "codegen/src/lib.rs",
        "solver_cache/src/lib.rs",
    ] {
        assert!(files.contains(&root.join(must)), "{must} is not scanned");
    }
    // The generated kernels do have unsafe blocks: the scan is not vacuous.
    let kernels = fs::read_to_string(root.join("generated/asv/src/kernels.rs")).expect("kernels.rs");
    let uses = code_only(&kernels).iter().filter(|l| unsafe_use(l).is_some()).count();
    assert!(uses >= 8, "expected the AVX2 kernels' unsafe blocks and impls, found {uses}");
}

/// The violations in the scanned files under `prefixes` (all files for none).
fn violations(prefixes: &[&str]) -> Vec<String> {
    let root = root();
    let mut report = Vec::new();
    for path in scanned_files() {
        let rel = path.strip_prefix(&root).unwrap_or(&path).to_path_buf();
        if !prefixes.is_empty() && !prefixes.iter().any(|p| rel.starts_with(p)) {
            continue;
        }
        let src = fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for (line, text) in missing_notes(&src) {
            report.push(format!("{}:{line}: {text}", rel.display()));
        }
    }
    report
}

fn assert_none(report: Vec<String>) {
    assert!(
        report.is_empty(),
        "{} unsafe block(s) or impl(s) without a `// SAFETY:` comment directly above:\n{}",
        report.len(),
        report.join("\n")
    );
}

#[test]
fn the_generated_code_and_its_templates_explain_every_unsafe() {
    assert_none(violations(&["generated", "templates", "codegen", "runtime", "generic"]));
}

#[test]
fn every_unsafe_block_and_impl_has_a_safety_note() {
    assert_none(violations(&[]));
}
