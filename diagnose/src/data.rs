//! A recording prepared for diagnosis: per sampling interval, the measured mean
//! acceleration, the midpoint state and the command, plus the checks that say
//! whether a recording can support an identification at all.
//!
//! Why intervals: the command is held from `t_k` to `t_k + dt`, so the
//! velocity change over that interval, divided by `dt`, is the mean
//! acceleration the interval's forces produced. Measurement noise on the
//! velocities enters it differenced, which is why the analysis averages it
//! over [`WINDOW`] intervals: the average telescopes to
//! `(nu_{k+w} - nu_k) / (w dt)`, so centimetre-level noise shrinks by `w`
//! while the slow forces a model misses pass almost unchanged.

use sim::recording::Recording;

/// Intervals averaged by the smoothing filter applied to both sides of every
/// fit (1 s at the paper's 0.1 s sampling).
pub const WINDOW_SECONDS: f64 = 1.0;

/// The shortest training recording diagnosis accepts, s: five folds of
/// cross-validation of 12 s each, with 5 s open-loop windows in every fold.
pub const MIN_TRAINING_SECONDS: f64 = 60.0;
/// The shortest held-out recording, s: a few restarts of the 5 s open-loop window.
pub const MIN_HELDOUT_SECONDS: f64 = 20.0;
/// The coarsest sampling step diagnosis accepts, s.
pub const MAX_DT: f64 = 0.5;

/// One recording, as intervals.
#[derive(Clone, Debug)]
pub struct Data {
    /// Sampling step, s.
    pub dt: f64,
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Measured states at the samples.
    pub q: Vec<[f64; 6]>,
    /// Commands, one per sample (held over the following interval), one
    /// entry per thruster.
    pub f: Vec<Vec<f64>>,
    /// Interval midpoint states: the average of the two samples, heading unwrapped.
    pub mid: Vec<[f64; 6]>,
    /// Mean acceleration over each interval, `(nu_{k+1} - nu_k) / dt`.
    pub acc: Vec<[f64; 3]>,
    /// Samples in the smoothing window.
    pub window: usize,
}

/// Why a recording cannot be diagnosed.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file is not a valid recording (NaN, gaps, unsorted or irregular time, ...).
    #[error("{0}")]
    Recording(#[from] sim::recording::RecordingError),
    /// Too short.
    #[error("{file}: {seconds:.1} s of data ({samples} samples at dt = {dt} s); {role} needs at least {needed:.0} s ({needed_samples} samples at this dt)")]
    TooShort {
        /// The file.
        file: String,
        /// What the recording is for.
        role: &'static str,
        /// Its length, s.
        seconds: f64,
        /// Its samples.
        samples: usize,
        /// Its step, s.
        dt: f64,
        /// Required length, s.
        needed: f64,
        /// Required samples.
        needed_samples: usize,
    },
    /// Sampled too coarsely.
    #[error("{file}: sampled every {dt} s; diagnosis needs dt <= {MAX_DT} s to see the dynamics")]
    TooCoarse {
        /// The file.
        file: String,
        /// Its step.
        dt: f64,
    },
    /// The recording logs another number of thruster commands than the model has thrusters.
    #[error("{file}:1: the header `{header}` logs {recording} thruster command(s) but the model {model_file} has {model} thrusters; diagnosing this recording needs a {recording}-thruster model (or a recording with {model} command columns f1..f{model})")]
    ThrusterCount {
        /// The recording.
        file: String,
        /// Its header line (line 1).
        header: String,
        /// Commands per sample in the recording.
        recording: usize,
        /// The model's file.
        model_file: String,
        /// The model's thrusters.
        model: usize,
    },
    /// Nothing moves.
    #[error("{file}: {what}; a recording needs the vessel driven (thrust commands and motion) to identify anything")]
    NoExcitation {
        /// The file.
        file: String,
        /// What is constant.
        what: String,
    },
}

impl Data {
    /// Prepares a validated recording; `role` ("training" or "held-out") and
    /// `file` name it in errors.
    pub fn new(rec: &Recording, file: &str, role: &'static str) -> Result<Data, DataError> {
        let t: Vec<f64> = rec.samples.iter().map(|s| s.t).collect();
        let q: Vec<[f64; 6]> = rec.samples.iter().map(|s| s.q).collect();
        let f: Vec<Vec<f64>> = rec.samples.iter().map(|s| s.f.to_vec()).collect();
        Data::from_samples(t, q, f, rec.dt, file, role)
    }

