use super::*;
use crate::constraints::Constraint;
use crate::layout::StateLayout;
use crate::testing::{gaussian_of_dim, random_spd};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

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

/// One sequential pass (what [`truncate_reference`] reproduces), on copies.
fn sequential_pass(
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    set: &ConstraintSet,
) -> (DVector<f64>, DMatrix<f64>, usize) {
    let (mut m, mut c, mut acted) = (mean.clone(), cov.clone(), Vec::new());
    truncate_sequential(&mut m, &mut c, set, DEFAULT_SKIP, &mut TruncationWorkspace::default(), &mut acted).unwrap();
    (m, c, acted.len())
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
        let (m1, c1, _) = sequential_pass(&mean, &cov, &set);
        let Gaussian { mean: m2, cov: c2 } = truncate_reference(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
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
        let (m1, c1, acted) = sequential_pass(&mean, &cov, &set);
        let Gaussian { mean: m2, cov: c2 } = truncate_reference(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        assert!((&m1 - &m2).amax() < 1e-9, "case {case}: mean differs by {}", (&m1 - &m2).amax());
        assert!((&c1 - &c2).amax() < 1e-9, "case {case}: cov differs by {}", (&c1 - &c2).amax());
        assert_spd(&c1);
        many += usize::from(acted > 8);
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
    let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted } =
        truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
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
    let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted } =
        truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
    assert!(acted.is_empty());
    assert_eq!(m, mean);
    assert_eq!(c, cov);
    // With a larger variance it acts, shrinks the variance along r_0_1, keeps the mean
    // (symmetric interval), and moves the correlated r_0_2 variance too.
    cov[(l.r(0, 1), l.r(0, 1))] = 25.0;
    let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted } =
        truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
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
    let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted } =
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
    let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted: _ } =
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

/// `lower ≤ Σ coef·x_i ≤ upper` over the given terms, as a one-constraint set.
fn one_row(d: usize, terms: Vec<(usize, f64)>, lower: Option<f64>, upper: Option<f64>) -> ConstraintSet {
    let mut set = ConstraintSet::new(d);
    set.push(Constraint { label: "row".into(), terms, lower, upper }).unwrap();
    set
}

/// `φᵀ v` for a one-constraint set's row.
fn row_value(set: &ConstraintSet, v: &DVector<f64>) -> f64 {
    set.get(0).value(v.as_slice())
}

/// `φᵀ Q φ` for a one-constraint set's row.
fn row_variance(set: &ConstraintSet, q: &DMatrix<f64>) -> f64 {
    let c = set.get(0);
    c.terms().map(|(i, a)| c.terms().map(|(j, b)| a * b * q[(i, j)]).sum::<f64>()).sum()
}

#[test]
fn a_scaled_row_cuts_as_the_unit_row() {
    // N(0, 1) cut to [0, 1]: mean φ(0) − φ(1) over Φ(1) − Φ(0) = 0.4599, variance 0.0797,
    // whatever factor the row and its bounds carry.
    let (mean, cov) = (DVector::from_vec(vec![0.0]), DMatrix::from_element(1, 1, 1.0));
    let Truncated { gaussian: Gaussian { mean: m1, cov: c1 }, acted: _ } =
        truncate_gaussian(&mean, &cov, &one_row(1, vec![(0, 1.0)], Some(0.0), Some(1.0)), 3.0).unwrap();
    assert!((m1[0] - 0.459_862).abs() < 1e-6 && (c1[(0, 0)] - 0.079_7).abs() < 1e-4, "{m1} {c1}");
    for k in [1e-300, 1e-200, 1e-13, 1e-12, 3e-7, 7.0, 1e155, 1e200, 1e300] {
        let set = one_row(1, vec![(0, k)], Some(0.0), Some(k));
        let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted } =
            truncate_gaussian(&mean, &cov, &set, 3.0).unwrap();
        assert_eq!(acted.len(), 1, "k = {k:e}");
        assert!((m[0] - m1[0]).abs() < 1e-14, "k = {k:e}: mean {} vs {}", m[0], m1[0]);
        assert!((c[(0, 0)] - c1[(0, 0)]).abs() < 1e-14, "k = {k:e}: variance {} vs {}", c[(0, 0)], c1[(0, 0)]);
    }
}

