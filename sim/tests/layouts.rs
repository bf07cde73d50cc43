//! Any thruster layout in the truth simulator: `B` from places and angles
//! against the moment of a force computed as a cross product, the
//! pseudo-inverse against the four Moore-Penrose conditions, the null-space
//! dither against `B f`, a twin-propeller boat against its analytic steady
//! states, the per-thruster actuator keys, and the paper's layout written as a
//! layout or a matrix against the default, bit for bit.

use rand::{Rng, SeedableRng};
use sim::allocation::{self, ThrustMatrix};
use sim::excitation::{Excitation, Kind};
use sim::reference::Sinusoid;
use sim::scenario::{Scenario, Simulator};
use sim::vessel::{Environment, Vessel};

fn rng(seed: u64) -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(seed)
}

/// `B x` for a command `x` of K numbers.
fn apply(b: &ThrustMatrix, x: &[f64]) -> [f64; 3] {
    std::array::from_fn(|i| b[i].iter().zip(x).map(|(a, x)| a * x).sum())
}

/// `a b` of a 3 x K and a K x 3 matrix (rows of columns), and the like: plain loops.
fn matmul(a: &[Vec<f64>], b: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let (n, m, p) = (a.len(), b.len(), b[0].len());
    (0..n).map(|i| (0..p).map(|j| (0..m).map(|k| a[i][k] * b[k][j]).sum()).collect()).collect()
}

fn close(a: &[Vec<f64>], b: &[Vec<f64>], tol: f64) -> bool {
    a.iter().flatten().zip(b.iter().flatten()).all(|(x, y)| (x - y).abs() <= tol)
}

fn transpose(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
    (0..a[0].len()).map(|j| a.iter().map(|row| row[j]).collect()).collect()
}

