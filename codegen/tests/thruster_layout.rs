//! `[vehicle.thrusters] layout` and the default input weights: B follows from
//! each thruster's place and direction as the moment of a force about the
//! origin, and an omitted `[cost] input` scales the paper's weight by each
//! thruster's range.

use codegen::spec::ThrusterLayout;
use codegen::Spec;

/// splitmix64: random draws without a dev-dependency (codegen has none).
struct Draws(u64);

impl Draws {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        lo + (hi - lo) * (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

const BASE: &str = include_str!("../../asv.toml");
const PAPER_THRUSTERS: &str = "a = 0.45   # distance between the transverse thrusters, m (eq. 2)\nb = 0.90   # distance between the longitudinal thrusters, m (eq. 2)\n";

fn with_thrusters(table: &str) -> String {
    assert_eq!(BASE.matches(PAPER_THRUSTERS).count(), 1);
    BASE.replacen(PAPER_THRUSTERS, table, 1)
}

/// The paper's four thrusters written by place: the surge pair at y = -/+ a/2
/// pointing forward, the sway pair at x = +/- b/2 pointing to starboard. B must be
/// eq. 2's.
#[test]
fn the_paper_layout_by_place_is_eq_2() {
    let placed = with_thrusters(
        "layout = [\n  { x = 0.0, y = -0.225, angle_deg = 0.0 },\n  { x = 0.0, y = 0.225, angle_deg = 0.0 },\n  \
         { x = 0.45, y = 0.0, angle_deg = 90.0 },\n  { x = -0.45, y = 0.0, angle_deg = 90.0 },\n]\n",
    );
    let paper = Spec::parse(BASE, "asv.toml").unwrap();
    let spec = Spec::parse(&placed, "placed.toml").unwrap_or_else(|e| panic!("{}", e.render()));
    assert!(matches!(spec.thruster_layout, ThrusterLayout::Placed(ref p) if p.len() == 4));
    for i in 0..3 {
        for k in 0..4 {
            assert!(
                (spec.thrust_matrix[i][k] - paper.thrust_matrix[i][k]).abs() < 1e-15,
                "B[{i}][{k}] = {} vs eq. 2's {}",
                spec.thrust_matrix[i][k],
                paper.thrust_matrix[i][k]
            );
        }
    }
}

/// Random places and directions: each column is the planar force and the z
/// component of r x F (z down, yaw positive to starboard), computed here from the
/// 3-D cross product.
#[test]
fn random_layouts_give_the_force_and_its_moment() {
    let mut rng = Draws(0x1a7e);
    for _ in 0..20 {
        let k = 1 + (rng.uniform(0.0, 8.0) as usize).min(7);
        let places: Vec<[f64; 3]> =
            (0..k).map(|_| [rng.uniform(-3.0, 3.0), rng.uniform(-2.0, 2.0), rng.uniform(-180.0, 180.0)]).collect();
        let entries: Vec<String> =
            places.iter().map(|p| format!("{{ x = {:e}, y = {:e}, angle_deg = {:e} }}", p[0], p[1], p[2])).collect();
        let src = with_thrusters(&format!("layout = [{}]\n", entries.join(", ")))
            .replace("input = [1.0, 1.0, 1.0, 1.0]", &format!("input = [{}]", vec!["1.0"; k].join(", ")))
            .replace("lower = [-6.0, -6.0, -6.0, -6.0]", &format!("lower = [{}]", vec!["-6.0"; k].join(", ")))
            .replace("upper = [6.0, 6.0, 6.0, 6.0]", &format!("upper = [{}]", vec!["6.0"; k].join(", ")))
            .replace(
                "features = [\"u\", \"v\", \"r\", \"f1\", \"f2\", \"f3\", \"f4\"]",
                "features = [\"u\", \"v\", \"r\"]",
            )
            // asv.toml's `newest` names thrusts this spec's features no longer have.
            .replace("newest = [\"f1\", \"f2\", \"f3\", \"f4\"]", "newest = [\"u\", \"v\", \"r\"]");
        let spec = Spec::parse(&src, "random.toml").unwrap_or_else(|e| panic!("{}\n{src}", e.render()));
        assert_eq!(spec.nu(), k);
        for (j, p) in places.iter().enumerate() {
            let a = p[2].to_radians();
            let r = [p[0], p[1], 0.0];
            let f = [a.cos(), a.sin(), 0.0];
            let cross_z = r[0] * f[1] - r[1] * f[0];
            let expected = [f[0], f[1], cross_z];
            for i in 0..3 {
                assert!(
                    (spec.thrust_matrix[i][j] - expected[i]).abs() < 1e-12,
                    "thruster {j} row {i}: {} vs {}",
                    spec.thrust_matrix[i][j],
                    expected[i]
                );
            }
        }
    }
}

#[test]
fn layout_errors_are_located() {
    let cases = [
        ("layout = []\n", "layout", "between 1 and 16 thrusters, found 0"),
        ("layout = [{ x = 0.0, y = nan, angle_deg = 0.0 }]\n", "nan", "thrusters.layout[0].y must be finite"),
        ("layout = [{ x = 0.0, y = 0.0 }]\n", "{ x", "missing key `angle_deg`"),
        ("layout = [{ x = 0.0, y = 0.0, angle = 0.0 }]\n", "angle =", "unknown key `angle`"),
        ("a = 0.45\nlayout = [{ x = 0.0, y = 0.0, angle_deg = 0.0 }]\n", "[vehicle.thrusters]", "needs exactly one of"),
    ];
    for (table, marker, expect) in cases {
        let src = with_thrusters(table);
        let out = match Spec::parse(&src, "asv.toml") {
            Ok(_) => panic!("accepted:\n{table}"),
            Err(e) => e.render(),
        };
        let at = src.find(marker).unwrap_or_else(|| panic!("marker {marker}"));
        let line = src[..at].matches('\n').count() + 1;
        assert!(out.contains(&format!("asv.toml:{line}:")), "expected line {line} for {table:?} in:\n{out}");
        assert!(out.contains(expect), "expected `{expect}` for {table:?} in:\n{out}");
    }
}

/// Without `[cost] input` the weights are `(12 N / range)^2`: exactly the paper's
/// 1.0 for its ±6 N thrusters, and scaled by the square of the range otherwise,
/// with ranges drawn at random.
#[test]
fn omitted_input_weights_scale_with_the_thrust_range() {
    let without = BASE.replace("input = [1.0, 1.0, 1.0, 1.0]                         # W_R on f1..f4 (eq. 21)\n", "");
    assert_ne!(without, BASE);
    let spec = Spec::parse(&without, "asv.toml").unwrap();
    assert_eq!(spec.weight_input, vec![1.0; 4]);
    let mut rng = Draws(7);
    for _ in 0..10 {
        let lo: Vec<f64> = (0..4).map(|_| -rng.uniform(0.5, 200.0)).collect();
        let hi: Vec<f64> = (0..4).map(|_| rng.uniform(0.5, 200.0)).collect();
        let fmt = |v: &[f64]| v.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(", ");
        let src = without
            .replace("lower = [-6.0, -6.0, -6.0, -6.0]", &format!("lower = [{}]", fmt(&lo)))
            .replace("upper = [6.0, 6.0, 6.0, 6.0]", &format!("upper = [{}]", fmt(&hi)));
        let spec = Spec::parse(&src, "asv.toml").unwrap();
        for k in 0..4 {
            // The weight times the range squared is the paper's 1 N^-2 times (12 N)^2.
            let scaled = spec.weight_input[k] * (hi[k] - lo[k]).powi(2);
            assert!((scaled - 144.0).abs() < 1e-9, "thruster {k}: {scaled}");
        }
    }
    let src = without.replace("upper = [6.0, 6.0, 6.0, 6.0]", "upper = [6.0, inf, 6.0, 6.0]");
    let out = match Spec::parse(&src, "asv.toml") {
        Ok(_) => panic!("infinite range accepted"),
        Err(e) => e.render(),
    };
    assert!(out.contains("cost.input is omitted") && out.contains("f2"), "{out}");
}
