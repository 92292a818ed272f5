//! The whole path per frame: PNG → mask → features → rough pose → observation record →
//! constrained EKF step ([`Pipeline`]), and the single-image part of it ([`observe`]).
//!
//! Frames are streamed: the pipeline holds its settings, the tracker and reusable
//! buffers, never past frames, so memory stays flat over a sequence of any length.
//!
//! ```
//! use handfit_core::constraints::ConstraintSet;
//! use handfit_core::model::HandModel;
//! use handfit_core::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
//! use handfit_vision::pipeline::{Pipeline, PipelineConfig};
//! use handfit_vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
//!
//! // A rendered two-finger sequence at 320 × 240 with a forearm.
//! let model = HandModel::two_finger();
//! let cons = ConstraintSet::paper_table1(&model.layout())?;
//! let shape = paper_hand_shape(35.0);
//! let motion = upright_motion(320, 240, &model, &shape, 65.0);
//! let sim = Simulator::new(&model, &cons, &shape, SimConfig { motion, ..SimConfig::default() })?;
//! let frames = SyntheticSequence::new(model.clone(), sim, SyntheticConfig::qvga())?;
//!
//! // The paper's rough prior around the first frame's pose.
//! let first = frames.frame(0)?.truth;
//! let (mean, cov) = RoughPrior::default().build(&model, &cons, first.as_slice(), &shape)?;
//! let mut pipeline = Pipeline::with_prior(model, cons, mean, cov, PipelineConfig::default())?;
//! for frame in frames.frames(3) {
//!     let png = png_from_mask(&frame?.mask)?;
//!     let result = pipeline.step_png(&png)?;
//!     assert!(result.observation.wrist.is_some());
//! }
//! assert_eq!(pipeline.frame(), 3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::Path;
use std::time::{Duration, Instant};

use handfit_core::constraints::ConstraintSet;
use handfit_core::model::HandModel;
use handfit_core::observation::Observation;
use handfit_core::sim::RoughPrior;
use handfit_core::tracker::{Estimate, SmootherConfig, SmoothingWindow, Tracker, TrackerConfig};
use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

use crate::assemble::{observation_from_features, AssembleConfig};
use crate::error::{Result, VisionError};
use crate::features::{features_from_mask, FeatureConfig, Features};
use crate::load::{decode_png, load_png, DecodedImage};
use crate::mask::{mask_from_image, Mask, MaskConfig};
use crate::rough::{rough_pose, RoughConfig, RoughResult, RoughWorkspace};

/// Settings of [`observe`]: features, rough stage, assembly.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObserveConfig {
    /// Feature extraction.
    pub features: FeatureConfig,
    /// Rough pose stage.
    pub rough: RoughConfig,
    /// Observation assembly.
    pub assemble: AssembleConfig,
}

/// The observation record of one silhouette, given the tracker's prediction.
///
/// `prediction_mean` / `prediction_cov` are the full-state prediction (after predict and
/// truncate; for a first frame, the prior). Returns the record and the rough stage's
/// result (candidates, correspondence).
///
/// # Errors
/// The errors of [`features_from_mask`], [`rough_pose`] and [`observation_from_features`].
pub fn observe(
    mask: &Mask,
    model: &HandModel,
    prediction_mean: &DVector<f64>,
    prediction_cov: &DMatrix<f64>,
    config: &ObserveConfig,
) -> Result<(Observation, RoughResult)> {
    let features = features_from_mask(mask, &config.features)?;
    let mut ws = RoughWorkspace::default();
    let rough = rough_pose(mask, &features, model, prediction_mean, prediction_cov, &config.rough, &mut ws)?;
    let obs = observation_from_features(mask, &features, model, &rough, &config.assemble)?;
    Ok((obs, rough))
}

