//! The model under diagnosis: an `asv.toml` read by the code generator's own
//! front end and evaluated by interpreting its expression graph, so that the
//! diagnosis replays exactly the dynamics a generated solver would use.
//!
//! Actuator dynamics have no typed spec term. A model may carry them as
//! runtime parameters with the reserved names [`LAG_PARAMETER`] and
//! [`DELAY_PARAMETER`] (this is how `asv diagnose` writes them into a patched
//! model); the replay here then passes the commands through that lag and delay.

use codegen::model::Model as Graph;
use codegen::Spec;

/// Parameter name read as the thrusters' first-order time constant, s.
pub const LAG_PARAMETER: &str = "actuator_lag";
/// Parameter name read as the command transport delay, s.
pub const DELAY_PARAMETER: &str = "input_delay";
/// Parameter name read as the damping ratio of a second-order thrust response;
/// with it, [`LAG_PARAMETER`] is the response's time constant `1 / w_n`.
pub const DAMPING_RATIO_PARAMETER: &str = "actuator_damping_ratio";

/// Thrust delivery from commands: transport delay, then a static map per
/// thruster (saturation, dead-zone, efficiency, reverse ratio), then a first-
/// or second-order lag. The default is the identity: thrust equals the command.
#[derive(Clone, Debug, PartialEq)]
pub struct ActuatorChain {
    /// Transport delay, s.
    pub delay: f64,
    /// First-order time constant, s (0: none).
    pub lag: f64,
    /// Delivered over commanded thrust, per thruster; a thruster past the
    /// end of the list delivers its command (so the default, empty, is the
    /// identity for any number of thrusters).
    pub efficiency: Vec<f64>,
    /// Commands with `|f|` below this give no thrust, N.
    pub deadzone: f64,
    /// Largest thrust a thruster delivers, N.
    pub saturation: f64,
    /// The dead-zone is a continuous band (`f - z sign f` outside it) rather than a cut.
    pub deadzone_band: bool,
    /// The saturation is smooth (`s tanh(f / s)`) rather than a clip.
    pub saturation_smooth: bool,
    /// Reverse over forward thrust per thruster (1: symmetric); a thruster
    /// past the end of the list is symmetric.
    pub reverse: Vec<f64>,
    /// Damping ratio of a second-order response (`None`: first order);
    /// `lag` is then `1 / w_n`.
    pub damping_ratio: Option<f64>,
}

impl Default for ActuatorChain {
    fn default() -> Self {
        ActuatorChain {
            delay: 0.0,
            lag: 0.0,
            efficiency: Vec::new(),
            deadzone: 0.0,
            saturation: f64::INFINITY,
            deadzone_band: false,
            saturation_smooth: false,
            reverse: Vec::new(),
            damping_ratio: None,
        }
    }
}

impl ActuatorChain {
    /// The static map of thruster `k` (no dynamics).
    pub fn static_map(&self, k: usize, f: f64) -> f64 {
        let s = self.saturation;
        let f = if !self.saturation_smooth {
            f.clamp(-s, s)
        } else if s.is_finite() {
            s * (f / s).tanh()
        } else {
            f
        };
        let f = match (f.abs() < self.deadzone, self.deadzone_band) {
            (true, _) => 0.0,
            (false, true) => f - self.deadzone * f.signum(),
            (false, false) => f,
        };
        let f = self.efficiency.get(k).copied().unwrap_or(1.0) * f;
        if f < 0.0 {
            self.reverse.get(k).copied().unwrap_or(1.0) * f
        } else {
            f
        }
    }

    /// Mean over `h` seconds of a second-order response `x` (rate `v`)
    /// driven towards `target`, advancing the state; RK4 on `(x, v, int x)`
    /// in substeps of at most a twentieth of the time constant.
    fn second_order_piece(&self, zeta: f64, x: &mut f64, v: &mut f64, target: f64, h: f64) -> f64 {
        let w = 1.0 / self.lag;
        let n = ((20.0 * h / self.lag).ceil() as usize).max(2);
        let s = h / n as f64;
        let f = |x: f64, v: f64| (v, w * w * (target - x) - 2.0 * zeta * w * v);
        let mut integral = 0.0;
        for _ in 0..n {
            let (a1, b1) = f(*x, *v);
            let (a2, b2) = f(*x + 0.5 * s * a1, *v + 0.5 * s * b1);
            let (a3, b3) = f(*x + 0.5 * s * a2, *v + 0.5 * s * b2);
            let (a4, b4) = f(*x + s * a3, *v + s * b3);
            integral += s / 6.0 * (*x + 2.0 * (*x + 0.5 * s * a1) + 2.0 * (*x + 0.5 * s * a2) + (*x + s * a3));
            *x += s / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
            *v += s / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
        }
        integral / h
    }

