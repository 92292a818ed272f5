"""Tracker: one EKF update against filterpy, predict against A P Aᵀ + U, the step's
pieces, the estimate's views, settings, and trackers in threads (GIL released).

Mirrors crates/handfit-core/src/tracker/.
"""

from __future__ import annotations

import inspect
import threading

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from helpers import generic_state, state_cov

import handfit

NOISE = handfit.ObsNoise(position=1.5, angle=0.02, offset=0.8)


def noise_std(labels: list[str], noise: handfit.ObsNoise) -> np.ndarray:
    """Observation std per entry label (u/v: position, alpha: angle, rho: offset)."""
    kind = {"u": noise.position, "v": noise.position, "alpha": noise.angle, "rho": noise.offset}
    return np.array([kind[label.rsplit(".", 1)[1]] for label in labels])


def noisy_observation(model, x, rng, noise=NOISE):
    full = handfit.project(model, x)
    return handfit.Observation(
        wrist=full.wrist + rng.normal(0, noise.position, 2),
        joints=full.joints + rng.normal(0, noise.position, (2, 4, 2)),
        axes=full.axes + np.stack([rng.normal(0, noise.angle, (2, 4)), rng.normal(0, noise.offset, (2, 4))], axis=-1),
        palm_lines=full.palm_lines + np.stack([rng.normal(0, noise.angle, 2), rng.normal(0, noise.offset, 2)], axis=-1),
    )


def scale_transport(model: handfit.HandModel, x_prior: np.ndarray, x_post: np.ndarray) -> np.ndarray:
    """T = I + (N(x⁺) − N(x⁻)) nᵀ for the scale symmetry (docs/findings/consistency.md)."""
    names = model.state_names
    q = [names.index(f"q{k}") for k in range(4)]
    qd = [names.index(f"q{k}_dot") for k in range(4)]
    shape = [i for i, n in enumerate(names) if n.startswith("r_") or n.startswith("palm_")]

    def null(x: np.ndarray) -> np.ndarray:
        out = np.zeros(len(names))
        out[q] = 0.5 * x[q]
        out[qd] = 0.5 * x[qd]
        out[shape] = -x[shape]
        return out

    dual = np.zeros(len(names))
    dual[q] = 2.0 * x_prior[q] / np.dot(x_prior[q], x_prior[q])
    return np.eye(len(names)) + np.outer(null(x_post) - null(x_prior), dual)


@pytest.mark.parametrize("constraints", ["empty", "far"])
def test_one_ekf_update_equals_filterpy(model: handfit.HandModel, rng: np.random.Generator, constraints: str) -> None:
    x0 = generic_state(model, rng)
    p0 = state_cov(model, rng)
    truth = x0 + rng.multivariate_normal(np.zeros(model.state_dim), p0)
    obs = noisy_observation(model, truth, rng)
    if constraints == "empty":
        cons = handfit.Constraints.empty(model)
    else:  # bounds 1000 std away on both sides: never applied
        cons = handfit.Constraints.empty(model)
        for name in ("theta_0_1", "r_0_1", "tx"):
            i = model.index(name)
            s = np.sqrt(p0[i, i])
            cons.add_bound(name, x0[i] - 1000 * s, x0[i] + 1000 * s)

    tracker = handfit.Tracker(model, cons, x0, p0, obs_noise=NOISE, max_hypotheses=1, update="ekf", robust_threshold=None)
    tracker.update(obs)
    est = tracker.estimate()

    labels = handfit.entry_labels(model, x0, obs)
    z = handfit.observed_entries(model, x0, obs)
    h0 = handfit.predict_entries(model, x0, obs)
    is_angle = np.array([label.endswith(".alpha") for label in labels])
    # The chosen state has no angle near ±π, so filterpy's unwrapped residual is the
    # tracker's wrapped innovation.
    assert np.all(np.abs(z[is_angle] - h0[is_angle]) < 1.0)

    ekf = ExtendedKalmanFilter(dim_x=model.state_dim, dim_z=len(z))
    ekf.x = x0.reshape(-1, 1).copy()
    ekf.P = p0.copy()
    ekf.R = np.diag(noise_std(labels, NOISE) ** 2)
    ekf.update(
        z.reshape(-1, 1),
        HJacobian=lambda x: handfit.jacobian(model, x.ravel(), obs),
        Hx=lambda x: handfit.predict_entries(model, x.ravel(), obs).reshape(-1, 1),
    )
    np.testing.assert_allclose(est.mean, ekf.x.ravel(), rtol=1e-9, atol=1e-9)
    # With the scale free the tracker then moves the covariance's unobservable scale direction
    # N(x) = (q/2, q̇/2, −r, −palm) from N(x⁻) to N(x⁺): P ← T P Tᵀ, T = I + (N(x⁺) − N(x⁻)) nᵀ,
    # n = 2q⁻/|q⁻|² on q (docs/findings/consistency.md, "The scale symmetry").
    p_ref = scale_transport(model, x0, ekf.x.ravel()) @ ekf.P @ scale_transport(model, x0, ekf.x.ravel()).T
    np.testing.assert_allclose(est.cov, p_ref, rtol=1e-9, atol=1e-9 * np.abs(p0).max())

    d = est.diagnostics
    assert d.entries == labels and d.iterations == 1
    np.testing.assert_allclose(d.innovation, z - h0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d.innovation_cov, ekf.S, rtol=1e-9, atol=1e-9)
    nis = float((z - h0) @ np.linalg.solve(ekf.S, z - h0))
    assert d.nis == pytest.approx(nis, rel=1e-9)
    assert d.acted == [] and d.events == []


