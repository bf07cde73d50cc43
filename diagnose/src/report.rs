//! Words for the findings, and the Markdown report that ties the diagnosis
//! together.

use crate::family::{Effect, Term};
use crate::model::VesselModel;
use crate::Analysis;
use std::collections::BTreeMap;
use std::fmt::Write;

fn pm(values: &BTreeMap<String, f64>, errors: &BTreeMap<String, f64>, key: &str, unit: &str) -> String {
    let v = values.get(key).copied().unwrap_or(f64::NAN);
    match errors.get(key) {
        Some(e) if e.is_finite() => format!("{} ± {} {unit}", short(v), short(*e)),
        _ => format!("{} {unit}", short(v)),
    }
}

/// A number to three or four significant digits.
pub fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).clamp(0, 8) as usize;
    format!("{x:.digits$}")
}

fn percent_change(new: f64, old: f64) -> String {
    if old == 0.0 {
        return String::new();
    }
    format!(" ({:+.0} %)", 100.0 * (new / old - 1.0))
}

/// What `term` means, in a marine engineer's words.
pub fn explain(term: &Term, v: &BTreeMap<String, f64>, e: &BTreeMap<String, f64>, model: &VesselModel) -> String {
    let spec = &model.spec;
    let axis_words = ["surge", "sway", "yaw"];
    match term.effect {
        Effect::QuadraticDamping => {
            let units = ["N s^2/m^2", "N s^2/m^2", "N m s^2"];
            let parts: Vec<String> = term.effect.parameter_names().iter().enumerate()
                .filter(|(i, _)| term.active[*i])
                .map(|(i, n)| format!("{n} = {} in {}", pm(v, e, n, units[i]), axis_words[i]))
                .collect();
            format!("Drag grows with the square of the speed, and the model's damping is linear there. Quadratic damping: {}.", parts.join("; "))
        }
        Effect::LinearDampingError if term.form == 1 => {
            let units = ["kg/s", "kg/s", "kg m^2/s"];
            let names = ["X_u", "Y_v", "N_r"];
            let parts: Vec<String> = (0..3)
                .filter(|&i| term.active[i] || term.active[3 + i])
                .map(|i| {
                    let rate = term.theta[3 + i];
                    let per_second = 100.0 * rate / spec.damping[i].abs().max(1e-9);
                    format!(
                        "{} {} at the end of the recording where the model has {}, {} {} %/s of the model's value ({} {}/s)",
                        names[i], pm(v, e, names[i], units[i]), short(spec.damping[i]),
                        if rate >= 0.0 { "rising" } else { "falling" }, short(per_second.abs()),
                        pm(v, e, &format!("{}_rate", names[i]), ""), units[i]
                    )
                })
                .collect();
            format!("The linear damping changes during the recording (form `trend`, fouling or a growing load): {}. The patch holds the final value.", parts.join("; "))
        }
        Effect::LinearDampingError => {
            let units = ["kg/s", "kg/s", "kg m^2/s"];
            let parts: Vec<String> = term.effect.parameter_names().iter().enumerate()
                .filter(|(i, _)| term.active[*i])
                .map(|(i, n)| format!("{n} = {} where the model has {}{}", pm(v, e, n, units[i]), short(spec.damping[i]), percent_change(term.theta[i], spec.damping[i])))
                .collect();
            format!("The linear damping coefficients are wrong: {}.", parts.join("; "))
        }
        Effect::InertiaError => {
            let units = ["kg", "kg", "kg m^2"];
            let parts: Vec<String> = term.effect.parameter_names().iter().enumerate()
                .filter(|(i, _)| term.active[*i])
                .map(|(i, n)| format!("{n} = {} where the model has {}{}", pm(v, e, n, units[i]), short(spec.mass[i][i]), percent_change(term.theta[i], spec.mass[i][i])))
                .collect();
            format!("The vessel is heavier or lighter than modelled (mass and moment of inertia including added mass): {}. The same force gives a different acceleration, and the Coriolis terms change with it.", parts.join("; "))
        }
        Effect::AddedMassCoupling => format!(
            "Sway and yaw are coupled through added mass: m23 = m32 = {}. A sway acceleration produces a yaw moment and a yaw acceleration a side force; the model's mass matrix has {} there.",
            pm(v, e, "m23", "kg m"), short(spec.mass[1][2])
        ),
        Effect::Current if term.form == 1 => format!(
            "A slowly varying water current, {} on average flowing towards {:.0} deg (inertial frame), its speed ranging over {} and its direction over {:.0} deg during the recording (form `varying`: the current velocity piecewise linear between {} knots). The hull's forces act on the velocity through the water; the patch writes the mean current as runtime parameters, which a controller should keep updating.",
            pm(v, e, "speed", "m/s"), v["direction"].to_degrees(), pm(v, e, "speed_range", "m/s"), v["direction_range"].to_degrees(), term.theta.len() / 2
        ),
        Effect::Current => format!(
            "A water current of {} flowing towards {:.0} deg (inertial frame, ± {:.0} deg): the hull's damping and Coriolis forces act on the velocity through the water, not over ground, so the vessel drifts with the current and its heading decides how.",
            pm(v, e, "speed", "m/s"), v["direction"].to_degrees(), e.get("direction").copied().unwrap_or(0.0).to_degrees()
        ),
        Effect::Wind => format!(
            "Wind of about {} blowing towards {:.0} deg (inertial frame): on a vessel at rest it pushes {} head-on, {} abeam and turns the bow with up to {}, changing with the heading through the relative wind.",
            pm(v, e, "speed", "m/s"), v["direction"].to_degrees(), pm(v, e, "X_wind", "N"), pm(v, e, "Y_wind", "N"), pm(v, e, "N_wind", "N m")
        ),
        Effect::Waves => {
            let osc = match (v.get("frequency"), v.get("period")) {
                (Some(w), Some(t)) => format!(
                    "an oscillating force of {} N RMS and moment of {} N m RMS at {} rad/s (period {} s), with ",
                    short(v["force_rms"]), short(v["moment_rms"]), short(*w), short(*t)
                ),
                _ => String::new(),
            };
            format!(
                "Waves: {osc}a mean drift force of {} towards {:.0} deg and a drift moment of {}. The drift is added to the model; the oscillation is random, so only its statistics are reported.",
                pm(v, e, "drift_force", "N"), v["drift_direction"].to_degrees(), pm(v, e, "drift_moment", "N m")
            )
        }
        Effect::ThrusterEfficiency if term.form == 1 => {
            let nu = model.nu();
            let at = pm(v, e, "t_change", "s");
            let parts: Vec<String> = (0..nu)
                .filter(|&k| term.active[k] || term.active[nu + k])
                .map(|k| {
                    format!("thruster {} efficiency {} -> {} at t = {at}", k + 1, short(term.theta[k]), pm(v, e, &format!("f{}_after", k + 1), ""))
                })
                .collect();
            format!("The thrust changed during the recording (form `step`): {}. Something happened to the thruster (a fouled propeller, a failing motor); the patch holds the value after the change.", parts.join("; "))
        }
        Effect::CrossDamping => {
            let parts: Vec<String> = [("Y_r", "sway force from the yaw rate", "kg m/s"), ("N_v", "yaw moment from the sway speed", "kg m/s")]
                .iter()
                .enumerate()
                .filter(|(i, _)| term.active[*i])
                .map(|(_, (n, what, unit))| format!("{n} = {} ({what})", pm(v, e, n, unit)))
                .collect();
            format!("The linear damping couples sway and yaw (off-diagonal terms of D): {}.", parts.join("; "))
        }
        Effect::CrossQuadraticDamping => {
            let parts: Vec<String> = term.names.iter().enumerate()
                .filter(|(i, _)| term.active[*i])
                .map(|(_, n)| format!("{n} = {}", pm(v, e, n, "")))
                .collect();
            format!("Quadratic damping couples the axes (the cross terms of the standard marine-craft models): {}.", parts.join("; "))
        }
        Effect::ThrustSpeedLoss => {
            let parts: Vec<String> = term.names.iter().enumerate()
                .filter(|(i, _)| term.active[*i])
                .map(|(k, n)| format!("thruster {} {n} = {}", k + 1, pm(v, e, n, if term.form == 1 { "sqrt(N) s/m" } else { "s/m" })))
                .collect();
            let form = if term.form == 1 { "advance-ratio form: T - c u sign(T) sqrt(|T|)" } else { "thrust deduction: T (1 - c u)" };
            format!("Thrust falls with forward speed ({form}): {}.", parts.join("; "))
        }
        Effect::Unexplained => {
            let dict = crate::sparse::dictionary(model);
            let mut parts = Vec::new();
            for axis in 0..3 {
                let terms: Vec<String> = dict.iter().zip(&term.theta).zip(&term.active)
                    .filter(|((f, _), a)| **a && f.axis == axis)
                    .map(|((f, c), _)| format!("{} {}", short(*c), f.product()))
                    .collect();
                if !terms.is_empty() {
                    parts.push(format!("{}: {}", axis_words[axis], terms.join(" + ")));
                }
            }
            format!("No family of the library fits this residual: it is explained by structured terms no family has ({}; a force, N or N m, added to the axis). They are written into the patch as they are; no hull error is reported in their place.", parts.join("; "))
        }
        Effect::ThrusterEfficiency => {
            let parts: Vec<String> = (0..term.theta.len())
                .filter(|&k| term.active[k])
                .map(|k| {
                    let n = format!("f{}", k + 1);
                    format!("thruster {} delivers {:.1} % ± {:.1} % of its command", k + 1, 100.0 * v[&n], 100.0 * e.get(&n).copied().unwrap_or(0.0))
                })
                .collect();
            format!("{}: a fouled or damaged propeller, or a motor controller limiting current.", capitalise(&parts.join("; ")))
        }
        Effect::ThrusterDeadzone if term.form == 1 => format!(
            "The thrusters give no thrust for commands below {} and the threshold is lost above it too (a continuous dead band, form `band`: thrust = f - z sign f outside it); small corrections never reach the water.",
            pm(v, e, "deadzone", "N")
        ),
        Effect::ThrusterDeadzone => format!(
            "The thrusters give no thrust for commands below {} (a dead-zone, form `cut`: propeller friction or the speed controller's dead band); small corrections never reach the water.",
            pm(v, e, "deadzone", "N")
        ),
        Effect::ThrusterSaturation => format!(
            "The thrusters deliver at most {} although the controller commands up to {} N ({}: battery voltage or a motor limit).",
            pm(v, e, "saturation", "N"),
            short(spec.input_upper.iter().copied().fold(0.0, f64::max)),
            if term.form == 1 { "a smooth saturation, form `smooth`: s tanh(f / s), already below the command well before the limit" } else { "a hidden saturation, form `hard`" }
        ),
        Effect::ActuatorLag if term.form == 1 => format!(
            "Thrust follows the command with a second-order response (form `second_order`): time constant 1 / w_n = {}, damping ratio {} (motor, speed controller and propeller together); the model assumes it is instantaneous.",
            pm(v, e, "time_constant", "s"), pm(v, e, "damping_ratio", "")
        ),
        Effect::ActuatorLag => format!(
            "Thrust follows the command with a first-order lag of {} (form `first_order`: motor and propeller spin-up); the model assumes it is instantaneous.",
            pm(v, e, "time_constant", "s")
        ),
        Effect::ThrusterAsymmetry => {
            let parts: Vec<String> = term.parameter_names().iter().enumerate()
                .filter(|(i, _)| term.active[*i])
                .map(|(i, n)| {
                    let who = if term.form == 1 { format!("thruster {}", i + 1) } else { "every thruster".to_string() };
                    format!("{who} pushes {:.1} % ± {:.1} % as hard in reverse as forward", 100.0 * v[n.as_str()], 100.0 * e.get(n.as_str()).copied().unwrap_or(0.0))
                })
                .collect();
            format!("{} (form `{}`): fixed-pitch propellers are less efficient turning backwards.", capitalise(&parts.join("; ")), term.form_name().unwrap_or(""))
        }
        Effect::InputDelay => format!(
            "Commands take effect {} late (a transport delay: communication, or the speed controller's update).",
            pm(v, e, "delay", "s")
        ),
        Effect::ThrusterGeometry if model.paper_arms().is_none() => {
            explain_placement(term, v, e, model)
        }
        Effect::ThrusterGeometry => {
            let (a0, b0) = model.paper_arms().unwrap_or((f64::NAN, f64::NAN));
            let mut parts = Vec::new();
            if term.active[0] {
                parts.push(format!("a = {} where the model has {}", pm(v, e, "a", "m"), short(a0)));
            }
            if term.active[1] {
                parts.push(format!("b = {} where the model has {}", pm(v, e, "b", "m"), short(b0)));
            }
            format!("The thrusters sit elsewhere than modelled, so their yaw moment arms are wrong: {}.", parts.join("; "))
        }
    }
}

