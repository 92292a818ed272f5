//! The vision pipeline: `load_silhouette`, `extract_features`, `render_silhouette`,
//! `observe`, `track_pngs` and the `Features`, `Protrusion`, `Candidate` classes.
//!
//! Masks are boolean numpy arrays of shape (H, W) (row j, column i; any array-like is
//! read as `numpy.asarray(x, dtype=bool)`). Points are (u, v) in px, image coordinates
//! of DESIGN.md §2; lines (α, ρ) as in §4.

use std::path::PathBuf;

use handfit_core::gaussian::Gaussian;
use handfit_core::tracker::{ObsNoise, ProcessNoise, SmootherConfig, TrackerConfig};
use handfit_vision::mask::{BackgroundConfig, Segment};
use handfit_vision::outline::OutlineConfig;
use handfit_vision::pipeline::{
    self, ImageScale, ObserveConfig, PipelineConfig, RecoveryConfig, TrackReport, TracksConfig,
};
use handfit_vision::render::{render_silhouette_with, RenderConfig};
use handfit_vision::{
    features_from_mask, load_silhouette as load_mask, FeatureConfig, Features, Mask, MaskConfig, Side, WristSource,
};
use nalgebra::DVector;
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLike2};
use pyo3::prelude::*;

use crate::convert::{matrix, vec_out, vector};
use crate::errors::{value_error, VisionResultExt};
use crate::estimate::PyEstimate;
use crate::model::{PyConstraints, PyHandModel};
use crate::noise::{PyObsNoise, PyProcessNoise};
use crate::observation::PyObservation;
use crate::tracker::PyTracker;

/// A boolean array-like as a mask.
fn mask_in(obj: &Bound<'_, PyAny>) -> PyResult<Mask> {
    let a: PyArrayLike2<'_, bool, AllowTypeChange> = obj.extract().map_err(|e| {
        value_error("NotAnArray", format!("mask: cannot be read as a 2-D array of booleans of shape (H, W) ({e})"))
    })?;
    let v = a.as_array();
    let (h, w) = v.dim();
    let (Ok(w32), Ok(h32)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(value_error("DimensionMismatch", format!("mask: shape ({h}, {w}) is too large")));
    };
    // A C-contiguous array is copied as one slice; anything else element by element.
    let data = v.as_slice().map_or_else(|| v.iter().copied().collect(), <[bool]>::to_vec);
    Mask::from_vec(w32, h32, data).py_vision_err()
}

