//! Writing the identified physics into the model: a patched `asv.toml`.
//!
//! Typed spec terms are used where the spec has them (`mass`/`mass_matrix`,
//! `damping`, `damping_quadratic`, the thruster arms `a`, `b` or the
//! `thrusters.matrix` of any number of thrusters); the environment
//! becomes `[[vehicle.force]]` expressions over runtime `[parameters]` (so a
//! controller can update the current or the wind while it runs); the static
//! thruster map (efficiency, dead-zone as a cut or a band, saturation hard or
//! smooth through `tanh`, reverse-thrust ratio through `sign`) becomes force
//! expressions in the commands; lag (first or second order) and delay, which
//! the spec cannot express as dynamics, become the reserved parameters of
//! [`crate::model`]. A slowly varying current is written as its mean. Everything else in the
//! user's file, comments included, is kept (`toml_edit`).
//!
//! Values are written to four significant digits. The patched file is read
//! back through the code generator's validator before anything is written.

use crate::family::{Effect, Term};
use crate::locate::Peak;
use crate::model::{VesselModel, DAMPING_RATIO_PARAMETER, DELAY_PARAMETER, LAG_PARAMETER};
use toml_edit::{value, Array, ArrayOfTables, DocumentMut, InlineTable, Item, Table, Value};

/// Rounds to four significant digits.
pub fn sig4(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32 - 3;
    let s = 10f64.powi(e);
    let r = (x / s).round() * s;
    // Re-parse the shortest decimal so that 0.30000000000000004 prints as 0.3.
    format!("{:.*}", (-e).max(0) as usize, r).parse().unwrap_or(r)
}

/// A number as an expression literal.
fn lit(x: f64) -> String {
    lit_with(x, sig4)
}

/// A number as an expression literal, rounded by `round`.
fn lit_with(x: f64, round: fn(f64) -> f64) -> String {
    let v = round(x);
    let s = format!("{v}");
    if v < 0.0 {
        format!("({s})")
    } else {
        s
    }
}

fn array(xs: &[f64]) -> Value {
    let mut a = Array::new();
    for &x in xs {
        a.push(sig4(x));
    }
    Value::Array(a)
}

/// The patch: a new source text and what it changed.
#[derive(Clone, Debug)]
pub struct Patch {
    /// The patched `asv.toml`.
    pub source: String,
    /// One line per change, for the report.
    pub changes: Vec<String>,
}

/// Why the patch could not be written into the model's file.
#[derive(Debug, thiserror::Error)]
pub enum PatchError {
    /// The model's source does not parse as TOML (it was parsed when the model
    /// was read, so this is a bug).
    #[error("{file}: {source}")]
    Parse {
        /// The model's file.
        file: String,
        /// toml_edit's error.
        source: toml_edit::TomlError,
    },
    /// A table the patch writes into has another shape in the model's file.
    #[error("{key} is not {expected}")]
    Shape {
        /// The key, as written in the file (`[vehicle]`, `vehicle.force`).
        key: &'static str,
        /// The shape the patch needs (`a table`, `an array of tables`).
        expected: &'static str,
    },
}

impl PatchError {
    /// Whether the user can fix this by changing the model's file (a table
    /// written in a shape the patch cannot extend), as opposed to a bug.
    pub fn is_user_error(&self) -> bool {
        matches!(self, PatchError::Shape { .. })
    }
}

/// A parameter name not used by the spec yet.
fn fresh(model: &VesselModel, doc: &DocumentMut, base: &str) -> String {
    let taken = |n: &str| {
        model.spec.parameters.iter().any(|p| p.name == n)
            || doc.get("parameters").and_then(|p| p.as_table_like()).is_some_and(|t| t.contains_key(n))
    };
    if !taken(base) {
        return base.to_string();
    }
    (2..).map(|k| format!("{base}_{k}")).find(|n| !taken(n)).expect("an unused name exists")
}

fn add_parameter(doc: &mut DocumentMut, name: &str, default: f64, unit: &str, doc_text: &str) {
    if doc.get("parameters").is_none() {
        doc["parameters"] = Item::Table(Table::new());
    }
    let mut t = InlineTable::new();
    t.insert("default", sig4(default).into());
    t.insert("doc", doc_text.into());
    t.insert("unit", unit.into());
    doc["parameters"][name] = value(t);
}

