//! The palm's two long edges as lines, from the contour between the wrist and the knuckles.

use handfit_core::stats::{median_in_place, MAD_TO_STD};
use nalgebra::{Point2, Vector2};

use super::axis::QUANTISATION_SIGMA_PX;
use super::contour::Contour;
use super::palm::Palm;
use super::protrusion::Protrusion;
use super::wrist::Wrist;
use super::FeatureConfig;
use crate::fit::{fit_line, LineFit};
use crate::geometry::cross;

/// Side of the hand, as seen on screen looking from the wrist toward the palm centre.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// `direction × (p − wrist) < 0` ([`cross`](crate::geometry::cross)): on the
    /// viewer's left (for a hand pointing up, smaller u).
    Left,
    /// `direction × (p − wrist) > 0`: on the viewer's right (for a hand pointing up, larger u).
    Right,
}

/// One long edge of the palm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PalmEdge {
    /// Which side.
    pub side: Side,
    /// The edge line, directed wrist → knuckles, (α, ρ) as in DESIGN §4.
    pub line: LineFit,
    /// The fitted points' extent projected on the line: the wrist end…
    pub from: Point2<f64>,
    /// …and the knuckle end.
    pub to: Point2<f64>,
}

/// Both palm edges that could be fitted, left first.
///
/// Method: in the wrist frame (s along `wrist.direction`, t across), the knuckle line
/// lies at the largest s of a protrusion base ahead of the wrist (without protrusions:
/// the far side of the palm circle). Contour points with s between
/// [`FeatureConfig::palm_edge_start`] and [`FeatureConfig::palm_edge_end`] of it, not on
/// the image frame and not on any protrusion's arc or within
/// [`FeatureConfig::palm_edge_root_margin`] of one, are binned by s (1 px bins); each bin
/// keeps its outermost point on each side. A total-least-squares line through those
/// points, refitted (twice at most) without the points farther from it than 2.5 robust
/// standard deviations (1.4826 · median absolute residual, at least 1 px), is the edge; a side with fewer than [`FeatureConfig::palm_edge_min_points`] points is left out.
pub(crate) fn palm_edges_from_contour(
    contour: &Contour,
    excluded: &[bool],
    protrusions: &[Protrusion],
    wrist: &Wrist,
    palm: &Palm,
    cfg: &FeatureConfig,
) -> Vec<PalmEdge> {
    let n = contour.len();
    let d = wrist.direction;
    let along = |p: Point2<f64>| (p - wrist.point).dot(&d);
    let top = protrusions
        .iter()
        .map(|p| along(p.base))
        .filter(|&s| s > 0.0)
        .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.max(s))))
        .unwrap_or(along(palm.centre) + palm.radius);
    let (lo, hi) = (cfg.palm_edge_start * top, cfg.palm_edge_end * top);
    if hi - lo < 3.0 || (hi - lo).is_nan() {
        return Vec::new();
    }
    // Protrusion arcs, widened by the root margin: where a finger meets the palm the
    // contour bends (a fillet or a valley), not part of the straight edge.
    let margin = (cfg.palm_edge_root_margin * palm.radius).round() as usize;
    let mut owned = vec![false; n];
    for p in protrusions {
        let len = p.arc.len(n) + 2 * margin;
        for step in 0..len.min(n) {
            owned[(p.arc.start + n - margin % n + step) % n] = true;
        }
    }
    let bins = (hi - lo).ceil() as usize;
    // Per bin: (t, point) of the outermost point on each side.
    let mut left: Vec<Option<(f64, Point2<f64>)>> = vec![None; bins];
    let mut right: Vec<Option<(f64, Point2<f64>)>> = vec![None; bins];
    for k in (0..n).filter(|&k| !owned[k] && !excluded[k]) {
        let p = contour.point(k);
        let s = along(p);
        if !(lo..hi).contains(&s) {
            continue;
        }
        let b = ((s - lo) as usize).min(bins - 1);
        let t = cross(d, p - wrist.point);
        if t > 0.0 && right[b].is_none_or(|(best, _)| t > best) {
            right[b] = Some((t, p));
        } else if t < 0.0 && left[b].is_none_or(|(best, _)| -t > best) {
            left[b] = Some((-t, p));
        }
    }
    [(Side::Left, left), (Side::Right, right)]
        .into_iter()
        .filter_map(|(side, bins)| {
            let pts: Vec<Point2<f64>> = bins.into_iter().flatten().map(|(_, p)| p).collect();
            edge_from_points(side, &pts, d, cfg.palm_edge_min_points)
                .filter(|e| (e.to - e.from).norm() >= cfg.palm_edge_min_extent * palm.radius)
        })
        .collect()
}

