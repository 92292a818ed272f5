//! The rough pose stage (paper §2, DESIGN §8): from the tracker's prediction and the
//! image features, candidate poses are rendered and matched against the silhouette; the
//! best fixes the correspondence — which protrusion is which finger, and where each
//! finger is cut into segments.
//!
//! Method ([`rough_pose`]):
//! 1. **Search space**: the prediction N(μ, P) restricted to the pose entries (and, by
//!    default, the shape entries, so that the cut points follow the silhouette even while
//!    the shape is still rough), in its principal axes v_k with standard deviations σ_k.
//!    Directions the prediction holds fixed (σ_k ≈ 0, e.g. the scale in fixed-scale
//!    tracking) are not searched.
//! 2. **Cost** of a candidate x: the symmetric difference (pixels) between its rendered
//!    silhouette and the input, over the region the model explains (the forearm side of
//!    the wrist line is left out), plus [`RoughConfig::prior_weight`] × its squared
//!    Mahalanobis distance from μ. The reported score is the IoU.
//! 3. **Candidates in order of prior probability**: μ itself; then μ ± `perturbation` σ_k
//!    v_k along the [`RoughConfig::principal_directions`] largest axes; then, for each
//!    finger whose rendered tip has no protrusion near it — likely folded or hidden — the
//!    finger folded further and straightened (all flexions ± [`RoughConfig::fold_step`])
//!    and turned sideways (abduction ± [`RoughConfig::abduction_step`]). Generation stops
//!    early once a candidate's IoU reaches [`RoughConfig::good_iou`].
//! 4. **Refinement** of the best candidates: a compass search along the principal axes,
//!    steps from [`RoughConfig::refine_start`] σ halved down to [`RoughConfig::refine_end`] σ,
//!    at most [`RoughConfig::max_evaluations`] renderings in all.
//!
//!    With [`RoughConfig::prediction_iou`] set, a prediction whose mean already matches
//!    with at least that IoU skips step 3, and step 4 starts at
//!    [`RoughConfig::gated_refine_start`] σ (or is skipped). [`prediction_match`] is the
//!    stage with no search at all (the mean is the match), what a pipeline's tracked frame
//!    passes on when its schedule ([`RoughConfig::every`]) does not ask for a search.
//! 5. **Correspondence** of the best: a protrusion whose tip lies on a finger's rendered
//!    links (within a gate, nearer to them than to the palm) can be that finger; one
//!    protrusion per finger, least total cost; the finger's cut points are the
//!    candidate's projected joints.

mod correspond;
mod score;
mod search;
#[cfg(test)]
mod tests;

pub use correspond::{Correspondence, FingerMatch};
pub use score::Match;

use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use nalgebra::{DMatrix, DVector};

use crate::error::{Result, VisionError};
use crate::features::{Features, WristSource};
use crate::mask::Mask;
use crate::render::{HandShapes, RenderConfig};
pub(crate) use score::Scorer;
use search::Basis;