/// How the first frame's belief is made when no prior is given ([`Pipeline::new`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitConfig {
    /// Palm rolls about the hand's long axis tried, rad (default −165°, −150°, …, 180°
    /// in 15° steps; 0° puts the flexion plane in the image plane, ±90° the palm facing
    /// or turned away from the camera). Near the edge-on view the silhouette's width
    /// changes fast with the roll and with it the scale guessed from the palm's width, so
    /// 30° steps can leave every guess outside the rough stage's reach (measured on
    /// `fixtures/two_finger`: best IoU 0.64 at 30° steps, 0.83 at 15°).
    pub rolls: Vec<f64>,
    /// Std of the wrist position in the search, px (default 8).
    pub search_translation_std: f64,
    /// Std of each quaternion component in the search (default 0.08).
    pub search_quaternion_std: f64,
    /// Std of each joint angle in the search, rad (default 25°).
    pub search_angle_std: f64,
    /// The tracker's prior around the chosen pose (default [`RoughPrior::default`]'s stds).
    pub translation_std: f64,
    /// See [`InitConfig::translation_std`].
    pub quaternion_std: f64,
    /// See [`InitConfig::translation_std`], rad.
    pub angle_std: f64,
}

impl Default for InitConfig {
    fn default() -> Self {
        let p = RoughPrior::default();
        Self {
            rolls: (-11..=12).map(|k| f64::from(k * 15).to_radians()).collect(),
            search_translation_std: 8.0,
            search_quaternion_std: 0.08,
            search_angle_std: 25f64.to_radians(),
            translation_std: p.translation_std,
            quaternion_std: p.quaternion_std,
            angle_std: p.angle_std,
        }
    }
}

/// Track-loss detection and recovery.
///
/// The rough stage matches candidates around the tracker's prediction; when even its best
/// candidate overlaps the silhouette by less than `min_iou`, the prediction has left the
/// hand (typically after one bad update, the constant-velocity model carries the scale or
/// the pose away while few features are observed). The pipeline then searches the frame as
/// it does the first one ([`InitConfig`]) and restarts the tracker from the result (pose
/// and shape, as at the first frame) if it matches better than the lost prediction. A
/// lost track's shape is not trusted: a run that lost the hand had also pushed palm_w to
/// its bound. A given prior that misses the first frame is caught the same way.
///
/// A track can also drift while the rough stage still finds the hand: with few features
/// observed (fingers bent out of view, only the palm edges), the filter's scale and
/// out-of-plane rotation trade off, and the constant-velocity model carries the scale
/// away while the rough search, free to move from the prediction, keeps matching the
/// silhouette. So the tracker's own prediction is scored too: when it overlaps the
/// silhouette far less than the rough stage's best match does (`min_prediction_ratio`)
/// for `drift_frames` frames in a row, the tracker restarts around the rough stage's best
/// candidate's pose, with the first frame's prior (shape from the constraints' ranges, as
/// after a lost track).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryConfig {
    /// IoU of the rough stage's best candidate below which the track counts as lost
    /// (default 0.6; 0 disables recovery). Measured on the rendered two-finger sequences
    /// of the end-to-end tests, a followed hand matches with IoU 0.83–0.95.
    pub min_iou: f64,
    /// The track counts as drifting when its prediction (the mean, rendered with the rough
    /// stage's widths) overlaps the silhouette by less than this fraction of the rough
    /// stage's best match's IoU (default 0.6; 0 disables). Relative, so that a frame every
    /// candidate fits poorly does not count. Measured on the end-to-end tests' rendered
    /// two-finger sequences: followed tracks' predictions reach 0.68–1.0 of the rough
    /// match (seeds 3 and 7, but for one frame of seed 3 at 0.51), seed 1's drifting one
    /// 0.43–0.56 over its last 17 frames.
    pub min_prediction_ratio: f64,
    /// Consecutive frames below `min_prediction_ratio` before a drifting track restarts
    /// (default 3, at least 1): a prediction can dip for a frame or two and come back by
    /// itself (the bundled fixture's frames 31–32 at 0.49 and 0.54, back at 0.66 and 0.79),
    /// while a drift stays down.
    pub drift_frames: usize,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        RecoveryConfig { min_iou: 0.6, min_prediction_ratio: 0.6, drift_frames: 3 }
    }
}

