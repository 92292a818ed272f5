//! The exception hierarchy of `handfit` and the mapping from [`CoreError`].
//!
//! ```text
//! HandfitError(Exception)
//! ├── HandfitValueError(HandfitError, ValueError)   bad input: shapes, NaN, non-PD covariance,
//! │   │                                              infeasible constraints, bad settings, parse errors
//! │   └── UnknownNameError(HandfitValueError, KeyError)   a state name the model does not have
//! ├── HandfitIOError(HandfitError, OSError)         a file that cannot be read or written
//! └── NumericalError(HandfitError, RuntimeError)    numerical breakdown inside the filter
//! ```
//!
//! Each class derives from the matching built-in exception as well, so callers may catch
//! `ValueError`/`OSError`/`RuntimeError` without knowing about handfit. The classes are
//! built once per process with `type(name, bases, namespace)` because pyo3's
//! `create_exception!` allows a single base class only. Every raised exception carries a
//! `kind` attribute naming the `CoreError` variant (e.g. `"DimensionMismatch"`), or the
//! check done by the bindings themselves.

use handfit_core::error::CoreError;
use handfit_vision::VisionError;
use pyo3::exceptions::{PyBaseException, PyException, PyKeyError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The exception classes, created on first use.
struct Classes {
    base: Py<PyType>,
    value: Py<PyType>,
    unknown_name: Py<PyType>,
    io: Py<PyType>,
    numerical: Py<PyType>,
}

static CLASSES: PyOnceLock<Classes> = PyOnceLock::new();

fn make_class(py: Python<'_>, name: &str, bases: &[&Bound<'_, PyType>], doc: &str) -> PyResult<Py<PyType>> {
    let namespace = PyDict::new(py);
    namespace.set_item("__module__", "handfit")?;
    namespace.set_item("__doc__", doc)?;
    // The plain message, also where KeyError (which would quote it) is a base.
    namespace.set_item("__str__", py.get_type::<PyBaseException>().getattr("__str__")?)?;
    let bases = PyTuple::new(py, bases)?;
    let class = py.get_type::<PyType>().call1((name, bases, namespace))?;
    Ok(class.cast_into::<PyType>()?.unbind())
}

fn classes(py: Python<'_>) -> PyResult<&'static Classes> {
    CLASSES.get_or_try_init(py, || {
        let base = make_class(
            py,
            "HandfitError",
            &[&py.get_type::<PyException>()],
            "Base class of every error raised by handfit.",
        )?;
        let value = make_class(
            py,
            "HandfitValueError",
            &[base.bind(py), &py.get_type::<PyValueError>()],
            "Bad input: wrong array shapes, NaN where a value is required, a covariance that is not \
             symmetric positive definite, infeasible or malformed constraints, an invalid setting, \
             or a TOML document that cannot be parsed.",
        )?;
        let unknown_name = make_class(
            py,
            "UnknownNameError",
            &[value.bind(py), &py.get_type::<PyKeyError>()],
            "A state name the model does not have (see HandModel.state_names). Also a KeyError, \
             so `estimate[name]` behaves like a mapping.",
        )?;
        let io = make_class(
            py,
            "HandfitIOError",
            &[base.bind(py), &py.get_type::<PyOSError>()],
            "A file that cannot be read or written.",
        )?;
        let numerical = make_class(
            py,
            "NumericalError",
            &[base.bind(py), &py.get_type::<PyRuntimeError>()],
            "Numerical breakdown inside the filter (a covariance lost positive definiteness, an \
             innovation covariance became singular, a truncation kept no probability mass).",
        )?;
        Ok(Classes { base, value, unknown_name, io, numerical })
    })
}

/// Adds the exception classes to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let c = classes(py)?;
    m.add("HandfitError", c.base.bind(py))?;
    m.add("HandfitValueError", c.value.bind(py))?;
    m.add("UnknownNameError", c.unknown_name.bind(py))?;
    m.add("HandfitIOError", c.io.bind(py))?;
    m.add("NumericalError", c.numerical.bind(py))?;
    Ok(())
}

/// Which handfit exception class to raise.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Class {
    Value,
    UnknownName,
    Io,
    Numerical,
}

/// Builds a handfit exception of `class` with `message` and `kind` attribute.
pub(crate) fn raise(class: Class, kind: &str, message: String) -> PyErr {
    Python::attach(|py| {
        let classes = match classes(py) {
            Ok(c) => c,
            Err(e) => return e,
        };
        let ty = match class {
            Class::Value => &classes.value,
            Class::UnknownName => &classes.unknown_name,
            Class::Io => &classes.io,
            Class::Numerical => &classes.numerical,
        };
        let err = PyErr::from_type(ty.bind(py).clone(), (message,));
        if let Err(e) = err.value(py).setattr("kind", kind) {
            return e;
        }
        err
    })
}

/// A [`Class::Value`] error raised by a check in the bindings.
pub(crate) fn value_error(kind: &str, message: impl Into<String>) -> PyErr {
    raise(Class::Value, kind, message.into())
}

