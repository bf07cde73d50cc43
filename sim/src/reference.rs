//! The paper's tracking reference (section V-C): a sinusoid `y = A sin(2 pi x / L)`
//! followed at a constant speed along the path, with the heading along the
//! path and the body velocities of a vessel that follows it exactly.
//!
//! **The heading is the path's tangent**, `psi = atan(dy/dx)`, with the body
//! velocity `[speed, 0, dpsi/dt]`: no sway. That is the one reference every
//! layout can follow, fully actuated or not: a vessel without sway authority
//! (a twin-propeller catamaran, `[vessel.thrusters] matrix = [[1, 1], [0, 0],
//! [y1, -y2]]`) moves sideways only by turning, and this reference never asks
//! it to move sideways; [`Sinusoid::feedforward`] then allocates its surge
//! force and yaw moment exactly and drops the small centripetal sway force
//! (least squares). Under a cross current such a vessel must crab (head into
//! the current to hold the path), which the reference does not plan for: the
//! controller's feedback does it, from the heading error.

use serde::Deserialize;

/// Shape and speed of the sinusoid.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SinusoidParams {
    /// Amplitude `A`, m.
    pub amplitude: f64,
    /// Wavelength `L`, m.
    pub wavelength: f64,
    /// Speed along the path, m/s (paper: 0.2).
    pub speed: f64,
}

impl Default for SinusoidParams {
    fn default() -> Self {
        Self { amplitude: 1.0, wavelength: 10.0, speed: 0.2 }
    }
}

/// The sinusoid, parameterised by time.
#[derive(Clone, Debug)]
pub struct Sinusoid {
    /// Its parameters.
    pub params: SinusoidParams,
    table_dt: f64,
    table: Vec<f64>,
}

impl Sinusoid {
    /// Tabulates the path parameter `x(t)` for `duration` seconds (RK4 on the arc-length rate).
    pub fn new(params: SinusoidParams, duration: f64) -> Sinusoid {
        let k = 2.0 * std::f64::consts::PI / params.wavelength;
        let (a, v) = (params.amplitude, params.speed);
        let rate = |x: f64| v / (1.0 + (a * k * (k * x).cos()).powi(2)).sqrt();
        let table_dt = 0.005;
        let steps = (duration.max(0.0) / table_dt).ceil() as usize + 2;
        let mut table = Vec::with_capacity(steps);
        let mut x = 0.0;
        for _ in 0..steps {
            table.push(x);
            let h = table_dt;
            let k1 = rate(x);
            let k2 = rate(x + h / 2.0 * k1);
            let k3 = rate(x + h / 2.0 * k2);
            let k4 = rate(x + h * k3);
            x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        Sinusoid { params, table_dt, table }
    }

    fn path_x(&self, t: f64) -> f64 {
        let s = (t / self.table_dt).max(0.0);
        let i = (s.floor() as usize).min(self.table.len() - 2);
        let w = s - i as f64;
        self.table[i] * (1.0 - w) + self.table[i + 1] * w
    }

    /// Reference state `[x, y, psi, u, v, r]` at time `t`.
    pub fn state(&self, t: f64) -> [f64; 6] {
        let p = &self.params;
        let k = 2.0 * std::f64::consts::PI / p.wavelength;
        let x = self.path_x(t);
        let y = p.amplitude * (k * x).sin();
        let slope = p.amplitude * k * (k * x).cos();
        let psi = slope.atan();
        let dslope = -p.amplitude * k * k * (k * x).sin();
        let dx_dt = p.speed / (1.0 + slope * slope).sqrt();
        let r = dslope / (1.0 + slope * slope) * dx_dt;
        [x, y, psi, p.speed, 0.0, r]
    }
}

impl Sinusoid {
    /// The body velocities `nu = [u, v, r]` of the reference at `t` and their rates
    /// `nu_dot` (central differences of 1 ms; forward at `t = 0`).
    pub fn body_motion(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let h = 1e-3;
        let (s, sp) = (self.state(t), self.state(t + h));
        let sm = self.state((t - h).max(0.0));
        let span = if t >= h { 2.0 * h } else { h };
        ([s[3], s[4], s[5]], [(sp[3] - sm[3]) / span, (sp[4] - sm[4]) / span, (sp[5] - sm[5]) / span])
    }