def test_iterated_update_lowers_the_map_cost(model: handfit.HandModel, rng: np.random.Generator) -> None:
    x0 = generic_state(model, rng)
    p0 = state_cov(model, rng)
    obs = noisy_observation(model, x0 + rng.multivariate_normal(np.zeros(model.state_dim), p0), rng)
    r = noise_std(handfit.entry_labels(model, x0, obs), NOISE)
    p_inv = np.linalg.inv(p0)

    def cost(x: np.ndarray) -> float:
        e = (handfit.observed_entries(model, x, obs) - handfit.predict_entries(model, x, obs)) / r
        dx = x - x0
        return float(e @ e + dx @ p_inv @ dx)

    results = {}
    for update in ("ekf", "iterated"):
        t = handfit.Tracker(model, handfit.Constraints.empty(model), x0, p0, obs_noise=NOISE, max_hypotheses=1, update=update, max_iterations=5)
        t.update(obs)
        results[update] = t.estimate()
    assert results["iterated"].diagnostics.iterations >= 2
    assert cost(results["iterated"].mean) <= cost(results["ekf"].mean) + 1e-9


def constant_velocity(model, x, p, pn):
    """x ← A x, P ← A P Aᵀ + U with A = [[I, I, 0], [0, I, 0], [0, 0, I]]."""
    d, m = model.state_dim, model.pose_slice.stop
    a = np.eye(d)
    a[:m, m : 2 * m] = np.eye(m)
    return a @ x, a @ p @ a.T + pn.matrix(model)




def test_predict_is_constant_velocity(model: handfit.HandModel, rng: np.random.Generator) -> None:
    x0 = generic_state(model, rng)
    p0 = state_cov(model, rng)
    pn = handfit.ProcessNoise(translation=0.5, quaternion=0.002, angle=0.04)
    t = handfit.Tracker(model, handfit.Constraints.empty(model), x0, p0, process_noise=pn, max_hypotheses=1)
    t.predict()
    assert t.frame == 1
    x1, p1 = constant_velocity(model, x0, p0, pn)
    np.testing.assert_allclose(t.mean, x1, rtol=1e-14)
    np.testing.assert_allclose(t.cov, p1, rtol=1e-12, atol=1e-14)


def test_step_is_predict_truncate_update(model: handfit.HandModel, rng: np.random.Generator) -> None:
    cons = handfit.Constraints.paper_table1()
    x0 = generic_state(model, rng)
    p0 = state_cov(model, rng) * 0.1
    obs = noisy_observation(model, x0, rng)
    a = handfit.Tracker(model, cons, x0, p0, obs_noise=NOISE)
    b = a.copy()
    est = a.step(obs)
    b.predict()
    b.truncate()
    b.update(obs)
    np.testing.assert_array_equal(est.mean, b.estimate().mean)
    np.testing.assert_array_equal(est.cov, b.estimate().cov)
    assert est.frame == 1 == b.frame
    c = b.copy()
    c.advance(obs)
    np.testing.assert_array_equal(c.mean, b.copy().step(obs).mean)


