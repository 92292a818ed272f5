//! Consistency against a known truth (simulations): the NEES of the scale and the lengths.

use nalgebra::{DMatrix, DVector};

use super::Estimate;
use crate::error::{CoreError, Result};

impl Estimate {
    /// Normalised estimation error squared of (scale `s = |q|²`, every absolute length)
    /// against the true state `truth`: `eᵀ C⁻¹ e` with `C = J P Jᵀ`, J the first-order map from
    /// the state to those `1 + n` quantities (n shape entries). χ² with `1 + n` degrees of
    /// freedom for a consistent belief. With the scale fixed its variance is tiny and
    /// the scale's error, near zero, adds little.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] for a `truth` of the wrong size;
    /// [`CoreError::Numerical`] if `C` is not positive definite.
    pub fn scale_length_nees(&self, truth: &DVector<f64>) -> Result<f64> {
        let l = self.layout;
        let d = l.dim();
        if truth.len() != d {
            return Err(CoreError::dim("true state", d, truth.len()));
        }
        let k = 1 + l.shape_dim();
        let mut j = DMatrix::<f64>::zeros(k, d);
        let mut e = DVector::<f64>::zeros(k);
        let s_true: f64 = l.quaternion().map(|i| truth[i] * truth[i]).sum();
        for i in l.quaternion() {
            j[(0, i)] = 2.0 * self.mean[i];
        }
        e[0] = self.scale - s_true;
        for (a, i) in l.shape().enumerate() {
            j[(a + 1, i)] = 1.0;
            e[a + 1] = self.mean[i] - truth[i];
        }
        let c = &j * &self.cov * j.transpose();
        let chol = c.cholesky().ok_or_else(|| CoreError::Numerical {
            stage: "scale and length NEES".into(),
            reason: "their covariance is not positive definite".into(),
        })?;
        Ok(e.dot(&chol.solve(&e)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::HandModel;
    use crate::tracker::estimate::scale_quantities;

    #[test]
    fn nees_is_the_squared_error_over_the_variance_for_a_diagonal_belief() {
        let model = HandModel::two_finger();
        let l = model.layout();
        let d = l.dim();
        let mut mean = DVector::zeros(d);
        mean[l.q(0)] = 1.0;
        for i in l.shape() {
            mean[i] = 40.0;
        }
        let mut cov = DMatrix::identity(d, d) * 0.01;
        for i in l.shape() {
            cov[(i, i)] = 4.0;
        }
        let (scale, scale_std, scale_free) = scale_quantities(&l, &mean, &cov);
        let est = Estimate {
            frame: 0,
            layout: l,
            mean: mean.clone(),
            cov,
            scale,
            scale_std,
            scale_free,
            hypotheses: Vec::new(),
            diagnostics: Default::default(),
        };
        let mut truth = mean.clone();
        truth[l.r(0, 3)] += 2.0; // one std
        truth[l.q(0)] = 1.1f64.sqrt(); // s = 1.1: 0.1 off with std 2·0.1 = 0.2
        let nees = est.scale_length_nees(&truth).expect("positive definite");
        assert!((nees - (1.0 + 0.25)).abs() < 1e-12, "{nees}");
        assert!(est.scale_length_nees(&DVector::zeros(3)).is_err());
    }
}
