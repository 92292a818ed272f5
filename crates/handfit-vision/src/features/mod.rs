//! Silhouette features: contour, palm, wrist, protrusions (finger candidates), palm edges.
//!
//! [`features_from_mask`] runs, in order:
//! 1. the inside distance transform ([`inside_distance_from_mask`]) and the palm as the
//!    largest inscribed circle ([`Palm`]);
//! 2. the outer contour of the palm's component ([`outer_contour_from_mask`]), its convex
//!    hull and the deep convexity defects (valleys between fingers);
//! 3. the forearm: the longest stretch of contour on the image frame ([`Forearm`]; with
//!    [`ForearmCut::Inside`], the widest limb's chord a valley's depth inside it); if the
//!    largest circle lies in it (a forearm wider than a palm seen edge-on), the palm is
//!    taken as the largest circle beyond the narrowing seen from the cut; the wrist is the
//!    narrowing on the walk from the palm centre to the cut ([`Wrist`]);
//! 4. protrusions: radial maxima of the contour about the palm centre, each followed from
//!    its tip toward the palm by cross-sections until the silhouette widens
//!    ([`Protrusion`]); the wrist fallback from their directions if there is no forearm;
//! 5. the palm's two long edges ([`PalmEdge`]).
//!
//! Every pass is linear in the pixels of the silhouette's bounding box or in the contour
//! length (the radial-maximum test is O(contour · window), the window ∝ palm radius).

mod arm;
mod axis;
mod contour;
mod distance;
mod hand_size;
mod palm;
pub(crate) mod palm_edges;
mod protrusion;
pub(crate) mod section;
mod wrist;

pub use axis::{band_half_width, fit_axis_between, pixels_between, QUANTISATION_SIGMA_PX};
pub use contour::{outer_contour_from_mask, Contour};
pub use distance::{inside_distance_from_mask, InsideDistance};
pub use hand_size::{hand_sizes_from_features, FingerSize, HandSizes, PALM_WIDTH_FROM, PALM_WIDTH_TO, STRAIGHT_RMS_PX};
pub use palm::{palm_from_distance, palm_from_mask, Palm, RADIUS_OFFSET_PX};
pub use palm_edges::{PalmEdge, Side};
pub use protrusion::{ContourArc, Protrusion};
pub use section::CrossSection;
pub use wrist::{Forearm, Wrist, WristSource};

use crate::error::{Result, VisionError};
use crate::geometry::{convex_hull_indices, convexity_defects, cross, ConvexityDefect, Pixel};
use crate::load::MEMORY_ORIGIN;
use crate::mask::Mask;

/// What to do for the wrist when no forearm enters the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WristFallback {
    /// The palm circle's point opposite the mean direction of the protrusions (from the
    /// palm centre toward their tips), at one palm radius; none without protrusions.
    #[default]
    OppositeFingers,
    /// No wrist.
    None,
}

/// Where the forearm's cut is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForearmCut {
    /// The longest run of the contour on the image frame: one pixel row of evidence, which
    /// a bite into the frame row deeper than the mask's clean-up can fill splits in two.
    /// The default (docs/findings/appearance.md, "Measured further, and not adopted").
    #[default]
    Frame,
    /// The limb's chord a valley's depth inside the frame
    /// (`max(min_defect_depth · R, min_defect_depth_px)`, rounded up to whole pixels): the
    /// contour's stretches nearer the frame than that which touch it, each one limb; a bite
    /// shallower than a valley stays inside one stretch, the gap between two limbs does
    /// not. The wrist walk ends on that chord and leaves out chords with an end nearer the
    /// frame than it (docs/findings/appearance.md, "The forearm's cut inside the frame").
    /// It removes most restarts where the frame row is bitten (1 px thinner fingers: 1.63
    /// → 0.20 per two-finger run; a roughened boundary: 2.27 → 0.07), but the record path
    /// on the bundled two-finger sequence restarts 4 times with it against none.
    Inside,
}

