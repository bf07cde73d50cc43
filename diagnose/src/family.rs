//! The library of candidate physics: what a marine engineer would suspect when
//! a model and a vessel disagree, each as a parameterised change of the
//! model's force balance.
//!
//! A candidate explanation is a set of [`Term`]s. Its prediction for one
//! sampling interval is the acceleration the *changed* model gives at the
//! interval's midpoint state with the interval's delivered thrust:
//!
//! ```text
//! (M + dM) nu_dot = F(q, nu_r, T(f)) + dB T(f) - C_dM(nu_r) nu_r - dD nu_r - Dq |nu_r| nu_r + tau_wind + tau_drift
//! ```
//!
//! where `F` is the spec's own body force (thrust, Coriolis, damping and its
//! `[[vehicle.force]]` terms) evaluated through the code generator's graph,
//! `nu_r` the velocity relative to a current, and `T` the actuator chain
//! (delay, saturation, dead-zone, efficiency, lag). Predicting the acceleration
//! rather than subtracting `dM` times the measured acceleration keeps the
//! measurement noise out of the regressors, so noise alone never looks like an
//! inertia error.

use crate::data::Data;
use crate::model::{ActuatorChain, Shift, Thruster, VesselModel};

/// A family of missing physics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Effect {
    /// Drag growing with the square of the speed.
    QuadraticDamping,
    /// Wrong linear damping coefficients.
    LinearDampingError,
    /// Wrong mass or moment of inertia (diagonal).
    InertiaError,
    /// Sway-yaw added-mass coupling (`m23 = m32`).
    AddedMassCoupling,
    /// A water current, through the relative velocity.
    Current,
    /// Wind: force and moment from the relative wind.
    Wind,
    /// Waves: oscillatory forcing and a mean drift force.
    Waves,
    /// Thrusters delivering less than commanded.
    ThrusterEfficiency,
    /// Small commands give no thrust.
    ThrusterDeadzone,
    /// Large commands are clipped.
    ThrusterSaturation,
    /// Thrust follows the command with a first-order lag.
    ActuatorLag,
    /// Commands take effect late.
    InputDelay,
    /// Thrusters placed or turned elsewhere than modelled: the arms `a`, `b`
    /// of the paper's layout, or each thruster's angle and position (or its
    /// column of the thrust matrix) for a matrix layout.
    ThrusterGeometry,
    /// Reverse thrust weaker (or stronger) than forward thrust for the same command.
    ThrusterAsymmetry,
    /// Off-diagonal linear damping: sway from yaw rate (`Y_r`), yaw from sway (`N_v`).
    CrossDamping,
    /// Cross quadratic damping of the standard marine-craft models:
    /// `|v| r`, `|r| v` in sway and yaw, and the speed-dependent `|u| v`, `|u| r`.
    CrossQuadraticDamping,
    /// Thrust falling with forward speed, per thruster: thrust deduction
    /// `T (1 - c u)` or the advance-ratio form `T - c u sign(T) sqrt(|T|)`.
    ThrustSpeedLoss,
    /// Not a physics family: the sparse regression over a dictionary of
    /// velocity and thrust products ([`crate::sparse`]) that is reported when
    /// it explains the residual better than every family. Never a candidate
    /// of the selection.
    Unexplained,
}

/// Seconds between the knots of the slowly varying current: its velocity is
/// piecewise linear in time between equally spaced knots about this far apart
/// ([`current_knots`]), so that a current with the paper's 50 s correlation
/// time is followed on a recording of any length.
pub const CURRENT_KNOT_SECONDS: f64 = 36.0;

/// The fewest knots of the slowly varying current (a 180 s recording's).
pub const CURRENT_MIN_KNOTS: usize = 6;

/// Knots of the slowly varying current on a recording of `seconds`: one per
/// [`CURRENT_KNOT_SECONDS`], at least [`CURRENT_MIN_KNOTS`].
pub fn current_knots(seconds: f64) -> usize {
    ((seconds / CURRENT_KNOT_SECONDS).round().max(0.0) as usize).max(CURRENT_MIN_KNOTS - 1) + 1
}

/// Names of the varying current's parameters with `knots` knots: the x
/// velocities at the knots, then the y velocities.
pub fn current_varying_names(knots: usize) -> Vec<String> {
    ["x", "y"].iter().flat_map(|c| (0..knots).map(move |j| format!("velocity_{c}_{j}"))).collect()
}

impl Effect {
    /// Every family, in the order they are reported.
    pub const ALL: [Effect; 17] = [
        Effect::QuadraticDamping,
        Effect::LinearDampingError,
        Effect::InertiaError,
        Effect::AddedMassCoupling,
        Effect::Current,
        Effect::Wind,
        Effect::Waves,
        Effect::ThrusterEfficiency,
        Effect::ThrusterDeadzone,
        Effect::ThrusterSaturation,
        Effect::ActuatorLag,
        Effect::InputDelay,
        Effect::ThrusterGeometry,
        Effect::ThrusterAsymmetry,
        Effect::CrossDamping,
        Effect::CrossQuadraticDamping,
        Effect::ThrustSpeedLoss,
    ];

