//! `src/rk4.rs` of the generated crate: the RK4 step and its exact forward
//! sensitivities.
//!
//! For `z = (q0, f)` and a step `h`, the stage states `q_i` have sensitivities
//! `S_i = d q_i / d z` and the stage slopes `k_i = F(q_i, f)` have
//! `K_i = J_q(q_i) S_i + [0 | J_f(q_i)]`. With `S_1 = S`, `S_2 = S + h/2 K_1`,
//! `S_3 = S + h/2 K_2`, `S_4 = S + h K_3`, the step's sensitivity is
//! `S + h/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`: the derivative of the computed step,
//! not of the continuous flow, so it is exact for what the optimiser uses.
//! Substeps chain by starting the next substep from the previous `S`.
//!
//! `K_i = J_q S_i` is emitted unrolled over the Jacobian's structural nonzeros
//! (known symbolically), with constant entries folded in.

use super::dynamics::{Entry, Patterns};
use super::numfmt::{self, NanConstant};
use crate::model::NX;
use crate::spec::Residual;
use proc_macro2::{Ident, TokenStream};
use quote::{format_ident, quote};

/// Emits the module from the Jacobian patterns of the full model and, for a
/// residual held over the RK4 stages, those of the held dynamics.
pub fn emit(
    residual: Option<&Residual>,
    nu: usize,
    pattern_q: &[[Entry; NX]; NX],
    pattern_f: &[[Entry; NX]],
    held: Option<&Patterns>,
) -> Result<TokenStream, NanConstant> {
    let has_residual = residual.is_some();
    let residual_use = if has_residual {
        quote!(
            use crate::residual::{self, History, HistoryTerm, ResidualWeights};
            use crate::RESIDUAL_HIDDEN;
        )
    } else {
        quote!()
    };
    let helpers = stage_helpers(nu, pattern_q, pattern_f)?;
    let calls = Calls::new(has_residual);
    let held_step = residual.is_some_and(|r| r.held_over_stages());
    let step = if held_step { step_held(&calls) } else { step(has_residual, &calls) };
    let step_jac = step_jac(has_residual, &calls);
    let batch = match (residual, held) {
        (Some(res), Some((held_q, held_f))) => {
            let doc = " [`stage_sensitivity`] for the dynamics with the residual held\n ([`model::dynamics_jac_held`]): over their structural nonzeros, the nominal\n ones in `jac_q` (a held residual does not depend on the state).";
            let sens = stage_sensitivity(&format_ident!("stage_sensitivity_held"), doc, nu, held_q, held_f)?;
            let held_step = step_jac_held(res);
            let batch = step_batch_held(res);
            quote!(#sens #held_step #batch)
        }
        (Some(_), None) => step_batch(),
        (None, _) => quote!(),
    };
    Ok(quote! {
        //! The RK4 discretisation `q+ = Phi(q, f)` over one control period and its exact
        //! forward sensitivities `A = d q+ / d q`, `B = d q+ / d f`, propagated through
        //! the four stages.
        use crate::model;
        use crate::{DT, NP, NU, NX, SUBSTEPS};
        #residual_use

        /// Columns of a sensitivity matrix: the `NX` initial states, then the `NU` inputs.
        pub const NZ: usize = NX + NU;

        /// The integration step: `DT / SUBSTEPS`.
        pub const H: f64 = DT / SUBSTEPS as f64;

        #helpers

        #step

        #step_jac

        #batch
    })
}

/// How the step functions call the model, with or without the residual.
struct Calls {
    /// Extra arguments of the model calls (`weights, &term,`).
    extra_args: TokenStream,
    /// Extra parameters of the public step functions (`weights`, `history`).
    extra_params: TokenStream,
    /// The history term, computed once per step.
    term_setup: TokenStream,
    /// The dynamics.
    eval: TokenStream,
    /// The dynamics with their Jacobians.
    eval_jac: TokenStream,
}

impl Calls {
    fn new(has_residual: bool) -> Self {
        let (extra_args, extra_params, term_setup, eval, eval_jac) = if has_residual {
            (
                quote!(weights, &term,),
                quote!(weights: &ResidualWeights, history: &History,),
                quote! {
                    let mut term = [0.0; RESIDUAL_HIDDEN[0]];
                    residual::history_term(weights, history, &mut term);
                },
                quote!(model::dynamics_with_term),
                quote!(model::dynamics_jac_with_term),
            )
        } else {
            (quote!(), quote!(), quote!(), quote!(model::nominal_dynamics), quote!(model::nominal_dynamics_jac))
        };
        Calls { extra_args, extra_params, term_setup, eval, eval_jac }
    }
}

/// `offset`, `offset_sensitivity` and `stage_sensitivity`: the stage arithmetic,
/// with `K = J_q S + [0 | J_f]` unrolled over the Jacobians' structural nonzeros.
fn stage_helpers(
    nu: usize,
    pattern_q: &[[Entry; NX]; NX],
    pattern_f: &[[Entry; NX]],
) -> Result<TokenStream, NanConstant> {
    let doc = " A stage slope's sensitivity `K = J_q S + [0 | J_f]`, over the structural\n nonzeros of the model's Jacobians only.";
    let sens = stage_sensitivity(&format_ident!("stage_sensitivity"), doc, nu, pattern_q, pattern_f)?;
    Ok(quote! {
    /// `q + c k`.
    #[inline(always)]
    fn offset(q: &[f64; NX], c: f64, k: &[f64; NX]) -> [f64; NX] {
        let mut out = *q;
        for i in 0..NX {
            out[i] += c * k[i];
        }
        out
    }

    /// `S + c K` for sensitivity matrices.
    #[inline(always)]
    fn offset_sensitivity(s: &[[f64; NZ]; NX], c: f64, k: &[[f64; NZ]; NX]) -> [[f64; NZ]; NX] {
        let mut out = *s;
        for i in 0..NX {
            for j in 0..NZ {
                out[i][j] += c * k[i][j];
            }
        }
        out
    }

    #sens
    })
}

/// A stage-sensitivity function `name`: `K = J_q S + [0 | J_f]` unrolled over
/// the given Jacobian patterns.
fn stage_sensitivity(
    name: &Ident,
    doc: &str,
    nu: usize,
    pattern_q: &[[Entry; NX]; NX],
    pattern_f: &[[Entry; NX]],
) -> Result<TokenStream, NanConstant> {
    // K = J_q S + [0 | J_f], unrolled over the pattern.
    let mut rows = Vec::new();
    for i in 0..NX {
        let mut terms = Vec::new();
        for j in 0..NX {
            match pattern_q[i][j] {
                Entry::Zero => {}
                Entry::Const(c) if c == 1.0 => terms.push(quote!(s[#j][c])),
                Entry::Const(c) => {
                    let lit = numfmt::float_tokens(c, "a constant Jacobian entry")?;
                    terms.push(quote!(#lit * s[#j][c]));
                }
                Entry::Variable => terms.push(quote!(jac_q[#i][#j] * s[#j][c])),
            }
        }
        if !terms.is_empty() {
            rows.push(quote!(k[#i][c] = #(#terms)+*;));
        }
    }
    let mut input_terms = Vec::new();
    for (kk, col) in pattern_f.iter().enumerate().take(nu) {
        for (i, e) in col.iter().enumerate() {
            let z = NX + kk;
            match e {
                Entry::Zero => {}
                Entry::Const(c) => {
                    let lit = numfmt::float_tokens(*c, "a constant Jacobian entry")?;
                    input_terms.push(quote!(k[#i][#z] += #lit;));
                }
                Entry::Variable => input_terms.push(quote!(k[#i][#z] += jac_f[#i][#kk];)),
            }
        }
    }
    let uses_jac_f = pattern_f.iter().any(|c| c.contains(&Entry::Variable));
    let uses_jac_q = pattern_q.iter().any(|r| r.contains(&Entry::Variable));
    let jf = if uses_jac_f { quote!(jac_f) } else { quote!(_jac_f) };
    let jq = if uses_jac_q { quote!(jac_q) } else { quote!(_jac_q) };
    let doc = super::code::doc_lines(doc);
    Ok(quote! {
    #doc
    #[inline(always)]
    fn #name(
        #jq: &[[f64; NX]; NX],
        #jf: &[[f64; NU]; NX],
        s: &[[f64; NZ]; NX],
    ) -> [[f64; NZ]; NX] {
        let mut k = [[0.0; NZ]; NX];
        for c in 0..NZ {
            #(#rows)*
        }
        #(#input_terms)*
        k
    }
    })
}

/// `rk4_step`: one step of `DT` in `SUBSTEPS` substeps.
fn step(has_residual: bool, calls: &Calls) -> TokenStream {
    let Calls { extra_args, extra_params, term_setup, eval, .. } = calls;
    let body = rk4_loop(eval, extra_args);
    let step_doc = if has_residual {
        " One RK4 step of `DT` (in `SUBSTEPS` substeps) of [`model::dynamics`], the dynamics with the MLP residual, with thrust `f` held."
    } else {
        " One RK4 step of `DT` (in `SUBSTEPS` substeps) of [`model::dynamics`], with thrust `f` held."
    };
    quote! {
    #[doc = #step_doc]
    pub fn rk4_step(q: &[f64; NX], f: &[f64; NU], p: &[f64; NP], #extra_params q_next: &mut [f64; NX]) {
        #term_setup
        #body
    }
    }
}

/// The substeps of one RK4 step from `q` into `q_next`, the model called as
/// `eval(q, f, p, extra_args.. k)`: the body every value step shares.
fn rk4_loop(eval: &TokenStream, extra_args: &TokenStream) -> TokenStream {
    quote! {
        let mut qs = *q;
        for _ in 0..SUBSTEPS {
            let mut k1 = [0.0; NX];
            let mut k2 = [0.0; NX];
            let mut k3 = [0.0; NX];
            let mut k4 = [0.0; NX];
            #eval(&qs, f, p, #extra_args &mut k1);
            #eval(&offset(&qs, 0.5 * H, &k1), f, p, #extra_args &mut k2);
            #eval(&offset(&qs, 0.5 * H, &k2), f, p, #extra_args &mut k3);
            #eval(&offset(&qs, H, &k3), f, p, #extra_args &mut k4);
            for i in 0..NX {
                qs[i] += H / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        *q_next = qs;
    }
}

/// The substeps of one RK4 step with its forward sensitivities, into `q_next`,
/// `a` and `b`: the model and its Jacobians as `eval_jac(q, f, p, extra_args..
/// k, jac_q, jac_f)`, each stage's sensitivity by `sensitivity` (the general
/// or the held-residual sparsity). The body every sensitivity step shares.
fn rk4_jac_loop(eval_jac: &TokenStream, extra_args: &TokenStream, sensitivity: &Ident) -> TokenStream {
    quote! {
        let mut qs = *q;
        let mut s = [[0.0; NZ]; NX];
        for (i, row) in s.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        let mut jac_q = [[0.0; NX]; NX];
        let mut jac_f = [[0.0; NU]; NX];
        for _ in 0..SUBSTEPS {
            let mut k1 = [0.0; NX];
            let mut k2 = [0.0; NX];
            let mut k3 = [0.0; NX];
            let mut k4 = [0.0; NX];

            #eval_jac(&qs, f, p, #extra_args &mut k1, &mut jac_q, &mut jac_f);
            let ks1 = #sensitivity(&jac_q, &jac_f, &s);

            let q2 = offset(&qs, 0.5 * H, &k1);
            #eval_jac(&q2, f, p, #extra_args &mut k2, &mut jac_q, &mut jac_f);
            let ks2 = #sensitivity(&jac_q, &jac_f, &offset_sensitivity(&s, 0.5 * H, &ks1));

            let q3 = offset(&qs, 0.5 * H, &k2);
            #eval_jac(&q3, f, p, #extra_args &mut k3, &mut jac_q, &mut jac_f);
            let ks3 = #sensitivity(&jac_q, &jac_f, &offset_sensitivity(&s, 0.5 * H, &ks2));

            let q4 = offset(&qs, H, &k3);
            #eval_jac(&q4, f, p, #extra_args &mut k4, &mut jac_q, &mut jac_f);
            let ks4 = #sensitivity(&jac_q, &jac_f, &offset_sensitivity(&s, H, &ks3));

            for i in 0..NX {
                qs[i] += H / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                for j in 0..NZ {
                    s[i][j] += H / 6.0 * (ks1[i][j] + 2.0 * ks2[i][j] + 2.0 * ks3[i][j] + ks4[i][j]);
                }
            }
        }
        *q_next = qs;
        for i in 0..NX {
            a[i].copy_from_slice(&s[i][..NX]);
            b[i].copy_from_slice(&s[i][NX..]);
        }
    }
}

/// `rk4_step` for a residual held over the RK4 stages: the network once per step.
fn step_held(calls: &Calls) -> TokenStream {
    let Calls { extra_params, term_setup, .. } = calls;
    let body = rk4_loop(&quote!(model::dynamics_held), &quote!(&y,));
    quote! {
    /// One RK4 step of `DT` (in `SUBSTEPS` substeps) of [`model::dynamics`], the dynamics
    /// with the MLP residual, with thrust `f` held. `residual.newest` names no state, so
    /// the network's input is the same at every stage and substep: it is evaluated once
    /// and held ([`model::dynamics_held`]). For weights that fit the structure this is
    /// the step of [`model::dynamics`] up to rounding.
    pub fn rk4_step(q: &[f64; NX], f: &[f64; NU], p: &[f64; NP], #extra_params q_next: &mut [f64; NX]) {
        #term_setup
        let mut y = [0.0; crate::RESIDUAL_OUTPUTS];
        residual::forward(weights, &term, &model::residual_features(q, f), &mut y);
        #body
    }
    }
}

/// `rk4_step_jac` (with a residual, `rk4_step_jac_with_term` and the wrapper that
/// computes the history term first): the step and its exact sensitivities.
fn step_jac(has_residual: bool, calls: &Calls) -> TokenStream {
    let Calls { extra_args, eval_jac, .. } = calls;
    // The kernel's `term` is already a reference.
    let args = if has_residual { quote!(weights, term,) } else { extra_args.clone() };
    let body = rk4_jac_loop(eval_jac, &args, &format_ident!("stage_sensitivity"));
    // With a residual, the sensitivity kernel takes the history term, so a caller that
    // linearises many intervals with one history (the whole horizon) computes it once.
    let (jac_name, jac_params, jac_doc, wrapper) = if has_residual {
        (
            quote!(rk4_step_jac_with_term),
            quote!(weights: &ResidualWeights, term: &HistoryTerm,),
            " [`rk4_step_jac`] given the history part of the MLP's first layer, [`residual::history_term`].",
            quote! {
                /// [`rk4_step`] and its exact sensitivities `a = d q_next / d q` and
                /// `b = d q_next / d f` (the derivative of this RK4 step, not finite differences).
                pub fn rk4_step_jac(
                    q: &[f64; NX],
                    f: &[f64; NU],
                    p: &[f64; NP],
                    weights: &ResidualWeights,
                    history: &History,
                    q_next: &mut [f64; NX],
                    a: &mut [[f64; NX]; NX],
                    b: &mut [[f64; NU]; NX],
                ) {
                    let mut term = [0.0; RESIDUAL_HIDDEN[0]];
                    residual::history_term(weights, history, &mut term);
                    rk4_step_jac_with_term(q, f, p, weights, &term, q_next, a, b);
                }
            },
        )
    } else {
        (
            quote!(rk4_step_jac),
            quote!(),
            " [`rk4_step`] and its exact sensitivities `a = d q_next / d q` and `b = d q_next / d f` (the derivative of this RK4 step, not finite differences).",
            quote!(),
        )
    };
    quote! {
    #wrapper

    #[doc = #jac_doc]
    pub fn #jac_name(
        q: &[f64; NX],
        f: &[f64; NU],
        p: &[f64; NP],
        #jac_params
        q_next: &mut [f64; NX],
        a: &mut [[f64; NX]; NX],
        b: &mut [[f64; NU]; NX],
    ) {
        #body
    }
    }
}

/// `StepBatch` and `rk4_step_jac_batch`: the step's sensitivities for many
/// intervals at once, each stage's MLP as one batch (with a residual only).
fn step_batch() -> TokenStream {
    quote! {
        /// Working storage of [`rk4_step_jac_batch`] for `B` intervals (about
        /// `1.3 kB B` plus the MLP's batch scratch: box it).
        #[derive(Clone, Debug, PartialEq)]
        pub struct StepBatch<const B: usize> {
            /// Each interval's substep start and its sensitivity.
            qs: [[f64; NX]; B],
            s: [[[f64; NZ]; NX]; B],
            /// The current stage's state.
            stage: [[f64; NX]; B],
            /// The previous stage's slope and its sensitivity.
            k: [[f64; NX]; B],
            ks: [[[f64; NZ]; NX]; B],
            /// The weighted sums `k1 + 2 k2 + 2 k3 + k4` and their sensitivities.
            sum: [[f64; NX]; B],
            sums: [[[f64; NZ]; NX]; B],
            /// The MLP's inputs, outputs and Jacobians at the stage.
            features: [[f64; crate::RESIDUAL_FEATURES]; B],
            y: [[f64; crate::RESIDUAL_OUTPUTS]; B],
            dy: [[[f64; crate::RESIDUAL_FEATURES]; crate::RESIDUAL_OUTPUTS]; B],
            mlp: residual::BatchScratch<B>,
        }

        impl<const B: usize> StepBatch<B> {
            /// All zeros.
            pub const ZERO: Self = Self {
                qs: [[0.0; NX]; B],
                s: [[[0.0; NZ]; NX]; B],
                stage: [[0.0; NX]; B],
                k: [[0.0; NX]; B],
                ks: [[[0.0; NZ]; NX]; B],
                sum: [[0.0; NX]; B],
                sums: [[[0.0; NZ]; NX]; B],
                features: [[0.0; crate::RESIDUAL_FEATURES]; B],
                y: [[0.0; crate::RESIDUAL_OUTPUTS]; B],
                dy: [[[0.0; crate::RESIDUAL_FEATURES]; crate::RESIDUAL_OUTPUTS]; B],
                mlp: residual::BatchScratch::ZERO,
            };
        }

        /// [`rk4_step_jac_with_term`] for `B` intervals that share the history term,
        /// stage by stage: each stage's MLP runs for all intervals at once
        /// ([`residual::forward_jac_batch`]), since stage `s` of an interval only needs
        /// its stage `s - 1`. The same numbers up to rounding.
        pub fn rk4_step_jac_batch<const B: usize>(
            q: &[[f64; NX]; B],
            f: &[[f64; NU]; B],
            p: &[f64; NP],
            weights: &ResidualWeights,
            term: &HistoryTerm,
            q_next: &mut [[f64; NX]; B],
            a: &mut [[[f64; NX]; NX]; B],
            b: &mut [[[f64; NU]; NX]; B],
            w: &mut StepBatch<B>,
        ) {
            for c in 0..B {
                w.qs[c] = q[c];
                w.s[c] = [[0.0; NZ]; NX];
                for i in 0..NX {
                    w.s[c][i][i] = 1.0;
                }
            }
            let mut jac_q = [[0.0; NX]; NX];
            let mut jac_f = [[0.0; NU]; NX];
            for _ in 0..SUBSTEPS {
                // (offset of the stage state along the previous slope, weight in the sum)
                for (stage, (shift, weight)) in [(0.0, 1.0), (0.5 * H, 2.0), (0.5 * H, 2.0), (H, 1.0)].into_iter().enumerate() {
                    for c in 0..B {
                        // Stage 1 starts at the substep's state itself: the previous
                        // slope in the scratch is from another call and is not read.
                        w.stage[c] = if stage == 0 { w.qs[c] } else { offset(&w.qs[c], shift, &w.k[c]) };
                        w.features[c] = model::residual_features(&w.stage[c], &f[c]);
                    }
                    residual::forward_jac_batch(weights, term, &w.features, &mut w.y, &mut w.dy, &mut w.mlp);
                    for c in 0..B {
                        let mut slope = [0.0; NX];
                        model::dynamics_jac_with_output(&w.stage[c], &f[c], p, &w.y[c], &w.dy[c], &mut slope, &mut jac_q, &mut jac_f);
                        let s_in = if stage == 0 { w.s[c] } else { offset_sensitivity(&w.s[c], shift, &w.ks[c]) };
                        let ks = stage_sensitivity(&jac_q, &jac_f, &s_in);
                        for i in 0..NX {
                            if stage == 0 {
                                w.sum[c][i] = slope[i];
                                w.sums[c][i] = ks[i];
                            } else {
                                w.sum[c][i] += weight * slope[i];
                                for j in 0..NZ {
                                    w.sums[c][i][j] += weight * ks[i][j];
                                }
                            }
                        }
                        w.k[c] = slope;
                        w.ks[c] = ks;
                    }
                }
                for c in 0..B {
                    for i in 0..NX {
                        w.qs[c][i] += H / 6.0 * w.sum[c][i];
                        for j in 0..NZ {
                            w.s[c][i][j] += H / 6.0 * w.sums[c][i][j];
                        }
                    }
                }
            }
            for c in 0..B {
                q_next[c] = w.qs[c];
                for i in 0..NX {
                    a[c][i].copy_from_slice(&w.s[c][i][..NX]);
                    b[c][i].copy_from_slice(&w.s[c][i][NX..]);
                }
            }
        }
    }
}

/// `rk4_step_jac_held`: [`step_jac`]'s recursion on the dynamics with the
/// residual held at `y` (its thrust Jacobian `dy`), for one interval.
fn step_jac_held(res: &Residual) -> TokenStream {
    let (dy_param, dy_arg) = if res.newest.is_empty() {
        (quote!(), quote!())
    } else {
        (quote!(dy: &[[f64; crate::RESIDUAL_FEATURES]; crate::RESIDUAL_OUTPUTS],), quote!(dy,))
    };
    let doc = if res.newest.is_empty() {
        " [`rk4_step_jac_with_term`] with the residual held at its output `y`: the nominal\n dynamics plus a constant acceleration. `residual.newest` is empty, so the network\n sees only the history and this is exact; the residual adds nothing to `a` and `b`."
    } else {
        " [`rk4_step_jac_with_term`] with the residual held at its output `y` over the\n stages, with its thrust Jacobian `dy`. `residual.newest` names thrusts only, so\n within an interval (thrust held) the network's input is the same at every stage:\n for weights that fit the structure this is the same step, and the residual's\n state Jacobian is exactly zero."
    };
    let doc = super::code::doc_lines(doc);
    let body =
        rk4_jac_loop(&quote!(model::dynamics_jac_held), &quote!(y, #dy_arg), &format_ident!("stage_sensitivity_held"));
    quote! {
    #doc
    pub fn rk4_step_jac_held(
        q: &[f64; NX],
        f: &[f64; NU],
        p: &[f64; NP],
        y: &[f64; crate::RESIDUAL_OUTPUTS],
        #dy_param
        q_next: &mut [f64; NX],
        a: &mut [[f64; NX]; NX],
        b: &mut [[f64; NU]; NX],
    ) {
        #body
    }
    }
}

/// `StepBatch` and `rk4_step_jac_batch` for a residual held over the RK4 stages:
/// the MLP once per interval (all intervals in one batch), then each interval's
/// step with it held.
fn step_batch_held(res: &Residual) -> TokenStream {
    if res.newest.is_empty() {
        return quote! {
            /// Working storage of [`rk4_step_jac_batch`]: the residual's output of each
            /// of the `B` intervals (with an empty `residual.newest`, the same for all).
            #[derive(Clone, Debug, PartialEq)]
            pub struct StepBatch<const B: usize> {
                /// The residual's output, held over each interval.
                y: [[f64; crate::RESIDUAL_OUTPUTS]; B],
            }

            impl<const B: usize> StepBatch<B> {
                /// All zeros.
                pub const ZERO: Self = Self { y: [[0.0; crate::RESIDUAL_OUTPUTS]; B] };
            }

            /// [`rk4_step_jac_with_term`] for `B` intervals that share the history term.
            /// `residual.newest` is empty: the network sees only the history, so its output
            /// is one constant acceleration for the whole horizon, computed once
            /// ([`residual::forward`]; the newest sample's columns are zero, so its
            /// features do not matter), and each interval's step holds it
            /// ([`rk4_step_jac_held`]). For weights that fit the structure the same numbers
            /// as the per-stage path up to rounding.
            pub fn rk4_step_jac_batch<const B: usize>(
                q: &[[f64; NX]; B],
                f: &[[f64; NU]; B],
                p: &[f64; NP],
                weights: &ResidualWeights,
                term: &HistoryTerm,
                q_next: &mut [[f64; NX]; B],
                a: &mut [[[f64; NX]; NX]; B],
                b: &mut [[[f64; NU]; NX]; B],
                w: &mut StepBatch<B>,
            ) {
                let mut y = [0.0; crate::RESIDUAL_OUTPUTS];
                residual::forward(weights, term, &[0.0; crate::RESIDUAL_FEATURES], &mut y);
                for c in 0..B {
                    w.y[c] = y;
                    rk4_step_jac_held(&q[c], &f[c], p, &w.y[c], &mut q_next[c], &mut a[c], &mut b[c]);
                }
            }
        };
    }
    quote! {
        /// Working storage of [`rk4_step_jac_batch`] for `B` intervals: the MLP's
        /// inputs, outputs and Jacobians, one per interval, and its batch scratch (box it).
        #[derive(Clone, Debug, PartialEq)]
        pub struct StepBatch<const B: usize> {
            /// Each interval's newest sample, at its start (only the thrusts are read).
            features: [[f64; crate::RESIDUAL_FEATURES]; B],
            /// The MLP's outputs and their Jacobians, held over the interval's stages.
            y: [[f64; crate::RESIDUAL_OUTPUTS]; B],
            dy: [[[f64; crate::RESIDUAL_FEATURES]; crate::RESIDUAL_OUTPUTS]; B],
            mlp: residual::BatchScratch<B>,
        }

        impl<const B: usize> StepBatch<B> {
            /// All zeros.
            pub const ZERO: Self = Self {
                features: [[0.0; crate::RESIDUAL_FEATURES]; B],
                y: [[0.0; crate::RESIDUAL_OUTPUTS]; B],
                dy: [[[0.0; crate::RESIDUAL_FEATURES]; crate::RESIDUAL_OUTPUTS]; B],
                mlp: residual::BatchScratch::ZERO,
            };
        }

        /// [`rk4_step_jac_with_term`] for `B` intervals that share the history term, with
        /// the residual held over each interval's RK4 stages. `residual.newest` names
        /// thrusts only, and an interval's thrust is held, so its network input is the
        /// same at every stage and substep: the MLP runs once per interval, all intervals
        /// in one batch ([`residual::forward_jac_batch`], differentiated with respect to
        /// the thrusts in `residual.newest` only), and each interval's step holds its
        /// output ([`rk4_step_jac_held`]). For weights that fit the structure the same
        /// numbers as the per-stage path up to rounding.
        pub fn rk4_step_jac_batch<const B: usize>(
            q: &[[f64; NX]; B],
            f: &[[f64; NU]; B],
            p: &[f64; NP],
            weights: &ResidualWeights,
            term: &HistoryTerm,
            q_next: &mut [[f64; NX]; B],
            a: &mut [[[f64; NX]; NX]; B],
            b: &mut [[[f64; NU]; NX]; B],
            w: &mut StepBatch<B>,
        ) {
            for c in 0..B {
                w.features[c] = model::residual_features(&q[c], &f[c]);
            }
            residual::forward_jac_batch(weights, term, &w.features, &mut w.y, &mut w.dy, &mut w.mlp);
            for c in 0..B {
                rk4_step_jac_held(&q[c], &f[c], p, &w.y[c], &w.dy[c], &mut q_next[c], &mut a[c], &mut b[c]);
            }
        }
    }
}
