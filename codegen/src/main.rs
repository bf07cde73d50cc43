//! `codegen <spec.toml>`: generate the solver crate a spec describes.
//!
//! Exit codes: 0 success, 1 generator failure or `--check` found stale files,
//! 2 bad input (the spec, its path, or the arguments).

use clap::Parser;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Generates a specialised, allocation-free Rust crate (dynamics, RK4 and exact
/// sensitivities) from an asv.toml spec.
#[derive(Parser)]
#[command(name = "codegen", version)]
struct Args {
    /// The spec file, e.g. asv.toml.
    spec: PathBuf,
    /// Folder of the generated crate. Default: `generated/<solver.name>` in the cargo
    /// workspace that holds the spec, or next to the spec outside a workspace.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Only compare: exit 1 if the folder is not what generation would produce.
    #[arg(long)]
    check: bool,
    /// Print nothing on success.
    #[arg(long, short)]
    quiet: bool,
    /// Also generate the C ABI crate `<solver.name>_capi`: a cdylib with a C
    /// header (`include/<name>.h`). In a workspace's `generated/` folder it sits
    /// next to the model crate and uses the workspace's runtime; anywhere else
    /// `--out DIR` becomes a stand-alone bundle (`DIR/model`, `DIR/capi`, a copy
    /// of the runtime in `DIR/runtime`, `DIR/<name>.h`) that needs only cargo.
    #[arg(long)]
    c_api: bool,
    /// With `--c-api`: also run `cargo build --release` on the C ABI crate; a
    /// stand-alone bundle then gets `lib<name>_capi.so` (`.dylib`, `.dll`) next
    /// to its header. Builds in `CARGO_TARGET_DIR` when set, else the
    /// workspace's or the bundle's `target/`.
    #[arg(long, requires = "c_api", conflicts_with = "check")]
    build: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let start = Instant::now();
    let (spec, files) = match codegen::generate_file(&args.spec) {
        Ok(x) => x,
        Err(e) => return fail(&e),
    };
    let out = args.out.clone().unwrap_or_else(|| codegen::output::default_dir(&args.spec, &spec.name));
    let plan = if args.c_api { c_api_plan(&spec, &out, files) } else { Ok(Plan::model_only(out.clone(), files)) };
    let plan = match plan {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(e.exit_code());
        }
    };
    if let (Some(lock), false) = (plan.lock, args.check) {
        if let Err(e) = write_lock(&out, lock) {
            return fail(&e);
        }
    }
    let crates = &plan.crates;
    let mut stale = false;
    for (dir, files) in crates {
        let report = if args.check { codegen::output::check(dir, files) } else { codegen::output::write(dir, files) };
        let report = match report {
            Ok(r) => r,
            Err(e) => return fail(&e),
        };
        let ms = start.elapsed().as_secs_f64() * 1e3;
        if args.check {
            if report.up_to_date() {
                if !args.quiet {
                    println!(
                        "{}: up to date with {} ({} files, {ms:.0} ms)",
                        dir.display(),
                        args.spec.display(),
                        files.len()
                    );
                }
                continue;
            }
            stale = true;
            eprintln!("error: {} is out of date with {}", dir.display(), args.spec.display());
            for p in &report.changed {
                eprintln!("  differs: {}", p.display());
            }
            for p in &report.stale {
                eprintln!("  no longer generated: {}", p.display());
            }
            let flag = if args.c_api { " --c-api" } else { "" };
            eprintln!("  run `cargo run -p codegen -- {}{flag}` to regenerate", args.spec.display());
        } else if !args.quiet {
            println!(
                "{}: {} written, {} unchanged, {} removed ({ms:.0} ms)",
                dir.display(),
                report.changed.len(),
                report.unchanged.len(),
                report.stale.len()
            );
        }
    }
    if stale {
        return ExitCode::from(1);
    }
    if args.build {
        if let Err(e) = build(&spec, &plan, args.quiet) {
            eprintln!("error: {e}");
            return ExitCode::from(e.exit_code());
        }
    }
    ExitCode::SUCCESS
}

/// What to write, and where the C ABI crate is built.
struct Plan {
    /// `(folder, files)` of each crate (or bundle part).
    crates: Vec<(PathBuf, Vec<codegen::GeneratedFile>)>,
    /// A stand-alone bundle's lock file, written into `--out` when it has none.
    lock: Option<&'static str>,
    /// The cargo workspace holding the C ABI crate, and whether it is a
    /// stand-alone bundle (`None` without `--c-api`).
    workspace: Option<(PathBuf, bool)>,
}

impl Plan {
    fn model_only(out: PathBuf, files: Vec<codegen::GeneratedFile>) -> Self {
        Plan { crates: vec![(out, files)], lock: None, workspace: None }
    }
}

