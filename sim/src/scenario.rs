//! Scenarios: everything the simulator needs, from TOML, with the paper's
//! experiment (Table I "Sim" vessel, waves, wind and current on, the 0.2 m/s
//! sinusoid from a 0.5 m offset) as the default of every key.

use crate::actuators::PerThruster;
use crate::disturbance::{CurrentParams, Disturbances, WaveParams, WindParams};
use crate::reference::SinusoidParams;
use crate::vessel::{Environment, Vessel, VesselParams};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;

/// Timing, seeding and the start of a run.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationParams {
    /// Seed of every random source (disturbances, noise, start offset).
    pub seed: u64,
    /// Length of a run, s.
    pub duration: f64,
    /// Control period, s (must match the controller's `dt`).
    pub dt: f64,
    /// RK4 substeps per control period (thrust held over the period).
    pub substeps: usize,
    /// Distance of the start from the reference, m, in a seeded random direction.
    pub start_offset: f64,
    /// Seconds excluded from the error metrics at the start.
    pub convergence_time: f64,
}

impl Default for SimulationParams {
    fn default() -> Self {
        Self { seed: 1, duration: 180.0, dt: 0.1, substeps: 10, start_offset: 0.5, convergence_time: 20.0 }
    }
}

/// Measurement noise (centimetre level, like LiDAR-inertial odometry); off by default.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseParams {
    /// Whether measurements are noisy.
    pub enabled: bool,
    /// Standard deviation of x and y, m.
    pub position: f64,
    /// Standard deviation of the heading, rad.
    pub heading: f64,
    /// Standard deviation of u and v, m/s.
    pub velocity: f64,
    /// Standard deviation of r, rad/s.
    pub yaw_rate: f64,
}

impl NoiseParams {
    /// The standard deviations per measured state `[x, y, psi, u, v, r]`.
    pub fn standard_deviations(&self) -> [f64; 6] {
        [self.position, self.position, self.heading, self.velocity, self.velocity, self.yaw_rate]
    }
}

impl Default for NoiseParams {
    fn default() -> Self {
        Self { enabled: false, position: 0.01, heading: 0.005, velocity: 0.01, yaw_rate: 0.005 }
    }
}

/// A whole scenario.
#[derive(Clone, Debug, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// `[simulation]`.
    pub simulation: SimulationParams,
    /// `[vessel]`, with `[vessel.thrusters]`, `[vessel.actuators]` and `[vessel.propellers]`.
    pub vessel: VesselParams,
    /// `[waves]`.
    pub waves: WaveParams,
    /// `[wind]`.
    pub wind: WindParams,
    /// `[current]`.
    pub current: CurrentParams,
    /// `[noise]`.
    pub noise: NoiseParams,
    /// `[reference]`.
    pub reference: SinusoidParams,
    /// `[[change]]`: conditions that change during the run, in time order.
    #[serde(rename = "change")]
    pub changes: Vec<Change>,
}

/// A change of conditions at a time of the run (`[[change]]`): every key given
/// replaces the scenario's value from `at` on; keys left out stay as they were.
/// For example, the current doubling mid-run:
///
/// ```toml
/// [[change]]
/// at = 60.0
/// current_mean = 0.3
/// current_limits = [0.0, 0.6]
/// ```
#[derive(Clone, Debug, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Change {
    /// When, s from the start.
    pub at: f64,
    /// `current.mean`, m/s.
    pub current_mean: Option<f64>,
    /// `current.limits`, m/s.
    pub current_limits: Option<[f64; 2]>,
    /// `current.direction`, rad.
    pub current_direction: Option<f64>,
    /// `wind.speed`, m/s.
    pub wind_speed: Option<f64>,
    /// `wind.direction`, rad.
    pub wind_direction: Option<f64>,
    /// `vessel.actuators.efficiency`: one number for all thrusters, or one each.
    pub efficiency: Option<PerThruster>,
}

