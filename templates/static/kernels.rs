//! The fixed kernels of the MLP residual: the dot products of one sample, the
//! column-block products of a batch (portable and AVX2 with FMA), and the batch's
//! entry points, which pick the instruction set once per call.
//!
//! This file does not depend on the spec: codegen copies it verbatim from
//! `templates/static/kernels.rs`. The layer-by-layer code that calls these kernels
//! is generated from the spec into [`crate::residual`].

use crate::residual::{batch_body, BatchScratch, HistoryTerm, ResidualWeights};
use crate::{RESIDUAL_FEATURES, RESIDUAL_OUTPUTS};

/// Dot product with four independent accumulators, so the loop vectorises.
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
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

/// `y += alpha * x` (unused by a network with one hidden layer).
#[inline(always)]
#[allow(dead_code)]
pub(crate) fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// Columns per block of the batch products: 8 accumulators fit the vector
/// registers of SSE2 (4 x 2) and AVX2 (2 x 4).
pub(crate) const COLUMNS: usize = 8;

/// `init + sum_m w[m] x[m][c]` for the `n <= COLUMNS` columns `c0..c0 + n`,
/// with the accumulators in registers (a full block unrolls completely).
#[inline(always)]
fn column_block<const B: usize>(w: &[f64], x: &[[f64; B]], c0: usize, n: usize, init: f64) -> [f64; COLUMNS] {
    let mut acc = [init; COLUMNS];
    if n == COLUMNS {
        for (&wm, row) in w.iter().zip(x) {
            let xs = &row[c0..c0 + COLUMNS];
            for c in 0..COLUMNS {
                acc[c] += wm * xs[c];
            }
        }
    } else {
        for (&wm, row) in w.iter().zip(x) {
            for c in 0..n {
                acc[c] += wm * row[c0 + c];
            }
        }
    }
    acc
}

/// The product kernel of [`batch_body`]: one block of `init + W x` columns.
///
/// The methods are safe to call, so an implementation may only use instructions
/// that every caller is guaranteed to have.
///
/// # Safety
/// An implementation that uses instructions beyond the target's baseline (the
/// `target_feature` functions below) must document them, and its methods must be
/// called only from code that runs on processors with those instructions: in this
/// crate, only from the `batch_body` instantiation inside an entry point compiled
/// for them and reached after the run-time check of [`crate::cpu`]. It must compute
/// the same numbers as [`column_block`] up to rounding, and it may read `x` only
/// at the columns `c0..c0 + n`.
pub(crate) unsafe trait Kernel {
    /// `init + sum_m w[m] x[m][c]` for the columns `c0..c0 + n`.
    fn block<const B: usize>(w: &[f64], x: &[[f64; B]], c0: usize, n: usize, init: f64) -> [f64; COLUMNS];
    /// Two rows `wa`, `wb` of [`Kernel::block`] at once, sharing the loads of `x`.
    fn block2<const B: usize>(
        wa: &[f64],
        wb: &[f64],
        x: &[[f64; B]],
        c0: usize,
        n: usize,
        ia: f64,
        ib: f64,
    ) -> ([f64; COLUMNS], [f64; COLUMNS]);
    /// Four rows `w[r]` of [`Kernel::block`] at once, sharing the loads of `x`:
    /// the products with many rows (a hidden layer, the reverse sweep's) run on it.
    fn block4<const B: usize>(
        w: [&[f64]; 4],
        x: &[[f64; B]],
        c0: usize,
        n: usize,
        init: [f64; 4],
    ) -> [[f64; COLUMNS]; 4];
}

/// Plain loops, for any processor.
struct Portable;

// SAFETY: plain loops with bounds-checked indexing; no instruction beyond the
// target's baseline, so any caller may use it.
unsafe impl Kernel for Portable {
    #[inline(always)]
    fn block<const B: usize>(w: &[f64], x: &[[f64; B]], c0: usize, n: usize, init: f64) -> [f64; COLUMNS] {
        column_block(w, x, c0, n, init)
    }

    #[inline(always)]
    fn block2<const B: usize>(
        wa: &[f64],
        wb: &[f64],
        x: &[[f64; B]],
        c0: usize,
        n: usize,
        ia: f64,
        ib: f64,
    ) -> ([f64; COLUMNS], [f64; COLUMNS]) {
        (column_block(wa, x, c0, n, ia), column_block(wb, x, c0, n, ib))
    }

