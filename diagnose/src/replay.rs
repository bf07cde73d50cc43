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

/// `model` integrated from `q0` through the delivered `thrust`, one sample each.
fn run_from(model: &VesselModel, thrust: &[Vec<f64>], dt: f64, q0: [f64; 6]) -> [f64; 6] {
    thrust.iter().fold(q0, |q, th| model.advance(&q, th, dt))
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
        let q = run_from(model, &thrust[start..start + steps], data.dt, data.q[start]);
        let m = &data.q[start + steps];
        sp += (q[0] - m[0]).powi(2) + (q[1] - m[1]).powi(2);
        sh += sim::metrics::wrap(q[2] - m[2]).powi(2);
        count += 1;
        start += every;
    }
    let n = count.max(1) as f64;
    OpenLoop { horizon, windows: count, position_rmse: (sp / n).sqrt(), heading_rmse: (sh / n).sqrt() }
}

/// Per-channel white-noise standard deviation of the measured state
/// `[x, y, psi, u, v, r]`: the robust spread (median absolute value, scaled to
/// a normal's s.d.) of third differences, which a white sequence of s.d. `s`
/// gives variance `20 s^2` and a smooth motion only `O(dt^3)`.
pub fn measurement_noise(data: &Data) -> [f64; 6] {
    std::array::from_fn(|i| {
        let mut d: Vec<f64> =
            data.q.windows(4).map(|w| (w[3][i] - 3.0 * w[2][i] + 3.0 * w[1][i] - w[0][i]).abs()).collect();
        if d.is_empty() {
            return 0.0;
        }
        d.sort_by(f64::total_cmp);
        1.4826 * d[d.len() / 2] / 20f64.sqrt()
    })
}

/// The open-loop position error of two models on the same windows, each window
/// weighted by how well it can be predicted at all.
///
/// Measurement noise on a window's start state (and end position) gives its
/// endpoint error a variance `s^2` even for a model without error; where the
/// hull is directionally unstable (the Munk moment `(m22 - m11) u v` at speed)
/// the start's velocity noise grows several-fold per second, and a window's `s`
/// reaches metres. The plain RMS over windows is then decided by which side of
/// the noise the recording fell on in those few windows, not by the model.
/// Here each window's squared error is weighted by `1 / s^2` (inverse-variance
/// weighting), with `s` the larger of the two models' spreads so that both are
/// scored with the same weights.
///
/// Each model starts a window from the state it estimates from the
/// [`START_ARC_SECONDS`] of measurements before it (as an observer running the
/// model would), not from the one noisy sample at the start: on a slow hull
/// (X4's 36 s surge time constant) a sample's 1 cm/s velocity noise alone
/// carries 5 cm over 5 s, more than most effects add.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Conditioned {
    /// Window length, s.
    pub horizon: f64,
    /// Windows replayed.
    pub windows: usize,
    /// `(sum w)^2 / sum w^2`: how many windows the weights amount to.
    pub effective_windows: f64,
    /// The same with the first model's own spreads alone: what the recording
    /// allows. Well below it, the second model's sensitivity decides the weights.
    pub effective_windows_given: f64,
    /// Weighted RMS of the first model's final position errors, m.
    pub before: f64,
    /// Weighted RMS of the second model's, m.
    pub after: f64,
    /// What a model whose only error is the start-state noise scores in
    /// expectation, `sqrt(n / sum 1/s^2)`, m.
    pub floor: f64,
}

/// Seconds of measurements before each window from which
/// [`conditioned_open_loop`] estimates the window's start state.
///
/// Two seconds: the estimate's velocity noise falls about fivefold from the
/// single sample's (20 velocity and 20 position samples through the model),
/// while a model error `da` in acceleration biases the estimate by about
/// `da * 1 s`, a fifth of what it adds over a 5 s window itself, and in the
/// same direction (the arc is before the window, so the start cannot absorb
/// the window's error).
pub const START_ARC_SECONDS: f64 = 2.0;