/// Column k of B from the thruster's place and direction in 3-D: the force
/// `F = (cos a, sin a, 0)` and its moment about the origin `(r x F)_z`.
#[test]
fn layout_columns_are_the_force_and_its_moment_for_random_places() {
    let mut r = rng(23);
    for _ in 0..200 {
        let k = r.random_range(1..9);
        let places: Vec<(f64, f64, f64)> = (0..k)
            .map(|_| (r.random_range(-2.0..2.0), r.random_range(-1.0..1.0), r.random_range(-360.0..360.0)))
            .collect();
        let b = allocation::layout_matrix(&places);
        assert!(b.iter().all(|row| row.len() == k));
        for (j, &(x, y, deg)) in places.iter().enumerate() {
            let a = deg * std::f64::consts::PI / 180.0;
            let (rv, fv) = ([x, y, 0.0], [a.cos(), a.sin(), 0.0]);
            let cross = [rv[1] * fv[2] - rv[2] * fv[1], rv[2] * fv[0] - rv[0] * fv[2], rv[0] * fv[1] - rv[1] * fv[0]];
            let expected = [fv[0], fv[1], cross[2]];
            for i in 0..3 {
                assert!((b[i][j] - expected[i]).abs() < 1e-12, "B[{i}][{j}] = {} vs {}", b[i][j], expected[i]);
            }
            // Sliding a thruster along its line of action changes nothing.
            let s = r.random_range(-1.0..1.0);
            let slid = allocation::layout_column(x + s * fv[0], y + s * fv[1], deg);
            assert!((slid[2] - b[2][j]).abs() < 1e-12);
        }
    }
    // Right angles are exact: the paper's layout by place is eq. 2, bit for bit.
    let paper =
        allocation::layout_matrix(&[(0.0, -0.225, 0.0), (0.0, 0.225, 0.0), (0.45, 0.0, 90.0), (-0.45, 0.0, 90.0)]);
    let eq2 = sim::vessel::thrust_matrix(0.45, 0.90).map(|r| r.to_vec());
    assert_eq!(
        paper.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(),
        eq2.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(allocation::layout_column(0.0, 1.0, -90.0), [0.0, -1.0, 0.0]);
    assert_eq!(allocation::layout_column(0.0, 1.0, 540.0), [-1.0, 0.0, 1.0]);
}

/// A random 3 x K matrix of rank `rank`: a product of random 3 x rank and rank x K factors.
fn random_matrix(r: &mut rand::rngs::StdRng, k: usize, rank: usize) -> ThrustMatrix {
    let left: Vec<Vec<f64>> = (0..3).map(|_| (0..rank).map(|_| r.random_range(-1.0..1.0)).collect()).collect();
    let right: Vec<Vec<f64>> = (0..rank).map(|_| (0..k).map(|_| r.random_range(-1.0..1.0)).collect()).collect();
    let m = matmul(&left, &right);
    std::array::from_fn(|i| m[i].clone())
}

/// The Moore-Penrose conditions define the pseudo-inverse uniquely:
/// `B B+ B = B`, `B+ B B+ = B+`, and `B B+`, `B+ B` symmetric.
#[test]
fn pseudo_inverse_meets_the_moore_penrose_conditions_at_every_rank() {
    let mut r = rng(35);
    for case in 0..300 {
        let k = r.random_range(1..9);
        let rank = r.random_range(1..=k.min(3));
        let b = random_matrix(&mut r, k, rank);
        assert_eq!(allocation::rank(&b), rank, "case {case}: {b:?}");
        let p: Vec<Vec<f64>> = allocation::pseudo_inverse(&b).iter().map(|row| row.to_vec()).collect();
        let bm: Vec<Vec<f64>> = b.to_vec();
        let (bp, pb) = (matmul(&bm, &p), matmul(&p, &bm));
        let scale = bm.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(close(&matmul(&bp, &bm), &bm, 1e-9 * scale), "case {case}: B B+ B != B (rank {rank}, K {k})");
        let pscale = p.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(close(&matmul(&pb, &p), &p, 1e-9 * pscale.max(1.0)), "case {case}: B+ B B+ != B+");
        assert!(close(&bp, &transpose(&bp), 1e-9) && close(&pb, &transpose(&pb), 1e-9), "case {case}: not symmetric");
        // The null-space projector: B P = 0 and P P = P.
        let proj = allocation::null_space_projector(&b);
        assert!(close(&matmul(&bm, &proj), &vec![vec![0.0; k]; 3], 1e-9 * scale.max(1.0)));
        assert!(close(&matmul(&proj, &proj), &proj, 1e-9));
        // Least squares: no command gets closer to tau than B+ tau.
        let tau: [f64; 3] = std::array::from_fn(|_| r.random_range(-5.0..5.0));
        let f = allocation::allocate(&b, &tau);
        let miss = |f: &[f64]| apply(&b, f).iter().zip(&tau).map(|(a, t)| (a - t).powi(2)).sum::<f64>();
        for _ in 0..5 {
            let g: Vec<f64> = f.iter().map(|v| v + r.random_range(-0.1..0.1)).collect();
            assert!(miss(&g) >= miss(&f) - 1e-9, "case {case}: a perturbed command fits better");
        }
    }
    // The twin-propeller boat: no sway, and the sway part of tau dropped.
    let twin: ThrustMatrix = [vec![1.0, 1.0], vec![0.0, 0.0], vec![0.4, -0.4]];
    assert_eq!(allocation::rank(&twin), 2);
    assert!(!allocation::has_sway_authority(&twin));
    assert!(allocation::has_sway_authority(&sim::vessel::thrust_matrix(0.45, 0.9).map(|r| r.to_vec())));
    let f = allocation::allocate(&twin, &[2.0, 5.0, 0.4]);
    // By hand: f1 + f2 = 2, 0.4 (f1 - f2) = 0.4 -> f1 = 1.5, f2 = 0.5.
    assert!((f[0] - 1.5).abs() < 1e-12 && (f[1] - 0.5).abs() < 1e-12, "{f:?}");
}

/// The null-space dither moves the thrusters (K = 6 > rank 3) without changing
/// the body force: `B f` of the dithered excitation is that of the plain one.
#[test]
fn null_space_dither_leaves_the_body_force_unchanged() {
    let mut r = rng(6);
    let b = random_matrix(&mut r, 6, 3);
    let plain = Excitation::new(Kind::WALK, &b, 1e9, 4);
    let mut dithered = plain.clone().with_null_dither(&b, 1.0, 2.0, 99);
    let mut plain = plain;
    let mut moved = 0.0f64;
    for _ in 0..500 {
        let (f, g) = (plain.next(0.1), dithered.next(0.1));
        let (bf, bg) = (apply(&b, &f), apply(&b, &g));
        for i in 0..3 {
            assert!((bf[i] - bg[i]).abs() < 1e-9 * (1.0 + bf[i].abs()), "{bf:?} vs {bg:?}");
        }
        moved = moved.max(f.iter().zip(&g).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
    }
    assert!(moved > 0.5, "the dither barely moves the thrusters: {moved} N");
    // Without redundancy there is nothing to dither.
    let square = random_matrix(&mut r, 3, 3);
    let mut ex = Excitation::new(Kind::WALK, &square, 1e9, 4).with_null_dither(&square, 1.0, 2.0, 99);
    let mut base = Excitation::new(Kind::WALK, &square, 1e9, 4);
    for _ in 0..50 {
        for (a, b) in ex.next(0.1).iter().zip(base.next(0.1)) {
            assert!((a - b).abs() < 1e-9);
        }
    }
}

const CALM: &str = "[waves]\nenabled = false\n[wind]\nenabled = false\n[current]\nenabled = false\n";

/// The twin-propeller boat of the brief: propellers at y = -0.4 (f1) and +0.4
/// (f2), both pointing forward.
fn twin(extra: &str) -> Scenario {
    let src = format!(
        "{CALM}[vessel.thrusters]\nlayout = [{{ x = 0.0, y = -0.4, angle_deg = 0.0 }}, {{ x = 0.0, y = 0.4, angle_deg = 0.0 }}]\n{extra}"
    );
    Scenario::parse(&src, "twin.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn settle(s: &Scenario, command: &[f64], seconds: f64) -> Simulator {
    let mut w = Simulator::new(s, [0.0; 6]);
    for _ in 0..(seconds / s.simulation.dt).round() as usize {
        w.step(command);
    }
    w
}

/// Equal thrusts go straight at `u = 2 f / d_u`; opposite thrusts spin in place
/// at `r = N / d_r` with `N = 0.4 (f1 - f2)`; and both together reach the
/// steady turn of eq. 5 solved by hand (the Coriolis terms couple the axes).
#[test]
fn a_twin_propeller_boat_goes_straight_spins_and_turns_as_eq_5_says() {
    let s = twin("");
    assert_eq!(s.vessel.nu(), 2);
    let (m, d) = (s.vessel.mass, s.vessel.damping);
    let w = settle(&s, &[1.5, 1.5], 80.0);
    let q = w.state();
    assert!((q[3] - 2.0 * 1.5 / d[0]).abs() < 1e-9, "u = {}", q[3]);
    assert!(q[1].abs() < 1e-12 && q[2].abs() < 1e-12 && q[4].abs() < 1e-12 && q[5].abs() < 1e-12, "{q:?}");
    // d_r = 1.35 with m_33 = 1.5: time constant 1.1 s.
    let w = settle(&s, &[0.3, -0.3], 60.0);
    let q = w.state();
    assert!((q[5] - 0.4 * 0.6 / d[2]).abs() < 1e-9, "r = {}", q[5]);
    assert!(q[3].abs() < 1e-12 && q[4].abs() < 1e-12, "{q:?}");
    // The steady turn: with nu = (u, v, r) constant, eq. 5 reads
    //   X: -m22 v r + d11 u = f1 + f2,  Y: m11 u r + d22 v = 0,  N: (m22 - m11) u v + d33 r = 0.4 (f1 - f2).
    // Y gives v = -m11 u r / d22; then X gives u(r) = (f1 + f2) / (d11 + m11 m22 r^2 / d22), and N
    // is one equation in r, g(r) = r (d33 - (m22 - m11) m11 u(r)^2 / d22) - 0.4 (f1 - f2) = 0,
    // solved by bisection. (At this speed the Munk moment outweighs the yaw damping for small r,
    // so the turn settles well above the 0.12 rad/s the yaw damping alone would give.)
    let (f1, f2) = (1.2, 0.8);
    let speed = |r: f64| (f1 + f2) / (d[0] + m[0][0] * m[1][1] * r * r / d[1]);
    let g = |r: f64| r * (d[2] - (m[1][1] - m[0][0]) * m[0][0] * speed(r).powi(2) / d[1]) - 0.4 * (f1 - f2);
    let (mut lo, mut hi) = (0.0, 1.0);
    assert!(g(lo) < 0.0 && g(hi) > 0.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if g(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let r = 0.5 * (lo + hi);
    let u = speed(r);
    let v = -m[0][0] * u * r / d[1];
    let q = settle(&s, &[f1, f2], 120.0).state();
    for (got, want, what) in [(q[3], u, "u"), (q[4], v, "v"), (q[5], r, "r")] {
        assert!((got - want).abs() < 1e-7, "{what}: {got} vs {want} (steady turn by hand)");
    }
    assert!(v.abs() > 1e-3, "the turn slips sideways: v = {v}");
}

/// Each per-thruster key, as an array on the twin: efficiency, the asymmetric
/// limits, a lag on one thruster only and a delay on one thruster only; a scalar
/// and an array of equal values give the same run.
#[test]
fn per_thruster_actuator_keys_act_on_their_own_thruster() {
    let s = twin("[vessel.actuators]\nefficiency = [1.0, 0.5]\nthrust_max = [2.0, 1.0]\nthrust_min = -1.5\n");
    let mut w = Simulator::new(&s, [0.0; 6]);
    for (command, expected) in [([1.0, 1.0], [1.0, 0.5]), ([5.0, 5.0], [2.0, 1.0]), ([-4.0, -2.0], [-1.5, -1.0])] {
        w.step(&command);
        assert_eq!(w.vessel.thrust, expected, "command {command:?}");
    }
    // A lag on f2 only: f1 instantaneous, f2 at 1 - e^-1 of the step after one time constant.
    let s = twin("[vessel.actuators]\nlag = [0.0, 0.2]\n");
    let mut v = Vessel::new(s.vessel.clone(), [0.0; 6]).unwrap();
    for _ in 0..20 {
        v.substep(&[2.0, 2.0], &Environment::default(), 0.01);
    }
    assert_eq!(v.thrust[0], 2.0);
    assert!((v.thrust[1] - 2.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-6, "{:?}", v.thrust);
    // A delay on f1 only: 0.3 s of nothing on f1, f2 at once.
    let s = twin("[vessel.actuators]\ndelay = [0.3, 0.0]\n");
    let mut v = Vessel::new(s.vessel.clone(), [0.0; 6]).unwrap();
    for _ in 0..30 {
        v.substep(&[2.0, 1.0], &Environment::default(), 0.01);
        assert_eq!(v.thrust, [0.0, 1.0]);
    }
    v.substep(&[2.0, 1.0], &Environment::default(), 0.01);
    assert_eq!(v.thrust, [2.0, 1.0]);
    // Scalar against an array of equal values: the same run, bit for bit.
    let a = twin(
        "[noise]\nenabled = true\n[vessel.actuators]\nlag = 0.15\ndelay = 0.2\ndeadzone = 0.1\nreverse_ratio = 0.7\n",
    );
    let b = twin(
        "[noise]\nenabled = true\n[vessel.actuators]\nlag = [0.15, 0.15]\ndelay = [0.2, 0.2]\ndeadzone = [0.1, 0.1]\nreverse_ratio = [0.7, 0.7]\n",
    );
    assert_eq!(trajectory(&a, &drive2), trajectory(&b, &drive2));
}

/// Wandering commands for two thrusters.
fn drive2(k: usize, _: &[f64; 6]) -> Vec<f64> {
    let t = k as f64 * 0.1;
    vec![1.0 + (0.3 * t).sin(), 1.0 - 1.5 * (0.2 * t).cos()]
}

/// The paper's PD tracker on the measurements, allocated by hand to its four thrusters.
fn pd4(k: usize, m: &[f64; 6]) -> Vec<f64> {
    static PATH: std::sync::OnceLock<Sinusoid> = std::sync::OnceLock::new();
    let r = PATH.get_or_init(|| Sinusoid::new(Default::default(), 61.0)).state(k as f64 * 0.1);
    let (sn, cs) = m[2].sin_cos();
    let (ex, ey) = (r[0] - m[0], r[1] - m[1]);
    let (ebx, eby) = (cs * ex + sn * ey, -sn * ex + cs * ey);
    let fx = 8.0 * ebx + 6.0 * (r[3] - m[3]);
    let fy = 8.0 * eby - 6.0 * m[4];
    let n = 4.0 * sim::metrics::wrap(r[2] - m[2]) + 2.0 * (r[5] - m[5]);
    [fx / 2.0 + n, fx / 2.0 - n, fy / 2.0 + n, fy / 2.0 - n].map(|f: f64| f.clamp(-6.0, 6.0)).to_vec()
}

/// The bits of every measured and true state of 60 s of `s` under `drive`.
fn trajectory(s: &Scenario, drive: &dyn Fn(usize, &[f64; 6]) -> Vec<f64>) -> Vec<u64> {
    let path = Sinusoid::new(s.reference.clone(), 61.0);
    let mut w = Simulator::new(s, Simulator::start(s, path.state(0.0)));
    let mut bits = Vec::new();
    for k in 0..600 {
        let m = w.measure();
        w.step(&drive(k, &m));
        bits.extend(m.iter().chain(&w.state()).map(|v| v.to_bits()));
    }
    bits
}

/// The paper's four thrusters written as a `layout` or as a `matrix` run the
/// default scenario's trajectories bit for bit, with every disturbance, the
/// noise and the actuator effects on.
#[test]
fn the_paper_layout_written_out_is_the_default_bit_for_bit() {
    let effects = "[noise]\nenabled = true\n[vessel.actuators]\nlag = 0.12\ndelay = 0.2\ndeadzone = 0.2\n\
                   efficiency = [1.0, 0.8, 1.0, 0.9]\nreverse_ratio = 0.7\nsaturation = 5.0\n";
    let layout = "[vessel.thrusters]\nlayout = [\n  { x = 0.0, y = -0.225, angle_deg = 0.0 },\n  \
                  { x = 0.0, y = 0.225, angle_deg = 0.0 },\n  { x = 0.45, y = 0.0, angle_deg = 90.0 },\n  \
                  { x = -0.45, y = 0.0, angle_deg = 90.0 },\n]\n";
    let matrix = "[vessel.thrusters]\nmatrix = [[1, 1, 0, 0], [0, 0, 1, 1], [0.225, -0.225, 0.45, -0.45]]\n";
    for base in ["", effects] {
        let default = Scenario::parse(base, "default.toml").unwrap();
        let expected = trajectory(&default, &pd4);
        for written in [layout, matrix] {
            let s = Scenario::parse(&format!("{base}{written}"), "written.toml").unwrap();
            assert_eq!(s.vessel.nu(), 4);
            assert!(trajectory(&s, &pd4) == expected, "{written} differs from the default with {base:?}");
        }
    }
}

/// Bad layouts and per-thruster arrays are located errors at their key's line.
#[test]
fn bad_layouts_and_arrays_are_located() {
    let cases = [
        ("[vessel.thrusters]\nmatrix = [[1.0, 1.0], [0.0, 0.0]]\n", 2, "must be 3 rows"),
        ("[vessel.thrusters]\nmatrix = [[1.0, 1.0], [0.0], [0.4, -0.4]]\n", 2, "lengths [2, 1, 2]"),
        ("[vessel.thrusters]\nmatrix = [[1.0, nan], [0.0, 0.0], [0.4, -0.4]]\n", 2, "finite"),
        ("[vessel.thrusters]\nmatrix = [[], [], []]\n", 2, "between 1 and 64"),
        ("[vessel.thrusters]\nmatrix = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]\n", 2, "rank 0"),
        ("[vessel.thrusters]\nlayout = []\n", 2, "between 1 and 64"),
        ("[vessel.thrusters]\n\nlayout = [{ x = 0.0, y = inf, angle_deg = 0.0 }]\n", 3, "layout[0] must have finite"),
        ("[vessel.thrusters]\n", 1, "exactly one of"),
        (
            "[vessel.thrusters]\nmatrix = [[1.0], [0.0], [0.0]]\nlayout = [{ x = 0.0, y = 0.0, angle_deg = 0.0 }]\n",
            1,
            "exactly one of",
        ),
        ("[vessel]\nb = 0.7\n[vessel.thrusters]\nmatrix = [[1.0], [0.0], [0.0]]\n", 2, "vessel.b places the paper's"),
        (
            "[vessel.thrusters]\nmatrix = [[1.0, 1.0], [0.0, 0.0], [0.4, -0.4]]\n[vessel.actuators]\nlag = 0.1\nefficiency = [1.0, 1.0, 1.0]\n",
            5,
            "efficiency has 3 values but the vessel has 2 thrusters",
        ),
        ("[vessel.actuators]\n\nreverse_ratio = [1.0, 0.7]\n", 3, "reverse_ratio has 2 values but the vessel has 4"),
        ("[vessel.actuators]\nthrust_min = 0.5\n", 2, "thrust_min must be <= 0"),
        ("[vessel.actuators]\nthrust_max = [1.0, 1.0, nan, 1.0]\n", 2, "every value of vessel.actuators.thrust_max"),
        ("[vessel.actuators]\nlag = -0.1\n", 2, "lag must be finite and >= 0"),
        ("[vessel.actuators]\nsaturation = [1.0, true]\n", 2, "invalid type"),
    ];
    for (src, line, what) in cases {
        let e = Scenario::parse(src, "s.toml").unwrap_err().to_string();
        assert!(e.starts_with(&format!("s.toml:{line}:")) && e.contains(what), "{src}\n-> {e}");
    }
    // A [[change]] efficiency must fit the layout too; a scalar always does.
    let twin = "[vessel.thrusters]\nmatrix = [[1.0, 1.0], [0.0, 0.0], [0.4, -0.4]]\n";
    let e = Scenario::parse(&format!("{twin}[[change]]\nat = 5.0\nefficiency = [1.0, 0.6, 1.0, 1.0]\n"), "c.toml")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("c.toml:3:") && e.contains("or 2 (the vessel's thrusters)"), "{e}");
    let s = Scenario::parse(&format!("{twin}[[change]]\nat = 5.0\nefficiency = 0.6\n"), "c.toml").unwrap();
    let mut w = Simulator::new(&s, [0.0; 6]);
    for _ in 0..60 {
        w.step(&[1.0, 2.0]);
    }
    assert_eq!(w.vessel.thrust, [0.6, 1.2]);
}

/// The reference's heading is the path's tangent (so an underactuated vessel
/// can follow it), and its feedforward on the twin allocates the surge force
/// and yaw moment of the inverse dynamics exactly, dropping only the sway force.
#[test]
fn the_reference_heads_along_the_path_and_its_feedforward_fits_any_layout() {
    let path = Sinusoid::new(Default::default(), 60.0);
    let (mass, damping) = ([[18.0, 0.0, 0.0], [0.0, 36.0, 0.0], [0.0, 0.0, 2.25]], [4.0, 5.33, 0.9]);
    let twin: ThrustMatrix = [vec![1.0, 1.0], vec![0.0, 0.0], vec![0.4, -0.4]];
    let paper = sim::vessel::thrust_matrix(0.45, 0.9).map(|r| r.to_vec());
    for i in 1..500 {
        let t = i as f64 * 0.1;
        let (a, b) = (path.state(t - 1e-4), path.state(t + 1e-4));
        let tangent = (b[1] - a[1]).atan2(b[0] - a[0]);
        assert!((path.state(t)[2] - tangent).abs() < 1e-6, "t = {t}");
        // The body force the path needs, by hand: M nu_dot + C(nu) nu + D nu with v = 0.
        let (nu, nu_dot) = path.body_motion(t);
        let tau = [
            mass[0][0] * nu_dot[0] + damping[0] * nu[0],
            mass[1][1] * nu_dot[1] + mass[0][0] * nu[0] * nu[2] + damping[1] * nu[1],
            mass[2][2] * nu_dot[2] + damping[2] * nu[2],
        ];
        let got = apply(&twin, &path.feedforward(t, &mass, &damping, &[0.0; 3], &twin));
        assert!(
            (got[0] - tau[0]).abs() < 1e-9 && (got[2] - tau[2]).abs() < 1e-9 && got[1] == 0.0,
            "{got:?} vs {tau:?}"
        );
        let got = apply(&paper, &path.feedforward(t, &mass, &damping, &[0.0; 3], &paper));
        assert!(got.iter().zip(&tau).all(|(g, w)| (g - w).abs() < 1e-9), "{got:?} vs {tau:?}");
    }
}

/// The identification campaign on the twin: its crew allocates through the
/// twin's own B, so the log has two command columns, within the bound, and the
/// excitation and the tracking both move the boat.
#[test]
fn a_campaign_records_any_layout() {
    let s = twin("");
    let c = sim::campaign::Campaign { excitation: 20.0, tracking: 20.0, ..Default::default() };
    let rec = sim::campaign::record(&s, &c);
    assert_eq!((rec.nu(), rec.samples.len()), (2, 400));
    assert!(rec.samples.iter().all(|x| x.f.iter().all(|f| f.abs() <= 6.0)));
    let fastest = rec.samples.iter().map(|x| x.q[3].abs()).fold(0.0, f64::max);
    assert!(fastest > 0.1, "max |u| = {fastest}");
    // Differential thrust (a yaw moment) is in the log, not only a common surge.
    assert!(rec.samples.iter().any(|x| (x.f[0] - x.f[1]).abs() > 0.5));
}
