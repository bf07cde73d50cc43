//! The cases on the two other vessels (`specs/catamaran.toml`, `specs/x4.toml`):
//! which vessel a case runs on ([`Vessel`]), its model, base truth and crew
//! ([`Setup`]), the truths drawn at the vessel's scale ([`draw_scaled`]), and its
//! scenario and recordings.

use super::*;
use sim::campaign::{record_by, Crew};

/// The vessel a case runs on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Vessel {
    /// The paper's (Table I, K = 4): [`SIM_HULL`] and [`draw`], as always.
    #[default]
    Paper,
    /// The twin-propeller catamaran (`specs/catamaran.toml`, `scenarios/catamaran.toml`; K = 2, no sway force).
    Catamaran,
    /// CyberShip II with four thrusters at ±45 degrees (`specs/x4.toml`, `scenarios/x4.toml`).
    X4,
}

impl Vessel {
    /// Every vessel.
    pub const ALL: [Vessel; 3] = [Vessel::Paper, Vessel::Catamaran, Vessel::X4];

    /// `paper`, `catamaran` or `x4` (`diagnose-sweep --vessel`).
    pub fn id(self) -> &'static str {
        match self {
            Vessel::Paper => "paper",
            Vessel::Catamaran => "catamaran",
            Vessel::X4 => "x4",
        }
    }

    /// The vessel of an id.
    pub fn from_id(id: &str) -> Option<Vessel> {
        Vessel::ALL.into_iter().find(|v| v.id() == id)
    }

    /// The spec the diagnosis is handed (the paper's: [`SIM_HULL`]).
    pub fn model_source(self) -> &'static str {
        match self {
            Vessel::Paper => SIM_HULL,
            Vessel::Catamaran => include_str!("../../../specs/catamaran.toml"),
            Vessel::X4 => include_str!("../../../specs/x4.toml"),
        }
    }

    /// The vessel's truth scenario (`None` for the paper's: [`Scenario::paper`]).
    pub fn scenario_source(self) -> Option<&'static str> {
        match self {
            Vessel::Paper => None,
            Vessel::Catamaran => Some(include_str!("../../../scenarios/catamaran.toml")),
            Vessel::X4 => Some(include_str!("../../../scenarios/x4.toml")),
        }
    }

    /// The scale of the environment's forces and moments against the
    /// paper's, as the vessel's scenario sets it (its comments): the
    /// catamaran's share of its authority (the thrust range 186.4 N / 12 N =
    /// 15.5 in surge and sway, the yaw authority 73.6 N m / 8.1 N m = 9.1);
    /// X4 keeps the paper's environment.
    pub fn environment_scale(self) -> (f64, f64) {
        match self {
            Vessel::Catamaran => (15.5, 9.1),
            Vessel::Paper | Vessel::X4 => (1.0, 1.0),
        }
    }
}

/// The largest yaw moment the thrusters can give within their limits, N m:
/// `max |sum_k B_3k f_k|` over the box `lower <= f <= upper`.
pub fn yaw_authority(b: &[Vec<f64>; 3], lower: &[f64], upper: &[f64]) -> f64 {
    crate::model::axis_authority(&b[2], lower, upper)
}

/// The training campaign's excitation spans at least this many of the hull's
/// slowest time constants ([`Setup::excitation`]).
pub const EXCITATION_TIME_CONSTANTS: f64 = 10.0;

/// A vessel's model, base truth and the scales its truths are drawn at.
#[derive(Clone, Debug)]
pub struct Setup {
    /// The vessel.
    pub vessel: Vessel,
    /// The model handed to the diagnosis.
    pub model: crate::model::VesselModel,
    /// The vessel's truth scenario as it ships (the paper's: [`Scenario::paper`]).
    pub truth: Scenario,
    /// Mean thrust range of a thruster (upper minus lower limit), N (the paper's 12 N).
    pub range: f64,
    /// Largest command magnitude, N (the paper's 6 N).
    pub bound: f64,
    /// Thrust scale against the paper's: `range / 12 N`.
    pub thrust_scale: f64,
    /// Yaw authority against the paper's 8.1 N m ([`yaw_authority`]).
    pub yaw_scale: f64,
    /// Each axis's authority against the paper's (12 N in surge and sway,
    /// 8.1 N m in yaw; [`crate::model::axis_authority`]): the scale of the
    /// crew's random walk ([`Setup::crew`]).
    pub walk_scale: [f64; 3],
    /// Seconds of random-walk excitation in the training campaign: the
    /// paper's 120 s, or ten of the hull's slowest time constants
    /// (`M_ii / D_ii`) where that is longer, so that the recording spans the
    /// slowest mode ten times over, as a 120 s recording spans the paper's
    /// hull's 3 s forty times (X4: sway 33.8 / 0.89 = 38 s, so 380 s; the
    /// catamaran's 1.1 s and the paper's 3 s leave 120 s).
    pub excitation: f64,
}