/// A window's start: the state `back` samples before it, estimated, and a
/// square root of that estimate's covariance (its columns are the sigma
/// directions).
struct Start {
    /// The arc's first sample.
    first: usize,
    /// The estimated state at `first`.
    state: [f64; 6],
    /// Columns `S e_j` with `S S' = P`, the estimate's covariance.
    sqrt_cov: [[f64; 6]; 6],
}

/// `model`'s states at samples `first..=first + n` from `q0` at `first`.
fn trajectory(
    model: &VesselModel,
    thrust: &[Vec<f64>],
    dt: f64,
    first: usize,
    n: usize,
    q0: [f64; 6],
) -> Vec<[f64; 6]> {
    let mut out = Vec::with_capacity(n + 1);
    out.push(q0);
    for k in 0..n {
        let q = model.advance(&out[k], &thrust[first + k], dt);
        out.push(q);
    }
    out
}

/// The state at sample `first` that best explains, through `model` and the
/// delivered thrust, the measurements at `first..=first + back`, weighted by
/// the measurement noise `sd` (two Gauss-Newton steps from the measured state;
/// the problem is nearly linear over two seconds), with the covariance
/// `(J' W J)^-1` of that fit. Without a positive noise level on every channel
/// (a noise-free recording) the measured state is the estimate.
fn estimate_start(
    model: &VesselModel,
    thrust: &[Vec<f64>],
    data: &Data,
    first: usize,
    back: usize,
    sd: &[f64; 6],
) -> Start {
    let diagonal = |s: &[f64; 6]| std::array::from_fn(|j| std::array::from_fn(|i| if i == j { s[i] } else { 0.0 }));
    let mut state = data.q[first];
    if back == 0 || !sd.iter().all(|s| *s > 0.0 && s.is_finite()) {
        return Start { first, state, sqrt_cov: diagonal(sd) };
    }
    let residuals = |q0: [f64; 6]| -> Vec<f64> {
        let path = trajectory(model, thrust, data.dt, first, back, q0);
        path.iter()
            .zip(&data.q[first..=first + back])
            .flat_map(|(q, m)| {
                (0..6).map(move |i| {
                    let d = if i == 2 { sim::metrics::wrap(q[i] - m[i]) } else { q[i] - m[i] };
                    d / sd[i]
                })
            })
            .collect()
    };
    let mut normal = None;
    for _ in 0..2 {
        let r = residuals(state);
        let jac: Vec<Vec<f64>> = (0..6)
            .map(|j| {
                let h = 1e-3 * sd[j];
                let mut q = state;
                q[j] += h;
                residuals(q).iter().zip(&r).map(|(a, b)| (a - b) / h).collect()
            })
            .collect();
        let a: Vec<Vec<f64>> =
            (0..6).map(|i| (0..6).map(|j| jac[i].iter().zip(&jac[j]).map(|(x, y)| x * y).sum()).collect()).collect();
        let g: Vec<f64> = (0..6).map(|i| jac[i].iter().zip(&r).map(|(x, y)| x * y).sum()).collect();
        let Some(l) = codegen::numerics::cholesky(&a) else {
            return Start { first: first + back, state: data.q[first + back], sqrt_cov: diagonal(sd) };
        };
        let step = codegen::numerics::cholesky_substitute(&l, &g);
        for i in 0..6 {
            state[i] -= step[i];
        }
        normal = Some(l);
    }
    // With `J' W J = L L'`, `S = L^-T` has `S S' = (J' W J)^-1`; its columns
    // solve `L' s_j = e_j`.
    let l = normal.expect("two steps ran");
    let mut sqrt_cov = [[0.0; 6]; 6];
    for (j, col) in sqrt_cov.iter_mut().enumerate() {
        for i in (0..6).rev() {
            let e = if i == j { 1.0 } else { 0.0 };
            col[i] = (e - (i + 1..6).map(|k| l[k][i] * col[k]).sum::<f64>()) / l[i][i];
        }
    }
    Start { first, state, sqrt_cov }
}

