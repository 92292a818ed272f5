#!/usr/bin/env python3
"""Sequences per second of `handfit batch` and `handfit.track_many` for 1 and 2 workers.

    cargo build --release && pip install .
    python3 benches/batch_throughput.py [--copies 8] [--repeats 3] [--fixture fixtures/two_finger]

Copies the fixture's frames into COPIES sequence folders of a temporary root, then times
`handfit batch ROOT --jobs N --out-dir OUT` (the binary at target/release/handfit) and
`handfit.track_many(folders, model, workers=N)` for N = 1 and 2, REPEATS times each,
alternating, and prints each one's median wall-clock time, sequences per second, the
speed-up of 2 workers over 1, and the median CPU time (user + system, all threads): on a
machine shared with other work the wall-clock figures depend on the others' load, the CPU
time much less. Both run the default pipeline.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import handfit

ROOT = Path(__file__).resolve().parents[1]


def cpu_seconds(who: int) -> float:
    """User + system CPU seconds of this process (all threads) or of its waited-for children."""
    u = resource.getrusage(who)
    return u.ru_utime + u.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--copies", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fixture", type=Path, default=ROOT / "fixtures" / "two_finger")
    args = parser.parse_args()
    binary = ROOT / "target" / "release" / "handfit"
    frames = handfit.sequence_frames(args.fixture)
    model = handfit.HandModel.two_finger()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        folders = []
        for k in range(args.copies):
            folder = data / f"seq_{k}"
            folder.mkdir(parents=True)
            for p in frames:
                shutil.copy(p, folder / p.name)
            folders.append(folder)
        times: dict[tuple[str, int], list[float]] = {}
        cpu: dict[tuple[str, int], list[float]] = {}
        for r in range(args.repeats):
            for workers in (1, 2):
                out = Path(tmp) / f"out_{r}_{workers}"
                t0, c0 = time.perf_counter(), cpu_seconds(resource.RUSAGE_CHILDREN)
                subprocess.run(
                    [str(binary), "--quiet", "batch", str(data), "--jobs", str(workers), "--out-dir", str(out)],
                    check=True,
                    capture_output=True,
                )
                times.setdefault(("handfit batch", workers), []).append(time.perf_counter() - t0)
                cpu.setdefault(("handfit batch", workers), []).append(cpu_seconds(resource.RUSAGE_CHILDREN) - c0)
                t0, c0 = time.perf_counter(), cpu_seconds(resource.RUSAGE_SELF)
                results = handfit.track_many(folders, model, workers=workers)
                times.setdefault(("track_many", workers), []).append(time.perf_counter() - t0)
                cpu.setdefault(("track_many", workers), []).append(cpu_seconds(resource.RUSAGE_SELF) - c0)
                assert all(res.ok for res in results), [res.error for res in results if not res.ok]
    print(f"{args.copies} sequences of {len(frames)} frames ({args.fixture.name}), median of {args.repeats}")
    print(f"{'runner':<14} {'workers':>7} {'seconds':>8} {'seq/s':>7} {'speed-up':>8} {'cpu s':>6}")
    for runner in ("handfit batch", "track_many"):
        one = statistics.median(times[(runner, 1)])
        for workers in (1, 2):
            t = statistics.median(times[(runner, workers)])
            c = statistics.median(cpu[(runner, workers)])
            print(f"{runner:<14} {workers:>7} {t:>8.2f} {args.copies / t:>7.2f} {one / t:>8.2f} {c:>6.2f}")


if __name__ == "__main__":
    main()
