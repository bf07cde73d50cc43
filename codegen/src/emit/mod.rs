//! Spec to files: the generated crate as a list of `(path, contents)`.
//!
//! Generation is a pure function of the spec and the templates: no clock, no
//! absolute paths, no hash-map order, so generating twice gives the same
//! bytes. Crate skeleton files (Cargo.toml, lib.rs, constants, README) come
//! from the tera templates in `templates/`, which receive finished strings
//! (numbers formatted by [`numfmt`]); code bodies that depend on the spec come
//! from quote and are pretty-printed by prettyplease. Code that does not depend
//! on the spec (CPU detection, the MLP's SIMD kernels) is written by hand in
//! `templates/static/` and copied verbatim ([`RESIDUAL_STATIC`]), so that its
//! comments, the `// SAFETY:` notes of its `unsafe` blocks above all, survive.

pub mod bundle;
pub mod c_api;
pub mod code;
pub mod dynamics;
pub mod numfmt;
pub mod residual;
pub mod rk4;

use crate::model::{Model, NX};
use crate::spec::{Spec, ThrusterLayout, ANGLE_STATES, STATE_NAMES};
use code::MathUse;
use proc_macro2::{Ident, Span, TokenStream};
use quote::quote;
use serde::Serialize;
use std::path::PathBuf;

/// One file of the generated crate.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GeneratedFile {
    /// Path relative to the crate's root folder.
    pub path: PathBuf,
    /// Full contents.
    pub contents: String,
}

/// Why generation failed. These are bugs or template problems, not spec
/// errors: the spec was validated before.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// A NaN reached a constant.
    #[error(transparent)]
    Nan(#[from] numfmt::NanConstant),
    /// A template failed to render.
    #[error("template `{name}` failed: {source}")]
    Template {
        /// Which template.
        name: String,
        /// Tera's error, with its chain.
        source: tera::Error,
    },
    /// quote produced tokens syn cannot parse: a generator bug.
    #[error("generated `{file}` does not parse as Rust: {source}")]
    Syntax {
        /// Which file.
        file: String,
        /// syn's error.
        source: syn::Error,
    },
    /// A stand-alone bundle could not be assembled from the embedded
    /// workspace files (a build of codegen from a broken workspace).
    #[error("stand-alone bundle: {0}")]
    Bundle(String),
}

/// What every emitter needs.
pub struct Context<'s> {
    /// The validated spec.
    pub spec: &'s Spec,
    /// Its model graph.
    pub model: Model,
    /// Number of inputs.
    pub nu: usize,
    /// Identifier of each graph variable in generated code.
    pub var_idents: Vec<Ident>,
}

const TEMPLATES: &[(&str, &str)] = &[
    ("Cargo.toml", include_str!("../../../templates/Cargo.toml.tera")),
    ("README.md", include_str!("../../../templates/README.md.tera")),
    ("lib.rs", include_str!("../../../templates/lib.rs.tera")),
    ("consts.rs", include_str!("../../../templates/consts.rs.tera")),
    ("ocp.rs", include_str!("../../../templates/ocp.rs.tera")),
];

/// Source files that do not depend on the spec, copied verbatim into every crate
/// with a residual: CPU feature detection and the MLP's fixed kernels (the SIMD
/// ones with their `unsafe` blocks and `// SAFETY:` notes).
pub const RESIDUAL_STATIC: &[(&str, &str)] = &[
    ("src/cpu.rs", include_str!("../../../templates/static/cpu.rs")),
    ("src/kernels.rs", include_str!("../../../templates/static/kernels.rs")),
];

