//! The honest answer when no family fits: a sparse regression of the residual
//! force over a physically meaningful dictionary, reported as unexplained
//! structured terms when it explains the residual better than the families
//! it could stand in for.
//!
//! The dictionary holds, on each axis, the velocity products of the standard
//! marine-craft models and beyond them (`u`, `|u| u`, `|u| v`, `u v`, `u^2`,
//! `u^3`, `sign(u)`, ... over `u`, `v`, `r` through the water) and, per
//! thruster, its delivered thrust `f_k`, `|f_k|`, `f_k u` and `f_k |f_k|`.
//! Orthogonal matching pursuit picks the terms in order on the smoothed,
//! noise-weighted residual; how many it keeps is cross-validated on the same
//! contiguous folds as the selection ([`crate::fit::FOLDS`], the path refitted
//! without each fold and a window either side). The chosen terms become one
//! [`Term`] of [`Effect::Unexplained`] and are refitted with the families that
//! no dictionary term can stand in for (environment, actuator dynamics): the
//! explanation replaces the families found when its criterion is lower by
//! [`crate::fit::STRONG_EVIDENCE`].

use crate::family::{Effect, Term};
use crate::fit::{Fitted, Problem, STRONG_EVIDENCE};
use crate::model::VesselModel;

/// Most terms the pursuit takes.
pub const MAX_TERMS: usize = 8;

/// One factor of a dictionary term.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Atom {
    /// Surge velocity through the water.
    U,
    /// Sway velocity.
    V,
    /// Yaw rate.
    R,
    /// `|u|`.
    AbsU,
    /// `|v|`.
    AbsV,
    /// `|r|`.
    AbsR,
    /// `sign(u)`.
    SignU,
    /// `sign(v)`.
    SignV,
    /// `sign(r)`.
    SignR,
    /// Thruster `k`'s delivered thrust (0-based).
    F(usize),
    /// Its magnitude.
    AbsF(usize),
}

impl Atom {
    fn value(self, nr: &[f64; 3], f: &[f64]) -> f64 {
        let sign = |x: f64| if x == 0.0 { 0.0 } else { x.signum() };
        match self {
            Atom::U => nr[0],
            Atom::V => nr[1],
            Atom::R => nr[2],
            Atom::AbsU => nr[0].abs(),
            Atom::AbsV => nr[1].abs(),
            Atom::AbsR => nr[2].abs(),
            Atom::SignU => sign(nr[0]),
            Atom::SignV => sign(nr[1]),
            Atom::SignR => sign(nr[2]),
            Atom::F(k) => f[k],
            Atom::AbsF(k) => f[k].abs(),
        }
    }

    /// As written in a report (`|u|`, `f2`).
    fn name(self) -> String {
        match self {
            Atom::U => "u".into(),
            Atom::V => "v".into(),
            Atom::R => "r".into(),
            Atom::AbsU => "|u|".into(),
            Atom::AbsV => "|v|".into(),
            Atom::AbsR => "|r|".into(),
            Atom::SignU => "sign(u)".into(),
            Atom::SignV => "sign(v)".into(),
            Atom::SignR => "sign(r)".into(),
            Atom::F(k) => format!("f{}", k + 1),
            Atom::AbsF(k) => format!("|f{}|", k + 1),
        }
    }

    /// As written in a spec expression: `vel` the velocity through the water
    /// and `thrust` each thruster's delivered thrust, as expressions.
    fn expr(self, vel: &[String; 3], thrust: &[String]) -> String {
        match self {
            Atom::U => vel[0].clone(),
            Atom::V => vel[1].clone(),
            Atom::R => vel[2].clone(),
            Atom::AbsU => format!("abs({})", vel[0]),
            Atom::AbsV => format!("abs({})", vel[1]),
            Atom::AbsR => format!("abs({})", vel[2]),
            Atom::SignU => format!("sign({})", vel[0]),
            Atom::SignV => format!("sign({})", vel[1]),
            Atom::SignR => format!("sign({})", vel[2]),
            Atom::F(k) => thrust[k].clone(),
            Atom::AbsF(k) => format!("abs({})", thrust[k]),
        }
    }
}

