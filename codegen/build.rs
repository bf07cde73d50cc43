//! Embeds what a stand-alone C ABI bundle needs from the workspace (see
//! `codegen::emit::bundle`): the runtime crate's manifest and sources, the
//! workspace manifest (to resolve the runtime's `workspace = true` keys) and the
//! lock file (so a bundle builds with the versions the workspace tested).
//!
//! The file list is read from the folder at build time, so a source added to
//! `runtime/src` reaches every bundle without editing a list here.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    // A folder's modification time changes when a file is added or removed, so a
    // new runtime module (runtime/src/qp/sparse.rs) reaches the bundle too.
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a readable folder entry").path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let root = manifest.parent().expect("codegen sits in the workspace").to_path_buf();
    let runtime = root.join("runtime");
    let mut files = Vec::new();
    sources(&runtime.join("src"), &mut files);
    let mut code = String::from("/// The runtime crate's sources: (path inside `runtime/`, contents), sorted.\n");
    code.push_str("pub const RUNTIME_SOURCES: &[(&str, &str)] = &[\n");
    for f in &files {
        let rel = f.strip_prefix(&runtime).expect("under runtime/").to_string_lossy().replace('\\', "/");
        writeln!(code, "    ({rel:?}, include_str!({:?})),", f.display().to_string()).expect("a String takes writes");
    }
    code.push_str("];\n");
    for (name, path) in [
        ("RUNTIME_MANIFEST", runtime.join("Cargo.toml")),
        ("WORKSPACE_MANIFEST", root.join("Cargo.toml")),
        ("WORKSPACE_LOCK", root.join("Cargo.lock")),
    ] {
        writeln!(code, "/// `{}` of the workspace codegen was built in.", path.strip_prefix(&root).unwrap().display())
            .expect("a String takes writes");
        writeln!(code, "pub const {name}: &str = include_str!({:?});", path.display().to_string())
            .expect("a String takes writes");
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("embedded_runtime.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    for p in [runtime.join("src"), runtime.join("Cargo.toml"), root.join("Cargo.toml"), root.join("Cargo.lock")] {
        println!("cargo:rerun-if-changed={}", p.display());
    }
}