    /// The id used in reports and JSON.
    pub fn id(self) -> &'static str {
        match self {
            Effect::QuadraticDamping => "quadratic_damping",
            Effect::LinearDampingError => "linear_damping_error",
            Effect::InertiaError => "inertia_error",
            Effect::AddedMassCoupling => "added_mass_coupling",
            Effect::Current => "current",
            Effect::Wind => "wind",
            Effect::Waves => "waves",
            Effect::ThrusterEfficiency => "thruster_efficiency",
            Effect::ThrusterDeadzone => "thruster_deadzone",
            Effect::ThrusterSaturation => "thruster_saturation",
            Effect::ActuatorLag => "actuator_lag",
            Effect::InputDelay => "input_delay",
            Effect::ThrusterGeometry => "thruster_geometry",
            Effect::ThrusterAsymmetry => "thruster_asymmetry",
            Effect::CrossDamping => "cross_damping",
            Effect::CrossQuadraticDamping => "cross_quadratic_damping",
            Effect::ThrustSpeedLoss => "thrust_speed_loss",
            Effect::Unexplained => "unexplained_terms",
        }
    }

    /// The forms the family takes, by name; the first is the default. Empty
    /// for families with one form. The selection fits each and keeps the best.
    pub fn forms(self) -> &'static [&'static str] {
        match self {
            Effect::ThrusterDeadzone => &["cut", "band"],
            Effect::ThrusterSaturation => &["hard", "smooth"],
            Effect::ThrusterAsymmetry => &["common", "per_thruster"],
            Effect::Current => &["constant", "varying"],
            Effect::ActuatorLag => &["first_order", "second_order"],
            Effect::ThrustSpeedLoss => &["deduction", "advance"],
            Effect::ThrusterEfficiency => &["constant", "step"],
            Effect::LinearDampingError => &["constant", "trend"],
            _ => &[],
        }
    }

    /// The name of form `form`, `None` for a family with one form.
    pub fn form_name(self, form: usize) -> Option<&'static str> {
        self.forms().get(form).copied()
    }

    /// Names of the internal parameters of form `form` on `model`, as
    /// reported (the per-thruster families have one or more per thruster).
    pub fn parameter_names_of(self, form: usize, model: &VesselModel) -> Vec<String> {
        let per_thruster = |prefix: &str| (1..=model.nu()).map(|k| format!("{prefix}{k}")).collect();
        match (self, form) {
            (Effect::Current, 1) => current_varying_names(CURRENT_MIN_KNOTS),
            (Effect::ActuatorLag, 1) => vec!["time_constant".into(), "damping_ratio".into()],
            (Effect::ThrusterAsymmetry, 1) => per_thruster("r"),
            (Effect::ThrusterEfficiency, 1) => {
                let mut n: Vec<String> = per_thruster("f");
                n.extend((1..=model.nu()).map(|k| format!("f{k}_after")));
                n.push("t_change".into());
                n
            }
            (Effect::LinearDampingError, 1) => {
                ["X_u", "Y_v", "N_r", "X_u_rate", "Y_v_rate", "N_r_rate"].iter().map(|n| n.to_string()).collect()
            }
            (Effect::ThrusterEfficiency, _) => per_thruster("f"),
            (Effect::ThrustSpeedLoss, _) => per_thruster("c"),
            (Effect::Unexplained, _) => crate::sparse::dictionary(model).iter().map(|f| f.name()).collect(),
            (Effect::ThrusterGeometry, _) => geometry_slots(model).iter().map(|s| s.name()).collect(),
            _ => self.parameter_names().iter().map(|n| n.to_string()).collect(),
        }
    }

    /// The family with this id.
    pub fn from_id(id: &str) -> Option<Effect> {
        Effect::ALL.into_iter().chain([Effect::Unexplained]).find(|e| e.id() == id)
    }

    /// Names of the internal parameters of the default form on the paper's
    /// four thrusters, as reported ([`Effect::parameter_names_of`] for any model).
    pub fn parameter_names(self) -> &'static [&'static str] {
        match self {
            Effect::QuadraticDamping => &["X_|u|u", "Y_|v|v", "N_|r|r"],
            Effect::LinearDampingError => &["X_u", "Y_v", "N_r"],
            Effect::InertiaError => &["m11", "m22", "m33"],
            Effect::AddedMassCoupling => &["m23"],
            Effect::Current => &["velocity_x", "velocity_y"],
            Effect::Wind => &["speed", "direction", "X_wind", "Y_wind", "N_wind"],
            Effect::Waves => &["drift_x", "drift_y", "drift_moment"],
            Effect::ThrusterEfficiency => &["f1", "f2", "f3", "f4"],
            Effect::ThrusterDeadzone => &["deadzone"],
            Effect::ThrusterSaturation => &["saturation"],
            Effect::ActuatorLag => &["time_constant"],
            Effect::InputDelay => &["delay"],
            Effect::ThrusterGeometry => &["a", "b"],
            Effect::ThrusterAsymmetry => &["reverse_ratio"],
            Effect::CrossDamping => &["Y_r", "N_v"],
            Effect::CrossQuadraticDamping => &["Y_|v|r", "Y_|r|v", "N_|v|r", "N_|r|v", "Y_|u|v", "N_|u|r"],
            Effect::ThrustSpeedLoss => &["c1", "c2", "c3", "c4"],
            Effect::Unexplained => &[],
        }
    }

    /// Whether the family is a hull change (mass, damping), which a wrong
    /// actuator or environment form can fake.
    pub fn is_hull(self) -> bool {
        matches!(
            self,
            Effect::InertiaError
                | Effect::LinearDampingError
                | Effect::QuadraticDamping
                | Effect::AddedMassCoupling
                | Effect::CrossDamping
                | Effect::CrossQuadraticDamping
        )
    }

    /// Whether the family is an actuator or environment effect, whose wrong
    /// form hull changes can compensate (see [`crate::fit::Problem::check_compensation`]).
    pub fn is_external(self) -> bool {
        self.is_actuator() || matches!(self, Effect::Current | Effect::Wind | Effect::Waves | Effect::ThrustSpeedLoss)
    }

    /// Whether a sparse regression over the dictionary of [`crate::sparse`]
    /// can stand in for the family (its force is a sum of dictionary terms):
    /// the families a structured residual outside the library can fake.
    pub fn is_representable(self) -> bool {
        self.is_hull()
            || matches!(self, Effect::ThrusterEfficiency | Effect::ThrusterAsymmetry | Effect::ThrustSpeedLoss)
    }

    /// Whether the family is a candidate of the selection (all but [`Effect::Unexplained`]).
    pub fn is_candidate(self) -> bool {
        self != Effect::Unexplained
    }

    /// Whether the family changes the thrust the model sees.
    pub fn is_actuator(self) -> bool {
        matches!(
            self,
            Effect::ThrusterEfficiency
                | Effect::ThrusterDeadzone
                | Effect::ThrusterSaturation
                | Effect::ActuatorLag
                | Effect::InputDelay
                | Effect::ThrusterAsymmetry
        )
    }

    /// Whether the family can apply to `model` (every family applies to every
    /// thruster layout: the geometry family takes the layout's own form).
    pub fn applies_to(self, _model: &VesselModel) -> bool {
        true
    }

    /// Whether the family has parameters per thruster (whose identifiability
    /// from the recording is checked before they are fitted).
    pub fn is_per_thruster(self) -> bool {
        matches!(
            self,
            Effect::ThrusterEfficiency | Effect::ThrusterGeometry | Effect::ThrusterAsymmetry | Effect::ThrustSpeedLoss
        )
    }

    /// Whether parameters of this family are pruned one by one when
    /// insignificant (per-axis and per-thruster families).
    pub fn prunes_parameters(self) -> bool {
        matches!(
            self,
            Effect::QuadraticDamping
                | Effect::LinearDampingError
                | Effect::InertiaError
                | Effect::ThrusterEfficiency
                | Effect::ThrusterGeometry
                | Effect::ThrusterAsymmetry
                | Effect::CrossDamping
                | Effect::CrossQuadraticDamping
                | Effect::ThrustSpeedLoss
                | Effect::Unexplained
        )
    }

    /// Whether parameter `i` of form `form` is pruned when insignificant (the
    /// time of a step is not: it goes with the step's values).
    pub fn prunable(self, form: usize, i: usize, model: &VesselModel) -> bool {
        !(self == Effect::ThrusterEfficiency && form == 1 && i == 2 * model.nu())
    }
}

