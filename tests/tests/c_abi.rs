//! The C ABI of a generated solver (`generated/asv_capi`, `include/asv.h`).
//!
//! - `examples/c/closed_loop.c` is compiled with the system C compiler against
//!   `libasv_capi`, run, and its commands compared with the same closed loop
//!   taken through `runtime::Mpc` in Rust (the path `asv` itself runs).
//! - Every refusal the header documents is checked through the library's own
//!   functions: null pointers, NaN data, wrong weight counts, missing files.

use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::models::Paper;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace").to_path_buf()
}

/// The folder cargo puts this profile's libraries in (this test runs from its `deps/`).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).expect("the test runs from <target>/<profile>/deps").to_path_buf()
}

/// Builds `libasv_capi` (a no-op when the workspace build already did) and the
/// C example against it; returns the example's path.
fn build_c_example() -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(cargo);
    build.current_dir(root()).args(["build", "-q", "-p", "asv_capi"]);
    let profile = profile_dir();
    if profile.file_name().is_some_and(|n| n == "release") {
        build.arg("--release");
    }
    let out = build.output().expect("cargo runs");
    assert!(out.status.success(), "building asv_capi failed:\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(profile.join("libasv_capi.so").is_file(), "no libasv_capi.so in {}", profile.display());

    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let exe = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("closed_loop_c");
    let out = Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"])
        .arg(root().join("examples/c/closed_loop.c"))
        .arg("-I")
        .arg(root().join("generated/asv_capi/include"))
        .arg("-L")
        .arg(&profile)
        .arg("-lasv_capi")
        .arg(format!("-Wl,-rpath,{}", profile.display()))
        .arg("-lm")
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("the system C compiler `{cc}` does not run ({e}); set CC"));
    assert!(out.status.success(), "{cc} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    exe
}

/// The example's loop in Rust: the same reference, start, plant and weights.
fn rust_closed_loop(weights: &Path, steps: usize) -> Vec<[f64; 4]> {
    use runtime::Model;
    let (nx, n) = (Paper::NX, Paper::N);
    let settings = runtime::Settings::for_model::<Paper>();
    let mut mpc = runtime::Mpc::<Paper>::new(settings).unwrap();
    mpc.rti_mut().load_weights(weights).unwrap();
    let mut x = [0.0, 0.5, 0.3, 0.0, 0.0, 0.0];
    mpc.initialize(&x).unwrap();
    let (mut x_ref, u_ref) = (vec![0.0; (n + 1) * nx], vec![0.0; n * Paper::NU]);
    let mut commands = Vec::new();
    for k in 0..steps {
        let t = k as f64 * Paper::DT;
        for i in 0..=n {
            let r = &mut x_ref[i * nx..(i + 1) * nx];
            r.copy_from_slice(&[0.3 * (t + i as f64 * Paper::DT), 0.0, 0.0, 0.3, 0.0, 0.0]);
        }
        mpc.step(&x_ref, &u_ref, &x).unwrap();
        let u: [f64; 4] = mpc.input().try_into().unwrap();
        commands.push(u);
        let mut next = [0.0; 6];
        mpc.rti().model().rk4_step(&x, &u, &mut next).unwrap();
        mpc.applied(&x, &u).unwrap();
        x = next;
    }
    commands
}

