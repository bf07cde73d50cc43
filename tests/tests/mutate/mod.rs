//! Mutation-based fuzzing support shared by the fuzz tests (`tests/tests/fuzz.rs`,
//! `cli/tests/fuzz_instance.rs`): edits of a valid seed (lines deleted, duplicated,
//! swapped; bytes flipped or set; numbers replaced by extreme values, NaN,
//! infinities, nothing or other types; junk inserted; truncation), as proptest
//! strategies so a failing case shrinks to few edits, and a watchdog that turns a
//! hang into a failure.

#![allow(dead_code)]

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, RngSeed};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Texts a number may be replaced by: extremes, non-finite values, nothing,
/// other TOML/JSON types, numbers that overflow integers.
pub const NUMBERS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "+inf",
    "1e308",
    "-1e308",
    "1e309",
    "1.7976931348623157e308",
    "5e-324",
    "1e-320",
    "0",
    "-0.0",
    "0.0",
    "-1",
    "1",
    "",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "1000000000000",
    "99999999999999999999999999",
    "0x7f",
    "1_000",
    "1e",
    ".",
    "--1",
    "\"7\"",
    "[]",
    "[1, 2]",
    "{}",
    "true",
    "null",
];

/// Junk a mutation may insert at any byte.
pub const JUNK: &[&str] = &[
    "\n",
    "\r\n",
    ",",
    ",,",
    "=",
    "\"",
    "'",
    "'''",
    "[",
    "]",
    "{",
    "}",
    "#",
    "\\",
    "\u{feff}",
    "\0",
    "\u{1b}[31m",
    "é",
    "\u{10ffff}",
    " ",
    "\t",
    "[[change]]\n",
    "[[change]]\nat = 1.0\n",
    "[solver]\n",
    "[residual]\n",
    "[[vehicle.force]]\naxis = \"surge\"\nexpr = \"u\"\n",
    "(",
    ")",
    "^",
    "sqrt(",
    "--",
    "1e400",
    "nan",
    "t,x,y,psi,u,v,r,f1,f2,f3,f4\n",
    "0.1,0,0,0,0,0,0,0,0,0,0\n",
];

/// One edit of a seed.
#[derive(Clone, Debug)]
pub enum Edit {
    /// Deletes a line.
    DeleteLine(Index),
    /// Duplicates a line in place.
    DuplicateLine(Index),
    /// Swaps two lines.
    SwapLines(Index, Index),
    /// Flips one bit of a byte.
    FlipBit(Index, u8),
    /// Sets a byte.
    SetByte(Index, u8),
    /// Replaces the i-th number by a text of [`NUMBERS`].
    ReplaceNumber(Index, Index),
    /// Inserts a text of [`JUNK`] at a byte.
    Insert(Index, Index),
    /// Deletes a run of bytes.
    DeleteBytes(Index, u8),
    /// Cuts the file at a byte.
    Truncate(Index),
}

/// An edit, weighted towards the edits that keep a file mostly parseable.
pub fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        2 => any::<Index>().prop_map(Edit::DeleteLine),
        2 => any::<Index>().prop_map(Edit::DuplicateLine),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Edit::SwapLines(a, b)),
        2 => (any::<Index>(), 0u8..8).prop_map(|(a, b)| Edit::FlipBit(a, b)),
        1 => (any::<Index>(), any::<u8>()).prop_map(|(a, b)| Edit::SetByte(a, b)),
        5 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Edit::ReplaceNumber(a, b)),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Edit::Insert(a, b)),
        1 => (any::<Index>(), 1u8..32).prop_map(|(a, b)| Edit::DeleteBytes(a, b)),
        1 => any::<Index>().prop_map(Edit::Truncate),
    ]
}

/// One to `max` edits.
pub fn edits(max: usize) -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(edit(), 1..=max)
}

/// Byte ranges of the numbers in `text`: an optional sign, digits, a fraction
/// and an exponent, not inside a name (`f1`'s `1` is not a number).
pub fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let starts = text[i].is_ascii_digit()
            || (matches!(text[i], b'-' | b'+' | b'.') && text.get(i + 1).is_some_and(|c| c.is_ascii_digit()));
        let in_name = i > 0 && (text[i - 1].is_ascii_alphanumeric() || text[i - 1] == b'_');
        if starts && !in_name {
            let start = i;
            i += 1;
            while i < text.len()
                && (text[i].is_ascii_digit()
                    || matches!(text[i], b'.' | b'e' | b'E' | b'_')
                    || (matches!(text[i], b'-' | b'+') && matches!(text[i - 1], b'e' | b'E')))
            {
                i += 1;
            }
            out.push((start, i));
        } else {
            i += 1;
        }
    }
    out
}