/// When a [`Pipeline`](crate::pipeline::Pipeline)'s tracked frames run the rough stage's
/// search ([`RoughConfig::every`]). The first frame's search and every restart always run
/// it in full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoughEvery {
    /// Every frame searches (the default).
    #[default]
    Always,
    /// A tracked frame first matches the prediction's mean alone (one rendering; its
    /// correspondence and the record assembled from it) and searches only when the track's
    /// own evidence says the prediction is poor, or the budget is spent:
    /// - the prediction's overlap would count as lost or drifting: its IoU below
    ///   [`RecoveryConfig::min_iou`](crate::pipeline::RecoveryConfig::min_iou), or below
    ///   [`RecoveryConfig::min_prediction_ratio`](crate::pipeline::RecoveryConfig::min_prediction_ratio)
    ///   × the last search's best IoU (the recovery's own criteria, which need a search's
    ///   match to act on);
    /// - the prediction's outline lies farther from the silhouette's than the last search's
    ///   best did by more than the position noise the tracker assumes
    ///   ([`ObsNoise::position`](handfit_core::observation::ObsNoise::position)), the
    ///   distance being the mean one, the symmetric difference over the silhouette's contour
    ///   length: a prediction within the measurement noise of what a search found cuts the
    ///   fingers where the search would, up to that noise; one farther off gives up the
    ///   search's correction (on the default path the search moves the prediction's outline
    ///   by 1.3–2.7 px median, with the outline measurement by 0.3–0.8 px:
    ///   docs/findings/speed.md);
    /// - the last search found the prediction drifting (the recovery counts drifting frames
    ///   in a row, so each of them searches);
    /// - the record's innovation at the prediction, `νᵀ S⁻¹ ν` over all its scalar entries
    ///   (m of them, `S = H P Hᵀ + R`), lies beyond the χ²ₘ quantile of
    ///   [`RoughConfig::innovation_probability`]: the measurements disagree with the
    ///   prediction by more than its covariance and their claimed noise allow; or the
    ///   record is empty (nothing confirms the prediction);
    /// - [`RoughConfig::budget_frames`] frames have passed since the last search.
    ///
    /// A frame that does not search passes the prediction on as the stage's match
    /// ([`RoughResult::reduced`]): the correspondence, the recovery's checks and the
    /// outline's widths use the prediction's own pose.
    WhenNeeded,
}

/// How the rough stage calibrates the model's link widths to the silhouette's
/// ([`RoughConfig::width_calibration`]; with [`RoughConfig::adapt_widths`]). Each uses the
/// same measurement, the width ratio: the median over the fingers whose tip shows of the
/// matched protrusion's width over the mean of the finger's link widths rendered at the
/// prediction (`s · widths`, px). Neither opt-in variant brings every dilated probe of the
/// foreign set back while keeping the originals and the own renderer's set within their
/// spread; with `Silhouette` 12 of the 16 own five-finger runs end beyond 10 px
/// (docs/findings/appearance.md, "The links' widths against the model's").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WidthCalibration {
    /// The ratio held within [`WIDTH_RATIO_BOUNDS`] and applied as a factor on the model's
    /// widths, `s · widths · ratio`, at every candidate's own scale (the default).
    #[default]
    ModelRatio,
    /// The ratio as measured (no bounds beyond the protrusions' own: a protrusion is at
    /// least 1 px and at most `max_width` palm radii wide, `FeatureConfig::max_width`),
    /// applied as [`WidthCalibration::ModelRatio`] applies it. Measures what the bounds do.
    Unbounded,
    /// The silhouette's widths in px: the unbounded ratio applied at the prediction's scale
    /// and held there for the frame ([`RenderConfig::held_scale`]), so every candidate of
    /// the search, the correspondence and the outline draw link k of finger f
    /// `ratio · s_pred · widths[k−1]` px wide. `s_pred` cancels out of that width: it is
    /// the protrusions' median width shared among the links as the model's widths are, so
    /// no absolute model width enters and a thickness the model's widths do not share (a
    /// silhouette dilated by N px is 2N px wider on every link) stays a width: a candidate
    /// cannot widen its links by enlarging the hand. (The first frame's finger grid still
    /// renders each guess at its own scale with the ratio.)
    Silhouette,
}

/// The bounds of [`WidthCalibration::ModelRatio`]'s ratio: a finger of the hand is taken to
/// differ from the model's widths by less than a factor of two either way.
pub const WIDTH_RATIO_BOUNDS: (f64, f64) = (0.5, 2.0);

