#!/usr/bin/env python3
"""Markdown table of the latest criterion results (median, MAD, mean's 95 % CI) for BENCHMARKS.md.

    python3 benches/summary.py [CRITERION_DIR]   # default: $CARGO_TARGET_DIR/criterion, target-bench/criterion

Standard library only. Each row reads `<group>/<function>/new/estimates.json`.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def fmt(ns: float) -> str:
    """A duration in ns with a unit that keeps three or four significant digits."""
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}" if ns / scale < 100 else f"{ns / scale:.0f} {unit}"
    return f"{ns:.0f} ns"


def main() -> int:
    if len(sys.argv) > 1:
        root = Path(sys.argv[1])
    elif os.environ.get("CARGO_TARGET_DIR"):
        root = Path(os.environ["CARGO_TARGET_DIR"]) / "criterion"
    else:
        root = ROOT / "target-bench" / "criterion"
    rows = []
    for est in sorted(root.glob("*/*/new/estimates.json")):
        bench_id = "/".join(est.parts[-4:-2])
        e = json.loads(est.read_text())
        med, mad, mean = e["median"]["point_estimate"], e["median_abs_dev"]["point_estimate"], e["mean"]
        ci = mean["confidence_interval"]
        rows.append((bench_id, med, mad, ci["lower_bound"], ci["upper_bound"]))
    if not rows:
        print(f"no criterion results under {root}", file=sys.stderr)
        return 1
    print("| id | median | MAD | mean, 95 % CI |")
    print("|---|---:|---:|---|")
    for bench_id, med, mad, lo, hi in rows:
        print(f"| `{bench_id}` | {fmt(med)} | ±{fmt(mad)} ({100 * mad / med:.0f} %) | {fmt(lo)} – {fmt(hi)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
