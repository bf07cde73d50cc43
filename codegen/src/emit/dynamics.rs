//! `src/model.rs` of the generated crate: the continuous dynamics and their
//! Jacobians as straight-line code, plus the residual-augmented versions.

use super::code::{MathUse, StraightLine};
use super::numfmt::NanConstant;
use super::Context;
use crate::graph::{Node, NodeId};
use crate::model::NX;
use crate::spec::Residual;
use proc_macro2::{Ident, Span, TokenStream};
use quote::{format_ident, quote};
use std::collections::BTreeSet;

/// One entry of the structural pattern of a Jacobian of the full model
/// (nominal plus residual).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Entry {
    /// Identically zero.
    Zero,
    /// A constant independent of the point.
    Const(f64),
    /// Depends on the point: read it from the evaluated Jacobian.
    Variable,
}

fn ident(s: &str) -> Ident {
    Ident::new(s, Span::call_site())
}

/// Local bindings for the variables a block reads, e.g. `let psi = q[2];`.
fn bindings(ctx: &Context, vars: &BTreeSet<u32>) -> TokenStream {
    let mut out = Vec::new();
    for &v in vars {
        let name = &ctx.var_idents[v as usize];
        let v = v as usize;
        out.push(if v < NX {
            quote!(let #name = q[#v];)
        } else if v < NX + ctx.nu {
            let k = v - NX;
            quote!(let #name = f[#k];)
        } else {
            let c = format_ident!("{}", ctx.spec.parameters[v - NX - ctx.nu].name.to_uppercase());
            quote!(let #name = p[crate::param::#c];)
        });
    }
    quote!(#(#out)*)
}

/// Argument names, with a leading underscore for arguments a body never reads.
fn args(ctx: &Context, vars: &BTreeSet<u32>) -> (Ident, Ident, Ident) {
    let reads = |lo: usize, hi: usize| vars.iter().any(|&v| (lo..hi).contains(&(v as usize)));
    let name = |used: bool, n: &str| if used { ident(n) } else { format_ident!("_{}", n) };
    let nu = ctx.nu;
    (name(reads(0, NX), "q"), name(reads(NX, NX + nu), "f"), name(reads(NX + nu, usize::MAX), "p"))
}

/// The Jacobian patterns of the full model: `d q_dot / d q` (`[row][column]`)
/// and `d q_dot / d f` (`[input][row]`).
pub type Patterns = ([[Entry; NX]; NX], Vec<[Entry; NX]>);

/// What [`emit`] returns: the module, the Jacobian patterns of the full model, and
/// (for a residual held over the RK4 stages) those of the dynamics with the
/// residual held, `model::dynamics_jac_held`.
pub struct Emitted {
    /// The module.
    pub tokens: TokenStream,
    /// `d q_dot / d q` of the full model, `[row][column]`.
    pub pattern_q: [[Entry; NX]; NX],
    /// `d q_dot / d f` of the full model, `[input][row]`.
    pub pattern_f: Vec<[Entry; NX]>,
    /// The patterns of `dynamics_jac_held`: the nominal `d q_dot / d q` (a held
    /// residual does not depend on the state) and `d q_dot / d f` with the
    /// thrusts of `residual.newest`.
    pub held: Option<Patterns>,
}

/// Emits the module and returns the Jacobian patterns of the full model.
pub fn emit(ctx: &Context, all_math: &mut MathUse) -> Result<Emitted, NanConstant> {
    let mut local = MathUse::new();
    let math = &mut local;
    let nominal = nominal(ctx, math)?;
    let (nominal_jac, (mut pattern_q, mut pattern_f)) = nominal_jac(ctx, math)?;
    let augmented = match &ctx.spec.residual {
        None => without_residual(),
        Some(res) => with_residual(res),
    };
    let held = ctx.spec.residual.as_ref().filter(|r| r.held_over_stages()).map(|res| {
        let mut held_f = pattern_f.clone();
        for axis in &res.outputs {
            for &j in &res.newest {
                held_f[res.features[j] - NX][3 + axis.index()] = Entry::Variable;
            }
        }
        (pattern_q, held_f)
    });

    // The residual adds variable entries where its outputs meet its features.
    if let Some(res) = &ctx.spec.residual {
        for axis in &res.outputs {
            for &z in &res.features {
                if z < NX {
                    pattern_q[3 + axis.index()][z] = Entry::Variable;
                } else {
                    pattern_f[z - NX][3 + axis.index()] = Entry::Variable;
                }
            }
        }
    }

    let math_names: Vec<Ident> = math.iter().map(|m| ident(m)).collect();
    all_math.extend(local.iter().copied());
    let residual_use = ctx.spec.residual.as_ref().map(|_| {
        quote!(
            use crate::residual::{self, History, HistoryTerm, ResidualWeights};
        )
    });
    let residual_consts =
        ctx.spec.residual.as_ref().map(|_| quote!(RESIDUAL_FEATURES, RESIDUAL_HIDDEN, RESIDUAL_OUTPUTS,));
    let tokens = quote! {
        //! Continuous-time model: the nominal dynamics of the spec as straight-line code with
        //! shared subexpressions bound once, their exact Jacobians, and (with a `[residual]`)
        //! the MLP-augmented dynamics.
        use crate::math::{#(#math_names),*};
        use crate::{#residual_consts NP, NU, NX};
        #residual_use

        #nominal
        #nominal_jac
        #augmented
    };
    Ok(Emitted { tokens, pattern_q, pattern_f, held })
}

/// `nominal_dynamics`: the spec's model as straight-line code.
fn nominal(ctx: &Context, math: &mut MathUse) -> Result<TokenStream, NanConstant> {
    let model = &ctx.model;
    let g = &model.graph;
    let (body, vars) = StraightLine::emit(g, &ctx.var_idents, &model.qdot, math, |i, v| quote!(qdot[#i] = #v;))?;
    let lets = bindings(ctx, &vars);
    let (qa, fa, pa) = args(ctx, &vars);
    Ok(quote! {
        /// Continuous-time nominal dynamics `q_dot = f(q, f, p)`: eq. 3-5 of the paper with
        /// the spec's `[vehicle]` mass, damping and thrusters and its `[[vehicle.force]]` terms.
        ///
        /// `q = [x, y, psi, u, v, r]`, `f` the thruster forces, `p` the runtime parameters.
        #[inline]
        pub fn nominal_dynamics(#qa: &[f64; NX], #fa: &[f64; NU], #pa: &[f64; NP], qdot: &mut [f64; NX]) {
            #lets
            #body
        }
    })
}

/// `nominal_dynamics_jac`: the dynamics and their Jacobians in one pass, sharing
/// subexpressions, and the Jacobians' structural patterns.
fn nominal_jac(ctx: &Context, math: &mut MathUse) -> Result<(TokenStream, Patterns), NanConstant> {
    let model = &ctx.model;
    let g = &model.graph;
    let nu = ctx.nu;
    let mut outputs: Vec<NodeId> = model.qdot.to_vec();
    let mut targets: Vec<TokenStream> = (0..NX).map(|i| quote!(qdot[#i])).collect();
    let mut pattern_q = [[Entry::Zero; NX]; NX];
    let mut pattern_f = vec![[Entry::Zero; NX]; nu];
    for i in 0..NX {
        for j in 0..NX {
            let d = model.jac_q[i][j];
            pattern_q[i][j] = entry(g.node(d));
            if pattern_q[i][j] != Entry::Zero {
                outputs.push(d);
                targets.push(quote!(jac_q[#i][#j]));
            }
        }
        for k in 0..nu {
            let d = model.jac_u[i][k];
            pattern_f[k][i] = entry(g.node(d));
            if pattern_f[k][i] != Entry::Zero {
                outputs.push(d);
                targets.push(quote!(jac_f[#i][#k]));
            }
        }
    }
    let (body, vars) = StraightLine::emit(g, &ctx.var_idents, &outputs, math, |i, v| {
        let t = &targets[i];
        quote!(#t = #v;)
    })?;
    let lets = bindings(ctx, &vars);
    let (qa, fa, pa) = args(ctx, &vars);
    let tokens = quote! {
        /// [`nominal_dynamics`] and its exact Jacobians `jac_q = d q_dot / d q` and
        /// `jac_f = d q_dot / d f`, from symbolic differentiation of the model graph.
        /// Every entry of both matrices is written.
        #[inline]
        pub fn nominal_dynamics_jac(
            #qa: &[f64; NX],
            #fa: &[f64; NU],
            #pa: &[f64; NP],
            qdot: &mut [f64; NX],
            jac_q: &mut [[f64; NX]; NX],
            jac_f: &mut [[f64; NU]; NX],
        ) {
            *jac_q = [[0.0; NX]; NX];
            *jac_f = [[0.0; NU]; NX];
            #lets
            #body
        }
    };
    Ok((tokens, (pattern_q, pattern_f)))
}

/// `dynamics` and `dynamics_jac` of a spec without a `[residual]`: the nominal ones.
fn without_residual() -> TokenStream {
    quote! {
        /// Continuous-time dynamics. This spec has no `[residual]`, so they are the
        /// nominal ones.
        #[inline]
        pub fn dynamics(q: &[f64; NX], f: &[f64; NU], p: &[f64; NP], qdot: &mut [f64; NX]) {
            nominal_dynamics(q, f, p, qdot);
        }

        /// [`dynamics`] with its Jacobians; see [`nominal_dynamics_jac`].
        #[inline]
        pub fn dynamics_jac(
            q: &[f64; NX],
            f: &[f64; NU],
            p: &[f64; NP],
            qdot: &mut [f64; NX],
            jac_q: &mut [[f64; NX]; NX],
            jac_f: &mut [[f64; NU]; NX],
        ) {
            nominal_dynamics_jac(q, f, p, qdot, jac_q, jac_f);
        }
    }
}

/// The residual-augmented dynamics (eq. 15-16): the features, the dynamics and
/// Jacobians with the MLP given its history term or its output, and `dynamics`,
/// `dynamics_jac` computing the history term first.
fn with_residual(res: &Residual) -> TokenStream {
    let feats: Vec<TokenStream> = res
        .features
        .iter()
        .map(|&z| {
            if z < NX {
                quote!(q[#z])
            } else {
                let k = z - NX;
                quote!(f[#k])
            }
        })
        .collect();
    let feat_q = if res.features.iter().any(|&z| z < NX) { ident("q") } else { ident("_q") };
    let feat_f = if res.features.iter().any(|&z| z >= NX) { ident("f") } else { ident("_f") };
    let mut add_y = Vec::new();
    let mut add_jac = Vec::new();
    for (o, axis) in res.outputs.iter().enumerate() {
        let row = 3 + axis.index();
        add_y.push(quote!(qdot[#row] += y[#o];));
        for (k, &z) in res.features.iter().enumerate() {
            if z < NX {
                add_jac.push(quote!(jac_q[#row][#z] += dy[#o][#k];));
            } else {
                let c = z - NX;
                add_jac.push(quote!(jac_f[#row][#c] += dy[#o][#k];));
            }
        }
    }
    let held = if res.held_over_stages() { held_dynamics(res) } else { quote!() };
    quote! {
        /// The residual's per-sample features at `(q, f)`: the newest sample of the
        /// MLP input window (`[residual] features`).
        #[inline]
        pub fn residual_features(#feat_q: &[f64; NX], #feat_f: &[f64; NU]) -> [f64; RESIDUAL_FEATURES] {
            [#(#feats),*]
        }

        /// Dynamics with the MLP residual added to the acceleration rows (eq. 15-16),
        /// given the history part of the first layer, [`residual::history_term`].
        #[inline]
        pub fn dynamics_with_term(
            q: &[f64; NX],
            f: &[f64; NU],
            p: &[f64; NP],
            weights: &ResidualWeights,
            term: &HistoryTerm,
            qdot: &mut [f64; NX],
        ) {
            nominal_dynamics(q, f, p, qdot);
            let mut y = [0.0; RESIDUAL_OUTPUTS];
            residual::forward(weights, term, &residual_features(q, f), &mut y);
            #(#add_y)*
        }

        /// [`dynamics_with_term`] and its exact Jacobians: the nominal ones plus the
        /// MLP's, through its dependence on the newest sample. The history is data.
        #[inline]
        pub fn dynamics_jac_with_term(
            q: &[f64; NX],
            f: &[f64; NU],
            p: &[f64; NP],
            weights: &ResidualWeights,
            term: &HistoryTerm,
            qdot: &mut [f64; NX],
            jac_q: &mut [[f64; NX]; NX],
            jac_f: &mut [[f64; NU]; NX],
        ) {
            let mut y = [0.0; RESIDUAL_OUTPUTS];
            let mut dy = [[0.0; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS];
            residual::forward_jac(weights, term, &residual_features(q, f), &mut y, &mut dy);
            dynamics_jac_with_output(q, f, p, &y, &dy, qdot, jac_q, jac_f);
        }

        /// [`dynamics_jac_with_term`] given the MLP's output `y` and its Jacobian `dy`
        /// at `(q, f)` (e.g. from [`residual::forward_jac_batch`]).
        #[inline]
        pub fn dynamics_jac_with_output(
            q: &[f64; NX],
            f: &[f64; NU],
            p: &[f64; NP],
            y: &[f64; RESIDUAL_OUTPUTS],
            dy: &[[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS],
            qdot: &mut [f64; NX],
            jac_q: &mut [[f64; NX]; NX],
            jac_f: &mut [[f64; NU]; NX],
        ) {
            nominal_dynamics_jac(q, f, p, qdot, jac_q, jac_f);
            #(#add_y)*
            #(#add_jac)*
        }

        /// Continuous-time dynamics with the MLP residual: `q_dot = f_F(q, f, p) + [0; y]`
        /// (eq. 16), where `y` is the MLP of `[features(q, f), history]`.
        #[inline]
        pub fn dynamics(
            q: &[f64; NX],
            f: &[f64; NU],
            p: &[f64; NP],
            weights: &ResidualWeights,
            history: &History,
            qdot: &mut [f64; NX],
        ) {
            let mut term = [0.0; RESIDUAL_HIDDEN[0]];
            residual::history_term(weights, history, &mut term);
            dynamics_with_term(q, f, p, weights, &term, qdot);
        }

        /// [`dynamics`] with its exact Jacobians `jac_q = d q_dot / d q`, `jac_f = d q_dot / d f`.
        #[inline]
        pub fn dynamics_jac(
            q: &[f64; NX],
            f: &[f64; NU],
            p: &[f64; NP],
            weights: &ResidualWeights,
            history: &History,
            qdot: &mut [f64; NX],
            jac_q: &mut [[f64; NX]; NX],
            jac_f: &mut [[f64; NU]; NX],
        ) {
            let mut term = [0.0; RESIDUAL_HIDDEN[0]];
            residual::history_term(weights, history, &mut term);
            dynamics_jac_with_term(q, f, p, weights, &term, qdot, jac_q, jac_f);
        }

        #held
    }
}

/// `dynamics_jac_held`: the dynamics with the residual's output held, for a
/// `residual.newest` without states: the nominal Jacobians plus the residual's
/// with respect to the thrusts it sees (with respect to the state it has none).
fn held_dynamics(res: &Residual) -> TokenStream {
    let mut add_y = Vec::new();
    let mut add_jac = Vec::new();
    for (o, axis) in res.outputs.iter().enumerate() {
        let row = 3 + axis.index();
        add_y.push(quote!(qdot[#row] += y[#o];));
        for &k in &res.newest {
            let c = res.features[k] - NX;
            add_jac.push(quote!(jac_f[#row][#c] += dy[#o][#k];));
        }
    }
    let held_value = quote! {
        /// The dynamics with the residual held at its output `y`: the nominal ones plus
        /// `y` on the acceleration rows. With a `residual.newest` of thrusts only (or
        /// none) the residual is the same at every RK4 stage of a step, so a step needs
        /// the network once.
        #[inline]
        pub fn dynamics_held(
            q: &[f64; NX],
            f: &[f64; NU],
            p: &[f64; NP],
            y: &[f64; RESIDUAL_OUTPUTS],
            qdot: &mut [f64; NX],
        ) {
            nominal_dynamics(q, f, p, qdot);
            #(#add_y)*
        }
    };
    let held_jac = if res.newest.is_empty() {
        quote! {
            /// The dynamics with the residual held at its output `y`, and their exact
            /// Jacobians. `residual.newest` is empty: the network sees only the history,
            /// so within the horizon its output is a constant acceleration and adds
            /// nothing to the Jacobians, which are the nominal ones.
            #[inline]
            pub fn dynamics_jac_held(
                q: &[f64; NX],
                f: &[f64; NU],
                p: &[f64; NP],
                y: &[f64; RESIDUAL_OUTPUTS],
                qdot: &mut [f64; NX],
                jac_q: &mut [[f64; NX]; NX],
                jac_f: &mut [[f64; NU]; NX],
            ) {
                nominal_dynamics_jac(q, f, p, qdot, jac_q, jac_f);
                #(#add_y)*
            }
        }
    } else {
        quote! {
            /// The dynamics with the residual held at its output `y`, and their exact
            /// Jacobians, given the network's Jacobian `dy` with respect to the newest
            /// sample's features. `residual.newest` names thrusts only, so the residual
            /// depends on the state through none of them: `jac_q` is the nominal one
            /// and `jac_f` gains the columns of `dy` of the thrusts in `residual.newest`
            /// (the others are zero for weights that fit the structure). What an RK4
            /// stage needs when the residual is held over an interval.
            #[inline]
            pub fn dynamics_jac_held(
                q: &[f64; NX],
                f: &[f64; NU],
                p: &[f64; NP],
                y: &[f64; RESIDUAL_OUTPUTS],
                dy: &[[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS],
                qdot: &mut [f64; NX],
                jac_q: &mut [[f64; NX]; NX],
                jac_f: &mut [[f64; NU]; NX],
            ) {
                nominal_dynamics_jac(q, f, p, qdot, jac_q, jac_f);
                #(#add_y)*
                #(#add_jac)*
            }
        }
    };
    quote!(#held_value #held_jac)
}

fn entry(n: Node) -> Entry {
    match n {
        Node::Const(bits) if f64::from_bits(bits) == 0.0 => Entry::Zero,
        Node::Const(bits) => Entry::Const(f64::from_bits(bits)),
        _ => Entry::Variable,
    }
}
