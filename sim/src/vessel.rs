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

use serde::Deserialize;

/// Shape of the dead-zone.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeadzoneForm {
    /// `|f| < z -> 0, else f`: thrust jumps in at the threshold.
    #[default]
    Cut,
    /// `|f| < z -> 0, else f - z sign f`: continuous, the threshold is subtracted.
    Band,
}

/// Shape of the saturation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SaturationForm {
    /// `clamp(f, -s, s)`.
    #[default]
    Hard,
    /// `s tanh(f / s)`: thrust falls off gradually towards the limit.
    Smooth,
}

/// Order of the thrust response.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Response {
    /// `lag f_dot = f_target - f`.
    #[default]
    FirstOrder,
    /// `f_ddot = w^2 (f_target - f) - 2 zeta w f_dot` with `w = 1 / lag`, `zeta = damping_ratio`.
    SecondOrder,
}

/// Actuator imperfections, each off by default.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Actuators {
    /// Fraction of the commanded thrust each thruster delivers (1 = healthy).
    pub efficiency: [f64; 4],
    /// Commands with `|f|` below this give no thrust, N (0 = none).
    pub deadzone: f64,
    /// Largest thrust a thruster delivers, N (infinite = none; below the
    /// controller's bound it is a hidden saturation).
    pub saturation: f64,
    /// Time constant of the first-order thrust response, s (0 = instantaneous).
    pub lag: f64,
    /// Transport delay of the commands, s (0 = none; rounded to substeps).
    pub delay: f64,
    /// Shape of the dead-zone (`cut` or `band`).
    pub deadzone_form: DeadzoneForm,
    /// Shape of the saturation (`hard` or `smooth`).
    pub saturation_form: SaturationForm,
    /// Reverse over forward thrust for the same command magnitude, per thruster (1 = symmetric).
    pub reverse_ratio: [f64; 4],
    /// Order of the thrust response (`first_order` or `second_order`); `lag` is its time constant.
    pub response: Response,
    /// Damping ratio of the second-order response.
    pub damping_ratio: f64,
}

impl Default for Actuators {
    fn default() -> Self {
        Self {
            efficiency: [1.0; 4],
            deadzone: 0.0,
            saturation: f64::INFINITY,
            lag: 0.0,
            delay: 0.0,
            deadzone_form: DeadzoneForm::Cut,
            saturation_form: SaturationForm::Hard,
            reverse_ratio: [1.0; 4],
            response: Response::FirstOrder,
            damping_ratio: 1.0,
        }
    }
}

impl Actuators {
    /// The thrust thruster `k` is driven towards for command `f` (the static map).
    pub fn static_map(&self, k: usize, f: f64) -> f64 {
        let f = match self.saturation_form {
            SaturationForm::Hard => f.clamp(-self.saturation, self.saturation),
            SaturationForm::Smooth if self.saturation.is_finite() => self.saturation * (f / self.saturation).tanh(),
            SaturationForm::Smooth => f,
        };
        let f = if f.abs() < self.deadzone {
            0.0
        } else {
            match self.deadzone_form {
                DeadzoneForm::Cut => f,
                DeadzoneForm::Band => f - self.deadzone * f.signum(),
            }
        };
        let f = self.efficiency[k] * f;
        if f < 0.0 {
            self.reverse_ratio[k] * f
        } else {
            f
        }
    }

    fn second_order(&self) -> bool {
        self.lag > 0.0 && self.response == Response::SecondOrder
    }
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
    /// True distance between the transverse thrusters, m (the model's is 0.45).
    pub a: f64,
    /// True distance between the longitudinal thrusters, m (the model's is 0.90).
    pub b: f64,
    /// Actuator effects.
    pub actuators: Actuators,
}

