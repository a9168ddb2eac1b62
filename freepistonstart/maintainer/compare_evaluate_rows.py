"""Two evaluate.py --json files, row by row: how far apart are they, and where?

    python -m freepistonstart.maintainer.compare_evaluate_rows docs/results/evaluate.json OTHER.json

For every (agent, scenario) row in both files, the largest relative difference of any number in
it (per-episode fields included) and the field where it is, and whether an episode's outcome
differs; rows in one file only are listed. For runs of the same code on two machines, whose rows
are not bit for bit (docs/guide/performance.md). Reads, writes nothing; exit code 0 either way.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from freepistonstart.maintainer.command_line import parser, run
from freepistonstart.maintainer.evaluate_records import read_record


def differences(a: Any, b: Any, path: str, out: list[tuple[float, str]]) -> None:
    """(relative difference, field path) of every leaf where a and b differ; inf for a
    non-numeric difference (an outcome, a missing key)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(a.keys() | b.keys()):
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


def compare(first: Path, second: Path) -> list[str]:
    """The report's lines."""
    a, b = ({(r["agent"], r["scenario"]): r for r in read_record(path)["results"]}
            for path in (first, second))
    lines = [f"{key[0]} / {key[1]}: only in {first if key in a else second}"
             for key in sorted(a.keys() ^ b.keys())]
    equal = 0
    for key in sorted(a.keys() & b.keys()):
        out: list[tuple[float, str]] = []
        differences(a[key], b[key], "", out)
        if not out:
            equal += 1
            continue
        worst, where = max(out)
        flips = sum(1 for _, p in out if p.endswith(".outcome"))
        lines.append(f"{key[0]} / {key[1]}: largest difference {worst:.3g} at {where.lstrip('.')}"
                     + (f"; {flips} episode outcome(s) differ" if flips else ""))
    lines.append(f"{equal} of {len(a.keys() & b.keys())} common rows equal in every field")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = parser("compare_evaluate_rows", __doc__)
    ap.add_argument("first", type=Path, help="an evaluate.py --json result file")
    ap.add_argument("second", type=Path, help="another")

    def body() -> None:
        args = ap.parse_args(argv)
        print("\n".join(compare(args.first, args.second)))
    return run("compare_evaluate_rows", body)


if __name__ == "__main__":
    sys.exit(main())
