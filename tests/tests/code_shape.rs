//! The shape the workspace keeps: no source file over 1,000 lines, and no
//! function over 200 lines outside tests (`#[cfg(test)]` modules, `tests/`
//! and `benches/` folders). Long functions are where jobs hide; the limits are
//! the issue's targets, and this test keeps them.
//!
//! The scanner is a small Rust lexer: it skips comments (nested block comments
//! too), string, raw-string, byte and char literals, so braces inside them do
//! not count, and tells a lifetime (`'a`) from a char literal (`'a'`). It is
//! checked first on synthetic sources whose answers are known.

use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 1000;
const MAX_FN_LINES: usize = 200;

/// The source with comments and literals blanked (newlines kept, so line
/// numbers stay), leaving only code.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    let blank = |out: &mut String, s: &[u8]| {
        for &c in s {
            out.push(if c == b'\n' { '\n' } else { ' ' });
        }
    };
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            let end = src[i..].find('\n').map_or(b.len(), |e| i + e);
            blank(&mut out, &b[i..end]);
            i = end;
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            let (mut depth, mut j) = (1, i + 2);
            while j < b.len() && depth > 0 {
                if b[j] == b'/' && b.get(j + 1) == Some(&b'*') {
                    depth += 1;
                    j += 2;
                } else if b[j] == b'*' && b.get(j + 1) == Some(&b'/') {
                    depth -= 1;
                    j += 2;
                } else {
                    j += 1;
                }
            }
            blank(&mut out, &b[i..j]);
            i = j;
        } else if (c == b'r' || (c == b'b' && b.get(i + 1) == Some(&b'r')))
            && !is_ident(b.get(i.wrapping_sub(1)).copied())
            && raw_string_start(b, i).is_some()
        {
            let (hashes, open) = raw_string_start(b, i).unwrap_or_default();
            let close: Vec<u8> = std::iter::once(b'"').chain(std::iter::repeat_n(b'#', hashes)).collect();
            let end = b[open + 1..].windows(close.len()).position(|w| w == close.as_slice());
            let j = end.map_or(b.len(), |e| open + 1 + e + close.len());
            blank(&mut out, &b[i..j]);
            i = j;
        } else if c == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            let j = (j + 1).min(b.len());
            blank(&mut out, &b[i..j]);
            i = j;
        } else if c == b'\'' {
            // A char literal ('x', '\n', '\u{7b}') or a lifetime ('a).
            let j = if b.get(i + 1) == Some(&b'\\') {
                // Past the escaped character (it may be a quote), to the closing one.
                let mut j = i + 3;
                while j < b.len() && b[j] != b'\'' {
                    j += 1;
                }
                j + 1
            } else {
                let ch_len = src[i + 1..].chars().next().map_or(1, char::len_utf8);
                if b.get(i + 1 + ch_len) == Some(&b'\'') {
                    i + 2 + ch_len
                } else {
                    i + 1
                }
            };
            let j = j.min(b.len());
            blank(&mut out, &b[i..j]);
            i = j;
        } else {
            let ch = src[i..].chars().next().unwrap_or(' ');
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

fn is_ident(c: Option<u8>) -> bool {
    c.is_some_and(|c| c.is_ascii_alphanumeric() || c == b'_')
}

/// `r"`, `r#"`, `br##"` ...: the number of hashes and the opening quote's index.
fn raw_string_start(b: &[u8], i: usize) -> Option<(usize, usize)> {
    let mut j = i + if b[i] == b'b' { 2 } else { 1 };
    let start = j;
    while b.get(j) == Some(&b'#') {
        j += 1;
    }
    (b.get(j) == Some(&b'"')).then_some((j - start, j))
}

/// The functions of `src` with a body: (name, first line, lines), skipping
/// `#[cfg(test)]` items.
fn functions(src: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(src);
    let line_of = |offset: usize| code[..offset].matches('\n').count() + 1;
    let b = code.as_bytes();
    let mut found = Vec::new();
    let mut i = 0;
    while i + 2 < b.len() {
        // `#[cfg(test)]` and the item it gates are skipped whole.
        if code[i..].starts_with("#[cfg(test)]") {
            i = skip_item(b, i + "#[cfg(test)]".len());
            continue;
        }
        let is_fn = &b[i..i + 2] == b"fn"
            && !is_ident(b.get(i.wrapping_sub(1)).copied())
            && b.get(i + 2).is_some_and(|c| c.is_ascii_whitespace());
        if !is_fn {
            i += 1;
            continue;
        }
        let name: String =
            code[i + 2..].trim_start().chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
        // The body starts at the first `{` outside parentheses and brackets;
        // a `;` first means a declaration (a trait method without a body).
        let (mut j, mut nest) = (i + 2, 0i32);
        let mut body = None;
        while j < b.len() {
            match b[j] {
                b'(' | b'[' => nest += 1,
                b')' | b']' => nest -= 1,
                b'{' if nest == 0 => {
                    body = Some(j);
                    break;
                }
                b';' if nest == 0 => break,
                _ => {}
            }
            j += 1;
        }
        let Some(open) = body else {
            i = j + 1;
            continue;
        };
        let close = matching(b, open);
        let (first, last) = (line_of(i), line_of(close));
        found.push((name, first, last - first + 1));
        // Nested functions count inside their parent; go on after the name.
        i += 2;
    }
    found
}

/// The index of the `}` matching the `{` at `open` (the end when unbalanced).
fn matching(b: &[u8], open: usize) -> usize {
    let mut depth = 0i32;
    for (k, &c) in b.iter().enumerate().skip(open) {
        match c {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return k;
                }
            }
            _ => {}
        }
    }
    b.len().saturating_sub(1)
}

