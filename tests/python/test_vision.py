"""The silhouette pipeline from Python: load_silhouette, extract_features,
render_silhouette, observe, track_pngs (mirrors crates/handfit-vision)."""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

import handfit

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "fixtures"


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def upright_state(model: handfit.HandModel, k: int = 0) -> np.ndarray:
    """The two-finger hand pointing up in a 320 × 240 image, palm rolled 65° about its
    long axis, scale 0.75, fingers mildly flexed; `k` moves it a little (a sequence)."""
    x = np.zeros(model.state_dim)
    x[model.index("tx")], x[model.index("ty")] = 160.0 + 0.5 * k, 212.0
    rz = np.array([math.cos(-math.pi / 4), 0.0, 0.0, math.sin(-math.pi / 4)])
    rx = np.array([math.cos(math.radians(32.5)), math.sin(math.radians(32.5)), 0.0, 0.0])
    q = quat_mul(rz, rx) * math.sqrt(0.75)
    x[model.index("q0") : model.index("q3") + 1] = q
    for f, ab in ((0, -0.15), (1, 0.15)):
        x[model.index(f"theta_{f}_0")] = ab
        for j, a in zip((1, 2, 3), (0.2, 0.3, 0.25)):
            x[model.index(f"theta_{f}_{j}")] = a + 0.01 * k
    x[model.shape_slice] = handfit.paper_hand_shape(35.0)
    return x


