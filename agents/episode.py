"""One episode of a starter in an environment: the loop evaluate.py, the tests and the
studies share.

    info = play_episode(env, starter, seed)             # the last step's info
    play_episode(env, starter, seed, on_step=record)   # record(info) after every step
"""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym

from freepistonstart.agents.base import Starter


def play_episode(env: gym.Env, starter: Starter, seed: int | None,
                 on_step: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Reset env with ``seed`` and the starter, act until the episode ends; returns the last
    step's info (``is_success``, ``failure``, ``sim_time_s``, ...)."""
    obs, info = env.reset(seed=seed)
    starter.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(starter.act(obs, info))
        if on_step is not None:
            on_step(info)
        if terminated or truncated:
            return info