/// Settings of [`rough_pose`]. σ are the prediction's principal standard deviations.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoughConfig {
    /// Candidates kept in the result, best first (default 4).
    pub keep: usize,
    /// Principal axes perturbed when generating candidates (default 6).
    pub principal_directions: usize,
    /// Size of those perturbations, σ (default 1.5).
    pub perturbation: f64,
    /// Flexion change of the fold/straighten candidates, rad (default 30°).
    pub fold_step: f64,
    /// Abduction change of the sideways candidates, rad (default 12°).
    pub abduction_step: f64,
    /// Search the shape entries too (default true).
    pub search_shape: bool,
    /// Cost per unit of squared Mahalanobis distance, in pixels of symmetric difference
    /// (default 8): how strongly the prediction holds what the silhouette cannot tell
    /// (a flexion in depth, a length hidden behind the palm).
    pub prior_weight: f64,
    /// Candidate generation stops once a candidate matches with at least this IoU
    /// (default 0.985).
    pub good_iou: f64,
    /// Candidates refined by the compass search (default 1).
    pub refine_candidates: usize,
    /// First compass step, σ (default 2).
    pub refine_start: f64,
    /// Last compass step, σ (default 0.1).
    pub refine_end: f64,
    /// Most renderings per frame, generation and refinement together (default 1500).
    pub max_evaluations: usize,
    /// Correspondence gate: a protrusion whose tip lies within `link_gate` × the finger's
    /// rendered distal width + `link_gate_px` of a candidate finger's links (and nearer to
    /// them than to the palm) can be that finger (default 0.5).
    pub link_gate: f64,
    /// See [`RoughConfig::link_gate`], px (default 5).
    pub link_gate_px: f64,
    /// A matched protrusion's tip is the finger's tip (not a bent joint) within `tip_gate`
    /// × the rendered distal width + `tip_gate_px` of the candidate's tip (default 1.5).
    pub tip_gate: f64,
    /// See [`RoughConfig::tip_gate`], px (default 6).
    pub tip_gate_px: f64,
    /// Scale the model's link widths to the protrusions' measured widths (default true;
    /// real fingers are rarely as wide as a generic model's).
    pub adapt_widths: bool,
    /// How the widths are adapted ([`WidthCalibration`]; default
    /// [`WidthCalibration::ModelRatio`]). TOML: `width_calibration = "silhouette"`.
    pub width_calibration: WidthCalibration,
    /// The reduced stage: when the prediction's mean itself matches the silhouette with at
    /// least this IoU, no further candidates are generated and the refinement starts at
    /// [`RoughConfig::gated_refine_start`] σ, or is skipped (default `None`: the full stage
    /// on every call). The pipeline's first-frame search and its restarts always run the
    /// full stage; [`RoughConfig::every`] decides its tracked frames.
    pub prediction_iou: Option<f64>,
    /// First compass step of the reduced stage, σ (default `None`: no refinement, the
    /// prediction is the stage's match).
    pub gated_refine_start: Option<f64>,
    /// When a pipeline's tracked frames search ([`RoughEvery`]; default
    /// [`RoughEvery::Always`]). TOML: `every = "when_needed"`.
    pub every: RoughEvery,
    /// With [`RoughEvery::WhenNeeded`], a tracked frame searches at the latest this many
    /// frames after the last search (default 4, at least 1; 1 searches every frame). A
    /// budget: the search costs about three quarters of a two-finger frame
    /// (docs/findings/speed.md), so one search in 4 frames brings its share down to a
    /// fifth, and a drift the triggers missed is looked for within 4 frames.
    pub budget_frames: usize,
    /// With [`RoughEvery::WhenNeeded`], the probability of the χ² quantile the record's
    /// innovation is tested against (default 0.99: a prediction that is right is
    /// searched anyway on 1 % of the frames).
    pub innovation_probability: f64,
}

