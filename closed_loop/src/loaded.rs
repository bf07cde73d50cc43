//! A generated solver built on the fly for any spec ([`solver_cache`]) and
//! loaded as a shared library: the same step as [`crate::Generated`], at the
//! same speed, for specs not compiled into the program.

use crate::{Controller, Error, Label, Learning, Missing, PredictionModel, Status};
use solver_cache::{Library, LoadedSolver};

/// A loaded generated solver in the closed loop.
pub struct Loaded {
    solver: LoadedSolver,
    spec: codegen::Spec,
    label: Label,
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
    /// A solver of `library`, which was built for `spec`, with the QP solver
    /// `qp`; `label` is what [`Controller::name`] reports.
    pub fn new(library: &Library, spec: &codegen::Spec, qp: solver_cache::Qp, label: String) -> Result<Self, Error> {
        let solver = library.solver(qp)?;
        let s = solver.sizes();
        if (s.nx, s.nu, s.n) != (codegen::model::NX, spec.nu(), spec.horizon) {
            return Err(Error::Mismatch(format!("{}: sizes {s:?} are not the spec's", library.path().display())));
        }
        Ok(Self {
            guess: (vec![0.0; (s.n + 1) * s.nx], vec![0.0; s.n * s.nu]),
            window: vec![0.0; s.history_len],
            solver,
            spec: spec.clone(),
            label: Label::new(label),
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
        self.label.to_string()
    }
    fn initialize(&mut self, q0: &[f64]) -> Result<(), Error> {
        Ok(self.solver.initialize(q0)?)
    }
    fn step(&mut self, x_ref: &[f64], u_ref: &[f64], x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        if let Some(link) = &mut self.link {
            // As runtime::Mpc takes them: the newest set, refused sets counted.
            let solver = &mut self.solver;
            let _ = link.weights.apply_with(|flat| solver.set_weights(flat));
        }
        let status = self.solver.step(x_ref, u_ref, x_hat, f)?;
        self.failed = status != 0;
        self.split = Some(self.solver.last_times());
        self.solver.guess_into(&mut self.guess.0, &mut self.guess.1)?;
        Ok(self.solver.history_into(&mut self.window)?)
    }
    fn applied(&mut self, x_hat: &[f64], f: &[f64]) {
        let _ = self.solver.applied(x_hat, f);
        if let Some(link) = &mut self.link {
            link.samples.send(self.applied, x_hat, f);
        }
        self.applied += 1;
    }
    fn status(&self) -> Status {
        Status {
            fallbacks: self.solver.counters().1,
            last_failed: self.failed,
            last_split: self.split,
            link: self.link.as_ref().map(|l| l.counters()),
        }
    }
    fn model(&mut self) -> Option<&mut dyn PredictionModel> {
        Some(self)
    }
    fn model_ref(&self) -> Option<&dyn PredictionModel> {
        Some(self)
    }
    fn learning(&mut self) -> Option<&mut dyn Learning> {
        Some(self)
    }
    fn last_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        Some(self.guess.clone())
    }
}

impl PredictionModel for Loaded {
    fn step(&mut self, q: &[f64], u: &[f64], q_next: &mut [f64]) -> Result<(), Error> {
        Ok(self.solver.model_step(q, u, q_next)?)
    }
    fn step_jac(
        &mut self,
        q: &[f64],
        u: &[f64],
        q_next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<(), Error> {
        Ok(self.solver.model_step_jac(q, u, q_next, a, b)?)
    }
    fn parameter(&self, name: &str) -> Option<f64> {
        let i = self.spec.parameters.iter().position(|p| p.name == name)?;
        self.solver.parameters().get(i).copied()
    }
    fn set_weights(&mut self, weights: &runtime::WeightsFile, name: &str) -> Result<(), Error> {
        let layout = learn::layout_of(&self.spec)
            .ok_or_else(|| Error::unsupported(self.label.to_string(), Missing::Residual))?;
        weights.check(&layout, name)?;
        self.solver.set_weights(&weights.flat())?;
        self.label.weights = Some(name.to_string());
        Ok(())
    }
    fn history(&self) -> Option<&[f64]> {
        (!self.window.is_empty()).then_some(self.window.as_slice())
    }
    fn set_history(&mut self, history: &[f64]) -> Result<(), Error> {
        Ok(self.solver.set_history(history)?)
    }
    fn set_stage_offsets(&mut self, offsets: &[f64]) -> Result<(), Error> {
        Ok(self.solver.set_stage_offsets(offsets)?)
    }
}

impl Learning for Loaded {
    fn attach_learner(&mut self, link: runtime::LearnerLink) -> Result<(), Error> {
        if self.solver.sizes().weights_len == 0 {
            return Err(Error::unsupported(self.label.to_string(), Missing::Residual));
        }
        self.link = Some(link);
        Ok(())
    }
    fn finish_learning(&mut self) -> Option<crate::online::OnlineReport> {
        None
    }
}
