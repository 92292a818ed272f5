//! Truncated-normal moments and Gaussian truncation: `truncnorm_moments`,
//! `log_normal_mass`, `truncate_gaussian`.

use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::check_gaussian;
use handfit_core::truncation;
use handfit_core::truncnorm;
use nalgebra::{DMatrix, DVector};
use numpy::ndarray::IxDyn;
use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;

use crate::convert::{array, array_out, mat_out, matrix, shape_str, vec_out, vector};
use crate::errors::{value_error, CoreResultExt};

/// Two array-likes broadcast against each other (numpy rules), read into flat vectors.
struct Broadcast {
    shape: Vec<usize>,
    a: Vec<f64>,
    b: Vec<f64>,
    /// Both inputs were 0-d (plain numbers): return plain floats.
    scalar: bool,
}

fn broadcast(a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>, names: (&str, &str)) -> PyResult<Broadcast> {
    let (xa, xb) = (array(a, names.0)?, array(b, names.1)?);
    let (va, vb) = (xa.as_array(), xb.as_array());
    let n = va.ndim().max(vb.ndim());
    let pad = |s: &[usize]| -> Vec<usize> { std::iter::repeat_n(1, n - s.len()).chain(s.iter().copied()).collect() };
    let (sa, sb) = (pad(va.shape()), pad(vb.shape()));
    let mut shape = Vec::with_capacity(n);
    for (&p, &q) in sa.iter().zip(&sb) {
        if p != q && p != 1 && q != 1 {
            return Err(value_error(
                "DimensionMismatch",
                format!(
                    "{} and {} cannot be broadcast together: shapes {} and {}",
                    names.0,
                    names.1,
                    shape_str(xa.shape()),
                    shape_str(xb.shape())
                ),
            ));
        }
        shape.push(if p == 1 { q } else { p });
    }
    let fail = || value_error("DimensionMismatch", format!("{} and {}: broadcast failed", names.0, names.1));
    let ba = va.broadcast(IxDyn(&shape)).ok_or_else(fail)?;
    let bb = vb.broadcast(IxDyn(&shape)).ok_or_else(fail)?;
    Ok(Broadcast { a: ba.iter().copied().collect(), b: bb.iter().copied().collect(), scalar: n == 0, shape })
}

fn invalid_bounds(what: &str, k: usize, shape: &[usize], alpha: f64, beta: f64) -> PyErr {
    let at = if shape.is_empty() { String::new() } else { format!(" at flat index {k}") };
    value_error(
        "InvalidParameter",
        format!("{what}: bounds must satisfy alpha <= beta and not be NaN, got alpha = {alpha}, beta = {beta}{at}"),
    )
}

/// Mean and variance of the standard normal truncated to [alpha, beta].
///
/// Accurate to near machine precision everywhere, deep tails included (|α|, |β| up to
/// ~40 and beyond). `alpha` may be -inf and `beta` +inf. A point interval (alpha == beta)
/// gives mean alpha and variance 0. Arguments broadcast like numpy ufuncs.
///
/// Args:
///     alpha: Lower bound(s), in standard deviations.
///     beta: Upper bound(s), in standard deviations.
///
/// Returns:
///     tuple: (mean, variance), floats for scalar inputs, else arrays of the broadcast shape.
///
/// Raises:
///     HandfitValueError: A bound is NaN, alpha > beta, or alpha == beta == ±inf.
#[pyfunction]
pub fn truncnorm_moments<'py>(
    py: Python<'py>,
    alpha: &Bound<'py, PyAny>,
    beta: &Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let bc = broadcast(alpha, beta, ("alpha", "beta"))?;
    let (a, b) = (&bc.a, &bc.b);
    let out = py.detach(|| {
        let mut mean = Vec::with_capacity(a.len());
        let mut var = Vec::with_capacity(a.len());
        for (k, (&x, &y)) in a.iter().zip(b).enumerate() {
            let m = truncnorm::truncnorm_moments(x, y).ok_or((k, x, y))?;
            mean.push(m.mean);
            var.push(m.variance);
        }
        Ok((mean, var))
    });
    let (mean, var) = out.map_err(|(k, x, y)| invalid_bounds("truncnorm_moments", k, &bc.shape, x, y))?;
    if bc.scalar {
        return Ok((mean[0].into_pyobject(py)?.into_any(), var[0].into_pyobject(py)?.into_any()));
    }
    Ok((array_out(py, &bc.shape, mean)?.into_any(), array_out(py, &bc.shape, var)?.into_any()))
}

