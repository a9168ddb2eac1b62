"""Wall time of a hand-designed starter's episodes in one scenario (the env step included).

    python docs/experiments/starter_cost.py                       # energy shaping at 60 V
    python docs/experiments/starter_cost.py --scenario nominal --agent energy_shaping_encoder
    python docs/experiments/starter_cost.py --profile             # cProfile, by own time

Plays ``--episodes`` episodes of evaluate.py's default seeds after one warm-up episode, best of
``--repeats``; prints ms per episode and per control step. It uses only what earlier versions
had too, so two versions of the code compare side by side on one machine (alternate the runs):

    git worktree add /tmp/old d4e4f2c && PYTHONPATH=/tmp/old python docs/experiments/starter_cost.py
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import gymnasium as gym

import freepistonstart.agents as agents
import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import make_starter
from freepistonstart.agents.episode import play_episode
from lg_env import scenarios

sys.path.insert(0, str(Path(agents.__file__).resolve().parents[1]))   # that checkout's script
from evaluate import drive_settings  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="bus_60v")
    ap.add_argument("--agent", default="energy_shaping")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    env = gym.make(scenarios.get(args.scenario).env_id)
    u = env.unwrapped
    starter = make_starter(args.agent, u.base_config, drive_settings(u))
    seeds = scenarios.episode_seeds(0, args.scenario, args.episodes + 1)
    play_episode(env, starter, seeds[0])                     # warm-up: compiled core, caches
    steps = [0]
    count = lambda info: steps.__setitem__(0, steps[0] + 1)  # noqa: E731
    if args.profile:
        profile = cProfile.Profile()
        profile.enable()
        for s in seeds[1:]:
            play_episode(env, starter, s, count)
        profile.disable()
        pstats.Stats(profile).sort_stats("tottime").print_stats(20)
        return
    best = float("inf")
    for _ in range(args.repeats):
        steps[0] = 0
        t0 = time.perf_counter()
        for s in seeds[1:]:
            play_episode(env, starter, s, count)
        best = min(best, time.perf_counter() - t0)
    print(f"{args.agent} on {args.scenario} ({Path(agents.__file__).parents[1]}): "
          f"{best / args.episodes * 1e3:.1f} ms per episode, {best / steps[0] * 1e6:.0f} us per "
          f"step ({steps[0] // args.episodes} steps an episode; best of {args.repeats})")


if __name__ == "__main__":
    main()
