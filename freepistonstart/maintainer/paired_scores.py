"""Each starter against one reference on the same episodes, from an evaluate.py --json file.

    python -m freepistonstart.maintainer.paired_scores docs/results/evaluate_learned.json --scenario randomized

evaluate.py's intervals are each starter's own: on paired episodes they overlap even where one
starter is slower on nearly every plant, because the plant-to-plant spread both share widens
both. This prints, per row of the scenario, the difference of its score from the reference's
(IQM and mean) with a *paired* 95 % bootstrap interval, and on how many episodes it started
sooner, at the same control step, or later: freepistonstart.benchmark.paired_difference, what
``compare`` of the evaluation API gives, on rows read from a file. Episodes the oracle found no
start on have no score and are left out of the differences, not of the counts.
"""

from __future__ import annotations

import sys
from pathlib import Path

from freepistonstart.benchmark import paired_difference
from freepistonstart.maintainer.command_line import ToolError, parser, run
from freepistonstart.maintainer.evaluate_records import read_record, scenario_rows


def table(path: Path, scenario: str, against: str) -> str:
    record = read_record(path)
    rows = scenario_rows(record, scenario, path)
    if against not in rows:
        raise ToolError(f"--against {against!r}: no row in scenario {scenario!r}; rows: "
                        f"{', '.join(rows)}")
    ref = rows[against]
    iqm = "-" if ref.get("score_iqm") is None else f"{ref['score_iqm']:.3f}"
    lines = [f"{scenario}, against {against} (IQM {iqm}); paired 95 % intervals, seed "
             f"{record['seed']}", "",
             "| starter | success | score IQM | IQM difference [95 % CI] | mean difference "
             "[95 % CI] | sooner / same / later |", "|---|---|---|---|---|---|"]
    for agent, row in rows.items():
        if agent == against or agent == "optimal":
            continue
        try:
            d = paired_difference(row, ref, record["seed"])
        except ValueError as e:
            raise ToolError(str(e)) from None
        own = "-" if row.get("score_iqm") is None else f"{row['score_iqm']:.3f}"
        lines.append(f"| {agent} | {row['successes']}/{row['episodes']} | {own} | "
                     f"{d.iqm_difference:+.4f} [{d.iqm_ci95[0]:+.4f}, {d.iqm_ci95[1]:+.4f}] | "
                     f"{d.mean_difference:+.4f} [{d.mean_ci95[0]:+.4f}, {d.mean_ci95[1]:+.4f}] "
                     f"| {d.sooner} / {d.same} / {d.later} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = parser("paired_scores", __doc__)
    ap.add_argument("json", type=Path, help="an evaluate.py --json result file")
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--against", default="energy_shaping", help="the reference row's agent")

    def body() -> None:
        args = ap.parse_args(argv)
        print(table(args.json, args.scenario, args.against))
    return run("paired_scores", body)


if __name__ == "__main__":
    sys.exit(main())
