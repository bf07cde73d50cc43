//! The interface between the real-time iteration and a generated model.
//!
//! A generated crate is `no_std` with fixed-size arrays and knows nothing of
//! this crate; [`generated_model!`](crate::generated_model) wraps it in a type
//! that owns the horizon's storage and implements [`Model`] by calling the
//! crate's kernels (`ocp::linearize`, `ocp::condense`, `ocp::riccati_factor`, ...).
//! The driver sees slices whose lengths follow from the associated constants.

/// A horizon model: storage for one optimal-control problem of the generated
/// crate and the kernels that linearise, condense and solve it.
///
/// Slices are row-major and flattened: the state guess is `(N + 1) * NX` long,
/// the input guess `N * NU`, the condensed Hessian `NV * NV` with `NV = N * NU`.
/// Methods that take caller slices check their lengths and return
/// [`InputError::Length`](crate::InputError) instead of panicking (nothing is written then).
pub trait Model {
    /// Number of states.
    const NX: usize;
    /// Number of inputs per stage.
    const NU: usize;
    /// Horizon length.
    const N: usize;
    /// Number of runtime parameters.
    const NP: usize;
    /// QP variables, `N * NU`.
    const NV: usize;
    /// Soft state-bound rows of the condensed QP.
    const NSB: usize;
    /// Control period, s.
    const DT: f64;
    /// Length of the flat residual weight vector (0 without a residual).
    const WEIGHTS_LEN: usize;
    /// Length of the flattened residual history (0 without a residual).
    const HISTORY_LEN: usize;
    /// The states that are angles (a generated crate's `ANGLE_STATES`): the real-time
    /// iteration wraps their measured-minus-planned differences to (-pi, pi]. The
    /// default is the heading `psi` of `q = [x, y, psi, u, v, r]`, for models
    /// written by hand; [`generated_model!`](crate::generated_model) forwards the
    /// generated constant.
    const ANGLE_STATES: &'static [usize] = &[2];