/// The codegen version written into file headers.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Generates the crate for a validated spec.
pub fn generate(spec: &Spec) -> Result<Vec<GeneratedFile>, GenerateError> {
    let model = Model::build(spec);
    let var_idents = spec.variable_names().into_iter().map(|(n, _)| Ident::new(&n, Span::call_site())).collect();
    let ctx = Context { spec, model, nu: spec.nu(), var_idents };
    let mut math = MathUse::new();

    let dynamics::Emitted { tokens: model_tokens, pattern_q, pattern_f, held } = dynamics::emit(&ctx, &mut math)?;
    let rk4_tokens = rk4::emit(spec.residual.as_ref(), ctx.nu, &pattern_q, &pattern_f, held.as_ref())?;
    let residual_tokens = spec.residual.as_ref().map(|r| residual::emit(r, &mut math));
    let math_tokens = math_module(&math);

    let header = header(spec);
    let tera = templates()?;
    let context = tera::Context::from_serialize(template_context(&ctx)?)
        .map_err(|source| GenerateError::Template { name: "context".into(), source })?;
    let render = |name: &str| {
        tera.render(name, &context).map_err(|source| GenerateError::Template { name: name.to_string(), source })
    };

    let mut files = vec![
        GeneratedFile { path: "Cargo.toml".into(), contents: render("Cargo.toml")? },
        GeneratedFile { path: "README.md".into(), contents: render("README.md")? },
        GeneratedFile { path: "src/lib.rs".into(), contents: format!("{header}{}", render("lib.rs")?) },
        rust_file("src/consts.rs", &header, syn::parse_file(&render("consts.rs")?), "consts.rs")?,
        rust_file("src/math.rs", &header, syn::parse2(math_tokens), "math.rs")?,
        rust_file("src/ocp.rs", &header, syn::parse_file(&render("ocp.rs")?), "ocp.rs")?,
        rust_file("src/model.rs", &header, syn::parse2(plain_indices(model_tokens)), "model.rs")?,
        rust_file("src/rk4.rs", &header, syn::parse2(plain_indices(rk4_tokens)), "rk4.rs")?,
    ];
    if let Some(t) = residual_tokens {
        files.push(rust_file("src/residual.rs", &header, syn::parse2(plain_indices(t)), "residual.rs")?);
        for (path, src) in RESIDUAL_STATIC {
            files.push(verbatim_file(path, &header, src)?);
        }
    }
    files.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(files)
}

/// Checks that a static source file parses and writes it after the header,
/// byte for byte: its comments (the `// SAFETY:` notes above all) survive,
/// which they would not through quote.
fn verbatim_file(path: &str, header: &str, src: &str) -> Result<GeneratedFile, GenerateError> {
    syn::parse_file(src).map_err(|source| GenerateError::Syntax { file: path.to_string(), source })?;
    Ok(GeneratedFile { path: path.into(), contents: format!("{header}{src}") })
}

pub(crate) fn rust_file(
    path: &str,
    header: &str,
    parsed: syn::Result<syn::File>,
    name: &str,
) -> Result<GeneratedFile, GenerateError> {
    let file = parsed.map_err(|source| GenerateError::Syntax { file: name.to_string(), source })?;
    Ok(GeneratedFile { path: path.into(), contents: format!("{header}{}", space_items(&prettyplease::unparse(&file))) })
}

/// `quote!` writes integers as `3usize`; indices read better plain. Rewrites
/// every suffixed `usize` literal in the tokens (recursively) without the suffix.
fn plain_indices(tokens: TokenStream) -> TokenStream {
    use proc_macro2::{Group, Literal, TokenTree};
    tokens
        .into_iter()
        .map(|t| match t {
            TokenTree::Group(g) => {
                let mut ng = Group::new(g.delimiter(), plain_indices(g.stream()));
                ng.set_span(g.span());
                TokenTree::Group(ng)
            }
            TokenTree::Literal(l) => match l.to_string().strip_suffix("usize").and_then(|d| d.parse::<usize>().ok()) {
                Some(v) => TokenTree::Literal(Literal::usize_unsuffixed(v)),
                None => TokenTree::Literal(l),
            },
            other => other,
        })
        .collect()
}

