#!/usr/bin/env python3
"""Instructions per tracked frame of a `handfit` binary, counted by callgrind.

Criterion's wall times on a shared virtual machine scatter by up to 2x between rounds a
minute apart (BENCHMARKS.md); an instruction count does not depend on the load. This runs
`handfit track` under `valgrind --tool=callgrind` twice, on the first `--skip` frames of a
folder and on its first `--frames` frames, and prints the difference divided by the frames
between: the instructions (Ir) of one tracked frame, the first frame's search left out.
With `--top K` it also prints the K functions with the most instructions of their own
(exclusive) per tracked frame.

    python3 benches/instructions.py target/release/handfit fixtures/two_finger
    python3 benches/instructions.py OLD/handfit fixtures/two_finger --compare target/release/handfit
    python3 benches/instructions.py target/release/handfit fixtures/foreign/five_00 \\
        --model five-finger --top 15 -- --outline

Arguments after `--` (the last of the command line) go to `handfit track` (e.g. `--outline`, `--config FILE`). A
restart between the two counts runs the whole search on that frame and is reported:
the figure then is not a steady-state frame's. Needs valgrind (callgrind) and
callgrind_annotate on the PATH; a valgrind run is about 50x slower than the binary.
"""

import argparse
import json
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile


def count(binary, frames, model, extra, workdir, tag):
    """Runs `handfit track` on `frames` under callgrind; returns (Ir, records, profile path)."""
    folder = workdir / tag
    folder.mkdir()
    for f in frames:
        shutil.copy(f, folder / f.name)
    out = workdir / f"{tag}.jsonl"
    profile = workdir / f"{tag}.callgrind"
    cmd = [
        "valgrind", "--tool=callgrind", f"--callgrind-out-file={profile}",
        str(binary), "track", str(folder), "--model", model, "--out", str(out), *extra,
    ]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{run.stderr[-2000:]}")
    m = re.search(r"Collected : (\d+)", run.stderr)
    if not m:
        sys.exit(f"no instruction count in valgrind's output:\n{run.stderr[-2000:]}")
    records = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    return int(m.group(1)), records, profile


def exclusive(profile):
    """Instructions of each function's own code (callgrind_annotate's exclusive counts)."""
    text = subprocess.run(
        ["callgrind_annotate", "--threshold=100", "--auto=no", str(profile)],
        capture_output=True, text=True, check=True,
    ).stdout
    costs, listing = {}, False
    for line in text.splitlines():
        if "file:function" in line:
            listing = True
            continue
        m = re.match(r"\s*([\d,]+) \(\s*[\d.]+%\)\s+(.*)", line) if listing else None
        if m:
            name = re.sub(r" \[.*\]$", "", m.group(2).strip()).split(":", 1)[-1]
            costs[name] = costs.get(name, 0) + int(m.group(1).replace(",", ""))
    return costs


def per_frame(binary, args, workdir, tag):
    """(Ir per tracked frame, restarts between the counts, exclusive costs per frame)."""
    frames = sorted(
        p for p in pathlib.Path(args.dir).glob("*.png") if p.stem != "background"
    )[: args.frames]
    if len(frames) <= args.skip:
        sys.exit(f"{args.dir}: {len(frames)} frames, need more than --skip {args.skip}")
    n = len(frames) - args.skip
    few, _, few_profile = count(binary, frames[: args.skip], args.model, args.extra, workdir, f"{tag}_few")
    many, records, many_profile = count(binary, frames, args.model, args.extra, workdir, f"{tag}_all")
    restarts = sum(1 for r in records[args.skip:] if r.get("reinitialised"))
    costs = {}
    if args.top:
        a, b = exclusive(few_profile), exclusive(many_profile)
        costs = {k: (b.get(k, 0) - a.get(k, 0)) / n for k in set(a) | set(b)}
    return (many - few) / n, restarts, costs


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary", help="the handfit binary")
    ap.add_argument("dir", help="a folder of PNG frames")
    ap.add_argument("--model", default="two-finger")
    ap.add_argument("--skip", type=int, default=10, help="frames before the counted ones (default 10)")
    ap.add_argument("--frames", type=int, default=40, help="frames in all (default 40)")
    ap.add_argument("--compare", help="a second binary, counted the same way; prints the ratio second / first")
    ap.add_argument("--top", type=int, default=0, help="print the K functions with most own instructions")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:cut])
    args.extra = argv[cut + 1:]
    with tempfile.TemporaryDirectory() as tmp:
        workdir = pathlib.Path(tmp)
        results = []
        for k, binary in enumerate([args.binary] + ([args.compare] if args.compare else [])):
            ir, restarts, costs = per_frame(binary, args, workdir, f"b{k}")
            results.append(ir)
            note = f", {restarts} restarts among them (not steady state)" if restarts else ""
            print(f"{binary}: {ir / 1e6:.3f} M instructions per tracked frame "
                  f"(frames {args.skip}..{args.frames - 1} of {args.dir}){note}")
            total = sum(costs.values())
            for name, c in sorted(costs.items(), key=lambda kv: -kv[1])[: args.top]:
                print(f"  {c / 1e6:8.3f} M {100 * c / total:5.1f} %  {name[:120]}")
        if args.compare:
            print(f"ratio {results[1] / results[0]:.3f} (second / first)")


if __name__ == "__main__":
    main()
