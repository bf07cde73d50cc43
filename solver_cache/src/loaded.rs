//! Opening a built solver library and calling it safely.
//!
//! [`Library::open`] resolves every function of the header once and checks the
//! library's interface version and spec hash; [`LoadedSolver`] checks every
//! slice length against the library's own sizes before a pointer crosses the
//! boundary, so no call can read or write out of bounds.

use crate::Built;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::Arc;

/// Why a library could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The dynamic loader refused it.
    #[error("{}: cannot be loaded: {source}", path.display())]
    Open {
        /// The library.
        path: PathBuf,
        /// The loader's error.
        source: libloading::Error,
    },
    /// A function of the header is missing.
    #[error("{}: has no function `{symbol}`: not a solver library of this asv", path.display())]
    Symbol {
        /// The library.
        path: PathBuf,
        /// The missing function.
        symbol: String,
    },
    /// The library was built for another interface version or spec.
    #[error("{}: {what}", path.display())]
    Mismatch {
        /// The library.
        path: PathBuf,
        /// What differs.
        what: String,
    },
    /// The library could not make a solver (an unknown QP choice, or a setup failure).
    #[error("{}: could not make a solver with QP choice {qp:?}", path.display())]
    Setup {
        /// The library.
        path: PathBuf,
        /// The choice passed.
        qp: Qp,
    },
}

impl LoadError {
    /// The library the error is about.
    pub fn path(&self) -> &Path {
        match self {
            LoadError::Open { path, .. }
            | LoadError::Symbol { path, .. }
            | LoadError::Mismatch { path, .. }
            | LoadError::Setup { path, .. } => path,
        }
    }

    /// Whether the user can fix this by changing their input (here, the QP
    /// choice) as opposed to a cache entry that is broken or stale, which
    /// deleting it and rebuilding fixes.
    pub fn is_user_error(&self) -> bool {
        matches!(self, LoadError::Setup { .. })
    }
}

/// How a library refused a call: the header's `*_ERR_*` codes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// `ERR_NULL` (-1): a null pointer (a bug of the caller's bindings).
    Null,
    /// `ERR_INPUT` (-2): a NaN or infinity in the data.
    Input,
    /// `ERR_WEIGHTS` (-3): a wrong weight count, or a model without residual.
    Weights,
    /// `ERR_FILE` (-4): a weights file that does not load or does not fit.
    File,
    /// `ERR_INTERNAL` (-5): a bug inside the library.
    Internal,
    /// A negative status the header does not define.
    Other(i32),
}

impl Refusal {
    /// The refusal of a negative status code.
    pub fn from_status(status: i32) -> Self {
        match status {
            -1 => Refusal::Null,
            -2 => Refusal::Input,
            -3 => Refusal::Weights,
            -4 => Refusal::File,
            -5 => Refusal::Internal,
            other => Refusal::Other(other),
        }
    }

    /// The status code.
    pub fn status(self) -> i32 {
        match self {
            Refusal::Null => -1,
            Refusal::Input => -2,
            Refusal::Weights => -3,
            Refusal::File => -4,
            Refusal::Internal => -5,
            Refusal::Other(s) => s,
        }
    }
}

/// Why a call to a [`LoadedSolver`] did not run or was refused.
#[derive(Debug, thiserror::Error)]
pub enum CallError {
    /// A slice does not have the library's size; nothing crossed the boundary.
    #[error("{what} needs {expected} numbers, found {found}")]
    Length {
        /// Which argument.
        what: &'static str,
        /// The length the library's sizes require.
        expected: usize,
        /// The length passed.
        found: usize,
    },
    /// The weights path cannot be passed as a C string.
    #[error("the weights path has a NUL byte")]
    NulInPath {
        /// The path.
        path: PathBuf,
    },
    /// The library refused the call; `reason` is its `last_error` (empty if it gave none).
    #[error("{}", refused_text(*.status, .reason))]
    Refused {
        /// The kind of refusal.
        status: Refusal,
        /// The library's words.
        reason: String,
    },
}

