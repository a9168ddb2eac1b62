"""Imitation of the optimal reference: behaviour cloning from the oracle's solutions, then PPO
fine-tuning.

    python -m research.oracle_imitation --solve --jobs 2     # the oracle on the training plants (once)
    python -m research.oracle_imitation --seed 0 --json docs/results/learned/oracle_bc_seed0.json

The DAgger students (agents/imitation.py) imitate energy shaping. Here the teacher is the oracle
(lg_env.optimal): the fastest start found for one episode's known plant and start state, an
open-loop action sequence. It cannot label the states a student visits (each label would be a
new 3-5 s solve from that state), so DAgger from it is out of reach; behaviour cloning on its
own trajectories is what is left, then reinforcement learning to repair what cloning misses.

Fixed before any run (nothing here is chosen on the results):

1. Training plants: ``configs/train/dagger_robust.yaml``'s env (the wide randomisation:
   randomised scenario's ranges plus the winding and current loop, 0.6 s horizon), reset seeds
   3,000,000 + k for k < 144 (apart from every training, validation and test seed in use). Each
   solved by ``freepistonstart.oracle.solve_episode`` with its defaults; written once to
   docs/results/learned/oracle_bc_solutions.json (every solution, its fingerprint and the
   versions) and read by every seed.
2. Behaviour cloning: every successful solution replayed through env.step; at each step the
   student's input (the last 4 observations, as learned_robust's) and the oracle's action.
   The student is learned_robust's layout (SB3 MlpPolicy, 128 x 128), its mean action fitted by
   MSE (Adam, lr 1e-3, batch 256, 200 epochs: one dataset, not DAgger's 20 rounds of 30).
3. Fine-tuning: PPO from the cloned weights exactly as ``learned_alternatives.py --algo
   finetune_dagger`` fine-tunes learned_robust (the wide randomisation's shaped task, 8 envs,
   200k steps, lr 1e-4, log sigma -2).
4. Validation, before and after fine-tuning: the deterministic student on the randomised env's
   reset seeds 10000-10099 and the generalisation env's 10000-10099 (reported, never selected
   on), as the fine-tuning rows of docs/research/learned.md. ``--save-policy`` writes both
   students to docs/policies/ for evaluate.py --model.

Seeds 0, 1, 2: the student's initial weights, the minibatch order and PPO's seed; the solved
plants are shared (the teacher's data, not the learner's randomness).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml

import lg_env  # noqa: F401  (registers the environments)
from lg_env.tools.run_record import run_record

from research.learned_alternatives import STUDENT_FRAMES, WIDE, student_ppo, validate_student

ROOT = Path(__file__).resolve().parents[1]

CONFIG = yaml.safe_load((ROOT / "configs/train/dagger_robust.yaml").read_text())
SOLUTIONS = ROOT / "docs/results/learned/oracle_bc_solutions.json"
FIRST_SEED, N_PLANTS = 3_000_000, 144
EPOCHS, BATCH, LR = 200, 256, 1e-3
FINETUNE = dict(steps=200_000, learning_rate=1e-4, log_std=-2.0)


def _solve(seed: int) -> dict:
    from freepistonstart.oracle import solve_episode
    r = solve_episode(CONFIG["env_id"], seed, CONFIG["env_kwargs"])
    return {k: r[k] for k in ("seed", "t_opt_s", "replay_success", "actions", "strokes",
                              "fingerprint", "wall_s")}


def solve(jobs: int, plants: int, path: Path) -> None:
    seeds = list(range(FIRST_SEED, FIRST_SEED + plants))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(jobs) as pool:
        solved = []
        for k, r in enumerate(pool.map(_solve, seeds)):
            solved.append(r)
            print(f"[{k + 1}/{len(seeds)}] seed {r['seed']}: t_opt {r['t_opt_s']} "
                  f"({r['wall_s']:.1f} s)", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        "what": "oracle solutions of oracle_imitation.py's training plants",
        "env_id": CONFIG["env_id"], "env_kwargs": CONFIG["env_kwargs"], "solutions": solved,
        "wall_s": round(time.perf_counter() - t0, 1),
        **run_record(command=["python", "-m", "research.oracle_imitation",
                              *sys.argv[1:]], seed=FIRST_SEED)}, separators=(",", ":")))


def dataset(path: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """(stacked observations, oracle actions, episodes used) from the replayed solutions."""
    from freepistonstart.agents.frame_stack import FrameStack
    data = json.loads(path.read_text())
    env = gym.make(data["env_id"], **data["env_kwargs"])
    size = env.observation_space.shape[0]
    xs, ys, used = [], [], 0
    for sol in data["solutions"]:
        if not sol["replay_success"]:
            continue
        used += 1
        stack = FrameStack(size, STUDENT_FRAMES)
        obs, _ = env.reset(seed=sol["seed"])
        for a in sol["actions"]:
            xs.append(stack.push(np.asarray(obs, np.float32)).copy())
            ys.append(a)
            obs, _, terminated, truncated, info = env.step(np.array([a], np.float32))
            if terminated or truncated:
                break
        assert info["is_success"], f"seed {sol['seed']}: the replay no longer starts"
    return np.array(xs, np.float32), np.array(ys, np.float32), used


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solve", action="store_true", help="solve the training plants and stop")
    ap.add_argument("--jobs", type=int, default=1, help="--solve: processes")
    ap.add_argument("--plants", type=int, default=N_PLANTS,
                    help=f"--solve: training plants (default {N_PLANTS}; fewer for a smoke test)")
    ap.add_argument("--solutions", type=Path, default=SOLUTIONS,
                    help="the solutions file (default: the shipped one)")
    ap.add_argument("--finetune-steps", type=int, default=FINETUNE["steps"],
                    help="PPO steps (default: the fixed protocol's; fewer for a smoke test)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--save-policy", action="store_true",
                    help="write docs/policies/oracle_bc[_finetuned]_seed<N>.zip")
    args = ap.parse_args()
    if args.solve:
        solve(args.jobs, args.plants, args.solutions)
        return
    if not args.solutions.exists():
        raise SystemExit(f"{args.solutions} not found: run this script with --solve first")
    from stable_baselines3.common.policies import ActorCriticPolicy

    from freepistonstart.agents.imitation import DaggerSettings, fit
    from freepistonstart.agents.policy_file import save_policy

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    t0 = time.perf_counter()
    x, y, used = dataset(args.solutions)
    model = student_ppo(args.seed, FINETUNE["learning_rate"])
    policy: ActorCriticPolicy = model.policy
    settings = DaggerSettings(epochs=EPOCHS, batch_size=BATCH, learning_rate=LR)
    optimizer = torch.optim.Adam(policy.parameters(), lr=LR)
    loss = fit(policy, x, y, settings, np.random.default_rng(args.seed), optimizer)
    clone_s = time.perf_counter() - t0

    def check() -> dict:
        return {"validation": validate_student(policy, "FreePistonStartRandomized-v0"),
                "generalization": validate_student(policy, "FreePistonStartGeneralization-v0")}

    def save(name: str) -> str:
        model.frame_stack, model.vecnormalize = STUDENT_FRAMES, False   # as agents/ppo.py reads
        path = ROOT / "docs/policies" / f"{name}_seed{args.seed}.zip"
        save_policy(model, path)
        return str(path.relative_to(ROOT))

    cloned = check()
    record = {"cloning": {"episodes": used, "pairs": len(x), "final_loss": loss,
                          "wall_s": round(clone_s, 1), **cloned}}
    if args.save_policy:
        record["cloning"]["policy"] = save("oracle_bc")
    with torch.no_grad():
        policy.log_std.fill_(FINETUNE["log_std"])
    t1 = time.perf_counter()
    model.learn(args.finetune_steps)
    record["finetuning"] = {**FINETUNE, "steps": args.finetune_steps,
                            "learn_s": round(time.perf_counter() - t1, 1), **check()}
    if args.save_policy:
        record["finetuning"]["policy"] = save("oracle_bc_finetuned")
    for stage in ("cloning", "finetuning"):
        r = record[stage]
        print(f"{stage}: randomised {r['validation']['success_rate']:.0%} (median "
              f"{r['validation']['median_start_s']}, failures {r['validation']['failures']}), "
              f"generalisation {r['generalization']['success_rate']:.0%}", flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({
            "what": __doc__.splitlines()[0], **record,
            "settings": {"frames": STUDENT_FRAMES, "epochs": EPOCHS, "batch": BATCH, "lr": LR,
                         "plants": [FIRST_SEED, FIRST_SEED + N_PLANTS]},
            **run_record(seed=args.seed, command=["python", "-m", "research.oracle_imitation",
                                                  *sys.argv[1:]],
                         config={"env_kwargs": WIDE, "finetune": FINETUNE})}, indent=1))


if __name__ == "__main__":
    main()
