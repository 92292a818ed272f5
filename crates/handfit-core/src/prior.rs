//! The rough initial belief (paper §6–7): every shape entry at the centre of its
//! constrained range, the pose from a first guess (the rough stage's, or a simulated
//! frame's). The vision pipeline, the CLI and the simulated experiments all start from it.

use nalgebra::{DMatrix, DVector};

use crate::constraints::ConstraintSet;
use crate::error::{CoreError, Result};
use crate::gaussian::Gaussian;
use crate::model::HandModel;

/// A rough prior (paper §6–7): shape at the centre of each constrained range with std =
/// range/4 (entries without both bounds: `fallback` mean and std 25 %), pose from `pose`
/// (e.g. the first frame's rough stage) with the given stds, velocities 0.
pub struct RoughPrior {
    /// Std of tx, ty (px).
    pub translation_std: f64,
    /// Std of each quaternion component.
    pub quaternion_std: f64,
    /// Std of each joint angle (rad).
    pub angle_std: f64,
    /// Std of translation velocity (px/frame).
    pub translation_velocity_std: f64,
    /// Std of quaternion velocity (1/frame).
    pub quaternion_velocity_std: f64,
    /// Std of angle velocity (rad/frame).
    pub angle_velocity_std: f64,
}

impl Default for RoughPrior {
    fn default() -> Self {
        RoughPrior {
            translation_std: 3.0,
            quaternion_std: 0.03,
            angle_std: 5f64.to_radians(),
            translation_velocity_std: 1.0,
            quaternion_velocity_std: 0.005,
            angle_velocity_std: 2f64.to_radians(),
        }
    }
}

impl RoughPrior {
    /// Checks that every std is positive and finite (a negative, zero or NaN one makes the
    /// prior's covariance singular or NaN).
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        crate::error::check_positive(&[
            ("rough_prior.translation_std", self.translation_std),
            ("rough_prior.quaternion_std", self.quaternion_std),
            ("rough_prior.angle_std", self.angle_std),
            ("rough_prior.translation_velocity_std", self.translation_velocity_std),
            ("rough_prior.quaternion_velocity_std", self.quaternion_velocity_std),
            ("rough_prior.angle_velocity_std", self.angle_velocity_std),
        ])
    }

    /// Mean and diagonal covariance around pose `pose` (full state; its velocity and shape
    /// parts are ignored) with the shape prior from `constraints`.
    pub fn build(
        &self,
        model: &HandModel,
        constraints: &ConstraintSet,
        pose: &[f64],
        fallback_shape: &[f64],
    ) -> Result<Gaussian> {
        self.validate()?;
        let l = model.layout();
        let d = l.dim();
        if pose.len() != d {
            return Err(CoreError::dim("prior pose state", d, pose.len()));
        }
        if fallback_shape.len() != l.shape_dim() {
            return Err(CoreError::dim("fallback shape", l.shape_dim(), fallback_shape.len()));
        }
        let mut mean = DVector::zeros(d);
        let mut var = DVector::zeros(d);
        for i in l.pose() {
            mean[i] = pose[i];
            let s = match l.kind(i) {
                Some(crate::layout::EntryKind::Translation) => (self.translation_std, self.translation_velocity_std),
                Some(crate::layout::EntryKind::Quaternion) => (self.quaternion_std, self.quaternion_velocity_std),
                _ => (self.angle_std, self.angle_velocity_std),
            };
            var[i] = s.0 * s.0;
            var[l.vel(i)] = s.1 * s.1;
        }
        for (k, i) in l.shape().enumerate() {
            let (lo, hi) = constraints.entry_bounds(i);
            if lo.is_finite() && hi.is_finite() {
                mean[i] = 0.5 * (lo + hi);
                var[i] = ((hi - lo) / 4.0).powi(2);
            } else {
                mean[i] = fallback_shape[k];
                var[i] = (0.25 * fallback_shape[k]).powi(2);
            }
        }
        Ok(Gaussian::new(mean, DMatrix::from_diagonal(&var)))
    }
}
