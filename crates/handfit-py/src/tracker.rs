//! `Tracker`: the constrained multiple-hypothesis EKF.

use handfit_core::observation::Observation;
use handfit_core::tracker::{
    CurvatureInflation, FixedLagSmoother, FoldScope, LimitFeedback, SmootherConfig, Tracker, TrackerConfig,
    UpdateMethod,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{mat_out, matrix, vec_out, vector};
use crate::errors::{value_error, CoreResultExt};
use crate::estimate::PyEstimate;
use crate::model::{PyConstraints, PyHandModel};
use crate::noise::{PyObsNoise, PyProcessNoise};
use crate::observation::PyObservation;

/// Linearisations of the default iterated update.
fn default_iterations() -> usize {
    match UpdateMethod::default() {
        UpdateMethod::Iterated { max_iterations, .. } => max_iterations,
        UpdateMethod::Ekf => 1,
    }
}

/// Convergence tolerance of the default iterated update.
fn default_tolerance() -> f64 {
    match UpdateMethod::default() {
        UpdateMethod::Iterated { tolerance, .. } => tolerance,
        UpdateMethod::Ekf => 0.0,
    }
}

fn update_method(update: &str, max_iterations: usize, tolerance: f64) -> PyResult<UpdateMethod> {
    match update {
        "ekf" => Ok(UpdateMethod::Ekf),
        "iterated" => Ok(UpdateMethod::Iterated { max_iterations, tolerance }),
        other => Err(value_error(
            "InvalidParameter",
            format!("invalid parameter update: must be \"iterated\" or \"ekf\" (got {other:?})"),
        )),
    }
}

/// What a second thread gets when it calls a method of a Tracker that another thread is
/// inside (pyo3's own messages are "Already borrowed" and "Already mutably borrowed").
pub(crate) const TRACKER_BUSY: &str = "this Tracker is in use by another thread: a Tracker is not shareable between \
     threads; give each thread its own (Tracker.copy() makes an independent one)";

/// The same for a FixedLagSmoother.
pub(crate) const SMOOTHER_BUSY: &str = "this FixedLagSmoother is in use by another thread: a FixedLagSmoother is not \
     shareable between threads; give each thread its own (FixedLagSmoother.copy() makes an independent one)";

fn busy(message: &'static str) -> PyErr {
    pyo3::exceptions::PyRuntimeError::new_err(message)
}

/// `slf` borrowed for a mutating call, or a RuntimeError saying that a Tracker is not
/// shareable between threads.
fn exclusive<'py>(slf: &Bound<'py, PyTracker>) -> PyResult<PyRefMut<'py, PyTracker>> {
    slf.try_borrow_mut().map_err(|_| busy(TRACKER_BUSY))
}

/// `slf` borrowed for reading (another thread may be stepping it), or the same RuntimeError.
fn shared<'py>(slf: &Bound<'py, PyTracker>) -> PyResult<PyRef<'py, PyTracker>> {
    slf.try_borrow().map_err(|_| busy(TRACKER_BUSY))
}

/// [`exclusive`] for a FixedLagSmoother.
fn smoother_exclusive<'py>(slf: &Bound<'py, PyFixedLagSmoother>) -> PyResult<PyRefMut<'py, PyFixedLagSmoother>> {
    slf.try_borrow_mut().map_err(|_| busy(SMOOTHER_BUSY))
}

/// [`shared`] for a FixedLagSmoother.
fn smoother_shared<'py>(slf: &Bound<'py, PyFixedLagSmoother>) -> PyResult<PyRef<'py, PyFixedLagSmoother>> {
    slf.try_borrow().map_err(|_| busy(SMOOTHER_BUSY))
}

