"""The leaderboard: one ranked table per scenario, generated from an evaluate.py record.

    python -m lg_env.tools.leaderboard                  # rewrite README.md's leaderboard block
    python -m lg_env.tools.leaderboard --check          # exit 1, one line, if README.md disagrees
    python -m lg_env.tools.leaderboard --print          # print the tables instead of writing them
    python -m lg_env.tools.leaderboard --add out/mine.json   # your rows ranked into the shipped tables

The tables come from ``docs/results/evaluate.json`` (written by ``python evaluate.py --json``;
README.md names the command) and replace what lies between the lines
``<!-- leaderboard:start -->`` and ``<!-- leaderboard:end -->`` of README.md.

Per scenario, starters are ranked by their score's interquartile mean (score = T_opt / T_agent
per episode, 0 for a failed one; lg_env.optimal.scores), then by success rate, then by the
median time to start, each as printed; rows that read the same share a rank. The privileged
``optimal`` row is the reference every score is measured against (1 by definition) and heads
each table unranked. Starters that start no episode of a scenario share the table's last row,
and a scenario where no row starts an episode gets one line instead of a table.

``--add FILE`` ranks the rows of another evaluate.py record (your policy's, ``evaluate.py
--model my_policy.zip --json FILE``) into the shipped tables, marked as yours; its scenarios
only, and its ``optimal`` rows are left out (the shipped table has them). Rows compare fairly
only over the same episodes: run the default ``--seed 0`` and ``--episodes 100``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Iterable, Sequence
from lg_env.tools import atomic_files

ROOT = Path(__file__).resolve().parents[2]
START = "<!-- leaderboard:start -->"
END = "<!-- leaderboard:end -->"
DEFAULT_RESULTS = ROOT / "docs" / "results" / "evaluate.json"
DEFAULT_README = ROOT / "README.md"
REFERENCE = "optimal"


class LeaderboardError(Exception):
    """Reported as one line on stderr."""


def load_record(path: str | Path) -> dict[str, Any]:
    """An evaluate.py ``--json`` record; LeaderboardError names the file if it is not one."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise LeaderboardError(f"cannot read evaluate.py record {path}: {err}") from None
    if not isinstance(record, dict) or not isinstance(record.get("results"), list):
        raise LeaderboardError(f"{path} is not an evaluate.py --json record (no 'results' list)")
    return record


def _rank_key(row: dict[str, Any]) -> tuple:
    # on the printed digits: rows that read the same share a rank
    score = row.get("score_iqm")
    median = row.get("time_to_start_s_median")
    return (score is None, -round(score or 0.0, 3), -row["successes"] / row["episodes"],
            median is None, round(median or 0.0, 3))


def _success(row: dict[str, Any]) -> str:
    lo, hi = row["success_ci95"]
    return f"{row['successes']}/{row['episodes']} [{100 * lo:.0f}, {100 * hi:.0f}] %"


def _score(row: dict[str, Any]) -> str:
    if row.get("score_iqm") is None:
        return "-"
    lo, hi = row["score_ci95"]
    return f"{row['score_iqm']:.3f} [{lo:.3f}, {hi:.3f}]"


def _median(row: dict[str, Any]) -> str:
    t = row.get("time_to_start_s_median")
    return "-" if t is None else f"{t:.3f} s"


def scenario_table(scenario: str, rows: Sequence[dict[str, Any]], env_id: str,
                   description: str = "", yours: Iterable[int] = ()) -> list[str]:
    """Markdown lines of one scenario's ranked table. ``yours``: indices into ``rows`` to mark."""
    yours = set(yours)
    head = f"**{scenario}** (`{env_id}`)" + (f": {description}" if description else "")
    reference = [r for r in rows if r["agent"] == REFERENCE]
    ranked = sorted((i for i, r in enumerate(rows) if r["agent"] != REFERENCE),
                    key=lambda i: (_rank_key(rows[i]), rows[i]["agent"]))
    if not any(r["successes"] for r in rows):
        episodes = sorted({r["episodes"] for r in rows})
        return [head + f". No starter starts an episode here, nor the optimal reference "
                f"(0/{'/'.join(map(str, episodes))} each)."]
    lines = [head, "",
             "| rank | starter | score IQM [95 % CI] | success [95 % CI] | median time to start |",
             "|---|---|---|---|---|"]
    for r in reference:
        lines.append(f"| - | {REFERENCE} (privileged reference) | {_score(r)} | {_success(r)} "
                     f"| {_median(r)} |")
    none = [i for i in ranked if not rows[i]["successes"]]
    ranked = [i for i in ranked if rows[i]["successes"]]
    rank, previous = 0, None
    for place, i in enumerate(ranked, 1):
        key = _rank_key(rows[i])
        if key != previous:
            rank, previous = place, key
        name = rows[i]["agent"] + (" (yours)" if i in yours else "")
        lines.append(f"| {rank} | {name} | {_score(rows[i])} | {_success(rows[i])} "
                     f"| {_median(rows[i])} |")
    for episodes in sorted({rows[i]["episodes"] for i in none}):
        group = [i for i in none if rows[i]["episodes"] == episodes]
        names = ", ".join(rows[i]["agent"] + (" (yours)" if i in yours else "") for i in group)
        lines.append(f"| - | started none: {names} | - | {_success(rows[group[0]])} each | - |")
    return lines


