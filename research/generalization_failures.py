"""Where on the generalisation plants a starter fails: below, inside or above a training range.

    python -m research.generalization_failures docs/results/evaluate_gas.json \
        --train-config configs/train/dagger_robust_gas.yaml \
        --agents model:dagger_robust_seed0 model:dagger_robust_gas_seed0

For each agent's generalisation episodes in an evaluate.py JSON, each episode's plant is drawn
again (``env.reset(seed)`` of the scenario's env, the same draw evaluate.py ran), and for every
parameter the training config randomises, the failures are counted among the plants below,
inside and above its training range. A parameter the config does not randomise is not listed
(its training "range" is the nominal point). Prints a table per agent; reads, writes nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import yaml

import lg_env  # noqa: F401  (registers the environments)
from lg_env import scenarios


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, help="an evaluate.py --json file")
    ap.add_argument("--train-config", type=Path, required=True)
    ap.add_argument("--agents", nargs="+", required=True)
    ap.add_argument("--scenario", default="generalization")
    args = ap.parse_args()
    for path in (args.results, args.train_config):
        if not path.is_file():
            raise SystemExit(f"{path}: no such file")
    rows = {(r["agent"], r["scenario"]): r for r in json.loads(args.results.read_text())["results"]}
    train = yaml.safe_load(args.train_config.read_text())["env_kwargs"]["randomize"]
    env = gym.make(scenarios.get(args.scenario).env_id)
    plants: dict[int, dict[str, float]] = {}
    for agent in args.agents:
        if (agent, args.scenario) not in rows:
            raise SystemExit(f"{args.results}: no row for agent {agent!r} on {args.scenario!r}")
        episodes = rows[(agent, args.scenario)]["per_episode"]
        for ep in episodes:
            if ep["seed"] not in plants:
                env.reset(seed=ep["seed"])
                plants[ep["seed"]] = {k: env.unwrapped.config.values[k] for k in train}
        failed = {ep["seed"] for ep in episodes if ep["outcome"] != "success"}
        print(f"{agent}: {len(failed)}/{len(episodes)} failed on {args.scenario}")
        print(f"  {'parameter':28s} {'training range':>18s}   below   inside    above")
        for k, (lo, hi) in train.items():
            cells = []
            for part in (lambda v: v < lo, lambda v: lo <= v <= hi, lambda v: v > hi):
                seeds = [ep["seed"] for ep in episodes if part(plants[ep["seed"]][k])]
                cells.append(f"{sum(s in failed for s in seeds):>3d}/{len(seeds):<3d}")
            print(f"  {k:28s} {f'[{lo:g}, {hi:g}]':>18s}   " + "  ".join(cells))
    env.close()


if __name__ == "__main__":
    main()