fn add_force(forces: &mut Vec<(usize, String, String)>, axis: usize, expr: String, label: &str) {
    if !expr.is_empty() {
        forces.push((axis, expr, label.to_string()));
    }
}

/// Joins `coefficient * factor` terms, dropping zeros.
fn sum_of(terms: &[(f64, String)]) -> String {
    sum_with(terms, sig4)
}

/// [`sum_of`] with the coefficients rounded by `round`.
fn sum_with(terms: &[(f64, String)], round: fn(f64) -> f64) -> String {
    let parts: Vec<String> =
        terms.iter().filter(|(c, _)| round(*c) != 0.0).map(|(c, f)| format!("{} * {f}", lit_with(*c, round))).collect();
    parts.join(" + ")
}

/// The patch as it is built: the spec's TOML document, the changes made, and
/// the `[[vehicle.force]]` terms to append (axis, expression, label).
struct Draft<'a> {
    model: &'a VesselModel,
    terms: &'a [Term],
    doc: DocumentMut,
    changes: Vec<String>,
    forces: Vec<(usize, String, String)>,
    /// The velocity through the water `u`, `v`, `r` as expressions (the
    /// velocity itself unless a current was found).
    relative: [String; 3],
    /// Each thruster's delivered thrust as an expression in its command (the
    /// command itself unless the thruster map changed).
    delivered: Vec<String>,
}

impl<'a> Draft<'a> {
    /// The fitted term of `effect`, if the diagnosis kept one.
    fn find(&self, effect: Effect) -> Option<&'a Term> {
        self.terms.iter().find(|t| t.effect == effect)
    }
}

/// The patched hull: what the force terms are written against.
struct Hull {
    mass: [[f64; 3]; 3],
    damping: [f64; 3],
    quadratic: [f64; 3],
}

/// Builds the patched source for `terms` fitted on `model`.
pub fn patch(model: &VesselModel, terms: &[Term], peak: Option<&Peak>, recording: &str) -> Result<Patch, PatchError> {
    let doc: DocumentMut =
        model.source.parse().map_err(|source| PatchError::Parse { file: model.file.clone(), source })?;
    let relative = ["u".to_string(), "v".to_string(), "r".to_string()];
    let delivered = model.spec.input_names();
    let mut d = Draft { model, terms, doc, changes: Vec::new(), forces: Vec::new(), relative, delivered };
    let spec = &model.spec;

    // Solver name: a new crate next to the original one.
    let name = format!("{}_diagnosed", spec.name);
    d.doc["solver"]["name"] = value(name.clone());
    d.changes.push(format!("solver.name = \"{name}\" (a new solver crate; the original is untouched)"));

    let hull = patch_hull(&mut d)?;
    let b = patch_thruster_arms(&mut d);
    patch_thruster_map(&mut d, &b);
    let current_note = patch_current(&mut d, &hull);
    patch_wind(&mut d);
    let wave_note = patch_waves(&mut d, peak);
    let dynamics_note = patch_actuator_dynamics(&mut d);
    patch_coupled(&mut d);
    write_forces(&mut d)?;

    let header = format!(
        "# Patched by `asv diagnose` from {} with the recording {}.\n# Changes:\n{}{}{}{}\n",
        model.file,
        recording,
        d.changes.iter().map(|c| format!("#   - {c}\n")).collect::<String>(),
        wave_note,
        current_note,
        dynamics_note
    );
    let source = format!("{header}{}", d.doc);
    Ok(Patch { source, changes: d.changes })
}

