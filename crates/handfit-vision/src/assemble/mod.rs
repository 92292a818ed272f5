//! Observation assembly (DESIGN §4, §8): from the features and the rough stage's
//! correspondence to the observation record the tracker consumes.
//!
//! - **Wrist**: the forearm narrowing moved across onto the forearm's centre line and
//!   along by the best candidate's slant of the palm's wrist end (the silhouette narrows
//!   where the end face ends, not at its centre `t`), std [`AssembleConfig::wrist_std_px`]; a wrist
//!   placed at the border cut or by the no-forearm fallback is only used when its std is
//!   configured ([`AssembleConfig::border_cut_wrist_std_px`],
//!   [`AssembleConfig::fallback_wrist_std_px`]).
//! - **Segment axes** (j = 1..3) of every finger the correspondence found (and, when the
//!   best candidate matches the silhouette well, [`AssembleConfig::unmatched_finger_min_iou`],
//!   of the fingers it matched to no protrusion — curled or seen end-on): a
//!   total-least-squares axis ([`fit_axis_between`](crate::features::fit_axis_between)) of the silhouette between the cut
//!   points `joints[j − 1]` and `joints[j]`, each end trimmed by
//!   [`AssembleConfig::joint_margin`] finger widths (where the next link's capsule or a
//!   real finger's joint crease bends the outline), and only along its longest stretch
//!   clear of the candidate's other fingers and palm (occlusion). A segment shorter than
//!   [`AssembleConfig::min_segment_px`] after trimming, with too few chords, or whose fit
//!   turns more than [`AssembleConfig::max_axis_deviation`] away from the candidate's
//!   segment is left out.
//! - **Fingertip** `p_f3`: the silhouette's cap is found along the distal axis by rays
//!   parallel to it (offsets 0, ±0.35 r, ±0.7 r of the cap radius r); a circular cap of
//!   radius r = w/2 puts its centre, `p_f3`, `√(r² − o²)` behind each ray's exit. The
//!   median over rays is `p_f3` — the silhouette tip moved back along the axis by half
//!   the finger width (DESIGN §8); a ray may bridge a background gap shorter than half the
//!   width (a neck or a pinhole in a thin, noisy finger). Without a distal fit: the
//!   protrusion's tip moved back by half its width along its axis, if that axis agrees
//!   with the candidate's distal segment and the point with its `p_f3`.
//! - **Palm lines**: the silhouette's outline along each of the best candidate's projected
//!   palm edges (e = 0 / e = 1 by that comparison): the contour points near the
//!   candidate's outline edge, clear of its fingers, robustly fitted. The silhouette's
//!   edge is the outline of the box (its y = ±d/2 edge, whichever is outside), so the line
//!   is moved inward onto the mid-plane edge by the candidate's own outline-to-mid-plane
//!   offset.
//!
//! Standard deviations: fit σ × [`AssembleConfig::sigma_factor`] combined in quadrature
//! with a floor per kind, plus the uncertainty of each model-based correction.

mod config;
mod finger;
mod palm_lines;

pub use config::AssembleConfig;

use finger::{finger_observation, Surroundings};
use palm_lines::palm_lines;

use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use handfit_core::observation::{LineObs, Observation, PointObs};
use nalgebra::{Point2, Vector2};

use crate::error::{Result, VisionError};
use crate::features::{Features, WristSource};
use crate::fit::LineFit;
use crate::mask::Mask;
use crate::render::{Capsule, HandShapes};
use crate::rough::RoughResult;