    /// Input lower bounds (length `NU`).
    fn input_lower() -> &'static [f64];
    /// Input upper bounds (length `NU`).
    fn input_upper() -> &'static [f64];
    /// Names of the runtime parameters, in the order of [`Model::params`].
    fn param_names() -> &'static [&'static str];
    /// Weight of the soft state-bound slack penalty.
    fn state_penalty() -> f64;
    /// The QP solver the spec selects (`solver.qp`).
    fn default_qp() -> crate::QpBackend;

    /// Allocates the storage of one problem, all zero.
    fn new() -> Self;

    /// The state guess `x_0 .. x_N` around which the next QP is built.
    fn guess_x(&self) -> &[f64];
    /// Mutable state guess.
    fn guess_x_mut(&mut self) -> &mut [f64];
    /// The input guess `u_0 .. u_{N-1}`.
    fn guess_u(&self) -> &[f64];
    /// Mutable input guess.
    fn guess_u_mut(&mut self) -> &mut [f64];
    /// The references `(x_ref, u_ref)`, `(N + 1) * NX` and `N * NU` long.
    fn reference(&self) -> (&[f64], &[f64]);
    /// Mutable references.
    fn reference_mut(&mut self) -> (&mut [f64], &mut [f64]);
    /// The input applied before the horizon, `u_{-1}` of the input-rate cost
    /// (`NU`; the generated `ocp::Linearization::u_prev`). [`crate::Rti`] keeps it
    /// at the last command it emitted.
    fn previous_input(&self) -> &[f64];
    /// Mutable previous input.
    fn previous_input_mut(&mut self) -> &mut [f64];
    /// The runtime parameters.
    fn params(&self) -> &[f64];
    /// Mutable runtime parameters.
    fn params_mut(&mut self) -> &mut [f64];
    /// The flattened residual history window (empty without a residual).
    fn history_mut(&mut self) -> &mut [f64];
    /// Loads residual weights from the generated crate's flat layout. Fails on a
    /// wrong length, or when the model has no residual.
    fn set_weights(&mut self, flat: &[f64]) -> Result<(), WeightsLenError>;
    /// Writes the residual weights in use, in the same flat layout, into `out`
    /// (which tells what the model really runs with, e.g. after a hot swap).
    fn weights(&self, out: &mut [f64]) -> Result<(), WeightsLenError>;
    /// Rolls the residual's window along the plan inside the horizon (`true`) or
    /// holds the measured window at every stage (`false`, the default). Returns
    /// whether the model has a residual whose window this sets.
    fn set_rolling_window(&mut self, rolling: bool) -> bool;
    /// The residual network's window, period, sizes and outputs (`None` without
    /// a residual): what a weights file must have been trained for.
    fn residual_layout() -> Option<crate::weights::ResidualLayout> {
        None
    }
    /// Where the residual's structure (`[residual] newest`) puts zeros in the
    /// flat weights (`None` without a residual): what [`crate::Rti::set_weights`]
    /// checks, without allocating, before it takes a set.
    fn residual_structure() -> Option<ResidualStructure> {
        None
    }

    /// Linearises the horizon around the guess: sensitivities and defects.
    fn linearize(&mut self);
    /// The defects `d_k = Phi(x_k, u_k) - x_{k+1}` of the last linearisation,
    /// `N * NX` numbers: [`crate::Rti::set_stage_offsets`] adds a known
    /// disturbance's effect to them between linearising and condensing.
    fn defects_mut(&mut self) -> &mut [f64];
    /// Shifts the guess one period ahead.
    fn shift(&mut self);
    /// Condenses the linearised horizon into the dense QP ([`Model::qp`]).
    fn condense(&mut self);
    /// The last condensed QP.
    fn qp(&self) -> CondensedQp<'_>;

    /// The linearised horizon in its multiple-shooting form (the last
    /// [`Model::linearize`], with any stage offsets in the defects): what the
    /// sparse QP is built from, without condensing.
    fn horizon(&self) -> Horizon<'_>;
    /// The Gauss-Newton cost gradients at the guess: `grad_x` (`(N + 1) * NX`,
    /// `2 W_Q r_k` for stages `0..N`, `2 W_NQ r_N` at `N`, the heading
    /// difference wrapped) and `grad_u` (`N * NU`, `2 W_R (u_k - u_ref_k)` plus the
    /// input-rate cost's gradient, see [`CostHessian::input_rate`]).
    fn cost_gradients(&self, grad_x: &mut [f64], grad_u: &mut [f64]) -> Result<(), crate::InputError>;
    /// The constant diagonal Gauss-Newton Hessian blocks `2 W_Q`, `2 W_R`, `2 W_NQ`
    /// and the input rate's `2 W_D`.
    fn cost_hessian() -> CostHessian;
    /// The soft state bounds (`[bounds.state]`): the bounded components and
    /// every component's bounds (`NX` each, infinite where unbounded).
    fn soft_state_bounds() -> SoftStateBounds;

    /// The active set used by [`Model::riccati_factor`]: `NV` entries, -1 at the
    /// lower bound, +1 at the upper, 0 free.
    fn active_mut(&mut self) -> &mut [i8];
    /// The active set.
    fn active(&self) -> &[i8];
    /// Backward Riccati pass for the current active set. `Err(stage)` when a
    /// stage's reduced Hessian is not positive definite.
    fn riccati_factor(&mut self) -> Result<(), usize>;
    /// Forward pass from `dx0`: writes the corrections `du` and keeps the
    /// predicted state corrections for [`Model::gradient`].
    fn riccati_forward(&mut self, dx0: &[f64], du: &mut [f64]) -> Result<(), crate::InputError>;
    /// Linear prediction of given corrections, kept for [`Model::gradient`] and
    /// [`Model::predicted_states`].
    fn rollout(&mut self, dx0: &[f64], du: &[f64]) -> Result<(), crate::InputError>;
    /// Gradient `H du + g + G dx0` of the QP at `du`, with the prediction of the
    /// last [`Model::riccati_forward`] or [`Model::rollout`].
    fn gradient(&self, du: &[f64], grad: &mut [f64]) -> Result<(), crate::InputError>;
    /// The states of the last prediction: guess plus corrections.
    fn predicted_states(&self, x: &mut [f64]) -> Result<(), crate::InputError>;

    /// Eq. 11 for a trajectory, against the stored references, plus the input-rate
    /// cost from [`Model::previous_input`].
    fn cost(&self, x: &[f64], u: &[f64]) -> Result<f64, crate::InputError>;
    /// One RK4 step of the model with the stored parameters (and residual).
    fn rk4_step(&self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> Result<(), crate::InputError>;
    /// One RK4 step with its sensitivities `a` (`NX * NX`) and `b` (`NX * NU`).
    fn rk4_step_jac(
        &self,
        q: &[f64],
        u: &[f64],
        q_next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<(), crate::InputError>;
}

/// A view of a condensed QP:
/// `min 1/2 du' H du + (g + G dx0)' du` s.t. `lower <= du <= upper` and, for each
/// soft state-bound row `i`, `state_lower[i] <= state_offset[i] + R_i du + R0_i dx0 <= state_upper[i]`.
#[derive(Clone, Copy, Debug)]
pub struct CondensedQp<'a> {
    /// `H`, `NV * NV`, row-major, symmetric.
    pub h: &'a [f64],
    /// `g`, `NV`.
    pub g: &'a [f64],
    /// `G`, `NV * NX`, row-major.
    pub g_x0: &'a [f64],
    /// Lower bounds of `du`.
    pub lower: &'a [f64],
    /// Upper bounds of `du`.
    pub upper: &'a [f64],
    /// Soft state-bound rows `R`, `NSB * NV`.
    pub state_rows: &'a [f64],
    /// Their `dx0` dependence `R0`, `NSB * NX`.
    pub state_rows_x0: &'a [f64],
    /// Their values at `du = 0, dx0 = 0`.
    pub state_offset: &'a [f64],
    /// Row lower bounds (may be -inf).
    pub state_lower: &'a [f64],
    /// Row upper bounds (may be +inf).
    pub state_upper: &'a [f64],
    /// The Gauss-Newton cost at `du = 0, dx0 = 0`.
    pub cost0: f64,
}

