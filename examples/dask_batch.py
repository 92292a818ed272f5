"""Track many sequence folders on a dask.distributed cluster, one JSON Lines file each.

    python examples/dask_batch.py ROOT... --out-dir OUT [--scheduler ADDRESS | --workers N]
                                  [--model two-finger] [--max-hypotheses N] [--smooth LAG]

Every folder at or below a ROOT that holds PNG frames is a sequence (its frames as
``handfit.sequence_frames`` lists them, a ``background.png`` left out). Each is one dask
task: ``handfit.track_pngs`` on a worker, writing OUT/<its path relative to its root>/track.jsonl
(a root that is a sequence: OUT/<the root's name>/track.jsonl), one record per frame
(``frame``, ``file``, ``scale``, ``scale_std``, ``mean`` and ``std`` by state name). Two
sequences with one output are refused before any task runs, as ``handfit batch`` does.
A file appears only when its sequence is complete (written beside it, then renamed). A
sequence that fails is reported with its error and the others go on; the exit status is 1
if any failed.

``--scheduler tcp://host:8786`` uses a running cluster (its workers need handfit and
read access to ROOT and OUT: a shared file system); without it a ``LocalCluster`` of
``--workers`` processes with one thread each runs on this machine. The worker code is
shipped by value (cloudpickle), so the workers need not have this file.

Needs ``dask`` and ``distributed`` (both in the ``test`` extra: ``pip install '.[test]'``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import handfit


def find_sequences(roots: Sequence[Path]) -> List[tuple[Path, str]]:
    """Every folder holding PNG frames at or below the roots, with its output name.

    Raises:
        NotADirectoryError: A root that is not a folder.
        ValueError: No sequence, or two sequences with one output name.
    """
    found: List[tuple[Path, str]] = []
    seen: Dict[str, Path] = {}
    done: set[Path] = set()
    for root in roots:
        if not root.is_dir():
            raise NotADirectoryError(f"{root}: not a folder")
        for dirpath, dirnames, filenames in sorted(os.walk(root)):
            dirnames.sort()
            folder = Path(dirpath)
            frames = [f for f in filenames if f.lower().endswith(".png") and f != handfit.batch.BACKGROUND_NAME]
            if not frames or folder.resolve() in done:
                continue
            done.add(folder.resolve())
            rel = folder.relative_to(root).as_posix()
            name = root.resolve().name if rel == "." else rel
            if name in seen:
                raise ValueError(f"{seen[name]} and {folder} would both write {name}/track.jsonl; use separate --out-dir runs")
            seen[name] = folder
            found.append((folder, name))
    if not found:
        raise ValueError(f"{', '.join(map(str, roots))}: no sequence found (a folder holding PNG frames)")
    return found


def load_model(spec: str) -> handfit.HandModel:
    """``two-finger``, ``five-finger`` or a model TOML file."""
    presets = {"two-finger": handfit.HandModel.two_finger, "five-finger": handfit.HandModel.five_finger}
    return presets[spec]() if spec in presets else handfit.HandModel.from_toml(spec)


def track_folder(folder: str, out: str, model: str, options: Dict[str, Any]) -> Dict[str, Any]:
    """One task: tracks ``folder`` and writes its records to ``out``; returns a summary
    (``folder``, ``out``, ``frames``, ``seconds``, or ``error`` when the sequence failed)."""
    started = time.perf_counter()
    try:
        frames = handfit.sequence_frames(folder)
        estimates = handfit.track_pngs(frames, load_model(model), **options)
    except (handfit.HandfitError, OSError) as e:
        return {"folder": folder, "error": f"{type(e).__name__}: {e}"}
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=target.parent, prefix=f".{target.name}.", delete=False) as f:
        for i, (path, est) in enumerate(zip(frames, estimates)):
            names = est.state_names
            record = {
                "frame": i,
                "file": str(path),
                "scale": est.scale,
                "scale_std": est.scale_std,
                "mean": dict(zip(names, est.mean.tolist())),
                "std": dict(zip(names, est.std.tolist())),
            }
            f.write(json.dumps(record) + "\n")
    os.replace(f.name, target)
    return {"folder": folder, "out": out, "frames": len(frames), "seconds": time.perf_counter() - started}


def run(roots: Sequence[Path], out_dir: Path, client: Any, model: str = "two-finger", **options: Any) -> List[Dict[str, Any]]:
    """Maps ``track_folder`` over the sequences below ``roots`` on ``client``'s cluster;
    the summaries in sequence order."""
    import cloudpickle  # type: ignore[import-untyped]

    # The workers get this module's functions by value: they need handfit, not this file.
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    seqs = find_sequences(roots)
    futures = [
        client.submit(track_folder, str(folder), str(out_dir / name / "track.jsonl"), model, options, pure=False)
        for folder, name in seqs
    ]
    return list(client.gather(futures))


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("roots", nargs="+", type=Path, metavar="ROOT")
    parser.add_argument("--out-dir", type=Path, required=True)
    parser.add_argument("--scheduler", help="address of a running scheduler (default: a LocalCluster)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="LocalCluster processes")
    parser.add_argument("--model", default="two-finger")
    parser.add_argument("--max-hypotheses", type=int)
    parser.add_argument("--smooth", type=int)
    args = parser.parse_args(argv)
    from dask.distributed import Client, LocalCluster

    options = {k: v for k, v in {"max_hypotheses": args.max_hypotheses, "smooth": args.smooth}.items() if v is not None}
    started = time.perf_counter()
    if args.scheduler:
        cluster = None
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
    try:
        summaries = run(args.roots, args.out_dir, client, args.model, **options)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    failed = [s for s in summaries if "error" in s]
    for s in summaries:
        if "error" in s:
            print(f"dask_batch: {s['folder']}: failed: {s['error']}", file=sys.stderr)
        else:
            print(f"dask_batch: {s['folder']}: {s['frames']} frames in {s['seconds']:.2f} s -> {s['out']}", file=sys.stderr)
    seconds = time.perf_counter() - started
    done = len(summaries) - len(failed)
    print(
        f"dask_batch: {done} of {len(summaries)} sequences tracked in {seconds:.2f} s "
        f"({done / max(seconds, 1e-9):.2f} sequences/s); {len(failed)} failed",
        file=sys.stderr,
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
