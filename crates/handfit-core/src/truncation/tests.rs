use super::*;
use crate::constraints::Constraint;
use crate::layout::StateLayout;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

fn random_spd(d: usize, rng: &mut StdRng) -> DMatrix<f64> {
    let a = DMatrix::from_fn(d, d, |_, _| rng.sample::<f64, _>(StandardNormal));
    &a * a.transpose() / d as f64 + DMatrix::identity(d, d) * 0.05
}

fn random_set(d: usize, k: usize, rng: &mut StdRng) -> ConstraintSet {
    let mut s = ConstraintSet::new(d);
    for n in 0..k {
        let i = rng.random_range(0..d);
        let mut terms = vec![(i, rng.random_range(0.5..2.0))];
        if rng.random_bool(0.5) {
            let j = (i + 1 + rng.random_range(0..d - 1)) % d;
            terms.push((j, -rng.random_range(0.5..2.0)));
        }
        let centre = rng.random_range(-1.5..1.5);
        let (lower, upper) = match rng.random_range(0..3) {
            0 => (Some(centre), None),
            1 => (None, Some(centre)),
            _ => (Some(centre - rng.random_range(0.1..2.0)), Some(centre + rng.random_range(0.1..2.0))),
        };
        s.push(Constraint { label: format!("c{n}"), terms, lower, upper }).unwrap();
    }
    s
}

fn assert_spd(c: &DMatrix<f64>) {
    assert_eq!(c, &c.transpose(), "exactly symmetric");
    assert!(c.clone().cholesky().is_some(), "positive definite");
}