/// One family in a candidate explanation, with its parameter values.
#[derive(Clone, Debug, PartialEq)]
pub struct Term {
    /// Which family.
    pub effect: Effect,
    /// Parameter values, see [`Effect::parameter_names_of`]. Damping and inertia
    /// parameters are absolute values (model plus correction).
    pub theta: Vec<f64>,
    /// Which parameters are fitted; the others stay at their neutral value.
    pub active: Vec<bool>,
    /// Which of [`Effect::forms`] (0 for a family with one form).
    pub form: usize,
    /// Parameter names, see [`Effect::parameter_names_of`].
    pub names: Vec<String>,
    /// What cannot be told from the forces: `(thruster, why)`, e.g. the
    /// position of a thruster along its own thrust line (see
    /// [`crate::model::Thruster`]), or a parameter the recording does not
    /// excite. Reported with the finding, never given a value.
    pub notes: Vec<(Option<usize>, String)>,
    /// Parameters found not identifiable from the recording: never fitted
    /// (re-pruning does not give them back).
    pub unidentified: Vec<usize>,
}

impl Term {
    /// The family's default form at its neutral values (the unchanged model),
    /// every parameter active.
    pub fn neutral(effect: Effect, model: &VesselModel) -> Term {
        Term::neutral_form(effect, 0, model)
    }

