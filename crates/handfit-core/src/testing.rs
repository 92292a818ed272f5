//! Fixtures shared by the workspace's tests (feature `testing`, and this crate's own unit
//! tests): one straight two-finger state and random symmetric positive definite
//! covariances, so that tests across the crates build them one way.

use crate::model::HandModel;
use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::StandardNormal;

/// Link lengths `r_f1, r_f2, r_f3` (px at unit scale) of every finger of [`straight_state`].
pub const STRAIGHT_LINKS: [f64; 3] = [60.0, 40.0, 35.0];
/// `palm_w, palm_h, palm_d` (px at unit scale) of [`straight_state`].
pub const STRAIGHT_PALM: [f64; 3] = [80.0, 90.0, 20.0];

/// A straight hand of `model`: the wrist at the image origin, identity rotation at unit
/// scale (`q = (1, 0, 0, 0)`), every joint angle and velocity 0, links [`STRAIGHT_LINKS`],
/// palm [`STRAIGHT_PALM`]. Tests set the entries they vary on top of it.
pub fn straight_state(model: &HandModel) -> Vec<f64> {
    let l = model.layout();
    let mut x = vec![0.0; l.dim()];
    x[l.q(0)] = 1.0;
    for f in 0..model.finger_count() {
        for (k, r) in (1..=3).zip(STRAIGHT_LINKS) {
            x[l.r(f, k)] = r;
        }
    }
    for (i, v) in [l.palm_w(), l.palm_h(), l.palm_d()].into_iter().zip(STRAIGHT_PALM) {
        x[i] = v;
    }
    x
}

/// The two-finger model and its [`straight_state`].
pub fn straight_two_finger() -> (HandModel, Vec<f64>) {
    let model = HandModel::two_finger();
    let x = straight_state(&model);
    (model, x)
}

/// A random `d × d` symmetric positive definite matrix `A Aᵀ / d + 0.05 I`, with `A`'s
/// entries standard normal: eigenvalues from 0.05 up to about 4, correlations of every sign.
pub fn random_spd(d: usize, rng: &mut impl Rng) -> DMatrix<f64> {
    let a = DMatrix::from_fn(d, d, |_, _| rng.sample::<f64, _>(StandardNormal));
    &a * a.transpose() / d as f64 + DMatrix::identity(d, d) * 0.05
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_straight_state_is_inside_table_1_and_points_along_u() {
        let (model, x) = straight_two_finger();
        let l = model.layout();
        let cons = crate::constraints::ConstraintSet::paper_table1(&l).unwrap();
        assert_eq!(cons.max_violation(&x).unwrap(), 0.0);
        let g = crate::geometry::HandGeometry::from_state(&model, &x).unwrap();
        // Straight fingers at identity: the tip of finger 0 is 90 + 135 px right of the wrist.
        assert!((g.joints[0][3] - nalgebra::Vector2::new(225.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn random_spd_is_symmetric_positive_definite() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for d in 1..9 {
            let c = random_spd(d, &mut rng);
            assert_eq!(c, c.transpose());
            assert!(c.symmetric_eigenvalues().min() >= 0.05 - 1e-12);
        }
    }
}