def prediction(model: handfit.HandModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A tracker-like prediction around `x` (2 px, 0.01, 3°, 3 px)."""
    std = np.empty(model.state_dim)
    for i, name in enumerate(model.state_names):
        base = name.removesuffix("_dot")
        if base in ("tx", "ty"):
            std[i] = 2.0
        elif base.startswith("q"):
            std[i] = 0.01
        elif base.startswith("theta"):
            std[i] = 0.05
        else:
            std[i] = 3.0
    return x.copy(), np.diag(std**2)


def write_png(path: Path, mask: np.ndarray) -> None:
    """An 8-bit gray PNG of a boolean mask (no imaging library needed)."""
    h, w = mask.shape
    rows = b"".join(b"\x00" + (mask[j].astype(np.uint8) * 255).tobytes() for j in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        return struct.pack(">I", len(data)) + kind + data + crc

    header = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    body = chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + body)


def test_render_silhouette_shape_dtype_and_forearm(model: handfit.HandModel) -> None:
    x = upright_state(model)
    mask = handfit.render_silhouette(model, x, 320, 240)
    assert mask.shape == (240, 320) and mask.dtype == np.bool_
    assert 3000 < mask.sum() < 20000
    with_arm = handfit.render_silhouette(model, x, 320, 240, forearm=True)
    assert with_arm.sum() > mask.sum() and with_arm[-1].any() and not mask[-1].any()
    with pytest.raises(handfit.HandfitValueError) as e:
        handfit.render_silhouette(model, x[:10], 320, 240)
    assert e.value.kind == "DimensionMismatch"


def test_extract_features_of_a_rendered_hand(model: handfit.HandModel) -> None:
    x = upright_state(model)
    mask = handfit.render_silhouette(model, x, 320, 240, forearm=True)
    f = handfit.extract_features(mask)
    assert f.width == 320 and f.height == 240
    assert f.wrist is not None and f.wrist_source == "forearm_narrowing"
    assert abs(f.wrist[0] - 160.0) < 3.0 and abs(f.wrist[1] - 212.0) < 4.0
    u, v = f.palm_center
    assert 140 < u < 180 and 150 < v < 210 and f.palm_radius > 10
    assert len(f.protrusions) == 2
    for p in f.protrusions:
        assert p.tip[1] < f.palm_center[1] - 40  # fingers point up
        assert 5.0 < p.width < 14.0 and p.length > 20.0
        alpha, _rho = p.axis
        assert -math.pi < alpha <= math.pi and all(s > 0 for s in p.axis_std)
    assert all(side in ("left", "right") for side, _ in f.palm_edges)
    # Any array-like of booleans; floats are read as nonzero.
    assert len(handfit.extract_features(mask.astype(float)).protrusions) == 2
    with pytest.raises(handfit.HandfitValueError) as e:
        handfit.extract_features(np.zeros((40, 50), dtype=bool))
    assert e.value.kind == "NoForeground"
    with pytest.raises(handfit.HandfitValueError):
        handfit.extract_features(np.zeros(10, dtype=bool))


def test_observe_with_a_pair_and_with_a_tracker(model: handfit.HandModel) -> None:
    x = upright_state(model)
    mask = handfit.render_silhouette(model, x, 320, 240, forearm=True)
    mean, cov = prediction(model, x)
    obs, candidates = handfit.observe(mask, model, (mean, cov))
    assert isinstance(obs, handfit.Observation) and obs.fingers == 2
    assert np.all(np.isfinite(obs.wrist)) and obs.wrist_std is not None
    assert np.linalg.norm(obs.wrist - x[:2]) < 3.0
    exact = handfit.project(model, x)
    tips = obs.joints[:, 3, :]
    seen = ~np.isnan(tips[:, 0])
    assert seen.any()
    assert np.all(np.linalg.norm(tips[seen] - exact.joints[seen, 3, :], axis=1) < 1.5)
    axes = obs.axes[:, 1:, 0]
    present = ~np.isnan(axes)
    assert present.sum() >= 3
    err = np.angle(np.exp(1j * (axes[present] - exact.axes[:, 1:, 0][present])))
    assert np.median(np.abs(np.degrees(err))) < 1.5
    assert candidates and 0.8 < candidates[0].score <= 1.0
    assert candidates[0].correspondence is not None and len(candidates[0].correspondence) == 2
    assert all(c.correspondence is None for c in candidates[1:])
    assert candidates[0].state.shape == (model.state_dim,)
    # A Tracker's belief works as the prediction.
    tracker = handfit.Tracker(model, handfit.Constraints.paper_table1(), mean, cov)
    obs2, _ = handfit.observe(mask, model, tracker)
    assert obs2.fingers == 2 and np.all(np.isfinite(obs2.wrist))
    with pytest.raises(handfit.HandfitValueError):
        handfit.observe(mask, model, (mean[:5], cov))
    with pytest.raises(handfit.HandfitValueError):
        handfit.observe(mask, model, "not a prediction")  # type: ignore[arg-type]


def test_track_pngs_streams_files(model: handfit.HandModel, tmp_path: Path) -> None:
    paths = []
    for k in range(5):
        mask = handfit.render_silhouette(model, upright_state(model, k), 320, 240, forearm=True)
        path = tmp_path / f"frame_{k:02}.png"
        write_png(path, mask)
        paths.append(path)
    # The file reads back as the rendered mask, up to the clean-up's touch on corners.
    rendered = handfit.render_silhouette(model, upright_state(model), 320, 240, forearm=True)
    assert np.sum(handfit.load_silhouette(paths[0]) != rendered) < 0.01 * rendered.sum()
    cons = handfit.Constraints.paper_table1()
    prior = handfit.RoughPrior().build(model, cons, upright_state(model), handfit.paper_hand_shape(35.0))
    estimates = handfit.track_pngs(paths, model, cons, prior=prior)
    assert len(estimates) == 5 and all(isinstance(e, handfit.Estimate) for e in estimates)
    last = estimates[-1]
    truth = upright_state(model, 4)
    assert abs(last["tx"] - truth[0]) < 3.0 and abs(last["ty"] - truth[1]) < 3.0
    # Without a prior the first silhouette makes one; constraints default to the model's.
    free = handfit.track_pngs([str(p) for p in paths[:2]], model)
    assert len(free) == 2 and abs(free[-1]["tx"] - truth[0]) < 8.0
    with pytest.raises(handfit.HandfitIOError) as e:
        handfit.track_pngs([tmp_path / "missing.png"], model, cons, prior=prior)
    assert e.value.kind == "Io" and "missing.png" in str(e.value)


def test_track_pngs_refuses_frames_of_different_sizes(model: handfit.HandModel, tmp_path: Path) -> None:
    # As the CLI: the headers are checked before any frame is decoded, so a header that
    # claims 8192 x 8192 px fails as a size mismatch, naming the file and both sizes.
    paths = write_upright_frames(model, tmp_path, 2)
    big = tmp_path / "frame_99.png"
    ihdr = struct.pack(">IIBBBBB", 8192, 8192, 8, 0, 0, 0, 0)
    crc = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr) & 0xFFFFFFFF)
    big.write_bytes(b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + crc)
    for frames in (paths + [big], [paths[0], FIXTURES / "bad" / "all_black.png"]):
        with pytest.raises(ValueError) as e:
            handfit.track_pngs(frames, model)
        message = str(e.value)
        assert e.value.kind == "FrameSizeMismatch", message
        assert frames[-1].name in message and "320x240" in message, message
        assert ("8192x8192" if frames[-1] == big else "64x64") in message, message


def write_upright_frames(model: handfit.HandModel, tmp_path: Path, count: int) -> list:
    """`count` rendered upright frames with a forearm, as PNG files in `tmp_path`."""
    paths = []
    for k in range(count):
        mask = handfit.render_silhouette(model, upright_state(model, k), 320, 240, forearm=True)
        paths.append(tmp_path / f"frame_{k:02}.png")
        write_png(paths[-1], mask)
    return paths


@pytest.mark.parametrize("smooth", [1, 2, 3])
def test_track_pngs_with_a_short_smoothing_window(model: handfit.HandModel, tmp_path: Path, smooth: int) -> None:
    """Every window from one frame up runs the pipeline to the end: finite means and
    symmetric positive definite covariances."""
    paths = write_upright_frames(model, tmp_path, 4)
    estimates = handfit.track_pngs(paths, model, smooth=smooth)
    assert len(estimates) == 4
    for e in estimates:
        assert np.all(np.isfinite(e.mean))
        np.testing.assert_array_equal(e.cov, e.cov.T)
        assert np.all(np.linalg.eigvalsh(e.cov) > 0)


def test_track_pngs_recovers_a_lost_track(model: handfit.HandModel, tmp_path: Path) -> None:
    """A prior at 2.5x the scale in the image's corner misses the hand. It is frame 0's
    belief (kept, not replaced by a search: frame 0 is not the run without a prior), and with
    recovery (the default) the pipeline restarts from a search of a later frame and ends
    near the true scale; with recover_below=0 and recover_drift_below=0 it stays lost. A
    threshold outside [0, 1] is a ValueError."""
    paths = write_upright_frames(model, tmp_path, 6)
    cons = handfit.Constraints.paper_table1()
    off = upright_state(model)
    q = slice(model.index("q0"), model.index("q3") + 1)
    off[q] *= math.sqrt(2.5)
    off[model.index("tx")] = 20.0
    off[model.index("ty")] = 20.0
    prior = handfit.RoughPrior().build(model, cons, off, handfit.paper_hand_shape(35.0))
    recovered = handfit.track_pngs(paths, model, cons, prior=prior)
    searched = handfit.track_pngs(paths, model, cons)
    lost = handfit.track_pngs(paths, model, cons, prior=prior, recover_below=0.0, recover_drift_below=0.0)
    ratio = lambda e: e.scale / 0.75  # noqa: E731
    assert abs(recovered[0]["tx"] - searched[0]["tx"]) > 20.0, "the prior was replaced at frame 0"
    assert abs(ratio(recovered[-1]) - 1.0) < 0.3, ratio(recovered[-1])
    assert abs(ratio(lost[-1]) - 1.0) > 2 * abs(ratio(recovered[-1]) - 1.0), (ratio(lost[-1]), ratio(recovered[-1]))
    with pytest.raises(ValueError, match="recovery.min_iou"):
        handfit.track_pngs(paths, model, cons, prior=prior, recover_below=1.5)
    with pytest.raises(ValueError, match="recovery.min_prediction_ratio"):
        handfit.track_pngs(paths, model, cons, prior=prior, recover_drift_below=1.5)


def test_track_pngs_with_a_smoother(model: handfit.HandModel, tmp_path: Path) -> None:
    """smooth=LAG reports the smoothing window's single belief (SPD, not the filter's);
    a lag of 0 or a fixed scale is a ValueError."""
    paths = write_upright_frames(model, tmp_path, 4)
    cons = handfit.Constraints.paper_table1()
    prior = handfit.RoughPrior().build(model, cons, upright_state(model), handfit.paper_hand_shape(35.0))
    # One track: the window's belief is the report (with several tracks they are its hypotheses).
    plain = handfit.track_pngs(paths, model, cons, prior=prior, tracks=1)
    smooth = handfit.track_pngs(paths, model, cons, prior=prior, smooth=3, tracks=1)
    assert len(smooth) == 4
    for e in smooth:
        assert len(e.hypotheses) == 1
        assert np.all(np.linalg.eigvalsh(e.cov) > 0)
    sh = model.shape_slice
    assert any(not np.allclose(a.mean[sh], b.mean[sh], rtol=0, atol=1e-9) for a, b in zip(plain[1:], smooth[1:]))
    with pytest.raises(ValueError, match="smoother.lag"):
        handfit.track_pngs(paths, model, cons, prior=prior, smooth=0)
    fixed = handfit.track_pngs(paths, model, cons, prior=prior, smooth=3, fixed_scale=0.75)
    assert all(abs(e.scale - 0.75) < 1e-4 for e in fixed)


@pytest.mark.parametrize(
    "name, error, kind",
    [
        ("empty.png", handfit.HandfitIOError, "EmptyFile"),
        ("truncated.png", handfit.HandfitIOError, "Truncated"),
        ("jpeg_renamed.png", handfit.HandfitIOError, "NotPng"),
        ("tiny_1x1.png", handfit.HandfitIOError, "TooSmall"),
        ("huge_header.png", handfit.HandfitIOError, "TooLarge"),
        ("all_black.png", handfit.HandfitValueError, "NoForeground"),
        ("all_white.png", handfit.HandfitValueError, None),
    ],
)
def test_bad_files(name: str, error: type[handfit.HandfitError], kind: str | None) -> None:
    with pytest.raises(error) as e:
        handfit.load_silhouette(FIXTURES / "bad" / name)
    if kind is not None:
        assert e.value.kind == kind, str(e.value)
    assert name in str(e.value)
    assert isinstance(e.value, OSError if error is handfit.HandfitIOError else ValueError)


def test_load_silhouette_fixture_and_settings() -> None:
    path = FIXTURES / "vision" / "five_fingers_forearm.png"
    mask = handfit.load_silhouette(path)
    assert mask.dtype == np.bool_ and mask.ndim == 2 and 0 < mask.mean() < 0.5
    f = handfit.extract_features(mask)
    assert len(f.protrusions) == 5
    assert np.array_equal(handfit.load_silhouette(str(path), polarity="bright"), mask)
    with pytest.raises(handfit.HandfitValueError):
        handfit.load_silhouette(path, polarity="sideways")
    with pytest.raises(handfit.HandfitValueError):
        handfit.load_silhouette(path, threshold=2.0)


def test_track_pngs_with_several_tracks(model: handfit.HandModel, tmp_path: Path) -> None:
    """tracks=3 runs three tracks and returns one estimate per frame, finite and SPD, the same
    on a second call (the starts are seeded); tracks=0 is a ValueError naming the setting."""
    paths = write_upright_frames(model, tmp_path, 4)
    several = handfit.track_pngs(paths, model, outline=True, tracks=3)
    again = handfit.track_pngs(paths, model, outline=True, tracks=3)
    assert len(several) == 4
    for a, b in zip(several, again):
        assert np.array_equal(a.mean, b.mean)
        assert np.all(np.isfinite(a.mean))
        assert np.all(np.linalg.eigvalsh(a.cov) > 0)
    with pytest.raises(ValueError, match="tracks.count"):
        handfit.track_pngs(paths, model, tracks=0)


@pytest.mark.parametrize("report", ["mixture", "median"])
def test_track_pngs_reports_the_tracks_mixture(model: handfit.HandModel, tmp_path: Path, report: str) -> None:
    """track_report="mixture" or "median" keeps the best-fitting track's pose (the
    "best_fit" report's) and returns the tracks' summary: one hypothesis per track with
    equal weights, and finite lengths with positive stds; an unknown report is a ValueError
    naming the setting."""
    paths = write_upright_frames(model, tmp_path, 4)
    best = handfit.track_pngs(paths, model, outline=True, tracks=3, track_report="best_fit")
    mixed = handfit.track_pngs(paths, model, outline=True, tracks=3, track_report=report)
    for b, m in zip(best, mixed):
        assert np.array_equal(b.mean, m.mean)
        assert m.mixture and len(m.hypotheses) == 3
        assert all(abs(h.weight - 1.0 / 3.0) < 1e-12 for h in m.hypotheses)
        for name, (value, std) in m.scale_free.items():
            assert np.isfinite(value) and std > 0.0, name
    assert not best[-1].mixture
    assert mixed[-1].scale_free.keys() == best[-1].scale_free.keys()
    with pytest.raises(ValueError, match="tracks.report"):
        handfit.track_pngs(paths, model, tracks=2, track_report="average")


def test_track_pngs_image_scale(model: handfit.HandModel, tmp_path: Path) -> None:
    """image_scale=1.0 is the default (the same track as without it); another factor
    changes the settings and so the track, and stays finite and SPD; a factor that is not
    finite and positive is a ValueError naming the setting."""
    paths = write_upright_frames(model, tmp_path, 3)
    plain = handfit.track_pngs(paths, model, tracks=1)
    same = handfit.track_pngs(paths, model, tracks=1, image_scale=1.0)
    larger = handfit.track_pngs(paths, model, tracks=1, image_scale=1.5)
    for a, b, c in zip(plain, same, larger):
        assert np.array_equal(a.mean, b.mean)
        assert np.all(np.isfinite(c.mean))
        assert np.all(np.linalg.eigvalsh(c.cov) > 0)
    assert not np.array_equal(plain[-1].cov, larger[-1].cov)
    for bad in [0.0, -2.0, float("nan")]:
        with pytest.raises(ValueError, match="image_scale"):
            handfit.track_pngs(paths, model, image_scale=bad)


def test_track_pngs_with_the_outline(model: handfit.HandModel, tmp_path: Path) -> None:
    """outline=True (the default) measures the silhouette outline in each update: the same
    prior gives a different, finite, SPD track from the record alone's that follows the hand;
    with a smoother the window keeps each frame's outline. One track each."""
    paths = write_upright_frames(model, tmp_path, 5)
    cons = handfit.Constraints.paper_table1()
    prior = handfit.RoughPrior().build(model, cons, upright_state(model), handfit.paper_hand_shape(35.0))
    plain = handfit.track_pngs(paths, model, cons, prior=prior, outline=False, tracks=1)
    outline = handfit.track_pngs(paths, model, cons, prior=prior, outline=True, tracks=1)
    default = handfit.track_pngs(paths, model, cons, prior=prior, tracks=1)
    assert all(np.array_equal(a.mean, b.mean) for a, b in zip(outline, default)), "the outline is the default"
    assert len(outline) == 5
    assert any(not np.allclose(a.mean, b.mean, rtol=0, atol=1e-9) for a, b in zip(plain, outline))
    truth = upright_state(model, 4)
    assert abs(outline[-1]["tx"] - truth[0]) < 3.0 and abs(outline[-1]["ty"] - truth[1]) < 3.0
    for e in outline:
        assert np.all(np.isfinite(e.mean))
        assert np.all(np.linalg.eigvalsh(e.cov) > 0)
    # With the smoother the window keeps each frame's outline: other estimates, still finite
    # and positive definite.
    both = handfit.track_pngs(paths, model, cons, prior=prior, outline=True, smooth=3, tracks=1)
    assert len(both) == 5
    assert any(not np.allclose(a.mean, b.mean, rtol=0, atol=1e-9) for a, b in zip(outline, both))
    for e in both:
        assert np.all(np.isfinite(e.mean))
        assert np.all(np.linalg.eigvalsh(e.cov) > 0)