impl Change {
    fn apply(&self, world: &mut Simulator) {
        let d = &mut world.disturbances;
        if let Some(v) = self.current_mean {
            d.current.mean = v;
        }
        if let Some(v) = self.current_limits {
            d.current.limits = v;
        }
        if let Some(v) = self.current_direction {
            d.current.direction = v;
        }
        if let Some(v) = self.wind_speed {
            d.wind.speed = v;
        }
        if let Some(v) = self.wind_direction {
            d.wind.direction = v;
        }
        if let Some(v) = &self.efficiency {
            world.vessel.params.actuators.efficiency = v.clone();
        }
    }
}

/// A scenario file that does not parse or does not make sense.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// TOML or value error, with its position.
    #[error("{file}:{line}:{column}: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
}

/// The longest simulation a scenario may ask for, s: the closed loop keeps
/// every sample and a reference table, so a mistyped duration must not become
/// gigabytes of memory.
pub const MAX_DURATION: f64 = 86_400.0;

/// The byte offset of `path` (e.g. `["reference", "speed"]`) in TOML text,
/// from the parser's own spans: the key's, else that of the nearest enclosing
/// table written in the file, else 0 (every value taken from the defaults).
/// Checks that run after deserialising point their errors at it; `asv train`
/// uses it for its settings file too.
pub fn toml_key_offset(src: &str, path: &[&str]) -> usize {
    let Ok(root) = toml::de::DeTable::parse(src) else { return 0 };
    let (mut table, mut offset) = (root.get_ref(), 0);
    for key in path {
        let Some((k, v)) = table.get_key_value(*key) else { break };
        offset = k.span().start;
        match v.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    offset
}

/// Whether the TOML text `src` holds the key at `path` (tables, then the key).
fn toml_has_key(src: &str, path: &[&str]) -> bool {
    let Ok(root) = toml::de::DeTable::parse(src) else { return false };
    let Some((last, tables)) = path.split_last() else { return false };
    let mut table = root.get_ref();
    for key in tables {
        match table.get(*key).map(|v| v.get_ref()) {
            Some(toml::de::DeValue::Table(t)) => table = t,
            _ => return false,
        }
    }
    table.contains_key(*last)
}

/// The most thrusters a scenario's vessel may have: far more than any surface
/// vessel carries, few enough that a mistyped matrix stays small.
pub const MAX_THRUSTERS: usize = 64;

/// Checks `[vessel.thrusters]` and returns the thruster count K, or the key
/// path to point at and what is wrong.
/// Whether `m` is symmetric (to 1e-9 of its largest entry) with positive
/// leading principal minors (Sylvester's criterion): a mass matrix.
fn symmetric_positive_definite(m: &[[f64; 3]; 3]) -> bool {
    let scale = m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    let symmetric = (0..3).all(|i| (0..3).all(|j| (m[i][j] - m[j][i]).abs() <= 1e-9 * scale));
    let d1 = m[0][0];
    let d2 = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let d3 = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    m.iter().flatten().all(|v| v.is_finite()) && symmetric && d1 > 0.0 && d2 > 0.0 && d3 > 0.0
}

fn check_thrusters(v: &VesselParams) -> Result<usize, (Vec<&'static str>, String)> {
    let here = |key: &'static str| vec!["vessel", "thrusters", key];
    let Some(t) = &v.thrusters else { return Ok(4) };
    let paper = VesselParams::default();
    for (key, value, default) in [("a", v.a, paper.a), ("b", v.b, paper.b)] {
        if value != default {
            return Err((
                vec!["vessel", key],
                format!(
                    "vessel.{key} places the paper's four thrusters, but [vessel.thrusters] gives the layout; \
                     remove vessel.{key} (or [vessel.thrusters])"
                ),
            ));
        }
    }
    let nu = match (&t.matrix, &t.layout) {
        (Some(m), None) => {
            let k = m.first().map_or(0, Vec::len);
            if m.len() != 3 || m.iter().any(|row| row.len() != k) {
                let shape: Vec<String> = m.iter().map(|r| r.len().to_string()).collect();
                return Err((
                    here("matrix"),
                    format!(
                        "vessel.thrusters.matrix must be 3 rows (X, Y, N) of K numbers each (one column per \
                         thruster), found {} rows of lengths [{}]",
                        m.len(),
                        shape.join(", ")
                    ),
                ));
            }
            if m.iter().flatten().any(|x| !x.is_finite()) {
                return Err((here("matrix"), "vessel.thrusters.matrix must hold finite numbers".to_string()));
            }
            (k, "matrix")
        }
        (None, Some(l)) => {
            if let Some(i) = l.iter().position(|p| ![p.x, p.y, p.angle_deg].iter().all(|x| x.is_finite())) {
                return Err((
                    here("layout"),
                    format!("vessel.thrusters.layout[{i}] must have finite x, y (m) and angle_deg (degrees)"),
                ));
            }
            (l.len(), "layout")
        }
        _ => {
            return Err((
                vec!["vessel", "thrusters"],
                "[vessel.thrusters] needs exactly one of `matrix` (3 x K, rows X, Y, N) or `layout` \
                 (a list of { x = .., y = .., angle_deg = .. })"
                    .to_string(),
            ))
        }
    };
    let (k, key) = nu;
    if !(1..=MAX_THRUSTERS).contains(&k) {
        return Err((
            here(key),
            format!("vessel.thrusters.{key} needs between 1 and {MAX_THRUSTERS} thrusters, found {k}"),
        ));
    }
    if crate::allocation::rank(&v.thrust_matrix()) == 0 {
        return Err((here(key), format!("vessel.thrusters.{key} gives no force or moment at all (B has rank 0)")));
    }
    Ok(k)
}

impl Scenario {
    /// The paper's experiment.
    pub fn paper() -> Scenario {
        Scenario::default()
    }

    /// Parses a scenario; `file` names it in errors.
    pub fn parse(src: &str, file: &str) -> Result<Scenario, ScenarioError> {
        let at = |offset: usize, message: String| {
            let before = &src[..offset.min(src.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            ScenarioError::Invalid { file: file.to_string(), line, column, message }
        };
        let s: Scenario =
            toml::from_str(src).map_err(|e| at(e.span().map_or(0, |r| r.start), e.message().to_string()))?;
        let sim = &s.simulation;
        let located = |path: &[&str], message: String| at(toml_key_offset(src, path), message);
        let nu = check_thrusters(&s.vessel).map_err(|(path, message)| located(&path, message))?;
        if let Err((key, message)) = s.vessel.actuators.check(nu) {
            return Err(located(&["vessel", "actuators", key], message));
        }
        if let Some(Err((key, message))) = s.vessel.propellers.as_ref().map(|p| p.check(nu)) {
            return Err(located(&["vessel", "propellers", key], message));
        }
        // (holds, table, key the error points at, what was expected)
        let checks: [(bool, &str, &str, &str); 12] = [
            (
                sim.dt > 0.0 && sim.dt.is_finite(),
                "simulation",
                "dt",
                "simulation.dt must be a positive number of seconds",
            ),
            (
                sim.duration > 0.0 && sim.duration <= MAX_DURATION,
                "simulation",
                "duration",
                "simulation.duration must be positive and at most 86400 s (one day)",
            ),
            (
                (1..=1000).contains(&sim.substeps),
                "simulation",
                "substeps",
                "simulation.substeps must be between 1 and 1000",
            ),
            (
                symmetric_positive_definite(&s.vessel.mass),
                "vessel",
                "mass",
                "vessel.mass must be symmetric positive definite",
            ),
            // The simulator clamps by these; a reversed or NaN range would panic there
            // (the actuators' own ranges are checked by `Actuators::check` above).
            (
                s.current.limits[0] <= s.current.limits[1],
                "current",
                "limits",
                "current.limits must be [low, high] with low <= high",
            ),
            (
                s.wind.gust_intensity >= 0.0 && s.wind.gust_intensity.is_finite(),
                "wind",
                "gust_intensity",
                "wind.gust_intensity must be a finite standard deviation >= 0 m/s (0 for a steady wind)",
            ),
            (
                s.wind.gust_time_constant > 0.0 && s.wind.gust_time_constant.is_finite(),
                "wind",
                "gust_time_constant",
                "wind.gust_time_constant must be a positive, finite number of seconds",
            ),
            (
                s.current.turn_rate.is_finite(),
                "current",
                "turn_rate",
                "current.turn_rate must be a finite number of rad/s (0 for a fixed direction)",
            ),
            (s.reference.speed > 0.0, "reference", "speed", "reference.speed must be positive"),
            (s.reference.wavelength > 0.0, "reference", "wavelength", "reference.wavelength must be positive"),
            (
                s.reference.crab_time_constant > 0.0 && s.reference.crab_time_constant.is_finite(),
                "reference",
                "crab_time_constant",
                "reference.crab_time_constant must be a positive, finite number of seconds",
            ),
            (
                s.reference.crab_limit > 0.0 && s.reference.crab_limit < std::f64::consts::FRAC_PI_2,
                "reference",
                "crab_limit",
                "reference.crab_limit must be between 0 and pi/2 rad",
            ),
        ];
        for (ok, table, key, message) in checks {
            if !ok {
                let path: Vec<&str> = table.split('.').chain([key]).collect();
                return Err(at(toml_key_offset(src, &path), message.to_string()));
            }
        }
        let mut previous = 0.0;
        for (i, c) in s.changes.iter().enumerate() {
            let finite = [c.current_mean, c.current_direction, c.wind_speed, c.wind_direction]
                .iter()
                .flatten()
                .chain(c.current_limits.iter().flatten())
                .all(|v| v.is_finite())
                && c.efficiency.as_ref().is_none_or(|e| e.all(f64::is_finite));
            let efficiency_fits = c.efficiency.as_ref().is_none_or(|e| e.fits(nu));
            let problem = if !(c.at >= previous && c.at.is_finite()) {
                Some("must come in time order, at a finite time >= 0".to_string())
            } else if !finite {
                Some("has a value that is not a finite number".to_string())
            } else if !efficiency_fits {
                Some(format!("efficiency needs one number for all thrusters, or {nu} (the vessel's thrusters)"))
            } else if c.current_limits.is_some_and(|l| !(l[0] <= l[1])) {
                Some("current_limits must be [low, high] with low <= high".to_string())
            } else {
                None
            };
            if let Some(problem) = problem {
                // Point at the i-th [[change]] table.
                let offset = src.match_indices("[[change]]").nth(i).map_or(0, |m| m.0);
                return Err(at(offset, format!("[[change]] number {} (at = {}) {problem}", i + 1, c.at)));
            }
            previous = c.at;
        }
        crate::vessel::check_terms(&s.vessel, nu).map_err(|(path, message)| located(&path, message))?;
        // `loss_efficiency` defaults to 0, so a `loss_thruster` alone would take the
        // thruster away from the start: the fraction it keeps must be written out.
        let drift = &s.vessel.drift;
        if drift.loss_thruster.is_some() && !toml_has_key(src, &["vessel", "drift", "loss_efficiency"]) {
            return Err(located(
                &["vessel", "drift", "loss_thruster"],
                "vessel.drift.loss_thruster needs loss_efficiency, the fraction of its thrust the thruster keeps from loss_at on (0 removes it)".into(),
            ));
        }
        if !(0.0..=1.0).contains(&drift.loss_efficiency) {
            return Err(located(
                &["vessel", "drift", "loss_efficiency"],
                format!(
                    "vessel.drift.loss_efficiency must be a fraction of the thrust, 0 to 1, found {}",
                    drift.loss_efficiency
                ),
            ));
        }
        Ok(s)
    }

    /// Reads and parses a scenario file.
    pub fn load(path: &std::path::Path) -> Result<Scenario, ScenarioError> {
        let src = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { path: path.display().to_string(), source })?;
        Scenario::parse(&src, &path.display().to_string())
    }
}

/// The simulated world: vessel, disturbances and sensor.
#[derive(Clone, Debug)]
pub struct Simulator {
    /// The vessel.
    pub vessel: Vessel,
    /// The environment.
    pub disturbances: Disturbances,
    noise: NoiseParams,
    rng: StdRng,
    dt: f64,
    substeps: usize,
    t: f64,
    changes: Vec<Change>,
    /// Changes applied so far.
    applied: usize,
}

impl Simulator {
    /// The world of `scenario` with the vessel at `q0`.
    pub fn new(scenario: &Scenario, q0: [f64; 6]) -> Simulator {
        let seed = scenario.simulation.seed;
        let vessel = Vessel::new(scenario.vessel.clone(), q0).expect("validated by Scenario::parse");
        let disturbances = Disturbances::new(
            scenario.waves.clone(),
            scenario.wind.clone(),
            scenario.current.clone(),
            seed.wrapping_mul(0x9e37_79b9_7f4a_7c15).wrapping_add(1),
        );
        Simulator {
            vessel,
            disturbances,
            noise: scenario.noise.clone(),
            rng: StdRng::seed_from_u64(seed.wrapping_add(2)),
            dt: scenario.simulation.dt,
            substeps: scenario.simulation.substeps,
            t: 0.0,
            changes: scenario.changes.clone(),
            applied: 0,
        }
    }

    /// The start of a run: the reference's first state displaced by
    /// `start_offset` in a seeded random direction.
    pub fn start(scenario: &Scenario, reference0: [f64; 6]) -> [f64; 6] {
        let mut rng = StdRng::seed_from_u64(scenario.simulation.seed.wrapping_add(3));
        let angle: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let mut q = reference0;
        q[0] += scenario.simulation.start_offset * angle.cos();
        q[1] += scenario.simulation.start_offset * angle.sin();
        q
    }

    /// Time since the start, s.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The true state.
    pub fn state(&self) -> [f64; 6] {
        self.vessel.q
    }

    /// What the sensors report: the true state plus noise when enabled.
    pub fn measure(&mut self) -> [f64; 6] {
        let mut q = self.vessel.q;
        if self.noise.enabled {
            let sd = self.noise.standard_deviations();
            for i in 0..6 {
                let w: f64 = StandardNormal.sample(&mut self.rng);
                q[i] += sd[i] * w;
            }
        }
        q
    }

    /// The environment acting now (for logging).
    pub fn environment(&self) -> Environment {
        self.disturbances.environment(&self.vessel.q)
    }

    /// One control period with `command` (one number per thruster) held.
    ///
    /// # Panics
    ///
    /// If `command` does not hold one number per thruster (see [`Vessel::substep`]).
    pub fn step(&mut self, command: &[f64]) {
        // Changes due by now act from this period on (a change is due at the
        // first period that starts at or after its time, within rounding).
        while let Some(c) = self.changes.get(self.applied).filter(|c| c.at <= self.t + 1e-9).cloned() {
            c.apply(self);
            self.applied += 1;
        }
        let h = self.dt / self.substeps as f64;
        for _ in 0..self.substeps {
            let env = self.disturbances.environment(&self.vessel.q);
            self.vessel.substep(command, &env, h);
            self.disturbances.step(h);
        }
        self.t += self.dt;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_the_paper_and_files_override_keys() {
        let s = Scenario::parse("", "x.toml").unwrap();
        assert_eq!(s, Scenario::paper());
        assert_eq!(s.vessel.mass[1][1], 24.0);
        assert_eq!(s.wind.speed, 4.1);
        let s = Scenario::parse("[wind]\nenabled = false\n[vessel.actuators]\nlag = 0.2\n", "x.toml").unwrap();
        assert!(!s.wind.enabled);
        assert_eq!(s.vessel.actuators.lag, PerThruster::All(0.2));
    }

    /// The documented scenario file is the built-in default, key for key.
    #[test]
    fn the_documented_paper_scenario_is_the_default() {
        let src = include_str!("../../scenarios/paper.toml");
        let mut s = Scenario::parse(src, "paper.toml").unwrap();
        // Areas are written rounded in the file; compare them to the products.
        assert!((s.wind.frontal_area - 0.45 * 0.14).abs() < 1e-15);
        assert!((s.wind.lateral_area - 0.90 * 0.14).abs() < 1e-15);
        s.wind.frontal_area = 0.45 * 0.14;
        s.wind.lateral_area = 0.90 * 0.14;
        assert_eq!(s, Scenario::paper());
    }

    /// What the simulator cannot build is refused by the parser, located,
    /// rather than a panic when the run starts; what it can build runs.
    #[test]
    fn vessel_terms_the_simulator_cannot_build_are_located_errors() {
        let ok = "[[vessel.extra]]\naxis = 2\ncoefficient = -0.2\nfactors = [\"v\", { thrust = 3 }]\n\n\
                  [vessel.thrust_loss]\nform = \"deduction\"\ncoefficient = [0.1, 0.1, 0.0, 0.0]\n\n\
                  [vessel.drift]\nloss_thruster = 3\nloss_at = 1.0\nloss_efficiency = 0.5\n";
        let s = Scenario::parse(ok, "ok.toml").unwrap();
        let mut world = Simulator::new(&s, [0.0; 6]);
        world.step(&[1.0, 1.0, 0.5, -0.5]);
        assert!(world.vessel.q.iter().all(|v| v.is_finite()));
        for (bad, line, says) in [
            (ok.replace("axis = 2", "axis = 3"), 1, "axis must be 0 (surge), 1 (sway) or 2 (yaw), found 3"),
            (
                ok.replace("{ thrust = 3 }", "{ abs_thrust = 4 }"),
                1,
                "thruster 4 does not exist (0-based, the vessel has 4: 0..3)",
            ),
            (ok.replace("[0.1, 0.1, 0.0, 0.0]", "[0.1, 0.1]"), 8, "needs 4 finite numbers (one per thruster), found 2"),
            (ok.replace("loss_thruster = 3", "loss_thruster = 4"), 11, "loss_thruster: thruster 4 does not exist"),
            (ok.replace("loss_efficiency = 0.5\n", ""), 11, "loss_thruster needs loss_efficiency"),
            (ok.replace("loss_efficiency = 0.5", "loss_efficiency = 1.5"), 13, "loss_efficiency must be a fraction"),
            (
                "[vessel]\nmass = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]\n".to_string(),
                2,
                "symmetric positive definite",
            ),
            (
                "[vessel]\nmass = [[20.0, 1.0, 0.0], [0.0, 30.0, 0.0], [0.0, 0.0, 2.0]]\n".to_string(),
                2,
                "symmetric positive definite",
            ),
        ] {
            let e = Scenario::parse(&bad, "bad.toml").unwrap_err().to_string();
            assert!(e.starts_with(&format!("bad.toml:{line}:")) && e.contains(says), "{e}\n{bad}");
        }
    }

    #[test]
    fn bad_scenarios_are_located() {
        let e = Scenario::parse("[wind]\nspeeed = 3.0\n", "s.toml").unwrap_err().to_string();
        assert!(e.starts_with("s.toml:2:1:") && e.contains("speeed"), "{e}");
        let e = Scenario::parse("[simulation]\ndt = -1.0\n", "s.toml").unwrap_err().to_string();
        assert!(e.contains("dt must be"), "{e}");
        // Ranges the simulator clamps by (a panic there before they were checked).
        for (src, what) in [
            ("[vessel.actuators]\nsaturation = -1.0\n", "saturation must be"),
            ("[vessel.actuators]\nsaturation = nan\n", "saturation must be"),
            ("[current]\nlimits = [0.3, 0.1]\n", "current.limits must be"),
            ("[current]\nlimits = [nan, 0.1]\n", "current.limits must be"),
            // The held-out suite's keys.
            ("[wind]\ngust_intensity = -0.5\n", "wind.gust_intensity must be"),
            ("[wind]\ngust_intensity = inf\n", "wind.gust_intensity must be"),
            ("[wind]\ngust_intensity = nan\n", "wind.gust_intensity must be"),
            ("[wind]\ngust_time_constant = 0.0\n", "wind.gust_time_constant must be"),
            ("[wind]\ngust_time_constant = -3.0\n", "wind.gust_time_constant must be"),
            ("[wind]\ngust_time_constant = inf\n", "wind.gust_time_constant must be"),
            ("[current]\nturn_rate = nan\n", "current.turn_rate must be"),
            ("[current]\nturn_rate = -inf\n", "current.turn_rate must be"),
            // The course reference's keys.
            ("[reference]\ncrab_time_constant = 0.0\n", "reference.crab_time_constant must be"),
            ("[reference]\ncrab_time_constant = nan\n", "reference.crab_time_constant must be"),
            ("[reference]\ncrab_limit = 1.6\n", "reference.crab_limit must be"),
            ("[reference]\ncrab_limit = -0.1\n", "reference.crab_limit must be"),
            // Propeller maps.
            ("[vessel.propellers]\nk_forward = 0.0\n", "vessel.propellers.k_forward must be a positive"),
            ("[vessel.propellers]\nk_forward = [1.0, 1.0]\n", "vessel.propellers.k_forward does not have one value"),
            ("[vessel.propellers]\nk_reverse = -0.5\nk_forward = 1.0\n", "vessel.propellers.k_reverse must be"),
        ] {
            let e = Scenario::parse(src, "s.toml").unwrap_err().to_string();
            assert!(e.starts_with("s.toml:2:1:") && e.contains(what), "{e}");
        }
        // A heading mode that does not exist: serde's error at the value, with the choices.
        for (src, what) in [
            (
                "[reference]\nheading = \"sideways\"\n",
                "unknown variant `sideways`, expected one of `auto`, `path`, `course`",
            ),
            ("[reference]\nheading = 1\n", "wanted string or table"),
        ] {
            let e = Scenario::parse(src, "s.toml").unwrap_err().to_string();
            assert!(e.starts_with("s.toml:2:11:") && e.contains(what), "{e}");
        }
        // The offending key's own line, in its own table (`speed` is also a wind key).
        let src = "[wind]\nspeed = 3.0\n\n[reference]\namplitude = 1.0\nspeed = -0.2\n";
        let e = Scenario::parse(src, "s.toml").unwrap_err().to_string();
        assert!(e.starts_with("s.toml:6:1:") && e.contains("reference.speed must be positive"), "{e}");
        // A duration that would allocate without bound is refused (the fuzzing found it).
        for d in ["1e9", "inf", "0.0"] {
            let e = Scenario::parse(&format!("[simulation]\nseed = 3\nduration = {d}\n"), "s.toml").unwrap_err();
            let e = e.to_string();
            assert!(e.starts_with("s.toml:3:1:") && e.contains("at most 86400 s"), "{e}");
        }
        assert!(Scenario::parse("[simulation]\nduration = 86400.0\n", "s.toml").is_ok());
        // A gust key below others in its table: its own line and column.
        let src =
            "[current]\nturn_rate = 0.01\n\n[wind]\nspeed = 3.0\n  gust_intensity = 1.0\n  gust_time_constant = -2.0\n";
        let e = Scenario::parse(src, "s.toml").unwrap_err().to_string();
        assert!(e.starts_with("s.toml:7:3:") && e.contains("gust_time_constant must be"), "{e}");
    }

    /// The suite's keys read into their fields; left out, they are off.
    #[test]
    fn gust_and_turn_keys_read() {
        let src = "[wind]\ngust_intensity = 0.8\ngust_time_constant = 3.0\n[current]\nturn_rate = -0.01\n";
        let s = Scenario::parse(src, "s.toml").unwrap();
        assert_eq!((s.wind.gust_intensity, s.wind.gust_time_constant, s.current.turn_rate), (0.8, 3.0, -0.01));
        let p = Scenario::paper();
        assert_eq!((p.wind.gust_intensity, p.wind.gust_time_constant, p.current.turn_rate), (0.0, 5.0, 0.0));
        // A negative turn rate is a clockwise turn, not an error; zero gusts are a steady wind.
        assert!(Scenario::parse("[wind]\ngust_intensity = 0.0\n[current]\nturn_rate = -1.0\n", "s.toml").is_ok());
    }

    /// A thruster losing 40 % mid-run (`[[change]] efficiency`): the run is the
    /// healthy one until the change, and from the first period at or after `at`
    /// that thruster delivers 60 % of its command and the others all of theirs.
    #[test]
    fn a_thruster_losing_40_percent_mid_run() {
        let base = "[noise]\nenabled = true\n";
        let failing = format!("{base}[[change]]\nat = 75.3\nefficiency = [1.0, 1.0, 0.6, 1.0]\n");
        let (a, b) = (Scenario::parse(base, "a.toml").unwrap(), Scenario::parse(&failing, "b.toml").unwrap());
        let (mut wa, mut wb) = (Simulator::new(&a, [0.0; 6]), Simulator::new(&b, [0.0; 6]));
        let command = [1.0, 2.0, -1.5, 0.5];
        for k in 0..1800 {
            let (ma, mb) = (wa.measure(), wb.measure());
            if k <= 753 {
                assert_eq!(ma, mb, "the same measurements until the change acts (period {k})");
            }
            wa.step(&command);
            wb.step(&command);
            assert_eq!(wa.vessel.thrust, command);
            if k < 753 {
                assert_eq!(wa.state(), wb.state(), "identical before the change (period {k})");
                assert_eq!(wb.vessel.thrust, command);
            } else {
                let expected = [1.0, 2.0, -0.9, 0.5];
                for i in 0..4 {
                    assert!((wb.vessel.thrust[i] - expected[i]).abs() < 1e-15, "period {k}: {:?}", wb.vessel.thrust);
                }
            }
        }
        assert_eq!(wb.vessel.params.actuators.efficiency, [1.0, 1.0, 0.6, 1.0]);
        assert!(wa.state() != wb.state());
    }

    /// Without disturbances the simulator is the plain vessel: same result as
    /// stepping the vessel by hand.
    #[test]
    fn calm_water_simulation_is_the_vessel() {
        let mut s = Scenario::paper();
        s.waves.enabled = false;
        s.wind.enabled = false;
        s.current.enabled = false;
        let mut sim = Simulator::new(&s, [0.0; 6]);
        let mut v = Vessel::new(s.vessel.clone(), [0.0; 6]).unwrap();
        for _ in 0..50 {
            sim.step(&[1.0, 0.5, -0.3, 0.2]);
            for _ in 0..10 {
                v.substep(&[1.0, 0.5, -0.3, 0.2], &Environment::default(), 0.01);
            }
        }
        assert_eq!(sim.state(), v.q);
        assert!((sim.time() - 5.0).abs() < 1e-9);
    }

    /// A `[[change]]` acts from its time on, and only from then: before it the
    /// run is identical to the run without it; after it the current relaxes to
    /// the new mean (the Gauss-Markov process's stationary mean).
    #[test]
    fn a_change_acts_from_its_time_on() {
        let base = "[waves]\nenabled = false\n[wind]\nenabled = false\n[current]\nmean = 0.1\nlimits = [0.0, 0.2]\n";
        let changed = format!("{base}[[change]]\nat = 20.0\ncurrent_mean = 0.4\ncurrent_limits = [0.0, 0.8]\n");
        let (a, b) = (Scenario::parse(base, "a.toml").unwrap(), Scenario::parse(&changed, "b.toml").unwrap());
        let (mut wa, mut wb) = (Simulator::new(&a, [0.0; 6]), Simulator::new(&b, [0.0; 6]));
        let mut after = Vec::new();
        for k in 0..600 {
            if k == 200 {
                assert_eq!(wa.state(), wb.state(), "identical before the change");
            }
            wa.step(&[1.0, 1.0, 0.0, 0.0]);
            wb.step(&[1.0, 1.0, 0.0, 0.0]);
            if k >= 300 {
                after.push(wb.disturbances.current_speed());
            }
        }
        let mean = after.iter().sum::<f64>() / after.len() as f64;
        assert!((mean - 0.4).abs() < 0.1, "mean current after the change {mean}");
        assert!(wa.disturbances.current_speed() <= 0.2);
        // Out of order, or a non-finite value: a located error.
        let bad = format!("{base}[[change]]\nat = 20.0\n[[change]]\nat = 10.0\n");
        let e = Scenario::parse(&bad, "c.toml").unwrap_err().to_string();
        assert!(e.starts_with("c.toml:10:") && e.contains("time order"), "{e}");
        let e = Scenario::parse(&format!("{base}[[change]]\nat = 5.0\nwind_speed = nan\n"), "d.toml").unwrap_err();
        assert!(e.to_string().contains("not a finite number"), "{e}");
    }
}
