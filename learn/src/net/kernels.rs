//! The training passes' loops: the small matrix products with the accumulators
//! in registers, the activation and Adam's update, each for AVX2 with FMA
//! (checked at run time) and for any processor.
//!
//! **The products.** Every product of the passes has the form
//! `c[i][j] = s_i + sum_k p(i, k) x[k][j]`: rows of `x` are contiguous and the
//! loops vectorise along `j`, broadcasting one `p(i, k)` per row of the tile. A
//! tile is 4 rows of `c` by 12 columns (3 registers of 4), whose 12 accumulators,
//! the 3 loads of `x` and the broadcast fill the 16 AVX registers; every element
//! is one chain of multiply-adds in the order of `k`, so a tile's shape never
//! changes a result. With FMA each step rounds once, without it twice: the
//! two paths agree to rounding, and each is deterministic.

/// Which instructions the loops use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Isa {
    /// The target's baseline (SSE2 on x86-64), loops the compiler vectorises.
    Portable,
    /// AVX2 and FMA (x86-64 only; chosen only where the processor has them).
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
}

impl Isa {
    /// The best the processor supports (the standard library caches the check).
    pub(crate) fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return Isa::Avx2Fma;
        }
        Isa::Portable
    }
}

/// A matrix operand read one element at a time: element `(i, k)` at
/// `data[i * row + k * col]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Strided<'a> {
    pub data: &'a [f64],
    pub row: usize,
    pub col: usize,
}