    /// Form `form` of the family at its neutral values, every parameter active.
    pub fn neutral_form(effect: Effect, form: usize, model: &VesselModel) -> Term {
        let m = model.mass();
        let d = model.spec.damping;
        let dq = model.spec.damping_quadratic;
        let theta = match effect {
            Effect::QuadraticDamping => dq.to_vec(),
            Effect::LinearDampingError => d.to_vec(),
            Effect::InertiaError => vec![m[0][0], m[1][1], m[2][2]],
            Effect::AddedMassCoupling => vec![m[1][2]],
            Effect::Current => vec![0.0, 0.0],
            Effect::Wind => vec![5.0, 0.0, 0.0, 0.0, 0.0],
            Effect::Waves => vec![0.0, 0.0, 0.0],
            Effect::ThrusterEfficiency => vec![1.0; model.nu()],
            Effect::ThrusterDeadzone => vec![0.0],
            Effect::ThrusterSaturation => vec![1e3],
            Effect::ActuatorLag => vec![model.actuators.lag],
            Effect::InputDelay => vec![model.actuators.delay],
            Effect::ThrusterGeometry => match model.paper_arms() {
                Some((a, b)) => vec![a, b],
                None => vec![0.0; geometry_slots(model).len()],
            },
            Effect::ThrusterAsymmetry => vec![1.0],
            Effect::CrossDamping => vec![0.0; 2],
            Effect::CrossQuadraticDamping => vec![0.0; 6],
            Effect::ThrustSpeedLoss => vec![0.0; model.nu()],
            Effect::Unexplained => vec![0.0; crate::sparse::dictionary(model).len()],
        };
        let theta = match (effect, form) {
            (Effect::Current, 1) => vec![0.0; 2 * CURRENT_MIN_KNOTS],
            (Effect::ActuatorLag, 1) => vec![theta[0], model.actuators.damping_ratio.unwrap_or(1.0)],
            (Effect::ThrusterAsymmetry, 1) => vec![1.0; model.nu()],
            (Effect::ThrusterEfficiency, 1) => {
                let mut t = vec![1.0; 2 * model.nu()];
                t.push(0.0);
                t
            }
            (Effect::LinearDampingError, 1) => vec![d[0], d[1], d[2], 0.0, 0.0, 0.0],
            _ => theta,
        };
        let active = vec![true; theta.len()];
        let names = effect.parameter_names_of(form, model);
        let notes = if effect == Effect::ThrusterGeometry { geometry_notes(model) } else { Vec::new() };
        Term { effect, theta, active, form, names, notes, unidentified: Vec::new() }
    }

    /// The value parameter `i` of form `form` takes when it is not fitted.
    pub fn neutral_value(effect: Effect, form: usize, model: &VesselModel, i: usize) -> f64 {
        if (effect, form) == (Effect::Current, 1) {
            // No current at any knot, however many the recording has.
            return 0.0;
        }
        Term::neutral_form(effect, form, model).theta[i]
    }

    /// The name of the term's form, `None` for a family with one form.
    pub fn form_name(&self) -> Option<&'static str> {
        self.effect.form_name(self.form)
    }

    /// Names of the term's parameters.
    pub fn parameter_names(&self) -> &[String] {
        &self.names
    }

    /// The thruster parameter `i` belongs to, for the per-thruster families.
    pub fn thruster_of(&self, i: usize, model: &VesselModel) -> Option<usize> {
        match (self.effect, self.form) {
            (Effect::ThrusterEfficiency, _) | (Effect::ThrusterAsymmetry, 1) | (Effect::ThrustSpeedLoss, _) => {
                (i < 2 * model.nu()).then_some(i % model.nu())
            }
            (Effect::ThrusterGeometry, _) => geometry_slots(model).get(i).and_then(|s| s.thruster),
            _ => None,
        }
    }

    /// The notes that concern what was found: those about a thruster with a
    /// fitted parameter, and every finding about the recording.
    pub fn relevant_notes(&self, model: &VesselModel) -> Vec<String> {
        let fitted: Vec<usize> =
            (0..self.theta.len()).filter(|&i| self.active[i]).filter_map(|i| self.thruster_of(i, model)).collect();
        self.notes.iter().filter(|(k, _)| k.is_none_or(|k| fitted.contains(&k))).map(|(_, why)| why.clone()).collect()
    }

    /// Number of fitted parameters.
    pub fn dof(&self) -> usize {
        self.active.iter().filter(|a| **a).count()
    }
}