/// Thresholds of [`features_from_mask`]. "× R" means relative to the palm radius.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureConfig {
    /// Smallest palm radius accepted, px (default 3).
    pub min_palm_radius_px: f64,
    /// Tolerance below the largest inside distance of the plateau whose centroid is the
    /// palm centre, px (default 1; noise makes the inside distance jitter by about ±0.5 px
    /// along a flat ridge).
    pub palm_plateau_px: f64,
    /// A tip candidate lies at least R · (1 + this) from the palm centre, × R (default 0.35).
    pub tip_min_excess: f64,
    /// A tip candidate is the farthest contour point from the palm centre within this many
    /// contour points on each side, × R (default 0.5).
    pub tip_window: f64,
    /// A protrusion ends (its base) where its width exceeds this factor times its median
    /// width so far (default 1.6).
    pub base_width_factor: f64,
    /// Shortest protrusion (tip to base), × R (default 0.5).
    pub min_length: f64,
    /// Widest protrusion (median width), × R (default 1.2); also bounds the cross-section search.
    pub max_width: f64,
    /// Longest walk from a tip, × R (default 4).
    pub max_length: f64,
    /// A convexity defect is a valley if at least this deep, × R (default 0.2)…
    pub min_defect_depth: f64,
    /// …and at least this deep, px (default 2).
    pub min_defect_depth_px: f64,
    /// Shortest cut by the image frame that counts as a forearm, × R (default 0.9).
    pub forearm_min_width: f64,
    /// Where the forearm's cut is measured (default `frame`, the frame row itself; `inside`
    /// where the frame row is bitten deeper than the mask's clean-up closes,
    /// `docs/findings/settings.md`).
    pub forearm_cut: ForearmCut,
    /// The wrist is searched from this distance from the palm centre on, × R (default 0.5).
    pub wrist_search_start: f64,
    /// The wrist is the first cross-section within this much of the narrowest, px (default 1.5).
    pub wrist_width_tolerance_px: f64,
    /// Running-median window of the wrist's width profile, samples, odd (default 5).
    pub wrist_smoothing: usize,
    /// Wrist without a forearm (default: opposite the fingers).
    pub wrist_fallback: WristFallback,
    /// Palm edges use the contour from this fraction of the wrist→knuckle distance (default 0.15)…
    pub palm_edge_start: f64,
    /// …to this fraction (default 0.7; beyond it real palms round off toward the knuckles).
    pub palm_edge_end: f64,
    /// Fewest contour points for a palm edge (default 6).
    pub palm_edge_min_points: usize,
    /// Shortest palm edge (extent of its points along the line), × R (default 0.75).
    pub palm_edge_min_extent: f64,
    /// Contour left out of the palm edges on each side of a protrusion's arc, × R, counted
    /// in contour points (≈ px; default 0.3).
    pub palm_edge_root_margin: f64,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            min_palm_radius_px: 3.0,
            palm_plateau_px: 1.0,
            tip_min_excess: 0.35,
            tip_window: 0.5,
            base_width_factor: 1.6,
            min_length: 0.5,
            max_width: 1.2,
            max_length: 4.0,
            min_defect_depth: 0.2,
            min_defect_depth_px: 2.0,
            forearm_min_width: 0.9,
            forearm_cut: ForearmCut::Frame,
            wrist_search_start: 0.5,
            wrist_width_tolerance_px: 1.5,
            wrist_smoothing: 5,
            wrist_fallback: WristFallback::OppositeFingers,
            palm_edge_start: 0.15,
            palm_edge_end: 0.7,
            palm_edge_min_points: 6,
            palm_edge_min_extent: 0.75,
            palm_edge_root_margin: 0.3,
        }
    }
}

