//! `asv import`: a vessel's raw CSV log, through a TOML column map, to recordings
//! (`log_import` does the work; this is the command line around it).

use crate::failure::{bad, failed, Failure};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `asv import`'s arguments.
#[derive(clap::Args)]
pub struct ImportArgs {
    /// The map (TOML): which raw column gives each recording column, and in which
    /// unit (see the README, "Your own logs", or the `log_import` crate docs).
    #[arg(long)]
    pub map: PathBuf,
    /// The vessel's raw log (CSV).
    pub raw: PathBuf,
    /// The recording to write. A log split by gaps writes its first segment here and
    /// the others beside it as REC-2.csv, REC-3.csv, ...
    #[arg(long)]
    pub out: PathBuf,
    /// Write only segment N (1-based, in time order) to --out.
    #[arg(long, value_name = "N")]
    pub segment: Option<usize>,
}

/// Runs `asv import`.
pub fn command(args: ImportArgs) -> ExitCode {
    match execute(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => f.report(),
    }
}

/// `REC.csv` for segment 1, `REC-k.csv` for segment k.
fn segment_path(out: &Path, k: usize) -> PathBuf {
    if k == 1 {
        return out.to_path_buf();
    }
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match out.extension() {
        Some(ext) => format!("{stem}-{k}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{k}"),
    };
    out.with_file_name(name)
}

fn execute(args: &ImportArgs) -> Result<(), Failure> {
    if args.segment == Some(0) {
        return Err(bad("--segment counts from 1"));
    }
    if args.out.file_name().is_none() {
        return Err(bad(format!("--out {}: expected a file name", args.out.display())));
    }
    // Every import error is the input's fault (a missing or unreadable file included).
    let imported = log_import::import_files(&args.map, &args.raw).map_err(|e| bad(e.to_string()))?;
    let count = imported.recordings.len();
    let chosen: Vec<usize> = match args.segment {
        None => (0..count).collect(),
        Some(n) if n <= count => vec![n - 1],
        Some(n) => {
            print!("{}", imported.summary);
            return Err(bad(format!("--segment {n}: the log has {count} segments")));
        }
    };
    println!("asv import: {} -> {}", args.raw.display(), args.out.display());
    print!("{}", imported.summary);
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| failed(format!("{}: {e}", dir.display())))?;
    }
    for (written, &i) in chosen.iter().enumerate() {
        let path = segment_path(&args.out, written + 1);
        let rec = &imported.recordings[i];
        rec.save(&path).map_err(|e| failed(e.to_string()))?;
        println!("  wrote {} (segment {}: {} samples, f1..f{})", path.display(), i + 1, rec.samples.len(), rec.nu());
    }
    // A file an earlier import wrote for a later segment is not this log's: say so
    // rather than delete what the user may have renamed on purpose.
    let stale = segment_path(&args.out, chosen.len() + 1);
    if stale.exists() {
        println!("  note: {} is from an earlier run (this log has no such segment); left as it was", stale.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::segment_path;
    use std::path::{Path, PathBuf};

    #[test]
    fn segment_names() {
        assert_eq!(segment_path(Path::new("out/rec.csv"), 1), PathBuf::from("out/rec.csv"));
        assert_eq!(segment_path(Path::new("out/rec.csv"), 3), PathBuf::from("out/rec-3.csv"));
        assert_eq!(segment_path(Path::new("rec"), 2), PathBuf::from("rec-2"));
    }
}
