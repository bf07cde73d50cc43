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
    let uses_jac_f = pattern_f.iter().any(|c| c.contains(&Entry::Variable));
    let uses_jac_q = pattern_q.iter().any(|r| r.contains(&Entry::Variable));
    let jf = if uses_jac_f { quote!(jac_f) } else { quote!(_jac_f) };
    let jq = if uses_jac_q { quote!(jac_q) } else { quote!(_jac_q) };

    let residual_use = if has_residual {
        quote!(
            use crate::residual::{self, History, HistoryTerm, ResidualWeights};
            use crate::RESIDUAL_HIDDEN;
        )
    } else {
        quote!()
    };
    let step_doc = if has_residual {
        " One RK4 step of `DT` (in `SUBSTEPS` substeps) of [`model::dynamics`], the dynamics with the MLP residual, with thrust `f` held."
    } else {
        " One RK4 step of `DT` (in `SUBSTEPS` substeps) of [`model::dynamics`], with thrust `f` held."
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
    })
}
