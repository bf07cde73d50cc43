//! The vessel physics of eq. 3-5 written once, over an [`Algebra`]: the same
//! functions build the expression graph the generator emits ([`Graph`], one node
//! per operation) and evaluate the model in plain `f64` ([`Numeric`]) for the
//! consumers that need it millions of times (the diagnosis's fits) or in inverse
//! form (the feedforward), so every non-truth user of the force balance runs
//! this one implementation.
//!
//! ```text
//! eta_dot = R(psi) nu                                        (3), (4)
//! M nu_dot = B f + F(q, f, p) - C(nu) nu - D(nu) nu          (5)
//! ```
//!
//! with `C(nu) nu = [-p_v r, p_u r, p_v u - p_u v]` for the body momentum
//! `p = M nu` (the skew-symmetric form; added-mass coupling when `M` has
//! off-diagonal terms) and `D(nu) nu = D_l nu + D_q |nu| nu`. The spec's extra
//! force terms `F` are expressions that only the graph can hold; the numeric
//! form is the model without them.
//!
//! The truth simulator (`sim::vessel`) keeps its own copy of eq. 1-5 on purpose,
//! and so do the tests' hand-written model (`tests/tests/common`): they are the
//! independent checks of this one.

use crate::graph::{Graph, NodeId, Unary};
use crate::spec::Spec;

/// The operations the physics is written in.
pub trait Algebra {
    /// A value: a graph node, or a number.
    type V: Copy;
    /// `a + b`
    fn add(&mut self, a: Self::V, b: Self::V) -> Self::V;
    /// `a - b`
    fn sub(&mut self, a: Self::V, b: Self::V) -> Self::V;
    /// `a * b`
    fn mul(&mut self, a: Self::V, b: Self::V) -> Self::V;
    /// `-a`
    fn neg(&mut self, a: Self::V) -> Self::V;
    /// `c * a` for a constant `c`.
    fn scale(&mut self, c: f64, a: Self::V) -> Self::V;
    /// `|a|`
    fn abs(&mut self, a: Self::V) -> Self::V;
    /// `sin a`
    fn sin(&mut self, a: Self::V) -> Self::V;
    /// `cos a`
    fn cos(&mut self, a: Self::V) -> Self::V;
    /// The sum of the terms in order, left to right (0 when empty).
    fn sum(&mut self, terms: Vec<Self::V>) -> Self::V;
}

impl Algebra for Graph {
    type V = NodeId;
    fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        Graph::add(self, a, b)
    }
    fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        Graph::sub(self, a, b)
    }
    fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        Graph::mul(self, a, b)
    }
    fn neg(&mut self, a: NodeId) -> NodeId {
        Graph::neg(self, a)
    }
    fn scale(&mut self, c: f64, a: NodeId) -> NodeId {
        Graph::scale(self, c, a)
    }
    fn abs(&mut self, a: NodeId) -> NodeId {
        self.unary(Unary::Abs, a)
    }
    fn sin(&mut self, a: NodeId) -> NodeId {
        self.unary(Unary::Sin, a)
    }
    fn cos(&mut self, a: NodeId) -> NodeId {
        self.unary(Unary::Cos, a)
    }
    fn sum(&mut self, terms: Vec<NodeId>) -> NodeId {
        Graph::sum(self, terms)
    }
}

/// Plain `f64` arithmetic.
#[derive(Clone, Copy, Debug, Default)]
pub struct Numeric;

impl Algebra for Numeric {
    type V = f64;
    fn add(&mut self, a: f64, b: f64) -> f64 {
        a + b
    }
    fn sub(&mut self, a: f64, b: f64) -> f64 {
        a - b
    }
    fn mul(&mut self, a: f64, b: f64) -> f64 {
        a * b
    }
    fn neg(&mut self, a: f64) -> f64 {
        -a
    }
    fn scale(&mut self, c: f64, a: f64) -> f64 {
        c * a
    }
    fn abs(&mut self, a: f64) -> f64 {
        a.abs()
    }
    fn sin(&mut self, a: f64) -> f64 {
        a.sin()
    }
    fn cos(&mut self, a: f64) -> f64 {
        a.cos()
    }
    fn sum(&mut self, terms: Vec<f64>) -> f64 {
        terms.into_iter().reduce(|s, t| s + t).unwrap_or(0.0)
    }
}

/// The hull coefficients of eq. 5: mass matrix, damping and thruster allocation.
#[derive(Clone, Copy, Debug)]
pub struct Hull<'a> {
    /// Mass and inertia matrix `M`, rigid body plus added mass.
    pub mass: &'a [[f64; 3]; 3],
    /// Linear damping diagonal `D_l`.
    pub damping: &'a [f64; 3],
    /// Quadratic damping diagonal `D_q` (on `|nu| nu`).
    pub damping_quadratic: &'a [f64; 3],
    /// Thruster allocation `B`: 3 rows of `K`.
    pub thrust_matrix: &'a [Vec<f64>; 3],
}

