//! Validation of user-given Gaussians (any dimension).

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, CoreError, Result};

/// Relative asymmetry `max|P − Pᵀ| / max|P|` tolerated in a user-given covariance.
pub const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// Checks a mean and covariance given by a user: matching sizes, finite values, symmetric
/// (to [`SYMMETRY_TOLERANCE`]) and positive definite (Cholesky). Returns the covariance made
/// exactly symmetric. `what` names the pair in messages ("initial", "prior", ...);
/// `entry_name(i)` names entry i.
pub fn check_gaussian(
    what: &str,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    entry_name: impl Fn(usize) -> String,
) -> Result<DMatrix<f64>> {
    let d = mean.len();
    if cov.nrows() != d || cov.ncols() != d {
        return Err(CoreError::dim(
            format!("{what} covariance (rows × cols) for a mean of length {d}"),
            d,
            if cov.nrows() != d { cov.nrows() } else { cov.ncols() },
        ));
    }
    check_finite(&format!("{what} mean"), mean.as_slice())?;
    check_finite(&format!("{what} covariance"), cov.as_slice())?;
    let scale = cov.amax().max(f64::MIN_POSITIVE);
    let asym = (cov - cov.transpose()).amax();
    if asym > SYMMETRY_TOLERANCE * scale {
        return Err(CoreError::NotPositiveDefinite {
            what: format!("{what} covariance"),
            reason: format!("not symmetric (max |P − Pᵀ| = {asym:.3e})"),
        });
    }
    let sym = (cov + cov.transpose()) * 0.5;
    if sym.clone().cholesky().is_none() {
        let reason = match (0..d).find(|&i| sym[(i, i)] <= 0.0) {
            Some(i) => format!("diagonal entry {i} ({}) is {}", entry_name(i), sym[(i, i)]),
            None => "Cholesky factorisation failed".to_string(),
        };
        return Err(CoreError::NotPositiveDefinite { what: format!("{what} covariance"), reason });
    }
    Ok(sym)
}
