//! [`AssembleConfig`]: the observation assembly's settings.

use crate::error::{Result, VisionError};

/// Settings of [`observation_from_features`](super::observation_from_features).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssembleConfig {
    /// Shortest segment fitted, after trimming, px (default 6).
    pub min_segment_px: f64,
    /// Trimmed from each end of a segment, × its width (default 0.5).
    pub joint_margin: f64,
    /// Fewest chords per px of trimmed segment (default 0.5).
    pub min_chord_density: f64,
    /// A segment is fitted only where the best candidate's link is clear of its other
    /// fingers and its palm by this much, px (default 1.5): where they overlap in the image
    /// the chords cross both.
    pub occlusion_clearance_px: f64,
    /// Largest angle between a fitted segment axis and the candidate's, rad (default 25°).
    pub max_axis_deviation: f64,
    /// A fitted segment is kept only if the chords across it are this range × its width…
    pub limb_width_range: [f64; 2],
    /// …at this fraction of the px along it at least (default 0.7; range default [0.6, 1.5]).
    pub limb_support: f64,
    /// Factor on the fits' standard deviations (default 1.5: chord midpoints of one
    /// outline are not independent).
    pub sigma_factor: f64,
    /// Floor of a point's std, px (default 0.5).
    pub position_floor_px: f64,
    /// Floor of a line angle's std, rad (default 0.005).
    pub angle_floor: f64,
    /// Floor of a line offset's std, px (default 0.5).
    pub offset_floor_px: f64,
    /// Relative std of the half width taken off a fingertip (default 0.15: real caps are
    /// not exact half discs).
    pub cap_uncertainty: f64,
    /// Std of a wrist found at the forearm narrowing, px (default 1.5).
    pub wrist_std_px: f64,
    /// Fraction of the candidate's narrowing-to-wrist correction applied (default 0). The
    /// correction comes from the tracker's own belief (the prediction's palm slant): applied
    /// in full, an error in that belief moves the wrist observation with it, which then
    /// confirms the belief (`docs/findings/settings.md`). By default the silhouette's
    /// narrowing is reported as it is and the correction only widens its std.
    pub wrist_correction: f64,
    /// Std added per px of the candidate's correction (default 1: the narrowing reported
    /// uncorrected lies about the whole correction off `t`, always toward the forearm; 0.5
    /// claimed too little, `docs/findings/settings.md`).
    pub wrist_correction_uncertainty: f64,
    /// Largest narrowing-to-wrist correction, × the wrist's width; a larger one leaves the
    /// wrist out (default 0.2).
    pub wrist_correction_cap: f64,
    /// Std of a wrist placed at the border cut, px; `None` leaves it out (default 6).
    pub border_cut_wrist_std_px: Option<f64>,
    /// Std of the no-forearm fallback wrist, px; `None` leaves it out (default).
    pub fallback_wrist_std_px: Option<f64>,
    /// A palm line is kept within this angle of the candidate's edge, rad (default 20°)…
    pub palm_line_gate: f64,
    /// …and fitted to the contour points within this distance of the candidate's
    /// outline, px (default 6).
    pub palm_line_gate_px: f64,
    /// A palm line is kept only if one of the features' palm edges (found without the
    /// model) lies within this angle of it, rad (default 10°)…
    pub palm_line_agreement: f64,
    /// …with both its ends within this distance of it, px (default 5).
    pub palm_line_agreement_px: f64,
    /// Relative std of the outline-to-mid-plane correction of the palm lines (default 0.3).
    pub palm_correction_uncertainty: f64,
    /// Segment axes of a finger the correspondence matched to no protrusion (curled, seen
    /// end-on, merged with a neighbour) are fitted along the best candidate's links when
    /// its IoU with the silhouette is at least this (default 0.85); `None`: never. Each
    /// axis still has to pass the limb, deviation and occlusion checks; such a finger
    /// gives no fingertip (no protrusion shows where it ends).
    pub unmatched_finger_min_iou: Option<f64>,
    /// Report each fitted line's α–ρ covariance (`LineObs::cov_alpha_rho`), so the tracker
    /// uses the offset at the segment rather than at the image origin (default false). One
    /// sweep measured it better and worse by turns, within the rounding spread
    /// (`docs/findings/settings.md`); off until a larger sweep settles it.
    pub line_covariance: bool,
}

