//! The proof on concealed data: simulator scenarios with known truth effects,
//! recordings made from them, and the check that a diagnosis names exactly
//! those effects with their values. The tests run these cases; the
//! `diagnose-sweep` command runs them over many seeds.
//!
//! The model handed to the diagnosis is [`SIM_HULL`]: the Table I "Sim" hull
//! with none of the truth effects, so that whatever the recording shows
//! beyond it is the concealed effect. The paper's case instead hands over the
//! Table I "Model" spec (`specs/nominal.toml`) with the "Sim" vessel and all
//! disturbances in the water.
//!
//! The same cases run on the two other vessels ([`Vessel`]): the model is the
//! vessel's spec, the base truth is that spec's own hull and thrusters in the
//! simulator (so again whatever the recording shows beyond the model is the
//! concealed effect), the truths are drawn from ranges scaled to the vessel
//! ([`draw_scaled`]), and the campaign is driven by a crew suited to it
//! ([`Setup::crew`]). Their `truth` case, the analogue of the paper's, hands
//! over the spec against the vessel's whole truth scenario.

use crate::family::Effect;
use sim::campaign::{record, Campaign};
use sim::recording::Recording;
use sim::scenario::Scenario;

/// The Table I "Sim" hull as a model (`diagnose/tests/fixtures/sim_hull.toml`).
pub const SIM_HULL: &str = include_str!("../tests/fixtures/sim_hull.toml");
/// The Table I "Model" spec (`specs/nominal.toml`).
pub const TABLE_I_MODEL: &str = include_str!("../../specs/nominal.toml");

mod outcome;
mod precision;
mod vessels;
pub use outcome::Outcome;
use vessels::vessel_scenario;
pub use vessels::{draw_scaled, vessel_recordings, yaw_authority, Setup, Vessel};

/// A parameter the diagnosis must recover.
#[derive(Clone, Copy, Debug)]
pub struct Truth {
    /// The family.
    pub effect: Effect,
    /// Its reported parameter.
    pub parameter: &'static str,
    /// The true value.
    pub value: f64,
    /// Allowed absolute error.
    pub tolerance: f64,
}

/// A concealed truth: one family in one form, its parameters drawn at random
/// from documented ranges (see [`draw`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Concealed {
    /// The family.
    pub effect: Effect,
    /// Its form in the simulator (an index into [`Effect::forms`]; 0 for a family with one form).
    pub form: usize,
}

impl Concealed {
    /// The family in its default form.
    pub fn of(effect: Effect) -> Concealed {
        Concealed { effect, form: 0 }
    }

    /// The family in form `form` (by name; panics on an unknown form).
    pub fn form(effect: Effect, form: &str) -> Concealed {
        let form = effect.forms().iter().position(|f| *f == form).expect("a form of the family");
        Concealed { effect, form }
    }

    /// `family` or `family/form`.
    pub fn name(&self) -> String {
        match self.effect.form_name(self.form) {
            Some(f) => format!("{}/{f}", self.effect.id()),
            None => self.effect.id().to_string(),
        }
    }

    /// Every family in every form: what the sweep runs.
    pub fn all() -> Vec<Concealed> {
        let mut out = Vec::new();
        for e in Effect::ALL {
            for form in 0..e.forms().len().max(1) {
                out.push(Concealed { effect: e, form });
            }
        }
        out
    }
}

/// How a case is scored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Score {
    /// The held-out 5 s open-loop position error at least halves.
    OpenLoop,
    /// The held-out one-step residual falls on every axis (waves at full
    /// intensity: their random oscillation is most of any open-loop error, and
    /// no model can predict it).
    OneStep,
}

/// One concealed-data case.
#[derive(Clone, Debug)]
pub struct Case {
    /// Name.
    pub name: String,
    /// The truths concealed in the recording.
    pub concealed: Vec<Concealed>,
    /// The families that must be named, and no others.
    pub effects: Vec<Effect>,
    /// Families that may also be named (disturbances that overlap).
    pub allowed_extra: Vec<Effect>,
    /// Fixed truths (the paper's case); drawn truths come from [`draw`].
    pub fixed_truths: Vec<Truth>,
    /// Whether the model is the Table I "Model" spec rather than the "Sim" hull.
    pub table_i_model: bool,
    /// How the fit must improve.
    pub score: Score,
    /// Waves at Table I's full intensity rather than half.
    pub full_waves: bool,
    /// Forms left out of the candidate library (the truth's own, for a truth
    /// outside the library).
    pub excluded_forms: Vec<(Effect, usize)>,
    /// The vessel it runs on.
    pub vessel: Vessel,
    /// Whether the truth is the vessel's whole truth scenario (its hull,
    /// actuators and environment as shipped) rather than the base truth plus
    /// the concealed effects: the other vessels' analogue of [`Case::paper`].
    pub whole_truth: bool,
    /// A truth in a form no family has ([`Beyond`]), drawn at random: no
    /// family may be named, only the unexplained terms.
    pub beyond: Option<Beyond>,
}

