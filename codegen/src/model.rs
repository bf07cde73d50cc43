//! The vessel model as an expression graph: eq. 1-5 of the paper plus the
//! spec's extra force terms, and its continuous-time Jacobians.
//!
//! ```text
//! eta_dot = R(psi) nu                                   (3), (4)
//! nu_dot  = M^-1 (B u + F(q, u, p) - C(nu) nu - D(nu) nu)   (5)
//! ```
//!
//! with `C(nu)` built from `M` in its skew-symmetric form: for the body
//! momentum `p = M nu`, `C(nu) nu = [-p_v r, p_u r, p_v u - p_u v]`, which
//! reduces to the paper's diagonal case and carries added-mass coupling when
//! `M` has off-diagonal terms. `D(nu) nu = D_l nu + D_q |nu| nu`. The equations
//! themselves are written once in [`crate::physics`], which builds this graph and
//! also evaluates them in plain `f64`.
//!
//! Variables are numbered states 0..6, inputs 6..6+K, parameters after. The
//! MLP residual is not part of this graph: it is a structured block whose
//! weights are runtime data, emitted as loops (see `emit::residual`).

use crate::expr;
use crate::graph::{Graph, NodeId, VarId};
pub use crate::numerics::inverse3;
use crate::physics;
use crate::spec::Spec;
use std::collections::HashMap;

/// Number of states.
pub const NX: usize = 6;

/// The nominal model's graph, outputs and Jacobians.
#[derive(Clone, Debug)]
pub struct Model {
    /// The graph holding every node below.
    pub graph: Graph,
    /// Number of inputs.
    pub nu: usize,
    /// Number of runtime parameters.
    pub np: usize,
    /// `q_dot` of the nominal model, one node per state.
    pub qdot: [NodeId; NX],
    /// `d q_dot / d q`, row-major.
    pub jac_q: [[NodeId; NX]; NX],
    /// `d q_dot / d u`, `jac_u[i][k]`.
    pub jac_u: [Vec<NodeId>; NX],
    /// `M^-1`, computed once at generation time.
    pub mass_inverse: [[f64; 3]; 3],
}

impl Model {
    /// Builds the model graph of a validated spec.
    pub fn build(spec: &Spec) -> Model {
        let mut g = Graph::new();
        let nu = spec.nu();
        let names = spec.variable_names();
        let var = |g: &mut Graph, i: usize| g.var(VarId(i as u32));
        let psi = var(&mut g, 2);
        let vel = [var(&mut g, 3), var(&mut g, 4), var(&mut g, 5)];
        let inputs: Vec<NodeId> = (0..nu).map(|k| var(&mut g, 6 + k)).collect();

        // Eq. 3-5, written once in `physics` for the graph and the numeric form.
        let hull = physics::Hull::of(spec);
        let [xdot, ydot] = physics::kinematics(&mut g, psi, vel);
        let net = physics::body_force(&mut g, &hull, vel, &inputs, |g, i| {
            spec.forces
                .iter()
                .filter(|f| f.axis.index() == i)
                // Names were checked when the spec was validated.
                .map(|f| expr::lower(&f.expr, g, &names).expect("force expressions are validated with the same names"))
                .collect()
        });
        let mass_inverse = inverse3(&spec.mass);
        let acc = physics::accelerations(&mut g, &mass_inverse, net);
        let r = vel[2];
        let qdot = [xdot, ydot, r, acc[0], acc[1], acc[2]];

        let mut jac_q = [[NodeId(0); NX]; NX];
        let mut jac_u: [Vec<NodeId>; NX] = Default::default();
        for j in 0..NX + nu {
            let mut memo = HashMap::new();
            for i in 0..NX {
                let d = g.derivative(qdot[i], VarId(j as u32), &mut memo);
                if j < NX {
                    jac_q[i][j] = d;
                } else {
                    jac_u[i].push(d);
                }
            }
        }
        Model { graph: g, nu, np: spec.parameters.len(), qdot, jac_q, jac_u, mass_inverse }
    }

    /// Number of variables the graph reads: states, inputs, parameters.
    pub fn nvars(&self) -> usize {
        NX + self.nu + self.np
    }

    /// Evaluates the nominal `q_dot` at `(q, u, p)` by interpreting the graph.
    pub fn eval_qdot(&self, q: &[f64], u: &[f64], p: &[f64]) -> [f64; NX] {
        let vars: Vec<f64> = q.iter().chain(u).chain(p).copied().collect();
        let mut out = [0.0; NX];
        self.graph.eval_into(&vars, &self.qdot, &mut Vec::new(), &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_of_a_coupled_mass_matrix() {
        let m = [[18.0, 0.0, 0.0], [0.0, 36.0, 1.2], [0.0, 1.2, 2.25]];
        let inv = inverse3(&m);
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|k| m[i][k] * inv[k][j]).sum();
                assert!((p - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
    }
}