impl Default for VesselParams {
    fn default() -> Self {
        Self {
            mass: [[12.0, 0.0, 0.0], [0.0, 24.0, 0.0], [0.0, 0.0, 1.5]],
            damping: [6.0, 8.0, 1.35],
            damping_quadratic: [0.0; 3],
            a: 0.45,
            b: 0.90,
            actuators: Actuators::default(),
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
    /// Thrust the propellers deliver now (the lag's state).
    pub thrust: [f64; 4],
    /// Its rate of change (the second-order response's second state).
    thrust_rate: [f64; 4],
    /// Commands waiting out the delay, oldest first, one per substep.
    delay_line: std::collections::VecDeque<[f64; 4]>,
    minv: [[f64; 3]; 3],
    b_true: [[f64; 4]; 3],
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

impl Vessel {
    /// A vessel at `q0`, thrusters idle. `None` if the mass matrix is not positive definite.
    pub fn new(params: VesselParams, q0: [f64; 6]) -> Option<Vessel> {
        let minv = inverse3(&params.mass)?;
        let b_true = thrust_matrix(params.a, params.b);
        Some(Vessel {
            params,
            q: q0,
            thrust: [0.0; 4],
            thrust_rate: [0.0; 4],
            delay_line: Default::default(),
            minv,
            b_true,
        })
    }

    /// The thrust each propeller is driven towards for a (delayed) command.
    fn target_thrust(&self, command: &[f64; 4]) -> [f64; 4] {
        std::array::from_fn(|i| self.params.actuators.static_map(i, command[i]))
    }

    /// `[q_dot, actuator_dot]` for the state `(q, actuator)`, with the
    /// actuator state `[thrust, thrust_rate]`.
    fn derivative(
        &self,
        q: &[f64; 6],
        actuator: &[f64; 8],
        target: &[f64; 4],
        env: &Environment,
    ) -> ([f64; 6], [f64; 8]) {
        let thrust: [f64; 4] = std::array::from_fn(|k| actuator[k]);
        let p = &self.params;
        let (psi, nu) = (q[2], [q[3], q[4], q[5]]);
        let (s, c) = psi.sin_cos();
        let nr = [nu[0] - env.current[0], nu[1] - env.current[1], nu[2]];
        let m = &p.mass;
        let mu = m[0][0] * nr[0] + m[0][1] * nr[1] + m[0][2] * nr[2];
        let mv = m[1][0] * nr[0] + m[1][1] * nr[1] + m[1][2] * nr[2];
        let coriolis = [-mv * nr[2], mu * nr[2], mv * nr[0] - mu * nr[1]];
        let f_act = if p.actuators.lag > 0.0 { thrust } else { *target };
        let mut rhs = [0.0; 3];
        for i in 0..3 {
            let tau: f64 = (0..4).map(|k| self.b_true[i][k] * f_act[k]).sum();
            let damping = p.damping[i] * nr[i] + p.damping_quadratic[i] * nr[i].abs() * nr[i];
            rhs[i] = tau + env.tau[i] - coriolis[i] - damping;
        }
        let acc: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| self.minv[i][j] * rhs[j]).sum());
        let qdot = [c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2], acc[0], acc[1], acc[2]];
        let lag = p.actuators.lag;
        let mut adot = [0.0; 8];
        if p.actuators.second_order() {
            let (w, zeta) = (1.0 / lag, p.actuators.damping_ratio);
            for k in 0..4 {
                adot[k] = actuator[4 + k];
                adot[4 + k] = w * w * (target[k] - thrust[k]) - 2.0 * zeta * w * actuator[4 + k];
            }
        } else if lag > 0.0 {
            for k in 0..4 {
                adot[k] = (target[k] - thrust[k]) / lag;
            }
        }
        (qdot, adot)
    }

    /// Advances one substep of `h` seconds by RK4 with the command held and the
    /// environment constant over the substep.
    pub fn substep(&mut self, command: &[f64; 4], env: &Environment, h: f64) {
        let delay_steps = (self.params.actuators.delay / h).round() as usize;
        self.delay_line.push_back(*command);
        let delayed = if self.delay_line.len() > delay_steps {
            self.delay_line.pop_front().unwrap_or(*command)
        } else {
            // Until the line fills the thrusters see no command.
            [0.0; 4]
        };
        let target = self.target_thrust(&delayed);
        let add = |a: &[f64; 6], k: &[f64; 6], s: f64| -> [f64; 6] { std::array::from_fn(|i| a[i] + s * k[i]) };
        let add8 = |a: &[f64; 8], k: &[f64; 8], s: f64| -> [f64; 8] { std::array::from_fn(|i| a[i] + s * k[i]) };
        let q = self.q;
        let t: [f64; 8] = std::array::from_fn(|i| if i < 4 { self.thrust[i] } else { self.thrust_rate[i - 4] });
        let (k1, l1) = self.derivative(&q, &t, &target, env);
        let (k2, l2) = self.derivative(&add(&q, &k1, h / 2.0), &add8(&t, &l1, h / 2.0), &target, env);
        let (k3, l3) = self.derivative(&add(&q, &k2, h / 2.0), &add8(&t, &l2, h / 2.0), &target, env);
        let (k4, l4) = self.derivative(&add(&q, &k3, h), &add8(&t, &l3, h), &target, env);
        self.q = std::array::from_fn(|i| q[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        if self.params.actuators.lag > 0.0 {
            let next: [f64; 8] = std::array::from_fn(|i| t[i] + h / 6.0 * (l1[i] + 2.0 * l2[i] + 2.0 * l3[i] + l4[i]));
            self.thrust = std::array::from_fn(|i| next[i]);
            self.thrust_rate = std::array::from_fn(|i| next[4 + i]);
        } else {
            self.thrust = target;
        }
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
        p.actuators.lag = 0.2;
        let mut v = Vessel::new(p, [0.0; 6]).unwrap();
        for _ in 0..20 {
            v.substep(&[2.0; 4], &Environment::default(), 0.01);
        }
        // RK4 with h = tau / 20 is accurate to about (h / tau)^4 / 120 ~ 5e-8 relative.
        assert!((v.thrust[0] - 2.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-6, "{}", v.thrust[0]);
        let mut p = VesselParams::default();
        p.actuators.delay = 0.3;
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
            efficiency: [0.5, 1.0, 1.0, 1.0],
            deadzone: 0.3,
            saturation: 4.0,
            lag: 0.0,
            delay: 0.0,
            ..Default::default()
        };
        let v = Vessel::new(p.clone(), [0.0; 6]).unwrap();
        assert_eq!(v.target_thrust(&[6.0, 0.2, -5.0, 1.0]), [2.0, 0.0, -4.0, 1.0]);
        // The other forms: a dead band subtracts the threshold, a smooth
        // saturation is s tanh(f / s), reverse thrust is a fraction of forward.
        p.actuators.deadzone_form = DeadzoneForm::Band;
        p.actuators.saturation_form = SaturationForm::Smooth;
        p.actuators.reverse_ratio = [1.0, 1.0, 0.7, 1.0];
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
        p.actuators.lag = 0.2;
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
}