    /// Whether the chain changes nothing.
    pub fn is_identity(&self) -> bool {
        let ones = |v: &[f64]| v.iter().all(|x| *x == 1.0);
        ones(&self.efficiency)
            && ones(&self.reverse)
            && ActuatorChain { efficiency: Vec::new(), reverse: Vec::new(), ..self.clone() } == ActuatorChain::default()
    }

    /// The mean thrust each thruster delivers over each sampling interval when
    /// `commands[k]` (one entry per thruster, any number of thrusters) is held
    /// from `t_k` to `t_k + dt`. Delay and lag are solved exactly for
    /// piecewise-constant commands; before the first sample the command is
    /// taken to be the first one, held long enough to settle.
    pub fn delivered<C: AsRef<[f64]>>(&self, commands: &[C], dt: f64) -> Vec<Vec<f64>> {
        let Some(first) = commands.first() else { return Vec::new() };
        let nu = first.as_ref().len();
        let steps = (self.delay / dt).floor();
        let n = steps as usize;
        let frac = (self.delay - steps * dt).max(0.0);
        let at = |j: isize| -> Vec<f64> {
            let f = commands[j.clamp(0, commands.len() as isize - 1) as usize].as_ref();
            (0..nu).map(|k| self.static_map(k, f[k])).collect()
        };
        let mut state = at(0);
        let mut rate = vec![0.0; nu];
        let mut out = Vec::with_capacity(commands.len());
        for i in 0..commands.len() as isize {
            let newer = at(i - n as isize);
            let older = at(i - n as isize - 1);
            let pieces = [(frac, older), (dt - frac, newer)];
            let mut mean = vec![0.0; nu];
            for (h, target) in pieces {
                if h <= 0.0 {
                    continue;
                }
                for k in 0..nu {
                    let piece_mean = if let (Some(zeta), true) = (self.damping_ratio, self.lag > 0.0) {
                        self.second_order_piece(zeta, &mut state[k], &mut rate[k], target[k], h)
                    } else if self.lag > 0.0 {
                        let e = (-h / self.lag).exp();
                        let m = target[k] + (state[k] - target[k]) * self.lag / h * (1.0 - e);
                        state[k] = target[k] + (state[k] - target[k]) * e;
                        m
                    } else {
                        state[k] = target[k];
                        target[k]
                    };
                    mean[k] += piece_mean * h / dt;
                }
            }
            out.push(mean);
        }
        out
    }
}

/// A vessel model from a spec, ready to evaluate and integrate.
#[derive(Clone, Debug)]
pub struct VesselModel {
    /// The validated spec.
    pub spec: Spec,
    /// The spec's source text (the patch edits it).
    pub source: String,
    /// The file it came from, for messages.
    pub file: String,
    graph: Graph,
    params: Vec<f64>,
    mass_inverse: [[f64; 3]; 3],
    /// The actuator dynamics the model declares through its reserved parameters.
    pub actuators: ActuatorChain,
    /// Each thruster's place, read back from its column of the thrust matrix.
    pub thrusters: Vec<Thruster>,
}

/// Thrust-matrix columns whose force part has unit length within this are read
/// as a thruster at an angle (the written matrix has four to six digits).
pub const UNIT_COLUMN_TOLERANCE: f64 = 1e-6;

/// The paper's thrust bound, N (Table I's vessel: `±6 N` on each thruster):
/// the scale the diagnosis's thrust-level constants were set at.
pub const PAPER_BOUND: f64 = 6.0;

/// The yaw row of the paper's thrust matrix (eq. 2, `a = 0.45 m`, `b = 0.9 m`).
const PAPER_YAW_ROW: [f64; 4] = [0.225, -0.225, 0.45, -0.45];

