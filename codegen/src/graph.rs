//! A hash-consed graph of scalar expressions.
//!
//! Every node is interned: building `a * b` twice returns the same [`NodeId`], so
//! common subexpressions are shared by construction and the emitter only has to
//! bind nodes that are used more than once. Constructors fold constants and apply
//! the algebraic identities that keep derivative graphs small (`x + 0`, `x * 1`,
//! `x * 0`, `--x`), and commutative operands are ordered so `a * b` and `b * a`
//! are the same node.
//!
//! The identities assume finite operands, as a physics model's are: `x * 0`
//! is 0 and `x - x` is 0 even though IEEE arithmetic says NaN for infinite `x`,
//! and the sign of a zero is not preserved. Constant factors are combined
//! (`c1 * (c2 * x)` becomes `(c1 c2) * x`), which may change the last bit.
//!
//! Node ids grow in creation order and children always exist before their
//! parents, so id order is a topological order; the emitter relies on it.
//!
//! The graph also evaluates itself ([`Graph::eval`]), which the tests use as a
//! second implementation of the generated code and the generic solver uses as
//! its model.

use std::collections::HashMap;

/// Index of a node in a [`Graph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u32);

/// A leaf variable: an index into the caller's variable vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VarId(pub u32);

/// Functions of one argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Unary {
    /// `-a`
    Neg,
    /// `|a|`
    Abs,
    /// `sqrt(a)`
    Sqrt,
    /// `exp(a)`
    Exp,
    /// natural logarithm
    Log,
    /// `sin(a)`
    Sin,
    /// `cos(a)`
    Cos,
    /// `tanh(a)`
    Tanh,
    /// `sign(a)`: -1, 0 or 1.
    Sign,
    /// `a^n` for a small integer constant `n`, by binary powering.
    Powi(i32),
}

/// Functions of two arguments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Binary {
    /// `a + b`
    Add,
    /// `a - b`
    Sub,
    /// `a * b`
    Mul,
    /// `a / b`
    Div,
    /// `a ^ b`
    Pow,
    /// `atan2(a, b)`, the angle of the point (b, a).
    Atan2,
}

impl Binary {
    fn commutative(self) -> bool {
        matches!(self, Binary::Add | Binary::Mul)
    }
}

/// One node of the graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A finite constant, stored by its bits so nodes can be hashed.
    Const(u64),
    /// A leaf variable.
    Var(VarId),
    /// A unary function of a node.
    Unary(Unary, NodeId),
    /// A binary function of two nodes.
    Binary(Binary, NodeId, NodeId),
}

/// The interned expression graph.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    nodes: Vec<Node>,
    index: HashMap<Node, NodeId>,
}

/// `sign` as the generated code defines it: 0 at 0 (and for NaN).
pub fn sign(a: f64) -> f64 {
    if a > 0.0 {
        1.0
    } else if a < 0.0 {
        -1.0
    } else {
        0.0
    }
}

fn apply_unary(op: Unary, a: f64) -> f64 {
    match op {
        Unary::Neg => -a,
        Unary::Abs => a.abs(),
        Unary::Sqrt => a.sqrt(),
        Unary::Exp => a.exp(),
        Unary::Log => a.ln(),
        Unary::Sin => a.sin(),
        Unary::Cos => a.cos(),
        Unary::Tanh => a.tanh(),
        Unary::Sign => sign(a),
        Unary::Powi(n) => powi(a, n),
    }
}

fn apply_binary(op: Binary, a: f64, b: f64) -> f64 {
    match op {
        Binary::Add => a + b,
        Binary::Sub => a - b,
        Binary::Mul => a * b,
        Binary::Div => a / b,
        Binary::Pow => a.powf(b),
        Binary::Atan2 => a.atan2(b),
    }
}

/// The exponent as an `i32` when it is an integer the emitter expands into
/// multiplications ([`Unary::Powi`]).
pub fn small_integer(b: f64) -> Option<i32> {
    if b.fract() == 0.0 && b.abs() <= 16.0 {
        Some(b as i32)
    } else {
        None
    }
}

