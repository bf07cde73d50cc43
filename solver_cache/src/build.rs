//! Generating a spec's crates into the cache and building the shared library.

use codegen::emit::c_api::{self, CApiLayout};
use codegen::{GeneratedFile, Spec};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The workspace's lock file, so that a cache build resolves the very versions
/// `asv` was built with (already downloaded, nothing fetched).
const LOCK_FILE: &str = include_str!("../../Cargo.lock");

/// Where the runtime's sources were when this crate was built.
const RUNTIME_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../runtime");

/// The solver cache: a folder of generated, built solvers.
#[derive(Clone, Debug)]
pub struct Cache {
    root: PathBuf,
    target: PathBuf,
    runtime: PathBuf,
    /// Whether `runtime` was named (`ASV_RUNTIME_DIR`, [`Cache::with_runtime`]):
    /// then a missing folder is an error. Otherwise it is the checkout `asv`
    /// was built from, and when that is gone the embedded copy is used.
    runtime_named: bool,
    cargo: OsString,
}

/// A built (or reused) solver library.
#[derive(Clone, Debug)]
pub struct Built {
    /// The shared library.
    pub library: PathBuf,
    /// The cache entry's folder.
    pub dir: PathBuf,
    /// The spec's solver name: the prefix of the library's functions.
    pub name: String,
    /// The semantic spec hash the library was generated for.
    pub hash: u64,
    /// How long generating and building took, or `None` when the cached
    /// library was up to date and reused.
    pub build_time: Option<Duration>,
    /// The build log (kept after a build, failed or not).
    pub log: PathBuf,
}