/// Truths in forms no family of the library has, each a force the simulator
/// adds (`[[vessel.extra]]`), its coefficient drawn at random so that the term
/// is 0.3-0.6 times the linear damping force of its axis at the reference
/// speeds `u` 0.5 m/s, `v` 0.15 m/s, `r` 0.3 rad/s and thrust 3 N (times the
/// vessel's thrust scale), with a random sign where the physics allows either.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Beyond {
    /// Surge drag cubic in the speed, `-c u^3`.
    CubicSurge,
    /// Yaw damping cubic in the rate, `-c r^3`.
    CubicYaw,
    /// Dry friction in surge, `-c sign(u)`.
    CoulombSurge,
    /// A Munk-like yaw moment `c u v` with no change of the masses.
    MunkYaw,
    /// Surge drag growing with the drift, `-c |v| u`.
    DriftDragSurge,
    /// Thrust quadratic in the command for one thruster: `c f |f|` along its column.
    ThrustQuadratic,
    /// An asymmetric hull: a side force `c u^2`.
    SwaySurgeSquared,
}

impl Beyond {
    /// Every form.
    pub const ALL: [Beyond; 7] = [
        Beyond::CubicSurge,
        Beyond::CubicYaw,
        Beyond::CoulombSurge,
        Beyond::MunkYaw,
        Beyond::DriftDragSurge,
        Beyond::ThrustQuadratic,
        Beyond::SwaySurgeSquared,
    ];

    /// Its name in the sweep.
    pub fn id(self) -> &'static str {
        match self {
            Beyond::CubicSurge => "cubic_surge",
            Beyond::CubicYaw => "cubic_yaw",
            Beyond::CoulombSurge => "coulomb_surge",
            Beyond::MunkYaw => "munk_yaw",
            Beyond::DriftDragSurge => "drift_drag_surge",
            Beyond::ThrustQuadratic => "thrust_quadratic",
            Beyond::SwaySurgeSquared => "sway_surge_squared",
        }
    }

    /// Puts the term into `s` (a hull of linear damping `d`, thrust scale `ts`).
    pub fn draw(self, s: &mut Scenario, r: &mut Draws, d: [f64; 3], ts: f64) {
        use sim::vessel::{ExtraForce, Factor::*};
        let (u, v, rr, f) = (0.5, 0.15, 0.3, 3.0 * ts);
        let b = s.vessel.thrust_matrix();
        let k = r.uniform(0.3, 0.6);
        let sign = if r.uniform(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
        let mut push = |axis: usize, coefficient: f64, factors: Vec<sim::vessel::Factor>| {
            s.vessel.extra.push(ExtraForce { axis, coefficient, factors })
        };
        match self {
            Beyond::CubicSurge => push(0, -k * d[0] / (u * u), vec![U, U, U]),
            Beyond::CubicYaw => push(2, -k * d[2] / (rr * rr), vec![R, R, R]),
            Beyond::CoulombSurge => push(0, -k * d[0] * u, vec![SignU]),
            Beyond::MunkYaw => push(2, sign * k * d[2] * rr / (u * v), vec![U, V]),
            Beyond::DriftDragSurge => push(0, -k * d[0] / v, vec![AbsV, U]),
            Beyond::SwaySurgeSquared => push(1, sign * k * d[1] * v / (u * u), vec![U, U]),
            Beyond::ThrustQuadratic => {
                let j = r.index(b[0].len());
                let c = sign * k / f;
                let b: Vec<f64> = (0..3).map(|i| b[i][j]).collect();
                for (i, bi) in b.into_iter().enumerate() {
                    if bi != 0.0 {
                        push(i, bi * c, vec![Thrust(j), AbsThrust(j)]);
                    }
                }
            }
        }
    }
}

fn t(effect: Effect, parameter: &'static str, value: f64, tolerance: f64) -> Truth {
    Truth { effect, parameter, value, tolerance }
}

fn quiet(s: &mut Scenario) {
    s.waves.enabled = false;
    s.wind.enabled = false;
    s.current.enabled = false;
    s.noise.enabled = true;
}

/// A small deterministic generator (SplitMix64) for the truths, seeded apart
/// from the simulator's seeds.
#[derive(Clone, Debug)]
pub struct Draws(u64);

