"""Learned starters tried for issue 13 beside PPO and DAgger: memory (RecurrentPPO) and an
off-policy algorithm (SAC), on the same wide randomisation as configs/train/ppo_wide_randomized.yaml.

    python docs/experiments/learned_alternatives.py --algo recurrent_ppo --seed 0 --steps 500000
    python docs/experiments/learned_alternatives.py --algo sac --seed 0 --steps 100000

Trains on the shaped task (energy-progress shaping, 0.6 s horizon), then validates the
deterministic policy on the randomised scenario's held-out reset seeds 10000-10099 (as train.py
does) and writes docs/results/learned/<algo>_seed<N>.json: config, seed, versions, wall time and
validation. Not shipped starters (they are not MlpPolicy files that agents/ppo.py reads); the
README reports them, failures included. Needs sb3-contrib for RecurrentPPO (the `learned` extra).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml

import lg_env  # noqa: F401  (registers the environments)
from lg_env.envs.sb3_vec import make_sb3_vec_env
from lg_env.run_record import run_record

ROOT = Path(__file__).resolve().parents[2]
WIDE = yaml.safe_load((ROOT / "configs/train/ppo_wide_randomized.yaml").read_text())["env_kwargs"]


def build(algo: str, seed: int):
    torch.set_num_threads(1)
    if algo == "recurrent_ppo":
        from sb3_contrib import RecurrentPPO
        venv = make_sb3_vec_env("FreePistonStart-v0", n_envs=8, seed=seed, **WIDE)
        return RecurrentPPO("MlpLstmPolicy", venv, seed=seed, device="cpu", n_steps=256,
                            batch_size=256, n_epochs=10, learning_rate=3e-4, gamma=0.99,
                            policy_kwargs={"net_arch": [64, 64], "lstm_hidden_size": 64})
    if algo == "sac":
        from stable_baselines3 import SAC
        venv = make_sb3_vec_env("FreePistonStart-v0", n_envs=1, seed=seed, **WIDE)
        return SAC("MlpPolicy", venv, seed=seed, device="cpu", learning_starts=5000,
                   gamma=0.99, policy_kwargs={"net_arch": [64, 64]})
    raise SystemExit(f"--algo must be recurrent_ppo or sac, got {algo!r}")


def validate(model, algo: str, episodes: int = 100, seed_start: int = 10_000) -> dict:
    env = gym.make("FreePistonStartRandomized-v0")
    times, failures = [], {}
    for seed in range(seed_start, seed_start + episodes):
        obs, info = env.reset(seed=seed)
        state, start = None, np.ones((1,), dtype=bool)
        while True:
            if algo == "recurrent_ppo":
                action, state = model.predict(obs[None], state=state, episode_start=start,
                                              deterministic=True)
                start = np.zeros((1,), dtype=bool)
            else:
                action, _ = model.predict(obs[None], deterministic=True)
            obs, _, terminated, truncated, info = env.step(np.asarray(action).reshape(1))
            if terminated or truncated:
                break
        if info["is_success"]:
            times.append(info["sim_time_s"])
        else:
            reason = info["failure"] or "timeout"
            failures[reason] = failures.get(reason, 0) + 1
    return {"success_rate": len(times) / episodes, "episodes": episodes,
            "median_start_s": float(np.median(times)) if times else None, "failures": failures}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", required=True, choices=("recurrent_ppo", "sac"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=500_000)
    ap.add_argument("--out", type=Path, default=ROOT / "docs/results/learned")
    args = ap.parse_args()
    t0 = time.perf_counter()
    model = build(args.algo, args.seed)
    model.learn(args.steps)
    learn_s = time.perf_counter() - t0
    val = validate(model, args.algo)
    record = {**run_record(config={"algo": args.algo, "steps": args.steps, "env_kwargs": WIDE},
                           seed=args.seed,
                           command=f"python docs/experiments/learned_alternatives.py --algo "
                                   f"{args.algo} --seed {args.seed} --steps {args.steps}"),
              "wall_s": {"learn": round(learn_s, 1)}, "validation": val}
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"{args.algo}_seed{args.seed}.json"
    path.write_text(json.dumps(record, indent=1))
    print(f"{args.algo} seed {args.seed}: {val['success_rate']:.0%} of {val['episodes']} "
          f"validation starts, median {val['median_start_s']}, learn {learn_s:.0f} s -> {path}")


if __name__ == "__main__":
    main()