/// The largest force (or moment) commands within `lower..upper` give along
/// one axis through that axis's row `row` of the thrust matrix:
/// `max |sum_k row_k f_k|` over the box (N, or N m for the yaw row).
pub fn axis_authority(row: &[f64], lower: &[f64], upper: &[f64]) -> f64 {
    let (mut hi, mut lo) = (0.0, 0.0);
    for k in 0..row.len() {
        let (a, c) = (row[k] * lower[k], row[k] * upper[k]);
        hi += a.max(c);
        lo += a.min(c);
    }
    f64::max(hi, -lo)
}

/// A thruster as the model places it.
///
/// A thruster at `(x, y)` pushing at angle `a` contributes the column
/// `[cos a, sin a, x sin a - y cos a]` of the thrust matrix. From a column of
/// that form the angle and the thrust line `x sin a - y cos a = m` follow, but
/// not where on that line the thruster sits: moving it along its own thrust
/// changes no force and no moment. So the position kept is the one the spec
/// wrote (`layout`) or, for a matrix, the line's point nearest the origin, and
/// the coordinate along the line is reported as not identifiable rather than
/// invented.
#[derive(Clone, Debug, PartialEq)]
pub struct Thruster {
    /// Its column of the thrust matrix `[surge, sway, yaw]`.
    pub column: [f64; 3],
    /// Angle and position, when the column has the form above; `None` for a
    /// column of another form (a force gain other than one, a pure moment),
    /// whose entries the geometry family then fits directly.
    pub placement: Option<Placement>,
}

/// Angle and position of a thruster (see [`Thruster`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Direction of its thrust from the surge axis, rad.
    pub angle: f64,
    /// Position, m: the layout's mount point, or for a matrix the point of
    /// its thrust line nearest the origin (angle errors turn it about this).
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Which position coordinate the force and moment depend on.
    pub shift: Shift,
}

/// The one position coordinate of a thruster the forces can tell (the other
/// runs along its thrust line).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shift {
    /// Thrust along x: only `y` matters (moment `-y f`).
    Y,
    /// Thrust along y: only `x` matters (moment `x f`).
    X,
    /// Oblique thrust: only the shift normal to the thrust line,
    /// `dn = dx sin a - dy cos a` (the change of the moment arm), matters.
    Normal,
}

/// Force components below this are read as zero: a column from a layout's
/// `angle_deg = 90` has `cos` of about `6e-17`, not `0`.
const AXIS_TOLERANCE: f64 = 1e-12;

impl Thruster {
    /// Reads a thrust-matrix column; `mount`, when the spec placed the
    /// thruster (`layout`) and the point is on the column's thrust line, is
    /// kept as its position instead of the line's point nearest the origin.
    pub fn of_column(column: [f64; 3], mount: Option<(f64, f64)>) -> Thruster {
        let norm = column[0].hypot(column[1]);
        let placement = ((norm - 1.0).abs() < UNIT_COLUMN_TOLERANCE).then(|| {
            let angle = column[1].atan2(column[0]);
            let (s, c) = angle.sin_cos();
            let m = column[2];
            // Axis-aligned columns (as the paper's eq. 2 and most matrices
            // write them) get the one coordinate they have.
            let shift = if column[1].abs() < AXIS_TOLERANCE {
                Shift::Y
            } else if column[0].abs() < AXIS_TOLERANCE {
                Shift::X
            } else {
                Shift::Normal
            };
            let (x, y) = match mount {
                Some((x, y)) if (x * s - y * c - m).abs() < 1e-9 * (1.0 + m.abs()) => (x, y),
                _ => (m * s, -m * c),
            };
            Placement { angle, x, y, shift }
        });
        Thruster { column, placement }
    }

    /// Where a placed thruster is after turning by `da` about its position
    /// and moving by `dp` in its identifiable coordinate (see [`Shift`]):
    /// `(x, y, angle)`.
    pub fn moved(p: &Placement, da: f64, dp: f64) -> (f64, f64, f64) {
        let (s0, c0) = p.angle.sin_cos();
        let (x, y) = match p.shift {
            Shift::Y => (p.x, p.y + dp),
            Shift::X => (p.x + dp, p.y),
            Shift::Normal => (p.x + dp * s0, p.y - dp * c0),
        };
        (x, y, p.angle + da)
    }