/// `c[i * ldc + j] = start[i] + sum_{k < depth} p(i, k) x[k * ldx + j]` for
/// `i < rows`, `j < cols` (`start` empty: zero), each element summed in the
/// order of `k`.
///
/// Panics if an operand is too short for these sizes, or `ldc`, `ldx` are
/// below `cols`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn product(
    isa: Isa,
    c: &mut [f64],
    ldc: usize,
    rows: usize,
    cols: usize,
    p: Strided<'_>,
    x: &[f64],
    ldx: usize,
    depth: usize,
    start: &[f64],
) {
    if rows == 0 || cols == 0 {
        return;
    }
    assert!(ldc >= cols && ldx >= cols, "row strides below the column count");
    assert!(c.len() >= (rows - 1) * ldc + cols, "output too short");
    assert!(start.is_empty() || start.len() >= rows, "one start value per row");
    if depth > 0 {
        assert!(x.len() >= (depth - 1) * ldx + cols, "right operand too short");
        assert!(p.data.len() > (rows - 1) * p.row + (depth - 1) * p.col, "left operand too short");
    }
    let shape = Shape { ldc, rows, cols, prow: p.row, pcol: p.col, ldx, depth };
    match isa {
        Isa::Portable => drive::<Portable>(c, shape, p.data, x, start),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2Fma` is only made by `Isa::detect` on processors with
        // AVX2 and FMA (or by tests that check the same), and the operands' lengths
        // were checked above against every index `drive` reads or writes.
        Isa::Avx2Fma => unsafe { product_avx2(c, shape, p.data, x, start) },
    }
}

/// The sizes and strides of one [`product`].
#[derive(Clone, Copy)]
struct Shape {
    ldc: usize,
    rows: usize,
    cols: usize,
    prow: usize,
    pcol: usize,
    ldx: usize,
    depth: usize,
}

/// [`drive`] compiled for AVX2 and FMA.
///
/// # Safety
/// The processor must support AVX2 and FMA, and the operands must hold every
/// index of `shape` (as [`product`] checks).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn product_avx2(c: &mut [f64], shape: Shape, p: &[f64], x: &[f64], start: &[f64]) {
    drive::<Avx2>(c, shape, p, x, start);
}

/// Tiles of 6 rows by 8 and 4 columns, then a masked tile for the last 1-3
/// columns; the row remainder in tiles of 1-5 rows.
///
/// The caller has checked that the operands hold every index of `shape`.
#[inline(always)]
fn drive<K: TileKernel>(c: &mut [f64], sh: Shape, p: &[f64], x: &[f64], start: &[f64]) {
    let mut j = 0;
    while j < sh.cols {
        let width = (sh.cols - j).min(8);
        let width = if width >= 4 { width - width % 4 } else { width };
        let mut i = 0;
        while i < sh.rows {
            let r = (sh.rows - i).min(ROWS);
            let mut s = [0.0; ROWS];
            if !start.is_empty() {
                s[..r].copy_from_slice(&start[i..i + r]);
            }
            let at = Tile { c: i * sh.ldc + j, p: i * sh.prow, x: j };
            // SAFETY: rows i..i + r < rows and columns j..j + width <= cols, so
            // every index the tile reads or writes is inside the operands
            // (`product`'s checks), and the kernel's instructions are there
            // (`product` chose it).
            unsafe {
                match (r, width) {
                    (6, 8) => K::tile::<6, 2>(c, sh, p, x, at, s),
                    (6, 4) => K::tile::<6, 1>(c, sh, p, x, at, s),
                    (5, 8) => K::tile::<5, 2>(c, sh, p, x, at, s),
                    (5, 4) => K::tile::<5, 1>(c, sh, p, x, at, s),
                    (4, 8) => K::tile::<4, 2>(c, sh, p, x, at, s),
                    (4, 4) => K::tile::<4, 1>(c, sh, p, x, at, s),
                    (3, 8) => K::tile::<3, 2>(c, sh, p, x, at, s),
                    (3, 4) => K::tile::<3, 1>(c, sh, p, x, at, s),
                    (2, 8) => K::tile::<2, 2>(c, sh, p, x, at, s),
                    (2, 4) => K::tile::<2, 1>(c, sh, p, x, at, s),
                    (1, 8) => K::tile::<1, 2>(c, sh, p, x, at, s),
                    (1, 4) => K::tile::<1, 1>(c, sh, p, x, at, s),
                    (6, w) => K::narrow::<6>(c, sh, p, x, at, s, w),
                    (5, w) => K::narrow::<5>(c, sh, p, x, at, s, w),
                    (4, w) => K::narrow::<4>(c, sh, p, x, at, s, w),
                    (3, w) => K::narrow::<3>(c, sh, p, x, at, s, w),
                    (2, w) => K::narrow::<2>(c, sh, p, x, at, s, w),
                    (_, w) => K::narrow::<1>(c, sh, p, x, at, s, w),
                }
            }
            i += r;
        }
        j += width;
    }
}

/// Rows of `c` per tile.
const ROWS: usize = 6;

/// Where a tile starts in each operand.
#[derive(Clone, Copy)]
struct Tile {
    c: usize,
    p: usize,
    x: usize,
}

/// One tile of [`product`].
///
/// # Safety
/// Implementations may use instructions beyond the baseline; `drive::<K>` must
/// then only run where they exist. Callers pass tiles whose every index is
/// inside the operands.
unsafe trait TileKernel {
    /// `R` rows by `4 V` columns.
    ///
    /// # Safety
    /// Rows `R` and columns `4 V` from `at` are inside the operands, and the
    /// implementation's instructions are available.
    unsafe fn tile<const R: usize, const V: usize>(
        c: &mut [f64],
        sh: Shape,
        p: &[f64],
        x: &[f64],
        at: Tile,
        s: [f64; ROWS],
    );

    /// `R` rows by `w < 4` columns.
    ///
    /// # Safety
    /// As [`TileKernel::tile`], for `w` columns.
    #[allow(clippy::too_many_arguments)]
    unsafe fn narrow<const R: usize>(
        c: &mut [f64],
        sh: Shape,
        p: &[f64],
        x: &[f64],
        at: Tile,
        s: [f64; ROWS],
        w: usize,
    );
}

/// Plain loops, for any processor.
struct Portable;

// SAFETY: bounds-checked indexing and no instruction beyond the baseline.
unsafe impl TileKernel for Portable {
    #[inline(always)]
    unsafe fn tile<const R: usize, const V: usize>(
        c: &mut [f64],
        sh: Shape,
        p: &[f64],
        x: &[f64],
        at: Tile,
        s: [f64; ROWS],
    ) {
        let mut acc = [[[0.0f64; 4]; V]; R];
        for r in 0..R {
            acc[r] = [[s[r]; 4]; V];
        }
        for k in 0..sh.depth {
            let xk = &x[k * sh.ldx + at.x..k * sh.ldx + at.x + 4 * V];
            for r in 0..R {
                let pv = p[at.p + r * sh.prow + k * sh.pcol];
                for v in 0..V {
                    for l in 0..4 {
                        acc[r][v][l] += pv * xk[4 * v + l];
                    }
                }
            }
        }
        for r in 0..R {
            let row = &mut c[at.c + r * sh.ldc..at.c + r * sh.ldc + 4 * V];
            for v in 0..V {
                row[4 * v..4 * v + 4].copy_from_slice(&acc[r][v]);
            }
        }
    }

    #[inline(always)]
    unsafe fn narrow<const R: usize>(
        c: &mut [f64],
        sh: Shape,
        p: &[f64],
        x: &[f64],
        at: Tile,
        s: [f64; ROWS],
        w: usize,
    ) {
        let mut acc = [[0.0f64; 4]; R];
        for r in 0..R {
            acc[r] = [s[r]; 4];
        }
        for k in 0..sh.depth {
            let xk = &x[k * sh.ldx + at.x..k * sh.ldx + at.x + w];
            for r in 0..R {
                let pv = p[at.p + r * sh.prow + k * sh.pcol];
                for l in 0..w {
                    acc[r][l] += pv * xk[l];
                }
            }
        }
        for r in 0..R {
            c[at.c + r * sh.ldc..at.c + r * sh.ldc + w].copy_from_slice(&acc[r][..w]);
        }
    }
}

/// AVX2 with fused multiply-adds, 4 columns per register.
#[cfg(target_arch = "x86_64")]
struct Avx2;

// SAFETY: the methods use AVX2 and FMA; `Avx2` is named only in `product_avx2`,
// which is compiled for them and reached only through `Isa::Avx2Fma`, which
// `Isa::detect` makes only where the processor has them. Every access is
// inside the tile the caller vouches for.
#[cfg(target_arch = "x86_64")]
unsafe impl TileKernel for Avx2 {
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn tile<const R: usize, const V: usize>(
        c: &mut [f64],
        sh: Shape,
        p: &[f64],
        x: &[f64],
        at: Tile,
        s: [f64; ROWS],
    ) {
        use core::arch::x86_64::*;
        let (cp, pp, xp) = (c.as_mut_ptr().add(at.c), p.as_ptr().add(at.p), x.as_ptr().add(at.x));
        let mut acc = [[_mm256_setzero_pd(); V]; R];
        for r in 0..R {
            acc[r] = [_mm256_set1_pd(s[r]); V];
        }
        for k in 0..sh.depth {
            // SAFETY (all pointer arithmetic here): row k < depth, columns
            // at.x..at.x + 4V and rows at.p.. + R of the tile are inside the
            // operands (the caller's contract).
            let xk = xp.add(k * sh.ldx);
            let mut xs = [_mm256_setzero_pd(); V];
            for v in 0..V {
                xs[v] = _mm256_loadu_pd(xk.add(4 * v));
            }
            let pk = pp.add(k * sh.pcol);
            for r in 0..R {
                let pv = _mm256_broadcast_sd(&*pk.add(r * sh.prow));
                for v in 0..V {
                    acc[r][v] = _mm256_fmadd_pd(pv, xs[v], acc[r][v]);
                }
            }
        }
        for r in 0..R {
            for v in 0..V {
                _mm256_storeu_pd(cp.add(r * sh.ldc + 4 * v), acc[r][v]);
            }
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn narrow<const R: usize>(
        c: &mut [f64],
        sh: Shape,
        p: &[f64],
        x: &[f64],
        at: Tile,
        s: [f64; ROWS],
        w: usize,
    ) {
        use core::arch::x86_64::*;
        // Lanes below `w` on: masked loads and stores touch only those.
        let lane = |l: i64| if (l as usize) < w { -1 } else { 0 };
        let mask = _mm256_set_epi64x(lane(3), lane(2), lane(1), lane(0));
        let (cp, pp, xp) = (c.as_mut_ptr().add(at.c), p.as_ptr().add(at.p), x.as_ptr().add(at.x));
        let mut acc = [_mm256_setzero_pd(); R];
        for r in 0..R {
            acc[r] = _mm256_set1_pd(s[r]);
        }
        for k in 0..sh.depth {
            // SAFETY: as in `tile`; the masked load reads only the `w` columns
            // inside the operand.
            let xs = _mm256_maskload_pd(xp.add(k * sh.ldx), mask);
            let pk = pp.add(k * sh.pcol);
            for r in 0..R {
                let pv = _mm256_broadcast_sd(&*pk.add(r * sh.prow));
                acc[r] = _mm256_fmadd_pd(pv, xs, acc[r]);
            }
        }
        for r in 0..R {
            _mm256_maskstore_pd(cp.add(r * sh.ldc), mask, acc[r]);
        }
    }
}

/// `dst[j * rows + i] = src[i * cols + j]`: a `rows x cols` row-major block
/// into its transpose.
pub(crate) fn transpose(src: &[f64], rows: usize, cols: usize, dst: &mut [f64]) {
    let (src, dst) = (&src[..rows * cols], &mut dst[..rows * cols]);
    // Blocks of 4 x 4 read as four rows of four and written as four columns.
    let (r4, c4) = (rows - rows % 4, cols - cols % 4);
    for i0 in (0..r4).step_by(4) {
        for j0 in (0..c4).step_by(4) {
            let mut block = [[0.0; 4]; 4];
            for (r, row) in block.iter_mut().enumerate() {
                row.copy_from_slice(&src[(i0 + r) * cols + j0..(i0 + r) * cols + j0 + 4]);
            }
            for c in 0..4 {
                let out = &mut dst[(j0 + c) * rows + i0..(j0 + c) * rows + i0 + 4];
                for r in 0..4 {
                    out[r] = block[r][c];
                }
            }
        }
        for i in i0..i0 + 4 {
            for j in c4..cols {
                dst[j * rows + i] = src[i * cols + j];
            }
        }
    }
    for i in r4..rows {
        for j in 0..cols {
            dst[j * rows + i] = src[i * cols + j];
        }
    }
}

/// `tanh` of every element, in place ([`super::tanh::tanh`]).
pub(crate) fn tanh_in_place(isa: Isa, v: &mut [f64]) {
    match isa {
        Isa::Portable => tanh_loop(v),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2Fma` exists only where the processor has AVX2 and FMA.
        Isa::Avx2Fma => unsafe { tanh_avx2(v) },
    }
}

