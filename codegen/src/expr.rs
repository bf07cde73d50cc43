//! The expression language of `[[vehicle.force]]` terms.
//!
//! ```text
//! expr    := term (("+" | "-") term)*
//! term    := unary (("*" | "/") unary)*
//! unary   := ("-" | "+") unary | power
//! power   := atom ("^" unary)?          right-associative, binds tighter than unary minus
//! atom    := number | name | name "(" expr ("," expr)* ")" | "(" expr ")"
//! ```
//!
//! Names are the state (`x y psi u v r`), the inputs (`f1 .. fK`), the
//! runtime parameters and the constant `pi`. Functions: `abs sqrt exp log sin
//! cos tanh sign` of one argument, `atan2(y, x)` of two. Parsing yields an
//! [`Expr`] tree whose nodes keep their byte offsets, so errors point into the
//! expression; [`lower`] resolves names and builds graph nodes.

use crate::graph::{Binary, Graph, NodeId, Unary, VarId};

/// A parse or name-resolution error at a byte offset of the expression.
#[derive(Clone, Debug, PartialEq)]
pub struct ExprError {
    /// Byte offset in the expression text.
    pub offset: usize,
    /// Length of the offending text (at least 1 for display).
    pub len: usize,
    /// What went wrong.
    pub message: String,
    /// A suggestion, if there is one.
    pub help: Option<String>,
}

/// A parsed expression.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// A number literal.
    Number(f64),
    /// A name, with its offset.
    Name(String, usize),
    /// A function call, with the offset of the function name.
    Call(String, usize, Vec<Expr>),
    /// Unary minus.
    Neg(Box<Expr>),
    /// A binary operator.
    Binary(Binary, Box<Expr>, Box<Expr>),
}

/// Functions the language knows, with their argument counts.
pub const FUNCTIONS: &[(&str, usize)] =
    &[("abs", 1), ("sqrt", 1), ("exp", 1), ("log", 1), ("sin", 1), ("cos", 1), ("tanh", 1), ("sign", 1), ("atan2", 2)];

/// How deeply an expression may nest (parentheses, calls, signs, powers and
/// operator chains each count): deeper input is an error rather than a stack
/// overflow in the recursive parser, lowering or drop.
pub const MAX_DEPTH: usize = 200;

/// Named constants.
pub const CONSTANTS: &[(&str, f64)] = &[("pi", std::f64::consts::PI)];

#[derive(Clone, Copy, Debug, PartialEq)]
enum Tok {
    Num(f64),
    Ident,
    Op(char),
    End,
}

struct Parser<'a> {
    src: &'a str,
    pos: usize,
    tok: Tok,
    tok_start: usize,
    tok_end: usize,
    /// Recursion depth of the parse functions now.
    nesting: usize,
}

impl<'a> Parser<'a> {
    fn new(src: &'a str) -> Result<Self, ExprError> {
        let mut p = Parser { src, pos: 0, tok: Tok::End, tok_start: 0, tok_end: 0, nesting: 0 };
        p.advance()?;
        Ok(p)
    }

    fn error(&self, message: impl Into<String>) -> ExprError {
        ExprError {
            offset: self.tok_start,
            len: (self.tok_end - self.tok_start).max(1),
            message: message.into(),
            help: None,
        }
    }

    /// `depth` one level deeper, or an error past [`MAX_DEPTH`].
    fn deeper(&self, depth: usize) -> Result<usize, ExprError> {
        if depth >= MAX_DEPTH {
            Err(self.error(format!(
                "the expression nests more than {MAX_DEPTH} levels deep; split it into several [[vehicle.force]] terms"
            )))
        } else {
            Ok(depth + 1)
        }
    }

    /// Runs `f` one recursion level deeper, refused past [`MAX_DEPTH`].
    fn nested<T>(&mut self, f: impl FnOnce(&mut Self) -> Result<T, ExprError>) -> Result<T, ExprError> {
        self.nesting = self.deeper(self.nesting)?;
        let r = f(self);
        self.nesting -= 1;
        r
    }

    fn describe(&self) -> String {
        match self.tok {
            Tok::End => "the end of the expression".into(),
            _ => format!("`{}`", &self.src[self.tok_start..self.tok_end]),
        }
    }

