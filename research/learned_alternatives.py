"""Learned starters tried beside PPO and DAgger: memory (RecurrentPPO), an
off-policy algorithm (SAC), and RL fine-tuning of the DAgger student (PPO from the shipped
learned_robust weights), on the same wide randomisation as configs/train/ppo_wide_randomized.yaml.

    python -m research.learned_alternatives --algo recurrent_ppo --seed 0 --steps 500000
    python -m research.learned_alternatives --algo sac --seed 0 --steps 100000
    python -m research.learned_alternatives --algo finetune_dagger --seed 0 --steps 100000

Fine-tuning: PPO's MlpPolicy with the student's layout (128 x 128, the last 4 observations)
starts from docs/policies/dagger_robust_seed0.zip (the DAgger student on the observation alone;
actor and the untrained critic), its action
noise narrowed to ``--log-std`` (e.g. -2: sigma = 0.14 of 34 A; the student's own log_std of 0
would sample +-34 A noise and undo it in the first rollouts), then learns at ``--learning-rate``.
It is validated like the others and, on the same seeds, before fine-tuning (the shipped student)
and on the generalisation scenario, so the change is paired.

Trains on the shaped task (energy-progress shaping, 0.6 s horizon), then validates the
deterministic policy on the randomised scenario's held-out reset seeds 10000-10099 (as train.py
does) and writes docs/results/learned/<algo>_seed<N>.json: config, seed, versions, wall time and
validation. Not shipped starters (they are not MlpPolicy files that agents/ppo.py reads);
docs/research/learned.md reports them, failures included. Needs sb3-contrib for RecurrentPPO (the `learned` extra).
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
from lg_env.tools.run_record import run_record

ROOT = Path(__file__).resolve().parents[1]
WIDE = yaml.safe_load((ROOT / "configs/train/ppo_wide_randomized.yaml").read_text())["env_kwargs"]


# the DAgger student on the observation alone (the one these fine-tunings start from); the
# shipped learned_robust takes energy shaping's stroke predictions too, which this PPO cannot feed
STUDENT = ROOT / "docs/policies/dagger_robust_seed0.zip"
STUDENT_FRAMES = 4


def student_ppo(seed: int, learning_rate: float, env_kwargs: dict | None = None):
    """PPO over the student's layout (128 x 128 MlpPolicy, the last STUDENT_FRAMES observations)
    on 8 envs of the wide randomisation, as every fine-tuning here runs; weights as initialised."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecFrameStack
    venv = VecFrameStack(make_sb3_vec_env("FreePistonStart-v0", n_envs=8, seed=seed,
                                          **(env_kwargs or WIDE)), n_stack=STUDENT_FRAMES)
    return PPO("MlpPolicy", venv, seed=seed, device="cpu", n_steps=256, batch_size=256,
               n_epochs=10, learning_rate=learning_rate, gamma=0.99,
               policy_kwargs={"net_arch": [128, 128]})


def build(algo: str, seed: int, log_std: float = -2.0, learning_rate: float = 1e-4,
          env_kwargs: dict | None = None):
    torch.set_num_threads(1)
    if algo == "finetune_dagger":
        from freepistonstart.agents.policy_file import read_state_dict
        model = student_ppo(seed, learning_rate, env_kwargs)
        state = {k: torch.as_tensor(v) for k, v in read_state_dict(STUDENT).items()}
        state["log_std"] = torch.full_like(state["log_std"], log_std)
        model.policy.load_state_dict(state)     # every key: a layout mismatch raises here
        return model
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


def validate_student(policy, env_id: str, episodes: int = 100, seed_start: int = 10_000) -> dict:
    """The deterministic (fine-tuned) student with its frame stack, as agents/imitation.py
    validates it."""
    from freepistonstart.agents.episode import play_episode
    from freepistonstart.agents.imitation import StudentStarter
    env = gym.make(env_id)
    student = StudentStarter(policy, env.observation_space.shape[0], STUDENT_FRAMES)
    times, failures = [], {}
    for seed in range(seed_start, seed_start + episodes):
        info = play_episode(env, student, seed)
        if info["is_success"]:
            times.append(info["sim_time_s"])
        else:
            reason = info["failure"] or "timeout"
            failures[reason] = failures.get(reason, 0) + 1
    return {"env_id": env_id, "success_rate": len(times) / episodes, "episodes": episodes,
            "median_start_s": float(np.median(times)) if times else None, "failures": failures}


