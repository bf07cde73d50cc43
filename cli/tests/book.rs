//! The book (`docs/`) cannot rot:
//! - every tutorial's command blocks marked `tested` run, in the order of
//!   `SUMMARY.md`, in one fresh folder outside the repository (the book's
//!   `tutorials/data/` copied in as `data/`) with the built `asv` and
//!   `codegen` on the `PATH`, after each tutorial's `file=NAME` blocks are
//!   written there; a block's `creates=PATH` files must exist afterwards
//!   (`python` blocks run in `python/tests/test_book.py`, with the package);
//! - the command-line reference is the programs' own `--help`, generated
//!   (`ASV_BLESS=1` rewrites it) and compared;
//! - every relative link and `#anchor` in the book points at a page and a
//!   heading that exist, and every page is in `SUMMARY.md`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn book() -> PathBuf {
    root().join("docs/src")
}

/// One fenced block of a page: its info string's words and its text.
struct Block {
    line: usize,
    lang: String,
    attrs: Vec<String>,
    text: String,
}

impl Block {
    fn attr(&self, key: &str) -> Vec<&str> {
        self.attrs.iter().filter_map(|a| a.strip_prefix(key).and_then(|r| r.strip_prefix('='))).collect()
    }
    fn flag(&self, key: &str) -> bool {
        self.attrs.iter().any(|a| a == key)
    }
}

fn blocks(page: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut open: Option<Block> = None;
    for (i, line) in page.lines().enumerate() {
        let fence = line.trim_start().strip_prefix("```");
        match (&mut open, fence) {
            (None, Some(info)) => {
                let mut words = info.split([' ', ',']).filter(|w| !w.is_empty()).map(str::to_string);
                let lang = words.next().unwrap_or_default();
                open = Some(Block { line: i + 1, lang, attrs: words.collect(), text: String::new() });
            }
            (Some(_), Some(_)) => out.push(open.take().unwrap()),
            (Some(b), None) => {
                b.text.push_str(line);
                b.text.push('\n');
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "a code block is not closed");
    out
}

/// The markdown pages of the book, relative to `docs/src`.
fn pages() -> Vec<PathBuf> {
    fn walk(dir: &Path, base: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, base, out);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p.strip_prefix(base).unwrap().to_path_buf());
            }
        }
    }
    let mut out = Vec::new();
    walk(&book(), &book(), &mut out);
    out.sort();
    out
}

/// The folder of the built `asv` and `codegen` (the workspace's target).
fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_asv")).parent().unwrap().to_path_buf()
}

/// The tutorials and how-to pages in the order of `SUMMARY.md` (a later one
/// continues in the folder of the earlier ones).
fn tutorials() -> Vec<PathBuf> {
    let summary = std::fs::read_to_string(book().join("SUMMARY.md")).unwrap();
    links(&summary)
        .into_iter()
        .map(|(_, t)| PathBuf::from(t))
        .filter(|p| p.starts_with("tutorials") || p.starts_with("howto"))
        .collect()
}

