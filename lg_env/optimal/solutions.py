"""Shipped oracle solutions for evaluate.py's default episodes, checked on load.

``lg_env/optimal/data/evaluate_default.json`` holds, per scenario and reset seed, the oracle's
result (time, actions, turning points, lower bound) with its fingerprint
(:mod:`lg_env.optimal.provenance`). :func:`reference_for` returns an episode's entry only if
its fingerprint matches the present code and episode *and* its actions still start the engine
when replayed through the compiled step; otherwise :class:`References` recomputes the entry
with the solver its caller gives (and says so). The programs' store, which solves from energy
shaping's episode, is ``freepistonstart.oracle.references.References``; regenerate the file with
``python -m freepistonstart.oracle.regenerate``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from lg_env.envs import task
from lg_env.optimal import rollout as R
from lg_env.optimal.episode import make_episode
from lg_env.optimal.provenance import fingerprint

DATA_FILE = Path(__file__).resolve().parent / "data" / "evaluate_default.json"
# What an entry keeps of a solve_episode result.
ENTRY_KEYS = ("t_opt_s", "t_lower_bound_s", "gap", "replay_success", "strokes", "actions",
              "max_turning_point_mm", "peak_pressure_bar", "energy_shaping_t_s", "x0_mm",
              "fingerprint", "strategy", "evaluations", "wall_s")


def entry_of(result: dict[str, Any]) -> dict[str, Any]:
    return {k: result[k] for k in ENTRY_KEYS}


def load_file(path: Path = DATA_FILE) -> dict[str, Any]:
    if not path.is_file():
        return {"scenarios": {}}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return {"scenarios": {}}


def entry_is_current(entry: dict[str, Any] | None, env_id: str, seed: int,
                     env=None, env_kwargs: dict[str, Any] | None = None) -> bool:
    """Fingerprint matches and the actions replay to the recorded outcome (``env``: an
    environment of env_id made with ``env_kwargs`` to reuse)."""
    if not entry:
        return False
    kwargs = dict(env_kwargs or {})
    ep = make_episode(env_id, seed, kwargs, env=env)
    fp = fingerprint(env_id, kwargs, ep.S0, ep.P, ep.T)
    if fp["config_hash"] != entry.get("fingerprint", {}).get("config_hash"):
        return False
    if entry["actions"] is None:
        return entry["t_opt_s"] is None
    stats = np.zeros(R.N_STATS)
    outcome, _, t_end = R.replay(ep.S0, ep.P, ep.T, ep.n_substeps,
                                 np.asarray(entry["actions"], dtype=np.float64), stats)
    return outcome == task.SUCCESS and abs(t_end - entry["t_opt_s"]) < 1e-9


# Episodes solved afresh in this process (env_id, kwargs, seed) -> entry: a second evaluate.main call
# (tests, notebooks) does not solve them again.
_SOLVED: dict[tuple[str, int], dict[str, Any]] = {}


def remember_solved(env_id: str, env_kwargs: dict[str, Any] | None, seed: int,
                    entry: dict[str, Any]) -> None:
    """An entry solved elsewhere (a Ray worker of evaluate.py --workers), for References.get
    to use in this process once it replays as recorded."""
    _SOLVED[(env_id, json.dumps(dict(env_kwargs or {}), sort_keys=True), seed)] = entry


# The solver of a stale entry: (env_id, seed, env_kwargs or None) -> a solve_episode result.
Solver = Callable[[str, int, "dict[str, Any] | None"], "dict[str, Any]"]


class References:
    """Oracle entries for (scenario, seed), from the shipped file or recomputed by ``solve``
    (the caller's: the oracle starts from a starter's episode that this package does not
    play)."""

    def __init__(self, solve: Solver, path: Path = DATA_FILE,
                 note: Callable[[str], None] | None = None) -> None:
        self.solve = solve
        self.path = path
        self.data = load_file(path)
        self.note = note or (lambda m: print(m, file=sys.stderr))
        self.recomputed = 0
        self._envs: dict[str, Any] = {}

    def get(self, scenario: str, env_id: str, seed: int,
            env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
        """``env_kwargs``: overrides of the scenario's id for the oracle's environment (a
        scenario with realistic sensing is solved on the same plant with ideal sensing)."""
        kwargs = dict(env_kwargs or {})
        entry = self.data.get("scenarios", {}).get(scenario, {}).get(str(seed))
        env_key = (env_id, json.dumps(kwargs, sort_keys=True))
        if env_key not in self._envs:
            import gymnasium as gym
            self._envs[env_key] = gym.make(env_id, **kwargs)
        env = self._envs[env_key]
        if entry_is_current(entry, env_id, seed, env, kwargs):
            return entry
        key = (*env_key, seed)
        if key in _SOLVED and entry_is_current(_SOLVED[key], env_id, seed, env, kwargs):
            return _SOLVED[key]
        if self.recomputed == 0:
            self.note(f"note: shipped oracle solutions in {self.path.name} do not match this "
                      "code / episode; recomputing (a few s each; refresh the file with "
                      "`python -m freepistonstart.oracle.regenerate`)")
        self.recomputed += 1
        entry = entry_of(self.solve(env_id, seed, kwargs or None))
        _SOLVED[key] = entry
        self.data.setdefault("scenarios", {}).setdefault(scenario, {})[str(seed)] = entry
        return entry
