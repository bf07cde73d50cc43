//! The thrusters' imperfections, per thruster: what each propeller delivers
//! for a command (`[vessel.actuators]`).
//!
//! Every per-thruster key takes either one number, for all thrusters, or an
//! array of one number per thruster (`efficiency = [1.0, 0.6]`), checked
//! against the layout's thruster count by `Scenario::parse`.

use serde::de::{self, Deserializer, SeqAccess, Visitor};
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

/// A value per thruster: one for all, or one each.
///
/// Equality is by value: `All(1.0)` equals `Each([1.0, 1.0, 1.0, 1.0])`, as
/// the two give every thruster the same number (so a scenario file that
/// writes the defaults out is the default scenario).
#[derive(Clone, Debug)]
pub enum PerThruster {
    /// The same value for every thruster (a TOML number).
    All(f64),
    /// One value per thruster, in thruster order (a TOML array).
    Each(Vec<f64>),
}

impl PerThruster {
    /// Thruster `k`'s value (0-based). Panics for `k` beyond an `Each` array;
    /// `Scenario::parse` and [`Actuators::check`] make sure arrays are K long.
    pub fn get(&self, k: usize) -> f64 {
        match self {
            PerThruster::All(v) => *v,
            PerThruster::Each(v) => v[k],
        }
    }

    /// The values of `nu` thrusters.
    pub fn values(&self, nu: usize) -> Vec<f64> {
        (0..nu).map(|k| self.get(k)).collect()
    }

    /// Whether this fits `nu` thrusters: a scalar always, an array of length `nu`.
    pub fn fits(&self, nu: usize) -> bool {
        match self {
            PerThruster::All(_) => true,
            PerThruster::Each(v) => v.len() == nu,
        }
    }

    /// Whether every value given satisfies `ok`.
    pub fn all(&self, ok: impl Fn(f64) -> bool) -> bool {
        match self {
            PerThruster::All(v) => ok(*v),
            PerThruster::Each(v) => v.iter().all(|&x| ok(x)),
        }
    }

    /// The largest value given (for a scalar, the scalar).
    pub fn max(&self) -> f64 {
        match self {
            PerThruster::All(v) => *v,
            PerThruster::Each(v) => v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// Sets thruster `k`'s value, spreading a scalar over `nu` thrusters first.
    pub fn set(&mut self, k: usize, value: f64, nu: usize) {
        if let PerThruster::All(v) = *self {
            *self = PerThruster::Each(vec![v; nu]);
        }
        if let PerThruster::Each(v) = self {
            v[k] = value;
        }
    }
}

impl PartialEq for PerThruster {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (PerThruster::All(a), PerThruster::All(b)) => a == b,
            (PerThruster::Each(a), PerThruster::Each(b)) => a == b,
            (PerThruster::All(a), PerThruster::Each(v)) | (PerThruster::Each(v), PerThruster::All(a)) => {
                v.iter().all(|x| x == a)
            }
        }
    }
}

impl From<f64> for PerThruster {
    fn from(v: f64) -> Self {
        PerThruster::All(v)
    }
}

impl<const N: usize> From<[f64; N]> for PerThruster {
    fn from(v: [f64; N]) -> Self {
        PerThruster::Each(v.to_vec())
    }
}

impl From<Vec<f64>> for PerThruster {
    fn from(v: Vec<f64>) -> Self {
        PerThruster::Each(v)
    }
}

/// Compares with an array as the thruster values (an `All` with every entry).
impl<const N: usize> PartialEq<[f64; N]> for PerThruster {
    fn eq(&self, other: &[f64; N]) -> bool {
        self.fits(N) && (0..N).all(|k| self.get(k) == other[k])
    }
}