/// The linearised horizon as the generated `ocp::Linearization` holds it,
/// row-major and flattened: `x_{k+1} + dx_{k+1} = x_{k+1} + A_k dx_k + B_k du_k + d_k`.
#[derive(Clone, Copy, Debug)]
pub struct Horizon<'a> {
    /// The state guess `x_0 .. x_N`, `(N + 1) * NX`.
    pub x: &'a [f64],
    /// The input guess `u_0 .. u_{N-1}`, `N * NU`.
    pub u: &'a [f64],
    /// `A_k = d Phi / d x` at `(x_k, u_k)`, `N * NX * NX`.
    pub a: &'a [f64],
    /// `B_k = d Phi / d u` at `(x_k, u_k)`, `N * NX * NU`.
    pub b: &'a [f64],
    /// The defects `d_k = Phi(x_k, u_k) - x_{k+1}`, `N * NX`.
    pub defect: &'a [f64],
    /// The input applied before stage 0, `u_{-1}` of the input-rate cost, `NU`.
    pub u_prev: &'a [f64],
}

/// The diagonal Gauss-Newton Hessian blocks of eq. 11 (the generated
/// `ocp::HESSIAN_STATE`, `HESSIAN_INPUT`, `HESSIAN_TERMINAL`).
#[derive(Clone, Copy, Debug)]
pub struct CostHessian {
    /// `2 W_Q`, `NX`.
    pub state: &'static [f64],
    /// `2 W_R`, `NU`.
    pub input: &'static [f64],
    /// `2 W_NQ`, `NX`.
    pub terminal: &'static [f64],
    /// `2 W_D`, `NU`: the input-rate cost `sum_k ||u_k - u_{k-1}||^2_{W_D}`
    /// (`u_{-1}` the previous input) adds `2 W_D` to the diagonal blocks of
    /// `du_k` and `du_{k-1}` and `-2 W_D` between them. Zero without `[cost] input_rate`.
    pub input_rate: &'static [f64],
}

impl CostHessian {
    /// Whether any input-rate weight is above zero.
    pub fn has_input_rate(&self) -> bool {
        self.input_rate.iter().any(|&w| w != 0.0)
    }
}