impl Default for RoughConfig {
    fn default() -> Self {
        Self {
            keep: 4,
            principal_directions: 6,
            perturbation: 1.5,
            fold_step: 30f64.to_radians(),
            abduction_step: 12f64.to_radians(),
            search_shape: true,
            prior_weight: 8.0,
            good_iou: 0.985,
            refine_candidates: 1,
            refine_start: 2.0,
            refine_end: 0.1,
            max_evaluations: 1500,
            link_gate: 0.5,
            link_gate_px: 5.0,
            tip_gate: 1.5,
            tip_gate_px: 6.0,
            adapt_widths: true,
            width_calibration: WidthCalibration::ModelRatio,
            prediction_iou: None,
            gated_refine_start: None,
            every: RoughEvery::Always,
            budget_frames: 4,
            innovation_probability: 0.99,
        }
    }
}

impl RoughConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, value: String, reason: &'static str| {
            Err(VisionError::InvalidConfig { field, value, reason })
        };
        if self.keep == 0 {
            return bad("keep", self.keep.to_string(), "must be at least 1");
        }
        for (field, v) in [
            ("perturbation", self.perturbation),
            ("fold_step", self.fold_step),
            ("abduction_step", self.abduction_step),
            ("prior_weight", self.prior_weight),
            ("link_gate", self.link_gate),
            ("link_gate_px", self.link_gate_px),
            ("tip_gate", self.tip_gate),
            ("tip_gate_px", self.tip_gate_px),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, handfit_core::error::format_number(v), "must be finite and >= 0");
            }
        }
        if !(self.refine_end > 0.0 && self.refine_end <= self.refine_start && self.refine_start.is_finite()) {
            return bad(
                "refine_start, refine_end",
                format!(
                    "{}, {}",
                    handfit_core::error::format_number(self.refine_start),
                    handfit_core::error::format_number(self.refine_end)
                ),
                "need 0 < end <= start, finite",
            );
        }
        if !(0.0..=1.0).contains(&self.good_iou) {
            return bad("good_iou", handfit_core::error::format_number(self.good_iou), "must be in [0, 1]");
        }
        if let Some(t) = self.prediction_iou {
            if !(0.0..=1.0).contains(&t) {
                return bad("prediction_iou", handfit_core::error::format_number(t), "must be in [0, 1]");
            }
        }
        if self.budget_frames == 0 {
            return bad("budget_frames", "0".into(), "must be at least 1");
        }
        let p = self.innovation_probability;
        if !(p > 0.0 && p < 1.0) {
            return bad("innovation_probability", handfit_core::error::format_number(p), "must be in (0, 1)");
        }
        if let Some(s) = self.gated_refine_start {
            if !(s.is_finite() && s > 0.0) {
                return bad("gated_refine_start", handfit_core::error::format_number(s), "must be finite and > 0");
            }
        }
        Ok(())
    }
}

/// One candidate pose with its match.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The full state (the prediction's velocities; shape searched or the prediction's).
    pub state: DVector<f64>,
    /// Intersection over union of its silhouette with the input, in [0, 1].
    pub score: f64,
    /// The minimised cost: symmetric difference (px) + prior weight × squared Mahalanobis distance.
    pub cost: f64,
    /// Squared Mahalanobis distance from the prediction (within the searched subspace).
    pub prior_distance2: f64,
    /// The pixel counts.
    pub matched: Match,
}

/// What [`rough_pose`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct RoughResult {
    /// The best candidates, best (least cost) first; never empty.
    pub candidates: Vec<Candidate>,
    /// The best candidate's correspondence.
    pub correspondence: Correspondence,
    /// Factor applied to the model's link widths for matching.
    pub width_scale: f64,
    /// The scale the link widths were drawn at, if held ([`RenderConfig::held_scale`];
    /// [`WidthCalibration::Silhouette`]): `None` at each state's own scale.
    pub held_scale: Option<f64>,
    /// Renderings made.
    pub evaluations: usize,
    /// The reduced stage ran ([`RoughConfig::prediction_iou`]): the prediction's mean
    /// matched well enough that no candidates were generated.
    pub reduced: bool,
    /// The IoU of the prediction's mean itself (the first candidate tried).
    pub prediction_score: f64,
}

