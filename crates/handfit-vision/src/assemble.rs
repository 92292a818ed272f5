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
//!   total-least-squares axis ([`fit_axis_between`]) of the silhouette between the cut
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

use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use handfit_core::observation::{LineObs, Observation, PointObs};
use handfit_core::stats::{mad, median, MAD_TO_STD};
use nalgebra::{Point2, Vector2};

use crate::error::{Result, VisionError};
use crate::features::section::{cross_section, edge_distance, Stop};
use crate::features::{band_half_width, fit_axis_between, Features, Protrusion, WristSource};
use crate::fit::{wrap_angle, LineFit, LineParams};
use crate::geometry::perp;
use crate::mask::Mask;
use crate::render::{Capsule, ConvexPolygon, HandShapes, RenderConfig};
use crate::rough::{FingerMatch, RoughResult};

/// Settings of [`observation_from_features`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssembleConfig {
    /// Shortest segment fitted, after trimming, px (default 6).
    pub min_segment_px: f64,
    /// Trimmed from each end of a segment, × its width (default 0.5).
    pub joint_margin: f64,
    /// Fewest chords per px of trimmed segment (default 0.5).
    pub min_chord_density: f64,
    /// A segment is fitted only where the best candidate's link is clear of its other
    /// fingers and its palm by this much, px (default 1.5): where they overlap in the image
    /// the chords cross both.
    pub occlusion_clearance_px: f64,
    /// Largest angle between a fitted segment axis and the candidate's, rad (default 25°).
    pub max_axis_deviation: f64,
    /// A fitted segment is kept only if the chords across it are this range × its width…
    pub limb_width_range: [f64; 2],
    /// …at this fraction of the px along it at least (default 0.7; range default [0.6, 1.5]).
    pub limb_support: f64,
    /// Factor on the fits' standard deviations (default 1.5: chord midpoints of one
    /// outline are not independent).
    pub sigma_factor: f64,
    /// Floor of a point's std, px (default 0.5).
    pub position_floor_px: f64,
    /// Floor of a line angle's std, rad (default 0.005).
    pub angle_floor: f64,
    /// Floor of a line offset's std, px (default 0.5).
    pub offset_floor_px: f64,
    /// Relative std of the half width taken off a fingertip (default 0.15: real caps are
    /// not exact half discs).
    pub cap_uncertainty: f64,
    /// Std of a wrist found at the forearm narrowing, px (default 1.5).
    pub wrist_std_px: f64,
    /// Fraction of the candidate's narrowing-to-wrist correction applied (default 0). The
    /// correction comes from the tracker's own belief (the prediction's palm slant): applied
    /// in full, an error in that belief moves the wrist observation with it, which then
    /// confirms the belief — measured in the end-to-end test, a slant error fed back this
    /// way let the wrist drift by 8 px. By default the silhouette's narrowing is reported as
    /// it is and the correction only widens its std.
    pub wrist_correction: f64,
    /// Std added per px of the candidate's correction (default 1: the narrowing reported
    /// uncorrected lies about the whole correction off `t`, always toward the forearm; at
    /// 0.5 that offset was 2σ on every frame of the upright test sequences, measured
    /// +2.5 px along the hand axis, and pulled the fixed-scale lengths 3–5 px long).
    pub wrist_correction_uncertainty: f64,
    /// Largest narrowing-to-wrist correction, × the wrist's width; a larger one leaves the
    /// wrist out (default 0.2).
    pub wrist_correction_cap: f64,
    /// Std of a wrist placed at the border cut, px; `None` leaves it out (default 6).
    pub border_cut_wrist_std_px: Option<f64>,
    /// Std of the no-forearm fallback wrist, px; `None` leaves it out (default).
    pub fallback_wrist_std_px: Option<f64>,
    /// A palm line is kept within this angle of the candidate's edge, rad (default 20°)…
    pub palm_line_gate: f64,
    /// …and fitted to the contour points within this distance of the candidate's
    /// outline, px (default 6).
    pub palm_line_gate_px: f64,
    /// A palm line is kept only if one of the features' palm edges (found without the
    /// model) lies within this angle of it, rad (default 10°)…
    pub palm_line_agreement: f64,
    /// …with both its ends within this distance of it, px (default 5).
    pub palm_line_agreement_px: f64,
    /// Relative std of the outline-to-mid-plane correction of the palm lines (default 0.3).
    pub palm_correction_uncertainty: f64,
    /// Segment axes of a finger the correspondence matched to no protrusion (curled, seen
    /// end-on, merged with a neighbour) are fitted along the best candidate's links when
    /// its IoU with the silhouette is at least this (default 0.85); `None`: never. Each
    /// axis still has to pass the limb, deviation and occlusion checks; such a finger
    /// gives no fingertip (no protrusion shows where it ends).
    pub unmatched_finger_min_iou: Option<f64>,
    /// Report each fitted line's α–ρ covariance (`LineObs::cov_alpha_rho`), so the tracker
    /// uses the offset at the segment rather than at the image origin (default false).
    /// Measured once on the end-to-end sequences, seeds 1–20 (today `cargo run --release
    /// --example vision_sweep`): with it, the scale-free worst |error| had median 3.66 px
    /// instead of 4.59 and at most 14 px instead of 543, but seed 7 and the bundled fixture
    /// ended at 3.62 and 4.47 px instead of 1.59 and 2.15. Those sweeps move by 1–1.5 px in median with rounding-level
    /// changes elsewhere, so this is weak evidence either way; off until a larger sweep
    /// settles it.
    pub line_covariance: bool,
}