/// In chunks of 16, so that four vectors' independent chains (each a long
/// series of dependent steps) are in flight at once.
#[inline(always)]
fn tanh_loop(v: &mut [f64]) {
    let mut chunks = v.chunks_exact_mut(16);
    for chunk in &mut chunks {
        for x in chunk {
            *x = super::tanh::tanh(*x);
        }
    }
    for x in chunks.into_remainder() {
        *x = super::tanh::tanh(*x);
    }
}

/// [`tanh_loop`] compiled for AVX2 (the same operations, four lanes at a time).
///
/// # Safety
/// The processor must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tanh_avx2(v: &mut [f64]) {
    tanh_loop(v);
}

/// Adam's constants for one step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AdamStep {
    pub b1: f64,
    pub b2: f64,
    /// `1 / (1 - beta2^t)`.
    pub inv_c2: f64,
    /// `lr / (1 - beta1^t)`.
    pub step: f64,
    pub eps: f64,
}

/// One Adam update of the parameters `p` with gradient `g` and moments `m`, `v`.
pub(crate) fn adam_update(isa: Isa, a: AdamStep, p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64]) {
    match isa {
        Isa::Portable => adam_loop(a, p, g, m, v),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2Fma` exists only where the processor has AVX2 and FMA.
        Isa::Avx2Fma => unsafe { adam_avx2(a, p, g, m, v) },
    }
}

/// The update, elementwise in the same operations on every path (no fused
/// multiply-add), so both paths give the same bits. The bias correction of the
/// second moment is a product with `1 / (1 - beta2^t)`, not a division: the
/// divider is the loop's bottleneck, and this leaves it one division and one
/// square root per parameter.
#[inline(always)]
fn adam_loop(a: AdamStep, p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64]) {
    let n = p.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        m[i] = a.b1 * m[i] + (1.0 - a.b1) * g[i];
        v[i] = a.b2 * v[i] + (1.0 - a.b2) * g[i] * g[i];
        p[i] -= a.step * m[i] / ((v[i] * a.inv_c2).sqrt() + a.eps);
    }
}

/// [`adam_loop`] compiled for AVX2.
///
/// # Safety
/// The processor must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn adam_avx2(a: AdamStep, p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64]) {
    adam_loop(a, p, g, m, v);
}
