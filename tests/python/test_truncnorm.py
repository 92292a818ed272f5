"""truncnorm_moments and log_normal_mass against scipy (moderate range) and mpmath (tails).

Mirrors crates/handfit-core/src/truncnorm.rs.
"""

from __future__ import annotations

import itertools

import mpmath
import numpy as np
import pytest
from scipy import stats

import handfit

MEAN_RTOL = 1e-12  # relative to max(|mean|, std)
VAR_RTOL = 1e-10  # relative to the variance


def mp_moments(alpha: float, beta: float) -> tuple[float, float, float]:
    """Mean, variance and ln Z of N(0,1) truncated to [alpha, beta], at 50 digits.

    The mass is formed from the tail nearer zero (erfc is accurate in relative terms far
    out), so nothing cancels even at |alpha|, |beta| = 40.
    """
    with mpmath.workdps(50):
        a = mpmath.mpf(alpha) if np.isfinite(alpha) else (-mpmath.inf if alpha < 0 else mpmath.inf)
        b = mpmath.mpf(beta) if np.isfinite(beta) else (mpmath.inf if beta > 0 else -mpmath.inf)
        sign = 1
        if abs(a) > abs(b):  # reflect so that a is the bound nearer zero
            a, b, sign = -b, -a, -1
        r2 = mpmath.sqrt(2)
        if a >= 0:
            z = (mpmath.erfc(a / r2) - mpmath.erfc(b / r2)) / 2
        else:
            z = 1 - mpmath.erfc(-a / r2) / 2 - mpmath.erfc(b / r2) / 2
        pdf = lambda t: mpmath.npdf(t) if mpmath.isfinite(t) else mpmath.mpf(0)  # noqa: E731
        tpdf = lambda t: t * mpmath.npdf(t) if mpmath.isfinite(t) else mpmath.mpf(0)  # noqa: E731
        mean = (pdf(a) - pdf(b)) / z
        var = 1 + (tpdf(a) - tpdf(b)) / z - mean**2
        return float(sign * mean), float(var), float(mpmath.log(z))


def assert_moments(alpha: float, beta: float, mean_ref: float, var_ref: float) -> None:
    mean, var = handfit.truncnorm_moments(alpha, beta)
    scale = max(abs(mean_ref), np.sqrt(var_ref))
    assert abs(mean - mean_ref) <= MEAN_RTOL * scale, (alpha, beta, mean, mean_ref)
    assert abs(var - var_ref) <= VAR_RTOL * var_ref, (alpha, beta, var, var_ref)


MODERATE = [-np.inf, -4.0, -2.5, -1.0, -0.3, 0.0, 0.4, 1.0, 2.0, 3.5, np.inf]


@pytest.mark.parametrize("alpha,beta", [(a, b) for a, b in itertools.combinations(MODERATE, 2) if (a, b) != (-np.inf, np.inf)])
def test_moments_match_scipy(alpha: float, beta: float) -> None:
    mean_ref, var_ref = (float(v) for v in stats.truncnorm.stats(alpha, beta, moments="mv"))
    assert_moments(alpha, beta, mean_ref, var_ref)


TAILS = [
    (5.0, np.inf),
    (8.0, 9.0),
    (12.0, 12.5),
    (20.0, np.inf),
    (25.0, 40.0),
    (35.0, 36.0),
    (38.0, 40.0),
    (39.99, 40.0),
    (40.0, np.inf),
    (-np.inf, -40.0),
    (-40.0, -39.0),
    (-40.0, 40.0),
    (-40.0, 2.0),
    (-1e-3, 1e-3),
    (10.0, 10.000001),
    (-np.inf, -7.0),
    (-30.0, -29.5),
]


@pytest.mark.parametrize("alpha,beta", TAILS)
def test_moments_match_mpmath_in_the_tails(alpha: float, beta: float) -> None:
    mean_ref, var_ref, _ = mp_moments(alpha, beta)
    assert_moments(alpha, beta, mean_ref, var_ref)


def test_random_intervals_match_mpmath(rng: np.random.Generator) -> None:
    for _ in range(200):
        a, b = np.sort(rng.uniform(-40.0, 40.0, size=2))
        if rng.random() < 0.2:
            b = a + 10 ** rng.uniform(-6, 0)
        mean_ref, var_ref, _ = mp_moments(float(a), float(b))
        assert_moments(float(a), float(b), mean_ref, var_ref)


@pytest.mark.parametrize("alpha,beta", TAILS + [(-1.0, 2.0), (0.0, np.inf)])
def test_log_normal_mass_matches_mpmath(alpha: float, beta: float) -> None:
    _, _, log_z = mp_moments(alpha, beta)
    got = handfit.log_normal_mass(alpha, beta)
    assert abs(got - log_z) <= 1e-13 * max(1.0, abs(log_z)), (got, log_z)


def test_special_intervals() -> None:
    assert handfit.truncnorm_moments(-np.inf, np.inf) == (0.0, 1.0)
    assert handfit.truncnorm_moments(1.5, 1.5) == (1.5, 0.0)
    assert handfit.log_normal_mass(-np.inf, np.inf) == 0.0
    assert handfit.log_normal_mass(0.5, 0.5) == -np.inf
    mean, var = handfit.truncnorm_moments(0.0, np.inf)
    assert mean == pytest.approx(np.sqrt(2 / np.pi), rel=1e-15)
    assert var == pytest.approx(1 - 2 / np.pi, rel=1e-14)


def test_scalars_in_floats_out() -> None:
    mean, var = handfit.truncnorm_moments(0, 1)
    assert type(mean) is float and type(var) is float
    assert type(handfit.log_normal_mass(0, 1)) is float


def test_arrays_broadcast_elementwise() -> None:
    alpha = np.array([[-1.0], [0.0], [2.0]])
    beta = np.array([2.5, 3.0, np.inf, 4.0])
    mean, var = handfit.truncnorm_moments(alpha, beta)
    assert mean.shape == var.shape == (3, 4)
    for i, j in itertools.product(range(3), range(4)):
        m, v = handfit.truncnorm_moments(float(alpha[i, 0]), float(beta[j]))
        assert mean[i, j] == m and var[i, j] == v
    lz = handfit.log_normal_mass([0.0, 1.0], 2.0)
    assert lz.shape == (2,)
    assert lz[1] == handfit.log_normal_mass(1.0, 2.0)


@pytest.mark.parametrize("alpha,beta", [(1.0, 0.0), (np.nan, 1.0), (0.0, np.nan), (np.inf, np.inf)])
def test_invalid_bounds_raise(alpha: float, beta: float) -> None:
    with pytest.raises(handfit.HandfitValueError, match="alpha"):
        handfit.truncnorm_moments(alpha, beta)


def test_invalid_bound_in_array_names_its_index() -> None:
    with pytest.raises(ValueError, match="flat index 2"):
        handfit.truncnorm_moments([0.0, 0.0, 3.0], [1.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="cannot be broadcast"):
        handfit.truncnorm_moments([0.0, 1.0], [1.0, 2.0, 3.0])
