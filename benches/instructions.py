#!/usr/bin/env python3
"""Instructions per tracked frame of a `handfit` binary, counted by callgrind.

Criterion's wall times on a shared virtual machine scatter by up to 2x between rounds a
minute apart (BENCHMARKS.md); an instruction count does not depend on the load. This runs
`handfit track` under `valgrind --tool=callgrind` twice, on the first `--skip` frames of a
folder and on its first `--frames` frames, and prints the difference divided by the frames
between: the instructions (Ir) of one tracked frame, the first frame's search left out.
With `--top K` it also prints the K functions with the most instructions of their own
(exclusive) per tracked frame; with `--stages`, the instructions per tracked frame of the
pipeline's stages (inclusive, every thread's share: the tracks step on rayon's threads),
as `STAGES` defines them by function and caller.

    python3 benches/instructions.py target/release/handfit fixtures/two_finger
    python3 benches/instructions.py OLD/handfit fixtures/two_finger --compare target/release/handfit
    python3 benches/instructions.py target/release/handfit fixtures/foreign/five_00 \\
        --model five-finger --top 15 -- --outline
    python3 benches/instructions.py target/release/handfit fixtures/two_finger --stages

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


# The stages of a tracked frame: (label, function, callers or None for every caller,
# callers left out). Patterns are regular expressions on callgrind's demangled names. A
# function's inclusive cost counts what runs on its own thread's stack: tracks 1.. step on
# rayon's threads (counted there), and a search's grid of candidates runs as rayon jobs,
# partly on the searching thread and partly on the other, so the searches of restarts and
# merges are not counted apart: they are most of "the rest" (the frame less the stages
# without a leading space, which do not overlap).
STAGES = [
    ("rough stage of the tracks (searched)", r"^handfit_vision::rough::rough_pose$", r"step_one_with", None),
    ("rough stage of the tracks (passed on)", r"^handfit_vision::rough::prediction_match$", r"step_one_with", None),
    ("tracker updates", r"^handfit_core::tracker::Tracker::update_with$", None, None),
    (" of which the outline's residuals",
     r"<handfit_vision::outline::residuals::OutlineResiduals as .*Residuals>::linearise_append$", None, r"outline_fit"),
    ("the tracks' outline fits", r"^handfit_vision::outline::fit::outline_fit$", None, None),
    ("the fits' field", r"SilhouetteField::from_mask$", None, r"frame_inputs"),
    ("frame inputs (features, outline field)", r"Pipeline::frame_inputs$", None, None),
    ("the tracks' records", r"pipeline::observe::measure$", r"step_one_with", None),
    ("the tracker's predict, truncate, estimate", r"^handfit_core::tracker::Tracker::(predict|truncate|estimate|cov)$",
     r"step_one_with", None),
    ("decode and mask", r"^handfit_vision::(pipeline::decode|mask::segment::Segmenter::mask)$", None, None),
]


def caller_costs(profile):
    """Per function: its inclusive cost by caller ('' for the total; '#' for its calls), from
    callgrind_annotate's caller tree."""
    text = subprocess.run(
        ["callgrind_annotate", "--inclusive=yes", "--tree=caller", "--threshold=100", "--auto=no", str(profile)],
        capture_output=True, text=True, check=True,
        # Run from the sources' root, callgrind_annotate shortens their paths and groups the
        # entries otherwise; from the profile's folder the names are as parsed here.
        cwd=profile.parent,
    ).stdout
    costs, callers = {}, []
    line_re = re.compile(r"\s*([\d,]+) \(\s*[\d.]+%\)\s+([<*])\s+(.*?)(?: \(([\d,]+)x\))?(?: \[(.*)\])?$")
    for line in text.splitlines():
        m = line_re.match(line)
        if not m:
            callers = []
            continue
        cost, kind, name = int(m.group(1).replace(",", "")), m.group(2), m.group(3).split(":", 1)[-1]
        if kind == "<":
            callers.append((name, cost, int((m.group(4) or "0").replace(",", ""))))
            continue
        # A function's own entry names its object; the inlined parts of others do not.
        if m.group(5) is not None:
            entry = costs.setdefault(name, {"": 0, "#": 0})
            entry[""] += cost
            for c, v, calls in callers:
                entry[c] = entry.get(c, 0) + v
                entry["#"] += calls
        callers = []
    return costs


def stage_cost(costs, function, callers, left_out):
    """Instructions of the functions matching `function`, called from `callers` (all callers
    if None) and not from `left_out`."""
    total = 0
    for name, by_caller in costs.items():
        if not re.search(function, name):
            continue
        if callers is None and left_out is None:
            total += by_caller[""]
            continue
        for c, v in by_caller.items():
            if c not in ("", "#") and (callers is None or re.search(callers, c)) and not (left_out and re.search(left_out, c)):
                total += v
    return total


def per_frame(binary, args, workdir, tag):
    """(Ir per tracked frame, restarts between the counts, exclusive costs per frame, stages per frame)."""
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
    stages = []
    if args.stages:
        a, b = caller_costs(few_profile), caller_costs(many_profile)
        stages = [(label, (stage_cost(b, *spec) - stage_cost(a, *spec)) / n) for label, *spec in STAGES]
        rest = (many - few) / n - sum(c for label, c in stages if not label.startswith(" "))
        searches = sum(e["#"] for k, e in b.items() if k.endswith("::search_avoiding")) - sum(
            e["#"] for k, e in a.items() if k.endswith("::search_avoiding"))
        stages.append((f"the rest ({searches} searches of restarts or merges, any track, among the counted frames)", rest))
    return (many - few) / n, restarts, costs, stages


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary", help="the handfit binary")
    ap.add_argument("dir", help="a folder of PNG frames")
    ap.add_argument("--model", default="two-finger")
    ap.add_argument("--skip", type=int, default=10, help="frames before the counted ones (default 10)")
    ap.add_argument("--frames", type=int, default=40, help="frames in all (default 40)")
    ap.add_argument("--compare", help="a second binary, counted the same way; prints the ratio second / first")
    ap.add_argument("--top", type=int, default=0, help="print the K functions with most own instructions")
    ap.add_argument("--stages", action="store_true", help="print the pipeline's stages (STAGES) per tracked frame")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:cut])
    args.extra = argv[cut + 1:]
    with tempfile.TemporaryDirectory() as tmp:
        workdir = pathlib.Path(tmp)
        results = []
        for k, binary in enumerate([args.binary] + ([args.compare] if args.compare else [])):
            ir, restarts, costs, stages = per_frame(binary, args, workdir, f"b{k}")
            results.append(ir)
            note = f", {restarts} restarts among them (not steady state)" if restarts else ""
            print(f"{binary}: {ir / 1e6:.3f} M instructions per tracked frame "
                  f"(frames {args.skip}..{args.frames - 1} of {args.dir}){note}")
            total = sum(costs.values())
            for name, c in sorted(costs.items(), key=lambda kv: -kv[1])[: args.top]:
                print(f"  {c / 1e6:8.3f} M {100 * c / total:5.1f} %  {name[:120]}")
            for label, c in stages:
                print(f"  {c / 1e6:8.3f} M {100 * c / ir:5.1f} %  {label}" if c else f"  {label}")
        if args.compare:
            print(f"ratio {results[1] / results[0]:.3f} (second / first)")


if __name__ == "__main__":
    main()