def test_step_without_observation_only_predicts(model: handfit.HandModel, rng: np.random.Generator) -> None:
    x0 = generic_state(model, rng)
    p0 = state_cov(model, rng)
    pn = handfit.ProcessNoise()
    a = handfit.Tracker(model, handfit.Constraints.empty(model), x0, p0, process_noise=pn)
    est = a.step()
    x1, p1 = constant_velocity(model, x0, p0, pn)
    np.testing.assert_allclose(est.mean, x1, rtol=1e-14)
    np.testing.assert_allclose(est.cov, p1, rtol=1e-12, atol=1e-14)
    assert est.diagnostics.entries == []
    est2 = a.step(handfit.Observation.empty(2))
    assert est2.frame == 2


def facing_camera_tracker(model: handfit.HandModel, max_hypotheses: int) -> tuple[handfit.Tracker, np.ndarray]:
    """A tracker at a hand whose palm faces the camera, finger 0's first segment 0.2 rad
    out of the image plane (ambiguous in depth), without constraints (so the mirrored
    branch survives), and that hand."""
    x = generic_state(model)
    h = np.pi / 4
    x[model.index("q0") : model.index("q3") + 1] = (np.cos(h), np.sin(h), 0.0, 0.0)
    for f in range(2):
        for j, a in zip((1, 2, 3), (0.2, 0.0, 0.0)):
            x[model.index(f"theta_{f}_{j}")] = a
    x[model.velocity_slice] = 0.0
    p0 = np.diag(np.full(model.state_dim, 1e-4))
    t = handfit.Tracker(model, handfit.Constraints.empty(model), x, p0, obs_noise=NOISE, max_hypotheses=max_hypotheses)
    return t, x


def test_a_mixture_is_flagged_and_its_angle_bands_span_every_hypothesis(model: handfit.HandModel) -> None:
    t, x = facing_camera_tracker(model, max_hypotheses=4)
    e = t.step(handfit.project(model, x))
    weights = np.array([h.weight for h in e.hypotheses])
    assert len(weights) >= 2 and (weights > 0).sum() >= 2
    assert e.mixture is True
    # The weighted moments, computed here from the hypotheses.
    means = np.array([h.mean for h in e.hypotheses])
    mu = weights @ means
    cov = sum(w * (h.cov + np.outer(h.mean - mu, h.mean - mu)) for w, h in zip(weights, e.hypotheses))
    np.testing.assert_allclose(e.mixture_mean, mu, rtol=0, atol=1e-12)
    np.testing.assert_allclose(e.mixture_cov, cov, rtol=1e-12, atol=1e-15)
    angles = e.mixture_angles
    assert list(angles) == [f"theta_{f}_{j}" for f in range(2) for j in range(4)]
    for name, (mean, std) in angles.items():
        i = model.index(name)
        assert mean == pytest.approx(mu[i], abs=1e-12) and std == pytest.approx(np.sqrt(cov[i, i]), rel=1e-12)
    # The mirrored branch turns one flexion: its band spans both branches, while the main
    # band stays the most probable hypothesis' own.
    np.testing.assert_array_equal(e.mean, e.hypotheses[0].mean)
    np.testing.assert_array_equal(e.std, np.sqrt(np.diag(e.hypotheses[0].cov)))
    turned = max(angles, key=lambda n: abs(means[1][model.index(n)] - means[0][model.index(n)]))
    assert angles[turned][1] > 2 * e.std_of(turned)


def test_one_hypothesis_is_no_mixture(model: handfit.HandModel) -> None:
    t, x = facing_camera_tracker(model, max_hypotheses=1)
    e = t.step(handfit.project(model, x))
    assert len(e.hypotheses) == 1 and e.mixture is False
    np.testing.assert_array_equal(e.mixture_mean, e.mean)
    np.testing.assert_array_equal(e.mixture_cov, e.cov)
    assert e.mixture_angles["theta_0_1"] == (e["theta_0_1"], e.std_of("theta_0_1"))


