//! Which protrusion is which finger, from a candidate pose's projected fingertips.

use handfit_core::model::HandModel;
use nalgebra::Point2;

use super::RoughConfig;
use crate::features::Features;
use crate::render::{ConvexPolygon, HandShapes};

/// One finger of the model as the rough stage sees it in the image.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FingerMatch {
    /// Index into [`Features::protrusions`] of the protrusion that is this finger;
    /// `None`: not visible as a protrusion (folded over the palm, hidden, merged with a
    /// neighbour, outside the image).
    pub protrusion: Option<usize>,
    /// Where the finger is cut into segments: the best candidate's projected joint points
    /// `p_f0` (knuckle) … `p_f3` (fingertip joint), px. Segment j runs from `joints[j − 1]`
    /// to `joints[j]`.
    pub joints: [Point2<f64>; 4],
    /// The candidate's silhouette tip: `p_f3` plus half the rendered distal width along
    /// the distal segment, px.
    pub tip: Point2<f64>,
    /// Rendered widths of the three links, px.
    pub widths: [f64; 3],
    /// Distance from [`FingerMatch::tip`] to the matched protrusion's tip, px.
    pub tip_distance: Option<f64>,
    /// Whether the candidate's silhouette tip lies outside its own palm (a fingertip over
    /// the palm does not show in a silhouette).
    pub clear_of_palm: bool,
    /// Whether the matched protrusion's tip is this finger's tip (not a bent joint).
    pub tip_visible: bool,
}

/// The model ↔ image correspondence of the best candidate.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Correspondence {
    /// One entry per model finger, in model order.
    pub fingers: Vec<FingerMatch>,
}

impl Correspondence {
    /// The protrusion index of each finger (`None` = not visible).
    pub fn protrusions(&self) -> Vec<Option<usize>> {
        self.fingers.iter().map(|f| f.protrusion).collect()
    }
}

/// The fingers of `shapes` (a candidate of `model`), before matching.
pub(crate) fn finger_views(model: &HandModel, shapes: &HandShapes) -> Vec<FingerMatch> {
    let g = &shapes.geometry;
    (0..model.finger_count())
        .map(|f| {
            let p = g.joints[f].map(Point2::from);
            let widths = shapes.links[f].map(|c| 2.0 * c.radius);
            // The distal direction; a segment seen end-on takes the previous one's.
            let dir = [(3, 2), (3, 1), (3, 0)].iter().find_map(|&(a, b)| (p[a] - p[b]).try_normalize(1e-6));
            let tip = dir.map_or(p[3], |d| p[3] + d * (0.5 * widths[2]));
            FingerMatch {
                protrusion: None,
                joints: p,
                tip,
                widths,
                tip_distance: None,
                clear_of_palm: !shapes.palm.contains(tip),
                tip_visible: false,
            }
        })
        .collect()
}

/// Distance of `p` from the rendered links of finger view `v`, less their radii (px;
/// negative inside).
fn link_distance(v: &FingerMatch, p: Point2<f64>) -> f64 {
    (1..=3)
        .map(|k| {
            let c = crate::render::Capsule { a: v.joints[k - 1], b: v.joints[k], radius: 0.5 * v.widths[k - 1] };
            c.segment_distance(p) - c.radius
        })
        .fold(f64::INFINITY, f64::min)
}

/// Assigns protrusions to fingers. A protrusion can be finger f when its tip (the contour
/// point it was found from) lies on f's
/// rendered links — within `link_gate · distal width + link_gate_px` of them (a curled
/// finger shows a bent joint as its tip) — and nearer to them than to the rendered palm
/// (a corner of the palm is not a finger). Each finger takes one protrusion and each
/// protrusion goes to one finger at most; the assignment with the least total cost wins,
/// a pair costing its link distance (≥ 0) plus a twentieth of the distance between the
/// protrusion's tip and the finger's (so that of two protrusions on one finger the one at
/// its tip wins), an unassigned finger the gate. Exhaustive search — fingers and
/// protrusions are few. Sets [`FingerMatch::tip_visible`] where the protrusion's tip is the
/// finger's own tip: within `tip_gate · distal width + tip_gate_px` of it, clear of the
/// palm. Returns the number of fingers matched.
pub(crate) fn correspond(
    views: &mut [FingerMatch],
    palm: &ConvexPolygon,
    features: &Features,
    cfg: &RoughConfig,
) -> usize {
    // The contour point each protrusion was found from: always on the outline, where the
    // axis-based tip of a bent finger may not be.
    let tips: Vec<Point2<f64>> = features.protrusions.iter().map(|p| features.contour.point(p.tip_index)).collect();
    let gates: Vec<f64> = views.iter().map(|v| cfg.link_gate * v.widths[2] + cfg.link_gate_px).collect();
    let palm_distance: Vec<f64> = tips.iter().map(|&t| palm.distance(t)).collect();
    let dist: Vec<Vec<Option<f64>>> = views
        .iter()
        .zip(&gates)
        .map(|(v, &gate)| {
            tips.iter()
                .zip(&palm_distance)
                .map(|(&t, &dp)| {
                    let d = link_distance(v, t);
                    (d <= gate && d < dp).then(|| d.max(0.0) + 0.05 * (t - v.tip).norm())
                })
                .collect()
        })
        .collect();
    let mut best = (f64::INFINITY, vec![None; views.len()]);
    let mut current = vec![None; views.len()];
    let mut used = vec![false; tips.len()];
    search(0, 0.0, &dist, &gates, &mut used, &mut current, &mut best);
    let mut matched = 0;
    for (v, k) in views.iter_mut().zip(best.1) {
        let gate = cfg.tip_gate * v.widths[2] + cfg.tip_gate_px;
        v.protrusion = k;
        v.tip_distance = k.map(|k| (tips[k] - v.tip).norm());
        v.tip_visible = v.clear_of_palm && v.tip_distance.is_some_and(|d| d <= gate);
        matched += usize::from(k.is_some());
    }
    matched
}

fn search(
    f: usize,
    cost: f64,
    dist: &[Vec<Option<f64>>],
    gates: &[f64],
    used: &mut [bool],
    current: &mut [Option<usize>],
    best: &mut (f64, Vec<Option<usize>>),
) {
    if cost >= best.0 {
        return;
    }
    if f == dist.len() {
        *best = (cost, current.to_vec());
        return;
    }
    for (k, d) in dist[f].iter().enumerate() {
        if let (Some(d), false) = (d, used[k]) {
            used[k] = true;
            current[f] = Some(k);
            search(f + 1, cost + d, dist, gates, used, current, best);
            used[k] = false;
        }
    }
    current[f] = None;
    search(f + 1, cost + gates[f], dist, gates, used, current, best);
}