/// Mass, damping and quadratic damping.
fn patch_hull(d: &mut Draft<'_>) -> Result<Hull, PatchError> {
    let spec = &d.model.spec;
    let mut mass = spec.mass;
    if let Some(t) = d.find(Effect::InertiaError) {
        for i in 0..3 {
            mass[i][i] = t.theta[i];
        }
    }
    if let Some(t) = d.find(Effect::AddedMassCoupling) {
        mass[1][2] = t.theta[0];
        mass[2][1] = t.theta[0];
    }
    let coupled = (0..3).any(|i| (0..3).any(|j| i != j && mass[i][j] != 0.0));
    let mass: [[f64; 3]; 3] = mass.map(|row| row.map(sig4));
    if d.find(Effect::InertiaError).is_some() || d.find(Effect::AddedMassCoupling).is_some() {
        let vehicle =
            d.doc["vehicle"].as_table_mut().ok_or(PatchError::Shape { key: "[vehicle]", expected: "a table" })?;
        if coupled {
            vehicle.remove("mass");
            let mut rows = Array::new();
            for row in &mass {
                if let Value::Array(a) = array(row) {
                    rows.push(a);
                }
            }
            vehicle.insert("mass_matrix", value(rows));
            d.changes.push(format!("vehicle.mass_matrix = {mass:?}"));
        } else {
            vehicle.remove("mass_matrix");
            let diag = [mass[0][0], mass[1][1], mass[2][2]];
            vehicle.insert("mass", value(array(&diag)));
            d.changes.push(format!("vehicle.mass = {diag:?}"));
        }
    }
    let mut damping = spec.damping;
    if let Some(t) = d.find(Effect::LinearDampingError) {
        damping = [t.theta[0], t.theta[1], t.theta[2]].map(sig4);
        d.doc["vehicle"]["damping"] = value(array(&damping));
        d.changes.push(format!("vehicle.damping = {damping:?}"));
    }
    let mut quadratic = spec.damping_quadratic;
    if let Some(t) = d.find(Effect::QuadraticDamping) {
        quadratic = [t.theta[0], t.theta[1], t.theta[2]].map(sig4);
        d.doc["vehicle"]["damping_quadratic"] = value(array(&quadratic));
        d.changes.push(format!("vehicle.damping_quadratic = {quadratic:?}"));
    }
    Ok(Hull { mass, damping, quadratic })
}

/// Rounds to six significant digits: the precision thrust-matrix entries are
/// written to (an angle error's cosine needs more than four).
pub fn sig6(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32 - 5;
    let s = 10f64.powi(e);
    let r = (x / s).round() * s;
    format!("{:.*}", (-e).max(0) as usize, r).parse().unwrap_or(r)
}

/// The thruster geometry: the arms `a`, `b` of the paper's layout, or the
/// moved columns of a matrix layout written back as `thrusters.matrix` (the
/// form the spec gave them in, for any number of thrusters); returns the
/// thrust matrix the force terms use.
fn patch_thruster_arms(d: &mut Draft<'_>) -> [Vec<f64>; 3] {
    let spec = &d.model.spec;
    let mut b = spec.thrust_matrix.clone();
    let Some(t) = d.find(Effect::ThrusterGeometry) else { return b };
    match d.model.paper_arms() {
        Some(_) => {
            let (a, bb) = (sig4(t.theta[0]), sig4(t.theta[1]));
            d.doc["vehicle"]["thrusters"]["a"] = value(a);
            d.doc["vehicle"]["thrusters"]["b"] = value(bb);
            b[2] = vec![a / 2.0, -a / 2.0, bb / 2.0, -bb / 2.0];
            d.changes.push(format!("vehicle.thrusters.a = {a}, b = {bb}"));
        }
        None => {
            let changes = crate::family::column_changes(d.model, &t.theta);
            for (k, dc) in changes.iter().enumerate() {
                for r in 0..3 {
                    b[r][k] = sig6(b[r][k] + dc[r]);
                }
            }
            let moved: Vec<usize> = (0..d.model.nu()).filter(|&k| changes[k].iter().any(|x| *x != 0.0)).collect();
            // A layout's thrusters all have unit columns (placements).
            let placed = d.model.thrusters.iter().all(|t| t.placement.is_some());
            let written = if placed && d.doc["vehicle"]["thrusters"].get("layout").is_some() {
                write_layout(d, &t.theta, &moved)
            } else {
                write_matrix(d, &b);
                moved
                    .iter()
                    .map(|&k| format!("thruster {} column [{}, {}, {}]", k + 1, b[0][k], b[1][k], b[2][k]))
                    .collect()
            };
            d.changes.push(format!("vehicle.thrusters: {}", written.join(", ")));
        }
    }
    b
}

