//! Training pairs from recordings: the window `h_{k-1}` of eq. 17 and the
//! residual acceleration `eps_{k-1}` of eq. 19.
//!
//! For consecutive samples `k-1`, `k` of a recording (measured state `q_hat`,
//! command `f` held over the period):
//!
//! - `v_k^-` is the *nominal* model's one-step prediction from `q_hat_{k-1}`
//!   under `f_{k-1}` (the spec's RK4 with its substeps, no residual; with an
//!   `actuator_lag` in the spec, under the thrust the lag makes of the
//!   commands, [`ActingThrust`]);
//! - `eps_{k-1} = (v_hat_k - v_k^-) / dt`, in the rows the residual feeds;
//! - `h_{k-1} = [x_{k-1}, x_{k-2}, ..., x_{k-1-T}]` with `x_j` the features of
//!   `(q_hat_j, f_j)`, newest first: exactly the MLP input the controller builds.
//!
//! The first `T` samples of a recording have no full window and give no pair.
//! Any recording in the strict CSV format trains the same way, simulated or real.

use runtime::ResidualLayout;
use sim::recording::Recording;

/// The residual layout a spec's `[residual]` describes (`None` without one).
pub fn layout_of(spec: &codegen::Spec) -> Option<ResidualLayout> {
    const STATES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];
    let r = spec.residual.as_ref()?;
    let name = |i: usize| if i < 6 { STATES[i].to_string() } else { format!("f{}", i - 5) };
    Some(ResidualLayout {
        features: r.features.iter().map(|&i| name(i)).collect(),
        history: r.history_samples,
        dt: spec.dt,
        hidden: r.hidden.clone(),
        outputs: r.outputs.iter().map(|a| a.name().to_string()).collect(),
        newest: r.newest.iter().map(|&j| name(r.features[j])).collect(),
    })
}

/// The nominal model's one-step prediction: the spec's force balance from
/// codegen's graph through the generic solver's RK4, residual off.
pub struct NominalModel {
    solver: generic::GenericSolver,
    nu: usize,
    lag: f64,
}

impl NominalModel {
    /// The nominal model of `spec` (its residual, if any, contributes zero).
    pub fn new(spec: &codegen::Spec) -> Result<Self, NominalError> {
        let solver = generic::GenericSolver::new(spec, Default::default())?;
        let lag = spec.parameters.iter().find(|p| p.name == runtime::LAG_PARAMETER).map_or(0.0, |p| p.default);
        Ok(Self { solver, nu: spec.nu(), lag })
    }

    /// Inputs per sample.
    pub fn nu(&self) -> usize {
        self.nu
    }

    /// The model with thrust lag `lag` (s) instead of the spec's
    /// (`TrainConfig::actuator_lag`).
    pub fn with_lag(mut self, lag: f64) -> Self {
        self.lag = lag;
        self
    }

    /// The lag the targets are measured with: the spec's `actuator_lag` (s; 0 without)
    /// unless [`Self::with_lag`] set another: the training targets are
    /// measured against the thrust this lag makes of the commands
    /// ([`ActingThrust`]), since the controller compensates it.
    pub fn lag(&self) -> f64 {
        self.lag
    }

    /// The state one period after `q` under the held command `f`.
    pub fn predict(&mut self, q: &[f64; 6], f: &[f64]) -> [f64; 6] {
        let next = self.solver.step(q, f);
        let mut out = [0.0; 6];
        out.copy_from_slice(&next[..6]);
        out
    }
}

/// The thrust acting on the vessel under a first-order lag `T f_dot = f_c -
/// f` of the commands `f_c` (each held over its period): what the nominal
/// prediction of a training target is fed when the spec carries an
/// `actuator_lag`. Without a lag it is the command itself.
///
/// The controller compensates the spec's lag (`closed_loop::Compensated`), so
/// the residual must learn what the model leaves out *besides* it. Measured
/// against the command instead, a lag of 0.3 s at `dt` 0.1 s puts 85 % of
/// every command change into the target (`-(1 - w) B / M` per newton with
/// `w = 1 - (T / dt)(1 - exp(-dt / T))` the share of the command a period
/// delivers), the net learns to cancel the model's thrust gain, and the plan
/// is left without authority.
#[derive(Clone, Debug)]
pub struct ActingThrust {
    lag: f64,
    dt: f64,
    thrust: Option<Vec<f64>>,
    mean: Vec<f64>,
}

