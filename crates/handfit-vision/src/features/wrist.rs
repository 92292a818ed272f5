//! The forearm's entry through the image frame and the wrist: the narrowing between
//! forearm and palm, with a fallback from the fingers' directions.

use nalgebra::{Point2, Vector2};

use super::contour::Contour;
use super::palm::Palm;
use super::protrusion::{ContourArc, Protrusion};
use super::section::{cross_section, running_median, CrossSection};
use super::FeatureConfig;
use crate::geometry::{perp, Pixel};
use crate::mask::Mask;

/// How the wrist was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WristSource {
    /// The narrowest cross-section between the palm and the forearm's entry through the
    /// image frame (the first one within the width tolerance of the minimum).
    ForearmNarrowing,
    /// A forearm enters, but the silhouette keeps narrowing all the way to the frame: the
    /// wrist is placed at the narrowest cross-section, next to the frame (low confidence;
    /// the real wrist is probably at or beyond the image edge).
    BorderCut,
    /// No forearm: the point of the palm circle opposite the fingers' mean direction
    /// (see [`WristFallback::OppositeFingers`](super::WristFallback::OppositeFingers)).
    OppositeFingers,
}

/// The wrist point: the origin of the hand frame (DESIGN §2), as seen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wrist {
    /// Position (u, v), px: the midpoint of the wrist cross-section.
    pub point: Point2<f64>,
    /// Unit vector from the wrist toward the palm centre.
    pub direction: Vector2<f64>,
    /// Width of the silhouette across the wrist, px (smoothed over the walk); `None` for
    /// the fallback, which measures nothing.
    pub width: Option<f64>,
    /// How it was found.
    pub source: WristSource,
    /// The cross-section at the wrist, when measured.
    pub section: Option<CrossSection>,
}

/// Where the silhouette runs out of the image: the forearm.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Forearm {
    /// Midpoint of the cut by the frame (u, v), px.
    pub entry: Point2<f64>,
    /// Length of the cut, px (distance between its end pixels' centres + 1).
    pub cut_width: f64,
    /// The contour points on the frame along the cut.
    pub arc: ContourArc,
    /// Cross-sections walked from the palm centre (s = 0) to the cut, one per pixel; the
    /// wrist is the narrowing among them.
    pub profile: Vec<CrossSection>,
}

/// The longest run of contour points on the image frame, if it is at least
/// `forearm_min_width · R` long.
pub(crate) fn forearm_from_contour(
    contour: &Contour,
    on_frame: &[bool],
    palm: &Palm,
    cfg: &FeatureConfig,
) -> Option<Forearm> {
    let n = contour.len();
    let first_off = (0..n).find(|&k| !on_frame[k])?;
    let mut best: Option<(f64, usize, usize)> = None;
    let mut run_start: Option<usize> = None;
    for step in 1..=n {
        let k = (first_off + step) % n;
        match (on_frame[k], run_start) {
            (true, None) => run_start = Some(k),
            (false, Some(s)) => {
                let e = (k + n - 1) % n;
                let len = (contour.point(e) - contour.point(s)).norm() + 1.0;
                if best.is_none_or(|b| len > b.0) {
                    best = Some((len, s, e));
                }
                run_start = None;
            }
            _ => {}
        }
    }
    let (cut_width, start, end) = best?;
    if cut_width < cfg.forearm_min_width * palm.radius {
        return None;
    }
    let entry = Point2::from((contour.point(start).coords + contour.point(end).coords) * 0.5);
    Some(Forearm { entry, cut_width, arc: ContourArc { start, end }, profile: Vec::new() })
}

/// Walks from the palm centre toward the forearm's entry along a fixed direction,
/// re-centring across on each cross-section, and finds the narrowing; stores the walk in
/// `forearm.profile`.
pub(crate) fn wrist_from_forearm(
    mask: &Mask,
    palm: &Palm,
    forearm: &mut Forearm,
    cfg: &FeatureConfig,
) -> Option<Wrist> {
    let radius = palm.radius;
    let max_half = 3.0 * radius + 2.0;
    let max_steps = (2.0 * (forearm.entry - palm.centre).norm()) as usize + 10;
    let mut centre = palm.centre;
    let mut profile = Vec::new();
    // One fixed direction, palm centre → entry: the chords stay parallel and each step
    // advances exactly 1 px along it, the midpoints free to follow the silhouette across.
    // (Re-aiming at the entry from every midpoint lets the walk zig-zag in place where a
    // chord grazes the palm's corners on alternate sides.)
    let Some(d) = (forearm.entry - palm.centre).try_normalize(1e-9) else {
        forearm.profile = profile;
        return None;
    };
    for step in 1..=max_steps {
        if (forearm.entry - centre).dot(&d) < 1.0 {
            break;
        }
        let q = centre + d;
        let Some(cs) = cross_section(mask, q, perp(d), max_half, step as f64) else { break };
        centre = cs.centre;
        profile.push(cs);
        if mask.on_frame(Pixel::containing(q)) {
            break;
        }
    }
    forearm.profile = profile;
    let profile = &forearm.profile;
    // Chords cut by the image frame are not the silhouette's width: leave them out (near
    // an oblique cut they would fake a narrowing at the border).
    let usable: Vec<&CrossSection> =
        profile.iter().filter(|s| s.s >= cfg.wrist_search_start * radius && !s.at_frame).collect();
    let widths: Vec<f64> = usable.iter().map(|s| s.width).collect();
    let smooth = running_median(&widths, cfg.wrist_smoothing);
    let w_min = smooth.iter().copied().fold(f64::INFINITY, f64::min);
    let k = (0..usable.len()).find(|&k| smooth[k] <= w_min + cfg.wrist_width_tolerance_px)?;
    let s_end = profile.last().map_or(0.0, |s| s.s);
    let source = if s_end - usable[k].s <= (0.1 * radius).max(2.0) {
        WristSource::BorderCut
    } else {
        WristSource::ForearmNarrowing
    };
    let point = usable[k].centre;
    let direction = (palm.centre - point).try_normalize(1e-9)?;
    Some(Wrist { point, direction, width: Some(smooth[k]), source, section: Some(*usable[k]) })
}

/// The fallback wrist: one palm radius from the palm centre, opposite the mean of the
/// unit vectors toward the protrusions' tips; `None` without protrusions or when they
/// point every way (mean shorter than 0.2).
pub(crate) fn wrist_from_fingers(palm: &Palm, protrusions: &[Protrusion]) -> Option<Wrist> {
    let units: Vec<Vector2<f64>> =
        protrusions.iter().filter_map(|p| (p.tip - palm.centre).try_normalize(1e-9)).collect();
    if units.is_empty() {
        return None;
    }
    let mean = units.iter().sum::<Vector2<f64>>() / units.len() as f64;
    if mean.norm() < 0.2 {
        return None;
    }
    let direction = mean.normalize();
    Some(Wrist {
        point: palm.centre - direction * palm.radius,
        direction,
        width: None,
        source: WristSource::OppositeFingers,
        section: None,
    })
}
