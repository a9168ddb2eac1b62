"""The mean of the per-episode scores beside the IQM, from an evaluate.py --json file.

    python -m freepistonstart.maintainer.mean_scores docs/results/evaluate_learned.json --scenario rig

The interquartile mean drops the lowest quarter of the episodes, so a starter that fails up to
a quarter of them (score 0) loses nothing in it; the mean counts every failure. Prints, per
row of the scenario, a markdown table: success rate, IQM (as evaluate.py reports it) and the
mean score with its 95 % bootstrap interval (lg_env.optimal.scores.mean_ci95, the same bootstrap
as the IQM's). Episodes without an oracle start have no score and are left out of the mean.
"""

from __future__ import annotations

import sys
from pathlib import Path

from freepistonstart.maintainer.command_line import ToolError, parser, run
from freepistonstart.maintainer.evaluate_records import read_record, scenario_rows
from lg_env.optimal.scores import mean_ci95


def table(path: Path, scenario: str) -> str:
    lines = ["| starter | success | score IQM | score mean [95 % CI] |", "|---|---|---|---|"]
    for agent, r in scenario_rows(read_record(path), scenario, path).items():
        scores = [e["score"] for e in r["per_episode"] if e["score"] is not None]
        if not scores:
            raise ToolError(f"{agent!r} on {scenario!r} in {path}: no episode has a score")
        mean, (low, high) = mean_ci95(scores)
        iqm = "-" if r.get("score_iqm") is None else f"{r['score_iqm']:.3f}"
        lines.append(f"| {agent} | {r['successes']}/{r['episodes']} | {iqm} | "
                     f"{mean:.3f} [{low:.3f}, {high:.3f}] |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = parser("mean_scores", __doc__)
    ap.add_argument("json", type=Path, help="an evaluate.py --json result file")
    ap.add_argument("--scenario", required=True)

    def body() -> None:
        args = ap.parse_args(argv)
        print(table(args.json, args.scenario))
    return run("mean_scores", body)


if __name__ == "__main__":
    sys.exit(main())