/// The final position error of `model` over the window of `steps` intervals
/// from sample `start`, and its spread under measurement noise `sd`: the end
/// position's noise and the start state's, carried through the model by sigma
/// points along the square root of the start estimate's covariance. The start
/// is estimated from the `back` samples before it ([`START_ARC_SECONDS`]),
/// as an observer running the model would have it.
fn window_error(
    model: &VesselModel,
    thrust: &[Vec<f64>],
    data: &Data,
    start: usize,
    steps: usize,
    back: usize,
    sd: &[f64; 6],
) -> (f64, f64) {
    let from = estimate_start(model, thrust, data, start - back, back, sd);
    let n = start + steps - from.first;
    let run = |q0: [f64; 6]| run_from(model, &thrust[from.first..from.first + n], data.dt, q0);
    let end = &data.q[start + steps];
    let q = run(from.state);
    let error = (q[0] - end[0]).hypot(q[1] - end[1]);
    let mut var = sd[0] * sd[0] + sd[1] * sd[1];
    for col in &from.sqrt_cov {
        let (mut plus, mut minus) = (from.state, from.state);
        for i in 0..6 {
            plus[i] += col[i];
            minus[i] -= col[i];
        }
        let (p, m) = (run(plus), run(minus));
        var += 0.25 * ((p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2));
    }
    (error, var.sqrt())
}

/// The normal quantile of [`Conditioned::exceeds_floor`]'s test: 3.09, a
/// false alarm on one recording in a thousand.
pub const PREDICTION_MISMATCH_Z: f64 = 3.09;

impl Conditioned {
    /// Whether the first model predicts worse than measurement noise allows:
    /// its weighted error over the floor, squared, above what chance gives a
    /// model whose only error is that noise, at [`PREDICTION_MISMATCH_Z`].
    ///
    /// For such a model each window's `e^2 / s^2` has mean 1 (at most 1 with
    /// the pair's shared weights, which are never above the first model's own),
    /// so `(before / floor)^2` is a mean of squared standard normals. Windows
    /// that share measurements share noise; they are counted as one per
    /// horizon (`windows * RESTART_SECONDS / horizon`, 22 on 113 windows of
    /// 5 s), fewer than the arcs and ends actually shared (one per 2 s), which
    /// leaves room for the floor's own approximation (sigma points through a
    /// model linear over the noise). The threshold is the chi-square quantile
    /// over that count (Wilson-Hilferty): 2.2, a weighted error 1.48 times the
    /// floor, on 22. It assumes white measurement noise: correlated noise
    /// (a GNSS receiver's smoothing) raises the ratio for any model.
    pub fn exceeds_floor(&self) -> bool {
        let n = (self.windows as f64 * RESTART_SECONDS / self.horizon).max(1.0);
        let k = 2.0 / (9.0 * n);
        let quantile = (1.0 - k + PREDICTION_MISMATCH_Z * k.sqrt()).powi(3);
        self.floor > 0.0 && (self.before / self.floor).powi(2) > quantile
    }

    /// Whether the weights are still the recording's: the pair's amount to at
    /// least half the windows the first model's own do. Otherwise the second
    /// model's sensitivity, not the recording, sets them (a model very
    /// sensitive in the windows it gets wrong would weigh its own errors down).
    pub fn weights_hold(&self) -> bool {
        self.effective_windows >= 0.5 * self.effective_windows_given
    }
}

