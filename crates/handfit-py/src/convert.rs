//! numpy ↔ nalgebra conversions with shape checks.
//!
//! Inputs are any array-like: a float64 numpy array is read in place (no copy), anything
//! else goes through `numpy.asarray(x, dtype=float64)` first. The values are then read
//! once into the owned nalgebra value the core takes. Outputs are one copy into a new,
//! C-contiguous float64 array that the caller owns.

use nalgebra::{DMatrix, DVector};
use numpy::ndarray::{Array2, ArrayD, ArrayViewD, Ix2, IxDyn};
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayLikeDyn};
use pyo3::prelude::*;

use crate::errors::value_error;

/// An array-like argument as float64.
pub(crate) type ArrayArg<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

/// A shape as Python prints it: `(2,)`, `(2, 4, 2)`.
pub(crate) fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// Reads `obj` as a float64 array.
pub(crate) fn array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<ArrayArg<'py>> {
    obj.extract::<ArrayArg<'py>>()
        .map_err(|e| value_error("NotAnArray", format!("{what}: cannot be read as an array of floats ({e})")))
}

/// Checks that `view` has `ndim` dimensions and, where `dims[k]` is `Some`, that size.
pub(crate) fn check_shape(view: &ArrayViewD<'_, f64>, what: &str, dims: &[Option<usize>]) -> PyResult<()> {
    let shape = view.shape();
    let fits = shape.len() == dims.len() && shape.iter().zip(dims).all(|(s, d)| d.is_none_or(|d| d == *s));
    if fits {
        return Ok(());
    }
    let want: Vec<String> = dims.iter().map(|d| d.map_or("n".to_string(), |d| d.to_string())).collect();
    let want = if want.len() == 1 { format!("({},)", want[0]) } else { format!("({})", want.join(", ")) };
    Err(value_error(
        "DimensionMismatch",
        format!("{what}: expected an array of shape {want}, got shape {}", shape_str(shape)),
    ))
}

/// A 1-D array-like as a vector (its length is checked by the core).
pub(crate) fn vector(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<DVector<f64>> {
    let a = array(obj, what)?;
    let v = a.as_array();
    check_shape(&v, what, &[None])?;
    Ok(DVector::from_iterator(v.len(), v.iter().copied()))
}

/// A 2-D array-like as a matrix (its sizes are checked by the core).
pub(crate) fn matrix(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<DMatrix<f64>> {
    let a = array(obj, what)?;
    let v = a.as_array();
    check_shape(&v, what, &[None, None])?;
    let v = v.into_dimensionality::<Ix2>().map_err(|e| value_error("DimensionMismatch", format!("{what}: {e}")))?;
    Ok(DMatrix::from_fn(v.nrows(), v.ncols(), |i, j| v[(i, j)]))
}

/// An array-like of a given shape as row-major values.
pub(crate) fn fixed(obj: &Bound<'_, PyAny>, what: &str, dims: &[Option<usize>]) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let a = array(obj, what)?;
    let v = a.as_array();
    check_shape(&v, what, dims)?;
    Ok((v.shape().to_vec(), v.iter().copied().collect()))
}

/// A new 1-D array holding `v`.
pub(crate) fn vec_out<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A new C-contiguous 2-D array holding `m`.
pub(crate) fn mat_out<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A new array of `shape` holding the row-major `data` (moved, not copied).
pub(crate) fn array_out<'py>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| value_error("DimensionMismatch", format!("output array: {e}")))?;
    Ok(a.into_pyarray(py))
}
