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
    /// How far inside the image frame the cut lies, px: 0 for the run on the frame itself
    /// ([`ForearmCut::Frame`](super::ForearmCut::Frame)), else the depth of the cut's end
    /// pixels ([`ForearmCut::Inside`](super::ForearmCut::Inside); a pixel's depth is its
    /// distance in pixels to the nearest frame row or column, 0 on the frame).
    pub cut_depth: f64,
    /// The contour points along the cut: on the frame, or (inside the frame) the stretch
    /// nearer the frame than the cut, with the cut's two ends.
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
    Some(Forearm { entry, cut_width, cut_depth: 0.0, arc: ContourArc { start, end }, profile: Vec::new() })
}

/// A pixel's depth inside the image: its distance in pixels to the nearest frame row or
/// column (0 on the frame).
fn pixel_depth(mask: &Mask, p: Pixel) -> i64 {
    let (i, j) = (i64::from(p.i), i64::from(p.j));
    i.min(j).min(i64::from(mask.width()) - 1 - i).min(i64::from(mask.height()) - 1 - j)
}

/// The forearm's cut measured `depth` px inside the frame
/// ([`ForearmCut::Inside`](super::ForearmCut::Inside); `depth`
/// is a valley's depth, rounded up to whole pixels): the contour is cut into stretches
/// whose pixels all lie less deep than that, each bounded by two contour pixels at that
/// depth. A stretch that touches the frame is a limb running out of the image, and the
/// chord between its bounding pixels is its cut, if at least `forearm_min_width · R`
/// long (the longest such). A bite into the frame row shallower than a valley keeps the
/// contour inside the stretch; the gap between two limbs, deeper than that, ends one
/// stretch and starts the next.
pub(crate) fn forearm_inside_frame(
    mask: &Mask,
    contour: &Contour,
    on_frame: &[bool],
    palm: &Palm,
    depth: f64,
    cfg: &FeatureConfig,
) -> Option<Forearm> {
    let n = contour.len();
    let cut_depth = depth.ceil().max(1.0);
    let deep: Vec<bool> = contour.pixels().iter().map(|&p| pixel_depth(mask, p) as f64 >= cut_depth).collect();
    let first_deep = (0..n).find(|&k| deep[k])?;
    // (cut width, index of the deep pixel before the stretch, of the one after it)
    let mut best: Option<(f64, usize, usize)> = None;
    // The stretch under way: whether it touches the frame, and the deep pixel before it.
    let mut stretch: Option<(bool, usize)> = None;
    for step in 1..=n {
        let k = (first_deep + step) % n;
        match (deep[k], stretch) {
            (false, None) => stretch = Some((on_frame[k], (k + n - 1) % n)),
            (false, Some((touches, before))) => stretch = Some((touches || on_frame[k], before)),
            (true, Some((touches, before))) => {
                if touches {
                    let len = (contour.point(k) - contour.point(before)).norm() + 1.0;
                    if best.is_none_or(|b| len > b.0) {
                        best = Some((len, before, k));
                    }
                }
                stretch = None;
            }
            (true, None) => {}
        }
    }
    let (cut_width, start, end) = best?;
    if cut_width < cfg.forearm_min_width * palm.radius {
        return None;
    }
    let entry = Point2::from((contour.point(start).coords + contour.point(end).coords) * 0.5);
    Some(Forearm { entry, cut_width, cut_depth, arc: ContourArc { start, end }, profile: Vec::new() })
}