/// Why the C ABI crate could not be made or built.
#[derive(Debug, thiserror::Error)]
enum CApiError {
    /// The output folder has no name to derive `<name>_capi` from.
    #[error("--c-api: the output folder {} has no name", .0.display())]
    NoName(PathBuf),
    /// The generator failed (a bug).
    #[error(transparent)]
    Generate(#[from] codegen::GenerateError),
    /// cargo could not be started.
    #[error("--build: `{cargo}` does not run ({source}); install Rust (https://rustup.rs) or set CARGO")]
    NoCargo { cargo: String, source: std::io::Error },
    /// cargo ran and failed.
    #[error("--build: `cargo build --release -p {package}` failed in {} (its messages are above)", .dir.display())]
    BuildFailed { package: String, dir: PathBuf },
    /// The built library could not be copied next to the header.
    #[error("--build: copying {} to {}: {source}", .from.display(), .to.display())]
    Copy { from: PathBuf, to: PathBuf, source: std::io::Error },
}

impl CApiError {
    /// 2 for the user's layout or toolchain, 1 for the generator's or the build's failure.
    fn exit_code(&self) -> u8 {
        match self {
            CApiError::NoName(_) | CApiError::NoCargo { .. } | CApiError::Copy { .. } => 2,
            CApiError::Generate(_) | CApiError::BuildFailed { .. } => 1,
        }
    }
}

/// The model crate at `out` and its C ABI crate: `<out>_capi` beside it when
/// that sits in a workspace with a runtime two folders up (as in
/// `generated/`), else a stand-alone bundle in `out`.
fn c_api_plan(spec: &codegen::Spec, out: &Path, model: Vec<codegen::GeneratedFile>) -> Result<Plan, CApiError> {
    let model_dir = out.file_name().and_then(|n| n.to_str()).ok_or_else(|| CApiError::NoName(out.to_path_buf()))?;
    let dir = out.with_file_name(format!("{model_dir}_capi"));
    // `generated/asv_capi` has the workspace `""`: the current folder.
    let workspace =
        dir.parent().and_then(Path::parent).map(|w| if w.as_os_str().is_empty() { Path::new(".") } else { w });
    let workspace = workspace.map(Path::to_path_buf);
    match workspace.filter(|w| w.join("runtime").join("Cargo.toml").is_file()) {
        Some(ws) => {
            let layout = codegen::emit::c_api::CApiLayout {
                package: format!("{}_capi", spec.name),
                model_path: format!("../{model_dir}"),
                model_package: None,
                runtime_path: "../../runtime".to_string(),
            };
            let files = codegen::emit::c_api::generate(spec, &layout)?;
            Ok(Plan {
                crates: vec![(out.to_path_buf(), model), (dir, files)],
                lock: None,
                workspace: Some((ws, false)),
            })
        }
        None => {
            let bundle = codegen::emit::bundle::generate(spec)?;
            let crates = bundle.parts.into_iter().map(|(sub, files)| (out.join(sub), files)).collect();
            Ok(Plan { crates, lock: Some(bundle.lock), workspace: Some((out.to_path_buf(), true)) })
        }
    }
}

/// Writes the bundle's lock file unless it has one (cargo keeps it up to date
/// from then on; rewriting it would undo that on every generation).
fn write_lock(out: &Path, lock: &str) -> Result<(), codegen::Error> {
    let path = out.join("Cargo.lock");
    if path.exists() {
        return Ok(());
    }
    let io = |source| codegen::Error::Io { path: path.display().to_string(), source };
    std::fs::create_dir_all(out).map_err(io)?;
    std::fs::write(&path, lock).map_err(io)
}

/// `cargo build --release -p <name>_capi` in the plan's workspace; a bundle
/// then gets the library copied next to its header.
fn build(spec: &codegen::Spec, plan: &Plan, quiet: bool) -> Result<(), CApiError> {
    let Some((root, bundle)) = &plan.workspace else { return Ok(()) };
    let package = format!("{}_capi", spec.name);
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let target = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target"));
    let mut cmd = std::process::Command::new(&cargo);
    cmd.current_dir(root).args(["build", "--release", "-p", &package, "--target-dir"]).arg(&target);
    if quiet {
        cmd.arg("-q");
    }
    let status = cmd.status().map_err(|source| CApiError::NoCargo { cargo: cargo.to_string_lossy().into(), source })?;
    if !status.success() {
        return Err(CApiError::BuildFailed { package, dir: root.clone() });
    }
    let file = format!("{}{package}{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX);
    let built = target.join("release").join(&file);
    let library = if *bundle {
        // Copy beside and rename: a process that has the old library mapped
        // keeps its file, instead of seeing it rewritten under it.
        let (to, tmp) = (root.join(&file), root.join(format!("{file}.codegen-tmp")));
        let copy_err = |source| CApiError::Copy { from: built.clone(), to: to.clone(), source };
        std::fs::copy(&built, &tmp).map_err(copy_err)?;
        std::fs::rename(&tmp, &to).map_err(copy_err)?;
        to
    } else {
        built
    };
    if !quiet {
        println!("{}: built", library.display());
    }
    Ok(())
}

fn fail(e: &codegen::Error) -> ExitCode {
    match e {
        codegen::Error::Spec(errors) => eprint!("{}", errors.render()),
        other => eprintln!("error: {other}"),
    }
    ExitCode::from(if e.is_user_error() { 2 } else { 1 })
}
