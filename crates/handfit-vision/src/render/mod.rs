//! The model's silhouette for a state (DESIGN §8): the palm as the projected box, the
//! links as capsules, an optional forearm.
//!
//! Shapes, in image coordinates (px), from [`HandGeometry::from_state`]:
//! - **palm**: the convex hull of the box's 8 projected corners
//!   ([`HandGeometry::palm_corners`]);
//! - **link k of finger f** (k = 1..3): the capsule (all points within a radius of a
//!   segment) around the projected segment `p_f(k−1) → p_fk`, of width
//!   `s · widths[k−1] · width_scale`: [`FingerSpec::widths`] are px *at unit scale*, so
//!   they are multiplied by the weak-perspective scale `s = |q|²` like every other length
//!   of the model (or by a fixed scale, [`RenderConfig::held_scale`]). A fingertip's
//!   silhouette therefore ends half a width beyond `p_f3`;
//! - **forearm** (optional, [`ForearmConfig`]): a band from the wrist point `t` away from
//!   the knuckles (along the projected hand −x axis) to beyond the image frame, as wide at
//!   the wrist as a fraction of the palm's projected extent there and widening with
//!   distance, so the silhouette narrows at the wrist as a real one does.
//!
//! A pixel is foreground when its centre (i + 0.5, j + 0.5) lies in a shape (DESIGN §2).
//! Rasterisation is by rows: every shape is convex, so its intersection with a row is one
//! interval, computed in closed form and filled as a slice — no per-pixel tests, no
//! allocation beyond the shapes themselves (a handful of points).
//!
//! [`FingerSpec::widths`]: handfit_core::model::FingerSpec::widths
//! [`HandGeometry::from_state`]: handfit_core::geometry::HandGeometry::from_state
//! [`HandGeometry::palm_corners`]: handfit_core::geometry::HandGeometry::palm_corners

mod raster;
mod shapes;

pub use shapes::{Capsule, ConvexPolygon, HandShapes};

use handfit_core::model::HandModel;

use crate::error::{Result, VisionError};
use crate::mask::{Mask, PixelRect};

/// The forearm band of [`RenderConfig::forearm`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForearmConfig {
    /// Width at the wrist as a fraction of the palm's projected extent across the forearm
    /// direction at the wrist end of the box (default 0.75; below 1 the wrist is a narrowing).
    pub width_ratio: f64,
    /// Width gained per px of distance from the wrist (default 0.15).
    pub widening: f64,
}

impl Default for ForearmConfig {
    fn default() -> Self {
        Self { width_ratio: 0.75, widening: 0.15 }
    }
}

/// Settings of the renderer.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Draw a forearm from the wrist to beyond the image frame (default: none).
    pub forearm: Option<ForearmConfig>,
    /// Factor on every link width (default 1).
    pub width_scale: f64,
    /// The scale the links' widths are drawn at: `None` (the default) the state's own scale
    /// `s`, so a link is `s · widths[k−1] · width_scale` wide; `Some(s₀)` the fixed `s₀`
    /// whatever the state's scale, so that every state drawn with this config gives a link
    /// the same width in px (a search over states then cannot widen the links by enlarging
    /// the hand; the rough stage's [`WidthCalibration::Silhouette`](crate::rough::WidthCalibration::Silhouette)).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_scale: Option<f64>,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self { forearm: None, width_scale: 1.0, held_scale: None }
    }
}

impl RenderConfig {
    /// The default with a forearm ([`ForearmConfig::default`]).
    pub fn with_forearm() -> Self {
        Self { forearm: Some(ForearmConfig::default()), ..Self::default() }
    }

    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let check = |field: &'static str, value: f64, ok: bool, reason: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(VisionError::InvalidConfig { field, value: handfit_core::error::format_number(value), reason })
            }
        };
        check("width_scale", self.width_scale, self.width_scale.is_finite() && self.width_scale > 0.0, "must be > 0")?;
        if let Some(s) = self.held_scale {
            check("held_scale", s, s.is_finite() && s > 0.0, "must be > 0")?;
        }
        if let Some(f) = self.forearm {
            check(
                "forearm.width_ratio",
                f.width_ratio,
                f.width_ratio.is_finite() && f.width_ratio > 0.0,
                "must be > 0",
            )?;
            check("forearm.widening", f.widening, f.widening.is_finite() && f.widening >= 0.0, "must be >= 0")?;
        }
        Ok(())
    }
}

/// Renders the silhouette of state `x` of `model` into a new `width × height` mask, with
/// the default [`RenderConfig`] (no forearm). See the module docs for the shapes.
///
/// # Errors
/// [`VisionError::SizeLimit`] for a size above [`MAX_WIDTH`](crate::MAX_WIDTH) ×
/// [`MAX_HEIGHT`](crate::MAX_HEIGHT) (nothing is allocated); [`VisionError::Core`] if `x`
/// does not fit the model (wrong length, not finite).
pub fn render_silhouette(model: &HandModel, x: &[f64], width: u32, height: u32) -> Result<Mask> {
    render_silhouette_with(model, x, width, height, &RenderConfig::default())
}

/// [`render_silhouette`] with settings (e.g. a forearm).
///
/// # Errors
/// As [`render_silhouette`], and [`VisionError::InvalidConfig`] for a bad `config`.
pub fn render_silhouette_with(
    model: &HandModel,
    x: &[f64],
    width: u32,
    height: u32,
    config: &RenderConfig,
) -> Result<Mask> {
    crate::check_image_size("render_silhouette", width, height)?;
    let mut mask = Mask::new(width, height);
    render_into(&mut mask, model, x, config)?;
    Ok(mask)
}

/// Renders into a caller's mask (cleared first; its size is the image size), reusing its
/// buffer. Returns the rectangle that was drawn, `None` if the hand lies outside the image.
///
/// # Errors
/// As [`render_silhouette_with`]; the mask is left cleared on error.
pub fn render_into(mask: &mut Mask, model: &HandModel, x: &[f64], config: &RenderConfig) -> Result<Option<PixelRect>> {
    mask.data_mut().fill(false);
    let shapes = HandShapes::new(model, x, config)?;
    Ok(shapes.draw(mask))
}

#[cfg(test)]
mod tests;