/// prettyplease puts top-level items on consecutive lines; a blank line after
/// each top-level item and after the imports makes the files read like
/// hand-written ones.
fn space_items(src: &str) -> String {
    let lines: Vec<&str> = src.lines().collect();
    let mut out = String::with_capacity(src.len() + 256);
    for (i, line) in lines.iter().enumerate() {
        out.push_str(line);
        out.push('\n');
        let Some(next) = lines.get(i + 1) else { continue };
        // Not a doc or comment line that happens to end in `;`.
        let item_end = *line == "}" || (line.ends_with(';') && !line.starts_with(' ') && !line.starts_with("//"));
        // A `use` that opens a brace list (`use crate::{`) ends at its `};` line, an item end.
        let imports_end = line.starts_with("use ") && line.ends_with(';') && !next.starts_with("use ");
        let module_doc_end = line.starts_with("//!") && !next.starts_with("//!");
        let consecutive_uses = line.starts_with("use ") && next.starts_with("use ");
        // Methods inside an impl: `    }` followed by the next method's docs or signature.
        let indent = line.len() - line.trim_start().len();
        let next_indent = next.len() - next.trim_start().len();
        let method_end = indent > 0
            && line.trim() == "}"
            && next_indent == indent
            && ["///", "#[", "pub ", "fn ", "const "].iter().any(|p| next.trim_start().starts_with(p));
        if method_end {
            out.push('\n');
            continue;
        }
        if (item_end || imports_end || module_doc_end) && !next.is_empty() && !consecutive_uses {
            if !(line.ends_with(';')
                && !line.starts_with("use ")
                && is_single_line_item(line)
                && is_single_line_item(next))
            {
                out.push('\n');
            }
        }
    }
    out
}

/// A one-line item such as a constant with its doc on the previous line is kept
/// in a block with its neighbours.
fn is_single_line_item(line: &str) -> bool {
    line.starts_with("pub const ") || line.starts_with("pub type ") || line.starts_with("const ")
}

fn header(spec: &Spec) -> String {
    format!(
        "// @generated by codegen {VERSION} from {} (spec hash {:#018x}). Do not edit:\n\
         // change {} or templates/ and run `cargo run -p codegen -- <path to {}>`.\n\n",
        spec.source_name, spec.semantic_hash, spec.source_name, spec.source_name
    )
}

fn templates() -> Result<tera::Tera, GenerateError> {
    let mut tera = tera::Tera::default();
    for (name, src) in TEMPLATES {
        tera.add_raw_template(name, src)
            .map_err(|source| GenerateError::Template { name: name.to_string(), source })?;
    }
    tera.autoescape_on(vec![]);
    Ok(tera)
}

