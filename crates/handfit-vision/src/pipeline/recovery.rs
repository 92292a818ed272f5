//! Track-loss and drift recovery: when a frame restarts the tracker, what it keeps.

use handfit_core::gaussian::Gaussian;
use nalgebra::DVector;

use crate::error::{Result, VisionError};
use crate::features::Features;
use crate::mask::Mask;
use crate::rough::{rough_pose, RoughResult};

use super::{no_tracker, Pipeline};

impl Pipeline {
    /// Restarts the tracker (and the smoothing window) at `belief` and runs the rough stage
    /// again at its prediction.
    pub(super) fn restart(
        &mut self,
        Gaussian { mean, cov }: Gaussian,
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

    /// `belief` with the tracker's shape kept ([`RecoveryConfig::keep_shape`]), if so set
    /// and there is a tracker.
    pub(super) fn keep_shape(&self, belief: Gaussian) -> Gaussian {
        let (Some(inflation), Some(tracker)) = (self.config.recovery.keep_shape, self.tracker.as_ref()) else {
            return belief;
        };
        let Gaussian { mut mean, mut cov } = belief;
        let layout = self.model.layout();
        let scale_of = |x: &DVector<f64>| layout.quaternion().map(|i| x[i] * x[i]).sum::<f64>();
        let (s_old, s_new) = (scale_of(tracker.mean()), scale_of(&mean));
        if !(s_old > 0.0 && s_new > 0.0) {
            return Gaussian::new(mean, cov);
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
        Gaussian::new(mean, cov)
    }
}