impl Setup {
    /// The setup of `vessel`.
    pub fn of(vessel: Vessel) -> Setup {
        let model = crate::model::VesselModel::parse(vessel.model_source(), &format!("{}.toml", vessel.id()))
            .expect("the shipped specs are valid");
        let truth = match vessel.scenario_source() {
            None => Scenario::paper(),
            Some(src) => Scenario::parse(src, &format!("scenarios/{}.toml", vessel.id()))
                .expect("the shipped scenarios are valid"),
        };
        let (lo, hi) = (&model.spec.input_lower, &model.spec.input_upper);
        let nu = model.nu();
        let range = (0..nu).map(|k| hi[k] - lo[k]).sum::<f64>() / nu as f64;
        let bound = lo.iter().chain(hi.iter()).fold(0.0f64, |m, x| m.max(x.abs()));
        let paper = crate::model::VesselModel::parse(SIM_HULL, "sim_hull.toml").expect("the fixture is valid");
        let walk_scale: [f64; 3] = std::array::from_fn(|i| {
            let (own, theirs) = (&model.spec, &paper.spec);
            crate::model::axis_authority(&own.thrust_matrix[i], &own.input_lower, &own.input_upper)
                / crate::model::axis_authority(&theirs.thrust_matrix[i], &theirs.input_lower, &theirs.input_upper)
        });
        let yaw_scale = walk_scale[2];
        let slowest = (0..3).map(|i| model.spec.mass[i][i] / model.spec.damping[i]).fold(0.0, f64::max);
        let excitation = f64::max(Campaign::default().excitation, (EXCITATION_TIME_CONSTANTS * slowest).round());
        Setup { vessel, model, truth, range, bound, thrust_scale: range / 12.0, yaw_scale, walk_scale, excitation }
    }

    /// The base truth: the vessel's scenario with the model's own hull
    /// (its mass matrix and linear damping, no quadratic damping) and its
    /// thrusters as the scenario places them, with no actuator effect but the
    /// propellers' own limits, in calm water with the default centimetre noise.
    /// The scenario's own extras (the catamaran's yaw and cross-flow drag and
    /// 0.3 s lag, X4's quadratic damping and 0.1 s lag) are left out: each case
    /// adds only its own effect, as the paper's cases do on [`SIM_HULL`].
    pub fn base(&self) -> Scenario {
        let mut s = self.truth.clone();
        if self.vessel != Vessel::Paper {
            let spec = &self.model.spec;
            s.vessel.mass = spec.mass;
            s.vessel.damping = spec.damping;
            s.vessel.damping_quadratic = spec.damping_quadratic;
            let limits = (s.vessel.actuators.thrust_min.clone(), s.vessel.actuators.thrust_max.clone());
            s.vessel.actuators = Default::default();
            (s.vessel.actuators.thrust_min, s.vessel.actuators.thrust_max) = limits;
        }
        quiet(&mut s);
        s
    }

