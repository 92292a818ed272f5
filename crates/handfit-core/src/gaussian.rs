//! Gaussian beliefs (mean and covariance) and the validation of user-given ones (any
//! dimension).

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, CoreError, Result};

/// A Gaussian: mean and covariance, in state order (or any order the two share).
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    /// Mean.
    pub mean: DVector<f64>,
    /// Covariance (symmetric positive semi-definite where a function returns it).
    pub cov: DMatrix<f64>,
}

impl Gaussian {
    /// The Gaussian of `mean` and `cov` (not checked; see [`check_gaussian`]).
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Self {
        Gaussian { mean, cov }
    }
}

/// Relative asymmetry `max|P − Pᵀ| / max|P|` tolerated in a user-given covariance.
pub const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// Largest magnitude of a prior's mean entry, and of its standard deviation `√P_ii` (so a
/// variance of at most `1e24`), that [`check_prior_magnitudes`] accepts.
///
/// Every state entry is a pixel coordinate (images are at most 8192 px wide), a length in
/// px at unit scale, an angle in radians, a quaternion entry (the square root of the
/// weak-perspective scale) or a per-frame rate of one of these: real values stay below
/// about 1e4, so the bound leaves a factor of 1e8 above any sensible prior. Far beyond it
/// a prior is accepted today only to break the filter later or to be silently meaningless:
/// `tx = 1e100` was reported unchanged at frame 0 (the update cannot move it), `tx = 1e308`
/// and a covariance of 1e300 × I made the first frame's update or rough stage fail with a
/// non-finite value (measured with the `handfit` binary on `fixtures/two_finger`). Within
/// it, the filter's products (the scale `|q|²` times lengths in the projection, squared
/// Jacobians times variances in the innovation variance) stay below about 1e100, far
/// from f64's 1.8e308.
///
/// [`MAX_FIXED_SCALE`](crate::tracker::MAX_FIXED_SCALE) = 1e24 follows from it: a fixed
/// scale s holds `|q|` at √s ≤ 1e12, so a tracker's own belief can always be given back to
/// [`Tracker::reset`](crate::tracker::Tracker::reset) or a smoothing window's restart.
pub const MAX_PRIOR_MAGNITUDE: f64 = 1e12;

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

/// Checks that every mean entry and every standard deviation `√P_ii` of a prior is at most
/// [`MAX_PRIOR_MAGNITUDE`] in magnitude (the values already checked finite, as by
/// [`check_gaussian`]). `what` names the pair in messages; `entry_name(i)` names entry i.
///
/// [`check_gaussian`] itself bounds nothing: a truncation input may be any finite Gaussian
/// (the truncation is scale free); the tracker's priors go through both
/// ([`validate_gaussian`](crate::tracker::validate_gaussian)).
///
/// # Errors
/// [`CoreError::InvalidParameter`] naming the first entry beyond the bound, with its value
/// (the variance, for the covariance).
pub fn check_prior_magnitudes(
    what: &str,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    entry_name: impl Fn(usize) -> String,
) -> Result<()> {
    let bound = crate::error::format_number(MAX_PRIOR_MAGNITUDE);
    if let Some(i) = mean.iter().position(|v| !(v.abs() <= MAX_PRIOR_MAGNITUDE)) {
        return Err(CoreError::InvalidParameter {
            name: format!("{what} mean entry {i} ({})", entry_name(i)),
            reason: format!("must be at most {bound} in magnitude (no state entry of a real hand comes near it)"),
            value: mean[i],
        });
    }
    let max_var = MAX_PRIOR_MAGNITUDE * MAX_PRIOR_MAGNITUDE;
    if let Some(i) = (0..cov.nrows().min(cov.ncols())).find(|&i| !(cov[(i, i)].abs() <= max_var)) {
        return Err(CoreError::InvalidParameter {
            name: format!("{what} covariance diagonal entry {i} ({})", entry_name(i)),
            reason: format!(
                "a variance must be at most {} (a std of at most {bound}; no state entry of a real hand comes \
                 near it)",
                crate::error::format_number(max_var)
            ),
            value: cov[(i, i)],
        });
    }
    Ok(())
}
