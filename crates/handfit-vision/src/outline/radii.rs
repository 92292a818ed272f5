//! Each link's radii measured from the silhouette across the links ([`measure_radii`]), and
//! the tapered capsule the outline draws a link as.

use handfit_core::measurement::linearise_hand;
use handfit_core::model::HandModel;

use nalgebra::{Point2, Vector2};

use super::field::SilhouetteField;
use crate::error::{Result, VisionError};
use crate::render::ConvexPolygon;

/// The radii of one link at its two ends (px): `[at joint k − 1, at joint k]`.
pub type LinkRadii = [f64; 2];

/// A link's tapered capsule: the union of the discs whose radius runs linearly from `ra`
/// at `a` to `rb` at `b` along the segment.
#[derive(Debug, Clone, Copy)]
pub(super) struct Tapered {
    pub(super) a: Point2<f64>,
    pub(super) b: Point2<f64>,
    pub(super) ra: f64,
    pub(super) rb: f64,
}

impl Tapered {
    /// About the signed distance of `p` from the capsule's outline (negative inside): the
    /// distance to the nearest point of the segment less the radius there.
    pub(super) fn signed_distance(&self, p: Point2<f64>) -> f64 {
        let ab = self.b - self.a;
        let l2 = ab.norm_squared();
        let t = if l2 > 0.0 { ((p - self.a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (p - (self.a + ab * t)).norm() - (self.ra + (self.rb - self.ra) * t)
    }
}

/// Where along a link its width is measured ([`measure_radii`]), as fractions of its
/// length: away from the joints, where the neighbouring links' caps and the palm overlap it.
pub const WIDTH_STATIONS: [f64; 5] = [0.2, 0.35, 0.5, 0.65, 0.8];

/// How far a measured radius may lie from the calibrated one, as a factor either way: a
/// finger's width differs from the hand's calibrated width by less than a factor of two,
/// so a boundary farther out belongs to a merged neighbour or another limb.
pub const WIDTH_FACTOR: f64 = 2.0;

/// Step of the walk across a link to the silhouette's boundary (px): a quarter pixel, so
/// the walk's own error is below the pixel grid's.
pub const WIDTH_STEP_PX: f64 = 0.25;

/// Each link's radius at both its ends, measured from the silhouette across the links of
/// state `x` (the frame's best pose, e.g. the rough stage's): at [`WIDTH_STATIONS`] along
/// each link, half the silhouette's width across it, walking from the link's axis to the
/// boundary on both sides (the sum of the two distances does not depend on where across the
/// finger the axis lies), then a straight line fitted along the link through those
/// half-widths.
///
/// A station is left out where its axis point is not in the silhouette or lies in another
/// link or the palm, or where either walk ends beyond [`WIDTH_FACTOR`] times the calibrated
/// radius `calibrated[f][k − 1]` or inside another link (the boundary there is not this
/// link's). A link with fewer than three stations takes their mean; every end is held
/// within [`WIDTH_FACTOR`] of the calibrated radius. A link with none (merged with its
/// neighbour, hidden, folded) takes its calibrated radius scaled as its finger's measured
/// links are on average, or, with none measured on the finger, as the hand's are.
///
/// # Errors
/// [`VisionError::Core`] if `x` does not fit the model.
pub fn measure_radii(
    model: &HandModel,
    x: &[f64],
    field: &SilhouetteField,
    calibrated: &[[f64; 3]],
) -> Result<Vec<[LinkRadii; 3]>> {
    let measured = measured_link_radii(model, x, field, calibrated)?;
    // A link without a measurement keeps its calibrated radius scaled by the ratio of
    // measured to calibrated radius of its finger's measured links, or else of the hand's.
    let calibrated_of = |f: usize, k: usize| calibrated.get(f).map_or(0.0, |r| r[k]);
    let ratio = |fingers: std::ops::Range<usize>| -> Option<f64> {
        let r: Vec<f64> = fingers
            .flat_map(|f| (0..3).map(move |k| (f, k)))
            .filter_map(|(f, k)| measured[f][k].map(|m| 0.5 * (m[0] + m[1]) / calibrated_of(f, k)))
            .filter(|r| r.is_finite())
            .collect();
        (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64)
    };
    let hand = ratio(0..measured.len()).unwrap_or(1.0);
    Ok((0..measured.len())
        .map(|f| {
            let finger = ratio(f..f + 1).unwrap_or(hand);
            [0, 1, 2].map(|k| {
                let r = calibrated_of(f, k);
                measured[f][k].unwrap_or([r * finger, r * finger])
            })
        })
        .collect())
}

/// The part of [`measure_radii`] that reads the silhouette: each link's radii at its two
/// ends where at least one station was measured, `None` where none was (the same stations,
/// walks and bounds as [`measure_radii`]; no fallback).
///
/// # Errors
/// [`VisionError::Core`] if `x` does not fit the model.
pub fn measured_link_radii(
    model: &HandModel,
    x: &[f64],
    field: &SilhouetteField,
    calibrated: &[[f64; 3]],
) -> Result<Vec<[Option<LinkRadii>; 3]>> {
    let lin = linearise_hand(model, x)
        .map_err(|source| VisionError::Core { context: "outline: the state does not fit the model", source })?;
    let palm = ConvexPolygon::hull(&lin.palm_corners.map(|c| Point2::from(c.p)));
    let mut links = Vec::new();
    for (f, fl) in lin.fingers.iter().enumerate() {
        for k in 1..=3 {
            let r = calibrated.get(f).map_or(0.0, |r| r[k - 1]);
            links.push(Tapered { a: Point2::from(fl.joints[k - 1].p), b: Point2::from(fl.joints[k].p), ra: r, rb: r });
        }
    }
    // Per link: the measured radii at its two ends, where any station was measured.
    let mut measured: Vec<Option<LinkRadii>> = Vec::with_capacity(links.len());
    for (me, link) in links.iter().enumerate() {
        let r0 = link.ra;
        let z = link.b - link.a;
        let len = z.norm();
        if !(len > 1e-6 && r0 > 0.0) {
            measured.push(None);
            continue;
        }
        let n = Vector2::new(-z.y, z.x) / len;
        let in_other = |p: Point2<f64>| links.iter().enumerate().any(|(c, l)| c != me && l.signed_distance(p) < 0.0);
        let reach = WIDTH_FACTOR * r0;
        let steps = (reach / WIDTH_STEP_PX).ceil() as usize;
        let mut samples: Vec<(f64, f64)> = Vec::with_capacity(WIDTH_STATIONS.len());
        for &t in &WIDTH_STATIONS {
            let c = link.a + z * t;
            if !field.is_inside(c) || in_other(c) || palm.contains(c) {
                continue;
            }
            // The distance to the first background point, half a step back; none where the
            // walk ends beyond the reach or the boundary lies against another link.
            let walk = |dir: Vector2<f64>| -> Option<f64> {
                let d = (1..=steps).map(|m| m as f64 * WIDTH_STEP_PX).find(|&d| !field.is_inside(c + dir * d))?;
                let d = d - 0.5 * WIDTH_STEP_PX;
                (!in_other(c + dir * (d + 1.0))).then_some(d)
            };
            if let (Some(dp), Some(dm)) = (walk(n), walk(-n)) {
                samples.push((t, 0.5 * (dp + dm)));
            }
        }
        let clamp = |v: f64| v.clamp(r0 / WIDTH_FACTOR, r0 * WIDTH_FACTOR);
        measured.push(match samples.len() {
            0 => None,
            1 | 2 => {
                let m = samples.iter().map(|s| s.1).sum::<f64>() / samples.len() as f64;
                Some([clamp(m), clamp(m)])
            }
            cnt => {
                let cnt = cnt as f64;
                let tm = samples.iter().map(|s| s.0).sum::<f64>() / cnt;
                let rm = samples.iter().map(|s| s.1).sum::<f64>() / cnt;
                let stt = samples.iter().map(|s| (s.0 - tm).powi(2)).sum::<f64>();
                let slope = samples.iter().map(|s| (s.0 - tm) * (s.1 - rm)).sum::<f64>() / stt;
                Some([clamp(rm - slope * tm), clamp(rm + slope * (1.0 - tm))])
            }
        });
    }
    Ok(measured.chunks(3).map(|m| [m[0], m[1], m[2]]).collect())
}
