"""Which student on the rig's sensors: starts on validation plants outside every other seed set.

    python -m research.rig_student_validation POLICY.zip [POLICY.zip ...]

For each policy file, starts out of 200 on two validation sets, reset seeds 20000-20199 (outside
training's validation seeds 10000-10199 and evaluate.py's test episodes): the `rig` scenario's
env (the trained ranges) and the plants of configs/train/dagger_rig_wide_gas.yaml's wider ranges
(gas springs included), both through the rig's sensors. Reads, writes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import yaml

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import make_model_starter
from freepistonstart.agents.episode import play_episode
from lg_env.scenarios import RIG_SENSING

ROOT = Path(__file__).resolve().parents[1]
SEEDS = range(20000, 20200)


def starts(env, path: Path) -> int:
    starter = make_model_starter(path)
    return sum(bool(play_episode(env, starter, s)["is_success"]) for s in SEEDS)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+", type=Path)
    args = ap.parse_args(argv)
    wide = yaml.safe_load((ROOT / "configs/train/dagger_rig_wide_gas.yaml").read_text())
    envs = {"rig": gym.make("FreePistonStartRig-v0"),
            "wide_gas": gym.make("FreePistonStartRig-v0", **RIG_SENSING,
                                 randomize=wide["env_kwargs"]["randomize"])}
    for path in args.policies:
        counts = {name: starts(env, path) for name, env in envs.items()}
        print(f"{path}: " + ", ".join(f"{k} {v}/200" for k, v in counts.items()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