impl Default for AssembleConfig {
    fn default() -> Self {
        Self {
            min_segment_px: 6.0,
            joint_margin: 0.5,
            min_chord_density: 0.5,
            occlusion_clearance_px: 1.5,
            max_axis_deviation: 25f64.to_radians(),
            limb_width_range: [0.6, 1.5],
            limb_support: 0.7,
            sigma_factor: 1.5,
            position_floor_px: 0.5,
            angle_floor: 0.005,
            offset_floor_px: 0.5,
            cap_uncertainty: 0.15,
            wrist_std_px: 1.5,
            wrist_correction: 0.0,
            wrist_correction_uncertainty: 1.0,
            wrist_correction_cap: 0.2,
            border_cut_wrist_std_px: Some(6.0),
            fallback_wrist_std_px: None,
            palm_line_gate: 20f64.to_radians(),
            palm_line_gate_px: 6.0,
            palm_line_agreement: 10f64.to_radians(),
            palm_line_agreement_px: 5.0,
            palm_correction_uncertainty: 0.3,
            unmatched_finger_min_iou: Some(0.85),
            line_covariance: false,
        }
    }
}

impl AssembleConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let non_negative = [
            ("min_segment_px", self.min_segment_px),
            ("joint_margin", self.joint_margin),
            ("min_chord_density", self.min_chord_density),
            ("occlusion_clearance_px", self.occlusion_clearance_px),
            ("max_axis_deviation", self.max_axis_deviation),
            ("limb_support", self.limb_support),
            ("cap_uncertainty", self.cap_uncertainty),
            ("wrist_correction", self.wrist_correction),
            ("wrist_correction_uncertainty", self.wrist_correction_uncertainty),
            ("wrist_correction_cap", self.wrist_correction_cap),
            ("palm_line_gate", self.palm_line_gate),
            ("palm_line_gate_px", self.palm_line_gate_px),
            ("palm_correction_uncertainty", self.palm_correction_uncertainty),
            ("palm_line_agreement", self.palm_line_agreement),
            ("palm_line_agreement_px", self.palm_line_agreement_px),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(VisionError::InvalidConfig {
                    field,
                    value: handfit_core::error::format_number(v),
                    reason: "must be finite and >= 0",
                });
            }
        }
        if let Some(iou) = self.unmatched_finger_min_iou {
            if !(0.0..=1.0).contains(&iou) {
                return Err(VisionError::InvalidConfig {
                    field: "unmatched_finger_min_iou",
                    value: handfit_core::error::format_number(iou),
                    reason: "an IoU must be in [0, 1]",
                });
            }
        }
        let [lo, hi] = self.limb_width_range;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo < hi) {
            return Err(VisionError::InvalidConfig {
                field: "limb_width_range",
                value: format!(
                    "[{}, {}]",
                    handfit_core::error::format_number(lo),
                    handfit_core::error::format_number(hi)
                ),
                reason: "need 0 <= low < high, finite",
            });
        }
        let positive = [
            ("sigma_factor", Some(self.sigma_factor)),
            ("position_floor_px", Some(self.position_floor_px)),
            ("angle_floor", Some(self.angle_floor)),
            ("offset_floor_px", Some(self.offset_floor_px)),
            ("wrist_std_px", Some(self.wrist_std_px)),
            ("border_cut_wrist_std_px", self.border_cut_wrist_std_px),
            ("fallback_wrist_std_px", self.fallback_wrist_std_px),
        ];
        for (field, v) in positive {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(VisionError::InvalidConfig {
                        field,
                        value: handfit_core::error::format_number(v),
                        reason: "must be finite and > 0",
                    });
                }
            }
        }
        Ok(())
    }
}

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
    let shapes =
        HandShapes::from_geometry(model, best.clone(), &RenderConfig { forearm: None, width_scale: rough.width_scale });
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