/// Writes the thrust matrix `b` as `vehicle.thrusters.matrix`.
fn write_matrix(d: &mut Draft<'_>, b: &[Vec<f64>; 3]) {
    let mut rows = Array::new();
    for row in b {
        let mut a = Array::new();
        for &x in row {
            a.push(x);
        }
        rows.push(a);
    }
    d.doc["vehicle"]["thrusters"]["matrix"] = value(rows);
}

/// Moves the thrusters `moved` of a `layout = [{x, y, angle_deg}, ...]`
/// (inline or as `[[vehicle.thrusters.layout]]`) by the fitted geometry
/// `theta`: each turned about its written position and moved in its one
/// identifiable coordinate (the position along its own thrust line, which no
/// force tells, stays as written). Returns the changes in words.
fn write_layout(d: &mut Draft<'_>, theta: &[f64], moved: &[usize]) -> Vec<String> {
    let slots = crate::family::geometry_slots(d.model);
    let place = |k: usize| -> Option<(f64, f64, f64)> {
        let p = d.model.thrusters[k].placement?;
        let i = slots.iter().position(|s| s.thruster == Some(k))?;
        let (x, y, a) = crate::model::Thruster::moved(&p, theta[i], theta[i + 1]);
        Some((sig6(x), sig6(y), sig6(a.to_degrees())))
    };
    let places: Vec<(usize, (f64, f64, f64))> = moved.iter().filter_map(|&k| Some((k, place(k)?))).collect();
    let mut out = Vec::new();
    let item = &mut d.doc["vehicle"]["thrusters"]["layout"];
    for (k, (x, y, a)) in places {
        if let Some(t) = item.as_array_of_tables_mut().and_then(|l| l.get_mut(k)) {
            t["x"] = value(x);
            t["y"] = value(y);
            t["angle_deg"] = value(a);
        } else if let Some(t) = item.as_array_mut().and_then(|l| l.get_mut(k)).and_then(|v| v.as_inline_table_mut()) {
            t.insert("x", x.into());
            t.insert("y", y.into());
            t.insert("angle_deg", a.into());
        } else {
            continue;
        }
        out.push(format!("thruster {} at x = {x}, y = {y}, angle_deg = {a}", k + 1));
    }
    out
}