/// Settings of a [`Pipeline`].
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Silhouette extraction.
    pub mask: MaskConfig,
    /// Features, rough stage, assembly.
    pub observe: ObserveConfig,
    /// The tracker.
    pub tracker: TrackerConfig,
    /// First-frame initialisation (when no prior is given), also used to recover a lost track.
    pub init: InitConfig,
    /// Track-loss detection and recovery.
    pub recovery: RecoveryConfig,
    /// Report a fixed-lag smoother's estimate ([`SmoothingWindow`], fed with the tracker's
    /// steps) instead of the tracker's: honest uncertainty at milliseconds per frame.
    /// `None` (the default): the tracker's estimate. With a fixed scale every window frame
    /// holds it.
    pub smoother: Option<SmootherConfig>,
}

/// Wall-clock time of each stage of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Timings {
    /// PNG decoding (zero for a mask given directly).
    pub decode: Duration,
    /// Threshold and clean-up.
    pub mask: Duration,
    /// Feature extraction.
    pub features: Duration,
    /// Tracker prediction and truncation (or the first frame's initialisation).
    pub predict: Duration,
    /// Rough pose stage.
    pub rough: Duration,
    /// Observation assembly.
    pub assemble: Duration,
    /// Tracker update.
    pub update: Duration,
    /// Everything.
    pub total: Duration,
}

/// What one [`Pipeline`] step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    /// Frame index (0 for the first frame).
    pub frame: usize,
    /// The tracker's estimate after this frame.
    pub estimate: Estimate,
    /// The observation record given to the tracker.
    pub observation: Observation,
    /// The rough stage's result.
    pub rough: RoughResult,
    /// The silhouette's features.
    pub features: Features,
    /// Stage timings.
    pub timings: Timings,
    /// The tracker restarted at this frame ([`RecoveryConfig`]): the track was lost (the
    /// rough stage's best match below `min_iou`, restarted from a search of the frame) or
    /// drifting (its prediction's IoU below `min_prediction_ratio` of the rough match's,
    /// restarted around the rough stage's best match).
    pub reinitialised: bool,
}

/// A PNG given as a file or as bytes.
#[derive(Debug, Clone, Copy)]
pub enum PngInput<'a> {
    /// A file.
    Path(&'a Path),
    /// Encoded bytes.
    Bytes(&'a [u8]),
}

impl<'a> From<&'a Path> for PngInput<'a> {
    fn from(p: &'a Path) -> Self {
        PngInput::Path(p)
    }
}
impl<'a> From<&'a std::path::PathBuf> for PngInput<'a> {
    fn from(p: &'a std::path::PathBuf) -> Self {
        PngInput::Path(p.as_path())
    }
}
impl<'a> From<&'a str> for PngInput<'a> {
    fn from(p: &'a str) -> Self {
        PngInput::Path(Path::new(p))
    }
}
impl<'a> From<&'a [u8]> for PngInput<'a> {
    fn from(b: &'a [u8]) -> Self {
        PngInput::Bytes(b)
    }
}
impl<'a> From<&'a Vec<u8>> for PngInput<'a> {
    fn from(b: &'a Vec<u8>) -> Self {
        PngInput::Bytes(b)
    }
}

/// The streaming pipeline: one call per frame.
///
/// Frame 0 updates the prior (given, or made from the first silhouette — see
/// [`InitConfig`]); every later frame predicts and truncates, runs the rough stage at the
/// prediction and updates with the assembled record. If a frame fails after its
/// prediction (the rough stage or assembly), the tracker keeps that prediction — the
/// frame counts as one without observation — and the error is returned; decoding,
/// silhouette and feature errors leave the tracker untouched.
///
/// A clone carries the tracker and the warmed-up buffers, so it continues the sequence
/// independently of the original.
#[derive(Debug, Clone)]
pub struct Pipeline {
    model: HandModel,
    constraints: ConstraintSet,
    config: PipelineConfig,
    prior: Option<(DVector<f64>, DMatrix<f64>)>,
    tracker: Option<Tracker>,
    window: Option<SmoothingWindow>,
    workspace: RoughWorkspace,
    frame: usize,
    /// Consecutive frames whose prediction fell below the drift ratio.
    drifting: usize,
}

