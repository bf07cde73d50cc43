//! `asv diagnose`: where a recording and a model differ, which physics the
//! model left out, the patched model, and the fit before and after, as a
//! Markdown report with plots, JSON, and the patched `asv.toml`.
//!
//! Everything is computed and validated before anything is written, and the
//! output folder is assembled next to its destination and renamed into place,
//! so a failed run leaves `--out` as it was.

use diagnose::data::Data;
use diagnose::locate::AXES;
use diagnose::model::VesselModel;
use diagnose::Analysis;
use plots::{write_line_plot, write_log_plot, write_scatter_plot};
use sim::recording::Recording;
use std::path::{Path, PathBuf};

use crate::failure::Failure;

fn user(message: String) -> Failure {
    Failure::Usage(message)
}

fn run_error(message: String) -> Failure {
    Failure::Run(message)
}

/// What `asv diagnose` was asked to do.
pub struct Request<'a> {
    /// The model.
    pub model: &'a Path,
    /// The training recording.
    pub recording: &'a Path,
    /// The held-out recording.
    pub heldout: Option<&'a Path>,
    /// Output folder.
    pub out: &'a Path,
    /// Extra JSON copy.
    pub json: Option<&'a Path>,
    /// Show progress.
    pub progress: bool,
}

fn load(path: &Path, role: &'static str) -> Result<Data, Failure> {
    let rec = Recording::load(path).map_err(|e| user(e.to_string()))?;
    Data::new(&rec, &path.display().to_string(), role).map_err(|e| user(e.to_string()))
}