/// The static thruster map, `B (T(f) - f)` per axis: efficiency, dead-zone,
/// saturation and reverse ratio.
fn patch_thruster_map(d: &mut Draft<'_>, b: &[Vec<f64>; 3]) {
    let inputs = d.model.spec.input_names();
    let eff = d.find(Effect::ThrusterEfficiency).map(|t| t.theta.clone());
    let dz = d.find(Effect::ThrusterDeadzone).map(|t| sig4(t.theta[0]));
    let sat = d.find(Effect::ThrusterSaturation).map(|t| sig4(t.theta[0]));
    let dz_band = d.find(Effect::ThrusterDeadzone).is_some_and(|t| t.form == 1);
    let sat_smooth = d.find(Effect::ThrusterSaturation).is_some_and(|t| t.form == 1);
    let nu = d.model.nu();
    let reverse: Option<Vec<f64>> = d
        .find(Effect::ThrusterAsymmetry)
        .map(|t| (0..nu).map(|k| sig4(t.theta[if t.form == 1 { k } else { 0 }])).collect());
    if eff.is_some() || dz.is_some() || sat.is_some() || reverse.is_some() {
        let delivered: Vec<String> = (0..nu)
            .map(|k| {
                let f = &inputs[k];
                let mut x = f.clone();
                match sat {
                    Some(s) if sat_smooth => x = format!("{s} * tanh(({x}) / {s})"),
                    Some(s) => x = format!("0.5 * (abs({x} + {s}) - abs({x} - {s}))"),
                    None => {}
                }
                match dz {
                    Some(d) if dz_band => x = format!("(({x}) - {d} * sign({x})) * 0.5 * (1 + sign(abs({x}) - {d}))"),
                    Some(d) => x = format!("({x}) * 0.5 * (1 + sign(abs({x}) - {d}))"),
                    None => {}
                }
                let e = eff.as_ref().map_or(1.0, |e| sig4(e[k]));
                if e != 1.0 {
                    x = format!("{} * ({x})", lit(e));
                }
                // Reverse thrust: the factor is r where the thrust is negative, 1 elsewhere.
                if let Some(r) = reverse.as_ref().map(|r| r[k]).filter(|r| *r != 1.0) {
                    x = format!("({x}) * (1 + {} * 0.5 * (1 - sign({x})))", lit(r - 1.0));
                }
                if x != *f {
                    d.delivered[k] = format!("({x})");
                }
                if x == *f {
                    String::new()
                } else {
                    format!("(({x}) - {f})")
                }
            })
            .collect();
        for axis in 0..3 {
            let parts: Vec<(f64, String)> =
                (0..nu).filter(|&k| !delivered[k].is_empty()).map(|k| (b[axis][k], delivered[k].clone())).collect();
            // Coefficients to the precision the thrust matrix is written to.
            let round = if d.model.paper_arms().is_some() { sig4 } else { sig6 };
            add_force(
                &mut d.forces,
                axis,
                sum_with(&parts, round),
                "asv diagnose: thrust delivered minus commanded (efficiency, dead-zone, saturation, reverse ratio)",
            );
        }
        let mut what = Vec::new();
        if let Some(e) = &eff {
            what.push(format!("efficiency {:?}", e.iter().map(|x| sig4(*x)).collect::<Vec<_>>()));
        }
        if let Some(d) = dz {
            what.push(format!("dead-zone {d} N ({})", if dz_band { "band" } else { "cut" }));
        }
        if let Some(s) = sat {
            what.push(format!("saturation {s} N ({})", if sat_smooth { "smooth" } else { "hard" }));
        }
        if let Some(r) = &reverse {
            what.push(format!("reverse thrust ratio {r:?}"));
        }
        d.changes.push(format!("[[vehicle.force]] thruster map: {}", what.join(", ")));
    }
}

/// The current, through the hull's forces at the relative velocity minus at
/// the velocity; returns the header note (empty unless the current varied).
fn patch_current(d: &mut Draft<'_>, hull: &Hull) -> String {
    let Hull { mass, damping, quadratic } = *hull;
    let mut current_note = String::new();
    if let Some(t) = d.find(Effect::Current) {
        let k = t.theta.len() / 2;
        let (cx, cy) = if t.form == 1 {
            let mean = |c: usize| t.theta[c * k..(c + 1) * k].iter().sum::<f64>() / k as f64;
            current_note = "# Current: it varied slowly during the recording; the parameters hold its mean,\n# which a controller should keep updating (they are runtime parameters).\n".into();
            (mean(0), mean(1))
        } else {
            (t.theta[0], t.theta[1])
        };
        let speed_name = fresh(d.model, &d.doc, "current_speed");
        add_parameter(&mut d.doc, &speed_name, cx.hypot(cy), "m/s", "Current speed identified by asv diagnose");
        let dir_name = fresh(d.model, &d.doc, "current_direction");
        add_parameter(
            &mut d.doc,
            &dir_name,
            cy.atan2(cx),
            "rad",
            "Direction the current flows towards, inertial frame",
        );
        let uc = format!("{speed_name} * cos({dir_name} - psi)");
        let vc = format!("{speed_name} * sin({dir_name} - psi)");
        let (ur, vr) = (format!("(u - {uc})"), format!("(v - {vc})"));
        d.relative = [ur.clone(), vr.clone(), "r".to_string()];
        let m = mass;
        let pu = |u: &str, v: &str| sum_of(&[(m[0][0], u.into()), (m[0][1], v.into()), (m[0][2], "r".into())]);
        let pv = |u: &str, v: &str| sum_of(&[(m[1][0], u.into()), (m[1][1], v.into()), (m[1][2], "r".into())]);
        let wrap = |s: String| if s.is_empty() { "0".to_string() } else { format!("({s})") };
        let hull = |axis: usize, u: &str, v: &str| -> String {
            // -C(nu) nu - D nu - Dq |nu| nu on one axis, at velocity (u, v, r).
            let coriolis = match axis {
                0 => format!("{} * r", wrap(pv(u, v))),
                1 => format!("(-{} * r)", wrap(pu(u, v))),
                _ => format!("(-({} * {u} - {} * {v}))", wrap(pv(u, v)), wrap(pu(u, v))),
            };
            let vel = [u, v, "r"][axis];
            let mut s = coriolis;
            if axis == 2 {
                // The yaw rate is the same through the water: yaw damping cancels.
                return s;
            }
            if sig4(damping[axis]) != 0.0 {
                s = format!("{s} - {} * {vel}", lit(damping[axis]));
            }
            if sig4(quadratic[axis]) != 0.0 {
                s = format!("{s} - {} * abs({vel}) * {vel}", lit(quadratic[axis]));
            }
            s
        };
        for axis in 0..3 {
            let expr = format!("({}) - ({})", hull(axis, &ur, &vr), hull(axis, "u", "v"));
            add_force(&mut d.forces, axis, expr, "asv diagnose: current, through the relative velocity");
        }
        d.changes.push(format!(
            "[[vehicle.force]] current through the relative velocity, parameters {speed_name} = {}, {dir_name} = {}",
            sig4(cx.hypot(cy)),
            sig4(cy.atan2(cx))
        ));
    }

    current_note
}