fn refused_text(status: Refusal, reason: &str) -> String {
    if reason.is_empty() {
        format!("refused with status {}", status.status())
    } else {
        reason.to_string()
    }
}

impl CallError {
    /// Whether the data passed is at fault (a NaN or infinity, weights of the
    /// wrong count, a weights file that does not load or fit, a path with a NUL
    /// byte), as opposed to a bug of the caller or the library (a slice sized
    /// against other sizes than the library's, a null pointer, an internal error).
    pub fn is_user_error(&self) -> bool {
        match self {
            CallError::Length { .. } => false,
            CallError::NulInPath { .. } => true,
            CallError::Refused { status, .. } => {
                matches!(status, Refusal::Input | Refusal::Weights | Refusal::File)
            }
        }
    }
}

/// The library's sizes (the header's constants).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    /// States.
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Horizon.
    pub n: usize,
    /// Runtime parameters.
    pub np: usize,
    /// Residual weights (0 without a residual).
    pub weights_len: usize,
    /// Flattened history window (0 without a residual).
    pub history_len: usize,
}

type Handle = *mut c_void;
type Status = c_int;

/// The header's functions, resolved once.
#[derive(Clone, Copy)]
struct Api {
    new_with: unsafe extern "C" fn(c_int, f64, u32) -> Handle,
    free: unsafe extern "C" fn(Handle),
    last_error: unsafe extern "C" fn(Handle) -> *const c_char,
    initialize: unsafe extern "C" fn(Handle, *const f64) -> Status,
    set_parameters: unsafe extern "C" fn(Handle, *const f64) -> Status,
    parameters: unsafe extern "C" fn(Handle, *mut f64) -> Status,
    set_weights: unsafe extern "C" fn(Handle, *const f64, usize) -> Status,
    load_weights: unsafe extern "C" fn(Handle, *const c_char) -> Status,
    step: unsafe extern "C" fn(Handle, *const f64, *const f64, *const f64, *mut f64) -> Status,
    applied: unsafe extern "C" fn(Handle, *const f64, *const f64) -> Status,
    set_reference: unsafe extern "C" fn(Handle, *const f64, *const f64) -> Status,
    set_guess: unsafe extern "C" fn(Handle, *const f64, *const f64) -> Status,
    set_previous_input: unsafe extern "C" fn(Handle, *const f64) -> Status,
    set_history: unsafe extern "C" fn(Handle, *const f64) -> Status,
    set_stage_offsets: unsafe extern "C" fn(Handle, *const f64) -> Status,
    clear_stage_offsets: unsafe extern "C" fn(Handle) -> Status,
    iterate: unsafe extern "C" fn(Handle, *const f64) -> Status,
    gradient: unsafe extern "C" fn(Handle, *mut f64) -> Status,
    plan: unsafe extern "C" fn(Handle, *mut f64, *mut f64) -> Status,
    guess: unsafe extern "C" fn(Handle, *mut f64, *mut f64) -> Status,
    history: unsafe extern "C" fn(Handle, *mut f64) -> Status,
    counters: unsafe extern "C" fn(Handle, *mut u64, *mut u64) -> Status,
    last_times: unsafe extern "C" fn(Handle, *mut f64, *mut f64) -> Status,
    model_step: unsafe extern "C" fn(Handle, *const f64, *const f64, *mut f64) -> Status,
    model_step_jac: unsafe extern "C" fn(Handle, *const f64, *const f64, *mut f64, *mut f64, *mut f64) -> Status,
}

/// An opened solver library; solvers made from it keep it loaded.
#[derive(Clone)]
pub struct Library {
    lib: Arc<libloading::Library>,
    api: Api,
    sizes: Sizes,
    path: PathBuf,
    name: String,
}

impl std::fmt::Debug for Library {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Library").field("path", &self.path).field("name", &self.name).finish()
    }
}

/// Resolves `<prefix>_<name>` as a function pointer of type `T`.
///
/// # Safety
/// `T` must be the function's true signature.
unsafe fn symbol<T: Copy>(lib: &libloading::Library, path: &Path, prefix: &str, name: &str) -> Result<T, LoadError> {
    let full = format!("{prefix}_{name}");
    let missing = || LoadError::Symbol { path: path.to_path_buf(), symbol: full.clone() };
    let sym: libloading::Symbol<T> = lib.get(full.as_bytes()).map_err(|_| missing())?;
    Ok(*sym)
}

