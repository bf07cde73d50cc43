//! Where a mismatch lives: which axes, which time spans, which operating
//! regimes, and at which frequencies.

use crate::data::{moving_average, Data};
use serde::Serialize;

/// Axis names in order.
pub const AXES: [&str; 3] = ["surge", "sway", "yaw"];
/// A residual counts as a mismatch on an axis when its RMS exceeds the noise floor by this factor.
pub const SIGNIFICANT_RATIO: f64 = 2.0;
/// Length of the spans time is cut into, s.
pub const SPAN_SECONDS: f64 = 10.0;
/// Welch segment length, samples.
const SEGMENT: usize = 256;
/// Lowest frequency searched for a spectral peak, rad/s (slower than this is
/// the manoeuvring itself, e.g. the tracking sinusoid at 0.13 rad/s).
pub const PEAK_MIN_OMEGA: f64 = 0.5;
/// A spectral peak must stand this far above its neighbourhood.
pub const PEAK_RATIO: f64 = 6.0;
/// ... and this many times further than the commands stand at the same frequency
/// (a controller answering the waves has a smaller peak of its own there).
pub const INPUT_RATIO: f64 = 2.0;

/// One axis's residual.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AxisResidual {
    /// surge, sway or yaw.
    pub axis: &'static str,
    /// RMS of the smoothed residual acceleration.
    pub rms: f64,
    /// What measurement noise alone would give.
    pub noise_floor: f64,
    /// Whether the axis is mismatched (`rms > 2 noise_floor`).
    pub significant: bool,
}

/// A span of time where the residual is large.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Span {
    /// Start, s.
    pub start: f64,
    /// End, s.
    pub end: f64,
    /// Axis with the largest residual there.
    pub axis: &'static str,
    /// Its RMS over the noise floor.
    pub ratio: f64,
}

/// How strongly an axis's residual depends on an operating variable.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Regime {
    /// surge, sway or yaw.
    pub axis: &'static str,
    /// The variable (e.g. `|u|`, `f3`).
    pub variable: String,
    /// Fraction of the residual's variance explained by the variable's quintile (0..1).
    pub strength: f64,
    /// Quintile centres of the variable and the mean residual in each.
    pub bins: Vec<(f64, f64)>,
}

/// A narrow-band peak in the residual.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Peak {
    /// Frequency, rad/s.
    pub omega: f64,
    /// Period, s.
    pub period: f64,
    /// Height over the neighbourhood.
    pub ratio: f64,
    /// Axis where it is highest.
    pub axis: &'static str,
    /// RMS of the residual force in the peak's band, per axis (N, N, N m).
    pub band_rms: [f64; 3],
}

/// Power spectral density of the residual force.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Spectrum {
    /// Frequencies, rad/s.
    pub omega: Vec<f64>,
    /// One-sided PSD per axis, force^2 / Hz.
    pub psd: [Vec<f64>; 3],
    /// The peak, if one is significant and not in the commands.
    pub peak: Option<Peak>,
}

/// Everything about where the mismatch is.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Location {
    /// Per axis.
    pub axes: Vec<AxisResidual>,
    /// The spans with the largest residual, largest first.
    pub spans: Vec<Span>,
    /// The variable each significant axis's residual depends on most.
    pub regimes: Vec<Regime>,
    /// The residual's spectrum.
    pub spectrum: Spectrum,
}

/// The operating variables a residual is checked against, smoothed over
/// [`Data::window`] like the residual (entry `k` averages intervals `k..k + window`).
pub fn regime_variables(data: &Data) -> Vec<(String, Vec<f64>)> {
    let n = data.intervals();
    let col = |f: &dyn Fn(usize) -> f64| (0..n).map(f).collect::<Vec<f64>>();
    let mut out = vec![
        ("u".to_string(), col(&|k| data.mid[k][3])),
        ("|u|".to_string(), col(&|k| data.mid[k][3].abs())),
        ("v".to_string(), col(&|k| data.mid[k][4])),
        ("|v|".to_string(), col(&|k| data.mid[k][4].abs())),
        ("r".to_string(), col(&|k| data.mid[k][5])),
        ("|r|".to_string(), col(&|k| data.mid[k][5].abs())),
        ("heading".to_string(), col(&|k| sim::metrics::wrap(data.mid[k][2]))),
        ("thrust level".to_string(), col(&|k| data.f[k].iter().map(|f| f * f).sum::<f64>().sqrt())),
    ];
    for j in 0..data.nu() {
        out.push((format!("f{}", j + 1), col(&|k| data.f[k][j])));
        out.push((format!("|f{}|", j + 1), col(&|k| data.f[k][j].abs())));
    }
    out.into_iter()
        .map(|(name, x)| {
            let xs: Vec<[f64; 3]> = x.iter().map(|v| [*v, 0.0, 0.0]).collect();
            (name, moving_average(&xs, data.window).into_iter().map(|v| v[0]).collect())
        })
        .collect()
}