impl Pipeline {
    /// A pipeline whose prior is made from the first frame's silhouette.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for bad vision settings; [`VisionError::Core`] for a
    /// bad model, constraints of the wrong dimension or a bad tracker setting.
    pub fn new(model: HandModel, constraints: ConstraintSet, config: PipelineConfig) -> Result<Self> {
        validate(&model, &constraints, &config)?;
        Ok(Self {
            model,
            constraints,
            config,
            prior: None,
            tracker: None,
            window: None,
            workspace: RoughWorkspace::default(),
            frame: 0,
            drifting: 0,
        })
    }

    /// A pipeline with a given prior N(`mean`, `cov`) over the full state.
    ///
    /// # Errors
    /// As [`Pipeline::new`], and [`VisionError::Core`] for a prior the tracker rejects.
    pub fn with_prior(
        model: HandModel,
        constraints: ConstraintSet,
        mean: DVector<f64>,
        cov: DMatrix<f64>,
        config: PipelineConfig,
    ) -> Result<Self> {
        validate(&model, &constraints, &config)?;
        let window = new_window(&model, &constraints, &config, &mean, &cov)?;
        let tracker = Tracker::new(model.clone(), constraints.clone(), mean, cov, config.tracker)
            .map_err(|source| VisionError::Core { context: "pipeline: tracker", source })?;
        Ok(Self {
            model,
            constraints,
            config,
            prior: None,
            tracker: Some(tracker),
            window,
            workspace: RoughWorkspace::default(),
            frame: 0,
            drifting: 0,
        })
    }

    /// The model.
    pub fn model(&self) -> &HandModel {
        &self.model
    }

    /// The settings.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// The tracker (`None` before the first frame of a pipeline without a prior).
    pub fn tracker(&self) -> Option<&Tracker> {
        self.tracker.as_ref()
    }

    /// Frames processed.
    pub fn frame(&self) -> usize {
        self.frame
    }

    /// The prior made from the first frame, once it has been made.
    pub fn initial_prior(&self) -> Option<&(DVector<f64>, DMatrix<f64>)> {
        self.prior.as_ref()
    }

    /// A frame without observation — no hand found in it, or a frame to drop: the belief
    /// is predicted (and truncated) to this frame and reported as it is, and the frame
    /// counts, so the next frame predicts from here. Depth hypotheses are kept.
    ///
    /// Returns the prediction, or `None` before the first frame of a pipeline without a
    /// prior (there is no belief yet; the frame is not counted and the pipeline still
    /// initialises from the first frame with a hand).
    ///
    /// # Errors
    /// [`VisionError::Core`] if the prediction fails (a numerical breakdown).
    pub fn skip_frame(&mut self) -> Result<Option<Estimate>> {
        let frame = self.frame;
        let Some(tracker) = self.tracker.as_mut() else { return Ok(None) };
        if frame > 0 {
            tracker
                .predict()
                .and_then(|()| tracker.truncate())
                .map_err(|source| VisionError::Core { context: "pipeline: prediction of a skipped frame", source })?;
        }
        self.frame += 1;
        let estimate = tracker.estimate();
        Ok(Some(match self.window.as_mut() {
            Some(w) => smooth(w, &Observation::empty(), &estimate)?,
            None => estimate,
        }))
    }