impl FeatureConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("min_palm_radius_px", self.min_palm_radius_px),
            ("tip_window", self.tip_window),
            ("min_length", self.min_length),
            ("max_width", self.max_width),
            ("max_length", self.max_length),
            ("forearm_min_width", self.forearm_min_width),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(invalid(field, value, "must be finite and > 0"));
            }
        }
        let non_negative = [
            ("palm_plateau_px", self.palm_plateau_px),
            ("tip_min_excess", self.tip_min_excess),
            ("min_defect_depth", self.min_defect_depth),
            ("min_defect_depth_px", self.min_defect_depth_px),
            ("wrist_search_start", self.wrist_search_start),
            ("wrist_width_tolerance_px", self.wrist_width_tolerance_px),
            ("palm_edge_min_extent", self.palm_edge_min_extent),
            ("palm_edge_root_margin", self.palm_edge_root_margin),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(invalid(field, value, "must be finite and >= 0"));
            }
        }
        if !(self.base_width_factor.is_finite() && self.base_width_factor > 1.0) {
            return Err(invalid("base_width_factor", self.base_width_factor, "must be finite and > 1"));
        }
        if self.wrist_smoothing % 2 == 0 {
            return Err(VisionError::InvalidConfig {
                field: "wrist_smoothing",
                value: self.wrist_smoothing.to_string(),
                reason: "must be odd",
            });
        }
        if !(0.0 <= self.palm_edge_start && self.palm_edge_start < self.palm_edge_end && self.palm_edge_end <= 2.0) {
            return Err(VisionError::InvalidConfig {
                field: "palm_edge_start, palm_edge_end",
                value: format!(
                    "{}, {}",
                    handfit_core::error::format_number(self.palm_edge_start),
                    handfit_core::error::format_number(self.palm_edge_end)
                ),
                reason: "need 0 <= start < end <= 2",
            });
        }
        Ok(())
    }
}

fn invalid(field: &'static str, value: f64, reason: &'static str) -> VisionError {
    VisionError::InvalidConfig { field, value: handfit_core::error::format_number(value), reason }
}

/// Everything [`features_from_mask`] finds. Coordinates are continuous image
/// coordinates (u, v), px (DESIGN §2); angles in radians.
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Outer contour of the silhouette component holding the palm.
    pub contour: Contour,
    /// Contour indices of the convex hull's vertices, increasing.
    pub hull: Vec<usize>,
    /// Convexity defects at least as deep as the configured minimum: valleys between
    /// fingers, the notches beside the wrist.
    pub valleys: Vec<ConvexityDefect>,
    /// The palm: largest inscribed circle.
    pub palm: Palm,
    /// The forearm, if the silhouette runs out of the image.
    pub forearm: Option<Forearm>,
    /// The wrist, if found (see [`WristSource`]).
    pub wrist: Option<Wrist>,
    /// Finger candidates, ordered from the viewer's left to right looking from the wrist
    /// toward the palm (by the angle of tip − palm centre about the wrist direction); in
    /// contour order if there is no wrist.
    pub protrusions: Vec<Protrusion>,
    /// The palm's long edges that could be fitted, left first.
    pub palm_edges: Vec<PalmEdge>,
}

impl Features {
    /// The palm edge on `side`, if fitted.
    pub fn palm_edge(&self, side: Side) -> Option<&PalmEdge> {
        self.palm_edges.iter().find(|e| e.side == side)
    }
}

/// Extracts the [`Features`] of a silhouette mask (e.g. from
/// [`mask_from_image`](crate::mask_from_image): one component, no holes; other
/// components are ignored, holes are tolerated).
///
/// # Errors
/// [`VisionError::InvalidConfig`] (see [`FeatureConfig::validate`]);
/// [`VisionError::NoForeground`] for an empty mask;
/// [`VisionError::PalmTooSmall`] if the largest inscribed circle's radius is below
/// [`FeatureConfig::min_palm_radius_px`].
pub fn features_from_mask(mask: &Mask, config: &FeatureConfig) -> Result<Features> {
    features_from_mask_with(mask, config, &mut FeatureScratch::default())
}

