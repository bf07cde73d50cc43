//! The solver cache of the workspace tests: in this profile's temporary folder,
//! building in the workspace's own target folder, so the runtime's dependencies
//! compiled for the workspace are reused and an entry builds in seconds.

use std::path::PathBuf;

/// The workspace's target folder (the test runs from `<target>/<profile>/deps`).
pub fn cache_target() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.ancestors().nth(3).expect("the test runs from <target>/<profile>/deps").to_path_buf()
}

/// The tests' cache.
pub fn test_cache() -> solver_cache::Cache {
    solver_cache::Cache::at(PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("asv-cache")).with_target(cache_target())
}

/// The opened library of `spec`'s generated solver, built on first use.
pub fn library(spec: &codegen::Spec) -> solver_cache::Library {
    let built = test_cache().build(spec, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    solver_cache::Library::open(&built).unwrap()
}
