"""handfit.plot.parameter: estimate with its ±2σ band over frames (paper Fig. 15–18)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import handfit

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

import handfit.plot  # noqa: E402


@pytest.fixture(scope="module")
def sequence():
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(35.0)
    sim = handfit.Simulator(model, cons, shape, seed=7)
    mean, cov = handfit.RoughPrior().build(model, cons, sim.truth(0), shape)
    t = handfit.Tracker(model, cons, mean, cov, fixed_scale=1.0, process_noise=handfit.ProcessNoise(0.1, 0.001, 0.03))
    estimates, truths = [], []
    for _ in range(30):
        truth, obs = sim.next()
        estimates.append(t.step(obs))
        truths.append(truth)
    return model, estimates, np.array(truths)


def test_parameter_draws_estimate_band_and_truth(sequence, tmp_path: Path) -> None:
    model, estimates, truths = sequence
    ax = handfit.plot.parameter(estimates, "r_0_3", truth=35.0)
    line = ax.lines[0]
    np.testing.assert_array_equal(line.get_ydata(), [e["r_0_3"] for e in estimates])
    np.testing.assert_array_equal(line.get_xdata(), [e.frame for e in estimates])
    assert len(ax.collections) == 1  # the ±2σ band
    assert ax.get_xlabel() == "frame" and ax.get_ylabel() == "r_0_3"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["r_0_3", "±2σ", "truth"]
    ax.figure.savefig(tmp_path / "r_0_3.png")
    assert (tmp_path / "r_0_3.png").stat().st_size > 0
    plt.close(ax.figure)


def test_parameter_into_given_axes_with_truth_per_frame(sequence) -> None:
    model, estimates, truths = sequence
    fig, axes = plt.subplots(1, 2)
    i = model.index("theta_0_1")
    got = handfit.plot.parameter(estimates, "theta_0_1", truth=truths[:, i], ax=axes[0])
    assert got is axes[0]
    np.testing.assert_array_equal(got.lines[1].get_ydata(), truths[:, i])
    sf = handfit.plot.parameter(estimates, "r_1_2", ax=axes[1], scale_free=True, label="s r12")
    np.testing.assert_array_equal(sf.lines[0].get_ydata(), [e.scale_free["r_1_2"][0] for e in estimates])
    assert sf.get_ylabel() == "s r12"
    plt.close(fig)


def test_parameter_errors(sequence) -> None:
    _, estimates, _ = sequence
    with pytest.raises(ValueError, match="no estimates"):
        handfit.plot.parameter([], "r_0_3")
    with pytest.raises(ValueError, match="truth has shape"):
        handfit.plot.parameter(estimates, "r_0_3", truth=[1.0, 2.0])
    with pytest.raises(KeyError):
        handfit.plot.parameter(estimates, "r_7_1")
    with pytest.raises(KeyError):
        handfit.plot.parameter(estimates, "theta_0_1", scale_free=True)
    plt.close("all")
