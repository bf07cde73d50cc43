//! The code generator's front end and the shared model code against the
//! hand-written model of `common` (eq. 1-5 written from the paper, sharing no
//! code with the generator), and the pieces with one home against their
//! independent copies:
//!
//! - `codegen::model::Model::build` (the graph every generated crate, the generic
//!   solver and the diagnosis evaluate): values and symbolic Jacobians against the
//!   reference model and its forward-mode AD, on the paper's spec and on the coupled
//!   spec with its extra force terms and parameters. The generic-vs-generated tests
//!   cannot catch a front-end bug (both read this graph); this one can.
//! - `codegen::physics`' numeric form (the diagnosis's force balance) against the
//!   reference model;
//! - the controller's feedforward (`closed_loop::feedforward`, over
//!   `codegen::physics`) against the simulator's own (`sim::reference`);
//! - the simulator's copy of Table I "Model" (`sim::vessel::VesselParams::table_i_model`,
//!   the campaign tracker's hull) against `asv.toml`;
//! - `runtime::wrap_angle` against the simulator's `sim::metrics::wrap`, the emitted
//!   `ocp::wrap_angle` and a naive wrap;
//! - the converged mode's eq. 11 (`runtime::converged::cost`) against the generated `ocp::cost`.

use crate::common;

use common::{random_state, rel, rng, Vessel};
use rand::Rng;

const POINTS: usize = 500;

fn spec(path: &str) -> codegen::Spec {
    let file = format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"));
    codegen::Spec::parse(&std::fs::read_to_string(&file).unwrap(), &file).unwrap()
}

/// The graph's `q_dot`, `d q_dot / d q` and `d q_dot / d f` at a point, by interpretation.
fn graph_eval(model: &codegen::model::Model, q: &[f64; 6], f: &[f64], p: &[f64]) -> ([f64; 6], Vec<Vec<f64>>) {
    let vars: Vec<f64> = q.iter().chain(f).chain(p).copied().collect();
    let mut outputs = model.qdot.to_vec();
    for i in 0..6 {
        outputs.extend(model.jac_q[i]);
        outputs.extend(&model.jac_u[i]);
    }
    let mut out = vec![0.0; outputs.len()];
    model.graph.eval_into(&vars, &outputs, &mut Vec::new(), &mut out);
    let n = 6 + f.len();
    let jac = (0..6).map(|i| out[6 + i * n..6 + (i + 1) * n].to_vec()).collect();
    (std::array::from_fn(|i| out[i]), jac)
}

fn check_front_end(spec: &codegen::Spec, vessel: &Vessel, seed: u64) -> (f64, f64) {
    let model = codegen::model::Model::build(spec);
    let mut r = rng(seed);
    let (mut worst_value, mut worst_jac) = (0.0f64, 0.0f64);
    for _ in 0..POINTS {
        let q = random_state(&mut r);
        let f: Vec<f64> = (0..spec.nu()).map(|_| r.random_range(-6.0..6.0)).collect();
        // Parameters away from their defaults, so the extra terms are exercised.
        let p: Vec<f64> = spec.parameters.iter().map(|_| r.random_range(-0.5..0.5)).collect();
        let (value, jac) = graph_eval(&model, &q, &f, &p);
        let (want, want_jac) = vessel.jacobian(&q, &f, &p, None, false);
        for i in 0..6 {
            worst_value = worst_value.max(rel(value[i], want[i]));
            for j in 0..6 + f.len() {
                worst_jac = worst_jac.max(rel(jac[i][j], want_jac[i][j]));
            }
        }
    }
    (worst_value, worst_jac)
}

#[test]
fn the_front_end_builds_eq_5_of_the_paper_spec() {
    let (value, jac) = check_front_end(&spec("asv.toml"), &Vessel::paper_model(), 1);
    eprintln!("asv.toml front end: worst q_dot error {value:.1e}, Jacobian {jac:.1e}");
    assert!(value < 1e-13 && jac < 1e-13, "{value:e} {jac:e}");
}

#[test]
fn the_front_end_builds_the_coupled_spec_with_its_force_terms() {
    let (value, jac) = check_front_end(&spec("specs/coupled.toml"), &Vessel::coupled(), 2);
    eprintln!("specs/coupled.toml front end: worst q_dot error {value:.1e}, Jacobian {jac:.1e}");
    assert!(value < 1e-13 && jac < 1e-13, "{value:e} {jac:e}");
}

