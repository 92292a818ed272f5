"""examples/dask_batch.py on a LocalCluster: one JSON Lines file per sequence, the same
estimates as track_pngs, a bad folder reported without stopping the others."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

import handfit

ROOT = Path(__file__).resolve().parents[2]
FRAMES = sorted((ROOT / "fixtures" / "two_finger").glob("frame_*.png"))

distributed = pytest.importorskip(
    "distributed", reason="dask.distributed is not installed: the test extra installs it (pip install '.[test]')"
)


@pytest.fixture(scope="module")
def dask_batch():  # type: ignore[no-untyped-def]
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import dask_batch

        yield dask_batch
    finally:
        sys.path.remove(str(ROOT / "examples"))


def copy_frames(folder: Path, count: int) -> Path:
    folder.mkdir(parents=True)
    for p in FRAMES[:count]:
        shutil.copy(p, folder / p.name)
    return folder


def test_sequences_run_as_dask_tasks_on_a_local_cluster(dask_batch, model: handfit.HandModel, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    root = tmp_path / "data"
    good = {"a/seq": copy_frames(root / "a" / "seq", 5), "b/seq": copy_frames(root / "b" / "seq", 6)}
    bad = copy_frames(root / "bad", 3)
    (bad / FRAMES[1].name).write_bytes(b"not a png")
    out = tmp_path / "out"
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        summaries = dask_batch.run([root], out, client, max_hypotheses=2)
    assert [Path(s["folder"]).relative_to(root).as_posix() for s in summaries] == ["a/seq", "b/seq", "bad"]
    assert "error" in summaries[2] and "frame_0001.png" in summaries[2]["error"]
    assert not (out / "bad").exists()
    for name, folder in good.items():
        records = [json.loads(line) for line in (out / name / "track.jsonl").read_text().splitlines()]
        direct = handfit.track_pngs(handfit.sequence_frames(folder), model, max_hypotheses=2)
        assert [r["frame"] for r in records] == list(range(len(direct)))
        for r, e in zip(records, direct):
            np.testing.assert_array_equal([r["mean"][n] for n in e.state_names], e.mean)
            assert r["scale"] == e.scale
    with pytest.raises(ValueError, match="would both write"):
        copy_frames(tmp_path / "other" / "a" / "seq", 1)
        dask_batch.find_sequences([root, tmp_path / "other"])


def test_the_command_line_reports_a_failed_folder_in_its_exit_status(
    dask_batch, tmp_path: Path, capsys: pytest.CaptureFixture[str]  # type: ignore[no-untyped-def]
) -> None:
    root = tmp_path / "data"
    copy_frames(root / "seq", 3)
    (copy_frames(root / "bad", 2) / FRAMES[0].name).write_bytes(b"")
    out = tmp_path / "out"
    assert dask_batch.main([str(root), "--out-dir", str(out), "--workers", "1", "--max-hypotheses", "1"]) == 1
    err = capsys.readouterr().err
    assert "bad: failed" in err and "1 of 2 sequences tracked" in err and "1 failed" in err, err
    assert len((out / "seq" / "track.jsonl").read_text().splitlines()) == 3
