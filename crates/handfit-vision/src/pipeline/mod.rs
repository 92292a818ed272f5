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

mod config;
mod init;
mod noise;
mod observe;
mod recovery;
mod schedule;
mod tracks;

pub use config::{
    GridScore, ImageScale, InitConfig, ObserveConfig, PipelineConfig, RecoveryConfig, TrackReport, TracksConfig,
    DEFAULT_TRACKS, MAX_TRACKS,
};
pub use noise::NoiseAdaptationConfig;
pub use observe::observe;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::Gaussian;
use handfit_core::measurement::SharedResiduals;
use handfit_core::model::HandModel;
use handfit_core::observation::Observation;
use handfit_core::tracker::{Estimate, SmoothingWindow, Tracker};
use nalgebra::{DMatrix, DVector};

use crate::error::{Result, VisionError};
use crate::features::{features_from_mask_with, FeatureScratch, Features};
use crate::load::{decode_png, load_png, DecodedImage};
use crate::mask::{BackgroundModel, Mask, Segmenter};
use crate::outline::{measure_radii, OutlineResiduals, RecordUse, SilhouetteField};
use crate::render::render_silhouette_with;
use crate::rough::{RoughResult, RoughWorkspace};

use config::validate;
use observe::measure;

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
    /// Which track the result is (0 with one track, [`PipelineConfig::tracks`]).
    pub track: usize,
}

