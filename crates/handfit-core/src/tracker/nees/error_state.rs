//! The NEES of a fixed-scale belief with its rotation, and with its rotation and the
//! rotation's rate, taken as an error-state filter takes them: 3-D vectors in place of the
//! quaternion's four entries and of its velocity's four.

use std::ops::Range;

use nalgebra::{DMatrix, DVector, Matrix3x4, Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};

use super::mapped_nees;
use crate::error::{CoreError, Result};
use crate::tracker::Estimate;

impl Estimate {
    /// Normalised estimation error squared of a fixed-scale belief against the true state
    /// `truth` with the rotation taken as an error-state filter takes it: a 3-D rotation
    /// error in place of the quaternion's four entries, every other entry as it is (χ² with
    /// `d − 1` degrees of freedom for a consistent belief, d = [`StateLayout::dim`](crate::layout::StateLayout::dim)).
    ///
    /// The quaternion `q` holds the rotation `q/|q|` and the scale `|q|²`. With the scale
    /// fixed both the mean and the truth have `|q|² = s₀`, so their 4-D difference has a
    /// component along `q/|q|` that is second order in the rotation error and that the
    /// belief holds only a placeholder variance for
    /// ([`FIXED_SCALE_REL_STD`](crate::tracker::FIXED_SCALE_REL_STD)): the full NEES counts
    /// it in placeholder stds, and a truth given as `−q` (the same rotation) is 2√s₀ away.
    /// Here the rotation error is `Log(q̂ₘ⁻¹ ⊗ q̂ₜ)` (unit quaternions, the sign chosen with a
    /// non-negative scalar part: the angle-axis vector of the truth's rotation in the mean's
    /// frame), and its covariance is `J P_q Jᵀ` with J the chart's first-order map at the
    /// mean, `2 · vec(q̂ₘ⁻¹ ⊗ ·) · (I − uuᵀ)/|q|` (u = q̂ₘ): the radial direction is in
    /// its null space. The cross covariances with every other entry go through the same J.
    ///
    /// Unlike [`fixed_scale_tangent_nees`](Self::fixed_scale_tangent_nees) this keeps the
    /// velocity block whole, so the second fixed-scale condition's normal `(q̇, q)`, which
    /// lies mostly along the velocity's radial direction, stays in (its error is second order
    /// too); [`rate_error_state_nees`](Self::rate_error_state_nees) takes the velocity as a
    /// 3-D rate as well. With the scale free the radial direction is the scale and
    /// [`scale_length_nees`](Self::scale_length_nees) or the full NEES is the figure.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] for a `truth` of the wrong size;
    /// [`CoreError::Numerical`] if the mean's or the truth's quaternion is zero or not
    /// finite, or the mapped covariance is not positive definite.
    pub fn rotation_error_state_nees(&self, truth: &DVector<f64>) -> Result<f64> {
        self.error_state_nees(truth, false)
    }

