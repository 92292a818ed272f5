//! Fixtures shared by the workspace's tests (feature `testing`, and this crate's own unit
//! tests): one straight two-finger state, random symmetric positive definite covariances,
//! and proptest strategies for covariances, Gaussians and states inside a constraint set,
//! so that tests across the crates build them one way.

use std::ops::Range;

use crate::constraints::ConstraintSet;
use crate::gaussian::Gaussian;
use crate::model::HandModel;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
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

/// A random `d × d` symmetric positive definite matrix [`spd_from_factor`] of a factor with
/// standard normal entries: eigenvalues from 0.05 up to about 4, correlations of every sign.
pub fn random_spd(d: usize, rng: &mut impl Rng) -> DMatrix<f64> {
    spd_from_factor(&DMatrix::from_fn(d, d, |_, _| rng.sample::<f64, _>(StandardNormal)))
}

/// `A Aᵀ / d + 0.05 I` for a `d × d` factor `A`: symmetric, every eigenvalue at least 0.05.
pub fn spd_from_factor(a: &DMatrix<f64>) -> DMatrix<f64> {
    let d = a.nrows();
    a * a.transpose() / d.max(1) as f64 + DMatrix::identity(d, d) * 0.05
}

/// Strategy: `d × d` symmetric positive definite matrices, [`spd_from_factor`] of a factor
/// with entries in [−2, 2] (shrinking toward `0.05 I`).
pub fn spd(d: usize) -> impl Strategy<Value = DMatrix<f64>> {
    prop::collection::vec(-2.0..2.0f64, d * d).prop_map(move |v| spd_from_factor(&DMatrix::from_vec(d, d, v)))
}

/// Strategy: Gaussians of dimension `d`, mean entries in [−3, 3] and an [`spd`] covariance.
pub fn gaussian(d: usize) -> impl Strategy<Value = Gaussian> {
    (prop::collection::vec(-3.0..3.0f64, d), spd(d)).prop_map(|(m, cov)| Gaussian::new(DVector::from_vec(m), cov))
}

/// Strategy: Gaussians whose dimension is drawn from `dims`.
pub fn gaussian_of_dim(dims: Range<usize>) -> impl Strategy<Value = Gaussian> {
    dims.prop_flat_map(gaussian)
}

/// Strategy: states of `model` inside `cons` (every form within its bounds), or `None` when
/// the middle of `cons`'s entry bounds ([`ConstraintSet::entry_bounds`]) violates `cons`.
///
/// Entries with finite bounds on both sides are drawn in their bounds; then they are pulled
/// toward that middle just far enough for every constraint to hold (the set is convex, and
/// the middle is inside it; a state that still violates a form, through a form on entries
/// without bounds, is rejected). The other entries are drawn as a random pose: wrist
/// at u ∈ [50, 250], v ∈ [50, 200] px, quaternion `(1.2, 0, 0, 0) ± 1` per entry, velocities
/// ±0.1 per frame.
pub fn state_within(model: &HandModel, cons: &ConstraintSet) -> Option<impl Strategy<Value = Vec<f64>>> {
    let l = model.layout();
    let d = l.dim();
    let bounds: Vec<(f64, f64)> = (0..d).map(|i| cons.entry_bounds(i)).collect();
    let boxed = |&(lo, hi): &(f64, f64)| lo.is_finite() && hi.is_finite();
    let mut centre = crate::testing::straight_state(model);
    for (i, b) in bounds.iter().enumerate() {
        if boxed(b) {
            centre[i] = 0.5 * (b.0 + b.1);
        }
    }
    if cons.max_violation(&centre).ok()? > 0.0 {
        return None;
    }
    let ranges: Vec<Range<f64>> = (0..d)
        .map(|i| match bounds[i] {
            b if boxed(&b) => b.0..b.1.max(b.0 + f64::EPSILON),
            _ if i == l.tx() => 50.0..250.0,
            _ if i == l.ty() => 50.0..200.0,
            _ if i == l.q(0) => 0.2..2.2,
            _ if l.quaternion().contains(&i) => -1.0..1.0,
            _ => -0.1..0.1,
        })
        .collect();
    let cons = cons.clone();
    let inside = cons.clone();
    let strategy = ranges
        .prop_map(move |y| {
            // The entries without bounds as drawn; the others pulled toward the middle by the
            // largest t ≤ 1 (less a hair, for rounding) that keeps every form in its bounds.
            let from: Vec<f64> =
                centre.iter().zip(&y).enumerate().map(|(i, (&c, &v))| if boxed(&bounds[i]) { c } else { v }).collect();
            let mut t: f64 = 1.0;
            for c in cons.iter() {
                let at = c.value(&from);
                let slope = c.value(&y) - at;
                if slope > 0.0 && c.upper.is_finite() {
                    t = t.min((c.upper - at) / slope);
                } else if slope < 0.0 && c.lower.is_finite() {
                    t = t.min((c.lower - at) / slope);
                }
            }
            let t = t.clamp(0.0, 1.0) * (1.0 - 1e-9);
            from.iter().zip(&y).map(|(&c, &v)| c + t * (v - c)).collect::<Vec<f64>>()
        })
        .prop_filter("inside the constraints", move |x| inside.max_violation(x).is_ok_and(|v| v == 0.0));
    Some(strategy)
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

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn the_strategies_keep_their_promises(
            c in spd(4),
            g in gaussian_of_dim(1..6),
            x2 in state_within(&HandModel::two_finger(), &HandModel::two_finger().default_constraints().unwrap()).unwrap(),
            x5 in state_within(&HandModel::five_finger(), &HandModel::five_finger().default_constraints().unwrap()).unwrap(),
        ) {
            prop_assert_eq!(&c, &c.transpose());
            prop_assert!(c.symmetric_eigenvalues().min() >= 0.05 - 1e-12);
            prop_assert!(g.cov.nrows() == g.mean.len() && g.cov.symmetric_eigenvalues().min() >= 0.05 - 1e-12);
            for (model, x) in [(HandModel::two_finger(), x2), (HandModel::five_finger(), x5)] {
                let l = model.layout();
                prop_assert_eq!(x.len(), l.dim());
                prop_assert_eq!(model.default_constraints().unwrap().max_violation(&x).unwrap(), 0.0);
                prop_assert!((50.0..250.0).contains(&x[l.tx()]) && l.velocity().all(|i| x[i].abs() <= 0.1));
            }
        }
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
