"""Does a fresh oracle search still return the shipped entries whose replay holds under this code?

    python -m freepistonstart.maintainer.resolve_unchanged --per-scenario 2
    python -m freepistonstart.maintainer.resolve_unchanged --per-scenario 2 --scenarios nominal bus_60v

For a physics change that moves only some shipped oracle solutions (``python -m
freepistonstart.oracle.restamp`` lists them), the others replay, start energy shaping and bound
exactly as stored, yet the search that found them may now go elsewhere: it tries candidate action
sequences the stored answer does not contain. This takes, per scenario, the first N entries that
pass restamp's checks 1-4 under the present code and solves each again from scratch (about 10-50
s each on one core), printing "as stored" or what differs (restamp's own comparison). Run in a
checkout of the code before the change, it says whether the search reproduces on this machine at
all. Reads the shipped solutions, writes nothing.
"""

from __future__ import annotations

import sys
from typing import Any, Iterator

from freepistonstart.maintainer.command_line import parser, run
from freepistonstart.oracle.restamp import check_entry, resolve_matches
from lg_env.optimal.solutions import DATA_FILE, load_file
from lg_env.scenarios import SCENARIOS


def unchanged_entries(data: dict[str, Any], scenarios: list[str], per_scenario: int
                      ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Per scenario, the first ``per_scenario`` entries that pass restamp's checks as stored."""
    taken: dict[str, int] = {}
    for scenario, entries in data.get("scenarios", {}).items():
        for seed, entry in entries.items():
            if scenario not in scenarios or taken.get(scenario, 0) >= per_scenario:
                continue
            problems, t_lb = check_entry(scenario, int(seed), entry)
            if problems or t_lb is not None:
                continue                      # moved by the change: restamp reports it
            taken[scenario] = taken.get(scenario, 0) + 1
            yield scenario, int(seed), entry


def main(argv: list[str] | None = None) -> int:
    ap = parser("resolve_unchanged", __doc__)
    ap.add_argument("--per-scenario", type=int, default=2, help="entries per scenario (>= 1)")
    ap.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=list(SCENARIOS))

    def body() -> None:
        args = ap.parse_args(argv)
        if args.per_scenario < 1:
            ap.error(f"--per-scenario must be >= 1, got {args.per_scenario}")
        for scenario, seed, entry in unchanged_entries(load_file(DATA_FILE), args.scenarios,
                                                       args.per_scenario):
            differs = resolve_matches(scenario, seed, entry)
            print(f"{scenario} {seed}: " + ("; ".join(differs) or "as stored"), flush=True)
    return run("resolve_unchanged", body)


if __name__ == "__main__":
    sys.exit(main())