#[test]
fn the_tutorials_run_as_written() {
    let codegen = bin_dir().join(format!("codegen{}", std::env::consts::EXE_SUFFIX));
    assert!(codegen.exists(), "{} is not built (cargo build --release -p codegen)", codegen.display());
    let target = bin_dir().parent().unwrap().to_path_buf();
    let path = format!("{}:{}", bin_dir().display(), std::env::var("PATH").unwrap_or_default());
    // One folder of the reader's own, outside the repository, with the book's
    // sample data copied in as the tutorials say.
    let dir = std::env::temp_dir().join(format!("asv-book-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("data")).unwrap();
    for e in std::fs::read_dir(book().join("tutorials/data")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dir.join("data").join(p.file_name().unwrap())).unwrap();
    }
    let mut ran = 0;
    for page in tutorials() {
        let all = blocks(&std::fs::read_to_string(book().join(&page)).unwrap());
        for b in &all {
            if let Some(name) = b.attr("file").first() {
                let file = dir.join(name);
                std::fs::create_dir_all(file.parent().unwrap()).unwrap();
                std::fs::write(file, &b.text).unwrap();
            }
        }
        // The tested Python blocks run in the package's tests (python/tests/test_book.py).
        for b in all.iter().filter(|b| b.flag("tested") && b.lang != "python") {
            assert_eq!(b.lang, "sh", "{}:{}: only sh and python blocks run", page.display(), b.line);
            let out = Command::new("bash")
                .args(["-euo", "pipefail", "-c", &b.text])
                .current_dir(&dir)
                .env("PATH", &path)
                // The test's own solver cache, building in the workspace's target folder
                // (whose compiled dependencies it reuses), as the other CLI tests do.
                .env("ASV_CACHE_DIR", Path::new(env!("CARGO_TARGET_TMPDIR")).join("asv-cache"))
                .env("ASV_CACHE_TARGET_DIR", &target)
                // Cargo builds in the tutorials (a bundle, a crate of the reader's) too.
                .env("CARGO_TARGET_DIR", &target)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}:{}: the block failed:\n{}\n{}{}",
                page.display(),
                b.line,
                b.text,
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            for f in b.attr("creates") {
                assert!(dir.join(f).exists(), "{}:{}: {f} was not written", page.display(), b.line);
            }
            ran += 1;
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    assert!(ran >= 18, "only {ran} tested blocks ran");
}

/// The command-line reference as the programs print it.
fn cli_reference() -> String {
    let help = |bin: &Path, args: &[&str]| {
        let out = Command::new(bin).args(args).arg("--help").output().unwrap();
        assert!(out.status.success(), "{} {args:?} --help", bin.display());
        String::from_utf8(out.stdout).unwrap().trim_end().to_string()
    };
    let asv = PathBuf::from(env!("CARGO_BIN_EXE_asv"));
    let mut s = String::from(
        "# The command line\n\n<!-- Generated from the programs' --help by cli/tests/book.rs; \
         do not edit: run `ASV_BLESS=1 cargo test --release -p asv-cli --test book`. -->\n\n\
         Two programs: `codegen`, which writes the solver crate of a spec, and `asv`, which runs \
         everything else. Each command's help is `--help`; this page is that text.\n",
    );
    s.push_str(&format!("\n## `codegen`\n\n```text\n{}\n```\n", help(&bin_dir().join("codegen"), &[])));
    let top = help(&asv, &[]);
    s.push_str(&format!("\n## `asv`\n\n```text\n{top}\n```\n"));
    let commands: Vec<&str> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.len() >= 8, "{commands:?}");
    for c in commands {
        s.push_str(&format!("\n## `asv {c}`\n\n```text\n{}\n```\n", help(&asv, &[c])));
    }
    s
}

#[test]
fn the_cli_reference_is_the_programs_help() {
    let file = book().join("reference/cli.md");
    let want = cli_reference();
    if std::env::var_os("ASV_BLESS").is_some() {
        std::fs::write(&file, &want).unwrap();
    }
    let have = std::fs::read_to_string(&file).unwrap_or_default();
    assert!(have == want, "{} is stale: run `ASV_BLESS=1 cargo test --release -p asv-cli --test book`", file.display());
}

/// mdBook's anchor of a heading: lower case, spaces to `-`, other punctuation dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a page's headings (outside code blocks).
fn anchors(page: &str) -> BTreeSet<String> {
    let mut fenced = false;
    let mut out = BTreeSet::new();
    for line in page.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced && line.starts_with('#') {
            out.insert(slug(line.trim_start_matches('#')));
        }
    }
    out
}

/// The targets of the inline links `[text](target)` and images of a page, outside code.
fn links(page: &str) -> Vec<(usize, String)> {
    let mut fenced = false;
    let mut out = Vec::new();
    for (i, line) in page.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            out.push((i + 1, after[..end].to_string()));
            rest = &after[end..];
        }
    }
    out
}