impl Default for AssembleConfig {
    fn default() -> Self {
        Self {
            min_segment_px: 6.0,
            joint_margin: 0.5,
            min_chord_density: 0.5,
            occlusion_clearance_px: 1.5,
            max_axis_deviation: 25f64.to_radians(),
            limb_width_range: [0.6, 1.5],
            limb_support: 0.7,
            sigma_factor: 1.5,
            position_floor_px: 0.5,
            angle_floor: 0.005,
            offset_floor_px: 0.5,
            cap_uncertainty: 0.15,
            wrist_std_px: 1.5,
            wrist_correction: 0.0,
            wrist_correction_uncertainty: 1.0,
            wrist_correction_cap: 0.2,
            border_cut_wrist_std_px: Some(6.0),
            fallback_wrist_std_px: None,
            palm_line_gate: 20f64.to_radians(),
            palm_line_gate_px: 6.0,
            palm_line_agreement: 10f64.to_radians(),
            palm_line_agreement_px: 5.0,
            palm_correction_uncertainty: 0.3,
            unmatched_finger_min_iou: Some(0.85),
            line_covariance: false,
        }
    }
}

impl AssembleConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let non_negative = [
            ("min_segment_px", self.min_segment_px),
            ("joint_margin", self.joint_margin),
            ("min_chord_density", self.min_chord_density),
            ("occlusion_clearance_px", self.occlusion_clearance_px),
            ("max_axis_deviation", self.max_axis_deviation),
            ("limb_support", self.limb_support),
            ("cap_uncertainty", self.cap_uncertainty),
            ("wrist_correction", self.wrist_correction),
            ("wrist_correction_uncertainty", self.wrist_correction_uncertainty),
            ("wrist_correction_cap", self.wrist_correction_cap),
            ("palm_line_gate", self.palm_line_gate),
            ("palm_line_gate_px", self.palm_line_gate_px),
            ("palm_correction_uncertainty", self.palm_correction_uncertainty),
            ("palm_line_agreement", self.palm_line_agreement),
            ("palm_line_agreement_px", self.palm_line_agreement_px),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(VisionError::InvalidConfig {
                    field,
                    value: handfit_core::error::format_number(v),
                    reason: "must be finite and >= 0",
                });
            }
        }
        if let Some(iou) = self.unmatched_finger_min_iou {
            if !(0.0..=1.0).contains(&iou) {
                return Err(VisionError::InvalidConfig {
                    field: "unmatched_finger_min_iou",
                    value: handfit_core::error::format_number(iou),
                    reason: "an IoU must be in [0, 1]",
                });
            }
        }
        let [lo, hi] = self.limb_width_range;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo < hi) {
            return Err(VisionError::InvalidConfig {
                field: "limb_width_range",
                value: format!(
                    "[{}, {}]",
                    handfit_core::error::format_number(lo),
                    handfit_core::error::format_number(hi)
                ),
                reason: "need 0 <= low < high, finite",
            });
        }
        let positive = [
            ("sigma_factor", Some(self.sigma_factor)),
            ("position_floor_px", Some(self.position_floor_px)),
            ("angle_floor", Some(self.angle_floor)),
            ("offset_floor_px", Some(self.offset_floor_px)),
            ("wrist_std_px", Some(self.wrist_std_px)),
            ("border_cut_wrist_std_px", self.border_cut_wrist_std_px),
            ("fallback_wrist_std_px", self.fallback_wrist_std_px),
        ];
        for (field, v) in positive {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(VisionError::InvalidConfig {
                        field,
                        value: handfit_core::error::format_number(v),
                        reason: "must be finite and > 0",
                    });
                }
            }
        }
        Ok(())
    }
}