/// The per-pixel buffers [`features_from_mask`] works in, kept from frame to frame (the
/// pipeline holds one, as it holds the rough stage's workspace) so that a tracked frame's
/// features allocate none of them: their contents are overwritten, and a buffer that is
/// large enough is not cleared first. A frame that fails (no foreground, a palm too small)
/// may leave a buffer out, to be allocated again by the next.
///
/// Made per frame, the column distances, the palm search's bounds and order, the inside
/// distance and the geodesic walk's buffers (a few box-sized arrays of `u32` and `f64`)
/// were zeroed by `calloc` and, freed at the end of the frame, given back to the system
/// and faulted in again by the next.
#[derive(Debug, Clone, Default)]
pub(crate) struct FeatureScratch {
    /// The column pass's distances ([`distance::ColumnDistances`]).
    columns: Vec<u32>,
    /// The palm search's ([`palm::palm_from_columns`]).
    palm: palm::PalmScratch,
    /// The inside distance's squared distances, where a forearm needs them.
    squared: Vec<f64>,
    /// The geodesic walk's ([`arm::palm_beyond_forearm`]).
    geodesic: arm::GeodesicScratch,
}

/// [`features_from_mask`] in the buffers of `scratch`: the same features.
///
/// # Errors
/// As [`features_from_mask`].
pub(crate) fn features_from_mask_with(
    mask: &Mask,
    config: &FeatureConfig,
    scratch: &mut FeatureScratch,
) -> Result<Features> {
    config.validate()?;
    let no_foreground = || VisionError::NoForeground {
        origin: MEMORY_ORIGIN.to_string(),
        detail: format!("the {}x{} mask has no foreground pixel", mask.width(), mask.height()),
    };
    // The inside distance's column pass: the palm search starts from it, and the transform
    // (when a forearm needs it, below) is finished from it instead of computed anew.
    let columns = distance::ColumnDistances::from_mask_in(mask, std::mem::take(&mut scratch.columns))
        .ok_or_else(no_foreground)?;
    let mut palm =
        palm::palm_from_columns(mask, &columns, config.palm_plateau_px, &mut scratch.palm).ok_or_else(no_foreground)?;
    if palm.radius < config.min_palm_radius_px {
        return Err(VisionError::PalmTooSmall { radius: palm.radius, minimum: config.min_palm_radius_px });
    }
    let seed = Pixel::containing(palm.centre);
    let seed = if mask.at(seed) {
        seed
    } else {
        distance::inside_distance_from_columns(&columns).argmax().map(|(p, _)| p).ok_or_else(no_foreground)?
    };
    let contour = outer_contour_from_mask(mask, seed).ok_or_else(no_foreground)?;
    let on_frame: Vec<bool> = contour.pixels().iter().map(|&p| mask.on_frame(p)).collect();

    let hull = convex_hull_indices(contour.pixels());
    let min_depth = (config.min_defect_depth * palm.radius).max(config.min_defect_depth_px);
    let valleys: Vec<ConvexityDefect> =
        convexity_defects(contour.pixels(), &hull).into_iter().filter(|d| d.depth >= min_depth).collect();

    let mut forearm = match config.forearm_cut {
        ForearmCut::Frame => wrist::forearm_from_contour(&contour, &on_frame, &palm, config),
        ForearmCut::Inside => wrist::forearm_inside_frame(mask, &contour, &on_frame, &palm, min_depth, config),
    };
    if let Some(arm) = forearm.as_ref().filter(|a| arm::may_lie_next_to_cut(mask, &contour, a, &palm)) {
        let dist = distance::inside_distance_from_columns_in(&columns, std::mem::take(&mut scratch.squared));
        let beyond =
            arm::palm_beyond_forearm(mask, &dist, &contour, arm, &palm, config.palm_plateau_px, &mut scratch.geodesic);
        if let Some(p) = beyond {
            log::debug!("features: the largest circle lies in the forearm; palm taken beyond the wrist");
            palm = p;
        }
        scratch.squared = dist.into_buffer();
    }
    scratch.columns = columns.g;
    let arm_wrist = forearm.as_mut().and_then(|f| wrist::wrist_from_forearm(mask, &palm, f, config));
    let mut protrusions = protrusion::find_protrusions(mask, &contour, &palm, &on_frame, config);
    if let Some(w) = &arm_wrist {
        // Nothing behind the wrist is a finger.
        protrusions.retain(|p| (p.tip - w.point).dot(&w.direction) > 0.0);
    }
    let wrist = arm_wrist.or_else(|| match config.wrist_fallback {
        WristFallback::OppositeFingers => wrist::wrist_from_fingers(&palm, &protrusions),
        WristFallback::None => None,
    });
    match &wrist {
        Some(w) => {
            let angle = |p: &Protrusion| {
                let v = p.tip - palm.centre;
                cross(w.direction, v).atan2(w.direction.dot(&v))
            };
            protrusions.sort_by(|a, b| angle(a).total_cmp(&angle(b)));
        }
        None => protrusions.sort_by_key(|p| p.tip_index),
    }
    let palm_edges = wrist
        .as_ref()
        .map(|w| palm_edges::palm_edges_from_contour(&contour, &on_frame, &protrusions, w, &palm, config))
        .unwrap_or_default();
    log::debug!(
        "features: palm r={:.1} at ({:.1}, {:.1}), {} protrusions, wrist {:?}, {} palm edges",
        palm.radius,
        palm.centre.x,
        palm.centre.y,
        protrusions.len(),
        wrist.map(|w| w.source),
        palm_edges.len()
    );
    Ok(Features {
        width: mask.width(),
        height: mask.height(),
        contour,
        hull,
        valleys,
        palm,
        forearm,
        wrist,
        protrusions,
        palm_edges,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;

    /// A round palm with three fingers pointing up; optionally a forearm to the bottom edge.
    fn hand(forearm: bool) -> Mask {
        Mask::from_fn(160, 120, |i, j| {
            let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
            let palm = (u - 80.0).powi(2) + (v - 70.0).powi(2) < 400.0;
            let finger = |c: f64| (u - c).abs() < 4.0 && (20.0..60.0).contains(&v);
            palm || finger(66.0) || finger(80.0) || finger(94.0) || (forearm && (u - 80.0).abs() < 14.0 && v > 80.0)
        })
    }

    #[test]
    fn config_defaults_validate_and_round_trip() {
        let cfg = FeatureConfig::default();
        assert!(cfg.validate().is_ok());
        let json = serde_json::to_string(&cfg).expect("serialize");
        assert_eq!(serde_json::from_str::<FeatureConfig>(&json).expect("deserialize"), cfg);
        let partial: FeatureConfig = serde_json::from_str(r#"{"min_length": 0.8}"#).expect("partial");
        assert_eq!(partial.min_length, 0.8);
        assert!(serde_json::from_str::<FeatureConfig>(r#"{"no_such_field": 1}"#).is_err());
        for bad in [
            FeatureConfig { base_width_factor: 1.0, ..cfg.clone() },
            FeatureConfig { min_length: f64::NAN, ..cfg.clone() },
            FeatureConfig { wrist_smoothing: 4, ..cfg.clone() },
            FeatureConfig { palm_edge_start: 0.8, palm_edge_end: 0.7, ..cfg.clone() },
        ] {
            let err = features_from_mask(&hand(false), &bad).expect_err("invalid config");
            assert!(matches!(err, VisionError::InvalidConfig { .. }), "{err}");
        }
    }

    #[test]
    fn empty_and_tiny_masks_are_errors() {
        let err = features_from_mask(&Mask::new(40, 30), &FeatureConfig::default()).expect_err("empty");
        assert!(matches!(err, VisionError::NoForeground { .. }), "{err}");
        let speck = Mask::from_fn(40, 30, |i, j| (10..13).contains(&i) && (10..13).contains(&j));
        let err = features_from_mask(&speck, &FeatureConfig::default()).expect_err("tiny");
        assert!(matches!(err, VisionError::PalmTooSmall { .. }), "{err}");
    }

    #[test]
    fn wrist_falls_back_opposite_the_fingers_without_a_forearm() {
        let f = features_from_mask(&hand(false), &FeatureConfig::default()).expect("features");
        let w = f.wrist.expect("fallback wrist");
        assert_eq!(w.source, WristSource::OppositeFingers);
        assert!((w.point - Point2::new(80.0, 70.0 + f.palm.radius)).norm() < 1.0, "{w:?}");
        assert!((w.direction.y + 1.0).abs() < 1e-6);
        assert!(f.forearm.is_none() && w.width.is_none());
        let none = FeatureConfig { wrist_fallback: WristFallback::None, ..FeatureConfig::default() };
        assert!(features_from_mask(&hand(false), &none).expect("features").wrist.is_none());
    }

    #[test]
    fn forearm_wrist_is_the_narrowing_not_the_cut() {
        // The frame row's cut on the bottom row (y 119.5); the inside cut a
        // valley's depth above it, ⌈0.2 R⌉ = 4 rows; the same narrowing from either.
        for (cut, depth) in [(ForearmCut::Frame, 0.0), (ForearmCut::Inside, 4.0)] {
            let cfg = FeatureConfig { forearm_cut: cut, ..FeatureConfig::default() };
            let f = features_from_mask(&hand(true), &cfg).expect("features");
            let arm = f.forearm.as_ref().expect("forearm");
            assert_eq!(arm.cut_depth, depth, "{cut:?}");
            assert!((arm.entry.y - (119.5 - depth)).abs() < 1e-9 && (arm.cut_width - 28.0).abs() < 1.0, "{arm:?}");
            let w = f.wrist.expect("wrist");
            assert_eq!(w.source, WristSource::ForearmNarrowing);
            assert!((w.point.y - 84.0).abs() < 2.0 && (w.point.x - 80.0).abs() < 0.5, "{cut:?}: {w:?}");
            assert!((w.width.expect("measured") - 28.0).abs() < 1.0);
        }
        let f = features_from_mask(&hand(true), &FeatureConfig::default()).expect("features");
        // Left to right as seen from the wrist: increasing u for a hand pointing up.
        let us: Vec<f64> = f.protrusions.iter().map(|p| p.tip.x).collect();
        assert!(us.windows(2).all(|p| p[0] < p[1]), "{us:?}");
        // The valleys between the fingers are deep convexity defects.
        assert!(f.valleys.len() >= 2);
    }

    /// A forearm from the left edge widening away from a palm narrower than it (the palm is
    /// searched beyond the wrist: every buffer of the scratch is used), moved by `shift`
    /// px, with a speck `gap` rows above it (rows of the box without foreground).
    fn side_view(shift: f64, gap: f64) -> Mask {
        Mask::from_fn(240, 160, |i, j| {
            let (u, v) = (f64::from(i) + 0.5 - shift, f64::from(j) + 0.5 - shift);
            let arm = u < 110.0 && (v - 80.0).abs() < 9.0 + 11.0 * (110.0 - u) / 110.0;
            let palm = (110.0..160.0).contains(&u) && (v - 80.0).abs() < 14.0;
            let finger = |c: f64| (160.0..200.0).contains(&u) && (v - c).abs() < 3.5;
            let speck = (130.0..133.0).contains(&u) && (80.0 - 20.0 - gap..80.0 - 17.0 - gap).contains(&v);
            arm || palm || finger(69.0) || finger(91.0) || speck
        })
    }

    #[test]
    fn reused_scratch_gives_the_features_of_fresh_buffers() {
        // Boxes that shrink and grow, with and without the search beyond the wrist, a frame
        // that fails in between: what a buffer held before must not show.
        let masks = [
            side_view(0.0, 0.0),
            hand(true),
            side_view(-8.0, 30.0),
            Mask::new(240, 160),
            hand(false),
            side_view(10.0, 50.0),
            side_view(0.0, 0.0),
        ];
        let cfg = FeatureConfig::default();
        let mut scratch = FeatureScratch::default();
        let mut beyond = 0;
        for (k, mask) in masks.iter().enumerate() {
            let fresh = features_from_mask(mask, &cfg);
            let reused = features_from_mask_with(mask, &cfg, &mut scratch);
            match (fresh, reused) {
                (Ok(a), Ok(b)) => {
                    assert_eq!(a, b, "mask {k}");
                    beyond += usize::from(a.palm.centre.x > 110.0 && a.forearm.is_some());
                }
                (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "mask {k}"),
                (a, b) => panic!("mask {k}: {a:?} against {b:?}"),
            }
        }
        assert!(!scratch.squared.is_empty() && !scratch.geodesic.is_empty(), "the search beyond the wrist never ran");
        assert!(beyond >= 3, "the palm was found beyond the wrist on {beyond} masks");
    }
}
