//! The whole path per frame: PNG → mask → features → rough pose → observation record →
//! constrained EKF step ([`Pipeline`]), and the single-image part of it ([`observe`]).
//!
//! Frames are streamed: the pipeline holds its settings, the tracker and reusable
//! buffers, never past frames, so memory stays flat over a sequence of any length.
//!
//! ```
//! use handfit_core::constraints::ConstraintSet;
//! use handfit_core::gaussian::Gaussian;
//! use handfit_core::model::HandModel;
//! use handfit_core::prior::RoughPrior;
//! use handfit_core::sim::{paper_hand_shape, SimConfig, Simulator};
//! use handfit_vision::pipeline::{Pipeline, PipelineConfig};
//! use handfit_vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
//!
//! // A rendered two-finger sequence at 320 × 240 with a forearm.
//! let model = HandModel::two_finger();
//! let cons = ConstraintSet::paper_table1(&model.layout())?;
//! let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
//! let motion = upright_motion(320, 240, &model, &shape, 65.0);
//! let sim = Simulator::new(&model, &cons, &shape, SimConfig { motion, ..SimConfig::default() })?;
//! let frames = SyntheticSequence::new(model.clone(), sim, SyntheticConfig::qvga())?;
//!
//! // The paper's rough prior around the first frame's pose.
//! let first = frames.frame(0)?.truth;
//! let Gaussian { mean, cov } = RoughPrior::default().build(&model, &cons, first.as_slice(), &shape)?;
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
use std::sync::Arc;
use std::time::{Duration, Instant};

use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::Gaussian;
use handfit_core::measurement::SharedResiduals;
use handfit_core::model::HandModel;
use handfit_core::observation::{Observation, PointObs};
use handfit_core::prior::RoughPrior;
use handfit_core::tracker::{Estimate, ObsNoise, SmootherConfig, SmoothingWindow, Tracker, TrackerConfig};
use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

use crate::assemble::{observation_from_features, AssembleConfig};
use crate::error::{Result, VisionError};
use crate::features::{features_from_mask, FeatureConfig, Features};
use crate::guided::{gate_observation, observation_guided, GuidedConfig, SearchCentre};
use crate::load::{decode_png, load_png, DecodedImage};
use crate::mask::{mask_from_image, Mask, MaskConfig};
use crate::outline::{OutlineConfig, OutlineResiduals, RecordUse, SilhouetteField};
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
    /// Measure the fingers along the prediction ([`observation_guided`]) instead of from
    /// the rough stage's correspondence (default `None`: the feature path). The wrist and
    /// palm lines still come from the feature path.
    pub guided: Option<GuidedConfig>,
    /// Drop every entry block whose innovation at the prediction lies beyond the χ²₂
    /// quantile of this probability ([`gate_observation`]; default `None`: no gate).
    pub gate_probability: Option<f64>,
    /// A whole-silhouette anchor: the rough stage's best match (the pose whose rendering
    /// overlaps the silhouette best near the prediction) enters the record as its
    /// projected wrist and joints, each with this std (px), wherever the measurement left
    /// that entry out (default `None`: no anchor).
    pub anchor_std_px: Option<f64>,
    /// Measure the whole silhouette outline in the update ([`crate::outline`]): distance
    /// residuals between the model's outline and the silhouette's boundary, both ways,
    /// beside the record's entries that [`OutlineConfig::record`] keeps (default `None`:
    /// the record alone).
    pub outline: Option<OutlineConfig>,
}

impl ObserveConfig {
    /// Checks the documented ranges of every part.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        self.features.validate()?;
        self.rough.validate()?;
        self.assemble.validate()?;
        if let Some(g) = &self.guided {
            g.validate()?;
        }
        if let Some(o) = &self.outline {
            o.validate()?;
        }
        if let Some(p) = self.gate_probability {
            if !(p > 0.0 && p < 1.0) {
                return Err(VisionError::InvalidConfig {
                    field: "observe.gate_probability",
                    value: p.to_string(),
                    reason: "must be in (0, 1)",
                });
            }
        }
        if let Some(s) = self.anchor_std_px {
            if !(s.is_finite() && s > 0.0) {
                return Err(VisionError::InvalidConfig {
                    field: "observe.anchor_std_px",
                    value: s.to_string(),
                    reason: "must be finite and > 0",
                });
            }
        }
        Ok(())
    }
}

