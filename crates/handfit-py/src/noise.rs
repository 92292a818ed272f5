//! `ObsNoise` and `ProcessNoise`.

use handfit_core::tracker::{ObsNoise, ProcessNoise};
use pyo3::prelude::*;

use crate::convert::mat_out;
use crate::errors::CoreResultExt;
use crate::model::PyHandModel;

/// Observation noise std per kind of entry (DESIGN.md §4). Values are checked (positive,
/// finite) here, as in `scaled_variance`: a bad one raises HandfitValueError naming the
/// field.
///
/// Args:
///     position: Image positions, px (default 1.0).
///     angle: Line angles α, rad (default 0.01).
///     offset: Line offsets ρ, px (default 1.0).
#[pyclass(name = "ObsNoise", module = "handfit", frozen, eq)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyObsNoise {
    pub(crate) inner: ObsNoise,
}

#[pymethods]
impl PyObsNoise {
    #[new]
    #[pyo3(
        signature = (position = ObsNoise::default().position, angle = ObsNoise::default().angle, offset = ObsNoise::default().offset),
        text_signature = "(position=1.0, angle=0.01, offset=1.0)"
    )]
    fn new(position: f64, angle: f64, offset: f64) -> PyResult<Self> {
        let inner = ObsNoise { position, angle, offset };
        inner.validate().py_err()?;
        Ok(PyObsNoise { inner })
    }

    /// Std of image positions (px).
    #[getter]
    fn position(&self) -> f64 {
        self.inner.position
    }
    /// Std of line angles (rad).
    #[getter]
    fn angle(&self) -> f64 {
        self.inner.angle
    }
    /// Std of line offsets (px).
    #[getter]
    fn offset(&self) -> f64 {
        self.inner.offset
    }

    /// The same noise with every variance multiplied by `factor` (std by √factor); the
    /// paper's filter uses twice the true variance.
    fn scaled_variance(&self, factor: f64) -> PyResult<Self> {
        let inner = self.inner.scaled_variance(factor);
        inner.validate().py_err()?;
        Ok(PyObsNoise { inner })
    }

    fn __repr__(&self) -> String {
        let n = self.inner;
        format!("ObsNoise(position={:?}, angle={:?}, offset={:?})", n.position, n.angle, n.offset)
    }
}

/// Per-frame white-acceleration noise std per pose group (DESIGN.md §3): each pose
/// coordinate and its velocity receive `σ² [[1/4, 1/2], [1/2, 1]]`. Values are checked
/// (≥ 0, finite) here: a bad one raises HandfitValueError naming the field.
///
/// Args:
///     translation: Wrist translation, px/frame² (default 1.0).
///     quaternion: Quaternion components, 1/frame² (default 0.005).
///     angle: Joint angles, rad/frame² (default 0.02).
///     shape: Shape random walk, px/frame (default 0.01: the true shape is time-invariant;
///         the walk stands for the filter's own systematic errors over long runs).
///     shape_floor: Extra shape variance per frame for numerical health, px² (default 1e-10).
#[pyclass(name = "ProcessNoise", module = "handfit", frozen, eq)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyProcessNoise {
    pub(crate) inner: ProcessNoise,
}

#[pymethods]
impl PyProcessNoise {
    #[new]
    #[pyo3(
        signature = (
            translation = ProcessNoise::default().translation,
            quaternion = ProcessNoise::default().quaternion,
            angle = ProcessNoise::default().angle,
            shape = ProcessNoise::default().shape,
            shape_floor = ProcessNoise::default().shape_floor,
        ),
        text_signature = "(translation=1.0, quaternion=0.005, angle=0.02, shape=0.01, shape_floor=1e-10)"
    )]
    fn new(translation: f64, quaternion: f64, angle: f64, shape: f64, shape_floor: f64) -> PyResult<Self> {
        let inner = ProcessNoise { translation, quaternion, angle, shape, shape_floor };
        inner.validate().py_err()?;
        Ok(PyProcessNoise { inner })
    }

    /// Translation acceleration std (px/frame²).
    #[getter]
    fn translation(&self) -> f64 {
        self.inner.translation
    }
    /// Quaternion acceleration std (1/frame²).
    #[getter]
    fn quaternion(&self) -> f64 {
        self.inner.quaternion
    }
    /// Joint-angle acceleration std (rad/frame²).
    #[getter]
    fn angle(&self) -> f64 {
        self.inner.angle
    }
    /// Shape random-walk std (px/frame).
    #[getter]
    fn shape(&self) -> f64 {
        self.inner.shape
    }
    /// Extra shape variance per frame (px²).
    #[getter]
    fn shape_floor(&self) -> f64 {
        self.inner.shape_floor
    }

    /// The dense process-noise covariance U (d, d) for `model`.
    fn matrix<'py>(&self, py: Python<'py>, model: &PyHandModel) -> Bound<'py, PyAny> {
        mat_out(py, &self.inner.matrix(&model.layout())).into_any()
    }

    fn __repr__(&self) -> String {
        let n = self.inner;
        format!(
            "ProcessNoise(translation={:?}, quaternion={:?}, angle={:?}, shape={:?}, shape_floor={:?})",
            n.translation, n.quaternion, n.angle, n.shape, n.shape_floor
        )
    }
}
