//! The solver spec: `asv.toml` read, checked and turned into plain values.
//!
//! [`Spec::parse`] is the only way in. It deserialises the file into the
//! mirror structs of [`raw`], then validates every value, collecting all
//! problems with their positions instead of stopping at the first, and
//! returns either a [`Spec`] that later stages can trust or the errors.

mod raw;
mod validate;

use crate::diagnostics::{Diagnostic, SourceErrors};
use crate::expr::{self, Expr};
use crate::graph::{Graph, VarId};
use raw::*;
use std::ops::Range;
use toml::Spanned;
use validate::Validator;

/// Names of the six states, in state-vector order (eq. 7).
pub const STATE_NAMES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];

/// The states that are angles, compared on the circle (a difference is wrapped to
/// (-pi, pi]): the heading `psi`. The generated crates export it as `ANGLE_STATES`.
pub const ANGLE_STATES: [usize; 1] = [2];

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
    /// Thrusters placed in the body frame, from which B follows.
    Placed(Vec<Placement>),
}

/// A thruster's place in the body frame (x forward, y starboard, origin at the
/// reference point of the model) and the fixed direction of its force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Longitudinal position, m (forward positive).
    pub x: f64,
    /// Lateral position, m (starboard positive).
    pub y: f64,
    /// Direction of the force, degrees from the x axis towards y.
    pub angle_deg: f64,
}

impl Placement {
    /// This thruster's column of B: the force `[cos a, sin a]` and its moment
    /// about the origin, `x sin a - y cos a` (z down, so yaw is positive to starboard).
    pub fn column(&self) -> [f64; 3] {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        [c, s, self.x * s - self.y * c]
    }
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
    /// The newest sample's features the network sees (`[residual] newest`), as
    /// positions in [`Residual::features`], ascending: the first layer's columns of
    /// the others are zero. All of them unless the spec says otherwise.
    pub newest: Vec<usize>,
    /// The acceleration rows the outputs are added to, in output order.
    pub outputs: Vec<Axis>,
}

impl Residual {
    /// Number of MLP inputs: features times (newest sample + history).
    pub fn inputs(&self) -> usize {
        self.features.len() * (self.history_samples + 1)
    }

    /// Whether the network sees every feature of the newest sample (no `newest`
    /// key, or one that lists them all): the general path, nothing masked.
    pub fn sees_all_newest(&self) -> bool {
        self.newest.len() == self.features.len()
    }

    /// Positions in [`Residual::features`] of the newest sample's masked features
    /// (those not in `newest`), ascending.
    pub fn masked_newest(&self) -> Vec<usize> {
        (0..self.features.len()).filter(|j| !self.newest.contains(j)).collect()
    }

    /// Whether the residual is held over an interval's RK4 stages: no state feature
    /// of the newest sample is seen, so with the held window the network's input is
    /// fixed by the interval's thrust and the history, and it is exactly constant
    /// over the stages (its Jacobian with respect to the state is zero). Only for a
    /// structure that masks something: a general residual keeps its per-stage path.
    pub fn held_over_stages(&self) -> bool {
        !self.sees_all_newest() && self.newest.iter().all(|&j| self.features[j] >= 6)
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

    /// The variant's name in the generated crates' `QpSolver` enum.
    pub fn variant(self) -> &'static str {
        match self {
            QpSolver::ActiveSet => "ActiveSet",
            QpSolver::Clarabel => "Clarabel",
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
    /// Input-rate weights W_D (`cost.input_rate`), on `u_k - u_{k-1}` with
    /// `u_{-1}` the last applied input; all zero when the key is absent.
    pub weight_input_rate: Vec<f64>,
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
    /// Whether the cost weighs the input rate (`cost.input_rate` with a weight above zero).
    pub fn has_input_rate(&self) -> bool {
        self.weight_input_rate.iter().any(|&w| w != 0.0)
    }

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
            ThrusterLayout::Placed(ref placed) => {
                c.push_str("layout=placed(");
                for p in placed {
                    let _ = write!(c, "{},{},{};", num(p.x), num(p.y), num(p.angle_deg));
                }
                c.push_str(");");
            }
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
        // Only a rate cost that is there changes the solver, so specs without
        // one keep the hash they had before the key existed.
        if self.has_input_rate() {
            let _ = write!(c, "RD={};", nums(&self.weight_input_rate));
        }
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
            // Only a structure that masks something changes the generated code, so a
            // spec without the key keeps its hash.
            if !r.sees_all_newest() {
                let newest = r.newest.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(",");
                let _ = write!(c, "newest={newest};");
            }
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