/// The exception class and `kind` of a `CoreError` variant.
fn core_class(e: &CoreError) -> (Class, &'static str) {
    match e {
        CoreError::DimensionMismatch { .. } => (Class::Value, "DimensionMismatch"),
        CoreError::NonFinite { .. } => (Class::Value, "NonFinite"),
        CoreError::UnknownName { .. } => (Class::UnknownName, "UnknownName"),
        CoreError::EmptyBounds { .. } => (Class::Value, "EmptyBounds"),
        CoreError::InvalidConstraint { .. } => (Class::Value, "InvalidConstraint"),
        CoreError::Infeasible { .. } => (Class::Value, "Infeasible"),
        CoreError::NotPositiveDefinite { .. } => (Class::Value, "NotPositiveDefinite"),
        CoreError::InvalidModel(_) => (Class::Value, "InvalidModel"),
        CoreError::InvalidParameter { .. } => (Class::Value, "InvalidParameter"),
        CoreError::Parse { .. } => (Class::Value, "Parse"),
        CoreError::Io { .. } => (Class::Io, "Io"),
        CoreError::Numerical { .. } => (Class::Numerical, "Numerical"),
    }
}

/// Maps every `CoreError` variant to its Python exception; the message is the Rust one.
pub(crate) fn core_err(e: CoreError) -> PyErr {
    let (class, kind) = core_class(&e);
    raise(class, kind, e.to_string())
}

/// `Result<T, CoreError>` → `PyResult<T>`.
pub(crate) trait CoreResultExt<T> {
    /// Converts the error with [`core_err`].
    fn py_err(self) -> PyResult<T>;
}

impl<T> CoreResultExt<T> for handfit_core::error::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(core_err)
    }
}

/// Maps every `VisionError` variant to its Python exception: a file that cannot be read or
/// decoded (missing, too large, not a PNG, truncated, corrupt, beyond the size limits) is
/// a `HandfitIOError` (as PIL raises `OSError` for an image it cannot identify); a
/// silhouette without a hand, a bad mask or setting, an image asked for above the size
/// limit a `HandfitValueError`; a core error
/// as [`core_err`]. The message is the Rust one.
pub(crate) fn vision_err(e: VisionError) -> PyErr {
    let (class, kind) = match &e {
        VisionError::Io { .. } => (Class::Io, "Io"),
        VisionError::FileTooLarge { .. } => (Class::Io, "FileTooLarge"),
        VisionError::EmptyFile { .. } => (Class::Io, "EmptyFile"),
        VisionError::NotPng { .. } => (Class::Io, "NotPng"),
        VisionError::Truncated { .. } => (Class::Io, "Truncated"),
        VisionError::StreamTruncated { .. } => (Class::Io, "StreamTruncated"),
        VisionError::StreamFrameTooLarge { .. } => (Class::Io, "StreamFrameTooLarge"),
        VisionError::Corrupt { .. } => (Class::Io, "Corrupt"),
        VisionError::TooLarge { .. } => (Class::Io, "TooLarge"),
        VisionError::AllocationLimit { .. } => (Class::Io, "AllocationLimit"),
        VisionError::SizeLimit { .. } => (Class::Value, "SizeLimit"),
        VisionError::TooSmall { .. } => (Class::Io, "TooSmall"),
        VisionError::UnsupportedFormat { .. } => (Class::Io, "UnsupportedFormat"),
        VisionError::PlaneSize { .. } => (Class::Value, "PlaneSize"),
        VisionError::FrameSizeMismatch { .. } => (Class::Value, "FrameSizeMismatch"),
        VisionError::ValueRange { .. } => (Class::Value, "ValueRange"),
        VisionError::NoForeground { .. } => (Class::Value, "NoForeground"),
        VisionError::AllForeground { .. } => (Class::Value, "AllForeground"),
        VisionError::PalmTooSmall { .. } => (Class::Value, "PalmTooSmall"),
        VisionError::InvalidConfig { .. } => (Class::Value, "InvalidConfig"),
        VisionError::BackgroundUnreadable { .. } => (Class::Io, "BackgroundUnreadable"),
        VisionError::BackgroundSizeMismatch { .. } => (Class::Value, "BackgroundSizeMismatch"),
        VisionError::TooFewBackgroundFrames { .. } => (Class::Value, "TooFewBackgroundFrames"),
        VisionError::NoBackground { .. } => (Class::Value, "NoBackground"),
        VisionError::Core { source, .. } => core_class(source),
        _ => (Class::Value, "Vision"),
    };
    raise(class, kind, e.to_string())
}

/// `Result<T, VisionError>` → `PyResult<T>`.
pub(crate) trait VisionResultExt<T> {
    /// Converts the error with [`vision_err`].
    fn py_vision_err(self) -> PyResult<T>;
}

impl<T> VisionResultExt<T> for handfit_vision::Result<T> {
    fn py_vision_err(self) -> PyResult<T> {
        self.map_err(vision_err)
    }
}
