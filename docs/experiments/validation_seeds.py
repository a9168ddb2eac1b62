"""The learned starters against energy shaping on validation seeds 20000-20199 (outside every
training, validation and evaluate.py seed set): the numbers the README quotes for choosing the
rig teacher and for learned_robust against its teacher.

    python docs/experiments/validation_seeds.py agents/policies/learned_robust.zip
    python docs/experiments/validation_seeds.py agents/policies/learned_rig.zip --rig

Prints, for the policy and for energy shaping (behind the rig observer with --rig), the starts
out of 200, the median time to start and the failures; without --rig also the mean of
T_energy_shaping / T_policy over the episodes energy shaping started.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import lg_env  # noqa: E402,F401  (registers the environments)
from agents.catalogue import DriveSettings, make_starter  # noqa: E402
from agents.ppo import PPOStarter  # noqa: E402
from evaluate import run_episode  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path)
    ap.add_argument("--rig", action="store_true", help="the rig env and the rig observation")
    ap.add_argument("--episodes", type=int, default=200)
    args = ap.parse_args()
    env = gym.make("FreePistonStartRig-v0" if args.rig else "FreePistonStartRandomized-v0")
    u = env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s,
                          observation="rig" if args.rig else "full",
                          delay_periods=1 if args.rig else 0)
    # (for_plant gives a policy on energy shaping's stroke predictions its observer)
    agents = {"policy": PPOStarter(args.policy, observation_size=3 if args.rig else 6
                                   ).for_plant(u.base_config, drive),
              "energy_shaping": make_starter("energy_shaping", u.base_config, drive)}
    seeds = range(20000, 20000 + args.episodes)
    runs = {}
    for name, agent in agents.items():
        runs[name] = eps = [run_episode(env, agent, s) for s in seeds]
        ok = [e.time_s for e in eps if e.outcome == "success"]
        fails: dict[str, int] = {}
        for e in eps:
            if e.outcome != "success":
                fails[e.outcome] = fails.get(e.outcome, 0) + 1
        median = f"{np.median(ok) * 1e3:.1f} ms" if ok else "-"
        print(f"{name:15s} {len(ok)}/{len(eps)}  median {median}  {fails}")
    if not args.rig:
        ratio = [b.time_s / a.time_s if a.outcome == "success" else 0.0
                 for a, b in zip(runs["policy"], runs["energy_shaping"]) if b.outcome == "success"]
        print(f"mean T_energy_shaping / T_policy: {np.mean(ratio):.3f}")


if __name__ == "__main__":
    main()
