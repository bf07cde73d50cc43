//! What a recording tells about a wind and a wave drift found together.
//!
//! A wind's force at rest is `(X cos g, Y sin g, N sin 2g)` in the body frame,
//! `g` the wind's angle off the bow. Its heading-independent part, the mean
//! `m = (X + Y) / 2` pushing towards the wind's direction, is a constant
//! world-frame force, which is what a wave drift is too. From the motion alone
//! the two can be told apart only through the wind's dependence on the
//! vessel's own velocity (the relative wind), which is weak at a few m/s of
//! wind and one of speed: on the diagnosis sweep's recordings refitting from
//! the true values lands at the same split as the fit's, some way off the
//! truth. What the recording does determine is the wind's heading-dependent
//! part, `Y - X` and `N`, and the sum of the steady pushes. [`split`] gives
//! those, with one standard deviation each from the fit's covariance, and how
//! well the split itself is determined (the standard deviation of `m`).

use crate::family::{Effect, Term};

/// The determined combinations of a wind and a wave drift fitted together.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindDriftSplit {
    /// `Y_wind - X_wind`, N: the wind's heading-dependent push.
    pub anisotropy: f64,
    /// Its standard deviation, N.
    pub anisotropy_se: f64,
    /// The wind's mean `(X + Y) / 2` plus the drift: the steady world-frame push, N.
    pub steady_force: f64,
    /// Its standard deviation, N.
    pub steady_force_se: f64,
    /// The direction it pushes towards, rad (world frame).
    pub steady_direction: f64,
    /// Its standard deviation, rad.
    pub steady_direction_se: f64,
    /// The wind's mean `(X + Y) / 2`, N: the share of the steady push given to the wind.
    pub wind_mean: f64,
    /// Its standard deviation, N: how well the recording splits the steady push.
    pub wind_mean_se: f64,
}

