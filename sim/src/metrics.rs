//! Tracking metrics of section V: distance and heading errors after the
//! convergence time, and the thrust effort F_RMS of eq. 35.

use serde::Serialize;

/// The metrics of a closed-loop run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrackingMetrics {
    /// Mean Euclidean distance error after the convergence time, m (NaN when the run
    /// is not longer than the convergence time).
    pub mean_distance_error: f64,
    /// RMS Euclidean distance error after the convergence time, m.
    pub rms_distance_error: f64,
    /// Mean absolute heading error after the convergence time, rad.
    pub mean_heading_error: f64,
    /// `F_RMS = sqrt(1/T sum_i (f1^2 + ... + fK^2))` over the whole run (eq. 35, the
    /// paper's K = 4), N.
    pub f_rms: f64,
    /// F_RMS split by frequency over the whole run, N: below, between and above
    /// [`THRUST_BAND_EDGES_HZ`]. The squares add up to `f_rms^2` (Parseval), so the
    /// split says where the thrust goes: holding the path (slow), answering
    /// the waves (the paper's wave spectrum peaks at 2 rad/s, 0.32 Hz), or faster.
    pub f_rms_bands: [f64; 3],
    /// Seconds excluded at the start.
    pub convergence_time: f64,
    /// Samples the errors were averaged over.
    pub samples: usize,
}

/// The frequencies, Hz, that split F_RMS into [`TrackingMetrics::f_rms_bands`].
pub const THRUST_BAND_EDGES_HZ: [f64; 2] = [0.2, 0.5];

/// RMS of the summed thrust power per frequency band: `f` the commands of `nu`
/// thrusters sampled every `dt` seconds (`nu` numbers per sample, sample after
/// sample; a trailing partial sample is ignored), split at [`THRUST_BAND_EDGES_HZ`]. A discrete Fourier transform of
/// the whole record (bin `k` at `k / (n dt)` Hz, its mirror `n - k` at the same
/// frequency), so the bands' squares add up to the mean square exactly. Only the
/// bins below the top edge are transformed (a tenth of them at 10 Hz); the top
/// band is the rest of the mean square.
pub fn thrust_bands(f: &[f64], nu: usize, dt: f64) -> [f64; 3] {
    let n = f.len().checked_div(nu).unwrap_or(0);
    if n == 0 || !(dt > 0.0) {
        return [f64::NAN; 3];
    }
    let f = &f[..n * nu];
    let total: f64 = f.chunks_exact(nu).map(|c| c.iter().map(|x| x * x).sum::<f64>()).sum::<f64>() * n as f64;
    // Twiddles once: bin k at sample j uses angle 2 pi (k j mod n) / n.
    let (cos, sin): (Vec<f64>, Vec<f64>) =
        (0..n).map(|m| (2.0 * std::f64::consts::PI * m as f64 / n as f64).sin_cos()).map(|(s, c)| (c, s)).unzip();
    let mut power = [0.0; 3];
    for k in 0..=n / 2 {
        let hz = k as f64 / (n as f64 * dt);
        let band = THRUST_BAND_EDGES_HZ.iter().filter(|&&e| hz >= e).count();
        if band == 2 {
            break;
        }
        let mirrored = if k == 0 || 2 * k == n { 1.0 } else { 2.0 };
        let mut bin = 0.0;
        for i in 0..nu {
            let (mut re, mut im, mut m) = (0.0, 0.0, 0usize);
            for sample in f.chunks_exact(nu) {
                re += sample[i] * cos[m];
                im -= sample[i] * sin[m];
                m += k;
                if m >= n {
                    m -= n;
                }
            }
            bin += re * re + im * im;
        }
        power[band] += mirrored * bin;
    }
    power[2] = (total - power[0] - power[1]).max(0.0);
    power.map(|p| (p / (n * n) as f64).sqrt())
}

/// `a` wrapped to (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let pi = std::f64::consts::PI;
    let w = a - 2.0 * pi * ((a + pi) / (2.0 * pi)).floor();
    if w <= -pi {
        w + 2.0 * pi
    } else {
        w
    }
}