/// The wind, as relative wind with force coefficients per (m/s)^2.
fn patch_wind(d: &mut Draft<'_>) {
    if let Some(t) = d.find(Effect::Wind) {
        let (speed, dir) = (t.theta[0], sim::metrics::wrap(t.theta[1]));
        let speed_name = fresh(d.model, &d.doc, "wind_speed");
        add_parameter(&mut d.doc, &speed_name, speed, "m/s", "Wind speed identified by asv diagnose");
        let dir_name = fresh(d.model, &d.doc, "wind_direction");
        add_parameter(&mut d.doc, &dir_name, dir, "rad", "Direction the wind blows towards, inertial frame");
        let s2 = sig4(speed).powi(2);
        let urw = format!("({speed_name} * cos({dir_name} - psi) - u)");
        let vrw = format!("({speed_name} * sin({dir_name} - psi) - v)");
        let vr = format!("sqrt({urw}^2 + {vrw}^2)");
        add_force(
            &mut d.forces,
            0,
            format!("{} * {vr} * {urw}", lit(t.theta[2] / s2)),
            "asv diagnose: wind, relative wind",
        );
        add_force(
            &mut d.forces,
            1,
            format!("{} * {vr} * {vrw}", lit(t.theta[3] / s2)),
            "asv diagnose: wind, relative wind",
        );
        add_force(
            &mut d.forces,
            2,
            format!("{} * {urw} * {vrw}", lit(2.0 * t.theta[4] / s2)),
            "asv diagnose: wind, relative wind",
        );
        d.changes.push(format!(
            "[[vehicle.force]] wind, parameters {speed_name} = {}, {dir_name} = {}",
            sig4(speed),
            sig4(dir)
        ));
    }
}