    /// One frame from a PNG file or PNG bytes.
    ///
    /// # Errors
    /// The loading and silhouette errors ([`load_png`], [`decode_png`], [`mask_from_image`]),
    /// and those of [`Pipeline::step_mask`].
    pub fn step_png<'a>(&mut self, input: impl Into<PngInput<'a>>) -> Result<FrameResult> {
        let t0 = Instant::now();
        let image: DecodedImage = match input.into() {
            PngInput::Path(p) => load_png(p)?,
            PngInput::Bytes(b) => decode_png(b)?,
        };
        let decode = t0.elapsed();
        let t1 = Instant::now();
        let mask = mask_from_image(&image, &self.config.mask)?;
        let mask_time = t1.elapsed();
        drop(image);
        let mut result = self.step_mask(&mask)?;
        result.timings.decode = decode;
        result.timings.mask = mask_time;
        result.timings.total += decode + mask_time;
        Ok(result)
    }

    /// One frame from a silhouette mask.
    ///
    /// # Errors
    /// [`features_from_mask`]'s errors (the tracker untouched); [`VisionError::Core`] if
    /// the tracker fails (a numerical breakdown) or the first frame's prior cannot be made.
    pub fn step_mask(&mut self, mask: &Mask) -> Result<FrameResult> {
        let start = Instant::now();
        let mut timings = Timings::default();
        let t = Instant::now();
        let features = features_from_mask(mask, &self.config.observe.features)?;
        timings.features = t.elapsed();

        let t = Instant::now();
        let searched = self.tracker.is_none();
        if searched {
            let (_, (mean, cov)) = self.search_frame(mask, &features)?;
            let tracker = Tracker::new(
                self.model.clone(),
                self.constraints.clone(),
                mean.clone(),
                cov.clone(),
                self.config.tracker,
            )
            .map_err(|source| VisionError::Core { context: "pipeline: tracker from the first frame", source })?;
            self.window = new_window(&self.model, &self.constraints, &self.config, &mean, &cov)?;
            self.prior = Some((mean, cov));
            self.tracker = Some(tracker);
        } else if self.frame > 0 {
            let tracker = self.tracker.as_mut().ok_or_else(no_tracker)?;
            tracker
                .predict()
                .and_then(|()| tracker.truncate())
                .map_err(|source| VisionError::Core { context: "pipeline: prediction", source })?;
        }
        timings.predict = t.elapsed();
        let frame = self.frame;
        self.frame += 1;

        let tracker = self.tracker.as_ref().ok_or_else(no_tracker)?;
        let t = Instant::now();
        let (mean, cov) = (tracker.mean().clone(), tracker.cov());
        let mut rough =
            rough_pose(mask, &features, &self.model, &mean, &cov, &self.config.observe.rough, &mut self.workspace)?;
        let mut reinitialised = false;
        if !searched && rough.best().score < self.config.recovery.min_iou {
            let (search, restart) = self.search_frame(mask, &features)?;
            if search.best().score > rough.best().score {
                rough = self.restart(restart, mask, &features)?;
                reinitialised = true;
                self.drifting = 0;
            }
        } else if !searched && self.config.recovery.min_prediction_ratio > 0.0 {
            let predicted = self.workspace.iou_of(&self.model, mean.as_slice(), rough.width_scale);
            let matched = rough.best().score;
            let below = predicted.is_some_and(|iou| iou < self.config.recovery.min_prediction_ratio * matched);
            self.drifting = if below { self.drifting + 1 } else { 0 };
            if self.drifting >= self.config.recovery.drift_frames.max(1) {
                self.drifting = 0;
                let belief = self.belief_around(&rough.best().state)?;
                rough = self.restart(belief, mask, &features)?;
                reinitialised = true;
            }
        }
        timings.rough = t.elapsed();
        let tracker = self.tracker.as_mut().ok_or_else(no_tracker)?;
        let t = Instant::now();
        let observation =
            observation_from_features(mask, &features, &self.model, &rough, &self.config.observe.assemble)?;
        timings.assemble = t.elapsed();
        let t = Instant::now();
        tracker.update(&observation).map_err(|source| VisionError::Core { context: "pipeline: update", source })?;
        let mut estimate = tracker.estimate();
        if let Some(w) = self.window.as_mut() {
            estimate = smooth(w, &observation, &estimate)?;
        }
        timings.update = t.elapsed();
        timings.total = start.elapsed();
        Ok(FrameResult { frame, estimate, observation, rough, features, timings, reinitialised })
    }

    /// The search of a frame without a usable prediction (the first frame, or a lost
    /// track's): a pose guessed from the features (wrist, direction, palm size) for each
    /// configured roll, refined by the rough stage with broad stds; the best match, and the
    /// [`RoughPrior`] made around its pose (shape from the constraints' ranges).
    #[allow(clippy::type_complexity)] // a pair of a result and a Gaussian, used twice
    fn search_frame(
        &mut self,
        mask: &Mask,
        features: &Features,
    ) -> Result<(RoughResult, (DVector<f64>, DMatrix<f64>))> {
        let layout = self.model.layout();
        let init = &self.config.init;
        let core = |source| VisionError::Core { context: "pipeline: first-frame prior", source };
        let zero = DVector::zeros(layout.dim());
        // Shape: the constraints' range centres (RoughPrior), pose from the guesses below.
        let fallback: Vec<f64> = (0..layout.shape_dim()).map(|_| 50.0).collect();
        let mut q_unit = DVector::zeros(layout.dim());
        q_unit[layout.q(0)] = 1.0;
        let (shape_mean, shape_cov) =
            RoughPrior::default().build(&self.model, &self.constraints, q_unit.as_slice(), &fallback).map_err(core)?;
        let (origin, toward) = match features.wrist {
            Some(w) => (w.point, w.direction),
            None => (features.palm.centre, nalgebra::Vector2::new(0.0, -1.0)),
        };
        let heading = toward.y.atan2(toward.x);
        let palm_w = shape_mean[layout.palm_w()];
        let palm_d = shape_mean[layout.palm_d()];
        let mut best: Option<RoughResult> = None;
        for &roll in &init.rolls {
            let across = palm_w * roll.sin().abs() + palm_d * roll.cos().abs();
            let scale = (2.0 * features.palm.radius / across.max(1e-6)).clamp(0.05, 20.0);
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
            let q = rot.quaternion() * scale.sqrt();
            let mut mean = shape_mean.clone();
            for i in layout.pose().chain(layout.velocity()) {
                mean[i] = zero[i];
            }
            mean[layout.tx()] = origin.x;
            mean[layout.ty()] = origin.y;
            for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
                mean[layout.q(k)] = v;
            }
            let mut cov = shape_cov.clone();
            for i in layout.pose() {
                let s = match i {
                    0 | 1 => init.search_translation_std,
                    2..=5 => init.search_quaternion_std * scale.sqrt(),
                    _ => init.search_angle_std,
                };
                cov[(i, i)] = s * s;
            }
            let rough =
                rough_pose(mask, features, &self.model, &mean, &cov, &self.config.observe.rough, &mut self.workspace)?;
            if best.as_ref().is_none_or(|b| rough.best().cost < b.best().cost) {
                best = Some(rough);
            }
        }
        let best = best.ok_or(VisionError::InvalidConfig {
            field: "init.rolls",
            value: "[]".into(),
            reason: "at least one roll is needed to initialise from a frame",
        })?;
        let belief = self.belief_around(&best.best().state)?;
        Ok((best, belief))
    }

    /// Restarts the tracker (and the smoothing window) at `belief` and runs the rough stage
    /// again at its prediction.
    fn restart(
        &mut self,
        (mean, cov): (DVector<f64>, DMatrix<f64>),
        mask: &Mask,
        features: &Features,
    ) -> Result<RoughResult> {
        let recovery = |source| VisionError::Core { context: "pipeline: recovery", source };
        if let Some(w) = self.window.as_mut() {
            w.reset(&mean, &cov).map_err(recovery)?;
        }
        let tracker = self.tracker.as_mut().ok_or_else(no_tracker)?;
        tracker.reset(mean, cov).map_err(recovery)?;
        let (m, c) = (tracker.mean().clone(), tracker.cov());
        rough_pose(mask, features, &self.model, &m, &c, &self.config.observe.rough, &mut self.workspace)
    }

    /// The first frame's prior spread ([`InitConfig`]'s stds, shape from the constraints'
    /// ranges) around the pose and shape of `state`.
    fn belief_around(&self, state: &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let init = &self.config.init;
        let core = |source| VisionError::Core { context: "pipeline: first-frame prior", source };
        let prior = RoughPrior {
            translation_std: init.translation_std,
            quaternion_std: init.quaternion_std,
            angle_std: init.angle_std,
            ..RoughPrior::default()
        };
        let shape: Vec<f64> = state.as_slice()[self.model.layout().shape()].to_vec();
        prior.build(&self.model, &self.constraints, state.as_slice(), &shape).map_err(core)
    }
}

