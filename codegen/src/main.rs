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
}

fn main() -> ExitCode {
    let args = Args::parse();
    let start = Instant::now();
    let (spec, files) = match codegen::generate_file(&args.spec) {
        Ok(x) => x,
        Err(e) => return fail(&e),
    };
    let out = args.out.clone().unwrap_or_else(|| codegen::output::default_dir(&args.spec, &spec.name));
    let report = if args.check { codegen::output::check(&out, &files) } else { codegen::output::write(&out, &files) };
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
                    out.display(),
                    args.spec.display(),
                    files.len()
                );
            }
            return ExitCode::SUCCESS;
        }
        eprintln!("error: {} is out of date with {}", out.display(), args.spec.display());
        for p in &report.changed {
            eprintln!("  differs: {}", p.display());
        }
        for p in &report.stale {
            eprintln!("  no longer generated: {}", p.display());
        }
        eprintln!("  run `cargo run -p codegen -- {}` to regenerate", args.spec.display());
        return ExitCode::from(1);
    }
    if !args.quiet {
        println!(
            "{}: {} written, {} unchanged, {} removed ({ms:.0} ms)",
            out.display(),
            report.changed.len(),
            report.unchanged.len(),
            report.stale.len()
        );
    }
    ExitCode::SUCCESS
}

fn fail(e: &codegen::Error) -> ExitCode {
    match e {
        codegen::Error::Spec(errors) => eprint!("{}", errors.render()),
        other => eprintln!("error: {other}"),
    }
    ExitCode::from(if e.is_user_error() { 2 } else { 1 })
}