/// The constrained multiple-hypothesis EKF of Shimada et al. (DESIGN.md §6–7).
///
/// Per frame and per hypothesis: predict (constant velocity) → truncate the prediction by
/// the constraints → EKF update with the observation's present entries. Where a finger
/// segment is ambiguous in depth, a mirrored hypothesis is spawned; hypotheses that
/// violate a constraint are rejected, survivors truncated, weighted by their innovation
/// likelihood, merged and capped. The reported estimate is the most probable hypothesis.
///
/// Every method that does real work releases the GIL, so trackers in different threads
/// run in parallel. One tracker must not be used from two threads at once: a call (any
/// method or property) while another thread is inside a method raises RuntimeError saying
/// that a Tracker is not shareable between threads; `copy()` gives each thread its own.
///
/// Args:
///     model: The hand model.
///     constraints: Constraints on the state (copied).
///     mean: Initial mean, shape (d,).
///     cov: Initial covariance, shape (d, d), symmetric positive definite.
///     obs_noise: Observation noise the filter assumes (default ObsNoise()).
///     process_noise: Process noise (default ProcessNoise()).
///     skip: Truncation skip threshold c_skip: a constraint farther than this many std
///         on every bounded side is not applied.
///     max_hypotheses: Most hypotheses kept (1 disables the multiple-hypothesis logic).
///     fixed_scale: Known weak-perspective scale s = |q|² to hold fixed, or None (free).
///     update: "iterated" (iterated EKF, relinearised at the posterior mean) or "ekf"
///         (the paper's single linearisation at the prediction).
///     max_iterations: Most linearisations of the iterated update.
///     tolerance: Convergence tolerance of the iterated update: largest mean change, per state entry, in prior standard deviations.
///     ambiguity_threshold: κ below which a segment is depth-ambiguous, in [0, 1].
///     reject_threshold: A hypothesis violating a constraint by more than this many std
///         is rejected.
///     merge_distance: Hypotheses closer than this many pooled std in every entry merge.
///     prune_weight: Hypotheses whose normalised weight falls below this are pruned.
///     robust_threshold: Huber threshold (in normalised innovation units) beyond which an
///         entry is down-weighted; None for the plain Gaussian update.
///     pose_limits: How joint limits act on the recursion: "when_violated" (cut it only
///         when its mean leaves the limits; the limits always shape the linearisation
///         point and the reported estimate), "when_mostly_outside" (also when a limit's
///         range holds less than half the belief, as after frames without entries) or
///         "every_frame" (the paper's: cut every prediction, which compounds the same cut
///         frame after frame).
///     curvature_inflation: Whether the update inflates entries' noise by the curvature of
///         the observation over the prior's spread: "off" (the plain update), "full" (every
///         entry along every principal direction of the prior; about 8× the step's cost),
///         "fingers" (each finger's entries along its joint angles' block) or
///         "fingers_damped" (the same, each direction's curvature taken over the spread the
///         entry's own update leaves). docs/findings/honest-bands.md gives what each meets.
///     fold_correction: After the update, give each flexion angle within skip std of a
///         joint limit the mean and variance of its exact posterior along the update's
///         regression line on it (where a segment lies in the image plane the view holds
///         the flexion only to second order and the linearised update misplaces it; up to
///         41 linearisations per such angle and frame). Only angles whose own record
///         entries fit their prediction (chi-square at 0.99) are corrected.
///         docs/findings/honest-bands.md, "At the joint limits" and "The fold correction's
///         gate", gives its figures.
///     fold_scope: Which entries the fold correction moves: "state" (every entry by its
///         regression on the corrected angle, the scale and the lengths among them) or
///         "finger" (only the corrected finger's angles and their velocities; the rest keeps
///         its mean and covariance).
///
/// Raises:
///     HandfitValueError: Wrong sizes, NaN, a covariance that is not symmetric positive
///         definite, infeasible constraints, or an invalid setting.
#[pyclass(name = "Tracker", module = "handfit")]
#[derive(Debug, Clone)]
pub struct PyTracker {
    pub(crate) inner: Tracker,
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(
        signature = (
            model, constraints, mean, cov, *,
            obs_noise = None,
            process_noise = None,
            skip = TrackerConfig::default().skip,
            max_hypotheses = TrackerConfig::default().max_hypotheses,
            fixed_scale = None,
            update = "iterated",
            max_iterations = default_iterations(),
            tolerance = default_tolerance(),
            ambiguity_threshold = TrackerConfig::default().ambiguity_threshold,
            reject_threshold = TrackerConfig::default().reject_threshold,
            merge_distance = TrackerConfig::default().merge_distance,
            prune_weight = TrackerConfig::default().prune_weight,
            robust_threshold = TrackerConfig::default().robust_threshold,
            pose_limits = TrackerConfig::default().pose_limits.name(),
            curvature_inflation = TrackerConfig::default().curvature_inflation.name(),
            fold_correction = TrackerConfig::default().fold_correction,
            fold_scope = TrackerConfig::default().fold_scope.name(),
        ),
        text_signature = "(model, constraints, mean, cov, *, obs_noise=None, process_noise=None, skip=3.0, max_hypotheses=4, \
                          fixed_scale=None, update='iterated', max_iterations=3, tolerance=0.1, ambiguity_threshold=0.25, \
                          reject_threshold=3.0, merge_distance=1.0, prune_weight=0.001, robust_threshold=4.0, \
                          pose_limits='when_violated', curvature_inflation='off', fold_correction=False, \
                          fold_scope='state')"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyHandModel,
        constraints: &PyConstraints,
        mean: &Bound<'_, PyAny>,
        cov: &Bound<'_, PyAny>,
        obs_noise: Option<PyRef<'_, PyObsNoise>>,
        process_noise: Option<PyRef<'_, PyProcessNoise>>,
        skip: f64,
        max_hypotheses: usize,
        fixed_scale: Option<f64>,
        update: &str,
        max_iterations: usize,
        tolerance: f64,
        ambiguity_threshold: f64,
        reject_threshold: f64,
        merge_distance: f64,
        prune_weight: f64,
        robust_threshold: Option<f64>,
        pose_limits: &str,
        curvature_inflation: &str,
        fold_correction: bool,
        fold_scope: &str,
    ) -> PyResult<Self> {
        let mean = vector(mean, "mean")?;
        let cov = matrix(cov, "cov")?;
        let config = TrackerConfig {
            process_noise: process_noise.map_or_else(Default::default, |n| n.inner),
            obs_noise: obs_noise.map_or_else(Default::default, |n| n.inner),
            skip,
            max_hypotheses,
            fixed_scale,
            ambiguity_threshold,
            reject_threshold,
            merge_distance,
            prune_weight,
            update: update_method(update, max_iterations, tolerance)?,
            robust_threshold,
            pose_limits: LimitFeedback::parse(pose_limits).map_err(|_| {
                value_error(
                    "InvalidParameter",
                    format!(
                        "invalid parameter pose_limits: must be \"when_violated\", \"when_mostly_outside\" or \"every_frame\" (got {pose_limits:?})"
                    ),
                )
            })?,
            curvature_inflation: CurvatureInflation::parse(curvature_inflation).map_err(|_| {
                value_error(
                    "InvalidParameter",
                    format!(
                        "invalid parameter curvature_inflation: must be \"off\", \"full\", \"fingers\" or \
                         \"fingers_damped\" (got {curvature_inflation:?})"
                    ),
                )
            })?,
            fold_correction,
            fold_scope: FoldScope::parse(fold_scope).map_err(|_| {
                value_error(
                    "InvalidParameter",
                    format!("invalid parameter fold_scope: must be \"state\" or \"finger\" (got {fold_scope:?})"),
                )
            })?,
        };
        let (model, constraints) = (model.inner.clone(), constraints.inner.clone());
        let inner = py.detach(|| Tracker::new(model, constraints, mean, cov, config)).py_err()?;
        Ok(PyTracker { inner })
    }

