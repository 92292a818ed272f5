"""Helpers shared by the Python tests (states and covariances for the two-finger model)."""

from __future__ import annotations

import numpy as np

import handfit


def generic_state(model: handfit.HandModel, rng: np.random.Generator | None = None) -> np.ndarray:
    """A state inside the joint limits where no line angle is near ±π (no wrapping).

    The hand points right (+u) with a slightly turned palm, fingers mildly flexed, the
    paper's 35 px hand shape, small velocities.
    """
    x = np.zeros(model.state_dim)
    x[model.index("tx")], x[model.index("ty")] = 110.0, 120.0
    q = np.array([0.97, 0.2, 0.1, 0.05])
    x[model.index("q0") : model.index("q3") + 1] = q
    for f in range(model.finger_count):
        x[model.index(f"theta_{f}_0")] = (-0.1, 0.1)[f % 2]
        for j, a in zip((1, 2, 3), (0.3, 0.4, 0.35)):
            x[model.index(f"theta_{f}_{j}")] = a
    shape = model.shape_slice
    if model.finger_count == 2:
        x[shape] = handfit.paper_hand_shape(35.0)
    else:
        lengths = np.tile([60.0, 40.0, 30.0], model.finger_count)
        x[shape] = np.concatenate([lengths, [80.0, 90.0, 20.0]])
    x[model.velocity_slice] = 0.01
    if rng is not None:
        x[model.pose_slice] += rng.normal(0.0, 0.02, size=x[model.pose_slice].shape)
    return x


def random_spd(rng: np.random.Generator, d: int, scale: float = 1.0) -> np.ndarray:
    """A random well-conditioned symmetric positive definite matrix."""
    a = rng.normal(size=(d, d))
    return scale * (a @ a.T / d + 0.5 * np.eye(d))


def state_cov(model: handfit.HandModel, rng: np.random.Generator) -> np.ndarray:
    """A covariance with per-group scales and some correlation, for the filter tests."""
    d = model.state_dim
    std = np.empty(d)
    for i, name in enumerate(model.state_names):
        base = name.removesuffix("_dot")
        if base in ("tx", "ty"):
            std[i] = 2.0
        elif base.startswith("q"):
            std[i] = 0.02
        elif base.startswith("theta"):
            std[i] = 0.05
        else:
            std[i] = 3.0
    c = random_spd(rng, d)
    c = c / np.sqrt(np.outer(np.diag(c), np.diag(c)))
    c = 0.7 * c + 0.3 * np.eye(d)
    return c * np.outer(std, std)
