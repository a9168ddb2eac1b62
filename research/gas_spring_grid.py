"""The tuning grid of energy shaping's gas-spring identification: 9 nominal plants with the
clearance and the polytropic index changed (5.5 / 6.8 / 8.5 mm x 1.30 / 1.38 / 1.40), tuning
seeds 900000+ (apart from every evaluate.py seed), with and without the identification.

    python -m research.gas_spring_grid --episodes 10

Prints per plant the starts and median time of both, and the identified values after one
episode; docs/research/energy_shaping.md quotes the totals (81/90 without, 90/90 with).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from freepistonstart.benchmark import run_episode
from lg_env.config import load_plant_config

NAMES = ("energy_shaping", "energy_shaping_no_gas_identification")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args()
    nominal = load_plant_config()
    totals = dict.fromkeys(NAMES, 0)
    for clearance in (5.5, 6.8, 8.5):
        for index in (1.30, 1.38, 1.40):
            env = gym.make("FreePistonStart-v0",
                           plant={"clearance_length": clearance, "polytropic_index": index})
            line = f"clearance {clearance} mm, index {index}:"
            for name in NAMES:
                agent = make_starter(name, nominal, DriveSettings())
                eps = [run_episode(env, agent, 900000 + k) for k in range(args.episodes)]
                ok = [e.time_s for e in eps if e.outcome == "success"]
                totals[name] += len(ok)
                median = f"{np.median(ok) * 1e3:.0f} ms" if ok else "-"
                line += f"  {name} {len(ok)}/{args.episodes} {median}"
            probe = make_starter("energy_shaping", nominal, DriveSettings())
            run_episode(env, probe, 900000)
            line += (f"  identified {probe.model.clearance * 1e3:.2f} mm, "
                     f"{probe.model.k:.3f}")
            print(line, flush=True)
    print({name: f"{n}/{9 * args.episodes}" for name, n in totals.items()})


if __name__ == "__main__":
    main()
