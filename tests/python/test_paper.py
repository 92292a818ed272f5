"""The paper's experiment from Python (§6–7, DESIGN.md §9), mirroring
tests/integration/paper.rs and its set-up in tests/integration/common.rs.

Two fingers, Table 1, true noise 1 px / 0.01 rad / 1 px, filter variance twice the true
one, the same rough initial shape for two hands whose r_0_3 is 35 and 40 px, 55 frames
after the first. The thresholds are those of the Rust test. The paper's single-draw criteria
that the data do not meet are measured results in docs/findings/paper-experiment.md
(`cargo run --release --example paper_draws -- single-draw`), not tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import List

import numpy as np
import pytest

import handfit

TRUE_NOISE = handfit.ObsNoise(position=1.0, angle=0.01, offset=1.0)
VARIANCE_FACTOR = 2.0
FRAMES = 56
SIM_SEED = 7
# About twice the rms acceleration of the simulated motion (tests/integration/common.rs).
PROCESS_NOISE = handfit.ProcessNoise(translation=0.2, quaternion=0.002, angle=0.06)
LENGTHS = [f"r_{f}_{k}" for f in range(2) for k in (1, 2, 3)]

# Acceptance thresholds (as in tests/integration/paper.rs).
R03_MAX_ERROR_PX = 1.0  # final |r_0_3 − truth|, fixed scale; |s·r_0_3 − s·truth|, free scale
FLEXION_RMSE_MAX_DEG = 2.0  # flexion angles θ_f1..θ_f3, frames 10–55, fixed scale
COVERAGE_FREE = 0.90  # fraction of frames ≥ 5 with the absolute length inside ±2σ, free scale
MIN_SCALE_STD = 0.01  # with the scale free the absolute lengths stay uncertain along it

@dataclass
class Run:
    model: handfit.HandModel
    estimates: List[handfit.Estimate]
    truths: List[np.ndarray]

    def coverage(self, name: str, start: int = 5) -> float:
        i = self.model.index(name)
        inside = [abs(e.mean[i] - t[i]) <= 2.0 * e.std_of(name) for e, t in zip(self.estimates[start:], self.truths[start:])]
        return float(np.mean(inside))

    def angle_rmse_deg(self, joints: range) -> float:
        idx = [self.model.index(f"theta_{f}_{j}") for f in range(2) for j in joints]
        err = [e.mean[idx] - t[idx] for e, t in zip(self.estimates[10:], self.truths[10:])]
        return float(np.degrees(np.sqrt(np.mean(np.square(err)))))


def true_scale(x: np.ndarray, model: handfit.HandModel) -> float:
    q = x[model.index("q0") : model.index("q3") + 1]
    return float(q @ q)


@lru_cache(maxsize=None)
def run(r03: float, fixed_scale: bool) -> Run:
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    rng = np.random.default_rng(SIM_SEED ^ 0x5EED)
    shape = handfit.paper_hand_shape(r03)
    mean, cov = handfit.RoughPrior().build(model, cons, np.zeros(model.state_dim), shape)
    sim = handfit.Simulator(model, cons, shape, seed=SIM_SEED, noise=TRUE_NOISE)
    truth0 = sim.truth(0)
    motion = np.r_[np.arange(model.state_dim)[model.pose_slice], np.arange(model.state_dim)[model.velocity_slice]]
    mean[motion] = truth0[motion] + rng.normal(0.0, np.sqrt(np.diag(cov)[motion]))
    tracker = handfit.Tracker(
        model,
        cons,
        mean,
        cov,
        obs_noise=TRUE_NOISE.scaled_variance(VARIANCE_FACTOR),
        process_noise=PROCESS_NOISE,
        fixed_scale=1.0 if fixed_scale else None,
    )
    estimates, truths = [], []
    for k in range(FRAMES):
        truth, obs = sim.next()
        if k == 0:
            tracker.update(obs)
            estimates.append(tracker.estimate())
        else:
            estimates.append(tracker.step(obs))
        truths.append(truth)
    return Run(model, estimates, truths)


@pytest.mark.parametrize("r03", [35.0, 40.0])
def test_fixed_scale_r03_converges_to_each_hands_own_truth(r03: float) -> None:
    r = run(r03, True)
    e, t = r.estimates[-1], r.truths[-1]
    assert t[r.model.index("r_0_3")] == r03
    err = e["r_0_3"] - r03
    assert abs(err) <= R03_MAX_ERROR_PX, f"hand r_0_3 = {r03}: r_0_3 error {err:+.3f} px"
    # Each hand ends nearer its own truth than the other hand's.
    assert abs(e["r_0_3"] - r03) < abs(e["r_0_3"] - (75.0 - r03))


@pytest.mark.parametrize("r03", [35.0, 40.0])
def test_fixed_scale_flexion_rmse(r03: float) -> None:
    rmse = run(r03, True).angle_rmse_deg(range(1, 4))
    assert rmse < FLEXION_RMSE_MAX_DEG, f"flexion RMSE {rmse:.3f}°"


@pytest.mark.parametrize("r03", [35.0, 40.0])
def test_scale_free_r03_tracks_its_truth(r03: float) -> None:
    r = run(r03, False)
    e, t = r.estimates[-1], r.truths[-1]
    value, std = e.scale_free["r_0_3"]
    err = value - true_scale(t, r.model) * t[r.model.index("r_0_3")]
    assert abs(err) <= R03_MAX_ERROR_PX, f"s·r_0_3 error {err:+.3f} px (2σ {2 * std:.3f})"
    assert e.scale_std > MIN_SCALE_STD


def test_scale_free_absolute_r03_band_covers_truth_for_the_hand_at_the_prior_centre() -> None:
    # Hand 35 sits at the rough prior's centre. Hand 40's band covers its truth on 0–100 % of
    # the frames depending on the initial-pose draw (12 numpy draws: 0, 0, 0, 0, 0, 22, 39, 92,
    # 92, 98, 100, 100 %): docs/findings/paper-experiment.md.
    assert run(35.0, False).coverage("r_0_3") >= COVERAGE_FREE


def test_estimates_are_consistent_views(model: handfit.HandModel) -> None:
    """Estimate fields agree with each other on a real run."""
    e = run(35.0, False).estimates[-1]
    np.testing.assert_array_equal(e.std, np.sqrt(np.diag(e.cov)))
    q = e.mean[model.index("q0") : model.index("q3") + 1]
    assert e.scale == pytest.approx(q @ q, rel=1e-14)
    assert list(e.scale_free) == model.state_names[model.shape_slice]
    for name, (value, _) in e.scale_free.items():
        assert value == pytest.approx(e.scale * e[name], rel=1e-14)
    assert sum(h.weight for h in e.hypotheses) == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_array_equal(e.hypotheses[0].mean, e.mean)
