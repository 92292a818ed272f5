//! The per-frame vision stage of `handfit track`: PNG → mask → features → (rough pose,
//! observation). Interim: until the vision crate's pipeline lands this finds the
//! silhouette and its features only and observes nothing.

use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Result};
use handfit::core::constraints::ConstraintSet;
use handfit::core::model::HandModel;
use handfit::core::observation::Observation;
use handfit::core::tracker::Tracker;
use handfit::vision::{features_from_mask, load_png, mask_from_image, FeatureConfig, Mask, MaskConfig, VisionError};
use nalgebra::DVector;

use super::record::TimingRecord;
use super::setup::fallback_shape;

/// What one frame gives the tracker.
pub struct StageOutput {
    /// The observation; `None` when no hand was found.
    pub observation: Option<Observation>,
    /// The silhouette (for overlays), when one was found.
    pub mask: Option<Mask>,
    /// A full state whose pose part places the prior (when a hand was found).
    pub pose: Option<DVector<f64>>,
    /// Decode, vision and rough times (filter is filled by the caller).
    pub timing: TimingRecord,
}

/// The per-frame stage.
pub struct FrameStage {
    model: HandModel,
    size: (u32, u32),
    mask_config: MaskConfig,
    feature_config: FeatureConfig,
}

/// Whether a vision error means "no hand in this frame" rather than a bad file.
fn is_no_hand(e: &VisionError) -> bool {
    matches!(e, VisionError::NoForeground { .. } | VisionError::AllForeground { .. } | VisionError::PalmTooSmall { .. })
}

impl FrameStage {
    /// A stage for `model` on frames of `size`.
    pub fn new(model: &HandModel, _constraints: &ConstraintSet, size: (u32, u32)) -> Result<Self> {
        Ok(FrameStage {
            model: model.clone(),
            size,
            mask_config: MaskConfig::default(),
            feature_config: FeatureConfig::default(),
        })
    }

    /// A pose at the image centre, identity rotation, unit scale (when no frame shows a hand yet).
    pub fn centre_pose(&self) -> DVector<f64> {
        let l = self.model.layout();
        let mut x = DVector::zeros(l.dim());
        x[l.tx()] = f64::from(self.size.0) / 2.0;
        x[l.ty()] = f64::from(self.size.1) / 2.0;
        x[l.q(0)] = 1.0;
        x
    }

    /// Processes one frame.
    pub fn process(&mut self, path: &Path, _tracker: Option<&Tracker>) -> Result<StageOutput> {
        let mut timing = TimingRecord::default();
        let t0 = Instant::now();
        let image = load_png(path).map_err(|e| anyhow!("{e}"))?;
        timing.decode = t0.elapsed().as_micros() as u64;
        let t1 = Instant::now();
        let none = |timing| StageOutput { observation: None, mask: None, pose: None, timing };
        let mask = match mask_from_image(&image, &self.mask_config) {
            Ok(m) => m,
            Err(e) if is_no_hand(&e) => return Ok(none(timing)),
            Err(e) => return Err(anyhow!("{}: {e}", path.display())),
        };
        let features = match features_from_mask(&mask, &self.feature_config) {
            Ok(f) => f,
            Err(e) if is_no_hand(&e) => {
                return Ok(StageOutput { mask: Some(mask), ..none(timing) });
            }
            Err(e) => return Err(anyhow!("{}: {e}", path.display())),
        };
        timing.vision = t1.elapsed().as_micros() as u64;
        // Pose from the features: wrist position, palm direction, scale from the palm radius.
        let l = self.model.layout();
        let mut x = self.centre_pose();
        let (origin, dir) = match &features.wrist {
            Some(w) => (w.point, w.direction),
            None => (features.palm.centre, nalgebra::Vector2::new(1.0, 0.0)),
        };
        x[l.tx()] = origin.x;
        x[l.ty()] = origin.y;
        let palm_w = fallback_shape(&self.model)[l.palm_w() - l.shape().start];
        let scale = (2.0 * features.palm.radius / palm_w).clamp(0.05, 20.0);
        let phi = dir.y.atan2(dir.x);
        let k = scale.sqrt();
        x[l.q(0)] = k * (phi / 2.0).cos();
        x[l.q(3)] = k * (phi / 2.0).sin();
        Ok(StageOutput { observation: Some(Observation::empty()), mask: Some(mask), pose: Some(x), timing })
    }
}