/// [`Conditioned`] of `before` and `after` on `data` over `horizon` seconds,
/// with the measurement noise [`measurement_noise`] estimates from `data`.
pub fn conditioned_open_loop(before: &VesselModel, after: &VesselModel, data: &Data, horizon: f64) -> Conditioned {
    let sd = measurement_noise(data);
    let steps = (horizon / data.dt).round() as usize;
    let every = ((RESTART_SECONDS / data.dt).round() as usize).max(1);
    let back = (START_ARC_SECONDS / data.dt).round() as usize;
    let (tb, ta) = (before.actuators.delivered(&data.f, data.dt), after.actuators.delivered(&data.f, data.dt));
    let (mut eb, mut ea, mut w, mut w0) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut start = back;
    // The same model twice (nothing was patched): each window is replayed once.
    let same = std::ptr::eq(before, after);
    while start + steps < data.q.len() {
        let (e0, s0) = window_error(before, &tb, data, start, steps, back, &sd);
        let (e1, s1) = if same { (e0, s0) } else { window_error(after, &ta, data, start, steps, back, &sd) };
        eb.push(e0);
        ea.push(e1);
        w.push(1.0 / s0.max(s1).max(f64::MIN_POSITIVE).powi(2));
        w0.push(1.0 / s0.max(f64::MIN_POSITIVE).powi(2));
        start += every;
    }
    let sum: f64 = w.iter().sum();
    let effective = |w: &[f64]| w.iter().sum::<f64>().powi(2) / w.iter().map(|w| w * w).sum::<f64>();
    let mean = |e: &[f64]| (e.iter().zip(&w).map(|(e, w)| w * e * e).sum::<f64>() / sum).sqrt();
    Conditioned {
        horizon,
        windows: w.len(),
        effective_windows: effective(&w),
        effective_windows_given: effective(&w0),
        before: mean(&eb),
        after: mean(&ea),
        floor: (w.len() as f64 / sum).sqrt(),
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// The sweep's `thruster_efficiency/step` seed 5 held-out recording, made
    /// here with the efficiency constant (the step is long past): quiet water,
    /// the paper's noise, campaign seed 1005. At 34-36 s of it the vessel turns
    /// at 1.1 m/s, where the hull is directionally unstable.
    fn recording(noise: bool) -> (sim::scenario::Scenario, sim::recording::Recording) {
        recording_of(noise, 1005)
    }

    /// [`recording`] with scenario and campaign seed `seed`.
    fn recording_of(noise: bool, seed: u64) -> (sim::scenario::Scenario, sim::recording::Recording) {
        let mut s = sim::scenario::Scenario::paper();
        s.waves.enabled = false;
        s.wind.enabled = false;
        s.current.enabled = false;
        s.noise.enabled = noise;
        s.simulation.seed = seed;
        s.vessel.actuators.efficiency = [1.0, 1.0, 1.0, 0.4496].into();
        let c = sim::campaign::Campaign { seed, excitation: 60.0, tracking: 60.0, ..Default::default() };
        let r = sim::campaign::record(&s, &c);
        (s, r)
    }

    fn model(efficiency: f64) -> VesselModel {
        let mut m = VesselModel::parse(include_str!("../tests/fixtures/sim_hull.toml"), "m.toml").unwrap();
        m.actuators.efficiency = vec![1.0, 1.0, 1.0, efficiency];
        m
    }

    /// The noise estimate finds the simulator's s.d. (1 cm, 5 mrad, 1 cm/s, 5 mrad/s).
    #[test]
    fn measurement_noise_is_the_simulators() {
        let (s, r) = recording(true);
        let data = Data::new(&r, "h.csv", "held-out").unwrap();
        let truth = s.noise.standard_deviations();
        let est = measurement_noise(&data);
        for i in 0..6 {
            assert!(est[i] > 0.8 * truth[i] && est[i] < 1.4 * truth[i], "{i}: {} for {}", est[i], truth[i]);
        }
    }

    /// Against the simulator: the truth's own model (the simulator's hull with
    /// its efficiency) misses the 5 s endpoints by 0.27 m RMS on this
    /// recording, a wrong efficiency (0.7) by less, because two windows of a
    /// directionally unstable turn end metres off for any model: the
    /// simulator itself, started from the measured states, misses them by 2 m.
    /// Weighted by the spread start-state noise gives each window, the true
    /// model scores its noise floor and the wrong one three times that.
    #[test]
    fn conditioned_open_loop_scores_the_true_model_at_its_floor() {
        let (s, r) = recording(true);
        let data = Data::new(&r, "h.csv", "held-out").unwrap();
        let (given, exact, wrong) = (model(1.0), model(0.4496), model(0.7));
        let plain = |m: &VesselModel| open_loop(m, &data, 5.0).position_rmse;
        assert!(plain(&exact) > 0.2 && plain(&wrong) < plain(&exact), "{} {}", plain(&exact), plain(&wrong));
        // The simulator itself from the measured start of the window at 35 s.
        let (_, clean) = recording(false);
        let mut world = sim::scenario::Simulator::new(&s, [0.0; 6]);
        for k in 0..350 {
            world.step(&clean.samples[k].f);
        }
        assert_eq!(world.state(), clean.samples[350].q, "the noise-free recording is the true path");
        let from = |q0: [f64; 6]| {
            let mut w = world.clone();
            w.vessel.q = q0;
            for k in 350..400 {
                w.step(&r.samples[k].f);
            }
            w.state()
        };
        let end = from(data.q[350]);
        let miss = (end[0] - r.samples[400].q[0]).hypot(end[1] - r.samples[400].q[1]);
        assert!(miss > 1.0, "the truth from the measured start misses by {miss} m");
        // The model's spread at that window against the simulator's over start-noise draws.
        let sd = measurement_noise(&data);
        let thrust = exact.actuators.delivered(&data.f, data.dt);
        let (_, spread) = window_error(&exact, &thrust, &data, 350, 50, 0, &sd);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let n = &s.noise;
        let true_sd = n.standard_deviations();
        let truth_end = clean.samples[400].q;
        let ms = (0..200)
            .map(|_| {
                let q0: [f64; 6] = std::array::from_fn(|i| {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    clean.samples[350].q[i] + true_sd[i] * z
                });
                let e = from(q0);
                (e[0] - truth_end[0]).powi(2) + (e[1] - truth_end[1]).powi(2)
            })
            .sum::<f64>()
            / 200.0;
        let mc = (ms + 2.0 * n.position * n.position).sqrt();
        assert!(spread > 0.5 * mc && spread < 2.0 * mc, "spread {spread} m, the simulator's {mc} m");
        let c = conditioned_open_loop(&given, &exact, &data, 5.0);
        assert!(c.after < 1.2 * c.floor, "{c:?}");
        assert!(c.after < 0.25 * c.before, "{c:?}");
        assert!(c.effective_windows > 0.7 * c.windows as f64, "{c:?}");
        assert!(c.effective_windows <= c.effective_windows_given * 1.2 && c.weights_hold(), "{c:?}");
        let w = conditioned_open_loop(&given, &wrong, &data, 5.0);
        assert!(w.after > 2.0 * w.floor, "{w:?}");
    }

    /// The prediction test against the simulator: on recordings of seeds drawn
    /// at random, the true model's weighted 5 s error over its floor, squared,
    /// averages about 1 (a mean of squared standard normals) and never reaches
    /// the test's threshold; a model 30 % off in one thruster's efficiency
    /// (0.6 for 0.45) exceeds it on every one.
    #[test]
    fn the_true_model_predicts_within_its_floor() {
        use rand::Rng;
        let mut rng = rand::rngs::StdRng::seed_from_u64(31);
        let (exact, wrong) = (model(0.4496), model(0.6));
        let ratios: Vec<f64> = (0..8)
            .map(|_| {
                let seed = rng.random_range(2000..1_000_000u64);
                let (_, r) = recording_of(true, seed);
                let data = Data::new(&r, "h.csv", "held-out").unwrap();
                let c = conditioned_open_loop(&exact, &exact, &data, 5.0);
                let w = conditioned_open_loop(&wrong, &wrong, &data, 5.0);
                eprintln!(
                    "seed {seed}: true model {:.4} m, floor {:.4} m; wrong one {:.4} m, floor {:.4} m",
                    c.before, c.floor, w.before, w.floor
                );
                assert!(!c.exceeds_floor(), "seed {seed}: {c:?}");
                assert!(w.exceeds_floor(), "seed {seed}: {w:?}");
                (c.before / c.floor).powi(2)
            })
            .collect();
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        assert!(mean > 0.7 && mean < 1.3, "mean squared ratio {mean}: {ratios:?}");
    }

    /// The start estimated from the 2 s before a window, against noise drawn
    /// here at the simulator's levels on the noise-free recording, at windows
    /// drawn at random: nearly unbiased, with the covariance the fit reports
    /// (per state), a velocity noise well under a sample's, and the true
    /// model's 5 s endpoint error spread as its sigma points say.
    #[test]
    fn the_estimated_start_has_the_covariance_it_reports() {
        use rand::Rng;
        let (s, clean) = recording(false);
        let exact = model(0.4496);
        let sd = s.noise.standard_deviations();
        let (back, steps, draws) = (20, 50, 200);
        let mut rng = rand::rngs::StdRng::seed_from_u64(23);
        let starts: Vec<usize> = (0..4).map(|_| rng.random_range(back..clean.samples.len() - steps - 1)).collect();
        let noisy: Vec<Data> = (0..draws)
            .map(|_| {
                let mut r = clean.clone();
                for sample in &mut r.samples {
                    for i in 0..6 {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        sample.q[i] += sd[i] * z;
                    }
                }
                Data::new(&r, "n.csv", "held-out").unwrap()
            })
            .collect();
        let thrust = exact.actuators.delivered(&noisy[0].f, noisy[0].dt);
        for &start in &starts {
            let first = start - back;
            let truth = clean.samples[first].q;
            let fits: Vec<Start> = noisy.iter().map(|d| estimate_start(&exact, &thrust, d, first, back, &sd)).collect();
            let cov = |f: &Start, i: usize| f.sqrt_cov.iter().map(|c| c[i] * c[i]).sum::<f64>();
            for i in 0..6 {
                let reported = fits.iter().map(|f| cov(f, i)).sum::<f64>() / draws as f64;
                let errors: Vec<f64> = fits
                    .iter()
                    .map(|f| if i == 2 { sim::metrics::wrap(f.state[i] - truth[i]) } else { f.state[i] - truth[i] })
                    .collect();
                let mean = errors.iter().sum::<f64>() / draws as f64;
                let var = errors.iter().map(|e| e * e).sum::<f64>() / draws as f64;
                assert!(
                    mean.abs() < 0.3 * reported.sqrt(),
                    "start {start} state {i}: bias {mean}, s.d. {}",
                    reported.sqrt()
                );
                assert!(var > 0.7 * reported && var < 1.4 * reported, "start {start} state {i}: {var} for {reported}");
                if i == 3 || i == 4 {
                    assert!(
                        reported.sqrt() < 0.5 * sd[i],
                        "start {start} state {i}: s.d. {} of a sample's {}",
                        reported.sqrt(),
                        sd[i]
                    );
                }
                eprintln!(
                    "start {start} state {i}: s.d. {:.5} ({:.2} of a sample's), bias {mean:.2e}",
                    reported.sqrt(),
                    reported.sqrt() / sd[i]
                );
            }
            let (mut square, mut spread, mut raw) = (0.0, 0.0, 0.0);
            for d in &noisy {
                let (e, s) = window_error(&exact, &thrust, d, start, steps, back, &sd);
                square += e * e;
                spread += s * s;
                raw += window_error(&exact, &thrust, d, start, steps, 0, &sd).1.powi(2);
            }
            let (rms, predicted, raw) =
                ((square / draws as f64).sqrt(), (spread / draws as f64).sqrt(), (raw / draws as f64).sqrt());
            eprintln!("start {start}: endpoint RMS {rms:.4} m, sigma points {predicted:.4} m, from the measured start {raw:.4} m");
            assert!(
                rms > 0.8 * predicted && rms < 1.25 * predicted,
                "start {start}: endpoint RMS {rms} m, sigma points {predicted} m"
            );
            assert!(predicted < raw, "start {start}: {predicted} m from the estimate, {raw} m from the measured start");
        }
    }
}