/// One dictionary term: a product of atoms as a force on one axis.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Feature {
    /// 0 surge, 1 sway, 2 yaw.
    pub axis: usize,
    /// The product.
    pub atoms: Vec<Atom>,
}

impl Feature {
    /// Its value at relative velocity `nr` with delivered thrusts `f`.
    pub fn value(&self, nr: &[f64; 3], f: &[f64]) -> f64 {
        self.atoms.iter().map(|a| a.value(nr, f)).product()
    }

    /// `sway: |u| v`.
    pub fn name(&self) -> String {
        format!("{}: {}", crate::locate::AXES[self.axis], self.product())
    }

    /// `|u| v`.
    pub fn product(&self) -> String {
        self.atoms.iter().map(|a| a.name()).collect::<Vec<_>>().join(" ")
    }

    /// `abs(u) * v`: `vel` the velocity through the water and `thrust` the
    /// delivered thrusts, as expressions.
    pub fn expr(&self, vel: &[String; 3], thrust: &[String]) -> String {
        self.atoms.iter().map(|a| a.expr(vel, thrust)).collect::<Vec<_>>().join(" * ")
    }
}

/// The dictionary on `model`: per axis the velocity products, then per
/// thruster its thrust products.
pub fn dictionary(model: &VesselModel) -> Vec<Feature> {
    use Atom::*;
    let velocity: [&[Atom]; 24] = [
        &[U],
        &[V],
        &[R],
        &[AbsU, U],
        &[AbsV, V],
        &[AbsR, R],
        &[AbsU, V],
        &[AbsU, R],
        &[AbsV, U],
        &[AbsV, R],
        &[AbsR, U],
        &[AbsR, V],
        &[U, V],
        &[U, R],
        &[V, R],
        &[U, U],
        &[V, V],
        &[R, R],
        &[U, U, U],
        &[V, V, V],
        &[R, R, R],
        &[SignU],
        &[SignV],
        &[SignR],
    ];
    let mut out = Vec::new();
    for axis in 0..3 {
        for atoms in velocity {
            out.push(Feature { axis, atoms: atoms.to_vec() });
        }
        for k in 0..model.nu() {
            for atoms in [vec![F(k)], vec![AbsF(k)], vec![F(k), U], vec![F(k), AbsF(k)]] {
                out.push(Feature { axis, atoms });
            }
        }
    }
    out
}

/// What the sparse regression found, and the families it replaces.
#[derive(Clone, Debug)]
pub struct Replacement {
    /// The explanation kept: the families no dictionary term can stand in
    /// for, and the unexplained terms.
    pub fitted: Fitted,
    /// The families dropped, each with the reason.
    pub dropped: Vec<(Term, String)>,
    /// Per axis, the share of the residual (after the kept families) the
    /// unexplained terms explain, on the smoothed, weighted residual.
    pub r_squared: [f64; 3],
}

/// Least squares of `y` on the columns `cols` of `x` (rows are samples).
fn lstsq(x: &[Vec<f64>], y: &[f64], cols: &[usize], rows: &[usize]) -> Option<Vec<f64>> {
    let p = cols.len();
    let mut a = vec![vec![0.0; p]; p];
    let mut b = vec![0.0; p];
    for &r in rows {
        for i in 0..p {
            let xi = x[r][cols[i]];
            b[i] += xi * y[r];
            for j in 0..=i {
                a[i][j] += xi * x[r][cols[j]];
            }
        }
    }
    for i in 0..p {
        for j in 0..i {
            a[j][i] = a[i][j];
        }
        a[i][i] *= 1.0 + 1e-10;
        a[i][i] += 1e-12;
    }
    crate::fit::cholesky_solve(&a, &b)
}

