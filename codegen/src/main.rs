//! `codegen <spec.toml>`: generate the solver crate a spec describes.
//!
//! Exit codes: 0 success, 1 generator failure or `--check` found stale files,
//! 2 bad input (the spec, its path, or the arguments).

use clap::Parser;
use std::path::PathBuf;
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
    /// Also generate the C ABI crate `<solver.name>_capi` next to the crate: a
    /// cdylib over the workspace's runtime with a C header (`include/<name>.h`).
    #[arg(long)]
    c_api: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let start = Instant::now();
    let (spec, files) = match codegen::generate_file(&args.spec) {
        Ok(x) => x,
        Err(e) => return fail(&e),
    };
    let out = args.out.clone().unwrap_or_else(|| codegen::output::default_dir(&args.spec, &spec.name));
    let mut crates = vec![(out.clone(), files)];
    if args.c_api {
        match c_api_crate(&spec, &out) {
            Ok(c) => crates.push(c),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(e.exit_code());
            }
        }
    }
    let mut stale = false;
    for (dir, files) in &crates {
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
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// Why the C ABI crate could not be made.
#[derive(Debug, thiserror::Error)]
enum CApiError {
    /// The output folder has no name to derive `<name>_capi` from.
    #[error("--c-api: the output folder {} has no name", .0.display())]
    NoName(PathBuf),
    /// No runtime crate where the C ABI crate's manifest points.
    #[error(
        "--c-api: no runtime crate at {}/../../runtime; the C ABI crate must sit in a workspace's generated/ folder",
        .0.display()
    )]
    NoRuntime(PathBuf),
    /// The generator failed (a bug).
    #[error(transparent)]
    Generate(#[from] codegen::GenerateError),
}

impl CApiError {
    /// 2 for the user's layout, 1 for the generator's failure.
    fn exit_code(&self) -> u8 {
        match self {
            CApiError::NoName(_) | CApiError::NoRuntime(_) => 2,
            CApiError::Generate(_) => 1,
        }
    }
}

/// The C ABI crate beside the model crate at `out`: `<out>_capi`, depending on
/// it and on the workspace's runtime (found two folders up, as in `generated/`).
fn c_api_crate(
    spec: &codegen::Spec,
    out: &std::path::Path,
) -> Result<(PathBuf, Vec<codegen::GeneratedFile>), CApiError> {
    let model_dir = out.file_name().and_then(|n| n.to_str()).ok_or_else(|| CApiError::NoName(out.to_path_buf()))?;
    let dir = out.with_file_name(format!("{model_dir}_capi"));
    let base = dir.parent().and_then(|p| p.parent()).map(|p| p.join("runtime").join("Cargo.toml"));
    if !base.is_some_and(|p| p.is_file()) {
        return Err(CApiError::NoRuntime(dir));
    }
    let layout = codegen::emit::c_api::CApiLayout {
        package: format!("{}_capi", spec.name),
        model_path: format!("../{model_dir}"),
        model_package: None,
        runtime_path: "../../runtime".to_string(),
    };
    let files = codegen::emit::c_api::generate(spec, &layout)?;
    Ok((dir, files))
}

fn fail(e: &codegen::Error) -> ExitCode {
    match e {
        codegen::Error::Spec(errors) => eprint!("{}", errors.render()),
        other => eprintln!("error: {other}"),
    }
    ExitCode::from(if e.is_user_error() { 2 } else { 1 })
}