def test_estimate_views(model: handfit.HandModel, rng: np.random.Generator) -> None:
    x0 = generic_state(model, rng)
    t = handfit.Tracker(model, handfit.Constraints.paper_table1(), x0, state_cov(model, rng) * 0.1, obs_noise=NOISE)
    e = t.step(noisy_observation(model, x0, rng))
    assert e.mean.shape == (37,) and e.cov.shape == (37, 37) and e.std.shape == (37,)
    assert e.mean.dtype == np.float64 and e.cov.flags["C_CONTIGUOUS"]
    assert e["r_0_3"] == e.mean[model.index("r_0_3")]
    assert e.std_of("r_0_3") == pytest.approx(np.sqrt(e.cov[model.index("r_0_3")] [model.index("r_0_3")]))
    assert "theta_1_2" in e and "theta_2_1" not in e
    assert e.state_names == model.state_names
    value, std = e.scale_free["r_0_3"]
    assert value == pytest.approx(e.scale * e["r_0_3"]) and std > 0
    assert [h.weight for h in e.hypotheses] == sorted([h.weight for h in e.hypotheses], reverse=True)
    # The arrays are copies: changing one does not change the estimate.
    m = e.mean
    m[:] = 0
    assert e.mean[0] != 0
    np.testing.assert_array_equal(t.mean, e.mean)
    for a in e.diagnostics.acted:
        assert isinstance(a, handfit.ActedConstraint)
        assert a.label == t.constraints.labels[a.index]
        assert 0 < a.variance_ratio <= 1


def test_constructor_defaults_are_the_cores(model: handfit.HandModel) -> None:
    t = handfit.Tracker(model, handfit.Constraints.empty(model), generic_state(model), np.eye(37))
    sig = inspect.signature(handfit.Tracker)
    config = t.config
    for name, p in sig.parameters.items():
        if p.default is inspect.Parameter.empty or p.default is None:
            continue
        assert config[name] == p.default, name
    assert config["obs_noise"] == handfit.ObsNoise() and config["process_noise"] == handfit.ProcessNoise()
    fixed = handfit.Tracker(model, handfit.Constraints.empty(model), generic_state(model), np.eye(37), fixed_scale=1.0, update="ekf")
    assert fixed.config["fixed_scale"] == 1.0 and fixed.config["update"] == "ekf"


def test_fixed_scale_holds_the_scale(model: handfit.HandModel, rng: np.random.Generator) -> None:
    x0 = generic_state(model)
    s0 = float(np.sum(x0[2:6] ** 2))
    t = handfit.Tracker(model, handfit.Constraints.paper_table1(), x0, state_cov(model, rng) * 0.1, fixed_scale=s0)
    for _ in range(3):
        e = t.step(noisy_observation(model, x0, rng))
    assert e.scale == pytest.approx(s0, rel=1e-3)


def run_sequence(seed: int, frames: int = 40) -> np.ndarray:
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(35.0 if seed % 2 else 40.0)
    sim = handfit.Simulator(model, cons, shape, seed=seed)
    mean, cov = handfit.RoughPrior().build(model, cons, sim.truth(0), shape)
    t = handfit.Tracker(model, cons, mean, cov, process_noise=handfit.ProcessNoise(0.1, 0.001, 0.03))
    for _, (_, obs) in zip(range(frames), sim):
        t.advance(obs)
    return t.mean


def test_trackers_in_threads_match_sequential_runs() -> None:
    seeds = [3, 4]
    expected = {s: run_sequence(s) for s in seeds}
    got: dict[int, np.ndarray] = {}
    errors: list[BaseException] = []

    def work(seed: int) -> None:
        try:
            for _ in range(3):
                got[seed] = run_sequence(seed)
                np.testing.assert_array_equal(got[seed], expected[seed])
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(s,)) for s in seeds]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors, errors
    for s in seeds:
        np.testing.assert_array_equal(got[s], expected[s])


def test_simulator_is_seeded(model: handfit.HandModel) -> None:
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(35.0)
    a = handfit.Simulator(model, cons, shape, seed=5)
    b = handfit.Simulator(model, cons, shape, seed=5)
    (ta, oa), (tb, ob) = a.next(), next(iter(b))
    np.testing.assert_array_equal(ta, tb)
    assert oa == ob
    np.testing.assert_array_equal(a.truth(0), ta)
    np.testing.assert_array_equal(ta[model.shape_slice], shape)
    assert cons.max_violation(ta) <= 1e-9
    # The paper's observed set: wrist, fingertips, finger-segment axes, palm edges.
    assert np.isnan(oa.joints[:, :3]).all() and not np.isnan(oa.joints[:, 3]).any()
    assert np.isnan(oa.axes[:, 0]).all()
    every = handfit.Simulator(model, cons, shape, seed=5, observed="all", noise=handfit.ObsNoise(1e-9, 1e-9, 1e-9))
    _, o = every.next()
    np.testing.assert_allclose(o.joints, handfit.project(model, ta).joints, atol=1e-6)


