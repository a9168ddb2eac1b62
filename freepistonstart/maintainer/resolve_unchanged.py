"""Does a fresh oracle search still return the shipped entries whose replay holds under this code?

    python docs/experiments/resolve_unchanged.py --per-scenario 2
    python docs/experiments/resolve_unchanged.py --per-scenario 2 --scenarios nominal bus_60v

For a physics change that moves only some shipped oracle solutions (``python -m
lg_env.optimal.restamp`` lists them), the others replay, start energy shaping and bound exactly
as stored, yet the search that found them may now go elsewhere: it tries candidate action
sequences the stored answer does not contain. This takes, per scenario, the first N entries that
pass restamp's checks 1-4 under the present code and solves each again from scratch (about 10-50
s each on one core), printing "as stored" or what differs (restamp's own comparison). Run in a
checkout of the code before the change, it says whether the search reproduces on this machine at
all. Reads the shipped solutions, writes nothing.
"""

from __future__ import annotations

import argparse

from lg_env.optimal.restamp import _entries, check_entry, resolve_matches
from lg_env.optimal.solutions import DATA_FILE, load_file
from lg_env.scenarios import SCENARIOS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-scenario", type=int, default=2)
    ap.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=list(SCENARIOS))
    args = ap.parse_args()
    taken: dict[str, int] = {}
    for scenario, seed, entry in _entries(load_file(DATA_FILE)):
        if scenario not in args.scenarios or taken.get(scenario, 0) >= args.per_scenario:
            continue
        problems, t_lb = check_entry(scenario, int(seed), entry)
        if problems or t_lb is not None:
            continue                      # moved by the change: restamp reports it
        taken[scenario] = taken.get(scenario, 0) + 1
        differs = resolve_matches(scenario, int(seed), entry)
        print(f"{scenario} {seed}: " + ("; ".join(differs) or "as stored"), flush=True)


if __name__ == "__main__":
    main()
