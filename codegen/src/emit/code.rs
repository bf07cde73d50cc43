//! Straight-line Rust from the expression graph.
//!
//! Given the nodes a function must compute, [`StraightLine`] finds what they
//! reach, binds every node used more than once to a `let` (that is the common
//! subexpression elimination: the graph is hash-consed, so a shared
//! subexpression *is* a shared node), and inlines the rest into the
//! expression of their single user. Operands are parenthesised only where
//! Rust's precedence needs it, but same-precedence right operands keep their
//! parentheses so the generated code rounds exactly as the graph evaluates.

use super::numfmt::{self, NanConstant};
use crate::graph::{Binary, Graph, Node, NodeId, Unary};
use proc_macro2::{Ident, Span, TokenStream};
use quote::quote;
use std::collections::{BTreeSet, HashMap};

/// Math functions the generated `math` module must provide.
pub type MathUse = BTreeSet<&'static str>;

/// A block of straight-line code that computes a set of nodes.
pub struct StraightLine<'g> {
    graph: &'g Graph,
    /// Identifier of each variable the block may read, by `VarId`.
    var_idents: &'g [Ident],
    bound: HashMap<NodeId, Ident>,
    inline_uses: HashMap<NodeId, usize>,
}

const ATOM: u8 = 4;
const UNARY: u8 = 3;
const PRODUCT: u8 = 2;
const SUM: u8 = 1;

