"""One training run into a folder: train (PPO or DAgger), validate, save the policies, write
the record. ``python train.py`` runs one; a sweep (lg_env.sweep) and a hyperparameter search
(lg_env.tune) run ``sweep_run`` in their Ray workers, so every run of each is the same code.

A run folder holds:

    final_model.zip, best_model.zip   the last policy and the best one on the validation seeds,
                                      with no pickled code in them (agents/policy_file.py)
    <stem>_vecnormalize.json          their observation-normalisation statistics (only if
                                      ``normalize`` is set; JSON, not a pickle)
    checkpoints/                      periodic checkpoints (stable-baselines3's own format, with
                                      pickles: for resuming this run, not for sharing)
    tb/                               TensorBoard logs (eval/success_rate, eval/median_start_s, ...)
    config.yaml                       the fully resolved config
    record.json                       config, seed, package versions, evaluations, wall time
"""

from __future__ import annotations

import json
import os
import platform
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
import yaml
from stable_baselines3.common.callbacks import CheckpointCallback

import lg_env  # noqa: F401  (registers FreePistonStart-v0 and its variants)
from freepistonstart.agents.policy_file import save_policy as save_safe_policy
from freepistonstart.agents.training import (ConfigError, SuccessEval, make_eval_env, make_model,
                             make_training_env)
from lg_env.run_record import git_commit, package_versions

SETUP_ERRORS = (ConfigError, ValueError, TypeError, AssertionError, gym.error.Error)


def default_run_name(seed: int) -> str:
    return f"ppo_seed{seed}_" + datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")


def train_run(cfg: dict[str, Any], run_dir: Path, name: str, t_launch: float,
              cpu_launch: float = 0.0) -> dict[str, Any]:
    """One training run of a validated config into run_dir; returns its record (also written
    to run_dir/record.json). ``t_launch`` / ``cpu_launch``: the wall clock and process CPU time
    the run's totals count from. Setup errors (env arguments, PPO arguments) raise before
    anything is written, as ConfigError."""
    if (run_dir / "record.json").exists():
        raise ConfigError(f"{run_dir} already holds a finished run; pick another --run-name")
    torch.set_num_threads(cfg["torch_threads"])
    if cfg["algo"] == "dagger":
        return dagger_run(cfg, run_dir, name, t_launch, cpu_launch)
    ev = cfg["eval"]
    val_seeds = list(range(ev["seed_start"], ev["seed_start"] + ev["n_episodes"]))
    try:     # an error here is the config's (env or PPO arguments)
        eval_venv = make_eval_env(ev["env_id"], ev["env_kwargs"], min(ev["n_episodes"], 100))
        env = make_training_env(cfg)
        model = make_model(cfg, env, run_dir / "tb")
    except SETUP_ERRORS as err:
        raise ConfigError(str(err)) from err
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    load_at_start = list(os.getloadavg())

    def save_policy(stem: str) -> None:
        """<stem>.zip, and <stem>_vecnormalize.json next to it (agents/ppo.py's convention)."""
        save_safe_policy(model, run_dir / f"{stem}.zip")

    # 2. Train, validating every eval.every_steps steps and checkpointing.
    evaluator = SuccessEval(eval_venv, val_seeds, ev["every_steps"], ev["deterministic"],
                            lambda: save_policy("best_model"), cfg["frame_stack"], t_launch)
    checkpoints = CheckpointCallback(max(cfg["checkpoint_every_steps"] // cfg["n_envs"], 1),
                                     str(run_dir / "checkpoints"), name_prefix="ppo",
                                     save_vecnormalize=bool(cfg["normalize"]))
    t_learn, cpu_learn = time.perf_counter(), time.process_time()
    model.learn(cfg["total_steps"], callback=[evaluator, checkpoints],
                progress_bar=cfg["progress_bar"], tb_log_name="ppo")
    learn_wall, learn_cpu = time.perf_counter() - t_learn, time.process_time() - cpu_learn
    save_policy("final_model")

    # 3. Validation of the final policy (unless the last periodic one was at this very step).
    if not evaluator.history or evaluator.history[-1]["step"] != model.num_timesteps:
        evaluator.run()
    final = evaluator.last
    total_wall = time.perf_counter() - t_launch
    best = {k: v for k, v in evaluator.best.items() if k != "key"}
    record = {
        "run_name": name, "algo": "PPO", "seed": cfg["seed"], "config": cfg,
        **code_provenance(),
        "timesteps": int(model.num_timesteps),
        "wall_s": {"learn": round(learn_wall, 1), "total_process": round(total_wall, 1)},
        "cpu_s": {"learn": round(learn_cpu, 1),
                  "total_process": round(time.process_time() - cpu_launch, 1)},
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "load_avg_start": load_at_start, "load_avg_end": list(os.getloadavg())},
        "validation": {"seeds": final["seeds"], "deterministic": ev["deterministic"],
                       "env_id": ev["env_id"], "env_kwargs": ev["env_kwargs"]},
        "best_validation": best,
        "final_validation": {k: v for k, v in final.items() if k != "episodes"},
        "final_validation_episodes": final["episodes"],
        "eval_history": evaluator.history,
    }
    return write_record(run_dir, record,
                        f"{name}: {model.num_timesteps} steps, learn {learn_wall:.0f} s, total "
                        f"{total_wall:.0f} s wall; final validation success "
                        f"{final['success_rate']:.0%}, median start {start_text(final)}; best "
                        f"{best['success_rate']:.0%} at step {best['step']} -> {run_dir}")