/// The mean wave drift force; the oscillation found goes into the returned note.
fn patch_waves(d: &mut Draft<'_>, peak: Option<&Peak>) -> String {
    let mut wave_note = String::new();
    if let Some(t) = d.find(Effect::Waves) {
        let (fx, fy, n) = (t.theta[0], t.theta[1], t.theta[2]);
        let f_name = fresh(d.model, &d.doc, "wave_drift_force");
        add_parameter(&mut d.doc, &f_name, fx.hypot(fy), "N", "Mean wave drift force identified by asv diagnose");
        let d_name = fresh(d.model, &d.doc, "wave_drift_direction");
        add_parameter(
            &mut d.doc,
            &d_name,
            fy.atan2(fx),
            "rad",
            "Direction the wave drift pushes towards, inertial frame",
        );
        let n_name = fresh(d.model, &d.doc, "wave_drift_moment");
        add_parameter(&mut d.doc, &n_name, n, "N m", "Mean wave drift yaw moment identified by asv diagnose");
        add_force(&mut d.forces, 0, format!("{f_name} * cos({d_name} - psi)"), "asv diagnose: wave drift");
        add_force(&mut d.forces, 1, format!("{f_name} * sin({d_name} - psi)"), "asv diagnose: wave drift");
        add_force(&mut d.forces, 2, n_name.clone(), "asv diagnose: wave drift");
        d.changes.push(format!("[[vehicle.force]] wave drift, parameters {f_name}, {d_name}, {n_name}"));
        if let Some(p) = peak {
            wave_note = format!(
                "# Waves: an oscillating force of {:.3} N / {:.3} N / {:.3} N m RMS (surge / sway / yaw) at\n# {:.2} rad/s (period {:.2} s) was also found. It is random, so no deterministic\n# term can predict it; the drift above is its mean. The learned residual or a\n# disturbance observer is the tool for the oscillation.\n",
                p.band_rms[0], p.band_rms[1], p.band_rms[2], p.omega, p.period
            );
        }
    }

    wave_note
}

/// Lag, delay and a second-order response's damping ratio, as the reserved
/// parameters; returns the header note.
fn patch_actuator_dynamics(d: &mut Draft<'_>) -> String {
    let mut dynamics_note = String::new();
    for (effect, pname, what) in [
        (Effect::ActuatorLag, LAG_PARAMETER, "first-order thrust time constant"),
        (Effect::InputDelay, DELAY_PARAMETER, "command transport delay"),
    ] {
        if let Some(t) = d.find(effect) {
            if d.model.spec.parameters.iter().any(|p| p.name == pname) {
                let mut inline = d.doc["parameters"][pname].as_inline_table().cloned().unwrap_or_default();
                inline.insert("default", sig4(t.theta[0]).into());
                d.doc["parameters"][pname] = value(inline);
            } else {
                add_parameter(
                    &mut d.doc,
                    pname,
                    t.theta[0],
                    "s",
                    &format!("Thruster {what} identified by asv diagnose"),
                );
            }
            d.changes.push(format!("parameters.{pname} = {} s", sig4(t.theta[0])));
            dynamics_note = "# Actuator dynamics: the spec has no typed term for them, so the identified\n# lag / delay are the reserved parameters actuator_lag / input_delay, which\n# asv diagnose replays; a generated solver sees them as runtime parameters only.\n".into();
        }
    }
    if let Some(t) = d.find(Effect::ActuatorLag).filter(|t| t.form == 1) {
        let pname = DAMPING_RATIO_PARAMETER;
        if d.model.spec.parameters.iter().any(|p| p.name == pname) {
            let mut inline = d.doc["parameters"][pname].as_inline_table().cloned().unwrap_or_default();
            inline.insert("default", sig4(t.theta[1]).into());
            d.doc["parameters"][pname] = value(inline);
        } else {
            add_parameter(
                &mut d.doc,
                pname,
                t.theta[1],
                "",
                "Damping ratio of the second-order thrust response identified by asv diagnose (actuator_lag is 1 / w_n)",
            );
        }
        d.changes.push(format!("parameters.{pname} = {} (second-order response)", sig4(t.theta[1])));
        dynamics_note.push_str("# The response is second order: actuator_damping_ratio is its damping ratio and\n# actuator_lag its time constant 1 / w_n; closed_loop::Compensated compensates a\n# first-order lag of actuator_lag only.\n");
    }

    dynamics_note
}

