"""The mean of the per-episode scores beside the IQM, from an evaluate.py --json file.

    python docs/experiments/mean_scores.py docs/results/evaluate_learned.json --scenario rig

The interquartile mean drops the lowest quarter of the episodes, so a starter that fails up to
a quarter of them (score 0) loses nothing in it; the mean counts every failure. Prints, per
row of the scenario: success rate, IQM (as evaluate.py reports it) and the mean score with its
95 % bootstrap interval (lg_env.optimal.scores.mean_ci95, the same bootstrap as the IQM's).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lg_env.optimal.scores import mean_ci95


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", type=Path, help="an evaluate.py --json result file")
    ap.add_argument("--scenario", required=True)
    args = ap.parse_args()
    rows = [r for r in json.loads(args.json.read_text())["results"]
            if r["scenario"] == args.scenario]
    if not rows:
        raise SystemExit(f"no rows for scenario {args.scenario!r} in {args.json}")
    print("| starter | success | score IQM | score mean [95 % CI] |\n|---|---|---|---|")
    for r in rows:
        mean, (low, high) = mean_ci95([e["score"] for e in r["per_episode"]])
        print(f"| {r['agent']} | {r['successes']}/{r['episodes']} | {r['score_iqm']:.3f} | "
              f"{mean:.3f} [{low:.3f}, {high:.3f}] |")


if __name__ == "__main__":
    main()