impl RoughResult {
    /// The best candidate.
    pub fn best(&self) -> &Candidate {
        &self.candidates[0]
    }

    /// The rendering the stage matched with (no forearm; its widths, [`RoughResult::width_scale`]
    /// and [`RoughResult::held_scale`]).
    pub fn render(&self) -> RenderConfig {
        RenderConfig { forearm: None, width_scale: self.width_scale, held_scale: self.held_scale }
    }
}

/// Reusable buffers of the rough stage (the scorer's per-row spans and prefix sums).
#[derive(Debug, Clone, Default)]
pub struct RoughWorkspace {
    scorer: Option<Scorer>,
}

impl RoughWorkspace {
    /// IoU against the silhouette of the last [`rough_pose`] call of the model at state `x`,
    /// rendered with link widths × `width_scale` at `x`'s scale (see
    /// [`RoughResult::width_scale`]); `None` before any call or where `x` has no geometry.
    pub fn iou_of(&mut self, model: &HandModel, x: &[f64], width_scale: f64) -> Option<f64> {
        self.iou_with(model, x, &RenderConfig { width_scale, ..RenderConfig::default() })
    }

    /// [`RoughWorkspace::iou_of`] with any rendering (e.g. [`RoughResult::render`]).
    pub fn iou_with(&mut self, model: &HandModel, x: &[f64], render: &RenderConfig) -> Option<f64> {
        self.scorer.as_mut()?.evaluate(model, x, render).map(|m| m.iou())
    }
}

/// The rough stage for one image (see the module docs).
///
/// `mask` is the silhouette, `features` its features, `mean`/`cov` the tracker's
/// prediction (full state, e.g. [`Tracker::mean`]/[`Tracker::cov`] after predict and
/// truncate).
///
/// # Errors
/// [`VisionError::InvalidConfig`] for a bad `config`; [`VisionError::Core`] if `mean` or
/// `cov` does not fit the model or is not finite.
///
/// [`Tracker::mean`]: handfit_core::tracker::Tracker::mean
/// [`Tracker::cov`]: handfit_core::tracker::Tracker::cov
pub fn rough_pose(
    mask: &Mask,
    features: &Features,
    model: &HandModel,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    config: &RoughConfig,
    workspace: &mut RoughWorkspace,
) -> Result<RoughResult> {
    config.validate()?;
    let layout = model.layout();
    let d = layout.dim();
    if mean.len() != d || cov.nrows() != d || cov.ncols() != d {
        return Err(VisionError::Core {
            context: "rough pose: the prediction does not fit the model",
            source: handfit_core::CoreError::DimensionMismatch {
                what: format!("prediction mean ({}) / covariance ({}x{})", mean.len(), cov.nrows(), cov.ncols()),
                expected: d,
                got: if mean.len() != d { mean.len() } else { cov.nrows().max(cov.ncols()) },
            },
        });
    }
    if let Some((index, value)) = cov.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(VisionError::Core {
            context: "rough pose: the prediction covariance",
            source: handfit_core::CoreError::NonFinite { what: "covariance".into(), index, value: *value },
        });
    }
    let Prepared { scorer, views, render } = prepare(mask, features, model, mean, config, workspace)?;
    let basis = Basis::new(&layout, mean, cov, config.search_shape);
    let mut search = Search { model, basis: &basis, scorer, render, config, tried: Vec::new() };

    // Candidates in order of prior probability.
    let mut x = mean.clone();
    search.try_state(&x);
    // The reduced stage when the prediction already matches well.
    let prediction_score = search.tried.first().map_or(0.0, |c| c.score);
    let gated = config.prediction_iou.is_some_and(|t| !search.tried.is_empty() && prediction_score >= t);
    let n_dir = config.principal_directions.min(basis.len());
    'generate: {
        if gated {
            break 'generate;
        }
        for k in 0..n_dir {
            for sign in [1.0, -1.0] {
                if search.good() || search.exhausted() {
                    break 'generate;
                }
                x.copy_from(mean);
                basis.step(x.as_mut_slice(), k, sign * config.perturbation);
                search.try_state(&x);
            }
        }
        for (f, view) in views.iter().enumerate() {
            if view.protrusion.is_some() {
                continue;
            }
            let variations = [
                (1..=3, config.fold_step),
                (1..=3, -config.fold_step),
                (1..=3, 2.0 * config.fold_step),
                (0..=0, config.abduction_step),
                (0..=0, -config.abduction_step),
            ];
            for (joints, delta) in variations {
                if search.good() || search.exhausted() {
                    break 'generate;
                }
                x.copy_from(mean);
                for j in joints {
                    x[layout.theta(f, j)] += delta;
                }
                search.try_state(&x);
            }
        }
    }

    // Refinement of the best few.
    search.tried.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    let first_step = if gated { config.gated_refine_start } else { Some(config.refine_start) };
    if let Some(first_step) = first_step {
        let starts: Vec<Candidate> = search.tried.iter().take(config.refine_candidates).cloned().collect();
        for start in starts {
            search.refine(start, first_step);
        }
    }
    search.tried.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    search.tried.dedup_by(|a, b| a.state == b.state);
    let evaluations = search.scorer.evaluations();
    let mut candidates = std::mem::take(&mut search.tried);
    candidates.truncate(config.keep);
    finish(model, features, config, candidates, render, evaluations, gated, prediction_score)
}

