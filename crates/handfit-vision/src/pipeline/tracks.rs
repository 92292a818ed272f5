//! Several tracks of one sequence ([`TracksConfig`](super::TracksConfig)): the other tracks
//! start from the first frame's search's next-best guesses (or from drawn means of the first
//! frame's prior), every track takes every frame, and the frame reports the track whose
//! outline has fitted best so far.

use std::sync::Arc;

use handfit_core::gaussian::Gaussian;
use handfit_core::stats;
use handfit_core::tracker::{Estimate, HypothesisSummary, ScaleFreeLength};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rayon::prelude::*;

use crate::error::{Result, VisionError};
use crate::mask::Mask;
use crate::outline::{outline_fit, OutlineConfig, SilhouetteField, OUTLINE_FIT_REACH};
use handfit_core::geometry::HandGeometry;
use handfit_core::mirror::mirror_pairing;
use handfit_core::model::HandModel;

use super::{same_frame_inputs, FrameResult, Pipeline, TrackReport, TracksConfig};

/// Frames between two searches for a merged track ([`Pipeline::respawn_merged`]): a search
/// costs about a restart, so this bounds the searches' added cost at a tenth of a restart
/// per frame, and it lets a new track settle before it is judged merged again.
pub(super) const MERGE_SEARCH_FRAMES: usize = 10;