    #[inline(always)]
    fn block4<const B: usize>(
        w: [&[f64]; 4],
        x: &[[f64; B]],
        c0: usize,
        n: usize,
        init: [f64; 4],
    ) -> [[f64; COLUMNS]; 4] {
        core::array::from_fn(|r| column_block(w[r], x, c0, n, init[r]))
    }
}

/// AVX2 with fused multiply-adds: the 8 columns in two 256-bit accumulators.
/// Needs AVX2 and FMA: named only in [`forward_jac_batch_avx2`].
#[cfg(target_arch = "x86_64")]
struct Avx2;

// SAFETY: the methods need AVX2 and FMA, and `Avx2` is named only in
// `forward_jac_batch_avx2`, which is compiled for them and called only after
// `crate::cpu::has_avx2_fma` found them. Partial blocks go to the portable loops,
// so the AVX2 functions only see full blocks, `c0 + COLUMNS <= B`.
#[cfg(target_arch = "x86_64")]
unsafe impl Kernel for Avx2 {
    #[inline(always)]
    fn block<const B: usize>(w: &[f64], x: &[[f64; B]], c0: usize, n: usize, init: f64) -> [f64; COLUMNS] {
        if n < COLUMNS {
            return column_block(w, x, c0, n, init);
        }
        // SAFETY: only reached from `forward_jac_batch_avx2`, which runs on
        // processors with AVX2 and FMA (the trait's contract); the block is full,
        // `n = COLUMNS <= B - c0`.
        unsafe { avx2_block(w, x, c0, init) }
    }

    #[inline(always)]
    fn block2<const B: usize>(
        wa: &[f64],
        wb: &[f64],
        x: &[[f64; B]],
        c0: usize,
        n: usize,
        ia: f64,
        ib: f64,
    ) -> ([f64; COLUMNS], [f64; COLUMNS]) {
        if n < COLUMNS {
            return (column_block(wa, x, c0, n, ia), column_block(wb, x, c0, n, ib));
        }
        // SAFETY: as in `block`.
        unsafe { avx2_block2(wa, wb, x, c0, ia, ib) }
    }

    #[inline(always)]
    fn block4<const B: usize>(
        w: [&[f64]; 4],
        x: &[[f64; B]],
        c0: usize,
        n: usize,
        init: [f64; 4],
    ) -> [[f64; COLUMNS]; 4] {
        if n < COLUMNS {
            return core::array::from_fn(|r| column_block(w[r], x, c0, n, init[r]));
        }
        // SAFETY: as in `block`.
        unsafe { avx2_block4(w, x, c0, init) }
    }
}

/// Four rows of [`avx2_block`] at once: each load of `x` feeds eight fused
/// multiply-adds, into eight independent accumulators.
///
/// # Safety
/// The processor must support AVX2 and FMA, and `c0 + COLUMNS <= B`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn avx2_block4<const B: usize>(
    w: [&[f64]; 4],
    x: &[[f64; B]],
    c0: usize,
    init: [f64; 4],
) -> [[f64; COLUMNS]; 4] {
    use core::arch::x86_64::{
        _mm256_add_pd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_set1_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };
    let mut acc = [_mm256_setzero_pd(); 8];
    let rows = w.iter().fold(x.len(), |m, r| m.min(r.len()));
    // Cut to a common length so the indexing below needs no bounds checks.
    let (w0, w1, w2, w3, x) = (&w[0][..rows], &w[1][..rows], &w[2][..rows], &w[3][..rows], &x[..rows]);
    for m in 0..rows {
        let xs = &x[m][c0..c0 + COLUMNS];
        // SAFETY: `xs` holds COLUMNS = 8 numbers, so both unaligned loads of 4
        // stay inside it; AVX is there (the function's contract).
        let (lo, hi) = unsafe { (_mm256_loadu_pd(xs.as_ptr()), _mm256_loadu_pd(xs.as_ptr().add(4))) };
        for (r, wr) in [w0[m], w1[m], w2[m], w3[m]].into_iter().enumerate() {
            let v = _mm256_set1_pd(wr);
            acc[2 * r] = _mm256_fmadd_pd(v, lo, acc[2 * r]);
            acc[2 * r + 1] = _mm256_fmadd_pd(v, hi, acc[2 * r + 1]);
        }
    }
    let mut out = [[0.0; COLUMNS]; 4];
    for r in 0..4 {
        let i = _mm256_set1_pd(init[r]);
        // SAFETY: `out[r]` holds 8 numbers, so the unaligned stores of 4 at offsets
        // 0 and 4 stay inside it.
        unsafe {
            _mm256_storeu_pd(out[r].as_mut_ptr(), _mm256_add_pd(acc[2 * r], i));
            _mm256_storeu_pd(out[r].as_mut_ptr().add(4), _mm256_add_pd(acc[2 * r + 1], i));
        }
    }
    out
}