/// Why a solver could not be built.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// No cargo to build with.
    #[error(
        "no Rust toolchain: `{cargo}` could not be run ({source}). Generated solvers for specs not compiled into \
         asv are built with cargo; install Rust (https://rustup.rs), set CARGO to cargo's path, or run with \
         --solver generic"
    )]
    NoToolchain {
        /// The cargo that was tried.
        cargo: String,
        /// Why it did not run.
        source: std::io::Error,
    },
    /// cargo ran and failed.
    #[error("building the generated solver failed (the full log is {}):\n{tail}", log.display())]
    BuildFailed {
        /// The kept build log.
        log: PathBuf,
        /// Its last lines.
        tail: String,
    },
    /// The runtime's sources, which the library is built from, are not there.
    #[error(
        "the runtime crate's sources are not at {} (asv builds generated solvers against them); set ASV_RUNTIME_DIR \
         to the workspace's runtime/ folder",
        path.display()
    )]
    RuntimeMissing {
        /// Where they were looked for.
        path: PathBuf,
    },
    /// The generator failed (a bug: the spec was validated).
    #[error("generating the solver failed: {0}")]
    Generate(#[from] codegen::GenerateError),
    /// The generated files could not be written into the cache entry.
    #[error("generating the solver failed: {0}")]
    Write(#[source] codegen::Error),
    /// The generated model crate's manifest is not as the cache expects (a bug).
    #[error("generating the solver failed: {0}")]
    Manifest(&'static str),
    /// A file of the cache could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// Which file or folder.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
}

impl CacheError {
    /// Whether the user can fix this on their side (install a toolchain, point
    /// `ASV_RUNTIME_DIR` at the runtime, free or permit the cache folder), as
    /// opposed to a generator or build failure, which is a bug to report.
    pub fn is_user_error(&self) -> bool {
        match self {
            CacheError::NoToolchain { .. } | CacheError::RuntimeMissing { .. } | CacheError::Io { .. } => true,
            CacheError::Write(e) => e.is_user_error(),
            CacheError::BuildFailed { .. } | CacheError::Generate(_) | CacheError::Manifest(_) => false,
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CacheError + '_ {
    move |source| CacheError::Io { path: path.to_path_buf(), source }
}

/// FNV-1a, 64 bits: the stamp of what a library was built from (not a
/// security boundary: the cache is the user's own folder).
fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= u64::from(b);
        *hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
}

impl Cache {
    /// A cache in `root`, building against the runtime sources `asv` was built
    /// from (or `ASV_RUNTIME_DIR`) with the cargo that runs us (`CARGO`) or the
    /// one on the path, in the target folder `ASV_CACHE_TARGET_DIR` or `<root>/target`.
    pub fn at(root: impl Into<PathBuf>) -> Self {
        let named = std::env::var_os("ASV_RUNTIME_DIR").map(PathBuf::from);
        let runtime_named = named.is_some();
        let runtime = named.unwrap_or_else(|| RUNTIME_DIR.into());
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let root = root.into();
        let target = std::env::var_os("ASV_CACHE_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target"));
        Self { target, root, runtime, runtime_named, cargo }
    }

    /// Builds in this cargo target folder instead of `<root>/target` (e.g. a
    /// workspace's own, whose compiled dependencies are then reused).
    pub fn with_target(mut self, target: impl Into<PathBuf>) -> Self {
        self.target = target.into();
        self
    }

    /// The user's cache: `ASV_CACHE_DIR`, else `$XDG_CACHE_HOME/asv`, else
    /// `~/.cache/asv`, else `asv-cache` in the temporary folder.
    pub fn default_root() -> PathBuf {
        if let Some(d) = std::env::var_os("ASV_CACHE_DIR") {
            return d.into();
        }
        if let Some(d) = std::env::var_os("XDG_CACHE_HOME").filter(|d| !d.is_empty()) {
            return PathBuf::from(d).join("asv");
        }
        match std::env::var_os("HOME").filter(|d| !d.is_empty()) {
            Some(h) => PathBuf::from(h).join(".cache").join("asv"),
            None => std::env::temp_dir().join("asv-cache"),
        }
    }

    /// Builds with this cargo instead.
    pub fn with_cargo(mut self, cargo: impl Into<OsString>) -> Self {
        self.cargo = cargo.into();
        self
    }

    /// Builds against the runtime crate in this folder instead (an error if
    /// it is not there).
    pub fn with_runtime(mut self, runtime: impl Into<PathBuf>) -> Self {
        self.runtime = runtime.into();
        self.runtime_named = true;
        self
    }

    /// Builds against the runtime crate of the checkout at `runtime`, as for
    /// the one `asv` was built from: when that folder is gone (an installed
    /// wheel or binary whose clone was deleted), against the copy of the
    /// runtime's sources embedded in `codegen`, written once into the cache.
    pub fn with_checkout_runtime(mut self, runtime: impl Into<PathBuf>) -> Self {
        self.runtime = runtime.into();
        self.runtime_named = false;
        self
    }

    /// The runtime sources to build against (see [`Cache::with_checkout_runtime`]).
    fn runtime_sources(&self) -> Result<PathBuf, CacheError> {
        match self.runtime.canonicalize() {
            Ok(r) if r.join("Cargo.toml").is_file() => return Ok(r),
            Ok(r) if self.runtime_named => return Err(CacheError::RuntimeMissing { path: r }),
            Err(_) if self.runtime_named => return Err(CacheError::RuntimeMissing { path: self.runtime.clone() }),
            _ => {}
        }
        let files = codegen::emit::bundle::runtime_crate()?;
        let mut h = 0xcbf2_9ce4_8422_2325;
        for f in &files {
            fnv1a(&mut h, f.path.to_string_lossy().as_bytes());
            fnv1a(&mut h, f.contents.as_bytes());
        }
        // Named by its contents: another asv version's copy sits beside it.
        let dir = self.root.join(format!("runtime-{h:016x}"));
        codegen::output::write(&dir, &files).map_err(CacheError::Write)?;
        dir.canonicalize().map_err(io(&dir))
    }

    /// The cache's folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The folder of `spec`'s entry.
    pub fn entry(&self, spec: &Spec) -> PathBuf {
        self.root.join(format!("{}-{:016x}", spec.name, spec.semantic_hash))
    }

    /// The library of `spec`, built if it is not in the cache or anything it is
    /// built from changed. `starting` is called (with the entry's folder) just
    /// before a build starts, so a caller can say that it will take a moment.
    pub fn build(&self, spec: &Spec, starting: impl FnOnce(&Path)) -> Result<Built, CacheError> {
        let start = Instant::now();
        let dir = self.entry(spec);
        let package = format!("{}_capi_{:016x}", spec.name, spec.semantic_hash);
        let library = dir.join(format!("{}{package}{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX));
        let log = dir.join("build.log");
        let runtime = self.runtime_sources()?;

        let mut model = codegen::emit::generate(spec)?;
        // Every entry's crates get their own package names: entries share the
        // target folder, and cargo names a path crate's outputs by its name and
        // its path relative to its workspace ("model"), which are the same in
        // every entry; with one name two entries would overwrite each other.
        let model_package = format!("{}_model_{:016x}", spec.name, spec.semantic_hash);
        let manifest = model.iter_mut().find(|f| f.path == Path::new("Cargo.toml"));
        let manifest = manifest.ok_or_else(|| CacheError::Manifest("the model crate has no Cargo.toml"))?;
        let renamed = manifest.contents.replacen(
            &format!("\nname = \"{}\"\n", spec.name),
            &format!("\nname = \"{model_package}\"\n"),
            1,
        );
        if renamed == manifest.contents {
            return Err(CacheError::Manifest("the model crate's Cargo.toml has no package name line"));
        }
        manifest.contents = renamed;
        let layout = CApiLayout {
            package: package.clone(),
            model_package: Some(model_package),
            model_path: "../model".into(),
            runtime_path: runtime.display().to_string(),
        };
        let capi = c_api::generate(spec, &layout)?;
        let workspace = format!(
            "# Written by asv's solver cache for {} (spec hash {:#018x}); regenerated when needed, safe to delete.\n\
             [workspace]\nresolver = \"2\"\nmembers = [\"model\", \"capi\"]\n\n\
             [profile.release]\ndebug = \"line-tables-only\"\n",
            spec.source_name, spec.semantic_hash
        );
        let stamp = format!("{:016x}\n", stamp(&model, &capi, &workspace, &runtime)?);
        let built = |build_time| Built {
            library: library.clone(),
            dir: dir.clone(),
            name: spec.name.clone(),
            hash: spec.semantic_hash,
            build_time,
            log: log.clone(),
        };
        let stamp_file = dir.join("stamp");
        if library.is_file() && std::fs::read_to_string(&stamp_file).is_ok_and(|s| s == stamp) {
            return Ok(built(None));
        }

        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let _lock = EntryLock::take(&dir)?;
        // Another process may have built it while we waited for the lock.
        if library.is_file() && std::fs::read_to_string(&stamp_file).is_ok_and(|s| s == stamp) {
            return Ok(built(None));
        }
        starting(&dir);
        // Only changed files are written, so cargo rebuilds only what changed.
        let write = |sub: &str, files: &[GeneratedFile]| {
            codegen::output::write(&dir.join(sub), files).map_err(CacheError::Write)
        };
        write("model", &model)?;
        write("capi", &capi)?;
        write_if_changed(&dir.join("Cargo.toml"), &workspace)?;
        let lock = dir.join("Cargo.lock");
        if !lock.exists() {
            std::fs::write(&lock, LOCK_FILE).map_err(io(&lock))?;
        }

        let target = &self.target;
        let log_file = std::fs::File::create(&log).map_err(io(&log))?;
        let err_file = log_file.try_clone().map_err(io(&log))?;
        let status = Command::new(&self.cargo)
            .args(["build", "--release", "--manifest-path"])
            .arg(dir.join("Cargo.toml"))
            .args(["-p", &package])
            .env("CARGO_TARGET_DIR", target)
            .env("CARGO_TERM_COLOR", "never")
            .stdin(Stdio::null())
            .stdout(log_file)
            .stderr(err_file)
            .status()
            .map_err(|source| CacheError::NoToolchain { cargo: self.cargo.to_string_lossy().into_owned(), source })?;
        if !status.success() {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            let tail = lines[lines.len().saturating_sub(30)..].join("\n");
            return Err(CacheError::BuildFailed { log, tail });
        }
        // Copied out of the shared target folder and renamed into place: a
        // process that has the old library loaded keeps its (unlinked) file.
        let artifact = target.join("release").join(library.file_name().expect("the library has a file name"));
        let tmp = dir.join(format!(".{package}.{}.tmp", std::process::id()));
        std::fs::copy(&artifact, &tmp).map_err(io(&artifact))?;
        std::fs::rename(&tmp, &library).map_err(io(&library))?;
        std::fs::write(&stamp_file, stamp).map_err(io(&stamp_file))?;
        Ok(built(Some(start.elapsed())))
    }
}

/// One process at a time writes and builds an entry: a lock file made with
/// `create_new`, removed on drop. A lock older than 30 minutes is taken as left
/// by a killed process.
struct EntryLock(PathBuf);

impl EntryLock {
    fn take(dir: &Path) -> Result<Self, CacheError> {
        let path = dir.join(".lock");
        loop {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(_) => return Ok(Self(path)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let age = std::fs::metadata(&path).and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
                    if age.is_some_and(|a| a > Duration::from_secs(1800)) {
                        let _ = std::fs::remove_file(&path);
                    } else {
                        std::thread::sleep(Duration::from_millis(100));
                    }
                }
                Err(e) => return Err(io(&path)(e)),
            }
        }
    }
}

impl Drop for EntryLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn write_if_changed(path: &Path, contents: &str) -> Result<(), CacheError> {
    if std::fs::read_to_string(path).is_ok_and(|s| s == contents) {
        return Ok(());
    }
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(io(parent))?;
    }
    std::fs::write(path, contents).map_err(io(path))
}

/// The stamp of everything a library is built from: the generated files and
/// the runtime crate's manifest and sources.
fn stamp(model: &[GeneratedFile], capi: &[GeneratedFile], workspace: &str, runtime: &Path) -> Result<u64, CacheError> {
    let mut h = 0xcbf2_9ce4_8422_2325;
    for f in model.iter().chain(capi) {
        fnv1a(&mut h, f.path.to_string_lossy().as_bytes());
        fnv1a(&mut h, f.contents.as_bytes());
    }
    fnv1a(&mut h, workspace.as_bytes());
    let mut sources = vec![runtime.join("Cargo.toml")];
    let mut stack = vec![runtime.join("src")];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(io(&d))? {
            let path = entry.map_err(io(&d))?.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                sources.push(path);
            }
        }
    }
    sources.sort();
    for path in sources {
        fnv1a(&mut h, path.strip_prefix(runtime).unwrap_or(&path).to_string_lossy().as_bytes());
        fnv1a(&mut h, &std::fs::read(&path).map_err(io(&path))?);
    }
    Ok(h)
}