/// Bounds that keep every parameter physical, `(lower, upper)`.
pub fn bounds(effect: Effect, i: usize, model: &VesselModel) -> (f64, f64) {
    let m = model.mass();
    match effect {
        Effect::QuadraticDamping => (0.0, 1e3),
        Effect::LinearDampingError => (0.0, 1e3),
        Effect::InertiaError => (0.05 * m[i][i], 20.0 * m[i][i]),
        Effect::AddedMassCoupling => {
            let limit = 0.95 * (m[1][1] * m[2][2]).sqrt();
            (-limit, limit)
        }
        Effect::Current => (-2.0, 2.0),
        // Speed within what a small craft operates in; head and beam wind push
        // downwind (X, Y >= 0), which also fixes the direction's half-turn
        // ambiguity of the yaw term.
        Effect::Wind => match i {
            0 => (0.5, 25.0),
            1 => (-1e3, 1e3),
            2 | 3 => (0.0, 1e3),
            _ => (-1e3, 1e3),
        },
        Effect::Waves => (-1e3, 1e3),
        Effect::ThrusterEfficiency => (0.02, 3.0),
        // The paper's 20 N and 0.05-1000 N at its 6 N bound, scaled to the vessel's.
        Effect::ThrusterDeadzone => (0.0, 20.0 * model.thrust_scale()),
        Effect::ThrusterSaturation => (0.05 * model.thrust_scale(), 1e3 * model.thrust_scale()),
        Effect::ActuatorLag => (0.0, 3.0),
        Effect::InputDelay => (0.0, 3.0),
        Effect::ThrusterGeometry => (0.0, 10.0),
        Effect::ThrusterAsymmetry => (0.1, 3.0),
        Effect::CrossDamping => {
            let s = 3.0 * (model.spec.damping[1] * model.spec.damping[2]).sqrt().max(1e-3);
            (-s, s)
        }
        Effect::CrossQuadraticDamping | Effect::Unexplained => (-1e6, 1e6),
        Effect::ThrustSpeedLoss => (-3.0, 3.0),
    }
}

/// Projects `term` onto the constraints that tie its parameters together
/// (the per-parameter ones are [`term_bounds`]): a wind's beam force at
/// least its head force, `Y_wind >= X_wind`. Any hull longer than it is wide
/// shows the wind more lateral than frontal area, and beam-wind coefficients
/// are no smaller than head-wind ones (Blendermann's and Isherwood's data), so
/// a beam wind pushes harder. Without it, a half-turned wind direction with
/// `X > Y` plus a wave drift that cancels the difference fits as well as the
/// truth: the heading-independent part of the wind is the same force as a
/// drift, and only the
/// anisotropic part `Y - X` fixes the direction. The projection is the
/// Euclidean one onto the half-plane: both set to their mean.
pub fn project_joint(term: &mut Term) {
    if term.effect == Effect::Wind && term.theta[2] > term.theta[3] {
        let m = 0.5 * (term.theta[2] + term.theta[3]);
        term.theta[2] = m;
        term.theta[3] = m;
    }
}

/// Bounds of parameter `i` of `term` (form-aware).
pub fn term_bounds(term: &Term, i: usize, model: &VesselModel) -> (f64, f64) {
    if term.effect == Effect::ThrusterGeometry && model.paper_arms().is_none() {
        // A turn of up to about 35 degrees, a shift of up to 3 m, a column
        // entry off by up to 10 (N per N, or m).
        return match geometry_slots(model).get(i).map(|s| s.kind) {
            Some(SlotKind::Angle) => (-0.6, 0.6),
            Some(SlotKind::Shift(_)) => (-3.0, 3.0),
            _ => (-10.0, 10.0),
        };
    }
    match (term.effect, term.form, i) {
        (Effect::ActuatorLag, 1, 1) => (0.2, 3.0),
        (Effect::ThrusterEfficiency, 1, i) if i == 2 * model.nu() => (-1e6, 1e6),
        (Effect::ThrusterEfficiency, 1, _) => bounds(term.effect, 0, model),
        (Effect::LinearDampingError, 1, i) if i >= 3 => (-1e3, 1e3),
        (Effect::LinearDampingError, 1, i) => bounds(term.effect, i, model),
        (Effect::ThrustSpeedLoss, 1, _) => (-30.0, 30.0),
        (Effect::ThrustSpeedLoss, _, _) | (Effect::Unexplained, _, _) => bounds(term.effect, 0, model),
        (Effect::Current, _, _) | (Effect::ThrusterAsymmetry, _, _) | (Effect::ActuatorLag, _, _) => {
            bounds(term.effect, 0, model)
        }
        (e, _, i) => bounds(e, i, model),
    }
}

/// The current velocity (inertial `[x, y]`) a current term implies at
/// interval `k` of `n`: constant, or piecewise linear between its knots.
pub fn current_at(term: &Term, k: usize, n: usize) -> [f64; 2] {
    if term.form != 1 {
        return [term.theta[0], term.theta[1]];
    }
    let knots = term.theta.len() / 2;
    let x = k as f64 / (n.max(2) - 1) as f64 * (knots - 1) as f64;
    let j = (x.floor() as usize).min(knots - 2);
    let a = x - j as f64;
    let knot = |c: usize, j: usize| term.theta[c * knots + j];
    [(1.0 - a) * knot(0, j) + a * knot(0, j + 1), (1.0 - a) * knot(1, j) + a * knot(1, j + 1)]
}

/// Everything a prediction needs that does not depend on the candidate.
#[derive(Clone, Debug)]
pub struct Context<'a> {
    /// The model under diagnosis.
    pub model: &'a VesselModel,
    /// The recording.
    pub data: &'a Data,
    /// Thrust the model's own actuator chain delivers, per interval.
    pub base_thrust: Vec<Vec<f64>>,
    /// The model's body force `F` at each midpoint with that thrust.
    pub base_force: Vec<[f64; 3]>,
    /// The measured residual force `M a_meas - F`, per interval (not smoothed).
    pub residual: Vec<[f64; 3]>,
}

