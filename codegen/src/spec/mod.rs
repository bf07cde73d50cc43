//! The solver spec: `asv.toml` read, checked and turned into plain values.
//!
//! [`Spec::parse`] is the only way in. It deserialises the file into the
//! mirror structs of [`raw`], then validates every value, collecting all
//! problems with their positions instead of stopping at the first, and
//! returns either a [`Spec`] that later stages can trust or the errors.

mod raw;

use crate::diagnostics::{Diagnostic, SourceErrors};
use crate::expr::{self, Expr};
use crate::graph::{Graph, VarId};
use raw::*;
use std::ops::Range;
use toml::Spanned;

/// Names of the six states, in state-vector order (eq. 7).
pub const STATE_NAMES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];

/// A body-frame degree of freedom: where a force or a residual output acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Axis {
    /// Forward force X, acting on `u`.
    Surge,
    /// Lateral force Y, acting on `v`.
    Sway,
    /// Yaw moment N, acting on `r`.
    Yaw,
}

impl Axis {
    /// All three, in velocity order.
    pub const ALL: [Axis; 3] = [Axis::Surge, Axis::Sway, Axis::Yaw];

    /// Row in the velocity vector `[u, v, r]`.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The spelling used in `asv.toml`.
    pub fn name(self) -> &'static str {
        ["surge", "sway", "yaw"][self as usize]
    }

    fn parse(s: &str) -> Option<Axis> {
        Axis::ALL.into_iter().find(|a| a.name() == s)
    }
}

/// How the thrusters were described.
#[derive(Clone, Debug, PartialEq)]
pub enum ThrusterLayout {
    /// The paper's four fixed thrusters (eq. 2) with arms `a` and `b`.
    Paper {
        /// Distance between the transverse thrusters, m.
        a: f64,
        /// Distance between the longitudinal thrusters, m.
        b: f64,
    },
    /// An explicit 3 x K allocation matrix.
    Matrix,
}

/// An extra body-frame force or moment term (`[[vehicle.force]]`).
#[derive(Clone, Debug)]
pub struct Force {
    /// The axis it acts on.
    pub axis: Axis,
    /// The expression as written.
    pub source: String,
    /// The parsed expression (names already checked).
    pub expr: Expr,
    /// A label for documentation, e.g. which identification produced it.
    pub label: Option<String>,
}

/// A named runtime parameter (`[parameters]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    /// Its name, usable in expressions.
    pub name: String,
    /// Value used when the caller has none.
    pub default: f64,
    /// What it means.
    pub doc: Option<String>,
    /// Its unit, for documentation.
    pub unit: Option<String>,
}

/// Activation function of the residual MLP's hidden layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    /// Hyperbolic tangent (the paper's).
    Tanh,
}

impl Activation {
    /// The spelling used in `asv.toml`.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Tanh => "tanh",
        }
    }
}

/// The MLP residual structure of section IV-A.
#[derive(Clone, Debug, PartialEq)]
pub struct Residual {
    /// History length in seconds, as written.
    pub history_seconds: f64,
    /// Past samples fed besides the newest one: `history_seconds / dt`.
    pub history_samples: usize,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Hidden-layer activation.
    pub activation: Activation,
    /// Per-sample features, as indices into `[q; u]` (states 0..6, inputs 6..).
    pub features: Vec<usize>,
    /// The acceleration rows the outputs are added to, in output order.
    pub outputs: Vec<Axis>,
}

impl Residual {
    /// Number of MLP inputs: features times (newest sample + history).
    pub fn inputs(&self) -> usize {
        self.features.len() * (self.history_samples + 1)
    }
}

/// The largest MLP the generator accepts: its weights live in one fixed-size
/// struct (8 MB at this size), which callers must be able to hold.
pub const MAX_RESIDUAL_WEIGHTS: usize = 1 << 20;

/// Number of weights and biases of the residual MLP.
pub fn residual_weight_count(r: &Residual) -> usize {
    let mut sizes = vec![r.inputs()];
    sizes.extend(&r.hidden);
    sizes.push(r.outputs.len());
    sizes.windows(2).map(|w| w[1] * (w[0] + 1)).sum()
}

/// Optional soft state bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct StateBounds {
    /// Lower bounds (may be -inf).
    pub lower: [f64; 6],
    /// Upper bounds (may be +inf).
    pub upper: [f64; 6],
    /// Weight of the slack penalty that keeps the QP feasible.
    pub penalty: f64,
}

/// The QP solver of the real-time iteration (`solver.qp`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpSolver {
    /// The active-set method on the Riccati recursion (input bounds only).
    ActiveSet,
    /// Clarabel on the dense condensed QP.
    Clarabel,
}

impl QpSolver {
    /// The spelling used in `asv.toml`.
    pub fn name(self) -> &'static str {
        match self {
            QpSolver::ActiveSet => "active_set",
            QpSolver::Clarabel => "clarabel",
        }
    }
}

