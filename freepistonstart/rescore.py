"""Score an evaluate.py record again against new oracle references, without re-running a starter.

    python -m freepistonstart.rescore docs/results/evaluate_learned.json --write
    python -m freepistonstart.rescore RECORD.json --references SOLUTIONS.json --write

A score is T_opt / T_agent. When the optimal reference improves, every score moves while every
starter's episode stays what it was: the trajectories depend on the environment and the
starter only. So each row is rebuilt from its stored episodes with evaluate.py's own
``summarise`` and the new references, and every field that does not depend on the reference
(success, times, currents, pressures, failures, per-episode values) must come out equal to the
stored one; if one differs, the record is not from this code and nothing is written. The
``optimal`` row is rebuilt by replaying the new references' actions, as evaluate.py does.

``--references``: an oracle solutions file (``freepistonstart.oracle.regenerate --out``) holding every
episode of the record; default: the shipped solutions of the default episodes. An episode
without a current reference is an error (this tool never solves; regenerate does). With
``--write`` the record (and its markdown table beside it, if there is one) is rewritten in place
through a temporary file, and the record's ``optimal`` field says which solutions it was scored
against; without it the tool only reports what would move.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

from lg_env import scenarios as scenario_registry
from lg_env.tools.atomic_files import CorruptFile, NotWritable, check_writable, read_json, write_text
from lg_env.optimal.provenance import code_hash
from lg_env.optimal.solutions import DATA_FILE, entry_is_current, load_file

# Fields of a row that depend on the reference; every other field must be reproduced.
SCORE_FIELDS = ("score_iqm", "score_ci95", "scored_episodes", "oracle_beaten", "per_episode")


class RescoreError(RuntimeError):
    """The record cannot be rescored (one line, shown without a traceback)."""


def references_for(record: dict[str, Any], solutions: dict[str, Any]
                   ) -> dict[str, dict[int, dict[str, Any]]]:
    """scenario -> seed -> the current reference of every episode the record holds."""
    seeds: dict[str, set[int]] = {}
    for row in record["results"]:
        seeds.setdefault(row["scenario"], set()).update(int(e["seed"]) for e in row["per_episode"])
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for sc, wanted in seeds.items():
        spec = scenario_registry.get(sc)
        kwargs = dict(spec.oracle_env_kwargs or {})
        env = gym.make(spec.env_id, **kwargs)
        out[sc] = {}
        for seed in sorted(wanted):
            entry = solutions.get("scenarios", {}).get(sc, {}).get(str(seed))
            if not entry_is_current(entry, spec.env_id, seed, env, kwargs):
                raise RescoreError(f"no current reference for {sc} seed {seed} in the solutions "
                                   "file; solve it first (python -m freepistonstart.oracle.regenerate)")
            out[sc][seed] = entry
        env.close()
    return out


def rescore(record: dict[str, Any], refs: dict[str, dict[int, dict[str, Any]]]
            ) -> tuple[list[dict[str, Any]], list[str]]:
    """The record's rows scored against refs, and one line per row whose IQM score moved."""
    from freepistonstart import benchmark as E

    base_seed = int(record["seed"])
    rows, moved = [], []
    for row in record["results"]:
        sc = row["scenario"]
        t_opt = {seed: ref["t_opt_s"] for seed, ref in refs[sc].items()}
        seeds = [int(e["seed"]) for e in row["per_episode"]]
        if row["agent"] == "optimal":
            env = gym.make(scenario_registry.get(sc).env_id)
            new = E.optimal_row(env, sc, seeds, {s: refs[sc][s] for s in seeds}, t_opt,
                                base_seed)
            env.close()
        else:
            episodes = [E.Episode(**{k: v for k, v in e.items() if k != "score"})
                        for e in row["per_episode"]]
            new = E.summarise(row["agent"], sc, episodes, t_opt,
                              privileged=bool(row.get("privileged", False)), seed=base_seed)
            kept = {k: v for k, v in row.items() if k not in SCORE_FIELDS}
            differ = [k for k, v in kept.items() if new.get(k) != v]
            if differ:
                raise RescoreError(f"{row['agent']} on {sc}: {', '.join(differ)} differ from "
                                   "the stored row: the record is not from this code")
            new = {k: new.get(k, v) for k, v in row.items()} | {
                k: new[k] for k in new if k not in row}
        if new.get("score_iqm") != row.get("score_iqm"):
            old, now = row.get("score_iqm"), new.get("score_iqm")
            moved.append(f"{row['agent']:30s} {sc:15s} score IQM "
                         f"{'-' if old is None else f'{old:.3f}'} -> "
                         f"{'-' if now is None else f'{now:.3f}'}")
        rows.append(new)
    return rows, moved


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m freepistonstart.rescore",
                                 description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("records", nargs="+", type=Path, metavar="RECORD.json")
    ap.add_argument("--references", type=Path, default=DATA_FILE,
                    help="oracle solutions file holding every episode of the records")
    ap.add_argument("--write", action="store_true", help="rewrite the records in place")
    args = ap.parse_args(argv)
    from freepistonstart import benchmark as E

    try:
        if not args.references.is_file():
            raise RescoreError(f"--references {args.references}: no such file")
        solutions = load_file(args.references)
        if args.write:     # every record's folder, before any is rescored
            for path in [p for p in args.records if p.is_file()]:
                try:
                    check_writable(path, "--write")
                except NotWritable as err:
                    raise RescoreError(str(err)) from None
        for path in args.records:
            try:
                record = read_json(path, "evaluate.py record")
            except CorruptFile as err:
                raise RescoreError(str(err)) from None
            if not isinstance(record, dict) or "results" not in record or "seed" not in record:
                raise RescoreError(f"{path}: not an evaluate.py record (no results / seed)")
            rows, moved = rescore(record, references_for(record, solutions))
            print(f"{path}: {len(moved)} of {len(rows)} rows' score IQM moved", file=sys.stderr)
            for line in moved:
                print(f"  {line}", file=sys.stderr)
            if args.write:
                record["results"] = rows
                record.setdefault("optimal", {})["rescored"] = {
                    "command": ["python", "-m", "freepistonstart.rescore", str(path),
                                "--references", str(args.references), "--write"],
                    "solutions_code": solutions.get("code"), "code": code_hash()}
                write_text(path, json.dumps(record, indent=1) + "\n")
                md = path.with_suffix(".md")
                if md.is_file():
                    # the table, then the note evaluate.py prints under it (kept)
                    _, sep, note = md.read_text().partition("\n\n")
                    write_text(md, E.markdown_table(rows) + ("\n\n" + note if sep else "\n"))
    except RescoreError as err:
        print(f"rescore: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