impl Library {
    /// Opens the library of `built` and checks that it is the C ABI this asv
    /// speaks (`codegen::emit::c_api::ABI_VERSION`) for the spec it was built for.
    pub fn open(built: &Built) -> Result<Self, LoadError> {
        let path = built.library.clone();
        let prefix = built.name.as_str();
        // SAFETY: loading runs the library's initialisers; ours is a Rust
        // cdylib generated by codegen, with none beyond the standard library's.
        let lib = unsafe { libloading::Library::new(&path) }
            .map_err(|source| LoadError::Open { path: path.clone(), source })?;
        // SAFETY: the signatures are those of templates/capi/ffi.rs.tera, and
        // the version check below refuses a library of another interface.
        unsafe {
            let abi: unsafe extern "C" fn() -> u32 = symbol(&lib, &path, prefix, "abi_version")?;
            let found = abi();
            if found != codegen::emit::c_api::ABI_VERSION {
                return Err(LoadError::Mismatch {
                    path,
                    what: format!(
                        "C ABI version {found}, this asv speaks {}; delete the cache entry to rebuild it",
                        codegen::emit::c_api::ABI_VERSION
                    ),
                });
            }
            let hash: unsafe extern "C" fn() -> u64 = symbol(&lib, &path, prefix, "spec_hash")?;
            if hash() != built.hash {
                return Err(LoadError::Mismatch {
                    path,
                    what: format!("built for spec hash {:#018x}, not {:#018x}", hash(), built.hash),
                });
            }
            type SizesFn =
                unsafe extern "C" fn(*mut usize, *mut usize, *mut usize, *mut usize, *mut usize, *mut usize) -> c_int;
            let sizes_fn: SizesFn = symbol(&lib, &path, prefix, "sizes")?;
            let mut s = [0usize; 6];
            let [a, b, c, d, e, f] = &mut s;
            sizes_fn(a, b, c, d, e, f);
            let sizes = Sizes { nx: s[0], nu: s[1], n: s[2], np: s[3], weights_len: s[4], history_len: s[5] };
            let api = Api {
                new_with: symbol(&lib, &path, prefix, "new_with")?,
                free: symbol(&lib, &path, prefix, "free")?,
                last_error: symbol(&lib, &path, prefix, "last_error")?,
                initialize: symbol(&lib, &path, prefix, "initialize")?,
                set_parameters: symbol(&lib, &path, prefix, "set_parameters")?,
                parameters: symbol(&lib, &path, prefix, "parameters")?,
                set_weights: symbol(&lib, &path, prefix, "set_weights")?,
                load_weights: symbol(&lib, &path, prefix, "load_weights")?,
                step: symbol(&lib, &path, prefix, "step")?,
                applied: symbol(&lib, &path, prefix, "applied")?,
                set_reference: symbol(&lib, &path, prefix, "set_reference")?,
                set_guess: symbol(&lib, &path, prefix, "set_guess")?,
                set_previous_input: symbol(&lib, &path, prefix, "set_previous_input")?,
                set_history: symbol(&lib, &path, prefix, "set_history")?,
                set_stage_offsets: symbol(&lib, &path, prefix, "set_stage_offsets")?,
                clear_stage_offsets: symbol(&lib, &path, prefix, "clear_stage_offsets")?,
                iterate: symbol(&lib, &path, prefix, "iterate")?,
                gradient: symbol(&lib, &path, prefix, "gradient")?,
                plan: symbol(&lib, &path, prefix, "plan")?,
                guess: symbol(&lib, &path, prefix, "guess")?,
                history: symbol(&lib, &path, prefix, "history")?,
                counters: symbol(&lib, &path, prefix, "counters")?,
                last_times: symbol(&lib, &path, prefix, "last_times")?,
                model_step: symbol(&lib, &path, prefix, "model_step")?,
                model_step_jac: symbol(&lib, &path, prefix, "model_step_jac")?,
            };
            Ok(Self { lib: Arc::new(lib), api, sizes, path, name: built.name.clone() })
        }
    }

