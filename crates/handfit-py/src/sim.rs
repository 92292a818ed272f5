//! Synthetic sequences for experiments and tests: `Simulator`, `RoughPrior`,
//! `paper_hand_shape`.

use handfit_core::gaussian::Gaussian;
use handfit_core::prior::RoughPrior;
use handfit_core::sim::{self, MotionConfig, ObservedEntries, SimConfig, Simulator};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{mat_out, vec_out, vector};
use crate::errors::{value_error, CoreResultExt};
use crate::model::{PyConstraints, PyHandModel};
use crate::noise::PyObsNoise;
use crate::observation::PyObservation;

/// `"paper"`, `"all"`, or a dict with keys `wrist`, `joints` (4 bools), `axes` (4 bools),
/// `palm_lines`.
fn observed_entries(obj: &Bound<'_, PyAny>) -> PyResult<ObservedEntries> {
    if let Ok(name) = obj.extract::<String>() {
        return match name.as_str() {
            "paper" => Ok(ObservedEntries::paper()),
            "all" => Ok(ObservedEntries::all()),
            other => Err(value_error(
                "InvalidParameter",
                format!("observed: expected \"paper\", \"all\" or a dict, got {other:?}"),
            )),
        };
    }
    let d = obj
        .cast::<PyDict>()
        .map_err(|_| value_error("InvalidParameter", "observed: expected \"paper\", \"all\" or a dict"))?;
    let mut o = ObservedEntries { wrist: false, joints: [false; 4], axes: [false; 4], palm_lines: false };
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        match key.as_str() {
            "wrist" => o.wrist = v.extract()?,
            "joints" => o.joints = v.extract()?,
            "axes" => o.axes = v.extract()?,
            "palm_lines" => o.palm_lines = v.extract()?,
            other => {
                return Err(value_error(
                    "InvalidParameter",
                    format!("observed: unknown key {other:?} (wrist, joints, axes, palm_lines)"),
                ))
            }
        }
    }
    Ok(o)
}

/// A seeded synthetic sequence (the paper's §6–7 experiment): smooth true motions that
/// reach the constraint limits, a slowly turning palm, and noisy observation records.
///
/// Args:
///     model: The hand model.
///     constraints: Constraints the joint angles respect (their ranges are swept).
///     shape: True shape (r_f_k ..., palm_w, palm_h, palm_d), shape (3F + 3,).
///     seed: Random seed (motion phases and noise).
///     noise: True observation noise (default ObsNoise()).
///     observed: Which entries are reported: "paper" (wrist, fingertips, finger-segment
///         axes, palm edges), "all", or a dict {wrist, joints, axes, palm_lines} with 4
///         bools for joints and axes.
///     min_segment_px: Axes of segments shorter than this in the image are not observed.
///     scale: Mean weak-perspective scale s.
///     scale_amplitude: Relative amplitude of the scale's variation (0 = constant).
///     centre: Image position (u, v) the wrist moves around, px (default (110, 120)).
///     translation_amplitude: Amplitude of the wrist's motion, px (default 15).
///
/// Iterating over a simulator yields `(truth, observation)` pairs without end.
#[pyclass(name = "Simulator", module = "handfit")]
#[derive(Debug, Clone)]
pub struct PySimulator {
    inner: Simulator,
    fingers: usize,
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(
        signature = (
            model, constraints, shape, *, seed = 0, noise = None, observed = None,
            min_segment_px = SimConfig::default().min_segment_px,
            scale = MotionConfig::default().scale,
            scale_amplitude = MotionConfig::default().scale_amplitude,
            centre = None,
            translation_amplitude = MotionConfig::default().translation_amplitude,
        ),
        text_signature = "(model, constraints, shape, *, seed=0, noise=None, observed='paper', min_segment_px=5.0, scale=1.0, \
                          scale_amplitude=0.0, centre=None, translation_amplitude=15.0)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        model: &PyHandModel,
        constraints: &PyConstraints,
        shape: &Bound<'_, PyAny>,
        seed: u64,
        noise: Option<PyRef<'_, PyObsNoise>>,
        observed: Option<&Bound<'_, PyAny>>,
        min_segment_px: f64,
        scale: f64,
        scale_amplitude: f64,
        centre: Option<(f64, f64)>,
        translation_amplitude: f64,
    ) -> PyResult<Self> {
        let shape = vector(shape, "shape")?;
        let mut motion = MotionConfig { scale, scale_amplitude, translation_amplitude, ..MotionConfig::default() };
        if let Some((u, v)) = centre {
            motion.centre = [u, v];
        }
        let config = SimConfig {
            seed,
            motion,
            observed: observed.map_or(Ok(ObservedEntries::paper()), observed_entries)?,
            noise: noise.map_or_else(Default::default, |n| n.inner),
            min_segment_px,
        };
        let inner = Simulator::new(&model.inner, &constraints.inner, shape.as_slice(), config).py_err()?;
        Ok(PySimulator { inner, fingers: model.inner.finger_count() })
    }