/// `a ^ n` by binary powering, the same sequence of multiplications the
/// generated `powi` performs, so interpreter and generated code agree bit for bit.
/// (`a ^ b` with a non-constant exponent is `powf` here and `libm::pow` there,
/// which may differ in the last place.)
pub fn powi(a: f64, n: i32) -> f64 {
    let mut base = a;
    let mut e = n.unsigned_abs();
    let mut acc = 1.0;
    while e > 0 {
        if e & 1 == 1 {
            acc *= base;
        }
        e >>= 1;
        if e > 0 {
            base *= base;
        }
    }
    if n < 0 {
        1.0 / acc
    } else {
        acc
    }
}

impl Graph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the graph has no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The node behind an id.
    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id.0 as usize]
    }

    fn intern(&mut self, node: Node) -> NodeId {
        if let Some(&id) = self.index.get(&node) {
            return id;
        }
        let id = NodeId(self.nodes.len() as u32);
        self.nodes.push(node);
        self.index.insert(node, id);
        id
    }

    /// A constant. `-0.0` is stored as `0.0` so the two are one node.
    pub fn constant(&mut self, value: f64) -> NodeId {
        let value = if value == 0.0 { 0.0 } else { value };
        self.intern(Node::Const(value.to_bits()))
    }

    /// A leaf variable.
    pub fn var(&mut self, var: VarId) -> NodeId {
        self.intern(Node::Var(var))
    }

    /// The value of a constant node, if it is one.
    pub fn as_const(&self, id: NodeId) -> Option<f64> {
        match self.node(id) {
            Node::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    fn is_const(&self, id: NodeId, value: f64) -> bool {
        self.as_const(id) == Some(value)
    }

    /// `op(a)`, folded when `a` is constant.
    pub fn unary(&mut self, op: Unary, a: NodeId) -> NodeId {
        if let Some(ca) = self.as_const(a) {
            let v = apply_unary(op, ca);
            if v.is_finite() {
                return self.constant(v);
            }
        }
        match (op, self.node(a)) {
            (Unary::Neg, Node::Unary(Unary::Neg, inner)) => return inner,
            (Unary::Abs, Node::Unary(Unary::Abs | Unary::Sqrt | Unary::Exp, _)) => return a,
            (Unary::Sign, Node::Unary(Unary::Sign, _)) => return a,
            _ => {}
        }
        self.intern(Node::Unary(op, a))
    }

    /// `op(a, b)`, folded and simplified where an identity applies.
    pub fn binary(&mut self, op: Binary, a: NodeId, b: NodeId) -> NodeId {
        if let (Some(ca), Some(cb)) = (self.as_const(a), self.as_const(b)) {
            let v = apply_binary(op, ca, cb);
            if v.is_finite() {
                return self.constant(v);
            }
        }
        match op {
            Binary::Add => {
                if self.is_const(a, 0.0) {
                    return b;
                }
                if self.is_const(b, 0.0) {
                    return a;
                }
                if let Node::Unary(Unary::Neg, nb) = self.node(b) {
                    return self.binary(Binary::Sub, a, nb);
                }
                if let Node::Unary(Unary::Neg, na) = self.node(a) {
                    return self.binary(Binary::Sub, b, na);
                }
                // `a + (-c)` reads better, and rounds identically, as `a - c`.
                if let Some(cb) = self.as_const(b).filter(|c| *c < 0.0) {
                    let c = self.constant(-cb);
                    return self.binary(Binary::Sub, a, c);
                }
                if let Some(ca) = self.as_const(a).filter(|c| *c < 0.0) {
                    let c = self.constant(-ca);
                    return self.binary(Binary::Sub, b, c);
                }
            }
            Binary::Sub => {
                if self.is_const(b, 0.0) {
                    return a;
                }
                if self.is_const(a, 0.0) {
                    return self.unary(Unary::Neg, b);
                }
                if a == b {
                    return self.constant(0.0);
                }
                if let Node::Unary(Unary::Neg, nb) = self.node(b) {
                    return self.binary(Binary::Add, a, nb);
                }
                if let Some(cb) = self.as_const(b).filter(|c| *c < 0.0) {
                    let c = self.constant(-cb);
                    return self.binary(Binary::Add, a, c);
                }
            }
            Binary::Mul => {
                if self.is_const(a, 0.0) || self.is_const(b, 0.0) {
                    return self.constant(0.0);
                }
                if self.is_const(a, 1.0) {
                    return b;
                }
                if self.is_const(b, 1.0) {
                    return a;
                }
                if self.is_const(a, -1.0) {
                    return self.unary(Unary::Neg, b);
                }
                if self.is_const(b, -1.0) {
                    return self.unary(Unary::Neg, a);
                }
                // Negative constants become negations, `-(c * b)`, so sums of such
                // terms print as differences and share nodes with written negations.
                if let Some(ca) = self.as_const(a).filter(|c| *c < 0.0) {
                    let m = self.scale(-ca, b);
                    return self.unary(Unary::Neg, m);
                }
                if let Some(cb) = self.as_const(b).filter(|c| *c < 0.0) {
                    let m = self.scale(-cb, a);
                    return self.unary(Unary::Neg, m);
                }
                // Fold constant factors: c1 * (c2 * x) = (c1 c2) * x.
                if let (Some(ca), Node::Binary(Binary::Mul, x, y)) = (self.as_const(a), self.node(b)) {
                    if let Some(cx) = self.as_const(x).filter(|cx| (ca * cx).is_finite()) {
                        let c = self.constant(ca * cx);
                        return self.mul(c, y);
                    }
                }
                if self.as_const(b).is_some() && self.as_const(a).is_none() {
                    // Constants go first: `c * x`.
                    return self.mul(b, a);
                }
                // Pull negations out so `(-a) * b` and `-(a * b)` share a node.
                if let Node::Unary(Unary::Neg, na) = self.node(a) {
                    let m = self.binary(Binary::Mul, na, b);
                    return self.unary(Unary::Neg, m);
                }
                if let Node::Unary(Unary::Neg, nb) = self.node(b) {
                    let m = self.binary(Binary::Mul, a, nb);
                    return self.unary(Unary::Neg, m);
                }
            }
            Binary::Div => {
                if self.is_const(a, 0.0) {
                    return self.constant(0.0);
                }
                if self.is_const(b, 1.0) {
                    return a;
                }
                // Division by a constant becomes multiplication by its inverse
                // when the inverse is exact, which is both faster and identical.
                if let Some(cb) = self.as_const(b) {
                    let inv = 1.0 / cb;
                    if inv.is_finite() && 1.0 / inv == cb && is_power_of_two(cb) {
                        let c = self.constant(inv);
                        return self.binary(Binary::Mul, c, a);
                    }
                }
            }
            Binary::Pow => {
                if self.is_const(b, 1.0) {
                    return a;
                }
                if self.is_const(b, 0.0) {
                    return self.constant(1.0);
                }
                // Integer exponents multiply, exactly and for negative bases too.
                if let Some(n) = self.as_const(b).and_then(small_integer) {
                    return self.unary(Unary::Powi(n), a);
                }
            }
            Binary::Atan2 => {}
        }
        // Commutative operations are one node whichever order they were written
        // in; the first spelling is kept, so sums read in the order they were built.
        if op.commutative() {
            if let Some(&id) = self.index.get(&Node::Binary(op, b, a)) {
                return id;
            }
        }
        self.intern(Node::Binary(op, a, b))
    }

    /// `a + b`
    pub fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        self.binary(Binary::Add, a, b)
    }
    /// `a - b`
    pub fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        self.binary(Binary::Sub, a, b)
    }
    /// `a * b`
    pub fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        self.binary(Binary::Mul, a, b)
    }
    /// `a / b`
    pub fn div(&mut self, a: NodeId, b: NodeId) -> NodeId {
        self.binary(Binary::Div, a, b)
    }
    /// `-a`
    pub fn neg(&mut self, a: NodeId) -> NodeId {
        self.unary(Unary::Neg, a)
    }
    /// `c * a` for a constant `c`.
    pub fn scale(&mut self, c: f64, a: NodeId) -> NodeId {
        let c = self.constant(c);
        self.mul(c, a)
    }
    /// The sum of many terms (0 when empty).
    pub fn sum(&mut self, terms: impl IntoIterator<Item = NodeId>) -> NodeId {
        let mut acc: Option<NodeId> = None;
        for t in terms {
            acc = Some(match acc {
                None => t,
                Some(s) => self.add(s, t),
            });
        }
        acc.unwrap_or_else(|| self.constant(0.0))
    }

    /// The derivative of `f` with respect to `x`, built symbolically in this
    /// graph. `memo` caches derivatives of shared subexpressions; pass a fresh
    /// map per variable.
    pub fn derivative(&mut self, f: NodeId, x: VarId, memo: &mut HashMap<NodeId, NodeId>) -> NodeId {
        if let Some(&d) = memo.get(&f) {
            return d;
        }
        let d = match self.node(f) {
            Node::Const(_) => self.constant(0.0),
            Node::Var(v) => self.constant(if v == x { 1.0 } else { 0.0 }),
            Node::Unary(op, a) => {
                let da = self.derivative(a, x, memo);
                if self.is_const(da, 0.0) {
                    da
                } else {
                    let outer = match op {
                        Unary::Neg => self.constant(-1.0),
                        Unary::Abs => self.unary(Unary::Sign, a),
                        Unary::Sqrt => {
                            // d sqrt(a) = 0.5 / sqrt(a)
                            let half = self.constant(0.5);
                            self.div(half, f)
                        }
                        Unary::Exp => f,
                        Unary::Log => {
                            let one = self.constant(1.0);
                            self.div(one, a)
                        }
                        Unary::Sin => self.unary(Unary::Cos, a),
                        Unary::Cos => {
                            let s = self.unary(Unary::Sin, a);
                            self.neg(s)
                        }
                        Unary::Tanh => {
                            let one = self.constant(1.0);
                            let sq = self.mul(f, f);
                            self.sub(one, sq)
                        }
                        // sign is piecewise constant; its derivative is 0 almost everywhere.
                        Unary::Sign => self.constant(0.0),
                        Unary::Powi(n) => {
                            // n a^(n-1)
                            let lower = if n - 1 == 0 { self.constant(1.0) } else { self.unary(Unary::Powi(n - 1), a) };
                            self.scale(n as f64, lower)
                        }
                    };
                    self.mul(outer, da)
                }
            }
            Node::Binary(op, a, b) => {
                let da = self.derivative(a, x, memo);
                let db = self.derivative(b, x, memo);
                match op {
                    Binary::Add => self.add(da, db),
                    Binary::Sub => self.sub(da, db),
                    Binary::Mul => {
                        let t1 = self.mul(da, b);
                        let t2 = self.mul(a, db);
                        self.add(t1, t2)
                    }
                    Binary::Div => {
                        // (da - f db) / b
                        let fdb = self.mul(f, db);
                        let num = self.sub(da, fdb);
                        self.div(num, b)
                    }
                    Binary::Pow => {
                        // a^b (db ln a + b da / a); integer constant exponents are Powi nodes.
                        // (Defined where a^b is real and differentiable, i.e. for a > 0.)
                        let ln = self.unary(Unary::Log, a);
                        let t1 = self.mul(db, ln);
                        let bda = self.mul(b, da);
                        let t2 = self.div(bda, a);
                        let s = self.add(t1, t2);
                        self.mul(f, s)
                    }
                    Binary::Atan2 => {
                        // d atan2(a, b) = (b da - a db) / (a^2 + b^2)
                        let t1 = self.mul(b, da);
                        let t2 = self.mul(a, db);
                        let num = self.sub(t1, t2);
                        let aa = self.mul(a, a);
                        let bb = self.mul(b, b);
                        let den = self.add(aa, bb);
                        self.div(num, den)
                    }
                }
            }
        };
        memo.insert(f, d);
        d
    }

    /// Evaluates `outputs` at `vars` (indexed by [`VarId`]) into `out`, using
    /// `scratch` for node values so repeated evaluation does not allocate once
    /// `scratch` has grown to [`Graph::len`].
    pub fn eval_into(&self, vars: &[f64], outputs: &[NodeId], scratch: &mut Vec<f64>, out: &mut [f64]) {
        let last = outputs.iter().map(|o| o.0 as usize + 1).max().unwrap_or(0);
        scratch.clear();
        scratch.resize(last, 0.0);
        for i in 0..last {
            scratch[i] = match self.nodes[i] {
                Node::Const(bits) => f64::from_bits(bits),
                Node::Var(v) => vars[v.0 as usize],
                Node::Unary(op, a) => apply_unary(op, scratch[a.0 as usize]),
                Node::Binary(op, a, b) => apply_binary(op, scratch[a.0 as usize], scratch[b.0 as usize]),
            };
        }
        for (o, id) in out.iter_mut().zip(outputs) {
            *o = scratch[id.0 as usize];
        }
    }

    /// Evaluates one node at `vars`.
    pub fn eval(&self, vars: &[f64], node: NodeId) -> f64 {
        let mut out = [0.0];
        self.eval_into(vars, &[node], &mut Vec::new(), &mut out);
        out[0]
    }

    /// Whether `node` depends on variable `x`.
    pub fn depends_on(&self, node: NodeId, x: VarId) -> bool {
        let mut seen = vec![false; node.0 as usize + 1];
        self.depends_rec(node, x, &mut seen)
    }

    fn depends_rec(&self, node: NodeId, x: VarId, seen: &mut [bool]) -> bool {
        if seen[node.0 as usize] {
            return false;
        }
        seen[node.0 as usize] = true;
        match self.node(node) {
            Node::Const(_) => false,
            Node::Var(v) => v == x,
            Node::Unary(_, a) => self.depends_rec(a, x, seen),
            Node::Binary(_, a, b) => self.depends_rec(a, x, seen) || self.depends_rec(b, x, seen),
        }
    }
}

