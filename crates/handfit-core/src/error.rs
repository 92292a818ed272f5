//! The one error type of `handfit-core`.

use thiserror::Error;

/// Everything that can go wrong in `handfit-core`.
///
/// Every variant carries the offending values so that the message alone tells
/// the user what to fix.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A vector or matrix had the wrong size.
    #[error("{what}: expected size {expected}, got {got}")]
    DimensionMismatch {
        /// What was being checked.
        what: String,
        /// The size required.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// A value that must be finite was NaN or infinite.
    #[error("{what}: value at index {index} is not finite ({})", format_number(*value))]
    NonFinite {
        /// What was being checked.
        what: String,
        /// Index of the first offending value.
        index: usize,
        /// The value itself.
        value: f64,
    },
    /// A state name that the model does not have.
    #[error("unknown state name {name:?} (the model has {dim} states, e.g. {example:?})")]
    UnknownName {
        /// The name given.
        name: String,
        /// State dimension of the model.
        dim: usize,
        /// One valid name, as a hint.
        example: String,
    },
    /// A constraint whose lower bound exceeds its upper bound.
    #[error("constraint {label:?}: lower bound {} exceeds upper bound {}", format_number(*lower), format_number(*upper))]
    EmptyBounds {
        /// The constraint's label.
        label: String,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A constraint that is malformed (no terms, zero coefficients, no bound, NaN, ...).
    #[error("constraint {label:?}: {reason}")]
    InvalidConstraint {
        /// The constraint's label.
        label: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The constraint set admits no state at all.
    #[error("infeasible constraints: {reason}")]
    Infeasible {
        /// Which constraints contradict each other, and how.
        reason: String,
    },
    /// A covariance that is not symmetric positive definite.
    #[error("{what} is not symmetric positive definite: {reason}")]
    NotPositiveDefinite {
        /// Which covariance.
        what: String,
        /// Why (asymmetry, failed Cholesky factorisation, ...).
        reason: String,
    },
    /// A model that cannot be used (no fingers, a bad rest rotation, ...).
    #[error("invalid hand model: {0}")]
    InvalidModel(String),
    /// A configuration value out of its documented range.
    #[error("invalid parameter {name}: {reason} (got {})", format_number(*value))]
    InvalidParameter {
        /// The parameter.
        name: String,
        /// Its allowed range.
        reason: String,
        /// The value given.
        value: f64,
    },
    /// A TOML document that could not be parsed or does not have the expected shape.
    #[error("cannot parse {what}: {message}")]
    Parse {
        /// What was being parsed (a file path or "model TOML").
        what: String,
        /// The parser's message.
        message: String,
    },
    /// A file that could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// The filter broke down numerically (a covariance lost positive definiteness, an
    /// innovation covariance became singular, a truncation had zero mass).
    #[error("numerical breakdown in {stage}: {reason}")]
    Numerical {
        /// Which stage of the step.
        stage: String,
        /// What happened.
        reason: String,
    },
}

/// Magnitude above which [`format_number`] switches to scientific notation.
pub const SCIENTIFIC_ABOVE: f64 = 1e6;
/// Non-zero magnitude below which [`format_number`] switches to scientific notation.
pub const SCIENTIFIC_BELOW: f64 = 1e-4;

/// A number as error messages print it: plainly (`0.25`, `-3`, `120000`) within
/// [`SCIENTIFIC_BELOW`] ≤ |v| ≤ [`SCIENTIFIC_ABOVE`] (and for 0, ±∞ and NaN), in
/// scientific notation beyond (`1e308`, `2.5e-7`), so no message prints a 300-digit
/// number. Every error message of the handfit crates formats its numbers with it.
pub fn format_number(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && v != 0.0 && !(SCIENTIFIC_BELOW..=SCIENTIFIC_ABOVE).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Result alias of `handfit-core`.
pub type Result<T> = std::result::Result<T, CoreError>;

impl CoreError {
    pub(crate) fn dim(what: impl Into<String>, expected: usize, got: usize) -> Self {
        CoreError::DimensionMismatch { what: what.into(), expected, got }
    }
}

/// Checks that every named value is positive and finite (a std, a scale); the error names
/// the first offender.
pub(crate) fn check_positive(fields: &[(&str, f64)]) -> Result<()> {
    match fields.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        None => Ok(()),
        Some(&(name, value)) => {
            Err(CoreError::InvalidParameter { name: name.into(), reason: "must be positive and finite".into(), value })
        }
    }
}

/// Checks that every value is finite; the error names the first offender.
pub(crate) fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(CoreError::NonFinite { what: what.to_string(), index, value: values[index] }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_print_no_long_numbers() {
        for (v, want) in [(1e308, "1e308"), (-2.5e-7, "-2.5e-7"), (0.25, "0.25"), (120000.0, "120000"), (0.0, "0")] {
            assert_eq!(format_number(v), want);
        }
        assert_eq!(format_number(f64::INFINITY), "inf");
        let e = CoreError::InvalidParameter { name: "x".into(), reason: "r".into(), value: 1e308 };
        let m = e.to_string();
        assert!(m.contains("1e308") && m.len() < 60, "{m}");
        let e = CoreError::EmptyBounds { label: "c".into(), lower: 3e300, upper: -1e-30 };
        assert!(e.to_string().contains("3e300") && e.to_string().contains("-1e-30"), "{e}");
        let e = CoreError::NonFinite { what: "w".into(), index: 2, value: f64::NAN };
        assert!(e.to_string().ends_with("(NaN)"), "{e}");
    }
}