impl Draws {
    /// The draws of `seed` for the case named `name`.
    pub fn new(seed: u64, name: &str) -> Draws {
        let h = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
        Draws(h ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x5eed_7a07)
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform over `0..n`.
    pub fn index(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Puts the truth `c` into the scenario with parameters drawn from its
/// documented range, and returns the values the diagnosis must recover.
///
/// The ranges (the README's sweep table repeats them):
///
/// | truth | drawn from |
/// |---|---|
/// | `quadratic_damping` | `X_\|u\|u` 3-7, `Y_\|v\|v` 5-10 N s^2/m^2, `N_\|r\|r` 0.3-0.7 N m s^2 |
/// | `linear_damping_error` | `X_u` 7.5-9.5 kg/s (model 6), `N_r` 1.7-2.1 kg m^2/s (model 1.35) |
/// | `inertia_error` | `m11` 14.5-17.5 kg (model 12) |
/// | `added_mass_coupling` | `m23` 0.6-1.0 kg m |
/// | `current/constant` | 0.06-0.12 m/s towards a uniform direction, fast Gauss-Markov noise 0.01 |
/// | `current/varying` | mean 0.06-0.12 m/s, `mu` 0.02 1/s, speed s.d. 25 % of the mean, direction s.d. 0.3 rad (`mu` 0.02 1/s) |
/// | `wind` | 3-5.5 m/s towards a uniform direction |
/// | `waves` | frequency 1.6-2.4 rad/s, drift 0.7-1.3 N towards a uniform direction, moment 0.07-0.13 N m; half Table I's oscillation (full in `waves_full`) |
/// | `thruster_efficiency` | one thruster at 0.5-0.8 |
/// | `thruster_deadzone/cut`, `/band` | 0.6-1.6 N |
/// | `thruster_saturation/hard`, `/smooth` | 3.0-4.5 N (bound 6 N) |
/// | `actuator_lag/first_order` | 0.12-0.5 s |
/// | `actuator_lag/second_order` | `1 / w_n` 0.08-0.25 s, damping ratio 0.5-1.0 |
/// | `input_delay` | 0.12-0.45 s |
/// | `thruster_geometry` | `b` 0.55-0.75 m (model 0.9) |
/// | `thruster_asymmetry/common` | every thruster's reverse ratio 0.6-0.8 |
/// | `thruster_asymmetry/per_thruster` | each thruster's own ratio 0.55-0.85 |
pub fn draw(c: Concealed, s: &mut Scenario, r: &mut Draws) -> Vec<Truth> {
    use sim::vessel::{DeadzoneForm, Response, SaturationForm};
    use Effect::*;
    let e = c.effect;
    let campaign = Campaign::default();
    if let Some(truths) = draw_new(c, s, r, [6.0, 8.0, 1.35], 4, 1.0, campaign.excitation + campaign.tracking) {
        return truths;
    }
    let a = &mut s.vessel.actuators;
    match e {
        QuadraticDamping => {
            let d = [r.uniform(3.0, 7.0), r.uniform(5.0, 10.0), r.uniform(0.3, 0.7)];
            s.vessel.damping_quadratic = d;
            vec![
                t(e, "X_|u|u", d[0], 0.15 * d[0]),
                t(e, "Y_|v|v", d[1], 0.15 * d[1]),
                t(e, "N_|r|r", d[2], 0.15 * d[2]),
            ]
        }
        LinearDampingError => {
            let (x, n) = (r.uniform(7.5, 9.5), r.uniform(1.7, 2.1));
            s.vessel.damping[0] = x;
            s.vessel.damping[2] = n;
            vec![t(e, "X_u", x, 0.1 * x), t(e, "N_r", n, 0.1 * n)]
        }
        InertiaError => {
            let m = r.uniform(14.5, 17.5);
            s.vessel.mass[0][0] = m;
            vec![t(e, "m11", m, 1.0)]
        }
        AddedMassCoupling => {
            let m = r.uniform(0.6, 1.0);
            s.vessel.mass[1][2] = m;
            s.vessel.mass[2][1] = m;
            vec![t(e, "m23", m, 0.1)]
        }
        Current => {
            let (speed, dir) = (r.uniform(0.06, 0.12), r.uniform(-std::f64::consts::PI, std::f64::consts::PI));
            s.current.enabled = true;
            s.current.mean = speed;
            s.current.direction = dir;
            if c.form == 1 {
                // Slow: a 50 s correlation time in speed and direction.
                s.current.mu = 0.02;
                s.current.noise = 0.25 * speed * (2.0 * s.current.mu).sqrt();
                s.current.limits = [0.0, 3.0 * speed];
                s.current.direction_mu = 0.02;
                s.current.direction_noise = 0.3 * (2.0f64 * 0.02).sqrt();
                // The realised mean over three minutes wanders from the process mean.
                vec![t(e, "speed", speed, 0.4 * speed), t(e, "direction", dir, 0.45)]
            } else {
                s.current.noise = 0.01;
                s.current.limits = [0.0, 0.15f64.max(2.0 * speed)];
                vec![t(e, "speed", speed, 0.015), t(e, "direction", dir, 0.15)]
            }
        }
        Wind => {
            let (speed, dir) = (r.uniform(3.0, 5.5), r.uniform(-std::f64::consts::PI, std::f64::consts::PI));
            s.wind.enabled = true;
            s.wind.speed = speed;
            s.wind.direction = dir;
            let w = &s.wind;
            let q = 0.5 * w.air_density * speed * speed;
            let (x, y, n) =
                (q * w.cx * w.frontal_area, q * w.cy * w.lateral_area, q * w.cn * w.lateral_area * w.length);
            vec![
                t(e, "direction", dir, 0.15),
                t(e, "X_wind", x, 0.3 * x),
                t(e, "Y_wind", y, 0.17 * y),
                t(e, "N_wind", n, 0.22 * n),
            ]
        }
        Waves => {
            let (w, f, d, m) = (
                r.uniform(1.6, 2.4),
                r.uniform(0.7, 1.3),
                r.uniform(-std::f64::consts::PI, std::f64::consts::PI),
                r.uniform(0.07, 0.13),
            );
            s.waves.enabled = true;
            s.waves.frequency = w;
            s.waves.force_drift = f;
            s.waves.direction = d;
            s.waves.moment_drift = m;
            s.waves.force_noise = 1.0;
            s.waves.moment_noise = 0.1;
            vec![
                t(e, "frequency", w, 0.25),
                t(e, "drift_force", f, 0.2),
                t(e, "drift_direction", d, 0.2),
                t(e, "drift_moment", m, 0.02),
            ]
        }
        ThrusterEfficiency => {
            let (k, f) = (r.index(4), r.uniform(0.5, 0.8));
            a.efficiency.set(k, f, 4);
            vec![t(e, ["f1", "f2", "f3", "f4"][k], f, 0.03)]
        }
        ThrusterDeadzone => {
            let z = r.uniform(0.6, 1.6);
            a.deadzone = z.into();
            a.deadzone_form = if c.form == 1 { DeadzoneForm::Band } else { DeadzoneForm::Cut };
            vec![t(e, "deadzone", z, 0.12)]
        }
        ThrusterSaturation => {
            let z = r.uniform(3.0, 4.5);
            a.saturation = z.into();
            a.saturation_form = if c.form == 1 { SaturationForm::Smooth } else { SaturationForm::Hard };
            vec![t(e, "saturation", z, if c.form == 1 { 0.3 } else { 0.2 })]
        }
        ActuatorLag if c.form == 1 => {
            let (tau, zeta) = (r.uniform(0.08, 0.25), r.uniform(0.5, 1.0));
            a.lag = tau.into();
            a.response = Response::SecondOrder;
            a.damping_ratio = zeta;
            vec![t(e, "time_constant", tau, 0.2 * tau), t(e, "damping_ratio", zeta, 0.25)]
        }
        ActuatorLag => {
            let tau = r.uniform(0.12, 0.5);
            a.lag = tau.into();
            vec![t(e, "time_constant", tau, 0.1 * tau)]
        }
        InputDelay => {
            let d = r.uniform(0.12, 0.45);
            a.delay = d.into();
            vec![t(e, "delay", d, 0.03)]
        }
        ThrusterGeometry => {
            let b = r.uniform(0.55, 0.75);
            s.vessel.b = b;
            vec![t(e, "b", b, 0.03)]
        }
        ThrusterAsymmetry if c.form == 1 => {
            let ratios: [f64; 4] = std::array::from_fn(|_| r.uniform(0.55, 0.85));
            a.reverse_ratio = ratios.into();
            (0..4).map(|k| t(e, ["r1", "r2", "r3", "r4"][k], ratios[k], 0.05)).collect()
        }
        ThrusterAsymmetry => {
            let ratio = r.uniform(0.6, 0.8);
            a.reverse_ratio = [ratio; 4].into();
            vec![t(e, "reverse_ratio", ratio, 0.05)]
        }
        CrossDamping | CrossQuadraticDamping | ThrustSpeedLoss | Unexplained => {
            unreachable!("drawn by draw_new")
        }
    }
}

/// The truths of issue 24 on a hull of linear damping `d` with `nu`
/// thrusters at `thrust_scale` times the paper's thrust, in a training
/// recording of `seconds` (`None` for the others), drawn alike on every vessel:
///
/// | truth | drawn from |
/// |---|---|
/// | `cross_damping` | `Y_r`, `N_v` each 0.3-0.6 `sqrt(D_22 D_33)`, either sign |
/// | `cross_quadratic_damping` | `Y_\|r\|v` 1-2 `D_22`, `N_\|v\|r` 1-2 `D_33`, `Y_\|u\|v` 0.5-1 `D_22` (per m/s, rad/s) |
/// | `thrust_speed_loss/deduction` | each thruster's `c` 0.2-0.45 s/m |
/// | `thrust_speed_loss/advance` | each thruster's `c` 0.3-0.7 `sqrt(thrust scale)` sqrt(N) s/m |
/// | `thruster_efficiency/step` | one thruster falls to 0.4-0.65 at t = 50-130 s of the training recording (180 s on the paper's vessel); the held-out recording continues after it |
/// | `linear_damping_error/trend` | every linear damping coefficient rising 0.1-0.3 %/s of its value (clock from the training recording's start, scored at its end; the held-out recording continues the clock) |
pub fn draw_new(
    c: Concealed,
    s: &mut Scenario,
    r: &mut Draws,
    d: [f64; 3],
    nu: usize,
    thrust_scale: f64,
    seconds: f64,
) -> Option<Vec<Truth>> {
    use sim::vessel::{ExtraForce, Factor, ThrustLoss, ThrustLossForm};
    use Effect::*;
    let e = c.effect;
    let signed = |r: &mut Draws, lo: f64, hi: f64| {
        if r.uniform(0.0, 1.0) < 0.5 {
            -r.uniform(lo, hi)
        } else {
            r.uniform(lo, hi)
        }
    };
    let force = |axis: usize, coefficient: f64, factors: Vec<Factor>| ExtraForce { axis, coefficient, factors };
    Some(match (e, c.form) {
        (CrossDamping, _) => {
            let scale = (d[1] * d[2]).sqrt();
            let (yr, nv) = (signed(r, 0.3, 0.6) * scale, signed(r, 0.3, 0.6) * scale);
            s.vessel.extra.push(force(1, -yr, vec![Factor::R]));
            s.vessel.extra.push(force(2, -nv, vec![Factor::V]));
            vec![t(e, "Y_r", yr, 0.2 * yr.abs()), t(e, "N_v", nv, 0.2 * nv.abs())]
        }
        (CrossQuadraticDamping, _) => {
            let (yrv, nvr, yuv) = (r.uniform(1.0, 2.0) * d[1], r.uniform(1.0, 2.0) * d[2], r.uniform(0.5, 1.0) * d[1]);
            s.vessel.extra.push(force(1, -yrv, vec![Factor::AbsR, Factor::V]));
            s.vessel.extra.push(force(2, -nvr, vec![Factor::AbsV, Factor::R]));
            s.vessel.extra.push(force(1, -yuv, vec![Factor::AbsU, Factor::V]));
            vec![t(e, "Y_|r|v", yrv, 0.25 * yrv), t(e, "N_|v|r", nvr, 0.25 * nvr), t(e, "Y_|u|v", yuv, 0.25 * yuv)]
        }
        (ThrustSpeedLoss, form) => {
            let (lo, hi) = if form == 1 { (0.3 * thrust_scale.sqrt(), 0.7 * thrust_scale.sqrt()) } else { (0.2, 0.45) };
            let coefficient: Vec<f64> = (0..nu).map(|_| r.uniform(lo, hi)).collect();
            let form = if form == 1 { ThrustLossForm::Advance } else { ThrustLossForm::Deduction };
            s.vessel.thrust_loss = Some(ThrustLoss { form, coefficient: coefficient.clone() });
            (0..nu).map(|k| t(e, per_thruster("c", k), coefficient[k], 0.25 * coefficient[k] + 0.03)).collect()
        }
        (ThrusterEfficiency, 1) => {
            let (k, at, f) = (r.index(nu), r.uniform(50.0, 130.0), r.uniform(0.4, 0.65));
            s.vessel.drift.loss_thruster = Some(k);
            s.vessel.drift.loss_at = at;
            s.vessel.drift.loss_efficiency = f;
            vec![t(e, per_thruster("f_after", k), f, 0.05), t(e, "t_change", at, 2.0)]
        }
        (LinearDampingError, 1) => {
            let rate = r.uniform(0.001, 0.003);
            s.vessel.drift.damping_rate = [rate; 3];
            let base = s.vessel.damping;
            // The values at the end of the training recording, and the rates.
            let end = |i: usize| base[i] * (1.0 + rate * seconds);
            vec![
                t(e, "X_u", end(0), 0.1 * end(0)),
                t(e, "Y_v", end(1), 0.1 * end(1)),
                t(e, "N_r", end(2), 0.1 * end(2)),
                t(e, "X_u_rate", base[0] * rate, 0.3 * base[0] * rate),
                t(e, "Y_v_rate", base[1] * rate, 0.3 * base[1] * rate),
                t(e, "N_r_rate", base[2] * rate, 0.3 * base[2] * rate),
            ]
        }
        _ => return None,
    })
}

/// The name of thruster `k`'s (0-based) parameter `prefix` (`f`, `r`, `angle`, `dy`; K up to 6).
fn per_thruster(prefix: &str, k: usize) -> &'static str {
    const NAMES: [[&str; 6]; 6] = [
        ["f1", "f2", "f3", "f4", "f5", "f6"],
        ["c1", "c2", "c3", "c4", "c5", "c6"],
        ["f1_after", "f2_after", "f3_after", "f4_after", "f5_after", "f6_after"],
        ["r1", "r2", "r3", "r4", "r5", "r6"],
        ["angle1", "angle2", "angle3", "angle4", "angle5", "angle6"],
        ["dy1", "dy2", "dy3", "dy4", "dy5", "dy6"],
    ];
    let row =
        ["f", "c", "f_after", "r", "angle", "dy"].iter().position(|p| *p == prefix).expect("a per-thruster prefix");
    NAMES[row][k]
}

/// Pairs the tests and the sweep run: different mechanisms that could mask
/// each other (hull and actuator, environment and actuator, two actuators).
pub const PAIRS: [(Effect, Effect); 7] = [
    (Effect::QuadraticDamping, Effect::ThrusterEfficiency),
    (Effect::Current, Effect::ActuatorLag),
    (Effect::InertiaError, Effect::ThrusterDeadzone),
    (Effect::Wind, Effect::ThrusterSaturation),
    (Effect::ThrusterGeometry, Effect::InputDelay),
    (Effect::AddedMassCoupling, Effect::LinearDampingError),
    (Effect::LinearDampingError, Effect::ThrusterAsymmetry),
];

impl Case {
    fn of(name: String, concealed: Vec<Concealed>) -> Case {
        let effects = concealed.iter().map(|c| c.effect).collect();
        Case {
            name,
            concealed,
            effects,
            allowed_extra: Vec::new(),
            fixed_truths: Vec::new(),
            table_i_model: false,
            score: Score::OpenLoop,
            full_waves: false,
            excluded_forms: Vec::new(),
            vessel: Vessel::Paper,
            whole_truth: false,
            beyond: None,
        }
    }

    /// A truth in a form no family has: no family may be named.
    pub fn beyond(b: Beyond) -> Case {
        let mut c = Case::of(format!("beyond/{}", b.id()), Vec::new());
        c.beyond = Some(b);
        c
    }

    /// The case on `vessel`.
    pub fn on(mut self, vessel: Vessel) -> Case {
        self.vessel = vessel;
        self
    }

    /// Why the case cannot run on its vessel, if it cannot: the paper's case
    /// is Table I's "Model" against its "Sim" vessel, which only the paper's
    /// vessel has (the others run [`Case::truth`] instead), and the truth case
    /// needs a vessel's own truth scenario.
    pub fn skip_reason(&self) -> Option<&'static str> {
        if self.table_i_model && self.vessel != Vessel::Paper {
            return Some("Table I's \"Model\" and \"Sim\" rows are the paper's vessel's; this vessel's `truth` case is its analogue");
        }
        if self.whole_truth && self.vessel == Vessel::Paper {
            return Some(
                "the paper's vessel has no truth scenario of its own beyond Table I; its `paper` case is the analogue",
            );
        }
        None
    }

    /// The vessel's spec against its whole truth scenario (hull, actuators
    /// and environment as they ship, with the default centimetre noise): the
    /// effects the scenario's comments say the spec leaves out must be named
    /// with their values, and current and wind may be. The catamaran:
    /// `quadratic_damping` (`Y_|v|v` 218, `N_|r|r` 399, no surge term),
    /// `actuator_lag` 0.3 s and `waves`; X4: `quadratic_damping` (1.33,
    /// 36.5, 0.75), `actuator_lag` 0.1 s and `waves`. Tolerances as the
    /// drawn cases': 15 % on the damping, 10 % on the lag, 0.25 rad/s on the
    /// wave frequency. The waves' drift is left unscored (as in the paper's
    /// case, its oscillation and the wind and current overlap it).
    pub fn truth(vessel: Vessel) -> Case {
        use Effect::*;
        let mut c = Case::of("truth".into(), Vec::new()).on(vessel);
        c.whole_truth = true;
        c.effects = vec![QuadraticDamping, ActuatorLag, Waves];
        c.allowed_extra = vec![Current, Wind];
        if vessel != Vessel::Paper {
            let s = Setup::of(vessel).truth;
            let q = s.vessel.damping_quadratic;
            let names = ["X_|u|u", "Y_|v|v", "N_|r|r"];
            for i in 0..3 {
                if q[i] > 0.0 {
                    c.fixed_truths.push(t(QuadraticDamping, names[i], q[i], 0.15 * q[i]));
                }
            }
            let lag = s.vessel.actuators.lag.get(0);
            c.fixed_truths.push(t(ActuatorLag, "time_constant", lag, 0.1 * lag));
            c.fixed_truths.push(t(Waves, "frequency", s.waves.frequency, 0.25));
        }
        c
    }

    /// A truth in a form the library does not have: `c`'s form is left out of
    /// the candidate library. The family must still be named (in a form the
    /// library has), and no hull change with it: the forms the library had
    /// before issue 14 against the truths it lacked ([`Case::OUTSIDE`]).
    pub fn outside(c: Concealed) -> Case {
        let mut case = Case::of(format!("{} outside the library", c.name()), vec![c]);
        case.excluded_forms = vec![(c.effect, c.form)];
        case
    }

    /// The truths [`Case::outside`] is run with: each a form the library
    /// before issue 14 did not have, left out again.
    pub const OUTSIDE: [(Effect, &'static str); 4] = [
        (Effect::ThrusterDeadzone, "band"),
        (Effect::ThrusterSaturation, "smooth"),
        (Effect::ActuatorLag, "second_order"),
        (Effect::Current, "varying"),
    ];

    /// One family alone, in its default form.
    pub fn single(effect: Effect) -> Case {
        Case::concealed(Concealed::of(effect))
    }

    /// One family in one form.
    pub fn concealed(c: Concealed) -> Case {
        Case::of(c.name(), vec![c])
    }

    /// Several truths together, named `a+b+c`.
    pub fn combined(concealed: Vec<Concealed>) -> Case {
        let name = concealed.iter().map(|c| c.name()).collect::<Vec<_>>().join("+");
        Case::of(name, concealed)
    }

    /// Two truths together (each touches its own keys).
    pub fn pair(a: Concealed, b: Concealed) -> Case {
        Case::of(format!("{}+{}", a.name(), b.name()), vec![a, b])
    }

    /// Waves at Table I's full intensity, scored on what is predictable: the
    /// named frequency and drift, and the one-step fit.
    pub fn waves_full() -> Case {
        let mut c = Case::of("waves_full".into(), vec![Concealed::of(Effect::Waves)]);
        c.score = Score::OneStep;
        c.full_waves = true;
        c
    }

    /// No effect: the recording is the model plus noise.
    pub fn clean() -> Case {
        Case::of("clean".into(), Vec::new())
    }

    /// The paper's: Table I "Model" spec, "Sim" vessel, waves, wind and current.
    pub fn paper() -> Case {
        use Effect::*;
        Case {
            name: "paper".into(),
            concealed: Vec::new(),
            effects: vec![InertiaError, LinearDampingError, Waves],
            allowed_extra: vec![Current, Wind],
            fixed_truths: vec![
                t(InertiaError, "m11", 12.0, 1.2),
                t(InertiaError, "m22", 24.0, 2.4),
                t(InertiaError, "m33", 1.5, 0.15),
                t(LinearDampingError, "X_u", 6.0, 0.6),
                t(LinearDampingError, "Y_v", 8.0, 0.8),
                t(LinearDampingError, "N_r", 1.35, 0.135),
                t(Waves, "frequency", 2.0, 0.25),
                t(Waves, "drift_moment", 0.1, 0.03),
            ],
            table_i_model: true,
            score: Score::OpenLoop,
            full_waves: false,
            excluded_forms: Vec::new(),
            vessel: Vessel::Paper,
            whole_truth: false,
            beyond: None,
        }
    }

    /// The forms the diagnosis must name: `(family id, form)` for every
    /// concealed family with more than one form.
    pub fn forms(&self) -> Vec<(&'static str, &'static str)> {
        let known = |c: &&Concealed| !self.excluded_forms.contains(&(c.effect, c.form));
        self.concealed
            .iter()
            .filter(known)
            .filter_map(|c| c.effect.form_name(c.form).map(|f| (c.effect.id(), f)))
            .collect()
    }
}

/// The scenario of a case with seed `seed`, and the truths drawn into it.
pub fn scenario(case: &Case, seed: u64) -> (Scenario, Vec<Truth>) {
    let (s, mut truths) = scenario_drawn(case, seed);
    combine_wind_drift(&mut truths, &s);
    (s, truths)
}

/// A wind and a wave drift concealed together are scored on what a recording
/// determines of them ([`crate::split`]): the wind's direction, `N_wind`, its
/// heading-dependent part `Y_wind - X_wind` and the sum of the two steady
/// pushes, in place of `X_wind`, `Y_wind` and the drift's force and direction.
/// The tolerances are the parts' own, combined as independent errors.
fn combine_wind_drift(truths: &mut Vec<Truth>, s: &Scenario) {
    let get =
        |e: Effect, p: &str| truths.iter().find(|t| t.effect == e && t.parameter == p).map(|t| (t.value, t.tolerance));
    let (Some((x, tx)), Some((y, ty)), Some((f, tf)), Some((d, td))) = (
        get(Effect::Wind, "X_wind"),
        get(Effect::Wind, "Y_wind"),
        get(Effect::Waves, "drift_force"),
        get(Effect::Waves, "drift_direction"),
    ) else {
        return;
    };
    let m = 0.5 * (x + y);
    let beta = s.wind.direction;
    let (fx, fy) = (f * d.cos() + m * beta.cos(), f * d.sin() + m * beta.sin());
    let steady = fx.hypot(fy);
    // The steady push's error: the drift's magnitude and direction errors and the wind mean's.
    let tolerance = (tf * tf + (f * td).powi(2) + 0.25 * (tx * tx + ty * ty)).sqrt();
    truths.retain(|t| {
        !matches!(
            (t.effect, t.parameter),
            (Effect::Wind, "X_wind" | "Y_wind") | (Effect::Waves, "drift_force" | "drift_direction")
        )
    });
    truths.push(t(Effect::Wind, "anisotropy", y - x, (tx * tx + ty * ty).sqrt()));
    truths.push(t(Effect::Wind, "steady_force", steady, tolerance));
    truths.push(t(
        Effect::Wind,
        "steady_direction",
        fy.atan2(fx),
        (tolerance / steady.max(1e-9)).min(std::f64::consts::PI),
    ));
}

fn scenario_drawn(case: &Case, seed: u64) -> (Scenario, Vec<Truth>) {
    if case.vessel != Vessel::Paper {
        return vessel_scenario(case, &Setup::of(case.vessel), seed);
    }
    let mut s = Scenario::paper();
    s.simulation.seed = seed;
    let mut truths = case.fixed_truths.clone();
    if case.table_i_model {
        s.noise.enabled = true;
    } else {
        quiet(&mut s);
    }
    let mut draws = Draws::new(seed, &case.name);
    for c in &case.concealed {
        truths.extend(draw(*c, &mut s, &mut draws));
    }
    if let Some(b) = case.beyond {
        let d = s.vessel.damping;
        b.draw(&mut s, &mut draws, d, 1.0);
    }
    if case.full_waves {
        s.waves.force_noise = 2.0;
        s.waves.moment_noise = 0.2;
    }
    (s, truths)
}

/// The training recording (120 s excitation, 60 s tracking) and the held-out
/// one (60 s and 60 s, other seeds) of a scenario.
pub fn recordings(scenario: &Scenario, seed: u64) -> (Recording, Recording) {
    let train = record(scenario, &Campaign { seed, ..Default::default() });
    let mut other = scenario.clone();
    other.simulation.seed = seed.wrapping_add(1000);
    // The vessel's clock goes on: what changed during the training recording stays changed.
    other.vessel.drift.start = scenario.vessel.drift.start + train.samples.last().map_or(0.0, |s| s.t) + train.dt;
    let heldout = record(
        &other,
        &Campaign { seed: seed.wrapping_add(1000), excitation: 60.0, tracking: 60.0, ..Default::default() },
    );
    (train, heldout)
}

/// Runs a case with `seed`: draws the truths, records, writes and reads the
/// CSV, diagnoses with only the model and the recordings, and compares with
/// the truth.
pub fn run(case: &Case, seed: u64) -> Outcome {
    run_measuring(case, seed, false)
}

/// [`run`], and with `precision` also what the training recording determines
/// of each truth parameter ([`Outcome::truth_se`], one more fit).
pub fn run_measuring(case: &Case, seed: u64, precision: bool) -> Outcome {
    let (s, truths) = scenario(case, seed);
    let setup = (case.vessel != Vessel::Paper).then(|| Setup::of(case.vessel));
    let (train, heldout) = match &setup {
        Some(v) => vessel_recordings(v, &s, seed),
        None => recordings(&s, seed),
    };
    // Only the CSV crosses over: write each recording and read it back as a user's file would be.
    let through_csv = |r: &Recording, name: &str| {
        let mut bytes = Vec::new();
        r.write_csv(&mut bytes).expect("writing to memory");
        Recording::read_csv(bytes.as_slice(), name).expect("a written recording reads back")
    };
    let (train, heldout) = (through_csv(&train, "train.csv"), through_csv(&heldout, "heldout.csv"));
    let model = match setup {
        Some(v) => v.model,
        None => {
            let model_src = if case.table_i_model { TABLE_I_MODEL } else { SIM_HULL };
            crate::model::VesselModel::parse(model_src, "model.toml").expect("the fixture specs are valid")
        }
    };
    let train = crate::data::Data::new(&train, "train.csv", "training").expect("a campaign is long enough");
    let heldout = crate::data::Data::new(&heldout, "heldout.csv", "held-out").expect("a campaign is long enough");
    let t0 = std::time::Instant::now();
    let heldout = Some((&heldout, "heldout.csv"));
    let a = crate::diagnose_with(&model, &train, "train.csv", heldout, &case.excluded_forms, &|_| {})
        .expect("the diagnosis runs");
    let seconds = t0.elapsed().as_secs_f64();
    let d = &a.diagnosis;
    let open_loop_conditioned = d.fit.conditioned.clone();
    if std::env::var_os("DIAGNOSE_TRACE").is_some() {
        for f in &d.findings {
            eprintln!("  finding {} {:?} confounded with {:?}", f.effect, f.parameters, f.confounded_with);
        }
    }
    let named: Vec<&'static str> = d.findings.iter().map(|f| f.effect).collect();
    let must: Vec<&str> = case.effects.iter().map(|e| e.id()).collect();
    let may: Vec<&str> = case.allowed_extra.iter().map(|e| e.id()).collect();
    let set_correct =
        must.iter().all(|m| named.contains(m)) && named.iter().all(|n| must.contains(n) || may.contains(n));
    let parameters = truths
        .iter()
        .map(|tr| {
            let fitted = d
                .findings
                .iter()
                .find(|f| f.effect == tr.effect.id())
                .and_then(|f| f.parameters.get(tr.parameter))
                .copied()
                .unwrap_or(f64::NAN);
            // Directions compare on the circle.
            let error = if tr.parameter.ends_with("direction") {
                sim::metrics::wrap(fitted - tr.value)
            } else {
                fitted - tr.value
            };
            (tr.effect.id(), tr.parameter, tr.value, fitted, error.abs() <= tr.tolerance)
        })
        .collect();
    let mut extra_parameters = Vec::new();
    for f in &d.findings {
        let Some(effect) = Effect::from_id(f.effect) else { continue };
        if !effect.prunes_parameters() || !case.effects.contains(&effect) {
            continue;
        }
        for name in f.parameters.keys() {
            if !truths.iter().any(|t| t.effect == effect && t.parameter == name) {
                extra_parameters.push(format!("{}.{name}", f.effect));
            }
        }
    }
    let five = |f: &crate::replay::FitStats| {
        f.open_loop.iter().find(|o| o.horizon == 5.0).map_or(f64::NAN, |o| o.position_rmse)
    };
    let forms: Vec<(&'static str, &'static str)> =
        d.findings.iter().filter_map(|f| f.form.map(|form| (f.effect, form))).collect();
    let forms_correct = case.forms().iter().all(|f| forms.contains(f));
    let one = |f: &crate::replay::FitStats| f.one_step_rmse.to_array();
    let open_loop_floor = if case.score == Score::OpenLoop && !case.whole_truth && !case.table_i_model {
        // The same case without its effects: the commands and the noise draw from
        // their own sequences, so only what the effects change differs.
        let mut clean = Case::clean().on(case.vessel);
        clean.full_waves = case.full_waves;
        let (s, _) = scenario(&clean, seed);
        let held = match case.vessel {
            Vessel::Paper => recordings(&s, seed).1,
            other => vessel_recordings(&Setup::of(other), &s, seed).1,
        };
        let held = crate::data::Data::new(&through_csv(&held, "clean.csv"), "clean.csv", "held-out")
            .expect("a campaign is long enough");
        five(&crate::replay::fit_stats(&model, &held))
    } else {
        f64::NAN
    };
    Outcome {
        named,
        forms,
        forms_correct,
        dropped: d.compensation.iter().map(|c| c.effect).collect(),
        explanations: d.findings.iter().map(|f| f.explanation.clone()).collect(),
        one_step: (one(&d.fit.before), one(&d.fit.after)),
        set_correct,
        parameters,
        extra_parameters,
        open_loop: (five(&d.fit.before), five(&d.fit.after)),
        open_loop_conditioned,
        open_loop_floor,
        mismatch: d.mismatch,
        seconds,
        truth_se: if precision {
            let window = (d.window_seconds / train.dt).round() as usize;
            let se = precision::truth_standard_errors(case, &truths, &a.terms, &model, &train, window);
            se.into_iter().zip(&truths).map(|(s, t)| (s, t.tolerance)).collect()
        } else {
            Vec::new()
        },
    }
}