impl Pipeline {
    /// One frame of every track; the result of the best-fitting one.
    pub(super) fn step_tracks(&mut self, mask: &Mask) -> Result<FrameResult> {
        // The mask's features and outline field, derived once for every track with the
        // same settings (all tracks of one pipeline have them).
        let inputs = self.frame_inputs(mask)?;
        let mut results = vec![self.step_one_with(mask, inputs.clone())?];
        if self.others.is_empty() && self.fits.is_empty() {
            self.start_tracks()?;
            self.fits = vec![(0.0, 0); 1 + self.others.len()];
        }
        // The other tracks take the frame in parallel (rayon, the calling pool: the CLI's
        // `--jobs` pool or the global one): each steps its own pipeline on the shared mask,
        // so the results are those of stepping them one after another. A track that fails
        // is dropped (with its fit); the first is this pipeline's own, whose errors are the
        // frame's.
        let observe = &self.config.observe;
        let stepped: Vec<Result<FrameResult>> = self
            .others
            .par_iter_mut()
            .map(|o| {
                let own =
                    if same_frame_inputs(observe, &o.config.observe) { inputs.clone() } else { o.frame_inputs(mask)? };
                o.step_one_with(mask, own)
            })
            .collect();
        let mut k = 0;
        for r in stepped {
            match r {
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
        let fit = self.fit_settings();
        let gate = fit.max_distance_px;
        let (spacing, reach) = (fit.spacing_px, OUTLINE_FIT_REACH * gate);
        // The fits' field is the frame's outline field with another reach where the spacing
        // is the same: the same field as built anew, without the build.
        let field = Arc::new(match &inputs.field {
            Some(f) if f.spacing_px() == spacing => f.with_reach(reach),
            _ => SilhouetteField::from_mask(mask, spacing, reach),
        });
        for (k, r) in results.iter().enumerate() {
            if let Some(f) = self.fit_of(&field, r)? {
                self.fits[k].0 += f;
                self.fits[k].1 += 1;
            }
        }
        self.respawn_merged(mask, &field, &mut results)?;
        let best = self.best_track().min(results.len() - 1);
        let mixture = self.reported_mixture(results.iter().map(|r| &r.estimate), best)?;
        let mut result = results.swap_remove(best);
        result.track = best;
        if let Some(m) = mixture {
            result.estimate = m;
        }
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
        let mixture = self.reported_mixture(estimates.iter(), best)?;
        Ok(mixture.unwrap_or_else(|| estimates.swap_remove(best)))
    }

    /// Every track's current estimate, this pipeline's own first and the others in their
    /// order (the index a record's `track` names), for a track that has a tracker.
    pub fn track_estimates(&self) -> Vec<Estimate> {
        std::iter::once(self).chain(self.others.iter()).filter_map(|p| p.tracker().map(|t| t.estimate())).collect()
    }

    /// Restarts one track that has merged with another (every projected joint of one within
    /// the record's position noise of the other's, up to the mirror: the data cannot tell
    /// them apart, and they carry one hypothesis twice) from a search of this frame for a
    /// pose distinct from every track's ([`Pipeline::search_avoiding`]). Of the pair, the one
    /// with the larger mean fit restarts (never track 0, this pipeline's own); its fit starts
    /// again from this frame. At most one search per [`MERGE_SEARCH_FRAMES`] frames.
    fn respawn_merged(&mut self, mask: &Mask, field: &Arc<SilhouetteField>, results: &mut [FrameResult]) -> Result<()> {
        if self.frame < self.last_merge_search + MERGE_SEARCH_FRAMES || results.len() != 1 + self.others.len() {
            return Ok(());
        }
        let bound = self.config.tracker.obs_noise.position;
        let mut merged = None;
        'pairs: for a in 0..results.len() {
            for b in a + 1..results.len() {
                if projected_distance(&self.model, &results[a].estimate.mean, &results[b].estimate.mean)? < bound {
                    let worse = if a > 0 && mean_fit(&self.fits[a]) > mean_fit(&self.fits[b]) { a } else { b };
                    merged = Some(worse);
                    break 'pairs;
                }
            }
        }
        let Some(k) = merged else { return Ok(()) };
        self.last_merge_search = self.frame;
        let avoid: Vec<&DVector<f64>> = results.iter().map(|r| &r.estimate.mean).collect();
        let Some((_, Gaussian { mean, cov })) = self.search_avoiding(mask, &results[0].features, &avoid)? else {
            log::debug!("frame {}: track {k} merged; no distinct pose found", self.frame.saturating_sub(1));
            return Ok(());
        };
        log::debug!("frame {}: track {k} merged; restarted at a distinct pose", self.frame.saturating_sub(1));
        let mut track = self.single_track(mean, cov)?;
        // The new track's first frame is this one: its prior updated with this frame.
        let mut result = track.step_one(mask)?;
        track.frame = self.frame;
        result.frame = results[k].frame;
        result.reinitialised = true;
        self.fits[k] = self.fit_of(field, &result)?.map_or((0.0, 0), |f| (f, 1));
        self.others[k - 1] = track;
        results[k] = result;
        Ok(())
    }

    /// One frame's outline fit of a track's result ([`outline_fit`] at its estimate, with
    /// its own width scale), `None` where the outline has no sample.
    fn fit_of(&self, field: &Arc<SilhouetteField>, r: &FrameResult) -> Result<Option<f64>> {
        let gate = self.fit_settings().max_distance_px;
        outline_fit(&self.model, field, r.estimate.mean.as_slice(), r.rough.width_scale, gate)
    }

    /// A pipeline of one track with this one's settings, started from N(`mean`, `cov`), its
    /// rough stage on the schedule of the tracks 1.. ([`TracksConfig::rough_every`]).
    fn single_track(&self, mean: DVector<f64>, cov: DMatrix<f64>) -> Result<Pipeline> {
        let mut config = super::PipelineConfig { tracks: TracksConfig::default(), ..self.config.clone() };
        if let Some(every) = self.config.tracks.rough_every {
            config.observe.rough.every = every;
        }
        let mut track = Pipeline::with_prior(self.model.clone(), self.constraints.clone(), mean, cov, config)?;
        track.image_scale = self.image_scale;
        Ok(track)
    }

    /// The estimate a frame reports with [`TrackReport::Mixture`] or
    /// [`TrackReport::Median`]: the estimate of track `best` with the tracks' mixture or
    /// median as its shape answer, and the tracks as its hypotheses; `None` for
    /// [`TrackReport::BestFit`] (the best track's estimate as it is) or a single track.
    fn reported_mixture<'a>(
        &self,
        estimates: impl Iterator<Item = &'a Estimate>,
        best: usize,
    ) -> Result<Option<Estimate>> {
        if self.config.tracks.report == TrackReport::BestFit {
            return Ok(None);
        }
        let estimates: Vec<&Estimate> = estimates.collect();
        let Some(&reference) = estimates.get(best) else { return Ok(None) };
        if estimates.len() < 2 {
            return Ok(None);
        }
        let at = geometry_of(&self.model, &reference.mean)?;
        let aligned =
            estimates.iter().map(|e| aligned_to(&self.model, e, reference, &at)).collect::<Result<Vec<_>>>()?;
        let summary = match self.config.tracks.report {
            TrackReport::Median => median_moments,
            _ => mixture_moments,
        };
        Ok(Some(track_summary(reference, &aligned, summary)))
    }

