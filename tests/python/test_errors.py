"""Every error path raises the documented exception type with a clear message, and no
Python input reaches a Rust panic (pyo3's PanicException derives from BaseException, so
it would escape every `except Exception` below and fail the test).

Mirrors crates/handfit-core/src/error.rs and tests/integration/bad_input.rs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import generic_state

import handfit

D = 37


@pytest.fixture
def x(model: handfit.HandModel) -> np.ndarray:
    return generic_state(model)


def tracker(model, mean=None, cov=None, cons=None, **kw):
    mean = generic_state(model) if mean is None else mean
    cov = np.eye(D) * 0.01 if cov is None else cov
    cons = handfit.Constraints.empty(model) if cons is None else cons
    return handfit.Tracker(model, cons, mean, cov, **kw)


def test_hierarchy() -> None:
    assert issubclass(handfit.HandfitValueError, handfit.HandfitError)
    assert issubclass(handfit.HandfitValueError, ValueError)
    assert issubclass(handfit.UnknownNameError, handfit.HandfitValueError)
    assert issubclass(handfit.UnknownNameError, KeyError)
    assert issubclass(handfit.HandfitIOError, handfit.HandfitError)
    assert issubclass(handfit.HandfitIOError, OSError)
    assert issubclass(handfit.NumericalError, handfit.HandfitError)
    assert issubclass(handfit.NumericalError, RuntimeError)
    assert handfit.HandfitError.__module__ == "handfit"


@pytest.mark.parametrize(
    "mean_shape,cov_shape,match",
    [((36,), (D, D), "initial mean: expected size 37, got 36"), ((D,), (D, 36), "covariance"), ((D, 1), (D, D), r"mean: expected an array of shape \(n,\), got shape \(37, 1\)"), ((D,), (D,), "shape \\(n, n\\)")],
)
def test_bad_shapes(model, mean_shape, cov_shape, match) -> None:
    with pytest.raises(handfit.HandfitValueError, match=match) as e:
        tracker(model, mean=np.ones(mean_shape), cov=np.eye(D)[: cov_shape[0], : cov_shape[-1]] if len(cov_shape) == 2 else np.ones(cov_shape))
    assert e.value.kind == "DimensionMismatch"


def test_nan_in_mean(model, x) -> None:
    x[5] = np.nan
    with pytest.raises(handfit.HandfitValueError, match="index 5 is not finite") as e:
        tracker(model, mean=x)
    assert e.value.kind == "NonFinite"


def test_not_positive_definite(model) -> None:
    cov = np.eye(D)
    cov[3, 3] = -1.0
    with pytest.raises(ValueError, match="not symmetric positive definite.*q1") as e:
        tracker(model, cov=cov)
    assert e.value.kind == "NotPositiveDefinite"
    asym = np.eye(D)
    asym[0, 1] = 0.5
    with pytest.raises(ValueError, match="not symmetric"):
        tracker(model, cov=asym)


def test_infeasible_constraints(model) -> None:
    phi = np.zeros((2, D))
    phi[:, model.index("r_0_1")] = 1.0
    with pytest.raises(handfit.HandfitValueError, match="(?i)infeasible|empty interval") as e:
        handfit.Constraints(phi, [60.0, -np.inf], [np.inf, 50.0])
    assert e.value.kind == "Infeasible"
    with pytest.raises(handfit.HandfitValueError, match="exceeds|admit"):
        handfit.Constraints(phi[:1], [2.0], [1.0])
    with pytest.raises(handfit.HandfitValueError, match="row 0"):
        handfit.Constraints(np.zeros((1, D)), [0.0], [1.0])  # no non-zero coefficient
    with pytest.raises(handfit.HandfitValueError, match="expected size 1, got 2|lower"):
        handfit.Constraints(phi[:1], [0.0, 1.0], [1.0])


def test_constraint_dimension_must_match_the_model(model, x) -> None:
    small = handfit.Constraints(np.eye(3)[:1], [0.0], [1.0])
    with pytest.raises(handfit.HandfitValueError, match="constraint set: expected size 37, got 3"):
        handfit.Tracker(model, small, x, np.eye(D))


def test_missing_files(model, tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(handfit.HandfitIOError, match="nope.toml") as e:
        handfit.HandModel.from_toml(missing)
    assert isinstance(e.value, OSError) and e.value.kind == "Io"
    with pytest.raises(OSError, match="nope.toml"):
        handfit.Constraints.from_toml(missing, model)
    with pytest.raises(OSError):
        model.write_toml(tmp_path / "no" / "such" / "dir" / "m.toml")


def test_bad_toml(model, tmp_path: Path) -> None:
    with pytest.raises(handfit.HandfitValueError, match="parse") as e:
        handfit.HandModel.from_toml_str("this is = = not toml")
    assert e.value.kind == "Parse"
    path = tmp_path / "bad.toml"
    path.write_text("[[constraint]]\nentry = 3\n")
    with pytest.raises(handfit.HandfitValueError, match="bad.toml"):
        handfit.Constraints.from_toml(path, model)
    with pytest.raises(handfit.HandfitValueError, match="(?i)finger"):
        handfit.HandModel.from_toml_str('name = "none"\nfinger = []\n')


def test_unknown_state_names(model, x) -> None:
    e = tracker(model).step(handfit.project(model, x))
    with pytest.raises(KeyError, match="theta_2_1"):
        e["theta_2_1"]
    with pytest.raises(handfit.UnknownNameError) as info:
        e.std_of("r_9_9")
    assert str(info.value).startswith('unknown state name "r_9_9"')
    assert info.value.kind == "UnknownName"
    with pytest.raises(ValueError, match="bogus"):
        model.index("bogus")
    cons = handfit.Constraints.empty(model)
    with pytest.raises(handfit.UnknownNameError):
        cons.add_bound("bogus", 0.0, 1.0)
    with pytest.raises(handfit.UnknownNameError):
        cons.add_linear({"r_0_1": 1.0, "nope": 2.0}, upper=1.0)
    with pytest.raises(handfit.UnknownNameError):
        handfit.Constraints.from_toml_str('[[constraint]]\nentry = "nope"\nlower = 0.0\n', model)
    assert len(cons) == 0


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"skip": -1.0}, "skip"),
        ({"max_hypotheses": 0}, "max_hypotheses"),
        ({"update": "kalman"}, "update"),
        ({"fixed_scale": 0.0}, "fixed_scale"),
        ({"prune_weight": 1.5}, "prune_weight"),
        ({"robust_threshold": -2.0}, "robust_threshold"),
        ({"pose_limits": "sometimes"}, "pose_limits"),
        ({"curvature_inflation": "some"}, "curvature_inflation"),
    ],
)
def test_invalid_settings(model, kw, match) -> None:
    with pytest.raises(handfit.HandfitValueError, match=match) as e:
        tracker(model, **kw)
    assert e.value.kind == "InvalidParameter"


def test_bad_observations(model, x) -> None:
    full = handfit.project(model, x)
    with pytest.raises(handfit.HandfitValueError, match=r"joints: expected an array of shape \(n, 4, 2\), got shape \(2, 3, 2\)"):
        handfit.Observation(joints=np.zeros((2, 3, 2)))
    with pytest.raises(handfit.HandfitValueError, match=r"wrist: expected an array of shape \(2,\)"):
        handfit.Observation(wrist=[1.0, 2.0, 3.0])
    with pytest.raises(handfit.HandfitValueError, match="axes has 3 fingers but joints has 2"):
        handfit.Observation(joints=np.zeros((2, 4, 2)), axes=np.zeros((3, 4, 2)))
    with pytest.raises(handfit.HandfitValueError, match=r"joints\[0\]\[1\]: one value is NaN"):
        j = full.joints.copy()
        j[0, 1, 0] = np.nan
        handfit.Observation(joints=j)
    with pytest.raises(handfit.HandfitValueError, match="not finite"):
        handfit.Observation(wrist=[np.inf, 1.0])
    with pytest.raises(handfit.HandfitValueError, match="std"):
        handfit.Observation(wrist=[1.0, 1.0], wrist_std=-1.0)
    with pytest.raises(handfit.HandfitValueError, match="cannot be read as an array of floats"):
        handfit.Observation(wrist=["a", "b"])
    # An observation for three fingers does not fit the two-finger model; the tracker is left unchanged.
    t = tracker(model)
    before = t.mean
    with pytest.raises(handfit.HandfitValueError, match="fingers") as e:
        t.step(handfit.Observation(joints=np.ones((3, 4, 2))))
    assert e.value.kind == "DimensionMismatch"
    assert t.frame == 0
    np.testing.assert_array_equal(t.mean, before)
    with pytest.raises(TypeError):
        t.update("not an observation")


def test_bad_measurement_inputs(model, x) -> None:
    obs = handfit.project(model, x)
    with pytest.raises(handfit.HandfitValueError, match="state vector: expected size 37, got 36"):
        handfit.jacobian(model, x[:-1], obs)
    bad = x.copy()
    bad[0] = np.nan
    with pytest.raises(handfit.HandfitValueError, match="not finite"):
        handfit.project(model, bad)
    with pytest.raises(handfit.HandfitValueError, match=r"x: expected an array of shape \(n,\)"):
        handfit.predict_entries(model, x.reshape(1, -1), obs)


def test_bad_truncation_inputs(rng) -> None:
    mean, cov = np.zeros(2), np.eye(2)
    phi, lo, up = np.array([[1.0, 0.0]]), np.array([0.0]), np.array([1.0])
    with pytest.raises(handfit.HandfitValueError, match="not symmetric positive definite") as e:
        handfit.truncate_gaussian(mean, np.array([[1.0, 2.0], [2.0, 1.0]]), phi, lo, up)
    assert e.value.kind == "NotPositiveDefinite"
    with pytest.raises(handfit.HandfitValueError, match="mean: value at index 1 is not finite"):
        handfit.truncate_gaussian([0.0, np.nan], cov, phi, lo, up)
    with pytest.raises(handfit.HandfitValueError, match="phi: expected 2 columns"):
        handfit.truncate_gaussian(mean, cov, np.ones((1, 3)), lo, up)
    with pytest.raises(handfit.HandfitValueError, match=r"cov: expected shape \(2, 2\)"):
        handfit.truncate_gaussian(mean, np.eye(3), phi, lo, up)
    with pytest.raises(handfit.HandfitValueError, match="skip"):
        handfit.truncate_gaussian(mean, cov, phi, lo, up, skip=0.0)
    with pytest.raises(handfit.HandfitValueError, match="(?i)infeasible|empty"):
        handfit.truncate_gaussian(mean, cov, np.array([[1.0, 0.0], [1.0, 0.0]]), [2.0, -np.inf], [np.inf, 1.0])


def test_simulator_inputs(model) -> None:
    cons = handfit.Constraints.paper_table1()
    with pytest.raises(handfit.HandfitValueError, match="true shape: expected size 9, got 8"):
        handfit.Simulator(model, cons, np.ones(8))
    with pytest.raises(handfit.HandfitValueError, match="observed"):
        handfit.Simulator(model, cons, handfit.paper_hand_shape(35), observed="everything")
    sim = handfit.Simulator(model, cons, handfit.paper_hand_shape(35))
    with pytest.raises(handfit.HandfitValueError, match="expected size 37"):
        sim.observe(np.zeros(5))


def test_no_input_reaches_a_panic(model, rng) -> None:
    """Garbage of every kind gives a handfit error (or a result), never a panic."""
    specials = [np.nan, np.inf, -np.inf, 0.0, -0.0, 1e308, -1e308, 1e-308]
    cons = handfit.Constraints.paper_table1()
    base = generic_state(model)
    for _ in range(300):
        x = base.copy()
        k = rng.integers(1, 5)
        x[rng.integers(0, D, size=k)] = rng.choice(specials, size=k)
        cov = np.eye(D) * rng.choice([1e-300, 1e-3, 1.0, 1e300])
        for call in (
            lambda: handfit.project(model, x),
            lambda: handfit.jacobian(model, x, handfit.project(model, base)),
            lambda: handfit.Tracker(model, cons, x, cov).step(handfit.project(model, base)),
            lambda: tracker(model).step(handfit.Observation(wrist=x[:2], palm_lines=x[2:6].reshape(2, 2))),
            lambda: handfit.truncnorm_moments(x[0], x[1]),
            lambda: handfit.log_normal_mass(x[:4], x[4:8]),
            lambda: handfit.truncate_gaussian(x[:2], cov[:2, :2], [[x[2], 1.0]], [x[3]], [np.inf]),
            lambda: cons.max_violation(x),
            lambda: handfit.Simulator(model, cons, x[model.shape_slice], seed=int(rng.integers(0, 9))).observe(x),
        ):
            try:
                call()
            except handfit.HandfitError:
                pass
    # A tracker fed wild observations keeps raising handfit errors or returning estimates.
    t = tracker(model, cons=cons, max_hypotheses=4)
    for _ in range(30):
        obs = handfit.project(model, base)
        joints = obs.joints + rng.normal(0, 1e3, size=(2, 4, 2))
        try:
            t.step(handfit.Observation(obs.wrist, joints, obs.axes, obs.palm_lines))
        except handfit.HandfitError:
            pass


def test_image_sizes_above_the_limit_are_value_errors(model, x) -> None:
    """A render above MAX_IMAGE_WIDTH x MAX_IMAGE_HEIGHT (the PNG decoder's limit) is refused
    before anything is allocated (a 1000000 x 1000000 render used to abort the interpreter);
    at the limit it works."""
    limit = f"{handfit.MAX_IMAGE_WIDTH}x{handfit.MAX_IMAGE_HEIGHT}"
    for w, h in ((1_000_000, 1_000_000), (handfit.MAX_IMAGE_WIDTH + 1, 16), (16, handfit.MAX_IMAGE_HEIGHT + 1)):
        with pytest.raises(ValueError, match=f"{w}x{h} px exceeds the limit of {limit}") as e:
            handfit.render_silhouette(model, x, w, h)
        assert isinstance(e.value, handfit.HandfitValueError) and e.value.kind == "SizeLimit"
    edge = handfit.render_silhouette(model, x, handfit.MAX_IMAGE_WIDTH, 16)
    assert edge.shape == (16, handfit.MAX_IMAGE_WIDTH)


def test_finger_counts_above_the_limit_are_value_errors(model, x) -> None:
    """An observation for more than MAX_FINGERS fingers (whose NaN arrays used to abort the
    interpreter at 2**40) and a model of more fingers are refused, naming the limit."""
    limit = f"MAX_FINGERS = {handfit.MAX_FINGERS}"
    assert handfit.Observation.empty(handfit.MAX_FINGERS).joints.shape == (handfit.MAX_FINGERS, 4, 2)
    for n in (handfit.MAX_FINGERS + 1, 2**40):
        with pytest.raises(handfit.HandfitValueError, match=limit):
            handfit.Observation.empty(n)
        with pytest.raises(handfit.HandfitValueError, match=limit):
            handfit.Observation(fingers=n)
    n = handfit.MAX_FINGERS + 1
    fingers = "".join(f'[[finger]]\nbx = 1.0\nbz = {f / n - 0.5}\n' for f in range(n))
    with pytest.raises(ValueError, match=f"{n} fingers.*{limit}") as e:
        handfit.HandModel.from_toml_str(fingers)
    assert e.value.kind == "InvalidModel"
    at = "".join(f'[[finger]]\nbx = 1.0\nbz = {f / 10 - 0.5}\n' for f in range(handfit.MAX_FINGERS))
    assert handfit.HandModel.from_toml_str(at).finger_count == handfit.MAX_FINGERS


def test_max_violation_refuses_a_state_with_nan(model, x) -> None:
    """A NaN entry compares false with both bounds; it used to read as no violation (0.0)."""
    cons = handfit.Constraints.paper_table1()
    assert cons.max_violation(x) >= 0.0
    for value in (np.nan, np.inf):
        bad = x.copy()
        bad[model.index("r_0_3")] = value
        with pytest.raises(handfit.HandfitValueError, match=f"index {model.index('r_0_3')} is not finite") as e:
            cons.max_violation(bad)
        assert e.value.kind == "NonFinite"


@pytest.mark.parametrize(
    "make,field",
    [
        (lambda: handfit.ObsNoise(position=0.0), "obs_noise.position"),
        (lambda: handfit.ObsNoise(angle=-0.01), "obs_noise.angle"),
        (lambda: handfit.ObsNoise(offset=np.nan), "obs_noise.offset"),
        (lambda: handfit.ObsNoise().scaled_variance(np.nan), "obs_noise.position"),
        (lambda: handfit.ObsNoise().scaled_variance(-2.0), "obs_noise.position"),
        (lambda: handfit.ProcessNoise(angle=np.nan), "process_noise.angle"),
        (lambda: handfit.ProcessNoise(translation=-1.0), "process_noise.translation"),
        (lambda: handfit.ProcessNoise(shape_floor=np.inf), "process_noise.shape_floor"),
        (lambda: handfit.RoughPrior(translation_std=-3.0), "rough_prior.translation_std"),
        (lambda: handfit.RoughPrior(angle_velocity_std=np.nan), "rough_prior.angle_velocity_std"),
        (lambda: handfit.RoughPrior(quaternion_std=0.0), "rough_prior.quaternion_std"),
        (lambda: handfit.paper_hand_shape(np.nan), "r03"),
        (lambda: handfit.Observation(wrist=[1.0, 2.0], wrist_std=np.nan), "wrist_std"),
    ],
)
def test_bad_settings_are_refused_at_construction(make, field) -> None:
    """Negative or NaN noise, prior stds and hand choices used to be accepted here and
    turn into NaN covariances later; each is refused where it is made, naming the field."""
    with pytest.raises(handfit.HandfitValueError, match=field) as e:
        make()
    assert e.value.kind == "InvalidParameter"


def test_priors_beyond_the_magnitude_bound_are_value_errors(model: handfit.HandModel, x: np.ndarray) -> None:
    # A mean entry or a std beyond 1e12 (MAX_PRIOR_MAGNITUDE) is refused, naming the entry,
    # by the constructor and by reset (which then changes nothing).
    far = x.copy()
    far[0] = 1e308
    with pytest.raises(handfit.HandfitValueError, match=r"mean entry 0 \(tx\).*1e12"):
        tracker(model, mean=far)
    wide = np.eye(D) * 0.01 * 1e300
    with pytest.raises(handfit.HandfitValueError, match=r"covariance diagonal entry 0 \(tx\).*1e24"):
        tracker(model, cov=wide)
    t = tracker(model)
    t.predict()
    before = t.mean.copy()
    with pytest.raises(handfit.HandfitValueError, match="covariance"):
        t.reset(x, wide)
    assert t.frame == 1
    np.testing.assert_array_equal(t.mean, before)
    edge = x.copy()
    edge[0] = 1e12
    tracker(model, mean=edge)  # the bound itself is accepted


def test_an_equality_constraint_is_refused_naming_it(model: handfit.HandModel) -> None:
    cons = handfit.Constraints.empty(model)
    with pytest.raises(handfit.HandfitValueError, match=r"r_0_1.*equality"):
        cons.add_bound("r_0_1", 60.0, 60.0)
    with pytest.raises(handfit.HandfitValueError, match="equality"):
        cons.add_difference("r_0_1", "r_0_2", 5.0, 5.0)
    assert len(cons.to_arrays()[1]) == 0
