//! The noise floor: what measurement noise alone leaves in the smoothed
//! residual, per axis. It weights the fits ([`crate::fit`]) and decides which
//! axes are mismatched at all ([`crate::locate`]).

/// Per-axis noise floor of the smoothed residual acceleration of `model` on
/// `data`, smoothed over `window` intervals: what measurement noise alone
/// would leave.
///
/// Velocity noise `n` reaches the raw residual in two ways: differenced,
/// through the measured acceleration (`(n_{k+1} - n_k) / dt`), and directly,
/// through the midpoint velocities the model is evaluated at (`J n`, with `J`
/// the model's velocity Jacobian, e.g. the Coriolis term's `u v`). The
/// differenced part has variance `2 s^2 / dt^2` and is estimated from the lag-1
/// and lag-2 differences of the raw residual (variances `6` and `4` times
/// `s^2 / dt^2`; the difference cancels the slow signal), robustly. A moving
/// average of `w` samples shrinks it to `2 s^2 / (dt w)^2` and the direct part
/// to `E[J^2] s^2 / (2 w)`.
pub fn noise_floor(model: &crate::model::VesselModel, data: &crate::data::Data, window: usize) -> [f64; 3] {
    let raw = crate::replay::residual_acceleration(model, data);
    let robust_var = |lag: usize, i: usize| {
        let mut d: Vec<f64> = (lag..raw.len()).map(|k| (raw[k][i] - raw[k - lag][i]).abs()).collect();
        if d.is_empty() {
            return 0.0;
        }
        d.sort_by(f64::total_cmp);
        (1.4826 * d[d.len() / 2]).powi(2)
    };
    let dt = data.dt;
    // Velocity noise variance per axis.
    let s2: [f64; 3] = std::array::from_fn(|i| ((robust_var(1, i) - robust_var(2, i)) / 2.0).max(0.0) * dt * dt);
    // Mean squared velocity Jacobian of the model's acceleration, by central differences.
    let thrust = model.actuators.delivered(&data.f[..data.intervals()], dt);
    let mut j2 = [[0.0; 3]; 3];
    let mut count = 0.0f64;
    for k in (0..data.intervals()).step_by(10) {
        for j in 0..3 {
            let h = 1e-5;
            let (mut qp, mut qm) = (data.mid[k], data.mid[k]);
            qp[3 + j] += h;
            qm[3 + j] -= h;
            let (ap, am) = (model.qdot(&qp, &thrust[k]), model.qdot(&qm, &thrust[k]));
            for i in 0..3 {
                j2[i][j] += ((ap[3 + i] - am[3 + i]) / (2.0 * h)).powi(2);
            }
        }
        count += 1.0;
    }
    let w = window as f64;
    std::array::from_fn(|i| {
        let direct: f64 = (0..3).map(|j| j2[i][j] / count.max(1.0) * s2[j] / 2.0).sum();
        (2.0 * s2[i] / (dt * dt * w * w) + direct / w).sqrt().max(1e-12)
    })
}

/// The noise floor in body-force units, `|M|` applied to the acceleration floor.
pub fn force_floor(model: &crate::model::VesselModel, acc_floor: [f64; 3]) -> [f64; 3] {
    let m = model.mass();
    std::array::from_fn(|i| (0..3).map(|j| (m[i][j] * acc_floor[j]).powi(2)).sum::<f64>().sqrt())
}