/// Two rows of [`avx2_block`] at once: each load of `x` feeds four fused
/// multiply-adds.
///
/// # Safety
/// The processor must support AVX2 and FMA, and `c0 + COLUMNS <= B`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn avx2_block2<const B: usize>(
    wa: &[f64],
    wb: &[f64],
    x: &[[f64; B]],
    c0: usize,
    ia: f64,
    ib: f64,
) -> ([f64; COLUMNS], [f64; COLUMNS]) {
    use core::arch::x86_64::{
        _mm256_add_pd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_set1_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };
    // Two rows of x per round, so that eight accumulators are in flight.
    let mut acc = [_mm256_setzero_pd(); 8];
    let rows = wa.len().min(wb.len()).min(x.len());
    let mut m = 0;
    while m < rows {
        let r = if m + 1 < rows { 2 } else { 1 };
        for k in 0..r {
            let xs = &x[m + k][c0..c0 + COLUMNS];
            // SAFETY: `xs` holds COLUMNS = 8 numbers, so both unaligned loads of 4
            // stay inside it; AVX is there (the function's contract).
            let (lo, hi) = unsafe { (_mm256_loadu_pd(xs.as_ptr()), _mm256_loadu_pd(xs.as_ptr().add(4))) };
            let (va, vb) = (_mm256_set1_pd(wa[m + k]), _mm256_set1_pd(wb[m + k]));
            acc[4 * k] = _mm256_fmadd_pd(va, lo, acc[4 * k]);
            acc[4 * k + 1] = _mm256_fmadd_pd(va, hi, acc[4 * k + 1]);
            acc[4 * k + 2] = _mm256_fmadd_pd(vb, lo, acc[4 * k + 2]);
            acc[4 * k + 3] = _mm256_fmadd_pd(vb, hi, acc[4 * k + 3]);
        }
        m += r;
    }
    let (ia, ib) = (_mm256_set1_pd(ia), _mm256_set1_pd(ib));
    let parts = [
        _mm256_add_pd(_mm256_add_pd(acc[0], acc[4]), ia),
        _mm256_add_pd(_mm256_add_pd(acc[1], acc[5]), ia),
        _mm256_add_pd(_mm256_add_pd(acc[2], acc[6]), ib),
        _mm256_add_pd(_mm256_add_pd(acc[3], acc[7]), ib),
    ];
    let (mut a, mut b) = ([0.0; COLUMNS], [0.0; COLUMNS]);
    // SAFETY: `a` and `b` hold 8 numbers each, so the unaligned stores of 4 at
    // offsets 0 and 4 stay inside them.
    unsafe {
        _mm256_storeu_pd(a.as_mut_ptr(), parts[0]);
        _mm256_storeu_pd(a.as_mut_ptr().add(4), parts[1]);
        _mm256_storeu_pd(b.as_mut_ptr(), parts[2]);
        _mm256_storeu_pd(b.as_mut_ptr().add(4), parts[3]);
    }
    (a, b)
}