fn edge_from_points(side: Side, pts: &[Point2<f64>], d: Vector2<f64>, min_points: usize) -> Option<PalmEdge> {
    let min_points = min_points.max(3);
    if pts.len() < min_points {
        return None;
    }
    // The trimming drops the thumb's web, finger roots and specks.
    let TrimmedLine { line, kept } = trimmed_line(pts, d, min_points)?;
    let (lo, hi) =
        kept.iter().map(|&p| line.along(p)).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| (a.min(t), b.max(t)));
    let dir = line.direction();
    Some(PalmEdge { side, line, from: line.centroid + dir * lo, to: line.centroid + dir * hi })
}

/// Points farther from a line than this many robust standard deviations (1.4826 · median
/// |residual|) are trimmed by [`trimmed_line`].
pub(crate) const TRIM_STDS: f64 = 2.5;
/// [`trimmed_line`]'s trimming distance is never tighter than this (px).
pub(crate) const TRIM_FLOOR_PX: f64 = 1.0;
/// Refits [`trimmed_line`] makes at most.
const TRIM_ROUNDS: usize = 2;

/// A line fitted through the points that [`trimmed_line`] kept.
pub(crate) struct TrimmedLine {
    /// The last line fitted.
    pub(crate) line: LineFit,
    /// The points it was fitted through.
    pub(crate) kept: Vec<Point2<f64>>,
}

/// Total-least-squares line through `pts` (residual std floored at
/// [`QUANTISATION_SIGMA_PX`]), directed along `dir`, refitted up to twice through the points
/// of `pts` within [`TRIM_STDS`] robust standard deviations of the current line (at least
/// [`TRIM_FLOOR_PX`]). The refits stop when fewer than `min_points` would be kept, when none
/// would be dropped, or when a refit fails (the previous line stays). The palm's edges
/// (features) and the palm lines (assembly) trim their contour points this way.
///
/// Returns `None` when the first fit fails ([`fit_line`]).
pub(crate) fn trimmed_line(pts: &[Point2<f64>], dir: Vector2<f64>, min_points: usize) -> Option<TrimmedLine> {
    let mut line = fit_line(pts, QUANTISATION_SIGMA_PX)?.oriented(dir);
    let mut kept: Vec<Point2<f64>> = pts.to_vec();
    // The residuals in the points' order, and a copy of them that their median reorders.
    let (mut residuals, mut scratch) = (Vec::with_capacity(pts.len()), Vec::with_capacity(pts.len()));
    for _ in 0..TRIM_ROUNDS {
        residuals.clear();
        residuals.extend(pts.iter().map(|&p| line.params().signed_distance(p).abs()));
        scratch.clear();
        scratch.extend_from_slice(&residuals);
        let limit = (TRIM_STDS * MAD_TO_STD * median_in_place(&mut scratch).unwrap_or(0.0)).max(TRIM_FLOOR_PX);
        let next: Vec<Point2<f64>> = pts.iter().zip(&residuals).filter(|(_, &r)| r <= limit).map(|(&p, _)| p).collect();
        if next.len() < min_points || next.len() == kept.len() {
            break;
        }
        match fit_line(&next, QUANTISATION_SIGMA_PX) {
            Some(l) => line = l.oriented(dir),
            None => break,
        }
        kept = next;
    }
    Some(TrimmedLine { line, kept })
}
