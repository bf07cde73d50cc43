//! The `asv track` figures of one closed-loop run: trajectory, tracking errors and thruster commands.

use std::ops::Range;
use std::path::{Path, PathBuf};

use crate::data::{check_len, time_range, value_range};
use crate::render::render;
use crate::text::{ensure_font, fmt_num};
use crate::PlotError;

mod errors;
mod forces;
mod trajectory;

use errors::ErrorsFigure;
use forces::ForcesFigure;
use trajectory::TrajectoryFigure;

/// Everything `asv track` plots for one closed-loop run. All series are sampled at the times `t`.
pub struct TrackingPlot<'a> {
    /// Figure title prefix (each figure appends what it shows).
    pub title: &'a str,
    /// Time, s.
    pub t: &'a [f64],
    /// Vessel position x (north), m.
    pub x: &'a [f64],
    /// Vessel position y (east), m.
    pub y: &'a [f64],
    /// Reference position x, m.
    pub x_ref: &'a [f64],
    /// Reference position y, m.
    pub y_ref: &'a [f64],
    /// Distance to the reference, m.
    pub distance_error: &'a [f64],
    /// Heading error, rad (plotted in degrees).
    pub heading_error: &'a [f64],
    /// Thruster commands, N: one series per thruster (at least one), plotted as `f1`..`fK` in stacked
    /// panels, coloured in palette order.
    pub forces: &'a [&'a [f64]],
    /// Each thruster's command bounds `[lower, upper]`, N (one pair per series
    /// of `forces`): dashed lines in its panel.
    pub force_bounds: &'a [[f64; 2]],
    /// Initial span excluded from the statistics, s: shaded in the time plots, lighter in the trajectory.
    pub convergence_time: f64,
    /// When the controller switched (e.g. nominal to learned MPC, Fig. 6): a
    /// labelled vertical marker on every time axis.
    pub switch_time: Option<f64>,
}

/// Writes `<stem>_trajectory.{svg,png}`, `<stem>_errors.{svg,png}` (distance and heading error over time,
/// two panels) and `<stem>_forces.{svg,png}` (one stacked panel per thruster, with the bounds) into
/// `dir`, creating it if needed. Returns the paths written. The input is validated before anything is
/// written.
pub fn write_tracking_plots(dir: &Path, stem: &str, data: &TrackingPlot) -> Result<Vec<PathBuf>, PlotError> {
    let run = Run::new(data)?;
    ensure_font()?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir { path: dir.to_path_buf(), source })?;
    let mut written = Vec::with_capacity(6);
    written.extend(render(&dir.join(format!("{stem}_trajectory")), &TrajectoryFigure(&run))?);
    written.extend(render(&dir.join(format!("{stem}_errors")), &ErrorsFigure(&run))?);
    written.extend(render(&dir.join(format!("{stem}_forces")), &ForcesFigure(&run))?);
    Ok(written)
}

/// The switch marker of a tracking plot's time axes, if it has one.
pub(crate) fn switch_marker(d: &TrackingPlot<'_>) -> Vec<(f64, String)> {
    d.switch_time.filter(|t| t.is_finite()).map(|t| (t, format!("switch at {} s", fmt_num(t)))).into_iter().collect()
}

/// A validated [`TrackingPlot`] with the pieces every figure needs.
pub(crate) struct Run<'a> {
    pub(crate) data: &'a TrackingPlot<'a>,
    pub(crate) t_range: Range<f64>,
    pub(crate) heading_deg: Vec<f64>,
    /// `t_range.start..convergence_time` (clamped) if that span is not empty.
    pub(crate) excluded: Option<Range<f64>>,
}