#[test]
fn a_tiny_prior_far_outside_its_bounds_is_pulled_onto_them() {
    // N(5, 1e-24) cut to [−1, 1]: the mean is 4e12 σ above the upper bound.
    for var in [1e-24, 1e-30, 1e-60] {
        let set = one_row(1, vec![(0, 1.0)], Some(-1.0), Some(1.0));
        let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted } =
            truncate_gaussian(&DVector::from_vec(vec![5.0]), &DMatrix::from_element(1, 1, var), &set, 3.0).unwrap();
        assert_eq!(acted.len(), 1, "prior variance {var:e}");
        assert!(m[0] <= 1.0 && m[0] > 1.0 - 1e-9, "prior variance {var:e}: mean {}", m[0]);
        assert!(c[(0, 0)] > 0.0 && c[(0, 0)] <= var, "prior variance {var:e}: variance {}", c[(0, 0)]);
    }
}

#[test]
fn a_huge_prior_variance_tends_to_the_uniform() {
    // N(0, s²) cut to [−1, 1] tends to U(−1, 1) (variance 1/3) as s → ∞; its variance is
    // 1/3 − O(1/s²).
    for var in [1e12, 3e15, 1e20, 7e40, 1e100, 1e300] {
        let set = one_row(1, vec![(0, 1.0)], Some(-1.0), Some(1.0));
        let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted: _ } =
            truncate_gaussian(&DVector::from_vec(vec![0.25]), &DMatrix::from_element(1, 1, var), &set, 3.0).unwrap();
        assert!(m[0].abs() < 1e-9, "prior variance {var:e}: mean {}", m[0]);
        assert!((c[(0, 0)] - 1.0 / 3.0).abs() < 1e-9, "prior variance {var:e}: variance {}", c[(0, 0)]);
    }
}

#[test]
fn a_correlated_box_far_away_ends_inside_it() {
    // x0, x1 ∈ [−1, 1] on a prior with correlation 0.9 whose mean is 1e8 σ away.
    let mut set = one_row(2, vec![(0, 1.0)], Some(-1.0), Some(1.0));
    set.push(Constraint { label: "x1".into(), terms: vec![(1, 1.0)], lower: Some(-1.0), upper: Some(1.0) }).unwrap();
    let cov = DMatrix::from_row_slice(2, 2, &[1.0, 0.9, 0.9, 1.0]);
    for (far, sign) in [(1e8, 1.0), (1e8, -1.0), (1e4, 1.0), (1e12, 1.0)] {
        let mean = DVector::from_vec(vec![sign * far, -sign * 0.5 * far]);
        let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted: _ } =
            truncate_gaussian(&mean, &cov, &set, 3.0).unwrap();
        for i in 0..2 {
            assert!(m[i].abs() <= 1.0, "mean {far:e} away: x{i} = {}", m[i]);
        }
        assert!(c.iter().all(|v| v.is_finite()), "{c}");
    }
}

