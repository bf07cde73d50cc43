//! The model feedforward and the actuator compensation against independent
//! truths: the simulator (a separate implementation of the vessel, with its
//! own actuator chain and finer integration), the Table I form's analytic
//! inverse dynamics, and the generated solver against the generic one.

use closed_loop::{
    feedforward, model_feedforward, Compensated, Controller, Error, Generated, GenericController, Missing,
    PredictionModel, Status,
};
use sim::reference::Sinusoid;
use sim::scenario::{Scenario, Simulator};
use std::path::Path;

runtime::generated_model!(Nominal = asv_nominal);

fn parse(src: &str, name: &str) -> codegen::Spec {
    codegen::Spec::parse(src, name).unwrap_or_else(|e| panic!("{}", e.render()))
}

fn nominal_spec() -> codegen::Spec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../specs/nominal.toml");
    parse(&std::fs::read_to_string(&path).unwrap(), "specs/nominal.toml")
}

/// The Table I "Sim" hull (the simulator's default vessel) with `extra` appended.
fn sim_hull(extra: &str) -> codegen::Spec {
    let src = format!(
        "[solver]\nname = \"t\"\nhorizon = 40\ndt = 0.1\n[vehicle]\nmass = [12.0, 24.0, 1.5]\ndamping = [6.0, 8.0, 1.35]\n\
         [vehicle.thrusters]\na = 0.45\nb = 0.90\n[cost]\nstate = [20.0, 20.0, 5.0, 40.0, 40.0, 20.0]\n\
         input = [1.0, 1.0, 1.0, 1.0]\nterminal = [100.0, 100.0, 25.0, 200.0, 200.0, 100.0]\n\
         [bounds.input]\nlower = [-6.0, -6.0, -6.0, -6.0]\nupper = [6.0, 6.0, 6.0, 6.0]\n{extra}"
    );
    parse(&src, "sim_hull.toml")
}

/// A weak thruster 1 (60 % of the command) and a steady current of 0.1 m/s
/// towards 0.5 rad, as `asv diagnose` writes them: force terms through the
/// relative velocity, the current as runtime parameters with their defaults.
const WEAK_THRUSTER_IN_A_CURRENT: &str = r#"
[parameters]
current_speed = { default = 0.1 }
current_direction = { default = 0.5 }

[[vehicle.force]]
axis = "surge"
expr = "1 * ((0.6 * (f1)) - f1)"
[[vehicle.force]]
axis = "yaw"
expr = "0.225 * ((0.6 * (f1)) - f1)"
[[vehicle.force]]
axis = "surge"
expr = "(24 * (v - current_speed * sin(current_direction - psi)) * r - 6 * (u - current_speed * cos(current_direction - psi))) - (24 * v * r - 6 * u)"
[[vehicle.force]]
axis = "sway"
expr = "(-12 * (u - current_speed * cos(current_direction - psi)) * r - 8 * (v - current_speed * sin(current_direction - psi))) - (-12 * u * r - 8 * v)"
[[vehicle.force]]
axis = "yaw"
expr = "(12 * (u - current_speed * cos(current_direction - psi)) * (v - current_speed * sin(current_direction - psi)) - 24 * (u - current_speed * cos(current_direction - psi)) * (v - current_speed * sin(current_direction - psi))) - (12 * u * v - 24 * u * v)"
"#;

fn calm() -> Scenario {
    let mut s = Scenario::paper();
    s.waves.enabled = false;
    s.wind.enabled = false;
    s.current.enabled = false;
    s.noise.enabled = false;
    s
}

/// Largest velocity error after one period of the simulator from the
/// reference state at `t_j` under `u(j)`, against the reference at `t_{j+1}`.
fn worst_step_error(scenario: &Scenario, path: &Sinusoid, points: &[usize], u: impl Fn(usize) -> [f64; 4]) -> f64 {
    let dt = scenario.simulation.dt;
    let mut worst = 0.0f64;
    for &j in points {
        let t = j as f64 * dt;
        let mut world = Simulator::new(scenario, path.state(t));
        world.step(&u(j));
        let (q, r) = (world.state(), path.state(t + dt));
        for i in 3..6 {
            worst = worst.max((q[i] - r[i]).abs());
        }
    }
    worst
}