    /// Normalised estimation error squared of a fixed-scale belief against the true state
    /// `truth` with the rotation and its rate both taken as an error-state filter takes them:
    /// the rotation error of [`rotation_error_state_nees`](Self::rotation_error_state_nees)
    /// in place of the quaternion's four entries, the body rate's error in place of its
    /// velocity's four, every other entry as it is (χ² with `d − 2` degrees of freedom for a
    /// consistent belief, d = [`StateLayout::dim`](crate::layout::StateLayout::dim)).
    ///
    /// The velocity `q̇` is the constant-velocity model's per-frame change of the
    /// quaternion's four entries (DESIGN.md §3), no rate in any frame by itself. Its
    /// rotation part is the body rate `ω = 2 · vec(q* ⊗ q̇)/|q|²` (rad/frame, in the hand
    /// frame: `M(q) = |q|² R(q/|q|)` takes the hand frame to the camera's, and at a fixed
    /// scale `d(q/|q|) = (q/|q|) ⊗ (0, ω/2)` per frame); the rest, `q·q̇`, is the scale's
    /// rate, which the fixed scale holds at 0 for the mean and the truth alike, so that the
    /// 4-D velocity's difference along `q` is second order (the rotation's error times the
    /// rate) and the belief holds only the projection's placeholder there. The rate error is
    /// `ω(mean) − ω(truth)` (ω is unchanged by `(q, q̇) → (−q, −q̇)` or `(c q, c q̇)` and by a
    /// multiple of `q` added to `q̇`), its covariance through ω's first-order map at the
    /// mean, `∂ω/∂q̇ = 2 · vec(q* ⊗ ·)/|q|²` (q in its null space) and
    /// `∂ω/∂q = 2 · vec(·* ⊗ q̇)/|q|² − 2 ω qᵀ/|q|²`, the cross covariances with every other
    /// entry through the same Jacobians. The two state directions the whole map drops are
    /// the scale's, `(q, q̇)`, and its rate's, `(0, q)`: to first order this is
    /// [`fixed_scale_tangent_nees`](Self::fixed_scale_tangent_nees) in other coordinates,
    /// the errors taken on the manifold instead of projected. With the scale free both are
    /// degrees of freedom and the full NEES is the figure.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] for a `truth` of the wrong size;
    /// [`CoreError::Numerical`] if the mean's or the truth's quaternion is zero or not
    /// finite, or the mapped covariance is not positive definite.
    pub fn rate_error_state_nees(&self, truth: &DVector<f64>) -> Result<f64> {
        self.error_state_nees(truth, true)
    }

    /// The NEES with the rotation as a 3-D error and, `with_rate`, its velocity as the body
    /// rate's 3-D error.
    fn error_state_nees(&self, truth: &DVector<f64>, with_rate: bool) -> Result<f64> {
        let l = self.layout;
        let d = l.dim();
        if truth.len() != d {
            return Err(CoreError::dim("true state", d, truth.len()));
        }
        let (stage, reason) = if with_rate {
            (
                "rate error-state NEES",
                "the covariance with the rotation and its rate as 3-D errors is not positive definite",
            )
        } else {
            ("rotation error-state NEES", "the covariance with the rotation as a 3-D error is not positive definite")
        };
        let unit = |q: Quaternion<f64>, what: &str| -> Result<(Quaternion<f64>, f64)> {
            let n = q.norm();
            if n > 0.0 && n.is_finite() {
                Ok((q / n, n))
            } else {
                Err(CoreError::Numerical {
                    stage: stage.into(),
                    reason: format!("the {what}'s quaternion is zero or not finite"),
                })
            }
        };
        let quaternion = l.quaternion();
        let velocity = l.vel(quaternion.start)..l.vel(quaternion.end);
        let (qm, qt) = (four(&self.mean, &quaternion), four(truth, &quaternion));
        let (um, norm) = unit(qm, "mean")?;
        let (ut, _) = unit(qt, "truth")?;
        let inv = um.conjugate();
        // The truth's rotation in the mean's frame as an angle-axis vector: nalgebra's
        // `scaled_axis` takes the hemisphere w ≥ 0 (q and −q are one rotation).
        let log = UnitQuaternion::new_unchecked(inv * ut).scaled_axis();
        // The chart's Jacobian at the mean: 2 · vec(q̂ₘ⁻¹ ⊗ x) over x = (I − uuᵀ) δq / |q|.
        let u = Vector4::new(um.w, um.i, um.j, um.k);
        let radial_free = (Matrix4::identity() - u * u.transpose()) / norm;
        let jq = left_product(inv) * 2.0 * radial_free;
        let chart = if with_rate { 6 } else { 3 };
        let others: Vec<usize> =
            (0..d).filter(|i| !(quaternion.contains(i) || (with_rate && velocity.contains(i)))).collect();
        let mut jac = DMatrix::<f64>::zeros(chart + others.len(), d);
        let mut e = DVector::<f64>::zeros(chart + others.len());
        for r in 0..3 {
            for (a, i) in quaternion.clone().enumerate() {
                jac[(r, i)] = jq[(r, a)];
            }
            // mean − truth in the chart centred on the mean: 0 − Log(q̂ₘ⁻¹ ⊗ q̂ₜ).
            e[r] = -log[r];
        }
        if with_rate {
            let (qdm, qdt) = (four(&self.mean, &velocity), four(truth, &velocity));
            let (wrt_q, wrt_qdot) = body_rate_jacobian(qm, qdm);
            let rate_error = body_rate(qm, qdm) - body_rate(qt, qdt);
            for r in 0..3 {
                for (a, (i, v)) in quaternion.clone().zip(velocity.clone()).enumerate() {
                    jac[(3 + r, i)] = wrt_q[(r, a)];
                    jac[(3 + r, v)] = wrt_qdot[(r, a)];
                }
                e[3 + r] = rate_error[r];
            }
        }
        for (k, &i) in others.iter().enumerate() {
            jac[(chart + k, i)] = 1.0;
            e[chart + k] = self.mean[i] - truth[i];
        }
        mapped_nees(&jac, &self.cov, &e, stage, reason)
    }
}