    /// The column of a placed thruster after [`Thruster::moved`].
    pub fn moved_column(p: &Placement, da: f64, dp: f64) -> [f64; 3] {
        let (x, y, a) = Thruster::moved(p, da, dp);
        let (s, c) = a.sin_cos();
        [c, s, x * s - y * c]
    }
}

/// The mount points `(x, y)` of a `[vehicle.thrusters] layout` in `source`,
/// when it has one (inline tables or `[[vehicle.thrusters.layout]]`): read
/// from the document, so that the diagnosis keeps the user's positions along
/// each thrust line, which the thrust matrix does not hold.
fn layout_mounts(source: &str) -> Option<Vec<(f64, f64)>> {
    let doc: toml_edit::DocumentMut = source.parse().ok()?;
    let item = doc.get("vehicle")?.get("thrusters")?.get("layout")?;
    let num = |t: &dyn toml_edit::TableLike, k: &str| {
        t.get(k).and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
    };
    let point = |t: &dyn toml_edit::TableLike| Some((num(t, "x")?, num(t, "y")?));
    if let Some(list) = item.as_array_of_tables() {
        return list.iter().map(|t| point(t)).collect();
    }
    item.as_array()?.iter().map(|v| point(v.as_inline_table()?)).collect()
}

/// A model the diagnosis cannot work with.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{file}: {message}")]
    Io {
        /// The file.
        file: String,
        /// What the OS said.
        message: String,
    },
    /// The spec does not parse or validate; the rendered diagnostics.
    #[error("{0}")]
    Spec(String),
    /// The spec is valid but outside what diagnosis handles.
    #[error("{file}: {message}")]
    Unsupported {
        /// The file.
        file: String,
        /// Why.
        message: String,
    },
}

impl VesselModel {
    /// Parses and validates `source` (named `file` in messages).
    pub fn parse(source: &str, file: &str) -> Result<VesselModel, ModelError> {
        let spec = Spec::parse(source, file).map_err(|e| ModelError::Spec(e.render()))?;
        let graph = Graph::build(&spec);
        let params: Vec<f64> = spec.parameters.iter().map(|p| p.default).collect();
        let find = |name: &str| spec.parameters.iter().find(|p| p.name == name).map(|p| p.default);
        let actuators = ActuatorChain {
            lag: find(LAG_PARAMETER).unwrap_or(0.0).max(0.0),
            delay: find(DELAY_PARAMETER).unwrap_or(0.0).max(0.0),
            damping_ratio: find(DAMPING_RATIO_PARAMETER).map(|z| z.max(0.0)),
            ..Default::default()
        };
        let mass_inverse = graph.mass_inverse;
        let b = &spec.thrust_matrix;
        let mounts = layout_mounts(source).filter(|m| m.len() == spec.nu());
        let thrusters = (0..spec.nu())
            .map(|k| Thruster::of_column([b[0][k], b[1][k], b[2][k]], mounts.as_ref().map(|m| m[k])))
            .collect();
        Ok(VesselModel {
            spec,
            source: source.to_string(),
            file: file.to_string(),
            graph,
            params,
            mass_inverse,
            actuators,
            thrusters,
        })
    }

    /// Reads and parses a model file.
    pub fn load(path: &std::path::Path) -> Result<VesselModel, ModelError> {
        let file = path.display().to_string();
        let source =
            std::fs::read_to_string(path).map_err(|e| ModelError::Io { file: file.clone(), message: e.to_string() })?;
        VesselModel::parse(&source, &file)
    }

    /// The arms `a`, `b` when the spec gives the paper's layout (eq. 2);
    /// `None` for any other form (a matrix, or thrusters placed one by one),
    /// which the diagnosis reads through the thrust matrix's columns.
    pub fn paper_arms(&self) -> Option<(f64, f64)> {
        match self.spec.thruster_layout {
            codegen::spec::ThrusterLayout::Paper { a, b } => Some((a, b)),
            _ => None,
        }
    }