impl<'a> Hull<'a> {
    /// The hull of a validated spec.
    pub fn of(spec: &'a Spec) -> Hull<'a> {
        Hull {
            mass: &spec.mass,
            damping: &spec.damping,
            damping_quadratic: &spec.damping_quadratic,
            thrust_matrix: &spec.thrust_matrix,
        }
    }
}

/// Eq. 3-4: the position rates `[x_dot, y_dot]` of the body velocities at heading `psi`.
pub fn kinematics<A: Algebra>(a: &mut A, psi: A::V, nu: [A::V; 3]) -> [A::V; 2] {
    let c = a.cos(psi);
    let s = a.sin(psi);
    let (u, v) = (nu[0], nu[1]);
    let cu = a.mul(c, u);
    let sv = a.mul(s, v);
    let su = a.mul(s, u);
    let cv = a.mul(c, v);
    [a.sub(cu, sv), a.add(su, cv)]
}

/// The Coriolis-centripetal force `C(nu) nu` of the body momentum `p = M nu`.
pub fn coriolis<A: Algebra>(a: &mut A, mass: &[[f64; 3]; 3], nu: [A::V; 3]) -> [A::V; 3] {
    let momentum: Vec<A::V> = (0..3)
        .map(|i| {
            let terms: Vec<A::V> = (0..3).map(|j| a.scale(mass[i][j], nu[j])).collect();
            a.sum(terms)
        })
        .collect();
    let (u, v, r) = (nu[0], nu[1], nu[2]);
    let (pu, pv) = (momentum[0], momentum[1]);
    let pv_r = a.mul(pv, r);
    let pu_r = a.mul(pu, r);
    let pv_u = a.mul(pv, u);
    let pu_v = a.mul(pu, v);
    [a.neg(pv_r), pu_r, a.sub(pv_u, pu_v)]
}

/// The net body force `M nu_dot = B f + F - C(nu) nu - D(nu) nu` of eq. 5 at body
/// velocities `nu` with thrust `f`; `extra(a, axis)` gives the spec's extra force
/// terms on each axis (none in the numeric form).
pub fn body_force<A: Algebra>(
    a: &mut A,
    hull: &Hull<'_>,
    nu: [A::V; 3],
    f: &[A::V],
    mut extra: impl FnMut(&mut A, usize) -> Vec<A::V>,
) -> [A::V; 3] {
    let coriolis = coriolis(a, hull.mass, nu);
    let mut net = [coriolis[0]; 3];
    for i in 0..3 {
        let mut terms: Vec<A::V> = f.iter().enumerate().map(|(k, &fk)| a.scale(hull.thrust_matrix[i][k], fk)).collect();
        terms.extend(extra(a, i));
        let thrust = a.sum(terms);
        let lin = a.scale(hull.damping[i], nu[i]);
        let abs = a.abs(nu[i]);
        let absv = a.mul(abs, nu[i]);
        let quad = a.scale(hull.damping_quadratic[i], absv);
        let t = a.sub(thrust, coriolis[i]);
        let t = a.sub(t, lin);
        net[i] = a.sub(t, quad);
    }
    net
}

/// `nu_dot = M^-1 tau` for the net body force `tau`.
pub fn accelerations<A: Algebra>(a: &mut A, mass_inverse: &[[f64; 3]; 3], tau: [A::V; 3]) -> [A::V; 3] {
    std::array::from_fn(|i| {
        let terms: Vec<A::V> = (0..3).map(|j| a.scale(mass_inverse[i][j], tau[j])).collect();
        a.sum(terms)
    })
}

/// The net body force in `f64` (the numeric form of [`body_force`], without extra terms).
pub fn body_force_at(hull: &Hull<'_>, nu: &[f64; 3], f: &[f64]) -> [f64; 3] {
    body_force(&mut Numeric, hull, *nu, f, |_, _| Vec::new())
}

/// `q_dot` of eq. 3-5 in `f64` at state `q` with thrust `f`, for the hull's
/// `mass_inverse` (without the spec's extra force terms).
pub fn qdot_at(hull: &Hull<'_>, mass_inverse: &[[f64; 3]; 3], q: &[f64; 6], f: &[f64]) -> [f64; 6] {
    let a = &mut Numeric;
    let nu = [q[3], q[4], q[5]];
    let [xdot, ydot] = kinematics(a, q[2], nu);
    let tau = body_force_at(hull, &nu, f);
    let acc = accelerations(a, mass_inverse, tau);
    [xdot, ydot, q[5], acc[0], acc[1], acc[2]]
}

/// Inverse dynamics of eq. 5 without extra terms: the thrust force and moment
/// `tau = B f = M nu_dot + C(nu) nu + D(nu) nu` that makes `nu_dot` the motion at `nu`.
pub fn inverse_dynamics(hull: &Hull<'_>, nu: &[f64; 3], nu_dot: &[f64; 3]) -> [f64; 3] {
    let free = body_force_at(hull, nu, &vec![0.0; hull.thrust_matrix[0].len()]);
    let m = hull.mass;
    std::array::from_fn(|i| (0..3).map(|j| m[i][j] * nu_dot[j]).sum::<f64>() - free[i])
}

/// The least-norm thrust `f = B' (B B')^-1 tau` that delivers `tau`, or `None`
/// when the thrusters do not span surge, sway and yaw.
pub fn allocate(thrust_matrix: &[Vec<f64>; 3], tau: &[f64; 3]) -> Option<Vec<f64>> {
    let b = thrust_matrix;
    let k = b[0].len();
    let mut bbt = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            bbt[i][j] = (0..k).map(|c| b[i][c] * b[j][c]).sum();
        }
    }
    let inv = crate::numerics::try_inverse3(&bbt)?;
    let w: Vec<f64> = (0..3).map(|i| (0..3).map(|j| inv[i][j] * tau[j]).sum()).collect();
    Some((0..k).map(|c| (0..3).map(|i| b[i][c] * w[i]).sum()).collect())
}