/// With the weak thruster and the current in the spec, the model feedforward
/// holds the simulated vessel (which has them as truth, with its own
/// relative-velocity hull and ten RK4 substeps) on the path: after one period
/// from the reference state its velocities are the reference's to 2e-4. The
/// Table I form, which ignores force terms and parameters, misses by far more.
#[test]
fn model_feedforward_keeps_the_true_vessel_on_the_path() {
    let spec = sim_hull(WEAK_THRUSTER_IN_A_CURRENT);
    let mut truth = calm();
    truth.vessel.actuators.efficiency = [0.6, 1.0, 1.0, 1.0].into();
    truth.current.enabled = true;
    truth.current.mean = 0.1;
    truth.current.noise = 0.0;
    truth.current.direction = 0.5;
    let mut ctl = GenericController::new(&spec).unwrap();
    // The parameters reach the controller with the spec's defaults.
    assert_eq!(ctl.parameter("current_speed"), Some(0.1));
    assert_eq!(ctl.parameter("current_direction"), Some(0.5));
    assert_eq!(ctl.parameter("wind_speed"), None);
    let path = Sinusoid::new(truth.reference.clone(), 40.0);
    let count = 300;
    let ff = model_feedforward(&mut ctl, &spec, &path, count).unwrap();
    assert_eq!(ff.len(), count * 4);
    let points: Vec<usize> = (0..count).step_by(7).collect();
    let model = worst_step_error(&truth, &path, &points, |j| std::array::from_fn(|k| ff[j * 4 + k]));
    let table_i = worst_step_error(&truth, &path, &points, |j| {
        let f = feedforward(&spec, &path, j as f64 * 0.1 + 0.05);
        std::array::from_fn(|k| f[k])
    });
    assert!(model < 2e-4, "model feedforward: velocity error {model} after one period");
    assert!(table_i > 20.0 * model, "Table I form: {table_i}, model: {model}");
}

/// On the Table I form (no force terms, no parameters, no residual) the
/// discrete equilibrium is the continuous inverse dynamics at the period's
/// midpoint up to the second-order terms of one step (below 0.1 mN here), and the
/// generated solver's model gives the generic solver's feedforward.
#[test]
fn on_the_table_i_form_it_is_the_inverse_dynamics() {
    let spec = nominal_spec();
    let path = Sinusoid::new(calm().reference.clone(), 60.0);
    let count = 500;
    let settings = runtime::Settings::for_model::<Nominal>();
    let mut generated = Generated::<Nominal>::new(settings, "generated".into()).unwrap();
    let mut generic = GenericController::new(&spec).unwrap();
    let a = model_feedforward(&mut generated, &spec, &path, count).unwrap();
    let b = model_feedforward(&mut generic, &spec, &path, count).unwrap();
    let (mut worst_impl, mut worst_mid, mut largest) = (0.0f64, 0.0f64, 0.0f64);
    for j in 0..count {
        let mid = feedforward(&spec, &path, (j as f64 + 0.5) * spec.dt);
        for k in 0..4 {
            worst_impl = worst_impl.max((a[j * 4 + k] - b[j * 4 + k]).abs());
            worst_mid = worst_mid.max((a[j * 4 + k] - mid[k]).abs());
            largest = largest.max(mid[k].abs());
        }
    }
    assert!(worst_impl < 1e-9, "generated against generic: {worst_impl} N");
    assert!(worst_mid < 1e-4 && largest > 0.3, "midpoint inverse dynamics: {worst_mid} N (thrusts up to {largest} N)");
}

