"""Many sequences from Python: track_many and sequence_frames (mirrors handfit batch)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import handfit

ROOT = Path(__file__).resolve().parents[2]
FRAMES = sorted((ROOT / "fixtures" / "two_finger").glob("frame_*.png"))


def copy_frames(folder: Path, count: int) -> Path:
    folder.mkdir(parents=True)
    for p in FRAMES[:count]:
        shutil.copy(p, folder / p.name)
    return folder


def test_sequence_frames_are_in_natural_order_without_the_background(tmp_path: Path) -> None:
    for name in ["frame_10.png", "frame_2.png", "frame_1.PNG", "background.png", "truth.jsonl"]:
        shutil.copy(FRAMES[0], tmp_path / name)
    assert [p.name for p in handfit.sequence_frames(tmp_path)] == ["frame_1.PNG", "frame_2.png", "frame_10.png"]
    with pytest.raises(FileNotFoundError):
        handfit.sequence_frames(copy_frames(tmp_path / "empty", 0))
    with pytest.raises(NotADirectoryError):
        handfit.sequence_frames(tmp_path / "missing")


def test_track_many_tracks_each_folder_as_track_pngs_and_reports_bad_ones(
    model: handfit.HandModel, tmp_path: Path
) -> None:
    good = [copy_frames(tmp_path / "a" / "seq", 5), copy_frames(tmp_path / "b" / "seq", 7)]
    broken = copy_frames(tmp_path / "broken", 4)
    (broken / FRAMES[2].name).write_bytes(b"not a png")
    empty = copy_frames(tmp_path / "empty", 0)
    folders = [good[0], broken, good[1], empty]
    results = handfit.track_many(folders, model, workers=2, max_hypotheses=2)
    assert [r.folder for r in results] == folders
    assert [r.ok for r in results] == [True, False, True, False]
    for r, folder in zip([results[0], results[2]], good):
        assert r.error is None and r.estimates is not None
        direct = handfit.track_pngs(handfit.sequence_frames(folder), model, max_hypotheses=2)
        assert len(r.estimates) == len(direct) == len(r.frames)
        for e, d in zip(r.estimates, direct):
            np.testing.assert_array_equal(e.mean, d.mean)
            np.testing.assert_array_equal(e.cov, d.cov)
    assert isinstance(results[1].error, handfit.HandfitError) and "frame_0002.png" in str(results[1].error)
    assert results[1].estimates is None and len(results[1].frames) == 4
    assert isinstance(results[3].error, FileNotFoundError) and results[3].frames == []
    # One worker gives the same estimates.
    serial = handfit.track_many(folders[:1], model, workers=1, max_hypotheses=2)
    assert serial[0].estimates is not None and results[0].estimates is not None
    np.testing.assert_array_equal(serial[0].estimates[-1].mean, results[0].estimates[-1].mean)
    with pytest.raises(handfit.HandfitError, match="frame_0002.png"):
        handfit.track_many(folders, model, workers=2, raise_on_error=True, max_hypotheses=2)


def test_track_many_refuses_bad_arguments_before_tracking(model: handfit.HandModel, tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="max_hypothesis"):
        handfit.track_many([tmp_path], model, max_hypothesis=2)
    with pytest.raises(ValueError, match="workers"):
        handfit.track_many([tmp_path], model, workers=0)
    with pytest.raises(TypeError, match="list of folders"):
        handfit.track_many(tmp_path, model)  # type: ignore[arg-type]
    assert handfit.track_many([], model) == []


def test_track_many_defaults_to_the_two_finger_model(model: handfit.HandModel, tmp_path: Path) -> None:
    folder = copy_frames(tmp_path / "seq", 3)
    (default,) = handfit.track_many([folder], workers=1, max_hypotheses=1)
    (given,) = handfit.track_many([folder], model, workers=1, max_hypotheses=1)
    assert default.estimates is not None and given.estimates is not None
    np.testing.assert_array_equal(default.estimates[-1].mean, given.estimates[-1].mean)
