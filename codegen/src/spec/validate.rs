//! The validator: from the serde structs of [`super::raw`] to a [`Spec`], one
//! method per TOML table, every error kept with the span of its key or value.

// The spec's types and helpers (and the raw structs) live in the parent module.
use super::*;
use indexmap::IndexMap;

/// `[solver]`'s values, before the QP choice.
struct SolverTable {
    name: String,
    horizon: i64,
    dt: f64,
    substeps: i64,
}

/// Checks a raw spec table by table, collecting every error with its span.
pub(super) struct Validator<'s> {
    /// The TOML text, for spans inside string values.
    pub(super) src: &'s str,
    /// Every error found, in the order found.
    pub(super) errors: Vec<Diagnostic>,
}

impl Validator<'_> {
    fn err(&mut self, span: Range<usize>, msg: impl Into<String>) {
        self.errors.push(Diagnostic::new(msg, span));
    }

    fn err_help(&mut self, span: Range<usize>, msg: impl Into<String>, help: impl Into<String>) {
        self.errors.push(Diagnostic::new(msg, span).with_help(help));
    }

    /// A vector of exactly `n` finite numbers; reports and pads with zeros otherwise.
    fn vector(&mut self, v: &Vector, n: usize, what: &str) -> Vec<f64> {
        let values = v.get_ref();
        if values.len() != n {
            self.err(v.span(), format!("{what} needs {n} numbers, found {}", values.len()));
        }
        let mut out = vec![0.0; n];
        for (i, x) in values.iter().take(n).enumerate() {
            if !x.get_ref().is_finite() {
                self.err(x.span(), format!("{what}[{i}] must be a finite number"));
            }
            out[i] = *x.get_ref();
        }
        out
    }

    fn three(&mut self, v: &Vector, what: &str) -> [f64; 3] {
        let x = self.vector(v, 3, what);
        [x[0], x[1], x[2]]
    }

    fn six(&mut self, v: &Vector, what: &str) -> [f64; 6] {
        let x = self.vector(v, 6, what);
        [x[0], x[1], x[2], x[3], x[4], x[5]]
    }

    /// Inputs without weight must each move the vessel in their own way: if
    /// the thrust matrix's columns of the zero-weight inputs are dependent
    /// (e.g. all four at zero with four thrusters on three degrees of freedom),
    /// a combination of them changes neither the states nor the cost, and the
    /// QP's Hessian `2 (Gamma' Q Gamma + R)` is singular at every step.
    fn check_zero_input_weights(&mut self, v: &Vector, weights: &[f64], thrust: &[Vec<f64>]) {
        let zero: Vec<usize> = (0..weights.len()).filter(|&i| weights[i] == 0.0).collect();
        if zero.is_empty() || thrust.iter().any(|row| row.len() != weights.len()) {
            return;
        }
        // Gram-Schmidt on the columns, relative tolerance.
        let mut basis: Vec<Vec<f64>> = Vec::new();
        let mut dependent = false;
        for &i in &zero {
            let mut c: Vec<f64> = thrust.iter().map(|row| row[i]).collect();
            let norm0 = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            for b in &basis {
                let d: f64 = c.iter().zip(b).map(|(x, y)| x * y).sum();
                c.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
            }
            let norm = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(norm > 1e-9 * norm0.max(f64::MIN_POSITIVE)) {
                dependent = true;
                break;
            }
            basis.push(c.iter().map(|x| x / norm).collect());
        }
        if dependent {
            let names: Vec<String> = zero.iter().map(|i| format!("f{}", i + 1)).collect();
            self.err_help(
                v.span(),
                format!(
                    "cost.input: {} {} no weight, and {} of the thrust matrix are dependent: a combination of \
                     them moves nothing and costs nothing, so the QP's Hessian is singular",
                    names.join(", "),
                    if names.len() == 1 { "has" } else { "have" },
                    if names.len() == 1 { "its column" } else { "their columns" },
                ),
                "give every input a positive weight (even 1e-3 makes the Hessian positive definite)",
            );
        }
    }

    fn nonnegative(&mut self, v: &Vector, values: &[f64], what: &str) {
        for (i, x) in v.get_ref().iter().enumerate().take(values.len()) {
            if *x.get_ref() < 0.0 {
                self.err(
                    x.span(),
                    format!("{what}[{i}] = {} is negative; weights and damping must be >= 0", x.get_ref()),
                );
            }
        }
    }

    fn matrix(&mut self, m: &Matrix, rows: usize, cols: Option<usize>, what: &str) -> Vec<Vec<f64>> {
        let r = m.get_ref();
        if r.len() != rows {
            self.err(m.span(), format!("{what} needs {rows} rows, found {}", r.len()));
        }
        let cols = cols.or_else(|| r.first().map(|row| row.get_ref().len())).unwrap_or(0);
        r.iter().take(rows).enumerate().map(|(i, row)| self.vector(row, cols, &format!("{what} row {i}"))).collect()
    }

    /// Points into a string value at a byte offset of its contents, when the
    /// TOML text of the string is the string itself (no escapes).
    fn inner_span(&self, s: &Spanned<String>, offset: usize, len: usize) -> Range<usize> {
        let span = s.span();
        let text = &self.src[span.clone()];
        let quote = if text.starts_with("\"\"\"") || text.starts_with("'''") { 3 } else { 1 };
        let inner = text.get(quote..text.len().saturating_sub(quote)).unwrap_or("");
        if inner == s.get_ref() {
            let start = span.start + quote + offset;
            start..start + len
        } else {
            span
        }
    }

    /// The validated spec, one TOML table at a time (errors in file order within a
    /// table, the tables in the order below).
    pub(super) fn spec(&mut self, raw: RawSpec, file: &str) -> Spec {
        let solver = raw.solver.get_ref();
        let SolverTable { name, horizon, dt, substeps } = self.solver_table(solver);
        let vehicle = raw.vehicle.get_ref();
        let (mass, damping, damping_quadratic) = self.vehicle_table(vehicle, raw.vehicle.span());
        let (thrust_matrix, thruster_layout) = self.thrusters_table(vehicle);
        let nu = thrust_matrix[0].len();
        let parameters = self.parameters_table(&raw.parameters, nu);
        let names = variable_names(nu, parameters.iter().map(|p| p.name.as_str()));
        let forces = self.forces_table(&vehicle.force, &names);
        let (weight_state, weight_input, weight_terminal) = self.cost_table(raw.cost.get_ref(), nu, &thrust_matrix);
        let weight_input_rate = self.input_rate(raw.cost.get_ref(), nu);
        let (input_lower, input_upper, state_bounds) = self.bounds_table(raw.bounds.get_ref(), nu);
        let weight_input = match weight_input {
            Some(w) => w,
            None => self.default_input_weights(&raw.cost, &input_lower, &input_upper),
        };
        let qp = self.qp_choice(solver, &state_bounds);
        let residual = raw.residual.as_ref().map(|r| self.residual(r.get_ref(), dt, nu));

        Spec {
            name,
            horizon: horizon.max(0) as usize,
            dt,
            substeps: substeps.max(1) as usize,
            qp,
            mass,
            damping,
            damping_quadratic,
            thrust_matrix,
            thruster_layout,
            forces,
            parameters,
            weight_state,
            weight_input,
            weight_terminal,
            weight_input_rate,
            input_lower,
            input_upper,
            state_bounds,
            residual,
            source_name: std::path::Path::new(file)
                .file_name()
                .map_or_else(|| file.to_string(), |f| f.to_string_lossy().into_owned()),
            source_hash: fnv1a(self.src.as_bytes()),
            semantic_hash: 0,
        }
        .with_semantic_hash()
    }

    /// `[solver]`: name, horizon, period, integrator and substeps (`qp` is
    /// [`Validator::qp_choice`], which needs the state bounds).
    fn solver_table(&mut self, solver: &RawSolver) -> SolverTable {
        let name = solver.name.get_ref().clone();
        if !is_crate_ident(&name) {
            self.err_help(
                solver.name.span(),
                format!("solver name `{name}` is not usable as a crate name"),
                "use lowercase letters, digits and `_`, starting with a letter, e.g. `asv`",
            );
        }
        let horizon = *solver.horizon.get_ref();
        if horizon < 1 {
            self.err_help(
                solver.horizon.span(),
                format!("horizon must be at least 1, found {horizon}"),
                "the paper uses N = 40",
            );
        } else if horizon > 1000 {
            self.err(solver.horizon.span(), format!("horizon {horizon} is larger than the supported 1000 steps"));
        }
        let dt = *solver.dt.get_ref();
        if !(dt.is_finite() && dt > 0.0) {
            self.err_help(
                solver.dt.span(),
                format!("dt must be a positive number of seconds, found {dt}"),
                "the paper uses dt = 0.1",
            );
        }
        if let Some(i) = &solver.integrator {
            if i.get_ref() != "rk4" {
                self.err_help(
                    i.span(),
                    format!("unknown integrator `{}`", i.get_ref()),
                    "the supported integrator is \"rk4\"",
                );
            }
        }
        let substeps = solver.substeps.as_ref().map_or(1, |s| *s.get_ref());
        if let Some(s) = &solver.substeps {
            if !(1..=100).contains(s.get_ref()) {
                self.err(s.span(), format!("substeps must be between 1 and 100, found {}", s.get_ref()));
            }
        }
        SolverTable { name, horizon, dt, substeps }
    }

    /// `[vehicle]`: the mass matrix and the damping.
    fn vehicle_table(
        &mut self,
        vehicle: &RawVehicle,
        vehicle_span: Range<usize>,
    ) -> ([[f64; 3]; 3], [f64; 3], [f64; 3]) {
        let mut mass = [[0.0; 3]; 3];
        match (&vehicle.mass, &vehicle.mass_matrix) {
            (Some(_), Some(mm)) => self.err_help(
                mm.span(),
                "give either `mass` (the diagonal) or `mass_matrix` (the full matrix), not both",
                "remove one of the two keys",
            ),
            (None, None) => self.err_help(
                vehicle_span.start..vehicle_span.start + 9,
                "[vehicle] needs `mass = [m11, m22, m33]` or `mass_matrix = [[...], [...], [...]]`",
                "the paper's controller model has mass = [18.0, 36.0, 2.25]",
            ),
            (Some(m), None) => {
                let d = self.three(m, "mass");
                for (i, x) in m.get_ref().iter().enumerate().take(3) {
                    let v = *x.get_ref();
                    if v.is_finite() && !(v.is_normal() && v > 0.0) {
                        self.err(x.span(), format!("mass[{i}] must be positive, found {v}"));
                    }
                }
                for i in 0..3 {
                    mass[i][i] = d[i];
                }
            }
            (None, Some(mm)) => {
                let rows = self.matrix(mm, 3, Some(3), "mass_matrix");
                if rows.len() == 3 {
                    for i in 0..3 {
                        mass[i].copy_from_slice(&rows[i]);
                    }
                    let symmetric = (0..3).all(|i| (0..3).all(|j| mass[i][j] == mass[j][i]));
                    if !symmetric {
                        self.err_help(
                            mm.span(),
                            "mass_matrix must be symmetric",
                            "added-mass coupling enters both M[i][j] and M[j][i] with the same value",
                        );
                    } else if cholesky3(&mass).is_none() {
                        self.err_help(
                            mm.span(),
                            "mass_matrix is not positive definite",
                            "the diagonal must dominate the coupling terms; check signs and units (kg, kg m, kg m^2)",
                        );
                    } else if !well_conditioned(&mass) {
                        self.err(
                            mm.span(),
                            "mass_matrix is too close to singular to invert reliably (condition number above 1e12)",
                        );
                    }
                }
            }
        }
        let damping = self.three(&vehicle.damping, "damping");
        self.nonnegative(&vehicle.damping, &damping, "damping");
        let damping_quadratic = match &vehicle.damping_quadratic {
            Some(q) => {
                let d = self.three(q, "damping_quadratic");
                self.nonnegative(q, &d, "damping_quadratic");
                d
            }
            None => [0.0; 3],
        };
        (mass, damping, damping_quadratic)
    }

    /// `[vehicle.thrusters]`: the paper's layout (`a`, `b`) or an explicit matrix.
    fn thrusters_table(&mut self, vehicle: &RawVehicle) -> ([Vec<f64>; 3], ThrusterLayout) {
        let th = vehicle.thrusters.get_ref();
        match (&th.a, &th.b, &th.matrix, &th.layout) {
            (None, None, None, Some(layout)) => self.placed_thrusters(layout),
            (Some(a), Some(b), None, None) => {
                for (x, n) in [(a, "a"), (b, "b")] {
                    if !(x.get_ref().is_finite() && *x.get_ref() > 0.0) {
                        self.err(
                            x.span(),
                            format!(
                                "thruster distance `{n}` must be a positive length in metres, found {}",
                                x.get_ref()
                            ),
                        );
                    }
                }
                let (a, b) = (*a.get_ref(), *b.get_ref());
                (
                    [vec![1.0, 1.0, 0.0, 0.0], vec![0.0, 0.0, 1.0, 1.0], vec![a / 2.0, -a / 2.0, b / 2.0, -b / 2.0]],
                    ThrusterLayout::Paper { a, b },
                )
            }
            (None, None, Some(m), None) => {
                let rows = self.matrix(m, 3, None, "thrusters.matrix");
                let k = rows.first().map_or(0, Vec::len);
                if k == 0 || k > 16 {
                    self.err(
                        m.span(),
                        format!("thrusters.matrix needs between 1 and 16 columns (one per thruster), found {k}"),
                    );
                }
                let mut rows = rows.into_iter();
                let mut next = || rows.next().unwrap_or_else(|| vec![0.0; k]);
                ([next(), next(), next()], ThrusterLayout::Matrix)
            }
            _ => {
                self.err_help(
                vehicle.thrusters.span(),
                "[vehicle.thrusters] needs exactly one of: both `a` and `b` (the paper's four thrusters), `matrix` (3 x K) or `layout` (a list of {x, y, angle_deg})",
                "the paper's vessel: a = 0.45, b = 0.90",
            );
                ([vec![0.0; 4], vec![0.0; 4], vec![0.0; 4]], ThrusterLayout::Matrix)
            }
        }
    }

    /// `[vehicle.thrusters] layout`: each thruster's place and direction, B from them.
    fn placed_thrusters(&mut self, layout: &Spanned<Vec<Spanned<RawPlacement>>>) -> ([Vec<f64>; 3], ThrusterLayout) {
        let k = layout.get_ref().len();
        if k == 0 || k > 16 {
            self.err(layout.span(), format!("thrusters.layout needs between 1 and 16 thrusters, found {k}"));
        }
        let mut placed = Vec::with_capacity(k);
        for (i, p) in layout.get_ref().iter().enumerate() {
            let p = p.get_ref();
            for (v, n) in [(&p.x, "x"), (&p.y, "y"), (&p.angle_deg, "angle_deg")] {
                if !v.get_ref().is_finite() {
                    self.err(v.span(), format!("thrusters.layout[{i}].{n} must be finite, found {}", v.get_ref()));
                }
            }
            placed.push(Placement { x: *p.x.get_ref(), y: *p.y.get_ref(), angle_deg: *p.angle_deg.get_ref() });
        }
        let columns: Vec<[f64; 3]> = placed.iter().map(Placement::column).collect();
        let rows = std::array::from_fn(|i| columns.iter().map(|c| c[i]).collect());
        (rows, ThrusterLayout::Placed(placed))
    }

    /// `[parameters]`: names that clash with nothing, finite defaults.
    fn parameters_table(
        &mut self,
        raw: &IndexMap<Spanned<String>, Spanned<RawParameter>>,
        nu: usize,
    ) -> Vec<Parameter> {
        let mut parameters = Vec::new();
        let reserved: Vec<String> = variable_names(nu, std::iter::empty()).into_iter().map(|(n, _)| n).collect();
        for (key, p) in raw {
            let pname = key.get_ref();
            if !is_ident(pname) || pname == "_" {
                self.err(key.span(), format!("parameter name `{pname}` must be an identifier (letters, digits, `_`)"));
            } else if reserved.iter().any(|r| r == pname)
                || expr::FUNCTIONS.iter().any(|(f, _)| f == pname)
                || expr::CONSTANTS.iter().any(|(c, _)| c == pname)
            {
                self.err(
                    key.span(),
                    format!("parameter name `{pname}` is already a state, input, function or constant name"),
                );
            } else if is_generated_name(pname) {
                self.err_help(
                key.span(),
                format!("parameter name `{pname}` is reserved: the generated code uses it"),
                "rename it; reserved are Rust keywords, q, f, p, qdot, jac_q, jac_f, param, pow, powi, and t0, t1, ...",
            );
            } else if let Some(other) =
                parameters.iter().find(|o: &&Parameter| o.name.to_uppercase() == pname.to_uppercase())
            {
                self.err(
                    key.span(),
                    format!(
                        "parameter `{pname}` and `{}` differ only in case; their constants would clash",
                        other.name
                    ),
                );
            }
            let p = p.get_ref();
            let default = p.default.as_ref().map_or(0.0, |d| *d.get_ref());
            if let Some(d) = &p.default {
                if !d.get_ref().is_finite() {
                    self.err(d.span(), format!("default of parameter `{pname}` must be finite"));
                }
            }
            parameters.push(Parameter { name: pname.clone(), default, doc: p.doc.clone(), unit: p.unit.clone() });
        }
        parameters
    }

    /// `[[vehicle.force]]`: each expression parsed and checked against the names.
    fn forces_table(&mut self, raw: &[Spanned<RawForce>], names: &[(String, VarId)]) -> Vec<Force> {
        let mut forces = Vec::new();
        for f in raw {
            let f = f.get_ref();
            let axis = match Axis::parse(f.axis.get_ref()) {
                Some(a) => a,
                None => {
                    self.err_help(
                        f.axis.span(),
                        format!("unknown axis `{}`", f.axis.get_ref()),
                        "axis is one of \"surge\", \"sway\", \"yaw\"",
                    );
                    Axis::Surge
                }
            };
            let parsed = expr::parse(f.expr.get_ref()).and_then(|e| {
                let mut scratch = Graph::new();
                expr::lower(&e, &mut scratch, names).map(|_| e)
            });
            match parsed {
                Ok(e) => forces.push(Force { axis, source: f.expr.get_ref().clone(), expr: e, label: f.label.clone() }),
                Err(e) => {
                    let span = self.inner_span(&f.expr, e.offset, e.len);
                    let d = Diagnostic { message: format!("in force expression: {}", e.message), span, help: e.help };
                    self.errors.push(d);
                }
            }
        }
        forces
    }

    /// `[cost]`: the stage, input and terminal weights. An omitted `input` is
    /// `None` here and filled in by [`Validator::default_input_weights`] once the
    /// bounds are known.
    fn cost_table(
        &mut self,
        cost: &RawCost,
        nu: usize,
        thrust_matrix: &[Vec<f64>; 3],
    ) -> ([f64; 6], Option<Vec<f64>>, [f64; 6]) {
        let weight_state = self.six(&cost.state, "cost.state");
        self.nonnegative(&cost.state, &weight_state, "cost.state");
        let weight_input = cost.input.as_ref().map(|input| {
            let w = self.vector(input, nu, "cost.input");
            self.nonnegative(input, &w, "cost.input");
            w
        });
        let weight_terminal = self.six(&cost.terminal, "cost.terminal");
        self.nonnegative(&cost.terminal, &weight_terminal, "cost.terminal");
        if let (Some(input), Some(w)) = (&cost.input, &weight_input) {
            self.check_zero_input_weights(input, w, thrust_matrix);
        }
        (weight_state, weight_input, weight_terminal)
    }

    /// `[cost] input_rate`: a nonnegative weight per input on `u_k - u_{k-1}`,
    /// zeros without the key.
    fn input_rate(&mut self, cost: &RawCost, nu: usize) -> Vec<f64> {
        match &cost.input_rate {
            None => vec![0.0; nu],
            Some(v) => {
                let w = self.vector(v, nu, "cost.input_rate");
                self.nonnegative(v, &w, "cost.input_rate");
                w
            }
        }
    }

    /// The input weights of a spec that gives none: the paper's `W_R = 1` at its
    /// 12 N thrust range, applied to each thruster's thrust as a fraction of its
    /// own range, `(12 N / (upper - lower))^2`. A vessel ten times the paper's,
    /// with ten times its thrust, then trades tracking against thrust as the
    /// paper's does; the effort sweep (`asv compare --effort-sweep`) tunes from there.
    fn default_input_weights(&mut self, cost: &Spanned<RawCost>, lower: &[f64], upper: &[f64]) -> Vec<f64> {
        const PAPER_RANGE: f64 = 12.0;
        let mut w = Vec::with_capacity(lower.len());
        for (i, (l, u)) in lower.iter().zip(upper).enumerate() {
            let range = u - l;
            if !(range.is_finite() && range > 0.0) {
                self.err_help(
                    cost.span(),
                    format!(
                        "cost.input is omitted, so it defaults from the thrust range, but bounds.input of f{} spans {range}",
                        i + 1
                    ),
                    "give cost.input explicitly, or finite bounds with lower < upper",
                );
                w.push(1.0);
            } else {
                w.push((PAPER_RANGE / range).powi(2));
            }
        }
        w
    }

    /// `[bounds]`: the input box and the optional soft state bounds.
    fn bounds_table(&mut self, bounds: &RawBounds, nu: usize) -> (Vec<f64>, Vec<f64>, Option<StateBounds>) {
        let ib = bounds.input.get_ref();
        let input_lower = self.vector(&ib.lower, nu, "bounds.input.lower");
        let input_upper = self.vector(&ib.upper, nu, "bounds.input.upper");
        for i in 0..nu {
            if input_lower[i] > input_upper[i] {
                let span = ib.lower.get_ref().get(i).map_or(ib.lower.span(), |x| x.span());
                self.err(
                    span,
                    format!("bounds.input.lower[{i}] = {} exceeds upper = {}", input_lower[i], input_upper[i]),
                );
            }
        }
        let state_bounds = bounds.state.as_ref().map(|sb| {
            let sb = sb.get_ref();
            let lower = self.bound_six(&sb.lower, "bounds.state.lower");
            let upper = self.bound_six(&sb.upper, "bounds.state.upper");
            for i in 0..6 {
                if lower[i] > upper[i] {
                    let span = sb.lower.get_ref().get(i).map_or(sb.lower.span(), |x| x.span());
                    self.err(span, format!("bounds.state.lower[{i}] = {} exceeds upper = {}", lower[i], upper[i]));
                }
            }
            let penalty = sb.penalty.as_ref().map_or(1e3, |p| *p.get_ref());
            if let Some(p) = &sb.penalty {
                if !(p.get_ref().is_finite() && *p.get_ref() > 0.0) {
                    self.err(p.span(), format!("bounds.state.penalty must be positive, found {}", p.get_ref()));
                }
            }
            StateBounds { lower, upper, penalty }
        });
        (input_lower, input_upper, state_bounds)
    }

    /// `solver.qp`: the active set unless state bounds need Clarabel.
    fn qp_choice(&mut self, solver: &RawSolver, state_bounds: &Option<StateBounds>) -> QpSolver {
        match solver.qp.as_ref().map(|q| (q.get_ref().as_str(), q.span())) {
            None | Some(("active_set", _)) => {
                if let (Some(q), Some(_)) = (&solver.qp, &state_bounds) {
                    self.err_help(
                        q.span(),
                        "the active-set QP solver handles input bounds only, and this spec has [bounds.state]",
                        "use qp = \"clarabel\"",
                    );
                }
                if solver.qp.is_none() && state_bounds.is_some() {
                    QpSolver::Clarabel
                } else {
                    QpSolver::ActiveSet
                }
            }
            Some(("clarabel", _)) => QpSolver::Clarabel,
            Some((other, span)) => {
                self.err_help(
                    span,
                    format!("unknown QP solver `{other}`"),
                    "qp is \"active_set\" (the fast path) or \"clarabel\"",
                );
                QpSolver::ActiveSet
            }
        }
    }

    /// Six bounds, each finite or infinite but not NaN.
    fn bound_six(&mut self, v: &Vector, what: &str) -> [f64; 6] {
        let values = v.get_ref();
        if values.len() != 6 {
            self.err(v.span(), format!("{what} needs 6 numbers (x, y, psi, u, v, r), found {}", values.len()));
        }
        let mut out = [0.0; 6];
        for (i, x) in values.iter().take(6).enumerate() {
            if x.get_ref().is_nan() {
                self.err(x.span(), format!("{what}[{i}] is nan; use inf or -inf for an unbounded state"));
            }
            out[i] = *x.get_ref();
        }
        out
    }

    /// `residual.newest`: the newest sample's features the network sees, each one of
    /// `features` (checked against the names), as positions in `features` in its
    /// order. Without the key, all of them.
    fn newest(&mut self, r: &RawResidual, features: &[usize], names: &[String]) -> Vec<usize> {
        let Some(list) = &r.newest else { return (0..features.len()).collect() };
        let listed: Vec<&str> = features.iter().map(|&i| names[i].as_str()).collect();
        let mut out = Vec::new();
        for n in list.get_ref() {
            match listed.iter().position(|f| *f == n.get_ref()) {
                Some(j) if out.contains(&j) => {
                    self.err(n.span(), format!("newest feature `{}` is listed twice", n.get_ref()))
                }
                Some(j) => out.push(j),
                None => {
                    let list = listed.iter().map(|f| format!("`{f}`")).collect::<Vec<_>>().join(", ");
                    let help = match expr::closest(n.get_ref(), listed.iter().copied()) {
                        Some(c) => format!("did you mean `{c}`? `newest` names some of residual.features: {list}"),
                        None => format!("`newest` names some of residual.features: {list}"),
                    };
                    self.err_help(n.span(), format!("`{}` is not one of residual.features", n.get_ref()), help);
                }
            }
        }
        out.sort_unstable();
        out
    }

    fn residual(&mut self, r: &RawResidual, dt: f64, nu: usize) -> Residual {
        let history_seconds = *r.history.get_ref();
        let mut history_samples = 0;
        if !(history_seconds.is_finite() && history_seconds >= 0.0) {
            self.err(
                r.history.span(),
                format!("residual.history must be a non-negative number of seconds, found {history_seconds}"),
            );
        } else if dt > 0.0 {
            let n = history_seconds / dt;
            if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                self.err_help(
                    r.history.span(),
                    format!(
                        "residual.history = {history_seconds} s is not a whole number of control periods (dt = {dt} s)"
                    ),
                    format!("use {} s or {} s", tidy(n.floor() * dt), tidy(n.ceil() * dt)),
                );
            } else if n.round() > 1000.0 {
                self.err(r.history.span(), "residual.history spans more than 1000 samples");
            } else {
                history_samples = n.round() as usize;
            }
        }
        let mut hidden = Vec::new();
        if r.hidden.get_ref().is_empty() {
            self.err_help(
                r.hidden.span(),
                "residual.hidden needs at least one hidden layer",
                "the paper uses hidden = [64, 64]",
            );
        }
        for h in r.hidden.get_ref() {
            if !(1..=4096).contains(h.get_ref()) {
                self.err(h.span(), format!("hidden layer width must be between 1 and 4096, found {}", h.get_ref()));
            }
            hidden.push((*h.get_ref()).clamp(1, 4096) as usize);
        }
        let activation = match r.activation.as_ref().map(|a| a.get_ref().as_str()) {
            None | Some("tanh") => Activation::Tanh,
            Some(other) => {
                let a = r.activation.as_ref().map(|a| a.span()).unwrap_or(0..0);
                self.err_help(
                    a,
                    format!("unknown activation `{other}`"),
                    "the supported activation is \"tanh\" (section IV-A)",
                );
                Activation::Tanh
            }
        };
        let names: Vec<String> = variable_names(nu, std::iter::empty()).into_iter().map(|(n, _)| n).collect();
        let features = match &r.features {
            None => {
                let mut f = vec![3, 4, 5];
                f.extend(6..6 + nu);
                f
            }
            Some(list) => {
                if list.get_ref().is_empty() {
                    self.err(list.span(), "residual.features needs at least one name");
                }
                let mut out = Vec::new();
                for f in list.get_ref() {
                    match names.iter().position(|n| n == f.get_ref()) {
                        Some(i) if out.contains(&i) => {
                            self.err(f.span(), format!("feature `{}` is listed twice", f.get_ref()))
                        }
                        Some(i) => out.push(i),
                        None => {
                            let help = match expr::closest(f.get_ref(), names.iter().map(String::as_str)) {
                                Some(c) => format!(
                                    "did you mean `{c}`? Features are state or input names: {}",
                                    names.join(", ")
                                ),
                                None => format!("features are state or input names: {}", names.join(", ")),
                            };
                            self.err_help(f.span(), format!("unknown feature `{}`", f.get_ref()), help);
                        }
                    }
                }
                out
            }
        };
        let newest = self.newest(r, &features, &names);
        let outputs = match &r.outputs {
            None => Axis::ALL.to_vec(),
            Some(list) => {
                let mut out = Vec::new();
                if list.get_ref().is_empty() {
                    self.err(list.span(), "residual.outputs needs at least one axis");
                }
                for o in list.get_ref() {
                    match Axis::parse(o.get_ref()) {
                        Some(a) if out.contains(&a) => {
                            self.err(o.span(), format!("output `{}` is listed twice", o.get_ref()))
                        }
                        Some(a) => out.push(a),
                        None => self.err_help(
                            o.span(),
                            format!("unknown output axis `{}`", o.get_ref()),
                            "outputs are \"surge\", \"sway\", \"yaw\"",
                        ),
                    }
                }
                out
            }
        };
        let residual = Residual { history_seconds, history_samples, hidden, activation, features, newest, outputs };
        let weights = residual_weight_count(&residual);
        if weights > MAX_RESIDUAL_WEIGHTS {
            self.err_help(
                r.hidden.span(),
                format!("the residual MLP has {weights} weights, more than the supported {MAX_RESIDUAL_WEIGHTS}"),
                "use narrower layers or a shorter history; the paper's 161-64-64-3 network has 14,787",
            );
        }
        residual
    }
}