    /// One full step: predict → truncate → update with `obs`.
    ///
    /// Args:
    ///     obs: This frame's observation; None for a pure prediction step.
    ///
    /// Returns:
    ///     Estimate: the estimate after the step.
    ///
    /// Raises:
    ///     HandfitValueError: The observation does not fit the model (the tracker is left
    ///         unchanged).
    ///     NumericalError: Numerical breakdown; the tracker is then left exactly as it
    ///         was before the call (frame counter included).
    #[pyo3(signature = (obs=None))]
    fn step(slf: &Bound<'_, Self>, py: Python<'_>, obs: Option<PyRef<'_, PyObservation>>) -> PyResult<PyEstimate> {
        let mut guard = exclusive(slf)?;
        let this = &mut *guard;
        let empty = Observation::empty();
        let o = obs.as_ref().map_or(&empty, |o| &o.inner);
        let est = py.detach(|| this.inner.step(o)).py_err()?;
        Ok(PyEstimate::new(est, this.inner.constraints()))
    }

    /// Same as `step` without building an Estimate (cheaper when only the final
    /// estimate is needed).
    #[pyo3(signature = (obs=None))]
    fn advance(slf: &Bound<'_, Self>, py: Python<'_>, obs: Option<PyRef<'_, PyObservation>>) -> PyResult<()> {
        let mut guard = exclusive(slf)?;
        let this = &mut *guard;
        let empty = Observation::empty();
        let o = obs.as_ref().map_or(&empty, |o| &o.inner);
        py.detach(|| this.inner.advance(o)).py_err()
    }