/// Orthogonal matching pursuit on `rows`: the columns in the order it takes them.
fn pursuit(x: &[Vec<f64>], y: &[f64], rows: &[usize], max: usize) -> Vec<usize> {
    let d = x.first().map_or(0, |r| r.len());
    let norms: Vec<f64> = (0..d).map(|j| rows.iter().map(|&r| x[r][j] * x[r][j]).sum::<f64>().sqrt()).collect();
    let mut chosen: Vec<usize> = Vec::new();
    let mut resid: Vec<f64> = y.to_vec();
    for _ in 0..max {
        let best = (0..d)
            .filter(|j| !chosen.contains(j) && norms[*j] > 1e-12)
            .map(|j| (j, (rows.iter().map(|&r| x[r][j] * resid[r]).sum::<f64>() / norms[j]).abs()))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((j, _)) = best else { break };
        chosen.push(j);
        let Some(c) = lstsq(x, y, &chosen, rows) else {
            chosen.pop();
            break;
        };
        for &r in rows {
            resid[r] = y[r] - chosen.iter().zip(&c).map(|(&j, c)| x[r][j] * c).sum::<f64>();
        }
    }
    chosen
}

/// The weighted, smoothed design: one row per (point, axis), the target the
/// residual `target` left by `base`.
fn design(problem: &Problem, base: &[Term], dict: &[Feature]) -> (Vec<Vec<f64>>, Vec<f64>, Vec<usize>) {
    let ctx = problem.ctx;
    let n = ctx.data.intervals();
    let chain = crate::family::chain_of(base, ctx.model);
    let thrust = if base.iter().any(|t| t.effect.is_actuator()) {
        chain.delivered(&ctx.data.f[..n], ctx.data.dt)
    } else {
        ctx.base_thrust.clone()
    };
    let current = base.iter().find(|t| t.effect == Effect::Current);
    let raw: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let q = &ctx.data.mid[k];
            let mut nr = [q[3], q[4], q[5]];
            if let Some(t) = current {
                let [cx, cy] = crate::family::current_at(t, k, n);
                let (s, c) = q[2].sin_cos();
                nr[0] -= c * cx + s * cy;
                nr[1] -= -s * cx + c * cy;
            }
            dict.iter().map(|f| f.value(&nr, &thrust[k])).collect()
        })
        .collect();
    // Smooth each column like the residual.
    let w = ctx.data.window;
    let m = raw.len() + 1 - w.min(raw.len());
    let mut smooth = vec![vec![0.0; dict.len()]; m];
    for (j, _) in dict.iter().enumerate() {
        let mut acc: f64 = raw[..w].iter().map(|r| r[j]).sum();
        smooth[0][j] = acc / w as f64;
        for k in 1..m {
            acc += raw[k + w - 1][j] - raw[k - 1][j];
            smooth[k][j] = acc / w as f64;
        }
    }
    let remaining = problem.residuals(base, &problem.points);
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut axis = Vec::new();
    for (p, &j) in problem.points.iter().enumerate() {
        for i in 0..3 {
            x.push(
                dict.iter()
                    .enumerate()
                    .map(|(c, f)| if f.axis == i { problem.weights[i] * smooth[j][c] } else { 0.0 })
                    .collect(),
            );
            y.push(remaining[3 * p + i]);
            axis.push(i);
        }
    }
    (x, y, axis)
}

/// The number of terms with the lowest cross-validated error, and the path.
fn cross_validated(problem: &Problem, x: &[Vec<f64>], y: &[f64]) -> Vec<usize> {
    let npts = problem.points.len();
    let w = problem.ctx.data.window;
    let all: Vec<usize> = (0..y.len()).collect();
    let path = pursuit(x, y, &all, MAX_TERMS);
    let mut err = vec![0.0; path.len() + 1];
    let folds = problem.folds;
    for fold in 0..folds {
        let (lo, hi) = (fold * npts / folds, (fold + 1) * npts / folds);
        let (t_lo, t_hi) = (problem.points[lo], problem.points[hi - 1]);
        let point_rows = |p: usize| 3 * p..3 * p + 3;
        let test: Vec<usize> = (lo..hi).flat_map(point_rows).collect();
        let train: Vec<usize> = (0..npts)
            .filter(|&p| problem.points[p] + w <= t_lo || problem.points[p] >= t_hi + w)
            .flat_map(point_rows)
            .collect();
        let fold_path = pursuit(x, y, &train, path.len());
        for s in 0..=path.len() {
            let cols = &fold_path[..s.min(fold_path.len())];
            let c = if cols.is_empty() { Some(Vec::new()) } else { lstsq(x, y, cols, &train) };
            let c = c.unwrap_or_else(|| vec![0.0; cols.len()]);
            err[s] += test
                .iter()
                .map(|&r| (y[r] - cols.iter().zip(&c).map(|(&j, c)| x[r][j] * c).sum::<f64>()).powi(2))
                .sum::<f64>();
        }
    }
    // The criterion of the selection on the cross-validated error: a term must
    // pay for itself as a family does.
    let count = (3 * npts) as f64;
    let score = |s: usize| problem.n_eff * (err[s] / count).max(1e-300).ln() + s as f64 * problem.n_eff.ln();
    let best = (0..=path.len()).min_by(|a, b| score(*a).total_cmp(&score(*b))).unwrap_or(0);
    path[..best].to_vec()
}