    /// The thrust that makes the reference at `t` an exact motion of a vessel with
    /// mass matrix `mass`, damping `damping` / `damping_quadratic` and allocation `b`
    /// (3 rows of K): inverse dynamics of eq. 5, `tau = M nu_dot + C(nu) nu + D(nu) nu`,
    /// through the pseudo-inverse, `f = B^+ tau` (`B' (B B')^-1 tau` when B spans
    /// surge, sway and yaw). Not clipped to any bound.
    ///
    /// For an underactuated `b` (a twin-propeller boat: no sway force) this is the
    /// least-squares allocation ([`crate::allocation::allocate`]): the surge force
    /// and yaw moment the path needs, exactly, and the sway force it needs in a
    /// turn (`m11 u r`, the centripetal force) dropped, as no command can give it.
    /// Such a vessel follows the same reference: its heading is the path's tangent
    /// already (see the module docs), so the thrusters push along the path.
    ///
    /// This is the simulated crew's feedforward ([`crate::campaign`]), the truth
    /// side's own copy of the force balance, kept independent of the model code on
    /// purpose like the rest of this crate. The controller's feedforward is
    /// `closed_loop::feedforward`, over the model's `codegen::physics`; a test in
    /// `tests/` checks that the two agree.
    pub fn feedforward(
        &self,
        t: f64,
        mass: &[[f64; 3]; 3],
        damping: &[f64; 3],
        damping_quadratic: &[f64; 3],
        b: &crate::allocation::ThrustMatrix,
    ) -> Vec<f64> {
        let (nu, nudot) = self.body_motion(t);
        let m = mass;
        let mu = m[0][0] * nu[0] + m[0][1] * nu[1] + m[0][2] * nu[2];
        let mv = m[1][0] * nu[0] + m[1][1] * nu[1] + m[1][2] * nu[2];
        let coriolis = [-mv * nu[2], mu * nu[2], mv * nu[0] - mu * nu[1]];
        let tau: [f64; 3] = std::array::from_fn(|i| {
            (0..3).map(|j| m[i][j] * nudot[j]).sum::<f64>()
                + coriolis[i]
                + damping[i] * nu[i]
                + damping_quadratic[i] * nu[i].abs() * nu[i]
        });
        crate::allocation::allocate(b, &tau)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Along a straight stretch at constant speed the feedforward is pure surge
    /// damping: `f1 = f2 = d u / 2`.
    #[test]
    fn feedforward_of_a_straight_line_is_the_damping_force() {
        let s = Sinusoid::new(SinusoidParams { amplitude: 0.0, wavelength: 10.0, speed: 0.2 }, 10.0);
        let b = [vec![1.0, 1.0, 0.0, 0.0], vec![0.0, 0.0, 1.0, 1.0], vec![0.225, -0.225, 0.45, -0.45]];
        let f = s.feedforward(
            3.0,
            &[[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]],
            &[4.0, 5.33, 0.9],
            &[0.0; 3],
            &b,
        );
        for (got, want) in f.iter().zip([0.4, 0.4, 0.0, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{f:?}");
        }
    }

    #[test]
    fn the_reference_moves_at_the_set_speed_along_the_sine() {
        let s = Sinusoid::new(SinusoidParams::default(), 100.0);
        for i in 0..900 {
            let t = i as f64 * 0.1;
            let (a, b) = (s.state(t), s.state(t + 0.1));
            let v = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() / 0.1;
            assert!((v - 0.2).abs() < 1e-3, "speed {v} at {t}");
            let k = 2.0 * std::f64::consts::PI / 10.0;
            assert!((a[1] - (k * a[0]).sin()).abs() < 1e-12);
        }
    }
}