def validate(model, algo: str, episodes: int = 100, seed_start: int = 10_000) -> dict:
    if algo == "finetune_dagger":
        return validate_student(model.policy, "FreePistonStartRandomized-v0", episodes,
                                seed_start)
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
    ap.add_argument("--algo", required=True, choices=("recurrent_ppo", "sac", "finetune_dagger"))
    ap.add_argument("--log-std", type=float, default=-2.0, help="finetune_dagger: action noise")
    ap.add_argument("--learning-rate", type=float, default=1e-4, help="finetune_dagger")
    ap.add_argument("--shaping", type=float, help="finetune_dagger: the shaping weight "
                    "(default: the wide config's 1.0; 0 trains on the task reward itself)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=500_000)
    ap.add_argument("--out", type=Path, default=ROOT / "docs/results/learned")
    ap.add_argument("--name", help="result file stem (default: <algo>_seed<N>)")
    ap.add_argument("--save-policy", action="store_true",
                    help="finetune_dagger: also write docs/policies/<name>.zip (no pickles; "
                    "evaluate.py --model reads it)")
    args = ap.parse_args()
    env_kwargs = WIDE if args.shaping is None else {**WIDE, "shaping": args.shaping}
    config = {"algo": args.algo, "steps": args.steps, "env_kwargs": env_kwargs}
    command = (f"python -m research.learned_alternatives --algo {args.algo} --seed "
               f"{args.seed} --steps {args.steps}")
    extra = {}
    if args.algo == "finetune_dagger":
        config.update(student=str(STUDENT.relative_to(ROOT)), log_std=args.log_std,
                      learning_rate=args.learning_rate)
        command += f" --log-std {args.log_std} --learning-rate {args.learning_rate}"
        if args.shaping is not None:
            command += f" --shaping {args.shaping}"
    if args.name:
        command += f" --name {args.name}"
    if args.save_policy:
        command += " --save-policy"
    model = build(args.algo, args.seed, args.log_std, args.learning_rate, env_kwargs)
    if args.algo == "finetune_dagger":    # the same seeds before fine-tuning: a paired baseline
        extra["before"] = {"validation": validate(model, args.algo), "generalization":
                           validate_student(model.policy, "FreePistonStartGeneralization-v0")}
    t0 = time.perf_counter()
    model.learn(args.steps)
    learn_s = time.perf_counter() - t0
    val = validate(model, args.algo)
    if args.algo == "finetune_dagger":
        extra["generalization"] = validate_student(model.policy,
                                                   "FreePistonStartGeneralization-v0")
    record = {**run_record(config=config, seed=args.seed, command=command),
              "wall_s": {"learn": round(learn_s, 1)}, "validation": val, **extra}
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"{args.name or f'{args.algo}_seed{args.seed}'}.json"
    if args.save_policy and args.algo == "finetune_dagger":
        from freepistonstart.agents.policy_file import save_policy
        model.frame_stack, model.vecnormalize = STUDENT_FRAMES, False   # what agents/ppo.py reads
        policy = ROOT / "docs/policies" / f"{path.stem}.zip"
        save_policy(model, policy)
        record["policy"] = str(policy.relative_to(ROOT))
    path.write_text(json.dumps(record, indent=1))
    print(f"{args.algo} seed {args.seed}: {val['success_rate']:.0%} of {val['episodes']} "
          f"validation starts, median {val['median_start_s']}, learn {learn_s:.0f} s -> {path}")
    if "before" in extra:
        print(f"  before fine-tuning: {extra['before']['validation']['success_rate']:.0%}; "
              f"generalization {extra['before']['generalization']['success_rate']:.0%} -> "
              f"{extra['generalization']['success_rate']:.0%}")


if __name__ == "__main__":
    main()