    /// Prepares samples already validated as a recording is (regular time
    /// `t` of step `dt`, finite values, the same number of commands in every
    /// row); `role` and `file` name them in errors.
    pub fn from_samples(
        t: Vec<f64>,
        mut q: Vec<[f64; 6]>,
        f: Vec<Vec<f64>>,
        dt: f64,
        file: &str,
        role: &'static str,
    ) -> Result<Data, DataError> {
        let n = t.len();
        let seconds = if n > 1 { t[n - 1] - t[0] } else { 0.0 };
        let needed = if role == "training" { MIN_TRAINING_SECONDS } else { MIN_HELDOUT_SECONDS };
        if !(dt <= MAX_DT) {
            return Err(DataError::TooCoarse { file: file.to_string(), dt });
        }
        if n < 2 || seconds + 0.5 * dt < needed {
            return Err(DataError::TooShort {
                file: file.to_string(),
                role: if role == "training" { "a training recording" } else { "a held-out recording" },
                seconds,
                samples: n,
                dt,
                needed,
                needed_samples: (needed / dt).ceil() as usize + 1,
            });
        }
        let spread = |get: &dyn Fn(usize) -> f64| {
            let (lo, hi) = (0..n).map(get).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
            hi - lo
        };
        let nu = f[0].len();
        if (0..nu).all(|k| spread(&|i| f[i][k]) == 0.0) {
            return Err(DataError::NoExcitation {
                file: file.to_string(),
                what: "every thruster command is constant".into(),
            });
        }
        if (3..6).all(|k| spread(&|i| q[i][k]) < 1e-9) {
            return Err(DataError::NoExcitation { file: file.to_string(), what: "the velocities never change".into() });
        }
        // Unwrap the heading so that midpoints and differences never jump by 2 pi.
        for i in 1..n {
            let d = sim::metrics::wrap(q[i][2] - q[i - 1][2]);
            q[i][2] = q[i - 1][2] + d;
        }
        let mid = (0..n - 1).map(|i| std::array::from_fn(|j| 0.5 * (q[i][j] + q[i + 1][j]))).collect();
        let acc = (0..n - 1).map(|i| std::array::from_fn(|j| (q[i + 1][3 + j] - q[i][3 + j]) / dt)).collect();
        let window = ((WINDOW_SECONDS / dt).round() as usize).max(1);
        Ok(Data { dt, t, q, f, mid, acc, window })
    }

    /// Thruster commands per sample, `K`.
    pub fn nu(&self) -> usize {
        self.f.first().map_or(0, Vec::len)
    }

    /// Checks that this recording (file `file`) logs one command per thruster
    /// of `model`: the error names the file, its header line and both counts.
    pub fn check_thrusters(&self, file: &str, model: &crate::model::VesselModel) -> Result<(), DataError> {
        if self.nu() == model.nu() {
            return Ok(());
        }
        let mut header: Vec<String> = ["t", "x", "y", "psi", "u", "v", "r"].iter().map(|c| c.to_string()).collect();
        header.extend((1..=self.nu()).map(|k| format!("f{k}")));
        Err(DataError::ThrusterCount {
            file: file.to_string(),
            header: header.join(","),
            recording: self.nu(),
            model_file: model.file.clone(),
            model: model.nu(),
        })
    }

    /// Number of intervals.
    pub fn intervals(&self) -> usize {
        self.acc.len()
    }

    /// Moving average over [`Data::window`] intervals of per-interval 3-vectors:
    /// entry `k` averages intervals `k..k + window`. The series is `window - 1` shorter.
    pub fn smooth(&self, x: &[[f64; 3]]) -> Vec<[f64; 3]> {
        moving_average(x, self.window)
    }
}

/// Moving average of width `w` (entries `k..k + w`), by running sums.
pub fn moving_average(x: &[[f64; 3]], w: usize) -> Vec<[f64; 3]> {
    if x.len() < w {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(x.len() + 1 - w);
    let mut sum = [0.0; 3];
    for (i, v) in x.iter().enumerate() {
        for j in 0..3 {
            sum[j] += v[j];
        }
        if i + 1 >= w {
            out.push(sum.map(|s| s / w as f64));
            for j in 0..3 {
                sum[j] -= x[i + 1 - w][j];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_matches_the_direct_sum() {
        let x: Vec<[f64; 3]> = (0..50).map(|i| [i as f64, (i as f64).sin(), 1.0]).collect();
        let m = moving_average(&x, 7);
        assert_eq!(m.len(), 44);
        for (k, v) in m.iter().enumerate() {
            let direct: f64 = (k..k + 7).map(|i| (i as f64).sin()).sum::<f64>() / 7.0;
            assert!((v[1] - direct).abs() < 1e-12);
            assert!((v[0] - (k as f64 + 3.0)).abs() < 1e-12);
        }
    }
}
