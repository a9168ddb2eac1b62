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
learning_curves.png (lg_env.sweep; README, "Sweeps on Ray").
A bad config (unknown key, wrong type, missing file, invalid env argument) prints one line and
exits with code 2.
"""

from __future__ import annotations

import time

T_LAUNCH = time.perf_counter()  # wall time is reported from here (imports and numba included)

import argparse  # noqa: E402
import copy  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

try:
    import torch  # noqa: E402
    from stable_baselines3 import PPO  # noqa: E402
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback  # noqa: E402
    from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
    from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecNormalize  # noqa: E402
except ImportError as _missing:   # the environment-only install: say what to install
    print(f"train.py: error: {_missing.name} is not installed; training needs the train extra: "
          'pip install torch==2.13.0 -e ".[train]" (see README, "Set-up")', file=sys.stderr)
    sys.exit(2)

import lg_env  # noqa: F401,E402  (registers FreePistonStart-v0 and its variants)
from lg_env.run_record import package_versions  # noqa: E402
from lg_env import scenarios  # noqa: E402
from agents.policy_file import save_policy as save_safe_policy  # noqa: E402
from lg_env.config import read_yaml  # noqa: E402
from lg_env.envs.sb3_vec import make_sb3_vec_env  # noqa: E402

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "train" / "ppo.yaml"

# --- config schema: key -> type (a dict is a nested section) -------------------------------------
# PPO arguments passed through to stable_baselines3.PPO; anything else there is an error.
PPO_KEYS: dict[str, type | tuple[type, ...]] = {
    "learning_rate": float, "n_steps": int, "batch_size": int, "n_epochs": int, "gamma": float,
    "gae_lambda": float, "clip_range": float, "ent_coef": float, "vf_coef": float,
    "max_grad_norm": float, "target_kl": (float, type(None)), "use_sde": bool,
    "sde_sample_freq": int, "normalize_advantage": bool, "policy_kwargs": dict,
}
# DAgger (algo: dagger, agents/imitation.py): a student MlpPolicy distilled from a starter.
DAGGER_KEYS: dict[str, type | tuple[type, ...]] = {
    "expert": str, "expert_view": str, "rounds": int, "episodes_per_round": int, "beta0": float,
    "epochs": int, "batch_size": int, "learning_rate": float, "lr_decay": float,
}
ALGOS = ("ppo", "dagger")
SCHEMA: dict[str, Any] = {
    "algo": str,                 # "ppo" (default) or "dagger" (imitation of a starter)
    "dagger": DAGGER_KEYS,
    "env_id": str,
    "env_kwargs": dict,          # passed to gym.make; the env validates names and ranges
    "n_envs": int,
    "vec_env": str,              # "batched" (lg_env's compiled VecEnv) or "dummy" (SB3 DummyVecEnv)
    "lr_schedule": str,          # "constant" or "linear" (decays ppo.learning_rate to 0)
    "total_steps": int,
    "seed": int,
    "torch_threads": int,        # 1 is fastest for a 64x64 MLP on a shared 2-core machine
    "normalize": (bool, dict),   # false, true, or VecNormalize kwargs (norm_obs, norm_reward, ...)
    "frame_stack": int,          # the policy sees the last k observations (SB3 VecFrameStack)
    "progress_bar": bool,
    "checkpoint_every_steps": int,
    "ppo": PPO_KEYS,
    "eval": {
        "env_id": str, "env_kwargs": dict, "every_steps": int, "seed_start": int,
        "n_episodes": int, "deterministic": bool,
    },
}


class ConfigError(ValueError):
    """A bad training config: reported as one line, exit code 2."""


def check_section(raw: dict, schema: dict, where: str) -> None:
    for key, value in raw.items():
        name = f"{where}{key}"
        if key not in schema:
            raise ConfigError(f"unknown key '{name}'; valid keys: {', '.join(schema)}")
        want = schema[key]
        if isinstance(want, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"'{name}' must be a mapping, got {value!r}")
            check_section(value, want, name + ".")
            continue
        types = want if isinstance(want, tuple) else (want,)
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if float in types and isinstance(value, int) and not isinstance(value, bool):
            ok = True  # an int where a float is expected is fine (gamma: 1)
        if not ok:
            hint = ""
            if float in types and isinstance(value, str) and _is_number(value):
                hint = " (YAML 1.1 reads 3e-4 as text: write 3.0e-4)"
            names = "/".join("null" if t is type(None) else t.__name__ for t in types)
            raise ConfigError(f"'{name}' must be {names}, got {value!r}{hint}")


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def load_config(path: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    """Read and validate a training config; command-line overrides win."""
    try:
        raw = read_yaml(path, "config")
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path} must hold a mapping of config keys")
    check_section(raw, SCHEMA, "")
    algo = raw.get("algo", "ppo")
    if algo not in ALGOS:
        raise ConfigError(f"'algo' must be one of {', '.join(ALGOS)}, got {algo!r}")
    required = (("env_id", "total_steps", "n_envs", "seed", "ppo", "eval") if algo == "ppo"
                else ("env_id", "seed", "dagger", "eval"))
    missing = [k for k in required if k not in raw]
    if missing:
        raise ConfigError(f"{path}: missing required key(s) {', '.join(missing)}")
    if algo == "dagger":
        for key in ("total_steps", "n_envs"):
            if overrides.get(key) is not None:
                raise ConfigError(f"--{key.replace('_', '-')} does not apply to algo: dagger "
                                  "(it counts dagger.rounds of dagger.episodes_per_round)")
        for key in ("rounds", "episodes_per_round", "epochs", "batch_size"):
            if raw["dagger"].get(key, 1) < 1:
                raise ConfigError(f"'dagger.{key}' must be >= 1, got {raw['dagger'][key]}")
        for key, lo, hi in (("beta0", 0.0, 1.0), ("lr_decay", 0.0, 1.0)):
            if not lo <= raw["dagger"].get(key, hi) <= hi:
                raise ConfigError(f"'dagger.{key}' must be in [{lo}, {hi}], "
                                  f"got {raw['dagger'][key]}")
        if not raw["dagger"].get("learning_rate", 1e-3) > 0.0:
            raise ConfigError("'dagger.learning_rate' must be > 0, got "
                              f"{raw['dagger']['learning_rate']}")
        view = raw["dagger"].get("expert_view", "same")
        if view not in ("same", "full_state"):
            raise ConfigError(f"'dagger.expert_view' must be same or full_state, got {view!r}")
    cfg = {"algo": "ppo", "env_kwargs": {}, "vec_env": "batched", "lr_schedule": "constant",
           "torch_threads": 1, "normalize": False, "frame_stack": 1, "progress_bar": True,
           "checkpoint_every_steps": 100_000, "ppo": {},
           **({"total_steps": 1, "n_envs": 1} if algo == "dagger" else {}), **raw}
    cfg["eval"] = {"env_id": cfg["env_id"], "env_kwargs": {}, "every_steps": 50_000,
                   "seed_start": 10_000, "n_episodes": 100, "deterministic": True, **raw["eval"]}
    cfg.update({k: v for k, v in overrides.items() if v is not None})
    for key in ("n_envs", "total_steps", "torch_threads", "frame_stack"):
        if cfg[key] < 1:
            raise ConfigError(f"'{key}' must be >= 1, got {cfg[key]}")
    for key in ("every_steps", "n_episodes"):
        if cfg["eval"][key] < 1:
            raise ConfigError(f"'eval.{key}' must be >= 1, got {cfg['eval'][key]}")
    for key, choices in (("vec_env", ("batched", "dummy")), ("lr_schedule", ("constant", "linear"))):
        if cfg[key] not in choices:
            raise ConfigError(f"'{key}' must be one of {', '.join(choices)}, got {cfg[key]!r}")
    if cfg["seed"] < 0 or cfg["eval"]["seed_start"] < 0:
        raise ConfigError("'seed' and 'eval.seed_start' must be >= 0")
    check_not_held_out(cfg)
    return cfg


def check_not_held_out(cfg: dict[str, Any]) -> None:
    """Held-out scenarios (lg_env/scenarios.py: the generalisation test) are never trained or
    validated on: their id, or their randomisation passed as a kwarg, is a config error."""
    held = {s.env_id: s.name for s in scenarios.SCENARIOS.values() if s.held_out}
    ranges = [s.randomization for s in scenarios.SCENARIOS.values() if s.held_out]
    for where, section in (("", cfg), ("eval.", cfg["eval"])):
        randomize = section["env_kwargs"].get("randomize")
        if section["env_id"] in held or (randomize and {k: tuple(v) for k, v in
                                                        dict(randomize).items()} in ranges):
            name = held.get(section["env_id"], "generalization")
            raise ConfigError(f"'{where}env_id'/'{where}env_kwargs' select the held-out scenario "
                              f"{name!r} (lg_env/scenarios.py): it is never used for training, "
                              "validation or tuning")


def git_commit(*paths: str) -> str:
    """The git commit that last changed ``paths``, " (modified)" if the work tree differs there;
    "unknown" outside a repository. Results depend on the code and the plant."""
    root = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(root), "log", "-1", "--format=%H", "--", *paths],
                             capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no", "--", *paths],
                               capture_output=True, text=True, timeout=10)
        return out.stdout.strip() + (" (modified)" if dirty.stdout.strip() else "") or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# --- evaluation on fixed held-out seeds ---------------------------------------------------------
def make_eval_env(env_id: str, env_kwargs: dict, n: int):
    """The batched environment (``n`` sub-envs in one compiled call) used for evaluation."""
    from gymnasium.vector import AutoresetMode
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.NEXT_STEP, **env_kwargs)


def evaluate(model, venv, seeds: list[int], deterministic: bool = True,
             obs_normalizer=None, frame_stack: int = 1) -> dict[str, Any]:
    """One episode per reset seed, ``venv.num_envs`` episodes at a time; the result of each is
    taken at its first end. Returns success rate, median time to start and the episodes.

    With frame_stack = k the policy gets the last k (normalised) observations, oldest first,
    zeros before the first, as SB3's VecFrameStack gives them in training."""
    episodes: list[dict[str, Any]] = []
    n = venv.num_envs
    for first in range(0, len(seeds), n):
        batch = seeds[first:first + n]
        obs, _ = venv.reset(seed=batch + [None] * (n - len(batch)))  # padding rows are ignored
        done = np.zeros(n, dtype=bool)
        done[len(batch):] = True
        returns = np.zeros(n)
        stack = None
        while not done.all():
            o = obs if obs_normalizer is None else obs_normalizer(obs)
            if frame_stack > 1:     # episodes are taken at their first end: no resets inside
                stack = (np.concatenate([np.zeros_like(o)] * (frame_stack - 1) + [o], axis=1)
                         if stack is None else np.concatenate([stack[:, o.shape[1]:], o], axis=1))
                o = stack
            actions, _ = model.predict(o, deterministic=deterministic)
            obs, _, terminated, truncated, info = venv.step(actions)
            returns += np.where(done, 0.0, info["reward_task"])
            for j in np.flatnonzero((terminated | truncated) & ~done):
                done[j] = True
                episodes.append({"seed": batch[j], "success": bool(info["is_success"][j]),
                                 "failure": info["failure"][j],
                                 "time_s": round(float(info["sim_time_s"][j]), 6),
                                 "return": round(float(returns[j]), 6)})
    times = [e["time_s"] for e in episodes if e["success"]]
    failures: dict[str, int] = {}
    for e in episodes:
        if not e["success"]:
            key = e["failure"] or "timeout"
            failures[key] = failures.get(key, 0) + 1
    return {"n_episodes": len(episodes),
            "success_rate": float(np.mean([e["success"] for e in episodes])),
            "median_start_s": float(np.median(times)) if times else None,
            "mean_task_return": float(np.mean([e["return"] for e in episodes])),
            "failures": failures, "seeds": [seeds[0], seeds[-1]],
            "episodes": sorted(episodes, key=lambda e: e["seed"])}


