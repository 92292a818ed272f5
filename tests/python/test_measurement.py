"""Observation, project and jacobian: the record's arrays, the entry order, and the
analytic Jacobian against central finite differences.

Mirrors crates/handfit-core/src/observation.rs and measurement.rs.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import generic_state

import handfit


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_project_gives_every_entry(model: handfit.HandModel) -> None:
    x = generic_state(model)
    obs = handfit.project(model, x)
    assert obs.fingers == 2
    np.testing.assert_array_equal(obs.wrist, x[:2])
    assert obs.joints.shape == (2, 4, 2) and obs.axes.shape == (2, 4, 2) and obs.palm_lines.shape == (2, 2)
    assert not np.isnan(obs.joints).any() and not np.isnan(obs.axes).any()
    assert obs.entry_count == 2 + 2 * 8 + 2 * 8 + 4
    # The axis of segment j ≥ 1 points from p_f(j-1) to p_fj.
    z = obs.joints[0, 3] - obs.joints[0, 2]
    assert obs.axes[0, 3, 0] == pytest.approx(np.arctan2(z[1], z[0]), abs=1e-12)


def test_observation_nan_marks_missing(model: handfit.HandModel) -> None:
    full = handfit.project(model, generic_state(model))
    joints = full.joints.copy()
    joints[1, 2] = np.nan
    obs = handfit.Observation(wrist=None, joints=joints, axes=None, palm_lines=full.palm_lines)
    assert obs.entry_count == 2 * 7 + 4
    assert np.isnan(obs.wrist).all() and np.isnan(obs.axes).all()
    np.testing.assert_array_equal(np.isnan(obs.joints), np.isnan(joints))
    assert obs == handfit.Observation(joints=joints, palm_lines=full.palm_lines)
    empty = handfit.Observation(fingers=2)
    assert empty.is_empty() and empty.joints.shape == (2, 4, 2)
    assert handfit.Observation.empty().is_empty()


def test_observation_per_entry_std(model: handfit.HandModel) -> None:
    full = handfit.project(model, generic_state(model))
    axes_std = np.full((2, 4, 2), np.nan)
    axes_std[0, 1] = (0.02, 1.5)
    obs = handfit.Observation(full.wrist, full.joints, full.axes, wrist_std=0.5, axes_std=axes_std)
    assert obs.wrist_std == 0.5
    np.testing.assert_array_equal(obs.axes_std, axes_std)
    assert np.isnan(obs.joints_std).all()


def test_entry_order_and_values(model: handfit.HandModel) -> None:
    x = generic_state(model)
    obs = handfit.project(model, x)
    labels = handfit.entry_labels(model, x, obs)
    assert labels[:2] == ["wrist.u", "wrist.v"]
    assert labels[2:4] == ["joint_0_0.u", "joint_0_0.v"]
    assert labels[10:12] == ["axis_0_0.alpha", "axis_0_0.rho"]
    assert labels[-2:] == ["palm_line_1.alpha", "palm_line_1.rho"]
    y = handfit.observed_entries(model, x, obs)
    h = handfit.predict_entries(model, x, obs)
    np.testing.assert_allclose(y, h, rtol=0, atol=1e-12)
    assert handfit.jacobian(model, x, obs).shape == (len(labels), model.state_dim)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobian_matches_finite_differences(model: handfit.HandModel, seed: int) -> None:
    x = generic_state(model, np.random.default_rng(seed))
    obs = handfit.project(model, x)
    jac = handfit.jacobian(model, x, obs)
    labels = handfit.entry_labels(model, x, obs)
    is_angle = np.array([label.endswith(".alpha") for label in labels])
    fd = np.empty_like(jac)
    for i in range(model.state_dim):
        h = 1e-6 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        d = handfit.predict_entries(model, xp, obs) - handfit.predict_entries(model, xm, obs)
        d[is_angle] = wrap(d[is_angle])
        fd[:, i] = d / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.abs(jac).max())
    # Velocities do not enter h.
    assert not jac[:, model.velocity_slice].any()


def test_jacobian_of_five_finger_model() -> None:
    m = handfit.HandModel.five_finger()
    from helpers import generic_state as gs

    x = gs(m)
    obs = handfit.project(m, x)
    jac = handfit.jacobian(m, x, obs)
    assert jac.shape == (obs.entry_count, 70)