/// The four entries `range` of `x` as a quaternion (scalar first, the state's order).
fn four(x: &DVector<f64>, range: &Range<usize>) -> Quaternion<f64> {
    let s = range.start;
    Quaternion::new(x[s], x[s + 1], x[s + 2], x[s + 3])
}

/// The 3×4 matrix of `x ↦ vec(a ⊗ x)` over x's four entries (scalar first).
fn left_product(a: Quaternion<f64>) -> Matrix3x4<f64> {
    let mut m = Matrix3x4::zeros();
    for c in 0..4 {
        m.set_column(c, &(a * unit_entry(c)).imag());
    }
    m
}

/// The quaternion with entry `c` (scalar first, the state's order) 1 and the others 0.
fn unit_entry(c: usize) -> Quaternion<f64> {
    let e = |k: usize| if k == c { 1.0 } else { 0.0 };
    Quaternion::new(e(0), e(1), e(2), e(3))
}

/// The body rate `ω = 2 · vec(q* ⊗ q̇)/|q|²` of the quaternion `q` moving by `q̇` (rad per
/// unit of q̇'s time, in the frame `q` rotates from).
fn body_rate(q: Quaternion<f64>, qdot: Quaternion<f64>) -> Vector3<f64> {
    (q.conjugate() * qdot).imag() * (2.0 / q.norm_squared())
}