/// Distance of the continuous point `p` from the image frame (the nearest of u = 0,
/// v = 0, u = width, v = height), px.
fn frame_distance(mask: &Mask, p: Point2<f64>) -> f64 {
    p.x.min(p.y).min(f64::from(mask.width()) - p.x).min(f64::from(mask.height()) - p.y)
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
    // an oblique cut they would fake a narrowing at the border). With the cut inside the
    // frame, so are chords with an end nearer the frame than the cut: that band is where
    // the frame row's bites lie.
    let bitten = |s: &CrossSection| {
        forearm.cut_depth > 0.0 && s.ends().iter().any(|&e| frame_distance(mask, e) < forearm.cut_depth)
    };
    let usable: Vec<&CrossSection> =
        profile.iter().filter(|s| s.s >= cfg.wrist_search_start * radius && !s.at_frame && !bitten(s)).collect();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{features_from_mask, Features, ForearmCut};

    fn inside() -> FeatureConfig {
        FeatureConfig { forearm_cut: ForearmCut::Inside, ..FeatureConfig::default() }
    }

    fn frame() -> FeatureConfig {
        FeatureConfig { forearm_cut: ForearmCut::Frame, ..FeatureConfig::default() }
    }

    fn features(mask: &Mask, cfg: &FeatureConfig) -> Features {
        features_from_mask(mask, cfg).expect("features")
    }

    /// A round palm (radius 20 about (80, 70)) with three fingers up and a forearm 28 px
    /// wide to the bottom edge, its frame row (and the `bite − 1` rows above it) bitten
    /// between u = 72 and 86 (a bay `bite` rows deep; none for 0).
    fn bitten_hand(bite: i32) -> Mask {
        Mask::from_fn(160, 120, |i, j| {
            let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
            let palm = (u - 80.0).powi(2) + (v - 70.0).powi(2) < 400.0;
            let finger = |c: f64| (u - c).abs() < 4.0 && (20.0..60.0).contains(&v);
            let arm = (u - 80.0).abs() < 14.0 && v > 80.0 && !((72..86).contains(&i) && j as i32 >= 120 - bite);
            palm || finger(66.0) || finger(80.0) || finger(94.0) || arm
        })
    }

    #[test]
    fn a_bite_into_the_frame_row_leaves_one_forearm_and_its_wrist() {
        // Unbitten, both cuts find the forearm across its whole width; the inside one on
        // the row a valley's depth (⌈0.2 R⌉ = 4 px) above the frame row.
        for cfg in [frame(), inside()] {
            let f = features(&bitten_hand(0), &cfg);
            let arm = f.forearm.as_ref().expect("forearm");
            assert!((arm.cut_width - 28.0).abs() < 1.0 && (arm.entry.x - 80.0).abs() < 0.6, "{arm:?}");
        }
        let bitten = bitten_hand(2);
        // The frame row alone holds 6 and 8 px of the forearm, short of 0.9 R = 18 px…
        let on_frame = features(&bitten, &frame());
        assert!(on_frame.forearm.is_none(), "{:?}", on_frame.forearm);
        assert_eq!(on_frame.wrist.map(|w| w.source), Some(WristSource::OppositeFingers));
        // …the cut inside the frame is the whole forearm, and the walk from it finds the
        // narrowing where the palm meets the forearm, not in the bay's rows.
        let f = features(&bitten, &inside());
        let arm = f.forearm.as_ref().expect("forearm");
        assert_eq!(arm.cut_depth, 4.0);
        assert!((arm.entry - Point2::new(80.0, 115.5)).norm() < 0.6 && (arm.cut_width - 28.0).abs() < 1.0, "{arm:?}");
        let w = f.wrist.expect("wrist");
        assert_eq!(w.source, WristSource::ForearmNarrowing);
        assert!((w.point.y - 84.0).abs() < 2.0 && (w.point.x - 80.0).abs() < 0.5, "{w:?}");
        assert!((w.width.expect("measured") - 28.0).abs() < 1.0, "{w:?}");
        assert!(arm.profile.iter().all(|s| s.centre.y < 116.0), "the walk ends on the cut");
    }

    #[test]
    fn two_limbs_on_the_frame_stay_two() {
        // Two limbs 22 px wide below a round palm, 12 px apart down to the bottom edge
        // (the gap 45 px deep, far deeper than a valley): the forearm is one of them.
        let mask = Mask::from_fn(160, 120, |i, j| {
            let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
            let palm = (u - 80.0).powi(2) + (v - 60.0).powi(2) < 400.0;
            let limb = |c: f64| (u - c).abs() < 11.0 && v > 70.0;
            palm || limb(63.0) || limb(97.0)
        });
        for cfg in [frame(), inside()] {
            let f = features(&mask, &cfg);
            let arm = f.forearm.as_ref().expect("forearm");
            assert!((arm.cut_width - 22.0).abs() < 1.0, "{:?}: {arm:?}", cfg.forearm_cut);
            let c = if arm.entry.x < 80.0 { 63.0 } else { 97.0 };
            assert!((arm.entry.x - c).abs() < 0.6, "{:?}: {arm:?}", cfg.forearm_cut);
        }
    }

    #[test]
    fn a_limb_that_does_not_reach_the_frame_is_no_forearm() {
        // The forearm ends 2 px above the bottom edge: nearer the frame than a valley's
        // depth, but not on it.
        let hand = bitten_hand(0);
        let mask = Mask::from_fn(160, 120, |i, j| hand.get(i as i32, j as i32) && j < 118);
        assert!(features(&mask, &inside()).forearm.is_none());
    }
}
