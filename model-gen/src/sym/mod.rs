//! The symbolic expression engine: an arena of hash-consed nodes, exact rational constants,
//! canonical n-ary sums and products, integer powers, sin, cos, sqrt, atan2 and abs; memoised
//! derivatives; substitution; trig-linearising expansion; common-subexpression elimination into
//! SSA with operation counts; numeric evaluation generic over the number type; and printers to
//! plain text, LaTeX and (in `emit::rust`) Rust tokens.
//!
//! Why our own and not an outside computer-algebra system: the generator runs inside `build.rs`
//! of a controller crate, so it must be a small, pure-Rust, deterministic library with no system
//! dependencies and a licence compatible with embedding; the one serious Rust CAS (Symbolica)
//! forbids that use. More importantly, the mechanics needs a narrow set of operations done in a
//! particular way (trig of sums of joint angles collected into the paper's notation, DAG sharing
//! so closed-chain dynamics does not swell, explicit work stacks so no expression overflows the
//! stack, output that is byte-for-byte reproducible), which is easier to guarantee in a few
//! hundred lines we own than to coax out of a general system.

mod arena;
mod cse;
mod diff;
// Numeric evaluation (generic over num-dual numbers) serves `eval`, `report`, the tests and the
// base-parameter analysis the emitter needs (`identify`).
mod eval;
mod expand;
mod number;
mod print;

pub use arena::{Arena, ExprId, Node, Symbol, SymbolId, SymbolKind};
pub use cse::{MAX_INLINE_DEPTH, OpCounts, Ssa, node_cost};
pub use eval::{EvalError, Program, Scalar};
pub use number::{Number, Rational};
pub use print::{Naming, Style, latex_symbol};