/// The protrusion's own tip stands in for a fingertip whose distal axis could not be
/// fitted only if its axis is within 10° of the candidate's distal segment…
const FALLBACK_TIP_COS: f64 = 0.984_807_753_012_208;
/// …and the point lies within half a width plus this of the candidate's `p_f3`, px.
const FALLBACK_TIP_GATE_PX: f64 = 2.0;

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

struct FingerObservation {
    axes: [Option<LineObs>; 4],
    tip: Option<PointObs>,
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

/// What else the best candidate draws near a finger: the other fingers' links and the palm.
struct Surroundings<'a> {
    others: Vec<Capsule>,
    palm: &'a ConvexPolygon,
}

impl Surroundings<'_> {
    /// Whether a point of a link of radius `r` at `q` is clear of everything else by `gap` px.
    fn clear(&self, q: Point2<f64>, r: f64, gap: f64) -> bool {
        self.palm.distance(q) > r + gap && self.others.iter().all(|c| c.segment_distance(q) > r + c.radius + gap)
    }
}

/// The longest stretch of `from → from + dir · len` (sampled every px) whose points are
/// clear of the rest of the hand, as (start, end) distances along it.
fn clear_run(
    around: &Surroundings<'_>,
    from: Point2<f64>,
    dir: Vector2<f64>,
    len: f64,
    r: f64,
    gap: f64,
) -> Option<(f64, f64)> {
    let samples = (0..=len.floor() as usize).map(|k| k as f64).chain(std::iter::once(len));
    let mut best: Option<(f64, f64)> = None;
    let mut start: Option<f64> = None;
    for s in samples {
        if around.clear(from + dir * s, r, gap) {
            let a = *start.get_or_insert(s);
            if best.is_none_or(|(x, y)| s - a > y - x) {
                best = Some((a, s));
            }
        } else {
            start = None;
        }
    }
    best.filter(|(a, b)| b > a)
}

fn finger_observation(
    mask: &Mask,
    p: Option<&Protrusion>,
    m: &FingerMatch,
    around: &Surroundings<'_>,
    cfg: &AssembleConfig,
) -> FingerObservation {
    let mut out = FingerObservation { axes: [None; 4], tip: None };
    // The links' widths as the best candidate draws them (the model's widths, scaled to
    // the protrusions); a merged protrusion's own width would widen the bands.
    let width = |j: usize| m.widths[j - 1];
    let mut distal_fit: Option<(LineFit, Point2<f64>, Point2<f64>)> = None;
    for j in 1..=3 {
        let (a, b) = (m.joints[j - 1], m.joints[j]);
        let Some(dir) = (b - a).try_normalize(1e-9) else { continue };
        let w = width(j);
        let margin = cfg.joint_margin * w;
        let from = a + dir * margin;
        // The distal segment runs into the cap: nothing bends there, so only the start is trimmed.
        let to = if j == 3 { b } else { b - dir * margin };
        let len = (to - from).dot(&dir);
        if len < cfg.min_segment_px.max(2.0) {
            continue;
        }
        // Only the part clear of the other fingers and the palm: where they overlap in the
        // image, the chords cross both and their midpoints lie between.
        let Some((s0, s1)) = clear_run(around, from, dir, len, 0.5 * w, cfg.occlusion_clearance_px) else { continue };
        if s1 - s0 < cfg.min_segment_px.max(2.0) {
            continue;
        }
        let (from, to, reaches_end, len) = (from + dir * s0, from + dir * s1, s1 >= len - 1.0, s1 - s0);
        let Some(fit) = fit_axis_between(mask, from, to, band_half_width(w)) else { continue };
        let fit = fit.oriented(dir);
        if (fit.n as f64) < (cfg.min_chord_density * len).max(3.0)
            || wrap_angle(fit.alpha - dir.y.atan2(dir.x)).abs() > cfg.max_axis_deviation
            || !is_limb(mask, &fit, from, to, w, cfg)
        {
            continue;
        }
        out.axes[j] = Some(line_obs(&fit, cfg, 0.0));
        if j == 3 && reaches_end {
            distal_fit = Some((fit, from, to));
        }
    }
    let Some(p) = p.filter(|_| m.tip_visible) else { return out };
    out.tip = match distal_fit {
        Some((fit, from, to)) => tip_from_axis(mask, &fit, from, to, width(3), cfg),
        None => {
            // The protrusion's own tip and axis, if they agree with the candidate's finger.
            let r = 0.5 * p.width;
            let q = p.tip - p.direction() * r;
            let distal = (m.joints[3] - m.joints[2]).try_normalize(1e-9);
            let aligned = distal.is_some_and(|d| d.dot(&p.direction()) >= FALLBACK_TIP_COS);
            (aligned && (q - m.joints[3]).norm() <= r + FALLBACK_TIP_GATE_PX).then(|| PointObs {
                u: q.x,
                v: q.y,
                std: Some((2.0 * cfg.position_floor_px).hypot(2.0 * cfg.cap_uncertainty * r)),
            })
        }
    };
    out
}

