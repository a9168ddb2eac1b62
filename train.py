"""Train PPO (stable-baselines3) to start the free-piston engine: ``python train.py``.

Reads a training config (default ``configs/train/ppo.yaml``), trains on the shaped task, evaluates
the deterministic policy on a held-out, fixed set of reset seeds of the nominal task every
``eval.every_steps`` steps, and writes to ``runs/<name>/``:

    final_model.zip, best_model.zip   the last policy and the best one on the validation seeds,
                                      with no pickled code in them (agents/policy_file.py)
    <stem>_vecnormalize.json          their observation-normalisation statistics (only if
                                      ``normalize`` is set; JSON, not a pickle)
    checkpoints/                      periodic checkpoints (stable-baselines3's own format, with
                                      pickles: for resuming this run, not for sharing)
    tb/                               TensorBoard logs (eval/success_rate, eval/median_start_s, ...)
    config.yaml                       the fully resolved config
    record.json                       config, seed, package versions, evaluations, wall time

Overrides: --config FILE --seed N --total-steps N --n-envs N --run-name NAME --out DIR.
Sweeps: ``--seeds 0 1 2 ... [--workers N] [--address HOST:PORT]`` runs one run per seed as Ray
tasks into OUT/NAME/seed<N>/ and writes OUT/NAME/summary.json, summary.md and
learning_curves.png (lg_env.sweep; README, "Sweeps on Ray"); ``--config A.yaml B.yaml --seeds
...`` runs every config with every seed, into OUT/NAME/<config stem>/seed<N>/.
A bad config (unknown key, wrong type, missing file, invalid env argument) prints one line and
exits with code 2.
"""

from __future__ import annotations

import time

T_LAUNCH = time.perf_counter()  # wall time is reported from here (imports and numba included)

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import yaml  # noqa: E402

try:
    import torch  # noqa: E402
    from stable_baselines3.common.callbacks import CheckpointCallback  # noqa: E402
except ImportError as _missing:   # the environment-only install: say what to install
    print(f"train.py: error: {_missing.name} is not installed; training needs the train extra: "
          'pip install torch==2.13.0 -e ".[train]" (see README, "Set-up")', file=sys.stderr)
    sys.exit(2)

import lg_env  # noqa: F401,E402  (registers FreePistonStart-v0 and its variants)
from lg_env.run_record import git_commit, package_versions  # noqa: E402
from agents.policy_file import save_policy as save_safe_policy  # noqa: E402
# The training library: config, environments, model, validation (agents/training.py).
from agents.training import (  # noqa: E402
    ConfigError, SuccessEval, load_config, make_eval_env, make_model, make_training_env)

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "train" / "ppo.yaml"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, nargs="+", default=[DEFAULT_CONFIG],
                        metavar="FILE", help="training config; with --seeds, several configs "
                        "sweep every config over every seed")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--total-steps", type=int)
    parser.add_argument("--n-envs", type=int)
    parser.add_argument("--run-name")
    parser.add_argument("--out", type=Path, default=Path("runs"))
    parser.add_argument("--no-progress-bar", action="store_true")
    sweep = parser.add_argument_group("sweeps on Ray (README, \"Sweeps on Ray\"; extra: sweep)")
    sweep.add_argument("--seeds", type=int, nargs="+", metavar="N",
                       help="one run per seed as Ray tasks, into OUT/NAME/seed<N>/, with "
                       "OUT/NAME/summary.json and summary.md")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="runs at a time (default: every CPU of the machine or cluster)")
    sweep.add_argument("--address", metavar="HOST:PORT",
                       help="a running Ray cluster (default: $RAY_ADDRESS, else an embedded "
                       "local one)")
    sweep.add_argument("--resume", action="store_true",
                       help="keep the finished runs of an existing sweep, rerun the others")
    sweep.add_argument("--overwrite", action="store_true",
                       help="delete an existing OUT/NAME/ first")
    return parser.parse_args(argv)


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
            "code_commit": git_commit("lg_env", "agents", "configs", "train.py")}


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
    from agents.imitation import train_from_config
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


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.seeds is not None:
        from lg_env.sweep import main as sweep_main   # Ray is imported only for a sweep
        return sweep_main(args, Path(__file__).resolve())
    for flag in ("workers", "address", "resume", "overwrite"):
        if getattr(args, flag) not in (None, False):
            print(f"train.py: error: --{flag} needs --seeds (a sweep)", file=sys.stderr)
            return 2
    if len(args.config) > 1:
        print("train.py: error: several --config files need --seeds (a sweep over configs "
              "and seeds)", file=sys.stderr)
        return 2
    # 1. Config, environments and model: any error here is the config's, reported in one line.
    try:
        cfg = load_config(args.config[0], {"seed": args.seed, "total_steps": args.total_steps,
                                        "n_envs": args.n_envs})
        if args.no_progress_bar:
            cfg["progress_bar"] = False
        name = args.run_name or default_run_name(cfg["seed"])
        train_run(cfg, args.out / name, name, T_LAUNCH)
    except ConfigError as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
