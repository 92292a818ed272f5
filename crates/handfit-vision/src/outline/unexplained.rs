//! Silhouette no part of the model explains, matched to the fingertips
//! ([`OutlineConfig::unexplained_to_tips`](super::OutlineConfig::unexplained_to_tips)).

use handfit_core::layout::StateLayout;
use handfit_core::measurement::{LinearisedHand, LinearisedPoint, LocalGrad, ScalarEntry, MAX_ROW_NNZ};
use handfit_core::observation::EntryId;

use nalgebra::{Point2, Vector2};

use super::radii::Tapered;
use super::residuals::{row_of, OutlineResiduals};
use crate::render::ConvexPolygon;

/// The fingertips that silhouette left unexplained is matched to
/// ([`OutlineConfig::unexplained_to_tips`]), at one linearisation point.
pub(super) struct Unexplained {
    /// The model's shapes, to leave out boundary points inside the model.
    capsules: Vec<Tapered>,
    palm: ConvexPolygon,
    /// The wrist and the unit direction from it to the knuckles' centre.
    wrist: Vector2<f64>,
    pub(super) axis: Vector2<f64>,
    /// Per finger: knuckle, fingertip (with its Jacobian and column map), the tip's radius.
    fingers: Vec<TipOf>,
    /// The std of a residual at its least (px) and the largest normalised residual `c` a
    /// residual reaches (its std grows as `|r| / c` beyond `c σ`).
    std: f64,
    c: f64,
}

/// One finger's knuckle and fingertip ([`Unexplained`]).
struct TipOf {
    knuckle: Vector2<f64>,
    tip: LinearisedPoint,
    map: [usize; MAX_ROW_NNZ],
    radius: f64,
}

impl Unexplained {
    pub(super) fn new(res: &OutlineResiduals, lin: &LinearisedHand) -> Self {
        let fingers: Vec<TipOf> = lin
            .fingers
            .iter()
            .enumerate()
            .map(|(f, fl)| TipOf {
                knuckle: fl.joints[0].p,
                tip: fl.joints[3],
                map: fl.map,
                radius: res.link_radii(f, 3)[1],
            })
            .collect();
        let wrist = lin.wrist.p;
        let centre = fingers.iter().fold(Vector2::zeros(), |acc, t| acc + t.knuckle) / fingers.len().max(1) as f64;
        let axis = (centre - wrist).try_normalize(1e-9).unwrap_or(Vector2::new(1.0, 0.0));
        Self {
            capsules: res.capsules(lin),
            palm: ConvexPolygon::hull(&lin.palm_corners.map(|c| Point2::from(c.p))),
            wrist,
            axis,
            fingers,
            std: res.config.residual_std(),
            c: res.window_k(),
        }
    }

    /// The residual that matches boundary point `b` (no model outline point within its
    /// window) to a fingertip's cap, or `None` where `b` lies inside the model or on the
    /// palm's side of every knuckle line. The finger: the one whose knuckle is nearest among
    /// those `b` lies beyond (along the wrist-to-knuckles axis). The residual: the point of
    /// its tip's cap that faces `b`, `h = u·(tip + r u)`, measured `u·b`, `u` the unit
    /// direction from the tip to `b` (held for the linearisation point, as a nearest-point
    /// match is).
    pub(super) fn entry(&self, b: Vector2<f64>, layout: &StateLayout, pose_only: bool) -> Option<ScalarEntry> {
        let p = Point2::from(b);
        if self.palm.contains(p) || self.capsules.iter().any(|c| c.signed_distance(p) < 0.0) {
            return None;
        }
        let along = (b - self.wrist).dot(&self.axis);
        let t = self
            .fingers
            .iter()
            .filter(|t| along > (t.knuckle - self.wrist).dot(&self.axis))
            .min_by(|a, c| (a.knuckle - b).norm_squared().total_cmp(&(c.knuckle - b).norm_squared()))?;
        let u = (b - t.tip.p).try_normalize(1e-9)?;
        let h = u.dot(&t.tip.p) + t.radius;
        let y = u.dot(&b);
        // Robust: a residual beyond `c σ` counts as `c σ` would (its std grows with it), so a
        // far, possibly wrong match pulls no harder than a near one.
        let std = self.std.max((y - h).abs() / self.c);
        let g: LocalGrad = u.transpose() * t.tip.jac;
        Some(ScalarEntry { id: EntryId::Residual(0), y, h, std: Some(std), row: row_of(&g, &t.map, layout, pose_only) })
    }
}
