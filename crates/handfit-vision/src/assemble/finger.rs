//! Each finger's record: segment axes between the correspondence's cut points, clear of
//! occlusion, and the fingertip from rays along the distal axis.

use handfit_core::observation::{LineObs, PointObs};
use handfit_core::stats::{mad, median, MAD_TO_STD};
use nalgebra::{Point2, Vector2};

use crate::features::section::{cross_section, edge_distance, Stop};
use crate::features::{band_half_width, fit_axis_between, Protrusion};
use crate::fit::{wrap_angle, LineFit};
use crate::geometry::perp;
use crate::mask::Mask;
use crate::render::{Capsule, ConvexPolygon};
use crate::rough::FingerMatch;

use super::{line_obs, AssembleConfig};

/// The protrusion's own tip stands in for a fingertip whose distal axis could not be
/// fitted only if its axis is within 10° of the candidate's distal segment…
pub(super) const FALLBACK_TIP_COS: f64 = 0.984_807_753_012_208;
/// …and the point lies within half a width plus this of the candidate's `p_f3`, px.
pub(super) const FALLBACK_TIP_GATE_PX: f64 = 2.0;

pub(super) struct FingerObservation {
    pub(super) axes: [Option<LineObs>; 4],
    pub(super) tip: Option<PointObs>,
}

/// What else the best candidate draws near a finger: the other fingers' links and the palm.
pub(super) struct Surroundings<'a> {
    pub(super) others: Vec<Capsule>,
    pub(super) palm: &'a ConvexPolygon,
}

impl Surroundings<'_> {
    /// Whether a point of a link of radius `r` at `q` is clear of everything else by `gap` px.
    fn clear(&self, q: Point2<f64>, r: f64, gap: f64) -> bool {
        self.palm.distance(q) > r + gap && self.others.iter().all(|c| c.segment_distance(q) > r + c.radius + gap)
    }
}

/// The longest stretch of `from → from + dir · len` (sampled every px) whose points are
/// clear of the rest of the hand, as (start, end) distances along it.
pub(super) fn clear_run(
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

pub(super) fn finger_observation(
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
pub(super) fn is_limb(
    mask: &Mask,
    fit: &LineFit,
    from: Point2<f64>,
    to: Point2<f64>,
    w: f64,
    cfg: &AssembleConfig,
) -> bool {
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
pub(super) fn tip_from_axis(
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
pub(super) fn ray_end(mask: &Mask, start: Point2<f64>, dir: Vector2<f64>, max_t: f64, max_gap: f64) -> Option<f64> {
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
pub(super) fn trimmed_mean(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let q = v.len() / 4;
    let mid = &v[q..v.len() - q];
    mid.iter().sum::<f64>() / mid.len() as f64
}