// By hand rather than `#[serde(untagged)]`, whose error ("did not match any
// variant") would not say what the key takes.
impl<'de> Deserialize<'de> for PerThruster {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = PerThruster;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number (for every thruster) or an array of numbers (one per thruster)")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<PerThruster, E> {
                Ok(PerThruster::All(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<PerThruster, E> {
                Ok(PerThruster::All(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<PerThruster, E> {
                Ok(PerThruster::All(v as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<PerThruster, A::Error> {
                let mut out = Vec::new();
                while let Some(v) = seq.next_element::<f64>()? {
                    out.push(v);
                }
                Ok(PerThruster::Each(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// Actuator imperfections, each off by default; every per-thruster key is a
/// [`PerThruster`].
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Actuators {
    /// Fraction of the commanded thrust each thruster delivers (1 = healthy).
    pub efficiency: PerThruster,
    /// Commands with `|f|` below this give no thrust, N (0 = none).
    pub deadzone: PerThruster,
    /// Largest thrust a thruster delivers, N (infinite = none; below the
    /// controller's bound it is a hidden saturation). Symmetric, before the
    /// efficiency; see `thrust_min`/`thrust_max` for a propeller's own limits.
    pub saturation: PerThruster,
    /// Time constant of the thrust response, s (0 = instantaneous).
    pub lag: PerThruster,
    /// Transport delay of the commands, s (0 = none; rounded to substeps).
    pub delay: PerThruster,
    /// Shape of the dead-zone (`cut` or `band`).
    pub deadzone_form: DeadzoneForm,
    /// Shape of the saturation (`hard` or `smooth`).
    pub saturation_form: SaturationForm,
    /// Reverse over forward thrust for the same command magnitude (1 = symmetric).
    pub reverse_ratio: PerThruster,
    /// Most negative (reverse) thrust delivered, N (-inf = none): a hard clamp
    /// of the delivered thrust after every other effect, for a propeller whose
    /// reverse maximum differs from its forward one.
    pub thrust_min: PerThruster,
    /// Largest forward thrust delivered, N (+inf = none), like `thrust_min`.
    pub thrust_max: PerThruster,
    /// Order of the thrust response (`first_order` or `second_order`); `lag` is its time constant.
    pub response: Response,
    /// Damping ratio of the second-order response.
    pub damping_ratio: f64,
}

impl Default for Actuators {
    fn default() -> Self {
        Self {
            efficiency: PerThruster::All(1.0),
            deadzone: PerThruster::All(0.0),
            saturation: PerThruster::All(f64::INFINITY),
            lag: PerThruster::All(0.0),
            delay: PerThruster::All(0.0),
            deadzone_form: DeadzoneForm::Cut,
            saturation_form: SaturationForm::Hard,
            reverse_ratio: PerThruster::All(1.0),
            thrust_min: PerThruster::All(f64::NEG_INFINITY),
            thrust_max: PerThruster::All(f64::INFINITY),
            response: Response::FirstOrder,
            damping_ratio: 1.0,
        }
    }
}

/// One problem [`Actuators::check`] found: the key and what it must be.
pub type ActuatorProblem = (&'static str, String);

impl Actuators {
    /// The per-thruster keys, for messages and checks.
    pub fn per_thruster(&self) -> [(&'static str, &PerThruster); 8] {
        [
            ("efficiency", &self.efficiency),
            ("deadzone", &self.deadzone),
            ("saturation", &self.saturation),
            ("lag", &self.lag),
            ("delay", &self.delay),
            ("reverse_ratio", &self.reverse_ratio),
            ("thrust_min", &self.thrust_min),
            ("thrust_max", &self.thrust_max),
        ]
    }

    /// The first key that does not fit `nu` thrusters or holds a value the
    /// simulator cannot use (a reversed or NaN clamp would panic there), with
    /// what was expected.
    pub fn check(&self, nu: usize) -> Result<(), ActuatorProblem> {
        for (key, v) in self.per_thruster() {
            if let PerThruster::Each(values) = v {
                if values.len() != nu {
                    return Err((
                        key,
                        format!(
                            "vessel.actuators.{key} has {} values but the vessel has {nu} thrusters; \
                             give one number for all, or {nu}",
                            values.len()
                        ),
                    ));
                }
            }
        }
        let checks: [(&'static str, bool, &str); 8] = [
            ("efficiency", self.efficiency.all(f64::is_finite), "must be finite"),
            ("deadzone", self.deadzone.all(|v| v.is_finite()), "must be finite"),
            ("saturation", self.saturation.all(|v| v >= 0.0), "must be >= 0 (inf for none)"),
            ("lag", self.lag.all(|v| v >= 0.0 && v.is_finite()), "must be finite and >= 0"),
            (
                "delay",
                self.delay.all(|v| (0.0..=crate::scenario::MAX_DURATION).contains(&v)),
                "must be >= 0 and at most 86400 s",
            ),
            ("reverse_ratio", self.reverse_ratio.all(f64::is_finite), "must be finite"),
            ("thrust_min", self.thrust_min.all(|v| v <= 0.0), "must be <= 0 N (-inf for none)"),
            ("thrust_max", self.thrust_max.all(|v| v >= 0.0), "must be >= 0 N (inf for none)"),
        ];
        for (key, ok, what) in checks {
            if !ok {
                let each = if matches!(self.per_thruster().iter().find(|p| p.0 == key), Some((_, PerThruster::Each(_))))
                {
                    "every value of "
                } else {
                    ""
                };
                return Err((key, format!("{each}vessel.actuators.{key} {what}")));
            }
        }
        Ok(())
    }

    /// The thrust thruster `k` is driven towards for command `f` (the static
    /// map): saturation, dead-zone, efficiency, reverse ratio ([`Actuators::set_point`]),
    /// then the hard limits `thrust_min`/`thrust_max` ([`Actuators::limit`]).
    pub fn static_map(&self, k: usize, f: f64) -> f64 {
        self.limit(k, self.set_point(k, f))
    }

    /// Thruster `k`'s delivered thrust `f` clamped to its hard limits.
    pub fn limit(&self, k: usize, f: f64) -> f64 {
        // Clamping by infinite limits returns `f` unchanged, bit for bit.
        f.clamp(self.thrust_min.get(k), self.thrust_max.get(k))
    }

    /// The static map of command `f` before the hard limits: saturation,
    /// dead-zone, efficiency, reverse ratio, in the command's own units (a thrust,
    /// or with `[vessel.propellers] input = "shaft_speed"` a shaft speed).
    pub fn set_point(&self, k: usize, f: f64) -> f64 {
        let saturation = self.saturation.get(k);
        let f = match self.saturation_form {
            SaturationForm::Hard => f.clamp(-saturation, saturation),
            SaturationForm::Smooth if saturation.is_finite() => saturation * (f / saturation).tanh(),
            SaturationForm::Smooth => f,
        };
        let deadzone = self.deadzone.get(k);
        let f = if f.abs() < deadzone {
            0.0
        } else {
            match self.deadzone_form {
                DeadzoneForm::Cut => f,
                DeadzoneForm::Band => f - deadzone * f.signum(),
            }
        };
        let f = self.efficiency.get(k) * f;
        if f < 0.0 {
            self.reverse_ratio.get(k) * f
        } else {
            f
        }
    }

    /// Whether thruster `k` responds with a lag (and so carries a thrust state).
    pub fn lagged(&self, k: usize) -> bool {
        self.lag.get(k) > 0.0
    }

    /// Whether thruster `k`'s lag is the second-order response.
    pub fn second_order(&self, k: usize) -> bool {
        self.lagged(k) && self.response == Response::SecondOrder
    }
}

/// What a mapped thruster's command is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PropellerInput {
    /// A thrust, N, as the controller plans it. The drive turns it into a shaft
    /// speed set point on the forward curve, `n = sign(f) sqrt(|f| / k_forward)`
    /// (a drive calibrated ahead, as bollard-pull tests calibrate it), so astern
    /// the propeller delivers `k_reverse / k_forward` of the command.
    #[default]
    Thrust,
    /// The shaft speed set point itself, rev/s (a vessel commanded in rpm; the
    /// controller's spec must then model `k n |n|` itself, e.g. in `[[vehicle.force]]`).
    ShaftSpeed,
}

/// `[vessel.propellers]`: fixed-pitch propellers, whose thrust is `k n |n|` of
/// the shaft speed `n` (rev/s), with one `k` ahead and another astern. With it
/// the lag of `[vessel.actuators]` acts on the shaft speed, as a motor's inertia
/// does, so the thrust rises as the square of a first-order response (slower to
/// start than a thrust lag of the same time constant, and quicker to drop).
/// Absent, the thrust itself responds.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Propellers {
    /// Thrust coefficient ahead, N / (rev/s)^2 (`K_T rho D^4`); one number, or one per thruster.
    pub k_forward: PerThruster,
    /// Thrust coefficient astern, N / (rev/s)^2 (default: `k_forward`; a fixed-pitch
    /// propeller's is typically 0.6-0.8 of it).
    #[serde(default)]
    pub k_reverse: Option<PerThruster>,
    /// What the commands are (`thrust`, the default, or `shaft_speed`).
    #[serde(default)]
    pub input: PropellerInput,
}

impl Propellers {
    /// Thruster `k`'s coefficient astern.
    fn reverse(&self, k: usize) -> f64 {
        self.k_reverse.as_ref().unwrap_or(&self.k_forward).get(k)
    }

    /// The first key that does not fit `nu` thrusters or is not a positive,
    /// finite coefficient, with what was expected.
    pub fn check(&self, nu: usize) -> Result<(), ActuatorProblem> {
        for (key, v) in [("k_forward", Some(&self.k_forward)), ("k_reverse", self.k_reverse.as_ref())] {
            let Some(v) = v else { continue };
            if !v.fits(nu) {
                return Err((
                    key,
                    format!(
                        "vessel.propellers.{key} does not have one value per thruster (the vessel has {nu}); \
                         give one number for all, or {nu}"
                    ),
                ));
            }
            if !v.all(|c| c > 0.0 && c.is_finite()) {
                return Err((key, format!("vessel.propellers.{key} must be a positive, finite N/(rev/s)^2")));
            }
        }
        Ok(())
    }

    /// The shaft speed thruster `k` is driven towards for its set point (a thrust
    /// or a shaft speed, by [`Propellers::input`]).
    pub fn shaft_target(&self, k: usize, set_point: f64) -> f64 {
        match self.input {
            PropellerInput::Thrust => set_point.signum() * (set_point.abs() / self.k_forward.get(k)).sqrt(),
            PropellerInput::ShaftSpeed => set_point,
        }
    }

    /// The thrust of thruster `k` at shaft speed `n`: `k n |n|`.
    pub fn thrust(&self, k: usize, n: f64) -> f64 {
        let c = if n >= 0.0 { self.k_forward.get(k) } else { self.reverse(k) };
        c * n * n.abs()
    }
}
