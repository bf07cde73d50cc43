//! The online learner's settings: the update method, its parameters and the guard rails, with the
//! defaults and their validation.

/// How the online learner updates the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OnlineMethod {
    /// Algorithm 1 as in the paper: Adam steps on every layer, on minibatches
    /// from the replay buffer.
    Adam,
    /// Recursive least squares on the output layer, with exponential
    /// forgetting: the hidden layers are kept as pretrained features and the
    /// output layer is the exact least-squares fit to the recent pairs,
    /// weighted by `forgetting^age`. It adapts within a few forgetting time
    /// constants, and each update costs `O(hidden^2)`.
    LastLayerRls,
    /// Only the output layer's bias follows the recent error: each pair moves
    /// it by `1 - forgetting` of the network's error there, so the bias is the
    /// exponentially weighted mean of what the network leaves unexplained (a
    /// disturbance estimate, as in offset-free MPC). The network's shape is
    /// kept, so it cannot learn closed-loop correlations between the commands
    /// and the disturbance it is fighting.
    OutputBias,
    /// Both: the Adam steps of Algorithm 1 learn the residual's shape slowly,
    /// and the output bias then follows what they leave, fast.
    AdamAndBias,
}

/// The frame the output bias is tracked in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BiasFrame {
    /// Each output's bias on its own, in the body frame the network predicts in.
    Body,
    /// Surge and sway as one world-frame vector, rotated into the body frame at
    /// the pair's heading (yaw stays as it is): a current or a wave drift is
    /// fixed in the world, so it turns in the body frame as the vessel turns,
    /// and the network's features (body-frame velocities and thrusts) do not
    /// say where the vessel points.
    World,
}

/// Settings of the online learner.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineConfig {
    /// What an update is.
    pub method: OnlineMethod,
    /// Adam learning rate (scaled targets).
    pub lr: f64,
    /// RLS: the weight of a pair one step older (time constant `dt / (1 - forgetting)`).
    pub forgetting: f64,
    /// RLS: the initial covariance `P = prior I` (larger trusts the first pairs more),
    /// and `P`'s trace is kept below `prior` times its size, so that directions the
    /// data stop exciting do not wind up.
    pub prior: f64,
    /// Output bias: the frame it is tracked in.
    pub frame: BiasFrame,
    /// Minibatch size.
    pub batch: usize,
    /// Adam steps per control step (the bias and RLS methods take one update per pair).
    pub steps_per_tick: usize,
    /// Pairs kept in the replay buffer (oldest dropped first).
    pub buffer: usize,
    /// Pairs (held out or not) before learning starts.
    pub warmup: usize,
    /// Every `holdout_every`-th pair is held out: Adam never trains on it, and
    /// the guard rails judge on the held-out pairs (0 or 1: nothing is held
    /// out and the guard judges on the newest training pairs).
    pub holdout_every: usize,
    /// Held-out pairs (the newest) the guard rails judge an update on; with
    /// holding out off, the newest pairs of the replay buffer.
    pub guard_window: usize,
    /// How many standard errors of the per-pair difference an update's error
    /// on the guard window may lie above the better reference's and still count
    /// as no worse (0: the mean errors compared as they are).
    pub guard_tolerance: f64,
    /// An output larger than this many times the largest |target| seen is implausible.
    pub plausible: f64,
    /// `false` keeps every update with finite outputs: the guard rails off, to
    /// measure what they prevent.
    pub guard_rails: bool,
    /// Seeds the minibatch draws.
    pub seed: u64,
}