    /// The track with the least mean fit so far (0 before any). A track restarted for a merge
    /// ([`Pipeline::respawn_merged`]) is a candidate once it has fitted
    /// [`MERGE_SEARCH_FRAMES`] frames: a mean over its first few frames is no match for the
    /// others' longer ones.
    pub(super) fn best_track(&self) -> usize {
        let settled = self.fits.first().map_or(0, |f| f.1.min(MERGE_SEARCH_FRAMES));
        (0..self.fits.len())
            .filter(|&k| k == 0 || self.fits[k].1 >= settled)
            .min_by(|&a, &b| mean_fit(&self.fits[a]).total_cmp(&mean_fit(&self.fits[b])))
            .unwrap_or(0)
    }

    /// The outline settings whose gate and spacing the outline fit scores with (the tracks'
    /// pick, their merges, the first frame's outline grids): the configured outline's, or
    /// without one the defaults, at the image scale either way
    /// ([`PipelineConfig::at_image_scale`](super::PipelineConfig::at_image_scale)).
    pub(super) fn fit_settings(&self) -> OutlineConfig {
        self.config.observe.outline.unwrap_or_else(|| OutlineConfig::default().at_image_scale(self.image_scale))
    }

    /// The bound beyond which two states are distinct hypotheses, px: the outline's gate
    /// ([`OutlineConfig::max_distance_px`]). Two states whose every projected joint lies
    /// within it of the other's see the same silhouette boundary points and are drawn to
    /// the same optimum.
    pub(super) fn distinct_px(&self) -> f64 {
        self.fit_settings().max_distance_px
    }

