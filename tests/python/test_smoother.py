"""FixedLagSmoother from Python: settings as errors, the window, and the consistency gain over
the filter on seeded sequences (mirrors crates/handfit-core/src/tracker/smoother/ and
tests/integration/consistency.rs)."""

from __future__ import annotations

import numpy as np
import pytest

import handfit

TRUE_NOISE = handfit.ObsNoise(position=1.0, angle=0.01, offset=1.0)
PROCESS_NOISE = handfit.ProcessNoise(translation=0.2, quaternion=0.002, angle=0.06)


def setup(seed: int):
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(40.0)
    sim = handfit.Simulator(model, cons, shape, seed=seed, noise=TRUE_NOISE)
    truth0 = sim.truth(0)
    mean, cov = handfit.RoughPrior().build(model, cons, truth0, handfit.paper_hand_shape(37.5))
    tracker = handfit.Tracker(model, cons, mean, cov, obs_noise=TRUE_NOISE, process_noise=PROCESS_NOISE)
    return model, sim, tracker, mean, cov


def test_settings_are_value_errors() -> None:
    model, _, tracker, mean, cov = setup(3)
    for kwargs in ({"lag": 0}, {"max_iterations": 0}):
        with pytest.raises(ValueError, match="smoother"):
            handfit.FixedLagSmoother(tracker, mean, cov, **kwargs)
    with pytest.raises(ValueError):
        handfit.FixedLagSmoother(tracker, mean[:-1], cov)


def test_window_fills_and_slides() -> None:
    _, sim, tracker, mean, cov = setup(3)
    s = handfit.FixedLagSmoother(tracker, mean, cov, lag=4)
    lens = []
    for _ in range(7):
        _, obs = sim.next()
        e = s.step(obs)
        lens.append(s.window_len)
        assert np.all(np.isfinite(e.mean))
        np.testing.assert_array_equal(e.cov, e.cov.T)
        assert np.all(np.linalg.eigvalsh(e.cov) > 0)
    # The window holds the last `lag` frames while solving; the first leaves after each solve.
    assert lens == [1, 2, 3, 3, 3, 3, 3]
    assert s.lag == 4 and s.last_iterations >= 1 and s.restarts == 0
    assert "FixedLagSmoother(lag=4" in repr(s)


@pytest.mark.parametrize("lag", [1, 2, 3])
def test_short_windows_report_finite_positive_definite_beliefs(lag: int) -> None:
    # A lag of 1 marginalises the window's only frame after each solve (an iterated filter);
    # every short window steps without a restart and keeps lag - 1 frames between steps.
    _, sim, tracker, mean, cov = setup(3)
    s = handfit.FixedLagSmoother(tracker, mean, cov, lag=lag)
    for k in range(8):
        _, obs = sim.next()
        e = s.step(obs)
        assert np.all(np.isfinite(e.mean)), f"frame {k}"
        np.testing.assert_array_equal(e.cov, e.cov.T)
        assert np.all(np.linalg.eigvalsh(e.cov) > 0), f"frame {k}"
        assert s.window_len == min(k + 1, lag - 1)
    assert s.restarts == 0


def test_smoother_shape_band_is_wider_where_the_filter_is_over_confident() -> None:
    # Over 20 frames the filter's shape block gains more information than the data hold;
    # relinearising the window at one estimate gives it back: the smoother's shape NEES
    # (summed over seeds) is the smaller, and its band is not narrower than the filter's.
    nees_s, nees_f = 0.0, 0.0
    for seed in range(4):
        model, sim, tracker, mean, cov = setup(100 + seed)
        s = handfit.FixedLagSmoother(tracker, mean, cov, lag=8)
        for _ in range(20):
            truth, obs = sim.next()
            e = s.step(obs)
        f = s.filter_estimate()
        sh = model.shape_slice
        for est, acc in ((e, "s"), (f, "f")):
            err = est.mean[sh] - truth[sh]
            v = float(err @ np.linalg.solve(est.cov[sh, sh], err))
            if acc == "s":
                nees_s += v
            else:
                nees_f += v
        assert np.trace(e.cov[sh, sh]) >= 0.9 * np.trace(f.cov[sh, sh])
    assert nees_s < nees_f, (nees_s, nees_f)


