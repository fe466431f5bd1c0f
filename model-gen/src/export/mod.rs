//! Exports of a mechanism to other tools' formats, with the parameters evaluated to numbers:
//! [`mjcf`] writes a MuJoCo model, so that the same linkage can be simulated and viewed by an
//! independent engine.

pub mod mjcf;
mod xml;

use crate::eval::EvalError;

/// Why an export failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExportError {
    /// The parameters were refused, or no reference configuration could be assembled.
    #[error(transparent)]
    Eval(#[from] EvalError),
    #[error("{what} evaluates to {value}, which MJCF cannot take")]
    NotFinite { what: String, value: f64 },
    #[error(
        "closure `{closure}` is a `{joint}` cut joint, which MJCF's `connect` equality cannot express (only a pin or ball closure exports)"
    )]
    Unsupported {
        closure: String,
        joint: &'static str,
    },
}
