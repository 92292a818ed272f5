//! The single-image part of the pipeline: a mask and a prediction to an observation record.

use handfit_core::model::HandModel;
use handfit_core::observation::{Observation, PointObs};
use handfit_core::tracker::ObsNoise;
use nalgebra::{DMatrix, DVector};

use super::ObserveConfig;
use crate::assemble::observation_from_features;
use crate::error::{Result, VisionError};
use crate::features::{features_from_mask, Features};
use crate::guided::{gate_observation, observation_guided, SearchCentre};
use crate::mask::Mask;
use crate::rough::{rough_pose, RoughResult, RoughWorkspace};

/// The record of the features and the rough stage's result, measured as `config` says
/// (the feature path, or guided along the prediction N(`mean`, `cov`)), then gated.
#[allow(clippy::too_many_arguments)] // the two call sites pass distinct roles
pub(super) fn measure(
    mask: &Mask,
    features: &Features,
    model: &HandModel,
    rough: &RoughResult,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    config: &ObserveConfig,
    noise: &ObsNoise,
) -> Result<Observation> {
    let mut obs = observation_from_features(mask, features, model, rough, &config.assemble)?;
    if let Some(g) = &config.guided {
        let centre = match g.centre {
            SearchCentre::Prediction => mean,
            SearchCentre::Rough => &rough.best().state,
        };
        obs = observation_guided(mask, model, centre, cov, rough.width_scale, &obs, g)?;
    }
    if let Some(p) = config.gate_probability {
        obs = gate_observation(model, mean, cov, &obs, noise, p)?.0;
    }
    if let Some(std) = config.anchor_std_px {
        let a = handfit_core::measurement::project(model, rough.best().state.as_slice())
            .map_err(|source| VisionError::Core { context: "anchor: projection of the rough match", source })?;
        let soft = |p: Option<PointObs>| p.map(|p| PointObs { std: Some(std), ..p });
        if obs.wrist.is_none() {
            obs.wrist = soft(a.wrist);
        }
        if obs.joints.is_empty() {
            obs.joints = vec![[None; 4]; model.finger_count()];
        }
        for (f, js) in a.joints.iter().enumerate() {
            for j in 0..4 {
                if obs.joints[f][j].is_none() {
                    obs.joints[f][j] = soft(js[j]);
                }
            }
        }
    }
    Ok(obs)
}

/// The observation record of one silhouette, given the tracker's prediction.
///
/// `prediction_mean` / `prediction_cov` are the full-state prediction (after predict and
/// truncate; for a first frame, the prior). Returns the record and the rough stage's
/// result (candidates, correspondence).
///
/// # Errors
/// The errors of [`features_from_mask`], [`rough_pose`] and [`observation_from_features`].
pub fn observe(
    mask: &Mask,
    model: &HandModel,
    prediction_mean: &DVector<f64>,
    prediction_cov: &DMatrix<f64>,
    config: &ObserveConfig,
) -> Result<(Observation, RoughResult)> {
    let features = features_from_mask(mask, &config.features)?;
    let mut ws = RoughWorkspace::default();
    let rough = rough_pose(mask, &features, model, prediction_mean, prediction_cov, &config.rough, &mut ws)?;
    let obs = measure(mask, &features, model, &rough, prediction_mean, prediction_cov, config, &ObsNoise::default())?;
    Ok((obs, rough))
}