def _scenario_order(record: dict[str, Any]) -> list[str]:
    order: list[str] = []
    for r in record["results"]:
        if r["scenario"] not in order:
            order.append(r["scenario"])
    return order


def _env_id(record: dict[str, Any], scenario: str) -> str:
    info = record.get("scenarios", {}).get(scenario, {})
    ids = [r.get("env_id") for r in record["results"] if r["scenario"] == scenario]
    return info.get("env_id") or next((i for i in ids if i), "?")


def render(record: dict[str, Any], added: dict[str, Any] | None = None,
           results_name: str = "docs/results/evaluate.json") -> str:
    """The leaderboard block (without its marker lines): a line naming the package version,
    the command and the episodes it was made with, then one table per scenario."""
    versions = record.get("versions", {})
    command = " ".join(record.get("command", ["evaluate.py"]))
    lines = [f"Generated by `python -m lg_env.tools.leaderboard` from `{results_name}`, made with "
             f"freepistonstart {versions.get('freepistonstart', '?')} by `python {command}` "
             f"({record.get('episodes', '?')} episodes per starter and scenario, the same "
             f"episodes for every starter, `--seed {record.get('seed', '?')}`)."]
    if added is not None:
        lines[0] += (f" Rows marked (yours): {added.get('episodes', '?')} episodes, "
                     f"`--seed {added.get('seed', '?')}`, freepistonstart "
                     f"{added.get('versions', {}).get('freepistonstart', '?')}.")
    scenarios = _scenario_order(record)
    if added is not None:
        scenarios = [s for s in scenarios if s in _scenario_order(added)]
    for sc in scenarios:
        rows = [r for r in record["results"] if r["scenario"] == sc]
        yours: list[int] = []
        if added is not None:
            shipped_names = {r["agent"] for r in rows}
            for r in added["results"]:
                if r["scenario"] == sc and r["agent"] != REFERENCE:
                    if r["agent"] in shipped_names:
                        continue        # a shipped starter re-run: the shipped row stands
                    yours.append(len(rows))
                    rows.append(r)
        description = record.get("scenarios", {}).get(sc, {}).get("description", "")
        lines += ["", *scenario_table(sc, rows, _env_id(record, sc), description, yours)]
    return "\n".join(lines)


def readme_block(text: str, readme: str = "README.md") -> tuple[int, int]:
    """Offsets of the text between the marker lines of ``text``."""
    start, end = text.find(START), text.find(END)
    if start < 0 or end < 0 or end < start:
        raise LeaderboardError(f"{readme} has no '{START}' ... '{END}' block")
    return start + len(START), end


def with_leaderboard(text: str, block: str, readme: str = "README.md") -> str:
    start, end = readme_block(text, readme)
    return text[:start] + "\n" + block + "\n" + text[end:]


def check(readme: Path, results: Path) -> str | None:
    """None if the README's block is the one ``results`` gives, else the one-line reason."""
    text = readme.read_text()
    expected = with_leaderboard(text, render(load_record(results), results_name=_name(results)),
                                readme.name)
    if text != expected:
        return (f"{readme.name}'s leaderboard differs from {_name(results)}: run "
                "python -m lg_env.tools.leaderboard")
    return None


def _name(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lg_env.tools.leaderboard",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--results", type=Path, default=DEFAULT_RESULTS, metavar="FILE",
                   help=f"evaluate.py --json record (default {_name(DEFAULT_RESULTS)})")
    p.add_argument("--readme", type=Path, default=DEFAULT_README, metavar="FILE",
                   help=f"file with the leaderboard block (default {_name(DEFAULT_README)})")
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 with one line if the README's block is stale")
    p.add_argument("--print", action="store_true", dest="print_only",
                   help="print the tables instead of writing the README")
    p.add_argument("--add", type=Path, metavar="FILE",
                   help="print the tables with this evaluate.py record's rows ranked in "
                   "(implies --print)")
    args = p.parse_args(argv)
    try:
        record = load_record(args.results)
        if args.add is not None or args.print_only:
            added = load_record(args.add) if args.add is not None else None
            print(render(record, added, _name(args.results)))
            return 0
        if args.check:
            reason = check(args.readme, args.results)
            if reason:
                print(reason, file=sys.stderr)
                return 1
            return 0
        text = args.readme.read_text()
        new = with_leaderboard(text, render(record, results_name=_name(args.results)),
                               args.readme.name)
        if new != text:
            atomic_files.write_text(args.readme, new)
            print(f"{_name(args.readme)}: leaderboard rewritten from {_name(args.results)}",
                  file=sys.stderr)
        return 0
    except (LeaderboardError, OSError) as err:
        print(f"lg_env.tools.leaderboard: error: {err}", file=sys.stderr)
        return 1 if args.check else 2


if __name__ == "__main__":
    sys.exit(main())
