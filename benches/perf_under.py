#!/usr/bin/env python3
"""Self and inclusive shares of the perf samples whose call chain holds one frame.

    perf record --call-graph dwarf,16384 -F 500 -o perf.data $B --bench --profile-time 6 '^step/five_finger$'
    perf script -i perf.data -F ip,sym --inline | python3 benches/perf_under.py 'Tracker::advance' [N]

The benchmark binary sets up every group before it profiles one (the smoother's warm-up,
the vision sequence), so `perf report`'s shares mix that setup in. This keeps only the
samples under the ANCHOR frame (a substring of a symbol, inlined frames included), and
prints each symbol's share of them: self time (the leaf) and inclusive (anywhere in the
chain). N limits the rows (default 30). Standard library only.
"""

from __future__ import annotations

import collections
import re
import sys


def samples(lines):
    """Call chains (leaf first) from `perf script -F ip,sym` output."""
    chain: list[str] = []
    for line in lines:
        if not line.strip():
            if chain:
                yield chain
            chain = []
            continue
        if line[0] in " \t":
            parts = line.strip().split(" ", 1)
            if len(parts) == 2:
                chain.append(re.sub(r"\+0x[0-9a-f]+$", "", parts[1].rsplit(" (", 1)[0]))
    if chain:
        yield chain


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    anchor = sys.argv[1]
    rows = int(sys.argv[2]) if len(sys.argv) > 2 else 30
    leaf: collections.Counter[str] = collections.Counter()
    incl: collections.Counter[str] = collections.Counter()
    n = 0
    for chain in samples(sys.stdin):
        if not any(anchor in s for s in chain):
            continue
        n += 1
        leaf[chain[0]] += 1
        for s in set(chain):
            incl[s] += 1
    if n == 0:
        print(f"no sample has {anchor!r} in its call chain", file=sys.stderr)
        return 1
    print(f"{n} samples under {anchor}")
    for title, counter in (("self", leaf), ("inclusive", incl)):
        print(f"{title}:")
        for s, c in counter.most_common(rows):
            print(f"  {100 * c / n:5.1f} %  {s[:120]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