#[test]
fn the_numeric_physics_is_the_reference_model() {
    for (s, mut vessel) in [(spec("asv.toml"), Vessel::paper_model()), (spec("specs/coupled.toml"), Vessel::coupled())]
    {
        // The numeric form has no extra force terms; compare without them.
        vessel.extra = common::Extra::None;
        let hull = codegen::physics::Hull::of(&s);
        let minv = codegen::numerics::inverse3(&s.mass);
        let mut r = rng(3);
        let mut worst = 0.0f64;
        for _ in 0..POINTS {
            let q = random_state(&mut r);
            let f: Vec<f64> = (0..s.nu()).map(|_| r.random_range(-6.0..6.0)).collect();
            let got = codegen::physics::qdot_at(&hull, &minv, &q, &f);
            let want = vessel.dynamics(&q, &f, &[], None);
            for i in 0..6 {
                worst = worst.max(rel(got[i], want[i]));
            }
            // One RK4 step of the shared integrator against the reference's.
            let h = vessel.dt / vessel.substeps as f64;
            if vessel.substeps == 1 {
                let step = codegen::physics::rk4(&q, h, |x| codegen::physics::qdot_at(&hull, &minv, x, &f));
                let want = vessel.rk4(&q, &f, &[], None);
                for i in 0..6 {
                    worst = worst.max(rel(step[i], want[i]));
                }
            }
        }
        eprintln!("{}: worst numeric physics error {worst:.1e}", s.name);
        assert!(worst < 1e-13, "{}: {worst:e}", s.name);
    }
}

#[test]
fn the_controller_feedforward_agrees_with_the_simulator_s() {
    for file in ["asv.toml", "specs/nominal.toml"] {
        let s = spec(file);
        let params = sim::reference::SinusoidParams::default();
        let path = sim::reference::Sinusoid::new(params, 60.0);
        let mut worst = 0.0f64;
        for k in 0..600 {
            let t = k as f64 * 0.1;
            let ours = closed_loop::feedforward(&s, &path, t);
            let theirs = path.feedforward(t, &s.mass, &s.damping, &s.damping_quadratic, &s.thrust_matrix);
            for (a, b) in ours.iter().zip(&theirs) {
                let b = b.clamp(-6.0, 6.0);
                worst = worst.max((a - b).abs());
            }
        }
        assert!(worst < 1e-12, "{file}: feedforwards differ by {worst:e} N");
    }
}

#[test]
fn the_simulator_s_table_i_model_is_asv_toml_s() {
    let s = spec("asv.toml");
    let t = sim::vessel::VesselParams::table_i_model();
    assert_eq!(t.mass, s.mass);
    assert_eq!(t.damping, s.damping);
    assert_eq!(t.damping_quadratic, s.damping_quadratic);
    let b = sim::vessel::thrust_matrix(t.a, t.b);
    for i in 0..3 {
        assert_eq!(b[i].to_vec(), s.thrust_matrix[i], "row {i}");
    }
}

#[test]
fn angle_wrapping_agrees_with_the_simulator_s_and_a_naive_one() {
    let pi = std::f64::consts::PI;
    let naive = |a: f64| {
        let mut w = a;
        while w > pi {
            w -= 2.0 * pi;
        }
        while w <= -pi {
            w += 2.0 * pi;
        }
        w
    };
    let mut r = rng(4);
    for i in 0..20_000 {
        let a = if i < 8 {
            [pi, -pi, 3.0 * pi, -3.0 * pi, 0.0, -0.0, 2.0 * pi, 1e-300][i]
        } else {
            r.random_range(-40.0..40.0)
        };
        let w = runtime::wrap_angle(a);
        assert_eq!(w.to_bits(), sim::metrics::wrap(a).to_bits(), "{a}");
        assert_eq!(w.to_bits(), asv_coupled::ocp::wrap_angle(a).to_bits(), "{a}");
        assert!(w > -pi && w <= pi, "{a} -> {w}");
        assert!((w - naive(a)).abs() < 1e-12, "{a}: {w} vs {}", naive(a));
    }
}

use crate::models::Coupled;

/// The converged mode's eq. 11 (`runtime::converged::cost`, over any solver)
/// is the generated crate's (`ocp::cost`, emitted from the template), on the
/// coupled spec (non-uniform weights, three thrusters) at random trajectories
/// with headings far apart (the wrap).
#[test]
fn the_converged_cost_is_the_generated_cost() {
    use runtime::Model;
    let s = spec("specs/coupled.toml");
    let (n, nu) = (s.horizon, s.nu());
    let mut rti = runtime::Rti::<Coupled>::new(runtime::Settings::for_model::<Coupled>()).unwrap();
    let mut r = rng(5);
    for _ in 0..50 {
        let mut draw =
            |len: usize, scale: f64| -> Vec<f64> { (0..len).map(|_| r.random_range(-scale..scale)).collect() };
        let (x, x_ref) = (draw((n + 1) * 6, 7.0), draw((n + 1) * 6, 7.0));
        let (u, u_ref) = (draw(n * nu, 6.0), draw(n * nu, 6.0));
        rti.set_reference(&x_ref, &u_ref).unwrap();
        let generated = rti.model().cost(&x, &u).unwrap();
        let problem = runtime::converged::Problem {
            q0: &x[..6],
            x_ref: &x_ref,
            u_ref: &u_ref,
            weight_state: &s.weight_state,
            weight_terminal: &s.weight_terminal,
            weight_input: &s.weight_input,
            weight_input_rate: &s.weight_input_rate,
            previous_input: rti.previous_input(),
            input_lower: &s.input_lower,
            input_upper: &s.input_upper,
            horizon: n,
            angle_states: &codegen::spec::ANGLE_STATES,
        };
        let ours = runtime::converged::cost(&problem, &x, &u);
        assert!(rel(ours, generated) < 1e-13, "{ours} vs {generated}");
    }
}
