"""truncate_gaussian against Monte Carlo (rejection sampling) and its skip rule.

Mirrors crates/handfit-core/src/truncation.rs.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_spd

import handfit

SAMPLES = 400_000


def rejection_moments(rng, mean, cov, phi, lower, upper):
    """Sample mean and covariance of N(mean, cov) restricted to lower ≤ phi x ≤ upper."""
    x = rng.multivariate_normal(mean, cov, size=SAMPLES)
    v = x @ np.atleast_2d(phi).T
    keep = np.all((v >= lower) & (v <= upper), axis=1)
    kept = x[keep]
    assert len(kept) > 20_000, "too few samples kept for a meaningful comparison"
    return kept.mean(axis=0), np.cov(kept, rowvar=False), len(kept)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("bounds", [(-np.inf, 0.3), (-0.5, 0.8), (0.2, np.inf)])
def test_single_constraint_matches_rejection_sampling(rng: np.random.Generator, d: int, bounds) -> None:
    mean = rng.normal(size=d)
    cov = random_spd(rng, d)
    phi = rng.normal(size=(1, d))
    sigma = float(np.sqrt(phi[0] @ cov @ phi[0]))
    lower, upper = (np.array([b * sigma + phi[0] @ mean]) for b in bounds)
    m, c = handfit.truncate_gaussian(mean, cov, phi, lower, upper)
    m_mc, c_mc, n = rejection_moments(rng, mean, cov, phi, lower, upper)
    # Monte Carlo standard errors, with a 5σ margin.
    se_mean = np.sqrt(np.diag(c_mc) / n)
    assert np.all(np.abs(m - m_mc) <= 5 * se_mean + 1e-12), (m, m_mc)
    se_cov = np.sqrt((np.outer(np.diag(c_mc), np.diag(c_mc)) + c_mc**2) / n)
    assert np.all(np.abs(c - c_mc) <= 5 * se_cov), (c, c_mc)
    assert np.allclose(c, c.T, rtol=0, atol=0)


def test_independent_constraints_match_rejection_sampling(rng: np.random.Generator) -> None:
    """Constraints on independent coordinates: sequential truncation is exact."""
    mean = np.array([0.2, -0.4, 1.0])
    cov = np.diag([1.0, 0.5, 2.0])
    phi = np.eye(3)[:2]
    lower, upper = np.array([-0.2, -np.inf]), np.array([1.5, -0.6])
    m, c = handfit.truncate_gaussian(mean, cov, phi, lower, upper)
    m_mc, c_mc, n = rejection_moments(rng, mean, cov, phi, lower, upper)
    assert np.allclose(m, m_mc, atol=5 * np.sqrt(np.diag(c_mc).max() / n))
    assert np.allclose(c, c_mc, atol=0.01)
    assert m[2] == mean[2] and c[2, 2] == cov[2, 2]


def test_far_constraints_are_skipped(rng: np.random.Generator) -> None:
    mean, cov = np.zeros(3), random_spd(rng, 3)
    phi = np.array([[1.0, 0.0, 0.0]])
    sigma = np.sqrt(cov[0, 0])
    m, c = handfit.truncate_gaussian(mean, cov, phi, [-3.5 * sigma], [3.5 * sigma])
    assert np.array_equal(m, mean) and np.array_equal(c, (cov + cov.T) / 2)
    m, c = handfit.truncate_gaussian(mean, cov, phi, [-3.5 * sigma], [3.5 * sigma], skip=4.0)
    assert c[0, 0] < cov[0, 0]


def test_tracker_truncation_pulls_the_mean_inside(rng: np.random.Generator) -> None:
    """Tracker.truncate cuts a prediction that sits on a bound: the mean moves inside and
    the variance along the constraint shrinks."""
    from helpers import generic_state, state_cov

    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    x = generic_state(model)
    i = model.index("theta_0_1")
    x[i] = 0.0  # on the flexion limit 0 ≤ θ: half the mass is outside
    p = state_cov(model, rng)
    t = handfit.Tracker(model, cons, x, p, max_hypotheses=1)
    t.truncate()
    # The reported belief is refreshed by update (see test_tracker's STALE_AFTER_PREDICT).
    t.update(handfit.Observation.empty(2))
    assert t.mean[i] > 0.0
    assert t.cov[i, i] < p[i, i]
    m, c = handfit.truncate_gaussian(x, p, *cons.to_arrays())
    assert m[i] > 0.0 and c[i, i] < p[i, i]


def numpy_reference():
    """benches/numpy_ref.py, the plain-numpy reference of benches/compare.py."""
    import sys
    from pathlib import Path

    benches = str(Path(__file__).resolve().parents[2] / "benches")
    if benches not in sys.path:
        sys.path.insert(0, benches)
    import numpy_ref

    return numpy_ref


@pytest.mark.parametrize("k", [1e-300, 1e-100, 1e-13, 1.0, 3.0, 1e100, 1e155, 1e300])
def test_the_numpy_reference_truncation_is_scale_free_like_handfit(k: float) -> None:
    # k·x ∈ [0, k] on N(0, 1) is x ∈ [0, 1] for every k: the reference (rank-one and the
    # paper's eigendecomposition form) normalises each row as DESIGN.md §6 says, so it agrees
    # with handfit's truncation instead of skipping tiny rows or overflowing on huge ones.
    ref = numpy_reference()
    phi, lower, upper = np.array([[k]]), np.array([0.0]), np.array([k])
    expected = handfit.truncate_gaussian(np.zeros(1), np.eye(1), phi, lower, upper)
    unit = handfit.truncate_gaussian(np.zeros(1), np.eye(1), np.eye(1), lower, np.ones(1))
    for cut in (ref.truncate, ref.truncate_eigen):
        x, p = cut(np.zeros(1), np.eye(1), ref.ConstraintArrays(phi, lower, upper))
        np.testing.assert_allclose(x, expected[0], rtol=1e-9)
        np.testing.assert_allclose(p, expected[1], rtol=1e-9)
        np.testing.assert_allclose(x, unit[0], rtol=1e-9)


def test_the_numpy_reference_cuts_scaled_rows_as_unit_rows(rng: np.random.Generator) -> None:
    # Several rows on a correlated prior, each row and its bounds scaled by 10^U(−150, 150):
    # the reference's result does not change, and ordinary rows keep every bit.
    ref = numpy_reference()
    d = 4
    mean, cov = rng.normal(size=d), random_spd(rng, d)
    phi = rng.normal(size=(3, d))
    lower, upper = phi @ mean - 0.5, phi @ mean + 1.5
    base = ref.truncate(mean, cov, ref.ConstraintArrays(phi, lower, upper))
    for _ in range(20):
        s = 10.0 ** rng.uniform(-150, 150, size=3)
        scaled = ref.ConstraintArrays(phi * s[:, None], lower * s, upper * s)
        x, p = ref.truncate(mean, cov, scaled)
        np.testing.assert_allclose(x, base[0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(p, base[1], rtol=1e-9, atol=1e-12)
    twice = ref.ConstraintArrays(phi * 2.0, lower * 2.0, upper * 2.0)
    x, p = ref.truncate(mean, cov, twice)
    assert np.array_equal(x, base[0]) and np.array_equal(p, base[1])