/// The rough stage without its search: the prediction's mean is the only candidate and the
/// match (one rendering). The same result as [`rough_pose`] with
/// [`RoughConfig::prediction_iou`] `Some(0.0)` and [`RoughConfig::gated_refine_start`]
/// `None`, without building the search space; what a pipeline's tracked frame passes on
/// when it does not search ([`RoughEvery::WhenNeeded`]). The covariance is not needed:
/// the mean's prior distance is 0.
///
/// # Errors
/// [`VisionError::InvalidConfig`] for a bad `config`; [`VisionError::Core`] if `mean` does
/// not fit the model or has no geometry.
pub fn prediction_match(
    mask: &Mask,
    features: &Features,
    model: &HandModel,
    mean: &DVector<f64>,
    config: &RoughConfig,
    workspace: &mut RoughWorkspace,
) -> Result<RoughResult> {
    config.validate()?;
    let d = model.layout().dim();
    if mean.len() != d {
        return Err(VisionError::Core {
            context: "rough pose: the prediction does not fit the model",
            source: handfit_core::CoreError::DimensionMismatch {
                what: format!("prediction mean ({})", mean.len()),
                expected: d,
                got: mean.len(),
            },
        });
    }
    let Prepared { scorer, render, .. } = prepare(mask, features, model, mean, config, workspace)?;
    let geometry = HandGeometry::from_state(model, mean.as_slice())
        .map_err(|source| VisionError::Core { context: "rough pose: the prediction mean", source })?;
    let matched = scorer.evaluate_shapes(&HandShapes::from_geometry(model, geometry, &render));
    // The mean's own prior distance is 0, so its cost is its symmetric difference.
    let cost = f64::from(matched.xor);
    let candidate = Candidate { state: mean.clone(), score: matched.iou(), cost, prior_distance2: 0.0, matched };
    let score = candidate.score;
    finish(model, features, config, vec![candidate], render, scorer.evaluations(), true, score)
}

/// What both entry points set up: the scorer re-targeted at `mask`, the prediction's
/// correspondence at the model's widths and the rendering with the widths adapted to it.
struct Prepared<'w> {
    scorer: &'w mut Scorer,
    views: Vec<FingerMatch>,
    render: RenderConfig,
}