/// A validated spec.
#[derive(Clone, Debug)]
pub struct Spec {
    /// Crate and solver name.
    pub name: String,
    /// Prediction steps N.
    pub horizon: usize,
    /// Control period, s.
    pub dt: f64,
    /// RK4 steps per control period.
    pub substeps: usize,
    /// The QP solver the runtime uses by default.
    pub qp: QpSolver,
    /// Mass and inertia matrix M (rigid body plus added mass), symmetric positive definite.
    pub mass: [[f64; 3]; 3],
    /// Linear damping diagonal.
    pub damping: [f64; 3],
    /// Quadratic damping diagonal (|u|u, |v|v, |r|r).
    pub damping_quadratic: [f64; 3],
    /// Thruster allocation matrix B, 3 rows of K columns.
    pub thrust_matrix: [Vec<f64>; 3],
    /// How the thrusters were described.
    pub thruster_layout: ThrusterLayout,
    /// Extra force terms.
    pub forces: Vec<Force>,
    /// Runtime parameters, in file order.
    pub parameters: Vec<Parameter>,
    /// Stage state weights (eq. 20).
    pub weight_state: [f64; 6],
    /// Stage input weights (eq. 21).
    pub weight_input: Vec<f64>,
    /// Terminal state weights (eq. 22).
    pub weight_terminal: [f64; 6],
    /// Input lower bounds.
    pub input_lower: Vec<f64>,
    /// Input upper bounds.
    pub input_upper: Vec<f64>,
    /// Optional soft state bounds.
    pub state_bounds: Option<StateBounds>,
    /// The MLP residual, if any.
    pub residual: Option<Residual>,
    /// File name the spec came from (no directories, for reproducible output).
    pub source_name: String,
    /// FNV-1a hash of the spec file's bytes.
    pub source_hash: u64,
    /// Hash of what the generated solver's behaviour depends on ([`Spec::semantic_hash`]):
    /// comments, formatting, key order and documentation strings do not change it.
    pub semantic_hash: u64,
}

impl Spec {
    /// FNV-1a of [`Spec::canonical`]: equal for specs whose generated solvers
    /// compute the same thing, whatever their comments, formatting, key order,
    /// number spelling (`4` or `4.0`) or documentation strings.
    pub fn semantic_hash(&self) -> u64 {
        fnv1a(self.canonical().as_bytes())
    }

    /// The spec's content as one canonical text: every value the generated code
    /// depends on, numbers by their bits, expressions without their spacing.
    pub fn canonical(&self) -> String {
        use std::fmt::Write;
        let num = |v: f64| format!("{:016x}", v.to_bits());
        let nums = |v: &[f64]| v.iter().map(|&x| num(x)).collect::<Vec<_>>().join(",");
        let mut c = String::new();
        let _ = write!(
            c,
            "name={};N={};dt={};substeps={};qp={};",
            self.name,
            self.horizon,
            num(self.dt),
            self.substeps,
            self.qp.name()
        );
        let _ = write!(
            c,
            "M={};D={};Dq={};",
            nums(self.mass.as_flattened()),
            nums(&self.damping),
            nums(&self.damping_quadratic)
        );
        let _ = write!(
            c,
            "B={}|{}|{};",
            nums(&self.thrust_matrix[0]),
            nums(&self.thrust_matrix[1]),
            nums(&self.thrust_matrix[2])
        );
        match self.thruster_layout {
            ThrusterLayout::Paper { a, b } => {
                let _ = write!(c, "layout=paper({},{});", num(a), num(b));
            }
            ThrusterLayout::Matrix => c.push_str("layout=matrix;"),
        }
        for f in &self.forces {
            let _ = write!(c, "force[{}]={};", f.axis.name(), canonical_expr(&f.expr));
        }
        for p in &self.parameters {
            let _ = write!(c, "param[{}]={};", p.name, num(p.default));
        }
        let _ = write!(
            c,
            "Q={};R={};QN={};",
            nums(&self.weight_state),
            nums(&self.weight_input),
            nums(&self.weight_terminal)
        );
        let _ = write!(c, "lower={};upper={};", nums(&self.input_lower), nums(&self.input_upper));
        if let Some(b) = &self.state_bounds {
            let _ = write!(c, "state_bounds={}|{}|{};", nums(&b.lower), nums(&b.upper), num(b.penalty));
        }
        if let Some(r) = &self.residual {
            let feats = r.features.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(",");
            let outs = r.outputs.iter().map(|a| a.name()).collect::<Vec<_>>().join(",");
            let hidden = r.hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join(",");
            let _ = write!(
                c,
                "residual=history{}:hidden{}:{}:features{}:outputs{};",
                r.history_samples,
                hidden,
                r.activation.name(),
                feats,
                outs
            );
        }
        c
    }

