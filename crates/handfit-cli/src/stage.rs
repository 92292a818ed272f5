//! The per-frame stage of `handfit track`: the vision crate's [`Pipeline`] (PNG → mask →
//! features → rough pose → observation → tracker step), plus what the CLI adds around
//! it: frames without a hand become pure predictions, and the silhouette is kept for
//! overlays.

use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use handfit::core::observation::Observation;
use handfit::core::prior::RoughPrior;
use handfit::core::tracker::{Estimate, Tracker};
use handfit::vision::pipeline::{Pipeline, PipelineConfig, PngInput};
use handfit::vision::{Mask, VisionError};
use nalgebra::DVector;

use super::record::TimingRecord;
use super::setup::fallback_shape;

/// What one frame produced.
pub struct StageOutput {
    /// The estimate after the frame.
    pub estimate: Estimate,
    /// The observation given to the tracker (empty when no hand was found).
    pub observation: Observation,
    /// True when no hand was found (the estimate is a pure prediction).
    pub no_hand: bool,
    /// Why no hand was found (the vision stage's message), if so.
    pub no_hand_reason: Option<String>,
    /// The track was lost and restarted from a search of this frame.
    pub reinitialised: bool,
    /// Which of several tracks the estimate is ([`Pipeline::reported_track`]; 0 with one).
    pub track: usize,
    /// Stage timings.
    pub timing: TimingRecord,
}

/// The per-frame stage.
pub struct FrameStage {
    model: HandModel,
    constraints: ConstraintSet,
    config: PipelineConfig,
    size: (u32, u32),
    pipeline: Pipeline,
}

/// Whether a vision error means "no hand in this frame" rather than a bad file.
fn is_no_hand(e: &VisionError) -> bool {
    matches!(e, VisionError::NoForeground { .. } | VisionError::AllForeground { .. } | VisionError::PalmTooSmall { .. })
}

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

impl FrameStage {
    /// A stage for `model` on frames of `size` with the pipeline settings `config`; `prior`
    /// is the initial belief, or `None` to let the pipeline make it from the first frame
    /// with a hand.
    pub fn new(
        model: &HandModel,
        constraints: &ConstraintSet,
        config: PipelineConfig,
        size: (u32, u32),
        prior: Option<Gaussian>,
    ) -> Result<Self> {
        let pipeline = match prior {
            Some(Gaussian { mean, cov }) => {
                Pipeline::with_prior(model.clone(), constraints.clone(), mean, cov, config.clone())
            }
            None => Pipeline::new(model.clone(), constraints.clone(), config.clone()),
        }
        .map_err(|e| anyhow!("cannot start the pipeline: {e}"))?;
        Ok(FrameStage { model: model.clone(), constraints: constraints.clone(), config, size, pipeline })
    }

    /// A pose at the image centre, identity rotation, unit scale.
    pub fn centre_pose(model: &HandModel, size: (u32, u32)) -> DVector<f64> {
        let l = model.layout();
        let mut x = DVector::zeros(l.dim());
        x[l.tx()] = f64::from(size.0) / 2.0;
        x[l.ty()] = f64::from(size.1) / 2.0;
        x[l.q(0)] = 1.0;
        x
    }

    /// Tracks the stage's pipeline runs ([`TracksConfig::count`](handfit::vision::pipeline::TracksConfig::count)).
    pub fn tracks(&self) -> usize {
        self.config.tracks.count
    }

    /// The silhouette the last frame gave (for overlays and `--masks`); `None` if it had none.
    pub fn silhouette(&self) -> Option<&Mask> {
        self.pipeline.last_mask()
    }

    /// Makes the background from the median of the first frames, if the settings ask for
    /// one (`--background-frames`).
    ///
    /// # Errors
    /// Too few frames, an unreadable frame, frames of another size.
    pub fn prepare_background<'a, I>(&mut self, frames: I) -> Result<()>
    where
        I: IntoIterator,
        I::Item: Into<PngInput<'a>>,
    {
        self.pipeline.prepare_background(frames).map_err(|e| anyhow!("background: {e}"))
    }

    /// Processes one frame; `label` names it in messages (its path, or the stream frame's
    /// origin).
    ///
    /// # Errors
    /// A file that cannot be read or decoded, or a numerical breakdown of the tracker.
    pub fn process(&mut self, input: PngInput<'_>, label: &str) -> Result<StageOutput> {
        let frame_before = self.pipeline.frame();
        match self.pipeline.step_png(input) {
            Ok(r) => {
                let t = &r.timings;
                let timing = TimingRecord {
                    decode: micros(t.decode),
                    vision: micros(t.mask + t.features),
                    rough: micros(t.rough + t.assemble),
                    filter: micros(t.predict + t.update),
                };
                Ok(StageOutput {
                    estimate: r.estimate,
                    observation: r.observation,
                    no_hand: false,
                    no_hand_reason: None,
                    reinitialised: r.reinitialised,
                    track: r.track,
                    timing,
                })
            }
            Err(e) if is_no_hand(&e) => {
                let t0 = Instant::now();
                let estimate = self.predict_only()?;
                let timing = TimingRecord { filter: micros(t0.elapsed()), ..TimingRecord::default() };
                Ok(StageOutput {
                    estimate,
                    observation: Observation::empty(),
                    no_hand: true,
                    no_hand_reason: Some(e.to_string()),
                    reinitialised: false,
                    track: self.pipeline.reported_track(),
                    timing,
                })
            }
            // The rough stage or the assembly failed after the prediction: the pipeline's
            // tracker holds that prediction (a frame without observation).
            Err(e) if self.pipeline.frame() > frame_before && !matches!(e, VisionError::Core { .. }) => {
                let estimate = self.pipeline.tracker().map(Tracker::estimate).ok_or_else(|| anyhow!("{label}: {e}"))?;
                Ok(StageOutput {
                    estimate,
                    observation: Observation::empty(),
                    no_hand: true,
                    no_hand_reason: Some(e.to_string()),
                    reinitialised: false,
                    // The frame's prediction is this pipeline's own track's.
                    track: 0,
                    timing: TimingRecord::default(),
                })
            }
            Err(e) => {
                let msg = e.to_string();
                Err(if msg.contains(label) { anyhow!("{msg}") } else { anyhow!("{label}: {msg}") })
            }
        }
    }

    /// A frame without hand: the pipeline's belief predicted (and truncated) to this frame
    /// ([`Pipeline::skip_frame`]; depth hypotheses are kept). Before the first frame with
    /// a hand there is no belief yet: the record carries the rough prior around the image
    /// centre, and the pipeline still starts from the first frame with a hand.
    fn predict_only(&mut self) -> Result<Estimate> {
        let err = |e: handfit::core::CoreError| anyhow!("prediction without observation failed: {e}");
        if let Some(estimate) =
            self.pipeline.skip_frame().map_err(|e| anyhow!("prediction without observation failed: {e}"))?
        {
            return Ok(estimate);
        }
        let centre = Self::centre_pose(&self.model, self.size);
        let Gaussian { mean, cov } = RoughPrior::default()
            .build(&self.model, &self.constraints, centre.as_slice(), &fallback_shape(&self.model))
            .map_err(err)?;
        let t =
            Tracker::new(self.model.clone(), self.constraints.clone(), mean, cov, self.config.tracker).map_err(err)?;
        Ok(t.estimate())
    }
}