/// The record of the features and the rough stage's result, measured as `config` says
/// (the feature path, or guided along the prediction N(`mean`, `cov`)), then gated.
#[allow(clippy::too_many_arguments)] // the two call sites pass distinct roles
fn measure(
    mask: &Mask,
    features: &Features,
    model: &HandModel,
    rough: &RoughResult,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    config: &ObserveConfig,
    noise: &ObsNoise,
) -> Result<Observation> {
    let mut obs = observation_from_features(mask, features, model, rough, &config.assemble)?;
    if let Some(g) = &config.guided {
        let centre = match g.centre {
            SearchCentre::Prediction => mean,
            SearchCentre::Rough => &rough.best().state,
        };
        obs = observation_guided(mask, model, centre, cov, rough.width_scale, &obs, g)?;
    }
    if let Some(p) = config.gate_probability {
        obs = gate_observation(model, mean, cov, &obs, noise, p)?.0;
    }
    if let Some(std) = config.anchor_std_px {
        let a = handfit_core::measurement::project(model, rough.best().state.as_slice())
            .map_err(|source| VisionError::Core { context: "anchor: projection of the rough match", source })?;
        let soft = |p: Option<PointObs>| p.map(|p| PointObs { std: Some(std), ..p });
        if obs.wrist.is_none() {
            obs.wrist = soft(a.wrist);
        }
        if obs.joints.is_empty() {
            obs.joints = vec![[None; 4]; model.finger_count()];
        }
        for (f, js) in a.joints.iter().enumerate() {
            for j in 0..4 {
                if obs.joints[f][j].is_none() {
                    obs.joints[f][j] = soft(js[j]);
                }
            }
        }
    }
    Ok(obs)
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
    let obs = measure(mask, &features, model, &rough, prediction_mean, prediction_cov, config, &ObsNoise::default())?;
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
    /// Tilts of the hand's long axis toward (+) or away from the camera tried with each
    /// roll, rad (default −30°, 0°, 30°): motions start from arbitrary poses, and a palm
    /// pointing at the camera shortens in the image by cos(tilt) — 13 % at 30°, which the
    /// rough stage's scale search still reaches; the steps leave no tilt in [−45°, 45°]
    /// farther than 15° from a guess.
    pub pitches: Vec<f64>,
    /// Finger configurations tried with each roll and tilt: every finger's flexions and
    /// abduction on a grid over its joint ranges ([`InitConfig::flexion_steps`] values of
    /// the proximal flexion × as many of the two distal ones, held equal, × 3 abductions),
    /// one finger at a time, twice over the fingers, and the best
    /// [`InitConfig::refine_guesses`] of all rolls and tilts refined by the rough stage
    /// (default true; false: every roll and tilt refined by the rough stage from the
    /// joints' range centres). The rough stage's own search moves each joint by its std
    /// about the prior's range centre, which does not reach a finger bent far from it.
    /// Measured over 14 foreign and 32 own-renderer sequences (docs/findings/image-path.md):
    /// the median final worst s·r error fell in all four model × renderer groups and the
    /// restarts per two-finger sequence halved.
    pub finger_grid: bool,
    /// Values per flexion range in the finger grid (default 4: 0°, 30°, 60°, 90° on the
    /// 0–90° ranges, so no flexion is more than 15° from a grid value, within the rough
    /// stage's refinement).
    pub flexion_steps: usize,
    /// Palm guesses (rolls × tilts, fingers straight) given the finger grid, best overlap
    /// first (default 72: all of the default 24 rolls × 3 tilts). The grid costs 48
    /// renderings per finger and pass, 40–60 ms per search for two fingers and about 0.3 s
    /// for five on an idle 2-vCPU machine; 8 guesses cost a ninth of that but measured no
    /// better than no grid on the own-renderer sequences (docs/findings/image-path.md).
    pub grid_guesses: usize,
    /// Guesses refined by the rough stage after the finger grid (default 3).
    pub refine_guesses: usize,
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
            pitches: [-30.0f64, 0.0, 30.0].iter().map(|d| d.to_radians()).collect(),
            finger_grid: true,
            flexion_steps: 4,
            grid_guesses: 72,
            refine_guesses: 3,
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
    /// A restart keeps the tracker's shape belief instead of resetting it to the prior:
    /// the scale-free lengths `s·r` are kept (the absolute lengths rescaled to the
    /// restart's scale) and the shape covariance is inflated by this factor, each variance
    /// capped at the prior's (default `None`: the prior's shape, as at the first frame).
    /// The shape is time-invariant, so what earlier frames measured stays true after the
    /// pose was lost — unless bad measurements had gone into it.
    pub keep_shape: Option<f64>,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        RecoveryConfig { min_iou: 0.6, min_prediction_ratio: 0.6, drift_frames: 3, keep_shape: None }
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
    /// The best IoU of the last full rough stage (not a reduced one,
    /// [`RoughConfig::reduce_tracked`]); `None` before the first.
    full_match: Option<f64>,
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
            full_match: None,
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
            full_match: None,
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
            Some(w) => smooth(w, &Observation::empty(), None, &estimate)?,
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
        let per_frame = self.tracked_rough(searched);
        let mut rough = rough_pose(mask, &features, &self.model, &mean, &cov, &per_frame, &mut self.workspace)?;
        if !rough.reduced {
            self.full_match = Some(rough.best().score);
        }
        let mut reinitialised = false;
        // Frame 0 is never restarted: it was searched, or its belief is a prior given by the
        // user, which is updated, not replaced (later frames may still recover).
        let may_restart = frame > 0 && !searched;
        if may_restart && rough.best().score < self.config.recovery.min_iou {
            let (search, restart) = self.search_frame(mask, &features)?;
            if search.best().score > rough.best().score {
                let restart = self.keep_shape(restart);
                rough = self.restart(restart, mask, &features)?;
                reinitialised = true;
                self.drifting = 0;
            }
        } else if may_restart && self.config.recovery.min_prediction_ratio > 0.0 {
            let predicted = self.workspace.iou_of(&self.model, mean.as_slice(), rough.width_scale);
            // A reduced stage's match is the prediction itself: drift is judged against the
            // last full stage's match, which the reduced stage's gate already did.
            let matched = if rough.reduced { predicted.unwrap_or(0.0) } else { rough.best().score };
            let below = predicted.is_some_and(|iou| iou < self.config.recovery.min_prediction_ratio * matched);
            self.drifting = if below { self.drifting + 1 } else { 0 };
            if self.drifting >= self.config.recovery.drift_frames.max(1) {
                self.drifting = 0;
                let belief = self.belief_around(&rough.best().state)?;
                let belief = self.keep_shape(belief);
                rough = self.restart(belief, mask, &features)?;
                reinitialised = true;
            }
        }
        if reinitialised {
            self.full_match = Some(rough.best().score);
        }
        timings.rough = t.elapsed();
        let tracker = self.tracker.as_mut().ok_or_else(no_tracker)?;
        let t = Instant::now();
        // After a restart the prediction is the restarted belief.
        let (mean, cov) = if reinitialised { (tracker.mean().clone(), tracker.cov()) } else { (mean, cov) };
        let observation = measure(
            mask,
            &features,
            &self.model,
            &rough,
            &mean,
            &cov,
            &self.config.observe,
            &self.config.tracker.obs_noise,
        )?;
        timings.assemble = t.elapsed();
        let t = Instant::now();
        let update = |e| VisionError::Core { context: "pipeline: update", source: e };
        let (observation, outline) = match &self.config.observe.outline {
            None => {
                tracker.update(&observation).map_err(update)?;
                (observation, None)
            }
            Some(oc) => {
                let observation = record_kept(observation, oc.record);
                let field = Arc::new(SilhouetteField::from_mask(mask, oc.spacing_px, oc.max_distance_px));
                let radii = OutlineResiduals::radii_of(&self.model, rough.best().state.as_slice(), rough.width_scale)?;
                let residuals = Arc::new(OutlineResiduals::new(field, radii, *oc));
                tracker.update_with(&observation, residuals.as_ref()).map_err(update)?;
                (observation, Some(residuals))
            }
        };
        let mut estimate = tracker.estimate();
        if let Some(w) = self.window.as_mut() {
            estimate = smooth(w, &observation, outline.map(|r| r as SharedResiduals), &estimate)?;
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
        let init = self.config.init.clone();
        let full = self.full_rough();
        let core = |source| VisionError::Core { context: "pipeline: first-frame prior", source };
        let zero = DVector::zeros(layout.dim());
        // Shape: the constraints' range centres (RoughPrior), pose from the guesses below.
        let fallback: Vec<f64> = (0..layout.shape_dim()).map(|_| 50.0).collect();
        let mut q_unit = DVector::zeros(layout.dim());
        q_unit[layout.q(0)] = 1.0;
        let Gaussian { mean: shape_mean, cov: shape_cov } =
            RoughPrior::default().build(&self.model, &self.constraints, q_unit.as_slice(), &fallback).map_err(core)?;
        let (origin, toward) = match features.wrist {
            Some(w) => (w.point, w.direction),
            None => (features.palm.centre, nalgebra::Vector2::new(0.0, -1.0)),
        };
        let heading = toward.y.atan2(toward.x);
        let palm_w = shape_mean[layout.palm_w()];
        let palm_d = shape_mean[layout.palm_d()];
        let pitches: &[f64] = if init.pitches.is_empty() { &[0.0] } else { &init.pitches };
        let mut guesses: Vec<(f64, DVector<f64>, f64)> = Vec::new();
        let mut width_scale = None;
        for &roll in &init.rolls {
            for &pitch in pitches {
                let across = palm_w * roll.sin().abs() + palm_d * roll.cos().abs();
                let scale = (2.0 * features.palm.radius / across.max(1e-6)).clamp(0.05, 20.0);
                let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading)
                    * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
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
                if !init.finger_grid {
                    guesses.push((0.0, mean, scale));
                    continue;
                }
                let ws = match width_scale {
                    Some(w) => w,
                    None => {
                        // The first guess prepares the scorer for this mask and calibrates the
                        // link widths to the protrusions.
                        let cov = self.search_cov(&shape_cov, scale);
                        let r = rough_pose(mask, features, &self.model, &mean, &cov, &full, &mut self.workspace)?;
                        *width_scale.insert(r.width_scale)
                    }
                };
                let iou = self.workspace.iou_of(&self.model, mean.as_slice(), ws).unwrap_or(0.0);
                guesses.push((iou, mean, scale));
            }
        }
        if init.finger_grid {
            // The palm's pose decides most of the overlap: the grid refines the best few.
            guesses.sort_by(|a, b| b.0.total_cmp(&a.0));
            guesses.truncate(init.grid_guesses.max(1));
            let ws = width_scale.unwrap_or(1.0);
            for g in &mut guesses {
                g.0 = self.finger_grid(&mut g.1, ws);
            }
        }
        let refined = if init.finger_grid {
            guesses.sort_by(|a, b| b.0.total_cmp(&a.0));
            init.refine_guesses.max(1)
        } else {
            guesses.len()
        };
        let mut best: Option<RoughResult> = None;
        for (_, mean, scale) in guesses.into_iter().take(refined) {
            let cov = self.search_cov(&shape_cov, scale);
            let rough = rough_pose(mask, features, &self.model, &mean, &cov, &full, &mut self.workspace)?;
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

    /// The search covariance of [`InitConfig`] around a guess of scale `scale`: its pose
    /// stds, the shape of `shape_cov`.
    fn search_cov(&self, shape_cov: &DMatrix<f64>, scale: f64) -> DMatrix<f64> {
        let init = &self.config.init;
        let layout = self.model.layout();
        let mut cov = shape_cov.clone();
        for i in layout.pose() {
            let s = match i {
                0 | 1 => init.search_translation_std,
                2..=5 => init.search_quaternion_std * scale.sqrt(),
                _ => init.search_angle_std,
            };
            cov[(i, i)] = s * s;
        }
        cov
    }

    /// Sets each finger of `x` to the configuration of the grid ([`InitConfig::finger_grid`])
    /// that best overlaps the silhouette of the last rough-stage call, one finger at a time,
    /// twice over the fingers; returns the best IoU.
    fn finger_grid(&mut self, x: &mut DVector<f64>, width_scale: f64) -> f64 {
        let layout = self.model.layout();
        let steps = self.config.init.flexion_steps.max(2);
        let values = |i: usize, n: usize, fallback: (f64, f64)| -> Vec<f64> {
            let (mut lo, mut hi) = self.constraints.entry_bounds(i);
            if !(lo.is_finite() && hi.is_finite()) {
                (lo, hi) = fallback;
            }
            (0..n).map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64).collect()
        };
        let mut best = self.workspace.iou_of(&self.model, x.as_slice(), width_scale).unwrap_or(0.0);
        for _ in 0..2 {
            for f in 0..layout.fingers() {
                let (i0, i1, i2, i3) = (layout.theta(f, 0), layout.theta(f, 1), layout.theta(f, 2), layout.theta(f, 3));
                let flex = (0.0, std::f64::consts::FRAC_PI_2);
                let abd = values(i0, 3, (-15f64.to_radians(), 15f64.to_radians()));
                let prox = values(i1, steps, flex);
                let dist = values(i2, steps, flex);
                let keep = [x[i0], x[i1], x[i2], x[i3]];
                let mut chosen = keep;
                for &a in &abd {
                    for &p in &prox {
                        for &d in &dist {
                            x[i0] = a;
                            x[i1] = p;
                            x[i2] = d;
                            x[i3] = d;
                            let iou = self.workspace.iou_of(&self.model, x.as_slice(), width_scale).unwrap_or(0.0);
                            if iou > best {
                                best = iou;
                                chosen = [a, p, d, d];
                            }
                        }
                    }
                }
                [x[i0], x[i1], x[i2], x[i3]] = chosen;
            }
        }
        best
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
        let full = self.full_rough();
        rough_pose(mask, features, &self.model, &m, &c, &full, &mut self.workspace)
    }

    /// The rough stage's settings for a frame's own match: with
    /// [`RoughConfig::reduce_tracked`], a tracked frame (not `searched`, after a full stage)
    /// gets the reduced stage's gate from the last full stage's match (see there).
    fn tracked_rough(&self, searched: bool) -> RoughConfig {
        let rough = &self.config.observe.rough;
        match (self.full_match, rough.reduce_tracked) {
            (Some(full), Some(ratio)) if !searched => {
                let gate = self.config.recovery.min_iou.max(ratio * full).min(1.0);
                RoughConfig {
                    prediction_iou: Some(rough.prediction_iou.map_or(gate, |t| t.max(gate))),
                    ..rough.clone()
                }
            }
            _ => rough.clone(),
        }
    }

    /// The rough stage's settings without the reduced stage ([`RoughConfig::prediction_iou`]):
    /// a search of the frame and a restart's first match run the full stage.
    fn full_rough(&self) -> RoughConfig {
        RoughConfig { prediction_iou: None, ..self.config.observe.rough.clone() }
    }

    /// `belief` with the tracker's shape kept ([`RecoveryConfig::keep_shape`]), if so set
    /// and there is a tracker.
    fn keep_shape(&self, belief: (DVector<f64>, DMatrix<f64>)) -> (DVector<f64>, DMatrix<f64>) {
        let (Some(inflation), Some(tracker)) = (self.config.recovery.keep_shape, self.tracker.as_ref()) else {
            return belief;
        };
        let (mut mean, mut cov) = belief;
        let layout = self.model.layout();
        let scale_of = |x: &DVector<f64>| layout.quaternion().map(|i| x[i] * x[i]).sum::<f64>();
        let (s_old, s_new) = (scale_of(tracker.mean()), scale_of(&mean));
        if !(s_old > 0.0 && s_new > 0.0) {
            return (mean, cov);
        }
        let k = s_old / s_new;
        let old = tracker.cov();
        let shape: Vec<usize> = layout.shape().collect();
        let prior_var: Vec<f64> = shape.iter().map(|&i| cov[(i, i)]).collect();
        for &i in &shape {
            mean[i] = tracker.mean()[i] * k;
            for j in 0..layout.dim() {
                cov[(i, j)] = 0.0;
                cov[(j, i)] = 0.0;
            }
        }
        // D (k² c P) D with D diagonal: each variance capped at the prior's, still PSD.
        let f = k * k * inflation;
        let d: Vec<f64> =
            shape.iter().zip(&prior_var).map(|(&i, &pv)| (pv / (f * old[(i, i)])).min(1.0).sqrt()).collect();
        for (a, &i) in shape.iter().enumerate() {
            for (b, &j) in shape.iter().enumerate() {
                cov[(i, j)] = f * old[(i, j)] * d[a] * d[b];
            }
        }
        (mean, cov)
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
        prior.build(&self.model, &self.constraints, state.as_slice(), &shape).map(|g| (g.mean, g.cov)).map_err(core)
    }
}