    /// The crew of the vessel's campaigns. It commands within the spec's
    /// bounds and allocates through the spec's thrust matrix (least squares,
    /// `B^+`, for the catamaran's rank-2 layout); its tracker's feedforward is
    /// the spec's hull. The random walk (eq. 32: the paper's 3, 3 N/sqrt(s)
    /// and 0.6 N m/sqrt(s) decaying at `gamma` = 0.3/s, a stationary spread
    /// of 3.9 N and 0.77 N m, 32 % and 9.6 % of the paper's authority along
    /// each axis) is scaled per axis by [`Setup::walk_scale`], the vessel's
    /// authority along the axis against the paper's: each hull is driven
    /// with the same share of what its thrusters can give. No cap at the
    /// paper's speed spread: on a lightly damped hull (X4's surge time
    /// constant is 36 s) such a cap holds the forces, and every effect that
    /// scales with them, near the measurement noise. The
    /// per-thruster dither is the paper's 1 N times `thrust_scale`. A layout
    /// with sway authority holds a wandering heading under the walk
    /// ([`sim::campaign::HeadingHold`]'s default, a DP heading loop below the
    /// wave band on wave-filtered measurements): X4, whose sway mass is 1.3
    /// times its surge mass, otherwise turns broadside and a surge walk
    /// drives mostly sway (the clean case, seed 1, over the walk: speed
    /// spreads of 0.19 m/s in surge against 0.72 m/s in sway; 0.47 and
    /// 0.70 m/s with the hold, the heading's 0.78 rad; the hold before, at
    /// 2 rad/s on the raw measurements, gave 0.64 and 0.57 m/s and 0.60 rad,
    /// but its commands answered the waves). A layout without
    /// sway authority turns freely, since its turns are what excites sway,
    /// and is steered onto the path by line of sight (4 s of the reference's
    /// speed). `None` for the paper's vessel ([`record`]'s crew).
    pub fn crew(&self) -> Option<Crew> {
        if self.vessel == Vessel::Paper {
            return None;
        }
        let spec = &self.model.spec;
        let sim::excitation::Kind::RandomWalk { intensity, decay } = sim::excitation::Kind::WALK else {
            unreachable!("the campaign's walk is a random walk")
        };
        let k = self.walk_scale;
        let b = &spec.thrust_matrix;
        let sway = sim::allocation::has_sway_authority(&[b[0].clone(), b[1].clone(), b[2].clone()]);
        let lookahead = (!sway).then(|| 4.0 * self.truth.reference.speed.abs().max(0.1));
        Some(Crew {
            lower: spec.input_lower.clone(),
            upper: spec.input_upper.clone(),
            hull: sim::vessel::VesselParams {
                mass: spec.mass,
                damping: spec.damping,
                damping_quadratic: spec.damping_quadratic,
                ..Default::default()
            },
            walk: sim::excitation::Kind::RandomWalk { intensity: std::array::from_fn(|i| intensity[i] * k[i]), decay },
            dither: self.thrust_scale,
            lookahead,
            // Only a layout with sway authority: without it, the turns are what excites sway.
            heading_hold: sway.then(sim::campaign::HeadingHold::default),
        })
    }
}