/// Whether the silhouette along the fitted axis really is a link of width `w`: at every px
/// between the projections of `from` and `to`, the chord across the axis (searched up to
/// 1.5 w + 2 px each way) must exist, lie within [`AssembleConfig::limb_width_range`] × w
/// and have its midpoint within a third of `w` of the axis — at [`AssembleConfig::limb_support`]
/// of the stations at least. A band that caught a neighbour's edge, a palm corner or a
/// finger the candidate put in the wrong place fails.
fn is_limb(mask: &Mask, fit: &LineFit, from: Point2<f64>, to: Point2<f64>, w: f64, cfg: &AssembleConfig) -> bool {
    let d = fit.direction();
    let n = perp(d);
    let (a, b) = (fit.project(from), fit.project(to));
    let len = (b - a).norm();
    let stations = len.floor() as usize;
    if stations == 0 {
        return false;
    }
    let [lo, hi] = cfg.limb_width_range;
    let good = (0..stations)
        .filter(|&k| {
            let q = a + d * (k as f64 + 0.5);
            cross_section(mask, q, n, 1.5 * w + 2.0, 0.0).is_some_and(|c| {
                !c.clipped && c.width >= lo * w && c.width <= hi * w && (c.centre - q).norm() <= w / 3.0
            })
        })
        .count();
    good as f64 >= cfg.limb_support * stations as f64
}

/// `p_f3` from the distal axis: rays parallel to the axis through the cap (module docs).
fn tip_from_axis(
    mask: &Mask,
    fit: &LineFit,
    from: Point2<f64>,
    to: Point2<f64>,
    model_width: f64,
    cfg: &AssembleConfig,
) -> Option<PointObs> {
    let d = fit.direction();
    let n = perp(d);
    let (a, b) = (fit.project(from), fit.project(to));
    // The width of this segment as seen: trimmed mean of chords across the axis, short of the cap.
    let len = (b - a).norm();
    let mut widths: Vec<f64> = (0..len.floor() as usize)
        .filter_map(|k| {
            let s = k as f64 + 0.5;
            (s <= len - 0.5 * model_width).then(|| a + d * s)
        })
        .filter_map(|q| cross_section(mask, q, n, model_width + 3.0, 0.0))
        .filter(|c| !c.clipped && !c.at_frame)
        .map(|c| c.width)
        .collect();
    let w = if widths.len() >= 3 { trimmed_mean(&mut widths) } else { model_width };
    let r = 0.5 * w;
    let mid = Point2::from((a.coords + b.coords) * 0.5);
    let mut centres: Vec<f64> = Vec::with_capacity(5);
    for o in [0.0, 0.35, -0.35, 0.7, -0.7] {
        let start = mid + n * (o * r);
        if !mask.contains(start) {
            continue;
        }
        let Some(t) = ray_end(mask, start, d, 4.0 * (len + w) + 8.0, (0.5 * w).max(1.5)) else { continue };
        centres.push(t - r * (1.0 - o * o).sqrt());
    }
    if centres.len() < 3 {
        return None;
    }
    let spread = mad(&centres).unwrap_or(0.0);
    let c = median(&centres).unwrap_or(0.0);
    let q = mid + d * c;
    let std =
        cfg.position_floor_px.hypot(MAD_TO_STD * spread / (centres.len() as f64).sqrt()).hypot(cfg.cap_uncertainty * r);
    Some(PointObs { u: q.x, v: q.y, std: Some(std) })
}