#[test]
fn rank_one_equals_eigendecomposition_form() {
    let mut rng = StdRng::seed_from_u64(11);
    for case in 0..60 {
        let d = rng.random_range(2..12);
        let mean = DVector::from_fn(d, |_, _| rng.sample::<f64, _>(StandardNormal));
        let cov = random_spd(d, &mut rng);
        let set = random_set(d, rng.random_range(1..8), &mut rng);
        let (m1, c1, _) = truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        let (m2, c2) = truncate_reference(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        assert!((&m1 - &m2).amax() < 1e-9, "case {case}: mean differs by {}", (&m1 - &m2).amax());
        assert!((&c1 - &c2).amax() < 1e-9, "case {case}: cov differs by {}", (&c1 - &c2).amax());
        assert_spd(&c1);
    }
}

#[test]
fn many_acting_constraints_equal_the_reference() {
    // Sets where many constraints act one after another on overlapping entries.
    let mut rng = StdRng::seed_from_u64(21);
    let mut many = 0;
    for case in 0..40 {
        let d = rng.random_range(3..10);
        let mean = DVector::from_fn(d, |_, _| rng.sample::<f64, _>(StandardNormal));
        let cov = random_spd(d, &mut rng);
        let set = random_set(d, rng.random_range(9..16), &mut rng);
        let (m1, c1, acted) = truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        let (m2, c2) = truncate_reference(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        assert!((&m1 - &m2).amax() < 1e-9, "case {case}: mean differs by {}", (&m1 - &m2).amax());
        assert!((&c1 - &c2).amax() < 1e-9, "case {case}: cov differs by {}", (&c1 - &c2).amax());
        assert_spd(&c1);
        many += usize::from(acted.len() > 8);
    }
    assert!(many >= 5, "only {many} cases with more than eight acting constraints");
}

#[test]
fn matches_monte_carlo_in_low_dimension() {
    let mut rng = StdRng::seed_from_u64(12);
    // 2-D: one bound on x0 and a difference bound; the sequential approximation is exact for a
    // single constraint, so test single constraints tightly and two constraints loosely.
    let mean = DVector::from_vec(vec![0.3, -0.2]);
    let cov = DMatrix::from_row_slice(2, 2, &[1.0, 0.6, 0.6, 2.0]);
    let mut set = ConstraintSet::new(2);
    set.push(Constraint {
        label: "x0 - x1".into(),
        terms: vec![(0, 1.0), (1, -1.0)],
        lower: Some(0.2),
        upper: Some(1.5),
    })
    .unwrap();
    let (m, c, acted) = truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
    assert_eq!(acted.len(), 1);
    let chol = cov.clone().cholesky().unwrap();
    let l = chol.l();
    let (mut n, mut s1, mut s2) = (0usize, DVector::zeros(2), DMatrix::zeros(2, 2));
    while n < 200_000 {
        let z = DVector::from_fn(2, |_, _| rng.sample::<f64, _>(StandardNormal));
        let x = &mean + &l * z;
        let f = x[0] - x[1];
        if (0.2..=1.5).contains(&f) {
            s1 += &x;
            s2 += &x * x.transpose();
            n += 1;
        }
    }
    let mc_mean = s1 / n as f64;
    let mc_cov = s2 / n as f64 - &mc_mean * mc_mean.transpose();
    assert!((&m - &mc_mean).amax() < 0.01, "mean {m} vs MC {mc_mean}");
    assert!((&c - &mc_cov).amax() < 0.015, "cov {c} vs MC {mc_cov}");
}

#[test]
fn far_constraint_changes_nothing_and_near_one_acts() {
    let l = StateLayout::new(2);
    let d = l.dim();
    let mut mean = DVector::from_element(d, 0.0);
    mean[l.r(0, 1)] = 62.5;
    let mut cov = DMatrix::identity(d, d) * 4.0;
    cov[(l.r(0, 1), l.r(0, 2))] = 1.0;
    cov[(l.r(0, 2), l.r(0, 1))] = 1.0;
    let mut set = ConstraintSet::for_layout(&l);
    set.bound(&l, "r_0_1", Some(55.0), Some(70.0)).unwrap(); // ±3.75σ: far on both sides
    let (m, c, acted) = truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
    assert!(acted.is_empty());
    assert_eq!(m, mean);
    assert_eq!(c, cov);
    // With a larger variance it acts, shrinks the variance along r_0_1, keeps the mean
    // (symmetric interval), and moves the correlated r_0_2 variance too.
    cov[(l.r(0, 1), l.r(0, 1))] = 25.0;
    let (m, c, acted) = truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
    assert_eq!(acted.len(), 1);
    assert!((m[l.r(0, 1)] - 62.5).abs() < 1e-12);
    assert!(c[(l.r(0, 1), l.r(0, 1))] < 25.0 * 0.9);
    assert!(c[(l.r(0, 2), l.r(0, 2))] < 4.0);
    assert_eq!(c[(0, 0)], 4.0, "uncorrelated entries untouched");
    assert_spd(&c);
}

#[test]
fn one_sided_violation_moves_mean_inside() {
    let mut set = ConstraintSet::new(1);
    set.push(Constraint { label: "x ≥ 0".into(), terms: vec![(0, 1.0)], lower: Some(0.0), upper: None }).unwrap();
    let (m, c, acted) =
        truncate_gaussian(&DVector::from_vec(vec![-2.0]), &DMatrix::from_element(1, 1, 1.0), &set, DEFAULT_SKIP)
            .unwrap();
    assert_eq!(acted.len(), 1);
    // Mean of N(−2, 1) truncated to [0, ∞) is −2 + λ(2) ≈ 0.3732; variance ≈ 0.1162.
    assert!(m[0] > 0.0 && m[0] < 0.5, "{m}");
    assert!(c[(0, 0)] > 0.05 && c[(0, 0)] < 0.2, "{c}");
}

#[test]
fn repeated_truncation_stays_spd_and_deep_tail_is_finite() {
    let mut rng = StdRng::seed_from_u64(13);
    let d = 10;
    let mut mean = DVector::from_fn(d, |_, _| rng.sample::<f64, _>(StandardNormal));
    let mut cov = random_spd(d, &mut rng);
    let set = random_set(d, 20, &mut rng);
    let mut ws = TruncationWorkspace::default();
    let mut acted = Vec::new();
    for _ in 0..200 {
        truncate_sequential(&mut mean, &mut cov, &set, DEFAULT_SKIP, &mut ws, &mut acted).unwrap();
        assert!(mean.iter().all(|v| v.is_finite()));
        assert_spd(&cov);
    }
    // A mean 30σ outside a bound is pulled onto it, not lost.
    let mut set = ConstraintSet::new(1);
    set.push(Constraint { label: "x ≤ 0".into(), terms: vec![(0, 1.0)], lower: None, upper: Some(0.0) }).unwrap();
    let (m, c, _) =
        truncate_gaussian(&DVector::from_vec(vec![30.0]), &DMatrix::from_element(1, 1, 1.0), &set, DEFAULT_SKIP)
            .unwrap();
    assert!(m[0] <= 0.0 && m[0] > -0.1, "{m}");
    assert!(c[(0, 0)] > 0.0 && c[(0, 0)] < 0.01);
}

#[test]
fn bad_inputs() {
    let set = ConstraintSet::new(3);
    let m = DVector::zeros(2);
    let c = DMatrix::identity(3, 3);
    assert!(matches!(truncate_gaussian(&m, &c, &set, 3.0), Err(CoreError::DimensionMismatch { .. })));
    assert!(matches!(truncate_gaussian(&DVector::zeros(3), &c, &set, 0.0), Err(CoreError::InvalidParameter { .. })));
}

#[test]
fn mean_only_truncation_is_bit_identical_to_the_sequential_mean() {
    // The tracker's linearisation point and reported mean come from `truncate_mean`; the
    // vision loop downstream is chaotic, so they must equal `truncate_sequential`'s bit for
    // bit, through many successive cuts on overlapping entries.
    let mut rng = StdRng::seed_from_u64(31);
    let mut ws = TruncationWorkspace::default();
    let (mut acted_a, mut acted_b) = (Vec::new(), Vec::new());
    let mut cuts = 0;
    for case in 0..80 {
        let d = rng.random_range(2..14);
        let mean = DVector::from_fn(d, |_, _| rng.sample::<f64, _>(StandardNormal));
        let cov = random_spd(d, &mut rng);
        let set = random_set(d, rng.random_range(1..10), &mut rng);
        let (mut m1, mut c1) = (mean.clone(), cov.clone());
        truncate_sequential(&mut m1, &mut c1, &set, DEFAULT_SKIP, &mut ws, &mut acted_a).unwrap();
        let mut m2 = mean.clone();
        truncate_mean(&mut m2, &cov, &set, DEFAULT_SKIP, &mut ws, &mut acted_b).unwrap();
        assert_eq!(m1, m2, "case {case}");
        assert_eq!(acted_a, acted_b, "case {case}");
        cuts += acted_a.len();
    }
    assert!(cuts > 150, "the cases must exercise many successive cuts ({cuts})");
}
