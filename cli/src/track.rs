//! `asv track`: the closed loop of section V-C, the MPC of a spec against the
//! simulator of a scenario, following the paper's sinusoid.

use crate::controller::Controller;
use crate::plots::{write_tracking_plots, TrackingPlot};
use serde::Serialize;
use sim::metrics::{tracking, TrackingMetrics};
use sim::recording::{Recording, Sample};
use sim::reference::Sinusoid;
use sim::scenario::{Scenario, Simulator};
use std::path::{Path, PathBuf};

/// What a run produced.
#[derive(Serialize)]
pub struct TrackReport {
    /// The spec file.
    pub spec: String,
    /// The scenario (file, or "paper" for the built-in default).
    pub scenario: String,
    /// Which solver ran.
    pub solver: String,
    /// Simulated seconds.
    pub duration: f64,
    /// The metrics.
    pub metrics: TrackingMetrics,
    /// Steps whose QP failed and fell back to the previous plan.
    pub fallbacks: u64,
    /// Median and largest controller time per step, microseconds.
    pub step_time_median_us: f64,
    /// Largest controller time per step, microseconds.
    pub step_time_max_us: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// The feedforward thrust of the controller's own model for the reference at
/// `t`: inverse dynamics of eq. 5 through the pseudo-inverse of B. With it the
/// reference is an equilibrium of the controller model, so tracking errors
/// measure the model mismatch and the disturbances, not the cost trade-off.
pub fn feedforward(spec: &codegen::Spec, path: &Sinusoid, t: f64) -> Vec<f64> {
    let f = path.feedforward(t, &spec.mass, &spec.damping, &spec.damping_quadratic, &spec.thrust_matrix);
    f.iter().enumerate().map(|(c, v)| v.clamp(spec.input_lower[c], spec.input_upper[c])).collect()
}

/// Which control steps to write as `asv solve` instances.
#[derive(Clone, Debug, Default)]
pub struct Dump {
    /// Folder for `step_<k>.json` (none: no dumps).
    pub dir: Option<PathBuf>,
    /// Every step, not only those whose QP failed.
    pub all: bool,
}

/// Runs the experiment and writes the recording, plots and (optionally) JSON.
#[allow(clippy::too_many_arguments)]
pub fn run(
    spec_path: &str,
    spec: &codegen::Spec,
    scenario_name: &str,
    scenario: &Scenario,
    controller: &mut dyn Controller,
    out: &Path,
    json: Option<&Path>,
    progress: bool,
    dump: &Dump,
) -> Result<TrackReport, String> {
    if let Some(d) = &dump.dir {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    if spec.nu() != 4 {
        return Err(format!("{spec_path}: asv track drives the paper's four thrusters; this spec has {}", spec.nu()));
    }
    if (spec.dt - scenario.simulation.dt).abs() > 1e-12 {
        return Err(format!(
            "the spec's dt ({} s) and the scenario's simulation.dt ({} s) differ; the controller runs once per simulation period",
            spec.dt, scenario.simulation.dt
        ));
    }
    let (n, dt) = (spec.horizon, spec.dt);
    let duration = scenario.simulation.duration;
    let steps = (duration / dt).round() as usize;
    let path = Sinusoid::new(scenario.reference.clone(), duration + (n + 2) as f64 * dt);
    let q0 = Simulator::start(scenario, path.state(0.0));
    let mut world = Simulator::new(scenario, q0);
    controller.initialize(&q0)?;
    let bar = if progress {
        let b = indicatif::ProgressBar::new(steps as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} steps, {elapsed} (eta {eta})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b.set_message("asv track");
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let (mut t_log, mut q_true, mut q_ref_log, mut f_log) = (vec![], vec![], vec![], vec![]);
    let mut samples = Vec::with_capacity(steps);
    let mut times = Vec::with_capacity(steps);
    let mut x_ref = vec![0.0; (n + 1) * 6];
    let mut u_ref = vec![0.0; n * 4];
    for step in 0..steps {
        let t = step as f64 * dt;
        for k in 0..=n {
            x_ref[k * 6..(k + 1) * 6].copy_from_slice(&path.state(t + k as f64 * dt));
        }
        for k in 0..n {
            u_ref[k * 4..(k + 1) * 4].copy_from_slice(&feedforward(spec, &path, t + k as f64 * dt));
        }
        let measured = world.measure();
        let start = std::time::Instant::now();
        let f = controller.step(&x_ref, &u_ref, &measured)?;
        times.push(start.elapsed().as_secs_f64() * 1e6);
        if let Some(dir) = &dump.dir {
            if dump.all || controller.last_failed() {
                let guess = controller.last_guess();
                let mut inst = crate::solve::instance(
                    &measured,
                    &x_ref,
                    &u_ref,
                    guess.as_ref().map(|(x, u)| (x.as_slice(), u.as_slice())),
                    4,
                );
                // Record the parameters by name, so the instance is self-contained.
                for p in &spec.parameters {
                    inst.parameters.insert(p.name.clone(), p.default);
                }
                let text = serde_json::to_string_pretty(&inst).map_err(|e| e.to_string())?;
                let file = dir.join(format!("step_{step:05}.json"));
                std::fs::write(&file, text + "\n").map_err(|e| format!("{}: {e}", file.display()))?;
            }
        }
        let cmd = [f[0], f[1], f[2], f[3]];
        samples.push(Sample { t, q: measured, f: cmd });
        t_log.push(t);
        q_true.push(world.state());
        q_ref_log.push(path.state(t));
        f_log.push(cmd);
        world.step(&cmd);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let metrics = tracking(&t_log, &q_true, &q_ref_log, &f_log, scenario.simulation.convergence_time);

    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut files = Vec::new();
    let csv = out.join("track.csv");
    let recording = Recording::new(samples).map_err(|e| e.to_string())?;
    recording.save(&csv).map_err(|e| e.to_string())?;
    files.push(csv);
    let col = |i: usize| q_true.iter().map(|q| q[i]).collect::<Vec<f64>>();
    let colr = |i: usize| q_ref_log.iter().map(|q| q[i]).collect::<Vec<f64>>();
    let dist: Vec<f64> =
        q_true.iter().zip(&q_ref_log).map(|(q, r)| ((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2)).sqrt()).collect();
    let head: Vec<f64> = q_true.iter().zip(&q_ref_log).map(|(q, r)| sim::metrics::wrap(q[2] - r[2])).collect();
    let forces: Vec<Vec<f64>> = (0..4).map(|k| f_log.iter().map(|f| f[k]).collect()).collect();
    let (x, y, xr, yr) = (col(0), col(1), colr(0), colr(1));
    let title = format!("{} on {}", controller.name(), scenario_name);
    let plot = TrackingPlot {
        title: &title,
        t: &t_log,
        x: &x,
        y: &y,
        x_ref: &xr,
        y_ref: &yr,
        distance_error: &dist,
        heading_error: &head,
        forces: [&forces[0], &forces[1], &forces[2], &forces[3]],
        force_bound: spec.input_upper.iter().cloned().fold(0.0, f64::max),
        convergence_time: scenario.simulation.convergence_time,
    };
    files.extend(write_tracking_plots(out, "track", &plot).map_err(|e| e.to_string())?);
    times.sort_by(f64::total_cmp);
    let report = TrackReport {
        spec: spec_path.to_string(),
        scenario: scenario_name.to_string(),
        solver: controller.name(),
        duration,
        metrics,
        fallbacks: controller.fallbacks(),
        step_time_median_us: times.get(times.len() / 2).copied().unwrap_or(0.0),
        step_time_max_us: times.last().copied().unwrap_or(0.0),
        files,
    };
    if let Some(json) = json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(json, text + "\n").map_err(|e| format!("{}: {e}", json.display()))?;
    }
    Ok(report)
}
