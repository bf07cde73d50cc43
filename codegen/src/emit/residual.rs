//! `src/residual.rs` of the generated crate: the MLP residual of section IV-A
//! as loops over fixed-size arrays.
//!
//! The weights are runtime data in a `ResidualWeights` struct (one field per
//! layer, PyTorch's `[out][in]` order), so retraining never changes generated
//! code. The first layer splits into the newest sample (which the optimiser
//! moves, so it is differentiated) and the history (data, folded once per
//! call into `HistoryTerm`). The Jacobian is reverse mode: there are fewer
//! outputs (3) than differentiated inputs (7).

use super::code::MathUse;
use crate::spec::{Activation, Residual};
use proc_macro2::{Ident, TokenStream};
use quote::{format_ident, quote};

/// Tokens for the size of layer `l`'s output (`l` = hidden count is the output layer).
fn width(res: &Residual, l: usize) -> TokenStream {
    if l < res.hidden.len() {
        quote!(RESIDUAL_HIDDEN[#l])
    } else {
        quote!(RESIDUAL_OUTPUTS)
    }
}

/// Tokens for the size of layer `l`'s input.
fn fan_in(res: &Residual, l: usize) -> TokenStream {
    if l == 0 {
        quote!(RESIDUAL_INPUTS)
    } else {
        width(res, l - 1)
    }
}

fn names(l: usize) -> (Ident, Ident, Ident, Ident) {
    (format_ident!("w{}", l), format_ident!("b{}", l), format_ident!("a{}", l), format_ident!("d{}", l))
}

/// Emits the module.
pub fn emit(res: &Residual, math: &mut MathUse) -> TokenStream {
    let layers = res.hidden.len() + 1;
    let out = res.hidden.len();

    // Struct fields and flat (de)serialisation, layer by layer.
    let mut fields = Vec::new();
    let mut zero = Vec::new();
    let mut load = Vec::new();
    let mut store = Vec::new();
    for l in 0..layers {
        let (w, b, _, _) = names(l);
        let (rows, cols) = (width(res, l), fan_in(res, l));
        let what = if l == out { "output layer".to_string() } else { format!("hidden layer {}", l + 1) };
        let wdoc = format!(" Weights of the {what}, `[out][in]` (PyTorch's `nn.Linear.weight` layout).");
        let bdoc = format!(" Biases of the {what}.");
        fields.push(quote! {
            #[doc = #wdoc]
            pub #w: [[f64; #cols]; #rows],
            #[doc = #bdoc]
            pub #b: [f64; #rows],
        });
        zero.push(quote!(#w: [[0.0; #cols]; #rows], #b: [0.0; #rows],));
        load.push(quote! {
            let (head, tail) = rest.split_at(#rows * #cols);
            self.#w.as_flattened_mut().copy_from_slice(head);
            let (head, tail) = tail.split_at(#rows);
            self.#b.copy_from_slice(head);
            rest = tail;
        });
        store.push(quote! {
            let (head, tail) = rest.split_at_mut(#rows * #cols);
            head.copy_from_slice(self.#w.as_flattened());
            let (head, tail) = tail.split_at_mut(#rows);
            head.copy_from_slice(&self.#b);
            rest = tail;
        });
    }

    // The activation's value and slope; tanh is the one the spec language offers.
    let Activation::Tanh = res.activation;
    math.insert("tanh");
    let act = |s: TokenStream| quote!(tanh(#s));
    // Forward pass; `slopes` also records the activation derivative per unit.
    let forward_layers = |slopes: bool, act: &dyn Fn(TokenStream) -> TokenStream| {
        let mut code = Vec::new();
        for l in 0..out {
            let (w, b, a, d) = names(l);
            let rows = width(res, l);
            let pre = if l == 0 {
                quote!(term[i] + dot(&weights.w0[i][..RESIDUAL_FEATURES], features))
            } else {
                let prev = names(l - 1).2;
                quote!(weights.#b[i] + dot(&weights.#w[i], &#prev))
            };
            let value = act(quote!(s));
            let slope = quote!(1.0 - t * t);
            if slopes {
                code.push(quote! {
                    let mut #a = [0.0; #rows];
                    let mut #d = [0.0; #rows];
                    for i in 0..#rows {
                        let s = #pre;
                        let t = #value;
                        #a[i] = t;
                        #d[i] = #slope;
                    }
                });
            } else {
                code.push(quote! {
                    let mut #a = [0.0; #rows];
                    for i in 0..#rows {
                        let s = #pre;
                        #a[i] = #value;
                    }
                });
            }
        }
        let (w, b, _, _) = names(out);
        let last = names(out - 1).2;
        code.push(quote! {
            for i in 0..RESIDUAL_OUTPUTS {
                y[i] = weights.#b[i] + dot(&weights.#w[i], &#last);
            }
        });
        quote!(#(#code)*)
    };
    let fwd = forward_layers(false, &act);
    let fwd_slopes = forward_layers(true, &act);

    // Reverse sweep, one adjoint row per output.
    let mut back = Vec::new();
    {
        let (w_out, ..) = names(out);
        let d_last = names(out - 1).3;
        let g_last = format_ident!("g{}", out - 1);
        let rows = width(res, out - 1);
        back.push(quote! {
            let mut #g_last = [0.0; #rows];
            for i in 0..#rows {
                #g_last[i] = weights.#w_out[o][i] * #d_last[i];
            }
        });
        for l in (0..out - 1).rev() {
            let g = format_ident!("g{}", l);
            let g_next = format_ident!("g{}", l + 1);
            let (_, _, _, d) = names(l);
            let w_next = names(l + 1).0;
            let rows = width(res, l);
            let rows_next = width(res, l + 1);
            back.push(quote! {
                let mut #g = [0.0; #rows];
                for i in 0..#rows_next {
                    axpy(&mut #g, #g_next[i], &weights.#w_next[i]);
                }
                for j in 0..#rows {
                    #g[j] *= #d[j];
                }
            });
        }
        let rows0 = width(res, 0);
        back.push(quote! {
            let mut row = [0.0; RESIDUAL_FEATURES];
            for i in 0..#rows0 {
                let gi = g0[i];
                for j in 0..RESIDUAL_FEATURES {
                    row[j] += gi * weights.w0[i][j];
                }
            }
            dy[o] = row;
        });
    }

    let math_use = quote!(
        use crate::math::tanh;
    );
    let hist_rows = quote!(RESIDUAL_HIDDEN[0]);
    quote! {
        //! The MLP residual (section IV-A): layout of the runtime weights, the history term
        //! of the first layer, and the forward pass with its Jacobian, as loops over
        //! fixed-size arrays.
        #math_use
        use crate::{RESIDUAL_FEATURES, RESIDUAL_HIDDEN, RESIDUAL_HISTORY, RESIDUAL_INPUTS, RESIDUAL_OUTPUTS, RESIDUAL_WEIGHTS};

        /// Past samples of the MLP input window, newest first: row 0 is the sample one
        /// control period before the current one, row `RESIDUAL_HISTORY - 1` the oldest.
        /// Each row holds the features listed in [`crate::RESIDUAL_FEATURE_NAMES`].
        pub type History = [[f64; RESIDUAL_FEATURES]; RESIDUAL_HISTORY];

        /// The history's contribution to the first hidden layer's pre-activation, bias
        /// included. It does not depend on the current state and input, so it is computed
        /// once per call and shared by the RK4 stages.
        pub type HistoryTerm = [f64; #hist_rows];

        /// The MLP's weights: runtime data, swapped without regenerating or recompiling.
        ///
        /// The first layer's input is `[features(q, f), history[0], history[1], ...]`,
        /// `RESIDUAL_INPUTS` numbers. The flat layout of [`ResidualWeights::copy_from_flat`]
        /// is each layer's weight rows followed by its biases, first layer first.
        /// Input or output scaling belongs folded into the first and last layers.
        #[derive(Clone, Debug, PartialEq)]
        pub struct ResidualWeights {
            #(#fields)*
        }

        /// A flat weight vector of the wrong length.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub struct WeightsLenError {
            /// `RESIDUAL_WEIGHTS`.
            pub expected: usize,
            /// The length given.
            pub found: usize,
        }

        impl core::fmt::Display for WeightsLenError {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "expected {} residual weights, found {}", self.expected, self.found)
            }
        }

        impl ResidualWeights {
            /// All weights zero: the residual contributes nothing.
            pub const ZERO: Self = Self { #(#zero)* };

            /// Loads weights from the flat layout (see the type's docs).
            pub fn copy_from_flat(&mut self, flat: &[f64]) -> Result<(), WeightsLenError> {
                if flat.len() != RESIDUAL_WEIGHTS {
                    return Err(WeightsLenError { expected: RESIDUAL_WEIGHTS, found: flat.len() });
                }
                let mut rest = flat;
                #(#load)*
                debug_assert!(rest.is_empty());
                Ok(())
            }

            /// Writes the weights in the flat layout.
            pub fn write_flat(&self, flat: &mut [f64]) -> Result<(), WeightsLenError> {
                if flat.len() != RESIDUAL_WEIGHTS {
                    return Err(WeightsLenError { expected: RESIDUAL_WEIGHTS, found: flat.len() });
                }
                let mut rest = flat;
                #(#store)*
                debug_assert!(rest.is_empty());
                Ok(())
            }
        }

        /// Dot product with four independent accumulators, so the loop vectorises.
        #[inline(always)]
        fn dot(a: &[f64], b: &[f64]) -> f64 {
            let n = a.len().min(b.len());
            let (a, b) = (&a[..n], &b[..n]);
            let mut acc = [0.0; 4];
            let mut ca = a.chunks_exact(4);
            let mut cb = b.chunks_exact(4);
            for (x, y) in (&mut ca).zip(&mut cb) {
                for k in 0..4 {
                    acc[k] += x[k] * y[k];
                }
            }
            let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
            for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
                s += x * y;
            }
            s
        }

        /// `y += alpha * x`.
        #[inline(always)]
        #[allow(dead_code)]
        fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
            for (yi, xi) in y.iter_mut().zip(x) {
                *yi += alpha * xi;
            }
        }

        /// The history part of the first layer: `b0 + W0[:, RESIDUAL_FEATURES..] * history`.
        pub fn history_term(weights: &ResidualWeights, history: &History, term: &mut HistoryTerm) {
            let past = history.as_flattened();
            for (i, row) in weights.w0.iter().enumerate() {
                term[i] = weights.b0[i] + dot(&row[RESIDUAL_FEATURES..], past);
            }
        }

        /// The MLP output `y` for the newest sample's `features`, given the history term.
        pub fn forward(
            weights: &ResidualWeights,
            term: &HistoryTerm,
            features: &[f64; RESIDUAL_FEATURES],
            y: &mut [f64; RESIDUAL_OUTPUTS],
        ) {
            #fwd
        }

        /// [`forward`] and the Jacobian `dy[o][j] = d y[o] / d features[j]`.
        pub fn forward_jac(
            weights: &ResidualWeights,
            term: &HistoryTerm,
            features: &[f64; RESIDUAL_FEATURES],
            y: &mut [f64; RESIDUAL_OUTPUTS],
            dy: &mut [[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS],
        ) {
            #fwd_slopes
            for o in 0..RESIDUAL_OUTPUTS {
                #(#back)*
            }
        }
    }
}
