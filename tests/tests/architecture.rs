//! The workspace's dependency edges, from `cargo metadata`: each crate may use
//! only the workspace crates listed here (normal dependencies; tests may use
//! more). A new edge fails this test until it is added here on purpose, and the
//! rules that matter are checked by name: the runtime and the generated crates
//! depend on no other crate of ours, the simulator (the truth) on nothing of the
//! controller side, and nothing on the CLI.

use std::collections::{BTreeMap, BTreeSet};

fn allowed() -> BTreeMap<&'static str, &'static [&'static str]> {
    BTreeMap::from([
        ("runtime", &[][..]),
        ("asv", &[][..]),
        ("asv_nominal", &[][..]),
        ("asv_coupled", &[][..]),
        ("asv_rate", &[][..]),
        ("asv_capi", &["asv", "runtime"][..]),
        ("codegen", &[][..]),
        ("sim", &[][..]),
        ("plots", &[][..]),
        ("generic", &["codegen", "runtime"][..]),
        ("diagnose", &["codegen", "sim"][..]),
        ("learn", &["codegen", "generic", "runtime", "sim"][..]),
        ("solver_cache", &["codegen"][..]),
        ("closed_loop", &["codegen", "generic", "learn", "runtime", "sim", "solver_cache"][..]),
        ("log_import", &["sim"][..]),
        // The choice among compiled-in, cached and generic solvers, shared by the CLI and the Python package.
        ("solvers", &["asv", "asv_coupled", "asv_nominal", "closed_loop", "codegen", "runtime", "solver_cache"][..]),
        // The Python package: the library functions the CLI calls, nothing of its own.
        (
            "asv-nmpc-python",
            &["closed_loop", "codegen", "diagnose", "learn", "runtime", "sim", "solver_cache", "solvers"][..],
        ),
        (
            "asv-cli",
            &[
                "asv",
                "asv_coupled",
                "asv_nominal",
                "closed_loop",
                "codegen",
                "diagnose",
                "generic",
                "learn",
                "log_import",
                "plots",
                "runtime",
                "sim",
                "solver_cache",
                "solvers",
            ][..],
        ),
        ("asv-tests", &[][..]),
    ])
}

#[test]
fn crates_depend_only_on_what_their_job_allows() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::process::Command::new(cargo)
        .current_dir(&root)
        .args(["metadata", "--no-deps", "--format-version", "1", "--offline"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let packages = meta["packages"].as_array().unwrap();
    let ours: BTreeSet<String> = packages.iter().map(|p| p["name"].as_str().unwrap().to_string()).collect();
    let allowed = allowed();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for p in packages {
        let name = p["name"].as_str().unwrap().to_string();
        let deps = p["dependencies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| d["kind"].is_null())
            .map(|d| d["name"].as_str().unwrap().to_string())
            .filter(|d| ours.contains(d))
            .collect();
        edges.insert(name, deps);
    }
    for (name, deps) in &edges {
        let ok = allowed.get(name.as_str()).unwrap_or_else(|| panic!("{name} is new: add its allowed edges here"));
        let extra: Vec<&String> = deps.iter().filter(|d| !ok.contains(&d.as_str())).collect();
        assert!(extra.is_empty(), "{name} depends on {extra:?}, outside its allowed {ok:?}");
    }
    // The rules the book states (docs/src/explanation/architecture.md), by name.
    for quiet in ["runtime", "asv", "asv_nominal", "asv_coupled", "asv_rate", "sim"] {
        assert!(edges[quiet].is_empty(), "{quiet} must depend on no crate of ours: {:?}", edges[quiet]);
    }
    for (name, deps) in &edges {
        assert!(!deps.contains("asv-cli"), "{name} depends on the CLI");
        assert!(!deps.contains("asv-nmpc-python"), "{name} depends on the Python package");
    }
}