/// The soft state bounds of a spec (`[bounds.state]`), on stages `1..=N`.
#[derive(Clone, Copy, Debug)]
pub struct SoftStateBounds {
    /// The bounded components (the generated `ocp::STATE_BOUND_INDEX`), `NSB / N` of them.
    pub index: &'static [usize],
    /// Lower bound of every component, `NX` (may be -inf).
    pub lower: &'static [f64],
    /// Upper bound of every component, `NX` (may be +inf).
    pub upper: &'static [f64],
}

/// For the runtime's own calls, whose buffers are sized from the model's
/// constants: a length error there is a bug in this crate, not caller input.
pub(crate) trait ExpectSized {
    fn expect_sized(self);
}

impl ExpectSized for Result<(), crate::InputError> {
    #[inline]
    fn expect_sized(self) {
        debug_assert!(self.is_ok(), "runtime buffer of the wrong size: {self:?}");
    }
}

/// `s` as an array of `L` numbers, or the length error naming `what`.
#[doc(hidden)]
pub fn fixed<'a, const L: usize>(what: &'static str, s: &'a [f64]) -> Result<&'a [f64; L], crate::InputError> {
    s.try_into().map_err(|_| crate::InputError::Length { what, expected: L, found: s.len() })
}

/// [`fixed`] for an output slice.
#[doc(hidden)]
pub fn fixed_mut<'a, const L: usize>(
    what: &'static str,
    s: &'a mut [f64],
) -> Result<&'a mut [f64; L], crate::InputError> {
    let found = s.len();
    s.try_into().map_err(|_| crate::InputError::Length { what, expected: L, found })
}

/// The first layer of a residual's flat weights, as far as its structure goes.
///
/// The flat layout starts with the first layer's weights, row-major
/// `[hidden_0][inputs]`, and the newest sample's features are its first
/// `features.len()` columns. The columns of the features `residual.newest` does
/// not name are masked: a set that fits the structure has them zero, and the
/// generated code does not read them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ResidualStructure {
    /// Network inputs, the first layer's row length.
    pub inputs: usize,
    /// The first hidden layer's width, its number of rows.
    pub rows: usize,
    /// Per-sample feature names, in input order.
    pub features: &'static [&'static str],
    /// The positions in `features` of the newest sample's features the network sees.
    pub newest_columns: &'static [usize],
}

impl ResidualStructure {
    /// The first masked column of `flat` that is not zero, as its feature name
    /// and largest magnitude (`None` when the set fits). `flat` must hold at
    /// least the first layer.
    pub fn first_violation(&self, flat: &[f64]) -> Option<(&'static str, f64)> {
        let w0 = flat.get(..self.inputs * self.rows)?;
        self.features.iter().enumerate().filter(|(j, _)| !self.newest_columns.contains(j)).find_map(|(j, &name)| {
            let magnitude = w0.chunks_exact(self.inputs).map(|row| row[j].abs()).fold(0.0, f64::max);
            (magnitude != 0.0).then_some((name, magnitude))
        })
    }
}

/// A residual weight vector of the wrong length (or for a model without residual).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("expected {expected} residual weights, found {found}")]
pub struct WeightsLenError {
    /// The model's weight count.
    pub expected: usize,
    /// What was given.
    pub found: usize,
}

