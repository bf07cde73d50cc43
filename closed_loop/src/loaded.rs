//! A generated solver built on the fly for any spec ([`solver_cache`]) and
//! loaded as a shared library: the same step as [`crate::Generated`], at the
//! same speed, for specs not compiled into the program.

use crate::Controller;
use solver_cache::{Library, LoadedSolver};

/// A loaded generated solver in the closed loop.
pub struct Loaded {
    solver: LoadedSolver,
    spec: codegen::Spec,
    label: String,
    /// The guess of the last step's QP, and the window of the last step, kept
    /// here so that the trait can lend them out; sized once.
    guess: (Vec<f64>, Vec<f64>),
    window: Vec<f64>,
    failed: bool,
    split: Option<(std::time::Duration, std::time::Duration)>,
    link: Option<runtime::LearnerLink>,
    /// Commands applied (the sample numbers the learner checks for gaps).
    applied: u64,
}

impl Loaded {
    /// A solver of `library`, which was built for `spec` (`qp`: 0 the spec's
    /// QP, 1 active set, 2 Clarabel); `label` is what [`Controller::name`] reports.
    pub fn new(library: &Library, spec: &codegen::Spec, qp: i32, label: String) -> Result<Self, String> {
        let solver = library.solver(qp).map_err(|e| e.to_string())?;
        let s = solver.sizes();
        if (s.nx, s.nu, s.n) != (6, spec.nu(), spec.horizon) {
            return Err(format!("{}: sizes {s:?} are not the spec's", library.path().display()));
        }
        Ok(Self {
            guess: (vec![0.0; (s.n + 1) * s.nx], vec![0.0; s.n * s.nu]),
            window: vec![0.0; s.history_len],
            solver,
            spec: spec.clone(),
            label,
            failed: false,
            split: None,
            link: None,
            applied: 0,
        })
    }

    /// The solver, e.g. for its parameters or plan.
    pub fn solver(&mut self) -> &mut LoadedSolver {
        &mut self.solver
    }
}

impl Controller for Loaded {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn initialize(&mut self, q0: &[f64; 6]) -> Result<(), String> {
        self.solver.initialize(q0)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64; 6], f: &mut [f64]) -> Result<(), String> {
        if let Some(link) = &mut self.link {
            // As runtime::Mpc takes them: the newest set, refused sets counted.
            let solver = &mut self.solver;
            let _ = link.weights.apply_with(|flat| solver.set_weights(flat));
        }
        let status = self.solver.step(x_ref, u_ref, x_hat, f)?;
        self.failed = status != 0;
        self.split = Some(self.solver.last_times());
        self.solver.guess_into(&mut self.guess.0, &mut self.guess.1)?;
        self.solver.history_into(&mut self.window)
    }
    fn fallbacks(&self) -> u64 {
        self.solver.counters().1
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        Some(self.guess.clone())
    }
    fn last_failed(&self) -> bool {
        self.failed
    }
    fn applied(&mut self, x_hat: &[f64; 6], f: &[f64]) {
        let _ = self.solver.applied(x_hat, f);
        if let Some(link) = &mut self.link {
            link.samples.send(self.applied, x_hat, f);
        }
        self.applied += 1;
    }
    fn history(&self) -> Option<&[f64]> {
        (!self.window.is_empty()).then_some(self.window.as_slice())
    }
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), String> {
        let layout = learn::layout_of(&self.spec)
            .ok_or_else(|| format!("{name}: {} has no residual network to load weights into", self.label))?;
        weights.check(&layout, name).map_err(|e| e.to_string())?;
        self.solver.set_weights(&weights.flat()).map_err(|e| format!("{name}: {e}"))?;
        self.label = crate::relabel(&self.label, name);
        Ok(())
    }
    fn attach_learner(&mut self, link: runtime::LearnerLink) -> Result<(), String> {
        if self.solver.sizes().weights_len == 0 {
            return Err(format!("{} has no residual network to learn", self.label));
        }
        self.link = Some(link);
        Ok(())
    }
    fn link_counters(&self) -> Option<runtime::LinkCounters> {
        self.link.as_ref().map(|l| l.counters())
    }
    fn last_split(&self) -> Option<(std::time::Duration, std::time::Duration)> {
        self.split
    }
    fn model_step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> bool {
        self.solver.model_step(q, u, q_next).is_ok()
    }
    fn model_step_jac(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64], a: &mut [f64], b: &mut [f64]) -> bool {
        self.solver.model_step_jac(q, u, q_next, a, b).is_ok()
    }
    fn parameter(&self, name: &str) -> Option<f64> {
        let i = self.spec.parameters.iter().position(|p| p.name == name)?;
        self.solver.parameters().get(i).copied()
    }
    fn set_model_history(&mut self, history: &[f64]) -> Result<(), String> {
        self.solver.set_history(history)
    }
}