/// Metrics from the time stamps, true states, references and commands of a run
/// (`f`: `nu` numbers per step, step after step).
pub fn tracking(
    t: &[f64],
    q: &[[f64; 6]],
    q_ref: &[[f64; 6]],
    f: &[f64],
    nu: usize,
    convergence_time: f64,
) -> TrackingMetrics {
    let (mut d, mut d2, mut h, mut n) = (0.0, 0.0, 0.0, 0usize);
    for i in 0..t.len() {
        if t[i] < convergence_time {
            continue;
        }
        let e = ((q[i][0] - q_ref[i][0]).powi(2) + (q[i][1] - q_ref[i][1]).powi(2)).sqrt();
        d += e;
        d2 += e * e;
        h += wrap(q[i][2] - q_ref[i][2]).abs();
        n += 1;
    }
    // No samples after the convergence time: the errors are undefined (NaN, null in JSON).
    let m = if n == 0 { f64::NAN } else { n as f64 };
    let rows = f.chunks_exact(nu.max(1));
    let steps = rows.len();
    let effort: f64 = rows.map(|c| c.iter().map(|x| x * x).sum::<f64>()).sum();
    TrackingMetrics {
        mean_distance_error: d / m,
        rms_distance_error: (d2 / m).sqrt(),
        mean_heading_error: h / m,
        f_rms: (effort / steps.max(1) as f64).sqrt(),
        f_rms_bands: thrust_bands(f, nu, if t.len() >= 2 { t[1] - t[0] } else { f64::NAN }),
        convergence_time,
        samples: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Sinusoids on whole bins of random amplitude and phase, one per band and
    /// thruster, against the analytic RMS `sqrt(sum a^2 / 2)` per band, plus a
    /// constant (the slow band's DC); the bands add up to F_RMS.
    #[test]
    fn thrust_bands_of_random_sinusoids_match_the_analytic_rms() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(35);
        for nu in [4, 1, 2, 6, 4] {
            let n = rng.random_range(600..1800);
            let dt = 0.1;
            let hz_of = |k: usize| k as f64 / (n as f64 * dt);
            let bins_in = |lo: f64, hi: f64| (1..n / 2).filter(move |&k| hz_of(k) >= lo && hz_of(k) < hi);
            let ranges = [(0.0, 0.2), (0.2, 0.5), (0.5, 1.0 / (2.0 * dt))];
            let mut f = vec![vec![0.0; nu]; n];
            let mut expected = [0.0; 3];
            let dc: Vec<f64> = (0..nu).map(|_| rng.random_range(-1.0..1.0)).collect();
            expected[0] += dc.iter().map(|d| d * d).sum::<f64>();
            for (b, &(lo, hi)) in ranges.iter().enumerate() {
                let bins: Vec<usize> = bins_in(lo, hi).collect();
                for i in 0..nu {
                    let k = bins[rng.random_range(0..bins.len())];
                    let (a, phase) = (rng.random_range(0.1..2.0), rng.random_range(0.0..std::f64::consts::TAU));
                    expected[b] += a * a / 2.0;
                    for (j, s) in f.iter_mut().enumerate() {
                        s[i] += a * (2.0 * std::f64::consts::PI * k as f64 * j as f64 / n as f64 + phase).cos();
                    }
                }
            }
            for s in f.iter_mut() {
                for i in 0..nu {
                    s[i] += dc[i];
                }
            }
            let f: Vec<f64> = f.concat();
            let bands = thrust_bands(&f, nu, dt);
            for b in 0..3 {
                assert!(
                    (bands[b] - expected[b].sqrt()).abs() < 1e-9,
                    "band {b}: {} vs {}",
                    bands[b],
                    expected[b].sqrt()
                );
            }
            let t: Vec<f64> = (0..n).map(|j| j as f64 * dt).collect();
            let m = tracking(&t, &vec![[0.0; 6]; n], &vec![[0.0; 6]; n], &f, nu, 0.0);
            assert!((bands.iter().map(|b| b * b).sum::<f64>() - m.f_rms * m.f_rms).abs() < 1e-9);
            assert_eq!(m.f_rms_bands, bands);
        }
    }

    #[test]
    fn metrics_of_a_constant_offset() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let q_ref = vec![[0.0; 6]; 100];
        let q: Vec<[f64; 6]> = t
            .iter()
            .map(|&ti| if ti < 2.0 { [5.0, 0.0, 1.0, 0.0, 0.0, 0.0] } else { [0.3, 0.4, 0.1, 0.0, 0.0, 0.0] })
            .collect();
        let f = [1.0, -1.0, 1.0, -1.0].repeat(100);
        let m = tracking(&t, &q, &q_ref, &f, 4, 2.0);
        assert!((m.mean_distance_error - 0.5).abs() < 1e-12);
        assert!((m.rms_distance_error - 0.5).abs() < 1e-12);
        assert!((m.mean_heading_error - 0.1).abs() < 1e-12);
        assert!((m.f_rms - 2.0).abs() < 1e-12);
        assert_eq!(m.samples, 80);
        // Six thrusters at 1 N each: sqrt(6) N, whatever the errors.
        let m = tracking(&t, &q, &q_ref, &[1.0; 6].repeat(100), 6, 2.0);
        assert!((m.f_rms - 6f64.sqrt()).abs() < 1e-12);
    }
}