    /// The scale of this vessel's thrust against the paper's: its largest
    /// command magnitude (the spec's `[bounds.input]`) over [`PAPER_BOUND`];
    /// exactly 1 for the paper's vessel, 1 when the bounds are not finite.
    /// The dead band's and saturation's starting grids, bounds and
    /// difference steps and the environmental force prior scale with it.
    pub fn thrust_scale(&self) -> f64 {
        let spec = &self.spec;
        let widest = spec.input_lower.iter().chain(spec.input_upper.iter()).fold(0.0f64, |m, x| m.max(x.abs()));
        if widest.is_finite() && widest > 0.0 {
            widest / PAPER_BOUND
        } else {
            1.0
        }
    }

    /// The scale of this vessel's yaw authority against the paper's (8.1 N m,
    /// eq. 2's yaw row at `±6 N`): the largest yaw moment the spec's thrust
    /// matrix gives within its bounds, over the paper's; exactly 1 for the
    /// paper's vessel, 1 when it is not finite or zero. The environmental
    /// moment prior scales with it.
    pub fn yaw_scale(&self) -> f64 {
        let spec = &self.spec;
        let paper = axis_authority(&PAPER_YAW_ROW, &[-PAPER_BOUND; 4], &[PAPER_BOUND; 4]);
        let own = axis_authority(&spec.thrust_matrix[2], &spec.input_lower, &spec.input_upper);
        if own.is_finite() && own > 0.0 {
            own / paper
        } else {
            1.0
        }
    }

    /// Number of thrusters, `K`.
    pub fn nu(&self) -> usize {
        self.spec.nu()
    }

    /// Mass matrix `M`.
    pub fn mass(&self) -> [[f64; 3]; 3] {
        self.spec.mass
    }

    /// `q_dot` at state `q` with delivered thrust `f`.
    pub fn qdot(&self, q: &[f64; 6], f: &[f64]) -> [f64; 6] {
        if !self.spec.forces.is_empty() {
            return self.graph.eval_qdot(q, f, &self.params);
        }
        codegen::physics::qdot_at(&codegen::physics::Hull::of(&self.spec), &self.mass_inverse, q, f)
    }

    /// The net body force `M nu_dot` the model predicts at `q` with thrust `f`.
    ///
    /// Without `[[vehicle.force]]` terms this is eq. 5's right-hand side in
    /// `f64` (`codegen::physics`, the same code that builds the graph; fifty times
    /// faster than interpreting the graph, and the fits call it millions of
    /// times); with them, the graph is interpreted. A test checks the two agree.
    pub fn body_force(&self, q: &[f64; 6], f: &[f64]) -> [f64; 3] {
        let m = &self.spec.mass;
        if !self.spec.forces.is_empty() {
            let qd = self.graph.eval_qdot(q, f, &self.params);
            return std::array::from_fn(|i| (0..3).map(|j| m[i][j] * qd[3 + j]).sum());
        }
        codegen::physics::body_force_at(&codegen::physics::Hull::of(&self.spec), &[q[3], q[4], q[5]], f)
    }

    /// One RK4 step of `h` seconds with thrust `f` held.
    pub fn rk4_step(&self, q: &[f64; 6], f: &[f64], h: f64) -> [f64; 6] {
        codegen::physics::rk4(q, h, |x| self.qdot(x, f))
    }

    /// Integrates over one sampling interval of `dt` with thrust `f` held, in
    /// RK4 substeps of at most 0.05 s.
    pub fn advance(&self, q: &[f64; 6], f: &[f64], dt: f64) -> [f64; 6] {
        let n = (dt / 0.05).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let mut q = *q;
        for _ in 0..n {
            q = self.rk4_step(&q, f, h);
        }
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The written-out force balance is the code generator's graph: both paths
    /// on a coupled, quadratically damped hull at random states.
    #[test]
    fn analytic_body_force_matches_the_graph() {
        let src = include_str!("../../diagnose/tests/fixtures/sim_hull.toml").replace(
            "mass = [12.0, 24.0, 1.5]",
            "mass_matrix = [[12.0, 0.3, 0.0], [0.3, 24.0, 0.9], [0.0, 0.9, 1.5]]\ndamping_quadratic = [3.0, 5.0, 0.4]",
        );
        let m = VesselModel::parse(&src, "x.toml").unwrap();
        assert!(m.spec.forces.is_empty() && m.spec.mass[1][2] == 0.9);
        let mut state = 7u64;
        let mut rand = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let q: [f64; 6] = std::array::from_fn(|_| rand());
            let f: [f64; 4] = std::array::from_fn(|_| 6.0 * rand());
            let graph = m.graph.eval_qdot(&q, &f, &m.params);
            let fast = m.qdot(&q, &f);
            for i in 0..6 {
                assert!(
                    (graph[i] - fast[i]).abs() < 1e-12 * (1.0 + graph[i].abs()),
                    "{i}: {} vs {}",
                    graph[i],
                    fast[i]
                );
            }
        }
    }