/// The first-order map of [`body_rate`] at `(q, q̇)`: `(∂ω/∂q, ∂ω/∂q̇)`, each 3×4 over the
/// four entries.
fn body_rate_jacobian(q: Quaternion<f64>, qdot: Quaternion<f64>) -> (Matrix3x4<f64>, Matrix3x4<f64>) {
    let n2 = q.norm_squared();
    let omega = body_rate(q, qdot);
    let wrt_qdot = left_product(q.conjugate()) * (2.0 / n2);
    let mut wrt_q = Matrix3x4::zeros();
    let qv = Vector4::new(q.w, q.i, q.j, q.k);
    for c in 0..4 {
        let direct = (unit_entry(c).conjugate() * qdot).imag() * (2.0 / n2);
        wrt_q.set_column(c, &(direct - omega * (2.0 * qv[c] / n2)));
    }
    (wrt_q, wrt_qdot)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Quaternion as Q, UnitQuaternion, Vector3};

    use super::super::tests::estimate;
    use super::*;
    use crate::model::HandModel;

    /// `x` with the four entries `range` set to `q`.
    fn with_four(mut x: DVector<f64>, range: &Range<usize>, q: Q<f64>) -> DVector<f64> {
        for (a, i) in range.clone().enumerate() {
            x[i] = [q.w, q.i, q.j, q.k][a];
        }
        x
    }

    /// A positive definite `k × k` matrix with correlations (fixed entries).
    fn correlated(k: usize) -> DMatrix<f64> {
        let a = DMatrix::<f64>::from_fn(k, k, |i, j| ((i * 7 + j * 3) as f64).sin() * 0.3);
        &a * a.transpose() + DMatrix::<f64>::identity(k, k) * 0.05
    }

    #[test]
    fn the_rotation_error_state_nees_takes_the_rotation_as_three_angles_in_the_means_frame() {
        let l = HandModel::two_finger().layout();
        let d = l.dim();
        let s0 = 1.3f64;
        let qm = UnitQuaternion::from_scaled_axis(Vector3::new(0.4, -1.1, 0.7)).into_inner() * s0.sqrt();
        let quaternion = l.quaternion();
        let mean = with_four(DVector::from_fn(d, |i, _| 0.1 + 0.01 * i as f64), &quaternion, qm);
        // M maps (3 rotation angles in the mean's frame, every other entry) to the state:
        // d/dδ of qₘ ⊗ Exp(δ) at 0 is qₘ ⊗ (0, eₖ/2), so the chart's Jacobian J has J M = I
        // and a belief P = M Σ Mᵀ + placeholder · uuᵀ has J P Jᵀ = Σ.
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
        let sigma = correlated(d - 1);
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
            let mut t = with_four(mean.clone(), &quaternion, q);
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

    #[test]
    fn the_rate_error_state_nees_takes_the_rotation_and_its_body_rate_as_three_angles_each() {
        let l = HandModel::two_finger().layout();
        let d = l.dim();
        let s0 = 1.3f64;
        let quaternion = l.quaternion();
        let velocity = l.vel(quaternion.start)..l.vel(quaternion.end);
        // A mean on the fixed scale turning at the body rate ωₘ: q̇ = qₘ ⊗ (0, ωₘ/2).
        let qm = UnitQuaternion::from_scaled_axis(Vector3::new(0.4, -1.1, 0.7)).into_inner() * s0.sqrt();
        let wm = Vector3::new(0.03, -0.05, 0.02);
        let rate_of = |q: Q<f64>, w: Vector3<f64>| q * Q::from_imag(w * 0.5);
        let mean = DVector::from_fn(d, |i, _| 0.1 + 0.01 * i as f64);
        let mean = with_four(with_four(mean, &quaternion, qm), &velocity, rate_of(qm, wm));
        // M maps the chart (3 rotation angles in the mean's frame, 3 body-rate entries, every
        // other entry) to the state: a turn δ moves q by qₘ ⊗ (0, δ/2) and, at the same rate,
        // q̇ by (qₘ ⊗ (0, δ/2)) ⊗ (0, ωₘ/2); a rate change δω moves q̇ by qₘ ⊗ (0, δω/2). So the
        // map J has J M = I only with ∂ω/∂q right, and P = M Σ Mᵀ + placeholders along the
        // two fixed-scale radial directions has J P Jᵀ = Σ (to the placeholders' ω²/s₀ share).
        let others: Vec<usize> = (0..d).filter(|i| !quaternion.contains(i) && !velocity.contains(i)).collect();
        let mut m = DMatrix::<f64>::zeros(d, d - 2);
        for k in 0..3 {
            let half = Vector3::from_fn(|r, _| if r == k { 0.5 } else { 0.0 });
            let dq = qm * Q::from_imag(half);
            let columns = [(k, dq, rate_of(dq, wm)), (3 + k, Q::new(0.0, 0.0, 0.0, 0.0), qm * Q::from_imag(half))];
            for (c, dq, dqd) in columns {
                for (a, (i, v)) in quaternion.clone().zip(velocity.clone()).enumerate() {
                    m[(i, c)] = [dq.w, dq.i, dq.j, dq.k][a];
                    m[(v, c)] = [dqd.w, dqd.i, dqd.j, dqd.k][a];
                }
            }
        }
        for (k, &i) in others.iter().enumerate() {
            m[(i, 6 + k)] = 1.0;
        }
        let sigma = correlated(d - 2);
        let radial = |block: &Range<usize>| {
            DVector::<f64>::from_fn(
                d,
                |i, _| if block.contains(&i) { mean[i - block.start + quaternion.start] } else { 0.0 },
            ) / s0.sqrt()
        };
        let (uq, uv) = (radial(&quaternion), radial(&velocity));
        let cov = &m * &sigma * m.transpose() + (&uq * uq.transpose() + &uv * uv.transpose()) * 1e-8;
        let est = estimate(mean.clone(), cov);

        // A truth 0.33 rad off in rotation, off in its body rate and in every other entry:
        // e = z in the chart.
        let z = DVector::<f64>::from_fn(d - 2, |i, _| ((i * 5 + 1) as f64).cos() * 0.3);
        let expected = z.dot(&sigma.clone().cholesky().expect("positive definite").solve(&z));
        let qt = qm * UnitQuaternion::from_scaled_axis(-Vector3::new(z[0], z[1], z[2])).into_inner();
        let wt = wm - Vector3::new(z[3], z[4], z[5]);
        let truth_with = |q: Q<f64>, qd: Q<f64>| {
            let mut t = with_four(with_four(mean.clone(), &quaternion, q), &velocity, qd);
            for (k, &i) in others.iter().enumerate() {
                t[i] = mean[i] - z[6 + k];
            }
            t
        };
        let qdt = rate_of(qt, wt);
        // The same motion given scaled, negated, or with a scale rate added to q̇: one figure.
        for (q, qd) in [(qt, qdt), (qt * 1.01, qdt * 1.01), (-qt, -qdt), (qt, qdt + qt * 3e-3)] {
            let nees = est.rate_error_state_nees(&truth_with(q, qd)).expect("positive definite");
            assert!((nees - expected).abs() < 1e-8 * expected, "{nees} against {expected}");
        }
        // The velocity's 4-D difference counts the scale rate (30 placeholder stds) in full.
        let with_scale_rate = truth_with(qt, qdt + qt * 3e-3);
        let rotation = est.rotation_error_state_nees(&with_scale_rate).expect("positive definite");
        assert!(rotation > expected + 500.0, "{rotation} against {expected}");

        // An error along the two directions the map drops (the scale and its rate) alone: 0.
        let dropped = with_four(mean.clone(), &quaternion, qm * 1.01);
        let dropped = with_four(dropped, &velocity, rate_of(qm, wm) * 1.01 + qm * 3e-3);
        let nees = est.rate_error_state_nees(&dropped).expect("positive definite");
        assert!(nees.abs() < 1e-12, "{nees}");

        assert!(est.rate_error_state_nees(&DVector::zeros(3)).is_err());
        assert!(est.rate_error_state_nees(&truth_with(Q::new(0.0, 0.0, 0.0, 0.0), qdt)).is_err());
    }

    #[test]
    fn the_body_rates_jacobian_is_its_central_difference() {
        // Off the fixed scale and with a scale rate (q·q̇ ≠ 0), so every term of the map counts.
        let (q, qd) = (Q::new(0.9, 0.35, -0.2, 0.6), Q::new(0.01, -0.02, 0.005, 0.03));
        let (wrt_q, wrt_qdot) = body_rate_jacobian(q, qd);
        let h = 1e-6;
        for c in 0..4 {
            let step = unit_entry(c) * h;
            let dq = (body_rate(q + step, qd) - body_rate(q - step, qd)) / (2.0 * h);
            let dqd = (body_rate(q, qd + step) - body_rate(q, qd - step)) / (2.0 * h);
            for r in 0..3 {
                assert!((wrt_q[(r, c)] - dq[r]).abs() < 1e-8, "∂ω{r}/∂q{c}: {} against {}", wrt_q[(r, c)], dq[r]);
                assert!(
                    (wrt_qdot[(r, c)] - dqd[r]).abs() < 1e-8,
                    "∂ω{r}/∂q̇{c}: {} against {}",
                    wrt_qdot[(r, c)],
                    dqd[r]
                );
            }
        }
        // The body rate of a turn at ω: q̇ = q ⊗ (0, ω/2) gives ω back at any scale.
        let w = Vector3::new(0.02, -0.07, 0.04);
        assert!((body_rate(q, q * Q::from_imag(w * 0.5)) - w).norm() < 1e-15);
    }
}
