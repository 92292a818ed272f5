//! The outline measurement's settings ([`OutlineConfig`]) and which feature-record entries
//! enter the update beside it ([`RecordUse`]).

use crate::error::{Result, VisionError};

/// Which entries of the feature record enter the update beside the outline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordUse {
    /// The whole record (default).
    #[default]
    All,
    /// The wrist and the fingertips only (the features the paper finds reliably: the
    /// silhouette's convex ends and the wrist).
    WristAndTips,
    /// The outline alone.
    None,
}

/// Settings of the outline measurement ([`OutlineResiduals`](super::OutlineResiduals)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutlineConfig {
    /// Spacing of the samples along the model's outline and along the silhouette's boundary
    /// (px, default 4: a finger a dozen px wide gets several samples across its cap).
    pub spacing_px: f64,
    /// Std of a boundary position (px, default 1: the pixel grid's 1/√12 px and about a
    /// pixel of a real edge's irregularity).
    pub boundary_std_px: f64,
    /// Length along the outline over which the model's shape mismatch is shared (px,
    /// default 12, about a finger's width: a capsule's side differs from a tapering
    /// finger's by one smooth offset over such a stretch).
    pub correlation_px: f64,
    /// Residuals larger than this (px) are left out (default 10): beyond it the nearest
    /// boundary is seldom the same limb's, and the distance's linearisation has no basin.
    /// With [`predicted_windows`](Self::predicted_windows) it is the windows' floor.
    pub max_distance_px: f64,
    /// Include the data-to-model direction (default true).
    pub data_to_model: bool,
    /// The feature record's entries used beside the outline.
    pub record: RecordUse,
    /// Model-to-data residuals only where the model's outline lies outside the silhouette,
    /// and data-to-model residuals only where the boundary point faces the model's outline
    /// (default true). Where the model's outline lies inside the silhouette, the data's
    /// boundary there may be merged with a neighbouring finger's or hidden, and the signed
    /// distance measures the wrong edge; the data-to-model direction measures that case.
    pub one_sided: bool,
    /// Let the outline inform the shape (link lengths, palm size) as well as the pose
    /// (default true). With `false` each row keeps only its pose columns: the outline
    /// tracks the pose given the shape, and the shape is learnt from the record alone (the
    /// model's capsules and box differ from a real hand's outline by a mismatch that does
    /// not average out over frames).
    pub shape: bool,
    /// Measure each link's radius at both its ends from the silhouette across the predicted
    /// link ([`measure_radii`](super::measure_radii)): the outline's fingers then taper as the silhouette's do.
    /// With `false` (default) every link has the rough stage's calibrated width, one scale
    /// for the whole hand, and a tapering finger's cap lies beyond its tip by the taper.
    pub measured_radii: bool,
    /// Add to each residual's variance the second-order change of its model point over ±1σ
    /// of the prediction's finger angles (default false; [`OutlineResiduals::with_curvature`](super::OutlineResiduals::with_curvature)).
    /// Near a fold a link's outline moves with its length to first order and hardly with its
    /// flexion, so the linearised update takes a length change for what a flexion does; the
    /// added variance is what that first-order model leaves out.
    pub curvature: bool,
    /// Size each residual's window from the prediction (default false;
    /// [`OutlineResiduals::with_prediction`](super::OutlineResiduals::with_prediction)): a residual is kept while
    /// `|r| ≤ k · sqrt(σ_r² + g P̄ gᵀ)`, `g` its row and `P̄` the prediction's covariance, `k`
    /// the square root of the χ²₁ quantile of [`window_probability`](Self::window_probability),
    /// never below [`max_distance_px`](Self::max_distance_px) (where the prediction is tight
    /// the fixed gate's reason still holds) nor beyond
    /// [`window_cap_px`](Self::window_cap_px). Without a prediction the fixed gate.
    pub predicted_windows: bool,
    /// The probability of the χ²₁ window ([`predicted_windows`](Self::predicted_windows);
    /// default 0.997: `k` ≈ 2.97, three std).
    pub window_probability: f64,
    /// The largest window (px, default 20; [`predicted_windows`](Self::predicted_windows)):
    /// half the distance between two neighbouring fingers' knuckles of the two-finger
    /// model at the project's image scale (half of a 80 px palm's width). Beyond it a
    /// nearest-point match may be the neighbour's, and the linearisation has no basin.
    pub window_cap_px: f64,
    /// Silhouette the model leaves unexplained pulls the fingertips (default false): a
    /// boundary point beyond its window from every model outline point, outside the model,
    /// and past the knuckle line, is matched to the fingertip cap of the finger whose
    /// knuckle is nearest ([`OutlineResiduals`](super::OutlineResiduals)'s module docs, "Unexplained silhouette").
    pub unexplained_to_tips: bool,
}