/// The split of `terms`' wind and wave drift, `None` unless both were fitted.
/// `cov` is the covariance of the active parameters of `terms`, in order.
pub fn split(terms: &[Term], cov: &[Vec<f64>]) -> Option<WindDriftSplit> {
    // Where each (term, parameter) sits in `cov`; `None` for a parameter not fitted.
    let mut index = Vec::new();
    let mut k = 0;
    for t in terms {
        index.push(
            t.active
                .iter()
                .map(|a| {
                    let i = a.then_some(k);
                    k += usize::from(*a);
                    i
                })
                .collect::<Vec<_>>(),
        );
    }
    let wind = terms.iter().position(|t| t.effect == Effect::Wind)?;
    let waves = terms.iter().position(|t| t.effect == Effect::Waves)?;
    let (w, d) = (&terms[wind].theta, &terms[waves].theta);
    let (beta, x, y) = (w[1], w[2], w[3]);
    let m = 0.5 * (x + y);
    let (s, c) = beta.sin_cos();
    let fx = d[0] + m * c;
    let fy = d[1] + m * s;
    let f = fx.hypot(fy);
    // Gradients over (wind direction, X, Y, drift_x, drift_y).
    let slots = [(wind, 1), (wind, 2), (wind, 3), (waves, 0), (waves, 1)];
    let variance = |g: [f64; 5]| -> f64 {
        let mut v = 0.0;
        for (a, &(ta, pa)) in slots.iter().enumerate() {
            for (b, &(tb, pb)) in slots.iter().enumerate() {
                if let (Some(i), Some(j)) = (index[ta][pa], index[tb][pb]) {
                    v += g[a] * g[b] * cov[i][j];
                }
            }
        }
        v.max(0.0)
    };
    let dfx = [-m * s, 0.5 * c, 0.5 * c, 1.0, 0.0];
    let dfy = [m * c, 0.5 * s, 0.5 * s, 0.0, 1.0];
    let radial: [f64; 5] = std::array::from_fn(|i| (fx * dfx[i] + fy * dfy[i]) / f.max(1e-12));
    let angular: [f64; 5] = std::array::from_fn(|i| (fx * dfy[i] - fy * dfx[i]) / (f * f).max(1e-24));
    Some(WindDriftSplit {
        anisotropy: y - x,
        anisotropy_se: variance([0.0, -1.0, 1.0, 0.0, 0.0]).sqrt(),
        steady_force: f,
        steady_force_se: variance(radial).sqrt(),
        steady_direction: fy.atan2(fx),
        steady_direction_se: variance(angular).sqrt(),
        wind_mean: m,
        wind_mean_se: variance([0.0, 0.5, 0.5, 0.0, 0.0]).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::family::Term;

    fn term(effect: Effect, theta: Vec<f64>) -> Term {
        let mut t =
            Term::neutral_form(effect, 0, &crate::model::VesselModel::parse(crate::cases::SIM_HULL, "m.toml").unwrap());
        t.theta = theta;
        t
    }

    /// The steady push is the wind's mean plus the drift, as vectors, and its
    /// standard deviations are those of a Monte Carlo draw from the covariance.
    #[test]
    fn the_steady_push_and_its_spread_match_a_monte_carlo_draw() {
        use rand::{Rng, SeedableRng};
        use rand_distr::StandardNormal;
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (beta, x, y) = (rng.random_range(-3.0..3.0), rng.random_range(0.1..0.5), rng.random_range(0.6..1.5));
        let (dx, dy) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let terms = vec![term(Effect::Waves, vec![dx, dy, 0.1]), term(Effect::Wind, vec![4.0, beta, x, y, 0.08])];
        // A random covariance over the 3 + 5 active parameters: A A' / 400.
        let n = 8;
        let a: Vec<Vec<f64>> =
            (0..n).map(|_| (0..n).map(|_| rng.sample::<f64, _>(StandardNormal) / 20.0).collect()).collect();
        let cov: Vec<Vec<f64>> =
            (0..n).map(|i| (0..n).map(|j| (0..n).map(|k| a[i][k] * a[j][k]).sum()).collect()).collect();
        let s = split(&terms, &cov).expect("wind and waves");
        let m = 0.5 * (x + y);
        let (fx, fy) = (dx + m * beta.cos(), dy + m * beta.sin());
        assert!((s.steady_force - fx.hypot(fy)).abs() < 1e-12);
        assert!((s.steady_direction - fy.atan2(fx)).abs() < 1e-12);
        assert!((s.anisotropy - (y - x)).abs() < 1e-12);
        // Draw theta + A z (covariance A A' / 400 with the 1/20 scale above) and measure the spread.
        let draws = 40_000;
        let (mut sf, mut sf2, mut sa, mut sa2) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..draws {
            let z: Vec<f64> = (0..n).map(|_| rng.sample(StandardNormal)).collect();
            let e: Vec<f64> = (0..n).map(|i| (0..n).map(|k| a[i][k] * z[k]).sum()).collect();
            // Order of the active parameters: waves (drift_x, drift_y, moment), wind (speed, beta, X, Y, N).
            let (dx, dy) = (dx + e[0], dy + e[1]);
            let (b, m) = (beta + e[4], 0.5 * (x + e[5] + y + e[6]));
            let (gx, gy) = (dx + m * b.cos(), dy + m * b.sin());
            let f = gx.hypot(gy);
            sf += f;
            sf2 += f * f;
            let an = (y + e[6]) - (x + e[5]);
            sa += an;
            sa2 += an * an;
        }
        let sd = |s: f64, s2: f64| (s2 / draws as f64 - (s / draws as f64).powi(2)).sqrt();
        let (mc_f, mc_a) = (sd(sf, sf2), sd(sa, sa2));
        assert!((s.steady_force_se / mc_f - 1.0).abs() < 0.05, "{} vs {mc_f}", s.steady_force_se);
        assert!((s.anisotropy_se / mc_a - 1.0).abs() < 0.03, "{} vs {mc_a}", s.anisotropy_se);
    }

    #[test]
    fn no_split_without_both() {
        let terms = vec![term(Effect::Wind, vec![4.0, 0.3, 0.2, 0.8, 0.08])];
        assert!(split(&terms, &vec![vec![0.0; 5]; 5]).is_none());
    }
}