/// Relative size below which a direction counts as lying in the span of others.
const COLLINEAR: f64 = 1e-3;

/// The chosen columns `cols` of `x` without those in the span of the base's
/// parameter directions and of the columns before them: a dictionary term a
/// family of the base can already make (`yaw: f1` and `yaw: f2` next to a
/// thruster arm, whose change moves the yaw moment by a multiple of `f1 - f2`)
/// leaves the joint fit singular, its standard errors meaningless, and the
/// pruning then dropped every term (a Munk moment `c u v` in yaw was once
/// named as four fake families that way).
fn independent_of(problem: &Problem, base: &[Term], x: &[Vec<f64>], cols: Vec<usize>) -> Vec<usize> {
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let mut add = |mut v: Vec<f64>| -> bool {
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm == 0.0 || !norm.is_finite() {
            return false;
        }
        for b in &basis {
            let d: f64 = v.iter().zip(b).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(b).for_each(|(a, b)| *a -= d * b);
        }
        let left = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if left < COLLINEAR * norm {
            return false;
        }
        basis.push(v.into_iter().map(|a| a / left).collect());
        true
    };
    let r0 = problem.residuals(base, &problem.points);
    for (t, term) in base.iter().enumerate() {
        for i in (0..term.theta.len()).filter(|&i| term.active[i]) {
            let mut moved = base.to_vec();
            let h = 1e-4 * term.theta[i].abs().max(1e-2);
            moved[t].theta[i] += h;
            let r = problem.residuals(&moved, &problem.points);
            add(r.iter().zip(&r0).map(|(a, b)| (a - b) / h).collect());
        }
    }
    cols.into_iter().filter(|&j| add(x.iter().map(|row| row[j]).collect())).collect()
}

/// The unexplained terms on top of `base` (refitted with them): the
/// cross-validated pursuit on what `base` leaves, then a joint fit and the
/// |z| pruning. `None` when no term pays for itself.
fn candidate(problem: &Problem, base: &[Term], dict: &[Feature]) -> Option<(Fitted, [f64; 3])> {
    let model = problem.ctx.model;
    let mut base = base.to_vec();
    problem.fit(&mut base, &problem.points, 30);
    let (x, y, axis) = design(problem, &base, dict);
    let cols = independent_of(problem, &base, &x, cross_validated(problem, &x, &y));
    if cols.is_empty() {
        return None;
    }
    let mut term = Term::neutral(Effect::Unexplained, model);
    term.active = vec![false; dict.len()];
    let all: Vec<usize> = (0..y.len()).collect();
    let c = lstsq(&x, &y, &cols, &all)?;
    for (&j, c) in cols.iter().zip(&c) {
        term.active[j] = true;
        term.theta[j] = *c;
    }
    // R^2 per axis of what the kept families leave.
    let r_squared: [f64; 3] = std::array::from_fn(|i| {
        let rows: Vec<usize> = all.iter().copied().filter(|&r| axis[r] == i).collect();
        let ss: f64 = rows.iter().map(|&r| y[r] * y[r]).sum();
        let left: f64 =
            rows.iter().map(|&r| (y[r] - cols.iter().zip(&c).map(|(&j, c)| x[r][j] * c).sum::<f64>()).powi(2)).sum();
        if ss > 0.0 {
            1.0 - left / ss
        } else {
            0.0
        }
    });
    let mut terms = base;
    terms.push(term);
    problem.fit(&mut terms, &problem.points, 30);
    let which = [terms.len() - 1];
    let terms = problem.prune(terms, &which)?;
    let (criterion, cv_mse) = problem.criterion(&terms);
    let sse = problem.sse(&terms, &problem.points);
    Some((Fitted { terms, sse, cv_mse, criterion }, r_squared))
}