    /// The library's sizes.
    pub fn sizes(&self) -> Sizes {
        self.sizes
    }

    /// The library's file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A new solver with the QP solver `qp` and the default Clarabel settings.
    pub fn solver(&self, qp: Qp) -> Result<LoadedSolver, LoadError> {
        self.solver_with(qp, 0.0, 0)
    }

    /// A new solver with Clarabel's tolerance and iteration limit (0: defaults).
    pub fn solver_with(&self, qp: Qp, tolerance: f64, max_iterations: u32) -> Result<LoadedSolver, LoadError> {
        // SAFETY: `new_with` takes any numbers and returns a solver or null.
        let handle = unsafe { (self.api.new_with)(qp.abi_code(), tolerance, max_iterations) };
        let handle = NonNull::new(handle).ok_or(LoadError::Setup { path: self.path.clone(), qp })?;
        Ok(LoadedSolver { handle, api: self.api, sizes: self.sizes, _lib: self.lib.clone() })
    }
}

/// The QP solver of a loaded solver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Qp {
    /// The spec's `solver.qp`.
    #[default]
    Spec,
    /// The active-set method on the Riccati recursion.
    ActiveSet,
    /// Clarabel, on the form that measured faster for the horizon
    /// (`runtime::ClarabelForm::Auto`).
    Clarabel,
    /// Clarabel on the dense condensed QP.
    ClarabelDense,
    /// Clarabel on the sparse multiple-shooting QP.
    ClarabelSparse,
}

impl Qp {
    /// The C ABI's code for `<name>_new`: the header's `<NAME>_QP_SPEC`,
    /// `<NAME>_QP_ACTIVE_SET`, `<NAME>_QP_CLARABEL`, `<NAME>_QP_CLARABEL_DENSE`
    /// and `<NAME>_QP_CLARABEL_SPARSE`.
    pub fn abi_code(self) -> c_int {
        match self {
            Qp::Spec => 0,
            Qp::ActiveSet => 1,
            Qp::Clarabel => 2,
            Qp::ClarabelDense => 3,
            Qp::ClarabelSparse => 4,
        }
    }
}

/// One solver of a loaded library. Every method checks lengths first; a
/// refused call returns the library's reason.
pub struct LoadedSolver {
    handle: NonNull<c_void>,
    api: Api,
    sizes: Sizes,
    /// Keeps the library loaded while the solver lives (dropped after it).
    _lib: Arc<libloading::Library>,
}

// SAFETY: the solver is plain owned data with no thread affinity; `&mut self`
// methods keep its use exclusive.
unsafe impl Send for LoadedSolver {}

impl Drop for LoadedSolver {
    fn drop(&mut self) {
        // SAFETY: the handle came from `new` and is freed once.
        unsafe { (self.api.free)(self.handle.as_ptr()) }
    }
}

fn check(what: &'static str, len: usize, expected: usize) -> Result<(), CallError> {
    if len == expected {
        Ok(())
    } else {
        Err(CallError::Length { what, expected, found: len })
    }
}

impl LoadedSolver {
    fn h(&self) -> Handle {
        self.handle.as_ptr()
    }

    /// The status, or the library's reason for a refusal.
    fn status(&self, status: Status) -> Result<i32, CallError> {
        if status >= 0 {
            return Ok(status);
        }
        // SAFETY: last_error returns a NUL-terminated string owned by the solver.
        let reason = unsafe { CStr::from_ptr((self.api.last_error)(self.h())) }.to_string_lossy().into_owned();
        Err(CallError::Refused { status: Refusal::from_status(status), reason })
    }

    /// The library's sizes.
    pub fn sizes(&self) -> Sizes {
        self.sizes
    }

