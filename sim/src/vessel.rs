//! The truth vessel: eq. 1-5 with the simulation parameters, the disturbances,
//! and the actuator effects a real boat has and the controller model lacks.
//!
//! ```text
//! eta_dot = R(psi) nu
//! M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r = B_true f_act + tau_wind + tau_wave
//! ```
//!
//! with `nu_r = nu - nu_c` the velocity relative to the current (eq. 31), `C`
//! built from `M` in its skew-symmetric form, `D(nu) nu = D_l nu + D_q |nu| nu`,
//! and `f_act` the thrust the propellers actually deliver: the command, delayed,
//! saturated, through a dead-zone, scaled by each thruster's efficiency (and
//! by its reverse ratio when pushing backwards), and lagged by a first- or
//! second-order motor response. Each effect is off by default.
//!
//! Each effect comes in the forms real thrusters show, so that a diagnosis can
//! be tested against forms other than the one it assumes:
//!
//! - dead-zone: a hard cut (`|f| < z -> 0, else f`) or a continuous dead band
//!   (`|f| < z -> 0, else f - z sign f`), [`DeadzoneForm`];
//! - saturation: hard (`clamp(f, -s, s)`) or smooth (`s tanh(f / s)`), [`SaturationForm`];
//! - reverse thrust: a fraction `reverse_ratio` of the forward thrust for the
//!   same command magnitude (fixed-pitch propellers: 0.6-0.8);
//! - response: first order (`T f_dot = f_target - f`) or second order
//!   (`f_ddot = w^2 (f_target - f) - 2 zeta w f_dot`, `w = 1 / lag`), [`Response`].
//!
//! This is the truth simulator's own copy of eq. 1-5, deliberately separate from
//! the model code every controller and the diagnosis evaluate (`codegen::physics`):
//! see the crate documentation.

use crate::allocation::{layout_matrix, ThrustMatrix};
use serde::Deserialize;

pub use crate::actuators::{
    Actuators, DeadzoneForm, PerThruster, PropellerInput, Propellers, Response, SaturationForm,
};

/// One thruster of a `[vessel.thrusters] layout`: where it sits and where it pushes.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// Position forward of the origin, m.
    pub x: f64,
    /// Position to starboard of the origin, m.
    pub y: f64,
    /// Direction of positive thrust, degrees from the x axis towards y (fixed).
    pub angle_deg: f64,
}

/// `[vessel.thrusters]`: any thruster layout, instead of the paper's `a` and
/// `b`. Exactly one of the two keys (checked by `Scenario::parse`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thrusters {
    /// `B` itself, 3 rows (X, Y, N) of K columns.
    pub matrix: Option<Vec<Vec<f64>>>,
    /// Each thruster's position and angle; column k of `B` is
    /// `[cos a, sin a, x sin a - y cos a]` ([`crate::allocation::layout_column`]).
    pub layout: Option<Vec<Placement>>,
}

/// The simulated hull: Table I "Sim" rows by default.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VesselParams {
    /// Mass and inertia matrix M (symmetric; off-diagonal terms are added-mass coupling).
    pub mass: [[f64; 3]; 3],
    /// Linear damping diagonal, kg/s, kg/s, kg m^2/s.
    pub damping: [f64; 3],
    /// Quadratic damping on `|u|u, |v|v, |r|r` (0 = none).
    pub damping_quadratic: [f64; 3],
    /// True distance between the transverse thrusters, m (the model's is 0.45):
    /// the paper's layout, eq. 2, used when `thrusters` is not given.
    pub a: f64,
    /// True distance between the longitudinal thrusters, m (the model's is 0.90).
    pub b: f64,
    /// Any other thruster layout (`[vessel.thrusters]`), replacing `a` and `b`.
    pub thrusters: Option<Thrusters>,
    /// Actuator effects.
    pub actuators: Actuators,
    /// `[vessel.propellers]`: thrust from shaft speed (`k n |n|`); none = the
    /// thrust responds directly.
    pub propellers: Option<Propellers>,
    /// `[[vessel.extra]]`: hydrodynamic terms beyond the diagonal damping,
    /// each a force on one axis (cross-coupled damping, cross quadratic terms,
    /// or any product of velocities and thrusts).
    pub extra: Vec<ExtraForce>,
    /// `[vessel.thrust_loss]`: thrust falling with forward speed.
    pub thrust_loss: Option<ThrustLoss>,
    /// `[vessel.drift]`: the hull and thrusters changing during the run.
    pub drift: Drift,
}