/// The end of the item after an attribute: past its `;` or its braced body.
fn skip_item(b: &[u8], from: usize) -> usize {
    let mut j = from;
    while j < b.len() {
        match b[j] {
            b';' => return j + 1,
            b'{' => return matching(b, j) + 1,
            _ => j += 1,
        }
    }
    b.len()
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every `.rs` file of the workspace (crates, generated crates, tests, fuzz
/// targets), outside build output.
fn sources() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if p.is_dir() {
                if !(name == "target" || name.starts_with('.')) {
                    walk(&p, out);
                }
            } else if name.ends_with(".rs") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root(), &mut out);
    out.sort();
    out
}

fn relative(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

/// Whether a file is test or benchmark code, where long functions are allowed.
fn is_test_code(rel: &str) -> bool {
    rel.split('/').any(|part| part == "tests" || part == "benches")
}

#[test]
fn the_scanner_counts_what_a_reader_counts() {
    // Braces in strings, raw strings, chars and comments do not count; a
    // lifetime is not a char; a declaration has no body; cfg(test) is skipped.
    let src = "/// doc {\nfn a<'x>(s: &'x str) -> char {\n    let _ = \"}}\";\n    let _ = r#\"{\"#;\n    // }\n    /* { /* } */ */\n    '}'\n}\ntrait T {\n    fn declared(&self);\n}\n#[cfg(test)]\nmod tests {\n    fn hidden() {}\n}\nfn b() {\n    if true {\n        let _ = '\\'';\n    }\n}\n";
    let f = functions(src);
    assert_eq!(f, vec![("a".to_string(), 2, 7), ("b".to_string(), 16, 5)], "{f:?}");
    // A function one line over the limit is found, at its length.
    let long = format!("fn long() {{\n{}}}\n", "    let _x = 1;\n".repeat(MAX_FN_LINES - 1));
    assert_eq!(functions(&long), vec![("long".to_string(), 1, MAX_FN_LINES + 1)]);
}

#[test]
fn no_file_over_1000_lines_and_no_function_over_200_outside_tests() {
    let mut report = Vec::new();
    let files = sources();
    assert!(files.len() > 100, "only {} sources found under {}", files.len(), root().display());
    for path in files {
        let rel = relative(&path);
        let src = std::fs::read_to_string(&path).unwrap();
        let n = src.lines().count();
        if n > MAX_FILE_LINES {
            report.push(format!("{rel}: {n} lines (at most {MAX_FILE_LINES})"));
        }
        if is_test_code(&rel) {
            continue;
        }
        for (name, line, len) in functions(&src) {
            if len > MAX_FN_LINES {
                report.push(format!("{rel}:{line}: fn {name} is {len} lines (at most {MAX_FN_LINES})"));
            }
        }
    }
    assert!(report.is_empty(), "{}", report.join("\n"));
}