    /// A lag of tau reaches 1 - e^-1 of a step after tau, and the interval
    /// means integrate the exponential exactly; a delay of 1.5 samples shifts
    /// the step by one and a half intervals.
    #[test]
    fn lag_and_delay_interval_means_are_exact() {
        let mut commands = vec![[0.0; 4]; 5];
        commands.extend(vec![[2.0; 4]; 20]);
        let chain = ActuatorChain { lag: 0.3, ..Default::default() };
        let out = chain.delivered(&commands, 0.1);
        // Mean over [0, 0.1] after the step of 2 (1 - tau/h (1 - e^-h/tau)).
        let expected = 2.0 * (1.0 - 3.0 * (1.0 - (-1.0f64 / 3.0).exp()));
        assert!((out[5][0] - expected).abs() < 1e-12, "{} vs {expected}", out[5][0]);
        let chain = ActuatorChain { delay: 0.15, ..Default::default() };
        let out = chain.delivered(&commands, 0.1);
        assert_eq!(out[5][0], 0.0);
        assert!((out[6][0] - 1.0).abs() < 1e-12, "half the interval delivers: {}", out[6][0]);
        assert_eq!(out[7][0], 2.0);
        let chain = ActuatorChain {
            saturation: 1.5,
            deadzone: 0.5,
            efficiency: vec![0.5, 1.0, 1.0, 1.0],
            ..Default::default()
        };
        assert_eq!(chain.static_map(0, 2.0), 0.75);
        assert_eq!(chain.static_map(1, 0.4), 0.0);
        assert_eq!(chain.static_map(1, -3.0), -1.5);
        // The other forms: a dead band, a smooth saturation, weaker reverse thrust.
        let chain = ActuatorChain {
            saturation: 4.0,
            saturation_smooth: true,
            deadzone: 0.5,
            deadzone_band: true,
            reverse: vec![1.0, 0.7, 1.0, 1.0],
            ..Default::default()
        };
        let smooth = 4.0 * (2.0f64 / 4.0).tanh();
        assert!((chain.static_map(0, 2.0) - (smooth - 0.5)).abs() < 1e-15);
        assert!((chain.static_map(1, -2.0) + 0.7 * (smooth - 0.5)).abs() < 1e-15);
        assert_eq!(chain.static_map(1, 0.3), 0.0);
    }

    /// A critically damped second-order response of time constant T to a step
    /// of 2 is `2 (1 - (1 + t/T) e^(-t/T))`; its interval means integrate it.
    #[test]
    fn second_order_interval_means_are_the_analytic_ones() {
        let mut commands = vec![[0.0; 4]; 3];
        commands.extend(vec![[2.0; 4]; 10]);
        let chain = ActuatorChain { lag: 0.2, damping_ratio: Some(1.0), ..Default::default() };
        let out = chain.delivered(&commands, 0.1);
        // Integral of 2 (1 - (1 + x) e^-x) over x in [a, b], times T.
        let primitive = |x: f64| 2.0 * (x + (2.0 + x) * (-x).exp());
        for j in 0..5 {
            let (a, b) = (j as f64 * 0.5, (j + 1) as f64 * 0.5);
            let expected = (primitive(b) - primitive(a)) / 0.5;
            // RK4 at a twentieth of T: about (1/20)^4 relative.
            assert!((out[3 + j][0] - expected).abs() < 1e-6, "{j}: {} vs {expected}", out[3 + j][0]);
        }
    }
}