    /// Number of inputs (thrusters).
    pub fn nu(&self) -> usize {
        self.thrust_matrix[0].len()
    }

    /// Input names `f1 .. fK`.
    pub fn input_names(&self) -> Vec<String> {
        (1..=self.nu()).map(|i| format!("f{i}")).collect()
    }

    /// Every name an expression may use, with its variable in the model graph:
    /// states 0..6, inputs 6..6+K, parameters after.
    pub fn variable_names(&self) -> Vec<(String, VarId)> {
        variable_names(self.nu(), self.parameters.iter().map(|p| p.name.as_str()))
    }

    /// Whether M is diagonal.
    pub fn mass_is_diagonal(&self) -> bool {
        (0..3).all(|i| (0..3).all(|j| i == j || self.mass[i][j] == 0.0))
    }

    /// Parses and validates a spec. `file` names it in errors.
    pub fn parse(src: &str, file: &str) -> Result<Spec, SourceErrors> {
        let fail = |diagnostics| SourceErrors { file: file.to_string(), src: src.to_string(), diagnostics };
        let raw: RawSpec = toml::from_str(src).map_err(|e| fail(vec![toml_error(&e)]))?;
        let mut v = Validator { src, errors: Vec::new() };
        let spec = v.spec(raw, file);
        if v.errors.is_empty() {
            Ok(spec)
        } else {
            v.errors.sort_by_key(|d| d.span.start);
            Err(fail(v.errors))
        }
    }
}

impl Spec {
    fn with_semantic_hash(mut self) -> Spec {
        self.semantic_hash = self.semantic_hash();
        self
    }
}

/// An expression as canonical text: the structure, without spacing or offsets.
fn canonical_expr(e: &Expr) -> String {
    match e {
        Expr::Number(v) => format!("#{:016x}", v.to_bits()),
        Expr::Name(n, _) => n.clone(),
        Expr::Call(f, _, args) => format!("{f}({})", args.iter().map(canonical_expr).collect::<Vec<_>>().join(",")),
        Expr::Neg(a) => format!("neg({})", canonical_expr(a)),
        Expr::Binary(op, a, b) => format!("{op:?}({},{})", canonical_expr(a), canonical_expr(b)),
    }
}

fn variable_names<'a>(nu: usize, params: impl Iterator<Item = &'a str>) -> Vec<(String, VarId)> {
    let mut names: Vec<String> = STATE_NAMES.iter().map(|s| s.to_string()).collect();
    names.extend((1..=nu).map(|i| format!("f{i}")));
    names.extend(params.map(str::to_string));
    names.into_iter().enumerate().map(|(i, n)| (n, VarId(i as u32))).collect()
}

/// FNV-1a, 64 bit: a stable hash that needs no dependency.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Turns a toml/serde error into a diagnostic, adding the closest valid key
/// to unknown-field errors.
fn toml_error(e: &toml::de::Error) -> Diagnostic {
    let span = e.span().unwrap_or(0..0);
    let msg = e.message().trim().to_string();
    if let Some(rest) = msg.strip_prefix("unknown field `") {
        if let Some((name, tail)) = rest.split_once('`') {
            let expected: Vec<&str> = tail.split('`').skip(1).step_by(2).collect();
            let mut d = Diagnostic::new(format!("unknown key `{name}`"), span);
            let list = expected.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ");
            d.help = Some(match expr::closest(name, expected.iter().copied()) {
                Some(c) => format!("did you mean `{c}`? Valid keys here: {list}"),
                None => format!("valid keys here: {list}"),
            });
            return d;
        }
    }
    if let Some(rest) = msg.strip_prefix("missing field `") {
        if let Some((name, _)) = rest.split_once('`') {
            return Diagnostic::new(format!("missing key `{name}`"), span)
                .with_help(format!("add `{name} = ...`; every key is described in the README's spec reference"));
        }
    }
    // serde names Rust types; spec authors think in TOML's.
    let msg = msg
        .replace("expected i64", "expected an integer")
        .replace("expected f64", "expected a number")
        .replace("expected a sequence", "expected an array")
        .replace("invalid type: ", "wrong type: ");
    Diagnostic::new(msg, span)
}

struct Validator<'s> {
    src: &'s str,
    errors: Vec<Diagnostic>,
}