impl<'a> Context<'a> {
    /// Replays `data` through `model`.
    pub fn new(model: &'a VesselModel, data: &'a Data) -> Context<'a> {
        let base_thrust = model.actuators.delivered(&data.f[..data.intervals()], data.dt);
        let base_force: Vec<[f64; 3]> =
            (0..data.intervals()).map(|k| model.body_force(&data.mid[k], &base_thrust[k])).collect();
        let m = model.mass();
        let residual = (0..data.intervals())
            .map(|k| std::array::from_fn(|i| (0..3).map(|j| m[i][j] * data.acc[k][j]).sum::<f64>() - base_force[k][i]))
            .collect();
        Context { model, data, base_thrust, base_force, residual }
    }

    /// The change in predicted body force `M (nu_dot_candidate - nu_dot_model)`
    /// that `terms` make, per interval: what the fit matches to [`Context::residual`].
    pub fn predict(&self, terms: &[Term]) -> Vec<[f64; 3]> {
        let model = self.model;
        let n = self.data.intervals();
        let find = |e: Effect| terms.iter().find(|t| t.effect == e);
        let chain = chain_of(terms, model);
        let actuators_changed = terms.iter().any(|t| t.effect.is_actuator());
        let mut thrust: std::borrow::Cow<[Vec<f64>]> = if actuators_changed {
            chain.delivered(&self.data.f[..n], self.data.dt).into()
        } else {
            self.base_thrust.as_slice().into()
        };
        let dt = self.data.dt;
        let t_mid = |k: usize| self.data.t[k] + 0.5 * dt;
        // A thruster efficiency that steps at `t_change`: the thrust after it
        // scaled by `after / before` (the interval the step falls in, in part).
        if let Some(t) = find(Effect::ThrusterEfficiency).filter(|t| t.form == 1) {
            let nu = model.nu();
            let at = t.theta[2 * nu];
            let thrust = thrust.to_mut();
            for (k, f) in thrust.iter_mut().enumerate() {
                let w = ((t_mid(k) + 0.5 * dt - at) / dt).clamp(0.0, 1.0);
                if w > 0.0 {
                    for j in 0..nu {
                        f[j] *= 1.0 + w * (t.theta[nu + j] / t.theta[j].max(1e-9) - 1.0);
                    }
                }
            }
        }
        let m = model.mass();
        let mut dm = [[0.0; 3]; 3];
        if let Some(t) = find(Effect::InertiaError) {
            for i in 0..3 {
                dm[i][i] = t.theta[i] - m[i][i];
            }
        }
        if let Some(t) = find(Effect::AddedMassCoupling) {
            dm[1][2] = t.theta[0] - m[1][2];
            dm[2][1] = t.theta[0] - m[2][1];
        }
        let inertia_changed = dm.iter().flatten().any(|x| *x != 0.0);
        let solve = if inertia_changed {
            let mut mt = m;
            for i in 0..3 {
                for j in 0..3 {
                    mt[i][j] += dm[i][j];
                }
            }
            // M (M + dM)^-1, applied to the changed force.
            let inv = codegen::numerics::try_inverse3(&mt).unwrap_or(codegen::model::inverse3(&m));
            let mut p = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    p[i][j] = (0..3).map(|k| m[i][k] * inv[k][j]).sum();
                }
            }
            Some(p)
        } else {
            None
        };
        let ddamp = find(Effect::LinearDampingError).map(|t| {
            let d = model.spec.damping;
            [t.theta[0] - d[0], t.theta[1] - d[1], t.theta[2] - d[2]]
        });
        // A trend: the values are those at the recording's end, the rates per second.
        let t_end = self.data.t[n];
        let drate =
            find(Effect::LinearDampingError).filter(|t| t.form == 1).map(|t| [t.theta[3], t.theta[4], t.theta[5]]);
        let cross = find(Effect::CrossDamping).map(|t| [t.theta[0], t.theta[1]]);
        let cross_quad = find(Effect::CrossQuadraticDamping).map(|t| t.theta.clone());
        let speed_loss = find(Effect::ThrustSpeedLoss);
        let b = &model.spec.thrust_matrix;
        let unexplained = find(Effect::Unexplained).map(|t| {
            let dict = crate::sparse::dictionary(model);
            dict.into_iter()
                .zip(&t.theta)
                .zip(&t.active)
                .filter(|(_, a)| **a)
                .map(|((f, c), _)| (f, *c))
                .collect::<Vec<_>>()
        });
        let dquad = find(Effect::QuadraticDamping).map(|t| {
            let d = model.spec.damping_quadratic;
            [t.theta[0] - d[0], t.theta[1] - d[1], t.theta[2] - d[2]]
        });
        let current = find(Effect::Current);
        let wind = find(Effect::Wind).map(|t| t.theta.clone());
        let drift = find(Effect::Waves).map(|t| [t.theta[0], t.theta[1], t.theta[2]]);
        let geometry = find(Effect::ThrusterGeometry)
            .and_then(|t| model.paper_arms().map(|(a, b)| [t.theta[0] - a, t.theta[1] - b]));
        // A matrix layout's geometry: each thruster's column change.
        let columns = find(Effect::ThrusterGeometry)
            .filter(|_| model.paper_arms().is_none())
            .map(|t| column_changes(model, &t.theta));
        let through_model = actuators_changed || current.is_some();

        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let q = &self.data.mid[k];
            let (s, c) = q[2].sin_cos();
            let mut nr = [q[3], q[4], q[5]];
            if let Some(t) = current {
                let [cx, cy] = current_at(t, k, n);
                nr[0] -= c * cx + s * cy;
                nr[1] -= -s * cx + c * cy;
            }
            let mut force = self.base_force[k];
            if through_model {
                let qr = [q[0], q[1], q[2], nr[0], nr[1], nr[2]];
                force = model.body_force(&qr, &thrust[k]);
            }
            if let Some([da, db]) = geometry {
                let f = &thrust[k];
                force[2] += 0.5 * da * (f[0] - f[1]) + 0.5 * db * (f[2] - f[3]);
            }
            if let Some(dc) = &columns {
                for (j, d) in dc.iter().enumerate() {
                    for i in 0..3 {
                        force[i] += d[i] * thrust[k][j];
                    }
                }
            }
            if inertia_changed {
                let pu = dm[0][0] * nr[0] + dm[0][1] * nr[1] + dm[0][2] * nr[2];
                let pv = dm[1][0] * nr[0] + dm[1][1] * nr[1] + dm[1][2] * nr[2];
                force[0] += pv * nr[2];
                force[1] -= pu * nr[2];
                force[2] -= pv * nr[0] - pu * nr[1];
            }
            if let Some(dd) = ddamp {
                let tr = drate.map_or([0.0; 3], |r| r.map(|x| x * (t_mid(k) - t_end)));
                for i in 0..3 {
                    force[i] -= (dd[i] + tr[i]) * nr[i];
                }
            }
            if let Some([yr, nv]) = cross {
                force[1] -= yr * nr[2];
                force[2] -= nv * nr[1];
            }
            if let Some(c) = &cross_quad {
                let (au, av, ar) = (nr[0].abs(), nr[1].abs(), nr[2].abs());
                force[1] -= c[0] * av * nr[2] + c[1] * ar * nr[1] + c[4] * au * nr[1];
                force[2] -= c[2] * av * nr[2] + c[3] * ar * nr[1] + c[5] * au * nr[2];
            }
            if let Some(t) = speed_loss {
                for (j, &f) in thrust[k].iter().enumerate() {
                    let loss = if t.form == 1 { f.signum() * f.abs().sqrt() } else { f } * t.theta[j] * nr[0];
                    for i in 0..3 {
                        force[i] -= b[i][j] * loss;
                    }
                }
            }
            if let Some(u) = &unexplained {
                for (feature, c) in u {
                    force[feature.axis] += c * feature.value(&nr, &thrust[k]);
                }
            }
            if let Some(dq) = dquad {
                for i in 0..3 {
                    force[i] -= dq[i] * nr[i].abs() * nr[i];
                }
            }
            if let Some(w) = &wind {
                let tau = wind_force(w, q[2], q[3], q[4]);
                for i in 0..3 {
                    force[i] += tau[i];
                }
            }
            if let Some([fx, fy, fn_]) = drift {
                force[0] += c * fx + s * fy;
                force[1] += -s * fx + c * fy;
                force[2] += fn_;
            }
            let force = match &solve {
                Some(p) => std::array::from_fn(|i| (0..3).map(|j| p[i][j] * force[j]).sum::<f64>()),
                None => force,
            };
            out.push(std::array::from_fn(|i| force[i] - self.base_force[k][i]));
        }
        out
    }
}