CAMERA = FIXTURES / "camera"


def test_track_pngs_segments_colour_frames(model: handfit.HandModel) -> None:
    """Colour frames with their background track as their rendered silhouettes do (the
    masks agree to a few pixels); skin colour finds the same hand; the background's errors
    are typed: a missing file is an OSError, a size mismatch or too few frames for the
    median a ValueError, and so is an unknown method."""
    seq = CAMERA / "skin_brick"
    frames = sorted(seq.glob("frame_*.png"))[:6]
    masks = [seq / "masks" / p.name for p in frames]
    cons = handfit.Constraints.paper_table1()
    binary = handfit.track_pngs(masks, model, cons)
    by_background = handfit.track_pngs(frames, model, cons, segment="background", background=seq / "background.png")
    by_skin = handfit.track_pngs(frames, model, cons, segment="skin")
    for track in (by_background, by_skin):
        assert len(track) == 6
        assert abs(track[-1]["tx"] - binary[-1]["tx"]) < 3.0, (track[-1]["tx"], binary[-1]["tx"])
        assert abs(track[-1].scale / binary[-1].scale - 1.0) < 0.05
    with pytest.raises(OSError, match="nothing.png"):
        handfit.track_pngs(frames, model, cons, background=seq / "nothing.png")
    with pytest.raises(ValueError, match="background"):
        handfit.track_pngs(frames, model, cons, background=FIXTURES / "bad" / "all_black.png")
    with pytest.raises(ValueError, match="only 6"):
        handfit.track_pngs(frames, model, cons, segment="background", background_frames=10)
    with pytest.raises(ValueError, match="mask.segment"):
        handfit.track_pngs(frames, model, cons, segment="colour")