#[test]
fn the_c_example_closes_the_loop_with_the_rust_path_s_commands() {
    let exe = build_c_example();
    let weights = root().join("weights/paper.safetensors");
    let steps = 150;
    let out = Command::new(&exe).arg(&weights).arg(steps.to_string()).output().unwrap();
    assert!(out.status.success(), "the C example failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let c: Vec<[f64; 4]> = text
        .lines()
        .map(|l| {
            let cols: Vec<f64> = l.split(',').map(|c| c.parse().unwrap()).collect();
            assert_eq!(cols[5], 0.0, "a C step did not solve: {l}");
            [cols[1], cols[2], cols[3], cols[4]]
        })
        .collect();
    assert_eq!(c.len(), steps);
    let rust = rust_closed_loop(&weights, steps);
    let worst = c.iter().zip(&rust).flat_map(|(a, b)| (0..4).map(move |i| (a[i] - b[i]).abs())).fold(0.0, f64::max);
    // %.17g round-trips a double, and both paths run the same code: equal to the last bit
    // up to rounding in printing, which 1e-12 N covers with room.
    assert!(worst <= 1e-12, "C and Rust commands differ by up to {worst:e} N");
    // The loop does something: the vessel turns towards the line and the thrusters work.
    let effort: f64 = c.iter().map(|u| u.iter().map(|v| v.abs()).sum::<f64>()).sum();
    assert!(effort > 1.0, "the commands are (almost) zero: {effort}");
}

#[test]
fn the_c_abi_refuses_bad_calls_with_the_documented_statuses() {
    use asv_capi::*;
    unsafe {
        assert_eq!(asv_abi_version(), asv_capi::ABI_VERSION);
        assert_eq!(asv_spec_hash(), asv::SPEC_HASH);
        assert!(asv_new(7).is_null(), "an unknown QP choice is refused");
        let s = asv_new(0);
        assert!(!s.is_null());
        let x0 = [0.0; 6];
        assert_eq!(asv_initialize(s, std::ptr::null()), -1);
        assert_eq!(asv_initialize(std::ptr::null_mut(), x0.as_ptr()), -1);
        let nan = [0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(asv_initialize(s, nan.as_ptr()), -2);
        assert!(CStr::from_ptr(asv_last_error(s)).to_str().unwrap().contains("x0"));
        assert_eq!(asv_initialize(s, x0.as_ptr()), 0);

        // Weights: wrong count, non-finite, a missing file.
        let w = vec![0.1; asv::RESIDUAL_WEIGHTS];
        assert_eq!(asv_set_weights(s, w.as_ptr(), w.len() - 1), -3);
        let mut bad = w.clone();
        bad[17] = f64::INFINITY;
        assert_eq!(asv_set_weights(s, bad.as_ptr(), bad.len()), -2);
        let missing = CString::new("/nonexistent/weights.safetensors").unwrap();
        assert_eq!(asv_load_weights(s, missing.as_ptr()), -4);
        assert!(CStr::from_ptr(asv_last_error(s)).to_str().unwrap().contains("/nonexistent/weights.safetensors"));
        // A set whose first-layer columns for the newest u, v, r (which asv.toml's
        // [residual] newest masks) are not zero does not fit the structure.
        assert_eq!(asv_set_weights(s, w.as_ptr(), w.len()), -3);
        assert!(CStr::from_ptr(asv_last_error(s)).to_str().unwrap().contains("`u`"));
        let mut w = w;
        for row in w[..asv::RESIDUAL_HIDDEN[0] * asv::RESIDUAL_INPUTS].chunks_exact_mut(asv::RESIDUAL_INPUTS) {
            row[..3].fill(0.0);
        }
        assert_eq!(asv_set_weights(s, w.as_ptr(), w.len()), 0);

        // A step with a NaN state: the fallback command, within the bounds, and its status.
        let (x_ref, u_ref) = (vec![0.0; 41 * 6], vec![0.0; 40 * 4]);
        let mut u = [f64::NAN; 4];
        assert_eq!(asv_step(s, x_ref.as_ptr(), u_ref.as_ptr(), x0.as_ptr(), u.as_mut_ptr()), 0);
        assert_eq!(asv_step(s, x_ref.as_ptr(), u_ref.as_ptr(), nan.as_ptr(), u.as_mut_ptr()), 4);
        assert!(u.iter().all(|v| v.is_finite() && v.abs() <= 6.0), "{u:?}");
        assert_eq!(asv_step(s, x_ref.as_ptr(), u_ref.as_ptr(), x0.as_ptr(), std::ptr::null_mut()), -1);
        let mut bad_ref = x_ref.clone();
        bad_ref[100] = f64::NAN;
        // A reference with a NaN is a data fault: refused (status 5, ABI 3), and the step runs on the previous one.
        assert_eq!(asv_step(s, bad_ref.as_ptr(), u_ref.as_ptr(), x0.as_ptr(), u.as_mut_ptr()), 5);
        assert!(CStr::from_ptr(asv_last_error(s)).to_str().unwrap().contains("x_ref[100]"));
        assert!(u.iter().all(|v| v.is_finite() && v.abs() <= 6.0), "{u:?}");
        assert_eq!(asv_applied(s, nan.as_ptr(), u.as_ptr()), -2);
        let (mut steps, mut fallbacks) = (0u64, 0u64);
        assert_eq!(asv_counters(s, &mut steps, &mut fallbacks), 0);
        assert_eq!((steps, fallbacks), (3, 1));

        // The model step is the generated RK4 with the weights in use and the last step's window.
        let mut next = [0.0; 6];
        let f = [1.0, 0.5, -0.3, 0.2];
        assert_eq!(asv_model_step(s, x0.as_ptr(), f.as_ptr(), next.as_mut_ptr()), 0);
        let mut h = vec![0.0; asv::RESIDUAL_FEATURES * asv::RESIDUAL_HISTORY];
        assert_eq!(asv_history(s, h.as_mut_ptr()), 0);
        let mut weights = Box::new(asv::ResidualWeights::ZERO);
        weights.copy_from_flat(&w).unwrap();
        let mut history = [[0.0; asv::RESIDUAL_FEATURES]; asv::RESIDUAL_HISTORY];
        for (row, chunk) in history.iter_mut().zip(h.chunks(asv::RESIDUAL_FEATURES)) {
            row.copy_from_slice(chunk);
        }
        let mut expected = [0.0; 6];
        asv::rk4_step(&x0, &f, &asv::PARAM_DEFAULTS, &weights, &history, &mut expected);
        assert_eq!(next, expected);
        asv_free(s);
        asv_free(std::ptr::null_mut());
    }
}