def make_training_env(cfg: dict[str, Any]) -> VecEnv:
    """n_envs training environments; sub-env i is seeded with seed + i at the first reset (SB3's
    convention). The validation seeds (eval.seed_start ...) are far from these."""
    if cfg["vec_env"] == "batched":
        env = make_sb3_vec_env(cfg["env_id"], cfg["n_envs"], seed=cfg["seed"], **cfg["env_kwargs"])
    else:
        env = make_vec_env(cfg["env_id"], n_envs=cfg["n_envs"], seed=cfg["seed"],
                           env_kwargs=cfg["env_kwargs"])
    if cfg["normalize"]:
        vn_kwargs = cfg["normalize"] if isinstance(cfg["normalize"], dict) else {}
        env = VecNormalize(env, gamma=cfg["ppo"].get("gamma", 0.99), **vn_kwargs)
    if cfg["frame_stack"] > 1:   # after VecNormalize: the statistics stay per observation
        env = VecFrameStack(env, n_stack=cfg["frame_stack"])
    return env


def make_model(cfg: dict[str, Any], env: VecEnv, tb_dir: Path | None) -> PPO:
    ppo_kwargs = copy.deepcopy(cfg["ppo"])
    if cfg["lr_schedule"] == "linear":
        lr0 = float(ppo_kwargs.get("learning_rate", 3e-4))
        ppo_kwargs["learning_rate"] = lambda progress_remaining: progress_remaining * lr0
    model = PPO("MlpPolicy", env, seed=cfg["seed"], verbose=0, device="cpu",
                tensorboard_log=None if tb_dir is None else str(tb_dir), **ppo_kwargs)
    model.frame_stack = cfg["frame_stack"]   # saved in the zip: agents/ppo.py stacks as trained
    model.vecnormalize = bool(cfg["normalize"])   # saved too: the loader then needs the stats
    return model