/// Over random correlated boxes `|x_i| ≤ 1` whose means lie 0.1 to 1e8 σ away: the
/// worst violation, as a fraction of the slab's width, that one sequential pass leaves and
/// that [`truncate_gaussian`] leaves, how many boxes the pass leaves violated, and the
/// most settling passes used.
fn box_overshoot(cases: usize, rng: &mut StdRng) -> BoxFigures {
    let mut f = BoxFigures::default();
    for _ in 0..cases {
        let d = rng.random_range(2..6);
        let a = DMatrix::from_fn(d, d, |_, _| rng.sample::<f64, _>(StandardNormal));
        let cov = &a * a.transpose() + DMatrix::identity(d, d) * 10f64.powf(rng.random_range(-3.0..0.0));
        let sd = cov.diagonal().map(f64::sqrt);
        let far = 10f64.powf(rng.random_range(-1.0..8.0));
        let mean = DVector::from_fn(d, |i, _| rng.sample::<f64, _>(StandardNormal) * far * sd[i]);
        let mut set = ConstraintSet::new(d);
        for i in 0..d {
            set.push(Constraint { label: format!("x{i}"), terms: vec![(i, 1.0)], lower: Some(-1.0), upper: Some(1.0) })
                .unwrap();
        }
        let over = |m: &DVector<f64>| m.iter().map(|x| (x.abs() - 1.0).max(0.0) / 2.0).fold(0.0, f64::max);
        let (m1, _, first) = sequential_pass(&mean, &cov, &set);
        let Truncated { gaussian: Gaussian { mean: m, cov: _ }, acted } =
            truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        f.one_pass = f.one_pass.max(over(&m1));
        f.violated += usize::from(over(&m1) > 0.0);
        f.settled = f.settled.max(over(&m));
        f.extra_cuts = f.extra_cuts.max(acted.len() - first);
    }
    f
}

/// What [`box_overshoot`] measures.
#[derive(Debug, Default)]
struct BoxFigures {
    one_pass: f64,
    violated: usize,
    settled: f64,
    extra_cuts: usize,
}

/// Prints the figures DESIGN.md §6 quotes:
/// `cargo test --release -p handfit-core --lib box_cuts -- --nocapture`.
#[test]
fn sequential_box_cuts_are_settled_until_every_row_holds() {
    let cases = 20_000;
    let f = box_overshoot(cases, &mut StdRng::seed_from_u64(41));
    println!(
        "{cases} random correlated boxes: one pass leaves {} violated, worst by {:.3e} of the width; \
         settled: worst {:.3e}, at most {} extra cuts",
        f.violated, f.one_pass, f.settled, f.extra_cuts
    );
    assert!(f.violated > cases / 10, "the measurement must exercise the overshoot");
    assert_eq!(f.settled, 0.0, "{f:?}");
}

/// `set` with each row's bounds moved to contain 0 (so the set is feasible).
fn feasible(set: &ConstraintSet) -> ConstraintSet {
    let mut out = ConstraintSet::new(set.dim());
    for c in set.iter() {
        let (lower, upper) = (-c.lower.abs(), c.upper.abs());
        out.push(Constraint {
            label: c.label.to_string(),
            terms: c.terms().collect(),
            lower: lower.is_finite().then_some(lower),
            upper: upper.is_finite().then_some(upper),
        })
        .unwrap();
    }
    out
}

/// `set` with row `k`'s coefficients and bounds multiplied by `factor`.
fn scaled_row(set: &ConstraintSet, k: usize, factor: f64) -> ConstraintSet {
    let mut out = ConstraintSet::new(set.dim());
    for (n, c) in set.iter().enumerate() {
        let f = if n == k { factor } else { 1.0 };
        let bound = |b: f64| b.is_finite().then_some(b * f);
        out.push(Constraint {
            label: c.label.to_string(),
            terms: c.terms().map(|(i, a)| (i, a * f)).collect(),
            lower: bound(c.lower),
            upper: bound(c.upper),
        })
        .unwrap();
    }
    out
}