@pytest.mark.parametrize("mode", ["every_frame", "when_violated", "when_mostly_outside"])
def test_pose_limits_modes(model: handfit.HandModel, rng: np.random.Generator, mode: str) -> None:
    # A joint limit 0.5σ above a feasible mean: the paper's form cuts the same tail again on
    # every truncation, the default cuts the reported belief once and leaves it there (and so
    # does "when_mostly_outside": a bound on one side that holds most of the belief).
    x0 = generic_state(model, rng)
    p0 = state_cov(model, rng)
    i = model.index("theta_0_1")
    cons = handfit.Constraints.empty(model)
    cons.add_bound("theta_0_1", None, x0[i] + 0.5 * np.sqrt(p0[i, i]))
    t = handfit.Tracker(model, cons, x0, p0, max_hypotheses=1, pose_limits=mode)
    assert t.config["pose_limits"] == mode
    variances = []
    for _ in range(4):
        t.truncate()
        variances.append(t.cov[i, i])
    assert variances[0] < p0[i, i]
    if mode == "every_frame":
        assert all(b < 0.99 * a for a, b in zip(variances, variances[1:]))
    else:
        np.testing.assert_allclose(variances, variances[0], rtol=1e-12)


def test_curvature_inflation_forms_widen_the_update_in_order(model: handfit.HandModel, rng: np.random.Generator) -> None:
    # One plain EKF update from the same prior and linearisation point: each form only adds
    # noise variance to entries (the damped form less than the undamped per entry), so the
    # posteriors are ordered off ≤ fingers_damped ≤ fingers and off ≤ full (compared on the
    # flexion block, which the scale transport after the update leaves alone).
    x0 = generic_state(model, rng)
    p0 = state_cov(model, rng)
    obs = noisy_observation(model, x0, rng)
    cons = handfit.Constraints.empty(model)
    flex = [model.index(f"theta_{f}_{j}") for f in range(2) for j in range(1, 4)]
    post = {}
    for form in ["off", "full", "fingers", "fingers_damped"]:
        t = handfit.Tracker(
            model, cons, x0, p0, max_hypotheses=1, update="ekf", robust_threshold=None, curvature_inflation=form
        )
        assert t.config["curvature_inflation"] == form
        t.update(obs)
        post[form] = t.cov[np.ix_(flex, flex)]
    assert handfit.Tracker(model, cons, x0, p0).config["curvature_inflation"] == "off"

    def at_most(a: np.ndarray, b: np.ndarray) -> bool:
        return bool(np.linalg.eigvalsh(b - a).min() >= -1e-9 * np.abs(b).max())

    assert at_most(post["off"], post["fingers_damped"])
    assert at_most(post["fingers_damped"], post["fingers"])
    assert at_most(post["off"], post["full"])
    assert (np.diag(post["fingers"]) / np.diag(post["off"])).max() > 1.01


@pytest.mark.parametrize("estimate", [False, True])
def test_timed_steps_is_the_same_loop_as_advance(estimate: bool) -> None:
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(35.0)
    sim = handfit.Simulator(model, cons, shape, seed=5)
    mean, cov = handfit.RoughPrior().build(model, cons, sim.truth(0), shape)
    observations = [obs for _, (_, obs) in zip(range(12), sim)]
    a = handfit.Tracker(model, cons, mean, cov)
    b = a.copy()
    for obs in observations:
        a.advance(obs)
    seconds = b.timed_steps(observations, estimate=estimate)
    assert 0.0 < seconds < 10.0
    assert a.frame == b.frame == 12
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.cov, b.cov)
    bad = handfit.Observation(joints=np.zeros((3, 4, 2)))
    with pytest.raises(handfit.HandfitValueError):
        b.timed_steps([bad])


def test_one_tracker_stepped_from_two_threads_says_why_not() -> None:
    # While one thread is inside a long call (timed_steps holds the tracker with the GIL
    # released), another thread's step cannot borrow it: the error says that a Tracker is
    # not shareable between threads and that copy() makes one, not "Already borrowed".
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(35.0)
    sim = handfit.Simulator(model, cons, shape, seed=6)
    mean, cov = handfit.RoughPrior().build(model, cons, sim.truth(0), shape)
    observations = [obs for _, (_, obs) in zip(range(40), sim)]
    tracker = handfit.Tracker(model, cons, mean, cov)
    busy = threading.Event()
    errors: list[BaseException] = []

    def long_call() -> None:
        busy.set()
        for _ in range(50):
            tracker.timed_steps(observations)

    worker = threading.Thread(target=long_call)
    worker.start()
    busy.wait()
    for obs in observations * 50:
        try:
            tracker.step(obs)
        except RuntimeError as e:
            errors.append(e)
            break
        if not worker.is_alive():
            break
    worker.join()
    assert errors, "the two threads never met inside the tracker"
    message = str(errors[0])
    assert "not shareable between threads" in message and "copy()" in message, message
    assert "Already borrowed" not in message, message