class SuccessEval(BaseCallback):
    """Every ``every_steps`` env steps: evaluate the policy on the validation seeds, log success
    rate and median time to start to TensorBoard, and save the best policy so far."""

    def __init__(self, venv, seeds: list[int], every_steps: int, deterministic: bool,
                 save_best, frame_stack: int = 1, t_launch: float = T_LAUNCH) -> None:
        super().__init__()
        self.t_launch = t_launch
        self.venv, self.seeds, self.every_steps = venv, seeds, every_steps
        self.frame_stack = frame_stack
        self.deterministic, self.save_best = deterministic, save_best
        self.next_eval = every_steps
        self.history: list[dict[str, Any]] = []
        self.last: dict[str, Any] = {}
        self.best: dict[str, Any] = {}

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.next_eval += self.every_steps
            self.run()
        return True

    def run(self) -> dict[str, Any]:
        vn = self.model.get_vec_normalize_env()
        res = evaluate(self.model, self.venv, self.seeds, self.deterministic,
                       None if vn is None else vn.normalize_obs, self.frame_stack)
        self.logger.record("eval/success_rate", res["success_rate"])
        self.logger.record("eval/median_start_s", res["median_start_s"] or float("nan"))
        self.logger.record("eval/mean_task_return", res["mean_task_return"])
        self.logger.dump(self.num_timesteps)
        # Best = highest success rate, then the fastest median start.
        key = (res["success_rate"], -(res["median_start_s"] or 1e9))
        if not self.best or key > self.best["key"]:
            self.best = {"key": key, "step": self.num_timesteps,
                         "success_rate": res["success_rate"],
                         "median_start_s": res["median_start_s"]}
            self.save_best()
        self.last = res
        wall = round(time.perf_counter() - self.t_launch, 1)
        self.history.append({"step": self.num_timesteps, "wall_s": wall,
                             **{k: v for k, v in res.items() if k != "episodes"}})
        start = "-" if res["median_start_s"] is None else f"{res['median_start_s'] * 1e3:.0f} ms"
        print(f"step {self.num_timesteps}: validation success {res['success_rate']:.0%}, median "
              f"start {start}, failures {res['failures']} (wall {wall} s)", flush=True)
        return res


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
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
    # 1. Config, environments and model: any error here is the config's, reported in one line.
    try:
        cfg = load_config(args.config, {"seed": args.seed, "total_steps": args.total_steps,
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