/// `Σ |φᵢ φⱼ Qᵢⱼ|`: the size of the entries that `φᵀQφ` sums (its rounding scale).
fn row_magnitude(set: &ConstraintSet, q: &DMatrix<f64>) -> f64 {
    let c = set.get(0);
    c.terms().map(|(i, a)| c.terms().map(|(j, b)| (a * b * q[(i, j)]).abs()).sum::<f64>()).sum()
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(2000))]

    #[test]
    fn scaling_a_row_and_its_bounds_changes_nothing(
        Gaussian { mean, cov } in gaussian_of_dim(2..5), seed in 0u64..u64::MAX, rows in 1usize..4,
        which in 0usize..3, log_factor in -150.0..150.0f64,
    ) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = mean.len();
        let set = feasible(&random_set(d, rows, &mut rng));
        let scaled = scaled_row(&set, which % rows, 10f64.powf(log_factor));
        let Truncated { gaussian: Gaussian { mean: m1, cov: c1 }, acted: _ } = truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        let Truncated { gaussian: Gaussian { mean: m2, cov: c2 }, acted: _ } = truncate_gaussian(&mean, &cov, &scaled, DEFAULT_SKIP).unwrap();
        // The scaled coefficients round differently (the factor is not a power of two); an
        // unnormalised row is off by far more, or not cut at all.
        proptest::prop_assert!((&m1 - &m2).amax() <= 1e-9 * (1.0 + m1.amax()), "{} vs {}", m1, m2);
        proptest::prop_assert!((&c1 - &c2).amax() <= 1e-9 * cov.amax(), "{} vs {}", c1, c2);
    }

    #[test]
    fn one_constraint_lands_inside_its_bounds_and_narrows(
        unit in gaussian_of_dim(1..4), seed in 0u64..u64::MAX, log_var in -30.0..30.0f64,
        log_far in -1.0..8.0f64, log_coef in -100.0..100.0f64, log_width in -6.0..2.0f64,
        two_sided in proptest::bool::ANY,
    ) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = unit.mean.len();
        let cov = unit.cov * 10f64.powf(log_var);
        let sd = 10f64.powf(log_var / 2.0);
        let mean = unit.mean * sd;
        let k = 10f64.powf(log_coef);
        let mut terms = vec![(0, k * rng.random_range(0.5..2.0))];
        if d > 1 && rng.random_bool(0.5) {
            terms.push((d - 1, -k * rng.random_range(0.5..2.0)));
        }
        // Bounds `far` of the form's σ away from its mean, on a random side.
        let probe = one_row(d, terms.clone(), Some(0.0), None);
        let (value, sigma) = (row_value(&probe, &mean), row_variance(&probe, &cov).sqrt());
        let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let near = value + side * 10f64.powf(log_far) * sigma;
        let width = 10f64.powf(log_width) * sigma;
        let (lower, upper) = match (two_sided, side > 0.0) {
            (true, _) => (Some(near.min(near + side * width)), Some(near.max(near + side * width))),
            (false, true) => (Some(near), None),
            (false, false) => (None, Some(near)),
        };
        let set = one_row(d, terms, lower, upper);
        let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted: _ } = truncate_gaussian(&mean, &cov, &set, DEFAULT_SKIP).unwrap();
        let got = row_value(&set, &m);
        let (l, u) = (lower.unwrap_or(f64::NEG_INFINITY), upper.unwrap_or(f64::INFINITY));
        // Inside up to the rounding of φᵀx itself.
        let slack = 8.0 * f64::EPSILON * set.get(0).terms().map(|(i, a)| (a * m[i]).abs()).sum::<f64>();
        proptest::prop_assert!(l - slack <= got && got <= u + slack, "{} outside [{}, {}]", got, l, u);
        let (before, after) = (row_variance(&set, &cov), row_variance(&set, &c));
        let noise = 16.0 * f64::EPSILON * row_magnitude(&set, &cov);
        proptest::prop_assert!(after <= before + noise, "variance {} > prior {}", after, before);
        if two_sided {
            let w = u - l;
            proptest::prop_assert!(after <= w * w / 4.0 + noise, "variance {} > (b − a)²/4 = {}", after, w * w / 4.0);
        }
        proptest::prop_assert!(c.iter().all(|v| v.is_finite()) && m.iter().all(|v| v.is_finite()));
    }
}