/// The scalar math the code uses, on `libm` so the crate stays `no_std`.
fn math_module(math: &MathUse) -> TokenStream {
    let fns = math.iter().map(|&name| {
        let f = Ident::new(name, Span::call_site());
        match name {
            "sign" => quote! {
                /// -1, 0 or 1 by the sign of `x` (0 for 0 and NaN).
                #[inline(always)]
                pub(crate) fn sign(x: f64) -> f64 {
                    if x > 0.0 { 1.0 } else if x < 0.0 { -1.0 } else { 0.0 }
                }
            },
            "powi" => quote! {
                /// `x^n` for a small integer `n`, by binary powering.
                #[inline(always)]
                pub(crate) fn powi(x: f64, n: i32) -> f64 {
                    let mut base = x;
                    let mut e = n.unsigned_abs();
                    let mut acc = 1.0;
                    while e > 0 {
                        if e & 1 == 1 {
                            acc *= base;
                        }
                        e >>= 1;
                        if e > 0 {
                            base *= base;
                        }
                    }
                    if n < 0 { 1.0 / acc } else { acc }
                }
            },
            "tanh" => quote! {
                /// `tanh(x) = sign(x) e / (e + 2)` with `e = expm1(2|x|)`, written without
                /// branches or library calls so that the MLP's loops over a batch vectorise.
                ///
                /// `expm1(a)` is `2^n expm1(r) + (2^n - 1)` with `a = n ln 2 + r`,
                /// `|r| <= ln 2 / 2` (Cody-Waite reduction with `ln 2` in two parts) and
                /// `expm1(r)` by its Taylor series to `r^13`, whose remainder is below
                /// 1e-17 relative there. `|x|` is clamped at 22, where tanh is 1 in f64;
                /// NaN stays NaN. Measured against `libm::tanh` over 10^6 random points
                /// on [-25, 25] and near 0, the largest relative error is below 1e-15
                /// (tests/tests/fast_tanh.rs).
                #[inline(always)]
                pub fn tanh(x: f64) -> f64 {
                    const SHIFT: f64 = 6755399441055744.0; // 1.5 * 2^52: adding it rounds to an integer
                    const LN2_HI: f64 = 6.931471803691238e-1; // ln 2 in two parts (fdlibm's)
                    const LN2_LO: f64 = 1.9082149292705877e-10;
                    let a = 2.0 * x.abs();
                    // A comparison, not f64::min, so that NaN passes through.
                    let a = if a > 44.0 { 44.0 } else { a };
                    let t = a * core::f64::consts::LOG2_E + SHIFT;
                    let n = t - SHIFT;
                    let r = (a - n * LN2_HI) - n * LN2_LO;
                    let mut p = 1.0 / 6227020800.0;
                    p = p * r + 1.0 / 479001600.0;
                    p = p * r + 1.0 / 39916800.0;
                    p = p * r + 1.0 / 3628800.0;
                    p = p * r + 1.0 / 362880.0;
                    p = p * r + 1.0 / 40320.0;
                    p = p * r + 1.0 / 5040.0;
                    p = p * r + 1.0 / 720.0;
                    p = p * r + 1.0 / 120.0;
                    p = p * r + 1.0 / 24.0;
                    p = p * r + 1.0 / 6.0;
                    p = p * r + 0.5;
                    let expm1_r = r + r * r * p;
                    // 2^n from n's bits in t (0 <= n <= 64 here), as integer arithmetic.
                    let scale = f64::from_bits((t.to_bits().wrapping_sub(SHIFT.to_bits()) + 1023) << 52);
                    let e = scale * expm1_r + (scale - 1.0);
                    (e / (e + 2.0)).copysign(x)
                }
            },
            "atan2" | "pow" => {
                let doc = format!(" `libm::{name}`.");
                quote! {
                    #[doc = #doc]
                    #[inline(always)]
                    pub(crate) fn #f(a: f64, b: f64) -> f64 {
                        libm::#f(a, b)
                    }
                }
            }
            _ => {
                let lib = Ident::new(if name == "abs" { "fabs" } else { name }, Span::call_site());
                let doc = format!(" `libm::{lib}`.");
                quote! {
                    #[doc = #doc]
                    #[inline(always)]
                    pub(crate) fn #f(x: f64) -> f64 {
                        libm::#lib(x)
                    }
                }
            }
        }
    });
    quote! {
        //! Scalar math for `no_std`: `libm` underneath, and `sign` and `powi` as the
        //! generator defines them. Only the functions the model uses are here.
        #(#fns)*
    }
}

#[derive(Serialize)]
struct ParamCtx {
    name: String,
    constant: String,
    index: usize,
    default: String,
    doc: String,
}

#[derive(Serialize)]
struct ForceCtx {
    axis: String,
    expr: String,
    label: String,
}

#[derive(Serialize)]
struct ResidualCtx {
    history_seconds: String,
    history: usize,
    features: usize,
    feature_names: String,
    inputs: usize,
    hidden: String,
    hidden_len: usize,
    outputs: usize,
    output_rows: String,
    output_names: String,
    weights: usize,
    activation: String,
    shape: String,
    newest: usize,
    newest_columns: String,
    newest_names: String,
    masked: bool,
    held: bool,
}