    /// Resets the plan to the state `x0`.
    pub fn initialize(&mut self, x0: &[f64]) -> Result<(), CallError> {
        check("x0", x0.len(), self.sizes.nx)?;
        // SAFETY: the handle is live (this solver owns it) and `x0` holds the NX
        // numbers the function reads (checked above); every call below checks its
        // lengths against the library's sizes the same way.
        self.status(unsafe { (self.api.initialize)(self.h(), x0.as_ptr()) }).map(drop)
    }

    /// Sets the runtime parameters.
    pub fn set_parameters(&mut self, p: &[f64]) -> Result<(), CallError> {
        check("parameters", p.len(), self.sizes.np)?;
        if p.is_empty() {
            return Ok(());
        }
        // SAFETY: the handle is live and `p` holds the NP numbers the function reads (checked above).
        self.status(unsafe { (self.api.set_parameters)(self.h(), p.as_ptr()) }).map(drop)
    }

    /// The runtime parameters in use.
    pub fn parameters(&self) -> Vec<f64> {
        let mut p = vec![0.0; self.sizes.np];
        if !p.is_empty() {
            // SAFETY: the handle is live and `p` has room for the NP numbers the function writes.
            unsafe { (self.api.parameters)(self.h(), p.as_mut_ptr()) };
        }
        p
    }

    /// Residual weights in the generated flat layout.
    pub fn set_weights(&mut self, flat: &[f64]) -> Result<(), CallError> {
        // The library checks the count itself (and refuses for a model without residual).
        // SAFETY: the handle is live and the function reads exactly `flat.len()` numbers, the length it is given.
        self.status(unsafe { (self.api.set_weights)(self.h(), flat.as_ptr(), flat.len()) }).map(drop)
    }

    /// Residual weights from a safetensors file.
    pub fn load_weights(&mut self, path: &Path) -> Result<(), CallError> {
        let c = CString::new(path.to_string_lossy().as_bytes())
            .map_err(|_| CallError::NulInPath { path: path.to_path_buf() })?;
        // SAFETY: the handle is live and `c` is a NUL-terminated path that outlives the call.
        self.status(unsafe { (self.api.load_weights)(self.h(), c.as_ptr()) }).map(drop)
    }

