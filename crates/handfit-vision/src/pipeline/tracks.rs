//! Several tracks of one sequence ([`TracksConfig`](super::TracksConfig)): the other tracks
//! start from the first frame's search's next-best guesses (or from drawn means of the first
//! frame's prior), every track takes every frame, and the frame reports the track whose
//! outline has fitted best so far.

use std::sync::Arc;

use handfit_core::gaussian::Gaussian;
use handfit_core::tracker::Estimate;
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use crate::error::{Result, VisionError};
use crate::mask::Mask;
use crate::outline::{outline_fit, OutlineConfig, SilhouetteField, OUTLINE_FIT_REACH};

use super::{FrameResult, Pipeline, TracksConfig};

impl Pipeline {
    /// One frame of every track; the result of the best-fitting one.
    pub(super) fn step_tracks(&mut self, mask: &Mask) -> Result<FrameResult> {
        let mut results = vec![self.step_one(mask)?];
        if self.others.is_empty() && self.fits.is_empty() {
            self.start_tracks()?;
            self.fits = vec![(0.0, 0); 1 + self.others.len()];
        }
        // A track that fails is dropped (with its fit); the first is this pipeline's own,
        // whose errors are the frame's.
        let mut k = 0;
        while k < self.others.len() {
            match self.others[k].step_one(mask) {
                Ok(r) => {
                    results.push(r);
                    k += 1;
                }
                Err(e) => {
                    log::warn!("frame {}: track {} dropped: {e}", self.frame.saturating_sub(1), k + 1);
                    self.others.remove(k);
                    self.fits.remove(k + 1);
                }
            }
        }
        let gate = OutlineConfig::default().max_distance_px;
        let field =
            Arc::new(SilhouetteField::from_mask(mask, OutlineConfig::default().spacing_px, OUTLINE_FIT_REACH * gate));
        for (r, fit) in results.iter().zip(self.fits.iter_mut()) {
            if let Some(f) = outline_fit(&self.model, &field, r.estimate.mean.as_slice(), r.rough.width_scale, gate)? {
                fit.0 += f;
                fit.1 += 1;
            }
        }
        let best = self.best_track().min(results.len() - 1);
        let mut result = results.swap_remove(best);
        result.track = best;
        Ok(result)
    }

    /// A frame without observation for the other tracks too; the estimate of the
    /// best-fitting track (`own` is this track's).
    pub(super) fn skip_tracks(&mut self, own: Estimate) -> Result<Estimate> {
        let mut estimates = vec![own];
        for o in &mut self.others {
            if let Some(e) = o.skip_frame()? {
                estimates.push(e);
            }
        }
        let best = self.best_track().min(estimates.len() - 1);
        Ok(estimates.swap_remove(best))
    }

    /// Every track's current estimate, this pipeline's own first and the others in their
    /// order (the index a record's `track` names), for a track that has a tracker.
    pub fn track_estimates(&self) -> Vec<Estimate> {
        std::iter::once(self).chain(self.others.iter()).filter_map(|p| p.tracker().map(|t| t.estimate())).collect()
    }

    /// The track with the least mean fit so far (0 before any).
    pub(super) fn best_track(&self) -> usize {
        let mean_fit = |&(sum, n): &(f64, usize)| if n > 0 { sum / n as f64 } else { f64::INFINITY };
        (0..self.fits.len()).min_by(|&a, &b| mean_fit(&self.fits[a]).total_cmp(&mean_fit(&self.fits[b]))).unwrap_or(0)
    }

    /// Makes the other tracks, after this track's first frame: each a pipeline of one
    /// track, started from the first frame's search's next-best belief (`candidates`), or,
    /// without one (a given prior, or fewer refined guesses than tracks), from the first
    /// frame's prior with its mean drawn from that prior.
    fn start_tracks(&mut self) -> Result<()> {
        let Some(Gaussian { mean, cov }) = self.start.clone() else { return Ok(()) };
        let TracksConfig { count, seed } = self.config.tracks;
        let chol = cov.clone().cholesky().ok_or(VisionError::InvalidConfig {
            field: "tracks.count",
            value: count.to_string(),
            reason: "the first frame's prior is not positive definite, so no start can be drawn from it",
        })?;
        let l = chol.l();
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let config = super::PipelineConfig { tracks: TracksConfig::default(), ..self.config.clone() };
        let mut candidates = std::mem::take(&mut self.candidates).into_iter();
        for _ in 1..count {
            let Gaussian { mean: m, cov: c } = match candidates.next() {
                Some(g) => g,
                None => {
                    let z = DVector::from_fn(mean.len(), |_, _| rng.sample::<f64, _>(StandardNormal));
                    Gaussian::new(&mean + &l * z, cov.clone())
                }
            };
            self.others.push(Pipeline::with_prior(self.model.clone(), self.constraints.clone(), m, c, config.clone())?);
        }
        Ok(())
    }
}