fn prepare<'w>(
    mask: &Mask,
    features: &Features,
    model: &HandModel,
    mean: &DVector<f64>,
    config: &RoughConfig,
    workspace: &'w mut RoughWorkspace,
) -> Result<Prepared<'w>> {
    let first = HandGeometry::from_state(model, mean.as_slice())
        .map_err(|source| VisionError::Core { context: "rough pose: the prediction mean", source })?;
    let cut = features
        .wrist
        .filter(|w| matches!(w.source, WristSource::ForearmNarrowing | WristSource::BorderCut))
        .map(|w| (w.point, w.direction));
    let scorer = match workspace.scorer.take() {
        Some(mut s) => {
            s.reset(mask, cut);
            workspace.scorer.insert(s)
        }
        None => workspace.scorer.insert(Scorer::new(mask, cut)),
    };
    let unit = RenderConfig::default();
    let shapes0 = HandShapes::from_geometry(model, first, &unit);
    let mut views = correspond::finger_views(model, &shapes0);
    correspond::correspond(&mut views, &shapes0.palm, features, config);
    let (width_scale, held_scale) = match (config.adapt_widths, config.width_calibration) {
        (false, _) => (1.0, None),
        (true, WidthCalibration::ModelRatio) => {
            (width_ratio(&views, features).map_or(1.0, |r| r.clamp(WIDTH_RATIO_BOUNDS.0, WIDTH_RATIO_BOUNDS.1)), None)
        }
        (true, WidthCalibration::Unbounded) => (width_ratio(&views, features).unwrap_or(1.0), None),
        // With nothing matched the model's widths at the prediction's scale, held as well.
        (true, WidthCalibration::Silhouette) => {
            (width_ratio(&views, features).unwrap_or(1.0), Some(shapes0.geometry.scale))
        }
    };
    Ok(Prepared { scorer, views, render: RenderConfig { forearm: None, width_scale, held_scale } })
}

/// The result from the kept candidates (best first, never empty): the best one's
/// correspondence at the adapted widths.
#[allow(clippy::too_many_arguments)] // the parts of one result, from two entry points
fn finish(
    model: &HandModel,
    features: &Features,
    config: &RoughConfig,
    candidates: Vec<Candidate>,
    render: RenderConfig,
    evaluations: usize,
    reduced: bool,
    prediction_score: f64,
) -> Result<RoughResult> {
    let best = &candidates[0];
    let best_geometry = HandGeometry::from_state(model, best.state.as_slice())
        .map_err(|source| VisionError::Core { context: "rough pose: the best candidate", source })?;
    let shapes = HandShapes::from_geometry(model, best_geometry, &render);
    let mut fingers = correspond::finger_views(model, &shapes);
    correspond::correspond(&mut fingers, &shapes.palm, features, config);
    log::debug!(
        "rough: {} evaluations, best IoU {:.4}, cost {:.1}, correspondence {:?}",
        evaluations,
        best.score,
        best.cost,
        fingers.iter().map(|f| f.protrusion).collect::<Vec<_>>()
    );
    Ok(RoughResult {
        candidates,
        correspondence: Correspondence { fingers },
        width_scale: render.width_scale,
        held_scale: render.held_scale,
        evaluations,
        reduced,
        prediction_score,
    })
}

/// Median ratio of the matched protrusions' widths to the mean rendered link widths of their
/// fingers (the correspondence at the prediction, fingers whose tip shows); `None` when
/// nothing matches.
fn width_ratio(views: &[FingerMatch], features: &Features) -> Option<f64> {
    let mut ratios: Vec<f64> = views
        .iter()
        .filter(|v| v.tip_visible)
        .filter_map(|v| {
            let p = features.protrusions.get(v.protrusion?)?;
            let mean = v.widths.iter().sum::<f64>() / 3.0;
            (mean > 0.0).then(|| p.width / mean)
        })
        .collect();
    if ratios.is_empty() {
        return None;
    }
    ratios.sort_by(f64::total_cmp);
    Some(ratios[ratios.len() / 2])
}

