//! The C ABI crate of a spec: `<name>_capi`, a `cdylib` whose functions
//! (declared in `include/<name>.h`) run the workspace's `runtime::Mpc` over the
//! generated model. C and C++ controllers link it; `asv` builds and loads it
//! for specs that are not compiled into it.
//!
//! The model crate stays `no_std` and free of the runtime: this is a second,
//! small crate next to it that depends on both. Like the model crate it is a
//! pure function of the spec and the templates (paths come in as arguments).

use super::{GenerateError, GeneratedFile, VERSION};
use crate::spec::Spec;
use serde::Serialize;

/// The version of the C interface, in the header and returned by `<name>_abi_version()`.
/// Raised whenever a function's signature or meaning changes.
pub const ABI_VERSION: u32 = 4;

/// Where the C ABI crate finds its dependencies, and what it is called.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CApiLayout {
    /// The package (and library) name, e.g. `asv_capi` for `libasv_capi.so`.
    pub package: String,
    /// Path of the generated model crate, as written into `Cargo.toml`.
    pub model_path: String,
    /// The model crate's package name when it is not the spec's solver name
    /// (it is still used as `<name>` in the code).
    pub model_package: Option<String>,
    /// Path of the `runtime` crate, as written into `Cargo.toml`.
    pub runtime_path: String,
}

#[derive(Serialize)]
struct CApiCtx {
    version: &'static str,
    source: String,
    hash: String,
    name: String,
    #[serde(rename = "NAME")]
    name_upper: String,
    package: String,
    model_path: String,
    model_package: Option<String>,
    runtime_path: String,
    abi_version: u32,
    residual: bool,
    nu: usize,
    np: usize,
    horizon: usize,
    dt: String,
    qp: String,
    weights_len: usize,
    history_len: usize,
    input_names: String,
    param_names: String,
}

const TEMPLATES: &[(&str, &str)] = &[
    ("Cargo.toml", include_str!("../../../templates/capi/Cargo.toml.tera")),
    ("lib.rs", include_str!("../../../templates/capi/lib.rs.tera")),
    ("ffi.rs", include_str!("../../../templates/capi/ffi.rs.tera")),
    ("queries.rs", include_str!("../../../templates/capi/queries.rs.tera")),
    ("header.h", include_str!("../../../templates/capi/header.h.tera")),
    ("README.md", include_str!("../../../templates/capi/README.md.tera")),
];

/// The files of the C ABI crate of a validated spec.
pub fn generate(spec: &Spec, layout: &CApiLayout) -> Result<Vec<GeneratedFile>, GenerateError> {
    let ctx = CApiCtx {
        version: VERSION,
        source: spec.source_name.clone(),
        hash: format!("{:#018x}", spec.semantic_hash),
        name: spec.name.clone(),
        name_upper: spec.name.to_uppercase(),
        package: layout.package.clone(),
        model_path: layout.model_path.clone(),
        model_package: layout.model_package.clone(),
        runtime_path: layout.runtime_path.clone(),
        abi_version: ABI_VERSION,
        residual: spec.residual.is_some(),
        nu: spec.nu(),
        np: spec.parameters.len(),
        horizon: spec.horizon,
        dt: super::numfmt::float(spec.dt, "solver.dt")?,
        qp: spec.qp.name().to_string(),
        weights_len: spec.residual.as_ref().map_or(0, crate::spec::residual_weight_count),
        history_len: spec.residual.as_ref().map_or(0, |r| r.features.len() * r.history_samples),
        input_names: spec.input_names().join(", "),
        param_names: spec.parameters.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", "),
    };
    let mut tera = tera::Tera::default();
    for (name, src) in TEMPLATES {
        tera.add_raw_template(name, src)
            .map_err(|source| GenerateError::Template { name: name.to_string(), source })?;
    }
    tera.autoescape_on(vec![]);
    let context = tera::Context::from_serialize(&ctx)
        .map_err(|source| GenerateError::Template { name: "c api context".into(), source })?;
    let render = |name: &str| {
        tera.render(name, &context).map_err(|source| GenerateError::Template { name: name.to_string(), source })
    };
    // The functions' lines depend on the name's length, so they are laid out by
    // prettyplease (deterministic, `#[rustfmt::skip]` in lib.rs), like the model crate's code.
    let ffi = super::rust_file("src/ffi.rs", &header_for(&ctx), syn::parse_file(&render("ffi.rs")?), "capi ffi.rs")?;
    let queries = super::rust_file(
        "src/queries.rs",
        &header_for(&ctx),
        syn::parse_file(&render("queries.rs")?),
        "capi queries.rs",
    )?;
    let header = header_for(&ctx);
    let mut files = vec![
        GeneratedFile { path: "Cargo.toml".into(), contents: render("Cargo.toml")? },
        GeneratedFile { path: "README.md".into(), contents: render("README.md")? },
        GeneratedFile { path: format!("include/{}.h", spec.name).into(), contents: render("header.h")? },
        GeneratedFile { path: "src/lib.rs".into(), contents: format!("{header}{}", render("lib.rs")?) },
        ffi,
        queries,
    ];
    files.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(files)
}

fn header_for(ctx: &CApiCtx) -> String {
    format!(
        "// @generated by codegen {VERSION} from {} (spec hash {}). Do not edit:\n\
         // change {} or templates/ and run `cargo run -p codegen -- <path to {}> --c-api`.\n\n",
        ctx.source, ctx.hash, ctx.source, ctx.source
    )
}
