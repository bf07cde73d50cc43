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

use super::dynamics::Entry;
use super::numfmt::{self, NanConstant};
use crate::model::NX;
use proc_macro2::TokenStream;
use quote::quote;

/// Emits the module from the Jacobian patterns of the full model.
pub fn emit(
    has_residual: bool,
    nu: usize,
    pattern_q: &[[Entry; NX]; NX],
    pattern_f: &[[Entry; NX]],
) -> Result<TokenStream, NanConstant> {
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
    let (step, step_jac) = (step(has_residual, &calls), step_jac(has_residual, &calls));
    let batch = if has_residual { step_batch() } else { quote!() };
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

    /// A stage slope's sensitivity `K = J_q S + [0 | J_f]`, over the structural
    /// nonzeros of the model's Jacobians only.
    #[inline(always)]
    fn stage_sensitivity(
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
    let step_doc = if has_residual {
        " One RK4 step of `DT` (in `SUBSTEPS` substeps) of [`model::dynamics`], the dynamics with the MLP residual, with thrust `f` held."
    } else {
        " One RK4 step of `DT` (in `SUBSTEPS` substeps) of [`model::dynamics`], with thrust `f` held."
    };
    quote! {
    #[doc = #step_doc]
    pub fn rk4_step(q: &[f64; NX], f: &[f64; NU], p: &[f64; NP], #extra_params q_next: &mut [f64; NX]) {
        #term_setup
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
}

/// `rk4_step_jac` (with a residual, `rk4_step_jac_with_term` and the wrapper that
/// computes the history term first): the step and its exact sensitivities.
fn step_jac(has_residual: bool, calls: &Calls) -> TokenStream {
    let Calls { extra_args, eval_jac, .. } = calls;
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
            let ks1 = stage_sensitivity(&jac_q, &jac_f, &s);

            let q2 = offset(&qs, 0.5 * H, &k1);
            #eval_jac(&q2, f, p, #extra_args &mut k2, &mut jac_q, &mut jac_f);
            let ks2 = stage_sensitivity(&jac_q, &jac_f, &offset_sensitivity(&s, 0.5 * H, &ks1));

            let q3 = offset(&qs, 0.5 * H, &k2);
            #eval_jac(&q3, f, p, #extra_args &mut k3, &mut jac_q, &mut jac_f);
            let ks3 = stage_sensitivity(&jac_q, &jac_f, &offset_sensitivity(&s, 0.5 * H, &ks2));

            let q4 = offset(&qs, H, &k3);
            #eval_jac(&q4, f, p, #extra_args &mut k4, &mut jac_q, &mut jac_f);
            let ks4 = stage_sensitivity(&jac_q, &jac_f, &offset_sensitivity(&s, H, &ks3));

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
