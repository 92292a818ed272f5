//! The mirror relabelling of a mirror-symmetric model (DESIGN.md §7, "The two-finger
//! model's mirror ambiguity").
//!
//! Reflecting the camera's depth axis and the hand's width axis together,
//! `R' = S R S` with `S = diag(1, 1, −1)`, leaves every projected point where it was when
//! each finger is moved to its mirror image across the palm's mid-plane (`bz → −bz`) and
//! its abduction is negated (`S Rab(θ) S = Rab(−θ)`). On the quaternion of DESIGN.md §2,
//! `M(q') = S M(q) S` holds for `q' = (q0, −q1, −q2, q3)`: `S M S` flips the sign of the
//! entries that couple z with x or y, and those are exactly the ones odd in q1 and q2
//! together with q0 or q3. A silhouette therefore cannot tell such a state from its
//! mirror: [`mirror_state`] maps one onto the other.

use nalgebra::Matrix3;

use crate::error::{CoreError, Result};
use crate::model::HandModel;

/// Tolerance on the model constants (bx, bz, rest rotation, widths) when fingers are paired.
pub const MIRROR_TOLERANCE: f64 = 1e-12;

/// `S = diag(1, 1, −1)`.
fn reflection() -> Matrix3<f64> {
    Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, -1.0))
}

/// The finger pairing of the mirror, if `model` is mirror-symmetric: `pair[f]` is the
/// finger that finger f becomes (same `bx`, opposite `bz`, rest rotation `S R0 S`, same
/// render widths, so that its silhouette is mirrored too). `None` when some finger has no
/// mirror partner (the five-finger preset: the thumb; the little finger is thinner than
/// the index).
pub fn mirror_pairing(model: &HandModel) -> Option<Vec<usize>> {
    let s = reflection();
    let close = |a: f64, b: f64| (a - b).abs() <= MIRROR_TOLERANCE;
    let mut pair = Vec::with_capacity(model.finger_count());
    for f in &model.fingers {
        let mirrored_rest = s * f.rest_matrix() * s;
        let partner = model.fingers.iter().position(|g| {
            close(g.bx, f.bx)
                && close(g.bz, -f.bz)
                && (g.rest_matrix() - mirrored_rest).abs().max() <= MIRROR_TOLERANCE
                && f.widths.iter().zip(&g.widths).all(|(a, b)| close(*a, *b))
        })?;
        pair.push(partner);
    }
    Some(pair)
}