/// Where the silhouette ends along the ray from `start` (inside) in the unit direction
/// `dir`: the exit from the last foreground run, gaps of background shorter than
/// `max_gap` (px; a neck or a pinhole in a thin finger) bridged. `None` if the ray reaches
/// the image frame or `max_t` still inside, or `start` is background.
fn ray_end(mask: &Mask, start: Point2<f64>, dir: Vector2<f64>, max_t: f64, max_gap: f64) -> Option<f64> {
    if !mask.contains(start) {
        return None;
    }
    let mut t = 0.0;
    loop {
        let (d, stop) = edge_distance(mask, start + dir * t, dir, max_t - t);
        if stop != Stop::Edge {
            return None;
        }
        let exit = t + d;
        let resume = (1..).map(|k| exit + 0.25 * f64::from(k)).take_while(|&s| s <= exit + max_gap);
        match resume.into_iter().find(|&s| mask.contains(start + dir * s)) {
            Some(s) if s < max_t => t = s,
            _ => return Some(exit),
        }
    }
}

/// Mean of the middle half (sorts `v`).
fn trimmed_mean(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let q = v.len() / 4;
    let mid = &v[q..v.len() - q];
    mid.iter().sum::<f64>() / mid.len() as f64
}

/// The candidate's palm side e: its mid-plane line and the outward offset of its outline.
struct CandidateEdge {
    /// Outward unit normal.
    outward: Vector2<f64>,
    /// Outline minus mid-plane along `outward`, px (≥ 0).
    offset: f64,
    /// The outline line.
    outline: LineParams,
    /// The outline edge's wrist end…
    from: Point2<f64>,
    /// …and knuckle end.
    to: Point2<f64>,
}

fn candidate_edges(g: &HandGeometry) -> [CandidateEdge; 2] {
    let c = g.palm_corners;
    let centre = c.iter().sum::<Vector2<f64>>() / 8.0;
    let edge = |e: usize| {
        let [a, b] = g.palm_edges[e];
        let u = (b - a).try_normalize(1e-9).unwrap_or(Vector2::new(1.0, 0.0));
        let mut outward = perp(u);
        let mid_point = (a + b) * 0.5;
        if outward.dot(&(mid_point - centre)) < 0.0 {
            outward = -outward;
        }
        // Box edges at z = ∓w/2: (iy = 0, 1) × (ix = 0 → 1), corner index 4 ix + 2 iy + iz.
        let iz = e;
        let offsets = [0usize, 2].map(|iy| outward.dot(&((c[iy + iz] + c[4 + iy + iz]) * 0.5 - mid_point)));
        let (k, offset) = if offsets[0] >= offsets[1] { (0, offsets[0]) } else { (2, offsets[1]) };
        let outline = LineParams::through(Point2::from(c[k + iz]), u);
        CandidateEdge {
            outward,
            offset: offset.max(0.0),
            outline,
            from: Point2::from(c[k + iz]),
            to: Point2::from(c[4 + k + iz]),
        }
    };
    [edge(0), edge(1)]
}

/// Fewest contour points of a palm edge, and the least fraction of the edge's length
/// they must cover.
const PALM_EDGE_MIN_POINTS: usize = 8;
const PALM_EDGE_MIN_COVER: f64 = 0.3;