/// The geometry of a matrix layout, thruster by thruster, with what the
/// forces cannot tell.
fn explain_placement(term: &Term, v: &BTreeMap<String, f64>, e: &BTreeMap<String, f64>, model: &VesselModel) -> String {
    use crate::family::SlotKind;
    let slots = crate::family::geometry_slots(model);
    let mut parts = Vec::new();
    for (k, t) in model.thrusters.iter().enumerate() {
        let mine: Vec<(usize, &crate::family::Slot)> =
            slots.iter().enumerate().filter(|(i, s)| s.thruster == Some(k) && term.active[*i]).collect();
        if mine.is_empty() {
            continue;
        }
        let words: Vec<String> = mine
            .iter()
            .map(|(i, s)| {
                let n = &term.names[*i];
                match s.kind {
                    SlotKind::Angle => {
                        let deg = |x: f64| short(x.to_degrees());
                        let a0 = t.placement.map_or(f64::NAN, |p| p.angle);
                        format!(
                            "turned by {} ± {} deg (thrust at {} deg where the model has {})",
                            deg(v[n.as_str()]),
                            deg(e.get(n.as_str()).copied().unwrap_or(f64::NAN)),
                            deg(a0 + v[n.as_str()]),
                            deg(a0)
                        )
                    }
                    SlotKind::Shift(_) => format!("moved by {n} = {}", pm(v, e, n, "m")),
                    _ => format!("{n} off by {}", pm(v, e, n, "")),
                }
            })
            .collect();
        parts.push(format!("thruster {} {}", k + 1, words.join(" and ")));
    }
    format!("The thrusters push elsewhere or in another direction than modelled: {}.", parts.join("; "))
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    c.next().map(|f| f.to_uppercase().collect::<String>() + c.as_str()).unwrap_or_default()
}