#[test]
fn the_books_links_resolve_and_every_page_is_listed() {
    let summary = std::fs::read_to_string(book().join("SUMMARY.md")).unwrap();
    let listed: BTreeSet<String> = links(&summary).into_iter().map(|(_, t)| t).collect();
    let mut problems = Vec::new();
    for page in pages() {
        let name = page.to_string_lossy().to_string();
        if name != "SUMMARY.md" && !listed.contains(&name) {
            problems.push(format!("{name}: not in SUMMARY.md"));
        }
        let text = std::fs::read_to_string(book().join(&page)).unwrap();
        for (line, target) in links(&text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (file, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let dest =
                if file.is_empty() { book().join(&page) } else { book().join(&page).parent().unwrap().join(file) };
            if !dest.exists() {
                problems.push(format!("{name}:{line}: {target}: no such file"));
                continue;
            }
            if !anchor.is_empty() && !anchors(&std::fs::read_to_string(&dest).unwrap()).contains(anchor) {
                problems.push(format!("{name}:{line}: {target}: no heading with that anchor"));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The checker itself, on a page with a known good and bad link each.
#[test]
fn the_link_checker_finds_links_and_anchors() {
    let page =
        "# A title\n\n## Step 1: do it\n\nSee [here](#step-1-do-it) and ![x](img/a.png).\n```sh\n[not](a link)\n```\n";
    assert_eq!(links(page), vec![(5, "#step-1-do-it".to_string()), (5, "img/a.png".to_string())]);
    assert!(anchors(page).contains("step-1-do-it") && anchors(page).contains("a-title"));
    let b = blocks("```toml file=a.toml\nx = 1\n```\n```sh tested creates=out/p.png\nasv track\n```\n");
    assert_eq!(
        (b[0].attr("file"), b[1].flag("tested"), b[1].attr("creates")),
        (vec!["a.toml"], true, vec!["out/p.png"])
    );
}

/// One row of a key table of `reference/scenario.md`: the table it documents
/// (`vessel.actuators`; `[[change]]` is `change`), its key and its default cell.
struct KeyRow {
    line: usize,
    table: String,
    key: String,
    default: String,
}

/// The key tables of the scenario page: the rows under each heading that names a
/// table (`` ## `[vessel.actuators]` ``), outside code blocks.
fn key_rows(page: &str) -> Vec<KeyRow> {
    let (mut fenced, mut table, mut out) = (false, None::<String>, Vec::new());
    for (i, line) in page.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if fenced {
        } else if line.starts_with('#') {
            // The heading's first code span, when it is `[name]` or `[[name]]`.
            let span = line.split('`').nth(1).unwrap_or("");
            table = (span.starts_with('[') && span.ends_with(']')).then(|| span.trim_matches(['[', ']']).to_string());
        } else if let (Some(t), Some(rest)) = (&table, line.strip_prefix("| `")) {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let key = rest.split('`').next().unwrap().to_string();
            out.push(KeyRow { line: i + 1, table: t.clone(), key, default: cells[3].to_string() });
        }
    }
    out
}

/// The table at a dotted path of a TOML document (an array of tables: its first).
fn table_at<'a>(doc: &'a mut toml::Table, path: &str) -> Option<&'a mut toml::Table> {
    let mut t = doc;
    for part in path.split('.') {
        t = match t.get_mut(part)? {
            toml::Value::Table(next) => next,
            toml::Value::Array(a) => a.first_mut()?.as_table_mut()?,
            _ => return None,
        };
    }
    Some(t)
}

/// The keys of `t` (under `prefix`) that no row documents.
fn undocumented(t: &toml::Table, prefix: &str, documented: &BTreeSet<String>, out: &mut Vec<String>) {
    for (k, v) in t {
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        if documented.contains(&path) {
            continue;
        }
        match v {
            toml::Value::Table(sub) => undocumented(sub, &path, documented, out),
            toml::Value::Array(a) if !a.is_empty() && a.iter().all(toml::Value::is_table) => {
                for sub in a {
                    undocumented(sub.as_table().unwrap(), &path, documented, out);
                }
            }
            _ => out.push(path),
        }
    }
}

/// The scenario reference is the parser's: its example files parse and run in
/// the simulator; every key its tables name is in an example (which the
/// parser, refusing unknown keys, accepts) and every key of the examples is in
/// a table; and each default written as a TOML value is the parser's default:
/// the example with the key set to it parses to the example without the key.
#[test]
fn the_scenario_reference_is_the_parser() {
    use sim::scenario::{Scenario, Simulator};
    let page = std::fs::read_to_string(book().join("reference/scenario.md")).unwrap();
    let rows = key_rows(&page);
    assert!(rows.len() >= 85, "only {} key rows found", rows.len());
    let mut examples: Vec<(String, toml::Table)> = Vec::new();
    for b in blocks(&page).iter().filter(|b| b.lang == "toml") {
        let files = b.attr("file");
        let name = *files.first().unwrap_or_else(|| panic!("scenario.md:{}: a toml block without file=", b.line));
        let s = Scenario::parse(&b.text, name).unwrap_or_else(|e| panic!("scenario.md:{}: {e}", b.line));
        // It runs: the vessel is valid for the simulator too.
        let mut world = Simulator::new(&s, Simulator::start(&s, [0.0; 6]));
        for _ in 0..100 {
            world.step(&vec![1.0; s.vessel.nu()]);
        }
        assert!(world.state().iter().all(|x| x.is_finite()), "{name}: {:?}", world.state());
        examples.push((name.to_string(), b.text.parse::<toml::Table>().unwrap()));
    }
    assert!(examples.iter().any(|(n, _)| n == "example-scenario.toml"), "no complete example");
    let documented: BTreeSet<String> = rows.iter().map(|r| format!("{}.{}", r.table, r.key)).collect();
    let mut problems = Vec::new();
    for (name, doc) in &examples {
        let mut extra = Vec::new();
        undocumented(doc, "", &documented, &mut extra);
        problems.extend(extra.into_iter().map(|k| format!("{name}: `{k}` is in no table")));
    }
    let mut checked = 0;
    for r in &rows {
        let holder = examples.iter().find(|(_, d)| {
            let mut d = d.clone();
            table_at(&mut d, &r.table).is_some_and(|t| t.contains_key(&r.key))
        });
        let Some((name, doc)) = holder else {
            problems.push(format!("scenario.md:{}: `{}.{}` is in no example", r.line, r.table, r.key));
            continue;
        };
        // A default of one code span is a TOML value, or the name of another key of the table.
        let Some(value) = r.default.strip_prefix('`').and_then(|d| d.strip_suffix('`')).filter(|d| !d.contains('`'))
        else {
            continue;
        };
        if rows.iter().any(|o| o.table == r.table && o.key == value) {
            continue;
        }
        let Ok(literal) = format!("v = {value}").parse::<toml::Table>() else {
            problems.push(format!("scenario.md:{}: default `{value}` is not a TOML value", r.line));
            continue;
        };
        let (mut with, mut without) = (doc.clone(), doc.clone());
        table_at(&mut with, &r.table).unwrap().insert(r.key.clone(), literal["v"].clone());
        table_at(&mut without, &r.table).unwrap().remove(&r.key);
        let parse = |d: &toml::Table| Scenario::parse(&toml::to_string(d).unwrap(), name);
        match (parse(&with), parse(&without)) {
            (Ok(a), Ok(b)) if a == b => checked += 1,
            (a, b) => problems.push(format!(
                "scenario.md:{}: `{}.{}` = {value} is not the default ({:?} vs {:?})",
                r.line,
                r.table,
                r.key,
                a.map(|_| "parses").map_err(|e| e.to_string()),
                b.map(|_| "parses").map_err(|e| e.to_string())
            )),
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(checked >= 69, "only {checked} defaults checked");
    // "Integers are accepted where numbers are expected."
    let s =
        Scenario::parse("[simulation]\nduration = 180\n[vessel.actuators]\nlag = [0, 0, 1, 0]\n", "i.toml").unwrap();
    assert_eq!((s.simulation.duration, s.vessel.actuators.lag.get(2)), (180.0, 1.0));
}
