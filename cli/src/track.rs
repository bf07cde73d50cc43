//! `asv track`: the closed loop of section V-C, the MPC of a spec against the
//! simulator of a scenario, following the paper's sinusoid. The loop is
//! `closed_loop::run`; this writes what it produced (recording, plots, JSON,
//! instance dumps).

use closed_loop::{Controller, RunOptions};
use plots::{write_tracking_plots, TrackingPlot};
use serde::Serialize;
use sim::metrics::TrackingMetrics;
use sim::scenario::Scenario;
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
    /// 99th percentile of the controller time per step, microseconds.
    pub step_time_p99_us: f64,
    /// Largest controller time per step, microseconds.
    pub step_time_max_us: f64,
    /// Steps whose controller time exceeded the control period.
    pub deadline_misses: u64,
    /// Whether the loop was paced at the wall clock (`--realtime`).
    pub realtime: bool,
    /// What online learning did (`--controller online`).
    pub online: Option<closed_loop::online::OnlineReport>,
    /// The reference inputs: `"model"` (the controller's full model) or `"table-i"`.
    pub feedforward: &'static str,
    /// The runtime parameters the controller's model ran with, by name.
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// Control periods the controller planned ahead of the measurement
    /// (delay and lag compensation; 0 without).
    pub reference_lead: usize,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Which control steps to write as `asv solve` instances.
#[derive(Clone, Debug, Default)]
pub struct Dump {
    /// Folder for `step_<k>.json` (none: no dumps).
    pub dir: Option<PathBuf>,
    /// Every step, not only those whose QP failed.
    pub all: bool,
    /// The residual weights file the controller runs with, recorded in each instance.
    pub weights: Option<PathBuf>,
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
    switch_at: Option<f64>,
    realtime: bool,
    feedforward: closed_loop::Feedforward,
) -> Result<TrackReport, String> {
    if let Some(d) = &dump.dir {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    // closed_loop::run checks this too; checked here first so that the message names the spec file.
    if spec.nu() != 4 {
        return Err(format!("{spec_path}: asv track drives the paper's four thrusters; this spec has {}", spec.nu()));
    }
    // Each instance dump records the parameters by name, so that it is self-contained.
    let mut write_dump = |step: usize, measured: &[f64; 6], x_ref: &[f64], u_ref: &[f64], c: &dyn Controller| {
        let Some(dir) = &dump.dir else { return Ok(()) };
        if !(dump.all || c.last_failed()) {
            return Ok(());
        }
        let guess = c.last_guess();
        let mut inst = crate::solve::instance(
            measured,
            x_ref,
            u_ref,
            guess.as_ref().map(|(x, u)| (x.as_slice(), u.as_slice())),
            4,
        );
        if let (Some(h), Some(r)) = (c.history(), &spec.residual) {
            inst.history = Some(h.chunks(r.features.len()).map(|c| c.to_vec()).collect());
            // Absolute, so the instance replays from wherever it is moved.
            inst.weights =
                dump.weights.as_ref().map(|w| std::path::absolute(w).unwrap_or(w.clone()).display().to_string());
        }
        for p in &spec.parameters {
            inst.parameters.insert(p.name.clone(), p.default);
        }
        let text = serde_json::to_string_pretty(&inst).map_err(|e| e.to_string())?;
        let file = dir.join(format!("step_{step:05}.json"));
        std::fs::write(&file, text + "\n").map_err(|e| format!("{}: {e}", file.display()))
    };
    let options = RunOptions { progress, label: "asv track", on_step: Some(&mut write_dump), realtime, feedforward };
    // What the model runs with: the spec's defaults unless the controller says otherwise.
    let parameters =
        spec.parameters.iter().map(|p| (p.name.clone(), controller.parameter(&p.name).unwrap_or(p.default))).collect();
    let reference_lead = controller.reference_lead();
    let run = closed_loop::run(spec, scenario, controller, options)?;
    let online = controller.finish_learning();
    let duration = scenario.simulation.duration;
    let (t_log, q_true, q_ref_log, f_log) = (&run.t, &run.states, &run.reference, &run.commands);

    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut files = Vec::new();
    let csv = out.join("track.csv");
    run.recording.save(&csv).map_err(|e| e.to_string())?;
    files.push(csv);
    let col = |i: usize| q_true.iter().map(|q| q[i]).collect::<Vec<f64>>();
    let colr = |i: usize| q_ref_log.iter().map(|q| q[i]).collect::<Vec<f64>>();
    let dist: Vec<f64> =
        q_true.iter().zip(q_ref_log).map(|(q, r)| ((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2)).sqrt()).collect();
    let head: Vec<f64> = q_true.iter().zip(q_ref_log).map(|(q, r)| sim::metrics::wrap(q[2] - r[2])).collect();
    let forces: Vec<Vec<f64>> = (0..4).map(|k| f_log.iter().map(|f| f[k]).collect()).collect();
    let (x, y, xr, yr) = (col(0), col(1), colr(0), colr(1));
    let title = format!("{} on {}", controller.name(), scenario_name);
    let plot = TrackingPlot {
        title: &title,
        t: t_log,
        x: &x,
        y: &y,
        x_ref: &xr,
        y_ref: &yr,
        distance_error: &dist,
        heading_error: &head,
        forces: [&forces[0], &forces[1], &forces[2], &forces[3]],
        force_bound: spec.input_upper.iter().cloned().fold(0.0, f64::max),
        convergence_time: scenario.simulation.convergence_time,
        switch_time: switch_at,
    };
    files.extend(write_tracking_plots(out, "track", &plot).map_err(|e| e.to_string())?);
    let report = TrackReport {
        spec: spec_path.to_string(),
        scenario: scenario_name.to_string(),
        solver: controller.name(),
        duration,
        metrics: run.metrics,
        fallbacks: run.fallbacks,
        step_time_median_us: run.step_time_median_us,
        step_time_p99_us: run.step_time_p99_us,
        step_time_max_us: run.step_time_max_us,
        deadline_misses: run.deadline_misses,
        realtime,
        online,
        feedforward: match feedforward {
            closed_loop::Feedforward::Model => "model",
            closed_loop::Feedforward::TableI => "table-i",
        },
        parameters,
        reference_lead,
        files,
    };
    if let Some(json) = json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(json, text + "\n").map_err(|e| format!("{}: {e}", json.display()))?;
    }
    Ok(report)
}
