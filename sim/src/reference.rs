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
//! the current to hold the path), which this reference does not plan for: the
//! controller's feedback does it, from the heading error.
//!
//! **The course-based reference** (`[reference] heading = "course"`, the
//! default for a vessel without sway force) plans it: the velocity over ground
//! holds the path's course `chi` and the heading is `chi - beta` for a crab
//! angle `beta` ([`Sinusoid::crabbed_state`]), the sideslip compensation of
//! marine guidance laws (Fossen's integral LOS, sideslip-compensated LOS). The
//! truth side only gives the geometry; the estimate of `beta` is made from the
//! controller's measurements on the controller side (`closed_loop::reference`).

use serde::Deserialize;

/// Which heading the reference asks for (`[reference] heading`).
///
/// The position reference is the same in every mode; what differs is the
/// heading and the body velocities that go with it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Heading {
    /// `"auto"` (the default): `"course"` when the controller's thrusters
    /// cannot push sideways (its thrust matrix has rank below 3, as a
    /// twin-propeller boat's), `"path"` otherwise. The controller side resolves
    /// it (`closed_loop::reference`), as only it knows the spec.
    #[default]
    Auto,
    /// `"path"`: the heading along the path's tangent, body velocity
    /// `[speed, 0, r]` ([`Sinusoid::state`]; the paper's reference).
    Path,
    /// `"course"`: the velocity over ground follows the path (its course `chi`
    /// is the tangent) and the heading crabs by an estimated sideslip angle
    /// `beta`: `psi = chi - beta`, body velocity `[U cos beta, U sin beta, r]`
    /// ([`Sinusoid::crabbed_state`]). Where `beta` comes from is the
    /// controller side's business (`closed_loop::reference`).
    Course,
}

/// Shape and speed of the sinusoid, and the heading mode.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SinusoidParams {
    /// Amplitude `A`, m.
    pub amplitude: f64,
    /// Wavelength `L`, m.
    pub wavelength: f64,
    /// Speed along the path, m/s (paper: 0.2).
    pub speed: f64,
    /// `heading`: the path's tangent or the course with a crab angle ([`Heading`]).
    pub heading: Heading,
    /// `crab_time_constant`, s: the low-pass filter of the crab-angle estimate
    /// of `heading = "course"` (default [`CRAB_TIME_CONSTANT`]).
    pub crab_time_constant: f64,
    /// `crab_limit`, rad: the bound on the crab-angle estimate (default
    /// [`CRAB_LIMIT`]); below pi/2.
    pub crab_limit: f64,
}

/// Default `crab_time_constant`, s. The estimate follows a current (minutes)
/// and averages out what is faster: the waves' sway motion (periods of 3 s on
/// the paper's spectrum) and the vessel's own sway and yaw transients (time
/// constants of 1-7 s on the shipped hulls), which a heading reference taken
/// from a raw measurement would feed straight back into the heading. Ten
/// seconds is slow against all of these, so the heading reference moves at
/// most `2 crab_limit / 10 s` and the loop sees it as a slowly moving target.
pub const CRAB_TIME_CONSTANT: f64 = 10.0;

/// Default `crab_limit`, rad (0.5 rad = 28.6 deg): a crab this large is a
/// cross current of over half the path speed (`tan 0.5 = 0.55`); beyond it the
/// estimate is held at the bound rather than turning the heading reference
/// further across the path.
pub const CRAB_LIMIT: f64 = 0.5;

impl Default for SinusoidParams {
    fn default() -> Self {
        Self {
            amplitude: 1.0,
            wavelength: 10.0,
            speed: 0.2,
            heading: Heading::Auto,
            crab_time_constant: CRAB_TIME_CONSTANT,
            crab_limit: CRAB_LIMIT,
        }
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
    /// The course-based reference state at `t` for the crab angle `beta` (rad):
    /// the path's position, the heading `chi - beta` with `chi` the path's
    /// tangent (the course the velocity over ground must hold), and the body
    /// velocities over ground `[U cos beta, U sin beta, r]` that move the vessel
    /// along the path at the speed `U` with that heading. `beta = 0` is
    /// [`Sinusoid::state`] exactly; `beta` is held, so `r = dchi/dt`.
    ///
    /// Sign: `beta = chi - psi`, the angle from the heading to the velocity over
    /// ground, positive when the vessel moves to its port side (`v > 0`), i.e. a
    /// current from starboard pushes it and it heads to starboard of the path.
    pub fn crabbed_state(&self, t: f64, beta: f64) -> [f64; 6] {
        let s = self.state(t);
        if beta == 0.0 {
            return s;
        }
        let (sb, cb) = beta.sin_cos();
        [s[0], s[1], s[2] - beta, s[3] * cb, s[3] * sb, s[5]]
    }

    /// [`Sinusoid::body_motion`] of [`Sinusoid::crabbed_state`]: the body
    /// velocities over ground and their rates for the held crab angle `beta`
    /// (the path's speed and turn rate, the speed split into surge and sway).
    pub fn crabbed_body_motion(&self, t: f64, beta: f64) -> ([f64; 3], [f64; 3]) {
        let (nu, dnu) = self.body_motion(t);
        if beta == 0.0 {
            return (nu, dnu);
        }
        let (sb, cb) = beta.sin_cos();
        // The path reference has no sway: nu = [U, 0, r].
        ([nu[0] * cb, nu[0] * sb, nu[2]], [dnu[0] * cb, dnu[0] * sb, dnu[2]])
    }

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
        let s =
            Sinusoid::new(SinusoidParams { amplitude: 0.0, wavelength: 10.0, speed: 0.2, ..Default::default() }, 10.0);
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

    /// The crabbed reference's velocity over ground, turned to the earth frame
    /// by its own heading, is the path's: speed `U` along the tangent, for any
    /// crab angle; and `beta = 0` is the path reference bit for bit.
    #[test]
    fn the_crabbed_reference_moves_along_the_path_over_ground() {
        let s =
            Sinusoid::new(SinusoidParams { amplitude: 3.0, wavelength: 40.0, speed: 1.0, ..Default::default() }, 60.0);
        for i in 0..600 {
            let t = i as f64 * 0.1;
            assert_eq!(s.crabbed_state(t, 0.0), s.state(t));
            let p = s.state(t);
            for beta in [-0.4, 0.1, 0.3] {
                let q = s.crabbed_state(t, beta);
                let (sp, cp) = q[2].sin_cos();
                let ground = [cp * q[3] - sp * q[4], sp * q[3] + cp * q[4]];
                let want = [p[3] * p[2].cos(), p[3] * p[2].sin()];
                assert!((ground[0] - want[0]).abs() < 1e-12 && (ground[1] - want[1]).abs() < 1e-12);
                assert_eq!((q[0], q[1], q[5]), (p[0], p[1], p[5]));
                let (nu, _) = s.crabbed_body_motion(t, beta);
                assert!((nu[0] - q[3]).abs() < 1e-12 && (nu[1] - q[4]).abs() < 1e-12 && (nu[2] - q[5]).abs() < 1e-12);
            }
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