/// Quintile bins of `x` (smoothed like the residual) and the residual's mean in each;
/// returns (variance fraction explained, bins).
pub fn binned(x: &[f64], y: &[f64]) -> (f64, Vec<(f64, f64)>) {
    let n = x.len().min(y.len());
    if n < 10 {
        return (0.0, Vec::new());
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mean = y[..n].iter().sum::<f64>() / n as f64;
    let total: f64 = y[..n].iter().map(|v| (v - mean).powi(2)).sum();
    let mut between = 0.0;
    let mut bins = Vec::new();
    for b in 0..5 {
        let idx = &order[b * n / 5..(b + 1) * n / 5];
        let xm = idx.iter().map(|&i| x[i]).sum::<f64>() / idx.len() as f64;
        let ym = idx.iter().map(|&i| y[i]).sum::<f64>() / idx.len() as f64;
        between += idx.len() as f64 * (ym - mean).powi(2);
        bins.push((xm, ym));
    }
    (if total > 0.0 { between / total } else { 0.0 }, bins)
}

/// Welch power spectral density of `x` sampled every `dt`: Hann segments of
/// [`SEGMENT`] samples (fewer if the series is short), half overlapping.
pub fn welch(x: &[f64], dt: f64) -> (Vec<f64>, Vec<f64>) {
    let len = SEGMENT.min(x.len().next_power_of_two() / 2).max(16);
    let window: Vec<f64> =
        (0..len).map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / len as f64).cos()).collect();
    let wss: f64 = window.iter().map(|w| w * w).sum();
    let bins = len / 2;
    let mut psd = vec![0.0; bins];
    let mut segments = 0;
    let mut start = 0;
    // Twiddles once.
    let cos: Vec<f64> = (0..len).map(|i| (2.0 * std::f64::consts::PI * i as f64 / len as f64).cos()).collect();
    let sin: Vec<f64> = (0..len).map(|i| (2.0 * std::f64::consts::PI * i as f64 / len as f64).sin()).collect();
    while start + len <= x.len() {
        let seg = &x[start..start + len];
        let mean = seg.iter().sum::<f64>() / len as f64;
        let w: Vec<f64> = seg.iter().zip(&window).map(|(v, w)| (v - mean) * w).collect();
        for (k, p) in psd.iter_mut().enumerate().skip(1) {
            let (mut re, mut im) = (0.0, 0.0);
            for (i, v) in w.iter().enumerate() {
                let j = (i * k) % len;
                re += v * cos[j];
                im -= v * sin[j];
            }
            *p += 2.0 * dt * (re * re + im * im) / wss;
        }
        segments += 1;
        start += len / 2;
    }
    let omega = (0..bins).map(|k| 2.0 * std::f64::consts::PI * k as f64 / (len as f64 * dt)).collect();
    (omega, psd.into_iter().map(|p| p / segments.max(1) as f64).collect())
}