    fn advance(&mut self) -> Result<(), ExprError> {
        let bytes = self.src.as_bytes();
        while self.pos < bytes.len() && (bytes[self.pos] as char).is_ascii_whitespace() {
            self.pos += 1;
        }
        self.tok_start = self.pos;
        if self.pos >= bytes.len() {
            self.tok = Tok::End;
            self.tok_end = self.pos;
            return Ok(());
        }
        let c = self.src[self.pos..].chars().next().unwrap_or('\0');
        if c.is_ascii_digit() || (c == '.' && bytes.get(self.pos + 1).is_some_and(|b| b.is_ascii_digit())) {
            let start = self.pos;
            while self.pos < bytes.len() && (bytes[self.pos].is_ascii_digit() || bytes[self.pos] == b'.') {
                self.pos += 1;
            }
            if self.pos < bytes.len() && (bytes[self.pos] == b'e' || bytes[self.pos] == b'E') {
                let save = self.pos;
                self.pos += 1;
                if self.pos < bytes.len() && (bytes[self.pos] == b'+' || bytes[self.pos] == b'-') {
                    self.pos += 1;
                }
                if self.pos < bytes.len() && bytes[self.pos].is_ascii_digit() {
                    while self.pos < bytes.len() && bytes[self.pos].is_ascii_digit() {
                        self.pos += 1;
                    }
                } else {
                    self.pos = save;
                }
            }
            self.tok_end = self.pos;
            let text = &self.src[start..self.pos];
            match text.parse::<f64>() {
                Ok(v) if v.is_finite() => self.tok = Tok::Num(v),
                _ => return Err(self.error(format!("`{text}` is not a valid number"))),
            }
        } else if c.is_ascii_alphabetic() || c == '_' {
            while self.pos < bytes.len() && (bytes[self.pos].is_ascii_alphanumeric() || bytes[self.pos] == b'_') {
                self.pos += 1;
            }
            self.tok = Tok::Ident;
            self.tok_end = self.pos;
        } else if "+-*/^(),".contains(c) {
            self.pos += 1;
            self.tok = Tok::Op(c);
            self.tok_end = self.pos;
        } else {
            self.tok_end = self.pos + c.len_utf8();
            let mut e = self.error(format!("unexpected character `{c}`"));
            e.help = Some("operators are + - * / ^, functions are called as name(arg)".into());
            return Err(e);
        }
        Ok(())
    }

    fn expect(&mut self, op: char, context: &str) -> Result<(), ExprError> {
        if self.tok == Tok::Op(op) {
            self.advance()
        } else {
            Err(self.error(format!("expected `{op}` {context}, found {}", self.describe())))
        }
    }

    // Each parse function returns its tree with the tree's depth, so operator
    // chains (built by loops, not recursion) are bounded too.
    fn expr(&mut self) -> Result<(Expr, usize), ExprError> {
        let (mut lhs, mut depth) = self.term()?;
        loop {
            let op = match self.tok {
                Tok::Op('+') => Binary::Add,
                Tok::Op('-') => Binary::Sub,
                _ => return Ok((lhs, depth)),
            };
            self.advance()?;
            let (rhs, d) = self.term()?;
            depth = self.deeper(depth.max(d))?;
            lhs = Expr::Binary(op, Box::new(lhs), Box::new(rhs));
        }
    }

    fn term(&mut self) -> Result<(Expr, usize), ExprError> {
        let (mut lhs, mut depth) = self.unary()?;
        loop {
            let op = match self.tok {
                Tok::Op('*') => Binary::Mul,
                Tok::Op('/') => Binary::Div,
                _ => return Ok((lhs, depth)),
            };
            self.advance()?;
            let (rhs, d) = self.unary()?;
            depth = self.deeper(depth.max(d))?;
            lhs = Expr::Binary(op, Box::new(lhs), Box::new(rhs));
        }
    }

