"""Where one single-env step's time goes: the gym.make env, the unwrapped env, the compiled call
alone and the info dict, beside Pendulum-v1 (timeit, best of --repeats x --steps steps).

    python -m freepistonstart.maintainer.step_shares
    python -m freepistonstart.maintainer.step_shares --steps 2000 --repeats 3

Prints, per part, us per step and its share of the gym.make step. Shares, not seconds, are
what docs/guide/performance.md quotes (they hold on a loaded machine too).
"""

from __future__ import annotations

import sys
import timeit

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.maintainer.command_line import parser, run
from lg_env.envs import freepiston_start as F

PARTS = ("full", "unwrapped", "core", "info", "pendulum")


def step_times_us(steps: int = 20000, repeats: int = 5) -> dict[str, float]:
    """Best us per call of each part (PARTS)."""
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
        times[f.__name__] = min(timeit.repeat(f, number=steps, repeat=repeats)) / steps * 1e6
    return times


def main(argv: list[str] | None = None) -> int:
    ap = parser("step_shares", __doc__)
    ap.add_argument("--steps", type=int, default=20000, help="calls per repeat (>= 1)")
    ap.add_argument("--repeats", type=int, default=5, help="repeats, the best kept (>= 1)")

    def body() -> None:
        args = ap.parse_args(argv)
        for name in ("steps", "repeats"):
            if getattr(args, name) < 1:
                ap.error(f"--{name} must be >= 1, got {getattr(args, name)}")
        times = step_times_us(args.steps, args.repeats)
        for name, t in times.items():
            print(f"{name:10s} {t:6.2f} us  ({t / times['full']:.0%} of the gym.make step)")
    return run("step_shares", body)


if __name__ == "__main__":
    sys.exit(main())
