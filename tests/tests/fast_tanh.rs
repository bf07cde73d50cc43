//! The generated crates' tanh (branch-free, so the MLP's batch loops vectorise)
//! against libm's, at random points over the range where it is not exactly ±1,
//! near 0 where relative accuracy is hardest, and at the special values.

use rand::{Rng, SeedableRng};

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        ((a - b) / b).abs()
    }
}

#[test]
fn fast_tanh_is_within_1e15_relative_of_libm() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut worst: (f64, f64) = (0.0, 0.0);
    let mut check = |x: f64| {
        let e = rel(asv::tanh(x), libm::tanh(x));
        if e > worst.0 {
            worst = (e, x);
        }
    };
    for _ in 0..1_000_000 {
        check(rng.random_range(-25.0..25.0));
    }
    for _ in 0..100_000 {
        // Log-uniform magnitudes from 1e-300 to 1, both signs.
        let m = 10f64.powf(rng.random_range(-300.0..0.0));
        check(if rng.random_bool(0.5) { m } else { -m });
    }
    // Where the argument reduction changes n, and the clamp.
    for k in 1..64 {
        let x = k as f64 * std::f64::consts::LN_2 / 4.0;
        for d in [-1e-12, 0.0, 1e-12] {
            check(x + d);
            check(-(x + d));
        }
    }
    for x in [22.0, 22.5, 1e300, f64::MAX, f64::MIN_POSITIVE, 5e-324] {
        check(x);
        check(-x);
    }
    eprintln!("largest relative error {:e} at x = {}", worst.0, worst.1);
    assert!(worst.0 < 1e-15, "relative error {:e} at x = {}", worst.0, worst.1);
    assert_eq!(asv::tanh(f64::INFINITY), 1.0);
    assert_eq!(asv::tanh(f64::NEG_INFINITY), -1.0);
    assert!(asv::tanh(f64::NAN).is_nan());
    assert_eq!(asv::tanh(0.0).to_bits(), 0.0f64.to_bits());
    assert_eq!(asv::tanh(-0.0).to_bits(), (-0.0f64).to_bits());
    // The coupled crate emits the same function.
    assert_eq!(asv_coupled::tanh(0.3), asv::tanh(0.3));
}

/// `learn::net::tanh` is a copy of the generated crates' tanh (the training
/// passes must not depend on a generated crate): the two must agree bit for
/// bit, or a net trained with one would be run with another function.
#[test]
fn the_training_passes_tanh_is_the_generated_one_bit_for_bit() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    let mut points: Vec<f64> = (0..200_000).map(|_| rng.random_range(-25.0..25.0)).collect();
    points.extend((0..20_000).map(|_| {
        let m = 10f64.powf(rng.random_range(-300.0..0.0));
        if rng.random_bool(0.5) {
            m
        } else {
            -m
        }
    }));
    points.extend([0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::MIN_POSITIVE, 19.0, -19.0, 1e300]);
    for x in points {
        let (a, b) = (learn::net::tanh::tanh(x), asv::tanh(x));
        assert_eq!(a.to_bits(), b.to_bits(), "tanh({x:e}): learn {a:e}, generated {b:e}");
    }
    let nan = learn::net::tanh::tanh(f64::NAN);
    assert!(nan.is_nan() && asv::tanh(f64::NAN).is_nan());
}