/// Natural log of the normal mass Φ(beta) − Φ(alpha), accurate deep in the tails
/// (e.g. about −800 for bounds near 40). Arguments broadcast like numpy ufuncs.
///
/// Returns:
///     float or numpy.ndarray: -inf for a point interval alpha == beta.
///
/// Raises:
///     HandfitValueError: A bound is NaN or alpha > beta.
#[pyfunction]
pub fn log_normal_mass<'py>(
    py: Python<'py>,
    alpha: &Bound<'py, PyAny>,
    beta: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let bc = broadcast(alpha, beta, ("alpha", "beta"))?;
    if let Some(k) = bc.a.iter().zip(&bc.b).position(|(x, y)| x.is_nan() || y.is_nan() || x > y) {
        return Err(invalid_bounds("log_normal_mass", k, &bc.shape, bc.a[k], bc.b[k]));
    }
    let (a, b) = (&bc.a, &bc.b);
    let out: Vec<f64> = py.detach(|| a.iter().zip(b).map(|(&x, &y)| truncnorm::log_normal_mass(x, y)).collect());
    if bc.scalar {
        return Ok(out[0].into_pyobject(py)?.into_any());
    }
    Ok(array_out(py, &bc.shape, out)?.into_any())
}

/// Checks a Gaussian of any dimension with core's [`check_gaussian`]: the shapes here (so
/// that the message names the arguments), then finite, symmetric and positive definite.
fn checked_cov(mean: &DVector<f64>, cov: &DMatrix<f64>) -> PyResult<DMatrix<f64>> {
    let d = mean.len();
    if cov.nrows() != d || cov.ncols() != d {
        return Err(value_error(
            "DimensionMismatch",
            format!("cov: expected shape ({d}, {d}) to match mean, got ({}, {})", cov.nrows(), cov.ncols()),
        ));
    }
    check_gaussian("truncate_gaussian", mean, cov, |i| format!("cov[{i}, {i}]")).py_err()
}

/// Truncates N(mean, cov) by `lower_k ≤ phi_kᵀ x ≤ upper_k`, one constraint after another
/// (the paper's distribution truncation, rank-one form; DESIGN.md §6).
///
/// A constraint farther than `skip` std from the mean on every bounded side is not
/// applied.
///
/// Args:
///     mean: Mean, shape (d,).
///     cov: Covariance, shape (d, d), symmetric positive definite.
///     phi: Forms, shape (K, d).
///     lower: Lower bounds, shape (K,); -inf for none.
///     upper: Upper bounds, shape (K,); +inf for none.
///     skip: Skip threshold c_skip (> 0).
///
/// Returns:
///     tuple: (mean (d,), cov (d, d)) of the truncated Gaussian's moment match.
///
/// Raises:
///     HandfitValueError: Bad shapes, NaN, a covariance that is not symmetric positive
///         definite, malformed or infeasible constraints, or skip <= 0.
///     NumericalError: A truncation kept no probability mass.
#[pyfunction]
#[pyo3(signature = (mean, cov, phi, lower, upper, skip = truncation::DEFAULT_SKIP), text_signature = "(mean, cov, phi, lower, upper, skip=3.0)")]
pub fn truncate_gaussian<'py>(
    py: Python<'py>,
    mean: &Bound<'py, PyAny>,
    cov: &Bound<'py, PyAny>,
    phi: &Bound<'py, PyAny>,
    lower: &Bound<'py, PyAny>,
    upper: &Bound<'py, PyAny>,
    skip: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let mean = vector(mean, "mean")?;
    let cov = checked_cov(&mean, &matrix(cov, "cov")?)?;
    let phi = matrix(phi, "phi")?;
    if phi.ncols() != mean.len() {
        return Err(value_error(
            "DimensionMismatch",
            format!("phi: expected {} columns to match mean, got {}", mean.len(), phi.ncols()),
        ));
    }
    let (lower, upper) = (vector(lower, "lower")?, vector(upper, "upper")?);
    let truncated = py
        .detach(|| {
            let set = ConstraintSet::from_dense(&phi, lower.as_slice(), upper.as_slice())?;
            set.check_feasible()?;
            truncation::truncate_gaussian(&mean, &cov, &set, skip).map(|t| t.gaussian)
        })
        .py_err()?;
    Ok((vec_out(py, truncated.mean.as_slice()).into_any(), mat_out(py, &truncated.cov).into_any()))
}

/// Adds the functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(truncnorm_moments, m)?)?;
    m.add_function(wrap_pyfunction!(log_normal_mass, m)?)?;
    m.add_function(wrap_pyfunction!(truncate_gaussian, m)?)?;
    Ok(())
}