fn no_tracker() -> VisionError {
    VisionError::InvalidConfig { field: "tracker", value: "none".into(), reason: "the pipeline has no tracker" }
}

/// One frame into the smoothing window ([`SmoothingWindow::step`]); a restart at the
/// filter's belief is logged.
fn smooth(w: &mut SmoothingWindow, obs: &Observation, filter: &Estimate) -> Result<Estimate> {
    let restarts = w.restarts();
    let estimate = w.step(obs, filter).map_err(|source| VisionError::Core { context: "pipeline: smoother", source })?;
    if w.restarts() > restarts {
        log::warn!("frame {}: smoothing window restarted at the filter's belief", filter.frame);
    }
    Ok(estimate)
}

/// The smoothing window of `config.smoother` with the prior `(mean, cov)` (`None` without a
/// smoother).
fn new_window(
    model: &HandModel,
    constraints: &ConstraintSet,
    config: &PipelineConfig,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
) -> Result<Option<SmoothingWindow>> {
    let Some(sc) = config.smoother else { return Ok(None) };
    let mut w = SmoothingWindow::new(model.clone(), &config.tracker, sc, mean, cov)
        .map_err(|source| VisionError::Core { context: "pipeline: smoother", source })?;
    if sc.constrained {
        w.keep_constraints(constraints, cov);
    }
    Ok(Some(w))
}