    /// One control step; writes the command into `u`. Returns the step status
    /// (0 solved; 1-4 the header's fallback statuses).
    pub fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], u: &mut [f64]) -> Result<i32, CallError> {
        let s = self.sizes;
        check("x_ref", x_ref.len(), (s.n + 1) * s.nx)?;
        check("u_ref", u_ref.len(), s.n * s.nu)?;
        check("x_hat", x_hat.len(), s.nx)?;
        check("the command buffer", u.len(), s.nu)?;
        // SAFETY: the handle is live; the references, `x_hat` and the command buffer `u` have the lengths checked above.
        self.status(unsafe {
            (self.api.step)(self.h(), x_ref.as_ptr(), u_ref.as_ptr(), x_hat.as_ptr(), u.as_mut_ptr())
        })
    }

    /// Records the command applied after the step at `x_hat`.
    pub fn applied(&mut self, x_hat: &[f64], u: &[f64]) -> Result<(), CallError> {
        check("x_hat", x_hat.len(), self.sizes.nx)?;
        check("the applied command", u.len(), self.sizes.nu)?;
        // SAFETY: the handle is live; `x_hat` holds NX and `u` NU numbers (checked above).
        self.status(unsafe { (self.api.applied)(self.h(), x_hat.as_ptr(), u.as_ptr()) }).map(drop)
    }

    /// Sets the input applied before the horizon, `u_{-1}` of the input-rate
    /// cost (converged mode; a step sets its own).
    pub fn set_previous_input(&mut self, u: &[f64]) -> Result<(), CallError> {
        check("previous input", u.len(), self.sizes.nu)?;
        // SAFETY: the handle is live; `u` holds NU numbers (checked above).
        self.status(unsafe { (self.api.set_previous_input)(self.h(), u.as_ptr()) }).map(drop)
    }

    /// Sets the references without stepping (converged mode).
    pub fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), CallError> {
        check("x_ref", x_ref.len(), (self.sizes.n + 1) * self.sizes.nx)?;
        check("u_ref", u_ref.len(), self.sizes.n * self.sizes.nu)?;
        // SAFETY: the handle is live; `x_ref` holds (N + 1) NX and `u_ref` N NU numbers (checked above).
        self.status(unsafe { (self.api.set_reference)(self.h(), x_ref.as_ptr(), u_ref.as_ptr()) }).map(drop)
    }

    /// Sets the guess (converged mode).
    pub fn set_guess(&mut self, x: &[f64], u: &[f64]) -> Result<(), CallError> {
        check("the state guess", x.len(), (self.sizes.n + 1) * self.sizes.nx)?;
        check("the input guess", u.len(), self.sizes.n * self.sizes.nu)?;
        // SAFETY: the handle is live; `x` holds (N + 1) NX and `u` N NU numbers (checked above).
        self.status(unsafe { (self.api.set_guess)(self.h(), x.as_ptr(), u.as_ptr()) }).map(drop)
    }

    /// Sets the model's history window until the next step (converged mode,
    /// model steps).
    pub fn set_history(&mut self, h: &[f64]) -> Result<(), CallError> {
        check("the history window", h.len(), self.sizes.history_len)?;
        if h.is_empty() {
            return Ok(());
        }
        // SAFETY: the handle is live and `h` holds the HISTORY_LEN numbers the function reads (checked above).
        self.status(unsafe { (self.api.set_history)(self.h(), h.as_ptr()) }).map(drop)
    }

    /// Sets known per-interval state increments (`N * NX` numbers): the
    /// horizon's model is `x_{k+1} = Phi(x_k, u_k) + o_k` from the next step on
    /// (`runtime::Rti::set_stage_offsets`).
    pub fn set_stage_offsets(&mut self, o: &[f64]) -> Result<(), CallError> {
        check("the stage offsets", o.len(), self.sizes.n * self.sizes.nx)?;
        // SAFETY: the handle is live and `o` holds the N * NX numbers the function reads.
        self.status(unsafe { (self.api.set_stage_offsets)(self.h(), o.as_ptr()) }).map(drop)
    }

    /// Drops the stage offsets.
    pub fn clear_stage_offsets(&mut self) -> Result<(), CallError> {
        // SAFETY: the handle is live; the function reads nothing else.
        self.status(unsafe { (self.api.clear_stage_offsets)(self.h()) }).map(drop)
    }

    /// One SQP iteration without shifting; returns the step status.
    pub fn iterate(&mut self, x_hat: &[f64]) -> Result<i32, CallError> {
        check("x_hat", x_hat.len(), self.sizes.nx)?;
        // SAFETY: the handle is live and `x_hat` holds the NX numbers the function reads (checked above).
        self.status(unsafe { (self.api.iterate)(self.h(), x_hat.as_ptr()) })
    }

    /// The cost's gradient with respect to the inputs at the guess.
    pub fn gradient(&mut self) -> Vec<f64> {
        let mut g = vec![0.0; self.sizes.n * self.sizes.nu];
        // SAFETY: the handle is live and `g` has room for the N NU numbers the function writes.
        unsafe { (self.api.gradient)(self.h(), g.as_mut_ptr()) };
        g
    }

    /// The last plan: states and inputs.
    pub fn plan(&self) -> (Vec<f64>, Vec<f64>) {
        let s = self.sizes;
        let (mut x, mut u) = (vec![0.0; (s.n + 1) * s.nx], vec![0.0; s.n * s.nu]);
        // SAFETY: the handle is live; `x` has room for (N + 1) NX and `u` for N NU numbers.
        unsafe { (self.api.plan)(self.h(), x.as_mut_ptr(), u.as_mut_ptr()) };
        (x, u)
    }

    /// The guess the last step's QP was built around, into `x` and `u`.
    pub fn guess_into(&self, x: &mut [f64], u: &mut [f64]) -> Result<(), CallError> {
        check("the state guess", x.len(), (self.sizes.n + 1) * self.sizes.nx)?;
        check("the input guess", u.len(), self.sizes.n * self.sizes.nu)?;
        // SAFETY: the handle is live; `x` has room for (N + 1) NX and `u` for N NU numbers (checked above).
        self.status(unsafe { (self.api.guess)(self.h(), x.as_mut_ptr(), u.as_mut_ptr()) }).map(drop)
    }

    /// The window the next step's residual sees, into `h`.
    pub fn history_into(&self, h: &mut [f64]) -> Result<(), CallError> {
        check("the history window", h.len(), self.sizes.history_len)?;
        if h.is_empty() {
            return Ok(());
        }
        // SAFETY: the handle is live and `h` has room for the HISTORY_LEN numbers the function writes (checked above).
        self.status(unsafe { (self.api.history)(self.h(), h.as_mut_ptr()) }).map(drop)
    }

    /// Steps taken and steps that fell back.
    pub fn counters(&self) -> (u64, u64) {
        let (mut steps, mut fallbacks) = (0, 0);
        // SAFETY: the handle is live and both pointers are to locals that outlive the call.
        unsafe { (self.api.counters)(self.h(), &mut steps, &mut fallbacks) };
        (steps, fallbacks)
    }

    /// The last step's preparation and feedback times.
    pub fn last_times(&self) -> (std::time::Duration, std::time::Duration) {
        let (mut p, mut f) = (0.0, 0.0);
        // SAFETY: the handle is live and both pointers are to locals that outlive the call.
        unsafe { (self.api.last_times)(self.h(), &mut p, &mut f) };
        (std::time::Duration::from_secs_f64(p.max(0.0)), std::time::Duration::from_secs_f64(f.max(0.0)))
    }

    /// One RK4 step of the model with its parameters, weights and history
    /// window (the last step's, or as set).
    pub fn model_step(&self, q: &[f64], f: &[f64], q_next: &mut [f64]) -> Result<(), CallError> {
        check("q", q.len(), self.sizes.nx)?;
        check("f", f.len(), self.sizes.nu)?;
        check("q_next", q_next.len(), self.sizes.nx)?;
        // SAFETY: the handle is live; `q` holds NX, `f` NU numbers and `q_next` has room for NX (checked above).
        self.status(unsafe { (self.api.model_step)(self.h(), q.as_ptr(), f.as_ptr(), q_next.as_mut_ptr()) }).map(drop)
    }

    /// [`LoadedSolver::model_step`] with the sensitivities `a` (`NX * NX`) and `b` (`NX * NU`).
    pub fn model_step_jac(
        &self,
        q: &[f64],
        f: &[f64],
        q_next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<(), CallError> {
        let (nx, nu) = (self.sizes.nx, self.sizes.nu);
        check("q", q.len(), nx)?;
        check("f", f.len(), nu)?;
        check("q_next", q_next.len(), nx)?;
        check("a", a.len(), nx * nx)?;
        check("b", b.len(), nx * nu)?;
        let h = self.h();
        // SAFETY: the handle is live; `q`, `f` and the outputs `q_next`, `a` (NX x NX) and `b` (NX x NU) have the lengths checked above.
        self.status(unsafe {
            (self.api.model_step_jac)(h, q.as_ptr(), f.as_ptr(), q_next.as_mut_ptr(), a.as_mut_ptr(), b.as_mut_ptr())
        })
        .map(drop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_keep_the_header_codes_and_the_library_words() {
        for status in -7..0 {
            assert_eq!(Refusal::from_status(status).status(), status);
        }
        let weights = CallError::Refused { status: Refusal::from_status(-3), reason: "weights needs 10".into() };
        assert_eq!(weights.to_string(), "weights needs 10");
        assert!(weights.is_user_error());
        let silent = CallError::Refused { status: Refusal::Internal, reason: String::new() };
        assert_eq!(silent.to_string(), "refused with status -5");
        assert!(!silent.is_user_error());
        let e = check("x_hat", 5, 6).unwrap_err();
        assert!(matches!(e, CallError::Length { what: "x_hat", expected: 6, found: 5 }));
        assert_eq!(e.to_string(), "x_hat needs 6 numbers, found 5");
        assert!(!e.is_user_error());
    }
}