/// Implements [`Model`] for a generated crate.
///
/// `generated_model!(pub AsvModel = asv, residual);` for a crate with a
/// `[residual]`, `generated_model!(pub NominalModel = asv_nominal);` without.
/// The crate must be a dependency of the invoking crate.
#[macro_export]
macro_rules! generated_model {
    ($(#[$meta:meta])* $vis:vis $name:ident = $krate:ident) => {
        $crate::generated_model!(@define $(#[$meta])* $vis $name = $krate, [], []);
        impl $name {
            fn residual_history(&mut self) -> &mut [f64] {
                &mut []
            }
            fn load_residual_weights(&mut self, flat: &[f64]) -> Result<(), $crate::WeightsLenError> {
                Err($crate::WeightsLenError { expected: 0, found: flat.len() })
            }
            fn residual_weights(&self, out: &mut [f64]) -> Result<(), $crate::WeightsLenError> {
                Err($crate::WeightsLenError { expected: 0, found: out.len() })
            }
            fn rolling_window(&mut self, _rolling: bool) -> bool {
                false
            }
            fn linearize_horizon(&mut self) {
                $krate::ocp::linearize(&mut self.lin, &self.p);
            }
        }
        $crate::generated_model!(@impl $name = $krate, 0, 0, (), (),);
    };
    ($(#[$meta:meta])* $vis:vis $name:ident = $krate:ident, residual) => {
        $crate::generated_model!(@define $(#[$meta])* $vis $name = $krate,
            [weights: Box<$krate::ResidualWeights>, history: Box<$krate::History>, rolling: bool],
            [weights: Box::new($krate::ResidualWeights::ZERO), history: Box::new([[0.0; $krate::RESIDUAL_FEATURES]; $krate::RESIDUAL_HISTORY]), rolling: false]);
        impl $name {
            fn residual_history(&mut self) -> &mut [f64] {
                self.history.as_flattened_mut()
            }
            fn load_residual_weights(&mut self, flat: &[f64]) -> Result<(), $crate::WeightsLenError> {
                self.weights
                    .copy_from_flat(flat)
                    .map_err(|e| $crate::WeightsLenError { expected: e.expected, found: e.found })
            }
            fn residual_weights(&self, out: &mut [f64]) -> Result<(), $crate::WeightsLenError> {
                self.weights
                    .write_flat(out)
                    .map_err(|e| $crate::WeightsLenError { expected: e.expected, found: e.found })
            }
            fn rolling_window(&mut self, rolling: bool) -> bool {
                self.rolling = rolling;
                true
            }
            fn linearize_horizon(&mut self) {
                if self.rolling {
                    $krate::ocp::linearize_rolling(&mut self.lin, &self.p, &self.weights, &self.history);
                } else {
                    $krate::ocp::linearize(&mut self.lin, &self.p, &self.weights, &self.history);
                }
            }
        }
        $crate::generated_model!(@impl $name = $krate, $krate::RESIDUAL_WEIGHTS,
            $krate::RESIDUAL_FEATURES * $krate::RESIDUAL_HISTORY, (weights), (history),
            fn residual_layout() -> Option<$crate::weights::ResidualLayout> {
                Some($crate::weights::ResidualLayout {
                    features: $krate::RESIDUAL_FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
                    history: $krate::RESIDUAL_HISTORY,
                    dt: $krate::DT,
                    hidden: $krate::RESIDUAL_HIDDEN.to_vec(),
                    outputs: $krate::RESIDUAL_OUTPUT_NAMES.iter().map(|s| s.to_string()).collect(),
                    newest: $krate::RESIDUAL_NEWEST_NAMES.iter().map(|s| s.to_string()).collect(),
                })
            }
            fn residual_structure() -> Option<$crate::model::ResidualStructure> {
                Some($crate::model::ResidualStructure {
                    inputs: $krate::RESIDUAL_INPUTS,
                    rows: $krate::RESIDUAL_HIDDEN[0],
                    features: &$krate::RESIDUAL_FEATURE_NAMES,
                    newest_columns: &$krate::RESIDUAL_NEWEST_COLUMNS,
                })
            }
        );
    };
    (@define $(#[$meta:meta])* $vis:vis $name:ident = $krate:ident, [$($field:ident: $ty:ty),*], [$($init:ident: $value:expr),*]) => {
        $(#[$meta])*
        #[doc = concat!("The `", stringify!($krate), "` generated model as a [`", stringify!($crate), "::Model`].")]
        $vis struct $name {
            lin: Box<$krate::ocp::Linearization>,
            qp: Box<$krate::ocp::CondensedQp>,
            ric: Box<$krate::ocp::Riccati>,
            active: Box<$krate::ocp::ActiveSet>,
            x_ref: Box<[[f64; $krate::NX]; $krate::N + 1]>,
            u_ref: Box<[[f64; $krate::NU]; $krate::N]>,
            p: [f64; $krate::NP],
            dx: Box<[[f64; $krate::NX]; $krate::N + 1]>,
            $($field: $ty,)*
        }
        impl $name {
            fn fresh() -> Self {
                Self {
                    lin: Box::new($krate::ocp::Linearization::ZERO),
                    qp: Box::new($krate::ocp::CondensedQp::ZERO),
                    ric: Box::new($krate::ocp::Riccati::ZERO),
                    active: Box::new([[0; $krate::NU]; $krate::N]),
                    x_ref: Box::new([[0.0; $krate::NX]; $krate::N + 1]),
                    u_ref: Box::new([[0.0; $krate::NU]; $krate::N]),
                    p: $krate::PARAM_DEFAULTS,
                    dx: Box::new([[0.0; $krate::NX]; $krate::N + 1]),
                    $($init: $value,)*
                }
            }
        }
    };
    (@impl $name:ident = $krate:ident, $wlen:expr, $hlen:expr, ($($w:ident)?), ($($h:ident)?), $($layout:item)*) => {
        impl $crate::Model for $name {
            $($layout)*
            const NX: usize = $krate::NX;
            const NU: usize = $krate::NU;
            const N: usize = $krate::N;
            const NP: usize = $krate::NP;
            const NV: usize = $krate::ocp::NV;
            const NSB: usize = $krate::ocp::NSB;
            const DT: f64 = $krate::DT;
            const WEIGHTS_LEN: usize = $wlen;
            const HISTORY_LEN: usize = $hlen;
            const ANGLE_STATES: &'static [usize] = &$krate::ANGLE_STATES;

            fn input_lower() -> &'static [f64] {
                &$krate::INPUT_LOWER
            }
            fn input_upper() -> &'static [f64] {
                &$krate::INPUT_UPPER
            }
            fn param_names() -> &'static [&'static str] {
                &$krate::PARAM_NAMES
            }
            fn state_penalty() -> f64 {
                $krate::STATE_PENALTY
            }
            fn default_qp() -> $crate::QpBackend {
                match $krate::QP_SOLVER {
                    $krate::QpSolver::ActiveSet => $crate::QpBackend::ActiveSet,
                    $krate::QpSolver::Clarabel => $crate::QpBackend::Clarabel,
                }
            }
            fn new() -> Self {
                Self::fresh()
            }
            fn guess_x(&self) -> &[f64] {
                self.lin.x.as_flattened()
            }
            fn guess_x_mut(&mut self) -> &mut [f64] {
                self.lin.x.as_flattened_mut()
            }
            fn guess_u(&self) -> &[f64] {
                self.lin.u.as_flattened()
            }
            fn guess_u_mut(&mut self) -> &mut [f64] {
                self.lin.u.as_flattened_mut()
            }
            fn reference(&self) -> (&[f64], &[f64]) {
                (self.x_ref.as_flattened(), self.u_ref.as_flattened())
            }
            fn reference_mut(&mut self) -> (&mut [f64], &mut [f64]) {
                (self.x_ref.as_flattened_mut(), self.u_ref.as_flattened_mut())
            }
            fn previous_input(&self) -> &[f64] {
                &self.lin.u_prev
            }
            fn previous_input_mut(&mut self) -> &mut [f64] {
                &mut self.lin.u_prev
            }
            fn params(&self) -> &[f64] {
                &self.p
            }
            fn params_mut(&mut self) -> &mut [f64] {
                &mut self.p
            }
            fn history_mut(&mut self) -> &mut [f64] {
                self.residual_history()
            }
            fn set_weights(&mut self, flat: &[f64]) -> Result<(), $crate::WeightsLenError> {
                self.load_residual_weights(flat)
            }
            fn weights(&self, out: &mut [f64]) -> Result<(), $crate::WeightsLenError> {
                self.residual_weights(out)
            }
            fn linearize(&mut self) {
                self.linearize_horizon();
            }
            fn defects_mut(&mut self) -> &mut [f64] {
                self.lin.defect.as_flattened_mut()
            }
            fn set_rolling_window(&mut self, rolling: bool) -> bool {
                self.rolling_window(rolling)
            }
            fn shift(&mut self) {
                $krate::ocp::shift(&mut self.lin, &self.p $(, &self.$w)? $(, &self.$h)?);
            }
            fn condense(&mut self) {
                $krate::ocp::condense(&self.lin, &self.x_ref, &self.u_ref, &mut self.qp);
            }
            fn qp(&self) -> $crate::CondensedQp<'_> {
                let qp = &*self.qp;
                $crate::CondensedQp {
                    h: qp.h.as_flattened(),
                    g: &qp.g,
                    g_x0: qp.g_x0.as_flattened(),
                    lower: &qp.lower,
                    upper: &qp.upper,
                    state_rows: qp.state_rows.as_flattened(),
                    state_rows_x0: qp.state_rows_x0.as_flattened(),
                    state_offset: &qp.state_offset,
                    state_lower: &qp.state_lower,
                    state_upper: &qp.state_upper,
                    cost0: qp.cost0,
                }
            }
            fn horizon(&self) -> $crate::model::Horizon<'_> {
                $crate::model::Horizon {
                    x: self.lin.x.as_flattened(),
                    u: self.lin.u.as_flattened(),
                    a: self.lin.a.as_flattened().as_flattened(),
                    b: self.lin.b.as_flattened().as_flattened(),
                    defect: self.lin.defect.as_flattened(),
                    u_prev: &self.lin.u_prev,
                }
            }
            fn cost_gradients(&self, grad_x: &mut [f64], grad_u: &mut [f64]) -> Result<(), $crate::InputError> {
                $crate::model::fixed_mut::<{ ($krate::N + 1) * $krate::NX }>("grad_x", grad_x)?;
                $crate::model::fixed_mut::<{ $krate::N * $krate::NU }>("grad_u", grad_u)?;
                let (gx, gu) = (grad_x.chunks_exact_mut($krate::NX), grad_u.chunks_exact_mut($krate::NU));
                for (k, (gx, gu)) in gx.zip(gu).enumerate() {
                    let (mut q, mut f) = ([0.0; $krate::NX], [0.0; $krate::NU]);
                    $krate::ocp::cost_stage_gn(&self.lin.x[k], &self.lin.u[k], &self.x_ref[k], &self.u_ref[k], &mut q, &mut f);
                    gx.copy_from_slice(&q);
                    gu.copy_from_slice(&f);
                }
                if Self::cost_hessian().has_input_rate() {
                    let gu = $crate::model::fixed_mut::<{ $krate::ocp::NV }>("grad_u", grad_u)?;
                    $krate::ocp::cost_rate_gn(&self.lin.u_prev, &self.lin.u, gu);
                }
                let mut q = [0.0; $krate::NX];
                $krate::ocp::cost_terminal_gn(&self.lin.x[$krate::N], &self.x_ref[$krate::N], &mut q);
                grad_x[$krate::N * $krate::NX..].copy_from_slice(&q);
                Ok(())
            }
            fn cost_hessian() -> $crate::model::CostHessian {
                $crate::model::CostHessian {
                    state: &$krate::ocp::HESSIAN_STATE,
                    input: &$krate::ocp::HESSIAN_INPUT,
                    terminal: &$krate::ocp::HESSIAN_TERMINAL,
                    input_rate: &$krate::ocp::HESSIAN_INPUT_RATE,
                }
            }
            fn soft_state_bounds() -> $crate::model::SoftStateBounds {
                $crate::model::SoftStateBounds {
                    index: &$krate::ocp::STATE_BOUND_INDEX,
                    lower: &$krate::STATE_LOWER,
                    upper: &$krate::STATE_UPPER,
                }
            }
            fn active_mut(&mut self) -> &mut [i8] {
                self.active.as_flattened_mut()
            }
            fn active(&self) -> &[i8] {
                self.active.as_flattened()
            }
            fn riccati_factor(&mut self) -> Result<(), usize> {
                $krate::ocp::riccati_factor(&self.lin, &self.x_ref, &self.u_ref, &self.active, &mut self.ric)
            }
            fn riccati_forward(&mut self, dx0: &[f64], du: &mut [f64]) -> Result<(), $crate::InputError> {
                let dx0 = $crate::model::fixed::<{ $krate::NX }>("dx0", dx0)?;
                let du = $crate::model::fixed_mut::<{ $krate::ocp::NV }>("du", du)?;
                $krate::ocp::riccati_forward(&self.lin, &self.ric, dx0, du, &mut self.dx);
                Ok(())
            }
            fn rollout(&mut self, dx0: &[f64], du: &[f64]) -> Result<(), $crate::InputError> {
                let dx0 = $crate::model::fixed::<{ $krate::NX }>("dx0", dx0)?;
                let du = $crate::model::fixed::<{ $krate::ocp::NV }>("du", du)?;
                let mut x = [[0.0; $krate::NX]; $krate::N + 1];
                $krate::ocp::rollout(&self.lin, dx0, du, &mut x);
                for k in 0..=$krate::N {
                    for i in 0..$krate::NX {
                        self.dx[k][i] = x[k][i] - self.lin.x[k][i];
                    }
                }
                Ok(())
            }
            fn gradient(&self, du: &[f64], grad: &mut [f64]) -> Result<(), $crate::InputError> {
                let du = $crate::model::fixed::<{ $krate::ocp::NV }>("du", du)?;
                let grad = $crate::model::fixed_mut::<{ $krate::ocp::NV }>("grad", grad)?;
                $krate::ocp::qp_gradient(&self.lin, &self.x_ref, &self.u_ref, du, &self.dx, grad);
                Ok(())
            }
            fn predicted_states(&self, x: &mut [f64]) -> Result<(), $crate::InputError> {
                $crate::model::fixed_mut::<{ ($krate::N + 1) * $krate::NX }>("predicted states", x)?;
                for (k, row) in x.chunks_exact_mut($krate::NX).enumerate() {
                    for i in 0..$krate::NX {
                        row[i] = self.lin.x[k][i] + self.dx[k][i];
                    }
                }
                Ok(())
            }
            fn cost(&self, x: &[f64], u: &[f64]) -> Result<f64, $crate::InputError> {
                let x = $crate::model::fixed::<{ ($krate::N + 1) * $krate::NX }>("states", x)?;
                let u = $crate::model::fixed::<{ $krate::N * $krate::NU }>("inputs", u)?;
                let mut total = 0.0;
                for k in 0..$krate::N {
                    let q = $crate::model::fixed::<{ $krate::NX }>("states", &x[k * $krate::NX..(k + 1) * $krate::NX])?;
                    let f = $crate::model::fixed::<{ $krate::NU }>("inputs", &u[k * $krate::NU..(k + 1) * $krate::NU])?;
                    total += $krate::ocp::cost_stage(q, f, &self.x_ref[k], &self.u_ref[k]);
                }
                let qn = $crate::model::fixed::<{ $krate::NX }>("states", &x[$krate::N * $krate::NX..])?;
                let mut inputs = [[0.0; $krate::NU]; $krate::N];
                inputs.as_flattened_mut().copy_from_slice(u);
                let rate = $krate::ocp::cost_rate(&self.lin.u_prev, &inputs);
                Ok(total + $krate::ocp::cost_terminal(qn, &self.x_ref[$krate::N]) + rate)
            }
            fn rk4_step(&self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> Result<(), $crate::InputError> {
                let q = $crate::model::fixed::<{ $krate::NX }>("q", q)?;
                let u = $crate::model::fixed::<{ $krate::NU }>("u", u)?;
                let q_next = $crate::model::fixed_mut::<{ $krate::NX }>("q_next", q_next)?;
                $krate::rk4_step(q, u, &self.p, $(&self.$w,)? $(&self.$h,)? q_next);
                Ok(())
            }
            fn rk4_step_jac(
                &self,
                q: &[f64],
                u: &[f64],
                q_next: &mut [f64],
                a: &mut [f64],
                b: &mut [f64],
            ) -> Result<(), $crate::InputError> {
                let q = $crate::model::fixed::<{ $krate::NX }>("q", q)?;
                let u = $crate::model::fixed::<{ $krate::NU }>("u", u)?;
                let q_next = $crate::model::fixed_mut::<{ $krate::NX }>("q_next", q_next)?;
                $crate::model::fixed_mut::<{ $krate::NX * $krate::NX }>("a", a)?;
                $crate::model::fixed_mut::<{ $krate::NX * $krate::NU }>("b", b)?;
                let mut am = [[0.0; $krate::NX]; $krate::NX];
                let mut bm = [[0.0; $krate::NU]; $krate::NX];
                $krate::rk4_step_jac(q, u, &self.p, $(&self.$w,)? $(&self.$h,)? q_next, &mut am, &mut bm);
                a.copy_from_slice(am.as_flattened());
                b.copy_from_slice(bm.as_flattened());
                Ok(())
            }
        }
    };
}