    fn unary(&mut self) -> Result<(Expr, usize), ExprError> {
        match self.tok {
            Tok::Op('-') => {
                self.advance()?;
                let (e, d) = self.nested(Self::unary)?;
                Ok((Expr::Neg(Box::new(e)), self.deeper(d)?))
            }
            Tok::Op('+') => {
                self.advance()?;
                self.nested(Self::unary)
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<(Expr, usize), ExprError> {
        let (base, db) = self.atom()?;
        if self.tok == Tok::Op('^') {
            self.advance()?;
            let (exp, de) = self.nested(Self::unary)?;
            Ok((Expr::Binary(Binary::Pow, Box::new(base), Box::new(exp)), self.deeper(db.max(de))?))
        } else {
            Ok((base, db))
        }
    }

    fn atom(&mut self) -> Result<(Expr, usize), ExprError> {
        match self.tok {
            Tok::Num(v) => {
                self.advance()?;
                Ok((Expr::Number(v), 1))
            }
            Tok::Ident => {
                let name = self.src[self.tok_start..self.tok_end].to_string();
                let at = self.tok_start;
                self.advance()?;
                if self.tok == Tok::Op('(') {
                    self.advance()?;
                    let (first, mut depth) = self.nested(Self::expr)?;
                    let mut args = vec![first];
                    while self.tok == Tok::Op(',') {
                        self.advance()?;
                        let (a, d) = self.nested(Self::expr)?;
                        depth = depth.max(d);
                        args.push(a);
                    }
                    self.expect(')', &format!("to close the call of `{name}`"))?;
                    Ok((Expr::Call(name, at, args), self.deeper(depth)?))
                } else {
                    Ok((Expr::Name(name, at), 1))
                }
            }
            Tok::Op('(') => {
                self.advance()?;
                let e = self.nested(Self::expr)?;
                self.expect(')', "to close the parenthesis")?;
                Ok(e)
            }
            _ => Err(self.error(format!("expected a number, a name or `(`, found {}", self.describe()))),
        }
    }
}

/// Parses an expression.
pub fn parse(src: &str) -> Result<Expr, ExprError> {
    let mut p = Parser::new(src)?;
    if p.tok == Tok::End {
        return Err(p.error("the expression is empty"));
    }
    let (e, _) = p.expr()?;
    if p.tok != Tok::End {
        return Err(p.error(format!("expected an operator or the end of the expression, found {}", p.describe())));
    }
    Ok(e)
}

/// The closest name in `candidates`, if one is close enough to be a likely typo.
pub fn closest<'c>(name: &str, candidates: impl IntoIterator<Item = &'c str>) -> Option<&'c str> {
    candidates
        .into_iter()
        .map(|c| (strsim::damerau_levenshtein(name, c), c))
        .filter(|(d, c)| *d <= 2.max(c.len() / 3) && *d < c.len().max(name.len()))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// Builds graph nodes for `expr`; `resolve` maps a name to its variable.
pub fn lower(expr: &Expr, graph: &mut Graph, names: &[(String, VarId)]) -> Result<NodeId, ExprError> {
    Ok(match expr {
        Expr::Number(v) => graph.constant(*v),
        Expr::Name(name, at) => {
            if let Some((_, var)) = names.iter().find(|(n, _)| n == name) {
                graph.var(*var)
            } else if let Some((_, c)) = CONSTANTS.iter().find(|(n, _)| n == name) {
                graph.constant(*c)
            } else {
                let all = names.iter().map(|(n, _)| n.as_str()).chain(CONSTANTS.iter().map(|(n, _)| *n));
                let known: Vec<&str> = all.clone().collect();
                let help = match closest(name, all) {
                    Some(c) => format!("did you mean `{c}`? Known names: {}", known.join(", ")),
                    None => format!("known names: {}", known.join(", ")),
                };
                let is_fn = FUNCTIONS.iter().any(|(f, _)| f == name);
                return Err(ExprError {
                    offset: *at,
                    len: name.len(),
                    message: if is_fn {
                        format!("`{name}` is a function; call it as `{name}(...)`")
                    } else {
                        format!("unknown variable `{name}`")
                    },
                    help: Some(help),
                });
            }
        }
        Expr::Call(name, at, args) => {
            let Some(&(_, arity)) = FUNCTIONS.iter().find(|(f, _)| f == name) else {
                let known: Vec<&str> = FUNCTIONS.iter().map(|(f, _)| *f).collect();
                let help = match closest(name, known.iter().copied()) {
                    Some(c) => format!("did you mean `{c}`? Known functions: {}", known.join(", ")),
                    None => format!("known functions: {}", known.join(", ")),
                };
                return Err(ExprError {
                    offset: *at,
                    len: name.len(),
                    message: format!("unknown function `{name}`"),
                    help: Some(help),
                });
            };
            if args.len() != arity {
                return Err(ExprError {
                    offset: *at,
                    len: name.len(),
                    message: format!(
                        "`{name}` takes {arity} argument{}, found {}",
                        if arity == 1 { "" } else { "s" },
                        args.len()
                    ),
                    help: None,
                });
            }
            let mut lowered = Vec::with_capacity(args.len());
            for a in args {
                lowered.push(lower(a, graph, names)?);
            }
            match name.as_str() {
                "atan2" => graph.binary(Binary::Atan2, lowered[0], lowered[1]),
                f => {
                    let op = match f {
                        "abs" => Unary::Abs,
                        "sqrt" => Unary::Sqrt,
                        "exp" => Unary::Exp,
                        "log" => Unary::Log,
                        "sin" => Unary::Sin,
                        "cos" => Unary::Cos,
                        "tanh" => Unary::Tanh,
                        "sign" => Unary::Sign,
                        other => unreachable!("function table and lowering disagree on `{other}`"),
                    };
                    graph.unary(op, lowered[0])
                }
            }
        }
        Expr::Neg(a) => {
            let a = lower(a, graph, names)?;
            graph.neg(a)
        }
        Expr::Binary(op, a, b) => {
            let a = lower(a, graph, names)?;
            let b = lower(b, graph, names)?;
            graph.binary(*op, a, b)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(src: &str, vals: &[(&str, f64)]) -> f64 {
        let e = parse(src).unwrap();
        let mut g = Graph::new();
        let names: Vec<(String, VarId)> =
            vals.iter().enumerate().map(|(i, (n, _))| (n.to_string(), VarId(i as u32))).collect();
        let node = lower(&e, &mut g, &names).unwrap();
        let v: Vec<f64> = vals.iter().map(|(_, v)| *v).collect();
        g.eval(&v, node)
    }

    #[test]
    fn precedence_and_associativity() {
        assert_eq!(eval("1 + 2 * 3", &[]), 7.0);
        assert_eq!(eval("(1 + 2) * 3", &[]), 9.0);
        assert_eq!(eval("2 ^ 3 ^ 2", &[]), 512.0);
        assert_eq!(eval("-2 ^ 2", &[]), -4.0);
        assert_eq!(eval("8 / 4 / 2", &[]), 1.0);
        assert_eq!(eval("1 - 2 - 3", &[]), -4.0);
        assert_eq!(eval("2 ^ -1", &[]), 0.5);
        assert_eq!(eval("1.5e1 + .5", &[]), 15.5);
        assert_eq!(eval("-7.5*abs(u)*u", &[("u", -2.0)]), 30.0);
        assert_eq!(eval("atan2(1, 0)", &[]), std::f64::consts::FRAC_PI_2);
        assert_eq!(eval("sign(-3) + sign(0) + sign(2)", &[]), 0.0);
        assert_eq!(eval("2*pi", &[]), 2.0 * std::f64::consts::PI);
    }

    #[test]
    fn syntax_errors_point_at_the_offending_token() {
        let e = parse("u * (v + )").unwrap_err();
        assert_eq!(e.offset, 9);
        assert!(e.message.contains("found `)`"), "{}", e.message);
        let e = parse("u v").unwrap_err();
        assert_eq!(e.offset, 2);
        let e = parse("u # 2").unwrap_err();
        assert_eq!(e.offset, 2);
        assert!(e.message.contains("unexpected character"));
        let e = parse("sin(u").unwrap_err();
        assert_eq!(e.offset, 5);
        assert!(e.message.contains("to close the call of `sin`"));
        assert!(parse("   ").unwrap_err().message.contains("empty"));
    }

    #[test]
    fn name_errors_suggest_the_closest_name() {
        let e = parse("-2 * abs(uu) * u").unwrap();
        let mut g = Graph::new();
        let names = vec![("u".to_string(), VarId(0)), ("psi".to_string(), VarId(1))];
        let err = lower(&e, &mut g, &names).unwrap_err();
        assert_eq!(err.offset, 9);
        assert_eq!(err.message, "unknown variable `uu`");
        assert!(err.help.unwrap().contains("did you mean `u`"));
        let err = lower(&parse("sinn(psi)").unwrap(), &mut g, &names).unwrap_err();
        assert!(err.help.unwrap().contains("did you mean `sin`"));
        let err = lower(&parse("atan2(psi)").unwrap(), &mut g, &names).unwrap_err();
        assert!(err.message.contains("takes 2 arguments, found 1"));
    }
}