    /// Steps through `observations` inside Rust (`advance`, or `step` with `estimate=True`)
    /// and returns the seconds that loop took, measured in Rust around the calls only.
    ///
    /// For benchmarks: the Python-call overhead of `Tracker.advance` is its per-call time
    /// minus this per frame, both measured in the same process on the same data (the
    /// observations are copied before the clock starts).
    ///
    /// Raises:
    ///     HandfitValueError: An observation does not fit the model.
    ///     NumericalError: Numerical breakdown; the tracker is then left as it was after
    ///         the last step that succeeded (the failed one changes nothing).
    #[pyo3(signature = (observations, estimate=false))]
    fn timed_steps(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        observations: Vec<PyRef<'_, PyObservation>>,
        estimate: bool,
    ) -> PyResult<f64> {
        let mut guard = exclusive(slf)?;
        let this = &mut *guard;
        let obs: Vec<Observation> = observations.iter().map(|o| o.inner.clone()).collect();
        py.detach(|| -> handfit_core::error::Result<f64> {
            let start = std::time::Instant::now();
            for o in &obs {
                if estimate {
                    std::hint::black_box(this.inner.step(o)?);
                } else {
                    this.inner.advance(o)?;
                }
            }
            Ok(start.elapsed().as_secs_f64())
        })
        .py_err()
    }

    /// Prediction of every hypothesis (x ← A x, P ← A P Aᵀ + U); increments `frame`.
    fn predict(slf: &Bound<'_, Self>, py: Python<'_>) -> PyResult<()> {
        let mut guard = exclusive(slf)?;
        let this = &mut *guard;
        py.detach(|| this.inner.predict()).py_err()
    }

    /// Truncation of every hypothesis by the constraints.
    ///
    /// Raises:
    ///     NumericalError: A truncation kept no probability mass; the tracker is then left
    ///         as it was.
    fn truncate(slf: &Bound<'_, Self>, py: Python<'_>) -> PyResult<()> {
        let mut guard = exclusive(slf)?;
        let this = &mut *guard;
        py.detach(|| this.inner.truncate()).py_err()
    }

    /// Measurement update of every hypothesis with the present entries of `obs`
    /// (including hypothesis creation, rejection, weighting, merging and capping).
    ///
    /// Raises:
    ///     HandfitValueError: The observation does not fit the model (the tracker is left
    ///         unchanged).
    ///     NumericalError: Numerical breakdown; the tracker is then left exactly as it
    ///         was before the call (frame counter included).
    fn update(slf: &Bound<'_, Self>, py: Python<'_>, obs: PyRef<'_, PyObservation>) -> PyResult<()> {
        let mut guard = exclusive(slf)?;
        let this = &mut *guard;
        let o = &obs.inner;
        py.detach(|| this.inner.update(o)).py_err()
    }

    /// The current estimate (most probable hypothesis, all hypotheses, diagnostics of
    /// the latest step).
    fn estimate(slf: &Bound<'_, Self>, py: Python<'_>) -> PyResult<PyEstimate> {
        let guard = shared(slf)?;
        let this = &*guard;
        let est = py.detach(|| this.inner.estimate());
        Ok(PyEstimate::new(est, this.inner.constraints()))
    }

    /// Replaces the belief by a single hypothesis N(mean, cov), validated as in the
    /// constructor.
    fn reset(slf: &Bound<'_, Self>, py: Python<'_>, mean: &Bound<'_, PyAny>, cov: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut guard = exclusive(slf)?;
        let this = &mut *guard;
        let mean = vector(mean, "mean")?;
        let cov = matrix(cov, "cov")?;
        py.detach(|| this.inner.reset(mean, cov)).py_err()
    }

    /// An independent copy of the tracker and its hypotheses.
    fn copy(slf: &Bound<'_, Self>) -> PyResult<Self> {
        Ok(shared(slf)?.clone())
    }

    /// Number of steps (predictions) taken.
    #[getter]
    fn frame(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(shared(slf)?.inner.frame())
    }

    /// Number of live hypotheses.
    #[getter]
    fn hypothesis_count(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(shared(slf)?.inner.hypothesis_count())
    }