/// One factor of an [`ExtraForce`]: a velocity through the water, its
/// magnitude or sign, or a thruster's delivered thrust (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Factor {
    /// Surge velocity through the water, m/s.
    U,
    /// Sway velocity through the water, m/s.
    V,
    /// Yaw rate, rad/s.
    R,
    /// `|u|`.
    AbsU,
    /// `|v|`.
    AbsV,
    /// `|r|`.
    AbsR,
    /// `sign(u)`.
    SignU,
    /// Thruster `k`'s delivered thrust, N.
    Thrust(usize),
    /// Its magnitude.
    AbsThrust(usize),
}

/// An extra force `coefficient * prod(factors)` on body axis `axis`
/// (0 surge, 1 sway, 2 yaw), added to the thrust: a damping term has a
/// negative coefficient.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtraForce {
    /// 0 surge, 1 sway, 2 yaw.
    pub axis: usize,
    /// N (or N m) per unit of the product.
    pub coefficient: f64,
    /// The factors.
    pub factors: Vec<Factor>,
}

impl ExtraForce {
    /// The force at relative velocity `nr` with delivered thrusts `thrust`.
    pub fn value(&self, nr: &[f64; 3], thrust: &dyn Fn(usize) -> f64) -> f64 {
        let mut x = self.coefficient;
        for f in &self.factors {
            x *= match *f {
                Factor::U => nr[0],
                Factor::V => nr[1],
                Factor::R => nr[2],
                Factor::AbsU => nr[0].abs(),
                Factor::AbsV => nr[1].abs(),
                Factor::AbsR => nr[2].abs(),
                Factor::SignU => nr[0].signum() * (nr[0] != 0.0) as u8 as f64,
                Factor::Thrust(k) => thrust(k),
                Factor::AbsThrust(k) => thrust(k).abs(),
            };
        }
        x
    }
}

/// How a thruster's thrust falls with the forward speed through the water `u`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrustLossForm {
    /// Thrust deduction: `T (1 - c u)`.
    #[default]
    Deduction,
    /// The advance-ratio form of a fixed-pitch propeller (`K_T` falling
    /// linearly with `J`): `T - c u sign(T) sqrt(|T|)`.
    Advance,
}

/// Thrust falling with forward speed, per thruster.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrustLoss {
    /// The form.
    #[serde(default)]
    pub form: ThrustLossForm,
    /// One coefficient per thruster (`c`: s/m, or sqrt(N) s/m for `advance`).
    pub coefficient: Vec<f64>,
}

impl ThrustLoss {
    /// Thruster `k`'s thrust `t` at surge speed through the water `u`.
    pub fn apply(&self, k: usize, t: f64, u: f64) -> f64 {
        let c = self.coefficient.get(k).copied().unwrap_or(0.0);
        match self.form {
            ThrustLossForm::Deduction => t * (1.0 - c * u),
            ThrustLossForm::Advance => t - c * u * t.signum() * t.abs().sqrt(),
        }
    }
}

/// The vessel changing during a run, on its own clock (which starts at
/// `start`, so that a second recording can continue where the first ended).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Drift {
    /// The clock at the start of the run, s.
    pub start: f64,
    /// A thruster (0-based) that loses thrust: from clock `loss_at` on it
    /// delivers `loss_efficiency` of its thrust.
    pub loss_thruster: Option<usize>,
    /// When, s.
    pub loss_at: f64,
    /// What it keeps, 0..1.
    pub loss_efficiency: f64,
    /// Linear damping growing with the clock (fouling): `d_i (1 + rate_i t)`, 1/s.
    pub damping_rate: [f64; 3],
}

impl Default for VesselParams {
    fn default() -> Self {
        Self {
            mass: [[12.0, 0.0, 0.0], [0.0, 24.0, 0.0], [0.0, 0.0, 1.5]],
            damping: [6.0, 8.0, 1.35],
            damping_quadratic: [0.0; 3],
            a: 0.45,
            b: 0.90,
            thrusters: None,
            actuators: Actuators::default(),
            propellers: None,
            extra: Vec::new(),
            thrust_loss: None,
            drift: Drift::default(),
        }
    }
}