/// A full block of [`column_block`] with AVX2 and FMA.
///
/// # Safety
/// The processor must support AVX2 and FMA, and `c0 + COLUMNS <= B`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn avx2_block<const B: usize>(w: &[f64], x: &[[f64; B]], c0: usize, init: f64) -> [f64; COLUMNS] {
    use core::arch::x86_64::{
        _mm256_add_pd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_set1_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };
    // Four rows of `x` per round into separate accumulators: a fused
    // multiply-add takes four cycles, so one chain per half block would wait.
    let mut acc = [_mm256_setzero_pd(); 8];
    let rows = w.len().min(x.len());
    let mut m = 0;
    while m + 4 <= rows {
        for r in 0..4 {
            let wv = _mm256_set1_pd(w[m + r]);
            let xs = &x[m + r][c0..c0 + COLUMNS];
            // SAFETY: `xs` holds COLUMNS = 8 numbers, so both unaligned loads of 4
            // stay inside it.
            unsafe {
                acc[2 * r] = _mm256_fmadd_pd(wv, _mm256_loadu_pd(xs.as_ptr()), acc[2 * r]);
                acc[2 * r + 1] = _mm256_fmadd_pd(wv, _mm256_loadu_pd(xs.as_ptr().add(4)), acc[2 * r + 1]);
            }
        }
        m += 4;
    }
    while m < rows {
        let wv = _mm256_set1_pd(w[m]);
        let xs = &x[m][c0..c0 + COLUMNS];
        // SAFETY: as above.
        unsafe {
            acc[0] = _mm256_fmadd_pd(wv, _mm256_loadu_pd(xs.as_ptr()), acc[0]);
            acc[1] = _mm256_fmadd_pd(wv, _mm256_loadu_pd(xs.as_ptr().add(4)), acc[1]);
        }
        m += 1;
    }
    let init = _mm256_set1_pd(init);
    let lo = _mm256_add_pd(_mm256_add_pd(acc[0], acc[2]), _mm256_add_pd(acc[4], acc[6]));
    let hi = _mm256_add_pd(_mm256_add_pd(acc[1], acc[3]), _mm256_add_pd(acc[5], acc[7]));
    let (lo, hi) = (_mm256_add_pd(lo, init), _mm256_add_pd(hi, init));
    let mut out = [0.0; COLUMNS];
    // SAFETY: `out` holds 8 numbers, so the unaligned stores of 4 at offsets 0
    // and 4 stay inside it.
    unsafe {
        _mm256_storeu_pd(out.as_mut_ptr(), lo);
        _mm256_storeu_pd(out.as_mut_ptr().add(4), hi);
    }
    out
}

/// [`forward_jac`](crate::residual::forward_jac) for `B` samples that share the
/// history term (the held window of every interval of the horizon): the same
/// numbers up to rounding, computed layer by layer for all samples, so every
/// weight is loaded once per block of columns instead of once per sample.
///
/// On x86-64 processors with AVX2 and FMA (checked once, at the first call)
/// the same code runs compiled for them; elsewhere it is
/// [`forward_jac_batch_portable`].
pub fn forward_jac_batch<const B: usize>(
    weights: &ResidualWeights,
    term: &HistoryTerm,
    features: &[[f64; RESIDUAL_FEATURES]; B],
    y: &mut [[f64; RESIDUAL_OUTPUTS]; B],
    dy: &mut [[[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS]; B],
    s: &mut BatchScratch<B>,
) {
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::has_avx2_fma() {
        // SAFETY: the processor supports AVX2 and FMA (checked just above).
        unsafe { forward_jac_batch_avx2(weights, term, features, y, dy, s) };
        return;
    }
    forward_jac_batch_portable(weights, term, features, y, dy, s);
}

/// [`forward_jac_batch`] compiled for AVX2 and FMA.
///
/// # Safety
/// The processor must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_jac_batch_avx2<const B: usize>(
    weights: &ResidualWeights,
    term: &HistoryTerm,
    features: &[[f64; RESIDUAL_FEATURES]; B],
    y: &mut [[f64; RESIDUAL_OUTPUTS]; B],
    dy: &mut [[[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS]; B],
    s: &mut BatchScratch<B>,
) {
    batch_body::<Avx2, B>(weights, term, features, y, dy, s);
}

/// [`forward_jac_batch`] for any processor (the baseline instruction set).
pub fn forward_jac_batch_portable<const B: usize>(
    weights: &ResidualWeights,
    term: &HistoryTerm,
    features: &[[f64; RESIDUAL_FEATURES]; B],
    y: &mut [[f64; RESIDUAL_OUTPUTS]; B],
    dy: &mut [[[f64; RESIDUAL_FEATURES]; RESIDUAL_OUTPUTS]; B],
    s: &mut BatchScratch<B>,
) {
    batch_body::<Portable, B>(weights, term, features, y, dy, s);
}
