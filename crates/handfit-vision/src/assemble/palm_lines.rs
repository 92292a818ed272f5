//! The palm lines: the silhouette's outline along the best candidate's two palm edges,
//! robustly fitted and moved onto the mid-plane.

use handfit_core::geometry::HandGeometry;
use handfit_core::observation::LineObs;
use nalgebra::{Point2, Vector2};

use crate::features::palm_edges::{trimmed_line, TrimmedLine};
use crate::features::Features;
use crate::fit::{wrap_angle, LineParams};
use crate::geometry::perp;
use crate::render::Capsule;

use super::{line_obs, AssembleConfig};

/// The candidate's palm side e: its mid-plane line and the outward offset of its outline.
pub(super) struct CandidateEdge {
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

pub(super) fn candidate_edges(g: &HandGeometry) -> [CandidateEdge; 2] {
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
pub(super) const PALM_EDGE_MIN_POINTS: usize = 8;
pub(super) const PALM_EDGE_MIN_COVER: f64 = 0.3;

/// The palm lines: for each side e of the best candidate, the contour points within
/// [`AssembleConfig::palm_line_gate_px`] of its outline edge, between 10 % and 90 % of the
/// edge's length, off the image frame and clear of every candidate finger by
/// [`AssembleConfig::occlusion_clearance_px`] (a finger lying along the palm's side is
/// not the palm); a line through them with the far ones trimmed, as the features' palm
/// edges are ([`trimmed_line`]). Contour pixels' centres
/// lie inside the outline by half a pixel's extent across it, (|u_x| + |u_y|)/2; the line
/// is moved out by that, then in onto the mid-plane by the candidate's outline offset.
pub(super) fn palm_lines(
    features: &Features,
    g: &HandGeometry,
    links: &[Capsule],
    cfg: &AssembleConfig,
) -> [Option<LineObs>; 2] {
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
        let Some(TrimmedLine { line: fit, .. }) = trimmed_line(&pts, u, PALM_EDGE_MIN_POINTS) else { continue };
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