/// A mask as a new boolean array of shape (H, W).
fn mask_out<'py>(py: Python<'py>, mask: &Mask) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let shape = (mask.height() as usize, mask.width() as usize);
    let a = Array2::from_shape_vec(shape, mask.as_slice().to_vec())
        .map_err(|e| value_error("DimensionMismatch", format!("mask: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// Reads a PNG file and extracts the hand's silhouette: threshold (Otsu, or `threshold`
/// as a fraction of full scale), clean-up, the largest connected component, holes filled.
///
/// Args:
///     path: The PNG file (gray, gray + alpha, RGB or RGBA, 8 or 16 bit).
///     threshold: A fixed level in [0, 1] of full scale, or None for Otsu's.
///     polarity: "auto" (the class touching fewer frame pixels is the hand), "bright" or
///         "dark".
///
/// Returns:
///     numpy.ndarray: bool, shape (H, W); True = hand.
///
/// Raises:
///     HandfitIOError: The file cannot be read, is not a PNG, is truncated or corrupt,
///         or its size is beyond the limits.
///     HandfitValueError: No foreground or everything foreground, or a bad setting.
#[pyfunction]
#[pyo3(signature = (path, *, threshold = None, polarity = "auto"))]
pub fn load_silhouette<'py>(
    py: Python<'py>,
    path: PathBuf,
    threshold: Option<f64>,
    polarity: &str,
) -> PyResult<Bound<'py, PyArray2<bool>>> {
    use handfit_vision::mask::{Polarity, Threshold};
    let polarity = match polarity {
        "auto" => Polarity::Auto,
        "bright" => Polarity::Bright,
        "dark" => Polarity::Dark,
        other => {
            return Err(value_error(
                "InvalidConfig",
                format!("polarity: must be \"auto\", \"bright\" or \"dark\" (got {other:?})"),
            ))
        }
    };
    let config = MaskConfig {
        threshold: threshold.map_or(Threshold::Otsu, Threshold::Level),
        polarity,
        ..MaskConfig::default()
    };
    let mask = py.detach(|| load_mask(&path, &config)).py_vision_err()?;
    mask_out(py, &mask)
}

/// A finger candidate: something narrow that sticks out of the palm.
#[pyclass(name = "Protrusion", module = "handfit", frozen, get_all)]
#[derive(Debug, Clone)]
pub struct PyProtrusion {
    /// The silhouette's tip (u, v), px.
    tip: (f64, f64),
    /// Where it leaves the palm (u, v), px.
    base: (f64, f64),
    /// Total-least-squares axis (α, ρ), directed base → tip (rad, px).
    axis: (f64, f64),
    /// Standard deviations of (α, ρ) from the fit's residuals.
    axis_std: (f64, f64),
    /// Median cross-section width, px (the rounded cap left out).
    width: f64,
    /// Tip to base, px.
    length: f64,
}

#[pymethods]
impl PyProtrusion {
    fn __repr__(&self) -> String {
        format!(
            "Protrusion(tip=({:.1}, {:.1}), width={:.1}, length={:.1})",
            self.tip.0, self.tip.1, self.width, self.length
        )
    }
}

/// What `extract_features` finds in a silhouette. Points (u, v) in px, lines (α, ρ).
#[pyclass(name = "Features", module = "handfit", frozen, get_all)]
#[derive(Debug, Clone)]
pub struct PyFeatures {
    /// Image width, px.
    width: u32,
    /// Image height, px.
    height: u32,
    /// The wrist (u, v), or None if neither a forearm nor fingers give one.
    wrist: Option<(f64, f64)>,
    /// How the wrist was found: "forearm_narrowing", "border_cut", "opposite_fingers" or None.
    wrist_source: Option<String>,
    /// Centre of the largest inscribed circle (u, v), px.
    palm_center: (f64, f64),
    /// Its radius, px.
    palm_radius: f64,
    /// Finger candidates, left to right as seen from the wrist.
    protrusions: Vec<PyProtrusion>,
    /// The palm's long edges that could be fitted: (side "left"/"right", (α, ρ)), directed
    /// wrist → knuckles.
    palm_edges: Vec<(String, (f64, f64))>,
}

impl PyFeatures {
    fn from_core(f: &Features) -> Self {
        PyFeatures {
            width: f.width,
            height: f.height,
            wrist: f.wrist.map(|w| (w.point.x, w.point.y)),
            wrist_source: f.wrist.map(|w| source_name(w.source)),
            palm_center: (f.palm.centre.x, f.palm.centre.y),
            palm_radius: f.palm.radius,
            protrusions: f
                .protrusions
                .iter()
                .map(|p| PyProtrusion {
                    tip: (p.tip.x, p.tip.y),
                    base: (p.base.x, p.base.y),
                    axis: (p.axis.alpha, p.axis.rho),
                    axis_std: (p.axis.sigma_alpha, p.axis.sigma_rho),
                    width: p.width,
                    length: p.length,
                })
                .collect(),
            palm_edges: f.palm_edges.iter().map(|e| (side_name(e.side), (e.line.alpha, e.line.rho))).collect(),
        }
    }
}

fn source_name(s: WristSource) -> String {
    match s {
        WristSource::ForearmNarrowing => "forearm_narrowing",
        WristSource::BorderCut => "border_cut",
        WristSource::OppositeFingers => "opposite_fingers",
    }
    .to_string()
}

fn side_name(s: Side) -> String {
    match s {
        Side::Left => "left",
        Side::Right => "right",
    }
    .to_string()
}

#[pymethods]
impl PyFeatures {
    fn __repr__(&self) -> String {
        format!(
            "Features(palm_center=({:.1}, {:.1}), palm_radius={:.1}, protrusions={}, wrist={:?})",
            self.palm_center.0,
            self.palm_center.1,
            self.palm_radius,
            self.protrusions.len(),
            self.wrist.map(|(u, v)| (u.round(), v.round()))
        )
    }
}

/// The features of a silhouette mask: palm (largest inscribed circle), wrist, protrusions
/// (finger candidates) and palm edges.
///
/// Args:
///     mask: bool array-like, shape (H, W).
///
/// Returns:
///     Features
///
/// Raises:
///     HandfitValueError: An empty mask, a palm too small, or a mask that is not 2-D.
#[pyfunction]
pub fn extract_features(py: Python<'_>, mask: &Bound<'_, PyAny>) -> PyResult<PyFeatures> {
    let mask = mask_in(mask)?;
    let f = py.detach(|| features_from_mask(&mask, &FeatureConfig::default())).py_vision_err()?;
    Ok(PyFeatures::from_core(&f))
}

/// The model's silhouette for state `x`: the palm as the projected box, links as capsules
/// of the model's widths (px at unit scale, times the scale s = |q|²).
///
/// Args:
///     model: The hand model.
///     x: Full state, shape (d,).
///     width: Image width, px, at most `MAX_IMAGE_WIDTH` (8192, the PNG decoder's limit).
///     height: Image height, px, at most `MAX_IMAGE_HEIGHT` (8192).
///     forearm: Also draw a forearm band from the wrist to beyond the image frame.
///
/// Returns:
///     numpy.ndarray: bool, shape (height, width).
///
/// Raises:
///     HandfitValueError: `x` has the wrong length or is not finite, or the size exceeds
///         the limit (kind "SizeLimit"; nothing is allocated).
#[pyfunction]
#[pyo3(signature = (model, x, width, height, *, forearm = false))]
pub fn render_silhouette<'py>(
    py: Python<'py>,
    model: &PyHandModel,
    x: &Bound<'py, PyAny>,
    width: u32,
    height: u32,
    forearm: bool,
) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let x = vector(x, "x")?;
    let config = if forearm { RenderConfig::with_forearm() } else { RenderConfig::default() };
    let m = &model.inner;
    let mask = py.detach(|| render_silhouette_with(m, x.as_slice(), width, height, &config)).py_vision_err()?;
    mask_out(py, &mask)
}