impl ActingThrust {
    /// Lag `lag` (s, 0 for none) at period `dt`, nothing commanded yet.
    pub fn new(lag: f64, dt: f64) -> Self {
        Self { lag, dt, thrust: None, mean: Vec::new() }
    }

    /// Forgets the thrust (the next command is taken as held before it).
    pub fn reset(&mut self) {
        self.thrust = None;
    }

    /// The mean thrust of the period over which `f` is held; the thrust moves
    /// on to the period's end. Before the first command the thrust is taken
    /// as that command held (a recording may start mid-run).
    pub fn period(&mut self, f: &[f64]) -> &[f64] {
        let thrust = self.thrust.get_or_insert_with(|| f.to_vec());
        self.mean.clear();
        if self.lag > 0.0 {
            let e = (-self.dt / self.lag).exp();
            for (t, &c) in thrust.iter_mut().zip(f) {
                self.mean.push(c + (*t - c) * self.lag / self.dt * (1.0 - e));
                *t = c + (*t - c) * e;
            }
        } else {
            thrust.copy_from_slice(f);
            self.mean.extend_from_slice(f);
        }
        &self.mean
    }
}

/// Why the nominal model of a spec cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum NominalError {
    /// The generic solver the nominal model steps with rejected the spec.
    #[error("the nominal model cannot be built: {0}")]
    Solver(#[from] generic::GenericError),
}

/// Training pairs, row-major: `inputs` is `len * layout.inputs()`, `targets`
/// `len * layout.outputs.len()`; `groups[i]` is the source recording of pair `i`.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The window and outputs the pairs are for.
    pub layout: ResidualLayout,
    /// MLP inputs `h_{k-1}`.
    pub inputs: Vec<f64>,
    /// Targets `eps_{k-1}`, m/s^2 and rad/s^2.
    pub targets: Vec<f64>,
    /// Source index of each pair.
    pub groups: Vec<usize>,
    /// Source names (file names), by index.
    pub sources: Vec<String>,
}

/// What an observer made of a recording, one entry per sample (see
/// `closed_loop::observer::observe`): what [`Dataset::add_observed`] builds the
/// pairs from instead of the recording alone.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Observation {
    /// The state estimate after sample `k`'s measurement, `[x, y, psi, u, v,
    /// r]`: the window's states instead of the recorded ones.
    pub states: Option<Vec<[f64; 6]>>,
    /// The body-frame acceleration `[surge, sway, yaw]` (m/s^2, rad/s^2) the
    /// observer expects over the period from sample `k` to `k + 1`, as of
    /// sample `k`: taken off the target of that period.
    pub disturbance: Option<Vec<[f64; 3]>>,
}

/// A recording that cannot be used for training.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// Its sampling period differs from the model's.
    #[error("{file}: sampled every {found} s, but the model's dt is {expected} s")]
    Period {
        /// The recording.
        file: String,
        /// Its dt.
        found: f64,
        /// The model's dt.
        expected: f64,
    },
    /// Too short for one full window.
    #[error("{file}: {samples} samples give no training pair; a window needs {needed} (history + 2)")]
    TooShort {
        /// The recording.
        file: String,
        /// Its samples.
        samples: usize,
        /// Needed.
        needed: usize,
    },
    /// An observation does not have one entry per sample.
    #[error("{file}: the observer's {what} hold {len} entries for {samples} samples")]
    Observation {
        /// The recording.
        file: String,
        /// Which part.
        what: &'static str,
        /// Its entries.
        len: usize,
        /// The recording's samples.
        samples: usize,
    },
    /// The model's thruster count differs from the recording's commands.
    #[error("{file}: the recording carries {recording} thruster commands (f1..f{recording}) but the model has {model} thrusters")]
    Thrusters {
        /// The recording.
        file: String,
        /// The model's thrusters.
        model: usize,
        /// The recording's command columns.
        recording: usize,
    },
}