    /// The true state at frame `k` (pose, forward-difference velocity, shape), shape (d,).
    fn truth<'py>(&self, py: Python<'py>, k: usize) -> Bound<'py, PyAny> {
        let x = py.detach(|| self.inner.truth_at(k));
        vec_out(py, x.as_slice()).into_any()
    }

    /// The next frame.
    ///
    /// Returns:
    ///     tuple: (truth (d,), Observation).
    fn next<'py>(&mut self, py: Python<'py>) -> (Bound<'py, PyAny>, PyObservation) {
        let f = py.detach(|| self.inner.next_frame());
        (vec_out(py, f.truth.as_slice()).into_any(), PyObservation::from_core(f.observation, self.fingers))
    }

    /// A noisy observation of state `x` with the configured entries and noise.
    fn observe(&mut self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<PyObservation> {
        let x = vector(x, "x")?;
        let d = self.inner_dim();
        if x.len() != d {
            return Err(value_error("DimensionMismatch", format!("x: expected size {d}, got {}", x.len())));
        }
        let obs = py.detach(|| self.inner.observe(&x));
        Ok(PyObservation::from_core(obs, self.fingers))
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> (Bound<'py, PyAny>, PyObservation) {
        self.next(py)
    }
}

impl PySimulator {
    fn inner_dim(&self) -> usize {
        handfit_core::layout::StateLayout::new(self.fingers).dim()
    }
}

/// A rough prior (paper §6–7): each shape entry at the centre of its constrained range
/// with std = range/4 (entries without both bounds: the fallback shape with std 25 %),
/// the pose from a given state with the given stds, velocities 0 (mean) with their stds.
/// Every std must be positive and finite (a HandfitValueError naming the field otherwise).
///
/// Args:
///     translation_std: Std of tx, ty (px).
///     quaternion_std: Std of each quaternion component.
///     angle_std: Std of each joint angle (rad).
///     translation_velocity_std: Std of the translation velocity (px/frame).
///     quaternion_velocity_std: Std of the quaternion velocity (1/frame).
///     angle_velocity_std: Std of the joint-angle velocity (rad/frame).
#[pyclass(name = "RoughPrior", module = "handfit", frozen, get_all)]
#[derive(Debug, Clone, Copy)]
pub struct PyRoughPrior {
    /// Std of tx, ty (px).
    translation_std: f64,
    /// Std of each quaternion component.
    quaternion_std: f64,
    /// Std of each joint angle (rad).
    angle_std: f64,
    /// Std of the translation velocity (px/frame).
    translation_velocity_std: f64,
    /// Std of the quaternion velocity (1/frame).
    quaternion_velocity_std: f64,
    /// Std of the joint-angle velocity (rad/frame).
    angle_velocity_std: f64,
}

#[pymethods]
impl PyRoughPrior {
    #[new]
    #[pyo3(
        signature = (
            translation_std = RoughPrior::default().translation_std,
            quaternion_std = RoughPrior::default().quaternion_std,
            angle_std = RoughPrior::default().angle_std,
            translation_velocity_std = RoughPrior::default().translation_velocity_std,
            quaternion_velocity_std = RoughPrior::default().quaternion_velocity_std,
            angle_velocity_std = RoughPrior::default().angle_velocity_std,
        ),
        text_signature = "(translation_std=3.0, quaternion_std=0.03, angle_std=0.0872664626, translation_velocity_std=1.0, \
                          quaternion_velocity_std=0.005, angle_velocity_std=0.0349065850)"
    )]
    fn new(
        translation_std: f64,
        quaternion_std: f64,
        angle_std: f64,
        translation_velocity_std: f64,
        quaternion_velocity_std: f64,
        angle_velocity_std: f64,
    ) -> PyResult<Self> {
        let p = PyRoughPrior {
            translation_std,
            quaternion_std,
            angle_std,
            translation_velocity_std,
            quaternion_velocity_std,
            angle_velocity_std,
        };
        p.core().validate().py_err()?;
        Ok(p)
    }

    /// Mean and diagonal covariance of the prior.
    ///
    /// Args:
    ///     model: The hand model.
    ///     constraints: Constraints whose single-entry bounds centre the shape prior.
    ///     pose: A full state whose pose part is the prior pose (its velocity and shape
    ///         parts are ignored), shape (d,).
    ///     fallback_shape: Shape for entries without both bounds, shape (3F + 3,).
    ///
    /// Returns:
    ///     tuple: (mean (d,), cov (d, d)).
    fn build<'py>(
        &self,
        py: Python<'py>,
        model: &PyHandModel,
        constraints: &PyConstraints,
        pose: &Bound<'py, PyAny>,
        fallback_shape: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let pose = vector(pose, "pose")?;
        let fallback = vector(fallback_shape, "fallback_shape")?;
        let prior = self.core();
        let Gaussian { mean, cov } =
            prior.build(&model.inner, &constraints.inner, pose.as_slice(), fallback.as_slice()).py_err()?;
        Ok((vec_out(py, mean.as_slice()).into_any(), mat_out(py, &cov).into_any()))
    }

    fn __repr__(&self) -> String {
        format!(
            "RoughPrior(translation_std={:?}, quaternion_std={:?}, angle_std={:?}, translation_velocity_std={:?}, quaternion_velocity_std={:?}, angle_velocity_std={:?})",
            self.translation_std, self.quaternion_std, self.angle_std, self.translation_velocity_std, self.quaternion_velocity_std, self.angle_velocity_std
        )
    }
}

/// The true shape of one of the paper's two hands: r_0_3 = 35 px or 40 px (the nearer
/// of the two is taken), as (r_0_1, ..., r_1_3, palm_w, palm_h, palm_d), shape (9,).
///
/// Raises:
///     HandfitValueError: `r03` is not finite.
#[pyfunction]
pub fn paper_hand_shape<'py>(py: Python<'py>, r03: f64) -> PyResult<Bound<'py, PyAny>> {
    Ok(vec_out(py, &sim::paper_hand_shape(r03).py_err()?).into_any())
}

impl PyRoughPrior {
    /// The core settings.
    fn core(&self) -> RoughPrior {
        RoughPrior {
            translation_std: self.translation_std,
            quaternion_std: self.quaternion_std,
            angle_std: self.angle_std,
            translation_velocity_std: self.translation_velocity_std,
            quaternion_velocity_std: self.quaternion_velocity_std,
            angle_velocity_std: self.angle_velocity_std,
        }
    }
}

/// Adds the simulation classes and functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySimulator>()?;
    m.add_class::<PyRoughPrior>()?;
    m.add_function(wrap_pyfunction!(paper_hand_shape, m)?)?;
    Ok(())
}