/// A PNG given as a file or as bytes.
#[derive(Debug, Clone, Copy)]
pub enum PngInput<'a> {
    /// A file.
    Path(&'a Path),
    /// Encoded bytes.
    Bytes(&'a [u8]),
    /// A frame of a PNG stream (its errors name the frame).
    Frame(crate::stream::StreamFrame<'a>),
}

impl<'a> From<crate::stream::StreamFrame<'a>> for PngInput<'a> {
    fn from(f: crate::stream::StreamFrame<'a>) -> Self {
        PngInput::Frame(f)
    }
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
/// prediction and updates with the assembled record and (by default) the outline
/// measurement, on each of the tracks ([`TracksConfig`]; five by default, reported by their
/// median; [`PipelineConfig::record_only`] is one track on the record alone, the paper's
/// path). If a frame fails after its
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
    prior: Option<Gaussian>,
    tracker: Option<Tracker>,
    window: Option<SmoothingWindow>,
    workspace: RoughWorkspace,
    /// The features' buffers, reused from frame to frame.
    feature_scratch: FeatureScratch,
    frame: usize,
    /// Consecutive frames whose prediction fell below the drift ratio.
    drifting: usize,
    /// The best match of the last rough stage that searched (not a reduced one,
    /// [`RoughConfig::every`](crate::rough::RoughConfig::every)); `None` before the first.
    full_match: Option<schedule::SearchMatch>,
    /// Tracked frames since the last search ([`RoughConfig::budget_frames`](crate::rough::RoughConfig::budget_frames)).
    since_search: usize,
    /// Scratch of the record's innovation test ([`RoughEvery::WhenNeeded`](crate::rough::RoughEvery::WhenNeeded)).
    innovation_entries: Vec<handfit_core::measurement::ScalarEntry>,
    /// Segmentation state: the background, the skin model.
    segmenter: Segmenter,
    /// The silhouette of the last PNG frame, `None` if it had none.
    last_mask: Option<Mask>,
    /// The belief the first frame started from: the given prior, or the search's.
    start: Option<Gaussian>,
    /// The other tracks ([`PipelineConfig::tracks`]), made at the first frame.
    others: Vec<Pipeline>,
    /// Per track (this pipeline's own first): the summed outline fit and the frames summed.
    fits: Vec<(f64, usize)>,
    /// The first frame's search's next-best beliefs, best first: where the other tracks
    /// start ([`TracksConfig`]).
    candidates: Vec<Gaussian>,
    /// The record's noise learnt from the innovations ([`ObserveConfig::noise_adaptation`]).
    noise: Option<noise::NoiseAdaptation>,
    /// The frame count at the last search for a merged track
    /// ([`tracks::MERGE_SEARCH_FRAMES`]).
    last_merge_search: usize,
    /// The factor the settings were scaled by at construction ([`PipelineConfig::image_scale`];
    /// the scaled settings say 1), for the outline fit's settings without an outline
    /// ([`Pipeline::fit_settings`]); the other tracks take it on.
    image_scale: f64,
}

impl Pipeline {
    /// A pipeline whose prior is made from the first frame's silhouette.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for bad vision settings; [`VisionError::Core`] for a
    /// bad model, constraints of the wrong dimension or a bad tracker setting;
    /// [`VisionError::BackgroundUnreadable`] for a background file that cannot be loaded.
    pub fn new(model: HandModel, constraints: ConstraintSet, config: PipelineConfig) -> Result<Self> {
        validate(&model, &constraints, &config)?;
        // The settings in this image's pixels (the same settings at 1).
        let ImageScale(image_scale) = config.image_scale;
        let config = config.at_image_scale(image_scale);
        let segmenter = Segmenter::new(&config.mask)?;
        let noise = config.observe.noise_adaptation.map(noise::NoiseAdaptation::new);
        Ok(Self {
            model,
            constraints,
            config,
            prior: None,
            tracker: None,
            window: None,
            workspace: RoughWorkspace::default(),
            feature_scratch: FeatureScratch::default(),
            frame: 0,
            drifting: 0,
            full_match: None,
            since_search: 0,
            innovation_entries: Vec::new(),
            segmenter,
            last_mask: None,
            start: None,
            others: Vec::new(),
            fits: Vec::new(),
            candidates: Vec::new(),
            noise,
            last_merge_search: 0,
            image_scale,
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
        let mut p = Self::new(model, constraints, config)?;
        p.window = new_window(&p.model, &p.constraints, &p.config, &mean, &cov)?;
        p.start = Some(Gaussian::new(mean.clone(), cov.clone()));
        let tracker = Tracker::new(p.model.clone(), p.constraints.clone(), mean, cov, p.config.tracker)
            .map_err(|source| VisionError::Core { context: "pipeline: tracker", source })?;
        p.tracker = Some(tracker);
        Ok(p)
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

    /// The segmentation state (background, skin model, the last method used).
    pub fn segmenter(&self) -> &Segmenter {
        &self.segmenter
    }

    /// The segmentation state, to set a background made elsewhere
    /// ([`Segmenter::set_background`]).
    pub fn segmenter_mut(&mut self) -> &mut Segmenter {
        &mut self.segmenter
    }

    /// The silhouette the last PNG frame gave ([`Pipeline::step_png`]), `None` before the
    /// first or when segmentation found no hand.
    pub fn last_mask(&self) -> Option<&Mask> {
        self.last_mask.as_ref()
    }

    /// Makes the background from the median of the first frames of `frames`, if the
    /// settings ask for one ([`BackgroundConfig::frames`](crate::mask::BackgroundConfig::frames))
    /// and none is known yet; otherwise does nothing. The frames are decoded here and again
    /// when they are tracked.
    ///
    /// # Errors
    /// [`VisionError::TooFewBackgroundFrames`] if `frames` holds fewer than asked for; the
    /// frames' loading errors; [`VisionError::BackgroundSizeMismatch`].
    pub fn prepare_background<'a, I>(&mut self, frames: I) -> Result<()>
    where
        I: IntoIterator,
        I::Item: Into<PngInput<'a>>,
    {
        let needed = self.segmenter.background_frames_needed();
        if needed == 0 {
            return Ok(());
        }
        let images: Vec<DecodedImage> =
            frames.into_iter().take(needed).map(|f| decode(f.into())).collect::<Result<_>>()?;
        if images.len() < needed {
            return Err(VisionError::TooFewBackgroundFrames { needed, got: images.len() });
        }
        self.segmenter.set_background(BackgroundModel::median_of(&images)?);
        Ok(())
    }

    /// The track whose estimate the last frame reported ([`FrameResult::track`]; 0 with
    /// one track): the one whose outline has fitted best so far.
    pub fn reported_track(&self) -> usize {
        self.best_track()
    }

    /// The prior made from the first frame, once it has been made.
    pub fn initial_prior(&self) -> Option<&Gaussian> {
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
        let own = match self.window.as_mut() {
            Some(w) => smooth(w, &Observation::empty(), None, &estimate)?,
            None => estimate,
        };
        self.skip_tracks(own).map(Some)
    }

    /// One frame from a PNG file, PNG bytes or a frame of a PNG stream: segmented by the pipeline's [`Segmenter`]
    /// ([`MaskConfig::segment`](crate::mask::MaskConfig::segment)), then
    /// [`Pipeline::step_mask`]. After a tracked frame segmented by skin colour the skin
    /// model is re-estimated inside the estimate's rendered silhouette
    /// ([`Segmenter::adapt`]).
    ///
    /// # Errors
    /// The loading and segmentation errors ([`load_png`], [`decode_png`],
    /// [`Segmenter::mask`]), and those of [`Pipeline::step_mask`].
    pub fn step_png<'a>(&mut self, input: impl Into<PngInput<'a>>) -> Result<FrameResult> {
        let t0 = Instant::now();
        self.last_mask = None;
        let image = decode(input.into())?;
        let decode = t0.elapsed();
        let t1 = Instant::now();
        let mask = self.segmenter.mask(&image)?;
        let mask_time = t1.elapsed();
        let result = self.step_mask(&mask);
        self.last_mask = Some(mask);
        let mut result = result?;
        if self.segmenter.adapts() {
            self.adapt_skin(&image, &result);
        }
        result.timings.decode = decode;
        result.timings.mask = mask_time;
        result.timings.total += decode + mask_time;
        Ok(result)
    }

    /// Re-estimates the skin model inside the estimate's silhouette (rendered as the rough
    /// stage rendered, without forearm), on a frame whose track is followed: not restarted,
    /// and the estimate overlapping the frame's silhouette by at least
    /// [`RecoveryConfig::min_iou`] (the pipeline's own test of a followed hand), so that a
    /// lost track does not teach the model the background.
    fn adapt_skin(&mut self, image: &DecodedImage, result: &FrameResult) {
        let (x, render) = (result.estimate.mean.as_slice(), result.rough.render());
        let iou = self.workspace.iou_with(&self.model, x, &render).unwrap_or(0.0);
        if result.reinitialised || iou < self.config.recovery.min_iou {
            log::debug!(
                "frame {}: skin model kept (estimate's IoU {iou:.2}, restarted: {})",
                result.frame,
                result.reinitialised
            );
            return;
        }
        match render_silhouette_with(&self.model, x, image.width(), image.height(), &render) {
            Ok(tracked) if self.segmenter.adapt(image, &tracked) => {
                let skin = self.segmenter.skin();
                log::debug!(
                    "frame {}: skin model (Cb, Cr) = ({:.1}, {:.1}), std ({:.1}, {:.1})",
                    result.frame,
                    skin.mean.x,
                    skin.mean.y,
                    skin.cov[(0, 0)].sqrt(),
                    skin.cov[(1, 1)].sqrt()
                );
            }
            Ok(_) => {}
            Err(e) => log::warn!("frame {}: skin model not adapted: {e}", result.frame),
        }
    }

    /// One frame from a silhouette mask. With several tracks ([`PipelineConfig::tracks`])
    /// every track takes the frame and the result is that of the track whose outline has
    /// fitted the silhouettes best so far ([`FrameResult::track`]).
    ///
    /// # Errors
    /// [`features_from_mask`](crate::features::features_from_mask)'s errors (the tracker untouched); [`VisionError::Core`] if
    /// the tracker fails (a numerical breakdown) or the first frame's prior cannot be made.
    pub fn step_mask(&mut self, mask: &Mask) -> Result<FrameResult> {
        if self.config.tracks.count > 1 {
            self.step_tracks(mask)
        } else {
            self.step_one(mask)
        }
    }

    /// One frame of this track alone.
    fn step_one(&mut self, mask: &Mask) -> Result<FrameResult> {
        let inputs = self.frame_inputs(mask)?;
        self.step_one_with(mask, inputs)
    }

    /// What this track's step derives from the mask before it looks at its own state: the
    /// features and, with the outline, the silhouette's distance field. Tracks with the
    /// same settings derive the same, so several tracks share one ([`same_frame_inputs`]).
    ///
    /// # Errors
    /// [`features_from_mask`](crate::features::features_from_mask)'s.
    fn frame_inputs(&mut self, mask: &Mask) -> Result<FrameInputs> {
        let t = Instant::now();
        let features = features_from_mask_with(mask, &self.config.observe.features, &mut self.feature_scratch)?;
        let field = self
            .config
            .observe
            .outline
            .as_ref()
            .map(|oc| Arc::new(SilhouetteField::from_mask(mask, oc.spacing_px, oc.field_reach_px())));
        Ok(FrameInputs { features, field, elapsed: t.elapsed() })
    }

    /// One frame of this track from the mask's `inputs` ([`Pipeline::frame_inputs`] with
    /// this track's settings).
    fn step_one_with(&mut self, mask: &Mask, inputs: FrameInputs) -> Result<FrameResult> {
        let start = Instant::now();
        let mut timings = Timings::default();
        let FrameInputs { features, field: shared_field, elapsed } = inputs;
        // The derivation's own time, also where another track derived them for this one.
        timings.features = elapsed;

        let t = Instant::now();
        let searched = self.tracker.is_none();
        if searched {
            let (_, Gaussian { mean, cov }) = self.search_frame(mask, &features)?;
            let tracker = Tracker::new(
                self.model.clone(),
                self.constraints.clone(),
                mean.clone(),
                cov.clone(),
                self.config.tracker,
            )
            .map_err(|source| VisionError::Core { context: "pipeline: tracker from the first frame", source })?;
            self.window = new_window(&self.model, &self.constraints, &self.config, &mean, &cov)?;
            self.prior = Some(Gaussian::new(mean, cov));
            self.start.clone_from(&self.prior);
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
        // Frame 0 is never restarted: it was searched, or its belief is a prior given by the
        // user, which is updated, not replaced (later frames may still recover).
        let may_restart = frame > 0 && !searched;
        let scheduled = self.scheduled_rough(mask, &features, &mean, &cov, may_restart)?;
        let (mut rough, mut observation) = (scheduled.rough, scheduled.observation);
        if may_restart {
            log::debug!(
                "frame {frame}: prediction IoU {:.3}, best {:.3} ({})",
                rough.prediction_score,
                rough.best().score,
                if rough.reduced { "passed on" } else { "searched" }
            );
        }
        let mut reinitialised = false;
        if may_restart && rough.best().score < self.config.recovery.min_iou {
            let (search, restart) = self.search_frame(mask, &features)?;
            if search.best().score > rough.best().score {
                log::debug!("frame {frame}: restart: lost (best IoU {:.3})", rough.best().score);
                let restart = self.keep_shape(restart);
                rough = self.restart(restart, mask, &features)?;
                reinitialised = true;
                self.drifting = 0;
            }
        } else if may_restart && self.config.recovery.min_prediction_ratio > 0.0 {
            // The prediction's IoU: the rough stage matched this frame's mean first, rendered
            // as it rendered every candidate (not rendered again here).
            let predicted = rough.prediction_score;
            // A reduced stage's match is the prediction itself: drift is judged against the
            // last search's match, which the schedule's overlap test already did.
            let matched = if rough.reduced { predicted } else { rough.best().score };
            let below = predicted < self.config.recovery.min_prediction_ratio * matched;
            self.drifting = if below { self.drifting + 1 } else { 0 };
            if self.drifting >= self.config.recovery.drift_frames.max(1) {
                log::debug!("frame {frame}: restart: drifting ({} frames)", self.drifting);
                self.drifting = 0;
                let belief = self.belief_around(&rough.best().state)?;
                let belief = self.keep_shape(belief);
                rough = self.restart(belief, mask, &features)?;
                reinitialised = true;
            }
        }
        if reinitialised {
            self.full_match = Some(schedule::SearchMatch::of(&rough, &features));
            self.since_search = 0;
            observation = None;
        }
        timings.rough = t.elapsed();
        let tracker = self.tracker.as_ref().ok_or_else(no_tracker)?;
        let t = Instant::now();
        // After a restart the prediction is the restarted belief.
        let (mean, cov) = if reinitialised { (tracker.mean().clone(), tracker.cov()) } else { (mean, cov) };
        let observation = match observation {
            Some(passed) => passed,
            None => measure(
                mask,
                &features,
                &self.model,
                &rough,
                &mean,
                &cov,
                &self.config.observe,
                &self.config.tracker.obs_noise,
            )?,
        };
        // The noise is learnt from tracked frames only: the first frame's and a restarted
        // frame's prediction is a search's or a prior's, not the recursion's.
        let observation = match self.noise.as_mut() {
            Some(n) => {
                let noise = &self.config.tracker.obs_noise;
                if frame > 0 && !searched && !reinitialised {
                    n.learn(&self.model, &mean, &cov, &observation, noise)?;
                }
                n.apply(observation, noise)
            }
            None => observation,
        };
        let tracker = self.tracker.as_mut().ok_or_else(no_tracker)?;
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
                let field = match shared_field {
                    Some(f) => f,
                    None => Arc::new(SilhouetteField::from_mask(mask, oc.spacing_px, oc.field_reach_px())),
                };
                let best = rough.best().state.as_slice();
                let radii = OutlineResiduals::radii_with(&self.model, best, &rough.render())?;
                let mut residuals = if oc.measured_radii {
                    let tapered = measure_radii(&self.model, best, &field, &radii)?;
                    OutlineResiduals::tapered(field, tapered, *oc)
                } else {
                    OutlineResiduals::new(field, radii, *oc)
                };
                if let Some(n) = self.noise.as_mut() {
                    if frame > 0 && !reinitialised {
                        n.learn_residuals(&self.model, &mean, &cov, &residuals, oc.boundary_std_px)?;
                    }
                    let f = n.factor(noise::EntryKind::Outline);
                    if f > 1.0 {
                        residuals = residuals.with_boundary_std(oc.boundary_std_px * f.sqrt());
                    }
                }
                if oc.curvature {
                    residuals = residuals.with_curvature(&self.model, &cov);
                }
                if oc.predicted_windows {
                    residuals = residuals.with_prediction(&self.model, &cov);
                }
                let residuals = Arc::new(residuals);
                tracker.update_with(&observation, residuals.as_ref()).map_err(update)?;
                (observation, Some(residuals))
            }
        };
        let mut estimate = tracker.estimate();
        if let Some(w) = self.window.as_mut() {
            estimate = smooth(w, &observation, outline.map(|r| r as SharedResiduals), &estimate)?;
        }
        timings.update = t.elapsed();
        timings.total = start.elapsed() + elapsed;
        Ok(FrameResult { frame, estimate, observation, rough, features, timings, reinitialised, track: 0 })
    }
}

/// A mask's features and outline field ([`Pipeline::frame_inputs`]).
#[derive(Clone)]
struct FrameInputs {
    features: Features,
    /// The silhouette's distance field, where the outline is measured.
    field: Option<Arc<SilhouetteField>>,
    /// Time taken to derive them.
    elapsed: Duration,
}

/// Whether tracks observing with `a` and `b` derive the same [`FrameInputs`] from a mask:
/// the same feature settings and the same outline field's spacing and reach.
fn same_frame_inputs(a: &ObserveConfig, b: &ObserveConfig) -> bool {
    let field = |o: &ObserveConfig| o.outline.map(|oc| (oc.spacing_px, oc.field_reach_px()));
    a.features == b.features && field(a) == field(b)
}

fn decode(input: PngInput<'_>) -> Result<DecodedImage> {
    match input {
        PngInput::Path(p) => load_png(p),
        PngInput::Bytes(b) => decode_png(b),
        PngInput::Frame(f) => f.decode(),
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

/// Tracks a sequence of PNG files: the estimates after each frame.
///
/// `prior`: the belief before the first frame, or `None` to make it from the first
/// frame's silhouette ([`InitConfig`]).
///
/// A background from the median of the first frames ([`Pipeline::prepare_background`]) is
/// made before the first frame is tracked.
///
/// # Errors
/// Frames of different sizes ([`check_frame_sizes`](crate::load::check_frame_sizes), before
/// any frame is decoded); those of [`Pipeline::prepare_background`]; then the first frame's
/// error, as [`Pipeline::step_png`] (the path is named by the loading errors; later errors
/// carry the frame's own origin).
pub fn track_pngs<P: AsRef<Path>>(
    paths: impl IntoIterator<Item = P>,
    model: HandModel,
    constraints: ConstraintSet,
    prior: Option<Gaussian>,
    config: PipelineConfig,
) -> Result<Vec<Estimate>> {
    let paths: Vec<P> = paths.into_iter().collect();
    crate::load::check_frame_sizes(&paths)?;
    let mut pipeline = match prior {
        Some(Gaussian { mean, cov }) => Pipeline::with_prior(model, constraints, mean, cov, config)?,
        None => Pipeline::new(model, constraints, config)?,
    };
    pipeline.prepare_background(paths.iter().map(|p| PngInput::Path(p.as_ref())))?;
    paths.iter().map(|p| pipeline.step_png(p.as_ref()).map(|r| r.estimate)).collect()
}

#[cfg(test)]
mod tests;
