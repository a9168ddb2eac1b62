"""The starter's episodes the oracle's search starts from: energy shaping's, played here.

The oracle (lg_env.optimal) needs no starter of its own: its caller plays the episode and
passes the actions in (:class:`lg_env.optimal.solve.StarterEpisode`). These are the benchmark's
choice, energy shaping with its planned first push and, where that push is not toward the
farther head, with the farther-first rule too. Both decide the shipped references' numbers, so
this file is in the oracle's code hash (lg_env.optimal.provenance.CODE_FILES).
"""

from __future__ import annotations

import numpy as np

from freepistonstart.agents.energy_shaping import EnergyShapingStarter
from lg_env.optimal.episode import Episode
from lg_env.optimal.solve import StarterEpisode

FARTHER_FIRST = "energy_shaping_farther_first"     # the alternative's label in the results


def energy_shaping_actions(ep: Episode, first_push: str = "planned"
                           ) -> tuple[np.ndarray, bool, float]:
    """The energy-shaping starter's episode: (actions float32, success, end time s)."""
    # Built as agents/catalogue.py builds "energy_shaping" (not through it: the catalogue also
    # lists the learned starters, which have nothing to do with the oracle's provenance).
    u = ep.env.unwrapped
    starter = EnergyShapingStarter(u.base_config, commutation=u.commutation,
                                   control_period_s=u.control_period_s, window_mm=ep.window_mm,
                                   first_push=first_push)
    obs, info = ep.env.reset(seed=ep.seed)
    starter.reset()
    actions = []
    while True:
        a = starter.act(obs, info)
        actions.append(float(a[0]))
        obs, _, terminated, truncated, info = ep.env.step(a)
        if terminated or truncated:
            break
    return np.array(actions, dtype=np.float32), bool(info["is_success"]), info["sim_time_s"]


def energy_shaping_starts(ep: Episode
                          ) -> tuple[StarterEpisode, list[tuple[str, np.ndarray]]]:
    """Energy shaping's episode, and the farther-first sequence as an alternative start where
    the planned first push is not toward the farther head (else none): both first pushes are
    starting points of the search."""
    actions, success, time_s = energy_shaping_actions(ep)
    farther, _, _ = energy_shaping_actions(ep, first_push="farther")
    alternatives = ([(FARTHER_FIRST, farther)] if not np.array_equal(farther, actions) else [])
    return StarterEpisode(actions, success, time_s), alternatives
