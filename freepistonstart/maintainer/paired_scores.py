"""Each starter against one reference on the same episodes, from an evaluate.py --json file.

    python docs/experiments/paired_scores.py docs/results/evaluate_learned.json --scenario randomized

evaluate.py's intervals are each starter's own: on paired episodes they overlap even where one
starter is slower on nearly every plant, because the plant-to-plant spread both share widens
both. This prints, per row of the scenario, the difference of its score from the reference's
(IQM and mean) with a *paired* 95 % bootstrap interval (episodes resampled with their pairs,
lg_env.optimal.scores.paired_difference_ci95; the same resamples and seed as evaluate.py's),
and on how many episodes it started sooner, at the same control step, or later (a failure is
later than a start; two failures the same). Episodes the oracle found no start on have no
score and are left out of the differences, not of the counts.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lg_env.optimal.scores import paired_difference_ci95

SAME_S = 1e-9     # times are sums of float control periods: equal to within a few ulps


def sooner_same_later(episodes: list[dict], reference: list[dict]) -> tuple[int, int, int]:
    counts = [0, 0, 0]
    for e, r in zip(episodes, reference):
        ok, ref_ok = e["outcome"] == "success", r["outcome"] == "success"
        if ok and ref_ok:
            k = 0 if e["time_s"] < r["time_s"] - SAME_S else 2 if e["time_s"] > r["time_s"] + SAME_S else 1
        else:
            k = 1 if ok == ref_ok else (0 if ok else 2)
        counts[k] += 1
    return counts[0], counts[1], counts[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", type=Path, help="an evaluate.py --json result file")
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--against", default="energy_shaping", help="the reference row's agent")
    args = ap.parse_args()
    try:
        data = json.loads(args.json.read_text())
    except (OSError, ValueError) as e:
        raise SystemExit(f"{args.json}: not an evaluate.py --json result file ({e})")
    if not isinstance(data, dict) or not {"results", "seed"} <= data.keys():
        raise SystemExit(f"{args.json}: not an evaluate.py --json result file (no results/seed)")
    rows = {r["agent"]: r for r in data["results"] if r["scenario"] == args.scenario}
    if not rows:
        raise SystemExit(f"no rows for scenario {args.scenario!r} in {args.json}")
    if args.against not in rows:
        raise SystemExit(f"no row for --against {args.against!r} in scenario {args.scenario!r}; "
                         f"rows: {', '.join(rows)}")
    ref = rows[args.against]["per_episode"]
    print(f"{args.scenario}, against {args.against} (IQM {rows[args.against]['score_iqm']:.3f}); "
          f"paired 95 % intervals, seed {data['seed']}\n")
    print("| starter | success | score IQM | IQM difference [95 % CI] | mean difference [95 % CI] "
          "| sooner / same / later |\n|---|---|---|---|---|---|")
    for agent, row in rows.items():
        if agent == args.against:
            continue
        eps = row["per_episode"]
        if [e["seed"] for e in eps] != [r["seed"] for r in ref]:
            raise SystemExit(f"{agent!r} and {args.against!r} did not run the same episodes")
        pairs = [(e["score"], r["score"]) for e, r in zip(eps, ref) if e["score"] is not None]
        a, b = [p[0] for p in pairs], [p[1] for p in pairs]
        d_iqm, (lo_i, hi_i) = paired_difference_ci95(a, b, "iqm", data["seed"])
        d_mean, (lo_m, hi_m) = paired_difference_ci95(a, b, "mean", data["seed"])
        sooner, same, later = sooner_same_later(eps, ref)
        print(f"| {agent} | {row['successes']}/{row['episodes']} | {row['score_iqm']:.3f} | "
              f"{d_iqm:+.4f} [{lo_i:+.4f}, {hi_i:+.4f}] | {d_mean:+.4f} [{lo_m:+.4f}, "
              f"{hi_m:+.4f}] | {sooner} / {same} / {later} |")


if __name__ == "__main__":
    main()
