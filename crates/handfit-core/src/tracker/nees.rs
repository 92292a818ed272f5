//! Consistency against a known truth (simulations): the NEES of the scale and the lengths,
//! and the NEES of a fixed-scale belief over its tangent space and, in [`error_state`], with
//! its rotation (and its rotation's rate) as an error-state filter takes them.

mod error_state;

use nalgebra::{DMatrix, DVector};

use super::Estimate;
use crate::error::{CoreError, Result};
use crate::layout::StateLayout;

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
        mapped_nees(&j, &self.cov, &e, "scale and length NEES", "their covariance is not positive definite")
    }

    /// Normalised estimation error squared of a fixed-scale belief
    /// ([`TrackerConfig::fixed_scale`](super::TrackerConfig::fixed_scale)) against the true
    /// state `truth`, over the belief's tangent space: χ² with `d − 2` degrees of freedom
    /// (d = [`StateLayout::dim`]) for a consistent belief.
    ///
    /// With the scale fixed, the mean and the truth both satisfy `|q|² = s₀` and `q·q̇ = 0`,
    /// so the state lives on a manifold of dimension `d − 2` and the error, to first order,
    /// in its tangent space at the mean: the subspace orthogonal to the two conditions'
    /// gradients `(q, 0)` and `(q̇, q)` (over the q and q̇ entries). Along the two normal
    /// directions the belief holds only a placeholder variance
    /// ([`FIXED_SCALE_REL_STD`](super::FIXED_SCALE_REL_STD)) and the error is second order
    /// (`|e_t|²/(2√s₀)` in q, `e_t` the tangential error), so the full NEES there measures
    /// the placeholder, not the belief. With `B` an orthonormal basis of the tangent space
    /// this is `(Bᵀe)ᵀ (Bᵀ P B)⁻¹ (Bᵀe)`, `e = mean − truth`: an error along the normals alone
    /// gives 0. With the scale free the two directions are degrees of freedom and the full
    /// NEES is the figure.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] for a `truth` of the wrong size;
    /// [`CoreError::Numerical`] if the mean's quaternion is zero or `Bᵀ P B` is not positive
    /// definite.
    pub fn fixed_scale_tangent_nees(&self, truth: &DVector<f64>) -> Result<f64> {
        let d = self.layout.dim();
        if truth.len() != d {
            return Err(CoreError::dim("true state", d, truth.len()));
        }
        let bt = fixed_scale_tangent_basis(&self.layout, &self.mean)?.transpose();
        let e = &bt * (&self.mean - truth);
        mapped_nees(
            &bt,
            &self.cov,
            &e,
            "tangent NEES",
            "the covariance over the tangent space is not positive definite",
        )
    }
}

/// `eᵀ (J P Jᵀ)⁻¹ e`, the NEES of the error `e` of the quantities `J x` (first order) under the
/// belief's covariance `cov`.
///
/// # Errors
/// [`CoreError::Numerical`] with `stage` and `reason` if `J P Jᵀ` is not positive definite.
fn mapped_nees(j: &DMatrix<f64>, cov: &DMatrix<f64>, e: &DVector<f64>, stage: &str, reason: &str) -> Result<f64> {
    let c = j * cov * j.transpose();
    let chol = c.cholesky().ok_or_else(|| CoreError::Numerical { stage: stage.into(), reason: reason.into() })?;
    Ok(e.dot(&chol.solve(e)))
}

