"""Carry the shipped oracle solutions across a code change that moves no number.

    python -m freepistonstart.oracle.restamp                 # check every entry, re-stamp if all hold
    python -m freepistonstart.oracle.restamp --resolve 2     # and re-solve 2 episodes per scenario

A solution's fingerprint hashes the source of every file that can move it
(:data:`lg_env.optimal.provenance.CODE_FILES`), so a rename or a restructuring of the plant or
the task refuses all 600 shipped solutions, and regenerating them costs about an hour of two
cores. A refactor that leaves the compiled numbers as they were (to rounding) is shown so here,
per entry, before the new code hash is written:

Numbers are compared to ``SAME_REL`` (1e-12 relative), not bit for bit: numpy's vectorised
kernels take other paths on another CPU (AVX-512 against AVX2), so the same code gives
answers a few ulps apart on two machines (measured: up to 3.7e-16 relative between two x86-64
machines, in 38 of 600 entries, energy shaping's time and the
lower bound; every replay bit for bit). A change that moves the physics moves a number by far
more than 1e-12.

1. the episode: ``env.reset(seed)`` leaves the same start state, packed plant and task arrays
   (the ``episode`` part of the fingerprint is unchanged);
2. the answer: the stored actions, replayed through ``env.step``, start the engine at the
   stored time with the stored strokes, largest turning point and peak pressure;
3. the search's starting point: the energy-shaping starter's episode ends at the stored time
   (or fails, as stored);
4. the lower bound: recomputed, the stored value;
5. the search itself, on a sample: ``--resolve N`` episodes per scenario solved again from
   scratch give the stored entry (wall time aside).

One difference anywhere and nothing is written: the change moved a number, and the solutions
must be recomputed (``python -m freepistonstart.oracle.regenerate``). This is for refactors only; a
physics change fails check 2 by design.

    python -m freepistonstart.oracle.restamp --rebound       # a change to the bound alone (bound.py)
    python -m freepistonstart.oracle.restamp --added-state 4 # the plant state gained 4 slots at its end

``--rebound``: checks 1-3 (and 5) must hold as above; a lower bound that differs (check 4) is
replaced by the recomputed one, and the entry's ``gap`` with it (the oracle's answer does not
depend on the bound). How many moved is recorded in the file's ``restamped`` field.

``--added-state K``: the plant state (``layout.N_STATE``) gained K slots at its end, so every
start state hashes differently. Check 1 then holds if the start state without its last K
slots, with the plant and task arrays, hashes as stored and those K slots are zero at reset:
the episode is the one solved, and the new ``episode`` hash is written with the code hash.
Checks 2-5 as above.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from lg_env.optimal.episode import make_episode
from lg_env.optimal.provenance import (code_hash, combined_hash, episode_hash, fingerprint,
                                       versions)
from lg_env.optimal.solutions import DATA_FILE, ENTRY_KEYS, entry_of, load_file
from lg_env.optimal.solve import replay_in_env
from freepistonstart.oracle import energy_shaping_actions, solve_episode
from lg_env.plant import layout
from lg_env.tools import atomic_files

SAME_REL = 1e-12    # rounding across CPUs, module docstring


def same(got: Any, stored: Any) -> bool:
    """Equal, or for two floats within SAME_REL of each other (module docstring)."""
    if isinstance(got, float) and isinstance(stored, float):
        return math.isclose(got, stored, rel_tol=SAME_REL, abs_tol=0.0)
    return got == stored


# Entry keys a fresh solve must reproduce (wall time and the fingerprint's code part differ).
RESOLVE_KEYS = tuple(k for k in ENTRY_KEYS if k not in ("wall_s", "fingerprint"))


def _entries(data: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    for scenario, entries in data.get("scenarios", {}).items():
        for seed, entry in entries.items():
            yield scenario, seed, entry


def check_entry(scenario: str, seed: int, entry: dict[str, Any], added_state: int = 0
                ) -> tuple[list[str], float | None]:
    """What differs between the stored entry and the present code but the lower bound (empty:
    nothing), and the recomputed lower bound where it differs from the stored one (else None).
    With ``added_state`` > 0 the start state's last slots are new (see the module docstring);
    where the episode checks out so, ``entry["fingerprint"]["episode"]`` is updated in place."""
    from lg_env.scenarios import SCENARIOS
    spec = SCENARIOS[scenario]
    env_id, kwargs = spec.env_id, dict(spec.oracle_env_kwargs or {})
    ep = make_episode(env_id, seed, kwargs)
    problems = []
    fp = fingerprint(env_id, kwargs, ep.S0, ep.P, ep.T)
    if fp["episode"] != entry["fingerprint"]["episode"]:
        k = added_state
        if k > 0 and not np.any(ep.S0[-k:]) and episode_hash(
                env_id, kwargs, ep.S0[:-k], ep.P, ep.T) == entry["fingerprint"]["episode"]:
            entry["fingerprint"]["episode"] = fp["episode"]
        else:
            problems.append("episode arrays (reset state, packed plant or task) differ")
    if entry["actions"] is not None:
        got = replay_in_env(ep, entry["actions"])
        want = {"success": True, "time_s": entry["t_opt_s"], "strokes": entry["strokes"],
                "max_turning_point_mm": entry["max_turning_point_mm"],
                "peak_pressure_bar": entry["peak_pressure_bar"]}
        problems += [f"replay {k}: {got[k]!r} != stored {v!r}" for k, v in want.items()
                     if not same(got[k], v)]
    _, es_ok, es_t = energy_shaping_actions(ep)
    if not same(es_t if es_ok else None, entry["energy_shaping_t_s"]):
        problems.append(f"energy shaping {es_t if es_ok else None!r} != stored "
                        f"{entry['energy_shaping_t_s']!r}")
    t_lb = ep.lower_bound().t_lb_s
    ep.env.close()
    return problems, (None if same(t_lb, entry["t_lower_bound_s"]) else t_lb)


def resolve_matches(scenario: str, seed: int, entry: dict[str, Any]) -> list[str]:
    """Solve the episode again from scratch; what differs from the stored entry."""
    from lg_env.scenarios import SCENARIOS
    spec = SCENARIOS[scenario]
    fresh = entry_of(solve_episode(spec.env_id, seed, spec.oracle_env_kwargs or None))
    return [f"re-solved {k}: {fresh[k]!r} != stored {entry[k]!r}" for k in RESOLVE_KEYS
            if k != "actions" and not same(fresh[k], entry[k])] + (
        ["re-solved actions differ"] if fresh["actions"] != entry["actions"] else [])


def _check(job: tuple[str, int, dict[str, Any], int]) -> tuple[list[str], float | None, str]:
    """check_entry for a worker process: also returns the entry's (possibly updated) episode
    hash, since the worker's copy of the entry is not the caller's."""
    scenario, seed, entry, added_state = job
    problems, t_lb = check_entry(scenario, seed, entry, added_state)
    return problems, t_lb, entry["fingerprint"]["episode"]


def restamp(path: Path = DATA_FILE, resolve: int = 0, write: bool = True,
            say=lambda m: print(m, file=sys.stderr, flush=True), rebound: bool = False,
            added_state: int = 0, jobs: int = 1) -> bool:
    """Check every entry of the solutions file at path; if all hold, write the new code hash
    (with ``rebound``: and the recomputed lower bounds)."""
    data = load_file(path)
    code = code_hash()
    failures = 0
    checked = 0
    moved: dict[str, int] = {}
    todo = [(scenario, int(seed), entry, added_state) for scenario, seed, entry in _entries(data)]
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(jobs) as pool:
            results = list(pool.map(_check, todo, chunksize=8))
    else:
        results = map(_check, todo)
    for (scenario, seed, entry, _), (problems, t_lb, episode) in zip(todo, results):
        entry["fingerprint"]["episode"] = episode     # check_entry may update it (--added-state)
        checked += 1
        if t_lb is not None and rebound:      # the entry gets the recomputed bound and gap
            moved[scenario] = moved.get(scenario, 0) + 1
            say(f"  {scenario} {seed}: lower bound {entry['t_lower_bound_s']!r} -> {t_lb!r}")
            t_opt = entry["t_opt_s"]
            entry["t_lower_bound_s"] = t_lb
            entry["gap"] = t_opt / t_lb if t_opt and t_lb > 0 else None
        elif t_lb is not None:
            problems.append(f"lower bound {t_lb!r} != stored {entry['t_lower_bound_s']!r}")
        if problems:
            failures += 1
            say(f"  {scenario} {seed}: " + "; ".join(problems))
    say(f"checked {checked} entries: {failures} differ"
        + (f"; lower bound recomputed in {sum(moved.values())} ({moved})" if rebound else ""))
    per_scenario: dict[str, int] = {}
    for scenario, seed, entry in _entries(data):
        if per_scenario.get(scenario, 0) >= resolve:
            continue
        per_scenario[scenario] = per_scenario.get(scenario, 0) + 1
        problems = resolve_matches(scenario, int(seed), entry)
        say(f"  re-solved {scenario} {seed}: " + ("; ".join(problems) or "as stored"))
        failures += bool(problems)
    if failures:
        say("not re-stamped: this change moves oracle results; recompute them with "
            "`python -m freepistonstart.oracle.regenerate --only solutions --jobs 2`")
        return False
    if write:
        for _, _, entry in _entries(data):
            fp = entry["fingerprint"]
            fp["code"] = code
            fp["config_hash"] = combined_hash(fp["episode"], code)
        data.update({"code": code, "versions": versions(),
                     "restamped": {"command": "python -m freepistonstart.oracle.restamp"
                                              + (f" --resolve {resolve}" if resolve else "")
                                              + (" --rebound" if rebound else "")
                                              + (f" --added-state {added_state}"
                                                 if added_state else ""),
                                   "entries_checked": checked,
                                   "episodes_resolved": sum(per_scenario.values()),
                                   **({"lower_bounds_recomputed": moved} if rebound else {})}})
        atomic_files.write_text(path, json.dumps(data, separators=(",", ":")))
        say(f"re-stamped {path} with code {code[:12]}")
    return True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m freepistonstart.oracle.restamp",
                                description=__doc__.split("\n")[0])
    p.add_argument("--resolve", type=int, default=0, metavar="N",
                   help="also solve N episodes per scenario again from scratch (about 10 s each)")
    p.add_argument("--check", action="store_true", help="check only, write nothing")
    p.add_argument("--rebound", action="store_true",
                   help="the bound alone changed: store the recomputed lower bounds")
    p.add_argument("--added-state", type=int, default=0, metavar="K",
                   help="the plant state gained K slots at its end (zero at reset)")
    p.add_argument("--file", type=Path, default=DATA_FILE)
    p.add_argument("--jobs", type=int, default=1, help="processes for the checks")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.resolve < 0:
        p.error(f"--resolve must be >= 0, got {args.resolve}")
    if not 0 <= args.added_state < layout.N_STATE:
        p.error(f"--added-state must be in [0, {layout.N_STATE - 1}], got {args.added_state}")
    return 0 if restamp(args.file, args.resolve, write=not args.check,
                        rebound=args.rebound, added_state=args.added_state,
                        jobs=args.jobs) else 1


if __name__ == "__main__":
    sys.exit(main())
