//! The solver cache: any spec's generated solver, built into a shared library
//! and loaded (`solver_cache`, `closed_loop::Loaded`).
//!
//! - A compiled-in spec taken through the cache closes the paper's loop with
//!   the compiled-in crate's very commands (a second build of the same code).
//! - A spec that is compiled in nowhere closes the loop as the generic solver
//!   (an independent implementation) does.
//! - A second build reuses the library; no toolchain and a failing build give
//!   errors that say so, with the build log kept.
//!
//! The cache sits in this profile's temporary folder and builds in the
//! workspace's own target folder, so the runtime's dependencies compiled for
//! the workspace are reused.

use closed_loop::{Controller, Generated, GenericController, Learning, Loaded, PredictionModel, RunOptions};
use std::path::{Path, PathBuf};

runtime::generated_model!(Paper = asv, residual);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace").to_path_buf()
}

mod cache;
use cache::{cache_target, library, test_cache as cache};

fn spec_from(src: &str, name: &str) -> codegen::Spec {
    codegen::Spec::parse(src, name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn scenario(seconds: f64) -> sim::scenario::Scenario {
    let mut s = sim::scenario::Scenario::paper();
    s.simulation.duration = seconds;
    s
}

#[test]
fn a_compiled_in_spec_through_the_cache_gives_the_compiled_in_commands() {
    let src = std::fs::read_to_string(root().join("asv.toml")).unwrap();
    let spec = spec_from(&src, "asv.toml");
    let weights = runtime::WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap();
    let lib = library(&spec);

    let mut loaded = Loaded::new(&lib, &spec, solver_cache::Qp::Spec, "cached".into()).unwrap();
    loaded.set_weights(&weights, "paper").unwrap();
    let settings = runtime::Settings::for_model::<Paper>();
    let mut compiled = Generated::<Paper>::new(settings, "compiled in".into()).unwrap();
    compiled.set_weights(&weights, "paper").unwrap();

    let sc = scenario(40.0);
    // The windows the steps used, as instance dumps record them.
    let run = |c: &mut dyn Controller| {
        let mut windows = Vec::new();
        let mut hook = |_: usize, _: &[f64], _: &[f64], _: &[f64], c: &dyn Controller| {
            windows.push(c.history().unwrap().to_vec());
            Ok(())
        };
        let r = closed_loop::run(&spec, &sc, c, RunOptions { on_step: Some(&mut hook), ..Default::default() });
        (r.unwrap(), windows)
    };
    let (a, windows_a) = run(&mut loaded);
    let (b, windows_b) = run(&mut compiled);
    let worst = a.commands.iter().zip(&b.commands).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert_eq!(a.command_rows().len(), 400);
    assert!(worst <= 1e-12, "cached and compiled-in commands differ by up to {worst:e} N");
    assert_eq!(a.metrics.mean_distance_error, b.metrics.mean_distance_error);
    assert_eq!(windows_a, windows_b, "the windows the steps used differ");

    // Through the C ABI, a flat set that does not fit `[residual] newest` is
    // refused with the feature named, as `Rti::set_weights` refuses it.
    let mut solver = lib.solver(solver_cache::Qp::Spec).unwrap();
    let mut bad = weights.flat();
    solver.set_weights(&bad).unwrap();
    let masked = (0..asv::RESIDUAL_FEATURES).find(|c| !asv::RESIDUAL_NEWEST_COLUMNS.contains(c)).unwrap();
    bad[5 * asv::RESIDUAL_INPUTS + masked] = 0.125;
    match solver.set_weights(&bad) {
        Err(solver_cache::CallError::Refused { reason, .. }) => {
            assert!(reason.contains(&format!("`{}`", asv::RESIDUAL_FEATURE_NAMES[masked])), "{reason}")
        }
        other => panic!("the C ABI took a set with a masked column: {other:?}"),
    }
}

/// The C ABI's QP codes select Clarabel's form: the dense and the sparse QP
/// give the active set's command (a second and third solver of one problem).
#[test]
fn the_c_abi_selects_clarabels_form() {
    let src = std::fs::read_to_string(root().join("asv.toml")).unwrap();
    let spec = spec_from(&src, "asv.toml");
    let lib = library(&spec);
    let s = lib.sizes();
    let x0 = [0.1, -0.2, 0.05, 0.4, 0.02, -0.01];
    let x_ref: Vec<f64> = (0..=s.n).flat_map(|k| [0.06 * k as f64, 0.0, 0.0, 0.6, 0.0, 0.0]).collect();
    let u_ref = vec![1.0; s.n * s.nu];
    let command = |qp| {
        let mut solver = lib.solver(qp).unwrap();
        solver.initialize(&x0).unwrap();
        let mut u = vec![0.0; s.nu];
        for _ in 0..3 {
            assert_eq!(solver.step(&x_ref, &u_ref, &x0, &mut u).unwrap(), 0, "{qp:?}");
        }
        u
    };
    let active = command(solver_cache::Qp::ActiveSet);
    for qp in [solver_cache::Qp::ClarabelDense, solver_cache::Qp::ClarabelSparse] {
        let u = command(qp);
        let worst = u.iter().zip(&active).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-6, "{qp:?}: {u:?} against the active set's {active:?}");
    }
}

#[test]
fn a_spec_compiled_in_nowhere_closes_the_loop_as_the_generic_solver() {
    // The nominal spec with another horizon and hull: no crate of this
    // workspace is generated from it.
    let src = std::fs::read_to_string(root().join("specs/nominal.toml")).unwrap();
    let src =
        src.replace("horizon = 40", "horizon = 25").replace("mass = [18.0, 36.0, 2.25]", "mass = [21.0, 33.0, 2.6]");
    let spec = spec_from(&src, "nominal_edited.toml");
    assert!(
        ![asv::SPEC_HASH, asv_nominal::SPEC_HASH, asv_coupled::SPEC_HASH].contains(&spec.semantic_hash),
        "the edit must make a new spec"
    );
    assert_eq!(spec.horizon, 25);
    assert_eq!(spec.mass[0][0], 21.0);
    let lib = library(&spec);
    // Clarabel in both, so that the two solve the same QP the same way.
    let mut loaded = Loaded::new(&lib, &spec, solver_cache::Qp::Clarabel, "cached".into()).unwrap();
    let mut generic = GenericController::new(&spec).unwrap();
    let sc = scenario(6.0);
    let a = closed_loop::run(&spec, &sc, &mut loaded, RunOptions::default()).unwrap();
    let b = closed_loop::run(&spec, &sc, &mut generic, RunOptions::default()).unwrap();
    let worst = a.commands.iter().zip(&b.commands).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-5, "loaded and generic commands differ by up to {worst:e} N");
    let effort: f64 = a.commands.iter().map(|v| v.abs()).sum();
    assert!(effort > 1.0, "the loop did nothing: {effort}");
}