fn is_power_of_two(c: f64) -> bool {
    let m = c.abs();
    m.is_normal() && (m.to_bits() & ((1u64 << 52) - 1)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_subexpressions_are_one_node() {
        let mut g = Graph::new();
        let x = g.var(VarId(0));
        let y = g.var(VarId(1));
        let a = g.mul(x, y);
        let b = g.mul(y, x);
        assert_eq!(a, b);
        let s1 = g.unary(Unary::Sin, a);
        let s2 = g.unary(Unary::Sin, b);
        assert_eq!(s1, s2);
    }

    #[test]
    fn constants_fold_and_identities_apply() {
        let mut g = Graph::new();
        let x = g.var(VarId(0));
        let two = g.constant(2.0);
        let three = g.constant(3.0);
        let six = g.mul(two, three);
        assert_eq!(g.as_const(six), Some(6.0));
        let zero = g.constant(0.0);
        assert_eq!(g.mul(x, zero), zero);
        let one = g.constant(1.0);
        assert_eq!(g.mul(one, x), x);
        assert_eq!(g.add(x, zero), x);
        assert_eq!(g.sub(x, x), zero);
        let nx = g.neg(x);
        assert_eq!(g.neg(nx), x);
        // Folding never produces a non-finite constant: 1/0 stays symbolic.
        let inf = g.div(one, zero);
        assert!(g.as_const(inf).is_none());
    }

    /// Derivatives against central differences of the evaluated graph.
    #[test]
    fn derivatives_match_finite_differences() {
        let mut g = Graph::new();
        let x = g.var(VarId(0));
        let y = g.var(VarId(1));
        // f = atan2(y, x) * exp(-x^2) + sqrt(x*x + y*y) / (1 + tanh(y)) - abs(y) * y + log(x) * sin(y)^3
        let two = g.constant(2.0);
        let x2 = g.binary(Binary::Pow, x, two);
        let nx2 = g.neg(x2);
        let e = g.unary(Unary::Exp, nx2);
        let at = g.binary(Binary::Atan2, y, x);
        let t1 = g.mul(at, e);
        let xx = g.mul(x, x);
        let yy = g.mul(y, y);
        let r2 = g.add(xx, yy);
        let r = g.unary(Unary::Sqrt, r2);
        let th = g.unary(Unary::Tanh, y);
        let one = g.constant(1.0);
        let den = g.add(one, th);
        let t2 = g.div(r, den);
        let ay = g.unary(Unary::Abs, y);
        let t3 = g.mul(ay, y);
        let lx = g.unary(Unary::Log, x);
        let sy = g.unary(Unary::Sin, y);
        let three = g.constant(3.0);
        let s3 = g.binary(Binary::Pow, sy, three);
        let t4 = g.mul(lx, s3);
        let xy = g.binary(Binary::Pow, x, y);
        let s = g.add(t1, t2);
        let s = g.sub(s, t3);
        let s = g.add(s, t4);
        let f = g.add(s, xy);
        for (px, py) in [(0.7, -0.3), (1.3, 0.9), (2.1, -1.7)] {
            for var in 0..2 {
                let mut memo = HashMap::new();
                let d = g.derivative(f, VarId(var), &mut memo);
                let exact = g.eval(&[px, py], d);
                let h = 1e-6;
                let mut plus = [px, py];
                let mut minus = [px, py];
                plus[var as usize] += h;
                minus[var as usize] -= h;
                let fd = (g.eval(&plus, f) - g.eval(&minus, f)) / (2.0 * h);
                assert!((exact - fd).abs() < 1e-7 * (1.0 + fd.abs()), "d/dx{var}: {exact} vs {fd}");
            }
        }
    }
}