impl Default for OnlineConfig {
    /// The world-frame output bias with a 5 s time constant (forgetting 0.98 at 10 Hz). What the pretrained
    /// network cannot know is the disturbance of the day (a current, a wave drift): fixed in the world and
    /// slowly varying. A bias follows it without touching the shape learned offline, so the closed loop
    /// cannot teach the network the correlation between the thrust and the disturbance it fights; 5 s
    /// averages the noise of about 50 differentiated velocity samples yet follows a current that changes over
    /// tens of seconds. The README's online learning section compares it with the other methods.
    ///
    /// The Adam settings (`lr` 1e-5, batch 32, a 3000-pair buffer of 5 minutes) apply when `method` is
    /// `adam` or `adam_and_bias`: a learning rate above the paper's 3e-7 so that the network moves within a
    /// run, and a buffer long enough that a minibatch is not dominated by the last manoeuvre. `warmup` waits
    /// for two batches' worth of pairs so that the first draws are not repeats. Every 4th pair is held out,
    /// so that three quarters still train; the guard rails judge on the newest 100 held-out pairs (the last
    /// 40 s at 10 Hz), enough pairs for the paired comparison's standard error to be small against a
    /// harmful update's effect, and 2 standard errors of tolerance keep the noise of that comparison from
    /// rolling back sound updates. `plausible` = 5 refuses outputs far beyond any residual seen while leaving
    /// room for a disturbance that grows.
    fn default() -> Self {
        Self {
            method: OnlineMethod::OutputBias,
            lr: 1e-5,
            forgetting: 0.98,
            prior: 1.0,
            frame: BiasFrame::World,
            batch: 32,
            steps_per_tick: 1,
            buffer: 3000,
            warmup: 64,
            holdout_every: 4,
            guard_window: 100,
            guard_tolerance: 2.0,
            plausible: 5.0,
            guard_rails: true,
            seed: 1,
        }
    }
}

impl OnlineConfig {
    /// The paper's setting: Adam on the whole network at learning rate 3e-7
    /// (section IV-C, Algorithm 1).
    pub fn paper() -> Self {
        Self { method: OnlineMethod::Adam, lr: 3e-7, ..Self::default() }
    }

    /// A short description for reports, e.g. "output bias (world frame, forgetting 0.98)".
    pub fn describe(&self) -> String {
        let what = match self.method {
            OnlineMethod::Adam => format!("Adam, lr {:e}", self.lr),
            OnlineMethod::LastLayerRls => format!("last-layer RLS, forgetting {}", self.forgetting),
            OnlineMethod::OutputBias => {
                format!("output bias ({:?} frame, forgetting {})", self.frame, self.forgetting).to_lowercase()
            }
            OnlineMethod::AdamAndBias => format!(
                "Adam, lr {:e}, and output bias ({} frame, forgetting {})",
                self.lr,
                format!("{:?}", self.frame).to_lowercase(),
                self.forgetting
            ),
        };
        if !self.guard_rails {
            format!("{what}, guard rails off")
        } else {
            what
        }
    }

    /// Algorithm 1 (Adam on every layer) with the default's learning rate, 1e-5.
    pub fn adam() -> Self {
        Self { method: OnlineMethod::Adam, ..Self::default() }
    }

    /// Whether pairs are held out for the guard rails (`holdout_every` >= 2).
    pub fn holds_out(&self) -> bool {
        self.holdout_every >= 2
    }

    /// Whether the settings are usable; the error names the first setting that is not.
    pub fn validate(&self) -> Result<(), OnlineConfigError> {
        let cfg = self;
        let problems = [
            (cfg.lr > 0.0 && cfg.lr.is_finite(), "lr", cfg.lr, "must be a positive number"),
            (cfg.batch >= 1, "batch", cfg.batch as f64, "must be at least 1"),
            (cfg.buffer >= cfg.batch, "buffer", cfg.buffer as f64, "must hold at least one batch"),
            (cfg.steps_per_tick >= 1, "steps_per_tick", cfg.steps_per_tick as f64, "must be at least 1"),
            (cfg.guard_window >= 1, "guard_window", cfg.guard_window as f64, "must be at least 1"),
            (cfg.plausible > 0.0, "plausible", cfg.plausible, "must be positive"),
            (
                cfg.guard_tolerance >= 0.0 && cfg.guard_tolerance.is_finite(),
                "guard_tolerance",
                cfg.guard_tolerance,
                "must be a number >= 0",
            ),
            (cfg.forgetting > 0.0 && cfg.forgetting <= 1.0, "forgetting", cfg.forgetting, "must be in (0, 1]"),
            (cfg.prior > 0.0 && cfg.prior.is_finite(), "prior", cfg.prior, "must be a positive number"),
        ];
        match problems.into_iter().find(|p| !p.0) {
            Some((_, key, value, expected)) => Err(OnlineConfigError::Invalid { key, value, expected }),
            None => Ok(()),
        }
    }
}

/// An [`OnlineConfig`] that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OnlineConfigError {
    /// A setting is out of its domain.
    #[error("online learning settings: {key} {expected}, found {value}")]
    Invalid {
        /// The field (and TOML key under `[online]`), e.g. `"lr"`.
        key: &'static str,
        /// Its value (counts converted to `f64`).
        value: f64,
        /// What it must be, e.g. `"must be a positive number"`.
        expected: &'static str,
    },
}
