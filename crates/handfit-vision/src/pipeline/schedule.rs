//! When a tracked frame runs the rough stage's search ([`RoughEvery`]): every frame, or
//! only where the track's own evidence asks for it.

use handfit_core::measurement::linearize_into;
use handfit_core::observation::Observation;
use nalgebra::{DMatrix, DVector};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::observe::measure;
use super::Pipeline;
use crate::error::{Result, VisionError};
use crate::features::Features;
use crate::guided::mahalanobis2;
use crate::mask::Mask;
use crate::rough::{prediction_match, rough_pose, RoughEvery, RoughResult};

/// Why a tracked frame searched under [`RoughEvery::WhenNeeded`] (logged).
#[derive(Debug, Clone, Copy, PartialEq)]
enum SearchReason {
    /// The prediction's IoU would count as lost or drifting.
    Overlap(f64),
    /// The last search found the prediction drifting.
    Drifting,
    /// The record's innovation χ² (value, quantile, entries) is beyond the quantile.
    Innovation(f64, f64, usize),
    /// The record at the prediction is empty.
    Unobserved,
    /// [`RoughConfig::budget_frames`](crate::rough::RoughConfig::budget_frames) frames since the last search.
    Budget,
}

/// A tracked frame's rough stage: its result, and the record already assembled from it
/// when the frame did not search (the same record [`measure`] gives for that result).
pub(super) struct Scheduled {
    pub rough: RoughResult,
    pub observation: Option<Observation>,
}

impl Pipeline {
    /// The rough stage of a frame at the prediction N(`mean`, `cov`): the search, unless
    /// [`RoughEvery::WhenNeeded`] lets a `tracked` frame (not the first, not searched) pass
    /// the prediction on. Counts the frames since the last search.
    pub(super) fn scheduled_rough(
        &mut self,
        mask: &Mask,
        features: &Features,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
        tracked: bool,
    ) -> Result<Scheduled> {
        let config = &self.config.observe.rough;
        let last_search = self.full_match.filter(|_| tracked && config.every == RoughEvery::WhenNeeded);
        if let Some(last) = last_search {
            // The triggers that need no match are tested before one is made.
            let reason = if self.since_search + 1 >= config.budget_frames {
                SearchReason::Budget
            } else if self.drifting > 0 {
                SearchReason::Drifting
            } else {
                let passed = prediction_match(mask, features, &self.model, mean, config, &mut self.workspace)?;
                match self.search_reason(&passed, last, mask, features, mean, cov)? {
                    Ok(observation) => {
                        self.since_search += 1;
                        return Ok(Scheduled { rough: passed, observation: Some(observation) });
                    }
                    Err(reason) => reason,
                }
            };
            log::debug!("frame {}: the rough stage searches: {reason}", self.frame.saturating_sub(1));
        }
        let rough =
            rough_pose(mask, features, &self.model, mean, cov, &self.config.observe.rough, &mut self.workspace)?;
        if !rough.reduced {
            self.full_match = Some(rough.best().score);
            self.since_search = 0;
        }
        Ok(Scheduled { rough, observation: None })
    }

    /// `Ok(record)` when the prediction `passed` on may stand for the search (the record
    /// assembled from it), else why the frame searches ([`RoughEvery::WhenNeeded`]'s
    /// triggers that need the match, cheapest first; the budget and the drift are tested
    /// before the match is made). `last` is the last search's best IoU.
    fn search_reason(
        &mut self,
        passed: &RoughResult,
        last: f64,
        mask: &Mask,
        features: &Features,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
    ) -> Result<std::result::Result<Observation, SearchReason>> {
        let recovery = &self.config.recovery;
        let iou = passed.prediction_score;
        if iou < recovery.min_iou.max(recovery.min_prediction_ratio * last) {
            return Ok(Err(SearchReason::Overlap(iou)));
        }
        let noise = &self.config.tracker.obs_noise;
        let obs = measure(mask, features, &self.model, passed, mean, cov, &self.config.observe, noise)?;
        let entries = &mut self.innovation_entries;
        linearize_into(&self.model, mean.as_slice(), &obs, entries)
            .map_err(|source| VisionError::Core { context: "rough schedule: the record's innovation", source })?;
        if entries.is_empty() {
            return Ok(Err(SearchReason::Unobserved));
        }
        let quantile = chi2_quantile(entries.len(), self.config.observe.rough.innovation_probability);
        match (mahalanobis2(entries, cov, noise), quantile) {
            (Some(d2), Some(q)) if d2 <= q => Ok(Ok(obs)),
            // A test that cannot be made (S not positive definite) searches.
            (d2, q) => {
                Ok(Err(SearchReason::Innovation(d2.unwrap_or(f64::INFINITY), q.unwrap_or(f64::NAN), entries.len())))
            }
        }
    }
}

/// The χ² quantile of `probability` with `dof` degrees of freedom; `None` where statrs
/// cannot give it (never for dof ≥ 1 and a probability in (0, 1), which the configuration
/// guarantees).
fn chi2_quantile(dof: usize, probability: f64) -> Option<f64> {
    let q = ChiSquared::new(dof as f64).ok()?.inverse_cdf(probability);
    q.is_finite().then_some(q)
}

impl std::fmt::Display for SearchReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            SearchReason::Overlap(iou) => write!(f, "the prediction's IoU {iou:.3} would count as lost or drifting"),
            SearchReason::Drifting => write!(f, "the last search found the prediction drifting"),
            SearchReason::Innovation(d2, q, m) => {
                write!(f, "the record's innovation χ² {d2:.1} beyond its quantile {q:.1} ({m} entries)")
            }
            SearchReason::Unobserved => write!(f, "nothing observed at the prediction"),
            SearchReason::Budget => write!(f, "the budget of frames since the last search is spent"),
        }
    }
}
