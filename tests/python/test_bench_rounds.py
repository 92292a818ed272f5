"""scripts/bench-rounds: a candidate's rounds against the default's over the same runs of
`handfit bench --json`; each summary figure's median over the candidate's rounds is judged
against the default rounds' min-max, and runs are paired."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "bench-rounds"


def report(path: Path, median: float, worst: tuple[float, float], names=("two_00", "two_01")) -> Path:
    """A bench report of one model with two runs whose final worst errors are `worst`."""
    seqs = [
        {
            "name": n,
            "model": "two_finger",
            "final_worst_px": w,
            "final_signed_px": [w, -w / 2, 0.0, 0.5, 0.0, 0.0],
            "covered": 200,
            "coverage_entries": 240,
        }
        for n, w in zip(names, worst)
    ]
    summary = [
        {"model": "two_finger", "median_worst_px": median, "beyond_10px": 0, "coverage_2sigma": 0.85, "mean_restarts": 0.1}
    ]
    path.write_text(json.dumps({"sequences": seqs, "summary": summary}))
    return path


def run(*args: Path | str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_a_candidate_inside_the_default_rounds_is_said_to_be_inside(tmp_path: Path) -> None:
    d = [report(tmp_path / f"d{k}.json", m, (m, m + 1)) for k, m in enumerate((4.0, 5.0))]
    c = [report(tmp_path / f"c{k}.json", m, (m, m + 1)) for k, m in enumerate((4.2, 4.8, 9.0))]
    out = run(*d, "--", *c)
    assert out.returncode == 0, out.stderr
    assert "median 4.8000: inside" in out.stdout
    assert "every median inside the default's range" in out.stdout
    # The third candidate round (a median of 9.0, off the median of the rounds, so not in the
    # judgement) ends its runs at 9.0 and 10.0 px, beyond every default round's 4-5 and 5-6 px
    # by more than 1 px: both pair as worse.
    assert "candidate rounds 0/0, 0/0, 2/0" in out.stdout


def test_a_candidate_beyond_the_default_rounds_is_said_to_be_outside(tmp_path: Path) -> None:
    d = [report(tmp_path / f"d{k}.json", m, (m, m)) for k, m in enumerate((4.0, 5.0))]
    c = [report(tmp_path / f"c{k}.json", m, (m, m)) for k, m in enumerate((5.5, 6.0))]
    out = run(*d, "--", *c)
    assert out.returncode == 0, out.stderr
    assert "OUTSIDE" in out.stdout
    assert "NOT every median inside" in out.stdout


def test_files_of_different_runs_are_refused(tmp_path: Path) -> None:
    d = report(tmp_path / "d.json", 4.0, (4.0, 4.0))
    c = report(tmp_path / "c.json", 4.0, (4.0, 4.0), names=("two_00", "two_09"))
    out = run(d, "--", c)
    assert out.returncode != 0
    assert "same runs" in out.stderr


def test_the_null_probability_of_outside_is_the_rank_count() -> None:
    # For an odd candidate count the median of its rounds lies above every default round iff
    # the candidate holds the top (n_c + 1) / 2 ranks of all draws: 2 · C(n_d + (n_c − 1)/2, n_d)
    # / C(n_d + n_c, n_c) for both sides, 2 / (n_d + 1) for a single candidate round.
    import importlib.util
    from importlib.machinery import SourceFileLoader
    from math import comb

    loader = SourceFileLoader("bench_rounds", str(SCRIPT))
    spec = importlib.util.spec_from_loader("bench_rounds", loader)
    assert spec is not None
    rounds = importlib.util.module_from_spec(spec)
    loader.exec_module(rounds)
    for n_d, n_c in [(5, 5), (5, 1), (3, 3), (4, 7), (2, 5)]:
        expected = 2 * comb(n_d + n_c // 2, n_d) / comb(n_d + n_c, n_c)
        assert abs(rounds.null_outside(n_d, n_c) - expected) < 1e-12, (n_d, n_c)
    assert rounds.null_outside(5, 5) == 1 / 6
    # An even count by Monte Carlo lies between its odd neighbours' exact values.
    even = rounds.null_outside(5, 4, draws=20_000)
    assert rounds.null_outside(5, 5) - 0.02 < even < rounds.null_outside(5, 3) + 0.02


def test_the_sign_test_rule_shows_a_candidate_worse_on_most_runs_and_not_on_an_even_split(tmp_path: Path) -> None:
    # Eight runs: worse on all eight (one-sided p = 2^-8 < 0.01) is shown worse; worse on four
    # and better on four is not, though both candidates have the same median over runs.
    names = tuple(f"two_0{i}" for i in range(8))
    d = [report(tmp_path / f"d{k}.json", 4.0, (4.0,) * 8, names=names) for k in range(2)]
    worse = [report(tmp_path / f"w{k}.json", 4.0, (5.0,) * 8, names=names) for k in range(2)]
    split = [report(tmp_path / f"s{k}.json", 4.0, (5.0, 3.0) * 4, names=names) for k in range(2)]
    out = run(*d, "--", *worse)
    assert out.returncode == 0, out.stderr
    assert "worse on 8, better on 0" in out.stdout
    assert "sign-test rule: shown worse" in out.stdout and "final worst px (one-sided p 0.0039)" in out.stdout
    out = run(*d, "--", *split)
    assert out.returncode == 0, out.stderr
    assert "worse on 4, better on 4" in out.stdout
    assert "sign-test rule: no paired test shows the candidate worse" in out.stdout