#[test]
fn a_second_build_reuses_and_failures_say_why() {
    let src = std::fs::read_to_string(root().join("specs/nominal.toml")).unwrap();
    let spec = spec_from(&src.replace("horizon = 40", "horizon = 33"), "nominal_33.toml");
    let first = cache().build(&spec, |_| {}).unwrap();
    let mut started = false;
    let again = cache().build(&spec, |_| started = true).unwrap();
    assert!(again.build_time.is_none() && !started, "an up-to-date entry is rebuilt");
    assert_eq!(first.library, again.library);

    // No toolchain: a spec not built yet, and a cargo that does not exist.
    let fresh = spec_from(&src.replace("horizon = 40", "horizon = 34"), "nominal_34.toml");
    let e = cache().with_cargo("/nonexistent/cargo").build(&fresh, |_| {}).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, solver_cache::CacheError::NoToolchain { .. }), "{text}");
    assert!(text.contains("/nonexistent/cargo") && text.contains("--solver generic"), "{text}");

    // A build that fails: a runtime crate that does not compile.
    let broken = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("broken-runtime");
    std::fs::create_dir_all(broken.join("src")).unwrap();
    std::fs::write(
        broken.join("Cargo.toml"),
        "[package]\nname = \"runtime\"\nversion = \"0.1.0\"\nedition = \"2021\"\n",
    )
    .unwrap();
    std::fs::write(broken.join("src/lib.rs"), "pub fn this_is_not_rust( {}\n").unwrap();
    let e = solver_cache::Cache::at(PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("asv-cache-broken"))
        .with_runtime(&broken)
        .build(&fresh, |_| {})
        .unwrap_err();
    let solver_cache::CacheError::BuildFailed { log, tail } = &e else { panic!("{e}") };
    assert!(log.is_file(), "the build log is kept");
    assert!(tail.contains("error"), "{tail}");
    assert!(e.to_string().contains(&log.display().to_string()), "{e}");

    // Runtime sources that are not there.
    let e = cache().with_runtime("/nonexistent/runtime").build(&fresh, |_| {}).unwrap_err();
    assert!(e.to_string().contains("ASV_RUNTIME_DIR"), "{e}");
}