/// Wind force and moment for wind parameters `[speed, direction, X, Y, N]`:
/// `X, Y, N` are the largest force and moment the wind exerts at `speed` on a
/// vessel at rest (head, beam and quartering wind), scaled by the square of the
/// relative wind speed as eq. 26-29 do.
pub fn wind_force(w: &[f64], psi: f64, u: f64, v: f64) -> [f64; 3] {
    let (speed, direction) = (w[0], w[1]);
    let a = direction - psi;
    let (urw, vrw) = (speed * a.cos() - u, speed * a.sin() - v);
    let vr = (urw * urw + vrw * vrw).sqrt();
    let scale = 1.0 / (speed * speed);
    // |V|^2 cos(gamma) = |V| u_rw, |V|^2 sin(gamma) = |V| v_rw, |V|^2 sin(2 gamma) = 2 u_rw v_rw.
    [w[2] * scale * vr * urw, w[3] * scale * vr * vrw, w[4] * scale * 2.0 * urw * vrw]
}

/// The actuator chain a candidate implies on top of the model's.
pub fn chain_of(terms: &[Term], model: &VesselModel) -> ActuatorChain {
    let mut chain = model.actuators.clone();
    for t in terms {
        match t.effect {
            Effect::ThrusterEfficiency => chain.efficiency = t.theta[..model.nu()].to_vec(),
            Effect::ThrusterDeadzone => {
                chain.deadzone = t.theta[0];
                chain.deadzone_band = t.form == 1;
            }
            Effect::ThrusterSaturation => {
                chain.saturation = t.theta[0];
                chain.saturation_smooth = t.form == 1;
            }
            Effect::ActuatorLag => {
                chain.lag = t.theta[0];
                chain.damping_ratio = (t.form == 1).then(|| t.theta[1]);
            }
            Effect::ThrusterAsymmetry => {
                chain.reverse = (0..model.nu()).map(|k| t.theta[if t.form == 1 { k } else { 0 }]).collect();
            }
            Effect::InputDelay => chain.delay = t.theta[0],
            _ => {}
        }
    }
    chain
}