/// Runs the diagnosis and writes its outputs; returns the analysis and the files written.
pub fn run(req: &Request) -> Result<(Analysis, Vec<PathBuf>), Failure> {
    let model = VesselModel::load(req.model).map_err(|e| match e {
        diagnose::model::ModelError::Spec(rendered) => Failure::Spec(rendered),
        other => user(other.to_string()),
    })?;
    let train = load(req.recording, "training")?;
    // One command column per thruster of the model, whatever K is.
    train.check_thrusters(&req.recording.display().to_string(), &model).map_err(|e| user(e.to_string()))?;
    let heldout = match req.heldout {
        Some(p) => {
            let d = load(p, "held-out")?;
            d.check_thrusters(&p.display().to_string(), &model).map_err(|e| user(e.to_string()))?;
            Some((d, p.display().to_string()))
        }
        None => None,
    };
    let bar = if req.progress {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} asv diagnose [{elapsed}] {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        b.enable_steady_tick(std::time::Duration::from_millis(120));
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let progress = |m: &str| bar.set_message(m.to_string());
    let train_name = req.recording.display().to_string();
    let mut analysis =
        diagnose::diagnose(&model, &train, &train_name, heldout.as_ref().map(|(d, f)| (d, f.as_str())), &progress)
            .map_err(|e| run_error(e.to_string()))?;
    bar.set_message("writing the report");
    let written = write_outputs(&mut analysis, req).map_err(run_error)?;
    bar.finish_and_clear();
    Ok((analysis, written))
}

/// The patched model's file name: `asv.toml` becomes `asv.diagnosed.toml`.
fn patched_name(model: &Path) -> String {
    let stem = model.file_stem().map_or("model".into(), |s| s.to_string_lossy().into_owned());
    format!("{stem}.diagnosed.toml")
}

fn write_outputs(a: &mut Analysis, req: &Request) -> Result<Vec<PathBuf>, String> {
    let out = req.out;
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
    let name = out.file_name().map_or("diagnose".into(), |n| n.to_string_lossy().into_owned());
    let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging).map_err(|e| format!("{}: {e}", staging.display()))?;
    let result = (|| -> Result<Vec<String>, String> {
        let mut files = Vec::new();
        if let Some(src) = &a.patched_source {
            let file = patched_name(req.model);
            std::fs::write(staging.join(&file), src).map_err(|e| format!("{file}: {e}"))?;
            a.diagnosis.patched_model = Some(out.join(&file).display().to_string());
            files.push(file);
        }
        let plots = write_plots(a, &staging).map_err(|e| e.to_string())?;
        let report = diagnose::report::markdown(a, &plots);
        std::fs::write(staging.join("report.md"), report).map_err(|e| format!("report.md: {e}"))?;
        files.push("report.md".into());
        let json = serde_json::to_string_pretty(&a.diagnosis).map_err(|e| e.to_string())? + "\n";
        std::fs::write(staging.join("diagnosis.json"), &json).map_err(|e| format!("diagnosis.json: {e}"))?;
        files.push("diagnosis.json".into());
        files.extend(plots);
        Ok(files)
    })();
    let files = match result {
        Ok(f) => f,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    // Swap the finished folder into place.
    if out.exists() {
        let old = parent.join(format!(".{name}.old-{}", std::process::id()));
        std::fs::rename(out, &old).map_err(|e| format!("{}: {e}", out.display()))?;
        if let Err(e) = std::fs::rename(&staging, out) {
            let _ = std::fs::rename(&old, out);
            return Err(format!("{}: {e}", out.display()));
        }
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(&staging, out).map_err(|e| format!("{}: {e}", out.display()))?;
    }
    let mut written: Vec<PathBuf> = files.iter().map(|f| out.join(f)).collect();
    if let Some(j) = req.json {
        let json = serde_json::to_string_pretty(&a.diagnosis).map_err(|e| e.to_string())? + "\n";
        std::fs::write(j, json).map_err(|e| format!("{}: {e}", j.display()))?;
        written.push(j.to_path_buf());
    }
    Ok(written)
}

/// The figures; returns file names relative to `dir`.
fn write_plots(a: &Analysis, dir: &Path) -> Result<Vec<String>, plots::PlotError> {
    let s = &a.series;
    let units = ["m/s^2", "m/s^2", "rad/s^2"];
    let mut files = Vec::new();
    let rel = |paths: Vec<PathBuf>| -> Vec<String> {
        paths.iter().filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect()
    };
    let n = s.t.len().min(s.before.len()).min(s.after.len());
    for (i, axis) in AXES.iter().enumerate() {
        let before: Vec<f64> = s.before[..n].iter().map(|v| v[i]).collect();
        let after: Vec<f64> = s.after[..n].iter().map(|v| v[i]).collect();
        let paths = write_line_plot(
            &dir.join(format!("residual_{axis}")),
            &format!("{axis}: residual acceleration, model as given and patched"),
            "time (s)",
            &format!("measured - predicted ({})", units[i]),
            &[("model as given", &s.t[..n], &before), ("patched model", &s.t[..n], &after)],
        )?;
        files.extend(rel(paths));
    }
    for r in &a.diagnosis.location.regimes {
        let Some(i) = AXES.iter().position(|x| *x == r.axis) else { continue };
        let Some((_, x)) = s.regimes.iter().find(|(name, _)| *name == r.variable) else { continue };
        let m = n.min(x.len());
        let before: Vec<f64> = s.before[..m].iter().map(|v| v[i]).collect();
        let after: Vec<f64> = s.after[..m].iter().map(|v| v[i]).collect();
        let bx: Vec<f64> = r.bins.iter().map(|b| b.0).collect();
        let by: Vec<f64> = r.bins.iter().map(|b| b.1).collect();
        let safe: String = r.variable.chars().filter(|c| c.is_ascii_alphanumeric()).collect();
        let paths = write_scatter_plot(
            &dir.join(format!("regime_{}_{safe}", r.axis)),
            &format!("{}: residual against {}", r.axis, r.variable),
            &r.variable,
            &format!("residual ({})", units[i]),
            &[("model as given", &x[..m], &before), ("patched model", &x[..m], &after)],
            &[("quintile means, model as given", &bx, &by)],
        )?;
        files.extend(rel(paths));
    }
    let sb = &s.spectrum_before;
    let sa = &s.spectrum_after;
    let k = sb.omega.len().min(sa.omega.len());
    let paths = write_log_plot(
        &dir.join("spectrum"),
        "Residual force spectrum (a peak means an oscillatory cause)",
        "frequency (rad/s)",
        "PSD (N^2/Hz, N^2 m^2/Hz)",
        &[
            ("surge, as given", &sb.omega[..k], &sb.psd[0][..k]),
            ("sway, as given", &sb.omega[..k], &sb.psd[1][..k]),
            ("yaw, as given", &sb.omega[..k], &sb.psd[2][..k]),
            ("surge, patched", &sa.omega[..k], &sa.psd[0][..k]),
            ("sway, patched", &sa.omega[..k], &sa.psd[1][..k]),
            ("yaw, patched", &sa.omega[..k], &sa.psd[2][..k]),
        ],
    )?;
    files.extend(rel(paths));
    Ok(files)
}

/// The terminal summary.
pub fn summary(a: &Analysis, written: &[PathBuf]) -> String {
    let d = &a.diagnosis;
    let mut s = String::new();
    if !d.mismatch {
        s.push_str("asv diagnose: no significant mismatch\n");
    } else if d.findings.is_empty() {
        s.push_str("asv diagnose: mismatch, not explained by the library\n");
        if d.prediction_mismatch && !d.location.axes.iter().any(|a| a.significant) {
            s.push_str("  the one-step residual is at the noise on every axis, but the 5 s predictions miss by more than the noise allows\n");
        }
    } else {
        s.push_str(&format!("asv diagnose: {} finding(s)\n", d.findings.len()));
    }
    for f in &d.findings {
        s.push_str(&format!(
            "  {}{} [{}], confidence {:.2}\n    {}\n",
            f.effect,
            f.form.map_or(String::new(), |form| format!(" ({form})")),
            f.axes.join(", "),
            f.confidence,
            f.explanation
        ));
    }
    for c in &d.compensation {
        s.push_str(&format!("  dropped as compensation: {} ({})\n", c.effect, c.reason));
    }
    let (b, af) = (&d.fit.before, &d.fit.after);
    s.push_str(&format!("  fit on the {} recording, before -> after:\n", d.fit.evaluated_on));
    let (x, y) = (b.one_step_rmse.to_array(), af.one_step_rmse.to_array());
    s.push_str(&format!(
        "    one-step residual RMS surge {:.4} -> {:.4} m/s^2, sway {:.4} -> {:.4} m/s^2, yaw {:.4} -> {:.4} rad/s^2\n",
        x[0], y[0], x[1], y[1], x[2], y[2]
    ));
    for (o, p) in b.open_loop.iter().zip(&af.open_loop) {
        s.push_str(&format!(
            "    open loop {} s: position {:.3} -> {:.3} m, heading {:.3} -> {:.3} rad\n",
            o.horizon, o.position_rmse, p.position_rmse, o.heading_rmse, p.heading_rmse
        ));
    }
    let c = &d.fit.conditioned;
    s.push_str(&format!(
        "    open loop {} s from the estimated start, windows weighted by predictability: position {:.3} -> {:.3} m ({:.0} of {} windows in effect; start-state noise alone leaves {:.3} m)\n",
        c.horizon, c.before, c.after, c.effective_windows, c.windows, c.floor
    ));
    for w in written {
        s.push_str(&format!("  wrote {}\n", w.display()));
    }
    s
}