    /// Mean of the most probable hypothesis, shape (d,).
    #[getter]
    fn mean<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(vec_out(py, shared(slf)?.inner.mean().as_slice()).into_any())
    }

    /// Covariance of the most probable hypothesis, shape (d, d).
    #[getter]
    fn cov<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(mat_out(py, &shared(slf)?.inner.cov()).into_any())
    }

    /// The model (a copy).
    #[getter]
    fn model(slf: &Bound<'_, Self>) -> PyResult<PyHandModel> {
        Ok(PyHandModel { inner: shared(slf)?.inner.model().clone() })
    }

    /// The constraints (a copy).
    #[getter]
    fn constraints(slf: &Bound<'_, Self>) -> PyResult<PyConstraints> {
        Ok(PyConstraints::from_set(shared(slf)?.inner.constraints().clone()))
    }

    /// The settings as a dict (keys as the constructor's keyword arguments).
    #[getter]
    fn config<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let guard = shared(slf)?;
        let c = guard.inner.config();
        let d = PyDict::new(py);
        d.set_item("obs_noise", PyObsNoise { inner: c.obs_noise })?;
        d.set_item("process_noise", PyProcessNoise { inner: c.process_noise })?;
        d.set_item("skip", c.skip)?;
        d.set_item("max_hypotheses", c.max_hypotheses)?;
        d.set_item("fixed_scale", c.fixed_scale)?;
        match c.update {
            UpdateMethod::Ekf => {
                d.set_item("update", "ekf")?;
                d.set_item("max_iterations", 1)?;
                d.set_item("tolerance", 0.0)?;
            }
            UpdateMethod::Iterated { max_iterations, tolerance } => {
                d.set_item("update", "iterated")?;
                d.set_item("max_iterations", max_iterations)?;
                d.set_item("tolerance", tolerance)?;
            }
        }
        d.set_item("ambiguity_threshold", c.ambiguity_threshold)?;
        d.set_item("reject_threshold", c.reject_threshold)?;
        d.set_item("merge_distance", c.merge_distance)?;
        d.set_item("prune_weight", c.prune_weight)?;
        d.set_item("robust_threshold", c.robust_threshold)?;
        d.set_item("pose_limits", c.pose_limits.name())?;
        d.set_item("curvature_inflation", c.curvature_inflation.name())?;
        d.set_item("fold_correction", c.fold_correction)?;
        d.set_item("fold_scope", c.fold_scope.name())?;
        Ok(d)
    }

    fn __repr__(slf: &Bound<'_, Self>) -> PyResult<String> {
        let this = shared(slf)?;
        Ok(format!(
            "Tracker(model={:?}, frame={}, hypotheses={}, constraints={})",
            this.inner.model().name,
            this.inner.frame(),
            this.inner.hypothesis_count(),
            this.inner.constraints().len()
        ))
    }
}

/// A fixed-lag smoother around the filter: the estimator whose uncertainty stays honest
/// where the filter's frozen linearisations make it over-confident (docs/findings/consistency.md).
///
/// Each step runs the filter's step, then solves the last `lag` frames jointly by
/// Gauss–Newton (the window's first state and the constant-velocity model's accelerations,
/// every frame relinearised), started from the filter's trajectory, and reports the latest
/// state's MAP with its Laplace covariance; the frame leaving the window is marginalised.
/// Milliseconds per frame where the filter takes microseconds. With the tracker's
/// fixed_scale every window frame holds that scale. Like a Tracker, a smoother is not
/// shareable between threads (a call while another thread is inside `step` raises
/// RuntimeError saying so); `copy()` gives each thread its own.
///
/// Args:
///     tracker: A Tracker whose model, constraints and settings are used (copied; its
///         belief is not).
///     mean: The initial mean, shape (d,): the belief at the first frame given to `step`,
///         as for the tracker (that first step updates without predicting).
///     cov: The initial covariance, shape (d, d).
///     lag: Frames in the window (≥ 1).
///     max_iterations: Gauss–Newton iterations per window at most (≥ 1).
///     scale_invariant_motion: The quaternion accelerations' prior relative to the scale
///         (std σ_q·|q₀|), so that the motion model carries no information on the
///         unobservable scale (default); False for the filter's absolute prior.
///     constrained: Keep the tracker's constraints in every window MAP (default); the band
///         stays the data's and priors' alone.
///     truncate_reported: Report the window's Gaussian cut by those constraints (truncated
///         moments, like the filter's reported belief) instead; tighter bands (default False).
///     curvature_inflation: Inflate each window frame's finger entries by their curvature
///         over ±1σ of the filter's covariance at that frame along each finger's joint angles
///         (default True; False for the projection alone, docs/findings/honest-bands.md).
///
/// Raises:
///     HandfitValueError: A lag or iteration count of 0, a zero acceleration std, or a bad
///         initial Gaussian.
#[pyclass(name = "FixedLagSmoother", module = "handfit")]
#[derive(Debug, Clone)]
pub struct PyFixedLagSmoother {
    inner: FixedLagSmoother,
}