impl Default for OutlineConfig {
    fn default() -> Self {
        Self {
            spacing_px: 4.0,
            boundary_std_px: 1.0,
            correlation_px: 12.0,
            max_distance_px: 10.0,
            data_to_model: true,
            record: RecordUse::All,
            one_sided: true,
            shape: true,
            measured_radii: false,
            curvature: false,
            predicted_windows: false,
            window_probability: 0.997,
            window_cap_px: 20.0,
            unexplained_to_tips: false,
        }
    }
}

impl OutlineConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(VisionError::InvalidConfig {
                    field,
                    value: handfit_core::error::format_number(v),
                    reason: "must be finite and > 0",
                })
            }
        };
        positive("observe.outline.spacing_px", self.spacing_px)?;
        positive("observe.outline.boundary_std_px", self.boundary_std_px)?;
        positive("observe.outline.correlation_px", self.correlation_px)?;
        positive("observe.outline.max_distance_px", self.max_distance_px)?;
        positive("observe.outline.window_cap_px", self.window_cap_px)?;
        if !(self.window_probability > 0.0 && self.window_probability < 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "observe.outline.window_probability",
                value: handfit_core::error::format_number(self.window_probability),
                reason: "must be in (0, 1)",
            });
        }
        if self.predicted_windows && self.window_cap_px < self.max_distance_px {
            return Err(VisionError::InvalidConfig {
                field: "observe.outline.window_cap_px",
                value: handfit_core::error::format_number(self.window_cap_px),
                reason: "must be at least max_distance_px (the windows' floor) with predicted_windows",
            });
        }
        if self.spacing_px < 0.5 {
            return Err(VisionError::InvalidConfig {
                field: "observe.outline.spacing_px",
                value: handfit_core::error::format_number(self.spacing_px),
                reason: "must be at least 0.5 (half a pixel; finer samples repeat the same pixels)",
            });
        }
        Ok(())
    }

    /// These settings for a hand `k` times the size in pixels
    /// ([`PipelineConfig::at_image_scale`](crate::pipeline::PipelineConfig::at_image_scale)):
    /// the spacing, boundary std, correlation length, gate and window cap × `k`.
    pub fn at_image_scale(&self, k: f64) -> Self {
        Self {
            spacing_px: self.spacing_px * k,
            boundary_std_px: self.boundary_std_px * k,
            correlation_px: self.correlation_px * k,
            max_distance_px: self.max_distance_px * k,
            window_cap_px: self.window_cap_px * k,
            ..*self
        }
    }

    /// How far from the boundary the silhouette's distance field must find distances (px):
    /// the largest window, [`window_cap_px`](Self::window_cap_px) with
    /// [`predicted_windows`](Self::predicted_windows), else
    /// [`max_distance_px`](Self::max_distance_px).
    pub fn field_reach_px(&self) -> f64 {
        if self.predicted_windows {
            self.window_cap_px.max(self.max_distance_px)
        } else {
            self.max_distance_px
        }
    }

    /// Each residual's std: the boundary std inflated for correlated neighbours and for the
    /// two directions measuring the same boundary (see the module docs).
    pub fn residual_std(&self) -> f64 {
        let correlated = (self.correlation_px / self.spacing_px).max(1.0);
        let directions = if self.data_to_model { 2.0 } else { 1.0 };
        self.boundary_std_px * (correlated * directions).sqrt()
    }
}
