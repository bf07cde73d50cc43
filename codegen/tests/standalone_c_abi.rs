//! The C ABI of a spec built where there is no workspace (issue 23, item 6).
//!
//! Only the spec of a twin-propeller catamaran (`tests/data/catamaran.toml`, a
//! 3 x 2 thrust matrix) is copied into a fresh temporary folder outside this
//! workspace; `codegen SPEC --c-api --out DIR --build` must leave a bundle
//! there that builds with nothing but cargo, and the library it builds is
//! driven from Python through ctypes alone (`tests/data/drive_capi.py`: sizes,
//! period and codes asked of the library, never parsed from the header). What
//! the library reports is compared with the spec parsed here; the feedforward
//! on a straight line with the analytic equilibrium thrust.
//!
//! The build is the expensive part (the runtime and its dependencies, about
//! two minutes in release when the workspace's target folder already holds the
//! dependencies), so one build serves every check, in one test.

use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("codegen sits in the workspace").to_path_buf()
}

/// The workspace's target folder (this test's `CARGO_TARGET_TMPDIR` is `<target>/tmp`),
/// shared with the bundle's build so the runtime's dependencies compile once.
fn target() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).parent().expect("<target>/tmp").to_path_buf()
}

fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().expect("an array").iter().map(|x| x.as_f64().expect("a number")).collect()
}