impl VesselParams {
    /// Table I's "Model" rows, the hull the controller is designed for (`asv.toml`
    /// holds the controller's copy; a test in `tests/` checks the two agree): what
    /// the simulated crew's tracker ([`crate::campaign`]) assumes. The truth hull is
    /// [`VesselParams::default`].
    pub fn table_i_model() -> VesselParams {
        VesselParams {
            mass: [[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]],
            damping: [4.0, 5.33, 0.90],
            ..VesselParams::default()
        }
    }

    /// The true thrust matrix `B` (3 x K): the layout's, else the paper's eq. 2
    /// with this `a` and `b`. A `matrix` of the wrong shape gives its rows as they
    /// are; `Scenario::parse` refuses it first.
    pub fn thrust_matrix(&self) -> ThrustMatrix {
        match &self.thrusters {
            Some(Thrusters { matrix: Some(m), .. }) => std::array::from_fn(|i| m.get(i).cloned().unwrap_or_default()),
            Some(Thrusters { layout: Some(l), .. }) => {
                layout_matrix(&l.iter().map(|p| (p.x, p.y, p.angle_deg)).collect::<Vec<_>>())
            }
            _ => thrust_matrix(self.a, self.b).map(|row| row.to_vec()),
        }
    }

    /// The number of thrusters K.
    pub fn nu(&self) -> usize {
        self.thrust_matrix()[0].len()
    }

    /// The thrust matrix an experimenter who knows only the nominal layout
    /// allocates through: eq. 2 with the model's a = 0.45 m and b = 0.90 m for
    /// the paper's vessel (whatever its true `a` and `b`, which a geometry error
    /// changes), a `[vessel.thrusters]` layout's own `B` otherwise.
    pub fn nominal_thrust_matrix(&self) -> ThrustMatrix {
        match self.thrusters {
            None => {
                let model = VesselParams::table_i_model();
                thrust_matrix(model.a, model.b).map(|row| row.to_vec())
            }
            Some(_) => self.thrust_matrix(),
        }
    }
}

/// Body-frame forces from the environment and the current, held over a substep.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Environment {
    /// Wind and wave force and moment `[X, Y, N]`.
    pub tau: [f64; 3],
    /// Current velocity in the body frame `[u_c, v_c]`.
    pub current: [f64; 2],
}

/// The vessel's state: pose, velocity, and the actuator states.
#[derive(Clone, Debug, PartialEq)]
pub struct Vessel {
    /// Parameters.
    pub params: VesselParams,
    /// `q = [x, y, psi, u, v, r]`.
    pub q: [f64; 6],
    /// Thrust the propellers deliver now, one per thruster (the lag's state
    /// unless `[vessel.propellers]` is given, whose lag acts on the shaft speed).
    pub thrust: Vec<f64>,
    /// The shaft speeds, rev/s (the lag's state with `[vessel.propellers]`; zero without).
    pub shaft_speed: Vec<f64>,
    /// Its rate of change (the second-order response's second state).
    thrust_rate: Vec<f64>,
    /// The commands of the last substeps, oldest first, K numbers each: as
    /// many as the longest delay needs.
    delay_line: std::collections::VecDeque<f64>,
    minv: [[f64; 3]; 3],
    b_true: ThrustMatrix,
    /// The vessel's clock, s ([`Drift::start`] at the start).
    clock: f64,
    /// Working space of [`Vessel::substep`], sized once so a step does not allocate.
    scratch: Scratch,
}

/// The per-thruster buffers of one RK4 substep: the delayed command, the
/// target thrust, and the actuator state `[thrust, thrust_rate]` (2K) at each
/// stage with its rates.
#[derive(Clone, Debug, Default, PartialEq)]
struct Scratch {
    delayed: Vec<f64>,
    target: Vec<f64>,
    start: Vec<f64>,
    stage: Vec<f64>,
    rates: [Vec<f64>; 4],
}

/// Inverse of a symmetric positive-definite 3x3 matrix by cofactors.
pub fn inverse3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c = |i: usize, j: usize| {
        let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
        let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
        m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inv[i][j] = c(j, i) / det;
        }
    }
    Some(inv)
}

