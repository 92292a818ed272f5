"""The command line where a test needs a terminal: `handfit track -` refuses one on
standard input (a pseudo-terminal stands in for it). Runs the built binary."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def handfit_binary() -> Path:
    """The release binary that `cargo build --release` (and so `scripts/test-all`) makes."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release" / ("handfit.exe" if os.name == "nt" else "handfit")


def test_track_stdin_refuses_a_terminal(tmp_path: Path) -> None:
    """A terminal on standard input is refused before anything is written, with the ffmpeg
    line to pipe instead; an empty pipe is not taken for a terminal."""
    exe = handfit_binary()
    if not exe.is_file():
        pytest.skip(f"{exe} is not built: cargo build --release -p handfit-cli (scripts/test-all builds it first)")
    try:
        leader, follower = os.openpty()
    except (AttributeError, OSError) as e:
        pytest.skip(f"no pseudo-terminal on this system ({e}): the refusal of a terminal on stdin is not tested")
    out = tmp_path / "t.jsonl"
    command = [str(exe), "track", "-", "--out", str(out)]
    try:
        assert os.isatty(follower)
        done = subprocess.run(command, stdin=follower, capture_output=True, text=True, timeout=60)
    finally:
        os.close(follower)
        os.close(leader)
    assert done.returncode == 1, done.stderr
    assert "standard input is a terminal" in done.stderr
    assert "ffmpeg -i video.mp4 -f image2pipe -vcodec png - | handfit track -" in done.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []
    piped = subprocess.run(command, input="", capture_output=True, text=True, timeout=60)
    assert piped.returncode == 1, piped.stderr
    assert "terminal" not in piped.stderr and "no frames" in piped.stderr