/// One candidate pose of the rough stage.
#[pyclass(name = "Candidate", module = "handfit", frozen)]
#[derive(Debug, Clone)]
pub struct PyCandidate {
    state: DVector<f64>,
    score: f64,
    cost: f64,
    correspondence: Option<Vec<Option<usize>>>,
}

#[pymethods]
impl PyCandidate {
    /// The full state, shape (d,).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_out(py, self.state.as_slice()).into_any()
    }
    /// Intersection over union of its silhouette with the input, in [0, 1].
    #[getter]
    fn score(&self) -> f64 {
        self.score
    }
    /// The minimised cost: symmetric difference (px) + prior weight × squared Mahalanobis
    /// distance from the prediction.
    #[getter]
    fn cost(&self) -> f64 {
        self.cost
    }
    /// For the best candidate, which protrusion (index into Features.protrusions) each
    /// model finger is, None where not visible; None for the other candidates.
    #[getter]
    fn correspondence(&self) -> Option<Vec<Option<usize>>> {
        self.correspondence.clone()
    }
    fn __repr__(&self) -> String {
        format!("Candidate(score={:.4}, cost={:.1})", self.score, self.cost)
    }
}

/// The prediction: a Tracker's current belief or a pair (mean, cov) of arrays.
fn prediction_in(obj: &Bound<'_, PyAny>) -> PyResult<Gaussian> {
    if let Ok(t) = obj.cast::<PyTracker>() {
        let t = t.borrow();
        return Ok(Gaussian::new(t.inner.mean().clone(), t.inner.cov()));
    }
    let (mean, cov): (Bound<'_, PyAny>, Bound<'_, PyAny>) = obj.extract().map_err(|_| {
        value_error("NotAnArray", "prediction: must be a Tracker or a pair (mean, cov) of arrays".to_string())
    })?;
    Ok(Gaussian::new(vector(&mean, "prediction mean")?, matrix(&cov, "prediction cov")?))
}