/// With the checkout `asv` was built from gone (an installed wheel or binary
/// whose clone was deleted), the cache builds against the runtime sources
/// embedded in codegen, written once into the cache: the library's commands
/// are the compiled-in solver's, bit for bit. A folder named with
/// `with_runtime` stays an error when it is missing.
#[test]
fn without_the_checkout_the_embedded_runtime_builds_the_same_solver() {
    let src = std::fs::read_to_string(root().join("specs/nominal.toml")).unwrap();
    let spec = spec_from(&src, "specs/nominal.toml");
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("asv-cache-embedded-runtime");
    let _ = std::fs::remove_dir_all(&dir);
    let target = cache_target();
    let gone = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("a-deleted-clone/runtime");
    let cache = solver_cache::Cache::at(&dir).with_target(&target).with_checkout_runtime(&gone);
    let built = cache.build(&spec, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let copies: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("runtime-"))
        .collect();
    assert_eq!(copies.len(), 1, "{copies:?}");
    assert!(copies[0].join("Cargo.toml").is_file() && copies[0].join("src/lib.rs").is_file());
    let again = cache.build(&spec, |_| {}).unwrap();
    assert!(again.build_time.is_none(), "the embedded copy's entry is rebuilt");

    // The same commands as the normally built library's.
    let run = |lib: &solver_cache::Library| {
        let s = lib.sizes();
        let mut solver = lib.solver(solver_cache::Qp::ActiveSet).unwrap();
        let x0 = [0.1, -0.2, 0.05, 0.4, 0.02, -0.01];
        solver.initialize(&x0).unwrap();
        let x_ref: Vec<f64> = (0..=s.n).flat_map(|k| [0.06 * k as f64, 0.0, 0.0, 0.6, 0.0, 0.0]).collect();
        let u_ref = vec![0.5; s.n * s.nu];
        let mut u = vec![0.0; s.nu];
        (0..3)
            .flat_map(|_| {
                solver.step(&x_ref, &u_ref, &x0, &mut u).unwrap();
                u.clone()
            })
            .collect::<Vec<f64>>()
    };
    let embedded = run(&solver_cache::Library::open(&built).unwrap());
    let normal = run(&library(&spec));
    assert_eq!(embedded, normal);

    let e = solver_cache::Cache::at(&dir).with_target(&target).with_runtime(&gone).build(&spec, |_| {}).unwrap_err();
    assert!(e.to_string().contains("ASV_RUNTIME_DIR"), "{e}");
}

/// A learner thread attached to a loaded solver (deployment mode): every sample
/// reaches it, the weights it publishes are taken into the library at later
/// steps, and they change what the controller does. The step-locked learner on
/// the compiled-in solver learns from the same pairs when nothing was dropped.
#[test]
fn a_learner_thread_drives_a_loaded_solver() {
    use closed_loop::online::{Deployed, Online};
    let src = std::fs::read_to_string(root().join("asv.toml")).unwrap();
    let spec = spec_from(&src, "asv.toml");
    let weights = runtime::WeightsFile::load(&root().join("weights/paper.safetensors")).unwrap();
    let mut sc = sim::scenario::Scenario::load(&root().join("scenarios/current_doubles.toml")).unwrap();
    sc.simulation.duration = 40.0;
    sc.simulation.seed = 7;
    let lib = library(&spec);
    let loaded = || -> Box<dyn Controller> {
        let mut c = Loaded::new(&lib, &spec, solver_cache::Qp::Spec, "cached".into()).unwrap();
        c.set_weights(&weights, "paper").unwrap();
        Box::new(c)
    };
    let cfg = learn::online::OnlineConfig::default();
    let off = closed_loop::run(&spec, &sc, loaded().as_mut(), RunOptions::default()).unwrap();
    let mut deployed = Deployed::new(loaded(), &spec, &weights, cfg.clone(), 200).unwrap();
    // A short pause per step, as a paced loop has, so the learner runs during the loop.
    let mut pause = |_: usize, _: &[f64], _: &[f64], _: &[f64], _: &dyn Controller| {
        std::thread::sleep(std::time::Duration::from_micros(300));
        Ok(())
    };
    let run =
        closed_loop::run(&spec, &sc, &mut deployed, RunOptions { on_step: Some(&mut pause), ..Default::default() })
            .unwrap();
    let report = deployed.finish_learning().unwrap();
    let (thread, link) = (report.thread.unwrap(), report.link.unwrap());
    assert_eq!(link.samples_sent + link.samples_dropped, 400);
    assert_eq!(thread.samples, link.samples_sent);
    assert!(thread.published > 0 && link.weights_applied > 0, "{thread:?} {link:?}");
    assert_eq!(link.weights_rejected, 0);
    assert_ne!(run.commands, off.commands, "the published weights did not reach the library");

    let mut compiled = Generated::<Paper>::new(runtime::Settings::for_model::<Paper>(), "asv".into()).unwrap();
    compiled.set_weights(&weights, "paper").unwrap();
    let mut locked = Online::new(Box::new(compiled), &spec, &weights, cfg).unwrap();
    closed_loop::run(&spec, &sc, &mut locked, RunOptions::default()).unwrap();
    let locked = locked.finish_learning().unwrap().learner;
    if link.samples_dropped == 0 {
        assert_eq!(thread.learner.pairs, locked.pairs);
    }
}
