//! The hand's sizes as the silhouette shows them, in pixels: the palm's length from the wrist
//! to the finger bases, its width across the hand's axis, and each protrusion's length.
//!
//! Every size is a projection: a palm or finger tilted toward the camera is shorter in the
//! image than `s · r` (weak perspective, DESIGN §2), and a finger bent in the image is
//! shorter along its axis than its links. So the lengths are lower bounds of the scale-free
//! lengths unless the part lies in the image plane; the first frame's shape prior
//! (`InitConfig::shape_from_silhouette`) turns that into a one-sided band.

use handfit_core::stats::median_in_place;
use nalgebra::{Point2, Vector2};

use super::axis::QUANTISATION_SIGMA_PX;
use super::section::cross_section;
use super::Features;
use crate::geometry::perp;
use crate::mask::Mask;

/// The palm's width is read on chords across the hand's axis from this fraction of the
/// wrist → finger-base distance… Near the wrist the silhouette narrows into the forearm's
/// notch (the wrist is *defined* as the narrowing).
pub const PALM_WIDTH_FROM: f64 = 0.3;
/// …to this fraction: beyond it the chords run into the valleys between the fingers and the
/// rounded corners of the palm ([`FeatureConfig::palm_edge_end`](super::FeatureConfig)
/// stops the palm edges at 0.7 for the same reason).
pub const PALM_WIDTH_TO: f64 = 0.7;

/// A protrusion counts as straight in the image when its cross-sections' midpoints lie within
/// this many px (root mean square) of its fitted axis: the spread of a straight finger's
/// midpoints is the two edges' quantisation and wiggle, each about one pixel's uniform
/// error (1/√12 px) and the boundary's ±1 px roughness, so √2 · 1 px covers it, while a
/// finger bent by 20° over half its length moves its midpoints by several px.
pub const STRAIGHT_RMS_PX: f64 = std::f64::consts::SQRT_2;

/// The hand's sizes read off one silhouette ([`hand_sizes_from_features`]), px.
#[derive(Debug, Clone, PartialEq)]
pub struct HandSizes {
    /// Distance along the hand's axis (the wrist's direction) from the wrist point to the
    /// finger bases' line ([`hand_sizes_from_features`]), px; `None` without a wrist or
    /// protrusions.
    pub palm_length: Option<f64>,
    /// Median chord of the silhouette across the hand's axis between [`PALM_WIDTH_FROM`]
    /// and [`PALM_WIDTH_TO`] of the palm's length, px; `None` where no chord could be read.
    pub palm_width: Option<f64>,
    /// Spread of those chords (1.4826 × their median absolute deviation), px: the boundary's
    /// wiggle and the palm's own taper.
    pub palm_width_spread: f64,
    /// Each protrusion's length, in [`Features::protrusions`]' order.
    pub fingers: Vec<FingerSize>,
}

/// One protrusion's size ([`HandSizes::fingers`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerSize {
    /// From its base to the silhouette's tip less half its width (the rounded cap beyond the
    /// last joint, DESIGN §8), px.
    pub length: f64,
    /// Its median cross-section width ([`Protrusion::width`](super::Protrusion)), px.
    pub width: f64,
    /// Its base's distance along the hand's axis from the wrist, px (`NaN` without a wrist).
    pub base_along: f64,
    /// Whether its midpoints lie on a straight line ([`STRAIGHT_RMS_PX`]).
    pub straight: bool,
    /// Whether its base lies on the finger bases' line ([`hand_sizes_from_features`]).
    pub on_line: bool,
}

/// The sizes of [`HandSizes`] from a silhouette and its features.
///
/// The finger bases' line is the median base distance of the protrusions on it: those whose
/// base lies at least `base_fraction` of the farthest base's distance from the wrist (so a
/// thumb, whose base lies far lower on the palm, does not pull the line down; `base_fraction`
/// is the model's, e.g. halfway between its thumb's and its fingers' base positions) and
/// beyond the palm circle less the protrusion's half width (the largest inscribed circle lies
/// inside the palm, so the palm's far end, where the fingers leave it, lies beyond the
/// circle; a finger that leaves the silhouette nearer the wrist lies folded across the palm
/// or along its side). The line needs more than `off_line` of them (the model's fingers
/// elsewhere on the palm, such as a thumb, which could be all that is seen). A protrusion's
/// length needs nothing but itself.
pub fn hand_sizes_from_features(mask: &Mask, features: &Features, base_fraction: f64, off_line: usize) -> HandSizes {
    let wrist = features.wrist.as_ref().map(|w| (w.point, w.direction));
    let along = |p: Point2<f64>| wrist.map_or(f64::NAN, |(o, d)| (p - o).dot(&d));
    let circle_end = along(features.palm.centre) + features.palm.radius;
    let mut fingers: Vec<FingerSize> = features
        .protrusions
        .iter()
        .map(|p| FingerSize {
            length: (p.length - 0.5 * p.width).max(0.0),
            width: p.width,
            base_along: along(p.base),
            straight: p.axis.rms <= STRAIGHT_RMS_PX,
            on_line: false,
        })
        .collect();
    let farthest = fingers.iter().map(|f| f.base_along).filter(|a| a.is_finite()).fold(f64::NAN, f64::max);
    for f in &mut fingers {
        let a = f.base_along;
        f.on_line = a.is_finite() && farthest > 0.0 && a >= base_fraction * farthest && a >= circle_end - 0.5 * f.width;
    }
    let mut line: Vec<f64> = fingers.iter().filter(|f| f.on_line).map(|f| f.base_along).collect();
    let palm_length = if line.len() > off_line { median_in_place(&mut line).filter(|&l| l > 0.0) } else { None };
    let (palm_width, palm_width_spread) = match (wrist, palm_length) {
        (Some((o, d)), Some(l)) => palm_chords(mask, o, d, l, features.palm.radius),
        _ => (None, 0.0),
    };
    HandSizes { palm_length, palm_width, palm_width_spread, fingers }
}

/// Median and spread of the chords across `dir` from `origin + t · dir`, t between
/// [`PALM_WIDTH_FROM`] and [`PALM_WIDTH_TO`] of `length`, one per pixel.
fn palm_chords(mask: &Mask, origin: Point2<f64>, dir: Vector2<f64>, length: f64, radius: f64) -> (Option<f64>, f64) {
    let n = perp(dir);
    // A chord longer than the palm circle's diameter by a palm radius on each side runs into
    // a finger or the thumb lying across the palm; the search stops there.
    let max_half = 2.0 * radius + 2.0;
    let (from, to) = (PALM_WIDTH_FROM * length, PALM_WIDTH_TO * length);
    let steps = (to - from).max(0.0).floor() as usize;
    let mut widths: Vec<f64> = (0..=steps)
        .filter_map(|k| {
            let t = from + k as f64;
            cross_section(mask, origin + dir * t, n, max_half, t)
        })
        .filter(|c| !c.clipped && !c.at_frame)
        .map(|c| c.width)
        .collect();
    let Some(median) = median_in_place(&mut widths) else { return (None, 0.0) };
    let mut dev: Vec<f64> = widths.iter().map(|w| (w - median).abs()).collect();
    let mad = median_in_place(&mut dev).unwrap_or(0.0);
    // The spread never falls below the two edges' quantisation.
    let spread = (1.4826 * mad).max(std::f64::consts::SQRT_2 * QUANTISATION_SIGMA_PX);
    (Some(median), spread)
}