def simulated_run(frames: int, seed: int = 6):
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(35.0)
    sim = handfit.Simulator(model, cons, shape, seed=seed)
    mean, cov = handfit.RoughPrior().build(model, cons, sim.truth(0), shape)
    observations = [obs for _, (_, obs) in zip(range(frames), sim)]
    return handfit.Tracker(model, cons, mean, cov), observations


def overflowing(obs: handfit.Observation) -> handfit.Observation:
    """`obs` with a wrist std that is finite and positive (so it validates) but whose square
    overflows: the update fails after the prediction and the truncation."""
    assert not np.isnan(obs.wrist).any(), "the simulated frame observes the wrist"
    return handfit.Observation(obs.wrist, obs.joints, obs.axes, obs.palm_lines, wrist_std=1e200)


def test_a_step_that_raises_leaves_the_tracker_as_it_was() -> None:
    tracker, observations = simulated_run(10)
    for obs in observations[:5]:
        tracker.step(obs)
    before = tracker.copy()
    bad = overflowing(observations[5])
    for call in (tracker.step, tracker.advance, tracker.update):
        with pytest.raises(handfit.NumericalError):
            call(bad)
        assert tracker.frame == before.frame == 5
        assert tracker.hypothesis_count == before.hypothesis_count
        np.testing.assert_array_equal(tracker.mean, before.mean)
        np.testing.assert_array_equal(tracker.cov, before.cov)
    # And it goes on as if the failed calls had not been made.
    for obs in observations[5:]:
        a, b = tracker.step(obs), before.step(obs)
        assert a.frame == b.frame
        np.testing.assert_array_equal(a.mean, b.mean)


def met_while_busy(long_call, probes, rounds: int = 200) -> list[BaseException]:
    """Runs `long_call` in a thread and calls each probe from this one until one raises
    RuntimeError while the thread is inside; returns the errors met (one per probe at most)."""
    busy = threading.Event()

    def worker() -> None:
        busy.set()
        long_call()

    thread = threading.Thread(target=worker)
    thread.start()
    busy.wait()
    errors: dict[int, BaseException] = {}
    for _ in range(rounds):
        for k, probe in enumerate(probes):
            if k in errors:
                continue
            try:
                probe()
            except RuntimeError as e:
                errors[k] = e
        if len(errors) == len(probes) or not thread.is_alive():
            break
    thread.join()
    return [errors[k] for k in sorted(errors)]


def assert_says_not_shareable(errors: list[BaseException], class_name: str) -> None:
    assert errors, "the two threads never met inside the object"
    for e in errors:
        message = str(e)
        assert f"a {class_name} is not shareable between threads" in message, message
        assert f"{class_name}.copy()" in message and "borrowed" not in message, message


def test_reading_a_tracker_another_thread_steps_says_why_not() -> None:
    # Read-only methods and properties, and timed_steps itself, hit while another thread is
    # inside timed_steps get the same message as the stepping methods.
    tracker, observations = simulated_run(40)
    probes = [
        lambda: tracker.frame,
        lambda: tracker.mean,
        lambda: tracker.cov,
        lambda: tracker.estimate(),
        lambda: tracker.hypothesis_count,
        lambda: tracker.config,
        lambda: tracker.copy(),
        lambda: repr(tracker),
        lambda: tracker.timed_steps(observations[:1]),
    ]
    errors = met_while_busy(lambda: [tracker.timed_steps(observations) for _ in range(100)], probes)
    assert len(errors) >= 3, f"only {len(errors)} of the probes met the other thread"
    assert_says_not_shareable(errors, "Tracker")