/// The compensation's prediction against the simulator with a 0.3 s delay,
/// alone and with a 0.2 s lag: after random commands, the state `lead` periods
/// ahead (the last command held, as the predictor assumes) is predicted
/// through the controller's model, while the measured state is decimetres off.
/// With the delay alone the prediction is exact up to the model's one RK4 step
/// per period against the simulator's ten (1e-5). With the lag, the model
/// takes each period's mean thrust while the true thrust moves within the
/// period: the velocities are right to first order, the positions and heading
/// miss by the thrust's first moment over the period, about a millimetre after
/// five periods here (bound 2e-3).
#[test]
fn prediction_through_the_model_matches_the_simulator() {
    for (lag, lead, bound) in [(0.0, 3, 1e-5), (0.2, 5, 2e-3)] {
        let spec = sim_hull(&format!(
            "[parameters]\ninput_delay = {{ default = 0.3 }}\nactuator_lag = {{ default = {lag} }}\n"
        ));
        let mut truth = calm();
        truth.vessel.actuators.delay = 0.3.into();
        truth.vessel.actuators.lag = lag.into();
        let inner = Box::new(GenericController::new(&spec).unwrap());
        let mut c = Compensated::new(inner, &spec).unwrap();
        assert_eq!(c.reference_lead(), lead);
        assert_eq!((c.predictor().delay(), c.predictor().lag()), (0.3, lag));
        let q0 = [0.0, 0.0, 0.3, 0.2, 0.0, 0.0];
        let mut world = Simulator::new(&truth, q0);
        c.initialize(&q0).unwrap();
        let commands: Vec<[f64; 4]> = (0..30)
            .map(|k| {
                let s = k as f64 * 0.7;
                [2.0 * s.sin(), 1.5 * (1.3 * s).cos(), -1.0 + s.sin(), 3.0 * (0.5 * s).sin()]
            })
            .collect();
        for f in &commands {
            let x = world.state();
            c.applied(&x, f);
            world.step(f);
        }
        // The step plans from the predicted state; any reference will do to see it.
        let x_hat = world.state();
        let (x_ref, u_ref) = (vec![0.0; 41 * 6], vec![0.0; 40 * 4]);
        let mut f = [0.0; 4];
        c.step(&x_ref, &u_ref, &x_hat, &mut f).unwrap();
        let predicted = c.planned_from().to_vec();
        for _ in 0..lead {
            world.step(&commands[29]);
        }
        let actual = world.state();
        let err = |a: &[f64], b: &[f64], r: std::ops::Range<usize>| r.map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
        let (pos, vel) = (err(&predicted, &actual, 0..3), err(&predicted, &actual, 3..6));
        let (pos0, vel0) = (err(&x_hat, &actual, 0..3), err(&x_hat, &actual, 3..6));
        let report = format!("lag {lag}: predicted {pos} m or rad, {vel} m/s; measured {pos0}, {vel0}");
        assert!(pos < bound && vel < bound, "{report}");
        assert!(pos0 > 0.1, "{report}");
    }
}

/// A controller that does not expose its model.
struct Opaque;

impl Controller for Opaque {
    fn name(&self) -> String {
        "opaque".into()
    }
    fn initialize(&mut self, _q0: &[f64]) -> Result<(), Error> {
        Ok(())
    }
    fn step(&mut self, _x_ref: &[f64], _u_ref: &[f64], _x_hat: &[f64], f: &mut [f64]) -> Result<(), Error> {
        f.fill(0.0);
        Ok(())
    }
    fn applied(&mut self, _x_hat: &[f64], _f: &[f64]) {}
    fn status(&self) -> Status {
        Status::default()
    }
}

/// Clear errors: a delay to compensate with a controller that cannot predict,
/// a negative lag, a model feedforward without a model. Without delay and lag
/// the wrapper changes nothing.
#[test]
fn compensation_refuses_what_it_cannot_do() {
    let spec = sim_hull("[parameters]\ninput_delay = { default = 0.2 }\n");
    let e = Compensated::new(Box::new(Opaque), &spec).err().unwrap();
    let text = e.to_string();
    assert!(matches!(e, Error::Mismatch(_)), "{e:?}");
    assert!(text.contains("input_delay = 0.2 s") && text.contains("does not expose its model"), "{e}");
    let bad = sim_hull("[parameters]\nactuator_lag = { default = -0.1 }\n");
    let e = Compensated::new(Box::new(GenericController::new(&bad).unwrap()), &bad).err().unwrap();
    assert!(matches!(e, Error::Setting { .. }) && e.to_string().contains("actuator_lag = -0.1"), "{e}");
    let none = sim_hull("");
    let c = Compensated::new(Box::new(Opaque), &none).unwrap();
    assert_eq!((c.reference_lead(), c.name()), (0, "opaque".to_string()));
    let path = Sinusoid::new(calm().reference.clone(), 10.0);
    let e = model_feedforward(&mut Opaque, &none, &path, 5).unwrap_err();
    assert!(matches!(e, Error::Unsupported { missing: Missing::Model, .. }), "{e:?}");
    assert!(e.to_string().contains("does not expose its prediction model"), "{e}");
}