#[derive(Serialize)]
struct TemplateCtx {
    version: String,
    name: String,
    source: String,
    hash: String,
    horizon: usize,
    dt: String,
    substeps: usize,
    qp: String,
    qp_variant: String,
    angle_states: String,
    angle_count: usize,
    nu: usize,
    np: usize,
    state_names: String,
    input_names: String,
    param_names: String,
    param_defaults: String,
    params: Vec<ParamCtx>,
    mass: String,
    mass_diagonal: bool,
    damping: String,
    damping_quadratic: String,
    thrust_matrix: String,
    thrusters: String,
    forces: Vec<ForceCtx>,
    weight_state: String,
    weight_input: String,
    weight_terminal: String,
    weight_input_rate: String,
    input_rate: bool,
    input_lower: String,
    input_upper: String,
    state_bounds: bool,
    state_lower: String,
    state_upper: String,
    state_penalty: String,
    state_bound_index: String,
    state_bound_count: usize,
    qp_kib: usize,
    residual: Option<ResidualCtx>,
}

fn quoted_list<S: AsRef<str>>(items: impl IntoIterator<Item = S>) -> String {
    let items: Vec<String> = items.into_iter().map(|s| format!("{:?}", s.as_ref())).collect();
    format!("[{}]", items.join(", "))
}

fn matrix(rows: &[&[f64]], what: &str) -> Result<String, numfmt::NanConstant> {
    let rows: Result<Vec<String>, _> = rows.iter().map(|r| numfmt::float_array(r, what)).collect();
    Ok(format!("[{}]", rows?.join(", ")))
}

