//! Why a model function could not produce a result. Generated code never panics: every failure
//! is one of these values, and each says what was measured where it failed.

use core::fmt;

/// Why a model function could not produce a result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModelError {
    /// A loop or a target cannot be assembled; `measure` is r1² − a² of the circle
    /// intersection (negative: how far the chains fall short, in m²).
    Unreachable { measure: f64 },
    /// A matrix that must be factorised is singular; `measure` is its relative pivot (or the
    /// squared distance of two coincident circle centres).
    Singular { measure: f64 },
    /// A Newton loop solve did not converge; `residual` is the final residual norm (m).
    NotConverged { residual: f64 },
    /// An input or a result is NaN or infinite.
    NonFinite,
    /// A runtime parameter is non-finite or outside its range (`index` into the module's
    /// `PARAMETERS`).
    ParameterOutOfRange { index: usize, value: f64 },
    /// A Newton loop solve converged, but to the other assembly mode than the one asked for
    /// (`measure`: the loop's parallel measure there); start it from a guess in that mode.
    WrongAssembly { measure: f64 },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::Unreachable { measure } => write!(
                f,
                "the loop or target cannot be assembled (circle intersection measure {measure:e} m² < 0)"
            ),
            ModelError::Singular { measure } => {
                write!(f, "singular configuration (relative pivot {measure:e})")
            }
            ModelError::NotConverged { residual } => {
                write!(
                    f,
                    "the loop solve did not converge (residual {residual:e} m)"
                )
            }
            ModelError::NonFinite => f.write_str("a non-finite input or result"),
            ModelError::ParameterOutOfRange { index, value } => write!(
                f,
                "runtime parameter #{index} = {value} is non-finite or outside its range"
            ),
            ModelError::WrongAssembly { measure } => write!(
                f,
                "the loop closed in the other assembly mode (parallel measure {measure:e})"
            ),
        }
    }
}

impl core::error::Error for ModelError {}

#[cfg(test)]
mod tests {
    use super::*;

    struct Buf([u8; 160], usize);
    impl fmt::Write for Buf {
        fn write_str(&mut self, s: &str) -> fmt::Result {
            let end = self.1 + s.len();
            if end > self.0.len() {
                return Err(fmt::Error);
            }
            self.0[self.1..end].copy_from_slice(s.as_bytes());
            self.1 = end;
            Ok(())
        }
    }

    fn text(e: ModelError) -> Buf {
        let mut b = Buf([0; 160], 0);
        fmt::write(&mut b, format_args!("{e}")).unwrap();
        b
    }

    #[test]
    fn every_error_says_what_was_measured() {
        let b = text(ModelError::Unreachable { measure: -0.25 });
        let s = core::str::from_utf8(&b.0[..b.1]).unwrap();
        assert!(s.contains("-2.5e-1"), "{s}");
        let b = text(ModelError::ParameterOutOfRange {
            index: 3,
            value: 7.5,
        });
        let s = core::str::from_utf8(&b.0[..b.1]).unwrap();
        assert!(s.contains("#3") && s.contains("7.5"), "{s}");
        let e: &dyn core::error::Error = &ModelError::NonFinite;
        assert!(e.source().is_none());
    }
}