/// The palm lines: for each side e of the best candidate, the contour points within
/// [`AssembleConfig::palm_line_gate_px`] of its outline edge, between 10 % and 90 % of the
/// edge's length, off the image frame and clear of every candidate finger by
/// [`AssembleConfig::occlusion_clearance_px`] (a finger lying along the palm's side is
/// not the palm); a total-least-squares line through them, refitted twice without the
/// points beyond 2.5 robust standard deviations (at least 1 px). Contour pixels' centres
/// lie inside the outline by half a pixel's extent across it, (|u_x| + |u_y|)/2; the line
/// is moved out by that, then in onto the mid-plane by the candidate's outline offset.
fn palm_lines(features: &Features, g: &HandGeometry, links: &[Capsule], cfg: &AssembleConfig) -> [Option<LineObs>; 2] {
    let cands = candidate_edges(g);
    let contour = &features.contour;
    let (w, h) = (features.width as i32, features.height as i32);
    let mut out = [None, None];
    for (e, c) in cands.iter().enumerate() {
        let Some(u) = (c.to - c.from).try_normalize(1e-9) else { continue };
        let len = (c.to - c.from).norm();
        let pts: Vec<Point2<f64>> = contour
            .pixels()
            .iter()
            .filter(|px| px.i > 0 && px.j > 0 && px.i < w - 1 && px.j < h - 1)
            .map(|px| px.centre())
            .filter(|&p| {
                let t = (p - c.from).dot(&u);
                (0.1 * len..=0.9 * len).contains(&t)
                    && c.outline.signed_distance(p).abs() <= cfg.palm_line_gate_px
                    && links.iter().all(|l| l.segment_distance(p) > l.radius + cfg.occlusion_clearance_px)
            })
            .collect();
        if pts.len() < PALM_EDGE_MIN_POINTS {
            continue;
        }
        let Some(fit) = robust_line(&pts, u) else { continue };
        if wrap_angle(fit.alpha - c.outline.alpha).abs() > cfg.palm_line_gate
            || fit.spread * 12f64.sqrt() < PALM_EDGE_MIN_COVER * len
        {
            continue;
        }
        // The brief's check, independent of the candidate: a palm edge of the features
        // (fitted without the model) must lie along the same line.
        let agrees = features.palm_edges.iter().any(|fe| {
            let l = fit.params();
            wrap_angle(fe.line.alpha - fit.alpha).abs() <= cfg.palm_line_agreement
                && l.signed_distance(fe.from).abs().max(l.signed_distance(fe.to).abs()) <= cfg.palm_line_agreement_px
        });
        if !agrees {
            continue;
        }
        let n_alpha = Vector2::new(fit.alpha.sin(), -fit.alpha.cos());
        let pixel = 0.5 * (u.x.abs() + u.y.abs());
        let mut line = line_obs(&fit, cfg, cfg.palm_correction_uncertainty * c.offset);
        line.rho += (pixel - c.offset) * n_alpha.dot(&c.outward);
        out[e] = Some(line);
    }
    out
}

/// Total-least-squares line through `pts` directed along `dir`, refitted twice without the
/// points farther than 2.5 robust standard deviations (1.4826 · median |residual|, at
/// least 1 px).
fn robust_line(pts: &[Point2<f64>], dir: Vector2<f64>) -> Option<LineFit> {
    let mut line = crate::fit::fit_line(pts, crate::features::QUANTISATION_SIGMA_PX)?.oriented(dir);
    let mut kept = pts.len();
    for _ in 0..2 {
        let residuals: Vec<f64> = pts.iter().map(|&p| line.params().signed_distance(p).abs()).collect();
        let limit = (2.5 * MAD_TO_STD * median(&residuals).unwrap_or(0.0)).max(1.0);
        let next: Vec<Point2<f64>> = pts.iter().zip(&residuals).filter(|(_, &r)| r <= limit).map(|(&p, _)| p).collect();
        if next.len() < PALM_EDGE_MIN_POINTS || next.len() == kept {
            break;
        }
        kept = next.len();
        line = crate::fit::fit_line(&next, crate::features::QUANTISATION_SIGMA_PX)?.oriented(dir);
    }
    Some(line)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::fit_line;
    use nalgebra::Point2;

    #[test]
    fn line_covariance_keeps_the_offset_at_the_segment() {
        // A segment far from the image origin: α's error moves ρ by the lever arm, so the
        // reported ρ std is large, while the decorrelated offset ρ − kα (what the tracker
        // uses when the covariance is kept) is known to the chords' own scatter.
        let pts: Vec<Point2<f64>> =
            (0..40).map(|i| Point2::new(200.0 + i as f64 * 0.5, 150.0 + 0.2 * ((i * 7) % 5) as f64 - 0.4)).collect();
        let fit = fit_line(&pts, 0.0).unwrap();
        let off = line_obs(&fit, &AssembleConfig::default(), 0.0);
        assert!(off.cov_alpha_rho.is_none());
        let cfg = AssembleConfig { line_covariance: true, ..AssembleConfig::default() };
        let on = line_obs(&fit, &cfg, 0.0);
        let (sa, sr, c) = (on.std_alpha.unwrap(), on.std_rho.unwrap(), on.cov_alpha_rho.unwrap());
        assert_eq!((sa, sr), (off.std_alpha.unwrap(), off.std_rho.unwrap()));
        let mut obs = handfit_core::observation::Observation::empty();
        obs.palm_lines[0] = Some(on);
        obs.validate(2).unwrap();
        let decorrelated = (sr * sr - c * c / (sa * sa)).sqrt();
        assert!(decorrelated < 0.5 * sr, "decorrelated {decorrelated} vs σ_ρ {sr}");
        assert!(decorrelated >= cfg.offset_floor_px * (1.0 - 1e-9), "{decorrelated}");
    }
}