impl<'a> Run<'a> {
    pub(crate) fn new(data: &'a TrackingPlot<'a>) -> Result<Self, PlotError> {
        let n = data.t.len();
        if n == 0 {
            return Err(PlotError::Empty("t".into()));
        }
        if data.forces.is_empty() {
            return Err(PlotError::Empty("forces".into()));
        }
        let mut named: Vec<(String, &[f64])> = vec![
            ("x".into(), data.x),
            ("y".into(), data.y),
            ("x_ref".into(), data.x_ref),
            ("y_ref".into(), data.y_ref),
            ("distance_error".into(), data.distance_error),
            ("heading_error".into(), data.heading_error),
        ];
        named.extend(data.forces.iter().enumerate().map(|(k, f)| (format!("forces[{k}]"), *f)));
        for (name, values) in &named {
            check_len(name, values.len(), "t", n)?;
        }
        check_len("force_bounds", data.force_bounds.len(), "forces", data.forces.len())?;
        for (k, [lo, hi]) in data.force_bounds.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(PlotError::InvalidValue {
                    name: format!("force_bounds[{k}]"),
                    value: if lo.is_finite() { *hi } else { *lo },
                    reason: "must be finite, lower below upper",
                });
            }
        }
        if !(data.convergence_time.is_finite() && data.convergence_time >= 0.0) {
            return Err(PlotError::InvalidValue {
                name: "convergence_time".into(),
                value: data.convergence_time,
                reason: "must be finite and non-negative",
            });
        }
        let t_range = time_range("t", data.t.iter().copied())?;
        // Every plotted series needs at least one finite sample at a finite time.
        let plotted = |x: &[f64], y: &[f64], name: &str| {
            let xs = x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite());
            value_range(name, xs.map(|(_, b)| *b)).map(|_| ())
        };
        plotted(data.x, data.y, "x, y")?;
        plotted(data.x_ref, data.y_ref, "x_ref, y_ref")?;
        for (name, values) in &named[4..] {
            plotted(data.t, values, name)?;
        }
        let tc = data.convergence_time;
        let excluded = (tc > t_range.start).then(|| t_range.start..tc.min(t_range.end));
        let heading_deg = data.heading_error.iter().map(|h| h.to_degrees()).collect();
        Ok(Self { data, t_range, heading_deg, excluded })
    }

    pub(crate) fn excluded_label(&self) -> String {
        format!("excluded initial span (t < {} s)", fmt_num(self.data.convergence_time))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::*;

    /// A synthetic run: sine reference, a vessel converging to it, forces saturating early then within bounds.
    struct Synthetic {
        t: Vec<f64>,
        x: Vec<f64>,
        y: Vec<f64>,
        x_ref: Vec<f64>,
        y_ref: Vec<f64>,
        dist: Vec<f64>,
        heading: Vec<f64>,
        forces: Vec<Vec<f64>>,
    }

    impl Synthetic {
        /// `n` samples of a run with 4 thrusters.
        fn new(n: usize) -> Self {
            Self::with_thrusters(n, 4)
        }

        fn with_thrusters(n: usize, thrusters: usize) -> Self {
            let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
            let x_ref: Vec<f64> = t.iter().map(|&t| t).collect();
            let y_ref: Vec<f64> = t.iter().map(|&t| 5.0 * (2.0 * std::f64::consts::PI * t / 30.0).sin()).collect();
            let x: Vec<f64> = t.iter().zip(&x_ref).map(|(&t, &r)| r - 3.0 * (-t / 5.0).exp()).collect();
            let y: Vec<f64> = t.iter().zip(&y_ref).map(|(&t, &r)| r - 8.0 * (-t / 4.0).exp()).collect();
            let dist = (0..n).map(|i| (x[i] - x_ref[i]).hypot(y[i] - y_ref[i])).collect();
            let heading =
                t.iter().map(|&t| 0.8 * (-t / 5.0).exp() * (0.8 * t).cos() + 0.02 * (0.5 * t).sin()).collect();
            let forces = (0..thrusters)
                .map(|k| {
                    t.iter()
                        .map(|&t| ((9.0 * (-t / 6.0).exp() + 2.0) * (0.4 * t + k as f64).sin()).clamp(-6.0, 6.0))
                        .collect()
                })
                .collect();
            Self { t, x, y, x_ref, y_ref, dist, heading, forces }
        }

        fn force_slices(&self) -> Vec<&[f64]> {
            self.forces.iter().map(Vec::as_slice).collect()
        }

        fn plot<'a>(&'a self, forces: &'a [&'a [f64]]) -> TrackingPlot<'a> {
            TrackingPlot {
                title: "Synthetic run",
                t: &self.t,
                x: &self.x,
                y: &self.y,
                x_ref: &self.x_ref,
                y_ref: &self.y_ref,
                distance_error: &self.dist,
                heading_error: &self.heading,
                forces,
                force_bounds: &[[-6.0, 6.0]; 16][..forces.len()],
                convergence_time: 10.0,
                switch_time: Some(30.0),
            }
        }
    }

    #[test]
    fn tracking_plots_are_written() {
        let dir = fresh_dir("tracking");
        let run = Synthetic::new(601);
        let written = write_tracking_plots(&dir, "run", &run.plot(&run.force_slices())).unwrap();
        let names: Vec<_> = written.iter().map(|p| p.file_name().unwrap().to_str().unwrap().to_string()).collect();
        assert_eq!(
            names,
            [
                "run_trajectory.svg",
                "run_trajectory.png",
                "run_errors.svg",
                "run_errors.png",
                "run_forces.svg",
                "run_forces.png"
            ]
        );
        let blank = blank_png_len(&dir);
        for path in &written {
            assert!(path.is_file(), "{} missing", path.display());
            assert!(path.starts_with(&dir));
            if path.extension().unwrap() == "png" {
                assert_png_drawn(path, blank);
            }
        }
        assert_svg_contains(&written[0], &["Synthetic run", "x (m)", "y (m)", "reference", "vessel"]);
        assert_svg_contains(
            &written[2],
            &["Synthetic run", "time (s)", "distance error (m)", "heading error (deg)", "excluded"],
        );
        assert_svg_contains(
            &written[4],
            &["Synthetic run", "time (s)", "f1 (N)", "f2 (N)", "f3 (N)", "f4 (N)", "bound ±6 N"],
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The forces figure has one panel per thruster, whatever their number.
    #[test]
    fn any_number_of_thrusters_is_plotted() {
        let dir = fresh_dir("thrusters");
        for k in [1, 2, 6, 9] {
            let run = Synthetic::with_thrusters(201, k);
            let stem = format!("k{k}");
            let written = write_tracking_plots(&dir, &stem, &run.plot(&run.force_slices())).unwrap();
            let labels: Vec<String> = (1..=k).map(|i| format!("f{i} (N)")).collect();
            let labels: Vec<&str> = labels.iter().map(String::as_str).collect();
            assert_svg_contains(&written[4], &labels);
            let next = format!("f{} (N)", k + 1);
            assert!(!std::fs::read_to_string(&written[4]).unwrap().contains(&next), "{next} in a {k}-thruster plot");
            assert_png_drawn(&written[5], blank_png_len(&dir));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn nan_samples_are_skipped() {
        let dir = fresh_dir("nan");
        let mut run = Synthetic::new(301);
        for i in (50..60).chain([0, 300]) {
            run.x[i] = f64::NAN;
            run.dist[i] = f64::NAN;
            run.heading[i] = f64::INFINITY;
            run.forces[2][i] = f64::NAN;
        }
        run.t[120] = f64::NAN;
        let written = write_tracking_plots(&dir, "nan", &run.plot(&run.force_slices())).unwrap();
        assert_eq!(written.len(), 6);
        assert!(written.iter().all(|p| p.is_file()));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_input_is_an_error() {
        let dir = fresh_dir("bad");
        let run = Synthetic::new(100);
        let forces = run.force_slices();
        let mut plot = run.plot(&forces);
        plot.y_ref = &run.y_ref[..99];
        let err = write_tracking_plots(&dir, "bad", &plot).unwrap_err();
        assert!(
            matches!(&err, PlotError::LengthMismatch { name, len: 99, expected: 100, .. } if name == "y_ref"),
            "{err}"
        );

        let mut short = run.force_slices();
        short[3] = &run.forces[3][..10];
        let plot = run.plot(&short);
        let err = write_tracking_plots(&dir, "bad", &plot).unwrap_err();
        assert!(matches!(&err, PlotError::LengthMismatch { name, len: 10, .. } if name == "forces[3]"), "{err}");
        let err = write_tracking_plots(&dir, "bad", &run.plot(&[])).unwrap_err();
        assert!(matches!(&err, PlotError::Empty(name) if name == "forces"), "{err}");

        let mut plot = run.plot(&forces);
        let empty: [f64; 0] = [];
        plot.t = &empty;
        assert!(matches!(write_tracking_plots(&dir, "bad", &plot), Err(PlotError::Empty(_))));

        let nan = vec![f64::NAN; 100];
        let mut plot = run.plot(&forces);
        plot.distance_error = &nan;
        let err = write_tracking_plots(&dir, "bad", &plot).unwrap_err();
        assert!(matches!(&err, PlotError::NoFiniteData(name) if name == "distance_error"), "{err}");

        let mut plot = run.plot(&forces);
        plot.force_bounds = &[[f64::NAN, 6.0]; 16][..forces.len()];
        assert!(matches!(write_tracking_plots(&dir, "bad", &plot), Err(PlotError::InvalidValue { .. })));
        let mut plot = run.plot(&forces);
        plot.convergence_time = -1.0;
        assert!(matches!(write_tracking_plots(&dir, "bad", &plot), Err(PlotError::InvalidValue { .. })));
        // Validation happens before anything is written.
        assert!(!dir.exists());
    }
}