/// An orthonormal basis (`d × (d − 2)`, columns) of the subspace orthogonal to the gradients
/// of `|q|²` and `q·q̇` at `mean`, `(q, 0)` and `(q̇, q)` over the q and q̇ entries (the
/// second made orthogonal to the first, so the two conditions need not hold exactly).
fn fixed_scale_tangent_basis(l: &StateLayout, mean: &DVector<f64>) -> Result<DMatrix<f64>> {
    let d = l.dim();
    let mut g1 = DVector::<f64>::zeros(d);
    let mut g2 = DVector::<f64>::zeros(d);
    for i in l.quaternion() {
        g1[i] = mean[i];
        g2[i] = mean[l.vel(i)];
        g2[l.vel(i)] = mean[i];
    }
    let n1 = g1.norm();
    if !(n1 > 0.0 && n1.is_finite()) {
        return Err(CoreError::Numerical {
            stage: "tangent NEES".into(),
            reason: "the mean's quaternion is zero or not finite".into(),
        });
    }
    g1 /= n1;
    // (q̇, q) − its part along (q, 0) keeps the q̇ half, which is q ≠ 0: never zero.
    g2 -= &g1 * g1.dot(&g2);
    g2 /= g2.norm();
    let proj = DMatrix::<f64>::identity(d, d) - &g1 * g1.transpose() - &g2 * g2.transpose();
    // The projector's eigenvalues are 1 (the tangent space) and 0 (the two normals).
    let eig = proj.symmetric_eigen();
    let keep: Vec<usize> = (0..d).filter(|&i| eig.eigenvalues[i] > 0.5).collect();
    Ok(eig.eigenvectors.select_columns(&keep))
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
        let est = estimate(mean.clone(), cov);
        let mut truth = mean.clone();
        truth[l.r(0, 3)] += 2.0; // one std
        truth[l.q(0)] = 1.1f64.sqrt(); // s = 1.1: 0.1 off with std 2·0.1 = 0.2
        let nees = est.scale_length_nees(&truth).expect("positive definite");
        assert!((nees - (1.0 + 0.25)).abs() < 1e-12, "{nees}");
        assert!(est.scale_length_nees(&DVector::zeros(3)).is_err());
    }

    /// An estimate of the two-finger model with `mean` and `cov`.
    pub(super) fn estimate(mean: DVector<f64>, cov: DMatrix<f64>) -> Estimate {
        let l = HandModel::two_finger().layout();
        let (scale, scale_std, scale_free) = scale_quantities(&l, &mean, &cov);
        Estimate {
            frame: 0,
            layout: l,
            mean,
            cov,
            scale,
            scale_std,
            scale_free,
            hypotheses: Vec::new(),
            diagnostics: Default::default(),
        }
    }

    #[test]
    fn the_tangent_nees_ignores_the_fixed_scale_normals_and_is_the_tangent_blocks_nees() {
        let l = HandModel::two_finger().layout();
        let d = l.dim();
        // A mean on |q|² = s₀ = 1.3 with a tangential q̇ (q·q̇ = 0) and every other entry set.
        let s0 = 1.3f64;
        let dir = [0.5, -0.3, 0.7, 0.4];
        let n = dir.iter().map(|v: &f64| v * v).sum::<f64>().sqrt();
        let q: Vec<f64> = dir.iter().map(|v| v / n * s0.sqrt()).collect();
        let qd = [0.02, 0.05, -0.01, 0.0];
        let along = (0..4).map(|a| q[a] * qd[a]).sum::<f64>() / s0;
        let mut mean = DVector::from_fn(d, |i, _| 0.1 + 0.01 * i as f64);
        for (a, i) in l.quaternion().enumerate() {
            mean[i] = q[a];
            mean[l.vel(i)] = qd[a] - along * q[a];
        }
        // The two normals, the gradients of |q|² and q·q̇ by central differences, and an
        // orthonormal basis of the rest built apart from the function's (the QR of
        // [n₁ n₂ I]: its first two columns span the normals).
        let conditions = |x: &DVector<f64>| {
            let q = l.quaternion();
            (q.clone().map(|i| x[i] * x[i]).sum::<f64>(), q.map(|i| x[i] * x[l.vel(i)]).sum::<f64>())
        };
        let (mut n1, mut n2) = (DVector::<f64>::zeros(d), DVector::<f64>::zeros(d));
        for i in 0..d {
            let (mut up, mut down) = (mean.clone(), mean.clone());
            up[i] += 1e-6;
            down[i] -= 1e-6;
            let ((a1, a2), (b1, b2)) = (conditions(&up), conditions(&down));
            n1[i] = (a1 - b1) / 2e-6;
            n2[i] = (a2 - b2) / 2e-6;
        }
        let (n1, n2) = (n1.normalize(), n2.normalize());
        assert!(n1.dot(&n2).abs() < 1e-9);
        let mut m = DMatrix::<f64>::zeros(d, d + 2);
        m.set_column(0, &n1);
        m.set_column(1, &n2);
        m.view_mut((0, 2), (d, d)).fill_with_identity();
        let qr = m.qr().q();
        let b = qr.columns(2, d - 2).into_owned();
        // A correlated tangent block C and the placeholder variance along the normals.
        let a = DMatrix::<f64>::from_fn(d - 2, d - 2, |i, j| ((i * 7 + j * 3) as f64).sin() * 0.3);
        let c = &a * a.transpose() + DMatrix::<f64>::identity(d - 2, d - 2) * 0.05;
        let placeholder = 1e-8;
        let cov = &b * &c * b.transpose() + (&n1 * n1.transpose() + &n2 * n2.transpose()) * placeholder;
        let est = estimate(mean.clone(), cov);

        let z = DVector::<f64>::from_fn(d - 2, |i, _| ((i * 5 + 1) as f64).cos() * 0.4);
        let expected = z.dot(&c.clone().cholesky().expect("positive definite").solve(&z));
        let normal = &n1 * 3e-3 + &n2 * 2e-3; // 30 and 20 placeholder stds
        for radial in [0.0, 1.0] {
            let truth = &mean - (&b * &z + &normal * radial);
            let nees = est.fixed_scale_tangent_nees(&truth).expect("positive definite");
            assert!((nees - expected).abs() < 1e-8 * expected, "{nees} against {expected}");
        }
        // An error along the normals alone: 0, where the full NEES counts it (about 1300).
        let truth = &mean - &normal;
        let nees = est.fixed_scale_tangent_nees(&truth).expect("positive definite");
        assert!(nees.abs() < 1e-9, "{nees}");
        let e = &mean - &truth;
        let full = e.dot(&est.cov.clone().cholesky().expect("positive definite").solve(&e));
        assert!(full > 1e3, "{full}");

        assert!(est.fixed_scale_tangent_nees(&DVector::zeros(3)).is_err());
        let mut zero_q = mean.clone();
        for i in l.quaternion() {
            zero_q[i] = 0.0;
        }
        assert!(estimate(zero_q, est.cov.clone()).fixed_scale_tangent_nees(&mean).is_err());
    }
}