#[pymethods]
impl PyFixedLagSmoother {
    #[new]
    #[pyo3(
        signature = (tracker, mean, cov, *, lag = SmootherConfig::default().lag,
                     max_iterations = SmootherConfig::default().max_iterations,
                     scale_invariant_motion = SmootherConfig::default().scale_invariant_motion,
                     constrained = SmootherConfig::default().constrained,
                     truncate_reported = SmootherConfig::default().truncate_reported,
                     curvature_inflation = SmootherConfig::default().curvature_inflation),
        text_signature = "(tracker, mean, cov, *, lag=10, max_iterations=30, scale_invariant_motion=True, constrained=True, \
                          truncate_reported=False, curvature_inflation=True)"
    )]
    #[allow(clippy::too_many_arguments)] // Python keyword arguments, one Rust parameter each
    fn new(
        py: Python<'_>,
        tracker: &PyTracker,
        mean: &Bound<'_, PyAny>,
        cov: &Bound<'_, PyAny>,
        lag: usize,
        max_iterations: usize,
        scale_invariant_motion: bool,
        constrained: bool,
        truncate_reported: bool,
        curvature_inflation: bool,
    ) -> PyResult<Self> {
        let mean = vector(mean, "mean")?;
        let cov = matrix(cov, "cov")?;
        let t = &tracker.inner;
        let (model, constraints, config) = (t.model().clone(), t.constraints().clone(), *t.config());
        let sc = SmootherConfig {
            lag,
            max_iterations,
            scale_invariant_motion,
            constrained,
            truncate_reported,
            curvature_inflation,
            ..SmootherConfig::default()
        };
        let inner = py.detach(|| FixedLagSmoother::new(model, constraints, mean, cov, config, sc)).py_err()?;
        Ok(PyFixedLagSmoother { inner })
    }

    /// Takes one frame and returns the smoothed estimate of it.
    ///
    /// Raises:
    ///     HandfitValueError: The observation does not fit the model (nothing changes).
    ///     NumericalError: A Gauss–Newton system is not positive definite.
    fn step(slf: &Bound<'_, Self>, py: Python<'_>, obs: PyRef<'_, PyObservation>) -> PyResult<PyEstimate> {
        let mut guard = smoother_exclusive(slf)?;
        let this = &mut *guard;
        let o = &obs.inner;
        let est = py.detach(|| this.inner.step(o)).py_err()?;
        Ok(PyEstimate::new(est, this.inner.tracker().constraints()))
    }

    /// An independent copy of the smoother: its filter, window and settings.
    fn copy(slf: &Bound<'_, Self>) -> PyResult<Self> {
        Ok(smoother_shared(slf)?.clone())
    }

    /// The wrapped filter's current estimate (the window's starting trajectory).
    fn filter_estimate(slf: &Bound<'_, Self>) -> PyResult<PyEstimate> {
        let this = smoother_shared(slf)?;
        Ok(PyEstimate::new(this.inner.tracker().estimate(), this.inner.tracker().constraints()))
    }

    /// Frames in the current window.
    #[getter]
    fn window_len(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(smoother_shared(slf)?.inner.window_len())
    }

    /// The window length setting.
    #[getter]
    fn lag(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(smoother_shared(slf)?.inner.config().lag)
    }

    /// Gauss–Newton iterations of the latest window.
    #[getter]
    fn last_iterations(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(smoother_shared(slf)?.inner.last_iterations())
    }

    /// Frames at which the window could not be solved and restarted at the filter's belief.
    #[getter]
    fn restarts(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(smoother_shared(slf)?.inner.restarts())
    }

    fn __repr__(slf: &Bound<'_, Self>) -> PyResult<String> {
        let this = smoother_shared(slf)?;
        Ok(format!(
            "FixedLagSmoother(lag={}, window={}, frame={})",
            this.inner.config().lag,
            this.inner.window_len(),
            this.inner.tracker().frame()
        ))
    }
}