def test_a_smoother_used_from_two_threads_says_why_not() -> None:
    tracker, observations = simulated_run(60)
    smoother = handfit.FixedLagSmoother(tracker, tracker.mean, tracker.cov, lag=8)
    probes = [
        lambda: smoother.step(observations[0]),
        lambda: smoother.window_len,
        lambda: smoother.filter_estimate(),
        lambda: smoother.copy(),
    ]
    errors = met_while_busy(lambda: [smoother.step(obs) for obs in observations], probes)
    assert_says_not_shareable(errors, "FixedLagSmoother")
    # copy() is an independent smoother that steps on its own.
    twin = smoother.copy()
    a, b = smoother.step(observations[-1]), twin.step(observations[-1])
    np.testing.assert_array_equal(a.mean, b.mean)


def at_a_fold(model: handfit.HandModel) -> tuple[int, handfit.Observation, np.ndarray, np.ndarray]:
    """The palm facing the camera (90° about the hand's x axis) with theta_0_1 on its lower
    limit, the noise-free record there, and a prior 1.5σ inside the limit on that angle alone
    (0.15 ± 0.1): the angle's index, the record, the prior's mean and covariance."""
    x = generic_state(model)
    x[model.index("q0") : model.index("q3") + 1] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]
    k = model.index("theta_0_1")
    x[k] = 0.0
    obs = handfit.project(model, x)
    prior = x.copy()
    prior[k] = 0.15
    p0 = np.eye(model.state_dim) * 1e-6
    p0[k, k] = 0.1**2
    return k, obs, prior, p0


def test_fold_correction_moves_a_flexion_at_its_limit_toward_its_exact_posterior(model: handfit.HandModel) -> None:
    # The palm facing the camera (90° about the hand's x axis) and theta_0_1 on its lower limit:
    # segment 1 lies in the image plane, where the view holds its flexion only to second order.
    # From a prior 1.5σ inside the limit the plain update keeps the mean about that far from
    # the truth in its own std; the corrected one brings it nearer. With no limit on the angle
    # (constraints without bounds) the option changes nothing.
    k, obs, prior, p0 = at_a_fold(model)
    z = {}
    for fold in (False, True):
        t = handfit.Tracker(
            model,
            handfit.Constraints.paper_table1(),
            prior,
            p0,
            max_hypotheses=1,
            update="ekf",
            robust_threshold=None,
            fold_correction=fold,
        )
        assert t.config["fold_correction"] is fold
        t.update(obs)
        z[fold] = t.mean[k] / np.sqrt(t.cov[k, k])
    assert z[True] < z[False] - 0.5, z
    assert handfit.Tracker(model, handfit.Constraints.paper_table1(), prior, p0).config["fold_correction"] is False

    means = []
    for fold in (False, True):
        t = handfit.Tracker(model, handfit.Constraints.empty(model), prior, p0, max_hypotheses=1, fold_correction=fold)
        t.update(obs)
        means.append(t.mean)
    np.testing.assert_array_equal(means[0], means[1])


def test_fold_scope_finger_leaves_the_shape_where_the_whole_line_moves_it(model: handfit.HandModel) -> None:
    # The same fold as above, with theta_0_1 correlated (0.6) with finger 0's proximal length:
    # the whole regression line ("state") moves the length with the corrected angle; the
    # finger's scope leaves the length's mean and variance alone.
    k, obs, prior, p0 = at_a_fold(model)
    r = model.index("r_0_1")
    p0[r, r] = 2.0**2
    p0[k, r] = p0[r, k] = 0.6 * 0.1 * 2.0

    def updated(**fold: object) -> handfit.Tracker:
        t = handfit.Tracker(
            model,
            handfit.Constraints.empty(model) if not fold else handfit.Constraints.paper_table1(),
            prior,
            p0,
            max_hypotheses=1,
            update="ekf",
            robust_threshold=None,
            **fold,  # type: ignore[arg-type]
        )
        t.update(obs)
        return t

    plain = updated(fold_correction=False)
    whole = updated(fold_correction=True)
    finger = updated(fold_correction=True, fold_scope="finger")
    assert whole.config["fold_scope"] == "state" and finger.config["fold_scope"] == "finger"
    assert abs(whole.mean[r] - plain.mean[r]) > 1e-3 * np.sqrt(plain.cov[r, r])
    assert finger.mean[r] == plain.mean[r] and finger.cov[r, r] == plain.cov[r, r]
    assert not np.array_equal(finger.mean, whole.mean)
    np.linalg.cholesky(finger.cov)
    with pytest.raises(ValueError, match="fold_scope"):
        handfit.Tracker(model, handfit.Constraints.paper_table1(), prior, p0, fold_scope="fingers")