fn validate(model: &HandModel, constraints: &ConstraintSet, config: &PipelineConfig) -> Result<()> {
    let core = |source| VisionError::Core { context: "pipeline: model and constraints", source };
    model.validate().map_err(core)?;
    if constraints.dim() != model.state_dim() {
        return Err(core(handfit_core::CoreError::DimensionMismatch {
            what: "constraint set".into(),
            expected: model.state_dim(),
            got: constraints.dim(),
        }));
    }
    config.mask.validate()?;
    config.observe.features.validate()?;
    config.observe.rough.validate()?;
    config.observe.assemble.validate()?;
    if let Some(sc) = config.smoother {
        for (field, v) in [("smoother.lag", sc.lag), ("smoother.max_iterations", sc.max_iterations)] {
            if v == 0 {
                return Err(VisionError::InvalidConfig { field, value: "0".into(), reason: "must be at least 1" });
            }
        }
    }
    let recovery = config.recovery;
    for (field, v) in
        [("recovery.min_iou", recovery.min_iou), ("recovery.min_prediction_ratio", recovery.min_prediction_ratio)]
    {
        if !(0.0..=1.0).contains(&v) {
            return Err(VisionError::InvalidConfig {
                field,
                value: handfit_core::error::format_number(v),
                reason: "must be in [0, 1]",
            });
        }
    }
    if config.init.rolls.is_empty() {
        return Err(VisionError::InvalidConfig {
            field: "init.rolls",
            value: "[]".into(),
            reason: "at least one roll is needed to initialise from a frame",
        });
    }
    Ok(())
}

/// Tracks a sequence of PNG files: the estimates after each frame.
///
/// `prior`: the belief before the first frame, or `None` to make it from the first
/// frame's silhouette ([`InitConfig`]).
///
/// # Errors
/// Frames of different sizes ([`check_frame_sizes`](crate::load::check_frame_sizes), before
/// any frame is decoded); then the first frame's error, as [`Pipeline::step_png`] (the path
/// is named by the loading errors; later errors carry the frame's own origin).
pub fn track_pngs<P: AsRef<Path>>(
    paths: impl IntoIterator<Item = P>,
    model: HandModel,
    constraints: ConstraintSet,
    prior: Option<(DVector<f64>, DMatrix<f64>)>,
    config: PipelineConfig,
) -> Result<Vec<Estimate>> {
    let paths: Vec<P> = paths.into_iter().collect();
    crate::load::check_frame_sizes(&paths)?;
    let mut pipeline = match prior {
        Some((mean, cov)) => Pipeline::with_prior(model, constraints, mean, cov, config)?,
        None => Pipeline::new(model, constraints, config)?,
    };
    paths.iter().map(|p| pipeline.step_png(p.as_ref()).map(|r| r.estimate)).collect()
}
