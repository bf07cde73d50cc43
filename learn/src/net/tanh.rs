//! The activation: a branch-free `tanh`, so the loops over a batch vectorise.
//!
//! It is the function codegen emits into every generated crate
//! (`codegen/src/emit/mod.rs`, checked against `libm::tanh` by
//! `tests/tests/fast_tanh.rs`), so a net is trained with the activation the
//! controller evaluates. This crate cannot call the generated crates' copy (it
//! must not depend on them), and they are `no_std` with `libm` as their only
//! dependency, so the 25 lines live in both places.

/// `tanh(x) = sign(x) e / (e + 2)` with `e = expm1(2|x|)`.
///
/// `expm1(a)` is `2^n expm1(r) + (2^n - 1)` with `a = n ln 2 + r`, `|r| <= ln 2 / 2`
/// (Cody-Waite reduction with `ln 2` in two parts) and `expm1(r)` by its Taylor
/// series to `r^13`, whose remainder is below 1e-17 relative there. `|x|` is
/// clamped at 22, where tanh is 1 in f64; NaN stays NaN. Within 1e-15 relative of
/// the standard library's `tanh` (this module's test).
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    const SHIFT: f64 = 6755399441055744.0; // 1.5 * 2^52: adding it rounds to an integer
    const LN2_HI: f64 = 6.931471803691238e-1; // ln 2 in two parts (fdlibm's)
    const LN2_LO: f64 = 1.9082149292705877e-10;
    let a = 2.0 * x.abs();
    // A comparison, not f64::min, so that NaN passes through.
    let a = if a > 44.0 { 44.0 } else { a };
    let t = a * std::f64::consts::LOG2_E + SHIFT;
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

#[cfg(test)]
mod tests {
    use super::tanh;
    use rand::{Rng, SeedableRng};

    fn rel(a: f64, b: f64) -> f64 {
        if a == b {
            0.0
        } else {
            ((a - b) / b).abs()
        }
    }

    #[test]
    fn within_1e15_relative_of_std() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let mut worst: f64 = 0.0;
        for _ in 0..200_000 {
            let x = rng.random_range(-25.0..25.0);
            worst = worst.max(rel(tanh(x), x.tanh()));
            let m = 10f64.powf(rng.random_range(-300.0..0.0));
            worst = worst.max(rel(tanh(-m), (-m).tanh()));
        }
        for k in 1..64 {
            let x = k as f64 * std::f64::consts::LN_2 / 4.0;
            worst = worst.max(rel(tanh(x), x.tanh()));
        }
        assert!(worst < 1e-15, "relative error {worst:e}");
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
    }
}
