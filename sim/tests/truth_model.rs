//! The simulator's vessel against an independent implementation of the same
//! physics: the expression graph `codegen` builds for a spec with the same
//! coupled mass matrix, quadratic damping and thruster geometry, interpreted.

use sim::vessel::{Environment, Vessel, VesselParams};

#[test]
fn coupled_vessel_matches_the_codegen_model_graph() {
    let spec_src = r#"
[solver]
name = "truth"
horizon = 10
dt = 0.1

[vehicle]
mass_matrix = [[12.0, 0.0, 0.0], [0.0, 24.0, 1.4], [0.0, 1.4, 1.5]]
damping = [6.0, 8.0, 1.35]
damping_quadratic = [3.0, 9.0, 0.5]

[vehicle.thrusters]
a = 0.5
b = 0.8

[cost]
state = [1, 1, 1, 1, 1, 1]
input = [1, 1, 1, 1]
terminal = [1, 1, 1, 1, 1, 1]

[bounds.input]
lower = [-6, -6, -6, -6]
upper = [6, 6, 6, 6]
"#;
    let spec = codegen::Spec::parse(spec_src, "truth.toml").unwrap();
    let model = codegen::model::Model::build(&spec);
    let params = VesselParams {
        mass: [[12.0, 0.0, 0.0], [0.0, 24.0, 1.4], [0.0, 1.4, 1.5]],
        damping: [6.0, 8.0, 1.35],
        damping_quadratic: [3.0, 9.0, 0.5],
        a: 0.5,
        b: 0.8,
        ..Default::default()
    };
    // One RK4 substep of the simulator against an RK4 step of the interpreted graph.
    let h = 0.01;
    for i in 0..200 {
        let s = i as f64 / 200.0;
        let q0 = [s, -s, 6.0 * s - 3.0, 1.0 - 2.0 * s, 0.4 - 0.8 * s, 0.3 * (7.0 * s).sin()];
        let f = [4.0 * s - 2.0, 1.0, -3.0 * s, 2.0 * s * s - 1.0];
        let mut v = Vessel::new(params.clone(), q0).unwrap();
        v.substep(&f, &Environment::default(), h);
        let qd = |q: &[f64; 6]| model.eval_qdot(q, &f, &[]);
        let add = |a: &[f64; 6], k: &[f64; 6], c: f64| -> [f64; 6] { std::array::from_fn(|j| a[j] + c * k[j]) };
        let k1 = qd(&q0);
        let k2 = qd(&add(&q0, &k1, h / 2.0));
        let k3 = qd(&add(&q0, &k2, h / 2.0));
        let k4 = qd(&add(&q0, &k3, h));
        let expected: [f64; 6] = std::array::from_fn(|j| q0[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]));
        for j in 0..6 {
            assert!((v.q[j] - expected[j]).abs() < 1e-13 * (1.0 + expected[j].abs()), "state {j} at point {i}");
        }
    }
}