#[test]
fn the_c_abi_of_a_twin_propeller_spec_builds_outside_the_workspace_and_runs_from_python() {
    let tmp = std::env::temp_dir().join(format!("asv-standalone-capi-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let tmp = tmp.canonicalize().unwrap();
    assert!(!tmp.starts_with(workspace().canonicalize().unwrap()), "{} is inside the workspace", tmp.display());
    let spec_src = std::fs::read_to_string(workspace().join("codegen/tests/data/catamaran.toml")).unwrap();
    std::fs::write(tmp.join("catamaran.toml"), &spec_src).unwrap();
    let spec = codegen::Spec::parse(&spec_src, "catamaran.toml").expect("the test spec is valid");
    assert_eq!(spec.nu(), 2, "the test is about a twin-propeller vessel");

    let codegen = env!("CARGO_BIN_EXE_codegen");
    let out = Command::new(codegen)
        .current_dir(&tmp)
        .args(["catamaran.toml", "--c-api", "--out", "cat", "--build", "--quiet"])
        .env("CARGO_TARGET_DIR", target())
        .output()
        .expect("codegen runs");
    assert!(
        out.status.success(),
        "codegen --c-api --build outside the workspace failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let bundle = tmp.join("cat");
    let library = bundle.join(format!("{}cat_capi{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX));
    assert!(library.is_file(), "no {}", library.display());
    let header = std::fs::read_to_string(bundle.join("cat.h")).expect("the header next to the library");
    assert!(header.contains("int cat_feedforward(") && header.contains("Safety"), "{header}");
    // The bundle points nowhere outside itself: every path dependency is relative and inside.
    for manifest in ["Cargo.toml", "capi/Cargo.toml", "model/Cargo.toml", "runtime/Cargo.toml"] {
        let text = std::fs::read_to_string(bundle.join(manifest)).unwrap();
        assert!(!text.contains(&*workspace().to_string_lossy()), "{manifest} names the workspace:\n{text}");
        assert!(!text.contains("workspace = true"), "{manifest} inherits from a workspace it does not have");
    }
    // A second generation changes nothing, and --check agrees.
    let check = Command::new(codegen)
        .current_dir(&tmp)
        .args(["catamaran.toml", "--c-api", "--out", "cat", "--check"])
        .output()
        .unwrap();
    assert!(check.status.success(), "--check: {}", String::from_utf8_lossy(&check.stderr));

    let script = workspace().join("codegen/tests/data/drive_capi.py");
    let py = Command::new("python3").arg(&script).arg(&library).arg("cat").output();
    let py = py.unwrap_or_else(|e| panic!("python3 does not run ({e}); the C ABI test drives the library from Python"));
    assert!(
        py.status.success(),
        "the Python driver failed:\n{}\n{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&py.stdout).expect("the driver prints JSON");

    // What the library says it is, against the spec.
    assert_eq!(report["nx"], 6);
    assert_eq!(report["nu"], 2);
    assert_eq!(report["horizon"], spec.horizon);
    assert_eq!(report["np"], spec.parameters.len());
    assert_eq!(report["weights_len"], 0);
    assert_eq!(report["dt"].as_f64(), Some(spec.dt));
    assert_eq!(numbers(&report["lower"]), spec.input_lower);
    assert_eq!(numbers(&report["upper"]), spec.input_upper);
    assert_eq!(numbers(&report["state_weights"]), spec.weight_state);
    assert_eq!(numbers(&report["input_weights"]), spec.weight_input);
    assert_eq!(numbers(&report["terminal_weights"]), spec.weight_terminal);

    // The equilibrium on a straight line at 0.4 m/s: no yaw moment, so equal
    // propeller thrusts whose sum is the hull's drag, d_u u + d_uu u |u|.
    let (speed, d, dq) = (0.4, spec.damping[0], spec.damping_quadratic[0]);
    let each = (d * speed + dq * speed * speed) / 2.0;
    for f in numbers(&report["feedforward_line"]) {
        assert!((f - each).abs() < 1e-9, "feedforward {f} N, the equilibrium is {each} N");
    }
    let err = report["feedforward_velocity_error"].as_f64().unwrap();
    assert!(err < 1e-9, "the model's step under the feedforward misses the reference velocities by {err}");
    // A turn with sway the propellers cannot make: the feedforward misses the
    // velocities (by more than a mm/s) and is least squares (the gradient of the
    // miss, from the model's own sensitivities, vanishes).
    let (stationarity, miss) = (report["turn_stationarity"].as_f64().unwrap(), report["turn_miss"].as_f64().unwrap());
    assert!(miss > 1e-3, "the turn is reachable after all: miss {miss}");
    assert!(
        stationarity < 1e-8,
        "the feedforward is not the least-squares thrust: |S' r| / (|S| |r|) = {stationarity:e}"
    );
    // The closed loop on the model (30 s from 0.3 m beside the line, turned
    // 0.1 rad towards it) is on the line at its speed: the twin propellers
    // steer the sway error away through the heading alone.
    let x = numbers(&report["loop_final_state"]);
    assert!(x[1].abs() < 0.05, "30 s later the vessel is {} m beside the line", x[1]);
    assert!((x[0] - speed * 30.0).abs() < 0.1 && (x[3] - speed).abs() < 0.02, "along the line: {x:?}");

    let comp = numbers(&report["compensation"]);
    assert_eq!(comp, vec![0.2, 0.1, 3.0], "delay, lag and lead = round((0.2 + 0.1) / 0.1)");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// Every `.rs` file under `dir`, relative to `base`, sorted.
fn rust_files(base: &Path, dir: &Path, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(base, &path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path.strip_prefix(base).unwrap().to_string_lossy().replace('\\', "/"));
        }
    }
    out.sort();
}

/// Cheap checks of what the bundle's runtime copy is made of, against the
/// workspace's files as they are on disk now (codegen embeds them when built).
#[test]
fn the_bundle_s_runtime_is_the_workspace_s_with_its_manifest_made_stand_alone() {
    let runtime = workspace().join("runtime");
    let mut on_disk = Vec::new();
    rust_files(&runtime, &runtime.join("src"), &mut on_disk);
    let files = codegen::emit::bundle::runtime_crate().unwrap();
    let copied: Vec<String> =
        files.iter().filter(|f| f.path != Path::new("Cargo.toml")).map(|f| f.path.display().to_string()).collect();
    assert_eq!(copied, on_disk, "the bundle's runtime sources are not runtime/src's");
    for f in files.iter().filter(|f| f.path != Path::new("Cargo.toml")) {
        let original = std::fs::read_to_string(runtime.join(&f.path)).unwrap();
        assert!(f.contents.ends_with(&original), "{} differs from the workspace's", f.path.display());
        assert!(f.contents.starts_with("// @generated by codegen"), "{}: no generated marker", f.path.display());
    }

    // The manifest: the runtime's own dependencies, each at the workspace's version.
    let manifest: toml::Table = files[0].contents.parse().unwrap();
    let original: toml::Table = std::fs::read_to_string(runtime.join("Cargo.toml")).unwrap().parse().unwrap();
    let ws: toml::Table = std::fs::read_to_string(workspace().join("Cargo.toml")).unwrap().parse().unwrap();
    let ws_deps = ws["workspace"]["dependencies"].as_table().unwrap();
    let deps = manifest["dependencies"].as_table().unwrap();
    let wanted = original["dependencies"].as_table().unwrap();
    assert_eq!(deps.keys().collect::<std::collections::BTreeSet<_>>(), wanted.keys().collect());
    for (name, dep) in wanted {
        let version = |v: &toml::Value| match v {
            toml::Value::String(s) => s.clone(),
            other => other["version"].as_str().unwrap().to_string(),
        };
        let expected = if dep.get("workspace").is_some() { version(&ws_deps[name]) } else { version(dep) };
        assert_eq!(version(&deps[name]), expected, "dependency {name}");
    }
    let package = manifest["package"].as_table().unwrap();
    assert_eq!(package["edition"].as_str(), ws["workspace"]["package"]["edition"].as_str());
    let text = &files[0].contents;
    assert!(!text.contains("workspace = true") && !text.contains(".workspace"), "{text}");
}
