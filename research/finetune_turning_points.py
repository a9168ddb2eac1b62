"""PPO fine-tuning of the turning-point student (docs/policies/dagger_turning_points_seed0.zip) on
the task reward: can reinforcement learning take a distilled student past its teacher's start time?

    python -m research.finetune_turning_points --seed 0
    python -m research.finetune_turning_points --seed 1 \
        --student docs/policies/dagger_turning_points_seed1.zip

The student (a 128 x 128 MlpPolicy on the last 4 observations and energy shaping's four stroke
predictions, agents/stroke_features.py) is loaded into an SB3 PPO whose 8 training envs show it
exactly that input (``StudentObservation`` below: the frame stack, then an energy-shaping
observer's features, as agents/ppo.py feeds it). Its action noise is narrowed to ``--log-std``
(-2: sigma = 0.14 of 34 A; the distilled log_std of 0 would undo the student in the first
rollouts), the critic starts untrained, and PPO learns on the training plants of
configs/train/dagger_turning_points.yaml (the wide randomisation, 0.6 s horizon) with the task
reward (-1 per second, +1 success, -1 failure: no shaping, so what it optimises is the start
time and the success, nothing else).

Judged, before and after, on validation seeds 20000-20199 against energy shaping on the same
plants (as freepistonstart/maintainer/validation_seeds.py: starts out of 200 and the mean of
T_energy_shaping / T_student, a failure counting 0).

**The rule, written before any run of this script (2026-12-24):** the fine-tuned seed 0
replaces learned_robust only if on those 200 plants it starts >= 198 and its mean T_ES / T is
above 1.000 (faster than its teacher on average, which no student so far is: 0.991-0.993);
seeds 1 and 2 (from their own DAgger seeds) are reported, never chosen among. Otherwise nothing
is shipped and the result is reported.

**Result at 300k steps** (112-113 s of learning each): 200/200 on every seed, mean T_ES / T
from 0.993 to 0.997 (seed 0), from 0.991 to 0.995 (seed 1): closer to the teacher, not past it, so not
shipped. **Second rule, written after those validation numbers and before any longer run**
(the test scenarios still unseen): the same criterion for seed 0 at ``--steps 1000000``; a
budget chosen on validation plants, never on evaluate.py's.

**Results** (docs/results/learned/finetune_tp*.json; T - T_ES in control periods per plant):
seed 2 at 300k 196/200 (4 over-compressions), from 0.992 to 0.971; seed 0 at 1M (412 s of
learning) 200/200, from 0.993 to 0.995, 1 ms faster than energy shaping on 55 plants, slower on 22 (8 of them
by a whole stroke, 16-19 ms). No run passes the rule: nothing shipped. Reported afterwards on
the test scenarios (docs/results/evaluate_finetune_tp.md): randomised 0.950 / 0.951 / 0.951
(1M: 0.9516) against energy shaping's 0.9518, generalisation 99 / 98 / 86 % (1M: 97 %). Writes docs/results/learned/finetune_tp_seed<N>.json
(config, seed, versions, wall time, both validations) and, with ``--save-policy``,
docs/policies/finetune_tp_seed<N>.zip.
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
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from freepistonstart.agents.frame_stack import FrameStack
from freepistonstart.agents.ppo import PPOStarter
from freepistonstart.agents.stroke_features import StrokeFeatures, feature_count
from freepistonstart.benchmark import run_episode
from lg_env.tools.run_record import run_record

ROOT = Path(__file__).resolve().parents[1]

CONFIG = yaml.safe_load((ROOT / "configs/train/dagger_turning_points.yaml").read_text())
FRAMES = CONFIG["frame_stack"]
FEATURES = CONFIG["dagger"]["student_features"]
VALIDATION_SEEDS = range(20000, 20200)


class StudentObservation(gym.Wrapper):
    """The student's input as an observation: the last FRAMES observations, then the stroke
    predictions of an energy-shaping observer built from the env's nominal plant data."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        u = env.unwrapped
        self.size = env.observation_space.shape[0]
        self.stack = FrameStack(self.size, FRAMES)
        self.features = StrokeFeatures.for_plant(FEATURES, u.base_config, u.commutation,
                                                 u.control_period_s, u.tdc_window_mm)
        n = self.size * FRAMES + feature_count(FEATURES)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def _input(self, obs: np.ndarray, info: dict) -> np.ndarray:
        x = self.stack.push(np.asarray(obs, np.float32))
        return np.concatenate([x, self.features(obs, info)]).astype(np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.stack.reset()
        self.features.reset()
        return self._input(obs, info), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._input(obs, info), reward, terminated, truncated, info


def build(student: Path, seed: int, log_std: float, learning_rate: float, n_envs: int):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from freepistonstart.agents.policy_file import read_state_dict
    torch.set_num_threads(1)
    env_kwargs = CONFIG["env_kwargs"]
    venv = VecMonitor(DummyVecEnv([lambda: StudentObservation(gym.make(CONFIG["env_id"],
                                                                       **env_kwargs))
                                   for _ in range(n_envs)]))
    venv.seed(seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", n_steps=256, batch_size=256,
                n_epochs=10, learning_rate=learning_rate, gamma=0.99,
                policy_kwargs=CONFIG["ppo"]["policy_kwargs"])
    state = {k: torch.as_tensor(v) for k, v in read_state_dict(student).items()}
    state["log_std"] = torch.full_like(state["log_std"], log_std)
    model.policy.load_state_dict(state)     # every key: a layout mismatch raises here
    model.frame_stack, model.student_features = FRAMES, FEATURES   # what policy_file reads
    return model


def validate(policy_path: Path) -> dict:
    """Starts out of 200 and mean T_ES / T_student on validation seeds 20000-20199."""
    env = gym.make("FreePistonStartRandomized-v0")
    u = env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s, observation="full")
    student = PPOStarter(policy_path).for_plant(u.base_config, drive)
    expert = make_starter("energy_shaping", u.base_config, drive)
    mine = [run_episode(env, student, s) for s in VALIDATION_SEEDS]
    theirs = [run_episode(env, expert, s) for s in VALIDATION_SEEDS]
    ok = [e.time_s for e in mine if e.outcome == "success"]
    ratio = [b.time_s / a.time_s if a.outcome == "success" else 0.0
             for a, b in zip(mine, theirs) if b.outcome == "success"]
    # paired by plant, in control periods (an episode ends on a step; the sums of 1 ms steps
    # differ in the last bits, so compare whole periods)
    both = [round((a.time_s - b.time_s) * 1e3) for a, b in zip(mine, theirs)
            if a.outcome == b.outcome == "success"]
    steps, counts = np.unique(both, return_counts=True)
    fails: dict[str, int] = {}
    for e in mine:
        if e.outcome != "success":
            fails[e.outcome] = fails.get(e.outcome, 0) + 1
    return {"starts": len(ok), "episodes": len(mine), "failures": fails,
            "median_start_s": float(np.median(ok)) if ok else None,
            "mean_t_es_over_t": float(np.mean(ratio)),
            "faster_than_es": sum(1 for d in both if d < 0),
            "slower_than_es": sum(1 for d in both if d > 0),
            "t_minus_t_es_ms": {int(k): int(n) for k, n in zip(steps, counts)}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--student", type=Path, default=ROOT / "agents/policies/learned_robust.zip")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--log-std", type=float, default=-2.0)
    ap.add_argument("--learning-rate", type=float, default=1e-4)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--save-policy", action="store_true")
    ap.add_argument("--name", help="result file stem (default: finetune_tp_seed<N>)")
    args = ap.parse_args()
    name = args.name or f"finetune_tp_seed{args.seed}"
    student = args.student.resolve()
    command = (f"python -m research.finetune_turning_points --seed {args.seed} --student "
               f"{student.relative_to(ROOT)} --steps {args.steps} --log-std {args.log_std} "
               f"--learning-rate {args.learning_rate} --n-envs {args.n_envs}"
               + (f" --name {args.name}" if args.name else "")
               + (" --save-policy" if args.save_policy else ""))
    config = {"student": str(student.relative_to(ROOT)), "steps": args.steps,
              "log_std": args.log_std, "learning_rate": args.learning_rate,
              "n_envs": args.n_envs, "env_id": CONFIG["env_id"], "env_kwargs": CONFIG["env_kwargs"],
              "ppo": {"n_steps": 256, "batch_size": 256, "n_epochs": 10, "gamma": 0.99}}
    before = validate(student)
    print(f"before: {before}", flush=True)
    model = build(student, args.seed, args.log_std, args.learning_rate, args.n_envs)
    t0 = time.perf_counter()
    model.learn(args.steps)
    learn_s = time.perf_counter() - t0
    policy = ROOT / "docs/policies" / f"{name}.zip"
    scratch = policy if args.save_policy else ROOT / "out" / f"{name}.zip"
    scratch.parent.mkdir(parents=True, exist_ok=True)
    from freepistonstart.agents.policy_file import save_policy
    save_policy(model, scratch)
    after = validate(scratch)
    print(f"after ({learn_s:.0f} s): {after}", flush=True)
    record = {**run_record(config=config, seed=args.seed, command=command),
              "wall_s": {"learn": round(learn_s, 1)}, "before": before, "after": after,
              "policy": str(scratch.relative_to(ROOT))}
    out = ROOT / "docs/results/learned" / f"{name}.json"
    out.write_text(json.dumps(record, indent=1))
    print(f"-> {out}")


if __name__ == "__main__":
    main()