def test_constructor_defaults_are_the_cores() -> None:
    _, _, tracker, mean, cov = setup(3)
    s = handfit.FixedLagSmoother(tracker, mean, cov)
    assert s.lag == 10


def default_on_and_off(option: str):
    """The last of 12 frames' estimates with the default, `option=True` and `option=False`."""
    _, sim, tracker, mean, cov = setup(5)
    smoothers = [
        handfit.FixedLagSmoother(tracker, mean, cov, lag=6, **kw) for kw in ({}, {option: True}, {option: False})
    ]
    for _ in range(12):
        _, obs = sim.next()
        out = [s.step(obs) for s in smoothers]
    with pytest.raises(TypeError):
        handfit.FixedLagSmoother(tracker, mean, cov, **{option: "yes"})
    return out


def test_scale_invariant_motion_is_the_default_and_can_be_turned_off() -> None:
    # With the absolute acceleration prior the window's scale is pulled by the size of the
    # quaternion accelerations; the relative one leaves the scale to the priors. The same
    # frames give the same scale-free lengths closely (the observations pin them) but a
    # different scale.
    a, b, c = default_on_and_off("scale_invariant_motion")
    np.testing.assert_array_equal(a.mean, b.mean)
    assert abs(a.scale - c.scale) > 1e-4 * a.scale
    sf = lambda e: np.array([v for v, _ in e.scale_free.values()])  # noqa: E731
    np.testing.assert_allclose(sf(a), sf(c), rtol=0.05)


def test_constrained_is_the_default_and_can_be_turned_off() -> None:
    a, b, c = default_on_and_off("constrained")
    np.testing.assert_array_equal(a.mean, b.mean)
    assert not np.array_equal(a.mean, c.mean)


def test_a_fixed_scale_holds_in_the_window() -> None:
    model, sim, _, mean, cov = setup(3)
    cons = handfit.Constraints.paper_table1()
    fixed = handfit.Tracker(model, cons, mean, cov, fixed_scale=1.0, obs_noise=TRUE_NOISE, process_noise=PROCESS_NOISE)
    s = handfit.FixedLagSmoother(fixed, mean, cov, lag=4)
    for _ in range(8):
        _, obs = sim.next()
        e = s.step(obs)
        # The radial width left is the filter's placeholder, FIXED_SCALE_REL_STD = 1e-4 of the
        # scale (the window's belief is projected as the filter's is).
        assert abs(e.scale - 1.0) < 1e-4 and e.scale_std <= 1e-4 * (1 + 1e-6)
        assert np.all(np.linalg.eigvalsh(e.cov) > 0)



def test_truncate_reported_is_off_by_default_and_narrows_the_band() -> None:
    a, b, c = default_on_and_off("truncate_reported")
    np.testing.assert_array_equal(a.mean, c.mean)  # the default is off
    sh = handfit.HandModel.two_finger().shape_slice
    assert np.trace(b.cov) < np.trace(a.cov)
    assert np.trace(b.cov[sh, sh]) <= np.trace(a.cov[sh, sh]) * (1 + 1e-12)
    assert np.all(np.linalg.eigvalsh(b.cov) > 0)


def test_curvature_inflation_is_the_default_and_can_be_turned_off() -> None:
    # Without it the window's finger entries keep their plain noise, so the same frames give
    # another MAP (its iterations reweight the entries) and narrower flexion bands.
    a, b, c = default_on_and_off("curvature_inflation")
    np.testing.assert_array_equal(a.mean, b.mean)
    assert not np.array_equal(a.mean, c.mean)
    model = handfit.HandModel.two_finger()
    flex = [model.index(f"theta_{f}_{j}") for f in range(2) for j in range(1, 4)]
    assert sum(a.cov[i, i] for i in flex) > sum(c.cov[i, i] for i in flex)