/// The paper's thruster allocation, eq. 2.
pub fn thrust_matrix(a: f64, b: f64) -> [[f64; 4]; 3] {
    [[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [a / 2.0, -a / 2.0, b / 2.0, -b / 2.0]]
}

/// The vessel's extra force terms, thrust loss and drift against its `nu`
/// thrusters (0-based indices): the key path and the reason of the first that
/// does not fit. [`Vessel::new`] refuses what fails here, and
/// `Scenario::parse` reports it at the key.
pub fn check_terms(v: &VesselParams, nu: usize) -> Result<(), (Vec<&'static str>, String)> {
    for (i, e) in v.extra.iter().enumerate() {
        if e.axis > 2 {
            return Err((
                vec!["vessel", "extra"],
                format!(
                    "[[vessel.extra]] number {}: axis must be 0 (surge), 1 (sway) or 2 (yaw), found {}",
                    i + 1,
                    e.axis
                ),
            ));
        }
        if let Some(k) = e.factors.iter().find_map(|f| match f {
            Factor::Thrust(k) | Factor::AbsThrust(k) if *k >= nu => Some(*k),
            _ => None,
        }) {
            return Err((
                vec!["vessel", "extra"],
                format!(
                    "[[vessel.extra]] number {}: thruster {k} does not exist (0-based, the vessel has {nu}: 0..{})",
                    i + 1,
                    nu - 1
                ),
            ));
        }
        if !e.coefficient.is_finite() {
            return Err((
                vec!["vessel", "extra"],
                format!("[[vessel.extra]] number {}: coefficient must be a finite number", i + 1),
            ));
        }
    }
    if let Some(l) = &v.thrust_loss {
        if l.coefficient.len() != nu || l.coefficient.iter().any(|c| !c.is_finite()) {
            return Err((
                vec!["vessel", "thrust_loss", "coefficient"],
                format!(
                    "vessel.thrust_loss.coefficient needs {nu} finite numbers (one per thruster), found {}",
                    l.coefficient.len()
                ),
            ));
        }
    }
    if let Some(k) = v.drift.loss_thruster.filter(|k| *k >= nu) {
        return Err((
            vec!["vessel", "drift", "loss_thruster"],
            format!(
                "vessel.drift.loss_thruster: thruster {k} does not exist (0-based, the vessel has {nu}: 0..{})",
                nu - 1
            ),
        ));
    }
    Ok(())
}

impl Vessel {
    /// A vessel at `q0`, thrusters idle. `None` if the mass matrix is not
    /// positive definite, the layout has no thruster or rows of different
    /// lengths, or a per-thruster actuator array does not fit the layout
    /// (`Scenario::parse` reports each of these as a located error first).
    pub fn new(params: VesselParams, q0: [f64; 6]) -> Option<Vessel> {
        let minv = inverse3(&params.mass)?;
        let b_true = params.thrust_matrix();
        let nu = b_true[0].len();
        if nu == 0
            || b_true.iter().any(|row| row.len() != nu)
            || params.actuators.check(nu).is_err()
            || params.propellers.as_ref().is_some_and(|p| p.check(nu).is_err())
            || check_terms(&params, nu).is_err()
        {
            return None;
        }
        let scratch = Scratch {
            delayed: vec![0.0; nu],
            target: vec![0.0; nu],
            start: vec![0.0; 2 * nu],
            stage: vec![0.0; 2 * nu],
            rates: std::array::from_fn(|_| vec![0.0; 2 * nu]),
        };
        Some(Vessel {
            q: q0,
            thrust: vec![0.0; nu],
            shaft_speed: vec![0.0; nu],
            thrust_rate: vec![0.0; nu],
            delay_line: Default::default(),
            minv,
            b_true,
            clock: params.drift.start,
            params,
            scratch,
        })
    }

    /// The number of thrusters K.
    pub fn nu(&self) -> usize {
        self.thrust.len()
    }

    /// The true thrust matrix `B` the vessel is driven through.
    pub fn thrust_matrix(&self) -> &ThrustMatrix {
        &self.b_true
    }

    /// The thrust each propeller is driven towards for a (delayed) command, and
    /// delivers once it has settled.
    pub fn target_thrust(&self, command: &[f64]) -> Vec<f64> {
        (0..self.nu()).map(|k| self.delivered(k, self.target(k, command[k]))).collect()
    }

    /// What thruster `k`'s response is driven towards for its (delayed) command:
    /// its thrust, or with `[vessel.propellers]` its shaft speed.
    fn target(&self, k: usize, command: f64) -> f64 {
        let act = &self.params.actuators;
        match &self.params.propellers {
            None => act.static_map(k, command),
            Some(p) => p.shaft_target(k, act.set_point(k, command)),
        }
    }

    /// The thrust thruster `k` delivers at response state `state` (a thrust,
    /// or with `[vessel.propellers]` a shaft speed).
    fn delivered(&self, k: usize, state: f64) -> f64 {
        match &self.params.propellers {
            None => state,
            Some(p) => self.params.actuators.limit(k, p.thrust(k, state)),
        }
    }

    /// `q_dot` for the state `(q, actuator)`, with the actuator state
    /// `[response, response_rate]` (2K numbers: thrusts, or shaft speeds with
    /// `[vessel.propellers]`); writes the actuator's rate into `adot`.
    fn derivative(
        &self,
        q: &[f64; 6],
        actuator: &[f64],
        target: &[f64],
        env: &Environment,
        adot: &mut [f64],
    ) -> [f64; 6] {
        let nu = self.nu();
        let p = &self.params;
        let act = &p.actuators;
        let (psi, v) = (q[2], [q[3], q[4], q[5]]);
        let (s, c) = psi.sin_cos();
        let nr = [v[0] - env.current[0], v[1] - env.current[1], v[2]];
        let m = &p.mass;
        let mu = m[0][0] * nr[0] + m[0][1] * nr[1] + m[0][2] * nr[2];
        let mv = m[1][0] * nr[0] + m[1][1] * nr[1] + m[1][2] * nr[2];
        let coriolis = [-mv * nr[2], mu * nr[2], mv * nr[0] - mu * nr[1]];
        // A lagged thruster delivers (the thrust of) its state, an instantaneous one its target's.
        let drift = &p.drift;
        let f_act = |k: usize| {
            let mut t = self.delivered(k, if act.lagged(k) { actuator[k] } else { target[k] });
            if let Some(loss) = &p.thrust_loss {
                t = loss.apply(k, t, nr[0]);
            }
            if drift.loss_thruster == Some(k) && self.clock >= drift.loss_at {
                t *= drift.loss_efficiency;
            }
            t
        };
        let mut rhs = [0.0; 3];
        for i in 0..3 {
            let tau: f64 = (0..nu).map(|k| self.b_true[i][k] * f_act(k)).sum();
            let linear = p.damping[i] * (1.0 + drift.damping_rate[i] * self.clock);
            let damping = linear * nr[i] + p.damping_quadratic[i] * nr[i].abs() * nr[i];
            rhs[i] = tau + env.tau[i] - coriolis[i] - damping;
        }
        for e in &p.extra {
            rhs[e.axis] += e.value(&nr, &f_act);
        }
        let acc: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| self.minv[i][j] * rhs[j]).sum());
        for k in 0..nu {
            let (thrust, rate) = (actuator[k], actuator[nu + k]);
            let lag = act.lag.get(k);
            (adot[k], adot[nu + k]) = if act.second_order(k) {
                let (w, zeta) = (1.0 / lag, act.damping_ratio);
                (rate, w * w * (target[k] - thrust) - 2.0 * zeta * w * rate)
            } else if lag > 0.0 {
                ((target[k] - thrust) / lag, 0.0)
            } else {
                (0.0, 0.0)
            };
        }
        [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2], acc[0], acc[1], acc[2]]
    }

    /// Fills `delayed` with each thruster's command as its own delay has it:
    /// the command given `round(delay_k / h)` substeps ago, and 0 until the
    /// line holds that many (the thrusters see no command before).
    fn delay(&mut self, command: &[f64], h: f64, delayed: &mut [f64]) {
        let nu = self.nu();
        let steps = |k: usize| (self.params.actuators.delay.get(k) / h).round() as usize;
        let longest = (0..nu).map(steps).max().unwrap_or(0);
        self.delay_line.extend(command.iter().copied());
        // Only the commands the longest delay still needs are kept.
        while self.delay_line.len() > (longest + 1) * nu {
            self.delay_line.drain(..nu);
        }
        let held = self.delay_line.len() / nu;
        for k in 0..nu {
            let d = steps(k);
            delayed[k] = if d < held { self.delay_line[(held - 1 - d) * nu + k] } else { 0.0 };
        }
    }

    /// Advances one substep of `h` seconds by RK4 with the command held and the
    /// environment constant over the substep.
    ///
    /// # Panics
    ///
    /// If `command` does not hold one number per thruster ([`Vessel::nu`]); the
    /// closed loop checks the controller's thruster count against the vessel's
    /// before it starts.
    pub fn substep(&mut self, command: &[f64], env: &Environment, h: f64) {
        let nu = self.nu();
        assert_eq!(command.len(), nu, "one command per thruster of the vessel");
        let mut w = std::mem::take(&mut self.scratch);
        self.delay(command, h, &mut w.delayed);
        for k in 0..nu {
            w.target[k] = self.target(k, w.delayed[k]);
        }
        let add = |a: &[f64; 6], k: &[f64; 6], s: f64| -> [f64; 6] { std::array::from_fn(|i| a[i] + s * k[i]) };
        let q = self.q;
        let mapped = self.params.propellers.is_some();
        w.start[..nu].copy_from_slice(if mapped { &self.shaft_speed } else { &self.thrust });
        w.start[nu..].copy_from_slice(&self.thrust_rate);
        let [l1, l2, l3, l4] = &mut w.rates;
        let k1 = self.derivative(&q, &w.start, &w.target, env, l1);
        stage(&mut w.stage, &w.start, l1, h / 2.0);
        let k2 = self.derivative(&add(&q, &k1, h / 2.0), &w.stage, &w.target, env, l2);
        stage(&mut w.stage, &w.start, l2, h / 2.0);
        let k3 = self.derivative(&add(&q, &k2, h / 2.0), &w.stage, &w.target, env, l3);
        stage(&mut w.stage, &w.start, l3, h);
        let k4 = self.derivative(&add(&q, &k3, h), &w.stage, &w.target, env, l4);
        self.q = std::array::from_fn(|i| q[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        let next = |i: usize| w.start[i] + h / 6.0 * (l1[i] + 2.0 * l2[i] + 2.0 * l3[i] + l4[i]);
        for k in 0..nu {
            let state = if self.params.actuators.lagged(k) {
                self.thrust_rate[k] = next(nu + k);
                next(k)
            } else {
                w.target[k]
            };
            if mapped {
                self.shaft_speed[k] = state;
                self.thrust[k] = self.delivered(k, state);
            } else {
                self.thrust[k] = state;
            }
        }
        self.clock += h;
        self.scratch = w;
    }
}

/// `out = a + s k`, elementwise: an RK4 stage of the actuator state.
fn stage(out: &mut [f64], a: &[f64], k: &[f64], s: f64) {
    for ((o, a), k) in out.iter_mut().zip(a).zip(k) {
        *o = a + s * k;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Constant thrust, no disturbance, diagonal M: the surge speed approaches
    /// f / d exponentially with time constant m / d (eq. 5 by hand).
    #[test]
    fn surge_step_response_matches_the_analytic_solution() {
        let mut v = Vessel::new(VesselParams::default(), [0.0; 6]).unwrap();
        let f = [1.5, 1.5, 0.0, 0.0];
        let h = 0.01;
        for _ in 0..300 {
            v.substep(&f, &Environment::default(), h);
        }
        let t: f64 = 3.0;
        let (m, d, force): (f64, f64, f64) = (12.0, 6.0, 3.0);
        let u = force / d * (1.0 - (-d / m * t).exp());
        let x = force / d * (t - m / d * (1.0 - (-d / m * t).exp()));
        assert!((v.q[3] - u).abs() < 1e-9, "u = {} vs {u}", v.q[3]);
        assert!((v.q[0] - x).abs() < 1e-9, "x = {} vs {x}", v.q[0]);
        assert!(v.q[1].abs() < 1e-15 && v.q[2].abs() < 1e-15);
    }

    /// A first-order lag reaches 63 % of a step after one time constant, and a
    /// delay of 0.3 s holds the thrust at zero for 0.3 s.
    #[test]
    fn lag_and_delay_shape_the_delivered_thrust() {
        let mut p = VesselParams::default();
        p.actuators.lag = 0.2.into();
        let mut v = Vessel::new(p, [0.0; 6]).unwrap();
        for _ in 0..20 {
            v.substep(&[2.0; 4], &Environment::default(), 0.01);
        }
        // RK4 with h = tau / 20 is accurate to about (h / tau)^4 / 120 ~ 5e-8 relative.
        assert!((v.thrust[0] - 2.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-6, "{}", v.thrust[0]);
        let mut p = VesselParams::default();
        p.actuators.delay = 0.3.into();
        let mut v = Vessel::new(p, [0.0; 6]).unwrap();
        for _ in 0..30 {
            v.substep(&[2.0; 4], &Environment::default(), 0.01);
        }
        assert_eq!(v.q[3], 0.0, "no thrust during the delay");
        v.substep(&[2.0; 4], &Environment::default(), 0.01);
        assert!(v.q[3] > 0.0);
    }

    #[test]
    fn saturation_deadzone_and_efficiency() {
        let mut p = VesselParams::default();
        p.actuators = Actuators {
            efficiency: [0.5, 1.0, 1.0, 1.0].into(),
            deadzone: 0.3.into(),
            saturation: 4.0.into(),
            ..Default::default()
        };
        let v = Vessel::new(p.clone(), [0.0; 6]).unwrap();
        assert_eq!(v.target_thrust(&[6.0, 0.2, -5.0, 1.0]), [2.0, 0.0, -4.0, 1.0]);
        // The other forms: a dead band subtracts the threshold, a smooth
        // saturation is s tanh(f / s), reverse thrust is a fraction of forward.
        p.actuators.deadzone_form = DeadzoneForm::Band;
        p.actuators.saturation_form = SaturationForm::Smooth;
        p.actuators.reverse_ratio = [1.0, 1.0, 0.7, 1.0].into();
        let v = Vessel::new(p, [0.0; 6]).unwrap();
        let t = v.target_thrust(&[6.0, 0.2, -5.0, 1.0]);
        let smooth = |f: f64| 4.0 * (f / 4.0f64).tanh();
        let band = |f: f64| f - 0.3 * f.signum();
        let expected = [0.5 * band(smooth(6.0)), 0.0, 0.7 * band(smooth(-5.0)), band(smooth(1.0))];
        for k in 0..4 {
            assert!((t[k] - expected[k]).abs() < 1e-12, "{k}: {} vs {}", t[k], expected[k]);
        }
    }

    /// A critically damped second-order response to a step of 2 reaches
    /// `2 (1 - (1 + t/T) e^(-t/T))`.
    #[test]
    fn second_order_response_is_the_analytic_one() {
        let mut p = VesselParams::default();
        p.actuators.lag = 0.2.into();
        p.actuators.response = Response::SecondOrder;
        p.actuators.damping_ratio = 1.0;
        let mut v = Vessel::new(p, [0.0; 6]).unwrap();
        for _ in 0..30 {
            v.substep(&[2.0; 4], &Environment::default(), 0.01);
        }
        let x: f64 = 0.3 / 0.2;
        let expected = 2.0 * (1.0 - (1.0 + x) * (-x).exp());
        assert!((v.thrust[0] - expected).abs() < 1e-5, "{} vs {expected}", v.thrust[0]);
    }

    /// Propellers driven by thrust commands deliver the command ahead (the
    /// drive inverts the forward curve) and `k_reverse / k_forward` of it astern;
    /// commanded in shaft speed they deliver `k n |n|`; the hard limits clamp the
    /// delivered thrust. Coefficients drawn at random, not on a grid.
    #[test]
    fn propeller_maps_deliver_k_n_abs_n() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(23);
        for _ in 0..20 {
            let (kf, kr): (f64, f64) = (rng.random_range(0.5..30.0), rng.random_range(0.2..20.0));
            let mut p = VesselParams::default();
            p.propellers =
                Some(Propellers { k_forward: kf.into(), k_reverse: Some(kr.into()), input: PropellerInput::Thrust });
            let v = Vessel::new(p.clone(), [0.0; 6]).unwrap();
            let c: [f64; 4] = std::array::from_fn(|_| rng.random_range(-6.0..6.0));
            let t = v.target_thrust(&c);
            for k in 0..4 {
                let want = if c[k] >= 0.0 { c[k] } else { c[k] * kr / kf };
                assert!((t[k] - want).abs() <= 1e-12 * (1.0 + want.abs()), "{k}: {} vs {want}", t[k]);
            }
            p.propellers.as_mut().unwrap().input = PropellerInput::ShaftSpeed;
            p.actuators.thrust_max = 4.0.into();
            let v = Vessel::new(p, [0.0; 6]).unwrap();
            let t = v.target_thrust(&c);
            for k in 0..4 {
                let want = (if c[k] >= 0.0 { kf } else { kr } * c[k] * c[k].abs()).min(4.0);
                assert!((t[k] - want).abs() <= 1e-12 * (1.0 + want.abs()), "{k}: {} vs {want}", t[k]);
            }
        }
    }

    /// With a propeller map the lag acts on the shaft speed: after a step of the
    /// shaft-speed set point `n_c`, `n(t) = n_c (1 - e^(-t/T))` and the thrust is
    /// `k n(t)^2`, below the thrust lag's `k n_c^2 (1 - e^(-t/T))` at every t.
    #[test]
    fn the_lag_of_a_propeller_acts_on_its_shaft_speed() {
        let (k, tau, nc) = (0.8, 0.3, 2.5);
        let mut p = VesselParams::default();
        p.actuators.lag = tau.into();
        p.propellers = Some(Propellers { k_forward: k.into(), k_reverse: None, input: PropellerInput::ShaftSpeed });
        let mut v = Vessel::new(p, [0.0; 6]).unwrap();
        for step in 1..=60 {
            v.substep(&[nc; 4], &Environment::default(), 0.01);
            let t = step as f64 * 0.01;
            let n = nc * (1.0 - (-t / tau).exp());
            assert!((v.shaft_speed[0] - n).abs() < 1e-7, "t = {t}: n {} vs {n}", v.shaft_speed[0]);
            assert!((v.thrust[0] - k * n * n).abs() < 1e-6, "t = {t}: thrust {} vs {}", v.thrust[0], k * n * n);
            assert!(v.thrust[0] < k * nc * nc * (1.0 - (-t / tau).exp()));
        }
    }

    /// From rest, one substep's acceleration is (thrust + extra forces) / m:
    /// an extra force `c |u| u` is nil at rest, a thrust product `c f1 |f1|`
    /// is not, a drifting damping acts on the clock, and a thruster that loses
    /// thrust does so from its time on, on the clock that continues from
    /// `drift.start`.
    #[test]
    fn extra_forces_thrust_loss_and_drift() {
        let h = 1e-4;
        let accel = |p: VesselParams, q0: [f64; 6], f: [f64; 4]| {
            let mut v = Vessel::new(p, q0).unwrap();
            v.substep(&f, &Environment::default(), h);
            (v.q[3] - q0[3]) / h
        };
        let mut p = VesselParams::default();
        p.extra.push(ExtraForce { axis: 0, coefficient: -5.0, factors: vec![Factor::AbsU, Factor::U] });
        p.extra.push(ExtraForce { axis: 0, coefficient: 0.1, factors: vec![Factor::Thrust(0), Factor::AbsThrust(0)] });
        let a = accel(p.clone(), [0.0; 6], [2.0, 0.0, 0.0, 0.0]);
        assert!((a - (2.0 + 0.1 * 4.0) / 12.0).abs() < 1e-3, "{a}");
        // At u = 0.5 the quadratic term adds -5 * 0.25 and the damping -6 * 0.5.
        let a = accel(p, [0.0, 0.0, 0.0, 0.5, 0.0, 0.0], [0.0; 4]);
        assert!((a - (-1.25 - 3.0) / 12.0).abs() < 1e-3, "{a}");
        // Thrust deduction at u = 0.5, c = 0.4: 2 N gives 1.6 N.
        let mut p = VesselParams::default();
        p.thrust_loss = Some(ThrustLoss { form: ThrustLossForm::Deduction, coefficient: vec![0.4; 4] });
        let a = accel(p, [0.0, 0.0, 0.0, 0.5, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]);
        assert!((a - (1.6 - 3.0) / 12.0).abs() < 1e-3, "{a}");
        // Damping rising 1 %/s: on the clock at 100 s it is twice the model's.
        let mut p = VesselParams::default();
        p.drift = Drift { start: 100.0, damping_rate: [0.01; 3], ..Default::default() };
        let a = accel(p, [0.0, 0.0, 0.0, 0.5, 0.0, 0.0], [0.0; 4]);
        assert!((a - (-6.0) / 12.0).abs() < 1e-3, "{a}");
        // Thruster 1 keeps 40 % from 10 s on: not yet at 9.99 s, from 10 s on.
        let loss = |start: f64| Drift {
            start,
            loss_thruster: Some(0),
            loss_at: 10.0,
            loss_efficiency: 0.4,
            ..Default::default()
        };
        let mut p = VesselParams::default();
        p.drift = loss(5.0);
        assert!((accel(p.clone(), [0.0; 6], [2.0, 0.0, 0.0, 0.0]) - 2.0 / 12.0).abs() < 1e-3);
        p.drift = loss(10.0);
        assert!((accel(p, [0.0; 6], [2.0, 0.0, 0.0, 0.0]) - 0.8 / 12.0).abs() < 1e-3);
    }
}
