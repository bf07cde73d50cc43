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
    /// `F_RMS = sqrt(1/T sum_i (f1^2 + f2^2 + f3^2 + f4^2))` over the whole run (eq. 35), N.
    pub f_rms: f64,
    /// Seconds excluded at the start.
    pub convergence_time: f64,
    /// Samples the errors were averaged over.
    pub samples: usize,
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

/// Metrics from the time stamps, true states, references and commands of a run.
pub fn tracking(
    t: &[f64],
    q: &[[f64; 6]],
    q_ref: &[[f64; 6]],
    f: &[[f64; 4]],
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
    let effort: f64 = f.iter().map(|c| c.iter().map(|x| x * x).sum::<f64>()).sum();
    TrackingMetrics {
        mean_distance_error: d / m,
        rms_distance_error: (d2 / m).sqrt(),
        mean_heading_error: h / m,
        f_rms: (effort / f.len().max(1) as f64).sqrt(),
        convergence_time,
        samples: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_constant_offset() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let q_ref = vec![[0.0; 6]; 100];
        let q: Vec<[f64; 6]> = t
            .iter()
            .map(|&ti| if ti < 2.0 { [5.0, 0.0, 1.0, 0.0, 0.0, 0.0] } else { [0.3, 0.4, 0.1, 0.0, 0.0, 0.0] })
            .collect();
        let f = vec![[1.0, -1.0, 1.0, -1.0]; 100];
        let m = tracking(&t, &q, &q_ref, &f, 2.0);
        assert!((m.mean_distance_error - 0.5).abs() < 1e-12);
        assert!((m.rms_distance_error - 0.5).abs() < 1e-12);
        assert!((m.mean_heading_error - 0.1).abs() < 1e-12);
        assert!((m.f_rms - 2.0).abs() < 1e-12);
        assert_eq!(m.samples, 80);
    }
}