/// The state whose projection is that of `x` with fingers relabelled by
/// [`mirror_pairing`] (for two fingers: 0 ↔ 1) and the palm's two long edges swapped.
///
/// Quaternion `q' = (q0, −q1, −q2, q3)` (and the same for its velocity), translation
/// unchanged; finger f' = pair\[f\] takes finger f's flexions, lengths and their
/// velocities, and its negated abduction (`θ'_{f',0} = −θ_{f,0}`); the palm is unchanged.
/// The map is an involution: applied twice it returns `x`.
///
/// # Errors
/// [`CoreError::DimensionMismatch`] if `x` does not have the model's state dimension;
/// [`CoreError::InvalidModel`] if the model is not mirror-symmetric (no pairing).
pub fn mirror_state(model: &HandModel, x: &[f64]) -> Result<Vec<f64>> {
    let l = model.layout();
    if x.len() != l.dim() {
        return Err(CoreError::DimensionMismatch {
            what: "mirror_state state".into(),
            expected: l.dim(),
            got: x.len(),
        });
    }
    let pair = mirror_pairing(model).ok_or_else(|| {
        CoreError::InvalidModel(format!(
            "model {:?} is not mirror-symmetric (a finger has no partner with opposite bz, the mirrored rest \
             rotation and the same widths)",
            model.name
        ))
    })?;
    let mut y = x.to_vec();
    for block in [0, l.pose_dim()] {
        y[block + l.q(1)] = -x[block + l.q(1)];
        y[block + l.q(2)] = -x[block + l.q(2)];
        for (f, &g) in pair.iter().enumerate() {
            for j in 0..4 {
                let sign = if j == 0 { -1.0 } else { 1.0 };
                y[block + l.theta(g, j)] = sign * x[block + l.theta(f, j)];
            }
        }
    }
    for (f, &g) in pair.iter().enumerate() {
        for k in 1..=3 {
            y[l.r(g, k)] = x[l.r(f, k)];
        }
    }
    Ok(y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::quat_scale_matrix;
    use crate::measurement::project;
    use crate::observation::{LineObs, PointObs};
    use rand::{Rng, SeedableRng};

    fn point_close(a: &Option<PointObs>, b: &Option<PointObs>) -> bool {
        match (a, b) {
            (Some(a), Some(b)) => (a.u - b.u).abs() < 1e-9 && (a.v - b.v).abs() < 1e-9,
            (None, None) => true,
            _ => false,
        }
    }

    fn line_close(a: &Option<LineObs>, b: &Option<LineObs>) -> bool {
        match (a, b) {
            (Some(a), Some(b)) => {
                crate::observation::wrap_angle(a.alpha - b.alpha).abs() < 1e-9 && (a.rho - b.rho).abs() < 1e-9
            }
            (None, None) => true,
            _ => false,
        }
    }

    #[test]
    fn quaternion_mirror_conjugates_by_the_reflection() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let s = reflection();
        for _ in 0..100 {
            let q: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let m = quat_scale_matrix(q);
            let mirrored = quat_scale_matrix([q[0], -q[1], -q[2], q[3]]);
            assert!((mirrored - s * m * s).abs().max() < 1e-12);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

        /// On states inside Table 1: the mirror projects onto the swapped observation, stays
        /// inside Table 1, and is an involution.
        #[test]
        fn mirrored_two_finger_state_projects_onto_the_swapped_observation(
            x in crate::testing::state_within(&HandModel::two_finger(), &table1()).unwrap(),
        ) {
            let model = HandModel::two_finger();
            let y = mirror_state(&model, &x).unwrap();
            let a = project(&model, &x).unwrap();
            let b = project(&model, &y).unwrap();
            proptest::prop_assert!(point_close(&a.wrist, &b.wrist));
            for (f, g) in [(0, 1), (1, 0)] {
                for j in 0..4 {
                    proptest::prop_assert!(point_close(&a.joints[f][j], &b.joints[g][j]), "joint {} {}", f, j);
                    proptest::prop_assert!(line_close(&a.axes[f][j], &b.axes[g][j]), "axis {} {}", f, j);
                }
            }
            proptest::prop_assert!(line_close(&a.palm_lines[0], &b.palm_lines[1]));
            proptest::prop_assert!(line_close(&a.palm_lines[1], &b.palm_lines[0]));
            // Not the identity (the check above would pass trivially for a symmetric pose).
            proptest::prop_assert!(x.iter().zip(&y).any(|(p, q)| (p - q).abs() > 1e-6));
            // Table 1 is symmetric under the relabelling.
            proptest::prop_assert!(table1().max_violation(&y).unwrap() <= 1e-12);
            // An involution.
            let back = mirror_state(&model, &y).unwrap();
            proptest::prop_assert!(x.iter().zip(&back).all(|(p, q)| (p - q).abs() < 1e-15));
        }
    }

    fn table1() -> crate::constraints::ConstraintSet {
        crate::constraints::ConstraintSet::paper_table1(&HandModel::two_finger().layout()).unwrap()
    }

    #[test]
    fn five_finger_model_has_no_mirror() {
        let model = HandModel::five_finger();
        assert!(mirror_pairing(&model).is_none());
        let x = vec![0.0; model.state_dim()];
        assert!(matches!(mirror_state(&model, &x), Err(CoreError::InvalidModel(_))));
        let two = HandModel::two_finger();
        assert_eq!(mirror_pairing(&two), Some(vec![1, 0]));
        assert!(matches!(mirror_state(&two, &x), Err(CoreError::DimensionMismatch { .. })));
    }
}
