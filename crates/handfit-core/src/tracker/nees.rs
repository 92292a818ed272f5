//! Consistency against a known truth (simulations): the NEES of the scale and the lengths,
//! and the NEES of a fixed-scale belief over its tangent space and with its rotation as a
//! 3-D error.

use nalgebra::{DMatrix, DVector, Matrix3x4, Matrix4, Quaternion, UnitQuaternion, Vector4};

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

    /// Normalised estimation error squared of a fixed-scale belief against the true state
    /// `truth` with the rotation taken as an error-state filter takes it: a 3-D rotation
    /// error in place of the quaternion's four entries, every other entry as it is (χ² with
    /// `d − 1` degrees of freedom for a consistent belief, d = [`StateLayout::dim`]).
    ///
    /// The quaternion `q` holds the rotation `q/|q|` and the scale `|q|²`. With the scale
    /// fixed both the mean and the truth have `|q|² = s₀`, so their 4-D difference has a
    /// component along `q/|q|` that is second order in the rotation error and that the
    /// belief holds only a placeholder variance for
    /// ([`FIXED_SCALE_REL_STD`](super::FIXED_SCALE_REL_STD)): the full NEES counts it in
    /// placeholder stds, and a truth given as `−q` (the same rotation) is 2√s₀ away. Here
    /// the rotation error is `Log(q̂ₘ⁻¹ ⊗ q̂ₜ)` (unit quaternions, the sign chosen with a
    /// non-negative scalar part: the angle-axis vector of the truth's rotation in the mean's
    /// frame), and its covariance is `J P_q Jᵀ` with J the chart's first-order map at the
    /// mean, `2 · vec(q̂ₘ⁻¹ ⊗ ·) · (I − uuᵀ)/|q|` (u = q̂ₘ): the radial direction is in
    /// its null space. The cross covariances with every other entry go through the same J.
    ///
    /// Unlike [`fixed_scale_tangent_nees`](Self::fixed_scale_tangent_nees) this keeps the
    /// velocity block whole, so the second fixed-scale condition's normal `(q̇, q)`, which
    /// lies mostly along the velocity's radial direction, stays in (its error is second order
    /// too). With the scale free the radial direction is the scale and
    /// [`scale_length_nees`](Self::scale_length_nees) or the full NEES is the figure.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] for a `truth` of the wrong size;
    /// [`CoreError::Numerical`] if the mean's or the truth's quaternion is zero or not
    /// finite, or the mapped covariance is not positive definite.
    pub fn rotation_error_state_nees(&self, truth: &DVector<f64>) -> Result<f64> {
        let l = self.layout;
        let d = l.dim();
        if truth.len() != d {
            return Err(CoreError::dim("true state", d, truth.len()));
        }
        let unit = |x: &DVector<f64>, what: &str| -> Result<(Quaternion<f64>, f64)> {
            let q = Quaternion::new(x[l.q(0)], x[l.q(1)], x[l.q(2)], x[l.q(3)]);
            let n = q.norm();
            if n > 0.0 && n.is_finite() {
                Ok((q / n, n))
            } else {
                Err(CoreError::Numerical {
                    stage: "rotation error-state NEES".into(),
                    reason: format!("the {what}'s quaternion is zero or not finite"),
                })
            }
        };
        let (um, norm) = unit(&self.mean, "mean")?;
        let (ut, _) = unit(truth, "truth")?;
        let inv = um.conjugate();
        // The truth's rotation in the mean's frame as an angle-axis vector: nalgebra's
        // `scaled_axis` takes the hemisphere w ≥ 0 (q and −q are one rotation).
        let log = UnitQuaternion::new_unchecked(inv * ut).scaled_axis();
        // The chart's Jacobian at the mean: 2 · vec(q̂ₘ⁻¹ ⊗ x) over x = (I − uuᵀ) δq / |q|.
        let u = Vector4::new(um.w, um.i, um.j, um.k);
        let radial_free = (Matrix4::identity() - u * u.transpose()) / norm;
        let mut left = Matrix3x4::zeros();
        for a in 0..4 {
            let mut basis = Vector4::zeros();
            basis[a] = 1.0;
            let (w, i, j, k) = (basis[0], basis[1], basis[2], basis[3]);
            left.set_column(a, &((inv * Quaternion::new(w, i, j, k)).imag() * 2.0));
        }
        let jq = left * radial_free;
        let quaternion = l.quaternion();
        let others: Vec<usize> = (0..d).filter(|i| !quaternion.contains(i)).collect();
        let mut jac = DMatrix::<f64>::zeros(d - 1, d);
        let mut e = DVector::<f64>::zeros(d - 1);
        for r in 0..3 {
            for (a, i) in quaternion.clone().enumerate() {
                jac[(r, i)] = jq[(r, a)];
            }
            // mean − truth in the chart centred on the mean: 0 − Log(q̂ₘ⁻¹ ⊗ q̂ₜ).
            e[r] = -log[r];
        }
        for (k, &i) in others.iter().enumerate() {
            jac[(3 + k, i)] = 1.0;
            e[3 + k] = self.mean[i] - truth[i];
        }
        mapped_nees(
            &jac,
            &self.cov,
            &e,
            "rotation error-state NEES",
            "the covariance with the rotation as a 3-D error is not positive definite",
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
    fn estimate(mean: DVector<f64>, cov: DMatrix<f64>) -> Estimate {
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
    #[test]
    fn the_rotation_error_state_nees_takes_the_rotation_as_three_angles_in_the_means_frame() {
        use nalgebra::{Quaternion as Q, UnitQuaternion, Vector3};
        let l = HandModel::two_finger().layout();
        let d = l.dim();
        let s0 = 1.3f64;
        let qm = UnitQuaternion::from_scaled_axis(Vector3::new(0.4, -1.1, 0.7)).into_inner() * s0.sqrt();
        let mut mean = DVector::from_fn(d, |i, _| 0.1 + 0.01 * i as f64);
        for (a, i) in l.quaternion().enumerate() {
            mean[i] = [qm.w, qm.i, qm.j, qm.k][a];
        }
        // M maps (3 rotation angles in the mean's frame, every other entry) to the state:
        // d/dδ of qₘ ⊗ Exp(δ) at 0 is qₘ ⊗ (0, eₖ/2), so the chart's Jacobian J has J M = I
        // and a belief P = M Σ Mᵀ + placeholder · uuᵀ has J P Jᵀ = Σ.
        let quaternion = l.quaternion();
        let others: Vec<usize> = (0..d).filter(|i| !quaternion.contains(i)).collect();
        let mut m = DMatrix::<f64>::zeros(d, d - 1);
        for k in 0..3 {
            let mut axis = [0.0; 3];
            axis[k] = 0.5;
            let t = qm * Q::new(0.0, axis[0], axis[1], axis[2]);
            for (a, i) in quaternion.clone().enumerate() {
                m[(i, k)] = [t.w, t.i, t.j, t.k][a];
            }
        }
        for (k, &i) in others.iter().enumerate() {
            m[(i, 3 + k)] = 1.0;
        }
        let a = DMatrix::<f64>::from_fn(d - 1, d - 1, |i, j| ((i * 7 + j * 3) as f64).sin() * 0.3);
        let sigma = &a * a.transpose() + DMatrix::<f64>::identity(d - 1, d - 1) * 0.05;
        let u = DVector::<f64>::from_fn(d, |i, _| if quaternion.contains(&i) { mean[i] / s0.sqrt() } else { 0.0 });
        let cov = &m * &sigma * m.transpose() + &u * u.transpose() * 1e-8;
        let est = estimate(mean.clone(), cov);

        // A truth whose rotation is 0.33 rad off (where 2·vec and the log differ by half a
        // percent) and every other entry off too: e = z in the chart.
        let z = DVector::<f64>::from_fn(d - 1, |i, _| ((i * 5 + 1) as f64).cos() * 0.3);
        let expected = z.dot(&sigma.clone().cholesky().expect("positive definite").solve(&z));
        let rot = Vector3::new(z[0], z[1], z[2]);
        let qt = qm * UnitQuaternion::from_scaled_axis(-rot).into_inner();
        let truth_with = |q: Q<f64>| {
            let mut t = mean.clone();
            for (a, i) in quaternion.clone().enumerate() {
                t[i] = [q.w, q.i, q.j, q.k][a];
            }
            for (k, &i) in others.iter().enumerate() {
                t[i] = mean[i] - z[3 + k];
            }
            t
        };
        // The same rotation given off the scale's sphere or as −q: the same figure.
        for q in [qt, qt * 1.01, -qt] {
            let nees = est.rotation_error_state_nees(&truth_with(q)).expect("positive definite");
            assert!((nees - expected).abs() < 1e-9 * expected, "{nees} against {expected}");
        }
        // The 4-D difference counts −q as 2√s₀ off in placeholder stds.
        let e = &mean - truth_with(-qt);
        let full = e.dot(&est.cov.clone().cholesky().expect("positive definite").solve(&e));
        assert!(full > 1e6 * expected, "{full}");

        assert!(est.rotation_error_state_nees(&DVector::zeros(3)).is_err());
        assert!(est.rotation_error_state_nees(&truth_with(Q::new(0.0, 0.0, 0.0, 0.0))).is_err());
    }
}