/// Median of the PSD around bin `k`, leaving out the bins next to it.
fn background(psd: &[f64], k: usize) -> f64 {
    let lo = k.saturating_sub(10).max(1);
    let hi = (k + 11).min(psd.len());
    let mut v: Vec<f64> = (lo..hi).filter(|&j| j + 2 < k || j > k + 2).map(|j| psd[j]).collect();
    if v.is_empty() {
        return f64::INFINITY;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The residual force's spectrum and its significant peak, if any. A peak
/// the commands have as strongly is the manoeuvre, not the environment, and is ignored.
pub fn spectrum<C: AsRef<[f64]>>(force: &[[f64; 3]], commands: &[C], dt: f64) -> Spectrum {
    let series: [Vec<f64>; 3] = std::array::from_fn(|i| force.iter().map(|f| f[i]).collect());
    let (omega, p0) = welch(&series[0], dt);
    let psd: [Vec<f64>; 3] = [p0, welch(&series[1], dt).1, welch(&series[2], dt).1];
    let input: Vec<f64> = {
        let nu = commands.first().map_or(0, |f| f.as_ref().len());
        let per: Vec<Vec<f64>> =
            (0..nu).map(|j| welch(&commands.iter().map(|f| f.as_ref()[j]).collect::<Vec<_>>(), dt).1).collect();
        (0..omega.len()).map(|k| per.iter().map(|p| p[k]).sum()).collect()
    };
    let df = if omega.len() > 1 { omega[1] / (2.0 * std::f64::consts::PI) } else { 0.0 };
    let mut peak: Option<Peak> = None;
    let top = (omega.len() as f64 * 0.8) as usize;
    for axis in 0..3 {
        for k in 3..top {
            if omega[k] < PEAK_MIN_OMEGA || psd[axis][k] < psd[axis][k - 1] || psd[axis][k] < psd[axis][k + 1] {
                continue;
            }
            let ratio = psd[axis][k] / background(&psd[axis], k);
            let input_bg = background(&input, k);
            let input_ratio = if input_bg > 0.0 { input[k] / input_bg } else { 0.0 };
            if std::env::var_os("DIAGNOSE_TRACE").is_some() && ratio > 3.0 {
                eprintln!(
                    "  spectrum: {} local peak at {:.2} rad/s, {ratio:.1}x, commands {input_ratio:.1}x",
                    AXES[axis], omega[k]
                );
            }
            if ratio > PEAK_RATIO && ratio > INPUT_RATIO * input_ratio && peak.as_ref().is_none_or(|p| ratio > p.ratio)
            {
                // Parabolic interpolation of the peak frequency on the log PSD.
                let (a, b, c) = (psd[axis][k - 1].ln(), psd[axis][k].ln(), psd[axis][k + 1].ln());
                let shift = if (a - 2.0 * b + c).abs() > 1e-12 { 0.5 * (a - c) / (a - 2.0 * b + c) } else { 0.0 };
                let w = omega[k] + shift.clamp(-0.5, 0.5) * omega[1];
                let band_rms = std::array::from_fn(|i| {
                    let bg = background(&psd[i], k);
                    let var: f64 = (k - 2..=k + 2).map(|j| (psd[i][j] - bg).max(0.0) * df).sum();
                    var.sqrt()
                });
                peak =
                    Some(Peak { omega: w, period: 2.0 * std::f64::consts::PI / w, ratio, axis: AXES[axis], band_rms });
            }
        }
    }
    Spectrum { omega, psd, peak }
}

/// Locates the mismatch of `model`'s residual accelerations `acc_residual` and
/// residual forces `force_residual` (per interval, unsmoothed) on `data`.
pub fn locate(
    model: &crate::model::VesselModel,
    data: &Data,
    acc_residual: &[[f64; 3]],
    force_residual: &[[f64; 3]],
) -> Location {
    let w = data.window;
    let smooth = moving_average(acc_residual, w);
    let floor = crate::floor::noise_floor(model, data, w);
    let n = smooth.len().max(1) as f64;
    let axes: Vec<AxisResidual> = (0..3)
        .map(|i| {
            let rms = (smooth.iter().map(|a| a[i] * a[i]).sum::<f64>() / n).sqrt();
            AxisResidual { axis: AXES[i], rms, noise_floor: floor[i], significant: rms > SIGNIFICANT_RATIO * floor[i] }
        })
        .collect();
    // Spans: RMS over floor in consecutive stretches.
    let per_span = ((SPAN_SECONDS / data.dt).round() as usize).max(1);
    let mut spans: Vec<Span> = smooth
        .chunks(per_span)
        .enumerate()
        .map(|(c, chunk)| {
            let ratios: [f64; 3] = std::array::from_fn(|i| {
                (chunk.iter().map(|a| a[i] * a[i]).sum::<f64>() / chunk.len() as f64).sqrt() / floor[i]
            });
            let axis = (0..3).max_by(|&a, &b| ratios[a].total_cmp(&ratios[b])).unwrap_or(0);
            let start = data.t[0] + (c * per_span) as f64 * data.dt;
            Span { start, end: start + chunk.len() as f64 * data.dt, axis: AXES[axis], ratio: ratios[axis] }
        })
        .filter(|s| s.ratio > SIGNIFICANT_RATIO)
        .collect();
    spans.sort_by(|a, b| b.ratio.total_cmp(&a.ratio));
    spans.truncate(5);
    // Regimes, for the significant axes.
    let vars = regime_variables(data);
    let mut regimes = Vec::new();
    for (i, a) in axes.iter().enumerate() {
        if !a.significant {
            continue;
        }
        let y: Vec<f64> = smooth.iter().map(|s| s[i]).collect();
        let best = vars
            .iter()
            .map(|(name, x)| {
                let (strength, bins) = binned(x, &y);
                Regime { axis: AXES[i], variable: name.clone(), strength, bins }
            })
            .max_by(|a, b| a.strength.total_cmp(&b.strength));
        regimes.extend(best);
    }
    let spectrum = spectrum(force_residual, &data.f[..data.intervals()], data.dt);
    Location { axes, spans, regimes, spectrum }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sinusoid of amplitude A in white noise: the PSD integrates to the
    /// variance, and the peak is found at its frequency with its RMS.
    #[test]
    fn welch_finds_a_sinusoid_and_keeps_its_power() {
        let dt = 0.1;
        let mut state = 12345u64;
        let mut noise = || {
            // A small LCG-based uniform noise: deterministic, zero mean.
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.2
        };
        let force: Vec<[f64; 3]> = (0..3000).map(|k| [(2.0 * k as f64 * dt).sin() * 1.5, noise(), noise()]).collect();
        let commands = vec![[0.0; 4]; 3000];
        let s = spectrum(&force, &commands, dt);
        let p = s.peak.expect("a peak");
        assert!((p.omega - 2.0).abs() < 0.05, "peak at {}", p.omega);
        assert!((p.band_rms[0] - 1.5 / 2f64.sqrt()).abs() < 0.1, "band RMS {}", p.band_rms[0]);
        let var: f64 = s.psd[1].iter().sum::<f64>() * s.omega[1] / (2.0 * std::f64::consts::PI);
        // Uniform on [-0.1, 0.1]: variance 0.1^2 / 3.
        assert!((var / (0.01 / 3.0) - 1.0).abs() < 0.15, "noise variance {var}");
    }
}
