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
use crate::rough::{prediction_match, rough_pose, Match, RoughEvery, RoughResult};

/// The last search's best match, which a tracked frame's prediction is compared with
/// ([`RoughEvery::WhenNeeded`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SearchMatch {
    /// Its IoU.
    pub iou: f64,
    /// Its mean outline distance, px ([`outline_distance`]).
    pub distance: f64,
}

impl SearchMatch {
    /// The best candidate of `rough` on the frame of `features`.
    pub(super) fn of(rough: &RoughResult, features: &Features) -> Self {
        let best = rough.best();
        Self { iou: best.score, distance: outline_distance(&best.matched, features) }
    }
}

/// The mean distance between a rendering's outline and the silhouette's, px: the
/// symmetric difference's area over the length of the silhouette's outer contour. Where two
/// outlines differ by a small normal displacement `d(s)`, the area between them is
/// `∫ |d(s)| ds`, so this is the mean `|d|`; what the model cannot explain (specks, a
/// forearm left in) adds to it alike for every candidate of a frame. Infinite for a
/// silhouette without contour.
pub(super) fn outline_distance(matched: &Match, features: &Features) -> f64 {
    let contour = &features.contour;
    let n = contour.len();
    let length: f64 = (0..n).map(|k| (contour.point((k + 1) % n) - contour.point(k)).norm()).sum();
    if length > 0.0 {
        f64::from(matched.xor) / length
    } else {
        f64::INFINITY
    }
}

/// Why a tracked frame searched under [`RoughEvery::WhenNeeded`] (logged).
#[derive(Debug, Clone, Copy, PartialEq)]
enum SearchReason {
    /// The prediction's IoU would count as lost or drifting.
    Overlap(f64),
    /// The prediction's mean outline distance (px) exceeds the last search's (px) by more
    /// than the position noise (px).
    Outline(f64, f64, f64),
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
            self.full_match = Some(SearchMatch::of(&rough, features));
            self.since_search = 0;
        }
        Ok(Scheduled { rough, observation: None })
    }

    /// `Ok(record)` when the prediction `passed` on may stand for the search (the record
    /// assembled from it), else why the frame searches ([`RoughEvery::WhenNeeded`]'s
    /// triggers that need the match, cheapest first; the budget and the drift are tested
    /// before the match is made). `last` is the last search's best match.
    fn search_reason(
        &mut self,
        passed: &RoughResult,
        last: SearchMatch,
        mask: &Mask,
        features: &Features,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
    ) -> Result<std::result::Result<Observation, SearchReason>> {
        let recovery = &self.config.recovery;
        let iou = passed.prediction_score;
        if iou < recovery.min_iou.max(recovery.min_prediction_ratio * last.iou) {
            return Ok(Err(SearchReason::Overlap(iou)));
        }
        let noise = &self.config.tracker.obs_noise;
        let distance = outline_distance(&passed.best().matched, features);
        if !(distance <= last.distance + noise.position) {
            return Ok(Err(SearchReason::Outline(distance, last.distance, noise.position)));
        }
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
            SearchReason::Outline(d, last, std) => write!(
                f,
                "the prediction's outline lies {d:.2} px from the silhouette's, the last search's {last:.2} px (position std {std:.2} px)"
            ),
            SearchReason::Drifting => write!(f, "the last search found the prediction drifting"),
            SearchReason::Innovation(d2, q, m) => {
                write!(f, "the record's innovation χ² {d2:.1} beyond its quantile {q:.1} ({m} entries)")
            }
            SearchReason::Unobserved => write!(f, "nothing observed at the prediction"),
            SearchReason::Budget => write!(f, "the budget of frames since the last search is spent"),
        }
    }
}

#[cfg(test)]
mod tests {
    use handfit_core::model::HandModel;
    use handfit_core::sim::paper_hand_shape;

    use super::*;
    use crate::features::{features_from_mask, FeatureConfig};
    use crate::render::{render_silhouette, RenderConfig};
    use crate::rough::Scorer;

    /// A rendering shifted sideways by δ px lies about δ · 2/π px from the silhouette on
    /// average (the mean |cos| of the outline's normals, for a roughly round outline); the
    /// rendering of the silhouette's own state lies 0 px from it.
    #[test]
    fn the_outline_distance_is_the_mean_displacement_of_the_outline() {
        let model = HandModel::two_finger();
        let l = model.layout();
        let mut x = vec![0.0; l.dim()];
        x[l.tx()] = 150.0;
        x[l.ty()] = 200.0;
        x[l.q(0)] = 0.8f64.sqrt();
        x[l.q(3)] = -0.3;
        for (i, v) in l.shape().zip(paper_hand_shape(35.0).expect("shape")) {
            x[i] = v;
        }
        let mask = render_silhouette(&model, &x, 320, 240).expect("render");
        let features = features_from_mask(&mask, &FeatureConfig::default()).expect("features");
        let mut scorer = Scorer::new(&mask, None);
        let own = scorer.evaluate(&model, &x, &RenderConfig::default()).expect("fits");
        assert_eq!(outline_distance(&own, &features), 0.0);
        for delta in [1.0, 3.0] {
            let mut shifted = x.clone();
            shifted[l.tx()] += delta;
            let m = scorer.evaluate(&model, &shifted, &RenderConfig::default()).expect("fits");
            let d = outline_distance(&m, &features);
            let round = delta * 2.0 / std::f64::consts::PI;
            assert!((0.6 * round..1.4 * round).contains(&d), "shift {delta} px: {d} px");
        }
    }
}
