"""HandModel and Constraints: presets, state names, TOML round trips, building by name.

Mirrors crates/handfit-core/src/model.rs, layout.rs and constraints/.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import handfit


def test_two_finger_state_layout(model: handfit.HandModel) -> None:
    assert model.finger_count == 2 and model.state_dim == 37
    names = model.state_names
    assert len(names) == 37 and len(set(names)) == 37
    pose = ["tx", "ty", "q0", "q1", "q2", "q3"] + [f"theta_{f}_{j}" for f in range(2) for j in range(4)]
    shape = [f"r_{f}_{k}" for f in range(2) for k in (1, 2, 3)] + ["palm_w", "palm_h", "palm_d"]
    assert names == pose + [p + "_dot" for p in pose] + shape
    assert names[model.pose_slice] == pose
    assert names[model.velocity_slice] == [p + "_dot" for p in pose]
    assert names[model.shape_slice] == shape
    assert all(model.index(n) == i for i, n in enumerate(names))


def test_five_finger_preset() -> None:
    m = handfit.HandModel.five_finger()
    assert m.finger_count == 5 and m.state_dim == 70
    assert m.finger_names[-1] == "thumb"
    assert m.state_names[-3:] == ["palm_w", "palm_h", "palm_d"]
    assert len(m.default_constraints()) > 0
    assert m != handfit.HandModel.two_finger()


def test_model_toml_round_trip(model: handfit.HandModel, tmp_path: Path) -> None:
    text = model.to_toml()
    assert handfit.HandModel.from_toml_str(text) == model
    path = tmp_path / "model.toml"
    model.write_toml(path)
    assert handfit.HandModel.from_toml(path) == model
    assert handfit.HandModel.from_toml(str(path)) == model


def test_paper_table1_is_the_two_finger_default(model: handfit.HandModel) -> None:
    cons = handfit.Constraints.paper_table1()
    assert cons.dim == 37
    default = model.default_constraints()
    assert cons.labels == default.labels
    for a, b in zip(cons.to_arrays(), default.to_arrays()):
        np.testing.assert_array_equal(a, b)
    # Table 1 bounds r_0_1 to [55, 70] px.
    phi, lower, upper = cons.to_arrays()
    row = [k for k, label in enumerate(cons.labels) if label == "r_0_1"]
    assert len(row) == 1
    assert (lower[row[0]], upper[row[0]]) == (55.0, 70.0)
    assert phi[row[0], model.index("r_0_1")] == 1.0


def test_constraints_from_arrays_round_trip(rng: np.random.Generator) -> None:
    phi = rng.normal(size=(3, 4))
    lower = np.array([-1.0, -np.inf, 0.0])
    upper = np.array([1.0, 2.0, np.inf])
    cons = handfit.Constraints(phi, lower, upper)
    assert len(cons) == 3 and cons.dim == 4
    p, lo, up = cons.to_arrays()
    np.testing.assert_array_equal(p, phi)
    np.testing.assert_array_equal(lo, lower)
    np.testing.assert_array_equal(up, upper)
    same = handfit.Constraints.from_arrays(phi.tolist(), lower.tolist(), upper.tolist())
    np.testing.assert_array_equal(same.to_arrays()[0], phi)
    # A dimension that is no model's has no state names.
    with pytest.raises(handfit.HandfitValueError, match="state names"):
        cons.add_bound("tx", 0.0, 1.0)


def test_constraints_by_name(model: handfit.HandModel) -> None:
    cons = handfit.Constraints.empty(model)
    assert len(cons) == 0
    cons.add_bound("theta_0_1", 0.0, np.pi / 2)
    cons.add_bound("r_0_1", lower=50.0)
    cons.add_difference("r_0_1", "r_0_2", 0.0, 30.0)
    cons.add_abs_difference("theta_0_2", "theta_0_3", np.radians(10))
    cons.add_linear({"r_0_1": 1.0, "r_0_2": 1.0, "r_0_3": 1.0}, upper=160.0, label="total length")
    assert len(cons) == 5
    assert cons.labels[-1] == "total length"
    phi, lower, upper = cons.to_arrays()
    assert upper[1] == np.inf and lower[1] == 50.0
    assert phi[2, model.index("r_0_1")] == 1.0 and phi[2, model.index("r_0_2")] == -1.0
    x = np.zeros(model.state_dim)
    x[model.index("r_0_1")] = 45.0
    x[model.index("r_0_2")] = 40.0
    assert cons.max_violation(x) == pytest.approx(5.0)
    other = cons.copy()
    other.extend(cons)
    assert len(other) == 10 and len(cons) == 5


def test_constraints_toml_round_trip(model: handfit.HandModel, tmp_path: Path) -> None:
    cons = handfit.Constraints.paper_table1()
    path = tmp_path / "cons.toml"
    path.write_text(cons.to_toml())
    back = handfit.Constraints.from_toml(path, model)
    assert back.labels == cons.labels
    for a, b in zip(back.to_arrays(), cons.to_arrays()):
        np.testing.assert_allclose(a, b, rtol=1e-15)


def test_constraints_toml_in_degrees(model: handfit.HandModel) -> None:
    text = """
[[constraint]]
entry = "theta_0_1"
lower_deg = 0.0
upper_deg = 90.0

[[constraint]]
difference = ["r_0_1", "r_0_2"]
lower = 0.0
upper = 30.0
"""
    cons = handfit.Constraints.from_toml_str(text, model)
    _, lower, upper = cons.to_arrays()
    assert upper[0] == pytest.approx(np.pi / 2, rel=1e-15)
    assert (lower[1], upper[1]) == (0.0, 30.0)


def test_failed_edit_leaves_the_set_unchanged(model: handfit.HandModel) -> None:
    cons = handfit.Constraints.empty(model)
    cons.add_bound("r_0_1", 55.0, 70.0)
    with pytest.raises(handfit.HandfitValueError, match="(?i)infeasible"):
        cons.add_bound("r_0_1", 80.0, 90.0)
    assert len(cons) == 1


def test_noise_objects() -> None:
    n = handfit.ObsNoise()
    assert (n.position, n.angle, n.offset) == (1.0, 0.01, 1.0)
    doubled = n.scaled_variance(2.0)
    assert doubled.position == pytest.approx(np.sqrt(2.0))
    assert doubled == handfit.ObsNoise(np.sqrt(2.0), 0.01 * np.sqrt(2.0), np.sqrt(2.0))
    p = handfit.ProcessNoise(translation=2.0, angle=0.05)
    u = p.matrix(handfit.HandModel.two_finger())
    m = handfit.HandModel.two_finger()
    i, v = m.index("tx"), m.index("tx_dot")
    assert u.shape == (37, 37)
    np.testing.assert_allclose(u[np.ix_([i, v], [i, v])], 4.0 * np.array([[0.25, 0.5], [0.5, 1.0]]))
    assert repr(p).startswith("ProcessNoise(translation=2.0")