impl Validator<'_> {
    fn err(&mut self, span: Range<usize>, msg: impl Into<String>) {
        self.errors.push(Diagnostic::new(msg, span));
    }

    fn err_help(&mut self, span: Range<usize>, msg: impl Into<String>, help: impl Into<String>) {
        self.errors.push(Diagnostic::new(msg, span).with_help(help));
    }

    /// A vector of exactly `n` finite numbers; reports and pads with zeros otherwise.
    fn vector(&mut self, v: &Vector, n: usize, what: &str) -> Vec<f64> {
        let values = v.get_ref();
        if values.len() != n {
            self.err(v.span(), format!("{what} needs {n} numbers, found {}", values.len()));
        }
        let mut out = vec![0.0; n];
        for (i, x) in values.iter().take(n).enumerate() {
            if !x.get_ref().is_finite() {
                self.err(x.span(), format!("{what}[{i}] must be a finite number"));
            }
            out[i] = *x.get_ref();
        }
        out
    }

    fn three(&mut self, v: &Vector, what: &str) -> [f64; 3] {
        let x = self.vector(v, 3, what);
        [x[0], x[1], x[2]]
    }

    fn six(&mut self, v: &Vector, what: &str) -> [f64; 6] {
        let x = self.vector(v, 6, what);
        [x[0], x[1], x[2], x[3], x[4], x[5]]
    }

    /// Inputs without weight must each move the vessel in their own way: if
    /// the thrust matrix's columns of the zero-weight inputs are dependent
    /// (e.g. all four at zero with four thrusters on three degrees of freedom),
    /// a combination of them changes neither the states nor the cost, and the
    /// QP's Hessian `2 (Gamma' Q Gamma + R)` is singular at every step.
    fn check_zero_input_weights(&mut self, v: &Vector, weights: &[f64], thrust: &[Vec<f64>]) {
        let zero: Vec<usize> = (0..weights.len()).filter(|&i| weights[i] == 0.0).collect();
        if zero.is_empty() || thrust.iter().any(|row| row.len() != weights.len()) {
            return;
        }
        // Gram-Schmidt on the columns, relative tolerance.
        let mut basis: Vec<Vec<f64>> = Vec::new();
        let mut dependent = false;
        for &i in &zero {
            let mut c: Vec<f64> = thrust.iter().map(|row| row[i]).collect();
            let norm0 = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            for b in &basis {
                let d: f64 = c.iter().zip(b).map(|(x, y)| x * y).sum();
                c.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
            }
            let norm = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(norm > 1e-9 * norm0.max(f64::MIN_POSITIVE)) {
                dependent = true;
                break;
            }
            basis.push(c.iter().map(|x| x / norm).collect());
        }
        if dependent {
            let names: Vec<String> = zero.iter().map(|i| format!("f{}", i + 1)).collect();
            self.err_help(
                v.span(),
                format!(
                    "cost.input: {} {} no weight, and {} of the thrust matrix are dependent: a combination of \
                     them moves nothing and costs nothing, so the QP's Hessian is singular",
                    names.join(", "),
                    if names.len() == 1 { "has" } else { "have" },
                    if names.len() == 1 { "its column" } else { "their columns" },
                ),
                "give every input a positive weight (even 1e-3 makes the Hessian positive definite)",
            );
        }
    }

    fn nonnegative(&mut self, v: &Vector, values: &[f64], what: &str) {
        for (i, x) in v.get_ref().iter().enumerate().take(values.len()) {
            if *x.get_ref() < 0.0 {
                self.err(
                    x.span(),
                    format!("{what}[{i}] = {} is negative; weights and damping must be >= 0", x.get_ref()),
                );
            }
        }
    }

    fn matrix(&mut self, m: &Matrix, rows: usize, cols: Option<usize>, what: &str) -> Vec<Vec<f64>> {
        let r = m.get_ref();
        if r.len() != rows {
            self.err(m.span(), format!("{what} needs {rows} rows, found {}", r.len()));
        }
        let cols = cols.or_else(|| r.first().map(|row| row.get_ref().len())).unwrap_or(0);
        r.iter().take(rows).enumerate().map(|(i, row)| self.vector(row, cols, &format!("{what} row {i}"))).collect()
    }

    /// Points into a string value at a byte offset of its contents, when the
    /// TOML text of the string is the string itself (no escapes).
    fn inner_span(&self, s: &Spanned<String>, offset: usize, len: usize) -> Range<usize> {
        let span = s.span();
        let text = &self.src[span.clone()];
        let quote = if text.starts_with("\"\"\"") || text.starts_with("'''") { 3 } else { 1 };
        let inner = text.get(quote..text.len().saturating_sub(quote)).unwrap_or("");
        if inner == s.get_ref() {
            let start = span.start + quote + offset;
            start..start + len
        } else {
            span
        }
    }

    fn spec(&mut self, raw: RawSpec, file: &str) -> Spec {
        // [solver]
        let solver = raw.solver.get_ref();
        let name = solver.name.get_ref().clone();
        if !is_crate_ident(&name) {
            self.err_help(
                solver.name.span(),
                format!("solver name `{name}` is not usable as a crate name"),
                "use lowercase letters, digits and `_`, starting with a letter, e.g. `asv`",
            );
        }
        let horizon = *solver.horizon.get_ref();
        if horizon < 1 {
            self.err_help(
                solver.horizon.span(),
                format!("horizon must be at least 1, found {horizon}"),
                "the paper uses N = 40",
            );
        } else if horizon > 1000 {
            self.err(solver.horizon.span(), format!("horizon {horizon} is larger than the supported 1000 steps"));
        }
        let dt = *solver.dt.get_ref();
        if !(dt.is_finite() && dt > 0.0) {
            self.err_help(
                solver.dt.span(),
                format!("dt must be a positive number of seconds, found {dt}"),
                "the paper uses dt = 0.1",
            );
        }
        if let Some(i) = &solver.integrator {
            if i.get_ref() != "rk4" {
                self.err_help(
                    i.span(),
                    format!("unknown integrator `{}`", i.get_ref()),
                    "the supported integrator is \"rk4\"",
                );
            }
        }
        let substeps = solver.substeps.as_ref().map_or(1, |s| *s.get_ref());
        if let Some(s) = &solver.substeps {
            if !(1..=100).contains(s.get_ref()) {
                self.err(s.span(), format!("substeps must be between 1 and 100, found {}", s.get_ref()));
            }
        }

        // [vehicle]
        let vehicle = raw.vehicle.get_ref();
        let mut mass = [[0.0; 3]; 3];
        match (&vehicle.mass, &vehicle.mass_matrix) {
            (Some(_), Some(mm)) => self.err_help(
                mm.span(),
                "give either `mass` (the diagonal) or `mass_matrix` (the full matrix), not both",
                "remove one of the two keys",
            ),
            (None, None) => self.err_help(
                raw.vehicle.span().start..raw.vehicle.span().start + 9,
                "[vehicle] needs `mass = [m11, m22, m33]` or `mass_matrix = [[...], [...], [...]]`",
                "the paper's controller model has mass = [18.0, 36.0, 2.25]",
            ),
            (Some(m), None) => {
                let d = self.three(m, "mass");
                for (i, x) in m.get_ref().iter().enumerate().take(3) {
                    let v = *x.get_ref();
                    if v.is_finite() && !(v.is_normal() && v > 0.0) {
                        self.err(x.span(), format!("mass[{i}] must be positive, found {v}"));
                    }
                }
                for i in 0..3 {
                    mass[i][i] = d[i];
                }
            }
            (None, Some(mm)) => {
                let rows = self.matrix(mm, 3, Some(3), "mass_matrix");
                if rows.len() == 3 {
                    for i in 0..3 {
                        mass[i].copy_from_slice(&rows[i]);
                    }
                    let symmetric = (0..3).all(|i| (0..3).all(|j| mass[i][j] == mass[j][i]));
                    if !symmetric {
                        self.err_help(
                            mm.span(),
                            "mass_matrix must be symmetric",
                            "added-mass coupling enters both M[i][j] and M[j][i] with the same value",
                        );
                    } else if cholesky3(&mass).is_none() {
                        self.err_help(
                            mm.span(),
                            "mass_matrix is not positive definite",
                            "the diagonal must dominate the coupling terms; check signs and units (kg, kg m, kg m^2)",
                        );
                    } else if !well_conditioned(&mass) {
                        self.err(
                            mm.span(),
                            "mass_matrix is too close to singular to invert reliably (condition number above 1e12)",
                        );
                    }
                }
            }
        }
        let damping = self.three(&vehicle.damping, "damping");
        self.nonnegative(&vehicle.damping, &damping, "damping");
        let damping_quadratic = match &vehicle.damping_quadratic {
            Some(q) => {
                let d = self.three(q, "damping_quadratic");
                self.nonnegative(q, &d, "damping_quadratic");
                d
            }
            None => [0.0; 3],
        };

        let th = vehicle.thrusters.get_ref();
        let (thrust_matrix, thruster_layout) = match (&th.a, &th.b, &th.matrix) {
            (Some(a), Some(b), None) => {
                for (x, n) in [(a, "a"), (b, "b")] {
                    if !(x.get_ref().is_finite() && *x.get_ref() > 0.0) {
                        self.err(
                            x.span(),
                            format!(
                                "thruster distance `{n}` must be a positive length in metres, found {}",
                                x.get_ref()
                            ),
                        );
                    }
                }
                let (a, b) = (*a.get_ref(), *b.get_ref());
                (
                    [vec![1.0, 1.0, 0.0, 0.0], vec![0.0, 0.0, 1.0, 1.0], vec![a / 2.0, -a / 2.0, b / 2.0, -b / 2.0]],
                    ThrusterLayout::Paper { a, b },
                )
            }
            (None, None, Some(m)) => {
                let rows = self.matrix(m, 3, None, "thrusters.matrix");
                let k = rows.first().map_or(0, Vec::len);
                if k == 0 || k > 16 {
                    self.err(
                        m.span(),
                        format!("thrusters.matrix needs between 1 and 16 columns (one per thruster), found {k}"),
                    );
                }
                let mut rows = rows.into_iter();
                let mut next = || rows.next().unwrap_or_else(|| vec![0.0; k]);
                ([next(), next(), next()], ThrusterLayout::Matrix)
            }
            _ => {
                self.err_help(
                    vehicle.thrusters.span(),
                    "[vehicle.thrusters] needs either both `a` and `b` (the paper's four thrusters) or `matrix` (3 x K)",
                    "the paper's vessel: a = 0.45, b = 0.90",
                );
                ([vec![0.0; 4], vec![0.0; 4], vec![0.0; 4]], ThrusterLayout::Matrix)
            }
        };
        let nu = thrust_matrix[0].len();

        // [parameters]
        let mut parameters = Vec::new();
        let reserved: Vec<String> = variable_names(nu, std::iter::empty()).into_iter().map(|(n, _)| n).collect();
        for (key, p) in &raw.parameters {
            let pname = key.get_ref();
            if !is_ident(pname) || pname == "_" {
                self.err(key.span(), format!("parameter name `{pname}` must be an identifier (letters, digits, `_`)"));
            } else if reserved.iter().any(|r| r == pname)
                || expr::FUNCTIONS.iter().any(|(f, _)| f == pname)
                || expr::CONSTANTS.iter().any(|(c, _)| c == pname)
            {
                self.err(
                    key.span(),
                    format!("parameter name `{pname}` is already a state, input, function or constant name"),
                );
            } else if is_generated_name(pname) {
                self.err_help(
                    key.span(),
                    format!("parameter name `{pname}` is reserved: the generated code uses it"),
                    "rename it; reserved are Rust keywords, q, f, p, qdot, jac_q, jac_f, param, pow, powi, and t0, t1, ...",
                );
            } else if let Some(other) =
                parameters.iter().find(|o: &&Parameter| o.name.to_uppercase() == pname.to_uppercase())
            {
                self.err(
                    key.span(),
                    format!(
                        "parameter `{pname}` and `{}` differ only in case; their constants would clash",
                        other.name
                    ),
                );
            }
            let p = p.get_ref();
            let default = p.default.as_ref().map_or(0.0, |d| *d.get_ref());
            if let Some(d) = &p.default {
                if !d.get_ref().is_finite() {
                    self.err(d.span(), format!("default of parameter `{pname}` must be finite"));
                }
            }
            parameters.push(Parameter { name: pname.clone(), default, doc: p.doc.clone(), unit: p.unit.clone() });
        }
        let names = variable_names(nu, parameters.iter().map(|p| p.name.as_str()));

        // [[vehicle.force]]
        let mut forces = Vec::new();
        for f in &vehicle.force {
            let f = f.get_ref();
            let axis = match Axis::parse(f.axis.get_ref()) {
                Some(a) => a,
                None => {
                    self.err_help(
                        f.axis.span(),
                        format!("unknown axis `{}`", f.axis.get_ref()),
                        "axis is one of \"surge\", \"sway\", \"yaw\"",
                    );
                    Axis::Surge
                }
            };
            let parsed = expr::parse(f.expr.get_ref()).and_then(|e| {
                let mut scratch = Graph::new();
                expr::lower(&e, &mut scratch, &names).map(|_| e)
            });
            match parsed {
                Ok(e) => forces.push(Force { axis, source: f.expr.get_ref().clone(), expr: e, label: f.label.clone() }),
                Err(e) => {
                    let span = self.inner_span(&f.expr, e.offset, e.len);
                    let d = Diagnostic { message: format!("in force expression: {}", e.message), span, help: e.help };
                    self.errors.push(d);
                }
            }
        }

        // [cost]
        let cost = raw.cost.get_ref();
        let weight_state = self.six(&cost.state, "cost.state");
        self.nonnegative(&cost.state, &weight_state, "cost.state");
        let weight_input = self.vector(&cost.input, nu, "cost.input");
        self.nonnegative(&cost.input, &weight_input, "cost.input");
        let weight_terminal = self.six(&cost.terminal, "cost.terminal");
        self.nonnegative(&cost.terminal, &weight_terminal, "cost.terminal");
        self.check_zero_input_weights(&cost.input, &weight_input, &thrust_matrix);
        // [bounds]
        let bounds = raw.bounds.get_ref();
        let ib = bounds.input.get_ref();
        let input_lower = self.vector(&ib.lower, nu, "bounds.input.lower");
        let input_upper = self.vector(&ib.upper, nu, "bounds.input.upper");
        for i in 0..nu {
            if input_lower[i] > input_upper[i] {
                let span = ib.lower.get_ref().get(i).map_or(ib.lower.span(), |x| x.span());
                self.err(
                    span,
                    format!("bounds.input.lower[{i}] = {} exceeds upper = {}", input_lower[i], input_upper[i]),
                );
            }
        }
        let state_bounds = bounds.state.as_ref().map(|sb| {
            let sb = sb.get_ref();
            let lower = self.bound_six(&sb.lower, "bounds.state.lower");
            let upper = self.bound_six(&sb.upper, "bounds.state.upper");
            for i in 0..6 {
                if lower[i] > upper[i] {
                    let span = sb.lower.get_ref().get(i).map_or(sb.lower.span(), |x| x.span());
                    self.err(span, format!("bounds.state.lower[{i}] = {} exceeds upper = {}", lower[i], upper[i]));
                }
            }
            let penalty = sb.penalty.as_ref().map_or(1e3, |p| *p.get_ref());
            if let Some(p) = &sb.penalty {
                if !(p.get_ref().is_finite() && *p.get_ref() > 0.0) {
                    self.err(p.span(), format!("bounds.state.penalty must be positive, found {}", p.get_ref()));
                }
            }
            StateBounds { lower, upper, penalty }
        });

        let qp = match solver.qp.as_ref().map(|q| (q.get_ref().as_str(), q.span())) {
            None | Some(("active_set", _)) => {
                if let (Some(q), Some(_)) = (&solver.qp, &state_bounds) {
                    self.err_help(
                        q.span(),
                        "the active-set QP solver handles input bounds only, and this spec has [bounds.state]",
                        "use qp = \"clarabel\"",
                    );
                }
                if solver.qp.is_none() && state_bounds.is_some() {
                    QpSolver::Clarabel
                } else {
                    QpSolver::ActiveSet
                }
            }
            Some(("clarabel", _)) => QpSolver::Clarabel,
            Some((other, span)) => {
                self.err_help(
                    span,
                    format!("unknown QP solver `{other}`"),
                    "qp is \"active_set\" (the fast path) or \"clarabel\"",
                );
                QpSolver::ActiveSet
            }
        };

        // [residual]
        let residual = raw.residual.as_ref().map(|r| self.residual(r.get_ref(), dt, nu));

        Spec {
            name,
            horizon: horizon.max(0) as usize,
            dt,
            substeps: substeps.max(1) as usize,
            qp,
            mass,
            damping,
            damping_quadratic,
            thrust_matrix,
            thruster_layout,
            forces,
            parameters,
            weight_state,
            weight_input,
            weight_terminal,
            input_lower,
            input_upper,
            state_bounds,
            residual,
            source_name: std::path::Path::new(file)
                .file_name()
                .map_or_else(|| file.to_string(), |f| f.to_string_lossy().into_owned()),
            source_hash: fnv1a(self.src.as_bytes()),
            semantic_hash: 0,
        }
        .with_semantic_hash()
    }

    /// Six bounds, each finite or infinite but not NaN.
    fn bound_six(&mut self, v: &Vector, what: &str) -> [f64; 6] {
        let values = v.get_ref();
        if values.len() != 6 {
            self.err(v.span(), format!("{what} needs 6 numbers (x, y, psi, u, v, r), found {}", values.len()));
        }
        let mut out = [0.0; 6];
        for (i, x) in values.iter().take(6).enumerate() {
            if x.get_ref().is_nan() {
                self.err(x.span(), format!("{what}[{i}] is nan; use inf or -inf for an unbounded state"));
            }
            out[i] = *x.get_ref();
        }
        out
    }

    fn residual(&mut self, r: &RawResidual, dt: f64, nu: usize) -> Residual {
        let history_seconds = *r.history.get_ref();
        let mut history_samples = 0;
        if !(history_seconds.is_finite() && history_seconds >= 0.0) {
            self.err(
                r.history.span(),
                format!("residual.history must be a non-negative number of seconds, found {history_seconds}"),
            );
        } else if dt > 0.0 {
            let n = history_seconds / dt;
            if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                self.err_help(
                    r.history.span(),
                    format!(
                        "residual.history = {history_seconds} s is not a whole number of control periods (dt = {dt} s)"
                    ),
                    format!("use {} s or {} s", tidy(n.floor() * dt), tidy(n.ceil() * dt)),
                );
            } else if n.round() > 1000.0 {
                self.err(r.history.span(), "residual.history spans more than 1000 samples");
            } else {
                history_samples = n.round() as usize;
            }
        }
        let mut hidden = Vec::new();
        if r.hidden.get_ref().is_empty() {
            self.err_help(
                r.hidden.span(),
                "residual.hidden needs at least one hidden layer",
                "the paper uses hidden = [64, 64]",
            );
        }
        for h in r.hidden.get_ref() {
            if !(1..=4096).contains(h.get_ref()) {
                self.err(h.span(), format!("hidden layer width must be between 1 and 4096, found {}", h.get_ref()));
            }
            hidden.push((*h.get_ref()).clamp(1, 4096) as usize);
        }
        let activation = match r.activation.as_ref().map(|a| a.get_ref().as_str()) {
            None | Some("tanh") => Activation::Tanh,
            Some(other) => {
                let a = r.activation.as_ref().map(|a| a.span()).unwrap_or(0..0);
                self.err_help(
                    a,
                    format!("unknown activation `{other}`"),
                    "the supported activation is \"tanh\" (section IV-A)",
                );
                Activation::Tanh
            }
        };
        let names: Vec<String> = variable_names(nu, std::iter::empty()).into_iter().map(|(n, _)| n).collect();
        let features = match &r.features {
            None => {
                let mut f = vec![3, 4, 5];
                f.extend(6..6 + nu);
                f
            }
            Some(list) => {
                if list.get_ref().is_empty() {
                    self.err(list.span(), "residual.features needs at least one name");
                }
                let mut out = Vec::new();
                for f in list.get_ref() {
                    match names.iter().position(|n| n == f.get_ref()) {
                        Some(i) if out.contains(&i) => {
                            self.err(f.span(), format!("feature `{}` is listed twice", f.get_ref()))
                        }
                        Some(i) => out.push(i),
                        None => {
                            let help = match expr::closest(f.get_ref(), names.iter().map(String::as_str)) {
                                Some(c) => format!(
                                    "did you mean `{c}`? Features are state or input names: {}",
                                    names.join(", ")
                                ),
                                None => format!("features are state or input names: {}", names.join(", ")),
                            };
                            self.err_help(f.span(), format!("unknown feature `{}`", f.get_ref()), help);
                        }
                    }
                }
                out
            }
        };
        let outputs = match &r.outputs {
            None => Axis::ALL.to_vec(),
            Some(list) => {
                let mut out = Vec::new();
                if list.get_ref().is_empty() {
                    self.err(list.span(), "residual.outputs needs at least one axis");
                }
                for o in list.get_ref() {
                    match Axis::parse(o.get_ref()) {
                        Some(a) if out.contains(&a) => {
                            self.err(o.span(), format!("output `{}` is listed twice", o.get_ref()))
                        }
                        Some(a) => out.push(a),
                        None => self.err_help(
                            o.span(),
                            format!("unknown output axis `{}`", o.get_ref()),
                            "outputs are \"surge\", \"sway\", \"yaw\"",
                        ),
                    }
                }
                out
            }
        };
        let residual = Residual { history_seconds, history_samples, hidden, activation, features, outputs };
        let weights = residual_weight_count(&residual);
        if weights > MAX_RESIDUAL_WEIGHTS {
            self.err_help(
                r.hidden.span(),
                format!("the residual MLP has {weights} weights, more than the supported {MAX_RESIDUAL_WEIGHTS}"),
                "use narrower layers or a shorter history; the paper's 161-64-64-3 network has 14,787",
            );
        }
        residual
    }
}