impl Dataset {
    /// An empty dataset for `layout`.
    pub fn new(layout: ResidualLayout) -> Self {
        Self { layout, inputs: vec![], targets: vec![], groups: vec![], sources: vec![] }
    }

    /// Pairs held.
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    /// Whether there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// Adds every pair of a recording; returns how many.
    pub fn add_recording(
        &mut self,
        rec: &Recording,
        name: &str,
        nominal: &mut NominalModel,
    ) -> Result<usize, DatasetError> {
        self.add_observed(rec, name, nominal, &Observation::default())
    }

    /// [`Self::add_recording`] with an observer's pass over the recording
    /// ([`Observation`]): the window's states from its estimate, and its
    /// disturbance acceleration taken off each target. With an empty
    /// observation the pairs are [`Self::add_recording`]'s, bit for bit.
    pub fn add_observed(
        &mut self,
        rec: &Recording,
        name: &str,
        nominal: &mut NominalModel,
        observed: &Observation,
    ) -> Result<usize, DatasetError> {
        let l = &self.layout;
        if nominal.nu() != rec.nu() {
            return Err(DatasetError::Thrusters { file: name.to_string(), model: nominal.nu(), recording: rec.nu() });
        }
        if (rec.dt - l.dt).abs() > 1e-6 * l.dt {
            return Err(DatasetError::Period { file: name.to_string(), found: rec.dt, expected: l.dt });
        }
        let t = l.history;
        let s = &rec.samples;
        if s.len() < t + 2 {
            return Err(DatasetError::TooShort { file: name.to_string(), samples: s.len(), needed: t + 2 });
        }
        for (what, len) in [
            ("states", observed.states.as_ref().map(Vec::len)),
            ("disturbance", observed.disturbance.as_ref().map(Vec::len)),
        ] {
            if let Some(len) = len.filter(|&n| n != s.len()) {
                return Err(DatasetError::Observation { file: name.to_string(), what, len, samples: s.len() });
            }
        }
        let window = runtime::HistoryWindow::new(&l.features, 0).expect("layout features are states or inputs");
        let nf = l.features.len();
        let feats: Vec<f64> = s
            .iter()
            .enumerate()
            .flat_map(|(k, smp)| {
                let mut row = vec![0.0; nf];
                let q = observed.states.as_ref().map_or(&smp.q, |e| &e[k]);
                window.features_of(q, &smp.f, &mut row);
                row
            })
            .collect();
        let rows: Vec<usize> = l
            .outputs
            .iter()
            .map(|o| 3 + ["surge", "sway", "yaw"].iter().position(|a| a == o).expect("validated axis name"))
            .collect();
        let group = self.sources.len();
        self.sources.push(name.to_string());
        let mut added = 0;
        let mut acting = ActingThrust::new(nominal.lag(), l.dt);
        for smp in &s[..t] {
            acting.period(&smp.f);
        }
        for k in (t + 1)..s.len() {
            let pred = nominal.predict(&s[k - 1].q, acting.period(&s[k - 1].f));
            for &row in &rows {
                let eps = (s[k].q[row] - pred[row]) / l.dt;
                self.targets.push(match &observed.disturbance {
                    Some(d) => eps - d[k - 1][row - 3],
                    None => eps,
                });
            }
            for j in 0..=t {
                let idx = k - 1 - j;
                self.inputs.extend_from_slice(&feats[idx * nf..(idx + 1) * nf]);
            }
            self.groups.push(group);
            added += 1;
        }
        Ok(added)
    }

    /// The pairs of the given groups, as a new dataset (sources kept).
    pub fn subset(&self, keep: impl Fn(usize) -> bool) -> Dataset {
        let (ni, no) = (self.layout.inputs(), self.layout.outputs.len());
        let mut out = Dataset::new(self.layout.clone());
        out.sources = self.sources.clone();
        for i in 0..self.len() {
            if keep(self.groups[i]) {
                out.inputs.extend_from_slice(&self.inputs[i * ni..(i + 1) * ni]);
                out.targets.extend_from_slice(&self.targets[i * no..(i + 1) * no]);
                out.groups.push(self.groups[i]);
            }
        }
        out
    }
}