/// The observation record of one silhouette, given the tracker's prediction: features,
/// the rough pose stage (candidate poses rendered and matched) and the assembly of the
/// record (wrist, fingertips, per-segment axes, palm lines, each with its own std).
///
/// Args:
///     mask: bool array-like, shape (H, W).
///     model: The hand model.
///     prediction: A Tracker (its current mean and covariance; after `predict()` and
///         `truncate()` that is the prediction) or a pair (mean, cov).
///
/// Returns:
///     tuple[Observation, list[Candidate]]: the record and the rough stage's candidates,
///     best first (the best carries the correspondence).
///
/// Raises:
///     HandfitValueError: A bad mask, a prediction of the wrong size, an empty mask.
#[pyfunction]
pub fn observe(
    py: Python<'_>,
    mask: &Bound<'_, PyAny>,
    model: &PyHandModel,
    prediction: &Bound<'_, PyAny>,
) -> PyResult<(PyObservation, Vec<PyCandidate>)> {
    let mask = mask_in(mask)?;
    let Gaussian { mean, cov } = prediction_in(prediction)?;
    let m = &model.inner;
    let (obs, rough) =
        py.detach(|| pipeline::observe(&mask, m, &mean, &cov, &ObserveConfig::default())).py_vision_err()?;
    let correspondence = rough.correspondence.protrusions();
    let candidates = rough
        .candidates
        .iter()
        .enumerate()
        .map(|(k, c)| PyCandidate {
            state: c.state.clone(),
            score: c.score,
            cost: c.cost,
            correspondence: (k == 0).then(|| correspondence.clone()),
        })
        .collect();
    Ok((PyObservation::from_core(obs, m.finger_count()), candidates))
}