/// The entries of `obs` that `keep` keeps.
fn record_kept(mut obs: Observation, keep: RecordUse) -> Observation {
    match keep {
        RecordUse::All => obs,
        RecordUse::None => Observation::empty(),
        RecordUse::WristAndTips => {
            obs.axes.clear();
            obs.palm_lines = [None, None];
            for js in &mut obs.joints {
                js[0] = None;
                js[1] = None;
                js[2] = None;
            }
            obs
        }
    }
}

fn no_tracker() -> VisionError {
    VisionError::InvalidConfig { field: "tracker", value: "none".into(), reason: "the pipeline has no tracker" }
}

/// One frame into the smoothing window ([`SmoothingWindow::step`]); a restart at the
/// filter's belief is logged.
fn smooth(
    w: &mut SmoothingWindow,
    obs: &Observation,
    extra: Option<SharedResiduals>,
    filter: &Estimate,
) -> Result<Estimate> {
    let restarts = w.restarts();
    let smoothed = match extra {
        Some(extra) => w.step_with(obs, extra, filter),
        None => w.step(obs, filter),
    };
    let estimate = smoothed.map_err(|source| VisionError::Core { context: "pipeline: smoother", source })?;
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
    config.observe.validate()?;
    if let Some(sc) = config.smoother {
        for (field, v) in [("smoother.lag", sc.lag), ("smoother.max_iterations", sc.max_iterations)] {
            if v == 0 {
                return Err(VisionError::InvalidConfig { field, value: "0".into(), reason: "must be at least 1" });
            }
        }
    }
    let recovery = config.recovery;
    if let Some(k) = recovery.keep_shape {
        if !(k.is_finite() && k >= 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "recovery.keep_shape",
                value: k.to_string(),
                reason: "must be finite and >= 1 (an inflation of the shape covariance)",
            });
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use handfit_core::sim::paper_hand_shape;

    fn pipeline(config: PipelineConfig) -> (Pipeline, DVector<f64>) {
        let model = HandModel::two_finger();
        let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
        let layout = model.layout();
        let mut pose = DVector::zeros(layout.dim());
        pose[layout.tx()] = 160.0;
        pose[layout.ty()] = 200.0;
        pose[layout.q(0)] = 0.8f64.sqrt();
        let shape = paper_hand_shape(35.0).expect("shape");
        let Gaussian { mut mean, mut cov } =
            RoughPrior::default().build(&model, &cons, pose.as_slice(), &shape).expect("prior");
        // A learnt shape: the truth, narrowed well below the prior.
        for (i, v) in layout.shape().zip(&shape) {
            mean[i] = *v;
            cov[(i, i)] *= 0.01;
        }
        let p = Pipeline::with_prior(model, cons, mean.clone(), cov, config).expect("pipeline");
        (p, mean)
    }

    #[test]
    fn a_restart_keeps_the_scale_free_shape_with_inflated_capped_variances() {
        let config = PipelineConfig {
            recovery: RecoveryConfig { keep_shape: Some(4.0), ..RecoveryConfig::default() },
            ..PipelineConfig::default()
        };
        let (p, learnt) = pipeline(config);
        let layout = p.model().layout();
        // A restart belief at scale 0.5 (the tracker's is 0.8) with the prior's shape.
        let mut state = learnt.clone();
        state[layout.q(0)] = 0.5f64.sqrt();
        let reset = p.belief_around(&state).expect("belief");
        let (mean, cov) = p.keep_shape(reset.clone());
        let tracker_cov = p.tracker().expect("tracker").cov();
        for i in layout.shape() {
            // s·r kept: 0.8 r_old = 0.5 r_new.
            assert!((0.5 * mean[i] - 0.8 * learnt[i]).abs() < 1e-9, "entry {i}");
            let k2 = (0.8f64 / 0.5).powi(2);
            let want = (4.0 * k2 * tracker_cov[(i, i)]).min(reset.1[(i, i)]);
            assert!((cov[(i, i)] - want).abs() <= 1e-9 * want, "entry {i}: {} vs {want}", cov[(i, i)]);
            assert!(cov[(i, i)] <= reset.1[(i, i)] * (1.0 + 1e-12));
            for j in layout.pose() {
                assert_eq!(cov[(i, j)], 0.0);
            }
        }
        assert!(cov.clone().cholesky().is_some(), "not positive definite");
        // The pose part is the restart's.
        for i in layout.pose() {
            assert_eq!(mean[i], reset.0[i]);
        }
        // Without the setting the restart belief is returned as it is.
        let (p, _) = pipeline(PipelineConfig::default());
        assert_eq!(p.keep_shape(reset.clone()), reset);
    }

    #[test]
    fn recovery_and_observe_settings_are_validated() {
        let bad = [
            PipelineConfig {
                recovery: RecoveryConfig { keep_shape: Some(0.5), ..RecoveryConfig::default() },
                ..PipelineConfig::default()
            },
            PipelineConfig {
                observe: ObserveConfig { gate_probability: Some(1.0), ..ObserveConfig::default() },
                ..PipelineConfig::default()
            },
            PipelineConfig {
                observe: ObserveConfig { anchor_std_px: Some(-1.0), ..ObserveConfig::default() },
                ..PipelineConfig::default()
            },
            PipelineConfig {
                observe: ObserveConfig {
                    rough: RoughConfig { reduce_tracked: Some(f64::NAN), ..RoughConfig::default() },
                    ..ObserveConfig::default()
                },
                ..PipelineConfig::default()
            },
            PipelineConfig {
                observe: ObserveConfig {
                    rough: RoughConfig { prediction_iou: Some(1.5), ..RoughConfig::default() },
                    ..ObserveConfig::default()
                },
                ..PipelineConfig::default()
            },
            PipelineConfig {
                observe: ObserveConfig {
                    rough: RoughConfig { gated_refine_start: Some(0.0), ..RoughConfig::default() },
                    ..ObserveConfig::default()
                },
                ..PipelineConfig::default()
            },
            PipelineConfig {
                observe: ObserveConfig {
                    guided: Some(GuidedConfig { stations: 2, ..GuidedConfig::default() }),
                    ..ObserveConfig::default()
                },
                ..PipelineConfig::default()
            },
        ];
        let model = HandModel::two_finger();
        let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
        for config in bad {
            let e = Pipeline::new(model.clone(), cons.clone(), config).expect_err("refused");
            assert!(matches!(e, VisionError::InvalidConfig { .. }), "{e}");
        }
    }
}
