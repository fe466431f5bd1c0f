//! The symbols of a model: one per parameter (fixed, runtime and derived alike: the emitters
//! decide how each gets its value), and a coordinate, velocity and acceleration per joint, in
//! model order (actuated first). Parameter expressions of the spec are translated here.

use crate::sym::{Arena, ExprId, SymbolId, SymbolKind};
use model_spec::{Expr, Func, Linkage, ParamKind};

/// The symbols of one generalized coordinate.
#[derive(Debug, Clone)]
pub struct CoordinateSymbols {
    pub name: String,
    pub q: SymbolId,
    pub qd: SymbolId,
    pub qdd: SymbolId,
    pub actuated: bool,
    /// Index into `Linkage::joints`.
    pub joint: usize,
}

/// A parameter's symbol and how it gets its value.
#[derive(Debug, Clone)]
pub struct ParameterSymbol {
    pub name: String,
    pub sym: SymbolId,
    pub kind: ParamKind,
    /// For derived parameters: the defining expression over other parameter symbols.
    pub definition: Option<ExprId>,
    /// True when the value depends (directly or through derivations) on a runtime parameter.
    pub runtime: bool,
}

/// Declares every parameter and coordinate of `linkage` in `arena`.
pub fn declare(
    arena: &mut Arena,
    linkage: &Linkage,
) -> (Vec<ParameterSymbol>, Vec<CoordinateSymbols>) {
    let mut params: Vec<ParameterSymbol> = Vec::new();
    for p in &linkage.parameters {
        let sym = arena.declare(&p.name, SymbolKind::Parameter);
        let (definition, runtime) = match &p.kind {
            ParamKind::Derived { expr } => {
                let e = translate(arena, expr);
                let runtime = expr.references().iter().any(|r| {
                    params
                        .iter()
                        .any(|q: &ParameterSymbol| &q.name == r && q.runtime)
                });
                (Some(e), runtime)
            }
            ParamKind::Runtime { .. } => (None, true),
            ParamKind::Fixed { .. } => (None, false),
        };
        params.push(ParameterSymbol {
            name: p.name.clone(),
            sym,
            kind: p.kind.clone(),
            definition,
            runtime,
        });
    }
    let coords = linkage
        .coordinates()
        .iter()
        .enumerate()
        .map(|(i, c)| CoordinateSymbols {
            name: c.name.clone(),
            q: arena.fresh_symbol(&c.name, SymbolKind::Coordinate(i)),
            qd: arena.fresh_symbol(&format!("{}_dot", c.name), SymbolKind::Velocity(i)),
            qdd: arena.fresh_symbol(&format!("{}_ddot", c.name), SymbolKind::Acceleration(i)),
            actuated: c.actuated,
            joint: c.joint,
        })
        .collect();
    (params, coords)
}

/// Translates a spec expression into the arena (parameters become their symbols).
pub fn translate(arena: &mut Arena, expr: &Expr) -> ExprId {
    // Spec expressions are shallow (the parser bounds their depth), so recursion is fine here.
    match expr {
        Expr::Num(v) => arena.float(*v),
        Expr::Pi => arena.float(std::f64::consts::PI),
        Expr::Param(name) => arena.var(name, SymbolKind::Parameter),
        Expr::Neg(a) => {
            let a = translate(arena, a);
            arena.neg(a)
        }
        Expr::Add(a, b) => {
            let (a, b) = (translate(arena, a), translate(arena, b));
            arena.add2(a, b)
        }
        Expr::Sub(a, b) => {
            let (a, b) = (translate(arena, a), translate(arena, b));
            arena.sub(a, b)
        }
        Expr::Mul(a, b) => {
            let (a, b) = (translate(arena, a), translate(arena, b));
            arena.mul2(a, b)
        }
        Expr::Div(a, b) => {
            let (a, b) = (translate(arena, a), translate(arena, b));
            arena.div(a, b)
        }
        Expr::Pow(a, n) => {
            let a = translate(arena, a);
            arena.pow(a, *n)
        }
        Expr::Call(f, a) => {
            let a = translate(arena, a);
            match f {
                Func::Sin => arena.sin(a),
                Func::Cos => arena.cos(a),
                Func::Sqrt => arena.sqrt(a),
                Func::Abs => arena.abs(a),
            }
        }
    }
}