/// Tracks a sequence of PNG silhouettes: PNG → silhouette → features → rough pose →
/// observation record → constrained EKF step, one frame at a time (memory stays flat).
///
/// Args:
///     paths: The PNG files in order.
///     model: The hand model.
///     constraints: Constraints (default: the model's default constraints).
///     prior: (mean, cov) before the first frame, or None to make one from the first
///         silhouette (its wrist, direction and palm size; shape from the constraints).
///     fixed_scale: Known weak-perspective scale s = |q|² to hold fixed, or None.
///     obs_noise: Noise for entries without their own std (the vision gives every entry one).
///     process_noise: Process noise (default ProcessNoise()).
///     max_hypotheses: Most hypotheses kept.
///     recover_below: Track-loss recovery: when the rough stage's best match of the
///         prediction overlaps the silhouette by less than this IoU, the tracker restarts
///         from a search of the frame, as at the first frame (default 0.6; 0 disables).
///     recover_drift_below: Drift recovery: when the tracker's own prediction overlaps the
///         silhouette by less than this fraction of the rough stage's best match's IoU, the
///         tracker restarts around that match (default 0.6; 0 disables).
///     smooth: Report a fixed-lag smoother's estimates over the last `smooth` frames instead
///         of the filter's (see FixedLagSmoother), or None.
///     outline: Measure the whole silhouette outline in each update, both ways, beside the
///         feature record (the vision crate's `outline` module, default settings; default
///         True). False: the feature record alone, faster, with more restarts and larger
///         errors on silhouettes of other renderers. With `smooth` the window keeps each
///         frame's outline (wider, better-covering bands at about 0.1 s per frame).
///     segment: How the hand is told from the rest of a colour frame: "threshold"
///         (luminance or alpha), "background" (difference from `background` or from the
///         median of the first `background_frames` frames), "skin" (skin colour, adapted to
///         the tracked hand) or "auto" (2-level images are silhouettes; background
///         difference when a background is given; else the threshold).
///     background: A PNG of the scene without the hand, for background difference.
///     background_frames: Background difference against the per-pixel median of the first
///         this many frames (0: none).
///     tracks: Track the sequence this many times from different starts (the first
///         frame's search's best distinct guesses; with a given prior, starts drawn from
///         it) and return, at each frame, the pose of the track whose outline has fitted
///         the silhouettes best so far, with the lengths `track_report` says (1 to 16,
///         default 5; the cost of that many tracks: 1 is the fastest).
///     track_report: What a frame of several tracks returns: "median" (the default: the
///         best-fitting track's pose, with each scale-free length and the scale the
///         tracks' median and a band that holds their spread, unmoved by a minority of lost
///         tracks), "mixture" (the same pose with the tracks' equal-weight mixture: wider
///         bands, and a lost track counts as much as the others) or "best_fit" (the
///         best-fitting track's estimate, with its own, narrower bands).
///     image_scale: How many times larger the hand is in the frames, in pixels, than in
///         320 × 240 frames framed like the bundled sequences (e.g. 2.0 for 640 × 480
///         frames of the same view): every pixel setting (gates, windows, spacings, the
///         mask clean-up's radius, noise stds) is multiplied by it (default 1.0; > 0).
///
/// Returns:
///     list[Estimate]: the estimate after each frame.
///
/// Raises:
///     HandfitIOError: A file that cannot be read or decoded.
///     HandfitValueError: A silhouette without a hand, bad arguments, a background of
///         another size than the frames, fewer frames than `background_frames`.
///     NumericalError: Numerical breakdown in the filter.
#[pyfunction]
#[pyo3(
    signature = (
        paths, model, constraints = None, *, prior = None, fixed_scale = None, obs_noise = None,
        process_noise = None, max_hypotheses = TrackerConfig::default().max_hypotheses,
        recover_below = RecoveryConfig::default().min_iou,
        recover_drift_below = RecoveryConfig::default().min_prediction_ratio, smooth = None,
        outline = true, segment = "auto", background = None, background_frames = 0,
        tracks = TracksConfig::default().count, track_report = "median", image_scale = 1.0,
    ),
    text_signature = "(paths, model, constraints=None, *, prior=None, fixed_scale=None, obs_noise=None, \
                      process_noise=None, max_hypotheses=4, recover_below=0.6, \
                      recover_drift_below=0.6, smooth=None, outline=True, segment='auto', \
                      background=None, background_frames=0, tracks=5, track_report='median', \
                      image_scale=1.0)"
)]
#[allow(clippy::too_many_arguments)]
pub fn track_pngs(
    py: Python<'_>,
    paths: Vec<PathBuf>,
    model: &PyHandModel,
    constraints: Option<PyRef<'_, PyConstraints>>,
    prior: Option<(Bound<'_, PyAny>, Bound<'_, PyAny>)>,
    fixed_scale: Option<f64>,
    obs_noise: Option<PyRef<'_, PyObsNoise>>,
    process_noise: Option<PyRef<'_, PyProcessNoise>>,
    max_hypotheses: usize,
    recover_below: f64,
    recover_drift_below: f64,
    smooth: Option<usize>,
    outline: bool,
    segment: &str,
    background: Option<PathBuf>,
    background_frames: usize,
    tracks: usize,
    track_report: &str,
    image_scale: f64,
) -> PyResult<Vec<PyEstimate>> {
    use crate::errors::CoreResultExt;
    let set = match constraints {
        Some(c) => c.inner.clone(),
        None => model.inner.default_constraints().py_err()?,
    };
    let prior = match prior {
        Some((mean, cov)) => Some(Gaussian::new(vector(&mean, "prior mean")?, matrix(&cov, "prior cov")?)),
        None => None,
    };
    let tracker = TrackerConfig {
        obs_noise: obs_noise.map_or_else(ObsNoise::default, |n| n.inner),
        process_noise: process_noise.map_or_else(ProcessNoise::default, |n| n.inner),
        fixed_scale,
        max_hypotheses,
        ..TrackerConfig::default()
    };
    let config = PipelineConfig {
        tracker,
        recovery: RecoveryConfig {
            min_iou: recover_below,
            min_prediction_ratio: recover_drift_below,
            ..RecoveryConfig::default()
        },
        smoother: smooth.map(|lag| SmootherConfig { lag, ..SmootherConfig::default() }),
        observe: ObserveConfig { outline: outline.then(OutlineConfig::default), ..ObserveConfig::default() },
        mask: MaskConfig {
            segment: Segment::parse(segment).py_vision_err()?,
            background: BackgroundConfig { path: background, frames: background_frames, ..BackgroundConfig::default() },
            ..MaskConfig::default()
        },
        tracks: TracksConfig {
            count: tracks,
            report: TrackReport::parse(track_report).py_vision_err()?,
            ..TracksConfig::default()
        },
        image_scale: ImageScale(image_scale),
        ..PipelineConfig::default()
    };
    let (m, s) = (model.inner.clone(), set.clone());
    let estimates = py.detach(|| pipeline::track_pngs(&paths, m, s, prior, config)).py_vision_err()?;
    Ok(estimates.into_iter().map(|e| PyEstimate::new(e, &set)).collect())
}

/// Adds the vision classes and functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFeatures>()?;
    m.add_class::<PyProtrusion>()?;
    m.add_class::<PyCandidate>()?;
    m.add_function(wrap_pyfunction!(load_silhouette, m)?)?;
    m.add_function(wrap_pyfunction!(extract_features, m)?)?;
    m.add_function(wrap_pyfunction!(render_silhouette, m)?)?;
    m.add_function(wrap_pyfunction!(observe, m)?)?;
    m.add_function(wrap_pyfunction!(track_pngs, m)?)?;
    Ok(())
}