impl<'g> StraightLine<'g> {
    /// Emits `let` bindings for the shared nodes reachable from `outputs`,
    /// then one statement per output built by `assign(value_tokens, index)`.
    /// Returns the statements and the variables read.
    pub fn emit(
        graph: &'g Graph,
        var_idents: &'g [Ident],
        outputs: &[NodeId],
        math: &mut MathUse,
        mut assign: impl FnMut(usize, TokenStream) -> TokenStream,
    ) -> Result<(TokenStream, BTreeSet<u32>), NanConstant> {
        let mut uses: HashMap<NodeId, usize> = HashMap::new();
        let mut order: Vec<NodeId> = Vec::new();
        let mut stack: Vec<NodeId> = outputs.to_vec();
        for o in outputs {
            *uses.entry(*o).or_default() += 1;
        }
        let mut seen: BTreeSet<NodeId> = BTreeSet::new();
        while let Some(n) = stack.pop() {
            if !seen.insert(n) {
                continue;
            }
            order.push(n);
            for c in children(graph.node(n)) {
                *uses.entry(c).or_default() += 1;
                stack.push(c);
            }
        }
        order.sort();
        let mut vars = BTreeSet::new();
        let mut block = StraightLine { graph, var_idents, bound: HashMap::new(), inline_uses: uses };
        let mut lets = Vec::new();
        let mut next = 0;
        for &n in &order {
            match graph.node(n) {
                Node::Var(v) => {
                    vars.insert(v.0);
                }
                Node::Const(_) => {}
                _ if block.inline_uses[&n] > 1 => {
                    let (value, _) = block.render(n, math)?;
                    let name = Ident::new(&format!("t{next}"), Span::call_site());
                    next += 1;
                    lets.push(quote!(let #name = #value;));
                    block.bound.insert(n, name);
                }
                _ => {}
            }
        }
        let mut stmts = Vec::new();
        for (i, &o) in outputs.iter().enumerate() {
            let (value, _) = block.operand(o, 0, math)?;
            stmts.push(assign(i, value));
        }
        Ok((quote!(#(#lets)* #(#stmts)*), vars))
    }

    /// Tokens for a node used as an operand: its binding if it has one.
    fn operand(&self, n: NodeId, min_prec: u8, math: &mut MathUse) -> Result<(TokenStream, u8), NanConstant> {
        if let Some(name) = self.bound.get(&n) {
            return Ok((quote!(#name), ATOM));
        }
        let (t, p) = self.render(n, math)?;
        Ok(if p < min_prec { (quote!((#t)), ATOM) } else { (t, p) })
    }

    /// Tokens for the node's own expression, with its precedence.
    fn render(&self, n: NodeId, math: &mut MathUse) -> Result<(TokenStream, u8), NanConstant> {
        Ok(match self.graph.node(n) {
            Node::Const(bits) => {
                let v = f64::from_bits(bits);
                let t = numfmt::float_tokens(v, "a model constant")?;
                (t, if v < 0.0 { UNARY } else { ATOM })
            }
            Node::Var(v) => {
                let id = &self.var_idents[v.0 as usize];
                (quote!(#id), ATOM)
            }
            Node::Unary(Unary::Neg, a) => {
                let (a, _) = self.operand(a, UNARY, math)?;
                (quote!(-#a), UNARY)
            }
            Node::Unary(Unary::Powi(2), a)
                if self.bound.contains_key(&a) || matches!(self.graph.node(a), Node::Var(_)) =>
            {
                // Squares of names are common (quadratic terms); `x * x` is what powi(x, 2) computes.
                let (base, _) = self.operand(a, ATOM, math)?;
                (quote!(#base * #base), PRODUCT)
            }
            Node::Unary(Unary::Powi(n), a) => {
                math.insert("powi");
                let (base, _) = self.operand(a, 0, math)?;
                let n = proc_macro2::Literal::i32_unsuffixed(n);
                (quote!(powi(#base, #n)), ATOM)
            }
            Node::Unary(op, a) => {
                let name = match op {
                    Unary::Abs => "abs",
                    Unary::Sqrt => "sqrt",
                    Unary::Exp => "exp",
                    Unary::Log => "log",
                    Unary::Sin => "sin",
                    Unary::Cos => "cos",
                    Unary::Tanh => "tanh",
                    Unary::Sign => "sign",
                    Unary::Neg | Unary::Powi(_) => unreachable!("handled above"),
                };
                math.insert(name);
                let f = Ident::new(name, Span::call_site());
                let (a, _) = self.operand(a, 0, math)?;
                (quote!(#f(#a)), ATOM)
            }
            Node::Binary(op, a, b) => match op {
                Binary::Add | Binary::Sub | Binary::Mul | Binary::Div => {
                    let prec = if matches!(op, Binary::Add | Binary::Sub) { SUM } else { PRODUCT };
                    let (a, _) = self.operand(a, prec, math)?;
                    let (b, _) = self.operand(b, prec + 1, math)?;
                    let t = match op {
                        Binary::Add => quote!(#a + #b),
                        Binary::Sub => quote!(#a - #b),
                        Binary::Mul => quote!(#a * #b),
                        _ => quote!(#a / #b),
                    };
                    (t, prec)
                }
                Binary::Pow => {
                    math.insert("pow");
                    let (base, _) = self.operand(a, 0, math)?;
                    let (e, _) = self.operand(b, 0, math)?;
                    (quote!(pow(#base, #e)), ATOM)
                }
                Binary::Atan2 => {
                    math.insert("atan2");
                    let (a, _) = self.operand(a, 0, math)?;
                    let (b, _) = self.operand(b, 0, math)?;
                    (quote!(atan2(#a, #b)), ATOM)
                }
            },
        })
    }
}

fn children(n: Node) -> Vec<NodeId> {
    match n {
        Node::Const(_) | Node::Var(_) => vec![],
        Node::Unary(_, a) => vec![a],
        Node::Binary(_, a, b) => vec![a, b],
    }
}

/// Doc attributes for a text of several lines, one `#[doc]` per line, so that
/// prettyplease prints them as `///` lines (a single attribute with newlines
/// would become a `/** */` block). Each line should start with a space.
pub fn doc_lines(text: &str) -> proc_macro2::TokenStream {
    let lines = text.lines();
    quote::quote!(#(#[doc = #lines])*)
}