/// Appends the force terms as `[[vehicle.force]]` tables.
/// Cross-coupled and cross quadratic damping, thrust falling with speed, and
/// the unexplained structured terms, as `[[vehicle.force]]` terms.
fn patch_coupled(d: &mut Draft<'_>) {
    let [u, v, r] = d.relative.clone();
    if let Some(t) = d.find(Effect::CrossDamping) {
        let names = ["Y_r", "N_v"];
        for (i, (axis, factor)) in [(1, r.clone()), (2, v.clone())].into_iter().enumerate() {
            if t.active[i] {
                add_force(
                    &mut d.forces,
                    axis,
                    sum_of(&[(-t.theta[i], factor.to_string())]),
                    "cross-coupled linear damping (asv diagnose)",
                );
                d.changes.push(format!(
                    "{} = {} (cross-coupled linear damping, a [[vehicle.force]] term)",
                    names[i],
                    sig4(t.theta[i])
                ));
            }
        }
    }
    if let Some(t) = d.find(Effect::CrossQuadraticDamping) {
        let p = |a: &str, b: &str| format!("abs({a}) * {b}");
        let factors = [(1, p(&v, &r)), (1, p(&r, &v)), (2, p(&v, &r)), (2, p(&r, &v)), (1, p(&u, &v)), (2, p(&u, &r))];
        for (i, (axis, factor)) in factors.into_iter().enumerate() {
            if t.active[i] {
                add_force(
                    &mut d.forces,
                    axis,
                    sum_of(&[(-t.theta[i], factor.to_string())]),
                    "cross quadratic damping (asv diagnose)",
                );
                d.changes.push(format!(
                    "{} = {} (cross quadratic damping, a [[vehicle.force]] term)",
                    t.names[i],
                    sig4(t.theta[i])
                ));
            }
        }
    }
    if let Some(t) = d.find(Effect::ThrustSpeedLoss) {
        let inputs = d.delivered.clone();
        let b = &d.model.spec.thrust_matrix;
        for axis in 0..3 {
            let parts: Vec<(f64, String)> = (0..d.model.nu())
                .filter(|&k| t.active[k] && b[axis][k] != 0.0)
                .map(|k| {
                    let f = &inputs[k];
                    let factor =
                        if t.form == 1 { format!("{u} * sign({f}) * sqrt(abs({f}))") } else { format!("{u} * {f}") };
                    (-b[axis][k] * t.theta[k], factor)
                })
                .collect();
            add_force(&mut d.forces, axis, sum_of(&parts), "thrust falling with forward speed (asv diagnose)");
        }
        for k in (0..d.model.nu()).filter(|&k| t.active[k]) {
            d.changes.push(format!(
                "thruster {} loses thrust with forward speed: c{} = {} ({} form, [[vehicle.force]] terms)",
                k + 1,
                k + 1,
                sig4(t.theta[k]),
                t.form_name().unwrap_or("")
            ));
        }
    }
    if let Some(t) = d.find(Effect::Unexplained) {
        let inputs = d.delivered.clone();
        let vel = d.relative.clone();
        for (f, (c, _)) in
            crate::sparse::dictionary(d.model).iter().zip(t.theta.iter().zip(&t.active)).filter(|(_, (_, a))| **a)
        {
            add_force(
                &mut d.forces,
                f.axis,
                sum_of(&[(*c, f.expr(&vel, &inputs))]),
                "unexplained structured term (asv diagnose; no physics family)",
            );
            d.changes.push(format!(
                "{} {} (an unexplained structured term, a [[vehicle.force]] term)",
                f.name(),
                sig4(*c)
            ));
        }
    }
}

fn write_forces(d: &mut Draft<'_>) -> Result<(), PatchError> {
    if !d.forces.is_empty() {
        if d.doc["vehicle"].get("force").is_none() {
            d.doc["vehicle"]["force"] = Item::ArrayOfTables(ArrayOfTables::new());
        }
        let list = d.doc["vehicle"]["force"]
            .as_array_of_tables_mut()
            .ok_or(PatchError::Shape { key: "vehicle.force", expected: "an array of tables" })?;
        for (axis, expr, label) in d.forces.drain(..) {
            let mut t = Table::new();
            t.insert("axis", value(["surge", "sway", "yaw"][axis]));
            t.insert("expr", value(expr));
            t.insert("label", value(label));
            list.push(t);
        }
    }

    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_significant_digits() {
        assert_eq!(sig4(0.30001234), 0.3);
        assert_eq!(sig4(12.34567), 12.35);
        assert_eq!(sig4(-0.0012344), -0.001234);
        assert_eq!(sig4(98765.0), 98770.0);
    }
}
