"""The optimal reference as the benchmark computes it: lg_env.optimal's oracle started from
energy shaping's episode (:mod:`freepistonstart.oracle.starts`).

* :func:`solve_episode` (``python -m freepistonstart.oracle --env ID --seed N --json FILE``,
  ``freepiston-oracle``): the fastest start of one episode;
* :mod:`freepistonstart.oracle.references`: the shipped solutions of evaluate.py's episodes,
  a stale one solved again;
* ``python -m freepistonstart.oracle.regenerate``: recompute the shipped solutions;
* ``python -m freepistonstart.oracle.restamp``: carry them across a change that moves no number;
* ``python -m freepistonstart.oracle.selfcheck``: an independent search the oracle must not
  lose to.
"""

from __future__ import annotations

from typing import Any, Mapping

from lg_env.optimal import solve
from lg_env.optimal.episode import make_episode
from freepistonstart.oracle.starts import energy_shaping_actions, energy_shaping_starts

__all__ = ["solve_episode", "energy_shaping_actions", "energy_shaping_starts"]


def solve_episode(env_id: str, seed: int, env_kwargs: Mapping[str, Any] | None = None,
                  **settings: Any) -> dict[str, Any]:
    """:func:`lg_env.optimal.solve.solve_episode` from energy shaping's episode and its
    farther-first alternative, played on the episode's own environment; ``settings``: that
    function's other keywords (budget, guesses, progress, ...)."""
    ep = make_episode(env_id, seed, env_kwargs)
    first, alternatives = energy_shaping_starts(ep)
    return solve.solve_episode(env_id, seed, env_kwargs, energy_shaping=first,
                               alternatives=alternatives, env=ep.env, **settings)