fn line_ranges(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &b) in text.iter().enumerate() {
        if b == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < text.len() {
        out.push((start, text.len()));
    }
    out
}

/// Applies the edits to a copy of `seed`.
pub fn apply(seed: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut t = seed.to_vec();
    for e in edits {
        match e {
            Edit::DeleteLine(i) | Edit::DuplicateLine(i) => {
                let lines = line_ranges(&t);
                if lines.is_empty() {
                    continue;
                }
                let (a, b) = lines[i.index(lines.len())];
                if matches!(e, Edit::DeleteLine(_)) {
                    t.drain(a..b);
                } else {
                    let line = t[a..b].to_vec();
                    t.splice(b..b, line);
                }
            }
            Edit::SwapLines(i, j) => {
                let lines = line_ranges(&t);
                if lines.len() < 2 {
                    continue;
                }
                let (mut x, mut y) = (lines[i.index(lines.len())], lines[j.index(lines.len())]);
                if x.0 > y.0 {
                    std::mem::swap(&mut x, &mut y);
                }
                if x == y {
                    continue;
                }
                let mut out = t[..x.0].to_vec();
                out.extend_from_slice(&t[y.0..y.1]);
                out.extend_from_slice(&t[x.1..y.0]);
                out.extend_from_slice(&t[x.0..x.1]);
                out.extend_from_slice(&t[y.1..]);
                t = out;
            }
            Edit::FlipBit(i, bit) => {
                if !t.is_empty() {
                    let k = i.index(t.len());
                    t[k] ^= 1 << bit;
                }
            }
            Edit::SetByte(i, v) => {
                if !t.is_empty() {
                    let k = i.index(t.len());
                    t[k] = *v;
                }
            }
            Edit::ReplaceNumber(i, j) => {
                let nums = numbers(&t);
                if nums.is_empty() {
                    continue;
                }
                let (a, b) = nums[i.index(nums.len())];
                t.splice(a..b, NUMBERS[j.index(NUMBERS.len())].bytes());
            }
            Edit::Insert(i, j) => {
                let k = i.index(t.len() + 1);
                t.splice(k..k, JUNK[j.index(JUNK.len())].bytes());
            }
            Edit::DeleteBytes(i, n) => {
                if !t.is_empty() {
                    let k = i.index(t.len());
                    let end = (k + *n as usize).min(t.len());
                    t.drain(k..end);
                }
            }
            Edit::Truncate(i) => {
                let k = i.index(t.len() + 1);
                t.truncate(k);
            }
        }
    }
    t
}

/// A fixed-seed proptest configuration with `cases` cases (`PROPTEST_CASES`
/// overrides, for longer runs by hand), no regression files, bounded shrinking.
pub fn config(cases: u32) -> Config {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(cases);
    Config {
        cases,
        rng_seed: RngSeed::Fixed(15),
        failure_persistence: None,
        max_shrink_iters: 2000,
        ..Config::default()
    }
}

/// Aborts the process with a message if it is not dropped within `limit`: a
/// hung case fails the test run instead of hanging CI.
pub struct Watchdog(Arc<AtomicBool>);

impl Watchdog {
    /// Starts watching; `what` names the test in the message.
    pub fn new(what: &'static str, limit: Duration) -> Watchdog {
        let done = Arc::new(AtomicBool::new(false));
        let flag = done.clone();
        std::thread::spawn(move || {
            let start = std::time::Instant::now();
            while start.elapsed() < limit {
                if flag.load(Ordering::Relaxed) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            if !flag.load(Ordering::Relaxed) {
                eprintln!("{what}: still running after {limit:?}: a case hangs");
                std::process::abort();
            }
        });
        Watchdog(done)
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// Lines of a text (what a 1-based line number may be at most: one past the
/// last line, for an error at the end of the file).
pub fn line_count(text: &[u8]) -> usize {
    text.iter().filter(|&&b| b == b'\n').count() + 1
}