def code_provenance() -> dict[str, Any]:
    """What a run record says about the code and packages it ran on."""
    return {"versions": package_versions(), "plant_commit": git_commit("configs/plant/paper.yaml"),
            "code_commit": git_commit("lg_env", "agents", "configs", "freepistonstart",
                                      "train.py")}


def start_text(validation: dict[str, Any]) -> str:
    t = validation["median_start_s"]
    return "-" if t is None else f"{t * 1e3:.0f} ms"


def write_record(run_dir: Path, record: dict[str, Any], summary: str) -> dict[str, Any]:
    """record.json into run_dir, and the run's one-line summary on stdout."""
    (run_dir / "record.json").write_text(json.dumps(record, indent=1))
    print(summary, flush=True)
    return record


def dagger_run(cfg: dict[str, Any], run_dir: Path, name: str, t_launch: float,
               cpu_launch: float = 0.0) -> dict[str, Any]:
    """algo: dagger: agents/imitation.py's DAgger from the config's expert; the best round's
    student is final_model.zip (and best_model.zip, the same weights), validated like PPO's."""
    from freepistonstart.agents.imitation import train_from_config
    t_learn, cpu_learn = time.perf_counter(), time.process_time()
    try:
        model, history = train_from_config(cfg, log=lambda line: print(line, flush=True))
    except SETUP_ERRORS as err:
        raise ConfigError(str(err)) from err
    learn_wall, learn_cpu = time.perf_counter() - t_learn, time.process_time() - cpu_learn
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    for stem in ("final_model", "best_model"):
        save_safe_policy(model, run_dir / f"{stem}.zip")
    ev = cfg["eval"]
    best = next(r for r in history if r.get("kept"))
    total_wall = time.perf_counter() - t_launch
    record = {
        "run_name": name, "algo": "DAgger", "seed": cfg["seed"], "config": cfg,
        **code_provenance(),
        "samples": history[-1]["samples"], "timesteps": history[-1]["samples"],
        # a sweep's learning curves (lg_env/sweep.py) read this; for DAgger "step" is the round
        "eval_history": [{"step": r["round"] + 1, "success_rate": r["success_rate"],
                          "median_start_s": r["median_start_s"], "mean_task_return": None}
                         for r in history],
        "wall_s": {"learn": round(learn_wall, 1), "total_process": round(total_wall, 1)},
        "cpu_s": {"learn": round(learn_cpu, 1),
                  "total_process": round(time.process_time() - cpu_launch, 1)},
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "load_avg_end": list(os.getloadavg())},
        "validation": {"seeds": [ev["seed_start"], ev["seed_start"] + ev["n_episodes"] - 1],
                       "deterministic": True, "env_id": ev["env_id"],
                       "env_kwargs": ev["env_kwargs"]},
        "best_validation": best, "final_validation": best, "rounds": history,
    }
    return write_record(run_dir, record,
                        f"{name}: DAgger, {len(history)} rounds, {record['samples']} samples, "
                        f"learn {learn_wall:.0f} s; kept round {best['round']}: validation "
                        f"success {best['success_rate']:.0%}, median start {start_text(best)} "
                        f"-> {run_dir}")


def sweep_run(cfg: dict[str, Any], run_dir: str, name: str) -> dict[str, Any]:
    """One run of a sweep, in a Ray worker (lg_env.sweep): the same as ``train.py`` alone with
    this seed, its totals counted from the task's start."""
    return train_run(cfg, Path(run_dir), name, time.perf_counter(), time.process_time())
