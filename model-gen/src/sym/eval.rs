//! Numeric evaluation of expressions, generic over the number type: `f64` for `model-gen eval`,
//! and num-dual's dual numbers so that tests can check symbolic derivatives against exact
//! forward-mode ones. A [`Program`] flattens a set of roots once into a straight-line list of
//! operations over slots, then runs it for as many inputs as needed.

use super::arena::{Arena, ExprId, Node, SymbolId};
#[cfg(feature = "cli")]
use num_dual::DualNum;
use std::collections::HashMap;

/// The number types expressions evaluate to.
#[cfg(feature = "cli")]
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
#[cfg(feature = "cli")]
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// Without the `cli` feature (generated/build.rs, which needs no dual numbers) `f64` alone: the
/// derivation's rank analysis (mechanics/redundancy.rs) evaluates closures in f64.
#[cfg(not(feature = "cli"))]
pub trait Scalar:
    Copy + From<f64> + std::ops::AddAssign + std::ops::MulAssign + std::ops::Sub<Output = Self>
{
    fn re(&self) -> f64;
    fn powi(self, k: i32) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn sqrt(self) -> Self;
    fn atan2(self, x: Self) -> Self;
}

#[cfg(not(feature = "cli"))]
impl Scalar for f64 {
    fn re(&self) -> f64 {
        *self
    }
    fn powi(self, k: i32) -> f64 {
        f64::powi(self, k)
    }
    fn sin(self) -> f64 {
        f64::sin(self)
    }
    fn cos(self) -> f64 {
        f64::cos(self)
    }
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    fn atan2(self, x: f64) -> f64 {
        f64::atan2(self, x)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error("no value given for symbol `{0}`")]
    MissingSymbol(String),
}

#[derive(Debug, Clone)]
enum Op {
    Const(f64),
    Input(SymbolId),
    Add(Vec<usize>),
    Mul(Vec<usize>),
    Pow(usize, i32),
    Sin(usize),
    Cos(usize),
    Sqrt(usize),
    Abs(usize),
    Atan2(usize, usize),
}

/// A compiled straight-line evaluation of several roots.
#[derive(Debug, Clone)]
pub struct Program {
    ops: Vec<Op>,
    outputs: Vec<usize>,
    inputs: Vec<SymbolId>,
}

impl Program {
    pub fn new(arena: &Arena, roots: &[ExprId]) -> Program {
        let order = arena.reachable(roots);
        let slot: HashMap<ExprId, usize> = order.iter().enumerate().map(|(i, e)| (*e, i)).collect();
        let mut inputs = Vec::new();
        let ops = order
            .iter()
            .map(|e| {
                let s = |c: &ExprId| slot[c];
                match arena.node(*e) {
                    Node::Num(n) => Op::Const(n.to_f64()),
                    Node::Sym(sym) => {
                        inputs.push(*sym);
                        Op::Input(*sym)
                    }
                    Node::Add(ts) => Op::Add(ts.iter().map(s).collect()),
                    Node::Mul(fs) => Op::Mul(fs.iter().map(s).collect()),
                    Node::Pow(b, k) => Op::Pow(s(b), *k),
                    Node::Sin(a) => Op::Sin(s(a)),
                    Node::Cos(a) => Op::Cos(s(a)),
                    Node::Sqrt(a) => Op::Sqrt(s(a)),
                    Node::Abs(a) => Op::Abs(s(a)),
                    Node::Atan2([y, x]) => Op::Atan2(s(y), s(x)),
                }
            })
            .collect();
        Program {
            ops,
            outputs: roots.iter().map(|r| slot[r]).collect(),
            inputs,
        }
    }

    /// The symbols the program reads.
    pub fn inputs(&self) -> &[SymbolId] {
        &self.inputs
    }

    /// Evaluates every root; `env` gives each symbol's value.
    pub fn run<T: Scalar>(
        &self,
        arena: &Arena,
        env: &dyn Fn(SymbolId) -> Option<T>,
    ) -> Result<Vec<T>, EvalError> {
        let mut v: Vec<T> = Vec::with_capacity(self.ops.len());
        for op in &self.ops {
            let x = match op {
                Op::Const(c) => T::from(*c),
                Op::Input(s) => env(*s)
                    .ok_or_else(|| EvalError::MissingSymbol(arena.symbol(*s).name.clone()))?,
                Op::Add(ts) => {
                    let mut acc = v[ts[0]];
                    for t in &ts[1..] {
                        acc += v[*t];
                    }
                    acc
                }
                Op::Mul(fs) => {
                    let mut acc = v[fs[0]];
                    for f in &fs[1..] {
                        acc *= v[*f];
                    }
                    acc
                }
                Op::Pow(b, k) => v[*b].powi(*k),
                Op::Sin(a) => v[*a].sin(),
                Op::Cos(a) => v[*a].cos(),
                Op::Sqrt(a) => v[*a].sqrt(),
                Op::Abs(a) => {
                    let x = v[*a];
                    if x.re() < 0.0 { T::from(0.0) - x } else { x }
                }
                Op::Atan2(y, x) => v[*y].atan2(v[*x]),
            };
            v.push(x);
        }
        Ok(self.outputs.iter().map(|o| v[*o]).collect())
    }
}

impl Arena {
    /// Evaluates `roots` once (compile with [`Program`] to evaluate repeatedly).
    pub fn eval<T: Scalar>(
        &self,
        roots: &[ExprId],
        env: &dyn Fn(SymbolId) -> Option<T>,
    ) -> Result<Vec<T>, EvalError> {
        Program::new(self, roots).run(self, env)
    }

    /// Evaluates one expression in f64 with values looked up by symbol name.
    pub fn eval_f64(&self, e: ExprId, values: &HashMap<String, f64>) -> Result<f64, EvalError> {
        let env = |s: SymbolId| values.get(&self.symbol(s).name).copied();
        Ok(self.eval(&[e], &env)?[0])
    }
}