/// The Markdown report; `plots` are paths relative to the report's folder.
pub fn markdown(a: &Analysis, plots: &[String]) -> String {
    let d = &a.diagnosis;
    let mut s = String::new();
    let _ = writeln!(s, "# Model mismatch diagnosis\n");
    let _ = writeln!(
        s,
        "Model `{}`, training recording `{}` ({} samples, {:.1} s at {} s){}.\n",
        d.model,
        d.training.file,
        d.training.samples,
        d.training.duration,
        d.training.dt,
        d.heldout
            .as_ref()
            .map_or(String::new(), |h| format!(", held-out recording `{}` ({:.1} s)", h.file, h.duration))
    );
    if !d.mismatch {
        let _ = writeln!(s, "**No significant mismatch.** The residual is at the level of measurement noise on every axis, and no candidate physics predicts unseen data better than its parameters cost.\n");
    } else if d.findings.is_empty() {
        let why = if d.location.axes.iter().any(|a| a.significant) {
            "The residual exceeds measurement noise"
        } else {
            "No axis of the one-step residual stands out, but the model's 5 s predictions miss by more than measurement noise allows (the weighted row of the fit table against its floor): a disturbance the model does not have (a wandering current, gusts, waves) or an effect too small for any one axis"
        };
        let _ = writeln!(s, "**Mismatch, not explained.** {why}, and no family in the library explains it on data the fit did not see.\n");
    } else {
        let ids: Vec<String> = d.findings.iter().map(|f| format!("`{}`", f.effect)).collect();
        let _ = writeln!(s, "**Mismatch found: {}.**\n", ids.join(", "));
    }
    if !d.findings.is_empty() {
        let _ = writeln!(s, "## Findings\n");
        for f in &d.findings {
            let form = f.form.map_or(String::new(), |form| format!(", form `{form}`"));
            let _ =
                writeln!(s, "### `{}`{form} (axes: {}; confidence {:.2})\n", f.effect, f.axes.join(", "), f.confidence);
            let _ = writeln!(s, "{}\n", f.explanation);
            let _ = writeln!(s, "| parameter | value | std. dev. |\n|---|---|---|");
            for (k, v) in &f.parameters {
                let e = f.uncertainty.get(k).map_or("-".to_string(), |e| short(*e));
                let _ = writeln!(s, "| {} | {} | {e} |", k.replace('|', "\\|"), short(*v));
            }
            let _ = writeln!(s);
        }
    }
    if !d.compensation.is_empty() {
        let _ = writeln!(s, "## Hull changes dropped as compensation\n");
        for c in &d.compensation {
            let values: Vec<String> = c.parameters.iter().map(|(k, v)| format!("{k} = {}", short(*v))).collect();
            let _ = writeln!(s, "- `{}` ({}): {}", c.effect, values.join(", "), c.reason);
        }
        let _ = writeln!(s);
    }
    if let Some(a) = &d.actuator_dynamics {
        let _ = writeln!(s, "## The actuator's dynamics at the sampling rate\n");
        let verdict = if a.kept == a.selected {
            format!("`{}` stays, with the time the selection fitted", a.kept)
        } else {
            format!("`{}` replaces `{}` (Vuong z = {:.1})", a.kept, a.selected, a.z)
        };
        let _ = writeln!(
            s,
            "A lag and a delay of the same time differ only in the thrust's fast changes, which the fits' smoothing removes; so the named one was decided again on the {} unsmoothed points, every other family held: {verdict}.\n",
            a.points
        );
        let _ = writeln!(s, "| candidate | weighted sum of squares |\n|---|---|");
        for (name, sse) in &a.sse {
            let _ = writeln!(s, "| `{name}` | {} |", short(*sse));
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## Fit before and after (on the {} recording)\n", d.fit.evaluated_on);
    let _ = writeln!(s, "| measure | before | after | change |\n|---|---|---|---|");
    let row = |s: &mut String, name: &str, b: f64, a: f64| {
        let change = if b > 0.0 { format!("{:+.0} %", 100.0 * (a / b - 1.0)) } else { "-".into() };
        let _ = writeln!(s, "| {name} | {} | {} | {change} |", short(b), short(a));
    };
    let (b, af) = (&d.fit.before, &d.fit.after);
    row(&mut s, "one-step residual, surge (m/s^2)", b.one_step_rmse.surge, af.one_step_rmse.surge);
    row(&mut s, "one-step residual, sway (m/s^2)", b.one_step_rmse.sway, af.one_step_rmse.sway);
    row(&mut s, "one-step residual, yaw (rad/s^2)", b.one_step_rmse.yaw, af.one_step_rmse.yaw);
    for (ob, oa) in b.open_loop.iter().zip(&af.open_loop) {
        row(&mut s, &format!("open loop {} s, position (m)", ob.horizon), ob.position_rmse, oa.position_rmse);
        row(&mut s, &format!("open loop {} s, heading (rad)", ob.horizon), ob.heading_rmse, oa.heading_rmse);
    }
    let c = &d.fit.conditioned;
    row(&mut s, &format!("open loop {} s, position, weighted by predictability (m)", c.horizon), c.before, c.after);
    let _ = writeln!(s, "\nOne-step residuals are the measured minus the predicted acceleration, averaged over 1 s (measurement noise alone leaves the noise floor below). Open-loop errors are at the end of windows restarted every second from the measured state. The weighted row starts each window from the state each model estimates from the 2 s of measurements before it, as an observer running the model would, and counts each window by the inverse of the spread the estimate's noise gives its end (the larger of the two models'): {:.0} of its {} windows in effect; a model whose only error is that noise scores {} m.\n", c.effective_windows, c.windows, short(c.floor));
    let _ = writeln!(s, "## Where the mismatch is (training recording, model as given)\n");
    let _ = writeln!(s, "| axis | residual RMS | noise floor | mismatched | after the patch |\n|---|---|---|---|---|");
    for (x, y) in d.location.axes.iter().zip(&d.location_after.axes) {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            x.axis,
            short(x.rms),
            short(x.noise_floor),
            if x.significant { "yes" } else { "no" },
            short(y.rms)
        );
    }
    if !d.location.regimes.is_empty() {
        let _ = writeln!(s, "\nOperating regime each mismatched axis depends on most (share of the residual's variance explained by the variable's quintile):\n");
        for r in &d.location.regimes {
            let bins: Vec<String> = r.bins.iter().map(|(x, y)| format!("{} → {}", short(*x), short(*y))).collect();
            let _ = writeln!(s, "- {}: `{}` ({:.0} %): {}", r.axis, r.variable, 100.0 * r.strength, bins.join(", "));
        }
    }
    if !d.location.spans.is_empty() {
        let _ = writeln!(s, "\nLargest residual spans (RMS over the noise floor):\n");
        for sp in &d.location.spans {
            let _ = writeln!(s, "- {:.0}-{:.0} s: {} at {:.1}x", sp.start, sp.end, sp.axis, sp.ratio);
        }
    }
    match &d.location.spectrum.peak {
        Some(p) => {
            let _ = writeln!(s, "\nSpectrum: a peak at {} rad/s (period {} s), {:.0}x its neighbourhood, highest in {}: an oscillatory cause the commands do not have.", short(p.omega), short(p.period), p.ratio, p.axis);
        }
        None => {
            let _ = writeln!(s, "\nSpectrum: no narrow-band peak above {} rad/s.", crate::locate::PEAK_MIN_OMEGA);
        }
    }
    if !d.unexplained_axes.is_empty() {
        let _ = writeln!(s, "\nStill above the noise floor after the patch: {}.", d.unexplained_axes.join(", "));
    }
    if let Some(p) = &d.patched_model {
        let _ = writeln!(
            s,
            "\n## Patched model\n\n`{p}`: generate its solver with `cargo run -p codegen -- {p}`. Changes:\n"
        );
        for c in &d.patch {
            let _ = writeln!(s, "- {c}");
        }
    }
    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Plots\n");
        for p in plots.iter().filter(|p| p.ends_with(".png")) {
            let _ = writeln!(s, "![{p}]({p})\n");
        }
    }
    s
}