/// What one parameter of a matrix layout's geometry family moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SlotKind {
    /// The paper's arm `a` (0) or `b` (1).
    Arm(usize),
    /// A placed thruster's angle, rad.
    Angle,
    /// A placed thruster's identifiable position coordinate, m.
    Shift(Shift),
    /// One entry (row 0, 1, 2: surge, sway, yaw) of a column of another form.
    Entry(usize),
}

/// One parameter of the geometry family.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slot {
    /// The thruster (none for the paper's arms, which move two thrusters each).
    pub thruster: Option<usize>,
    /// What it moves.
    pub kind: SlotKind,
}

impl Slot {
    /// The reported name: `a`, `b`; `angle3`, `dy3` (`dx3`, `dn3`); `B_yaw3`.
    pub fn name(&self) -> String {
        let k = self.thruster.map_or(0, |k| k + 1);
        match self.kind {
            SlotKind::Arm(0) => "a".into(),
            SlotKind::Arm(_) => "b".into(),
            SlotKind::Angle => format!("angle{k}"),
            SlotKind::Shift(Shift::X) => format!("dx{k}"),
            SlotKind::Shift(Shift::Y) => format!("dy{k}"),
            SlotKind::Shift(Shift::Normal) => format!("dn{k}"),
            SlotKind::Entry(row) => format!("B_{}{k}", ["surge", "sway", "yaw"][row]),
        }
    }
}

/// The geometry family's parameters on `model`, in order: the arms `a`, `b`
/// of the paper's layout; for a matrix, per thruster its angle error and its
/// one identifiable position error when its column is a unit force at an
/// angle (see [`crate::model::Thruster`]), else the errors of its three
/// column entries.
pub fn geometry_slots(model: &VesselModel) -> Vec<Slot> {
    if model.paper_arms().is_some() {
        return vec![Slot { thruster: None, kind: SlotKind::Arm(0) }, Slot { thruster: None, kind: SlotKind::Arm(1) }];
    }
    let mut out = Vec::new();
    for (k, t) in model.thrusters.iter().enumerate() {
        match &t.placement {
            Some(p) => {
                out.push(Slot { thruster: Some(k), kind: SlotKind::Angle });
                out.push(Slot { thruster: Some(k), kind: SlotKind::Shift(p.shift) });
            }
            None => out.extend((0..3).map(|row| Slot { thruster: Some(k), kind: SlotKind::Entry(row) })),
        }
    }
    out
}

/// The change of each thruster's column that geometry parameters `theta`
/// (see [`geometry_slots`]) make on a matrix layout.
pub fn column_changes(model: &VesselModel, theta: &[f64]) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(model.nu());
    let mut i = 0;
    for t in &model.thrusters {
        match &t.placement {
            Some(p) => {
                let moved = Thruster::moved_column(p, theta[i], theta[i + 1]);
                out.push(std::array::from_fn(|r| moved[r] - t.column[r]));
                i += 2;
            }
            None => {
                out.push([theta[i], theta[i + 1], theta[i + 2]]);
                i += 3;
            }
        }
    }
    out
}

/// What the forces cannot tell about each thruster's place on `model`, in words.
fn geometry_notes(model: &VesselModel) -> Vec<(Option<usize>, String)> {
    if model.paper_arms().is_some() {
        return Vec::new();
    }
    let r = crate::report::short;
    model
        .thrusters
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let n = k + 1;
            let why = match &t.placement {
                Some(p) => match p.shift {
                    Shift::Y => format!(
                        "x{n}: thruster {n} pushes along x, so moving it along x changes no force or moment; its x position is not identifiable (kept at x = {} m)",
                        r(p.x)
                    ),
                    Shift::X => format!(
                        "y{n}: thruster {n} pushes along y, so moving it along y changes no force or moment; its y position is not identifiable (kept at y = {} m)",
                        r(p.y)
                    ),
                    Shift::Normal => format!(
                        "x{n}, y{n}: thruster {n} pushes at {} deg; only the shift of its thrust line, dn{n} = dx sin a - dy cos a, is identifiable, not where along the line it sits",
                        r(p.angle.to_degrees())
                    ),
                },
                None => format!(
                    "thruster {n}: its column {:?} is not a unit force at an angle, so no position or angle is derived from it; its column entries' errors are fitted directly (B_surge{n}, B_sway{n}, B_yaw{n})",
                    t.column
                ),
            };
            (Some(k), why)
        })
        .collect()
}