struct Search<'a> {
    model: &'a HandModel,
    basis: &'a Basis,
    scorer: &'a mut Scorer,
    render: RenderConfig,
    config: &'a RoughConfig,
    tried: Vec<Candidate>,
}

/// A candidate's match and cost, without its state.
#[derive(Debug, Clone, Copy)]
struct Scored {
    matched: Match,
    prior_distance2: f64,
    cost: f64,
}

impl Scored {
    fn candidate(self, state: DVector<f64>) -> Candidate {
        Candidate {
            state,
            score: self.matched.iou(),
            cost: self.cost,
            prior_distance2: self.prior_distance2,
            matched: self.matched,
        }
    }
}

impl Search<'_> {
    fn evaluate(&mut self, x: &DVector<f64>) -> Option<Scored> {
        let matched = self.scorer.evaluate(self.model, x.as_slice(), &self.render)?;
        let prior_distance2 = self.basis.distance2(x.as_slice());
        Some(Scored {
            matched,
            prior_distance2,
            cost: f64::from(matched.xor) + self.config.prior_weight * prior_distance2,
        })
    }

    fn try_state(&mut self, x: &DVector<f64>) {
        if let Some(c) = self.evaluate(x) {
            self.tried.push(c.candidate(x.clone()));
        }
    }

    /// Makes `x` the new best if it scores better.
    ///
    /// The prior term of the cost is never negative (a weight ≥ 0 times a sum of squares),
    /// and adding it cannot round the cost below the symmetric difference, so a candidate
    /// whose symmetric difference alone reaches the best cost is rejected before its prior
    /// distance is computed (the same decision; about a fifth of the refinement's rejected
    /// candidates on `fixtures/two_finger`).
    fn improve(&mut self, best: &mut Candidate, x: &DVector<f64>) -> bool {
        let Some(matched) = self.scorer.evaluate(self.model, x.as_slice(), &self.render) else {
            return false;
        };
        if f64::from(matched.xor) >= best.cost {
            return false;
        }
        let prior_distance2 = self.basis.distance2(x.as_slice());
        let cost = f64::from(matched.xor) + self.config.prior_weight * prior_distance2;
        if cost < best.cost {
            best.state.copy_from(x);
            best.score = matched.iou();
            best.cost = cost;
            best.prior_distance2 = prior_distance2;
            best.matched = matched;
            true
        } else {
            false
        }
    }

    fn good(&self) -> bool {
        self.tried.iter().any(|c| c.score >= self.config.good_iou)
    }

    fn exhausted(&self) -> bool {
        self.scorer.evaluations() >= self.config.max_evaluations
    }

    /// Compass search along the principal axes from `start`, steps from `first_step` σ
    /// halved down to [`RoughConfig::refine_end`], with a pattern move (the last sweep's
    /// total displacement, tried once more) after each improving sweep; pushes the result.
    fn refine(&mut self, start: Candidate, first_step: f64) {
        let mut best = start;
        let mut step = first_step;
        let mut x = best.state.clone();
        let mut before = best.state.clone();
        'levels: while step >= self.config.refine_end {
            for _sweep in 0..2 {
                before.copy_from(&best.state);
                let mut improved = false;
                for k in 0..self.basis.len() {
                    for sign in [1.0, -1.0] {
                        if self.exhausted() {
                            break 'levels;
                        }
                        x.copy_from(&best.state);
                        self.basis.step(x.as_mut_slice(), k, sign * step);
                        if self.improve(&mut best, &x) {
                            improved = true;
                            break;
                        }
                    }
                }
                if !improved {
                    break;
                }
                // Pattern move: x + (x − x_before).
                x.copy_from(&best.state);
                x.axpy(-1.0, &before, 2.0);
                self.improve(&mut best, &x);
            }
            step *= 0.5;
        }
        self.tried.push(best);
    }
}