/// [`draw`] on another vessel: the truth `c` put into the scenario with
/// parameters drawn from the paper's ranges scaled to the vessel of `v`.
///
/// Each range is the paper's as a fraction of what it scales with on the
/// paper's vessel, applied to this vessel's own value (`M`, `D` the spec's;
/// `R` the mean thrust range of a thruster, `B` the largest command
/// magnitude, `s_F`, `s_N` the scenario's environment scale,
/// [`Vessel::environment_scale`]); the tolerances scale alike:
///
/// | truth | drawn from |
/// |---|---|
/// | `quadratic_damping` | `X_\|u\|u` 0.5-1.17 `D_11`, `Y_\|v\|v` 0.625-1.25 `D_22`, `N_\|r\|r` 0.22-0.52 `D_33` (per m/s, rad/s) |
/// | `linear_damping_error` | `X_u` 1.25-1.58 `D_11`, `N_r` 1.26-1.56 `D_33` |
/// | `inertia_error` | `m11` 1.21-1.46 `M_11` (tolerance `M_11 / 12`) |
/// | `added_mass_coupling` | `m23` the model's plus 0.1-0.167 `sqrt(M_22 M_33)` |
/// | `current`, `wind`, `actuator_lag`, `input_delay`, `thruster_efficiency`, `thruster_asymmetry` | the paper's (speeds, times and ratios) |
/// | `waves` | frequency the paper's; drift 0.7-1.3 N `s_F`, moment 0.07-0.13 N m `s_N`, half Table I's oscillation times `s_F`, `s_N` |
/// | `thruster_deadzone` | 0.05-0.133 `R` |
/// | `thruster_saturation` | 0.5-0.75 `B` |
/// | `thruster_geometry` | one random thruster turned by 0.06-0.15 rad either way about its true mount (the spec's thrusters are placed, not given by `a`, `b`); where the spec's matrix puts the thruster elsewhere on its thrust line, the shift `dy = (x_model - x_true) tan(da)` too |
pub fn draw_scaled(c: Concealed, s: &mut Scenario, r: &mut Draws, v: &Setup) -> Vec<Truth> {
    use sim::vessel::{DeadzoneForm, SaturationForm};
    use Effect::*;
    let e = c.effect;
    let spec = &v.model.spec;
    let (m, d) = (spec.mass, spec.damping);
    let (sf, sn) = v.vessel.environment_scale();
    let seconds = v.excitation + Campaign::default().tracking;
    if let Some(truths) = draw_new(c, s, r, d, v.model.nu(), v.thrust_scale, seconds) {
        return truths;
    }
    match e {
        QuadraticDamping => {
            let q =
                [r.uniform(0.5, 7.0 / 6.0) * d[0], r.uniform(0.625, 1.25) * d[1], r.uniform(0.3, 0.7) / 1.35 * d[2]];
            s.vessel.damping_quadratic = q;
            vec![
                t(e, "X_|u|u", q[0], 0.15 * q[0]),
                t(e, "Y_|v|v", q[1], 0.15 * q[1]),
                t(e, "N_|r|r", q[2], 0.15 * q[2]),
            ]
        }
        LinearDampingError => {
            let (x, n) = (r.uniform(7.5, 9.5) / 6.0 * d[0], r.uniform(1.7, 2.1) / 1.35 * d[2]);
            s.vessel.damping[0] = x;
            s.vessel.damping[2] = n;
            vec![t(e, "X_u", x, 0.1 * x), t(e, "N_r", n, 0.1 * n)]
        }
        InertiaError => {
            let m11 = r.uniform(14.5, 17.5) / 12.0 * m[0][0];
            s.vessel.mass[0][0] = m11;
            vec![t(e, "m11", m11, m[0][0] / 12.0)]
        }
        AddedMassCoupling => {
            let scale = (m[1][1] * m[2][2]).sqrt() / 6.0;
            let m23 = m[1][2] + r.uniform(0.6, 1.0) * scale;
            s.vessel.mass[1][2] = m23;
            s.vessel.mass[2][1] = m23;
            vec![t(e, "m23", m23, 0.1 * scale)]
        }
        Waves => {
            let (w, f, dir, mo) = (
                r.uniform(1.6, 2.4),
                r.uniform(0.7, 1.3) * sf,
                r.uniform(-std::f64::consts::PI, std::f64::consts::PI),
                r.uniform(0.07, 0.13) * sn,
            );
            s.waves.enabled = true;
            s.waves.frequency = w;
            s.waves.force_drift = f;
            s.waves.direction = dir;
            s.waves.moment_drift = mo;
            s.waves.force_noise = sf;
            s.waves.moment_noise = 0.1 * sn;
            vec![
                t(e, "frequency", w, 0.25),
                t(e, "drift_force", f, 0.2 * sf),
                t(e, "drift_direction", dir, 0.2),
                t(e, "drift_moment", mo, 0.02 * sn),
            ]
        }
        ThrusterEfficiency => {
            let nu = v.model.nu();
            let (k, f) = (r.index(nu), r.uniform(0.5, 0.8));
            s.vessel.actuators.efficiency.set(k, f, nu);
            vec![t(e, per_thruster("f", k), f, 0.03)]
        }
        ThrusterDeadzone => {
            let z = r.uniform(0.6, 1.6) / 12.0 * v.range;
            let a = &mut s.vessel.actuators;
            a.deadzone = z.into();
            a.deadzone_form = if c.form == 1 { DeadzoneForm::Band } else { DeadzoneForm::Cut };
            vec![t(e, "deadzone", z, 0.01 * v.range)]
        }
        ThrusterSaturation => {
            let z = r.uniform(3.0, 4.5) / 6.0 * v.bound;
            let a = &mut s.vessel.actuators;
            a.saturation = z.into();
            a.saturation_form = if c.form == 1 { SaturationForm::Smooth } else { SaturationForm::Hard };
            vec![t(e, "saturation", z, if c.form == 1 { 0.05 } else { 1.0 / 30.0 } * v.bound)]
        }
        ThrusterGeometry => {
            let nu = v.model.nu();
            let k = r.index(nu);
            let sign = if r.uniform(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
            let da = sign * r.uniform(0.06, 0.15);
            let mut placements: Vec<sim::vessel::Placement> = s
                .vessel
                .thrusters
                .as_ref()
                .and_then(|t| t.layout.clone())
                .expect("a vessel's scenario places its thrusters (`layout`)");
            let truth_mount = (placements[k].x, placements[k].y);
            placements[k].angle_deg += da.to_degrees();
            s.vessel.thrusters = Some(sim::vessel::Thrusters { matrix: None, layout: Some(placements) });
            let mut truths = vec![t(e, per_thruster("angle", k), da, 0.015)];
            if let Some(p) = v.model.thrusters[k].placement {
                let off = p.x - truth_mount.0;
                if p.shift == crate::model::Shift::Y && off.abs() > 1e-9 {
                    truths.push(t(e, per_thruster("dy", k), off * da.tan(), 0.03));
                }
            }
            truths
        }
        ThrusterAsymmetry if c.form == 1 => {
            let nu = v.model.nu();
            let ratios: Vec<f64> = (0..nu).map(|_| r.uniform(0.55, 0.85)).collect();
            s.vessel.actuators.reverse_ratio = sim::actuators::PerThruster::Each(ratios.clone());
            (0..nu).map(|k| t(e, per_thruster("r", k), ratios[k], 0.05)).collect()
        }
        ThrusterAsymmetry => {
            let ratio = r.uniform(0.6, 0.8);
            s.vessel.actuators.reverse_ratio = ratio.into();
            vec![t(e, "reverse_ratio", ratio, 0.05)]
        }
        // Speeds and times: the paper's.
        Current | Wind | ActuatorLag | InputDelay => draw(c, s, r),
        CrossDamping | CrossQuadraticDamping | ThrustSpeedLoss | Unexplained => unreachable!("drawn by draw_new"),
    }
}

/// [`scenario`] on another vessel: the base truth ([`Setup::base`]) with the
/// truths drawn by [`draw_scaled`], or the whole truth scenario.
pub(super) fn vessel_scenario(case: &Case, v: &Setup, seed: u64) -> (Scenario, Vec<Truth>) {
    let mut truths = case.fixed_truths.clone();
    let mut s = if case.whole_truth {
        let mut s = v.truth.clone();
        s.noise.enabled = true;
        s
    } else {
        v.base()
    };
    s.simulation.seed = seed;
    let mut draws = Draws::new(seed, &case.name);
    for c in &case.concealed {
        truths.extend(draw_scaled(*c, &mut s, &mut draws, v));
    }
    if let Some(b) = case.beyond {
        b.draw(&mut s, &mut draws, v.model.spec.damping, v.thrust_scale);
    }
    if case.full_waves {
        let (sf, sn) = v.vessel.environment_scale();
        s.waves.force_noise = 2.0 * sf;
        s.waves.moment_noise = 0.2 * sn;
    }
    (s, truths)
}

/// [`recordings`] on another vessel: its crew ([`Setup::crew`]) allocating
/// through the spec's thrust matrix (the layout the crew believes in, whatever
/// the truth's), [`Setup::excitation`] seconds of walk and 60 s of tracking;
/// the held-out recording 60 + 60 s, as the paper's.
pub fn vessel_recordings(v: &Setup, scenario: &Scenario, seed: u64) -> (Recording, Recording) {
    let Some(crew) = v.crew() else { return recordings(scenario, seed) };
    let b = v.model.spec.thrust_matrix.clone();
    let campaign = Campaign { seed, thrust_matrix: Some(b), excitation: v.excitation, ..Default::default() };
    let train = record_by(scenario, &campaign, &crew);
    let mut other = scenario.clone();
    other.simulation.seed = seed.wrapping_add(1000);
    other.vessel.drift.start = scenario.vessel.drift.start + train.samples.last().map_or(0.0, |s| s.t) + train.dt;
    let held = Campaign { seed: seed.wrapping_add(1000), excitation: 60.0, tracking: 60.0, ..campaign };
    (train, record_by(&other, &held, &crew))
}