/// A product like `23 * 0.1` printed as people write it (2.3, not 2.3000000000000003).
fn tidy(x: f64) -> f64 {
    (x * 1e9).round() / 1e9
}

/// Whether a positive-definite M can be inverted without the inverse overflowing
/// or losing all precision: the ratio of the largest to the smallest Cholesky
/// pivot squared bounds the condition number from below.
fn well_conditioned(m: &[[f64; 3]; 3]) -> bool {
    let Some(l) = cholesky3(m) else { return false };
    let pivots = [l[0][0] * l[0][0], l[1][1] * l[1][1], l[2][2] * l[2][2]];
    let (lo, hi) = pivots.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    lo.is_normal() && hi / lo < 1e12 && crate::model::inverse3(m).iter().flatten().all(|v| v.is_finite())
}

/// Cholesky factor of a 3x3 symmetric matrix, or `None` if it is not positive definite.
pub fn cholesky3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let l = crate::numerics::cholesky(&m.map(|row| row.to_vec()))?;
    Some(std::array::from_fn(|i| std::array::from_fn(|j| l[i][j])))
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    c.next().is_some_and(|f| f.is_ascii_alphabetic() || f == '_') && c.all(|x| x.is_ascii_alphanumeric() || x == '_')
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for", "if", "impl", "in",
    "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "self", "static", "struct", "super", "trait",
    "true", "type", "unsafe", "use", "where", "while", "async", "await", "dyn", "abstract", "become", "box", "do",
    "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen", "core", "std",
    "alloc", "test",
];

/// Names the generated code binds itself, which a parameter must not shadow.
fn is_generated_name(s: &str) -> bool {
    const GENERATED: &[&str] =
        &["q", "f", "p", "qdot", "jac_q", "jac_f", "param", "pow", "powi", "weights", "history", "term", "y", "dy"];
    let temporary = s.strip_prefix('t').is_some_and(|d| !d.is_empty() && d.chars().all(|c| c.is_ascii_digit()));
    GENERATED.contains(&s) || RUST_KEYWORDS.contains(&s) || temporary
}

fn is_crate_ident(s: &str) -> bool {
    s.chars().next().is_some_and(|c| c.is_ascii_lowercase())
        && s.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !RUST_KEYWORDS.contains(&s)
        && !matches!(s, "codegen" | "tests")
}