    /// Whether `state` is a distinct hypothesis from every state of `kept`
    /// ([`Pipeline::distinct_px`], [`projected_distance`]).
    pub(super) fn is_distinct(&self, state: &DVector<f64>, kept: &[&DVector<f64>]) -> Result<bool> {
        let bound = self.distinct_px();
        for k in kept {
            if projected_distance(&self.model, state, k)? <= bound {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// The indices of `states` distinct ([`Pipeline::is_distinct`]) from every state of
    /// `avoid` and every earlier one kept, in order.
    pub(super) fn distinct_states<'a>(
        &self,
        states: impl IntoIterator<Item = &'a DVector<f64>>,
        avoid: &[&'a DVector<f64>],
    ) -> Result<Vec<usize>> {
        let mut kept: Vec<&DVector<f64>> = avoid.to_vec();
        let mut out = Vec::new();
        for (k, s) in states.into_iter().enumerate() {
            if self.is_distinct(s, &kept)? {
                kept.push(s);
                out.push(k);
            }
        }
        Ok(out)
    }

    /// Makes the other tracks, after this track's first frame: each a pipeline of one
    /// track, started from the first frame's search's next-best belief (`candidates`), or,
    /// without one (a given prior, or fewer refined guesses than tracks), from the first
    /// frame's prior with its mean drawn from that prior.
    fn start_tracks(&mut self) -> Result<()> {
        let Some(Gaussian { mean, cov }) = self.start.clone() else { return Ok(()) };
        let TracksConfig { count, seed, .. } = self.config.tracks;
        let chol = cov.clone().cholesky().ok_or(VisionError::InvalidConfig {
            field: "tracks.count",
            value: count.to_string(),
            reason: "the first frame's prior is not positive definite, so no start can be drawn from it",
        })?;
        let l = chol.l();
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut candidates = std::mem::take(&mut self.candidates).into_iter();
        for _ in 1..count {
            let Gaussian { mean: m, cov: c } = match candidates.next() {
                Some(g) => g,
                None => {
                    let z = DVector::from_fn(mean.len(), |_, _| rng.sample::<f64, _>(StandardNormal));
                    Gaussian::new(&mean + &l * z, cov.clone())
                }
            };
            self.others.push(self.single_track(m, c)?);
        }
        Ok(())
    }
}

/// The largest image distance between the projected wrist and joints of `a` and `b`, px,
/// up to the mirror relabelling of the fingers where the model has one (a mirrored state
/// projects as the state itself, DESIGN §7).
pub(super) fn projected_distance(model: &HandModel, a: &DVector<f64>, b: &DVector<f64>) -> Result<f64> {
    let (ga, gb) = (geometry_of(model, a)?, geometry_of(model, b)?);
    let plain = geometry_distance(&ga, &gb, &|f| f);
    Ok(match mirror_pairing(model) {
        Some(pair) => plain.min(geometry_distance(&ga, &gb, &|f| pair[f])),
        None => plain,
    })
}

/// The mean outline fit of a track's `(sum, frames)`, infinite before any frame.
fn mean_fit(&(sum, n): &(f64, usize)) -> f64 {
    if n > 0 {
        sum / n as f64
    } else {
        f64::INFINITY
    }
}

/// One track's estimate put in the finger labelling and quaternion sign of `reference`: its
/// mean and covariance (of the most probable hypothesis), its scale and std, and its
/// scale-free lengths, relabelled where the mirrored state projects nearer the reference's
/// (the two-finger mirror, DESIGN §7) and with the quaternion (and its velocity) negated
/// where it points away from the reference's (`q` and `−q` are one rotation and scale).
struct AlignedTrack {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    scale: f64,
    scale_std: f64,
    scale_free: Vec<ScaleFreeLength>,
}

fn aligned_to(model: &HandModel, e: &Estimate, reference: &Estimate, at: &HandGeometry) -> Result<AlignedTrack> {
    let core = |source| VisionError::Core { context: "pipeline: tracks' mixture", source };
    let layout = model.layout();
    let d = layout.dim();
    // The signed permutation taking e's state to the reported labelling and sign.
    let mut map = DMatrix::<f64>::identity(d, d);
    let mut scale_free = e.scale_free.clone();
    if let Some(pair) = mirror_pairing(model) {
        // The mirrored state projects as the state with its fingers relabelled, so its
        // distance from the reference is the state's in the paired labelling.
        let g = geometry_of(model, &e.mean)?;
        if geometry_distance(&g, at, &|f| pair[f]) < geometry_distance(&g, at, &|f| f) {
            for i in 0..d {
                let mut unit = vec![0.0; d];
                unit[i] = 1.0;
                let column = handfit_core::mirror::mirror_state(model, &unit).map_err(core)?;
                map.set_column(i, &DVector::from_vec(column));
            }
            for (f, &g) in pair.iter().enumerate() {
                for k in 1..=3 {
                    let i = layout.r(f, k) - layout.shape().start;
                    scale_free[layout.r(g, k) - layout.shape().start] = ScaleFreeLength {
                        name: layout.name(layout.r(g, k)).unwrap_or_default(),
                        ..e.scale_free[i].clone()
                    };
                }
            }
        }
    }
    let mut mean = &map * &e.mean;
    let dot: f64 = layout.quaternion().map(|i| mean[i] * reference.mean[i]).sum();
    if dot < 0.0 {
        let mut flip = DMatrix::<f64>::identity(d, d);
        for block in [0, layout.pose_dim()] {
            for k in 0..4 {
                flip[(block + layout.q(k), block + layout.q(k))] = -1.0;
            }
        }
        map = &flip * map;
        mean = &map * &e.mean;
    }
    let cov = &map * &e.cov * map.transpose();
    Ok(AlignedTrack { mean, cov, scale: e.scale, scale_std: e.scale_std, scale_free })
}

/// How the tracks' (value, std) pairs of one entry are summarised: (value, std).
type Summary = fn(&[(f64, f64)]) -> (f64, f64);

/// The reported estimate of several tracks: `reference`'s, with the scale and each
/// scale-free length replaced by `summary` of the tracks' (value, std) pairs, and one
/// hypothesis per track (weight 1/n, id the track's index).
fn track_summary(reference: &Estimate, tracks: &[AlignedTrack], summary: Summary) -> Estimate {
    let n = tracks.len() as f64;
    let mut pairs: Vec<(f64, f64)> = tracks.iter().map(|t| (t.scale, t.scale_std)).collect();
    let (scale, scale_std) = summary(&pairs);
    let scale_free = reference
        .scale_free
        .iter()
        .enumerate()
        .map(|(k, s)| {
            pairs.clear();
            pairs.extend(tracks.iter().map(|t| (t.scale_free[k].value, t.scale_free[k].std)));
            let (value, std) = summary(&pairs);
            ScaleFreeLength { name: s.name.clone(), value, std }
        })
        .collect();
    let hypotheses = tracks
        .iter()
        .enumerate()
        .map(|(k, t)| HypothesisSummary { id: k as u64, weight: 1.0 / n, mean: t.mean.clone(), cov: t.cov.clone() })
        .collect();
    Estimate { scale, scale_std, scale_free, hypotheses, ..reference.clone() }
}

/// The equal-weight mixture moments of (value, std) pairs ([`TrackReport::Mixture`]):
/// `m = Σ mᵢ / n`, `σ² = Σ (σᵢ² + (mᵢ − m)²) / n`.
fn mixture_moments(v: &[(f64, f64)]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().map(|x| x.0).sum::<f64>() / n;
    let var = v.iter().map(|x| x.1 * x.1 + (x.0 - m).powi(2)).sum::<f64>() / n;
    (m, var.max(0.0).sqrt())
}

/// The robust counterpart of [`mixture_moments`] ([`TrackReport::Median`]): the median of
/// the values, and `σ² = med σᵢ² + (b_n · 1.4826 · MAD)²`, the tracks' median variance (the
/// mixture's within-track term) plus the spread between them measured by the median
/// absolute deviation from the median, corrected for n samples
/// ([`stats::mad_small_sample_factor`]). With fewer than half the tracks lost, none of the
/// three moves far however far those tracks end, where one lost track of n moves the
/// mixture's mean by 1/n of its error.
fn median_moments(v: &[(f64, f64)]) -> (f64, f64) {
    // One buffer for the three medians (values, their deviations, the variances).
    let mut buf: Vec<f64> = v.iter().map(|x| x.0).collect();
    let Some(m) = stats::median_in_place(&mut buf) else { return (f64::NAN, f64::NAN) };
    buf.iter_mut().zip(v).for_each(|(b, x)| *b = (x.0 - m).abs());
    let mad = stats::median_in_place(&mut buf).unwrap_or(f64::NAN);
    buf.iter_mut().zip(v).for_each(|(b, x)| *b = x.1 * x.1);
    let within = stats::median_in_place(&mut buf).unwrap_or(f64::NAN);
    let between = stats::mad_small_sample_factor(v.len()) * stats::MAD_TO_STD * mad;
    (m, (within + between * between).max(0.0).sqrt())
}

/// The largest image distance between the projected wrist and joints of `a` and `b` in
/// their own labellings, px.
#[cfg(test)]
pub(super) fn joint_distance(model: &HandModel, a: &DVector<f64>, b: &DVector<f64>) -> Result<f64> {
    Ok(geometry_distance(&geometry_of(model, a)?, &geometry_of(model, b)?, &|f| f))
}

/// The geometry (projected wrist and joints) of state `x`.
fn geometry_of(model: &HandModel, x: &DVector<f64>) -> Result<HandGeometry> {
    HandGeometry::from_state(model, x.as_slice())
        .map_err(|source| VisionError::Core { context: "pipeline: tracks' projections", source })
}

/// The largest distance between the wrist and joints of `a` and those of `b`, finger `f`
/// of `a` against finger `pair(f)` of `b`.
fn geometry_distance(a: &HandGeometry, b: &HandGeometry, pair: &dyn Fn(usize) -> usize) -> f64 {
    let mut d = (a.wrist - b.wrist).norm();
    for (f, js) in a.joints.iter().enumerate() {
        for (p, q) in js.iter().zip(&b.joints[pair(f)]) {
            d = d.max((p - q).norm());
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use handfit_core::constraints::ConstraintSet;
    use handfit_core::mirror::mirror_state;
    use handfit_core::prior::RoughPrior;
    use handfit_core::sim::paper_hand_shape;
    use handfit_core::tracker::{Tracker, TrackerConfig};

    /// [`aligned_to`] at the reference's own geometry.
    fn aligned(model: &HandModel, e: &Estimate, reference: &Estimate) -> AlignedTrack {
        let at = geometry_of(model, &reference.mean).expect("geometry");
        aligned_to(model, e, reference, &at).expect("aligned")
    }

    /// The estimate of a tracker started at mean `x` with the rough prior's covariance at
    /// `x`, mirrored where `mirror` is set (`M P Mᵀ`, the mirror map `M` being linear).
    fn estimate_at(model: &HandModel, x: &[f64], mirror: bool) -> Estimate {
        let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
        let Gaussian { cov, .. } = RoughPrior::default().build(model, &cons, x, &[50.0; 9]).expect("prior");
        let d = x.len();
        let (mean, cov) = if mirror {
            let map = DMatrix::from_fn(d, d, |i, j| {
                let mut unit = vec![0.0; d];
                unit[j] = 1.0;
                mirror_state(model, &unit).expect("mirror")[i]
            });
            (&map * DVector::from_column_slice(x), &map * cov * map.transpose())
        } else {
            (DVector::from_column_slice(x), cov)
        };
        Tracker::new(model.clone(), cons, mean, cov, TrackerConfig::default()).expect("tracker").estimate()
    }

    /// A two-finger state with unequal fingers, tilted so that the mirror is not the identity.
    fn state(model: &HandModel) -> Vec<f64> {
        let layout = model.layout();
        let shape = paper_hand_shape(35.0).expect("shape");
        let mut x = vec![0.0; layout.dim()];
        x[layout.tx()] = 160.0;
        x[layout.ty()] = 150.0;
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.4, -0.3, 0.2).into_inner() * 0.8;
        for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
            x[layout.q(k)] = v;
        }
        for (i, v) in layout.shape().zip(&shape) {
            x[i] = *v;
        }
        x[layout.r(0, 1)] += 6.0;
        x[layout.theta(0, 1)] = 0.5;
        x[layout.theta(1, 0)] = 0.1;
        x
    }

    #[test]
    fn a_mirrored_or_negated_track_aligns_to_the_reference() {
        let model = HandModel::two_finger();
        let x = state(&model);
        let reference = estimate_at(&model, &x, false);
        let mirrored = estimate_at(&model, &x, true);
        let mut negated_x = x.clone();
        for k in 0..4 {
            negated_x[model.layout().q(k)] *= -1.0;
        }
        let negated = estimate_at(&model, &negated_x, false);
        for (what, e) in [("mirrored", &mirrored), ("negated", &negated), ("itself", &reference)] {
            let a = aligned(&model, e, &reference);
            assert!((&a.mean - &reference.mean).amax() < 1e-9, "{what}: mean");
            assert!((&a.cov - &reference.cov).amax() < 1e-9, "{what}: cov");
            for (s, r) in a.scale_free.iter().zip(&reference.scale_free) {
                assert_eq!(s.name, r.name);
                assert!((s.value - r.value).abs() < 1e-9 && (s.std - r.std).abs() < 1e-9, "{what}: {}", s.name);
            }
        }
        // The mirror is not the identity here: unaligned, the lengths differ.
        let differ =
            mirrored.scale_free.iter().zip(&reference.scale_free).any(|(s, r)| (s.value - r.value).abs() > 0.1);
        assert!(differ, "the test state is mirror-symmetric");
    }

    #[test]
    fn the_mixture_of_equal_tracks_is_the_track_and_spread_widens_it() {
        let model = HandModel::two_finger();
        let x = state(&model);
        let reference = estimate_at(&model, &x, false);
        let one = aligned(&model, &reference, &reference);
        let twice = track_summary(&reference, &[aligned(&model, &reference, &reference), one], mixture_moments);
        for (s, r) in twice.scale_free.iter().zip(&reference.scale_free) {
            assert!((s.value - r.value).abs() < 1e-12 && (s.std - r.std).abs() < 1e-12, "{}", s.name);
        }
        assert!((twice.scale - reference.scale).abs() < 1e-12 && (twice.scale_std - reference.scale_std).abs() < 1e-12);
        // Two tracks whose r_0_1 differ by 2d: the mixture's mean is midway and its variance
        // is the tracks' mean variance plus d².
        let mut longer = x.clone();
        longer[model.layout().r(0, 1)] += 4.0;
        let other = estimate_at(&model, &longer, false);
        let name = "r_0_1";
        let (a, b) = (reference.scale_free_of(name).expect("a"), other.scale_free_of(name).expect("b"));
        let pair = [aligned(&model, &reference, &reference), aligned(&model, &other, &reference)];
        let mix = track_summary(&reference, &pair, mixture_moments);
        let m = mix.scale_free_of(name).expect("mixture");
        let d = 0.5 * (b.value - a.value);
        assert!(d > 0.1, "the lengths differ by {d}");
        assert!((m.value - 0.5 * (a.value + b.value)).abs() < 1e-9);
        let var = 0.5 * (a.std * a.std + b.std * b.std) + d * d;
        assert!((m.std - var.sqrt()).abs() < 1e-9, "{} against {}", m.std, var.sqrt());
        assert_eq!(mix.hypotheses.len(), 2);
        assert!(mix.is_mixture());
        assert_eq!(mix.mean, reference.mean, "the pose is the reference's");
    }

    #[test]
    fn the_median_of_tracks_ignores_a_lost_minority_and_widens_with_their_spread() {
        // Five tracks of r_0_1 = base + offsets, one of them far off: the median is the
        // middle track's, however far the lost one ends; its band is the median variance
        // plus the small-sample MAD's spread; the mixture is pulled by a fifth of the outlier.
        let model = HandModel::two_finger();
        let x = state(&model);
        let name = "r_0_1";
        let reference = estimate_at(&model, &x, false);
        let k = model.layout().r(0, 1) - model.layout().shape().start;
        // The tracks' s·r of r_0_1 at the offsets (px), each with its own std.
        let tracks_at = |far: f64| -> Vec<AlignedTrack> {
            [0.0, 1.0, -1.0, 2.0, far]
                .iter()
                .enumerate()
                .map(|(i, d)| {
                    let mut t = aligned(&model, &reference, &reference);
                    t.scale_free[k].value += d;
                    t.scale_free[k].std *= 1.0 + 0.1 * i as f64;
                    t
                })
                .collect()
        };
        let (near, far) = (tracks_at(3.0), tracks_at(60.0));
        let values: Vec<(f64, f64)> = near
            .iter()
            .map(|t| {
                let s = &t.scale_free[k];
                assert_eq!(s.name, name);
                (s.value, s.std)
            })
            .collect();
        let (m_near, m_far) =
            (track_summary(&reference, &near, median_moments), track_summary(&reference, &far, median_moments));
        let (a, b) = (m_near.scale_free_of(name).expect("a"), m_far.scale_free_of(name).expect("b"));
        let mut sorted: Vec<f64> = values.iter().map(|v| v.0).collect();
        sorted.sort_by(f64::total_cmp);
        assert!((a.value - sorted[2]).abs() < 1e-12, "the median track's value");
        assert!((a.value - b.value).abs() < 1e-12 && (a.std - b.std).abs() < 1e-12, "a far outlier moves nothing");
        let mad = stats::mad(&sorted).expect("mad");
        assert!(mad > 0.1, "the tracks spread by {mad}");
        let within = stats::median(&values.iter().map(|v| v.1 * v.1).collect::<Vec<_>>()).expect("variances");
        let between = stats::mad_small_sample_factor(5) * stats::MAD_TO_STD * mad;
        assert!((a.std - (within + between * between).sqrt()).abs() < 1e-9, "{} against the formula", a.std);
        let mixed = track_summary(&reference, &far, mixture_moments);
        let pulled = mixed.scale_free_of(name).expect("mixture").value - a.value;
        assert!(pulled > 5.0, "the mixture moves toward the lost track by {pulled}");
        assert_eq!(m_far.hypotheses.len(), 5);
        assert_eq!(m_far.mean, reference.mean, "the pose is the reference's");
    }
}
