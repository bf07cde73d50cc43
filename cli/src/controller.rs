//! The controllers `asv` can run: a generated solver compiled into this binary
//! (chosen by the spec's hash), or the generic solver for any spec.

use runtime::{Model, QpBackend, Rti, Settings};

runtime::generated_model!(pub Paper = asv, residual);
runtime::generated_model!(pub Nominal = asv_nominal);
runtime::generated_model!(pub Coupled = asv_coupled, residual);

/// One controller in a closed loop.
pub trait Controller {
    /// A short description for reports.
    fn name(&self) -> String;
    /// Resets the guess to the state `q0`.
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String>;
    /// One control step: references for the horizon, the measured state; returns the input.
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6]) -> Result<Vec<f64>, String>;
    /// Steps that fell back to the previous plan.
    fn fallbacks(&self) -> u64;
    /// The guess the last step's QP was built around `(states, inputs)`, when known.
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)>;
    /// Whether the last step failed (and fell back).
    fn last_failed(&self) -> bool;
}

/// A generated solver through the real-time iteration.
pub struct Generated<M: Model> {
    rti: Rti<M>,
    label: String,
    guess: (Vec<f64>, Vec<f64>),
    failed: bool,
}

impl<M: Model> Controller for Generated<M> {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        self.rti.initialize(q0).map_err(|e| e.to_string())
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6]) -> Result<Vec<f64>, String> {
        self.rti.set_reference(x_ref, u_ref).map_err(|e| e.to_string())?;
        self.rti.prepare();
        // The shifted guess this step's QP is built around, for instance dumps.
        self.guess.0.clear();
        self.guess.0.extend_from_slice(self.rti.model().guess_x());
        self.guess.1.clear();
        self.guess.1.extend_from_slice(self.rti.model().guess_u());
        self.failed = self.rti.feedback(x_hat).fallback;
        Ok(self.rti.input().to_vec())
    }
    fn fallbacks(&self) -> u64 {
        self.rti.counters().1
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        Some(self.guess.clone())
    }
    fn last_failed(&self) -> bool {
        self.failed
    }
}

/// The generic solver, one real-time iteration per step with the plan shifted.
pub struct GenericController {
    solver: generic::GenericSolver,
    spec: codegen::Spec,
    started: bool,
    fallbacks: u64,
}

impl Controller for GenericController {
    fn name(&self) -> String {
        format!("generic solver ({}, Clarabel)", self.spec.name)
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        let (n, nu) = (self.spec.horizon, self.spec.nu());
        let x: Vec<f64> = (0..=n).flat_map(|_| q0.iter().copied()).collect();
        self.solver.set_guess(&x, &vec![0.0; n * nu]).map_err(|e| e.to_string())?;
        self.started = false;
        Ok(())
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6]) -> Result<Vec<f64>, String> {
        if self.started {
            self.solver.shift();
        }
        self.started = true;
        self.solver.set_reference(x_ref, u_ref).map_err(|e| e.to_string())?;
        let (status, u0) = self.solver.rti(x_hat).map_err(|e| e.to_string())?;
        if status != runtime::QpStatus::Solved {
            self.fallbacks += 1;
        }
        // The plan's first input (the previous one, shifted, on failure), within the bounds.
        Ok(u0.iter().enumerate().map(|(i, f)| f.clamp(self.spec.input_lower[i], self.spec.input_upper[i])).collect())
    }
    fn fallbacks(&self) -> u64 {
        self.fallbacks
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        None
    }
    fn last_failed(&self) -> bool {
        false
    }
}

/// Which solver to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SolverChoice {
    /// The generated solver compiled into `asv` for this spec (by its hash).
    Generated,
    /// The generic solver (any spec, much slower).
    Generic,
}

/// The QP solver of a generated controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum QpChoice {
    /// The spec's `solver.qp`.
    Spec,
    /// The active-set method on the Riccati recursion.
    ActiveSet,
    /// Clarabel on the dense condensed QP.
    Clarabel,
}

fn generated<M: Model + 'static>(qp: QpChoice, name: &str) -> Result<Box<dyn Controller>, String> {
    let mut settings = Settings::for_model::<M>();
    match qp {
        QpChoice::Spec => {}
        QpChoice::ActiveSet => settings.qp = QpBackend::ActiveSet,
        QpChoice::Clarabel => settings.qp = QpBackend::Clarabel,
    }
    let rti = Rti::<M>::new(settings).map_err(|e| e.to_string())?;
    let label = format!("generated {name} ({:?} QP)", settings.qp);
    let guess = (Vec::with_capacity((M::N + 1) * M::NX), Vec::with_capacity(M::NV));
    Ok(Box::new(Generated { rti, label, guess, failed: false }))
}

/// The controller for `spec`: the compiled-in generated solver whose spec hash
/// matches, or the generic solver.
pub fn for_spec(spec: &codegen::Spec, solver: SolverChoice, qp: QpChoice) -> Result<Box<dyn Controller>, String> {
    if solver == SolverChoice::Generic {
        let solver = generic::GenericSolver::new(spec, Default::default()).map_err(|e| e.to_string())?;
        return Ok(Box::new(GenericController { solver, spec: spec.clone(), started: false, fallbacks: 0 }));
    }
    match spec.source_hash {
        h if h == asv::SPEC_HASH => generated::<Paper>(qp, "asv"),
        h if h == asv_nominal::SPEC_HASH => generated::<Nominal>(qp, "asv_nominal"),
        h if h == asv_coupled::SPEC_HASH => generated::<Coupled>(qp, "asv_coupled"),
        _ => Err(format!(
            "no generated solver for this spec is compiled into asv (spec hash {:#018x}); generate it with \
             `cargo run -p codegen -- <spec>`, add it to cli/Cargo.toml and rebuild, or run with --solver generic",
            spec.source_hash
        )),
    }
}