/// One classical RK4 step of `h` for `x_dot = rate(x)` (the input held): the
/// integrator of the numeric model. The generated crates emit theirs unrolled
/// with its sensitivities (`emit::rk4`); the generic solver propagates its own
/// sensitivities through nalgebra matrices.
pub fn rk4<const N: usize>(x: &[f64; N], h: f64, mut rate: impl FnMut(&[f64; N]) -> [f64; N]) -> [f64; N] {
    let add = |a: &[f64; N], k: &[f64; N], s: f64| -> [f64; N] { std::array::from_fn(|i| a[i] + s * k[i]) };
    let k1 = rate(x);
    let k2 = rate(&add(x, &k1, h / 2.0));
    let k3 = rate(&add(x, &k2, h / 2.0));
    let k4 = rate(&add(x, &k3, h));
    std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// The numeric form is the graph: both evaluated on a coupled, quadratically
    /// damped hull at random states (same operations, so equal to rounding).
    #[test]
    fn numeric_model_matches_the_graph() {
        let src = include_str!("../../specs/coupled.toml");
        let mut spec = Spec::parse(src, "coupled.toml").unwrap();
        spec.forces.clear();
        spec.damping_quadratic = [3.0, 5.0, 0.4];
        let model = crate::model::Model::build(&spec);
        let hull = Hull::of(&spec);
        let p: Vec<f64> = spec.parameters.iter().map(|p| p.default).collect();
        let mut state = 5;
        for _ in 0..200 {
            let q: [f64; 6] = std::array::from_fn(|_| lcg(&mut state));
            let f: Vec<f64> = (0..spec.nu()).map(|_| 6.0 * lcg(&mut state)).collect();
            let graph = model.eval_qdot(&q, &f, &p);
            let numeric = qdot_at(&hull, &model.mass_inverse, &q, &f);
            for i in 0..6 {
                assert!(
                    (graph[i] - numeric[i]).abs() <= 1e-13 * (1.0 + graph[i].abs()),
                    "{i}: {graph:?} vs {numeric:?}"
                );
            }
        }
    }

    /// Inverse dynamics inverts the forward model: the allocated thrust of the
    /// force for a given `nu_dot` reproduces that `nu_dot`.
    #[test]
    fn inverse_dynamics_and_allocation_invert_the_model() {
        let spec = Spec::parse(include_str!("../../asv.toml"), "asv.toml").unwrap();
        let hull = Hull::of(&spec);
        let minv = crate::numerics::inverse3(&spec.mass);
        let mut state = 9;
        for _ in 0..100 {
            let q: [f64; 6] = std::array::from_fn(|_| lcg(&mut state));
            let nu_dot: [f64; 3] = std::array::from_fn(|_| lcg(&mut state));
            let tau = inverse_dynamics(&hull, &[q[3], q[4], q[5]], &nu_dot);
            let f = allocate(&spec.thrust_matrix, &tau).unwrap();
            let qd = qdot_at(&hull, &minv, &q, &f);
            for i in 0..3 {
                assert!((qd[3 + i] - nu_dot[i]).abs() < 1e-12, "{qd:?} vs {nu_dot:?}");
            }
        }
    }

    /// RK4 is exact to fourth order: on `x_dot = x` one step is the Taylor polynomial.
    #[test]
    fn rk4_of_the_exponential_is_its_taylor_polynomial() {
        let h = 0.1;
        let x = rk4(&[1.0], h, |x| *x);
        let taylor = 1.0 + h + h * h / 2.0 + h * h * h / 6.0 + h * h * h * h / 24.0;
        assert!((x[0] - taylor).abs() < 1e-16);
    }
}
