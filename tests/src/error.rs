//! Why the numeric reference refused an input or could not produce a result.

use model_spec::ParamError;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    #[error("parameters: {0}")]
    Parameters(#[from] ParamError),
    #[error("{what} evaluates to a non-finite value")]
    NonFinite { what: String },
    #[error("linkage structure: {0}")]
    Structure(String),
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error(
        "passive coordinates did not converge: closure residual {residual:e} after {iterations} iterations"
    )]
    NoConvergence { residual: f64, iterations: usize },
    #[error("passive constraint Jacobian is singular (normalised |det| = {measure:e})")]
    Singular { measure: f64 },
    #[error("{0} is not positive definite")]
    NotPositiveDefinite(&'static str),
    #[error("unknown task point `{0}`")]
    UnknownTask(String),
    #[error("at t = {t} s: {source}")]
    During { t: f64, source: Box<Error> },
    #[error("no consistent state found after {attempts} attempts: {last}")]
    NoState { attempts: usize, last: String },
}
