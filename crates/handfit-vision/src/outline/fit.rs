//! How well a state's whole model outline fits the silhouette ([`outline_fit`]).

use handfit_core::measurement::{Residuals, ScalarEntry};
use handfit_core::model::HandModel;
use std::sync::Arc;

use super::config::OutlineConfig;
use super::field::SilhouetteField;
use super::radii::measure_radii;
use super::residuals::OutlineResiduals;
use crate::error::{Result, VisionError};
use crate::mask::Mask;

/// How well state `x`'s model outline fits the silhouette of `field` (px²): the mean of the
/// squared distances, model to silhouette (every visible outline point) and silhouette to
/// model (every boundary point), without the one-sided selection and each truncated at
/// `gate` px. The link radii are measured from the silhouette across the state's links
/// ([`measure_radii`], calibrated at `width_scale`). Zero where model and silhouette agree;
/// a lost limb adds up to `gate²` per point it leaves unexplained. `None` where no point
/// could be measured. A model point farther from the silhouette than `field` reaches
/// ([`SilhouetteField::from_mask`]) is left out, so the field should reach well beyond
/// `gate`.
///
/// # Errors
/// [`VisionError::Core`] if `x` does not fit the model.
pub fn outline_fit(
    model: &HandModel,
    field: &Arc<SilhouetteField>,
    x: &[f64],
    width_scale: f64,
    gate: f64,
) -> Result<Option<f64>> {
    let config = OutlineConfig { one_sided: false, max_distance_px: f64::INFINITY, ..OutlineConfig::default() };
    let calibrated = OutlineResiduals::radii_of(model, x, width_scale)?;
    let radii = measure_radii(model, x, field, &calibrated)?;
    let res = OutlineResiduals::tapered(Arc::clone(field), radii, config);
    let mut out: Vec<ScalarEntry> = Vec::new();
    res.linearise_append(model, x, &mut out)
        .map_err(|source| VisionError::Core { context: "outline fit: the state does not fit the model", source })?;
    if out.is_empty() {
        return Ok(None);
    }
    let sum: f64 = out.iter().map(|e| (e.y - e.h).abs().min(gate).powi(2)).sum();
    Ok(Some(sum / out.len() as f64))
}

/// How far beyond its gate [`outline_fit`]'s field should find distances, as a multiple of
/// the gate: a model point farther from the silhouette than the field reaches is left out of
/// the fit rather than counted at the gate, so the field must reach past where a lost limb's
/// points lie (a finger's length beyond the silhouette, about three gates of 10 px on a
/// 320 × 240 hand).
pub const OUTLINE_FIT_REACH: f64 = 3.0;

/// [`outline_fit`] of state `x` on `mask`, its field built here (reaching
/// [`OUTLINE_FIT_REACH`] gates): for one state; several states of one frame share one
/// field with [`outline_fit`].
///
/// # Errors
/// As [`outline_fit`].
pub fn outline_fit_on_mask(
    model: &HandModel,
    mask: &Mask,
    x: &[f64],
    width_scale: f64,
    gate: f64,
) -> Result<Option<f64>> {
    let field =
        Arc::new(SilhouetteField::from_mask(mask, OutlineConfig::default().spacing_px, OUTLINE_FIT_REACH * gate));
    outline_fit(model, &field, x, width_scale, gate)
}
