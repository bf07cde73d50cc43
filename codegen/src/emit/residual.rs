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

/// A batch product `init(i) + W(i) x` over its rows four at a time (they share
/// the loads of `x`: `Kernel::block4`; the last one to three rows by `block2` and
/// `block`) and over the column blocks
/// `c0..c0 + n`; `store(i, z)` consumes row `i`'s block `z`.
fn paired_rows(
    rows: TokenStream,
    x: TokenStream,
    w: impl Fn(&TokenStream) -> TokenStream,
    init: impl Fn(&TokenStream) -> TokenStream,
    store: impl Fn(&TokenStream, &Ident) -> TokenStream,
) -> TokenStream {
    // Row indices only ever appear as indices, so `i + 1` needs no parentheses.
    let (i, i1, i2, i3) = (quote!(i), quote!(i + 1), quote!(i + 2), quote!(i + 3));
    let (wa, wb, wc, wd) = (w(&i), w(&i1), w(&i2), w(&i3));
    let (ia, ib, ic, id) = (init(&i), init(&i1), init(&i2), init(&i3));
    let (za, zb, zc, zd) = (format_ident!("za"), format_ident!("zb"), format_ident!("zc"), format_ident!("zd"));
    let (sa, sb, sc, sd) = (store(&i, &za), store(&i1, &zb), store(&i2, &zc), store(&i3, &zd));
    quote! {
        let mut i = 0;
        while i < #rows {
            let rows_here = if i + 3 < #rows { 4 } else if i + 1 < #rows { 2 } else { 1 };
            let mut c0 = 0;
            while c0 < B {
                let n = if B - c0 < COLUMNS { B - c0 } else { COLUMNS };
                if rows_here == 4 {
                    let [za, zb, zc, zd] = K::block4([#wa, #wb, #wc, #wd], #x, c0, n, [#ia, #ib, #ic, #id]);
                    #sa
                    #sb
                    #sc
                    #sd
                } else if rows_here == 2 {
                    let (za, zb) = K::block2(#wa, #wb, #x, c0, n, #ia, #ib);
                    #sa
                    #sb
                } else {
                    let za = K::block(#wa, #x, c0, n, #ia);
                    #sa
                }
                c0 += n;
            }
            i += rows_here;
        }
    }
}

/// Emits the module.
/// Emits the module: the weights' layout, the single-sample forward pass and
/// Jacobian, and the batch's layer-by-layer body (its fixed kernels and entry
/// points are `templates/static/kernels.rs`).
pub fn emit(res: &Residual, math: &mut MathUse) -> TokenStream {
    // The activation is tanh, the one the spec language offers.
    let Activation::Tanh = res.activation;
    math.insert("tanh");
    // `axpy` carries the adjoint through the hidden layers after the first.
    let kernels_use = if res.hidden.len() > 1 {
        quote!(
            use crate::kernels::{axpy, dot, Kernel, COLUMNS};
        )
    } else {
        quote!(
            use crate::kernels::{dot, Kernel, COLUMNS};
        )
    };
    let (weights, single, batch) = (weights_layout(res), single_sample(res), batch(res));
    let newest_use = if res.sees_all_newest() {
        quote!()
    } else {
        quote!(
            use crate::{RESIDUAL_NEWEST, RESIDUAL_NEWEST_COLUMNS};
        )
    };
    quote! {
        //! The MLP residual (section IV-A): layout of the runtime weights, the history term
        //! of the first layer, and the forward pass with its Jacobian, as loops over
        //! fixed-size arrays.
        #kernels_use
        use crate::math::tanh;
        use crate::{RESIDUAL_FEATURES, RESIDUAL_HIDDEN, RESIDUAL_HISTORY, RESIDUAL_INPUTS, RESIDUAL_OUTPUTS, RESIDUAL_WEIGHTS};
        #newest_use
        pub use crate::kernels::{forward_jac_batch, forward_jac_batch_portable};

        /// Past samples of the MLP input window, newest first: row 0 is the sample one
        /// control period before the current one, row `RESIDUAL_HISTORY - 1` the oldest.
        /// Each row holds the features listed in [`crate::RESIDUAL_FEATURE_NAMES`].
        pub type History = [[f64; RESIDUAL_FEATURES]; RESIDUAL_HISTORY];

        /// The history's contribution to the first hidden layer's pre-activation, bias
        /// included. It does not depend on the current state and input, so it is computed
        /// once per call and shared by the RK4 stages.
        pub type HistoryTerm = [f64; RESIDUAL_HIDDEN[0]];

        #weights
        #single
        #batch
    }
}

/// `ResidualWeights` (one field per layer), its zero value and its flat
/// (de)serialisation, and the error of a wrong flat length.
fn weights_layout(res: &Residual) -> TokenStream {
    let layers = res.hidden.len() + 1;
    let out = res.hidden.len();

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
    quote! {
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
    }
}

/// The single-sample code: the history term, the forward pass and its Jacobian
/// by a reverse sweep, one adjoint row per output.
fn single_sample(res: &Residual) -> TokenStream {
    let (fwd, fwd_slopes, back) = (forward_layers(res, false), forward_layers(res, true), reverse_sweep(res));
    quote! {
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

/// The forward pass over the hidden layers and the output layer; with `slopes`,
/// each hidden layer also records its activation's derivative `1 - t^2`.
fn forward_layers(res: &Residual, slopes: bool) -> TokenStream {
    let out = res.hidden.len();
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
        let value = quote!(tanh(s));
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
}

/// The reverse sweep for output `o`: the adjoints back through the hidden layers
/// to the row `dy[o]` of the Jacobian.
fn reverse_sweep(res: &Residual) -> Vec<TokenStream> {
    let out = res.hidden.len();
    let mut back = Vec::new();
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
    back
}

/// The batch: the same network for `B` samples at once, a column per sample.
///
/// Every product is computed for a block of `COLUMNS` columns at a time with the
/// accumulators in registers (`column_block`), so each weight is loaded once per
/// block and no partial sum goes through memory; the weights the reverse sweep
/// reads by column are transposed once per call.
fn batch(res: &Residual) -> TokenStream {
    let (scratch, (fwd_calls, fwd_layers), batch_back) = (batch_scratch(res), batch_forward(res), batch_reverse(res));
    let (body_doc, clear_masked) = if res.sees_all_newest() {
        (
            " The batch's forward pass and reverse sweep, inlined into each entry point\n so that it is compiled for that entry point's instruction set.",
            quote!(),
        )
    } else {
        (
            " The batch's forward pass and reverse sweep, inlined into each entry point\n so that it is compiled for that entry point's instruction set.\n\n The first layer reads only the newest sample's features in `residual.newest`\n ([`crate::RESIDUAL_NEWEST_COLUMNS`]) and `dy` is differentiated with respect to\n them only; the other columns of `dy` are zero. For weights that fit the\n structure (those columns of `w0` zero, as a weights file is checked on load)\n this is the network and its Jacobian exactly.",
            quote! {
                for sample in dy.iter_mut() {
                    *sample = [[0.0; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS];
                }
            },
        )
    };
    let body_doc = super::code::doc_lines(body_doc);
    let (shared_fn, shared_call, weights_param, weights_arg) = if res.hidden.len() >= 2 {
        let shared = batch_reverse_shared(res);
        (
            quote! {
                /// The adjoints of the layer before the last, for every output at once: the
                /// product of `v` with the last hidden layer's slopes (the output layer's
                /// weights are folded into `v`, so no adjoint of the last layer is stored).
                #[inline(always)]
                fn batch_reverse_shared<K: Kernel, const B: usize>(s: &mut BatchScratch<B>) {
                    #shared
                }
            },
            quote!(batch_reverse_shared::<K, B>(s);),
            quote!(),
            quote!(),
        )
    } else {
        (quote!(), quote!(), quote!(weights: &ResidualWeights,), quote!(weights,))
    };
    quote! {
        #scratch

        #shared_fn

        #body_doc
        #[inline(always)]
        pub(crate) fn batch_body<K: Kernel, const B: usize>(
            weights: &ResidualWeights,
            term: &HistoryTerm,
            features: &[[f64; RESIDUAL_FEATURES]; B],
            y: &mut [[f64; RESIDUAL_OUTPUTS]; B],
            dy: &mut [[[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS]; B],
            s: &mut BatchScratch<B>,
        ) {
            batch_forward::<K, B>(weights, term, features, y, s);
            #clear_masked
            #shared_call
            for o in 0..RESIDUAL_OUTPUTS {
                batch_reverse::<K, B>(#weights_arg o, dy, s);
            }
        }

        /// The forward pass of [`batch_body`]: each hidden layer's activations and
        /// slopes, and the outputs `y`.
        #[inline(always)]
        fn batch_forward<K: Kernel, const B: usize>(
            weights: &ResidualWeights,
            term: &HistoryTerm,
            features: &[[f64; RESIDUAL_FEATURES]; B],
            y: &mut [[f64; RESIDUAL_OUTPUTS]; B],
            s: &mut BatchScratch<B>,
        ) {
            #(#fwd_calls)*
        }

        #(#fwd_layers)*

        /// The reverse sweep of [`batch_body`] for output `o`: the adjoints of the
        /// hidden layers and row `o` of every sample's Jacobian `dy`.
        #[inline(always)]
        fn batch_reverse<K: Kernel, const B: usize>(
            #weights_param
            o: usize,
            dy: &mut [[[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS]; B],
            s: &mut BatchScratch<B>,
        ) {
            #(#batch_back)*
        }
    }
}

/// `BatchScratch`: per hidden layer, the activations, slopes and adjoints of a
/// batch, and the transposed weights the reverse sweep reads by column.
fn batch_scratch(res: &Residual) -> TokenStream {
    let out = res.hidden.len();
    let mut scratch_fields = Vec::new();
    let mut scratch_zero = Vec::new();
    for l in 0..out {
        let (_, _, a, d) = names(l);
        let g = format_ident!("g{}", l);
        let rows = width(res, l);
        let adoc = format!(" Activations of hidden layer {}, `[unit][column]`.", l + 1);
        let gdoc = format!(" Adjoints of hidden layer {}'s pre-activations, `[output][unit][column]`.", l + 1);
        scratch_fields.push(quote! {
            #[doc = #adoc]
            #a: [[f64; B]; #rows],
            /// Their slopes `1 - a^2`.
            #d: [[f64; B]; #rows],
        });
        scratch_zero.push(quote!(#a: [[0.0; B]; #rows], #d: [[0.0; B]; #rows],));
        // With two or more hidden layers, the last one's adjoints are never stored:
        // the layer before it gets its adjoints from `v` and the last layer's slopes.
        if out == 1 || l + 1 < out {
            scratch_fields.push(quote! {
                #[doc = #gdoc]
                #g: [[[f64; B]; #rows]; RESIDUAL_OUTPUTS],
            });
            scratch_zero.push(quote!(#g: [[[0.0; B]; #rows]; RESIDUAL_OUTPUTS],));
        }
        if l > 0 && l + 1 == out {
            let prev_rows = width(res, l - 1);
            let doc = format!(
                " The output layer's weights times hidden layer {}'s, `v[o * n + i][m] = w{out}[o][m] w{l}[m][i]` \
                 (`n` units in layer {l}): one product with layer {}'s slopes gives every output's adjoints of layer {l}.",
                l + 1,
                l + 1,
            );
            scratch_fields.push(quote! {
                #[doc = #doc]
                v: [[f64; #rows]; RESIDUAL_OUTPUTS * #prev_rows],
            });
            scratch_zero.push(quote!(v: [[0.0; #rows]; RESIDUAL_OUTPUTS * #prev_rows],));
        } else if l > 0 {
            let wt = format_ident!("w{}t", l);
            let prev_rows = width(res, l - 1);
            let doc = format!(" Layer {}'s weights transposed, `[in][out]`.", l + 1);
            scratch_fields.push(quote! {
                #[doc = #doc]
                #wt: [[f64; #rows]; #prev_rows],
            });
            scratch_zero.push(quote!(#wt: [[0.0; #rows]; #prev_rows],));
        }
    }
    if res.sees_all_newest() {
        quote! {
            /// Working storage of [`forward_jac_batch`] for `B` samples: each hidden layer's
            /// activations and slopes, and the adjoints of the reverse sweep, a column per
            /// sample. About `8 B (2 + RESIDUAL_OUTPUTS)` bytes per hidden unit: box it.
            #[derive(Clone, Debug, PartialEq)]
            pub struct BatchScratch<const B: usize> {
                /// The newest samples' features, `[feature][column]`.
                features: [[f64; B]; RESIDUAL_FEATURES],
                /// The first layer's feature columns transposed, `[feature][unit]`.
                w0t: [[f64; RESIDUAL_HIDDEN[0]]; RESIDUAL_FEATURES],
                #(#scratch_fields)*
            }

            impl<const B: usize> BatchScratch<B> {
                /// All zeros.
                pub const ZERO: Self = Self {
                    features: [[0.0; B]; RESIDUAL_FEATURES],
                    w0t: [[0.0; RESIDUAL_HIDDEN[0]]; RESIDUAL_FEATURES],
                    #(#scratch_zero)*
                };
            }
        }
    } else {
        quote! {
            /// Working storage of [`forward_jac_batch`] for `B` samples: each hidden layer's
            /// activations and slopes, and the adjoints of the reverse sweep, a column per
            /// sample. About `8 B (2 + RESIDUAL_OUTPUTS)` bytes per hidden unit: box it.
            #[derive(Clone, Debug, PartialEq)]
            pub struct BatchScratch<const B: usize> {
                /// The newest samples' features in `residual.newest`, `[feature][column]`.
                features: [[f64; B]; RESIDUAL_NEWEST],
                /// The first layer's columns of those features, `[unit][feature]`.
                w0n: [[f64; RESIDUAL_NEWEST]; RESIDUAL_HIDDEN[0]],
                /// The same transposed, `[feature][unit]`.
                w0t: [[f64; RESIDUAL_HIDDEN[0]]; RESIDUAL_NEWEST],
                #(#scratch_fields)*
            }

            impl<const B: usize> BatchScratch<B> {
                /// All zeros.
                pub const ZERO: Self = Self {
                    features: [[0.0; B]; RESIDUAL_NEWEST],
                    w0n: [[0.0; RESIDUAL_NEWEST]; RESIDUAL_HIDDEN[0]],
                    w0t: [[0.0; RESIDUAL_HIDDEN[0]]; RESIDUAL_NEWEST],
                    #(#scratch_zero)*
                };
            }
        }
    }
}

/// The batch's forward pass: the calls `batch_forward` makes, and the functions
/// they call, one per layer (`batch_layer0`, ..., `batch_output`; inlined, so each
/// is compiled for the entry point's instruction set). Each product runs over its
/// rows four at a time (they share the loads of `x`) and over the blocks
/// `c0..c0 + n` of the batch, written out as plain loops (a closure would not be
/// compiled for the AVX2 entry point).
fn batch_forward(res: &Residual) -> (Vec<TokenStream>, Vec<TokenStream>) {
    let out = res.hidden.len();
    let mut batch_fwd = Vec::new();
    let tanh_store = |a: &Ident, d: &Ident| {
        let (a, d) = (a.clone(), d.clone());
        move |i: &TokenStream, z: &Ident| {
            quote! {
                let t = #z.map(tanh);
                for c in 0..n {
                    s.#a[#i][c0 + c] = t[c];
                    s.#d[#i][c0 + c] = 1.0 - t[c] * t[c];
                }
            }
        }
    };
    if res.sees_all_newest() {
        let layer0 = paired_rows(
            quote!(RESIDUAL_HIDDEN[0]),
            quote!(&s.features),
            |i| quote!(&weights.w0[#i][..RESIDUAL_FEATURES]),
            |i| quote!(term[#i]),
            tanh_store(&format_ident!("a0"), &format_ident!("d0")),
        );
        batch_fwd.push(quote! {
            for (j, row) in weights.w0.iter().enumerate() {
                for k in 0..RESIDUAL_FEATURES {
                    s.w0t[k][j] = row[k];
                }
            }
            for c in 0..B {
                for k in 0..RESIDUAL_FEATURES {
                    s.features[k][c] = features[c][k];
                }
            }
            #layer0
        });
    } else {
        let layer0 = paired_rows(
            quote!(RESIDUAL_HIDDEN[0]),
            quote!(&s.features),
            |i| quote!(&s.w0n[#i]),
            |i| quote!(term[#i]),
            tanh_store(&format_ident!("a0"), &format_ident!("d0")),
        );
        batch_fwd.push(quote! {
            // Only the columns of `residual.newest`: the others are zero.
            for (j, row) in weights.w0.iter().enumerate() {
                for (k, &m) in RESIDUAL_NEWEST_COLUMNS.iter().enumerate() {
                    s.w0n[j][k] = row[m];
                    s.w0t[k][j] = row[m];
                }
            }
            for c in 0..B {
                for (k, &m) in RESIDUAL_NEWEST_COLUMNS.iter().enumerate() {
                    s.features[k][c] = features[c][m];
                }
            }
            #layer0
        });
    }
    for l in 1..out {
        let (w, b, a, d) = names(l);
        let wt = format_ident!("w{}t", l);
        let prev = names(l - 1).2;
        let rows = width(res, l);
        let body = paired_rows(
            rows,
            quote!(&s.#prev),
            |i| quote!(&weights.#w[#i]),
            |i| quote!(weights.#b[#i]),
            tanh_store(&a, &d),
        );
        let prepare = if l + 1 == out {
            let prev_rows = width(res, l - 1);
            let w_out = names(out).0;
            quote! {
                for o in 0..RESIDUAL_OUTPUTS {
                    for (m, row) in weights.#w.iter().enumerate() {
                        let c = weights.#w_out[o][m];
                        for (i, &x) in row.iter().enumerate() {
                            s.v[o * #prev_rows + i][m] = c * x;
                        }
                    }
                }
            }
        } else {
            quote! {
                for (i, row) in weights.#w.iter().enumerate() {
                    for (m, &v) in row.iter().enumerate() {
                        s.#wt[m][i] = v;
                    }
                }
            }
        };
        batch_fwd.push(quote! {
            #prepare
            #body
        });
    }
    {
        let (w, b, _, _) = names(out);
        let last = names(out - 1).2;
        batch_fwd.push(paired_rows(
            quote!(RESIDUAL_OUTPUTS),
            quote!(&s.#last),
            |i| quote!(&weights.#w[#i]),
            |i| quote!(weights.#b[#i]),
            |i, z| {
                quote! {
                    for c in 0..n {
                        y[c0 + c][#i] = #z[c];
                    }
                }
            },
        ));
    }
    let mut calls = Vec::new();
    let mut layers = Vec::new();
    for (l, body) in batch_fwd.into_iter().enumerate() {
        let (name, doc, params, args) = if l == 0 {
            (
                format_ident!("batch_layer0"),
                vec![
                    " The first hidden layer of [`batch_forward`]: the history term plus the".to_string(),
                    " newest samples' features, its activations `a0` and slopes `d0`.".to_string(),
                ],
                quote!(weights: &ResidualWeights, term: &HistoryTerm, features: &[[f64; RESIDUAL_FEATURES]; B], s: &mut BatchScratch<B>),
                quote!(weights, term, features, s),
            )
        } else if l < out {
            (
                format_ident!("batch_layer{}", l),
                vec![format!(" Hidden layer {l} of [`batch_forward`]: its activations `a{l}` and slopes `d{l}`.")],
                quote!(weights: &ResidualWeights, s: &mut BatchScratch<B>),
                quote!(weights, s),
            )
        } else {
            (
                format_ident!("batch_output"),
                vec![" The output layer of [`batch_forward`]: the outputs `y`.".to_string()],
                quote!(weights: &ResidualWeights, y: &mut [[f64; RESIDUAL_OUTPUTS]; B], s: &BatchScratch<B>),
                quote!(weights, y, s),
            )
        };
        calls.push(quote!(#name::<K, B>(#args);));
        layers.push(quote! {
            #(#[doc = #doc])*
            #[inline(always)]
            fn #name<K: Kernel, const B: usize>(#params) {
                #body
            }
        });
    }
    (calls, layers)
}

/// With two or more hidden layers, the adjoints of the layer before the last for
/// every output at once: `g[o][i] = d[i] * sum_m v[o n + i][m] d_last[m]`, one
/// product of `RESIDUAL_OUTPUTS * n` rows with the last layer's slopes.
fn batch_reverse_shared(res: &Residual) -> TokenStream {
    let out = res.hidden.len();
    let d_last = names(out - 1).3;
    let d = names(out - 2).3;
    let g = format_ident!("g{}", out - 2);
    let n = width(res, out - 2);
    paired_rows(
        quote!(RESIDUAL_OUTPUTS * #n),
        quote!(&s.#d_last),
        |i| quote!(&s.v[#i]),
        |_| quote!(0.0),
        |i, z| {
            quote! {
                let r = #i;
                let (o, u) = (r / #n, r % #n);
                for c in 0..n {
                    s.#g[o][u][c0 + c] = #z[c] * s.#d[u][c0 + c];
                }
            }
        },
    )
}

/// The batch's reverse sweep for output `o`, by the same paired-row products
/// over the transposed weights.
fn batch_reverse(res: &Residual) -> Vec<TokenStream> {
    let out = res.hidden.len();
    let mut batch_back = Vec::new();
    {
        if out == 1 {
            let w_out = names(out).0;
            batch_back.push(quote! {
                for m in 0..RESIDUAL_HIDDEN[0] {
                    let w = weights.#w_out[o][m];
                    for c in 0..B {
                        s.g0[o][m][c] = w * s.d0[m][c];
                    }
                }
            });
        }
        for l in (0..out.saturating_sub(2)).rev() {
            let g = format_ident!("g{}", l);
            let g_next = format_ident!("g{}", l + 1);
            let d = names(l).3;
            let wt = format_ident!("w{}t", l + 1);
            let rows = width(res, l);
            batch_back.push(paired_rows(
                rows,
                quote!(&s.#g_next[o]),
                |i| quote!(&s.#wt[#i]),
                |_| quote!(0.0),
                |i, z| {
                    quote! {
                        for c in 0..n {
                            s.#g[o][#i][c0 + c] = #z[c] * s.#d[#i][c0 + c];
                        }
                    }
                },
            ));
        }
        let (seen, column): (TokenStream, fn(&TokenStream) -> TokenStream) = if res.sees_all_newest() {
            (quote!(RESIDUAL_FEATURES), |i| quote!(#i))
        } else {
            (quote!(RESIDUAL_NEWEST), |i| quote!(RESIDUAL_NEWEST_COLUMNS[#i]))
        };
        batch_back.push(paired_rows(
            seen,
            quote!(&s.g0[o]),
            |i| quote!(&s.w0t[#i]),
            |_| quote!(0.0),
            |i, z| {
                let col = column(i);
                quote! {
                    for c in 0..n {
                        dy[c0 + c][o][#col] = #z[c];
                    }
                }
            },
        ));
    }
    batch_back
}