fn template_context(ctx: &Context) -> Result<TemplateCtx, numfmt::NanConstant> {
    let spec = ctx.spec;
    let f = |v: f64, what: &str| numfmt::float(v, what);
    let arr = |v: &[f64], what: &str| numfmt::float_array(v, what);
    let names_all: Vec<String> = STATE_NAMES.iter().map(|s| s.to_string()).chain(spec.input_names()).collect();
    let residual = match &spec.residual {
        None => None,
        Some(r) => {
            let weights = crate::spec::residual_weight_count(r);
            Some(ResidualCtx {
                history_seconds: f(r.history_seconds, "residual.history")?,
                history: r.history_samples,
                features: r.features.len(),
                feature_names: quoted_list(r.features.iter().map(|&i| names_all[i].as_str())),
                inputs: r.inputs(),
                hidden: format!("[{}]", r.hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join(", ")),
                hidden_len: r.hidden.len(),
                outputs: r.outputs.len(),
                output_rows: format!(
                    "[{}]",
                    r.outputs.iter().map(|a| (3 + a.index()).to_string()).collect::<Vec<_>>().join(", ")
                ),
                output_names: quoted_list(r.outputs.iter().map(|a| a.name())),
                weights,
                activation: r.activation.name().to_string(),
                shape: std::iter::once(r.inputs())
                    .chain(r.hidden.iter().copied())
                    .chain(std::iter::once(r.outputs.len()))
                    .map(|n| n.to_string())
                    .collect::<Vec<_>>()
                    .join("-"),
                newest: r.newest.len(),
                newest_columns: format!("[{}]", r.newest.iter().map(|j| j.to_string()).collect::<Vec<_>>().join(", ")),
                newest_names: quoted_list(r.newest.iter().map(|&j| names_all[r.features[j]].as_str())),
                masked: !r.sees_all_newest(),
                held: r.held_over_stages(),
            })
        }
    };
    let sb = spec.state_bounds.as_ref();
    // Components with a finite soft bound get QP rows.
    let bounded: Vec<usize> =
        sb.map_or(vec![], |b| (0..NX).filter(|&i| b.lower[i].is_finite() || b.upper[i].is_finite()).collect());
    let thrust_rows: Vec<&[f64]> = spec.thrust_matrix.iter().map(Vec::as_slice).collect();
    let mass_rows: Vec<&[f64]> = spec.mass.iter().map(|r| r.as_slice()).collect();
    Ok(TemplateCtx {
        version: VERSION.to_string(),
        name: spec.name.clone(),
        source: spec.source_name.clone(),
        hash: format!("{:#018x}", spec.semantic_hash),
        horizon: spec.horizon,
        dt: f(spec.dt, "solver.dt")?,
        substeps: spec.substeps,
        qp: spec.qp.name().to_string(),
        qp_variant: spec.qp.variant().to_string(),
        angle_states: format!("[{}]", ANGLE_STATES.map(|i| i.to_string()).join(", ")),
        angle_count: ANGLE_STATES.len(),
        nu: ctx.nu,
        np: spec.parameters.len(),
        state_names: quoted_list(STATE_NAMES),
        input_names: quoted_list(spec.input_names()),
        param_names: quoted_list(spec.parameters.iter().map(|p| p.name.as_str())),
        param_defaults: arr(&spec.parameters.iter().map(|p| p.default).collect::<Vec<_>>(), "parameter defaults")?,
        params: spec
            .parameters
            .iter()
            .enumerate()
            .map(|(i, p)| {
                Ok(ParamCtx {
                    name: p.name.clone(),
                    constant: p.name.to_uppercase(),
                    index: i,
                    default: f(p.default, "parameter default")?,
                    // A Rust string literal, escaped by Rust's own Debug formatting.
                    doc: format!(
                        "{:?}",
                        match (&p.doc, &p.unit) {
                            (Some(d), Some(u)) => format!(" {d} [{u}]"),
                            (Some(d), None) => format!(" {d}"),
                            (None, Some(u)) => format!(" Runtime parameter `{}` [{u}].", p.name),
                            (None, None) => format!(" Runtime parameter `{}`.", p.name),
                        }
                    ),
                })
            })
            .collect::<Result<_, numfmt::NanConstant>>()?,
        mass: matrix(&mass_rows, "vehicle mass")?,
        mass_diagonal: spec.mass_is_diagonal(),
        damping: arr(&spec.damping, "vehicle.damping")?,
        damping_quadratic: arr(&spec.damping_quadratic, "vehicle.damping_quadratic")?,
        thrust_matrix: matrix(&thrust_rows, "thruster matrix")?,
        thrusters: match spec.thruster_layout {
            ThrusterLayout::Paper { a, b } => {
                format!("the paper's four fixed thrusters (eq. 2) with a = {} m, b = {} m", f(a, "a")?, f(b, "b")?)
            }
            ThrusterLayout::Matrix => format!("an explicit 3 x {} allocation matrix", ctx.nu),
            ThrusterLayout::Placed(_) => format!("{} thrusters placed in the body frame", ctx.nu),
        },
        forces: spec
            .forces
            .iter()
            .map(|fo| ForceCtx {
                axis: fo.axis.name().to_string(),
                expr: fo.source.clone(),
                label: fo.label.clone().unwrap_or_default(),
            })
            .collect(),
        weight_state: arr(&spec.weight_state, "cost.state")?,
        weight_input: arr(&spec.weight_input, "cost.input")?,
        weight_terminal: arr(&spec.weight_terminal, "cost.terminal")?,
        weight_input_rate: arr(&spec.weight_input_rate, "cost.input_rate")?,
        input_rate: spec.has_input_rate(),
        input_lower: arr(&spec.input_lower, "bounds.input.lower")?,
        input_upper: arr(&spec.input_upper, "bounds.input.upper")?,
        state_bounds: sb.is_some(),
        state_lower: arr(&sb.map_or([f64::NEG_INFINITY; NX], |b| b.lower), "bounds.state.lower")?,
        state_upper: arr(&sb.map_or([f64::INFINITY; NX], |b| b.upper), "bounds.state.upper")?,
        state_penalty: f(sb.map_or(0.0, |b| b.penalty), "bounds.state.penalty")?,
        state_bound_index: format!("[{}]", bounded.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")),
        state_bound_count: bounded.len(),
        qp_kib: {
            let nv = spec.horizon * ctx.nu;
            let rows = spec.horizon * bounded.len();
            (8 * (nv * nv + nv * (NX + 3) + rows * (nv + NX + 3))).div_ceil(1024usize)
        },
        residual,
    })
}
