"""Where one single-env step's time goes: the gym.make env, the unwrapped env, the compiled call
alone and the info dict, beside Pendulum-v1 (timeit, best of 5 x 20,000 steps).

    python docs/experiments/step_shares.py

Shares, not seconds, are what docs/guide/performance.md quotes (they hold on a loaded machine too).
"""

from __future__ import annotations

import timeit

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from lg_env.envs import freepiston_start as F


def main(n: int = 20000) -> None:
    env = gym.make("FreePistonStart-v0")
    env.reset(seed=0)
    u = env.unwrapped
    a = np.array([0.3], np.float32)
    pend = gym.make("Pendulum-v1")
    pend.reset(seed=0)

    def full():
        if any(env.step(a)[2:4]):
            env.reset()

    def unwrapped():
        if any(u.step(a)[2:4]):
            u.reset()

    def core():
        if F._env_step(u.S, u.P, u.T, 0.3, u.n_substeps, u._raw, u._info_m):
            u.reset()

    def info():
        u._info(0)

    def pendulum():
        if any(pend.step(a)[2:4]):
            pend.reset()

    times = {}
    for f in (full, unwrapped, core, info, pendulum):
        f()
        times[f.__name__] = min(timeit.repeat(f, number=n, repeat=5)) / n * 1e6
    for name, t in times.items():
        print(f"{name:10s} {t:6.2f} us  ({t / times['full']:.0%} of the gym.make step)")


if __name__ == "__main__":
    main()
