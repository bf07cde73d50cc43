//! How well a model reproduces a recording: one-step residual accelerations
//! per axis, and open-loop predictions restarted along the recording.

use crate::data::Data;
use crate::model::VesselModel;
use serde::Serialize;

/// Open-loop horizons, s.
pub const HORIZONS: [f64; 2] = [2.0, 5.0];
/// Open-loop windows restart every this many seconds.
pub const RESTART_SECONDS: f64 = 1.0;

/// Fit of a model to one recording.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FitStats {
    /// RMS of the residual acceleration (measured minus predicted, averaged over
    /// 1 s), per axis: surge and sway in m/s^2, yaw in rad/s^2.
    pub one_step_rmse: Axes,
    /// Open-loop prediction errors at the end of each window.
    pub open_loop: Vec<OpenLoop>,
}

/// A value per axis.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Axes {
    /// Surge.
    pub surge: f64,
    /// Sway.
    pub sway: f64,
    /// Yaw.
    pub yaw: f64,
}

impl Axes {
    /// From `[surge, sway, yaw]`.
    pub fn from_array(a: [f64; 3]) -> Axes {
        Axes { surge: a[0], sway: a[1], yaw: a[2] }
    }
    /// As `[surge, sway, yaw]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.surge, self.sway, self.yaw]
    }
}

/// Open-loop error over one horizon.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct OpenLoop {
    /// Window length, s.
    pub horizon: f64,
    /// Windows replayed.
    pub windows: usize,
    /// RMS over windows of the final position error, m.
    pub position_rmse: f64,
    /// RMS over windows of the final heading error, rad.
    pub heading_rmse: f64,
}

/// Residual accelerations of `model` on `data`, per interval (not smoothed).
pub fn residual_acceleration(model: &VesselModel, data: &Data) -> Vec<[f64; 3]> {
    let thrust = model.actuators.delivered(&data.f[..data.intervals()], data.dt);
    (0..data.intervals())
        .map(|k| {
            let qd = model.qdot(&data.mid[k], &thrust[k]);
            std::array::from_fn(|i| data.acc[k][i] - qd[3 + i])
        })
        .collect()
}

/// Open-loop replay: from the measured state at each restart, the model
/// integrated with the recorded commands for `horizon` seconds.
pub fn open_loop(model: &VesselModel, data: &Data, horizon: f64) -> OpenLoop {
    let thrust = model.actuators.delivered(&data.f, data.dt);
    let steps = (horizon / data.dt).round() as usize;
    let every = ((RESTART_SECONDS / data.dt).round() as usize).max(1);
    let (mut sp, mut sh, mut count) = (0.0, 0.0, 0usize);
    let mut start = 0;
    while start + steps < data.q.len() {
        let mut q = data.q[start];
        for k in start..start + steps {
            q = model.advance(&q, &thrust[k], data.dt);
        }
        let m = &data.q[start + steps];
        sp += (q[0] - m[0]).powi(2) + (q[1] - m[1]).powi(2);
        sh += sim::metrics::wrap(q[2] - m[2]).powi(2);
        count += 1;
        start += every;
    }
    let n = count.max(1) as f64;
    OpenLoop { horizon, windows: count, position_rmse: (sp / n).sqrt(), heading_rmse: (sh / n).sqrt() }
}

/// The fit of `model` to `data`.
pub fn fit_stats(model: &VesselModel, data: &Data) -> FitStats {
    let smooth = data.smooth(&residual_acceleration(model, data));
    let n = smooth.len().max(1) as f64;
    let rms = std::array::from_fn(|i| (smooth.iter().map(|a| a[i] * a[i]).sum::<f64>() / n).sqrt());
    FitStats {
        one_step_rmse: Axes::from_array(rms),
        open_loop: HORIZONS.iter().map(|&h| open_loop(model, data, h)).collect(),
    }
}