/// The observation record of one frame (see the module docs).
///
/// `mask` is the silhouette the `features` were extracted from, `rough` the rough stage's
/// result for them. Every entry not found is `None`; nothing is guessed.
///
/// # Errors
/// [`VisionError::InvalidConfig`] for a bad `config`; [`VisionError::Core`] if the rough
/// result's best state does not fit `model`.
pub fn observation_from_features(
    mask: &Mask,
    features: &Features,
    model: &HandModel,
    rough: &RoughResult,
    config: &AssembleConfig,
) -> Result<Observation> {
    config.validate()?;
    let best = HandGeometry::from_state(model, rough.best().state.as_slice())
        .map_err(|source| VisionError::Core { context: "observation assembly: the best candidate", source })?;
    let fingers = model.finger_count();
    let mut obs =
        Observation { joints: vec![[None; 4]; fingers], axes: vec![[None; 4]; fingers], ..Observation::empty() };
    obs.wrist = features.wrist.and_then(|w| {
        let std = match w.source {
            WristSource::ForearmNarrowing => Some(config.wrist_std_px),
            WristSource::BorderCut => config.border_cut_wrist_std_px,
            WristSource::OppositeFingers => config.fallback_wrist_std_px,
        }?;
        if w.source != WristSource::ForearmNarrowing {
            return Some(PointObs { u: w.point.x, v: w.point.y, std: Some(std) });
        }
        let (shift, ext) = wrist_correction(&best);
        // A candidate far off could suggest a large slant; beyond the cap the narrowing is
        // not trusted at all.
        let cap = config.wrist_correction_cap * w.width.unwrap_or(0.0);
        if ext > cap {
            return None;
        }
        let p = refined_wrist(features).unwrap_or(w.point) + shift * config.wrist_correction;
        Some(PointObs { u: p.x, v: p.y, std: Some(std.hypot(config.wrist_correction_uncertainty * ext)) })
    });
    let shapes = HandShapes::from_geometry(model, best.clone(), &rough.render());
    for (f, m) in rough.correspondence.fingers.iter().enumerate().take(fingers) {
        let p = m.protrusion.and_then(|k| features.protrusions.get(k));
        if p.is_none() && config.unmatched_finger_min_iou.is_none_or(|iou| rough.best().score < iou) {
            continue;
        }
        let around = Surroundings {
            others: shapes.links.iter().enumerate().filter(|&(g, _)| g != f).flat_map(|(_, l)| *l).collect(),
            palm: &shapes.palm,
        };
        let finger = finger_observation(mask, p, m, &around, config);
        obs.axes[f] = finger.axes;
        obs.joints[f][3] = finger.tip;
    }
    let all_links: Vec<Capsule> = shapes.links.iter().flatten().copied().collect();
    obs.palm_lines = palm_lines(features, &best, &all_links, config);
    Ok(obs)
}

/// Sections of the forearm walk beyond the wrist used to straighten it (px past the wrist).
const FOREARM_AXIS_START_PX: f64 = 2.0;

/// The wrist moved across onto the forearm's centre line: the total-least-squares line
/// through the midpoints of the forearm walk's cross-sections from
/// [`FOREARM_AXIS_START_PX`] past the wrist to the image frame (at least five, none cut
/// by the frame or the search limit). The first chord past the palm often still grazes
/// the palm's end, which pulls its midpoint sideways; the forearm's own midpoints do not.
/// `None` when there are too few sections.
fn refined_wrist(features: &Features) -> Option<Point2<f64>> {
    let w = features.wrist?;
    let s0 = w.section?.s;
    let centres: Vec<Point2<f64>> = features
        .forearm
        .as_ref()?
        .profile
        .iter()
        .filter(|c| c.s >= s0 + FOREARM_AXIS_START_PX && !c.at_frame && !c.clipped)
        .map(|c| c.centre)
        .collect();
    if centres.len() < 5 {
        return None;
    }
    let axis = crate::fit::fit_line(&centres, crate::features::QUANTISATION_SIGMA_PX)?;
    Some(axis.project(w.point))
}

/// The silhouette narrows where the palm box's wrist end (the face x = 0) ends on the
/// forearm side, which is behind the wrist point `t` (the face's centre) whenever the face
/// is seen at a slant. The best candidate's face corners tell by how much: the shift (along
/// the projected hand x axis, toward the knuckles) that puts the narrowing back on `t`,
/// and its length, px.
fn wrist_correction(g: &HandGeometry) -> (Vector2<f64>, f64) {
    let x_img = (g.palm_edges[0][1] + g.palm_edges[1][1] - g.palm_edges[0][0] - g.palm_edges[1][0]) * 0.5;
    let Some(x) = x_img.try_normalize(1e-9) else { return (Vector2::zeros(), 0.0) };
    let ext = g.palm_corners[..4].iter().map(|c| (g.wrist - c).dot(&x)).fold(0.0, f64::max);
    (x * ext, ext)
}

/// The record's line from a fit: the fit's covariance of (α, ρ) scaled by `sigma_factor`²,
/// plus independent floors on each (so the 2×2 stays positive definite). The α–ρ
/// covariance is kept: ρ is measured from the image origin, so most of its variance is the
/// lever arm times α's, which the tracker must not count twice.
fn line_obs(fit: &LineFit, cfg: &AssembleConfig, extra_rho: f64) -> LineObs {
    let k = cfg.sigma_factor;
    LineObs {
        alpha: fit.alpha,
        rho: fit.rho,
        std_alpha: Some((k * fit.sigma_alpha).hypot(cfg.angle_floor)),
        std_rho: Some((k * fit.sigma_rho).hypot(cfg.offset_floor_px).hypot(extra_rho)),
        cov_alpha_rho: cfg.line_covariance.then_some(k * k * fit.cov_alpha_rho),
    }
}

#[cfg(test)]
mod tests;
