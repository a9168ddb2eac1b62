"""Where the best starters are far from the optimum: the episodes whose reference the global
stage made faster, against the rest.

    python -m research.headroom --rev REV --json docs/results/headroom.json

``--rev``: a git revision whose ``lg_env/optimal/data/evaluate_default.json`` holds the
references of the local searches alone. Per scenario: how many episodes' reference moved by at
least ``--moved-ms``, and for each starter the mean per-episode score on those episodes and on
the rest, and how many episodes score below 0.9 (from ``docs/results/evaluate.json``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = "lg_env/optimal/data/evaluate_default.json"
STARTERS = ("energy_shaping", "energy_shaping_encoder", "learned_robust", "learned_rig")


def mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", required=True, help="git revision whose references to compare with")
    ap.add_argument("--moved-ms", type=float, default=4.5)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    try:
        old = json.loads(subprocess.check_output(["git", "show", f"{args.rev}:{SOLUTIONS}"],
                                                 cwd=ROOT, stderr=subprocess.DEVNULL))
    except subprocess.CalledProcessError:
        print(f"headroom: error: no {SOLUTIONS} at revision {args.rev!r}", file=sys.stderr)
        return 2
    new = json.loads((ROOT / SOLUTIONS).read_text())
    record = json.loads((ROOT / "docs/results/evaluate.json").read_text())
    out: dict = {}
    for sc, entries in new["scenarios"].items():
        if sc not in old["scenarios"]:           # a scenario added after that revision
            print(f"{sc:15s} no references at revision {args.rev}: left out")
            continue
        moved = {int(s) for s, e in entries.items()
                 if e["t_opt_s"] and old["scenarios"][sc][s]["t_opt_s"]
                 and (old["scenarios"][sc][s]["t_opt_s"] - e["t_opt_s"]) * 1e3 >= args.moved_ms}
        rows = {}
        for r in record["results"]:
            if r["scenario"] != sc or r["agent"] not in STARTERS or r["score_iqm"] is None:
                continue
            scores = [(e["seed"], e["score"]) for e in r["per_episode"] if e["score"] is not None]
            rows[r["agent"]] = {
                "mean_on_moved": mean([x for s, x in scores if s in moved]),
                "mean_elsewhere": mean([x for s, x in scores if s not in moved]),
                "below_0_9": sum(x < 0.9 for _, x in scores)}
        out[sc] = {"moved": len(moved), "starters": rows}
        for name, v in rows.items():
            on = "-" if v["mean_on_moved"] is None else f"{v['mean_on_moved']:.3f}"
            print(f"{sc:15s} {name:24s} moved >= {args.moved_ms:g} ms: {len(moved):3d} episodes, "
                  f"mean score there {on}, elsewhere {v['mean_elsewhere']:.3f}; "
                  f"{v['below_0_9']} episodes below 0.9")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"what": __doc__.splitlines()[0], "rev": args.rev, "moved_ms": args.moved_ms,
             "scenarios": out, "command": ["python", "-m", "research.headroom",
                                           *(sys.argv[1:] if argv is None else argv)]},
            indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
