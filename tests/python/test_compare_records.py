"""scripts/compare-records: records equal but for their timings compare identical; any other
difference, a missing field, a missing record, is reported with the exit status 1."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "compare-records"


def record(frame: int, value: float, timing: int) -> dict:
    return {
        "schema": 4,
        "frame": frame,
        "mean": {"tx": value, "r_0_1": 60.0},
        "hypotheses": [{"id": 0, "mean": {"tx": value}}],
        "timing_us": {"decode": timing, "vision": 2 * timing},
    }


def write(path: Path, records: list[dict]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def compare(a: Path, b: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), str(a), str(b)], capture_output=True, text=True, check=False)


def test_records_that_differ_only_in_their_timings_are_identical(tmp_path: Path) -> None:
    a = write(tmp_path / "a.jsonl", [record(0, 1.5, 10), record(1, float("nan"), 11)])
    b = write(tmp_path / "b.jsonl", [record(0, 1.5, 99), record(1, float("nan"), 7)])
    out = compare(a, b)
    assert out.returncode == 0, out.stdout
    assert "identical (2 records)" in out.stdout


def test_a_changed_value_a_missing_field_or_record_is_a_difference(tmp_path: Path) -> None:
    base = [record(0, 1.5, 10), record(1, 2.5, 11)]
    a = write(tmp_path / "a.jsonl", base)
    changed = json.loads(json.dumps(base))
    changed[1]["hypotheses"][0]["mean"]["tx"] = 2.5000000000001
    missing = json.loads(json.dumps(base))
    del missing[0]["mean"]["r_0_1"]
    for name, other in [("changed", changed), ("missing field", missing), ("missing record", base[:1])]:
        out = compare(a, write(tmp_path / f"{name}.jsonl", other))
        assert out.returncode == 1, (name, out.stdout)
        assert "DIFFER" in out.stdout, name
    out = compare(a, write(tmp_path / "c.jsonl", changed))
    assert "[1].hypotheses[0].mean.tx" in out.stdout
