//! How well a state's model outline fits a silhouette, shared by the `outline_at_truth` and
//! `fit_selection` examples.

use handfit::core::measurement::{Residuals, ScalarEntry};
use handfit::core::model::HandModel;
use handfit::vision::outline::{measure_radii, OutlineConfig, OutlineResiduals, SilhouetteField};
use handfit::vision::Mask;
use std::sync::Arc;

/// The outline's fit of state `x` to `mask`: the mean of the squared distances, model to
/// silhouette and silhouette to model, without the one-sided selection (every visible
/// model outline point, every boundary point), each distance truncated at `gate` px; the
/// link radii measured from the silhouette across the state's links, calibrated at
/// `width_scale` (px²).
pub fn outline_fit(
    model: &HandModel,
    mask: &Mask,
    x: &[f64],
    width_scale: f64,
    gate: f64,
) -> Result<f64, Box<dyn std::error::Error>> {
    let config = OutlineConfig { one_sided: false, max_distance_px: 1e9, ..OutlineConfig::default() };
    let field = Arc::new(SilhouetteField::from_mask(mask, config.spacing_px, 3.0 * gate));
    let calibrated = OutlineResiduals::radii_of(model, x, width_scale)?;
    let radii = measure_radii(model, x, &field, &calibrated)?;
    let res = OutlineResiduals::tapered(Arc::clone(&field), radii, config);
    let mut out: Vec<ScalarEntry> = Vec::new();
    res.linearise_append(model, x, &mut out)?;
    let n = out.len().max(1) as f64;
    Ok(out.iter().map(|e| (e.y - e.h).abs().min(gate).powi(2)).sum::<f64>() / n)
}
