"""Two evaluate.py --json files, row by row: how far apart are they, and where?

    python docs/experiments/compare_evaluate_rows.py docs/results/evaluate.json OTHER.json

For every (agent, scenario) row in both files, the largest relative difference of any number in
it (per-episode fields included) and the field where it is, and whether an episode's outcome
differs; rows in one file only are listed. For runs of the same code on two machines, whose rows are not bit for bit
(docs/guide/performance.md). Reads, writes nothing.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any


def differences(a: Any, b: Any, path: str, out: list[tuple[float, str]]) -> None:
    """(relative difference, field path) of every leaf where a and b differ; inf for a
    non-numeric difference (an outcome, a missing key)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in a.keys() | b.keys():
            differences(a.get(k), b.get(k), f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            differences(x, y, f"{path}[{i}]", out)
    elif (isinstance(a, (int, float)) and isinstance(b, (int, float))
          and not isinstance(a, bool) and not isinstance(b, bool)):
        if a != b:
            out.append((abs(a - b) / max(abs(a), abs(b)), path))
    elif a != b:
        out.append((math.inf, path))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first", type=Path)
    ap.add_argument("second", type=Path)
    args = ap.parse_args()
    rows = []
    for path in (args.first, args.second):
        if not path.is_file():
            raise SystemExit(f"{path}: no such file (give two evaluate.py --json files)")
        rows.append({(r["agent"], r["scenario"]): r for r in json.loads(path.read_text())["results"]})
    a, b = rows
    for key in sorted(a.keys() ^ b.keys()):
        print(f"{key[0]} / {key[1]}: only in {args.first if key in a else args.second}")
    equal = 0
    for key in sorted(a.keys() & b.keys()):
        out: list[tuple[float, str]] = []
        differences(a[key], b[key], "", out)
        if not out:
            equal += 1
            continue
        worst, where = max(out)
        flips = sum(1 for d, p in out if p.endswith(".outcome"))
        print(f"{key[0]} / {key[1]}: largest difference {worst:.3g} at {where.lstrip('.')}"
              + (f"; {flips} episode outcome(s) differ" if flips else ""))
    print(f"{equal} of {len(a.keys() & b.keys())} common rows equal in every field")


if __name__ == "__main__":
    main()