/// The sparse regression on the residual `fitted`'s non-representable
/// families leave, and the decision: `Some` when it explains the recording
/// better than `fitted` by [`STRONG_EVIDENCE`]. The families kept with the
/// unexplained terms must then each still lower the criterion by
/// [`STRONG_EVIDENCE`] (a backward pass, the terms refitted without each):
/// a structured residual can fake an actuator family too. It runs unless every
/// family found is environment (current, wind, waves) or actuator dynamics
/// (lag, delay): next to those alone it fitted what a varying current's fit
/// left as a yaw term. It runs when no family was found at all: a truth no
/// family has may leave every family short of strong evidence (a sway force
/// `c u^2` was once not even flagged as a mismatch); and next to a thrust map
/// no dictionary term is (a saturation faked by a surge drag `-c |v| u` on the
/// catamaran).
pub fn replace(problem: &Problem, fitted: &Fitted) -> Option<Replacement> {
    let model = problem.ctx.model;
    // Next to environment and actuator-dynamics families alone, the terms would
    // only mop up what their fit leaves (a varying current's, once).
    let dynamics = |e: Effect| {
        matches!(e, Effect::Current | Effect::Wind | Effect::Waves | Effect::ActuatorLag | Effect::InputDelay)
    };
    if !fitted.terms.is_empty() && fitted.terms.iter().all(|t| dynamics(t.effect)) {
        return None;
    }
    let trace = std::env::var_os("DIAGNOSE_TRACE").is_some();
    let dict = dictionary(model);
    let base: Vec<Term> = fitted.terms.iter().filter(|t| !t.effect.is_representable()).cloned().collect();
    let (mut best, mut r_squared) = candidate(problem, &base, &dict)?;
    if trace {
        eprintln!("  unexplained terms: criterion {:.1} against the families' {:.1}", best.criterion, fitted.criterion);
    }
    if best.criterion >= fitted.criterion - STRONG_EVIDENCE {
        return None;
    }
    let why = format!(
        "a sparse regression over velocity and thrust products explains the recording better without it (criterion {:.1} against {:.1}): its fit was compensating terms no family has",
        best.criterion, fitted.criterion
    );
    let mut dropped: Vec<(Term, String)> =
        fitted.terms.iter().filter(|t| t.effect.is_representable()).map(|t| (t.clone(), why.clone())).collect();
    loop {
        let kept: Vec<Term> = best.terms.iter().filter(|t| t.effect != Effect::Unexplained).cloned().collect();
        let mut improved: Option<(Fitted, [f64; 3], Term)> = None;
        for k in 0..kept.len() {
            let mut fewer = kept.clone();
            let gone = fewer.remove(k);
            let Some((c, r2)) = candidate(problem, &fewer, &dict) else { continue };
            if trace {
                eprintln!(
                    "  unexplained terms without {}: criterion {:.1} (now {:.1})",
                    gone.effect.id(),
                    c.criterion,
                    best.criterion
                );
            }
            if c.criterion < best.criterion + STRONG_EVIDENCE
                && improved.as_ref().is_none_or(|b| c.criterion < b.0.criterion)
            {
                improved = Some((c, r2, gone));
            }
        }
        match improved {
            Some((c, r2, gone)) => {
                let why = format!(
                    "with the unexplained terms the recording is explained without it (criterion {:.1} against {:.1})",
                    c.criterion, best.criterion
                );
                dropped.push((gone, why));
                best = c;
                r_squared = r2;
            }
            None => break,
        }
    }
    Some(Replacement { fitted: best, dropped, r_squared })
}
